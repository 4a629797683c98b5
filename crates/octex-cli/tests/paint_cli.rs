//! `octex paint`: scripts applied from the command line.

use std::path::Path;
use std::process::Command;

const SCRIPT: &str = r#"{
  "views": [
    {
      "camera": {"eye": [0, 0, 3], "target": [0, 0, 0], "up": [0, 1, 0],
                 "fov_y": 40, "width": 320, "height": 240},
      "strokes": [
        {"channel": "diffuse", "color": [1, 0, 0], "radius": 6, "hardness": 0.8,
         "opacity": 1.0, "spacing": 0.25, "mode": "paint",
         "points": [[120, 100], [160, 120, 0.5], [200, 150]]},
        {"color": [0, 0, 1], "radius": 4, "points": [[160, 160]]}
      ]
    },
    {
      "camera": {"eye": [3, 0, 0], "width": 320, "height": 240},
      "strokes": [{"mode": "erase", "radius": 5, "points": [[150, 120], [170, 125]]}]
    }
  ],
  "settings": {"max_depth": 14, "max_nodes": 20000000, "frozen": false, "normal_threshold_deg": 90}
}"#;

fn octex(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_octex")).args(args).output().unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn the_same_script_twice_gives_the_same_file() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("s.json");
    std::fs::write(&script, SCRIPT).unwrap();
    let (a, b) = (dir.path().join("a.otx"), dir.path().join("b.otx"));
    for out in [&a, &b] {
        let o = octex(&["paint", "builtin:sphere", s(out), "--script", s(&script)]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let line = String::from_utf8_lossy(&o.stdout);
        assert_eq!(line.lines().count(), 1, "{line}");
        assert!(line.starts_with("painted 3 strokes in 2 views: +"), "{line}");
        assert!(line.contains("started from white"), "{line}");
    }
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    // Painting onto an existing file, to another output, leaves the input alone.
    let c = dir.path().join("c.otx");
    let before = std::fs::read(&a).unwrap();
    let o = octex(&["paint", "builtin:sphere", s(&a), "--script", s(&script), "-o", s(&c)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(&a).unwrap(), before);
    assert!(c.exists());
}

#[test]
fn a_malformed_script_writes_nothing_and_names_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a.otx");
    let cases = [
        (SCRIPT.replace("\"radius\": 6", "\"radius\": \"six\""), "views[0].strokes[0].radius"),
        (SCRIPT.replace("\"radius\": 4", "\"radius\": 0"), "views[0].strokes[1].radius"),
        (SCRIPT.replace("\"mode\": \"erase\"", "\"mode\": \"smear\""), "views[1].strokes[0].mode"),
        (SCRIPT.replace("\"color\": [0, 0, 1]", "\"colour\": [0, 0, 1]"), "views[0].strokes[1]"),
        (SCRIPT.replace("\"channel\": \"diffuse\"", "\"channel\": \"specular\""), "views[0].strokes[0].channel"),
        (SCRIPT.replace("\"width\": 320, \"height\": 240}", "\"width\": 0}"), "views[0].camera.width"),
        (SCRIPT.replace("\"frozen\": false", "\"frozen\": \"no\""), "settings.frozen"),
        ("{\"views\": [".to_string(), "line 1"),
    ];
    for (text, field) in cases {
        let script = dir.path().join("bad.json");
        std::fs::write(&script, &text).unwrap();
        let o = octex(&["paint", "builtin:sphere", s(&out), "--script", s(&script)]);
        assert_eq!(o.status.code(), Some(2));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.starts_with("error: ") && err.contains(field), "{field}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(!out.exists(), "{field}: wrote a file");
    }
    let o = octex(&["paint", "builtin:sphere", s(&out), "--script", s(&dir.path().join("missing.json"))]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.json"));
}

/// Issue #9 item 3: after one full-view red stroke on the sphere, `octex sample` at `0 0 1`
/// (no normal) read the stale white; with the normal of the nearest triangle it reads the
/// painted red. On the thin wing painted from above, a point on the underside reads the
/// underside's white: the nearest triangle picks the side.
#[test]
fn sample_without_a_normal_takes_the_nearest_triangles_side() {
    let dir = tempfile::tempdir().unwrap();
    let full = r#"{"views": [{"camera": {"eye": [0, 0, 3], "width": 320, "height": 240},
        "strokes": [{"color": [1, 0, 0], "radius": 1000, "hardness": 1, "points": [[160, 120]]}]}]}"#;
    let script = dir.path().join("full.json");
    std::fs::write(&script, full).unwrap();
    let sphere = dir.path().join("sphere.otx");
    let o = octex(&["paint", "builtin:sphere", s(&sphere), "--script", s(&script)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let pts = dir.path().join("p.txt");
    std::fs::write(&pts, "0 0 1\n0 0 1 0 0 1\n0 0 -1\n").unwrap();
    let o = octex(&["sample", s(&sphere), "builtin:sphere", "--points", s(&pts)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v[0]["diffuse"], serde_json::json!([1.0, 0.0, 0.0]), "{v}");
    assert_eq!(v[1]["diffuse"], serde_json::json!([1.0, 0.0, 0.0]), "{v}");
    assert_eq!(v[2]["diffuse"], serde_json::json!([1.0, 1.0, 1.0]), "{v}");

    // The wing from above, from so far that both of its sides share cells.
    let top = r#"{"views": [{"camera": {"eye": [0, 8, 0], "up": [0, 0, 1], "width": 128, "height": 128},
        "strokes": [{"color": [1, 0, 0], "radius": 100, "hardness": 1, "points": [[64, 64]]}]}]}"#;
    std::fs::write(&script, top).unwrap();
    let wing = dir.path().join("wing.otx");
    let o = octex(&["paint", "builtin:wing", s(&wing), "--script", s(&script)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = octex::mesh::builtin("wing").unwrap();
    let mut lines = String::new();
    let mut sides = Vec::new();
    for (p, n) in m.positions.iter().zip(&m.normals) {
        if p.x.abs() < 0.3 && p.z.abs() < 1.0 && n.y.abs() > 0.99 && sides.len() < 40 {
            lines += &format!("{} {} {}\n", p.x, p.y, p.z);
            sides.push(n.y > 0.0);
        }
    }
    std::fs::write(&pts, lines).unwrap();
    let o = octex(&["sample", s(&wing), "builtin:wing", "--points", s(&pts)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(sides.iter().any(|&t| t) && sides.iter().any(|&t| !t));
    for (i, &up) in sides.iter().enumerate() {
        let want = if up { [1.0, 0.0, 0.0] } else { [1.0, 1.0, 1.0] };
        assert_eq!(v[i]["diffuse"], serde_json::json!(want), "point {i} (top: {up}): {v}");
    }
}
