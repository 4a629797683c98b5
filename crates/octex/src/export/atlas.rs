//! Charts and texture sets: where each triangle lies in texture space, and which images it
//! is baked into.
//!
//! - [`auto_atlas`]: a new atlas cut and packed by [`uvunwrap`] (a pure-Rust unwrapper in
//!   xatlas's manner: charts grown from planar regions with penalties for crossing creases,
//!   so seams fall on sharp edges where it can; LSCM + ARAP flattening for uniform texel
//!   density; shape packing with padding between charts).
//! - [`model_atlas`]: the model's own UVs, one texture set per material; where a material's
//!   UVs reach past the unit square they become UDIM tiles (`1001 + u + 10 v`) when every
//!   triangle stays inside one tile, or a repeating (wrapped) texture otherwise.
//!
//! UVs are stored with `v = 0` at the bottom of the image, as in [`Mesh`]; writers flip them
//! for glTF.

use std::collections::BTreeMap;

use glam::{Vec2, Vec3};
use serde::Serialize;

use crate::error::{Error, Result};
use crate::mesh::{Material, Mesh};

/// How texture coordinates lie in texture space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum UvLayout {
    /// A generated atlas: every triangle has texels of its own.
    Atlas,
    /// The model's UVs, inside the unit square.
    Unit,
    /// The model's UVs past the unit square, one image per UDIM tile.
    Udim,
    /// The model's UVs past the unit square with triangles across tile edges: one repeating
    /// image (texels may be shared by several surface points).
    Wrapped,
}

/// One set of images (one per exported channel): a material group and, for UDIM, a tile.
#[derive(Debug, Clone, PartialEq)]
pub struct TexSet {
    /// The material group (index into [`AtlasMesh::group_names`]).
    pub group: u32,
    /// The integer UV cell this set covers (`[0, 0]` unless UDIM or atlas pages).
    pub tile: [i32; 2],
    /// The UDIM number (`1001 + u + 10 v`) for UDIM sets.
    pub udim: Option<u32>,
    /// True when texture coordinates repeat over the image (UVs taken modulo 1).
    pub wrapped: bool,
    /// A suffix naming the set in file names (empty for a single set).
    pub label: String,
}

/// The mesh to export, with texture coordinates, and its texture sets.
#[derive(Debug, Clone)]
pub struct AtlasMesh {
    /// The exported mesh: vertices split where charts meet, UVs set, `triangle_materials`
    /// holding each triangle's group.
    pub mesh: Mesh,
    /// The texture sets.
    pub sets: Vec<TexSet>,
    /// The set of each triangle.
    pub tri_set: Vec<u32>,
    /// Names of the material groups.
    pub group_names: Vec<String>,
    /// Overall layout.
    pub layout: UvLayout,
    /// Image width and height of every set.
    pub width: u32,
    /// See `width`.
    pub height: u32,
    /// Charts of an automatic atlas (0 otherwise).
    pub charts: usize,
    /// Texels per model unit of an automatic atlas (0 otherwise: it varies).
    pub texels_per_unit: f32,
}

impl AtlasMesh {
    /// The texel-space position of `uv` in set `s` (x right, y down, texel centres at
    /// half-integers); not reduced modulo the image for wrapped sets.
    #[inline]
    pub fn texel_of(&self, s: &TexSet, uv: Vec2) -> Vec2 {
        let u = uv.x - s.tile[0] as f32;
        let v = uv.y - s.tile[1] as f32;
        Vec2::new(u * self.width as f32, (1.0 - v) * self.height as f32)
    }

    /// Recomputes [`AtlasMesh::tri_set`] from each triangle's group and UV centroid (after
    /// the mesh has been subdivided).
    pub fn refresh_triangle_sets(&mut self) {
        let index: BTreeMap<(u32, [i32; 2]), u32> =
            self.sets.iter().enumerate().map(|(i, s)| ((s.group, s.tile), i as u32)).collect();
        let uvs = self.mesh.uvs.as_deref().unwrap_or(&[]);
        let sets = &self.sets;
        self.tri_set = (0..self.mesh.triangles.len())
            .map(|t| {
                let g = self.mesh.material_of(t) as u32;
                let tile = if sets.iter().any(|s| s.group == g && (s.udim.is_some() || self.layout == UvLayout::Atlas))
                {
                    tile_of(uvs, &self.mesh.triangles[t])
                } else {
                    [0, 0]
                };
                index.get(&(g, tile)).or_else(|| index.get(&(g, [0, 0]))).copied().unwrap_or(0)
            })
            .collect();
    }
}

/// The integer UV cell holding a triangle's UV centroid.
fn tile_of(uvs: &[Vec2], t: &[u32; 3]) -> [i32; 2] {
    if uvs.is_empty() {
        return [0, 0];
    }
    let c = (uvs[t[0] as usize] + uvs[t[1] as usize] + uvs[t[2] as usize]) / 3.0;
    [c.x.floor() as i32, c.y.floor() as i32]
}

/// Triangles above which charts are limited in size: flattening cost grows faster than
/// linearly with chart size, so a million-triangle scan would spend most of its time on a
/// few huge charts.
const LARGE_MESH_TRIANGLES: usize = 100_000;
/// With large meshes, about this many triangles per chart at most.
const LARGE_MESH_CHART_TRIANGLES: f32 = 4_000.0;
/// Above this many triangles, charts are packed in rows (several times faster, a little
/// less dense) instead of by shape.
const FAST_PACKING_TRIANGLES: usize = 250_000;
/// Above this many triangles the atlas is made by [`super::charts::fast_atlas`] (planar
/// charts, linear time) instead of [`uvunwrap`], whose segmentation and flattening took 8 s
/// of a 10.6 s export of two million triangles.
pub const FAST_ATLAS_TRIANGLES: usize = 500_000;

#[cfg(test)]
thread_local! {
    /// Set by tests to have [`auto_atlas`] take [`super::charts::fast_atlas`] at any size, so
    /// the export's quality tests run on both atlases.
    pub(crate) static FORCE_FAST_ATLAS: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// A new atlas for `mesh`: charts cut, flattened and packed into `size x size` images
/// with `padding` texels around every chart; by [`super::charts::fast_atlas`] above
/// [`FAST_ATLAS_TRIANGLES`].
///
/// # Errors
/// [`Error::InvalidParameter`] when the unwrapper rejects the mesh or the options.
pub fn auto_atlas(mesh: &Mesh, size: u32, padding: u32) -> Result<AtlasMesh> {
    #[cfg(test)]
    let forced = FORCE_FAST_ATLAS.with(|f| f.get());
    #[cfg(not(test))]
    let forced = false;
    if forced || mesh.triangles.len() > FAST_ATLAS_TRIANGLES {
        return super::charts::fast_atlas(mesh, size, padding);
    }
    let positions: Vec<[f32; 3]> = mesh.positions.iter().map(|p| p.to_array()).collect();
    let indices: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
    let input = uvunwrap::MeshInput::new(&positions, &indices);
    let n = mesh.triangles.len();
    let mut options =
        uvunwrap::Options { density: uvunwrap::Density::Auto { page_size: size }, padding, ..Default::default() };
    if n > LARGE_MESH_TRIANGLES {
        options.max_chart_area = mesh.area() * LARGE_MESH_CHART_TRIANGLES / n as f32;
    }
    if n > FAST_PACKING_TRIANGLES {
        options.packing = uvunwrap::Packing::Fast;
    }
    let atlas = uvunwrap::generate(&[input], &options)
        .map_err(|e| Error::InvalidParameter(format!("cannot make a UV atlas: {e}")))?;
    let out = &atlas.meshes[0];
    let (sx, sy) = (atlas.width as f32 / size as f32, atlas.height as f32 / size as f32);
    let mut m = Mesh {
        name: mesh.name.clone(),
        positions: Vec::with_capacity(out.vertices.len()),
        normals: Vec::with_capacity(out.vertices.len()),
        materials: vec![Material { name: "octex".into(), ..Material::default() }],
        ..Mesh::default()
    };
    let mut uvs = Vec::with_capacity(out.vertices.len());
    let mut pages = Vec::with_capacity(out.vertices.len());
    for v in &out.vertices {
        let i = v.xref as usize;
        m.positions.push(mesh.positions[i]);
        m.normals.push(mesh.normals.get(i).copied().unwrap_or(Vec3::Z));
        // Page coordinates (v down) to ours (v up), with the page on a size x size image.
        let page = v.page.unwrap_or(0) as i32;
        uvs.push(Vec2::new(page as f32 + v.uv[0] * sx, 1.0 - v.uv[1] * sy));
        pages.push(page);
    }
    m.triangles = out.indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
    m.uvs = Some(uvs);
    let page_count = atlas.page_count.max(1);
    let sets: Vec<TexSet> = (0..page_count as i32)
        .map(|p| TexSet {
            group: 0,
            tile: [p, 0],
            udim: None,
            wrapped: false,
            label: if page_count > 1 { format!("page{}", p + 1) } else { String::new() },
        })
        .collect();
    let tri_set = m
        .triangles
        .iter()
        .map(|t| t.iter().map(|&i| pages[i as usize]).max().unwrap_or(0).clamp(0, page_count as i32 - 1) as u32)
        .collect();
    Ok(AtlasMesh {
        mesh: m,
        sets,
        tri_set,
        group_names: vec![if mesh.name.is_empty() { "octex".into() } else { mesh.name.clone() }],
        layout: UvLayout::Atlas,
        width: size,
        height: size,
        charts: atlas.chart_count as usize,
        texels_per_unit: atlas.texels_per_unit,
    })
}

/// How far past a cell edge a UV may stray and still count as inside (float noise of
/// files that store 1.0 as 1.0000001).
const UV_EPSILON: f32 = 1e-4;

/// The model's own UVs: one texture set per material used (UDIM tiles where they go past
/// the unit square), `size x size` images.
///
/// # Errors
/// [`Error::InvalidParameter`] when the model has no texture coordinates.
pub fn model_atlas(mesh: &Mesh, size: u32) -> Result<AtlasMesh> {
    let uvs = mesh.uvs.as_ref().ok_or_else(|| {
        Error::InvalidParameter(format!("{}: the model has no texture coordinates (use --uv auto)", mesh.name))
    })?;
    // Triangles by material.
    let groups = mesh.materials.len().max(1);
    let mut used = vec![false; groups];
    let mut unit = vec![true; groups];
    let mut one_tile = vec![true; groups];
    let mut udim_range = vec![true; groups];
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let g = mesh.material_of(t).min(groups - 1);
        used[g] = true;
        let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
        for &i in tri {
            lo = lo.min(uvs[i as usize]);
            hi = hi.max(uvs[i as usize]);
        }
        if lo.cmplt(Vec2::splat(-UV_EPSILON)).any() || hi.cmpgt(Vec2::splat(1.0 + UV_EPSILON)).any() {
            unit[g] = false;
        }
        let cl = (lo + UV_EPSILON).floor();
        let ch = (hi - UV_EPSILON).floor();
        if cl != ch {
            one_tile[g] = false;
        }
        if lo.x < -UV_EPSILON || lo.y < -UV_EPSILON || hi.x > 10.0 + UV_EPSILON {
            udim_range[g] = false;
        }
    }
    let mut sets = Vec::new();
    let mut layout = UvLayout::Unit;
    let named = |g: usize| -> String {
        let n = mesh.materials.get(g).map(|m| m.name.as_str()).unwrap_or("");
        if n.is_empty() {
            format!("material{g}")
        } else {
            super::sanitize(n)
        }
    };
    let multi = used.iter().filter(|&&u| u).count() > 1;
    for g in 0..groups {
        if !used[g] {
            continue;
        }
        let base = if multi { named(g) } else { String::new() };
        if unit[g] {
            sets.push(TexSet { group: g as u32, tile: [0, 0], udim: None, wrapped: false, label: base });
        } else if one_tile[g] && udim_range[g] {
            layout = UvLayout::Udim;
            let mut tiles: Vec<[i32; 2]> = mesh
                .triangles
                .iter()
                .enumerate()
                .filter(|(t, _)| mesh.material_of(*t).min(groups - 1) == g)
                .map(|(_, tri)| tile_of(uvs, tri))
                .collect();
            tiles.sort_unstable();
            tiles.dedup();
            for tile in tiles {
                let udim = 1001 + tile[0] as u32 + 10 * tile[1] as u32;
                sets.push(TexSet { group: g as u32, tile, udim: Some(udim), wrapped: false, label: base.clone() });
            }
        } else {
            if layout != UvLayout::Udim {
                layout = UvLayout::Wrapped;
            }
            sets.push(TexSet { group: g as u32, tile: [0, 0], udim: None, wrapped: true, label: base });
        }
    }
    let mut m = mesh.clone();
    m.materials = (0..groups).map(|g| Material { name: named(g), ..Material::default() }).collect();
    m.animation = None;
    m.warnings.clear();
    let mut a = AtlasMesh {
        mesh: m,
        sets,
        tri_set: Vec::new(),
        group_names: (0..groups).map(named).collect(),
        layout,
        width: size,
        height: size,
        charts: 0,
        texels_per_unit: 0.0,
    };
    a.refresh_triangle_sets();
    Ok(a)
}

/// One drawable piece of the exported mesh: its own vertex arrays and triangles.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Primitive {
    /// The texture set it is textured by ([`PrimitiveSplit::PerSet`]), else `None`.
    pub set: Option<u32>,
    /// Its material group.
    pub group: u32,
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Unit vertex normals.
    pub normals: Vec<Vec3>,
    /// Texture coordinates (`v` up), shifted into the set's tile for per-set primitives.
    pub uvs: Vec<Vec2>,
    /// MikkTSpace tangents (xyz unit, w = +-1 handedness); empty when not computed.
    pub tangents: Vec<[f32; 4]>,
    /// Triangles, three indices each.
    pub indices: Vec<u32>,
    /// For each triangle, its index in [`AtlasMesh::mesh`].
    pub source: Vec<u32>,
}

/// How the exported mesh is cut into primitives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PrimitiveSplit {
    /// One per texture set, UVs shifted into the unit square (glTF: one material each).
    PerSet,
    /// One per material group, UVs as they are (OBJ: UDIM tiles share a material).
    PerGroup,
}

/// Cuts the exported mesh into primitives.
pub fn build_primitives(atlas: &AtlasMesh, split: PrimitiveSplit) -> Vec<Primitive> {
    let m = &atlas.mesh;
    let uvs = m.uvs.as_deref().unwrap_or(&[]);
    let keys: Vec<(u32, u32)> = match split {
        PrimitiveSplit::PerSet => (0..atlas.sets.len() as u32).map(|s| (s, atlas.sets[s as usize].group)).collect(),
        PrimitiveSplit::PerGroup => {
            let mut g: Vec<u32> = atlas.sets.iter().map(|s| s.group).collect();
            g.dedup();
            g.into_iter().map(|g| (u32::MAX, g)).collect()
        }
    };
    let mut remap = vec![u32::MAX; m.positions.len()];
    let mut out = Vec::new();
    for (set, group) in keys {
        let mut p = Primitive { set: (set != u32::MAX).then_some(set), group, ..Primitive::default() };
        let shift = match p.set {
            Some(s) if !atlas.sets[s as usize].wrapped => {
                let t = atlas.sets[s as usize].tile;
                Vec2::new(t[0] as f32, t[1] as f32)
            }
            _ => Vec2::ZERO,
        };
        let mut touched = Vec::new();
        for (t, tri) in m.triangles.iter().enumerate() {
            let mine = match p.set {
                Some(s) => atlas.tri_set[t] == s,
                None => atlas.sets[atlas.tri_set[t] as usize].group == group,
            };
            if !mine {
                continue;
            }
            for &i in tri {
                if remap[i as usize] == u32::MAX {
                    remap[i as usize] = p.positions.len() as u32;
                    touched.push(i);
                    p.positions.push(m.positions[i as usize]);
                    p.normals.push(m.normals[i as usize]);
                    p.uvs.push(uvs.get(i as usize).copied().unwrap_or(Vec2::ZERO) - shift);
                }
                p.indices.push(remap[i as usize]);
            }
            p.source.push(t as u32);
        }
        for i in touched {
            remap[i as usize] = u32::MAX;
        }
        if !p.indices.is_empty() {
            out.push(p);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_with_uvs(uvs: [Vec2; 4]) -> Mesh {
        let mut m = crate::mesh::builtin("square").unwrap();
        m.uvs = Some(uvs.to_vec());
        m
    }

    #[test]
    fn unit_udim_and_wrapped_layouts_are_told_apart() {
        let unit = model_atlas(&crate::mesh::builtin("square").unwrap(), 64).unwrap();
        assert_eq!(unit.layout, UvLayout::Unit);
        assert_eq!(unit.sets.len(), 1);
        // Two triangles in tiles 1001 and 1012 (u 0..1 / v 0..1, u 1..2 / v 1..2).
        let mut m = crate::mesh::builtin("square").unwrap();
        m.positions.extend_from_within(..);
        m.normals.extend_from_within(..);
        m.triangles = vec![[0, 1, 2], [4, 6, 7]];
        m.uvs = Some(vec![
            Vec2::new(0.1, 0.1),
            Vec2::new(0.9, 0.1),
            Vec2::new(0.9, 0.9),
            Vec2::ZERO,
            Vec2::new(1.1, 1.1),
            Vec2::ZERO,
            Vec2::new(1.9, 1.9),
            Vec2::new(1.1, 1.9),
        ]);
        let udim = model_atlas(&m, 64).unwrap();
        assert_eq!(udim.layout, UvLayout::Udim);
        let tiles: Vec<Option<u32>> = udim.sets.iter().map(|s| s.udim).collect();
        assert_eq!(tiles, vec![Some(1001), Some(1012)]);
        assert_eq!(udim.tri_set, vec![0, 1]);
        // A triangle across u = 1: wrapped.
        let w = model_atlas(
            &square_with_uvs([Vec2::new(0.5, 0.0), Vec2::new(1.5, 0.0), Vec2::new(1.5, 1.0), Vec2::new(0.5, 1.0)]),
            64,
        )
        .unwrap();
        assert_eq!(w.layout, UvLayout::Wrapped);
        assert!(w.sets[0].wrapped);
    }

    #[test]
    fn auto_atlas_gives_every_triangle_its_own_texels() {
        let mesh = crate::mesh::builtin("sphere").unwrap();
        let a = auto_atlas(&mesh, 256, 4).unwrap();
        assert_eq!(a.mesh.triangles.len(), mesh.triangles.len());
        assert!(a.charts >= 1);
        let uvs = a.mesh.uvs.as_ref().unwrap();
        assert!(uvs.iter().all(|u| (0.0..=1.0).contains(&u.x) && (0.0..=1.0).contains(&u.y)));
        // Positions are the model's (split at seams only).
        for (t, tri) in a.mesh.triangles.iter().enumerate() {
            for k in 0..3 {
                let p = a.mesh.positions[tri[k] as usize];
                assert_eq!(p, mesh.positions[mesh.triangles[t][k] as usize]);
            }
        }
        // No two triangles overlap in texture space: rasterize texel centres by brute force.
        let mut owner = vec![u32::MAX; 256 * 256];
        let mut overlaps = 0;
        for (t, tri) in a.mesh.triangles.iter().enumerate() {
            let q: Vec<Vec2> = tri.iter().map(|&i| a.texel_of(&a.sets[0], uvs[i as usize])).collect();
            let (lo, hi) = (q[0].min(q[1]).min(q[2]), q[0].max(q[1]).max(q[2]));
            for y in lo.y.floor().max(0.0) as usize..(hi.y.ceil() as usize).min(256) {
                for x in lo.x.floor().max(0.0) as usize..(hi.x.ceil() as usize).min(256) {
                    let c = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                    let e = |a: Vec2, b: Vec2| (b - a).perp_dot(c - a);
                    let (e0, e1, e2) = (e(q[0], q[1]), e(q[1], q[2]), e(q[2], q[0]));
                    let inside = (e0 > 1e-3 && e1 > 1e-3 && e2 > 1e-3) || (e0 < -1e-3 && e1 < -1e-3 && e2 < -1e-3);
                    if inside {
                        if owner[y * 256 + x] != u32::MAX {
                            overlaps += 1;
                        }
                        owner[y * 256 + x] = t as u32;
                    }
                }
            }
        }
        assert_eq!(overlaps, 0);
    }
}
