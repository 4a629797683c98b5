//! Each lookup kind (point, filtered; coherent, random) in nanoseconds, beside the 2D
//! texture's bilinear and trilinear lookups of the same points (the `lookup` benchmark's
//! scene: the section 7 square).

use std::hint::black_box;

use glam::{Vec2, Vec3};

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
            ],
        );
        rows.push((format!("point, {order} (2D: bilinear)"), per(t[0]), per(t[2])));
        rows.push((format!("filtered, {order} (2D: trilinear)"), per(t[1]), per(t[3])));
    }
    let mut s = Section::new("lookups", "Lookups: octex against a 2D texture, every kind");
    s.text.push(format!(
        "{} lookups of the {}x{} random-texel square, {spacing:.1} texels apart, in scan order (coherent) and \
         shuffled (random); octex lookups go through the path-caching accessor, one core, fastest of {} \
         interleaved rounds. A 2D lookup is an array access that only cache misses slow down in random \
         order; an octex lookup in random order also loses the accessor's cached path and descends the tree \
         from the top (issue 16 is about closing this gap).",
        side * side,
        sq.side,
        sq.side,
        ctx.rounds(15)
    ));
    let mut t = Table::new("Nanoseconds per lookup", &["", "2D texture", "octex", "octex / 2D"]);
    for (label, a, b) in rows {
        t.row(&label, &[a, b, b / a]);
    }
    s.tables.push(t);
    Ok(s)
}
