//! Timing on a shared machine: variants interleaved round by round, the minimum kept.

use std::time::Instant;

/// Runs every closure of `variants` once per round, in turn, for `rounds` rounds, and returns
/// each one's fastest time in seconds. Interleaving makes a busy machine slow the variants
/// alike, so their ratios hold even when their absolute times do not.
pub(crate) fn interleaved_min(rounds: usize, variants: &mut [&mut dyn FnMut()]) -> Vec<f64> {
    let mut best = vec![f64::INFINITY; variants.len()];
    for _ in 0..rounds.max(1) {
        for (k, f) in variants.iter_mut().enumerate() {
            let t0 = Instant::now();
            f();
            best[k] = best[k].min(t0.elapsed().as_secs_f64());
        }
    }
    best
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_slower_variant_stays_slower() {
        let spin = |n: u64| {
            let mut x = 1u64;
            for i in 0..n {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(i));
            }
            x
        };
        let t = super::interleaved_min(
            3,
            &mut [
                &mut || {
                    std::hint::black_box(spin(200_000));
                },
                &mut || {
                    std::hint::black_box(spin(2_000_000));
                },
            ],
        );
        assert!(t[0] < t[1], "{t:?}");
    }
}
