//! Editing samples: compositing paint (with normal tags) and pruning.

use glam::Vec3;

use super::query::SampleRef;
use super::{flag, normal, ChannelType, Extra, NodeId, Octex, Value, MAX_SAMPLES_PER_NODE};

impl Octex {
    fn write_sample(&mut self, n: u32, r: SampleRef, channel: usize, v: Value) {
        let range = self.extra_range(channel);
        let ch = &mut self.channels[channel];
        match r {
            SampleRef::Primary => ch.desc.ty.encode(v, ch.values.get_mut(n as usize)),
            SampleRef::Extra(i) => {
                let ty = ch.desc.ty;
                let e = self.extras.get_mut(&n).expect("extra sample exists");
                ty.encode(v, &mut e[i].data[range]);
            }
        }
    }

    /// The all-channel record of one sample.
    fn sample_record(&self, n: u32, r: SampleRef) -> Vec<u8> {
        match r {
            SampleRef::Extra(i) => self.extras[&n][i].data.clone(),
            SampleRef::Primary => {
                let mut rec = Vec::with_capacity(self.record_bytes());
                for ch in &self.channels {
                    rec.extend_from_slice(ch.values.get(n as usize));
                }
                rec
            }
        }
    }

    /// Sets every sample of `node` in `channel` to `v`.
    pub fn set_node_value(&mut self, node: NodeId, channel: usize, v: Value) {
        self.composite(node, None, channel, |_| v);
    }

    /// Edits the sample of `node` that faces `normal` (paper section 5): a sample within the
    /// merge threshold is updated in place and its normal averaged with the incoming one;
    /// otherwise a new tagged sample is added (a copy of the node's untagged sample, or of the
    /// closest one) and `f` applied to it. On a cell that holds only one side of the surface
    /// the first tagged paint simply tags the node's sample. Without a normal, `f` is applied
    /// to every sample of the node.
    pub fn composite(
        &mut self,
        node: NodeId,
        normal_dir: Option<Vec3>,
        channel: usize,
        mut f: impl FnMut(Value) -> Value,
    ) {
        let n = node.0;
        self.mark_dirty(n);
        let Some(dir) = normal_dir.and_then(|d| d.try_normalize()) else {
            let count = self.sample_count(node);
            for i in 0..count {
                let r = if i == 0 { SampleRef::Primary } else { SampleRef::Extra(i - 1) };
                let v = self.sample_value(n, r, channel);
                self.write_sample(n, r, channel, f(v));
            }
            return;
        };
        let target = self.facing_sample(n, dir);
        let v = self.sample_value(n, target, channel);
        self.write_sample(n, target, channel, f(v));
    }

    /// [`Octex::composite`] of several pieces of paint into one node, `f(value, coverage)`
    /// for each `(normal, coverage)` of `paint`, each sample changed once: pieces that land
    /// on the same sample (their normals both within the merge threshold of it) composite
    /// the strongest coverage among them, not one over the other. One stroke never
    /// stacks beyond its opacity.
    pub fn composite_pieces(
        &mut self,
        node: NodeId,
        paint: &[(Option<Vec3>, f32)],
        channel: usize,
        f: impl Fn(Value, f32) -> Value,
    ) {
        if let [(normal, c)] = paint {
            let c = *c;
            return self.composite(node, *normal, channel, |v| f(v, c));
        }
        let n = node.0;
        self.mark_dirty(n);
        // (sample, coverage), each sample once.
        let mut hits: [(SampleRef, f32); MAX_SAMPLES_PER_NODE] = [(SampleRef::Primary, 0.0); MAX_SAMPLES_PER_NODE];
        let mut k = 0;
        let mut add = |r: SampleRef, c: f32| match hits[..k].iter_mut().find(|h| h.0 == r) {
            Some(h) => h.1 = h.1.max(c),
            None if k < MAX_SAMPLES_PER_NODE => {
                hits[k] = (r, c);
                k += 1;
            }
            None => {}
        };
        for &(normal, c) in paint {
            match normal.and_then(|d| d.try_normalize()) {
                Some(dir) => add(self.facing_sample(n, dir), c),
                None => {
                    for i in 0..self.sample_count(node) {
                        add(if i == 0 { SampleRef::Primary } else { SampleRef::Extra(i - 1) }, c);
                    }
                }
            }
        }
        for &(r, c) in &hits[..k] {
            let v = self.sample_value(n, r, channel);
            self.write_sample(n, r, channel, f(v, c));
        }
    }

    /// The sample of node `n` that paint facing `dir` (unit) goes to, made or re-tagged as
    /// [`Octex::composite`] describes.
    fn facing_sample(&mut self, n: u32, dir: Vec3) -> SampleRef {
        let cos_t = self.normal_threshold_deg.to_radians().cos();
        let count = self.sample_count(NodeId(n));
        // Closest tagged sample and the first untagged one.
        let mut best: Option<(SampleRef, f32, Vec3)> = None;
        let mut untagged = None;
        for i in 0..count {
            let r = if i == 0 { SampleRef::Primary } else { SampleRef::Extra(i - 1) };
            match normal::decode(self.sample_normal(n, r)) {
                None => {
                    untagged.get_or_insert(r);
                }
                Some(nd) => {
                    let d = nd.dot(dir);
                    if best.is_none_or(|(_, bd, _)| d > bd) {
                        best = Some((r, d, nd));
                    }
                }
            }
        }
        match best {
            Some((r, d, nd)) if d >= cos_t || count >= MAX_SAMPLES_PER_NODE => {
                // Merge: average the normals.
                let avg = normal::encode((nd + dir).try_normalize().unwrap_or(dir));
                if avg != self.sample_normal(n, r) {
                    self.set_sample_normal(n, r, avg);
                    self.forget_sample_areas(n);
                }
                r
            }
            _ => {
                let mixed = self.nodes[n as usize].flags & flag::MIXED != 0;
                if best.is_none() && count == 1 && !mixed {
                    // One side of the surface only: tag the sample in place.
                    self.normals[n as usize] = normal::encode(dir);
                    SampleRef::Primary
                } else {
                    let base = untagged.or(best.map(|b| b.0)).unwrap_or(SampleRef::Primary);
                    let data = self.sample_record(n, base);
                    self.forget_sample_areas(n);
                    let list = self.extras.get_or_default(n);
                    list.push(Extra::new(normal::encode(dir), data));
                    self.nodes[n as usize].flags |= flag::EXTRAS;
                    SampleRef::Extra(list.len() - 1)
                }
            }
        }
    }

    /// Marks the area shares of node `n`'s samples as unknown (its set of tagged samples or
    /// their normals changed).
    pub(crate) fn forget_sample_areas(&mut self, n: u32) {
        if let Some(ex) = self.extras.get_mut(&n) {
            for e in ex {
                e.area = super::UNKNOWN_AREA;
            }
        }
    }

    fn set_sample_normal(&mut self, n: u32, r: SampleRef, code: u8) {
        match r {
            SampleRef::Primary => self.normals[n as usize] = code,
            SampleRef::Extra(i) => self.extras.get_mut(&n).expect("extra exists")[i].normal = code,
        }
    }

    /// True when all channels of two samples agree within `eps` in each channel's own unit
    /// (see [`within_epsilon`]), exactly (the stored bytes) when `eps == 0`.
    fn samples_match(&self, a: u32, ra: SampleRef, b: u32, rb: SampleRef, eps: f32) -> bool {
        if eps <= 0.0 {
            // Channel by channel, in place (this runs for every leaf a prune looks at).
            let mut start = 0;
            return self.channels.iter().all(|ch| {
                let range = start..start + ch.desc.ty.bytes();
                start = range.end;
                let part = |n: u32, r: SampleRef| match r {
                    SampleRef::Primary => ch.values.get(n as usize),
                    SampleRef::Extra(i) => &self.extras[&n][i].data[range.clone()],
                };
                part(a, ra) == part(b, rb)
            });
        }
        (0..self.channels.len()).all(|c| {
            let ty = self.channels[c].desc.ty;
            let va = self.sample_value(a, ra, c);
            let vb = self.sample_value(b, rb, c);
            (0..ty.components()).all(|k| within_epsilon(ty, va[k], vb[k], eps))
        })
    }

    /// True when node `a` stands for the same thing as node `b` within `eps`: both hold one
    /// sample with matching values (normals are then irrelevant: every lookup gets that
    /// sample), or both hold the same tagged samples.
    fn nodes_match(&self, a: u32, b: u32, eps: f32) -> bool {
        let ca = self.sample_count(NodeId(a));
        let cb = self.sample_count(NodeId(b));
        if ca != cb {
            return false;
        }
        if ca == 1 {
            return self.samples_match(a, SampleRef::Primary, b, SampleRef::Primary, eps);
        }
        (0..ca).all(|i| {
            let ri = if i == 0 { SampleRef::Primary } else { SampleRef::Extra(i - 1) };
            let code = self.sample_normal(a, ri);
            (0..cb).any(|j| {
                let rj = if j == 0 { SampleRef::Primary } else { SampleRef::Extra(j - 1) };
                self.sample_normal(b, rj) == code && self.samples_match(a, ri, b, rj, eps)
            })
        })
    }

    /// Collapses a node's samples into one untagged sample when they all agree within `eps`.
    fn collapse_samples(&mut self, n: u32, eps: f32) {
        let count = self.sample_count(NodeId(n));
        if count == 1 {
            return;
        }
        let all_same = (1..count).all(|i| self.samples_match(n, SampleRef::Primary, n, SampleRef::Extra(i - 1), eps));
        if all_same {
            self.extras.remove(&n);
            self.nodes[n as usize].flags &= !flag::EXTRAS;
            self.normals[n as usize] = normal::UNTAGGED;
            self.mark_dirty(n);
        }
    }

    /// Removes leaf children that equal what their parent stands for, within `eps(depth)`
    /// (the child's depth), bottom-up; a parent whose children all go becomes a leaf, so
    /// painting a region back to its base colour shrinks the tree again. When all potential
    /// children exist the parent's own sample stands for nothing, so it is first set to the
    /// most common child value. Returns the number of nodes removed.
    pub fn prune(&mut self, eps: &dyn Fn(u8) -> f32) -> usize {
        let before = self.live;
        self.prune_node(0, eps, false, &mut Collapsed::default());
        before - self.live
    }

    /// [`Octex::prune`] restricted to the nodes changed since the last
    /// [`Octex::update_filtered`] (the dirty ones) and their ancestors: after each stroke
    /// (paint prunes, then refreshes), the rest of the tree is already pruned, so this costs
    /// as much as the stroke's own nodes, not the whole tree. Call it before `update_filtered`.
    pub fn prune_dirty(&mut self, eps: &dyn Fn(u8) -> f32) -> usize {
        self.prune_dirty_collapsed(eps, &mut Collapsed::default())
    }

    /// [`Octex::prune_dirty`] after a walk that collapsed subtrees into `collapsed` (see
    /// [`Collapsed`]): each collapsed root's blocks are freed when the prune reaches it, where
    /// pruning the subtree would have freed them, so the free lists end as they would.
    pub(crate) fn prune_dirty_collapsed(&mut self, eps: &dyn Fn(u8) -> f32, collapsed: &mut Collapsed) -> usize {
        let before = self.live;
        if self.nodes[0].flags & flag::DIRTY != 0 {
            self.prune_node(0, eps, true, collapsed);
        }
        // (Every collapsed root is dirty, so the prune reaches it; none is left.)
        self.release_all_collapsed(collapsed);
        before - self.live
    }

    /// Frees the blocks of every subtree still waiting in `collapsed` (a walk that failed
    /// part-way: no prune follows it), in the order of their roots' slots.
    pub(crate) fn release_all_collapsed(&mut self, collapsed: &mut Collapsed) {
        let mut roots: Vec<u32> = collapsed.roots.keys().copied().collect();
        roots.sort_unstable();
        for r in roots {
            self.release_collapsed(r, collapsed);
        }
    }

    /// Frees the blocks that wait below collapsed root `n`, in the order the prune of its
    /// subtree would have freed them, and counts its nodes gone.
    fn release_collapsed(&mut self, n: u32, collapsed: &mut Collapsed) {
        self.nodes[n as usize].flags &= !flag::COLLAPSED;
        let Some((start, end, removed)) = collapsed.roots.remove(&n) else { return };
        let free = super::Node {
            first_child: super::NONE,
            parent: super::NONE,
            potential: 0,
            exists: 0,
            depth: 0,
            flags: flag::FREE,
        };
        for &(first, size) in &collapsed.blocks[start as usize..end as usize] {
            // As `free_block` does: only the node records.
            self.nodes.for_run(first as usize..first as usize + usize::from(size), |_, v| *v = free);
            self.free_blocks[usize::from(size)].push(first);
        }
        self.live -= removed as usize;
    }

    fn prune_node(&mut self, n: u32, eps: &dyn Fn(u8) -> f32, dirty_only: bool, collapsed: &mut Collapsed) {
        if self.nodes[n as usize].flags & flag::COLLAPSED != 0 {
            // What pruning its subtree would have freed here.
            self.release_collapsed(n, collapsed);
        }
        let node = self.nodes[n as usize];
        if node.exists == 0 {
            return;
        }
        // (octant, slot) of the children, then of the leaf children (no allocation: this runs
        // for every dirty parent after every stroke).
        let mut kids = [(0usize, 0u32); 8];
        let mut nk = 0;
        for o in (0..8).filter(|o| node.exists & (1 << o) != 0) {
            kids[nk] = (o, node.slot_of(o));
            nk += 1;
        }
        let kids = &kids[..nk];
        for &(_, c) in kids {
            if !dirty_only || self.nodes[c as usize].flags & flag::DIRTY != 0 {
                self.prune_node(c, eps, dirty_only, collapsed);
            }
        }
        let e = eps(node.depth + 1);
        for &(_, c) in kids {
            if self.nodes[c as usize].exists == 0 {
                self.collapse_samples(c, e);
            }
        }
        let mut leaves = [(0usize, 0u32); 8];
        let mut nl = 0;
        for &(o, c) in kids.iter().filter(|&&(_, c)| self.nodes[c as usize].exists == 0) {
            leaves[nl] = (o, c);
            nl += 1;
        }
        let leaves = &leaves[..nl];
        if leaves.is_empty() {
            return;
        }
        if node.exists == node.potential {
            // The parent's sample is free: give it the value shared by most leaf children.
            // Prefer the value the parent already holds (inherited when it was split) on
            // ties, so that near-equal paint does not creep up the tree.
            let own = leaves.iter().filter(|&&(_, b)| self.nodes_match(n, b, e)).count();
            let mut best = (own, n);
            for &(_, a) in leaves {
                if best.0 == leaves.len() {
                    // No leaf can match more than all of them (a region painted evenly: the
                    // first one does), and a later one wins only with more.
                    break;
                }
                let m = leaves.iter().filter(|&&(_, b)| self.nodes_match(a, b, e)).count();
                if m > best.0 {
                    best = (m, a);
                }
            }
            if best.0 < 2 && node.potential.count_ones() > 1 {
                // Moving one child's sample into the parent would save one node but leave
                // a "missing" child in a fully detailed region: keep detail regular.
                return;
            }
            if best.1 != n {
                let ex = self.extras_of(best.1).cloned();
                self.copy_samples_keep_filtered(best.1, n, ex.as_deref());
            }
        }
        // Which leaves go (killing one changes neither `n` nor the other leaves).
        let mut removed = 0u8;
        for &(o, c) in leaves {
            if self.nodes_match(c, n, e) {
                removed |= 1 << o;
            }
        }
        if removed == 0 {
            return;
        }
        // When every child goes, the block is freed right after: its slots are overwritten
        // then, so the leaves are not marked dead one by one first (a full-view stroke
        // removes millions, each write a copy-on-write check on a page of its own).
        let whole_block = removed == self.nodes[n as usize].exists;
        for &(o, c) in leaves {
            if removed & (1 << o) != 0 {
                self.kill(c, !whole_block);
            }
        }
        self.nodes[n as usize].exists &= !removed;
        self.mark_dirty(n);
        if whole_block {
            self.free_block(n);
        }
    }

    /// Makes node `n` the leaf a stroke's walk worked out that its subtree collapses into
    /// (see [`Collapsed`]): its sample's `record` (every channel, in channel order) and
    /// normal code `code`, no children (its blocks wait in the walk's [`Collapsed`], and
    /// the node is flagged for the prune to free them), dirty. Writes only what differs.
    pub(crate) fn collapse_into(&mut self, n: u32, record: &[u8], code: u8) {
        let mut at = 0;
        for ch in &mut self.channels {
            let b = ch.desc.ty.bytes();
            let part = &record[at..at + b];
            if ch.values.get(n as usize) != part {
                ch.values.get_mut(n as usize).copy_from_slice(part);
            }
            at += b;
        }
        if self.normals[n as usize] != code {
            self.normals[n as usize] = code;
        }
        let node = &mut self.nodes[n as usize];
        node.first_child = super::NONE;
        node.potential = 0;
        node.exists = 0;
        node.flags = (node.flags & !flag::SPLIT) | flag::COLLAPSED;
        self.mark_dirty(n);
    }

    fn copy_samples_keep_filtered(&mut self, from: u32, to: u32, extras: Option<&[Extra]>) {
        for ch in &mut self.channels {
            ch.values.copy_slot(from as usize, to as usize);
        }
        self.normals[to as usize] = self.normals[from as usize];
        match extras {
            Some(e) if !e.is_empty() => {
                self.extras.insert(to, e.iter().map(|x| Extra::new(x.normal, x.data.clone())).collect());
                self.nodes[to as usize].flags |= flag::EXTRAS;
            }
            _ => {
                if self.nodes[to as usize].flags & flag::EXTRAS != 0 {
                    self.extras.remove(&to);
                    self.nodes[to as usize].flags &= !flag::EXTRAS;
                }
            }
        }
    }

    /// Marks a leaf slot dead (its block stays with the parent). With `mark_slot` false the
    /// slot itself is left as it is, for a caller that frees the whole block holding it
    /// next ([`Octex::free_block`] rewrites every slot of it).
    fn kill(&mut self, c: u32, mark_slot: bool) {
        if self.nodes[c as usize].first_child != super::NONE {
            self.free_block(c);
        }
        if self.nodes[c as usize].flags & flag::EXTRAS != 0 {
            self.extras.remove(&c);
        }
        if mark_slot {
            let node = &mut self.nodes[c as usize];
            node.flags = (node.flags & flag::MIXED) | flag::FREE;
            node.exists = 0;
            self.normals[c as usize] = normal::UNTAGGED;
        }
        self.live -= 1;
    }
}

/// Subtrees a stroke's walk collapsed into their roots without visiting the prune on each
/// node (see `paint::walk`, `Walk::fold_subtree`): the root already holds what the prune
/// would leave in it, and the blocks below wait here to be freed, in the order the prune
/// would free them, when the prune after the walk reaches the root
/// ([`Octex::prune_dirty_collapsed`]). The tree's live count keeps them until then, so the
/// walk's node limits and the stroke's report read as they would.
#[derive(Debug, Default)]
pub(crate) struct Collapsed {
    /// Blocks (first slot, size) in the order they are freed; each root owns a range.
    pub blocks: Vec<(u32, u8)>,
    /// Collapsed root -> (its range of `blocks`, nodes its subtree loses).
    pub roots: rustc_hash::FxHashMap<u32, (u32, u32, u32)>,
}

/// Whether two values of a channel of type `ty` count as equal for a prune epsilon `eps`,
/// in the channel's own unit: on 8-bit channels values within `eps` of each other (on the
/// 0..1 scale, so `1/255` merges neighbouring steps and anything smaller merges nothing);
/// on half and float channels values within `eps` times the larger magnitude (a relative
/// step: 0.001 merges values a thousandth apart, and nothing merges with 0 but 0).
pub fn within_epsilon(ty: ChannelType, a: f32, b: f32, eps: f32) -> bool {
    match ty {
        // A step decodes as k/255 in f32: allow for its rounding.
        ChannelType::Rgb8 | ChannelType::Rgba8 => (a - b).abs() <= eps + 1e-6,
        ChannelType::Rgb16f | ChannelType::Rgba16f | ChannelType::F32 => (a - b).abs() <= eps * a.abs().max(b.abs()),
    }
}
