//! `octex demo`: the paper's claims reproduced and measured on the user's machine.
//!
//! [`run`] paints the paper's figure eight, bakes its section 7 square, sets octex against a
//! UV texture on the same model with the same renderer (section 8), times lookups and paint,
//! and checks thin parts; it writes the pictures and plots, `report.json` (every figure),
//! `report.md` and a self-contained `index.html` into one folder. Every figure is measured
//! here, on this machine, at this run: read them as relative (octex against the 2D texture in
//! the same run), not as absolute speeds.

mod figure_eight;
mod lookups;
mod machine;
mod paint_timing;
mod plot;
mod report;
mod section7;
mod section8;
mod thin;
mod timing;

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

pub use machine::Machine;
pub use report::{Cell, Figure, Report, Section, Table};

/// What went wrong in a demo run.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The engine or the renderer refused something (the message names it).
    #[error(transparent)]
    Octex(#[from] octex::Error),
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Drawing a plot failed.
    #[error("{}: cannot draw the plot: {message}", path.display())]
    Plot {
        /// The plot's file.
        path: PathBuf,
        /// The cause.
        message: String,
    },
}

/// What to run and where to write it.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// The folder the report is written into (created if missing).
    pub out_dir: PathBuf,
    /// Smaller scenes and fewer timing rounds (under a minute on two cores): what CI runs.
    pub quick: bool,
    /// The shared models folder (`bunny.off`, `spider/spider.obj`); built-in stand-ins are
    /// used, and the report says so, for any that is missing.
    pub models_dir: Option<PathBuf>,
}

/// How far a run has got, for progress bars.
#[derive(Debug, Clone, Copy)]
pub struct Progress<'a> {
    /// Steps done so far.
    pub done: usize,
    /// Steps in all.
    pub total: usize,
    /// The step now starting.
    pub step: &'a str,
}

/// The steps of [`run`], in order.
pub const STEPS: &[&str] = &[
    "figure eight: painting and rendering",
    "section 7: baking the random-texel square",
    "section 8: octex against the UV texture",
    "lookups: octex against 2D, coherent and random",
    "paint: dabs, full view, a scripted session",
    "thin parts: the wing",
    "writing the report",
];

/// Context shared by the sections.
pub(crate) struct Ctx<'a> {
    pub out: &'a Path,
    pub quick: bool,
    pub models_dir: Option<&'a Path>,
}

impl Ctx<'_> {
    /// A shared model by relative path, if present.
    pub fn shared_model(&self, rel: &str) -> Option<PathBuf> {
        let p = self.models_dir?.join(rel);
        p.is_file().then_some(p)
    }

    /// Timing rounds: at least two, so that the minimum means something.
    pub fn rounds(&self, full: usize) -> usize {
        if self.quick {
            2.max(full / 5)
        } else {
            full
        }
    }
}

/// Runs every step, writes the report files into `opts.out_dir` and returns the report.
///
/// # Errors
/// [`DemoError::Io`] when the folder or a file cannot be written, [`DemoError::Octex`] when
/// the engine refuses a step (a bug: every input here is built in or checked).
pub fn run(opts: &DemoOptions, progress: &mut dyn FnMut(Progress<'_>)) -> Result<Report, DemoError> {
    let t0 = Instant::now();
    let date = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();
    let machine = Machine::current();
    std::fs::create_dir_all(&opts.out_dir).map_err(|source| DemoError::Io { path: opts.out_dir.clone(), source })?;
    let ctx = Ctx { out: &opts.out_dir, quick: opts.quick, models_dir: opts.models_dir.as_deref() };
    let mut step = 0usize;
    let mut next = |progress: &mut dyn FnMut(Progress<'_>)| {
        progress(Progress { done: step, total: STEPS.len(), step: STEPS[step] });
        step += 1;
    };
    let mut sections = Vec::new();
    next(progress);
    sections.push(figure_eight::run(&ctx)?);
    next(progress);
    let (s7, square) = section7::run(&ctx)?;
    sections.push(s7);
    next(progress);
    sections.push(section8::run(&ctx, &square)?);
    next(progress);
    sections.push(lookups::run(&ctx, &square)?);
    drop(square);
    next(progress);
    sections.push(paint_timing::run(&ctx)?);
    next(progress);
    sections.push(thin::run(&ctx)?);
    next(progress);
    let mut report = Report {
        octex_version: env!("CARGO_PKG_VERSION").to_string(),
        date,
        quick: opts.quick,
        machine,
        seconds: t0.elapsed().as_secs_f64(),
        sections,
        figures: serde_json::Map::new(),
    };
    report.index_figures();
    let json = serde_json::to_string_pretty(&report)
        .map_err(|e| DemoError::Io { path: opts.out_dir.join("report.json"), source: std::io::Error::other(e) })?;
    write_atomic(&opts.out_dir.join("report.json"), json.as_bytes())?;
    write_atomic(&opts.out_dir.join("report.md"), report.to_markdown().as_bytes())?;
    write_atomic(&opts.out_dir.join("index.html"), report.to_html().as_bytes())?;
    progress(Progress { done: STEPS.len(), total: STEPS.len(), step: "done" });
    Ok(report)
}

/// Writes `bytes` to `path` atomically: a temporary file beside it, flushed to disk, renamed.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DemoError> {
    let io = |source| DemoError::Io { path: path.to_path_buf(), source };
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io)
}

/// Renders `texturing` on `mesh` through `camera` and saves the picture as `DIR/name`;
/// returns the frame and the render's seconds.
pub(crate) fn render_to(
    ctx: &Ctx<'_>,
    name: &str,
    mesh: &octex_render::RenderMesh,
    camera: &octex_render::Camera,
    texturing: &dyn octex_render::Texturing,
) -> Result<(octex_render::Frame, f64), DemoError> {
    let (frame, stats) = octex_render::render(mesh, camera, texturing, &octex_render::RenderOptions::default())?;
    frame.save(&ctx.out.join(name))?;
    Ok((frame, stats.seconds))
}

/// A small xorshift generator: the demo's scenes are the same on every run.
pub(crate) struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.max(1))
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    /// Uniform in [a, b).
    pub fn range(&mut self, a: f32, b: f32) -> f32 {
        a + (b - a) * self.unit()
    }
}
