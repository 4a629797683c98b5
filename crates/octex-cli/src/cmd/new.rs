//! `octex new`: a one-node octex of a constant colour.

use std::path::PathBuf;

use octex::{ChannelDesc, Octex, Surface};

/// Arguments of `octex new`.
#[derive(clap::Args)]
pub struct Args {
    /// The model: a mesh file (obj, ply, stl, off, gltf, glb) or builtin:NAME.
    pub model: String,
    /// Where to write the .otx file.
    #[arg(short, long)]
    pub output: PathBuf,
    /// The colour of the `diffuse` channel, as R,G,B in 0..1 (or 0..255).
    #[arg(long, default_value = "1,1,1", value_parser = super::parse_color)]
    pub color: [f32; 3],
}

/// Runs `octex new`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mesh = super::load_model(&args.model)?;
    let surface = Surface::new(&mesh);
    let t = Octex::new(&surface, vec![ChannelDesc::color("diffuse", args.color)])?;
    super::save(&t, &args.output)?;
    println!("wrote {} (1 node, channel diffuse = {:?})", args.output.display(), args.color);
    Ok(())
}
