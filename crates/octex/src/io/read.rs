//! Reading `.otx` bytes, distrusting every one of them.

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use glam::Vec3;

use super::{tag, MAGIC, MAX_SECTION_BYTES, VERSION};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::tree::{flag_bits as flag, normal, ChannelDesc, ChannelType, Extra, Limits, Node, Octex, RootCube, NONE};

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

struct Cursor<'a> {
    data: &'a [u8],
    pos: usize,
    /// Offset of `data` in the file, for messages.
    base: u64,
    path: &'a Path,
    what: &'static str,
}

impl<'a> Cursor<'a> {
    fn err(&self, reason: impl Into<String>) -> Error {
        Error::format(self.path, self.base + self.pos as u64, format!("{}: {}", self.what, reason.into()))
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        if self.data.len() - self.pos < n {
            return Err(self.err("unexpected end of data"));
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> Result<u16> {
        Ok(u16::from_le_bytes(self.take(2)?.try_into().expect("2 bytes")))
    }
    fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
    fn f32(&mut self) -> Result<f32> {
        Ok(f32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    fn finite(&mut self, what: &str) -> Result<f32> {
        let v = self.f32()?;
        if !v.is_finite() {
            return Err(self.err(format!("{what} is not a finite number")));
        }
        Ok(v)
    }
    fn done(&self) -> Result<()> {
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
struct Section<'a> {
    tag: [u8; 4],
    /// Offset of the section header.
    header: usize,
    /// Offset of the stored bytes.
    body: usize,
    codec: u8,
    raw_len: u64,
    stored: &'a [u8],
}

/// What the counts read so far imply about a section's uncompressed size.
#[derive(Clone, Copy)]
enum Expect {
    Exactly(u64),
    AtMost(u64),
}

/// Checks `s`'s declared size against `expect` and the most zstd can expand its stored
/// bytes, then decompresses it into a buffer that grows only with what really comes out and
/// never past the declared size.
fn decompress(s: &Section<'_>, expect: Expect, path: &Path) -> Result<Vec<u8>> {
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
const META_BYTES: u64 = 4 * 4 + 8 + 4 + 8 + 1 + 1 + 8 + 4;
/// Largest CHAN section: a count, then up to 65535 channels of a name length, a name of up to
/// 255 bytes, a type code and four defaults.
const CHAN_MAX_BYTES: u64 = 2 + 65535 * (1 + 255 + 1 + 16);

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

fn cursor<'a>((off, raw): &'a (usize, Vec<u8>), path: &'a Path, what: &'static str) -> Cursor<'a> {
    Cursor { data: raw, pos: 0, base: *off as u64, path, what }
}

fn tag_name(t: &[u8; 4]) -> String {
    String::from_utf8_lossy(t).into_owned()
}

#[allow(dead_code)]
fn _path(p: &Path) -> PathBuf {
    p.to_path_buf()
}
