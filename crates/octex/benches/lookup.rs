//! Lookup speed: octex point and filtered lookups beside bilinear and trilinear lookups into
//! a 2D texture of the same detail, in one run (issue 2's figures).
//!
//! The scene is the paper's section 7 square: a 1024x1024 texture of random texels baked
//! into an octex (about a million leaves). Coherent lookups walk the square in scan order;
//! random lookups visit the same points shuffled. Run with `cargo bench -p octex --bench
//! lookup`; the set-up also prints the memory and file-size comparison.

// criterion_group! generates an undocumented function.
#![allow(missing_docs)]

use std::hint::black_box;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use glam::{Vec2, Vec3};
use octex::bake::{bake, BakeOptions};
use octex::{mesh, Material, PackedOctex, Texture2D};

const N: usize = 1024;
const SIDE: usize = 300; // lookups per row: SIDE^2 per iteration, 3.4 texels apart (a non-integer MIP level)

fn noise(n: usize) -> Vec<u8> {
    let mut x = 0x2545_f491_4f6c_dd1du64;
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

struct Scene {
    tex: Texture2D,
    packed: PackedOctex,
    coherent: Vec<(Vec3, Vec2)>,
    random: Vec<(Vec3, Vec2)>,
}

fn scene() -> Scene {
    let tex = Texture2D::from_rgba8(N as u32, N as u32, noise(N * N * 4)).unwrap();
    let mut m = mesh::builtin("square").unwrap();
    m.materials = vec![Material { texture: Some(Arc::new(tex.clone())), ..Material::default() }];
    m.triangle_materials = vec![0; m.triangles.len()];
    let t = bake(&m, &BakeOptions::default()).unwrap();
    let packed = t.pack();
    let levels: usize = (0..tex.levels())
        .map(|l| {
            let (w, h) = tex.level_size(l);
            (w * h * 3) as usize
        })
        .sum();
    let bytes = octex::io::to_bytes(&t).unwrap();
    let mut png = Vec::new();
    let rgb: Vec<u8> = (0..N * N)
        .flat_map(|i| {
            let c = tex.texel(0, (i % N) as u32, (i / N) as u32);
            [c[0], c[1], c[2]]
        })
        .collect();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(&rgb, N as u32, N as u32, image::ExtendedColorType::Rgb8)
        .unwrap();
    eprintln!(
        "square 1024^2: {} leaves, {} nodes; packed octex {} bytes ({:.2} per leaf), editable {} bytes; \
         2D RGB8 with MIP chain {} bytes; ratio packed/2D = {:.3}; .otx {} bytes vs PNG {} bytes (ratio {:.3})",
        packed.leaf_count(),
        packed.node_count(),
        packed.memory_bytes(),
        packed.memory_bytes() as f64 / packed.leaf_count() as f64,
        t.stats().memory.total(),
        levels,
        packed.memory_bytes() as f64 / levels as f64,
        bytes.len(),
        png.len(),
        bytes.len() as f64 / png.len() as f64
    );
    let mut coherent = Vec::with_capacity(SIDE * SIDE);
    for j in 0..SIDE {
        for i in 0..SIDE {
            let uv = Vec2::new((i as f32 + 0.37) / SIDE as f32, (j as f32 + 0.61) / SIDE as f32);
            coherent.push((Vec3::new(uv.x, uv.y, 0.0), uv));
        }
    }
    let mut random = coherent.clone();
    let mut x = 88172645463325252u64;
    for i in (1..random.len()).rev() {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        random.swap(i, (x % (i as u64 + 1)) as usize);
    }
    Scene { tex, packed, coherent, random }
}

use image::ImageEncoder;

/// Times `f` over all points, interleaving the variants so that a busy machine slows them
/// alike; returns the best of `rounds` in nanoseconds per lookup.
fn interleaved(s: &Scene, rounds: usize) {
    use std::time::Instant;
    // The footprint is the spacing of the lookups, as for a renderer's neighbouring pixels.
    let width = 1.0 / SIDE as f32;
    let lod = (N as f32 / SIDE as f32).log2();
    for (order, pts) in [("coherent", &s.coherent), ("random", &s.random)] {
        let mut best = [f64::INFINITY; 4];
        for _ in 0..rounds {
            let t0 = Instant::now();
            let mut acc = 0.0f32;
            for &(_, uv) in pts.iter() {
                acc += s.tex.bilinear(uv).x;
            }
            let t1 = Instant::now();
            for &(_, uv) in pts.iter() {
                acc += s.tex.trilinear(uv, lod).x;
            }
            let t2 = Instant::now();
            let mut a = s.packed.accessor();
            for &(p, _) in pts.iter() {
                acc += a.lookup(p, None, 0)[0];
            }
            let t3 = Instant::now();
            let mut a = s.packed.accessor();
            for &(p, _) in pts.iter() {
                acc += a.filtered(p, None, width, 0)[0];
            }
            let t4 = Instant::now();
            black_box(acc);
            for (k, d) in [t1 - t0, t2 - t1, t3 - t2, t4 - t3].into_iter().enumerate() {
                best[k] = best[k].min(d.as_secs_f64() * 1e9 / pts.len() as f64);
            }
        }
        eprintln!(
            "{order}: 2d bilinear {:.1} ns, 2d trilinear {:.1} ns, octex point {:.1} ns, octex filtered {:.1} ns; \
             filtered/trilinear = {:.2}, point/bilinear = {:.2}",
            best[0],
            best[1],
            best[2],
            best[3],
            best[3] / best[1],
            best[2] / best[0]
        );
    }
}

/// The criterion benchmarks.
fn lookups(c: &mut Criterion) {
    let s = scene();
    interleaved(&s, 15);
    let width = 1.0 / SIDE as f32;
    let lod = (N as f32 / SIDE as f32).log2();
    let mut g = c.benchmark_group("lookup");
    g.throughput(Throughput::Elements((SIDE * SIDE) as u64));
    g.sample_size(20);
    for (order, pts) in [("coherent", &s.coherent), ("random", &s.random)] {
        g.bench_function(format!("2d_bilinear/{order}"), |b| {
            b.iter(|| {
                let mut acc = 0.0f32;
                for &(_, uv) in pts.iter() {
                    acc += s.tex.bilinear(uv).x;
                }
                black_box(acc)
            })
        });
        g.bench_function(format!("2d_trilinear/{order}"), |b| {
            b.iter(|| {
                let mut acc = 0.0f32;
                for &(_, uv) in pts.iter() {
                    acc += s.tex.trilinear(uv, lod).x;
                }
                black_box(acc)
            })
        });
        g.bench_function(format!("octex_point/{order}"), |b| {
            let mut a = s.packed.accessor();
            b.iter(|| {
                let mut acc = 0.0f32;
                for &(p, _) in pts.iter() {
                    acc += a.lookup(p, None, 0)[0];
                }
                black_box(acc)
            })
        });
        g.bench_function(format!("octex_filtered/{order}"), |b| {
            let mut a = s.packed.accessor();
            b.iter(|| {
                let mut acc = 0.0f32;
                for &(p, _) in pts.iter() {
                    acc += a.filtered(p, None, width, 0)[0];
                }
                black_box(acc)
            })
        });
        g.bench_function(format!("octex_filtered_no_accessor/{order}"), |b| {
            b.iter(|| {
                let mut acc = 0.0f32;
                for &(p, _) in pts.iter() {
                    acc += s.packed.filtered(p, None, width, 0)[0];
                }
                black_box(acc)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, lookups);
criterion_main!(benches);
