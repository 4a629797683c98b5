//! `octex studio`.

/// Arguments of `octex studio`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `octex studio`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`octex studio` is not implemented yet")
}
