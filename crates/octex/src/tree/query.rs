//! Point lookups on the editable tree.

use glam::Vec3;

use super::{flag, normal, Extra, NodeId, Octex, Value};
use crate::geom::Aabb;

/// Which of a node's samples a lookup picked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleRef {
    /// The node's primary sample.
    Primary,
    /// The i-th normal-tagged extra sample.
    Extra(usize),
}

impl Octex {
    /// The deepest node whose cell holds `p`, with its cell and depth. Points outside the root
    /// cube give the root.
    #[inline]
    pub fn probe_leaf(&self, p: Vec3) -> (NodeId, Aabb, u8) {
        let mut cell = self.root.cell();
        let mut n = 0u32;
        let Some(q) = self.root.lattice(p) else {
            return (NodeId(0), cell, 0);
        };
        loop {
            let node = &self.nodes[n as usize];
            if node.exists == 0 {
                return (NodeId(n), cell, node.depth);
            }
            let o = super::lattice_octant(q, node.depth as u32);
            if node.exists & (1 << o) == 0 {
                return (NodeId(n), cell, node.depth);
            }
            cell = cell.octant(o);
            n = node.slot_of(o);
        }
    }

    /// Point lookup: the value the octex holds at `p` for `channel`, picking the sample that
    /// faces `normal` when the node has several (see [`Octex::node_value`]).
    pub fn get_value(&self, p: Vec3, normal: Option<Vec3>, channel: usize) -> Value {
        let (n, _, _) = self.probe_leaf(p);
        if !self.holds_sample(n) {
            // `p` is off the surface, in an octant no potential child covers, below a parent
            // whose children all exist: its sample stands for nothing, so use the filtered
            // one (as the packed form does).
            return self.filtered_for(n, normal, channel);
        }
        self.node_value(n, normal, channel)
    }

    /// What `node` stands for in `channel` (a leaf's colour, or a parent's colour for its
    /// missing children), picking by normal where the node holds normal-tagged samples (a
    /// thin part, paper section 5): the closest tagged sample within the merge threshold,
    /// else the untagged one.
    ///
    /// Without a normal a lookup cannot tell the sides of a thin part apart. It takes the
    /// painted side: the tagged sample that stands for the most surface of the node (the
    /// untagged sample holds what was there before paint came from any direction, so it is
    /// never preferred to a tagged one). Pass the surface normal wherever it is known.
    pub fn node_value(&self, node: NodeId, normal: Option<Vec3>, channel: usize) -> Value {
        let r = self.pick_sample(node.0, normal);
        self.sample_value(node.0, r, channel)
    }

    /// The normal-tagged extra samples of slot `n` (looked up only when it is flagged as
    /// having some).
    #[inline]
    pub(crate) fn extras_of(&self, n: u32) -> Option<&Vec<Extra>> {
        if self.nodes[n as usize].flags & flag::EXTRAS == 0 {
            return None;
        }
        self.extras.get(&n)
    }

    /// Number of samples (primary plus extras) the node holds.
    #[inline]
    pub fn sample_count(&self, node: NodeId) -> usize {
        if self.nodes[node.0 as usize].flags & flag::EXTRAS == 0 {
            return 1;
        }
        1 + self.extras.get(&node.0).map_or(0, |e| e.len())
    }

    /// The samples of a node as (normal, value of `channel`) pairs, primary first.
    pub fn node_samples(&self, node: NodeId, channel: usize) -> Vec<(Option<Vec3>, Value)> {
        let mut v = vec![(
            normal::decode(self.normals[node.0 as usize]),
            self.sample_value(node.0, SampleRef::Primary, channel),
        )];
        if let Some(ex) = self.extras.get(&node.0) {
            for (i, e) in ex.iter().enumerate() {
                v.push((normal::decode(e.normal), self.sample_value(node.0, SampleRef::Extra(i), channel)));
            }
        }
        v
    }

    pub(crate) fn sample_value(&self, n: u32, r: SampleRef, channel: usize) -> Value {
        let ch = &self.channels[channel];
        match r {
            SampleRef::Primary => ch.desc.ty.decode(ch.values.get(n as usize)),
            SampleRef::Extra(i) => {
                let e = &self.extras[&n][i];
                ch.desc.ty.decode(&e.data[self.extra_range(channel)])
            }
        }
    }

    pub(crate) fn sample_normal(&self, n: u32, r: SampleRef) -> u8 {
        match r {
            SampleRef::Primary => self.normals[n as usize],
            SampleRef::Extra(i) => self.extras[&n][i].normal,
        }
    }

    /// Picks a node's sample for a lookup facing `normal`: the closest tagged sample within
    /// the threshold; else an untagged sample; else the closest tagged one. Without a normal:
    /// see [`Octex::pick_without_normal`].
    pub(crate) fn pick_sample(&self, n: u32, normal_dir: Option<Vec3>) -> SampleRef {
        if self.nodes[n as usize].flags & flag::EXTRAS == 0 {
            return SampleRef::Primary;
        }
        let Some(ex) = self.extras.get(&n) else { return SampleRef::Primary };
        let cands = std::iter::once((SampleRef::Primary, self.normals[n as usize]))
            .chain(ex.iter().enumerate().map(|(i, e)| (SampleRef::Extra(i), e.normal)));
        let Some(dir) = normal_dir.and_then(|d| d.try_normalize()) else {
            return self.pick_without_normal(n);
        };
        let cos_t = self.normal_threshold_deg.to_radians().cos();
        let mut best: Option<(SampleRef, f32)> = None;
        let mut untagged = None;
        for (r, code) in cands {
            match normal::decode(code) {
                None => {
                    untagged.get_or_insert(r);
                }
                Some(nd) => {
                    let d = nd.dot(dir);
                    if best.is_none_or(|(_, bd)| d > bd) {
                        best = Some((r, d));
                    }
                }
            }
        }
        match (best, untagged) {
            (Some((r, d)), _) if d >= cos_t => r,
            (_, Some(u)) => u,
            (Some((r, _)), None) => r,
            (None, None) => SampleRef::Primary,
        }
    }

    /// The sample a lookup without a normal takes (see [`Octex::node_value`]): of the tagged
    /// samples, the one standing for the most surface (the first one while areas are not
    /// known); the untagged primary only when no sample is tagged.
    pub(crate) fn pick_without_normal(&self, n: u32) -> SampleRef {
        let Some(ex) = self.extras_of(n) else { return SampleRef::Primary };
        let areas = self.sample_areas(n);
        let mut best: Option<(SampleRef, f32)> = None;
        let primary_tagged = self.normals[n as usize] != normal::UNTAGGED;
        let cands = std::iter::once((SampleRef::Primary, primary_tagged))
            .chain(ex.iter().enumerate().map(|(i, e)| (SampleRef::Extra(i), e.normal != normal::UNTAGGED)));
        for (k, (r, tagged)) in cands.enumerate() {
            if !tagged {
                continue;
            }
            let a = areas.as_ref().map_or(0.0, |a| a[k]);
            if best.is_none_or(|(_, ba)| a > ba) {
                best = Some((r, a));
            }
        }
        best.map_or(SampleRef::Primary, |(r, _)| r)
    }

    /// The surface area each sample of `node` stands for, primary first, when the node holds
    /// normal-tagged samples whose areas are known (computed from the surface after each
    /// stroke, or by [`Octex::update_sample_areas`]); `None` otherwise (a node with one
    /// sample: it stands for the node's whole area, [`Octex::node_area`]).
    pub fn sample_areas_of(&self, node: NodeId) -> Option<Vec<f32>> {
        self.sample_areas(node.0)
    }

    /// The surface area each sample of node `n` stands for, primary first, when known (every
    /// extra's area computed since its node last changed).
    pub(crate) fn sample_areas(&self, n: u32) -> Option<Vec<f32>> {
        let ex = self.extras_of(n)?;
        if ex.iter().any(|e| e.area < 0.0) {
            return None;
        }
        let tagged: f32 = ex.iter().map(|e| e.area).sum();
        Some(std::iter::once((self.areas[n as usize] - tagged).max(0.0)).chain(ex.iter().map(|e| e.area)).collect())
    }
}
