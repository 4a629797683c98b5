//! Applying a stroke to an octex, as the paper does (section 4), with normals (section 5).
//!
//! 1. The stroke's dabs give a coverage buffer over a screen rectangle.
//! 2. The surface is rasterized into a depth buffer over that rectangle only; every pixel that
//!    shows a front-facing triangle becomes a *pixel sample*: its model-space point (the
//!    inverse projection of its depth), the triangle's normal, its coverage, and the surface
//!    area it stands for.
//! 3. The tree is walked top-down with the samples that fall in each cell (partitioned in
//!    place by octant, so each level costs one pass over the samples still in play):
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
use super::raster::{DepthBuffer, ProjectedSurface};
use super::stroke::{Coverage, Stroke};
use crate::error::{Error, Result};
use crate::geom::Aabb;
use crate::surface::Surface;
use crate::tree::{Limits, NodeId, Octex, Value, MAX_DEPTH};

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
        for (name, v) in [
            ("prune_epsilon", self.prune_epsilon),
            ("prune_epsilon_per_depth", self.prune_epsilon_per_depth),
        ] {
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
    }
}

/// One visible pixel of the stroke, in model space.
#[derive(Debug, Clone, Copy)]
struct Px {
    p: Vec3,
    n: Vec3,
    coverage: f32,
    /// Surface area this pixel stands for.
    area: f32,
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

    let coverage = Coverage::from_dabs(&dabs, brush.hardness, cam.width, cam.height);
    let mut report = StrokeReport::default();
    if coverage.is_empty() {
        return Ok(report);
    }
    let depth = DepthBuffer::rasterize(projected, coverage.rect());
    let mut pix = gather(projected, surface, &depth, &coverage, &tex.root_cell());
    report.pixels_painted = pix.iter().filter(|p| p.coverage > 0.0).count();
    if report.pixels_painted == 0 {
        return Ok(report);
    }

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
        erase: brush.mode == BrushMode::Erase,
        report: &mut report,
    };
    walk.cos_threshold = walk.tex.normal_threshold_deg().to_radians().cos();
    let root_cell = walk.tex.root_cell();
    walk.visit(Octex::ROOT, root_cell, &mut pix, None)?;
    report.nodes_added = tex.node_count().saturating_sub(before);
    let s = *settings;
    report.nodes_removed = tex.prune_dirty(&|d| s.prune_epsilon_at(d));
    tex.update_filtered();
    Ok(report)
}

/// Turns the visible, front-facing pixels of the depth buffer into pixel samples.
fn gather(
    projected: &ProjectedSurface,
    surface: &Surface,
    depth: &DepthBuffer,
    coverage: &Coverage,
    root: &Aabb,
) -> Vec<Px> {
    let cam = projected.camera();
    let rect = depth.rect();
    let crect = coverage.rect();
    let m = *projected.model_from_screen();
    let eye = cam.eye;
    let view_dir = (cam.target - cam.eye).normalize_or_zero();
    let f2 = cam.focal_px() * cam.focal_px();
    let w = rect.width() as usize;
    let rows = |(ci, (zs, ts)): (usize, (&[f32], &[u32]))| -> Vec<Px> {
        let mut out = Vec::with_capacity(zs.len());
        for (i, (&z, &t)) in zs.iter().zip(ts).enumerate() {
            if t == super::raster::NO_TRIANGLE || !projected.front_facing(t) {
                continue;
            }
            let x = rect.x0 + (i % w) as u32;
            let y = rect.y0 + (ci * GATHER_ROWS + i / w) as u32;
            let c = if crect.contains(x, y) {
                coverage.values()[crect.index(x, y)]
            } else {
                0.0
            };
            let p = super::camera::Camera::unproject_with(&m, Vec3::new(x as f32 + 0.5, y as f32 + 0.5, z));
            if !root.contains(p) {
                continue;
            }
            let n = surface.normal(t);
            let to_eye = eye - p;
            let zv = view_dir.dot(-to_eye);
            let facing = n.dot(to_eye).abs().max(GRAZING_COS * to_eye.length());
            out.push(Px {
                p,
                n,
                coverage: c,
                area: zv * zv * zv / (f2 * facing),
            });
        }
        out
    };
    let chunks = depth
        .depths()
        .chunks(w * GATHER_ROWS)
        .zip(depth.triangles().chunks(w * GATHER_ROWS))
        .enumerate();
    if rect.area() >= 64 * 1024 {
        let parts: Vec<Vec<Px>> = chunks.collect::<Vec<_>>().into_par_iter().map(rows).collect();
        parts.concat()
    } else {
        chunks.flat_map(rows).collect()
    }
}

/// Splits `pix` in place into the eight octants around `c` (bit 0: x >= c.x, bit 1: y, bit
/// 2: z, as the tree's lookups do); returns the start of each octant's run and the end.
fn partition(pix: &mut [Px], c: Vec3) -> [usize; 9] {
    fn split(pix: &mut [Px], pred: impl Fn(&Px) -> bool) -> usize {
        // Stable order is not needed; a two-pointer partition touches each element once.
        let (mut i, mut j) = (0usize, pix.len());
        while i < j {
            if pred(&pix[i]) {
                j -= 1;
                pix.swap(i, j);
            } else {
                i += 1;
            }
        }
        i
    }
    let n = pix.len();
    let z = split(pix, |q| q.p.z >= c.z);
    let (lo, hi) = pix.split_at_mut(z);
    let y0 = split(lo, |q| q.p.y >= c.y);
    let y1 = z + split(hi, |q| q.p.y >= c.y);
    let x0 = split(&mut pix[..y0], |q| q.p.x >= c.x);
    let x1 = y0 + split(&mut pix[y0..z], |q| q.p.x >= c.x);
    let x2 = z + split(&mut pix[z..y1], |q| q.p.x >= c.x);
    let x3 = y1 + split(&mut pix[y1..n], |q| q.p.x >= c.x);
    [0, x0, y0, x1, z, x2, y1, x3, n]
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
    /// Erasing: a cell smaller than a pixel takes the strongest eraser coverage among its
    /// pixels rather than their mean, so that erasing a stroke with the same brush leaves no
    /// tinted fringe (and the tree shrinks back).
    erase: bool,
    report: &'a mut StrokeReport,
}

/// Coverage range, area and nearest depth of a set of samples.
struct Summary {
    cmin: f32,
    cmax: f32,
    csum: f32,
    area: f32,
    min_depth: f32,
}

fn summarize(eye: Vec3, view_dir: Vec3, pix: &[Px]) -> Summary {
    let mut s = Summary {
        cmin: f32::INFINITY,
        cmax: 0.0,
        csum: 0.0,
        area: 0.0,
        min_depth: f32::INFINITY,
    };
    for q in pix {
        s.cmin = s.cmin.min(q.coverage);
        s.cmax = s.cmax.max(q.coverage);
        s.csum += q.coverage;
        s.area += q.area;
        s.min_depth = s.min_depth.min(view_dir.dot(q.p - eye));
    }
    s
}

#[inline]
fn lerp(v: Value, t: Value, c: f32) -> Value {
    if c >= 1.0 {
        return t;
    }
    let k = 1.0 - c;
    [
        v[0] * k + t[0] * c,
        v[1] * k + t[1] * c,
        v[2] * k + t[2] * c,
        v[3] * k + t[3] * c,
    ]
}

impl Walk<'_> {
    fn visit(&mut self, node: NodeId, cell: Aabb, pix: &mut [Px], whole: Option<(f32, Vec3)>) -> Result<()> {
        if let Some((c, n_parent)) = whole {
            return self.paint_whole(node, cell, pix, c, n_parent);
        }
        if pix.is_empty() {
            return Ok(());
        }
        let s = summarize(self.eye, self.view_dir, pix);
        if s.cmax <= 0.0 {
            return Ok(());
        }
        let uniform = s.cmax - s.cmin <= COVERAGE_EPSILON;
        if uniform && pix.len() >= MIN_WHOLE_PIXELS {
            let tol = AREA_TOLERANCE_BASE + AREA_TOLERANCE_EDGE / (pix.len() as f32).sqrt();
            if s.area >= self.tex.node_area(node) * (1.0 - tol) {
                let n = mean_normal(pix);
                return self.paint_whole(node, cell, pix, s.csum / pix.len() as f32, n);
            }
        }
        let cell_px = cell.extent().x * self.focal / s.min_depth.max(f32::MIN_POSITIVE);
        let refine = cell_px > LEAF_PIXELS;
        if !refine && self.tex.is_leaf(node) {
            self.composite_pixels(node, &cell, &[&*pix]);
            return Ok(());
        }
        let runs = partition(pix, cell.center());
        let painted_mask = (0..8).fold(0u8, |m, o| {
            let run = &pix[runs[o]..runs[o + 1]];
            if run.iter().any(|q| q.coverage > 0.0) {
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
        let mut orphans: Vec<&[Px]> = Vec::new();
        let (mut rest, mut offset) = (&mut *pix, 0usize);
        for o in 0..8 {
            let (run, tail) = rest.split_at_mut(runs[o + 1] - offset);
            rest = tail;
            offset = runs[o + 1];
            if run.is_empty() || painted_mask & (1 << o) == 0 {
                continue;
            }
            match self.tex.probe_child(node, o) {
                Some(child) => self.visit(child, cell.octant(o), run, None)?,
                None => orphans.push(run),
            }
        }
        // Paint that falls where no child exists goes to the node's own sample (which stands
        // for its missing children) when growth was not possible; after a successful split
        // such pixels lie in no potential child (rounding at a cell face) and are dropped.
        let has_own = self.tex.is_leaf(node) || self.tex.potential_mask(node) & !self.tex.child_mask(node) != 0;
        if has_own && cell_px <= 2.0 * LEAF_PIXELS {
            // The missing children are sub-pixel: pixel centres may miss them (a steep strip
            // of surface between two pixel centres), but the pixels around them hold their
            // paint, as the paper's "paint in the area the node covers" has it.
            self.composite_pixels(node, &cell, &[&*pix]);
        } else if !orphans.is_empty() && !grown && has_own {
            self.composite_pixels(node, &cell, &orphans);
        }
        Ok(())
    }

    /// Paints a node and all its existing descendants with coverage `c`.
    fn paint_whole(&mut self, node: NodeId, cell: Aabb, pix: &mut [Px], c: f32, n_parent: Vec3) -> Result<()> {
        let n = if pix.is_empty() { n_parent } else { mean_normal(pix) };
        let has_own = self.tex.is_leaf(node) || self.tex.child_mask(node) != self.tex.potential_mask(node);
        if has_own && c > 0.0 {
            let (t, ch) = (self.target, self.channel);
            if self.tex.is_mixed(node) {
                // A thin part: paint only the samples facing the painted side.
                self.composite_groups(node, &[&*pix], Some((n, c)));
            } else {
                self.tex.composite(node, None, ch, |v| lerp(v, t, c));
                self.report.changed_nodes.push(node);
            }
            self.report.dirty = self.report.dirty.union(&cell);
        }
        if self.tex.is_leaf(node) {
            return Ok(());
        }
        let runs = partition(pix, cell.center());
        let kids: Vec<(usize, NodeId)> = self.tex.children(node).collect();
        for (o, child) in kids {
            let run = &mut pix[runs[o]..runs[o + 1]];
            self.paint_whole(child, cell.octant(o), run, c, n)?;
        }
        Ok(())
    }

    /// Composites the mean coverage of `runs` into the node's samples facing their normals.
    fn composite_pixels(&mut self, node: NodeId, cell: &Aabb, runs: &[&[Px]]) {
        self.composite_groups(node, runs, None);
        self.report.dirty = self.report.dirty.union(cell);
    }

    /// Groups samples by normal (one group unless the node holds a thin part) and composites
    /// each group's mean coverage (maximum when erasing) with its mean normal. `fallback` (normal, coverage) is used
    /// when `runs` hold no sample (whole painting of a cell no pixel sees).
    fn composite_groups(&mut self, node: NodeId, runs: &[&[Px]], fallback: Option<(Vec3, f32)>) {
        const MAX_GROUPS: usize = 6;
        let mixed = self.tex.is_mixed(node);
        let mut groups: Vec<(Vec3, Vec3, f32, usize)> = Vec::new(); // (seed, sum n, sum c, count)
        for q in runs.iter().flat_map(|r| r.iter()) {
            let g = if mixed {
                groups.iter().position(|g| g.0.dot(q.n) >= self.cos_threshold)
            } else if groups.is_empty() {
                None
            } else {
                Some(0)
            };
            match g {
                Some(i) => {
                    groups[i].1 += q.n;
                    groups[i].2 = if self.erase {
                        groups[i].2.max(q.coverage)
                    } else {
                        groups[i].2 + q.coverage
                    };
                    groups[i].3 += 1;
                }
                None if groups.len() < MAX_GROUPS => groups.push((q.n, q.n, q.coverage, 1)),
                None => {
                    let i = (0..groups.len())
                        .max_by(|&a, &b| groups[a].0.dot(q.n).total_cmp(&groups[b].0.dot(q.n)))
                        .unwrap_or(0);
                    groups[i].1 += q.n;
                    groups[i].2 = if self.erase {
                        groups[i].2.max(q.coverage)
                    } else {
                        groups[i].2 + q.coverage
                    };
                    groups[i].3 += 1;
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
            let c = if count == 0 || self.erase {
                sum_c
            } else {
                sum_c / count as f32
            };
            if c <= 0.0 {
                continue;
            }
            let n = sum_n.try_normalize().unwrap_or(seed);
            self.tex.composite(node, Some(n), ch, |v| lerp(v, t, c));
        }
        self.report.changed_nodes.push(node);
    }
}

fn mean_normal(pix: &[Px]) -> Vec3 {
    pix.iter()
        .fold(Vec3::ZERO, |a, q| a + q.n)
        .try_normalize()
        .unwrap_or(Vec3::Z)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn px(x: f32, y: f32, z: f32) -> Px {
        Px {
            p: Vec3::new(x, y, z),
            n: Vec3::Z,
            coverage: 1.0,
            area: 1.0,
        }
    }

    #[test]
    fn partition_sorts_points_into_octants() {
        let mut v: Vec<Px> = (0..200)
            .map(|i| {
                px(
                    (i * 37 % 17) as f32 - 8.0,
                    (i * 11 % 13) as f32 - 6.0,
                    (i * 7 % 19) as f32 - 9.0,
                )
            })
            .collect();
        let c = Vec3::new(0.5, -0.5, 0.25);
        let runs = partition(&mut v, c);
        assert_eq!(runs[8], 200);
        for o in 0..8 {
            for q in &v[runs[o]..runs[o + 1]] {
                let got = (q.p.x >= c.x) as usize | ((q.p.y >= c.y) as usize) << 1 | ((q.p.z >= c.z) as usize) << 2;
                assert_eq!(got, o);
            }
        }
    }

    #[test]
    fn settings_keep_unset_values_and_validate() {
        let s: Settings = serde_json::from_str(r#"{"max_depth": 9}"#).unwrap();
        assert_eq!(s.max_depth, Some(9));
        assert_eq!(s.frozen, None);
        assert!(serde_json::from_str::<Settings>(r#"{"depth": 9}"#).is_err());
        assert!(Settings {
            max_depth: Some(30),
            ..Settings::default()
        }
        .validate()
        .is_err());
        assert!(Settings {
            prune_epsilon: Some(-1.0),
            ..Settings::default()
        }
        .validate()
        .is_err());
        let d = Settings {
            prune_epsilon_per_depth: Some(0.01),
            ..Settings::default()
        };
        assert!((d.prune_epsilon_at(10) - (DEFAULT_PRUNE_EPSILON + 0.1)).abs() < 1e-6);
    }

    #[test]
    fn lerp_reaches_the_target_exactly() {
        let v = [0.3, 0.2, 0.1, 1.0];
        assert_eq!(lerp(v, [1.0, 1.0, 1.0, 1.0], 1.0), [1.0; 4]);
        assert_eq!(lerp(v, [1.0; 4], 0.0), v);
    }
}
