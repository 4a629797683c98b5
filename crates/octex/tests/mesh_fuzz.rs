//! Mutated and truncated mesh files never panic: every loader returns `Ok` or an error.
//! Deterministic (a fixed-seed generator), a hundred or two variants per format, fast.

use std::path::Path;

use octex::mesh;

/// xorshift64*: deterministic, no dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Bytes that make parsers misbehave when they appear in the wrong place.
const NASTY: &[&[u8]] = &[
    b"-1",
    b"0",
    b"4294967295",
    b"1e39",
    b"nan",
    b"inf",
    b"\xff\xff\xff\xff",
    b"\x00",
    b"\n",
    b"/",
    b"999999999999",
    b"%FF",
    b"f",
    b"vertex",
    b"element face 1000000000\n",
    b"\"",
    b"{",
    b"]",
];

fn mutate(rng: &mut Rng, src: &[u8]) -> Vec<u8> {
    let mut v = src.to_vec();
    for _ in 0..1 + rng.below(4) {
        match rng.below(4) {
            0 if !v.is_empty() => {
                let i = rng.below(v.len());
                v[i] = rng.next() as u8;
            }
            1 => {
                let cut = rng.below(v.len() + 1);
                v.truncate(cut);
            }
            2 => {
                let i = rng.below(v.len() + 1);
                let s = NASTY[rng.below(NASTY.len())];
                v.splice(i..i, s.iter().copied());
            }
            _ if v.len() > 8 => {
                let a = rng.below(v.len());
                let b = (a + rng.below(16)).min(v.len());
                v.drain(a..b);
            }
            _ => {}
        }
    }
    v
}

fn fuzz(name: &str, src: &[u8], rounds: usize, seed: u64) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join(name);
    let mut rng = Rng(seed);
    for _ in 0..rounds {
        let bytes = mutate(&mut rng, src);
        std::fs::write(&p, &bytes).unwrap();
        let _ = mesh::load(&p); // must return, not panic
    }
}

fn model(rel: &str) -> Vec<u8> {
    let p = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/models")).join(rel);
    std::fs::read(p).unwrap()
}

#[test]
fn mutated_obj_never_panics() {
    let src = b"mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 1\nvn 0 0 1\n\
                usemtl a\nf 1/1/1 2/2/1 3/1/1 4/2/1\nf -1 -2 -3\n";
    fuzz("m.obj", src, 200, 1);
    fuzz("m.obj", &model("invalid/malformed.obj"), 100, 2);
}

#[test]
fn mutated_ply_never_panics() {
    fuzz("m.ply", &model("cube_uv.ply"), 200, 3);
    let mut bin = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n\
                    property float y\nproperty float z\nelement face 1\nproperty list uchar uint vertex_indices\nend_header\n"
        .to_vec();
    for x in [0f32, 0., 0., 1., 0., 0., 0., 1., 0.] {
        bin.extend(x.to_le_bytes());
    }
    bin.push(3);
    for i in 0..3u32 {
        bin.extend(i.to_le_bytes());
    }
    fuzz("b.ply", &bin, 200, 4);
}

#[test]
fn mutated_stl_and_off_never_panic() {
    let stl = model("sphereWithHole.stl");
    fuzz("m.stl", &stl[..4000.min(stl.len())], 150, 5);
    let mut bin = vec![0u8; 80];
    bin.extend(1u32.to_le_bytes());
    for x in [0f32, 0., 1., 0., 0., 0., 1., 0., 0., 0., 1., 0.] {
        bin.extend(x.to_le_bytes());
    }
    bin.extend([0, 0]);
    fuzz("b.stl", &bin, 150, 6);
    fuzz("m.off", b"OFF\n# c\n4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n", 200, 7);
}

#[test]
fn mutated_gltf_json_never_panics() {
    // A small valid glTF: one triangle in an embedded buffer.
    let mut bin = Vec::new();
    for x in [0f32, 0., 0., 1., 0., 0., 0., 1., 0.] {
        bin.extend(x.to_le_bytes());
    }
    const A: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut b64 = String::new();
    for c in bin.chunks(3) {
        let n = (c[0] as u32) << 16 | (*c.get(1).unwrap_or(&0) as u32) << 8 | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            b64.push(if k <= c.len() { A[(n >> (18 - 6 * k) & 63) as usize] as char } else { '=' });
        }
    }
    let doc = format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0,"children":[]}}],
        "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}}}}]}}],
        "accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}}],
        "bufferViews":[{{"buffer":0,"byteLength":36}}],
        "buffers":[{{"byteLength":36,"uri":"data:application/octet-stream;base64,{b64}"}}]}}"#
    );
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("ok.gltf");
    std::fs::write(&p, &doc).unwrap();
    assert_eq!(mesh::load(&p).unwrap().triangles.len(), 1);
    fuzz("m.gltf", doc.as_bytes(), 200, 8);
}
