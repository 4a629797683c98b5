//! The reader as it was before version 3's loader was rebuilt for speed (issue 13): kept, for
//! tests only, as the oracle the new reader must match exactly (the same tree, `==`, or the
//! same error) on every file the tests have.

use std::collections::HashMap;
use std::path::Path;

use glam::Vec3;

use super::read::{cursor, decompress, tag_name, Cursor, Expect, Section, CHAN_MAX_BYTES, META_BYTES};
use super::{tag, MAGIC, MAX_SECTION_BYTES, VERSION};
use crate::error::{Error, Result};
use crate::tree::{flag_bits as flag, normal, ChannelDesc, ChannelType, Extra, Limits, Node, Octex, RootCube, NONE};

#[allow(clippy::too_many_lines)]
pub(crate) fn from_bytes_reference(bytes: &[u8], path: &Path, budget: u64) -> Result<Octex> {
    let fe = |off: usize, r: String| Error::format(path, off as u64, r);
    if bytes.len() < 24 {
        return Err(fe(0, format!("too short to be an .otx file ({} bytes)", bytes.len())));
    }
    if bytes[..8] != MAGIC {
        return Err(fe(0, "not an .otx file (bad magic number)".into()));
    }
    let crc = u32::from_le_bytes(bytes[20..24].try_into().expect("4 bytes"));
    if crc32fast::hash(&bytes[..20]) != crc {
        return Err(fe(20, "header checksum mismatch (the file is corrupt)".into()));
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version == 0 || version > VERSION {
        return Err(fe(8, format!("format version {version} is not supported (this build reads up to {VERSION})")));
    }
    let flags = u32::from_le_bytes(bytes[12..16].try_into().expect("4 bytes"));
    if flags != 0 {
        return Err(fe(12, format!("header flags {flags:#x} are not defined in version {version}")));
    }
    let count = u32::from_le_bytes(bytes[16..20].try_into().expect("4 bytes"));
    if count > 64 {
        return Err(fe(16, format!("{count} sections is implausible")));
    }
    let mut pos = 24usize;
    let mut sections: HashMap<[u8; 4], Section<'_>> = HashMap::new();
    for _ in 0..count {
        if bytes.len() - pos < 32 {
            return Err(fe(pos, "truncated section header".into()));
        }
        let h = &bytes[pos..pos + 32];
        let hc = u32::from_le_bytes(h[28..32].try_into().expect("4 bytes"));
        if crc32fast::hash(&h[..28]) != hc {
            return Err(fe(pos, "section header checksum mismatch (the file is corrupt)".into()));
        }
        let t: [u8; 4] = h[..4].try_into().expect("4 bytes");
        let codec = h[4];
        if h[5..8] != [0, 0, 0] {
            return Err(fe(pos + 5, format!("section {}: reserved bytes are not zero", tag_name(&t))));
        }
        let raw_len = u64::from_le_bytes(h[8..16].try_into().expect("8 bytes"));
        let stored_len = u64::from_le_bytes(h[16..24].try_into().expect("8 bytes"));
        let dc = u32::from_le_bytes(h[24..28].try_into().expect("4 bytes"));
        let body = pos + 32;
        if stored_len > (bytes.len() - body) as u64 {
            return Err(fe(
                body,
                format!("section {} claims {stored_len} bytes but the file ends sooner (truncated)", tag_name(&t)),
            ));
        }
        if raw_len > MAX_SECTION_BYTES {
            return Err(fe(
                pos + 8,
                format!("section {} claims {raw_len} bytes uncompressed, over the limit", tag_name(&t)),
            ));
        }
        let stored = &bytes[body..body + stored_len as usize];
        if crc32fast::hash(stored) != dc {
            return Err(fe(body, format!("section {} checksum mismatch (the file is corrupt)", tag_name(&t))));
        }
        let sec = Section { tag: t, header: pos, body, codec, raw_len, stored };
        if sections.insert(t, sec).is_some() {
            return Err(fe(pos, format!("section {} appears twice", tag_name(&t))));
        }
        pos = body + stored_len as usize;
    }
    if pos != bytes.len() {
        return Err(fe(pos, format!("{} unexpected bytes after the last section", bytes.len() - pos)));
    }
    let end = pos;
    let unpack = |t: [u8; 4], expect: Expect| -> Result<(usize, Vec<u8>)> {
        let s = sections.get(&t).ok_or_else(|| fe(end, format!("missing section {}", tag_name(&t))))?;
        Ok((s.body, decompress(s, expect, path)?))
    };
    let meta_raw = unpack(tag::META, Expect::Exactly(META_BYTES))?;
    let chan_raw = unpack(tag::CHAN, Expect::AtMost(CHAN_MAX_BYTES))?;
    // The sizes of TREE, AREA, SMPL and TAGS follow from META and CHAN (and TREE's masks):
    // read those first, so that nothing large is decompressed on a claim alone.
    let (node_count, rec) = {
        let mut m = cursor(&meta_raw, path, "META");
        m.take(16 + 8 + 4)?;
        let node_count = m.u64()?;
        let mut c = cursor(&chan_raw, path, "CHAN");
        let nch = c.u16()? as usize;
        let mut rec = 0u64;
        for _ in 0..nch {
            let len = c.u8()? as usize;
            c.take(len)?;
            let code = c.u8()?;
            let ty = ChannelType::from_code(code).ok_or_else(|| c.err(format!("unknown channel type code {code}")))?;
            rec += ty.bytes() as u64;
            c.take(16)?;
        }
        (node_count, rec)
    };
    // Every live node is a slot: its node, area, normal code, and a value and a filtered
    // value per channel.
    let per_slot = (std::mem::size_of::<Node>() + 4 + 1) as u64 + 2 * rec;
    let over_budget = |slots: u64| Error::OutOfMemory {
        what: format!("{}: the tree ({slots} nodes of {per_slot} bytes)", path.display()),
        needed: slots.saturating_mul(per_slot),
        budget: Some(budget),
    };
    if node_count.saturating_mul(per_slot) > budget {
        return Err(over_budget(node_count));
    }
    let mut tree_raw = unpack(tag::TREE, Expect::Exactly(node_count.saturating_mul(3)))?;
    if version >= 2 {
        // Byte planes of potential, exists XOR potential, flags (version 3: the split bit
        // XOR potential != 0).
        let mut nodes = super::from_planes(&tree_raw.1, 3);
        for nb in nodes.chunks_exact_mut(3) {
            nb[1] ^= nb[0];
            if version >= 3 {
                nb[2] ^= (nb[0] != 0) as u8;
            }
        }
        tree_raw.1 = nodes;
    }
    // Slots (live nodes and the free slots of absent potential children) and sample holders.
    let (slots, holders_count, groups) = {
        let mut slots = 1u64;
        let mut holders = 0u64;
        let mut groups = 0u64;
        for (i, n) in tree_raw.1.chunks_exact(3).enumerate() {
            let (pot, exists, fl) = (n[0], n[1], n[2]);
            // The masks decide the sizes of AREA and SMPL: check them here, so that a bad
            // mask is reported as such and not as a size mismatch further on.
            let at = |r: String| Error::format(path, (tree_raw.0 + 3 * i) as u64, format!("TREE: node {i}: {r}"));
            if exists & !pot != 0 {
                return Err(at("children outside its potential mask".into()));
            }
            if fl & !3 != 0 || (fl & 1 == 0 && pot != 0) {
                return Err(at(format!("bad flags {fl:#x}")));
            }
            if fl & 1 != 0 {
                slots += pot.count_ones() as u64;
                groups += (pot != 0) as u64;
            }
            if exists == 0 || exists != pot {
                holders += 1;
            }
        }
        (slots, holders, groups)
    };
    if slots.saturating_mul(per_slot) > budget {
        return Err(over_budget(slots));
    }
    if slots > u32::MAX as u64 {
        return Err(Error::Limits(format!("{}: {slots} slots is more than a tree indexes", path.display())));
    }
    // The three remaining sections decompress at once (their sizes are known now); errors are
    // still reported in file-format order.
    let most_extras = (crate::tree::MAX_SAMPLES_PER_NODE as u64 - 1) * (1 + rec);
    let (area_raw, (smpl_raw, tags_raw)) = rayon::join(
        || {
            let shares = 2 * (slots - 1);
            // Version 3: one mode bit per share group, and 1 or 2 bytes per share.
            unpack(
                tag::AREA,
                if version >= 3 { Expect::AtMost(groups.div_ceil(8) + shares) } else { Expect::Exactly(shares) },
            )
        },
        || {
            rayon::join(
                || unpack(tag::SMPL, Expect::Exactly(holders_count * (rec + 1))),
                || unpack(tag::TAGS, Expect::AtMost(4 + node_count.min(holders_count) * (4 + 1 + most_extras))),
            )
        },
    );
    let (mut area_raw, smpl_raw, tags_raw) = (area_raw?, smpl_raw?, tags_raw?);
    if version >= 3 {
        area_raw.1 = area_v3_to_v2(&area_raw.1, &tree_raw.1, groups as usize)
            .map_err(|r| Error::format(path, area_raw.0 as u64, format!("AREA: {r}")))?;
    }
    if version >= 2 {
        // Byte planes of u16 shares, each split node's last one coded against what the others
        // leave. The size check above makes the shares exactly the split nodes' potential
        // children.
        let mut shares = super::from_planes(&area_raw.1, 2);
        let mut at = 0usize;
        for nb in tree_raw.1.chunks_exact(3) {
            if nb[2] & 1 == 0 || nb[0] == 0 {
                continue;
            }
            let k = nb[0].count_ones() as usize;
            let group = &mut shares[2 * at..2 * (at + k)];
            let pred = super::predicted_last_share(
                group[..2 * (k - 1)].chunks_exact(2).map(|q| u16::from_le_bytes([q[0], q[1]])),
            );
            let last = u16::from_le_bytes([group[2 * k - 2], group[2 * k - 1]]).wrapping_add(pred);
            group[2 * k - 2..].copy_from_slice(&last.to_le_bytes());
            at += k;
        }
        area_raw.1 = shares;
    }
    let get = |t: [u8; 4], what: &'static str| -> Result<Cursor<'_>> {
        let raw = match t {
            tag::META => &meta_raw,
            tag::CHAN => &chan_raw,
            tag::TREE => &tree_raw,
            tag::AREA => &area_raw,
            tag::SMPL => &smpl_raw,
            _ => &tags_raw,
        };
        Ok(cursor(raw, path, what))
    };

    // META
    let mut m = get(tag::META, "META")?;
    let origin = Vec3::new(m.finite("root origin")?, m.finite("root origin")?, m.finite("root origin")?);
    let size = m.finite("root size")?;
    if size <= 0.0 {
        return Err(m.err("root size must be positive"));
    }
    let fingerprint = m.u64()?;
    let threshold = m.finite("normal threshold")?;
    if !(0.0..=180.0).contains(&threshold) {
        return Err(m.err(format!("normal threshold {threshold} is outside 0..=180 degrees")));
    }
    let node_count = m.u64()?;
    let max_depth = m.u8()?;
    if max_depth > crate::tree::MAX_DEPTH {
        return Err(m.err(format!("max depth {max_depth} is over {}", crate::tree::MAX_DEPTH)));
    }
    let frozen = match m.u8()? {
        0 => false,
        1 => true,
        f => return Err(m.err(format!("frozen flag {f} is neither 0 nor 1"))),
    };
    let max_nodes = m.u64()?;
    let root_area = m.finite("root area")?;
    if root_area < 0.0 {
        return Err(m.err("root area is negative"));
    }
    m.done()?;
    if node_count == 0 {
        return Err(m.err("the tree has no nodes"));
    }

    // CHAN
    let mut c = get(tag::CHAN, "CHAN")?;
    let nch = c.u16()? as usize;
    let mut channels = Vec::new();
    for _ in 0..nch {
        let len = c.u8()? as usize;
        let name = std::str::from_utf8(c.take(len)?).map_err(|_| c.err("channel name is not UTF-8"))?.to_string();
        let code = c.u8()?;
        let ty = ChannelType::from_code(code).ok_or_else(|| c.err(format!("unknown channel type code {code}")))?;
        let default = [c.finite("default")?, c.finite("default")?, c.finite("default")?, c.finite("default")?];
        channels.push(ChannelDesc { name, ty, default });
    }
    c.done()?;

    // TREE
    let mut tr = get(tag::TREE, "TREE")?;
    if tr.data.len() as u64 != node_count * 3 {
        return Err(tr.err(format!("{} bytes for {node_count} nodes (expected 3 per node)", tr.data.len())));
    }
    let n = node_count as usize;
    let mut t = Octex::with_root(RootCube { origin, size }, root_area, fingerprint, channels)
        .map_err(|e| Error::format(path, 0, format!("CHAN: {e}")))?;
    t.set_limits(Limits { max_depth, max_nodes: max_nodes.min(usize::MAX as u64) as usize, frozen });
    t.set_normal_threshold_deg(threshold);

    let mut area = get(tag::AREA, "AREA")?;
    let tb = tr.data;
    // SMPL, undone into one array of samples per channel, in holder order (checked below,
    // after the tree, so that errors come in file order).
    let mut sm = get(tag::SMPL, "SMPL")?;
    let rec: usize = t.record_bytes();
    let h = holders_count as usize;
    if sm.data.len() != h * (rec + 1) {
        return Err(sm.err(format!("{} bytes for {h} samples (expected {})", sm.data.len(), h * (rec + 1))));
    }
    let mut samples: Vec<Vec<u8>> = Vec::with_capacity(t.channels.len());
    for ch in 0..t.channels.len() {
        let b = t.channels[ch].desc.ty.bytes();
        let mut src = sm.take(h * b)?.to_vec();
        if version >= 2 {
            src = super::from_planes(&src, b);
        }
        for i in b..src.len() {
            src[i] = src[i].wrapping_add(src[i - b]);
        }
        samples.push(src);
    }
    let codes = sm.take(h)?;
    sm.done()?;

    // First slot of the children of each split node: slots are handed out in breadth-first
    // order, so it is the count of slots before them.
    let mut first_of: Vec<u32> = Vec::with_capacity(n);
    let mut next_slot = 1u32;
    for nb in tb.chunks_exact(3) {
        first_of.push(next_slot);
        if nb[2] & 1 != 0 {
            next_slot += nb[0].count_ones();
        }
    }
    let holds = |pot: u8, exists: u8| exists == 0 || exists != pot;
    // A node as its TREE bytes describe it, its children's slots included.
    let node_at = |j: usize, parent: u32, depth: u8| {
        let (pot, exists, fl) = (tb[3 * j], tb[3 * j + 1], tb[3 * j + 2]);
        let split = fl & 1 != 0;
        Node {
            first_child: if split && pot != 0 { first_of[j] } else { NONE },
            parent,
            potential: if split { pot } else { 0 },
            exists: if split { exists } else { 0 },
            depth,
            flags: if fl & 2 != 0 { flag::MIXED } else { 0 } | if split { flag::SPLIT } else { 0 },
        }
    };
    // The slots are built in plain arrays, handed to the tree at the end in one copy: the
    // root first (its area from META), then every other slot pushed once, whole.
    let total = next_slot as usize;
    let mut nodes: Vec<Node> = Vec::with_capacity(total);
    let mut normals: Vec<u8> = Vec::with_capacity(total);
    let mut areas: Vec<f32> = Vec::with_capacity(total);
    let widths: Vec<usize> = t.channels.iter().map(|c| c.desc.ty.bytes()).collect();
    let mut values: Vec<Vec<u8>> = widths.iter().map(|&b| Vec::with_capacity(total * b)).collect();
    let mut holder_k = 0usize;
    let mut put = |nodes: &mut Vec<Node>, node: Node, code: Option<usize>| {
        nodes.push(node);
        normals.push(code.map_or(normal::UNTAGGED, |k| codes[k]));
        for ((v, src), &b) in values.iter_mut().zip(&samples).zip(&widths) {
            match code {
                Some(k) => v.extend_from_slice(&src[k * b..k * b + b]),
                None => v.resize(v.len() + b, 0),
            }
        }
    };
    let mut holder = |j: usize| {
        holds(tb[3 * j], tb[3 * j + 1]).then(|| {
            holder_k += 1;
            holder_k - 1
        })
    };
    put(&mut nodes, node_at(0, NONE, 0), holder(0));
    areas.push(t.areas[0]);
    // Slot of each node in file (breadth-first) order.
    let mut slot_of: Vec<u32> = Vec::with_capacity(n);
    slot_of.push(0);
    let mut next_file_index = 1usize;
    for i in 0..n {
        let pot = tr.u8()?;
        let exists = tr.u8()?;
        let fl = tr.u8()?;
        if exists & !pot != 0 {
            return Err(tr.err(format!("node {i}: children outside its potential mask")));
        }
        if fl & !3 != 0 || (fl & 1 == 0 && pot != 0) {
            return Err(tr.err(format!("node {i}: bad flags {fl:#x}")));
        }
        let s = slot_of[i];
        let depth = nodes[s as usize].depth;
        if exists != 0 && depth >= crate::tree::MAX_DEPTH {
            return Err(tr.err(format!("node {i}: children below the deepest level")));
        }
        if fl & 1 != 0 {
            let parent_area = areas[s as usize];
            for o in 0..8 {
                if pot & (1 << o) == 0 {
                    continue;
                }
                let q = area.u16()? as f32 / 65535.0;
                if exists & (1 << o) != 0 {
                    let j = next_file_index;
                    if j >= n {
                        return Err(tr.err(format!("node {i}: more children than the {n} nodes declared")));
                    }
                    next_file_index += 1;
                    slot_of.push(nodes.len() as u32);
                    let k = holder(j);
                    put(&mut nodes, node_at(j, s, depth + 1), k);
                } else {
                    let free = Node {
                        first_child: NONE,
                        parent: s,
                        potential: 0,
                        exists: 0,
                        depth: depth + 1,
                        flags: flag::FREE,
                    };
                    put(&mut nodes, free, None);
                }
                areas.push(q * parent_area);
            }
        }
        if slot_of.len() <= i + 1 && i + 1 < n {
            return Err(tr.err(format!("node {}: not reachable from the root (the tree is disconnected)", i + 1)));
        }
    }
    if next_file_index != n {
        return Err(tr.err(format!("the tree reaches {next_file_index} nodes but {n} are declared")));
    }
    tr.done()?;
    area.done()?;
    debug_assert_eq!(holder_k, h);
    debug_assert_eq!(nodes.len(), total);

    // Every sample must be a finite number.
    for (ch, src) in samples.iter().enumerate() {
        let ty = t.channels[ch].desc.ty;
        if let Some(k) = src.chunks_exact(widths[ch]).position(|v| !ty.stored_is_finite(v)) {
            return Err(sm.err(format!("channel {}: sample {k} is not a finite number", t.channels[ch].desc.name)));
        }
    }
    // Parents with all children present hold no sample: give them their first child's, so
    // that the in-memory tree has no uninitialized values.
    // (Breadth-first slots: parents come before children, so walk in reverse.)
    for &s in slot_of.iter().rev() {
        let node = nodes[s as usize];
        if node.exists != 0 && node.exists == node.potential {
            let (s, c) = (s as usize, node.slot_of(node.exists.trailing_zeros() as usize) as usize);
            for (v, &b) in values.iter_mut().zip(&widths) {
                v.copy_within(c * b..c * b + b, s * b);
            }
            normals[s] = normals[c];
        }
    }
    // Slots are breadth-first, so each depth is one run of them: where each starts.
    let mut level_starts = vec![0usize];
    for (s, w) in nodes.windows(2).enumerate() {
        if w[1].depth != w[0].depth {
            level_starts.push(s + 1);
        }
    }
    level_starts.push(nodes.len());
    t.set_slots(&nodes, &normals, &areas, &values);
    drop((nodes, normals, areas, values));
    t.live = n;

    // TAGS
    let mut tg = get(tag::TAGS, "TAGS")?;
    let tagged = tg.u32()? as usize;
    if tagged > n {
        return Err(tg.err(format!("{tagged} tagged nodes but only {n} nodes")));
    }
    for _ in 0..tagged {
        let idx = tg.u32()? as usize;
        if idx >= n {
            return Err(tg.err(format!("tagged node {idx} does not exist")));
        }
        let count = tg.u8()? as usize;
        if count == 0 || count >= crate::tree::MAX_SAMPLES_PER_NODE {
            return Err(tg.err(format!("node {idx}: {count} extra samples")));
        }
        let s = slot_of[idx];
        let mut list = Vec::with_capacity(count);
        for _ in 0..count {
            let code = tg.u8()?;
            let data = tg.take(rec)?.to_vec();
            let mut at = 0;
            for c in &t.channels {
                let b = c.desc.ty.bytes();
                if !c.desc.ty.stored_is_finite(&data[at..at + b]) {
                    return Err(
                        tg.err(format!("node {idx}: channel {}: an extra sample is not a finite number", c.desc.name))
                    );
                }
                at += b;
            }
            list.push(Extra::new(code, data));
        }
        if t.extras.insert(s, list).is_some() {
            return Err(tg.err(format!("node {idx} is tagged twice")));
        }
        t.nodes[s as usize].flags |= flag::EXTRAS;
    }
    tg.done()?;
    t.refresh_filtered_by_level(&level_starts);
    Ok(t)
}

/// Version 3 `AREA` (mode bits, 8-bit shares, 16-bit byte planes) rewritten as version 2's
/// (16-bit byte planes, each group's last share against what the others leave): an 8-bit
/// share q is the 16-bit share 257 q exactly, since q / 255 = 257 q / 65535. `tree` is TREE in
/// node order (potential, exists, flags), checked already; `groups` its split nodes with
/// potential children.
fn area_v3_to_v2(raw: &[u8], tree: &[u8], groups: usize) -> std::result::Result<Vec<u8>, String> {
    let mode_len = groups.div_ceil(8);
    if raw.len() < mode_len {
        return Err(format!("{} bytes, too few for the {groups} mode bits", raw.len()));
    }
    let (modes, rest) = raw.split_at(mode_len);
    let (mut coarse_bytes, mut fine_count) = (0usize, 0usize);
    let mut g = 0usize;
    for nb in tree.chunks_exact(3) {
        if nb[2] & 1 == 0 || nb[0] == 0 {
            continue;
        }
        let k = nb[0].count_ones() as usize;
        if modes[g / 8] >> (g % 8) & 1 != 0 {
            coarse_bytes += k - 1;
        } else {
            fine_count += k;
        }
        g += 1;
    }
    if g % 8 != 0 && modes[g / 8] >> (g % 8) != 0 {
        return Err("mode bits set past the last share group".into());
    }
    if rest.len() != coarse_bytes + 2 * fine_count {
        return Err(format!("{} bytes of shares, the mode bits imply {}", rest.len(), coarse_bytes + 2 * fine_count));
    }
    let (coarse, fine) = rest.split_at(coarse_bytes);
    let (fine_lo, fine_hi) = fine.split_at(fine_count);
    let shares: usize = tree.chunks_exact(3).filter(|nb| nb[2] & 1 != 0).map(|nb| nb[0].count_ones() as usize).sum();
    let mut out = vec![0u8; 2 * shares];
    let (lo, hi) = out.split_at_mut(shares);
    let (mut c, mut f, mut at, mut g) = (0usize, 0usize, 0usize, 0usize);
    for nb in tree.chunks_exact(3) {
        if nb[2] & 1 == 0 || nb[0] == 0 {
            continue;
        }
        let k = nb[0].count_ones() as usize;
        if modes[g / 8] >> (g % 8) & 1 != 0 {
            let q = &coarse[c..c + k - 1];
            let sum: u32 = q.iter().map(|&v| u32::from(v)).sum();
            if sum > 255 {
                return Err(format!("share group {g}: 8-bit shares add up to {sum}, over 255"));
            }
            // As version 2 codes them: the last share against what the others leave, which it
            // is, so its stored difference is 0.
            for (j, &v) in q.iter().enumerate() {
                let v = 257 * u16::from(v);
                lo[at + j] = v as u8;
                hi[at + j] = (v >> 8) as u8;
            }
            lo[at + k - 1] = 0;
            hi[at + k - 1] = 0;
            c += k - 1;
        } else {
            lo[at..at + k].copy_from_slice(&fine_lo[f..f + k]);
            hi[at..at + k].copy_from_slice(&fine_hi[f..f + k]);
            f += k;
        }
        at += k;
        g += 1;
    }
    Ok(out)
}
