//! The glTF 2.0 writer (`.glb`, or `.gltf` with a `.bin` and PNGs beside it): one mesh,
//! one primitive per texture set, PBR metallic-roughness materials.
//!
//! Per material: the base colour texture (sRGB), roughness and metalness packed into the
//! metallicRoughness texture (G and B, as glTF defines; R is 1), the height channel as a
//! tangent-space normal map with MikkTSpace `TANGENT`s, emission as the emissive texture,
//! and every other channel as an image listed in the material's `extras.octex.channels`.
//! The JSON is written with `serde_json` from the structures below; the Khronos validator
//! checks the result in CI, and the `gltf` crate (our loader) reads it back in tests.

use std::path::Path;

use glam::{Vec2, Vec3};
use serde_json::{json, Value};

use super::atlas::{AtlasMesh, Primitive};
use super::files::Staging;
use super::texels::{Baked, ImageKind};
use super::{ChannelPlan, OutputKind, Progress, Role, Stage};
use crate::error::{Error, Result};

const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_BYTE: u32 = 5121;
const UNSIGNED_SHORT: u32 = 5123;
const UNSIGNED_INT: u32 = 5125;

/// Files written beside a `.gltf`: (file name, bytes).
pub(crate) type ExternalFiles = Vec<(String, Vec<u8>)>;

/// Builds the JSON and binary buffer of one glTF asset.
#[derive(Debug, Default)]
pub(crate) struct Builder {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
    pub(crate) images: Vec<Value>,
    textures: Vec<Value>,
    pub(crate) materials: Vec<Value>,
    primitives: Vec<Value>,
    /// External image files of a `.gltf` (file name, bytes).
    pub(crate) external: Vec<(String, Vec<u8>)>,
    embed: bool,
}

impl Builder {
    /// A builder that embeds images in the buffer (`.glb`) or writes them beside (`.gltf`).
    pub(crate) fn new(embed: bool) -> Builder {
        Builder { embed, ..Builder::default() }
    }

    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while self.bin.len() % 4 != 0 {
            self.bin.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.bin.extend_from_slice(bytes);
        self.views.push(v);
        self.views.len() - 1
    }

    fn floats(&mut self, data: &[f32], ty: &str, comps: usize, bounds: bool) -> usize {
        let bytes: Vec<u8> = data.iter().flat_map(|f| f.to_le_bytes()).collect();
        let view = self.view(&bytes, Some(ARRAY_BUFFER));
        let mut a = json!({"bufferView": view, "componentType": FLOAT, "count": data.len() / comps, "type": ty});
        if bounds {
            let mut lo = vec![f32::INFINITY; comps];
            let mut hi = vec![f32::NEG_INFINITY; comps];
            for v in data.chunks_exact(comps) {
                for c in 0..comps {
                    lo[c] = lo[c].min(v[c]);
                    hi[c] = hi[c].max(v[c]);
                }
            }
            a["min"] = json!(lo);
            a["max"] = json!(hi);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    /// Normalized unsigned-byte RGB colours (`COLOR_0`).
    pub(crate) fn colors(&mut self, rgb: &[[u8; 3]]) -> usize {
        // Four bytes per element: vertex attribute strides must be multiples of 4.
        let bytes: Vec<u8> = rgb.iter().flat_map(|c| [c[0], c[1], c[2], 255]).collect();
        let view = self.view(&bytes, Some(ARRAY_BUFFER));
        self.accessors.push(json!({
            "bufferView": view, "componentType": UNSIGNED_BYTE, "normalized": true,
            "count": rgb.len(), "type": "VEC4"
        }));
        self.accessors.len() - 1
    }

    fn indices(&mut self, idx: &[u32], vertices: usize) -> usize {
        let (bytes, ty): (Vec<u8>, u32) = if vertices <= u16::MAX as usize {
            (idx.iter().flat_map(|&i| (i as u16).to_le_bytes()).collect(), UNSIGNED_SHORT)
        } else {
            (idx.iter().flat_map(|&i| i.to_le_bytes()).collect(), UNSIGNED_INT)
        };
        let view = self.view(&bytes, Some(ELEMENT_ARRAY_BUFFER));
        self.accessors.push(json!({"bufferView": view, "componentType": ty, "count": idx.len(), "type": "SCALAR"}));
        self.accessors.len() - 1
    }

    /// Adds a primitive; `colors` is an already added `COLOR_0` accessor.
    pub(crate) fn primitive(
        &mut self,
        positions: &[Vec3],
        normals: &[Vec3],
        uvs: Option<&[Vec2]>,
        tangents: &[[f32; 4]],
        colors: Option<usize>,
        indices: &[u32],
        material: usize,
    ) {
        let pos: Vec<f32> = positions.iter().flat_map(|p| p.to_array()).collect();
        let nrm: Vec<f32> = normals.iter().flat_map(|n| unit_or_z(*n).to_array()).collect();
        let mut attrs = serde_json::Map::new();
        attrs.insert("POSITION".into(), json!(self.floats(&pos, "VEC3", 3, true)));
        attrs.insert("NORMAL".into(), json!(self.floats(&nrm, "VEC3", 3, false)));
        if let Some(uvs) = uvs {
            // glTF's v runs down the image; ours runs up.
            let tc: Vec<f32> = uvs.iter().flat_map(|u| [u.x, 1.0 - u.y]).collect();
            attrs.insert("TEXCOORD_0".into(), json!(self.floats(&tc, "VEC2", 2, false)));
        }
        if !tangents.is_empty() {
            let t: Vec<f32> = tangents.iter().flatten().copied().collect();
            attrs.insert("TANGENT".into(), json!(self.floats(&t, "VEC4", 4, false)));
        }
        if let Some(c) = colors {
            attrs.insert("COLOR_0".into(), json!(c));
        }
        let ind = self.indices(indices, positions.len());
        self.primitives.push(json!({"attributes": attrs, "indices": ind, "material": material, "mode": 4}));
    }

    /// Adds an image (embedded or external) and a texture of it; returns the texture index.
    pub(crate) fn texture(&mut self, name: &str, file: &str, mime: &str, bytes: Vec<u8>) -> usize {
        let img = if self.embed {
            let view = self.view(&bytes, None);
            json!({"name": name, "bufferView": view, "mimeType": mime})
        } else {
            self.external.push((file.to_string(), bytes));
            json!({"name": name, "uri": uri_escape(file)})
        };
        self.images.push(img);
        self.textures.push(json!({"sampler": 0, "source": self.images.len() - 1}));
        self.textures.len() - 1
    }

    /// The finished JSON document and binary buffer; `bin_uri` names the external buffer of
    /// a `.gltf`.
    pub(crate) fn finish(mut self, mesh_name: &str, bin_uri: Option<&str>) -> (Value, Vec<u8>, ExternalFiles) {
        while self.bin.len() % 4 != 0 {
            self.bin.push(0);
        }
        let mut buffer = json!({"byteLength": self.bin.len()});
        if let Some(u) = bin_uri {
            buffer["uri"] = json!(uri_escape(u));
        }
        let mut doc = json!({
            "asset": {"version": "2.0", "generator": concat!("octex export ", env!("CARGO_PKG_VERSION"))},
            "scene": 0,
            "scenes": [{"nodes": [0]}],
            "nodes": [{"mesh": 0, "name": mesh_name}],
            "meshes": [{"name": mesh_name, "primitives": self.primitives}],
            "materials": self.materials,
            "buffers": [buffer],
            "bufferViews": self.views,
            "accessors": self.accessors,
        });
        if !self.images.is_empty() {
            doc["images"] = json!(self.images);
            doc["textures"] = json!(self.textures);
            doc["samplers"] = json!([{"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}]);
        }
        (doc, self.bin, self.external)
    }
}

fn unit_or_z(n: Vec3) -> Vec3 {
    n.try_normalize().unwrap_or(Vec3::Z)
}

/// Percent-escapes what a URI may not hold (file names are already sanitized).
fn uri_escape(s: &str) -> String {
    s.chars()
        .map(
            |c| {
                if c.is_ascii_alphanumeric() || "-_.~".contains(c) {
                    c.to_string()
                } else {
                    format!("%{:02X}", c as u32)
                }
            },
        )
        .collect()
}

/// Stages a finished glTF: the GLB, or the `.gltf` with its `.bin` and images.
pub(crate) fn stage(
    path: &Path,
    kind: &OutputKind,
    doc: &Value,
    bin: Vec<u8>,
    external: Vec<(String, Vec<u8>)>,
) -> Result<Staging> {
    let mut staging = Staging::new();
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let json = serde_json::to_vec(doc).map_err(|e| Error::InvalidParameter(format!("glTF JSON: {e}")))?;
    match kind {
        OutputKind::Glb => {
            if json.len() + bin.len() + 64 > u32::MAX as usize {
                return Err(Error::Limits(format!("{}: a GLB holds at most 4 GiB", path.display())));
            }
            let glb = ::gltf::binary::Glb {
                header: ::gltf::binary::Header { magic: *b"glTF", version: 2, length: 0 },
                json: json.into(),
                bin: Some(bin.into()),
            };
            let bytes = glb.to_vec().map_err(|e| Error::InvalidParameter(format!("GLB: {e}")))?;
            staging.add(path, &bytes)?;
        }
        _ => {
            let pretty = serde_json::to_vec_pretty(doc).unwrap_or(json);
            staging.add(path, &pretty)?;
            if let Some(u) = doc["buffers"][0]["uri"].as_str() {
                let _ = u;
                staging.add(&dir.join(bin_name(path)), &bin)?;
            }
            for (name, bytes) in external {
                staging.add(&dir.join(name), &bytes)?;
            }
        }
    }
    Ok(staging)
}

/// The `.bin` file name of a `.gltf`.
pub(crate) fn bin_name(path: &Path) -> String {
    format!("{}.bin", super::sanitize(&path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()))
}

/// Writes the textured glTF of an export.
#[allow(clippy::too_many_arguments)]
pub fn write(
    path: &Path,
    name: &str,
    kind: &OutputKind,
    atlas: &AtlasMesh,
    prims: &[Primitive],
    baked: &Baked,
    channels: &[ChannelPlan],
    height_scale: f32,
    progress: Progress<'_>,
) -> Result<Staging> {
    let mut b = Builder::new(*kind == OutputKind::Glb);
    let total = baked.images.len() as u64 + 1;
    let mut done = 0u64;
    for p in prims {
        let set = p.set.unwrap_or(0);
        let s = &atlas.sets[set as usize];
        let label = set_label(atlas, set);
        let mut tex = |what: &str, kind: ImageKind, b: &mut Builder| -> Option<usize> {
            let img = baked.get(set, kind)?;
            let file = format!("{name}{label}_{what}.{}", img.encoded.extension);
            done += 1;
            progress(Stage::Write, done, total);
            Some(b.texture(&format!("{name}{label}_{what}"), &file, img.encoded.mime, img.encoded.bytes.clone()))
        };
        let mut mat = json!({
            "name": if label.is_empty() { name.to_string() } else { label.trim_start_matches('_').to_string() },
            "doubleSided": true,
            "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": super::texels::DEFAULT_ROUGHNESS},
        });
        let mut extras = Vec::new();
        for (i, c) in channels.iter().enumerate() {
            match c.role {
                Role::BaseColor => {
                    if let Some(t) = tex("base_color", ImageKind::Channel(i), &mut b) {
                        mat["pbrMetallicRoughness"]["baseColorTexture"] = json!({"index": t});
                    }
                }
                Role::Emission => {
                    if let Some(t) = tex("emission", ImageKind::Channel(i), &mut b) {
                        mat["emissiveTexture"] = json!({"index": t});
                        mat["emissiveFactor"] = json!([1.0, 1.0, 1.0]);
                    }
                }
                Role::Extra => {
                    if let Some(t) = tex(&super::sanitize(&c.name), ImageKind::Channel(i), &mut b) {
                        extras.push(json!({"name": c.name, "type": c.ty.name(), "texture": t}));
                    }
                }
                Role::Roughness | Role::Metallic | Role::Height => {}
            }
        }
        if let Some(t) = tex("metallic_roughness", ImageKind::MetallicRoughness, &mut b) {
            mat["pbrMetallicRoughness"]["metallicRoughnessTexture"] = json!({"index": t});
            mat["pbrMetallicRoughness"]["metallicFactor"] = json!(1.0);
            mat["pbrMetallicRoughness"]["roughnessFactor"] = json!(1.0);
        }
        if let Some(t) = tex("normal", ImageKind::NormalMap, &mut b) {
            mat["normalTexture"] = json!({"index": t, "scale": 1.0});
        }
        let roles: Vec<Value> =
            channels.iter().map(|c| json!({"name": c.name, "type": c.ty.name(), "role": c.role})).collect();
        let mut octex = json!({"channels": roles, "extra_images": extras});
        if channels.iter().any(|c| c.role == Role::Height) {
            octex["height_scale"] = json!(height_scale);
        }
        if let Some(u) = s.udim {
            octex["udim"] = json!(u);
        }
        mat["extras"] = json!({"octex": octex});
        b.materials.push(mat);
        let material = b.materials.len() - 1;
        b.primitive(&p.positions, &p.normals, Some(&p.uvs), &p.tangents, None, &p.indices, material);
    }
    let bin_uri = (*kind == OutputKind::Gltf).then(|| bin_name(path));
    let (doc, bin, external) = b.finish(name, bin_uri.as_deref());
    let staging = stage(path, kind, &doc, bin, external)?;
    progress(Stage::Write, total, total);
    Ok(staging)
}

/// `_LABEL` for a set with a label (and `_UDIM` for UDIM sets), else empty.
pub(crate) fn set_label(atlas: &AtlasMesh, set: u32) -> String {
    let s = &atlas.sets[set as usize];
    let mut l = String::new();
    if !s.label.is_empty() {
        l.push('_');
        l.push_str(&s.label);
    }
    if let Some(u) = s.udim {
        l.push_str(&format!("_{u}"));
    }
    l
}
