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
    random_cell_round_trip(false, 256);
}

/// The same round trip through the atlas of large meshes ([`super::charts`]). It packs the
/// sphere less densely (38 texels per unit at 256, where uvunwrap reaches the 45 that three
/// texels per cell take), so it gets a larger image for the same texels per cell.
#[test]
fn random_cell_colours_bake_back_from_a_fast_atlas_export() {
    random_cell_round_trip(true, 384);
}

fn random_cell_round_trip(fast: bool, size: u32) {
    super::atlas::FORCE_FAST_ATLAS.with(|f| f.set(fast));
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
    let opts = ExportOptions { size: Some(size), padding: 4, uv: Some(UvSource::Auto), ..Default::default() };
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
        "random cells ({}): {:.2}% of {} points round trip within 3/255, {:.2} texels per cell",
        if fast { "fast atlas" } else { "uvunwrap" },
        100.0 * frac,
        pts.len(),
        r.texels_per_cell
    );
    assert!(frac >= 0.99, "{:.2}%", 100.0 * frac);
}

/// A GLB's document and binary chunk.
fn read_glb(path: &Path) -> (::gltf::Document, Vec<u8>) {
    let g = ::gltf::Gltf::from_slice(&std::fs::read(path).unwrap()).unwrap();
    (g.document, g.blob.expect("a GLB has a binary chunk"))
}

/// The bytes of a buffer view of a GLB's binary chunk.
fn view_bytes<'a>(blob: &'a [u8], view: &::gltf::buffer::View<'_>) -> &'a [u8] {
    &blob[view.offset()..view.offset() + view.length()]
}

/// The float components of an accessor (tightly packed, as the export writes them).
fn accessor_f32(blob: &[u8], a: &::gltf::Accessor<'_>) -> Vec<f32> {
    let view = a.view().unwrap();
    assert!(view.stride().is_none_or(|s| s == a.size()), "packed accessor");
    let bytes = &view_bytes(blob, &view)[a.offset()..a.offset() + a.count() * a.size()];
    bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

/// The image of texture `tex` in a GLB, decoded.
fn glb_image(doc: &::gltf::Document, blob: &[u8], tex: ::gltf::Texture<'_>) -> image::RgbaImage {
    let _ = doc;
    match tex.source().source() {
        ::gltf::image::Source::View { view, .. } => {
            image::load_from_memory(view_bytes(blob, &view)).unwrap().to_rgba8()
        }
        ::gltf::image::Source::Uri { .. } => panic!("a GLB embeds its images"),
    }
}

/// MIP levels down to 1/8 size (box filter, built here) of the exported base colour: every
/// texel of levels 0-3 whose footprint touches a chart is a mix of chart colours only. The
/// octex's colours are all >= 0.5 in every channel, so any background (or undilated) texel in
/// a footprint pulls the mean below that.
#[test]
fn mip_levels_to_one_eighth_mix_no_background_into_charts() {
    mip_levels_mix_no_background(false);
}

/// The same MIP law on the atlas of large meshes ([`super::charts`]).
#[test]
fn mip_levels_of_a_fast_atlas_mix_no_background_into_charts() {
    mip_levels_mix_no_background(true);
}

fn mip_levels_mix_no_background(fast: bool) {
    super::atlas::FORCE_FAST_ATLAS.with(|f| f.set(fast));
    let mesh = crate::mesh::builtin("sphere").unwrap();
    let surface = Surface::new(&mesh);
    let mut tex = Octex::new(&surface, vec![ChannelDesc::color("diffuse", [0.75; 3])]).unwrap();
    for (p, _) in random_surface_points(&mesh, 40_000, 8) {
        let node = tex.touch_leaf(p, 5, &surface).unwrap();
        let h = (node.0 as u64 + 7).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let c = |k: u32| 0.5 + 0.5 * ((h >> (8 * k)) & 0xff) as f32 / 255.0;
        tex.set_node_value(node, 0, [c(1), c(2), c(3), 1.0]);
    }
    tex.update_filtered();
    let dir = tempfile::tempdir().unwrap();
    let glb = dir.path().join("mip.glb");
    let opts = ExportOptions { size: Some(256), padding: 8, uv: Some(UvSource::Auto), ..Default::default() };
    export(&mesh, &tex, &glb, &opts).unwrap();
    let (doc, blob) = read_glb(&glb);
    let mat = doc.materials().next().unwrap();
    let img = glb_image(&doc, &blob, mat.pbr_metallic_roughness().base_color_texture().unwrap().texture());
    let (w, h) = (img.width() as usize, img.height() as usize);
    // Chart texels, found here: a texel touches a triangle when its square overlaps the
    // triangle's (glTF, v down) UV image: its centre within half a diagonal of it.
    let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
    let uv = accessor_f32(&blob, &prim.get(&::gltf::Semantic::TexCoords(0)).unwrap());
    let idx: Vec<u32> = {
        let a = prim.indices().unwrap();
        let v = a.view().unwrap();
        let b = &view_bytes(&blob, &v)[a.offset()..];
        match a.data_type() {
            ::gltf::accessor::DataType::U32 => {
                b.chunks_exact(4).take(a.count()).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
            }
            ::gltf::accessor::DataType::U16 => {
                b.chunks_exact(2).take(a.count()).map(|c| u16::from_le_bytes([c[0], c[1]]) as u32).collect()
            }
            t => panic!("index type {t:?}"),
        }
    };
    let mut chart = vec![false; w * h];
    for t in idx.chunks_exact(3) {
        let q = [t[0], t[1], t[2]]
            .map(|i| glam::Vec2::new(uv[2 * i as usize] * w as f32, uv[2 * i as usize + 1] * h as f32));
        let lo = q[0].min(q[1]).min(q[2]).floor().max(glam::Vec2::ZERO);
        let hi = q[0].max(q[1]).max(q[2]).ceil().min(glam::Vec2::new(w as f32 - 1.0, h as f32 - 1.0));
        for y in lo.y as usize..=hi.y as usize {
            for x in lo.x as usize..=hi.x as usize {
                let c = glam::Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                if point_triangle_distance(c, q) <= std::f32::consts::FRAC_1_SQRT_2 {
                    chart[y * w + x] = true;
                }
            }
        }
    }
    assert!(chart.iter().filter(|&&c| c).count() > w * h / 4);
    let mut level: Vec<[f32; 3]> =
        img.pixels().map(|p| [p.0[0] as f32 / 255.0, p.0[1] as f32 / 255.0, p.0[2] as f32 / 255.0]).collect();
    let (mut lw, mut lh) = (w, h);
    let mut touched = chart.clone();
    for l in 0..=3 {
        let mut checked = 0;
        for i in 0..lw * lh {
            if touched[i] {
                checked += 1;
                assert!(level[i].iter().all(|&c| c >= 0.5 - 1.5 / 255.0), "level {l} texel {i}: {:?}", level[i]);
            }
        }
        assert!(checked > 100, "level {l}: {checked} chart texels");
        // The next level: 2x2 box filter, and the footprint flag of its four texels.
        let (nw, nh) = (lw / 2, lh / 2);
        let mut next = vec![[0.0f32; 3]; nw * nh];
        let mut next_touched = vec![false; nw * nh];
        for y in 0..nh {
            for x in 0..nw {
                let ks = [
                    2 * y * lw + 2 * x,
                    2 * y * lw + 2 * x + 1,
                    (2 * y + 1) * lw + 2 * x,
                    (2 * y + 1) * lw + 2 * x + 1,
                ];
                for c in 0..3 {
                    next[y * nw + x][c] = ks.iter().map(|&k| level[k][c]).sum::<f32>() / 4.0;
                }
                next_touched[y * nw + x] = ks.iter().any(|&k| touched[k]);
            }
        }
        (level, touched, lw, lh) = (next, next_touched, nw, nh);
    }
}

/// Distance from `c` to the triangle `q` (0 inside).
fn point_triangle_distance(c: glam::Vec2, q: [glam::Vec2; 3]) -> f32 {
    let s = |a: glam::Vec2, b: glam::Vec2| (b - a).perp_dot(c - a);
    let (d0, d1, d2) = (s(q[0], q[1]), s(q[1], q[2]), s(q[2], q[0]));
    if (d0 >= 0.0 && d1 >= 0.0 && d2 >= 0.0) || (d0 <= 0.0 && d1 <= 0.0 && d2 <= 0.0) {
        return 0.0;
    }
    (0..3)
        .map(|k| {
            let (a, b) = (q[k], q[(k + 1) % 3]);
            let e = b - a;
            let t = if e.length_squared() > 0.0 { ((c - a).dot(e) / e.length_squared()).clamp(0.0, 1.0) } else { 0.0 };
            (a + e * t).distance(c)
        })
        .fold(f32::INFINITY, f32::min)
}

/// The normal map made from `height` agrees with the height's gradient: a ramp
/// h = 0.3 x + 0.2 y painted on the unit square (cells of 1/256), exported with the
/// square's own UVs and a height scale of 1. Each texel's normal, decoded with the
/// tangent frame the file gives (TANGENT, NORMAL, bitangent w * cross(n, t)), must be
/// near the analytic normalize(n - grad h) (3 degrees on average, 12 at worst), and their
/// mean gradient within 5% of the ramp's.
#[test]
fn the_normal_map_follows_the_height_gradient() {
    let mesh = crate::mesh::builtin("square").unwrap();
    let surface = Surface::new(&mesh);
    let mut tex =
        Octex::new(&surface, vec![ChannelDesc::color("base_color", [0.8; 3]), ChannelDesc::scalar("height", 0.0)])
            .unwrap();
    let ramp = |x: f32, y: f32| 0.3 * x + 0.2 * y;
    let n = 512;
    for j in 0..n {
        for i in 0..n {
            let p = glam::Vec3::new((i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32, 0.0);
            let node = tex.touch_leaf(p, 8, &surface).unwrap();
            // The value at the cell's centre (the ramp's mean over the cell).
            let cell = tex.root_cell().extent().max_element() / 256.0;
            let o = tex.root_cell().min;
            let cx = o.x + ((p.x - o.x) / cell).floor() * cell + 0.5 * cell;
            let cy = o.y + ((p.y - o.y) / cell).floor() * cell + 0.5 * cell;
            tex.set_node_value(node, 1, [ramp(cx, cy), 0.0, 0.0, 0.0]);
        }
    }
    tex.update_filtered();
    let dir = tempfile::tempdir().unwrap();
    let glb = dir.path().join("ramp.glb");
    let size = 64;
    let opts = ExportOptions {
        size: Some(size),
        padding: 4,
        uv: Some(UvSource::Model),
        height_scale: Some(1.0),
        ..Default::default()
    };
    export(&mesh, &tex, &glb, &opts).unwrap();
    let (doc, blob) = read_glb(&glb);
    let mat = doc.materials().next().unwrap();
    let img = glb_image(&doc, &blob, mat.normal_texture().unwrap().texture());
    let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
    let tangents = accessor_f32(&blob, &prim.get(&::gltf::Semantic::Tangents).unwrap());
    let normals = accessor_f32(&blob, &prim.get(&::gltf::Semantic::Normals).unwrap());
    // A flat square: every vertex has the same frame; take the first and check the rest.
    let t = glam::Vec3::new(tangents[0], tangents[1], tangents[2]);
    let nv = glam::Vec3::new(normals[0], normals[1], normals[2]);
    let b = tangents[3] * nv.cross(t);
    for k in 0..normals.len() / 3 {
        assert!((glam::Vec3::new(normals[3 * k], normals[3 * k + 1], normals[3 * k + 2]) - nv).length() < 1e-4);
        assert!((glam::Vec3::new(tangents[4 * k], tangents[4 * k + 1], tangents[4 * k + 2]) - t).length() < 1e-4);
    }
    let want = (nv - glam::Vec3::new(0.3, 0.2, 0.0)).normalize();
    let (mut worst, mut sum_angle, mut sum_g, mut count) = (0.0f32, 0.0f32, glam::Vec2::ZERO, 0);
    // Interior texels (central differences near the border reach off the square).
    for y in 2..size - 2 {
        for x in 2..size - 2 {
            let px = img.get_pixel(x, y).0;
            let ts = glam::Vec3::new(px[0] as f32, px[1] as f32, px[2] as f32) / 255.0 * 2.0 - glam::Vec3::ONE;
            let m = (t * ts.x + b * ts.y + nv * ts.z).normalize();
            let angle = m.dot(want).clamp(-1.0, 1.0).acos().to_degrees();
            worst = worst.max(angle);
            sum_angle += angle;
            // normalize(n - g): the gradient is -(m.x, m.y) / m.z on this square (n = +z).
            sum_g += -glam::Vec2::new(m.x, m.y) / m.z;
            count += 1;
        }
    }
    let mean = sum_g / count as f32;
    let mean_angle = sum_angle / count as f32;
    eprintln!(
        "normal map: angle to the analytic normal {mean_angle:.2} deg mean, {worst:.2} worst over {count} texels; \
         mean gradient {mean} (want [0.3, 0.2])"
    );
    // The mean gradient telescopes: within 5% of the ramp's (a flipped or swapped axis, a
    // wrong scale or frame fails it). Per texel the octex holds a staircase (filtered
    // samples of cells about a texel wide, differenced one texel either side), so single
    // texels stray further (the ramp tilts the normal by 19.8 degrees).
    assert!((mean - glam::Vec2::new(0.3, 0.2)).length() <= 0.05 * 0.36, "mean gradient {mean}");
    assert!(mean_angle <= 3.0, "mean angle {mean_angle:.2} deg");
    assert!(worst <= 12.0, "worst angle {worst:.2} deg");
}
