//! A fast atlas for large meshes: charts grown over the dual graph within a normal cone,
//! projected flat along their mean normal and packed in rows.
//!
//! [`uvunwrap`] (LSCM + ARAP, shape packing) gives the best atlases, but its segmentation
//! and flattening cost grows faster than the mesh: about 8 s for two million triangles on
//! one core, most of the export's time. Fine meshes (scans, subdivided models) are locally
//! flat at the scale of a chart, so a planar projection already has almost uniform texel
//! density there, and charts can be made in linear time:
//!
//! 1. **Weld and adjacency**: vertices with bit-identical positions are one; two faces are
//!    neighbours across an edge that exactly two faces share (a vertex-to-face table, no
//!    hashing).
//! 2. **Segmentation**: breadth-first growth from a seed face, taking neighbours whose
//!    normal is within [`CHART_ANGLE_DEG`] of the seed's, up to [`CHART_AREA_SHARE`] of the
//!    surface (more on small images: [`CHART_SIDE_PADDINGS`]); the next seed is a face the last chart turned away, so charts tile the
//!    surface side by side. Small charts are then merged into the neighbour they share the
//!    longest boundary with, when the merged chart still fits the cone.
//! 3. **Projection**: along the chart's mean normal (every face is within twice the cone
//!    angle of it, under 90 degrees: no face flips), turned to its principal axes, scaled so
//!    that its UV area equals its surface area (uniform mean density per chart).
//! 4. **Packing**: rectangles with `padding` texels on every side, in rows by decreasing
//!    height; the density is the largest (by bisection) at which all rows fit the image.
//! 5. **Check**: every chart is rasterized at its texels (texel centres); a chart that covers
//!    one twice overlaps itself and is split in two (breadth-first halves) and everything is
//!    packed again.

use glam::{DVec2, DVec3, Vec2, Vec3};
use rayon::prelude::*;

use super::atlas::{AtlasMesh, TexSet, UvLayout};
use crate::error::{Error, Result};
use crate::mesh::{Material, Mesh};

const NONE: u32 = u32::MAX;

/// Largest angle (degrees) between a face's normal and its chart's seed face's normal. Every
/// face is then within twice this of the chart's mean normal, so it must stay under 45 for
/// the projection never to flip a face; a smaller angle gives flatter charts (texel density
/// nearer uniform inside a chart: it varies as the square root of the cosine) but more of
/// them, hence more padding and seams.
pub const CHART_ANGLE_DEG: f64 = 30.0;
/// Largest chart as a share of the surface area, at least: larger charts have fewer seams
/// and waste less padding, smaller ones pack in rows with less space left over (on the
/// subdivided bunny 1/100 to 1/400 packed alike, 39-40%; 1/400 gives the fewest texels
/// whose density is off by the projection).
pub const CHART_AREA_SHARE: f64 = 1.0 / 400.0;
/// Charts may also be as large as a square of this many paddings on a side would be if the
/// charts covered the image: on small images (or wide padding) charts must be larger for the
/// padding not to take the image.
pub const CHART_SIDE_PADDINGS: f64 = 16.0;
/// Charts smaller than this share of the largest chart are merged into a neighbour when the
/// merged chart still fits the cone (twice [`CHART_ANGLE_DEG`] around its mean normal, the
/// same guarantee growth gives).
const SMALL_CHART: f64 = 0.25;
/// Splits of self-overlapping charts before giving up (each halves a chart; a single
/// triangle never overlaps itself, so 32 rounds are far more than any mesh needs).
const MAX_SPLIT_ROUNDS: usize = 32;

/// Welded vertex of each position: positions with the same bits (0.0 and -0.0 alike) share
/// one.
fn weld(positions: &[Vec3]) -> (Vec<u32>, usize) {
    let key = |p: Vec3| p.to_array().map(|x| if x == 0.0 { 0 } else { x.to_bits() });
    // Keys beside their indices, so the sort reads memory in order.
    let mut order: Vec<([u32; 3], u32)> = positions.par_iter().enumerate().map(|(i, &p)| (key(p), i as u32)).collect();
    order.par_sort_unstable();
    let mut welded = vec![0u32; positions.len()];
    let mut count = 0u32;
    let mut prev = None;
    for &(k, i) in &order {
        if prev != Some(k) {
            prev = Some(k);
            count += 1;
        }
        welded[i as usize] = count - 1;
    }
    (welded, count as usize)
}

/// Face neighbours across each edge `(k, k + 1)`: the one other face with both welded
/// vertices of the edge, or [`NONE`] on borders and non-manifold edges.
fn neighbours(tris: &[[u32; 3]], vertices: usize) -> Vec<[u32; 3]> {
    let mut start = vec![0u32; vertices + 1];
    for t in tris {
        for &v in t {
            start[v as usize + 1] += 1;
        }
    }
    for i in 0..vertices {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    // Each vertex's corners: face, corner, and the face's vertices after and before it.
    // Every edge leaving a vertex is matched within that vertex's run, so the search reads
    // memory in order (looking each edge up from its face missed the cache twice an edge).
    let mut incident = vec![[0u32; 4]; tris.len() * 3];
    for (f, t) in tris.iter().enumerate() {
        for k in 0..3 {
            let v = t[k] as usize;
            incident[fill[v] as usize] = [f as u32, k as u32, t[(k + 1) % 3], t[(k + 2) % 3]];
            fill[v] += 1;
        }
    }
    drop(fill);
    let across: Vec<u32> = (0..vertices)
        .into_par_iter()
        .flat_map_iter(|a| {
            let run = &incident[start[a] as usize..start[a + 1] as usize];
            run.iter().map(move |&[f, _, b, _]| {
                if b as usize == a {
                    return NONE;
                }
                let (mut found, mut count) = (NONE, 0);
                for &[g, _, next, prev] in run {
                    if g != f && g != found && (next == b || prev == b) {
                        found = g;
                        count += 1;
                    }
                }
                if count == 1 {
                    found
                } else {
                    NONE
                }
            })
        })
        .collect();
    let mut out = vec![[NONE; 3]; tris.len()];
    for (&[f, k, _, _], &g) in incident.iter().zip(&across) {
        out[f as usize][k as usize] = g;
    }
    out
}

/// Charts as lists of faces in breadth-first order from their seed.
struct Segmentation {
    charts: Vec<Vec<u32>>,
}

/// Grows charts (see the module docs), then merges small ones.
fn segment(normals: &[Vec3], areas: &[f64], nbr: &[[u32; 3]], max_area: f64) -> Segmentation {
    let cos_max = CHART_ANGLE_DEG.to_radians().cos() as f32;
    let nf = normals.len();
    let mut chart_of = vec![NONE; nf];
    let mut charts: Vec<Vec<u32>> = Vec::new();
    let mut frontier: Vec<u32> = Vec::new();
    let mut scan = 0usize;
    loop {
        let seed = loop {
            match frontier.pop() {
                Some(f) if chart_of[f as usize] == NONE => break Some(f),
                Some(_) => continue,
                None => {
                    while scan < nf && chart_of[scan] != NONE {
                        scan += 1;
                    }
                    break (scan < nf).then_some(scan as u32);
                }
            }
        };
        let Some(seed) = seed else { break };
        let c = charts.len() as u32;
        chart_of[seed as usize] = c;
        let mut members = vec![seed];
        let mut area = areas[seed as usize];
        let mut axis = normals[seed as usize];
        let mut head = 0;
        while head < members.len() {
            let f = members[head] as usize;
            head += 1;
            for &g in &nbr[f] {
                if g == NONE || chart_of[g as usize] != NONE {
                    continue;
                }
                let n = normals[g as usize];
                let fits = axis == Vec3::ZERO || n == Vec3::ZERO || axis.dot(n) >= cos_max;
                if fits && area < max_area {
                    if axis == Vec3::ZERO {
                        axis = n;
                    }
                    chart_of[g as usize] = c;
                    members.push(g);
                    area += areas[g as usize];
                } else {
                    frontier.push(g);
                }
            }
        }
        charts.push(members);
    }
    merge_small(&mut charts, &mut chart_of, normals, areas, nbr, max_area);
    Segmentation { charts }
}

/// Merges charts under [`SMALL_CHART`] of `max_area` into the neighbouring chart they share
/// the most edges with, when every face of both stays within twice [`CHART_ANGLE_DEG`] of
/// the merged mean normal and the merged area within `max_area`.
fn merge_small(
    charts: &mut Vec<Vec<u32>>,
    chart_of: &mut [u32],
    normals: &[Vec3],
    areas: &[f64],
    nbr: &[[u32; 3]],
    max_area: f64,
) {
    let cos_cone = (2.0 * CHART_ANGLE_DEG).to_radians().cos() as f32;
    let mut sum: Vec<DVec3> =
        charts.iter().map(|m| m.iter().map(|&f| normals[f as usize].as_dvec3() * areas[f as usize]).sum()).collect();
    let mut area: Vec<f64> = charts.iter().map(|m| m.iter().map(|&f| areas[f as usize]).sum()).collect();
    let mut order: Vec<usize> = (0..charts.len()).collect();
    order.sort_by(|&a, &b| area[a].total_cmp(&area[b]).then(a.cmp(&b)));
    let mut shared: Vec<(u32, u32)> = Vec::new();
    for c in order {
        if charts[c].is_empty() || area[c] >= SMALL_CHART * max_area {
            continue;
        }
        shared.clear();
        for &f in &charts[c] {
            for &g in &nbr[f as usize] {
                if g == NONE {
                    continue;
                }
                let o = chart_of[g as usize];
                if o as usize == c {
                    continue;
                }
                match shared.iter_mut().find(|s| s.0 == o) {
                    Some(s) => s.1 += 1,
                    None => shared.push((o, 1)),
                }
            }
        }
        shared.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        for &(o, _) in shared.iter() {
            let o = o as usize;
            if area[o] + area[c] > max_area {
                continue;
            }
            let Some(axis) = (sum[o] + sum[c]).try_normalize() else { continue };
            let axis = axis.as_vec3();
            let fits = |m: &[u32]| {
                m.iter().all(|&f| {
                    let n = normals[f as usize];
                    n == Vec3::ZERO || n.dot(axis) >= cos_cone
                })
            };
            if !fits(&charts[c]) || !fits(&charts[o]) {
                continue;
            }
            let moved = std::mem::take(&mut charts[c]);
            for &f in &moved {
                chart_of[f as usize] = o as u32;
            }
            charts[o].extend(moved);
            let add = sum[c];
            sum[o] += add;
            area[o] += area[c];
            break;
        }
    }
    charts.retain(|m| !m.is_empty());
    for (c, m) in charts.iter().enumerate() {
        for &f in m {
            chart_of[f as usize] = c as u32;
        }
    }
}

/// Charts flattened: output vertices (chart by chart), their chart-local coordinates in
/// model units, each chart's extent and each face's three output vertices.
struct Flat {
    /// Source position of each output vertex.
    source: Vec<u32>,
    /// Chart-local coordinates (model units, from the chart's lower corner).
    local: Vec<DVec2>,
    /// First output vertex of each chart, and one past the last at the end.
    chart_start: Vec<u32>,
    /// Width and height of each chart (model units), width >= height.
    extent: Vec<DVec2>,
    /// Output vertices of each face.
    corners: Vec<[u32; 3]>,
}

/// Projects every chart along its mean normal (see the module docs).
fn flatten(mesh: &Mesh, normals: &[Vec3], areas: &[f64], charts: &[Vec<u32>]) -> Flat {
    let nv = mesh.positions.len();
    let mut stamp = vec![NONE; nv];
    let mut index = vec![0u32; nv];
    let mut flat = Flat {
        source: Vec::with_capacity(nv + nv / 4),
        local: Vec::with_capacity(nv + nv / 4),
        chart_start: Vec::with_capacity(charts.len() + 1),
        extent: Vec::with_capacity(charts.len()),
        corners: vec![[0; 3]; mesh.triangles.len()],
    };
    for (c, members) in charts.iter().enumerate() {
        let axis = members
            .iter()
            .map(|&f| normals[f as usize].as_dvec3() * areas[f as usize])
            .sum::<DVec3>()
            .try_normalize()
            .unwrap_or(DVec3::Z);
        let e1 = axis.any_orthonormal_vector();
        let e2 = axis.cross(e1);
        let first = flat.source.len();
        flat.chart_start.push(first as u32);
        for &f in members {
            let tri = mesh.triangles[f as usize];
            for k in 0..3 {
                let v = tri[k] as usize;
                if stamp[v] != c as u32 {
                    stamp[v] = c as u32;
                    index[v] = flat.source.len() as u32;
                    flat.source.push(v as u32);
                    let p = mesh.positions[v].as_dvec3();
                    flat.local.push(DVec2::new(p.dot(e1), p.dot(e2)));
                }
                flat.corners[f as usize][k] = index[v];
            }
        }
        let pts = &mut flat.local[first..];
        // Principal axes, then scale to the surface area, then to the lower corner.
        let mean = pts.iter().copied().sum::<DVec2>() / pts.len() as f64;
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for p in pts.iter() {
            let d = *p - mean;
            sxx += d.x * d.x;
            sxy += d.x * d.y;
            syy += d.y * d.y;
        }
        let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        let rot = DVec2::from_angle(-angle);
        let mut flat_area = 0.0;
        let area: f64 = members.iter().map(|&f| areas[f as usize]).sum();
        for &f in members {
            let [a, b, c2] = flat.corners[f as usize].map(|i| flat.local[i as usize]);
            flat_area += 0.5 * (b - a).perp_dot(c2 - a).abs();
        }
        let scale = if flat_area > 0.0 && area > 0.0 { (area / flat_area).sqrt() } else { 1.0 };
        let pts = &mut flat.local[first..];
        let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
        for p in pts.iter_mut() {
            *p = rot.rotate(*p - mean) * scale;
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let mut ext = hi - lo;
        let turn = ext.y > ext.x;
        for p in pts.iter_mut() {
            let q = *p - lo;
            // A quarter turn (x, y) -> (h - y, x) keeps the orientation.
            *p = if turn { DVec2::new(ext.y - q.y, q.x) } else { q };
        }
        if turn {
            ext = DVec2::new(ext.y, ext.x);
        }
        flat.extent.push(ext);
    }
    flat.chart_start.push(flat.source.len() as u32);
    flat
}

/// Row packing of the chart rectangles at `density` texels per unit: each chart's texel
/// origin, or `None` when they do not fit `size x size`.
fn pack_rows(extent: &[DVec2], order: &[u32], density: f64, size: u32, padding: u32) -> Option<Vec<[u32; 2]>> {
    let mut at = vec![[0u32; 2]; extent.len()];
    let (mut x, mut y, mut row) = (0u64, 0u64, 0u64);
    for &c in order {
        let e = extent[c as usize] * density;
        let w = e.x.ceil() as u64 + 1 + 2 * padding as u64;
        let h = e.y.ceil() as u64 + 1 + 2 * padding as u64;
        if w > size as u64 {
            return None;
        }
        if x + w > size as u64 {
            y += row;
            x = 0;
            row = 0;
        }
        if y + h > size as u64 {
            return None;
        }
        at[c as usize] = [x as u32, y as u32];
        x += w;
        row = row.max(h);
    }
    Some(at)
}

/// The texel position of every output vertex (x right, y down), given each chart's origin.
fn texel_positions(flat: &Flat, at: &[[u32; 2]], density: f64, padding: u32) -> Vec<DVec2> {
    let mut out = vec![DVec2::ZERO; flat.local.len()];
    for c in 0..at.len() {
        let origin = DVec2::new(at[c][0] as f64, at[c][1] as f64) + padding as f64 + 0.5;
        let (s, e) = (flat.chart_start[c] as usize, flat.chart_start[c + 1] as usize);
        for (o, p) in out[s..e].iter_mut().zip(&flat.local[s..e]) {
            *o = origin + *p * density;
        }
    }
    out
}

/// True when two of `faces` (their corners' texel positions) cover one texel centre: the
/// chart folds over itself.
pub(crate) fn overlaps(faces: impl Iterator<Item = [DVec2; 3]> + Clone) -> bool {
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for t in faces.clone() {
        for p in t {
            lo = lo.min(p);
            hi = hi.max(p);
        }
    }
    if !lo.is_finite() {
        return false;
    }
    let (x0, y0) = (lo.x.floor() as i64, lo.y.floor() as i64);
    let w = (hi.x.ceil() as i64 - x0 + 1) as usize;
    let h = (hi.y.ceil() as i64 - y0 + 1) as usize;
    let mut seen = vec![false; w * h];
    for [a, b, c] in faces {
        let area = (b - a).perp_dot(c - a);
        if area == 0.0 {
            continue;
        }
        let (tlo, thi) = (a.min(b).min(c), a.max(b).max(c));
        // Strictly inside (an edge's own texel centres belong to neither side), so faces
        // that share an edge never count as overlapping.
        let eps = 1e-6 * area.abs();
        for y in (tlo.y - 0.5).ceil() as i64..=(thi.y - 0.5).floor() as i64 {
            for x in (tlo.x - 0.5).ceil() as i64..=(thi.x - 0.5).floor() as i64 {
                let p = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                let e0 = (b - a).perp_dot(p - a) * area.signum();
                let e1 = (c - b).perp_dot(p - b) * area.signum();
                let e2 = (a - c).perp_dot(p - c) * area.signum();
                if e0 > eps && e1 > eps && e2 > eps {
                    let i = (y - y0) as usize * w + (x - x0) as usize;
                    if seen[i] {
                        return true;
                    }
                    seen[i] = true;
                }
            }
        }
    }
    false
}

/// A new atlas for a large `mesh` (see the module docs): `size x size` texels, `padding`
/// texels of empty space around every chart.
///
/// # Errors
/// [`Error::InvalidParameter`] when the charts' padding alone does not fit the image, or
/// when charts still overlap after 32 rounds of splitting (`MAX_SPLIT_ROUNDS`).
pub fn fast_atlas(mesh: &Mesh, size: u32, padding: u32) -> Result<AtlasMesh> {
    let side = CHART_SIDE_PADDINGS * padding.max(1) as f64 / size as f64;
    fast_atlas_with(mesh, size, padding, CHART_AREA_SHARE.max(side * side))
}

/// [`fast_atlas`] with charts of at most `area_share` of the surface.
fn fast_atlas_with(mesh: &Mesh, size: u32, padding: u32, area_share: f64) -> Result<AtlasMesh> {
    let (welded, nw) = weld(&mesh.positions);
    let wtris: Vec<[u32; 3]> = mesh.triangles.iter().map(|t| t.map(|i| welded[i as usize])).collect();
    drop(welded);
    let (normals, areas): (Vec<Vec3>, Vec<f64>) = mesh
        .triangles
        .par_iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize].as_dvec3());
            let n = (b - a).cross(c - a);
            let len = n.length();
            if len > 0.0 && len.is_finite() {
                ((n / len).as_vec3(), 0.5 * len)
            } else {
                (Vec3::ZERO, 0.0)
            }
        })
        .unzip();
    let nbr = neighbours(&wtris, nw);
    drop(wtris);
    let total: f64 = areas.iter().sum();
    let max_area = total * area_share;
    let mut charts = segment(&normals, &areas, &nbr, max_area).charts;
    for _ in 0..MAX_SPLIT_ROUNDS {
        let flat = flatten(mesh, &normals, &areas, &charts);
        let mut order: Vec<u32> = (0..charts.len() as u32).collect();
        order.sort_by(|&a, &b| {
            let (ea, eb) = (flat.extent[a as usize], flat.extent[b as usize]);
            eb.y.total_cmp(&ea.y).then(eb.x.total_cmp(&ea.x)).then(a.cmp(&b))
        });
        // Bisect the density: 0 always fits if the padding does; the area bound never does.
        let rect_area: f64 = flat.extent.iter().map(|e| e.x * e.y).sum();
        let (mut lo, mut hi) = (0.0f64, size as f64 / rect_area.max(f64::MIN_POSITIVE).sqrt());
        if pack_rows(&flat.extent, &order, lo, size, padding).is_none() {
            return Err(Error::InvalidParameter(format!(
                "cannot make a UV atlas: {} charts with {padding} texels of padding do not fit a {size}x{size} image",
                charts.len()
            )));
        }
        let mut at = pack_rows(&flat.extent, &order, lo, size, padding).unwrap_or_default();
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if let Some(fit) = pack_rows(&flat.extent, &order, mid, size, padding) {
                (lo, at) = (mid, fit);
            } else {
                hi = mid;
            }
        }
        let density = lo;
        let texel = texel_positions(&flat, &at, density, padding);
        let bad: Vec<usize> = charts
            .par_iter()
            .enumerate()
            .filter(|(_, m)| overlaps(m.iter().map(|&f| flat.corners[f as usize].map(|i| texel[i as usize]))))
            .map(|(c, _)| c)
            .collect();
        if bad.is_empty() {
            return Ok(assemble(mesh, &flat, &texel, size, density, charts.len()));
        }
        let mut mark = vec![NONE; nbr.len()];
        for c in bad {
            let mut parts = split_chart(&charts[c], &nbr, &mut mark, c as u32);
            charts[c] = parts.swap_remove(0);
            charts.extend(parts);
        }
    }
    Err(Error::InvalidParameter(format!(
        "cannot make a UV atlas: charts still overlap after {MAX_SPLIT_ROUNDS} rounds of splitting"
    )))
}

/// A chart that overlaps itself cut in two: the first half of a breadth-first walk from its
/// first face (connected), and the connected pieces of the rest, so that every chart stays
/// connected. `mark` is scratch (one entry per face, never equal to `id` outside the chart
/// on entry; left holding other values).
fn split_chart(members: &[u32], nbr: &[[u32; 3]], mark: &mut [u32], id: u32) -> Vec<Vec<u32>> {
    const TAKEN: u32 = NONE - 1;
    for &f in members {
        mark[f as usize] = id;
    }
    let walk = |seed: u32, limit: usize, mark: &mut [u32]| {
        let mut out = vec![seed];
        mark[seed as usize] = TAKEN;
        let mut head = 0;
        while head < out.len() && out.len() < limit {
            let f = out[head] as usize;
            head += 1;
            for &g in &nbr[f] {
                if g != NONE && mark[g as usize] == id && out.len() < limit {
                    mark[g as usize] = TAKEN;
                    out.push(g);
                }
            }
        }
        out
    };
    let mut parts = vec![walk(members[0], members.len().div_ceil(2), mark)];
    for &f in members {
        if mark[f as usize] == id {
            parts.push(walk(f, usize::MAX, mark));
        }
    }
    parts
}

/// The atlas mesh: one vertex per (position, chart), UVs from texel positions.
fn assemble(mesh: &Mesh, flat: &Flat, texel: &[DVec2], size: u32, density: f64, charts: usize) -> AtlasMesh {
    let s = size as f64;
    let m = Mesh {
        name: mesh.name.clone(),
        positions: flat.source.iter().map(|&v| mesh.positions[v as usize]).collect(),
        normals: flat.source.iter().map(|&v| mesh.normals.get(v as usize).copied().unwrap_or(Vec3::Z)).collect(),
        uvs: Some(texel.iter().map(|t| Vec2::new((t.x / s) as f32, (1.0 - t.y / s) as f32)).collect()),
        triangles: flat.corners.clone(),
        materials: vec![Material { name: "octex".into(), ..Material::default() }],
        ..Mesh::default()
    };
    AtlasMesh {
        mesh: m,
        sets: vec![TexSet { group: 0, tile: [0, 0], udim: None, wrapped: false, label: String::new() }],
        tri_set: vec![0; mesh.triangles.len()],
        group_names: vec![if mesh.name.is_empty() { "octex".into() } else { mesh.name.clone() }],
        layout: UvLayout::Atlas,
        width: size,
        height: size,
        charts,
        texels_per_unit: density as f32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::builtin;

    fn shared_model(name: &str) -> Mesh {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/models");
        crate::mesh::load(&root.join(name)).unwrap()
    }

    /// Neighbours by brute force: for each face edge, the faces holding both of its
    /// (position-welded) ends; the neighbour when there is exactly one.
    #[test]
    fn neighbours_match_a_brute_force_search() {
        let mut mesh = builtin("sphere").unwrap();
        // A non-manifold fin on one edge and a duplicated vertex (same position, new index).
        let [a, b, _] = mesh.triangles[0];
        mesh.positions.push(Vec3::splat(3.0));
        mesh.positions.push(mesh.positions[a as usize]);
        let (fin, dup) = (mesh.positions.len() as u32 - 2, mesh.positions.len() as u32 - 1);
        mesh.triangles.push([b, a, fin]);
        mesh.triangles.push([dup, b, fin]);
        let (welded, nw) = weld(&mesh.positions);
        assert_eq!(welded[dup as usize], welded[a as usize]);
        let w: Vec<[u32; 3]> = mesh.triangles.iter().map(|t| t.map(|i| welded[i as usize])).collect();
        let nbr = neighbours(&w, nw);
        let mut checked = 0;
        for (f, t) in w.iter().enumerate() {
            for e in 0..3 {
                let (p, q) = (t[e], t[(e + 1) % 3]);
                let holders: Vec<u32> = (0..w.len() as u32)
                    .filter(|&g| g as usize != f && w[g as usize].contains(&p) && w[g as usize].contains(&q))
                    .collect();
                let want = if holders.len() == 1 { holders[0] } else { NONE };
                assert_eq!(nbr[f][e], want, "face {f} edge {e}: holders {holders:?}");
                checked += 1;
            }
        }
        assert!(nbr[0].contains(&NONE), "the fin's edge is non-manifold");
        assert!(checked > 1000);
    }

    /// The laws of an atlas, checked from its output alone: the mesh's triangles in order
    /// on its positions, UVs inside the image, no texel centre inside two triangles (brute
    /// force over the whole image), and the charts (triangles
    /// joined by shared vertices) at least `2 * padding` texels apart and `padding` from the
    /// image edges. Returns each triangle's texel density over the atlas's, with its area.
    fn check_atlas(mesh: &Mesh, a: &AtlasMesh, padding: u32) -> Vec<(f64, f64)> {
        assert_eq!(a.mesh.triangles.len(), mesh.triangles.len());
        for (t, tri) in a.mesh.triangles.iter().enumerate() {
            for k in 0..3 {
                assert_eq!(a.mesh.positions[tri[k] as usize], mesh.positions[mesh.triangles[t][k] as usize]);
            }
        }
        let size = a.width as usize;
        let uvs = a.mesh.uvs.as_ref().unwrap();
        assert!(uvs.iter().all(|u| (0.0..=1.0).contains(&u.x) && (0.0..=1.0).contains(&u.y)));
        let q: Vec<[Vec2; 3]> =
            a.mesh.triangles.iter().map(|t| t.map(|i| a.texel_of(&a.sets[0], uvs[i as usize]))).collect();
        let mut owner = vec![u32::MAX; size * size];
        let mut overlaps = 0;
        for (t, q) in q.iter().enumerate() {
            let (lo, hi) = (q[0].min(q[1]).min(q[2]), q[0].max(q[1]).max(q[2]));
            for y in lo.y.floor().max(0.0) as usize..(hi.y.ceil() as usize).min(size) {
                for x in lo.x.floor().max(0.0) as usize..(hi.x.ceil() as usize).min(size) {
                    let c = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                    let e = |a: Vec2, b: Vec2| (b - a).perp_dot(c - a);
                    let (e0, e1, e2) = (e(q[0], q[1]), e(q[1], q[2]), e(q[2], q[0]));
                    let inside = (e0 > 1e-3 && e1 > 1e-3 && e2 > 1e-3) || (e0 < -1e-3 && e1 < -1e-3 && e2 < -1e-3);
                    if inside {
                        if owner[y * size + x] != u32::MAX {
                            overlaps += 1;
                        }
                        owner[y * size + x] = t as u32;
                    }
                }
            }
        }
        assert_eq!(overlaps, 0, "texel centres inside two triangles");
        {
            // Charts: union-find over shared output vertices.
            let mut parent: Vec<u32> = (0..a.mesh.positions.len() as u32).collect();
            fn find(p: &mut [u32], mut x: u32) -> u32 {
                while p[x as usize] != x {
                    p[x as usize] = p[p[x as usize] as usize];
                    x = p[x as usize];
                }
                x
            }
            for t in &a.mesh.triangles {
                for k in 1..3 {
                    let (r0, r1) = (find(&mut parent, t[0]), find(&mut parent, t[k]));
                    parent[r0 as usize] = r1;
                }
            }
            let mut boxes: std::collections::BTreeMap<u32, (Vec2, Vec2)> = Default::default();
            for (t, tri) in a.mesh.triangles.iter().enumerate() {
                let r = find(&mut parent, tri[0]);
                let b = boxes.entry(r).or_insert((Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY)));
                for p in q[t] {
                    b.0 = b.0.min(p);
                    b.1 = b.1.max(p);
                }
            }
            assert_eq!(boxes.len(), a.charts, "one connected piece per chart");
            let boxes: Vec<(Vec2, Vec2)> = boxes.into_values().collect();
            let pad = padding as f32 - 1e-3;
            for (i, &(lo, hi)) in boxes.iter().enumerate() {
                assert!(lo.min_element() >= pad && hi.max_element() <= size as f32 - pad, "chart {i} near the edge");
                for &(lo2, hi2) in &boxes[i + 1..] {
                    let gap = (lo2 - hi).max(lo - hi2).max_element();
                    assert!(gap >= 2.0 * pad, "charts {gap} texels apart");
                }
            }
        }
        (0..mesh.triangles.len())
            .filter_map(|t| {
                let [p0, p1, p2] = mesh.triangle(t);
                let area = 0.5 * (p1 - p0).cross(p2 - p0).length() as f64;
                let uv_area = 0.5 * (q[t][1] - q[t][0]).perp_dot(q[t][2] - q[t][0]).abs() as f64;
                (area > 0.0).then(|| ((uv_area / area).sqrt() / a.texels_per_unit as f64, area))
            })
            .collect()
    }

    /// The area-weighted `f` quantile of (value, weight) pairs.
    fn quantile(v: &mut [(f64, f64)], f: f64) -> f64 {
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        let total: f64 = v.iter().map(|x| x.1).sum();
        let mut acc = 0.0;
        for &(x, w) in v.iter() {
            acc += w;
            if acc >= f * total {
                return x;
            }
        }
        v.last().map_or(0.0, |x| x.0)
    }

    /// Density within a chart varies as the square root of the cosine between face and
    /// projection normals (at most twice the cone angle: from 0.71 to 1.41 times the mean),
    /// and on smooth surfaces stays close to uniform.
    fn assert_uniform_density(mut d: Vec<(f64, f64)>) {
        let (p5, p95) = (quantile(&mut d, 0.05), quantile(&mut d, 0.95));
        let (lo, hi) = (d[0].0, d.last().unwrap().0);
        eprintln!("density over the atlas's: p5 {p5:.3} p95 {p95:.3} min {lo:.3} max {hi:.3}");
        assert!(p5 >= 0.9 && p95 <= 1.1, "p5 {p5} p95 {p95}");
        assert!(lo >= 0.70 && hi <= 1.42, "min {lo} max {hi}");
    }

    #[test]
    fn the_bunny_gets_a_valid_atlas_of_uniform_density() {
        let mesh = shared_model("bunny.off");
        let a = fast_atlas(&mesh, 2048, 8).unwrap();
        eprintln!("bunny: {} charts, {:.1} texels per unit", a.charts, a.texels_per_unit);
        assert!(a.charts >= 100 && a.charts <= 2000, "{} charts", a.charts);
        assert_uniform_density(check_atlas(&mesh, &a, 8));
        // The charts cover a fair share of the image, so the density is no toy value: 31.6%
        // when written (rows of bounding rectangles; uvunwrap's shape packing gets about
        // 55% on this model, its row packing 39% on the subdivided bunny, where this gets 40%).
        let covered = mesh.area() as f64 * (a.texels_per_unit as f64).powi(2) / (2048.0 * 2048.0);
        eprintln!("bunny: charts cover {:.1}% of the image", 100.0 * covered);
        assert!(covered > 0.25, "{covered}");
    }

    #[test]
    fn the_sphere_gets_a_valid_atlas_of_uniform_density() {
        let mesh = builtin("sphere").unwrap();
        let a = fast_atlas(&mesh, 512, 4).unwrap();
        assert_uniform_density(check_atlas(&mesh, &a, 4));
    }

    /// A ramp winding twice around an axis, nearly flat: one chart by the normal cone, whose
    /// projection covers itself; it must be split until no texel is covered twice.
    #[test]
    fn a_chart_that_overlaps_itself_is_split() {
        let (steps, rings) = (240usize, 3usize);
        let mut positions = Vec::new();
        for i in 0..=steps {
            let th = 4.0 * std::f32::consts::PI * i as f32 / steps as f32;
            for j in 0..=rings {
                let r = 0.5 + 0.5 * j as f32 / rings as f32;
                positions.push(Vec3::new(r * th.cos(), r * th.sin(), 0.02 * th));
            }
        }
        let mut triangles = Vec::new();
        let id = |i: usize, j: usize| (i * (rings + 1) + j) as u32;
        for i in 0..steps {
            for j in 0..rings {
                triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        let mesh = Mesh::from_arrays(positions, triangles, None, None).unwrap();
        let a = fast_atlas_with(&mesh, 512, 4, 1.0).unwrap();
        assert!(a.charts >= 2, "split: {} charts", a.charts);
        check_atlas(&mesh, &a, 4);
        // Unsplit, it would overlap: its projection along the axis covers texels twice.
        let texels: Vec<[DVec2; 3]> = mesh
            .triangles
            .iter()
            .map(|t| t.map(|i| (mesh.positions[i as usize].truncate() * 200.0).as_dvec2()))
            .collect();
        assert!(overlaps(texels.iter().copied()));
    }

    #[test]
    fn degenerate_and_non_manifold_faces_still_get_an_atlas() {
        let mut mesh = builtin("sphere").unwrap();
        let [a, b, c] = mesh.triangles[5];
        mesh.triangles.push([a, a, b]); // zero area, repeated vertex
        mesh.triangles.push([a, b, c]); // the same face twice: every edge non-manifold
        let p = mesh.positions[a as usize];
        mesh.positions.extend([p, p, p]); // a zero-area face of its own
        let n = mesh.positions.len() as u32;
        mesh.triangles.push([n - 3, n - 2, n - 1]);
        mesh.normals = vec![Vec3::Z; mesh.positions.len()];
        let at = fast_atlas(&mesh, 512, 4).unwrap();
        // The twin faces lose their neighbours (every edge has three faces): charts of
        // their own, so even they do not overlap.
        check_atlas(&mesh, &at, 4);
    }

    #[test]
    fn padding_too_large_for_the_charts_is_an_error() {
        let mesh = shared_model("bunny.off");
        assert!(matches!(fast_atlas(&mesh, 64, 16), Err(Error::InvalidParameter(_))));
    }
}
