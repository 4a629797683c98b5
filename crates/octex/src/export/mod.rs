//! Export: from an octex to the UV-textured files every other tool reads.
//!
//! glTF has no octree or volume texture, so an export bakes images: the model gets texture
//! coordinates (an automatic atlas, or its own UVs), every texel takes the octex's filtered
//! value over its footprint on the surface, and the images are dilated so that MIP levels
//! do not bleed background into the surface. The pieces, one file each:
//!
//! - [`atlas`]: charts and texture sets: an automatic atlas ([`uvunwrap`]) or the model's
//!   own UVs (one image per material, UDIM tiles where they reach past the unit square).
//! - [`subdivide`]: `subdivide_to`: split edges longer than a length (attributes carried).
//! - [`texels`]: the bake pass: rasterize triangles in texture space, look the octex up at
//!   each texel's surface position and normal with the texel's footprint.
//! - [`dilate`]: push-pull fill of everything outside the charts.
//! - [`tangents`]: MikkTSpace tangents, for the tangent-space normal map made from `height`.
//! - [`images`]: PNG (sRGB or linear, 8 or 16 bits) and EXR encoding.
//! - [`gltf`], [`obj`], [`vertex_colors`]: the writers.
//!
//! Every file of an export is written to a temporary name and renamed into place only when
//! all of them are ready, so a failed export leaves nothing behind.
//!
//! ```
//! use octex::{export, mesh, ChannelDesc, Octex, Surface};
//! let mesh = mesh::builtin("sphere").unwrap();
//! let tex = Octex::new(&Surface::new(&mesh), vec![ChannelDesc::color("diffuse", [1.0, 0.5, 0.25])]).unwrap();
//! let dir = tempfile::tempdir().unwrap();
//! let opts = export::ExportOptions { size: Some(64), padding: 2, ..Default::default() };
//! let report = export::export(&mesh, &tex, &dir.path().join("sphere.glb"), &opts).unwrap();
//! assert_eq!(report.files.len(), 1);
//! ```

pub mod atlas;
pub mod charts;
pub mod dilate;
mod files;
pub mod gltf;
pub mod images;
pub mod obj;
pub mod subdivide;
pub mod tangents;
pub mod texels;
pub mod vertex_colors;

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::tree::{ChannelType, Octex};
use crate::PackedOctex;

pub use atlas::{AtlasMesh, Primitive, PrimitiveSplit, TexSet, UvLayout};
pub use files::Staging;

/// The largest image side an export accepts (a 16384^2 RGBA8 image is already 1 GiB).
pub const MAX_EXPORT_SIZE: u32 = 16_384;
/// The smallest image side: below this, padding and MIP levels leave no room for charts.
pub const MIN_EXPORT_SIZE: u32 = 16;
/// Texels per edge of the octex's finest cell that the default image size aims for. A bake
/// of the exported file stops refining at cells of 1.5 texels ([`crate::bake`]), so with
/// texels a third of the finest cell its cells nest inside the octex's and each takes the
/// texels centred in it, which hold that cell's value: the round trip is exact wherever a
/// baked cell holds a texel centre.
pub const CELL_TEXELS: f32 = 3.0;
/// The least image side the default size picks (the size of a coarse octex's images).
pub const AUTO_MIN_SIZE: u32 = 2048;
/// The largest image side the default size picks (an explicit `size` may go to
/// [`MAX_EXPORT_SIZE`]): an 8192^2 image costs about 1 GiB of working memory per channel
/// during the bake.
pub const AUTO_MAX_SIZE: u32 = 8192;
/// Share of the image an automatic atlas's charts are assumed to cover when the default
/// size is estimated (uvunwrap packs the bunny to about 55%); a size that turns out too
/// coarse is doubled once.
const ATLAS_FILL_ESTIMATE: f32 = 0.5;

/// Where the texture coordinates of an export come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum UvSource {
    /// A new atlas: charts cut and packed by [`uvunwrap`], uniform texel density.
    Auto,
    /// The model's own texture coordinates (an error when it has none).
    Model,
}

/// How channels that are not 8-bit are written in an OBJ folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FloatFormat {
    /// 16-bit PNG (values clamped to 0..1).
    #[default]
    Png,
    /// OpenEXR (float32 for `f32` channels, half for 16-bit float colours).
    Exr,
}

/// The kind of file set an export writes, chosen from the output path.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum OutputKind {
    /// A binary glTF (`.glb`): one file with the images embedded.
    Glb,
    /// A text glTF (`.gltf`) with a `.bin` buffer and images beside it.
    Gltf,
    /// An OBJ + MTL + images in a folder (a path ending in `.obj`, or a folder).
    Obj,
    /// A PLY with vertex colours (`.ply`; implies vertex colours).
    Ply,
}

/// Settings of [`export`]. `Default` gives the command's defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportOptions {
    /// Side of every image, in texels ([`MIN_EXPORT_SIZE`]..=[`MAX_EXPORT_SIZE`]). `None`
    /// chooses it (see [`auto_size`]): the least power of two from [`AUTO_MIN_SIZE`] to
    /// [`AUTO_MAX_SIZE`] whose texels are at most 1/[`CELL_TEXELS`] of the octex's finest
    /// cell.
    pub size: Option<u32>,
    /// Texels of empty space around every chart of an automatic atlas (charts are at least
    /// twice this apart), and the least dilation beyond every chart. 8 keeps MIP levels
    /// down to 1/8 size free of other charts.
    pub padding: u32,
    /// Texture coordinates: `None` takes the model's own when it has them, else an atlas.
    pub uv: Option<UvSource>,
    /// The channels to export, by name; `None` exports all.
    pub channels: Option<Vec<String>>,
    /// Format of non-8-bit channels in an OBJ folder.
    pub float_format: FloatFormat,
    /// Vertex colours instead of images (glTF `COLOR_0`, or PLY `red green blue`).
    pub vertex_colors: bool,
    /// Split edges longer than this (model units) first, so that vertex colours (or a
    /// coarse model's atlas) keep the painted detail.
    pub subdivide_to: Option<f32>,
    /// Model-space height of a `height` value of 1 for the normal map; default 1% of the
    /// model's bounding-box diagonal (the renderer's bump scale).
    pub height_scale: Option<f32>,
    /// Export even when the octex was made for another mesh (fingerprints differ).
    pub force: bool,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions {
            size: None,
            padding: 8,
            uv: None,
            channels: None,
            float_format: FloatFormat::Png,
            vertex_colors: false,
            subdivide_to: None,
            height_scale: None,
            force: false,
        }
    }
}

/// What a channel becomes in the exported files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// The base colour (`base_color`, else `diffuse`, else the first colour channel).
    BaseColor,
    /// Roughness (`roughness`): glTF's metallicRoughness texture, green.
    Roughness,
    /// Metalness (`metallic`): glTF's metallicRoughness texture, blue.
    Metallic,
    /// Height (`height`, else `bump`): a tangent-space normal map in glTF, a bump map in OBJ.
    Height,
    /// Emission (`emission` or `emissive`): the emissive texture.
    Emission,
    /// Any other channel: its own image, named in the material's `extras`.
    Extra,
}

/// One channel chosen for export, with its role.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelPlan {
    /// The channel's name in the octex.
    pub name: String,
    /// Its index in the octex.
    pub index: usize,
    /// Its storage type.
    #[serde(rename = "type")]
    pub ty: ChannelType,
    /// What it becomes.
    pub role: Role,
}

/// Assigns roles to the octex's channels (see [`Role`]) and keeps those `wanted`.
///
/// # Errors
/// [`Error::InvalidParameter`] naming an unknown channel, listing the octex's channels.
pub fn plan_channels(tex: &Octex, wanted: Option<&[String]>) -> Result<Vec<ChannelPlan>> {
    let descs = tex.channels();
    if let Some(w) = wanted {
        if w.is_empty() {
            return Err(Error::InvalidParameter("no channels given to export".into()));
        }
        for name in w {
            if tex.channel_index(name).is_none() {
                let have: Vec<&str> = descs.iter().map(|d| d.name.as_str()).collect();
                return Err(Error::InvalidParameter(format!(
                    "unknown channel {name:?} (the octex has: {})",
                    have.join(", ")
                )));
            }
        }
    }
    let keep = |name: &str| wanted.is_none_or(|w| w.iter().any(|x| x == name));
    let mut plans: Vec<ChannelPlan> = descs
        .iter()
        .enumerate()
        .filter(|(_, d)| keep(&d.name))
        .map(|(i, d)| ChannelPlan { name: d.name.clone(), index: i, ty: d.ty, role: Role::Extra })
        .collect();
    let colour = |t: ChannelType| t.components() >= 3;
    let mut assign = |names: &[&str], role: Role, need_colour: Option<bool>| {
        for n in names {
            if let Some(p) = plans.iter_mut().find(|p| p.name == *n && p.role == Role::Extra) {
                if need_colour.is_none_or(|c| colour(p.ty) == c) {
                    p.role = role;
                    return;
                }
            }
        }
    };
    assign(&["base_color", "diffuse"], Role::BaseColor, Some(true));
    assign(&["roughness"], Role::Roughness, None);
    assign(&["metallic"], Role::Metallic, None);
    assign(&["height", "bump"], Role::Height, None);
    assign(&["emission", "emissive"], Role::Emission, Some(true));
    if !plans.iter().any(|p| p.role == Role::BaseColor) {
        if let Some(p) = plans.iter_mut().find(|p| p.role == Role::Extra && colour(p.ty)) {
            p.role = Role::BaseColor;
        }
    }
    Ok(plans)
}

/// A file an export wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WrittenFile {
    /// Its path.
    pub path: PathBuf,
    /// Its size in bytes.
    pub bytes: u64,
}

/// Seconds spent in each stage of an export.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Timings {
    /// Charts and packing (or reading the model's UVs), and subdivision.
    pub charts: f64,
    /// Tangents.
    pub tangents: f64,
    /// Rasterizing texels and looking the octex up (the bake pass).
    pub texels: f64,
    /// Dilation.
    pub dilate: f64,
    /// Encoding and writing files.
    pub write: f64,
    /// The whole export.
    pub total: f64,
}

/// What [`export`] did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportReport {
    /// The files written (final paths).
    pub files: Vec<WrittenFile>,
    /// What kind of file set.
    pub kind: OutputKind,
    /// Where the UVs came from (`None` for vertex colours).
    pub uv: Option<UvSource>,
    /// How the UVs lie in texture space (`None` for vertex colours).
    pub uv_layout: Option<UvLayout>,
    /// The channels exported and their roles.
    pub channels: Vec<ChannelPlan>,
    /// Charts of the automatic atlas (0 with the model's UVs or vertex colours).
    pub charts: usize,
    /// Texture sets (images per channel): one for an atlas, one per material (and UDIM tile)
    /// with the model's UVs.
    pub texture_sets: usize,
    /// Image width and height.
    pub image_size: [u32; 2],
    /// Texels inside the charts (looked up in the octex), over all texture sets.
    pub texels: u64,
    /// Mean texels per model unit (edge) over the surface.
    pub texels_per_unit: f64,
    /// Edge of the octex's finest cell (its deepest level), model units.
    pub finest_cell: f64,
    /// Texels per edge of the finest cell (`finest_cell * texels_per_unit`); the default
    /// size aims for at least [`CELL_TEXELS`].
    pub texels_per_cell: f64,
    /// Triangles and vertices of the exported mesh.
    pub triangles: usize,
    /// See `triangles`.
    pub vertices: usize,
    /// Texel lookups per second of the bake pass (all channels, over the bake pass's time).
    pub texels_per_second: f64,
    /// Time per stage.
    pub seconds: Timings,
    /// Non-fatal problems (values clamped to the range a file holds, and the like).
    pub warnings: Vec<String>,
}

/// Stages reported to a progress callback.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Cutting and packing charts.
    Charts,
    /// Baking texels (done/total count texel rows of all images).
    Texels,
    /// Encoding and writing files (done/total count files).
    Write,
}

/// A progress callback: the stage, work done and total work of that stage. It may be
/// called from worker threads (never concurrently with itself).
pub type Progress<'a> = &'a (dyn Fn(Stage, u64, u64) + Sync);

/// The kind of output a path asks for.
pub fn output_kind(path: &Path) -> OutputKind {
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("glb") => OutputKind::Glb,
        Some("gltf") => OutputKind::Gltf,
        Some("ply") => OutputKind::Ply,
        _ => OutputKind::Obj,
    }
}

/// Exports `mesh` textured by `tex` to `path`: `.glb`, `.gltf`, `.ply` (vertex colours),
/// or an OBJ folder (a path ending in `.obj`, or any other path: a folder, made if
/// missing, holding `NAME.obj`, `NAME.mtl` and the images).
///
/// # Errors
/// [`Error::InvalidParameter`] for bad options (a size outside
/// [`MIN_EXPORT_SIZE`]..=[`MAX_EXPORT_SIZE`], an unknown channel, `--uv model` on a model
/// without UVs, EXR asked for glTF), [`Error::MeshMismatch`] when the octex was made for
/// another mesh (unless `force`), [`Error::Limits`] when subdivision would make too many
/// triangles, [`Error::Io`] naming the file that could not be written. Nothing is left
/// behind on error.
pub fn export(mesh: &Mesh, tex: &Octex, path: &Path, opts: &ExportOptions) -> Result<ExportReport> {
    export_with_progress(mesh, tex, path, opts, &|_, _, _| {})
}

/// [`export`], reporting progress to `progress`.
///
/// # Errors
/// See [`export`].
pub fn export_with_progress(
    mesh: &Mesh,
    tex: &Octex,
    path: &Path,
    opts: &ExportOptions,
    progress: Progress<'_>,
) -> Result<ExportReport> {
    let start = Instant::now();
    let kind = output_kind(path);
    validate(mesh, tex, path, opts, &kind)?;
    let channels = plan_channels(tex, opts.channels.as_deref())?;
    let finest_cell = finest_cell(tex);
    let packed = tex.pack();
    let mut stage_time = Timings::default();
    let vertex_colors = opts.vertex_colors || kind == OutputKind::Ply;
    let (files, report_base) = if vertex_colors {
        let t = Instant::now();
        let mesh = match opts.subdivide_to {
            Some(edge) => subdivide::split_long_edges(mesh, edge)?,
            None => mesh.clone(),
        };
        stage_time.charts = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let colours = vertex_colors::vertex_values(&mesh, &packed, &channels);
        stage_time.texels = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let staging = vertex_colors::write(&mesh, &colours, &channels, path, &kind)?;
        let files = staging.commit()?;
        stage_time.write = t.elapsed().as_secs_f64();
        let base = Partial {
            uv: None,
            layout: None,
            charts: 0,
            sets: 0,
            image_size: [0, 0],
            texels: mesh.positions.len() as u64 * channels.len() as u64,
            texels_per_unit: 0.0,
            triangles: mesh.triangles.len(),
            vertices: mesh.positions.len(),
            warnings: Vec::new(),
        };
        (files, base)
    } else {
        export_images(mesh, &packed, finest_cell, path, opts, &kind, &channels, progress, &mut stage_time)?
    };
    stage_time.total = start.elapsed().as_secs_f64();
    let lookups = report_base.texels as f64;
    Ok(ExportReport {
        files,
        kind,
        uv: report_base.uv,
        uv_layout: report_base.layout,
        channels,
        charts: report_base.charts,
        texture_sets: report_base.sets,
        image_size: report_base.image_size,
        texels: report_base.texels,
        texels_per_unit: report_base.texels_per_unit,
        finest_cell: finest_cell as f64,
        texels_per_cell: finest_cell as f64 * report_base.texels_per_unit,
        triangles: report_base.triangles,
        vertices: report_base.vertices,
        texels_per_second: lookups / stage_time.texels.max(1e-9),
        seconds: stage_time,
        warnings: report_base.warnings,
    })
}

/// The parts of a report the image path fills in.
struct Partial {
    uv: Option<UvSource>,
    layout: Option<UvLayout>,
    charts: usize,
    sets: usize,
    image_size: [u32; 2],
    texels: u64,
    texels_per_unit: f64,
    triangles: usize,
    vertices: usize,
    warnings: Vec<String>,
}

/// Edge of `tex`'s finest cell: the cell size of its deepest level.
pub fn finest_cell(tex: &Octex) -> f32 {
    let depth = tex.stats().max_depth.min(31);
    tex.root_cell().extent().max_element() / (1u64 << depth) as f32
}

/// The default image side for texels of at most `finest_cell / CELL_TEXELS`, given the
/// texels per model unit that a `size`-texel image gets, `density(size)`: the least power
/// of two in [`AUTO_MIN_SIZE`]..=[`AUTO_MAX_SIZE`] that reaches it, else the largest.
pub fn auto_size(finest_cell: f32, density: impl Fn(u32) -> f32) -> u32 {
    let want = CELL_TEXELS / finest_cell.max(f32::MIN_POSITIVE);
    let mut size = AUTO_MIN_SIZE;
    while size < AUTO_MAX_SIZE && density(size) < want {
        size *= 2;
    }
    size
}

/// Texels per model unit of an image side of 1 with `mesh`'s own UVs (the density scales
/// with the side): the square root of UV area over surface area.
fn model_density(mesh: &Mesh) -> f32 {
    let Some(uvs) = mesh.uvs.as_deref() else { return 0.0 };
    let (mut uv_area, mut area) = (0.0f64, 0.0f64);
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let [a, b, c] = tri.map(|i| uvs[i as usize]);
        uv_area += 0.5 * (b - a).perp_dot(c - a).abs() as f64;
        let [p, q, r] = mesh.triangle(t);
        area += 0.5 * (q - p).cross(r - p).length() as f64;
    }
    if area > 0.0 {
        (uv_area / area).sqrt() as f32
    } else {
        0.0
    }
}

fn validate(mesh: &Mesh, tex: &Octex, path: &Path, opts: &ExportOptions, kind: &OutputKind) -> Result<()> {
    if let Some(size) = opts.size {
        if !(MIN_EXPORT_SIZE..=MAX_EXPORT_SIZE).contains(&size) {
            return Err(Error::InvalidParameter(format!(
                "image size {size} is outside {MIN_EXPORT_SIZE}..={MAX_EXPORT_SIZE}"
            )));
        }
    }
    let least = opts.size.unwrap_or(AUTO_MIN_SIZE);
    if opts.padding > least / 4 {
        return Err(Error::InvalidParameter(format!(
            "padding {} leaves no room for charts in a {least}-texel image (at most {})",
            opts.padding,
            least / 4
        )));
    }
    if let Some(e) = opts.subdivide_to {
        if !(e.is_finite() && e > 0.0) {
            return Err(Error::InvalidParameter(format!("subdivide-to {e}: must be a positive length")));
        }
    }
    if let Some(h) = opts.height_scale {
        if !h.is_finite() {
            return Err(Error::InvalidParameter(format!("height scale {h}: must be finite")));
        }
    }
    if opts.float_format == FloatFormat::Exr && matches!(kind, OutputKind::Glb | OutputKind::Gltf) {
        return Err(Error::InvalidParameter(format!(
            "{}: glTF images are PNG or JPEG; EXR is for OBJ folders",
            path.display()
        )));
    }
    let vertex_colors = opts.vertex_colors || *kind == OutputKind::Ply;
    if !vertex_colors && opts.uv == Some(UvSource::Model) && mesh.uvs.is_none() {
        return Err(Error::InvalidParameter(format!(
            "{}: the model has no texture coordinates for --uv model (use --uv auto)",
            if mesh.name.is_empty() { "model" } else { &mesh.name }
        )));
    }
    if mesh.triangles.is_empty() {
        return Err(Error::InvalidParameter("the model has no triangles".into()));
    }
    if !opts.force && tex.mesh_fingerprint() != mesh.fingerprint() {
        return Err(Error::MeshMismatch { expected: tex.mesh_fingerprint(), found: mesh.fingerprint() });
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn export_images(
    mesh: &Mesh,
    packed: &PackedOctex,
    finest_cell: f32,
    path: &Path,
    opts: &ExportOptions,
    kind: &OutputKind,
    channels: &[ChannelPlan],
    progress: Progress<'_>,
    time: &mut Timings,
) -> Result<(Vec<WrittenFile>, Partial)> {
    let uv = opts.uv.unwrap_or(if mesh.uvs.is_some() { UvSource::Model } else { UvSource::Auto });
    let t = Instant::now();
    progress(Stage::Charts, 0, 1);
    let mut atlas = match (uv, opts.size) {
        (UvSource::Auto, Some(size)) => atlas::auto_atlas(mesh, size, opts.padding)?,
        (UvSource::Auto, None) => {
            // Estimate the side from the surface area, pack, and double once if the charts
            // packed less densely than estimated.
            let per_side = (ATLAS_FILL_ESTIMATE / mesh.area().max(f32::MIN_POSITIVE)).sqrt();
            let size = auto_size(finest_cell, |s| s as f32 * per_side);
            let atlas = atlas::auto_atlas(mesh, size, opts.padding)?;
            if size < AUTO_MAX_SIZE && atlas.texels_per_unit * finest_cell < CELL_TEXELS {
                atlas::auto_atlas(mesh, size * 2, opts.padding)?
            } else {
                atlas
            }
        }
        (UvSource::Model, size) => {
            let density = model_density(mesh);
            atlas::model_atlas(mesh, size.unwrap_or_else(|| auto_size(finest_cell, |s| s as f32 * density)))?
        }
    };
    if let Some(edge) = opts.subdivide_to {
        atlas.mesh = subdivide::split_long_edges(&atlas.mesh, edge)?;
        atlas.refresh_triangle_sets();
    }
    progress(Stage::Charts, 1, 1);
    time.charts = t.elapsed().as_secs_f64();

    let gltf_like = matches!(kind, OutputKind::Glb | OutputKind::Gltf);
    let height = channels.iter().find(|c| c.role == Role::Height);
    let t = Instant::now();
    // The normal map needs tangents; they are computed on the primitives as written.
    let split = if gltf_like { atlas::PrimitiveSplit::PerSet } else { atlas::PrimitiveSplit::PerGroup };
    let mut prims = atlas::build_primitives(&atlas, split);
    if gltf_like && height.is_some() {
        for p in &mut prims {
            tangents::add_tangents(p);
        }
    }
    time.tangents = t.elapsed().as_secs_f64();

    let height_scale = opts.height_scale.unwrap_or(0.01 * mesh.bounds().extent().length());
    let ctx = texels::BakeContext { packed, atlas: &atlas, prims: &prims, height_scale, finest_cell };
    let target = if gltf_like { texels::Target::Gltf } else { texels::Target::Obj(opts.float_format) };
    let mut baked = texels::bake_all(&ctx, channels, target, opts.padding, progress, time)?;
    let per_cell = baked.texels_per_unit * finest_cell as f64;
    if opts.size.is_none() && per_cell < CELL_TEXELS as f64 {
        baked.warnings.push(format!(
            "texels are {:.2} to the edge of the octex's finest cell, fewer than {CELL_TEXELS} even at \
             {AUTO_MAX_SIZE}x{AUTO_MAX_SIZE}: fine paint is blurred (a larger --size holds it)",
            per_cell
        ));
    }

    let t = Instant::now();
    let name = output_stem(path, mesh);
    let staging = match kind {
        OutputKind::Glb | OutputKind::Gltf => {
            gltf::write(path, &name, kind, &atlas, &prims, &baked, channels, height_scale, progress)?
        }
        _ => obj::write(path, &name, &atlas, &prims, &baked, channels, opts.float_format, height_scale, progress)?,
    };
    let files = staging.commit()?;
    time.write += t.elapsed().as_secs_f64();
    let partial = Partial {
        uv: Some(uv),
        layout: Some(atlas.layout),
        charts: atlas.charts,
        sets: atlas.sets.len(),
        image_size: [atlas.width, atlas.height],
        texels: baked.lookups,
        texels_per_unit: baked.texels_per_unit,
        triangles: prims.iter().map(|p| p.indices.len() / 3).sum(),
        vertices: prims.iter().map(|p| p.positions.len()).sum(),
        warnings: baked.warnings,
    };
    Ok((files, partial))
}

/// The base name of exported files: the output's stem, or the model's name for a folder.
pub(crate) fn output_stem(path: &Path, mesh: &Mesh) -> String {
    let from_mesh = || if mesh.name.is_empty() { "model".to_string() } else { sanitize(&mesh.name) };
    match output_kind(path) {
        OutputKind::Obj if !path.extension().is_some_and(|e| e.eq_ignore_ascii_case("obj")) => from_mesh(),
        _ => path.file_stem().map(|s| sanitize(&s.to_string_lossy())).unwrap_or_else(from_mesh),
    }
}

/// A file-name-safe version of `s` (letters, digits, `-`, `_`, `.`).
pub(crate) fn sanitize(s: &str) -> String {
    let t: String =
        s.chars().map(|c| if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') { c } else { '_' }).collect();
    if t.is_empty() {
        "model".into()
    } else {
        t
    }
}

#[cfg(test)]
mod tests;
