//! Unit tests of the export pipeline as a whole (integration tests with real files and
//! validators live in `crates/octex/tests/export.rs` and the CLI's tests).

use super::*;
use crate::{ChannelDesc, Surface};

fn sphere_octex() -> (Mesh, Octex) {
    let mesh = crate::mesh::builtin("sphere").unwrap();
    let tex = Octex::new(&Surface::new(&mesh), vec![ChannelDesc::color("diffuse", [0.2, 0.4, 0.6])]).unwrap();
    (mesh, tex)
}

#[test]
fn roles_follow_names_and_unknown_channels_are_errors() {
    let (mesh, _) = sphere_octex();
    let tex = Octex::new(
        &Surface::new(&mesh),
        vec![
            ChannelDesc::scalar("roughness", 0.3),
            ChannelDesc::color("base_color", [1.0; 3]),
            ChannelDesc::scalar("height", 0.0),
            ChannelDesc::color("emission", [0.0; 3]),
            ChannelDesc::color("specular", [0.04; 3]),
            ChannelDesc::scalar("metallic", 0.0),
        ],
    )
    .unwrap();
    let plans = plan_channels(&tex, None).unwrap();
    let role = |n: &str| plans.iter().find(|p| p.name == n).unwrap().role;
    assert_eq!(role("base_color"), Role::BaseColor);
    assert_eq!(role("roughness"), Role::Roughness);
    assert_eq!(role("metallic"), Role::Metallic);
    assert_eq!(role("height"), Role::Height);
    assert_eq!(role("emission"), Role::Emission);
    assert_eq!(role("specular"), Role::Extra);
    let e = plan_channels(&tex, Some(&["albedo".to_string()])).unwrap_err().to_string();
    assert!(e.contains("albedo") && e.contains("base_color"), "{e}");
}

#[test]
fn bad_options_fail_before_writing_anything() {
    let (mesh, tex) = sphere_octex();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a.glb");
    for opts in [
        ExportOptions { size: 16385, ..Default::default() },
        ExportOptions { size: 8, ..Default::default() },
        ExportOptions { size: 64, padding: 20, ..Default::default() },
        ExportOptions { size: 64, float_format: FloatFormat::Exr, ..Default::default() },
        ExportOptions { size: 64, subdivide_to: Some(-1.0), ..Default::default() },
        ExportOptions { size: 64, channels: Some(vec!["nope".into()]), ..Default::default() },
    ] {
        assert!(export(&mesh, &tex, &out, &opts).is_err(), "{opts:?}");
    }
    let mut no_uv = mesh.clone();
    no_uv.uvs = None;
    let e = export(&no_uv, &tex, &out, &ExportOptions { size: 64, uv: Some(UvSource::Model), ..Default::default() });
    assert!(matches!(e, Err(Error::InvalidParameter(_))));
    let other = crate::mesh::builtin("cylinder").unwrap();
    assert!(matches!(
        export(&other, &tex, &out, &ExportOptions { size: 64, ..Default::default() }),
        Err(Error::MeshMismatch { .. })
    ));
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "nothing written");
}

#[test]
fn a_constant_octex_exports_constant_texels_everywhere() {
    let (mesh, tex) = sphere_octex();
    let dir = tempfile::tempdir().unwrap();
    let r = export(
        &mesh,
        &tex,
        &dir.path().join("s"),
        &ExportOptions { size: 64, padding: 2, uv: Some(UvSource::Auto), ..Default::default() },
    )
    .unwrap();
    assert_eq!(r.kind, OutputKind::Obj);
    let png = r.files.iter().find(|f| f.path.extension().is_some_and(|e| e == "png")).unwrap();
    let img = image::open(&png.path).unwrap().to_rgb8();
    // Dilation fills the whole image with the one value.
    for p in img.pixels() {
        assert_eq!(p.0, [51, 102, 153]);
    }
    assert!(r.texels > 1000 && r.charts >= 1, "{r:?}");
}
