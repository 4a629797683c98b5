//! Statistics and self-checks.

use serde::Serialize;

use super::build::child_geometry;
use super::{flag, NodeId, Octex, NONE};
use crate::surface::Surface;

/// Bytes held by each part of a tree.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MemoryBreakdown {
    /// Node records (child offsets, masks, depth, flags, parent links).
    pub nodes: usize,
    /// Primary samples of all channels.
    pub samples: usize,
    /// Filtered (MIP) samples of all channels, with the side records of thin parts.
    pub filtered: usize,
    /// Per-node surface areas (filter weights).
    pub areas: usize,
    /// Per-node normal codes (of the primary sample, and of the tagged samples below).
    pub normals: usize,
    /// Normal-tagged extra samples.
    pub extras: usize,
}

impl MemoryBreakdown {
    /// Sum of all parts.
    pub fn total(&self) -> usize {
        self.nodes + self.samples + self.filtered + self.areas + self.normals + self.extras
    }
}

/// Counts describing a tree.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Stats {
    /// Live nodes.
    pub nodes: usize,
    /// Nodes without children.
    pub leaves: usize,
    /// Nodes with children.
    pub parents: usize,
    /// Deepest live node.
    pub max_depth: u8,
    /// Existing children per parent.
    pub avg_children_per_parent: f64,
    /// Potential children per parent (known once a node is split).
    pub avg_potential_per_parent: f64,
    /// Samples held, primary and normal-tagged.
    pub samples: usize,
    /// Normal-tagged extra samples.
    pub extra_samples: usize,
    /// Leaves at each depth.
    pub leaves_per_depth: Vec<usize>,
    /// Slots allocated (live and free).
    pub slots: usize,
    /// Bytes in memory, by part.
    pub memory: MemoryBreakdown,
}

impl Octex {
    /// Counts and memory of the tree.
    pub fn stats(&self) -> Stats {
        let mut s = Stats {
            leaves_per_depth: vec![0; super::MAX_DEPTH as usize + 1],
            slots: self.nodes.len(),
            ..Default::default()
        };
        let mut kids = 0usize;
        let mut pot = 0usize;
        for n in self.nodes.iter() {
            if n.flags & flag::FREE != 0 {
                continue;
            }
            s.nodes += 1;
            s.max_depth = s.max_depth.max(n.depth);
            if n.exists == 0 {
                s.leaves += 1;
                s.leaves_per_depth[n.depth as usize] += 1;
            } else {
                s.parents += 1;
                kids += n.exists.count_ones() as usize;
                pot += n.potential.count_ones() as usize;
            }
        }
        s.leaves_per_depth.truncate(s.max_depth as usize + 1);
        s.avg_children_per_parent = if s.parents > 0 { kids as f64 / s.parents as f64 } else { 0.0 };
        s.avg_potential_per_parent = if s.parents > 0 { pot as f64 / s.parents as f64 } else { 0.0 };
        s.extra_samples = self.extras.values().map(|e| e.len()).sum();
        s.samples = s.nodes + s.extra_samples;
        s.memory = self.memory();
        s
    }

    /// Bytes held, part by part (what [`Octex::stats`] reports as `memory`), without walking
    /// the nodes: from the arrays' capacities and the normal-tagged extras.
    pub fn memory(&self) -> MemoryBreakdown {
        let rec = self.record_bytes();
        MemoryBreakdown {
            nodes: self.nodes.bytes() + self.free_blocks.iter().map(|f| f.capacity() * 4).sum::<usize>(),
            samples: self.channels.iter().map(|c| c.values.bytes()).sum(),
            filtered: self.channels.iter().map(|c| c.filtered.bytes()).sum::<usize>()
                + self.dir_filtered.bytes(|e| extras_bytes(e, rec)),
            areas: self.areas.bytes(),
            normals: self.normals.bytes() + self.dirs.bytes() + self.facings.bytes(),
            extras: self.extras.bytes(|e| extras_bytes(e, rec)),
        }
    }

    /// Heap bytes that keeping `self` costs beside `other`, a later or earlier state of the
    /// same tree (an undo step beside the current tree): the storage pages `other` does not
    /// share with it (the tree's arrays are copy-on-write pages: see ARCHITECTURE.md), its
    /// page tables and its free lists.
    ///
    /// # Complexity
    /// Linear in the number of pages (one per 1,024 slots), not in the nodes.
    pub fn unshared_bytes(&self, other: &Octex) -> usize {
        let rec = self.record_bytes();
        let mut b = std::mem::size_of::<Octex>()
            + self.nodes.unshared_bytes(&other.nodes)
            + self.normals.unshared_bytes(&other.normals)
            + self.dirs.unshared_bytes(&other.dirs)
            + self.facings.unshared_bytes(&other.facings)
            + self.dir_filtered.unshared_bytes(&other.dir_filtered, |e| extras_bytes(e, rec))
            + self.areas.unshared_bytes(&other.areas)
            + self.extras.unshared_bytes(&other.extras, |e| extras_bytes(e, rec))
            + self.free_blocks.iter().map(|f| f.capacity() * 4).sum::<usize>();
        for (i, c) in self.channels.iter().enumerate() {
            b += match other.channels.get(i) {
                Some(o) => c.values.unshared_bytes(&o.values) + c.filtered.unshared_bytes(&o.filtered),
                None => c.values.bytes() + c.filtered.bytes(),
            };
        }
        b
    }

    /// Checks every structural invariant and the filtered samples of nodes that are not
    /// marked dirty. Returns every problem found.
    pub fn validate(&self) -> Result<(), Vec<String>> {
        let mut errs = Vec::new();
        let mut live = 0usize;
        let rec = self.record_bytes();
        for ch in &self.channels {
            let want = self.nodes.len();
            if ch.values.len() != want || ch.filtered.len() != want {
                errs.push(format!("channel {:?}: sample arrays do not match the node count", ch.desc.name));
            }
        }
        if self.normals.len() != self.nodes.len() || self.areas.len() != self.nodes.len() {
            errs.push("normal or area arrays do not match the node count".into());
        }
        if self.nodes[0].flags & flag::FREE != 0 || self.nodes[0].parent != NONE {
            errs.push("root is not a live parentless node".into());
        }
        // Walk from the root so only reachable nodes count.
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            live += 1;
            let node = self.nodes[n as usize];
            if node.flags & flag::FREE != 0 {
                errs.push(format!("node {n}: reachable but marked free"));
            }
            if node.exists & !node.potential != 0 {
                errs.push(format!(
                    "node {n}: children {:08b} outside potential mask {:08b}",
                    node.exists, node.potential
                ));
            }
            if (node.first_child != NONE) != (node.flags & flag::SPLIT != 0 && node.potential != 0) {
                errs.push(format!("node {n}: split flag and child block disagree"));
            }
            if node.exists != 0 && node.first_child == NONE {
                errs.push(format!("node {n}: children but no block"));
            }
            let has_extras = self.extras.get(&n).is_some_and(|e| !e.is_empty());
            if has_extras != (node.flags & flag::EXTRAS != 0) {
                errs.push(format!("node {n}: extras flag disagrees with the extras table"));
            }
            if let Some(ex) = self.extras.get(&n) {
                if ex.iter().any(|e| e.data.len() != rec) {
                    errs.push(format!("node {n}: malformed extra sample"));
                }
            }
            if node.flags & flag::DIRTY != 0
                && node.parent != NONE
                && self.nodes[node.parent as usize].flags & flag::DIRTY == 0
            {
                errs.push(format!("node {n}: dirty below a clean parent"));
            }
            if node.first_child != NONE {
                let size = node.potential.count_ones();
                if node.first_child as usize + size as usize > self.nodes.len() {
                    errs.push(format!("node {n}: child block out of range"));
                    continue;
                }
                let mut child_area = 0.0f64;
                for o in 0..8 {
                    if node.potential & (1 << o) == 0 {
                        continue;
                    }
                    let s = node.slot_of(o);
                    let c = self.nodes[s as usize];
                    child_area += self.areas[s as usize] as f64;
                    if c.parent != n || c.depth != node.depth + 1 {
                        errs.push(format!("node {n}: slot {s} has parent {} depth {}", c.parent, c.depth));
                    }
                    let exists = node.exists & (1 << o) != 0;
                    if exists == (c.flags & flag::FREE != 0) {
                        errs.push(format!("node {n}: octant {o} exists={exists} but slot free flag disagrees"));
                    }
                    if exists {
                        stack.push(s);
                    }
                }
                // f32 clipping of big triangles against small cells: allow 1% of the
                // area plus a sliver of the cell's face.
                let a = self.areas[n as usize] as f64;
                let edge = self.root.cell_size(node.depth) as f64;
                if (child_area - a).abs() > 1e-2 * a + 1e-4 * edge * edge {
                    errs.push(format!("node {n}: children areas sum to {child_area} but node area is {a}"));
                }
            }
            if node.flags & flag::DIRTY == 0 {
                for c in 0..self.channels.len() {
                    let want = self.channels[c].desc.ty.quantize(self.compute_filtered(n, c));
                    let have = self.filtered_value(NodeId(n), c);
                    let tol = match self.channels[c].desc.ty {
                        super::ChannelType::Rgb8 | super::ChannelType::Rgba8 => 1.5 / 255.0,
                        super::ChannelType::F32 => 1e-4 * want[0].abs().max(1.0),
                        _ => 2e-3 * want.iter().fold(1.0f32, |m, x| m.max(x.abs())),
                    };
                    if want.iter().zip(have.iter()).any(|(w, h)| (w - h).abs() > tol) {
                        errs.push(format!("node {n}: channel {c} filtered sample {have:?} should be {want:?}"));
                    }
                }
            }
            if errs.len() > 50 {
                break;
            }
        }
        if errs.len() <= 50 && live != self.live {
            errs.push(format!("{} nodes reachable but the count says {}", live, self.live));
        }
        if errs.is_empty() {
            Ok(())
        } else {
            Err(errs)
        }
    }

    /// Like [`Octex::validate`], and also recomputes each split node's potential mask and
    /// child areas from `surface` (an exact triangle/box test and clipping).
    pub fn validate_geometry(&self, surface: &Surface) -> Result<(), Vec<String>> {
        let mut errs = self.validate().err().unwrap_or_default();
        let mut stack = vec![(0u32, self.root.cell())];
        let mut buf = Vec::new();
        while let Some((n, cell)) = stack.pop() {
            let node = self.nodes[n as usize];
            if node.first_child == NONE {
                continue;
            }
            buf.clear();
            surface.query_box(&cell, &mut buf);
            let g = child_geometry(surface, &cell, &buf, self.cos_half_threshold(), None);
            if g.potential != node.potential {
                errs.push(format!(
                    "node {n}: potential mask {:08b} but the surface crosses {:08b}",
                    node.potential, g.potential
                ));
                continue;
            }
            for o in 0..8 {
                if node.potential & (1 << o) == 0 {
                    continue;
                }
                let s = node.slot_of(o);
                let a = self.areas[s as usize];
                if (a - g.area[o]).abs() > 1e-4 * g.area[o].max(1e-12) + 1e-12 {
                    errs.push(format!("node {n}: octant {o} area {a} should be {}", g.area[o]));
                }
                if node.exists & (1 << o) != 0 {
                    stack.push((s, cell.octant(o)));
                }
            }
            if errs.len() > 50 {
                break;
            }
        }
        if errs.is_empty() {
            Ok(())
        } else {
            Err(errs)
        }
    }
}

/// Heap bytes of one node's list of normal-tagged samples with `rec`-byte records.
pub(crate) fn extras_bytes(e: &[super::Extra], rec: usize) -> usize {
    24 + e.len() * (std::mem::size_of::<super::Extra>() + rec)
}
