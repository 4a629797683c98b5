//! Painting at production scale (issue #13): grows a painted tree reproducibly by random
//! strokes through the engine API on a scanned model, and times the issue's table on it at
//! each size reached: a 64 px^2 dab, a dab 64 px across and a hard stroke over the whole view,
//! through the engine (on a clone of the tree, the clone not timed) and through
//! [`Session::apply_stroke`] (the path of `octex paint` and the studio, undo included: each
//! timed stroke is undone, untimed, so every round paints the same tree).
//!
//! ```text
//! cargo bench -p octex --bench scale                      # 12 k, 1 M and 5 M nodes
//! OCTEX_SCALE_SIZES=12000,1000000 cargo bench -p octex --bench scale
//! OCTEX_SCALE_ROUNDS=5 OCTEX_SCALE_SEED=1 OCTEX_SCALE_MODEL=path/to/mesh.off ...
//! OCTEX_SCALE_SOAK=20000 cargo bench -p octex --bench scale   # the soak run instead
//! OCTEX_SCALE_SOAK_COMPACT=0 ...                           # the soak, the session never compacting
//! OCTEX_SCALE_SOAK_RATIO=0.5 ...                          # the soak, compacting at that CompactPolicy::ratio
//! OCTEX_SCALE_SOAK_EVERY=200 ...                            # the soak's rows every 200 strokes (1000)
//! OCTEX_SCALE_CACHE=0 ...                                  # grow again, ignore the cache
//! OCTEX_SCALE_MEMORY=0 ...                                 # times only: no memory, pack, save
//! OCTEX_SCALE_CASES=0,1 ...                                # only these cases (0 dab 64 px^2,
//!                                                          # 1 dab 64 px across, 2 full view)
//! ```
//!
//! Growing 5 M nodes takes minutes, so the grown trees are cached as `.otx` files under
//! `target/octex-scale-cache/`, keyed by model, seed and size (and [`GROWTH_VERSION`]); a
//! later run loads them when every size asked for is there, and grows them again (and
//! rewrites the cache) when one is missing or does not load (the file format changed). A
//! loaded tree holds the same cells and samples as the grown one but in the file's
//! breadth-first slot order (the compact layout, [`Octex::compact`]), so compare figures
//! measured on the same kind of tree.
//!
//! When it grows the trees, the bench paints each stroke on a twin too, compacted whenever
//! [`CompactPolicy::default`] says so (as a [`Session`] does), and checks that both save
//! to the same bytes; at each size it times the grown tree, the same tree compacted, the
//! twin, and the compacted tree through a session with the default policy, interleaved.
//!
//! The growth is a pure function of the seed and the model (a splitmix64 stream, no
//! threads deciding anything): the same seed gives the same tree, stroke for stroke. Each
//! figure is the minimum over `OCTEX_SCALE_ROUNDS` interleaved rounds (the machine is
//! shared). The soak run paints scripted strokes with undos and redos in between on one
//! model and prints, every 1,000 strokes, the mean stroke time, the mean over the places
//! painted of each place's fastest stroke (the same strokes' cost, less moved by a busy
//! machine's slow stretches), a probe dab's time and memory; and, to tell the layout's share
//! of the probe from the content's, the strokes that compacted inline apart from the others,
//! and the probe through the engine on a copy of the tree as the strokes left it beside a
//! copy compacted (the same content in a loaded file's layout). Beside each minimum wall time
//! the bench prints the minimum CPU time of the process's threads over the same rounds
//! (Linux; parallel phases count every core's time; ticks of a few ms), which varies less
//! with the load.

#![allow(missing_docs)]

use std::time::{Duration, Instant};

use glam::Vec3;
use octex::paint::{
    apply_stroke_with, Brush, BrushColor, Camera, ProjectedSurface, Scratch, Session, Settings, Stroke,
};
use octex::{mesh, ChannelDesc, CompactPolicy, Octex, Surface};

#[path = "../tests/support/splitmix.rs"]
mod splitmix;
use splitmix::Rng;
#[path = "../tests/support/growth.rs"]
mod growth;
use growth::{growth_camera, growth_stroke};

fn env_or(name: &str, default: &str) -> String {
    std::env::var(name).unwrap_or_else(|_| default.to_string())
}

/// A tree grown by the same strokes as the plain one, compacted whenever the default
/// policy says so after a stroke (as a [`Session`] does): how many times and how long.
struct Compacting {
    tex: Octex,
    count: usize,
    time: Duration,
    paint: Duration,
}

/// Grows `tex` by random strokes until it holds at least `target` nodes; paints the same
/// strokes on `twin` (compacting it when due), timing each tree's strokes apart.
#[allow(clippy::too_many_arguments)]
fn grow(
    tex: &mut Octex,
    twin: &mut Compacting,
    s: &Surface,
    rng: &mut Rng,
    target: usize,
    scratch: &mut Scratch,
    strokes: &mut usize,
    paint: &mut Duration,
) {
    let extent = s.bounds().extent().max_element();
    let settings = Settings::default();
    let policy = CompactPolicy::default();
    while tex.node_count() < target {
        let cam = growth_camera(rng, s, extent);
        let proj = ProjectedSurface::new(s, &cam);
        for _ in 0..8 {
            let st = growth_stroke(rng);
            let t0 = Instant::now();
            apply_stroke_with(tex, s, &proj, &st, &settings, scratch).expect("growth stroke");
            *paint += t0.elapsed();
            let t0 = Instant::now();
            apply_stroke_with(&mut twin.tex, s, &proj, &st, &settings, scratch).expect("growth stroke");
            twin.paint += t0.elapsed();
            if policy.due(&twin.tex) {
                let t0 = Instant::now();
                twin.tex.compact();
                twin.time += t0.elapsed();
                twin.count += 1;
            }
            *strokes += 1;
            if tex.node_count() >= target {
                break;
            }
        }
    }
}

/// Bumped whenever the growth changes (strokes, cameras, stop rule), so that an old cache
/// entry is not mistaken for the tree a run would grow.
const GROWTH_VERSION: u32 = 1;

/// Where the tree grown to `size` nodes from `model` by `seed` is cached, or `None` when
/// caching is off (`OCTEX_SCALE_CACHE=0`).
fn cache_path(model: &str, seed: u64, size: usize) -> Option<std::path::PathBuf> {
    if env_or("OCTEX_SCALE_CACHE", "1") == "0" {
        return None;
    }
    let target = std::env::var("CARGO_TARGET_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target"));
    // FNV-1a of the model's path and length: a different model never hits the entry.
    let len = std::fs::metadata(model).map(|m| m.len()).unwrap_or(0);
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in model.bytes().chain(len.to_le_bytes()) {
        h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
    }
    Some(target.join("octex-scale-cache").join(format!("v{GROWTH_VERSION}-{h:016x}-seed{seed}-{size}.otx")))
}

/// The cached trees for every size, if all are there and load.
fn load_cached(model: &str, s: &Surface, seed: u64, sizes: &[usize]) -> Option<Vec<Octex>> {
    let mut out = Vec::new();
    for &size in sizes {
        let path = cache_path(model, seed, size)?;
        if !path.exists() {
            return None;
        }
        let t0 = Instant::now();
        match octex::io::load(&path) {
            Ok(mut t) => {
                // As the grown tree had them: the areas of the normal-tagged samples.
                t.update_sample_areas(s);
                println!("  cached tree {} loaded in {:.1} s", path.display(), t0.elapsed().as_secs_f64());
                out.push(t);
            }
            Err(e) => {
                println!("  cache {} does not load ({e}): growing again", path.display());
                return None;
            }
        }
    }
    Some(out)
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// CPU time the process's threads have run so far (the scheduler's count,
/// `/proc/self/task/*/schedstat`), zero where that is not available: beside the wall time,
/// a figure that moves less with the load of a shared machine (there a stroke waits for a
/// core as long as it runs). The count of a running thread moves at scheduler ticks (a few
/// ms), so it means something for strokes of tens of ms and more only. The thread that frees
/// undone steps is left out: it comes and goes between two readings, and the stroke does not
/// wait for it.
fn cpu_time() -> Duration {
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else { return Duration::ZERO };
    let mut ns = 0u64;
    for e in dir.flatten() {
        let comm = std::fs::read_to_string(e.path().join("comm")).unwrap_or_default();
        if comm.trim() == "octex-undo-free" {
            continue;
        }
        let stat = std::fs::read_to_string(e.path().join("schedstat")).unwrap_or_default();
        ns += stat.split_whitespace().next().and_then(|x| x.parse::<u64>().ok()).unwrap_or(0);
    }
    Duration::from_nanos(ns)
}

struct Case {
    name: &'static str,
    stroke: Stroke,
}

fn cases() -> Vec<Case> {
    let brush = |radius: f32, hardness: f32| Brush {
        color: BrushColor::Rgb([1.0, 0.0, 0.0]),
        radius,
        hardness,
        ..Brush::default()
    };
    vec![
        // 4.5 px radius: 64 pixels' area.
        Case { name: "dab 64 px^2", stroke: Stroke::new(brush(4.5, 0.8), &[[960.0, 540.0]]) },
        Case { name: "dab 64 px across", stroke: Stroke::new(brush(32.0, 0.8), &[[960.0, 540.0]]) },
        Case { name: "hard full view", stroke: Stroke::new(brush(2400.0, 1.0), &[[960.0, 540.0]]) },
    ]
}

/// Times every case on each tree of `trees` (a name, the tree, the session's compaction
/// policy) through the engine and through a session, all interleaved round by round, and
/// prints the minima.
fn measure(trees: &[(&str, &Octex, Option<CompactPolicy>)], s: &Surface, rounds: usize) {
    let b = s.bounds();
    let cam = Camera::framing(b.center(), b.extent().length() * 0.5, Vec3::Z, 1920, 1080);
    let proj = ProjectedSurface::new(s, &cam);
    let settings = Settings::default();
    let mut scratch = Scratch::default();
    let pick: Option<Vec<usize>> = std::env::var("OCTEX_SCALE_CASES")
        .ok()
        .map(|v| v.split(',').map(|x| x.trim().parse().expect("OCTEX_SCALE_CASES: case numbers")).collect());
    let cases: Vec<Case> = cases()
        .into_iter()
        .enumerate()
        .filter(|(i, _)| pick.as_ref().is_none_or(|p| p.contains(i)))
        .map(|(_, c)| c)
        .collect();
    let n = cases.len();
    struct Figures {
        session: Session,
        engine: Vec<Duration>,
        engine_prune: Vec<Duration>,
        sess: Vec<Duration>,
        engine_cpu: Vec<Duration>,
        sess_cpu: Vec<Duration>,
        undo: Vec<Duration>,
        // Bytes of journal each case's undo step holds: the pages its stroke copied (a
        // figure that, unlike the times, does not vary with the load of the machine).
        step_bytes: Vec<usize>,
    }
    let mut figs: Vec<Figures> = trees
        .iter()
        .map(|&(_, tex, policy)| {
            let mut session = Session::new(tex.clone(), s.clone());
            session.set_compaction(policy);
            session.prepare_view(&cam).unwrap();
            Figures {
                session,
                engine: vec![Duration::MAX; n],
                engine_prune: vec![Duration::MAX; n],
                sess: vec![Duration::MAX; n],
                engine_cpu: vec![Duration::MAX; n],
                sess_cpu: vec![Duration::MAX; n],
                undo: vec![Duration::MAX; n],
                step_bytes: vec![0; n],
            }
        })
        .collect();
    for _ in 0..rounds {
        for (&(_, tex, _), f) in trees.iter().zip(figs.iter_mut()) {
            for (i, c) in cases.iter().enumerate() {
                let mut t = tex.clone();
                let c0 = cpu_time();
                let t0 = Instant::now();
                let r = apply_stroke_with(&mut t, s, &proj, &c.stroke, &settings, &mut scratch).unwrap();
                let e = t0.elapsed();
                f.engine_cpu[i] = f.engine_cpu[i].min(cpu_time().saturating_sub(c0));
                if e < f.engine[i] {
                    f.engine[i] = e;
                    f.engine_prune[i] = r.timings.prune;
                }
                drop(t);
                let c0 = cpu_time();
                let t0 = Instant::now();
                f.session.apply_stroke(&cam, &c.stroke, &settings).unwrap();
                f.sess[i] = f.sess[i].min(t0.elapsed());
                f.sess_cpu[i] = f.sess_cpu[i].min(cpu_time().saturating_sub(c0));
                // Every earlier stroke was undone and the redo stack goes with a new stroke:
                // the journal holds this step alone.
                f.step_bytes[i] = f.session.journal().bytes();
                let t0 = Instant::now();
                assert!(f.session.undo().is_some(), "the stroke was recorded");
                f.undo[i] = f.undo[i].min(t0.elapsed());
            }
        }
    }
    for (&(name, tex, policy), f) in trees.iter().zip(&figs) {
        assert!(f.session.octex() == tex, "undo gave the tree back");
        println!(
            "  [{name}] {} slots, {} scattered; session compaction {}",
            tex.stats().slots,
            tex.scattered_slots(),
            if policy.is_some() { "on" } else { "off" }
        );
        for i in 0..n {
            println!(
                "  {:<18} engine {:>9.2} ms (prune+filter {:>8.2}; cpu {:>9.2})   Session {:>9.2} ms (cpu {:>9.2})   undo {:>8.2} ms   step {:>6.1} MB",
                cases[i].name,
                ms(f.engine[i]),
                ms(f.engine_prune[i]),
                ms(f.engine_cpu[i]),
                ms(f.sess[i]),
                ms(f.sess_cpu[i]),
                ms(f.undo[i]),
                f.step_bytes[i] as f64 / 1e6
            );
        }
        println!(
            "  session journal after the rounds: {} bytes; {} compactions in the session's strokes",
            f.session.journal().bytes(),
            f.session.compactions()
        );
    }
}

/// `tex` compacted, and the least of `runs` compaction times (each on a fresh clone).
fn compacted(tex: &Octex, runs: usize) -> (Octex, Duration) {
    let mut best = Duration::MAX;
    let mut out = None;
    for _ in 0..runs.max(1) {
        let mut c = tex.clone();
        let t0 = Instant::now();
        c.compact();
        best = best.min(t0.elapsed());
        out = Some(c);
    }
    (out.expect("at least one run"), best)
}

fn memory(tex: &Octex) {
    let st = tex.stats();
    let m = tex.memory();
    println!(
        "  memory: editable {:.1} bytes/node ({:.1} /leaf; nodes {} samples {} filtered {} areas {} normals {} extras {}), {} tagged samples",
        m.total() as f64 / tex.node_count() as f64,
        m.total() as f64 / st.leaves.max(1) as f64,
        m.nodes,
        m.samples,
        m.filtered,
        m.areas,
        m.normals,
        m.extras,
        st.extra_samples
    );
    let t0 = Instant::now();
    let packed = tex.pack();
    let tp = t0.elapsed();
    println!(
        "  packed: {:.2} bytes/leaf ({} bytes, {} leaves), pack {:.1} ms",
        packed.memory_bytes() as f64 / packed.leaf_count().max(1) as f64,
        packed.memory_bytes(),
        packed.leaf_count(),
        ms(tp)
    );
    let dir = std::env::temp_dir().join(format!("octex-scale-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("grown.otx");
    let t0 = Instant::now();
    octex::io::save(tex, &path).unwrap();
    let ts = t0.elapsed();
    let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    let t0 = Instant::now();
    let back = octex::io::load(&path).unwrap();
    let tl = t0.elapsed();
    println!(
        "  save {:.0} ms, load {:.0} ms, file {} bytes ({:.1} MB/s of editable memory saved)",
        ms(ts),
        ms(tl),
        size,
        m.total() as f64 / 1e6 / ts.as_secs_f64()
    );
    drop(back);
    let _ = std::fs::remove_dir_all(&dir);
}

fn load_model() -> (Surface, String) {
    let path = env_or("OCTEX_SCALE_MODEL", concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/models/bunny.off"));
    let m = mesh::load(std::path::Path::new(&path)).unwrap_or_else(|e| panic!("{path}: {e}"));
    (Surface::new(&m), path)
}

fn rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = s.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
}

/// Paints `strokes` scripted strokes with undos and redos between on one model; prints the
/// dab time, the tree and the journal every 1,000 strokes. The strokes come from a fixed
/// set of places (16 views, 8 stroke paths and brush sizes in each), each painted in a new
/// colour every time, so that the tree stops growing once every place has been painted
/// (`OCTEX_SCALE_SOAK_COMPACT=0`: the session never compacts).
fn soak(s: &Surface, strokes: usize, seed: u64) {
    let tex = Octex::new(s, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])]).unwrap();
    let mut session = Session::new(tex, s.clone());
    if env_or("OCTEX_SCALE_SOAK_COMPACT", "1") == "0" {
        session.set_compaction(None);
    } else if let Ok(r) = std::env::var("OCTEX_SCALE_SOAK_RATIO") {
        let ratio = r.parse().expect("OCTEX_SCALE_SOAK_RATIO: a number");
        session.set_compaction(Some(CompactPolicy { ratio, ..CompactPolicy::default() }));
    }
    let mut rng = Rng(seed);
    let extent = s.bounds().extent().max_element();
    let settings = Settings::default();
    // The places an artist comes back to, as in a real session: a view and a stroke in it.
    let views: Vec<Camera> = (0..16).map(|_| growth_camera(&mut rng, s, extent)).collect();
    let places: Vec<(usize, Stroke)> = (0..views.len() * 8).map(|k| (k / 8, growth_stroke(&mut rng))).collect();
    let b = s.bounds();
    let probe_cam = Camera::framing(b.center(), b.extent().length() * 0.5, Vec3::Z, 1920, 1080);
    let probe = &cases()[1].stroke;
    let probe_proj = ProjectedSurface::new(s, &probe_cam);
    let mut probe_scratch = Scratch::default();
    // The strokes of the window that ran a compaction inline, and their time.
    let mut compacting = (0u32, Duration::ZERO);
    let mut window = Duration::ZERO;
    let mut window_cpu = Duration::ZERO;
    let mut count = 0u32;
    // Each place's fastest stroke of the window (wall, cpu): the same strokes' cost, which a
    // busy machine's slow stretches raise less than they raise the mean.
    let mut fastest = vec![(Duration::MAX, Duration::MAX); places.len()];
    let every: usize = env_or("OCTEX_SCALE_SOAK_EVERY", "1000").parse().expect("OCTEX_SCALE_SOAK_EVERY: an integer");
    let every = every.max(1);
    let t_all = Instant::now();
    println!(
        "soak: {strokes} strokes from {} places; every {every}: strokes, nodes, slots, slots out of place, compactions, mean stroke ms (cpu), \
         places' fastest ms (cpu; the mean over the places painted in the window of each one's fastest stroke there), \
         probe dab ms (min of 3; cpu), editable MB, journal MB (undo steps), RSS MB; \
         then the strokes that compacted inline (count, mean ms), the mean of the others, and the probe through the \
         engine on a copy of the tree as it is and on a copy compacted (ms, min of 3 each, alternated): \
         the layout's share of the probe apart from the content's",
        places.len()
    );
    for i in 1..=strokes {
        let place = (rng.next() % places.len() as u64) as usize;
        let (view, shape) = &places[place];
        let mut st = shape.clone();
        st.brush.color = BrushColor::Rgb([rng.f(), rng.f(), rng.f()]);
        let c0 = cpu_time();
        let compactions = session.compactions();
        let t0 = Instant::now();
        session.apply_stroke(&views[*view], &st, &settings).unwrap();
        let (wall, cpu) = (t0.elapsed(), cpu_time().saturating_sub(c0));
        if session.compactions() != compactions {
            compacting = (compacting.0 + 1, compacting.1 + wall);
        }
        window += wall;
        window_cpu += cpu;
        fastest[place] = (fastest[place].0.min(wall), fastest[place].1.min(cpu));
        count += 1;
        match rng.next() % 10 {
            0 => {
                session.undo();
            }
            1 => {
                session.undo();
                session.undo();
                session.redo();
            }
            _ => {}
        }
        if i % every == 0 {
            let mut probe_t = Duration::MAX;
            let mut probe_cpu = Duration::MAX;
            // The dab on the layout the strokes left: a compaction that the probe would make
            // due is not run (its undo would take it back, and the next probe run it again).
            let policy = session.compaction();
            session.set_compaction(None);
            for _ in 0..3 {
                let c0 = cpu_time();
                let t0 = Instant::now();
                session.apply_stroke(&probe_cam, probe, &settings).unwrap();
                probe_t = probe_t.min(t0.elapsed());
                probe_cpu = probe_cpu.min(cpu_time().saturating_sub(c0));
                session.undo();
            }
            session.set_compaction(policy);
            // The same dab through the engine on copies: the layout the strokes left, and the
            // same tree compacted (the content alike, the layout a loaded file's).
            let mut compact = session.octex().clone();
            compact.compact();
            let (mut as_is_t, mut compact_t) = (Duration::MAX, Duration::MAX);
            for _ in 0..3 {
                for (tree, best) in [(session.octex(), &mut as_is_t), (&compact, &mut compact_t)] {
                    let mut t = tree.clone();
                    let t0 = Instant::now();
                    apply_stroke_with(&mut t, s, &probe_proj, probe, &settings, &mut probe_scratch).unwrap();
                    *best = (*best).min(t0.elapsed());
                }
            }
            drop(compact);
            let others = count - compacting.0;
            let others_ms = (ms(window) - ms(compacting.1)) / f64::from(others.max(1));
            let seen: Vec<_> = fastest.iter().filter(|f| f.0 != Duration::MAX).collect();
            let fastest_ms = |pick: fn(&(Duration, Duration)) -> Duration| {
                seen.iter().map(|f| ms(pick(f))).sum::<f64>() / seen.len().max(1) as f64
            };
            println!(
                "  {:>6} {:>9} {:>9} {:>9} {:>4} {:>8.2} ({:>7.2}) {:>8.2} ({:>7.2}) {:>8.2} ({:>7.2}) {:>8.1} {:>8.1} ({:>4}) {:>8.1}   {:>3} {:>7.2} {:>7.2}   {:>7.2} {:>7.2}",
                i,
                session.octex().node_count(),
                session.octex().stats().slots,
                session.octex().scattered_slots(),
                session.compactions(),
                ms(window) / count as f64,
                ms(window_cpu) / count as f64,
                fastest_ms(|f| f.0),
                fastest_ms(|f| f.1),
                ms(probe_t),
                ms(probe_cpu),
                session.octex().memory().total() as f64 / 1e6,
                session.journal().bytes() as f64 / 1e6,
                session.journal().undo_len(),
                rss_bytes().unwrap_or(0) as f64 / 1e6,
                compacting.0,
                ms(compacting.1) / f64::from(compacting.0.max(1)),
                others_ms,
                ms(as_is_t),
                ms(compact_t)
            );
            compacting = (0, Duration::ZERO);
            window = Duration::ZERO;
            window_cpu = Duration::ZERO;
            count = 0;
            fastest.fill((Duration::MAX, Duration::MAX));
        }
    }
    println!("soak: {:.1} s in all, {} compactions", t_all.elapsed().as_secs_f64(), session.compactions());
}

fn main() {
    // `cargo bench` passes `--bench`; `cargo test --benches` passes nothing: run only under
    // `cargo bench` (or with OCTEX_SCALE_SIZES set), the growth takes minutes.
    let args: Vec<String> = std::env::args().collect();
    if !args.iter().any(|a| a == "--bench") && std::env::var("OCTEX_SCALE_SIZES").is_err() {
        println!("scale: run with `cargo bench -p octex --bench scale` (see the file's docs)");
        return;
    }
    let seed: u64 = env_or("OCTEX_SCALE_SEED", "1").parse().expect("OCTEX_SCALE_SEED: an integer");
    let rounds: usize = env_or("OCTEX_SCALE_ROUNDS", "5").parse().expect("OCTEX_SCALE_ROUNDS: an integer");
    let memory_too = env_or("OCTEX_SCALE_MEMORY", "1") != "0";
    let (s, path) = load_model();
    if let Ok(n) = std::env::var("OCTEX_SCALE_SOAK") {
        soak(&s, n.parse().expect("OCTEX_SCALE_SOAK: an integer"), seed);
        return;
    }
    let sizes: Vec<usize> = env_or("OCTEX_SCALE_SIZES", "12000,1000000,5000000")
        .split(',')
        .map(|x| x.trim().parse().expect("OCTEX_SCALE_SIZES: integers"))
        .collect();
    println!("scale: {path} ({} triangles), seed {seed}, min of {rounds} rounds", s.len());
    if let Some(trees) = load_cached(&path, &s, seed, &sizes) {
        for tex in &trees {
            let st = tex.stats();
            println!("{} nodes ({} leaves, depth {}), from the cache", tex.node_count(), st.leaves, st.max_depth);
            measure(&[("loaded", tex, Some(CompactPolicy::default()))], &s, rounds);
            if memory_too {
                memory(tex);
            }
        }
        return;
    }
    let mut tex = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])]).unwrap();
    let mut twin = Compacting { tex: tex.clone(), count: 0, time: Duration::ZERO, paint: Duration::ZERO };
    let mut rng = Rng(seed);
    let mut scratch = Scratch::default();
    let mut strokes = 0;
    let mut paint = Duration::ZERO;
    let t_grow = Instant::now();
    for &size in &sizes {
        grow(&mut tex, &mut twin, &s, &mut rng, size, &mut scratch, &mut strokes, &mut paint);
        let st = tex.stats();
        println!(
            "{} nodes ({} leaves, depth {}), grown by {strokes} strokes ({:.1} s both trees, {:.1} s painting the plain one)",
            tex.node_count(),
            st.leaves,
            st.max_depth,
            t_grow.elapsed().as_secs_f64(),
            paint.as_secs_f64()
        );
        println!(
            "  plain: {} slots, {} scattered; twin (default policy): {:.1} s painting, {} compactions taking {:.1} s, {} slots, {} scattered",
            st.slots,
            tex.scattered_slots(),
            twin.paint.as_secs_f64(),
            twin.count,
            twin.time.as_secs_f64(),
            twin.tex.stats().slots,
            twin.tex.scattered_slots()
        );
        let same = octex::io::to_bytes(&tex).unwrap() == octex::io::to_bytes(&twin.tex).unwrap();
        println!("  the two trees save to the same bytes: {same}");
        assert!(same, "compaction changed what the strokes painted");
        if let Some(p) = cache_path(&path, seed, size) {
            let saved = std::fs::create_dir_all(p.parent().expect("a cache file has a folder"))
                .map_err(|e| octex::Error::io(p.clone(), e))
                .and_then(|()| octex::io::save(&tex, &p));
            if let Err(e) = saved {
                println!("  (not cached: {e})");
            }
        }
        // The grown layout against the compacted one (the same cells and samples), each
        // through a session that does not compact (so the grown figures stay the grown
        // layout's), the twin as a session would have left it, and the compacted tree
        // through the default policy (what users get: a stroke that allocates or frees
        // enough compacts after itself).
        let (c, tc) = compacted(&tex, 2);
        println!("  compaction: {:.1} ms (min of 2), {} slots after", ms(tc), c.stats().slots);
        measure(
            &[
                ("grown", &tex, None),
                ("compacted", &c, None),
                ("twin", &twin.tex, None),
                ("compacted, policy on", &c, Some(CompactPolicy::default())),
            ],
            &s,
            rounds,
        );
        if memory_too {
            memory(&tex);
            memory(&c);
        }
    }
}
