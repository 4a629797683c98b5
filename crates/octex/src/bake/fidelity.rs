//! How faithfully an octex reproduces the textures it was baked from: its values at the
//! surface points under the texels' centres, against the texels.

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::mesh::Mesh;
use crate::tree::{ChannelType, Octex};

/// Texel centres measured at most, over all triangles (the rest are skipped, evenly: a
/// texture tiled thousands of times over a model would otherwise take minutes).
const MAX_CENTRES: u64 = 16 << 20;

/// What [`texel_fidelity`] found.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TexelFidelity {
    /// Texel centres measured (a texel counts once for each triangle its centre lies on,
    /// so a tiled texture counts once per repeat).
    pub texels: u64,
    /// Peak signal-to-noise ratio over their colour components (red, green, blue; the
    /// mean of the three for a scalar channel), in dB; infinite when every one is exact.
    pub psnr_db: f64,
    /// The largest difference of one component, in 1/255 steps.
    pub max_error: f32,
    /// The share of texels whose every component is within 1/255.
    pub exact_share: f64,
}

/// Compares `octex` (channel `channel`) with the textures of `mesh` at every texel centre
/// that lies inside one of the mesh's UV triangles: the octex is read at the surface point
/// under the centre with the triangle's normal (the finest level, no filtering), as a
/// renderer magnifying the surface would read it. Materials without a texture are skipped.
pub fn texel_fidelity(mesh: &Mesh, octex: &Octex, channel: usize) -> TexelFidelity {
    let Some(uvs) = mesh.uvs.as_ref() else {
        return TexelFidelity { psnr_db: f64::INFINITY, exact_share: 1.0, ..TexelFidelity::default() };
    };
    let scalar = octex.channels.get(channel).is_some_and(|c| c.desc.ty == ChannelType::F32);
    // Centres per triangle first, to thin them evenly past MAX_CENTRES.
    let spans: Vec<u64> = (0..mesh.triangles.len())
        .map(|t| {
            let Some(tex) = mesh.materials.get(mesh.material_of(t)).and_then(|m| m.texture.as_deref()) else {
                return 0;
            };
            let q = texel_space(mesh, uvs, t, tex.width, tex.height);
            let (lo, hi) = (q[0].min(q[1]).min(q[2]), q[0].max(q[1]).max(q[2]));
            if !(lo.is_finite() && hi.is_finite()) {
                return 0;
            }
            let (nx, ny) = ((hi.x - lo.x + 1.0) as u64, (hi.y - lo.y + 1.0) as u64);
            nx.saturating_mul(ny)
        })
        .collect();
    let total: u64 = spans.iter().sum();
    let stride = total.div_ceil(MAX_CENTRES).max(1);
    let (count, sq, max, exact) = (0..mesh.triangles.len())
        .into_par_iter()
        .map(|t| {
            let mut acc = (0u64, 0.0f64, 0.0f32, 0u64);
            let Some(tex) = mesh.materials.get(mesh.material_of(t)).and_then(|m| m.texture.as_deref()) else {
                return acc;
            };
            let q = texel_space(mesh, uvs, t, tex.width, tex.height);
            let (e1, e2) = (q[1] - q[0], q[2] - q[0]);
            let det = e1.perp_dot(e2);
            if spans[t] == 0 || det.abs() < 1e-12 || !det.is_finite() {
                return acc;
            }
            let tri = mesh.triangle(t);
            let normal = (tri[1] - tri[0]).cross(tri[2] - tri[0]).normalize_or_zero();
            let (lo, hi) = (q[0].min(q[1]).min(q[2]), q[0].max(q[1]).max(q[2]));
            let (x0, x1) = ((lo.x - 0.5).ceil() as i64, (hi.x - 0.5).floor() as i64);
            let (y0, y1) = ((lo.y - 0.5).ceil() as i64, (hi.y - 0.5).floor() as i64);
            let mut k = t as u64;
            for y in y0..=y1 {
                for x in x0..=x1 {
                    k += 1;
                    if k % stride != 0 {
                        continue;
                    }
                    let d = Vec2::new(x as f32 + 0.5, y as f32 + 0.5) - q[0];
                    let (b1, b2) = (d.perp_dot(e2) / det, e1.perp_dot(d) / det);
                    if b1 < 0.0 || b2 < 0.0 || b1 + b2 > 1.0 {
                        continue;
                    }
                    let p: Vec3 = tri[0] * (1.0 - b1 - b2) + tri[1] * b1 + tri[2] * b2;
                    let texel = tex.texel(
                        0,
                        x.rem_euclid(i64::from(tex.width)) as u32,
                        y.rem_euclid(i64::from(tex.height)) as u32,
                    );
                    let want = texel.map(|c| f32::from(c) / 255.0);
                    let got = octex.get_value(p, (normal != Vec3::ZERO).then_some(normal), channel);
                    let diffs: Vec<f32> = if scalar {
                        vec![got[0] - (want[0] + want[1] + want[2]) / 3.0]
                    } else {
                        (0..3).map(|c| got[c] - want[c]).collect()
                    };
                    let worst = diffs.iter().fold(0.0f32, |m, d| m.max(d.abs() * 255.0));
                    acc.0 += 1;
                    acc.1 += diffs.iter().map(|d| f64::from(*d) * f64::from(*d)).sum::<f64>() / diffs.len() as f64;
                    acc.2 = acc.2.max(worst);
                    acc.3 += u64::from(worst <= 1.0 + 1e-3);
                }
            }
            acc
        })
        .reduce(|| (0, 0.0, 0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1, a.2.max(b.2), a.3 + b.3));
    let mse = if count > 0 { sq / count as f64 } else { 0.0 };
    TexelFidelity {
        texels: count,
        psnr_db: if mse > 0.0 { 10.0 * (1.0 / mse).log10() } else { f64::INFINITY },
        max_error: max,
        exact_share: if count > 0 { exact as f64 / count as f64 } else { 1.0 },
    }
}

/// Triangle `t`'s texture coordinates in texel units of a `w`x`h` texture (x right, y down,
/// centres at half-integers).
fn texel_space(mesh: &Mesh, uvs: &[Vec2], t: usize, w: u32, h: u32) -> [Vec2; 3] {
    mesh.triangles[t].map(|v| {
        let uv = uvs[v as usize];
        Vec2::new(uv.x * w as f32, (1.0 - uv.y) * h as f32)
    })
}
