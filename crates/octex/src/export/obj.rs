//! The OBJ writer: `NAME.obj` + `NAME.mtl` + one image per channel, the layout a texture
//! artist expects. UDIM sets name their tiles `NAME_CHANNEL.1001.png` and the MTL refers to
//! them as `NAME_CHANNEL.<UDIM>.png` (Blender's and Mari's token).
//!
//! MTL keys: `map_Kd` base colour, `map_Pr` roughness and `map_Pm` metalness (the PBR
//! extension of MTL that Blender reads), `map_Ke` emission, `bump -bm SCALE` the height
//! channel as a height map; other channels are written as images named in comments.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::atlas::{AtlasMesh, Primitive};
use super::files::Staging;
use super::texels::{Baked, ImageKind};
use super::{ChannelPlan, FloatFormat, Progress, Role, Stage};
use crate::error::Result;

/// The folder and base name of an OBJ export at `path`.
pub fn layout(path: &Path, name: &str) -> (PathBuf, String) {
    if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("obj")) {
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new(".")).to_path_buf();
        (dir, name.to_string())
    } else {
        (path.to_path_buf(), name.to_string())
    }
}

/// Writes the OBJ folder of an export.
#[allow(clippy::too_many_arguments)]
pub fn write(
    path: &Path,
    name: &str,
    atlas: &AtlasMesh,
    prims: &[Primitive],
    baked: &Baked,
    channels: &[ChannelPlan],
    _float_format: FloatFormat,
    height_scale: f32,
    progress: Progress<'_>,
) -> Result<Staging> {
    let (dir, name) = layout(path, name);
    let mut staging = Staging::in_dir(&dir)?;
    let total = baked.images.len() as u64 + 2;
    let mut done = 0u64;
    // Images, and what the MTL calls them per group.
    let mut mtl = String::new();
    let _ = writeln!(mtl, "# written by octex export");
    let mut groups: Vec<u32> = atlas.sets.iter().map(|s| s.group).collect();
    groups.dedup();
    for &g in &groups {
        let gname = &atlas.group_names[g as usize];
        let label = if groups.len() > 1 { format!("_{gname}") } else { String::new() };
        let sets: Vec<u32> = (0..atlas.sets.len() as u32).filter(|&s| atlas.sets[s as usize].group == g).collect();
        let udim = atlas.sets[sets[0] as usize].udim.is_some();
        let _ = writeln!(mtl, "\nnewmtl {gname}\nKa 0 0 0\nKd 1 1 1\nKs 0 0 0\nillum 1");
        for (i, c) in channels.iter().enumerate() {
            let what = match c.role {
                Role::BaseColor => "base_color".to_string(),
                Role::Emission => "emission".to_string(),
                _ => super::sanitize(&c.name),
            };
            let mut ext = "png";
            for &s in &sets {
                let Some(img) = baked.get(s, ImageKind::Channel(i)) else { continue };
                ext = img.encoded.extension;
                let file = match atlas.sets[s as usize].udim {
                    Some(u) => format!("{name}{label}_{what}.{u}.{ext}"),
                    None => format!("{name}{label}_{what}.{ext}"),
                };
                staging.add(&dir.join(&file), &img.encoded.bytes)?;
                done += 1;
                progress(Stage::Write, done, total);
            }
            let reference =
                if udim { format!("{name}{label}_{what}.<UDIM>.{ext}") } else { format!("{name}{label}_{what}.{ext}") };
            let _ = match c.role {
                Role::BaseColor => writeln!(mtl, "map_Kd {reference}"),
                Role::Roughness => writeln!(mtl, "map_Pr {reference}"),
                Role::Metallic => writeln!(mtl, "map_Pm {reference}"),
                Role::Emission => writeln!(mtl, "Ke 1 1 1\nmap_Ke {reference}"),
                Role::Height => writeln!(mtl, "bump -bm {height_scale} {reference}"),
                Role::Extra => writeln!(mtl, "# octex channel {} ({}): {reference}", c.name, c.ty.name()),
            };
        }
        if !channels.iter().any(|c| c.role == Role::Roughness) {
            let _ = writeln!(mtl, "Pr {}", super::texels::DEFAULT_ROUGHNESS);
        }
    }
    // The mesh.
    let mut obj = String::with_capacity(prims.iter().map(|p| p.positions.len() * 96 + p.indices.len() * 12).sum());
    let _ = writeln!(obj, "# written by octex export\nmtllib {name}.mtl\no {name}");
    let mut base = 1usize;
    for p in prims {
        for v in &p.positions {
            let _ = writeln!(obj, "v {} {} {}", v.x, v.y, v.z);
        }
        for t in &p.uvs {
            let _ = writeln!(obj, "vt {} {}", t.x, t.y);
        }
        for n in &p.normals {
            let _ = writeln!(obj, "vn {} {} {}", n.x, n.y, n.z);
        }
        let _ = writeln!(obj, "usemtl {}", atlas.group_names[p.group as usize]);
        for t in p.indices.chunks_exact(3) {
            let (a, b, c) = (t[0] as usize + base, t[1] as usize + base, t[2] as usize + base);
            let _ = writeln!(obj, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}");
        }
        base += p.positions.len();
    }
    staging.add(&dir.join(format!("{name}.mtl")), mtl.as_bytes())?;
    staging.add(&dir.join(format!("{name}.obj")), obj.as_bytes())?;
    progress(Stage::Write, total, total);
    Ok(staging)
}
