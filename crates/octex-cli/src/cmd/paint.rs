//! `octex paint`.

/// Arguments of `octex paint`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `octex paint`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`octex paint` is not implemented yet")
}
