//! Random points on a model's surface (area-weighted triangles, uniform barycentrics), drawn
//! from the shared splitmix stream: the shuffled lookup points of the lookup benchmark and
//! the `batch_scaling` example. Included with `#[path]` beside `splitmix.rs` (a crate that
//! includes it declares `mod splitmix` at its root).
#![allow(dead_code)]

use glam::Vec3;
use octex::Surface;

use super::splitmix::Rng;

/// A surface's triangles as a cumulative distribution of their areas.
pub struct SurfacePoints<'a> {
    surface: &'a Surface,
    cdf: Vec<f32>,
}

impl<'a> SurfacePoints<'a> {
    /// The distribution of `surface`'s triangle areas.
    pub fn new(surface: &'a Surface) -> SurfacePoints<'a> {
        let areas: Vec<f32> = (0..surface.len() as u32).map(|t| surface.area(t)).collect();
        let total: f32 = areas.iter().sum();
        let mut acc = 0.0;
        let cdf = areas
            .iter()
            .map(|a| {
                acc += a / total;
                acc
            })
            .collect();
        SurfacePoints { surface, cdf }
    }

    /// The next point: a triangle by area, then uniform barycentrics (three draws of `rng`).
    pub fn draw(&self, rng: &mut Rng) -> Vec3 {
        let t = self.cdf.partition_point(|&c| c < rng.f()).min(self.cdf.len() - 1) as u32;
        let [a, b, c] = *self.surface.triangle(t);
        let (mut u, mut v) = (rng.f(), rng.f());
        if u + v > 1.0 {
            (u, v) = (1.0 - u, 1.0 - v);
        }
        a + (b - a) * u + (c - a) * v
    }
}
