//! Soak (issue #10): 8 WebSocket clients paint (live and whole strokes), undo, redo and ask
//! for status, with hostile messages between, for `OCTEX_SOAK_SECS` seconds (default 6; the
//! issue's figure is a 60 s run). The server stays up, memory stays flat, every stroke lands
//! exactly once (checked against a model of the log built from the acks, in revision order),
//! and the saved file equals the replayed script byte for byte.

mod common;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::*;
use serde_json::json;

const CLIENTS: u64 = 8;

/// What RSS may grow over the second half beyond the document's own parts: the allocator's
/// slack (freed blocks it keeps, per-allocation headers of the log's small vectors, the
/// clients' own buffers in this process). Measured over two 240 s runs: 8.2 MiB (the log
/// then counted without its queue's spare capacity, whose doubling of 16,384 entries, about
/// 3 MiB, fell in that half) and 6.3 MiB. A leak of a kilobyte per request shows as about
/// 30 MiB over the second half of a 240 s run (about 30,000 requests); the default 20 s run is
/// too short to catch it: run the soak long, `OCTEX_SOAK_SECS=240`.
///
/// The allocator's slack itself settles only after about 10 s of this load (RSS beside the
/// document: +27 MiB in the first 2 s, +19 more by 6 s, +6 from 10 s to 20 s): a 6 s run's
/// second half fell in that warm-up and failed once in CI (19.0 MiB grown, 1.8 MiB of it the
/// document's), and locally one run in four. Over the second half of 20 s runs the unexplained
/// growth measured 3.5 and 3.7 MiB, hence the default of 20 s.
const UNEXPLAINED_MIB: f64 = 16.0;

/// A 1000-point zigzag across the image with a 2048-pixel brush at the least spacing.
const WORK_BOMB: &str = concat!(
    r#"{"type": "stroke", "camera": {"eye": [0, 0, 3]}, "stroke": {"radius": 2048, "spacing": 1e-6, "points": ["#,
    "[1, 1], [1000, 700], [1, 1], [1000, 700], [1, 1], [1000, 700], [1, 1], [1000, 700], [1, 1], [1000, 700],",
    "[1, 1], [1000, 700], [1, 1], [1000, 700], [1, 1], [1000, 700], [1, 1], [1000, 700], [1, 1], [1000, 700]",
    "]}}"
);

#[derive(Debug, Clone, Copy)]
enum Event {
    Logged(u64, u64),
    Undo(u64, u64),
    Redo(u64, u64),
}

/// What the document holds, from the status, in MiB.
#[derive(Debug, Clone, Copy)]
struct Doc {
    tree: f64,
    undo: f64,
    log: f64,
    nodes: u64,
    steps: u64,
}

fn rss_mib() -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|k| k.parse::<f64>().ok())
        .map_or(0.0, |k| k / 1024.0)
}

/// A small deterministic generator per client.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
}

fn color(client: u64, seq: u64) -> [f32; 3] {
    [client as f32 / 255.0, (seq % 256) as f32 / 255.0, (seq / 256 % 256) as f32 / 255.0]
}

/// Connection ids (the server names strokes by them) to the clients that opened them.
type Names = Arc<Mutex<std::collections::HashMap<u64, u64>>>;

fn connect(addr: std::net::SocketAddr, client: u64, names: &Names) -> (Ws, u64) {
    let (ws, id) = Ws::page_id(addr);
    names.lock().unwrap().insert(id, client);
    (ws, id)
}

fn run_client(
    addr: std::net::SocketAddr,
    client: u64,
    until: Instant,
    events: Arc<Mutex<Vec<(u64, Event)>>>,
    names: Names,
) -> (usize, usize) {
    let mut rng = Rng(client * 7919 + 1);
    let (mut ws, mut conn) = connect(addr, client, &names);
    // Seqs are unique per client across reconnections (they name strokes in the log).
    let mut seq = 0u64;
    let (mut ops, mut hostile) = (0, 0);
    let cam = json!({"eye": [0, 0, 3], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40, "width": 320, "height": 240});
    let record = |rev: &serde_json::Value, e: Event| {
        events.lock().unwrap().push((rev.as_u64().expect("a revision"), e));
    };
    while Instant::now() < until {
        ops += 1;
        let r = rng.next();
        let (x, y) = (110.0 + 100.0 * rng.next(), 70.0 + 100.0 * rng.next());
        if r < 0.4 {
            seq += 1;
            let s0 = seq;
            let brush = json!({"color": color(client, s0), "radius": 4.0 + 6.0 * rng.next(), "hardness": rng.next(),
                               "points": [[x, y]]});
            ws.send_json(json!({"type": "begin", "seq": s0, "camera": cam, "stroke": brush}));
            let n = 1 + (rng.next() * 5.0) as usize;
            for k in 0..n {
                seq += 1;
                let p = [x + 6.0 * (k + 1) as f32, y + 3.0 * (k as f32).sin()];
                ws.send_json(json!({"type": "points", "seq": seq, "points": [p, [p[0] + 2.0, p[1] + 1.0, 0.8]]}));
            }
            seq += 1;
            ws.send_json(json!({"type": "end", "seq": seq, "points": []}));
            let a = ws.ack(seq);
            assert_eq!(a["ok"], true, "client {client}: {a}");
            if a["logged"] == true {
                record(&a["revision"], Event::Logged(conn, s0));
            }
        } else if r < 0.55 {
            seq += 1;
            let stroke = json!({"color": color(client, seq), "radius": 3.0 + 8.0 * rng.next(),
                                "points": [[x, y], [x + 20.0 * rng.next(), y + 10.0]]});
            ws.send_json(json!({"type": "stroke", "seq": seq, "camera": cam, "stroke": stroke}));
            let a = ws.ack(seq);
            assert_eq!(a["ok"], true, "client {client}: {a}");
            if a["logged"] == true {
                record(&a["revision"], Event::Logged(conn, seq));
            }
        } else if r < 0.65 || r < 0.7 {
            seq += 1;
            let undo = r < 0.65;
            ws.send_json(json!({"type": if undo { "undo" } else { "redo" }, "seq": seq}));
            let a = ws.ack(seq);
            if a["ok"] == true {
                let id = (a["stroke"]["client"].as_u64().unwrap(), a["stroke"]["seq"].as_u64().unwrap());
                record(&a["revision"], if undo { Event::Undo(id.0, id.1) } else { Event::Redo(id.0, id.1) });
            }
        } else if r < 0.9 {
            seq += 1;
            ws.send_json(json!({"type": "status", "seq": seq}));
            assert_eq!(ws.ack(seq)["ok"], true);
        } else {
            hostile += 1;
            let h = rng.next();
            if h < 0.05 {
                // Over the message limit: the server closes (1009); reconnect.
                let big = vec![b' '; (1 << 20) + 10];
                let _ = ws.send_frame(1, &big);
                while let Some((op, _)) = ws.recv() {
                    if op == 8 {
                        break;
                    }
                }
                (ws, conn) = connect(addr, client, &names);
                continue;
            }
            let junk: &[&str] = &[
                "{not json",
                "[]",
                r#"{"type": "points", "points": [[1, 2]]}"#,
                r#"{"type": "end"}"#,
                r#"{"type": "begin", "camera": {"eye": [0, 0, 0]}, "stroke": {"points": []}}"#,
                r#"{"type": "stroke", "camera": {"eye": [0, 0, 3]}, "stroke": {"radius": "big", "points": [[1, 1]]}}"#,
                r#"{"type": "stroke", "camera": {"eye": [0, 0, 3]}, "stroke": {"radius": 1e30, "points": [[1, 1]]}}"#,
                r#"{"type": "points", "points": [[1e39, 2]]}"#,
                r#"{"type": "lookup", "point": [1, 2]}"#,
                r#"{"type": "add_channel", "spec": "a:b:c"}"#,
                r#"{"type": "cancel"}"#,
                r#"{"type": "view", "camera": {"eye": [1, 2, 3], "fov_y": -4}}"#,
                r#"{"type": 7}"#,
                // Work bombs (issue 10 item 3): each limit alone is met, but dabs x dab area is
                // far past the work budget; refused before painting, never logged. And an eye
                // so far that squared distances overflow.
                WORK_BOMB,
                r#"{"type": "stroke", "camera": {"eye": [1e30, 0, 0]}, "stroke": {"points": [[1, 1]]}}"#,
            ];
            let m = junk[(h * junk.len() as f32) as usize % junk.len()];
            let _ = ws.send_frame(if h > 0.97 { 2 } else { 1 }, m.as_bytes());
            seq += 1;
            ws.send_json(json!({"type": "status", "seq": seq}));
            assert_eq!(ws.ack(seq)["ok"], true, "the server answers after hostile input");
        }
    }
    (ops, hostile)
}

#[test]
fn eight_clients_paint_undo_and_misbehave_and_every_stroke_lands_once() {
    let secs: u64 = std::env::var("OCTEX_SOAK_SECS").ok().and_then(|s| s.parse().ok()).unwrap_or(20);
    let (d, otx) = tmp();
    let limits = octex_studio::Limits { undo_bytes: 64 << 20, ..octex_studio::Limits::default() };
    let st = start(&otx, limits);
    let start_at = Instant::now();
    let until = start_at + Duration::from_secs(secs);
    let events = Arc::new(Mutex::new(Vec::new()));
    let names: Names = Arc::default();
    let threads: Vec<_> = (1..=CLIENTS)
        .map(|c| {
            let (ev, nm) = (events.clone(), names.clone());
            let addr = st.addr;
            std::thread::spawn(move || run_client(addr, c, until, ev, nm))
        })
        .collect();
    // RSS beside what the document holds (tree and GPU pool, from the status), every 500 ms.
    let mut sampler = Ws::page(st.addr);
    let mut sample_seq = 1_000_000u64;
    let mut doc_mib = || {
        sample_seq += 1;
        sampler.send_json(json!({"type": "status", "seq": sample_seq}));
        let s = sampler.ack(sample_seq)["status"].clone();
        let mib = |k: &str| s[k].as_f64().unwrap_or(0.0) / f64::from(1 << 20);
        Doc {
            tree: mib("memory_bytes") + mib("gpu_bytes"),
            undo: mib("undo_bytes"),
            log: mib("log_bytes"),
            nodes: s["nodes"].as_u64().unwrap_or(0),
            steps: s["undo_steps"].as_u64().unwrap_or(0),
        }
    };
    let mut rss = Vec::new();
    let mut doc = Vec::new();
    while Instant::now() < until {
        rss.push((start_at.elapsed().as_secs_f64(), rss_mib()));
        doc.push(doc_mib());
        std::thread::sleep(Duration::from_millis(500));
    }
    let mut ops = 0;
    let mut hostile = 0;
    for t in threads {
        let (o, h) = t.join().expect("a client failed");
        ops += o;
        hostile += h;
    }
    rss.push((start_at.elapsed().as_secs_f64(), rss_mib()));
    doc.push(doc_mib());

    // The log the acks describe, in the order the painter applied them.
    let mut ev = events.lock().unwrap().clone();
    ev.sort_by_key(|e| e.0);
    let revs: Vec<u64> = ev.iter().map(|e| e.0).collect();
    assert!(revs.windows(2).all(|w| w[0] < w[1]), "two events share a revision");
    let mut model: Vec<(u64, u64)> = Vec::new();
    let mut logged = 0;
    for (_, e) in &ev {
        match *e {
            Event::Logged(c, s) => {
                logged += 1;
                model.push((c, s));
            }
            Event::Undo(c, s) => assert_eq!(model.pop(), Some((c, s)), "undo took back another stroke"),
            Event::Redo(c, s) => model.push((c, s)),
        }
    }
    // Strokes as (client, seq): the colour says which client painted it.
    let names = names.lock().unwrap().clone();
    let model: Vec<(u64, u64)> = model.iter().map(|&(conn, s)| (names[&conn], s)).collect();
    let mut page = Ws::page(st.addr);
    page.send_json(json!({"type": "save", "seq": 1}));
    assert_eq!(page.ack(1)["ok"], true);
    let (code, script) = get_body(st.addr, "/api/script");
    assert_eq!(code, 200, "{script}");
    let v: serde_json::Value = serde_json::from_str(&script).unwrap();
    let mut got = Vec::new();
    for view in v["views"].as_array().unwrap() {
        for s in view["strokes"].as_array().unwrap() {
            let c: Vec<f64> = s["color"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            let k = |x: f64| (x * 255.0).round() as u64;
            got.push((k(c[0]), k(c[1]) + 256 * k(c[2])));
        }
    }
    assert_eq!(got, model, "the script's strokes are not those the acks reported, once each, in order");
    let file = std::fs::read(&otx).unwrap();
    assert!(replay(&script, d.path()) == file, "the saved file differs from the replayed script");

    let half = rss.iter().filter(|r| r.0 >= secs as f64 / 3.0).map(|r| r.1).fold(f64::INFINITY, f64::min);
    let end = rss.last().map_or(0.0, |r| r.1);
    let peak = rss.iter().map(|r| r.1).fold(0.0, f64::max);
    eprintln!(
        "soak {secs} s: {ops} requests ({hostile} hostile), {logged} strokes logged, {} in the file, \
         RSS after a third {half:.0} MiB, end {end:.0} MiB, peak {peak:.0} MiB; file {} bytes",
        model.len(),
        file.len()
    );
    eprintln!("RSS (s, MiB; the document's tree + GPU pool, undo steps, stroke log, MiB; nodes, undo steps):");
    for (r, d) in rss.iter().zip(&doc).step_by(4) {
        eprintln!("  {:5.0} {:6.1}; {:5.1} {:5.1} {:5.1}; {} {}", r.0, r.1, d.tree, d.undo, d.log, d.nodes, d.steps);
    }
    assert!(logged > 20, "only {logged} strokes in {secs} s");
    // Flat: bounded by the undo budget (64 MiB here), not growing with the run.
    assert!(end < half + 96.0, "memory grew from {half:.0} to {end:.0} MiB");
    // And over the second half, RSS grows by no more than the document's own parts (tree and
    // GPU pool, undo journal, stroke log: each bounded, from the status) plus UNEXPLAINED_MIB.
    let mid = rss.iter().position(|r| r.0 >= secs as f64 / 2.0).unwrap_or(0);
    let (d0, d1) = (doc[mid], doc[doc.len() - 1]);
    let held = |d: Doc| d.tree + d.undo + d.log;
    let rss_grew = end - rss[mid].1;
    let doc_grew = held(d1) - held(d0);
    eprintln!(
        "second half ({:.0} s to the end): RSS grew {rss_grew:.1} MiB, the document {doc_grew:.1} MiB \
         (tree + pool {:+.1}, undo {:+.1}, log {:+.1})",
        rss[mid].0,
        d1.tree - d0.tree,
        d1.undo - d0.undo,
        d1.log - d0.log
    );
    assert!(
        rss_grew - doc_grew.max(0.0) < UNEXPLAINED_MIB,
        "RSS grew {rss_grew:.1} MiB over the second half, the document's parts {doc_grew:.1} MiB"
    );
}
