//! `octex sample`.

/// Arguments of `octex sample`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `octex sample`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`octex sample` is not implemented yet")
}
