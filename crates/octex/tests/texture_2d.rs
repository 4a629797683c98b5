//! Texture2D: MIP chain, bilinear/trilinear lookups and file loading.

use glam::{Vec2, Vec4};
use octex::{Error, Texture2D};

/// A w x h texture whose texel (x, y) is (x, y, 0, 255) (row 0 = top).
fn ramp(w: u32, h: u32) -> Texture2D {
    let mut v = Vec::new();
    for y in 0..h {
        for x in 0..w {
            v.extend_from_slice(&[x as u8, y as u8, 0, 255]);
        }
    }
    Texture2D::from_rgba8(w, h, v).unwrap()
}

fn close(a: Vec4, b: Vec4) -> bool {
    (a - b).abs().max_element() < 1e-5
}

#[test]
fn bilinear_at_texel_centres_returns_texels_with_v_up() {
    let t = ramp(4, 3);
    for y in 0..3 {
        for x in 0..4 {
            // v = 0 is the bottom row: image row y has its centre at v = 1 - (y + 0.5) / h.
            let uv = Vec2::new((x as f32 + 0.5) / 4.0, 1.0 - (y as f32 + 0.5) / 3.0);
            let c = t.texel(0, x, y);
            let want = Vec4::new(c[0] as f32, c[1] as f32, c[2] as f32, c[3] as f32) / 255.0;
            assert!(close(t.bilinear(uv), want), "({x},{y})");
        }
    }
}

#[test]
fn bilinear_interpolates_between_centres_and_wraps() {
    let t = ramp(4, 1);
    // Half way between texel 1 and 2.
    let c = t.bilinear(Vec2::new(0.5, 0.5));
    assert!((c.x - 1.5 / 255.0).abs() < 1e-6);
    // At u = 0 we are half way between texel 3 (wrapped) and texel 0.
    let c = t.bilinear(Vec2::new(0.0, 0.5));
    assert!((c.x - 1.5 / 255.0).abs() < 1e-6);
    // Repeat wrap: integer shifts of uv give the same value, negative ones too.
    for uv in [Vec2::new(0.3, 0.7), Vec2::new(0.9, 0.1)] {
        let a = t.bilinear(uv);
        assert!(close(a, t.bilinear(uv + Vec2::new(3.0, -2.0))));
        assert!(close(a, t.bilinear(uv - Vec2::new(1.0, 1.0))));
    }
    // Extreme and non-finite coordinates do not panic.
    let _ = t.bilinear(Vec2::new(f32::NAN, f32::INFINITY));
    let _ = t.trilinear(Vec2::new(-1e30, 1e30), f32::NAN);
}

#[test]
fn mip_chain_averages_boxes() {
    // 2x2 -> 1x1 is the mean.
    let t = Texture2D::from_rgba8(2, 2, vec![0, 0, 0, 0, 100, 0, 0, 0, 0, 200, 0, 0, 100, 200, 0, 0]).unwrap();
    assert_eq!(t.levels(), 2);
    assert_eq!(t.texel(1, 0, 0), [50, 100, 0, 0]);
    // Odd width: 3 -> 1 is the mean of the three (box filter, all levels to 1x1).
    let t = Texture2D::from_rgba8(3, 1, vec![0, 0, 0, 0, 30, 0, 0, 0, 90, 0, 0, 0]).unwrap();
    assert_eq!(t.levels(), 2);
    assert_eq!(t.texel(1, 0, 0)[0], 40);
    // 1000x600 has levels down to 1x1.
    let t = Texture2D::from_rgba8(1000, 600, vec![9; 1000 * 600 * 4]).unwrap();
    assert_eq!(t.levels(), 10);
    assert_eq!(t.level_size(9), (1, 1));
    assert_eq!(t.texel(9, 0, 0), [9; 4]);
}

#[test]
fn trilinear_matches_levels_at_integer_lod_and_blends_between() {
    let t = ramp(16, 16);
    let uv = Vec2::new(0.37, 0.61);
    for l in 0..t.levels() {
        assert!(close(t.trilinear(uv, l as f32), t.bilinear_level(uv, l)));
    }
    let mid = t.trilinear(uv, 1.5);
    let want = (t.bilinear_level(uv, 1) + t.bilinear_level(uv, 2)) * 0.5;
    assert!(close(mid, want));
    // Clamped to the chain.
    assert!(close(t.trilinear(uv, -3.0), t.bilinear(uv)));
    assert!(close(t.trilinear(uv, 99.0), t.bilinear_level(uv, t.levels() - 1)));
}

#[test]
fn memory_counts_all_levels() {
    let t = ramp(8, 8);
    assert!(t.memory_bytes() >= (64 + 16 + 4 + 1) * 4);
    assert!(t.memory_bytes() < (64 + 16 + 4 + 1) * 4 + 256);
}

#[test]
fn load_png_round_trip_and_spider_jpeg() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("t.png");
    let img = image::RgbaImage::from_fn(3, 2, |x, y| image::Rgba([x as u8 * 10, y as u8 * 20, 7, 255]));
    img.save(&p).unwrap();
    let t = Texture2D::load(&p).unwrap();
    assert_eq!((t.width, t.height), (3, 2));
    assert_eq!(t.texel(0, 2, 1), [20, 20, 7, 255]);
    let spider = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/models/spider/SpiderTex.jpg");
    let t = Texture2D::load(std::path::Path::new(spider)).unwrap();
    assert!(t.width > 1 && t.height > 1);
}

#[test]
fn load_garbage_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("garbage.png");
    std::fs::write(&p, b"\x89PNG\r\n\x1a\nthis is not really a png").unwrap();
    match Texture2D::load(&p) {
        Err(e @ Error::Image { .. }) => assert!(e.to_string().contains("garbage.png"), "{e}"),
        other => panic!("expected Error::Image, got {other:?}"),
    }
    let p = dir.path().join("empty.jpg");
    std::fs::write(&p, b"").unwrap();
    assert!(matches!(Texture2D::load(&p), Err(Error::Image { .. })));
    assert!(Texture2D::load(&dir.path().join("missing.png")).is_err());
}

#[test]
fn load_refuses_absurd_sizes_before_decoding() {
    // A PNG whose header claims 100000 x 100000 pixels (40 GB of RGBA), and nothing else.
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend(100_000u32.to_be_bytes());
    ihdr.extend(100_000u32.to_be_bytes());
    ihdr.extend([8, 6, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(13u32.to_be_bytes());
    png.extend(&ihdr);
    png.extend(crc32fast::hash(&ihdr).to_be_bytes());
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("huge.png");
    std::fs::write(&p, &png).unwrap();
    match Texture2D::load(&p) {
        Err(e @ Error::Image { .. }) => assert!(e.to_string().contains("huge.png"), "{e}"),
        other => panic!("expected Error::Image, got {other:?}"),
    }
}
