//! glTF vertex animation: the octex sticks to the surface of a model posed by morph targets.

use glam::{Vec2, Vec3};
use octex::{ChannelDesc, Octex, Surface};
use octex_render::{render, Camera, Frame, OctexTexturing, RenderMesh, RenderOptions};

/// Standard base64 (the test writes its glTF buffer as a data URI).
fn b64(data: &[u8]) -> String {
    const A: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in data.chunks(3) {
        let n = (c[0] as u32) << 16 | (*c.get(1).unwrap_or(&0) as u32) << 8 | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            s.push(if k <= c.len() { A[(n >> (18 - 6 * k) & 63) as usize] as char } else { '=' });
        }
    }
    s
}

/// A unit quad in the xy plane with one morph target moving it by +1 in x, and an animation
/// taking the morph weight from 0 to 1 over one second.
fn morphing_quad() -> String {
    let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let mut bin = Vec::new();
    let mut views = Vec::new();
    let mut push = |bytes: Vec<u8>, bin: &mut Vec<u8>| {
        while bin.len() % 4 != 0 {
            bin.push(0);
        }
        views.push(format!(r#"{{"buffer":0,"byteOffset":{},"byteLength":{}}}"#, bin.len(), bytes.len()));
        bin.extend_from_slice(&bytes);
    };
    push(f32s(&[0., 0., 0., 1., 0., 0., 1., 1., 0., 0., 1., 0.]), &mut bin); // 0 positions
    push([0u16, 1, 2, 0, 2, 3].iter().flat_map(|x| x.to_le_bytes()).collect(), &mut bin); // 1 indices
    push(f32s(&[1., 0., 0., 1., 0., 0., 1., 0., 0., 1., 0., 0.]), &mut bin); // 2 target deltas
    push(f32s(&[0.0, 1.0]), &mut bin); // 3 key times
    push(f32s(&[0.0, 1.0]), &mut bin); // 4 weights
    format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],
        "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1,"targets":[{{"POSITION":2}}]}}],"weights":[0.0]}}],
        "animations":[{{"samplers":[{{"input":3,"output":4}}],"channels":[{{"sampler":0,"target":{{"node":0,"path":"weights"}}}}]}}],
        "accessors":[
          {{"bufferView":0,"componentType":5126,"count":4,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},
          {{"bufferView":1,"componentType":5123,"count":6,"type":"SCALAR"}},
          {{"bufferView":2,"componentType":5126,"count":4,"type":"VEC3","min":[1,0,0],"max":[1,0,0]}},
          {{"bufferView":3,"componentType":5126,"count":2,"type":"SCALAR","min":[0],"max":[1]}},
          {{"bufferView":4,"componentType":5126,"count":2,"type":"SCALAR"}}],
        "bufferViews":[{}],
        "buffers":[{{"byteLength":{},"uri":"data:application/octet-stream;base64,{}"}}]}}"#,
        views.join(","),
        bin.len(),
        b64(&bin)
    )
}

fn red_centroid(f: &Frame) -> Option<Vec2> {
    let (mut sum, mut n) = (Vec2::ZERO, 0.0);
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
fn octex_sticks_to_a_morphing_gltf_model() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("quad.gltf");
    std::fs::write(&path, morphing_quad()).unwrap();
    let mesh = octex::mesh::load(&path).unwrap();
    assert!(mesh.animation.is_some());
    // A white octex with a red dot (a cell of depth 3, about 6 pixels wide) at (0.25, 0.5)
    // on the reference quad.
    let surface = Surface::new(&mesh);
    let mut tex = Octex::new(&surface, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    let dot = Vec3::new(0.25, 0.5, 0.0);
    tex.set_value_at(dot, 3, None, 0, [1.0, 0.0, 0.0, 1.0], &surface).unwrap();
    tex.update_filtered();
    // The red surface: the part of the quad inside the dot's cell.
    let (_, cell, _) = tex.probe_leaf(dot);
    let lo = cell.min.max(Vec3::ZERO);
    let hi = cell.max.min(Vec3::new(1.0, 1.0, 0.0));
    let red_centre = Vec3::new((lo.x + hi.x) * 0.5, (lo.y + hi.y) * 0.5, 0.0);
    let packed = tex.pack();
    let texturing = OctexTexturing::new(&packed);
    let base = RenderMesh::from_mesh(&mesh).unwrap();
    let camera = Camera {
        eye: Vec3::new(1.0, 0.5, 4.0),
        target: Vec3::new(1.0, 0.5, 0.0),
        up: Vec3::Y,
        fov_y: 40.0,
        width: 160,
        height: 120,
        near: 0.01,
    };
    let opts = RenderOptions { jitter: false, ..Default::default() };
    let mut centroids = Vec::new();
    for time in [0.0, 0.5, 1.0] {
        let posed = base.posed(&mesh, time);
        let (frame, _) = render(&posed, &camera, &texturing, &opts).unwrap();
        let c = red_centroid(&frame).expect("the dot is visible");
        // Where the dot's surface point goes: the morph moves it by +time in x.
        let want = camera.project(red_centre + Vec3::new(time, 0.0, 0.0)).expect("in view");
        assert!((c - Vec2::new(want.x, want.y)).length() < 1.5, "t {time}: dot at {c}, its point projects to {want}");
        centroids.push(c);
    }
    assert!(centroids[2].x - centroids[0].x > 20.0, "the dot moved with the surface: {centroids:?}");
}
