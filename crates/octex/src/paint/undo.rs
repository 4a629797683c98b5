//! The undo/redo journal: copy-on-write snapshots under a budget in bytes of journal.
//!
//! Each entry is the octex as it was before a stroke (or after it, on the redo side), so undo
//! and redo restore the tree **exactly** (`==`, every slot, free list and normal-tagged
//! sample), whatever the paint, prune and filter steps did inside: they swap whole trees.
//!
//! # Cost
//!
//! An [`Octex`] keeps its per-slot arrays in reference-counted pages of 1,024 slots, in
//! chunks of 64 pages (see ARCHITECTURE.md), so the snapshot an entry holds is a clone that
//! shares every page with the tree until the stroke writes it: taking it costs one pointer
//! per chunk (about 300 per array for 5 M nodes), and the stroke then copies the pages it
//! writes, once each
//! (copy-on-write of the touched node blocks). An entry's size is what it holds that its
//! neighbour state does not share ([`Octex::unshared_bytes`]): the pages its stroke wrote
//! plus its page tables, in proportion to the stroke, not to the tree. The journal keeps
//! entries while their total stays under `budget_bytes` (the oldest undo steps go first; the
//! newest is always kept). Steps that go are freed on a thread of their own, not by the
//! stroke that dropped them.

use std::collections::VecDeque;

use crate::geom::Aabb;
use crate::tree::Octex;

/// Default budget of a journal: 512 MiB of journal (pages the undo steps do not share with
/// the tree).
pub const DEFAULT_UNDO_BUDGET_BYTES: usize = 512 << 20;

/// One journal entry: a complete tree and the region the step changed.
#[derive(Debug, Clone)]
struct Entry {
    tree: Octex,
    bytes: usize,
    dirty: Aabb,
}

/// Frees the pages of journal entries that are gone (undone strokes a new stroke replaced,
/// the oldest steps past the budget) on a thread of its own, so that the stroke the user is
/// waiting on does not: a step can hold a whole tree's pages (one over the full view, one
/// before a compaction), milliseconds to free. One thread for the process, fed in order;
/// where it cannot be had, the entries are freed here. (No page of a gone entry is shared
/// with the tree alone: a page the oldest step shares with the tree, every newer step
/// shares too, so freeing it later makes no stroke copy a page it would not have.)
fn drop_later(gone: Vec<Entry>) {
    if !gone.is_empty() {
        drop_on_freer(Box::new(gone));
    }
}

/// Drops `x` on the journal's freeing thread (see [`drop_later`]), or here where that
/// thread cannot be had.
fn drop_on_freer(x: Box<dyn Send>) {
    use std::sync::mpsc::Sender;
    use std::sync::OnceLock;
    static FREER: OnceLock<Option<Sender<Box<dyn Send>>>> = OnceLock::new();
    let freer = FREER.get_or_init(|| {
        let (tx, rx) = std::sync::mpsc::channel::<Box<dyn Send>>();
        let spawned = std::thread::Builder::new().name("octex-undo-free".into()).spawn(move || {
            for x in rx {
                drop(x);
            }
        });
        spawned.ok().map(|_| tx)
    });
    match freer {
        // A send fails only if the thread is gone: `x` comes back and goes here.
        Some(tx) => {
            if let Err(back) = tx.send(x) {
                drop(back.0);
            }
        }
        None => drop(x),
    }
}

/// Undo and redo stacks of copy-on-write tree snapshots.
#[derive(Debug, Clone)]
pub struct Journal {
    undo: VecDeque<Entry>,
    redo: Vec<Entry>,
    budget_bytes: usize,
    bytes: usize,
}

impl Default for Journal {
    fn default() -> Self {
        Journal::new(DEFAULT_UNDO_BUDGET_BYTES)
    }
}

/// Approximate heap bytes of a whole tree (what a snapshot that shares nothing costs).
pub fn tree_bytes(t: &Octex) -> usize {
    t.memory().total() + std::mem::size_of::<Octex>()
}

impl Journal {
    /// An empty journal keeping at most about `budget_bytes` of journal (at least one undo
    /// step is always kept).
    pub fn new(budget_bytes: usize) -> Journal {
        Journal { undo: VecDeque::new(), redo: Vec::new(), budget_bytes, bytes: 0 }
    }

    /// Records `before`, the state just before a change that touched `dirty` and gave
    /// `current`; clears redo.
    pub fn record(&mut self, before: Octex, current: &Octex, dirty: Aabb) {
        for e in &self.redo {
            self.bytes -= e.bytes;
        }
        let mut gone = std::mem::take(&mut self.redo);
        let bytes = before.unshared_bytes(current);
        self.bytes += bytes;
        self.undo.push_back(Entry { tree: before, bytes, dirty });
        self.evict(&mut gone);
        drop_later(gone);
    }

    /// Takes the oldest undo steps into `gone` while the journal is over budget (the
    /// newest undo step stays).
    fn evict(&mut self, gone: &mut Vec<Entry>) {
        while self.bytes > self.budget_bytes && self.undo.len() > 1 {
            if let Some(e) = self.undo.pop_front() {
                self.bytes -= e.bytes;
                gone.push(e);
            }
        }
    }

    /// Steps back: `current` becomes the state before the last recorded change, and the
    /// replaced state goes to the redo stack. Returns the region that changed, or `None`
    /// when there is nothing to undo.
    pub fn undo(&mut self, current: &mut Octex) -> Option<Aabb> {
        let mut e = self.undo.pop_back()?;
        std::mem::swap(current, &mut e.tree);
        self.bytes -= e.bytes;
        e.bytes = e.tree.unshared_bytes(current);
        self.bytes += e.bytes;
        let dirty = e.dirty;
        self.redo.push(e);
        Some(dirty)
    }

    /// Steps forward again after [`Journal::undo`]. Returns the region that changed, or `None`
    /// when there is nothing to redo.
    pub fn redo(&mut self, current: &mut Octex) -> Option<Aabb> {
        let mut e = self.redo.pop()?;
        std::mem::swap(current, &mut e.tree);
        self.bytes -= e.bytes;
        e.bytes = e.tree.unshared_bytes(current);
        self.bytes += e.bytes;
        let dirty = e.dirty;
        self.undo.push_back(e);
        Some(dirty)
    }

    /// After `current` was renumbered ([`Octex::compact`]): the steps beside it share none
    /// of its pages now, so their bytes are counted again (about a whole tree for the
    /// newest undo step), and their regions become everywhere (undoing or redoing them
    /// renumbers every slot, so viewers that mirror slots re-read the tree). The oldest
    /// steps go while the journal is over budget, the newest undo step is kept.
    pub fn rebase(&mut self, current: &Octex, everywhere: Aabb) {
        for e in self.undo.back_mut().into_iter().chain(self.redo.last_mut()) {
            self.bytes -= e.bytes;
            e.bytes = e.tree.unshared_bytes(current);
            self.bytes += e.bytes;
            e.dirty = everywhere;
        }
        let mut gone = Vec::new();
        self.evict(&mut gone);
        drop_later(gone);
    }

    /// Steps that can be undone.
    pub fn undo_len(&self) -> usize {
        self.undo.len()
    }

    /// Steps that can be redone.
    pub fn redo_len(&self) -> usize {
        self.redo.len()
    }

    /// Bytes of journal: what the steps hold that the tree next to each does not share.
    pub fn bytes(&self) -> usize {
        self.bytes
    }

    /// Forgets every step (freed as the steps that go are, off the caller's thread).
    pub fn clear(&mut self) {
        let mut gone: Vec<Entry> = self.undo.drain(..).collect();
        gone.append(&mut self.redo);
        self.bytes = 0;
        drop_later(gone);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::mpsc;

    /// Says on which thread it was dropped.
    struct Tell(mpsc::Sender<Option<String>>);

    impl Drop for Tell {
        fn drop(&mut self) {
            let _ = self.0.send(std::thread::current().name().map(str::to_owned));
        }
    }

    #[test]
    fn gone_entries_are_freed_on_the_freeing_thread() {
        let (tx, rx) = mpsc::channel();
        for _ in 0..3 {
            drop_on_freer(Box::new(Tell(tx.clone())));
        }
        for _ in 0..3 {
            let on = rx.recv_timeout(std::time::Duration::from_secs(10)).expect("dropped within 10 s");
            assert_eq!(on.as_deref(), Some("octex-undo-free"));
        }
    }

    #[test]
    fn the_oldest_steps_go_past_the_budget_and_the_newest_stays() {
        let m = crate::mesh::builtin("sphere").unwrap();
        let s = crate::Surface::new(&m);
        let mut t = Octex::new(&s, vec![crate::ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
        let mut j = Journal::new(1);
        let mut node = Octex::ROOT;
        for _ in 0..4 {
            let before = t.clone();
            let cell = t.cell_of(node);
            t.touch_children(node, &cell, &s).unwrap();
            node = t.children(node).next().expect("the sphere crosses every level's first child").1;
            j.record(before, &t, Aabb::EMPTY);
            // Over a budget of one byte only the newest step is kept.
            assert_eq!(j.undo_len(), 1);
            assert!(j.bytes() <= tree_bytes(&t));
        }
        assert!(j.undo(&mut t).is_some());
        assert!(j.undo(&mut t).is_none());
    }
}
