//! Batched box-filtered lookups with memory-level parallelism (issue 16).
//!
//! One lookup below the top-level grid is a chain of dependent loads: a parent's record
//! gives its child's node number, the parent bits give that node's rank, the rank gives
//! the child's record, and so on for five or six levels, each load a likely cache miss on
//! scattered points. A 2D texture's lookups are independent, so the CPU overlaps their
//! misses; one descent cannot. Here [`LANES`] descents run side by side: each round moves
//! every lane one half-level on (the record read, then the rank read), and prefetches what
//! its next half-level reads, so the misses of the lanes overlap.
//!
//! Each lane is an [`Accessor`](super::Accessor) of its own, over its own contiguous run of
//! the batch's points (lane `k` takes points `k n / L ..`), with the accessor's path cache
//! and its cached last answer: points in scan order stay coherent within each lane. The
//! steps mirror [`Accessor::filtered`](super::Accessor::filtered) one for one, so every value
//! is the one a lone [`PackedOctex::filtered`] gives, bit for bit (tests hold them equal).
//! The smooth filter reads eight cells per level through the accessor's cell cache
//! (packed/smooth.rs) and stays on the one-at-a-time path.

use glam::Vec3;

use super::{lerp, ChildMasks, Own, PackedOctex, PathEntry, RankBits};
use crate::tree::prefetch;
use crate::tree::{lattice_octant, Value, LATTICE_BITS};

/// Lookups in flight per batch: more lanes overlap more misses (a core tracks a dozen or so
/// outstanding L1 misses), but each lane's state (its cached path, 0.3 KiB) must stay in
/// L1 beside the others. On the random-texel square 8 to 48 lanes measured alike (shuffled
/// point lookups 56-66 ns against 120-180 ns one at a time, prefetch off 85 ns); 16 keeps the
/// state small. A lane that descended at once when its cached path was deep (coherent
/// points) measured slower on scan-order points (59-78 ns against 49-57), so every lookup
/// takes its turns.
pub(crate) const LANES: usize = 16;

/// Where a lane's current lookup stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stage {
    /// No points left in the lane's run.
    Idle,
    /// At `path[depth]`, whose record (or sample) was prefetched: read it.
    Entry,
    /// The child node `node` below `path[depth]` is known; its parent bits were prefetched:
    /// read its rank.
    Rank,
}

/// One lane: an accessor's state, its run of points and where its current lookup stands.
#[derive(Debug, Clone)]
struct Lane {
    path: [PathEntry; LATTICE_BITS as usize + 1],
    len: usize,
    gap: usize,
    last: [u32; 3],
    width: f32,
    level: (u32, f32),
    cached: Option<(usize, usize, Value)>,
    /// The next point of the run and the run's end.
    next: usize,
    end: usize,
    /// The current lookup: its point's index, lattice point and normal, its depth, the value
    /// at the footprint's level once read, and whether a parent read had side records.
    cur: usize,
    q: [u32; 3],
    normal: Option<Vec3>,
    depth: usize,
    v0: Option<Value>,
    sided: bool,
    /// The child node found by the last record read ([`Stage::Rank`]).
    node: u32,
    stage: Stage,
}

/// What the lanes read, found once per batch.
struct Reader<'a> {
    parents: &'a ChildMasks,
    is_parent: &'a RankBits,
    /// The channel's leaf and filtered samples, and bytes per sample.
    leaves: &'a [u8],
    filtered: &'a [u8],
    bytes: usize,
}

impl PackedOctex {
    /// Box-filtered lookups of points `0..n` of a batch (`input(j)` gives point `j`'s
    /// position, normal and footprint) in `channel`, writing `components` floats per point
    /// to `out`; the values of [`PackedOctex::filtered`], bit for bit.
    pub(crate) fn batch_filtered<F>(&self, channel: usize, components: usize, n: usize, input: F, out: &mut [f32])
    where
        F: Fn(usize) -> (Vec3, Option<Vec3>, f32),
    {
        let lanes = LANES.min(n);
        if lanes == 0 {
            return;
        }
        let (rank, parent) = self.is_parent.rank_get(0);
        let mut path = [PathEntry::default(); LATTICE_BITS as usize + 1];
        path[0] = PathEntry { node: 0, rank: rank as u32, parent };
        let mut ls: [Lane; LANES] = std::array::from_fn(|k| Lane {
            path,
            len: 1,
            gap: 1,
            last: [0; 3],
            width: f32::NAN,
            level: (0, 0.0),
            cached: None,
            next: k * n / lanes,
            end: if k < lanes { (k + 1) * n / lanes } else { 0 },
            cur: 0,
            q: [0; 3],
            normal: None,
            depth: 0,
            v0: None,
            sided: false,
            node: 0,
            stage: Stage::Idle,
        });
        let ls = &mut ls[..lanes];
        let ch = &self.channels[channel];
        let rd = Reader {
            parents: &self.parents,
            is_parent: &self.is_parent,
            leaves: &ch.leaves,
            filtered: &ch.filtered,
            bytes: ch.desc.ty.bytes(),
        };
        let rd = &rd;
        let mut active = 0;
        for l in ls.iter_mut() {
            active += usize::from(self.lane_start(rd, l, channel, components, &input, out));
        }
        while active > 0 {
            for l in ls.iter_mut() {
                let done = match l.stage {
                    Stage::Idle => continue,
                    Stage::Entry => self.lane_entry(rd, l, channel, components, out),
                    Stage::Rank => {
                        self.lane_rank(rd, l);
                        false
                    }
                };
                if done && !self.lane_start(rd, l, channel, components, &input, out) {
                    active -= 1;
                }
            }
        }
    }

    /// Starts the lane's next lookup that needs a descent, answering those that do not
    /// (outside the root cube, the cached answer) on the way. False when the run is done.
    /// Mirrors the start of [`Accessor::filtered`](super::Accessor::filtered).
    #[inline(always)]
    fn lane_start<F>(
        &self,
        rd: &Reader,
        l: &mut Lane,
        channel: usize,
        components: usize,
        input: &F,
        out: &mut [f32],
    ) -> bool
    where
        F: Fn(usize) -> (Vec3, Option<Vec3>, f32),
    {
        while l.next < l.end {
            let j = l.next;
            l.next += 1;
            let (p, normal, width) = input(j);
            if width != l.width {
                l.width = width;
                l.level = self.level_of(width);
                l.cached = None;
            }
            let d0 = l.level.0;
            let Some(q) = self.root.lattice(p) else {
                emit(out, j, components, self.entry_value(l.path[0], normal, channel));
                continue;
            };
            let diff = (q[0] ^ l.last[0]) | (q[1] ^ l.last[1]) | (q[2] ^ l.last[2]);
            let shared = if diff == 0 { LATTICE_BITS } else { diff.leading_zeros() - (32 - LATTICE_BITS) } as usize;
            l.last = q;
            if let Some((end, ch, v)) = l.cached {
                if shared >= end && ch == channel {
                    emit(out, j, components, v);
                    continue;
                }
            }
            let mut depth = shared.min(l.len - 1).min(d0 as usize);
            if let Some(g) = &self.grid {
                if depth < g.depth as usize && d0 >= g.depth {
                    let (e, d) = g.entry(q);
                    l.path[d] = e;
                    depth = d;
                    l.gap = d;
                } else if depth < l.gap {
                    depth = 0;
                    l.gap = 1;
                }
            }
            l.cur = j;
            l.q = q;
            l.normal = normal;
            l.depth = depth;
            l.v0 = None;
            l.sided = false;
            l.stage = Stage::Entry;
            prefetch_entry(rd, l.path[depth], depth, d0);
            return true;
        }
        l.stage = Stage::Idle;
        false
    }

    /// One level of [`Accessor::filtered`](super::Accessor::filtered)'s descent up to the
    /// read of the child's node number: true when the lookup is answered (written to `out`).
    #[inline(always)]
    fn lane_entry(&self, rd: &Reader, l: &mut Lane, channel: usize, components: usize, out: &mut [f32]) -> bool {
        let (d0, frac) = l.level;
        let depth = l.depth;
        let e = l.path[depth];
        if depth as u32 == d0 {
            l.v0 = Some(self.entry_value(e, l.normal, channel));
            l.sided = self.sided(e);
        }
        if !e.parent || depth as u32 > d0 {
            l.len = depth + 1;
            let v1 = self.entry_value(e, l.normal, channel);
            let v = lerp(l.v0.unwrap_or(v1), v1, frac);
            self.lane_remember(l, depth, e.node, channel, v, l.sided || self.sided(e));
            emit(out, l.cur, components, v);
            return true;
        }
        let o = lattice_octant(l.q, depth as u32);
        let (base, mask) = rd.parents.get(e.rank as usize);
        if mask & (1 << o) == 0 {
            l.len = depth + 1;
            let v1 = self.own_value(e.node as usize, Own::Missing(e.rank as usize), l.normal, channel);
            let v = lerp(l.v0.unwrap_or(v1), v1, frac);
            // As the accessor: the answer depends on the missing child's cell too.
            self.lane_remember(l, depth + 1, e.node, channel, v, l.sided || self.sided(e));
            emit(out, l.cur, components, v);
            return true;
        }
        l.node = base + (mask & ((1u8 << o) - 1)).count_ones();
        if let Some(b) = rd.is_parent.block_of(l.node as usize) {
            prefetch(b);
        }
        l.stage = Stage::Rank;
        false
    }

    /// The rest of the level: the child's rank, and the prefetch of what the next level
    /// reads.
    #[inline(always)]
    fn lane_rank(&self, rd: &Reader, l: &mut Lane) {
        let node = l.node;
        let (rank, parent) = self.is_parent.rank_get(node as usize);
        let child = PathEntry { node, rank: rank as u32, parent };
        l.depth += 1;
        l.path[l.depth] = child;
        prefetch_entry(rd, child, l.depth, l.level.0);
        l.stage = Stage::Entry;
    }

    /// [`Accessor::remember`](super::Accessor) for a lane.
    #[inline(always)]
    fn lane_remember(&self, l: &mut Lane, end: usize, node: u32, channel: usize, v: Value, sided: bool) {
        let tagged = sided || (!self.has_tagged.is_empty() && self.has_tagged.get(node as usize));
        l.cached = if tagged { None } else { Some((end, channel, v)) };
    }
}

/// Prefetches what a lookup reads first at path entry `e` at `depth`: a parent's record
/// above the footprint's level `d0`, its filtered sample at and below it (the two levels
/// blended), a leaf's sample.
#[inline(always)]
fn prefetch_entry(rd: &Reader, e: PathEntry, depth: usize, d0: u32) {
    if e.parent {
        // Below the footprint's level a parent's record is not read, only its filtered
        // sample (the finer of the two levels blended).
        if (depth as u32) <= d0 {
            if let Some(r) = rd.parents.line_of(e.rank as usize) {
                prefetch(r);
            }
        }
        if depth as u32 >= d0 {
            if let Some(s) = rd.filtered.get(e.rank as usize * rd.bytes) {
                prefetch(s);
            }
        }
    } else if let Some(s) = rd.leaves.get((e.node - e.rank) as usize * rd.bytes) {
        prefetch(s);
    }
}

#[inline(always)]
fn emit(out: &mut [f32], j: usize, components: usize, v: Value) {
    out[j * components..j * components + components].copy_from_slice(&v[..components]);
}
