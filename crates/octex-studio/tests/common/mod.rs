//! Helpers of the studio's integration tests: start a studio on an ephemeral port, speak
//! raw HTTP/1.1 and WebSocket frames over TCP (no client library), wrap an engine.
#![allow(dead_code)]

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::time::Duration;

use octex_studio::{server, Config, Limits};

pub const MODEL: &str = "builtin:sphere";

pub struct Studio {
    pub addr: SocketAddr,
    pub rt: tokio::runtime::Runtime,
}

pub fn start(otx: &Path, limits: Limits) -> Studio {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let mut config = Config::new(MODEL, otx.to_path_buf());
    config.limits = limits;
    let bound = rt.block_on(server::bind(config)).unwrap();
    let addr = bound.addr();
    rt.spawn(bound.serve());
    Studio { addr, rt }
}

pub fn small_limits() -> Limits {
    Limits { max_message: 64 << 10, max_upload: 4096, ..Limits::default() }
}

pub fn http(addr: SocketAddr, request: &str, body: &[u8]) -> (u16, String) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.write_all(request.as_bytes()).unwrap();
    let _ = s.write_all(body);
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    let text = String::from_utf8_lossy(&out).into_owned();
    let code = text.split_whitespace().nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    (code, text)
}

pub fn get(addr: SocketAddr, path: &str, host: &str, origin: Option<&str>) -> u16 {
    let o = origin.map(|o| format!("Origin: {o}\r\n")).unwrap_or_default();
    http(addr, &format!("GET {path} HTTP/1.1\r\nHost: {host}\r\n{o}Connection: close\r\n\r\n"), b"").0
}

/// A minimal WebSocket client: handshake, masked text frames out, unmasked frames in.
pub struct Ws {
    s: TcpStream,
    buf: Vec<u8>,
}

impl Ws {
    pub fn connect(addr: SocketAddr, origin: Option<&str>) -> Result<Ws, String> {
        let mut s = TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        let o = origin.map(|o| format!("Origin: {o}\r\n")).unwrap_or_default();
        let req = format!(
            "GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{}\r\n{o}Upgrade: websocket\r\nConnection: Upgrade\r\n\
             Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n",
            addr.port()
        );
        s.write_all(req.as_bytes()).unwrap();
        let mut buf = Vec::new();
        let mut b = [0u8; 4096];
        let end = loop {
            let n = s.read(&mut b).map_err(|e| e.to_string())?;
            if n == 0 {
                return Err(String::from_utf8_lossy(&buf).into_owned());
            }
            buf.extend_from_slice(&b[..n]);
            if let Some(i) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
                break i + 4;
            }
        };
        let head = String::from_utf8_lossy(&buf[..end]).into_owned();
        if !head.starts_with("HTTP/1.1 101") {
            return Err(head);
        }
        Ok(Ws { s, buf: buf[end..].to_vec() })
    }

    pub fn send_frame(&mut self, opcode: u8, payload: &[u8]) -> std::io::Result<()> {
        let mut f = vec![0x80 | opcode];
        let n = payload.len();
        if n < 126 {
            f.push(0x80 | n as u8);
        } else if n < 65536 {
            f.push(0x80 | 126);
            f.extend_from_slice(&(n as u16).to_be_bytes());
        } else {
            f.push(0x80 | 127);
            f.extend_from_slice(&(n as u64).to_be_bytes());
        }
        let mask = [1u8, 2, 3, 4];
        f.extend_from_slice(&mask);
        f.extend(payload.iter().enumerate().map(|(i, b)| b ^ mask[i % 4]));
        self.s.write_all(&f)
    }

    pub fn send_json(&mut self, v: serde_json::Value) {
        self.send_frame(1, v.to_string().as_bytes()).unwrap();
    }

    fn fill(&mut self, n: usize) -> bool {
        let mut b = [0u8; 65536];
        while self.buf.len() < n {
            match self.s.read(&mut b) {
                Ok(0) | Err(_) => return false,
                Ok(k) => self.buf.extend_from_slice(&b[..k]),
            }
        }
        true
    }

    /// The next frame as (opcode, payload); `None` when the connection ended.
    pub fn recv(&mut self) -> Option<(u8, Vec<u8>)> {
        if !self.fill(2) {
            return None;
        }
        let op = self.buf[0] & 0x0f;
        let mut len = (self.buf[1] & 0x7f) as usize;
        let mut at = 2;
        if len == 126 {
            self.fill(4);
            len = u16::from_be_bytes([self.buf[2], self.buf[3]]) as usize;
            at = 4;
        } else if len == 127 {
            self.fill(10);
            len = u64::from_be_bytes(self.buf[2..10].try_into().unwrap()) as usize;
            at = 10;
        }
        if !self.fill(at + len) {
            return None;
        }
        let payload = self.buf[at..at + len].to_vec();
        self.buf.drain(..at + len);
        Some((op, payload))
    }

    /// Text messages until one of `kind` (and `seq`, if given) arrives.
    pub fn wait_text(&mut self, kind: &str, seq: Option<u64>) -> serde_json::Value {
        loop {
            let (op, p) = self.recv().expect("connection closed while waiting");
            if op == 1 {
                let v: serde_json::Value = serde_json::from_slice(&p).unwrap();
                if v["type"] == kind && (seq.is_none() || v["seq"].as_u64() == seq) {
                    return v;
                }
            }
        }
    }

    /// Binary messages until a pool message arrives; returns its JSON header.
    pub fn wait_pool(&mut self) -> serde_json::Value {
        loop {
            let (op, p) = self.recv().expect("connection closed while waiting");
            if op == 2 && &p[..4] == b"OXPL" {
                let n = u32::from_le_bytes(p[4..8].try_into().unwrap()) as usize;
                return serde_json::from_slice(&p[8..8 + n]).unwrap();
            }
        }
    }
}

pub fn origin(addr: SocketAddr) -> String {
    format!("http://127.0.0.1:{}", addr.port())
}

pub fn tmp() -> (tempfile::TempDir, PathBuf) {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("sphere.otx");
    (d, p)
}

pub fn stroke_request(seq: u64) -> serde_json::Value {
    serde_json::json!({
        "type": "stroke", "seq": seq,
        "camera": {"eye": [0, 0, 3], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40, "width": 200, "height": 200},
        "stroke": {"channel": "diffuse", "color": [1, 0, 0], "radius": 10, "points": [[90, 100], [110, 100]]},
    })
}

/// A studio whose engine is wrapped by `wrap`.
pub fn start_with(otx: &Path, limits: Limits, wrap: server::EngineWrap) -> Studio {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let mut config = Config::new(MODEL, otx.to_path_buf());
    config.limits = limits;
    let bound = rt.block_on(server::bind_with(config, wrap)).unwrap();
    let addr = bound.addr();
    rt.spawn(bound.serve());
    Studio { addr, rt }
}

/// `GET path`: (status, body).
pub fn get_body(addr: SocketAddr, path: &str) -> (u16, String) {
    let (code, text) = http(
        addr,
        &format!("GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nConnection: close\r\n\r\n", addr.port()),
        b"",
    );
    let body = text.find("\r\n\r\n").map_or(String::new(), |i| text[i + 4..].to_string());
    (code, body)
}

impl Ws {
    /// The ack of `seq`.
    pub fn ack(&mut self, seq: u64) -> serde_json::Value {
        self.wait_text("ack", Some(seq))
    }

    /// Connects with the studio's own Origin and waits for the first status.
    pub fn page(addr: SocketAddr) -> Ws {
        Ws::page_id(addr).0
    }

    /// [`Ws::page`] and the client id the server gave it (its `hello`).
    pub fn page_id(addr: SocketAddr) -> (Ws, u64) {
        let mut ws = Ws::connect(addr, Some(&origin(addr))).unwrap();
        let id = ws.wait_text("hello", None)["client"].as_u64().unwrap();
        ws.wait_text("status", None);
        (ws, id)
    }
}

/// The camera of [`stroke_request`].
pub fn camera() -> serde_json::Value {
    serde_json::json!({"eye": [0, 0, 3], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40, "width": 200, "height": 200})
}

/// Replays an `/api/script` body with the CLI's path (`octex::paint::Script` on a fresh white
/// octex, as `octex paint` runs it) and returns the `.otx` bytes.
pub fn replay(script: &str, dir: &Path) -> Vec<u8> {
    let script = octex::paint::script::Script::from_json(script).unwrap();
    let mesh = octex::mesh::load_model(MODEL).unwrap();
    let surface = octex::Surface::new(&mesh);
    let fresh = octex::Octex::new(&surface, octex_studio::core_engine::new_channels()).unwrap();
    let mut session = octex::paint::Session::with_undo_budget(fresh, surface, 0);
    script.run(&mut session).unwrap();
    let out = dir.join("replay.otx");
    octex::io::save(session.octex(), &out).unwrap();
    std::fs::read(out).unwrap()
}

/// An engine that runs `hook` with each piece's points before (`true`) and after (`false`)
/// the piece is painted: to slow strokes down or make them panic half-way.
pub type Hook = std::sync::Arc<dyn Fn(&[octex_studio::engine::StrokePoint], bool) + Send + Sync>;

pub struct Hooked {
    pub inner: Box<dyn octex_studio::Engine>,
    pub hook: Hook,
}

impl Hooked {
    pub fn wrap(
        hook: impl Fn(&[octex_studio::engine::StrokePoint], bool) + Send + Sync + 'static,
    ) -> server::EngineWrap {
        let hook: Hook = std::sync::Arc::new(hook);
        Box::new(move |inner| Box::new(Hooked { inner, hook: hook.clone() }))
    }
}

use octex_studio::engine::{
    Applied, Brush, Camera, Changed, ChannelInfo, EngineStats, MeshBuffers, Mirror, NodeSink, Settings, Snapshot,
    StrokePoint,
};

impl octex_studio::Engine for Hooked {
    fn mesh(&self) -> &MeshBuffers {
        self.inner.mesh()
    }
    fn channels(&self) -> Vec<ChannelInfo> {
        self.inner.channels()
    }
    fn root_cell(&self) -> ([f32; 3], f32) {
        self.inner.root_cell()
    }
    fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        self.inner.bounds()
    }
    fn slot_count(&self) -> u32 {
        self.inner.slot_count()
    }
    fn depth(&self, slot: u32) -> u8 {
        self.inner.depth(slot)
    }
    fn write_node(&self, slot: u32, sink: &mut dyn NodeSink) -> bool {
        self.inner.write_node(slot, sink)
    }
    fn begin_stroke(&mut self, c: &Camera, b: &Brush, m: Option<Mirror>, s: &Settings) -> Result<(), String> {
        self.inner.begin_stroke(c, b, m, s)
    }
    fn extend_stroke(&mut self, points: &[StrokePoint], finish: bool) -> Result<Applied, String> {
        (self.hook)(points, true);
        let r = self.inner.extend_stroke(points, finish);
        (self.hook)(points, false);
        r
    }
    fn cancel_stroke(&mut self) -> Option<Changed> {
        self.inner.cancel_stroke()
    }
    fn stroke_open(&self) -> bool {
        self.inner.stroke_open()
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
    fn add_channel(&mut self, spec: &str) -> Result<(), String> {
        self.inner.add_channel(spec)
    }
    fn settings(&self) -> Settings {
        self.inner.settings()
    }
    fn idle(&mut self) {
        self.inner.idle()
    }
    fn history(&self) -> (bool, bool) {
        self.inner.history()
    }
    fn save(&self, path: &Path) -> Result<(), String> {
        self.inner.save(path)
    }
    fn snapshot(&mut self) -> std::sync::Arc<dyn Snapshot> {
        self.inner.snapshot()
    }
    fn stats(&self) -> EngineStats {
        self.inner.stats()
    }
    fn sample(&self, p: [f32; 3], n: Option<[f32; 3]>, ch: usize) -> [f32; 4] {
        self.inner.sample(p, n, ch)
    }
}
