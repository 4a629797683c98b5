//! `.otx` save and load speed and file size (issues 13 and 16), on the demo's two bakes: the
//! spider of `../shared/models/spider` (five materials, JPEG textures) and the section-7
//! square of 1024x1024 random texels; the file is compared with the lossless PNG of the
//! source textures, as `octex demo` does.
//!
//! ```text
//! cargo bench -p octex --bench otx
//! OCTEX_OTX_ROUNDS=5 OCTEX_OTX_CASES=spider,square OCTEX_OTX_LEVELS=1,3,6 cargo bench -p octex --bench otx
//! ```
//!
//! Throughput is raw section bytes (what is compressed on save and decompressed on load, as
//! the file's section headers give it) per second of [`octex::io::to_bytes`] and
//! [`octex::io::from_bytes`], in memory (no disk), the minimum over `OCTEX_OTX_ROUNDS`
//! interleaved rounds. With `OCTEX_OTX_LEVELS`, each section of the file is also recompressed
//! at those zstd levels on one core, to compare size and speed on real data. It also prints
//! how far the loaded tree's filtered samples are from the saved tree's (recomputed from its
//! own areas, and as baked), in steps of 1/255: what the area shares' precision costs.

#![allow(missing_docs)]

use std::collections::BTreeSet;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use image::ImageEncoder;
use octex::bake::{bake, BakeOptions};
use octex::{mesh, Material, Mesh, Octex, Texture2D};

fn env_or(name: &str, default: &str) -> String {
    std::env::var(name).unwrap_or_else(|_| default.to_string())
}

/// The demo's random texels (section 7): the same on every run.
fn noise(n: usize) -> Vec<u8> {
    let mut x = 0x2545_f491_4f6c_dd1du64;
    (0..n * n)
        .flat_map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            [(x >> 24) as u8, (x >> 32) as u8, (x >> 40) as u8, 255]
        })
        .collect()
}

/// Lossless PNG bytes of a texture's RGB texels (level 0), as `octex demo` measures them.
fn png_len(t: &Texture2D) -> usize {
    let (w, h) = t.level_size(0);
    let mut rgb = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            rgb.extend_from_slice(&t.texel(0, x, y)[..3]);
        }
    }
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png).write_image(&rgb, w, h, image::ExtendedColorType::Rgb8).unwrap();
    png.len()
}

/// The PNG bytes of every distinct texture of `m`.
fn pngs_len(m: &Mesh) -> usize {
    let mut seen = BTreeSet::new();
    m.materials
        .iter()
        .filter_map(|mat| mat.texture.as_ref())
        .filter(|t| seen.insert(Arc::as_ptr(t) as usize))
        .map(|t| png_len(t))
        .sum()
}

fn case(name: &str) -> Option<(Mesh, Octex)> {
    let m = match name {
        "spider" => {
            let p = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/models/spider/spider.obj");
            if !Path::new(p).exists() {
                println!("{name}: {p} not found, skipped");
                return None;
            }
            mesh::load(Path::new(p)).unwrap()
        }
        "square" => {
            let tex = Texture2D::from_rgba8(1024, 1024, noise(1024)).unwrap();
            let mut m = mesh::builtin("square").unwrap();
            m.materials = vec![Material { texture: Some(Arc::new(tex)), ..Material::default() }];
            m.triangle_materials = vec![0; m.triangles.len()];
            m
        }
        _ => panic!("OCTEX_OTX_CASES: unknown case {name} (spider, square)"),
    };
    let t0 = Instant::now();
    let t = bake(&m, &BakeOptions::default()).unwrap();
    println!("{name}: baked {} nodes in {:.1} s", t.node_count(), t0.elapsed().as_secs_f64());
    Some((m, t))
}

/// (tag, codec, raw_len, stored payload) of every section of a well-formed file.
fn sections(bytes: &[u8]) -> Vec<(String, u8, u64, &[u8])> {
    let count = u32::from_le_bytes(bytes[16..20].try_into().unwrap());
    let mut pos = 24;
    let mut out = Vec::new();
    for _ in 0..count {
        let h = &bytes[pos..pos + 32];
        let raw = u64::from_le_bytes(h[8..16].try_into().unwrap());
        let stored = u64::from_le_bytes(h[16..24].try_into().unwrap()) as usize;
        out.push((String::from_utf8_lossy(&h[..4]).into_owned(), h[4], raw, &bytes[pos + 32..pos + 32 + stored]));
        pos += 32 + stored;
    }
    out
}

/// The largest difference between the filtered samples of `a` and `b` (trees of one shape),
/// over every node, channel and component, in steps of 1/255, and how many nodes differ.
fn filtered_steps(a: &Octex, b: &Octex) -> (f32, usize) {
    let (mut qa, mut qb) = (vec![Octex::ROOT], vec![Octex::ROOT]);
    let (mut i, mut worst, mut off) = (0, 0.0f32, 0);
    while i < qa.len() {
        let (x, y) = (qa[i], qb[i]);
        let mut differs = false;
        for c in 0..a.channel_count() {
            let (va, vb) = (a.filtered_value(x, c), b.filtered_value(y, c));
            for k in 0..4 {
                let d = (va[k] - vb[k]).abs() * 255.0;
                worst = worst.max(d);
                differs |= d > 1e-3;
            }
        }
        off += differs as usize;
        if differs && std::env::var("OCTEX_TMP_DEBUG").is_ok() {
            let d = (0..4)
                .map(|k| (a.filtered_value(x, 0)[k] - b.filtered_value(y, 0)[k]).abs() * 255.0)
                .fold(0.0, f32::max);
            if d > 4.0 {
                println!(
                    "node depth {} pot {:08b} ex {:08b} area {} / {} d {d}",
                    a.depth(x),
                    a.potential_mask(x),
                    a.child_mask(x),
                    a.node_area(x),
                    b.node_area(y)
                );
                println!("   a shares {:?}", a.child_areas(x).map(|(_, v)| v / a.node_area(x)).collect::<Vec<_>>());
                println!("   b shares {:?}", b.child_areas(y).map(|(_, v)| v / b.node_area(y)).collect::<Vec<_>>());
                println!("   a kids {:?}", a.children(x).map(|(_, c)| a.filtered_value(c, 0)).collect::<Vec<_>>());
                println!("   b kids {:?}", b.children(y).map(|(_, c)| b.filtered_value(c, 0)).collect::<Vec<_>>());
                println!("   a {:?} b {:?}", a.filtered_value(x, 0), b.filtered_value(y, 0));
                std::process::exit(0);
            }
        }
        qa.extend(a.children(x).map(|(_, c)| c));
        qb.extend(b.children(y).map(|(_, c)| c));
        i += 1;
    }
    (worst, off)
}

fn mbps(bytes: u64, d: Duration) -> f64 {
    bytes as f64 / 1e6 / d.as_secs_f64()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if !args.iter().any(|a| a == "--bench") && std::env::var("OCTEX_OTX_CASES").is_err() {
        println!("otx: run with `cargo bench -p octex --bench otx` (see the file's docs)");
        return;
    }
    let rounds: usize = env_or("OCTEX_OTX_ROUNDS", "5").parse().expect("OCTEX_OTX_ROUNDS: an integer");
    let levels: Vec<i32> = env_or("OCTEX_OTX_LEVELS", "")
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().parse().expect("OCTEX_OTX_LEVELS: integers"))
        .collect();
    println!(
        "otx: format version {}, min of {rounds} interleaved rounds, {} threads",
        octex::io::VERSION,
        rayon::current_num_threads()
    );
    for name in env_or("OCTEX_OTX_CASES", "square,spider").split(',') {
        let Some((m, t)) = case(name.trim()) else { continue };
        let png = pngs_len(&m);
        let bytes = octex::io::to_bytes(&t).unwrap();
        let secs = sections(&bytes);
        let raw: u64 = secs.iter().map(|s| s.2).sum();
        for (tag, _, r, st) in &secs {
            println!("  {tag}: raw {r:>11} bytes, stored {:>10} ({:.3} of raw)", st.len(), st.len() as f64 / *r as f64);
        }
        let (mut save, mut load) = (Duration::MAX, Duration::MAX);
        for _ in 0..rounds {
            let t0 = Instant::now();
            let b = octex::io::to_bytes(&t).unwrap();
            save = save.min(t0.elapsed());
            let t0 = Instant::now();
            let u = octex::io::from_bytes(&b, Path::new("bench.otx")).unwrap();
            load = load.min(t0.elapsed());
            assert_eq!(u.node_count(), t.node_count());
        }
        println!(
            "  {} nodes: save {:.0} ms ({:.0} MB/s of raw sections), load {:.0} ms ({:.0} MB/s), raw {raw} bytes, file {} bytes, PNG {png} bytes: .otx {:.3}x PNG",
            t.node_count(),
            save.as_secs_f64() * 1e3,
            mbps(raw, save),
            load.as_secs_f64() * 1e3,
            mbps(raw, load),
            bytes.len(),
            bytes.len() as f64 / png as f64
        );
        // Version 3 may store area shares in 8 bits where the samples below are close: how
        // far the loaded tree's filtered samples are from the saved tree's, in 8-bit steps.
        let u = octex::io::from_bytes(&bytes, Path::new("bench.otx")).unwrap();
        let (steps, off) = filtered_steps(&t, &u);
        let mut exact = t.clone();
        exact.rebuild_filtered();
        let (steps_r, off_r) = filtered_steps(&exact, &u);
        let (steps_b, off_b) = filtered_steps(&exact, &t);
        println!(
            "  filtered samples after loading, in steps of 1/255: at most {steps_r:.3} from the saved tree's recomputed from its own areas ({off_r} nodes differ); {steps:.3} from the saved tree's as baked ({off} nodes; baked vs recomputed: {steps_b:.3}, {off_b} nodes)"
        );
        for &level in &levels {
            let (mut size, mut ct, mut dt) = (0usize, Duration::ZERO, Duration::ZERO);
            for (_, codec, _, st) in &secs {
                let data = if *codec == 1 { zstd::bulk::decompress(st, 8 << 30).unwrap() } else { st.to_vec() };
                let t0 = Instant::now();
                let c = zstd::bulk::compress(&data, level).unwrap();
                ct += t0.elapsed();
                let t0 = Instant::now();
                let d = zstd::bulk::decompress(&c, data.len()).unwrap();
                dt += t0.elapsed();
                assert_eq!(d, data);
                size += c.len();
            }
            println!(
                "  zstd level {level:>2}: {size:>10} bytes ({:.3}x PNG), compress {:.0} MB/s, decompress {:.0} MB/s (one core)",
                size as f64 / png as f64,
                mbps(raw, ct),
                mbps(raw, dt)
            );
        }
    }
}
