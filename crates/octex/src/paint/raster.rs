//! The depth buffer of the reference surface, rasterized only where a stroke lies.
//!
//! [`ProjectedSurface`] projects every triangle once per camera (in parallel) and clips the few
//! that cross the near plane; it is cached by the paint [`Session`](super::Session) while the
//! camera does not move. [`DepthBuffer::rasterize`] then draws only the pieces whose screen
//! bounds overlap a [`ScreenRect`] (the stroke's bounding box plus its radius), so a small dab
//! rasterizes a few hundred pixels, not the model. Each pixel keeps the nearest surface's depth
//! (reversed: larger is nearer, 0 is empty) and triangle, and [`DepthBuffer::unproject`] turns
//! it back into a model-space point with the inverse projection (paper section 4).
//!
//! Visibility tests (paper section 4: "in addition to the usual clipping and front facing
//! tests, the surface must be ... compared against the depth buffer"): a pixel is *in view*
//! by construction, *front-facing* when its triangle faces the eye
//! ([`ProjectedSurface::front_facing`]), and a model-space point *matches the depth buffer*
//! when it projects onto a pixel whose depth agrees ([`DepthBuffer::depth_matches`]).

use glam::{Mat4, Vec2, Vec3};
use rayon::prelude::*;

use super::camera::Camera;
use crate::surface::Surface;

/// The triangle id of an empty pixel.
pub const NO_TRIANGLE: u32 = u32::MAX;

/// Rows per parallel band: large enough that a band's triangle cull is amortized, small
/// enough that a full-HD view gives both cores plenty of bands.
const BAND_ROWS: u32 = 32;

/// Below this many pieces or pixels, work stays on one thread (rayon's overhead is a few
/// microseconds, which matters for a 2 ms dab budget).
const PARALLEL_MIN: usize = 16 * 1024;

/// A rectangle of pixels, `x0..x1` by `y0..y1` (half-open).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ScreenRect {
    /// First column.
    pub x0: u32,
    /// First row.
    pub y0: u32,
    /// One past the last column.
    pub x1: u32,
    /// One past the last row.
    pub y1: u32,
}

impl ScreenRect {
    /// The whole image of `camera`.
    pub fn full(camera: &Camera) -> ScreenRect {
        ScreenRect { x0: 0, y0: 0, x1: camera.width, y1: camera.height }
    }

    /// The pixels whose centres may lie within `[min, max]` (screen coordinates), clipped to
    /// a `width` x `height` image.
    pub fn covering(min: Vec2, max: Vec2, width: u32, height: u32) -> ScreenRect {
        let lo = |v: f32, n: u32| (v - 0.5).floor().clamp(0.0, n as f32) as u32;
        let hi = |v: f32, n: u32| ((v - 0.5).floor() + 1.0).clamp(0.0, n as f32) as u32;
        if !(min.is_finite() && max.is_finite()) || min.x > max.x || min.y > max.y {
            return ScreenRect::default();
        }
        ScreenRect { x0: lo(min.x, width), y0: lo(min.y, height), x1: hi(max.x, width), y1: hi(max.y, height) }
    }

    /// Columns.
    pub fn width(&self) -> u32 {
        self.x1.saturating_sub(self.x0)
    }

    /// Rows.
    pub fn height(&self) -> u32 {
        self.y1.saturating_sub(self.y0)
    }

    /// Number of pixels.
    pub fn area(&self) -> usize {
        self.width() as usize * self.height() as usize
    }

    /// True when the rectangle holds no pixel.
    pub fn is_empty(&self) -> bool {
        self.area() == 0
    }

    /// True when pixel `(x, y)` is inside.
    pub fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x0 && x < self.x1 && y >= self.y0 && y < self.y1
    }

    /// The index of pixel `(x, y)` in a row-major buffer of this rectangle.
    #[inline]
    pub fn index(&self, x: u32, y: u32) -> usize {
        (y - self.y0) as usize * self.width() as usize + (x - self.x0) as usize
    }
}

/// One projected triangle (or a piece of one clipped by the near plane).
#[derive(Debug, Clone, Copy)]
struct Piece {
    triangle: u32,
    /// Screen-space corners: x, y in pixels, z the reversed depth.
    screen: [Vec3; 3],
    min: Vec2,
    max: Vec2,
}

/// The reference surface projected by one camera: the per-camera part of rasterization.
#[derive(Debug, Clone)]
pub struct ProjectedSurface {
    camera: Camera,
    screen_from_model: Mat4,
    model_from_screen: Mat4,
    pieces: Vec<Piece>,
    front: Vec<bool>,
    bins: Bins,
}

/// Side of a screen bin, in pixels: a dab's rectangle looks at a few bins, not every piece.
const BIN_PX: u32 = 32;

/// Pieces spanning more bins than this go to the always-checked list (large on screen).
const MAX_BINS_PER_PIECE: u32 = 16;

/// Lists of piece indices by bucket (a screen bin, a band of rows), as compressed rows:
/// bucket `b`'s are `items[start[b]..start[b + 1]]`, in the pieces' order.
#[derive(Debug, Clone, Default)]
struct Lists {
    start: Vec<u32>,
    items: Vec<u32>,
}

impl Lists {
    /// The lists of `n` buckets from each piece's range (`None`: in no bucket), the buckets
    /// of a range given by `each(range, f)` calling `f(bucket)`: a counting sort, each range
    /// worked out once by the caller for both passes.
    fn build<R>(n: usize, ranges: &[Option<R>], each: impl Fn(&R, &mut dyn FnMut(usize))) -> Lists {
        let mut start = vec![0u32; n + 1];
        for r in ranges.iter().flatten() {
            each(r, &mut |b| start[b + 1] += 1);
        }
        for b in 0..n {
            start[b + 1] += start[b];
        }
        let mut at = start.clone();
        let mut items = vec![0u32; start[n] as usize];
        for (i, r) in ranges.iter().enumerate() {
            if let Some(r) = r {
                each(r, &mut |b| {
                    items[at[b] as usize] = i as u32;
                    at[b] += 1;
                });
            }
        }
        Lists { start, items }
    }

    /// Bucket `b`'s piece indices.
    fn of(&self, b: usize) -> &[u32] {
        &self.items[self.start[b] as usize..self.start[b + 1] as usize]
    }
}

/// A screen-space grid of the pieces.
#[derive(Debug, Clone, Default)]
struct Bins {
    cols: u32,
    rows: u32,
    lists: Lists,
    large: Vec<u32>,
}

impl Bins {
    fn range(p: &Piece, cols: u32, rows: u32) -> Option<(u32, u32, u32, u32)> {
        let r = ScreenRect::covering(p.min, p.max, cols * BIN_PX, rows * BIN_PX);
        (!r.is_empty()).then(|| (r.x0 / BIN_PX, r.y0 / BIN_PX, (r.x1 - 1) / BIN_PX, (r.y1 - 1) / BIN_PX))
    }

    fn new(pieces: &[Piece], width: u32, height: u32) -> Bins {
        let cols = width.div_ceil(BIN_PX).max(1);
        let rows = height.div_ceil(BIN_PX).max(1);
        let mut large = Vec::new();
        let ranges: Vec<Option<(u32, u32, u32, u32)>> = pieces
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let r = Self::range(p, cols, rows)?;
                let (bx0, by0, bx1, by1) = r;
                if (bx1 - bx0 + 1) * (by1 - by0 + 1) > MAX_BINS_PER_PIECE {
                    large.push(i as u32);
                    return None;
                }
                Some(r)
            })
            .collect();
        let lists = Lists::build((cols * rows) as usize, &ranges, |&(bx0, by0, bx1, by1), f| {
            for by in by0..=by1 {
                for bx in bx0..=bx1 {
                    f((by * cols + bx) as usize);
                }
            }
        });
        Bins { cols, rows, lists, large }
    }

    /// Indices of the pieces that may overlap `rect`, sorted and without repeats.
    fn query(&self, rect: &ScreenRect) -> Vec<u32> {
        let mut out = self.large.clone();
        if !rect.is_empty() {
            let bx1 = ((rect.x1 - 1) / BIN_PX).min(self.cols - 1);
            let by1 = ((rect.y1 - 1) / BIN_PX).min(self.rows - 1);
            for by in (rect.y0 / BIN_PX).min(by1)..=by1 {
                for bx in (rect.x0 / BIN_PX).min(bx1)..=bx1 {
                    out.extend_from_slice(self.lists.of((by * self.cols + bx) as usize));
                }
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }
}

impl ProjectedSurface {
    /// Projects every triangle of `surface` with `camera` (parallel for large meshes).
    ///
    /// # Complexity
    /// O(triangles); about 2 ns per triangle per core.
    pub fn new(surface: &Surface, camera: &Camera) -> ProjectedSurface {
        let screen_from_model = camera.screen_from_model();
        // The inverse in f64: the composed matrix mixes pixel-sized and unit-sized entries.
        let model_from_screen = screen_from_model.as_dmat4().inverse().as_mat4();
        let n = surface.len() as u32;
        let eye = camera.eye;
        let view_dir = (camera.target - camera.eye).normalize_or_zero();
        let near = camera.near;
        let project_one = |t: u32| -> ([Option<Piece>; 2], bool) {
            let tri = *surface.triangle(t);
            let front = surface.normal(t).dot(eye - tri[0]) > 0.0;
            let depth = tri.map(|p| view_dir.dot(p - eye));
            let mut out = [None, None];
            if depth.iter().all(|&d| d >= near) {
                out[0] = make_piece(t, tri.map(|p| project_point(&screen_from_model, p)));
            } else if depth.iter().any(|&d| d > near) {
                // Clip against the near plane (Sutherland-Hodgman on one plane).
                let mut poly: Vec<Vec3> = Vec::with_capacity(4);
                for i in 0..3 {
                    let (a, b) = (tri[i], tri[(i + 1) % 3]);
                    let (da, db) = (depth[i] - near, depth[(i + 1) % 3] - near);
                    if da >= 0.0 {
                        poly.push(a);
                    }
                    if (da >= 0.0) != (db >= 0.0) {
                        let s = da / (da - db);
                        poly.push(a + (b - a) * s);
                    }
                }
                let s: Vec<Vec3> = poly.iter().map(|&p| project_point(&screen_from_model, p)).collect();
                for k in 1..s.len().saturating_sub(1).min(3) {
                    out[k - 1] = make_piece(t, [s[0], s[k], s[k + 1]]);
                }
            }
            (out, front)
        };
        // Fixed chunks of triangles, each projected into its own lists, joined in order.
        const CHUNK: u32 = 8192;
        let project_chunk = |c: u32| {
            let ts = c * CHUNK..((c + 1) * CHUNK).min(n);
            let mut pieces = Vec::with_capacity(ts.len());
            let mut front = Vec::with_capacity(ts.len());
            for t in ts {
                let (p, f) = project_one(t);
                pieces.extend(p.into_iter().flatten());
                front.push(f);
            }
            (pieces, front)
        };
        let chunks: Vec<(Vec<Piece>, Vec<bool>)> = if surface.len() >= PARALLEL_MIN {
            (0..n.div_ceil(CHUNK)).into_par_iter().map(project_chunk).collect()
        } else {
            (0..n.div_ceil(CHUNK)).map(project_chunk).collect()
        };
        let mut pieces = Vec::with_capacity(chunks.iter().map(|c| c.0.len()).sum());
        let mut front = Vec::with_capacity(n as usize);
        for (p, f) in chunks {
            pieces.extend_from_slice(&p);
            front.extend_from_slice(&f);
        }
        let bins = Bins::new(&pieces, camera.width, camera.height);
        ProjectedSurface { camera: *camera, screen_from_model, model_from_screen, pieces, front, bins }
    }

    /// The camera this projection was made with.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// `screen_from_model` of the camera.
    pub fn screen_from_model(&self) -> &Mat4 {
        &self.screen_from_model
    }

    /// `model_from_screen` of the camera (inverted in double precision).
    pub fn model_from_screen(&self) -> &Mat4 {
        &self.model_from_screen
    }

    /// True when triangle `t` faces the eye.
    #[inline]
    pub fn front_facing(&self, t: u32) -> bool {
        self.front.get(t as usize).copied().unwrap_or(false)
    }
}

#[inline]
fn project_point(screen_from_model: &Mat4, p: Vec3) -> Vec3 {
    let c = *screen_from_model * p.extend(1.0);
    let w = c.w.max(f32::MIN_POSITIVE);
    Vec3::new(c.x / w, c.y / w, c.z / w)
}

fn make_piece(triangle: u32, screen: [Vec3; 3]) -> Option<Piece> {
    if !screen.iter().all(|s| s.is_finite()) {
        return None;
    }
    let min = screen[0].truncate().min(screen[1].truncate()).min(screen[2].truncate());
    let max = screen[0].truncate().max(screen[1].truncate()).max(screen[2].truncate());
    Some(Piece { triangle, screen, min, max })
}

/// Depth and triangle per pixel of a [`ScreenRect`].
#[derive(Debug, Clone)]
pub struct DepthBuffer {
    rect: ScreenRect,
    /// Reversed depth (`near / view depth`); 0 where no surface was drawn.
    depth: Vec<f32>,
    /// The visible triangle, [`NO_TRIANGLE`] where none.
    triangle: Vec<u32>,
}

impl DepthBuffer {
    /// Rasterizes the projected surface inside `rect` (clipped to the image).
    ///
    /// Pixels are sampled at their centres; a tie in depth goes to the lower triangle id, so
    /// the result does not depend on the order or the threads the triangles were drawn by.
    ///
    /// # Complexity
    /// O(pieces) for the cull plus O(covered pixels); parallel over bands of rows.
    pub fn rasterize(projected: &ProjectedSurface, rect: ScreenRect) -> DepthBuffer {
        DepthBuffer::rasterize_reusing(projected, rect, (Vec::new(), Vec::new()))
    }

    /// [`DepthBuffer::rasterize`] into the memory of `buffers` (from
    /// [`DepthBuffer::into_parts`]), so that a session does not pay for fresh pages per stroke.
    pub fn rasterize_reusing(
        projected: &ProjectedSurface,
        rect: ScreenRect,
        buffers: (Vec<f32>, Vec<u32>),
    ) -> DepthBuffer {
        let (mut depth, mut triangle) = buffers;
        let cam = &projected.camera;
        let rect = ScreenRect {
            x0: rect.x0.min(cam.width),
            y0: rect.y0.min(cam.height),
            x1: rect.x1.min(cam.width),
            y1: rect.y1.min(cam.height),
        };
        let area = rect.area();
        depth.clear();
        depth.resize(area, 0.0);
        triangle.clear();
        triangle.resize(area, NO_TRIANGLE);
        let mut buf = DepthBuffer { rect, depth, triangle };
        if area == 0 {
            return buf;
        }
        let (rmin, rmax) = (Vec2::new(rect.x0 as f32, rect.y0 as f32), Vec2::new(rect.x1 as f32, rect.y1 as f32));
        let overlaps = |p: &&Piece| p.max.cmpge(rmin).all() && p.min.cmple(rmax).all();
        // A small rectangle looks up its bins; a large one scans every piece.
        let candidates: Vec<&Piece> = if area * 16 < cam.width as usize * cam.height as usize {
            projected.bins.query(&rect).into_iter().map(|i| &projected.pieces[i as usize]).filter(overlaps).collect()
        } else if projected.pieces.len() >= PARALLEL_MIN {
            projected.pieces.par_iter().filter(overlaps).collect()
        } else {
            projected.pieces.iter().filter(overlaps).collect()
        };
        let w = rect.width() as usize;
        let band_len = w * BAND_ROWS as usize;
        let bands = by_band(&candidates, &rect);
        let draw_band = |(bi, (depth, tri)): (usize, (&mut [f32], &mut [u32]))| {
            let y0 = rect.y0 + bi as u32 * BAND_ROWS;
            let y1 = (y0 + BAND_ROWS).min(rect.y1);
            let band = ScreenRect { x0: rect.x0, y0, x1: rect.x1, y1 };
            for &i in bands.of(bi) {
                draw_piece(candidates[i as usize], &band, depth, tri);
            }
        };
        if area >= PARALLEL_MIN && candidates.len() > 1 {
            buf.depth
                .par_chunks_mut(band_len)
                .zip(buf.triangle.par_chunks_mut(band_len))
                .enumerate()
                .for_each(draw_band);
        } else {
            buf.depth.chunks_mut(band_len).zip(buf.triangle.chunks_mut(band_len)).enumerate().for_each(draw_band);
        }
        buf
    }

    /// Gives the buffers back for reuse.
    pub fn into_parts(self) -> (Vec<f32>, Vec<u32>) {
        (self.depth, self.triangle)
    }

    /// The rectangle this buffer covers.
    pub fn rect(&self) -> ScreenRect {
        self.rect
    }

    /// Depth values, row-major over [`DepthBuffer::rect`].
    pub fn depths(&self) -> &[f32] {
        &self.depth
    }

    /// Visible triangles, row-major over [`DepthBuffer::rect`].
    pub fn triangles(&self) -> &[u32] {
        &self.triangle
    }

    /// The depth and triangle at pixel `(x, y)`, `None` outside the rectangle or where no
    /// surface was drawn.
    pub fn at(&self, x: u32, y: u32) -> Option<(f32, u32)> {
        if !self.rect.contains(x, y) {
            return None;
        }
        let i = self.rect.index(x, y);
        (self.triangle[i] != NO_TRIANGLE).then(|| (self.depth[i], self.triangle[i]))
    }

    /// The model-space point seen at pixel `(x, y)` (its centre), by the inverse projection of
    /// its depth, or `None` where no surface was drawn.
    pub fn unproject(&self, projected: &ProjectedSurface, x: u32, y: u32) -> Option<Vec3> {
        let (z, _) = self.at(x, y)?;
        Some(Camera::unproject_with(&projected.model_from_screen, Vec3::new(x as f32 + 0.5, y as f32 + 0.5, z)))
    }

    /// True when model-space point `p` is the surface the camera sees: it projects into this
    /// buffer onto a drawn pixel whose depth agrees within a relative `tolerance` (e.g. 1e-3).
    pub fn depth_matches(&self, projected: &ProjectedSurface, p: Vec3, tolerance: f32) -> bool {
        let s = project_point(&projected.screen_from_model, p);
        let c = projected.camera.view_depth(p);
        if c < projected.camera.near || !s.is_finite() || s.x < 0.0 || s.y < 0.0 {
            return false;
        }
        match self.at(s.x as u32, s.y as u32) {
            Some((z, _)) => (z - s.z).abs() <= tolerance * z.max(s.z),
            None => false,
        }
    }
}

/// Sorts `pieces` into the bands of [`BAND_ROWS`] rows of `rect` whose pixel centres their
/// screen bounds may cover (`draw_piece` clips to the band): a full view's band looks at the
/// few thousand pieces in its rows, not at every piece of the model.
fn by_band(pieces: &[&Piece], rect: &ScreenRect) -> Lists {
    let ranges: Vec<Option<(usize, usize)>> = pieces
        .iter()
        .map(|p| {
            let r = ScreenRect::covering(p.min, p.max, rect.x1, rect.y1);
            let (y0, y1) = (r.y0.max(rect.y0), r.y1);
            (y0 < y1 && r.x0.max(rect.x0) < r.x1)
                .then(|| (((y0 - rect.y0) / BAND_ROWS) as usize, ((y1 - 1 - rect.y0) / BAND_ROWS) as usize))
        })
        .collect();
    Lists::build(rect.height().div_ceil(BAND_ROWS) as usize, &ranges, |&(b0, b1), f| (b0..=b1).for_each(&mut *f))
}

/// Draws one piece into a band's buffers (row-major over `band`).
fn draw_piece(p: &Piece, band: &ScreenRect, depth: &mut [f32], tri: &mut [u32]) {
    let [mut a, mut b, c] = p.screen;
    let mut area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    if area.abs() <= 1e-12 || area.is_nan() {
        return;
    }
    if area < 0.0 {
        std::mem::swap(&mut a, &mut b);
        area = -area;
    }
    let r = ScreenRect::covering(p.min, p.max, band.x1, band.y1);
    let (x0, x1) = (r.x0.max(band.x0), r.x1);
    let (y0, y1) = (r.y0.max(band.y0), r.y1);
    if x0 >= x1 || y0 >= y1 {
        return;
    }
    let inv = 1.0 / area;
    let w = band.width() as usize;
    // Edge functions: e_i(p) >= 0 inside, for the edge opposite corner i.
    let edge = |u: Vec3, v: Vec3| {
        // (v - u) x (q - u) = dx * (qy - uy) - dy * (qx - ux)
        let dx = v.x - u.x;
        let dy = v.y - u.y;
        (dx, dy, u.x, u.y)
    };
    let e = [edge(b, c), edge(c, a), edge(a, b)];
    let za = a.z * inv;
    let zb = b.z * inv;
    let zc = c.z * inv;
    let id = p.triangle;
    for y in y0..y1 {
        let qy = y as f32 + 0.5;
        // Evaluated afresh at each pixel (not incrementally) so that a pixel gets the same
        // bits whatever rectangle it is drawn in: a dab and a full view agree exactly.
        let row_terms = [e[0].0 * (qy - e[0].3), e[1].0 * (qy - e[1].3), e[2].0 * (qy - e[2].3)];
        let row = (y - band.y0) as usize * w;
        // The row's span, from the three edge lines, widened by a pixel each way: the exact
        // test below decides, so the span only saves the tests outside the triangle.
        let (mut lo, mut hi) = (f32::NEG_INFINITY, f32::INFINITY);
        for k in 0..3 {
            let dy = e[k].1;
            if dy > 0.0 {
                hi = hi.min(e[k].2 + row_terms[k] / dy);
            } else if dy < 0.0 {
                lo = lo.max(e[k].2 + row_terms[k] / dy);
            } else if row_terms[k] < 0.0 {
                hi = f32::NEG_INFINITY;
            }
        }
        if lo > hi || lo.is_nan() || hi.is_nan() {
            continue;
        }
        let sx0 = ((lo - 0.5).ceil() - 1.0).clamp(x0 as f32, x1 as f32) as u32;
        let sx1 = ((hi - 0.5).floor() + 2.0).clamp(x0 as f32, x1 as f32) as u32;
        for x in sx0..sx1 {
            let qx = x as f32 + 0.5;
            let w0 = row_terms[0] - e[0].1 * (qx - e[0].2);
            let w1 = row_terms[1] - e[1].1 * (qx - e[1].2);
            let w2 = row_terms[2] - e[2].1 * (qx - e[2].2);
            if w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0 {
                let z = w0 * za + w1 * zb + w2 * zc;
                let i = row + (x - band.x0) as usize;
                let d = depth[i];
                if z > d || (z == d && id < tri[i]) {
                    depth[i] = z;
                    tri[i] = id;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Mesh;

    /// A UV sphere of radius `r`, counter-clockwise from outside.
    pub(crate) fn sphere(r: f32, rings: u32, segs: u32) -> Mesh {
        let mut m = Mesh { name: "sphere".into(), ..Default::default() };
        for i in 0..=rings {
            let th = std::f32::consts::PI * i as f32 / rings as f32;
            for j in 0..segs {
                let ph = std::f32::consts::TAU * j as f32 / segs as f32;
                m.positions.push(Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()) * r);
            }
        }
        for i in 0..rings {
            for j in 0..segs {
                let a = i * segs + j;
                let b = i * segs + (j + 1) % segs;
                let c = a + segs;
                let d = b + segs;
                m.triangles.push([a, b, c]);
                m.triangles.push([b, d, c]);
            }
        }
        m.compute_normals();
        m
    }

    fn setup() -> (Surface, Camera) {
        let s = Surface::new(&sphere(1.0, 24, 48));
        let c = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 320, 240);
        (s, c)
    }

    #[test]
    fn sphere_winding_faces_outwards() {
        let (s, _) = setup();
        for t in 0..s.len() as u32 {
            let tri = s.triangle(t);
            let centre = (tri[0] + tri[1] + tri[2]) / 3.0;
            if (tri[1] - tri[0]).cross(tri[2] - tri[0]).length() > 1e-6 {
                assert!(s.normal(t).dot(centre) > 0.0);
            }
        }
    }

    #[test]
    fn unprojected_pixels_lie_on_the_visible_front_surface() {
        let (s, c) = setup();
        let proj = ProjectedSurface::new(&s, &c);
        let buf = DepthBuffer::rasterize(&proj, ScreenRect::full(&c));
        let mut drawn = 0;
        for y in 0..c.height {
            for x in 0..c.width {
                if let Some((_, t)) = buf.at(x, y) {
                    drawn += 1;
                    assert!(proj.front_facing(t));
                    let p = buf.unproject(&proj, x, y).unwrap();
                    // On the sphere (up to its tessellation) and on the near side.
                    assert!((p.length() - 1.0).abs() < 0.01, "{p}");
                    assert!(p.z > -0.01);
                    assert!(buf.depth_matches(&proj, p, 1e-4));
                }
            }
        }
        // The sphere's silhouette: radius atan(1/sqrt(8)) seen from distance 3.
        let r_px = c.focal_px() / 8f32.sqrt();
        let expect = std::f32::consts::PI * r_px * r_px;
        assert!((drawn as f32 - expect).abs() < 0.03 * expect, "{drawn} vs {expect}");
    }

    #[test]
    fn back_points_do_not_match_the_depth_buffer() {
        let (s, c) = setup();
        let proj = ProjectedSurface::new(&s, &c);
        let buf = DepthBuffer::rasterize(&proj, ScreenRect::full(&c));
        assert!(buf.depth_matches(&proj, Vec3::new(0.0, 0.0, 1.0), 1e-3));
        assert!(!buf.depth_matches(&proj, Vec3::new(0.0, 0.0, -1.0), 1e-3));
    }

    #[test]
    fn a_sub_rectangle_matches_the_full_raster() {
        let (s, c) = setup();
        let proj = ProjectedSurface::new(&s, &c);
        let full = DepthBuffer::rasterize(&proj, ScreenRect::full(&c));
        let r = ScreenRect { x0: 150, y0: 100, x1: 190, y1: 131 };
        let part = DepthBuffer::rasterize(&proj, r);
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                assert_eq!(full.at(x, y), part.at(x, y));
            }
        }
        assert!(part.at(10, 10).is_none());
    }

    #[test]
    fn banded_raster_equals_every_piece_drawn_over_the_whole_rectangle() {
        // The oracle: each piece drawn once into one buffer over the whole rectangle (no
        // bands, no cull), against the raster that sorts pieces into bands of rows. Triangles
        // large on screen (a coarse sphere, near) span several bands; odd rectangles cut them.
        let s = Surface::new(&sphere(1.0, 10, 20));
        let c = Camera::new(Vec3::new(0.3, 0.2, 1.9), Vec3::ZERO, Vec3::Y, 400, 300);
        let proj = ProjectedSurface::new(&s, &c);
        for r in [
            ScreenRect::full(&c),
            ScreenRect { x0: 13, y0: 7, x1: 391, y1: 299 },
            ScreenRect { x0: 100, y0: 31, x1: 101, y1: 250 },
        ] {
            let buf = DepthBuffer::rasterize(&proj, r);
            let mut depth = vec![0.0f32; r.area()];
            let mut tri = vec![NO_TRIANGLE; r.area()];
            for p in &proj.pieces {
                draw_piece(p, &r, &mut depth, &mut tri);
            }
            assert!(tri.iter().filter(|&&t| t != NO_TRIANGLE).count() > r.area() / 4);
            assert_eq!(buf.triangles(), &tri[..]);
            assert_eq!(buf.depths(), &depth[..]);
        }
    }

    #[test]
    fn near_plane_clipping_keeps_the_part_in_front() {
        // Eye inside the sphere: every triangle crosses or lies beyond the near plane
        // somewhere; the view must still be covered.
        let s = Surface::new(&sphere(1.0, 24, 48));
        let mut c = Camera::new(Vec3::new(0.0, 0.0, 0.2), Vec3::new(0.0, 0.0, -1.0), Vec3::Y, 64, 48);
        c.near = 0.5;
        let proj = ProjectedSurface::new(&s, &c);
        let buf = DepthBuffer::rasterize(&proj, ScreenRect::full(&c));
        assert!(buf.triangles().iter().all(|&t| t != NO_TRIANGLE));
        for y in (0..48).step_by(7) {
            for x in (0..64).step_by(7) {
                let p = buf.unproject(&proj, x, y).unwrap();
                assert!((p.length() - 1.0).abs() < 0.02);
                assert!(c.view_depth(p) >= c.near * 0.999);
            }
        }
    }

    #[test]
    fn rect_covering_clips_to_the_image() {
        let r = ScreenRect::covering(Vec2::new(-5.0, 3.2), Vec2::new(10.0, 1e9), 100, 50);
        assert_eq!(r, ScreenRect { x0: 0, y0: 2, x1: 10, y1: 50 });
        assert!(ScreenRect::covering(Vec2::splat(f32::NAN), Vec2::ONE, 10, 10).is_empty());
    }
}
