//! The memory budget: one bound, in bytes, that the large allocations made for user-sized data
//! check before they allocate (a loaded tree, a stroke's per-pixel buffers and the nodes it
//! may create, a bake's tree and work list, a render's image buffers).
//!
//! The budget is process-wide (the CLI's `--max-memory` sets it once) and defaults to
//! [`DEFAULT_MAX_MEMORY`]. It bounds each operation's own large buffers plus the tree it works
//! on, not the whole process: small allocations (a mesh's BVH, a script's JSON) are bounded by
//! the size of their file instead. Past the budget an operation fails with
//! [`Error::OutOfMemory`] before allocating, naming what it needed; a large allocation within
//! the budget that the system still refuses goes through `try_reserve` and fails the same way
//! (with no budget named), never aborting the process.
//!
//! ```
//! let before = octex::memory::max_memory();
//! octex::memory::set_max_memory(1 << 20);
//! let e = octex::memory::check("example buffer", 2 << 20).unwrap_err();
//! assert!(e.to_string().contains("over the memory budget of 1 MiB"), "{e}");
//! octex::memory::set_max_memory(before);
//! ```

use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{Error, Result};

/// Default memory budget: 2 GiB.
pub const DEFAULT_MAX_MEMORY: u64 = 2 << 30;

static MAX_MEMORY: AtomicU64 = AtomicU64::new(DEFAULT_MAX_MEMORY);

/// The memory budget in bytes (see the [module docs](self)).
pub fn max_memory() -> u64 {
    MAX_MEMORY.load(Ordering::Relaxed)
}

/// Sets the memory budget in bytes for the whole process (`u64::MAX`: no budget).
pub fn set_max_memory(bytes: u64) {
    MAX_MEMORY.store(bytes, Ordering::Relaxed);
}

/// `bytes` written for a person: `512 KiB`, `300 MiB`, `2.5 GiB` (rounded up, so a need just
/// over a budget never prints as equal to it).
pub fn human_bytes(bytes: u64) -> String {
    const KIB: u64 = 1 << 10;
    const MIB: u64 = 1 << 20;
    const GIB: u64 = 1 << 30;
    if bytes >= 10 * GIB {
        format!("{} GiB", bytes.div_ceil(GIB))
    } else if bytes >= GIB {
        format!("{:.1} GiB", (bytes as f64 / GIB as f64 * 10.0).ceil() / 10.0)
    } else if bytes >= MIB {
        format!("{} MiB", bytes.div_ceil(MIB))
    } else {
        format!("{} KiB", bytes.div_ceil(KIB))
    }
}

/// Checks that `what` may use `bytes` of memory under the budget.
///
/// # Errors
/// [`Error::OutOfMemory`] when `bytes` is over [`max_memory`].
pub fn check(what: &str, bytes: u64) -> Result<()> {
    let budget = max_memory();
    if bytes > budget {
        return Err(Error::OutOfMemory { what: what.to_string(), needed: bytes, budget: Some(budget) });
    }
    Ok(())
}

/// Grows `v` to at least `n` elements (new ones are `fill`) with a fallible allocation: the
/// large per-pixel and work buffers, whose size follows from the user's data.
///
/// # Errors
/// [`Error::OutOfMemory`] (with no budget) when the system refuses the allocation.
pub fn try_grow<T: Clone>(v: &mut Vec<T>, n: usize, fill: T, what: &str) -> Result<()> {
    if v.len() >= n {
        return Ok(());
    }
    v.try_reserve(n - v.len()).map_err(|_| Error::OutOfMemory {
        what: what.to_string(),
        needed: (n as u64).saturating_mul(std::mem::size_of::<T>() as u64),
        budget: None,
    })?;
    v.resize(n, fill);
    Ok(())
}

/// Gives the memory that the allocator holds free back to the system, where it can: with
/// glibc, `malloc_trim(0)`, which returns the whole free pages inside its heaps, not only
/// those at their tops (a no-op elsewhere). A long operation that frees much of what it
/// allocated in many small blocks below blocks it keeps (a bake's work list below its tree)
/// calls this before the next stage allocates, so that the process's resident memory is
/// what it holds, not its high-water mark.
///
/// # Complexity
/// Linear in the allocator's free blocks.
pub fn release_free_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    #[allow(unsafe_code)]
    // SAFETY: malloc_trim only walks and returns the allocator's own free blocks; it has no
    // preconditions and touches no memory the program holds.
    unsafe {
        libc::malloc_trim(0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn human_bytes_rounds_up() {
        assert_eq!(human_bytes(1), "1 KiB");
        assert_eq!(human_bytes(1 << 20), "1 MiB");
        assert_eq!(human_bytes((1 << 20) + 1), "2 MiB");
        assert_eq!(human_bytes(2 << 30), "2.0 GiB");
        assert_eq!(human_bytes((2 << 30) + 1), "2.1 GiB");
        assert_eq!(human_bytes(40 << 30), "40 GiB");
    }

    #[test]
    fn a_failed_allocation_is_an_error_not_an_abort() {
        // More than any allocator grants (isize::MAX bytes at most): try_reserve refuses.
        let mut v: Vec<u64> = Vec::new();
        let e = try_grow(&mut v, usize::MAX / 8, 0, "test buffer").unwrap_err();
        assert!(matches!(e, Error::OutOfMemory { budget: None, .. }), "{e}");
        assert!(e.to_string().starts_with("test buffer: "), "{e}");
        try_grow(&mut v, 10, 7, "test buffer").unwrap();
        assert_eq!(v, vec![7; 10]);
    }
}
