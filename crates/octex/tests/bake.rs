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
    // The paper's section 7 bake: leaves of about a texel, no refinement for fidelity.
    let t = bake(&m, &BakeOptions::matched_resolution()).unwrap();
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
    // The texel's centre reads its texel (the default bake's leaves take the texels centred
    // in them), far away is white.
    let centre = Vec3::new(300.5 / 1024.0, 1.0 - 700.5 / 1024.0, 0.0);
    let c = t.get_value(centre, None, 0);
    assert_eq!(c, [1.0, 0.0, 0.0, 1.0], "red at the texel");
    // The resolution-matched bake is a branch too, red-ish there (the bilinear mean).
    let matched = bake(&m, &BakeOptions::matched_resolution()).unwrap();
    assert!(matched.stats().nodes <= 40, "{:?}", matched.stats());
    let c = matched.get_value(centre, None, 0);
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

/// A 2x1 plane made of two unit squares, each mapped to its own UV island (16x16 texels of a
/// 64x64 atlas, a 3-texel gutter between them, none around), the atlas holding `f(p)` at
/// each island texel's surface point `p` and black in the gutters: an atlas nobody padded.
fn unpadded_atlas(f: impl Fn(Vec3) -> [u8; 3]) -> octex::Mesh {
    let n = 64u32;
    let s = n as f32;
    let (a0, a1) = (4.0 / s, 20.0 / s);
    let (b0, b1) = (23.0 / s, 39.0 / s);
    let mut px = Vec::with_capacity((n * n * 4) as usize);
    for y in 0..n {
        for x in 0..n {
            let (u, v) = ((x as f32 + 0.5) / s, 1.0 - (y as f32 + 0.5) / s);
            let inside = |lo: f32, hi: f32, t: f32| t > lo && t < hi;
            let p = if inside(a0, a1, u) && inside(a0, a1, v) {
                Some(Vec3::new((u - a0) / (a1 - a0), (v - a0) / (a1 - a0), 0.0))
            } else if inside(b0, b1, u) && inside(a0, a1, v) {
                Some(Vec3::new(1.0 + (u - b0) / (b1 - b0), (v - a0) / (a1 - a0), 0.0))
            } else {
                None
            };
            let [r, g, b] = p.map_or([0, 0, 0], &f);
            px.extend_from_slice(&[r, g, b, 255]);
        }
    }
    let tex = Texture2D::from_rgba8(n, n, px).unwrap();
    let v = |x: f32, y: f32| Vec3::new(x, y, 0.0);
    let positions =
        vec![v(0.0, 0.0), v(1.0, 0.0), v(1.0, 1.0), v(0.0, 1.0), v(1.0, 0.0), v(2.0, 0.0), v(2.0, 1.0), v(1.0, 1.0)];
    let uvs = vec![
        Vec2::new(a0, a0),
        Vec2::new(a1, a0),
        Vec2::new(a1, a1),
        Vec2::new(a0, a1),
        Vec2::new(b0, a0),
        Vec2::new(b1, a0),
        Vec2::new(b1, a1),
        Vec2::new(b0, a1),
    ];
    let tris = vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]];
    let mut m = octex::Mesh::from_arrays(positions, tris, Some(uvs), None).unwrap();
    m.materials = vec![Material { texture: Some(Arc::new(tex)), ..Material::default() }];
    m.triangle_materials = vec![0; 4];
    m
}

/// A xorshift stream of numbers in 0..1 (24 bits each), the same every run.
fn unit_stream() -> impl FnMut() -> f32 {
    let mut x = 0x2545_f491_4f6c_dd1du64;
    move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// Surface points of the 2x1 plane, most of them within a texel (1/16) of a chart edge.
fn plane_points(count: usize) -> Vec<Vec3> {
    let mut next = unit_stream();
    (0..count)
        .map(|i| {
            let (a, b) = (next(), next());
            match i % 4 {
                // Near the seam between the charts, near an outer edge, near a corner, anywhere.
                0 => Vec3::new(1.0 + (a - 0.5) * 0.125, b, 0.0),
                1 => Vec3::new(a * 2.0, b * 0.0625, 0.0),
                2 => Vec3::new(a * 0.0625, 1.0 - b * 0.0625, 0.0),
                _ => Vec3::new(a * 2.0, b, 0.0),
            }
        })
        .collect()
}

#[test]
fn unpadded_gutters_leave_no_seam() {
    // One colour over both charts: every surface point must read it, at the seam between
    // the charts and along the atlas's outer edges too.
    let c = [200u8, 120, 40];
    let m = unpadded_atlas(|_| c);
    let t = bake(&m, &BakeOptions::default()).unwrap();
    let want = c.map(|x| x as f32 / 255.0);
    let mut worst = 0.0f32;
    for p in plane_points(4000) {
        let v = t.get_value(p, Some(Vec3::Z), 0);
        let d = (0..3).map(|k| (v[k] - want[k]).abs()).fold(0.0, f32::max);
        worst = worst.max(d);
        assert!(d <= 1.0 / 255.0, "{p}: {v:?}, want {want:?}");
    }
    eprintln!("one colour: worst difference {:.2}/255, {} nodes", worst * 255.0, t.stats().nodes);
    // One colour everywhere the surface reads: the bake needs no detail at all.
    assert!(t.stats().nodes <= 16, "{:?}", t.stats());
}

#[test]
fn unpadded_gutters_keep_a_ramp_continuous_across_the_seam() {
    // Red rises with x over both charts (60 to 220 across the 2x1 plane), green with y.
    let f = |p: Vec3| [(60.0 + 80.0 * p.x).round() as u8, (40.0 + 160.0 * p.y).round() as u8, 90];
    let m = unpadded_atlas(f);
    // The resolution-matched bake: a leaf is at most 1.5 texels (3/32) across and takes the
    // mean over its surface, so it may differ from the ramp at a point by green's rise over
    // half a leaf: 160 x 3/64 = 7.5, + rounding. The default bake's leaves take the mean of
    // the texels centred in them (green's steps of 10 a texel are within its tolerance, so
    // it does not split them further), which a point of the leaf may lie a leaf's width
    // from: 160 x 3/32 = 15, + rounding. A gutter read drops half the value at an edge (40
    // or more).
    for (opts, tol) in [(BakeOptions::matched_resolution(), 9.0), (BakeOptions::default(), 16.0)] {
        let t = bake(&m, &opts).unwrap();
        let mut worst = 0.0f32;
        for p in plane_points(4000) {
            let v = t.get_value(p, Some(Vec3::Z), 0);
            let want = f(p).map(|x| x as f32);
            let d = (0..3).map(|k| (v[k] * 255.0 - want[k]).abs()).fold(0.0, f32::max);
            worst = worst.max(d);
            assert!(d <= tol, "{p}: {:?}, want {want:?} ({opts:?})", v.map(|x| x * 255.0));
        }
        eprintln!("ramp: worst difference {worst:.2}/255 (tolerance {tol}), {} nodes", t.stats().nodes);
    }
}

/// Calls `f(value, texel)` at every texel centre of the square's `n` x `n` map `px` (texel
/// (x, y) lies at ((x + 0.5) / n, 1 - (y + 0.5) / n)) with what `t` reads there.
fn at_square_texel_centres(t: &octex::Octex, px: &[u8], n: usize, mut f: impl FnMut([f32; 4], &[u8])) {
    for y in 0..n {
        for x in 0..n {
            let p = Vec3::new((x as f32 + 0.5) / n as f32, 1.0 - (y as f32 + 0.5) / n as f32, 0.0);
            f(t.get_value(p, Some(Vec3::Z), 0), &px[(y * n + x) * 4..(y * n + x) * 4 + 4]);
        }
    }
}

/// PSNR of `t` against the noise square's texture at its texel centres, computed here
/// from the square's own map (texel (x, y) lies at ((x + 0.5) / n, 1 - (y + 0.5) / n)),
/// independently of `texel_fidelity`.
fn square_psnr(t: &octex::Octex, px: &[u8], n: usize) -> f64 {
    let mut sq = 0.0f64;
    at_square_texel_centres(t, px, n, |v, texel| {
        for c in 0..3 {
            let d = f64::from(v[c]) - f64::from(texel[c]) / 255.0;
            sq += d * d / 3.0;
        }
    });
    let mse = sq / (n * n) as f64;
    if mse > 0.0 {
        10.0 * (1.0 / mse).log10()
    } else {
        f64::INFINITY
    }
}

#[test]
fn exact_texels_reproduce_a_noise_texture_at_every_texel_centre() {
    let n = 256usize;
    let px = noise(n * n * 4);
    let m = square_with(Texture2D::from_rgba8(n as u32, n as u32, px.clone()).unwrap());
    let smooth = bake(&m, &BakeOptions::matched_resolution()).unwrap();
    let default = bake(&m, &BakeOptions::default()).unwrap();
    let exact =
        bake(&m, &BakeOptions { texel_tolerance: Some(octex::bake::EXACT_TEXEL_TOLERANCE), ..BakeOptions::default() })
            .unwrap();
    let fid = |t: &octex::Octex| octex::bake::texel_fidelity(&m, t, 0);
    let (fs, fd, fe) = (fid(&smooth), fid(&default), fid(&exact));
    let (ps, pd, pe) = (square_psnr(&smooth, &px, n), square_psnr(&default, &px, n), square_psnr(&exact, &px, n));
    let leaves = |t: &octex::Octex| t.stats().leaves as f64 / (n * n) as f64;
    eprintln!(
        "matched: {ps:.2} dB ({fs:?}), {:.2} leaves per texel; default: {pd:.2} dB ({fd:?}), {:.2}; exact: {pe:.2} dB ({fe:?}), {:.2}",
        leaves(&smooth),
        leaves(&default),
        leaves(&exact)
    );
    // The measurement agrees with the brute-force one (it counts the centres on the
    // square's diagonal twice, once per triangle).
    // (Past 100 dB the error is float rounding.)
    for (f, p) in [(fs, ps), (fd, pd), (fe, pe)] {
        assert!((f.psnr_db.min(100.0) - p.min(100.0)).abs() < 0.2, "{f:?} against {p}");
    }
    assert!(fe.texels >= (n * n) as u64);
    // Every texel centre reads its own texel; the resolution-matched bake blurs them. On
    // noise (neighbouring texels differ by far more than any tolerance) the default bake
    // refines as the exact one does.
    assert!(pe >= 60.0 && fe.exact_share >= 0.999, "{fe:?}");
    assert!(pd >= 40.0, "{fd:?}");
    assert!(ps < 20.0, "{fs:?}");
    assert!(leaves(&exact) < 2.0, "{} leaves per texel", leaves(&exact));
}

/// The texel tolerance bounds the error at every texel centre: on the flat square (texel
/// centres a texel apart, so a cell of a quarter texel never holds two) every centre reads
/// its own texel within the tolerance (the mean of texels spread at most that much), for
/// a texture of low-amplitude noise whose neighbours differ by up to 48/255; the
/// resolution-matched bake does not.
#[test]
fn every_texel_centre_reads_within_the_texel_tolerance() {
    let n = 64usize;
    let mut x = 0x243f_6a88_85a3_08d3u64;
    let px: Vec<u8> = (0..n * n)
        .flat_map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = |s: u32| 100 + ((x >> s) % 49) as u8;
            [v(0), v(8), v(16), 255]
        })
        .collect();
    let m = square_with(Texture2D::from_rgba8(n as u32, n as u32, px.clone()).unwrap());
    let worst = |t: &octex::Octex| {
        let mut worst = 0.0f32;
        at_square_texel_centres(t, &px, n, |v, texel| {
            for c in 0..3 {
                worst = worst.max((v[c] * 255.0 - f32::from(texel[c])).abs());
            }
        });
        worst
    };
    for steps in [12.0f32, 24.0] {
        let t = bake(&m, &BakeOptions { texel_tolerance: Some(steps / 255.0), ..BakeOptions::default() }).unwrap();
        // Within the tolerance, plus half a step of the stored sample's rounding.
        let w = worst(&t);
        eprintln!("tolerance {steps}: worst {w}/255, {} nodes", t.node_count());
        assert!(w <= steps + 0.5 + 1e-3, "tolerance {steps}: worst {w}/255");
    }
    let matched = worst(&bake(&m, &BakeOptions::matched_resolution()).unwrap());
    assert!(matched > 24.5, "the resolution-matched bake blurs: worst {matched}/255");
}

/// The spider at its texel centres with the default bake. About a minute in release on
/// this project's 2-core machine and 600 MB: `cargo test --release -p octex --test bake --
/// --ignored`.
#[test]
#[ignore]
fn the_default_bake_reproduces_the_spider_at_40_db() {
    let m = mesh::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/models/spider/spider.obj"
    )))
    .unwrap();
    octex::memory::set_max_memory(8 << 30);
    let t = bake(&m, &BakeOptions::default()).unwrap();
    let f = octex::bake::texel_fidelity(&m, &t, 0);
    eprintln!("{f:?}, {} nodes, {:.2} leaves per texel", t.stats().nodes, t.stats().leaves as f64 / f.texels as f64);
    assert!(f.psnr_db >= 40.0, "{f:?}");
}

/// `bake_unfiltered` leaves the filtered samples to `finish` (the bake skips them while it
/// refines, so that their pages are taken only at the end): the finished tree's filtered
/// lookups at every level must be those of the same tree with every filtered sample
/// computed again from scratch (`rebuild_filtered`), and the fidelity measured before
/// `finish` that of the finished tree.
#[test]
fn a_bake_finished_later_filters_as_one_computed_from_scratch() {
    let mut m = mesh::builtin("sphere").unwrap();
    let tex = Texture2D::from_rgba8(128, 128, noise(128 * 128 * 4)).unwrap();
    m.materials = vec![Material { texture: Some(Arc::new(tex)), ..Material::default() }];
    m.triangle_materials = vec![0; m.triangles.len()];
    let (unfiltered, _) = octex::bake::bake_unfiltered(&m, &BakeOptions::default()).unwrap();
    let early = unfiltered.texel_fidelity(&m, 0);
    let t = unfiltered.finish();
    t.validate().unwrap();
    assert_eq!(early, octex::bake::texel_fidelity(&m, &t, 0));
    let mut scratch = t.clone();
    scratch.rebuild_filtered();

    let surface = Surface::new(&m);
    let depth = t.stats().max_depth;
    let mut next = unit_stream();
    let mut above_leaves = 0;
    for _ in 0..4000 {
        // Points on the surface (a random triangle, random barycentrics), at every level.
        let tri = (next() * m.triangles.len() as f32) as usize % m.triangles.len();
        let [a, b, c] = m.triangle(tri);
        let (u, v) = (next(), next());
        let (u, v) = if u + v > 1.0 { (1.0 - u, 1.0 - v) } else { (u, v) };
        let p = a + (b - a) * u + (c - a) * v;
        let normal = surface.normal(tri as u32);
        let level = ((next() * (depth as f32 + 1.0)) as u8).min(depth);
        let width = t.root_cube().cell_size(level);
        let got = t.get_filtered(p, Some(normal), width, 0);
        assert_eq!(got, scratch.get_filtered(p, Some(normal), width, 0), "point {p} at width {width}");
        above_leaves += usize::from(level + 2 < depth);
    }
    assert!(above_leaves > 2000, "{above_leaves} lookups two levels or more above the leaves");
}
