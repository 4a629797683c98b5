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
        ExportOptions { size: Some(16385), ..Default::default() },
        ExportOptions { size: Some(8), ..Default::default() },
        ExportOptions { size: Some(64), padding: 20, ..Default::default() },
        ExportOptions { size: Some(64), float_format: FloatFormat::Exr, ..Default::default() },
        ExportOptions { size: Some(64), subdivide_to: Some(-1.0), ..Default::default() },
        ExportOptions { size: Some(64), channels: Some(vec!["nope".into()]), ..Default::default() },
    ] {
        assert!(export(&mesh, &tex, &out, &opts).is_err(), "{opts:?}");
    }
    let mut no_uv = mesh.clone();
    no_uv.uvs = None;
    let e =
        export(&no_uv, &tex, &out, &ExportOptions { size: Some(64), uv: Some(UvSource::Model), ..Default::default() });
    assert!(matches!(e, Err(Error::InvalidParameter(_))));
    let other = crate::mesh::builtin("cylinder").unwrap();
    assert!(matches!(
        export(&other, &tex, &out, &ExportOptions { size: Some(64), ..Default::default() }),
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
        &ExportOptions { size: Some(64), padding: 2, uv: Some(UvSource::Auto), ..Default::default() },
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

/// Area-uniform random surface points of `mesh` (position, face normal) from a fixed LCG,
/// independent of the code under test.
fn random_surface_points(mesh: &Mesh, n: usize, mut seed: u64) -> Vec<(glam::Vec3, glam::Vec3)> {
    let mut next = move || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((seed >> 40) as f32) / (1u64 << 24) as f32
    };
    let mut cdf = Vec::with_capacity(mesh.triangles.len());
    let mut acc = 0.0f64;
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.triangle(t);
        acc += 0.5 * (b - a).cross(c - a).length() as f64;
        cdf.push(acc);
    }
    (0..n)
        .map(|_| {
            let r = next() as f64 * acc;
            let t = cdf.partition_point(|&c| c < r).min(cdf.len() - 1);
            let [a, b, c] = mesh.triangle(t);
            let (mut u, mut v) = (next(), next());
            if u + v > 1.0 {
                u = 1.0 - u;
                v = 1.0 - v;
            }
            (a + (b - a) * u + (c - a) * v, (b - a).cross(c - a).normalize_or_zero())
        })
        .collect()
}

#[test]
fn the_default_size_is_the_least_power_of_two_with_three_texels_per_finest_cell() {
    // Density proportional to the side: 0.01 texels per unit per texel of side.
    let density = |s: u32| s as f32 * 0.01;
    // A cell of 0.1 units wants 30 texels per unit: side 3000, so 4096.
    assert_eq!(auto_size(0.1, density), 4096);
    // A coarse octex gets the least size, a very fine one the largest.
    assert_eq!(auto_size(10.0, density), AUTO_MIN_SIZE);
    assert_eq!(auto_size(1e-4, density), AUTO_MAX_SIZE);
    // Exactly three texels per cell is enough.
    assert_eq!(auto_size(3.0 / (2048.0 * 0.01), density), 2048);
}

/// Round trip with a paint edge at every cell: each depth-5 cell of the sphere a random
/// colour, exported with texels a third of a cell, baked back from the GLB; the samples
/// must match at >= 99% of random surface points (all of them, edges included).
#[test]
fn random_cell_colours_bake_back_from_the_export() {
    let mesh = crate::mesh::builtin("sphere").unwrap();
    let surface = Surface::new(&mesh);
    let mut tex = Octex::new(&surface, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    for (p, _) in random_surface_points(&mesh, 40_000, 5) {
        let node = tex.touch_leaf(p, 5, &surface).unwrap();
        let h = (node.0 as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let c = |k: u32| ((h >> (8 * k)) & 0xff) as f32 / 255.0;
        tex.set_node_value(node, 0, [c(1), c(2), c(3), 1.0]);
    }
    tex.update_filtered();
    let dir = tempfile::tempdir().unwrap();
    let glb = dir.path().join("cells.glb");
    let opts = ExportOptions { size: Some(256), padding: 4, uv: Some(UvSource::Auto), ..Default::default() };
    let r = export(&mesh, &tex, &glb, &opts).unwrap();
    assert!(r.texels_per_cell >= CELL_TEXELS as f64, "{r:?}");
    let back = crate::bake::bake(
        &crate::mesh::load(&glb).unwrap(),
        &crate::bake::BakeOptions { texel_centres: true, ..Default::default() },
    )
    .unwrap();
    let (orig, back) = (tex.pack(), back.pack());
    let pts = random_surface_points(&mesh, 20_000, 99);
    let close = pts
        .iter()
        .filter(|(p, n)| {
            let (x, y) = (orig.lookup(*p, Some(*n), 0), back.lookup(*p, Some(*n), 0));
            (0..3).all(|c| (x[c] - y[c]).abs() <= 3.0 / 255.0 + 1e-6)
        })
        .count();
    let frac = close as f64 / pts.len() as f64;
    eprintln!(
        "random cells: {:.2}% of {} points round trip within 3/255, {:.2} texels per cell",
        100.0 * frac,
        pts.len(),
        r.texels_per_cell
    );
    assert!(frac >= 0.99, "{:.2}%", 100.0 * frac);
}
