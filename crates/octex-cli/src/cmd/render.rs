//! `octex render`: draws a model with its octex, its UV textures (the 2D baseline) or its
//! material colours, optionally deformed, subdivided and animated.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use octex_render::{
    deform, render, subdivide, BaseColor, Camera, CellView, Deformer, OctexTexturing, RenderMesh, RenderOptions,
    RenderStats, Scheme, Texturing, UvTextures,
};

/// Subdivision scheme names on the command line.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum SchemeArg {
    /// Catmull-Clark (quads and polygons).
    Cc,
    /// Loop (triangles).
    Loop,
}

/// Filter names on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FilterArg {
    /// Trilinear between neighbouring cells' samples, blended between levels: continuous
    /// across cell faces.
    Smooth,
    /// The cell's own filtered sample at two levels, blended (the paper's): cell edges show
    /// when magnified.
    Box,
}

impl From<FilterArg> for octex::Filter {
    fn from(f: FilterArg) -> octex::Filter {
        match f {
            FilterArg::Smooth => octex::Filter::Smooth,
            FilterArg::Box => octex::Filter::Box,
        }
    }
}

/// Arguments of `octex render`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The model: `builtin:NAME` or a mesh file (obj, ply, stl, off, gltf, glb).
    pub model: String,
    /// The image to write: `.png` (8-bit sRGB) or `.exr` (linear float). With `--frames`,
    /// a run of `#` (or `{frame}`) becomes the frame number; without one, `_NNNN` is added
    /// before the extension.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Texture the model with this octex (filtered lookups at the reference pose).
    #[arg(long, conflicts_with = "uv")]
    pub octex: Option<PathBuf>,
    /// How --octex lookups filter: `smooth` interpolates between neighbouring cells (no cell
    /// edges when magnified), `box` reads each cell's own sample (the paper's filtering).
    #[arg(long, value_enum, default_value_t = FilterArg::Smooth)]
    pub filter: FilterArg,
    /// Texture the model with its own UV textures (mipmapped, trilinear: the 2D baseline).
    #[arg(long)]
    pub uv: bool,
    /// Camera JSON (the camera object of paint scripts, or a paint script: its first view's
    /// camera); default: one that frames the model.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Image size WIDTHxHEIGHT (overrides the camera's); default 1024x768. Each side at most
    /// 16384, and at most 8192x8192 pixels in all.
    #[arg(long, value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Samples per pixel (stratified).
    #[arg(long, default_value_t = 4)]
    pub spp: u32,
    /// Deformer `bend:DEG[:x|y|z]` or `twist:DEG[:x|y|z]`; repeat to compose.
    #[arg(long = "deform")]
    pub deform: Vec<String>,
    /// Pose a glTF model's animation (morph targets, skins) at this time in seconds; with
    /// `--frames`, frame F is posed at F / --fps.
    #[arg(long)]
    pub time: Option<f32>,
    /// Frames per second of `--frames` for glTF animation.
    #[arg(long, default_value_t = 24.0)]
    pub fps: f32,
    /// Subdivision levels applied at render time.
    #[arg(long, default_value_t = 0)]
    pub subdivide: u32,
    /// Subdivision scheme; default Catmull-Clark for models with polygons, Loop otherwise.
    #[arg(long, value_enum)]
    pub scheme: Option<SchemeArg>,
    /// Render frames START..END (both included); deformers ramp from 0 at START to their
    /// full angle at END.
    #[arg(long, allow_hyphen_values = true)]
    pub frames: Option<String>,
    /// Print one JSON object of statistics (time, samples, lookups) on stdout.
    /// `seconds_in_lookups` is sampled: one shading evaluation in 16 is timed, the clock's own
    /// cost (`clock_pair_ns`, measured at start) taken off, and the sum scaled by 16.
    #[arg(long)]
    pub stats: bool,
    /// Draw the octex's leaf cells instead of its colours (paper figure 7); needs --octex.
    #[arg(long, requires = "octex")]
    pub cells: bool,
    /// With --cells: draw no cell deeper than this (the tree as it stood coarser).
    #[arg(long, requires = "cells")]
    pub cell_depth: Option<u8>,
    /// Model-space height of a `height` (or `bump`) value of 1: the octex's height channel
    /// displaces the surface along its reference normal by value x this, for bump mapping.
    /// Default 1% of the model's diagonal.
    #[arg(long)]
    pub bump_scale: Option<f32>,
    /// Apply the octex even if it was made for another mesh.
    #[arg(long)]
    pub force: bool,
}

/// Most frames one `--frames` range renders.
pub const MAX_FRAMES: i64 = 100_000;

/// Most pixels in one image (width x height): 8192 x 8192. The renderer keeps about 20 bytes
/// per pixel, so this bounds a frame's buffers to about 1.3 GB; larger images are refused
/// before anything is allocated.
pub const MAX_RENDER_PIXELS: u64 = 8192 * 8192;

/// Bytes the renderer's buffers take per pixel of an image, at most (colour 12, coverage 4,
/// the 8-bit image written 4, and the tiles' own colour and coverage while they are merged):
/// checked against the memory budget before rendering.
const RENDER_BYTES_PER_PIXEL: u64 = 36;

/// Farthest an eye or target may lie from the origin (the core's limit, checked here too so
/// that the message names the camera file).
use octex::paint::camera::MAX_CAMERA_COORD;

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("size `{s}`: expected WIDTHxHEIGHT"))?;
    let w: u32 = w.trim().parse().map_err(|_| format!("size `{s}`: bad width"))?;
    let h: u32 = h.trim().parse().map_err(|_| format!("size `{s}`: bad height"))?;
    if w == 0 || h == 0 || w > octex_render::camera::MAX_IMAGE_SIDE || h > octex_render::camera::MAX_IMAGE_SIDE {
        return Err(format!("size `{s}`: each side must be 1..={}", octex_render::camera::MAX_IMAGE_SIDE));
    }
    if w as u64 * h as u64 > MAX_RENDER_PIXELS {
        return Err(format!("size `{s}`: at most {MAX_RENDER_PIXELS} pixels (8192x8192) in one image"));
    }
    Ok((w, h))
}

/// Parses `START..END` or `START..=END` (both included).
fn parse_frames(s: &str) -> anyhow::Result<(i64, i64)> {
    let (a, b) = s.split_once("..").with_context(|| format!("--frames `{s}`: expected START..END"))?;
    let b = b.strip_prefix('=').unwrap_or(b);
    let a: i64 = a.trim().parse().with_context(|| format!("--frames `{s}`: bad start"))?;
    let b: i64 = b.trim().parse().with_context(|| format!("--frames `{s}`: bad end"))?;
    if b < a {
        bail!("--frames `{s}`: end before start");
    }
    // In i128: the extremes of i64 would overflow the difference.
    if (b as i128) - (a as i128) >= MAX_FRAMES as i128 {
        bail!("--frames `{s}`: at most {MAX_FRAMES} frames");
    }
    Ok((a, b))
}

/// The output path of `frame`: `#` runs or `{frame}` replaced, else `_NNNN` before the
/// extension.
fn frame_path(pattern: &Path, frame: i64) -> PathBuf {
    let s = pattern.to_string_lossy();
    if s.contains("{frame}") {
        return PathBuf::from(s.replace("{frame}", &format!("{frame:04}")));
    }
    if let Some(start) = s.rfind('#') {
        let mut begin = start;
        while begin > 0 && s.as_bytes()[begin - 1] == b'#' {
            begin -= 1;
        }
        let width = start + 1 - begin;
        return PathBuf::from(format!("{}{:0width$}{}", &s[..begin], frame, &s[start + 1..]));
    }
    let stem = pattern.file_stem().map(|x| x.to_string_lossy().into_owned()).unwrap_or_default();
    let name = match pattern.extension() {
        Some(e) => format!("{stem}_{frame:04}.{}", e.to_string_lossy()),
        None => format!("{stem}_{frame:04}"),
    };
    pattern.with_file_name(name)
}

fn read_camera(path: &Path) -> anyhow::Result<Camera> {
    let text = super::files::read_text_bounded(path, super::files::MAX_JSON_BYTES)?;
    let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    // A bare camera object, an object holding one under "camera" (a paint script view), or a
    // paint script (its first view's camera: render what was painted, as it was seen).
    let first_view = v.get("views").and_then(|views| views.get(0)).and_then(|view| view.get("camera")).cloned();
    let obj = v.get("camera").cloned().or(first_view).unwrap_or(v);
    let cam: Camera = serde_json::from_value(obj).with_context(|| format!("{}: camera", path.display()))?;
    for (name, p) in [("eye", cam.eye), ("target", cam.target)] {
        let far = p.abs().max_element();
        if far.is_finite() && far > MAX_CAMERA_COORD {
            bail!(
                "{}: camera.{name}: {far:e} from the origin, too far (at most {MAX_CAMERA_COORD:e} model units)",
                path.display()
            );
        }
    }
    Ok(cam)
}

/// Runs `octex render`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let ext = args.output.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
    if !matches!(ext.as_deref(), Some("png" | "exr")) {
        bail!("{}: the output must end in .png or .exr", args.output.display());
    }
    if args.spp == 0 || args.spp > octex_render::raster::MAX_SPP {
        bail!("--spp {}: must be 1..={}", args.spp, octex_render::raster::MAX_SPP);
    }
    let mesh = super::load_model(&args.model)?;
    if mesh.triangles.is_empty() {
        bail!("{}: the model has no triangles", args.model);
    }
    let deformers: Vec<Deformer> =
        args.deform.iter().map(|d| d.parse::<Deformer>()).collect::<Result<_, _>>().context("--deform")?;
    let frames = match &args.frames {
        Some(f) => Some(parse_frames(f)?),
        None => None,
    };
    let base = RenderMesh::from_mesh(&mesh).with_context(|| args.model.clone())?;
    let scheme = match args.scheme {
        Some(SchemeArg::Cc) => Scheme::CatmullClark,
        Some(SchemeArg::Loop) => Scheme::Loop,
        None => Scheme::for_mesh(&base),
    };
    // glTF animation time of a frame: `--time` for a single image, frame / fps in a sequence.
    let anim = mesh.animation.as_ref();
    if args.time.is_some() && anim.is_none() {
        bail!("--time: {} has no animation (glTF morph targets or skins)", args.model);
    }
    if let Some(t) = args.time.filter(|t| !t.is_finite()) {
        bail!("--time {t}: must be a finite number");
    }
    if !(args.fps > 0.0 && args.fps.is_finite()) {
        bail!("--fps {}: must be a positive number", args.fps);
    }
    let anim_time = |frame: Option<i64>| -> Option<f32> {
        anim?;
        match frame {
            Some(f) => Some(f as f32 / args.fps),
            None => args.time,
        }
    };
    // The posed mesh for a deformer amount t in [0, 1] and an animation time.
    let pose = |t: f32, time: Option<f32>| -> anyhow::Result<RenderMesh> {
        let mut m = match time {
            Some(s) => base.posed(&mesh, s),
            None => base.clone(),
        };
        let ds: Vec<Deformer> = deformers.iter().map(|d| d.scaled(t)).collect();
        deform(&mut m, &ds);
        subdivide(&m, scheme, args.subdivide).context("--subdivide")
    };

    let mut camera = match &args.camera {
        Some(p) => read_camera(p)?,
        None => {
            // Frame the rest pose and the fully deformed pose together, so an animation keeps
            // one camera.
            let mut b = base.bounds();
            if let Some(a) = anim {
                // Frame every pose the animation reaches (sampled), so the camera holds still.
                for k in 0..=16 {
                    b = b.union(&base.posed(&mesh, a.duration() * k as f32 / 16.0).bounds());
                }
            }
            if !deformers.is_empty() {
                let mut m = base.clone();
                deform(&mut m, &deformers);
                b = b.union(&m.bounds());
            }
            let (w, h) = args.size.unwrap_or((1024, 768));
            octex_render::camera::frame_bounds(&b, w, h)
        }
    };
    if let Some((w, h)) = args.size {
        camera.width = w;
        camera.height = h;
    }
    if camera.width as u64 * camera.height as u64 > MAX_RENDER_PIXELS {
        bail!(
            "camera: {}x{} is more than {MAX_RENDER_PIXELS} pixels (8192x8192) in one image",
            camera.width,
            camera.height
        );
    }
    octex::memory::check(
        &format!("render: the image buffers of {}x{}", camera.width, camera.height),
        camera.width as u64 * camera.height as u64 * RENDER_BYTES_PER_PIXEL,
    )?;
    camera.validate().map_err(anyhow::Error::from).context(match &args.camera {
        Some(p) => p.display().to_string(),
        None => "camera".to_string(),
    })?;

    let mut tree = match &args.octex {
        Some(p) => Some(super::load_otx_for(p, &mesh, args.force)?),
        None => None,
    };
    // Filtered samples weigh normal-tagged samples by the surface each stands for, which a
    // file does not store.
    if let Some(t) = tree.as_mut().filter(|t| t.has_unknown_sample_areas()) {
        t.update_sample_areas(&octex::Surface::new(&mesh));
    }
    let packed = tree.as_ref().filter(|_| !args.cells).map(|t| t.pack());
    let uv_tex = UvTextures::new(&mesh.materials);
    if args.uv && (mesh.uvs.is_none() || !uv_tex.has_textures()) {
        bail!("--uv: {} has no UV-mapped texture", args.model);
    }
    let base_color = BaseColor::new(&mesh.materials);
    let octex_tex = packed.as_ref().map(|p| OctexTexturing::new(p).with_filter(args.filter.into()));
    let cells = tree.as_ref().filter(|_| args.cells).map(|t| {
        let v = CellView::new(t);
        match args.cell_depth {
            Some(d) => v.with_max_depth(d),
            None => v,
        }
    });
    let (texturing, mode): (&dyn Texturing, &str) = if let Some(c) = &cells {
        (c, "cells")
    } else if let Some(o) = &octex_tex {
        (o, "octex")
    } else if args.uv {
        (&uv_tex, "uv")
    } else {
        (&base_color, "base")
    };
    if let Some(bs) = args.bump_scale {
        if !bs.is_finite() {
            bail!("--bump-scale {bs}: must be a finite number");
        }
    }
    let opts = RenderOptions {
        spp: args.spp,
        bump_scale: args.bump_scale.unwrap_or_else(|| base.default_bump_scale()),
        ..Default::default()
    };

    let frame_list: Vec<(i64, f32)> = match frames {
        None => vec![(0, 1.0)],
        Some((a, b)) => (a..=b).map(|f| (f, if b == a { 1.0 } else { (f - a) as f32 / (b - a) as f32 })).collect(),
    };
    let bar = if frame_list.len() > 1 {
        let pb = indicatif::ProgressBar::new(frame_list.len() as u64);
        pb.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} frames, {elapsed} elapsed, ETA {eta}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(pb)
    } else {
        None
    };
    let t0 = Instant::now();
    let mut total = RenderStats::default();
    for &(f, t) in &frame_list {
        let m = pose(t, anim_time(frames.map(|_| f)))?;
        let (img, st) = render(&m, &camera, texturing, &opts)?;
        let out = if frames.is_some() { frame_path(&args.output, f) } else { args.output.clone() };
        img.save(&super::files::resolve_output(&out)?)?;
        total.samples += st.samples;
        total.texture_lookups += st.texture_lookups;
        total.seconds_in_lookups += st.seconds_in_lookups;
        total.seconds_shading += st.seconds_shading;
        total.seconds += st.seconds;
        total.triangles = st.triangles;
        total.timing_stride = st.timing_stride;
        total.clock_pair_ns = st.clock_pair_ns;
        total.threads = st.threads;
        if let Some(pb) = &bar {
            pb.inc(1);
        }
    }
    if let Some(pb) = bar {
        pb.finish_and_clear();
    }
    if args.stats {
        let cores = total.threads.max(1) as f64;
        let sps = total.samples as f64 / total.seconds.max(1e-9);
        let mut j = serde_json::json!({
            "seconds": total.seconds,
            "wall_seconds": t0.elapsed().as_secs_f64(),
            "samples": total.samples,
            "texture_lookups": total.texture_lookups,
            "seconds_in_lookups": total.seconds_in_lookups,
            "seconds_shading": total.seconds_shading,
            "lookup_timing": format!(
                "sampled: 1 shading evaluation in {} timed with a clock pair, less the pair's own \
                 {:.1} ns (measured at start), scaled by {}; summed over threads",
                total.timing_stride, total.clock_pair_ns, total.timing_stride
            ),
            "timing_stride": total.timing_stride,
            "clock_pair_ns": total.clock_pair_ns,
            "samples_per_second": sps,
            "samples_per_second_per_core": sps / cores,
            "threads": total.threads,
            "triangles": total.triangles,
            "frames": frame_list.len(),
            "width": camera.width,
            "height": camera.height,
            "spp": args.spp,
            "mode": mode,
        });
        if octex_tex.is_some() {
            j["filter"] = serde_json::json!(match args.filter {
                FilterArg::Smooth => "smooth",
                FilterArg::Box => "box",
            });
        }
        if let Some(t) = &tree {
            j["nodes"] = serde_json::json!(t.node_count());
        }
        if let Some(o) = &octex_tex {
            // Which channel gave each shading input (base_color, roughness, metallic, height,
            // specular); inputs missing here took their defaults.
            let roles: serde_json::Map<String, serde_json::Value> =
                o.roles().into_iter().map(|(role, name)| (role.to_string(), name.into())).collect();
            j["shading_channels"] = roles.into();
        }
        println!("{j}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_patterns() {
        assert_eq!(frame_path(Path::new("out/a.png"), 7), PathBuf::from("out/a_0007.png"));
        assert_eq!(frame_path(Path::new("a.###.png"), 7), PathBuf::from("a.007.png"));
        assert_eq!(frame_path(Path::new("a{frame}.exr"), 12), PathBuf::from("a0012.exr"));
    }

    #[test]
    fn frame_and_size_parsing() {
        assert_eq!(parse_frames("1..24").unwrap(), (1, 24));
        assert_eq!(parse_frames("0..=3").unwrap(), (0, 3));
        assert!(parse_frames("5..1").is_err());
        assert!(parse_frames("a..b").is_err());
        assert_eq!(parse_size("2048x1200").unwrap(), (2048, 1200));
        assert!(parse_size("0x10").is_err());
        assert!(parse_size("10").is_err());
    }
}
