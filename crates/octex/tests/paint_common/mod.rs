//! Helpers shared by the paint integration tests.
#![allow(dead_code)]

use glam::Vec3;
use octex::paint::{apply_stroke, Brush, BrushColor, Camera, ProjectedSurface, Settings, Stroke, StrokeReport};
use octex::{mesh, Aabb, ChannelDesc, NodeId, Octex, Surface};

pub const WHITE: [f32; 4] = [1.0, 1.0, 1.0, 1.0];
pub const RED: [f32; 4] = [1.0, 0.0, 0.0, 1.0];
pub const BLUE: [f32; 4] = [0.0, 0.0, 1.0, 1.0];

pub fn white(model: &str) -> (mesh::Mesh, Surface, Octex) {
    let m = mesh::builtin(model).unwrap();
    let s = Surface::new(&m);
    let t = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])]).unwrap();
    (m, s, t)
}

pub fn hard(color: [f32; 3], radius: f32) -> Brush {
    Brush { color: BrushColor::Rgb(color), radius, hardness: 1.0, ..Brush::default() }
}

pub fn paint(tex: &mut Octex, s: &Surface, cam: &Camera, brush: Brush, points: &[[f32; 2]]) -> StrokeReport {
    paint_with(tex, s, cam, brush, points, &Settings::default())
}

pub fn paint_with(
    tex: &mut Octex,
    s: &Surface,
    cam: &Camera,
    brush: Brush,
    points: &[[f32; 2]],
    settings: &Settings,
) -> StrokeReport {
    let proj = ProjectedSurface::new(s, cam);
    let r = apply_stroke(tex, s, &proj, &Stroke::new(brush, points), settings).unwrap();
    if let Err(e) = tex.validate() {
        panic!("invalid tree after a stroke: {e:?}");
    }
    r
}

/// Every live node with its cell, depth-first.
pub fn nodes(tex: &Octex) -> Vec<(NodeId, Aabb)> {
    let mut out = Vec::new();
    let mut stack = vec![(Octex::ROOT, tex.root_cell())];
    while let Some((n, c)) = stack.pop() {
        out.push((n, c));
        for (o, k) in tex.children(n) {
            stack.push((k, c.octant(o)));
        }
    }
    out
}

pub fn close(a: [f32; 4], b: [f32; 4], tol: f32) -> bool {
    a.iter().zip(b.iter()).take(3).all(|(x, y)| (x - y).abs() <= tol)
}

/// Triangle centroids and face normals of a mesh.
pub fn centroids(m: &mesh::Mesh) -> Vec<(Vec3, Vec3)> {
    (0..m.triangles.len())
        .filter_map(|t| {
            let [a, b, c] = m.triangle(t);
            let n = (b - a).cross(c - a).try_normalize()?;
            Some(((a + b + c) / 3.0, n))
        })
        .collect()
}
