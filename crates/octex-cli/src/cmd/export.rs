//! `octex export`: an octex baked into the UV-textured files other tools read (glTF, OBJ +
//! MTL + images, UDIM tiles, vertex colours). The work is `octex::export`.

use std::path::PathBuf;
use std::sync::Mutex;

use anyhow::Context;
use octex::export::{export_with_progress, ExportOptions, FloatFormat, Stage, UvSource};

/// `--uv` on the command line.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum UvArg {
    /// Generate an atlas (charts cut and packed).
    Auto,
    /// Keep the model's own UVs (UDIM tiles where they pass the unit square).
    Model,
}

/// `--format` on the command line.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum FormatArg {
    /// 16-bit PNG for non-8-bit channels.
    Png,
    /// OpenEXR for non-8-bit channels (OBJ folders only).
    Exr,
}

/// Arguments of `octex export`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The model the octex was made for: a mesh file or builtin:NAME.
    pub model: String,
    /// The octex (.otx).
    pub octex: PathBuf,
    /// Output: FILE.glb, FILE.gltf, FILE.ply (vertex colours), FILE.obj, or a folder (OBJ).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Side of every image in texels (16..=16384). Default: the least power of two from
    /// 2048 to 8192 whose texels are a third of the octex's finest cell (so that a bake of
    /// the exported file gives the octex back).
    #[arg(long)]
    pub size: Option<u32>,
    /// Texels of padding around charts, and the least dilation beyond them.
    #[arg(long, default_value_t = 8)]
    pub padding: u32,
    /// Texture coordinates: a new atlas, or the model's own (default: the model's when it
    /// has them).
    #[arg(long, value_enum)]
    pub uv: Option<UvArg>,
    /// Channels to export, comma-separated (default: all).
    #[arg(long, value_delimiter = ',')]
    pub channels: Option<Vec<String>>,
    /// Image format of non-8-bit channels in an OBJ folder.
    #[arg(long, value_enum, default_value = "png")]
    pub format: FormatArg,
    /// Vertex colours instead of images (glTF COLOR_0, or a PLY).
    #[arg(long)]
    pub vertex_colors: bool,
    /// First split edges longer than EDGE (model units).
    #[arg(long, value_name = "EDGE")]
    pub subdivide_to: Option<f32>,
    /// Model-space height of a height value of 1 (default 1% of the model's diagonal).
    #[arg(long)]
    pub height_scale: Option<f32>,
    /// Export even if the octex was made for another mesh.
    #[arg(long)]
    pub force: bool,
    /// Print what was written as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs `octex export`.
pub fn run(args: Args) -> anyhow::Result<()> {
    // Cheap checks first, so that a bad option costs no model load.
    if let Some(size) =
        args.size.filter(|s| !(octex::export::MIN_EXPORT_SIZE..=octex::export::MAX_EXPORT_SIZE).contains(s))
    {
        anyhow::bail!("--size {size}: must be {}..={}", octex::export::MIN_EXPORT_SIZE, octex::export::MAX_EXPORT_SIZE);
    }
    // A folder (an OBJ export) or a file; never a device or FIFO, and a symlink is written
    // through to its target.
    let output = if args.output.is_dir() { args.output.clone() } else { super::files::resolve_output(&args.output)? };
    for (name, v) in [("--subdivide-to", args.subdivide_to), ("--height-scale", args.height_scale)] {
        if let Some(x) = v.filter(|x| !x.is_finite()) {
            anyhow::bail!("{name} {x}: must be a finite number");
        }
    }
    let mesh = super::load_model(&args.model)?;
    let tex = super::load_otx_for(&args.octex, &mesh, args.force)?;
    let opts = ExportOptions {
        size: args.size,
        padding: args.padding,
        uv: args.uv.map(|u| match u {
            UvArg::Auto => UvSource::Auto,
            UvArg::Model => UvSource::Model,
        }),
        channels: args.channels.clone(),
        float_format: match args.format {
            FormatArg::Png => FloatFormat::Png,
            FormatArg::Exr => FloatFormat::Exr,
        },
        vertex_colors: args.vertex_colors,
        subdivide_to: args.subdivide_to,
        height_scale: args.height_scale,
        // load_for already checked the fingerprint (or --force said not to).
        force: true,
    };
    let bar = indicatif::ProgressBar::new(1);
    bar.set_draw_target(indicatif::ProgressDrawTarget::stderr_with_hz(8));
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg:8} {bar:40} {percent:>3}% {elapsed} elapsed, ETA {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let last = Mutex::new(None::<Stage>);
    let progress = |stage: Stage, done: u64, total: u64| {
        if let Ok(mut l) = last.lock() {
            if *l != Some(stage) {
                *l = Some(stage);
                bar.set_message(match stage {
                    Stage::Charts => "charts",
                    Stage::Texels => "texels",
                    Stage::Write => "writing",
                });
                bar.set_length(total.max(1));
            }
            bar.set_position(done.min(total));
        }
    };
    let report = export_with_progress(&mesh, &tex, &output, &opts, &progress)
        .with_context(|| format!("cannot export to {}", args.output.display()))?;
    bar.finish_and_clear();
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        let bytes: u64 = report.files.iter().map(|f| f.bytes).sum();
        println!(
            "exported {} to {}: {} files ({:.1} MB), {} triangles, {} texture set(s) of {}x{}, {} texels in {} charts, {:.2}s",
            args.model,
            args.output.display(),
            report.files.len(),
            bytes as f64 / 1e6,
            report.triangles,
            report.texture_sets,
            report.image_size[0],
            report.image_size[1],
            report.texels,
            report.charts,
            report.seconds.total
        );
    }
    Ok(())
}
