//! Morton (Z-order) keys of lattice points.
//!
//! A key interleaves the [`RootCube::lattice`](crate::tree::RootCube::lattice) coordinates
//! bit by bit (x in bit 0 of each triple, y in bit 1, z in bit 2), so the three bits at
//! `3 * (LATTICE_BITS - 1 - d)` are the octant a point takes below a node at depth `d`
//! ([`crate::tree::lattice_octant`]). Grouped by key down to a depth's digit, the points of
//! every cell at that depth form one contiguous run, its children's runs in octant order.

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
}
