//! The splitmix64 generator that the tests, benchmarks and examples draw their reproducible
//! inputs from (strokes, cameras, lookup points). One definition for all of them: the scale
//! benchmark's cached trees and the README's digests depend on its exact sequence, so it
//! must not change. Included with `#[path]` where it is needed (`tests/`, `benches/`,
//! `examples/` and the library's unit tests are separate crates).
#![allow(dead_code)]

use glam::Vec3;

/// A splitmix64 stream (Steele, Lea and Flood 2014), seeded by its state.
pub struct Rng(pub u64);

impl Rng {
    /// The next 64 random bits.
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1), 24 bits.
    pub fn f(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in [a, b).
    pub fn range(&mut self, a: f32, b: f32) -> f32 {
        a + (b - a) * self.f()
    }

    /// A uniform random unit direction (rejection from the unit ball).
    pub fn dir(&mut self) -> Vec3 {
        loop {
            let d = Vec3::new(self.f() * 2.0 - 1.0, self.f() * 2.0 - 1.0, self.f() * 2.0 - 1.0);
            if d.length_squared() > 1e-4 && d.length_squared() <= 1.0 {
                return d.normalize();
            }
        }
    }
}
