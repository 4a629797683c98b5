//! Applying a stroke to an octex, as the paper does (section 4), with normals (section 5).
//!
//! 1. The stroke's dabs give a coverage buffer over a screen rectangle.
//! 2. The surface is rasterized into a depth buffer over that rectangle only; every pixel that
//!    shows a front-facing triangle becomes a *pixel sample*: its model-space point (the
//!    inverse projection of its depth), the triangle's normal, its coverage, and the surface
//!    area it stands for.
//! 3. Each sample gets the Morton key of its lattice point (the octants the tree's lookups
//!    take). The tree is walked top-down with the run of samples that falls in each cell:
//!    the walk groups a run by the next three levels of key digits when it first needs them
//!    (a most-significant-digit radix sort that goes only as deep as the walk), children's
//!    runs are found by binary search, and prefix sums give a run's count, coverage and area:
//!    - a cell with no paint is left alone;
//!    - a cell whose samples all carry the same coverage *and* whose visible samples account
//!      for all of its surface area (nothing of it is hidden, back-facing or outside the
//!      stroke) is painted as a whole: all its samples, and those of its existing descendants;
//!    - otherwise, while the cell is larger than about a pixel on screen, its potential
//!      children that receive paint are created (they inherit its samples) and the walk goes
//!      on in them;
//!    - a cell of about a pixel gets the mean coverage of its samples, composited into the
//!      sample facing their normal (cells holding a thin part group the samples by normal).
//! 4. The tree is pruned (children equal to their parent within an epsilon go) and its
//!    filtered samples are refreshed.
//!
//! Paint never reaches what the camera does not see: only front-facing pixels that win the
//! depth test make samples, and a cell is painted whole only when its visible area is its
//! whole area. The area test has a tolerance for the pixel sampling of the cell's outline
//! (`AREA_TOLERANCE_*`), so slivers hidden behind a silhouette may receive paint meant for
//! the cell around them; thin parts are protected by normal-tagged samples whatever the size.

use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::brush::BrushMode;
use super::morton;
use super::raster::{DepthBuffer, ProjectedSurface};
use super::stroke::{Coverage, Stroke};
use crate::error::{Error, Result};
use crate::geom::Aabb;
use crate::surface::Surface;
use crate::tree::{Limits, NodeId, Octex, RootCube, Value, MAX_DEPTH};

/// The most pixels a paint camera may have (4096 x 4096): bounds the per-pixel buffers of one
/// stroke to about 700 MiB in the worst case (a brush covering the whole image).
pub const MAX_PAINT_PIXELS: usize = 4096 * 4096;

/// Cells are refined while larger than this many pixels on screen (edge length at the depth
/// of their nearest sample): the paper's "approximately the size of a pixel". Smaller values
/// give finer paint and more nodes.
pub const LEAF_PIXELS: f32 = 1.0;

/// Coverages within this of each other count as "the same paint" (well under one 8-bit step).
const COVERAGE_EPSILON: f32 = 1.0 / 1024.0;

/// A cell is painted whole only when at least this many pixels see it: below, the area
/// estimate is too coarse to prove that nothing of the cell is hidden.
const MIN_WHOLE_PIXELS: usize = 16;

/// Area test: visible area >= (1 - tolerance) * cell area, with tolerance
/// `BASE + EDGE / sqrt(pixels)`: the estimate errs by about a pixel row along the cell's
/// outline. Smaller values refine more (more nodes, slower) and leak less.
const AREA_TOLERANCE_BASE: f32 = 0.02;
const AREA_TOLERANCE_EDGE: f32 = 1.0;

/// Grazing pixels stand for at most 1/GRAZING_COS of their frontal area (a lower bound on the
/// area: errs towards refining).
const GRAZING_COS: f32 = 0.05;

/// Rows per parallel chunk when gathering pixel samples.
const GATHER_ROWS: usize = 16;

/// Settings of a painting session. `None` keeps the octex's own value.
///
/// JSON (the `settings` of a paint script): `{"max_depth": 14, "max_nodes": 20000000,
/// "frozen": false, "normal_threshold_deg": 90, "prune_epsilon": 0.002,
/// "prune_epsilon_per_depth": 0}`; every field is optional.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// Deepest level paint may create nodes at (root = 0, at most 20).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_depth: Option<u8>,
    /// Most nodes the tree may hold; refinement stops there (and says so).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_nodes: Option<usize>,
    /// Recolour existing nodes only, never create any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frozen: Option<bool>,
    /// Samples whose normals differ by more than this (degrees) are kept apart.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub normal_threshold_deg: Option<f32>,
    /// Prune children within this of their parent (every component); default 1/512, under
    /// half an 8-bit step, so 8-bit channels prune exactly.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prune_epsilon: Option<f32>,
    /// Added to the epsilon per level of depth (coarse levels keep detail, fine ones merge).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prune_epsilon_per_depth: Option<f32>,
}

/// The default prune epsilon (see [`Settings::prune_epsilon`]).
pub const DEFAULT_PRUNE_EPSILON: f32 = 1.0 / 512.0;

impl Settings {
    /// Checks ranges; messages start with the field's name.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a depth over 20, a zero node limit, a threshold
    /// outside 0..=180 or a negative or non-finite epsilon.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::InvalidParameter(m));
        if let Some(d) = self.max_depth {
            if d > MAX_DEPTH {
                return bad(format!("max_depth: must be at most {MAX_DEPTH}"));
            }
        }
        if self.max_nodes == Some(0) {
            return bad("max_nodes: must be at least 1".into());
        }
        if let Some(t) = self.normal_threshold_deg {
            if !(0.0..=180.0).contains(&t) {
                return bad("normal_threshold_deg: must be between 0 and 180".into());
            }
        }
        for (name, v) in
            [("prune_epsilon", self.prune_epsilon), ("prune_epsilon_per_depth", self.prune_epsilon_per_depth)]
        {
            if let Some(v) = v {
                if !(v >= 0.0 && v.is_finite()) {
                    return bad(format!("{name}: must be a non-negative number"));
                }
            }
        }
        Ok(())
    }

    /// Writes the limits and the normal threshold that are set into `tex`.
    pub fn apply_to(&self, tex: &mut Octex) {
        let l = tex.limits();
        tex.set_limits(Limits {
            max_depth: self.max_depth.unwrap_or(l.max_depth),
            max_nodes: self.max_nodes.unwrap_or(l.max_nodes),
            frozen: self.frozen.unwrap_or(l.frozen),
        });
        if let Some(t) = self.normal_threshold_deg {
            if t != tex.normal_threshold_deg() {
                tex.set_normal_threshold_deg(t);
            }
        }
    }

    /// The prune epsilon for a node at `depth`.
    pub fn prune_epsilon_at(&self, depth: u8) -> f32 {
        self.prune_epsilon.unwrap_or(DEFAULT_PRUNE_EPSILON) + self.prune_epsilon_per_depth.unwrap_or(0.0) * depth as f32
    }

    /// These settings with `other`'s set fields taking precedence.
    pub fn merged(&self, other: &Settings) -> Settings {
        Settings {
            max_depth: other.max_depth.or(self.max_depth),
            max_nodes: other.max_nodes.or(self.max_nodes),
            frozen: other.frozen.or(self.frozen),
            normal_threshold_deg: other.normal_threshold_deg.or(self.normal_threshold_deg),
            prune_epsilon: other.prune_epsilon.or(self.prune_epsilon),
            prune_epsilon_per_depth: other.prune_epsilon_per_depth.or(self.prune_epsilon_per_depth),
        }
    }
}

/// What one stroke did.
#[derive(Debug, Clone, PartialEq)]
pub struct StrokeReport {
    /// Nodes created while refining.
    pub nodes_added: usize,
    /// Nodes removed by the prune after the stroke.
    pub nodes_removed: usize,
    /// Refinement stopped somewhere because of the node limit.
    pub limit_hit: bool,
    /// Refinement stopped somewhere because of the depth limit.
    pub depth_limited: bool,
    /// Refinement was wanted somewhere but the octex is frozen.
    pub frozen_blocked: bool,
    /// Pixels that received paint (visible, front-facing, coverage > 0).
    pub pixels_painted: usize,
    /// Nodes whose samples were composited (some may since have been pruned).
    pub changed_nodes: Vec<NodeId>,
    /// Model-space bounds of every cell that changed ([`Aabb::EMPTY`] when none did).
    pub dirty: Aabb,
    /// Where the time went.
    pub timings: StrokeTimings,
}

/// Wall-clock time of each phase of a stroke (summed over strokes by
/// [`StrokeReport::absorb`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StrokeTimings {
    /// Dabs and the coverage buffer.
    pub coverage: std::time::Duration,
    /// The depth buffer of the stroke's rectangle.
    pub raster: std::time::Duration,
    /// Unprojecting pixels into model-space samples.
    pub gather: std::time::Duration,
    /// The tree walk: refinement and compositing.
    pub walk: std::time::Duration,
    /// Prune and filtered-sample refresh.
    pub prune: std::time::Duration,
}

impl Default for StrokeReport {
    fn default() -> Self {
        StrokeReport {
            nodes_added: 0,
            nodes_removed: 0,
            limit_hit: false,
            depth_limited: false,
            frozen_blocked: false,
            pixels_painted: 0,
            changed_nodes: Vec::new(),
            dirty: Aabb::EMPTY,
            timings: StrokeTimings::default(),
        }
    }
}

impl StrokeReport {
    /// Folds another report into this one (for scripts of many strokes).
    pub fn absorb(&mut self, o: StrokeReport) {
        self.nodes_added += o.nodes_added;
        self.nodes_removed += o.nodes_removed;
        self.limit_hit |= o.limit_hit;
        self.depth_limited |= o.depth_limited;
        self.frozen_blocked |= o.frozen_blocked;
        self.pixels_painted += o.pixels_painted;
        self.changed_nodes.extend(o.changed_nodes);
        self.dirty = self.dirty.union(&o.dirty);
        let (a, b) = (&mut self.timings, o.timings);
        a.coverage += b.coverage;
        a.raster += b.raster;
        a.gather += b.gather;
        a.walk += b.walk;
        a.prune += b.prune;
    }
}

/// Applies `stroke`, seen through `projected`'s camera, to `tex`.
///
/// `settings` are written into the octex first ([`Settings::apply_to`]). The octex's
/// channel named by the brush is composited; other channels are untouched.
///
/// # Errors
/// [`Error::InvalidParameter`] for an invalid stroke, an unknown channel, a colour that does
/// not fit the channel or a camera over [`MAX_PAINT_PIXELS`]; [`Error::Limits`] for a stroke
/// of too many dabs. The octex is unchanged when an error is returned. Reaching the node or
/// depth limit is not an error: refinement stops there and the report says so.
pub fn apply_stroke(
    tex: &mut Octex,
    surface: &Surface,
    projected: &ProjectedSurface,
    stroke: &Stroke,
    settings: &Settings,
) -> Result<StrokeReport> {
    apply_stroke_with(tex, surface, projected, stroke, settings, &mut Scratch::default())
}

/// Per-pixel buffers kept between strokes (coverage, depth, pixel samples), so that a large
/// stroke does not pay the operating system for fresh zeroed pages each time (a full-HD
/// stroke touches about 150 MB). Holds on to the memory of the largest stroke so far.
#[derive(Debug, Default)]
pub struct Scratch {
    coverage: Vec<f32>,
    depth: (Vec<f32>, Vec<u32>),
    src: Vec<Px>,
    dst: Vec<Px>,
    prefix: Prefix,
}

impl Scratch {
    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.coverage.capacity() * 4
            + (self.depth.0.capacity() + self.depth.1.capacity()) * 4
            + (self.src.capacity() + self.dst.capacity()) * std::mem::size_of::<Px>()
            + self.prefix.bytes()
    }
}

/// [`apply_stroke`] with buffers kept in `scratch` between calls.
///
/// # Errors
/// As [`apply_stroke`].
pub fn apply_stroke_with(
    tex: &mut Octex,
    surface: &Surface,
    projected: &ProjectedSurface,
    stroke: &Stroke,
    settings: &Settings,
    scratch: &mut Scratch,
) -> Result<StrokeReport> {
    let cam = *projected.camera();
    cam.validate()?;
    settings.validate()?;
    if cam.width as usize * cam.height as usize > MAX_PAINT_PIXELS {
        return Err(Error::InvalidParameter(format!(
            "camera: at most {MAX_PAINT_PIXELS} pixels may be painted through"
        )));
    }
    let brush = &stroke.brush;
    let channel = tex.channel_index(&brush.channel).ok_or_else(|| {
        let names: Vec<String> = tex.channels().into_iter().map(|c| c.name).collect();
        Error::InvalidParameter(format!(
            "channel: the octex has no channel {:?} (it has {})",
            brush.channel,
            names.join(", ")
        ))
    })?;
    let desc = tex.channel(channel).clone();
    let target = match brush.mode {
        BrushMode::Paint => brush.color.value_for(desc.ty)?,
        BrushMode::Erase => desc.default,
    };
    let dabs = stroke.dabs()?;
    settings.apply_to(tex);

    let mut clock = std::time::Instant::now();
    let mut lap = || {
        let now = std::time::Instant::now();
        let d = now - clock;
        clock = now;
        d
    };
    let coverage = Coverage::from_dabs_reusing(
        &dabs,
        brush.hardness,
        cam.width,
        cam.height,
        std::mem::take(&mut scratch.coverage),
    );
    let mut report = StrokeReport::default();
    report.timings.coverage = lap();
    if coverage.is_empty() {
        scratch.coverage = coverage.into_values();
        return Ok(report);
    }
    let depth = DepthBuffer::rasterize_reusing(projected, coverage.rect(), std::mem::take(&mut scratch.depth));
    report.timings.raster = lap();
    let mut src = std::mem::take(&mut scratch.src);
    gather(projected, surface, &tex.root_cube(), &depth, &coverage, &mut src);
    scratch.depth = depth.into_parts();
    scratch.coverage = coverage.into_values();
    report.timings.gather = lap();
    let (painted, off_cube) =
        src.iter().fold((0, false), |(n, off), q| (n + usize::from(q.coverage > 0.0), off | (q.key == OFF_CUBE)));
    report.pixels_painted = painted;
    if report.pixels_painted == 0 {
        scratch.src = src;
        return Ok(report);
    }
    let mut dst = std::mem::take(&mut scratch.dst);
    // Scratch for the radix passes, which write every element before reading any: what the
    // last stroke left there need not be cleared.
    if dst.len() < src.len() {
        dst.resize(src.len(), Px::default());
    }
    // Samples off the root cube (none in practice) are skipped.
    if off_cube {
        src.retain(|q| q.key != OFF_CUBE);
    }
    let on = src.len();
    // The root always needs its first digits (it is never painted whole but by a stroke that
    // sees all of the model): group them before the prefix sums are taken.
    let (sorted, _) = morton::group(&mut src, &mut dst[..on], &|q: &Px| q.key, KEY_BITS, GROUP_BITS);
    let mut prefix = std::mem::take(&mut scratch.prefix);
    prefix.build(&src);

    let before = tex.node_count();
    let mut walk = Walk {
        tex: &mut *tex,
        surface,
        channel,
        target,
        focal: cam.focal_px(),
        eye: cam.eye,
        view_dir: (cam.target - cam.eye).normalize_or_zero(),
        cos_threshold: 0.0,
        near: cam.near,
        erase: brush.mode == BrushMode::Erase,
        px: &mut src[..on],
        tmp: &mut dst[..on],
        prefix: &mut prefix,
        report: &mut report,
    };
    walk.cos_threshold = walk.tex.normal_threshold_deg().to_radians().cos();
    let root_cell = walk.tex.root_cell();
    let walked = walk.visit(Octex::ROOT, root_cell, 0, on, sorted);
    scratch.src = src;
    scratch.dst = dst;
    scratch.prefix = prefix;
    walked?;
    report.timings.walk = lap();
    report.nodes_added = tex.node_count().saturating_sub(before);
    let s = *settings;
    report.nodes_removed = tex.prune_dirty(&|d| s.prune_epsilon_at(d));
    tex.update_filtered();
    report.timings.prune = lap();
    Ok(report)
}

/// One visible pixel of the stroke, in model space.
#[derive(Debug, Clone, Copy, Default)]
struct Px {
    /// Morton key of its model-space point on the root cube's lattice ([`OFF_CUBE`] off it).
    key: u64,
    /// The triangle seen there; its normal is the surface normal.
    tri: u32,
    coverage: f32,
    /// Surface area this pixel stands for.
    area: f32,
}

/// The key of a pixel sample off the root cube (above every Morton key).
const OFF_CUBE: u64 = u64::MAX;

/// Bits of a Morton key.
const KEY_BITS: u32 = 3 * crate::tree::LATTICE_BITS;

/// Key bits the samples of a cell are grouped by at a time, when the walk first needs them
/// (three levels).
const GROUP_BITS: u32 = 9;

/// Prefix sums over the key-sorted pixel samples: entry `i` sums samples `0..i`.
#[derive(Debug, Default)]
struct Prefix {
    csum: Vec<f64>,
    area: Vec<f64>,
    /// Samples with coverage > 0.
    painted: Vec<u32>,
    /// Samples `j` (0 < j < i) whose coverage differs from sample `j - 1`'s.
    changes: Vec<u32>,
}

impl Prefix {
    fn build(&mut self, px: &[Px]) {
        let n = px.len() + 1;
        for v in [&mut self.csum, &mut self.area] {
            v.clear();
            v.resize(n, 0.0);
        }
        for v in [&mut self.painted, &mut self.changes] {
            v.clear();
            v.resize(n, 0);
        }
        self.rebuild(px, 0, px.len());
    }

    /// Recomputes the entries after samples `a..b` were reordered (entries past `b` then
    /// differ from exact by constants that cancel in every difference of two of them).
    fn rebuild(&mut self, px: &[Px], a: usize, b: usize) {
        let (mut c, mut ar, mut p, mut d) = (self.csum[a], self.area[a], self.painted[a], self.changes[a]);
        let mut prev =
            if a > 0 { px[a - 1].coverage.to_bits() } else { px.first().map_or(0, |q| q.coverage.to_bits()) };
        for (i, q) in px[a..b].iter().enumerate() {
            c += f64::from(q.coverage);
            ar += f64::from(q.area);
            p += u32::from(q.coverage > 0.0);
            let bits = q.coverage.to_bits();
            d += u32::from(bits != prev);
            prev = bits;
            let k = a + i + 1;
            self.csum[k] = c;
            self.area[k] = ar;
            self.painted[k] = p;
            self.changes[k] = d;
        }
    }

    fn bytes(&self) -> usize {
        (self.csum.capacity() + self.area.capacity()) * 8 + (self.painted.capacity() + self.changes.capacity()) * 4
    }

    /// The summary of samples `a..b`.
    #[inline]
    fn summary(&self, a: usize, b: usize) -> Summary {
        Summary {
            count: b - a,
            csum: (self.csum[b] - self.csum[a]) as f32,
            area: (self.area[b] - self.area[a]) as f32,
            painted: (self.painted[b] - self.painted[a]) as usize,
        }
    }

    /// Whether samples `a..b` (not empty) all carry exactly the same coverage.
    #[inline]
    fn exactly_uniform(&self, a: usize, b: usize) -> bool {
        self.changes[b] == self.changes[a + 1]
    }
}

/// Count, coverage and area of a run of pixel samples.
#[derive(Debug, Clone, Copy)]
struct Summary {
    count: usize,
    csum: f32,
    area: f32,
    /// Samples with coverage > 0.
    painted: usize,
}

/// Turns the visible, front-facing pixels of the depth buffer into pixel samples.
fn gather(
    projected: &ProjectedSurface,
    surface: &Surface,
    root: &RootCube,
    depth: &DepthBuffer,
    coverage: &Coverage,
    out: &mut Vec<Px>,
) {
    let cam = projected.camera();
    let rect = depth.rect();
    let crect = coverage.rect();
    let m = *projected.model_from_screen();
    let eye = cam.eye;
    let view_dir = (cam.target - cam.eye).normalize_or_zero();
    let f2 = cam.focal_px() * cam.focal_px();
    let w = rect.width() as usize;
    let visible = |t: u32| t != super::raster::NO_TRIANGLE && projected.front_facing(t);
    let same_rect = rect == crect;
    let lattice = Lattice::new(root);
    let fill = |ci: usize, zs: &[f32], ts: &[u32], out: &mut [Px]| {
        let mut k = 0;
        for (r, (zrow, trow)) in zs.chunks(w).zip(ts.chunks(w)).enumerate() {
            let y = rect.y0 + (ci * GATHER_ROWS + r) as u32;
            let row_start = (ci * GATHER_ROWS + r) * w;
            let qy = y as f32 + 0.5;
            for (i, (&z, &t)) in zrow.iter().zip(trow).enumerate() {
                if !visible(t) {
                    continue;
                }
                let x = rect.x0 + i as u32;
                let c = if same_rect {
                    coverage.values()[row_start + i]
                } else if crect.contains(x, y) {
                    coverage.values()[crect.index(x, y)]
                } else {
                    0.0
                };
                // The paper's z-buffer method: the inverse projection of the pixel's depth.
                let p = super::camera::Camera::unproject_with(&m, Vec3::new(x as f32 + 0.5, qy, z));
                let to_eye = eye - p;
                let zv = view_dir.dot(-to_eye);
                let facing = surface.normal(t).dot(to_eye).abs().max(GRAZING_COS * to_eye.length());
                let key = lattice.key(p);
                out[k] = Px { key, tri: t, coverage: c, area: zv * zv * zv / (f2 * facing) };
                k += 1;
            }
        }
    };
    let chunk = w * GATHER_ROWS;
    let counts: Vec<usize> =
        depth.triangles().chunks(chunk).map(|ts| ts.iter().filter(|&&t| visible(t)).count()).collect();
    let total: usize = counts.iter().sum();
    out.clear();
    out.resize(total, Px::default());
    let mut pieces: Vec<&mut [Px]> = Vec::with_capacity(counts.len());
    let mut rest = out.as_mut_slice();
    for &n in &counts {
        let (piece, tail) = rest.split_at_mut(n);
        pieces.push(piece);
        rest = tail;
    }
    let jobs = depth.depths().chunks(chunk).zip(depth.triangles().chunks(chunk)).zip(pieces).enumerate();
    if rect.area() >= 64 * 1024 {
        jobs.collect::<Vec<_>>().into_par_iter().for_each(|(ci, ((zs, ts), piece))| fill(ci, zs, ts, piece));
    } else {
        jobs.for_each(|(ci, ((zs, ts), piece))| fill(ci, zs, ts, piece));
    }
}

/// [`RootCube::lattice`] with its scale computed once, and the Morton key of the point.
struct Lattice {
    origin: Vec3,
    scale: f32,
}

impl Lattice {
    const SCALE: f32 = (1u32 << crate::tree::LATTICE_BITS) as f32;

    fn new(root: &RootCube) -> Lattice {
        Lattice { origin: root.origin, scale: Self::SCALE / root.size }
    }

    /// The key of `p`'s lattice point ([`OFF_CUBE`] off the cube): the same arithmetic as
    /// [`RootCube::lattice`].
    #[inline]
    fn key(&self, p: Vec3) -> u64 {
        let f = (p - self.origin) * self.scale;
        if !(f.cmpge(Vec3::ZERO).all() && f.cmple(Vec3::splat(Self::SCALE)).all()) {
            return OFF_CUBE;
        }
        let m = (1u32 << crate::tree::LATTICE_BITS) - 1;
        morton::encode([(f.x as u32).min(m), (f.y as u32).min(m), (f.z as u32).min(m)])
    }
}

struct Walk<'a> {
    tex: &'a mut Octex,
    surface: &'a Surface,
    channel: usize,
    target: Value,
    focal: f32,
    eye: Vec3,
    view_dir: Vec3,
    cos_threshold: f32,
    near: f32,
    /// Erasing: a cell smaller than a pixel takes the strongest eraser coverage among its
    /// pixels rather than their mean, so that erasing a stroke with the same brush leaves no
    /// tinted fringe (and the tree shrinks back).
    erase: bool,
    /// The pixel samples on the root cube; those of a cell the walk reaches are grouped by
    /// key as far as it needs (a radix sort driven by the walk).
    px: &'a mut [Px],
    tmp: &'a mut [Px],
    prefix: &'a mut Prefix,
    report: &'a mut StrokeReport,
}

#[inline]
fn lerp(v: Value, t: Value, c: f32) -> Value {
    if c >= 1.0 {
        return t;
    }
    let k = 1.0 - c;
    [v[0] * k + t[0] * c, v[1] * k + t[1] * c, v[2] * k + t[2] * c, v[3] * k + t[3] * c]
}

impl Walk<'_> {
    /// The coverage of samples `a..b` (at least one) when they all carry the same paint
    /// (within [`COVERAGE_EPSILON`]): their mean.
    fn uniform(&self, a: usize, b: usize, s: &Summary) -> Option<f32> {
        let px = &self.px[a..b];
        if self.prefix.exactly_uniform(a, b) {
            return Some(px[0].coverage);
        }
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for q in px {
            lo = lo.min(q.coverage);
            hi = hi.max(q.coverage);
            if hi - lo > COVERAGE_EPSILON {
                return None;
            }
        }
        Some(s.csum / s.count as f32)
    }

    /// Where each octant's run of samples starts within `a..b`, the run of a node at `depth`
    /// (and where the last ends).
    fn runs(&self, a: usize, b: usize, depth: u8) -> [usize; 9] {
        let sh = morton::shift(u32::from(depth));
        let px = &self.px[a..b];
        let mut r = [a; 9];
        r[8] = b;
        for o in 1..8 {
            r[o] = a + px.partition_point(|q| ((q.key >> sh) & 7) < o as u64);
        }
        r
    }

    /// Makes samples `a..b`, grouped by the key bits from `sorted` up, grouped by the octant
    /// digit below a node at `depth` too; returns the bit they are grouped from now.
    fn group(&mut self, a: usize, b: usize, depth: u8, sorted: u32) -> u32 {
        if sorted <= morton::shift(u32::from(depth)) {
            return sorted;
        }
        let key = |q: &Px| q.key;
        let (now, moved) = morton::group(&mut self.px[a..b], &mut self.tmp[a..b], &key, sorted, GROUP_BITS);
        if moved {
            self.prefix.rebuild(self.px, a, b);
        }
        now
    }

    /// Visits `node` with its pixel samples `a..b`, grouped by key from bit `sorted` up.
    fn visit(&mut self, node: NodeId, cell: Aabb, a: usize, b: usize, sorted: u32) -> Result<()> {
        let s = self.prefix.summary(a, b);
        if s.count == 0 || s.painted == 0 {
            return Ok(());
        }
        if s.count >= MIN_WHOLE_PIXELS {
            if let Some(c) = self.uniform(a, b, &s) {
                let tol = AREA_TOLERANCE_BASE + AREA_TOLERANCE_EDGE / (s.count as f32).sqrt();
                if s.area >= self.tex.node_area(node) * (1.0 - tol) {
                    return self.paint_whole(node, cell, a, b, sorted, c, None);
                }
            }
        }
        let cell_px = self.cell_px(&cell);
        let refine = cell_px > LEAF_PIXELS;
        if !refine && self.tex.is_leaf(node) {
            let px = std::mem::take(&mut self.px);
            self.composite_pixels(node, &cell, &[&px[a..b]]);
            self.px = px;
            return Ok(());
        }
        let sorted = self.group(a, b, self.tex.depth(node), sorted);
        let runs = self.runs(a, b, self.tex.depth(node));
        let painted_mask = (0..8).fold(0u8, |m, o| {
            if self.prefix.painted[runs[o + 1]] > self.prefix.painted[runs[o]] {
                m | 1 << o
            } else {
                m
            }
        });
        let mut grown = false;
        if refine {
            let missing = painted_mask & !self.tex.child_mask(node);
            if missing == 0 {
                grown = true;
            } else {
                let limits = self.tex.limits();
                if limits.frozen {
                    self.report.frozen_blocked = true;
                } else if self.tex.depth(node) >= limits.max_depth {
                    self.report.depth_limited = true;
                } else if self.tex.touch_children_masked(node, &cell, self.surface, missing)? {
                    // New children inherit the node's samples: nothing looks different yet,
                    // so the dirty region grows only where paint is composited.
                    grown = true;
                } else {
                    self.report.limit_hit = true;
                }
            }
        }
        // The node's own sample stands for its missing children.
        let has_own = self.tex.is_leaf(node) || self.tex.potential_mask(node) & !self.tex.child_mask(node) != 0;
        let px = std::mem::take(&mut self.px);
        if has_own && cell_px <= 2.0 * LEAF_PIXELS && s.painted == s.count {
            // The missing children are sub-pixel: pixel centres may miss them (a steep strip
            // of surface between two pixel centres), but the pixels around them hold their
            // paint, as the paper's "paint in the area the node covers" has it. Only where
            // every pixel of the node is painted: at the brush's edge this would spread paint
            // a pixel or two beyond it.
            self.composite_pixels(node, &cell, &[&px[a..b]]);
        } else if has_own && !grown {
            // Growth was blocked: paint that falls where no child exists goes to the node's
            // own sample. (After a successful split such pixels lie in no potential child,
            // a rounding at a cell face, and are dropped.)
            let orphans: Vec<&[Px]> = (0..8)
                .filter(|&o| painted_mask & (1 << o) != 0 && self.tex.probe_child(node, o).is_none())
                .map(|o| &px[runs[o]..runs[o + 1]])
                .collect();
            if !orphans.is_empty() {
                self.composite_pixels(node, &cell, &orphans);
            }
        }
        self.px = px;
        for o in 0..8 {
            if painted_mask & (1 << o) == 0 {
                continue;
            }
            if let Some(child) = self.tex.probe_child(node, o) {
                self.visit(child, cell.octant(o), runs[o], runs[o + 1], sorted)?;
            }
        }
        Ok(())
    }

    /// Paints a node (samples `a..b`, grouped by key from bit `sorted` up) and all its
    /// existing descendants with coverage `c`. `n_parent` is the normal used for cells that
    /// no pixel sees (`None` at the top).
    #[allow(clippy::too_many_arguments)]
    fn paint_whole(
        &mut self,
        node: NodeId,
        cell: Aabb,
        a: usize,
        b: usize,
        sorted: u32,
        c: f32,
        n_parent: Option<Vec3>,
    ) -> Result<()> {
        let px = std::mem::take(&mut self.px);
        let src = &px[a..b];
        let has_own = self.tex.is_leaf(node) || self.tex.potential_mask(node) & !self.tex.child_mask(node) != 0;
        let n = if src.is_empty() { n_parent } else { Some(self.mean_normal(src)) };
        if has_own && c > 0.0 {
            let (t, ch) = (self.target, self.channel);
            if self.tex.is_mixed(node) {
                // A thin part: paint only the samples facing the painted side.
                self.composite_groups(node, &[src], n.map(|n| (n, c)));
            } else {
                self.tex.composite(node, None, ch, |v| lerp(v, t, c));
                self.report.changed_nodes.push(node);
            }
            self.report.dirty = self.report.dirty.union(&cell);
        }
        self.px = px;
        if self.tex.is_leaf(node) {
            return Ok(());
        }
        let sorted = self.group(a, b, self.tex.depth(node), sorted);
        let runs = self.runs(a, b, self.tex.depth(node));
        let kids: Vec<(usize, NodeId)> = self.tex.children(node).collect();
        for (o, child) in kids {
            self.paint_whole(child, cell.octant(o), runs[o], runs[o + 1], sorted, c, n)?;
        }
        Ok(())
    }

    /// The cell's edge in pixels at the depth of its nearest corner (a bound on its size on
    /// screen near the pixels that see it).
    fn cell_px(&self, cell: &Aabb) -> f32 {
        let e = cell.extent();
        let mut near = f32::INFINITY;
        for o in 0..8 {
            let corner = cell.min + Vec3::new((o & 1) as f32 * e.x, ((o >> 1) & 1) as f32 * e.y, (o >> 2) as f32 * e.z);
            near = near.min(self.view_dir.dot(corner - self.eye));
        }
        e.x * self.focal / near.max(self.near)
    }

    fn mean_normal(&self, pix: &[Px]) -> Vec3 {
        pix.iter().fold(Vec3::ZERO, |a, q| a + self.surface.normal(q.tri)).try_normalize().unwrap_or(Vec3::Z)
    }

    /// Composites the mean coverage of `runs` into the node's samples facing their normals.
    fn composite_pixels(&mut self, node: NodeId, cell: &Aabb, runs: &[&[Px]]) {
        self.composite_groups(node, runs, None);
        self.report.dirty = self.report.dirty.union(cell);
    }

    /// Groups samples by normal (one group unless the node holds a thin part) and composites
    /// each group's mean coverage (maximum when erasing) with its mean normal. `fallback`
    /// (normal, coverage) is used when `runs` hold no sample (whole painting of a cell no
    /// pixel sees).
    fn composite_groups(&mut self, node: NodeId, runs: &[&[Px]], fallback: Option<(Vec3, f32)>) {
        const MAX_GROUPS: usize = 6;
        let mixed = self.tex.is_mixed(node);
        // (seed normal, sum of normals, coverage sum or max, count)
        let mut groups: Vec<(Vec3, Vec3, f32, usize)> = Vec::new();
        let erase = self.erase;
        let add = |g: &mut (Vec3, Vec3, f32, usize), n: Vec3, c: f32| {
            g.1 += n;
            g.2 = if erase { g.2.max(c) } else { g.2 + c };
            g.3 += 1;
        };
        for q in runs.iter().flat_map(|r| r.iter()) {
            let n = self.surface.normal(q.tri);
            let g = if !mixed {
                (!groups.is_empty()).then_some(0)
            } else {
                groups.iter().position(|g| g.0.dot(n) >= self.cos_threshold)
            };
            match g {
                Some(i) => add(&mut groups[i], n, q.coverage),
                None if groups.len() < MAX_GROUPS => groups.push((n, n, q.coverage, 1)),
                None => {
                    let i = (0..groups.len())
                        .max_by(|&a, &b| groups[a].0.dot(n).total_cmp(&groups[b].0.dot(n)))
                        .unwrap_or(0);
                    add(&mut groups[i], n, q.coverage);
                }
            }
        }
        if groups.is_empty() {
            if let Some((n, c)) = fallback {
                groups.push((n, n, c, 0));
            }
        }
        let (t, ch) = (self.target, self.channel);
        for (seed, sum_n, sum_c, count) in groups {
            let c = if count == 0 || self.erase { sum_c } else { sum_c / count as f32 };
            if c <= 0.0 {
                continue;
            }
            let n = sum_n.try_normalize().unwrap_or(seed);
            self.tex.composite(node, Some(n), ch, |v| lerp(v, t, c));
        }
        self.report.changed_nodes.push(node);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lattice_keys_agree_with_the_root_cube() {
        let root = RootCube { origin: Vec3::new(-0.53, -0.51, -0.49), size: 1.06 };
        let l = Lattice::new(&root);
        let mut x = 7u64;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 40) as f32 / (1u64 << 24) as f32 * 1.2 - 0.6
        };
        let mut pts: Vec<Vec3> = (0..20000).map(|_| Vec3::new(next(), next(), next())).collect();
        pts.extend([root.origin, root.origin + Vec3::splat(root.size), root.origin - Vec3::splat(1e-7)]);
        for p in pts {
            assert_eq!(l.key(p), root.lattice(p).map_or(OFF_CUBE, morton::encode), "{p}");
        }
    }

    #[test]
    fn settings_keep_unset_values_and_validate() {
        let s: Settings = serde_json::from_str(r#"{"max_depth": 9}"#).unwrap();
        assert_eq!(s.max_depth, Some(9));
        assert_eq!(s.frozen, None);
        assert!(serde_json::from_str::<Settings>(r#"{"depth": 9}"#).is_err());
        assert!(Settings { max_depth: Some(30), ..Settings::default() }.validate().is_err());
        assert!(Settings { prune_epsilon: Some(-1.0), ..Settings::default() }.validate().is_err());
        let d = Settings { prune_epsilon_per_depth: Some(0.01), ..Settings::default() };
        assert!((d.prune_epsilon_at(10) - (DEFAULT_PRUNE_EPSILON + 0.1)).abs() < 1e-6);
    }

    #[test]
    fn lerp_reaches_the_target_exactly() {
        let v = [0.3, 0.2, 0.1, 1.0];
        assert_eq!(lerp(v, [1.0, 1.0, 1.0, 1.0], 1.0), [1.0; 4]);
        assert_eq!(lerp(v, [1.0; 4], 0.0), v);
    }
}
