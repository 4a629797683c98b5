//! Applying a stroke to an octex, as the paper does (section 4), with normals (section 5).
//!
//! 1. The stroke's dabs give a coverage buffer over a screen rectangle.
//! 2. The surface is rasterized into a depth buffer over that rectangle only; every pixel that
//!    shows a front-facing triangle becomes a *pixel sample*: its model-space point (the
//!    inverse projection of its depth), the triangle's normal, its coverage, and the surface
//!    area it stands for.
//! 3. The tree is walked top-down, level by level, with the run of samples that falls in each
//!    cell (see `paint/walk.rs`): cells whose paint varies are refined down to about a
//!    pixel on screen, cells painted evenly and seen whole are painted whole, and the paint
//!    is composited into the samples facing the surface normal.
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
use super::stroke::{stroke_work, Coverage, Stroke};
use super::walk::{Images, Parallel, Px, Slicing, Walk};
use crate::error::{Error, Result};
use crate::geom::Aabb;
use crate::surface::Surface;
use crate::tree::{Limits, NodeId, Octex, RootCube, MAX_DEPTH};

/// The most pixels a paint camera may have (4096 x 4096): bounds the per-pixel buffers of one
/// stroke ([`PAINT_BYTES_PER_PIXEL`]) to about 1.2 GiB in the worst case, a brush covering
/// the whole image (a full-HD view: about 150 MB). Within that, the memory budget
/// ([`crate::memory`]) decides.
pub const MAX_PAINT_PIXELS: usize = 4096 * 4096;

/// Bytes of per-pixel buffers a stroke uses, at most, per pixel of the rectangle its paint
/// covers: coverage 4, depth 8, two pixel-sample buffers of 16 and the walk's group sums at
/// most 32. Checked against the memory budget before any is allocated.
pub const PAINT_BYTES_PER_PIXEL: u64 = 4 + 8 + 2 * 16 + 32;

/// Bytes of memory one node that paint creates is counted for: its slot (node, area,
/// normal code, a value and a filtered value per channel) three times over, for the free
/// slots of the potential children created beside it, the pages they fill and the dirty
/// marks. On the safe side: a soft full-view stroke on the sphere (25 M nodes made, one
/// 8-bit RGB channel: 69 bytes counted) measured about 51 bytes a node.
fn bytes_per_new_node(tex: &Octex) -> u64 {
    3 * (std::mem::size_of::<crate::tree::Node>() as u64 + 4 + 1 + 2 * tex.record_bytes() as u64)
}

/// The memory a stroke whose paint covers `pixels` pixels needs before it creates a node:
/// the tree and the per-pixel buffers (those `scratch` already holds when larger); checked
/// against the memory budget. Returns the most nodes the stroke may create within it.
///
/// # Errors
/// [`Error::OutOfMemory`] when the tree and the buffers alone are over the budget.
fn stroke_memory(tex: &Octex, pixels: usize, scratch: &Scratch) -> Result<usize> {
    let budget = crate::memory::max_memory();
    let tree = tex.memory().total() as u64;
    let buffers = (pixels as u64).saturating_mul(PAINT_BYTES_PER_PIXEL).max(scratch.bytes() as u64);
    let needed = tree.saturating_add(buffers);
    if needed > budget {
        return Err(Error::OutOfMemory {
            what: format!(
                "stroke: the tree ({}) and the per-pixel buffers of {pixels} pixels ({})",
                crate::memory::human_bytes(tree),
                crate::memory::human_bytes(buffers)
            ),
            needed,
            budget: Some(budget),
        });
    }
    Ok(usize::try_from((budget - needed) / bytes_per_new_node(tex)).unwrap_or(usize::MAX))
}

/// Cells are refined while larger than this many pixels on screen (edge length at the depth
/// of their nearest sample): the paper's "approximately the size of a pixel". Smaller values
/// give finer paint and more nodes.
pub const LEAF_PIXELS: f32 = 1.0;

/// Grazing pixels stand for at most 1/GRAZING_COS of their frontal area (a lower bound on the
/// area: errs towards refining).
const GRAZING_COS: f32 = 0.05;

/// Rows per parallel chunk when gathering pixel samples.
const GATHER_ROWS: usize = 16;

/// Settings of a painting session. `None` keeps the octex's own value.
///
/// JSON (the `settings` of a paint script): `{"max_depth": 14, "max_nodes": 20000000,
/// "frozen": false, "normal_threshold_deg": 90, "prune_epsilon": 0,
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
    /// Prune children within this of their parent, in each channel's own unit
    /// ([`within_epsilon`](crate::tree::within_epsilon)): absolute on 8-bit channels
    /// (`1/255` merges neighbouring steps), relative on half and float channels (`0.001`
    /// merges values a thousandth apart). Default 0: lossless, children go only when their
    /// stored samples equal their parent's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prune_epsilon: Option<f32>,
    /// Added to the epsilon per level of depth (coarse levels keep detail, fine ones merge).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prune_epsilon_per_depth: Option<f32>,
}

/// The default prune epsilon (see [`Settings::prune_epsilon`]): lossless.
pub const DEFAULT_PRUNE_EPSILON: f32 = 0.0;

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
/// of too many dabs or past the work budget ([`MAX_STROKE_WORK`](super::MAX_STROKE_WORK),
/// checked before anything is painted); [`Error::OutOfMemory`] when the tree and the
/// stroke's per-pixel buffers are over the memory budget ([`crate::memory`], checked before
/// they are allocated). The octex is unchanged when one of these is returned. Reaching the
/// node or depth limit is not an error: refinement stops there and the report says so. But
/// when the nodes the stroke creates would take the tree past the memory budget, refinement
/// stops there and the stroke fails with [`Error::OutOfMemory`]: the octex then holds part
/// of the stroke ([`Session`](super::Session) puts the tree back as it was).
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
    pub(super) coverage: Vec<f32>,
    depth: (Vec<f32>, Vec<u32>),
    src: Vec<Px>,
    dst: Vec<Px>,
}

impl Scratch {
    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.coverage.capacity() * 4
            + (self.depth.0.capacity() + self.depth.1.capacity()) * 4
            + (self.src.capacity() + self.dst.capacity()) * std::mem::size_of::<Px>()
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
    apply_stroke_walking(tex, surface, projected, stroke, settings, scratch, Parallel::Auto, Slicing::default(), true)
}

/// [`apply_stroke_with`], choosing when the walk plans on all cores and whether it folds
/// subtrees painted whole with the prune (`fold`; tests compare both).
#[allow(clippy::too_many_arguments)]
fn apply_stroke_walking(
    tex: &mut Octex,
    surface: &Surface,
    projected: &ProjectedSurface,
    stroke: &Stroke,
    settings: &Settings,
    scratch: &mut Scratch,
    parallel: Parallel,
    slicing: Slicing,
    fold: bool,
) -> Result<StrokeReport> {
    let cam = *projected.camera();
    check_camera_and_settings(&cam, settings)?;
    if stroke.mirror.is_some() || !stroke.pieces.is_empty() {
        return Err(Error::InvalidParameter(
            "mirror, pieces: a mirrored or live stroke is applied by paint::Session".into(),
        ));
    }
    let brush = &stroke.brush;
    paint_target(tex, brush)?;
    let dabs = stroke.dabs()?;
    stroke_work(&dabs, stroke.points.len(), cam.width, cam.height, 0)?;
    stroke_memory(tex, Coverage::rect_of(&dabs, cam.width, cam.height).area(), scratch)?;
    let clock = std::time::Instant::now();
    let coverage = Coverage::from_dabs_reusing(
        &dabs,
        brush.hardness,
        cam.width,
        cam.height,
        std::mem::take(&mut scratch.coverage),
    );
    let took = clock.elapsed();
    let mut report =
        apply_coverage_walking(tex, surface, projected, brush, coverage, settings, scratch, parallel, slicing, fold)?;
    report.timings.coverage += took;
    Ok(report)
}

fn check_camera_and_settings(cam: &super::camera::Camera, settings: &Settings) -> Result<()> {
    cam.validate()?;
    settings.validate()?;
    if cam.width as usize * cam.height as usize > MAX_PAINT_PIXELS {
        return Err(Error::InvalidParameter(format!(
            "camera: at most {MAX_PAINT_PIXELS} pixels may be painted through"
        )));
    }
    Ok(())
}

/// The channel `brush` paints and the value it moves samples towards.
pub(crate) fn paint_target(tex: &Octex, brush: &super::brush::Brush) -> Result<(usize, crate::tree::Value)> {
    let channel = tex.channel_index(&brush.channel).ok_or_else(|| {
        let names: Vec<String> = tex.channels().into_iter().map(|c| c.name).collect();
        Error::InvalidParameter(format!(
            "channel: the octex has no channel {:?} (it has {})",
            brush.channel,
            names.join(", ")
        ))
    })?;
    let desc = tex.channel(channel);
    let target = match brush.mode {
        BrushMode::Paint => brush.color.value_for(desc.ty)?,
        BrushMode::Erase => desc.default,
    };
    Ok((channel, target))
}

/// Composites `brush` with a per-pixel strength the caller computed (`coverage`, over a
/// rectangle of `projected`'s image), as [`apply_stroke_with`] does with the coverage of a
/// stroke's dabs: the hook of live strokes, which composite only the increase of coverage
/// that each new piece of a stroke brings. The buffer goes back to `scratch`.
///
/// # Errors
/// As [`apply_stroke`] (camera, settings, channel and colour); the octex is unchanged then.
pub fn apply_coverage_with(
    tex: &mut Octex,
    surface: &Surface,
    projected: &ProjectedSurface,
    brush: &super::brush::Brush,
    coverage: Coverage,
    settings: &Settings,
    scratch: &mut Scratch,
) -> Result<StrokeReport> {
    apply_coverage_walking(
        tex,
        surface,
        projected,
        brush,
        coverage,
        settings,
        scratch,
        Parallel::Auto,
        Slicing::default(),
        true,
    )
}

#[allow(clippy::too_many_arguments)]
fn apply_coverage_walking(
    tex: &mut Octex,
    surface: &Surface,
    projected: &ProjectedSurface,
    brush: &super::brush::Brush,
    coverage: Coverage,
    settings: &Settings,
    scratch: &mut Scratch,
    parallel: Parallel,
    slicing: Slicing,
    fold: bool,
) -> Result<StrokeReport> {
    let cam = *projected.camera();
    let (channel, target) = match check_camera_and_settings(&cam, settings).and_then(|()| paint_target(tex, brush)) {
        Ok(t) => t,
        Err(e) => {
            scratch.coverage = coverage.into_values();
            return Err(e);
        }
    };
    let headroom = match stroke_memory(tex, coverage.rect().area(), scratch) {
        Ok(h) => h,
        Err(e) => {
            scratch.coverage = coverage.into_values();
            return Err(e);
        }
    };
    settings.apply_to(tex);

    let mut clock = std::time::Instant::now();
    let mut lap = || {
        let now = std::time::Instant::now();
        let d = now - clock;
        clock = now;
        d
    };
    let mut report = StrokeReport::default();
    if coverage.is_empty() {
        scratch.coverage = coverage.into_values();
        return Ok(report);
    }
    let depth = DepthBuffer::rasterize_reusing(projected, coverage.rect(), std::mem::take(&mut scratch.depth));
    report.timings.raster = lap();
    let mut src = std::mem::take(&mut scratch.src);
    if let Err(e) = gather(projected, surface, &tex.root_cube(), &depth, &coverage, &mut src) {
        scratch.depth = depth.into_parts();
        scratch.coverage = coverage.into_values();
        return Err(e);
    }
    report.timings.gather = lap();
    let (painted, off_cube) =
        src.iter().fold((0, false), |(n, off), q| (n + usize::from(q.painted()), off | (q.key == OFF_CUBE)));
    report.pixels_painted = painted;
    if report.pixels_painted == 0 {
        scratch.src = src;
        scratch.depth = depth.into_parts();
        scratch.coverage = coverage.into_values();
        return Ok(report);
    }
    let mut dst = std::mem::take(&mut scratch.dst);
    // Scratch for the grouping passes, which write every element before reading any: what
    // the last stroke left there need not be cleared.
    if let Err(e) = crate::memory::try_grow(&mut dst, src.len(), Px::default(), "stroke: pixel samples") {
        scratch.src = src;
        scratch.depth = depth.into_parts();
        scratch.coverage = coverage.into_values();
        return Err(e);
    }
    // Samples off the root cube (none in practice) are skipped.
    if off_cube {
        src.retain(|q| q.key != OFF_CUBE);
    }
    let on = src.len();
    let before = tex.node_count();
    // The nodes the stroke may create within the memory budget: the tree's node limit is
    // lowered to that for the walk (and put back after it), and reaching it ends the walk.
    let limits = tex.limits();
    let memory_cap = before.saturating_add(headroom);
    let memory_bound = memory_cap < limits.max_nodes;
    let per_node = bytes_per_new_node(tex);
    let over_budget = || {
        let budget = crate::memory::max_memory();
        Error::OutOfMemory {
            what: format!(
                "stroke: the tree, its per-pixel buffers and more than {headroom} new nodes \
                 ({per_node} bytes each; refine less: a harder brush, a lower max_depth or max_nodes)"
            ),
            needed: budget.saturating_add(per_node),
            budget: Some(budget),
        }
    };
    let walk = Walk {
        surface,
        channel,
        target,
        focal: cam.focal_px(),
        eye: cam.eye,
        view_dir: (cam.target - cam.eye).normalize_or_zero(),
        near: cam.near,
        erase: brush.mode == BrushMode::Erase,
        cos_threshold: tex.normal_threshold_deg().to_radians().cos(),
        parallel,
        slicing,
        images: Images { projected, depth: &depth, coverage: &coverage },
        fail_at_node_limit: if memory_bound { Some(&over_budget) } else { None },
        // The fold works out a lossless prune's outcome (records compared byte for byte).
        fold: fold
            && tex.record_bytes() <= super::walk::FOLD_RECORD
            && (0..=crate::tree::MAX_DEPTH).all(|d| settings.prune_epsilon_at(d) <= 0.0),
    };
    if memory_bound {
        tex.set_limits(Limits { max_nodes: memory_cap, ..limits });
    }
    let mut collapsed = crate::tree::Collapsed::default();
    let walked = walk.run(tex, &mut src[..on], &mut dst[..on], &mut report, &mut collapsed);
    tex.set_limits(limits);
    scratch.src = src;
    scratch.dst = dst;
    scratch.depth = depth.into_parts();
    scratch.coverage = coverage.into_values();
    if walked.is_err() {
        // No prune follows: free what the walk collapsed.
        tex.release_all_collapsed(&mut collapsed);
    }
    walked?;
    report.timings.walk = lap();
    report.nodes_added = tex.node_count().saturating_sub(before);
    let s = *settings;
    report.nodes_removed = tex.prune_dirty_collapsed(&|d| s.prune_epsilon_at(d), &mut collapsed);
    tex.update_filtered_on(surface);
    report.timings.prune = lap();
    Ok(report)
}

/// The key of a pixel sample off the root cube (above every Morton key).
const OFF_CUBE: u64 = u64::MAX;

/// Turns the visible, front-facing pixels of the depth buffer into pixel samples.
fn gather(
    projected: &ProjectedSurface,
    surface: &Surface,
    root: &RootCube,
    depth: &DepthBuffer,
    coverage: &Coverage,
    out: &mut Vec<Px>,
) -> Result<()> {
    let cam = projected.camera();
    let rect = depth.rect();
    let crect = coverage.rect();
    let rays = Rays::new(cam);
    let (eye, near) = (cam.eye, cam.near);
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
            let row_ray = rays.a + rays.c * (y as f32 + 0.5);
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
                // The paper's z-buffer method: the pixel's ray at the view depth its depth
                // value stands for (z = near / view depth). The pixel stands for the area
                // zv^2 / (f^2 cos) of surface, cos the (clamped) cosine between the normal
                // and the ray: both from one division.
                let ray = row_ray + rays.b * (x as f32 + 0.5);
                let nr = surface.normal(t).dot(ray).abs();
                let rr = ray.length_squared();
                let m = if nr * nr >= GRAZING_COS * GRAZING_COS * rr { nr } else { GRAZING_COS * rr.sqrt() };
                let zv = near / z;
                let area = zv * zv / (f2 * m);
                let key = lattice.key(eye + ray * zv);
                out[k] = Px::new(key, t, c, area);
                k += 1;
            }
        }
    };
    let chunk = w * GATHER_ROWS;
    let counts: Vec<usize> =
        depth.triangles().chunks(chunk).map(|ts| ts.iter().filter(|&&t| visible(t)).count()).collect();
    let total: usize = counts.iter().sum();
    // Every sample is written below: only grow the buffer (zeroing 32 MB of a full view
    // each stroke would cost more than the unprojection).
    crate::memory::try_grow(out, total, Px::default(), "stroke: pixel samples")?;
    out.truncate(total);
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
    Ok(())
}

/// The rays through the pixels of a camera scaled to unit view depth, `a + x b + y c` at
/// screen position `(x, y)`: the point at view depth `zv` seen there is `eye + zv ray`.
struct Rays {
    a: Vec3,
    b: Vec3,
    c: Vec3,
}

impl Rays {
    /// The points at view depth 1 (depth value `near`) of the image's corners, relative to
    /// the eye (differences over the whole image keep the steps precise). They come from the
    /// camera's rotation alone, in double precision: unprojecting through the full
    /// `model_from_screen` in f32 puts them next to the eye, and an eye 3e5 units from the
    /// origin has an f32 spacing of 0.03 there, a ray error of a few percent (tens of
    /// pixels at the model).
    fn new(cam: &super::camera::Camera) -> Rays {
        let view = glam::DMat4::look_at_rh(glam::DVec3::ZERO, (cam.target - cam.eye).as_dvec3(), cam.up.as_dvec3());
        let m = (cam.viewport().as_dmat4() * cam.proj().as_dmat4() * view).inverse();
        let at = |x: f64, y: f64| {
            let p = m * glam::DVec4::new(x, y, f64::from(cam.near), 1.0);
            p.truncate() / p.w
        };
        let (w, h) = (f64::from(cam.width), f64::from(cam.height));
        let a = at(0.0, 0.0);
        Rays { a: a.as_vec3(), b: ((at(w, 0.0) - a) / w).as_vec3(), c: ((at(0.0, h) - a) / h).as_vec3() }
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
    fn pixel_rays_agree_with_the_inverse_projection() {
        let cam = super::super::Camera::new(Vec3::new(0.3, 0.4, 2.5), Vec3::new(0.0, 0.1, 0.0), Vec3::Y, 640, 480);
        let m = cam.model_from_screen();
        let rays = Rays::new(&cam);
        for (x, y, z) in [(0.5, 0.5, 0.004), (320.5, 240.5, 0.01), (639.5, 10.5, 0.002), (77.5, 479.5, 0.007)] {
            let want = super::super::Camera::unproject_with(&m, Vec3::new(x, y, z));
            let zv = cam.near / z;
            let got = cam.eye + (rays.a + rays.b * x + rays.c * y) * zv;
            assert!((got - want).length() < 1e-5 * (1.0 + want.length()), "{x} {y}: {got} vs {want}");
            assert!((cam.view_depth(want) - zv).abs() < 1e-4 * zv);
        }
    }

    /// Far from the origin (a model 1e5 units across, 3e5 away) the rays still point where
    /// the pinhole model says: checked against rays built from the camera's basis and focal
    /// length in f64, not from any matrix.
    #[test]
    fn pixel_rays_are_exact_far_from_the_origin() {
        for (eye, target, near) in [
            (Vec3::new(3.0e5, -2.0e5, 3.6e5), Vec3::new(3.0e5, -2.0e5, 1.5e5), 209.0),
            (Vec3::new(-4.1e5, 2.2e5, 1.0e5), Vec3::new(-2.0e5, 2.0e5, 1.1e5), 0.5),
            (Vec3::new(3.001, -2.0, 1.52), Vec3::new(3.0, -2.0, 1.5), 1e-5),
        ] {
            let cam = super::super::Camera { near, ..super::super::Camera::new(eye, target, Vec3::Y, 1000, 700) };
            let rays = Rays::new(&cam);
            let f = (target - eye).as_dvec3().normalize();
            let r = f.cross(glam::DVec3::Y).normalize();
            let u = r.cross(f);
            let focal = 0.5 * 700.0 / (0.5 * f64::from(cam.fov_y).to_radians()).tan();
            for (x, y) in [(0.0, 0.0), (500.5, 350.5), (999.5, 3.5), (17.25, 699.75)] {
                let want = f + r * ((x - 500.0) / focal) - u * ((y - 350.0) / focal);
                let got = (rays.a + rays.b * x as f32 + rays.c * y as f32).as_dvec3();
                assert!((got - want).length() < 1e-5, "eye {eye}, pixel ({x}, {y}): {got} vs {want}");
            }
        }
    }

    #[test]
    fn the_walk_gives_the_same_tree_on_one_core_and_on_all() {
        use super::super::{Brush, BrushColor, Camera};
        let m = crate::mesh::builtin("sphere").unwrap();
        let s = Surface::new(&m);
        let start = Octex::new(&s, vec![crate::ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
        let cam = Camera::new(Vec3::new(0.3, 0.2, 2.6), Vec3::ZERO, Vec3::Y, 320, 240);
        let proj = ProjectedSurface::new(&s, &cam);
        let strokes = [
            Stroke::new(
                Brush { color: BrushColor::Rgb([1.0, 0.0, 0.0]), radius: 30.0, hardness: 0.6, ..Brush::default() },
                &[[100.0, 80.0], [220.0, 150.0]],
            ),
            // Whole painting of cells painted before, and erasing.
            Stroke::new(Brush { radius: 500.0, hardness: 1.0, ..Brush::default() }, &[[160.0, 120.0]]),
            Stroke::new(
                Brush { color: BrushColor::Rgb([0.0, 0.0, 1.0]), radius: 30.0, hardness: 0.6, ..Brush::default() },
                &[[120.0, 90.0], [200.0, 160.0]],
            ),
            // Half-opaque paint over it all: subtrees of many nodes, each written.
            Stroke::new(
                Brush {
                    color: BrushColor::Rgb([0.0, 1.0, 0.0]),
                    radius: 500.0,
                    hardness: 1.0,
                    opacity: 0.5,
                    ..Brush::default()
                },
                &[[160.0, 120.0]],
            ),
            Stroke::new(
                Brush { mode: BrushMode::Erase, radius: 20.0, hardness: 0.3, ..Brush::default() },
                &[[120.0, 120.0], [200.0, 100.0]],
            ),
        ];
        let mut trees = Vec::new();
        for parallel in [Parallel::Never, Parallel::Always, Parallel::Auto] {
            let mut t = start.clone();
            let mut scratch = Scratch::default();
            let mut nodes = Vec::new();
            for st in &strokes {
                let r = apply_stroke_walking(
                    &mut t,
                    &s,
                    &proj,
                    st,
                    &Settings::default(),
                    &mut scratch,
                    parallel,
                    Slicing::default(),
                    true,
                )
                .unwrap();
                nodes.push((r.nodes_added, r.nodes_removed, r.pixels_painted));
            }
            t.validate().unwrap();
            trees.push((t, nodes));
        }
        assert!(trees[0].0.node_count() > start.node_count() + 100);
        assert!(trees[0] == trees[1] && trees[1] == trees[2], "{:?} {:?}", trees[0].1, trees[1].1);
        // On all cores the subtrees painted whole were folded beside each other, their logs
        // written after (and, past the unit tests' small cap, folded again alone).
        let (again, logged) = super::super::walk::FOLDS_AGAIN_AND_LOGGED.with(|c| c.get());
        assert!(again > 0 && logged > 0, "folds run again {again}, logs written {logged}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 32, .. Default::default() })]

        /// The walk on all cores (the subtrees painted whole folded beside each other, their
        /// logs written after, folds that outgrow the unit tests' small logs run again alone)
        /// leaves the tree the walk on one core leaves, node for node: random strokes from
        /// random views, hard and soft, opaque and not, painting and erasing, on a sphere
        /// and on the thin wing (whose subtrees below thin parts go by their triangles).
        #[test]
        fn random_strokes_give_the_same_tree_on_one_core_and_on_all(
            wing in proptest::bool::ANY,
            strokes in proptest::collection::vec(
                (0.0f32..std::f32::consts::TAU, -1.2f32..1.2, 1.4f32..4.0, 3.0f32..400.0, 0.05f32..1.0, 0.2f32..1.0, 0u8..4),
                1..5,
            ),
        ) {
            use super::super::{Brush, BrushColor, Camera};
            let m = crate::mesh::builtin(if wing { "wing" } else { "sphere" }).unwrap();
            let s = Surface::new(&m);
            let start = Octex::new(&s, vec![crate::ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
            let c = s.bounds().center();
            let size = s.bounds().extent().length();
            let (mut one, mut all) = (start.clone(), start);
            let (mut sa, mut sb) = (Scratch::default(), Scratch::default());
            for (i, &(theta, phi, dist, radius, hardness, opacity, kind)) in strokes.iter().enumerate() {
                let dir = Vec3::new(phi.cos() * theta.cos(), phi.sin(), phi.cos() * theta.sin());
                let cam = Camera::new(c + dir * dist * size, c, Vec3::Y, 160, 120);
                let proj = ProjectedSurface::new(&s, &cam);
                let color = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.2, 0.9, 0.3], [1.0, 1.0, 1.0]][usize::from(kind)];
                let mode = if kind == 3 { BrushMode::Erase } else { BrushMode::Paint };
                let brush = Brush { color: BrushColor::Rgb(color), radius, hardness, opacity, mode, ..Brush::default() };
                let st = Stroke::new(brush, &[[80.0, 60.0], [60.0 + radius.min(60.0), 50.0]]);
                let walk = |t: &mut Octex, sc: &mut Scratch, parallel: Parallel| {
                    apply_stroke_walking(t, &s, &proj, &st, &Settings::default(), sc, parallel, Slicing::default(), true)
                        .unwrap()
                };
                let ra = walk(&mut one, &mut sa, Parallel::Never);
                let rb = walk(&mut all, &mut sb, Parallel::Always);
                all.validate().unwrap();
                proptest::prop_assert_eq!(
                    (ra.nodes_added, ra.nodes_removed, ra.pixels_painted, ra.changed_nodes.len(), ra.dirty),
                    (rb.nodes_added, rb.nodes_removed, rb.pixels_painted, rb.changed_nodes.len(), rb.dirty),
                    "stroke {}", i
                );
                proptest::prop_assert!(one == all, "stroke {}: the trees differ", i);
            }
        }
    }

    #[test]
    fn walking_big_levels_in_slices_gives_the_same_paint() {
        use super::super::{Brush, BrushColor, Camera};
        let m = crate::mesh::builtin("sphere").unwrap();
        let s = Surface::new(&m);
        let start = Octex::new(&s, vec![crate::ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
        let cam = Camera::new(Vec3::new(0.3, 0.2, 2.6), Vec3::ZERO, Vec3::Y, 320, 240);
        let proj = ProjectedSurface::new(&s, &cam);
        let strokes = [
            Stroke::new(
                Brush { color: BrushColor::Rgb([1.0, 0.0, 0.0]), radius: 400.0, hardness: 0.2, ..Brush::default() },
                &[[160.0, 120.0]],
            ),
            Stroke::new(
                Brush { mode: BrushMode::Erase, radius: 20.0, hardness: 0.3, ..Brush::default() },
                &[[120.0, 120.0], [200.0, 100.0]],
            ),
        ];
        let mut trees = Vec::new();
        // Unsliced; and slices of 8 cells wherever a level holds more than 64 (every level
        // below the first few), on one core and on all.
        let sliced = Slicing { max_level: 64, slice: 8 };
        for (parallel, slicing) in
            [(Parallel::Auto, Slicing::default()), (Parallel::Never, sliced), (Parallel::Always, sliced)]
        {
            let mut t = start.clone();
            let mut scratch = Scratch::default();
            for st in &strokes {
                apply_stroke_walking(
                    &mut t,
                    &s,
                    &proj,
                    st,
                    &Settings::default(),
                    &mut scratch,
                    parallel,
                    slicing,
                    true,
                )
                .unwrap();
            }
            t.validate().unwrap();
            trees.push(t);
        }
        assert!(trees[0].node_count() > start.node_count() + 10_000, "{}", trees[0].node_count());
        // Node ids differ; what every point reads does not: points of every triangle, on and
        // between pixel centres.
        let mut x = 99u64;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 40) as f32 / (1u64 << 24) as f32
        };
        for t in 0..s.len() as u32 {
            let [a, b, c] = *s.triangle(t);
            let (u, v) = (next(), next());
            let (u, v) = if u + v > 1.0 { (1.0 - u, 1.0 - v) } else { (u, v) };
            let p = a + (b - a) * u + (c - a) * v;
            let n = Some(s.normal(t));
            let want = trees[0].get_value(p, n, 0);
            for other in &trees[1..] {
                assert_eq!(other.node_count(), trees[0].node_count());
                assert_eq!(other.get_value(p, n, 0), want, "triangle {t} at {p}");
            }
        }
        assert_eq!(trees[1], trees[2], "sliced: the same tree on one core and on all");
    }

    /// `t` with the samples and normal codes of its free slots cleared.
    fn live_part(t: &Octex) -> Octex {
        let mut t = t.clone();
        for k in 0..t.nodes.len() {
            if t.nodes[k].flags & crate::tree::flag_bits::FREE != 0 {
                t.normals[k] = crate::tree::normal::UNTAGGED;
                for ch in &mut t.channels {
                    ch.values.get_mut(k).fill(0);
                }
            }
        }
        t
    }

    /// The walk's fold of subtrees painted whole with the prune (`Walk::fold_subtree`)
    /// leaves the very tree (every slot, the free lists, the live count) and the report's
    /// counts that painting them node by node and pruning after gives: oracle, the same
    /// strokes with the fold off. Thin models (wing, teapot) and a sphere, one channel and
    /// two (the general record path), zoomed soft strokes, hard full views from several
    /// sides (subtrees collapse), a soft full view, erasing, and a lossy prune (no fold).
    #[test]
    fn folding_subtrees_gives_the_tree_painting_node_by_node_gives() {
        use super::super::{Brush, BrushColor, Camera};
        for (model, channels) in [("wing", 1), ("teapot", 1), ("sphere", 2), ("wing", 2)] {
            let m = crate::mesh::builtin(model).unwrap();
            let s = Surface::new(&m);
            let mut descs = vec![crate::ChannelDesc::color("diffuse", [1.0; 3])];
            if channels == 2 {
                descs.push(crate::ChannelDesc::color("spec", [0.2, 0.3, 0.4]));
            }
            let start = Octex::new(&s, descs).unwrap();
            let b = s.bounds();
            let view = |dir: Vec3, zoom: f32| {
                let c = b.center();
                let r = b.extent().length() * zoom;
                let up = if dir.y.abs() > 0.9 { Vec3::Z } else { Vec3::Y };
                Camera::new(c + dir.normalize() * r, c, up, 320, 240)
            };
            let hard =
                |rgb: [f32; 3]| Brush { color: BrushColor::Rgb(rgb), radius: 800.0, hardness: 1.0, ..Brush::default() };
            let soft = |rgb: [f32; 3], r: f32| Brush {
                color: BrushColor::Rgb(rgb),
                radius: r,
                hardness: 0.4,
                ..Brush::default()
            };
            let spec = Brush { channel: "spec".into(), ..hard([0.9, 0.1, 0.1]) };
            let mut strokes: Vec<(Camera, Stroke, Settings)> = vec![
                (
                    view(Vec3::new(0.3, 0.4, 1.0), 0.4),
                    Stroke::new(soft([1.0, 0.0, 0.0], 25.0), &[[100.0, 80.0], [220.0, 160.0]]),
                    Settings::default(),
                ),
                (
                    view(Vec3::new(-0.5, 0.2, 1.0), 0.3),
                    Stroke::new(soft([0.0, 1.0, 0.0], 12.0), &[[140.0, 100.0], [180.0, 140.0]]),
                    Settings::default(),
                ),
                (
                    view(Vec3::new(0.2, 0.3, 1.0), 0.9),
                    Stroke::new(hard([0.0, 0.0, 1.0]), &[[160.0, 120.0]]),
                    Settings::default(),
                ),
                (
                    view(Vec3::new(0.1, -0.3, -1.0), 0.9),
                    Stroke::new(hard([1.0, 1.0, 0.0]), &[[160.0, 120.0]]),
                    Settings::default(),
                ),
                (
                    view(Vec3::new(1.0, 0.8, 0.2), 0.3),
                    Stroke::new(soft([1.0, 0.0, 1.0], 30.0), &[[120.0, 90.0], [200.0, 150.0]]),
                    Settings::default(),
                ),
                (
                    view(Vec3::new(0.2, 0.3, 1.0), 0.9),
                    Stroke::new(soft([0.5, 0.5, 0.5], 300.0), &[[160.0, 120.0]]),
                    Settings::default(),
                ),
                (
                    view(Vec3::new(-1.0, 0.5, 0.3), 0.9),
                    Stroke::new(hard([1.0, 1.0, 1.0]), &[[160.0, 120.0]]),
                    Settings::default(),
                ),
                (
                    view(Vec3::new(0.3, 0.4, 1.0), 0.4),
                    Stroke::new(
                        Brush { mode: BrushMode::Erase, radius: 20.0, hardness: 0.3, ..Brush::default() },
                        &[[120.0, 120.0], [200.0, 100.0]],
                    ),
                    Settings::default(),
                ),
                (
                    view(Vec3::new(0.0, 1.0, 0.2), 0.9),
                    Stroke::new(hard([0.2, 0.4, 0.6]), &[[160.0, 120.0]]),
                    Settings { prune_epsilon: Some(0.02), ..Settings::default() },
                ),
                (
                    view(Vec3::new(0.3, -0.4, 1.0), 0.9),
                    Stroke::new(hard([1.0, 1.0, 1.0]), &[[160.0, 120.0]]),
                    Settings::default(),
                ),
            ];
            if channels == 2 {
                strokes.insert(
                    3,
                    (
                        view(Vec3::new(0.2, 0.3, 1.0), 0.9),
                        Stroke::new(spec.clone(), &[[160.0, 120.0]]),
                        Settings::default(),
                    ),
                );
            }
            let (mut folded, mut plain) = (start.clone(), start);
            let (mut sa, mut sb) = (Scratch::default(), Scratch::default());
            for (i, (cam, st, settings)) in strokes.iter().enumerate() {
                let proj = ProjectedSurface::new(&s, cam);
                let walk = |t: &mut Octex, sc: &mut Scratch, fold: bool| {
                    apply_stroke_walking(t, &s, &proj, st, settings, sc, Parallel::Auto, Slicing::default(), fold)
                        .unwrap()
                };
                let ra = walk(&mut folded, &mut sa, true);
                let rb = walk(&mut plain, &mut sb, false);
                folded.validate().unwrap();
                assert_eq!(
                    (ra.nodes_added, ra.nodes_removed, ra.pixels_painted, ra.changed_nodes.len(), ra.dirty),
                    (rb.nodes_added, rb.nodes_removed, rb.pixels_painted, rb.changed_nodes.len(), rb.dirty),
                    "{model} ({channels} channels), stroke {i}"
                );
                // Free slots keep what they held last, which no lookup, file or new node reads
                // (a block handed out again is rewritten): the fold does not paint the
                // samples of nodes that the prune frees, so those are left out.
                assert!(
                    live_part(&folded) == live_part(&plain),
                    "{model} ({channels} channels), stroke {i}: the trees differ"
                );
            }
        }
        let collapsed = super::super::walk::COLLAPSED_NODES.with(|c| c.get());
        assert!(collapsed > 1000, "the folds collapsed {collapsed} nodes: the fold was not exercised");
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
}
