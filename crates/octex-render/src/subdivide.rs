//! Render-time subdivision: Catmull-Clark (quads and polygons) and Loop (triangles).
//!
//! The posed and the reference positions are subdivided together, with the same stencils,
//! so lookups use the subdivided *reference* surface (the octex is indexed by it) while the
//! camera sees the subdivided *posed* surface. Loaders split vertices where UVs or normals
//! are discontinuous; positions are therefore welded (by exact reference position) before
//! subdivision, so those seams do not open into cracks, while UVs are subdivided on the
//! unwelded faces (seams act as boundaries of the UV layout, as face-varying data does).

use std::collections::HashMap;

use glam::{Vec2, Vec3};
use octex::{Error, Result};

use crate::scene::RenderMesh;

/// The most triangles a subdivided mesh may have (bounds memory: about 200 bytes each
/// through the renderer).
pub const MAX_SUBDIVIDED_TRIANGLES: usize = 16_000_000;

/// Which subdivision rules to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scheme {
    /// Catmull-Clark: any polygons in, quads out.
    CatmullClark,
    /// Loop: triangles in, triangles out.
    Loop,
}

impl Scheme {
    /// Catmull-Clark when the mesh has non-triangular faces, Loop otherwise.
    pub fn for_mesh(mesh: &RenderMesh) -> Scheme {
        if mesh.polygons.iter().any(|f| f.len() != 3) {
            Scheme::CatmullClark
        } else {
            Scheme::Loop
        }
    }
}

/// Vertex data with `k` floats per vertex, all subdivided by the same stencils.
struct Data {
    k: usize,
    v: Vec<f32>,
}

impl Data {
    fn get(&self, i: u32) -> &[f32] {
        &self.v[i as usize * self.k..(i as usize + 1) * self.k]
    }
}

/// Accumulates weighted vertices into a new data array.
struct Out {
    k: usize,
    v: Vec<f32>,
}

impl Out {
    fn with_capacity(k: usize, n: usize) -> Out {
        Out { k, v: Vec::with_capacity(k * n) }
    }
    fn push(&mut self, terms: &[(f32, &[f32])]) {
        let start = self.v.len();
        self.v.resize(start + self.k, 0.0);
        for (w, x) in terms {
            for c in 0..self.k {
                self.v[start + c] += w * x[c];
            }
        }
    }
    fn push_avg(&mut self, d: &Data, ids: &[u32]) {
        let start = self.v.len();
        self.v.resize(start + self.k, 0.0);
        let w = 1.0 / ids.len().max(1) as f32;
        for &i in ids {
            let x = d.get(i);
            for c in 0..self.k {
                self.v[start + c] += w * x[c];
            }
        }
    }
}

/// Edge table of a polygon mesh.
struct Edges {
    ids: HashMap<(u32, u32), u32>,
    ends: Vec<(u32, u32)>,
    faces: Vec<Vec<u32>>,
}

fn edges_of(faces: &[Vec<u32>]) -> Edges {
    let mut e = Edges { ids: HashMap::new(), ends: Vec::new(), faces: Vec::new() };
    for (fi, f) in faces.iter().enumerate() {
        for k in 0..f.len() {
            let (a, b) = (f[k], f[(k + 1) % f.len()]);
            let key = (a.min(b), a.max(b));
            let id = *e.ids.entry(key).or_insert_with(|| {
                e.ends.push(key);
                e.faces.push(Vec::new());
                (e.ends.len() - 1) as u32
            });
            e.faces[id as usize].push(fi as u32);
        }
    }
    e
}

fn edge_id(e: &Edges, a: u32, b: u32) -> u32 {
    e.ids[&(a.min(b), a.max(b))]
}

/// One Catmull-Clark step: new data (vertex points, then edge points, then face points) and
/// the quads, corner `i` of face `f` giving quad `(v_i, e_i, f, e_{i-1})`.
fn catmull_clark_step(faces: &[Vec<u32>], d: &Data) -> (Vec<Vec<u32>>, Data) {
    let nv = d.v.len() / d.k;
    let e = edges_of(faces);
    let ne = e.ends.len();
    let nf = faces.len();
    let mut face_pts = Out::with_capacity(d.k, nf);
    for f in faces {
        face_pts.push_avg(d, f);
    }
    let fp = Data { k: d.k, v: face_pts.v };
    let mut out = Out::with_capacity(d.k, nv + ne + nf);
    // Vertex adjacency.
    let mut v_faces: Vec<Vec<u32>> = vec![Vec::new(); nv];
    for (fi, f) in faces.iter().enumerate() {
        for &v in f {
            v_faces[v as usize].push(fi as u32);
        }
    }
    let mut v_edges: Vec<Vec<u32>> = vec![Vec::new(); nv];
    for (ei, &(a, b)) in e.ends.iter().enumerate() {
        v_edges[a as usize].push(ei as u32);
        v_edges[b as usize].push(ei as u32);
    }
    for v in 0..nv {
        let x = d.get(v as u32);
        let edges = &v_edges[v];
        let boundary: Vec<u32> = edges.iter().copied().filter(|&ei| e.faces[ei as usize].len() != 2).collect();
        let n = edges.len();
        if n == 0 {
            out.push(&[(1.0, x)]);
        } else if boundary.is_empty() {
            // (F + 2R + (n - 3) V) / n, F the mean of face points, R of edge midpoints.
            let nf_v = v_faces[v].len().max(1) as f32;
            let mut terms: Vec<(f32, &[f32])> = Vec::with_capacity(1 + v_faces[v].len() + 2 * n);
            let nn = n as f32;
            terms.push(((nn - 3.0) / nn, x));
            for &f in &v_faces[v] {
                terms.push((1.0 / (nf_v * nn), fp.get(f)));
            }
            for &ei in edges {
                let (a, b) = e.ends[ei as usize];
                // 2R / n with R the mean of the n edge midpoints.
                terms.push((1.0 / (nn * nn), d.get(a)));
                terms.push((1.0 / (nn * nn), d.get(b)));
            }
            out.push(&terms);
        } else if boundary.len() == 2 {
            let other = |ei: u32| {
                let (a, b) = e.ends[ei as usize];
                if a as usize == v {
                    b
                } else {
                    a
                }
            };
            out.push(&[(0.75, x), (0.125, d.get(other(boundary[0]))), (0.125, d.get(other(boundary[1])))]);
        } else {
            // A corner or non-manifold vertex stays put.
            out.push(&[(1.0, x)]);
        }
    }
    for (ei, &(a, b)) in e.ends.iter().enumerate() {
        let fs = &e.faces[ei];
        if fs.len() == 2 {
            out.push(&[(0.25, d.get(a)), (0.25, d.get(b)), (0.25, fp.get(fs[0])), (0.25, fp.get(fs[1]))]);
        } else {
            out.push(&[(0.5, d.get(a)), (0.5, d.get(b))]);
        }
    }
    out.v.extend_from_slice(&fp.v);
    let mut quads = Vec::with_capacity(faces.iter().map(|f| f.len()).sum());
    for (fi, f) in faces.iter().enumerate() {
        let m = f.len();
        for i in 0..m {
            let prev = f[(i + m - 1) % m];
            let next = f[(i + 1) % m];
            quads.push(vec![
                f[i],
                (nv as u32) + edge_id(&e, f[i], next),
                (nv + ne) as u32 + fi as u32,
                (nv as u32) + edge_id(&e, prev, f[i]),
            ]);
        }
    }
    (quads, Data { k: d.k, v: out.v })
}

/// One Loop step on triangles: new data (vertex points, then edge points) and triangles,
/// four per input triangle in a fixed order.
fn loop_step(faces: &[Vec<u32>], d: &Data) -> (Vec<Vec<u32>>, Data) {
    let nv = d.v.len() / d.k;
    let e = edges_of(faces);
    let mut out = Out::with_capacity(d.k, nv + e.ends.len());
    let mut nbrs: Vec<Vec<u32>> = vec![Vec::new(); nv];
    let mut boundary_nbrs: Vec<Vec<u32>> = vec![Vec::new(); nv];
    for (ei, &(a, b)) in e.ends.iter().enumerate() {
        nbrs[a as usize].push(b);
        nbrs[b as usize].push(a);
        if e.faces[ei].len() != 2 {
            boundary_nbrs[a as usize].push(b);
            boundary_nbrs[b as usize].push(a);
        }
    }
    for v in 0..nv {
        let x = d.get(v as u32);
        let n = nbrs[v].len();
        if n == 0 {
            out.push(&[(1.0, x)]);
        } else if boundary_nbrs[v].is_empty() {
            let nn = n as f32;
            let beta = if n == 3 { 3.0 / 16.0 } else { 3.0 / (8.0 * nn) };
            let mut terms: Vec<(f32, &[f32])> = vec![(1.0 - nn * beta, x)];
            for &u in &nbrs[v] {
                terms.push((beta, d.get(u)));
            }
            out.push(&terms);
        } else if boundary_nbrs[v].len() == 2 {
            out.push(&[(0.75, x), (0.125, d.get(boundary_nbrs[v][0])), (0.125, d.get(boundary_nbrs[v][1]))]);
        } else {
            out.push(&[(1.0, x)]);
        }
    }
    for (ei, &(a, b)) in e.ends.iter().enumerate() {
        let fs = &e.faces[ei];
        if fs.len() == 2 {
            let opp = |f: u32| faces[f as usize].iter().copied().find(|&i| i != a && i != b).unwrap_or(a);
            out.push(&[(0.375, d.get(a)), (0.375, d.get(b)), (0.125, d.get(opp(fs[0]))), (0.125, d.get(opp(fs[1])))]);
        } else {
            out.push(&[(0.5, d.get(a)), (0.5, d.get(b))]);
        }
    }
    let mut tris = Vec::with_capacity(faces.len() * 4);
    for f in faces {
        let (a, b, c) = (f[0], f[1], f[2]);
        let ab = nv as u32 + edge_id(&e, a, b);
        let bc = nv as u32 + edge_id(&e, b, c);
        let ca = nv as u32 + edge_id(&e, c, a);
        tris.push(vec![a, ab, ca]);
        tris.push(vec![b, bc, ab]);
        tris.push(vec![c, ca, bc]);
        tris.push(vec![ab, bc, ca]);
    }
    (tris, Data { k: d.k, v: out.v })
}

/// Subdivides `mesh` `levels` times with `scheme` (Loop triangulates polygons first). Normals
/// are recomputed from the subdivided posed and reference surfaces.
///
/// # Errors
/// [`Error::Limits`] when the result would exceed [`MAX_SUBDIVIDED_TRIANGLES`].
pub fn subdivide(mesh: &RenderMesh, scheme: Scheme, levels: u32) -> Result<RenderMesh> {
    if levels == 0 {
        return Ok(mesh.clone());
    }
    let (mut faces, mut materials) = match scheme {
        Scheme::CatmullClark => mesh.faces(),
        Scheme::Loop => (mesh.triangles.iter().map(|t| t.to_vec()).collect(), mesh.triangle_materials.clone()),
    };
    // Estimate the size first, so an absurd level count fails before allocating.
    let mut est: f64 = match scheme {
        Scheme::CatmullClark => faces.iter().map(|f| f.len() as f64).sum::<f64>() * 2.0,
        Scheme::Loop => faces.len() as f64 * 4.0,
    };
    for _ in 1..levels {
        est *= 4.0;
    }
    if est > MAX_SUBDIVIDED_TRIANGLES as f64 {
        return Err(Error::Limits(format!(
            "{levels} levels of subdivision would make about {est:.0} triangles (at most {MAX_SUBDIVIDED_TRIANGLES})"
        )));
    }
    // Weld by exact reference position.
    let mut weld_of: HashMap<[u32; 3], u32> = HashMap::new();
    let mut welded: Vec<u32> = Vec::with_capacity(mesh.ref_positions.len());
    let mut reps: Vec<u32> = Vec::new();
    for (i, p) in mesh.ref_positions.iter().enumerate() {
        let key = p.to_array().map(|c| if c == 0.0 { 0 } else { c.to_bits() });
        let id = *weld_of.entry(key).or_insert_with(|| {
            reps.push(i as u32);
            (reps.len() - 1) as u32
        });
        welded.push(id);
    }
    let mut wfaces: Vec<Vec<u32>> = faces.iter().map(|f| f.iter().map(|&i| welded[i as usize]).collect()).collect();
    // Faces that collapse when welded are dropped from both topologies.
    let keep: Vec<bool> = wfaces.iter().map(|f| (0..f.len()).all(|k| f[k] != f[(k + 1) % f.len()])).collect();
    if keep.iter().any(|k| !k) {
        let mut i = 0;
        wfaces.retain(|_| {
            i += 1;
            keep[i - 1]
        });
        let mut i = 0;
        faces.retain(|_| {
            i += 1;
            keep[i - 1]
        });
        if !materials.is_empty() {
            let mut i = 0;
            materials.retain(|_| {
                i += 1;
                keep[i - 1]
            });
        }
    }
    let mut geo = Data { k: 6, v: Vec::with_capacity(reps.len() * 6) };
    for &r in &reps {
        geo.v.extend_from_slice(&mesh.positions[r as usize].to_array());
        geo.v.extend_from_slice(&mesh.ref_positions[r as usize].to_array());
    }
    let mut uv = mesh.uvs.as_ref().map(|uvs| Data { k: 2, v: uvs.iter().flat_map(|t| t.to_array()).collect() });
    let mut ufaces = faces;
    for _ in 0..levels {
        let per_face: Vec<usize> = wfaces
            .iter()
            .map(|f| match scheme {
                Scheme::CatmullClark => f.len(),
                Scheme::Loop => 4,
            })
            .collect();
        let step = match scheme {
            Scheme::CatmullClark => catmull_clark_step,
            Scheme::Loop => loop_step,
        };
        let (nw, ng) = step(&wfaces, &geo);
        if let Some(u) = &uv {
            let (nu, nd) = step(&ufaces, u);
            ufaces = nu;
            uv = Some(nd);
        }
        if !materials.is_empty() {
            materials = materials.iter().zip(&per_face).flat_map(|(&m, &n)| (0..n).map(move |_| m)).collect();
        }
        wfaces = nw;
        geo = ng;
    }
    // Output vertices: one per distinct (welded, uv) pair of corners.
    let mut pair_ids: HashMap<(u32, u32), u32> = HashMap::new();
    let mut out = RenderMesh::default();
    let mut uvs_out: Vec<Vec2> = Vec::new();
    let mut polys: Vec<Vec<u32>> = Vec::with_capacity(wfaces.len());
    for (fi, f) in wfaces.iter().enumerate() {
        let mut poly = Vec::with_capacity(f.len());
        for (k, &w) in f.iter().enumerate() {
            let u = if uv.is_some() { ufaces[fi][k] } else { 0 };
            let id = *pair_ids.entry((w, u)).or_insert_with(|| {
                let g = geo.get(w);
                out.positions.push(Vec3::new(g[0], g[1], g[2]));
                out.ref_positions.push(Vec3::new(g[3], g[4], g[5]));
                if let Some(ud) = &uv {
                    let t = ud.get(u);
                    uvs_out.push(Vec2::new(t[0], t[1]));
                }
                (out.positions.len() - 1) as u32
            });
            poly.push(id);
        }
        polys.push(poly);
    }
    for (fi, p) in polys.iter().enumerate() {
        for k in 1..p.len() - 1 {
            out.triangles.push([p[0], p[k], p[k + 1]]);
            if !materials.is_empty() {
                out.triangle_materials.push(materials[fi]);
            }
        }
    }
    out.uvs = uv.map(|_| uvs_out);
    out.face_materials = materials;
    out.polygons = polys;
    out.compute_normals();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube() -> RenderMesh {
        // A unit cube with split vertices per face (as a loader with per-face UVs makes it).
        let mut m = RenderMesh::default();
        let c = |i: u32| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32) - 0.5;
        let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        for q in quads {
            let base = m.positions.len() as u32;
            for &v in &q {
                m.positions.push(c(v));
            }
            m.polygons.push((base..base + 4).collect());
            m.triangles.push([base, base + 1, base + 2]);
            m.triangles.push([base, base + 2, base + 3]);
        }
        m.ref_positions = m.positions.clone();
        m.uvs = Some(vec![Vec2::ZERO; m.positions.len()]);
        m.compute_normals();
        m
    }

    #[test]
    fn catmull_clark_cube_welds_and_closes() {
        let m = subdivide(&cube(), Scheme::CatmullClark, 2).unwrap();
        assert_eq!(m.polygons.len(), 6 * 16);
        // A closed surface: every edge has two faces (no seams opened by the split vertices).
        let mut count: HashMap<(u32, u32), u32> = HashMap::new();
        let key = |p: Vec3| p.to_array().map(|c| (c * 1e5).round() as i64);
        let mut keyed: HashMap<[i64; 3], u32> = HashMap::new();
        let ids: Vec<u32> = m
            .ref_positions
            .iter()
            .map(|&p| {
                let n = keyed.len() as u32;
                *keyed.entry(key(p)).or_insert(n)
            })
            .collect();
        for f in &m.polygons {
            for k in 0..f.len() {
                let (a, b) = (ids[f[k] as usize], ids[f[(k + 1) % f.len()] as usize]);
                *count.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        assert!(count.values().all(|&c| c == 2));
        // Corners move in towards the limit surface (the cube's limit corner is at ~0.28).
        let r = m.ref_positions.iter().map(|p| p.length()).fold(0.0f32, f32::max);
        assert!(r < 0.866 && r > 0.4, "{r}");
        // Posed follows reference exactly when nothing is deformed.
        assert_eq!(m.positions, m.ref_positions);
    }

    #[test]
    fn loop_on_a_closed_mesh_keeps_it_closed_and_shrinks_it() {
        let mut cube = cube();
        cube.polygons.clear();
        let m = subdivide(&cube, Scheme::Loop, 2).unwrap();
        assert_eq!(m.triangles.len(), 12 * 16);
        let r = m.ref_positions.iter().map(|p| p.length()).fold(0.0f32, f32::max);
        assert!(r < 0.866);
    }

    #[test]
    fn too_many_levels_is_a_limit_error() {
        assert!(matches!(subdivide(&cube(), Scheme::CatmullClark, 20), Err(Error::Limits(_))));
    }
}
