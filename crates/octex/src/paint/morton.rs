//! Morton (Z-order) keys of lattice points and a stable radix grouping by key digits.
//!
//! A key interleaves the [`RootCube::lattice`](crate::tree::RootCube::lattice) coordinates
//! bit by bit (x in bit 0 of each triple, y in bit 1, z in bit 2), so the three bits at
//! `3 * (LATTICE_BITS - 1 - d)` are the octant a point takes below a node at depth `d`
//! ([`crate::tree::lattice_octant`]). Grouped by key down to a depth's digit, the points of
//! every cell at that depth form one contiguous run, its children's runs in octant order.

use rayon::prelude::*;

use crate::tree::LATTICE_BITS;

/// `SPREAD[b]`: the bits of byte `b` moved to every third bit.
const SPREAD: [u64; 256] = {
    let mut t = [0u64; 256];
    let mut b = 0;
    while b < 256 {
        let mut i = 0;
        while i < 8 {
            t[b] |= ((b as u64 >> i) & 1) << (3 * i);
            i += 1;
        }
        b += 1;
    }
    t
};

/// Spreads the low 21 bits of `v` to every third bit.
#[inline]
fn spread(v: u32) -> u64 {
    SPREAD[(v & 0xff) as usize] | SPREAD[((v >> 8) & 0xff) as usize] << 24 | SPREAD[((v >> 16) & 0x1f) as usize] << 48
}

/// The Morton key of lattice point `q` (63 bits).
#[inline]
pub(crate) fn encode(q: [u32; 3]) -> u64 {
    spread(q[0]) | spread(q[1]) << 1 | spread(q[2]) << 2
}

/// The bit position of the octant digit below a node at `depth`.
#[inline]
pub(crate) fn shift(depth: u32) -> u32 {
    3 * (LATTICE_BITS - 1 - depth)
}

/// Inputs up to this length are insertion-sorted.
const SMALL: usize = 32;
/// Elements per parallel chunk of a radix pass (inputs of at least two chunks).
const CHUNK: usize = 64 * 1024;

/// Groups `v` (already grouped by the key bits from `hi` up) by the `bits` key bits below
/// `hi`, stably; `tmp` is scratch of the same length. Short inputs are sorted outright.
/// Returns the bit from which `v` is now grouped and whether anything moved.
pub(crate) fn group<T, K>(v: &mut [T], tmp: &mut [T], key: &K, hi: u32, bits: u32) -> (u32, bool)
where
    T: Copy + Send + Sync,
    K: Fn(&T) -> u64 + Sync,
{
    if v.len() <= SMALL {
        insertion(v, key);
        return (0, v.len() > 1);
    }
    let bits = bits.min(hi);
    let shift = hi - bits;
    let nb = 1usize << bits;
    let digit = |t: &T| ((key(t) >> shift) as usize) & (nb - 1);
    if scatter(v, tmp, &digit, nb).is_none() {
        return (shift, false);
    }
    if v.len() >= 2 * CHUNK {
        v.par_chunks_mut(CHUNK).zip(tmp.par_chunks(CHUNK)).for_each(|(a, b)| a.copy_from_slice(b));
    } else {
        v.copy_from_slice(tmp);
    }
    (shift, true)
}

fn insertion<T: Copy, K: Fn(&T) -> u64>(v: &mut [T], key: &K) {
    for i in 1..v.len() {
        let t = v[i];
        let k = key(&t);
        let mut j = i;
        while j > 0 && key(&v[j - 1]) > k {
            v[j] = v[j - 1];
            j -= 1;
        }
        v[j] = t;
    }
}

/// Copies `v` into `tmp` grouped by `digit` (stably) and returns where each digit's bucket
/// starts (and where the last ends); `None`, with nothing copied, when one bucket would hold
/// everything. Large inputs run in fixed chunks on all cores; the chunking does not depend
/// on the thread count.
fn scatter<T, D>(v: &[T], tmp: &mut [T], digit: &D, nb: usize) -> Option<Vec<usize>>
where
    T: Copy + Send + Sync,
    D: Fn(&T) -> usize + Sync,
{
    let hist = |ch: &[T]| {
        let mut h = vec![0usize; nb];
        for t in ch {
            h[digit(t)] += 1;
        }
        h
    };
    let hists: Vec<Vec<usize>> =
        if v.len() >= 2 * CHUNK { v.par_chunks(CHUNK).map(hist).collect() } else { vec![hist(v)] };
    let mut starts = vec![0usize; nb + 1];
    for d in 0..nb {
        starts[d + 1] = starts[d] + hists.iter().map(|h| h[d]).sum::<usize>();
        if starts[d + 1] - starts[d] == v.len() {
            return None;
        }
    }
    if hists.len() == 1 {
        let mut at = starts.clone();
        for t in v {
            let d = digit(t);
            tmp[at[d]] = *t;
            at[d] += 1;
        }
        return Some(starts);
    }
    // Carve tmp into one piece per (chunk, digit), digit-major, so the result is stable.
    let mut pieces: Vec<Vec<&mut [T]>> = (0..hists.len()).map(|_| Vec::with_capacity(nb)).collect();
    let mut rest = tmp;
    for d in 0..nb {
        for (k, h) in hists.iter().enumerate() {
            let (piece, tail) = rest.split_at_mut(h[d]);
            pieces[k].push(piece);
            rest = tail;
        }
    }
    v.par_chunks(CHUNK).zip(pieces.into_par_iter()).for_each(|(ch, mut outs)| {
        let mut at = vec![0usize; nb];
        for t in ch {
            let d = digit(t);
            outs[d][at[d]] = *t;
            at[d] += 1;
        }
    });
    Some(starts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tree::lattice_octant;

    #[test]
    fn key_digits_are_the_lattice_octants() {
        let q = [0x1a_5a5a, 0x05_a5a5, 0x13_3c3c];
        let k = encode(q);
        for d in 0..LATTICE_BITS {
            assert_eq!(((k >> shift(d)) & 7) as usize, lattice_octant(q, d), "depth {d}");
        }
        assert_eq!(encode([0x1f_ffff; 3]), (1u64 << 63) - 1);
    }

    #[test]
    fn group_is_stable_and_grouped_in_every_path() {
        for n in [0usize, 1, 20, SMALL + 1, 500, 2 * CHUNK + 5] {
            let mut x = 12345u64;
            let v: Vec<(u64, usize)> = (0..n)
                .map(|i| {
                    x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    // Few distinct digits and many ties, as the pixels of a stroke have.
                    ((x >> 40) & 0x7f0f, i)
                })
                .collect();
            let (mut got, mut tmp) = (v.clone(), v.clone());
            let (from, _) = group(&mut got, &mut tmp, &|t: &(u64, usize)| t.0, 16, 9);
            let mut want = v;
            want.sort_by_key(|t| t.0 >> from);
            assert_eq!(got, want, "{n}");
            assert!(from == 7 || (n <= SMALL && from == 0));
        }
    }
}
