//! The HTTP and WebSocket server.
//!
//! Routes: `GET /` and the embedded assets; `GET /ws` (the WebSocket); `GET /api/status`;
//! `GET /api/script` (the strokes applied since start, as an `octex paint` script);
//! `POST /api/open?name=FILE.ext` (a model's bytes, at most [`Limits::max_upload`]).
//!
//! WebSocket, page → server (text, JSON), each with a `seq` echoed in its `ack`:
//! `stroke` (camera, stroke, settings: a whole stroke), `begin` (camera, stroke with its first
//! points, settings) / `points` (points) / `end` (points) for a live stroke, `cancel`, `undo`,
//! `redo`, `save`, `status`, `view` (camera: where the camera stopped), `lookup` (point,
//! normal, channel: the eyedropper), `add_channel` (spec), `bake`.
//! Server → page: text `hello`, `ack` (`seq`, `ok`, `error`, and the request's results),
//! `status`, `reload` (the document changed wholesale); binary `OXMS` (the mesh) and `OXPL`
//! (GPU pool texels, see [`crate::gpu`]). On connecting a page gets hello, the mesh and the
//! whole pool, taken by the painter in order with every update, so it never misses or
//! reorders one.
//!
//! Strokes, undo and the rest run on one painter thread (the `painter` module); status, script
//! and save requests are answered here from what the painter published, so they answer at
//! once while a long stroke is painted.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use axum::body::Bytes;
use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade};
use axum::extract::{DefaultBodyLimit, Query, Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::serve::ListenerExt;
use axum::Router;
use serde::Deserialize;
use serde_json::json;
use tokio::sync::{broadcast, mpsc, oneshot};

use crate::engine::{Camera, Engine, Settings, Stroke, StrokePoint};
use crate::painter::{Doc, Job, Meta, Painter};
use crate::{security, Config, Error, Limits};

/// Magic of a mesh message ("OXMS").
pub const MESH_MAGIC: u32 = u32::from_le_bytes(*b"OXMS");

/// WebSocket close code for a message over the limit (RFC 6455: "message too big").
pub const CLOSE_TOO_BIG: u16 = 1009;

/// A message to a page.
#[derive(Clone, Debug)]
pub(crate) enum Out {
    Text(Arc<str>),
    Binary(Bytes),
}

/// Wraps the engine a document opens (tests slow it down or make it panic).
pub type EngineWrap = Box<dyn Fn(Box<dyn Engine>) -> Box<dyn Engine> + Send + Sync>;

pub(crate) struct Shared {
    pub port: u16,
    pub limits: Limits,
    pub upload_dir: PathBuf,
    jobs: Mutex<std::sync::mpsc::Sender<Job>>,
    meta: Mutex<Meta>,
    /// Held while a file is written ([`save_now`]): one save at a time, so an older copy
    /// never lands after a newer one.
    saving: Mutex<()>,
    pub tx: broadcast::Sender<Out>,
    next_client: AtomicU64,
    /// The client whose running stroke should stop at the next piece (0: none).
    pub cancel: AtomicU64,
    pub wrap: EngineWrap,
}

impl Shared {
    pub(crate) fn meta(&self) -> MutexGuard<'_, Meta> {
        // Meta is plain data, consistent after every statement: a panic elsewhere leaves it
        // usable.
        self.meta.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn send(&self, job: Job) -> bool {
        self.jobs.lock().unwrap_or_else(|p| p.into_inner()).send(job).is_ok()
    }
}

/// One request a page sends over the WebSocket (text frames; see web/README.md).
#[derive(Debug, Clone, Deserialize)]
pub struct PageRequest {
    /// `stroke`, `begin`, `points`, `end`, `cancel`, `undo`, `redo`, `save`, `status`,
    /// `view`, `lookup`, `add_channel` or `bake`.
    #[serde(rename = "type")]
    pub kind: String,
    /// The page's sequence number, echoed in the ack.
    #[serde(default)]
    pub seq: u64,
    /// The camera of a `stroke`, `begin` or `view`.
    pub camera: Option<Camera>,
    /// The stroke of a `stroke` or `begin` (an `octex paint` script's stroke).
    pub stroke: Option<Stroke>,
    /// Settings of a `stroke` or `begin` (the document's when absent).
    pub settings: Option<Settings>,
    /// The points of `points` and `end`.
    pub points: Option<Vec<StrokePoint>>,
    /// The model-space point of a `lookup`.
    pub point: Option<[f32; 3]>,
    /// The surface normal there (picks among normal-tagged samples).
    pub normal: Option<[f32; 3]>,
    /// The channel of a `lookup` (default: the first).
    pub channel: Option<String>,
    /// The channel spec of an `add_channel` (`NAME:TYPE[=DEFAULT]`).
    pub spec: Option<String>,
}

/// Parses one WebSocket text message into a [`PageRequest`] (the server's only parser of page
/// input; public so that fuzzing and tests reach it without a server).
///
/// # Errors
/// `bad request: ...` with serde's message for malformed JSON or fields.
pub fn parse_request(text: &str) -> Result<PageRequest, String> {
    // serde quotes what it refused (an unknown field's name, a string value): control
    // characters there are escaped, so the reply stays one line.
    let r: PageRequest =
        serde_json::from_str(text).map_err(|e| format!("bad request: {}", crate::engine::one_line(&e.to_string())))?;
    if let Some(p) = &r.points {
        crate::painter::check_points(p)?;
    }
    Ok(r)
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
    bind_with(config, Box::new(|e| e)).await
}

/// [`bind`] with the document's engine wrapped by `wrap` (for tests).
///
/// # Errors
/// As [`bind`].
pub async fn bind_with(config: Config, wrap: EngineWrap) -> Result<Bound, Error> {
    let listener = tokio::net::TcpListener::bind(("127.0.0.1", config.port)).await?;
    let addr = listener.local_addr()?;
    let upload_dir = match config.octex.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let (tx, _) = broadcast::channel(4096);
    let (jobs, rx) = std::sync::mpsc::channel();
    let shared = Arc::new(Shared {
        port: addr.port(),
        limits: config.limits.clone(),
        upload_dir,
        jobs: Mutex::new(jobs),
        meta: Mutex::new(Meta::new(&config.model, &config.octex)),
        saving: Mutex::new(()),
        tx,
        next_client: 1.into(),
        cancel: 0.into(),
        wrap,
    });
    let sh = shared.clone();
    let doc =
        tokio::task::spawn_blocking(move || Doc::open(&sh, &config.model, &config.octex, config.force, config.bake))
            .await
            .map_err(|e| Error::Open(e.to_string()))??;
    let sh = shared.clone();
    std::thread::Builder::new()
        .name("octex-painter".into())
        .spawn(move || Painter::new(sh, doc).run(rx))
        .map_err(Error::Io)?;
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

    /// Serves until Ctrl+C, then ends any open stroke and saves unsaved changes.
    ///
    /// # Errors
    /// When accepting fails or the final save fails.
    pub async fn serve_until_ctrl_c(self) -> Result<(), Error> {
        let shared = self.shared.clone();
        self.serve_with_shutdown(async {
            let _ = tokio::signal::ctrl_c().await;
        })
        .await?;
        let (reply, done) = oneshot::channel();
        if shared.send(Job::Stop { reply }) {
            let _ = done.await;
        }
        tokio::task::spawn_blocking(move || save_now(&shared).map_err(Error::Open))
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
    let s = shared.meta().status();
    axum::Json(s).into_response()
}

async fn script_handler(State(shared): State<Arc<Shared>>) -> Response {
    let r = shared.meta().log.script();
    match r {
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
    let written = tokio::task::spawn_blocking(move || -> Result<(PathBuf, PathBuf), String> {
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
        Ok((model, otx))
    })
    .await;
    let (model, otx) = match written {
        Ok(Ok(p)) => p,
        Ok(Err(e)) => return refuse(StatusCode::UNPROCESSABLE_ENTITY, e),
        Err(e) => return refuse(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
    };
    let (reply, answer) = oneshot::channel();
    let spec = model.to_string_lossy().into_owned();
    if !shared.send(Job::Open { model: spec, otx, reply }) {
        return refuse(StatusCode::INTERNAL_SERVER_ERROR, "the painter stopped".into());
    }
    match answer.await {
        Ok(Ok(s)) => axum::Json(s).into_response(),
        Ok(Err(e)) => refuse(StatusCode::UNPROCESSABLE_ENTITY, e),
        Err(e) => refuse(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
    }
}

async fn ws_handler(State(shared): State<Arc<Shared>>, ws: WebSocketUpgrade) -> Response {
    // Frames up to four times the limit are read whole, so that a message over the limit
    // gets a clean close (1009) instead of a reset; past that, tungstenite drops the
    // connection.
    let read = shared.limits.max_message.saturating_mul(4);
    ws.max_message_size(read).max_frame_size(read).on_upgrade(move |s| client(shared, s))
}

async fn client(shared: Arc<Shared>, mut socket: WebSocket) {
    let id = shared.next_client.fetch_add(1, Ordering::Relaxed);
    let (reply, ready) = oneshot::channel();
    if !shared.send(Job::Join { client: id, reply }) {
        return;
    }
    let Ok((mut rx, first)) = ready.await else { return };
    for m in first {
        if send(&mut socket, m).await.is_err() {
            shared.send(Job::Leave { client: id });
            return;
        }
    }
    let (out_tx, mut out_rx) = mpsc::unbounded_channel::<Out>();
    loop {
        tokio::select! {
            incoming = socket.recv() => {
                let text = match incoming {
                    Some(Ok(Message::Text(t))) => t,
                    Some(Ok(Message::Binary(_))) => {
                        let e = json!({"type": "ack", "ok": false, "error": "binary messages are not accepted"});
                        if send(&mut socket, Out::Text(e.to_string().into())).await.is_err() { break }
                        continue;
                    }
                    Some(Ok(Message::Close(_))) | None => break,
                    Some(Ok(_)) => continue,
                    Some(Err(_)) => {
                        // Past what tungstenite reads (or a broken frame): say why if we can.
                        close_too_big(&mut socket).await;
                        break;
                    }
                };
                if text.len() > shared.limits.max_message {
                    close_too_big(&mut socket).await;
                    break;
                }
                let req = match parse_request(&text) {
                    Ok(r) => r,
                    Err(e) => {
                        let seq = serde_json::from_str::<serde_json::Value>(&text).ok().and_then(|v| v["seq"].as_u64());
                        let a = json!({"type": "ack", "seq": seq, "ok": false, "error": e});
                        if send(&mut socket, Out::Text(a.to_string().into())).await.is_err() { break }
                        continue;
                    }
                };
                match req.kind.as_str() {
                    "status" => {
                        let s = shared.meta().status();
                        let a = json!({"type": "ack", "seq": req.seq, "ok": true, "error": null, "status": s});
                        if send(&mut socket, Out::Text(a.to_string().into())).await.is_err() { break }
                    }
                    "save" => {
                        let sh = shared.clone();
                        let to = out_tx.clone();
                        let seq = req.seq;
                        tokio::spawn(async move {
                            let (a, status) = save_request(sh, seq).await;
                            // The ack, then the status it leads to, in order on this page's
                            // channel (the broadcast copy may arrive either side of them).
                            let _ = to.send(Out::Text(a.to_string().into()));
                            let _ = to.send(Out::Text(status.to_string().into()));
                        });
                    }
                    kind => {
                        if kind == "cancel" {
                            // Stops a one-shot stroke between its pieces, even while the
                            // painter is busy with it.
                            shared.cancel.store(id, Ordering::Release);
                        }
                        if !shared.send(Job::Page { client: id, req: Box::new(req), reply: out_tx.clone() }) { break }
                    }
                }
            }
            out = out_rx.recv() => {
                match out {
                    Some(m) => if send(&mut socket, m).await.is_err() { break },
                    None => break,
                }
            }
            out = rx.recv() => {
                match out {
                    Ok(m) => if send(&mut socket, m).await.is_err() { break },
                    // Fell behind: close, the page reconnects and resynchronises.
                    Err(_) => break,
                }
            }
        }
    }
    shared.send(Job::Leave { client: id });
}

/// Closes with 1009 ("message too big") and waits briefly for the page's close reply, so
/// that the page sees the code rather than a reset.
async fn close_too_big(socket: &mut WebSocket) {
    let frame = CloseFrame { code: CLOSE_TOO_BIG, reason: "message too big".into() };
    if socket.send(Message::Close(Some(frame))).await.is_err() {
        return;
    }
    let _ = tokio::time::timeout(Duration::from_secs(5), async {
        while let Some(Ok(m)) = socket.recv().await {
            if matches!(m, Message::Close(_)) {
                break;
            }
        }
    })
    .await;
}

async fn send(socket: &mut WebSocket, m: Out) -> Result<(), axum::Error> {
    match m {
        Out::Text(t) => socket.send(Message::Text(t.to_string().into())).await,
        Out::Binary(b) => socket.send(Message::Binary(b)).await,
    }
}

/// A page's save: the tree of the last complete change (asking the painter for a fresh
/// snapshot when it has changed since and no stroke is open).
async fn save_request(shared: Arc<Shared>, seq: u64) -> (serde_json::Value, serde_json::Value) {
    let stale = {
        let m = shared.meta();
        m.snapshot.as_ref().is_none_or(|(r, _)| *r != m.revision) && m.status["stroke_open"].is_null()
    };
    if stale {
        let (reply, done) = oneshot::channel();
        if shared.send(Job::Snapshot { reply }) {
            // A long job ahead of it: save what there is after a moment.
            let _ = tokio::time::timeout(Duration::from_secs(2), done).await;
        }
    }
    let sh = shared.clone();
    let r = tokio::task::spawn_blocking(move || save_now(&sh)).await.unwrap_or_else(|e| Err(e.to_string()));
    let (path, status) = {
        let m = shared.meta();
        (m.otx.display().to_string(), m.status())
    };
    let _ = shared.tx.send(Out::Text(status.to_string().into()));
    let ack = match r {
        Ok(()) => json!({"type": "ack", "seq": seq, "ok": true, "error": null, "path": path}),
        Err(e) => json!({"type": "ack", "seq": seq, "ok": false, "error": crate::engine::one_line(&e)}),
    };
    (ack, status)
}

/// Saves the tree of the last complete change (never half a stroke) if it is newer than
/// the file, without holding anything while the file is written: the snapshot is the copy
/// the next undo step takes anyway, compressed and written on the save thread while strokes
/// go on (a million-node tree takes about a second). Changes since the snapshot stay unsaved
/// (and due for the next autosave).
pub(crate) fn save_now(shared: &Shared) -> Result<(), String> {
    let _one_at_a_time = shared.saving.lock().unwrap_or_else(|p| p.into_inner());
    let (snapshot, revision, generation, path, started) = {
        let m = shared.meta();
        let Some((rev, snap)) = &m.snapshot else { return Ok(()) };
        if *rev == m.saved_revision {
            return Ok(());
        }
        (snap.clone(), *rev, m.generation, m.otx.clone(), Instant::now())
    };
    let target = path.clone();
    let r = on_save_thread(move || snapshot.save(&target));
    let mut m = shared.meta();
    if m.generation != generation {
        // Another model was opened meanwhile; its document has its own bookkeeping.
        return r;
    }
    match &r {
        Ok(()) => {
            m.saved_revision = m.saved_revision.max(revision);
            m.save_error = None;
            // Changes since the snapshot are still unsaved: they began at the latest when
            // the snapshot was taken.
            m.first_unsaved = (m.revision != m.saved_revision).then_some(started);
        }
        Err(e) => m.save_error = Some(e.clone()),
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
        let due = {
            let m = shared.meta();
            match m.first_unsaved {
                Some(first) => {
                    (m.last_change.elapsed() >= shared.limits.autosave_idle
                        || first.elapsed() >= shared.limits.autosave_max_delay)
                        && m.snapshot.as_ref().is_some_and(|(r, _)| *r != m.saved_revision)
                }
                None => false,
            }
        };
        if due {
            let sh = shared.clone();
            let _ = tokio::task::spawn_blocking(move || {
                let _ = save_now(&sh);
                let s = sh.meta().status();
                let _ = sh.tx.send(Out::Text(s.to_string().into()));
            })
            .await;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upload_names_cannot_escape_the_directory() {
        assert_eq!(safe_name("bunny.off"), Some(("bunny".into(), "off".into())));
        assert_eq!(safe_name("../../etc/passwd.obj"), Some(("passwd".into(), "obj".into())));
        assert_eq!(safe_name("a b.OBJ"), Some(("a_b".into(), "obj".into())));
        assert_eq!(safe_name("x.exe"), None);
        assert_eq!(safe_name(".obj"), None);
    }

    #[test]
    fn a_refused_request_is_answered_in_one_line() {
        // A field name and a string value with line breaks, tabs and an escape in them
        // (JSON escapes, so the text itself is one line; serde's message quotes them raw).
        for text in [
            "{\"type\": \"stroke\", \"stroke\": {\"ch\\nnel\": 1}}",
            "{\"type\": \"points\", \"seq\": \"a\\r\\nb\\t\\u001b[2J\"}",
        ] {
            let e = parse_request(text).unwrap_err();
            assert!(e.starts_with("bad request: ") && !e.chars().any(char::is_control), "{text}: {e:?}");
            assert!(e.contains("\\n"), "the break is shown escaped: {e}");
        }
    }

    #[test]
    fn requests_parse_and_bad_points_are_refused() {
        let r = parse_request(r#"{"type": "points", "seq": 4, "points": [[1, 2], [3, 4, 0.5]]}"#).unwrap();
        assert_eq!(r.points.unwrap().len(), 2);
        assert!(parse_request(r#"{"type": "points", "points": [[1, 2, 7]]}"#).unwrap_err().contains("points"));
        assert!(parse_request(r#"{"type": "points", "points": [[1]]}"#).is_err());
        assert!(parse_request("[]").is_err());
        let b = parse_request(
            r#"{"type": "begin", "camera": {"eye": [0, 0, 3]}, "stroke": {"points": [], "mirror": "x"}}"#,
        )
        .unwrap();
        assert!(b.stroke.unwrap().mirror.is_some());
    }
}
