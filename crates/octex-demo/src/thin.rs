//! Thin parts: the wing (0.02 thick, 2 x 4 wide) painted red from above and blue from below,
//! with normal-tagged samples (the paper's section 5.3) and without; lookups at random points
//! of each side count how many read the other side's paint.

use glam::Vec3;
use octex::paint::{Brush, BrushColor, Camera, Session, Settings, Stroke};
use octex::{mesh, ChannelDesc, Octex, PackedOctex, Surface};
use octex_render::{OctexTexturing, RenderMesh};

use crate::report::{Figure, Section, Table};
use crate::{render_to, Ctx, DemoError, Rng};

/// A hard brush swept in rows over the whole view.
fn cover(w: f32, h: f32, color: [f32; 3]) -> Stroke {
    Stroke::covering(Brush { color: BrushColor::Rgb(color), radius: h / 12.0, hardness: 1.0, ..Brush::default() }, w, h)
}

/// Points on the faces that look straight up (`up`) or down, with their face normals.
fn side_points(m: &octex::Mesh, up: bool, n: usize, rng: &mut Rng) -> Vec<(Vec3, Vec3)> {
    let faces: Vec<usize> = (0..m.triangles.len())
        .filter(|&t| {
            let [a, b, c] = m.triangle(t);
            let nrm = (b - a).cross(c - a).normalize_or_zero();
            if up {
                nrm.y > 0.9
            } else {
                nrm.y < -0.9
            }
        })
        .collect();
    (0..n)
        .filter_map(|_| {
            let t = *faces.get((rng.next_u64() % faces.len().max(1) as u64) as usize)?;
            let [a, b, c] = m.triangle(t);
            let (mut u, mut v) = (rng.unit(), rng.unit());
            if u + v > 1.0 {
                (u, v) = (1.0 - u, 1.0 - v);
            }
            Some((a + (b - a) * u + (c - a) * v, (b - a).cross(c - a).normalize()))
        })
        .collect()
}

fn is_red(c: &[f32]) -> bool {
    c[0] > 0.5 && c[2] < 0.5
}
fn is_blue(c: &[f32]) -> bool {
    c[2] > 0.5 && c[0] < 0.5
}

pub(crate) fn run(ctx: &Ctx<'_>) -> Result<Section, DemoError> {
    let m = mesh::builtin("wing")?;
    let surface = Surface::new(&m);
    let rm = RenderMesh::from_mesh(&m)?;
    let b = m.bounds();
    let (w, h) = if ctx.quick { (480, 360) } else { (960, 720) };
    let above = Camera::framing(b.center(), b.extent().length() * 0.5, Vec3::new(0.15, 1.0, 0.1), w, h);
    let below = Camera::framing(b.center(), b.extent().length() * 0.5, Vec3::new(0.15, -1.0, 0.1), w, h);
    let mut rng = Rng::new(0x005e_ed0f_7b1f);
    let top = side_points(&m, true, 2000, &mut rng);
    let bottom = side_points(&m, false, 2000, &mut rng);
    let mut results = Vec::new();
    for (tags, threshold) in [("on", None), ("off", Some(180.0f32))] {
        let settings = Settings { normal_threshold_deg: threshold, ..Settings::default() };
        let tex = Octex::new(&surface, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])])?;
        let mut s = Session::with_undo_budget(tex, surface.clone(), 0);
        s.apply_stroke(&above, &cover(w as f32, h as f32, [0.9, 0.1, 0.1]), &settings)?;
        s.apply_stroke(&below, &cover(w as f32, h as f32, [0.1, 0.2, 0.9]), &settings)?;
        let tex = s.into_octex();
        let packed: PackedOctex = tex.pack();
        let wrong = |pts: &[(Vec3, Vec3)], other: fn(&[f32]) -> bool| {
            pts.iter().filter(|(p, n)| other(&packed.lookup(*p, Some(*n), 0)[..3])).count()
        };
        let own = |pts: &[(Vec3, Vec3)], mine: fn(&[f32]) -> bool| {
            pts.iter().filter(|(p, n)| mine(&packed.lookup(*p, Some(*n), 0)[..3])).count()
        };
        let top_wrong = wrong(&top, is_blue);
        let bottom_wrong = wrong(&bottom, is_red);
        let top_own = own(&top, is_red);
        let bottom_own = own(&bottom, is_blue);
        let textured = OctexTexturing::new(&packed);
        render_to(ctx, &format!("thin-above-tags-{tags}.png"), &rm, &above, &textured)?;
        render_to(ctx, &format!("thin-below-tags-{tags}.png"), &rm, &below, &textured)?;
        results.push((tags, top_wrong, bottom_wrong, top_own, bottom_own, tex.stats().extra_samples));
    }
    let mut s = Section::new("thin", "Thin parts: the wing, painted on both sides");
    s.text.push(format!(
        "The built-in wing is 0.02 thick and 2 x 4 wide. A hard brush covers it red from above, then blue from \
         below. With normal-tagged samples (the paper's section 5.3, on by default) a cell that holds both sides \
         keeps one sample per side; with them off (a normal threshold of 180 degrees) both sides share one \
         sample, so the second colour wins on both. {} and {} random points of the top and bottom faces are \
         looked up with their face normals.",
        top.len(),
        bottom.len()
    ));
    let mut t = Table::new("Lookups on each side of the wing", &["", "normal tags on", "normal tags off"]);
    let (a, o) = (&results[0], &results[1]);
    t.row("top points reading the bottom's blue", &[a.1 as f64, o.1 as f64])
        .row("bottom points reading the top's red", &[a.2 as f64, o.2 as f64])
        .row("top points reading their own red", &[a.3 as f64, o.3 as f64])
        .row("bottom points reading their own blue", &[a.4 as f64, o.4 as f64])
        .row("normal-tagged extra samples", &[a.5 as f64, o.5 as f64]);
    s.tables.push(t);
    for tags in ["on", "off"] {
        for (side, what) in [("above", "from above"), ("below", "from below")] {
            s.figures.push(Figure {
                file: format!("thin-{side}-tags-{tags}.png"),
                caption: format!("The wing {what}, normal tags {tags}"),
            });
        }
    }
    Ok(s)
}
