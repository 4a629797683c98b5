//! `octex export` from the command line, against independent oracles: the Khronos glTF
//! validator, the renderer (an exported GLB rendered with its UV textures against the model
//! rendered with its octex), a bake of the exported file back into an octex, and the
//! one-line error contract.
//!
//! The validator is the npm package `gltf-validator` (a devDependency of web/, installed by
//! `npm ci` in `.ci/run`); where it is missing outside CI the validator checks say so on
//! stderr and are skipped, in CI (`CI` set) they fail.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use glam::{Vec2, Vec3};
use octex::{ChannelDesc, Octex, Surface};

fn octex(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_octex")).args(args).output().unwrap()
}

fn ok(args: &[&str]) -> String {
    let o = octex(args);
    assert!(o.status.success(), "octex {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/models")
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Runs the Khronos validator on `files`; asserts 0 errors and 0 warnings on each.
fn validate(files: &[&Path]) {
    let script = repo().join("web/e2e/gltf-validate.mjs");
    if !repo().join("web/node_modules/gltf-validator").is_dir() {
        assert!(std::env::var_os("CI").is_none(), "gltf-validator is not installed: run `cd web && npm ci`");
        eprintln!("note: gltf-validator not installed (cd web && npm ci); validator checks skipped");
        return;
    }
    let mut cmd = Command::new("node");
    cmd.arg(&script);
    for f in files {
        cmd.arg(f);
    }
    let o = cmd.output().expect("node runs");
    assert!(o.status.success(), "validator: {}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(text.lines().count(), files.len(), "{text}");
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        eprintln!("validator: {line}");
        assert_eq!(v["errors"], 0, "{line}");
        assert_eq!(v["warnings"], 0, "{line}");
    }
}

/// A camera JSON file for `model` (the renderer's default framing), 640 x 480.
fn camera_for(model: &octex::Mesh, path: &Path) -> octex::paint::Camera {
    let cam = octex_render::camera::frame_bounds(&model.bounds(), 640, 480);
    std::fs::write(path, serde_json::to_string(&cam).unwrap()).unwrap();
    cam
}

/// With `OCTEX_EXPORT_TEST_KEEP=DIR`, copies `files` there (to look at a failure).
fn keep(files: &[&Path]) {
    if let Some(d) = std::env::var_os("OCTEX_EXPORT_TEST_KEEP") {
        let d = PathBuf::from(d);
        let _ = std::fs::create_dir_all(&d);
        for f in files {
            let _ = std::fs::copy(f, d.join(f.file_name().unwrap()));
        }
    }
}

fn load_rgb(p: &Path) -> image::RgbImage {
    image::open(p).unwrap().to_rgb8()
}

/// Pixels inside the silhouette of `img` (not background, and no background within 2 px).
fn inside_mask(img: &image::RgbImage) -> Vec<bool> {
    let bg = img.get_pixel(0, 0).0;
    let (w, h) = (img.width() as i64, img.height() as i64);
    let mut mask = vec![false; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            let mut all = true;
            'n: for dy in -2..=2 {
                for dx in -2..=2 {
                    let (xx, yy) = (x + dx, y + dy);
                    if xx < 0 || yy < 0 || xx >= w || yy >= h || img.get_pixel(xx as u32, yy as u32).0 == bg {
                        all = false;
                        break 'n;
                    }
                }
            }
            mask[(y * w + x) as usize] = all;
        }
    }
    mask
}

/// PSNR (dB, 8-bit) of `a` against `b` over the pixels of `mask`.
fn psnr(a: &image::RgbImage, b: &image::RgbImage, mask: &[bool]) -> f64 {
    let (mut se, mut n) = (0.0f64, 0u64);
    for (i, (pa, pb)) in a.pixels().zip(b.pixels()).enumerate() {
        if mask[i] {
            for c in 0..3 {
                let d = pa.0[c] as f64 - pb.0[c] as f64;
                se += d * d;
            }
            n += 3;
        }
    }
    assert!(n > 3000, "too few pixels inside the silhouette: {n}");
    let mse = se / n as f64;
    if mse == 0.0 {
        99.0
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    }
}

/// A small deterministic generator (the test must not depend on a crate's RNG stream).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32) / (1u64 << 24) as f32
    }
}

/// Area-weighted random points on `mesh`: (position, face normal).
fn surface_points(mesh: &octex::Mesh, n: usize, seed: u64) -> Vec<(Vec3, Vec3)> {
    let areas: Vec<f32> = (0..mesh.triangles.len())
        .map(|t| {
            let [a, b, c] = mesh.triangle(t);
            0.5 * (b - a).cross(c - a).length()
        })
        .collect();
    let mut cdf = Vec::with_capacity(areas.len());
    let mut acc = 0.0f64;
    for a in &areas {
        acc += *a as f64;
        cdf.push(acc);
    }
    let mut rng = Lcg(seed);
    (0..n)
        .map(|_| {
            let r = rng.next() as f64 * acc;
            let t = cdf.partition_point(|&c| c < r).min(areas.len() - 1);
            let [a, b, c] = mesh.triangle(t);
            let (mut u, mut v) = (rng.next(), rng.next());
            if u + v > 1.0 {
                u = 1.0 - u;
                v = 1.0 - v;
            }
            (a + (b - a) * u + (c - a) * v, (b - a).cross(c - a).normalize_or_zero())
        })
        .collect()
}

/// Paints the bunny with soft and hard strokes of several colours from two views.
fn painted_bunny(dir: &Path) -> (PathBuf, PathBuf) {
    let model = models().join("bunny.off");
    let mesh = octex::mesh::load(&model).unwrap();
    let cam = octex_render::camera::frame_bounds(&mesh.bounds(), 800, 600);
    let mut back = cam;
    back.eye = cam.target - (cam.eye - cam.target);
    let view = |c: &octex::paint::Camera, flip: bool| {
        let strokes: Vec<serde_json::Value> = (0..9)
            .map(|k| {
                let y = 180.0 + 30.0 * k as f32;
                let colour = [[0.9, 0.1, 0.1], [0.1, 0.6, 0.2], [0.1, 0.2, 0.9]][k % 3];
                let xs = if flip { [560.0, 240.0] } else { [240.0, 560.0] };
                let hardness = [0.3, 0.5, 0.7][k % 3];
                let radius = 10 + 4 * (k % 4);
                serde_json::json!({
                    "color": colour, "radius": radius, "hardness": hardness,
                    "points": [[xs[0], y], [400.0, y + 25.0], [xs[1], y - 10.0]]
                })
            })
            .collect();
        serde_json::json!({"camera": c, "strokes": strokes})
    };
    let script = serde_json::json!({"views": [view(&cam, false), view(&back, true)]});
    let sp = dir.join("bunny.json");
    std::fs::write(&sp, script.to_string()).unwrap();
    let otx = dir.join("bunny.otx");
    ok(&["paint", s(&model), s(&otx), "--script", s(&sp)]);
    (model, otx)
}

/// Seam pixels: where chart boundaries of the exported mesh (edges split in texture space
/// but joined on the surface) are visible in `cam`'s image.
fn seam_pixels(exported: &octex::Mesh, cam: &octex::paint::Camera) -> Vec<bool> {
    use std::collections::HashMap;
    let key = |p: Vec3| p.to_array().map(f32::to_bits);
    let mut by_index: HashMap<(u32, u32), u32> = HashMap::new();
    let mut by_position: HashMap<([u32; 3], [u32; 3]), u32> = HashMap::new();
    for t in &exported.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *by_index.entry((a.min(b), a.max(b))).or_default() += 1;
            let (pa, pb) = (key(exported.positions[a as usize]), key(exported.positions[b as usize]));
            *by_position.entry((pa.min(pb), pa.max(pb))).or_default() += 1;
        }
    }
    let bvh = octex::Bvh::new(exported);
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut mask = vec![false; w * h];
    for (&(a, b), &n) in &by_index {
        let (pa, pb) = (exported.positions[a as usize], exported.positions[b as usize]);
        let (ka, kb) = (key(pa), key(pb));
        if n != 1 || by_position.get(&(ka.min(kb), ka.max(kb))).copied().unwrap_or(0) < 2 {
            continue;
        }
        let (Some(sa), Some(sb)) = (cam.project(pa), cam.project(pb)) else { continue };
        let steps = ((sb - sa).truncate().length() * 2.0).ceil().max(1.0) as usize;
        for i in 0..=steps {
            let t = i as f32 / steps as f32;
            let p = pa + (pb - pa) * t;
            let sp = sa + (sb - sa) * t;
            let (x, y) = (sp.x.floor() as i64, sp.y.floor() as i64);
            if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                continue;
            }
            let d = p - cam.eye;
            let dist = d.length();
            let visible = match bvh.raycast(cam.eye, d / dist, dist * 1.001) {
                Some(hit) => hit.t >= dist * 0.999,
                None => true,
            };
            if visible {
                mask[y as usize * w + x as usize] = true;
            }
        }
    }
    mask
}

#[test]
fn painted_bunny_exports_faithfully_validates_and_bakes_back() {
    let dir = tempfile::tempdir().unwrap();
    let (model, otx) = painted_bunny(dir.path());
    let glb = dir.path().join("bunny.glb");
    let json = ok(&["export", s(&model), s(&otx), "-o", s(&glb), "--json"]);
    let report: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(report["kind"], "glb");
    assert_eq!(report["uv"], "auto");
    // The default size: the least power of two from 2048 whose texels are a third of the
    // finest painted cell (the octex's deepest level), or more.
    let side = report["image_size"][0].as_u64().unwrap();
    let per_cell = report["texels_per_cell"].as_f64().unwrap();
    let otx_tree = octex::io::load(&otx).unwrap();
    let finest = otx_tree.root_cell().extent().max_element() as f64 / (1u64 << otx_tree.stats().max_depth) as f64;
    assert!((report["finest_cell"].as_f64().unwrap() - finest).abs() <= 1e-6 * finest, "{json}");
    assert!((per_cell - finest * report["texels_per_unit"].as_f64().unwrap()).abs() < 1e-6, "{json}");
    assert!(per_cell >= 3.0 && (2048..=8192).contains(&side), "{json}");
    assert!(report["charts"].as_u64().unwrap() >= 1);
    assert_eq!(report["files"][0]["bytes"].as_u64().unwrap(), std::fs::metadata(&glb).unwrap().len());
    eprintln!("export: {json}");
    validate(&[&glb]);

    // Fidelity: the GLB with its UV texture against the model with its octex, same camera.
    let mesh = octex::mesh::load(&model).unwrap();
    let cam_path = dir.path().join("cam.json");
    let cam = camera_for(&mesh, &cam_path);
    let (a, b) = (dir.path().join("uv.png"), dir.path().join("octex.png"));
    ok(&["render", s(&glb), "--uv", "--camera", s(&cam_path), "--spp", "4", "-o", s(&a)]);
    ok(&["render", s(&model), "--octex", s(&otx), "--camera", s(&cam_path), "--spp", "4", "-o", s(&b)]);
    keep(&[&a, &b, &glb, &otx]);
    let (ia, ib) = (load_rgb(&a), load_rgb(&b));
    let inside = inside_mask(&ib);
    let db = psnr(&ia, &ib, &inside);
    eprintln!("painted bunny: PSNR {db:.2} dB inside the silhouette");
    assert!(db >= 38.0, "PSNR {db:.2} dB < 38");

    // No seams: the error along visible chart boundaries is at most twice the mean error
    // elsewhere inside the silhouette.
    let exported = octex::mesh::load(&glb).unwrap();
    let seams = seam_pixels(&exported, &cam);
    let err = |i: usize| -> f64 {
        let (pa, pb) = (ia.as_raw(), ib.as_raw());
        (0..3).map(|c| (pa[3 * i + c] as f64 - pb[3 * i + c] as f64).abs()).sum::<f64>() / 3.0
    };
    let (mut es, mut ns, mut eo, mut no) = (0.0, 0usize, 0.0, 0usize);
    for i in 0..inside.len() {
        if !inside[i] {
            continue;
        }
        if seams[i] {
            es += err(i);
            ns += 1;
        } else {
            eo += err(i);
            no += 1;
        }
    }
    assert!(ns > 200, "seam pixels: {ns}");
    let (ms, mo) = (es / ns as f64, eo / no as f64);
    eprintln!("seams: mean error {ms:.3} on {ns} seam pixels, {mo:.3} on {no} others");
    assert!(ms <= 2.0 * mo.max(0.05), "seam error {ms:.3} > 2 x {mo:.3}");

    // Round trip: bake the GLB back into an octex; compare samples at surface points.
    let rt = dir.path().join("rt.otx");
    ok(&["bake", s(&glb), "-o", s(&rt)]);
    let (orig, back) = (octex::io::load(&otx).unwrap().pack(), octex::io::load(&rt).unwrap().pack());
    let pts = surface_points(&mesh, 20_000, 7);
    let texel = 1.0 / report["texels_per_unit"].as_f64().unwrap() as f32;
    let within = |footprint: f32| {
        let close = pts
            .iter()
            .filter(|(p, n)| {
                let x = orig.filtered(*p, Some(*n), footprint * texel, 0);
                let y = back.filtered(*p, Some(*n), footprint * texel, 0);
                (0..3).all(|c| (x[c] - y[c]).abs() <= 3.0 / 255.0 + 1e-6)
            })
            .count();
        close as f64 / pts.len() as f64
    };
    for f in [0.0, 1.0, 2.0, 4.0] {
        eprintln!(
            "round trip: {:.2}% of {} surface points within 3/255 (footprint {f} texels)",
            100.0 * within(f),
            pts.len()
        );
    }
    // Every point counts, paint edges included: texels a third of the finest cell hold the
    // value of the cell under their centres, and the bake gives each cell the texels centred
    // in it, so edges cost only leaves without a texel centre.
    let all = within(0.0);
    assert!(all >= 0.99, "{:.2}% of all surface points within 3/255", 100.0 * all);
    // Reported apart: points away from paint edges (no change within two texels).
    let flat = |p: Vec3, n: Vec3| {
        let x = orig.lookup(p, Some(n), 0);
        let (t1, t2) = (n.any_orthonormal_vector(), n.cross(n.any_orthonormal_vector()));
        [t1, -t1, t2, -t2, t1 + t2, t1 - t2, -t1 + t2, -t1 - t2].iter().all(|d| {
            let y = orig.lookup(p + *d * (2.0 * texel), Some(n), 0);
            (0..3).all(|c| (x[c] - y[c]).abs() <= 1.0 / 255.0)
        })
    };
    let (mut nflat, mut good) = (0usize, 0usize);
    for (p, n) in &pts {
        if flat(*p, *n) {
            nflat += 1;
            let (x, y) = (orig.lookup(*p, Some(*n), 0), back.lookup(*p, Some(*n), 0));
            good += (0..3).all(|c| (x[c] - y[c]).abs() <= 3.0 / 255.0 + 1e-6) as usize;
        }
    }
    eprintln!(
        "round trip: {:.2}% of {nflat} points away from paint edges within 3/255, {:.2}% of the {} others",
        100.0 * good as f64 / nflat.max(1) as f64,
        100.0 * (all * pts.len() as f64 - good as f64) / (pts.len() - nflat).max(1) as f64,
        pts.len() - nflat
    );
}

#[test]
fn baked_spider_exports_with_its_own_uvs() {
    let dir = tempfile::tempdir().unwrap();
    let model = models().join("spider/spider.obj");
    let otx = dir.path().join("spider.otx");
    ok(&["bake", s(&model), "-o", s(&otx), "--max-depth", "11"]);
    let glb = dir.path().join("spider.glb");
    let json = ok(&["export", s(&model), s(&otx), "-o", s(&glb), "--uv", "model", "--size", "1024", "--json"]);
    let report: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(report["uv"], "model");
    // The spider's UVs repeat past the unit square with triangles across tile edges.
    assert_eq!(report["uv_layout"], "wrapped");
    assert_eq!(report["texture_sets"], 4, "one per material used (Brusttex has no faces)");
    validate(&[&glb]);
    let mesh = octex::mesh::load(&model).unwrap();
    let cam_path = dir.path().join("cam.json");
    camera_for(&mesh, &cam_path);
    let (a, b) = (dir.path().join("uv.png"), dir.path().join("octex.png"));
    ok(&["render", s(&glb), "--uv", "--camera", s(&cam_path), "-o", s(&a)]);
    ok(&["render", s(&model), "--octex", s(&otx), "--camera", s(&cam_path), "-o", s(&b)]);
    let (ia, ib) = (load_rgb(&a), load_rgb(&b));
    let db = psnr(&ia, &ib, &inside_mask(&ib));
    eprintln!("baked spider (--uv model): PSNR {db:.2} dB inside the silhouette");
    assert!(db >= 38.0, "PSNR {db:.2} dB < 38");
}

/// The thin wing: top painted red, bottom blue, in cells thicker than the wing (normal-
/// tagged samples); every texel of a top face must be red and of a bottom face blue.
#[test]
fn thin_wing_keeps_both_sides_apart() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = octex::mesh::builtin("wing").unwrap();
    let surface = Surface::new(&mesh);
    let mut t = Octex::new(&surface, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    for (p, n) in surface_points(&mesh, 60_000, 3) {
        let c = if n.y >= 0.0 { [1.0, 0.0, 0.0, 1.0] } else { [0.0, 0.0, 1.0, 1.0] };
        t.set_value_at(p, 6, Some(n), 0, c, &surface).unwrap();
    }
    t.update_filtered();
    let otx = dir.path().join("wing.otx");
    octex::io::save(&t, &otx).unwrap();
    let glb = dir.path().join("wing.glb");
    ok(&["export", "builtin:wing", s(&otx), "-o", s(&glb), "--uv", "auto", "--size", "512"]);
    validate(&[&glb]);
    let exported = octex::mesh::load(&glb).unwrap();
    let tex = exported.materials[0].texture.clone().expect("a base colour texture");
    let uvs = exported.uvs.as_ref().unwrap();
    let (mut good, mut total) = (0, 0);
    for (k, tri) in exported.triangles.iter().enumerate() {
        let [a, b, c] = exported.triangle(k);
        let n = (b - a).cross(c - a).normalize_or_zero();
        if n.y.abs() < 0.9 {
            continue;
        }
        let uv = (uvs[tri[0] as usize] + uvs[tri[1] as usize] + uvs[tri[2] as usize]) / 3.0;
        let v = tex.bilinear(Vec2::new(uv.x, uv.y));
        let want_red = n.y > 0.0;
        total += 1;
        if (want_red && v.x > 0.9 && v.z < 0.1) || (!want_red && v.z > 0.9 && v.x < 0.1) {
            good += 1;
        }
    }
    assert!(total > 1000);
    assert!(good as f64 >= 0.99 * total as f64, "{good} of {total} faces keep their side's colour");
}

/// An octex with the PBR channels (base colour, roughness, metallic, height, emission) and
/// one more: glTF with every texture, and an OBJ folder with EXR for the float channels.
#[test]
fn multichannel_octex_exports_every_texture() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = octex::mesh::builtin("sphere").unwrap();
    let surface = Surface::new(&mesh);
    let mut t = Octex::new(
        &surface,
        vec![
            ChannelDesc::color("base_color", [0.8, 0.8, 0.8]),
            ChannelDesc::scalar("roughness", 0.5),
            ChannelDesc::scalar("metallic", 0.0),
            ChannelDesc::scalar("height", 0.0),
            ChannelDesc::color("emission", [0.0; 3]),
            ChannelDesc::color("specular", [0.04; 3]),
        ],
    )
    .unwrap();
    for (p, n) in surface_points(&mesh, 20_000, 11) {
        let node = t.touch_leaf(p, 6, &surface).unwrap();
        let f = |x: f32| 0.5 + 0.5 * (4.0 * x).sin();
        t.set_node_value(node, 0, [f(p.x), f(p.y), f(p.z), 1.0]);
        t.set_node_value(node, 1, [f(p.y), 0.0, 0.0, 0.0]);
        t.set_node_value(node, 2, [if p.z > 0.0 { 1.0 } else { 0.0 }, 0.0, 0.0, 0.0]);
        t.set_node_value(node, 3, [0.5 * f(p.x + p.y), 0.0, 0.0, 0.0]);
        t.set_node_value(node, 4, [if n.x > 0.7 { 1.0 } else { 0.0 }, 0.2, 0.0, 1.0]);
    }
    t.update_filtered();
    let otx = dir.path().join("pbr.otx");
    octex::io::save(&t, &otx).unwrap();
    let glb = dir.path().join("pbr.glb");
    let json = ok(&["export", "builtin:sphere", s(&otx), "-o", s(&glb), "--uv", "auto", "--size", "256", "--json"]);
    let report: serde_json::Value = serde_json::from_str(&json).unwrap();
    let roles: Vec<&str> = report["channels"].as_array().unwrap().iter().map(|c| c["role"].as_str().unwrap()).collect();
    assert_eq!(roles, ["base_color", "roughness", "metallic", "height", "emission", "extra"]);
    std::fs::create_dir(dir.path().join("gltf")).unwrap();
    let gltf = dir.path().join("gltf/pbr.gltf");
    ok(&["export", "builtin:sphere", s(&otx), "-o", s(&gltf), "--uv", "auto", "--size", "256"]);
    validate(&[&glb, &gltf]);
    // The glTF names every texture where viewers look for it.
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&gltf).unwrap()).unwrap();
    let mat = &doc["materials"][0];
    for key in ["baseColorTexture", "metallicRoughnessTexture"] {
        assert!(mat["pbrMetallicRoughness"][key].is_object(), "{key}: {mat}");
    }
    assert!(mat["normalTexture"].is_object() && mat["emissiveTexture"].is_object(), "{mat}");
    assert_eq!(mat["extras"]["octex"]["extra_images"][0]["name"], "specular");
    let prim = &doc["meshes"][0]["primitives"][0]["attributes"];
    assert!(prim["TANGENT"].is_number(), "{prim}");
    // OBJ folder with EXR for the float channels.
    let folder = dir.path().join("obj");
    ok(&["export", "builtin:sphere", s(&otx), "-o", s(&folder), "--uv", "auto", "--size", "128", "--format", "exr"]);
    let mut names: Vec<String> =
        std::fs::read_dir(&folder).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert_eq!(
        names,
        [
            "sphere.mtl",
            "sphere.obj",
            "sphere_base_color.png",
            "sphere_emission.png",
            "sphere_height.exr",
            "sphere_metallic.exr",
            "sphere_roughness.exr",
            "sphere_specular.png"
        ]
    );
    let mtl = std::fs::read_to_string(folder.join("sphere.mtl")).unwrap();
    for key in ["map_Kd sphere_base_color.png", "map_Pr sphere_roughness.exr", "map_Pm sphere_metallic.exr", "map_Ke"] {
        assert!(mtl.contains(key), "{key} in {mtl}");
    }
    // The OBJ loads back with its texture (our loader, tobj underneath).
    let back = octex::mesh::load(&folder.join("sphere.obj")).unwrap();
    assert_eq!(back.triangles.len(), mesh.triangles.len());
    assert!(back.materials.iter().any(|m| m.texture.is_some()));
}

#[test]
fn vertex_colors_and_subdivision() {
    let dir = tempfile::tempdir().unwrap();
    let (model, otx) = painted_bunny(dir.path());
    let ply = dir.path().join("bunny.ply");
    let json = ok(&["export", s(&model), s(&otx), "-o", s(&ply), "--subdivide-to", "0.002", "--json"]);
    let report: serde_json::Value = serde_json::from_str(&json).unwrap();
    let back = octex::mesh::load(&ply).unwrap();
    assert_eq!(report["triangles"].as_u64().unwrap() as usize, back.triangles.len());
    assert!(back.triangles.len() > 75_408, "subdivided: {}", back.triangles.len());
    let head = std::fs::read(&ply).unwrap();
    let head = String::from_utf8_lossy(&head[..300]);
    assert!(head.contains("property uchar red\nproperty uchar green\nproperty uchar blue"), "{head}");
    let glb = dir.path().join("bunny_vc.glb");
    ok(&["export", s(&model), s(&otx), "-o", s(&glb), "--vertex-colors"]);
    validate(&[&glb]);
}

/// Asserts a clean failure: exit code 2, one `error:` line naming `name`, no panic.
fn assert_clean_error(out: &Output, name: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {err}");
    assert!(lines[0].starts_with("error: ") && lines[0].contains(name), "names {name}: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn bad_input_is_one_error_line_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let otx = dir.path().join("s.otx");
    ok(&["new", "builtin:sphere", "-o", s(&otx)]);
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let glb = out.join("s.glb");
    let bunny = models().join("bunny.off");
    let bunny_otx = dir.path().join("b.otx");
    ok(&["new", s(&bunny), "-o", s(&bunny_otx)]);
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["--channels".into(), "albedo".into()], "albedo"),
        (vec!["--size".into(), "16385".into()], "16385"),
        (vec!["--format".into(), "exr".into()], "EXR"),
    ];
    for (extra, name) in cases {
        let mut args = vec!["export".to_string(), "builtin:sphere".into(), s(&otx).into(), "-o".into(), s(&glb).into()];
        args.extend(extra);
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        assert_clean_error(&octex(&a), name);
    }
    // A model without UVs, asked for its UVs.
    assert_clean_error(
        &octex(&["export", s(&bunny), s(&bunny_otx), "-o", s(&glb), "--uv", "model"]),
        "texture coordinates",
    );
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 0, "nothing written");
    // An unwritable output: a folder where the file should go, and a path under a file.
    let blocked = out.join("blocked.glb");
    std::fs::create_dir(&blocked).unwrap();
    assert_clean_error(
        &octex(&["export", "builtin:sphere", s(&otx), "-o", s(&blocked), "--size", "64"]),
        "blocked.glb",
    );
    let under_file = otx.join("x.glb");
    assert_clean_error(&octex(&["export", "builtin:sphere", s(&otx), "-o", s(&under_file), "--size", "64"]), "x.glb");
    let names: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(names, ["blocked.glb"], "no temporary files left: {names:?}");
    assert!(std::fs::read_dir(&blocked).unwrap().next().is_none());
}
