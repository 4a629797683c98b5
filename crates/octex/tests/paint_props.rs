//! Property tests: random hard dabs from random views against the brute-force answer (every
//! visible pixel well inside a dab is painted, every one well outside is not), and undo after
//! random sequences.

mod paint_common;

use glam::Vec3;
use octex::paint::{Camera, DepthBuffer, ProjectedSurface, ScreenRect, Session, Settings, Stroke};
use paint_common::*;
use proptest::prelude::*;

fn camera(theta: f32, phi: f32, dist: f32) -> Camera {
    let dir = Vec3::new(phi.cos() * theta.cos(), phi.sin(), phi.cos() * theta.sin());
    Camera::new(dir * dist, Vec3::ZERO, Vec3::Y, 200, 160)
}

/// Paints one hard red dab of radius `r` at (`cx`, `cy`) on a white sphere seen from the
/// camera, and returns the visible pixels that disagree with the brute-force answer: every
/// pixel well inside the dab is red, every one well outside is white. A leaf of about a pixel
/// spans up to sqrt(3) pixels on screen seen corner-on, hence the 2.5-pixel margin.
fn wrong_pixels(theta: f32, phi: f32, dist: f32, cx: f32, cy: f32, r: f32) -> Vec<(u32, u32, octex::Value)> {
    let (_m, s, mut tex) = white("sphere");
    let cam = camera(theta, phi, dist);
    paint(&mut tex, &s, &cam, hard([1.0, 0.0, 0.0], r), &[[cx, cy]]);
    let proj = ProjectedSurface::new(&s, &cam);
    let depth = DepthBuffer::rasterize(&proj, ScreenRect::full(&cam));
    let mut bad = Vec::new();
    for y in 0..cam.height {
        for x in 0..cam.width {
            let Some((_, t)) = depth.at(x, y) else { continue };
            if !proj.front_facing(t) {
                continue;
            }
            let p = depth.unproject(&proj, x, y).unwrap();
            let d = ((x as f32 + 0.5 - cx).powi(2) + (y as f32 + 0.5 - cy).powi(2)).sqrt();
            let v = tex.get_value(p, Some(s.normal(t)), 0);
            if (d < r - 2.5 && !close(v, RED, 0.01)) || (d > r + 2.5 && !close(v, WHITE, 0.01)) {
                bad.push((x, y, v));
            }
        }
    }
    bad
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn hard_dabs_match_the_brute_force_answer(
        theta in 0.0f32..std::f32::consts::TAU, phi in -1.2f32..1.2, dist in 2.2f32..4.0,
        cx in 70.0f32..130.0, cy in 55.0f32..105.0, r in 4.0f32..25.0,
    ) {
        let bad = wrong_pixels(theta, phi, dist, cx, cy, r);
        prop_assert!(bad.is_empty(), "{} wrong pixels, e.g. {:?}", bad.len(), &bad[..bad.len().min(5)]);
    }

    #[test]
    fn undo_restores_random_sequences(seed in 0u64..1000) {
        let (_m, s, t) = white("sphere");
        let mut ses = Session::new(t, s);
        let mut states = vec![ses.octex().clone()];
        let mut x = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let mut next = move || { x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); (x >> 33) as f32 / (1u64 << 31) as f32 };
        for _ in 0..4 {
            let cam = camera(next() * std::f32::consts::TAU, next() * 2.0 - 1.0, 3.0);
            let b = hard([next(), next(), next()], 3.0 + 15.0 * next());
            let st = Stroke::new(b, &[[60.0 + 80.0 * next(), 50.0 + 60.0 * next()], [60.0 + 80.0 * next(), 50.0 + 60.0 * next()]]);
            ses.apply_stroke(&cam, &st, &Settings::default()).unwrap();
            prop_assert!(ses.octex().validate().is_ok());
            states.push(ses.octex().clone());
        }
        let n = ses.journal().undo_len();
        for i in 0..n {
            ses.undo();
            prop_assert!(*ses.octex() == states[states.len() - 2 - i]);
        }
    }
}

/// Regression: a hard dab once left a pixel well inside it white (proptest found it with a
/// random seed; kept here so it runs every time).
#[test]
fn hard_dab_regression_theta_2_83() {
    let bad = wrong_pixels(2.8302224, 0.63446176, 2.7864466, 102.29738, 96.63753, 20.067806);
    assert!(bad.is_empty(), "{} wrong pixels, e.g. {:?}", bad.len(), &bad[..bad.len().min(5)]);
}

/// Regression (found by proptest at 1,500 cases): a depth-4 leaf of a fresh sphere, 14
/// pixels across on screen, clips the sphere in a strip along one face that the view grazes;
/// the four pixel centres of the stroke's rectangle it held were all inside the dab, and the
/// strip beyond the rectangle (no pixel sampled there) was under a pixel's worth of surface,
/// so the leaf took the paint whole and a pixel 3.4 px outside the dab's edge read red. Cells
/// reaching past the stroke's rectangle now probe such surface instead.
#[test]
fn hard_dab_regression_sliver_past_the_rectangle() {
    let bad = wrong_pixels(3.5917819, 0.105169885, 3.7243583, 111.37065, 55.0, 17.802227);
    assert!(bad.is_empty(), "{} wrong pixels, e.g. {:?}", bad.len(), &bad[..bad.len().min(5)]);
}
