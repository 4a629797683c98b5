//! Mesh loaders: every model in shared/models loads; malformed, truncated and hostile files
//! give `Error::Mesh` naming the file, never a panic.

use std::path::{Path, PathBuf};

use octex::{mesh, Error, Mesh};

fn model(rel: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/models")).join(rel)
}

/// Checks the invariants every loader promises.
fn check(m: &Mesh) {
    assert!(!m.triangles.is_empty());
    assert_eq!(m.normals.len(), m.positions.len());
    let n = m.positions.len() as u32;
    assert!(m.triangles.iter().all(|t| t.iter().all(|&i| i < n)));
    assert!(m.normals.iter().all(|v| (v.length() - 1.0).abs() < 1e-3), "unit normals");
    assert!(!m.materials.is_empty());
    assert!(m.triangle_materials.is_empty() || m.triangle_materials.len() == m.triangles.len());
    if let Some(uv) = &m.uvs {
        assert_eq!(uv.len(), m.positions.len());
    }
}

fn expect_mesh_error(path: &Path) -> String {
    match mesh::load(path) {
        Err(e @ Error::Mesh { .. }) => {
            let msg = e.to_string();
            let name = path.file_name().unwrap().to_string_lossy();
            assert!(msg.contains(&*name), "message {msg:?} does not name {name}");
            msg
        }
        other => panic!("{}: expected Error::Mesh, got {:?}", path.display(), other.map(|m| m.triangles.len())),
    }
}

#[test]
fn bunny_off_loads_with_all_triangles() {
    let m = mesh::load(&model("bunny.off")).unwrap();
    assert_eq!(m.positions.len(), 37706);
    assert_eq!(m.triangles.len(), 75408);
    assert_eq!(m.name, "bunny");
    check(&m);
}

#[test]
fn every_off_model_loads() {
    for f in ["camel.off", "bull.off", "fandisk.off", "cheese.off"] {
        let m = mesh::load(&model(f)).unwrap();
        check(&m);
    }
    let m = mesh::load(&model("bull.off")).unwrap();
    assert_eq!((m.positions.len(), m.triangles.len()), (6200, 12396));
}

#[test]
fn stl_sphere_with_hole_is_welded() {
    let m = mesh::load(&model("sphereWithHole.stl")).unwrap();
    check(&m);
    // Welded: far fewer vertices than 3 per triangle.
    assert!(m.positions.len() * 2 < m.triangles.len() * 3, "{} {}", m.positions.len(), m.triangles.len());
}

#[test]
fn ply_cube_has_uvs_and_normals() {
    let m = mesh::load(&model("cube_uv.ply")).unwrap();
    check(&m);
    assert_eq!(m.positions.len(), 24);
    assert_eq!(m.triangles.len(), 12);
    assert_eq!(m.polygons.len(), 6);
    let uv = m.uvs.as_ref().expect("cube_uv.ply has UVs");
    assert!(uv.iter().any(|u| u.x > 0.5) && uv.iter().any(|u| u.y > 0.5));
    // Face normals from the file: the first face is -z.
    assert!((m.normals[0] - glam::Vec3::NEG_Z).length() < 1e-5);
}

#[test]
fn spider_obj_has_five_textured_materials() {
    let m = mesh::load(&model("spider/spider.obj")).unwrap();
    check(&m);
    assert_eq!(m.materials.len(), 5, "{:?}", m.materials.iter().map(|m| &m.name).collect::<Vec<_>>());
    for mat in &m.materials {
        let tex = mat.texture.as_ref().unwrap_or_else(|| panic!("{}: no texture; {:?}", mat.name, m.warnings));
        assert!(tex.width > 1 && tex.height > 1);
        assert!(mat.texture_path.as_ref().unwrap().exists());
    }
    assert!(m.uvs.is_some());
    assert_eq!(m.triangle_materials.len(), m.triangles.len());
    // Four of the five are used (the file never says `usemtl Brusttex`).
    let used = (0..5u32).filter(|k| m.triangle_materials.contains(k)).count();
    assert_eq!(used, 4);
    assert!(m.warnings.is_empty(), "{:?}", m.warnings);
}

#[test]
fn invalid_obj_files_name_file_and_line() {
    let msg = expect_mesh_error(&model("invalid/malformed.obj"));
    assert!(msg.contains(":23:") && msg.contains("out of range"), "{msg}");
    let msg = expect_mesh_error(&model("invalid/malformed2.obj"));
    assert!(msg.contains(":23:") && msg.contains("no vertices"), "{msg}");
    // Every file in invalid/ (including any added later) is a clear mesh error.
    let mut n = 0;
    for e in std::fs::read_dir(model("invalid")).unwrap() {
        expect_mesh_error(&e.unwrap().path());
        n += 1;
    }
    assert!(n >= 2);
}

/// Writes `content` to a temp file named `name` and returns (dir guard, path).
fn temp(name: &str, content: &[u8]) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join(name);
    std::fs::write(&p, content).unwrap();
    (dir, p)
}

const CUBE_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n";

#[test]
fn obj_index_errors_are_clear() {
    let (_d, p) = temp("zero.obj", format!("{CUBE_OBJ}f 0 1 2\n").as_bytes());
    assert!(expect_mesh_error(&p).contains("index 0"));
    let (_d, p) = temp("neg.obj", format!("{CUBE_OBJ}f -5 1 2\n").as_bytes());
    assert!(expect_mesh_error(&p).contains("out of range"));
    let (_d, p) = temp("two.obj", format!("{CUBE_OBJ}f 1 2\n").as_bytes());
    assert!(expect_mesh_error(&p).contains("at least 3"));
    let (_d, p) = temp("uv.obj", format!("{CUBE_OBJ}vt 0 0\nf 1/2 2/1 3/1\n").as_bytes());
    assert!(expect_mesh_error(&p).contains("texture coordinate index 2"));
    let (_d, p) = temp("nofaces.obj", CUBE_OBJ.as_bytes());
    expect_mesh_error(&p);
    let (_d, p) = temp("badv.obj", b"v 1 2\nf 1 1 1\n");
    assert!(expect_mesh_error(&p).contains(":1:"));
}

#[test]
fn obj_missing_material_is_an_error_when_a_library_is_loaded() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("m.mtl"), "newmtl red\nKd 1 0 0\n").unwrap();
    let p = dir.path().join("a.obj");
    std::fs::write(&p, format!("mtllib m.mtl\n{CUBE_OBJ}usemtl blue\nf 1 2 3\n")).unwrap();
    let msg = expect_mesh_error(&p);
    assert!(msg.contains("\"blue\"") && msg.contains("m.mtl"), "{msg}");
    std::fs::write(&p, format!("mtllib m.mtl\n{CUBE_OBJ}usemtl red\nf 1 2 3\n")).unwrap();
    let m = mesh::load(&p).unwrap();
    assert_eq!(m.materials[0].base_color, [1.0, 0.0, 0.0, 1.0]);
}

#[test]
fn obj_quads_split_vertices_with_several_uvs_and_windows_texture_paths() {
    let dir = tempfile::tempdir().unwrap();
    let img = image::RgbaImage::from_pixel(2, 2, image::Rgba([10, 20, 30, 255]));
    std::fs::create_dir(dir.path().join("tex")).unwrap();
    img.save(dir.path().join("tex/t.png")).unwrap();
    std::fs::write(dir.path().join("m.mtl"), "newmtl a\nmap_Kd -s 1 1 1 .\\tex\\t.png\n").unwrap();
    let p = dir.path().join("q.OBJ");
    // Two quads sharing an edge; the shared positions 2 and 3 have different UVs in each.
    let src = "mtllib m.mtl\nusemtl a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\n\
               vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3 4/4\nf 2/1 5/2 6/3 3/4\n";
    std::fs::write(&p, src).unwrap();
    let m = mesh::load(&p).unwrap();
    check(&m);
    assert_eq!(m.triangles.len(), 4);
    assert_eq!(m.polygons.len(), 2);
    assert_eq!(m.positions.len(), 8, "positions 2 and 3 split by their UVs");
    assert!(m.normals.iter().all(|n| (*n - glam::Vec3::Z).length() < 1e-5));
    let t = m.materials[0].texture.as_ref().expect("texture through a Windows path");
    assert_eq!(t.texel(0, 0, 0), [10, 20, 30, 255]);
}

#[test]
fn obj_concave_polygon_is_triangulated() {
    let (_d, p) = temp("l.obj", b"v 0 0 0\nv 2 0 0\nv 2 1 0\nv 1 1 0\nv 1 2 0\nv 0 2 0\nf 1 2 3 4 5 6\n");
    let m = mesh::load(&p).unwrap();
    assert_eq!(m.triangles.len(), 4);
    assert!((m.area() - 3.0).abs() < 1e-5);
}

#[test]
fn ply_binary_both_endians_match_ascii() {
    let pos = [[0f32, 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]];
    let uv = [[0f32, 0.], [1., 0.], [1., 1.], [0., 1.]];
    let header = |fmt: &str| {
        format!(
            "ply\nformat {fmt} 1.0\ncomment test\nelement vertex 4\nproperty float x\nproperty float y\n\
             property float z\nproperty float texture_u\nproperty float texture_v\nelement face 1\n\
             property list uchar int vertex_indices\nend_header\n"
        )
    };
    let mut ascii = header("ascii").into_bytes();
    for (p, t) in pos.iter().zip(&uv) {
        ascii.extend(format!("{} {} {} {} {}\n", p[0], p[1], p[2], t[0], t[1]).bytes());
    }
    ascii.extend(b"4 0 1 2 3\n");
    let bin = |big: bool| {
        let mut b = header(if big { "binary_big_endian" } else { "binary_little_endian" }).into_bytes();
        for (p, t) in pos.iter().zip(&uv) {
            for x in p.iter().chain(t) {
                b.extend(if big { x.to_be_bytes() } else { x.to_le_bytes() });
            }
        }
        b.push(4);
        for i in 0..4i32 {
            b.extend(if big { i.to_be_bytes() } else { i.to_le_bytes() });
        }
        b
    };
    let (_d1, pa) = temp("a.ply", &ascii);
    let (_d2, pl) = temp("l.ply", &bin(false));
    let (_d3, pb) = temp("b.ply", &bin(true));
    let a = mesh::load(&pa).unwrap();
    check(&a);
    assert_eq!(a.triangles.len(), 2);
    for p in [&pl, &pb] {
        let m = mesh::load(p).unwrap();
        assert_eq!(m.positions, a.positions);
        assert_eq!(m.triangles, a.triangles);
        assert_eq!(m.uvs, a.uvs);
    }
    // Truncated binary body.
    let full = bin(false);
    let (_d4, pt) = temp("trunc.ply", &full[..full.len() - 3]);
    expect_mesh_error(&pt);
    // A header claiming 10^12 vertices is refused before allocating.
    let huge = String::from_utf8(bin(false)).unwrap_or_default();
    let _ = huge;
    let mut lie = header("binary_little_endian").replace("vertex 4", "vertex 1000000000000").into_bytes();
    lie.extend([0u8; 64]);
    let (_d5, ph) = temp("huge.ply", &lie);
    assert!(expect_mesh_error(&ph).contains("truncated"));
    // Bad index.
    let bad = String::from_utf8(ascii.clone()).unwrap().replace("4 0 1 2 3", "4 0 1 2 9");
    let (_d6, pi) = temp("idx.ply", bad.as_bytes());
    assert!(expect_mesh_error(&pi).contains("out of range"));
}

#[test]
fn stl_ascii_and_binary_agree_and_truncation_is_an_error() {
    let tri = [[0f32, 0., 0.], [1., 0., 0.], [0., 1., 0.], [1., 1., 0.]];
    let facets = [[0usize, 1, 2], [1, 3, 2]];
    let mut ascii = String::from("solid t\n");
    for f in facets {
        ascii.push_str("facet normal 0 0 1\nouter loop\n");
        for i in f {
            ascii.push_str(&format!("vertex {} {} {}\n", tri[i][0], tri[i][1], tri[i][2]));
        }
        ascii.push_str("endloop\nendfacet\n");
    }
    ascii.push_str("endsolid t\n");
    // Binary with a header that starts with "solid" (as some exporters write).
    let mut bin = b"solid but binary".to_vec();
    bin.resize(80, b' ');
    bin.extend(2u32.to_le_bytes());
    for f in facets {
        bin.extend([0f32, 0., 1.].iter().flat_map(|x| x.to_le_bytes()));
        for i in f {
            bin.extend(tri[i].iter().flat_map(|x| x.to_le_bytes()));
        }
        bin.extend([0u8, 0]);
    }
    let (_d1, pa) = temp("a.stl", ascii.as_bytes());
    let (_d2, pb) = temp("b.STL", &bin);
    let a = mesh::load(&pa).unwrap();
    let b = mesh::load(&pb).unwrap();
    check(&a);
    assert_eq!(a.positions.len(), 4);
    assert_eq!(a.positions, b.positions);
    assert_eq!(a.triangles, b.triangles);
    let (_d3, pt) = temp("trunc.stl", &bin[..bin.len() - 10]);
    assert!(expect_mesh_error(&pt).contains("truncated"));
    let (_d4, pt) = temp("short.stl", &bin[..40]);
    expect_mesh_error(&pt);
    let (_d5, pt) = temp("open.stl", &ascii.as_bytes()[..ascii.len() * 3 / 4]);
    expect_mesh_error(&pt);
}

#[test]
fn off_variants_comments_and_hostile_counts() {
    let (_d, p) = temp(
        "c.off",
        b"# a comment\nCOFF\n# more\n3 1 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n0 1 0 0 0 255 255\n3 0 1 2\n",
    );
    let m = mesh::load(&p).unwrap();
    check(&m);
    let (_d, p) = temp("n.off", b"NOFF 3 1 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 0 1 2 1 0 0\n");
    let m = mesh::load(&p).unwrap();
    assert_eq!(m.normals[0], glam::Vec3::Z);
    let (_d, p) = temp("huge.off", b"OFF\n1000000000000 1000000000000 0\n0 0 0\n");
    assert!(expect_mesh_error(&p).contains("exceed"));
    let (_d, p) = temp("short.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n");
    expect_mesh_error(&p);
    let (_d, p) = temp("idx.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n");
    assert!(expect_mesh_error(&p).contains("out of range"));
    let (_d, p) = temp("notoff.off", b"PLY\n");
    expect_mesh_error(&p);
}

#[test]
fn empty_and_garbage_files_are_errors() {
    for name in ["e.obj", "e.ply", "e.stl", "e.off", "e.gltf", "e.glb"] {
        let (_d, p) = temp(name, b"");
        assert!(mesh::load(&p).is_err(), "{name}");
        let (_d, p) = temp(name, &[0xff, 0x00, 0x13, 0x37, 0x42, 0x99, 0x01, 0x02].repeat(37));
        assert!(mesh::load(&p).is_err(), "{name}");
    }
    for name in ["e.ply", "e.stl", "e.off"] {
        let (_d, p) = temp(name, b"");
        expect_mesh_error(&p);
    }
}

#[test]
fn unknown_extension_and_missing_file() {
    let e = mesh::load(Path::new("model.xyz")).unwrap_err();
    assert!(e.to_string().contains("model.xyz") && e.to_string().contains("obj"), "{e}");
    let e = mesh::load(Path::new("/nonexistent/model.obj")).unwrap_err();
    assert!(matches!(e, Error::Io { .. }));
}

#[test]
fn ply_per_face_texcoords_split_vertices() {
    // Two triangles sharing the edge 0-2; vertex 2 has a different UV in each.
    let src = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
               property float z\nelement face 2\nproperty list uchar int vertex_indices\n\
               property list uchar float texcoord\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n\
               3 0 1 2 6 0 0 1 0 1 1\n3 0 2 3 6 0 0 0.5 0.5 0 1\n";
    let (_d, p) = temp("wedge.ply", src.as_bytes());
    let m = mesh::load(&p).unwrap();
    check(&m);
    assert_eq!(m.positions.len(), 5, "vertex 2 split by its two UVs");
    let uv = m.uvs.as_ref().unwrap();
    for t in 0..2 {
        for (c, &v) in m.triangles[t].iter().enumerate() {
            let want = [[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], [[0.0, 0.0], [0.5, 0.5], [0.0, 1.0]]][t][c];
            assert_eq!(uv[v as usize], glam::Vec2::from(want), "triangle {t} corner {c}");
        }
    }
}

#[test]
fn polygons_keep_every_face_when_any_is_not_a_triangle() {
    let (_d, p) = temp("mixed.obj", format!("{CUBE_OBJ}v 2 0 0\nf 1 2 3 4\nf 2 5 3\n").as_bytes());
    let m = mesh::load(&p).unwrap();
    assert_eq!(m.polygons, vec![vec![0, 1, 2, 3], vec![1, 4, 2]]);
    let (_d, p) = temp("tris.off", b"OFF\n4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n");
    assert!(mesh::load(&p).unwrap().polygons.is_empty());
    let c = mesh::builtin("cylinder").unwrap();
    assert_eq!(c.polygons.iter().map(|p| p.len() - 2).sum::<usize>(), c.triangles.len());
}

#[cfg(unix)]
#[test]
fn special_files_are_refused_by_every_loader_and_mtl_textures_too() {
    // Regression (issue 10, item 4): a model, mtllib or map_Kd at /dev/zero was read until
    // memory ran out.
    let dir = tempfile::tempdir().unwrap();
    for ext in ["obj", "ply", "stl", "off", "gltf", "glb"] {
        let p = dir.path().join(format!("zero.{ext}"));
        std::os::unix::fs::symlink("/dev/zero", &p).unwrap();
        let e = octex::mesh::load(&p).unwrap_err().to_string();
        assert!(e.contains("not a regular file (a character device)"), "{ext}: {e}");
    }
    std::os::unix::fs::symlink("/dev/zero", dir.path().join("lib.mtl")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", dir.path().join("tex.png")).unwrap();
    std::fs::write(dir.path().join("tex.mtl"), "newmtl a\nmap_Kd tex.png\n").unwrap();
    let obj = dir.path().join("m.obj");
    std::fs::write(
        &obj,
        "mtllib lib.mtl\nmtllib tex.mtl\nusemtl a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1\n",
    )
    .unwrap();
    let m = octex::mesh::load(&obj).unwrap();
    let w = m.warnings.join("\n");
    assert!(w.contains("lib.mtl: not a regular file"), "{w}");
    assert!(w.contains("tex.png: not a regular file"), "{w}");
}

#[test]
fn ply_bare_header_line_is_read_as_a_comment_with_a_warning() {
    // Regression (issue 10, item 9): "Created by ..." without `comment` was refused.
    let body = "element vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\n\
                property list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    let (_d1, bare) = temp("bare.ply", format!("ply\nformat ascii 1.0\nCreated by OldTool 1.2\n{body}").as_bytes());
    let (_d2, comm) =
        temp("comm.ply", format!("ply\nformat ascii 1.0\ncomment Created by OldTool 1.2\n{body}").as_bytes());
    let a = mesh::load(&bare).unwrap();
    let b = mesh::load(&comm).unwrap();
    assert_eq!((&a.positions, &a.triangles), (&b.positions, &b.triangles), "the same mesh as with `comment`");
    assert_eq!(a.warnings.len(), 1, "{:?}", a.warnings);
    assert!(a.warnings[0].contains(":3: header line \"Created by OldTool 1.2\""), "{}", a.warnings[0]);
    assert!(b.warnings.is_empty(), "{:?}", b.warnings);
}

#[test]
fn ply_element_without_properties_is_skipped_however_many_it_claims() {
    // Found by fuzzing (scripts/fuzz.sh, target ply): a binary PLY claiming 10^18 items of an
    // element with no properties looped over them for ever (a 541-byte file, past the 1 s
    // budget). Such an element holds nothing; the mesh after it reads as without it.
    let mut with = b"ply\nformat binary_little_endian 1.0\nelement junk 1000000000000000000\n".to_vec();
    let mut without = b"ply\nformat binary_little_endian 1.0\n".to_vec();
    let rest = b"element vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\n\
                 property list uchar int vertex_indices\nend_header\n";
    let mut body = Vec::new();
    for v in [[0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
        for c in v {
            body.extend_from_slice(&c.to_le_bytes());
        }
    }
    body.push(3);
    for i in [0i32, 1, 2] {
        body.extend_from_slice(&i.to_le_bytes());
    }
    for f in [&mut with, &mut without] {
        f.extend_from_slice(rest);
        f.extend_from_slice(&body);
    }
    let (_d1, a) = temp("junk.ply", &with);
    let (_d2, b) = temp("plain.ply", &without);
    let (a, b) = (mesh::load(&a).unwrap(), mesh::load(&b).unwrap());
    assert_eq!((&a.positions, &a.triangles), (&b.positions, &b.triangles));
    assert_eq!(a.triangles.len(), 1);
}
