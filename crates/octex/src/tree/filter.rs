//! Filtered samples: the 3D MIP map (paper sections 3 and 6).

use super::query::SampleRef;
use super::{flag, NodeId, Octex, Value};
use crate::geom::{clip_triangle, Aabb};
use crate::surface::Surface;

impl Octex {
    /// Recomputes the filtered sample of every node marked dirty since the last call (nodes
    /// created, painted or pruned, and their ancestors). A leaf's filtered sample is the mean
    /// of its samples, each weighed by the surface area it stands for (equally where that is
    /// not known: see [`Octex::update_filtered_on`]); a parent's is the area-weighted mean
    /// over its potential children, each missing child standing in with the parent's own
    /// samples.
    ///
    /// # Complexity
    /// Linear in the number of dirty nodes.
    pub fn update_filtered(&mut self) {
        if self.nodes[0].flags & flag::DIRTY != 0 {
            self.refresh(0);
        }
    }

    /// [`Octex::update_filtered`], first computing from `surface` the area each
    /// normal-tagged sample of a dirty node stands for where it is not known (samples made
    /// or re-tagged since), so that filtered samples weigh them by it. The paint engine
    /// calls this after every stroke.
    ///
    /// # Complexity
    /// Linear in the number of dirty nodes, plus a box query and a clipping of the triangles
    /// in the cell of each node whose tagged samples changed.
    pub fn update_filtered_on(&mut self, surface: &Surface) {
        if self.nodes[0].flags & flag::DIRTY != 0 {
            let cell = self.root.cell();
            self.refresh_on(0, &cell, surface, &mut Vec::new());
        }
    }

    /// Computes the area each normal-tagged sample stands for, from `surface`, wherever it
    /// is not known (a tree read from a file does not store them), and refreshes the
    /// filtered samples that depend on it. [`Session`](crate::paint::Session) calls this
    /// when it opens a tree.
    pub fn update_sample_areas(&mut self, surface: &Surface) {
        if !self.has_unknown_sample_areas() {
            return;
        }
        let stale: Vec<u32> =
            self.extras.iter().filter(|(_, e)| e.iter().any(|x| x.area < 0.0)).map(|(&n, _)| n).collect();
        for n in stale {
            self.mark_dirty(n);
        }
        self.update_filtered_on(surface);
    }

    /// True when some normal-tagged sample does not know the surface area it stands for
    /// (see [`Octex::update_sample_areas`]).
    pub fn has_unknown_sample_areas(&self) -> bool {
        self.extras.values().any(|e| e.iter().any(|x| x.area < 0.0))
    }

    fn refresh_on(&mut self, n: u32, cell: &Aabb, surface: &Surface, scratch: &mut Vec<u32>) {
        let node = self.nodes[n as usize];
        for o in 0..8 {
            if node.exists & (1 << o) != 0 {
                let c = node.slot_of(o);
                if self.nodes[c as usize].flags & flag::DIRTY != 0 {
                    self.refresh_on(c, &cell.octant(o), surface, scratch);
                }
            }
        }
        if self.extras_of(n).is_some_and(|e| e.iter().any(|x| x.area < 0.0)) {
            self.compute_sample_areas(n, cell, surface, scratch);
        }
        for ch in 0..self.channels.len() {
            let v = self.compute_filtered(n, ch);
            let c = &mut self.channels[ch];
            c.desc.ty.encode(v, c.filtered.get_mut(n as usize));
        }
        self.nodes[n as usize].flags &= !flag::DIRTY;
    }

    /// Sets the area each tagged sample of node `n` (cell `cell`) stands for: the area of
    /// the triangles inside the cell that a lookup with their normal gives that sample.
    fn compute_sample_areas(&mut self, n: u32, cell: &Aabb, surface: &Surface, tris: &mut Vec<u32>) {
        let Some(count) = self.extras_of(n).map(Vec::len) else { return };
        tris.clear();
        surface.query_box(cell, tris);
        // Clip in cell-centred coordinates (precision for small cells and large triangles).
        let c = cell.center();
        let local = Aabb::new(cell.min - c, cell.max - c);
        let mut area = [0.0f64; crate::tree::MAX_SAMPLES_PER_NODE];
        for &t in tris.iter() {
            let [a, b, d] = *surface.triangle(t);
            let Some(piece) = clip_triangle(&[a - c, b - c, d - c], &local) else { continue };
            let i = match self.pick_sample(n, Some(surface.normal(t))) {
                SampleRef::Primary => 0,
                SampleRef::Extra(i) => i + 1,
            };
            area[i.min(count)] += f64::from(piece.area);
        }
        if let Some(ex) = self.extras.get_mut(&n) {
            for (e, &a) in ex.iter_mut().zip(&area[1..]) {
                e.area = a as f32;
            }
        }
    }

    /// Marks every node dirty and recomputes all filtered samples.
    pub fn rebuild_filtered(&mut self) {
        for n in self.nodes.iter_mut() {
            if n.flags & flag::FREE == 0 {
                n.flags |= flag::DIRTY;
            }
        }
        self.refresh(0);
    }

    fn refresh(&mut self, n: u32) {
        let node = self.nodes[n as usize];
        for o in 0..8 {
            if node.exists & (1 << o) != 0 {
                let c = node.slot_of(o);
                if self.nodes[c as usize].flags & flag::DIRTY != 0 {
                    self.refresh(c);
                }
            }
        }
        for ch in 0..self.channels.len() {
            let v = self.compute_filtered(n, ch);
            let c = &mut self.channels[ch];
            c.desc.ty.encode(v, c.filtered.get_mut(n as usize));
        }
        self.nodes[n as usize].flags &= !flag::DIRTY;
    }

    /// The mean of a node's own samples in `channel`, each weighed by the surface area it
    /// stands for (equally while those areas are not known).
    pub(crate) fn own_mean(&self, n: u32, channel: usize) -> Value {
        let count = self.sample_count(NodeId(n));
        if count == 1 {
            return self.sample_value(n, SampleRef::Primary, channel);
        }
        let weights = self.sample_areas(n).filter(|w| w.iter().sum::<f32>() > 0.0);
        let mut acc = [0.0f64; 4];
        let mut total = 0.0f64;
        for i in 0..count {
            let r = if i == 0 { SampleRef::Primary } else { SampleRef::Extra(i - 1) };
            let w = weights.as_ref().map_or(1.0, |w| f64::from(w[i]));
            let v = self.sample_value(n, r, channel);
            for k in 0..4 {
                acc[k] += w * f64::from(v[k]);
            }
            total += w;
        }
        acc.map(|x| (x / total) as f32)
    }

    /// The filtered value `n` should hold, from its children's stored filtered samples.
    pub(crate) fn compute_filtered(&self, n: u32, channel: usize) -> Value {
        let node = self.nodes[n as usize];
        if node.exists == 0 {
            return self.own_mean(n, channel);
        }
        let ch = &self.channels[channel];
        let mut acc = [0.0f64; 4];
        let mut wsum = 0.0f64;
        let mut missing_area = 0.0f64;
        let mut missing_count = 0usize;
        let mut present = 0usize;
        for o in 0..8 {
            if node.potential & (1 << o) == 0 {
                continue;
            }
            let s = node.slot_of(o) as usize;
            let a = self.areas[s] as f64;
            if node.exists & (1 << o) != 0 {
                let v = ch.desc.ty.decode(ch.filtered.get(s));
                for k in 0..4 {
                    acc[k] += a * v[k] as f64;
                }
                wsum += a;
                present += 1;
            } else {
                missing_area += a;
                missing_count += 1;
            }
        }
        if missing_count > 0 {
            let v = self.own_mean(n, channel);
            for k in 0..4 {
                acc[k] += missing_area * v[k] as f64;
            }
            wsum += missing_area;
        }
        if wsum <= 0.0 {
            // Degenerate (zero-area) cells: weigh children equally.
            let mut acc = [0.0f32; 4];
            let total = present + missing_count;
            for o in 0..8 {
                if node.potential & (1 << o) == 0 {
                    continue;
                }
                let s = node.slot_of(o) as usize;
                let v = if node.exists & (1 << o) != 0 {
                    ch.desc.ty.decode(ch.filtered.get(s))
                } else {
                    self.own_mean(n, channel)
                };
                for k in 0..4 {
                    acc[k] += v[k] / total as f32;
                }
            }
            return acc;
        }
        acc.map(|x| (x / wsum) as f32)
    }

    /// The stored filtered sample of `node` (valid after [`Octex::update_filtered`]).
    pub fn filtered_value(&self, node: NodeId, channel: usize) -> Value {
        let ch = &self.channels[channel];
        ch.desc.ty.decode(ch.filtered.get(node.0 as usize))
    }

    /// Filtered lookup for a footprint of model-space width `width` at `p`: the filtered
    /// samples of the two levels whose cells are nearest that width, blended. Leaves deeper
    /// than the footprint are never reached; where the tree stops above it, the deepest value
    /// is used (it is constant below).
    pub fn get_filtered(&self, p: glam::Vec3, normal: Option<glam::Vec3>, width: f32, channel: usize) -> Value {
        let lod = if width > 0.0 { (self.root.size / width).log2() } else { f32::INFINITY };
        let lo = lod.floor().max(0.0);
        let t = if lod.is_finite() { (lod - lo).clamp(0.0, 1.0) } else { 0.0 };
        let d0 = if lod.is_finite() { lo as u32 } else { u32::MAX };
        let mut n = 0u32;
        let mut depth = 0u32;
        let Some(q) = self.root.lattice(p) else {
            return self.filtered_value(NodeId(0), channel);
        };
        // Value at depth d0 and d0 + 1.
        let mut v0: Option<Value> = None;
        loop {
            let node = self.nodes[n as usize];
            let here_leaf = node.exists == 0;
            if depth == d0 {
                v0 = Some(if here_leaf {
                    self.node_value(NodeId(n), normal, channel)
                } else {
                    self.filtered_value(NodeId(n), channel)
                });
            }
            if depth == d0.saturating_add(1) || here_leaf {
                let v1 = if here_leaf {
                    self.node_value(NodeId(n), normal, channel)
                } else {
                    self.filtered_value(NodeId(n), channel)
                };
                let a = v0.unwrap_or(v1);
                return std::array::from_fn(|k| a[k] + (v1[k] - a[k]) * t);
            }
            let o = super::lattice_octant(q, depth);
            if node.exists & (1 << o) == 0 {
                // Missing child: the parent's own sample stands for it at every depth below
                // (off the surface, below a parent with all its children, the filtered one).
                let v1 = if node.exists == node.potential {
                    self.filtered_value(NodeId(n), channel)
                } else {
                    self.node_value(NodeId(n), normal, channel)
                };
                let a = v0.unwrap_or(v1);
                return std::array::from_fn(|k| a[k] + (v1[k] - a[k]) * t);
            }
            n = node.slot_of(o);
            depth += 1;
        }
    }
}
