//! The writer's sections built on every core, chunk by chunk of the nodes in breadth-first
//! order. Where a tree's live slots in slot order are that order (every bake, every loaded
//! file) the chunks are runs of slots, scanned a page of node records at a time, and one scan
//! checks the order while it counts what each chunk holds (nodes, sample holders, groups of
//! area shares); elsewhere (a painted tree) the order is listed first, a level at a time on
//! every core, each node's record gathered beside its slot (16 bytes a node while the file
//! is written), and the chunks are runs of the list. The sections are then built chunk by
//! chunk, each chunk writing its own part of each byte plane at the offsets the counts
//! before it give. The bytes are the one-at-a-time
//! walk's, bit for bit (tests in `super::tests`).

use rayon::prelude::*;

use super::{area_potential, is_holder, quantized_shares, share_mode, write_shares, ShareMode};
use crate::tree::{flag_bits as flag, prefetch, Node, NodeId, Octex, NONE, PAGE};

/// Slots in a chunk of the parallel scans: small enough that a 10 M-slot tree gives both
/// cores dozens of chunks to share, large enough that a chunk's own work dwarfs its setup.
pub(super) const CHUNK_SLOTS: usize = 1 << 18;

/// The nodes of a tree in breadth-first order, in chunks.
#[derive(Debug)]
pub(super) struct Chunked {
    /// The chunks, in order.
    pub chunks: Vec<SlotChunk>,
    /// The slots in breadth-first order where slot order is not it (`None` where it is).
    order: Option<Vec<u32>>,
    /// Where the order is listed, each listed slot's node record, gathered once as the
    /// order is listed: the section walks then read records in sequence, not one cache miss
    /// per node and walk (12 bytes a node while the file is written).
    records: Vec<Node>,
}

/// The nodes with extra samples, as (breadth-first index, slot), in breadth-first order.
pub(super) type Extras = Vec<(usize, u32)>;

/// A chunk of the nodes in breadth-first order and what it holds.
#[derive(Debug, Clone, Copy)]
pub(super) struct SlotChunk {
    /// The chunk's slots, `start..end` (of the list of [`Chunked::order`] where there is one).
    start: usize,
    end: usize,
    /// Live slots (nodes) in the chunk.
    pub live: usize,
    /// Nodes that hold a primary sample (SMPL's records).
    pub holders: usize,
    /// Split nodes with potential children (AREA's groups).
    pub groups: usize,
    /// The chunk's last holder's slot, [`NONE`] if it has none.
    last_holder: u32,
}

/// How many nodes ahead a walk of the listed order asks for what it reads: slots out of
/// breadth-first order are a cache miss each, and asking for the next ones early lets the
/// misses overlap. The listing asks for node records this far ahead as it gathers them
/// ([`gather_records`]); the section walks ([`for_each_node`]), which read the gathered
/// records in sequence, ask this far ahead for what a record points at (its areas, its
/// samples).
const AHEAD: usize = 8;

/// Calls `f(slot, node)` for every node of chunk `c` in breadth-first order: its live slots in
/// slot order, a page of node records at a time, or its run of the listed order with the
/// records gathered in it ([`Chunked::records`]). On the listed order `ahead(slot, node)` is
/// called [`AHEAD`] nodes before `f` reaches `slot`, to prefetch what `f` reads there beyond
/// the node record.
fn for_each_node(
    octex: &Octex,
    order: &Chunked,
    c: &SlotChunk,
    ahead: impl Fn(u32, &Node),
    mut f: impl FnMut(u32, Node),
) {
    if let Some(list) = &order.order {
        let run = &list[c.start..c.end];
        let records = &order.records[c.start..c.end];
        for (i, (&s, &nd)) in run.iter().zip(records).enumerate() {
            if let (Some(&near), Some(r)) = (run.get(i + AHEAD), records.get(i + AHEAD)) {
                ahead(near, r);
            }
            f(s, nd);
        }
        return;
    }
    for_each_live(octex, c.start, c.end, f)
}

/// Copies the node record of every slot of `slots` into `records`, in order, prefetching
/// each [`AHEAD`] slots before it is read.
fn gather_records(octex: &Octex, slots: &[u32], records: &mut [Node]) {
    for (i, (&s, r)) in slots.iter().zip(records.iter_mut()).enumerate() {
        if let Some(&next) = slots.get(i + AHEAD) {
            prefetch(&octex.nodes[next as usize]);
        }
        *r = octex.nodes[s as usize];
    }
}

/// Nothing to prefetch beyond the node record.
fn records_only(_: u32, _: &Node) {}

/// [`for_each_node`] for the area section's passes, prefetching [`prefetch_areas`].
fn for_each_area_node(octex: &Octex, order: &Chunked, c: &SlotChunk, f: impl FnMut(u32, Node)) {
    for_each_node(octex, order, c, |s, nd| prefetch_areas(octex, s, nd), f)
}

/// Prefetches the areas [`share_mode`] and [`quantized_shares`] read for node `s`: its own
/// and its block's.
fn prefetch_areas(octex: &Octex, s: u32, nd: &Node) {
    if area_potential(nd) != 0 {
        prefetch(&octex.areas[s as usize]);
        if nd.first_child != NONE {
            prefetch(&octex.areas[nd.first_child as usize]);
        }
    }
}

/// Calls `f(slot, node)` for every live slot of `start..end` in slot order, a page of node
/// records at a time.
fn for_each_live(octex: &Octex, start: usize, end: usize, mut f: impl FnMut(u32, Node)) {
    let mut s = start;
    while s < end {
        let page_end = ((s / PAGE + 1) * PAGE).min(end);
        let run = octex.nodes.run(s..page_end).expect("a run within one page");
        for (i, nd) in run.iter().enumerate() {
            if nd.flags & flag::FREE == 0 {
                f((s + i) as u32, *nd);
            }
        }
        s = page_end;
    }
}

/// What one chunk's scan found: its counts, the facts the order check joins across chunks,
/// and its nodes with extra samples (their index within the chunk's nodes, their slot).
struct ChunkScan {
    chunk: SlotChunk,
    /// Every live slot but the root passed the per-slot checks.
    ok: bool,
    /// Existing children of the chunk's live slots.
    children: usize,
    /// The parents of the chunk's first and last non-root live slots ([`NONE`] if none).
    first_parent: u32,
    last_parent: u32,
    extras: Vec<(usize, u32)>,
}

/// The chunks of `octex`'s slots with their counts, and the nodes with extra samples as
/// (breadth-first index, slot), when the live slots in slot order are the breadth-first
/// order; `None` when they are not (the order is then listed, [`listed`]). The check is the
/// one `live_slots_in_bfs_order` (the tests' one-core check) makes, split by chunk: the root
/// is slot 0 and live; every other live slot is an existing child of a live parent at a lower slot,
/// at an octant the parent's `exists` mask holds; the parents never go down along the scan
/// (within each chunk, and from each chunk's last to the next one's first); and the live
/// slots are as many as the children plus the root.
/// Chunks are of `chunk_slots` slots (at least 1), the last one shorter.
fn check_and_count(octex: &Octex, chunk_slots: usize) -> Option<(Vec<SlotChunk>, Extras)> {
    let chunk_slots = chunk_slots.max(1);
    let nodes = &octex.nodes;
    let len = nodes.len();
    if Octex::ROOT.0 != 0 || len == 0 || nodes[0].flags & flag::FREE != 0 {
        return None;
    }
    let scans: Vec<ChunkScan> = (0..len.div_ceil(chunk_slots))
        .into_par_iter()
        .map(|i| {
            let (start, end) = (i * chunk_slots, ((i + 1) * chunk_slots).min(len));
            let mut scan = ChunkScan {
                chunk: SlotChunk { start, end, live: 0, holders: 0, groups: 0, last_holder: NONE },
                ok: true,
                children: 0,
                first_parent: NONE,
                last_parent: NONE,
                extras: Vec::new(),
            };
            for_each_live(octex, start, end, |s, nd| {
                // Out of order: the counts will not be used (the order is listed instead).
                if !scan.ok {
                    return;
                }
                let c = &mut scan.chunk;
                if nd.flags & flag::EXTRAS != 0 {
                    scan.extras.push((c.live, s));
                }
                c.live += 1;
                if is_holder(nd.exists, nd.potential) {
                    c.holders += 1;
                    c.last_holder = s;
                }
                c.groups += (area_potential(&nd) != 0) as usize;
                scan.children += nd.exists.count_ones() as usize;
                if s == Octex::ROOT.0 {
                    return;
                }
                let p = nd.parent;
                if p == NONE || p >= s || (scan.last_parent != NONE && p < scan.last_parent) {
                    scan.ok = false;
                    return;
                }
                let parent = nodes[p as usize];
                let j = s.wrapping_sub(parent.first_child);
                if parent.flags & flag::FREE != 0 || parent.first_child == NONE || j >= parent.potential.count_ones() {
                    scan.ok = false;
                    return;
                }
                // The octant of the block's j-th slot: the j-th set bit of `potential`.
                let mut m = parent.potential;
                for _ in 0..j {
                    m &= m - 1;
                }
                if parent.exists & (m & m.wrapping_neg()) == 0 {
                    scan.ok = false;
                    return;
                }
                if scan.first_parent == NONE {
                    scan.first_parent = p;
                }
                scan.last_parent = p;
            });
            scan
        })
        .collect();
    let (mut live, mut children, mut last_parent) = (0usize, 0usize, NONE);
    let mut chunks = Vec::with_capacity(scans.len());
    let mut extras = Vec::new();
    for scan in scans {
        if !scan.ok || (scan.first_parent != NONE && last_parent != NONE && scan.first_parent < last_parent) {
            return None;
        }
        if scan.last_parent != NONE {
            last_parent = scan.last_parent;
        }
        extras.extend(scan.extras.iter().map(|&(k, s)| (live + k, s)));
        live += scan.chunk.live;
        children += scan.children;
        chunks.push(scan.chunk);
    }
    (live == children + 1).then_some((chunks, extras))
}

/// `octex`'s nodes in breadth-first order in chunks of `chunk_slots` (at least 1), and the
/// nodes with extra samples as (breadth-first index, slot): runs of slots where they are in
/// that order ([`check_and_count`]), else runs of the order listed ([`listed`]).
pub(super) fn chunked(octex: &Octex, chunk_slots: usize) -> (Chunked, Extras) {
    match check_and_count(octex, chunk_slots) {
        Some((chunks, extras)) => (Chunked { chunks, order: None, records: Vec::new() }, extras),
        None => listed(octex, chunk_slots),
    }
}

/// Whether `order` runs over slots (no list).
#[cfg(test)]
pub(super) fn is_slot_order(order: &Chunked) -> bool {
    order.order.is_none()
}

/// Nodes per task where the breadth-first order is listed.
const LIST_TASK: usize = 1 << 14;

/// The breadth-first order listed, a level at a time (each level's nodes are the existing
/// children of the level above's, in its order, each parent's in octant order): each task
/// gathers the node records of a run of the level (the one pass that reads records out of
/// slot order) and counts their children, then writes them at the offset the counts before
/// it give; then counted by chunk as [`check_and_count`] counts.
fn listed(octex: &Octex, chunk_slots: usize) -> (Chunked, Extras) {
    let chunk_slots = chunk_slots.max(1);
    let mut list: Vec<u32> = Vec::with_capacity(octex.live);
    let mut records: Vec<Node> = Vec::with_capacity(octex.live);
    list.push(Octex::ROOT.0);
    let mut level = 0..1;
    while !level.is_empty() {
        records.resize(list.len(), octex.nodes[0]);
        let counts: Vec<usize> = list[level.clone()]
            .par_chunks(LIST_TASK)
            .zip(records[level.clone()].par_chunks_mut(LIST_TASK))
            .map(|(part, recs)| {
                gather_records(octex, part, recs);
                recs.iter().map(|nd| nd.exists.count_ones() as usize).sum::<usize>()
            })
            .collect();
        let next = list.len();
        list.resize(next + counts.iter().sum::<usize>(), 0);
        let below = &mut list[next..];
        let parts: Vec<_> =
            records[level.clone()].chunks(LIST_TASK).zip(split_lens(below, counts.into_iter())).collect();
        parts.into_par_iter().for_each(|(part, out)| {
            let mut k = 0;
            part.iter().for_each(|nd| {
                let mut m = nd.exists;
                while m != 0 {
                    out[k] = nd.slot_of(m.trailing_zeros() as usize);
                    k += 1;
                    m &= m - 1;
                }
            });
        });
        level = next..list.len();
    }
    let scans: Vec<(SlotChunk, Vec<(usize, u32)>)> = list
        .par_chunks(chunk_slots)
        .zip(records.par_chunks(chunk_slots))
        .enumerate()
        .map(|(i, (part, recs))| {
            let start = i * chunk_slots;
            let mut c = SlotChunk {
                start,
                end: start + part.len(),
                live: part.len(),
                holders: 0,
                groups: 0,
                last_holder: NONE,
            };
            let mut extras = Vec::new();
            let mut k = 0;
            part.iter().zip(recs).for_each(|(&s, &nd)| {
                if nd.flags & flag::EXTRAS != 0 {
                    extras.push((start + k, s));
                }
                if is_holder(nd.exists, nd.potential) {
                    c.holders += 1;
                    c.last_holder = s;
                }
                c.groups += (area_potential(&nd) != 0) as usize;
                k += 1;
            });
            (c, extras)
        })
        .collect();
    let mut chunks = Vec::with_capacity(scans.len());
    let mut extras = Vec::new();
    for (c, e) in scans {
        chunks.push(c);
        extras.extend(e);
    }
    (Chunked { chunks, order: Some(list), records }, extras)
}

/// `buf` cut into consecutive pieces of the given lengths (which add up to at most its own).
fn split_lens<T>(mut buf: &mut [T], lens: impl Iterator<Item = usize>) -> Vec<&mut [T]> {
    let mut out = Vec::new();
    for n in lens {
        let (piece, rest) = std::mem::take(&mut buf).split_at_mut(n);
        out.push(piece);
        buf = rest;
    }
    out
}

/// TREE (see [`super::Encoded::tree_section`]) for `n` nodes, chunk by chunk.
pub(super) fn tree_section(octex: &Octex, order: &Chunked, n: usize) -> Vec<u8> {
    let chunks = &order.chunks;
    let mut tree = vec![0u8; 3 * n];
    let (pot_plane, rest) = tree.split_at_mut(n);
    let (ex_plane, fl_plane) = rest.split_at_mut(n);
    let lens = || chunks.iter().map(|c| c.live);
    let parts: Vec<_> = chunks
        .iter()
        .zip(split_lens(pot_plane, lens()))
        .zip(split_lens(ex_plane, lens()).into_iter().zip(split_lens(fl_plane, lens())))
        .map(|((c, pot), (ex, fl))| (c, pot, ex, fl))
        .collect();
    parts.into_par_iter().for_each(|(c, pot_out, ex_out, fl_out)| {
        let mut k = 0;
        for_each_node(octex, order, c, records_only, |_, nd| {
            let (pot, ex, fl) = super::tree_bytes(&nd);
            pot_out[k] = pot;
            ex_out[k] = ex;
            fl_out[k] = fl;
            k += 1;
        });
    });
    tree
}

/// AREA (see [`super::Encoded::area_section`]) for `groups` groups, chunk by chunk: a first parallel
/// pass picks each group's mode and counts each chunk's bytes, a second writes them.
pub(super) fn area_section(octex: &Octex, order: &Chunked, groups: usize) -> Vec<u8> {
    let chunks = &order.chunks;
    // Pass 1: each chunk's modes (bits from its first group) and its coarse and fine bytes.
    let modes: Vec<(Vec<u64>, usize, usize)> = chunks
        .par_iter()
        .map(|c| {
            let mut bits = vec![0u64; c.groups.div_ceil(64)];
            let (mut coarse, mut fine, mut g) = (0usize, 0usize, 0usize);
            for_each_area_node(octex, order, c, |s, nd| {
                let pot = area_potential(&nd);
                if pot == 0 {
                    return;
                }
                match share_mode(octex, s, &nd, pot) {
                    (ShareMode::Coarse, cnt) => {
                        bits[g / 64] |= 1 << (g % 64);
                        coarse += cnt - 1;
                    }
                    (ShareMode::Fine, cnt) => fine += cnt,
                }
                g += 1;
            });
            (bits, coarse, fine)
        })
        .collect();
    let modes_len = groups.div_ceil(8);
    let coarse_len: usize = modes.iter().map(|m| m.1).sum();
    let fine_len: usize = modes.iter().map(|m| m.2).sum();
    let mut out = vec![0u8; modes_len + coarse_len + 2 * fine_len];
    let (mode_bytes, rest) = out.split_at_mut(modes_len);
    let (coarse, rest) = rest.split_at_mut(coarse_len);
    let (lo, hi) = rest.split_at_mut(fine_len);
    // The modes at each chunk's first group.
    let mut g0 = 0usize;
    for (c, (bits, _, _)) in chunks.iter().zip(&modes) {
        for (w, &word) in bits.iter().enumerate() {
            let mut m = word;
            while m != 0 {
                let g = g0 + 64 * w + m.trailing_zeros() as usize;
                mode_bytes[g / 8] |= 1 << (g % 8);
                m &= m - 1;
            }
        }
        g0 += c.groups;
    }
    // Pass 2: each chunk writes its shares.
    let parts: Vec<_> = chunks
        .iter()
        .zip(&modes)
        .zip(split_lens(coarse, modes.iter().map(|m| m.1)))
        .zip(split_lens(lo, modes.iter().map(|m| m.2)).into_iter().zip(split_lens(hi, modes.iter().map(|m| m.2))))
        .map(|(((c, m), coarse), (lo, hi))| (c, &m.0, coarse, lo, hi))
        .collect();
    parts.into_par_iter().for_each(|(c, bits, coarse, lo, hi)| {
        let (mut at_coarse, mut at_fine, mut g) = (0usize, 0usize, 0usize);
        let mut q16 = [0u16; 8];
        for_each_area_node(octex, order, c, |s, nd| {
            let pot = area_potential(&nd);
            if pot == 0 {
                return;
            }
            let cnt = quantized_shares(octex, s, &nd, pot, &mut q16);
            let mode = if bits[g / 64] & (1 << (g % 64)) != 0 { ShareMode::Coarse } else { ShareMode::Fine };
            write_shares(&q16[..cnt], mode, coarse, &mut at_coarse, lo, hi, &mut at_fine);
            g += 1;
        });
    });
    out
}

/// SMPL (see [`super::Encoded::samples_section`]) for `holders` holders, chunk by chunk:
/// each chunk's deltas start from the last holder before it.
pub(super) fn samples_section(octex: &Octex, order: &Chunked, widths: &[usize], holders: usize) -> Vec<u8> {
    let chunks = &order.chunks;
    let h = holders;
    let rec: usize = widths.iter().sum();
    let mut smpl = vec![0u8; h * (rec + 1)];
    if h == 0 {
        return smpl;
    }
    // Each chunk's piece of every byte plane (channel by channel, byte by byte, then the
    // normal codes), in that order.
    let mut per_chunk: Vec<Vec<&mut [u8]>> = chunks.iter().map(|_| Vec::with_capacity(rec + 1)).collect();
    for plane in smpl.chunks_mut(h) {
        for (pieces, piece) in per_chunk.iter_mut().zip(split_lens(plane, chunks.iter().map(|c| c.holders))) {
            pieces.push(piece);
        }
    }
    // The holder before each chunk (NONE before the first).
    let mut before = Vec::with_capacity(chunks.len());
    let mut last = NONE;
    for c in chunks {
        before.push(last);
        if c.last_holder != NONE {
            last = c.last_holder;
        }
    }
    let normals = &octex.normals;
    let parts: Vec<_> = chunks.iter().zip(before).zip(per_chunk).collect();
    parts.into_par_iter().for_each(|((c, before), mut pieces)| {
        let mut prev = vec![[0u8; 16]; widths.len()];
        if before != NONE {
            for (ch, (&b, p)) in widths.iter().zip(prev.iter_mut()).enumerate() {
                octex.raw_primary(NodeId(before), ch, &mut p[..b]);
            }
        }
        let (planes, codes) = pieces.split_at_mut(rec);
        let codes = &mut codes[0];
        let mut cur = [0u8; 16];
        let mut k = 0;
        let ahead = |s: u32, nd: &Node| {
            if is_holder(nd.exists, nd.potential) {
                for ch in 0..widths.len() {
                    octex.prefetch_primary(NodeId(s), ch);
                }
                prefetch(&normals[s as usize]);
            }
        };
        for_each_node(octex, order, c, ahead, |s, nd| {
            if !is_holder(nd.exists, nd.potential) {
                return;
            }
            let mut plane = 0;
            for (ch, (&b, p)) in widths.iter().zip(prev.iter_mut()).enumerate() {
                let v = &mut cur[..b];
                octex.raw_primary(NodeId(s), ch, v);
                for j in 0..b {
                    planes[plane + j][k] = v[j].wrapping_sub(p[j]);
                }
                p[..b].copy_from_slice(v);
                plane += b;
            }
            codes[k] = normals[s as usize];
            k += 1;
        });
    });
    smpl
}

/// The first holder, in breadth-first order, whose sample of `channel` is not a finite
/// number (float channels; see `super::encode`).
pub(super) fn first_non_finite(octex: &Octex, order: &Chunked, channel: usize, bytes: usize) -> Option<u32> {
    let ty = octex.channels[channel].desc.ty;
    order.chunks.par_iter().find_map_first(|c| {
        let mut v = [0u8; 16];
        let mut bad = None;
        let ahead = |s: u32, nd: &Node| {
            if is_holder(nd.exists, nd.potential) {
                octex.prefetch_primary(NodeId(s), channel);
            }
        };
        for_each_node(octex, order, c, ahead, |s, nd| {
            if bad.is_none() && is_holder(nd.exists, nd.potential) {
                octex.raw_primary(NodeId(s), channel, &mut v[..bytes]);
                if !ty.stored_is_finite(&v[..bytes]) {
                    bad = Some(s);
                }
            }
        });
        bad
    })
}
