//! Physically based shading from octex channels: `base_color` (or `diffuse`), `roughness`,
//! `metallic`, `specular` and `height` (or `bump`).
//!
//! The oracle for colours is the glTF 2.0 metallic-roughness BRDF written out again here
//! from the specification (appendix B), with the environment's reflection integrated over the
//! hemisphere by brute force: nothing of the renderer's shading code is reused. The bump test
//! checks what a height rising inside a disc must do to the light: brighten the rim that
//! faces the light, darken the other, leave flat parts alone.

use std::f64::consts::PI;

use glam::{DVec3, Vec2, Vec3};
use octex::paint::{Brush, BrushColor, Session, Settings, Stroke};
use octex::{ChannelDesc, ChannelType, Mesh, Octex, Surface};
use octex_render::{render, Camera, OctexTexturing, RenderMesh, RenderOptions};

const W: u32 = 128;
const H: u32 = 96;

/// A flat square, [-1, 1]^2 at z = 0, facing +z.
fn quad() -> Mesh {
    let mut m = Mesh {
        name: "quad".into(),
        positions: vec![
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(-1.0, 1.0, 0.0),
        ],
        triangles: vec![[0, 1, 2], [0, 2, 3]],
        ..Default::default()
    };
    m.compute_normals();
    m
}

fn srgb_decode(c: f64) -> f64 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// What an 8-bit sRGB channel holding `c` decodes to, linear.
fn rgb8_linear(c: [f32; 3]) -> DVec3 {
    let q = |x: f32| srgb_decode((x as f64 * 255.0).round() / 255.0);
    DVec3::new(q(c[0]), q(c[1]), q(c[2]))
}

/// The glTF metallic-roughness BRDF, from the specification.
struct Gltf {
    base: DVec3,
    metallic: f64,
    roughness: f64,
    /// The dielectric F0 (0.04 by default).
    f0_dielectric: DVec3,
}

impl Gltf {
    fn f(&self, n: DVec3, l: DVec3, v: DVec3) -> DVec3 {
        let (nl, nv) = (n.dot(l), n.dot(v));
        if nl <= 0.0 || nv <= 0.0 {
            return DVec3::ZERO;
        }
        let a = self.roughness * self.roughness;
        let a2 = a * a;
        let h = (l + v).normalize();
        let (nh, vh) = (n.dot(h), v.dot(h));
        let f0 = self.f0_dielectric.lerp(self.base, self.metallic);
        let c_diff = self.base.lerp(DVec3::ZERO, self.metallic);
        let fres = f0 + (DVec3::ONE - f0) * (1.0 - vh).powi(5);
        let d = a2 / (PI * (nh * nh * (a2 - 1.0) + 1.0).powi(2));
        let g1 = |x: f64| 2.0 * x / (x + (a2 + (1.0 - a2) * x * x).sqrt());
        let vis = g1(nl) * g1(nv) / (4.0 * nl * nv);
        (DVec3::ONE - fres) * c_diff / PI + fres * d * vis
    }

    /// `∫ f(l, v) (n·l) dω_l` over the hemisphere around `n = +z`: what a uniform white
    /// environment reflects. The midpoint rule in (cos θ, φ).
    fn environment(&self, v: DVec3) -> DVec3 {
        let k = 300;
        let mut s = DVec3::ZERO;
        for i in 0..k {
            for j in 0..4 * k {
                let c = (i as f64 + 0.5) / k as f64;
                let phi = 2.0 * PI * (j as f64 + 0.5) / (4 * k) as f64;
                let sn = (1.0 - c * c).sqrt();
                let l = DVec3::new(sn * phi.cos(), sn * phi.sin(), c);
                s += self.f(DVec3::Z, l, v) * c;
            }
        }
        s * (2.0 * PI / (4 * k * k) as f64)
    }
}

/// The renderer's lights for `cam` (the key light and environment radiance are documented
/// values: key 0.9 from (-0.45 right, 0.65 up, 0.6 back), environment 0.16, dimmed to
/// 0.75 + 0.25 n·l on the side away from the key).
fn lights(cam: &Camera) -> (DVec3, f64, f64) {
    let (r, u, b) = octex_render::camera::basis(cam);
    let l = (-0.45 * r + 0.65 * u + 0.6 * b).normalize();
    (l.as_dvec3(), 0.9, 0.16)
}

/// Renders `tex` over the quad with one sample at each pixel centre.
fn render_quad(tex: &Octex, cam: &Camera, bump_scale: f32) -> octex_render::Frame {
    let rm = RenderMesh::from_mesh(&quad()).unwrap();
    let packed = tex.pack();
    let opts = RenderOptions { spp: 1, jitter: false, bump_scale, ..Default::default() };
    render(&rm, cam, &OctexTexturing::new(&packed), &opts).unwrap().0
}

#[test]
fn constant_channels_shade_as_the_gltf_closed_form() {
    let surface = Surface::new(&quad());
    // Two views: head on (the highlight off to one side) and along the mirror direction of
    // the key light (the centre pixel at the highlight's peak, h = n, D = 1/(π α²)).
    let mut cams = vec![Camera::new(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y, W, H)];
    // The key light's direction depends on the camera; move the camera until the half
    // vector between its key light and its view of the origin is the normal.
    let mut dir = Vec3::new(0.0, 0.0, 1.0);
    for _ in 0..500 {
        let c = Camera::new(dir * 5.0, Vec3::ZERO, Vec3::Y, W, H);
        let h = (lights(&c).0.as_vec3() + dir).normalize();
        dir = (dir + 0.5 * (Vec3::Z - h)).normalize();
    }
    let peak = Camera::new(dir * 5.0, Vec3::ZERO, Vec3::Y, W, H);
    let h = (lights(&peak).0.as_vec3() + dir).normalize();
    assert!((h - Vec3::Z).length() < 1e-5, "the centre pixel sees h = n: {h}");
    cams.push(peak);
    let cases: Vec<(Vec<ChannelDesc>, Gltf)> = vec![
        (
            vec!["base_color:rgb8=0.8,0.3,0.1".parse().unwrap(), "roughness:f32=0.5".parse().unwrap()],
            Gltf {
                base: rgb8_linear([0.8, 0.3, 0.1]),
                metallic: 0.0,
                roughness: 0.5,
                f0_dielectric: DVec3::splat(0.04),
            },
        ),
        (
            vec![
                "base_color:rgb8=0.95,0.75,0.3".parse().unwrap(),
                "roughness:f32=0.3".parse().unwrap(),
                "metallic:f32=1".parse().unwrap(),
            ],
            Gltf {
                base: rgb8_linear([0.95, 0.75, 0.3]),
                metallic: 1.0,
                roughness: 0.3,
                f0_dielectric: DVec3::splat(0.04),
            },
        ),
        (
            // `diffuse` stands in for `base_color`; no roughness channel: 0.5.
            vec!["diffuse:rgb8=0.5".parse().unwrap(), "metallic:f32=0.5".parse().unwrap()],
            Gltf { base: rgb8_linear([0.5; 3]), metallic: 0.5, roughness: 0.5, f0_dielectric: DVec3::splat(0.04) },
        ),
        (
            // A half-float base colour, a specular channel, full roughness.
            vec![
                "base_color:rgb16f=0.2,0.6,0.9".parse().unwrap(),
                "specular:rgb8=0.5".parse().unwrap(),
                "roughness:f32=1".parse().unwrap(),
            ],
            Gltf {
                base: {
                    // The stored half floats, decoded from sRGB.
                    let h = ChannelType::Rgb16f.quantize([0.2, 0.6, 0.9, 1.0]);
                    DVec3::new(srgb_decode(h[0] as f64), srgb_decode(h[1] as f64), srgb_decode(h[2] as f64))
                },
                metallic: 0.0,
                roughness: 1.0,
                f0_dielectric: rgb8_linear([0.5; 3]),
            },
        ),
    ];
    let mut worst = 0.0f64;
    for (chans, brdf) in &cases {
        let tex = Octex::new(&surface, chans.clone()).unwrap();
        for cam in &cams {
            let f = render_quad(&tex, cam, 0.0);
            let (l, key, env) = lights(cam);
            for (x, y) in [(W / 2, H / 2), (W / 2 - 9, H / 2 + 6), (W / 2 + 8, H / 2 - 7)] {
                assert_eq!(f.coverage_at(x, y), 1.0);
                let (o, d) = cam.ray(Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
                let (o, d) = (o.as_dvec3(), d.as_dvec3());
                let p = o + d * (-o.z / d.z);
                let v = (o - p).normalize();
                let n = DVec3::Z;
                let nl = n.dot(l);
                let want = brdf.f(n, l, v) * PI * key * nl + brdf.environment(v) * env * (0.75 + 0.25 * nl);
                let got = f.composited(x, y).as_dvec3();
                let err = (got - want).abs().max_element();
                worst = worst.max(err / want.max_element());
                assert!(err <= 4e-3 * want.max_element().max(0.1), "{chans:?} at ({x}, {y}): {got} vs {want}");
            }
        }
    }
    eprintln!("constant channels: worst relative error {worst:.2e} against the glTF closed form");
}

#[test]
fn height_rising_in_a_disc_lights_its_rims_and_leaves_flat_parts_alone() {
    let m = quad();
    let surface = Surface::new(&m);
    let chans = vec![ChannelDesc::color("base_color", [0.7; 3]), ChannelDesc::scalar("height", 0.0)];
    let cam = Camera::new(Vec3::new(0.0, 0.0, 3.2), Vec3::ZERO, Vec3::Y, W, H);
    let (cx, cy, radius) = (64.0f32, 48.0f32, 20.0f32);
    let mut s = Session::with_undo_budget(Octex::new(&surface, chans).unwrap(), surface.clone(), 0);
    let brush =
        Brush { channel: "height".into(), color: BrushColor::Scalar(1.0), radius, hardness: 1.0, ..Brush::default() };
    s.apply_stroke(&cam, &Stroke::new(brush, &[[cx, cy]]), &Settings::default()).unwrap();
    let tex = s.into_octex();
    let flat = render_quad(&tex, &cam, 0.0);
    let bumped = render_quad(&tex, &cam, 0.02);
    // The renamed legacy channel `bump` is read the same way.
    let mut legacy = tex.clone();
    legacy.rename_channel("height", "bump").unwrap();
    let legacy_img = render_quad(&legacy, &cam, 0.02);
    assert_eq!(legacy_img.color, bumped.color);

    // The key light on screen: right is +x, up is -y.
    let (l, _, _) = lights(&cam);
    let toward_light = Vec2::new(l.x as f32, -l.y as f32).normalize();
    let (mut lit, mut shaded, mut n_lit, mut n_shaded, mut flat_worst, mut flat_n) = (0.0, 0.0, 0, 0, 0.0f32, 0);
    for y in 0..H {
        for x in 0..W {
            let q = Vec2::new(x as f32 + 0.5 - cx, y as f32 + 0.5 - cy);
            let r = q.length();
            let d = bumped.composited(x, y).x - flat.composited(x, y).x;
            if (r - radius).abs() < 2.0 {
                let c = q.normalize().dot(toward_light);
                if c > 0.7 {
                    lit += d;
                    n_lit += 1;
                } else if c < -0.7 {
                    shaded += d;
                    n_shaded += 1;
                }
            } else if (r - radius).abs() > 6.0 && flat.coverage_at(x, y) == 1.0 {
                flat_worst = flat_worst.max(d.abs());
                flat_n += 1;
            }
        }
    }
    assert!(n_lit > 10 && n_shaded > 10 && flat_n > 5000, "{n_lit} {n_shaded} {flat_n}");
    let (lit, shaded) = (lit / n_lit as f32, shaded / n_shaded as f32);
    eprintln!("rim facing the light {lit:+.4}, rim away {shaded:+.4}, flat parts at most {flat_worst:.1e}");
    assert!(lit > 0.02, "the rim facing the light brightens: {lit}");
    assert!(shaded < -0.02, "the rim facing away darkens: {shaded}");
    assert!(flat_worst < 1e-4, "flat parts keep their shading: {flat_worst}");
}

#[test]
fn shading_roles_follow_the_names() {
    let surface = Surface::new(&quad());
    let roles = |specs: &[&str]| {
        let chans: Vec<ChannelDesc> = specs.iter().map(|s| s.parse().unwrap()).collect();
        let p = Octex::new(&surface, chans).unwrap().pack();
        OctexTexturing::new(&p).roles()
    };
    let r = |pairs: &[(&'static str, &str)]| pairs.iter().map(|(a, b)| (*a, b.to_string())).collect::<Vec<_>>();
    assert_eq!(roles(&["diffuse:rgb8"]), r(&[("base_color", "diffuse")]));
    assert_eq!(
        roles(&["diffuse:rgb8", "height:f32", "base_color:rgba8", "bump:f32", "metallic:f32", "roughness:f32"]),
        r(&[("base_color", "base_color"), ("roughness", "roughness"), ("metallic", "metallic"), ("height", "height")])
    );
    // No colour channel: a grey base; a scalar called base_color is not a colour.
    assert_eq!(roles(&["height:f32"]), r(&[("height", "height")]));
    assert_eq!(roles(&["base_color:f32", "albedo:rgb16f"]), r(&[("base_color", "albedo")]));
    assert_eq!(roles(&["bump:f32", "specular:rgb8"]), r(&[("height", "bump"), ("specular", "specular")]));
}
