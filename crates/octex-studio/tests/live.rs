//! Live strokes over the WebSocket, the studio's protocol fixes, and the document requests
//! (lookup, channels), against a real server: the oracle for painting is `octex paint`'s
//! script path replaying `/api/script`, byte for byte.

mod common;

use common::*;
use serde_json::json;

fn brush(color: [f32; 3]) -> serde_json::Value {
    json!({"channel": "diffuse", "color": color, "radius": 9, "hardness": 0.6, "points": []})
}

/// A live stroke: begin with two points, `pieces` points messages, end with one point.
fn live_stroke(ws: &mut Ws, seq0: u64, y: f32, color: [f32; 3], pieces: usize, mirror: bool) -> serde_json::Value {
    let mut stroke = brush(color);
    stroke["points"] = json!([[60, y], [64, y + 1.0]]);
    if mirror {
        stroke["mirror"] = json!("x");
    }
    ws.send_json(json!({"type": "begin", "seq": seq0, "camera": camera(), "stroke": stroke}));
    for k in 0..pieces {
        let x = 68.0 + 8.0 * k as f32;
        ws.send_json(
            json!({"type": "points", "seq": seq0 + 1 + k as u64, "points": [[x, y], [x + 4.0, y + 2.0, 0.7]]}),
        );
    }
    let end = seq0 + 1 + pieces as u64;
    ws.send_json(json!({"type": "end", "seq": end, "points": [[140, y + 3.0]]}));
    let a = ws.ack(end);
    assert_eq!(a["ok"], true, "{a}");
    a
}

#[test]
fn a_live_stroke_is_recorded_in_pieces_and_replays_to_the_same_file() {
    let (d, otx) = tmp();
    let st = start(&otx, small_limits());
    let mut a = Ws::page(st.addr);
    let mut b = Ws::page(st.addr);
    live_stroke(&mut a, 1, 90.0, [1.0, 0.0, 0.0], 6, false);
    live_stroke(&mut a, 20, 110.0, [0.0, 0.0, 1.0], 3, true);
    // The other page saw the pieces as they were painted.
    assert!(b.wait_pool()["spans"].as_u64().unwrap() > 0);
    a.send_json(json!({"type": "save", "seq": 40}));
    assert_eq!(a.ack(40)["ok"], true);
    let (code, script) = get_body(st.addr, "/api/script");
    assert_eq!(code, 200, "{script}");
    let v: serde_json::Value = serde_json::from_str(&script).unwrap();
    let strokes = v["views"][0]["strokes"].as_array().unwrap();
    assert_eq!(strokes.len(), 2, "{script}");
    // Merged or not, the pieces are those the server painted: at least one boundary.
    assert!(!strokes[0]["pieces"].as_array().unwrap().is_empty(), "{script}");
    assert_eq!(strokes[0]["points"].as_array().unwrap().len(), 2 + 2 * 6 + 1);
    assert_eq!(strokes[1]["mirror"], "x");
    assert!(replay(&script, d.path()) == std::fs::read(&otx).unwrap(), "the replayed script differs from the file");
    // One undo step per stroke.
    a.send_json(json!({"type": "undo", "seq": 41}));
    let u = a.ack(41);
    assert_eq!(u["stroke"]["seq"], 20, "{u}");
    let (_, script) = get_body(st.addr, "/api/script");
    let v: serde_json::Value = serde_json::from_str(&script).unwrap();
    assert_eq!(v["views"][0]["strokes"].as_array().unwrap().len(), 1);
}

#[test]
fn status_requests_get_an_ack() {
    let (_d, otx) = tmp();
    let st = start(&otx, small_limits());
    let mut a = Ws::page(st.addr);
    a.send_json(json!({"type": "status", "seq": 9}));
    let ack = a.ack(9);
    assert_eq!(ack["ok"], true, "{ack}");
    assert_eq!(ack["status"]["type"], "status");
    assert!(ack["status"]["nodes"].as_u64().unwrap() >= 1);
}

#[test]
fn a_stroke_that_touches_nothing_is_no_undo_step() {
    let (_d, otx) = tmp();
    let st = start(&otx, small_limits());
    let mut a = Ws::page(st.addr);
    // The corner of the view, far off the sphere.
    let mut s = stroke_request(3);
    s["stroke"]["points"] = json!([[2, 2], [12, 4]]);
    a.send_json(s);
    let ack = a.ack(3);
    assert_eq!(ack["ok"], true, "{ack}");
    assert_eq!(ack["logged"], false, "{ack}");
    a.send_json(json!({"type": "status", "seq": 4}));
    assert_eq!(a.ack(4)["status"]["can_undo"], false);
    a.send_json(json!({"type": "undo", "seq": 5}));
    assert_eq!(a.ack(5)["ok"], false);
    let (_, script) = get_body(st.addr, "/api/script");
    assert!(!script.contains("points"), "{script}");
}

#[test]
fn a_second_page_waits_for_the_open_stroke_and_both_land_once() {
    let (d, otx) = tmp();
    let st = start(&otx, small_limits());
    let mut a = Ws::page(st.addr);
    let mut b = Ws::page(st.addr);
    let mut s = brush([1.0, 0.0, 0.0]);
    s["points"] = json!([[60, 100]]);
    a.send_json(json!({"type": "begin", "seq": 1, "camera": camera(), "stroke": s}));
    assert_eq!(a.ack(1)["ok"], true);
    // B's whole stroke and undo arrive while A's stroke is open: they wait.
    b.send_json(stroke_request(1));
    a.send_json(json!({"type": "points", "seq": 2, "points": [[90, 100], [120, 104]]}));
    assert_eq!(a.ack(2)["ok"], true);
    a.send_json(json!({"type": "end", "seq": 3, "points": [[130, 104]]}));
    assert_eq!(a.ack(3)["ok"], true);
    let bb = b.ack(1);
    assert_eq!(bb["ok"], true, "{bb}");
    let (_, script) = get_body(st.addr, "/api/script");
    let v: serde_json::Value = serde_json::from_str(&script).unwrap();
    let n: usize = v["views"].as_array().unwrap().iter().map(|w| w["strokes"].as_array().unwrap().len()).sum();
    assert_eq!(n, 2, "{script}");
    a.send_json(json!({"type": "save", "seq": 4}));
    assert_eq!(a.ack(4)["ok"], true);
    assert!(replay(&script, d.path()) == std::fs::read(&otx).unwrap());
}

#[test]
fn points_without_a_stroke_and_bad_requests_are_refused_and_change_nothing() {
    let (_d, otx) = tmp();
    let st = start(&otx, small_limits());
    let mut a = Ws::page(st.addr);
    a.send_json(json!({"type": "points", "seq": 1, "points": [[1, 2]]}));
    assert!(a.ack(1)["error"].as_str().unwrap().contains("no stroke"));
    a.send_json(json!({"type": "end", "seq": 2}));
    assert_eq!(a.ack(2)["ok"], false);
    a.send_json(json!({"type": "begin", "seq": 3, "camera": camera(), "stroke": {"radius": 1e9, "points": []}}));
    assert!(a.ack(3)["error"].as_str().unwrap().contains("radius"));
    a.send_json(json!({"type": "begin", "seq": 4, "camera": {"eye": [0, 0, 0]}, "stroke": brush([1.0, 0.0, 0.0])}));
    assert!(a.ack(4)["error"].as_str().unwrap().contains("camera"));
    a.send_json(json!({"type": "frobnicate", "seq": 5}));
    assert_eq!(a.ack(5)["ok"], false);
    a.send_frame(1, b"{not json").unwrap();
    a.send_json(json!({"type": "status", "seq": 6}));
    let s = a.ack(6);
    assert_eq!(s["status"]["revision"], 0, "{s}");
}

#[test]
fn the_eyedropper_reads_the_octex_under_the_cursor() {
    let (_d, otx) = tmp();
    let st = start(&otx, small_limits());
    let mut a = Ws::page(st.addr);
    let mut s = stroke_request(1);
    s["stroke"]["radius"] = json!(30);
    s["stroke"]["color"] = json!([0.2, 0.4, 0.8]);
    s["stroke"]["hardness"] = json!(1);
    a.send_json(s);
    assert_eq!(a.ack(1)["ok"], true);
    // The sphere's front point, straight under the stroke.
    a.send_json(json!({"type": "lookup", "seq": 2, "point": [0, 0, 1], "normal": [0, 0, 1], "channel": "diffuse"}));
    let v = a.ack(2);
    assert_eq!(v["ok"], true, "{v}");
    let c: Vec<f64> = v["value"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert!((c[0] - 0.2).abs() < 0.01 && (c[1] - 0.4).abs() < 0.01 && (c[2] - 0.8).abs() < 0.01, "{v}");
    a.send_json(json!({"type": "lookup", "seq": 3, "point": [0, 0, -1], "normal": [0, 0, -1]}));
    let w = a.ack(3);
    assert_eq!(w["value"][0], 1.0, "the back is white: {w}");
    a.send_json(json!({"type": "lookup", "seq": 4, "point": [0, 0, 1], "channel": "nope"}));
    assert_eq!(a.ack(4)["ok"], false);
}

#[test]
fn a_channel_added_from_the_page_is_painted_and_sampled() {
    let (_d, otx) = tmp();
    let st = start(&otx, small_limits());
    let mut a = Ws::page(st.addr);
    a.send_json(json!({"type": "add_channel", "seq": 1, "spec": "roughness:f32=0.5"}));
    // The ack comes on this page's reply channel, the reload on the broadcast one: either
    // may arrive first.
    let (mut ack, mut reload) = (None, false);
    while ack.is_none() || !reload {
        let (op, p) = a.recv().expect("connection closed while waiting for the ack and the reload");
        if op == 1 {
            let v: serde_json::Value = serde_json::from_slice(&p).unwrap();
            reload |= v["type"] == "reload";
            if v["type"] == "ack" && v["seq"] == 1 {
                ack = Some(v);
            }
        }
    }
    let ack = ack.unwrap();
    assert_eq!(ack["ok"], true, "{ack}");
    assert_eq!(ack["channels"].as_array().unwrap().len(), 2);
    a.send_json(json!({"type": "add_channel", "seq": 2, "spec": "roughness:f32"}));
    assert!(a.ack(2)["error"].as_str().unwrap().contains("roughness"));
    a.send_json(json!({"type": "add_channel", "seq": 3, "spec": "bad spec"}));
    assert_eq!(a.ack(3)["ok"], false);
    // Paint the scalar channel with a value.
    let mut s = stroke_request(4);
    s["stroke"] = json!({"channel": "roughness", "value": 0.9, "radius": 30, "hardness": 1, "points": [[100, 100]]});
    a.send_json(s);
    assert_eq!(a.ack(4)["ok"], true);
    a.send_json(json!({"type": "lookup", "seq": 5, "point": [0, 0, 1], "normal": [0, 0, 1], "channel": "roughness"}));
    let v = a.ack(5);
    assert!((v["value"][0].as_f64().unwrap() - 0.9).abs() < 1e-3, "{v}");
    a.send_json(json!({"type": "lookup", "seq": 6, "point": [0, 0, -1], "normal": [0, 0, -1], "channel": "roughness"}));
    assert!((a.ack(6)["value"][0].as_f64().unwrap() - 0.5).abs() < 1e-6);
    // The file has both channels.
    a.send_json(json!({"type": "save", "seq": 7}));
    assert_eq!(a.ack(7)["ok"], true);
    let mesh = octex::mesh::load_model(MODEL).unwrap();
    let t = octex::io::load_for(&otx, &mesh, false).unwrap();
    assert_eq!(t.channels().iter().map(|c| c.name.clone()).collect::<Vec<_>>(), ["diffuse", "roughness"]);
    // A script cannot add a channel: the page is told why.
    let (code, why) = get_body(st.addr, "/api/script");
    assert_eq!(code, 409, "{why}");
    assert!(why.contains("channel"), "{why}");
}

#[test]
fn stale_temporaries_of_dead_saves_go_at_start_up() {
    let (d, otx) = tmp();
    let dead = d.path().join(".sphere.otx.tmp999999999.3");
    let alive = d.path().join(format!(".sphere.otx.tmp{}.3", 1));
    let other = d.path().join(".other.otx.tmp999999999.3");
    for f in [&dead, &alive, &other] {
        std::fs::write(f, b"half a file").unwrap();
    }
    let _st = start(&otx, small_limits());
    assert!(!dead.exists(), "a dead save's temporary file is removed");
    assert!(alive.exists(), "a running process's temporary file is left alone");
    assert!(other.exists(), "another file's temporary file is left alone");
}
