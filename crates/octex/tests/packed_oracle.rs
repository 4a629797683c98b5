//! The packed form against the editable tree at random points, normals and footprints on a
//! painted thin part (nodes with two and three normal-tagged samples, side records).

use glam::Vec3;
use octex::paint::{Brush, BrushColor, Camera, Session, Settings, Stroke};
use octex::{mesh, ChannelDesc, ChannelType, Filter, Octex, Surface};
use rand::{Rng, SeedableRng};

/// The wing painted from above, below and one edge, with a second channel in half floats.
fn painted_wing() -> (Surface, Octex) {
    let m = mesh::builtin("wing").unwrap();
    let surface = Surface::new(&m);
    let b = m.bounds();
    let (w, h) = (320, 240);
    let channels = vec![
        ChannelDesc::color("diffuse", [1.0, 1.0, 1.0]),
        ChannelDesc { name: "spec".into(), ty: ChannelType::Rgba16f, default: [0.25, 0.5, 0.75, 1.0] },
    ];
    let tex = Octex::new(&surface, channels).unwrap();
    let mut s = Session::with_undo_budget(tex, surface.clone(), 0);
    let views = [
        (Vec3::new(0.15, 1.0, 0.1), [0.9, 0.1, 0.1], 12.0),
        (Vec3::new(0.15, -1.0, 0.1), [0.1, 0.2, 0.9], 12.0),
        (Vec3::new(1.0, 0.3, 0.2), [0.1, 0.8, 0.2], 5.0),
    ];
    for (dir, color, rows) in views {
        let cam = Camera::framing(b.center(), b.extent().length() * 0.5, dir, w, h);
        let brush = Brush { color: BrushColor::Rgb(color), radius: h as f32 / rows, hardness: 1.0, ..Brush::default() };
        s.apply_stroke(&cam, &Stroke::covering(brush, w as f32, h as f32), &Settings::default()).unwrap();
    }
    (surface, s.into_octex())
}

fn random_dir(rng: &mut impl Rng) -> Vec3 {
    loop {
        let d = Vec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
        if let Some(n) = d.try_normalize() {
            return n;
        }
    }
}

#[test]
fn lookups_at_random_points_normals_and_widths_are_the_editable_trees() {
    let (surface, t) = painted_wing();
    let with = t.pack();
    let without = with.clone().without_grid();
    let mut rng = rand::rngs::StdRng::seed_from_u64(20021);
    let b = t.root_cube();
    let (mut a, mut g) = (with.accessor(), without.accessor());
    let mut p = Vec3::ZERO;
    let mut on_surface = true;
    let mut compared = 0;
    for i in 0..20_000 {
        if i % 8 == 0 {
            // A point of the surface (near it: a little off), or anywhere in the cube.
            on_surface = rng.gen_bool(0.8);
            p = if on_surface {
                let k = rng.gen_range(0..surface.len() as u32);
                let [x, y, z] = surface.triangle(k);
                let (u, v) = (rng.gen_range(0.0..0.5f32), rng.gen_range(0.0..0.5f32));
                x + (y - x) * u + (z - x) * v + random_dir(&mut rng) * rng.gen_range(0.0..0.002)
            } else {
                b.origin + Vec3::new(rng.gen(), rng.gen(), rng.gen()) * b.size
            };
        } else {
            p += random_dir(&mut rng) * 0.0005;
        }
        let n = match rng.gen_range(0..4) {
            0 => None,
            1 => Some(Vec3::Y),
            2 => Some(-Vec3::Y),
            _ => Some(random_dir(&mut rng)),
        };
        let w = [0.0, 0.0, 0.003, 0.01, 0.05, 0.3, 1.0][rng.gen_range(0..7)];
        let c = rng.gen_range(0..2);
        for f in [Filter::Box, Filter::Smooth] {
            let v = a.sample(p, n, w, c, f);
            assert_eq!(v, g.sample(p, n, w, c, f), "grid or not at {p} width {w} {f:?}");
            assert_eq!(v, with.sample(p, n, w, c, f), "fresh accessor at {p} width {w} {f:?}");
            let e = t.get_sampled(p, n, w, c, f);
            assert!(
                (0..4).all(|k| (v[k] - e[k]).abs() < 1e-6),
                "{f:?} at {p} (on the surface: {on_surface}) width {w}: {v:?} vs editable {e:?}"
            );
            compared += 1;
        }
    }
    // Every lookup was compared with the editable tree, a fifth of them anywhere in the cube
    // (in octants no triangle crosses and below parents whose children all exist, where both
    // forms take the filtered sample).
    assert_eq!(compared, 40_000);
}
