//! Channels from the command line: `octex new --channel`, `octex bake --channel`, `octex
//! channels` (list, add, remove, rename), scripts painting scalar channels, and the bad-input
//! contract: one `error:` line naming the problem, exit code 2, the file untouched.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn octex(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_octex")).args(args).output().unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn ok(out: &Output) -> String {
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Asserts a clean failure: exit code 2, one `error:` line containing every one of `names`.
fn assert_clean_error(out: &Output, names: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    for n in names {
        assert!(lines[0].contains(n), "names {n}: {err}");
    }
    assert!(!err.contains("panicked") && !err.contains("RUST_BACKTRACE"), "{err}");
}

/// `octex sample` at `points` (lines of `x y z [nx ny nz]`): one JSON object per point.
fn sample(otx: &Path, model: &str, points: &str) -> Vec<serde_json::Value> {
    let dir = otx.parent().unwrap();
    let pts = dir.join("points.txt");
    std::fs::write(&pts, points).unwrap();
    let out = ok(&octex(&["sample", s(otx), model, "--points", s(&pts)]));
    serde_json::from_str::<serde_json::Value>(&out).unwrap().as_array().unwrap().clone()
}

fn comps(v: &serde_json::Value) -> Vec<f64> {
    v.as_array().unwrap_or_else(|| panic!("{v}")).iter().map(|x| x.as_f64().unwrap()).collect()
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

const FOUR: [&str; 4] = ["base_color:rgb8=0.8,0.4,0.2", "roughness:f32=0.35", "metallic:f32=1", "height:f32"];

fn new_four(dir: &Path) -> PathBuf {
    let otx = dir.join("four.otx");
    let mut args = vec!["new", "builtin:sphere", "-o", s(&otx)];
    for c in FOUR {
        args.extend(["--channel", c]);
    }
    let line = ok(&octex(&args));
    assert!(line.contains("base_color:rgb8=0.8,0.4,0.2 roughness:f32=0.35 metallic:f32=1 height:f32=0"), "{line}");
    otx
}

#[test]
fn new_makes_the_channels_given_and_info_channels_and_sample_agree() {
    let dir = tempfile::tempdir().unwrap();
    let otx = new_four(dir.path());
    // `octex channels` lists specs that read back as the ones given (the default filled in).
    let listed = ok(&octex(&["channels", s(&otx)]));
    assert_eq!(listed.lines().collect::<Vec<_>>(), [FOUR[0], FOUR[1], FOUR[2], "height:f32=0"]);
    let v: serde_json::Value = serde_json::from_str(&ok(&octex(&["channels", s(&otx), "--json"]))).unwrap();
    assert_eq!(v[1]["name"], "roughness");
    assert_eq!(v[1]["type"], "f32");
    assert_eq!(comps(&v[1]["default"]), [0.35]);
    assert_eq!(comps(&v[0]["default"]), [0.8, 0.4, 0.2]);
    // `octex info` shows each channel's type and default, as text and as JSON.
    let info = ok(&octex(&["info", s(&otx)]));
    assert!(info.contains("base_color (rgb8, base [0.8, 0.4, 0.2])"), "{info}");
    assert!(info.contains("roughness (f32, base [0.35])"), "{info}");
    let j: serde_json::Value = serde_json::from_str(&ok(&octex(&["info", s(&otx), "--json"]))).unwrap();
    assert_eq!(j["channels"].as_array().unwrap().len(), 4);
    assert_eq!(j["channels"][3]["name"], "height");
    assert_eq!(j["channels"][3]["type"], "f32");
    // Every point holds every default; 8-bit colours as their nearest 8-bit value.
    let q = |x: f64| (x * 255.0).round() / 255.0;
    for p in sample(&otx, "builtin:sphere", "0 0 1\n0.6 0.8 0 0.6 0.8 0\n0 -1 0\n") {
        assert!(close(&comps(&p["base_color"]), &[q(0.8), q(0.4), q(0.2)], 1e-6), "{p}");
        assert!(close(&comps(&p["roughness"]), &[0.35], 1e-6), "{p}");
        assert_eq!(comps(&p["metallic"]), [1.0]);
        assert_eq!(comps(&p["height"]), [0.0]);
    }
    // Without --channel: one white `diffuse`, as before; --color still sets it.
    let plain = dir.path().join("plain.otx");
    ok(&octex(&["new", "builtin:sphere", "-o", s(&plain), "--color", "0,1,0"]));
    assert_eq!(ok(&octex(&["channels", s(&plain)])).trim(), "diffuse:rgb8=0,1,0");
}

#[test]
fn channels_add_rename_remove_edit_in_place_and_keep_the_paint() {
    let dir = tempfile::tempdir().unwrap();
    let otx = new_four(dir.path());
    // Paint the height channel on the front of the sphere, and the colour there too.
    let script = dir.path().join("s.json");
    std::fs::write(
        &script,
        r#"{"views": [{"camera": {"eye": [0, 0, 3], "width": 200, "height": 200},
            "strokes": [{"channel": "height", "value": 0.75, "radius": 40, "hardness": 1, "points": [[100, 100]]},
                        {"channel": "base_color", "color": [0, 0, 1], "radius": 40, "hardness": 1,
                         "points": [[100, 100]]}]}]}"#,
    )
    .unwrap();
    ok(&octex(&["paint", "builtin:sphere", s(&otx), "--script", s(&script)]));
    let pts = "0 0 1 0 0 1\n0 0 -1 0 0 -1\n";
    let painted = sample(&otx, "builtin:sphere", pts);
    assert!(close(&comps(&painted[0]["height"]), &[0.75], 1e-6), "{}", painted[0]);
    assert!(close(&comps(&painted[0]["base_color"]), &[0.0, 0.0, 1.0], 1e-6), "{}", painted[0]);
    assert_eq!(comps(&painted[1]["height"]), [0.0], "the back is not painted");

    let line = ok(&octex(&["channels", s(&otx), "add", "decal:rgba16f=0,0,0,0"]));
    assert!(line.starts_with("added decal:rgba16f=0,0,0,0 to "), "{line}");
    let line = ok(&octex(&["channels", s(&otx), "rename", "height", "bump_height"]));
    assert!(line.contains("renamed height to bump_height"), "{line}");
    let line = ok(&octex(&["channels", s(&otx), "remove", "metallic"]));
    assert!(line.contains("removed metallic:f32=1") && line.contains("base_color, roughness, bump_height, decal"));
    assert_eq!(
        ok(&octex(&["channels", s(&otx)])).lines().collect::<Vec<_>>(),
        [FOUR[0], FOUR[1], "bump_height:f32=0", "decal:rgba16f=0,0,0,0"]
    );
    // The paint survived every edit; the new channel holds its default everywhere.
    let after = sample(&otx, "builtin:sphere", pts);
    for (a, b) in after.iter().zip(&painted) {
        assert_eq!(a["base_color"], b["base_color"]);
        assert_eq!(a["roughness"], b["roughness"]);
        assert_eq!(a["bump_height"], b["height"]);
        assert!(a.get("metallic").is_none() && a.get("height").is_none(), "{a}");
        assert_eq!(comps(&a["decal"]), [0.0; 4]);
    }
    // No temporary file is left beside it.
    let names: Vec<String> =
        std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert!(names.iter().all(|n| !n.contains(".tmp")), "{names:?}");
    // The help says an edit cannot be undone except from a copy.
    let help = ok(&octex(&["channels", "--help"]));
    assert!(help.contains("no undo") && help.contains("keep a copy"), "{help}");
}

#[test]
fn bad_channel_input_is_one_line_exit_2_and_the_file_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let otx = new_four(dir.path());
    let before = std::fs::read(&otx).unwrap();
    let f = s(&otx);
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        // Unknown channel.
        (vec!["channels", f, "remove", "specular"], vec!["\"specular\"", "base_color, roughness, metallic, height"]),
        (vec!["channels", f, "rename", "specular", "spec"], vec!["\"specular\""]),
        // Duplicate name.
        (vec!["channels", f, "add", "roughness:f32=0.9"], vec!["\"roughness\"", "already"]),
        (vec!["channels", f, "rename", "metallic", "roughness"], vec!["\"roughness\"", "already exists"]),
        // Unknown type.
        (vec!["channels", f, "add", "mask:rgb9"], vec!["\"rgb9\"", "unknown type"]),
        // Default of the wrong length.
        (vec!["channels", f, "add", "mask:f32=1,0,0"], vec!["\"mask\"", "one number", "got 3"]),
        (vec!["channels", f, "add", "mask:rgb8=1,0"], vec!["\"mask\"", "R,G,B", "got 2"]),
        // A bad name, a bad number, a missing type, an out-of-range 8-bit component.
        (vec!["channels", f, "add", "my mask:f32"], vec!["\"my mask\""]),
        (vec!["channels", f, "rename", "metallic", "9lives"], vec!["\"9lives\""]),
        (vec!["channels", f, "add", "mask:f32=lots"], vec!["\"lots\""]),
        (vec!["channels", f, "add", "mask"], vec!["\"mask\"", "NAME:TYPE"]),
        (vec!["channels", f, "add", "mask:rgb8=255,0,0"], vec!["255", "0..=1"]),
        // The last channel cannot go (after the others are gone: see below).
    ];
    for (args, names) in &cases {
        assert_clean_error(&octex(args), names);
        assert_eq!(std::fs::read(&otx).unwrap(), before, "{args:?} changed the file");
    }
    // `octex new` and `octex bake` check every spec before writing anything, and do not
    // overwrite an existing file on error.
    for (spec, names) in [
        (vec!["a:f32", "a:rgb8"], vec!["duplicate", "\"a\""]),
        (vec!["a:rgb9"], vec!["\"rgb9\""]),
        (vec!["a:rgba8=1,0"], vec!["\"a\"", "got 2"]),
        (vec!["diffuse:f32", "x:f32=1,2,3,4,5"], vec!["\"x\"", "got 5"]),
    ] {
        let mut args = vec!["new", "builtin:sphere", "-o", f];
        for c in &spec {
            args.extend(["--channel", c]);
        }
        assert_clean_error(&octex(&args), &names);
        assert_eq!(std::fs::read(&otx).unwrap(), before, "new {spec:?} changed the file");
        let fresh = dir.path().join("fresh.otx");
        let mut args = vec!["new", "builtin:sphere", "-o", s(&fresh)];
        for c in &spec {
            args.extend(["--channel", c]);
        }
        assert_clean_error(&octex(&args), &names);
        assert!(!fresh.exists());
        if spec.len() == 1 {
            assert_clean_error(&octex(&["bake", "builtin:square", "-o", f, "--channel", spec[0]]), &names);
            assert_eq!(std::fs::read(&otx).unwrap(), before);
        }
    }
    // A script painting an unknown channel, a colour on a scalar channel or a number on a
    // colour channel: one line naming the file, the stroke and the channel; nothing written.
    let script = dir.path().join("s.json");
    for (stroke, names) in [
        (r#"{"channel": "specular", "color": [1, 0, 0], "points": [[9, 9]]}"#, vec!["views[0].strokes[1].channel"]),
        (
            r#"{"channel": "height", "color": [1, 0, 0], "points": [[9, 9]]}"#,
            vec!["views[0].strokes[1].value", "\"height\""],
        ),
        (
            r#"{"channel": "base_color", "value": 0.5, "points": [[9, 9]]}"#,
            vec!["views[0].strokes[1].color", "\"base_color\""],
        ),
        (r#"{"channel": "height", "points": [[9, 9]]}"#, vec!["views[0].strokes[1].value"]),
    ] {
        let text = format!(
            r#"{{"views": [{{"camera": {{"eye": [0, 0, 3], "width": 64, "height": 64}},
                "strokes": [{{"channel": "roughness", "value": 0.9, "points": [[30, 30]]}}, {stroke}]}}]}}"#
        );
        std::fs::write(&script, text).unwrap();
        let mut names = names.clone();
        names.push("s.json");
        assert_clean_error(&octex(&["paint", "builtin:sphere", f, "--script", s(&script)]), &names);
        assert_eq!(std::fs::read(&otx).unwrap(), before, "{stroke}");
    }
    // Remove down to one channel; the last one stays.
    for c in ["roughness", "metallic", "height"] {
        ok(&octex(&["channels", f, "remove", c]));
    }
    let one = std::fs::read(&otx).unwrap();
    assert_clean_error(&octex(&["channels", f, "remove", "base_color"]), &["\"base_color\"", "only one"]);
    assert_eq!(std::fs::read(&otx).unwrap(), one);
    // A file that is not an octex is named, and left alone.
    let junk = dir.path().join("junk.otx");
    std::fs::write(&junk, b"not an octex").unwrap();
    assert_clean_error(&octex(&["channels", s(&junk), "add", "a:f32"]), &["junk.otx"]);
    assert_eq!(std::fs::read(&junk).unwrap(), b"not an octex");
}

#[test]
fn bake_fills_the_channel_it_is_given() {
    let dir = tempfile::tempdir().unwrap();
    // A 16x16 texture: the left half grey 153 (0.6), the right half pure red. The points
    // sampled lie over 3 texels from either edge between the halves (the texture wraps), so
    // the leaves there (at most 1.5 texels, bilinear) hold one half's colour exactly.
    let img = dir.path().join("t.png");
    let mut px = image::RgbImage::new(16, 16);
    for (x, _, p) in px.enumerate_pixels_mut() {
        *p = if x < 8 { image::Rgb([153, 153, 153]) } else { image::Rgb([255, 0, 0]) };
    }
    px.save(&img).unwrap();
    let pts = "0.3 0.5 0\n0.7 0.5 0\n";
    // A scalar channel takes the mean of red, green and blue.
    let rough = dir.path().join("rough.otx");
    let line =
        ok(&octex(&["bake", "builtin:square", "-o", s(&rough), "--texture", s(&img), "--channel", "rough:f32=0.5"]));
    assert!(line.contains("(channel rough:f32=0.5)"), "{line}");
    assert_eq!(ok(&octex(&["channels", s(&rough)])).trim(), "rough:f32=0.5");
    let v = sample(&rough, "builtin:square", pts);
    assert!(close(&comps(&v[0]["rough"]), &[0.6], 1e-6), "{v:?}");
    assert!(close(&comps(&v[1]["rough"]), &[1.0 / 3.0], 1e-6), "{v:?}");
    // A half-float colour channel keeps the colour (to half precision).
    let half = dir.path().join("half.otx");
    ok(&octex(&["bake", "builtin:square", "-o", s(&half), "--texture", s(&img), "--channel", "base_color:rgb16f"]));
    let v = sample(&half, "builtin:square", pts);
    assert!(close(&comps(&v[0]["base_color"]), &[0.6, 0.6, 0.6], 1e-3), "{v:?}");
    assert!(close(&comps(&v[1]["base_color"]), &[1.0, 0.0, 0.0], 1e-3), "{v:?}");
}

/// The README's four-channel example: its commands (new, paint with docs/four-channels.json,
/// render through the script's camera) give the committed picture, docs/four-channels.png,
/// within 35 dB PSNR (renders are deterministic, but not promised bit for bit across
/// platforms), and the render shades with all four channels.
#[test]
fn the_readme_four_channel_example_gives_its_picture() {
    let dir = tempfile::tempdir().unwrap();
    let docs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs");
    let script = docs.join("four-channels.json");
    let otx = dir.path().join("teapot.otx");
    ok(&octex(&[
        "new",
        "builtin:teapot",
        "-o",
        s(&otx),
        "--channel",
        "base_color:rgb8=0.85,0.82,0.75",
        "--channel",
        "roughness:f32=0.35",
        "--channel",
        "metallic:f32",
        "--channel",
        "height:f32",
    ]));
    let line = ok(&octex(&["paint", "builtin:teapot", s(&otx), "--script", s(&script)]));
    assert!(line.starts_with("painted 23 strokes in 1 views"), "{line}");
    let png = dir.path().join("four.png");
    let stats = ok(&octex(&[
        "render",
        "builtin:teapot",
        "--octex",
        s(&otx),
        "--camera",
        s(&script),
        "-o",
        s(&png),
        "--size",
        "640x480",
        "--stats",
    ]));
    let j: serde_json::Value = serde_json::from_str(&stats).unwrap();
    for role in ["base_color", "roughness", "metallic", "height"] {
        assert_eq!(j["shading_channels"][role], role, "{j}");
    }
    let got = image::open(&png).unwrap().to_rgb8();
    let want = image::open(docs.join("four-channels.png")).unwrap().to_rgb8();
    assert_eq!(got.dimensions(), want.dimensions());
    let mse: f64 = got.as_raw().iter().zip(want.as_raw()).map(|(&a, &b)| (a as f64 - b as f64).powi(2)).sum::<f64>()
        / got.as_raw().len() as f64;
    let psnr = if mse == 0.0 { f64::INFINITY } else { 10.0 * (255.0f64 * 255.0 / mse).log10() };
    assert!(psnr >= 35.0, "docs/four-channels.png is not what the README's commands give: PSNR {psnr:.1} dB");
    // The four channels matter: the same model with the base colour alone looks different.
    let plain = dir.path().join("plain.otx");
    std::fs::copy(&otx, &plain).unwrap();
    for c in ["roughness", "metallic", "height"] {
        ok(&octex(&["channels", s(&plain), "remove", c]));
    }
    let png2 = dir.path().join("plain.png");
    ok(&octex(&[
        "render",
        "builtin:teapot",
        "--octex",
        s(&plain),
        "--camera",
        s(&script),
        "-o",
        s(&png2),
        "--size",
        "640x480",
    ]));
    let other = image::open(&png2).unwrap().to_rgb8();
    let differ = other.as_raw().chunks(3).zip(got.as_raw().chunks(3)).filter(|(a, b)| a != b).count();
    assert!(differ > 5000, "roughness, metallic and height change {differ} pixels");
}
