//! The tree walk of a stroke: refining where the paint varies and compositing it (paper
//! section 4, with the normals of section 5).
//!
//! Every visible pixel of the stroke is a [`Px`]: the Morton key of its model-space point on
//! the root cube's lattice, its triangle, its coverage and the surface area it stands for.
//! The walk goes down the tree one level at a time (breadth first), each cell with the run of
//! pixels that falls in it:
//! - a cell with no paint is left alone;
//! - a cell whose pixels all carry the same coverage *and* whose visible pixels account for
//!   all of its surface area (nothing of it is hidden, back-facing or outside the stroke) is
//!   painted as a whole: it and all its existing descendants;
//! - otherwise, while the cell is larger than about a pixel on screen, its potential children
//!   that receive paint are created (they inherit its samples) and the walk goes on in them;
//! - a cell of about a pixel gets the mean coverage of its pixels, composited into the
//!   sample facing their normal (cells holding a thin part group the pixels by normal), and
//!   so does every node below it, however fine the detail painted there from closer up: a
//!   leaf between pixel centres takes what the pixel it lies in takes;
//! - the octants of a refined cell that no pixel centre falls in (surface between pixel
//!   centres: a steep strip, a clipped corner, the rim of a thin part) take the paint found
//!   on their own surface, its coverage and its visibility probed there (see
//!   [`Walk::probe_octants`]), through the cell's own sample; existing children in those
//!   octants take it too, with all their descendants.
//!
//! Together these make the compositing law hold: after a stroke, every point holds
//! `mix(before, colour, cov)` with `cov` what the stroke gives there on a fresh tree, whatever
//! cells earlier strokes from other views and zooms made (tests/paint_law.rs).
//!
//! A cell's run is grouped by the next levels of key digits only when the walk first needs
//! them (a most-significant-digit radix sort that goes only as deep as the walk, between two
//! buffers that swap roles), and the grouping pass also sums each group's count, coverage and
//! area: every cell below learns its summary from those sums without another pass over its
//! pixels.
//!
//! Each level runs in two phases. The *plan* reads the tree and the pixels of every cell of
//! the level, groups their runs and computes the geometry of the children to create; cells
//! are independent, so this runs on all cores. The *apply* phase then changes the tree in
//! level order on one thread. Nothing depends on the thread count: node ids, the order of
//! compositing and where a node limit stops refinement are the same on any machine.

use glam::Vec3;
use rayon::prelude::*;

use super::apply::{StrokeReport, LEAF_PIXELS};
use super::camera::Camera;
use super::morton;
use super::raster::{DepthBuffer, ProjectedSurface};
use super::stroke::Coverage;
use crate::error::Result;
use crate::geom::Aabb;
use crate::surface::Surface;
use crate::tree::build::ChildGeometry;
use crate::tree::{flag_bits as flag, Collapsed, Node, NodeId, Octex, Value, LATTICE_BITS};

#[cfg(test)]
thread_local! {
    /// Nodes the folds of this thread collapsed (tests check that the fold ran).
    pub(super) static COLLAPSED_NODES: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
    /// Subtrees folded beside others whose logs outgrew their room, folded again alone, and
    /// those whose logs were written after the folds (tests check that both paths ran).
    pub(super) static FOLDS_AGAIN_AND_LOGGED: std::cell::Cell<(usize, usize)> = const { std::cell::Cell::new((0, 0)) };
}

/// One visible pixel of a stroke, in model space. 16 bytes: a full view moves millions of
/// them several times.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct Px {
    /// Morton key of its model-space point on the root cube's lattice.
    pub key: u64,
    /// The triangle seen there; its normal is the surface normal.
    pub tri: u32,
    /// Brush coverage in steps of 1/65535 (0: no paint).
    coverage: u16,
    /// Surface area the pixel stands for: the upper half of its `f32` bits (a bfloat16),
    /// truncated, so never more than the true area and the area test errs towards refining.
    area: u16,
}

/// Coverage steps: a coverage is stored as `round(c * COVERAGE_ONE)`.
const COVERAGE_ONE: f32 = 65535.0;

impl Px {
    /// A pixel with coverage `c` (clamped to 0..=1) and area `area` (positive).
    pub fn new(key: u64, tri: u32, c: f32, area: f32) -> Px {
        Px {
            key,
            tri,
            coverage: (c.clamp(0.0, 1.0) * COVERAGE_ONE).round() as u16,
            area: (area.max(0.0).to_bits() >> 16) as u16,
        }
    }

    /// Coverage in 0..=1.
    #[inline]
    pub fn coverage(&self) -> f32 {
        f32::from(self.coverage) / COVERAGE_ONE
    }

    /// Surface area (rounded down to 8 significant bits).
    #[inline]
    pub fn area(&self) -> f32 {
        f32::from_bits(u32::from(self.area) << 16)
    }

    /// True when the brush reaches the pixel.
    #[inline]
    pub fn painted(&self) -> bool {
        self.coverage > 0
    }
}

/// Coverages within this of each other count as "the same paint" (well under one 8-bit step).
const COVERAGE_EPSILON: f32 = 1.0 / 1024.0;

/// A cell is painted whole only when at least this many pixels see it: below, the area
/// estimate is too coarse to prove that nothing of the cell is hidden.
const MIN_WHOLE_PIXELS: u32 = 16;

/// Area test: visible area >= (1 - tolerance) * cell area, with tolerance
/// `BASE + EDGE / sqrt(pixels)`: the estimate errs by about a pixel row along the cell's
/// outline. Smaller values refine more (more nodes, slower) and leak less.
const AREA_TOLERANCE_BASE: f32 = 0.02;
const AREA_TOLERANCE_EDGE: f32 = 1.0;

/// The paint of a cell's octants that no pixel centre falls in is probed on their surface
/// (see [`Walk::probe_octants`]): they take the probes' mean coverage where the coverages
/// spread by at most this (a soft brush varies within a sliver). Where they spread further
/// (an edge of the paint crosses the sliver, the brush's or that of the new part of a live
/// stroke) a sliver of a cell of at most two pixels takes their largest, the paint whole
/// rather than a blend that matches neither side, and one of a larger cell none. Larger
/// values blend more.
const UNSEEN_SPREAD: f32 = 0.25;

/// Octants no pixel centre falls in are probed while they hold at most this many pixels'
/// worth of surface (both sides of a thin part count): larger ones lie off the stroke's
/// rectangle or out of sight, and probing costs as much as their triangles.
const PROBE_MAX_PIXELS: f32 = 16.0;

/// Hidden (and, where no normal tag protects it, back-facing) surface that the octants no
/// pixel centre falls in may carry paint onto, in pixels' worth of surface (issue #9 item 6:
/// at most one).
const UNSEEN_LEAK_PIXELS: f32 = 1.0;

/// Depth tolerance of a probe's visibility test, in pixel footprints at its depth: a
/// constant part, and a part per unit of the slope of its surface along the view (the probe
/// lies up to 0.71 pixel from the centre of the pixel whose depth it is compared with).
const PROBE_DEPTH_BASE: f32 = 0.25;
const PROBE_DEPTH_SLOPE: f32 = 0.75;

/// The images of the stroke's view that the walk probes where no pixel centre falls.
pub(super) struct Images<'a> {
    pub projected: &'a ProjectedSurface,
    pub depth: &'a DepthBuffer,
    pub coverage: &'a Coverage,
}

/// Runs up to this length are sorted outright (insertion sort) instead of grouped.
const SMALL: usize = 32;

/// Elements per parallel chunk of a grouping pass (runs of at least two chunks).
const CHUNK: usize = 64 * 1024;

/// A level of more cells than this is walked in slices of [`SLICE_CELLS`] cells, each to the
/// bottom (see [`Walk::walk_levels`]): with at most 8 children a cell, a level and the next
/// hold at most 9 x 65 536 cells (about 60 MB).
const MAX_LEVEL_CELLS: usize = 1 << 16;
const SLICE_CELLS: usize = 1 << 13;

/// Cells planned at once on a level planned on all cores (their plans are held until applied).
const PLAN_BATCH: usize = 1 << 14;

/// A level's plan runs on all cores when it holds at least this many cells or pixels (below,
/// starting the threads costs more than it saves).
const PARALLEL_CELLS: usize = 4096;
const PARALLEL_PIXELS: usize = 64 * 1024;

/// A list of at most `N` items kept inline: the walk makes a few small lists per cell, and
/// cells come by the million.
#[derive(Debug, Clone, Copy)]
struct Few<T: Copy + Default, const N: usize> {
    items: [T; N],
    len: usize,
}

impl<T: Copy + Default, const N: usize> Default for Few<T, N> {
    fn default() -> Self {
        Few { items: [T::default(); N], len: 0 }
    }
}

impl<T: Copy + Default, const N: usize> Few<T, N> {
    /// Appends `t`; the callers never hold more than `N` (octants, normal groups).
    #[inline]
    fn push(&mut self, t: T) {
        debug_assert!(self.len < N);
        if self.len < N {
            self.items[self.len] = t;
            self.len += 1;
        }
    }
}

impl<T: Copy + Default, const N: usize> std::ops::Deref for Few<T, N> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        &self.items[..self.len]
    }
}

impl<T: Copy + Default, const N: usize> std::ops::DerefMut for Few<T, N> {
    fn deref_mut(&mut self) -> &mut [T] {
        &mut self.items[..self.len]
    }
}

impl<T: Copy + Default, const N: usize> FromIterator<T> for Few<T, N> {
    fn from_iter<I: IntoIterator<Item = T>>(iter: I) -> Self {
        let mut f = Few::default();
        for t in iter {
            f.push(t);
        }
        f
    }
}

/// The children's runs of a cell.
type ChildRuns = Few<ChildRun, 8>;

/// Most normal groups a cell's pixels are split into.
const MAX_GROUPS: usize = 6;

/// Samples to composite into a node: (normal, coverage); no normal paints every sample.
type Composites = Few<(Option<Vec3>, f32), MAX_GROUPS>;

/// Count, coverage and area of a run of pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Summary {
    count: u32,
    /// Pixels with coverage > 0.
    painted: u32,
    /// Sum of the coverage steps (exact).
    csum: u64,
    area: f64,
    /// Smallest and largest coverage step.
    lo: u16,
    hi: u16,
}

impl Default for Summary {
    fn default() -> Self {
        Summary::EMPTY
    }
}

impl Summary {
    const EMPTY: Summary = Summary { count: 0, painted: 0, csum: 0, area: 0.0, lo: u16::MAX, hi: 0 };

    #[inline]
    fn add(&mut self, q: &Px) {
        self.count += 1;
        self.painted += u32::from(q.painted());
        self.csum += u64::from(q.coverage);
        self.area += f64::from(q.area());
        self.lo = self.lo.min(q.coverage);
        self.hi = self.hi.max(q.coverage);
    }

    #[inline]
    fn merge(&mut self, o: &Summary) {
        self.count += o.count;
        self.painted += o.painted;
        self.csum += o.csum;
        self.area += o.area;
        self.lo = self.lo.min(o.lo);
        self.hi = self.hi.max(o.hi);
    }

    fn of(px: &[Px]) -> Summary {
        let mut s = Summary::EMPTY;
        for q in px {
            s.add(q);
        }
        s
    }

    fn of_all(t: &[Summary]) -> Summary {
        let mut s = Summary::EMPTY;
        for b in t {
            s.merge(b);
        }
        s
    }

    /// The mean coverage of the run (0 when empty).
    fn mean_coverage(&self) -> f32 {
        if self.count == 0 {
            return 0.0;
        }
        (self.csum as f64 / f64::from(self.count)) as f32 / COVERAGE_ONE
    }

    /// The coverage of the run (not empty) when all its pixels carry the same paint (within
    /// [`COVERAGE_EPSILON`]): their mean.
    fn uniform(&self) -> Option<f32> {
        if self.count == 0 {
            return None;
        }
        if self.lo == self.hi {
            return Some(f32::from(self.lo) / COVERAGE_ONE);
        }
        if f32::from(self.hi - self.lo) / COVERAGE_ONE > COVERAGE_EPSILON {
            return None;
        }
        Some(self.mean_coverage())
    }
}

/// Where the summaries of a cell's children come from.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
enum Table {
    /// The run is not grouped below the cell's digit: group it first.
    #[default]
    None,
    /// The run is sorted by key outright (a short run): scan it.
    Sorted,
    /// Buckets `lo..lo + len` of table `id` (len a power of 8, at least 8) are the cell's run
    /// grouped by its next `log8(len)` levels of digits, in key order.
    Buckets { id: u32, lo: u32, len: u32 },
    /// Bucket `index` of table `id` sums the cell's run, which is not grouped further.
    Bucket { id: u32, index: u32 },
}

/// Why a cell is visited.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    /// Paint where the run says.
    Paint,
    /// Inside a cell painted whole with coverage `c`; `n` is the normal for cells no pixel
    /// sees.
    Whole { c: f32, n: Option<Vec3> },
}

/// A cell of the current level and its run of pixels.
#[derive(Debug, Clone, Copy)]
struct Item {
    node: NodeId,
    cell: Aabb,
    a: usize,
    b: usize,
    /// Which buffer holds the run.
    buf: u8,
    /// Where the run's summary and its children's runs come from.
    table: Table,
    kind: Kind,
    /// Triangles that may cross the cell (a superset), inherited from a parent split in this
    /// stroke: `start..start + len` of the level's list ([`NO_CANDIDATES`] when none).
    cands: (u32, u32),
}

/// [`Item::cands`] when the cell inherits no candidate triangles (they come from the BVH).
const NO_CANDIDATES: (u32, u32) = (u32::MAX, 0);

/// What the plans of a level read besides the tree.
struct LevelCtx<'a> {
    tables: &'a [Vec<Summary>],
    /// The candidate triangles the level's cells inherit.
    cands: &'a [u32],
}

/// A child's run as a cell's plan found it.
#[derive(Debug, Clone, Copy, Default)]
struct ChildRun {
    octant: u8,
    /// Whether any of its pixels is painted.
    painted: bool,
    a: u32,
    b: u32,
    /// Tables with `id == NEW_TABLE` refer to the plan's new table.
    table: Table,
}

/// The `id` of a table made by the plan that refers to it (given its real id on apply).
const NEW_TABLE: u32 = u32::MAX;

/// What to do to one cell, worked out without changing the tree.
#[derive(Debug, Default)]
struct Plan {
    /// Samples to composite.
    composites: Composites,
    /// Whether `composites` were planned (the node counts as changed).
    changed: bool,
    /// Children to create and, when the node is not split yet, its split.
    create: u8,
    split: Option<ChildGeometry>,
    /// Whether the cell wanted finer cells (and so whether paint where none could be made
    /// goes to its own sample).
    refine: bool,
    /// Whether the node holds a sample of its own that orphaned paint may fall back to.
    orphans: bool,
    /// Existing children that take the cell's paint as a whole (with all their descendants)
    /// although no pixel centre falls in them: those of a cell of about a pixel, and those
    /// standing where a fresh tree would keep the cell's own sample (see [`Walk::plan`]).
    unseen: u8,
    /// The samples to composite into every node under `unseen`: the cell's own groups.
    unseen_groups: Composites,
    /// Octants no pixel centre falls in that take paint of their own (the own sample cannot
    /// carry it): the child there (created when missing) and its descendants take it.
    own_children: Vec<(u8, Composites)>,
    frozen_blocked: bool,
    depth_limited: bool,
    /// The children's runs (painted ones, or all for a cell painted whole).
    children: ChildRuns,
    kind_of_children: Option<Kind>,
    /// The buffer the run is in after grouping.
    buf: u8,
    /// A table made while grouping the run.
    new_table: Option<Vec<Summary>>,
    /// The candidate triangles found for the split, when they are not in the planner's
    /// scratch (plans made in parallel).
    cands: Option<Vec<u32>>,
}

/// Where applying a level's plans puts its results.
struct Out<'a> {
    next: &'a mut Vec<Item>,
    /// The candidate triangles the next level's cells inherit.
    cands: &'a mut Vec<u32>,
    report: &'a mut StrokeReport,
    /// The subtrees the level's cells paint whole, painted once the cells of the batch are
    /// applied ([`Walk::paint_subtrees`]).
    tasks: &'a mut Vec<SubtreeTask>,
}

/// A subtree that [`Walk::apply`] leaves to be painted whole ([`Walk::fold_subtree`]): its
/// root, the root's cell, the paint and whether the root's parent is a thin part.
struct SubtreeTask {
    root: NodeId,
    cell: Aabb,
    groups: Composites,
    mixed_above: bool,
}

/// Subtrees folded beside each other at once (their logs held until written).
#[cfg(not(test))]
const FOLD_TASKS: usize = 128;
/// (Unit tests take a few at a time, so that strokes on small trees cross chunks.)
#[cfg(test)]
const FOLD_TASKS: usize = 3;

/// Bytes a fold's [`OpLog`] fills before it asks for more: a fold alone then writes its
/// log; a fold beside others (it cannot write) takes as much again from its chunk's
/// [`FOLD_BUDGET`], and where that is spent gives up, to run again alone, writing as its
/// log fills. So the logs of a chunk hold at most [`FOLD_TASKS`] times this plus the
/// budget (10 MB).
#[cfg(not(test))]
const LOG_BYTES: usize = 16 << 10;
/// Bytes the logs of one chunk of subtrees may hold beyond [`LOG_BYTES`] each.
#[cfg(not(test))]
const FOLD_BUDGET: usize = 8 << 20;
/// (Unit tests spill and give up on small subtrees too: every path of the logs is taken,
/// and the trees must come out as they do without logs.)
#[cfg(test)]
const LOG_BYTES: usize = 256;
#[cfg(test)]
const FOLD_BUDGET: usize = 1024;

/// A write a fold leaves for later: what [`Walk::write_take`] writes, or a collapse (an
/// index in [`OpLog::collapses`]).
#[derive(Debug, Clone, Copy)]
enum Op {
    Take(Take),
    Collapse(u32),
}

/// The writes of a fold, in the order a fold writing as it goes makes them. A node's
/// writes are logged once everything the fold reads of it is read, and nothing a fold
/// reads of a node is written by the writes of another node, so writing them later, or
/// folding other subtrees in between, leaves the tree as writing at once does.
#[derive(Debug)]
struct OpLog {
    ops: Vec<(NodeId, Op)>,
    collapses: Vec<FoldLeaf>,
    /// Bytes it may hold before it asks its sink for room ([`FoldSink::spill`]).
    room: usize,
    /// The fold outgrew its room where it could not write: its results are void.
    given_up: bool,
}

impl Default for OpLog {
    fn default() -> OpLog {
        OpLog { ops: Vec::new(), collapses: Vec::new(), room: LOG_BYTES, given_up: false }
    }
}

impl OpLog {
    /// The bytes its entries take.
    fn bytes(&self) -> usize {
        self.ops.len() * std::mem::size_of::<(NodeId, Op)>() + self.collapses.len() * std::mem::size_of::<FoldLeaf>()
    }
}

/// What one subtree folded beside others leaves: its writes, the blocks its collapses free
/// (their ranges in the log count from the start of this list) and the nodes it changed.
#[derive(Debug, Default)]
struct SubtreeLog {
    log: OpLog,
    blocks: Vec<(u32, u8)>,
    changed: Vec<NodeId>,
}

/// The tree a fold reads, and what it does with a full log.
trait FoldSink {
    fn tex(&self) -> &Octex;
    /// The log filled its room: make room (true), or give up (false).
    fn spill(&mut self, walk: &Walk, log: &mut OpLog, cx: &FoldCx) -> bool;
}

/// A fold beside others: it reads the tree only, and its log grows into its chunk's
/// budget (bytes left).
struct Beside<'t> {
    tex: &'t Octex,
    budget: &'t std::sync::atomic::AtomicUsize,
}

impl FoldSink for Beside<'_> {
    fn tex(&self) -> &Octex {
        self.tex
    }

    fn spill(&mut self, _: &Walk, log: &mut OpLog, _: &FoldCx) -> bool {
        use std::sync::atomic::Ordering::Relaxed;
        let took = self.budget.fetch_update(Relaxed, Relaxed, |left| left.checked_sub(LOG_BYTES)).is_ok();
        if took {
            log.room += LOG_BYTES;
        }
        took
    }
}

/// A fold alone, its collapses' blocks counted in the stroke's list: it writes its log
/// whenever it fills.
struct Direct<'t> {
    tex: &'t mut Octex,
    roots: &'t mut rustc_hash::FxHashMap<u32, (u32, u32, u32)>,
}

impl FoldSink for Direct<'_> {
    fn tex(&self) -> &Octex {
        self.tex
    }

    fn spill(&mut self, walk: &Walk, log: &mut OpLog, cx: &FoldCx) -> bool {
        walk.write_log(self.tex, self.roots, log, 0, cx.groups, cx.stored);
        true
    }
}

/// The triangle lists and outcomes of [`Walk::fold_subtree`], kept across its calls (a
/// stroke paints hundreds of subtrees; each would allocate both).
#[derive(Default)]
struct SubtreeBuffers {
    tris: Vec<SubtreeTri>,
    /// The outcomes of the children of the nodes on the path being folded.
    folds: Vec<Fold>,
}

/// What [`Walk::fold_node`] works with besides the tree.
struct FoldBuffers<'a> {
    /// Each node's triangles (with `by_triangles`), a range of this list.
    tris: &'a mut Vec<SubtreeTri>,
    folds: &'a mut Vec<Fold>,
    log: &'a mut OpLog,
    /// The blocks collapses free (see [`Collapsed::blocks`]).
    blocks: &'a mut Vec<(u32, u8)>,
    /// The nodes that take paint.
    changed: &'a mut Vec<NodeId>,
}

/// What every node of a subtree [`Walk::fold_subtree`] paints shares.
struct FoldCx<'a> {
    groups: &'a Composites,
    stored: &'a StoredGroups,
    mixed_above: bool,
    by_triangles: bool,
    /// Cosine of the merge threshold, as `Octex::composite` computes it.
    cos_t: f32,
    /// The painted channel's bytes in a record, and its type.
    range: std::ops::Range<usize>,
    ty: crate::tree::ChannelType,
    /// The record of a sample painted at full coverage when the tree has one channel.
    target: Option<FoldRecord>,
    picks: TagPicks,
}

/// [`StoredGroups::pick`] of each normal code's direction, worked out once per code for
/// the groups of one [`Walk::fold_subtree`] (most nodes' tags are a few codes).
struct TagPicks([std::cell::Cell<u8>; 256]);

impl Default for TagPicks {
    fn default() -> Self {
        TagPicks(std::array::from_fn(|_| std::cell::Cell::new(TagPicks::UNKNOWN)))
    }
}

impl TagPicks {
    /// Not worked out yet.
    const UNKNOWN: u8 = u8::MAX - 1;

    /// The group a lookup with tag `code` reads among `stored` (none for an untagged code).
    fn pick(&self, code: u8, stored: &StoredGroups, cos_threshold: f32) -> Option<usize> {
        let c = &self.0[usize::from(code)];
        if c.get() == Self::UNKNOWN {
            let p = crate::tree::normal::decode(code).and_then(|m| stored.pick(m, cos_threshold));
            c.set(p.map_or(NO_VOTE, |i| i as u8));
        }
        (c.get() != NO_VOTE).then(|| usize::from(c.get()))
    }
}

/// The most bytes a sample's record (every channel) may have for [`Walk::fold`] to fold
/// subtrees: records are kept inline and compared as one array.
pub(super) const FOLD_RECORD: usize = 32;

/// One sample's record over every channel, as the tree stores it (zero past its end).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct FoldRecord([u8; FOLD_RECORD]);

impl FoldRecord {
    const ZERO: FoldRecord = FoldRecord([0; FOLD_RECORD]);

    /// The record of node `n`'s primary sample.
    fn of(tex: &Octex, n: NodeId) -> FoldRecord {
        let mut r = [0u8; FOLD_RECORD];
        let mut at = 0;
        for ch in &tex.channels {
            let b = ch.values.get(n.0 as usize);
            r[at..at + b.len()].copy_from_slice(b);
            at += b.len();
        }
        FoldRecord(r)
    }
}

/// How a node of a subtree [`Walk::fold_subtree`] paints takes the paint.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
enum Take {
    /// It does not (it holds no sample, or faces no group).
    #[default]
    Nothing,
    /// Its one sample takes coverage `cov` (`Octex::composite` with `normal`), and normal
    /// code `code` when set (tagged or merged).
    Primary { cov: f32, normal: Option<Vec3>, code: Option<u8> },
    /// As [`Walk::composite_by_lookup`] paints it.
    ByLookup,
    /// As `Octex::composite_pieces` paints it.
    Pieces,
}

/// What painting a node of a subtree and the prune after the walk leave of it.
#[derive(Debug, Clone, Copy)]
enum Fold {
    /// A leaf of one sample, no tagged extra, nothing of it written yet.
    Leaf(FoldLeaf),
    /// Written as painting node by node writes it: the prune decides the rest.
    Written,
}

/// See [`Fold::Leaf`].
#[derive(Debug, Clone, Copy)]
struct FoldLeaf {
    /// Its sample and normal code once painted and pruned.
    record: FoldRecord,
    code: u8,
    /// Its own sample takes paint (`take`).
    painted: bool,
    take: Take,
    /// The blocks its prune frees below it, in order: a range of [`Collapsed::blocks`],
    /// empty when it was a leaf already.
    blocks: (u32, u32),
    /// The nodes below it that go.
    removed: u32,
    /// Its own block when it is a leaf that was split (all its slots free): freed by its
    /// parent's prune if that removes it.
    block: Option<(u32, u8)>,
}

impl FoldLeaf {
    /// True when its subtree collapses into it.
    fn collapsed(&self) -> bool {
        self.blocks.0 < self.blocks.1
    }

    /// True when the stroke marks it (so the prune visits its parent).
    fn changed(&self) -> bool {
        self.painted || self.collapsed()
    }
}

/// A triangle of [`Walk::fold_subtree`]'s lists, with what the subtree's cells test it
/// by worked out once at its root (a subtree of millions of nodes tests each triangle in
/// each of its cells): its bounds and the group its normal votes for.
#[derive(Debug, Clone, Copy)]
struct SubtreeTri {
    tri: u32,
    /// [`StoredGroups::pick`] of its normal, [`NO_VOTE`] for none.
    vote: u8,
    bounds: Aabb,
}

/// [`SubtreeTri::vote`] of a triangle that votes for no group.
const NO_VOTE: u8 = u8::MAX;

/// When a level's cells are planned on all cores.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Parallel {
    /// For levels of at least [`PARALLEL_CELLS`] cells or [`PARALLEL_PIXELS`] pixels.
    Auto,
    /// Always (tests: the result must not change).
    #[cfg_attr(not(test), allow(dead_code))]
    Always,
    /// Never.
    #[cfg_attr(not(test), allow(dead_code))]
    Never,
}

/// When a walk slices its levels (see [`Walk::walk_levels`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Slicing {
    /// Levels of more cells than this are sliced.
    pub max_level: usize,
    /// Cells per slice.
    pub slice: usize,
}

impl Default for Slicing {
    fn default() -> Self {
        Slicing { max_level: MAX_LEVEL_CELLS, slice: SLICE_CELLS }
    }
}

/// The walk's read-only context.
pub(super) struct Walk<'a> {
    pub surface: &'a Surface,
    pub channel: usize,
    pub target: Value,
    pub focal: f32,
    pub eye: Vec3,
    pub view_dir: Vec3,
    pub near: f32,
    /// Erasing: a cell smaller than a pixel takes the strongest eraser coverage among its
    /// pixels rather than their mean, so that erasing a stroke with the same brush leaves no
    /// tinted fringe (and the tree shrinks back).
    pub erase: bool,
    /// Cosine of the octex's normal threshold: pixels further apart go to separate samples.
    pub cos_threshold: f32,
    pub parallel: Parallel,
    pub slicing: Slicing,
    /// Coverage and depth of the view, for the probes of unseen octants.
    pub images: Images<'a>,
    /// When set, reaching the tree's node limit ends the walk with this error (the limit
    /// stands for the memory budget then: see `apply::stroke_memory`).
    pub fail_at_node_limit: Option<&'a (dyn Fn() -> crate::Error + Sync)>,
    /// Whether subtrees painted whole are folded with the prune after the walk (see
    /// [`Walk::fold_subtree`]): only when that prune is lossless (it compares records
    /// byte for byte) and records fit [`FOLD_RECORD`].
    pub fold: bool,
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
    /// Paints the pixels `px` (any order; `tmp` is scratch of the same length) into `tex`.
    /// Subtrees collapsed on the way wait in `collapsed` for the prune after the walk
    /// ([`Octex::prune_dirty_collapsed`]).
    pub fn run(
        &self,
        tex: &mut Octex,
        px: &mut [Px],
        tmp: &mut [Px],
        report: &mut StrokeReport,
        collapsed: &mut Collapsed,
    ) -> Result<()> {
        if px.is_empty() {
            return Ok(());
        }
        let mut tables: Vec<Vec<Summary>> = Vec::new();
        // The root's run, grouped by its first digits.
        let root = {
            let mut it = Item {
                node: Octex::ROOT,
                cell: tex.root_cell(),
                a: 0,
                b: px.len(),
                buf: 0,
                table: Table::Sorted,
                kind: Kind::Paint,
                cands: NO_CANDIDATES,
            };
            let (t, moved) = group(px, tmp, 0, levels(0, px.len()));
            if let Some(t) = t {
                it.table = Table::Buckets { id: 0, lo: 0, len: t.len() as u32 };
                tables.push(t);
            }
            it.buf = u8::from(moved);
            it
        };
        // The level at which each table was made: a table made at level m is read while
        // planning levels m + 1 to m + 3 at most, then freed.
        let mut made_at = vec![0usize; tables.len()];
        self.walk_levels(tex, px, tmp, vec![root], 0, &mut tables, &mut made_at, &[], 0, report, collapsed)
    }

    /// Walks the cells of `level` (at `depth`, inheriting the candidate triangles
    /// `inherited`) and everything below them, level by level to the bottom; the tables
    /// from `floor` on are this walk's own (freed as it goes, dropped when it is done).
    ///
    /// A level of more than [`MAX_LEVEL_CELLS`] cells is walked in slices of
    /// [`SLICE_CELLS`] (the [`Slicing`]), each slice to the bottom before the next, and planned in batches of
    /// [`PLAN_BATCH`]: the walk's own memory stays bounded whatever the view (a 4096 x 4096
    /// view of a sphere has about 16 M cells on its last level, 1.5 GB of cells and some 10
    /// GB of plans held at once unsliced). A cell's plan and apply read and change only the
    /// cell's node, its subtree and its run, so slicing changes nothing but the order in which
    /// nodes are made (their ids), the same on every machine.
    #[allow(clippy::too_many_arguments)]
    fn walk_levels(
        &self,
        tex: &mut Octex,
        px: &mut [Px],
        tmp: &mut [Px],
        mut level: Vec<Item>,
        mut depth: usize,
        tables: &mut Vec<Vec<Summary>>,
        made_at: &mut Vec<usize>,
        inherited: &[u32],
        floor: usize,
        report: &mut StrokeReport,
        collapsed: &mut Collapsed,
    ) -> Result<()> {
        // Tables below `floor` belong to the levels above a slice: kept until they are done.
        let mut freed = floor;
        let mut scratch = Vec::new();
        let mut subtree = SubtreeBuffers::default();
        let mut tasks = Vec::new();
        let mut spare = Vec::new();
        let (mut held, mut next_cands) = (Vec::new(), Vec::new());
        let mut first = true;
        while !level.is_empty() {
            let cands: &[u32] = if first { inherited } else { &held };
            if level.len() > self.slicing.max_level {
                for slice in level.chunks(self.slicing.slice.max(1)) {
                    let floor = tables.len();
                    let slice = slice.to_vec();
                    self.walk_levels(tex, px, tmp, slice, depth, tables, made_at, cands, floor, report, collapsed)?;
                }
                break;
            }
            while freed < tables.len() && made_at[freed] + 4 <= depth {
                tables[freed] = Vec::new();
                freed += 1;
            }
            // The level before last's vector, emptied (levels swap two vectors).
            let mut next = std::mem::take(&mut spare);
            next_cands.clear();
            let pixels = level.last().map_or(0, |it| it.b) - level[0].a;
            let mut out = Out { next: &mut next, cands: &mut next_cands, report: &mut *report, tasks: &mut tasks };
            let parallel = match self.parallel {
                Parallel::Auto => level.len() >= PARALLEL_CELLS || pixels >= PARALLEL_PIXELS,
                Parallel::Always => true,
                Parallel::Never => false,
            };
            if parallel {
                for batch in level.chunks(PLAN_BATCH) {
                    let ctx = LevelCtx { tables, cands };
                    let mut plans = self.plan_level(tex, batch, px, tmp, &ctx);
                    // (Plans are applied in place: moving each out of the list copied
                    // hundreds of bytes a cell.)
                    for (it, plan) in batch.iter().zip(plans.iter_mut()) {
                        let found = plan.cands.take().unwrap_or_default();
                        self.apply(tex, it, plan, px, tmp, tables, &found, &mut out)?;
                    }
                    self.paint_subtrees(tex, out.tasks, true, out.report, &mut subtree, collapsed);
                }
            } else {
                // One cell at a time: a cell's plan reads only the cell's own node and run,
                // which the cells before it on the level do not change, so this gives what
                // planning the whole level first gives, without holding every plan.
                for it in &level {
                    let (b0, b1) = (&mut px[it.a..it.b], &mut tmp[it.a..it.b]);
                    let (cur, other) = if it.buf == 0 { (b0, b1) } else { (b1, b0) };
                    let ctx = LevelCtx { tables, cands };
                    let mut plan = self.plan(tex, it, cur, other, &ctx, &mut scratch);
                    self.apply(tex, it, &mut plan, px, tmp, tables, &scratch, &mut out)?;
                }
                self.paint_subtrees(tex, out.tasks, false, out.report, &mut subtree, collapsed);
            }
            made_at.resize(tables.len(), depth);
            depth += 1;
            spare = std::mem::replace(&mut level, next);
            spare.clear();
            first = false;
            std::mem::swap(&mut held, &mut next_cands);
        }
        tables.truncate(floor);
        made_at.truncate(floor);
        Ok(())
    }

    /// Plans every cell of a level on all cores.
    fn plan_level(&self, tex: &Octex, level: &[Item], b0: &mut [Px], b1: &mut [Px], ctx: &LevelCtx) -> Vec<Plan> {
        // Each cell's run, from both buffers: runs are disjoint and in order.
        let mut runs: Vec<(&Item, &mut [Px], &mut [Px])> = Vec::with_capacity(level.len());
        let (mut r0, mut r1) = (b0, b1);
        let mut at = 0;
        for it in level {
            let (_, t0) = std::mem::take(&mut r0).split_at_mut(it.a - at);
            let (_, t1) = std::mem::take(&mut r1).split_at_mut(it.a - at);
            let (s0, t0) = t0.split_at_mut(it.b - it.a);
            let (s1, t1) = t1.split_at_mut(it.b - it.a);
            r0 = t0;
            r1 = t1;
            at = it.b;
            runs.push((it, s0, s1));
        }
        let plan = |scratch: &mut Vec<u32>, (it, s0, s1): (&Item, &mut [Px], &mut [Px])| {
            let (cur, other) = if it.buf == 0 { (s0, s1) } else { (s1, s0) };
            let mut p = self.plan(tex, it, cur, other, ctx, scratch);
            if p.split.is_some() {
                p.cands = Some(scratch.clone());
            }
            p
        };
        runs.into_par_iter().with_min_len(64).map_init(Vec::new, plan).collect()
    }

    /// Plans one cell; `cur` holds its run, `other` is the other buffer's same range.
    fn plan(
        &self,
        tex: &Octex,
        it: &Item,
        cur: &mut [Px],
        other: &mut [Px],
        ctx: &LevelCtx,
        scratch: &mut Vec<u32>,
    ) -> Plan {
        let tables = ctx.tables;
        if let Kind::Whole { c, n } = it.kind {
            return self.plan_whole(tex, it, c, n, cur, other, tables);
        }
        let mut p = Plan { buf: it.buf, ..Plan::default() };
        let node = it.node;
        let s = summary(it, cur, tables);
        if s.count == 0 || s.painted == 0 {
            return p;
        }
        if s.count >= MIN_WHOLE_PIXELS {
            if let Some(c) = s.uniform() {
                let tol = AREA_TOLERANCE_BASE + AREA_TOLERANCE_EDGE / (s.count as f32).sqrt();
                // Only a cell the stroke's rectangle holds whole: past its edge no pixel was
                // sampled, and a strip of the cell's surface there (a face the view grazes)
                // can be within the area tolerance yet lie pixels beyond the paint.
                if s.area >= f64::from(tex.node_area(node) * (1.0 - tol)) && self.cell_in_rect(&it.cell) {
                    return self.plan_whole(tex, it, c, None, cur, other, tables);
                }
            }
        }
        let cell_px = self.cell_px(&it.cell);
        p.refine = cell_px > LEAF_PIXELS;
        let has_own = tex.holds_sample(node);
        if !p.refine {
            // A cell of about a pixel: the paint's resolution. It takes the mean coverage of
            // its pixels, and so does everything below it, however fine the detail painted
            // there from closer up: a leaf between pixel centres takes what the pixel it lies
            // in takes. This is what a fresh tree would hold here (the cell as one leaf), so
            // the compositing law holds at every point of the subtree.
            let groups = self.groups_of_run(tex, node, cur, &s);
            if has_own {
                p.composites = groups;
                p.changed = true;
            }
            p.unseen = tex.child_mask(node);
            p.unseen_groups = groups;
            return p;
        }
        let depth = tex.depth(node);
        let (children, moved, new_table) = split_run(it, depth, cur, other, tables);
        let cur: &[Px] = if moved { other } else { cur };
        p.buf = it.buf ^ u8::from(moved);
        p.new_table = new_table;
        let painted_mask = children.iter().filter(|c| c.painted).fold(0u8, |m, c| m | 1 << c.octant);
        if p.refine {
            let missing = painted_mask & !tex.child_mask(node);
            if missing != 0 {
                let limits = tex.limits();
                if limits.frozen {
                    p.frozen_blocked = true;
                } else if depth >= limits.max_depth {
                    p.depth_limited = true;
                } else {
                    p.create = missing;
                    p.split = self.plan_split(tex, it, ctx.cands, scratch);
                }
            }
        }
        // Octants no pixel centre falls in. A fresh tree would not create them, and the
        // cell's own sample stands for them: its surface there lies between pixel centres
        // (a steep strip, a corner the surface just clips, the far side of a thin part).
        // Left alone such octants show as holes of the old colour once the view moves, so
        // they take the paint found on their own surface (coverage and visibility probed
        // there, see [`Walk::probe_octants`]), through the own sample. Only where every octant
        // a pixel sees takes paint (and so is created or exists): otherwise the own sample
        // also stands for an octant the stroke leaves alone. Existing children in unseen
        // octants (finer detail painted from closer up) take the same paint, with all
        // their descendants, as a fresh tree's own sample would.
        let seen = children.iter().fold(0u8, |m, c| m | 1 << c.octant);
        let potential = match &p.split {
            Some(g) => g.potential,
            None => tex.potential_mask(node),
        };
        let unseen = potential & !seen;
        // Only octants of a sliver's size are probed (an octant of more surface that no pixel
        // centre falls in lies off the stroke's rectangle or out of sight): probing costs
        // as much as the triangles crossing the octant.
        let pixel_area = (s.area / f64::from(s.count.max(1))) as f32;
        let octant_area = |o: u8| match &p.split {
            Some(g) => g.area[usize::from(o)],
            None => tex.octant_area(node, usize::from(o)),
        };
        let all_unseen = unseen;
        let unseen = (0..8u8)
            .filter(|&o| unseen & (1 << o) != 0 && octant_area(o) <= PROBE_MAX_PIXELS * pixel_area)
            .fold(0u8, |m, o| m | 1 << o);
        // The own sample also stands for the octants too big to probe: it may take the
        // probes' paint only when there are none.
        let own_may_take = all_unseen == unseen;
        let mixed = tex.is_mixed(node);
        let unseen_area: f32 = (0..8u8).filter(|&o| all_unseen & (1 << o) != 0).map(octant_area).sum();
        if all_unseen != 0
            && !mixed
            && s.painted == s.count
            && unseen_area <= UNSEEN_LEAK_PIXELS * pixel_area
            && self.cell_in_rect(&it.cell)
        {
            // All of it together is at most a pixel's worth of surface, and every pixel of
            // the cell is painted: it takes the cell's paint without probing (it can hide at
            // most a pixel's worth, item 6's bound), as the pixels around it do. Not in a
            // cell reaching past the stroke's rectangle: there the unseen surface may lie
            // beyond the pixels sampled, a strip pixels outside the paint (a face the view
            // grazes), which the probes find unpainted.
            let groups = self.groups_of_run(tex, node, cur, &s);
            if has_own {
                p.composites = groups;
                p.changed = true;
            }
            p.unseen = tex.child_mask(node) & all_unseen;
            p.unseen_groups = groups;
        } else if unseen != 0 {
            let allowance = UNSEEN_LEAK_PIXELS * pixel_area;
            // The cell's candidate triangles, found once for all its octants: those the
            // split just found, else those it inherits (or the BVH's).
            let mut own = Vec::new();
            let tris: &[u32] = if p.split.is_some() {
                scratch
            } else {
                self.cell_candidates(it, ctx.cands, &mut own);
                &own
            };
            // Slivers an edge of the paint crosses take its largest coverage only in cells of
            // at most two pixels (the paint then reaches at most about a pixel beyond the
            // edge); in larger ones a sliver can run far outside it.
            let strongest = cell_px <= 2.0 * LEAF_PIXELS;
            let may_take = own_may_take && children.iter().all(|c| c.painted);
            // A cell of at most two pixels painted all over takes the mean of its pixels
            // there (as one of a pixel does), what its children hold on average: they are
            // then often pruned back into it. Where it may, the probes only decide whether
            // it does (see [`ProbeStop`]).
            let takes_mean = strongest && s.painted == s.count;
            let stop = (may_take && takes_mean && !mixed).then_some(ProbeStop { area: unseen_area, allowance });
            let mut found = [OctantProbe::default(); 8];
            let complete = self.probe_octants(mixed, &it.cell, unseen, tris, stop, &mut found);
            let probes = || (0..8u8).filter(|&o| unseen & (1 << o) != 0).map(|o| (o, &found[usize::from(o)]));
            let whole = if !complete {
                Some(self.groups_of_run(tex, node, cur, &s))
            } else if may_take {
                let mut all = OctantProbe::default();
                for (_, pr) in probes() {
                    all.merge(pr, mixed, self.cos_threshold);
                }
                match all.paint(self.erase, self.cos_threshold, allowance, strongest) {
                    Some(_) if takes_mean => Some(self.groups_of_run(tex, node, cur, &s)),
                    w => w,
                }
            } else {
                None
            };
            match whole {
                Some(groups) => {
                    if has_own {
                        p.composites = groups;
                        p.changed = true;
                    }
                    p.unseen = tex.child_mask(node) & unseen;
                    p.unseen_groups = groups;
                }
                None => {
                    // The own sample cannot carry the paint for all of them (it also stands
                    // for an octant a pixel sees unpainted, at the paint's edge, or the paint
                    // would reach too much hidden surface):
                    // each unseen octant that takes paint on its own surface gets it in a
                    // child of its own, created where it is missing (a leaf with no pixel
                    // centre, in a cell being refined: no split below pixel size).
                    for (o, pr) in probes() {
                        if let Some(groups) = pr.paint(self.erase, self.cos_threshold, allowance, strongest) {
                            p.own_children.push((o, groups));
                        }
                    }
                    let want = p.own_children.iter().fold(0u8, |m, c| m | 1 << c.0) & !tex.child_mask(node);
                    let limits = tex.limits();
                    if want != 0 && p.refine && !limits.frozen && depth < limits.max_depth {
                        p.create |= want;
                        if p.split.is_none() && !tex.is_split(node) {
                            p.split = self.plan_split(tex, it, ctx.cands, scratch);
                        }
                    }
                    if has_own {
                        p.orphans = true;
                    }
                }
            }
        } else if has_own {
            p.orphans = true;
        }
        let base = it.a as u32;
        p.children =
            children.iter().filter(|c| c.painted).map(|c| ChildRun { a: base + c.a, b: base + c.b, ..*c }).collect();
        p.kind_of_children = Some(Kind::Paint);
        p
    }

    /// Plans a cell painted whole with coverage `c` (and, later, its existing descendants).
    #[allow(clippy::too_many_arguments)]
    fn plan_whole(
        &self,
        tex: &Octex,
        it: &Item,
        c: f32,
        n_parent: Option<Vec3>,
        cur: &mut [Px],
        other: &mut [Px],
        tables: &[Vec<Summary>],
    ) -> Plan {
        let node = it.node;
        let cos_threshold = self.cos_threshold;
        let mut p = Plan { buf: it.buf, ..Plan::default() };
        let has_own = tex.holds_sample(node);
        let n = if cur.is_empty() { n_parent } else { Some(self.mean_normal(cur)) };
        if has_own && c > 0.0 {
            p.changed = true;
            p.composites = if tex.is_mixed(node) {
                // A thin part: paint only the samples facing the painted side.
                self.groups(tex, node, &[cur], n.map(|n| (n, c)), cos_threshold)
            } else {
                [(None, c)].into_iter().collect()
            };
        }
        if tex.is_leaf(node) {
            return p;
        }
        if tex.is_mixed(node) {
            // A thin part painted whole stands, on a fresh tree, for everything below it:
            // every node below takes its groups as a lookup there would read them.
            if c > 0.0 {
                p.unseen = tex.child_mask(node);
                p.unseen_groups = self.groups(tex, node, &[cur], n.map(|n| (n, c)), cos_threshold);
            }
            return p;
        }
        let (children, moved, new_table) = split_run(it, tex.depth(node), cur, other, tables);
        p.buf = it.buf ^ u8::from(moved);
        p.new_table = new_table;
        let mask = tex.child_mask(node);
        // Every existing child, in octant order; those no pixel sees get an empty run where
        // they would start (runs stay in order).
        let base = it.a as u32;
        let mut at = base;
        for o in (0..8u8).filter(|&o| mask & (1 << o) != 0) {
            let r = match children.iter().find(|r| r.octant == o) {
                Some(r) => ChildRun { a: base + r.a, b: base + r.b, ..*r },
                None => ChildRun { octant: o, painted: false, a: at, b: at, table: Table::Sorted },
            };
            at = r.b;
            p.children.push(r);
        }
        p.kind_of_children = Some(Kind::Whole { c, n });
        p
    }

    /// Carries out a cell's plan and queues its children for the next level.
    #[allow(clippy::too_many_arguments)]
    fn apply(
        &self,
        tex: &mut Octex,
        it: &Item,
        p: &mut Plan,
        b0: &[Px],
        b1: &[Px],
        tables: &mut Vec<Vec<Summary>>,
        found: &[u32],
        out: &mut Out,
    ) -> Result<()> {
        let node = it.node;
        let cos_threshold = self.cos_threshold;
        let report = &mut *out.report;
        report.frozen_blocked |= p.frozen_blocked;
        report.depth_limited |= p.depth_limited;
        let grown = if !p.refine {
            false
        } else if p.create == 0 {
            !(p.frozen_blocked || p.depth_limited)
        } else if tex.touch_children_planned(node, &it.cell, self.surface, p.split.as_ref(), p.create)? {
            // New children inherit the node's samples: nothing looks different yet, so the
            // dirty region grows only where paint is composited.
            true
        } else {
            report.limit_hit = true;
            if let Some(fail) = self.fail_at_node_limit {
                return Err(fail());
            }
            false
        };
        let buf = if p.buf == 0 { b0 } else { b1 };
        if p.orphans && !grown {
            // Growth was blocked (or the cell is small enough): paint that falls where no
            // child exists goes to the node's own sample. (After a successful split such
            // pixels lie in no potential child, a rounding at a cell face, and are dropped.)
            let orphans: Few<&[Px], 8> = p
                .children
                .iter()
                .filter(|r| tex.probe_child(node, usize::from(r.octant)).is_none())
                .map(|r| &buf[r.a as usize..r.b as usize])
                .collect();
            if !orphans.is_empty() {
                p.composites = self.groups(tex, node, &orphans, None, cos_threshold);
                p.changed = true;
            }
        }
        if p.changed {
            let (t, ch) = (self.target, self.channel);
            if tex.is_mixed(node) {
                self.composite_by_lookup(tex, node, &p.composites, &StoredGroups::of(&p.composites));
            } else {
                tex.composite_pieces(node, &p.composites, ch, |v, c| lerp(v, t, c));
            }
            report.changed_nodes.push(node);
            report.dirty = report.dirty.union(&it.cell);
        }
        let mixed_above = tex.is_mixed(node);
        let unseen = (0..8u8).filter(|o| p.unseen & (1 << o) != 0).map(|o| (o, &p.unseen_groups));
        for (o, groups) in unseen.chain(p.own_children.iter().map(|(o, g)| (*o, g))) {
            if groups.is_empty() {
                continue;
            }
            if let Some(root) = tex.probe_child(node, usize::from(o)) {
                let cell = it.cell.octant(usize::from(o));
                out.tasks.push(SubtreeTask { root, cell, groups: *groups, mixed_above });
            }
        }
        let new_id = p.new_table.take().map(|t| {
            tables.push(t);
            (tables.len() - 1) as u32
        });
        let Some(kind) = p.kind_of_children else { return Ok(()) };
        // Children of a node split here inherit the triangles found for it; others go on
        // with what their parent inherited.
        let cands = if p.split.is_some() {
            let start = out.cands.len() as u32;
            out.cands.extend_from_slice(found);
            (start, found.len() as u32)
        } else {
            NO_CANDIDATES
        };
        for r in p.children.iter() {
            let Some(child) = tex.probe_child(node, usize::from(r.octant)) else { continue };
            let table = match r.table {
                Table::Buckets { id: NEW_TABLE, lo, len } => {
                    Table::Buckets { id: new_id.unwrap_or(NEW_TABLE), lo, len }
                }
                Table::Bucket { id: NEW_TABLE, index } => Table::Bucket { id: new_id.unwrap_or(NEW_TABLE), index },
                t => t,
            };
            out.next.push(Item {
                node: child,
                cell: it.cell.octant(usize::from(r.octant)),
                a: r.a as usize,
                b: r.b as usize,
                buf: p.buf,
                table,
                kind,
                cands,
            });
        }
        Ok(())
    }

    /// Paints the subtrees `tasks` ([`Walk::fold_subtree`]), then empties the list: on all
    /// cores when `parallel`, [`FOLD_TASKS`] at a time, each fold reading the tree and
    /// logging its writes, the logs then written in the tasks' order (a fold whose log
    /// outgrows its room runs again alone); else one by one, each writing as it goes.
    /// Either way the tree ends as painting the subtrees one after the other leaves it.
    fn paint_subtrees(
        &self,
        tex: &mut Octex,
        tasks: &mut Vec<SubtreeTask>,
        parallel: bool,
        report: &mut StrokeReport,
        buffers: &mut SubtreeBuffers,
        collapsed: &mut Collapsed,
    ) {
        let alone = |tex: &mut Octex,
                     t: &SubtreeTask,
                     report: &mut StrokeReport,
                     buffers: &mut SubtreeBuffers,
                     collapsed: &mut Collapsed| {
            let Collapsed { blocks, roots } = collapsed;
            let mut sink = Direct { tex, roots };
            let mut log = OpLog::default();
            if let Some(stored) = self.fold_subtree(&mut sink, t, buffers, &mut log, blocks, &mut report.changed_nodes)
            {
                self.write_log(sink.tex, sink.roots, &mut log, 0, &t.groups, &stored);
            }
            report.dirty = report.dirty.union(&t.cell);
        };
        if !parallel || (tasks.len() < 2 && self.parallel != Parallel::Always) {
            for t in tasks.iter() {
                alone(tex, t, report, buffers, collapsed);
            }
            tasks.clear();
            return;
        }
        for chunk in tasks.chunks(FOLD_TASKS) {
            let shared: &Octex = tex;
            let budget = std::sync::atomic::AtomicUsize::new(FOLD_BUDGET);
            let logs: Vec<(SubtreeLog, Option<StoredGroups>)> = chunk
                .par_iter()
                .with_min_len(1)
                .map_init(SubtreeBuffers::default, |b, t| {
                    let mut l = SubtreeLog::default();
                    let mut sink = Beside { tex: shared, budget: &budget };
                    let stored = self.fold_subtree(&mut sink, t, b, &mut l.log, &mut l.blocks, &mut l.changed);
                    (l, stored)
                })
                .collect();
            for (t, (mut l, stored)) in chunk.iter().zip(logs) {
                #[cfg(test)]
                FOLDS_AGAIN_AND_LOGGED.with(|c| {
                    let (again, logged) = c.get();
                    c.set(if l.log.given_up { (again + 1, logged) } else { (again, logged + 1) });
                });
                if l.log.given_up {
                    alone(tex, t, report, buffers, collapsed);
                    continue;
                }
                if let Some(stored) = stored {
                    let offset = collapsed.blocks.len() as u32;
                    collapsed.blocks.extend_from_slice(&l.blocks);
                    self.write_log(tex, &mut collapsed.roots, &mut l.log, offset, &t.groups, &stored);
                }
                report.changed_nodes.extend_from_slice(&l.changed);
                report.dirty = report.dirty.union(&t.cell);
            }
        }
        tasks.clear();
    }

    /// Writes the ops of `log` (and empties it): each take as [`Walk::write_take`] writes
    /// it, each collapse as the leaf the prune would leave, its blocks (a range of the
    /// stroke's [`Collapsed::blocks`] from `offset`) queued in `roots` for the prune.
    fn write_log(
        &self,
        tex: &mut Octex,
        roots: &mut rustc_hash::FxHashMap<u32, (u32, u32, u32)>,
        log: &mut OpLog,
        offset: u32,
        groups: &Composites,
        stored: &StoredGroups,
    ) {
        for (n, op) in log.ops.drain(..) {
            match op {
                Op::Take(take) => self.write_take(tex, n, take, groups, stored),
                Op::Collapse(i) => {
                    let leaf = &log.collapses[i as usize];
                    tex.collapse_into(n.0, &leaf.record.0, leaf.code);
                    #[cfg(test)]
                    COLLAPSED_NODES.with(|c| c.set(c.get() + leaf.removed as usize));
                    roots.insert(n.0, (leaf.blocks.0 + offset, leaf.blocks.1 + offset, leaf.removed));
                }
            }
        }
        log.collapses.clear();
    }

    /// Composites the task's groups into every node of its subtree that holds a sample:
    /// the subtree takes its ancestor's paint as a whole (see [`Plan::unseen`]). Below a
    /// thin part (`mixed_above`), a one-sided cell takes only the group facing its own
    /// surface, and none when it faces away from all of them (the other side of a wing
    /// holds no pixel of this view).
    ///
    /// The paint and the prune after the walk are folded together here (when the prune is
    /// lossless, [`Walk::fold`]): the subtree is walked depth first and each node's outcome
    /// is worked out from its children's before anything is written ([`Fold`]). Where the
    /// prune would take every child of a node away (a region painted evenly by a hard
    /// stroke), nothing below is written: the node ends as a leaf in its parent's outcome,
    /// and the highest node that ends so is written as that leaf, with the blocks below it
    /// queued on `blocks` for the prune to free ([`Collapsed`]). Elsewhere the nodes are
    /// written as painting them one by one writes them, and the prune decides.
    ///
    /// The writes go to `log`, for the caller to write with [`Walk::write_log`] (the sink
    /// may write them before, as the log fills). Returns what that needs besides the
    /// task, its stored groups; `None` when there is nothing to write (or the fold gave
    /// up).
    fn fold_subtree<S: FoldSink>(
        &self,
        sink: &mut S,
        task: &SubtreeTask,
        buffers: &mut SubtreeBuffers,
        log: &mut OpLog,
        blocks: &mut Vec<(u32, u8)>,
        changed: &mut Vec<NodeId>,
    ) -> Option<StoredGroups> {
        let groups = &task.groups;
        if groups.is_empty() {
            return None;
        }
        let stored = StoredGroups::of(groups);
        // Below a thin part, one-sided nodes are decided by the triangles in their cells
        // ([`Walk::lookup_group`]), unless some group paints every sample. Those triangles
        // are the box query of each cell; a child's are its parent's filtered by the same
        // test, in the same order (a subset of the parent's, as the child's cell lies in
        // the parent's), so one query at the subtree's root serves the whole subtree.
        let by_triangles = task.mixed_above && groups.iter().all(|g| g.0.is_some());
        let SubtreeBuffers { tris, folds } = buffers;
        tris.clear();
        folds.clear();
        if by_triangles {
            let mut ids = Vec::new();
            self.surface.query_box(&task.cell, &mut ids);
            tris.extend(ids.iter().map(|&tri| SubtreeTri {
                tri,
                vote: stored.pick(self.surface.normal(tri), self.cos_threshold).map_or(NO_VOTE, |i| i as u8),
                bounds: crate::mesh::bvh::triangle_box(self.surface.triangle(tri)),
            }));
        }
        let hi = tris.len() as u32;
        {
            let tex = sink.tex();
            let ch = self.channel;
            let cx = FoldCx {
                groups,
                stored: &stored,
                mixed_above: task.mixed_above,
                by_triangles,
                cos_t: tex.normal_threshold_deg().to_radians().cos(),
                picks: TagPicks::default(),
                range: tex.extra_range(ch),
                ty: tex.channel(ch).ty,
                target: (tex.channel_count() == 1 && tex.record_bytes() <= FOLD_RECORD).then(|| {
                    let mut r = FoldRecord::ZERO;
                    tex.channel(ch).ty.encode(self.target, &mut r.0[..tex.record_bytes()]);
                    r
                }),
            };
            let mut bufs = FoldBuffers { tris, folds, log, blocks, changed };
            let root = task.root;
            if let Fold::Leaf(leaf) = self.fold_node(sink, root, &task.cell, (0, hi), false, &cx, &mut bufs) {
                self.log_leaf(sink, root, leaf, &cx, &mut bufs);
            }
        }
        (!log.given_up).then_some(stored)
    }

    /// Logs the writes of node `n`'s take (nothing for [`Take::Nothing`]), spilling a full
    /// log into the sink.
    fn log_take<S: FoldSink>(&self, sink: &mut S, n: NodeId, take: Take, cx: &FoldCx, bufs: &mut FoldBuffers) {
        if take != Take::Nothing {
            bufs.log.ops.push((n, Op::Take(take)));
            self.spill_full(sink, cx, bufs);
        }
    }

    /// Logs the writes of a leaf a fold worked out for node `n`: as painted, or, where its
    /// subtree collapses into it, as the leaf the prune would leave ([`Walk::write_log`]).
    fn log_leaf<S: FoldSink>(&self, sink: &mut S, n: NodeId, leaf: FoldLeaf, cx: &FoldCx, bufs: &mut FoldBuffers) {
        if !leaf.collapsed() {
            self.log_take(sink, n, leaf.take, cx, bufs);
            return;
        }
        bufs.log.ops.push((n, Op::Collapse(bufs.log.collapses.len() as u32)));
        bufs.log.collapses.push(leaf);
        self.spill_full(sink, cx, bufs);
    }

    #[inline]
    fn spill_full<S: FoldSink>(&self, sink: &mut S, cx: &FoldCx, bufs: &mut FoldBuffers) {
        if bufs.log.bytes() >= bufs.log.room && !bufs.log.given_up && !sink.spill(self, bufs.log, cx) {
            bufs.log.given_up = true;
        }
    }

    /// How node `n` of a subtree [`Walk::fold_subtree`] paints takes the paint, read before
    /// anything is written; `lookup` is [`Walk::lookup_group`] of the node's cell for a tag.
    fn take(&self, tex: &Octex, n: NodeId, node: &Node, cx: &FoldCx, lookup: impl FnOnce(u8) -> Option<usize>) -> Take {
        use crate::tree::normal;
        // (`Octex::holds_sample`, `sample_count` and `is_mixed` of the record read once.)
        if !(node.exists == 0 || node.exists != node.potential) {
            return Take::Nothing;
        }
        let one = node.flags & flag::EXTRAS == 0 || tex.sample_count(n) == 1;
        let mixed = node.flags & flag::MIXED != 0;
        if cx.mixed_above && !mixed && one {
            // A one-sided node below a thin part takes what a lookup of its surface
            // would read where the thin part's cell stands for it (a fresh tree): the
            // group whose stored (quantized) normal is closest to the surface normal,
            // if within the threshold, else nothing (the untagged sample). Decided
            // from the node's own triangles, by area, not from its quantized tag: at a
            // crease of about the threshold's angle the tag alone picks the other way.
            let code = tex.primary_normal_code(n);
            let Some(k) = lookup(code) else {
                return Take::Nothing;
            };
            let (g, cov) = cx.groups[k];
            if normal::decode(code).is_some() {
                // Its one sample is what every lookup of it reads: paint it, keep its tag.
                return Take::Primary { cov, normal: None, code: None };
            }
            // (`Octex::composite` tags the one sample of a one-sided node in place.)
            let code = g.and_then(|d| d.try_normalize()).map(normal::encode);
            return Take::Primary { cov, normal: g, code };
        }
        if cx.mixed_above {
            return Take::ByLookup;
        }
        let &[(g, cov)] = &cx.groups[..] else { return Take::Pieces };
        if !one {
            return Take::Pieces;
        }
        // What `Octex::composite` does with one piece on a node of one sample: paint it,
        // and tag it (untagged, one-sided) or merge the tags (within the threshold); a new
        // tagged sample otherwise.
        let Some(dir) = g.and_then(|d| d.try_normalize()) else {
            return Take::Primary { cov, normal: g, code: None };
        };
        let code = tex.primary_normal_code(n);
        match normal::decode(code) {
            None if !mixed => Take::Primary { cov, normal: g, code: Some(normal::encode(dir)) },
            None => Take::Pieces,
            Some(nd) if nd.dot(dir) >= cx.cos_t => {
                let avg = normal::encode((nd + dir).try_normalize().unwrap_or(dir));
                Take::Primary { cov, normal: g, code: (avg != code).then_some(avg) }
            }
            Some(_) => Take::Pieces,
        }
    }

    /// Writes `take` into node `n` as painting node by node does.
    fn write_take(&self, tex: &mut Octex, n: NodeId, take: Take, groups: &Composites, stored: &StoredGroups) {
        let (t, ch) = (self.target, self.channel);
        match take {
            Take::Nothing => {}
            Take::Primary { cov, normal, .. } => tex.composite(n, normal, ch, |v| lerp(v, t, cov)),
            Take::ByLookup => self.composite_by_lookup(tex, n, groups, stored),
            Take::Pieces => tex.composite_pieces(n, groups, ch, |v, c| lerp(v, t, c)),
        }
    }

    /// Paints the subtree at `n` (cell `cell`, its triangles `lo..hi` of the buffers' list)
    /// and works out what the prune after the walk leaves of it: [`Fold::Leaf`], nothing
    /// written yet, or [`Fold::Written`].
    #[allow(clippy::too_many_arguments)]
    fn fold_node<S: FoldSink>(
        &self,
        sink: &mut S,
        n: NodeId,
        cell: &Aabb,
        (lo, hi): (u32, u32),
        alike: bool,
        cx: &FoldCx,
        bufs: &mut FoldBuffers,
    ) -> Fold {
        let node = sink.tex().nodes[n.0 as usize];
        // Without `alike`, `lo..hi` are the node's triangles, and they may all vote alike
        // (then so do its descendants', subsets of them). With it, `lo..hi` are an
        // ancestor's, all voting alike, and the node's are those of them that meet its
        // cell: filtered only where the lookup needs them, where the node's tag votes
        // otherwise (the vote wins where one of them has area in the cell, and where none
        // does the tag decides, the vote again when it votes alike).
        let from_above = alike;
        let alike = from_above || {
            let t = &bufs.tris[lo as usize..hi as usize];
            t.first().is_some_and(|f| t[1..].iter().all(|e| e.vote == f.vote))
        };
        let lookup = |code: u8| {
            if !from_above {
                let t = &bufs.tris[lo as usize..hi as usize];
                return self.lookup_group(cell, cx.groups, cx.stored, code, t, alike, &cx.picks);
            }
            let vote = bufs.tris[lo as usize].vote;
            let vote = (vote != NO_VOTE).then_some(usize::from(vote));
            if cx.groups.iter().all(|g| g.0.is_some()) && cx.picks.pick(code, cx.stored, self.cos_threshold) == vote {
                return vote;
            }
            let s = bufs.tris.len();
            for i in lo as usize..hi as usize {
                let e = bufs.tris[i];
                if e.bounds.overlaps(cell) {
                    bufs.tris.push(e);
                }
            }
            let r = self.lookup_group(cell, cx.groups, cx.stored, code, &bufs.tris[s..], true, &cx.picks);
            bufs.tris.truncate(s);
            r
        };
        let take = self.take(sink.tex(), n, &node, cx, lookup);
        if take != Take::Nothing {
            bufs.changed.push(n);
        }
        let start = bufs.blocks.len() as u32;
        let base = bufs.folds.len();
        for o in (0..8).filter(|o| node.exists & (1 << o) != 0) {
            let k = NodeId(node.slot_of(o));
            let cc = cell.octant(o);
            let f = if alike {
                self.fold_node(sink, k, &cc, (lo, hi), true, cx, bufs)
            } else {
                let s = bufs.tris.len();
                if cx.by_triangles {
                    // (The test of `Surface::triangle_overlaps_box`, on the bounds kept.)
                    for i in lo as usize..hi as usize {
                        let e = bufs.tris[i];
                        if e.bounds.overlaps(&cc) {
                            bufs.tris.push(e);
                        }
                    }
                }
                let f = self.fold_node(sink, k, &cc, (s as u32, bufs.tris.len() as u32), false, cx, bufs);
                bufs.tris.truncate(s);
                f
            };
            if bufs.log.given_up {
                bufs.folds.truncate(base);
                return Fold::Written;
            }
            bufs.folds.push(f);
        }
        let leaf = self.fold_prune(sink.tex(), n, &node, take, &bufs.folds[base..], start, cx, bufs.blocks);
        if let Some(leaf) = leaf {
            bufs.folds.truncate(base);
            return Fold::Leaf(leaf);
        }
        for (i, o) in (base..).zip((0..8).filter(|o| node.exists & (1 << o) != 0)) {
            if let Fold::Leaf(l) = bufs.folds[i] {
                self.log_leaf(sink, NodeId(node.slot_of(o)), l, cx, bufs);
            }
        }
        bufs.folds.truncate(base);
        self.log_take(sink, n, take, cx, bufs);
        Fold::Written
    }

    /// What the prune after the walk makes of node `n`, taking `take`, whose children's
    /// outcomes are `folds`: a leaf of one sample when the node ends as one (it was one, or
    /// every child ends as one that the prune then removes), its blocks queued on
    /// `blocks` (from `start`) in the order the prune frees them; `None` when the prune
    /// keeps children, or when the outcome is not one this fold works out (tagged extra
    /// samples, a thin part's node, a lossy prune).
    #[allow(clippy::too_many_arguments)]
    fn fold_prune(
        &self,
        tex: &Octex,
        n: NodeId,
        node: &Node,
        take: Take,
        folds: &[Fold],
        start: u32,
        cx: &FoldCx,
        blocks: &mut Vec<(u32, u8)>,
    ) -> Option<FoldLeaf> {
        if !self.fold || node.flags & flag::EXTRAS != 0 {
            return None;
        }
        let painted = match take {
            Take::Nothing => false,
            Take::Primary { .. } => true,
            Take::ByLookup | Take::Pieces => return None,
        };
        if folds.iter().any(|f| matches!(f, Fold::Written)) {
            return None;
        }
        let leaves = || folds.iter().filter_map(|f| if let Fold::Leaf(l) = f { Some(l) } else { None });
        // The prune visits dirty nodes only: one nothing marked stays as it is.
        if !(folds.is_empty() || painted || node.flags & flag::DIRTY != 0 || leaves().any(FoldLeaf::changed)) {
            return None;
        }
        let mut code = tex.primary_normal_code(n);
        let full = matches!(take, Take::Primary { cov, .. } if cov >= 1.0);
        let mut record = match cx.target {
            // Full coverage on the one channel: the record is the target's, whatever it was.
            Some(t) if full => t,
            _ => FoldRecord::of(tex, n),
        };
        if let Take::Primary { cov, code: c, .. } = take {
            if !(full && cx.target.is_some()) {
                let part = &mut record.0[cx.range.clone()];
                let v = cx.ty.decode(part);
                cx.ty.encode(lerp(v, self.target, cov), part);
            }
            if let Some(c) = c {
                code = c;
            }
        }
        if folds.is_empty() {
            let block =
                (node.first_child != crate::tree::NONE).then(|| (node.first_child, node.potential.count_ones() as u8));
            return Some(FoldLeaf { record, code, painted, take, blocks: (start, start), removed: 0, block });
        }
        // `Octex::prune_node` on children that are all leaves of one sample (a lossless
        // prune compares their records' bytes).
        let nl = folds.len();
        if node.exists == node.potential {
            let own = leaves().filter(|l| l.record == record).count();
            let mut best = (own, None);
            for a in leaves() {
                if best.0 == nl {
                    break;
                }
                let m = leaves().filter(|b| b.record == a.record).count();
                if m > best.0 {
                    best = (m, Some((a.record, a.code)));
                }
            }
            if best.0 < 2 && node.potential.count_ones() > 1 {
                return None;
            }
            if let Some((r, c)) = best.1 {
                record = r;
                code = c;
            }
        }
        if !leaves().all(|l| l.record == record) {
            return None;
        }
        // Every child goes: what the prune frees below them, then the blocks of the
        // children that are split leaves, then the node's own block.
        blocks.extend(leaves().filter_map(|l| l.block));
        blocks.push((node.first_child, node.potential.count_ones() as u8));
        let removed = leaves().map(|l| l.removed + 1).sum();
        Some(FoldLeaf { record, code, painted, take, blocks: (start, blocks.len() as u32), removed, block: None })
    }

    /// Composites `groups` (a thin part's paint) into the samples of `n` as a lookup where
    /// the thin part's cell (on a fresh tree) stands for them would read it: each group goes
    /// to the sample facing it, as [`Octex::composite_pieces`] does (merging its normal into
    /// the closest tag within the threshold, or making a sample of its own); and a tagged
    /// sample no group lands on takes the group a lookup with its normal would read there
    /// (its quantized normal closest within the threshold), so that an older tag near a
    /// group's side but not the closest to it does not keep its old colour.
    fn composite_by_lookup(&self, tex: &mut Octex, n: NodeId, groups: &Composites, stored: &StoredGroups) {
        let (t, ch) = (self.target, self.channel);
        if groups.iter().all(|g| g.0.is_some()) {
            let tags: Few<Vec3, 8> = tex.node_samples(n, ch).iter().filter_map(|s| s.0).take(8).collect();
            // The tags the groups land on: the closest to each within the threshold.
            let mut hit = [false; 8];
            for &(g, _) in groups.iter() {
                let Some(g) = g.and_then(|g| g.try_normalize()) else { continue };
                let best = (0..tags.len()).map(|k| (k, tags[k].dot(g))).max_by(|a, b| a.1.total_cmp(&b.1));
                if let Some((k, d)) = best {
                    if d >= self.cos_threshold {
                        hit[k] = true;
                    }
                }
            }
            let mut extra: Few<(Vec3, f32), 8> = Few::default();
            for (k, &m) in tags.iter().enumerate() {
                if hit[k] {
                    continue;
                }
                if let Some(i) = stored.pick(m, self.cos_threshold) {
                    extra.push((m, groups[i].1));
                }
            }
            for &(m, c) in extra.iter() {
                // `m` is its own closest tag: this paints that sample and leaves its tag.
                tex.composite(n, Some(m), ch, |v| lerp(v, t, c));
            }
        }
        tex.composite_pieces(n, groups, ch, |v, c| lerp(v, t, c));
    }

    /// Which of `groups` a lookup reads on the surface in `cell` where a thin part's cell
    /// holding them stands for it: each triangle crossing `cell` votes, by the area it has
    /// there, for the group whose quantized normal is closest to its own within the
    /// threshold (or for none). `None` when "none" wins; the node's tag `code` decides when
    /// no triangle is found. `tris` are the cell's box query ([`Surface::query_box`]) with their votes,
    /// `stored` the groups' [`StoredGroups`].
    ///
    /// `alike` says that every triangle of `tris` votes as the first does (known from the
    /// cell's parent, whose triangles include them); `picks` caches what each tag votes.
    #[allow(clippy::too_many_arguments)]
    fn lookup_group(
        &self,
        cell: &Aabb,
        groups: &Composites,
        stored: &StoredGroups,
        code: u8,
        tris: &[SubtreeTri],
        alike: bool,
        picks: &TagPicks,
    ) -> Option<usize> {
        if let Some(i) = groups.iter().position(|g| g.0.is_none()) {
            // Paint for every sample: every lookup reads it.
            return Some(i);
        }
        let mut poly = [Vec3::ZERO; 12];
        // The area of triangle `k` in the cell, when it has some.
        let area_in = |k: u32, poly: &mut [Vec3; 12]| {
            let n = crate::geom::clip_polygon(self.surface.triangle(k), cell, poly);
            if n < 3 {
                return None;
            }
            let (area, _) = polygon_area_centroid(&poly[..n], false);
            (area > 0.0 || area.is_nan()).then_some(area)
        };
        let vote_of = |e: &SubtreeTri| (e.vote != NO_VOTE).then_some(usize::from(e.vote));
        if let Some(first) = tris.first() {
            let vote = vote_of(first);
            if alike || tris[1..].iter().all(|e| e.vote == first.vote) {
                // Every triangle votes alike (most cells: a smooth patch): that vote wins
                // as soon as one of them has area in the cell, so clip only until one does;
                // and not at all when the node's tag, which decides where none has, votes
                // alike too (most cells again: the tag came from that surface's paint).
                let by_tag = picks.pick(code, stored, self.cos_threshold);
                if by_tag == vote || tris.iter().any(|e| area_in(e.tri, &mut poly).is_some()) {
                    return vote;
                }
                return by_tag;
            }
        }
        let mut votes = [0.0f32; MAX_GROUPS + 1];
        let mut any = false;
        for e in tris {
            let Some(area) = area_in(e.tri, &mut poly) else { continue };
            any = true;
            votes[vote_of(e).unwrap_or(MAX_GROUPS)] += area;
        }
        if !any {
            return picks.pick(code, stored, self.cos_threshold);
        }
        let (i, _) = votes.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
        (i < MAX_GROUPS).then_some(i)
    }

    /// The split of the item's node when it is not split yet, from the candidate triangles
    /// it inherits (those whose bounds meet the cell) or else from the BVH; the candidates
    /// are left in `scratch`.
    fn plan_split(&self, tex: &Octex, it: &Item, inherited: &[u32], scratch: &mut Vec<u32>) -> Option<ChildGeometry> {
        if tex.is_split(it.node) {
            return None;
        }
        self.cell_candidates(it, inherited, scratch);
        Some(tex.split_geometry(&it.cell, self.surface, scratch))
    }

    /// The triangles that may cross the item's cell (a superset), into `out`: those it
    /// inherits whose bounds meet the cell, or else from the BVH.
    fn cell_candidates(&self, it: &Item, inherited: &[u32], out: &mut Vec<u32>) {
        out.clear();
        if it.cands == NO_CANDIDATES {
            self.surface.query_box(&it.cell, out);
        } else {
            let (start, len) = (it.cands.0 as usize, it.cands.1 as usize);
            let cell = it.cell;
            out.extend(inherited[start..start + len].iter().copied().filter(|&t| {
                let [a, b, c] = *self.surface.triangle(t);
                cell.overlaps(&Aabb::new(a.min(b).min(c), a.max(b).max(c)))
            }));
        }
    }

    /// Probes the surface of the octants `mask` of `cell` (a cell of a thin part when
    /// `mixed`), which no pixel centre falls in: each front-facing piece of the triangles
    /// `tris` (a superset of those crossing the cell) inside such an octant is probed at its
    /// centroid and near its corners, each probe taking the coverage of the pixel it falls in
    /// when it passes the depth test against that pixel (what a pixel centre there would have
    /// taken). Each triangle is clipped to the cell once and split among the octants (in the
    /// cell's centred coordinates, as the tree splits it), not clipped to each octant.
    ///
    /// What it finds goes to `out` (fresh records: written in place, as a returned array
    /// of 2 KB would be copied). With `stop`, it may return early, `false` with what it
    /// found so far, once the rule there shows what all of it would decide; otherwise it
    /// returns `true`.
    fn probe_octants(
        &self,
        mixed: bool,
        cell: &Aabb,
        mask: u8,
        tris: &[u32],
        stop: Option<ProbeStop>,
        out: &mut [OctantProbe; 8],
    ) -> bool {
        let m = self.images.projected.screen_from_model();
        // Over all octants (for `stop`): area probed, area hidden or facing away, and
        // whether a visible probe took paint.
        let (mut probed, mut leak, mut painted) = (0.0f32, 0.0f32, false);
        let c = cell.center();
        let (lo, hi) = (cell.min - c, cell.max - c);
        let mut poly = [Vec3::ZERO; 16];
        for &t in tris {
            let world = self.surface.triangle(t);
            let tri = [world[0] - c, world[1] - c, world[2] - c];
            let normal = self.surface.normal(t);
            let front = self.images.projected.front_facing(t);
            crate::geom::for_octant_pieces(&tri, lo, hi, mask, |o, piece| {
                let n = piece.len().min(poly.len());
                for (p, &v) in poly.iter_mut().zip(&piece[..n]) {
                    *p = c + Vec3::from(v);
                }
                if !front {
                    // Facing away: only its area counts.
                    let area = polygon_area_centroid(&poly[..n], false).0;
                    if area <= 0.0 {
                        return;
                    }
                    let out = &mut out[o];
                    probed += area;
                    leak += area;
                    if !mixed || out.back.len() == out.back.items.len() {
                        out.leak += area;
                    } else {
                        out.back.push((normal, area));
                    }
                    return;
                }
                let (area, centroid) = polygon_area_centroid(&poly[..n], true);
                if area <= 0.0 {
                    return;
                }
                let out = &mut out[o];
                probed += area;
                // The centroid and points of the piece near each of its corners.
                let probes =
                    std::iter::once(centroid).chain(poly[..n].iter().map(|&v| centroid + (v - centroid) * 0.8));
                let (mut total, mut visible, mut csum) = (0u32, 0u32, 0.0f32);
                for q in probes {
                    total += 1;
                    if let Some(cov) = self.probe(m, q, normal) {
                        visible += 1;
                        csum += cov;
                        out.lo = out.lo.min(cov);
                        out.hi = out.hi.max(cov);
                    }
                }
                let hidden = area * (total - visible) as f32 / total as f32;
                out.leak += hidden;
                leak += hidden;
                painted |= csum > 0.0;
                if visible > 0 {
                    let a = area * visible as f32 / total as f32;
                    out.add(mixed, self.cos_threshold, normal * a, csum / visible as f32 * a, a);
                }
            });
            if let Some(stop) = stop {
                if painted && stop.settled(probed, leak) {
                    return false;
                }
            }
        }
        true
    }

    /// The coverage of the view at model-space point `q` of a front-facing surface with
    /// normal `normal`, when the point passes the depth test against the pixel it falls in
    /// (nothing drawn there in front of it, within [`PROBE_DEPTH_BASE`] and
    /// [`PROBE_DEPTH_SLOPE`]); `None` when it is hidden.
    #[inline]
    fn probe(&self, m: &glam::Mat4, q: Vec3, normal: Vec3) -> Option<f32> {
        let c = *m * q.extend(1.0);
        let vd = self.view_dir.dot(q - self.eye);
        if c.w <= 0.0 || vd < self.near {
            return Some(0.0);
        }
        let (x, y) = (c.x / c.w, c.y / c.w);
        if !(x >= 0.0 && y >= 0.0 && x.is_finite() && y.is_finite()) {
            return Some(0.0);
        }
        if let Some((z, _)) = self.images.depth.at(x as u32, y as u32) {
            let seen = self.near / z;
            let foot = vd / self.focal;
            // The slope's part of the tolerance only widens it: needed only when the
            // constant part alone fails (most probes lie on the surface the pixel shows).
            if seen < vd - foot * PROBE_DEPTH_BASE {
                let to_eye = (self.eye - q).normalize_or_zero();
                let cos = normal.dot(to_eye).abs().max(GRAZING_COS);
                let tan = (1.0 - cos * cos).sqrt() / cos;
                if seen < vd - foot * (PROBE_DEPTH_BASE + PROBE_DEPTH_SLOPE * tan) {
                    return None;
                }
            }
        }
        // In the steps a pixel sample keeps it in (see [`Px::new`]).
        let c = self.images.coverage.at(x as u32, y as u32).clamp(0.0, 1.0);
        Some((c * COVERAGE_ONE).round() / COVERAGE_ONE)
    }

    /// True when every corner of `cell` lies in front of the camera and projects inside the
    /// rectangle of the stroke's depth buffer: every pixel centre the cell's surface covers
    /// was sampled.
    fn cell_in_rect(&self, cell: &Aabb) -> bool {
        let m = self.images.projected.screen_from_model();
        let r = self.images.depth.rect();
        let (x0, y0, x1, y1) = (r.x0 as f32, r.y0 as f32, r.x1 as f32, r.y1 as f32);
        (0..8).all(|k| {
            Camera::project_with(m, cell.corner(k)).is_some_and(|q| q.x >= x0 && q.x <= x1 && q.y >= y0 && q.y <= y1)
        })
    }

    /// The cell's edge in pixels at the depth of its nearest corner (a bound on its size on
    /// screen near the pixels that see it).
    fn cell_px(&self, cell: &Aabb) -> f32 {
        let e = cell.extent();
        let mut near = f32::INFINITY;
        for k in 0..8 {
            near = near.min(self.view_dir.dot(cell.corner(k) - self.eye));
        }
        e.x * self.focal / near.max(self.near)
    }

    /// The mean normal of the pixels `pix` (of at most 64 of them, evenly spread: a cell
    /// that is not a thin part has normals within the merge threshold, and big cells have
    /// up to millions of pixels).
    fn mean_normal(&self, pix: &[Px]) -> Vec3 {
        let step = pix.len().div_ceil(64).max(1);
        pix.iter()
            .step_by(step)
            .fold(Vec3::ZERO, |a, q| a + self.surface.normal(q.tri))
            .try_normalize()
            .unwrap_or(Vec3::Z)
    }

    /// [`Walk::groups`] of a cell's whole run `run` with summary `s`: for a cell that is not
    /// a thin part, one group straight from the summary and the mean normal.
    fn groups_of_run(&self, tex: &Octex, node: NodeId, run: &[Px], s: &Summary) -> Composites {
        if tex.is_mixed(node) || run.is_empty() {
            return self.groups(tex, node, &[run], None, self.cos_threshold);
        }
        let c = if self.erase { f32::from(s.hi) / COVERAGE_ONE } else { s.mean_coverage() };
        let mut out = Composites::default();
        if c > 0.0 {
            out.push((Some(self.mean_normal(run)), c));
        }
        out
    }

    /// Groups the pixels of `runs` by normal (one group unless the node holds a thin part)
    /// and returns each group's mean normal and mean coverage (maximum when erasing).
    /// `fallback` (normal, coverage) is used when `runs` hold no pixel (whole painting of a
    /// cell no pixel sees).
    fn groups(
        &self,
        tex: &Octex,
        node: NodeId,
        runs: &[&[Px]],
        fallback: Option<(Vec3, f32)>,
        cos_threshold: f32,
    ) -> Composites {
        let mixed = tex.is_mixed(node);
        // (seed normal, sum of normals, coverage sum or max, count)
        let mut groups: Few<(Vec3, Vec3, f32, usize), MAX_GROUPS> = Few::default();
        let erase = self.erase;
        let add = |g: &mut (Vec3, Vec3, f32, usize), n: Vec3, c: f32| {
            g.1 += n;
            g.2 = if erase { g.2.max(c) } else { g.2 + c };
            g.3 += 1;
        };
        for q in runs.iter().flat_map(|r| r.iter()) {
            let n = self.surface.normal(q.tri);
            let c = q.coverage();
            let g = if !mixed {
                (!groups.is_empty()).then_some(0)
            } else {
                groups.iter().position(|g| g.0.dot(n) >= cos_threshold)
            };
            match g {
                Some(i) => add(&mut groups[i], n, c),
                None if groups.len() < MAX_GROUPS => groups.push((n, n, c, 1)),
                None => {
                    let i = (0..groups.len())
                        .max_by(|&a, &b| groups[a].0.dot(n).total_cmp(&groups[b].0.dot(n)))
                        .unwrap_or(0);
                    add(&mut groups[i], n, c);
                }
            }
        }
        if groups.is_empty() {
            if let Some((n, c)) = fallback {
                groups.push((n, n, c, 0));
            }
        }
        groups
            .iter()
            .filter_map(|&(seed, sum_n, sum_c, count)| {
                let c = if count == 0 || erase { sum_c } else { sum_c / count as f32 };
                (c > 0.0).then(|| (Some(sum_n.try_normalize().unwrap_or(seed)), c))
            })
            .collect()
    }
}

/// When [`Walk::probe_octants`] may stop early: in a cell that is not a thin part, whose
/// pixels are all painted, the unseen octants' surface takes the cell's paint when a visible
/// probe took paint and the hidden (or back-facing) surface found stays within `allowance`.
/// Once what is left to probe could not take it past, the outcome is settled.
#[derive(Debug, Clone, Copy)]
struct ProbeStop {
    /// The surface area of the octants probed (as the tree has it).
    area: f32,
    /// The hidden surface the paint may reach.
    allowance: f32,
}

impl ProbeStop {
    /// True when, after `probed` of the area was probed and `leak` of it found hidden, the
    /// rest cannot take the hidden surface past the allowance (with a margin of 1% of the
    /// area for the clipped pieces' rounding against the tree's areas).
    fn settled(&self, probed: f32, leak: f32) -> bool {
        leak + (self.area - probed).max(0.0) + 0.01 * self.area <= self.allowance
    }
}

/// What the probes of the surface of octants that no pixel centre falls in found (see
/// [`Walk::probe_octants`]).
#[derive(Debug, Clone, Copy)]
struct OctantProbe {
    /// Visible surface by normal (one group unless a thin part): the sum of its normals and
    /// of its coverages, weighted by area, and its area.
    groups: Few<(Vec3, f32, f32), MAX_GROUPS>,
    /// More directions than [`MAX_GROUPS`] were found (the paint cannot be kept apart).
    overflow: bool,
    /// Smallest and largest coverage of a visible probe.
    lo: f32,
    hi: f32,
    /// Hidden surface (and back-facing surface of a cell that is not a thin part).
    leak: f32,
    /// Back-facing pieces of a thin part (normal, area): they take paint only where a
    /// painted group faces them.
    back: Few<(Vec3, f32), 8>,
}

impl Default for OctantProbe {
    fn default() -> Self {
        OctantProbe {
            groups: Few::default(),
            overflow: false,
            lo: f32::INFINITY,
            hi: f32::NEG_INFINITY,
            leak: 0.0,
            back: Few::default(),
        }
    }
}

impl OctantProbe {
    /// Adds visible surface of area `a`: `n` and `c` are its normal and coverage times `a`.
    fn add(&mut self, mixed: bool, cos_threshold: f32, n: Vec3, c: f32, a: f32) {
        let g = if !mixed {
            (!self.groups.is_empty()).then_some(0)
        } else {
            let dir = n.normalize_or_zero();
            self.groups.iter().position(|g| g.0.normalize_or_zero().dot(dir) >= cos_threshold)
        };
        match g {
            Some(i) => {
                let g = &mut self.groups[i];
                g.0 += n;
                g.1 += c;
                g.2 += a;
            }
            None if self.groups.len() < MAX_GROUPS => self.groups.push((n, c, a)),
            None => self.overflow = true,
        }
    }

    /// Both probes' findings together.
    fn merge(&mut self, o: &OctantProbe, mixed: bool, cos_threshold: f32) {
        for &(n, c, a) in o.groups.iter() {
            self.add(mixed, cos_threshold, n, c, a);
        }
        self.overflow |= o.overflow;
        self.lo = self.lo.min(o.lo);
        self.hi = self.hi.max(o.hi);
        self.leak += o.leak;
        for &b in o.back.iter() {
            if self.back.len() < self.back.items.len() {
                self.back.push(b);
            } else {
                self.leak += b.1;
            }
        }
    }

    /// The samples to paint for what was probed (normal groups and their area-weighted mean
    /// coverage, the largest when erasing), or `None` when nothing visible takes paint, when
    /// the coverages spread by more than [`UNSEEN_SPREAD`], or when the paint would reach
    /// more than `allowance` of hidden surface or of back-facing surface that no sample
    /// facing it keeps apart.
    ///
    /// With `strongest`, coverages that spread further take the largest one instead (see
    /// [`UNSEEN_SPREAD`]); without, they refuse.
    fn paint(&self, erase: bool, cos_threshold: f32, allowance: f32, strongest: bool) -> Option<Composites> {
        if self.overflow || self.groups.is_empty() || self.hi <= 0.0 {
            return None;
        }
        let spread = self.hi - self.lo > UNSEEN_SPREAD;
        if spread && !strongest {
            return None;
        }
        // As a lookup compares them: the sample's normal as stored (8 bits, within about 20
        // degrees), the surface's exact.
        let stored = |g: Vec3| crate::tree::normal::decode(crate::tree::normal::encode(g)).unwrap_or(g);
        let facing = |n: Vec3| self.groups.iter().any(|g| stored(g.0).dot(n) >= cos_threshold);
        let leak = self.leak + self.back.iter().filter(|b| facing(b.0)).map(|b| b.1).sum::<f32>();
        if leak > allowance {
            return None;
        }
        let out: Composites = self
            .groups
            .iter()
            .filter_map(|&(n, csum, a)| {
                // (The mean, kept within the probes' range against rounding: a stroke never
                // stacks beyond its opacity.)
                let c = if erase || spread { self.hi } else { (csum / a).clamp(self.lo, self.hi) };
                (c > 0.0).then(|| (Some(n.normalize_or_zero()), c))
            })
            .collect();
        (!out.is_empty()).then_some(out)
    }
}

/// Cosines below this count as this in a probe's depth tolerance (slopes up to 20).
const GRAZING_COS: f32 = 0.05;

/// The area and (`with_centroid`) area-weighted centroid of a convex polygon.
#[inline]
fn polygon_area_centroid(poly: &[Vec3], with_centroid: bool) -> (f32, Vec3) {
    let (mut area, mut centroid) = (0.0f32, Vec3::ZERO);
    for i in 1..poly.len() - 1 {
        let a = 0.5 * (poly[i] - poly[0]).cross(poly[i + 1] - poly[0]).length();
        area += a;
        if with_centroid {
            centroid += (poly[0] + poly[i] + poly[i + 1]) * (a / 3.0);
        }
    }
    if area > 0.0 {
        (area, centroid / area)
    } else {
        (0.0, poly[0])
    }
}

/// The normals of a node's paint groups as the node stores them (8-bit codes), to choose
/// among them as a lookup does.
struct StoredGroups(Few<Option<Vec3>, MAX_GROUPS>);

impl StoredGroups {
    fn of(groups: &Composites) -> StoredGroups {
        use crate::tree::normal;
        StoredGroups(groups.iter().map(|&(g, _)| g.and_then(|g| normal::decode(normal::encode(g)))).collect())
    }

    /// The group a lookup with normal `m` reads: the closest stored normal within the
    /// threshold (`cos_threshold`), if any.
    fn pick(&self, m: Vec3, cos_threshold: f32) -> Option<usize> {
        let best =
            (0..self.0.len()).filter_map(|i| self.0[i].map(|g| (i, g.dot(m)))).max_by(|a, b| a.1.total_cmp(&b.1))?;
        (best.1 >= cos_threshold).then_some(best.0)
    }
}

/// The summary of a cell's run `run` (in the buffer that holds it).
fn summary(it: &Item, run: &[Px], tables: &[Vec<Summary>]) -> Summary {
    match it.table {
        Table::Buckets { id, lo, len } => Summary::of_all(&tables[id as usize][lo as usize..(lo + len) as usize]),
        Table::Bucket { id, index } => tables[id as usize][index as usize],
        Table::Sorted | Table::None => Summary::of(run),
    }
}

/// Levels of digits to group a run of `n` pixels by below a node at `depth`: as many as the
/// run can use (a table of 8^k buckets for at least about 2 * 8^k pixels).
fn levels(depth: u8, n: usize) -> u32 {
    let k = if n >= 1024 {
        3
    } else if n >= 128 {
        2
    } else {
        1
    };
    k.min(LATTICE_BITS - u32::from(depth)).max(1)
}

/// The runs of a cell's children within its run (offsets relative to the run), grouping the
/// run first when its table does not reach the children. Returns the runs of the octants
/// that hold pixels, whether the run moved to `other`, and the table grouping made.
fn split_run(
    it: &Item,
    depth: u8,
    cur: &mut [Px],
    other: &mut [Px],
    tables: &[Vec<Summary>],
) -> (ChildRuns, bool, Option<Vec<Summary>>) {
    match it.table {
        Table::Buckets { id, lo, len } => {
            let t = &tables[id as usize][lo as usize..(lo + len) as usize];
            (bucket_children(t, id, lo), false, None)
        }
        Table::Sorted => (sorted_children(cur, depth), false, None),
        Table::None | Table::Bucket { .. } => match group(cur, other, depth, levels(depth, cur.len())) {
            (None, moved) => (sorted_children(if moved { other } else { cur }, depth), moved, None),
            (Some(t), moved) => (bucket_children(&t, NEW_TABLE, 0), moved, Some(t)),
        },
    }
}

/// The children's runs from a cell's buckets `t` (buckets `lo..` of table `id`).
fn bucket_children(t: &[Summary], id: u32, lo: u32) -> ChildRuns {
    let sub = t.len() / 8;
    let mut out = ChildRuns::default();
    let mut at = 0u32;
    for o in 0..8u8 {
        let part = &t[usize::from(o) * sub..(usize::from(o) + 1) * sub];
        let sum = Summary::of_all(part);
        if sum.count == 0 {
            continue;
        }
        let first = lo + (usize::from(o) * sub) as u32;
        let table = if sub > 1 {
            Table::Buckets { id, lo: first, len: sub as u32 }
        } else {
            Table::Bucket { id, index: first }
        };
        out.push(ChildRun { octant: o, painted: sum.painted > 0, a: at, b: at + sum.count, table });
        at += sum.count;
    }
    out
}

/// The children's runs of a run sorted by key outright.
fn sorted_children(run: &[Px], depth: u8) -> ChildRuns {
    let sh = morton::shift(u32::from(depth));
    let mut out = ChildRuns::default();
    let mut a = 0;
    while a < run.len() {
        let o = ((run[a].key >> sh) & 7) as u8;
        let b = a + run[a..].partition_point(|q| ((q.key >> sh) & 7) as u8 == o);
        let painted = run[a..b].iter().any(Px::painted);
        out.push(ChildRun { octant: o, painted, a: a as u32, b: b as u32, table: Table::Sorted });
        a = b;
    }
    out
}

/// Groups `v` (the run of a node at `depth`, whose keys agree above its digit) by the `k`
/// levels of digits from the node's down, stably, into `tmp`, and sums each group. Returns
/// the table of the groups (`None` when the run was short and sorted outright instead) and
/// whether the result is in `tmp` (nothing moves when one group holds everything).
fn group(v: &mut [Px], tmp: &mut [Px], depth: u8, k: u32) -> (Option<Vec<Summary>>, bool) {
    if v.len() <= SMALL {
        insertion(v);
        return (None, false);
    }
    let bits = 3 * k;
    let shift = morton::shift(u32::from(depth)) + 3 - bits;
    let nb = 1usize << bits;
    let digit = |q: &Px| ((q.key >> shift) as usize) & (nb - 1);
    // Neighbouring pixels mostly share their digits: both passes work on runs of equal
    // digits (sums in registers, one copy per run) rather than bucket by bucket.
    let hist = |ch: &[Px]| {
        let mut h = vec![Summary::EMPTY; nb];
        for_runs(ch, &digit, |d, run| h[d].merge(&Summary::of(run)));
        h
    };
    let hists: Vec<Vec<Summary>> =
        if v.len() >= 2 * CHUNK { v.par_chunks(CHUNK).map(hist).collect() } else { vec![hist(v)] };
    let mut table = hists[0].clone();
    for h in &hists[1..] {
        for (t, s) in table.iter_mut().zip(h) {
            t.merge(s);
        }
    }
    if table.iter().any(|s| s.count as usize == v.len()) {
        return (Some(table), false);
    }
    if hists.len() == 1 {
        let mut at = vec![0usize; nb];
        let mut start = 0;
        for (d, s) in table.iter().enumerate() {
            at[d] = start;
            start += s.count as usize;
        }
        for_runs(v, &digit, |d, run| {
            tmp[at[d]..at[d] + run.len()].copy_from_slice(run);
            at[d] += run.len();
        });
        return (Some(table), true);
    }
    // Carve tmp into one piece per (chunk, digit), digit-major, so the result is stable.
    let mut pieces: Vec<Vec<&mut [Px]>> = (0..hists.len()).map(|_| Vec::with_capacity(nb)).collect();
    let mut rest = tmp;
    for d in 0..nb {
        for (c, h) in hists.iter().enumerate() {
            let (piece, tail) = rest.split_at_mut(h[d].count as usize);
            pieces[c].push(piece);
            rest = tail;
        }
    }
    v.par_chunks(CHUNK).zip(pieces.into_par_iter()).for_each(|(ch, mut outs)| {
        let mut at = vec![0usize; nb];
        for_runs(ch, &digit, |d, run| {
            outs[d][at[d]..at[d] + run.len()].copy_from_slice(run);
            at[d] += run.len();
        });
    });
    (Some(table), true)
}

/// Calls `f(digit, run)` for every maximal run of pixels with equal digits, in order.
#[inline]
fn for_runs(v: &[Px], digit: &impl Fn(&Px) -> usize, mut f: impl FnMut(usize, &[Px])) {
    let mut a = 0;
    while a < v.len() {
        let d = digit(&v[a]);
        let mut b = a + 1;
        while b < v.len() && digit(&v[b]) == d {
            b += 1;
        }
        f(d, &v[a..b]);
        a = b;
    }
}

fn insertion(v: &mut [Px]) {
    for i in 1..v.len() {
        let t = v[i];
        let mut j = i;
        while j > 0 && v[j - 1].key > t.key {
            v[j] = v[j - 1];
            j -= 1;
        }
        v[j] = t;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pixels(n: usize, seed: u64) -> Vec<Px> {
        let mut x = seed;
        (0..n)
            .map(|i| {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                // Few distinct digits and many ties, as the pixels of a stroke have.
                let key = ((x >> 20) & 0x7f0f_0000_0000_0000) | (x >> 40) & 0x1ff;
                Px::new(key, i as u32, ((x >> 8) & 0xff) as f32 / 255.0, 1e-4 * (1.0 + (i % 7) as f32))
            })
            .collect()
    }

    #[test]
    fn pixels_round_trip_coverage_and_round_area_down() {
        let q = Px::new(5, 7, 1.0, 3.0e-5);
        assert_eq!(q.coverage(), 1.0);
        assert!(q.painted());
        assert!(!Px::new(5, 7, 0.0, 1.0).painted());
        assert!(q.area() <= 3.0e-5 && q.area() > 3.0e-5 * (1.0 - 1.0 / 128.0));
        assert_eq!(std::mem::size_of::<Px>(), 16);
    }

    #[test]
    fn grouping_is_stable_and_sums_every_group() {
        for n in [0usize, 1, 20, SMALL + 1, 500, 5000, 2 * CHUNK + 5] {
            let v = pixels(n, 12345 + n as u64);
            for k in 1..=3 {
                let (mut got, mut tmp) = (v.clone(), v.clone());
                let (table, moved) = group(&mut got, &mut tmp, 0, k);
                let got = if moved { tmp } else { got };
                let mut want = v.clone();
                match &table {
                    None => want.sort_by_key(|q| q.key),
                    Some(t) => {
                        let sh = 63 - 3 * k;
                        want.sort_by_key(|q| q.key >> sh);
                        assert_eq!(t.len(), 1 << (3 * k));
                        let mut at = 0;
                        for (d, s) in t.iter().enumerate() {
                            let run = &want[at..at + s.count as usize];
                            assert!(run.iter().all(|q| (q.key >> sh) as usize == d), "{n} {k} {d}");
                            let e = Summary::of(run);
                            assert_eq!(
                                (s.count, s.painted, s.csum, s.lo, s.hi),
                                (e.count, e.painted, e.csum, e.lo, e.hi)
                            );
                            assert!((s.area - e.area).abs() <= 1e-12 * e.area.max(1.0));
                            at += s.count as usize;
                        }
                        assert_eq!(at, n);
                    }
                }
                assert_eq!(got, want, "{n} {k}");
            }
        }
    }

    #[test]
    fn uniform_runs_are_recognised() {
        let mut s = Summary::EMPTY;
        assert_eq!(s.uniform(), None);
        s.add(&Px::new(0, 0, 0.5, 1.0));
        s.add(&Px::new(0, 0, 0.5, 1.0));
        assert_eq!(s.uniform(), Some(f32::from(s.lo) / COVERAGE_ONE));
        s.add(&Px::new(0, 0, 0.5 + 0.5 / 1024.0, 1.0));
        assert!((s.uniform().unwrap() - 0.5).abs() < 1e-3);
        s.add(&Px::new(0, 0, 0.6, 1.0));
        assert_eq!(s.uniform(), None);
    }

    #[test]
    fn lerp_reaches_the_target_exactly() {
        let v = [0.3, 0.2, 0.1, 1.0];
        assert_eq!(lerp(v, [1.0, 1.0, 1.0, 1.0], 1.0), [1.0; 4]);
        assert_eq!(lerp(v, [1.0; 4], 0.0), v);
    }
}
