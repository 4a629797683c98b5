//! The painter: one thread that owns the document (engine and GPU pool) and applies every
//! change in order, off the request threads.
//!
//! Pages' requests that change or read the tree arrive as [`Job`]s on a channel. Status,
//! script and save requests never come here: they read [`Meta`], which the painter refreshes
//! after every change, so they answer at once while a long stroke is being painted.
//!
//! Live strokes: a page sends `begin`, then `points` as the pointer moves, then `end`. Points
//! that queue up while a piece is being painted are merged into the next piece (so the
//! painter keeps up with any pointer speed: the pieces just get longer), and a stroke's pieces
//! are recorded for `/api/script`. Only one stroke is open at a time; another page's stroke
//! (and undo, redo, channel changes) waits until it ends, and a page that leaves ends its
//! stroke. Every job runs under `catch_unwind`: a panic gives the open stroke back (the tree
//! is restored exactly as it was before it) and the painter goes on; a save only ever writes
//! the tree of the last complete change.

use std::collections::VecDeque;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::json;
use tokio::sync::{broadcast, mpsc, oneshot};

use crate::engine::{check_stroke, Camera, Changed, Engine, Settings, Snapshot, Stroke, StrokePoint};
use crate::gpu::GpuPool;
use crate::server::{Out, PageRequest, Shared};
use crate::Error;

/// Points per piece when a one-shot stroke is painted (the painter checks for a cancel
/// between pieces).
const ONE_SHOT_PIECE: usize = 64;
/// A stroke left open this long while others wait is ended for them.
const OPEN_STROKE_TIMEOUT: Duration = Duration::from_secs(10);
/// Most stroke points the log keeps (the strokes of `/api/script`), about 16 bytes of JSON
/// each: under the 64 MiB a script may hold.
pub const MAX_LOG_POINTS: usize = 3_000_000;
/// Most bytes the log holds in memory (its entries with their points), however short the
/// strokes: a long session of small strokes is bounded by this, not by the points.
pub const MAX_LOG_BYTES: usize = 64 << 20;

/// What the painter does.
pub(crate) enum Job {
    /// A page's request.
    Page { client: u64, req: Box<PageRequest>, reply: mpsc::UnboundedSender<Out> },
    /// A page connects: subscribe it and send it everything, in order with the updates.
    Join { client: u64, reply: oneshot::Sender<(broadcast::Receiver<Out>, Vec<Out>)> },
    /// A page left: end its stroke.
    Leave { client: u64 },
    /// Open another model (uploaded from a page).
    Open { model: String, otx: PathBuf, reply: oneshot::Sender<Result<serde_json::Value, String>> },
    /// Publish a snapshot of the tree for a save.
    Snapshot { reply: oneshot::Sender<()> },
    /// End open strokes, publish a snapshot, stop.
    Stop { reply: oneshot::Sender<()> },
}

/// One stroke of the log: what `/api/script` replays.
#[derive(Debug, Clone)]
pub(crate) struct Entry {
    /// (client, seq of the request that began it).
    pub id: (u64, u64),
    pub camera: Camera,
    pub stroke: Stroke,
    pub settings: Settings,
}

/// The strokes applied (and not undone) since start, bounded.
#[derive(Debug, Default)]
pub(crate) struct Log {
    pub entries: VecDeque<Entry>,
    pub undone: Vec<Entry>,
    /// Strokes dropped from the front (the log keeps at most [`MAX_LOG_POINTS`] points and
    /// [`MAX_LOG_BYTES`] bytes).
    pub dropped: usize,
    /// Why no script can be given (a channel was added, the octex was baked...).
    pub broken: Option<String>,
    points: usize,
    /// What the entries' heap parts hold ([`entry_heap_bytes`]), undone ones included.
    heap: usize,
}

/// The heap bytes of one entry beyond its own size: its points, pieces and channel name.
fn entry_heap_bytes(e: &Entry) -> usize {
    e.stroke.points.capacity() * std::mem::size_of::<StrokePoint>()
        + e.stroke.pieces.capacity() * std::mem::size_of::<u32>()
        + e.stroke.brush.channel.capacity()
}

impl Log {
    fn push(&mut self, mut e: Entry) {
        // A live stroke's points grew piece by piece: give back the spare capacity.
        e.stroke.points.shrink_to_fit();
        e.stroke.pieces.shrink_to_fit();
        self.points += e.stroke.points.len();
        self.heap += entry_heap_bytes(&e);
        self.entries.push_back(e);
        for u in self.undone.drain(..) {
            self.points -= u.stroke.points.len();
            self.heap -= entry_heap_bytes(&u);
        }
        while (self.points > MAX_LOG_POINTS || self.bytes() > MAX_LOG_BYTES) && self.entries.len() > 1 {
            if let Some(old) = self.entries.pop_front() {
                self.points -= old.stroke.points.len();
                self.heap -= entry_heap_bytes(&old);
                self.dropped += 1;
            }
        }
    }

    /// About the bytes the log holds: its entries (undone ones too) and their points (what
    /// [`MAX_LOG_BYTES`] bounds).
    pub fn bytes(&self) -> usize {
        (self.entries.len() + self.undone.len()) * std::mem::size_of::<Entry>() + self.heap
    }

    /// [`Log::bytes`] with the queues' spare capacity (up to as much again as they hold: a
    /// queue doubles when it fills): what the status reports.
    pub fn allocated_bytes(&self) -> usize {
        (self.entries.capacity() + self.undone.capacity()) * std::mem::size_of::<Entry>() + self.heap
    }

    fn reset(&mut self, why: &str) {
        *self = Log { broken: Some(why.into()), ..Log::default() };
    }

    /// The strokes as one `octex paint` script, or why they cannot be one.
    pub fn script(&self) -> Result<serde_json::Value, String> {
        if let Some(why) = &self.broken {
            return Err(format!("no script: {why}"));
        }
        if self.dropped > 0 {
            return Err(format!(
                "no script: the log dropped its first {} strokes (it keeps at most {MAX_LOG_POINTS} points \
                 and {} MiB)",
                self.dropped,
                MAX_LOG_BYTES >> 20
            ));
        }
        let mut it = self.entries.iter();
        if let Some(first) = it.next() {
            if it.any(|e| e.settings != first.settings) {
                return Err("the settings changed between strokes: one script cannot hold them".into());
            }
        }
        let mut views: Vec<octex::paint::View> = Vec::new();
        for e in &self.entries {
            match views.last_mut() {
                Some(v) if v.camera == e.camera => v.strokes.push(e.stroke.clone()),
                _ => views.push(octex::paint::View { camera: e.camera, strokes: vec![e.stroke.clone()] }),
            }
        }
        let settings = self.entries.back().map(|e| e.settings).unwrap_or_default();
        serde_json::to_value(octex::paint::Script { views, settings }).map_err(|e| e.to_string())
    }
}

/// What the request threads may read without the painter.
pub(crate) struct Meta {
    pub model: String,
    pub otx: PathBuf,
    /// Bumped when another model is opened.
    pub generation: u64,
    pub revision: u64,
    pub saved_revision: u64,
    pub first_unsaved: Option<Instant>,
    pub last_change: Instant,
    pub save_error: Option<String>,
    pub status: serde_json::Value,
    /// The tree of the last complete change and its revision.
    pub snapshot: Option<(u64, Arc<dyn Snapshot>)>,
    pub log: Log,
}

impl Meta {
    pub fn new(model: &str, otx: &Path) -> Meta {
        Meta {
            model: model.into(),
            otx: otx.into(),
            generation: 0,
            revision: 0,
            saved_revision: 0,
            first_unsaved: None,
            last_change: Instant::now(),
            save_error: None,
            status: json!({}),
            snapshot: None,
            log: Log::default(),
        }
    }

    /// The status message (`{"type": "status", ...}`).
    pub fn status(&self) -> serde_json::Value {
        let mut s = self.status.clone();
        if let Some(o) = s.as_object_mut() {
            o.insert("type".into(), json!("status"));
            o.insert("revision".into(), json!(self.revision));
            o.insert("saved".into(), json!(self.revision == self.saved_revision));
            o.insert("save_error".into(), json!(self.save_error));
            o.insert("model".into(), json!(self.model));
            o.insert("octex".into(), json!(self.otx.display().to_string()));
        }
        s
    }
}

/// The document the painter owns.
pub(crate) struct Doc {
    pub engine: Box<dyn Engine>,
    pub pool: GpuPool,
}

impl Doc {
    /// Opens (or creates) the document; saves a new octex at once so the file exists.
    pub fn open(shared: &Shared, model: &str, otx: &Path, force: bool, bake: bool) -> Result<Doc, Error> {
        let existed = otx.exists();
        crate::remove_stale_temporaries(otx);
        let engine = crate::open_engine_with(model, otx, force, &shared.limits)?;
        let mut engine = (shared.wrap)(engine);
        if !existed {
            if bake && engine.can_bake() {
                engine.bake().map_err(Error::Open)?;
            }
            engine.save(otx).map_err(Error::Open)?;
        }
        let pool = GpuPool::with_max_rows(engine.as_ref(), shared.limits.max_texture_rows);
        Ok(Doc { engine, pool })
    }

    fn mesh_message(&self, model: &str) -> Vec<u8> {
        let m = self.engine.mesh();
        let (root_min, root_size) = self.engine.root_cell();
        let (bmin, bmax) = self.engine.bounds();
        let header = json!({
            "kind": "mesh",
            "vertices": m.positions.len() / 3,
            "triangles": m.indices.len() / 3,
            "root_min": root_min,
            "root_size": root_size,
            "bounds_min": bmin,
            "bounds_max": bmax,
            "channels": self.engine.channels(),
            "settings": self.engine.settings(),
            "model": model,
        });
        let mut j = serde_json::to_vec(&header).unwrap_or_default();
        while j.len() % 4 != 0 {
            j.push(b' ');
        }
        let mut out = Vec::with_capacity(8 + j.len() + 4 * (2 * m.positions.len() + m.indices.len()));
        out.extend_from_slice(&crate::server::MESH_MAGIC.to_le_bytes());
        out.extend_from_slice(&(j.len() as u32).to_le_bytes());
        out.extend_from_slice(&j);
        for v in m.positions.iter().chain(&m.normals) {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for i in &m.indices {
            out.extend_from_slice(&i.to_le_bytes());
        }
        out
    }
}

/// The stroke being painted, as the log will record it.
struct Open {
    client: u64,
    seq: u64,
    camera: Camera,
    stroke: Stroke,
    settings: Settings,
    /// The revision before the stroke: its snapshot's.
    revision: u64,
    last_activity: Instant,
}

/// A reply to one request.
struct Reply {
    to: mpsc::UnboundedSender<Out>,
    body: serde_json::Value,
}

fn ack(seq: u64, ok: bool, error: Option<String>, extra: serde_json::Value) -> serde_json::Value {
    let error = error.map(|e| crate::engine::one_line(&e));
    let mut v = json!({"type": "ack", "seq": seq, "ok": ok, "error": error});
    if let (Some(o), serde_json::Value::Object(e)) = (v.as_object_mut(), extra) {
        o.extend(e);
    }
    v
}

/// The painter's state.
pub(crate) struct Painter {
    shared: Arc<Shared>,
    doc: Doc,
    open: Option<Open>,
    /// Jobs waiting for the open stroke to end.
    deferred: VecDeque<Job>,
    /// Jobs taken off the channel while merging points, to run next.
    ahead: VecDeque<Job>,
    /// A change since the last idle work.
    dirty: bool,
}

impl Painter {
    pub fn new(shared: Arc<Shared>, doc: Doc) -> Painter {
        let mut p = Painter { shared, doc, open: None, deferred: VecDeque::new(), ahead: VecDeque::new(), dirty: true };
        p.publish_status();
        p.idle();
        p
    }

    /// Runs until [`Job::Stop`] or until every sender is gone.
    pub fn run(mut self, jobs: Receiver<Job>) {
        loop {
            let job = match self.ahead.pop_front() {
                Some(j) => j,
                None => match jobs.recv_timeout(Duration::from_millis(self.wait_ms())) {
                    Ok(j) => j,
                    Err(RecvTimeoutError::Timeout) => {
                        self.poll_background();
                        if self.dirty {
                            self.idle();
                        }
                        self.expire_open_stroke();
                        continue;
                    }
                    Err(RecvTimeoutError::Disconnected) => return,
                },
            };
            if let Job::Stop { reply } = job {
                self.end_open();
                self.idle();
                let _ = reply.send(());
                return;
            }
            self.run_job(job, &jobs);
        }
    }

    /// Runs one job, recovering from a panic: the open stroke is given back, the pages get
    /// the tree as it was before it.
    fn run_job(&mut self, job: Job, jobs: &Receiver<Job>) {
        let reply_to = match &job {
            Job::Page { reply, req, .. } => Some((reply.clone(), req.seq)),
            _ => None,
        };
        let r = catch_unwind(AssertUnwindSafe(|| self.job(job, jobs)));
        if r.is_err() {
            self.open = None;
            let recovered = catch_unwind(AssertUnwindSafe(|| {
                let restored = self.doc.engine.cancel_stroke();
                let changed = restored.unwrap_or(Changed::All);
                self.doc.pool.update(self.doc.engine.as_ref(), &changed);
                self.changed(0, 0, false);
            }));
            if recovered.is_err() {
                // The recovery itself failed: rebuild the pages' copy from the tree, so the
                // painter (and the server) stay up.
                self.reset_document("an internal error while painting reset the document");
            }
            if let Some((to, seq)) = reply_to {
                let _ = to.send(text(ack(
                    seq,
                    false,
                    Some("internal error while painting: the stroke was undone".into()),
                    json!({}),
                )));
            }
            self.release_deferred();
        }
    }

    fn job(&mut self, job: Job, jobs: &Receiver<Job>) {
        match job {
            Job::Page { client, req, reply } => self.page(client, *req, reply, jobs),
            Job::Join { client, reply } => {
                let _ = client;
                let rx = self.shared.tx.subscribe();
                let meta = self.shared.meta();
                let model = meta.model.clone();
                let hello = json!({"type": "hello", "client": client, "revision": meta.revision}).to_string();
                let status = meta.status().to_string();
                let rev = meta.revision;
                drop(meta);
                let mut first = vec![Out::Text(hello.into()), Out::Binary(self.doc.mesh_message(&model).into())];
                for m in self.doc.pool.take_messages(json!({"revision": rev}), true) {
                    first.push(Out::Binary(m.into()));
                }
                first.push(Out::Text(status.into()));
                let _ = reply.send((rx, first));
            }
            Job::Leave { client } => {
                if self.open.as_ref().is_some_and(|o| o.client == client) {
                    self.end_open();
                }
                self.deferred.retain(|j| !matches!(j, Job::Page { client: c, .. } if *c == client));
                self.release_deferred();
            }
            Job::Open { model, otx, reply } => {
                if self.open.is_some() {
                    self.deferred.push_back(Job::Open { model, otx, reply });
                    return;
                }
                let r = self.open_model(&model, &otx);
                let _ = reply.send(r);
            }
            Job::Snapshot { reply } => {
                self.idle();
                let _ = reply.send(());
            }
            Job::Stop { reply } => {
                let _ = reply.send(());
            }
        }
    }

    fn open_model(&mut self, model: &str, otx: &Path) -> Result<serde_json::Value, String> {
        let doc = Doc::open(&self.shared, model, otx, false, false).map_err(|e| e.to_string())?;
        // Save what the old document has unsaved first (lock order: saving, then meta).
        self.idle();
        let _ = crate::server::save_now(&self.shared);
        self.doc = doc;
        {
            let mut m = self.shared.meta();
            let generation = m.generation + 1;
            *m = Meta::new(model, otx);
            m.generation = generation;
        }
        self.publish_status();
        self.idle();
        let _ = self.shared.tx.send(text(json!({"type": "reload"})));
        Ok(self.shared.meta().status())
    }

    /// A page's request (status, script and save are answered by the request threads).
    fn page(&mut self, client: u64, req: PageRequest, reply: mpsc::UnboundedSender<Out>, jobs: &Receiver<Job>) {
        let seq = req.seq;
        let busy_elsewhere = self.open.as_ref().is_some_and(|o| o.client != client);
        let waits = matches!(req.kind.as_str(), "stroke" | "begin" | "undo" | "redo" | "add_channel" | "bake");
        // A page's points and end wait behind its own deferred begin.
        let behind = self.deferred.iter().any(|j| matches!(j, Job::Page { client: c, .. } if *c == client));
        if (busy_elsewhere && waits) || (behind && matches!(req.kind.as_str(), "points" | "end")) {
            self.deferred.push_back(Job::Page { client, req: Box::new(req), reply });
            return;
        }
        let replies = match req.kind.as_str() {
            "stroke" => self.one_shot(client, req, &reply),
            "begin" => self.begin(client, req, &reply),
            "points" | "end" => self.points(client, req, &reply, jobs),
            "cancel" => self.cancel(client, seq, &reply),
            "undo" | "redo" => self.undo_redo(client, req, &reply),
            "view" => {
                let body = match req.camera {
                    None => ack(seq, false, Some("view: needs a camera".into()), json!({})),
                    Some(c) => match self.doc.engine.prepare_view(&c) {
                        Ok(()) => ack(seq, true, None, json!({})),
                        Err(e) => ack(seq, false, Some(e), json!({})),
                    },
                };
                vec![Reply { to: reply, body }]
            }
            "lookup" => vec![Reply { to: reply, body: self.lookup(&req) }],
            "add_channel" => vec![Reply { to: reply, body: self.add_channel(&req) }],
            "bake" => vec![Reply { to: reply, body: self.bake(seq) }],
            other => vec![Reply {
                to: reply,
                body: ack(seq, false, Some(format!("unknown request type {other:?}")), json!({})),
            }],
        };
        for r in replies {
            let _ = r.to.send(text(r.body));
        }
    }

    fn begin(&mut self, client: u64, req: PageRequest, reply: &mpsc::UnboundedSender<Out>) -> Vec<Reply> {
        let seq = req.seq;
        let r = |body| vec![Reply { to: reply.clone(), body }];
        if self.open.as_ref().is_some_and(|o| o.client == client) {
            // A page that begins again has lost its end: the first stroke ends here.
            self.end_open();
        }
        let (Some(camera), Some(mut stroke)) = (req.camera, req.stroke) else {
            return r(ack(seq, false, Some("begin: needs camera and stroke".into()), json!({})));
        };
        if let Err(e) = check_stroke(&stroke.brush, stroke.points.len(), &camera) {
            return r(ack(seq, false, Some(e), json!({})));
        }
        let settings = req.settings.unwrap_or_default();
        let first = std::mem::take(&mut stroke.points);
        stroke.pieces.clear();
        if let Err(e) = self.doc.engine.begin_stroke(&camera, &stroke.brush, stroke.mirror, &settings) {
            return r(ack(seq, false, Some(e), json!({})));
        }
        let revision = self.shared.meta().revision;
        self.open = Some(Open { client, seq, camera, stroke, settings, revision, last_activity: Instant::now() });
        // The snapshot a save may take now is the tree before the stroke.
        self.publish_snapshot();
        if first.is_empty() {
            return r(ack(seq, true, None, json!({"revision": revision})));
        }
        match self.piece(client, seq, first, false) {
            Ok(extra) => r(ack(seq, true, None, extra)),
            Err(e) => r(ack(seq, false, Some(e), json!({}))),
        }
    }

    /// Points (and maybe the end) of the open stroke, merged with any that queued meanwhile.
    fn points(
        &mut self,
        client: u64,
        req: PageRequest,
        reply: &mpsc::UnboundedSender<Out>,
        jobs: &Receiver<Job>,
    ) -> Vec<Reply> {
        let mut seqs = vec![(reply.clone(), req.seq)];
        let mut finish = req.kind == "end";
        let mut points = req.points.unwrap_or_default();
        if self.open.as_ref().is_none_or(|o| o.client != client) {
            return vec![Reply {
                to: reply.clone(),
                body: ack(req.seq, false, Some(format!("{}: no stroke is being painted", req.kind)), json!({})),
            }];
        }
        // Merge what queued up behind (the pointer outran the painter).
        while !finish {
            let next = match self.ahead.pop_front() {
                Some(j) => Some(j),
                None => jobs.try_recv().ok(),
            };
            match next {
                Some(Job::Page { client: c, req: r, reply: to })
                    if c == client && matches!(r.kind.as_str(), "points" | "end") =>
                {
                    finish = r.kind == "end";
                    points.extend(r.points.unwrap_or_default());
                    seqs.push((to, r.seq));
                }
                Some(other) => {
                    self.ahead.push_front(other);
                    break;
                }
                None => break,
            }
        }
        let total = self.open.as_ref().map_or(0, |o| o.stroke.points.len()) + points.len();
        let result = if total > crate::engine::MAX_STROKE_POINTS {
            self.cancel_open();
            Err(format!("stroke.points: more than {} points", crate::engine::MAX_STROKE_POINTS))
        } else {
            let last = seqs.last().map_or(0, |s| s.1);
            self.piece(client, last, points, finish)
        };
        let n = seqs.len();
        seqs.into_iter()
            .enumerate()
            .map(|(i, (to, seq))| Reply {
                to,
                body: match &result {
                    // The timings belong to the piece the last request completed.
                    Ok(extra) => ack(seq, true, None, if i + 1 == n { extra.clone() } else { json!({"merged": true}) }),
                    Err(e) => ack(seq, false, Some(e.clone()), json!({})),
                },
            })
            .collect()
    }

    /// Paints a piece of the open stroke and sends the change; ends the stroke with `finish`.
    fn piece(
        &mut self,
        client: u64,
        seq: u64,
        points: Vec<StrokePoint>,
        finish: bool,
    ) -> Result<serde_json::Value, String> {
        let t0 = Instant::now();
        let applied = match self.doc.engine.extend_stroke(&points, finish) {
            Ok(a) => a,
            Err(e) => {
                // The engine gave the stroke back; show the pages.
                self.open = None;
                let c = Changed::All;
                self.doc.pool.update(self.doc.engine.as_ref(), &c);
                self.changed(client, seq, false);
                self.release_deferred();
                return Err(e);
            }
        };
        let open = self.open.as_mut().expect("a stroke is open");
        if finish || !points.is_empty() {
            // A boundary before every piece but the first (an empty piece that is not the
            // last lays no dab and is not one).
            let at = open.stroke.points.len() as u32;
            if at > 0 && open.stroke.pieces.last() != Some(&at) {
                open.stroke.pieces.push(at);
            }
            open.stroke.points.extend(points);
        }
        open.last_activity = Instant::now();
        let paint_ms = applied.paint_ms;
        let find_ms = t0.elapsed().as_secs_f64() * 1e3 - paint_ms;
        // Slots the piece rewrote in the pool (-1: all), for the benchmarks.
        let slots = match &applied.changed {
            Changed::Nodes(v) => v.len() as i64,
            Changed::All => -1,
        };
        let t1 = Instant::now();
        self.doc.pool.update(self.doc.engine.as_ref(), &applied.changed);
        let pack_ms = find_ms + t1.elapsed().as_secs_f64() * 1e3;
        let t2 = Instant::now();
        let changed_any = !matches!(&applied.changed, Changed::Nodes(v) if v.is_empty());
        let mut entry = None;
        if finish {
            let o = self.open.take().expect("a stroke is open");
            if applied.recorded {
                entry = Some(Entry { id: (o.client, o.seq), camera: o.camera, stroke: o.stroke, settings: o.settings });
            }
        }
        let logged = entry.is_some();
        if let Some(e) = entry {
            self.shared.meta().log.push(e);
        }
        let bytes = self.changed(client, seq, changed_any || logged);
        let encode_ms = t2.elapsed().as_secs_f64() * 1e3;
        if finish {
            self.release_deferred();
        }
        let rev = self.shared.meta().revision;
        Ok(json!({
            "added": applied.added, "removed": applied.removed, "pixels": applied.pixels, "revision": rev,
            "paint_ms": paint_ms, "find_ms": find_ms, "pack_ms": pack_ms, "encode_ms": encode_ms, "bytes": bytes, "slots": slots,
            "logged": logged, "warning": applied.warning,
        }))
    }

    fn one_shot(&mut self, client: u64, mut req: PageRequest, reply: &mpsc::UnboundedSender<Out>) -> Vec<Reply> {
        let seq = req.seq;
        let Some(stroke) = req.stroke.as_mut() else {
            return vec![Reply {
                to: reply.clone(),
                body: ack(seq, false, Some("stroke: needs camera and stroke".into()), json!({})),
            }];
        };
        if stroke.points.is_empty() {
            return vec![Reply {
                to: reply.clone(),
                body: ack(seq, false, Some("stroke.points: empty".into()), json!({})),
            }];
        }
        let points = std::mem::take(&mut stroke.points);
        let mut r = self.begin(client, req, reply);
        if r.first().is_some_and(|r| r.body["ok"] != true) {
            return r;
        }
        r.clear();
        let mut last = Ok(json!({}));
        let chunks: Vec<&[StrokePoint]> = points.chunks(ONE_SHOT_PIECE).collect();
        for (i, c) in chunks.iter().enumerate() {
            if self.shared.cancel.swap(0, Ordering::AcqRel) == client {
                return self.cancel(client, seq, reply);
            }
            last = self.piece(client, seq, c.to_vec(), i + 1 == chunks.len());
            if last.is_err() {
                break;
            }
        }
        vec![Reply {
            to: reply.clone(),
            body: match last {
                Ok(extra) => ack(seq, true, extra["warning"].as_str().map(String::from), extra),
                Err(e) => ack(seq, false, Some(e), json!({})),
            },
        }]
    }

    fn cancel(&mut self, client: u64, seq: u64, reply: &mpsc::UnboundedSender<Out>) -> Vec<Reply> {
        self.shared.cancel.store(0, Ordering::Release);
        // A stroke still waiting to begin is dropped with its points.
        let before = self.deferred.len();
        self.deferred.retain(|j| {
            !matches!(j, Job::Page { client: c, req, .. } if *c == client && matches!(req.kind.as_str(), "begin" | "points" | "end" | "stroke"))
        });
        let dropped = before != self.deferred.len();
        if self.open.as_ref().is_some_and(|o| o.client == client) {
            self.cancel_open();
            return vec![Reply { to: reply.clone(), body: ack(seq, true, None, json!({"cancelled": true})) }];
        }
        vec![Reply {
            to: reply.clone(),
            body: ack(seq, dropped, (!dropped).then(|| "cancel: no stroke is being painted".into()), json!({})),
        }]
    }

    fn cancel_open(&mut self) {
        if self.open.take().is_some() {
            let c = self.doc.engine.cancel_stroke().unwrap_or(Changed::All);
            self.doc.pool.update(self.doc.engine.as_ref(), &c);
            self.changed(0, 0, false);
            self.release_deferred();
        }
    }

    /// Ends the open stroke (its owner left, timed out, or shutdown).
    fn end_open(&mut self) {
        if let Some(o) = &self.open {
            let (client, seq) = (o.client, o.seq);
            let _ = self.piece(client, seq, Vec::new(), true);
        }
    }

    fn expire_open_stroke(&mut self) {
        if self.open.as_ref().is_some_and(|o| o.last_activity.elapsed() > OPEN_STROKE_TIMEOUT)
            && !self.deferred.is_empty()
        {
            self.end_open();
        }
    }

    fn release_deferred(&mut self) {
        // Jobs that waited run before anything newer, in their order.
        while let Some(j) = self.deferred.pop_back() {
            self.ahead.push_front(j);
        }
    }

    fn undo_redo(&mut self, client: u64, req: PageRequest, reply: &mpsc::UnboundedSender<Out>) -> Vec<Reply> {
        let seq = req.seq;
        if self.open.as_ref().is_some_and(|o| o.client == client) {
            self.end_open();
        }
        let undo = req.kind == "undo";
        let changed = if undo { self.doc.engine.undo() } else { self.doc.engine.redo() };
        let Some(changed) = changed else {
            return vec![Reply {
                to: reply.clone(),
                body: ack(seq, false, Some(format!("nothing to {}", req.kind)), json!({})),
            }];
        };
        let which = {
            let mut m = self.shared.meta();
            let log = &mut m.log;
            if undo {
                log.entries.pop_back().map(|e| {
                    let id = e.id;
                    log.undone.push(e);
                    id
                })
            } else {
                log.undone.pop().map(|e| {
                    let id = e.id;
                    log.entries.push_back(e);
                    id
                })
            }
        };
        self.doc.pool.update(self.doc.engine.as_ref(), &changed);
        self.changed(client, seq, true);
        let rev = self.shared.meta().revision;
        vec![Reply {
            to: reply.clone(),
            body: ack(
                seq,
                true,
                None,
                json!({"revision": rev, "stroke": which.map(|(c, s)| json!({"client": c, "seq": s}))}),
            ),
        }]
    }

    fn lookup(&mut self, req: &PageRequest) -> serde_json::Value {
        let seq = req.seq;
        let Some(p) = req.point else {
            return ack(seq, false, Some("lookup: needs a point".into()), json!({}));
        };
        if p.iter().chain(req.normal.iter().flatten()).any(|v| !v.is_finite()) {
            return ack(seq, false, Some("lookup: point and normal must be finite".into()), json!({}));
        }
        let channels = self.doc.engine.channels();
        let name = req.channel.clone().unwrap_or_else(|| channels.first().map_or(String::new(), |c| c.name.clone()));
        let Some(i) = channels.iter().position(|c| c.name == name) else {
            return ack(seq, false, Some(format!("lookup: no channel {name:?}")), json!({}));
        };
        let v = self.doc.engine.sample(p, req.normal, i);
        ack(seq, true, None, json!({"channel": name, "value": v, "kind": channels[i].kind}))
    }

    fn add_channel(&mut self, req: &PageRequest) -> serde_json::Value {
        let seq = req.seq;
        let Some(spec) = &req.spec else {
            return ack(seq, false, Some("add_channel: needs a spec NAME:TYPE[=DEFAULT]".into()), json!({}));
        };
        if let Err(e) = self.doc.engine.add_channel(spec) {
            return ack(seq, false, Some(e), json!({}));
        }
        self.reset_document("a channel was added");
        ack(seq, true, None, json!({"channels": self.doc.engine.channels()}))
    }

    fn bake(&mut self, seq: u64) -> serde_json::Value {
        if let Err(e) = self.doc.engine.bake() {
            return ack(seq, false, Some(e), json!({}));
        }
        self.reset_document("the octex was baked from the model's texture");
        ack(seq, true, None, json!({}))
    }

    /// After the octex changed wholesale (channels, bake): a new pool, the pages reload.
    fn reset_document(&mut self, why: &str) {
        self.doc.pool = GpuPool::with_max_rows(self.doc.engine.as_ref(), self.shared.limits.max_texture_rows);
        self.shared.meta().log.reset(why);
        self.changed(0, 0, true);
        let _ = self.shared.tx.send(text(json!({"type": "reload"})));
    }

    /// Sends the pool's changes to every page, bumps the revision when `revision` (a change
    /// of the document), refreshes the status; returns the bytes sent.
    fn changed(&mut self, client: u64, seq: u64, revision: bool) -> usize {
        let rev = {
            let mut m = self.shared.meta();
            if revision {
                m.revision += 1;
                m.last_change = Instant::now();
                let at = m.last_change;
                m.first_unsaved.get_or_insert(at);
            }
            m.revision
        };
        let msgs = self.doc.pool.take_messages(json!({"revision": rev, "client": client, "seq": seq}), false);
        let bytes = msgs.iter().map(Vec::len).sum();
        for m in msgs {
            let _ = self.shared.tx.send(Out::Binary(m.into()));
        }
        self.publish_status();
        self.dirty = true;
        bytes
    }

    fn publish_status(&mut self) {
        let s = self.doc.engine.stats();
        let (can_undo, can_redo) = self.doc.engine.history();
        let status = json!({
            "nodes": s.nodes,
            "leaves": s.leaves,
            "memory_bytes": s.memory_bytes,
            "gpu_bytes": self.doc.pool.gpu_bytes(),
            "cut_depth": self.doc.pool.cut_depth(),
            "max_depth": s.max_depth,
            "can_undo": can_undo,
            "can_redo": can_redo,
            "can_bake": self.doc.engine.can_bake(),
            "stroke_open": self.open.as_ref().map(|o| o.client),
            "channels": self.doc.engine.channels().len(),
            "undo_bytes": s.undo_bytes,
            "undo_steps": s.undo_steps,
        });
        let mut m = self.shared.meta();
        let log_bytes = m.log.allocated_bytes();
        m.status = status;
        if let Some(o) = m.status.as_object_mut() {
            o.insert("log_bytes".into(), json!(log_bytes));
        }
        let msg = m.status().to_string();
        drop(m);
        let _ = self.shared.tx.send(Out::Text(msg.into()));
    }

    fn publish_snapshot(&mut self) {
        let snap = self.doc.engine.snapshot();
        let rev = match &self.open {
            Some(o) => o.revision,
            None => self.shared.meta().revision,
        };
        self.shared.meta().snapshot = Some((rev, snap));
    }

    /// Puts the engine's background work in place when it is done (not while a stroke is
    /// open) and sends the pages what changed.
    fn poll_background(&mut self) {
        if self.open.is_some() {
            return;
        }
        if let Some(changed) = self.doc.engine.poll() {
            self.doc.pool.update(self.doc.engine.as_ref(), &changed);
            // Not a change of the document (the same lookups, the same saved bytes).
            self.changed(0, 0, false);
        }
    }

    /// How long to wait for a job before idle-time work: none after a change, a little while
    /// the engine works in the background (a compaction to put in place), else a while.
    fn wait_ms(&self) -> u64 {
        if self.dirty {
            0
        } else if self.doc.engine.poll_pending() {
            20
        } else {
            500
        }
    }

    /// Idle-time work: a background compaction put in place (the pages get every slot
    /// again), the next undo step's copy, statistics, a snapshot for saves.
    fn idle(&mut self) {
        self.poll_background();
        self.doc.engine.idle();
        self.publish_snapshot();
        self.publish_status();
        self.dirty = false;
    }
}

fn text(v: serde_json::Value) -> Out {
    Out::Text(v.to_string().into())
}

/// Checks one request's stroke-free fields the painter relies on (used by the parser).
pub(crate) fn check_points(points: &[StrokePoint]) -> Result<(), String> {
    if points.len() > crate::engine::MAX_STROKE_POINTS {
        return Err(format!("points: more than {} points", crate::engine::MAX_STROKE_POINTS));
    }
    for (i, p) in points.iter().enumerate() {
        if !(p.x.is_finite() && p.y.is_finite() && (0.0..=1.0).contains(&p.pressure)) {
            return Err(format!("points[{i}]: expected finite [x, y] or [x, y, pressure 0..1]"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(k: u64, points: usize) -> Entry {
        Entry {
            id: (1, k),
            camera: Camera::new(glam::Vec3::Z * 3.0, glam::Vec3::ZERO, glam::Vec3::Y, 64, 64),
            stroke: Stroke {
                brush: octex::paint::Brush::default(),
                points: vec![StrokePoint { x: k as f32, y: 1.0, pressure: 1.0 }; points],
                mirror: None,
                pieces: Vec::new(),
            },
            settings: Settings::default(),
        }
    }

    /// Issue 10 item 3: the stroke log grew without bound. It keeps at most MAX_LOG_POINTS
    /// points (dropping the oldest strokes, and saying so instead of giving a script that
    /// would not replay to the file).
    #[test]
    fn the_stroke_log_is_bounded_and_says_when_it_dropped_strokes() {
        let mut log = Log::default();
        let per = MAX_LOG_POINTS / 4 + 1;
        let pushed = 12u64;
        for k in 0..pushed {
            log.push(entry(k, per));
            let held: usize = log.entries.iter().map(|e| e.stroke.points.len()).sum();
            assert!(held <= MAX_LOG_POINTS, "{held} points held after {k} strokes");
            assert_eq!(held, log.points, "the running count agrees with the entries");
        }
        assert_eq!(log.dropped + log.entries.len(), pushed as usize, "every stroke is held or counted as dropped");
        assert!(log.dropped > 0);
        // The newest strokes are the ones kept, in order.
        let ids: Vec<u64> = log.entries.iter().map(|e| e.id.1).collect();
        let want: Vec<u64> = (pushed - ids.len() as u64..pushed).collect();
        assert_eq!(ids, want);
        let e = log.script().unwrap_err();
        assert!(e.contains("dropped"), "{e}");
    }

    /// The soak's RSS crept by about 0.1 MiB/s: the log of a long session of small strokes
    /// (a few points each, so never near MAX_LOG_POINTS) grew by its entries. It keeps at
    /// most MAX_LOG_BYTES, counted from the entries themselves.
    #[test]
    fn the_stroke_log_of_many_small_strokes_is_bounded_in_bytes() {
        let mut log = Log::default();
        let per = std::mem::size_of::<Entry>() + std::mem::size_of::<StrokePoint>();
        let pushed = (2 * MAX_LOG_BYTES / per) as u64;
        for k in 0..pushed {
            log.push(entry(k, 1));
            if k % 1000 == 999 {
                // An undo now and then: undone entries count until the next push drops them.
                if let Some(e) = log.entries.pop_back() {
                    log.undone.push(e);
                }
            }
        }
        let recount: usize =
            log.entries.iter().chain(&log.undone).map(|e| std::mem::size_of::<Entry>() + entry_heap_bytes(e)).sum();
        assert_eq!(log.bytes(), recount, "the running count agrees with the entries");
        assert!(log.bytes() <= MAX_LOG_BYTES, "{} bytes held", log.bytes());
        assert!(log.allocated_bytes() >= log.bytes());
        assert!(log.bytes() > MAX_LOG_BYTES / 2, "the log keeps what it may: {} bytes", log.bytes());
        assert!(log.dropped > 0);
        assert!(log.script().unwrap_err().contains("dropped"));
    }

    #[test]
    fn a_short_log_gives_a_script_of_every_stroke() {
        let mut log = Log::default();
        for k in 0..3 {
            log.push(entry(k, 2));
        }
        let v = log.script().unwrap();
        assert_eq!(v["views"][0]["strokes"].as_array().map(Vec::len), Some(3), "{v}");
    }
}
