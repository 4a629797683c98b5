//! Shading: what texturing gives a surface sample, and the lighting model.
//!
//! A [`Texturing`] turns a [`SurfaceSample`] (reference position and normal, footprint, UVs)
//! into [`ShadeInputs`] (linear diffuse and specular colour, roughness, bump slope); the
//! renderer then lights it: a key light from above-left of the camera, an ambient term and a
//! normalized Blinn-Phong highlight.

use glam::{Vec2, Vec3};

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

/// What texturing decides at a sample; colours are linear.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadeInputs {
    /// Diffuse albedo, linear.
    pub diffuse: Vec3,
    /// Specular colour, linear.
    pub specular: Vec3,
    /// Roughness in (0, 1].
    pub roughness: f32,
    /// Derivatives of the bump height (model units) per unit barycentric step along the
    /// reference triangle's two edges; zero for no bump.
    pub bump_du: f32,
    /// See `bump_du`.
    pub bump_dv: f32,
    /// Multiplies the final colour (the cell view darkens cell edges with it).
    pub shade_scale: f32,
}

/// Specular colour used where no `specular` channel exists (a dielectric's 4%).
pub const DEFAULT_SPECULAR: f32 = 0.04;
/// Roughness used where no `roughness` channel exists.
pub const DEFAULT_ROUGHNESS: f32 = 0.5;

impl Default for ShadeInputs {
    fn default() -> Self {
        ShadeInputs {
            diffuse: Vec3::splat(0.8),
            specular: Vec3::splat(DEFAULT_SPECULAR),
            roughness: DEFAULT_ROUGHNESS,
            bump_du: 0.0,
            bump_dv: 0.0,
            shade_scale: 1.0,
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

/// The lights, in world space.
#[derive(Debug, Clone, Copy)]
pub struct Lighting {
    /// Unit direction towards the key light.
    pub key_dir: Vec3,
    /// Key light intensity (linear).
    pub key: Vec3,
    /// Ambient intensity (linear).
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
    /// to the eye. Returns linear RGB.
    #[inline]
    pub fn shade(&self, inp: &ShadeInputs, n: Vec3, v: Vec3) -> Vec3 {
        let l = self.key_dir;
        let ndl = n.dot(l).max(0.0);
        // A softened ambient: surfaces facing away from the key get a little less.
        let amb = self.ambient * (0.75 + 0.25 * n.dot(l));
        let mut c = inp.diffuse * (amb + self.key * ndl);
        if ndl > 0.0 && inp.specular != Vec3::ZERO {
            let r = inp.roughness.clamp(0.02, 1.0);
            let shin = (2.0 / (r * r) - 2.0).clamp(1.0, 4096.0);
            let hv = (l + v).normalize_or_zero();
            let ndh = n.dot(hv).max(0.0);
            c += inp.specular * self.key * ((shin + 8.0) / 8.0 * ndh.powf(shin) * ndl);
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
