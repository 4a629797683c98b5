//! Layout compaction: the slots renumbered in breadth-first order, the loader's layout.
//!
//! A tree grown by painting allocates its child blocks as the strokes come (appended to the
//! arrays, or taken from the free list), so one stroke's nodes lie spread over many pages:
//! each is copied on write for undo and missed in cache. The same tree read from its file
//! has breadth-first slots (parents before children, siblings' blocks side by side, each
//! level in the octant order of the paths, a Morton order), and painting it is several times
//! faster (README, "Painting at scale"). [`Octex::compact`] gives a painted tree that layout
//! without a save and a load: it moves every slot that a live node's block holds, bytes
//! unchanged, and drops the free blocks. [`Session`](crate::paint::Session) compacts its
//! tree when [`CompactPolicy`] says the layout has scattered enough.

use super::{flag, prefetch, Extra, Node, Octex, Paged, PagedBytes, PagedMap, NONE};

/// How many slots ahead [`Octex::compact`]'s gathers ask for what they read.
const AHEAD: usize = 8;

/// Slots handed out since the tree's layout was last compact (appended to the arrays or
/// taken from the free list: a reused block lies wherever its former node was, as far from
/// its new neighbours as an appended one): a count the tree keeps for [`CompactPolicy`],
/// not part of its value (two trees compare equal whatever their counts).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Scatter(u64);

impl Scatter {
    /// Counts `n` more slots appended.
    #[inline]
    pub(crate) fn add(&mut self, n: usize) {
        self.0 = self.0.saturating_add(n as u64);
    }
}

impl PartialEq for Scatter {
    fn eq(&self, _: &Scatter) -> bool {
        true
    }
}

/// When a painting [`Session`](crate::paint::Session) compacts its tree's layout
/// ([`Octex::compact`]): once the slots out of place ([`Octex::scattered_slots`]: handed
/// out since the last compaction, or free) reach `ratio` times the live nodes and at least
/// `min_slots`. A compaction costs about as much as copying the tree (a few hundred ns a
/// slot: its reads are a gather from scattered slots), so while a tree grows, a ratio of
/// `r` costs about `1 / r` such copies per slot the strokes append (by default, 4% of the
/// painting time over the scale benchmark's growth to 5 M nodes: README, "Painting at
/// scale").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompactPolicy {
    /// Slots out of place, as a fraction of the live nodes, that make a compaction due.
    pub ratio: f32,
    /// Fewest slots out of place that make a compaction due (a small tree stays in cache
    /// whatever its layout).
    pub min_slots: u64,
}

impl Default for CompactPolicy {
    fn default() -> Self {
        CompactPolicy { ratio: 1.0, min_slots: 1 << 18 }
    }
}

impl CompactPolicy {
    /// True when `tree`'s layout has scattered enough to compact it.
    pub fn due(&self, tree: &Octex) -> bool {
        self.due_at(tree.scattered_slots(), tree.node_count())
    }

    /// True when `scattered` slots out of place make a compaction due on a tree of `live`
    /// nodes.
    pub fn due_at(&self, scattered: u64, live: usize) -> bool {
        scattered >= self.min_slots && scattered as f64 >= f64::from(self.ratio) * live as f64
    }
}

impl Octex {
    /// Slots out of place: those of the child blocks handed out since the layout was last
    /// compact (appended to the arrays or reused from the free list, counted each time),
    /// plus the free list's: 0 for a loaded tree or one just [compacted](Octex::compact),
    /// every slot but the root (and the free ones again) for a tree grown from
    /// [`Octex::new`]. A measure of how scattered the layout is, in constant time. Reused
    /// blocks count because a tree that has stopped growing still scatters: its strokes
    /// prune and split again, and each block they take from the free list lies where some
    /// other node's was (README, the soak benchmark).
    pub fn scattered_slots(&self) -> u64 {
        let free: usize = self.free_blocks.iter().enumerate().map(|(size, f)| size * f.len()).sum();
        self.scatter.0 + free as u64
    }

    /// Renumbers the slots in breadth-first order, the layout a file's loader gives: the
    /// root first, then each live node's block of children in the order the walk reaches
    /// the node (octant order within a block). Every lookup, sample, filtered sample, side
    /// record, area and flag stays as it was (each slot of a live block moves whole, free
    /// ones included); the free blocks go, and [`Octex::scattered_slots`] is 0 after. A
    /// loaded tree is compact already: compacting it changes nothing (`==`). Node ids taken
    /// before are not valid after.
    ///
    /// Costs about a copy of the tree (a few seconds per 10 M nodes on a laptop core), and
    /// makes a painted tree's strokes touch fewer pages: see [`CompactPolicy`].
    pub fn compact(&mut self) {
        let order = self.breadth_first_slots();
        let mut new_of = vec![NONE; self.nodes.len()];
        for (new, &old) in order.iter().enumerate() {
            new_of[old as usize] = new as u32;
        }
        let renumber = |s: u32| if s == NONE { NONE } else { new_of.get(s as usize).copied().unwrap_or(NONE) };
        let remap = |m: &PagedMap<Vec<Extra>>| {
            let mut out = PagedMap::new();
            let mut entries: Vec<(u32, &Vec<Extra>)> =
                m.iter().filter_map(|(&k, v)| Some((renumber(k), v)).filter(|e| e.0 != NONE)).collect();
            // In slot order: each page's map is filled while it is the one being written.
            entries.sort_unstable_by_key(|e| e.0);
            for (k, v) in entries {
                out.insert(k, v.clone());
            }
            out
        };
        let len = order.len();
        let this = &*self;
        // One array at a time, each built a page per task on all cores: the reads are a
        // gather from scattered slots (cache misses, each asked for AHEAD slots before it
        // is read, so that they overlap), the writes in order.
        let ahead = |i: usize| order.get(i + AHEAD).map(|&s| s as usize);
        let nodes = Paged::from_fn(len, |i| {
            if let Some(a) = ahead(i) {
                prefetch(&this.nodes[a]);
            }
            let n = this.nodes[order[i] as usize];
            Node { first_child: renumber(n.first_child), parent: renumber(n.parent), ..n }
        });
        let normals = gathered(&this.normals, &order);
        let areas = gathered(&this.areas, &order);
        let dirs = gathered(&this.dirs, &order);
        let facings = gathered(&this.facings, &order);
        let (extras, dir_filtered) = rayon::join(|| remap(&this.extras), || remap(&this.dir_filtered));
        let samples: Vec<PagedBytes> = this
            .channels
            .iter()
            .flat_map(|c| [&c.values, &c.filtered])
            .map(|a| {
                PagedBytes::from_fn(a.stride(), len, |i, rec| {
                    if let Some(s) = ahead(i) {
                        prefetch(a.get(s));
                    }
                    rec.copy_from_slice(a.get(order[i] as usize))
                })
            })
            .collect();
        self.nodes = nodes;
        self.normals = normals;
        self.areas = areas;
        self.dirs = dirs;
        self.facings = facings;
        self.extras = extras;
        self.dir_filtered = dir_filtered;
        for (c, pair) in self.channels.iter_mut().zip(samples.chunks_exact(2)) {
            c.values = pair[0].clone();
            c.filtered = pair[1].clone();
        }
        self.free_blocks = Default::default();
        self.scatter = Scatter::default();
    }

    /// The slots of live nodes' blocks (and the root) in breadth-first order: slot `i` of
    /// the compact layout is slot `order[i]` now.
    fn breadth_first_slots(&self) -> Vec<u32> {
        let mut order: Vec<u32> = Vec::with_capacity(self.nodes.len().min(2 * self.live + 8));
        order.push(0);
        let mut i = 0;
        while i < order.len() {
            if let Some(&a) = order.get(i + AHEAD) {
                prefetch(&self.nodes[a as usize]);
            }
            let n = self.nodes[order[i] as usize];
            if n.flags & flag::FREE == 0 && n.first_child != NONE {
                order.extend(n.first_child..n.first_child + n.potential.count_ones());
            }
            i += 1;
        }
        order
    }
}

/// `a`'s elements at the slots `order` lists, in that order (element `i` is
/// `a[order[i]]`), each asked for [`AHEAD`] elements before it is read.
fn gathered<T: Copy + Default + PartialEq + Send + Sync>(a: &Paged<T>, order: &[u32]) -> Paged<T> {
    Paged::from_fn(order.len(), |i| {
        if let Some(&s) = order.get(i + AHEAD) {
            prefetch(&a[s as usize]);
        }
        a[order[i] as usize]
    })
}

#[cfg(test)]
mod tests;
