//! The `octex` command-line tool: argument parsing and printing only; all work is done by
//! the `octex`, `octex-render` and `octex-studio` crates.

use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

mod cmd;

/// Paint and render textures on models with no UV parameterization.
#[derive(Parser)]
#[command(name = "octex", version, about, long_about = None)]
struct Cli {
    /// Memory budget: the large buffers of a command (a loaded tree, a stroke's per-pixel
    /// buffers and the nodes it creates, a bake's tree and work list, a render's image) stay
    /// within it, or the command fails before allocating. Bytes, or with a suffix K, M, G
    /// (powers of 1024): 512M, 4G.
    #[arg(long, global = true, value_name = "SIZE", default_value = "2G", value_parser = parse_memory)]
    max_memory: u64,
    #[command(subcommand)]
    command: Command,
}

/// Parses a `--max-memory` size: bytes, or a number with a suffix K, M, G or T (powers of
/// 1024, an optional `B` or `iB` after it): `1048576`, `512M`, `1.5G`, `2GiB`.
fn parse_memory(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let t = t.strip_suffix("iB").or_else(|| t.strip_suffix('B')).unwrap_or(t);
    let (num, unit) = match t.char_indices().last() {
        Some((i, c)) if c.is_ascii_alphabetic() => (&t[..i], c.to_ascii_uppercase()),
        _ => (t, ' '),
    };
    let scale: u64 = match unit {
        ' ' => 1,
        'K' => 1 << 10,
        'M' => 1 << 20,
        'G' => 1 << 30,
        'T' => 1 << 40,
        _ => return Err(format!("`{s}`: unknown unit (use K, M, G or T)")),
    };
    let v: f64 = num.trim().parse().map_err(|_| format!("`{s}`: expected a size such as 512M or 4G"))?;
    let bytes = v * scale as f64;
    if !(bytes >= 1.0 && bytes < u64::MAX as f64) {
        return Err(format!("`{s}`: must be at least 1 byte"));
    }
    Ok(bytes as u64)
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
    let cli = match parse_args() {
        Ok(cli) => cli,
        Err(code) => return code,
    };
    octex::memory::set_max_memory(cli.max_memory);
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
            eprintln!("error: {}", error_line(&e));
            ExitCode::from(2)
        }
    }
}

/// Parses the command line. Help and version go to stdout with exit code 0; every argument
/// error is one `error:` line (clap's message without its tip and usage block), exit code 2.
fn parse_args() -> Result<Cli, ExitCode> {
    let mut command = Cli::command();
    // A value may be negative (`--bump-scale -0.5`, `--time -1`): read `-N` as a value, not
    // as a flag, in every subcommand.
    let names: Vec<String> = command.get_subcommands().map(|s| s.get_name().to_string()).collect();
    for name in names {
        command = command.mut_subcommand(name, |s| s.allow_negative_numbers(true));
    }
    let parsed = command.try_get_matches().and_then(|m| Cli::from_arg_matches(&m));
    parsed.map_err(|e| {
        use clap::error::ErrorKind;
        match e.kind() {
            ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
                print!("{e}");
                ExitCode::SUCCESS
            }
            _ => {
                eprintln!("error: {}", clap_error_line(&e));
                ExitCode::from(2)
            }
        }
    })
}

/// The first line of a clap error, without its `error: ` prefix (the tip and usage block that
/// follow are dropped); for a missing subcommand, a pointer to `--help`.
fn clap_error_line(e: &clap::Error) -> String {
    use clap::error::ErrorKind;
    if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand || e.kind() == ErrorKind::MissingSubcommand {
        return "a subcommand is required (see octex --help)".to_string();
    }
    let text = e.render().to_string();
    let first = text.lines().map(str::trim).find(|l| !l.is_empty()).unwrap_or("invalid arguments");
    let line = first.strip_prefix("error:").unwrap_or(first).trim();
    format!("{line} (see --help)")
}

/// An error and its causes on one line, each message once: a cause already contained in what
/// has been printed (a core error that repeats its `io::Error`, a context that repeats the
/// path the core already names) is left out.
fn error_line(e: &anyhow::Error) -> String {
    let mut kept: Vec<String> = Vec::new();
    for cause in e.chain() {
        let msg = cause.to_string();
        let msg = msg.trim();
        if msg.is_empty() || kept.iter().any(|k| k.contains(msg)) {
            continue;
        }
        // A context that the cause repeats in full (the path alone) says nothing more.
        kept.retain(|k| !msg.contains(k.as_str()));
        kept.push(msg.to_string());
    }
    let line = kept.join(": ").replace('\n', " ");
    // Past the memory budget: say how to raise it.
    let over_budget = e
        .chain()
        .any(|c| matches!(c.downcast_ref::<octex::Error>(), Some(octex::Error::OutOfMemory { budget: Some(_), .. })));
    if over_budget {
        format!("{line} (see --max-memory)")
    } else {
        line
    }
}

#[cfg(test)]
mod tests {
    use super::error_line;

    #[derive(Debug)]
    struct Repeating(std::io::Error);
    impl std::fmt::Display for Repeating {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "a.otx: {}", self.0)
        }
    }
    impl std::error::Error for Repeating {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.0)
        }
    }

    #[test]
    fn memory_sizes_parse_in_powers_of_1024() {
        use super::parse_memory;
        assert_eq!(parse_memory("1048576").unwrap(), 1 << 20);
        assert_eq!(parse_memory("512M").unwrap(), 512 << 20);
        assert_eq!(parse_memory("512m").unwrap(), 512 << 20);
        assert_eq!(parse_memory("2G").unwrap(), 2 << 30);
        assert_eq!(parse_memory("2GiB").unwrap(), 2 << 30);
        assert_eq!(parse_memory("1.5G").unwrap(), 3 << 29);
        assert_eq!(parse_memory("64KB").unwrap(), 64 << 10);
        for bad in ["", "G", "-1G", "0", "2X", "nan", "1e30T"] {
            assert!(parse_memory(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn causes_are_printed_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "not found");
        let e = anyhow::Error::new(Repeating(io)).context("a.otx").context("cannot sample");
        let line = error_line(&e);
        assert_eq!(line.matches("not found").count(), 1, "{line}");
        assert_eq!(line.matches("a.otx").count(), 1, "{line}");
        assert!(line.starts_with("cannot sample: "), "{line}");
    }
}
