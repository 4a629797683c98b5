//! The glTF 2.0 metallic-roughness BRDF (glTF specification, appendix B): a Lambertian
//! diffuse lobe and a GGX (Trowbridge-Reitz) microfacet specular lobe with the separable
//! Smith masking-shadowing term and Schlick's Fresnel.
//!
//! With `α = roughness²`, `F0 = mix(specular, base_color, metallic)` (`specular` is a
//! dielectric's reflectance at normal incidence, 0.04 unless a `specular` channel says
//! otherwise) and `c_diff = base_color (1 - metallic)`:
//!
//! ```text
//! f(l, v) = (1 - F(v·h)) c_diff / π  +  F(v·h) D(n·h) V(n·l, n·v)
//! D(x)    = α² / (π ((x²)(α² - 1) + 1)²)
//! V(a, b) = G1(a) G1(b) / (4 a b),   G1(x) = 2x / (x + sqrt(α² + (1 - α²) x²))
//! F(x)    = F0 + (1 - F0)(1 - x)⁵
//! ```
//!
//! Ambient light is a uniform white environment, and what it reflects is the BRDF's
//! directional albedo `∫ f (n·l) dω_l`, exactly (up to quadrature): the specular lobe gives
//! `F0 A + B` (the split-sum factors of Karis 2013), the diffuse lobe
//! `c_diff (1 - F0) E_d(n·v)` with `E_d = ∫ (1 - (1 - v·h)⁵) (n·l) / π dω_l` (which does not
//! depend on roughness). Both are tables (`brdf_tables.rs`: 32 x 32 over `n·v` and `α`, and
//! 32 over `n·v`, read bilinearly), integrated by this module's tests, which check that the
//! file holds what the integrators give and rewrite it when asked.

use glam::Vec3;
use std::f32::consts::PI;

use crate::brdf_tables::{ENV_AB, ENV_D};

/// Smallest roughness used: below it, GGX is a near-delta lobe that a point light turns into
/// a sub-pixel sparkle (and `α² = roughness⁴` underflows the table).
pub const MIN_ROUGHNESS: f32 = 0.03;

/// The parameters of the BRDF at one surface point; colours linear.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetallicRoughness {
    /// Base colour (the albedo of dielectrics, the reflectance of metals), linear.
    pub base_color: Vec3,
    /// 0 (dielectric) to 1 (metal).
    pub metallic: f32,
    /// Perceptual roughness, 0..1 (clamped below at [`MIN_ROUGHNESS`]); `α = roughness²`.
    pub roughness: f32,
    /// Dielectric reflectance at normal incidence (0.04 for most non-metals).
    pub specular: Vec3,
}

impl MetallicRoughness {
    /// `α`, the GGX width: roughness squared, roughness clamped to `MIN_ROUGHNESS..=1`.
    #[inline]
    pub fn alpha(&self) -> f32 {
        let r = if self.roughness.is_finite() { self.roughness.clamp(MIN_ROUGHNESS, 1.0) } else { 1.0 };
        r * r
    }

    /// Reflectance at normal incidence: `mix(specular, base_color, metallic)`.
    #[inline]
    pub fn f0(&self) -> Vec3 {
        let m = self.metallic_clamped();
        self.specular.lerp(self.base_color, m)
    }

    /// The diffuse colour: `base_color (1 - metallic)`.
    #[inline]
    pub fn diffuse_color(&self) -> Vec3 {
        self.base_color * (1.0 - self.metallic_clamped())
    }

    #[inline]
    fn metallic_clamped(&self) -> f32 {
        if self.metallic.is_finite() {
            self.metallic.clamp(0.0, 1.0)
        } else {
            0.0
        }
    }

    /// The BRDF `f(l, v)` for unit normal `n`, unit direction to the light `l` and unit
    /// direction to the eye `v` (per steradian; zero when either is below the surface).
    #[inline]
    pub fn eval(&self, n: Vec3, l: Vec3, v: Vec3) -> Vec3 {
        let (d, s) = self.eval_lobes(n, l, v);
        d + s
    }

    /// [`eval`](Self::eval) split into its diffuse and specular lobes.
    ///
    /// Each lobe conserves energy on its own (the diffuse one reflects at most `c_diff`, the
    /// specular one at most 1), but glTF's sum does not quite: at
    /// grazing views of a white, smooth dielectric it reflects more than it receives (about
    /// 1.5 at `n·v = 0.1`, roughness 0.1), because `1 - F(v·h)` takes from the diffuse lobe
    /// only what the specular lobe reflects towards `h`. That is the standard, kept as it is
    /// so that renders agree with glTF viewers.
    #[inline]
    pub fn eval_lobes(&self, n: Vec3, l: Vec3, v: Vec3) -> (Vec3, Vec3) {
        let (nl, nv) = (n.dot(l), n.dot(v));
        if nl <= 0.0 || nv <= 0.0 {
            return (Vec3::ZERO, Vec3::ZERO);
        }
        let h = (l + v).normalize_or_zero();
        let (nh, vh) = (n.dot(h).max(0.0), v.dot(h).max(0.0));
        let a2 = self.alpha() * self.alpha();
        let f = fresnel_schlick(self.f0(), vh);
        let spec = f * (ggx_d(nh, a2) * smith_v(nl, nv, a2));
        let diff = (Vec3::ONE - f) * self.diffuse_color() / PI;
        (diff, spec)
    }

    /// What a uniform white environment of radiance 1 reflects towards `v` (`n·v = nv`): the
    /// directional albedo `∫ f(l, v) (n·l) dω_l`, as `F0 A + B + c_diff (1 - F0) E_d`.
    #[inline]
    pub fn ambient(&self, nv: f32) -> Vec3 {
        let (a, b) = env_brdf(nv, self.alpha());
        let f0 = self.f0();
        f0 * a + Vec3::splat(b) + self.diffuse_color() * (Vec3::ONE - f0) * env_diffuse(nv)
    }
}

/// GGX normal distribution `D` at `n·h = nh` for `α² = a2`; integrates to 1 against `n·h`
/// over the hemisphere.
#[inline]
pub fn ggx_d(nh: f32, a2: f32) -> f32 {
    let d = nh * nh * (a2 - 1.0) + 1.0;
    a2 / (PI * d * d)
}

/// Smith's masking term for GGX, one direction at `n·x = nx`: `2x / (x + sqrt(α² + (1 - α²)x²))`.
#[inline]
pub fn smith_g1(nx: f32, a2: f32) -> f32 {
    2.0 * nx / (nx + (a2 + (1.0 - a2) * nx * nx).sqrt())
}

/// The visibility term `V = G1(n·l) G1(n·v) / (4 (n·l)(n·v))`, written without the division
/// (finite as either cosine goes to 0).
#[inline]
pub fn smith_v(nl: f32, nv: f32, a2: f32) -> f32 {
    let gl = nl + (a2 + (1.0 - a2) * nl * nl).sqrt();
    let gv = nv + (a2 + (1.0 - a2) * nv * nv).sqrt();
    1.0 / (gl * gv)
}

/// Schlick's Fresnel approximation at `v·h = vh`.
#[inline]
pub fn fresnel_schlick(f0: Vec3, vh: f32) -> Vec3 {
    let k = (1.0 - vh).clamp(0.0, 1.0);
    let k2 = k * k;
    f0 + (Vec3::ONE - f0) * (k2 * k2 * k)
}

/// Table size of [`env_brdf`] along `n·v` and along `α`.
pub(crate) const ENV_N: usize = 32;

/// The split-sum factors `(A, B)` at `n·v = nv` and `α = alpha`, such that the specular
/// lobe's directional albedo is `F0 A + B` (bilinear in the table).
pub fn env_brdf(nv: f32, alpha: f32) -> (f32, f32) {
    let t = &ENV_AB;
    // Invert the grids: nv = (i + 0.5) / N, alpha = MIN_A + (1 - MIN_A) j / (N - 1).
    let fi = (nv.clamp(0.0, 1.0) * ENV_N as f32 - 0.5).clamp(0.0, (ENV_N - 1) as f32);
    let min_a = MIN_ROUGHNESS * MIN_ROUGHNESS;
    let fj = ((alpha.clamp(min_a, 1.0) - min_a) / (1.0 - min_a) * (ENV_N - 1) as f32).clamp(0.0, (ENV_N - 1) as f32);
    let (i0, j0) = (fi as usize, fj as usize);
    let (i1, j1) = ((i0 + 1).min(ENV_N - 1), (j0 + 1).min(ENV_N - 1));
    let (di, dj) = (fi - i0 as f32, fj - j0 as f32);
    let at = |i: usize, j: usize| (t[j * ENV_N + i][0], t[j * ENV_N + i][1]);
    let lerp = |a: (f32, f32), b: (f32, f32), s: f32| (a.0 + (b.0 - a.0) * s, a.1 + (b.1 - a.1) * s);
    lerp(lerp(at(i0, j0), at(i1, j0), di), lerp(at(i0, j1), at(i1, j1), di), dj)
}

/// `E_d(n·v) = ∫ (1 - (1 - v·h)⁵) (n·l) / π dω_l`: the share of a uniform environment that
/// glTF's diffuse lobe reflects, per unit `c_diff (1 - F0)` (linear in the table).
pub fn env_diffuse(nv: f32) -> f32 {
    let t = &ENV_D;
    let fi = (nv.clamp(0.0, 1.0) * ENV_N as f32 - 0.5).clamp(0.0, (ENV_N - 1) as f32);
    let i0 = fi as usize;
    let i1 = (i0 + 1).min(ENV_N - 1);
    t[i0] + (t[i1] - t[i0]) * (fi - i0 as f32)
}

/// The midpoint rule in (cos θ, φ) over light directions: the integrand is smooth.
#[cfg(test)]
fn integrate_env_diffuse(nv: f32) -> f32 {
    const K: usize = 128;
    let v = Vec3::new((1.0 - nv * nv).max(0.0).sqrt(), 0.0, nv);
    let mut s = 0.0f64;
    for i in 0..K {
        let c = (i as f32 + 0.5) / K as f32;
        let sn = (1.0 - c * c).sqrt();
        for j in 0..4 * K {
            let phi = 2.0 * PI * (j as f32 + 0.5) / (4 * K) as f32;
            let l = Vec3::new(sn * phi.cos(), sn * phi.sin(), c);
            let vh = v.dot((l + v).normalize_or_zero()).clamp(0.0, 1.0);
            s += ((1.0 - (1.0 - vh).powi(5)) * c / PI) as f64;
        }
    }
    (s * 2.0 * std::f64::consts::PI / (4 * K * K) as f64) as f32
}

#[cfg(test)]
fn grid_nv(i: usize) -> f32 {
    (i as f32 + 0.5) / ENV_N as f32
}

#[cfg(test)]
fn grid_alpha(j: usize) -> f32 {
    let min_a = MIN_ROUGHNESS * MIN_ROUGHNESS;
    min_a + (1.0 - min_a) * j as f32 / (ENV_N - 1) as f32
}

/// `(A, B)` by quadrature over the half vector, distributed as `D(h)(n·h)` (the GGX sample
/// transform of a regular grid, so narrow lobes are integrated as well as wide ones):
/// `∫ F(v·h) D V (n·l) dω_l = F0 A + B`.
#[cfg(test)]
fn integrate_env_brdf(nv: f32, alpha: f32) -> (f32, f32) {
    // Grid points per dimension. The horizon cuts the lobe at grazing views, where the error
    // falls slowly with K: 48 leaves 0.03 at n·v = 0.05, 128 about 0.01.
    const K: usize = 128;
    let a2 = alpha * alpha;
    let v = Vec3::new((1.0 - nv * nv).max(0.0).sqrt(), 0.0, nv);
    let (mut a, mut b) = (0.0f64, 0.0f64);
    for iu in 0..K {
        for iw in 0..K {
            let u = (iu as f32 + 0.5) / K as f32;
            let w = (iw as f32 + 0.5) / K as f32;
            // Half vector with pdf D(h)(n·h) over solid angle.
            let cos_t = ((1.0 - u) / (1.0 + (a2 - 1.0) * u)).sqrt();
            let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
            let phi = 2.0 * PI * w;
            let h = Vec3::new(sin_t * phi.cos(), sin_t * phi.sin(), cos_t);
            let vh = v.dot(h);
            let l = 2.0 * vh * h - v;
            let (nl, nh) = (l.z, cos_t);
            if nl <= 0.0 || vh <= 0.0 {
                continue;
            }
            // f cos / pdf_l with pdf_l = D nh / (4 vh): F D V nl 4 vh / (D nh) = F V nl 4 vh / nh.
            let g = smith_v(nl, nv, a2) * nl * 4.0 * vh / nh;
            let fc = (1.0 - vh).powi(5);
            a += ((1.0 - fc) * g) as f64;
            b += (fc * g) as f64;
        }
    }
    let n = (K * K) as f64;
    ((a / n) as f32, (b / n) as f32)
}

#[cfg(test)]
mod tests {
    //! The BRDF against laws and closed forms, the integrals by an independent method
    //! (midpoint quadrature over the hemisphere of light directions, where the table uses a
    //! GGX-distributed grid of half vectors).
    use super::*;

    /// `∫ g(l) dω_l` over the upper hemisphere by the midpoint rule in (cos θ, φ).
    fn hemisphere(mut g: impl FnMut(Vec3) -> f64, k: usize) -> f64 {
        let mut s = 0.0;
        for i in 0..k {
            for j in 0..4 * k {
                let c = (i as f64 + 0.5) / k as f64;
                let phi = 2.0 * std::f64::consts::PI * (j as f64 + 0.5) / (4 * k) as f64;
                let sn = (1.0 - c * c).sqrt();
                let l = Vec3::new((sn * phi.cos()) as f32, (sn * phi.sin()) as f32, c as f32);
                s += g(l);
            }
        }
        s * 2.0 * std::f64::consts::PI / (4 * k * k) as f64
    }

    fn mat(base: f32, metallic: f32, roughness: f32) -> MetallicRoughness {
        MetallicRoughness { base_color: Vec3::splat(base), metallic, roughness, specular: Vec3::splat(0.04) }
    }

    /// Directional albedo `∫ f(l, v) (n·l) dω_l` (red component).
    fn albedo(m: &MetallicRoughness, nv: f32, k: usize) -> f64 {
        let v = Vec3::new((1.0 - nv * nv).sqrt(), 0.0, nv);
        hemisphere(|l| (m.eval(Vec3::Z, l, v).x * l.z) as f64, k)
    }

    /// The tables as the integrators give them (in parallel: some 18 M BRDF evaluations).
    fn integrated_tables() -> (Vec<[f32; 2]>, Vec<f32>) {
        use rayon::prelude::*;
        let ab = (0..ENV_N * ENV_N)
            .into_par_iter()
            .map(|k| {
                let (a, b) = integrate_env_brdf(grid_nv(k % ENV_N), grid_alpha(k / ENV_N));
                [a, b]
            })
            .collect();
        let d = (0..ENV_N).into_par_iter().map(|i| integrate_env_diffuse(grid_nv(i))).collect();
        (ab, d)
    }

    /// `brdf_tables.rs` holds what the integrators give. With OCTEX_REGENERATE_BRDF_TABLES=1
    /// the test rewrites the file instead (after a change to the BRDF or the grids).
    #[test]
    fn brdf_tables_are_what_the_integrators_give() {
        let (ab, d) = integrated_tables();
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/src/brdf_tables.rs");
        if std::env::var_os("OCTEX_REGENERATE_BRDF_TABLES").is_some() {
            let mut out = String::from(
                "//! Tables of the ambient term (see brdf.rs), generated by\n\
                 //! `OCTEX_REGENERATE_BRDF_TABLES=1 cargo test -p octex-render --lib brdf_tables`: do not edit.\n\n",
            );
            out += "/// Split-sum factors `[A, B]`, row `j` (α) by column `i` (n·v).\n";
            out += &format!("pub(crate) const ENV_AB: [[f32; 2]; {}] = [\n", ab.len());
            for e in &ab {
                out += &format!("    [{:?}, {:?}],\n", e[0], e[1]);
            }
            out += "];\n\n/// The diffuse lobe's share `E_d` by n·v.\n";
            out += &format!("pub(crate) const ENV_D: [f32; {}] = [\n", d.len());
            for e in &d {
                out += &format!("    {e:?},\n");
            }
            out += "];\n";
            std::fs::write(path, out).unwrap();
            return;
        }
        let stale = "src/brdf_tables.rs is stale: rerun with OCTEX_REGENERATE_BRDF_TABLES=1";
        assert_eq!(ab.len(), ENV_AB.len(), "{stale}");
        for (got, want) in ab.iter().zip(ENV_AB.iter()) {
            assert!((got[0] - want[0]).abs() < 1e-6 && (got[1] - want[1]).abs() < 1e-6, "{stale}");
        }
        for (got, want) in d.iter().zip(ENV_D.iter()) {
            assert!((got - want).abs() < 1e-6, "{stale}");
        }
    }

    #[test]
    fn ggx_distribution_is_normalized() {
        // ∫ D(h) (n·h) dω_h = 1, for wide and narrow lobes.
        for alpha in [1.0f32, 0.5, 0.25, 0.1] {
            let a2 = alpha * alpha;
            let k = if alpha < 0.2 { 2000 } else { 400 };
            let s = hemisphere(|h| (ggx_d(h.z, a2) * h.z) as f64, k);
            assert!((s - 1.0).abs() < 2e-3, "alpha {alpha}: {s}");
        }
        // Closed forms: the peak is 1/(π α²); α = 1 is the uniform 1/π.
        assert!((ggx_d(1.0, 0.09) - 1.0 / (PI * 0.09)).abs() < 1e-4);
        assert!((ggx_d(0.3, 1.0) - 1.0 / PI).abs() < 1e-6);
    }

    #[test]
    fn smith_and_schlick_limits() {
        for a2 in [1e-4f32, 0.1, 1.0] {
            assert!((smith_g1(1.0, a2) - 1.0).abs() < 1e-6, "no masking seen head on");
            assert!(smith_g1(1e-4, a2) < 0.05 + a2.sqrt(), "grazing directions are masked");
        }
        // V at α → 0 is 1 / (4 nl nv) (G = 1), the mirror's.
        assert!((smith_v(0.5, 0.8, 0.0) * 4.0 * 0.5 * 0.8 - 1.0).abs() < 1e-6);
        let f0 = Vec3::new(0.04, 0.5, 0.9);
        assert_eq!(fresnel_schlick(f0, 1.0), f0);
        assert!((fresnel_schlick(f0, 0.0) - Vec3::ONE).abs().max_element() < 1e-6);
    }

    #[test]
    fn the_brdf_is_reciprocal_and_zero_below_the_surface() {
        let m = MetallicRoughness {
            base_color: Vec3::new(0.9, 0.3, 0.1),
            metallic: 0.4,
            roughness: 0.35,
            specular: Vec3::splat(0.04),
        };
        let dirs =
            [Vec3::new(0.3, 0.2, 0.9), Vec3::new(-0.7, 0.1, 0.3), Vec3::new(0.1, -0.9, 0.2), Vec3::new(0.0, 0.0, 1.0)]
                .map(|d| d.normalize());
        for &l in &dirs {
            for &v in &dirs {
                let (a, b) = (m.eval(Vec3::Z, l, v), m.eval(Vec3::Z, v, l));
                assert!((a - b).abs().max_element() <= 1e-5 * a.max_element().max(1.0), "{a} {b}");
            }
        }
        assert_eq!(m.eval(Vec3::Z, Vec3::new(0.0, 0.6, -0.8), Vec3::Z), Vec3::ZERO);
        assert_eq!(m.eval(Vec3::Z, Vec3::Z, Vec3::new(0.6, 0.0, -0.8)), Vec3::ZERO);
    }

    /// Directional albedo of each lobe, `∫ f (n·l) dω_l` (red component).
    fn lobe_albedo(m: &MetallicRoughness, nv: f32, k: usize) -> (f64, f64) {
        let v = Vec3::new((1.0 - nv * nv).sqrt(), 0.0, nv);
        let mut s = 0.0;
        let d = hemisphere(
            |l| {
                let (d, sp) = m.eval_lobes(Vec3::Z, l, v);
                s += (sp.x * l.z) as f64;
                (d.x * l.z) as f64
            },
            k,
        );
        // `hemisphere` scales its own sum; scale the other the same way.
        (d, s * 2.0 * std::f64::consts::PI / (4 * k * k) as f64)
    }

    #[test]
    fn each_lobe_conserves_energy_and_the_limits_are_right() {
        for &nv in &[0.1f32, 0.5, 0.9] {
            for &r in &[0.2f32, 0.4, 0.8, 1.0] {
                let k = if r < 0.3 { 500 } else { 150 };
                // A white furnace: a metal with F0 = 1 (pure specular lobe) never reflects
                // more than it receives; single-scattering GGX loses what it masks.
                let (_, s) = lobe_albedo(&mat(1.0, 1.0, r), nv, k);
                assert!(s <= 1.0 + 2e-3, "nv {nv} roughness {r}: metal albedo {s}");
                assert!(s > 0.3, "nv {nv} roughness {r}: metal albedo {s}");
                // The diffuse lobe reflects at most its colour, (1 - F) <= 1.
                let (d, _) = lobe_albedo(&mat(0.7, 0.0, r), nv, k);
                assert!(d <= 0.7 + 1e-3 && d > 0.5, "nv {nv} roughness {r}: diffuse albedo {d}");
            }
        }
        // Metallic 1 has no diffuse lobe; metallic 0 with a black base only Fresnel.
        assert_eq!(lobe_albedo(&mat(1.0, 1.0, 0.5), 0.5, 50).0, 0.0);
        let e = albedo(&mat(0.0, 0.0, 0.5), 0.9, 200);
        assert!(e > 0.02 && e < 0.045, "black dielectric at normal view: about F0 = 0.04, got {e}");
        // A white dielectric seen head on reflects nearly all: Lambert's 1 less what Fresnel
        // gives the specular lobe, plus that lobe.
        for r in [0.35f32, 1.0] {
            let e = albedo(&mat(1.0, 0.0, r), 0.9, 200);
            assert!(e > 0.95 && e <= 1.0 + 1e-3, "roughness {r}: {e}");
        }
        // A smooth metal with F0 = 1 is a mirror: it returns (nearly) everything.
        let e = albedo(&mat(1.0, 1.0, 0.1), 0.8, 1000);
        assert!(e > 0.99, "mirror: {e}");
    }

    #[test]
    fn the_ambient_table_matches_direct_integration() {
        // F0 A + B from the table against the directional albedo of the specular lobe
        // integrated over light directions, for F0 = 0 and 1 (then A and B separately).
        let mut worst = 0.0f64;
        for &nv in &[0.05f32, 0.2, 0.5, 0.8, 1.0] {
            for &r in &[0.35f32, 0.5, 0.75, 1.0] {
                let (a, b) = env_brdf(nv, r * r);
                for (f0, table) in [(0.0f32, b), (1.0, a + b)] {
                    let m = MetallicRoughness {
                        base_color: Vec3::ZERO,
                        metallic: 0.0,
                        roughness: r,
                        specular: Vec3::splat(f0),
                    };
                    let direct = albedo(&m, nv, 400);
                    let err = (direct - table as f64).abs();
                    worst = worst.max(err);
                    let tol = if nv < 0.1 { 0.015 } else { 0.005 };
                    assert!(err < tol, "nv {nv} r {r} F0 {f0}: direct {direct} vs table {table}");
                }
            }
        }
        eprintln!("ambient table: worst error {worst:.4} against direct integration");
        // The whole ambient term is the BRDF's directional albedo, diffuse lobe included.
        for m in [mat(1.0, 0.0, 0.8), mat(0.5, 0.5, 0.4), mat(0.9, 0.0, 1.0), mat(1.0, 1.0, 0.5)] {
            for nv in [0.15f32, 0.5, 0.95] {
                let (amb, direct) = (m.ambient(nv).x as f64, albedo(&m, nv, 400));
                assert!((amb - direct).abs() < 6e-3, "{m:?} nv {nv}: ambient {amb} vs integral {direct}");
            }
        }
    }
}
