//! The octex as the browser's GPU stores it: two data textures, kept here as a CPU mirror.
//!
//! Following Lefebvre, Hornus and Neyret (GPU Gems 2, ch. 37), every node is a 2×2×2 block:
//! - the **node pool** (`R32UI`, [`POOL_WIDTH`] texels a row) holds 8 texels per node slot,
//!   texel `8 * slot + octant` = child slot + 1, or 0 when that octant has no child (the point
//!   then takes the node's own samples);
//! - the **sample pool** (`RGBA16F`: half floats, finer than 8-bit channels and the merge
//!   threshold need, half the bytes of `RGBA32F`) holds [`SAMPLES_PER_NODE`] samples per slot, each
//!   `1 + channels` texels: `(nx, ny, nz, flag)` with flag 0 = unused, 1 = untagged,
//!   2 = tagged with that normal, then one RGBA texel per channel.
//!
//! - the **grid** (`R32UI`, [`GRID_TEXELS`] texels) is a shortcut past the top of the tree:
//!   texel `x + 32 y + 1024 z` names the deepest node at depth <= [`GRID_DEPTH`] holding the
//!   depth-5 cell `(x, y, z)` of the root cube, as `(slot + 1) | depth << 27`, so the shader
//!   starts its walk there (five dependent texture fetches fewer a pixel).
//!
//! Slots are the engine's node slots, which stay put while the tree is edited, so a stroke
//! rewrites only the slots it touched. After each change the pool compares the rewritten
//! texels with the mirror and sends only the [`SEGMENT`]-texel segments that differ, merged
//! into linear texel ranges (the page uploads each with one to three `texSubImage2D` calls).

use std::collections::BTreeSet;

use crate::engine::{Changed, Engine, NodeSink};

/// Texels per texture row (both pools). 2048 keeps a row small (8 KiB of nodes) and allows
/// 1M nodes within an 8192-row texture even in software GL.
pub const POOL_WIDTH: usize = 2048;
/// Samples kept per node on the GPU. Thin surfaces need two (one per side); a node with more
/// shows its first two.
pub const SAMPLES_PER_NODE: usize = 2;
/// Texels per change-tracking segment: small enough that the scattered slots one dab touches
/// in a big tree do not drag whole rows along, large enough to keep the span list short.
pub const SEGMENT: usize = 32;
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
/// Magic of a pool message ("OXPL").
pub const POOL_MAGIC: u32 = u32::from_le_bytes(*b"OXPL");

/// A linear range of texels of one texture (texel `i` is at `(i % POOL_WIDTH, i / POOL_WIDTH)`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Span {
    /// 0 = node pool, 1 = sample pool, 2 = grid.
    pub tex: u8,
    /// First texel.
    pub start: u32,
    /// Texel count.
    pub len: u32,
}

/// The CPU mirror of the two GPU textures.
#[derive(Debug, Clone)]
pub struct GpuPool {
    channels: usize,
    capacity: u32,
    written: u32,
    nodes: Vec<u32>,
    samples: Vec<f32>,
    grid: Vec<u32>,
    dirty_nodes: BTreeSet<u32>,
    dirty_samples: BTreeSet<u32>,
    dirty_grid: BTreeSet<u32>,
    full: bool,
}

struct Writer<'a> {
    nodes: &'a mut [u32],
    samples: &'a mut [f32],
    stride: usize,
    count: usize,
}

impl NodeSink for Writer<'_> {
    fn child(&mut self, octant: usize, child_slot: u32) {
        if octant < 8 {
            self.nodes[octant] = child_slot + 1;
        }
    }
    fn sample(&mut self, normal: Option<[f32; 3]>, values: &[[f32; 4]]) {
        if self.count >= SAMPLES_PER_NODE {
            return;
        }
        let base = self.count * self.stride * 4;
        let (n, flag) = match normal {
            Some(n) => (n, 2.0),
            None => ([0.0; 3], 1.0),
        };
        self.samples[base..base + 4].copy_from_slice(&[n[0], n[1], n[2], flag]);
        for (c, v) in values.iter().take(self.stride - 1).enumerate() {
            let o = base + 4 * (c + 1);
            self.samples[o..o + 4].copy_from_slice(v);
        }
        self.count += 1;
    }
}

impl GpuPool {
    /// A pool holding every node of `engine`.
    pub fn new(engine: &dyn Engine) -> Self {
        let channels = engine.channels().len().max(1);
        let mut pool = GpuPool {
            channels,
            capacity: 0,
            written: 0,
            nodes: Vec::new(),
            samples: Vec::new(),
            grid: vec![0; GRID_TEXELS],
            dirty_nodes: BTreeSet::new(),
            dirty_samples: BTreeSet::new(),
            dirty_grid: BTreeSet::new(),
            full: true,
        };
        pool.update(engine, &Changed::All);
        pool.full = true;
        pool
    }

    /// Texels per sample (`1 + channels`).
    pub fn sample_stride(&self) -> usize {
        1 + self.channels
    }

    fn sample_texels(&self) -> usize {
        SAMPLES_PER_NODE * self.sample_stride()
    }

    /// Rows of the node texture.
    pub fn node_rows(&self) -> u32 {
        (self.capacity as usize * 8).div_ceil(POOL_WIDTH) as u32
    }

    /// Rows of the sample texture.
    pub fn sample_rows(&self) -> u32 {
        (self.capacity as usize * self.sample_texels()).div_ceil(POOL_WIDTH) as u32
    }

    /// Rows of the grid texture.
    pub fn grid_rows(&self) -> u32 {
        GRID_TEXELS.div_ceil(POOL_WIDTH) as u32
    }

    /// GPU memory of the three textures, bytes.
    pub fn gpu_bytes(&self) -> usize {
        (self.node_rows() as usize * 4 + self.sample_rows() as usize * 8 + self.grid_rows() as usize * 4) * POOL_WIDTH
    }

    fn grow(&mut self, slots: u32) {
        let mut cap = self.capacity.max(MIN_SLOTS);
        while cap < slots {
            cap = cap.saturating_mul(2);
        }
        if cap == self.capacity {
            return;
        }
        self.capacity = cap;
        self.nodes.resize(self.node_rows() as usize * POOL_WIDTH, 0);
        let n = self.sample_rows() as usize * POOL_WIDTH * 4;
        self.samples.resize(n, 0.0);
        self.full = true;
    }

    fn write_slot(&mut self, engine: &dyn Engine, slot: u32) {
        let st = self.sample_texels();
        let n0 = slot as usize * 8;
        let s0 = slot as usize * st * 4;
        let mut nodes = [0u32; 8];
        let mut samples = vec![0f32; st * 4];
        if slot < engine.slot_count() {
            let mut w = Writer { nodes: &mut nodes, samples: &mut samples, stride: self.sample_stride(), count: 0 };
            engine.write_node(slot, &mut w);
        }
        if self.nodes[n0..n0 + 8] != nodes {
            self.nodes[n0..n0 + 8].copy_from_slice(&nodes);
            mark(&mut self.dirty_nodes, n0, 8);
        }
        if self.samples[s0..s0 + st * 4] != samples[..] {
            self.samples[s0..s0 + st * 4].copy_from_slice(&samples);
            mark(&mut self.dirty_samples, s0 / 4, st);
        }
    }

    /// Rewrites the slots `changed` names and records the rows that now differ.
    pub fn update(&mut self, engine: &dyn Engine, changed: &Changed) {
        let count = engine.slot_count();
        self.grow(count.max(1));
        match changed {
            Changed::All => {
                let upto = count.max(self.written);
                for slot in 0..upto {
                    self.write_slot(engine, slot);
                }
            }
            Changed::Nodes(slots) => {
                for &slot in slots {
                    if slot < self.capacity {
                        self.write_slot(engine, slot);
                    }
                }
                // Slots past the new end were freed.
                for slot in count..self.written.min(self.capacity) {
                    self.write_slot(engine, slot);
                }
            }
        }
        self.written = count;
        self.update_grid();
    }

    /// Recomputes the grid from the node pool (a walk over the top [`GRID_DEPTH`] levels and
    /// the grid's texels) and records the texels that changed.
    fn update_grid(&mut self) {
        let mut grid = std::mem::take(&mut self.grid);
        let before = grid.clone();
        self.fill_grid(&mut grid, 0, 0, [0; 3]);
        for (seg, (a, b)) in grid.chunks(SEGMENT).zip(before.chunks(SEGMENT)).enumerate() {
            if a != b {
                self.dirty_grid.insert(seg as u32);
            }
        }
        self.grid = grid;
    }

    /// Fills the grid cells under node `slot` at `depth`, whose cell's first grid cell is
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

    /// The changed rows since the last call, as a binary message (see the module docs and
    /// `web/src/protocol.ts`), with `extra` JSON merged into its header. Clears the record.
    pub fn take_message(&mut self, extra: serde_json::Value, whole: bool) -> Vec<u8> {
        let mut spans = Vec::new();
        if whole || self.full {
            spans.push(Span { tex: 0, start: 0, len: self.node_rows() * POOL_WIDTH as u32 });
            spans.push(Span { tex: 1, start: 0, len: self.sample_rows() * POOL_WIDTH as u32 });
            spans.push(Span { tex: 2, start: 0, len: GRID_TEXELS as u32 });
        } else {
            spans.extend(runs(&self.dirty_nodes, 0));
            spans.extend(runs(&self.dirty_samples, 1));
            spans.extend(runs(&self.dirty_grid, 2));
        }
        let full = whole || self.full;
        if !whole {
            self.full = false;
            self.dirty_nodes.clear();
            self.dirty_samples.clear();
            self.dirty_grid.clear();
        }
        self.encode(&spans, full, extra)
    }

    fn encode(&self, spans: &[Span], full: bool, extra: serde_json::Value) -> Vec<u8> {
        let mut header = serde_json::json!({
            "kind": "pool",
            "full": full,
            "width": POOL_WIDTH,
            "node_rows": self.node_rows(),
            "sample_rows": self.sample_rows(),
            "grid_rows": self.grid_rows(),
            "grid_depth": GRID_DEPTH,
            "sample_stride": self.sample_stride(),
            "samples_per_node": SAMPLES_PER_NODE,
            "spans": spans.iter().map(|s| serde_json::json!([s.tex, s.start, s.len])).collect::<Vec<_>>(),
        });
        if let (Some(h), serde_json::Value::Object(e)) = (header.as_object_mut(), extra) {
            h.extend(e);
        }
        let mut json = serde_json::to_vec(&header).unwrap_or_default();
        while json.len() % 4 != 0 {
            json.push(b' ');
        }
        let body: usize = spans.iter().map(|s| s.len as usize * if s.tex == 1 { 8 } else { 4 }).sum();
        let mut out = Vec::with_capacity(8 + json.len() + body);
        out.extend_from_slice(&POOL_MAGIC.to_le_bytes());
        out.extend_from_slice(&(json.len() as u32).to_le_bytes());
        out.extend_from_slice(&json);
        for s in spans {
            let (a, b) = (s.start as usize, (s.start + s.len) as usize);
            if s.tex == 0 {
                for v in &self.nodes[a..b] {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            } else if s.tex == 2 {
                for v in &self.grid[a..b] {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            } else {
                for &v in &self.samples[a * 4..b * 4] {
                    out.extend_from_slice(&half::f16::from_f32(v).to_bits().to_le_bytes());
                }
            }
        }
        out
    }

    /// The node texel `i` (for tests).
    pub fn node_texel(&self, i: usize) -> u32 {
        self.nodes[i]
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

    /// Texel index of sample `k` of `slot` in the sample pool.
    pub fn sample_index(&self, slot: u32, k: usize) -> usize {
        slot as usize * self.sample_texels() + k * self.sample_stride()
    }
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

fn mark(segments: &mut BTreeSet<u32>, texel: usize, count: usize) {
    for s in texel / SEGMENT..=(texel + count - 1) / SEGMENT {
        segments.insert(s as u32);
    }
}

/// Dirty segments merged into texel ranges.
fn runs(segments: &BTreeSet<u32>, tex: u8) -> Vec<Span> {
    let seg = SEGMENT as u32;
    let mut out: Vec<Span> = Vec::new();
    for &s in segments {
        match out.last_mut() {
            Some(r) if r.start + r.len == s * seg => r.len += seg,
            _ => out.push(Span { tex, start: s * seg, len: seg }),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_merge_adjacent_segments() {
        let segs: BTreeSet<u32> = [1, 2, 3, 7, 9, 10].into_iter().collect();
        let r = runs(&segs, 0);
        let s = SEGMENT as u32;
        assert_eq!(r.len(), 3);
        assert_eq!((r[0].start, r[0].len), (s, 3 * s));
        assert_eq!((r[2].start, r[2].len), (9 * s, 2 * s));
    }
}
