//! Issue 10 (hardening) from the command line: one line per error, argument errors included;
//! only regular files read; outputs that are not regular files never replaced; bounded
//! memory for `sample`, `render --size` and `--frames`; non-finite options refused; `bake`
//! failing on a texture it cannot load.

use std::path::Path;
use std::process::{Command, Output};

fn octex(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_octex")).args(args).output().unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Asserts a clean failure: exit code 2, one `error:` line holding every one of `needles`,
/// no panic, no clap tip or usage block.
fn assert_one_line(out: &Output, needles: &[&str]) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    for n in needles {
        assert!(lines[0].contains(n), "names {n}: {err}");
    }
    for bad in ["panicked", "RUST_BACKTRACE", "Usage:", "tip:"] {
        assert!(!err.contains(bad), "{err}");
    }
    err
}

fn new_sphere(path: &Path) {
    let o = octex(&["new", "builtin:sphere", "-o", s(path)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Item 8: "No such file or directory (os error 2): No such file or directory (os error 2)",
/// and `sample` printing the path twice.
#[test]
fn a_missing_file_is_named_once_with_its_cause_once() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.otx");
    let pts = dir.path().join("p.txt");
    std::fs::write(&pts, "0 0 1\n").unwrap();
    for args in [
        vec!["info", s(&missing)],
        vec!["sample", s(&missing), "builtin:sphere", "--points", s(&pts)],
        vec!["render", "builtin:sphere", "-o", "x.png", "--octex", s(&missing)],
    ] {
        let err = assert_one_line(&octex(&args), &[s(&missing)]);
        assert_eq!(err.matches(s(&missing)).count(), 1, "path once: {err}");
        assert_eq!(err.matches("os error 2").count(), 1, "cause once: {err}");
    }
}

/// Item 8: clap's errors printed a tip and a usage block; exit code 2 and one line now.
#[test]
fn argument_errors_are_one_line() {
    assert_one_line(&octex(&["render", "--bogus"]), &["--bogus"]);
    assert_one_line(&octex(&["new"]), &[]);
    assert_one_line(&octex(&["no-such-command"]), &["no-such-command"]);
    assert_one_line(&octex(&[]), &["subcommand"]);
    assert_one_line(&octex(&["render", "builtin:sphere", "-o", "x.png", "--spp", "many"]), &["--spp"]);
    // Help is not an error.
    let o = octex(&["render", "--help"]);
    assert_eq!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stdout).contains("--frames"));
}

/// Item 8: `--bump-scale -0.5` and `--frames -2..-1` were read as flags.
#[test]
fn negative_numbers_are_values() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("a.png");
    let o = octex(&["render", "builtin:sphere", "-o", s(&png), "--size", "8x8", "--spp", "1", "--bump-scale", "-0.5"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(png.is_file());
    let seq = dir.path().join("f.png");
    let o = octex(&["render", "builtin:sphere", "-o", s(&seq), "--size", "8x8", "--spp", "1", "--frames", "-2..-1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let frames: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.starts_with("f_"))
        .collect();
    assert_eq!(frames.len(), 2, "{frames:?}");
}

/// Item 8: an eye 1e30 away was reported as "up: must not be parallel".
#[test]
fn a_far_eye_is_reported_as_far() {
    let dir = tempfile::tempdir().unwrap();
    let cam = dir.path().join("cam.json");
    std::fs::write(&cam, r#"{"eye": [1e30, 0, 0]}"#).unwrap();
    let err = assert_one_line(
        &octex(&["render", "builtin:sphere", "-o", s(&dir.path().join("a.png")), "--camera", s(&cam)]),
        &["eye", "far"],
    );
    assert!(!err.contains("parallel"), "{err}");
}

/// Item 4: `/dev/zero` (or a symlink to it) as any input was read until memory ran out.
#[test]
fn special_files_are_refused_as_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let otx = dir.path().join("a.otx");
    new_sphere(&otx);
    let zero_link = dir.path().join("zero.otx");
    std::os::unix::fs::symlink("/dev/zero", &zero_link).unwrap();
    let pts = dir.path().join("p.txt");
    std::fs::write(&pts, "0 0 1\n").unwrap();
    let png = dir.path().join("a.png");
    let script = dir.path().join("s.json");
    std::fs::write(&script, r#"{"views": [{"camera": {"eye": [0, 0, 3]}, "strokes": []}]}"#).unwrap();
    let folder = dir.path();
    for (args, named) in [
        (vec!["info", "/dev/zero"], "/dev/zero"),
        (vec!["info", s(&zero_link)], s(&zero_link)),
        (vec!["info", s(folder)], s(folder)),
        (vec!["channels", "/dev/zero"], "/dev/zero"),
        (vec!["sample", "/dev/zero", "builtin:sphere", "--points", s(&pts)], "/dev/zero"),
        (vec!["sample", s(&otx), "builtin:sphere", "--points", "/dev/zero"], "/dev/zero"),
        (vec!["render", "builtin:sphere", "-o", s(&png), "--camera", "/dev/zero"], "/dev/zero"),
        (vec!["render", "builtin:sphere", "-o", s(&png), "--octex", "/dev/zero"], "/dev/zero"),
        (vec!["paint", "builtin:sphere", s(&otx), "--script", "/dev/zero"], "/dev/zero"),
        (vec!["paint", "builtin:sphere", "/dev/zero", "--script", s(&script)], "/dev/zero"),
        (vec!["new", "/dev/zero", "-o", s(&otx)], "/dev/zero"),
        (vec!["bake", "builtin:sphere", "-o", s(&otx), "--texture", "/dev/zero"], "/dev/zero"),
    ] {
        assert_one_line(&octex(&args), &[named, "not a regular file"]);
    }
    // A symlink to a regular file is fine.
    let link = dir.path().join("link.otx");
    std::os::unix::fs::symlink(&otx, &link).unwrap();
    assert!(octex(&["info", s(&link)]).status.success());
}

/// Item 4: a save replaced a FIFO, a folder or `/dev/full` with a regular file, and a
/// symlink with a file; now the first are refused and the link is written through.
#[test]
fn outputs_replace_only_regular_files() {
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("fifo.otx");
    let made = Command::new("mkfifo").arg(&fifo).status().map(|s| s.success()).unwrap_or(false);
    if made {
        assert_one_line(&octex(&["new", "builtin:sphere", "-o", s(&fifo)]), &[s(&fifo), "not a regular file"]);
        assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo(), "the FIFO is still there");
        let png_fifo = dir.path().join("fifo.png");
        assert!(Command::new("mkfifo").arg(&png_fifo).status().unwrap().success());
        assert_one_line(
            &octex(&["render", "builtin:sphere", "-o", s(&png_fifo), "--size", "8x8"]),
            &[s(&png_fifo), "not a regular file"],
        );
    }
    let sub = dir.path().join("sub.otx");
    std::fs::create_dir(&sub).unwrap();
    assert_one_line(&octex(&["new", "builtin:sphere", "-o", s(&sub)]), &[s(&sub), "not a regular file"]);
    assert!(sub.is_dir());
    assert_one_line(&octex(&["new", "builtin:sphere", "-o", "/dev/full"]), &["/dev/full", "not a regular file"]);
    assert!(std::fs::symlink_metadata("/dev/full").unwrap().file_type().is_char_device());

    // Through a symlink (relative, to a file that does not exist yet): the link stays a
    // link and its target becomes a readable octex.
    let link = dir.path().join("link.otx");
    std::os::unix::fs::symlink("target.otx", &link).unwrap();
    let o = octex(&["new", "builtin:sphere", "-o", s(&link), "--color", "1,0,0"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    let target = dir.path().join("target.otx");
    assert!(target.is_file());
    assert!(octex(&["info", s(&target)]).status.success());
}

/// Item 2: `sample` held every point, value and JSON object at once (810 bytes a point);
/// it now streams in batches. Past a batch boundary every point still gets its own value:
/// the sphere's front (painted red from +z) reads red and its back white.
#[test]
fn sample_streams_across_batches_with_every_point_answered() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("full.json");
    std::fs::write(
        &script,
        r#"{"views": [{"camera": {"eye": [0, 0, 3], "width": 320, "height": 240},
        "strokes": [{"color": [1, 0, 0], "radius": 1000, "hardness": 1, "points": [[160, 120]]}]}]}"#,
    )
    .unwrap();
    let otx = dir.path().join("sphere.otx");
    let o = octex(&["paint", "builtin:sphere", s(&otx), "--script", s(&script)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // A Fibonacci sphere of points on the unit sphere (with normals), more than one batch.
    let n = 70_000usize;
    let mut text = String::from("# points\n");
    let mut z_of = Vec::with_capacity(n);
    for i in 0..n {
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
        let r = (1.0 - z * z).sqrt();
        let a = i as f64 * 2.399963229728653;
        let (x, y) = (r * a.cos(), r * a.sin());
        text.push_str(&format!("{x} {y} {z} {x} {y} {z}\n"));
        z_of.push(z);
    }
    let pts = dir.path().join("p.txt");
    std::fs::write(&pts, text).unwrap();
    let o = octex(&["sample", s(&otx), "builtin:sphere", "--points", s(&pts)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let v = v.as_array().unwrap();
    assert_eq!(v.len(), n);
    let mut checked = [0usize; 2];
    for (i, (val, z)) in v.iter().zip(&z_of).enumerate() {
        let green = val["diffuse"][1].as_f64().unwrap();
        if *z > 0.9 {
            assert!(green < 0.05, "point {i} (z {z}) on the painted front: {val}");
            checked[0] += 1;
        } else if *z < -0.5 {
            assert!(green > 0.95, "point {i} (z {z}) on the unpainted back: {val}");
            checked[1] += 1;
        }
    }
    assert!(checked[0] > 1000 && checked[1] > 10000, "{checked:?}");
    // A bad line, even the last, prints nothing on stdout.
    let bad = dir.path().join("bad.txt");
    std::fs::write(&bad, "0 0 1\n".repeat(70_000) + "0 0\n").unwrap();
    let o = octex(&["sample", s(&otx), "builtin:sphere", "--points", s(&bad)]);
    assert_one_line(&o, &[&format!("{}:70001", s(&bad))]);
    assert!(o.stdout.is_empty());
}

/// Item 7: `render --size 16384x16384` took 5.2 GB; `--frames` at the extremes of i64
/// overflowed; `--bump-scale nan` was accepted.
#[test]
fn render_limits_are_checked_before_work() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("a.png");
    assert_one_line(&octex(&["render", "builtin:sphere", "-o", s(&png), "--size", "16384x16384"]), &["16384x16384"]);
    let cam = dir.path().join("cam.json");
    std::fs::write(&cam, r#"{"eye": [0, 0, 3], "width": 16384, "height": 16384}"#).unwrap();
    assert_one_line(&octex(&["render", "builtin:sphere", "-o", s(&png), "--camera", s(&cam)]), &["pixels"]);
    let extremes = format!("{}..{}", i64::MIN, i64::MAX);
    assert_one_line(&octex(&["render", "builtin:sphere", "-o", s(&png), "--frames", &extremes]), &["--frames"]);
    for (flag, v) in [("--bump-scale", "nan"), ("--bump-scale", "inf"), ("--time", "nan"), ("--fps", "nan")] {
        assert_one_line(&octex(&["render", "builtin:sphere", "-o", s(&png), "--size", "8x8", flag, v]), &[flag]);
    }
    assert!(!png.exists());
}

/// Item 7: `bake` exited 0 with a warning when the model's texture failed to load, and took
/// `--max-depth` up to 255 while paint stops at the tree's limit.
#[test]
fn bake_fails_on_an_unloadable_texture_and_an_excess_depth() {
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("tri.obj");
    std::fs::write(
        &obj,
        "mtllib tri.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl m\nf 1/1 2/2 3/3\n",
    )
    .unwrap();
    std::fs::write(dir.path().join("tri.mtl"), "newmtl m\nmap_Kd missing.png\n").unwrap();
    let out = dir.path().join("tri.otx");
    let o = octex(&["bake", s(&obj), "-o", s(&out)]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.lines().any(|l| l.starts_with("error: ") && l.contains("missing.png")), "{err}");
    assert!(!out.exists());
    let limit = octex::tree::MAX_DEPTH; // where paint stops
    let o = octex(&["bake", "builtin:sphere", "-o", s(&out), "--max-depth", &(limit + 1).to_string()]);
    assert_one_line(&o, &["--max-depth"]);
    let o = octex(&["bake", "builtin:sphere", "-o", s(&out), "--max-depth", &limit.to_string(), "--max-nodes", "1000"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `--max-memory`: a command past the budget refuses before allocating, in one line that
/// names the budget and what it needed; within the default budget the same commands work.
#[test]
fn max_memory_is_honoured_by_paint_info_and_render() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("s.json");
    std::fs::write(
        &script,
        r#"{"views": [{"camera": {"eye": [0, 0, 3], "width": 1024, "height": 1024},
        "strokes": [{"color": [1, 0, 0], "radius": 700, "hardness": 0, "points": [[512, 512]]}]}]}"#,
    )
    .unwrap();
    let otx = dir.path().join("a.otx");
    // 1024 x 1024 pixels of stroke buffers (76 MiB) in 16 MiB: refused, nothing written.
    let o = octex(&["--max-memory", "16M", "paint", "builtin:sphere", s(&otx), "--script", s(&script)]);
    let err =
        assert_one_line(&o, &["per-pixel buffers", "needs 77 MiB", "over the memory budget of 16 MiB", "--max-memory"]);
    assert!(!otx.exists(), "{err}");
    // The default budget paints it; the flag goes after the subcommand too.
    let o = octex(&["paint", "builtin:sphere", s(&otx), "--script", s(&script)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = octex(&["paint", "builtin:sphere", s(&otx), "--script", s(&script), "--max-memory", "4G"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Loading the painted tree in 64 KiB: refused, naming the file and the tree's size.
    assert_one_line(
        &octex(&["--max-memory", "64K", "info", s(&otx)]),
        &[s(&otx), "the tree (", "over the memory budget of 64 KiB"],
    );
    assert!(octex(&["info", s(&otx)]).status.success());
    // A 4096 x 4096 render's buffers in 64 MiB.
    let png = dir.path().join("a.png");
    assert_one_line(
        &octex(&["render", "builtin:sphere", "-o", s(&png), "--size", "4096x4096", "--max-memory", "64M"]),
        &["render: the image buffers of 4096x4096", "over the memory budget of 64 MiB"],
    );
    assert!(!png.exists());
    assert_one_line(&octex(&["--max-memory", "lots", "models"]), &["--max-memory", "lots"]);
}
