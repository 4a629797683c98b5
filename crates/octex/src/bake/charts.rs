//! UV charts of a textured mesh, and texture reads that stay inside a triangle's own chart.
//!
//! An atlas packs the surface's charts into one image with gutters between them. A bilinear
//! read near a chart's edge takes up to three of its four texels from outside the chart: the
//! gutter's colour (often black when the atlas was not padded) or a neighbouring chart's.
//! Baked into an octex that shows as a dark seam, then as cell-sized staircases in renders.
//! So the bake reads each triangle's texture through its chart's texels only: the texels
//! whose centres lie inside one of the chart's UV triangles (as a rasterizer fills them).
//! Taps outside are dropped and the others reweighted (extrapolation from inside the chart);
//! where no tap is inside (a sliver of chart between texel centres), the nearest chart texel
//! within [`SEARCH`] texels stands in.
//!
//! Charts are the connected components of triangles sharing a vertex with the same texture
//! coordinates (bit for bit) in one material, so a model whose loader split vertices along
//! hard edges still has one chart across them. A material whose UVs tile its texture (a
//! triangle's UV range wider than the image, or charts covering it more than [`MAX_COVER`]
//! times over) is read as before: tiling has no gutters.

use std::collections::HashMap;

use glam::{Vec2, Vec4};

use crate::mesh::Mesh;
use crate::texture::Texture2D;

/// No chart's texel centre: a gutter texel.
const NONE: u32 = u32::MAX;
/// Centre of texels of two charts or more (overlapping or mirrored UVs): every one of them
/// may read it.
const SHARED: u32 = u32::MAX - 1;
/// A tile of the mask whose texels are not all of one chart (see [`Mask`]); never a texel's.
const MIXED: u32 = u32::MAX - 2;
/// log2 of a mask tile's edge in texels.
const TILE_BITS: u32 = 3;
/// Texels in a mask tile.
const TILE_TEXELS: usize = 1 << (2 * TILE_BITS);
/// Texels around a read searched for the nearest texel of the chart when none of the four
/// bilinear taps belongs to it.
pub(crate) const SEARCH: i64 = 2;
/// Texel centres tested while rasterizing a material's charts, as a multiple of its texels
/// (past it the UVs tile the texture and masking is off for that material).
const MAX_COVER: u64 = 8;

/// Chart ids of texels: 8 bits each while the mesh has fewer than 254 charts, 16 bits below
/// 65,534, 32 bits past that (below 2^32 - 3: the top three values are [`NONE`], [`SHARED`]
/// and [`MIXED`]).
enum Ids {
    Byte(Vec<u8>),
    Narrow(Vec<u16>),
    Wide(Vec<u32>),
}

impl Ids {
    #[inline]
    fn get(&self, i: usize) -> u32 {
        match self {
            Ids::Byte(v) => match v[i] {
                u8::MAX => NONE,
                0xfe => SHARED,
                0xfd => MIXED,
                id => u32::from(id),
            },
            Ids::Narrow(v) => match v[i] {
                u16::MAX => NONE,
                0xfffe => SHARED,
                0xfffd => MIXED,
                id => u32::from(id),
            },
            Ids::Wide(v) => v[i],
        }
    }

    #[inline]
    fn set(&mut self, i: usize, id: u32) {
        match self {
            // Ids past 0xfc never reach a byte mask, past 0xfffc a narrow one (see
            // `Ids::with_len`).
            Ids::Byte(v) => {
                v[i] = match id {
                    SHARED => 0xfe,
                    MIXED => 0xfd,
                    id => id as u8,
                }
            }
            Ids::Narrow(v) => {
                v[i] = match id {
                    SHARED => 0xfffe,
                    MIXED => 0xfffd,
                    id => id as u16,
                }
            }
            Ids::Wide(v) => v[i] = id,
        }
    }

    /// `n` texels of no chart, for a mesh of `charts` charts.
    fn with_len(n: usize, charts: usize) -> Option<Ids> {
        if charts < 0xfe {
            let mut v = Vec::new();
            v.try_reserve_exact(n).ok()?;
            v.resize(n, u8::MAX);
            Some(Ids::Byte(v))
        } else if charts < 0xfffe {
            let mut v = Vec::new();
            v.try_reserve_exact(n).ok()?;
            v.resize(n, u16::MAX);
            Some(Ids::Narrow(v))
        } else if charts < MIXED as usize {
            let mut v = Vec::new();
            v.try_reserve_exact(n).ok()?;
            v.resize(n, NONE);
            Some(Ids::Wide(v))
        } else {
            None
        }
    }
}

/// Which chart each texel centre of one texture belongs to, in tiles of 8x8 texels: a
/// tile whose texels are all of one chart (or of none) holds that id alone, a [`MIXED`] one
/// (along a chart's edge) its 64 ids. A 4096^2 atlas's 129 charts take about 3 MiB where a
/// byte per texel took 16 MiB, beside the tree at the bake's peak.
struct Mask {
    width: u32,
    height: u32,
    /// Tiles in a row.
    tiles_x: u32,
    /// Per tile: its texels' id, or [`MIXED`].
    tile: Ids,
    /// Per tile: where a mixed tile's ids start in `mixed`, in tiles.
    at: Vec<u32>,
    /// The ids of the mixed tiles, [`TILE_TEXELS`] each, row by row.
    mixed: Ids,
}

impl Mask {
    /// The mask of texel ids `ids`, `width` x `height` row by row, for a mesh of `charts`
    /// charts; `None` when it does not fit in memory.
    fn new(width: u32, height: u32, ids: &Ids, charts: usize) -> Option<Mask> {
        let edge = 1u32 << TILE_BITS;
        let (tiles_x, tiles_y) = (width.div_ceil(edge), height.div_ceil(edge));
        let tiles = tiles_x as usize * tiles_y as usize;
        let mut tile = Ids::with_len(tiles, charts)?;
        let mut at = Vec::new();
        at.try_reserve_exact(tiles).ok()?;
        at.resize(tiles, 0u32);
        let texels = |tx: u32, ty: u32| {
            let (x0, y0) = (tx * edge, ty * edge);
            (y0..(y0 + edge).min(height)).flat_map(move |y| (x0..(x0 + edge).min(width)).map(move |x| (x, y)))
        };
        let at_of = |x: u32, y: u32| (y as usize) * (width as usize) + x as usize;
        let mut count = 0u32;
        for ty in 0..tiles_y {
            for tx in 0..tiles_x {
                let t = (ty * tiles_x + tx) as usize;
                let first = ids.get(at_of(tx * edge, ty * edge));
                if texels(tx, ty).all(|(x, y)| ids.get(at_of(x, y)) == first) {
                    tile.set(t, first);
                } else {
                    tile.set(t, MIXED);
                    at[t] = count;
                    count = count.checked_add(1)?;
                }
            }
        }
        let mut mixed = Ids::with_len(count as usize * TILE_TEXELS, charts)?;
        for t in 0..tiles {
            if tile.get(t) == MIXED {
                let (tx, ty) = (t as u32 % tiles_x, t as u32 / tiles_x);
                let base = at[t] as usize * TILE_TEXELS;
                for (x, y) in texels(tx, ty) {
                    mixed.set(base + Mask::in_tile(x, y), ids.get(at_of(x, y)));
                }
            }
        }
        Some(Mask { width, height, tiles_x, tile, at, mixed })
    }

    /// Where texel `(x, y)` lies in its tile.
    #[inline]
    fn in_tile(x: u32, y: u32) -> usize {
        let m = (1u32 << TILE_BITS) - 1;
        (((y & m) << TILE_BITS) | (x & m)) as usize
    }

    #[inline]
    fn id(&self, x: u32, y: u32) -> u32 {
        let t = ((y >> TILE_BITS) * self.tiles_x + (x >> TILE_BITS)) as usize;
        match self.tile.get(t) {
            MIXED => self.mixed.get(self.at[t] as usize * TILE_TEXELS + Mask::in_tile(x, y)),
            id => id,
        }
    }
}

/// The charts of a mesh's textured materials, and chart-bounded texture reads.
pub(crate) struct Charts {
    /// Chart of each triangle (meaningful only where its material has a mask).
    chart: Vec<u32>,
    /// Per material: the texel mask, or `None` (no texture, tiling UVs, or no UVs).
    masks: Vec<Option<Mask>>,
}

/// Union-find with path halving.
fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[parent[i as usize] as usize];
        parent[i as usize] = p;
        i = p;
    }
    i
}

impl Charts {
    /// The charts of `mesh` (no masks when it has no UVs).
    pub(crate) fn new(mesh: &Mesh) -> Charts {
        let nt = mesh.triangles.len();
        let Some(uvs) = mesh.uvs.as_ref() else {
            return Charts { chart: vec![0; nt], masks: mesh.materials.iter().map(|_| None).collect() };
        };
        // Vertices keyed by (material, UV bits): triangles sharing one are in one chart.
        let mut parent: Vec<u32> = (0..nt as u32).collect();
        let mut first: HashMap<(usize, u64), u32> = HashMap::with_capacity(nt * 2);
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let material = mesh.material_of(t);
            for &v in tri {
                let uv = uvs[v as usize];
                let key = (material, u64::from(uv.x.to_bits()) << 32 | u64::from(uv.y.to_bits()));
                match first.get(&key) {
                    Some(&o) => {
                        let (a, b) = (find(&mut parent, o), find(&mut parent, t as u32));
                        if a != b {
                            parent[a.max(b) as usize] = a.min(b);
                        }
                    }
                    None => {
                        first.insert(key, t as u32);
                    }
                }
            }
        }
        // Charts numbered densely, in the order of their first triangles.
        let mut number: HashMap<u32, u32> = HashMap::new();
        let chart: Vec<u32> = (0..nt as u32)
            .map(|t| {
                let root = find(&mut parent, t);
                let next = number.len() as u32;
                *number.entry(root).or_insert(next)
            })
            .collect();
        let charts = number.len();
        let masks = (0..mesh.materials.len())
            .map(|m| {
                let tex = mesh.materials[m].texture.as_deref()?;
                rasterize(mesh, uvs, &chart, m, tex, charts)
            })
            .collect();
        Charts { chart, masks }
    }

    /// The texture of triangle `tri` (material `material`) read at `uv`: bilinear over the
    /// taps of its own chart (see the module docs); a plain bilinear read where the material
    /// has no mask.
    pub(crate) fn bilinear(&self, tex: &Texture2D, material: usize, tri: usize, uv: Vec2) -> Vec4 {
        let Some(mask) = self.masks.get(material).and_then(Option::as_ref) else {
            return tex.bilinear(uv);
        };
        if mask.width != tex.width || mask.height != tex.height || !uv.is_finite() {
            return tex.bilinear(uv);
        }
        let chart = self.chart[tri];
        let ok = |x: u32, y: u32| {
            let id = mask.id(x, y);
            id == chart || id == SHARED
        };
        let (w, h) = (i64::from(tex.width), i64::from(tex.height));
        let x = uv.x * tex.width as f32 - 0.5;
        let y = (1.0 - uv.y) * tex.height as f32 - 0.5;
        let (xf, yf) = (x.floor(), y.floor());
        let (fx, fy) = (x - xf, y - yf);
        let (xi, yi) = (xf as i64, yf as i64);
        let mut acc = Vec4::ZERO;
        let mut wsum = 0.0f32;
        let mut any: Option<(f32, [u8; 4])> = None;
        for (dx, dy, wt) in
            [(0, 0, (1.0 - fx) * (1.0 - fy)), (1, 0, fx * (1.0 - fy)), (0, 1, (1.0 - fx) * fy), (1, 1, fx * fy)]
        {
            let (tx, ty) = ((xi + dx).rem_euclid(w) as u32, (yi + dy).rem_euclid(h) as u32);
            if !ok(tx, ty) {
                continue;
            }
            let c = tex.texel(0, tx, ty);
            acc += Vec4::from_array(c.map(f32::from)) * wt;
            wsum += wt;
            if any.is_none_or(|(bw, _)| wt > bw) {
                any = Some((wt, c));
            }
        }
        if wsum > 1e-6 {
            return acc / (wsum * 255.0);
        }
        if let Some((_, c)) = any {
            return Vec4::from_array(c.map(f32::from)) / 255.0;
        }
        // No tap is the chart's: its nearest texel within SEARCH texels.
        let mut best: Option<(f32, [u8; 4])> = None;
        for dy in -SEARCH..=SEARCH + 1 {
            for dx in -SEARCH..=SEARCH + 1 {
                let (tx, ty) = ((xi + dx).rem_euclid(w) as u32, (yi + dy).rem_euclid(h) as u32);
                if !ok(tx, ty) {
                    continue;
                }
                let d = (Vec2::new((xi + dx) as f32, (yi + dy) as f32) - Vec2::new(x, y)).length_squared();
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, tex.texel(0, tx, ty)));
                }
            }
        }
        match best {
            Some((_, c)) => Vec4::from_array(c.map(f32::from)) / 255.0,
            None => tex.bilinear(uv),
        }
    }

    /// Whether texel `(x, y)` (wrapped into the texture) may be read for triangle `tri` of
    /// `material`: it belongs to the triangle's chart, or the material has no mask.
    pub(crate) fn readable(&self, material: usize, tri: usize, x: u32, y: u32) -> bool {
        match self.masks.get(material).and_then(Option::as_ref) {
            Some(mask) if x < mask.width && y < mask.height => {
                let id = mask.id(x, y);
                id == self.chart[tri] || id == SHARED
            }
            _ => true,
        }
    }

    /// Whether `material`'s reads are bounded by charts (then a read may reach [`SEARCH`]
    /// texels beyond its bilinear taps).
    #[cfg(test)]
    pub(crate) fn masked(&self, material: usize) -> bool {
        matches!(self.masks.get(material), Some(Some(_)))
    }

    /// How many charts the masked materials hold (for reports and tests).
    #[cfg(test)]
    pub(crate) fn chart_count(&self) -> usize {
        let mut c: Vec<u32> = self.chart.clone();
        c.sort_unstable();
        c.dedup();
        c.len()
    }
}

/// The texel mask of material `m`: each texel centre inside a UV triangle takes that
/// triangle's chart (or [`SHARED`] when two charts cover it). `None` when the UVs tile the
/// texture or the mask would not fit the memory budget.
fn rasterize(mesh: &Mesh, uvs: &[Vec2], chart: &[u32], m: usize, tex: &Texture2D, charts: usize) -> Option<Mask> {
    let (w, h) = (tex.width, tex.height);
    let texels = u64::from(w) * u64::from(h);
    let mut ids = Ids::with_len(texels as usize, charts)?;
    let mut tested = 0u64;
    for (t, tri) in mesh.triangles.iter().enumerate() {
        if mesh.material_of(t) != m {
            continue;
        }
        let q = tri.map(|v| {
            let uv = uvs[v as usize];
            Vec2::new(uv.x * w as f32, (1.0 - uv.y) * h as f32)
        });
        if !q.iter().all(|p| p.is_finite()) {
            return None;
        }
        let lo = q[0].min(q[1]).min(q[2]);
        let hi = q[0].max(q[1]).max(q[2]);
        if hi.x - lo.x > w as f32 || hi.y - lo.y > h as f32 {
            return None; // tiling
        }
        let (x0, x1) = ((lo.x - 0.5).ceil() as i64, (hi.x - 0.5).floor() as i64);
        let (y0, y1) = ((lo.y - 0.5).ceil() as i64, (hi.y - 0.5).floor() as i64);
        if x1 < x0 || y1 < y0 {
            continue;
        }
        tested += ((x1 - x0 + 1) * (y1 - y0 + 1)) as u64;
        if tested > MAX_COVER * texels + 1024 {
            return None; // tiling, or charts piled many times over
        }
        let (e1, e2) = (q[1] - q[0], q[2] - q[0]);
        let det = e1.perp_dot(e2);
        if det.abs() < 1e-12 {
            continue;
        }
        let c = chart[t];
        for y in y0..=y1 {
            for x in x0..=x1 {
                let d = Vec2::new(x as f32 + 0.5, y as f32 + 0.5) - q[0];
                let (b1, b2) = (d.perp_dot(e2) / det, e1.perp_dot(d) / det);
                // A centre on a shared edge goes to both triangles (a tolerance of a
                // millionth of the triangle).
                if b1 < -1e-6 || b2 < -1e-6 || b1 + b2 > 1.0 + 1e-6 {
                    continue;
                }
                let i = (y.rem_euclid(i64::from(h)) as u64 * u64::from(w) + x.rem_euclid(i64::from(w)) as u64) as usize;
                let id = match ids.get(i) {
                    NONE => c,
                    id if id == c => c,
                    _ => SHARED,
                };
                ids.set(i, id);
            }
        }
    }
    // The texel ids go into tiles, and the texels' array is freed.
    Mask::new(w, h, &ids, charts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Material;
    use glam::Vec3;
    use std::sync::Arc;

    /// Two unit squares side by side in model space, mapped to two UV islands with a
    /// gutter of `gap` texels between them in a `n`x`n` texture.
    fn two_islands(n: u32, gap: u32, tex: Texture2D) -> Mesh {
        let s = n as f32;
        // Island k: the model's square [k, k + 1] x [0, 1], at texels 4 + k * (16 + gap)
        // onwards, 16 texels wide.
        let (mut positions, mut uvs, mut triangles) = (Vec::new(), Vec::new(), Vec::new());
        for k in 0..2u32 {
            let u0 = (4 + k * (16 + gap)) as f32 / s;
            let base = positions.len() as u32;
            for (x, y) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
                positions.push(Vec3::new(k as f32 + x, y, 0.0));
                uvs.push(Vec2::new(u0 + x * 16.0 / s, (4.0 + y * 16.0) / s));
            }
            triangles.extend([[base, base + 1, base + 2], [base, base + 2, base + 3]]);
        }
        let mut m = Mesh::from_arrays(positions, triangles, Some(uvs), None).unwrap();
        m.materials = vec![Material { texture: Some(Arc::new(tex)), ..Material::default() }];
        m.triangle_materials = vec![0; 4];
        m
    }

    fn texture(n: u32, f: impl Fn(u32, u32) -> [u8; 4]) -> Texture2D {
        let px: Vec<u8> = (0..n * n).flat_map(|i| f(i % n, i / n)).collect();
        Texture2D::from_rgba8(n, n, px).unwrap()
    }

    #[test]
    fn islands_are_charts_and_their_texels_are_masked() {
        let tex = texture(64, |_, _| [255; 4]);
        let m = two_islands(64, 3, tex);
        let c = Charts::new(&m);
        assert_eq!(c.chart_count(), 2);
        assert!(c.masked(0));
        let mask = c.masks[0].as_ref().unwrap();
        // Island A spans texel columns 4..20 (centres 4.5..19.5), rows 44..60 from the top.
        let own = (0..64 * 64).filter(|&i| mask.id(i % 64, i / 64) == c.chart[0]).count();
        assert_eq!(own, 16 * 16);
        assert_eq!(mask.id(3, 50), NONE);
        assert_eq!(mask.id(21, 50), NONE, "the gutter");
        assert_eq!(mask.id(19, 50), c.chart[0]);
        assert_eq!(mask.id(23, 50), c.chart[2]);
    }

    #[test]
    fn reads_at_a_chart_edge_take_no_gutter() {
        // Charts of colour (200, 120, 40), black gutters.
        let n = 64;
        let m0 = two_islands(n, 3, texture(n, |_, _| [0, 0, 0, 255]));
        let c = Charts::new(&m0);
        let mask = c.masks[0].as_ref().unwrap();
        let ids: Vec<u32> = (0..n * n).map(|i| mask.id(i % n, i / n)).collect();
        let tex =
            texture(n, |x, y| if ids[(y * n + x) as usize] == NONE { [0, 0, 0, 255] } else { [200, 120, 40, 255] });
        // On the chart's very edge and corner, and inside.
        for uv in [
            Vec2::new(4.0 / 64.0, 0.2),
            Vec2::new(20.0 / 64.0, 0.25),
            Vec2::new(4.0 / 64.0, 4.0 / 64.0),
            Vec2::new(0.2, 0.2),
        ] {
            let plain = tex.bilinear(uv);
            let read = c.bilinear(&tex, 0, 0, uv);
            let want = Vec4::new(200.0, 120.0, 40.0, 255.0) / 255.0;
            assert!((read - want).abs().max_element() < 1e-6, "{uv}: {read} (plain bilinear {plain})");
        }
        // The plain read at the edge is darkened (the test can fail).
        assert!(tex.bilinear(Vec2::new(4.0 / 64.0, 0.2)).x < 0.7 * 200.0 / 255.0);
    }

    #[test]
    fn byte_narrow_and_wide_ids_hold_the_same() {
        // The largest id each width holds: a mesh of `charts` charts numbers them below it.
        for (charts, top) in [(0xfd, 0xfc), (0xfe, 0xfd), (0xfffd, 0xfffc), (0xfffe, 0xfffd), (1 << 20, 1 << 19)] {
            let mut ids = Ids::with_len(4, charts).unwrap();
            let kind = match ids {
                Ids::Byte(_) => 1,
                Ids::Narrow(_) => 2,
                Ids::Wide(_) => 4,
            };
            assert_eq!(
                kind,
                if charts < 0xfe {
                    1
                } else if charts < 0xfffe {
                    2
                } else {
                    4
                },
                "{charts}"
            );
            assert_eq!(ids.get(0), NONE);
            ids.set(1, top);
            ids.set(2, SHARED);
            ids.set(3, MIXED);
            assert_eq!([ids.get(0), ids.get(1), ids.get(2), ids.get(3)], [NONE, top, SHARED, MIXED], "{charts}");
        }
    }

    #[test]
    fn tiled_masks_hold_every_texels_id() {
        // Texel ids as dense arrays (the oracle), in sizes that are and are not whole tiles,
        // of every width: whole tiles of one id, of none, shared, and tiles of mixed ids.
        for (w, h) in [(16u32, 16u32), (13, 7), (1, 1), (64, 9)] {
            for charts in [3usize, 0x1000, 1 << 20] {
                let mut ids = Ids::with_len((w * h) as usize, charts).unwrap();
                let want = |x: u32, y: u32| match (x / 8 + y / 8) % 4 {
                    0 => NONE,
                    1 => 2,
                    2 => SHARED,
                    _ => [0, 1, 2, NONE, SHARED][((x * 7 + y * 3) % 5) as usize],
                };
                for y in 0..h {
                    for x in 0..w {
                        ids.set((y * w + x) as usize, want(x, y));
                    }
                }
                let mask = Mask::new(w, h, &ids, charts).unwrap();
                for y in 0..h {
                    for x in 0..w {
                        assert_eq!(mask.id(x, y), want(x, y), "{w}x{h}, {charts} charts: ({x}, {y})");
                    }
                }
                let mixed = (0..mask.at.len()).filter(|&t| mask.tile.get(t) == MIXED).count();
                assert!(mixed < mask.at.len() || w * h < 64, "{w}x{h}: whole tiles of one id are not mixed");
            }
        }
    }

    #[test]
    fn tiling_uvs_are_not_masked() {
        let tex = texture(8, |_, _| [9; 4]);
        let positions = vec![Vec3::ZERO, Vec3::X, Vec3::Y];
        let uvs = vec![Vec2::ZERO, Vec2::new(30.0, 0.0), Vec2::new(0.0, 30.0)];
        let mut m = Mesh::from_arrays(positions, vec![[0, 1, 2]], Some(uvs), None).unwrap();
        m.materials = vec![Material { texture: Some(Arc::new(tex)), ..Material::default() }];
        m.triangle_materials = vec![0];
        assert!(!Charts::new(&m).masked(0));
    }
}
