//! Integration tests of the renderer: no cracks, texture sticking under deformation,
//! reference images against analytic expectations, and octex against the 2D baseline.
//! Images are small (128 x 96) so that the suite stays fast.

use glam::{Vec2, Vec3};
use octex::{Mesh, Surface};
use octex_render::camera::frame_bounds;
use octex_render::image::{display_values, eroded_mask, psnr};
use octex_render::{
    deform, render, subdivide, BaseColor, Camera, Deformer, Frame, OctexTexturing, RenderMesh, RenderOptions, Scheme,
    ShadeInputs, SurfaceSample, TextureCursor, Texturing, UvTextures,
};

const W: u32 = 128;
const H: u32 = 96;

fn model(name: &str) -> String {
    format!("{}/../../../shared/models/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// Pixels that are not fully covered although their four neighbours are: a crack.
fn cracks(f: &Frame) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for y in 1..f.height - 1 {
        for x in 1..f.width - 1 {
            let full = |x: u32, y: u32| f.coverage_at(x, y) >= 1.0;
            if !full(x, y) && full(x - 1, y) && full(x + 1, y) && full(x, y - 1) && full(x, y + 1) {
                out.push((x, y));
            }
        }
    }
    out
}

fn render_base(rm: &RenderMesh, cam: &Camera) -> Frame {
    render(rm, cam, &BaseColor::new(&[]), &RenderOptions::default()).unwrap().0
}

/// The cameras the crack tests look from: a three-quarter view and views along the axes.
fn crack_cameras(rm: &RenderMesh) -> Vec<Camera> {
    let b = rm.bounds();
    let mut cams = vec![frame_bounds(&b, W, H)];
    let r = b.extent().length();
    for dir in [Vec3::new(0.0, 0.3, 1.0), Vec3::new(1.0, 0.8, 0.2), Vec3::new(-0.3, -1.0, 0.5)] {
        let mut c = Camera::new(b.center() + dir.normalize() * r * 1.6, b.center(), Vec3::Y, W, H);
        c.near = r * 1e-3;
        cams.push(c);
    }
    cams
}

#[test]
fn teapot_renders_without_cracks() {
    let rm = RenderMesh::from_mesh(&octex::mesh::bezier::teapot(6)).unwrap();
    for cam in crack_cameras(&rm) {
        let f = render_base(&rm, &cam);
        assert!(f.coverage.iter().filter(|&&c| c >= 1.0).count() > 1000);
        assert_eq!(cracks(&f), vec![], "cracks seen from {:?}", cam.eye);
    }
}

#[test]
fn catmull_clark_subdivided_models_render_without_cracks() {
    // The teapot's quads, and a PLY cube whose vertices are split at UV seams (welded before
    // subdivision).
    let teapot = RenderMesh::from_mesh(&octex::mesh::bezier::teapot(3)).unwrap();
    let cube = RenderMesh::from_mesh(&octex::mesh::load_model(&model("cube_uv.ply")).unwrap()).unwrap();
    for (name, rm, levels) in [("teapot", teapot, 1), ("cube_uv", cube, 3)] {
        let sub = subdivide(&rm, Scheme::CatmullClark, levels).unwrap();
        assert!(sub.triangles.len() > rm.triangles.len() * 3);
        for cam in crack_cameras(&sub) {
            let f = render_base(&sub, &cam);
            assert_eq!(cracks(&f), vec![], "{name}: cracks seen from {:?}", cam.eye);
        }
    }
}

#[test]
fn loop_subdivided_model_renders_without_cracks() {
    let rm = RenderMesh::from_mesh(&octex::mesh::load_model(&model("bull.off")).unwrap()).unwrap();
    let sub = subdivide(&rm, Scheme::Loop, 1).unwrap();
    assert_eq!(sub.triangles.len(), rm.triangles.len() * 4);
    for cam in crack_cameras(&sub) {
        let f = render_base(&sub, &cam);
        assert_eq!(cracks(&f), vec![], "cracks seen from {:?}", cam.eye);
    }
}

/// Red where `red(reference, normal)` says so, white elsewhere; no specular.
struct Procedural<F: Fn(&SurfaceSample) -> Vec3 + Sync>(F);

impl<F: Fn(&SurfaceSample) -> Vec3 + Sync> Texturing for Procedural<F> {
    fn cursor(&self) -> Box<dyn TextureCursor + '_> {
        Box::new(ProceduralCursor(&self.0))
    }
}

struct ProceduralCursor<'a, F>(&'a F);

impl<F: Fn(&SurfaceSample) -> Vec3> TextureCursor for ProceduralCursor<'_, F> {
    fn evaluate(&mut self, s: &SurfaceSample, out: &mut ShadeInputs) -> u32 {
        out.base_color = (self.0)(s);
        out.specular = Vec3::ZERO;
        1
    }
}

/// The centroid (in pixels) of pixels that are clearly red.
fn red_centroid(f: &Frame) -> Option<Vec2> {
    let mut sum = Vec2::ZERO;
    let mut n = 0.0;
    for y in 0..f.height {
        for x in 0..f.width {
            let c = f.composited(x, y);
            if c.x > 0.08 && c.y < 0.25 * c.x && c.z < 0.25 * c.x {
                sum += Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                n += 1.0;
            }
        }
    }
    (n > 0.0).then(|| sum / n)
}

#[test]
fn painted_dot_stays_on_its_surface_point_under_bend() {
    let mesh = octex::mesh::builtin("cylinder").unwrap();
    let surface = Surface::new(&mesh);
    // A white octex with a red dot on the front of the cylinder, 3/4 of the way up: the
    // depth-6 cells holding surface points within 0.15 of the dot's centre.
    let mut tex = octex::Octex::new(&surface, vec![octex::ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    let mut red_cells: Vec<(octex::NodeId, octex::Aabb)> = Vec::new();
    for i in -4..=4 {
        for j in -4..=4 {
            let a = i as f32 * 0.3 / 4.0 / 0.5 * 0.5;
            let q = Vec3::new(0.5 * a.sin(), 1.0 + j as f32 * 0.15 / 4.0, 0.5 * a.cos());
            loop {
                let (node, cell, depth) = tex.probe_leaf(q);
                if depth >= 6 {
                    if !red_cells.iter().any(|(n, _)| *n == node) {
                        tex.composite(node, None, 0, |_| [1.0, 0.0, 0.0, 1.0]);
                        red_cells.push((node, cell));
                    }
                    break;
                }
                assert!(tex.touch_children(node, &cell, &surface).unwrap());
            }
        }
    }
    tex.update_filtered();
    // Where the red surface really is: the centroid of the surface inside the red cells.
    let (mut area, mut centroid) = (0.0f32, Vec3::ZERO);
    for (_, cell) in &red_cells {
        for t in 0..mesh.triangles.len() {
            if let Some(piece) = octex::geom::clip_triangle(&mesh.triangle(t), cell) {
                area += piece.area;
                centroid += piece.centroid * piece.area;
            }
        }
    }
    let dot = centroid / area;
    let packed = tex.pack();
    let texturing = OctexTexturing::new(&packed);
    let rest = RenderMesh::from_mesh(&mesh).unwrap();
    let bend: Deformer = "bend:75".parse().unwrap();
    let mut bent = rest.clone();
    deform(&mut bent, &[bend]);
    let cam = frame_bounds(&rest.bounds().union(&bent.bounds()), W, H);
    let opts = RenderOptions { jitter: false, ..Default::default() };
    let mut seen = Vec::new();
    for (name, rm, at) in [("rest", &rest, dot), ("bent", &bent, bend.apply_point(&rest.bounds(), dot))] {
        let (f, _) = render(rm, &cam, &texturing, &opts).unwrap();
        let c = red_centroid(&f).unwrap_or_else(|| panic!("{name}: no red pixels"));
        let p = cam.project(at).unwrap();
        assert!(
            (c - p.truncate()).length() < 1.5,
            "{name}: the dot is drawn at {c:?}, its surface point projects to {p:?}"
        );
        seen.push(c);
    }
    assert!((seen[0] - seen[1]).length() > 8.0, "the bend should move the dot on screen");
}

/// A quad `[-1, 1]^2` at z = 0 facing +z, with UVs `(x, y) / 2 + 0.5`.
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
    m.uvs = Some(m.positions.iter().map(|p| Vec2::new(p.x, p.y) * 0.5 + 0.5).collect());
    m.compute_normals();
    m
}

#[test]
fn flat_square_matches_the_analytic_image() {
    // A square facing the camera, grey albedo, no highlight: inside, the colour is the
    // lighting model's closed form; at its edges, the covered area fraction of each pixel.
    let rm = RenderMesh::from_mesh(&quad()).unwrap();
    let mut cam = Camera::new(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y, W, H);
    cam.near = 0.01;
    let albedo = Vec3::splat(0.5);
    let tex = Procedural(|_: &SurfaceSample| albedo);
    let opts = RenderOptions::default();
    let (f, stats) = render(&rm, &cam, &tex, &opts).unwrap();
    let (r, u, b) = octex_render::camera::basis(&cam);
    let light = octex_render::shade::Lighting::for_camera(r, u, b);
    let inp = ShadeInputs { base_color: albedo, specular: Vec3::ZERO, ..Default::default() };
    let inside = light.shade(&inp, Vec3::Z, Vec3::Z);
    // The square's screen rectangle.
    let lo = cam.project(Vec3::new(-1.0, 1.0, 0.0)).unwrap();
    let hi = cam.project(Vec3::new(1.0, -1.0, 0.0)).unwrap();
    let overlap = |a0: f32, a1: f32, p: f32| (a1.min(p + 1.0) - a0.max(p)).clamp(0.0, 1.0);
    let mut expected = Frame::new(W, H);
    expected.background = opts.background;
    for y in 0..H {
        for x in 0..W {
            let cov = overlap(lo.x, hi.x, x as f32) * overlap(lo.y, hi.y, y as f32);
            let i = (y * W + x) as usize;
            expected.coverage[i] = cov;
            expected.color[i] = inside * cov;
        }
    }
    let got = display_values(&f);
    let want = display_values(&expected);
    let all = vec![true; got.len()];
    let p = psnr(&got, &want, &all);
    assert!(p >= 35.0, "PSNR {p:.1} dB against the analytic image");
    // Away from the edges the match is exact up to float rounding.
    let interior = eroded_mask(&expected, 1.0, 1);
    let worst = got
        .iter()
        .zip(&want)
        .zip(&interior)
        .filter(|(_, &m)| m)
        .map(|((a, b), _)| (*a - *b).abs().max_element())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-4, "interior error {worst}");
    assert_eq!(stats.samples as f32, f.coverage.iter().sum::<f32>() * opts.spp as f32);
}

#[test]
fn interpolation_is_perspective_correct() {
    // A checkerboard in UV on a plane seen at a grazing angle, one sample at each pixel
    // centre, against the checker at the ray-plane intersection through the same centre.
    let rm = RenderMesh::from_mesh(&quad()).unwrap();
    let mut cam = Camera::new(Vec3::new(0.0, -2.2, 0.7), Vec3::new(0.0, 0.3, 0.0), Vec3::Z, W, H);
    cam.near = 0.01;
    let checker = |uv: Vec2| ((uv.x * 8.0).floor() as i32 + (uv.y * 8.0).floor() as i32) & 1 == 0;
    let tex = Procedural(|s: &SurfaceSample| if checker(s.uv) { Vec3::ONE } else { Vec3::ZERO });
    let opts = RenderOptions { spp: 1, jitter: false, ..Default::default() };
    let (f, _) = render(&rm, &cam, &tex, &opts).unwrap();
    let (mut covered, mut wrong) = (0, 0);
    for y in 0..H {
        for x in 0..W {
            if f.coverage_at(x, y) < 1.0 {
                continue;
            }
            let (o, d) = cam.ray(Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
            let t = -o.z / d.z;
            let p = o + d * t;
            let want = checker(Vec2::new(p.x, p.y) * 0.5 + 0.5);
            let got = f.composited(x, y).x > 0.05;
            covered += 1;
            wrong += (want != got) as u32;
        }
    }
    assert!(covered > 3000, "{covered}");
    // Only pixels whose centre lies within rounding of a checker edge may differ.
    assert!(wrong * 200 < covered, "{wrong} of {covered} pixels disagree");
}

#[test]
fn spider_octex_matches_its_uv_textures() {
    // The spider baked from its UV textures (depth-limited: at this image size the lookups
    // use levels well above the limit) and rendered with --octex and with --uv.
    let mesh = octex::mesh::load_model(&model("spider/spider.obj")).unwrap();
    let opts =
        octex::bake::BakeOptions { limits: octex::Limits { max_depth: 9, ..Default::default() }, ..Default::default() };
    let tex = octex::bake::bake(&mesh, &opts).unwrap();
    let packed = tex.pack();
    let rm = RenderMesh::from_mesh(&mesh).unwrap();
    let cam = frame_bounds(&rm.bounds(), W, H);
    let ropts = RenderOptions::default();
    let (a, sa) = render(&rm, &cam, &OctexTexturing::new(&packed), &ropts).unwrap();
    let (b, sb) = render(&rm, &cam, &UvTextures::new(&mesh.materials), &ropts).unwrap();
    assert_eq!(sa.samples, sb.samples);
    let mask = eroded_mask(&b, 1.0, 2);
    assert!(mask.iter().filter(|&&m| m).count() > 300, "too few interior pixels");
    let p = psnr(&display_values(&a), &display_values(&b), &mask);
    eprintln!("octex vs UV: PSNR {p:.1} dB over {} interior pixels", mask.iter().filter(|&&m| m).count());
    assert!(p >= 35.0, "octex vs UV: PSNR {p:.1} dB away from silhouettes");
}

#[test]
fn bump_slope_tilts_the_shading_normal_by_the_height_gradient() {
    // Height h = 0.2 x on the flat square: the shading normal must be (-0.2 s, 0, 1)
    // normalized, s the bump scale, and the image the lighting of that normal.
    struct Ramp;
    impl Texturing for Ramp {
        fn cursor(&self) -> Box<dyn TextureCursor + '_> {
            Box::new(RampCursor)
        }
    }
    struct RampCursor;
    impl TextureCursor for RampCursor {
        fn evaluate(&mut self, s: &SurfaceSample, out: &mut ShadeInputs) -> u32 {
            out.base_color = Vec3::splat(0.5);
            out.specular = Vec3::ZERO;
            let (du, dv, n) = octex_render::shade::bump_slopes(s, |p| 0.2 * p.x);
            out.bump_du = du;
            out.bump_dv = dv;
            n
        }
    }
    let rm = RenderMesh::from_mesh(&quad()).unwrap();
    let mut cam = Camera::new(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y, W, H);
    cam.near = 0.01;
    let opts = RenderOptions { bump_scale: 2.0, ..Default::default() };
    let (f, stats) = render(&rm, &cam, &Ramp, &opts).unwrap();
    assert_eq!(stats.texture_lookups, stats.samples * 4);
    let (r, u, b) = octex_render::camera::basis(&cam);
    let light = octex_render::shade::Lighting::for_camera(r, u, b);
    let inp = ShadeInputs { base_color: Vec3::splat(0.5), specular: Vec3::ZERO, ..Default::default() };
    let n = Vec3::new(-0.4, 0.0, 1.0).normalize();
    let want = light.shade(&inp, n, Vec3::Z);
    let flat = light.shade(&inp, Vec3::Z, Vec3::Z);
    let got = f.composited(W / 2, H / 2);
    assert!((got - want).abs().max_element() < 1e-3, "{got:?} vs {want:?}");
    assert!((want - flat).abs().max_element() > 0.02, "the test needs a visible change");
}

#[test]
fn octex_painted_on_one_tessellation_renders_on_another() {
    // A red dot in an octex made over a coarse teapot lands on the same pixels when a finer
    // tessellation of the same patches is drawn.
    let coarse = octex::mesh::bezier::teapot(4);
    let fine = octex::mesh::bezier::teapot(12);
    let surface = Surface::new(&coarse);
    let mut tex = octex::Octex::new(&surface, vec![octex::ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    // The dot's centre: the coarse mesh's vertex nearest the front of the body.
    let hit_point = *coarse
        .positions
        .iter()
        .min_by(|a, b| a.distance(Vec3::new(0.0, 1.4, 2.0)).total_cmp(&b.distance(Vec3::new(0.0, 1.4, 2.0))))
        .unwrap();
    // Points of the patch surface around it (both tessellations approximate the patches).
    let mut spots = Vec::new();
    for patch in octex::mesh::bezier::teapot_patches() {
        for i in 0..=64 {
            for j in 0..=64 {
                let (p, _, _) = patch.eval(i as f32 / 64.0, j as f32 / 64.0);
                if p.distance(hit_point) < 0.3 {
                    spots.push(p);
                }
            }
        }
    }
    assert!(spots.len() > 4, "{hit_point:?}: {} spots", spots.len());
    for p in spots {
        let mut last = None;
        loop {
            let (node, cell, depth) = tex.probe_leaf(p);
            if depth >= 7 || last == Some(depth) {
                tex.composite(node, None, 0, |_| [1.0, 0.0, 0.0, 1.0]);
                break;
            }
            last = Some(depth);
            tex.touch_children(node, &cell, &surface).unwrap();
        }
    }
    tex.update_filtered();
    let packed = tex.pack();
    let texturing = OctexTexturing::new(&packed);
    let mut cam = Camera::new(Vec3::new(0.0, 1.6, 9.0), Vec3::new(0.0, 1.4, 0.0), Vec3::Y, W, H);
    cam.near = 0.01;
    let opts = RenderOptions { jitter: false, ..Default::default() };
    let centroids: Vec<Vec2> = [&coarse, &fine]
        .iter()
        .map(|m| {
            let rm = RenderMesh::from_mesh(m).unwrap();
            let (f, _) = render(&rm, &cam, &texturing, &opts).unwrap();
            red_centroid(&f).expect("red pixels")
        })
        .collect();
    assert!((centroids[0] - centroids[1]).length() < 1.0, "{centroids:?}");
}

#[test]
fn cell_view_shows_distinct_cells_with_dark_edges() {
    let mesh = octex::mesh::builtin("sphere").unwrap();
    let surface = Surface::new(&mesh);
    let mut tex = octex::Octex::new(&surface, vec![octex::ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    // Refine every node to depth 3: 8 x 8 cells across the sphere.
    for _ in 0..3 {
        let leaves: Vec<Vec3> = mesh.positions.clone();
        for p in leaves {
            let (node, cell, depth) = tex.probe_leaf(p);
            if depth < 3 && tex.is_leaf(node) {
                tex.touch_children(node, &cell, &surface).unwrap();
            }
        }
    }
    let rm = RenderMesh::from_mesh(&mesh).unwrap();
    let cam = frame_bounds(&rm.bounds(), W, H);
    let (f, _) = render(&rm, &cam, &octex_render::CellView::new(&tex), &RenderOptions::default()).unwrap();
    let mask = eroded_mask(&f, 1.0, 1);
    let mut colours: Vec<[u8; 3]> = Vec::new();
    let mut dark = 0;
    for (i, c) in display_values(&f).iter().enumerate() {
        if !mask[i] {
            continue;
        }
        let q = [(c.x * 16.0) as u8, (c.y * 16.0) as u8, (c.z * 16.0) as u8];
        if c.max_element() < 0.25 {
            dark += 1;
        } else if !colours.contains(&q) {
            colours.push(q);
        }
    }
    assert!(colours.len() >= 8, "{} distinct cell colours", colours.len());
    assert!(dark > 50, "{dark} edge pixels");
}

/// Issue 16, smooth filtering: a 16 x 16 texture of random texels baked onto the quad and
/// seen magnified (about 8 pixels a texel): box lookups draw each cell flat with hard edges,
/// smooth ones interpolate between cells as the UV render's bilinear magnification does, so
/// their PSNR against the UV render is higher.
#[test]
fn magnified_smooth_render_is_closer_to_the_uv_render_than_box() {
    let n = 16u32;
    let mut x = 0x2545_f491_4f6c_dd1du64;
    let texels: Vec<u8> = (0..n * n * 4)
        .map(|i| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            if i % 4 == 3 {
                255
            } else {
                (x >> 24) as u8
            }
        })
        .collect();
    let tex = octex::Texture2D::from_rgba8(n, n, texels).unwrap();
    let mut mesh = quad();
    mesh.materials = vec![octex::Material { texture: Some(std::sync::Arc::new(tex)), ..Default::default() }];
    mesh.triangle_materials = vec![0; mesh.triangles.len()];
    let baked = octex::bake::bake(&mesh, &octex::bake::BakeOptions::default()).unwrap();
    let packed = baked.pack();
    let rm = RenderMesh::from_mesh(&mesh).unwrap();
    // Looking at the middle half of the quad: 8 x 8 texels across 64 x 64 pixels.
    let mut cam = Camera::new(Vec3::new(0.0, 0.0, 2.0), Vec3::ZERO, Vec3::Y, 64, 64);
    cam.fov_y = 2.0 * (0.5f32 / 2.0).atan().to_degrees();
    cam.near = 0.01;
    let opts = RenderOptions { spp: 4, jitter: false, ..Default::default() };
    let (uv, _) = render(&rm, &cam, &UvTextures::new(&mesh.materials), &opts).unwrap();
    let octex_render = |f: octex::Filter| {
        let texturing = OctexTexturing::new(&packed).with_filter(f);
        assert_eq!(texturing.filter(), f);
        render(&rm, &cam, &texturing, &opts).unwrap().0
    };
    let boxed = octex_render(octex::Filter::Box);
    let smooth = octex_render(octex::Filter::Smooth);
    let mask = eroded_mask(&uv, 1.0, 1);
    assert!(mask.iter().filter(|&&m| m).count() > 3000);
    let want = display_values(&uv);
    let p_box = psnr(&display_values(&boxed), &want, &mask);
    let p_smooth = psnr(&display_values(&smooth), &want, &mask);
    eprintln!("magnified 8x: PSNR against the UV render: box {p_box:.2} dB, smooth {p_smooth:.2} dB");
    // Measured: box 20.4 dB, smooth 22.5 dB (the baked cells are about 1.035 texels wide and
    // not aligned with them, which bounds both).
    assert!(p_smooth > p_box + 1.0, "box {p_box:.2} dB, smooth {p_smooth:.2} dB");
}

/// Issue 16, thin parts at a distance: the wing painted red from above and blue from below,
/// rendered small (the whole 2 x 4 wing across 40 pixels: its coarse levels hold both sides),
/// shows no purple from either side, with either filter (the core's tests/thin_far.rs shows
/// that the filtered samples alone, read without a normal, are purple there).
#[test]
fn a_two_coloured_wing_rendered_small_shows_no_purple() {
    use octex::paint::{Brush, BrushColor, Session, Settings, Stroke};
    let m = octex::mesh::builtin("wing").unwrap();
    let surface = Surface::new(&m);
    let rm = RenderMesh::from_mesh(&m).unwrap();
    let b = m.bounds();
    let (w, h) = (320u32, 240u32);
    let view = |d: Vec3, w, h| octex::paint::Camera::framing(b.center(), b.extent().length() * 0.5, d, w, h);
    let cover = |color: [f32; 3]| {
        let r = h as f32 / 12.0;
        let mut pts = Vec::new();
        let mut y = r * 0.5;
        while y < h as f32 {
            pts.push([0.0, y]);
            pts.push([w as f32, y]);
            y += r;
        }
        Stroke::new(Brush { color: BrushColor::Rgb(color), radius: r, hardness: 1.0, ..Brush::default() }, &pts)
    };
    let purple = |f: &Frame| {
        display_values(f)
            .iter()
            .zip(&f.coverage)
            .filter(|(c, &a)| a > 0.99 && c.x - c.y > 0.15 && c.z - c.y > 0.15)
            .count()
    };
    {
        let settings = Settings::default();
        let tex = octex::Octex::new(&surface, vec![octex::ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
        let mut s = Session::with_undo_budget(tex, surface.clone(), 0);
        s.apply_stroke(&view(Vec3::new(0.15, 1.0, 0.1), w, h), &cover([0.9, 0.1, 0.1]), &settings).unwrap();
        s.apply_stroke(&view(Vec3::new(0.15, -1.0, 0.1), w, h), &cover([0.1, 0.2, 0.9]), &settings).unwrap();
        let packed = s.into_octex().pack();
        for dir in [Vec3::new(0.15, 1.0, 0.1), Vec3::new(0.15, -1.0, 0.1)] {
            for f in [octex::Filter::Box, octex::Filter::Smooth] {
                let texturing = OctexTexturing::new(&packed).with_filter(f);
                let (img, _) = render(&rm, &view(dir, 40, 30), &texturing, &RenderOptions::default()).unwrap();
                let covered = img.coverage.iter().filter(|&&a| a > 0.99).count();
                assert!(covered > 40, "{covered} pixels");
                let p = purple(&img);
                assert_eq!(p, 0, "{f:?} from {dir}: {p} of {covered} pixels purple");
            }
        }
    }
}
