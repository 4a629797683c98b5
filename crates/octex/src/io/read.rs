//! Reading `.otx` bytes, distrusting every one of them.

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::Vec3;

use super::{tag, MAGIC, MAX_SECTION_BYTES, VERSION};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::tree::{
    flag_bits as flag, normal, ChannelDesc, ChannelType, Extra, Limits, Node, Octex, Paged, PagedBytes, PagedMap,
    RootCube, NONE, PAGE,
};

/// Loads an `.otx` file (a regular file of at most [`super::MAX_OTX_FILE_BYTES`]).
///
/// # Errors
/// [`Error::Io`] if it cannot be read or is not a regular file, [`Error::Format`] (with the byte offset) if it is not
/// a valid `.otx`: wrong magic, newer version, checksum mismatch, truncation, inconsistent
/// counts.
pub fn load(path: &Path) -> Result<Octex> {
    let bytes = super::read_file_bounded(path, super::MAX_OTX_FILE_BYTES)?;
    from_bytes(&bytes, path)
}

/// Loads an `.otx` file made for `mesh`.
///
/// # Errors
/// As [`load`], and [`Error::MeshMismatch`] when the file was made for another mesh, unless
/// `force` is set (then the octex is rebound to this mesh).
pub fn load_for(path: &Path, mesh: &Mesh, force: bool) -> Result<Octex> {
    let mut t = load(path)?;
    if force {
        t.set_mesh_fingerprint(mesh.fingerprint());
    }
    check_mesh(&t, mesh)?;
    Ok(t)
}

/// Checks that `octex` was made for `mesh` (their fingerprints agree).
///
/// # Errors
/// [`Error::MeshMismatch`] otherwise.
pub fn check_mesh(octex: &Octex, mesh: &Mesh) -> Result<()> {
    let found = mesh.fingerprint();
    if octex.mesh_fingerprint() != found {
        return Err(Error::MeshMismatch { expected: octex.mesh_fingerprint(), found });
    }
    Ok(())
}

pub(super) struct Cursor<'a> {
    pub(super) data: &'a [u8],
    pub(super) pos: usize,
    /// Offset of `data` in the file, for messages.
    pub(super) base: u64,
    pub(super) path: &'a Path,
    pub(super) what: &'static str,
}

impl<'a> Cursor<'a> {
    pub(super) fn err(&self, reason: impl Into<String>) -> Error {
        Error::format(self.path, self.base + self.pos as u64, format!("{}: {}", self.what, reason.into()))
    }
    pub(super) fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        if self.data.len() - self.pos < n {
            return Err(self.err("unexpected end of data"));
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    pub(super) fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }
    pub(super) fn u16(&mut self) -> Result<u16> {
        Ok(u16::from_le_bytes(self.take(2)?.try_into().expect("2 bytes")))
    }
    pub(super) fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    pub(super) fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
    pub(super) fn f32(&mut self) -> Result<f32> {
        Ok(f32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    pub(super) fn finite(&mut self, what: &str) -> Result<f32> {
        let v = self.f32()?;
        if !v.is_finite() {
            return Err(self.err(format!("{what} is not a finite number")));
        }
        Ok(v)
    }
    pub(super) fn done(&self) -> Result<()> {
        if self.pos != self.data.len() {
            return Err(self.err(format!("{} unexpected bytes at the end", self.data.len() - self.pos)));
        }
        Ok(())
    }
}

/// Parses `.otx` bytes; `path` is only used in messages. The tree may use at most the
/// memory budget ([`crate::memory::max_memory`]; see [`from_bytes_with_budget`]).
///
/// # Errors
/// See [`load`].
pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Octex> {
    from_bytes_with_budget(bytes, path, crate::memory::max_memory())
}

/// Default memory budget of a loaded tree: the default memory budget
/// ([`crate::memory::DEFAULT_MAX_MEMORY`], 2 GiB), enough for a tree at the default node
/// limit ([`crate::tree::DEFAULT_MAX_NODES`]) with several colour channels.
pub const MAX_LOAD_TREE_BYTES: u64 = crate::memory::DEFAULT_MAX_MEMORY;

/// zstd's largest possible expansion: an RLE block regenerates at most 128 KiB
/// (`ZSTD_BLOCKSIZE_MAX`) from 4 bytes (3 of block header, 1 of value). A section that
/// claims more than this times its stored size cannot be genuine, and is refused before any
/// decompression.
pub const ZSTD_MAX_RATIO: u64 = (128 << 10) / 4;

/// Loads an `.otx` file whose tree may use at most `budget` bytes of memory.
///
/// # Errors
/// As [`load`], and [`Error::OutOfMemory`] when the tree the file describes would need more
/// than `budget` bytes.
pub fn load_with_budget(path: &Path, budget: u64) -> Result<Octex> {
    let bytes = super::read_file_bounded(path, super::MAX_OTX_FILE_BYTES)?;
    from_bytes_with_budget(&bytes, path, budget)
}

/// One section as its header describes it; nothing decompressed yet.
pub(super) struct Section<'a> {
    pub(super) tag: [u8; 4],
    /// Offset of the section header.
    pub(super) header: usize,
    /// Offset of the stored bytes.
    pub(super) body: usize,
    pub(super) codec: u8,
    pub(super) raw_len: u64,
    pub(super) stored: &'a [u8],
}

/// What the counts read so far imply about a section's uncompressed size.
#[derive(Clone, Copy)]
pub(super) enum Expect {
    Exactly(u64),
    AtMost(u64),
}

/// Checks `s`'s declared size against `expect` and the most zstd can expand its stored
/// bytes, then decompresses it into a buffer that grows only with what really comes out and
/// never past the declared size.
pub(super) fn decompress(s: &Section<'_>, expect: Expect, path: &Path) -> Result<Vec<u8>> {
    let name = tag_name(&s.tag);
    let fe = |off: usize, r: String| Error::format(path, off as u64, r);
    match expect {
        Expect::Exactly(n) if s.raw_len != n => {
            return Err(fe(
                s.header + 8,
                format!("section {name} claims {} bytes uncompressed, the counts imply {n}", s.raw_len),
            ))
        }
        Expect::AtMost(n) if s.raw_len > n => {
            return Err(fe(
                s.header + 8,
                format!("section {name} claims {} bytes uncompressed, the counts allow at most {n}", s.raw_len),
            ))
        }
        _ => {}
    }
    match s.codec {
        0 => {
            if s.raw_len != s.stored.len() as u64 {
                return Err(fe(
                    s.header + 8,
                    format!(
                        "section {name}: stored uncompressed, but {} bytes claimed for {}",
                        s.raw_len,
                        s.stored.len()
                    ),
                ));
            }
            Ok(s.stored.to_vec())
        }
        1 => {
            let most = (s.stored.len() as u64).saturating_mul(ZSTD_MAX_RATIO);
            if s.raw_len > most {
                return Err(fe(
                    s.header + 8,
                    format!(
                        "section {name} claims {} bytes from {} compressed, more than zstd can expand to",
                        s.raw_len,
                        s.stored.len()
                    ),
                ));
            }
            let mut out = Vec::new();
            let dec = zstd::stream::read::Decoder::with_buffer(s.stored)
                .map_err(|e| fe(s.body, format!("section {name}: {e}")))?;
            dec.take(s.raw_len + 1)
                .read_to_end(&mut out)
                .map_err(|e| fe(s.body, format!("section {name}: bad compressed data: {e}")))?;
            if out.len() as u64 != s.raw_len {
                return Err(fe(
                    s.body,
                    format!("section {name}: {} bytes after decompression, header says {}", out.len(), s.raw_len),
                ));
            }
            Ok(out)
        }
        c => Err(fe(s.header + 4, format!("section {name}: unknown codec {c}"))),
    }
}

/// Bytes of the META section.
pub(super) const META_BYTES: u64 = 4 * 4 + 8 + 4 + 8 + 1 + 1 + 8 + 4;
/// Largest CHAN section: a count, then up to 65535 channels of a name length, a name of up to
/// 255 bytes, a type code and four defaults.
pub(super) const CHAN_MAX_BYTES: u64 = 2 + 65535 * (1 + 255 + 1 + 16);

/// Parses `.otx` bytes into a tree that may use at most `budget` bytes of memory (`path` is
/// only used in messages). Every section's declared size is checked against what the counts
/// before it imply, and against what zstd can expand its stored bytes to, before it is
/// decompressed, so no input makes the reader allocate more than a small multiple of
/// `budget` plus the file.
///
/// # Errors
/// As [`load`], and [`Error::OutOfMemory`] when the tree would need more than `budget` bytes.
pub fn from_bytes_with_budget(bytes: &[u8], path: &Path, budget: u64) -> Result<Octex> {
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
    let (node_count, rec, types, names) = {
        let mut m = cursor(&meta_raw, path, "META");
        m.take(16 + 8 + 4)?;
        let node_count = m.u64()?;
        let mut c = cursor(&chan_raw, path, "CHAN");
        let nch = c.u16()? as usize;
        let mut rec = 0u64;
        let (mut types, mut names) = (Vec::new(), Vec::new());
        for _ in 0..nch {
            let len = c.u8()? as usize;
            // (Checked to be UTF-8 where CHAN is read in full, below; here for TAGS' messages.)
            names.push(String::from_utf8_lossy(c.take(len)?).into_owned());
            let code = c.u8()?;
            let ty = ChannelType::from_code(code).ok_or_else(|| c.err(format!("unknown channel type code {code}")))?;
            rec += ty.bytes() as u64;
            types.push(ty);
            c.take(16)?;
        }
        (node_count, rec, types, names)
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
    let (tree_at, tree_raw) = unpack(tag::TREE, Expect::Exactly(node_count.saturating_mul(3)))?;
    let tree = TreePlanes::new(tree_raw, version);
    // Slots (live nodes and the free slots of absent potential children) and sample holders,
    // counted on all cores.
    let (slots, holders_count, groups) = {
        use rayon::prelude::*;
        let (pots, exists, flags) = tree.planes();
        let (slots, holders, groups, bad) = pots
            .par_chunks(TREE_TASK_NODES)
            .zip(exists.par_chunks(TREE_TASK_NODES))
            .zip(flags.par_chunks(TREE_TASK_NODES))
            .enumerate()
            .map(|(task, ((p, e), f))| {
                let (mut slots, mut holders, mut groups) = (0u64, 0u64, 0u64);
                for (k, ((&pot, &exists), &fl)) in p.iter().zip(e).zip(f).enumerate() {
                    if mask_error(pot, exists, fl).is_some() {
                        return (slots, holders, groups, Some(task * TREE_TASK_NODES + k));
                    }
                    if fl & 1 != 0 {
                        slots += pot.count_ones() as u64;
                        groups += (pot != 0) as u64;
                    }
                    holders += (exists == 0 || exists != pot) as u64;
                }
                (slots, holders, groups, None)
            })
            .reduce(|| (0, 0, 0, None), |a, b| (a.0 + b.0, a.1 + b.1, a.2 + b.2, a.3.into_iter().chain(b.3).min()));
        // The masks decide the sizes of AREA and SMPL: check them here, so that a bad mask is
        // reported as such (the first in the file) and not as a size mismatch further on.
        if let Some(i) = bad {
            let (pot, exists, fl) = tree.node(i);
            let r = mask_error(pot, exists, fl).expect("a bad mask");
            return Err(Error::format(path, (tree_at + 3 * i) as u64, format!("TREE: node {i}: {r}")));
        }
        (1 + slots, holders, groups)
    };
    if slots.saturating_mul(per_slot) > budget {
        return Err(over_budget(slots));
    }
    if slots > u32::MAX as u64 {
        return Err(Error::Limits(format!("{}: {slots} slots is more than a tree indexes", path.display())));
    }
    // The three remaining sections decompress at once (their sizes are known now), beside
    // the walk of TREE that places every node in its slot; errors are still reported in
    // file-format order.
    let most_extras = (crate::tree::MAX_SAMPLES_PER_NODE as u64 - 1) * (1 + rec);
    let (shape, (area_raw, (smpl_raw, tags_raw))) = rayon::join(
        || Shape::new(&tree),
        || {
            rayon::join(
                || {
                    let shares = 2 * (slots - 1);
                    // Version 3: one mode bit per share group, and 1 or 2 bytes per share.
                    unpack(
                        tag::AREA,
                        if version >= 3 {
                            Expect::AtMost(groups.div_ceil(8) + shares)
                        } else {
                            Expect::Exactly(shares)
                        },
                    )
                },
                || {
                    rayon::join(
                        || unpack(tag::SMPL, Expect::Exactly(holders_count * (rec + 1))),
                        || unpack(tag::TAGS, Expect::AtMost(4 + node_count.min(holders_count) * (4 + 1 + most_extras))),
                    )
                },
            )
        },
    );
    let (area_raw, smpl_raw, tags_raw) = (area_raw?, smpl_raw?, tags_raw?);
    let h = holders_count as usize;
    let (smpl_at, mut smpl) = smpl_raw;
    if smpl.len() != h * (rec as usize + 1) {
        return Err(fe(
            smpl_at,
            format!("SMPL: {} bytes for {h} samples (expected {})", smpl.len(), h * (rec as usize + 1)),
        ));
    }
    // Each slot's area, from the shares of its parent's (they come in slot order, every
    // split node's potential children in octant order), beside the samples' decoding.
    let total = slots as usize;
    // (The slot pages but the areas' are built there too, when TREE's walk went through and
    // every sample is finite; any error is still reported in file-format order below.)
    let widths: Vec<usize> = types.iter().map(|ty| ty.bytes()).collect();
    // TAGS is parsed beside them too (its errors reported in their place, after SMPL's).
    let ((areas, tags), (bad_sample, pages)) = rayon::join(
        || {
            let tags = match &shape {
                Ok(shape) => parse_tags(&tags_raw, path, node_count as usize, &shape.slot_of, &types, &names),
                Err(_) => Ok(Vec::new()),
            };
            (
                decode_areas(
                    version,
                    &area_raw.1,
                    &tree,
                    shape.as_ref().ok(),
                    root_area_of(&meta_raw.1),
                    total,
                    groups as usize,
                ),
                tags,
            )
        },
        || {
            let bad = decode_samples(&mut smpl, &types, h, version);
            let pages = match (&shape, bad) {
                (Ok(shape), None) => {
                    let (planes, codes) = smpl.split_at(h * rec as usize);
                    Some(SlotPages::build(&tree, shape, planes, codes, &widths, total))
                }
                _ => None,
            };
            (bad, pages)
        },
    );
    let areas = areas.map_err(|r| Error::format(path, area_raw.0 as u64, format!("AREA: {r}")))?;
    drop(area_raw);

    // META
    let mut m = cursor(&meta_raw, path, "META");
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
    let mut c = cursor(&chan_raw, path, "CHAN");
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

    let n = node_count as usize;
    let mut t = Octex::with_root(RootCube { origin, size }, root_area, fingerprint, channels)
        .map_err(|e| Error::format(path, 0, format!("CHAN: {e}")))?;
    t.set_limits(Limits { max_depth, max_nodes: max_nodes.min(usize::MAX as u64) as usize, frozen });
    t.set_normal_threshold_deg(threshold);

    // TREE: where the walk beside the decompression stopped, if it did.
    let mut shape = shape.map_err(|(at, r)| Error::format(path, (tree_at + at) as u64, format!("TREE: {r}")))?;

    // SMPL: every sample must be a finite number.
    if let Some((ch, k)) = bad_sample {
        return Err(fe(
            smpl_at + smpl.len(),
            format!("SMPL: channel {}: sample {k} is not a finite number", t.channels[ch].desc.name),
        ));
    }
    let codes = &smpl[h * rec as usize..];
    // (Built beside AREA's decoding whenever the walk and the samples were fine, as they are
    // here.)
    let pages =
        pages.unwrap_or_else(|| SlotPages::build(&tree, &shape, &smpl[..h * rec as usize], codes, &widths, total));
    pages.install(&mut t, areas, total);
    t.live = n;
    // The slots whose filtered samples or directions need computing: parents, and (below)
    // nodes with extras. (A leaf's direction with one sample is its sample's code, set with
    // the pages: the facings of a loaded tree are untagged.)
    let mut todo = std::mem::take(&mut shape.parents);
    drop(std::mem::take(&mut shape.slot_of));

    // TAGS (parsed beside AREA's decoding, above)
    let tags = tags?;
    let mut extras: Vec<u32> = tags.iter().map(|&(s, _)| s).collect();
    for (s, list) in tags {
        t.extras.insert(s, list);
        t.nodes[s as usize].flags |= flag::EXTRAS;
    }
    if !extras.is_empty() {
        extras.sort_unstable();
        todo = merge_sorted(todo, &extras);
    }
    t.refresh_filtered_loaded(&shape.level_slots, &todo);
    Ok(t)
}

/// The normal-tagged extra samples of TAGS, each list with its node's slot (`slot_of`, by
/// file index of the `n` nodes), in file order; errors as a reader of the section from the
/// start meets them (`names` and `types`: the channels', for the messages and the records).
fn parse_tags(
    tags_raw: &(usize, Vec<u8>),
    path: &Path,
    n: usize,
    slot_of: &[u32],
    types: &[ChannelType],
    names: &[String],
) -> Result<Vec<(u32, Vec<Extra>)>> {
    let mut tg = cursor(tags_raw, path, "TAGS");
    let tagged = tg.u32()? as usize;
    if tagged > n {
        return Err(tg.err(format!("{tagged} tagged nodes but only {n} nodes")));
    }
    let rec: usize = types.iter().map(|ty| ty.bytes()).sum();
    // (Each tagged node takes at least 6 + rec bytes: room for no more than the section holds.)
    let room = tagged.min(tags_raw.1.len() / (6 + rec));
    let mut out = Vec::with_capacity(room);
    let mut seen = std::collections::HashSet::with_capacity(room);
    for _ in 0..tagged {
        let idx = tg.u32()? as usize;
        if idx >= n {
            return Err(tg.err(format!("tagged node {idx} does not exist")));
        }
        let count = tg.u8()? as usize;
        if count == 0 || count >= crate::tree::MAX_SAMPLES_PER_NODE {
            return Err(tg.err(format!("node {idx}: {count} extra samples")));
        }
        let mut list = Vec::with_capacity(count);
        for _ in 0..count {
            let code = tg.u8()?;
            let data = tg.take(rec)?.to_vec();
            let mut at = 0;
            for (ty, name) in types.iter().zip(names) {
                let b = ty.bytes();
                if !ty.stored_is_finite(&data[at..at + b]) {
                    return Err(tg.err(format!("node {idx}: channel {name}: an extra sample is not a finite number")));
                }
                at += b;
            }
            list.push(Extra::new(code, data));
        }
        if !seen.insert(idx) {
            return Err(tg.err(format!("node {idx} is tagged twice")));
        }
        out.push((slot_of[idx], list));
    }
    tg.done()?;
    Ok(out)
}

/// The union of `a` and `b` (`b` sorted, without repeats) in increasing order, without
/// repeats: a merge when `a` is sorted too (a loaded tree's slots rise with its nodes'
/// breadth-first order), else a sort of both.
fn merge_sorted(mut a: Vec<u32>, b: &[u32]) -> Vec<u32> {
    if !a.windows(2).all(|w| w[0] < w[1]) {
        a.extend_from_slice(b);
        a.sort_unstable();
        a.dedup();
        return a;
    }
    let mut out = Vec::with_capacity(a.len() + b.len());
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        let (x, y) = (a[i], b[j]);
        out.push(x.min(y));
        i += (x <= y) as usize;
        j += (y <= x) as usize;
    }
    out.extend_from_slice(&a[i..]);
    out.extend_from_slice(&b[j..]);
    out
}

/// Nodes per task of the passes over TREE's planes on all cores.
const TREE_TASK_NODES: usize = 1 << 16;

/// What is wrong with a node's masks on their own, if anything: children outside the
/// potential mask, undefined flags, or potential children of a node that is not split.
fn mask_error(pot: u8, exists: u8, fl: u8) -> Option<String> {
    if exists & !pot != 0 {
        return Some("children outside its potential mask".into());
    }
    if fl & !3 != 0 || (fl & 1 == 0 && pot != 0) {
        return Some(format!("bad flags {fl:#x}"));
    }
    None
}

/// TREE as three byte planes, whatever the version stored: potential masks, children masks,
/// flags (the split bit as is).
struct TreePlanes {
    /// `potential`, then `children`, then `flags`, N bytes each.
    bytes: Vec<u8>,
    n: usize,
}

impl TreePlanes {
    /// From TREE's raw bytes (exactly 3 N): version 1's node records, version 2's planes with
    /// `children XOR potential`, version 3's with the split bit XOR `potential != 0` too.
    fn new(mut raw: Vec<u8>, version: u32) -> TreePlanes {
        let n = raw.len() / 3;
        if version < 2 {
            raw = samples_to_planes(&raw, 3);
        } else {
            use rayon::prelude::*;
            let (pot, rest) = raw.split_at_mut(n);
            let (exists, fl) = rest.split_at_mut(n);
            pot.par_chunks(TREE_TASK_NODES)
                .zip(exists.par_chunks_mut(TREE_TASK_NODES))
                .zip(fl.par_chunks_mut(TREE_TASK_NODES))
                .for_each(|((pot, exists), fl)| {
                    for ((p, e), f) in pot.iter().zip(exists.iter_mut()).zip(fl.iter_mut()) {
                        *e ^= *p;
                        if version >= 3 {
                            *f ^= (*p != 0) as u8;
                        }
                    }
                });
        }
        TreePlanes { bytes: raw, n }
    }

    /// The potential masks, children masks and flags, N each.
    fn planes(&self) -> (&[u8], &[u8], &[u8]) {
        let (pot, rest) = self.bytes.split_at(self.n);
        let (exists, fl) = rest.split_at(self.n);
        (pot, exists, fl)
    }

    fn len(&self) -> usize {
        self.n
    }

    /// (potential, children, flags) of node `i`.
    #[inline(always)]
    fn node(&self, i: usize) -> (u8, u8, u8) {
        (self.bytes[i], self.bytes[self.n + i], self.bytes[2 * self.n + i])
    }

    /// The size of node `i`'s block of child slots: its potential children if split.
    #[inline(always)]
    fn group(&self, i: usize) -> usize {
        let (pot, _, fl) = self.node(i);
        if fl & 1 != 0 {
            pot.count_ones() as usize
        } else {
            0
        }
    }
}

/// `data`, records of `width` bytes, as byte planes (version 1's layouts read as version 2's).
fn samples_to_planes(data: &[u8], width: usize) -> Vec<u8> {
    let n = data.len() / width.max(1);
    let mut out = vec![0u8; n * width];
    for (k, rec) in data.chunks_exact(width).enumerate() {
        for (j, &b) in rec.iter().enumerate() {
            out[j * n + k] = b;
        }
    }
    out
}

/// The root's surface area as META stores it (bytes 46..50; checked when META is parsed).
fn root_area_of(meta: &[u8]) -> f32 {
    f32::from_le_bytes(meta[46..50].try_into().expect("META is 50 bytes"))
}

/// Every slot's surface area from AREA's shares, for each version's layout: a slot's share of
/// its parent's area times that area, down from the root's (`root_area`); `total` slots,
/// `groups` split nodes with potential children. Without `shape` (TREE's walk failed, which
/// is reported after AREA's errors) AREA is only checked. Version 3's errors name what is
/// wrong (the caller adds the offset). The areas are written straight into the tree's pages
/// ([`PAGE`] slots each, zero past `total`; none without `shape`).
fn decode_areas(
    version: u32,
    raw: &[u8],
    tree: &TreePlanes,
    shape: Option<&Shape>,
    root_area: f32,
    total: usize,
    groups: usize,
) -> std::result::Result<Vec<Arc<[f32]>>, String> {
    let count = if shape.is_some() { total.div_ceil(PAGE) } else { 0 };
    let mut pages: Vec<Arc<[f32]>> = (0..count).map(|_| std::iter::repeat_n(0.0f32, PAGE).collect()).collect();
    let mut areas = SlotsMut(pages.iter_mut().map(|p| Arc::get_mut(p).expect("new")).collect());
    if shape.is_some() && total > 0 {
        areas.set(0, root_area);
    }
    decode_areas_into(version, raw, tree, shape, &mut areas, total, groups)?;
    Ok(pages)
}

/// Fresh pages (each [`PAGE`] slots), written by slot index.
struct SlotsMut<'a, T>(Vec<&'a mut [T]>);

impl<T: Copy> SlotsMut<'_, T> {
    #[inline(always)]
    fn get(&self, s: usize) -> T {
        self.0[s / PAGE][s % PAGE]
    }

    #[inline(always)]
    fn set(&mut self, s: usize, v: T) {
        self.0[s / PAGE][s % PAGE] = v;
    }
}

/// [`decode_areas`]' walk over AREA, into `areas` (written only with `shape`).
fn decode_areas_into(
    version: u32,
    raw: &[u8],
    tree: &TreePlanes,
    shape: Option<&Shape>,
    areas: &mut SlotsMut<'_, f32>,
    total: usize,
    groups: usize,
) -> std::result::Result<(), String> {
    // Node i's children: each share of its area (16 bits), the last one as stored against
    // what the others leave (mod 2^16) from version 2 on.
    let mut put = |i: usize, first: usize, q: &mut [u16]| {
        let k = q.len();
        if version >= 2 {
            let pred = super::predicted_last_share(q[..k - 1].iter().copied());
            q[k - 1] = q[k - 1].wrapping_add(pred);
        }
        if let Some(sh) = shape {
            let parent = areas.get(sh.slot_of[i] as usize);
            for (r, &v) in q.iter().enumerate() {
                areas.set(first + r, v as f32 / 65535.0 * parent);
            }
        }
    };
    let shares = total - 1;
    let mut q = [0u16; 8];
    if version < 3 {
        // Version 1: the u16 shares one after the other; version 2: as two byte planes.
        let at16 = |at: usize| {
            if version < 2 {
                u16::from_le_bytes([raw[2 * at], raw[2 * at + 1]])
            } else {
                u16::from_le_bytes([raw[at], raw[shares + at]])
            }
        };
        let mut at = 0;
        for i in 0..tree.len() {
            let k = tree.group(i);
            if k == 0 {
                continue;
            }
            for (r, v) in q[..k].iter_mut().enumerate() {
                *v = at16(at + r);
            }
            put(i, 1 + at, &mut q[..k]);
            at += k;
        }
        return Ok(());
    }
    // Version 3: mode bits, then coarse groups' 8-bit shares, then fine groups' 16-bit planes.
    let mode_len = groups.div_ceil(8);
    if raw.len() < mode_len {
        return Err(format!("{} bytes, too few for the {groups} mode bits", raw.len()));
    }
    let (modes, rest) = raw.split_at(mode_len);
    let coarse = |g: usize| modes[g / 8] >> (g % 8) & 1 != 0;
    let (mut coarse_bytes, mut fine_count, mut g) = (0usize, 0usize, 0usize);
    for i in 0..tree.len() {
        let k = tree.group(i);
        if k == 0 {
            continue;
        }
        if coarse(g) {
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
    let (eight, fine) = rest.split_at(coarse_bytes);
    let (fine_lo, fine_hi) = fine.split_at(fine_count);
    let (mut c, mut f, mut g, mut first) = (0usize, 0usize, 0usize, 1usize);
    for i in 0..tree.len() {
        let k = tree.group(i);
        if k == 0 {
            continue;
        }
        if coarse(g) {
            let e = &eight[c..c + k - 1];
            let sum: u32 = e.iter().map(|&v| u32::from(v)).sum();
            if sum > 255 {
                return Err(format!("share group {g}: 8-bit shares add up to {sum}, over 255"));
            }
            // An 8-bit share v is the 16-bit share 257 v; the last is what the others leave.
            for (x, &v) in q.iter_mut().zip(e) {
                *x = 257 * u16::from(v);
            }
            q[k - 1] = 0;
            c += k - 1;
        } else {
            for r in 0..k {
                q[r] = u16::from_le_bytes([fine_lo[f + r], fine_hi[f + r]]);
            }
            f += k;
        }
        put(i, first, &mut q[..k]);
        first += k;
        g += 1;
    }
    Ok(())
}

/// SMPL's samples made ready in place: each channel's as byte planes (byte k of every sample
/// together; version 1's records rearranged), the differences undone (a running sum down
/// each plane, planes on all cores). Returns the first sample that is not a finite number,
/// as (channel, sample index), if any.
fn decode_samples(smpl: &mut [u8], types: &[ChannelType], h: usize, version: u32) -> Option<(usize, usize)> {
    use rayon::prelude::*;
    let rec: usize = types.iter().map(|ty| ty.bytes()).sum();
    if version < 2 {
        let mut at = 0;
        for ty in types {
            let b = ty.bytes();
            let planes = samples_to_planes(&smpl[at..at + h * b], b);
            smpl[at..at + h * b].copy_from_slice(&planes);
            at += h * b;
        }
    }
    smpl[..h * rec].par_chunks_mut(h.max(1)).for_each(|plane| {
        let mut sum = 0u8;
        for b in plane {
            sum = sum.wrapping_add(*b);
            *b = sum;
        }
    });
    let mut at = 0;
    for (ch, &ty) in types.iter().enumerate() {
        let b = ty.bytes();
        let mine = &smpl[at..at + h * b];
        // (8-bit samples are always finite.)
        if matches!(ty, ChannelType::Rgb16f | ChannelType::Rgba16f | ChannelType::F32) {
            let mut one = [0u8; 16];
            let bad = (0..h).position(|k| {
                for j in 0..b {
                    one[j] = mine[j * h + k];
                }
                !ty.stored_is_finite(&one[..b])
            });
            if let Some(k) = bad {
                return Some((ch, k));
            }
        }
        at += h * b;
    }
    None
}

/// Nodes between two of [`Shape`]'s checkpoints of the running block and child counts:
/// trades the checkpoints' memory (8 bytes per `SHAPE_STEP` nodes, where a count per node
/// was 8 bytes a node: 84 MB on the baked spider, allocated, faulted in and written on every
/// load) against the masks a lookup between checkpoints adds up (at most `SHAPE_STEP`, once
/// per page built).
const SHAPE_STEP: usize = 256;

/// Where TREE puts every node: the arrays the slot pages are built from, in file
/// (breadth-first) order of nodes.
struct Shape {
    /// First slot of node `m * SHAPE_STEP`'s block of children, for each `m * SHAPE_STEP`
    /// below N: node i's is this plus the potential children of the split nodes from the
    /// checkpoint to i.
    first_at: Vec<u32>,
    /// File index of node `m * SHAPE_STEP`'s first existing child (then, as above, adding
    /// the children of the nodes from the checkpoint on).
    child_at: Vec<u32>,
    /// Slot of node i.
    slot_of: Vec<u32>,
    /// Index (in SMPL's order) of the sample node i's slot holds: its own, or for a parent
    /// with every potential child present (which holds none), its first child's.
    src: Vec<u32>,
    /// File index of the first node of each depth, then N.
    level_nodes: Vec<usize>,
    /// The slots of the nodes with children, ascending.
    parents: Vec<u32>,
    /// First slot of each depth, then the slot count (free slots one depth below the
    /// deepest node may make a last depth of free slots alone).
    level_slots: Vec<usize>,
}

impl Shape {
    /// Walks TREE's masks (already checked: children within potential, valid flags) in
    /// breadth-first order. Errors: (offset in TREE, reason), as a reader of the node records
    /// one after the other would meet them.
    fn new(tree: &TreePlanes) -> std::result::Result<Shape, (usize, String)> {
        let n = tree.len();
        let mut first_at = Vec::with_capacity(n.div_ceil(SHAPE_STEP));
        let mut child_at = Vec::with_capacity(n.div_ceil(SHAPE_STEP));
        let mut slot_of = Vec::with_capacity(n);
        let mut src = Vec::with_capacity(n);
        let mut level_nodes = vec![0usize];
        let mut level_slots = vec![0usize, 1];
        let mut parents = Vec::new();
        slot_of.push(0u32);
        let (mut next_slot, mut next_node, mut holders) = (1u32, 1usize, 0u32);
        let (mut depth, mut level_end) = (0u8, 1usize);
        let (pots, exists_of, flags) = tree.planes();
        for (i, ((&pot, &exists), &fl)) in pots.iter().zip(exists_of).zip(flags).enumerate() {
            if i == level_end {
                depth += 1;
                level_end = next_node;
                level_nodes.push(i);
                level_slots.push(next_slot as usize);
            }
            if i % SHAPE_STEP == 0 {
                first_at.push(next_slot);
                child_at.push(next_node as u32);
            }
            let err = |r: String| (3 * (i + 1), r);
            if exists != 0 && depth >= crate::tree::MAX_DEPTH {
                return Err(err(format!("node {i}: children below the deepest level")));
            }
            if exists != 0 {
                parents.push(slot_of[i]);
            }
            if fl & 1 != 0 {
                if next_node + exists.count_ones() as usize > n {
                    return Err(err(format!("node {i}: more children than the {n} nodes declared")));
                }
                let mut e = exists;
                while e != 0 {
                    let below = (1u8 << e.trailing_zeros()) - 1;
                    slot_of.push(next_slot + (pot & below).count_ones());
                    e &= e - 1;
                }
                next_node += exists.count_ones() as usize;
                next_slot += pot.count_ones();
            }
            src.push(if exists == 0 || exists != pot {
                holders += 1;
                holders - 1
            } else {
                NONE
            });
            if next_node <= i + 1 && i + 1 < n {
                return Err(err(format!("node {}: not reachable from the root (the tree is disconnected)", i + 1)));
            }
        }
        if next_node != n {
            return Err((3 * n, format!("the tree reaches {next_node} nodes but {n} are declared")));
        }
        level_nodes.push(n);
        level_slots.push(next_slot as usize);
        // A parent with all its children holds its first child's sample (breadth-first:
        // children after parents, so walk back, node j's first child counted down from N).
        let mut child = n;
        for j in (0..n).rev() {
            child -= tree.node(j).1.count_ones() as usize;
            if src[j] == NONE {
                src[j] = src[child];
            }
        }
        Ok(Shape { first_at, child_at, slot_of, src, level_nodes, parents, level_slots })
    }

    /// Node i's first child slot and first existing child's file index (`i` below N), from the
    /// checkpoint at or before it.
    fn starts(&self, tree: &TreePlanes, i: usize) -> (usize, usize) {
        let m = i / SHAPE_STEP;
        let (mut first, mut child) = (self.first_at[m] as usize, self.child_at[m] as usize);
        for x in m * SHAPE_STEP..i {
            first += tree.group(x);
            child += tree.node(x).1.count_ones() as usize;
        }
        (first, child)
    }

    /// The last node (of N > 0) whose block of child slots starts at slot `lo` or before, with
    /// its [`Shape::starts`].
    fn node_at_slot(&self, tree: &TreePlanes, lo: usize) -> (usize, usize, usize) {
        let n = tree.len();
        let m = self.first_at.partition_point(|&f| f as usize <= lo).max(1) - 1;
        let mut i = m * SHAPE_STEP;
        let (mut first, mut child) = (self.first_at[m] as usize, self.child_at[m] as usize);
        while i + 1 < n && first + tree.group(i) <= lo {
            first += tree.group(i);
            child += tree.node(i).1.count_ones() as usize;
            i += 1;
        }
        (i, first, child)
    }
}

/// One page of each per-slot array, built by one task.
struct SlotPage {
    nodes: Arc<[Node]>,
    normals: Arc<[u8]>,
    dirs: Arc<[u8]>,
    values: Vec<Arc<[u8]>>,
    filtered: Vec<Arc<[u8]>>,
}

/// Every per-slot array of the loaded tree, page by page.
struct SlotPages(Vec<SlotPage>);

impl SlotPages {
    /// Builds every page of the tree's arrays, pages in parallel: nodes, normal codes, areas,
    /// directions (a leaf's its sample's code, as [`Octex::directions_of`] gives a leaf with
    /// one sample and no facing; others untagged until [`Octex::refresh_filtered_loaded`]),
    /// each channel's samples (free slots zero) and filtered samples
    /// (a leaf's is its sample, as [`Octex::compute_filtered`] gives a lone sample back bit
    /// for bit; parents and free slots zero until [`Octex::refresh_filtered_loaded`]).
    fn build(
        tree: &TreePlanes,
        shape: &Shape,
        planes: &[u8],
        codes: &[u8],
        widths: &[usize],
        total: usize,
    ) -> SlotPages {
        use rayon::prelude::*;
        let h = codes.len();
        let mut offsets = Vec::with_capacity(widths.len());
        let mut at = 0;
        for &b in widths {
            offsets.push(at);
            at += h * b;
        }
        let untagged_page: Option<Arc<[u8]>> = (total >= PAGE).then(|| Arc::from(vec![normal::UNTAGGED; PAGE]));
        let pages = (0..total.div_ceil(PAGE))
            .into_par_iter()
            .map(|p| {
                let (s0, s1) = (p * PAGE, ((p + 1) * PAGE).min(total));
                // (file index or NONE for a free slot, parent slot, depth) of each slot.
                let mut desc = vec![(NONE, NONE, 0u8); s1 - s0];
                let mut lo = s0;
                if s0 == 0 {
                    desc[0] = (0, NONE, 0);
                    lo = 1;
                }
                let n = tree.len();
                if lo < s1 {
                    // The node whose block holds slot `lo`: the last whose block starts there or
                    // before; then each node's block start and first child, counted on.
                    let (mut i, mut first, mut child) = shape.node_at_slot(tree, lo);
                    let mut d = shape.level_nodes.partition_point(|&st| st <= i) - 1;
                    while i < n && first < s1 {
                        while shape.level_nodes[d + 1] <= i {
                            d += 1;
                        }
                        let (pot, exists, fl) = tree.node(i);
                        if fl & 1 != 0 {
                            let (parent, child) = (shape.slot_of[i], child as u32);
                            let mut rest = pot;
                            while rest != 0 {
                                let bit = rest & rest.wrapping_neg();
                                rest &= rest - 1;
                                let s = first + (pot & (bit - 1)).count_ones() as usize;
                                if s >= s1 {
                                    break;
                                }
                                if s >= lo {
                                    let j = if exists & bit != 0 {
                                        child + (exists & (bit - 1)).count_ones()
                                    } else {
                                        NONE
                                    };
                                    desc[s - s0] = (j, parent, d as u8 + 1);
                                }
                            }
                        }
                        first += tree.group(i);
                        child += exists.count_ones() as usize;
                        i += 1;
                    }
                }
                // (The page's nodes come in file order: their first child slots are counted
                // on from the first one's.)
                let mut at: Option<(usize, usize)> = None;
                let node_of = |&(j, parent, depth): &(u32, u32, u8)| {
                    if j == NONE {
                        return Node { first_child: NONE, parent, potential: 0, exists: 0, depth, flags: flag::FREE };
                    }
                    let (pot, exists, fl) = tree.node(j as usize);
                    let split = fl & 1 != 0;
                    let first_child = if split && pot != 0 {
                        let j = j as usize;
                        let (mut x, mut first) = match at {
                            Some((x, first)) if x <= j => (x, first),
                            _ => (j, shape.starts(tree, j).0),
                        };
                        while x < j {
                            first += tree.group(x);
                            x += 1;
                        }
                        at = Some((x, first));
                        first as u32
                    } else {
                        NONE
                    };
                    Node {
                        first_child,
                        parent,
                        potential: if split { pot } else { 0 },
                        exists: if split { exists } else { 0 },
                        depth,
                        flags: if fl & 2 != 0 { flag::MIXED } else { 0 } | if split { flag::SPLIT } else { 0 },
                    }
                };
                let pad = PAGE - desc.len();
                let nodes: Arc<[Node]> =
                    desc.iter().map(node_of).chain(std::iter::repeat_n(Node::default(), pad)).collect();
                let normals: Arc<[u8]> = desc
                    .iter()
                    .map(|&(j, _, _)| if j == NONE { normal::UNTAGGED } else { codes[shape.src[j as usize] as usize] })
                    .chain(std::iter::repeat_n(0, pad))
                    .collect();
                // (Every full page of directions without a tagged leaf is the same: one page,
                // shared copy-on-write.)
                let leaf_code = |&(j, _, _): &(u32, u32, u8)| {
                    if j == NONE || tree.node(j as usize).1 != 0 {
                        normal::UNTAGGED
                    } else {
                        codes[shape.src[j as usize] as usize]
                    }
                };
                let tagged_leaf = desc.iter().any(|d| leaf_code(d) != normal::UNTAGGED);
                let dirs: Arc<[u8]> = match &untagged_page {
                    Some(page) if pad == 0 && !tagged_leaf => Arc::clone(page),
                    _ => desc.iter().map(leaf_code).chain(std::iter::repeat_n(0, pad)).collect(),
                };
                let (mut values, mut filtered) = (Vec::new(), Vec::new());
                for (&b, &off) in widths.iter().zip(&offsets) {
                    let mine = &planes[off..off + h * b];
                    // (Made zeroed in place and written through the one reference: no copy.)
                    let mut v: Arc<[u8]> = std::iter::repeat_n(0u8, PAGE * b).collect();
                    let mut f: Arc<[u8]> = std::iter::repeat_n(0u8, PAGE * b).collect();
                    let (vm, fm) = (Arc::get_mut(&mut v).expect("new"), Arc::get_mut(&mut f).expect("new"));
                    let plane: Vec<&[u8]> = mine.chunks_exact(h.max(1)).collect();
                    for ((&(j, _, _), v), f) in desc.iter().zip(vm.chunks_exact_mut(b)).zip(fm.chunks_exact_mut(b)) {
                        if j == NONE {
                            continue;
                        }
                        let at = shape.src[j as usize] as usize;
                        for (x, p) in v.iter_mut().zip(&plane) {
                            *x = p[at];
                        }
                        if tree.node(j as usize).1 == 0 {
                            f.copy_from_slice(v);
                        }
                    }
                    values.push(v);
                    filtered.push(f);
                }
                SlotPage { nodes, normals, dirs, values, filtered }
            })
            .collect();
        SlotPages(pages)
    }

    /// Makes these pages the tree's slots (`total` of them), with no side records.
    fn install(self, t: &mut Octex, areas: Vec<Arc<[f32]>>, total: usize) {
        let count = self.0.len();
        let mut nodes = Vec::with_capacity(count);
        let mut normals = Vec::with_capacity(count);
        let mut dirs = Vec::with_capacity(count);
        let mut values: Vec<Vec<Arc<[u8]>>> = t.channels.iter().map(|_| Vec::with_capacity(count)).collect();
        let mut filtered: Vec<Vec<Arc<[u8]>>> = t.channels.iter().map(|_| Vec::with_capacity(count)).collect();
        for p in self.0 {
            nodes.push(p.nodes);
            normals.push(p.normals);
            dirs.push(p.dirs);
            for (c, v) in p.values.into_iter().enumerate() {
                values[c].push(v);
            }
            for (c, f) in p.filtered.into_iter().enumerate() {
                filtered[c].push(f);
            }
        }
        t.nodes = Paged::from_pages(nodes, total);
        t.normals = Paged::from_pages(normals, total);
        t.areas = Paged::from_pages(areas, total);
        // Facings are geometry, not stored: untagged (shared pages) until the tree meets its
        // surface again (`Octex::update_sample_areas`).
        // (Every full page the same one, shared copy-on-write; past `total`, zeros.)
        let untagged: Arc<[u8]> = Arc::from(vec![normal::UNTAGGED; PAGE]);
        let facings = (0..count)
            .map(|p| {
                let live = (total - p * PAGE).min(PAGE);
                if live == PAGE {
                    Arc::clone(&untagged)
                } else {
                    std::iter::repeat_n(normal::UNTAGGED, live).chain(std::iter::repeat_n(0, PAGE - live)).collect()
                }
            })
            .collect();
        t.facings = Paged::from_pages(facings, total);
        t.facings_known = total <= 1;
        t.first_facing = normal::UNTAGGED;
        t.facings_differ = false;
        t.dirs = Paged::from_pages(dirs, total);
        t.dir_filtered = PagedMap::new();
        for ((c, v), f) in t.channels.iter_mut().zip(values).zip(filtered) {
            let b = c.desc.ty.bytes();
            c.values = PagedBytes::from_pages(b, v, total);
            c.filtered = PagedBytes::from_pages(b, f, total);
        }
    }
}

pub(super) fn cursor<'a>((off, raw): &'a (usize, Vec<u8>), path: &'a Path, what: &'static str) -> Cursor<'a> {
    Cursor { data: raw, pos: 0, base: *off as u64, path, what }
}

pub(super) fn tag_name(t: &[u8; 4]) -> String {
    String::from_utf8_lossy(t).into_owned()
}

#[allow(dead_code)]
fn _path(p: &Path) -> PathBuf {
    p.to_path_buf()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// TREE's planes of a random breadth-first tree of about `want` nodes (flags: split bit
    /// only; children within potential; leaves below `MAX_DEPTH`).
    fn random_tree(want: usize, seed: u64) -> TreePlanes {
        let mut x = seed;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let (mut pot, mut exists, mut flags, mut depth) = (Vec::new(), Vec::new(), Vec::new(), vec![0u8]);
        let mut i = 0;
        while i < depth.len() {
            let r = next();
            // Unsplit leaves, split nodes without children, and split parents.
            // (Full parents near the root, so that the tree grows to its size.)
            let shallow = depth[i] < 3;
            let (p, e, f) = if depth[i] >= 12 || depth.len() >= want || (!shallow && r % 5 == 0) {
                (0u8, 0u8, 0u8)
            } else {
                let p = (r >> 8) as u8 | 1;
                let e = if shallow {
                    p
                } else if r % 7 == 0 {
                    0
                } else {
                    p & ((r >> 16) as u8 | (r >> 24) as u8)
                };
                (p, e, 1u8)
            };
            for _ in 0..e.count_ones() {
                depth.push(depth[i] + 1);
            }
            pot.push(p);
            exists.push(e);
            flags.push(f);
            i += 1;
        }
        let n = pot.len();
        TreePlanes { bytes: [pot, exists, flags].concat(), n }
    }

    /// The shape's checkpointed counts give every node's block start and first child, and
    /// every slot's node, as the running sums over every node (kept per node before) do.
    #[test]
    fn shape_checkpoints_give_the_running_counts() {
        for (want, seed) in [(1usize, 1u64), (300, 2), (5000, 3), (40_000, 4)] {
            let tree = random_tree(want, seed);
            let n = tree.len();
            let shape = Shape::new(&tree).unwrap();
            // The oracle: first slot and first child of every node, summed node by node.
            let (mut first_of, mut child_of) = (vec![1usize], vec![1usize]);
            for i in 0..n {
                first_of.push(first_of[i] + tree.group(i));
                child_of.push(child_of[i] + tree.node(i).1.count_ones() as usize);
            }
            for i in 0..n {
                assert_eq!(shape.starts(&tree, i), (first_of[i], child_of[i]), "{want}: node {i}");
            }
            let total = first_of[n];
            for lo in 1..total {
                let i = first_of[..n].partition_point(|&f| f <= lo) - 1;
                assert_eq!(shape.node_at_slot(&tree, lo), (i, first_of[i], child_of[i]), "{want}: slot {lo}");
            }
            let mut level_slots = vec![0usize];
            level_slots.extend(shape.level_nodes.iter().map(|&i| first_of[i]));
            assert_eq!(shape.level_slots, level_slots, "{want}");
            // A full parent's sample is its first child's (down to one that holds its own).
            for j in 0..n {
                let mut k = j;
                while tree.node(k).1 != 0 && tree.node(k).1 == tree.node(k).0 {
                    k = child_of[k];
                }
                assert_eq!(shape.src[j], shape.src[k], "{want}: node {j}");
                assert_ne!(shape.src[k], NONE);
            }
            assert!(n >= want.min(1000), "{n} nodes");
        }
    }
}

#[cfg(test)]
mod merge_tests {
    use super::merge_sorted;

    /// The merge gives what a sort of both lists without repeats gives, sorted input or not.
    #[test]
    fn merge_sorted_is_the_sorted_union() {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut next = |m: u64| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % m) as u32
        };
        for case in 0..200 {
            let la = next(40) as usize;
            let lb = next(40) as usize;
            let mut a: Vec<u32> = (0..la).map(|_| next(60)).collect();
            if case % 3 != 0 {
                a.sort_unstable();
                a.dedup();
            }
            let mut b: Vec<u32> = (0..lb).map(|_| next(60)).collect();
            b.sort_unstable();
            b.dedup();
            let mut want = [a.clone(), b.clone()].concat();
            want.sort_unstable();
            want.dedup();
            assert_eq!(merge_sorted(a, &b), want, "case {case}");
        }
    }
}
