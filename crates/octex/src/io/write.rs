//! Writing `.otx` bytes.

use super::{tag, MAGIC, VERSION, ZSTD_LEVEL};
use crate::error::{Error, Result};
#[cfg(test)]
use crate::tree::NONE;
use crate::tree::{flag_bits as flag, ChannelDesc, ChannelType, Node, NodeId, Octex, MAX_DEPTH, MAX_SAMPLES_PER_NODE};

mod slots;
use slots::Chunked;

/// Section codec byte: 0 stored, 1 zstd.
const ZSTD: u8 = 1;

/// Serializes `octex` (its filtered samples are recomputed by readers, not stored).
///
/// Everything the reader checks is checked first, so no tree is written that
/// [`super::from_bytes`] would refuse.
///
/// # Errors
/// [`Error::InvalidParameter`] naming what the reader would refuse: a root cube or area
/// that is not a finite number, a threshold or limit out of range, a channel name of the
/// wrong length, a non-finite default or sample, too many channels or extra samples.
pub fn to_bytes(octex: &Octex) -> Result<Vec<u8>> {
    let file = encode(octex)?;
    let mut out = Vec::new();
    file.write_to(&mut out).expect("writing to a vector");
    Ok(out)
}

/// [`to_bytes`] with the nodes in chunks of `chunk_slots` (the tests put chunk ends
/// everywhere; the bytes must not change).
#[cfg(test)]
pub(crate) fn to_bytes_in_chunks(octex: &Octex, chunk_slots: usize) -> Result<Vec<u8>> {
    let file = encode_in_chunks(octex, chunk_slots)?;
    let mut out = Vec::new();
    file.write_to(&mut out).expect("writing to a vector");
    Ok(out)
}

/// Whether `octex`'s sections would be built by scans of its slots (no listed order).
#[cfg(test)]
pub(crate) fn saves_by_slots(octex: &Octex) -> bool {
    slots::is_slot_order(&slots::chunked(octex, slots::CHUNK_SLOTS).0)
}

/// [`to_bytes`] by the walks down to each level, on one core (the tests' oracle for the
/// chunked writer).
#[cfg(test)]
pub(crate) fn to_bytes_walked(octex: &Octex) -> Result<Vec<u8>> {
    let mut file = encode(octex)?;
    file.walk = true;
    let mut out = Vec::new();
    file.write_to(&mut out).expect("writing to a vector");
    Ok(out)
}

/// A tree checked for saving, with its small sections built: [`Encoded::write_to`] builds
/// the large ones (TREE, then SMPL, then AREA; written in the file's order) in turn, each
/// compressed while the next is built, so that the writer's buffers beside the tree are at
/// most three sections, one or two of them compressed (a bake of a 4096^2 atlas held 85 MB of buffers beside its tree
/// when the breadth-first order and every compressed section were held to the end).
pub(crate) struct Encoded<'a> {
    octex: &'a Octex,
    channels: Vec<ChannelDesc>,
    /// Nodes reachable from the root (the breadth-first order's length).
    n: usize,
    /// Nodes that hold a primary sample in SMPL.
    holders: usize,
    /// Split nodes with potential children: AREA's groups of shares.
    groups: usize,
    /// The nodes in breadth-first order, in chunks with what each holds: each section is
    /// built chunk by chunk on every core ([`slots`]). Where the live slots, in slot order,
    /// are that order (a bake allocates each level's blocks in that order, and the reader
    /// lays a file's nodes out so) the chunks are runs of slots, scanned a page of node
    /// records at a time; elsewhere (a painted tree) the order is listed.
    order: Chunked,
    /// Build the sections by walks down to each level instead, on one core (the tests'
    /// oracle, the writer before the chunks).
    #[cfg(test)]
    walk: bool,
    meta: Vec<u8>,
    chan: Vec<u8>,
    tags: Vec<u8>,
}

/// Calls `f(k, slot, node)` for every node reachable from the root in breadth-first order
/// (`k` its index in it), the order of every per-node section, without holding the order:
/// a level's nodes in breadth-first order are its nodes in depth-first order (each sorted by
/// its path from the root), so each level is a depth-first walk down to it (a u32 per node
/// held for the whole order was 33 MB of a 4096^2 atlas's bake).
///
/// # Complexity
/// Each level's walk visits the nodes above it that have children: a tree whose levels
/// grow (every refined surface) costs about 1.4 visits per node; at most one visit per node
/// and level below it.
///
/// The writer before the chunks walked so; the tests' oracle now.
#[cfg(test)]
fn for_each_bfs(octex: &Octex, mut f: impl FnMut(usize, u32, Node)) {
    let nodes = &octex.nodes;
    let root = nodes[Octex::ROOT.0 as usize];
    f(0, Octex::ROOT.0, root);
    let mut k = 1usize;
    // (node record, its existing children not walked yet) from the root down.
    let mut stack: Vec<(Node, u8)> = Vec::with_capacity(MAX_DEPTH as usize + 1);
    let mut deeper = root.exists != 0;
    let mut depth = 1usize;
    while deeper {
        deeper = false;
        stack.clear();
        stack.push((root, root.exists));
        while let Some(top) = stack.last_mut() {
            let (parent, m) = *top;
            if m == 0 {
                stack.pop();
                continue;
            }
            top.1 = m & (m - 1);
            let c = parent.slot_of(m.trailing_zeros() as usize);
            let nd = nodes[c as usize];
            if stack.len() == depth {
                f(k, c, nd);
                k += 1;
                deeper |= nd.exists != 0;
            } else if nd.exists != 0 {
                stack.push((nd, nd.exists));
            }
        }
        depth += 1;
    }
}

/// Calls `f(k, slot, node)` for every node reachable from the root in breadth-first order,
/// as [`for_each_bfs`] does, by a scan of the slots where `slot_order` (see
/// [`Encoded::chunks`]): the one-core scan the chunked one stands in for (the tests' oracle).
#[cfg(test)]
fn for_each_in_order(octex: &Octex, slot_order: bool, mut f: impl FnMut(usize, u32, Node)) {
    if !slot_order {
        return for_each_bfs(octex, f);
    }
    let mut k = 0;
    for (s, nd) in octex.nodes.iter().enumerate() {
        if nd.flags & flag::FREE == 0 {
            f(k, s as u32, *nd);
            k += 1;
        }
    }
}

/// True when the live slots of `octex`, in slot order, are its nodes in breadth-first order
/// (see [`Encoded::chunks`]), checked in one scan on one core (the tests' oracle for
/// [`slots::check_and_count`]): the root is slot 0; every other live
/// slot is an existing child of a live parent at a lower slot (in the parent's block, at an
/// octant its `exists` mask holds), the parents' slots never go down along the scan, and
/// the live slots are as many as the parents' children plus the root. The breadth-first
/// order is the nodes sorted by (parent's place in it, octant); a block's slots follow its
/// octants, so such a scan is sorted so, and each parent comes before its children.
#[cfg(test)]
fn live_slots_in_bfs_order(octex: &Octex) -> bool {
    let nodes = &octex.nodes;
    let (mut live, mut children, mut last_parent) = (0usize, 0usize, 0u32);
    for (s, nd) in nodes.iter().enumerate() {
        if nd.flags & flag::FREE != 0 {
            continue;
        }
        let s = s as u32;
        if live == 0 {
            if s != Octex::ROOT.0 {
                return false;
            }
        } else {
            let p = nd.parent;
            if p == NONE || p >= s || p < last_parent {
                return false;
            }
            let parent = nodes[p as usize];
            let j = s.wrapping_sub(parent.first_child);
            if parent.flags & flag::FREE != 0 || parent.first_child == NONE || j >= parent.potential.count_ones() {
                return false;
            }
            // The octant of the block's j-th slot: the j-th set bit of `potential`.
            let mut m = parent.potential;
            for _ in 0..j {
                m &= m - 1;
            }
            if parent.exists & (m & m.wrapping_neg()) == 0 {
                return false;
            }
            last_parent = p;
        }
        live += 1;
        children += nd.exists.count_ones() as usize;
    }
    live == children + 1
}

impl Encoded<'_> {
    /// Whether the sections are built by scans of the slots (see [`Encoded::order`]).
    #[cfg(test)]
    fn slot_order(&self) -> bool {
        slots::is_slot_order(&self.order)
    }

    /// Builds each section in turn, compresses it and writes it to `w` (see [`Encoded`]).
    pub(crate) fn write_to(&self, w: &mut impl std::io::Write) -> std::io::Result<()> {
        let mut header = Vec::with_capacity(24);
        header.extend_from_slice(&MAGIC);
        header.extend_from_slice(&VERSION.to_le_bytes());
        header.extend_from_slice(&0u32.to_le_bytes()); // flags
        header.extend_from_slice(&SECTIONS.to_le_bytes());
        let crc = crc32fast::hash(&header);
        header.extend_from_slice(&crc.to_le_bytes());
        w.write_all(&header)?;
        write_section(w, tag::META, &self.meta)?;
        write_section(w, tag::CHAN, &self.chan)?;
        // Each large section compresses on one core while the next is built on the other
        // (as before the writer streamed): at most two raw sections and one compressed, or
        // one raw and two compressed, are held at once, each freed once written. SMPL is
        // built before AREA and held, compressed, until AREA is written: the compression
        // that runs alone at the end is AREA's, which takes about half the time of SMPL's
        // (a 5 M-node painted tree: 27-50 against 60-75 ms), and the bake's peak is lower
        // (the spider's 4096^2 GLB: 306.4-306.6 -> 292.7-294.3 MB).
        let tree = self.tree_section();
        let (tree_stored, smpl) = rayon::join(|| compress(&tree), || self.samples_section());
        write_stored(w, tag::TREE, tree.len(), &tree_stored)?;
        drop((tree, tree_stored));
        let (smpl_stored, area) = rayon::join(|| compress(&smpl), || self.area_section());
        let smpl_len = smpl.len();
        drop(smpl);
        write_section(w, tag::AREA, &area)?;
        drop(area);
        write_stored(w, tag::SMPL, smpl_len, &smpl_stored)?;
        drop(smpl_stored);
        write_section(w, tag::TAGS, &self.tags)
    }

    /// TREE: three byte planes in breadth-first order: potential, exists XOR potential,
    /// flags with the split bit XOR (potential != 0) (a node with potential children is
    /// always split).
    fn tree_section(&self) -> Vec<u8> {
        #[cfg(test)]
        if self.walk {
            return self.walked_tree_section();
        }
        slots::tree_section(self.octex, &self.order, self.n)
    }

    /// [`Encoded::tree_section`] by a walk (the tests' oracle).
    #[cfg(test)]
    fn walked_tree_section(&self) -> Vec<u8> {
        let n = self.n;
        let mut tree = vec![0u8; 3 * n];
        let (pot_plane, rest) = tree.split_at_mut(n);
        let (ex_plane, fl_plane) = rest.split_at_mut(n);
        for_each_bfs(self.octex, |k, _, nd| {
            (pot_plane[k], ex_plane[k], fl_plane[k]) = tree_bytes(&nd);
        });
        tree
    }

    /// AREA (version 3): per split node with potential children, each potential child's
    /// share of the node's area (u16, x 65535), the last one coded against what the others
    /// leave; or, where that loses nothing, 8-bit shares with the last one implied: a single
    /// potential child (its weight never matters: it is the only one), or shares that are
    /// exact multiples of 257 (what 8-bit shares read back as, so that reading and writing
    /// again gives the same bytes). See FORMAT.md.
    fn area_section(&self) -> Vec<u8> {
        #[cfg(test)]
        if self.walk {
            return walked_area_section(self.octex, self.groups);
        }
        slots::area_section(self.octex, &self.order, self.groups)
    }

    /// SMPL: the primary sample of every holder (leaves, and parents with missing
    /// children, in breadth-first order), channel by channel, each channel delta-coded and
    /// split into byte planes, then the holders' normal codes. The samples were checked
    /// finite by [`encode`].
    fn samples_section(&self) -> Vec<u8> {
        let widths: Vec<usize> = self.channels.iter().map(|c| c.ty.bytes()).collect();
        #[cfg(test)]
        if self.walk {
            return self.walked_samples_section(&widths);
        }
        slots::samples_section(self.octex, &self.order, &widths, self.holders)
    }

    /// [`Encoded::samples_section`] by a walk (the tests' oracle).
    #[cfg(test)]
    fn walked_samples_section(&self, widths: &[usize]) -> Vec<u8> {
        let (octex, h) = (self.octex, self.holders);
        let rec: usize = widths.iter().sum();
        let mut smpl = vec![0u8; h * (rec + 1)];
        // Each byte as its difference from the same byte of the previous sample, written
        // straight into byte planes (byte j of every sample together, channel by channel):
        // breadth-first order is Morton order within a level, so neighbours are usually
        // similar (PNG's "sub" filter, across the tree), and the high bytes of floats and the
        // low bits of colours have different statistics. Then the holders' normal codes.
        // Every channel and the codes are written in one walk (one a channel cost a walk of
        // the tree each), each holder's samples read from the tree (a gathered copy of a
        // channel cost 3 bytes a holder more).
        let mut planes: Vec<&mut [u8]> = Vec::with_capacity(widths.len());
        let mut rest = &mut smpl[..];
        for &b in widths {
            let (mine, after) = rest.split_at_mut(h * b);
            planes.push(mine);
            rest = after;
        }
        let codes = rest;
        let normals = &octex.normals;
        let mut prev = vec![[0u8; 16]; widths.len()];
        let mut cur = [0u8; 16];
        let mut k = 0;
        for_each_bfs(octex, |_, s, nd| {
            if !is_holder(nd.exists, nd.potential) {
                return;
            }
            for (c, (&b, out)) in widths.iter().zip(planes.iter_mut()).enumerate() {
                let v = &mut cur[..b];
                octex.raw_primary(NodeId(s), c, v);
                let p = &mut prev[c];
                for j in 0..b {
                    out[j * h + k] = v[j].wrapping_sub(p[j]);
                }
                p[..b].copy_from_slice(v);
            }
            codes[k] = normals[s as usize];
            k += 1;
        });
        smpl
    }
}

/// Sections in a file this writer saves.
const SECTIONS: u32 = 6;

/// Compresses `raw` and writes it to `w` as section `tag`: its 32-byte header, then the
/// compressed bytes.
fn write_section(w: &mut impl std::io::Write, tag: [u8; 4], raw: &[u8]) -> std::io::Result<()> {
    write_stored(w, tag, raw.len(), &compress(raw))
}

/// Writes section `tag`, `raw_len` bytes raw, compressed to `stored`: its 32-byte header,
/// then the compressed bytes.
fn write_stored(w: &mut impl std::io::Write, tag: [u8; 4], raw_len: usize, stored: &[u8]) -> std::io::Result<()> {
    let mut h = [0u8; 32];
    h[..4].copy_from_slice(&tag);
    h[4] = ZSTD;
    h[8..16].copy_from_slice(&(raw_len as u64).to_le_bytes());
    h[16..24].copy_from_slice(&(stored.len() as u64).to_le_bytes());
    h[24..28].copy_from_slice(&crc32fast::hash(stored).to_le_bytes());
    let hc = crc32fast::hash(&h[..28]);
    h[28..].copy_from_slice(&hc.to_le_bytes());
    w.write_all(&h)?;
    w.write_all(stored)
}

/// Checks `octex` for saving and builds its small sections (see [`to_bytes`]): everything
/// that could refuse the tree is checked here, so that [`Encoded::write_to`] fails only
/// when writing does.
pub(crate) fn encode(octex: &Octex) -> Result<Encoded<'_>> {
    encode_in_chunks(octex, slots::CHUNK_SLOTS)
}

/// [`encode`], with the nodes cut into chunks of `chunk_slots` (the tests' small chunks put
/// chunk ends everywhere).
fn encode_in_chunks(octex: &Octex, chunk_slots: usize) -> Result<Encoded<'_>> {
    // The nodes, the sample holders, the groups of area shares and the nodes with extras
    // (with their breadth-first index), counted by chunk.
    let (order, with_extras) = slots::chunked(octex, chunk_slots);
    let (mut n, mut holders, mut groups) = (0usize, 0usize, 0usize);
    for c in &order.chunks {
        (n, holders, groups) = (n + c.live, holders + c.holders, groups + c.groups);
    }
    let root = octex.root_cube();
    let limits = octex.limits();
    let bad = |r: String| Err(Error::InvalidParameter(format!("the octex cannot be saved: {r}")));
    if !(root.origin.is_finite() && root.size.is_finite() && root.size > 0.0) {
        return bad(format!("its root cube ({}, size {}) is not finite", root.origin, root.size));
    }
    if !octex.node_area(Octex::ROOT).is_finite() {
        return bad("the model's surface area is not a finite number in single precision".into());
    }
    let threshold = octex.normal_threshold_deg();
    if !(0.0..=180.0).contains(&threshold) {
        return bad(format!("normal threshold {threshold} is outside 0..=180 degrees"));
    }
    if limits.max_depth > MAX_DEPTH {
        return bad(format!("max depth {} is over {MAX_DEPTH}", limits.max_depth));
    }
    if n > u32::MAX as usize {
        return bad(format!("{n} nodes is more than the format indexes"));
    }

    let mut meta = Vec::with_capacity(64);
    for v in [root.origin.x, root.origin.y, root.origin.z, root.size] {
        meta.extend_from_slice(&v.to_le_bytes());
    }
    meta.extend_from_slice(&octex.mesh_fingerprint().to_le_bytes());
    meta.extend_from_slice(&octex.normal_threshold_deg().to_le_bytes());
    meta.extend_from_slice(&(n as u64).to_le_bytes());
    meta.push(limits.max_depth);
    meta.push(limits.frozen as u8);
    meta.extend_from_slice(&(limits.max_nodes as u64).to_le_bytes());
    meta.extend_from_slice(&octex.node_area(Octex::ROOT).to_le_bytes());

    let mut chan = Vec::new();
    let channels = octex.channels();
    if channels.is_empty() || channels.len() > u16::MAX as usize {
        return bad(format!("{} channels (1 to {} can be saved)", channels.len(), u16::MAX));
    }
    for c in &channels {
        if c.name.is_empty() || c.name.len() > 255 {
            return bad(format!("channel name {:?} must be 1 to 255 bytes", c.name));
        }
        if !c.default.iter().all(|v| v.is_finite()) {
            return bad(format!("channel {}: its default {:?} is not finite", c.name, c.default));
        }
    }
    chan.extend_from_slice(&(channels.len() as u16).to_le_bytes());
    for c in &channels {
        chan.push(c.name.len() as u8);
        chan.extend_from_slice(c.name.as_bytes());
        chan.push(c.ty.code());
        for v in c.default {
            chan.extend_from_slice(&v.to_le_bytes());
        }
    }

    // SMPL's samples, checked before anything is written: channel by channel, the first
    // holder in breadth-first order that holds a sample that is not a finite number.
    for (c, ch) in channels.iter().enumerate() {
        if matches!(ch.ty, ChannelType::Rgb8 | ChannelType::Rgba8) {
            continue; // every byte pattern is a finite number
        }
        if let Some(s) = slots::first_non_finite(octex, &order, c, ch.ty.bytes()) {
            return bad(format!("channel {}: node {} holds a sample that is not a finite number", ch.name, s));
        }
    }

    // TAGS: extra normal-tagged samples.
    let mut tags = Vec::new();
    let mut tagged = 0u32;
    for &(idx, n) in &with_extras {
        let n = NodeId(n);
        let extras = octex.raw_extras(n);
        if extras.is_empty() {
            continue;
        }
        if extras.len() >= MAX_SAMPLES_PER_NODE {
            return bad(format!("node {}: {} extra samples (at most {})", n.0, extras.len(), MAX_SAMPLES_PER_NODE - 1));
        }
        for (_, rec) in &extras {
            let mut at = 0;
            for ch in &channels {
                let b = ch.ty.bytes();
                if !ch.ty.stored_is_finite(&rec[at..at + b]) {
                    return bad(format!(
                        "channel {}: node {} holds a sample that is not a finite number",
                        ch.name, n.0
                    ));
                }
                at += b;
            }
        }
        tagged += 1;
        tags.extend_from_slice(&(idx as u32).to_le_bytes());
        tags.push(extras.len() as u8);
        for (code, rec) in extras {
            tags.push(code);
            tags.extend_from_slice(rec);
        }
    }
    let mut tags_full = Vec::with_capacity(4 + tags.len());
    tags_full.extend_from_slice(&tagged.to_le_bytes());
    tags_full.extend_from_slice(&tags);
    drop(tags);
    Ok(Encoded {
        octex,
        channels,
        n,
        holders,
        groups,
        order,
        #[cfg(test)]
        walk: false,
        meta,
        chan,
        tags: tags_full,
    })
}

/// The potential children of a split node (TREE's potential plane), 0 for others: AREA has a
/// group of shares for each node where this is not 0.
#[inline]
fn area_potential(nd: &Node) -> u8 {
    if nd.flags & flag::SPLIT != 0 {
        nd.potential
    } else {
        0
    }
}

/// Whether a node holds a primary sample in SMPL: a leaf, or a parent with missing children.
#[inline]
fn is_holder(exists: u8, potential: u8) -> bool {
    exists == 0 || exists != potential
}

/// `raw` as one zstd frame at the format's level.
fn compress(raw: &[u8]) -> Vec<u8> {
    zstd::bulk::compress(raw, ZSTD_LEVEL).expect("zstd compression of an in-memory buffer")
}

/// TREE's three bytes for a node: its potential children if split ([`area_potential`]),
/// `exists` XOR that, and the flags with the split bit XOR (that != 0) and the mixed bit.
#[inline]
fn tree_bytes(nd: &Node) -> (u8, u8, u8) {
    let split = nd.flags & flag::SPLIT != 0;
    let pot = area_potential(nd);
    (pot, nd.exists ^ pot, (split as u8 ^ (pot != 0) as u8) | ((nd.flags & flag::MIXED != 0) as u8) << 1)
}

/// Split node `s`'s quantized shares (of 65535) of its area, in its potential children's
/// order (`pot`, its [`area_potential`]), into `q16`; returns how many.
#[inline]
fn quantized_shares(octex: &Octex, s: u32, nd: &Node, pot: u8, q16: &mut [u16; 8]) -> usize {
    let a = octex.areas[s as usize];
    let cnt = pot.count_ones() as usize;
    let mut m = pot;
    for q in q16.iter_mut().take(cnt) {
        let share = octex.areas[nd.slot_of(m.trailing_zeros() as usize) as usize];
        *q = if a > 0.0 { (share / a * 65535.0).round().clamp(0.0, 65535.0) as u16 } else { 0 };
        m &= m - 1;
    }
    cnt
}

/// Split node `s`'s [`ShareMode`] and its number of shares, as `ShareMode::of` (the tests'
/// oracle) gives them from its [`quantized_shares`], computing the shares only until one
/// rules the coarse mode out (the first, in most groups: AREA's first pass).
#[inline]
fn share_mode(octex: &Octex, s: u32, nd: &Node, pot: u8) -> (ShareMode, usize) {
    let cnt = pot.count_ones() as usize;
    if cnt == 1 {
        return (ShareMode::Coarse, 1);
    }
    let a = octex.areas[s as usize];
    let (mut m, mut sum) = (pot, 0u32);
    for _ in 0..cnt {
        let share = octex.areas[nd.slot_of(m.trailing_zeros() as usize) as usize];
        let q = if a > 0.0 { (share / a * 65535.0).round().clamp(0.0, 65535.0) as u16 } else { 0 };
        if q % 257 != 0 {
            return (ShareMode::Fine, cnt);
        }
        sum += u32::from(q / 257);
        m &= m - 1;
    }
    (if sum == 255 { ShareMode::Coarse } else { ShareMode::Fine }, cnt)
}

/// How AREA codes a group of shares.
#[derive(Debug, Clone, Copy, PartialEq)]
enum ShareMode {
    /// 8-bit shares, the last one implied.
    Coarse,
    /// 16-bit shares, the last one coded against what the others leave.
    Fine,
}

impl ShareMode {
    /// The mode for a group's quantized shares `q`: coarse where that loses nothing (a
    /// single share, or shares that are multiples of 257 adding up to the whole, 65535).
    /// ([`share_mode`] picks it in the writer; this is the tests' oracle.)
    #[cfg(test)]
    fn of(q: &[u16]) -> ShareMode {
        let exact = q.iter().all(|&v| v % 257 == 0) && q.iter().map(|&v| u32::from(v / 257)).sum::<u32>() == 255;
        if q.len() == 1 || exact {
            ShareMode::Coarse
        } else {
            ShareMode::Fine
        }
    }
}

/// Writes a group's shares `q` in `mode`: coarse ones at `coarse[*c..]`, fine ones' low and
/// high bytes at `lo[*f..]` and `hi[*f..]`, moving the positions on.
#[inline]
fn write_shares(
    q: &[u16],
    mode: ShareMode,
    coarse: &mut [u8],
    c: &mut usize,
    lo: &mut [u8],
    hi: &mut [u8],
    f: &mut usize,
) {
    let cnt = q.len();
    match mode {
        ShareMode::Coarse => {
            for &v in &q[..cnt - 1] {
                coarse[*c] = (v / 257) as u8;
                *c += 1;
            }
        }
        ShareMode::Fine => {
            let pred = super::predicted_last_share(q[..cnt - 1].iter().copied());
            for (i, &v) in q.iter().enumerate() {
                let v = if i + 1 == cnt { v.wrapping_sub(pred) } else { v };
                lo[*f] = v as u8;
                hi[*f] = (v >> 8) as u8;
                *f += 1;
            }
        }
    }
}

/// AREA (see [`Encoded::area_section`]) by walks, on one core (the tests' oracle for
/// [`slots::area_section`]).
///
/// Two passes over the shares (the groups are counted by [`encode`]): the first picks each
/// group's mode and counts the bytes, the second writes them straight into the section (a
/// buffer of the fine shares beside the section took twice its bytes again).
#[cfg(test)]
fn walked_area_section(octex: &Octex, groups: usize) -> Vec<u8> {
    let modes_len = groups.div_ceil(8);
    let mut out = vec![0u8; modes_len];
    let (mut coarse_len, mut fine_len) = (0usize, 0usize);
    let mut q16 = [0u16; 8];
    let mut g = 0usize;
    for_each_bfs(octex, |_, s, nd| {
        let pot = area_potential(&nd);
        if pot == 0 {
            return;
        }
        match share_mode(octex, s, &nd, pot) {
            (ShareMode::Coarse, cnt) => {
                out[g / 8] |= 1 << (g % 8);
                coarse_len += cnt - 1;
            }
            (ShareMode::Fine, cnt) => fine_len += cnt,
        }
        g += 1;
    });
    out.resize(modes_len + coarse_len + 2 * fine_len, 0);
    let (modes, rest) = out.split_at_mut(modes_len);
    let (coarse, rest) = rest.split_at_mut(coarse_len);
    let (lo, hi) = rest.split_at_mut(fine_len);
    let (mut c, mut f) = (0usize, 0usize);
    let mut g = 0usize;
    for_each_bfs(octex, |_, s, nd| {
        let pot = area_potential(&nd);
        if pot == 0 {
            return;
        }
        let cnt = quantized_shares(octex, s, &nd, pot, &mut q16);
        let mode = if modes[g / 8] & (1 << (g % 8)) != 0 { ShareMode::Coarse } else { ShareMode::Fine };
        write_shares(&q16[..cnt], mode, coarse, &mut c, lo, hi, &mut f);
        g += 1;
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::surface::Surface;
    use crate::tree::tests::{leaves_of, thin_plate};

    /// A one-channel tree on `s` with every leaf split `rounds` times.
    fn refined(s: &Surface, rounds: usize) -> Octex {
        let mut t = Octex::new(s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
        for _ in 0..rounds {
            for n in leaves_of(&t) {
                let cell = t.cell_of(n);
                t.touch_children(n, &cell, s).unwrap();
            }
        }
        t
    }

    /// The breadth-first order as a queue gives it (what the writer held before).
    fn queue_order(t: &Octex) -> Vec<u32> {
        let mut order = vec![Octex::ROOT.0];
        let mut i = 0;
        while i < order.len() {
            let nd = t.nodes[order[i] as usize];
            let mut m = nd.exists;
            while m != 0 {
                order.push(nd.slot_of(m.trailing_zeros() as usize));
                m &= m - 1;
            }
            i += 1;
        }
        order
    }

    #[test]
    fn level_walks_give_the_queues_breadth_first_order() {
        // A tree refined unevenly (every leaf twice, then every other leaf twice), so that
        // levels end at different depths, then pruned so that some children are missing.
        let m = thin_plate();
        let s = Surface::new(&m);
        let mut t = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
        for round in 0..5 {
            for (i, n) in leaves_of(&t).into_iter().enumerate() {
                if round < 3 || (i + round) % 2 == 0 {
                    let cell = t.cell_of(n);
                    t.touch_children(n, &cell, &s).unwrap();
                }
            }
        }
        for (i, n) in leaves_of(&t).into_iter().enumerate() {
            if i % 5 == 0 {
                t.set_node_value(n, 0, [0.2, 0.4, 0.6, 1.0]);
            }
        }
        t.prune(&|_| 0.0);
        let want = queue_order(&t);
        assert!(want.len() > 100, "{} nodes", want.len());
        assert!(want.iter().any(|&s| t.nodes[s as usize].exists != t.nodes[s as usize].potential));
        let mut got = Vec::new();
        for_each_bfs(&t, |k, s, nd| {
            assert_eq!(k, got.len());
            assert!(nd == t.nodes[s as usize]);
            got.push(s);
        });
        assert_eq!(got, want);
    }

    /// The slot scan stands in for the level walks only where it gives their order: a tree
    /// grown out of slot order (children made after later blocks) is walked level by level,
    /// a loaded copy of it (the reader lays nodes out breadth-first) by the scan; both
    /// orders are the queue's, and the file's bytes are the same either way.
    #[test]
    fn the_slot_scan_is_used_only_where_it_is_the_breadth_first_order() {
        let m = thin_plate();
        let s = Surface::new(&m);
        let mut t = refined(&s, 3);
        // Refine the first leaves again: their children's blocks come after every other
        // block, so slots no longer rise in breadth-first order.
        for (i, n) in leaves_of(&t).into_iter().enumerate() {
            if i % 7 == 0 {
                let cell = t.cell_of(n);
                t.touch_children(n, &cell, &s).unwrap();
                t.set_node_value(n, 0, [0.9, 0.1, 0.1, 1.0]);
            }
        }
        t.update_filtered();
        let grown = encode(&t).unwrap();
        assert!(!grown.slot_order(), "the grown tree's slots are out of breadth-first order");
        let live: Vec<u32> = (0..t.nodes.len() as u32).filter(|&s| t.is_live(NodeId(s))).collect();
        assert_ne!(live, queue_order(&t), "the test's tree must be out of order");
        let bytes = to_bytes(&t).unwrap();
        let back = crate::io::from_bytes(&bytes, std::path::Path::new("t.otx")).unwrap();
        let loaded = encode(&back).unwrap();
        assert!(loaded.slot_order(), "the reader lays nodes out breadth-first");
        let live: Vec<u32> = (0..back.nodes.len() as u32).filter(|&s| back.is_live(NodeId(s))).collect();
        assert_eq!(live, queue_order(&back));
        for tree in [&t, &back] {
            let want = queue_order(tree);
            for slot_order in [false, true] {
                if slot_order && !encode(tree).unwrap().slot_order() {
                    continue;
                }
                let mut got = Vec::new();
                for_each_in_order(tree, slot_order, |k, s, nd| {
                    assert_eq!(k, got.len());
                    assert!(nd == tree.nodes[s as usize]);
                    got.push(s);
                });
                assert_eq!(got, want, "slot order {slot_order}");
            }
        }
        // The grown tree's file from its listed order, in chunks of any size, is the walks'.
        for chunk_slots in [1, 2, 7, 64, 1 << 20] {
            let listed = encode_in_chunks(&t, chunk_slots).unwrap();
            assert!(!listed.slot_order());
            let mut got = Vec::new();
            listed.write_to(&mut got).unwrap();
            assert_eq!(got, bytes, "listed, chunks of {chunk_slots}");
        }
        assert_eq!(to_bytes_walked(&t).unwrap(), bytes);
        // The same file from the scan, in chunks of any size, as from the level walks.
        let mut walked = encode(&back).unwrap();
        walked.walk = true;
        let mut out = Vec::new();
        walked.write_to(&mut out).unwrap();
        assert_eq!(out, to_bytes(&back).unwrap());
        assert_eq!(out, bytes);
        for chunk_slots in [1, 2, 3, 7, 64, 1000, 1 << 20] {
            let scanned = encode_in_chunks(&back, chunk_slots).unwrap();
            assert!(scanned.slot_order());
            let mut got = Vec::new();
            scanned.write_to(&mut got).unwrap();
            assert_eq!(got, out, "chunks of {chunk_slots} slots");
        }
    }

    /// AREA's first pass, which stops computing shares at the first that rules the coarse
    /// mode out, picks the mode that the group's shares give: every split node of a refined
    /// plate, with its children's areas set to fractions of 255ths (exact groups), of 255ths
    /// that do not add up, and off by a little.
    #[test]
    fn the_first_area_pass_picks_the_mode_of_the_shares() {
        let m = thin_plate();
        let s = Surface::new(&m);
        let mut t = refined(&s, 3);
        let split: Vec<u32> = (0..t.nodes.len() as u32)
            .filter(|&n| t.is_live(NodeId(n)) && area_potential(&t.nodes[n as usize]).count_ones() > 1)
            .collect();
        assert!(split.len() > 10, "{} split nodes", split.len());
        for (i, &n) in split.iter().enumerate() {
            let nd = t.nodes[n as usize];
            let pot = area_potential(&nd);
            let cnt = pot.count_ones() as usize;
            let a = t.areas[n as usize];
            let mut m = pot;
            for k in 0..cnt {
                let c = nd.slot_of(m.trailing_zeros() as usize) as usize;
                // Children's 255ths: even shares with the rest on the last (exact), one
                // 255th short (not the whole), or off a 255th by a tenth of one.
                let even = 255 / cnt as u32;
                let units = if k + 1 == cnt { 255 - even * (cnt as u32 - 1) } else { even };
                let units = match i % 3 {
                    0 => units as f32,
                    1 => units as f32 - (k == 0) as u8 as f32,
                    _ => units as f32 + 0.1 * (k == 1) as u8 as f32,
                };
                t.areas[c] = a * units / 255.0;
                m &= m - 1;
            }
        }
        let (mut coarse, mut fine) = (0, 0);
        for &n in &split {
            let nd = t.nodes[n as usize];
            let pot = area_potential(&nd);
            let mut q16 = [0u16; 8];
            let cnt = quantized_shares(&t, n, &nd, pot, &mut q16);
            let want = ShareMode::of(&q16[..cnt]);
            assert_eq!(share_mode(&t, n, &nd, pot), (want, cnt), "node {n}: shares {:?}", &q16[..cnt]);
            match want {
                ShareMode::Coarse => coarse += 1,
                ShareMode::Fine => fine += 1,
            }
        }
        assert!(coarse >= 3 && fine >= 3, "{coarse} coarse, {fine} fine groups");
    }

    /// The scan's check says yes exactly when the live slots are the queue's order: trees
    /// refined and pruned in many patterns, and their loaded copies.
    #[test]
    fn the_order_check_agrees_with_the_queue() {
        let m = thin_plate();
        let s = Surface::new(&m);
        let (mut yes, mut no) = (0, 0);
        for pattern in 0..12usize {
            let mut t = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
            for round in 0..4 {
                for (i, n) in leaves_of(&t).into_iter().enumerate() {
                    if round < 2 || (i * 7 + round * pattern) % (pattern % 4 + 2) == 0 {
                        let cell = t.cell_of(n);
                        t.touch_children(n, &cell, &s).unwrap();
                    }
                }
                if pattern % 3 == 1 {
                    for (i, n) in leaves_of(&t).into_iter().enumerate() {
                        if i % 3 == 0 {
                            t.set_node_value(n, 0, [0.3, 0.5, 0.7, 1.0]);
                        }
                    }
                    t.prune(&|_| 0.0);
                }
            }
            t.update_filtered();
            let back = crate::io::from_bytes(&to_bytes(&t).unwrap(), std::path::Path::new("t.otx")).unwrap();
            for tree in [&t, &back] {
                let live: Vec<u32> = (0..tree.nodes.len() as u32).filter(|&s| tree.is_live(NodeId(s))).collect();
                let in_order = live == queue_order(tree);
                assert_eq!(live_slots_in_bfs_order(tree), in_order, "pattern {pattern}");
                for chunk_slots in [1, 5, 64, 1 << 18] {
                    let chunked = slots::chunked(tree, chunk_slots).0;
                    assert_eq!(slots::is_slot_order(&chunked), in_order, "pattern {pattern}, chunks of {chunk_slots}");
                }
                if in_order {
                    yes += 1;
                } else {
                    no += 1;
                }
            }
        }
        assert!(yes >= 12 && no >= 3, "{yes} in order, {no} not");
    }
}
