//! `octex new`: a one-node octex holding each channel's base value.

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
    /// The colour of the `diffuse` channel, as R,G,B in 0..1 (or 0..255); without --channel
    /// only. Default white.
    #[arg(long, value_parser = super::parse_color, conflicts_with = "channels")]
    pub color: Option<[f32; 3]>,
    /// A channel NAME:TYPE[=DEFAULT]; repeat for several, in the order given. TYPE is rgb8,
    /// rgba8, rgb16f, rgba16f or f32; DEFAULT is R,G,B, R,G,B,A or one number (colours default to
    /// white, scalars to 0). Without any, one `diffuse:rgb8` channel.
    /// Example: --channel base_color:rgb8=0.8,0.8,0.8 --channel roughness:f32=0.5
    #[arg(long = "channel", value_name = "NAME:TYPE[=DEFAULT]")]
    pub channels: Vec<String>,
}

/// Runs `octex new`.
pub fn run(args: Args) -> anyhow::Result<()> {
    // Specs are checked before the model is read: a typo costs nothing.
    let channels = if args.channels.is_empty() {
        vec![ChannelDesc::color("diffuse", args.color.unwrap_or([1.0; 3]))]
    } else {
        super::parse_channels(&args.channels)?
    };
    let mesh = super::load_model(&args.model)?;
    let surface = Surface::new(&mesh);
    let t = Octex::new(&surface, channels)?;
    super::save(&t, &args.output)?;
    let list: Vec<String> = t.channels().iter().map(|c| c.to_string()).collect();
    println!("wrote {} (1 node; channels {})", args.output.display(), list.join(" "));
    Ok(())
}
