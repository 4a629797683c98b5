//! Each lookup kind (point, filtered; coherent, random) in nanoseconds, beside the 2D
//! texture's bilinear and trilinear lookups of the same points (the `lookup` benchmark's
//! scene: the section 7 square).

use std::hint::black_box;

use glam::{Vec2, Vec3};

use octex::sample::Footprints;

use crate::report::{Section, Table};
use crate::section7::Square;
use crate::timing::interleaved_min;
use crate::{Ctx, DemoError, Rng};

pub(crate) fn run(ctx: &Ctx<'_>, sq: &Square) -> Result<Section, DemoError> {
    // Lookups 3.4 texels apart (a non-integer MIP level), as a renderer's neighbouring pixels.
    let side = if ctx.quick { 150 } else { 300 };
    let n = sq.side as f32;
    let spacing = n / side as f32;
    let width = 1.0 / side as f32;
    let lod = (n / side as f32).log2();
    let mut coherent = Vec::with_capacity(side * side);
    for j in 0..side {
        for i in 0..side {
            let uv = Vec2::new((i as f32 + 0.37) / side as f32, (j as f32 + 0.61) / side as f32);
            coherent.push((Vec3::new(uv.x, uv.y, 0.0), uv));
        }
    }
    let mut random = coherent.clone();
    let mut rng = Rng::new(88172645463325252);
    for i in (1..random.len()).rev() {
        random.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
    }
    let (tex, packed) = (&sq.texture, &sq.packed);
    let mut rows = Vec::new();
    for (order, pts) in [("coherent", &coherent), ("random", &random)] {
        let per = |s: f64| s * 1e9 / pts.len() as f64;
        let flat: Vec<[f32; 3]> = pts.iter().map(|(p, _)| p.to_array()).collect();
        let mut out = vec![0.0f32; flat.len() * 3];
        let mut out2 = out.clone();
        let t = interleaved_min(
            ctx.rounds(15),
            &mut [
                &mut || {
                    let mut acc = 0.0f32;
                    for &(_, uv) in pts.iter() {
                        acc += tex.bilinear(uv).x;
                    }
                    black_box(acc);
                },
                &mut || {
                    let mut acc = 0.0f32;
                    for &(_, uv) in pts.iter() {
                        acc += tex.trilinear(uv, lod).x;
                    }
                    black_box(acc);
                },
                &mut || {
                    let mut a = packed.accessor();
                    let mut acc = 0.0f32;
                    for &(p, _) in pts.iter() {
                        acc += a.lookup(p, None, 0)[0];
                    }
                    black_box(acc);
                },
                &mut || {
                    let mut a = packed.accessor();
                    let mut acc = 0.0f32;
                    for &(p, _) in pts.iter() {
                        acc += a.filtered(p, None, width, 0)[0];
                    }
                    black_box(acc);
                },
                // The same points in one batch: descents side by side (lanes).
                &mut || {
                    packed.sample_into(0, &flat, None, Footprints::Uniform(0.0), &mut out).expect("checked points");
                    black_box(&out);
                },
                &mut || {
                    packed.sample_into(0, &flat, None, Footprints::Uniform(width), &mut out2).expect("checked points");
                    black_box(&out2);
                },
            ],
        );
        rows.push((format!("point, {order} (2D: bilinear)"), per(t[0]), per(t[2])));
        rows.push((format!("filtered, {order} (2D: trilinear)"), per(t[1]), per(t[3])));
        rows.push((format!("point, {order}, batched: sample_into (2D: bilinear)"), per(t[0]), per(t[4])));
        rows.push((format!("filtered, {order}, batched: sample_into (2D: trilinear)"), per(t[1]), per(t[5])));
    }
    // The same random points in one batch: one core's loop in input order beside the
    // batch on all cores in any order (sample_many).
    let flat: Vec<[f32; 3]> = random.iter().map(|(p, _)| p.to_array()).collect();
    let mut out = vec![0.0f32; flat.len() * 3];
    let mut out2 = out.clone();
    let mut out3 = out.clone();
    let t = interleaved_min(
        ctx.rounds(15),
        &mut [
            &mut || {
                packed.sample_into(0, &flat, None, Footprints::Uniform(0.0), &mut out).expect("checked points");
                black_box(&out);
            },
            &mut || {
                packed.par_sample_into(0, &flat, None, Footprints::Uniform(0.0), &mut out2).expect("checked points");
                black_box(&out2);
            },
            &mut || {
                packed.sample_many(0, &flat, None, Footprints::Uniform(0.0), &mut out3).expect("checked points");
                black_box(&out3);
            },
        ],
    );
    let per = |s: f64| s * 1e9 / flat.len() as f64;
    let mut s = Section::new("lookups", "Lookups: octex against a 2D texture, every kind");
    s.text.push(format!(
        "{} lookups of the {}x{} random-texel square, {spacing:.1} texels apart, in scan order (coherent) and \
         shuffled (random); octex lookups go through the path-caching accessor, one core, fastest of {} \
         interleaved rounds. A 2D lookup is an array access that only cache misses slow down in random \
         order; an octex lookup in random order also loses the accessor's cached path and starts again from \
         the top-level grid (depth {}), one cache line per level below it, each depending on the one \
         before. The batched rows look up the same points in one sample_into call on one core: 16 \
         lookups descend side by side, each lane with a cached path of its own, so that their cache \
         misses overlap as a 2D texture's do. The batched table looks up the random points in one call: \
         sample_many sorts them by Morton code first in trees of 8 MiB or more, and looks them up \
         as par_sample_into does in smaller ones, which stay in cache (this square's {} bytes).",
        side * side,
        sq.side,
        sq.side,
        ctx.rounds(15),
        packed.grid_depth().map_or("none".to_string(), |d| d.to_string()),
        packed.memory_bytes()
    ));
    let mut table = Table::new("Nanoseconds per lookup", &["", "2D texture", "octex", "octex / 2D"]);
    for (label, a, b) in rows {
        table.row(&label, &[a, b, b / a]);
    }
    s.tables.push(table);
    let mut b = Table::new(
        &format!(
            "Batched point lookups of the random points, {} cores",
            std::thread::available_parallelism().map_or(1, |n| n.get())
        ),
        &["", "ns per point", "speed-up over one core"],
    );
    for (label, k) in [
        ("one core, input order (sample_into)", 0),
        ("all cores, input order (par_sample_into)", 1),
        ("all cores, any order (sample_many)", 2),
    ] {
        b.row(label, &[per(t[k]), t[0] / t[k]]);
    }
    s.tables.push(b);
    Ok(s)
}
