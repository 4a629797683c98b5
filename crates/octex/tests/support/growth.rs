//! The scale benchmark's growth: random views of a model and random strokes in them, the
//! strokes that grow its trees (benches/scale.rs) and the scattered tree of the
//! `scattered_save` example.

use glam::Vec3;
use octex::paint::{Brush, BrushColor, Camera, Stroke};
use octex::Surface;

use super::splitmix::Rng;

/// The growth views' size in pixels.
pub const GROW_W: u32 = 1280;
/// See [`GROW_W`].
pub const GROW_H: u32 = 720;

/// One view of the growth: a random direction and zoom around a random point of the surface.
pub fn growth_camera(rng: &mut Rng, s: &Surface, extent: f32) -> Camera {
    let t = (rng.next() % s.len() as u64) as u32;
    let [a, b, c] = *s.triangle(t);
    let target = (a + b + c) / 3.0;
    // A direction uniform on the sphere.
    let z = rng.range(-1.0, 1.0);
    let phi = rng.range(0.0, std::f32::consts::TAU);
    let r = (1.0 - z * z).max(0.0).sqrt();
    let dir = Vec3::new(r * phi.cos(), r * phi.sin(), z);
    // Zoom 1x to 16x (log-uniform): close views make the deep cells of detail painting.
    let zoom = 2f32.powf(rng.range(0.0, 4.0));
    Camera::framing(target, extent * 0.5 / zoom, dir, GROW_W, GROW_H)
}

/// A stroke of 1 to 5 points with a random colour, size, hardness and opacity.
pub fn growth_stroke(rng: &mut Rng) -> Stroke {
    let color = [rng.f(), rng.f(), rng.f()];
    let brush = Brush {
        color: BrushColor::Rgb(color),
        radius: 2f32.powf(rng.range(1.5, 5.5)),
        hardness: rng.range(0.3, 1.0),
        opacity: rng.range(0.3, 1.0),
        ..Brush::default()
    };
    let n = 1 + (rng.next() % 5) as usize;
    let mut pts = Vec::with_capacity(n);
    let (mut x, mut y) = (rng.range(0.25, 0.75) * GROW_W as f32, rng.range(0.25, 0.75) * GROW_H as f32);
    for _ in 0..n {
        pts.push([x, y]);
        x = (x + rng.range(-150.0, 150.0)).clamp(0.0, GROW_W as f32 - 1.0);
        y = (y + rng.range(-150.0, 150.0)).clamp(0.0, GROW_H as f32 - 1.0);
    }
    Stroke::new(brush, &pts)
}
