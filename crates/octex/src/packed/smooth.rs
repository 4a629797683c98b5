//! The cell cache of smooth lookups ([`Filter::Smooth`](crate::Filter::Smooth), issue 16).
//!
//! A smooth lookup reads the eight cells around its point at each of two levels. Where a
//! cell's path ends in the tree is a pure function of the cell (the packed tree never
//! changes), so the accessor keeps, for every depth, the last 2x2x2 block of cells it
//! resolved, direct-mapped by the low bit of each cell coordinate: the eight cells of any
//! lookup fall in distinct slots, and a coherent neighbour lookup, whose block moved by a
//! cell or none, finds the cells it shares with the one before where it left them. A cell
//! not there is resolved from its parent cell one level up (through the same cache) by one
//! child step, so a new cell costs the levels up to its nearest cached ancestor, mostly one:
//! the cells of the finer level are children of those of the coarser one, which the lookup
//! resolved just before. The recursion stops at the top-level grid's depth (its entry) or
//! at the root.
//!
//! Each slot also keeps the cell's value for one channel and normal (a stamp says which):
//! neighbouring lookups of a render mostly read the same channel with normals that do not
//! change the value (trees without normal tags). A renderer that alternates channels on one
//! accessor still finds the cells, and decodes their values again.
//!
//! The values are those of the one-at-a-time descents this replaced (each cell a descent
//! through the accessor's cached path, with the editable tree's rule for what stands for a
//! cell; kept in the tests as their oracle), bit for bit: the same samples, blended with the
//! same operations in the same order as `blend_corners` (tree/filter.rs).
//!
//! Measured on the benchmark's random-texel square (scan order, 1.6 cells a lookup at the
//! finer level): about 10 of a lookup's 16 cells are new, each one child step below a cached
//! parent cell. Two layouts mattered: a cell reference of three fields and a value returned
//! as `([f32; 4], bool)` went through memory and their whole-width reloads stalled on the
//! narrower stores that wrote them (perf put a third of the time on those loads), hence the
//! two-scalar [`CellRef`], values in `Vec4` and the inlined value path.

use glam::{Vec3, Vec4};

use super::{Own, PackedOctex, PathEntry};
use crate::tree::{Corners, Value, LATTICE_BITS};

/// Where the path of a cell at some depth ends: the node that stands for the cell (its
/// number in the low 32 bits, its parent rank in the high ones) and what kind of end it is.
/// (Two scalars, so that it passes in registers: a three-field struct is returned through
/// memory, and reading it back whole stalled on the narrower stores that wrote it.)
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(super) struct CellRef {
    node_rank: u64,
    kind: Kind,
}

impl CellRef {
    #[inline(always)]
    fn new(node: u32, rank: u32, kind: Kind) -> CellRef {
        CellRef { node_rank: u64::from(node) | u64::from(rank) << 32, kind }
    }

    #[inline(always)]
    fn node(self) -> u32 {
        self.node_rank as u32
    }

    #[inline(always)]
    fn rank(self) -> u32 {
        (self.node_rank >> 32) as u32
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[repr(u8)]
enum Kind {
    /// A leaf at the cell's depth or above: its own sample.
    #[default]
    Leaf,
    /// A parent at the cell's depth: its filtered sample.
    Parent,
    /// A parent above the cell's depth without the child on the cell's path: its sample for
    /// missing children (or, where it has none, its filtered sample, off the surface).
    Missing,
}

/// One cached cell: its coordinates at the slot's depth (packed by [`key`]), where it ends,
/// and its value and surface flag for the lookups of stamp `stamp`.
#[derive(Debug, Clone, Copy)]
struct Slot {
    value: Vec4,
    key: u64,
    cell: CellRef,
    stamp: u32,
    on_surface: bool,
}

/// No cell has this key (coordinates take 21 bits each).
const NO_KEY: u64 = u64::MAX;

const EMPTY: Slot = Slot {
    value: Vec4::ZERO,
    key: NO_KEY,
    cell: CellRef { node_rank: 0, kind: Kind::Leaf },
    stamp: 0,
    on_surface: false,
};

/// Depths a smooth lookup reads (0 to the deepest).
const DEPTHS: usize = LATTICE_BITS as usize;

/// The cache of an [`Accessor`](super::Accessor)'s smooth lookups (boxed: 8 slots per depth,
/// 8 KiB, made at the first smooth lookup).
#[derive(Debug, Clone)]
pub(super) struct SmoothCache {
    levels: [[Slot; 8]; DEPTHS],
    /// The stamp of the current lookups' values, and the channel and normal it stands for
    /// (the normal only on trees where values depend on it).
    stamp: u32,
    channel: usize,
    normal: Option<Vec3>,
}

#[inline(always)]
fn key(c: [u32; 3]) -> u64 {
    u64::from(c[0]) | u64::from(c[1]) << 21 | u64::from(c[2]) << 42
}

#[inline(always)]
fn slot_of(c: [u32; 3]) -> usize {
    ((c[0] & 1) | (c[1] & 1) << 1 | (c[2] & 1) << 2) as usize
}

impl SmoothCache {
    pub(super) fn new() -> Box<SmoothCache> {
        Box::new(SmoothCache { levels: [[EMPTY; 8]; DEPTHS], stamp: 1, channel: usize::MAX, normal: None })
    }

    /// Starts a lookup in `channel` facing `normal`: the cached values stay valid when both
    /// are those of the lookup before (the normal only where `normal_matters`).
    #[inline]
    pub(super) fn begin(&mut self, channel: usize, normal: Option<Vec3>, normal_matters: bool) {
        let normal = if normal_matters { normal } else { None };
        if channel != self.channel || normal != self.normal {
            self.channel = channel;
            self.normal = normal;
            self.stamp = self.stamp.wrapping_add(1);
            if self.stamp == 0 {
                // Wrapped: no slot may keep a value from 2^32 lookups ago.
                for s in self.levels.iter_mut().flatten() {
                    s.stamp = 0;
                }
                self.stamp = 1;
            }
        }
    }

    /// The node standing for cell `c` (coordinates at depth `d`): cached, or resolved from
    /// its nearest cached ancestor cell (or the grid's entry, or the root) by one child step
    /// per level, each level's cell cached on the way down.
    #[inline]
    fn cell(&mut self, t: &PackedOctex, d: usize, c: [u32; 3]) -> CellRef {
        let at = |k: usize| {
            let s = (d - k) as u32;
            [c[0] >> s, c[1] >> s, c[2] >> s]
        };
        // Up to the nearest cached ancestor or a level that needs no parent.
        let mut k = d;
        let mut r = loop {
            let ck = at(k);
            let s = &self.levels[k][slot_of(ck)];
            if s.key == key(ck) {
                if k == d {
                    return s.cell;
                }
                break s.cell;
            }
            let base = match &t.grid {
                Some(g) if k == g.depth as usize => {
                    let sh = LATTICE_BITS - k as u32;
                    let (e, gd) = g.entry([ck[0] << sh, ck[1] << sh, ck[2] << sh]);
                    Some(of_entry(e, gd < k))
                }
                _ if k == 0 => Some(of_entry(t.root_entry(), false)),
                _ => None,
            };
            if let Some(r) = base {
                self.store(k, ck, r);
                break r;
            }
            k -= 1;
        };
        // Down again, one child step a level.
        while k < d {
            k += 1;
            let ck = at(k);
            if r.kind == Kind::Parent {
                r = match t.child_entry(r.rank() as usize, slot_of(ck)) {
                    Some(e) => of_entry(e, false),
                    None => CellRef { kind: Kind::Missing, ..r },
                };
            }
            self.store(k, ck, r);
        }
        r
    }

    #[inline(always)]
    fn store(&mut self, d: usize, c: [u32; 3], r: CellRef) {
        let s = &mut self.levels[d][slot_of(c)];
        s.key = key(c);
        s.cell = r;
        s.stamp = 0;
    }

    /// The value standing for cell `c` at depth `d` and whether the cell is on the surface:
    /// what a descent to depth `d` at a point of the cell reads.
    #[inline(always)]
    fn value(&mut self, t: &PackedOctex, d: usize, c: [u32; 3], normal: Option<Vec3>) -> (Vec4, bool) {
        let i = slot_of(c);
        let s = &self.levels[d][i];
        if s.key == key(c) && s.stamp == self.stamp {
            return (s.value, s.on_surface);
        }
        let r = self.cell(t, d, c);
        let (v, on) = t.cell_ref_value(r, normal, self.channel);
        let v = Vec4::from_array(v);
        let s = &mut self.levels[d][i];
        s.stamp = self.stamp;
        s.value = v;
        s.on_surface = on;
        (v, on)
    }

    /// One level of a smooth lookup: the cells of `corners` at depth `d` blended as
    /// [`blend_corners`](crate::tree::blend_corners) blends them (the same operations in
    /// the same order, four lanes at once); `None` when no cell with weight is on the surface.
    #[inline]
    pub(super) fn blend(
        &mut self,
        t: &PackedOctex,
        corners: &Corners,
        d: usize,
        normal: Option<Vec3>,
    ) -> Option<Value> {
        let shift = LATTICE_BITS - d as u32;
        let mut base: Option<Vec4> = None;
        let mut acc = Vec4::ZERO;
        let mut total = 0.0f32;
        for (cell, &w) in corners.cells.iter().zip(&corners.weights) {
            let Some(q) = cell else { continue };
            if w <= 0.0 {
                continue;
            }
            let (v, on_surface) = self.value(t, d, [q[0] >> shift, q[1] >> shift, q[2] >> shift], normal);
            if !on_surface {
                continue;
            }
            let b = *base.get_or_insert(v);
            acc += Vec4::splat(w) * (v - b);
            total += w;
        }
        let b = base?;
        Some((b + acc / Vec4::splat(total)).to_array())
    }

    /// The value of the cell at depth `d` holding lattice point `q` (a smooth lookup's
    /// fallback where no cell with weight is on the surface: the box value there).
    #[inline]
    pub(super) fn own_cell(&mut self, t: &PackedOctex, d: usize, q: [u32; 3], normal: Option<Vec3>) -> Value {
        let shift = LATTICE_BITS - d as u32;
        self.value(t, d, [q[0] >> shift, q[1] >> shift, q[2] >> shift], normal).0.to_array()
    }
}

/// The cell reference of a path entry: a leaf, a parent at the cell's depth, or (`short`: the
/// path ended above the cell's depth at a parent) a parent missing the cell's child.
#[inline(always)]
fn of_entry(e: PathEntry, short: bool) -> CellRef {
    let kind = if !e.parent {
        Kind::Leaf
    } else if short {
        Kind::Missing
    } else {
        Kind::Parent
    };
    CellRef::new(e.node, e.rank, kind)
}

impl PackedOctex {
    /// The root's path entry.
    #[inline]
    pub(super) fn root_entry(&self) -> PathEntry {
        let (rank, parent) = self.is_parent.rank_get(0);
        PathEntry { node: 0, rank: rank as u32, parent }
    }

    /// The value of the node standing for a cell and whether the cell is on the surface (the
    /// editable tree's rule: a leaf's own sample, a parent's filtered one at the cell's
    /// depth, a missing child's stand-in).
    #[inline(always)]
    fn cell_ref_value(&self, r: CellRef, normal: Option<Vec3>, channel: usize) -> (Value, bool) {
        match r.kind {
            Kind::Leaf => {
                let (node, rank) = (r.node(), r.rank());
                let v = self.own_value(node as usize, Own::Leaf((node - rank) as usize), normal, channel);
                (v, self.own_faces(node as usize, normal))
            }
            Kind::Parent => {
                let pr = r.rank() as usize;
                (self.filtered_for(pr, normal, channel), self.filtered_faces(pr, normal))
            }
            Kind::Missing => {
                let pr = r.rank() as usize;
                // A missing child stands in with the parent's own sample; a parent without
                // one has all its potential children, so the octant is off the surface.
                if self.has_missing.get(pr) {
                    let v = self.own_value(r.node() as usize, Own::Missing(pr), normal, channel);
                    (v, self.own_faces(r.node() as usize, normal))
                } else {
                    (self.filtered_for(pr, normal, channel), false)
                }
            }
        }
    }
}
