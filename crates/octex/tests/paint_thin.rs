//! Thin parts and visibility (issue #9 items 5 and 6): a stroke paints the whole of the side
//! it sees, however thin the part, and nothing of the other side or of what is hidden.
//!
//! Surface points are drawn on the geometry (ray casts, or points of the faces of meshes made
//! here), not at pixel centres; "under the stroke" means projecting within the brush's radius
//! less a pixel and a half of its centre line.

mod paint_common;

use glam::{Mat3, Vec2, Vec3};
use octex::mesh::Mesh;
use octex::paint::Camera;
use octex::{ChannelDesc, Octex, Surface};
use paint_common::*;
use rand::{Rng, SeedableRng};

/// Distance in pixels from `q` to the polyline `line`.
fn to_line(q: Vec2, line: &[[f32; 2]]) -> f32 {
    let seg = |a: Vec2, b: Vec2| {
        let t = ((q - a).dot(b - a) / (b - a).length_squared().max(1e-12)).clamp(0.0, 1.0);
        q.distance(a + (b - a) * t)
    };
    if line.len() == 1 {
        return q.distance(Vec2::from(line[0]));
    }
    line.windows(2).map(|w| seg(Vec2::from(w[0]), Vec2::from(w[1]))).fold(f32::INFINITY, f32::min)
}

/// How many of `points` (position, normal) project within `r` pixels of the stroke `line`,
/// and how many of those read `want` (within 0.01) when looked up with their normal.
fn count(
    tex: &Octex,
    cam: &Camera,
    line: &[[f32; 2]],
    r: f32,
    points: &[(Vec3, Vec3)],
    want: [f32; 4],
) -> (usize, usize) {
    let (mut under, mut ok) = (0, 0);
    for &(p, n) in points {
        let Some(sp) = cam.project(p) else { continue };
        if to_line(sp.truncate(), line) > r {
            continue;
        }
        under += 1;
        ok += usize::from(close(tex.get_value(p, Some(n), 0), want, 0.01));
    }
    (under, ok)
}

/// Item 5, the case: a radius-10 stroke along the chord of `builtin:wing` seen from
/// above, where the wing is one or two pixels thick: 109 of 400 points under it stayed white.
#[test]
fn a_stroke_along_the_thin_wing_paints_its_top_whole_and_not_its_underside() {
    let (_m, s, mut tex) = white("wing");
    let cam = Camera::new(Vec3::new(0.0, 8.0, 0.0), Vec3::ZERO, Vec3::Z, 512, 512);
    let a = cam.project(Vec3::new(-0.95, 0.0, 0.3)).unwrap().truncate();
    let b = cam.project(Vec3::new(0.999, 0.0, 0.3)).unwrap().truncate();
    let line = [[a.x, a.y], [b.x, b.y]];
    let r = 10.0;
    paint(&mut tex, &s, &cam, hard([1.0, 0.0, 0.0], r), &line);
    // Points of both sides under the stroke, by ray casts from above and from below.
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let (mut top, mut bottom) = (Vec::new(), Vec::new());
    for _ in 0..6000 {
        let (x, z) = (rng.gen_range(-1.0..1.0), rng.gen_range(0.15..0.45));
        for (side, dir) in [(&mut top, -Vec3::Y), (&mut bottom, Vec3::Y)] {
            let o = Vec3::new(x, 0.0, z) - dir;
            if let Some(h) = s.bvh().raycast(o, dir, 2.0) {
                side.push((o + dir * h.t, s.normal(h.triangle)));
            }
        }
    }
    let (under, red) = count(&tex, &cam, &line, r - 1.5, &top, RED);
    assert!(under >= 400, "{under}");
    assert!(red as f64 >= 0.995 * under as f64, "{red} of {under} top points under the stroke are red");
    let (below, white) = count(&tex, &cam, &line, r + 3.0, &bottom, WHITE);
    assert!(below >= 400);
    assert_eq!(white, below, "{} of {below} underside points took paint", below - white);
}

/// A closed plate of `size` x `size` x `thickness` centred at the origin, turned by `rot`.
fn plate(size: f32, thickness: f32, rot: Mat3) -> Mesh {
    let (h, t) = (0.5 * size, 0.5 * thickness);
    let mut m = Mesh { name: "plate".into(), ..Default::default() };
    for z in [-t, t] {
        for (x, y) in [(-h, -h), (h, -h), (h, h), (-h, h)] {
            m.positions.push(rot * Vec3::new(x, y, z));
        }
    }
    // Counter-clockwise seen from outside: bottom 0..4 (z = -t), top 4..8 (z = +t).
    let quads = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]];
    for q in quads {
        m.triangles.push([q[0], q[1], q[2]]);
        m.triangles.push([q[0], q[2], q[3]]);
    }
    m.compute_normals();
    m
}

/// Item 5: plates 0.5, 1, 2 and 4 pixels thick, facing the camera and turned away from it by
/// up to 60 degrees: the side the camera sees takes the stroke whole, the other side none.
/// Regression: where the plate was turned away, 95.5% to 99.4% of the top points under the
/// stroke took the paint (2579 of 2700 at 0.5 px, tilt 60): octants of a refined cell that no
/// pixel centre fell in kept the old colour (slivers of the top beside the far side's area).
#[test]
fn thin_plates_are_painted_whole_on_the_side_seen_and_not_behind() {
    let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 256, 256);
    let foot = cam.pixel_footprint(3.0);
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let mut failures = Vec::new();
    for px in [0.5f32, 1.0, 2.0, 4.0] {
        for (tilt, turn) in [(0.0f32, 0.0f32), (35.0, 20.0), (60.0, -30.0), (50.0, 45.0)] {
            let rot = Mat3::from_rotation_z(turn.to_radians()) * Mat3::from_rotation_x(tilt.to_radians());
            let m = plate(1.0, px * foot, rot);
            let s = Surface::new(&m);
            let mut tex = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
            let line = [[88.0, 120.0], [170.0, 136.0]];
            let r = 12.0;
            paint(&mut tex, &s, &cam, hard([1.0, 0.0, 0.0], r), &line);
            let (n_top, n_bottom) = (rot * Vec3::Z, -(rot * Vec3::Z));
            let face = |z: f32, rng: &mut rand::rngs::StdRng| {
                let (x, y) = (rng.gen_range(-0.48..0.48), rng.gen_range(-0.48..0.48));
                rot * Vec3::new(x, y, z)
            };
            let top: Vec<(Vec3, Vec3)> = (0..8000).map(|_| (face(0.5 * px * foot, &mut rng), n_top)).collect();
            let bottom: Vec<(Vec3, Vec3)> = (0..8000).map(|_| (face(-0.5 * px * foot, &mut rng), n_bottom)).collect();
            let (under, red) = count(&tex, &cam, &line, r - 1.5, &top, RED);
            let (below, white) = count(&tex, &cam, &line, r + 3.0, &bottom, WHITE);
            assert!(under >= 400 && below >= 400, "{px} px, tilt {tilt}: {under} {below} points");
            if (red as f64) < 0.995 * under as f64 || white != below {
                failures.push(format!(
                    "{px} px thick, tilt {tilt}, turn {turn}: {red} of {under} top points red, {} of {below} \
                     bottom points painted",
                    below - white
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Item 6: a plate a hair (two pixels) in front of a wall, seen at a grazing angle, painted
/// across its edge. A cell painted whole may carry paint onto at most a pixel's worth of what
/// it hides: the wall behind the plate stays clean at 99.5% of its points (it took paint
/// wherever a cell of plate and wall passed the area test's tolerance).
#[test]
fn a_plate_in_front_of_a_wall_keeps_the_wall_behind_it_clean() {
    let cam_dir = Vec3::new(70f32.to_radians().sin(), 0.0, 70f32.to_radians().cos());
    let (dist, w, h) = (3.0, 320, 240);
    let cam = Camera::new(cam_dir * dist, Vec3::ZERO, Vec3::Y, w, h);
    let foot = cam.pixel_footprint(dist);
    let gap = 2.0 * foot;
    // The wall: z = 0, x and y in -1..1; the plate: a thin box over x in -1..0 at z = gap.
    let mut m = Mesh { name: "wall and plate".into(), ..Default::default() };
    m.positions.extend([
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(-1.0, 1.0, 0.0),
    ]);
    m.triangles.extend([[0, 1, 2], [0, 2, 3]]);
    let p = plate(1.0, foot, Mat3::IDENTITY);
    let base = m.positions.len() as u32;
    m.positions.extend(p.positions.iter().map(|q| Vec3::new(q.x * 1.0 - 0.5, q.y * 2.0, q.z + gap + 0.5 * foot)));
    m.triangles.extend(p.triangles.iter().map(|t| t.map(|i| i + base)));
    m.compute_normals();
    let s = Surface::new(&m);
    let mut tex = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    // Across the plate's edge (x = 0 on screen), well inside the plate and the wall beyond.
    let e = cam.project(Vec3::ZERO).unwrap();
    let line = [[e.x - 60.0, e.y - 20.0], [e.x + 60.0, e.y + 20.0]];
    let r = 30.0;
    paint(&mut tex, &s, &cam, hard([1.0, 0.0, 0.0], r), &line);
    // Wall points under the stroke: those the plate hides (a ray to the eye meets it) must
    // stay white; those in view take the paint.
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let (mut hidden, mut clean, mut seen, mut painted) = (0, 0, 0, 0);
    for _ in 0..40000 {
        let q = Vec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), 0.0);
        let Some(sp) = cam.project(q) else { continue };
        if to_line(sp.truncate(), &line) > r - 1.5 {
            continue;
        }
        let to_eye = cam.eye - q;
        let blocked = s.bvh().raycast(q + to_eye * 1e-5, to_eye, 1.0).is_some();
        let v = tex.get_value(q, Some(Vec3::Z), 0);
        if blocked {
            hidden += 1;
            clean += usize::from(close(v, WHITE, 0.01));
        } else {
            seen += 1;
            painted += usize::from(close(v, RED, 0.01));
        }
    }
    assert!(hidden >= 400 && seen >= 400, "{hidden} hidden, {seen} seen wall points");
    assert!(clean as f64 >= 0.995 * hidden as f64, "{clean} of {hidden} hidden wall points clean");
    // And the visible wall is painted whole, next to the plate's silhouette too (it kept
    // holes there: 4797 of 4911 points, 97.7%).
    eprintln!("{clean} of {hidden} hidden wall points clean, {painted} of {seen} visible ones painted");
    assert!(painted as f64 >= 0.995 * seen as f64, "{painted} of {seen} visible wall points painted");
}
