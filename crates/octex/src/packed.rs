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

use crate::geom::Aabb;
use crate::tree::{normal, ChannelDesc, NodeId, Octex, RootCube, Value};

/// A bit vector with a rank directory (one u32 per 64 bits).
#[derive(Debug, Clone, Default, PartialEq)]
struct RankBits {
    words: Vec<u64>,
    ranks: Vec<u32>,
    len: usize,
}

impl RankBits {
    fn from_bits(bits: &[bool]) -> RankBits {
        let mut words = vec![0u64; bits.len().div_ceil(64)];
        for (i, &b) in bits.iter().enumerate() {
            if b {
                words[i >> 6] |= 1 << (i & 63);
            }
        }
        let mut ranks = Vec::with_capacity(words.len());
        let mut acc = 0u32;
        for w in &words {
            ranks.push(acc);
            acc += w.count_ones();
        }
        RankBits { words, ranks, len: bits.len() }
    }

    #[inline]
    fn get(&self, i: usize) -> bool {
        self.words[i >> 6] >> (i & 63) & 1 != 0
    }

    /// Number of set bits before `i`.
    #[inline]
    fn rank(&self, i: usize) -> usize {
        let w = self.words[i >> 6] & ((1u64 << (i & 63)) - 1);
        self.ranks[i >> 6] as usize + w.count_ones() as usize
    }

    fn bytes(&self) -> usize {
        self.words.len() * 8 + self.ranks.len() * 4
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
}

/// The compact read-only octex. Build one with [`Octex::pack`].
#[derive(Debug, Clone, PartialEq)]
pub struct PackedOctex {
    root: RootCube,
    is_parent: RankBits,
    child_base: Vec<u32>,
    child_mask: Vec<u8>,
    has_missing: RankBits,
    has_tagged: RankBits,
    tagged: Vec<TaggedSamples>,
    channels: Vec<PackedChannel>,
    max_depth: u8,
    normal_cos: f32,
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
        let mut child_base = Vec::new();
        let mut child_mask = Vec::new();
        let mut has_missing = Vec::new();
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
            let count = self.sample_count(id);
            has_tagged.push(count > 1);
            if count > 1 {
                let samples = (0..self.channel_count())
                    .map(|c| self.node_samples(id, c))
                    .collect::<Vec<_>>();
                let per_sample = (0..count)
                    .map(|s| {
                        let code = samples[0][s].0.map_or(normal::UNTAGGED, normal::encode);
                        (code, samples.iter().map(|ch| ch[s].1).collect())
                    })
                    .collect();
                tagged.push(TaggedSamples { node: idx as u32, samples: per_sample });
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
                child_base.push(next);
                child_mask.push(mask);
                next += mask.count_ones();
                let missing = mask != self.potential_mask(id);
                has_missing.push(missing);
                for (c, ch) in channels.iter_mut().enumerate() {
                    enc(ch, self.filtered_value(id, c), 1);
                    if missing {
                        enc(ch, self.node_value(id, None, c), 2);
                    }
                }
            }
        }
        for ch in &mut channels {
            ch.leaves.shrink_to_fit();
            ch.filtered.shrink_to_fit();
            ch.missing.shrink_to_fit();
        }
        PackedOctex {
            root: self.root_cube(),
            is_parent: RankBits::from_bits(&is_parent),
            child_base,
            child_mask,
            has_missing: RankBits::from_bits(&has_missing),
            has_tagged: RankBits::from_bits(&has_tagged),
            tagged,
            channels,
            max_depth,
            normal_cos: self.normal_threshold_deg().to_radians().cos(),
        }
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
        self.is_parent.len - self.child_base.len()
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
            + self.child_base.len() * 4
            + self.child_mask.len()
            + self.has_missing.bytes()
            + self.has_tagged.bytes()
            + self.tagged.iter().map(|t| 8 + t.samples.len() * (1 + 24 + 16 * self.channels.len())).sum::<usize>()
            + self.channels.iter().map(|c| c.leaves.len() + c.filtered.len() + c.missing.len()).sum::<usize>()
    }

    /// Bytes of the structure alone (no samples).
    pub fn structure_bytes(&self) -> usize {
        self.is_parent.bytes() + self.child_base.len() * 5 + self.has_missing.bytes() + self.has_tagged.bytes()
    }

    #[inline]
    fn own_value(&self, node: usize, own: Own, normal: Option<Vec3>, channel: usize) -> Value {
        if self.has_tagged.get(node) {
            if let Ok(i) = self.tagged.binary_search_by_key(&(node as u32), |t| t.node) {
                return self.pick_tagged(&self.tagged[i], normal, channel);
            }
        }
        let ch = &self.channels[channel];
        let b = ch.desc.ty.bytes();
        match own {
            Own::Leaf(k) => ch.desc.ty.decode(&ch.leaves[k * b..k * b + b]),
            Own::Missing(pr) => {
                let k = self.has_missing.rank(pr);
                ch.desc.ty.decode(&ch.missing[k * b..k * b + b])
            }
        }
    }

    fn pick_tagged(&self, t: &TaggedSamples, normal_dir: Option<Vec3>, channel: usize) -> Value {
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
        let i = match (dir, best, untagged) {
            (None, _, Some(u)) => u,
            (None, _, None) => 0,
            (Some(_), Some((i, c)), _) if c >= self.normal_cos => i,
            (Some(_), _, Some(u)) => u,
            (Some(_), Some((i, _)), None) => i,
            _ => 0,
        };
        t.samples[i].1[channel]
    }

    #[inline]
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
    pub fn filtered(&self, p: Vec3, normal: Option<Vec3>, width: f32, channel: usize) -> Value {
        let (d0, t) = self.level_of(width);
        let cell = self.root.cell();
        self.filtered_from(0, 0, cell, p, normal, d0, t, channel)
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

    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn filtered_from(&self, mut node: usize, mut depth: u32, mut cell: Aabb, p: Vec3, normal: Option<Vec3>, d0: u32, t: f32, channel: usize) -> Value {
        if !cell.contains(p) && depth == 0 {
            // Outside the root: the coarsest value.
            return if self.is_parent.get(0) { self.filtered_of(0, channel) } else { self.own_value(0, Own::Leaf(0), normal, channel) };
        }
        let mut v0: Option<Value> = None;
        loop {
            let parent = self.is_parent.get(node);
            let pr = if parent { self.is_parent.rank(node) } else { 0 };
            let here = |s: &Self| if parent { s.filtered_of(pr, channel) } else { s.own_value(node, Own::Leaf(node - s.is_parent.rank(node)), normal, channel) };
            if depth == d0 {
                v0 = Some(here(self));
            }
            if !parent || depth > d0 {
                let v1 = here(self);
                return lerp(v0.unwrap_or(v1), v1, t);
            }
            let c = cell.center();
            let o = (p.x >= c.x) as u32 | ((p.y >= c.y) as u32) << 1 | ((p.z >= c.z) as u32) << 2;
            let mask = self.child_mask[pr];
            if mask & (1 << o) == 0 {
                let v1 = self.own_value(node, Own::Missing(pr), normal, channel);
                return lerp(v0.unwrap_or(v1), v1, t);
            }
            node = self.child_base[pr] as usize + (mask & ((1u8 << o) - 1)).count_ones() as usize;
            cell = cell.octant(o as usize);
            depth += 1;
        }
    }

    /// An accessor that remembers the path of its last lookup, so that coherent lookups
    /// (scan lines, neighbouring pixels) start from a nearby node instead of the root.
    pub fn accessor(&self) -> Accessor<'_> {
        Accessor { tree: self, path: Vec::with_capacity(24) }
    }
}

#[inline]
fn lerp(a: Value, b: Value, t: f32) -> Value {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t, a[3] + (b[3] - a[3]) * t]
}

/// A cached path into a [`PackedOctex`] (OpenVDB's `ValueAccessor`).
#[derive(Debug, Clone)]
pub struct Accessor<'a> {
    tree: &'a PackedOctex,
    /// (node, cell) from the root down to the last node reached.
    path: Vec<(usize, Aabb)>,
}

impl Accessor<'_> {
    /// Same as [`PackedOctex::filtered`], starting from the deepest cached node that holds `p`
    /// and lies above the requested level.
    pub fn filtered(&mut self, p: Vec3, normal: Option<Vec3>, width: f32, channel: usize) -> Value {
        let t = self.tree;
        let (d0, frac) = t.level_of(width);
        // Pop to a cached ancestor that contains p and is no deeper than d0.
        while let Some(&(_, cell)) = self.path.last() {
            if self.path.len() as u32 - 1 <= d0 && cell.contains(p) {
                break;
            }
            self.path.pop();
        }
        if self.path.is_empty() {
            self.path.push((0, t.root.cell()));
            if !t.root.cell().contains(p) {
                return t.filtered(p, normal, width, channel);
            }
        }
        // Descend while the walk stays above d0, caching the path.
        loop {
            let (node, cell) = *self.path.last().expect("path has the root");
            let depth = self.path.len() as u32 - 1;
            if depth >= d0 || !t.is_parent.get(node) {
                return t.filtered_from(node, depth, cell, p, normal, d0, frac, channel);
            }
            let pr = t.is_parent.rank(node);
            let c = cell.center();
            let o = (p.x >= c.x) as u32 | ((p.y >= c.y) as u32) << 1 | ((p.z >= c.z) as u32) << 2;
            let mask = t.child_mask[pr];
            if mask & (1 << o) == 0 {
                return t.filtered_from(node, depth, cell, p, normal, d0, frac, channel);
            }
            let child = t.child_base[pr] as usize + (mask & ((1u8 << o) - 1)).count_ones() as usize;
            self.path.push((child, cell.octant(o as usize)));
        }
    }

    /// Point lookup through the cache.
    pub fn lookup(&mut self, p: Vec3, normal: Option<Vec3>, channel: usize) -> Value {
        self.filtered(p, normal, 0.0, channel)
    }
}
