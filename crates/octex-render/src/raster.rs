//! The tiled, multi-threaded rasterizer.
//!
//! 1. Setup (parallel over triangles): vertices to clip space, clipping against the near
//!    plane and a guard band, snapping to 8-bit sub-pixel fixed point, edge functions.
//! 2. Binning: each screen triangle is listed in the tiles its bounds touch.
//! 3. Per tile (rayon): visibility first (a per-sample depth test on interpolated 1/w, the
//!    top-left fill rule evaluated exactly on integers, so shared edges neither crack nor
//!    double), then shading of the visible sample only: perspective-correct barycentrics,
//!    reference position and normal, posed normal, UVs, and the screen-space derivatives of
//!    the reference position and UVs, evaluated analytically from the triangle's plane
//!    equations at the neighbouring pixel positions.
//! 4. Samples are stratified (a jittered `kx` x `ky` grid per pixel) and box-filtered.

use std::time::Instant;

use glam::{Vec2, Vec3, Vec4};
use octex::{Error, Result};
use rayon::prelude::*;
use serde::Serialize;

use crate::camera::Camera;
use crate::image::Frame;
use crate::scene::RenderMesh;
use crate::shade::{Lighting, ShadeInputs, SurfaceSample, Texturing};

/// Sub-pixel precision of the fixed-point raster, in bits.
const SUBPIXEL_BITS: u32 = 8;
const SUBPIXEL: f32 = (1 << SUBPIXEL_BITS) as f32;
/// Guard band, in multiples of the half image: triangles are clipped to `|x|, |y| <= G w`
/// in clip space, which keeps snapped coordinates well inside `i32` for any accepted size.
const GUARD: f32 = 4.0;
/// Tile edge in pixels: big enough to amortize binning, small enough for load balance.
const TILE: u32 = 32;
/// One shading evaluation in this many is timed with `Instant` for `seconds_in_lookups`:
/// a clock pair costs about as much as a lookup (51 ns measured on the 2-core CI machine),
/// so timing every one would double what it measures. Larger strides cost less and sample
/// fewer lookups; 16 keeps the clock at about 1/16 of a lookup's cost.
pub const TIMING_STRIDE: u32 = 16;
/// Empty clock pairs timed to estimate what a pair adds to the region it measures.
const CLOCK_CALIBRATION_PAIRS: u32 = 2000;
/// The most samples per pixel.
pub const MAX_SPP: u32 = 256;

/// Settings of one render.
#[derive(Debug, Clone, Copy)]
pub struct RenderOptions {
    /// Samples per pixel (stratified), 1..=[`MAX_SPP`].
    pub spp: u32,
    /// Background colour, linear (used where samples miss the model).
    pub background: Vec3,
    /// Model-space height of a bump value of 1.
    pub bump_scale: f32,
    /// Jitter samples inside their strata (off: stratum centres).
    pub jitter: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions { spp: 4, background: Vec3::splat(0.045), bump_scale: 0.0, jitter: true }
    }
}

/// What a render did and how long it took.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct RenderStats {
    /// Wall-clock seconds for the whole render (setup, raster, shading).
    pub seconds: f64,
    /// Samples shaded (visible samples; misses cost no shading).
    pub samples: u64,
    /// Texture lookups made by shading (bump differences included).
    pub texture_lookups: u64,
    /// Estimated seconds (summed over threads) spent in texture evaluation: one evaluation
    /// in [`TIMING_STRIDE`] is timed with a clock pair, the clock's own cost
    /// ([`RenderStats::clock_pair_ns`] per pair) is taken off, and the total is scaled by
    /// the stride. The untimed evaluations carry no clock.
    pub seconds_in_lookups: f64,
    /// Seconds of thread time in shading, all of it (lookups included), same estimate base
    /// (the clock pairs of the timed evaluations taken off).
    pub seconds_shading: f64,
    /// Evaluations timed for [`RenderStats::seconds_in_lookups`]: one in this many.
    pub timing_stride: u32,
    /// The mean cost of one clock pair (`Instant::now` then `elapsed`), nanoseconds,
    /// measured at the start of the render and taken off each timed region.
    pub clock_pair_ns: f64,
    /// Triangles after clipping that reached the raster.
    pub triangles: u64,
    /// Worker threads.
    pub threads: usize,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Samples per pixel.
    pub spp: u32,
}

/// A triangle in screen space, ready for the raster.
#[derive(Debug, Clone, Copy)]
struct ScreenTri {
    x: [i32; 3],
    y: [i32; 3],
    inv_w: [f32; 3],
    /// Barycentrics of the three (possibly clipped) vertices in the original triangle.
    bary: [Vec3; 3],
    /// Bias per edge (0: owned by the top-left rule, -1: not owned).
    bias: [i64; 3],
    inv_area: f32,
    /// d(l1)/dx, d(l1)/dy, d(l2)/dx, d(l2)/dy, per pixel.
    dl: [f32; 4],
    min: [u32; 2],
    max: [u32; 2],
    tri: u32,
    backfacing: bool,
}

#[inline]
fn edge(ax: i64, ay: i64, bx: i64, by: i64, px: i64, py: i64) -> i64 {
    (bx - ax) * (py - ay) - (by - ay) * (px - ax)
}

/// Clips a polygon (clip-space positions with barycentrics) against `dot(plane, p) >= 0`.
fn clip_poly(poly: &[(Vec4, Vec3)], plane: Vec4, out: &mut Vec<(Vec4, Vec3)>) {
    out.clear();
    for i in 0..poly.len() {
        let (a, ba) = poly[i];
        let (b, bb) = poly[(i + 1) % poly.len()];
        let da = plane.dot(a);
        let db = plane.dot(b);
        if da >= 0.0 {
            out.push((a, ba));
        }
        if (da >= 0.0) != (db >= 0.0) {
            let t = da / (da - db);
            out.push((a + (b - a) * t, ba + (bb - ba) * t));
        }
    }
}

fn setup_triangle(t: usize, clip: &[Vec4], mesh: &RenderMesh, eye: Vec3, w: u32, h: u32, out: &mut Vec<ScreenTri>) {
    let idx = mesh.triangles[t];
    let c = idx.map(|i| clip[i as usize]);
    let planes = [
        // The reversed infinite projection has z_clip = near: in front of the near plane
        // means w >= z.
        Vec4::new(0.0, 0.0, -1.0, 1.0),
        Vec4::new(-1.0, 0.0, 0.0, GUARD),
        Vec4::new(1.0, 0.0, 0.0, GUARD),
        Vec4::new(0.0, -1.0, 0.0, GUARD),
        Vec4::new(0.0, 1.0, 0.0, GUARD),
    ];
    // Trivial rejects: all three outside one plane, or outside the view (not just the band).
    let view = [
        Vec4::new(-1.0, 0.0, 0.0, 1.0),
        Vec4::new(1.0, 0.0, 0.0, 1.0),
        Vec4::new(0.0, -1.0, 0.0, 1.0),
        Vec4::new(0.0, 1.0, 0.0, 1.0),
    ];
    if view.iter().chain(planes[..1].iter()).any(|p| c.iter().all(|v| p.dot(*v) < 0.0)) {
        return;
    }
    let p = idx.map(|i| mesh.positions[i as usize]);
    let backfacing = (p[1] - p[0]).cross(p[2] - p[0]).dot(eye - p[0]) < 0.0;
    let inside = c.iter().all(|v| planes.iter().all(|p| p.dot(*v) >= 0.0));
    let mut poly: Vec<(Vec4, Vec3)> = vec![(c[0], Vec3::X), (c[1], Vec3::Y), (c[2], Vec3::Z)];
    if !inside {
        let mut tmp = Vec::with_capacity(8);
        for pl in planes {
            clip_poly(&poly, pl, &mut tmp);
            std::mem::swap(&mut poly, &mut tmp);
            if poly.len() < 3 {
                return;
            }
        }
    }
    let (wf, hf) = (w as f32, h as f32);
    let snapped: Vec<(i32, i32, f32, Vec3)> = poly
        .iter()
        .map(|&(v, b)| {
            let iw = 1.0 / v.w;
            let sx = (v.x * iw * 0.5 + 0.5) * wf;
            let sy = (0.5 - v.y * iw * 0.5) * hf;
            ((sx * SUBPIXEL).round() as i32, (sy * SUBPIXEL).round() as i32, iw, b)
        })
        .collect();
    for k in 1..snapped.len() - 1 {
        let mut v = [snapped[0], snapped[k], snapped[k + 1]];
        let mut area = edge(v[0].0 as i64, v[0].1 as i64, v[1].0 as i64, v[1].1 as i64, v[2].0 as i64, v[2].1 as i64);
        if area == 0 {
            continue;
        }
        if area < 0 {
            v.swap(1, 2);
            area = -area;
        }
        let x = [v[0].0, v[1].0, v[2].0];
        let y = [v[0].1, v[1].1, v[2].1];
        let minx = (*x.iter().min().unwrap_or(&0)).max(0) as u32 >> SUBPIXEL_BITS;
        let miny = (*y.iter().min().unwrap_or(&0)).max(0) as u32 >> SUBPIXEL_BITS;
        let maxx = ((*x.iter().max().unwrap_or(&0)).max(0) as u32 >> SUBPIXEL_BITS).min(w - 1);
        let maxy = ((*y.iter().max().unwrap_or(&0)).max(0) as u32 >> SUBPIXEL_BITS).min(h - 1);
        if minx > maxx || miny > maxy || minx >= w || miny >= h {
            continue;
        }
        // Edge k is opposite vertex k: (1,2), (2,0), (0,1).
        let mut bias = [0i64; 3];
        for e in 0..3 {
            let (a, b) = ((e + 1) % 3, (e + 2) % 3);
            let (dx, dy) = (x[b] - x[a], y[b] - y[a]);
            let owned = dy < 0 || (dy == 0 && dx > 0);
            bias[e] = if owned { 0 } else { -1 };
        }
        let inv_area = 1.0 / area as f32;
        // l1 = E20 / A, l2 = E01 / A; dE/dpx for E_ab is -(by - ay), dE/dpy is (bx - ax).
        let s = SUBPIXEL * inv_area;
        let dl = [
            -((y[0] - y[2]) as f32) * s,
            ((x[0] - x[2]) as f32) * s,
            -((y[1] - y[0]) as f32) * s,
            ((x[1] - x[0]) as f32) * s,
        ];
        out.push(ScreenTri {
            x,
            y,
            inv_w: [v[0].2, v[1].2, v[2].2],
            bary: [v[0].3, v[1].3, v[2].3],
            bias,
            inv_area,
            dl,
            min: [minx, miny],
            max: [maxx, maxy],
            tri: t as u32,
            backfacing,
        });
    }
}

/// A small integer hash (splitmix64 finalizer) for sample jitter.
#[inline]
fn hash(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The stratification grid for `spp` samples: `kx * ky == spp`, as square as possible.
fn strata(spp: u32) -> (u32, u32) {
    let mut kx = (spp as f32).sqrt().floor() as u32;
    while kx > 1 && spp % kx != 0 {
        kx -= 1;
    }
    (spp / kx.max(1), kx.max(1))
}

/// Sample `s` of pixel `(px, py)`, in fixed point.
#[inline]
fn sample_pos(px: u32, py: u32, s: u32, k: (u32, u32), jitter: bool) -> (i64, i64) {
    let (kx, ky) = k;
    let (sx, sy) = (s % kx, s / kx);
    let (jx, jy) = if jitter {
        let r = hash(((py as u64) << 32 | px as u64) ^ ((s as u64) << 58) ^ 0x5eed);
        ((r & 0xffff) as f32 / 65536.0, ((r >> 16) & 0xffff) as f32 / 65536.0)
    } else {
        (0.5, 0.5)
    };
    let ox = ((sx as f32 + jx) / kx as f32 * SUBPIXEL) as i64;
    let oy = ((sy as f32 + jy) / ky as f32 * SUBPIXEL) as i64;
    (((px as i64) << SUBPIXEL_BITS) + ox, ((py as i64) << SUBPIXEL_BITS) + oy)
}

impl ScreenTri {
    /// Perspective-correct barycentrics in the original triangle from screen-linear
    /// `l1, l2`; `None` past the horizon of the triangle's plane.
    #[inline]
    fn bary(&self, l1: f32, l2: f32) -> Option<Vec3> {
        let l0 = 1.0 - l1 - l2;
        let (a, b, c) = (l0 * self.inv_w[0], l1 * self.inv_w[1], l2 * self.inv_w[2]);
        let s = a + b + c;
        if s <= 0.0 || !s.is_finite() {
            return None;
        }
        Some((self.bary[0] * a + self.bary[1] * b + self.bary[2] * c) / s)
    }
}

/// Per-sample visibility record.
#[derive(Clone, Copy)]
struct Hit {
    inv_w: f32,
    tri: u32,
    l1: f32,
    l2: f32,
}

const NO_HIT: Hit = Hit { inv_w: 0.0, tri: u32::MAX, l1: 0.0, l2: 0.0 };

/// Renders `mesh` seen by `camera`, textured by `texturing`.
///
/// # Errors
/// [`Error::InvalidParameter`] for an invalid camera or sample count.
pub fn render(
    mesh: &RenderMesh,
    camera: &Camera,
    texturing: &dyn Texturing,
    opts: &RenderOptions,
) -> Result<(Frame, RenderStats)> {
    camera.validate()?;
    if opts.spp == 0 || opts.spp > MAX_SPP {
        return Err(Error::InvalidParameter(format!("spp {} must be in 1..={MAX_SPP}", opts.spp)));
    }
    let t0 = Instant::now();
    let clock_pair = clock_pair_seconds();
    let (w, h) = (camera.width, camera.height);
    let vp = camera.proj() * camera.view();
    let clip: Vec<Vec4> = mesh.positions.par_iter().map(|p| vp * p.extend(1.0)).collect();
    let eye = camera.eye;
    let tris: Vec<ScreenTri> = (0..mesh.triangles.len())
        .into_par_iter()
        .fold(Vec::new, |mut acc, t| {
            setup_triangle(t, &clip, mesh, eye, w, h, &mut acc);
            acc
        })
        .reduce(Vec::new, |mut a, mut b| {
            if a.len() < b.len() {
                std::mem::swap(&mut a, &mut b);
            }
            a.extend(b);
            a
        });
    // Keep the draw order deterministic (fold splits vary with the thread count).
    let mut tris = tris;
    tris.par_sort_unstable_by_key(|s| s.tri);
    let (tw, th) = (w.div_ceil(TILE), h.div_ceil(TILE));
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); (tw * th) as usize];
    for (i, s) in tris.iter().enumerate() {
        for ty in s.min[1] / TILE..=s.max[1] / TILE {
            for tx in s.min[0] / TILE..=s.max[0] / TILE {
                bins[(ty * tw + tx) as usize].push(i as u32);
            }
        }
    }
    let (right, up, back) = crate::camera::basis(camera);
    let light = Lighting::for_camera(right, up, back);
    let spp = opts.spp;
    let k = strata(spp);
    let width_scale = 1.0 / (spp as f32).sqrt();

    struct TileOut {
        color: Vec<Vec3>,
        coverage: Vec<f32>,
        samples: u64,
        lookups: u64,
        lookup_secs: f64,
        shade_secs: f64,
    }

    let tiles: Vec<TileOut> = (0..tw * th)
        .into_par_iter()
        .map_init(
            || (texturing.cursor(), Vec::new()),
            |(cursor, hits): &mut (Box<dyn crate::shade::TextureCursor + '_>, Vec<Hit>), ti| {
                let (tx, ty) = (ti % tw, ti / tw);
                let (x0, y0) = (tx * TILE, ty * TILE);
                let (x1, y1) = ((x0 + TILE).min(w), (y0 + TILE).min(h));
                let (bw, bh) = (x1 - x0, y1 - y0);
                if bins[ti as usize].is_empty() {
                    return TileOut {
                        color: Vec::new(),
                        coverage: Vec::new(),
                        samples: 0,
                        lookups: 0,
                        lookup_secs: 0.0,
                        shade_secs: 0.0,
                    };
                }
                hits.clear();
                hits.resize((bw * bh * spp) as usize, NO_HIT);
                for &si in &bins[ti as usize] {
                    let st = &tris[si as usize];
                    let (ax, ay) = (st.x[0] as i64, st.y[0] as i64);
                    let (bx, by) = (st.x[1] as i64, st.y[1] as i64);
                    let (cx, cy) = (st.x[2] as i64, st.y[2] as i64);
                    for py in st.min[1].max(y0)..=st.max[1].min(y1 - 1) {
                        for px in st.min[0].max(x0)..=st.max[0].min(x1 - 1) {
                            let base = (((py - y0) * bw + (px - x0)) * spp) as usize;
                            for s in 0..spp {
                                let (sx, sy) = sample_pos(px, py, s, k, opts.jitter);
                                let e0 = edge(bx, by, cx, cy, sx, sy);
                                let e1 = edge(cx, cy, ax, ay, sx, sy);
                                let e2 = edge(ax, ay, bx, by, sx, sy);
                                if (e0 + st.bias[0]) | (e1 + st.bias[1]) | (e2 + st.bias[2]) < 0 {
                                    continue;
                                }
                                let l1 = e1 as f32 * st.inv_area;
                                let l2 = e2 as f32 * st.inv_area;
                                let l0 = 1.0 - l1 - l2;
                                let iw = l0 * st.inv_w[0] + l1 * st.inv_w[1] + l2 * st.inv_w[2];
                                let slot = &mut hits[base + s as usize];
                                if iw > slot.inv_w {
                                    *slot = Hit { inv_w: iw, tri: si, l1, l2 };
                                }
                            }
                        }
                    }
                }
                // Shading.
                let mut color = vec![Vec3::ZERO; (bw * bh) as usize];
                let mut coverage = vec![0.0f32; (bw * bh) as usize];
                let (mut samples, mut lookups) = (0u64, 0u64);
                let (mut lookup_secs, mut shade_secs) = (0.0f64, 0.0f64);
                let mut counter = 0u32;
                for p in 0..(bw * bh) as usize {
                    let mut sum = Vec3::ZERO;
                    let mut covered = 0u32;
                    for s in 0..spp as usize {
                        let hit = hits[p * spp as usize + s];
                        if hit.tri == u32::MAX {
                            continue;
                        }
                        let st = &tris[hit.tri as usize];
                        let Some(b) = st.bary(hit.l1, hit.l2) else {
                            continue;
                        };
                        counter = counter.wrapping_add(1);
                        let timed = counter % TIMING_STRIDE == 0;
                        let ts = if timed { Some(Instant::now()) } else { None };
                        let t = st.tri as usize;
                        let [i0, i1, i2] = mesh.triangles[t].map(|i| i as usize);
                        let interp3 = |a: &[Vec3], b: Vec3| a[i0] * b.x + a[i1] * b.y + a[i2] * b.z;
                        let bx = st.bary(hit.l1 + st.dl[0], hit.l2 + st.dl[2]).unwrap_or(b);
                        let by = st.bary(hit.l1 + st.dl[1], hit.l2 + st.dl[3]).unwrap_or(b);
                        let r = &mesh.ref_positions;
                        let reference = interp3(r, b);
                        let dp_dx = interp3(r, bx) - reference;
                        let dp_dy = interp3(r, by) - reference;
                        let (uv, duv_dx, duv_dy) = match &mesh.uvs {
                            Some(u) => {
                                let f = |b: Vec3| u[i0] * b.x + u[i1] * b.y + u[i2] * b.z;
                                let uv = f(b);
                                (uv, (f(bx) - uv) * width_scale, (f(by) - uv) * width_scale)
                            }
                            None => (Vec2::ZERO, Vec2::ZERO, Vec2::ZERO),
                        };
                        let sample = SurfaceSample {
                            reference,
                            reference_normal: interp3(&mesh.ref_normals, b).normalize_or_zero(),
                            width: dp_dx.length().max(dp_dy.length()) * width_scale,
                            dp_dx,
                            dp_dy,
                            uv,
                            duv_dx,
                            duv_dy,
                            ref_edges: [r[i1] - r[i0], r[i2] - r[i0]],
                            material: mesh.material_of(t),
                            triangle: t as u32,
                        };
                        let mut inp = ShadeInputs::default();
                        let tl = if timed { Some(Instant::now()) } else { None };
                        lookups += cursor.evaluate(&sample, &mut inp) as u64;
                        if let Some(tl) = tl {
                            lookup_secs += tl.elapsed().as_secs_f64();
                        }
                        let pp = &mesh.positions;
                        let pos = interp3(pp, b);
                        let mut n = interp3(&mesh.normals, b).normalize_or_zero();
                        if inp.bump_du != 0.0 || inp.bump_dv != 0.0 {
                            let (q1, q2) = (pp[i1] - pp[i0], pp[i2] - pp[i0]);
                            let (g11, g12, g22) = (q1.dot(q1), q1.dot(q2), q2.dot(q2));
                            let det = g11 * g22 - g12 * g12;
                            if det > 0.0 {
                                let (g1, g2) = (inp.bump_du * opts.bump_scale, inp.bump_dv * opts.bump_scale);
                                let a = (g22 * g1 - g12 * g2) / det;
                                let c = (g11 * g2 - g12 * g1) / det;
                                n = (n - (q1 * a + q2 * c)).normalize_or_zero();
                            }
                        }
                        if st.backfacing {
                            n = -n;
                        }
                        let v = (eye - pos).normalize_or_zero();
                        sum += light.shade(&inp, n, v);
                        covered += 1;
                        samples += 1;
                        if let Some(ts) = ts {
                            shade_secs += ts.elapsed().as_secs_f64();
                        }
                    }
                    color[p] = sum / spp as f32;
                    coverage[p] = covered as f32 / spp as f32;
                }
                // Each timed lookup region holds one clock pair's cost; each timed shading
                // region holds its own pair's and the lookup pair's inside it (two reads).
                let timed = f64::from(counter / TIMING_STRIDE);
                let lookup_secs = (lookup_secs - timed * clock_pair).max(0.0);
                let shade_secs = (shade_secs - timed * 3.0 * clock_pair).max(lookup_secs);
                let scale = TIMING_STRIDE as f64;
                TileOut {
                    color,
                    coverage,
                    samples,
                    lookups,
                    lookup_secs: lookup_secs * scale,
                    shade_secs: shade_secs * scale,
                }
            },
        )
        .collect();
    let mut frame = Frame::new(w, h);
    let mut stats = RenderStats {
        triangles: tris.len() as u64,
        threads: rayon::current_num_threads(),
        width: w,
        height: h,
        spp,
        timing_stride: TIMING_STRIDE,
        clock_pair_ns: clock_pair * 1e9,
        ..Default::default()
    };
    for (ti, t) in tiles.iter().enumerate() {
        let (tx, ty) = (ti as u32 % tw, ti as u32 / tw);
        let (x0, y0) = (tx * TILE, ty * TILE);
        let bw = (x0 + TILE).min(w) - x0;
        if t.color.is_empty() {
            continue;
        }
        for (i, (c, a)) in t.color.iter().zip(&t.coverage).enumerate() {
            let (x, y) = (x0 + i as u32 % bw, y0 + i as u32 / bw);
            let o = (y * w + x) as usize;
            frame.color[o] = *c;
            frame.coverage[o] = *a;
        }
        stats.samples += t.samples;
        stats.texture_lookups += t.lookups;
        stats.seconds_in_lookups += t.lookup_secs;
        stats.seconds_shading += t.shade_secs;
    }
    frame.background = opts.background;
    stats.seconds = t0.elapsed().as_secs_f64();
    Ok((frame, stats))
}

/// The mean seconds one clock pair adds to the region it times: the cost of `elapsed` after
/// `now`, over [`CLOCK_CALIBRATION_PAIRS`] empty regions (about 0.1 ms at 51 ns a pair).
fn clock_pair_seconds() -> f64 {
    let mut sum = 0.0;
    for _ in 0..CLOCK_CALIBRATION_PAIRS {
        let t = Instant::now();
        sum += std::hint::black_box(t).elapsed().as_secs_f64();
    }
    sum / f64::from(CLOCK_CALIBRATION_PAIRS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strata_are_as_square_as_possible() {
        assert_eq!(strata(4), (2, 2));
        assert_eq!(strata(1), (1, 1));
        assert_eq!(strata(6), (3, 2));
        assert_eq!(strata(7), (7, 1));
        assert_eq!(strata(16), (4, 4));
    }

    #[test]
    fn samples_stay_inside_their_pixel() {
        for s in 0..9 {
            let (x, y) = sample_pos(10, 20, s, strata(9), true);
            assert!((x >> SUBPIXEL_BITS) == 10 && (y >> SUBPIXEL_BITS) == 20);
        }
    }
}
