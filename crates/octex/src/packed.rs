//! [`PackedOctex`]: the compact, read-only, linearised form of an octex (NanoVDB beside
//! OpenVDB), used for rendering, lookups from the command line, and memory figures.
//!
//! Nodes are numbered breadth first, each parent's existing children consecutive in octant
//! order. Per node only one bit says whether it is a parent; a parent's record is a 32-bit
//! index of its first child and an 8-bit child mask (5 bytes), found from the node number
//! by a rank query over those bits. Leaves carry nothing but their samples, stored densely
//! by leaf rank. Parents carry their filtered (MIP) sample and, only when some potential
//! children are missing, the sample that stands for them. Normal-tagged samples sit in a
//! small sorted side table flagged by one more bit per node.

use glam::Vec3;

use crate::tree::{
    blend_corners, lattice_octant, normal, smooth_corners, smooth_level, ChannelDesc, Filter, NodeId, Octex, RootCube,
    Value, LATTICE_BITS,
};

/// A bit vector with a rank directory interleaved with the bits (one cache line holds both).
#[derive(Debug, Clone, Default, PartialEq)]
struct RankBits {
    blocks: Vec<RankBlock>,
    len: usize,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct RankBlock {
    word: u64,
    /// Set bits before this word.
    rank: u32,
}

impl RankBits {
    fn from_bits(bits: &[bool]) -> RankBits {
        let mut blocks = vec![RankBlock::default(); bits.len().div_ceil(64)];
        for (i, &b) in bits.iter().enumerate() {
            if b {
                blocks[i >> 6].word |= 1 << (i & 63);
            }
        }
        let mut acc = 0u32;
        for b in &mut blocks {
            b.rank = acc;
            acc += b.word.count_ones();
        }
        RankBits { blocks, len: bits.len() }
    }

    #[inline(always)]
    fn get(&self, i: usize) -> bool {
        self.blocks[i >> 6].word >> (i & 63) & 1 != 0
    }

    /// Number of set bits before `i`, and bit `i`.
    #[inline(always)]
    fn rank_get(&self, i: usize) -> (usize, bool) {
        let b = self.blocks[i >> 6];
        let below = b.word & ((1u64 << (i & 63)) - 1);
        (b.rank as usize + below.count_ones() as usize, b.word >> (i & 63) & 1 != 0)
    }

    /// Number of set bits before `i`.
    #[inline(always)]
    fn rank(&self, i: usize) -> usize {
        self.rank_get(i).0
    }

    fn bytes(&self) -> usize {
        self.blocks.len() * std::mem::size_of::<RankBlock>()
    }
}

#[derive(Debug, Clone, PartialEq)]
struct PackedChannel {
    desc: ChannelDesc,
    /// Leaf samples by leaf rank.
    leaves: Vec<u8>,
    /// Parent filtered samples by parent rank.
    filtered: Vec<u8>,
    /// Samples for missing children, by rank among parents that have missing children.
    missing: Vec<u8>,
}

/// Normal-tagged samples of one node: (normal code, one value per channel) for every sample
/// of the node, primary first.
#[derive(Debug, Clone, PartialEq)]
struct TaggedSamples {
    node: u32,
    samples: Vec<(u8, Vec<Value>)>,
    /// The sample a lookup without a normal takes (as the editable form picks it).
    without_normal: u8,
}

/// The compact read-only octex. Build one with [`Octex::pack`].
#[derive(Debug, Clone, PartialEq)]
pub struct PackedOctex {
    root: RootCube,
    is_parent: RankBits,
    /// Per parent (by parent rank), [`PARENT_RECORD`] bytes: the index of its first child
    /// (u32 LE) and its child mask.
    parents: Vec<[u8; PARENT_RECORD]>,
    has_missing: RankBits,
    has_tagged: RankBits,
    tagged: Vec<TaggedSamples>,
    channels: Vec<PackedChannel>,
    max_depth: u8,
    normal_cos: f32,
    /// Parents (by parent rank) with normal-tagged filtered samples: thin parts, whose sides
    /// a lookup with a normal reads apart at that level.
    has_sides: RankBits,
    /// Their side records, by rank among those parents: (normal code, one value per channel);
    /// [`normal::UNTAGGED`] for the untagged samples' record.
    sides: Vec<Vec<(u8, Vec<Value>)>>,
    /// For trees with normal-tagged samples (empty otherwise): each node's primary sample's
    /// normal code, by node number, and each parent's direction (that of the tagged samples
    /// below it), by parent rank. Smooth lookups skip neighbour cells of another side.
    codes: Vec<u8>,
    parent_dirs: Vec<u8>,
    /// The path entries at a fixed depth, one per cell, so that a lookup starts there
    /// instead of at the root (`None` for trees too small to gain from it).
    grid: Option<TopGrid>,
}

/// Bytes of a parent's record: the child index and mask. Storing the first child's parent
/// rank and a parent mask too (10 bytes) would save each descent step its read of the
/// child's rank from the parent bits, but costs 1.7 bytes per leaf on the random-texel
/// square, past the 1.5x-of-2D memory target; that read mostly hits L2 (the bits take 0.25
/// bytes per node).
const PARENT_RECORD: usize = 5;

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
        let mut parents: Vec<[u8; PARENT_RECORD]> = Vec::new();
        let mut has_missing = Vec::new();
        let mut has_sides = Vec::new();
        let mut sides = Vec::new();
        let mut codes = Vec::new();
        let mut parent_dirs = Vec::new();
        let mut has_tagged = Vec::with_capacity(order.len());
        let mut tagged = Vec::new();
        let mut channels: Vec<PackedChannel> = self
            .channels()
            .into_iter()
            .map(|desc| PackedChannel { desc, leaves: Vec::new(), filtered: Vec::new(), missing: Vec::new() })
            .collect();
        let mut next = 1u32;
        let mut max_depth = 0u8;
        for (idx, &n) in order.iter().enumerate() {
            let id = NodeId(n);
            let leaf = self.is_leaf(id);
            max_depth = max_depth.max(self.depth(id));
            is_parent.push(!leaf);
            // (The facing of a lone untagged sample: smooth lookups skip a cell facing away.)
            codes.push(self.own_facing(n, crate::tree::SampleRef::Primary));
            if !leaf {
                parent_dirs.push(self.subtree_direction(id));
            }
            let count = self.sample_count(id);
            has_tagged.push(count > 1);
            if count > 1 {
                let samples = (0..self.channel_count()).map(|c| self.node_samples(id, c)).collect::<Vec<_>>();
                let per_sample = (0..count)
                    .map(|s| {
                        let code = samples[0][s].0.map_or(normal::UNTAGGED, normal::encode);
                        (code, samples.iter().map(|ch| ch[s].1).collect())
                    })
                    .collect();
                let without_normal = match self.pick_without_normal(n) {
                    crate::tree::SampleRef::Primary => 0,
                    crate::tree::SampleRef::Extra(i) => i as u8 + 1,
                };
                tagged.push(TaggedSamples { node: idx as u32, samples: per_sample, without_normal });
            }
            let enc = |ch: &mut PackedChannel, v: Value, which: u8| {
                let b = ch.desc.ty.bytes();
                let buf = match which {
                    0 => &mut ch.leaves,
                    1 => &mut ch.filtered,
                    _ => &mut ch.missing,
                };
                let at = buf.len();
                buf.resize(at + b, 0);
                ch.desc.ty.encode(v, &mut buf[at..]);
            };
            if leaf {
                for (c, ch) in channels.iter_mut().enumerate() {
                    enc(ch, self.node_value(id, None, c), 0);
                }
            } else {
                let mask = self.child_mask(id);
                let b = next.to_le_bytes();
                parents.push([b[0], b[1], b[2], b[3], mask]);
                next += mask.count_ones();
                let missing = mask != self.potential_mask(id);
                has_missing.push(missing);
                let side_list = self.side_records(id);
                has_sides.push(side_list.is_some());
                sides.extend(side_list);
                for (c, ch) in channels.iter_mut().enumerate() {
                    enc(ch, self.filtered_value(id, c), 1);
                    if missing {
                        enc(ch, self.node_value(id, None, c), 2);
                    }
                }
            }
        }
        let any_tag = codes.iter().chain(&parent_dirs).any(|&c| c != normal::UNTAGGED) || !tagged.is_empty();
        for ch in &mut channels {
            ch.leaves.shrink_to_fit();
            ch.filtered.shrink_to_fit();
            ch.missing.shrink_to_fit();
        }
        let mut packed = PackedOctex {
            root: self.root_cube(),
            is_parent: RankBits::from_bits(&is_parent),
            parents,
            has_missing: RankBits::from_bits(&has_missing),
            has_tagged: RankBits::from_bits(&has_tagged),
            tagged,
            channels,
            max_depth,
            normal_cos: self.normal_threshold_deg().to_radians().cos(),
            // Most trees have no thin part with two painted sides: no bits then.
            has_sides: if sides.is_empty() { RankBits::default() } else { RankBits::from_bits(&has_sides) },
            sides,
            codes: if any_tag { codes } else { Vec::new() },
            parent_dirs: if any_tag { parent_dirs } else { Vec::new() },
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

    /// Bytes of all parts.
    pub fn memory_bytes(&self) -> usize {
        self.is_parent.bytes()
            + self.parents.len() * PARENT_RECORD
            + self.has_missing.bytes()
            + self.has_tagged.bytes()
            + self.has_sides.bytes()
            + self.codes.len()
            + self.parent_dirs.len()
            + self.sides.iter().map(|s| 24 + s.len() * (1 + 24 + 16 * self.channels.len())).sum::<usize>()
            + self.tagged.iter().map(|t| 8 + t.samples.len() * (1 + 24 + 16 * self.channels.len())).sum::<usize>()
            + self.channels.iter().map(|c| c.leaves.len() + c.filtered.len() + c.missing.len()).sum::<usize>()
            + self.grid_bytes()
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
        self.is_parent.bytes() + self.parents.len() * PARENT_RECORD + self.has_missing.bytes() + self.has_tagged.bytes()
    }

    #[inline]
    fn own_value(&self, node: usize, own: Own, normal: Option<Vec3>, channel: usize) -> Value {
        if !self.tagged.is_empty() && self.has_tagged.get(node) {
            if let Ok(i) = self.tagged.binary_search_by_key(&(node as u32), |t| t.node) {
                return self.pick_tagged(&self.tagged[i], normal, channel);
            }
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
                let k = self.has_missing.rank(pr);
                ch.desc.ty.decode(&ch.missing[k * b..k * b + b])
            }
        }
    }

    fn pick_tagged(&self, t: &TaggedSamples, normal_dir: Option<Vec3>, channel: usize) -> Value {
        t.samples[self.pick_tagged_index(t, normal_dir)].1[channel]
    }

    fn pick_tagged_index(&self, t: &TaggedSamples, normal_dir: Option<Vec3>) -> usize {
        let dir = normal_dir.and_then(|d| d.try_normalize());
        let mut best: Option<(usize, f32)> = None;
        let mut untagged = None;
        for (i, (code, _)) in t.samples.iter().enumerate() {
            match normal::decode(*code) {
                None => {
                    untagged.get_or_insert(i);
                }
                Some(nd) => {
                    if let Some(d) = dir {
                        let c = nd.dot(d);
                        if best.is_none_or(|(_, bc)| c > bc) {
                            best = Some((i, c));
                        }
                    }
                }
            }
        }
        match (dir, best, untagged) {
            (None, _, _) => usize::from(t.without_normal),
            (Some(_), Some((i, c)), _) if c >= self.normal_cos => i,
            (Some(_), _, Some(u)) => u,
            (Some(_), Some((i, _)), None) => i,
            _ => 0,
        }
    }

    /// True when the sample a lookup facing `normal` reads from node `node`'s own samples
    /// faces it (tagged within the merge threshold, or untagged): a cell whose sample belongs
    /// to another side of a thin part does not stand for this lookup's side.
    #[inline]
    fn own_faces(&self, node: usize, normal: Option<Vec3>) -> bool {
        if self.codes.is_empty() {
            return true;
        }
        let Some(dir) = normal.and_then(|d| d.try_normalize()) else { return true };
        let code = if self.has_tagged.get(node) {
            match self.tagged.binary_search_by_key(&(node as u32), |t| t.node) {
                Ok(i) => {
                    let t = &self.tagged[i];
                    t.samples[self.pick_tagged_index(t, Some(dir))].0
                }
                Err(_) => self.codes[node],
            }
        } else {
            self.codes[node]
        };
        faces(code, dir, self.normal_cos)
    }

    /// [`PackedOctex::own_faces`] for a parent's filtered sample (its side record, or the
    /// direction of the tagged samples below it).
    #[inline]
    fn filtered_faces(&self, parent_rank: usize, normal: Option<Vec3>) -> bool {
        if self.codes.is_empty() {
            return true;
        }
        let Some(dir) = normal.and_then(|d| d.try_normalize()) else { return true };
        let code = if !self.sides.is_empty() && self.has_sides.get(parent_rank) {
            let list = &self.sides[self.has_sides.rank(parent_rank)];
            list[crate::tree::pick_side(list.iter().map(|s| s.0), dir, self.normal_cos)].0
        } else {
            self.parent_dirs[parent_rank]
        };
        faces(code, dir, self.normal_cos)
    }

    /// The filtered sample of the parent of rank `parent_rank` as a lookup facing `normal`
    /// reads it.
    #[inline(always)]
    fn filtered_for(&self, parent_rank: usize, normal: Option<Vec3>, channel: usize) -> Value {
        if !self.sides.is_empty() && self.has_sides.get(parent_rank) {
            if let Some(dir) = normal.and_then(|d| d.try_normalize()) {
                let list = &self.sides[self.has_sides.rank(parent_rank)];
                let i = crate::tree::pick_side(list.iter().map(|s| s.0), dir, self.normal_cos);
                return list[i].1[channel];
            }
        }
        self.filtered_of(parent_rank, channel)
    }

    /// True when a lookup facing some normal may read a side record at path entry `e`
    /// (then its answer depends on the normal).
    #[inline(always)]
    fn sided(&self, e: PathEntry) -> bool {
        e.parent && !self.sides.is_empty() && self.has_sides.get(e.rank as usize)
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
        let r = &self.parents[pr];
        let mask = r[4];
        if mask & (1 << o) == 0 {
            return None;
        }
        let base = u32::from_le_bytes([r[0], r[1], r[2], r[3]]);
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
            blocks: [Block::default(); 2],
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
    /// The cells of the last smooth lookup at each of two levels (by depth parity: the two
    /// levels one lookup blends).
    blocks: [Block; 2],
}

/// The eight cells of a smooth lookup at one level and what stands for each (by corner
/// bits: x, y, z), for the next lookup to reuse.
#[derive(Debug, Clone, Copy, Default)]
struct Block {
    depth: u32,
    base: [i64; 3],
    channel: usize,
    normal: Option<Vec3>,
    /// Which of `values` were computed (corners of no weight are not).
    have: u8,
    values: [(Value, bool); 8],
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
        let tagged = sided || (!t.tagged.is_empty() && t.has_tagged.get(node as usize));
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
    /// each level are found through the cached path, in an order where each shares most of
    /// its path with the one before.
    pub fn smooth(&mut self, p: Vec3, normal: Option<Vec3>, width: f32, channel: usize) -> Value {
        let t = self.tree;
        let (d0, frac) = smooth_level(t.root.size, width, t.max_depth);
        let Some(c0) = smooth_corners(&t.root, p, d0) else {
            return t.entry_value(self.path[0], normal, channel);
        };
        // The box lookups' cached answer is keyed on their last point, which this moves.
        self.cached = None;
        let a = self.smooth_at(&c0, p, d0, normal, channel);
        if frac == 0.0 {
            return a;
        }
        let Some(c1) = smooth_corners(&t.root, p, d0 + 1) else { return a };
        let b = self.smooth_at(&c1, p, d0 + 1, normal, channel);
        lerp(a, b, frac)
    }

    /// One level of [`Accessor::smooth`].
    #[inline]
    fn smooth_at(&mut self, c: &crate::tree::Corners, p: Vec3, d: u32, normal: Option<Vec3>, channel: usize) -> Value {
        // The eight cells of the last lookup at this level (coherent lookups share most of
        // them): reuse those that are still among the eight, fetch the others.
        let t = self.tree;
        let b = (d & 1) as usize;
        let old = self.blocks[b];
        let normal_free = t.tagged.is_empty() && t.sides.is_empty() && t.codes.is_empty();
        let reuse = old.have != 0 && old.depth == d && old.channel == channel && (normal_free || old.normal == normal);
        let mut new = Block { depth: d, base: c.base, channel, normal, have: 0, values: [([0.0; 4], false); 8] };
        let v = blend_corners(c, |slot, q| {
            let k = crate::tree::GRAY[slot];
            let cell = [c.base[0] + (k & 1) as i64, c.base[1] + (k >> 1 & 1) as i64, c.base[2] + (k >> 2 & 1) as i64];
            let rel = [cell[0] - old.base[0], cell[1] - old.base[1], cell[2] - old.base[2]];
            let cv = if reuse && rel.iter().all(|&r| r == 0 || r == 1) {
                let j = (rel[0] | rel[1] << 1 | rel[2] << 2) as usize;
                if old.have & (1 << j) != 0 {
                    Some(old.values[j])
                } else {
                    None
                }
            } else {
                None
            };
            let cv = cv.unwrap_or_else(|| self.cell_value(q, d as usize, normal, channel));
            new.values[k] = cv;
            new.have |= 1 << k;
            cv
        });
        self.blocks[b] = new;
        if let Some(v) = v {
            return v;
        }
        // No cell with weight on the surface: the box value of the point's own cell.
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

    /// Point lookup through the cache.
    #[inline]
    pub fn lookup(&mut self, p: Vec3, normal: Option<Vec3>, channel: usize) -> Value {
        self.filtered(p, normal, 0.0, channel)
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
