//! glTF 2.0 loading (.gltf with embedded and external buffers, .glb), node transforms,
//! materials and textures, and vertex animation (morph targets, a two-joint skin, channels).
//! The files are generated here: JSON built with serde_json, buffers packed by hand.

use std::path::{Path, PathBuf};

use glam::{Quat, Vec2, Vec3};
use octex::{mesh, Error};
use serde_json::{json, Value};

/// Accumulates a binary buffer, buffer views and accessors.
#[derive(Default)]
struct Builder {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Builder {
    fn view(&mut self, bytes: &[u8]) -> usize {
        while self.bin.len() % 4 != 0 {
            self.bin.push(0);
        }
        self.views.push(json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()}));
        self.bin.extend_from_slice(bytes);
        self.views.len() - 1
    }

    fn f32s(&mut self, data: &[f32], ty: &str, bounds: bool) -> usize {
        let n = match ty {
            "SCALAR" => 1,
            "VEC2" => 2,
            "VEC3" => 3,
            "VEC4" => 4,
            "MAT4" => 16,
            _ => unreachable!(),
        };
        let bytes: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
        let v = self.view(&bytes);
        let mut acc = json!({"bufferView": v, "componentType": 5126, "count": data.len() / n, "type": ty});
        if bounds {
            let mut lo = vec![f32::INFINITY; n];
            let mut hi = vec![f32::NEG_INFINITY; n];
            for c in data.chunks(n) {
                for k in 0..n {
                    lo[k] = lo[k].min(c[k]);
                    hi[k] = hi[k].max(c[k]);
                }
            }
            acc["min"] = json!(lo);
            acc["max"] = json!(hi);
        }
        self.accessors.push(acc);
        self.accessors.len() - 1
    }

    fn u16s(&mut self, data: &[u16], ty: &str) -> usize {
        let bytes: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
        let n = if ty == "VEC4" { 4 } else { 1 };
        let v = self.view(&bytes);
        self.accessors.push(json!({"bufferView": v, "componentType": 5123, "count": data.len() / n, "type": ty}));
        self.accessors.len() - 1
    }
}

fn b64(data: &[u8]) -> String {
    const A: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in data.chunks(3) {
        let n = (c[0] as u32) << 16 | (*c.get(1).unwrap_or(&0) as u32) << 8 | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

fn png_bytes(rgba: [u8; 4]) -> Vec<u8> {
    let img = image::RgbaImage::from_pixel(2, 2, image::Rgba(rgba));
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

/// A unit quad in the xy plane (two triangles, normals +z, UVs with glTF's v down), placed by
/// a node translated by (10, 0, 0) and scaled by 2, with a textured material.
fn quad_document(b: &mut Builder, image: Value) -> Value {
    let pos = b.f32s(&[0., 0., 0., 1., 0., 0., 1., 1., 0., 0., 1., 0.], "VEC3", true);
    let nrm = b.f32s(&[0., 0., 1., 0., 0., 1., 0., 0., 1., 0., 0., 1.], "VEC3", false);
    let uv = b.f32s(&[0., 1., 1., 1., 1., 0., 0., 0.], "VEC2", false);
    let idx = b.u16s(&[0, 1, 2, 0, 2, 3], "SCALAR");
    json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"translation": [10.0, 0.0, 0.0], "children": [1]}, {"scale": [2.0, 2.0, 2.0], "mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": pos, "NORMAL": nrm, "TEXCOORD_0": uv},
                                     "indices": idx, "material": 0}]}],
        "materials": [{"name": "paint", "pbrMetallicRoughness": {
            "baseColorFactor": [0.5, 0.25, 1.0, 1.0], "baseColorTexture": {"index": 0}}}],
        "textures": [{"source": 0}],
        "images": [image],
    })
}

fn finish(mut doc: Value, b: &Builder, buffer: Value) -> Value {
    doc["bufferViews"] = json!(b.views);
    doc["accessors"] = json!(b.accessors);
    doc["buffers"] = json!([buffer]);
    doc
}

fn check_quad(m: &octex::Mesh) {
    assert_eq!(m.triangles.len(), 2);
    let b = m.bounds();
    assert!((b.min - Vec3::new(10.0, 0.0, 0.0)).length() < 1e-6, "{b:?}");
    assert!((b.max - Vec3::new(12.0, 2.0, 0.0)).length() < 1e-6, "{b:?}");
    // glTF v = 1 at vertex 0 (bottom-left) becomes our v = 0.
    let uv = m.uvs.as_ref().unwrap();
    assert_eq!(uv[0], Vec2::new(0.0, 0.0));
    assert_eq!(uv[2], Vec2::new(1.0, 1.0));
    assert!(m.normals.iter().all(|n| (*n - Vec3::Z).length() < 1e-6));
    assert_eq!(m.materials[0].base_color, [0.5, 0.25, 1.0, 1.0]);
    let t = m.materials[0].texture.as_ref().expect("texture loaded");
    assert_eq!(t.texel(0, 0, 0), [1, 2, 3, 255]);
    assert!(m.animation.is_none());
    // Counter-clockwise seen from +z.
    let [a, b2, c] = m.triangle(0);
    assert!((b2 - a).cross(c - a).z > 0.0);
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn gltf_with_embedded_base64_buffer_and_image() {
    let mut b = Builder::default();
    let img = json!({"uri": format!("data:image/png;base64,{}", b64(&png_bytes([1, 2, 3, 255])))});
    let doc = quad_document(&mut b, img);
    let uri = format!("data:application/octet-stream;base64,{}", b64(&b.bin));
    let doc = finish(doc, &b, json!({"byteLength": b.bin.len(), "uri": uri}));
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "quad.gltf", doc.to_string().as_bytes());
    check_quad(&mesh::load(&p).unwrap());
}

#[test]
fn gltf_with_external_buffer_and_image() {
    let mut b = Builder::default();
    let doc = quad_document(&mut b, json!({"uri": "tex%20ture.png"}));
    let doc = finish(doc, &b, json!({"byteLength": b.bin.len(), "uri": "quad.bin"}));
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "quad.bin", &b.bin);
    write(dir.path(), "tex ture.png", &png_bytes([1, 2, 3, 255]));
    let p = write(dir.path(), "quad.GLTF", doc.to_string().as_bytes());
    let m = mesh::load(&p).unwrap();
    check_quad(&m);
    assert!(m.materials[0].texture_path.as_ref().unwrap().ends_with("tex ture.png"));
    // A missing buffer file is an error naming it.
    std::fs::remove_file(dir.path().join("quad.bin")).unwrap();
    let e = mesh::load(&p).unwrap_err().to_string();
    assert!(e.contains("quad.GLTF") && e.contains("quad.bin"), "{e}");
}

/// Packs a GLB container.
fn glb(json_text: &str, bin: &[u8]) -> Vec<u8> {
    let mut j = json_text.as_bytes().to_vec();
    while j.len() % 4 != 0 {
        j.push(b' ');
    }
    let mut bn = bin.to_vec();
    while bn.len() % 4 != 0 {
        bn.push(0);
    }
    let total = 12 + 8 + j.len() + 8 + bn.len();
    let mut out = Vec::new();
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((j.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(&j);
    out.extend((bn.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(&bn);
    out
}

#[test]
fn glb_with_image_in_buffer_view() {
    let mut b = Builder::default();
    let png = png_bytes([1, 2, 3, 255]);
    // The image goes in the binary chunk after the geometry.
    let mut doc = quad_document(&mut b, json!({}));
    let iv = b.view(&png);
    doc["images"] = json!([{"bufferView": iv, "mimeType": "image/png"}]);
    let doc = finish(doc, &b, json!({"byteLength": b.bin.len()}));
    let dir = tempfile::tempdir().unwrap();
    let bytes = glb(&doc.to_string(), &b.bin);
    let p = write(dir.path(), "quad.glb", &bytes);
    check_quad(&mesh::load(&p).unwrap());
    // Truncations anywhere are errors, not panics.
    for cut in [0, 11, 20, 100, bytes.len() / 2, bytes.len() - 4] {
        let t = write(dir.path(), "cut.glb", &bytes[..cut]);
        assert!(mesh::load(&t).is_err(), "cut at {cut}");
    }
}

#[test]
fn hostile_gltf_accessors_are_errors() {
    let mut b = Builder::default();
    let mut doc = quad_document(&mut b, json!({"uri": "none.png"}));
    let uri = format!("data:application/octet-stream;base64,{}", b64(&b.bin));
    // An accessor claiming far more elements than its view holds.
    b.accessors[0]["count"] = json!(1_000_000_000u64);
    doc = finish(doc, &b, json!({"byteLength": b.bin.len(), "uri": uri.clone()}));
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "big.gltf", doc.to_string().as_bytes());
    match mesh::load(&p) {
        Err(e @ Error::Mesh { .. }) => assert!(e.to_string().contains("big.gltf"), "{e}"),
        other => panic!("expected a mesh error, got {:?}", other.map(|m| m.triangles.len())),
    }
    // An index out of range.
    let mut b = Builder::default();
    let doc = quad_document(&mut b, json!({"uri": "none.png"}));
    let n = b.bin.len();
    b.bin[n - 2] = 9; // last index -> 9
    let uri = format!("data:application/octet-stream;base64,{}", b64(&b.bin));
    let doc = finish(doc, &b, json!({"byteLength": b.bin.len(), "uri": uri}));
    let p = write(dir.path(), "idx.gltf", doc.to_string().as_bytes());
    let e = mesh::load(&p).unwrap_err().to_string();
    assert!(e.contains("out of range"), "{e}");
    // A missing texture is a warning, not an error.
    let mut b = Builder::default();
    let doc = quad_document(&mut b, json!({"uri": "none.png"}));
    let uri = format!("data:application/octet-stream;base64,{}", b64(&b.bin));
    let doc = finish(doc, &b, json!({"byteLength": b.bin.len(), "uri": uri}));
    let p = write(dir.path(), "notex.gltf", doc.to_string().as_bytes());
    let m = mesh::load(&p).unwrap();
    assert!(m.materials[0].texture.is_none());
    assert_eq!(m.warnings.len(), 1, "{:?}", m.warnings);
    // Not JSON at all.
    let p = write(dir.path(), "junk.gltf", b"{\"asset\": ");
    assert!(matches!(mesh::load(&p), Err(Error::Mesh { .. })));
}

/// A vertical strip of 3 rows x 2 columns (x in 0..1, y = 0, 1, 2), skinned to two joints
/// (joint 0 at the origin, joint 1 at y = 1, a child of joint 0), with one morph target
/// moving the top row by +z, and an animation: joint 1 turns 90 degrees about z over 1 s,
/// the morph weight goes 0 -> 1, and joint 0 jumps (STEP) by +5 x at t = 2.
fn skinned_document() -> (Value, Vec<u8>) {
    let mut b = Builder::default();
    let pos: Vec<f32> = (0..3).flat_map(|r| [0.0, r as f32, 0.0, 1.0, r as f32, 0.0]).collect();
    let pa = b.f32s(&pos, "VEC3", true);
    let idx = b.u16s(&[0, 1, 3, 0, 3, 2, 2, 3, 5, 2, 5, 4], "SCALAR");
    // Bottom row joint 0, middle half/half, top joint 1.
    let joints: Vec<u16> = (0..6).flat_map(|_| [0, 1, 0, 0]).collect();
    let ja = b.u16s(&joints, "VEC4");
    let w: Vec<f32> = [[1.0, 0.0], [1.0, 0.0], [0.5, 0.5], [0.5, 0.5], [0.0, 1.0], [0.0, 1.0]]
        .iter()
        .flat_map(|w| [w[0], w[1], 0.0, 0.0])
        .collect();
    let wa = b.f32s(&w, "VEC4", false);
    let delta: Vec<f32> = (0..6).flat_map(|v| if v >= 4 { [0.0, 0.0, 1.0] } else { [0.0; 3] }).collect();
    let ta = b.f32s(&delta, "VEC3", true);
    // Inverse bind matrices: identity, translate(0, -1, 0). Column-major.
    let mut ibm = glam::Mat4::IDENTITY.to_cols_array().to_vec();
    ibm.extend(glam::Mat4::from_translation(Vec3::new(0.0, -1.0, 0.0)).to_cols_array());
    let ia = b.f32s(&ibm, "MAT4", false);
    let times = b.f32s(&[0.0, 1.0], "SCALAR", true);
    let q = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
    let rot = b.f32s(&[0.0, 0.0, 0.0, 1.0, q.x, q.y, q.z, q.w], "VEC4", false);
    let wts = b.f32s(&[0.0, 1.0], "SCALAR", false);
    let stimes = b.f32s(&[0.0, 2.0], "SCALAR", true);
    let steps = b.f32s(&[0.0, 0.0, 0.0, 5.0, 0.0, 0.0], "VEC3", false);
    let doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 2]}],
        "nodes": [
            {"name": "root", "children": [1]},
            {"name": "upper", "translation": [0.0, 1.0, 0.0]},
            {"name": "strip", "mesh": 0, "skin": 0, "translation": [100.0, 0.0, 0.0]},
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": pa, "JOINTS_0": ja, "WEIGHTS_0": wa},
                                     "indices": idx, "targets": [{"POSITION": ta}]}],
                    "weights": [0.0]}],
        "skins": [{"joints": [0, 1], "inverseBindMatrices": ia}],
        "animations": [{"name": "bend", "samplers": [
                {"input": times, "output": rot, "interpolation": "LINEAR"},
                {"input": times, "output": wts},
                {"input": stimes, "output": steps, "interpolation": "STEP"}],
            "channels": [
                {"sampler": 0, "target": {"node": 1, "path": "rotation"}},
                {"sampler": 1, "target": {"node": 2, "path": "weights"}},
                {"sampler": 2, "target": {"node": 0, "path": "translation"}}]}],
    });
    let doc = finish(doc, &b, json!({"byteLength": b.bin.len()}));
    (doc, b.bin)
}

#[test]
fn skin_and_morph_animation_poses() {
    let (doc, bin) = skinned_document();
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "strip.glb", &glb(&doc.to_string(), &bin));
    let m = mesh::load(&p).unwrap();
    let anim = m.animation.clone().expect("animation data");
    assert_eq!(m.positions.len(), 6);
    assert_eq!(anim.duration(), 2.0);
    assert_eq!(anim.clips[0].name, "bend");
    // Reference pose: the skin at rest is the bind pose; the skinned node's own transform
    // (x + 100) is ignored, as glTF requires.
    for (v, p) in m.positions.iter().enumerate() {
        let want = Vec3::new((v % 2) as f32, (v / 2) as f32, 0.0);
        assert!((*p - want).length() < 1e-5, "vertex {v}: {p}");
    }
    // t = 0: the animation starts at the rest values.
    let (p0, n0) = anim.pose(&m, 0.0);
    for (a, b) in p0.iter().zip(&m.positions) {
        assert!((*a - *b).length() < 1e-5);
    }
    assert!(n0.iter().all(|n| (n.length() - 1.0).abs() < 1e-4));
    // t = 1: joint 1 turned 90 degrees about z around (0, 1, 0); the top row first moved +z
    // by the morph (weight 1): (x, 2, 1) -> (-1, 1 + x, 1).
    let (p1, n1) = anim.pose(&m, 1.0);
    for x in 0..2 {
        let top = p1[4 + x];
        assert!((top - Vec3::new(-1.0, 1.0 + x as f32, 1.0)).length() < 1e-4, "top {x}: {top}");
        // The bottom row follows joint 0, which has not moved yet.
        assert!((p1[x] - Vec3::new(x as f32, 0.0, 0.0)).length() < 1e-5);
    }
    // Middle row: half rest (x, 1, 0), half rotated about (0, 1, 0) ((0, 1 + x, 0)).
    let mid = p1[3];
    assert!((mid - Vec3::new(0.5, 1.5, 0.0)).length() < 1e-4, "{mid}");
    assert!(n1.iter().all(|n| n.is_finite() && (n.length() - 1.0).abs() < 1e-4));
    // t = 0.5: slerp half way (45 degrees) and weight 0.5.
    let (ph, _) = anim.pose(&m, 0.5);
    let want = Vec3::new(0.0, 1.0, 0.0) + Quat::from_rotation_z(std::f32::consts::FRAC_PI_4) * Vec3::new(1.0, 1.0, 0.5);
    assert!((ph[5] - want).length() < 1e-4, "{} vs {want}", ph[5]);
    // STEP: joint 0 translation jumps to +5 x only at t = 2 (everything moves with it).
    let (pa, _) = anim.pose(&m, 1.99);
    assert!((pa[0] - Vec3::ZERO).length() < 1e-5);
    let (pb, _) = anim.pose(&m, 2.0);
    assert!((pb[0] - Vec3::new(5.0, 0.0, 0.0)).length() < 1e-5, "{}", pb[0]);
    assert!((pb[4] - (p1[4] + Vec3::new(5.0, 0.0, 0.0))).length() < 1e-4);
    // A different mesh gets its own positions back.
    let sq = mesh::builtin("square").unwrap();
    assert_eq!(anim.pose(&sq, 1.0).0, sq.positions);
}

#[test]
fn gltf_joint_index_out_of_range_is_an_error() {
    let (mut doc, bin) = skinned_document();
    doc["skins"][0]["joints"] = json!([0]);
    doc["skins"][0]["inverseBindMatrices"] = Value::Null;
    if let Some(o) = doc["skins"][0].as_object_mut() {
        o.remove("inverseBindMatrices");
    }
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "bad.glb", &glb(&doc.to_string(), &bin));
    let e = mesh::load(&p).unwrap_err().to_string();
    assert!(e.contains("joint index") && e.contains("bad.glb"), "{e}");
}

/// gltf 1.4's `Image::source` unwraps what an image lacks (found by fuzzing: an image with
/// neither `uri` nor `bufferView` panicked): such images are mesh errors that say what is
/// missing.
#[test]
fn images_without_a_source_are_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    for (k, (image, want)) in [
        (json!({}), "neither a uri nor a bufferView"),
        (json!({"uri": 7}), "neither a uri nor a bufferView"),
        (json!({"bufferView": 0}), "needs a mimeType"),
        (json!({"bufferView": 99, "mimeType": "image/png"}), "is not one of the"),
    ]
    .into_iter()
    .enumerate()
    {
        let mut b = Builder::default();
        let doc = quad_document(&mut b, image);
        let uri = format!("data:application/octet-stream;base64,{}", b64(&b.bin));
        let doc = finish(doc, &b, json!({"byteLength": b.bin.len(), "uri": uri}));
        let p = write(dir.path(), &format!("img{k}.gltf"), doc.to_string().as_bytes());
        match mesh::load(&p) {
            Err(e @ Error::Mesh { .. }) => assert!(e.to_string().contains(want), "case {k}: {e}"),
            other => panic!("case {k}: expected a mesh error, got {:?}", other.map(|m| m.triangles.len())),
        }
    }
}
