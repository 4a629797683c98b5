//! Writing `.otx` bytes.

use rayon::prelude::*;

use super::{tag, MAGIC, VERSION, ZSTD_LEVEL};
use crate::error::{Error, Result};
use crate::tree::{NodeId, Octex, MAX_DEPTH, MAX_SAMPLES_PER_NODE};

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
    // Breadth-first order, the order every per-node section uses.
    let mut order: Vec<NodeId> = vec![Octex::ROOT];
    let mut i = 0;
    while i < order.len() {
        let n = order[i];
        order.extend(octex.children(n).map(|(_, c)| c));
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

    // TREE: potential, exists XOR potential, flags per node, as three byte planes.
    let mut tree = Vec::with_capacity(order.len() * 3);
    // AREA: per split node, each potential child's share of the node's area (u16), the last
    // one as its difference from what the others leave; two byte planes.
    let mut area = Vec::new();
    let mut shares = Vec::with_capacity(8);
    for &n in &order {
        let pot = octex.potential_mask(n);
        tree.push(pot);
        tree.push(octex.child_mask(n) ^ pot);
        tree.push(octex.is_split(n) as u8 | (octex.is_mixed(n) as u8) << 1);
        if octex.is_split(n) {
            let a = octex.node_area(n);
            shares.clear();
            for (_, share) in octex.child_areas(n) {
                shares.push(if a > 0.0 { (share / a * 65535.0).round().clamp(0.0, 65535.0) as u16 } else { 0 });
            }
            if let Some((last, others)) = shares.split_last_mut() {
                *last = last.wrapping_sub(super::predicted_last_share(others.iter().copied()));
            }
            for q in &shares {
                area.extend_from_slice(&q.to_le_bytes());
            }
        }
    }
    let tree = super::to_planes(&tree, 3);
    let area = super::to_planes(&area, 2);

    // SMPL: the primary sample of every node that holds one (leaves, and parents with
    // missing children), channel by channel, then their normal codes.
    let holders: Vec<NodeId> = order.iter().copied().filter(|&n| octex.holds_sample(n)).collect();
    let mut smpl = Vec::new();
    for (c, ch) in channels.iter().enumerate() {
        let b = ch.ty.bytes();
        let start = smpl.len();
        smpl.resize(start + holders.len() * b, 0);
        for (k, &n) in holders.iter().enumerate() {
            let out = &mut smpl[start + k * b..start + k * b + b];
            octex.raw_primary(n, c, out);
            if !ch.ty.stored_is_finite(out) {
                return bad(format!("channel {}: node {} holds a sample that is not a finite number", ch.name, n.0));
            }
        }
        // Delta-code each byte against the same byte of the previous sample: breadth-first
        // order is Morton order within a level, so neighbours are usually similar and the
        // differences compress far better (PNG's "sub" filter, across the tree).
        for i in (start + b..smpl.len()).rev() {
            smpl[i] = smpl[i].wrapping_sub(smpl[i - b]);
        }
        // Then byte planes: byte j of every difference together (the high bytes of floats
        // and the low bits of colours have different statistics).
        let planes = super::to_planes(&smpl[start..], b);
        smpl[start..].copy_from_slice(&planes);
    }
    for &n in &holders {
        smpl.push(octex.primary_normal_code(n));
    }

    // TAGS: extra normal-tagged samples.
    let mut tags = Vec::new();
    let mut tagged = 0u32;
    for (idx, &n) in order.iter().enumerate() {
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

    let sections: [([u8; 4], Vec<u8>); 6] = [
        (tag::META, meta),
        (tag::CHAN, chan),
        (tag::TREE, tree),
        (tag::AREA, area),
        (tag::SMPL, smpl),
        (tag::TAGS, tags_full),
    ];
    let mut out = Vec::new();
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes()); // flags
    out.extend_from_slice(&(sections.len() as u32).to_le_bytes());
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    // Sections compress independently: on all cores (the output does not depend on it).
    let compressed: Vec<([u8; 4], usize, Vec<u8>)> = sections
        .into_par_iter()
        .map(|(t, raw)| {
            let stored = zstd::bulk::compress(&raw, ZSTD_LEVEL).expect("zstd compression of an in-memory buffer");
            (t, raw.len(), stored)
        })
        .collect();
    for (t, raw_len, stored) in compressed {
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
