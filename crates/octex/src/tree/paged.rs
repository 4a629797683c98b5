//! Copy-on-write paged arrays: the editable tree's storage.
//!
//! Every per-slot array of an [`Octex`](super::Octex) (node records, normal codes, areas, each
//! channel's samples and filtered samples, the normal-tagged samples) is cut into pages of
//! [`PAGE`] slots held by reference count, and the pages into chunks of [`CHUNK`] pages, also
//! held by reference count. Cloning a tree copies one pointer per chunk; the first write to a
//! page that another clone still holds copies that page (and its chunk's table of page
//! pointers) alone. An undo step is such a clone, so it costs the pages its stroke wrote
//! (copy-on-write of touched node blocks), not the tree, and undo and redo are exact by
//! construction: they swap whole trees, whatever paint, prune and filter refresh wrote inside.

use rustc_hash::FxHashMap as HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// log2 of the slots in a page. Trades the cost of the first write to a shared page (the
/// page copied: 2^10 slots are about 48 KB over all arrays with one RGB8 channel) against
/// the cost of many small copies (an allocation, a free and a reference count each, and
/// the chunk tables they dirty) and the length of the page tables (about 0.4 bytes per slot
/// over all arrays at 2^10). A tree grown by painting scatters a stroke's nodes over many
/// pages (blocks are allocated as the strokes come), so a small stroke writes a few slots
/// in each of many pages: a dab 64 px across on a grown 5 M-node tree copied about 40 MB of
/// pages at 2^11 slots a page, about 11 MB at 2^8. But at 2^8 the copies' own overhead made
/// a small dab on the paint benchmark's bunny 1.29x its time at 2^11 (1.13-1.16x at 2^10,
/// min of interleaved runs), so 2^10 it is; the scale benchmark's figures in the README
/// were measured at 2^8.
pub(crate) const PAGE_BITS: u32 = 10;
/// Slots in a page.
pub(crate) const PAGE: usize = 1 << PAGE_BITS;

/// Asks the CPU to bring the cache line holding `r` into L1; a hint only (no-op off
/// x86_64).
#[inline(always)]
pub(crate) fn prefetch<T: ?Sized>(r: &T) {
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    // SAFETY: a prefetch never faults and reads nothing the program sees; the address comes
    // from a live reference. The intrinsic is `unsafe` only because it is a target-feature
    // function (SSE, part of every x86_64).
    unsafe {
        core::arch::x86_64::_mm_prefetch::<{ core::arch::x86_64::_MM_HINT_T0 }>((r as *const T).cast::<i8>());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = r;
}

const MASK: usize = PAGE - 1;
/// log2 of the pages in a chunk. A clone touches one reference count per chunk (a 5 M-node
/// tree has about 300 chunks per array), where one per page (about 20,000) cost a cache miss
/// each; the first write into a shared chunk copies its 64 page pointers, touching the
/// reference count of each (with 256 pages a chunk, a small stroke, which writes into many
/// chunks of a grown tree, paid more for those pointers than for its pages).
const CHUNK_BITS: u32 = 6;
/// Pages in a chunk.
pub(crate) const CHUNK: usize = 1 << CHUNK_BITS;
const CHUNK_MASK: usize = CHUNK - 1;

#[inline(always)]
fn split(i: usize) -> (usize, usize) {
    (i >> PAGE_BITS, i & MASK)
}

/// `page` made unique (copied if another tree shares it).
///
/// One atomic compare-exchange when the page is already unique (every write to a slot pays
/// it): `Arc::make_mut`, where testing with `Arc::get_mut` and then taking it paid two.
#[inline(always)]
fn unique<T: Clone>(page: &mut Arc<[T]>) -> &mut [T] {
    Arc::make_mut(page)
}

/// A table of pages `P` in shared chunks.
#[derive(Clone)]
struct Table<P> {
    chunks: Vec<Arc<Vec<P>>>,
    pages: usize,
}

impl<P: Clone> Table<P> {
    fn new() -> Table<P> {
        Table { chunks: Vec::new(), pages: 0 }
    }

    #[inline(always)]
    fn get(&self, p: usize) -> &P {
        &self.chunks[p >> CHUNK_BITS][p & CHUNK_MASK]
    }

    /// Page `p`, its chunk made unique.
    #[inline(always)]
    fn get_mut(&mut self, p: usize) -> &mut P {
        &mut Arc::make_mut(&mut self.chunks[p >> CHUNK_BITS])[p & CHUNK_MASK]
    }

    fn push(&mut self, page: P) {
        if self.pages & CHUNK_MASK == 0 {
            self.chunks.push(Arc::new(Vec::with_capacity(CHUNK)));
        }
        Arc::make_mut(self.chunks.last_mut().expect("a chunk was just pushed")).push(page);
        self.pages += 1;
    }

    fn iter(&self) -> impl Iterator<Item = &P> + '_ {
        self.chunks.iter().flat_map(|c| c.iter())
    }

    /// The pages `want` (ascending, without repeats, each below the page count), in that
    /// order, their chunks made unique (no other chunk is touched).
    fn pages_mut(&mut self, want: &[usize]) -> Vec<&mut P> {
        debug_assert!(want.windows(2).all(|w| w[0] < w[1]) && want.last().is_none_or(|&p| p < self.pages));
        let mut out = Vec::with_capacity(want.len());
        let mut k = 0;
        for (c, chunk) in self.chunks.iter_mut().enumerate() {
            if k == want.len() {
                break;
            }
            if want[k] >> CHUNK_BITS != c {
                continue;
            }
            for (i, page) in Arc::make_mut(chunk).iter_mut().enumerate() {
                if want.get(k) == Some(&((c << CHUNK_BITS) + i)) {
                    out.push(page);
                    k += 1;
                }
            }
        }
        out
    }

    fn iter_mut(&mut self) -> impl Iterator<Item = &mut P> + '_ {
        self.chunks.iter_mut().flat_map(|c| Arc::make_mut(c).iter_mut())
    }

    /// Bytes of the chunk tables.
    fn table_bytes(&self) -> usize {
        self.chunks.len() * (std::mem::size_of::<Arc<Vec<P>>>() + 16 + CHUNK * std::mem::size_of::<P>())
    }

    /// The pages of `self` (index, page) in chunks that `other` does not share, and the bytes
    /// of the chunk tables of those chunks and of `self`'s list of chunks.
    fn unshared<'a>(&'a self, other: &'a Table<P>) -> (impl Iterator<Item = (usize, &'a P)> + 'a, usize) {
        let mut table = self.chunks.len() * std::mem::size_of::<Arc<Vec<P>>>();
        let differing: Vec<usize> = (0..self.chunks.len())
            .filter(|&c| other.chunks.get(c).is_none_or(|o| !Arc::ptr_eq(o, &self.chunks[c])))
            .collect();
        table += differing.len() * (16 + CHUNK * std::mem::size_of::<P>());
        let it = differing
            .into_iter()
            .flat_map(move |c| self.chunks[c].iter().enumerate().map(move |(k, p)| ((c << CHUNK_BITS) + k, p)));
        (it, table)
    }

    /// True when the chunk holding page `p` is the same in both tables.
    fn same_chunk(&self, other: &Table<P>, p: usize) -> bool {
        let c = p >> CHUNK_BITS;
        matches!((self.chunks.get(c), other.chunks.get(c)), (Some(a), Some(b)) if Arc::ptr_eq(a, b))
    }
}

/// A paged array of `T`, one element per slot. Pages are always full size; the elements past
/// `len` in the last page hold `T::default()` and are never seen.
#[derive(Clone)]
pub(crate) struct Paged<T> {
    pages: Table<Arc<[T]>>,
    len: usize,
}

impl<T: Copy + Default + PartialEq> Paged<T> {
    /// An empty array.
    pub fn new() -> Paged<T> {
        Paged { pages: Table::new(), len: 0 }
    }

    /// Elements.
    #[inline]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Appends `v`.
    pub fn push(&mut self, v: T) {
        let (p, o) = split(self.len);
        if p == self.pages.pages {
            self.pages.push(Arc::from(vec![T::default(); PAGE]));
        }
        unique(self.pages.get_mut(p))[o] = v;
        self.len += 1;
    }

    /// An array holding `v` (loaders: a copy per page, no work per element).
    #[cfg(test)]
    pub fn from_slice(v: &[T]) -> Paged<T> {
        let mut out = Paged::new();
        for part in v.chunks(PAGE) {
            let mut page = vec![T::default(); PAGE];
            page[..part.len()].copy_from_slice(part);
            out.pages.push(Arc::from(page));
        }
        out.len = v.len();
        out
    }

    /// An array of `len` elements, element `i` being `f(i)`, built a page at a time (no
    /// copy-on-write check per element), the pages on all cores.
    pub fn from_fn(len: usize, f: impl Fn(usize) -> T + Sync) -> Paged<T>
    where
        T: Send + Sync,
    {
        use rayon::prelude::*;
        let pages: Vec<Arc<[T]>> = (0..len.div_ceil(PAGE))
            .into_par_iter()
            .map(|p| {
                let start = p * PAGE;
                let mut page = vec![T::default(); PAGE];
                for (k, v) in page[..(len - start).min(PAGE)].iter_mut().enumerate() {
                    *v = f(start + k);
                }
                Arc::from(page)
            })
            .collect();
        Paged::from_pages(pages, len)
    }

    /// An array of `len` elements held by `pages` (loaders build pages in parallel): each
    /// [`PAGE`] elements long, those past `len` `T::default()`.
    pub fn from_pages(pages: Vec<Arc<[T]>>, len: usize) -> Paged<T> {
        debug_assert!(pages.len() == len.div_ceil(PAGE) && pages.iter().all(|p| p.len() == PAGE));
        let mut out = Paged::new();
        for page in pages {
            out.pages.push(page);
        }
        out.len = len;
        out
    }

    /// The elements of `range` as one slice when they lie in one page (a node's block of
    /// children mostly does: one page lookup for the block, not one per child), else `None`.
    #[inline(always)]
    pub fn run(&self, range: std::ops::Range<usize>) -> Option<&[T]> {
        let (p, o) = split(range.start);
        let n = range.end.checked_sub(range.start)?;
        if n == 0 {
            return Some(&[]);
        }
        (range.end <= self.len && o + n <= PAGE).then(|| &self.pages.get(p)[o..o + n])
    }

    /// The elements in order.
    pub fn iter(&self) -> impl Iterator<Item = &T> + '_ {
        self.pages.iter().flat_map(|p| p.iter()).take(self.len)
    }

    /// Calls `f(i, &mut slot)` for the slots `i` of `range` in order, making each page of
    /// the run unique once (a node's block of children is written this way: one check per
    /// page, not per slot and field).
    pub fn for_run(&mut self, range: std::ops::Range<usize>, mut f: impl FnMut(usize, &mut T)) {
        // (An empty run may start anywhere: an empty block's first slot is `NONE`.)
        if range.is_empty() {
            return;
        }
        assert!(range.end <= self.len, "slots {range:?} out of {}", self.len);
        let mut i = range.start;
        while i < range.end {
            let (p, o) = split(i);
            let n = (PAGE - o).min(range.end - i);
            for (k, v) in unique(self.pages.get_mut(p))[o..o + n].iter_mut().enumerate() {
                f(i + k, v);
            }
            i += n;
        }
    }

    /// Calls `f(k, page)` for each page `want[k]` (page numbers, ascending, without repeats),
    /// on all cores, each page made unique first (copied only if a clone shares it); the
    /// slots of page `p` are `p * PAGE..`. Pages not in `want` are not touched.
    pub fn par_write_pages(&mut self, want: &[usize], f: impl Fn(usize, &mut [T]) + Sync)
    where
        T: Send + Sync,
    {
        use rayon::prelude::*;
        self.pages.pages_mut(want).into_par_iter().enumerate().for_each(|(k, page)| f(k, unique(page)));
    }

    /// The elements in order, mutably (every page is made unique).
    pub fn iter_mut(&mut self) -> impl Iterator<Item = &mut T> + '_ {
        let len = self.len;
        self.pages.iter_mut().flat_map(|p| unique(p).iter_mut()).take(len)
    }

    /// Heap bytes of the pages and the page tables.
    pub fn bytes(&self) -> usize {
        self.pages.pages * PAGE * std::mem::size_of::<T>() + self.pages.table_bytes()
    }

    /// Heap bytes of the pages of `self` that `other` does not share, plus the tables that
    /// hold them: what keeping `self` costs beside `other`.
    pub fn unshared_bytes(&self, other: &Paged<T>) -> usize {
        let page = PAGE * std::mem::size_of::<T>();
        let (it, table) = self.pages.unshared(&other.pages);
        let pages = it.filter(|&(i, a)| i >= other.pages.pages || !Arc::ptr_eq(a, other.pages.get(i))).count();
        pages * page + table
    }
}

impl<T: Copy + Default + PartialEq> Default for Paged<T> {
    fn default() -> Self {
        Paged::new()
    }
}

impl<T: Clone> std::ops::Index<usize> for Paged<T> {
    type Output = T;
    #[inline(always)]
    fn index(&self, i: usize) -> &T {
        assert!(i < self.len, "slot {i} out of {}", self.len);
        let (p, o) = split(i);
        &self.pages.get(p)[o]
    }
}

impl<T: Clone> std::ops::IndexMut<usize> for Paged<T> {
    #[inline(always)]
    fn index_mut(&mut self, i: usize) -> &mut T {
        assert!(i < self.len, "slot {i} out of {}", self.len);
        let (p, o) = split(i);
        &mut unique(self.pages.get_mut(p))[o]
    }
}

impl<T: Clone + PartialEq> PartialEq for Paged<T> {
    fn eq(&self, other: &Self) -> bool {
        self.len == other.len
            && (0..self.pages.pages).all(|p| {
                self.pages.same_chunk(&other.pages, p) || {
                    let (a, b) = (self.pages.get(p), other.pages.get(p));
                    Arc::ptr_eq(a, b) || a[..] == b[..]
                }
            })
    }
}

impl<T> std::fmt::Debug for Paged<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Paged({} slots in {} pages)", self.len, self.pages.pages)
    }
}

/// A paged array of fixed-size byte records, `stride` bytes per slot (one channel's samples).
/// Pages are always full size; the records past `len` in the last page are zeros.
#[derive(Clone)]
pub(crate) struct PagedBytes {
    pages: Table<Arc<[u8]>>,
    len: usize,
    stride: usize,
    /// The page of zeros that every whole page [`PagedBytes::resize_zeroed`] added holds
    /// until its first write copies it (created with the first such page): records that
    /// are not written until later (the bake's filtered samples) take no memory until then.
    zero: Option<Arc<[u8]>>,
}

impl PagedBytes {
    /// `n` records, each a copy of `fill` (whose length is the stride).
    pub fn filled(fill: &[u8], n: usize) -> PagedBytes {
        let mut b = PagedBytes { pages: Table::new(), len: 0, stride: fill.len(), zero: None };
        b.resize_with(n, fill);
        b
    }

    /// Records of `stride` bytes holding `bytes` (whose length is a multiple of `stride`;
    /// loaders: a copy per page, no work per record).
    #[cfg(test)]
    pub fn from_bytes(stride: usize, bytes: &[u8]) -> PagedBytes {
        debug_assert_eq!(bytes.len() % stride.max(1), 0);
        let mut b = PagedBytes { pages: Table::new(), len: bytes.len() / stride.max(1), stride, zero: None };
        for part in bytes.chunks(PAGE * stride.max(1)) {
            let mut page = vec![0u8; PAGE * stride];
            page[..part.len()].copy_from_slice(part);
            b.pages.push(Arc::from(page));
        }
        b
    }

    /// `len` records of `stride` bytes, record `i` written by `f(i, record)` (given zeroed),
    /// built a page at a time, the pages on all cores.
    pub fn from_fn(stride: usize, len: usize, f: impl Fn(usize, &mut [u8]) + Sync) -> PagedBytes {
        use rayon::prelude::*;
        let pages: Vec<Arc<[u8]>> = (0..len.div_ceil(PAGE))
            .into_par_iter()
            .map(|p| {
                let start = p * PAGE;
                let mut page = vec![0u8; PAGE * stride];
                let n = (len - start).min(PAGE);
                if stride > 0 {
                    for (k, rec) in page[..n * stride].chunks_exact_mut(stride).enumerate() {
                        f(start + k, rec);
                    }
                }
                Arc::from(page)
            })
            .collect();
        PagedBytes::from_pages(stride, pages, len)
    }

    /// `len` records of `stride` bytes held by `pages` (loaders build pages in parallel): each
    /// [`PAGE`] records long, those past `len` zeros.
    pub fn from_pages(stride: usize, pages: Vec<Arc<[u8]>>, len: usize) -> PagedBytes {
        debug_assert!(pages.len() == len.div_ceil(PAGE) && pages.iter().all(|p| p.len() == PAGE * stride));
        let mut b = PagedBytes { pages: Table::new(), len, stride, zero: None };
        for page in pages {
            b.pages.push(page);
        }
        b
    }

    /// Records.
    #[inline]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Bytes per record.
    #[inline]
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// Grows to `n` records, the new ones copies of `fill`.
    pub fn resize_with(&mut self, n: usize, fill: &[u8]) {
        debug_assert_eq!(fill.len(), self.stride);
        while self.len < n {
            let (p, o) = split(self.len);
            if p == self.pages.pages {
                self.pages.push(Arc::from(vec![0u8; PAGE * self.stride]));
            }
            let s = self.stride;
            unique(self.pages.get_mut(p))[o * s..o * s + s].copy_from_slice(fill);
            self.len += 1;
        }
    }

    /// Grows to `n` records of zeros. Whole new pages are one shared page of zeros (see
    /// `zero`), copied on their first write like any shared page, and records past `len` are
    /// zeros already (every page starts zeroed and nothing shrinks the array), so growing
    /// writes nothing: an array grown a block at a time and not written takes no memory.
    pub fn resize_zeroed(&mut self, n: usize) {
        if n <= self.len {
            return;
        }
        // The rest of the last page.
        self.len = (self.len.div_ceil(PAGE) * PAGE).min(n);
        if self.len < n {
            let stride = self.stride;
            let page = Arc::clone(self.zero.get_or_insert_with(|| Arc::from(vec![0u8; PAGE * stride])));
            while self.len < n {
                self.pages.push(Arc::clone(&page));
                self.len = (self.len + PAGE).min(n);
            }
        }
    }

    /// The record of slot `i`.
    #[inline(always)]
    pub fn get(&self, i: usize) -> &[u8] {
        assert!(i < self.len, "slot {i} out of {}", self.len);
        let (p, o) = split(i);
        &self.pages.get(p)[o * self.stride..(o + 1) * self.stride]
    }

    /// The records of `range`, end to end, when they lie in one page (see [`Paged::run`]),
    /// else `None`.
    #[inline(always)]
    pub fn run(&self, range: std::ops::Range<usize>) -> Option<&[u8]> {
        let (p, o) = split(range.start);
        let n = range.end.checked_sub(range.start)?;
        if n == 0 {
            return Some(&[]);
        }
        let s = self.stride;
        (range.end <= self.len && o + n <= PAGE).then(|| &self.pages.get(p)[o * s..(o + n) * s])
    }

    /// The record of slot `i`, to write.
    #[inline(always)]
    pub fn get_mut(&mut self, i: usize) -> &mut [u8] {
        assert!(i < self.len, "slot {i} out of {}", self.len);
        let (p, o) = split(i);
        let s = self.stride;
        &mut unique(self.pages.get_mut(p))[o * s..(o + 1) * s]
    }

    /// Calls `f(i, record)` for the records of slots `i` in `range` in order, making each
    /// page of the run unique once (see [`Paged::for_run`]).
    pub fn for_run(&mut self, range: std::ops::Range<usize>, mut f: impl FnMut(usize, &mut [u8])) {
        if range.is_empty() {
            return;
        }
        assert!(range.end <= self.len, "slots {range:?} out of {}", self.len);
        let s = self.stride;
        let mut i = range.start;
        while i < range.end {
            let (p, o) = split(i);
            let n = (PAGE - o).min(range.end - i);
            let page = unique(self.pages.get_mut(p));
            for k in 0..n {
                f(i + k, &mut page[(o + k) * s..(o + k + 1) * s]);
            }
            i += n;
        }
    }

    /// Calls `f(k, page)` for each page `want[k]`, on all cores (see
    /// [`Paged::par_write_pages`]): `page` holds the [`PAGE`] records of page `want[k]`, end
    /// to end.
    pub fn par_write_pages(&mut self, want: &[usize], f: impl Fn(usize, &mut [u8]) + Sync) {
        use rayon::prelude::*;
        self.pages.pages_mut(want).into_par_iter().enumerate().for_each(|(k, page)| f(k, unique(page)));
    }

    /// Copies the record of slot `from` to slot `to`.
    pub fn copy_slot(&mut self, from: usize, to: usize) {
        let mut buf = [0u8; 32];
        let s = self.stride;
        if s <= buf.len() {
            buf[..s].copy_from_slice(self.get(from));
            self.get_mut(to).copy_from_slice(&buf[..s]);
        } else {
            let v = self.get(from).to_vec();
            self.get_mut(to).copy_from_slice(&v);
        }
    }

    /// Every record, in slot order, as one flat byte vector (`len * stride` bytes).
    #[cfg(test)]
    pub fn to_vec(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.len * self.stride);
        for (p, page) in self.pages.iter().enumerate() {
            let n = (self.len - p * PAGE).min(PAGE);
            out.extend_from_slice(&page[..n * self.stride]);
        }
        out
    }

    /// Heap bytes of the pages (the shared page of zeros once) and the page tables.
    pub fn bytes(&self) -> usize {
        let zero_pages = self.zero.as_ref().map_or(0, |z| self.pages.iter().filter(|p| Arc::ptr_eq(p, z)).count());
        let held = self.pages.pages - zero_pages + usize::from(zero_pages > 0);
        held * PAGE * self.stride + self.pages.table_bytes()
    }

    /// See [`Paged::unshared_bytes`].
    pub fn unshared_bytes(&self, other: &PagedBytes) -> usize {
        let (it, table) = self.pages.unshared(&other.pages);
        let pages = it.filter(|&(i, a)| i >= other.pages.pages || !Arc::ptr_eq(a, other.pages.get(i))).count();
        pages * PAGE * self.stride + table
    }
}

impl PartialEq for PagedBytes {
    fn eq(&self, other: &Self) -> bool {
        self.len == other.len
            && self.stride == other.stride
            && (0..self.pages.pages).all(|p| {
                self.pages.same_chunk(&other.pages, p) || {
                    let (a, b) = (self.pages.get(p), other.pages.get(p));
                    Arc::ptr_eq(a, b) || a[..] == b[..]
                }
            })
    }
}

impl std::fmt::Debug for PagedBytes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PagedBytes({} slots of {} bytes in {} pages)", self.len, self.stride, self.pages.pages)
    }
}

/// One page of a [`PagedMap`]: its entries and, once [`PagedMap::bytes`] has counted them,
/// their heap bytes (`UNCOUNTED` until then and after every write), so that counting the
/// map after a stroke costs the pages the stroke wrote, not every entry of the tree (the
/// paint engine checks the tree's memory before every stroke).
struct MapPage<V> {
    map: HashMap<u32, V>,
    bytes: AtomicUsize,
}

const UNCOUNTED: usize = usize::MAX;

impl<V: Clone> Clone for MapPage<V> {
    fn clone(&self) -> Self {
        MapPage { map: self.map.clone(), bytes: AtomicUsize::new(self.bytes.load(Ordering::Relaxed)) }
    }
}

impl<V> Default for MapPage<V> {
    fn default() -> Self {
        MapPage { map: HashMap::default(), bytes: AtomicUsize::new(UNCOUNTED) }
    }
}

/// A page slot of a [`PagedMap`]: `None` where no slot of the page has an entry.
type MapSlot<V> = Option<Arc<MapPage<V>>>;

/// A map from slot to a value, paged like the arrays (the normal-tagged samples of the
/// nodes that have any): a page's map is shared between clones until written.
#[derive(Clone)]
pub(crate) struct PagedMap<V> {
    pages: Table<MapSlot<V>>,
    len: usize,
}

impl<V: Clone> PagedMap<V> {
    /// An empty map.
    pub fn new() -> PagedMap<V> {
        PagedMap { pages: Table::new(), len: 0 }
    }

    /// The value of slot `k`.
    #[inline]
    pub fn get(&self, k: &u32) -> Option<&V> {
        let p = split(*k as usize).0;
        if p >= self.pages.pages {
            return None;
        }
        self.pages.get(p).as_ref()?.map.get(k)
    }

    /// The map of the page holding slot `k`, to write: made unique, and its count of bytes
    /// forgotten.
    fn page_mut(&mut self, k: u32) -> &mut HashMap<u32, V> {
        let p = split(k as usize).0;
        while self.pages.pages <= p {
            self.pages.push(None);
        }
        let page = Arc::make_mut(self.pages.get_mut(p).get_or_insert_with(Default::default));
        *page.bytes.get_mut() = UNCOUNTED;
        &mut page.map
    }

    /// The value of slot `k`, to write (its page copied if shared).
    pub fn get_mut(&mut self, k: &u32) -> Option<&mut V> {
        self.get(k)?;
        self.page_mut(*k).get_mut(k)
    }

    /// Sets the value of slot `k`; returns the old one.
    pub fn insert(&mut self, k: u32, v: V) -> Option<V> {
        let old = self.page_mut(k).insert(k, v);
        if old.is_none() {
            self.len += 1;
        }
        old
    }

    /// Removes the value of slot `k`.
    pub fn remove(&mut self, k: &u32) -> Option<V> {
        self.get(k)?;
        let p = split(*k as usize).0;
        let page = self.page_mut(*k);
        let old = page.remove(k);
        if page.is_empty() {
            *self.pages.get_mut(p) = None;
        }
        if old.is_some() {
            self.len -= 1;
        }
        old
    }

    /// The value of slot `k`, inserted as `V::default()` when missing.
    pub fn get_or_default(&mut self, k: u32) -> &mut V
    where
        V: Default,
    {
        if self.get(&k).is_none() {
            self.len += 1;
        }
        self.page_mut(k).entry(k).or_default()
    }

    /// Every `(slot, value)`, in no particular order.
    pub fn iter(&self) -> impl Iterator<Item = (&u32, &V)> + '_ {
        self.pages.iter().flatten().flat_map(|m| m.map.iter())
    }

    /// Every value.
    pub fn values(&self) -> impl Iterator<Item = &V> + '_ {
        self.iter().map(|(_, v)| v)
    }

    /// Every value, to write (every page made unique).
    pub fn values_mut(&mut self) -> impl Iterator<Item = &mut V> + '_ {
        self.pages.iter_mut().flatten().flat_map(|m| {
            let page = Arc::make_mut(m);
            *page.bytes.get_mut() = UNCOUNTED;
            page.map.values_mut()
        })
    }

    fn page_bytes(m: &HashMap<u32, V>, entry_bytes: &impl Fn(&V) -> usize) -> usize {
        48 + m.capacity() * 16 + m.values().map(entry_bytes).sum::<usize>()
    }

    /// Heap bytes of the page tables and, per entry, `entry_bytes(value)`. A page's count
    /// is kept until the page is written, so every call must pass the same `entry_bytes`
    /// (the tree's one: [`Octex::memory`](super::Octex::memory)); the pages written since
    /// the last call are counted again, the others not.
    pub fn bytes(&self, entry_bytes: impl Fn(&V) -> usize) -> usize {
        self.pages.table_bytes()
            + self
                .pages
                .iter()
                .flatten()
                .map(|m| match m.bytes.load(Ordering::Relaxed) {
                    UNCOUNTED => {
                        let b = Self::page_bytes(&m.map, &entry_bytes);
                        m.bytes.store(b, Ordering::Relaxed);
                        b
                    }
                    b => b,
                })
                .sum::<usize>()
    }

    /// See [`Paged::unshared_bytes`].
    pub fn unshared_bytes(&self, other: &PagedMap<V>, entry_bytes: impl Fn(&V) -> usize) -> usize {
        let (it, mut b) = self.pages.unshared(&other.pages);
        for (i, m) in it {
            let Some(m) = m else { continue };
            let shared = i < other.pages.pages && other.pages.get(i).as_ref().is_some_and(|o| Arc::ptr_eq(m, o));
            if !shared {
                b += Self::page_bytes(&m.map, &entry_bytes);
            }
        }
        b
    }
}

impl<V: Clone> Default for PagedMap<V> {
    fn default() -> Self {
        PagedMap::new()
    }
}

impl<V: Clone> std::ops::Index<&u32> for PagedMap<V> {
    type Output = V;
    fn index(&self, k: &u32) -> &V {
        self.get(k).expect("slot has an entry")
    }
}

impl<V: Clone + PartialEq> PartialEq for PagedMap<V> {
    fn eq(&self, other: &Self) -> bool {
        if self.len != other.len {
            return false;
        }
        let n = self.pages.pages.max(other.pages.pages);
        let page = |t: &Table<MapSlot<V>>, i: usize| if i < t.pages { t.get(i).clone() } else { None };
        (0..n).all(|i| {
            (i < self.pages.pages && self.pages.same_chunk(&other.pages, i))
                || match (page(&self.pages, i), page(&other.pages, i)) {
                    (None, None) => true,
                    (Some(a), Some(b)) => Arc::ptr_eq(&a, &b) || a.map == b.map,
                    _ => false,
                }
        })
    }
}

impl<V> std::fmt::Debug for PagedMap<V> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PagedMap({} entries)", self.len)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_clone_shares_pages_until_written_and_writes_stay_apart() {
        let mut a: Paged<u32> = Paged::new();
        for i in 0..(3 * PAGE as u32 + 7) {
            a.push(i);
        }
        let b = a.clone();
        let table = a.unshared_bytes(&b);
        assert_eq!(
            table,
            a.pages.chunks.len() * std::mem::size_of::<Arc<Vec<Arc<[u32]>>>>(),
            "a fresh clone shares everything"
        );
        a[PAGE + 5] = 99;
        assert_eq!(b[PAGE + 5], PAGE as u32 + 5, "the clone keeps the old value");
        assert_eq!(a[PAGE + 5], 99);
        assert_eq!(a.unshared_bytes(&b) - table, PAGE * 4 + 16 + CHUNK * std::mem::size_of::<Arc<[u32]>>());
        assert!(a != b);
        a[PAGE + 5] = PAGE as u32 + 5;
        assert!(a == b, "equal contents compare equal across unshared pages");
        let v: Vec<u32> = a.iter().copied().collect();
        assert_eq!(v, (0..(3 * PAGE as u32 + 7)).collect::<Vec<_>>());
    }

    #[test]
    fn parallel_page_writes_touch_only_the_pages_asked_for() {
        // Pages across several chunks; a clone shares them all before the writes.
        let n = (2 * CHUNK + 5) * PAGE + 9;
        let mut a: Paged<u32> = Paged::from_fn(n, |i| i as u32);
        let b = a.clone();
        let want = [0usize, 3, CHUNK, CHUNK + 1, 2 * CHUNK + 5];
        a.par_write_pages(&want, |k, page| {
            assert_eq!(page.len(), PAGE);
            page[k] = u32::MAX - want[k] as u32;
        });
        for i in 0..n {
            let (p, o) = (i / PAGE, i % PAGE);
            let k = want.iter().position(|&w| w == p);
            let expect = if k == Some(o) { u32::MAX - p as u32 } else { i as u32 };
            assert_eq!(a[i], expect, "slot {i}");
            assert_eq!(b[i], i as u32, "the clone keeps slot {i}");
        }
        // Only the five pages written were copied (and the three chunk tables they are in).
        let table = a.pages.chunks.len() * std::mem::size_of::<Arc<Vec<Arc<[u32]>>>>()
            + 3 * (16 + CHUNK * std::mem::size_of::<Arc<[u32]>>());
        assert_eq!(a.unshared_bytes(&b), want.len() * PAGE * 4 + table);
        let mut c = PagedBytes::filled(&[1, 2], 3 * PAGE);
        let d = c.clone();
        c.par_write_pages(&[1], |k, page| {
            assert_eq!((k, page.len()), (0, 2 * PAGE));
            page[2..4].copy_from_slice(&[7, 8]);
        });
        assert_eq!((c.get(PAGE + 1), c.get(PAGE), c.get(1)), (&[7u8, 8][..], &[1u8, 2][..], &[1u8, 2][..]));
        assert_eq!(d.get(PAGE + 1), &[1, 2]);
    }

    #[test]
    fn a_write_to_an_unshared_page_does_not_copy_it() {
        // Regression guard for the one-check write path (`unique` by `Arc::make_mut`): a page
        // copied once for a clone is written in place afterwards, and the clone is untouched.
        let mut a: Paged<u32> = Paged::new();
        for i in 0..(2 * PAGE as u32) {
            a.push(i);
        }
        let b = a.clone();
        a[3] = 7;
        let page = Arc::clone(a.pages.get(0));
        assert!(!Arc::ptr_eq(&page, b.pages.get(0)), "the first write copied the shared page");
        drop(page);
        let at = Arc::as_ptr(a.pages.get(0));
        a[4] = 8;
        a[PAGE - 1] = 9;
        assert!(std::ptr::eq(at, Arc::as_ptr(a.pages.get(0))), "later writes went to the same page");
        assert!(Arc::ptr_eq(a.pages.get(1), b.pages.get(1)), "the page not written is still shared");
        assert_eq!((a[3], a[4], a[PAGE - 1]), (7, 8, 9));
        assert_eq!((b[3], b[4], b[PAGE - 1]), (3, 4, PAGE as u32 - 1));
    }

    #[test]
    fn runs_write_what_slot_writes_would_and_leave_clones_alone() {
        // Oracle: the same writes slot by slot through `IndexMut` / `get_mut`.
        let mut a: Paged<u32> = Paged::new();
        for i in 0..(3 * PAGE as u32) {
            a.push(i);
        }
        let snap = a.clone();
        let mut want = a.clone();
        // A run across a page boundary, and one inside a page.
        for range in [PAGE - 3..PAGE + 5, 2 * PAGE + 1..2 * PAGE + 2] {
            a.for_run(range.clone(), |i, v| *v = 7 * i as u32 + 1);
            for i in range {
                want[i] = 7 * i as u32 + 1;
            }
        }
        assert!(a == want);
        assert_eq!(snap.iter().copied().collect::<Vec<_>>(), (0..(3 * PAGE as u32)).collect::<Vec<_>>());
        let mut r = PagedBytes::filled(&[1, 2], 2 * PAGE);
        let rs = r.clone();
        r.for_run(PAGE - 1..PAGE + 1, |i, rec| rec.copy_from_slice(&[i as u8, 9]));
        assert_eq!(
            (r.get(PAGE - 1), r.get(PAGE), r.get(PAGE + 1)),
            (&[(PAGE - 1) as u8, 9][..], &[PAGE as u8, 9][..], &[1, 2][..])
        );
        assert_eq!((rs.get(PAGE - 1), rs.get(PAGE)), (&[1, 2][..], &[1, 2][..]));
        // An empty run writes nothing, wherever it starts (a split with no child octants has
        // no block: its first slot is `NONE`).
        let none = u32::MAX as usize;
        a.for_run(none..none, |_, _| panic!("an empty run has no slots"));
        r.for_run(none..none, |_, _| panic!("an empty run has no slots"));
        assert!(a == want);
    }

    #[test]
    fn byte_records_round_trip_and_copy() {
        let mut r = PagedBytes::filled(&[1, 2, 3], PAGE + 2);
        let snap = r.clone();
        r.get_mut(PAGE + 1).copy_from_slice(&[7, 8, 9]);
        r.copy_slot(PAGE + 1, 0);
        assert_eq!(r.get(0), &[7, 8, 9]);
        assert_eq!(snap.get(0), &[1, 2, 3]);
        assert_eq!(r.to_vec().len(), (PAGE + 2) * 3);
        assert_eq!(&r.to_vec()[..3], &[7, 8, 9]);
    }

    #[test]
    fn a_maps_kept_byte_counts_follow_every_write() {
        // Oracle: every page counted afresh. Counting between writes fills the kept counts,
        // which each kind of write (insert, get_mut, get_or_default, remove, values_mut)
        // must forget, on the written copy only.
        let entry = |v: &Vec<u8>| v.capacity() + 24;
        let fresh = |m: &PagedMap<Vec<u8>>| {
            m.pages.table_bytes()
                + m.pages.iter().flatten().map(|p| PagedMap::page_bytes(&p.map, &entry)).sum::<usize>()
        };
        let mut m: PagedMap<Vec<u8>> = PagedMap::new();
        let mut x: u64 = 7;
        let mut snaps = Vec::new();
        for step in 0..2000u32 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let k = ((x >> 33) % (4 * PAGE as u64)) as u32;
            match (x >> 20) % 5 {
                0 => {
                    m.insert(k, vec![1; (x % 7) as usize]);
                }
                1 => {
                    if let Some(v) = m.get_mut(&k) {
                        v.extend_from_slice(&[2; 40]);
                    }
                }
                2 => m.get_or_default(k).push(3),
                3 => {
                    m.remove(&k);
                }
                _ => {
                    if step % 100 == 0 {
                        for v in m.values_mut() {
                            v.push(4);
                        }
                    }
                }
            }
            if step % 3 == 0 {
                assert_eq!(m.bytes(entry), fresh(&m), "step {step}");
            }
            if step % 250 == 0 {
                snaps.push((m.clone(), fresh(&m)));
            }
        }
        assert_eq!(m.bytes(entry), fresh(&m));
        for (s, b) in &snaps {
            assert_eq!(s.bytes(entry), *b, "a clone's count is its own");
        }
    }

    #[test]
    fn a_map_clone_keeps_its_entries() {
        let mut m: PagedMap<Vec<u8>> = PagedMap::new();
        m.insert(3, vec![1]);
        m.insert(PAGE as u32 * 2, vec![2]);
        let snap = m.clone();
        m.get_mut(&3).unwrap().push(9);
        m.remove(&(PAGE as u32 * 2));
        m.get_or_default(5).push(4);
        assert_eq!(snap.get(&3), Some(&vec![1]));
        assert_eq!(snap.len, 2);
        assert_eq!(m.len, 2);
        assert_eq!(m.get(&3), Some(&vec![1, 9]));
        assert!(m.get(&(PAGE as u32 * 2)).is_none());
        assert!(m != snap);
    }

    #[test]
    fn zeroed_growth_shares_one_page_until_written() {
        let stride = 3;
        let mut b = PagedBytes::filled(&[7, 7, 7], 10);
        b.resize_zeroed(5 * PAGE + 17);
        assert_eq!(b.len(), 5 * PAGE + 17);
        // The first page's tail holds zeros already; the whole pages after it are one.
        let tables = b.pages.table_bytes();
        assert_eq!(b.bytes(), 2 * PAGE * stride + tables);
        for i in [0, 9] {
            assert_eq!(b.get(i), &[7, 7, 7]);
        }
        for i in [10, PAGE - 1, PAGE, 3 * PAGE + 5, 5 * PAGE + 16] {
            assert_eq!(b.get(i), &[0, 0, 0], "slot {i}");
        }
        // A write copies its page alone.
        b.get_mut(3 * PAGE + 5).copy_from_slice(&[1, 2, 3]);
        assert_eq!(b.bytes(), 3 * PAGE * stride + tables);
        assert_eq!(b.get(3 * PAGE + 5), &[1, 2, 3]);
        for i in [2 * PAGE + 5, 3 * PAGE + 4, 3 * PAGE + 6, 4 * PAGE + 5] {
            assert_eq!(b.get(i), &[0, 0, 0], "slot {i}");
        }
        // Growing again within the last page and past it keeps the records zero.
        b.resize_zeroed(7 * PAGE);
        assert_eq!(b.get(7 * PAGE - 1), &[0, 0, 0]);
        assert_eq!(b.bytes(), 3 * PAGE * stride + b.pages.table_bytes());
        assert_eq!(b.to_vec().iter().filter(|&&x| x != 0).count(), 3 * 10 + 3);
        // A clone shares every page; the zero page is not counted as differing.
        let c = b.clone();
        assert_eq!(b.unshared_bytes(&c), b.pages.unshared(&c.pages).1);
    }
}
