//! Shading: what texturing gives a surface sample, and the lighting model.
//!
//! A [`Texturing`] turns a [`SurfaceSample`] (reference position and normal, footprint, UVs)
//! into [`ShadeInputs`] (linear base colour, metallic, roughness, dielectric specular, bump
//! slope); the renderer then lights it with the glTF metallic-roughness BRDF
//! ([`crate::brdf`]): a key light from above-left of the camera and a uniform environment.

use std::f32::consts::PI;

use glam::{Vec2, Vec3};

use crate::brdf::MetallicRoughness;

/// Everything a texture lookup may use at one sample.
#[derive(Debug, Clone, Copy, Default)]
pub struct SurfaceSample {
    /// Reference-pose position (the octex texture coordinate).
    pub reference: Vec3,
    /// Reference-pose unit normal (picks among normal-tagged samples).
    pub reference_normal: Vec3,
    /// Model-space footprint width of the sample (from screen-space derivatives of the
    /// reference position, scaled to the sample spacing).
    pub width: f32,
    /// Reference-position change over one pixel to the right and one pixel down.
    pub dp_dx: Vec3,
    /// See `dp_dx`.
    pub dp_dy: Vec3,
    /// Texture coordinates (zero without UVs).
    pub uv: Vec2,
    /// UV change over one pixel right and down, scaled to the sample spacing.
    pub duv_dx: Vec2,
    /// See `duv_dx`.
    pub duv_dy: Vec2,
    /// The reference triangle's edges `p1 - p0` and `p2 - p0` (bump directions).
    pub ref_edges: [Vec3; 2],
    /// Material index of the triangle.
    pub material: u32,
    /// Triangle index.
    pub triangle: u32,
}

/// What texturing decides at a sample: the parameters of the glTF metallic-roughness BRDF
/// ([`crate::brdf`]) and a bump; colours are linear.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadeInputs {
    /// Base colour, linear: the albedo of dielectrics, the reflectance of metals.
    pub base_color: Vec3,
    /// 0 (dielectric) to 1 (metal).
    pub metallic: f32,
    /// Perceptual roughness in 0..1 (`α = roughness²`).
    pub roughness: f32,
    /// A dielectric's reflectance at normal incidence, linear ([`DEFAULT_SPECULAR`] unless a
    /// `specular` channel says otherwise).
    pub specular: Vec3,
    /// Derivatives of the bump height (model units) per unit barycentric step along the
    /// reference triangle's two edges; zero for no bump.
    pub bump_du: f32,
    /// See `bump_du`.
    pub bump_dv: f32,
    /// Multiplies the final colour (the cell view darkens cell edges with it).
    pub shade_scale: f32,
}

/// A dielectric's reflectance at normal incidence where no `specular` channel exists (4%,
/// glTF's value for an index of refraction of 1.5).
pub const DEFAULT_SPECULAR: f32 = 0.04;
/// Roughness used where no `roughness` channel exists.
pub const DEFAULT_ROUGHNESS: f32 = 0.5;
/// Metallic used where no `metallic` channel exists.
pub const DEFAULT_METALLIC: f32 = 0.0;

impl Default for ShadeInputs {
    fn default() -> Self {
        ShadeInputs {
            base_color: Vec3::splat(0.8),
            metallic: DEFAULT_METALLIC,
            roughness: DEFAULT_ROUGHNESS,
            specular: Vec3::splat(DEFAULT_SPECULAR),
            bump_du: 0.0,
            bump_dv: 0.0,
            shade_scale: 1.0,
        }
    }
}

impl ShadeInputs {
    /// The BRDF these inputs describe.
    pub fn material(&self) -> MetallicRoughness {
        MetallicRoughness {
            base_color: self.base_color,
            metallic: self.metallic,
            roughness: self.roughness,
            specular: self.specular,
        }
    }
}

/// A source of surface attributes: material colours, UV textures, an octex.
pub trait Texturing: Sync {
    /// A per-thread cursor (holds lookup caches such as an octex accessor).
    fn cursor(&self) -> Box<dyn TextureCursor + '_>;
}

/// Evaluates texturing at samples, one thread at a time.
pub trait TextureCursor {
    /// Fills `out` for sample `s`; returns how many texture lookups it made.
    fn evaluate(&mut self, s: &SurfaceSample, out: &mut ShadeInputs) -> u32;
}

/// sRGB display value to linear.
#[inline]
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear to sRGB display value (input clamped to [0, 1]).
#[inline]
pub fn linear_to_srgb(c: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// sRGB colour to linear, per component.
#[inline]
pub fn srgb3_to_linear(c: [f32; 4]) -> Vec3 {
    Vec3::new(srgb_to_linear(c[0]), srgb_to_linear(c[1]), srgb_to_linear(c[2]))
}

/// Bump slopes by central differences of `height` (a filtered lookup, model units) along
/// the reference triangle's edges, with a step of the sample footprint (so the bump is
/// filtered like the colour). Returns `(d/du, d/dv, lookups)`.
pub fn bump_slopes(s: &SurfaceSample, mut height: impl FnMut(Vec3) -> f32) -> (f32, f32, u32) {
    let mut out = [0.0f32; 2];
    let h = s.width.max(1e-7);
    for (k, e) in s.ref_edges.iter().enumerate() {
        let len = e.length();
        if len <= 0.0 {
            continue;
        }
        let dir = *e / len;
        let d = (height(s.reference + dir * h) - height(s.reference - dir * h)) / (2.0 * h);
        out[k] = d * len;
    }
    (out[0], out[1], 4)
}

/// The lights, in world space: a directional key light and a uniform white environment.
#[derive(Debug, Clone, Copy)]
pub struct Lighting {
    /// Unit direction towards the key light.
    pub key_dir: Vec3,
    /// Key light intensity (linear): the radiance a white Lambertian surface facing the light
    /// reflects (so the irradiance is `π key`).
    pub key: Vec3,
    /// Environment radiance (linear), the same from every direction.
    pub ambient: Vec3,
}

impl Lighting {
    /// A key light above, left of and in front of the camera (basis: right, up, backward).
    pub fn for_camera(right: Vec3, up: Vec3, back: Vec3) -> Lighting {
        Lighting {
            key_dir: (-0.45 * right + 0.65 * up + 0.6 * back).normalize(),
            key: Vec3::splat(0.9),
            ambient: Vec3::splat(0.16),
        }
    }

    /// Lights a sample: `n` the (bumped, viewer-facing) unit normal, `v` the unit direction
    /// to the eye. Returns linear RGB: `π f(l, v) key (n·l)` for the key light plus what the
    /// environment reflects ([`MetallicRoughness::ambient`]), the environment dimmed a little on the
    /// side facing away from the key (a soft sky, so shapes read in the shadow).
    #[inline]
    pub fn shade(&self, inp: &ShadeInputs, n: Vec3, v: Vec3) -> Vec3 {
        let m = inp.material();
        // Interpolated normals may face slightly away from the eye; lift the view direction
        // to just above the surface so the BRDF stays defined there.
        let nv = n.dot(v);
        let v = if nv < 1e-3 { (v + n * (1e-3 - nv)).normalize_or_zero() } else { v };
        let l = self.key_dir;
        let nl = n.dot(l);
        let mut c = self.ambient * (0.75 + 0.25 * nl) * m.ambient(n.dot(v).max(1e-3));
        if nl > 0.0 {
            c += PI * m.eval(n, l, v) * self.key * nl;
        }
        c * inp.shade_scale
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_round_trip() {
        for i in 0..=20 {
            let c = i as f32 / 20.0;
            assert!((linear_to_srgb(srgb_to_linear(c)) - c).abs() < 1e-5);
        }
        assert!((srgb_to_linear(0.5) - 0.214).abs() < 1e-3);
    }

    #[test]
    fn bump_slope_of_a_linear_height_is_its_gradient_along_the_edges() {
        let s = SurfaceSample {
            reference: Vec3::new(0.2, 0.3, 0.0),
            width: 0.01,
            ref_edges: [Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 0.5, 0.0)],
            ..Default::default()
        };
        let (du, dv, _) = bump_slopes(&s, |p| 3.0 * p.x - p.y);
        assert!((du - 6.0).abs() < 1e-3 && (dv + 0.5).abs() < 1e-3, "{du} {dv}");
    }
}
