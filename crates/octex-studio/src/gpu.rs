//! The octex as the browser's GPU stores it: five data textures, kept here as a CPU mirror.
//!
//! Following Lefebvre, Hornus and Neyret (GPU Gems 2, ch. 37), every node is a 2×2×2 block.
//! All textures are [`POOL_WIDTH`] texels a row; texel `i` is at `(i % width, i / width)`.
//!
//! - **nodes** (`R32UI`): 8 texels per GPU slot, texel `8 * slot + octant` = the child's GPU
//!   slot + 1, or 0 when the GPU holds no child there (the point takes the node's samples).
//! - **info** (`R32UI`): one texel per slot: bit 31 = all potential children exist (a point in
//!   a missing octant is off the surface and takes the filtered value, as the core does),
//!   bit 30 = *cut* (the tree goes deeper than the GPU holds: the node's filtered value
//!   stands for its subtree), bits 8..30 = first record of the node's records in `extras`,
//!   bits 0..4 = how many extra normal-tagged samples it has there, bits 4..8 = how many side
//!   records follow them.
//! - **samples** (`RGBA16F`, half floats): `1 + 2C` texels per slot for `C` channels: the
//!   primary sample's tag `(nx, ny, nz, flag)` (flag 1 = untagged, 2 = tagged with that
//!   normal), its `C` values, then the node's `C` filtered values (the paper's 3D MIP map).
//! - **extras** (`RGBA16F`): records of `1 + C` texels (tag, values). A node's records are
//!   contiguous: first the normal-tagged samples of thin parts beyond the primary (every one
//!   of them), then, for a parent at a thin part, its *side records*: the filtered sample of
//!   each side (`Octex::filtered_sides`), tagged like samples; a filtered lookup reads the
//!   one facing its normal, by the rule samples are picked by, as `Octex::get_filtered`
//!   does, and the filtered values in `samples` only where a node has none.
//! - **grid** (`R32UI`, [`GRID_TEXELS`] texels): texel `x + 32 y + 1024 z` names the deepest
//!   node at depth <= [`GRID_DEPTH`] holding the depth-5 cell `(x, y, z)`, as
//!   `(slot + 1) | depth << 27`, so the shader starts most walks there.
//!
//! GPU slots are the engine's node slots, which stay put while the tree is edited, so a stroke
//! rewrites only the slots it touched. When the tree needs more rows than
//! [`GpuPool::max_rows`] allows, the pool holds a *level-of-detail cut*: the nodes down to the
//! deepest depth that fits, in slots of its own (a stable map from engine slots, so strokes
//! still send only what they change), with the nodes on the cut flagged.
//!
//! After each change the pool compares the rewritten texels with the mirror and records the
//! exact texel ranges that differ. [`GpuPool::take_messages`] sends them as binary messages
//! (see `web/src/protocol.ts`): a JSON header, then a block (deflate-compressed when that
//! pays) holding the span table and the texels, split so that no message passes
//! [`MAX_MESSAGE_BYTES`].

use std::collections::HashMap;
use std::io::Write as _;

use crate::engine::{Changed, Engine, NodeSink};

/// Texels per texture row (every texture).
pub const POOL_WIDTH: usize = 2048;
/// Default bound on the rows of any texture: WebGL2 guarantees 2048, software GL and nearly
/// every GPU take 8192 (the page refuses less than it needs and says so).
pub const DEFAULT_MAX_ROWS: u32 = 8192;
/// Smallest capacity in slots (grows by doubling).
const MIN_SLOTS: u32 = 1024;
/// Depth of the cells the grid indexes.
pub const GRID_DEPTH: u32 = 5;
/// Cells along each axis of the grid.
pub const GRID_SIDE: usize = 1 << GRID_DEPTH;
/// Texels of the grid texture (`GRID_SIDE^3`, laid out in rows of [`POOL_WIDTH`]).
pub const GRID_TEXELS: usize = GRID_SIDE * GRID_SIDE * GRID_SIDE;
/// Bit of a grid texel where the node's depth starts (slots take the bits below).
pub const GRID_DEPTH_SHIFT: u32 = 27;
/// Info texel: all potential children exist.
pub const INFO_ALL_CHILDREN: u32 = 1 << 31;
/// Info texel: the node is on the level-of-detail cut.
pub const INFO_CUT: u32 = 1 << 30;
/// Most extra samples one node shows (the info texel's count field; the core keeps at most
/// 7).
pub const MAX_EXTRAS: usize = 15;
/// Most side records one node shows (the info texel's side-count field; the core keeps at
/// most 8).
pub const MAX_SIDES: usize = 15;
/// Bit of the info texel where the side-record count starts.
pub const INFO_SIDES_SHIFT: u32 = 4;
/// Most extra records in all (the info texel's start field).
const MAX_EXTRA_RECORDS: usize = 1 << 22;
/// Magic of a pool message ("OXPL").
pub const POOL_MAGIC: u32 = u32::from_le_bytes(*b"OXPL");
/// The largest message the server sends: pool updates are split to stay under it.
pub const MAX_MESSAGE_BYTES: usize = 8 << 20;
/// Blocks smaller than this are sent as they are: a live stroke's pieces (hundreds of bytes to
/// about 12 KiB) then reach the pool without the page's asynchronous inflate, whose tasks each
/// wait behind the page's frames (seconds of backlog with slow frames); on the loopback
/// socket their size costs nothing.
const COMPRESS_MIN: usize = 16 << 10;
/// Unchanged texels bridged when merging two changed ranges (a span costs 12 bytes).
const MERGE_GAP: u32 = 2;

/// The textures, in the order of [`Span::tex`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Tex {
    /// Children (`R32UI`).
    Nodes = 0,
    /// Flags and extras pointer (`R32UI`).
    Info = 1,
    /// Primary and filtered samples (`RGBA16F`).
    Samples = 2,
    /// Extra normal-tagged samples (`RGBA16F`).
    Extras = 3,
    /// Top-level index (`R32UI`).
    Grid = 4,
}

const TEXES: [Tex; 5] = [Tex::Nodes, Tex::Info, Tex::Samples, Tex::Extras, Tex::Grid];

impl Tex {
    fn is_half(self) -> bool {
        matches!(self, Tex::Samples | Tex::Extras)
    }
    /// Bytes per texel on the wire.
    fn bytes(self) -> usize {
        if self.is_half() {
            8
        } else {
            4
        }
    }
}

/// A linear range of texels of one texture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Span {
    /// The texture.
    pub tex: Tex,
    /// First texel.
    pub start: u32,
    /// Texel count.
    pub len: u32,
}

/// One node as the engine writes it. Its buffers are kept across nodes ([`NodeData::clear`])
/// so that rewriting a slot allocates nothing.
#[derive(Debug, Clone, Default)]
struct NodeData {
    children: [u32; 8],
    /// Per sample, primary first: its tag texel and the range of its values in `values`.
    samples: Vec<([f32; 4], std::ops::Range<usize>)>,
    filtered: Vec<[f32; 4]>,
    /// Per side record: its tag texel and the range of its values in `values`.
    sides: Vec<([f32; 4], std::ops::Range<usize>)>,
    /// The values of the samples and side records, one per channel each.
    values: Vec<[f32; 4]>,
    all_children: bool,
}

impl NodeData {
    fn clear(&mut self) {
        self.children = [0; 8];
        self.samples.clear();
        self.filtered.clear();
        self.sides.clear();
        self.values.clear();
        self.all_children = false;
    }

    fn push_values(&mut self, values: &[[f32; 4]]) -> std::ops::Range<usize> {
        let start = self.values.len();
        self.values.extend_from_slice(values);
        start..self.values.len()
    }
}

impl NodeSink for NodeData {
    fn child(&mut self, octant: usize, child_slot: u32) {
        if octant < 8 {
            self.children[octant] = child_slot + 1;
        }
    }
    fn sample(&mut self, normal: Option<[f32; 3]>, values: &[[f32; 4]]) {
        let r = self.push_values(values);
        self.samples.push((tag(normal), r));
    }
    fn filtered(&mut self, values: &[[f32; 4]], all_children: bool) {
        self.filtered.clear();
        self.filtered.extend_from_slice(values);
        self.all_children = all_children;
    }
    fn side(&mut self, normal: Option<[f32; 3]>, values: &[[f32; 4]]) {
        let r = self.push_values(values);
        self.sides.push((tag(normal), r));
    }
}

/// The tag texel of a sample or side record: `(nx, ny, nz, 2)` tagged, `(0, 0, 0, 1)` not.
fn tag(normal: Option<[f32; 3]>) -> [f32; 4] {
    match normal {
        Some(n) => [n[0], n[1], n[2], 2.0],
        None => [0.0, 0.0, 0.0, 1.0],
    }
}

/// The level-of-detail cut: which engine nodes the GPU holds, in which slots.
#[derive(Debug, Clone, Default)]
struct Cut {
    /// Deepest depth held.
    depth: u8,
    map: HashMap<u32, u32>,
    /// Engine slot of each GPU slot (`u32::MAX`: free).
    back: Vec<u32>,
    free: Vec<u32>,
}

/// The CPU mirror of the GPU textures.
#[derive(Debug, Clone)]
pub struct GpuPool {
    channels: usize,
    max_rows: u32,
    /// GPU slots the textures hold.
    capacity: u32,
    /// GPU slots written (one past the highest).
    written: u32,
    nodes: Vec<u32>,
    info: Vec<u32>,
    samples: Vec<f32>,
    extras: Vec<f32>,
    grid: Vec<u32>,
    /// Extra records allocated (live and garbage), records garbage.
    extras_len: usize,
    extras_garbage: usize,
    extras_capacity: usize,
    dirty: Vec<(Tex, u32, u32)>,
    full: bool,
    cut: Option<Cut>,
    /// The node in each grid cell changed since the grid was last rebuilt.
    grid_stale: bool,
    /// The most extra records, whatever the rows allow ([`MAX_EXTRA_RECORDS`] but in tests).
    max_records: usize,
    /// Buffers [`GpuPool::write_slot`] reuses from slot to slot.
    scratch_node: NodeData,
    scratch_texels: Vec<[f32; 4]>,
}

impl GpuPool {
    /// A pool holding every node of `engine` (or a cut of it within [`DEFAULT_MAX_ROWS`]).
    pub fn new(engine: &dyn Engine) -> Self {
        GpuPool::with_max_rows(engine, DEFAULT_MAX_ROWS)
    }

    /// A pool whose textures have at most `max_rows` rows.
    pub fn with_max_rows(engine: &dyn Engine, max_rows: u32) -> Self {
        GpuPool::with_limits(engine, max_rows, MAX_EXTRA_RECORDS)
    }

    /// A pool with at most `max_rows` texture rows and `max_records` extra records (tests
    /// reach the extras' overflow path with a small one).
    pub(crate) fn with_limits(engine: &dyn Engine, max_rows: u32, max_records: usize) -> Self {
        let channels = engine.channels().len().max(1);
        let mut pool = GpuPool {
            channels,
            max_rows: max_rows.max(4),
            capacity: 0,
            written: 0,
            nodes: Vec::new(),
            info: Vec::new(),
            samples: Vec::new(),
            extras: Vec::new(),
            grid: vec![0; GRID_TEXELS],
            extras_len: 0,
            extras_garbage: 0,
            extras_capacity: 0,
            dirty: Vec::new(),
            full: true,
            cut: None,
            grid_stale: true,
            scratch_node: NodeData::default(),
            scratch_texels: Vec::new(),
            max_records: max_records.min(MAX_EXTRA_RECORDS),
        };
        pool.grow_extras(1);
        pool.update(engine, &Changed::All);
        pool.full = true;
        pool
    }

    /// Channels per sample.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Texels per slot in the sample texture (`1 + 2C`).
    pub fn slot_texels(&self) -> usize {
        1 + 2 * self.channels
    }

    /// Texels per record in the extras texture (`1 + C`).
    pub fn extra_texels(&self) -> usize {
        1 + self.channels
    }

    /// The bound on texture rows.
    pub fn max_rows(&self) -> u32 {
        self.max_rows
    }

    /// The depth of the level-of-detail cut, when the pool holds one.
    pub fn cut_depth(&self) -> Option<u8> {
        self.cut.as_ref().map(|c| c.depth)
    }

    fn rows(&self, tex: Tex) -> u32 {
        let texels = match tex {
            Tex::Nodes => self.capacity as usize * 8,
            Tex::Info => self.capacity as usize,
            Tex::Samples => self.capacity as usize * self.slot_texels(),
            Tex::Extras => self.extras_capacity * self.extra_texels(),
            Tex::Grid => GRID_TEXELS,
        };
        texels.div_ceil(POOL_WIDTH) as u32
    }

    /// GPU memory of the textures, bytes.
    pub fn gpu_bytes(&self) -> usize {
        TEXES.iter().map(|&t| self.rows(t) as usize * POOL_WIDTH * t.bytes()).sum()
    }

    /// The most GPU slots the row bound allows.
    fn slot_limit(&self) -> u32 {
        let texels = self.max_rows as usize * POOL_WIDTH;
        (texels / 8).min(texels / self.slot_texels()) as u32
    }

    fn grow(&mut self, slots: u32) {
        let mut cap = self.capacity.max(MIN_SLOTS);
        while cap < slots {
            cap = cap.saturating_mul(2);
        }
        let cap = cap.min(self.slot_limit()).max(self.capacity);
        if cap == self.capacity {
            return;
        }
        self.capacity = cap;
        self.nodes.resize(self.rows(Tex::Nodes) as usize * POOL_WIDTH, 0);
        self.info.resize(self.rows(Tex::Info) as usize * POOL_WIDTH, 0);
        self.samples.resize(self.rows(Tex::Samples) as usize * POOL_WIDTH * 4, 0.0);
    }

    /// The most extra records the info texel's start field and the row bound allow.
    fn extra_record_limit(&self) -> usize {
        self.max_records.min(self.max_rows as usize * POOL_WIDTH / self.extra_texels())
    }

    fn grow_extras(&mut self, records: usize) {
        let mut cap = self.extras_capacity.max(256);
        while cap < records {
            cap *= 2;
        }
        let cap = cap.min(self.extra_record_limit()).max(self.extras_capacity);
        if cap != self.extras_capacity {
            self.extras_capacity = cap;
            self.extras.resize(self.rows(Tex::Extras) as usize * POOL_WIDTH * 4, 0.0);
        }
    }

    /// The engine node held in GPU slot `g`.
    fn engine_slot(&self, g: u32) -> u32 {
        match &self.cut {
            Some(c) => c.back.get(g as usize).copied().unwrap_or(u32::MAX),
            None => g,
        }
    }

    /// Rewrites GPU slot `g` from the engine and records the texels that changed.
    fn write_slot(&mut self, engine: &dyn Engine, g: u32) {
        let e = self.engine_slot(g);
        // The scratch buffers, taken so that the pool's arrays can be written beside them.
        let mut d = std::mem::take(&mut self.scratch_node);
        let mut texels = std::mem::take(&mut self.scratch_texels);
        d.clear();
        let live = e != u32::MAX && e < engine.slot_count() && engine.write_node(e, &mut d);
        let mut cut_here = false;
        if let Some(c) = &self.cut {
            for k in &mut d.children {
                if *k != 0 {
                    match c.map.get(&(*k - 1)) {
                        Some(&gk) => *k = gk + 1,
                        None => {
                            *k = 0;
                            cut_here = true;
                        }
                    }
                }
            }
        }
        // Children.
        let n0 = g as usize * 8;
        diff_u32(&mut self.nodes[n0..n0 + 8], &d.children, Tex::Nodes, n0, &mut self.dirty);
        // Samples: the primary, then the filtered values.
        let st = self.slot_texels();
        texels.clear();
        texels.resize(st, [0f32; 4]);
        if live {
            if let Some((tag, vals)) = d.samples.first() {
                texels[0] = *tag;
                for (c, v) in d.values[vals.clone()].iter().take(self.channels).enumerate() {
                    texels[1 + c] = *v;
                }
            }
            for (c, v) in d.filtered.iter().take(self.channels).enumerate() {
                texels[1 + self.channels + c] = *v;
            }
        }
        let s0 = g as usize * st;
        diff_half(&mut self.samples[s0 * 4..(s0 + st) * 4], &texels, Tex::Samples, s0, &mut self.dirty);
        // Extras: the extra samples, then the side records, in one run of records.
        let (extra, sides) = if live {
            (d.samples.len().saturating_sub(1).min(MAX_EXTRAS), d.sides.len().min(MAX_SIDES))
        } else {
            (0, 0)
        };
        let old = self.info[g as usize];
        let (old_start, old_extras, old_sides) = info_records(old);
        let total = extra + sides;
        let (start, extra, sides) = if extra == old_extras && sides == old_sides {
            (old_start, extra, sides)
        } else {
            self.extras_garbage += old_extras + old_sides;
            if total == 0 || self.extras_len + total > self.extra_record_limit() {
                // (Past the texture's bound the node shows its primary sample and its mean
                // filtered one only, until the next compaction makes room.)
                (0, 0, 0)
            } else {
                let s = self.extras_len;
                self.extras_len += total;
                self.grow_extras(self.extras_len);
                (s, extra, sides)
            }
        };
        let et = self.extra_texels();
        let records = d.samples.iter().skip(1).take(extra).chain(d.sides.iter().take(sides));
        for (k, (tag, vals)) in records.enumerate() {
            texels.clear();
            texels.resize(et, [0f32; 4]);
            texels[0] = *tag;
            for (c, v) in d.values[vals.clone()].iter().take(self.channels).enumerate() {
                texels[1 + c] = *v;
            }
            let r0 = (start + k) * et;
            diff_half(&mut self.extras[r0 * 4..(r0 + et) * 4], &texels, Tex::Extras, r0, &mut self.dirty);
        }
        let mut info = (start as u32) << 8 | (sides as u32) << INFO_SIDES_SHIFT | extra as u32;
        if live && d.all_children {
            info |= INFO_ALL_CHILDREN;
        }
        if live && cut_here {
            info |= INFO_CUT;
        }
        if !live {
            info = 0;
        }
        diff_u32(&mut self.info[g as usize..g as usize + 1], &[info], Tex::Info, g as usize, &mut self.dirty);
        self.scratch_node = d;
        self.scratch_texels = texels;
    }

    /// Rewrites the slots `changed` names and records the texels that now differ.
    pub fn update(&mut self, engine: &dyn Engine, changed: &Changed) {
        let count = engine.slot_count().max(1);
        let fits = count <= self.slot_limit();
        if fits && self.cut.is_some() {
            // Back to the whole tree: every GPU slot becomes its engine slot again.
            self.cut = None;
            self.update(engine, &Changed::All);
            return;
        }
        match (&self.cut, fits) {
            (None, true) => {
                self.grow(count);
                match changed {
                    Changed::All => {
                        for g in 0..count.max(self.written) {
                            self.write_slot(engine, g);
                        }
                    }
                    Changed::Nodes(slots) => {
                        for &g in slots {
                            if g < self.capacity {
                                self.write_slot(engine, g);
                            }
                        }
                        // Slots past the new end were freed.
                        for g in count..self.written.min(self.capacity) {
                            self.write_slot(engine, g);
                        }
                    }
                }
                self.written = count;
            }
            _ => self.update_cut(engine, changed),
        }
        if self.extras_garbage > 4096 && self.extras_garbage > self.extras_len / 2 {
            self.compact_extras(engine);
        }
        self.update_grid();
    }

    /// Rebuilds the extras texture without garbage (every slot's records move).
    fn compact_extras(&mut self, engine: &dyn Engine) {
        self.extras_len = 0;
        self.extras_garbage = 0;
        for g in 0..self.written.min(self.capacity) {
            // Forget the old placement so that write_slot allocates afresh.
            let i = &mut self.info[g as usize];
            *i &= INFO_ALL_CHILDREN | INFO_CUT;
            self.write_slot(engine, g);
        }
        self.extras_garbage = 0;
        let n = self.info.len();
        self.dirty.push((Tex::Info, 0, n as u32));
    }

    /// The deepest depth whose nodes (with all shallower ones) fit the slot limit: a
    /// breadth-first count from the root (only nodes reachable from it are live).
    fn cut_depth_for(&self, engine: &dyn Engine) -> u8 {
        let limit = self.slot_limit() as usize;
        let (mut level, mut total, mut depth) = (vec![0u32], 0usize, 0u8);
        while !level.is_empty() {
            total += level.len();
            if total > limit {
                return depth.saturating_sub(1);
            }
            let mut next = Vec::new();
            let mut d = NodeData::default();
            for &s in &level {
                d.clear();
                engine.write_node(s, &mut d);
                next.extend(d.children.iter().filter(|&&k| k != 0).map(|&k| k - 1));
            }
            level = next;
            depth += 1;
        }
        u8::MAX
    }

    fn update_cut(&mut self, engine: &dyn Engine, changed: &Changed) {
        // The depth is chosen by a scan of the whole tree, so only when the cut starts, when
        // it overflows, or when everything changed.
        let held = |c: &Cut| c.back.len() - c.free.len();
        let rebuild = match &self.cut {
            None => true,
            Some(c) => matches!(changed, Changed::All) || held(c) > self.slot_limit() as usize,
        };
        let depth = if rebuild { self.cut_depth_for(engine) } else { self.cut.as_ref().map_or(0, |c| c.depth) };
        let live = |s: u32| s < engine.slot_count() && engine.is_live(s);
        let touched: Vec<u32> = if rebuild {
            let mut c = Cut { depth, ..Cut::default() };
            // Breadth-first from the root: parents get lower slots, like the engine's.
            let mut queue = std::collections::VecDeque::from([0u32]);
            let mut d = NodeData::default();
            while let Some(s) = queue.pop_front() {
                let g = c.back.len() as u32;
                c.map.insert(s, g);
                c.back.push(s);
                if engine.depth(s) < depth {
                    d.clear();
                    engine.write_node(s, &mut d);
                    queue.extend(d.children.iter().filter(|&&k| k != 0).map(|&k| k - 1));
                }
            }
            let n = c.back.len() as u32;
            self.cut = Some(c);
            self.grow(n);
            (0..n.max(self.written)).collect()
        } else {
            let slots: Vec<u32> = match changed {
                Changed::Nodes(s) => s.clone(),
                Changed::All => Vec::new(),
            };
            let limit = self.slot_limit();
            let c = self.cut.as_mut().expect("cut set");
            let mut touched = Vec::new();
            for &s in &slots {
                let keep = live(s) && engine.depth(s) <= c.depth;
                match (c.map.get(&s).copied(), keep) {
                    (None, true) if c.free.is_empty() && c.back.len() as u32 >= limit => {
                        // Full: the next update rebuilds the cut one level coarser.
                        c.back.push(u32::MAX);
                    }
                    (None, true) => {
                        let g = c.free.pop().unwrap_or_else(|| {
                            c.back.push(u32::MAX);
                            c.back.len() as u32 - 1
                        });
                        c.back[g as usize] = s;
                        c.map.insert(s, g);
                        touched.push(g);
                    }
                    (Some(g), true) => touched.push(g),
                    (Some(g), false) => {
                        c.map.remove(&s);
                        c.back[g as usize] = u32::MAX;
                        c.free.push(g);
                        touched.push(g);
                    }
                    (None, false) => {}
                }
            }
            let n = c.back.len() as u32;
            self.grow(n);
            touched
        };
        if self.cut.as_ref().is_some_and(|c| held(c) > self.slot_limit() as usize) {
            // The cut overflowed: one level coarser.
            self.update_cut(engine, &Changed::All);
            return;
        }
        for g in touched {
            if g < self.capacity {
                self.write_slot(engine, g);
            }
        }
        self.written = self.cut.as_ref().map_or(0, |c| c.back.len() as u32).max(self.written);
    }

    /// Recomputes the grid from the node pool (a walk over the top [`GRID_DEPTH`] levels) and
    /// records the texels that changed.
    fn update_grid(&mut self) {
        let mut grid = vec![0u32; GRID_TEXELS];
        self.fill_grid(&mut grid, 0, 0, [0; 3]);
        let mut old = std::mem::take(&mut self.grid);
        diff_u32(&mut old, &grid, Tex::Grid, 0, &mut self.dirty);
        self.grid = old;
        self.grid_stale = false;
    }

    /// Fills the grid cells under GPU slot `slot` at `depth`, whose cell's first grid cell is
    /// `at`.
    fn fill_grid(&self, grid: &mut [u32], slot: u32, depth: u32, at: [usize; 3]) {
        let side = GRID_SIDE >> depth;
        let children = &self.nodes[slot as usize * 8..slot as usize * 8 + 8];
        let own = (slot + 1) | depth << GRID_DEPTH_SHIFT;
        if depth == GRID_DEPTH || children.iter().all(|&c| c == 0) {
            fill_block(grid, at, side, own);
            return;
        }
        let half = side / 2;
        for (o, &c) in children.iter().enumerate() {
            let a = [at[0] + (o & 1) * half, at[1] + ((o >> 1) & 1) * half, at[2] + (o >> 2) * half];
            if c == 0 {
                // No child here: the node itself holds these cells.
                fill_block(grid, a, half, own);
            } else {
                self.fill_grid(grid, c - 1, depth + 1, a);
            }
        }
    }

    /// Whether the next message will carry the whole pool.
    pub fn is_full(&self) -> bool {
        self.full
    }

    /// The changed texels since the last call (everything with `whole`, or after a reset)
    /// as binary messages of at most [`MAX_MESSAGE_BYTES`] each (see the module docs and
    /// `web/src/protocol.ts`), with `extra` JSON merged into every header. Clears the record
    /// unless `whole` (a snapshot for a page that just connected).
    pub fn take_messages(&mut self, extra: serde_json::Value, whole: bool) -> Vec<Vec<u8>> {
        let full = whole || self.full;
        let spans = if full {
            TEXES.iter().map(|&t| Span { tex: t, start: 0, len: self.rows(t) * POOL_WIDTH as u32 }).collect()
        } else {
            merged_spans(&mut self.dirty)
        };
        if !whole {
            self.full = false;
            self.dirty.clear();
        }
        self.encode(&spans, full, extra)
    }

    /// [`GpuPool::take_messages`] as one message (tests and tools; panics past the limit).
    pub fn take_message(&mut self, extra: serde_json::Value, whole: bool) -> Vec<u8> {
        let mut m = self.take_messages(extra, whole);
        assert_eq!(m.len(), 1, "the update needs {} messages", m.len());
        m.remove(0)
    }

    fn encode(&self, spans: &[Span], full: bool, extra: serde_json::Value) -> Vec<Vec<u8>> {
        // Split the spans into parts whose raw blocks stay under the limit (with room for
        // the header).
        let budget = MAX_MESSAGE_BYTES - (64 << 10);
        let mut parts: Vec<Vec<Span>> = vec![Vec::new()];
        let mut used = 0usize;
        for s in spans {
            let mut s = *s;
            while s.len > 0 {
                let room = (budget.saturating_sub(used + 12)) / s.tex.bytes();
                if room == 0 {
                    parts.push(Vec::new());
                    used = 0;
                    continue;
                }
                let take = (s.len as usize).min(room) as u32;
                parts.last_mut().expect("a part").push(Span { tex: s.tex, start: s.start, len: take });
                used += 12 + take as usize * s.tex.bytes();
                s.start += take;
                s.len -= take;
            }
        }
        let n = parts.len();
        parts.iter().enumerate().map(|(i, p)| self.encode_part(p, full && i == 0, i, n, &extra)).collect()
    }

    fn encode_part(&self, spans: &[Span], full: bool, part: usize, parts: usize, extra: &serde_json::Value) -> Vec<u8> {
        let body: usize = spans.iter().map(|s| 12 + s.len as usize * s.tex.bytes()).sum();
        let mut block = Vec::with_capacity(body);
        for s in spans {
            block.extend_from_slice(&(s.tex as u32).to_le_bytes());
            block.extend_from_slice(&s.start.to_le_bytes());
            block.extend_from_slice(&s.len.to_le_bytes());
        }
        for s in spans {
            let (a, b) = (s.start as usize, (s.start + s.len) as usize);
            let words = |v: &[u32], block: &mut Vec<u8>| v[a..b].iter().for_each(|w| block.extend(w.to_le_bytes()));
            match s.tex {
                Tex::Nodes => words(&self.nodes, &mut block),
                Tex::Info => words(&self.info, &mut block),
                Tex::Grid => words(&self.grid, &mut block),
                Tex::Samples | Tex::Extras => {
                    let src = if s.tex == Tex::Samples { &self.samples } else { &self.extras };
                    for &v in &src[a * 4..b * 4] {
                        block.extend_from_slice(&half::f16::from_f32(v).to_bits().to_le_bytes());
                    }
                }
            }
        }
        let raw = block.len();
        let (block, deflate) = if raw >= COMPRESS_MIN {
            let mut z = flate2::write::ZlibEncoder::new(Vec::with_capacity(raw / 4), flate2::Compression::fast());
            match z.write_all(&block).and_then(|_| z.finish()) {
                Ok(c) if c.len() < raw => (c, true),
                _ => (block, false),
            }
        } else {
            (block, false)
        };
        let mut header = serde_json::json!({
            "kind": "pool",
            "full": full,
            "part": part,
            "parts": parts,
            "width": POOL_WIDTH,
            "rows": TEXES.iter().map(|&t| self.rows(t)).collect::<Vec<_>>(),
            "channels": self.channels,
            "grid_depth": GRID_DEPTH,
            "cut_depth": self.cut_depth(),
            "spans": spans.len(),
            "raw_bytes": raw,
            "deflate": deflate,
        });
        if let (Some(h), serde_json::Value::Object(e)) = (header.as_object_mut(), extra) {
            h.extend(e.clone());
        }
        let mut json = serde_json::to_vec(&header).unwrap_or_default();
        while json.len() % 4 != 0 {
            json.push(b' ');
        }
        let mut out = Vec::with_capacity(8 + json.len() + block.len());
        out.extend_from_slice(&POOL_MAGIC.to_le_bytes());
        out.extend_from_slice(&(json.len() as u32).to_le_bytes());
        out.extend_from_slice(&json);
        out.extend_from_slice(&block);
        out
    }

    /// The node texel `i` (for tests).
    pub fn node_texel(&self, i: usize) -> u32 {
        self.nodes[i]
    }

    /// The info texel of GPU slot `g` (for tests).
    pub fn info_texel(&self, g: usize) -> u32 {
        self.info[g]
    }

    /// The grid texel of grid cell `(x, y, z)` (for tests).
    pub fn grid_texel(&self, x: usize, y: usize, z: usize) -> u32 {
        self.grid[x_row(y, z) + x]
    }

    /// The sample texel `i` (for tests).
    pub fn sample_texel(&self, i: usize) -> [f32; 4] {
        let s = &self.samples[i * 4..i * 4 + 4];
        [s[0], s[1], s[2], s[3]]
    }

    /// The extras texel `i` (for tests).
    pub fn extra_texel(&self, i: usize) -> [f32; 4] {
        let s = &self.extras[i * 4..i * 4 + 4];
        [s[0], s[1], s[2], s[3]]
    }
}

/// An info texel's (first record, extra samples, side records).
pub fn info_records(info: u32) -> (usize, usize, usize) {
    (((info >> 8) & 0x3f_ffff) as usize, (info & 0xf) as usize, ((info >> INFO_SIDES_SHIFT) & 0xf) as usize)
}

/// Copies `new` over `old` (at texel `at` of `tex`), recording the range that differed.
fn diff_u32(old: &mut [u32], new: &[u32], tex: Tex, at: usize, dirty: &mut Vec<(Tex, u32, u32)>) {
    let first = old.iter().zip(new).position(|(a, b)| a != b);
    if let Some(f) = first {
        let last = old.iter().zip(new).rposition(|(a, b)| a != b).unwrap_or(f);
        old[f..=last].copy_from_slice(&new[f..=last]);
        push_range(dirty, tex, (at + f) as u32, (last - f + 1) as u32);
    }
}

/// [`diff_u32`] for RGBA texels compared as the half floats the GPU holds.
fn diff_half(old: &mut [f32], new: &[[f32; 4]], tex: Tex, at: usize, dirty: &mut Vec<(Tex, u32, u32)>) {
    let h = |v: f32| half::f16::from_f32(v).to_bits();
    let same = |i: usize| (0..4).all(|k| h(old[i * 4 + k]) == h(new[i][k]));
    let first = (0..new.len()).find(|&i| !same(i));
    if let Some(f) = first {
        let last = (0..new.len()).rev().find(|&i| !same(i)).unwrap_or(f);
        for (i, t) in new.iter().enumerate().take(last + 1).skip(f) {
            old[i * 4..i * 4 + 4].copy_from_slice(t);
        }
        push_range(dirty, tex, (at + f) as u32, (last - f + 1) as u32);
    }
}

fn push_range(dirty: &mut Vec<(Tex, u32, u32)>, tex: Tex, start: u32, len: u32) {
    if let Some(l) = dirty.last_mut() {
        if l.0 == tex && l.1 + l.2 + MERGE_GAP >= start && start >= l.1 {
            l.2 = l.2.max(start + len - l.1);
            return;
        }
    }
    dirty.push((tex, start, len));
}

/// The recorded ranges sorted and merged (bridging gaps of up to [`MERGE_GAP`] texels).
fn merged_spans(dirty: &mut [(Tex, u32, u32)]) -> Vec<Span> {
    dirty.sort_unstable();
    let mut out: Vec<Span> = Vec::new();
    for &(tex, start, len) in dirty.iter() {
        match out.last_mut() {
            Some(s) if s.tex == tex && start <= s.start + s.len + MERGE_GAP => {
                s.len = s.len.max(start + len - s.start);
            }
            _ => out.push(Span { tex, start, len }),
        }
    }
    out
}

/// Sets the `side`^3 grid cells from `at` to `v`.
fn fill_block(grid: &mut [u32], at: [usize; 3], side: usize, v: u32) {
    for z in at[2]..at[2] + side {
        for y in at[1]..at[1] + side {
            let row = x_row(y, z);
            grid[row + at[0]..row + at[0] + side].fill(v);
        }
    }
}

/// Index of grid cell `(0, y, z)`.
#[inline]
fn x_row(y: usize, z: usize) -> usize {
    (z * GRID_SIDE + y) * GRID_SIDE
}

/// A decoded pool message: its header and each span with its texels.
pub type Decoded = (serde_json::Value, Vec<(Span, Vec<u32>)>);

/// Decodes a pool message (for tests and tools): its header, and each span with its texels
/// (`u32` words, or half-float bits for the sample textures).
///
/// # Errors
/// A message saying what is malformed.
pub fn decode_message(m: &[u8]) -> Result<Decoded, String> {
    use std::io::Read as _;
    if m.len() < 8 || m[..4] != POOL_MAGIC.to_le_bytes() {
        return Err("not a pool message".into());
    }
    let n = u32::from_le_bytes(m[4..8].try_into().unwrap_or_default()) as usize;
    let header: serde_json::Value =
        serde_json::from_slice(m.get(8..8 + n).ok_or("truncated header")?).map_err(|e| e.to_string())?;
    let mut block = m[8 + n..].to_vec();
    if header["deflate"] == true {
        let mut out = Vec::new();
        flate2::read::ZlibDecoder::new(&block[..]).read_to_end(&mut out).map_err(|e| e.to_string())?;
        block = out;
    }
    let count = header["spans"].as_u64().ok_or("no span count")? as usize;
    let word = |i: usize| -> Result<u32, String> {
        block.get(i..i + 4).map(|b| u32::from_le_bytes(b.try_into().unwrap_or_default())).ok_or("truncated".into())
    };
    let mut spans = Vec::with_capacity(count);
    for k in 0..count {
        let tex = match word(12 * k)? {
            0 => Tex::Nodes,
            1 => Tex::Info,
            2 => Tex::Samples,
            3 => Tex::Extras,
            4 => Tex::Grid,
            t => return Err(format!("unknown texture {t}")),
        };
        spans.push(Span { tex, start: word(12 * k + 4)?, len: word(12 * k + 8)? });
    }
    let mut at = 12 * count;
    let mut out = Vec::with_capacity(count);
    for s in spans {
        let mut v = Vec::new();
        if s.tex.is_half() {
            for i in 0..s.len as usize * 4 {
                let b = block.get(at + 2 * i..at + 2 * i + 2).ok_or("truncated")?;
                v.push(u32::from(u16::from_le_bytes([b[0], b[1]])));
            }
            at += s.len as usize * 8;
        } else {
            for i in 0..s.len as usize {
                v.push(word(at + 4 * i)?);
            }
            at += s.len as usize * 4;
        }
        out.push((s, v));
    }
    if at != block.len() {
        return Err(format!("{} bytes left over", block.len() - at));
    }
    Ok((header, out))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_merge_across_small_gaps_only() {
        let mut d = vec![
            (Tex::Nodes, 10, 4),
            (Tex::Samples, 0, 3),
            (Tex::Nodes, 0, 8),
            (Tex::Nodes, 15, 2),
            (Tex::Nodes, 40, 1),
        ];
        let s = merged_spans(&mut d);
        assert_eq!(s[0], Span { tex: Tex::Nodes, start: 0, len: 17 });
        assert_eq!(s[1], Span { tex: Tex::Nodes, start: 40, len: 1 });
        assert_eq!(s[2], Span { tex: Tex::Samples, start: 0, len: 3 });
    }

    #[test]
    fn diffs_record_only_the_texels_that_changed() {
        let mut old = vec![0u32; 8];
        let mut dirty = Vec::new();
        diff_u32(&mut old, &[0, 0, 5, 0, 6, 0, 0, 0], Tex::Nodes, 80, &mut dirty);
        assert_eq!(dirty, vec![(Tex::Nodes, 82, 3)]);
        assert_eq!(old, vec![0, 0, 5, 0, 6, 0, 0, 0]);
        dirty.clear();
        diff_u32(&mut old, &[0, 0, 5, 0, 6, 0, 0, 0], Tex::Nodes, 80, &mut dirty);
        assert!(dirty.is_empty());
        let mut h = vec![0f32; 8];
        // Below half precision: no change on the GPU.
        diff_half(&mut h, &[[1e-9, 0.0, 0.0, 0.0], [0.0; 4]], Tex::Samples, 0, &mut dirty);
        assert!(dirty.is_empty());
        diff_half(&mut h, &[[0.0; 4], [0.5, 0.0, 0.0, 0.0]], Tex::Samples, 6, &mut dirty);
        assert_eq!(dirty, vec![(Tex::Samples, 7, 1)]);
    }
}
