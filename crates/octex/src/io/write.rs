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
    // Breadth-first order, the order every per-node section uses, and in the same walk TREE's
    // three byte planes: potential, exists XOR potential, flags with the split bit XOR
    // (potential != 0) (a node with potential children is always split); the sample holders
    // and the nodes with extras.
    let live = octex.live.max(1);
    let mut order: Vec<u32> = Vec::with_capacity(live);
    let (mut pot_plane, mut ex_plane, mut fl_plane) =
        (Vec::with_capacity(live), Vec::with_capacity(live), Vec::with_capacity(live));
    let mut holders: Vec<u32> = Vec::new();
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
        pot_plane.push(pot);
        ex_plane.push(nd.exists ^ pot);
        fl_plane.push((split as u8 ^ (pot != 0) as u8) | ((nd.flags & flag::MIXED != 0) as u8) << 1);
        if nd.exists == 0 || nd.exists != nd.potential {
            holders.push(s);
        }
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

    // TREE compresses while SMPL and AREA are built side by side (they only read the tree).
    let tree = [&pot_plane[..], &ex_plane[..], &fl_plane[..]].concat();
    drop(ex_plane);
    let (tree_stored, (smpl, area)) = rayon::join(
        || compress(&tree),
        || {
            rayon::join(
                || samples_section(octex, &channels, &holders),
                || area_section(octex, &order, &pot_plane, &fl_plane),
            )
        },
    );
    let smpl = smpl?;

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

    // The other sections compress independently: on all cores (the output does not depend
    // on it).
    let (area_stored, smpl_stored) = rayon::join(|| compress(&area), || compress(&smpl));
    let sections: [([u8; 4], usize, Vec<u8>); 6] = [
        (tag::META, meta.len(), compress(&meta)),
        (tag::CHAN, chan.len(), compress(&chan)),
        (tag::TREE, tree.len(), tree_stored),
        (tag::AREA, area.len(), area_stored),
        (tag::SMPL, smpl.len(), smpl_stored),
        (tag::TAGS, tags_full.len(), compress(&tags_full)),
    ];
    let mut out = Vec::new();
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes()); // flags
    out.extend_from_slice(&(sections.len() as u32).to_le_bytes());
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    for (t, raw_len, stored) in sections {
        let mut h = Vec::with_capacity(32);
        h.extend_from_slice(&t);
        h.push(ZSTD);
        h.extend_from_slice(&[0, 0, 0]);
        h.extend_from_slice(&(raw_len as u64).to_le_bytes());
        h.extend_from_slice(&(stored.len() as u64).to_le_bytes());
        h.extend_from_slice(&crc32fast::hash(&stored).to_le_bytes());
        let hc = crc32fast::hash(&h);
        h.extend_from_slice(&hc.to_le_bytes());
        out.extend_from_slice(&h);
        out.extend_from_slice(&stored);
    }
    Ok(out)
}

/// `raw` as one zstd frame at the format's level.
fn compress(raw: &[u8]) -> Vec<u8> {
    zstd::bulk::compress(raw, ZSTD_LEVEL).expect("zstd compression of an in-memory buffer")
}

/// SMPL: the primary sample of every holder (leaves, and parents with missing children),
/// channel by channel, each channel delta-coded and split into byte planes, then the
/// holders' normal codes.
fn samples_section(octex: &Octex, channels: &[ChannelDesc], holders: &[u32]) -> Result<Vec<u8>> {
    let h = holders.len();
    let rec: usize = channels.iter().map(|c| c.ty.bytes()).sum();
    let mut smpl = vec![0u8; h * (rec + 1)];
    let mut start = 0;
    let mut gathered = vec![0u8; 0];
    for (c, ch) in channels.iter().enumerate() {
        let b = ch.ty.bytes();
        gathered.resize(h * b, 0);
        for (out, &s) in gathered.chunks_exact_mut(b).zip(holders) {
            octex.raw_primary(NodeId(s), c, out);
        }
        if let Some(k) = gathered.chunks_exact(b).position(|v| !ch.ty.stored_is_finite(v)) {
            return Err(Error::InvalidParameter(format!(
                "the octex cannot be saved: channel {}: node {} holds a sample that is not a finite number",
                ch.name, holders[k]
            )));
        }
        // Each byte as its difference from the same byte of the previous sample, written
        // straight into byte planes (byte j of every sample together): breadth-first order is
        // Morton order within a level, so neighbours are usually similar (PNG's "sub"
        // filter, across the tree), and the high bytes of floats and the low bits of colours
        // have different statistics.
        let out = &mut smpl[start..start + h * b];
        for k in (0..h).rev() {
            for j in 0..b {
                let v = gathered[k * b + j];
                let prev = if k > 0 { gathered[(k - 1) * b + j] } else { 0 };
                out[j * h + k] = v.wrapping_sub(prev);
            }
        }
        start += h * b;
    }
    let normals = &octex.normals;
    for (o, &s) in smpl[start..].iter_mut().zip(holders) {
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
fn area_section(octex: &Octex, order: &[u32], pot_plane: &[u8], fl_plane: &[u8]) -> Vec<u8> {
    let groups = pot_plane.iter().zip(fl_plane).filter(|&(&p, _)| p != 0).count();
    let mut modes = vec![0u8; groups.div_ceil(8)];
    let mut coarse: Vec<u8> = Vec::new();
    let mut fine: Vec<u16> = Vec::new();
    let mut q16 = [0u16; 8];
    let mut g = 0usize;
    for (k, &s) in order.iter().enumerate() {
        let pot = pot_plane[k];
        if pot == 0 {
            continue;
        }
        let nd = octex.nodes[s as usize];
        let a = octex.areas[s as usize];
        let cnt = pot.count_ones() as usize;
        let mut m = pot;
        for q in q16.iter_mut().take(cnt) {
            let share = octex.areas[nd.slot_of(m.trailing_zeros() as usize) as usize];
            *q = if a > 0.0 { (share / a * 65535.0).round().clamp(0.0, 65535.0) as u16 } else { 0 };
            m &= m - 1;
        }
        let q = &q16[..cnt];
        // Exact: each share a multiple of 257, together the whole (65535).
        let exact = q.iter().all(|&v| v % 257 == 0) && q.iter().map(|&v| u32::from(v / 257)).sum::<u32>() == 255;
        if cnt == 1 || exact {
            modes[g / 8] |= 1 << (g % 8);
            coarse.extend(q[..cnt - 1].iter().map(|&v| (v / 257) as u8));
        } else {
            let pred = super::predicted_last_share(q[..cnt - 1].iter().copied());
            fine.extend_from_slice(&q[..cnt - 1]);
            fine.push(q[cnt - 1].wrapping_sub(pred));
        }
        g += 1;
    }
    let mut out = modes;
    out.extend_from_slice(&coarse);
    out.extend(fine.iter().map(|v| *v as u8));
    out.extend(fine.iter().map(|v| (v >> 8) as u8));
    out
}
