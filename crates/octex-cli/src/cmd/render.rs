//! `octex render`.

/// Arguments of `octex render`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `octex render`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`octex render` is not implemented yet")
}
