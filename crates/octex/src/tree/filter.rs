//! Filtered samples: the 3D MIP map (paper sections 3 and 6).

use super::query::SampleRef;
use super::{flag, Extra, Node, NodeId, Octex, Value};
use crate::geom::{clip_triangle, Aabb};
use crate::surface::Surface;

/// A node's direction and side records, computed by [`Octex::directions_of`] and written
/// by [`Octex::set_directions`].
pub(super) struct Directions {
    /// The area-weighted mean normal's code of the tagged samples below the node.
    pub(super) dir: u8,
    pub(super) sides: Sides,
}

/// What becomes of a node's side records.
pub(super) enum Sides {
    /// Left as they are (a node that is not mixed).
    Keep,
    /// Removed (a mixed node that became a leaf, or whose sides make fewer than two).
    Drop,
    /// Set to these.
    Set(Vec<Extra>),
}

impl Octex {
    /// Recomputes the filtered sample of every node marked dirty since the last call (nodes
    /// created, painted or pruned, and their ancestors). A leaf's filtered sample is the mean
    /// of its samples, each weighed by the surface area it stands for (equally where that is
    /// not known: see [`Octex::update_filtered_on`]); a parent's is the area-weighted mean
    /// over its potential children, each missing child standing in with the parent's own
    /// samples.
    ///
    /// # Complexity
    /// Linear in the number of dirty nodes.
    pub fn update_filtered(&mut self) {
        if self.nodes[0].flags & flag::DIRTY != 0 {
            self.refresh(0);
        }
    }

    /// [`Octex::update_filtered`], first computing from `surface` the area each
    /// normal-tagged sample of a dirty node stands for where it is not known (samples made
    /// or re-tagged since), so that filtered samples weigh them by it. The paint engine
    /// calls this after every stroke.
    ///
    /// # Complexity
    /// Linear in the number of dirty nodes, plus a box query and a clipping of the triangles
    /// in the cell of each node whose tagged samples changed.
    pub fn update_filtered_on(&mut self, surface: &Surface) {
        if self.nodes[0].flags & flag::DIRTY != 0 {
            let cell = self.root.cell();
            self.refresh_on(0, &cell, surface, &mut Vec::new());
        }
    }

    /// Computes the area each normal-tagged sample stands for, from `surface`, wherever it
    /// is not known (a tree read from a file does not store them), and refreshes the
    /// filtered samples that depend on it. [`Session`](crate::paint::Session) calls this
    /// when it opens a tree.
    ///
    /// A tree read from a file does not store which way each cell's surface faces either
    /// (what tells the sides of a thin part apart where samples are untagged: see
    /// [`Octex::filtered_sides`]): this computes it too, and the side records that depend
    /// on it.
    ///
    /// # Complexity
    /// For a tree read from a file: a box query and a clipping of the triangles in the cell
    /// of each split parent whose surface is mixed (a thin part or a coarse cell), and the
    /// directions and side records of those parents and of the nodes with normal-tagged
    /// samples and their ancestors. Otherwise as [`Octex::update_filtered_on`] for the nodes
    /// whose tagged samples' areas are unknown.
    pub fn update_sample_areas(&mut self, surface: &Surface) {
        let facings = !self.facings_known;
        if !facings && !self.has_unknown_sample_areas() {
            return;
        }
        let stale: Vec<u32> =
            self.extras.iter().filter(|(_, e)| e.iter().any(|x| x.area < 0.0)).map(|(&n, _)| n).collect();
        for n in stale {
            self.mark_dirty(n);
        }
        if facings {
            self.compute_facings(surface);
        }
        self.update_filtered_on(surface);
    }

    /// True when some normal-tagged sample does not know the surface area it stands for,
    /// or the tree (read from a file) does not know which way its cells' surface faces (see
    /// [`Octex::update_sample_areas`]).
    pub fn has_unknown_sample_areas(&self) -> bool {
        !self.facings_known || self.extras.values().any(|e| e.iter().any(|x| x.area < 0.0))
    }

    /// Sets every slot's facing (see `Octex::facings`) from `surface`, as splitting the tree
    /// from its root would have, makes each node's direction its facing, and marks dirty the
    /// nodes whose direction or side records depend on more: mixed parents and the nodes
    /// with normal-tagged samples (and so their ancestors).
    fn compute_facings(&mut self, surface: &Surface) {
        use super::build::child_facings;
        let cos_half = self.cos_half_threshold();
        let mut stack = vec![(0u32, self.root.cell())];
        let mut tris = Vec::new();
        let mut dirty = Vec::new();
        self.first_facing = super::normal::UNTAGGED;
        self.facings_differ = false;
        while let Some((n, cell)) = stack.pop() {
            let node = self.nodes[n as usize];
            let mixed = node.flags & flag::MIXED != 0;
            if mixed || self.normals[n as usize] != super::normal::UNTAGGED || node.flags & flag::EXTRAS != 0 {
                dirty.push(n);
            }
            if node.flags & flag::SPLIT == 0 || node.potential == 0 {
                continue;
            }
            // The split as painting made it (below a parent that is not mixed, facings are
            // inherited: no geometry needed).
            let g = if mixed {
                tris.clear();
                surface.query_box(&cell, &mut tris);
                super::build::child_geometry(surface, &cell, &tris, cos_half, None)
            } else {
                super::build::ChildGeometry { potential: node.potential, ..Default::default() }
            };
            let f = child_facings(&g, mixed, self.facings[n as usize], cos_half);
            for &code in &f {
                if code != super::normal::UNTAGGED {
                    if self.first_facing == super::normal::UNTAGGED {
                        self.first_facing = code;
                    } else if code != self.first_facing {
                        self.facings_differ = true;
                    }
                }
            }
            for o in 0..8 {
                if node.potential & (1 << o) != 0 {
                    let c = node.slot_of(o);
                    self.facings[c as usize] = f[o];
                    if node.exists & (1 << o) != 0 {
                        stack.push((c, cell.octant(o)));
                    }
                }
            }
        }
        self.facings_known = true;
        if !self.facings_differ {
            // Facings do not count (one way only): the directions stand as loaded.
            return;
        }
        // An untagged node that is not mixed faces its surface's way: its direction (what
        // the filter pass would derive) is its facing.
        self.dirs = self.facings.clone();
        for n in dirty {
            self.mark_dirty(n);
        }
    }

    fn refresh_on(&mut self, n: u32, cell: &Aabb, surface: &Surface, scratch: &mut Vec<u32>) {
        let node = self.nodes[n as usize];
        for o in 0..8 {
            if node.exists & (1 << o) != 0 {
                let c = node.slot_of(o);
                if self.nodes[c as usize].flags & flag::DIRTY != 0 {
                    self.refresh_on(c, &cell.octant(o), surface, scratch);
                }
            }
        }
        if self.extras_of(n).is_some_and(|e| e.iter().any(|x| x.area < 0.0)) {
            self.compute_sample_areas(n, cell, surface, scratch);
        }
        for ch in 0..self.channels.len() {
            let v = self.compute_filtered(n, ch);
            let c = &mut self.channels[ch];
            c.desc.ty.encode(v, c.filtered.get_mut(n as usize));
        }
        self.refresh_directions(n);
        self.nodes[n as usize].flags &= !flag::DIRTY;
    }

    /// Sets the area each tagged sample of node `n` (cell `cell`) stands for: the area of
    /// the triangles inside the cell that a lookup with their normal gives that sample.
    fn compute_sample_areas(&mut self, n: u32, cell: &Aabb, surface: &Surface, tris: &mut Vec<u32>) {
        let Some(count) = self.extras_of(n).map(Vec::len) else { return };
        tris.clear();
        surface.query_box(cell, tris);
        // Clip in cell-centred coordinates (precision for small cells and large triangles).
        let c = cell.center();
        let local = Aabb::new(cell.min - c, cell.max - c);
        let mut area = [0.0f64; crate::tree::MAX_SAMPLES_PER_NODE];
        for &t in tris.iter() {
            let [a, b, d] = *surface.triangle(t);
            let Some(piece) = clip_triangle(&[a - c, b - c, d - c], &local) else { continue };
            let i = match self.pick_sample(n, Some(surface.normal(t))) {
                SampleRef::Primary => 0,
                SampleRef::Extra(i) => i + 1,
            };
            area[i.min(count)] += f64::from(piece.area);
        }
        if let Some(ex) = self.extras.get_mut(&n) {
            for (e, &a) in ex.iter_mut().zip(&area[1..]) {
                e.area = a as f32;
            }
        }
    }

    /// Marks every node dirty and recomputes all filtered samples.
    pub fn rebuild_filtered(&mut self) {
        for n in self.nodes.iter_mut() {
            if n.flags & flag::FREE == 0 {
                n.flags |= flag::DIRTY;
            }
        }
        self.refresh(0);
    }

    fn refresh(&mut self, n: u32) {
        let node = self.nodes[n as usize];
        for o in 0..8 {
            if node.exists & (1 << o) != 0 {
                let c = node.slot_of(o);
                if self.nodes[c as usize].flags & flag::DIRTY != 0 {
                    self.refresh(c);
                }
            }
        }
        for ch in 0..self.channels.len() {
            let v = self.compute_filtered(n, ch);
            let c = &mut self.channels[ch];
            c.desc.ty.encode(v, c.filtered.get_mut(n as usize));
        }
        self.refresh_directions(n);
        self.nodes[n as usize].flags &= !flag::DIRTY;
    }

    /// The mean of a node's own samples in `channel`, each weighed by the surface area it
    /// stands for (equally while those areas are not known).
    pub(crate) fn own_mean(&self, n: u32, channel: usize) -> Value {
        let count = self.sample_count(NodeId(n));
        if count == 1 {
            return self.sample_value(n, SampleRef::Primary, channel);
        }
        let weights = self.sample_areas(n).filter(|w| w.iter().sum::<f32>() > 0.0);
        let mut acc = [0.0f64; 4];
        let mut total = 0.0f64;
        for i in 0..count {
            let r = if i == 0 { SampleRef::Primary } else { SampleRef::Extra(i - 1) };
            let w = weights.as_ref().map_or(1.0, |w| f64::from(w[i]));
            let v = self.sample_value(n, r, channel);
            for k in 0..4 {
                acc[k] += w * f64::from(v[k]);
            }
            total += w;
        }
        acc.map(|x| (x / total) as f32)
    }

    /// The filtered value `n` should hold, from its children's stored filtered samples.
    pub(crate) fn compute_filtered(&self, n: u32, channel: usize) -> Value {
        let node = self.nodes[n as usize];
        if node.exists == 0 {
            return self.own_mean(n, channel);
        }
        let ch = &self.channels[channel];
        let mut mean = ChildMean::default();
        for o in 0..8 {
            if node.potential & (1 << o) == 0 {
                continue;
            }
            let s = node.slot_of(o) as usize;
            let a = self.areas[s] as f64;
            if node.exists & (1 << o) != 0 {
                mean.add_child(a, ch.desc.ty.decode(ch.filtered.get(s)));
            } else {
                mean.add_missing(a);
            }
        }
        if let Some(v) = mean.finish(|| self.own_mean(n, channel)) {
            return v;
        }
        // Degenerate (zero-area) cells: weigh children equally.
        let mut acc = [0.0f32; 4];
        let total = node.potential.count_ones();
        for o in 0..8 {
            if node.potential & (1 << o) == 0 {
                continue;
            }
            let s = node.slot_of(o) as usize;
            let v = if node.exists & (1 << o) != 0 {
                ch.desc.ty.decode(ch.filtered.get(s))
            } else {
                self.own_mean(n, channel)
            };
            for k in 0..4 {
                acc[k] += v[k] / total as f32;
            }
        }
        acc
    }

    /// [`Octex::compute_filtered`] of a node with children, bit for bit (the same sums in the
    /// same order), reading the children's areas and filtered samples as one slice each when
    /// their block lies in one page; `None` (compute it the general way) when it does not, or
    /// when the children's areas add up to nothing (the equal-weights case).
    #[inline]
    pub(crate) fn compute_filtered_block(&self, n: u32, node: Node, channel: usize) -> Option<Value> {
        debug_assert!(node.exists != 0);
        let ch = &self.channels[channel];
        let k = node.potential.count_ones() as usize;
        let first = node.first_child as usize;
        let areas = self.areas.run(first..first + k)?;
        let b = ch.desc.ty.bytes();
        let filtered = ch.filtered.run(first..first + k)?;
        let mut mean = ChildMean::default();
        let mut rest = node.potential;
        for (r, &a) in areas.iter().enumerate() {
            let bit = rest & rest.wrapping_neg();
            rest &= rest - 1;
            if node.exists & bit != 0 {
                mean.add_child(a as f64, ch.desc.ty.decode(&filtered[r * b..(r + 1) * b]));
            } else {
                mean.add_missing(a as f64);
            }
        }
        mean.finish(|| self.own_mean(n, channel))
    }

    /// A parent's filtered samples and direction in one pass over its block of children, for
    /// the loader: what [`Octex::compute_filtered_block`] gives for each channel and
    /// [`Octex::directions_of`] for the direction, bit for bit (the same sums in the same
    /// order), for a parent that has children, no extras and no thin part (not mixed), with
    /// at most [`BLOCK_CHANNELS`] channels, whose children's block lies in one page; `None`
    /// for any other node or when its children's areas add up to nothing (the caller then
    /// computes it the general way). Writes the channels' encoded filtered samples end to end
    /// into `recs`; gives the direction when a normal-tagged sample is at or below the node
    /// (its own or a child's direction tagged), else `None` (the node keeps its direction).
    pub(crate) fn parent_filter_block(&self, n: u32, node: Node, recs: &mut [u8]) -> Option<Option<u8>> {
        let nch = self.channels.len();
        if node.exists == 0 || node.flags & (flag::EXTRAS | flag::MIXED) != 0 || nch > BLOCK_CHANNELS {
            return None;
        }
        let first = node.first_child as usize;
        let block = first..first + node.potential.count_ones() as usize;
        let areas = self.areas.run(block.clone())?;
        let dirs = self.dirs.run(block.clone())?;
        let mut filtered: [&[u8]; BLOCK_CHANNELS] = [&[]; BLOCK_CHANNELS];
        for (f, ch) in filtered.iter_mut().zip(&self.channels) {
            *f = ch.filtered.run(block.clone())?;
        }
        let mut means: [ChildMean; BLOCK_CHANNELS] = Default::default();
        let mut dir = DirMean::default();
        let (mut missing, mut child_tagged) = (0.0f64, false);
        let mut rest = node.potential;
        for (r, &a) in areas.iter().enumerate() {
            let bit = rest & rest.wrapping_neg();
            rest &= rest - 1;
            let a = f64::from(a);
            if node.exists & bit != 0 {
                for ((mean, ch), f) in means.iter_mut().zip(&self.channels).zip(&filtered) {
                    let b = ch.desc.ty.bytes();
                    mean.add_child(a, ch.desc.ty.decode(&f[r * b..(r + 1) * b]));
                }
                child_tagged |= dirs[r] != super::normal::UNTAGGED;
                dir.add(dirs[r], a);
            } else {
                for mean in &mut means[..nch] {
                    mean.add_missing(a);
                }
                missing += a;
            }
        }
        let mut values = [[0.0f32; 4]; BLOCK_CHANNELS];
        for (c, mean) in means.into_iter().take(nch).enumerate() {
            values[c] = mean.finish(|| self.sample_value(n, SampleRef::Primary, c))?;
        }
        let mut at = 0;
        for (ch, v) in self.channels.iter().zip(&values) {
            let b = ch.desc.ty.bytes();
            ch.desc.ty.encode(*v, &mut recs[at..at + b]);
            at += b;
        }
        let code = self.normals[n as usize];
        if code == super::normal::UNTAGGED && !child_tagged {
            return Some(None);
        }
        // The missing children stand in with the node's own sample (facing the node's
        // surface where untagged), as `directions_of` adds it.
        let total = f64::from(self.areas[n as usize]);
        if missing > 0.0 && total > 0.0 {
            let code = if code == super::normal::UNTAGGED { self.facing(n) } else { code };
            dir.add(code, total * (missing / total));
        }
        Some(Some(dir.finish()))
    }

    /// The stored filtered sample of `node` (valid after [`Octex::update_filtered`]).
    pub fn filtered_value(&self, node: NodeId, channel: usize) -> Value {
        let ch = &self.channels[channel];
        ch.desc.ty.decode(ch.filtered.get(node.0 as usize))
    }

    /// Filtered lookup for a footprint of model-space width `width` at `p`: the filtered
    /// samples of the two levels whose cells are nearest that width, blended. Leaves deeper
    /// than the footprint are never reached; where the tree stops above it, the deepest value
    /// is used (it is constant below).
    pub fn get_filtered(&self, p: glam::Vec3, normal: Option<glam::Vec3>, width: f32, channel: usize) -> Value {
        self.get_filtered_sided(p, normal, width, channel, true)
    }

    /// [`Octex::get_filtered`] without the side records of thin parts: a parent at a thin
    /// part gives the mean of all its sides (its stored filtered sample), not the record of
    /// the side facing `normal`; leaves still pick their sample by normal. (What a reader
    /// that keeps only the filtered samples shows; a comparison for tests and tools.)
    pub fn get_filtered_all_sides(
        &self,
        p: glam::Vec3,
        normal: Option<glam::Vec3>,
        width: f32,
        channel: usize,
    ) -> Value {
        self.get_filtered_sided(p, normal, width, channel, false)
    }

    fn get_filtered_sided(
        &self,
        p: glam::Vec3,
        normal: Option<glam::Vec3>,
        width: f32,
        channel: usize,
        sided: bool,
    ) -> Value {
        let filtered_for = |n: NodeId, normal: Option<glam::Vec3>, channel: usize| {
            if sided {
                self.filtered_for(n, normal, channel)
            } else {
                self.filtered_value(n, channel)
            }
        };
        let lod = if width > 0.0 { (self.root.size / width).log2() } else { f32::INFINITY };
        let lo = lod.floor().max(0.0);
        let t = if lod.is_finite() { (lod - lo).clamp(0.0, 1.0) } else { 0.0 };
        let d0 = if lod.is_finite() { lo as u32 } else { u32::MAX };
        let mut n = 0u32;
        let mut depth = 0u32;
        let Some(q) = self.root.lattice(p) else {
            return filtered_for(NodeId(0), normal, channel);
        };
        // Value at depth d0 and d0 + 1.
        let mut v0: Option<Value> = None;
        loop {
            let node = self.nodes[n as usize];
            let here_leaf = node.exists == 0;
            if depth == d0 {
                v0 = Some(if here_leaf {
                    self.node_value(NodeId(n), normal, channel)
                } else {
                    filtered_for(NodeId(n), normal, channel)
                });
            }
            if depth == d0.saturating_add(1) || here_leaf {
                let v1 = if here_leaf {
                    self.node_value(NodeId(n), normal, channel)
                } else {
                    filtered_for(NodeId(n), normal, channel)
                };
                let a = v0.unwrap_or(v1);
                return std::array::from_fn(|k| a[k] + (v1[k] - a[k]) * t);
            }
            let o = super::lattice_octant(q, depth);
            if node.exists & (1 << o) == 0 {
                // Missing child: the parent's own sample stands for it at every depth below
                // (off the surface, below a parent with all its children, the filtered one).
                let v1 = if node.exists == node.potential {
                    filtered_for(NodeId(n), normal, channel)
                } else {
                    self.node_value(NodeId(n), normal, channel)
                };
                let a = v0.unwrap_or(v1);
                return std::array::from_fn(|k| a[k] + (v1[k] - a[k]) * t);
            }
            n = node.slot_of(o);
            depth += 1;
        }
    }
}

/// How a filtered lookup reconstructs values between the samples of one level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Filter {
    /// The value of the cell the point falls in, at the two levels around the footprint,
    /// blended (the paper's box-filtered 3D MIP map): constant inside a cell, so a magnified
    /// view shows cell edges.
    #[default]
    Box,
    /// Trilinear interpolation over the eight cell centres nearest the point at each of the
    /// two levels around the footprint (as a 3D texture would), blended as trilinear MIP
    /// mapping: continuous across cell faces. A neighbour cell takes the sample that stands
    /// for it at that level (its own, or where the tree stops above that level the deepest
    /// node's, picked by the lookup's normal); a cell off the surface (an octant no potential
    /// child covers) has no value and its weight goes to the others. The level is never
    /// finer than the tree's deepest node, so a magnified view interpolates between leaves.
    Smooth,
}

impl std::str::FromStr for Filter {
    type Err = crate::Error;

    /// `box` or `smooth`.
    fn from_str(s: &str) -> crate::Result<Filter> {
        match s {
            "box" => Ok(Filter::Box),
            "smooth" => Ok(Filter::Smooth),
            _ => Err(crate::Error::InvalidParameter(format!("filter {s:?}: expected box or smooth"))),
        }
    }
}

/// The eight cells around a point at one depth that [`Filter::Smooth`] interpolates between:
/// the lattice coordinates of each cell's lower corner (`None` outside the root cube) and its
/// trilinear weight, in Gray-code order (each cell a face neighbour of the one before, so a
/// path-caching descent shares most of its path with the previous one).
pub(crate) struct Corners {
    pub cells: [Option<[u32; 3]>; 8],
    pub weights: [f32; 8],
}

/// Gray-code order of the corners of a cube: bit 0 is x, bit 1 y, bit 2 z.
pub(crate) const GRAY: [usize; 8] = [0, 1, 3, 2, 6, 7, 5, 4];

/// The corners of [`Filter::Smooth`] at `depth` for `p`; `None` when `p` is outside the root
/// cube (lookups there take the root's value).
#[inline]
pub(crate) fn smooth_corners(root: &super::RootCube, p: glam::Vec3, depth: u32) -> Option<Corners> {
    root.lattice(p)?;
    let depth = depth.min(super::MAX_DEPTH as u32);
    // Position in units of cells at `depth`, less half a cell: cell centres fall on integers.
    let cells_across = (1u64 << depth) as f32;
    let u = (p - root.origin) * (cells_across / root.size) - glam::Vec3::splat(0.5);
    let base = u.floor();
    let t = u - base;
    let shift = super::LATTICE_BITS - depth;
    let side = 1i64 << depth;
    let base = [base.x as i64, base.y as i64, base.z as i64];
    let t = [t.x, t.y, t.z];
    // Per axis, the lower and upper cell: weight, whether inside the root, lattice coordinate.
    let mut w = [[0.0f32; 2]; 3];
    let mut inside = [[false; 2]; 3];
    let mut q = [[0u32; 2]; 3];
    for a in 0..3 {
        for bit in 0..2 {
            let c = base[a] + bit as i64;
            w[a][bit] = if bit == 1 { t[a] } else { 1.0 - t[a] };
            inside[a][bit] = (0..side).contains(&c);
            q[a][bit] = (c.clamp(0, side - 1) as u32) << shift;
        }
    }
    let mut out = Corners { cells: [None; 8], weights: [0.0; 8] };
    for (slot, &k) in GRAY.iter().enumerate() {
        let (x, y, z) = (k & 1, k >> 1 & 1, k >> 2 & 1);
        // (The product in axis order, as a running product from 1 would give it.)
        out.weights[slot] = w[0][x] * w[1][y] * w[2][z];
        out.cells[slot] = (inside[0][x] && inside[1][y] && inside[2][z]).then_some([q[0][x], q[1][y], q[2][z]]);
    }
    Some(out)
}

/// The value of one cell at a level for [`Filter::Smooth`]: `Some` where the cell is on the
/// surface (or the tree stops above it at a node that stands for it), `None` for a cell off
/// the surface, which carries the value a box lookup there would read.
pub(crate) type CellValue = (Value, bool);

/// Blends the cells of [`smooth_corners`]: the weighted mean of those on the surface, written
/// as the first one's value plus weighted differences so that equal values give that value
/// exactly (smooth lookups equal box lookups on constant regions). `None` when no cell with
/// weight is on the surface.
/// `value` gets the corner's index in Gray-code order (see [`GRAY`]) and its lattice point,
/// and is called only for corners with weight inside the root.
pub(crate) fn blend_corners(c: &Corners, mut value: impl FnMut(usize, [u32; 3]) -> CellValue) -> Option<Value> {
    let mut base: Option<Value> = None;
    let mut acc = [0.0f32; 4];
    let mut total = 0.0f32;
    for (slot, (cell, &w)) in c.cells.iter().zip(&c.weights).enumerate() {
        let Some(q) = cell else { continue };
        if w <= 0.0 {
            continue;
        }
        let (v, on_surface) = value(slot, *q);
        if !on_surface {
            continue;
        }
        let b = *base.get_or_insert(v);
        for k in 0..4 {
            acc[k] += w * (v[k] - b[k]);
        }
        total += w;
    }
    let b = base?;
    Some(std::array::from_fn(|k| b[k] + acc[k] / total))
}

impl Octex {
    /// The deepest level of any live node (the root is 0).
    ///
    /// # Complexity
    /// Linear in the number of slots.
    pub fn max_depth(&self) -> u8 {
        self.nodes.iter().filter(|n| n.flags & flag::FREE == 0).map(|n| n.depth).max().unwrap_or(0)
    }

    /// A lookup with either filter: [`Octex::get_filtered`] for [`Filter::Box`],
    /// [`Octex::get_smooth`] for [`Filter::Smooth`].
    pub fn get_sampled(
        &self,
        p: glam::Vec3,
        normal: Option<glam::Vec3>,
        width: f32,
        channel: usize,
        filter: Filter,
    ) -> Value {
        match filter {
            Filter::Box => self.get_filtered(p, normal, width, channel),
            Filter::Smooth => self.get_smooth(p, normal, width, channel),
        }
    }

    /// Smooth filtered lookup ([`Filter::Smooth`]) for a footprint of model-space width
    /// `width` at `p`: trilinear over the cell centres of each of the two levels nearest that
    /// width (never finer than the tree's deepest node), blended. The packed form's
    /// [`Accessor::smooth`](crate::Accessor::smooth) gives the same values and is the one
    /// to use for many lookups.
    ///
    /// # Complexity
    /// Linear in the number of slots (to find the deepest level, [`Octex::max_depth`]), then
    /// 16 descents.
    pub fn get_smooth(&self, p: glam::Vec3, normal: Option<glam::Vec3>, width: f32, channel: usize) -> Value {
        self.smooth_below(p, normal, width, channel, self.max_depth())
    }

    /// [`Octex::get_smooth`] with the deepest level given.
    pub(crate) fn smooth_below(
        &self,
        p: glam::Vec3,
        normal: Option<glam::Vec3>,
        width: f32,
        channel: usize,
        finest: u8,
    ) -> Value {
        let (d0, frac) = smooth_level(self.root.size, width, finest);
        let level = |d: u32| -> Option<Value> {
            let c = smooth_corners(&self.root, p, d)?;
            let v = blend_corners(&c, |_, q| self.cell_value(q, d, normal, channel));
            // No cell with weight on the surface: the box value of the point's own cell.
            Some(v.unwrap_or_else(|| self.cell_value(self.root.lattice(p).unwrap_or([0; 3]), d, normal, channel).0))
        };
        let Some(a) = level(d0) else {
            return self.get_filtered(p, normal, width, channel);
        };
        if frac == 0.0 {
            return a;
        }
        let b = level(d0 + 1).unwrap_or(a);
        std::array::from_fn(|k| a[k] + (b[k] - a[k]) * frac)
    }

    /// What stands for the cell at lattice point `q`, depth `d`, for [`Filter::Smooth`] (see
    /// [`CellValue`]): the box lookup's value at that level.
    fn cell_value(&self, q: [u32; 3], d: u32, normal: Option<glam::Vec3>, channel: usize) -> CellValue {
        let dir = normal.and_then(|v| v.try_normalize());
        let cos_t = self.normal_threshold_deg.to_radians().cos();
        // The sample read faces the lookup (tagged within the threshold, or untagged): a cell
        // of the other side of a thin part does not stand for this one.
        let faces = |code: u8| dir.is_none_or(|d| crate::packed::faces(code, d, cos_t));
        let own = |n: u32| {
            let r = self.pick_sample(n, normal);
            (self.sample_value(n, r, channel), faces(self.own_facing(n, r)))
        };
        let filtered = |n: u32| (self.filtered_for(NodeId(n), normal, channel), faces(self.filtered_code(n, dir)));
        let mut n = 0u32;
        let mut depth = 0u32;
        loop {
            let node = self.nodes[n as usize];
            if node.exists == 0 {
                return own(n);
            }
            if depth == d {
                return filtered(n);
            }
            let o = super::lattice_octant(q, depth);
            if node.exists & (1 << o) == 0 {
                // A missing child stands in with the parent's own sample; with all potential
                // children present, the octant is off the surface.
                return if node.exists == node.potential { (filtered(n).0, false) } else { own(n) };
            }
            n = node.slot_of(o);
            depth += 1;
        }
    }

    /// The direction sample `r` of node `n` stands for, as smooth lookups test whether a
    /// cell faces them: its normal tag; for the untagged sample of a node with one sample,
    /// the facing of the surface it stands for (a leaf's cell; a parent's missing children,
    /// where they face one way); else untagged (it stands for every direction).
    pub(crate) fn own_facing(&self, n: u32, r: SampleRef) -> u8 {
        let code = self.sample_normal(n, r);
        if code != super::normal::UNTAGGED || !self.facings_differ || self.sample_count(NodeId(n)) > 1 {
            return code;
        }
        let node = self.nodes[n as usize];
        if node.exists == 0 {
            return self.facings[n as usize];
        }
        // The missing children's facings, weighed by area, if all lie within half the merge
        // angle of their mean.
        let missing = node.potential & !node.exists;
        let mut sum = glam::Vec3::ZERO;
        let mut first = None;
        let mut same = true;
        for o in (0..8).filter(|o| missing & (1 << o) != 0) {
            let s = node.slot_of(o);
            let f = self.facings[s as usize];
            let Some(d) = super::normal::decode(f) else { return super::normal::UNTAGGED };
            sum += d * self.areas[s as usize].max(f32::MIN_POSITIVE);
            same &= *first.get_or_insert(f) == f;
        }
        match first {
            None => super::normal::UNTAGGED,
            Some(f) if same => f,
            Some(_) => {
                let Some(mean) = sum.try_normalize() else { return super::normal::UNTAGGED };
                let cos_half = self.cos_half_threshold();
                let one_way = (0..8).filter(|o| missing & (1 << o) != 0).all(|o| {
                    super::normal::decode(self.facings[node.slot_of(o) as usize])
                        .is_some_and(|d| d.dot(mean) >= cos_half)
                });
                if one_way {
                    super::normal::encode(mean)
                } else {
                    super::normal::UNTAGGED
                }
            }
        }
    }

    /// The normal code of what [`Octex::filtered_for`] reads at parent `n` for a lookup
    /// facing `dir`: its side record's, else the direction of the tagged samples below it.
    fn filtered_code(&self, n: u32, dir: Option<glam::Vec3>) -> u8 {
        let Some(d) = dir else { return super::normal::UNTAGGED };
        if self.nodes[n as usize].flags & flag::MIXED != 0 {
            if let Some(list) = self.dir_filtered.get(&n) {
                let cos_t = self.normal_threshold_deg.to_radians().cos();
                return list[pick_side(list.iter().map(|e| e.normal), d, cos_t)].normal;
            }
        }
        self.dirs[n as usize]
    }

    /// The filtered sample of a parent as a lookup facing `normal` reads it: at a thin part
    /// (a parent with normal-tagged filtered samples, see [`Octex::refresh_directions`]) the
    /// record of the side closest to `normal` within the merge threshold, else that of the
    /// untagged samples, else the closest side; everywhere else, and without a normal, the
    /// filtered sample.
    pub(crate) fn filtered_for(&self, node: NodeId, normal: Option<glam::Vec3>, channel: usize) -> Value {
        let n = node.0;
        if let (Some(dir), true) =
            (normal.and_then(|d| d.try_normalize()), self.nodes[n as usize].flags & flag::MIXED != 0)
        {
            if let Some(list) = self.dir_filtered.get(&n) {
                let i = pick_side(list.iter().map(|e| e.normal), dir, self.normal_threshold_deg.to_radians().cos());
                let ch = &self.channels[channel];
                if let Some(bytes) = list[i].data.get(self.extra_range(channel)) {
                    return ch.desc.ty.decode(bytes);
                }
            }
        }
        self.filtered_value(node, channel)
    }

    /// The side records of a parent at a thin part, among which [`Octex::get_filtered`]
    /// picks the one facing the lookup's normal: each side's normal (`None` for the record
    /// of the untagged samples) and its value per channel, the area-weighted mean of the
    /// same-side samples under the cell. Empty where the node has none (a leaf, or a parent
    /// whose surface faces one way: its filtered sample stands for every lookup). Valid
    /// after [`Octex::update_filtered`].
    pub fn filtered_sides(&self, node: NodeId) -> Vec<(Option<glam::Vec3>, Vec<Value>)> {
        self.side_records(node)
            .unwrap_or_default()
            .into_iter()
            .map(|(code, vals)| (super::normal::decode(code), vals))
            .collect()
    }

    /// The direction of the normal-tagged samples under `node` (their area-weighted mean
    /// normal's code), [`normal::UNTAGGED`](super::normal::UNTAGGED) when it has none.
    pub(crate) fn subtree_direction(&self, node: NodeId) -> u8 {
        self.dirs[node.0 as usize]
    }

    /// The side records of a parent at a thin part, for the packed form: (normal code, one
    /// value per channel), `None` where it has none.
    pub(crate) fn side_records(&self, node: NodeId) -> Option<Vec<(u8, Vec<Value>)>> {
        if self.nodes[node.0 as usize].flags & flag::MIXED == 0 {
            return None;
        }
        let list = self.dir_filtered.get(&node.0)?;
        Some(
            list.iter()
                .map(|e| {
                    let vals = (0..self.channels.len())
                        .map(|c| self.channels[c].desc.ty.decode(&e.data[self.extra_range(c)]))
                        .collect();
                    (e.normal, vals)
                })
                .collect(),
        )
    }

    /// Derives the normal-tagged filtered samples of node `n` (its children's are current):
    /// its direction (`dirs`: the area-weighted mean normal of the tagged samples below it)
    /// and, for a parent flagged mixed (a thin part inside), one record per side. The sides
    /// are clusters of what the children stand for: a child with sides of its own brings
    /// each of them; a leaf child brings each of its samples (with the area it stands for:
    /// a tagged sample its normal, the untagged one no direction); any other child (its
    /// surface within the threshold: one side) brings its filtered sample with its
    /// direction; missing children bring the parent's own samples. Contributions whose
    /// directions lie within half the merge angle of a cluster's mean join it (the closest),
    /// others start one, up to [`MAX_SAMPLES_PER_NODE`](super::MAX_SAMPLES_PER_NODE); the
    /// untagged ones make one more record. A side's record is the area-weighted mean of its
    /// contributions: the same-side leaf samples under the cell.
    pub(super) fn refresh_directions(&mut self, n: u32) {
        let d = self.directions_of(n);
        self.set_directions(n, d);
    }

    /// What [`Octex::refresh_directions`] writes for node `n`, computed without writing
    /// (the loader computes a level's on every core, then writes them).
    pub(super) fn directions_of(&self, n: u32) -> Directions {
        let node = self.nodes[n as usize];
        let keep_or_drop = if node.flags & flag::MIXED != 0 { Sides::Drop } else { Sides::Keep };
        if node.exists == 0 && node.flags & flag::EXTRAS == 0 {
            // A leaf with one sample (most nodes): its direction is the sample's, or its
            // surface's facing where the sample is untagged (as the mean below gives it:
            // one contribution). A mixed parent that became a leaf drops its side records.
            let code = self.normals[n as usize];
            let dir = if code == super::normal::UNTAGGED { self.facing(n) } else { code };
            return Directions { dir, sides: keep_or_drop };
        }
        if node.exists == 0 || node.flags & flag::MIXED == 0 {
            // One side (or a leaf): only the direction, from the children's and the samples'
            // codes, without values.
            let mut mean = DirMean::default();
            let mut add = |code: u8, a: f64| mean.add(code, a);
            // Untagged samples face the node's surface (untagged where that is mixed).
            let facing = self.facing(n);
            let own = |t: &Octex, scale: f64, add: &mut dyn FnMut(u8, f64)| {
                let count = t.sample_count(NodeId(n));
                let or_facing = |code: u8| if code == super::normal::UNTAGGED { facing } else { code };
                if count == 1 {
                    add(or_facing(t.normals[n as usize]), f64::from(t.areas[n as usize]) * scale);
                    return;
                }
                let shares = t.sample_areas(n);
                let total = f64::from(t.areas[n as usize]);
                for i in 0..count {
                    let r = if i == 0 { SampleRef::Primary } else { SampleRef::Extra(i - 1) };
                    let a = shares.as_ref().map_or(total / count as f64, |w| f64::from(w[i]));
                    add(or_facing(t.sample_normal(n, r)), a * scale);
                }
            };
            if node.exists == 0 {
                own(self, 1.0, &mut add);
            } else {
                let mut missing = 0.0f64;
                let first = node.first_child as usize;
                let block = first..first + node.potential.count_ones() as usize;
                if let (Some(dirs), Some(areas)) = (self.dirs.run(block.clone()), self.areas.run(block)) {
                    // The block in one page (mostly): one page lookup per array, the same
                    // sums in the same (octant) order as below.
                    let mut rest = node.potential;
                    for (&dir, &a) in dirs.iter().zip(areas) {
                        let bit = rest & rest.wrapping_neg();
                        rest &= rest - 1;
                        if node.exists & bit != 0 {
                            add(dir, f64::from(a));
                        } else {
                            missing += f64::from(a);
                        }
                    }
                } else {
                    for o in 0..8 {
                        if node.potential & (1 << o) != 0 {
                            let c = node.slot_of(o) as usize;
                            if node.exists & (1 << o) != 0 {
                                add(self.dirs[c], f64::from(self.areas[c]));
                            } else {
                                missing += f64::from(self.areas[c]);
                            }
                        }
                    }
                }
                let total = f64::from(self.areas[n as usize]);
                if missing > 0.0 && total > 0.0 {
                    own(self, missing / total, &mut add);
                }
            }
            let dir = mean.finish();
            // A mixed parent that became a leaf drops its side records.
            return Directions { dir, sides: keep_or_drop };
        }
        let channels = self.channels.len();
        // (direction code, area) per contribution, and its value per channel in `vals`
        // (`channels` apiece: one buffer, not one allocation per contribution).
        let mut parts: Vec<(u8, f64)> = Vec::with_capacity(16);
        let mut vals: Vec<Value> = Vec::with_capacity(16 * channels);
        let own = |t: &Octex, scale: f64, parts: &mut Vec<(u8, f64)>, vals: &mut Vec<Value>| {
            let count = t.sample_count(NodeId(n));
            let shares = t.sample_areas(n);
            let total = f64::from(t.areas[n as usize]);
            for i in 0..count {
                let r = if i == 0 { SampleRef::Primary } else { SampleRef::Extra(i - 1) };
                let a = shares.as_ref().map_or(total / count as f64, |w| f64::from(w[i]));
                vals.extend((0..channels).map(|c| t.sample_value(n, r, c)));
                parts.push((t.sample_normal(n, r), a * scale));
            }
        };
        {
            let mut missing_area = 0.0f64;
            for o in 0..8 {
                if node.potential & (1 << o) == 0 {
                    continue;
                }
                let c = node.slot_of(o);
                if node.exists & (1 << o) == 0 {
                    // A missing child holding one side: the parent's sample a lookup facing
                    // that side reads stands for it.
                    let facing = self.facing(c);
                    match super::normal::decode(facing) {
                        Some(d) => {
                            let r = self.pick_sample(n, Some(d));
                            vals.extend((0..channels).map(|k| self.sample_value(n, r, k)));
                            parts.push((facing, f64::from(self.areas[c as usize])));
                        }
                        None => missing_area += f64::from(self.areas[c as usize]),
                    }
                    continue;
                }
                let cn = self.nodes[c as usize];
                if let Some(list) = self.dir_filtered.get(&c).filter(|_| cn.flags & flag::MIXED != 0 && cn.exists != 0)
                {
                    for e in list {
                        vals.extend(
                            (0..channels).map(|k| self.channels[k].desc.ty.decode(&e.data[self.extra_range(k)])),
                        );
                        parts.push((e.normal, f64::from(e.area)));
                    }
                } else if cn.exists == 0 {
                    let count = self.sample_count(NodeId(c));
                    let shares = self.sample_areas(c);
                    let total = f64::from(self.areas[c as usize]);
                    // An untagged sample of a leaf holding one side faces that side.
                    let facing = self.facing(c);
                    for i in 0..count {
                        let r = if i == 0 { SampleRef::Primary } else { SampleRef::Extra(i - 1) };
                        let a = shares.as_ref().map_or(total / count as f64, |w| f64::from(w[i]));
                        vals.extend((0..channels).map(|k| self.sample_value(c, r, k)));
                        let code = self.sample_normal(c, r);
                        parts.push((if code == super::normal::UNTAGGED { facing } else { code }, a));
                    }
                } else {
                    vals.extend((0..channels).map(|k| self.filtered_value(NodeId(c), k)));
                    parts.push((self.dirs[c as usize], f64::from(self.areas[c as usize])));
                }
            }
            if missing_area > 0.0 {
                let total = f64::from(self.areas[n as usize]);
                own(self, if total > 0.0 { missing_area / total } else { 0.0 }, &mut parts, &mut vals);
            }
        }
        // The mean direction of the tagged contributions.
        let mut sum = glam::Vec3::ZERO;
        for (code, a) in &parts {
            if let Some(d) = super::normal::decode(*code) {
                sum += d * (a.max(1e-30) as f32).max(f32::MIN_POSITIVE);
            }
        }
        let dir = if parts.iter().any(|p| p.0 != super::normal::UNTAGGED) {
            super::normal::encode(sum.try_normalize().unwrap_or(glam::Vec3::Z))
        } else {
            super::normal::UNTAGGED
        };
        let sides = match self.sides(&parts, &vals) {
            Some(list) => Sides::Set(list),
            None => Sides::Drop,
        };
        Directions { dir, sides }
    }

    /// Writes node `n`'s direction and side records as [`Octex::directions_of`] gave them,
    /// only where they change (writing copies a page that a clone shares: an undo snapshot,
    /// the tree before the stroke).
    pub(super) fn set_directions(&mut self, n: u32, d: Directions) {
        if self.dirs[n as usize] != d.dir {
            self.dirs[n as usize] = d.dir;
        }
        self.set_sides(n, d.sides);
    }

    /// Writes node `n`'s side records as [`Octex::directions_of`] gave them (see
    /// [`Octex::set_directions`]).
    pub(super) fn set_sides(&mut self, n: u32, sides: Sides) {
        match sides {
            Sides::Keep => {}
            Sides::Drop => {
                if self.dir_filtered.get(&n).is_some() {
                    self.dir_filtered.remove(&n);
                }
            }
            Sides::Set(list) => {
                // Not when the records stay what they are, as a coarse cell's 8-bit means
                // mostly do after a small stroke.
                let same = self.dir_filtered.get(&n).is_some_and(|old| same_records(old, &list));
                if !same {
                    self.dir_filtered.insert(n, list);
                }
            }
        }
    }

    /// The side records of [`Octex::refresh_directions`] from its contributions; `None` when
    /// they make fewer than two records (one side, or no tagged sample: the filtered sample
    /// says it all).
    fn sides(&self, parts: &[(u8, f64)], vals: &[Value]) -> Option<Vec<Extra>> {
        let channels = self.channels.len();
        let cos_join = (self.normal_threshold_deg * 0.5).to_radians().cos();
        struct Side {
            normal: glam::Vec3,
            /// The first member's direction: the side's while its weighed sum is too small
            /// to normalize (members of next to no area).
            seed: glam::Vec3,
            /// `normal` normalized (`seed` while it cannot be), kept as members join.
            dir: glam::Vec3,
            area: f64,
            sums: Vec<[f64; 4]>,
        }
        let mut tagged: Vec<Side> = Vec::new();
        let mut untagged: Option<Side> = None;
        for ((code, a), vals) in parts.iter().zip(vals.chunks_exact(channels.max(1))) {
            // Zero-area contributions (degenerate cells) weigh next to nothing, but something.
            let w = a.max(1e-30);
            let side = match super::normal::decode(*code) {
                None => untagged.get_or_insert_with(|| Side {
                    normal: glam::Vec3::ZERO,
                    seed: glam::Vec3::ZERO,
                    dir: glam::Vec3::ZERO,
                    area: 0.0,
                    sums: vec![[0.0; 4]; channels],
                }),
                Some(d) => {
                    let best =
                        tagged.iter().enumerate().map(|(i, s)| (i, s.dir.dot(d))).max_by(|x, y| x.1.total_cmp(&y.1));
                    let join = match best {
                        Some((i, c)) if c >= cos_join || tagged.len() >= super::MAX_SAMPLES_PER_NODE - 1 => Some(i),
                        _ => None,
                    };
                    let i = join.unwrap_or_else(|| {
                        tagged.push(Side {
                            normal: glam::Vec3::ZERO,
                            seed: d,
                            dir: d,
                            area: 0.0,
                            sums: vec![[0.0; 4]; channels],
                        });
                        tagged.len() - 1
                    });
                    let s = &mut tagged[i];
                    s.normal += d * w as f32;
                    s.dir = s.normal.try_normalize().unwrap_or(s.seed);
                    s
                }
            };
            side.area += w;
            for (acc, v) in side.sums.iter_mut().zip(vals) {
                for k in 0..4 {
                    acc[k] += w * f64::from(v[k]);
                }
            }
        }
        if tagged.is_empty() || tagged.len() + usize::from(untagged.is_some()) < 2 {
            return None;
        }
        let record = |s: &Side, code: u8| {
            let mut data = vec![0u8; self.record_bytes()];
            for (c, acc) in s.sums.iter().enumerate() {
                let v = acc.map(|x| (x / s.area) as f32);
                self.channels[c].desc.ty.encode(v, &mut data[self.extra_range(c)]);
            }
            Extra { normal: code, data, area: s.area as f32 }
        };
        let mut out: Vec<Extra> = tagged.iter().map(|s| record(s, super::normal::encode(s.dir))).collect();
        if let Some(u) = &untagged {
            out.push(record(u, super::normal::UNTAGGED));
        }
        Some(out)
    }
}

/// Whether two lists of side records are the same bit for bit (areas compared by their
/// bits, so that keeping the old list leaves the tree exactly as writing the new one would).
fn same_records(a: &[Extra], b: &[Extra]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| x.normal == y.normal && x.area.to_bits() == y.area.to_bits() && x.data == y.data)
}

/// Which of a node's side records (normal codes, [`normal::UNTAGGED`](super::normal::UNTAGGED)
/// for the untagged one) a lookup facing `dir` (unit) reads: the closest tagged one within
/// `cos_t`, else the untagged one, else the closest tagged one (the rule of leaf samples).
pub(crate) fn pick_side(codes: impl Iterator<Item = u8>, dir: glam::Vec3, cos_t: f32) -> usize {
    let mut best: Option<(usize, f32)> = None;
    let mut untagged = None;
    for (i, code) in codes.enumerate() {
        match super::normal::decode(code) {
            None => {
                untagged.get_or_insert(i);
            }
            Some(nd) => {
                let d = nd.dot(dir);
                if best.is_none_or(|(_, bd)| d > bd) {
                    best = Some((i, d));
                }
            }
        }
    }
    match (best, untagged) {
        (Some((i, d)), _) if d >= cos_t => i,
        (_, Some(u)) => u,
        (Some((i, _)), None) => i,
        (None, None) => 0,
    }
}

/// The two levels [`Filter::Smooth`] blends for a footprint of `width` in a root cube of edge
/// `root_size`, and the blend fraction: those of the box filter, but never deeper than
/// `finest` (a footprint finer than the deepest cells interpolates between them).
#[inline]
pub(crate) fn smooth_level(root_size: f32, width: f32, finest: u8) -> (u32, f32) {
    let finest = u32::from(finest);
    if width > 0.0 {
        let lod = (root_size / width).log2().max(0.0);
        if lod.is_finite() && lod < finest as f32 {
            let lo = lod.floor();
            return (lo as u32, lod - lo);
        }
    }
    (finest, 0.0)
}

/// Most channels [`Octex::parent_filter_block`] takes (trees with more are computed the
/// general way).
pub(crate) const BLOCK_CHANNELS: usize = 4;

/// The area-weighted mean direction of a node's one-sided contributions (normal codes), as
/// [`Octex::directions_of`] computes it: untagged contributions count for nothing, and where
/// every tagged one has the same code the mean is that code.
#[derive(Default)]
struct DirMean {
    sum: glam::Vec3,
    /// The one code every tagged contribution has, if so: `None` before any, `Some(None)`
    /// once two differ.
    same: Option<Option<u8>>,
}

impl DirMean {
    #[inline]
    fn add(&mut self, code: u8, area: f64) {
        if let Some(d) = super::normal::decode(code) {
            self.sum += d * (area as f32).max(f32::MIN_POSITIVE);
            self.same = match self.same {
                None => Some(Some(code)),
                Some(Some(c)) if c == code => Some(Some(c)),
                _ => Some(None),
            };
        }
    }

    /// The mean's code ([`UNTAGGED`](super::normal::UNTAGGED) without a tagged contribution).
    #[inline]
    fn finish(self) -> u8 {
        match self.same {
            None => super::normal::UNTAGGED,
            Some(Some(code)) => code,
            Some(None) => super::normal::encode(self.sum.try_normalize().unwrap_or(glam::Vec3::Z)),
        }
    }
}

/// The area-weighted mean of a node's children's filtered samples, the missing children
/// weighed together by their area and standing for the node's own mean: the sums of
/// [`Octex::compute_filtered`] and [`Octex::compute_filtered_block`], in the same order, so
/// that both give the same bits.
#[derive(Default)]
struct ChildMean {
    acc: [f64; 4],
    wsum: f64,
    missing_area: f64,
    missing_count: usize,
}

impl ChildMean {
    #[inline]
    fn add_child(&mut self, area: f64, v: Value) {
        for k in 0..4 {
            self.acc[k] += area * v[k] as f64;
        }
        self.wsum += area;
    }

    #[inline]
    fn add_missing(&mut self, area: f64) {
        self.missing_area += area;
        self.missing_count += 1;
    }

    /// The mean, `own` giving the node's own mean for its missing children; `None` when the
    /// areas add up to nothing (zero-area cells: the caller weighs children equally).
    #[inline]
    fn finish(mut self, own: impl FnOnce() -> Value) -> Option<Value> {
        if self.missing_count > 0 {
            let v = own();
            for k in 0..4 {
                self.acc[k] += self.missing_area * v[k] as f64;
            }
            self.wsum += self.missing_area;
        }
        (self.wsum > 0.0).then(|| self.acc.map(|x| (x / self.wsum) as f32))
    }
}
