//! Dilation: fills every texel outside the charts so that bilinear lookups at chart edges
//! and MIP levels (which average texels across chart borders) see values continuous with
//! the surface instead of background. [`dilate`] first grows the charts ring by ring for
//! `padding` texels (each new texel the mean of its known 8-neighbours: a local extension,
//! as bakers' "extend" margins do), then fills the rest by push-pull.
//!
//! Push-pull (Gortler et al. 1996, "The Lumigraph") fills from a pyramid of weighted
//! averages: smooth everywhere, but far from a chart its values are broad averages, which is
//! why the first rings are grown locally.
//!
//! *Push* builds coarser levels: each texel the weight-averaged value of its 2x2 children,
//! with weight `min(1, sum of child weights)`. *Pull* goes back down: a texel of weight `w`
//! becomes `w * own + (1 - w) * bilinear(coarser level)`. Texels inside the charts
//! (weight 1) keep their values exactly.

use rayon::prelude::*;

/// One pyramid level: values (`comps` per texel) and weights.
struct Level {
    width: usize,
    height: usize,
    values: Vec<f32>,
    weights: Vec<f32>,
}

/// Fills every texel of `values` (`comps` floats per texel, row-major, `comps <= 4`) whose
/// `known` flag is false: `rings` rings grown locally, then push-pull.
///
/// # Panics
/// When the slice lengths do not match `width * height` (a caller bug).
pub fn dilate(values: &mut [f32], known: &[bool], width: usize, height: usize, comps: usize, rings: u32) {
    let grown = extend(values, known, width, height, comps, rings);
    push_pull(values, &grown, width, height, comps);
}

/// Grows the known region by `rings` rings: each unknown texel next to known ones takes the
/// mean of its known 8-neighbours. Returns the grown mask.
///
/// # Panics
/// When the slice lengths do not match `width * height` (a caller bug).
pub fn extend(values: &mut [f32], known: &[bool], width: usize, height: usize, comps: usize, rings: u32) -> Vec<bool> {
    assert!(comps <= 4 && values.len() == width * height * comps && known.len() == width * height);
    let mut known = known.to_vec();
    let (w, h) = (width as isize, height as isize);
    let neighbours = move |i: usize| {
        let (x, y) = ((i % width) as isize, (i / width) as isize);
        (-1..=1isize)
            .flat_map(move |dy| (-1..=1isize).map(move |dx| (dx, dy)))
            .filter(|&(dx, dy)| dx != 0 || dy != 0)
            .map(move |(dx, dy)| (x + dx, y + dy))
            .filter(move |&(nx, ny)| nx >= 0 && ny >= 0 && nx < w && ny < h)
            .map(move |(nx, ny)| ny as usize * width + nx as usize)
    };
    let mut queued = vec![false; width * height];
    let mut frontier: Vec<usize> =
        (0..width * height).into_par_iter().filter(|&i| !known[i] && neighbours(i).any(|j| known[j])).collect();
    for &i in &frontier {
        queued[i] = true;
    }
    for _ in 0..rings {
        if frontier.is_empty() {
            break;
        }
        let vals: Vec<[f32; 4]> = frontier
            .par_iter()
            .map(|&i| {
                let mut acc = [0.0f32; 4];
                let mut n = 0.0f32;
                for j in neighbours(i).filter(|&j| known[j]) {
                    for c in 0..comps {
                        acc[c] += values[j * comps + c];
                    }
                    n += 1.0;
                }
                acc.map(|a| a / n.max(1.0))
            })
            .collect();
        for (&i, v) in frontier.iter().zip(&vals) {
            values[i * comps..i * comps + comps].copy_from_slice(&v[..comps]);
            known[i] = true;
        }
        let mut next = Vec::new();
        for &i in &frontier {
            for j in neighbours(i) {
                if !known[j] && !queued[j] {
                    queued[j] = true;
                    next.push(j);
                }
            }
        }
        frontier = next;
    }
    known
}

/// Fills the texels of `values` (`comps` floats per texel, row-major, `comps <= 4`) whose
/// `known` flag is false by push-pull. With no known texel at all, the image is left as it
/// is.
///
/// # Panics
/// When the slice lengths do not match `width * height` (a caller bug).
pub fn push_pull(values: &mut [f32], known: &[bool], width: usize, height: usize, comps: usize) {
    assert!(comps <= 4 && values.len() == width * height * comps && known.len() == width * height);
    if !known.iter().any(|&k| k) || known.iter().all(|&k| k) {
        return;
    }
    let level0_weights: Vec<f32> = known.iter().map(|&k| k as u8 as f32).collect();
    // Push: levels[k] has 1/2^(k+1) of the size.
    let mut levels: Vec<Level> = Vec::new();
    let (mut w, mut h) = (width, height);
    while w > 1 || h > 1 {
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        let (src_v, src_w): (&[f32], &[f32]) = match levels.last() {
            Some(l) => (&l.values, &l.weights),
            None => (&*values, &level0_weights),
        };
        let (cv, cwt) = match comps {
            1 => push_level::<1>(src_v, src_w, w, h),
            2 => push_level::<2>(src_v, src_w, w, h),
            3 => push_level::<3>(src_v, src_w, w, h),
            _ => push_level::<4>(src_v, src_w, w, h),
        };
        levels.push(Level { width: cw, height: ch, values: cv, weights: cwt });
        w = cw;
        h = ch;
    }
    // Pull: fill each level's incomplete texels from the (already complete) level above.
    for k in (0..levels.len()).rev() {
        let (fine, coarse) = levels.split_at_mut(k);
        let coarse = &coarse[0];
        match fine.last_mut() {
            Some(f) => fill_from(&mut f.values, &f.weights, f.width, coarse, comps),
            None => fill_from(values, &level0_weights, width, coarse, comps),
        }
    }
}

/// One push step: the next coarser level of a `w x h` level with `C` components (a
/// constant, so that the per-texel loops unroll; the sums run in the same order for every
/// `C`).
fn push_level<const C: usize>(src_v: &[f32], src_w: &[f32], w: usize, h: usize) -> (Vec<f32>, Vec<f32>) {
    let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
    let mut cv = vec![0.0f32; cw * ch * C];
    let mut cwt = vec![0.0f32; cw * ch];
    cv.par_chunks_mut(cw * C).zip(cwt.par_chunks_mut(cw)).enumerate().for_each(|(y, (row_v, row_w))| {
        let rows = (2 * y)..(2 * y + 2).min(h);
        for x in 0..cw {
            let mut acc = [0.0f32; C];
            let mut wsum = 0.0f32;
            for sy in rows.clone() {
                for sx in (2 * x)..(2 * x + 2).min(w) {
                    let i = sy * w + sx;
                    let wi = src_w[i];
                    if wi > 0.0 {
                        let v = &src_v[i * C..i * C + C];
                        for c in 0..C {
                            acc[c] += wi * v[c];
                        }
                        wsum += wi;
                    }
                }
            }
            if wsum > 0.0 {
                for c in 0..C {
                    row_v[x * C + c] = acc[c] / wsum;
                }
            }
            row_w[x] = wsum.min(1.0);
        }
    });
    (cv, cwt)
}

/// Sets every texel of weight < 1 to `w * own + (1 - w) * bilinear(coarse)`.
fn fill_from(values: &mut [f32], weights: &[f32], width: usize, coarse: &Level, comps: usize) {
    match comps {
        1 => fill_level::<1>(values, weights, width, coarse),
        2 => fill_level::<2>(values, weights, width, coarse),
        3 => fill_level::<3>(values, weights, width, coarse),
        _ => fill_level::<4>(values, weights, width, coarse),
    }
}

/// [`fill_from`] with `C` components (a constant, so that the loops unroll).
fn fill_level<const C: usize>(values: &mut [f32], weights: &[f32], width: usize, coarse: &Level) {
    let comps = C;
    let (cw, ch) = (coarse.width as isize, coarse.height as isize);
    values.par_chunks_mut(width * comps).enumerate().for_each(|(y, row)| {
        // Fine texel centre (x + 0.5) lies at coarse coordinate (x + 0.5) / 2 - 0.5.
        let fy = (y as f32 + 0.5) * 0.5 - 0.5;
        let y0 = fy.floor();
        let ty = fy - y0;
        let y0 = y0 as isize;
        let (ya, yb) = (y0.clamp(0, ch - 1) as usize, (y0 + 1).clamp(0, ch - 1) as usize);
        for x in 0..width {
            let wt = weights[y * width + x];
            if wt >= 1.0 {
                continue;
            }
            let fx = (x as f32 + 0.5) * 0.5 - 0.5;
            let x0 = fx.floor();
            let tx = fx - x0;
            let x0 = x0 as isize;
            let (xa, xb) = (x0.clamp(0, cw - 1) as usize, (x0 + 1).clamp(0, cw - 1) as usize);
            let at = |xx: usize, yy: usize, c: usize| coarse.values[(yy * coarse.width + xx) * comps + c];
            for c in 0..comps {
                let top = at(xa, ya, c) * (1.0 - tx) + at(xb, ya, c) * tx;
                let bottom = at(xa, yb, c) * (1.0 - tx) + at(xb, yb, c) * tx;
                let up = top * (1.0 - ty) + bottom * ty;
                let v = &mut row[x * comps + c];
                *v = wt * *v + (1.0 - wt) * up;
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_texels_stay_and_the_rest_is_filled_continuously() {
        // A 64x64 image: a disc of a linear ramp, unknown outside.
        let (w, h) = (64usize, 64usize);
        let mut v = vec![0.0f32; w * h];
        let mut known = vec![false; w * h];
        for y in 0..h {
            for x in 0..w {
                let (dx, dy) = (x as f32 - 30.0, y as f32 - 34.0);
                if dx * dx + dy * dy < 15.0 * 15.0 {
                    v[y * w + x] = 0.25 + 0.01 * x as f32;
                    known[y * w + x] = true;
                }
            }
        }
        let before = v.clone();
        push_pull(&mut v, &known, w, h, 1);
        for i in 0..w * h {
            if known[i] {
                assert_eq!(v[i], before[i]);
            } else {
                // Filled values lie within the range of the known ones (a convex combination).
                assert!((0.25 - 1e-4..=0.25 + 0.01 * 63.0 + 1e-4).contains(&v[i]), "{}", v[i]);
            }
        }
    }

    #[test]
    fn the_first_rings_extend_the_nearest_values() {
        // As above, with 4 rings grown locally first: within 4 texels of the disc every
        // filled value lies within the range of the known values at most 5 texels away.
        let (w, h) = (64usize, 64usize);
        let mut v = vec![0.0f32; w * h];
        let mut known = vec![false; w * h];
        let inside = |x: usize, y: usize| {
            let (dx, dy) = (x as f32 - 30.0, y as f32 - 34.0);
            dx * dx + dy * dy < 15.0 * 15.0
        };
        for y in 0..h {
            for x in 0..w {
                if inside(x, y) {
                    v[y * w + x] = 0.25 + 0.01 * x as f32;
                    known[y * w + x] = true;
                }
            }
        }
        dilate(&mut v, &known, w, h, 1, 4);
        let mut checked = 0;
        for y in 0..h {
            for x in 0..w {
                let (dx, dy) = (x as f32 - 30.0, y as f32 - 34.0);
                let r = (dx * dx + dy * dy).sqrt();
                if !(15.0..18.0).contains(&r) || inside(x, y) {
                    continue;
                }
                let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                for yy in y.saturating_sub(5)..(y + 6).min(h) {
                    for xx in x.saturating_sub(5)..(x + 6).min(w) {
                        if inside(xx, yy) {
                            lo = lo.min(v[yy * w + xx]);
                            hi = hi.max(v[yy * w + xx]);
                        }
                    }
                }
                let got = v[y * w + x];
                assert!(got >= lo - 1e-5 && got <= hi + 1e-5, "({x},{y}): {got} not in {lo}..{hi}");
                checked += 1;
            }
        }
        assert!(checked > 100);
    }

    #[test]
    fn odd_sizes_and_several_components() {
        let (w, h) = (37usize, 5usize);
        let mut v = vec![0.0f32; w * h * 3];
        let mut known = vec![false; w * h];
        known[2 * w + 3] = true;
        v[(2 * w + 3) * 3..(2 * w + 3) * 3 + 3].copy_from_slice(&[0.1, 0.2, 0.3]);
        push_pull(&mut v, &known, w, h, 3);
        for px in v.chunks(3) {
            assert!((px[0] - 0.1).abs() < 1e-5 && (px[1] - 0.2).abs() < 1e-5 && (px[2] - 0.3).abs() < 1e-5);
        }
    }
}
