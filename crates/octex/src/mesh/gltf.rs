//! glTF 2.0 (`.gltf` with external or embedded base64 buffers, and `.glb`).
//!
//! The `gltf` crate parses and validates the JSON; buffers, accessors and images are read
//! here with every offset, stride and count checked against the data, so that a hostile file
//! gives an error rather than a panic or a huge allocation. All meshes of the default scene
//! are merged into one [`Mesh`] with their node transforms applied; morph targets, skins and
//! animations are kept in [`Mesh::animation`].

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{Mat4, Quat, Vec2, Vec3};
use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::{Mode, Semantic};

use super::anim::{AnimNode, Animation, Channel, Clip, Instance, Interpolation, MorphTarget, Property, Skin};
use super::{finish, read_file, Material, Mesh};
use crate::error::{Error, Result};
use crate::texture::Texture2D;

/// Loads a glTF or GLB file.
pub(crate) fn load_gltf(path: &Path) -> Result<Mesh> {
    let bytes = read_file(path)?;
    parse_gltf(&bytes, path)
}

/// What `gltf` 1.4 panics on instead of reporting (found by fuzzing), checked first: its
/// validation indexes `accessors` with a primitive's POSITION index without a bounds check,
/// and `Image::source` unwraps an image's `uri` when it has no `bufferView`, its `mimeType`
/// when it has one, and the view itself. Anything else malformed is left to `gltf` to report.
fn check_accessor_indices(bytes: &[u8]) -> std::result::Result<(), String> {
    let glb;
    let json: &[u8] = if bytes.starts_with(b"glTF") {
        match gltf::binary::Glb::from_slice(bytes) {
            Ok(g) => {
                glb = g;
                &glb.json
            }
            Err(_) => return Ok(()),
        }
    } else {
        bytes
    };
    let v: serde_json::Value =
        serde_json::from_slice(json).map_err(|e| format!("not a valid glTF file: bad JSON: {e}"))?;
    let count = |key: &str| v.get(key).and_then(|a| a.as_array()).map_or(0, |a| a.len()) as u64;
    let views = count("bufferViews");
    let images = v.get("images").and_then(|i| i.as_array()).map_or(&[][..], |i| i.as_slice());
    for (k, img) in images.iter().enumerate() {
        match img.get("bufferView") {
            Some(view) => {
                if view.as_u64().is_none_or(|i| i >= views) {
                    return Err(format!("image {k}: bufferView {view} is not one of the {views} buffer views"));
                }
                if !img.get("mimeType").is_some_and(|m| m.is_string()) {
                    return Err(format!("image {k}: an image in a buffer view needs a mimeType"));
                }
            }
            None if !img.get("uri").is_some_and(|u| u.is_string()) => {
                return Err(format!("image {k}: has neither a uri nor a bufferView"));
            }
            None => {}
        }
    }
    let n = count("accessors");
    let meshes = v.get("meshes").and_then(|m| m.as_array()).map_or(&[][..], |m| m.as_slice());
    for (mi, m) in meshes.iter().enumerate() {
        let prims = m.get("primitives").and_then(|p| p.as_array()).map_or(&[][..], |p| p.as_slice());
        for (pi, p) in prims.iter().enumerate() {
            let mut refs: Vec<(String, &serde_json::Value)> = Vec::new();
            if let Some(a) = p.get("attributes").and_then(|a| a.as_object()) {
                refs.extend(a.iter().map(|(k, i)| (k.clone(), i)));
            }
            if let Some(i) = p.get("indices") {
                refs.push(("indices".into(), i));
            }
            for t in p.get("targets").and_then(|t| t.as_array()).map_or(&[][..], |t| t.as_slice()) {
                if let Some(a) = t.as_object() {
                    refs.extend(a.iter().map(|(k, i)| (format!("target {k}"), i)));
                }
            }
            for (k, i) in refs {
                if let Some(i) = i.as_u64() {
                    if i >= n {
                        return Err(format!("mesh {mi} primitive {pi}: {k} refers to accessor {i}, but there are {n}"));
                    }
                }
            }
        }
    }
    Ok(())
}

/// Parses the bytes of a GLTF file; `path` names it in messages and locates its relative files.
pub(crate) fn parse_gltf(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let err = |reason: String| Error::mesh(path, 0, reason);
    if bytes.is_empty() {
        return Err(err("empty file".into()));
    }
    check_accessor_indices(bytes).map_err(err)?;
    let gltf::Gltf { document: doc, blob } =
        gltf::Gltf::from_slice(bytes).map_err(|e| err(format!("not a valid glTF file: {e}")))?;
    let dir = path.parent().unwrap_or(Path::new("")).to_path_buf();
    let buffers = load_buffers(&doc, blob, &dir).map_err(err)?;
    // Counts of view-less accessors (zero-filled) are bounded by the data the file holds.
    let data_bytes = bytes.len() + buffers.iter().map(Vec::len).sum::<usize>();
    let rd = Reader { buffers: &buffers, limit: data_bytes };

    // Nodes and their hierarchy.
    let mut nodes: Vec<AnimNode> = doc
        .nodes()
        .map(|n| {
            let (t, r, s) = n.transform().decomposed();
            AnimNode {
                name: n.name().unwrap_or("").to_string(),
                parent: None,
                translation: Vec3::from(t),
                rotation: Quat::from_array(r).normalize(),
                scale: Vec3::from(s),
                weights: Vec::new(),
            }
        })
        .collect();
    for n in doc.nodes() {
        for c in n.children() {
            if nodes[c.index()].parent.is_some() || c.index() == n.index() {
                return Err(err(format!("node {} has more than one parent", c.index())));
            }
            nodes[c.index()].parent = Some(n.index() as u32);
        }
    }
    let gnodes: Vec<gltf::Node> = doc.nodes().collect();
    let order = topological_order(&nodes).ok_or_else(|| err("the node hierarchy has a cycle".into()))?;

    // The nodes to draw: the default scene's (or the first scene's, or every root).
    let scene = doc.default_scene().or_else(|| doc.scenes().next());
    let roots: Vec<usize> = match &scene {
        Some(s) => s.nodes().map(|n| n.index()).collect(),
        None => (0..nodes.len()).filter(|&i| nodes[i].parent.is_none()).collect(),
    };
    let mut drawn = Vec::new();
    let mut stack: Vec<usize> = roots.into_iter().rev().collect();
    let mut seen = vec![false; nodes.len()];
    while let Some(n) = stack.pop() {
        if std::mem::replace(&mut seen[n], true) {
            continue;
        }
        drawn.push(n);
        let node = &gnodes[n];
        let kids: Vec<usize> = node.children().map(|c| c.index()).collect();
        stack.extend(kids.into_iter().rev());
    }

    // Materials: all of the file's, in order, plus a default one if a primitive has none.
    let mut mesh = Mesh::default();
    let mut tex_cache: HashMap<usize, Option<Arc<Texture2D>>> = HashMap::new();
    let mut tex_sets: Vec<u32> = Vec::new();
    for m in doc.materials() {
        let pbr = m.pbr_metallic_roughness();
        let mut mat = Material {
            name: m.name().unwrap_or("").to_string(),
            base_color: pbr.base_color_factor(),
            ..Material::default()
        };
        if let Some(info) = pbr.base_color_texture() {
            let img = info.texture().source();
            let warnings = &mut mesh.warnings;
            mat.texture = tex_cache
                .entry(img.index())
                .or_insert_with(|| match load_image(&img, &buffers, &dir, path) {
                    Ok(t) => Some(Arc::new(t)),
                    Err(e) => {
                        warnings.push(format!("{}: texture not loaded: {e}", path.display()));
                        None
                    }
                })
                .clone();
            mat.texture_path = Some(image_path(&img, &dir, path));
        }
        tex_sets.push(pbr.base_color_texture().map_or(0, |i| i.tex_coord()));
        mesh.materials.push(mat);
    }
    let mut default_mat: Option<u32> = None;

    let mut animation = Animation { nodes, order, ..Animation::default() };
    let mut any_uv = false;
    let mut uvs: Vec<Vec2> = Vec::new();
    let mut skinned_or_morphed = false;
    for &n in &drawn {
        let node = &gnodes[n];
        let Some(gmesh) = node.mesh() else { continue };
        let skin = node.skin().map(|s| s.index() as u32);
        for prim in gmesh.primitives() {
            let mode = prim.mode();
            if !matches!(mode, Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan) {
                mesh.warnings.push(format!(
                    "{}: mesh {} primitive {}: {mode:?} skipped (only triangles are used)",
                    path.display(),
                    gmesh.index(),
                    prim.index()
                ));
                continue;
            }
            let what = |s: &str| format!("mesh {} primitive {} {s}", gmesh.index(), prim.index());
            let Some(pacc) = prim.get(&Semantic::Positions) else {
                return Err(err(what("has no POSITION")));
            };
            let pos = rd.vec3(&pacc).map_err(|e| err(format!("{}: {e}", what("POSITION"))))?;
            let nv = pos.len();
            let first = animation.local_positions.len();
            // Instancing multiplies vertices without more data: bound the total by the
            // file's size so a small file cannot demand an enormous mesh.
            if first + nv > (4 * data_bytes).min(u32::MAX as usize) {
                return Err(err(format!(
                    "the scene instances more than {} vertices, too many for a {data_bytes}-byte file",
                    4 * data_bytes
                )));
            }
            let nrm = match prim.get(&Semantic::Normals) {
                Some(a) => Some(rd.vec3(&a).map_err(|e| err(format!("{}: {e}", what("NORMAL"))))?),
                None => None,
            };
            let mat = match prim.material().index() {
                Some(i) => i as u32,
                None => *default_mat.get_or_insert_with(|| {
                    mesh.materials.push(Material { name: "default".into(), ..Material::default() });
                    tex_sets.push(0);
                    mesh.materials.len() as u32 - 1
                }),
            };
            let set = tex_sets.get(mat as usize).copied().unwrap_or(0);
            let uv = match prim.get(&Semantic::TexCoords(set)) {
                Some(a) => Some(rd.read(&a, 2).map_err(|e| err(format!("{}: {e}", what("TEXCOORD"))))?),
                None => None,
            };
            for (name, got) in [("NORMAL", nrm.as_ref().map(Vec::len)), ("TEXCOORD", uv.as_ref().map(|u| u.len() / 2))]
            {
                if got.is_some_and(|g| g != nv) {
                    return Err(err(what(&format!("{name} has {} items for {nv} positions", got.unwrap_or(0)))));
                }
            }
            // Indices, then triangles by mode.
            let idx: Vec<u32> = match prim.indices() {
                Some(a) => rd.indices(&a).map_err(|e| err(format!("{}: {e}", what("indices"))))?,
                None => (0..nv as u32).collect(),
            };
            if let Some(&bad) = idx.iter().find(|&&i| i as usize >= nv) {
                return Err(err(what(&format!("index {bad} is out of range ({nv} vertices)"))));
            }
            let base = first as u32;
            let before = mesh.triangles.len();
            let mut push = |a: u32, b: u32, c: u32| {
                if a != b && b != c && a != c {
                    mesh.triangles.push([base + a, base + b, base + c]);
                }
            };
            match mode {
                Mode::Triangles => idx.chunks_exact(3).for_each(|t| push(t[0], t[1], t[2])),
                Mode::TriangleStrip => {
                    for k in 2..idx.len() {
                        if k % 2 == 0 {
                            push(idx[k - 2], idx[k - 1], idx[k]);
                        } else {
                            push(idx[k - 1], idx[k - 2], idx[k]);
                        }
                    }
                }
                _ => {
                    for k in 2..idx.len() {
                        push(idx[0], idx[k - 1], idx[k]);
                    }
                }
            }
            let added = mesh.triangles.len() - before;
            mesh.triangle_materials.extend(std::iter::repeat_n(mat, added));
            // A mirroring node transform flips the winding.
            if skin.is_none() {
                let w = world_rest(&animation, n);
                if w.determinant() < 0.0 {
                    for t in &mut mesh.triangles[before..] {
                        t.swap(1, 2);
                    }
                }
            }

            // Morph targets.
            let mut targets = Vec::new();
            for (k, t) in prim.morph_targets().enumerate() {
                let positions = match t.positions() {
                    Some(a) => rd.vec3(&a).map_err(|e| err(format!("{}: {e}", what(&format!("morph target {k}")))))?,
                    None => vec![Vec3::ZERO; nv],
                };
                let normals = match t.normals() {
                    Some(a) => rd.vec3(&a).map_err(|e| err(format!("{}: {e}", what(&format!("morph target {k}")))))?,
                    None => Vec::new(),
                };
                if positions.len() != nv || (!normals.is_empty() && normals.len() != nv) {
                    return Err(err(what(&format!("morph target {k} does not match the vertex count"))));
                }
                targets.push(MorphTarget { positions, normals });
            }
            if !targets.is_empty() {
                skinned_or_morphed = true;
                let w = node.weights().or(gmesh.weights()).map(|w| w.to_vec()).unwrap_or_default();
                let mut w = w;
                w.resize(targets.len(), 0.0);
                let slot = &mut animation.nodes[n].weights;
                if slot.len() < w.len() {
                    *slot = w;
                }
            }

            // Skin attributes.
            let (mut joints, mut weights) = (vec![[0u16; 4]; nv], vec![[0f32; 4]; nv]);
            if let Some(s) = node.skin() {
                skinned_or_morphed = true;
                let nj = s.joints().count();
                let ja = prim.get(&Semantic::Joints(0)).ok_or_else(|| err(what("is skinned but has no JOINTS_0")))?;
                let wa = prim.get(&Semantic::Weights(0)).ok_or_else(|| err(what("is skinned but has no WEIGHTS_0")))?;
                let j = rd.read(&ja, 4).map_err(|e| err(format!("{}: {e}", what("JOINTS_0"))))?;
                let wv = rd.read(&wa, 4).map_err(|e| err(format!("{}: {e}", what("WEIGHTS_0"))))?;
                if j.len() != 4 * nv || wv.len() != 4 * nv {
                    return Err(err(what("JOINTS_0/WEIGHTS_0 do not match the vertex count")));
                }
                for v in 0..nv {
                    for k in 0..4 {
                        let ji = j[4 * v + k];
                        let wk = wv[4 * v + k] as f32;
                        if wk != 0.0 && !(ji >= 0.0 && (ji as usize) < nj) {
                            return Err(err(what(&format!("joint index {ji} is out of range ({nj} joints)"))));
                        }
                        joints[v][k] = ji as u16;
                        weights[v][k] = if wk.is_finite() { wk } else { 0.0 };
                    }
                }
            }
            animation.local_positions.extend(&pos);
            let nrm = nrm.unwrap_or_else(|| local_normals(&pos, &mesh.triangles[before..], base));
            animation.local_normals.extend(nrm);
            animation.joints.extend(joints);
            animation.weights.extend(weights);
            match uv {
                Some(uv) => {
                    any_uv = true;
                    // glTF's v runs down from the top of the image; ours runs up.
                    uvs.extend(uv.chunks_exact(2).map(|c| Vec2::new(c[0] as f32, 1.0 - c[1] as f32)));
                }
                None => uvs.extend(std::iter::repeat_n(Vec2::ZERO, nv)),
            }
            animation.instances.push(Instance {
                node: n as u32,
                skin,
                first_vertex: first as u32,
                vertex_count: nv as u32,
                targets,
            });
        }
    }

    // Skins.
    for s in doc.skins() {
        let joints: Vec<u32> = s.joints().map(|j| j.index() as u32).collect();
        let mut ibm = match s.inverse_bind_matrices() {
            Some(a) => {
                let m = rd.read(&a, 16).map_err(|e| err(format!("skin {} inverse bind matrices: {e}", s.index())))?;
                m.chunks_exact(16).map(|c| Mat4::from_cols_array(&std::array::from_fn(|i| c[i] as f32))).collect()
            }
            None => Vec::new(),
        };
        ibm.resize(joints.len(), Mat4::IDENTITY);
        animation.skins.push(Skin { joints, inverse_bind: ibm });
    }

    // Animations.
    for a in doc.animations() {
        let mut channels = Vec::new();
        for ch in a.channels() {
            let target = ch.target();
            let node = target.node().index();
            let sampler = ch.sampler();
            let property = match target.property() {
                gltf::animation::Property::Translation => Property::Translation,
                gltf::animation::Property::Rotation => Property::Rotation,
                gltf::animation::Property::Scale => Property::Scale,
                gltf::animation::Property::MorphTargetWeights => Property::Weights,
            };
            let interpolation = match sampler.interpolation() {
                gltf::animation::Interpolation::Linear => Interpolation::Linear,
                gltf::animation::Interpolation::Step => Interpolation::Step,
                gltf::animation::Interpolation::CubicSpline => Interpolation::CubicSpline,
            };
            let cerr = |e: String| err(format!("animation {} channel {}: {e}", a.index(), ch.index()));
            let times: Vec<f32> = rd.read(&sampler.input(), 1).map_err(cerr)?.iter().map(|&t| t as f32).collect();
            if times.iter().any(|t| !t.is_finite()) || times.windows(2).any(|w| w[1] < w[0]) {
                return Err(cerr("key times must be finite and increasing".into()));
            }
            let width = match property {
                Property::Translation | Property::Scale => 3,
                Property::Rotation => 4,
                Property::Weights => animation.nodes[node].weights.len(),
            };
            let comps = match property {
                Property::Weights => 1,
                _ => width,
            };
            let values: Vec<f32> = rd.read(&sampler.output(), comps).map_err(cerr)?.iter().map(|&v| v as f32).collect();
            let per_key = width * if interpolation == Interpolation::CubicSpline { 3 } else { 1 };
            if width == 0 {
                continue; // weights of a node without morph targets
            }
            if values.len() != times.len() * per_key {
                return Err(cerr(format!("{} output values for {} keys of {per_key}", values.len(), times.len())));
            }
            channels.push(Channel { node: node as u32, property, interpolation, times, values, width });
        }
        animation.clips.push(Clip { name: a.name().unwrap_or("").to_string(), channels });
    }

    if animation.instances.is_empty() {
        return Err(err("the scene draws no triangle meshes".into()));
    }
    let (positions, normals) = animation.rest_pose();
    mesh.positions = positions;
    mesh.normals = normals;
    if any_uv {
        mesh.uvs = Some(uvs);
    }
    let animated = skinned_or_morphed || animation.clips.iter().any(|c| !c.channels.is_empty());
    if animated {
        mesh.animation = Some(Arc::new(animation));
    }
    finish(mesh, path, true)
}

/// The rest-pose world matrix of node `n`.
fn world_rest(a: &Animation, mut n: usize) -> Mat4 {
    let mut m = Mat4::IDENTITY;
    let mut guard = 0;
    loop {
        let node = &a.nodes[n];
        m = Mat4::from_scale_rotation_translation(node.scale, node.rotation, node.translation) * m;
        match node.parent {
            Some(p) if guard < a.nodes.len() => {
                n = p as usize;
                guard += 1;
            }
            _ => return m,
        }
    }
}

/// Parents before children; `None` on a cycle.
fn topological_order(nodes: &[AnimNode]) -> Option<Vec<u32>> {
    let mut depth = vec![usize::MAX; nodes.len()];
    for i in 0..nodes.len() {
        let mut chain = vec![i];
        let mut n = i;
        while let Some(p) = nodes[n].parent {
            if depth[p as usize] != usize::MAX {
                break;
            }
            if chain.len() > nodes.len() {
                return None;
            }
            n = p as usize;
            chain.push(n);
        }
        // Walk back down the chain assigning depths.
        for &c in chain.iter().rev() {
            depth[c] = match nodes[c].parent {
                Some(p) if depth[p as usize] != usize::MAX => depth[p as usize] + 1,
                Some(_) => return None,
                None => 0,
            };
        }
    }
    let mut order: Vec<u32> = (0..nodes.len() as u32).collect();
    order.sort_by_key(|&i| depth[i as usize]);
    Some(order)
}

/// Area-weighted normals of one primitive (its triangles index from `base`).
fn local_normals(pos: &[Vec3], tris: &[[u32; 3]], base: u32) -> Vec<Vec3> {
    let mut n = vec![Vec3::ZERO; pos.len()];
    for t in tris {
        let [a, b, c] = t.map(|i| (i - base) as usize);
        let f = (pos[b] - pos[a]).cross(pos[c] - pos[a]);
        n[a] += f;
        n[b] += f;
        n[c] += f;
    }
    n.iter().map(|v| v.try_normalize().unwrap_or(Vec3::Z)).collect()
}

/// Bounds-checked accessor reads.
struct Reader<'a> {
    buffers: &'a [Vec<u8>],
    /// Upper bound on element counts of accessors with no buffer view.
    limit: usize,
}

impl Reader<'_> {
    fn vec3(&self, a: &gltf::Accessor) -> std::result::Result<Vec<Vec3>, String> {
        let v = self.read(a, 3)?;
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            return Err(format!("non-finite value {x}"));
        }
        Ok(v.chunks_exact(3).map(|c| Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32)).collect())
    }

    fn indices(&self, a: &gltf::Accessor) -> std::result::Result<Vec<u32>, String> {
        if !matches!(a.data_type(), DataType::U8 | DataType::U16 | DataType::U32) {
            return Err("indices must be unsigned integers".into());
        }
        Ok(self.read(a, 1)?.iter().map(|&i| i as u32).collect())
    }

    /// The accessor's values as f64 (normalized integers mapped to 0..1 / -1..1), checking
    /// it has `comps` components.
    fn read(&self, a: &gltf::Accessor, comps: usize) -> std::result::Result<Vec<f64>, String> {
        let nc = dims(a.dimensions());
        if nc != comps {
            return Err(format!("expected {comps} components per element, the accessor has {nc}"));
        }
        let ty = a.data_type();
        let cs = ty.size();
        let count = a.count();
        let elem = nc * cs;
        let mut out: Vec<f64>;
        match a.view() {
            Some(view) => {
                let data = self.view_slice(&view)?;
                let stride = view.stride().unwrap_or(elem);
                if stride < elem {
                    return Err(format!("byte stride {stride} is smaller than an element ({elem} bytes)"));
                }
                let start = a.offset();
                let need = if count == 0 {
                    start
                } else {
                    (count - 1).checked_mul(stride).and_then(|x| x.checked_add(start + elem)).ok_or("size overflow")?
                };
                if need > data.len() {
                    return Err(format!("{count} elements need {need} bytes, the buffer view has {}", data.len()));
                }
                out = Vec::with_capacity(count * nc);
                for i in 0..count {
                    let o = start + i * stride;
                    for c in 0..nc {
                        out.push(component(&data[o + c * cs..o + c * cs + cs], ty, a.normalized()));
                    }
                }
            }
            None => {
                if count.saturating_mul(nc) > self.limit {
                    return Err(format!("{count} elements without data is more than the file could describe"));
                }
                out = vec![0.0; count * nc];
            }
        }
        if let Some(sp) = a.sparse() {
            let n = sp.count();
            let ind = sp.indices();
            let it = match ind.index_type() {
                gltf::accessor::sparse::IndexType::U8 => DataType::U8,
                gltf::accessor::sparse::IndexType::U16 => DataType::U16,
                gltf::accessor::sparse::IndexType::U32 => DataType::U32,
            };
            let idata = self.view_slice(&ind.view())?;
            let vals = sp.values();
            let vdata = self.view_slice(&vals.view())?;
            let (io, vo) = (ind.offset(), vals.offset());
            let ineed = n.checked_mul(it.size()).and_then(|x| x.checked_add(io)).ok_or("size overflow")?;
            let vneed = n.checked_mul(elem).and_then(|x| x.checked_add(vo)).ok_or("size overflow")?;
            if ineed > idata.len() || vneed > vdata.len() {
                return Err("sparse data is larger than its buffer views".into());
            }
            for k in 0..n {
                let i = component(&idata[io + k * it.size()..io + (k + 1) * it.size()], it, false) as usize;
                if i >= count {
                    return Err(format!("sparse index {i} is out of range ({count} elements)"));
                }
                for c in 0..nc {
                    let o = vo + k * elem + c * cs;
                    out[i * nc + c] = component(&vdata[o..o + cs], ty, a.normalized());
                }
            }
        }
        Ok(out)
    }

    fn view_slice(&self, view: &gltf::buffer::View) -> std::result::Result<&[u8], String> {
        let buf = self.buffers.get(view.buffer().index()).ok_or("missing buffer")?;
        let (o, l) = (view.offset(), view.length());
        o.checked_add(l).and_then(|e| buf.get(o..e)).ok_or_else(|| {
            format!(
                "buffer view {} (bytes {o}..{}) is outside its buffer ({} bytes)",
                view.index(),
                o.saturating_add(l),
                buf.len()
            )
        })
    }
}

fn dims(d: Dimensions) -> usize {
    match d {
        Dimensions::Scalar => 1,
        Dimensions::Vec2 => 2,
        Dimensions::Vec3 => 3,
        Dimensions::Vec4 => 4,
        Dimensions::Mat2 => 4,
        Dimensions::Mat3 => 9,
        Dimensions::Mat4 => 16,
    }
}

/// One little-endian component.
fn component(b: &[u8], ty: DataType, normalized: bool) -> f64 {
    match ty {
        DataType::I8 => {
            let v = b[0] as i8 as f64;
            if normalized {
                (v / 127.0).max(-1.0)
            } else {
                v
            }
        }
        DataType::U8 => b[0] as f64 / if normalized { 255.0 } else { 1.0 },
        DataType::I16 => {
            let v = i16::from_le_bytes([b[0], b[1]]) as f64;
            if normalized {
                (v / 32767.0).max(-1.0)
            } else {
                v
            }
        }
        DataType::U16 => u16::from_le_bytes([b[0], b[1]]) as f64 / if normalized { 65535.0 } else { 1.0 },
        DataType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
    }
}

/// Reads every buffer: the GLB binary chunk, a base64 `data:` URI, or a file relative to the
/// glTF's folder.
fn load_buffers(
    doc: &gltf::Document,
    mut blob: Option<Vec<u8>>,
    dir: &Path,
) -> std::result::Result<Vec<Vec<u8>>, String> {
    let mut out = Vec::new();
    for b in doc.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => blob.take().ok_or("buffer refers to a missing GLB binary chunk")?,
            gltf::buffer::Source::Uri(uri) => read_uri(uri, dir).map_err(|e| format!("buffer {}: {e}", b.index()))?,
        };
        if data.len() < b.length() {
            return Err(format!("buffer {} holds {} bytes, the file says {}", b.index(), data.len(), b.length()));
        }
        out.push(data);
    }
    Ok(out)
}

/// The bytes behind a URI: `data:...;base64,...` or a relative/`file:` path.
fn read_uri(uri: &str, dir: &Path) -> std::result::Result<Vec<u8>, String> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (_, payload) = rest.split_once(";base64,").ok_or("only base64 data URIs are supported")?;
        return base64_decode(payload).ok_or_else(|| "invalid base64 data".to_string());
    }
    let p = uri_path(uri, dir);
    crate::io::read_file_bounded(&p, super::MAX_MESH_FILE_BYTES).map_err(|e| e.to_string())
}

fn uri_path(uri: &str, dir: &Path) -> PathBuf {
    let rel = uri.strip_prefix("file://").unwrap_or(uri);
    let decoded = percent_decode(rel);
    let p = Path::new(&decoded);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        dir.join(p)
    }
}

/// The path (or a description) of an image, for [`Material::texture_path`].
fn image_path(img: &gltf::Image, dir: &Path, file: &Path) -> PathBuf {
    match img.source() {
        gltf::image::Source::Uri { uri, .. } if !uri.starts_with("data:") => uri_path(uri, dir),
        _ => PathBuf::from(format!("{}#image{}", file.display(), img.index())),
    }
}

fn load_image(img: &gltf::Image, buffers: &[Vec<u8>], dir: &Path, file: &Path) -> Result<Texture2D> {
    let name = image_path(img, dir, file);
    let ierr = |reason: String| Error::Image { path: name.clone(), reason };
    match img.source() {
        gltf::image::Source::View { view, .. } => {
            let buf = buffers.get(view.buffer().index()).ok_or_else(|| ierr("missing buffer".into()))?;
            let bytes = view
                .offset()
                .checked_add(view.length())
                .and_then(|e| buf.get(view.offset()..e))
                .ok_or_else(|| ierr("image buffer view is outside its buffer".into()))?;
            Texture2D::decode(bytes, &name)
        }
        gltf::image::Source::Uri { uri, .. } => {
            if uri.starts_with("data:") {
                let bytes = read_uri(uri, dir).map_err(ierr)?;
                Texture2D::decode(&bytes, &name)
            } else {
                Texture2D::load(&name)
            }
        }
    }
}

/// `%XX` escapes decoded (invalid ones kept as written; invalid UTF-8 replaced).
fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            let hex = |c: u8| (c as char).to_digit(16);
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// Standard base64 (padding optional, whitespace ignored).
fn base64_decode(s: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    let mut acc = 0u32;
    let mut bits = 0;
    for c in s.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            b'=' => break,
            b' ' | b'\n' | b'\r' | b'\t' => continue,
            _ => return None,
        };
        acc = (acc << 6) | v as u32;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_and_percent_decoding() {
        assert_eq!(base64_decode("aGVsbG8=").unwrap(), b"hello");
        assert_eq!(base64_decode("aGVsbG8").unwrap(), b"hello");
        assert!(base64_decode("a$b").is_none());
        assert_eq!(percent_decode("a%20b.bin"), "a b.bin");
        assert_eq!(percent_decode("bad%FF%"), "bad\u{fffd}%");
    }
}
