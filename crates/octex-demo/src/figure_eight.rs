//! The paper's figures 2 and 10: the figure eight painted by a script (stripes, dots, a
//! signature), rendered from the painted view and from another, and its cells (figure 7).

use std::time::Instant;

use glam::Vec3;
use octex::paint::script::View;
use octex::paint::{Brush, BrushColor, Script, Settings, Stroke};
use octex::{ChannelDesc, Octex, Surface};
use octex_render::{CellView, OctexTexturing, RenderMesh};

use crate::report::{Figure, Section, Table};
use crate::{render_to, write_atomic, Ctx, DemoError};

fn brush(color: [f32; 3], radius: f32, hardness: f32) -> Brush {
    Brush { color: BrushColor::Rgb(color), radius, hardness, ..Brush::default() }
}

/// The script: horizontal stripes, a grid of dots and a looping signature, in pixels of a
/// `w` x `h` view.
pub(crate) fn strokes(w: f32, h: f32) -> Vec<Stroke> {
    let mut out = Vec::new();
    for k in 0..5 {
        let y = h * (0.30 + 0.1 * k as f32);
        let colour = if k % 2 == 0 { [0.85, 0.12, 0.1] } else { [0.95, 0.75, 0.1] };
        out.push(Stroke::new(brush(colour, h * 0.018, 0.9), &[[w * 0.05, y], [w * 0.5, y + h * 0.02], [w * 0.95, y]]));
    }
    for i in 0..9 {
        for j in 0..3 {
            let p = [w * (0.12 + 0.095 * i as f32), h * (0.26 + 0.1 * j as f32) + h * 0.05];
            out.push(Stroke::new(brush([0.1, 0.25, 0.8], h * 0.012, 0.6), &[p]));
        }
    }
    // A prolate cycloid: loops like handwriting.
    let pts: Vec<[f32; 2]> = (0..=160)
        .map(|i| {
            let t = i as f32 / 160.0 * 6.0 * std::f32::consts::TAU;
            let (a, b) = (w * 0.012, w * 0.03);
            [w * 0.2 + a * t - b * t.sin(), h * 0.62 - b * t.cos() * 0.8]
        })
        .collect();
    out.push(Stroke::new(brush([0.05, 0.05, 0.08], h * 0.006, 1.0), &pts));
    out
}

pub(crate) fn run(ctx: &Ctx<'_>) -> Result<Section, DemoError> {
    let mesh = octex::mesh::builtin("figure-eight")?;
    let surface = Surface::new(&mesh);
    let rm = RenderMesh::from_mesh(&mesh)?;
    let (w, h) = if ctx.quick { (480, 360) } else { (1024, 768) };
    let camera = octex_render::camera::frame_bounds(&rm.bounds(), w, h);
    let script =
        Script { views: vec![View { camera, strokes: strokes(w as f32, h as f32) }], settings: Settings::default() };
    let script_json =
        serde_json::to_string_pretty(&script).map_err(|e| octex::Error::InvalidParameter(e.to_string()))?;
    write_atomic(&ctx.out.join("figure-eight.json"), script_json.as_bytes())?;

    let mut tex = Octex::new(&surface, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])])?;
    let t0 = Instant::now();
    script.paint(&mut tex, surface)?;
    let paint_s = t0.elapsed().as_secs_f64();
    let bytes = octex::io::to_bytes(&tex)?;
    write_atomic(&ctx.out.join("figure-eight.otx"), &bytes)?;
    let stats = tex.stats();
    let packed = tex.pack();

    let textured = OctexTexturing::new(&packed);
    let (_, render_s) = render_to(ctx, "figure-eight.png", &rm, &camera, &textured)?;
    // The same paint from above and to one side: it lives on the surface, not in the view.
    let b = rm.bounds();
    let mut side = camera;
    let offset = side.eye - b.center();
    side.eye = b.center() + Vec3::new(offset.length() * 0.6, offset.length() * 0.55, offset.length() * 0.6);
    render_to(ctx, "figure-eight-side.png", &rm, &side, &textured)?;
    let cells = CellView::new(&tex);
    render_to(ctx, "figure-eight-cells.png", &rm, &camera, &cells)?;

    let mut s = Section::new("figure_eight", "Figures 2 and 10: the figure eight, painted by a script");
    s.text.push(format!(
        "{} strokes (five stripes, a grid of 27 dots, a signature) painted through one {w}x{h} view by the \
         paint engine, as `octex paint builtin:figure-eight figure-eight.otx --script figure-eight.json` \
         replays them; rendered at 4 samples per pixel from the painted view and from another. The cells view \
         (paper figure 7) gives every leaf its own colour: cells are small only where paint changes.",
        script.stroke_count()
    ));
    let mut t = Table::new("The painted figure eight", &["", "value"]);
    t.row("strokes", &[script.stroke_count() as f64])
        .row("nodes", &[stats.nodes as f64])
        .row("leaves", &[stats.leaves as f64])
        .row("deepest level", &[stats.max_depth as f64])
        .row("normal-tagged extra samples", &[stats.extra_samples as f64])
        .row("painting, seconds", &[paint_s])
        .row("render, seconds", &[render_s])
        .row(".otx bytes", &[bytes.len() as f64]);
    s.tables.push(t);
    s.figures.push(Figure { file: "figure-eight.png".into(), caption: "The painted view (figure 10)".into() });
    s.figures.push(Figure { file: "figure-eight-side.png".into(), caption: "Another view of the same octex".into() });
    s.figures.push(Figure {
        file: "figure-eight-cells.png".into(),
        caption: "The cells: one colour per leaf (figure 7)".into(),
    });
    Ok(s)
}
