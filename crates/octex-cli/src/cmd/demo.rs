//! `octex demo`: the paper reproduced and measured on this machine (see the `octex-demo`
//! crate), with a progress bar.

use std::path::PathBuf;

use anyhow::Context;

/// Arguments of `octex demo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The folder to write `index.html`, `report.md`, `report.json` and the pictures into.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Smaller scenes and fewer timing rounds (under a minute on two cores).
    #[arg(long)]
    pub quick: bool,
    /// The shared models folder (bunny.off, spider/spider.obj); default `../shared/models`
    /// when it exists. Built-in stand-ins are used, and the report says so, where a model is
    /// missing.
    #[arg(long)]
    pub models: Option<PathBuf>,
}

/// Runs `octex demo`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.output.exists() && !args.output.is_dir() {
        anyhow::bail!("{}: exists and is not a folder", args.output.display());
    }
    let models_dir = match args.models {
        Some(p) => {
            if !p.is_dir() {
                anyhow::bail!("--models {}: not a folder", p.display());
            }
            Some(p)
        }
        None => Some(PathBuf::from("../shared/models")).filter(|p| p.is_dir()),
    };
    let opts = octex_demo::DemoOptions { out_dir: args.output.clone(), quick: args.quick, models_dir };
    let bar = indicatif::ProgressBar::new(octex_demo::STEPS.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} ({elapsed})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let report = octex_demo::run(&opts, &mut |p| {
        bar.set_position(p.done as u64);
        bar.set_message(p.step.to_string());
    })
    .with_context(|| format!("octex demo -o {}", args.output.display()))?;
    bar.finish_and_clear();
    println!(
        "wrote {0}/index.html, {0}/report.md and {0}/report.json ({1} figures, {2} sections) in {3:.0} s",
        args.output.display(),
        report.figures.len(),
        report.sections.len(),
        report.seconds
    );
    Ok(())
}
