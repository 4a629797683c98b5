//! [`PackedOctex`]: the compact, read-only, linearised form of an octex (NanoVDB beside
//! OpenVDB), used for rendering, lookups from the command line, and memory figures.
//!
//! Nodes are numbered breadth first, each parent's existing children consecutive in octant
//! order. Per node only one bit says whether it is a parent; a parent's record is its 8-bit
//! child mask, found from the node number by a rank query over those bits, in a 32-byte line of
//! 32 masks beside the node number of the line's first parent's first child (the children of
//! the parents before it in the line are counted from their masks). Leaves carry nothing but
//! their samples, stored densely by leaf rank. Parents carry their filtered (MIP) sample and,
//! only when some potential children are missing, the sample that stands for them (unless it is
//! their filtered one). The nodes that hold several normal-tagged samples are flagged by one
//! more bit per node (in a sparse rank vector: none at all when no node has several); their
//! samples lie densely by rank among them, as the leaf samples do, and so do the side records
//! of thin parts. The normal codes of painted trees, which come in long runs in breadth-first
//! order, are kept as runs.

use glam::Vec3;

mod batch;
mod smooth;

use smooth::SmoothCache;

use crate::tree::{
    lattice_octant, normal, smooth_corners, smooth_level, ChannelDesc, Filter, NodeId, Octex, RootCube, Value,
    LATTICE_BITS,
};

/// A bit vector with a rank directory beside it: blocks of [`RANK_BLOCK`] bits, each 32 bytes
/// aligned to 32 (never across a cache line), and per block one 64-bit directory entry (in
/// an array of its own, 8 bytes per 256 bits: it stays in cache) holding the count of set
/// bits before the block and, in its high bytes, the counts before each word within it, so
/// that a test reads one block and a rank one block and one entry, both found by shifts of
/// the bit's index, and pop-counts one word. 1.25 bits per bit. (Blocks of 192 bits with the
/// counts inside, 1.33 bits per bit, took a division by 192 and a dependent read of the
/// word's count on every rank: coherent lookups through an accessor 1.04-1.10x slower; a
/// word beside a 32-bit count, padded to 16 bytes, cost 2 bits per bit: 0.2 bytes per leaf
/// more on a painted tree.)
#[derive(Debug, Clone, Default, PartialEq)]
struct RankBits {
    blocks: Vec<RankBlock>,
    /// Per block: bits 0..32 the set bits before it, byte 4 + w the set bits of the block
    /// before its word w (byte 4 is 0).
    dir: Vec<u64>,
    len: usize,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(32))]
struct RankBlock {
    words: [u64; 4],
}

/// Bits per [`RankBlock`].
const RANK_BLOCK: usize = 256;

impl RankBits {
    fn from_bits(bits: &[bool]) -> RankBits {
        let mut blocks = vec![RankBlock::default(); bits.len().div_ceil(RANK_BLOCK)];
        for (i, &b) in bits.iter().enumerate() {
            if b {
                blocks[i / RANK_BLOCK].words[(i % RANK_BLOCK) >> 6] |= 1 << (i & 63);
            }
        }
        let mut acc = 0u32;
        let dir = blocks
            .iter()
            .map(|b| {
                let [w0, w1, w2, w3] = b.words.map(u64::count_ones);
                let d = u64::from(acc) | u64::from(w0) << 40 | u64::from(w0 + w1) << 48 | u64::from(w0 + w1 + w2) << 56;
                acc += w0 + w1 + w2 + w3;
                d
            })
            .collect();
        RankBits { blocks, dir, len: bits.len() }
    }

    #[inline(always)]
    fn get(&self, i: usize) -> bool {
        self.blocks[i / RANK_BLOCK].words[(i % RANK_BLOCK) >> 6] >> (i & 63) & 1 != 0
    }

    /// Number of set bits before `i`, and bit `i`.
    #[inline(always)]
    fn rank_get(&self, i: usize) -> (usize, bool) {
        let word = self.blocks[i / RANK_BLOCK].words[(i % RANK_BLOCK) >> 6];
        let d = self.dir[i / RANK_BLOCK];
        let sub = (d >> (32 + 8 * ((i % RANK_BLOCK) >> 6))) & 0xff;
        let below = word & ((1u64 << (i & 63)) - 1);
        ((d as u32 as u64 + sub + u64::from(below.count_ones())) as usize, word >> (i & 63) & 1 != 0)
    }

    /// Number of set bits before `i`.
    #[inline(always)]
    fn rank(&self, i: usize) -> usize {
        self.rank_get(i).0
    }

    /// The block holding bit `i`, if there is one (for a prefetch).
    #[inline(always)]
    fn block_of(&self, i: usize) -> Option<&RankBlock> {
        self.blocks.get(i / RANK_BLOCK)
    }

    fn bytes(&self) -> usize {
        self.blocks.len() * std::mem::size_of::<RankBlock>() + self.dir.len() * 8
    }
}

/// The parents' child masks by parent rank, [`MASKS_PER_LINE`] to a 32-byte line (aligned:
/// never across a cache line), and beside the lines, in an array of their own, the node
/// number of the first child of each line's first parent. Children lie in breadth-first
/// order, so a parent's first child is that number plus the children of the parents before
/// it in its line (the pop-counts of their masks, four words of the one line): 1.125 bytes
/// per parent where a record of the first child's number and the mask took 5 (2.3 bytes per
/// leaf of a painted tree). A descent step reads one line and one number, both found by
/// shifts of the parent's rank; the numbers (4 bytes per 32 parents) stay in cache. Lines of
/// 28 masks with the number in the line's last 4 bytes (a division by 28 on every step)
/// measured batched lookups 1.1x slower; lines of 60 masks (64 bytes) 10-15% slower batched
/// lookups than those (twice the words to count).
#[derive(Debug, Clone, Default, PartialEq)]
struct ChildMasks {
    lines: Vec<MaskLine>,
    /// Per line, the node number of its first parent's first child.
    bases: Vec<u32>,
    len: usize,
}

/// [`MASKS_PER_LINE`] masks, parent `k` of the line in byte `k`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(32))]
struct MaskLine {
    words: [u64; 4],
}

/// Parents per [`MaskLine`]: a power of two, so that a rank's line is a shift away.
const MASKS_PER_LINE: usize = 32;

impl ChildMasks {
    /// Appends the next parent's mask; `first_child` is the node number of its first child
    /// (kept for the first parent of each line).
    fn push(&mut self, mask: u8, first_child: u32) {
        let k = self.len % MASKS_PER_LINE;
        if k == 0 {
            self.lines.push(MaskLine::default());
            self.bases.push(first_child);
        }
        let line = self.lines.last_mut().expect("a line was pushed");
        line.words[k >> 3] |= u64::from(mask) << (8 * (k & 7));
        self.len += 1;
    }

    fn len(&self) -> usize {
        self.len
    }

    /// The node number of the first child of the parent of rank `pr`, and its child mask.
    #[inline(always)]
    fn get(&self, pr: usize) -> (u32, u8) {
        let line = &self.lines[pr / MASKS_PER_LINE];
        let base = self.bases[pr / MASKS_PER_LINE];
        let k = pr % MASKS_PER_LINE;
        // The masks before `k` are the line's low `8 k` bits: every word is counted under a
        // mask of its share of them, with no branch on `k` (a loop over the words before
        // `k` mispredicts its exit on scattered lookups).
        let bits = 8 * k as u32;
        let mut before = 0;
        for (i, &x) in line.words.iter().enumerate() {
            let s = bits.saturating_sub(64 * i as u32).min(64);
            let keep = if s == 64 { u64::MAX } else { (1u64 << s) - 1 };
            before += (x & keep).count_ones();
        }
        (base + before, (line.words[k >> 3] >> (8 * (k & 7))) as u8)
    }

    /// The line holding parent `pr`'s mask, if there is one (for a prefetch).
    #[inline(always)]
    fn line_of(&self, pr: usize) -> Option<&MaskLine> {
        self.lines.get(pr / MASKS_PER_LINE)
    }

    fn bytes(&self) -> usize {
        self.lines.len() * std::mem::size_of::<MaskLine>() + self.bases.len() * 4
    }

    fn shrink_to_fit(&mut self) {
        self.lines.shrink_to_fit();
        self.bases.shrink_to_fit();
    }
}

/// A bit vector for flags that lookups test often but rank only where they are set (few
/// set, or read only by lookups with a normal): blocks of [`SPARSE_BLOCK`] bits with the
/// count of set bits before each beside them (one 40-byte block: a test and a rank touch
/// the same one), 1.25 bits per bit against [`RankBits`]' 2. Empty (no blocks) when no
/// bit is set; callers check [`SparseBits::is_empty`] first.
#[derive(Debug, Clone, Default, PartialEq)]
struct SparseBits {
    blocks: Vec<SparseBlock>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct SparseBlock {
    words: [u64; SPARSE_BLOCK / 64],
    /// Set bits before this block.
    rank: u32,
}

/// Bits per block of a [`SparseBits`]: 256 costs a quarter bit per bit for the rank and a
/// rank at most three full-word popcounts.
const SPARSE_BLOCK: usize = 256;

impl SparseBits {
    /// The bits, or an empty vector when none is set.
    fn from_bits(bits: &[bool]) -> SparseBits {
        if !bits.iter().any(|&b| b) {
            return SparseBits::default();
        }
        let mut blocks = vec![SparseBlock::default(); bits.len().div_ceil(SPARSE_BLOCK)];
        for (i, &b) in bits.iter().enumerate() {
            if b {
                blocks[i / SPARSE_BLOCK].words[(i >> 6) % (SPARSE_BLOCK / 64)] |= 1 << (i & 63);
            }
        }
        let mut acc = 0u32;
        for b in &mut blocks {
            b.rank = acc;
            acc += b.words.iter().map(|w| w.count_ones()).sum::<u32>();
        }
        SparseBits { blocks }
    }

    #[inline(always)]
    fn is_empty(&self) -> bool {
        self.blocks.is_empty()
    }

    /// Bit `i` (the vector must not be empty).
    #[inline(always)]
    fn get(&self, i: usize) -> bool {
        self.blocks[i / SPARSE_BLOCK].words[(i >> 6) % (SPARSE_BLOCK / 64)] >> (i & 63) & 1 != 0
    }

    /// Number of set bits before `i`.
    #[inline]
    fn rank(&self, i: usize) -> usize {
        let b = &self.blocks[i / SPARSE_BLOCK];
        let w = (i >> 6) % (SPARSE_BLOCK / 64);
        let full: u32 = b.words[..w].iter().map(|x| x.count_ones()).sum();
        let below = b.words[w] & ((1u64 << (i & 63)) - 1);
        b.rank as usize + full as usize + below.count_ones() as usize
    }

    /// Number of set bits up to and including `i`.
    #[inline]
    fn rank_through(&self, i: usize) -> usize {
        let b = &self.blocks[i / SPARSE_BLOCK];
        let w = (i >> 6) % (SPARSE_BLOCK / 64);
        let full: u32 = b.words[..w].iter().map(|x| x.count_ones()).sum();
        let through = b.words[w] & (u64::MAX >> (63 - (i & 63)));
        b.rank as usize + full as usize + through.count_ones() as usize
    }

    fn bytes(&self) -> usize {
        self.blocks.len() * std::mem::size_of::<SparseBlock>()
    }
}

/// A sequence of normal codes stored as runs: a bit where each run starts and the code of
/// each run (a painted tree's neighbouring cells, consecutive in breadth-first order, mostly
/// face one way: its leaves' codes come in runs of 15 on average). An entry costs a rank
/// query; only lookups with a normal on trees with normal-tagged samples read them.
#[derive(Debug, Clone, Default, PartialEq)]
struct RunCodes {
    starts: SparseBits,
    /// The code of each run.
    codes: Vec<u8>,
}

impl RunCodes {
    fn new(seq: &[u8]) -> RunCodes {
        let starts: Vec<bool> = (0..seq.len()).map(|i| i == 0 || seq[i] != seq[i - 1]).collect();
        let mut codes: Vec<u8> = seq.iter().zip(&starts).filter(|(_, &s)| s).map(|(&c, _)| c).collect();
        codes.shrink_to_fit();
        RunCodes { starts: SparseBits::from_bits(&starts), codes }
    }

    #[inline(always)]
    fn is_empty(&self) -> bool {
        self.codes.is_empty()
    }

    /// The `i`th code (the run holding `i` starts at or before it).
    #[inline]
    fn get(&self, i: usize) -> u8 {
        self.codes[self.starts.rank_through(i) - 1]
    }

    fn bytes(&self) -> usize {
        self.starts.bytes() + self.codes.len()
    }
}

#[derive(Debug, Clone, PartialEq)]
struct PackedChannel {
    desc: ChannelDesc,
    /// Leaf samples by leaf rank.
    leaves: Vec<u8>,
    /// Parent filtered samples by parent rank.
    filtered: Vec<u8>,
    /// Samples for missing children, by rank among parents that have missing children
    /// (less those in `missing_same`).
    missing: Vec<u8>,
    /// The samples of the nodes that hold several, by sample index (see
    /// [`PackedOctex::tagged_first`]).
    tagged: Vec<u8>,
    /// The side records' values, by record index (see [`PackedOctex::side_first`]).
    sides: Vec<u8>,
}

/// The compact read-only octex. Build one with [`Octex::pack`].
#[derive(Debug, Clone, PartialEq)]
pub struct PackedOctex {
    root: RootCube,
    is_parent: RankBits,
    /// Per parent (by parent rank), its child mask and where its children start.
    parents: ChildMasks,
    has_missing: RankBits,
    /// By rank among the parents with missing children, those whose samples for them are
    /// their filtered samples, bytes for bytes in every channel (half of them on a painted
    /// tree: a parent whose children were painted alike); their samples are not stored
    /// again. Empty where that would not save memory.
    missing_same: SparseBits,
    /// Nodes (by node number) that hold several normal-tagged samples (a thin part's two
    /// sides, or paint from two directions); empty when none does.
    has_tagged: SparseBits,
    /// By tagged rank (rank among those nodes), the index of the node's first sample in
    /// `tagged_codes` and in each channel's `tagged` samples; one more entry ends the last.
    tagged_first: Vec<u32>,
    /// Each tagged sample's normal code ([`normal::UNTAGGED`] for the untagged one), primary
    /// first within its node.
    tagged_codes: Vec<u8>,
    /// By tagged rank: which of the node's samples a lookup without a normal takes (as the
    /// editable form picks it).
    tagged_pick: Vec<u8>,
    channels: Vec<PackedChannel>,
    max_depth: u8,
    normal_cos: f32,
    /// Parents (by parent rank) with normal-tagged filtered samples: thin parts, whose sides
    /// a lookup with a normal reads apart at that level. Empty when no parent has them.
    has_sides: SparseBits,
    /// By rank among those parents, the index of the first of its side records in
    /// `side_codes` and in each channel's `sides`; one more entry ends the last.
    side_first: Vec<u32>,
    /// Each side record's normal code; [`normal::UNTAGGED`] for the untagged samples' record.
    side_codes: Vec<u8>,
    /// For trees with normal-tagged samples (empty otherwise): the normal code of each
    /// leaf's primary sample by leaf rank, of each parent's primary sample by rank among the
    /// parents with missing children (those whose own samples lookups read), and each
    /// parent's direction (that of the tagged samples below it) by parent rank, as runs.
    /// Smooth lookups skip neighbour cells of another side.
    leaf_codes: RunCodes,
    missing_codes: RunCodes,
    parent_dirs: RunCodes,
    /// The path entries at a fixed depth, one per cell, so that a lookup starts there
    /// instead of at the root (`None` for trees too small to gain from it).
    grid: Option<TopGrid>,
}

/// Bytes of each part of a [`PackedOctex`] ([`PackedOctex::memory`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PackedMemory {
    /// The node structure: the parent bits, the parents' records, and the bits saying which
    /// parents have missing children and which nodes hold normal-tagged samples.
    pub structure: usize,
    /// The leaves' samples.
    pub leaf_samples: usize,
    /// The parents' filtered samples.
    pub filtered: usize,
    /// The samples standing for missing children (and the bits saying which are the
    /// parents' filtered samples, not stored again).
    pub missing: usize,
    /// The normal-tagged samples of the nodes that hold several.
    pub tagged: usize,
    /// The side records of the parents at thin parts, and the bits saying which have them.
    pub sides: usize,
    /// The normal codes of the nodes' own samples (empty for trees without normal tags).
    pub codes: usize,
    /// The parents' directions (empty for trees without normal tags).
    pub parent_dirs: usize,
    /// The top-level grid lookups start from.
    pub grid: usize,
}

impl PackedMemory {
    /// Bytes of all parts.
    pub fn total(&self) -> usize {
        self.structure
            + self.leaf_samples
            + self.filtered
            + self.missing
            + self.tagged
            + self.sides
            + self.codes
            + self.parent_dirs
            + self.grid
    }
}

/// The most entries of a [`TopGrid`]: 2^15 (depth 5, 256 KiB of 8-byte entries) keeps it in
/// L2 beside the nodes it saves visits to; depth 6 (2^18, 2 MiB) would crowd them out.
const GRID_MAX_DEPTH: u32 = 5;
/// A grid of depth `k` is built only when the tree has at least this many nodes per grid
/// cell: below that its memory outweighs the few levels it skips.
const GRID_NODES_PER_CELL: usize = 4;
/// The shallowest grid worth building (it skips `depth` levels of the descent).
const GRID_MIN_DEPTH: u32 = 3;

/// A dense grid over the cells at one depth (NanoVDB's upper nodes, flattened): for each
/// cell, the deepest node of its path at that depth or above (a leaf or a parent missing the
/// cell's child ends the path early), packed with its parent rank, parent flag and depth.
#[derive(Debug, Clone, PartialEq)]
struct TopGrid {
    depth: u32,
    /// `node | rank << 32 | depth << 60 | parent << 63`, by cell `x | y << k | z << 2k`.
    cells: Vec<u64>,
}

/// Parent ranks below this fit a [`TopGrid`] entry (28 bits).
const GRID_RANK_LIMIT: u32 = 1 << 28;

impl TopGrid {
    #[inline(always)]
    fn cell(&self, q: [u32; 3]) -> usize {
        let b = LATTICE_BITS - self.depth;
        let (x, y, z) = ((q[0] >> b) as usize, (q[1] >> b) as usize, (q[2] >> b) as usize);
        x | y << self.depth | z << (2 * self.depth)
    }

    /// The path entry a lookup at `q` starts from, and its depth.
    #[inline(always)]
    fn entry(&self, q: [u32; 3]) -> (PathEntry, usize) {
        let c = self.cells[self.cell(q)];
        let e = PathEntry { node: c as u32, rank: (c >> 32) as u32 & (GRID_RANK_LIMIT - 1), parent: c >> 63 != 0 };
        (e, (c >> 60) as usize & 7)
    }
}

impl Octex {
    /// The compact read-only form of this tree. Filtered samples are refreshed first if any
    /// node is dirty (on a clone, so `self` is untouched).
    pub fn pack(&self) -> PackedOctex {
        if self.nodes[0].flags & crate::tree::flag_dirty() != 0 {
            let mut t = self.clone();
            t.update_filtered();
            return t.pack_clean();
        }
        self.pack_clean()
    }

    fn pack_clean(&self) -> PackedOctex {
        // Breadth-first order.
        let mut order: Vec<u32> = Vec::with_capacity(self.live);
        order.push(0);
        let mut i = 0;
        while i < order.len() {
            let n = NodeId(order[i]);
            for (_, c) in self.children(n) {
                order.push(c.0);
            }
            i += 1;
        }
        let mut is_parent = Vec::with_capacity(order.len());
        let mut parents = ChildMasks::default();
        let mut has_missing = Vec::new();
        let mut has_sides = Vec::new();
        let mut side_first = vec![0u32];
        let mut side_codes = Vec::new();
        let mut leaf_codes = Vec::new();
        let mut missing_codes = Vec::new();
        let mut missing_same = Vec::new();
        // Whether any node's primary sample is tagged: parents without missing children too,
        // although no lookup reads their code (the rule the form had when it kept every node's).
        let mut any_code = false;
        let mut parent_dirs = Vec::new();
        let mut has_tagged = Vec::with_capacity(order.len());
        let mut tagged_first = vec![0u32];
        let mut tagged_codes = Vec::new();
        let mut tagged_pick = Vec::new();
        let mut channels: Vec<PackedChannel> = self
            .channels()
            .into_iter()
            .map(|desc| PackedChannel {
                desc,
                leaves: Vec::new(),
                filtered: Vec::new(),
                missing: Vec::new(),
                tagged: Vec::new(),
                sides: Vec::new(),
            })
            .collect();
        let push = |buf: &mut Vec<u8>, ty: crate::tree::ChannelType, v: Value| {
            let at = buf.len();
            buf.resize(at + ty.bytes(), 0);
            ty.encode(v, &mut buf[at..]);
        };
        let mut next = 1u32;
        let mut max_depth = 0u8;
        for &n in &order {
            let id = NodeId(n);
            let leaf = self.is_leaf(id);
            max_depth = max_depth.max(self.depth(id));
            is_parent.push(!leaf);
            // (The facing of a lone untagged sample: smooth lookups skip a cell facing away.)
            let code = self.own_facing(n, crate::tree::SampleRef::Primary);
            any_code |= code != normal::UNTAGGED;
            if !leaf {
                parent_dirs.push(self.subtree_direction(id));
            }
            // A parent whose potential children all exist holds no sample (a lookup there
            // takes its filtered value, as the editable tree's does): normal-tagged samples
            // it kept from before its split stand for nothing and are not packed.
            let count = if self.holds_sample(id) { self.sample_count(id) } else { 1 };
            has_tagged.push(count > 1);
            if count > 1 {
                // Stored in the channel's own type: the values decoded from it, so that
                // encoding them again gives the same bytes.
                for (c, ch) in channels.iter_mut().enumerate() {
                    for (_, v) in self.node_samples(id, c) {
                        push(&mut ch.tagged, ch.desc.ty, v);
                    }
                }
                tagged_codes
                    .extend(self.node_samples(id, 0).iter().map(|s| s.0.map_or(normal::UNTAGGED, normal::encode)));
                tagged_first.push(tagged_codes.len() as u32);
                tagged_pick.push(match self.pick_without_normal(n) {
                    crate::tree::SampleRef::Primary => 0,
                    crate::tree::SampleRef::Extra(i) => i as u8 + 1,
                });
            }
            if leaf {
                leaf_codes.push(code);
                for (c, ch) in channels.iter_mut().enumerate() {
                    push(&mut ch.leaves, ch.desc.ty, self.node_value(id, None, c));
                }
            } else {
                let mask = self.child_mask(id);
                parents.push(mask, next);
                next += mask.count_ones();
                let missing = mask != self.potential_mask(id);
                has_missing.push(missing);
                if missing {
                    missing_codes.push(code);
                }
                let side_list = self.side_records(id);
                has_sides.push(side_list.is_some());
                if let Some(list) = side_list {
                    for (code, vals) in list {
                        side_codes.push(code);
                        for (ch, v) in channels.iter_mut().zip(vals) {
                            push(&mut ch.sides, ch.desc.ty, v);
                        }
                    }
                    side_first.push(side_codes.len() as u32);
                }
                for (c, ch) in channels.iter_mut().enumerate() {
                    push(&mut ch.filtered, ch.desc.ty, self.filtered_value(id, c));
                    if missing {
                        push(&mut ch.missing, ch.desc.ty, self.node_value(id, None, c));
                    }
                }
                if missing {
                    let pr = parents.len() - 1;
                    missing_same.push(channels.iter().all(|ch| {
                        let b = ch.desc.ty.bytes();
                        ch.missing[ch.missing.len() - b..] == ch.filtered[pr * b..pr * b + b]
                    }));
                }
            }
        }
        parents.shrink_to_fit();
        let any_tag = any_code || parent_dirs.iter().any(|&c| c != normal::UNTAGGED) || !tagged_pick.is_empty();
        if side_first.len() == 1 {
            side_first.clear();
        }
        if tagged_pick.is_empty() {
            tagged_first.clear();
        }
        // Leave out the missing children's samples that are their parents' filtered ones,
        // where that saves more than the bits that say which they are cost.
        let same = missing_same.iter().filter(|&&s| s).count();
        let record: usize = channels.iter().map(|ch| ch.desc.ty.bytes()).sum();
        let missing_same = if same * record > missing_same.len().div_ceil(SPARSE_BLOCK) * size_of::<SparseBlock>() {
            for ch in &mut channels {
                let b = ch.desc.ty.bytes();
                let mut k = 0;
                ch.missing.retain(|_| {
                    let keep = !missing_same[k / b];
                    k += 1;
                    keep
                });
            }
            SparseBits::from_bits(&missing_same)
        } else {
            SparseBits::default()
        };
        for ch in &mut channels {
            for buf in [&mut ch.leaves, &mut ch.filtered, &mut ch.missing, &mut ch.tagged, &mut ch.sides] {
                buf.shrink_to_fit();
            }
        }
        let keep = |v: Vec<u8>| if any_tag { RunCodes::new(&v) } else { RunCodes::default() };
        let mut packed = PackedOctex {
            root: self.root_cube(),
            is_parent: RankBits::from_bits(&is_parent),
            parents,
            has_missing: RankBits::from_bits(&has_missing),
            missing_same,
            // Most trees have no node with several samples and no thin part with two painted
            // sides: no bits then.
            has_tagged: SparseBits::from_bits(&has_tagged),
            tagged_first,
            tagged_codes,
            tagged_pick,
            channels,
            max_depth,
            normal_cos: self.normal_threshold_deg().to_radians().cos(),
            has_sides: SparseBits::from_bits(&has_sides),
            side_first,
            side_codes,
            leaf_codes: keep(leaf_codes),
            missing_codes: keep(missing_codes),
            parent_dirs: keep(parent_dirs),
            grid: None,
        };
        packed.grid = packed.build_grid();
        packed
    }
}

/// Where a lookup ended: a node's own samples.
#[derive(Debug, Clone, Copy)]
enum Own {
    /// Leaf with this leaf rank.
    Leaf(usize),
    /// Parent with this parent rank (its sample for missing children).
    Missing(usize),
}

impl PackedOctex {
    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.is_parent.len
    }

    /// Number of leaves.
    pub fn leaf_count(&self) -> usize {
        self.is_parent.len - self.parents.len()
    }

    /// Deepest node.
    pub fn max_depth(&self) -> u8 {
        self.max_depth
    }

    /// The root cube.
    pub fn root_cube(&self) -> RootCube {
        self.root
    }

    /// The channels.
    pub fn channels(&self) -> Vec<ChannelDesc> {
        self.channels.iter().map(|c| c.desc.clone()).collect()
    }

    /// The index of channel `name`.
    pub fn channel_index(&self, name: &str) -> Option<usize> {
        self.channels.iter().position(|c| c.desc.name == name)
    }

    /// Bytes of all parts ([`PackedMemory::total`] of [`PackedOctex::memory`]).
    pub fn memory_bytes(&self) -> usize {
        self.memory().total()
    }

    /// Bytes of each part of the tree.
    pub fn memory(&self) -> PackedMemory {
        PackedMemory {
            structure: self.structure_bytes(),
            leaf_samples: self.channels.iter().map(|c| c.leaves.len()).sum(),
            filtered: self.channels.iter().map(|c| c.filtered.len()).sum(),
            missing: self.missing_same.bytes() + self.channels.iter().map(|c| c.missing.len()).sum::<usize>(),
            tagged: self.tagged_first.len() * 4
                + self.tagged_codes.len()
                + self.tagged_pick.len()
                + self.channels.iter().map(|c| c.tagged.len()).sum::<usize>(),
            sides: self.has_sides.bytes()
                + self.side_first.len() * 4
                + self.side_codes.len()
                + self.channels.iter().map(|c| c.sides.len()).sum::<usize>(),
            codes: self.leaf_codes.bytes() + self.missing_codes.bytes(),
            parent_dirs: self.parent_dirs.bytes(),
            grid: self.grid_bytes(),
        }
    }

    /// Bytes of the top-level grid that lookups start from (0 when the tree has none; it is
    /// rebuilt from the nodes, not stored in `.otx` files).
    pub fn grid_bytes(&self) -> usize {
        self.grid.as_ref().map_or(0, |g| g.cells.len() * 8)
    }

    /// Depth of the top-level grid lookups start from, if the tree has one.
    pub fn grid_depth(&self) -> Option<u32> {
        self.grid.as_ref().map(|g| g.depth)
    }

    /// This tree without its top-level grid: lookups descend from the root (the same values;
    /// for measuring what the grid gains).
    pub fn without_grid(mut self) -> PackedOctex {
        self.grid = None;
        self
    }

    /// The grid for this tree's size: the deepest depth whose cells number at most
    /// 1/[`GRID_NODES_PER_CELL`] of the nodes, within [`GRID_MIN_DEPTH`]..=[`GRID_MAX_DEPTH`].
    fn build_grid(&self) -> Option<TopGrid> {
        let depth = (GRID_MIN_DEPTH..=GRID_MAX_DEPTH)
            .rev()
            .find(|&k| (1usize << (3 * k)) * GRID_NODES_PER_CELL <= self.node_count())?;
        if self.parents.len() >= GRID_RANK_LIMIT as usize {
            return None;
        }
        let side = 1u32 << depth;
        let shift = LATTICE_BITS - depth;
        let (rank, parent) = self.is_parent.rank_get(0);
        let root = PathEntry { node: 0, rank: rank as u32, parent };
        let mut cells = vec![0u64; 1 << (3 * depth)];
        for z in 0..side {
            for y in 0..side {
                for x in 0..side {
                    let q = [x << shift, y << shift, z << shift];
                    let (mut e, mut d) = (root, 0u32);
                    while d < depth && e.parent {
                        let Some(c) = self.child_entry(e.rank as usize, lattice_octant(q, d)) else {
                            break;
                        };
                        e = c;
                        d += 1;
                    }
                    let i = (x | y << depth | z << (2 * depth)) as usize;
                    cells[i] =
                        u64::from(e.node) | u64::from(e.rank) << 32 | u64::from(d) << 60 | u64::from(e.parent) << 63;
                }
            }
        }
        Some(TopGrid { depth, cells })
    }

    /// Bytes of the structure alone (no samples).
    pub fn structure_bytes(&self) -> usize {
        self.is_parent.bytes() + self.parents.bytes() + self.has_missing.bytes() + self.has_tagged.bytes()
    }

    #[inline]
    fn own_value(&self, node: usize, own: Own, normal: Option<Vec3>, channel: usize) -> Value {
        if !self.has_tagged.is_empty() && self.has_tagged.get(node) {
            let t = self.has_tagged.rank(node);
            let i = self.tagged_first[t] as usize + self.pick_tagged_index(t, normal);
            return self.decode_at(&self.channels[channel].tagged, i, channel);
        }
        let ch = &self.channels[channel];
        let b = ch.desc.ty.bytes();
        match own {
            Own::Leaf(k) => ch.desc.ty.decode(&ch.leaves[k * b..k * b + b]),
            Own::Missing(pr) => {
                // A point in an octant the surface does not cross (a retessellated or
                // subdivided surface strays there): the parent's filtered value.
                if !self.has_missing.get(pr) {
                    return self.filtered_for(pr, normal, channel);
                }
                let mut k = self.has_missing.rank(pr);
                if !self.missing_same.is_empty() {
                    if self.missing_same.get(k) {
                        return self.filtered_of(pr, channel);
                    }
                    k -= self.missing_same.rank(k);
                }
                ch.desc.ty.decode(&ch.missing[k * b..k * b + b])
            }
        }
    }

    /// The `i`th sample of `buf`, stored in channel `channel`'s type.
    #[inline(always)]
    fn decode_at(&self, buf: &[u8], i: usize, channel: usize) -> Value {
        let ty = self.channels[channel].desc.ty;
        let b = ty.bytes();
        ty.decode(&buf[i * b..i * b + b])
    }

    /// Which sample of the node of tagged rank `t` a lookup facing `normal_dir` reads (its
    /// index among the node's samples): the rule of [`Octex::node_value`].
    fn pick_tagged_index(&self, t: usize, normal_dir: Option<Vec3>) -> usize {
        let Some(dir) = normal_dir.and_then(|d| d.try_normalize()) else {
            return usize::from(self.tagged_pick[t]);
        };
        let codes = &self.tagged_codes[self.tagged_first[t] as usize..self.tagged_first[t + 1] as usize];
        let mut best: Option<(usize, f32)> = None;
        let mut untagged = None;
        for (i, code) in codes.iter().enumerate() {
            match normal::decode(*code) {
                None => {
                    untagged.get_or_insert(i);
                }
                Some(nd) => {
                    let c = nd.dot(dir);
                    if best.is_none_or(|(_, bc)| c > bc) {
                        best = Some((i, c));
                    }
                }
            }
        }
        match (best, untagged) {
            (Some((i, c)), _) if c >= self.normal_cos => i,
            (_, Some(u)) => u,
            (Some((i, _)), None) => i,
            _ => 0,
        }
    }

    /// True when the sample a lookup facing `normal` reads from node `node`'s own samples
    /// faces it (tagged within the merge threshold, or untagged): a cell whose sample belongs
    /// to another side of a thin part does not stand for this lookup's side. (For a parent
    /// without missing children, whose own value is its filtered one, that of
    /// [`PackedOctex::filtered_faces`].)
    #[inline]
    fn own_faces(&self, node: usize, normal: Option<Vec3>) -> bool {
        if self.leaf_codes.is_empty() {
            return true;
        }
        let Some(dir) = normal.and_then(|d| d.try_normalize()) else { return true };
        let code = if !self.has_tagged.is_empty() && self.has_tagged.get(node) {
            let t = self.has_tagged.rank(node);
            self.tagged_codes[self.tagged_first[t] as usize + self.pick_tagged_index(t, Some(dir))]
        } else {
            let (rank, parent) = self.is_parent.rank_get(node);
            if !parent {
                self.leaf_codes.get(node - rank)
            } else if self.has_missing.get(rank) {
                self.missing_codes.get(self.has_missing.rank(rank))
            } else {
                return self.filtered_faces(rank, normal);
            }
        };
        faces(code, dir, self.normal_cos)
    }

    /// The side records of the parent of rank `parent_rank`, if it has some: the range of
    /// their indices in `side_codes` and the channels' `sides`.
    #[inline(always)]
    fn side_range(&self, parent_rank: usize) -> Option<std::ops::Range<usize>> {
        if self.has_sides.is_empty() || !self.has_sides.get(parent_rank) {
            return None;
        }
        let s = self.has_sides.rank(parent_rank);
        Some(self.side_first[s] as usize..self.side_first[s + 1] as usize)
    }

    /// The index of the side record (of those in `range`) a lookup facing `dir` reads.
    #[inline]
    fn pick_side_in(&self, range: std::ops::Range<usize>, dir: Vec3) -> usize {
        range.start + crate::tree::pick_side(self.side_codes[range].iter().copied(), dir, self.normal_cos)
    }

    /// [`PackedOctex::own_faces`] for a parent's filtered sample (its side record, or the
    /// direction of the tagged samples below it).
    #[inline]
    fn filtered_faces(&self, parent_rank: usize, normal: Option<Vec3>) -> bool {
        if self.leaf_codes.is_empty() {
            return true;
        }
        let Some(dir) = normal.and_then(|d| d.try_normalize()) else { return true };
        let code = match self.side_range(parent_rank) {
            Some(range) => self.side_codes[self.pick_side_in(range, dir)],
            None => self.parent_dirs.get(parent_rank),
        };
        faces(code, dir, self.normal_cos)
    }

    /// The filtered sample of the parent of rank `parent_rank` as a lookup facing `normal`
    /// reads it.
    #[inline(always)]
    fn filtered_for(&self, parent_rank: usize, normal: Option<Vec3>, channel: usize) -> Value {
        if let Some(range) = self.side_range(parent_rank) {
            if let Some(dir) = normal.and_then(|d| d.try_normalize()) {
                let i = self.pick_side_in(range, dir);
                return self.decode_at(&self.channels[channel].sides, i, channel);
            }
        }
        self.filtered_of(parent_rank, channel)
    }

    /// True when a lookup facing some normal may read a side record at path entry `e`
    /// (then its answer depends on the normal).
    #[inline(always)]
    fn sided(&self, e: PathEntry) -> bool {
        e.parent && !self.has_sides.is_empty() && self.has_sides.get(e.rank as usize)
    }

    #[inline(always)]
    fn filtered_of(&self, parent_rank: usize, channel: usize) -> Value {
        let ch = &self.channels[channel];
        let b = ch.desc.ty.bytes();
        ch.desc.ty.decode(&ch.filtered[parent_rank * b..parent_rank * b + b])
    }

    /// Point lookup: the deepest node's sample at `p` (facing `normal` where a node holds
    /// several).
    pub fn lookup(&self, p: Vec3, normal: Option<Vec3>, channel: usize) -> Value {
        self.filtered(p, normal, 0.0, channel)
    }

    /// Filtered lookup for a footprint of model-space width `width` (0 = finest): the
    /// filtered samples of the two levels whose cells are nearest that width, blended.
    /// For many lookups in a row use an [`Accessor`].
    pub fn filtered(&self, p: Vec3, normal: Option<Vec3>, width: f32, channel: usize) -> Value {
        self.accessor().filtered(p, normal, width, channel)
    }

    /// Smooth filtered lookup ([`Filter::Smooth`]): trilinear between cell centres at the
    /// two levels around the footprint, blended. For many lookups in a row use an
    /// [`Accessor`].
    pub fn smooth(&self, p: Vec3, normal: Option<Vec3>, width: f32, channel: usize) -> Value {
        self.accessor().smooth(p, normal, width, channel)
    }

    /// A filtered lookup with either filter ([`PackedOctex::filtered`] or
    /// [`PackedOctex::smooth`]).
    pub fn sample(&self, p: Vec3, normal: Option<Vec3>, width: f32, channel: usize, filter: Filter) -> Value {
        self.accessor().sample(p, normal, width, channel, filter)
    }

    #[inline]
    fn level_of(&self, width: f32) -> (u32, f32) {
        if width > 0.0 {
            let lod = (self.root.size / width).log2().max(0.0);
            if lod.is_finite() {
                let lo = lod.floor();
                return ((lo as u32).min(64), lod - lo);
            }
        }
        (u32::MAX - 1, 0.0)
    }

    /// The child in octant `o` of the parent of rank `pr`, if it exists.
    #[inline(always)]
    fn child_entry(&self, pr: usize, o: usize) -> Option<PathEntry> {
        let (base, mask) = self.parents.get(pr);
        if mask & (1 << o) == 0 {
            return None;
        }
        let node = base + (mask & ((1u8 << o) - 1)).count_ones();
        let (rank, parent) = self.is_parent.rank_get(node as usize);
        Some(PathEntry { node, rank: rank as u32, parent })
    }

    /// The value of a path entry at its own level.
    #[inline(always)]
    fn entry_value(&self, e: PathEntry, normal: Option<Vec3>, channel: usize) -> Value {
        if e.parent {
            self.filtered_for(e.rank as usize, normal, channel)
        } else {
            self.own_value(e.node as usize, Own::Leaf((e.node - e.rank) as usize), normal, channel)
        }
    }

    /// An accessor that remembers the path of its last lookup, so that coherent lookups
    /// (scan lines, neighbouring pixels) restart from the deepest node they share with the
    /// previous one instead of the root (OpenVDB's `ValueAccessor`).
    pub fn accessor(&self) -> Accessor<'_> {
        let (rank, parent) = self.is_parent.rank_get(0);
        let mut path = [PathEntry::default(); LATTICE_BITS as usize + 1];
        path[0] = PathEntry { node: 0, rank: rank as u32, parent };
        Accessor {
            tree: self,
            path,
            len: 1,
            gap: 1,
            last: [0; 3],
            width: f32::NAN,
            level: (0, 0.0),
            cached: None,
            smooth: None,
        }
    }
}

/// One step of a cached path: a node, the number of parents before it in breadth-first
/// order, and whether it is a parent.
#[derive(Debug, Clone, Copy, Default)]
struct PathEntry {
    node: u32,
    rank: u32,
    parent: bool,
}

/// A cached path into a [`PackedOctex`] (see [`PackedOctex::accessor`]).
#[derive(Debug, Clone)]
pub struct Accessor<'a> {
    tree: &'a PackedOctex,
    path: [PathEntry; LATTICE_BITS as usize + 1],
    /// Valid entries of `path` are the root and `gap..len`: a lookup that started from the
    /// top-level grid at depth `gap` left the entries above it stale.
    len: usize,
    gap: usize,
    /// Lattice point of the last lookup.
    last: [u32; 3],
    /// Footprint of the last lookup and its level: neighbouring lookups mostly share it.
    width: f32,
    level: (u32, f32),
    /// The last result, the depth of the node it ended at and its channel: a lookup whose
    /// lattice point shares that node's cell (and width and channel) has the same answer.
    /// Never set when the result came from normal-tagged samples.
    cached: Option<(usize, usize, Value)>,
    /// The cells of the last smooth lookups at each depth, made at the first one.
    smooth: Option<Box<SmoothCache>>,
}

impl Accessor<'_> {
    /// Same as [`PackedOctex::filtered`].
    #[inline]
    pub fn filtered(&mut self, p: Vec3, normal: Option<Vec3>, width: f32, channel: usize) -> Value {
        let t = self.tree;
        if width != self.width {
            self.width = width;
            self.level = t.level_of(width);
            self.cached = None;
        }
        let (d0, frac) = self.level;
        let Some(q) = t.root.lattice(p) else {
            // Outside the root cube: the coarsest value.
            return t.entry_value(self.path[0], normal, channel);
        };
        // Cells agree down to the depth of the highest differing lattice bit.
        let diff = (q[0] ^ self.last[0]) | (q[1] ^ self.last[1]) | (q[2] ^ self.last[2]);
        let shared = if diff == 0 { LATTICE_BITS } else { diff.leading_zeros() - (32 - LATTICE_BITS) } as usize;
        self.last = q;
        if let Some((end, ch, v)) = self.cached {
            if shared >= end && ch == channel {
                return v;
            }
        }
        let mut depth = shared.min(self.len - 1).min(d0 as usize);
        if let Some(g) = &t.grid {
            if depth < g.depth as usize && d0 >= g.depth {
                // Jump to the cell's entry at the grid's depth (or where its path ends).
                let (e, d) = g.entry(q);
                self.path[d] = e;
                depth = d;
                self.gap = d;
            } else if depth < self.gap {
                // A coarse lookup above the grid's depth where the path above is stale.
                depth = 0;
                self.gap = 1;
            }
        }
        let mut v0: Option<Value> = None;
        let mut sided = false;
        loop {
            let e = self.path[depth];
            if depth as u32 == d0 {
                v0 = Some(t.entry_value(e, normal, channel));
                sided = t.sided(e);
            }
            if !e.parent || depth as u32 > d0 {
                self.len = depth + 1;
                let v1 = t.entry_value(e, normal, channel);
                let v = lerp(v0.unwrap_or(v1), v1, frac);
                self.remember(depth, e.node, channel, v, sided || t.sided(e));
                return v;
            }
            let Some(child) = t.child_entry(e.rank as usize, lattice_octant(q, depth as u32)) else {
                self.len = depth + 1;
                let v1 = t.own_value(e.node as usize, Own::Missing(e.rank as usize), normal, channel);
                let v = lerp(v0.unwrap_or(v1), v1, frac);
                // The answer depends on the missing child's cell too (a sibling point in an
                // existing child gets another value): cache it one level deeper.
                self.remember(depth + 1, e.node, channel, v, sided || t.sided(e));
                return v;
            };
            depth += 1;
            self.path[depth] = child;
        }
    }

    /// Caches a result unless it depends on the normal, not only on the cell: the node it
    /// ended at holds normal-tagged samples, or `sided` (a parent it read has side records).
    #[inline(always)]
    fn remember(&mut self, end: usize, node: u32, channel: usize, v: Value, sided: bool) {
        let t = self.tree;
        let tagged = sided || (!t.has_tagged.is_empty() && t.has_tagged.get(node as usize));
        self.cached = if tagged { None } else { Some((end, channel, v)) };
    }

    /// A filtered lookup with either filter: [`Accessor::filtered`] or [`Accessor::smooth`].
    #[inline]
    pub fn sample(&mut self, p: Vec3, normal: Option<Vec3>, width: f32, channel: usize, filter: Filter) -> Value {
        match filter {
            Filter::Box => self.filtered(p, normal, width, channel),
            Filter::Smooth => self.smooth(p, normal, width, channel),
        }
    }

    /// Same as [`PackedOctex::smooth`] ([`Filter::Smooth`]): the eight cells around `p` at
    /// each level come from the accessor's cell cache, which keeps the cells of the last
    /// lookup at every depth and resolves a new cell from its parent cell by one child step
    /// (see `packed/smooth.rs`).
    pub fn smooth(&mut self, p: Vec3, normal: Option<Vec3>, width: f32, channel: usize) -> Value {
        let t = self.tree;
        let (d0, frac) = smooth_level(t.root.size, width, t.max_depth);
        let Some(c0) = smooth_corners(&t.root, p, d0) else {
            return t.entry_value(self.path[0], normal, channel);
        };
        // The box lookups' cached answer is keyed on their last point, which the box lookups'
        // path still holds; smooth lookups leave the path alone.
        self.cached = None;
        let normal_matters = !(t.has_tagged.is_empty() && t.has_sides.is_empty() && t.leaf_codes.is_empty());
        let cache = self.smooth.get_or_insert_with(SmoothCache::new);
        cache.begin(channel, normal, normal_matters);
        let a = smooth_at(t, cache, &c0, p, d0, normal);
        if frac == 0.0 {
            return a;
        }
        let Some(c1) = smooth_corners(&t.root, p, d0 + 1) else { return a };
        let b = smooth_at(t, cache, &c1, p, d0 + 1, normal);
        lerp(a, b, frac)
    }

    /// Point lookup through the cache.
    #[inline]
    pub fn lookup(&mut self, p: Vec3, normal: Option<Vec3>, channel: usize) -> Value {
        self.filtered(p, normal, 0.0, channel)
    }
}

/// The smooth lookup as it was before the cell cache (each cell a descent through the
/// accessor's cached path): the oracle the cache's values are held equal to, bit for bit.
#[cfg(test)]
impl Accessor<'_> {
    pub(crate) fn smooth_by_descents(&mut self, p: Vec3, normal: Option<Vec3>, width: f32, channel: usize) -> Value {
        let t = self.tree;
        let (d0, frac) = smooth_level(t.root.size, width, t.max_depth);
        let Some(c0) = smooth_corners(&t.root, p, d0) else {
            return t.entry_value(self.path[0], normal, channel);
        };
        self.cached = None;
        let a = self.smooth_at_by_descents(&c0, p, d0, normal, channel);
        if frac == 0.0 {
            return a;
        }
        let Some(c1) = smooth_corners(&t.root, p, d0 + 1) else { return a };
        let b = self.smooth_at_by_descents(&c1, p, d0 + 1, normal, channel);
        lerp(a, b, frac)
    }

    fn smooth_at_by_descents(
        &mut self,
        c: &crate::tree::Corners,
        p: Vec3,
        d: u32,
        normal: Option<Vec3>,
        channel: usize,
    ) -> Value {
        let v = crate::tree::blend_corners(c, |_, q| self.cell_value(q, d as usize, normal, channel));
        if let Some(v) = v {
            return v;
        }
        let q = self.tree.root.lattice(p).unwrap_or([0; 3]);
        self.cell_value(q, d as usize, normal, channel).0
    }
    /// The value standing for the cell at lattice point `q` at depth `d` (that of a box
    /// lookup at that level), and whether the cell is on the surface, through the cached
    /// path.
    #[inline]
    fn cell_value(&mut self, q: [u32; 3], d: usize, normal: Option<Vec3>, channel: usize) -> (Value, bool) {
        let t = self.tree;
        let diff = (q[0] ^ self.last[0]) | (q[1] ^ self.last[1]) | (q[2] ^ self.last[2]);
        let shared = if diff == 0 { LATTICE_BITS } else { diff.leading_zeros() - (32 - LATTICE_BITS) } as usize;
        self.last = q;
        let mut depth = shared.min(self.len - 1).min(d);
        if let Some(g) = &t.grid {
            if depth < g.depth as usize && d >= g.depth as usize {
                let (e, gd) = g.entry(q);
                self.path[gd] = e;
                depth = gd;
                self.gap = gd;
            } else if depth < self.gap {
                depth = 0;
                self.gap = 1;
            }
        }
        loop {
            let e = self.path[depth];
            if !e.parent {
                self.len = depth + 1;
                let v = t.own_value(e.node as usize, Own::Leaf((e.node - e.rank) as usize), normal, channel);
                return (v, t.own_faces(e.node as usize, normal));
            }
            if depth == d {
                self.len = depth + 1;
                let pr = e.rank as usize;
                return (t.filtered_for(pr, normal, channel), t.filtered_faces(pr, normal));
            }
            let Some(child) = t.child_entry(e.rank as usize, lattice_octant(q, depth as u32)) else {
                self.len = depth + 1;
                let pr = e.rank as usize;
                // A missing child stands in with the parent's own sample; a parent without
                // one has all its potential children, so the octant is off the surface.
                return if t.has_missing.get(pr) {
                    let v = t.own_value(e.node as usize, Own::Missing(pr), normal, channel);
                    (v, t.own_faces(e.node as usize, normal))
                } else {
                    (t.filtered_for(pr, normal, channel), false)
                };
            };
            depth += 1;
            self.path[depth] = child;
        }
    }
}

/// True when a sample tagged `code` stands for a lookup facing `dir` (unit): untagged, or
/// tagged within the merge threshold (`cos_t`).
#[inline]
pub(crate) fn faces(code: u8, dir: Vec3, cos_t: f32) -> bool {
    normal::decode(code).is_none_or(|n| n.dot(dir) >= cos_t)
}

#[inline]
fn lerp(a: Value, b: Value, t: f32) -> Value {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t, a[3] + (b[3] - a[3]) * t]
}

/// One level of [`Accessor::smooth`]: the cells of `c` at depth `d` blended.
#[inline]
fn smooth_at(
    t: &PackedOctex,
    cache: &mut SmoothCache,
    c: &crate::tree::Corners,
    p: Vec3,
    d: u32,
    normal: Option<Vec3>,
) -> Value {
    if let Some(v) = cache.blend(t, c, d as usize, normal) {
        return v;
    }
    // No cell with weight on the surface: the box value of the point's own cell.
    cache.own_cell(t, d as usize, t.root.lattice(p).unwrap_or([0; 3]), normal)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paint::{Brush, BrushColor, Camera, Session, Settings, Stroke};
    use crate::tree::ChannelType;
    use crate::{mesh, Surface};
    use rand::{Rng, SeedableRng};

    /// The wing painted from above, below and one edge (nodes with two and three
    /// normal-tagged samples, side records at coarse levels), with a second channel in
    /// half floats that the paint leaves at its base value.
    fn painted_wing() -> (Surface, Octex) {
        let m = mesh::builtin("wing").unwrap();
        let surface = Surface::new(&m);
        let b = m.bounds();
        let (w, h) = (320, 240);
        let channels = vec![
            ChannelDesc::color("diffuse", [1.0, 1.0, 1.0]),
            ChannelDesc { name: "spec".into(), ty: ChannelType::Rgba16f, default: [0.25, 0.5, 0.75, 1.0] },
        ];
        let tex = Octex::new(&surface, channels).unwrap();
        let mut s = Session::with_undo_budget(tex, surface.clone(), 0);
        let views = [
            (Vec3::new(0.15, 1.0, 0.1), [0.9, 0.1, 0.1], 12.0),
            (Vec3::new(0.15, -1.0, 0.1), [0.1, 0.2, 0.9], 12.0),
            (Vec3::new(1.0, 0.3, 0.2), [0.1, 0.8, 0.2], 5.0),
        ];
        for (dir, color, rows) in views {
            let cam = Camera::framing(b.center(), b.extent().length() * 0.5, dir, w, h);
            let brush =
                Brush { color: BrushColor::Rgb(color), radius: h as f32 / rows, hardness: 1.0, ..Brush::default() };
            s.apply_stroke(&cam, &Stroke::covering(brush, w as f32, h as f32), &Settings::default()).unwrap();
        }
        (surface, s.into_octex())
    }

    /// The nodes of `t` in the packed form's order (breadth first).
    fn breadth_first(t: &Octex) -> Vec<NodeId> {
        let mut order = vec![Octex::ROOT];
        let mut i = 0;
        while i < order.len() {
            order.extend(t.children(order[i]).map(|(_, c)| c));
            i += 1;
        }
        order
    }

    fn random_dir(rng: &mut impl Rng) -> Vec3 {
        loop {
            let d = Vec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
            if let Some(n) = d.try_normalize() {
                return n;
            }
        }
    }

    #[test]
    fn each_nodes_reads_are_the_editable_trees_bit_for_bit() {
        let (_, t) = painted_wing();
        let p = t.pack();
        let order = breadth_first(&t);
        assert_eq!(order.len(), p.node_count());
        let cos_t = t.normal_threshold_deg().to_radians().cos();
        let mut rng = rand::rngs::StdRng::seed_from_u64(20021);
        let (mut three, mut tagged, mut sided, mut missing) = (0, 0, 0, 0);
        for (idx, &id) in order.iter().enumerate() {
            let (rank, parent) = p.is_parent.rank_get(idx);
            let count = t.sample_count(id);
            three += usize::from(count >= 3);
            tagged += usize::from(count >= 2);
            let sides = if parent { t.side_records(id) } else { None };
            sided += usize::from(sides.is_some());
            let has_missing = parent && t.child_mask(id) != t.potential_mask(id);
            missing += usize::from(has_missing);
            // The tree's own normals, their opposites, random ones and none.
            let mut normals: Vec<Option<Vec3>> = vec![None, Some(Vec3::Y), Some(-Vec3::Y), Some(Vec3::X)];
            normals.extend((0..6).map(|_| Some(random_dir(&mut rng))));
            for n in normals {
                let dir = n.and_then(|d| d.try_normalize());
                let faces_code = |code: u8| dir.is_none_or(|d| faces(code, d, cos_t));
                let own_code = t.own_facing(id.0, t.pick_sample(id.0, n));
                let filtered_code = match (&sides, dir) {
                    (_, None) => normal::UNTAGGED,
                    (Some(list), Some(d)) => list[crate::tree::pick_side(list.iter().map(|s| s.0), d, cos_t)].0,
                    (None, Some(_)) => t.subtree_direction(id),
                };
                for c in 0..2 {
                    if parent {
                        assert_eq!(
                            p.filtered_for(rank, n, c).map(f32::to_bits),
                            t.filtered_for(id, n, c).map(f32::to_bits)
                        );
                        // (A parent whose children all exist holds no sample: its filtered
                        // one answers, whatever tagged samples it kept from before its split.)
                        let own = if has_missing { t.node_value(id, n, c) } else { t.filtered_for(id, n, c) };
                        assert_eq!(p.own_value(idx, Own::Missing(rank), n, c).map(f32::to_bits), own.map(f32::to_bits));
                    } else {
                        let v = p.own_value(idx, Own::Leaf(idx - rank), n, c);
                        assert_eq!(
                            v.map(f32::to_bits),
                            t.node_value(id, n, c).map(f32::to_bits),
                            "leaf {idx} normal {n:?}"
                        );
                    }
                }
                if parent {
                    assert_eq!(p.filtered_faces(rank, n), faces_code(filtered_code), "parent {idx} normal {n:?}");
                }
                if !parent || has_missing {
                    assert_eq!(p.own_faces(idx, n), faces_code(own_code), "node {idx} normal {n:?}");
                } else {
                    assert_eq!(p.own_faces(idx, n), faces_code(filtered_code), "parent {idx} normal {n:?}");
                }
            }
        }
        // The fixture has what the test is about.
        assert!(three > 0 && tagged > 50 && sided > 5 && missing > 50, "{three} {tagged} {sided} {missing}");
        assert!(!p.missing_same.is_empty(), "some missing children's samples are their parents' filtered ones");
    }

    /// Points for smooth lookups on `t`'s surface: scan-like runs (each point a small step
    /// from the one before, as neighbouring pixels), jumps, points off the surface and
    /// outside the root cube; with normals (the surface's, flipped, random, none), widths
    /// (finest to the root) and channels switching as a renderer's do.
    fn smooth_probe(surface: &Surface, root: RootCube, n: usize, seed: u64) -> Vec<(Vec3, Option<Vec3>, f32, usize)> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut out = Vec::with_capacity(n);
        let (mut p, mut step, mut w, mut face) = (Vec3::ZERO, Vec3::ZERO, 0.0, Vec3::Z);
        for i in 0..n {
            if i % 64 == 0 {
                let k = rng.gen_range(0..surface.len() as u32);
                let [a, b, c] = *surface.triangle(k);
                let (u, v) = (rng.gen_range(0.0..0.5f32), rng.gen_range(0.0..0.5f32));
                p = match rng.gen_range(0..10) {
                    0 => root.origin + Vec3::new(rng.gen(), rng.gen(), rng.gen()) * root.size,
                    1 => root.origin - Vec3::splat(0.01),
                    _ => a + (b - a) * u + (c - a) * v + random_dir(&mut rng) * rng.gen_range(0.0..0.002),
                };
                face = (b - a).cross(c - a).normalize_or_zero();
                w = [0.0, 0.0005, 0.002, 0.004, 0.01, 0.05, 0.3, 2.0][rng.gen_range(0..8)];
                step = random_dir(&mut rng) * [0.0, 0.0003, 0.001, 0.004][rng.gen_range(0..4)];
            }
            p += step;
            let normal = match rng.gen_range(0..4) {
                0 => None,
                1 => Some(face),
                2 => Some(-face),
                _ => Some(random_dir(&mut rng)),
            };
            out.push((p, normal, w, usize::from(rng.gen_bool(0.3))));
        }
        out
    }

    #[test]
    fn smooth_lookups_through_the_cell_cache_are_the_descents_bit_for_bit() {
        // The wing painted on both sides and an edge: normal-tagged samples, side records,
        // facings, missing children; two channels (8-bit and half floats).
        let (surface, t) = painted_wing();
        let with = t.pack();
        assert!(with.grid_depth().is_some(), "the fixture has a top-level grid");
        let without = with.clone().without_grid();
        let probe = smooth_probe(&surface, t.root_cube(), 40_000, 20021);
        let mut shuffled = probe.clone();
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        for i in (1..shuffled.len()).rev() {
            shuffled.swap(i, rng.gen_range(0..=i));
        }
        let (mut off_surface, mut blended) = (0, 0);
        for p in [&with, &without] {
            for points in [&probe, &shuffled] {
                // One accessor for the whole run (its cache carried from lookup to lookup),
                // and the one-at-a-time descents on another.
                let (mut fast, mut slow) = (p.accessor(), p.accessor());
                for (i, &(q, n, w, c)) in points.iter().enumerate() {
                    let v = fast.smooth(q, n, w, c);
                    let e = slow.smooth_by_descents(q, n, w, c);
                    assert_eq!(
                        v.map(f32::to_bits),
                        e.map(f32::to_bits),
                        "lookup {i} at {q} normal {n:?} width {w} channel {c}"
                    );
                    // Box lookups between smooth ones on one accessor keep their own answers.
                    if i % 7 == 0 {
                        assert_eq!(fast.filtered(q, n, w, c), p.filtered(q, n, w, c));
                    }
                    off_surface += usize::from(p.root.lattice(q).is_none());
                    blended += usize::from(v != p.filtered(q, n, w, c));
                }
            }
        }
        // The probe reached outside the root, and smooth values differ from box ones.
        assert!(off_surface > 100 && blended > 10_000, "{off_surface} {blended}");
        // The editable tree (independent code) agrees on a sample of them.
        let finest = t.max_depth();
        let mut a = with.accessor();
        for &(q, n, w, c) in probe.iter().step_by(7) {
            let v = a.smooth(q, n, w, c);
            let e = t.smooth_below(q, n, w, c, finest);
            assert!((0..4).all(|k| (v[k] - e[k]).abs() < 1e-6), "at {q} width {w}: {v:?} vs editable {e:?}");
        }
    }

    #[test]
    fn stored_samples_survive_decoding_and_encoding_again() {
        // The packed form stores the tagged samples and side records from their decoded
        // values: every finite stored sample must come back as the same bytes.
        for ty in ChannelType::ALL {
            let b = ty.bytes();
            let mut checked = 0;
            let mut bytes = [0u8; 8];
            let mut rng = rand::rngs::StdRng::seed_from_u64(20021);
            for k in 0..200_000u32 {
                // Every 16-bit pattern in each component position, then random ones.
                if k < 65_536 {
                    for (i, x) in bytes[..b].iter_mut().enumerate() {
                        *x = (k >> (8 * (i % 2))) as u8;
                    }
                } else {
                    rng.fill(&mut bytes[..b]);
                }
                if !ty.stored_is_finite(&bytes[..b]) {
                    continue;
                }
                let mut again = [0u8; 8];
                ty.encode(ty.decode(&bytes[..b]), &mut again[..b]);
                assert_eq!(again[..b], bytes[..b], "{ty:?}");
                checked += 1;
            }
            assert!(checked > 100_000, "{ty:?}: {checked}");
        }
    }

    #[test]
    fn sparse_bits_rank_counts_the_bits_below() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(20021);
        for (len, p) in [(1, 1.0), (700, 0.01), (3000, 0.3), (5000, 0.99)] {
            let bits: Vec<bool> = (0..len).map(|_| rng.gen_bool(p)).collect();
            let s = SparseBits::from_bits(&bits);
            assert_eq!(s.is_empty(), !bits.contains(&true));
            let mut below = 0;
            for (i, &bit) in bits.iter().enumerate() {
                if !s.is_empty() {
                    assert_eq!(s.get(i), bit);
                    assert_eq!(s.rank(i), below, "rank({i}) of {len}");
                    assert_eq!(s.rank_through(i), below + usize::from(bit), "rank_through({i}) of {len}");
                }
                below += usize::from(bit);
            }
        }
        assert!(SparseBits::from_bits(&[false; 100]).is_empty());
    }

    #[test]
    fn rank_bits_rank_counts_the_bits_below() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(20022);
        // Lengths at and across the blocks' and words' ends, sparse to full.
        for (len, p) in [(1, 1.0), (63, 0.5), (64, 1.0), (255, 0.5), (256, 1.0), (257, 0.7), (4000, 0.05), (5000, 0.99)]
        {
            let bits: Vec<bool> = (0..len).map(|_| rng.gen_bool(p)).collect();
            let r = RankBits::from_bits(&bits);
            assert_eq!(r.len, len);
            let mut below = 0;
            for (i, &bit) in bits.iter().enumerate() {
                assert_eq!(r.get(i), bit, "get({i}) of {len}");
                assert_eq!(r.rank_get(i), (below, bit), "rank_get({i}) of {len}");
                assert!(std::ptr::eq(r.block_of(i).unwrap(), &r.blocks[i / RANK_BLOCK]));
                below += usize::from(bit);
            }
            assert_eq!(r.bytes(), len.div_ceil(RANK_BLOCK) * 40, "32 bytes a block and 8 of directory");
        }
        // A block never crosses a cache line.
        let r = RankBits::from_bits(&[true; 1000]);
        assert!(r.blocks.iter().all(|b| (b as *const RankBlock as usize) % 32 == 0));
    }

    #[test]
    fn child_masks_give_each_parents_first_child_as_a_running_count() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(20023);
        // Lengths at and across the lines' ends; masks of every weight, empty ones too.
        for len in [1, 31, 32, 33, 64, 65, 1000] {
            let masks: Vec<u8> = (0..len).map(|_| rng.gen()).collect();
            let mut m = ChildMasks::default();
            // The first child of each parent: the root's children start at node 1.
            let mut first = Vec::with_capacity(len);
            let mut next = 1u32;
            for &mask in &masks {
                first.push(next);
                m.push(mask, next);
                next += mask.count_ones();
            }
            assert_eq!(m.len(), len);
            for pr in 0..len {
                assert_eq!(m.get(pr), (first[pr], masks[pr]), "parent {pr} of {len}");
                assert!(m.line_of(pr).is_some());
            }
            assert_eq!(m.bytes(), len.div_ceil(MASKS_PER_LINE) * 36, "a 32-byte line and a number per 32 parents");
            assert!(
                m.lines.iter().all(|l| (l as *const MaskLine as usize) % 32 == 0),
                "lines never cross a cache line"
            );
        }
        // The largest first child a line can hold.
        let mut m = ChildMasks::default();
        m.push(0xff, u32::MAX - 8);
        m.push(0x01, u32::MAX);
        assert_eq!(m.get(1), (u32::MAX, 0x01));
    }

    #[test]
    fn run_codes_give_back_their_sequence() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(20021);
        for (len, change) in [(1, 0.5), (64, 0.0), (256, 1.0), (1000, 0.1), (4097, 0.5)] {
            let mut c = 7u8;
            let seq: Vec<u8> = (0..len)
                .map(|_| {
                    if rng.gen_bool(change) {
                        c = rng.gen();
                    }
                    c
                })
                .collect();
            let r = RunCodes::new(&seq);
            assert!(!r.is_empty());
            for (i, &x) in seq.iter().enumerate() {
                assert_eq!(r.get(i), x, "entry {i} of {len}");
            }
        }
        assert!(RunCodes::new(&[]).is_empty());
    }
}
