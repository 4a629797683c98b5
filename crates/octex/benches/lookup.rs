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
use octex::sample::Footprints;
use octex::{mesh, Material, PackedOctex, Texture2D};

#[path = "../tests/support/splitmix.rs"]
mod splitmix;
#[path = "../tests/support/surface_points.rs"]
mod surface_points;
use splitmix::Rng;
use surface_points::SurfacePoints;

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
    /// The same tree without its top-level grid (lookups descend from the root).
    no_grid: PackedOctex,
    coherent: Vec<(Vec3, Vec2)>,
    random: Vec<(Vec3, Vec2)>,
}

fn scene() -> Scene {
    let tex = Texture2D::from_rgba8(N as u32, N as u32, noise(N * N * 4)).unwrap();
    let mut m = mesh::builtin("square").unwrap();
    m.materials = vec![Material { texture: Some(Arc::new(tex.clone())), ..Material::default() }];
    m.triangle_materials = vec![0; m.triangles.len()];
    // The resolution-matched bake the figures were measured on (about a leaf per texel).
    let t = bake(&m, &BakeOptions::matched_resolution()).unwrap();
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
    eprintln!(
        "top-level grid: depth {:?}, {} bytes ({:.2} per leaf)",
        packed.grid_depth(),
        packed.grid_bytes(),
        packed.grid_bytes() as f64 / packed.leaf_count() as f64
    );
    let no_grid = packed.clone().without_grid();
    Scene { tex, packed, no_grid, coherent, random }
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
        let flat: Vec<[f32; 3]> = pts.iter().map(|(p, _)| p.to_array()).collect();
        let mut out = vec![0.0f32; flat.len() * 3];
        let mut best = [f64::INFINITY; 9];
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
            // The same lookups in one batch on one core: the descents run side by side. Beside
            // the accessor's loops in the round (a busy machine's scheduler tends to preempt
            // what follows the long smooth loop).
            s.packed.sample_into(0, &flat, None, Footprints::Uniform(0.0), &mut out).unwrap();
            let t5 = Instant::now();
            s.packed.sample_into(0, &flat, None, Footprints::Uniform(width), &mut out).unwrap();
            let t6 = Instant::now();
            let mut a = s.no_grid.accessor();
            for &(p, _) in pts.iter() {
                acc += a.lookup(p, None, 0)[0];
            }
            let t7 = Instant::now();
            let mut a = s.no_grid.accessor();
            for &(p, _) in pts.iter() {
                acc += a.filtered(p, None, width, 0)[0];
            }
            let t8 = Instant::now();
            let mut a = s.packed.accessor();
            for &(p, _) in pts.iter() {
                acc += a.smooth(p, None, width, 0)[0];
            }
            let t9 = Instant::now();
            black_box(acc);
            black_box(&out);
            let times = [t1 - t0, t2 - t1, t3 - t2, t4 - t3, t7 - t6, t8 - t7, t9 - t8, t5 - t4, t6 - t5];
            for (k, d) in times.into_iter().enumerate() {
                best[k] = best[k].min(d.as_secs_f64() * 1e9 / pts.len() as f64);
            }
        }
        eprintln!(
            "{order}: 2d bilinear {:.1} ns, 2d trilinear {:.1} ns, octex point {:.1} ns, octex filtered {:.1} ns; \
             filtered/trilinear = {:.2}, point/bilinear = {:.2}; without the grid: point {:.1} ns ({:.2}x \
             bilinear), filtered {:.1} ns ({:.2}x trilinear); smooth {:.1} ns ({:.2}x trilinear, {:.2}x box filtered); \
             batched on one core (sample_into): point {:.1} ns ({:.2}x bilinear, {:.2}x the accessor's loop), \
             filtered {:.1} ns ({:.2}x trilinear, {:.2}x the accessor's loop)",
            best[0],
            best[1],
            best[2],
            best[3],
            best[3] / best[1],
            best[2] / best[0],
            best[4],
            best[4] / best[0],
            best[5],
            best[5] / best[1],
            best[6],
            best[6] / best[1],
            best[6] / best[3],
            best[7],
            best[7] / best[0],
            best[7] / best[2],
            best[8],
            best[8] / best[1],
            best[8] / best[3]
        );
    }
}

/// The batched lookups beside one core's loop over the same points ([`PackedOctex::sample_into`],
/// one accessor, input order), interleaved; prints the best of `rounds` in ns per point.
fn batched(s: &Scene, rounds: usize) {
    use std::time::Instant;
    for (order, pts) in [("random", &s.random), ("coherent", &s.coherent)] {
        let pts: Vec<[f32; 3]> = pts.iter().map(|(p, _)| p.to_array()).collect();
        let mut out = vec![0.0f32; pts.len() * 3];
        let mut best = [f64::INFINITY; 3];
        for _ in 0..rounds {
            let t0 = Instant::now();
            s.packed.sample_into(0, &pts, None, Footprints::Uniform(0.0), &mut out).unwrap();
            let t1 = Instant::now();
            s.packed.par_sample_into(0, &pts, None, Footprints::Uniform(0.0), &mut out).unwrap();
            let t2 = Instant::now();
            s.packed.sample_many(0, &pts, None, Footprints::Uniform(0.0), &mut out).unwrap();
            let t3 = Instant::now();
            black_box(&out);
            for (k, d) in [t1 - t0, t2 - t1, t3 - t2].into_iter().enumerate() {
                best[k] = best[k].min(d.as_secs_f64() * 1e9 / pts.len() as f64);
            }
        }
        eprintln!(
            "batched point lookups, {order}, {} threads: one-core loop {:.1} ns, par_sample_into {:.1} ns, \
             sample_many {:.1} ns; throughput sample_many/one-core = {:.2}x, par_sample_into/one-core = {:.2}x",
            rayon::current_num_threads(),
            best[0],
            best[1],
            best[2],
            best[0] / best[2],
            best[0] / best[1]
        );
    }
}

/// Shuffled point lookups on a painted tree of `OCTEX_LOOKUP_PAINTED` nodes (the bunny, grown
/// by benches/scale.rs's random strokes, seed 1) beside 2D bilinear lookups at random texels,
/// interleaved; best of `rounds`. The growth takes minutes, so it runs only when asked.
fn painted(s: &Scene, rounds: usize) {
    use octex::paint::{apply_stroke_with, Brush, BrushColor, Camera, ProjectedSurface, Scratch, Settings, Stroke};
    use octex::{ChannelDesc, Octex, Surface};
    use std::time::Instant;
    let Some(target) = std::env::var("OCTEX_LOOKUP_PAINTED").ok().and_then(|v| v.parse::<usize>().ok()) else {
        return;
    };
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/models/bunny.off");
    let surface = Surface::new(&mesh::load(std::path::Path::new(path)).unwrap());
    let mut tex = Octex::new(&surface, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    let (mut rng, mut scratch, settings) = (Rng(1), Scratch::default(), Settings::default());
    let extent = surface.bounds().extent().max_element();
    let t0 = Instant::now();
    while tex.node_count() < target {
        let t = (rng.next() % surface.len() as u64) as u32;
        let [a, b, c] = *surface.triangle(t);
        let z = rng.range(-1.0, 1.0);
        let phi = rng.range(0.0, std::f32::consts::TAU);
        let r = (1.0 - z * z).max(0.0).sqrt();
        let dir = Vec3::new(r * phi.cos(), r * phi.sin(), z);
        let zoom = 2f32.powf(rng.range(0.0, 4.0));
        let cam = Camera::framing((a + b + c) / 3.0, extent * 0.5 / zoom, dir, 1280, 720);
        let proj = ProjectedSurface::new(&surface, &cam);
        for _ in 0..8 {
            let brush = Brush {
                color: BrushColor::Rgb([rng.f(), rng.f(), rng.f()]),
                radius: 2f32.powf(rng.range(1.5, 5.5)),
                hardness: rng.range(0.3, 1.0),
                opacity: rng.range(0.3, 1.0),
                ..Brush::default()
            };
            let mut pts = Vec::new();
            let (mut x, mut y) = (rng.range(320.0, 960.0), rng.range(180.0, 540.0));
            for _ in 0..1 + rng.next() % 5 {
                pts.push([x, y]);
                x = (x + rng.range(-150.0, 150.0)).clamp(0.0, 1279.0);
                y = (y + rng.range(-150.0, 150.0)).clamp(0.0, 719.0);
            }
            apply_stroke_with(&mut tex, &surface, &proj, &Stroke::new(brush, &pts), &settings, &mut scratch).unwrap();
            if tex.node_count() >= target {
                break;
            }
        }
    }
    let grow_secs = t0.elapsed().as_secs_f64();
    let packed = tex.pack();
    drop(tex);
    let no_grid = packed.clone().without_grid();
    // Random surface points (area-weighted triangles, uniform barycentrics), shuffled by
    // construction; the 2D side looks up as many random texels.
    let draw = SurfacePoints::new(&surface);
    let pts: Vec<(Vec3, Vec2)> = (0..SIDE * SIDE).map(|_| (draw.draw(&mut rng), Vec2::new(rng.f(), rng.f()))).collect();
    let flat: Vec<[f32; 3]> = pts.iter().map(|(p, _)| p.to_array()).collect();
    let mut out = vec![0.0f32; flat.len() * 3];
    let mut best = [f64::INFINITY; 4];
    for _ in 0..rounds {
        let t0 = Instant::now();
        let mut acc = 0.0f32;
        for &(_, uv) in &pts {
            acc += s.tex.bilinear(uv).x;
        }
        let t1 = Instant::now();
        let mut a = packed.accessor();
        for &(p, _) in &pts {
            acc += a.lookup(p, None, 0)[0];
        }
        let t2 = Instant::now();
        packed.sample_into(0, &flat, None, Footprints::Uniform(0.0), &mut out).unwrap();
        let t3 = Instant::now();
        let mut a = no_grid.accessor();
        for &(p, _) in &pts {
            acc += a.lookup(p, None, 0)[0];
        }
        let t4 = Instant::now();
        black_box(acc);
        black_box(&out);
        for (k, d) in [t1 - t0, t2 - t1, t4 - t3, t3 - t2].into_iter().enumerate() {
            best[k] = best[k].min(d.as_secs_f64() * 1e9 / pts.len() as f64);
        }
    }
    eprintln!(
        "painted bunny, {} nodes ({} leaves, depth {}, grown in {:.0} s), grid depth {:?} ({} bytes): random \
         2d bilinear {:.1} ns, octex point {:.1} ns ({:.2}x), without the grid {:.1} ns ({:.2}x), batched on one \
         core (sample_into) {:.1} ns ({:.2}x)",
        packed.node_count(),
        packed.leaf_count(),
        packed.max_depth(),
        grow_secs,
        packed.grid_depth(),
        packed.grid_bytes(),
        best[0],
        best[1],
        best[1] / best[0],
        best[2],
        best[2] / best[0],
        best[3],
        best[3] / best[0]
    );
}

/// The criterion benchmarks.
fn lookups(c: &mut Criterion) {
    let s = scene();
    // More rounds on a busy machine (OCTEX_LOOKUP_ROUNDS): the best of more rounds is more
    // likely one the other processes left alone.
    let rounds = std::env::var("OCTEX_LOOKUP_ROUNDS").ok().and_then(|v| v.parse().ok()).unwrap_or(15);
    interleaved(&s, rounds);
    batched(&s, rounds);
    painted(&s, rounds);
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
        g.bench_function(format!("octex_smooth/{order}"), |b| {
            let mut a = s.packed.accessor();
            b.iter(|| {
                let mut acc = 0.0f32;
                for &(p, _) in pts.iter() {
                    acc += a.smooth(p, None, width, 0)[0];
                }
                black_box(acc)
            })
        });
        g.bench_function(format!("octex_point_no_grid/{order}"), |b| {
            let mut a = s.no_grid.accessor();
            b.iter(|| {
                let mut acc = 0.0f32;
                for &(p, _) in pts.iter() {
                    acc += a.lookup(p, None, 0)[0];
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
        let flat: Vec<[f32; 3]> = pts.iter().map(|(p, _)| p.to_array()).collect();
        let mut out = vec![0.0f32; flat.len() * 3];
        g.bench_function(format!("sample_into_one_core/{order}"), |b| {
            b.iter(|| s.packed.sample_into(0, &flat, None, Footprints::Uniform(0.0), &mut out).unwrap())
        });
        g.bench_function(format!("sample_many/{order}"), |b| {
            b.iter(|| s.packed.sample_many(0, &flat, None, Footprints::Uniform(0.0), &mut out).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, lookups);
criterion_main!(benches);
