//! The server without a browser: Host/Origin checks, message and upload limits, strokes,
//! undo, save, and broadcast between two pages. Speaks raw HTTP/1.1 and WebSocket frames over
//! TCP so that the test needs no client library.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::time::Duration;

use octex_studio::{server, Config, Limits};

const MODEL: &str = "builtin:sphere";

struct Studio {
    addr: SocketAddr,
    _rt: tokio::runtime::Runtime,
}

fn start(otx: &Path, limits: Limits) -> Studio {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let mut config = Config::new(MODEL, otx.to_path_buf());
    config.limits = limits;
    let bound = rt.block_on(server::bind(config)).unwrap();
    let addr = bound.addr();
    rt.spawn(bound.serve());
    Studio { addr, _rt: rt }
}

fn small_limits() -> Limits {
    Limits { max_message: 64 << 10, max_upload: 4096, ..Limits::default() }
}

fn http(addr: SocketAddr, request: &str, body: &[u8]) -> (u16, String) {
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

fn get(addr: SocketAddr, path: &str, host: &str, origin: Option<&str>) -> u16 {
    let o = origin.map(|o| format!("Origin: {o}\r\n")).unwrap_or_default();
    http(addr, &format!("GET {path} HTTP/1.1\r\nHost: {host}\r\n{o}Connection: close\r\n\r\n"), b"").0
}

/// A minimal WebSocket client: handshake, masked text frames out, unmasked frames in.
struct Ws {
    s: TcpStream,
    buf: Vec<u8>,
}

impl Ws {
    fn connect(addr: SocketAddr, origin: Option<&str>) -> Result<Ws, String> {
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

    fn send_frame(&mut self, opcode: u8, payload: &[u8]) -> std::io::Result<()> {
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

    fn send_json(&mut self, v: serde_json::Value) {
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
    fn recv(&mut self) -> Option<(u8, Vec<u8>)> {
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
    fn wait_text(&mut self, kind: &str, seq: Option<u64>) -> serde_json::Value {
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
    fn wait_pool(&mut self) -> serde_json::Value {
        loop {
            let (op, p) = self.recv().expect("connection closed while waiting");
            if op == 2 && &p[..4] == b"OXPL" {
                let n = u32::from_le_bytes(p[4..8].try_into().unwrap()) as usize;
                return serde_json::from_slice(&p[8..8 + n]).unwrap();
            }
        }
    }
}

fn origin(addr: SocketAddr) -> String {
    format!("http://127.0.0.1:{}", addr.port())
}

fn tmp() -> (tempfile::TempDir, PathBuf) {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("sphere.otx");
    (d, p)
}

fn stroke_request(seq: u64) -> serde_json::Value {
    serde_json::json!({
        "type": "stroke", "seq": seq,
        "camera": {"eye": [0, 0, 3], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40, "width": 200, "height": 200},
        "stroke": {"channel": "diffuse", "color": [1, 0, 0], "radius": 10, "points": [[90, 100], [110, 100]]},
    })
}

#[test]
fn foreign_host_is_refused() {
    let (_d, otx) = tmp();
    let st = start(&otx, small_limits());
    let own = format!("127.0.0.1:{}", st.addr.port());
    assert_eq!(get(st.addr, "/", &own, None), 200);
    assert_eq!(get(st.addr, "/api/status", &format!("localhost:{}", st.addr.port()), None), 200);
    // DNS rebinding: a foreign name that resolves to 127.0.0.1.
    assert_eq!(get(st.addr, "/", &format!("evil.example:{}", st.addr.port()), None), 403);
    assert_eq!(get(st.addr, "/api/status", "127.0.0.1", None), 403);
}

#[test]
fn foreign_origin_is_refused() {
    let (_d, otx) = tmp();
    let st = start(&otx, small_limits());
    let own = format!("127.0.0.1:{}", st.addr.port());
    assert_eq!(get(st.addr, "/api/status", &own, Some("http://evil.example")), 403);
    let e = Ws::connect(st.addr, Some("http://evil.example")).err().expect("foreign origin accepted");
    assert!(e.starts_with("HTTP/1.1 403"), "{e}");
    let e = Ws::connect(st.addr, None).err().expect("missing origin accepted");
    assert!(e.starts_with("HTTP/1.1 403"), "{e}");
    assert!(Ws::connect(st.addr, Some(&origin(st.addr))).is_ok());
}

#[test]
fn over_limit_message_is_refused() {
    let (_d, otx) = tmp();
    let st = start(&otx, small_limits());
    let mut ws = Ws::connect(st.addr, Some(&origin(st.addr))).unwrap();
    ws.wait_text("status", None);
    let big = vec![b' '; 65 << 10];
    let _ = ws.send_frame(1, &big);
    // The server closes the connection (a close frame, 1009 "message too big", or EOF).
    loop {
        match ws.recv() {
            None => break,
            Some((8, p)) => {
                if p.len() >= 2 {
                    assert_eq!(u16::from_be_bytes([p[0], p[1]]), 1009);
                }
                break;
            }
            Some((1, p)) => assert!(!String::from_utf8_lossy(&p).contains("\"ok\":true")),
            Some(_) => {}
        }
    }
}

#[test]
fn over_limit_upload_is_refused() {
    let (d, otx) = tmp();
    let st = start(&otx, small_limits());
    let body = vec![b'#'; 8192];
    let req = format!(
        "POST /api/open?name=big.off HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nOrigin: http://127.0.0.1:{p}\r\n\
         Content-Length: {}\r\nConnection: close\r\n\r\n",
        body.len(),
        p = st.addr.port()
    );
    assert_eq!(http(st.addr, &req, &body).0, 413);
    assert!(!d.path().join("big.off").exists());
}

#[test]
fn stroke_undo_redo_save_and_broadcast() {
    let (_d, otx) = tmp();
    let st = start(&otx, small_limits());
    let mut a = Ws::connect(st.addr, Some(&origin(st.addr))).unwrap();
    let mut b = Ws::connect(st.addr, Some(&origin(st.addr))).unwrap();
    let s0 = a.wait_text("status", None);
    b.wait_text("status", None);
    let n0 = s0["nodes"].as_u64().unwrap();

    a.send_json(stroke_request(1));
    let ack = a.wait_text("ack", Some(1));
    assert_eq!(ack["ok"], true, "{ack}");
    // The other page sees the change as rows of the pool.
    let hb = b.wait_pool();
    assert!(!hb["spans"].as_array().unwrap().is_empty());
    let s1 = b.wait_text("status", None);
    assert!(s1["nodes"].as_u64().unwrap() > n0, "{s1}");
    assert_eq!(s1["saved"], false);

    a.send_json(serde_json::json!({"type": "undo", "seq": 2}));
    assert_eq!(a.wait_text("ack", Some(2))["ok"], true);
    // Undo sends only the rows that changed, not the whole pool.
    let hu = b.wait_pool();
    assert_eq!(hu["full"], false, "{hu}");
    a.send_json(serde_json::json!({"type": "redo", "seq": 3}));
    assert_eq!(a.wait_text("ack", Some(3))["ok"], true);

    let before = std::fs::read(&otx).unwrap();
    a.send_json(serde_json::json!({"type": "save", "seq": 4}));
    assert_eq!(a.wait_text("ack", Some(4))["ok"], true);
    assert_ne!(std::fs::read(&otx).unwrap(), before, "save wrote nothing new");
    // A status sent for the redo may still be queued behind the save's ack; the save's own
    // status follows it. (Regression: this read the redo's status and flaked under load.)
    let mut saved = a.wait_text("status", None);
    for _ in 0..8 {
        if saved["saved"] == true {
            break;
        }
        saved = a.wait_text("status", None);
    }
    assert_eq!(saved["saved"], true, "{saved}");

    // The applied strokes come back as an `octex paint` script.
    let (code, text) = http(
        st.addr,
        &format!("GET /api/script HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nConnection: close\r\n\r\n", st.addr.port()),
        b"",
    );
    assert_eq!(code, 200);
    let body = &text[text.find("\r\n\r\n").unwrap() + 4..];

    // The CLI's script path (octex::paint::Script, as `octex paint` runs it) on a fresh
    // octex gives the file the studio saved, byte for byte.
    let script = octex::paint::script::Script::from_json(body).unwrap();
    let mesh = octex::mesh::load_model(MODEL).unwrap();
    let surface = octex::Surface::new(&mesh);
    let fresh = octex::Octex::new(&surface, octex_studio::core_engine::new_channels()).unwrap();
    let mut session = octex::paint::Session::with_undo_budget(fresh, surface, 0);
    script.run(&mut session).unwrap();
    let replay = otx.with_file_name("replay.otx");
    octex::io::save(session.octex(), &replay).unwrap();
    assert!(
        std::fs::read(&replay).unwrap() == std::fs::read(&otx).unwrap(),
        "replayed script differs from the studio's file"
    );
}

#[test]
fn invalid_stroke_is_refused_with_the_field_named() {
    let (_d, otx) = tmp();
    let st = start(&otx, small_limits());
    let mut a = Ws::connect(st.addr, Some(&origin(st.addr))).unwrap();
    let mut req = stroke_request(7);
    req["stroke"]["radius"] = serde_json::json!(-1);
    a.send_json(req);
    let ack = a.wait_text("ack", Some(7));
    assert_eq!(ack["ok"], false);
    assert!(ack["error"].as_str().unwrap().contains("radius"), "{ack}");
}
