//! `octex new`.

/// Arguments of `octex new`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `octex new`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`octex new` is not implemented yet")
}
