//! The `octex` command-line tool: argument parsing and printing only; all work is done by
//! the `octex`, `octex-render` and `octex-studio` crates.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cmd;

/// Paint and render textures on models with no UV parameterization.
#[derive(Parser)]
#[command(name = "octex", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the built-in models (use them as `builtin:NAME` wherever a MODEL is asked for).
    Models,
    /// Create a one-node octex of a constant colour.
    New(cmd::new::Args),
    /// Bake a UV-textured model into an octex of matching detail.
    Bake(cmd::bake::Args),
    /// Describe an .otx file.
    Info(cmd::info::Args),
    /// List an .otx file's channels, or add, remove or rename one (edits the file in place).
    Channels(cmd::channels::Args),
    /// Look up an octex at points given in a file.
    Sample(cmd::sample::Args),
    /// Apply a script of paint strokes to an octex.
    Paint(cmd::paint::Args),
    /// Render a model with its octex (or its UV textures).
    Render(cmd::render::Args),
    /// Open the browser painter.
    Studio(cmd::studio::Args),
    /// Reproduce the paper's figures and comparisons on this machine: an HTML page, Markdown
    /// and JSON with every figure.
    Demo(cmd::demo::Args),
    /// Export to UV-textured files other tools read (glTF, OBJ + images, UDIM, vertex colours).
    Export(cmd::export::Args),
}

fn main() -> ExitCode {
    // A panic is a bug, but the user still gets one line and exit code 2, not a backtrace.
    std::panic::set_hook(Box::new(|info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown".into());
        eprintln!("error: internal error (please report): {msg}");
        std::process::exit(2);
    }));
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Models => cmd::models(),
        Command::New(a) => cmd::new::run(a),
        Command::Bake(a) => cmd::bake::run(a),
        Command::Info(a) => cmd::info::run(a),
        Command::Channels(a) => cmd::channels::run(a),
        Command::Sample(a) => cmd::sample::run(a),
        Command::Paint(a) => cmd::paint::run(a),
        Command::Render(a) => cmd::render::run(a),
        Command::Studio(a) => cmd::studio::run(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Export(a) => cmd::export::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
