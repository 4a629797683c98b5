//! The server without a browser: Host/Origin checks, message and upload limits, strokes,
//! undo, save, and broadcast between two pages. Speaks raw HTTP/1.1 and WebSocket frames over
//! TCP so that the test needs no client library.

mod common;

use common::*;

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
fn over_limit_message_is_closed_with_1009() {
    let (_d, otx) = tmp();
    let st = start(&otx, small_limits());
    let mut ws = Ws::connect(st.addr, Some(&origin(st.addr))).unwrap();
    ws.wait_text("status", None);
    let big = vec![b' '; 65 << 10];
    ws.send_frame(1, &big).unwrap();
    // A close frame with 1009 "message too big", not a reset.
    loop {
        match ws.recv() {
            None => panic!("the connection ended without a close frame"),
            Some((8, p)) => {
                assert!(p.len() >= 2, "close frame without a code");
                assert_eq!(u16::from_be_bytes([p[0], p[1]]), 1009);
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
    assert!(hb["spans"].as_u64().unwrap() > 0, "{hb}");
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
