//! The bake pass: which surface point each texel stands for, and its value.
//!
//! [`TexelMap::rasterize`] draws every triangle of a texture set in texel space (bands of
//! rows in parallel, triangles in order within a band, so the result does not depend on
//! threads). A texel whose centre lies inside a triangle belongs to it; a texel within
//! [`RING`] texels of a triangle but inside none takes the triangle's closest point, so
//! that bilinear lookups at chart edges read surface values, not dilation. Everything else
//! is filled by [`super::dilate::push_pull`].
//!
//! A texel at most a third of the octex's finest cell (what the default image size aims
//! for, see [`super::auto_size`]) takes the octex's filtered lookup at its centre's surface
//! point, with its edge on the surface as the filter width: that is the value of the cell
//! holding the centre, exactly, so a bake of the exported file that reads texels by their
//! centres ([`crate::bake`]) gives the octex's values back. (A box filter of sub-texel
//! lookups there mixed the two sides of every paint edge into the texels across it: 10% of
//! surface points then missed the round trip.) A coarser texel takes the octex's filtered
//! value over its footprint: the mean of a 2x2 grid of lookups inside it, each with half
//! the texel's edge as the width.
//! Lookups pick among normal-tagged samples by the triangle's face normal (the normal paint
//! tags them with), so the two sides of a thin wing get their own colours.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use glam::{Mat3, Vec2, Vec3};
use rayon::prelude::*;

use super::atlas::{AtlasMesh, Primitive};
use super::images::{self, ColorSpace, Encoded};
use super::{ChannelPlan, FloatFormat, Progress, Role, Stage, Timings};
use crate::error::Result;
use crate::packed::{Accessor, PackedOctex};
use crate::tree::ChannelType;

/// How far (texels) beyond a triangle's edge texels still take its closest point's value:
/// a bilinear lookup at the edge reads texels up to one texel away on each axis.
pub const RING: f32 = 1.5;
/// Rows per band of the parallel rasterizer.
const BAND: usize = 16;
/// Most repeats of a wrapped texture one triangle may span (more is skipped and reported).
const MAX_WRAP_COPIES: usize = 64;

const NONE: u32 = u32::MAX;
const RING_BIT: u32 = 1 << 31;

/// One triangle (or one repeat of it, for wrapped sets) in texel space.
#[derive(Debug, Clone, Copy)]
struct Item {
    tri: u32,
    q: [Vec2; 3],
    /// Inverse of the matrix `[q1 - q0, q2 - q0]`, for barycentrics.
    inv: [Vec2; 2],
    /// Model-space edge of one texel on this triangle (the filter width).
    texel_edge: f32,
}

impl Item {
    fn new(tri: u32, q: [Vec2; 3], area3d: f32) -> Option<Item> {
        let (e1, e2) = (q[1] - q[0], q[2] - q[0]);
        let det = e1.perp_dot(e2);
        if det.abs() < 1e-12 || !det.is_finite() {
            return None;
        }
        // Rows of the inverse of [e1 e2].
        let inv = [Vec2::new(e2.y, -e2.x) / det, Vec2::new(-e1.y, e1.x) / det];
        let texel_edge = (area3d / (0.5 * det.abs())).sqrt();
        Some(Item { tri, q, inv, texel_edge })
    }

    /// Barycentrics of `c` (may be negative outside).
    #[inline]
    fn bary(&self, c: Vec2) -> Vec3 {
        let d = c - self.q[0];
        let (b1, b2) = (self.inv[0].dot(d), self.inv[1].dot(d));
        Vec3::new(1.0 - b1 - b2, b1, b2)
    }

    /// Barycentrics of the point of the triangle closest to `c`, and its distance.
    fn closest(&self, c: Vec2) -> (Vec3, f32) {
        let b = self.bary(c);
        if b.min_element() >= 0.0 {
            return (b, 0.0);
        }
        let mut best = (Vec3::X, f32::INFINITY);
        for k in 0..3 {
            let (a, bq) = (self.q[k], self.q[(k + 1) % 3]);
            let e = bq - a;
            let s = if e.length_squared() > 0.0 { ((c - a).dot(e) / e.length_squared()).clamp(0.0, 1.0) } else { 0.0 };
            let d = (a + e * s).distance(c);
            if d < best.1 {
                let mut w = [0.0f32; 3];
                w[k] = 1.0 - s;
                w[(k + 1) % 3] = s;
                best = (Vec3::from(w), d);
            }
        }
        best
    }
}

/// Which triangle (or closest triangle point) each texel of one texture set stands for.
#[derive(Debug)]
pub struct TexelMap {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Per texel: an item index, with [`RING_BIT`] for ring texels, or [`NONE`].
    owner: Vec<u32>,
    items: Vec<Item>,
    /// Texels whose centre lies inside a triangle.
    pub covered: u64,
    /// Triangles skipped because they repeat a wrapped texture too often.
    pub skipped: u64,
    /// Sum over triangles of texel area and of surface area (for the mean density).
    pub texel_area: f64,
    /// See `texel_area`.
    pub surface_area: f64,
}

impl TexelMap {
    /// Rasterizes the triangles of texture set `set` of `atlas`.
    pub fn rasterize(atlas: &AtlasMesh, set: u32) -> TexelMap {
        let s = &atlas.sets[set as usize];
        let (w, h) = (atlas.width as usize, atlas.height as usize);
        let m = &atlas.mesh;
        let uvs = m.uvs.as_deref().unwrap_or(&[]);
        let mut items = Vec::new();
        let mut skipped = 0;
        let (mut texel_area, mut surface_area) = (0.0f64, 0.0f64);
        for (t, tri) in m.triangles.iter().enumerate() {
            if atlas.tri_set[t] != set || uvs.is_empty() {
                continue;
            }
            let q = tri.map(|i| atlas.texel_of(s, uvs[i as usize]));
            let [a, b, c] = m.triangle(t);
            let area3d = 0.5 * (b - a).cross(c - a).length();
            let Some(item) = Item::new(t as u32, q, area3d) else { continue };
            texel_area += 0.5 * (q[1] - q[0]).perp_dot(q[2] - q[0]).abs() as f64;
            surface_area += area3d as f64;
            if !s.wrapped {
                items.push(item);
                continue;
            }
            // One copy per repeat of the image the triangle (with its ring) reaches.
            let lo = q[0].min(q[1]).min(q[2]) - RING;
            let hi = q[0].max(q[1]).max(q[2]) + RING;
            let (kx0, kx1) = ((lo.x / w as f32).floor() as i64, (hi.x / w as f32).floor() as i64);
            let (ky0, ky1) = ((lo.y / h as f32).floor() as i64, (hi.y / h as f32).floor() as i64);
            if ((kx1 - kx0 + 1) * (ky1 - ky0 + 1)) as usize > MAX_WRAP_COPIES {
                skipped += 1;
                continue;
            }
            for ky in ky0..=ky1 {
                for kx in kx0..=kx1 {
                    let shift = Vec2::new(-(kx as f32) * w as f32, -(ky as f32) * h as f32);
                    if let Some(it) = Item::new(t as u32, q.map(|p| p + shift), area3d) {
                        items.push(it);
                    }
                }
            }
        }
        // Bin items by band.
        let bands = h.div_ceil(BAND);
        let mut bins: Vec<Vec<u32>> = vec![Vec::new(); bands];
        for (i, it) in items.iter().enumerate() {
            let lo = it.q[0].y.min(it.q[1].y).min(it.q[2].y) - RING;
            let hi = it.q[0].y.max(it.q[1].y).max(it.q[2].y) + RING;
            if hi < 0.0 || lo >= h as f32 {
                continue;
            }
            let b0 = (lo.max(0.0) as usize / BAND).min(bands - 1);
            let b1 = ((hi.min(h as f32 - 1.0)).max(0.0) as usize / BAND).min(bands - 1);
            for bin in &mut bins[b0..=b1] {
                bin.push(i as u32);
            }
        }
        let mut owner = vec![NONE; w * h];
        let covered = AtomicU64::new(0);
        owner.par_chunks_mut(BAND * w).zip(bins.par_iter()).enumerate().for_each(|(band, (rows, bin))| {
            let y0 = band * BAND;
            let nrows = rows.len() / w;
            let mut dist = vec![f32::INFINITY; rows.len()];
            // The texel rectangle an item (with its ring) reaches in this band.
            let reach = |it: &Item| {
                let lo = it.q[0].min(it.q[1]).min(it.q[2]) - RING;
                let hi = it.q[0].max(it.q[1]).max(it.q[2]) + RING;
                let xa = (lo.x - 0.5).ceil().max(0.0) as usize;
                let xb = ((hi.x - 0.5).floor().min(w as f32 - 1.0)).max(-1.0);
                let ya = ((lo.y - 0.5).ceil().max(y0 as f32)) as usize;
                let yb = (hi.y - 0.5).floor().min((y0 + nrows) as f32 - 1.0);
                (xb >= 0.0 && xa as f32 <= xb && yb >= ya as f32).then_some((xa..=xb as usize, ya..=yb as usize))
            };
            // Two passes, with the result one pass interleaving them gave: the last item
            // holding a centre owns it, and texels inside none take the first closest item
            // within the ring. Searching the ring only for texels left outside skips the
            // closest-point search at most texels of a fine mesh (its triangles are a few
            // texels, their rings many more).
            for &i in bin {
                let it = &items[i as usize];
                let Some(r) = reach(it) else { continue };
                each_texel(r, y0, w, |k, c| {
                    if it.bary(c).min_element() >= -1e-6 {
                        rows[k] = i;
                        dist[k] = -1.0;
                    }
                });
            }
            for &i in bin {
                let it = &items[i as usize];
                let Some(r) = reach(it) else { continue };
                each_texel(r, y0, w, |k, c| {
                    if dist[k] > 0.0 {
                        let (_, d) = it.closest(c);
                        if d < RING && d < dist[k] {
                            rows[k] = i | RING_BIT;
                            dist[k] = d;
                        }
                    }
                });
            }
            covered.fetch_add(dist.iter().filter(|&&d| d < 0.0).count() as u64, Ordering::Relaxed);
        });
        TexelMap {
            width: w as u32,
            height: h as u32,
            owner,
            items,
            covered: covered.into_inner(),
            skipped,
            texel_area,
            surface_area,
        }
    }

    /// True for texels that stand for a surface point (inside or within the ring).
    pub fn known(&self) -> Vec<bool> {
        self.owner.iter().map(|&o| o != NONE).collect()
    }

    /// The surface point of the texel's centre, if any: (triangle, barycentrics, filter
    /// width).
    #[inline]
    fn texel(&self, x: usize, y: usize, offset: Vec2) -> Option<(u32, Vec3, f32)> {
        let o = self.owner[y * self.width as usize + x];
        if o == NONE {
            return None;
        }
        let it = &self.items[(o & !RING_BIT) as usize];
        let c = Vec2::new(x as f32 + 0.5, y as f32 + 0.5) + offset;
        let b = it.bary(c);
        let b = if b.min_element() < 0.0 { it.closest(c).0 } else { b };
        let b = b / (b.x + b.y + b.z).max(1e-12);
        Some((it.tri, b, it.texel_edge))
    }
}

/// What one texel evaluation sees.
#[derive(Debug, Clone, Copy)]
pub struct TexelPoint {
    /// Triangle of the exported mesh.
    pub tri: u32,
    /// Barycentrics on it.
    pub bary: Vec3,
    /// Surface position (the octex texture coordinate).
    pub p: Vec3,
    /// Unit interpolated normal (the shading normal; frames the normal map).
    pub n: Vec3,
    /// Unit face normal: picks among normal-tagged samples, as paint tags them by the face
    /// normal (at a thin part's edge the interpolated normal averages both sides).
    pub face: Vec3,
    /// Filter width: the texel's edge on the surface.
    pub width: f32,
}

/// Everything a bake needs.
pub struct BakeContext<'a> {
    /// The octex.
    pub packed: &'a PackedOctex,
    /// The exported mesh and its texture sets.
    pub atlas: &'a AtlasMesh,
    /// The primitives as written (their tangents frame the normal map).
    pub prims: &'a [Primitive],
    /// Model-space height of a height value of 1.
    pub height_scale: f32,
    /// Edge of the octex's finest cell: texels finer than a third of it take the lookup at
    /// their centre, coarser ones the mean of a 2x2 grid of lookups.
    pub finest_cell: f32,
}

/// Sub-texel sample positions of the box filter of texels coarser than a third of the
/// octex's finest cell (a 2x2 grid, texel units), each looked up with half the texel's edge.
const SUBTEXELS: [Vec2; 4] =
    [Vec2::new(-0.25, -0.25), Vec2::new(0.25, -0.25), Vec2::new(-0.25, 0.25), Vec2::new(0.25, 0.25)];

/// Evaluates `f` at every known texel of `map` (bands of rows in parallel, one accessor per
/// band); `comps` floats per texel, zero where unknown. With `box_filter`, texels coarser
/// than a third of the finest cell take the mean of `f` over [`SUBTEXELS`] with half the
/// width. `rows_done` counts finished rows. Returns the values and the calls of `f`.
fn eval_texels<F>(
    ctx: &BakeContext<'_>,
    map: &TexelMap,
    comps: usize,
    box_filter: bool,
    f: F,
    rows_done: &(dyn Fn(u64) + Sync),
) -> (Vec<f32>, u64)
where
    F: Fn(&mut Accessor<'_>, &TexelPoint, &mut [f32]) + Sync,
{
    let w = map.width as usize;
    let m = &ctx.atlas.mesh;
    let calls = AtomicU64::new(0);
    let mut out = vec![0.0f32; w * map.height as usize * comps];
    let point = |tri: u32, b: Vec3, width: f32| {
        let idx = m.triangles[tri as usize].map(|i| i as usize);
        let p = m.positions[idx[0]] * b.x + m.positions[idx[1]] * b.y + m.positions[idx[2]] * b.z;
        let n = (m.normals[idx[0]] * b.x + m.normals[idx[1]] * b.y + m.normals[idx[2]] * b.z).normalize_or_zero();
        let [a, bb, c] = m.triangle(tri as usize);
        let face = (bb - a).cross(c - a).normalize_or_zero();
        TexelPoint { tri, bary: b, p, n, face, width }
    };
    out.par_chunks_mut(BAND * w * comps).enumerate().for_each(|(band, chunk)| {
        let mut acc = ctx.packed.accessor();
        let y0 = band * BAND;
        let nrows = chunk.len() / (w * comps);
        let mut n = 0u64;
        for ly in 0..nrows {
            for x in 0..w {
                let Some((tri, b, width)) = map.texel(x, y0 + ly, Vec2::ZERO) else { continue };
                let k = (ly * w + x) * comps;
                let px = &mut chunk[k..k + comps];
                if !box_filter || width * super::CELL_TEXELS <= ctx.finest_cell {
                    f(&mut acc, &point(tri, b, width), px);
                    n += 1;
                    continue;
                }
                let mut sum = [0.0f32; 4];
                let mut one = [0.0f32; 4];
                for off in SUBTEXELS {
                    let Some((tri, b, width)) = map.texel(x, y0 + ly, off) else { continue };
                    f(&mut acc, &point(tri, b, 0.5 * width), &mut one[..comps]);
                    for c in 0..comps {
                        sum[c] += one[c];
                    }
                }
                for c in 0..comps {
                    px[c] = sum[c] / SUBTEXELS.len() as f32;
                }
                n += SUBTEXELS.len() as u64;
            }
        }
        calls.fetch_add(n, Ordering::Relaxed);
        rows_done(nrows as u64);
    });
    (out, calls.into_inner())
}

/// What an image holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageKind {
    /// One channel (index into the channel plans).
    Channel(usize),
    /// glTF's metallicRoughness: roughness in G, metalness in B.
    MetallicRoughness,
    /// A tangent-space normal map from the height channel.
    NormalMap,
}

/// One baked, encoded image.
#[derive(Debug, Clone)]
pub struct BakedImage {
    /// Its texture set.
    pub set: u32,
    /// What it holds.
    pub kind: ImageKind,
    /// The file bytes.
    pub encoded: Encoded,
}

/// The images of an export.
#[derive(Debug, Clone, Default)]
pub struct Baked {
    /// Every image, by set then kind.
    pub images: Vec<BakedImage>,
    /// Octex lookups made (texels times lookups per texel).
    pub lookups: u64,
    /// Mean texels per model unit (edge) over the surface.
    pub texels_per_unit: f64,
    /// Non-fatal problems.
    pub warnings: Vec<String>,
}

impl Baked {
    /// The image of `kind` in `set`.
    pub fn get(&self, set: u32, kind: ImageKind) -> Option<&BakedImage> {
        self.images.iter().find(|i| i.set == set && i.kind == kind)
    }
}

/// Which files an export writes its images for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// glTF: base colour, metallicRoughness, normal map, emission, extras (PNG).
    Gltf,
    /// OBJ: one image per channel, non-8-bit ones as PNG16 or EXR.
    Obj(FloatFormat),
}

/// The images a target needs per set, and how each is encoded.
fn image_plan(channels: &[ChannelPlan], target: Target) -> Vec<ImageKind> {
    let mut kinds = Vec::new();
    for (i, c) in channels.iter().enumerate() {
        match (target, c.role) {
            (Target::Gltf, Role::Roughness | Role::Metallic) => {
                if !kinds.contains(&ImageKind::MetallicRoughness) {
                    kinds.push(ImageKind::MetallicRoughness);
                }
            }
            (Target::Gltf, Role::Height) => kinds.push(ImageKind::NormalMap),
            _ => kinds.push(ImageKind::Channel(i)),
        }
    }
    kinds
}

/// Bakes, dilates and encodes every image of every texture set.
///
/// # Errors
/// Encoder errors.
pub fn bake_all(
    ctx: &BakeContext<'_>,
    channels: &[ChannelPlan],
    target: Target,
    padding: u32,
    progress: Progress<'_>,
    time: &mut Timings,
) -> Result<Baked> {
    let kinds = image_plan(channels, target);
    let sets = ctx.atlas.sets.len();
    let total_rows = (sets * kinds.len()) as u64 * ctx.atlas.height as u64;
    let done = AtomicU64::new(0);
    let lock = Mutex::new(());
    let rows_done = |n: u64| {
        let d = done.fetch_add(n, Ordering::Relaxed) + n;
        if let Ok(_g) = lock.lock() {
            progress(Stage::Texels, d, total_rows);
        }
    };
    // Triangle -> (primitive, triangle in it), for the normal map's tangent frames.
    let mut tri_prim = vec![(u32::MAX, 0u32); ctx.atlas.mesh.triangles.len()];
    for (pi, p) in ctx.prims.iter().enumerate() {
        for (lt, &src) in p.source.iter().enumerate() {
            tri_prim[src as usize] = (pi as u32, lt as u32);
        }
    }
    let mut baked = Baked::default();
    let (mut texel_area, mut surface_area) = (0.0f64, 0.0f64);
    let mut skipped = 0;
    for set in 0..sets as u32 {
        let t = Instant::now();
        let map = TexelMap::rasterize(ctx.atlas, set);
        let known = map.known();
        time.texels += t.elapsed().as_secs_f64();
        texel_area += map.texel_area;
        surface_area += map.surface_area;
        skipped += map.skipped;
        for &kind in &kinds {
            let t = Instant::now();
            let (mut data, comps, lookups) = bake_image(ctx, &map, kind, channels, &tri_prim, &rows_done);
            baked.lookups += lookups;
            time.texels += t.elapsed().as_secs_f64();
            let t = Instant::now();
            super::dilate::dilate(&mut data, &known, map.width as usize, map.height as usize, comps, padding);
            time.dilate += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let encoded = encode(&mut data, comps, map.width, map.height, kind, channels, target)?;
            if encoded.clamped > 0 {
                let what = match kind {
                    ImageKind::Channel(i) => channels[i].name.clone(),
                    ImageKind::MetallicRoughness => "roughness/metallic".into(),
                    ImageKind::NormalMap => "normal map".into(),
                };
                baked.warnings.push(format!(
                    "{what}: {} values outside 0..1 were clamped (use --format exr to keep them)",
                    encoded.clamped
                ));
            }
            time.write += t.elapsed().as_secs_f64();
            baked.images.push(BakedImage { set, kind, encoded });
        }
    }
    if skipped > 0 {
        baked.warnings.push(format!(
            "{skipped} triangles repeat the texture more than {MAX_WRAP_COPIES} times and got no texels"
        ));
    }
    baked.texels_per_unit = if surface_area > 0.0 { (texel_area / surface_area).sqrt() } else { 0.0 };
    Ok(baked)
}

/// Bakes one image: its values, components, and octex lookups made.
fn bake_image(
    ctx: &BakeContext<'_>,
    map: &TexelMap,
    kind: ImageKind,
    channels: &[ChannelPlan],
    tri_prim: &[(u32, u32)],
    rows_done: &(dyn Fn(u64) + Sync),
) -> (Vec<f32>, usize, u64) {
    match kind {
        ImageKind::Channel(i) => {
            let c = &channels[i];
            let comps = c.ty.components();
            let ch = c.index;
            let (data, calls) = eval_texels(
                ctx,
                map,
                comps,
                true,
                |acc, pt, out| {
                    let v = acc.filtered(pt.p, Some(pt.face), pt.width, ch);
                    out.copy_from_slice(&v[..comps]);
                },
                rows_done,
            );
            (data, comps, calls)
        }
        ImageKind::MetallicRoughness => {
            let rough = channels.iter().find(|c| c.role == Role::Roughness).map(|c| c.index);
            let metal = channels.iter().find(|c| c.role == Role::Metallic).map(|c| c.index);
            let (data, calls) = eval_texels(
                ctx,
                map,
                3,
                true,
                |acc, pt, out| {
                    out[0] = 1.0;
                    out[1] = rough.map_or(DEFAULT_ROUGHNESS, |c| acc.filtered(pt.p, Some(pt.face), pt.width, c)[0]);
                    out[2] = metal.map_or(0.0, |c| acc.filtered(pt.p, Some(pt.face), pt.width, c)[0]);
                },
                rows_done,
            );
            (data, 3, calls * (rough.is_some() as u64 + metal.is_some() as u64))
        }
        ImageKind::NormalMap => {
            let ch = channels.iter().find(|c| c.role == Role::Height).map_or(0, |c| c.index);
            let scale = ctx.height_scale;
            let (data, calls) = eval_texels(
                ctx,
                map,
                3,
                false,
                |acc, pt, out| {
                    let (pi, lt) = tri_prim[pt.tri as usize];
                    let Some(prim) = ctx.prims.get(pi as usize).filter(|p| !p.tangents.is_empty()) else {
                        out.copy_from_slice(&[0.5, 0.5, 1.0]);
                        return;
                    };
                    let frame = super::tangents::frame_at(prim, lt as usize, pt.bary);
                    let x = tangent_space_normal(frame, pt.n, pt.p, pt.width, |q| {
                        scale * acc.filtered(q, Some(pt.face), pt.width, ch)[0]
                    });
                    for k in 0..3 {
                        out[k] = x[k] * 0.5 + 0.5;
                    }
                },
                rows_done,
            );
            (data, 3, 4 * calls)
        }
    }
}

/// The renderer's roughness where an octex has none.
pub const DEFAULT_ROUGHNESS: f32 = 0.5;

/// The tangent-space normal (unit, z > 0) that a viewer with tangent frame `(t, b, n)`
/// turns into the surface normal bumped by the height field `height` (model units) around
/// `p`: `normalize(n - grad h)`, the gradient taken by central differences of `step` along
/// two directions of the tangent plane (as the renderer's bump does).
pub fn tangent_space_normal(
    frame: (Vec3, Vec3, Vec3),
    n: Vec3,
    p: Vec3,
    step: f32,
    mut height: impl FnMut(Vec3) -> f32,
) -> Vec3 {
    let (t, b, nf) = frame;
    let n = if n.length_squared() > 0.0 { n } else { nf };
    let s = step.max(1e-7);
    let d1 = (t - n * n.dot(t)).try_normalize().unwrap_or_else(|| n.any_orthonormal_vector());
    let d2 = n.cross(d1);
    let g1 = (height(p + d1 * s) - height(p - d1 * s)) / (2.0 * s);
    let g2 = (height(p + d2 * s) - height(p - d2 * s)) / (2.0 * s);
    let bumped = (n - d1 * g1 - d2 * g2).normalize_or_zero();
    let m = Mat3::from_cols(t, b, nf);
    let x = if m.determinant().abs() > 1e-4 {
        m.inverse() * bumped
    } else {
        Vec3::new(bumped.dot(t), bumped.dot(b), bumped.dot(nf))
    };
    let x = x.try_normalize().unwrap_or(Vec3::Z);
    if x.z > 0.0 {
        x
    } else {
        Vec3::new(x.x, x.y, 1e-3).normalize()
    }
}

/// Encodes one baked image for `target`.
fn encode(
    data: &mut [f32],
    comps: usize,
    w: u32,
    h: u32,
    kind: ImageKind,
    channels: &[ChannelPlan],
    target: Target,
) -> Result<Encoded> {
    match kind {
        ImageKind::MetallicRoughness | ImageKind::NormalMap => images::encode_png(data, 3, w, h, 8, ColorSpace::Linear),
        ImageKind::Channel(i) => {
            let c = &channels[i];
            let colour = comps >= 3;
            let space = if colour { ColorSpace::Srgb } else { ColorSpace::Linear };
            match (c.ty, target) {
                (ChannelType::Rgb8 | ChannelType::Rgba8, _) => images::encode_png(data, comps, w, h, 8, space),
                (_, Target::Obj(FloatFormat::Exr)) => {
                    if colour {
                        // EXR holds linear light; colour channels hold display values.
                        for (k, v) in data.iter_mut().enumerate() {
                            if k % comps < 3 {
                                *v = srgb_to_linear(*v);
                            }
                        }
                    }
                    images::encode_exr(data, comps, w, h, c.ty != ChannelType::F32)
                }
                _ => images::encode_png(data, comps, w, h, 16, space),
            }
        }
    }
}

/// sRGB display value to linear (values above 1 extend the curve).
fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Calls `f(k, centre)` for each texel of the rectangle `(xs, ys)` (image rows) of a band
/// starting at row `y0`, `w` texels wide: `k` is the texel's index in the band.
#[inline]
fn each_texel(
    (xs, ys): (std::ops::RangeInclusive<usize>, std::ops::RangeInclusive<usize>),
    y0: usize,
    w: usize,
    mut f: impl FnMut(usize, Vec2),
) {
    for y in ys {
        let ly = y - y0;
        for x in xs.clone() {
            f(ly * w + x, Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_linear_height_gives_the_analytic_normal() {
        // Height h = 0.5 x on the plane z = 0 with normal +z, tangent +x, bitangent +y:
        // the bumped normal is normalize(-0.5, 0, 1).
        let frame = (Vec3::X, Vec3::Y, Vec3::Z);
        let x = tangent_space_normal(frame, Vec3::Z, Vec3::new(0.3, 0.2, 0.0), 0.01, |q| 0.5 * q.x);
        let expect = Vec3::new(-0.5, 0.0, 1.0).normalize();
        assert!((x - expect).length() < 1e-4, "{x} vs {expect}");
        // A mirrored frame (bitangent -y) flips the green component.
        let y = tangent_space_normal((Vec3::X, -Vec3::Y, Vec3::Z), Vec3::Z, Vec3::ZERO, 0.01, |q| 0.25 * q.y);
        let expect = Vec3::new(0.0, 0.25, 1.0).normalize();
        assert!((y - expect).length() < 1e-4, "{y} vs {expect}");
    }

    #[test]
    fn ring_texels_take_the_closest_surface_point() {
        let it = Item::new(0, [Vec2::new(2.0, 2.0), Vec2::new(10.0, 2.0), Vec2::new(2.0, 10.0)], 32.0).unwrap();
        assert!((it.texel_edge - 1.0).abs() < 1e-6, "{}", it.texel_edge);
        let (b, d) = it.closest(Vec2::new(5.0, 1.0));
        assert!((d - 1.0).abs() < 1e-6);
        // The closest point is (5, 2): 3/8 of the way along the first edge.
        assert!((b - Vec3::new(0.625, 0.375, 0.0)).length() < 1e-6, "{b}");
        let (b, d) = it.closest(Vec2::new(3.0, 3.0));
        assert_eq!(d, 0.0);
        assert!((b.x + b.y + b.z - 1.0).abs() < 1e-6);
    }
}
