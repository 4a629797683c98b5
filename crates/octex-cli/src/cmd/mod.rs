//! One module per subcommand.

pub mod bake;
pub mod info;
pub mod new;
pub mod paint;
pub mod render;
pub mod sample;
pub mod studio;

/// `octex models`.
pub fn models() -> anyhow::Result<()> {
    Ok(())
}
