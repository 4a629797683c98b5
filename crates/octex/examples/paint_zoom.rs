//! The zoom-out case of issue #9: fine detail painted close up, then a soft brush from
//! farther away. Prints node counts, the time of the soft stroke and how many surface points
//! of the detail took the brush as the compositing law says they must.
//!
//! `cargo run --release -p octex --example paint_zoom [RUNS]`
//!
//! The detail: hard blue dabs on the built-in sphere seen from 0.046 units away (a pixel
//! there is a cell of depth about 15). The soft stroke: one dab of a fully soft red brush
//! (hardness 0) seen from 2 units away, centred half its radius beside the detail, so the
//! detail lies where the brush gives about 0.5. The law: after the stroke every point holds
//! `mix(before, red, cov)`, `cov` being what the same stroke gives on a fresh white octex.

use glam::{Vec2, Vec3};
use octex::paint::{apply_stroke_with, Brush, BrushColor, Camera, ProjectedSurface, Scratch, Settings, Stroke};
use octex::{mesh, ChannelDesc, Octex, Surface};

fn main() {
    let runs: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(10).max(1);
    let m = mesh::builtin("sphere").expect("the built-in sphere");
    let s = Surface::new(&m);
    let white = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).expect("a white octex");
    let settings = Settings::default();
    let mut scratch = Scratch::default();

    // Close up: 0.046 units from the surface point (0, 0, 1).
    let p0 = s.bvh().raycast(Vec3::new(0.0, 0.0, 3.0), Vec3::NEG_Z, 10.0).expect("the sphere");
    let centre = Vec3::new(0.0, 0.0, 3.0 - p0.t);
    let near = Camera::new(centre + Vec3::new(0.0, 0.0, 0.046), centre, Vec3::Y, 512, 512);
    let near_proj = ProjectedSurface::new(&s, &near);
    let blue = Brush { color: BrushColor::Rgb([0.0, 0.0, 1.0]), radius: 40.0, hardness: 0.9, ..Brush::default() };
    let mut detailed = white.clone();
    for (a, b) in [([156.0, 200.0], [356.0, 220.0]), ([200.0, 300.0], [330.0, 330.0])] {
        let st = Stroke::new(blue.clone(), &[a, b]);
        apply_stroke_with(&mut detailed, &s, &near_proj, &st, &settings, &mut scratch).expect("detail stroke");
    }
    let depth = max_depth(&detailed);
    println!("detail: {} nodes, deepest leaf at depth {depth}", detailed.node_count());

    // The points: a 60 x 60 grid of surface points under the detail's hard core (seen from
    // close up), each on the surface by a ray cast.
    let mut points = Vec::new();
    for j in 0..60 {
        for i in 0..60 {
            let q = Vec2::new(176.0 + 160.0 * i as f32 / 59.0, 192.0 + 150.0 * j as f32 / 59.0);
            let (o, d) = near.ray(q);
            if let Some(h) = s.bvh().raycast(o, d, 1.0) {
                let p = o + d * h.t;
                let v = detailed.get_value(p, Some(s.normal(h.triangle)), 0);
                // Only the blue detail (the grid's corners fall between the two strokes).
                if v[2] > 0.9 && v[0] < 0.1 {
                    points.push((p, s.normal(h.triangle)));
                }
            }
        }
    }

    // Zoomed out: 2 units away, 512 x 512; the soft dab's centre half a radius to the side.
    let far = Camera::new(centre + Vec3::new(0.0, 0.0, 2.0), centre, Vec3::Y, 512, 512);
    let far_proj = ProjectedSurface::new(&s, &far);
    let c = octex::paint::Camera::project_with(&far.screen_from_model(), centre).expect("in view");
    let radius = 24.0;
    let red = Brush { color: BrushColor::Rgb([1.0, 0.0, 0.0]), radius, hardness: 0.0, ..Brush::default() };
    let soft = Stroke::new(red, &[[c.x + 0.5 * radius, c.y]]);

    let mut fresh = white.clone();
    let rf = apply_stroke_with(&mut fresh, &s, &far_proj, &soft, &settings, &mut scratch).expect("fresh stroke");
    let mut best = f64::MAX;
    let mut after = detailed.clone();
    let mut report = None;
    for _ in 0..runs {
        let mut t = detailed.clone();
        let t0 = std::time::Instant::now();
        let r = apply_stroke_with(&mut t, &s, &far_proj, &soft, &settings, &mut scratch).expect("soft stroke");
        best = best.min(t0.elapsed().as_secs_f64() * 1e3);
        after = t;
        report = Some(r);
    }
    let r = report.expect("at least one run");
    let (mut took, mut lawful, mut worst) = (0, 0, 0.0f32);
    for &(p, n) in &points {
        let before = detailed.get_value(p, Some(n), 0);
        let cov = 1.0 - fresh.get_value(p, Some(n), 0)[1];
        let got = after.get_value(p, Some(n), 0);
        let want: Vec<f32> = (0..3).map(|k| before[k] + ([1.0, 0.0, 0.0][k] - before[k]) * cov).collect();
        let err = (0..3).map(|k| (got[k] - want[k]).abs()).fold(0.0f32, f32::max);
        worst = worst.max(err);
        took += usize::from(got[0] > before[0] + 0.05);
        lawful += usize::from(err <= 3.0 / 255.0);
    }
    println!(
        "fresh white octex, same stroke: {} nodes (+{}), coverage over the detail {:.3}..{:.3}",
        fresh.node_count(),
        rf.nodes_added,
        points.iter().map(|&(p, n)| 1.0 - fresh.get_value(p, Some(n), 0)[1]).fold(1.0f32, f32::min),
        points.iter().map(|&(p, n)| 1.0 - fresh.get_value(p, Some(n), 0)[1]).fold(0.0f32, f32::max),
    );
    println!(
        "soft stroke over the detail: {} nodes after (+{} -{}), {} composited, best of {runs}: {best:.2} ms",
        after.node_count(),
        r.nodes_added,
        r.nodes_removed,
        r.changed_nodes.len()
    );
    println!(
        "{took} of {} detail points took red; {lawful} within 3/255 of the law (worst {:.1}/255)",
        points.len(),
        worst * 255.0
    );
}

fn max_depth(t: &Octex) -> u8 {
    let mut stack = vec![Octex::ROOT];
    let mut d = 0;
    while let Some(n) = stack.pop() {
        d = d.max(t.depth(n));
        stack.extend(t.children(n).map(|(_, c)| c));
    }
    d
}
