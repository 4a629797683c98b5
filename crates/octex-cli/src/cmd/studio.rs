//! `octex studio`: starts the browser painter on 127.0.0.1 and opens it.

use std::path::{Path, PathBuf};

use anyhow::Context as _;

/// Arguments of `octex studio`.
#[derive(clap::Args)]
pub struct Args {
    /// The model to paint: a mesh file or `builtin:NAME` (default: the paper's figure eight).
    #[arg(default_value = "builtin:figure-eight")]
    pub model: String,
    /// The octex painted into (default: MODEL-stem.otx beside the model; for a built-in
    /// model, in the current directory). Created if missing, reopened if present.
    #[arg(long = "octex", value_name = "FILE.otx")]
    pub octex: Option<PathBuf>,
    /// Port on 127.0.0.1 (0: any free port).
    #[arg(long, default_value_t = 0)]
    pub port: u16,
    /// Do not open a browser.
    #[arg(long)]
    pub no_open: bool,
    /// Use the octex even if it was made for another mesh.
    #[arg(long)]
    pub force: bool,
    /// When the octex does not exist yet, start from the model's own UV texture (glTF base
    /// colour, OBJ map_Kd), baked with the `octex bake` engine, instead of white.
    #[arg(long)]
    pub bake: bool,
    /// Most rows of a GPU texture (2048 texels each); a larger tree is shown as a coarser
    /// level-of-detail cut (the status bar says so).
    #[arg(long, value_name = "N", default_value_t = octex_studio::gpu::DEFAULT_MAX_ROWS)]
    pub max_texture_rows: u32,
}

/// The default octex path for `model`.
pub fn default_octex(model: &str) -> PathBuf {
    if let Some(name) = model.strip_prefix("builtin:") {
        return PathBuf::from(format!("{name}.otx"));
    }
    let p = Path::new(model);
    let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or("model".into());
    p.with_file_name(format!("{stem}.otx"))
}

/// Runs `octex studio`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let octex = args.octex.clone().unwrap_or_else(|| default_octex(&args.model));
    let mut config = octex_studio::Config::new(&args.model, octex.clone());
    config.port = args.port;
    config.force = args.force;
    config.bake = args.bake;
    if !(16..=65536).contains(&args.max_texture_rows) {
        anyhow::bail!("--max-texture-rows must be between 16 and 65536, got {}", args.max_texture_rows);
    }
    config.limits.max_texture_rows = args.max_texture_rows;
    let no_open = args.no_open;
    octex_studio::run_blocking(config, |url| {
        println!("octex studio: {url}  (painting {} into {})", args.model, octex.display());
        println!("press Ctrl+C to stop (unsaved changes are saved)");
        if !no_open {
            // Best effort: a machine without a desktop simply has no browser to open.
            let _ = std::process::Command::new("xdg-open")
                .arg(url)
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn();
        }
    })
    .context("octex studio")
}
