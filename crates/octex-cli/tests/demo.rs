//! `octex demo --quick`: every file is written, every table cell holds a number, the figures
//! hold the laws they illustrate, and the figure eight's script replays through `octex paint`
//! to the same file. The run is left in `target/tmp/demo-quick` for the browser test
//! (web/e2e/demo.mjs), which opens its index.html in headless Chromium.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn octex(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_octex")).args(args).output().unwrap()
}

fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/models")
}

/// The figure keyed `key` in report.json (a number).
fn figure(report: &Value, key: &str) -> f64 {
    report["figures"][key].as_f64().unwrap_or_else(|| panic!("no figure {key}"))
}

#[test]
fn quick_demo_writes_a_complete_report_that_holds_the_paper_laws() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("demo");
    let out = octex(&["demo", "--quick", "-o", out_dir.to_str().unwrap(), "--models", models().to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "stderr: {stderr}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("index.html"));

    let report: Value = serde_json::from_slice(&std::fs::read(out_dir.join("report.json")).unwrap()).unwrap();
    let html = std::fs::read_to_string(out_dir.join("index.html")).unwrap();
    let md = std::fs::read_to_string(out_dir.join("report.md")).unwrap();
    let ids: Vec<&str> = report["sections"].as_array().unwrap().iter().map(|s| s["id"].as_str().unwrap()).collect();
    assert_eq!(ids, ["figure_eight", "section7", "section8", "lookups", "paint", "thin"]);
    assert!(report["machine"]["cores"].as_u64().unwrap() >= 1);
    assert!(report["date"].as_str().unwrap().starts_with("20"));

    // Every table: rows of a label and numbers, as wide as the columns; every number indexed.
    let mut numbers = 0;
    for s in report["sections"].as_array().unwrap() {
        for t in s["tables"].as_array().unwrap() {
            let caption = t["caption"].as_str().unwrap();
            assert!(html.contains(caption) && md.contains(caption), "caption {caption:?} in both pages");
            let width = t["columns"].as_array().unwrap().len();
            let rows = t["rows"].as_array().unwrap();
            assert!(!rows.is_empty(), "{caption}: no rows");
            for r in rows {
                let r = r.as_array().unwrap();
                assert_eq!(r.len(), width, "{caption}: {r:?}");
                assert!(r[0].is_string(), "{caption}: {r:?}");
                for c in &r[1..] {
                    let v = c.as_f64().unwrap_or_else(|| panic!("{caption}: {c} is not a number"));
                    assert!(v.is_finite(), "{caption}: {r:?}");
                    numbers += 1;
                }
            }
        }
        for f in s["figures"].as_array().unwrap() {
            let file = f["file"].as_str().unwrap();
            let bytes = std::fs::read(out_dir.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
            if file.ends_with(".png") {
                let img = image::load_from_memory(&bytes).unwrap();
                assert!(img.width() > 100 && img.height() > 100, "{file}");
            } else {
                let text = String::from_utf8(bytes).unwrap();
                assert!(text.contains("<svg") && text.trim_end().ends_with("</svg>"), "{file}");
            }
            assert!(html.contains(&format!("src=\"{file}\"")) && md.contains(&format!("({file})")), "{file} linked");
        }
    }
    assert_eq!(report["figures"].as_object().unwrap().len(), numbers);
    assert!(!html.contains("http://") && !html.contains("https://") && !html.contains("<script"));

    // Section 7 (an independent count: the texture's texels): about a leaf per texel, a third
    // as many parents, four children each.
    let texels = figure(&report, "section7.the_random_texel_square.leaves.paper");
    let leaves = figure(&report, "section7.the_random_texel_square.leaves.octex");
    assert!((0.8..1.2).contains(&(leaves / texels)), "{leaves} leaves for {texels} texels");
    let ppl = figure(&report, "section7.the_random_texel_square.parents_per_leaf.octex");
    assert!((0.3..0.37).contains(&ppl), "{ppl} parents per leaf");
    // The single texel: far fewer nodes than the texture has texels.
    assert!(figure(&report, "section7.all_white_but_one_texel.leaves.octex") < 64.0);
    // Section 8: the octex render matches the UV render.
    let db = figure(
        &report,
        "section8.picture.psnr_of_the_octex_render_against_the_uv_render_db_away_from_silhouettes.value",
    );
    assert!(db > 30.0, "{db} dB");
    // Thin parts: with normal tags, neither side reads the other's paint; without, it shows.
    let k = "thin.lookups_on_each_side_of_the_wing";
    let wrong_on = figure(&report, &format!("{k}.top_points_reading_the_bottom_s_blue.normal_tags_on"))
        + figure(&report, &format!("{k}.bottom_points_reading_the_top_s_red.normal_tags_on"));
    let wrong_off = figure(&report, &format!("{k}.top_points_reading_the_bottom_s_blue.normal_tags_off"))
        + figure(&report, &format!("{k}.bottom_points_reading_the_top_s_red.normal_tags_off"));
    assert!(wrong_on <= 40.0, "{wrong_on} of 4000 points read the other side with tags");
    // Without tags the other side's paint shows at many points (about 350 of 4000 since thin
    // parts are painted whole, octants between pixel centres included; over 400 before, when
    // such octants kept holes): at least 5% and five times the bound with tags.
    assert!(
        wrong_off >= 200.0 && wrong_off >= 5.0 * wrong_on.max(40.0),
        "{wrong_off} of 4000 points read the other side without tags ({wrong_on} with)"
    );

    // The figure eight's script replays through `octex paint` to the same file.
    let replay = out_dir.join("replay.otx");
    let script = out_dir.join("figure-eight.json");
    let out = octex(&["paint", "builtin:figure-eight", replay.to_str().unwrap(), "--script", script.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        std::fs::read(&replay).unwrap() == std::fs::read(out_dir.join("figure-eight.otx")).unwrap(),
        "octex paint of figure-eight.json gives figure-eight.otx"
    );
    std::fs::remove_file(&replay).unwrap();

    // Leave the run for the browser test.
    let keep = Path::new(env!("CARGO_TARGET_TMPDIR")).join("demo-quick");
    let _ = std::fs::remove_dir_all(&keep);
    std::fs::create_dir_all(&keep).unwrap();
    for e in std::fs::read_dir(&out_dir).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), keep.join(e.file_name())).unwrap();
    }
}

#[test]
fn demo_into_a_file_is_one_error_line() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("taken");
    std::fs::write(&file, b"x").unwrap();
    let out = octex(&["demo", "--quick", "-o", file.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("error: ") && err.contains("taken") && err.contains("not a folder"), "{err}");
    let out = octex(&["demo", "-o", dir.path().join("d").to_str().unwrap(), "--models", "/nonexistent/models"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.starts_with("error: --models /nonexistent/models: not a folder"), "{err}");
}
