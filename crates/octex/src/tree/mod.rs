//! The octree texture: an editable sparse adaptive octree with typed, named channels.
//!
//! Layout (see ARCHITECTURE.md): nodes live in one array and are addressed by [`NodeId`]. A
//! node that has been split owns a *block* of consecutive slots, one per potential child
//! (a child cell the surface really crosses), in octant order; the `exists` mask says which
//! slots hold live children. There are no eight-pointer nodes: a child's slot is found as
//! `first_child + popcount(potential & below(octant))`. Each channel keeps its samples in a
//! flat byte array indexed by slot (structure of arrays), so one channel's lookups touch only
//! that channel's memory. Extra, normal-tagged samples (paper section 5) are rare and live in a
//! side table.
//!
//! Semantics (paper section 3): a leaf's samples are its colour; a parent's samples stand for
//! its *missing* potential children; every node also holds a *filtered* sample, the
//! area-weighted average over all its potential children, missing ones included (the 3D MIP
//! map), refreshed by [`Octex::update_filtered`].

pub(crate) mod build;
mod channel;
mod channel_spec;
mod channels_edit;
mod compact;
pub(crate) mod edit;
mod filter;
pub mod normal;
mod paged;
mod query;
pub(crate) use query::SampleRef;
mod validate;

use glam::Vec3;

pub(crate) use paged::{prefetch, Paged, PagedBytes, PagedMap, PAGE};

pub use channel::{ChannelDesc, ChannelType, Value};
pub use channel_spec::{check_channel_name, ChannelSpecError, MAX_CHANNEL_NAME_BYTES};
pub use compact::CompactPolicy;
pub(crate) use compact::Scatter;
pub use edit::within_epsilon;
pub(crate) use edit::Collapsed;
#[cfg(test)]
pub(crate) use filter::blend_corners;
pub use filter::Filter;
pub(crate) use filter::{pick_side, smooth_corners, smooth_level, Corners};
pub use validate::{MemoryBreakdown, Stats};

use crate::error::{Error, Result};
use crate::geom::Aabb;
use crate::surface::Surface;

/// Index of a node (a slot in the node array).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(pub u32);

/// Tunable limits on growth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Deepest level a node may be created at (the root is depth 0). At most [`MAX_DEPTH`].
    pub max_depth: u8,
    /// Most live nodes the tree may hold.
    pub max_nodes: usize,
    /// When true, no node is ever created: paint only recolours existing nodes.
    pub frozen: bool,
}

/// The deepest level supported: cells of `root / 2^MAX_DEPTH` are still well above f32
/// precision for models of any sensible size.
pub const MAX_DEPTH: u8 = 20;

/// Default node limit: about 1 GiB of tree with three colour channels.
pub const DEFAULT_MAX_NODES: usize = 40_000_000;

/// Most samples (primary plus normal-tagged) one node keeps; beyond this, paint merges into
/// the closest sample. With the default 90-degree threshold at most six directions are ever
/// mutually apart, so this bound only matters for small thresholds.
pub const MAX_SAMPLES_PER_NODE: usize = 8;

impl Default for Limits {
    fn default() -> Self {
        Limits { max_depth: MAX_DEPTH, max_nodes: DEFAULT_MAX_NODES, frozen: false }
    }
}

/// The cube around the model that the root node covers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RootCube {
    /// Lower corner.
    pub origin: Vec3,
    /// Edge length.
    pub size: f32,
}

/// The root cube's edge over the model's largest extent: a small margin that leaves room
/// for the jitter below. Kept tight because cells are sized from the root: a baked unit
/// square of 1024 texels gets cells of 1.06 texels at depth 10.
const ROOT_SCALE: f32 = 1.06;
/// Offsets of the root cube, in fractions of its size, so that axis-aligned planes of the
/// model (a flat square at z = 0, a CAD face) never lie on cell faces at any depth: such a
/// plane would make both neighbouring cells potential children (eight instead of four).
/// The values have set bits far below 2^-20, so they are not dyadic at any usable depth.
const ROOT_JITTER: [f32; 3] = [0.013_717_9, 0.017_313_7, 0.021_137_3];

impl RootCube {
    /// The root cube for a model with bounds `b`.
    pub fn for_bounds(b: &Aabb) -> RootCube {
        let (center, extent) = if b.is_empty() { (Vec3::ZERO, 1.0) } else { (b.center(), b.extent().max_element()) };
        let extent = if extent > 0.0 && extent.is_finite() { extent } else { 1.0 };
        let size = extent * ROOT_SCALE;
        let origin = center - Vec3::splat(size * 0.5) + Vec3::from(ROOT_JITTER) * size;
        RootCube { origin, size }
    }

    /// The root's cell.
    pub fn cell(&self) -> Aabb {
        Aabb::cube(self.origin, self.size)
    }

    /// Integer coordinates of `p` on the lattice of the deepest cells: `LATTICE_BITS` bits
    /// per axis, so the octant a point takes at depth `d` is bit `LATTICE_BITS - 1 - d` of
    /// each coordinate. Every lookup (editable and packed) descends by these bits, so they
    /// agree exactly even for points on cell faces. `None` outside the root cube.
    #[inline]
    pub fn lattice(&self, p: Vec3) -> Option<[u32; 3]> {
        let f = (p - self.origin) * (LATTICE_SCALE / self.size);
        if f.cmpge(Vec3::ZERO).all() && f.cmplt(Vec3::splat(LATTICE_SCALE)).all() {
            Some([f.x as u32, f.y as u32, f.z as u32])
        } else if f.cmpge(Vec3::ZERO).all() && f.cmple(Vec3::splat(LATTICE_SCALE)).all() {
            // On the far faces: clamp into the last cell.
            let m = (1u32 << LATTICE_BITS) - 1;
            Some([(f.x as u32).min(m), (f.y as u32).min(m), (f.z as u32).min(m)])
        } else {
            None
        }
    }

    /// Edge length of cells at `depth`.
    pub fn cell_size(&self, depth: u8) -> f32 {
        self.size / (1u32 << depth) as f32
    }
}

pub(crate) const NONE: u32 = u32::MAX;

/// Bits per axis of [`RootCube::lattice`]: one per level below the root.
pub const LATTICE_BITS: u32 = MAX_DEPTH as u32 + 1;
const LATTICE_SCALE: f32 = (1u32 << LATTICE_BITS) as f32;

/// The octant that lattice point `q` falls in below a node at `depth`.
#[inline(always)]
pub fn lattice_octant(q: [u32; 3], depth: u32) -> usize {
    let b = LATTICE_BITS - 1 - depth;
    (((q[0] >> b) & 1) | ((q[1] >> b) & 1) << 1 | ((q[2] >> b) & 1) << 2) as usize
}

pub(crate) use flag as flag_bits;

/// The dirty flag, for the packed form.
pub(crate) const fn flag_dirty() -> u8 {
    flag::DIRTY
}

/// Node flags.
pub(crate) mod flag {
    /// The potential mask is known and the child block allocated.
    pub const SPLIT: u8 = 1;
    /// The surface inside holds normals further apart than the threshold (a thin part).
    pub const MIXED: u8 = 2;
    /// The filtered sample (of this node or a descendant) needs recomputing.
    pub const DIRTY: u8 = 4;
    /// The slot is not a live node.
    pub const FREE: u8 = 8;
    /// The node has normal-tagged extra samples.
    pub const EXTRAS: u8 = 16;
    /// A stroke's walk collapsed the node's subtree into it: the blocks below wait in a
    /// [`Collapsed`](super::Collapsed) to be freed by the prune after the walk. Never set
    /// outside a stroke.
    pub const COLLAPSED: u8 = 32;
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct Node {
    pub first_child: u32,
    pub parent: u32,
    pub potential: u8,
    pub exists: u8,
    pub depth: u8,
    pub flags: u8,
}

impl Node {
    #[inline]
    pub(crate) fn slot_of(&self, octant: usize) -> u32 {
        self.first_child + (self.potential & ((1u8 << octant) - 1)).count_ones()
    }
}

/// One channel's storage.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Channel {
    pub desc: ChannelDesc,
    /// `ty.bytes()` per slot: the primary sample.
    pub values: PagedBytes,
    /// `ty.bytes()` per slot: the filtered (MIP) sample.
    pub filtered: PagedBytes,
}

/// A normal-tagged sample beyond a node's primary one: its normal code and one record of
/// all channels (each channel's bytes in channel order).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Extra {
    pub normal: u8,
    pub data: Vec<u8>,
    /// The surface area of the node's cell this sample stands for: that of the triangles a
    /// lookup with their normal gives this sample (the primary sample stands for the rest of
    /// the node's area). [`UNKNOWN_AREA`] until computed from the surface
    /// ([`Octex::update_filtered_on`], [`Octex::update_sample_areas`]).
    pub area: f32,
}

/// [`Extra::area`] before it is computed (a new sample, one inherited by a child, a file
/// read without its mesh).
pub(crate) const UNKNOWN_AREA: f32 = -1.0;

impl Extra {
    /// A sample whose area is not known yet.
    pub(crate) fn new(normal: u8, data: Vec<u8>) -> Extra {
        Extra { normal, data, area: UNKNOWN_AREA }
    }
}

/// An editable octree texture. See the [module docs](self).
#[derive(Debug, Clone, PartialEq)]
pub struct Octex {
    pub(crate) root: RootCube,
    pub(crate) channels: Vec<Channel>,
    pub(crate) nodes: Paged<Node>,
    /// Normal code of each slot's primary sample ([`normal::UNTAGGED`] when none).
    pub(crate) normals: Paged<u8>,
    /// Surface area inside each slot's cell.
    pub(crate) areas: Paged<f32>,
    pub(crate) extras: PagedMap<Vec<Extra>>,
    /// Derived by the filter pass (like filtered samples): per slot, the direction of the
    /// normal-tagged samples in the node's subtree (their area-weighted mean normal), or
    /// [`normal::UNTAGGED`] where it has none.
    pub(crate) dirs: Paged<u8>,
    /// Derived by the filter pass: the normal-tagged filtered samples of parents whose cell
    /// holds a thin part (flagged mixed): one record per side (a cluster of tagged samples'
    /// directions, its mean normal and area) and one, untagged, for the untagged samples.
    /// A lookup facing a side at that level reads that side's record (see
    /// [`Octex::filtered_for`]).
    pub(crate) dir_filtered: PagedMap<Vec<Extra>>,
    /// Geometry, like `areas`, but not stored in files: per live slot, the direction the
    /// surface in its cell faces where that is one way, so that untagged samples still tell a
    /// thin part's sides apart (issue 16). A child of a mixed parent gets its surface's
    /// area-weighted mean normal's code where that mean is at least cos(half the merge
    /// angle) long (computed where the parent is split), else [`normal::UNTAGGED`]; a child
    /// of another parent its parent's. Untagged in every slot of a tree read from a file
    /// until [`Octex::update_sample_areas`] meets its surface; free slots keep stale values.
    pub(crate) facings: Paged<u8>,
    /// False while a tree read from a file has not met its surface: `facings` untagged.
    pub(crate) facings_known: bool,
    /// The first facing a split gave ([`normal::UNTAGGED`] before any), and whether another
    /// differed from it since: facings count ([`Octex::facing`]) only where they differ,
    /// so a flat model (one facing) reads as it would without them.
    pub(crate) first_facing: u8,
    pub(crate) facings_differ: bool,
    /// Free blocks by size (1..=8).
    pub(crate) free_blocks: [Vec<u32>; 9],
    pub(crate) live: usize,
    pub(crate) limits: Limits,
    pub(crate) normal_threshold_deg: f32,
    pub(crate) fingerprint: u64,
    /// Slots allocated or freed since the layout was last compact (see
    /// [`Octex::scattered_slots`]); not part of the tree's value.
    pub(crate) scatter: Scatter,
}

impl Octex {
    /// The root node.
    pub const ROOT: NodeId = NodeId(0);

    /// A one-node octex around `surface`, every channel at its default.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for no channels, duplicate or empty names.
    pub fn new(surface: &Surface, channels: Vec<ChannelDesc>) -> Result<Octex> {
        let b = surface.bounds();
        let finite = b.min.is_finite() && b.max.is_finite() && b.extent().max_element().is_finite();
        if !b.is_empty() && !finite {
            return Err(Error::InvalidParameter(format!(
                "the model's coordinates ({} to {}) are too large for single precision",
                b.min, b.max
            )));
        }
        let root = RootCube::for_bounds(&b);
        // In f64: the area of a triangle with coordinates of 5e9 overflows f32 on the way.
        let area: f64 = (0..surface.len() as u32).map(|t| crate::geom::triangle_area_f64(surface.triangle(t))).sum();
        if !(root.origin.is_finite() && root.size.is_finite() && (area as f32).is_finite()) {
            return Err(Error::InvalidParameter(format!(
                "the model is too large for an octex (surface area {area:e}, bounds {} to {}): scale it down",
                b.min, b.max
            )));
        }
        Self::with_root(root, area as f32, surface.fingerprint(), channels)
    }

    /// A one-node octex over an explicit root cube (for loaders and tests).
    pub(crate) fn with_root(
        root: RootCube,
        root_area: f32,
        fingerprint: u64,
        channels: Vec<ChannelDesc>,
    ) -> Result<Octex> {
        if channels.is_empty() {
            return Err(Error::InvalidParameter("an octex needs at least one channel".into()));
        }
        for (i, c) in channels.iter().enumerate() {
            if c.name.is_empty() || c.name.len() > 255 {
                return Err(Error::InvalidParameter(format!("channel name {:?} must be 1 to 255 bytes", c.name)));
            }
            if channels[..i].iter().any(|o| o.name == c.name) {
                return Err(Error::InvalidParameter(format!("duplicate channel name {:?}", c.name)));
            }
        }
        let mut nodes = Paged::new();
        nodes.push(Node { first_child: NONE, parent: NONE, potential: 0, exists: 0, depth: 0, flags: flag::MIXED });
        let mut normals = Paged::new();
        normals.push(normal::UNTAGGED);
        let mut areas = Paged::new();
        areas.push(root_area);
        let mut dirs = Paged::new();
        dirs.push(normal::UNTAGGED);
        let mut facings = Paged::new();
        facings.push(normal::UNTAGGED);
        let mut t = Octex {
            root,
            channels: Vec::new(),
            nodes,
            normals,
            areas,
            extras: PagedMap::new(),
            dirs,
            dir_filtered: PagedMap::new(),
            facings,
            facings_known: true,
            first_facing: normal::UNTAGGED,
            facings_differ: false,
            free_blocks: Default::default(),
            live: 1,
            limits: Limits::default(),
            normal_threshold_deg: 90.0,
            fingerprint,
            scatter: Scatter::default(),
        };
        for c in channels {
            t.push_channel(c);
        }
        Ok(t)
    }

    fn push_channel(&mut self, desc: ChannelDesc) {
        let n = desc.ty.bytes();
        let mut one = vec![0u8; n];
        desc.ty.encode(desc.default, &mut one);
        let values = PagedBytes::filled(&one, self.nodes.len());
        let filtered = values.clone();
        // Extra samples get the default too.
        for extras in self.extras.values_mut().chain(self.dir_filtered.values_mut()) {
            for e in extras {
                e.data.extend_from_slice(&one);
            }
        }
        self.channels.push(Channel { desc, values, filtered });
    }

    /// Adds a channel filled with its default everywhere; returns its index.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if the name is taken or empty.
    pub fn add_channel(&mut self, desc: ChannelDesc) -> Result<usize> {
        if desc.name.is_empty() || self.channel_index(&desc.name).is_some() {
            return Err(Error::InvalidParameter(format!("channel {:?} already exists or has no name", desc.name)));
        }
        self.push_channel(desc);
        Ok(self.channels.len() - 1)
    }

    /// The root cube.
    pub fn root_cube(&self) -> RootCube {
        self.root
    }

    /// The root's cell.
    pub fn root_cell(&self) -> Aabb {
        self.root.cell()
    }

    /// The channel descriptors, in storage order.
    pub fn channels(&self) -> Vec<ChannelDesc> {
        self.channels.iter().map(|c| c.desc.clone()).collect()
    }

    /// The descriptor of channel `i`.
    pub fn channel(&self, i: usize) -> &ChannelDesc {
        &self.channels[i].desc
    }

    /// Number of channels.
    pub fn channel_count(&self) -> usize {
        self.channels.len()
    }

    /// The index of the channel called `name`.
    pub fn channel_index(&self, name: &str) -> Option<usize> {
        self.channels.iter().position(|c| c.desc.name == name)
    }

    /// Growth limits.
    pub fn limits(&self) -> Limits {
        self.limits
    }

    /// Sets growth limits (existing nodes are kept even if over the new limits).
    pub fn set_limits(&mut self, limits: Limits) {
        self.limits = Limits { max_depth: limits.max_depth.min(MAX_DEPTH), ..limits };
    }

    /// The angle (degrees) within which an incoming sample merges with an existing one.
    pub fn normal_threshold_deg(&self) -> f32 {
        self.normal_threshold_deg
    }

    /// Sets the merge angle (clamped to 0..=180 degrees).
    pub fn set_normal_threshold_deg(&mut self, deg: f32) {
        self.normal_threshold_deg = if deg.is_finite() { deg.clamp(0.0, 180.0) } else { 90.0 };
    }

    /// The fingerprint of the mesh this octex was made for.
    pub fn mesh_fingerprint(&self) -> u64 {
        self.fingerprint
    }

    /// Rebinds the octex to another mesh's fingerprint (after a forced load).
    pub fn set_mesh_fingerprint(&mut self, f: u64) {
        self.fingerprint = f;
    }

    /// Number of live nodes.
    pub fn node_count(&self) -> usize {
        self.live
    }

    /// True when slot `node` holds a live node of the tree (the root, or a node reachable
    /// from it); false for slots past the tree's end and for the free slots of its blocks
    /// (octants without a child, nodes pruned away), which hold no node.
    #[inline]
    pub fn is_live(&self, node: NodeId) -> bool {
        (node.0 as usize) < self.nodes.len() && self.nodes[node.0 as usize].flags & flag::FREE == 0
    }

    /// True when `node` has no children.
    #[inline]
    pub fn is_leaf(&self, node: NodeId) -> bool {
        self.nodes[node.0 as usize].exists == 0
    }

    /// Depth of `node` (root = 0).
    #[inline]
    pub fn depth(&self, node: NodeId) -> u8 {
        self.nodes[node.0 as usize].depth
    }

    /// The parent of `node`, `None` for the root.
    pub fn parent(&self, node: NodeId) -> Option<NodeId> {
        let p = self.nodes[node.0 as usize].parent;
        (p != NONE).then_some(NodeId(p))
    }

    /// Potential-children mask (bit i: octant i crosses the surface); 0 until the node has
    /// been split once (see [`Octex::touch_children`]).
    pub fn potential_mask(&self, node: NodeId) -> u8 {
        self.nodes[node.0 as usize].potential
    }

    /// Existing-children mask.
    pub fn child_mask(&self, node: NodeId) -> u8 {
        self.nodes[node.0 as usize].exists
    }

    /// Surface area inside the node's cell.
    pub fn node_area(&self, node: NodeId) -> f32 {
        self.areas[node.0 as usize]
    }

    /// Surface area inside octant `octant` of a split node's cell (whether or not that child
    /// exists); 0 for octants the surface does not cross or nodes not split yet.
    pub fn octant_area(&self, node: NodeId, octant: usize) -> f32 {
        let n = &self.nodes[node.0 as usize];
        if n.potential & (1 << octant) == 0 {
            return 0.0;
        }
        self.areas[n.slot_of(octant) as usize]
    }

    /// True when the node's cell holds surfaces whose normals are further apart than the
    /// threshold (a thin part: paint there keeps samples apart by normal).
    pub fn is_mixed(&self, node: NodeId) -> bool {
        self.nodes[node.0 as usize].flags & flag::MIXED != 0
    }

    /// The child in `octant`, if it exists.
    #[inline]
    pub fn probe_child(&self, node: NodeId, octant: usize) -> Option<NodeId> {
        let n = &self.nodes[node.0 as usize];
        (n.exists & (1 << octant) != 0).then(|| NodeId(n.slot_of(octant)))
    }

    /// Existing children as `(octant, id)`, in octant order.
    pub fn children(&self, node: NodeId) -> impl Iterator<Item = (usize, NodeId)> + '_ {
        let n = self.nodes[node.0 as usize];
        (0..8).filter(move |o| n.exists & (1 << o) != 0).map(move |o| (o, NodeId(n.slot_of(o))))
    }

    /// The cell of `node`, found by walking up to the root.
    pub fn cell_of(&self, node: NodeId) -> Aabb {
        let mut path = Vec::with_capacity(24);
        let mut n = node.0;
        while self.nodes[n as usize].parent != NONE {
            let p = self.nodes[n as usize].parent;
            let pn = &self.nodes[p as usize];
            let o = (0..8).find(|&o| pn.potential & (1 << o) != 0 && pn.slot_of(o) == n).unwrap_or(0);
            path.push(o);
            n = p;
        }
        let mut cell = self.root.cell();
        for &o in path.iter().rev() {
            cell = cell.octant(o);
        }
        cell
    }

    /// The facing of slot `s` as directions and side records read it: its surface's way
    /// (see `Octex::facings`) where the tree's facings differ, else untagged.
    #[inline]
    pub(crate) fn facing(&self, s: u32) -> u8 {
        if self.facings_differ {
            self.facings[s as usize]
        } else {
            normal::UNTAGGED
        }
    }

    /// Records facing `code` as given to some slot; the first time one differs from the
    /// first, every node is marked dirty (directions and side records derived while facings
    /// did not count are stale).
    pub(crate) fn note_facing(&mut self, code: u8) {
        if code == normal::UNTAGGED || self.facings_differ {
            return;
        }
        if self.first_facing == normal::UNTAGGED {
            self.first_facing = code;
        } else if code != self.first_facing {
            self.facings_differ = true;
            for i in 0..self.nodes.len() {
                if self.nodes[i].flags & flag::FREE == 0 && self.nodes[i].flags & flag::DIRTY == 0 {
                    self.nodes[i].flags |= flag::DIRTY;
                }
            }
        }
    }

    /// Marks `node` and its ancestors as needing a filtered-sample refresh.
    pub(crate) fn mark_dirty(&mut self, mut n: u32) {
        // Read first: most nodes a stroke marks are dirty already (and a write to a slot
        // pays the copy-on-write check).
        while n != NONE && self.nodes[n as usize].flags & flag::DIRTY == 0 {
            let node = &mut self.nodes[n as usize];
            node.flags |= flag::DIRTY;
            n = node.parent;
        }
    }

    /// Byte range of channel `c` inside an [`Extra`] record.
    pub(crate) fn extra_range(&self, c: usize) -> std::ops::Range<usize> {
        let start: usize = self.channels[..c].iter().map(|ch| ch.desc.ty.bytes()).sum();
        start..start + self.channels[c].desc.ty.bytes()
    }

    /// True when the node's potential children are known (it has been split once).
    pub fn is_split(&self, node: NodeId) -> bool {
        self.nodes[node.0 as usize].flags & flag::SPLIT != 0
    }

    /// Surface area of each potential child `(octant, area)` of a split node, missing
    /// children included.
    pub fn child_areas(&self, node: NodeId) -> impl Iterator<Item = (usize, f32)> + '_ {
        let n = self.nodes[node.0 as usize];
        (0..8).filter(move |o| n.potential & (1 << o) != 0).map(move |o| (o, self.areas[n.slot_of(o) as usize]))
    }

    /// True when the node's own samples mean something: it is a leaf, or some of its
    /// potential children are missing (its samples stand for them).
    pub fn holds_sample(&self, node: NodeId) -> bool {
        let n = &self.nodes[node.0 as usize];
        n.exists == 0 || n.exists != n.potential
    }

    /// Copies the stored bytes of the node's primary sample in `channel` into `out`.
    pub(crate) fn raw_primary(&self, node: NodeId, channel: usize, out: &mut [u8]) {
        let ch = &self.channels[channel];
        let b = ch.desc.ty.bytes();
        debug_assert_eq!(out.len(), b);
        out.copy_from_slice(ch.values.get(node.0 as usize));
    }

    /// Asks the CPU for the cache line of the node's primary sample of `channel` (a hint:
    /// see [`prefetch`]), which [`Octex::raw_primary`] reads.
    #[inline]
    pub(crate) fn prefetch_primary(&self, node: NodeId, channel: usize) {
        prefetch(self.channels[channel].values.get(node.0 as usize));
    }

    /// The normal code of the node's primary sample.
    pub(crate) fn primary_normal_code(&self, node: NodeId) -> u8 {
        self.normals[node.0 as usize]
    }

    /// The node's extra samples as (normal code, all-channel record).
    pub(crate) fn raw_extras(&self, node: NodeId) -> Vec<(u8, &[u8])> {
        self.extras.get(&node.0).map_or(Vec::new(), |e| e.iter().map(|x| (x.normal, x.data.as_slice())).collect())
    }

    /// Replaces every slot (loaders): the nodes, their normal codes and areas, and one array
    /// of primary samples per channel (`nodes.len()` records each); filtered samples are
    /// zeroed. One copy per page, no work per slot. (The reader before version 3's loader
    /// was rebuilt, kept as the tests' oracle.)
    #[cfg(test)]
    pub(crate) fn set_slots(&mut self, nodes: &[Node], normals: &[u8], areas: &[f32], values: &[Vec<u8>]) {
        debug_assert!(
            normals.len() == nodes.len() && areas.len() == nodes.len() && values.len() == self.channels.len()
        );
        self.nodes = Paged::from_slice(nodes);
        self.normals = Paged::from_slice(normals);
        self.areas = Paged::from_slice(areas);
        self.dirs = Paged::from_slice(&vec![normal::UNTAGGED; nodes.len()]);
        self.dir_filtered = PagedMap::new();
        self.facings = Paged::from_slice(&vec![normal::UNTAGGED; nodes.len()]);
        self.facings_known = nodes.len() <= 1;
        self.first_facing = normal::UNTAGGED;
        self.facings_differ = false;
        self.free_blocks = Default::default();
        self.scatter = Scatter::default();
        for (c, v) in self.channels.iter_mut().zip(values) {
            let b = c.desc.ty.bytes();
            c.values = PagedBytes::from_bytes(b, v);
            c.filtered = PagedBytes::from_bytes(b, &vec![0u8; nodes.len() * b]);
        }
    }

    /// Bytes in one all-channel record.
    pub(crate) fn record_bytes(&self) -> usize {
        self.channels.iter().map(|c| c.desc.ty.bytes()).sum()
    }
}

#[cfg(test)]
pub(crate) mod tests;
