//! Vertex colours instead of images: each vertex takes the octex's filtered value at its
//! position and normal, with the mean length of its edges as the filter width (the colour
//! is interpolated across those edges). Written as a binary PLY (`red green blue` from the
//! base colour, other channels as more properties) or a glTF with `COLOR_0`.

use std::path::Path;

use glam::Vec3;
use rayon::prelude::*;

use super::files::Staging;
use super::gltf::Builder;
use super::{ChannelPlan, OutputKind, Role};
use crate::error::Result;
use crate::mesh::Mesh;
use crate::packed::PackedOctex;

/// Values of every channel at every vertex: `out[channel][vertex]`.
pub fn vertex_values(mesh: &Mesh, packed: &PackedOctex, channels: &[ChannelPlan]) -> Vec<Vec<[f32; 4]>> {
    let nv = mesh.positions.len();
    let mut len = vec![0.0f32; nv];
    let mut count = vec![0u32; nv];
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
            let l = mesh.positions[a].distance(mesh.positions[b]);
            len[a] += l;
            len[b] += l;
            count[a] += 1;
            count[b] += 1;
        }
    }
    let width: Vec<f32> = len.iter().zip(&count).map(|(l, &c)| if c > 0 { l / c as f32 } else { 0.0 }).collect();
    channels
        .iter()
        .map(|c| {
            (0..nv)
                .into_par_iter()
                .with_min_len(4096)
                .map_init(
                    || packed.accessor(),
                    |acc, v| {
                        let n = mesh.normals.get(v).copied().unwrap_or(Vec3::Z);
                        acc.filtered(mesh.positions[v], Some(n), width[v], c.index)
                    },
                )
                .collect()
        })
        .collect()
}

fn u8c(x: f32) -> u8 {
    (x.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

/// Stages the vertex-coloured file: `path` itself for `.ply`/`.glb`/`.gltf`, else
/// `path/NAME.ply`.
pub fn write(
    mesh: &Mesh,
    values: &[Vec<[f32; 4]>],
    channels: &[ChannelPlan],
    path: &Path,
    kind: &OutputKind,
) -> Result<Staging> {
    let base = channels.iter().position(|c| c.role == Role::BaseColor);
    let rgb: Vec<[u8; 3]> = match base {
        Some(b) => values[b].iter().map(|v| [u8c(v[0]), u8c(v[1]), u8c(v[2])]).collect(),
        None => vec![[255; 3]; mesh.positions.len()],
    };
    match kind {
        OutputKind::Glb | OutputKind::Gltf => {
            let name = super::output_stem(path, mesh);
            let mut b = Builder::new(*kind == OutputKind::Glb);
            b.materials.push(serde_json::json!({
                "name": name,
                "doubleSided": true,
                "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": super::texels::DEFAULT_ROUGHNESS},
            }));
            let colors = b.colors(&rgb);
            let idx: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
            b.primitive(&mesh.positions, &mesh.normals, None, &[], Some(colors), &idx, 0);
            let bin_uri = (*kind == OutputKind::Gltf).then(|| super::gltf::bin_name(path));
            let (doc, bin, external) = b.finish(&name, bin_uri.as_deref());
            super::gltf::stage(path, kind, &doc, bin, external)
        }
        OutputKind::Ply => {
            let mut s = Staging::new();
            s.add(path, &ply_bytes(mesh, &rgb, values, channels, base))?;
            Ok(s)
        }
        OutputKind::Obj => {
            let name = super::output_stem(path, mesh);
            let (dir, name) = super::obj::layout(path, &name);
            let mut s = Staging::in_dir(&dir)?;
            s.add(&dir.join(format!("{name}.ply")), &ply_bytes(mesh, &rgb, values, channels, base))?;
            Ok(s)
        }
    }
}

/// A binary little-endian PLY: `x y z nx ny nz red green blue`, then per other channel one
/// float property per component (`NAME` for scalars, `NAME_r NAME_g NAME_b [NAME_a]`).
fn ply_bytes(
    mesh: &Mesh,
    rgb: &[[u8; 3]],
    values: &[Vec<[f32; 4]>],
    channels: &[ChannelPlan],
    base: Option<usize>,
) -> Vec<u8> {
    let mut head = String::from("ply\nformat binary_little_endian 1.0\ncomment written by octex export\n");
    head += &format!("element vertex {}\n", mesh.positions.len());
    for p in ["x", "y", "z", "nx", "ny", "nz"] {
        head += &format!("property float {p}\n");
    }
    head += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    let others: Vec<usize> = (0..channels.len()).filter(|&i| Some(i) != base).collect();
    for &i in &others {
        let c = &channels[i];
        let n = super::sanitize(&c.name);
        match c.ty.components() {
            1 => head += &format!("property float {n}\n"),
            k => {
                for s in ["r", "g", "b", "a"].iter().take(k) {
                    head += &format!("property float {n}_{s}\n");
                }
            }
        }
    }
    head += &format!("element face {}\nproperty list uchar int vertex_indices\nend_header\n", mesh.triangles.len());
    let mut out = head.into_bytes();
    for v in 0..mesh.positions.len() {
        let n = mesh.normals.get(v).copied().unwrap_or(Vec3::Z);
        for f in mesh.positions[v].to_array().into_iter().chain(n.to_array()) {
            out.extend_from_slice(&f.to_le_bytes());
        }
        out.extend_from_slice(&rgb[v]);
        for &i in &others {
            for k in 0..channels[i].ty.components() {
                out.extend_from_slice(&values[i][v][k].to_le_bytes());
            }
        }
    }
    for t in &mesh.triangles {
        out.push(3);
        for &i in t {
            out.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    out
}
