//! Built-in procedural models, usable wherever a command takes a MODEL as `builtin:NAME`.
//!
//! ```
//! let m = octex::mesh::builtin("square").unwrap();
//! assert_eq!(m.triangles.len(), 2);
//! assert!(octex::mesh::load_model("builtin:nothing").is_err());
//! ```

use std::collections::HashMap;
use std::f32::consts::{PI, TAU};
use std::path::Path;

use glam::{Vec2, Vec3};

use super::{Material, Mesh};
use crate::error::{Error, Result};

/// The built-in models: `(name, one-line description)`, in the order `octex models` lists
/// them.
pub const BUILTIN_MODELS: &[(&str, &str)] = &[
    ("figure-eight", "closed genus-2 surface (the paper's figure 10), ~19k triangles"),
    ("sphere", "UV sphere of radius 1 with texture coordinates"),
    ("cylinder", "capped cylinder along +y, height 4 (y in -2..2), radius 0.5, 128 rings, with UVs"),
    ("wing", "thin closed airfoil plate: chord 2 (x), span 4 (z), 0.02 thick (y)"),
    ("square", "the unit square [0,1]x[0,1] at z = 0, normal +z, UVs = (x, y)"),
    ("teapot", "the Utah teapot (32 Bezier patches, 8x8 quads each), y up"),
];

/// Builds a built-in model by name (see [`BUILTIN_MODELS`]).
///
/// # Errors
/// [`Error::InvalidParameter`] for an unknown name; the message lists the valid ones.
pub fn builtin(name: &str) -> Result<Mesh> {
    let mut m = match name {
        "figure-eight" => figure_eight(),
        "sphere" => sphere(64, 32),
        "cylinder" => cylinder(64, 128),
        "wing" => wing(),
        "square" => square(),
        "teapot" => super::bezier::teapot(8),
        _ => {
            let names: Vec<&str> = BUILTIN_MODELS.iter().map(|m| m.0).collect();
            return Err(Error::InvalidParameter(format!(
                "unknown built-in model {name:?} (built-in models: {})",
                names.join(", ")
            )));
        }
    };
    m.name = name.to_string();
    if m.materials.is_empty() {
        m.materials.push(Material { name: "default".into(), ..Material::default() });
    }
    Ok(m)
}

/// Loads a model from a spec: `builtin:NAME` for a built-in model, anything else is a mesh
/// file path (see [`super::load`]).
///
/// # Errors
/// Those of [`builtin`] and [`super::load`].
pub fn load_model(spec: &str) -> Result<Mesh> {
    match spec.strip_prefix("builtin:") {
        Some(name) => builtin(name),
        None => super::load(Path::new(spec)),
    }
}

/// The unit square [0,1]^2 at z = 0.
fn square() -> Mesh {
    let positions = vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
    let uvs = positions.iter().map(|p| p.truncate()).collect();
    Mesh {
        positions,
        normals: vec![Vec3::Z; 4],
        uvs: Some(uvs),
        triangles: vec![[0, 1, 2], [0, 2, 3]],
        polygons: vec![vec![0, 1, 2, 3]],
        ..Mesh::default()
    }
}

/// A grid of `(cols + 1) x (rows + 1)` vertices from `f(u, v) -> (position, normal)`, with
/// quads split into triangles counter-clockwise seen from the normal side (u to the right,
/// v up). Returns the index of the first vertex.
fn grid(m: &mut Mesh, cols: usize, rows: usize, f: impl Fn(f32, f32) -> (Vec3, Vec3)) -> u32 {
    let base = m.positions.len() as u32;
    let uvs = m.uvs.get_or_insert_with(Vec::new);
    for j in 0..=rows {
        for i in 0..=cols {
            let (u, v) = (i as f32 / cols as f32, j as f32 / rows as f32);
            let (p, n) = f(u, v);
            m.positions.push(p);
            m.normals.push(n);
            uvs.push(Vec2::new(u, v));
        }
    }
    let at = |i: usize, j: usize| base + (j * (cols + 1) + i) as u32;
    for j in 0..rows {
        for i in 0..cols {
            let q = [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)];
            m.triangles.push([q[0], q[1], q[2]]);
            m.triangles.push([q[0], q[2], q[3]]);
            m.polygons.push(q.to_vec());
        }
    }
    base
}

/// UV sphere of radius 1: `seg` around (u), `rings` pole to pole (v from the south pole).
/// The seam column is duplicated so UVs wrap cleanly.
fn sphere(seg: usize, rings: usize) -> Mesh {
    let mut m = Mesh::default();
    grid(&mut m, seg, rings, |u, v| {
        let (phi, theta) = (u * TAU, v * PI);
        // v = 0 at the south pole (-y); u around y, counter-clockwise seen from +y is
        // clockwise seen from outside, so run phi backwards for outward-facing triangles.
        let p = Vec3::new(theta.sin() * phi.cos(), -theta.cos(), -theta.sin() * phi.sin());
        (p, p)
    });
    drop_degenerate(&mut m);
    m
}

/// Capped cylinder along +y, y in -2..2, radius 0.5.
fn cylinder(seg: usize, rings: usize) -> Mesh {
    let (r, h) = (0.5, 4.0);
    let mut m = Mesh::default();
    grid(&mut m, seg, rings, |u, v| {
        let phi = -u * TAU;
        let n = Vec3::new(phi.cos(), 0.0, phi.sin());
        (n * r + Vec3::Y * (v * h - h / 2.0), n)
    });
    // Caps: a centre vertex and a ring with their own normals (sharp rim).
    for (y, up) in [(h / 2.0, true), (-h / 2.0, false)] {
        let n = if up { Vec3::Y } else { Vec3::NEG_Y };
        let c = m.positions.len() as u32;
        m.positions.push(Vec3::new(0.0, y, 0.0));
        m.normals.push(n);
        let uvs = m.uvs.as_mut().expect("grid made uvs");
        uvs.push(Vec2::splat(0.5));
        for i in 0..seg {
            let phi = -(i as f32) / seg as f32 * TAU;
            let p = Vec3::new(phi.cos() * r, y, phi.sin() * r);
            m.positions.push(p);
            m.normals.push(n);
            uvs.push(Vec2::new(0.5 + p.x, 0.5 + p.z));
        }
        for i in 0..seg as u32 {
            let (a, b) = (c + 1 + i, c + 1 + (i + 1) % seg as u32);
            // (a - c) x (b - c) points to +y as phi decreases.
            let t = if up { [c, a, b] } else { [c, b, a] };
            m.triangles.push(t);
            m.polygons.push(t.to_vec());
        }
    }
    m
}

/// A thin, closed airfoil-like plate: chord 2 along x (leading edge at x = -1), span 4 along
/// z (-2..2), symmetric thickness profile at most 0.02 along y; tips capped.
fn wing() -> Mesh {
    const CHORD: usize = 96;
    const SPAN: usize = 48;
    const MAX_T: f32 = 0.02;
    // NACA 00xx half-thickness at x in 0..1 (closed trailing edge), scaled to MAX_T total.
    let half = |x: f32| {
        let t = 0.2969 * x.sqrt() - 0.1260 * x - 0.3516 * x * x + 0.2843 * x.powi(3) - 0.1036 * x.powi(4);
        (t / 0.1) * (MAX_T / 2.0)
    };
    // Profile loop: cosine-spaced chord stations, top from trailing edge to leading edge,
    // then bottom back (counter-clockwise seen from +z).
    let xs: Vec<f32> = (0..=CHORD).map(|i| 0.5 - 0.5 * (PI * i as f32 / CHORD as f32).cos()).collect();
    let mut prof: Vec<Vec2> = Vec::new();
    for &x in xs.iter().rev() {
        prof.push(Vec2::new(2.0 * x - 1.0, half(x)));
    }
    for &x in xs.iter().skip(1).take(CHORD - 1) {
        prof.push(Vec2::new(2.0 * x - 1.0, -half(x)));
    }
    let n = prof.len();
    let mut m = Mesh::default();
    let mut uvs = Vec::new();
    for j in 0..=SPAN {
        let z = -2.0 + 4.0 * j as f32 / SPAN as f32;
        for p in &prof {
            m.positions.push(Vec3::new(p.x, p.y, z));
            uvs.push(Vec2::new((p.x + 1.0) / 2.0 * 0.5 + if p.y < 0.0 { 0.5 } else { 0.0 }, j as f32 / SPAN as f32));
        }
    }
    for j in 0..SPAN {
        for i in 0..n {
            let a = (j * n + i) as u32;
            let b = (j * n + (i + 1) % n) as u32;
            let (c, d) = (b + n as u32, a + n as u32);
            // The profile is counter-clockwise seen from +z, so its outward side is to the
            // right of its direction t, and (b - a) x (c - a) = t x z points out.
            m.triangles.push([a, b, c]);
            m.triangles.push([a, c, d]);
        }
    }
    m.compute_normals();
    // Tip caps with their own vertices and normals (z = -2 faces -z, z = 2 faces +z).
    for (j, nz) in [(0usize, -1.0f32), (SPAN, 1.0)] {
        let base = m.positions.len() as u32;
        for i in 0..n {
            let p = m.positions[j * n + i];
            m.positions.push(p);
            m.normals.push(Vec3::new(0.0, 0.0, nz));
            uvs.push(uvs[j * n + i]);
        }
        // Fan around the loop, from the trailing-edge vertex (the profile is convex).
        for i in 1..n as u32 - 1 {
            m.triangles.push(if nz > 0.0 { [base, base + i, base + i + 1] } else { [base, base + i + 1, base + i] });
        }
    }
    m.uvs = Some(uvs);
    m
}

/// Removes triangles with a repeated vertex position (sphere poles), keeping vertices.
fn drop_degenerate(m: &mut Mesh) {
    let pos = &m.positions;
    m.triangles.retain(|t| {
        let [a, b, c] = t.map(|i| pos[i as usize]);
        a.distance_squared(b) > 1e-14 && b.distance_squared(c) > 1e-14 && a.distance_squared(c) > 1e-14
    });
    m.polygons.clear();
}

/// The implicit genus-2 surface `(x^4 - x^2 + y^2)^2 + z^2 / 4 = 0.01`: a thickened
/// figure-eight (lemniscate of Gerono) curve, polygonized with marching tetrahedra on a
/// regular grid (watertight: edge vertices are shared), vertices projected onto the surface,
/// normals from the analytic gradient.
fn figure_eight() -> Mesh {
    const H: f32 = 0.05; // grid step: trades triangle count (~19k) against smoothness
    let f = |p: Vec3| {
        let g = p.x.powi(4) - p.x * p.x + p.y * p.y;
        g * g + 0.25 * p.z * p.z - 0.01
    };
    let grad = |p: Vec3| {
        let g = p.x.powi(4) - p.x * p.x + p.y * p.y;
        Vec3::new(2.0 * g * (4.0 * p.x.powi(3) - 2.0 * p.x), 4.0 * g * p.y, 0.5 * p.z)
    };
    // Odd offsets keep grid points off the surface's symmetry planes (no exact zeros).
    let lo = Vec3::new(-1.1513, -0.7037, -0.3021);
    let dims = [(2.3 / H) as usize + 1, (1.4 / H) as usize + 1, (0.6 / H) as usize + 1];
    let idx = |i: usize, j: usize, k: usize| (k * (dims[1] + 1) + j) * (dims[0] + 1) + i;
    let gp = |i: usize, j: usize, k: usize| lo + Vec3::new(i as f32, j as f32, k as f32) * H;
    let mut vals = vec![0f32; (dims[0] + 1) * (dims[1] + 1) * (dims[2] + 1)];
    for k in 0..=dims[2] {
        for j in 0..=dims[1] {
            for i in 0..=dims[0] {
                let v = f(gp(i, j, k));
                // Never exactly zero: keeps every crossing strictly inside an edge.
                vals[idx(i, j, k)] = if v == 0.0 { 1e-12 } else { v };
            }
        }
    }
    // Cube corners (bit 0: +x, bit 1: +y, bit 2: +z) and the six tetrahedra around the 0-7
    // diagonal: the split is the same in every cube, so shared faces match.
    const TETS: [[usize; 4]; 6] = [[0, 1, 3, 7], [0, 3, 2, 7], [0, 2, 6, 7], [0, 6, 4, 7], [0, 4, 5, 7], [0, 5, 1, 7]];
    let mut m = Mesh::default();
    let mut edge_vertex: HashMap<(usize, usize), u32> = HashMap::new();
    let mut vertex = |m: &mut Mesh, a: usize, b: usize, pa: Vec3, pb: Vec3, fa: f32, fb: f32| -> u32 {
        let key = if a < b { (a, b) } else { (b, a) };
        *edge_vertex.entry(key).or_insert_with(|| {
            let mut p = pa + (pb - pa) * (fa / (fa - fb));
            // Two Newton steps onto the surface along the gradient, kept on the segment's
            // neighbourhood.
            for _ in 0..2 {
                let g = grad(p);
                let gg = g.length_squared();
                if gg > 1e-12 {
                    let step = g * (f(p) / gg);
                    if step.length() < H {
                        p -= step;
                    }
                }
            }
            m.positions.push(p);
            m.normals.push(grad(p).try_normalize().unwrap_or(Vec3::Z));
            m.positions.len() as u32 - 1
        })
    };
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let corner = |c: usize| (i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1));
                let cid: [usize; 8] = std::array::from_fn(|c| {
                    let (a, b, d) = corner(c);
                    idx(a, b, d)
                });
                let inside = cid.map(|c| vals[c] < 0.0);
                if inside.iter().all(|&x| x) || inside.iter().all(|&x| !x) {
                    continue;
                }
                for tet in TETS {
                    let ins: Vec<usize> = tet.iter().copied().filter(|&c| inside[c]).collect();
                    let outs: Vec<usize> = tet.iter().copied().filter(|&c| !inside[c]).collect();
                    if ins.is_empty() || outs.is_empty() {
                        continue;
                    }
                    let p = |c: usize| {
                        let (a, b, d) = corner(c);
                        gp(a, b, d)
                    };
                    let mut v =
                        |a: usize, b: usize| vertex(&mut m, cid[a], cid[b], p(a), p(b), vals[cid[a]], vals[cid[b]]);
                    // Orientation from the signs of determinants of grid corners (exact on a
                    // grid), not from the crossing points, which may nearly coincide.
                    let det = |a: usize, b: usize, c: usize, o: usize| {
                        let o = p(o);
                        (p(a) - o).dot((p(b) - o).cross(p(c) - o))
                    };
                    let mut out: Vec<[u32; 3]> = Vec::with_capacity(2);
                    let mut emit = |t: [u32; 3], flip: bool| {
                        out.push(if flip { [t[0], t[2], t[1]] } else { t });
                    };
                    match (ins.len(), outs.len()) {
                        (1, 3) => {
                            let (i, o) = (ins[0], &outs);
                            let t = [v(i, o[0]), v(i, o[1]), v(i, o[2])];
                            emit(t, det(o[0], o[1], o[2], i) < 0.0);
                        }
                        (3, 1) => {
                            let (i, o) = (&ins, outs[0]);
                            let t = [v(i[0], o), v(i[1], o), v(i[2], o)];
                            emit(t, det(i[0], i[1], i[2], o) > 0.0);
                        }
                        _ => {
                            // Two in, two out: a quad through the four crossing edges.
                            let (i, o) = (&ins, &outs);
                            let q = [v(i[0], o[0]), v(i[0], o[1]), v(i[1], o[1]), v(i[1], o[0])];
                            let flip = det(o[0], o[1], i[1], i[0]) < 0.0;
                            emit([q[0], q[1], q[2]], flip);
                            emit([q[0], q[2], q[3]], flip);
                        }
                    }
                    m.triangles.extend(out);
                }
            }
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every undirected edge is shared by exactly two triangles, in opposite directions.
    fn closed_and_oriented(m: &Mesh) -> bool {
        let mut e: HashMap<(u32, u32), i32> = HashMap::new();
        for t in &m.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *e.entry((a.min(b), a.max(b))).or_default() += if a < b { 1 } else { -1 } * 100 + 1;
            }
        }
        e.values().all(|&v| v == 2)
    }

    fn signed_volume(m: &Mesh) -> f32 {
        (0..m.triangles.len())
            .map(|t| {
                let [a, b, c] = m.triangle(t);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    #[test]
    fn figure_eight_is_closed_oriented_genus_two() {
        let m = builtin("figure-eight").unwrap();
        assert!((10_000..=30_000).contains(&m.triangles.len()), "{}", m.triangles.len());
        assert!(closed_and_oriented(&m));
        // Euler characteristic V - E + F = 2 - 2g = -2 for genus 2.
        let e = m.triangles.len() * 3 / 2;
        let chi = m.positions.len() as i64 - e as i64 + m.triangles.len() as i64;
        assert_eq!(chi, -2);
        assert!(signed_volume(&m) > 0.0, "outward orientation");
        // Normals agree with the faces (but for a few slivers of marching tetrahedra).
        let bad = (0..m.triangles.len())
            .filter(|&t| {
                let [a, b, c] = m.triangle(t);
                let fnrm = (b - a).cross(c - a);
                let n = m.normals[m.triangles[t][0] as usize];
                fnrm.dot(n) <= 0.0 && fnrm.length() > 1e-7
            })
            .count();
        assert!(bad * 1000 < m.triangles.len(), "{bad} faces disagree with their normals");
    }

    #[test]
    fn sphere_is_unit_with_outward_faces_and_uvs() {
        let m = builtin("sphere").unwrap();
        assert!(m.positions.iter().all(|p| (p.length() - 1.0).abs() < 1e-5));
        assert!(m.uvs.as_ref().unwrap().len() == m.positions.len());
        for t in 0..m.triangles.len() {
            let [a, b, c] = m.triangle(t);
            assert!((b - a).cross(c - a).dot(a + b + c) > 0.0, "triangle {t} faces in");
        }
        assert!((m.area() - 4.0 * PI).abs() < 0.05);
    }

    #[test]
    fn cylinder_is_capped_along_y_with_outward_faces() {
        let m = builtin("cylinder").unwrap();
        let b = m.bounds();
        assert!((b.min - Vec3::new(-0.5, -2.0, -0.5)).length() < 1e-4);
        assert!((b.max - Vec3::new(0.5, 2.0, 0.5)).length() < 1e-4);
        let want = 2.0 * PI * 0.5 * 4.0 + 2.0 * PI * 0.25;
        assert!((m.area() - want).abs() < 0.05 * want);
        assert!((signed_volume(&m) - PI * 0.25 * 4.0).abs() < 0.01 * PI);
        assert!(m.triangles.len() > 128 * 64);
    }

    #[test]
    fn wing_is_thin_closed_and_faces_up_and_down() {
        let m = builtin("wing").unwrap();
        let b = m.bounds();
        assert!((b.extent().x - 2.0).abs() < 1e-3 && (b.extent().z - 4.0).abs() < 1e-3);
        assert!(b.extent().y <= 0.0201 && b.extent().y > 0.015, "{:?}", b.extent());
        assert!(signed_volume(&m) > 0.0);
        // Away from the edges the normals point straight up on top and down below.
        for (p, n) in m.positions.iter().zip(&m.normals) {
            if p.x.abs() < 0.5 && p.z.abs() < 1.9 {
                if p.y > 0.0 {
                    assert!(n.y > 0.99, "{p} {n}");
                } else {
                    assert!(n.y < -0.99, "{p} {n}");
                }
            }
        }
    }

    #[test]
    fn square_is_the_unit_square() {
        let m = builtin("square").unwrap();
        assert_eq!(m.positions.len(), 4);
        assert!((m.area() - 1.0).abs() < 1e-6);
        assert_eq!(m.uvs.as_ref().unwrap()[2], Vec2::new(1.0, 1.0));
        let [a, b, c] = m.triangle(0);
        assert!((b - a).cross(c - a).z > 0.0);
    }

    #[test]
    fn every_listed_model_builds_and_unknown_names_list_them() {
        for (name, _) in BUILTIN_MODELS {
            let m = load_model(&format!("builtin:{name}")).unwrap();
            assert_eq!(m.normals.len(), m.positions.len(), "{name}");
            assert!(!m.triangles.is_empty(), "{name}");
            assert!(!m.materials.is_empty(), "{name}");
        }
        let e = builtin("torus").unwrap_err().to_string();
        assert!(e.contains("torus") && e.contains("figure-eight") && e.contains("square"), "{e}");
    }
}
