//! `octex info`.

/// Arguments of `octex info`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `octex info`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`octex info` is not implemented yet")
}
