//! Writing `.otx` bytes.

use super::{tag, MAGIC, VERSION, ZSTD_LEVEL};
use crate::error::{Error, Result};
use crate::tree::{flag_bits as flag, ChannelDesc, NodeId, Octex, MAX_DEPTH, MAX_SAMPLES_PER_NODE};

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
    let mut out = Vec::with_capacity(file.len());
    file.write_to(&mut out).expect("writing to a vector");
    Ok(out)
}

/// A file's bytes as its header and its sections' stored (compressed) bytes, before they
/// are laid end to end: [`super::save`] writes them to the file one after another instead of
/// copying them into one buffer first.
pub(crate) struct Encoded {
    header: Vec<u8>,
    /// Each section's 32-byte header and stored bytes.
    sections: Vec<([u8; 32], Vec<u8>)>,
}

impl Encoded {
    /// The file's length in bytes.
    pub(crate) fn len(&self) -> usize {
        self.header.len() + self.sections.iter().map(|(h, s)| h.len() + s.len()).sum::<usize>()
    }

    /// Writes the file's bytes to `w`.
    pub(crate) fn write_to(&self, w: &mut impl std::io::Write) -> std::io::Result<()> {
        w.write_all(&self.header)?;
        for (h, stored) in &self.sections {
            w.write_all(h)?;
            w.write_all(stored)?;
        }
        Ok(())
    }
}

/// Builds and compresses every section of `octex`'s file (see [`to_bytes`]). Each raw
/// section is freed once it is compressed and the walk's arrays once the last section that
/// reads them is built, so that the writer's buffers beside the tree stay near the raw
/// bytes of two sections (a bake of a 4096^2 atlas held 190 MB of them at once).
pub(crate) fn encode(octex: &Octex) -> Result<Encoded> {
    // Breadth-first order, the order every per-node section uses, and in the same walk TREE's
    // three byte planes: potential, exists XOR potential, flags with the split bit XOR
    // (potential != 0) (a node with potential children is always split), written into
    // TREE's own buffer (the potential plane in place, the other two appended after the
    // walk); the number of sample holders and the nodes with extras.
    let live = octex.live.max(1);
    let mut order: Vec<u32> = Vec::with_capacity(live);
    let (mut tree, mut ex_plane, mut fl_plane) =
        (Vec::with_capacity(3 * live), Vec::with_capacity(live), Vec::with_capacity(live));
    let mut holders = 0usize;
    let mut with_extras: Vec<(usize, u32)> = Vec::new();
    order.push(Octex::ROOT.0);
    let mut i = 0;
    while i < order.len() {
        let s = order[i];
        let nd = octex.nodes[s as usize];
        let mut m = nd.exists;
        while m != 0 {
            order.push(nd.slot_of(m.trailing_zeros() as usize));
            m &= m - 1;
        }
        let split = nd.flags & flag::SPLIT != 0;
        let pot = if split { nd.potential } else { 0 };
        tree.push(pot);
        ex_plane.push(nd.exists ^ pot);
        fl_plane.push((split as u8 ^ (pot != 0) as u8) | ((nd.flags & flag::MIXED != 0) as u8) << 1);
        holders += is_holder(nd.exists, nd.potential) as usize;
        if nd.flags & flag::EXTRAS != 0 {
            with_extras.push((i, s));
        }
        i += 1;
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
    if order.len() > u32::MAX as usize {
        return bad(format!("{} nodes is more than the format indexes", order.len()));
    }

    let mut meta = Vec::with_capacity(64);
    for v in [root.origin.x, root.origin.y, root.origin.z, root.size] {
        meta.extend_from_slice(&v.to_le_bytes());
    }
    meta.extend_from_slice(&octex.mesh_fingerprint().to_le_bytes());
    meta.extend_from_slice(&octex.normal_threshold_deg().to_le_bytes());
    meta.extend_from_slice(&(order.len() as u64).to_le_bytes());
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

    let n = order.len();
    tree.extend_from_slice(&ex_plane);
    drop(ex_plane);
    tree.extend_from_slice(&fl_plane);
    drop(fl_plane);
    // TREE compresses while AREA is built (from TREE's planes), then AREA while SMPL is
    // built, then SMPL: each raw section is freed once compressed, and the walk's arrays once
    // the last section that reads them is built.
    let (tree_stored, area) =
        rayon::join(|| compress(&tree), || area_section(octex, &order, &tree[..n], &tree[2 * n..]));
    let tree_len = tree.len();
    drop(tree);
    let (area_stored, smpl) = rayon::join(|| compress(&area), || samples_section(octex, &channels, &order, holders));
    let area_len = area.len();
    drop((area, order));
    let smpl = smpl?;
    let smpl_stored = compress(&smpl);
    let smpl_len = smpl.len();
    drop(smpl);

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
    let mut tags_full = tagged.to_le_bytes().to_vec();
    tags_full.extend_from_slice(&tags);

    let sections: [([u8; 4], usize, Vec<u8>); 6] = [
        (tag::META, meta.len(), compress(&meta)),
        (tag::CHAN, chan.len(), compress(&chan)),
        (tag::TREE, tree_len, tree_stored),
        (tag::AREA, area_len, area_stored),
        (tag::SMPL, smpl_len, smpl_stored),
        (tag::TAGS, tags_full.len(), compress(&tags_full)),
    ];
    let mut header = Vec::new();
    header.extend_from_slice(&MAGIC);
    header.extend_from_slice(&VERSION.to_le_bytes());
    header.extend_from_slice(&0u32.to_le_bytes()); // flags
    header.extend_from_slice(&(sections.len() as u32).to_le_bytes());
    let crc = crc32fast::hash(&header);
    header.extend_from_slice(&crc.to_le_bytes());
    let sections = sections
        .into_iter()
        .map(|(t, raw_len, stored)| {
            let mut h = [0u8; 32];
            h[..4].copy_from_slice(&t);
            h[4] = ZSTD;
            h[8..16].copy_from_slice(&(raw_len as u64).to_le_bytes());
            h[16..24].copy_from_slice(&(stored.len() as u64).to_le_bytes());
            h[24..28].copy_from_slice(&crc32fast::hash(&stored).to_le_bytes());
            let hc = crc32fast::hash(&h[..28]);
            h[28..].copy_from_slice(&hc.to_le_bytes());
            (h, stored)
        })
        .collect();
    Ok(Encoded { header, sections })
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

/// SMPL: the primary sample of every holder (leaves, and parents with missing children, in
/// breadth-first `order`; `h` of them), channel by channel, each channel delta-coded and
/// split into byte planes, then the holders' normal codes.
fn samples_section(octex: &Octex, channels: &[ChannelDesc], order: &[u32], h: usize) -> Result<Vec<u8>> {
    let rec: usize = channels.iter().map(|c| c.ty.bytes()).sum();
    let mut smpl = vec![0u8; h * (rec + 1)];
    let holders = || {
        order.iter().copied().filter(|&s| {
            let nd = octex.nodes[s as usize];
            is_holder(nd.exists, nd.potential)
        })
    };
    let mut start = 0;
    for (c, ch) in channels.iter().enumerate() {
        let b = ch.ty.bytes();
        // Each byte as its difference from the same byte of the previous sample, written
        // straight into byte planes (byte j of every sample together): breadth-first order is
        // Morton order within a level, so neighbours are usually similar (PNG's "sub"
        // filter, across the tree), and the high bytes of floats and the low bits of colours
        // have different statistics. Samples are read from the tree one holder at a time
        // (a gathered copy of the channel cost 3 bytes a holder more).
        let out = &mut smpl[start..start + h * b];
        let (mut prev, mut cur) = ([0u8; 16], [0u8; 16]);
        for (k, s) in holders().enumerate() {
            let v = &mut cur[..b];
            octex.raw_primary(NodeId(s), c, v);
            if !ch.ty.stored_is_finite(v) {
                return Err(Error::InvalidParameter(format!(
                    "the octex cannot be saved: channel {}: node {} holds a sample that is not a finite number",
                    ch.name, s
                )));
            }
            for j in 0..b {
                out[j * h + k] = v[j].wrapping_sub(prev[j]);
            }
            std::mem::swap(&mut prev, &mut cur);
        }
        start += h * b;
    }
    let normals = &octex.normals;
    for (o, s) in smpl[start..].iter_mut().zip(holders()) {
        *o = normals[s as usize];
    }
    Ok(smpl)
}

/// AREA (version 3): per split node with potential children, each potential child's share of
/// the node's area (u16, x 65535), the last one coded against what the others leave; or, where
/// that loses nothing, 8-bit shares with the last one implied: a single potential child (its
/// weight never matters: it is the only one), or shares that are exact multiples of 257
/// (what 8-bit shares read back as, so that reading and writing again gives the same bytes).
/// See FORMAT.md.
///
/// Two passes over the shares: the first picks each group's mode and counts the bytes, the
/// second writes them straight into the section (a buffer of the fine shares beside the
/// section took twice its bytes again).
fn area_section(octex: &Octex, order: &[u32], pot_plane: &[u8], fl_plane: &[u8]) -> Vec<u8> {
    let groups = pot_plane.iter().zip(fl_plane).filter(|&(&p, _)| p != 0).count();
    // Each split node's quantized shares, in its potential children's order.
    let shares = |k: usize, q16: &mut [u16; 8]| -> usize {
        let pot = pot_plane[k];
        let s = order[k];
        let nd = octex.nodes[s as usize];
        let a = octex.areas[s as usize];
        let cnt = pot.count_ones() as usize;
        let mut m = pot;
        for q in q16.iter_mut().take(cnt) {
            let share = octex.areas[nd.slot_of(m.trailing_zeros() as usize) as usize];
            *q = if a > 0.0 { (share / a * 65535.0).round().clamp(0.0, 65535.0) as u16 } else { 0 };
            m &= m - 1;
        }
        cnt
    };
    let modes_len = groups.div_ceil(8);
    let mut out = vec![0u8; modes_len];
    let (mut coarse_len, mut fine_len) = (0usize, 0usize);
    let mut q16 = [0u16; 8];
    let mut g = 0usize;
    for k in 0..order.len() {
        if pot_plane[k] == 0 {
            continue;
        }
        let cnt = shares(k, &mut q16);
        let q = &q16[..cnt];
        // Exact: each share a multiple of 257, together the whole (65535).
        let exact = q.iter().all(|&v| v % 257 == 0) && q.iter().map(|&v| u32::from(v / 257)).sum::<u32>() == 255;
        if cnt == 1 || exact {
            out[g / 8] |= 1 << (g % 8);
            coarse_len += cnt - 1;
        } else {
            fine_len += cnt;
        }
        g += 1;
    }
    out.resize(modes_len + coarse_len + 2 * fine_len, 0);
    let (modes, rest) = out.split_at_mut(modes_len);
    let (coarse, rest) = rest.split_at_mut(coarse_len);
    let (lo, hi) = rest.split_at_mut(fine_len);
    let (mut c, mut f) = (0usize, 0usize);
    let mut g = 0usize;
    for k in 0..order.len() {
        if pot_plane[k] == 0 {
            continue;
        }
        let cnt = shares(k, &mut q16);
        let q = &q16[..cnt];
        if modes[g / 8] & (1 << (g % 8)) != 0 {
            for &v in &q[..cnt - 1] {
                coarse[c] = (v / 257) as u8;
                c += 1;
            }
        } else {
            let pred = super::predicted_last_share(q[..cnt - 1].iter().copied());
            for (i, &v) in q.iter().enumerate() {
                let v = if i + 1 == cnt { v.wrapping_sub(pred) } else { v };
                lo[f] = v as u8;
                hi[f] = (v >> 8) as u8;
                f += 1;
            }
        }
        g += 1;
    }
    out
}
