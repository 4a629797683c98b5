//! `octex new`, `bake`, `info`, `sample` and `models` from the command line, and the one-line
//! error contract (exit code 2, no panic) for bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn octex(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_octex")).args(args).output().unwrap()
}

fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/models")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Asserts a clean failure: exit code 2, one `error:` line naming `name`, no panic.
fn assert_clean_error(out: &Output, name: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    assert!(lines[0].contains(name), "names {name}: {err}");
    assert!(!err.contains("panicked") && !err.contains("RUST_BACKTRACE"), "{err}");
}

#[test]
fn new_info_and_sample_agree() {
    let dir = tempfile::tempdir().unwrap();
    let otx = dir.path().join("red.otx");
    let out = octex(&["new", "builtin:sphere", "-o", s(&otx), "--color", "1,0,0.5"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let info = octex(&["info", s(&otx), "--json"]);
    assert!(info.status.success());
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    for key in
        ["nodes", "leaves", "parents", "max_depth", "avg_children_per_parent", "memory_bytes", "file_bytes", "channels"]
    {
        assert!(v.get(key).is_some(), "info --json has {key}: {v}");
    }
    assert_eq!(v["nodes"], 1);
    assert_eq!(v["channels"][0]["name"], "diffuse");
    assert_eq!(v["channels"][0]["type"], "rgb8");
    assert_eq!(v["file_bytes"].as_u64().unwrap(), std::fs::metadata(&otx).unwrap().len());

    let pts = dir.path().join("p.txt");
    std::fs::write(&pts, "0 0 1\n0 0 -1 0 0 -1\n").unwrap();
    let out = octex(&["sample", s(&otx), "builtin:sphere", "--points", s(&pts)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v.as_array().unwrap().len(), 2);
    let c: Vec<f64> = v[0]["diffuse"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert!((c[0] - 1.0).abs() < 1e-6 && c[1].abs() < 1e-6 && (c[2] - 128.0 / 255.0).abs() < 1e-3, "{c:?}");
}

#[test]
fn bake_then_sample_finds_the_texture() {
    let dir = tempfile::tempdir().unwrap();
    // A 4x4 texture, left half red and right half blue, on the unit square.
    let img = dir.path().join("t.png");
    let mut px = image::RgbImage::new(4, 4);
    for (x, _, p) in px.enumerate_pixels_mut() {
        *p = if x < 2 { image::Rgb([255, 0, 0]) } else { image::Rgb([0, 0, 255]) };
    }
    px.save(&img).unwrap();
    let otx = dir.path().join("sq.otx");
    let out = octex(&["bake", "builtin:square", "-o", s(&otx), "--texture", s(&img)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let pts = dir.path().join("p.txt");
    std::fs::write(&pts, "0.3 0.5 0\n0.7 0.5 0\n").unwrap();
    let out = octex(&["sample", s(&otx), "builtin:square", "--points", s(&pts)]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // Leaf cells are up to 1.5 texels wide and take the bilinear value at their surface.
    let c = |i: usize, k: usize| v[i]["diffuse"][k].as_f64().unwrap();
    assert!(c(0, 0) > 0.8 && c(0, 2) < 0.2, "left is red: {v}");
    assert!(c(1, 2) > 0.8 && c(1, 0) < 0.2, "right is blue: {v}");
}

#[test]
fn models_lists_the_builtins() {
    let out = octex(&["models"]);
    let text = String::from_utf8_lossy(&out.stdout);
    for name in ["figure-eight", "sphere", "cylinder", "wing", "square", "teapot"] {
        assert!(text.contains(&format!("builtin:{name}")), "{text}");
    }
}

#[test]
fn bad_input_gives_one_line_and_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let out_otx = dir.path().join("o.otx");
    // Malformed meshes.
    for f in ["malformed.obj", "malformed2.obj"] {
        let p = models().join("invalid").join(f);
        assert_clean_error(&octex(&["new", s(&p), "-o", s(&out_otx)]), f);
    }
    assert!(!out_otx.exists(), "nothing written for a bad model");
    // Not an .otx, a truncated .otx, a corrupted .otx.
    let bunny = models().join("bunny.off");
    assert_clean_error(&octex(&["info", s(&bunny)]), "bunny.off");
    let good = dir.path().join("g.otx");
    assert!(octex(&["new", "builtin:sphere", "-o", s(&good)]).status.success());
    let bytes = std::fs::read(&good).unwrap();
    let cut = dir.path().join("cut.otx");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    assert_clean_error(&octex(&["info", s(&cut)]), "cut.otx");
    let mut bad = bytes.clone();
    let n = bad.len() - 3;
    bad[n] ^= 0xff;
    let corrupt = dir.path().join("corrupt.otx");
    std::fs::write(&corrupt, &bad).unwrap();
    assert_clean_error(&octex(&["info", s(&corrupt)]), "corrupt.otx");
    // A missing file, an unknown builtin, a wrong mesh for the octex, a bad points file.
    assert_clean_error(&octex(&["info", "/nonexistent/x.otx"]), "x.otx");
    assert_clean_error(&octex(&["new", "builtin:nope", "-o", s(&out_otx)]), "nope");
    let pts = dir.path().join("p.txt");
    std::fs::write(&pts, "0 0\n").unwrap();
    assert_clean_error(&octex(&["sample", s(&good), "builtin:sphere", "--points", s(&pts)]), "p.txt");
    std::fs::write(&pts, "0 0 0\n").unwrap();
    assert_clean_error(&octex(&["sample", s(&good), "builtin:cylinder", "--points", s(&pts)]), "g.otx");
    assert!(octex(&["sample", s(&good), "builtin:cylinder", "--points", s(&pts), "--force"]).status.success());
    // Bad colour.
    let out = octex(&["new", "builtin:sphere", "-o", s(&out_otx), "--color", "red"]);
    assert_eq!(out.status.code(), Some(2));
}
