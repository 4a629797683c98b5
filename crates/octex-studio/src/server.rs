//! The HTTP and WebSocket server.
//!
//! Routes: `GET /` and the embedded assets; `GET /ws` (the WebSocket); `GET /api/status`;
//! `GET /api/script` (the strokes applied since start, as an `octex paint` script);
//! `POST /api/open?name=FILE.ext` (a model's bytes, at most [`Limits::max_upload`]).
//!
//! WebSocket, page → server (text, JSON): `{"type":"stroke","seq":N,"camera":{..},
//! "stroke":{..},"settings":{..}}`, `{"type":"undo"|"redo"|"save"|"status","seq":N}`.
//! Server → page: text `hello`, `ack` (`seq`, `ok`, `error`, server timings), `status`,
//! `reload` (another model was opened); binary `OXMS` (the mesh) and `OXPL` (GPU pool rows,
//! see [`crate::gpu`]). On connecting a page gets hello, the mesh and the whole pool, taken
//! under the same lock as its subscription to updates, so it never misses or reorders one.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use axum::body::Bytes;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{DefaultBodyLimit, Query, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::serve::ListenerExt;
use axum::Router;
use serde::Deserialize;
use serde_json::json;
use tokio::sync::broadcast;

use crate::engine::{Camera, Engine, Settings, Stroke};
use crate::gpu::GpuPool;
use crate::{security, Config, Error, Limits};

/// Magic of a mesh message ("OXMS").
pub const MESH_MAGIC: u32 = u32::from_le_bytes(*b"OXMS");

#[derive(Clone, Debug)]
enum Out {
    Text(Arc<str>),
    Binary(Bytes),
}

struct Entry {
    camera: Camera,
    stroke: Stroke,
    settings: Settings,
}

struct Doc {
    engine: Box<dyn Engine>,
    pool: GpuPool,
    model: String,
    otx: PathBuf,
    revision: u64,
    saved_revision: u64,
    first_unsaved: Option<Instant>,
    last_change: Instant,
    save_error: Option<String>,
    log: Vec<Entry>,
    undone: Vec<Entry>,
    generation: u64,
}

struct Shared {
    port: u16,
    limits: Limits,
    upload_dir: PathBuf,
    doc: Mutex<Doc>,
    /// Held while a file is written outside the document lock ([`save_unlocked`]): one save
    /// at a time, so an older copy never lands after a newer one.
    saving: Mutex<()>,
    tx: broadcast::Sender<Out>,
    next_client: std::sync::atomic::AtomicU64,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Doc> {
        // A panic while painting is a bug; the document is still the last consistent one.
        self.doc.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl Doc {
    fn open(model: &str, otx: &Path, force: bool) -> Result<Doc, Error> {
        let engine = crate::open_engine(model, otx, force)?;
        if !otx.exists() {
            engine.save(otx).map_err(Error::Open)?;
        }
        let pool = GpuPool::new(engine.as_ref());
        Ok(Doc {
            engine,
            pool,
            model: model.into(),
            otx: otx.into(),
            revision: 0,
            saved_revision: 0,
            first_unsaved: None,
            last_change: Instant::now(),
            save_error: None,
            log: Vec::new(),
            undone: Vec::new(),
            generation: 0,
        })
    }

    fn status(&self) -> serde_json::Value {
        let s = self.engine.stats();
        let (can_undo, can_redo) = self.engine.history();
        json!({
            "type": "status",
            "revision": self.revision,
            "saved": self.revision == self.saved_revision,
            "save_error": self.save_error,
            "nodes": s.nodes,
            "leaves": s.leaves,
            "memory_bytes": s.memory_bytes,
            "gpu_bytes": self.pool.gpu_bytes(),
            "can_undo": can_undo,
            "can_redo": can_redo,
            "model": self.model,
            "octex": self.otx.display().to_string(),
        })
    }

    fn changed(&mut self) {
        self.revision += 1;
        self.last_change = Instant::now();
        self.first_unsaved.get_or_insert(self.last_change);
    }

    fn save(&mut self) -> Result<(), String> {
        let r = self.engine.save(&self.otx);
        match &r {
            Ok(()) => {
                self.saved_revision = self.revision;
                self.first_unsaved = None;
                self.save_error = None;
            }
            Err(e) => self.save_error = Some(e.clone()),
        }
        r
    }

    fn mesh_message(&self) -> Vec<u8> {
        let m = self.engine.mesh();
        let (root_min, root_size) = self.engine.root_cell();
        let header = json!({
            "kind": "mesh",
            "vertices": m.positions.len() / 3,
            "triangles": m.indices.len() / 3,
            "root_min": root_min,
            "root_size": root_size,
            "channels": self.engine.channels(),
            "settings": self.engine.settings(),
            "model": self.model,
        });
        let mut j = serde_json::to_vec(&header).unwrap_or_default();
        while j.len() % 4 != 0 {
            j.push(b' ');
        }
        let mut out = Vec::with_capacity(8 + j.len() + 4 * (2 * m.positions.len() + m.indices.len()));
        out.extend_from_slice(&MESH_MAGIC.to_le_bytes());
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

    /// The strokes applied since start (and not undone) as one `octex paint` script, or why
    /// they cannot be one (a script has one `settings` for all its strokes).
    fn script(&self) -> Result<serde_json::Value, String> {
        if self.log.windows(2).any(|w| w[0].settings != w[1].settings) {
            return Err("the settings changed between strokes: one script cannot hold them".into());
        }
        let mut views: Vec<serde_json::Value> = Vec::new();
        let mut last_cam: Option<&Camera> = None;
        for e in &self.log {
            if last_cam != Some(&e.camera) {
                views.push(json!({"camera": e.camera, "strokes": []}));
                last_cam = Some(&e.camera);
            }
            if let Some(s) = views.last_mut().and_then(|v| v["strokes"].as_array_mut()) {
                s.push(serde_json::to_value(&e.stroke).unwrap_or_default());
            }
        }
        let settings = self.log.last().map(|e| e.settings.clone()).unwrap_or_default();
        Ok(json!({"views": views, "settings": settings}))
    }
}

/// A bound, not yet serving, studio.
pub struct Bound {
    listener: tokio::net::TcpListener,
    addr: SocketAddr,
    shared: Arc<Shared>,
}

/// Opens the files and binds `127.0.0.1:port`.
///
/// # Errors
/// When the model or octex cannot be opened or the port bound.
pub async fn bind(config: Config) -> Result<Bound, Error> {
    let listener = tokio::net::TcpListener::bind(("127.0.0.1", config.port)).await?;
    let addr = listener.local_addr()?;
    let otx = config.octex.clone();
    let model = config.model.clone();
    let force = config.force;
    let doc = tokio::task::spawn_blocking(move || Doc::open(&model, &otx, force))
        .await
        .map_err(|e| Error::Open(e.to_string()))??;
    let upload_dir = match config.octex.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let (tx, _) = broadcast::channel(256);
    let shared = Arc::new(Shared {
        port: addr.port(),
        limits: config.limits,
        upload_dir,
        doc: Mutex::new(doc),
        saving: Mutex::new(()),
        tx,
        next_client: 1.into(),
    });
    Ok(Bound { listener, addr, shared })
}

impl Bound {
    /// The bound address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// `http://127.0.0.1:PORT/`.
    pub fn url(&self) -> String {
        format!("http://127.0.0.1:{}/", self.addr.port())
    }

    /// Serves forever (autosave included).
    ///
    /// # Errors
    /// When accepting fails.
    pub async fn serve(self) -> Result<(), Error> {
        self.serve_with_shutdown(std::future::pending()).await
    }

    /// Serves until Ctrl+C, then saves unsaved changes.
    ///
    /// # Errors
    /// When accepting fails or the final save fails.
    pub async fn serve_until_ctrl_c(self) -> Result<(), Error> {
        let shared = self.shared.clone();
        self.serve_with_shutdown(async {
            let _ = tokio::signal::ctrl_c().await;
        })
        .await?;
        tokio::task::spawn_blocking(move || {
            // After any save in progress (lock order: saving, then the document).
            let _one_at_a_time = shared.saving.lock().unwrap_or_else(|p| p.into_inner());
            let mut d = shared.lock();
            if d.revision != d.saved_revision {
                d.save().map_err(Error::Open)?;
            }
            Ok(())
        })
        .await
        .map_err(|e| Error::Open(e.to_string()))?
    }

    async fn serve_with_shutdown(
        self,
        shutdown: impl std::future::Future<Output = ()> + Send + 'static,
    ) -> Result<(), Error> {
        let shared = self.shared.clone();
        let autosave = tokio::spawn(autosave_loop(shared.clone()));
        let app = router(shared);
        // Small WebSocket frames (an ack, then the pool update) must not wait for the
        // page's delayed ACK (Nagle's algorithm: 40 ms stalls on localhost).
        let listener = self.listener.tap_io(|tcp| {
            let _ = tcp.set_nodelay(true);
        });
        let r = axum::serve(listener, app).with_graceful_shutdown(shutdown).await;
        autosave.abort();
        r.map_err(Error::Io)
    }
}

fn router(shared: Arc<Shared>) -> Router {
    let max_upload = shared.limits.max_upload;
    Router::new()
        .route("/ws", get(ws_handler))
        .route("/api/status", get(status_handler))
        .route("/api/script", get(script_handler))
        .route("/api/open", post(open_handler).layer(DefaultBodyLimit::max(max_upload)))
        .fallback(get(asset_handler))
        .layer(middleware::from_fn_with_state(shared.clone(), guard))
        .with_state(shared)
}

fn refuse(status: StatusCode, msg: String) -> Response {
    (status, [(header::CONTENT_TYPE, "text/plain; charset=utf-8")], msg).into_response()
}

/// Host/Origin check on every request; state-changing ones (POST, WebSocket) need an Origin.
async fn guard(State(shared): State<Arc<Shared>>, req: Request, next: Next) -> Response {
    let need_origin = req.method() != axum::http::Method::GET || req.uri().path() == "/ws";
    if let Err(msg) = security::check(req.headers(), shared.port, need_origin) {
        return refuse(StatusCode::FORBIDDEN, msg);
    }
    let mut resp = next.run(req).await;
    let h = resp.headers_mut();
    h.insert("x-frame-options", HeaderValue::from_static("DENY"));
    h.insert("x-content-type-options", HeaderValue::from_static("nosniff"));
    h.insert("cache-control", HeaderValue::from_static("no-store"));
    let csp = format!(
        "default-src 'self'; connect-src 'self' ws://127.0.0.1:{p} ws://localhost:{p}; \
         img-src 'self' data: blob:; style-src 'self' 'unsafe-inline'; frame-ancestors 'none'",
        p = shared.port
    );
    if let Ok(v) = HeaderValue::from_str(&csp) {
        h.insert("content-security-policy", v);
    }
    resp
}

async fn asset_handler(uri: axum::http::Uri) -> Response {
    let path = match uri.path() {
        "/" => "/index.html",
        p => p,
    };
    match crate::assets::ASSETS.iter().find(|(p, _, _)| *p == path) {
        Some((_, mime, bytes)) => ([(header::CONTENT_TYPE, *mime)], *bytes).into_response(),
        None if path == "/index.html" => (
            [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
            "<!doctype html><p>The studio's front end was not built into this binary \
             (web/dist is missing): run <code>npm ci && npm run build</code> in web/ and rebuild.",
        )
            .into_response(),
        None => refuse(StatusCode::NOT_FOUND, format!("{path}: not found")),
    }
}

async fn status_handler(State(shared): State<Arc<Shared>>) -> Response {
    let s = shared.lock().status();
    axum::Json(s).into_response()
}

async fn script_handler(State(shared): State<Arc<Shared>>) -> Response {
    match shared.lock().script() {
        Ok(s) => axum::Json(s).into_response(),
        Err(e) => refuse(StatusCode::CONFLICT, e),
    }
}

#[derive(Deserialize)]
struct OpenQuery {
    name: String,
}

/// Model extensions the page may upload.
const UPLOAD_EXTENSIONS: &[&str] = &["obj", "ply", "stl", "off", "gltf", "glb"];

/// Reduces an uploaded file name to a safe stem and extension: letters, digits, `-` and `_`
/// only, so that it can only name a file inside the upload directory.
fn safe_name(name: &str) -> Option<(String, String)> {
    let base = name.rsplit(['/', '\\']).next()?;
    let (stem, ext) = base.rsplit_once('.')?;
    let ext = ext.to_ascii_lowercase();
    if !UPLOAD_EXTENSIONS.contains(&ext.as_str()) {
        return None;
    }
    let stem: String = stem
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' })
        .take(64)
        .collect();
    if stem.is_empty() {
        return None;
    }
    Some((stem, ext))
}

async fn open_handler(State(shared): State<Arc<Shared>>, Query(q): Query<OpenQuery>, body: Bytes) -> Response {
    let Some((stem, ext)) = safe_name(&q.name) else {
        return refuse(
            StatusCode::BAD_REQUEST,
            format!("{}: expected a model file ({})", q.name, UPLOAD_EXTENSIONS.join(", ")),
        );
    };
    let sh = shared.clone();
    let r = tokio::task::spawn_blocking(move || -> Result<serde_json::Value, String> {
        // The model is written beside the starting .otx, never over a different file.
        let mut model = sh.upload_dir.join(format!("{stem}.{ext}"));
        let mut n = 1;
        while model.exists() && std::fs::read(&model).map(|b| b != body[..]).unwrap_or(true) {
            model = sh.upload_dir.join(format!("{stem}-{n}.{ext}"));
            n += 1;
            if n > 100 {
                return Err("too many uploads of that name".into());
            }
        }
        let otx = model.with_extension("otx");
        if !model.exists() {
            let tmp = model.with_extension(format!("{ext}.part"));
            std::fs::write(&tmp, &body)
                .and_then(|_| std::fs::rename(&tmp, &model))
                .map_err(|e| format!("{}: {e}", model.display()))?;
        }
        let spec = model.to_string_lossy().into_owned();
        let new = Doc::open(&spec, &otx, false).map_err(|e| e.to_string())?;
        // After any save in progress (lock order: saving, then the document).
        let _one_at_a_time = sh.saving.lock().unwrap_or_else(|p| p.into_inner());
        let mut d = sh.lock();
        if d.revision != d.saved_revision {
            let _ = d.save();
        }
        let generation = d.generation + 1;
        *d = new;
        d.generation = generation;
        let _ = sh.tx.send(Out::Text(json!({"type": "reload"}).to_string().into()));
        Ok(d.status())
    })
    .await;
    match r {
        Ok(Ok(s)) => axum::Json(s).into_response(),
        Ok(Err(e)) => refuse(StatusCode::UNPROCESSABLE_ENTITY, e),
        Err(e) => refuse(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
    }
}

async fn ws_handler(State(shared): State<Arc<Shared>>, _headers: HeaderMap, ws: WebSocketUpgrade) -> Response {
    let limit = shared.limits.max_message;
    ws.max_message_size(limit).max_frame_size(limit).on_upgrade(move |s| client(shared, s))
}

/// One request a page sends over the WebSocket (text frames; see web/README.md).
#[derive(Debug, Clone, Deserialize)]
pub struct PageRequest {
    /// `stroke`, `undo`, `redo`, `save`, `status` or `view`.
    #[serde(rename = "type")]
    pub kind: String,
    /// The page's sequence number, echoed in the ack.
    #[serde(default)]
    pub seq: u64,
    /// The camera of a `stroke` or `view`.
    pub camera: Option<Camera>,
    /// The stroke of a `stroke`.
    pub stroke: Option<Stroke>,
    /// Settings of a `stroke` (the document's when absent).
    pub settings: Option<Settings>,
}

/// Parses one WebSocket text message into a [`PageRequest`] (the server's only parser of page
/// input; public so that fuzzing and tests reach it without a server).
///
/// # Errors
/// `bad request: ...` with serde's message for malformed JSON or fields.
pub fn parse_request(text: &str) -> Result<PageRequest, String> {
    serde_json::from_str(text).map_err(|e| format!("bad request: {e}"))
}

async fn client(shared: Arc<Shared>, mut socket: WebSocket) {
    let id = shared.next_client.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    // Subscribe and snapshot under one lock: nothing is missed or seen twice.
    let (mut rx, first) = {
        let sh = shared.clone();
        let r = tokio::task::spawn_blocking(move || {
            let mut d = sh.lock();
            let rx = sh.tx.subscribe();
            let hello = json!({"type": "hello", "client": id, "revision": d.revision}).to_string();
            let status = d.status().to_string();
            let mesh = d.mesh_message();
            let rev = d.revision;
            let pool = d.pool.take_message(json!({"revision": rev}), true);
            (
                rx,
                vec![
                    Out::Text(hello.into()),
                    Out::Binary(mesh.into()),
                    Out::Binary(pool.into()),
                    Out::Text(status.into()),
                ],
            )
        })
        .await;
        match r {
            Ok(v) => v,
            Err(_) => return,
        }
    };
    for m in first {
        if send(&mut socket, m).await.is_err() {
            return;
        }
    }
    loop {
        tokio::select! {
            incoming = socket.recv() => {
                let msg = match incoming {
                    Some(Ok(m)) => m,
                    // Over-limit messages end here: tungstenite refuses them and closes.
                    _ => return,
                };
                let text = match msg {
                    Message::Text(t) => t.to_string(),
                    Message::Close(_) => return,
                    Message::Binary(_) => {
                        let _ = send(&mut socket, Out::Text(json!({"type":"ack","ok":false,"error":"binary messages are not accepted"}).to_string().into())).await;
                        continue;
                    }
                    _ => continue,
                };
                let sh = shared.clone();
                let reply = tokio::task::spawn_blocking(move || handle(&sh, id, &text)).await;
                let reply = reply.unwrap_or_else(|e| json!({"type":"ack","ok":false,"error":e.to_string()}));
                let changed = reply["revision"].is_u64() && reply["ok"] == true;
                if send(&mut socket, Out::Text(reply.to_string().into())).await.is_err() {
                    return;
                }
                if changed {
                    // After the update went out: caches for the next stroke, full statistics.
                    let sh = shared.clone();
                    tokio::task::spawn_blocking(move || {
                        let mut d = sh.lock();
                        d.engine.idle();
                        let _ = sh.tx.send(Out::Text(d.status().to_string().into()));
                    });
                }
            }
            out = rx.recv() => {
                match out {
                    Ok(m) => if send(&mut socket, m).await.is_err() { return },
                    // Fell behind: close, the page reconnects and resynchronises.
                    Err(_) => return,
                }
            }
        }
    }
}

async fn send(socket: &mut WebSocket, m: Out) -> Result<(), axum::Error> {
    match m {
        Out::Text(t) => socket.send(Message::Text(t.to_string().into())).await,
        Out::Binary(b) => socket.send(Message::Binary(b)).await,
    }
}

fn broadcast_change(shared: &Shared, d: &mut Doc, client: u64, seq: u64) {
    let rev = d.revision;
    let msg = d.pool.take_message(json!({"revision": rev, "client": client, "seq": seq}), false);
    let _ = shared.tx.send(Out::Binary(msg.into()));
    let _ = shared.tx.send(Out::Text(d.status().to_string().into()));
}

fn handle(shared: &Shared, client: u64, text: &str) -> serde_json::Value {
    let req = match parse_request(text) {
        Ok(r) => r,
        Err(e) => return json!({"type":"ack","ok":false,"error":e}),
    };
    let seq = req.seq;
    let ack = |ok: bool, error: Option<String>, extra: serde_json::Value| {
        let mut v = json!({"type":"ack","seq":seq,"ok":ok,"error":error});
        if let (Some(o), serde_json::Value::Object(e)) = (v.as_object_mut(), extra) {
            o.extend(e);
        }
        v
    };
    let mut d = shared.lock();
    match req.kind.as_str() {
        "stroke" => {
            let (Some(camera), Some(stroke)) = (req.camera, req.stroke) else {
                return ack(false, Some("stroke: needs camera and stroke".into()), json!({}));
            };
            let settings = req.settings.unwrap_or_default();
            let t0 = Instant::now();
            let applied = match d.engine.apply_stroke(&camera, &stroke, &settings) {
                Ok(a) => a,
                Err(e) => return ack(false, Some(e), json!({})),
            };
            let paint_ms = applied.paint_ms;
            let find_ms = t0.elapsed().as_secs_f64() * 1e3 - paint_ms;
            let t1 = Instant::now();
            let Doc { engine, pool, .. } = &mut *d;
            pool.update(engine.as_ref(), &applied.changed);
            let pack_ms = find_ms + t1.elapsed().as_secs_f64() * 1e3;
            d.log.push(Entry { camera, stroke, settings });
            d.undone.clear();
            d.changed();
            let t2 = Instant::now();
            broadcast_change(shared, &mut d, client, seq);
            let encode_ms = t2.elapsed().as_secs_f64() * 1e3;
            ack(
                true,
                applied.warning,
                json!({"added": applied.added, "removed": applied.removed, "revision": d.revision,
                       "paint_ms": paint_ms, "pack_ms": pack_ms, "encode_ms": encode_ms}),
            )
        }
        "undo" | "redo" => {
            let undo = req.kind == "undo";
            let changed = if undo { d.engine.undo() } else { d.engine.redo() };
            let Some(changed) = changed else {
                return ack(false, Some(format!("nothing to {}", req.kind)), json!({}));
            };
            if undo {
                if let Some(e) = d.log.pop() {
                    d.undone.push(e);
                }
            } else if let Some(e) = d.undone.pop() {
                d.log.push(e);
            }
            let Doc { engine, pool, .. } = &mut *d;
            pool.update(engine.as_ref(), &changed);
            d.changed();
            broadcast_change(shared, &mut d, client, seq);
            ack(true, None, json!({"revision": d.revision}))
        }
        "save" => {
            drop(d);
            let r = save_unlocked(shared);
            let d = shared.lock();
            let _ = shared.tx.send(Out::Text(d.status().to_string().into()));
            match r {
                Ok(()) => ack(true, None, json!({"path": d.otx.display().to_string()})),
                Err(e) => ack(false, Some(e), json!({})),
            }
        }
        "status" => ack(true, None, d.status()),
        "view" => {
            let Some(camera) = req.camera else {
                return ack(false, Some("view: needs a camera".into()), json!({}));
            };
            match d.engine.prepare_view(&camera) {
                Ok(()) => ack(true, None, json!({})),
                Err(e) => ack(false, Some(e), json!({})),
            }
        }
        other => ack(false, Some(format!("unknown request type {other:?}")), json!({})),
    }
}

/// Saves the document without holding it while the file is written: the octex is
/// snapshotted under the lock (the copy the next undo step takes anyway, so nearly free), then
/// serialized, compressed and written atomically with the lock released, so strokes go on
/// meanwhile (a million-node tree takes about a second to write). The saved revision is the
/// snapshot's; changes made during the write stay unsaved (and due for the next autosave).
fn save_unlocked(shared: &Shared) -> Result<(), String> {
    let _one_at_a_time = shared.saving.lock().unwrap_or_else(|p| p.into_inner());
    let (snapshot, revision, generation, path, started) = {
        let mut d = shared.lock();
        if d.revision == d.saved_revision {
            return Ok(());
        }
        (d.engine.snapshot(), d.revision, d.generation, d.otx.clone(), Instant::now())
    };
    let target = path.clone();
    let r = on_save_thread(move || snapshot.save(&target));
    let mut d = shared.lock();
    if d.generation != generation {
        // Another model was opened meanwhile; its document has its own bookkeeping.
        return r;
    }
    match &r {
        Ok(()) => {
            d.saved_revision = d.saved_revision.max(revision);
            d.save_error = None;
            // Changes since the snapshot are still unsaved: they began at the latest when
            // the snapshot was taken.
            d.first_unsaved = (d.revision != d.saved_revision).then_some(started);
        }
        Err(e) => d.save_error = Some(e.clone()),
    }
    r
}

/// Runs `f` on the save thread: compressing a big tree takes about a second of CPU at a
/// million nodes, spread over every core by default; on one thread of its own it leaves the
/// other cores to the strokes painted and sent meanwhile. Runs `f` here if that thread cannot
/// be started.
fn on_save_thread<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    static POOL: std::sync::OnceLock<Option<rayon::ThreadPool>> = std::sync::OnceLock::new();
    let pool = POOL.get_or_init(|| {
        rayon::ThreadPoolBuilder::new().num_threads(1).thread_name(|_| "octex-save".into()).build().ok()
    });
    match pool {
        Some(p) => p.install(f),
        None => f(),
    }
}

async fn autosave_loop(shared: Arc<Shared>) {
    let mut tick = tokio::time::interval(Duration::from_millis(250));
    loop {
        tick.tick().await;
        let sh = shared.clone();
        let _ = tokio::task::spawn_blocking(move || {
            let due = {
                let d = sh.lock();
                let Some(first) = d.first_unsaved else { return };
                (d.last_change.elapsed() >= sh.limits.autosave_idle || first.elapsed() >= sh.limits.autosave_max_delay)
                    && d.revision != d.saved_revision
            };
            if due {
                let _ = save_unlocked(&sh);
                let d = sh.lock();
                let _ = sh.tx.send(Out::Text(d.status().to_string().into()));
            }
        })
        .await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::{Applied, Changed, ChannelInfo, EngineStats, MeshBuffers, NodeSink, Snapshot};
    use std::sync::mpsc;

    /// The core engine, with snapshots whose save waits for a signal.
    struct SlowSaves {
        inner: Box<dyn Engine>,
        started: mpsc::Sender<()>,
        release: Arc<Mutex<mpsc::Receiver<()>>>,
    }

    struct SlowSnapshot {
        inner: Box<dyn Snapshot>,
        started: mpsc::Sender<()>,
        release: Arc<Mutex<mpsc::Receiver<()>>>,
    }

    impl Snapshot for SlowSnapshot {
        fn save(&self, path: &Path) -> Result<(), String> {
            let _ = self.started.send(());
            let _ = self.release.lock().unwrap().recv();
            self.inner.save(path)
        }
    }

    impl Engine for SlowSaves {
        fn mesh(&self) -> &MeshBuffers {
            self.inner.mesh()
        }
        fn channels(&self) -> Vec<ChannelInfo> {
            self.inner.channels()
        }
        fn root_cell(&self) -> ([f32; 3], f32) {
            self.inner.root_cell()
        }
        fn slot_count(&self) -> u32 {
            self.inner.slot_count()
        }
        fn write_node(&self, slot: u32, sink: &mut dyn NodeSink) -> bool {
            self.inner.write_node(slot, sink)
        }
        fn apply_stroke(&mut self, c: &Camera, s: &Stroke, t: &Settings) -> Result<Applied, String> {
            self.inner.apply_stroke(c, s, t)
        }
        fn prepare_view(&mut self, c: &Camera) -> Result<(), String> {
            self.inner.prepare_view(c)
        }
        fn undo(&mut self) -> Option<Changed> {
            self.inner.undo()
        }
        fn redo(&mut self) -> Option<Changed> {
            self.inner.redo()
        }
        fn settings(&self) -> Settings {
            self.inner.settings()
        }
        fn history(&self) -> (bool, bool) {
            self.inner.history()
        }
        fn save(&self, path: &Path) -> Result<(), String> {
            self.inner.save(path)
        }
        fn snapshot(&mut self) -> Box<dyn Snapshot> {
            Box::new(SlowSnapshot {
                inner: self.inner.snapshot(),
                started: self.started.clone(),
                release: self.release.clone(),
            })
        }
        fn stats(&self) -> EngineStats {
            self.inner.stats()
        }
        fn sample(&self, p: [f32; 3], n: Option<[f32; 3]>, ch: usize) -> [f32; 4] {
            self.inner.sample(p, n, ch)
        }
    }

    fn stroke_request(seq: u64, x: f32) -> String {
        json!({"type": "stroke", "seq": seq,
               "camera": {"eye": [0, 0, 3], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40, "width": 400, "height": 400},
               "stroke": {"color": [1, 0, 0], "radius": 20, "points": [[x, 200]]}})
        .to_string()
    }

    fn shared_on(dir: &Path) -> Arc<Shared> {
        let doc = Doc::open("builtin:sphere", &dir.join("s.otx"), false).unwrap();
        Arc::new(Shared {
            port: 1,
            limits: Limits::default(),
            upload_dir: dir.into(),
            doc: Mutex::new(doc),
            saving: Mutex::new(()),
            tx: broadcast::channel(64).0,
            next_client: 1.into(),
        })
    }

    #[test]
    fn a_view_request_prepares_without_changing_the_document() {
        let dir = tempfile::tempdir().unwrap();
        let shared = shared_on(dir.path());
        let cam =
            json!({"eye": [0, 0, 3], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40, "width": 400, "height": 400});
        let ok = handle(&shared, 1, &json!({"type": "view", "seq": 1, "camera": cam}).to_string());
        assert_eq!(ok["ok"], true, "{ok}");
        assert_eq!(shared.lock().revision, 0);
        let none = handle(&shared, 1, &json!({"type": "view", "seq": 2}).to_string());
        assert_eq!(none["ok"], false);
        let mut bad = cam.clone();
        bad["fov_y"] = json!(0);
        let bad = handle(&shared, 1, &json!({"type": "view", "seq": 3, "camera": bad}).to_string());
        assert_eq!(bad["ok"], false);
        assert!(bad["error"].as_str().unwrap().contains("fov_y"), "{bad}");
    }

    #[test]
    fn strokes_go_on_while_a_save_writes_and_stay_unsaved_after_it() {
        let dir = tempfile::tempdir().unwrap();
        let otx = dir.path().join("s.otx");
        let mut doc = Doc::open("builtin:sphere", &otx, false).unwrap();
        let (started_tx, started) = mpsc::channel();
        let (release, release_rx) = mpsc::channel();
        let inner = std::mem::replace(&mut doc.engine, crate::open_engine("builtin:sphere", &otx, false).unwrap());
        doc.engine = Box::new(SlowSaves { inner, started: started_tx, release: Arc::new(Mutex::new(release_rx)) });
        let shared = Arc::new(Shared {
            port: 1,
            limits: Limits::default(),
            upload_dir: dir.path().into(),
            doc: Mutex::new(doc),
            saving: Mutex::new(()),
            tx: broadcast::channel(64).0,
            next_client: 1.into(),
        });
        assert_eq!(handle(&shared, 1, &stroke_request(1, 180.0))["ok"], true);
        let sh = shared.clone();
        let saver = std::thread::spawn(move || save_unlocked(&sh));
        // The save has its snapshot and is writing: the document is free for strokes.
        started.recv().unwrap();
        let (done_tx, done) = mpsc::channel();
        let sh = shared.clone();
        std::thread::spawn(move || done_tx.send(handle(&sh, 1, &stroke_request(2, 220.0))));
        // (Were the document held during the write, the stroke would wait for the save,
        // which waits for this test: fail instead of hanging.)
        let during = done.recv_timeout(Duration::from_secs(60));
        release.send(()).unwrap();
        let during = during.expect("a stroke waited for the save to finish");
        assert_eq!(during["ok"], true, "{during}");
        saver.join().unwrap().unwrap();
        let d = shared.lock();
        assert_eq!(d.revision, 2);
        assert_eq!(d.saved_revision, 1, "the save holds the state of its snapshot");
        assert!(d.first_unsaved.is_some(), "the stroke made during the save is due for the next autosave");
        drop(d);
        // The file holds the first stroke only.
        let mesh = octex::mesh::builtin("sphere").unwrap();
        let saved = octex::io::load_for(&otx, &mesh, false).unwrap();
        assert!(saved.node_count() > 1);
        release.send(()).unwrap();
        save_unlocked(&shared).unwrap();
        let again = octex::io::load_for(&otx, &mesh, false).unwrap();
        assert!(again.node_count() != saved.node_count() || again != saved);
        assert_eq!(shared.lock().saved_revision, 2);
    }

    #[test]
    fn upload_names_cannot_escape_the_directory() {
        assert_eq!(safe_name("bunny.off"), Some(("bunny".into(), "off".into())));
        assert_eq!(safe_name("../../etc/passwd.obj"), Some(("passwd".into(), "obj".into())));
        assert_eq!(safe_name("a b.OBJ"), Some(("a_b".into(), "obj".into())));
        assert_eq!(safe_name("x.exe"), None);
        assert_eq!(safe_name(".obj"), None);
    }
}
