//! The undo/redo journal: whole-tree snapshots under a memory budget.
//!
//! Each entry is the complete octex as it was before a stroke (or after it, on the redo
//! side), so undo and redo restore the tree **exactly** (`==`, every slot, free list and
//! normal-tagged sample), whatever the paint, prune and filter steps did inside.
//!
//! # Trade-off
//!
//! Snapshots of the subtrees a stroke touched would take memory in proportion to the stroke,
//! not the tree, but restoring them exactly means capturing every slot the walk, the prune
//! (which moves samples into parents and frees child blocks) and the filter refresh write,
//! including the block allocator's state; a miss is a silent corruption. Whole-tree clones are
//! exact by construction, and an [`Octex`] clones at memory speed (its nodes and samples are
//! flat arrays: about 25 bytes a node with one colour channel, so 2.5 MB and well under a
//! millisecond for 100 000 nodes, about 25 MB and a few milliseconds for a million). The cost
//! is memory: the journal keeps entries while their total stays under `budget_bytes` (the
//! oldest undo steps go first; the newest is always kept), and the clone of the current state
//! can be taken in idle time ([`Session::prepare`](super::Session::prepare)) so that it is not
//! on a stroke's critical path.

use std::collections::VecDeque;

use crate::geom::Aabb;
use crate::tree::Octex;

/// Default memory budget of a journal: 512 MiB of snapshots.
pub const DEFAULT_UNDO_BUDGET_BYTES: usize = 512 << 20;

/// One journal entry: a complete tree and the region the step changed.
#[derive(Debug, Clone)]
struct Entry {
    tree: Octex,
    bytes: usize,
    dirty: Aabb,
}

/// Undo and redo stacks of whole-tree snapshots.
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

/// Approximate heap bytes of a tree (what a snapshot costs).
pub fn tree_bytes(t: &Octex) -> usize {
    t.memory().total() + std::mem::size_of::<Octex>()
}

impl Journal {
    /// An empty journal keeping at most about `budget_bytes` of snapshots (at least one undo
    /// step is always kept).
    pub fn new(budget_bytes: usize) -> Journal {
        Journal { undo: VecDeque::new(), redo: Vec::new(), budget_bytes, bytes: 0 }
    }

    /// Records `before`, the state just before a change that touched `dirty`; clears redo.
    pub fn record(&mut self, before: Octex, dirty: Aabb) {
        for e in self.redo.drain(..) {
            self.bytes -= e.bytes;
        }
        let bytes = tree_bytes(&before);
        self.bytes += bytes;
        self.undo.push_back(Entry { tree: before, bytes, dirty });
        while self.bytes > self.budget_bytes && self.undo.len() > 1 {
            if let Some(e) = self.undo.pop_front() {
                self.bytes -= e.bytes;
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
        e.bytes = tree_bytes(&e.tree);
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
        e.bytes = tree_bytes(&e.tree);
        self.bytes += e.bytes;
        let dirty = e.dirty;
        self.undo.push_back(e);
        Some(dirty)
    }

    /// Steps that can be undone.
    pub fn undo_len(&self) -> usize {
        self.undo.len()
    }

    /// Steps that can be redone.
    pub fn redo_len(&self) -> usize {
        self.redo.len()
    }

    /// Bytes held by the snapshots.
    pub fn bytes(&self) -> usize {
        self.bytes
    }

    /// Forgets every step.
    pub fn clear(&mut self) {
        self.undo.clear();
        self.redo.clear();
        self.bytes = 0;
    }
}
