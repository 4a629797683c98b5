//! Baking UV textures into octexes: the paper's section 7 numbers, and real models.

use std::sync::Arc;

use glam::{Vec2, Vec3};
use octex::bake::{bake, BakeOptions};
use octex::{mesh, Material, Surface, Texture2D};

fn square_with(tex: Texture2D) -> octex::Mesh {
    let mut m = mesh::builtin("square").unwrap();
    m.materials = vec![Material { texture: Some(Arc::new(tex)), ..Material::default() }];
    m.triangle_materials = vec![0; m.triangles.len()];
    m
}

/// A xorshift generator, so the test needs no seed plumbing.
fn noise(n: usize) -> Vec<u8> {
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    (0..n)
        .map(|i| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            if i % 4 == 3 {
                255
            } else {
                (x >> 24) as u8
            }
        })
        .collect()
}

#[test]
fn random_1024_square_bakes_to_a_million_leaves_with_four_children_per_parent() {
    let tex = Texture2D::from_rgba8(1024, 1024, noise(1024 * 1024 * 4)).unwrap();
    let m = square_with(tex);
    let t = bake(&m, &BakeOptions::default()).unwrap();
    let s = t.stats();
    eprintln!("{s:?}");
    assert!(s.leaves > 800_000 && s.leaves < 1_200_000, "about a million leaves: {}", s.leaves);
    let ratio = s.parents as f64 / s.leaves as f64;
    assert!((0.30..0.36).contains(&ratio), "about one parent per three leaves: {ratio}");
    assert!(
        (3.8..4.2).contains(&s.avg_children_per_parent),
        "about four children per parent: {}",
        s.avg_children_per_parent
    );
    // Leaf cells are at most 1.5 texels wide.
    let cell = t.root_cube().cell_size(s.max_depth);
    assert!(cell <= 1.5 / 1024.0, "leaf edge {} texels", cell * 1024.0);
    t.validate().unwrap();

    // Memory: the packed octex within 1.5x of the 2D texture with its MIP chain, at the
    // same 8-bit RGB (the paper's pointer tree costs about 2.3x).
    let tex = m.materials[0].texture.as_deref().unwrap();
    let mip_bytes: usize = (0..tex.levels())
        .map(|l| {
            let (w, h) = tex.level_size(l);
            (w * h * 3) as usize
        })
        .sum();
    let packed = t.pack();
    let ratio = packed.memory_bytes() as f64 / mip_bytes as f64;
    assert!(ratio <= 1.5, "packed octex {} bytes vs 2D with MIPs {mip_bytes}: {ratio:.3}x", packed.memory_bytes());

    // File: the .otx no larger than the PNG of the texture.
    let otx = octex::io::to_bytes(&t).unwrap();
    let rgb: Vec<u8> = (0..1024u32 * 1024)
        .flat_map(|i| {
            let c = tex.texel(0, i % 1024, i / 1024);
            [c[0], c[1], c[2]]
        })
        .collect();
    let mut png = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut png),
        &rgb,
        1024,
        1024,
        image::ExtendedColorType::Rgb8,
    )
    .unwrap();
    assert!(otx.len() <= png.len(), ".otx {} bytes vs PNG {} bytes", otx.len(), png.len());
}

#[test]
fn white_square_with_one_red_texel_bakes_to_one_branch() {
    let mut px = vec![255u8; 1024 * 1024 * 4];
    // Texel (300, 700) counted from the top-left.
    let i = (700 * 1024 + 300) * 4;
    px[i + 1] = 0;
    px[i + 2] = 0;
    let tex = Texture2D::from_rgba8(1024, 1024, px).unwrap();
    let m = square_with(tex);
    let t = bake(&m, &BakeOptions::default()).unwrap();
    let s = t.stats();
    eprintln!("{s:?}");
    assert!(s.nodes <= 40, "a handful of nodes, not a full tree: {s:?}");
    assert!(s.max_depth >= 10, "the branch reaches texel size: {s:?}");
    // The texel's centre is red-ish (bilinear), far away is white.
    let centre = Vec3::new(300.5 / 1024.0, 1.0 - 700.5 / 1024.0, 0.0);
    let c = t.get_value(centre, None, 0);
    assert!(c[1] < 0.8, "red at the texel: {c:?}");
    assert_eq!(t.get_value(Vec3::new(0.8, 0.2, 0.0), None, 0), [1.0; 4]);
    t.validate().unwrap();
    let surface = Surface::new(&m);
    t.validate_geometry(&surface).unwrap();
}

#[test]
fn uniform_texture_bakes_to_one_node() {
    let tex = Texture2D::from_rgba8(64, 64, [10u8, 20, 30, 255].repeat(64 * 64)).unwrap();
    let t = bake(&square_with(tex), &BakeOptions::default()).unwrap();
    assert_eq!(t.node_count(), 1);
    let v = t.get_value(Vec3::new(0.5, 0.5, 0.0), None, 0);
    assert!((v[0] - 10.0 / 255.0).abs() < 1e-6);
}

#[test]
fn epsilon_merges_nearly_equal_texels() {
    // Two shades 2/255 apart: exact baking keeps the detail, epsilon 0.01 drops it.
    let px: Vec<u8> = (0..64 * 64)
        .flat_map(|i| if (i / 64 + i % 64) % 2 == 0 { [100u8, 100, 100, 255] } else { [102, 102, 102, 255] })
        .collect();
    let tex = Texture2D::from_rgba8(64, 64, px).unwrap();
    let m = square_with(tex);
    let exact = bake(&m, &BakeOptions::default()).unwrap();
    let loose = bake(&m, &BakeOptions { epsilon: 0.01, ..BakeOptions::default() }).unwrap();
    assert!(exact.node_count() > 1000, "{}", exact.node_count());
    assert_eq!(loose.node_count(), 1);
}

#[test]
fn spider_bakes_every_material() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/models/spider/spider.obj");
    let m = mesh::load(std::path::Path::new(path)).unwrap();
    let t = bake(
        &m,
        &BakeOptions { limits: octex::Limits { max_depth: 9, ..Default::default() }, ..BakeOptions::default() },
    )
    .unwrap();
    t.validate().unwrap();
    // Every textured material's colour shows up: sample each triangle's centroid and
    // compare with the bilinear texture there.
    let uvs = m.uvs.as_ref().unwrap();
    let mut close = 0;
    let mut total = 0;
    for (ti, tri) in m.triangles.iter().enumerate().step_by(7) {
        let Some(tex) = m.materials[m.material_of(ti)].texture.as_deref() else { continue };
        let p = tri.iter().map(|&i| m.positions[i as usize]).sum::<Vec3>() / 3.0;
        let uv = tri.iter().map(|&i| uvs[i as usize]).sum::<Vec2>() / 3.0;
        let want = tex.bilinear(uv);
        let got = t.get_value(p, None, 0);
        total += 1;
        if (0..3).all(|k| (got[k] - want[k]).abs() < 0.2) {
            close += 1;
        }
    }
    assert!(close * 10 >= total * 7, "{close} of {total} centroids match their texture");
}

/// One triangle whose UVs span `span` texture widths.
fn wrapped_triangle(tex: Texture2D, span: f32) -> octex::Mesh {
    let mut m = octex::Mesh {
        name: "wrapped".into(),
        positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
        uvs: Some(vec![Vec2::ZERO, Vec2::new(span, 0.0), Vec2::new(0.0, span)]),
        triangles: vec![[0, 1, 2]],
        materials: vec![Material { texture: Some(Arc::new(tex)), ..Material::default() }],
        triangle_materials: vec![0],
        ..Default::default()
    };
    m.compute_normals();
    m
}

#[test]
fn uvs_wrapping_a_uniform_texture_1e5_times_bake_to_one_value() {
    // Regression (issue 10, item 2): this took 49 s and 2.1 GB, then aborted (39.8 M nodes of
    // one colour for a span of 1e4).
    let m = wrapped_triangle(Texture2D::from_rgba8(1, 1, vec![200, 100, 50, 255]).unwrap(), 1e5);
    let t = bake(&m, &BakeOptions::default()).unwrap();
    assert_eq!(t.node_count(), 1, "a uniform texture needs no refinement");
    let v = t.get_value(Vec3::new(0.25, 0.25, 0.0), None, 0);
    for (k, want) in [200u8, 100, 50].into_iter().enumerate() {
        assert!((v[k] - want as f32 / 255.0).abs() < 1e-6, "{v:?}");
    }
}

#[test]
fn uvs_wrapping_a_varied_texture_stop_at_the_node_limit() {
    let tex = Texture2D::from_rgba8(2, 2, noise(16)).unwrap();
    let m = wrapped_triangle(tex, 1e5);
    let mut opts = BakeOptions::default();
    opts.limits.max_nodes = 20_000;
    let (t, report) = octex::bake::bake_with_report(&m, &opts).unwrap();
    assert!(report.limit_hit);
    assert!(t.node_count() <= 20_000, "{}", t.node_count());
    t.validate().unwrap();
}

#[test]
fn bake_max_depth_agrees_with_paints_limit() {
    let m = wrapped_triangle(Texture2D::from_rgba8(1, 1, vec![1, 2, 3, 255]).unwrap(), 1.0);
    let mut opts = BakeOptions::default();
    opts.limits.max_depth = octex::tree::MAX_DEPTH;
    bake(&m, &opts).unwrap();
    opts.limits.max_depth = octex::tree::MAX_DEPTH + 1;
    let e = bake(&m, &opts).unwrap_err();
    assert!(e.to_string().contains(&format!("max_depth: must be at most {}", octex::tree::MAX_DEPTH)), "{e}");
}
