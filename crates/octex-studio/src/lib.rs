//! # octex-studio: the browser painter's local server
//!
//! `octex studio` starts this server on `127.0.0.1`, prints its address and (optionally)
//! opens it in a browser. The front end (`web/`, built with Vite, committed as `web/dist/`)
//! is embedded in the binary, so the user needs no Node.js.
//!
//! Everything the page does goes over one WebSocket (`/ws`, protocol in `web/src/protocol.ts`
//! and [`server`]): on connecting it receives the mesh and the whole GPU pool
//! ([`gpu::GpuPool`]); it sends strokes (camera + stroke JSON, exactly as in `octex paint`
//! scripts), undo, redo and save; every change is broadcast to all pages as the rows of the
//! GPU pool that changed. A model can be opened from the page (`POST /api/open`).
//!
//! Safety: the server listens on loopback only, refuses requests whose `Host` or `Origin` is
//! not its own address (DNS rebinding, cross-site requests), bounds every message
//! ([`Limits`]), and writes only the `.otx` it was started with, or the model and `.otx` of a
//! model opened from the page, both in the directory of the starting `.otx`. Saves are atomic
//! and autosave runs at most [`Limits::autosave_max_delay`] after a change.
//!
//! ```no_run
//! let config = octex_studio::Config::new("builtin:figure-eight", "figure-eight.otx".into());
//! octex_studio::run_blocking(config, |url| println!("{url}")).unwrap();
//! ```

pub mod core_engine;
pub mod engine;
pub mod gpu;
mod painter;
mod security;
pub mod server;

use std::path::PathBuf;
use std::time::Duration;

pub use engine::{Camera, Engine, Settings, Stroke};

/// The embedded front end.
pub mod assets {
    include!(concat!(env!("OUT_DIR"), "/assets.rs"));
}

/// Size and time bounds of the server.
#[derive(Debug, Clone)]
pub struct Limits {
    /// Largest WebSocket message the server reads (a stroke's JSON), bytes.
    pub max_message: usize,
    /// Largest model upload, bytes.
    pub max_upload: usize,
    /// Autosave waits this long after the last change (so a burst of strokes saves once)...
    pub autosave_idle: Duration,
    /// ...but never longer than this after the first unsaved change.
    pub autosave_max_delay: Duration,
    /// Most rows of any GPU texture; a larger tree is shown as a level-of-detail cut.
    pub max_texture_rows: u32,
    /// Memory the undo history may keep, bytes (the oldest steps go first).
    pub undo_bytes: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_message: 1 << 20,
            max_upload: 64 << 20,
            autosave_idle: Duration::from_millis(1500),
            autosave_max_delay: Duration::from_secs(5),
            max_texture_rows: gpu::DEFAULT_MAX_ROWS,
            undo_bytes: octex::paint::undo::DEFAULT_UNDO_BUDGET_BYTES,
        }
    }
}

/// What to serve.
#[derive(Debug, Clone)]
pub struct Config {
    /// `builtin:NAME` or a model path.
    pub model: String,
    /// The `.otx` painted into (created if missing).
    pub octex: PathBuf,
    /// Port on 127.0.0.1 (0: any free port).
    pub port: u16,
    /// Bounds.
    pub limits: Limits,
    /// Open the octex even if it was made for another mesh.
    pub force: bool,
    /// When the octex does not exist and the model has a UV texture, start from that
    /// texture (baked with the `octex bake` engine) instead of white.
    pub bake: bool,
}

impl Config {
    /// A config with port 0 and default limits.
    pub fn new(model: &str, octex: PathBuf) -> Self {
        Config { model: model.into(), octex, port: 0, limits: Limits::default(), force: false, bake: false }
    }
}

/// Errors of the studio.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Network or file I/O.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The model or octex could not be opened.
    #[error("{0}")]
    Open(String),
}

/// Opens the engine for `model` and `octex` (creating a white octex when the file is missing).
///
/// # Errors
/// [`Error::Open`] naming the file.
pub fn open_engine(model: &str, octex: &std::path::Path, force: bool) -> Result<Box<dyn Engine>, Error> {
    open_engine_with(model, octex, force, &Limits::default())
}

/// [`open_engine`] within `limits` (the undo history's memory).
///
/// # Errors
/// [`Error::Open`] naming the file.
pub fn open_engine_with(
    model: &str,
    octex: &std::path::Path,
    force: bool,
    limits: &Limits,
) -> Result<Box<dyn Engine>, Error> {
    let doc =
        core_engine::CoreEngine::open_with_undo_budget(model, octex, force, limits.undo_bytes).map_err(Error::Open)?;
    Ok(Box::new(doc))
}

/// Removes the temporary files that saves of `otx` left behind when their process died
/// mid-write (`.NAME.tmpPID.N` beside it, see `octex::io::write_atomic`); files of a process
/// that is still running are left alone (it may be saving now). Returns how many went.
pub fn remove_stale_temporaries(otx: &std::path::Path) -> usize {
    let Some(name) = otx.file_name().map(|n| n.to_string_lossy().into_owned()) else { return 0 };
    let dir = match otx.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let Ok(entries) = std::fs::read_dir(&dir) else { return 0 };
    let prefix = format!(".{name}.tmp");
    let mut removed = 0;
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        let Some(rest) = file.strip_prefix(&prefix) else { continue };
        let Some((pid, n)) = rest.split_once('.') else { continue };
        let (Ok(pid), true) = (pid.parse::<u32>(), !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit())) else {
            continue;
        };
        if pid == std::process::id() || process_alive(pid) {
            continue;
        }
        if e.file_type().is_ok_and(|t| t.is_file()) && std::fs::remove_file(e.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// Whether process `pid` runs (on Linux, from /proc; elsewhere every process is assumed to
/// run, so nothing is removed).
fn process_alive(pid: u32) -> bool {
    if cfg!(target_os = "linux") {
        std::path::Path::new(&format!("/proc/{pid}")).exists()
    } else {
        true
    }
}

/// Binds, calls `on_ready` with the page's URL, and serves until Ctrl+C (which saves).
///
/// # Errors
/// When the port cannot be bound or the files cannot be opened.
pub fn run_blocking(config: Config, on_ready: impl FnOnce(&str)) -> Result<(), Error> {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    rt.block_on(async move {
        let bound = server::bind(config).await?;
        on_ready(&bound.url());
        bound.serve_until_ctrl_c().await
    })
}
