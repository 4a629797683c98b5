//! The studio under a long stroke, a cancelled one and a panicking one (issue #10): status,
//! script and save answer while a stroke paints; a stroke can be cancelled; a panic gives the
//! tree back exactly and nothing half-painted is ever saved.

mod common;

use std::time::{Duration, Instant};

use common::*;
use serde_json::json;

/// Pieces of one-shot strokes are 64 points: a stroke of `pieces * 64` points.
fn long_stroke(seq: u64, pieces: usize) -> serde_json::Value {
    let pts: Vec<serde_json::Value> =
        (0..pieces * 64).map(|i| json!([60.0 + 80.0 * (i as f32 / (pieces * 64) as f32), 100.0])).collect();
    json!({"type": "stroke", "seq": seq, "camera": camera(),
           "stroke": {"color": [1, 0, 0], "radius": 8, "points": pts}})
}

fn slow(ms: u64) -> octex_studio::server::EngineWrap {
    Hooked::wrap(move |_, before| {
        if before {
            std::thread::sleep(Duration::from_millis(ms));
        }
    })
}

#[test]
fn status_script_and_save_answer_while_a_long_stroke_paints() {
    let (_d, otx) = tmp();
    let st = start_with(&otx, small_limits(), slow(300));
    let mut a = Ws::page(st.addr);
    // A first stroke, so that there is something to save.
    a.send_json(stroke_request(1));
    assert_eq!(a.ack(1)["ok"], true);
    // Eight pieces of 300 ms: the stroke paints for 2.4 s.
    let t0 = Instant::now();
    a.send_json(long_stroke(2, 8));
    std::thread::sleep(Duration::from_millis(400));
    let mut times = Vec::new();
    for k in 0..3u64 {
        let t = Instant::now();
        a.send_json(json!({"type": "status", "seq": 10 + k}));
        let s = a.ack(10 + k);
        times.push(("status", t.elapsed()));
        assert_eq!(s["status"]["stroke_open"], 1, "the stroke is still painting: {s}");
        let t = Instant::now();
        let (code, _) = get_body(st.addr, "/api/script");
        times.push(("script", t.elapsed()));
        assert_eq!(code, 200);
        let t = Instant::now();
        a.send_json(json!({"type": "save", "seq": 20 + k}));
        let v = a.ack(20 + k);
        times.push(("save", t.elapsed()));
        assert_eq!(v["ok"], true, "{v}");
    }
    let ack = a.ack(2);
    let stroke_time = t0.elapsed();
    assert_eq!(ack["ok"], true);
    eprintln!("during a {stroke_time:?} stroke: {times:?}");
    for (what, t) in &times {
        // A request queued behind the painter would wait for a 300 ms piece at least; on
        // this shared machine one slow answer may be scheduling, so every answer is bounded
        // by a piece and the typical one by the 100 ms target.
        assert!(*t < Duration::from_millis(300), "{what} took {t:?} during the stroke");
    }
    for what in ["status", "script", "save"] {
        let mut ts: Vec<Duration> = times.iter().filter(|(w, _)| *w == what).map(|(_, t)| *t).collect();
        ts.sort();
        let median = ts[ts.len() / 2];
        assert!(median < Duration::from_millis(100), "{what}: median {median:?} during the stroke (target 100 ms)");
    }
    assert!(stroke_time > Duration::from_millis(2000));
    // The saves during the stroke wrote the tree before it: the first stroke only.
    let mesh = octex::mesh::load_model(MODEL).unwrap();
    let saved = octex::io::load_for(&otx, &mesh, false).unwrap();
    let red = |p: [f32; 3]| saved.get_value(p.into(), Some(glam::Vec3::from(p)), 0)[1] < 0.5;
    assert!(red([0.0, 0.0, 1.0]), "the first stroke is saved");
}

#[test]
fn a_running_stroke_can_be_cancelled() {
    let (_d, otx) = tmp();
    let st = start_with(&otx, small_limits(), slow(200));
    let mut a = Ws::page(st.addr);
    a.send_json(stroke_request(1));
    assert_eq!(a.ack(1)["ok"], true);
    a.send_json(json!({"type": "save", "seq": 2}));
    assert_eq!(a.ack(2)["ok"], true);
    let before = std::fs::read(&otx).unwrap();
    a.send_json(long_stroke(3, 20));
    std::thread::sleep(Duration::from_millis(500));
    let t = Instant::now();
    a.send_json(json!({"type": "cancel", "seq": 4}));
    let c = a.ack(3);
    eprintln!("cancelled after {:?}: {c}", t.elapsed());
    assert!(t.elapsed() < Duration::from_secs(3), "the stroke ran on after the cancel");
    assert_eq!(c["cancelled"], true, "{c}");
    a.send_json(json!({"type": "status", "seq": 5}));
    let s = a.ack(5)["status"].clone();
    assert_eq!(s["stroke_open"], serde_json::Value::Null);
    a.send_json(json!({"type": "save", "seq": 6}));
    assert_eq!(a.ack(6)["ok"], true);
    assert!(std::fs::read(&otx).unwrap() == before, "the cancelled stroke left paint behind");
    // The log holds the first stroke only, and the server paints on.
    let (_, script) = get_body(st.addr, "/api/script");
    let v: serde_json::Value = serde_json::from_str(&script).unwrap();
    assert_eq!(v["views"][0]["strokes"].as_array().unwrap().len(), 1);
    a.send_json(stroke_request(7));
    assert_eq!(a.ack(7)["ok"], true);
}

#[test]
fn a_panic_while_painting_gives_the_tree_back_and_nothing_half_painted_is_saved() {
    let (d, otx) = tmp();
    // Panics after painting a piece holding the point x = 123 (the tree is half-edited).
    let st = start_with(
        &otx,
        small_limits(),
        Hooked::wrap(|pts, before| {
            if !before && pts.iter().any(|p| p.x == 123.0) {
                panic!("injected panic");
            }
        }),
    );
    let mut a = Ws::page(st.addr);
    a.send_json(stroke_request(1));
    assert_eq!(a.ack(1)["ok"], true);
    a.send_json(json!({"type": "save", "seq": 2}));
    assert_eq!(a.ack(2)["ok"], true);
    let before = std::fs::read(&otx).unwrap();
    let mut s = json!({"channel": "diffuse", "color": [0, 0, 1], "radius": 12, "points": [[60, 120]]});
    a.send_json(json!({"type": "begin", "seq": 3, "camera": camera(), "stroke": s.clone()}));
    assert_eq!(a.ack(3)["ok"], true);
    a.send_json(json!({"type": "points", "seq": 4, "points": [[90, 120]]}));
    assert_eq!(a.ack(4)["ok"], true);
    a.send_json(json!({"type": "points", "seq": 5, "points": [[123, 120]]}));
    let p = a.ack(5);
    assert_eq!(p["ok"], false, "{p}");
    assert!(p["error"].as_str().unwrap().contains("internal error"), "{p}");
    // The pages get the tree back; autosave and save write the state before the stroke.
    a.send_json(json!({"type": "status", "seq": 6}));
    let s6 = a.ack(6)["status"].clone();
    assert_eq!(s6["stroke_open"], serde_json::Value::Null, "{s6}");
    a.send_json(json!({"type": "save", "seq": 7}));
    assert_eq!(a.ack(7)["ok"], true);
    std::thread::sleep(Duration::from_millis(300));
    assert!(std::fs::read(&otx).unwrap() == before, "half a stroke was saved");
    // The painter goes on: another stroke lands, and the script replays to the file.
    s["points"] = json!([[100, 80], [120, 90]]);
    a.send_json(json!({"type": "stroke", "seq": 8, "camera": camera(), "stroke": s}));
    assert_eq!(a.ack(8)["ok"], true);
    a.send_json(json!({"type": "save", "seq": 9}));
    assert_eq!(a.ack(9)["ok"], true);
    let (_, script) = get_body(st.addr, "/api/script");
    assert!(replay(&script, d.path()) == std::fs::read(&otx).unwrap());
}

/// Issue 10 item 3: a stroke whose every limit holds alone (radius, spacing, points) but
/// whose cost (dabs x dab area) is far past the work budget, and a camera 1e30 away, are
/// refused with an error ack before painting; the server answers on and nothing is logged.
#[test]
fn work_bombs_are_refused_and_the_server_answers_on() {
    let (_d, otx) = tmp();
    let st = start(&otx, small_limits());
    let mut a = Ws::page(st.addr);
    let zigzag: Vec<serde_json::Value> =
        (0..1000).map(|i| if i % 2 == 0 { json!([1, 1]) } else { json!([1000, 700]) }).collect();
    let bombs = [
        json!({"type": "stroke", "seq": 1, "camera": {"eye": [0, 0, 3]},
               "stroke": {"radius": 2048, "spacing": 1e-6, "points": zigzag}}),
        json!({"type": "stroke", "seq": 2, "camera": {"eye": [1e30, 0, 0]}, "stroke": {"points": [[1, 1]]}}),
    ];
    for (k, b) in bombs.into_iter().enumerate() {
        let seq = k as u64 + 1;
        a.send_json(b);
        let v = a.ack(seq);
        assert_eq!(v["ok"], false, "bomb {seq} was painted: {v}");
        assert!(v["error"].is_string(), "{v}");
        a.send_json(json!({"type": "status", "seq": 100 + seq}));
        assert_eq!(a.ack(100 + seq)["ok"], true);
    }
    let (_, script) = get_body(st.addr, "/api/script");
    let v: serde_json::Value = serde_json::from_str(&script).unwrap();
    assert_eq!(v["views"].as_array().map_or(0, Vec::len), 0, "nothing logged: {v}");
}

/// Regression (found by the soak's work bombs): a live stroke whose first piece painted (the
/// tree grew) and whose next piece was refused (past the work budget) was given back, but the
/// engine kept the grown slot count; the full update of the pages' copy that follows read
/// past the restored tree and panicked, and again in the recovery, which ended the painter:
/// every page was disconnected. Now the stroke is refused, and the server paints on.
#[test]
fn a_live_stroke_refused_after_a_piece_does_not_end_the_painter() {
    let (d, otx) = tmp();
    let st = start(&otx, small_limits());
    let mut a = Ws::page(st.addr);
    let zigzag: Vec<serde_json::Value> =
        (0..200).map(|i| if i % 2 == 0 { json!([1, 1]) } else { json!([1000, 700]) }).collect();
    let mut seq = 0;
    seq += 1;
    a.send_json(stroke_request(seq));
    assert_eq!(a.ack(seq)["ok"], true);
    for round in 0..3 {
        seq += 1;
        let brush = json!({"color": [0, 1, 0], "radius": 2048, "spacing": 1e-6, "hardness": 0, "points": [[160, 120]]});
        a.send_json(json!({"type": "begin", "seq": seq, "camera": camera(), "stroke": brush}));
        assert_eq!(a.ack(seq)["ok"], true);
        seq += 1;
        a.send_json(json!({"type": "points", "seq": seq, "points": [[161, 120]]}));
        assert_eq!(a.ack(seq)["ok"], true);
        seq += 1;
        a.send_json(json!({"type": "points", "seq": seq, "points": zigzag}));
        let v = a.ack(seq);
        assert_eq!(v["ok"], false, "round {round}: the bomb was painted: {v}");
        assert!(!v["error"].as_str().unwrap_or("").contains("internal error"), "round {round}: {v}");
        seq += 1;
        a.send_json(json!({"type": "status", "seq": seq}));
        assert_eq!(a.ack(seq)["status"]["stroke_open"], serde_json::Value::Null);
    }
    seq += 1;
    a.send_json(stroke_request(seq));
    assert_eq!(a.ack(seq)["ok"], true, "the painter paints on");
    seq += 1;
    a.send_json(json!({"type": "save", "seq": seq}));
    assert_eq!(a.ack(seq)["ok"], true);
    let (_, script) = get_body(st.addr, "/api/script");
    assert!(replay(&script, d.path()) == std::fs::read(&otx).unwrap(), "the file is the replayed script");
}
