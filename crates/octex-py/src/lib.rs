//! The Python module `octex` (its native part, `octex._octex`): thin wrappers over the
//! `octex` core and `octex-render`. No logic lives here: every check, default and message is
//! the core's, reached through the same functions the `octex` command calls, so a script and
//! the CLI give the same numbers, files and errors. Heavy calls release the GIL.

use std::path::PathBuf;
use std::sync::Arc;

use numpy::{PyArray1, PyArrayMethods};
use octex::bake::{bake_with_report, BakeOptions};
use octex::Texture2D;
use octex_render::{render as render_frame, OctexTexturing, RenderMesh, RenderOptions};
use pyo3::prelude::*;

mod arrays;
mod errors;
mod mesh;
mod paint;
mod texture;

use errors::IntoPy;
use mesh::Mesh;
use paint::{Camera, PaintReport, Stroke};
use texture::Octex;

/// Renders ``mesh`` textured with ``octex`` through ``camera`` with the software renderer of
/// ``octex render --octex`` (filtered lookups at the reference pose, ``spp`` stratified
/// samples per pixel, the same lighting and default bump scale). ``camera=None`` takes the
/// camera ``octex render`` frames the model with (1024 x 768). ``filter`` is ``"smooth"``
/// (the default, as ``octex render``'s: values interpolated between neighbouring cells) or
/// ``"box"`` (each cell's own filtered sample).
///
/// Returns uint8 (H, W, 4): RGB exactly the pixels of the PNG ``octex render`` writes (sRGB,
/// over its background), A the pixel's coverage by the model.
///
/// Raises ``ParameterError`` for a bad camera, ``spp`` (1..=256) or ``filter``, ``MeshMismatchError``
/// when the octex was made for another mesh.
#[pyfunction]
#[pyo3(signature = (mesh, octex, camera=None, spp=4, filter="smooth"))]
fn render<'py>(
    py: Python<'py>,
    mesh: &Mesh,
    octex: &Octex,
    camera: Option<&Camera>,
    spp: u32,
    filter: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let camera = camera.map(|c| c.camera);
    let filter: octex::Filter = filter.parse().py_err()?;
    let (w, h, rgba) = py
        .detach(|| {
            let packed = {
                let st = octex.read();
                octex::io::check_mesh(&st.tex, &mesh.mesh)?;
                st.packed()
            };
            let rm = RenderMesh::from_mesh(&mesh.mesh)?;
            let camera = camera.unwrap_or_else(|| octex_render::camera::frame_bounds(&rm.bounds(), 1024, 768));
            let opts = RenderOptions { spp, bump_scale: rm.default_bump_scale(), ..Default::default() };
            let (frame, _) = render_frame(&rm, &camera, &OctexTexturing::new(&packed).with_filter(filter), &opts)?;
            Ok((frame.width as usize, frame.height as usize, frame.to_srgba8()))
        })
        .py_err()?;
    Ok(PyArray1::from_vec(py, rgba).reshape([h, w, 4])?.into_any())
}

/// Bakes a UV-textured mesh into an octex of matching detail, as ``octex bake`` does: one
/// 8-bit ``diffuse`` channel, cells refined until they match the texels or the texels they
/// cover agree within ``epsilon`` (0..1 per component; 0 = exactly), then until the texels
/// centred in each leaf spread at most ``texel_tolerance`` 1/255 steps (default 12, as
/// ``octex bake --texel-tolerance``; ``None``: the paper's resolution-matched bake;
/// ``exact_texels``: 2, every texel centre reads its own texel).
///
/// ``texture`` is an image file for a mesh whose file names none (PLY, OFF, STL, built-ins);
/// the mesh needs texture coordinates then. A mesh with no texture bakes its material colours.
///
/// Raises ``ImageError`` for an unreadable image, ``ParameterError`` for a mesh without
/// texture coordinates, a bad ``epsilon`` or ``texel_tolerance`` (0..255).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (mesh, texture=None, epsilon=0.0, max_depth=None, max_nodes=None, exact_texels=false, texel_tolerance=Some(octex::bake::DEFAULT_TEXEL_TOLERANCE * 255.0)))]
fn bake(
    py: Python<'_>,
    mesh: &Mesh,
    texture: Option<PathBuf>,
    epsilon: f32,
    max_depth: Option<u8>,
    max_nodes: Option<usize>,
    exact_texels: bool,
    texel_tolerance: Option<f32>,
) -> PyResult<Octex> {
    let tex = py
        .detach(|| {
            let texel_tolerance = match exact_texels {
                true => Some(octex::bake::EXACT_TEXEL_TOLERANCE),
                false => texel_tolerance.map(|t| t / 255.0),
            };
            let mut opts = BakeOptions { epsilon, texel_tolerance, ..BakeOptions::default() };
            if let Some(d) = max_depth {
                opts.limits.max_depth = d.min(octex::tree::MAX_DEPTH);
            }
            if let Some(n) = max_nodes {
                opts.limits.max_nodes = n;
            }
            match texture {
                Some(path) => {
                    let image = Texture2D::load(&path)?;
                    let mut m = (*mesh.mesh).clone();
                    m.set_texture(Arc::new(image), Some(path))?;
                    bake_with_report(&m, &opts)
                }
                None => bake_with_report(&mesh.mesh, &opts),
            }
        })
        .py_err()?;
    Ok(Octex::wrap(tex.0, None))
}

/// Exports ``mesh`` textured by ``octex`` to the UV-textured files other tools read, as
/// ``octex export`` does (the same library call, defaults and files): ``path`` ending in
/// ``.glb`` or ``.gltf`` writes glTF 2.0 (base colour, metallicRoughness, a normal map from
/// ``height``, emission; other channels as extra images), ``.ply`` vertex colours, and any
/// other path an OBJ folder (OBJ + MTL + one image per channel).
///
/// ``size`` is the side of every image (16..=16384; ``None``: as ``octex export`` picks it,
/// the least power of two from 2048 to 8192 whose texels are a third of the octex's finest
/// cell), ``padding`` the texels of dilation
/// beyond every chart, ``uv`` ``"auto"`` (a new atlas) or ``"model"`` (the mesh's own UVs,
/// UDIM tiles past the unit square; ``None``: the mesh's own when it has them),
/// ``channels`` the channel names to export (``None``: all), ``format`` ``"png"`` or
/// ``"exr"`` for non-8-bit channels of an OBJ folder, ``vertex_colors`` vertex colours
/// instead of images, ``subdivide_to`` a longest edge (model units) to split to first,
/// ``height_scale`` the model-space height of a height of 1 (default 1% of the diagonal).
///
/// Returns the dict ``octex export --json`` prints: files and sizes, kind, uv source and
/// layout, channels and roles, charts, texture sets, image size, texels, texels per unit,
/// triangles, vertices, texels per second, seconds per stage, warnings. Nothing is left
/// behind on error.
///
/// Raises ``ParameterError`` for a bad option (an unknown channel, a size out of range,
/// ``uv="model"`` on a mesh without UVs, EXR for glTF), ``MeshMismatchError`` when the
/// octex was made for another mesh (unless ``force``), ``LimitError`` when subdivision
/// would make too many triangles, ``IoError`` when a file cannot be written.
#[pyfunction]
#[pyo3(signature = (mesh, octex, path, size=None, padding=8, uv=None, channels=None, format="png",
    vertex_colors=false, subdivide_to=None, height_scale=None, force=false))]
#[allow(clippy::too_many_arguments)]
fn export<'py>(
    py: Python<'py>,
    mesh: &Mesh,
    octex: &Octex,
    path: PathBuf,
    size: Option<u32>,
    padding: u32,
    uv: Option<&str>,
    channels: Option<Vec<String>>,
    format: &str,
    vertex_colors: bool,
    subdivide_to: Option<f32>,
    height_scale: Option<f32>,
    force: bool,
) -> PyResult<Bound<'py, PyAny>> {
    use octex::export::{ExportOptions, FloatFormat, UvSource};
    let uv = match uv {
        None => None,
        Some("auto") => Some(UvSource::Auto),
        Some("model") => Some(UvSource::Model),
        Some(other) => return Err(errors::param(format!("uv {other:?}: must be \"auto\" or \"model\""))),
    };
    let float_format = match format {
        "png" => FloatFormat::Png,
        "exr" => FloatFormat::Exr,
        other => return Err(errors::param(format!("format {other:?}: must be \"png\" or \"exr\""))),
    };
    let opts =
        ExportOptions { size, padding, uv, channels, float_format, vertex_colors, subdivide_to, height_scale, force };
    let report = py.detach(|| octex::export::export(&mesh.mesh, &octex.read().tex, &path, &opts)).py_err()?;
    let text = serde_json::to_string(&report).map_err(|e| errors::Error::new_err(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// Sets the memory budget in bytes for the whole process (default 2 GiB, as the CLI's
/// ``--max-memory``): loading, painting, baking past it raise ``OutOfMemoryError`` (also a
/// ``MemoryError``) before allocating. ``None``: no budget.
#[pyfunction]
#[pyo3(signature = (nbytes))]
fn set_max_memory(nbytes: Option<u64>) -> PyResult<()> {
    if nbytes == Some(0) {
        return Err(errors::param("set_max_memory: the budget must be at least 1 byte"));
    }
    octex::memory::set_max_memory(nbytes.unwrap_or(u64::MAX));
    Ok(())
}

/// The memory budget in bytes (see ``set_max_memory``).
#[pyfunction]
fn max_memory() -> u64 {
    octex::memory::max_memory()
}

/// The native module; `octex/__init__.py` re-exports it.
#[pymodule]
fn _octex(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    m.add_class::<Mesh>()?;
    m.add_class::<Octex>()?;
    m.add_class::<Camera>()?;
    m.add_class::<Stroke>()?;
    m.add_class::<PaintReport>()?;
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(bake, m)?)?;
    m.add_function(wrap_pyfunction!(export, m)?)?;
    m.add_function(wrap_pyfunction!(set_max_memory, m)?)?;
    m.add_function(wrap_pyfunction!(max_memory, m)?)?;
    Ok(())
}
