//! `octex bake`.

/// Arguments of `octex bake`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `octex bake`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`octex bake` is not implemented yet")
}
