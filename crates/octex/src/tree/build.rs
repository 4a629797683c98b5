//! Creating nodes: potential children from the surface, block allocation, inheritance.

use glam::Vec3;

use super::paged::{PAGE, PAGE_BITS};
use super::{flag, normal, Extra, Node, NodeId, Octex, NONE};
use crate::error::Result;
use crate::geom::{octant_areas_in, Aabb};
use crate::surface::Surface;

/// What the surface does inside each octant of a cell.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct ChildGeometry {
    /// Octants the surface really crosses (positive clipped area).
    pub potential: u8,
    /// Surface area inside each octant.
    pub area: [f32; 8],
    /// Octants whose normals spread further than the merge threshold.
    pub mixed: u8,
    /// Sum of each octant's normals weighed by their area (its facing, where one side).
    pub normal_sum: [Vec3; 8],
}

/// The octant of each slot of a node's block of children, in slot order (the block holds
/// the potential octants in order); unused entries are 0.
fn block_octants(potential: u8) -> [usize; 8] {
    let mut out = [0usize; 8];
    for (k, o) in (0..8).filter(|o| potential & (1 << o) != 0).enumerate() {
        out[k] = o;
    }
    out
}

/// Splits the triangles `candidates` among the octants of `cell`; with `tris`, also lists
/// the triangles crossing each octant there.
pub(crate) fn child_geometry(
    surface: &Surface,
    cell: &Aabb,
    candidates: &[u32],
    cos_half_threshold: f32,
    mut tris: Option<&mut [Vec<u32>; 8]>,
) -> ChildGeometry {
    let mut g = ChildGeometry::default();
    let mut first = [Vec3::ZERO; 8];
    let mut spread = [false; 8];
    // Clip in cell-centred coordinates: large triangles against tiny cells keep their
    // precision (areas of sibling cells then add up to their parent's).
    let c = cell.center();
    let local = Aabb::new(cell.min - c, cell.max - c);
    for &t in candidates {
        let world = surface.triangle(t);
        let tri = &[world[0] - c, world[1] - c, world[2] - c];
        let tmin = tri[0].min(tri[1]).min(tri[2]);
        let tmax = tri[0].max(tri[1]).max(tri[2]);
        if tmin.cmpgt(local.max).any() || tmax.cmplt(local.min).any() {
            continue;
        }
        // Octants the triangle's bounds reach.
        let lo = [tmin.x >= 0.0, tmin.y >= 0.0, tmin.z >= 0.0];
        let hi = [tmax.x >= 0.0, tmax.y >= 0.0, tmax.z >= 0.0];
        let n = surface.normal(t);
        if lo == hi && tmin.cmpge(local.min).all() && tmax.cmple(local.max).all() {
            // Inside one octant: no test or clipping needed (the common case deep down).
            let o = lo[0] as usize | (lo[1] as usize) << 1 | (lo[2] as usize) << 2;
            let area = surface.area(t);
            if area > 0.0 {
                if g.potential & (1 << o) == 0 {
                    first[o] = n;
                } else if n.dot(first[o]) < cos_half_threshold {
                    spread[o] = true;
                }
                g.potential |= 1 << o;
                g.area[o] += area;
                g.normal_sum[o] += n * area;
                if let Some(tris) = tris.as_deref_mut() {
                    tris[o].push(t);
                }
            }
            continue;
        }
        // Clip to the cell once and split by the three centre planes: the surface crosses an
        // octant exactly when the piece inside it has positive area.
        let areas = octant_areas_in(tri, local.min, local.max);
        for (o, &piece_area) in areas.iter().enumerate() {
            if piece_area <= 0.0 {
                continue;
            }
            if g.potential & (1 << o) == 0 {
                first[o] = n;
            } else if n.dot(first[o]) < cos_half_threshold {
                spread[o] = true;
            }
            g.potential |= 1 << o;
            g.area[o] += piece_area;
            g.normal_sum[o] += n * piece_area;
            if let Some(tris) = tris.as_deref_mut() {
                tris[o].push(t);
            }
        }
    }
    for o in 0..8 {
        if g.potential & (1 << o) == 0 {
            continue;
        }
        // Conservative: normals more than half the threshold from the first one, or a
        // near-cancelling sum (opposite faces), mark the cell as holding a thin part.
        let mean_len = g.normal_sum[o].length();
        if spread[o] || mean_len < 0.5 * g.area[o] {
            g.mixed |= 1 << o;
        }
    }
    g
}

/// The facing (see `Octex::facings`) of each potential child of a split: below a mixed
/// parent its surface's mean normal where that faces one way (the mean of the unit normals
/// at least `cos_half` long: an order-free test, so that a tree read from a file gets the
/// same facings from its surface as painting gave), else untagged; below another parent
/// its parent's `inherited` facing.
pub(crate) fn child_facings(g: &ChildGeometry, parent_mixed: bool, inherited: u8, cos_half: f32) -> [u8; 8] {
    if !parent_mixed {
        return [inherited; 8];
    }
    let mut out = [normal::UNTAGGED; 8];
    let mut rest = g.potential;
    while rest != 0 {
        let o = rest.trailing_zeros() as usize;
        rest &= rest - 1;
        let (sum, area) = (g.normal_sum[o], g.area[o]);
        let len2 = sum.length_squared();
        // (Slivers whose normal sum underflows face no way.)
        if len2 > 0.0 && len2.is_finite() && len2 >= (cos_half * area) * (cos_half * area) {
            out[o] = normal::encode_direction(sum);
        }
    }
    out
}

impl Octex {
    pub(crate) fn cos_half_threshold(&self) -> f32 {
        (self.normal_threshold_deg.to_radians() * 0.5).cos()
    }

    /// Allocates a block of `n` free slots and returns its first index.
    fn alloc_block(&mut self, n: usize) -> u32 {
        self.scatter.add(n);
        if let Some(b) = self.free_blocks[n].pop() {
            return b;
        }
        let start = self.nodes.len() as u32;
        for _ in 0..n {
            self.nodes.push(Node {
                first_child: NONE,
                parent: NONE,
                potential: 0,
                exists: 0,
                depth: 0,
                flags: flag::FREE,
            });
            self.normals.push(normal::UNTAGGED);
            self.areas.push(0.0);
            self.dirs.push(normal::UNTAGGED);
            self.facings.push(normal::UNTAGGED);
        }
        let len = self.nodes.len();
        for ch in &mut self.channels {
            ch.values.resize_zeroed(len);
            ch.filtered.resize_zeroed(len);
        }
        start
    }

    /// Frees the child block of `node` (all its slots must be dead).
    pub(crate) fn free_block(&mut self, node: u32) {
        let n = self.nodes[node as usize];
        debug_assert_eq!(n.exists, 0);
        if n.first_child != NONE {
            let size = n.potential.count_ones() as usize;
            let block = n.first_child as usize..n.first_child as usize + size;
            let free = Node { first_child: NONE, parent: NONE, potential: 0, exists: 0, depth: 0, flags: flag::FREE };
            // Only the node records: what marks a slot free for everything that scans the
            // slots. Its area and normal code are rewritten when the block is handed out
            // again ([`Octex::apply_split`]); not writing them here spares a full-view
            // stroke, which frees millions of slots, the copy-on-write copies of those pages.
            self.nodes.for_run(block, |_, v| *v = free);
            self.free_blocks[size].push(n.first_child);
        }
        let nm = &mut self.nodes[node as usize];
        nm.first_child = NONE;
        nm.potential = 0;
        nm.flags &= !flag::SPLIT;
    }

    /// Makes sure `node` knows its potential children and has a block for them.
    /// `candidates` are triangles that may cross the cell (a superset).
    pub(crate) fn ensure_split(&mut self, node: u32, cell: &Aabb, surface: &Surface, candidates: Option<&[u32]>) {
        if self.nodes[node as usize].flags & flag::SPLIT != 0 {
            return;
        }
        let mut buf = Vec::new();
        let cands = match candidates {
            Some(c) => c,
            None => {
                surface.query_box(cell, &mut buf);
                &buf
            }
        };
        let g = child_geometry(surface, cell, cands, self.cos_half_threshold(), None);
        self.apply_split(node, &g);
    }

    /// Records a computed split of `node`.
    pub(crate) fn apply_split(&mut self, node: u32, g: &ChildGeometry) {
        let size = g.potential.count_ones() as usize;
        let first = if size > 0 { self.alloc_block(size) } else { NONE };
        let depth = self.nodes[node as usize].depth;
        // The block's slots hold the potential octants in order.
        let octants = block_octants(g.potential);
        let block = first as usize..first as usize + size;
        self.nodes.for_run(block.clone(), |s, v| {
            let o = octants[s - first as usize];
            *v = Node {
                first_child: NONE,
                parent: node,
                potential: 0,
                exists: 0,
                depth: depth + 1,
                flags: flag::FREE | if g.mixed & (1 << o) != 0 { flag::MIXED } else { 0 },
            };
        });
        self.areas.for_run(block.clone(), |s, v| *v = g.area[octants[s - first as usize]]);
        // A block from the free list keeps the normal codes of the nodes it held.
        self.normals.for_run(block.clone(), |_, v| *v = normal::UNTAGGED);
        let mixed = self.nodes[node as usize].flags & flag::MIXED != 0;
        let facings = child_facings(g, mixed, self.facings[node as usize], self.cos_half_threshold());
        // (Free slots keep stale facings: every split writes its block's.)
        self.facings.for_run(block, |s, v| *v = facings[octants[s - first as usize]]);
        if !self.facings_differ {
            for &f in &facings {
                self.note_facing(f);
            }
        }
        let n = &mut self.nodes[node as usize];
        n.first_child = first;
        n.potential = g.potential;
        n.flags |= flag::SPLIT;
    }

    /// True when creating `count` more nodes under a node at `depth` is allowed.
    pub(crate) fn may_grow(&self, depth: u8, count: usize) -> bool {
        !self.limits.frozen && depth < self.limits.max_depth && self.live + count <= self.limits.max_nodes
    }

    /// Creates the potential children of `node` in `mask` that do not exist yet. New children
    /// inherit all of the node's samples (paper section 4). Returns `Ok(false)`, creating
    /// nothing, when the tree is frozen or the depth or node limit forbids it.
    ///
    /// `cell` must be the node's cell (see [`Octex::cell_of`]).
    pub fn touch_children_masked(&mut self, node: NodeId, cell: &Aabb, surface: &Surface, mask: u8) -> Result<bool> {
        let n = node.0;
        let depth = self.nodes[n as usize].depth;
        if self.limits.frozen || depth >= self.limits.max_depth {
            return Ok(false);
        }
        self.ensure_split(n, cell, surface, None);
        Ok(self.create_children(n, mask))
    }

    /// The split of `cell` (its potential children, their areas and thin parts) from
    /// `cands`, a superset of the triangles crossing it, without changing the tree: for
    /// [`Octex::touch_children_planned`], so that splits of many cells can be computed in
    /// parallel.
    pub(crate) fn split_geometry(&self, cell: &Aabb, surface: &Surface, cands: &[u32]) -> ChildGeometry {
        child_geometry(surface, cell, cands, self.cos_half_threshold(), None)
    }

    /// [`Octex::touch_children_masked`] with the node's split from [`Octex::split_geometry`]
    /// (computed here when `split` is `None` and the node is not split yet).
    pub(crate) fn touch_children_planned(
        &mut self,
        node: NodeId,
        cell: &Aabb,
        surface: &Surface,
        split: Option<&ChildGeometry>,
        mask: u8,
    ) -> Result<bool> {
        let n = node.0;
        let depth = self.nodes[n as usize].depth;
        if self.limits.frozen || depth >= self.limits.max_depth {
            return Ok(false);
        }
        match split {
            Some(g) if self.nodes[n as usize].flags & flag::SPLIT == 0 => self.apply_split(n, g),
            _ => self.ensure_split(n, cell, surface, None),
        }
        Ok(self.create_children(n, mask))
    }

    /// Creates all potential children of `node` (see [`Octex::touch_children_masked`]).
    pub fn touch_children(&mut self, node: NodeId, cell: &Aabb, surface: &Surface) -> Result<bool> {
        self.touch_children_masked(node, cell, surface, 0xff)
    }

    /// Creates the children in `mask` (restricted to potential, missing ones) of a split node.
    pub(crate) fn create_children(&mut self, n: u32, mask: u8) -> bool {
        self.create_children_with(n, mask, true)
    }

    /// [`Octex::create_children`], the new children's filtered samples left as they were
    /// (zeros in a fresh block, whose pages `PagedBytes::resize_zeroed` shares until
    /// written) where `copy_filtered` is false: for the bake, which computes every filtered
    /// sample at its end (the children are flagged dirty either way), so that the pages of a
    /// large bake's filtered samples are taken only then, from what refinement freed.
    pub(crate) fn create_children_with(&mut self, n: u32, mask: u8, copy_filtered: bool) -> bool {
        let node = self.nodes[n as usize];
        let new = node.potential & !node.exists & mask;
        if new == 0 {
            return true;
        }
        if !self.may_grow(node.depth, new.count_ones() as usize) {
            return false;
        }
        let extras = self.extras_of(n).cloned();
        // The block of children written a run at a time (one copy-on-write check per page
        // and array): each new child inherits the node's primary samples, normal code and
        // extras.
        let first = node.first_child as usize;
        let octants = block_octants(node.potential);
        let block = first..first + node.potential.count_ones() as usize;
        let is_new = |s: usize| new & (1 << octants[s - first]) != 0;
        let mut stack = [0u8; 64];
        let mut heap = Vec::new();
        for ch in &mut self.channels {
            for (k, arr) in [&mut ch.values, &mut ch.filtered].into_iter().enumerate() {
                if k == 1 && !copy_filtered {
                    continue;
                }
                let rec = arr.get(n as usize);
                let parent: &[u8] = if rec.len() <= stack.len() {
                    stack[..rec.len()].copy_from_slice(rec);
                    &stack[..rec.len()]
                } else {
                    heap.clear();
                    heap.extend_from_slice(rec);
                    &heap
                };
                arr.for_run(block.clone(), |s, r| {
                    if is_new(s) {
                        r.copy_from_slice(parent);
                    }
                });
            }
        }
        let code = self.normals[n as usize];
        self.normals.for_run(block.clone(), |s, v| {
            if is_new(s) {
                *v = code;
            }
        });
        for o in (0..8).filter(|o| new & (1 << o) != 0) {
            let s = node.slot_of(o);
            match extras.as_deref() {
                Some(e) if !e.is_empty() => {
                    // A child's share of each sample is its own: computed again from the surface.
                    self.extras.insert(s, e.iter().map(|x| Extra::new(x.normal, x.data.clone())).collect());
                }
                _ => {
                    // Only a node flagged EXTRAS has an entry (free slots have none).
                    if self.nodes[s as usize].flags & flag::EXTRAS != 0 {
                        self.extras.remove(&s);
                    }
                }
            }
        }
        let tagged = if extras.is_some() { flag::EXTRAS } else { 0 };
        self.nodes.for_run(block, |s, child| {
            if is_new(s) {
                child.flags = (child.flags & flag::MIXED) | flag::DIRTY | tagged;
                child.potential = 0;
                child.exists = 0;
                child.first_child = NONE;
            }
        });
        self.nodes[n as usize].exists |= new;
        self.live += new.count_ones() as usize;
        self.mark_dirty(n);
        true
    }
}

impl Octex {
    /// The node at `depth` whose cell holds `p`, creating nodes along the way (each new
    /// child inherits its parent's samples). Stops early, returning the deepest node reached,
    /// where `p` is off the surface (no potential child holds it) or where the tree is frozen
    /// or a depth or node limit forbids growth.
    ///
    /// # Errors
    /// None at present; the `Result` leaves room for surfaces that fail to evaluate.
    pub fn touch_leaf(&mut self, p: Vec3, depth: u8, surface: &Surface) -> Result<NodeId> {
        loop {
            let (n, cell, d) = self.probe_leaf(p);
            if d >= depth {
                return Ok(n);
            }
            let Some(q) = self.root.lattice(p) else { return Ok(n) };
            let o = super::lattice_octant(q, d as u32);
            if !self.touch_children_masked(n, &cell, surface, 1 << o)? || self.probe_child(n, o).is_none() {
                return Ok(n);
            }
        }
    }

    /// Writes `value` into `channel` of the cell holding `p` at `depth` (created as needed,
    /// see [`Octex::touch_leaf`]), as a sample facing `normal` when one is given. Returns the
    /// node written.
    ///
    /// # Errors
    /// See [`Octex::touch_leaf`].
    pub fn set_value_at(
        &mut self,
        p: Vec3,
        depth: u8,
        normal: Option<Vec3>,
        channel: usize,
        value: super::Value,
        surface: &Surface,
    ) -> Result<NodeId> {
        let n = self.touch_leaf(p, depth, surface)?;
        self.composite(n, normal, channel, |_| value);
        Ok(n)
    }
}

/// Slots per task when `refresh_filtered_by_level` spreads a level over threads:
/// small enough to balance two cores on a level of a few thousand nodes, large enough that a
/// task's overhead (a buffer, a join) is noise against its compute_filtered calls.
#[cfg(test)]
const FILTER_TASK_SLOTS: usize = 16 << 10;

impl Octex {
    /// Computes every live node's filtered samples from scratch, deepest level first, each
    /// level's nodes on all cores, for a tree whose slots are in breadth-first order and
    /// `level_starts[d]` is the first slot of depth `d` (the reader's layout; the last entry
    /// is the slot count). Gives what [`Octex::rebuild_filtered`] gives (the same
    /// `compute_filtered` and side directions per node), without its recursion or dirty
    /// marks; free slots get zeros. (The reader before version 3's loader was rebuilt, kept as
    /// the tests' oracle.)
    #[cfg(test)]
    pub(crate) fn refresh_filtered_by_level(&mut self, level_starts: &[usize]) {
        use rayon::prelude::*;
        let widths: Vec<usize> = self.channels.iter().map(|c| c.desc.ty.bytes()).collect();
        let rec: usize = widths.iter().sum();
        let mut buf: Vec<u8> = Vec::new();
        for d in (0..level_starts.len().saturating_sub(1)).rev() {
            let (start, end) = (level_starts[d], level_starts[d + 1]);
            if start >= end {
                continue;
            }
            buf.clear();
            buf.resize((end - start) * rec, 0);
            let this = &*self;
            buf.par_chunks_mut(FILTER_TASK_SLOTS * rec).enumerate().for_each(|(task, out)| {
                let first = start + task * FILTER_TASK_SLOTS;
                for (k, rec_out) in out.chunks_exact_mut(rec).enumerate() {
                    let s = (first + k) as u32;
                    if this.nodes[s as usize].flags & flag::FREE != 0 {
                        continue;
                    }
                    let mut at = 0;
                    for (c, &b) in widths.iter().enumerate() {
                        let v = this.compute_filtered(s, c);
                        this.channels[c].desc.ty.encode(v, &mut rec_out[at..at + b]);
                        at += b;
                    }
                }
            });
            // (Free slots get zeros.)
            let mut at = 0;
            for (c, &b) in widths.iter().enumerate() {
                self.channels[c].filtered.for_run(start..end, |s, v| {
                    let k = (s - start) * rec + at;
                    v.copy_from_slice(&buf[k..k + b]);
                });
                at += b;
            }
            // The sides' directions and records (thin parts), from the level below, as
            // `rebuild_filtered` refreshes them after each node's filtered samples.
            for s in start..end {
                if self.nodes[s].flags & flag::FREE == 0 {
                    self.refresh_directions(s as u32);
                }
            }
        }
    }

    /// Computes the filtered samples and side directions of a tree the reader has just
    /// built, deepest level first, each level's nodes on all cores; `level_starts[d]` is the
    /// first slot of depth `d` (breadth-first slots; the last entry is the slot count), and
    /// `todo` (ascending) holds every parent, every node with a normal-tagged primary sample
    /// and every node with extras. Gives what [`Octex::rebuild_filtered`] gives, for a tree
    /// in the reader's state: every leaf without extra samples already holding its filtered
    /// sample (its primary sample's bytes: [`Octex::compute_filtered`] of a lone sample gives
    /// them back bit for bit, see the test `a_lone_samples_filtered_value_is_its_own_bytes`),
    /// free slots zero, directions untagged and no side records. So only `todo` is visited:
    /// parents and leaves with extras are computed, and [`Octex::refresh_directions`] runs
    /// only where a normal-tagged sample is at or below the node (elsewhere it leaves the
    /// node untagged and without sides, as it already is).
    pub(crate) fn refresh_filtered_loaded(&mut self, level_starts: &[usize], todo: &[u32]) {
        use rayon::prelude::*;
        let widths: Vec<usize> = self.channels.iter().map(|c| c.desc.ty.bytes()).collect();
        let rec: usize = widths.iter().sum();
        for d in (0..level_starts.len().saturating_sub(1)).rev() {
            let (start, end) = (level_starts[d] as u32, level_starts[d + 1] as u32);
            let level = &todo[todo.partition_point(|&s| s < start)..todo.partition_point(|&s| s < end)];
            if level.is_empty() {
                continue;
            }
            // The level's slots page by page: each page's results are computed by one task
            // and written into that page alone, so the writes run on all cores too (a level
            // reads only its children's filtered samples and directions, never its own).
            let mut groups: Vec<(usize, usize)> = Vec::new();
            for (i, &s) in level.iter().enumerate() {
                let page = s as usize >> PAGE_BITS;
                if groups.last().is_none_or(|g| g.0 != page) {
                    groups.push((page, i));
                }
            }
            let this = &*self;
            let done: Vec<PageTask> = (0..groups.len())
                .into_par_iter()
                .with_min_len(8)
                .map(|g| {
                    let lo = groups[g].1;
                    let hi = groups.get(g + 1).map_or(level.len(), |x| x.1);
                    let mut task = PageTask::default();
                    for &s in &level[lo..hi] {
                        this.filter_loaded_slot(s, &widths, rec, &mut task);
                    }
                    task
                })
                .collect();
            let pages_with = |f: &dyn Fn(&PageTask) -> bool| -> (Vec<usize>, Vec<&PageTask>) {
                groups.iter().zip(&done).filter(|(_, t)| f(t)).map(|(g, t)| (g.0, t)).unzip()
            };
            let (pages, tasks) = pages_with(&|t| !t.slots.is_empty());
            let mut at = 0;
            for (c, &w) in widths.iter().enumerate() {
                self.channels[c].filtered.par_write_pages(&pages, |k, page| {
                    let t = tasks[k];
                    for (i, &s) in t.slots.iter().enumerate() {
                        let o = (s as usize & (PAGE - 1)) * w;
                        page[o..o + w].copy_from_slice(&t.recs[i * rec + at..i * rec + at + w]);
                    }
                });
                at += w;
            }
            // The sides' directions and records (thin parts), from the level below, as
            // `rebuild_filtered` refreshes them after each node's filtered samples: the
            // directions that change page by page, then the side records.
            let (pages, tasks) = pages_with(&|t| !t.dirs.is_empty());
            self.dirs.par_write_pages(&pages, |k, page| {
                for &(s, dir) in &tasks[k].dirs {
                    page[s as usize & (PAGE - 1)] = dir;
                }
            });
            for task in done {
                for (s, sides) in task.sides {
                    self.set_sides(s, sides);
                }
            }
        }
    }

    /// One slot of [`Octex::refresh_filtered_loaded`]'s level pass, computed into `task`
    /// (read-only: its writes wait until the level's tasks are done).
    #[inline]
    fn filter_loaded_slot(&self, s: u32, widths: &[usize], rec: usize, task: &mut PageTask) {
        let node = self.nodes[s as usize];
        if node.flags & flag::FREE != 0 {
            return;
        }
        // Most parents: the filtered samples and the direction in one pass over the block.
        let at = task.recs.len();
        task.recs.resize(at + rec, 0);
        if let Some(dir) = self.parent_filter_block(s, node, &mut task.recs[at..]) {
            task.slots.push(s);
            if let Some(dir) = dir.filter(|&d| d != self.dirs[s as usize]) {
                task.dirs.push((s, dir));
            }
            return;
        }
        task.recs.truncate(at);
        if node.exists != 0 || node.flags & flag::EXTRAS != 0 {
            task.slots.push(s);
            let mut at = task.recs.len();
            task.recs.resize(at + rec, 0);
            // (Without extras, the children's block is read a page at a time.)
            let block = node.exists != 0 && node.flags & flag::EXTRAS == 0;
            for (c, &w) in widths.iter().enumerate() {
                let v = block
                    .then(|| self.compute_filtered_block(s, node, c))
                    .flatten()
                    .unwrap_or_else(|| self.compute_filtered(s, c));
                self.channels[c].desc.ty.encode(v, &mut task.recs[at..at + w]);
                at += w;
            }
        }
        let first = node.first_child as usize;
        let child_dirs = (node.exists != 0).then(|| self.dirs.run(first..first + node.potential.count_ones() as usize));
        let child_tagged = match child_dirs {
            None => false,
            Some(Some(dirs)) => {
                let mut rest = node.potential;
                dirs.iter().any(|&d| {
                    let bit = rest & rest.wrapping_neg();
                    rest &= rest - 1;
                    node.exists & bit != 0 && d != normal::UNTAGGED
                })
            }
            Some(None) => {
                (0..8).any(|o| node.exists & (1 << o) != 0 && self.dirs[node.slot_of(o) as usize] != normal::UNTAGGED)
            }
        };
        if self.normals[s as usize] != normal::UNTAGGED || node.flags & flag::EXTRAS != 0 || child_tagged {
            let d = self.directions_of(s);
            if self.dirs[s as usize] != d.dir {
                task.dirs.push((s, d.dir));
            }
            if !matches!(d.sides, super::filter::Sides::Keep) {
                task.sides.push((s, d.sides));
            }
        }
    }
}

/// What [`Octex::refresh_filtered_loaded`] computes for one page's slots of a level: the
/// slots whose filtered samples it computed and their records (channels end to end), the
/// directions that change, and the side records to set or drop.
#[derive(Default)]
struct PageTask {
    slots: Vec<u32>,
    recs: Vec<u8>,
    dirs: Vec<(u32, u8)>,
    sides: Vec<(u32, super::filter::Sides)>,
}
