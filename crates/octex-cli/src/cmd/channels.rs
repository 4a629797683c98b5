//! `octex channels`: list an .otx file's channels, or add, remove or rename one in place.

use std::path::PathBuf;

use anyhow::Context;
use serde_json::json;

/// Arguments of `octex channels`.
#[derive(clap::Args)]
#[command(after_help = "Editing rewrites FILE in place: the new file is written beside it and renamed over it, \
                        so a failure leaves the old file whole, but there is no undo: keep a copy of FILE \
                        if you may want the old channels back (removing a channel discards its paint).")]
pub struct Args {
    /// The .otx file.
    pub file: PathBuf,
    /// List as one JSON array of {name, type, default} instead of text.
    #[arg(long)]
    pub json: bool,
    /// What to change; without one, the channels are listed, one spec per line.
    #[command(subcommand)]
    pub action: Option<Action>,
}

/// An edit of the file's channels.
#[derive(clap::Subcommand)]
pub enum Action {
    /// Add a channel NAME:TYPE[=DEFAULT] (TYPE rgb8, rgba8, rgb16f, rgba16f or f32; DEFAULT
    /// R,G,B, R,G,B,A or one number), holding its default everywhere.
    Add {
        /// The new channel, e.g. roughness:f32=0.5.
        #[arg(value_name = "NAME:TYPE[=DEFAULT]")]
        spec: String,
    },
    /// Remove a channel and its paint (the last channel cannot be removed).
    Remove {
        /// The channel's name.
        name: String,
    },
    /// Rename a channel (its samples are kept).
    Rename {
        /// The channel's name now.
        old: String,
        /// Its new name.
        new: String,
    },
}

/// Runs `octex channels`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut t = super::load_otx(&args.file)?;
    let file = args.file.display();
    let Some(action) = args.action else {
        if args.json {
            let list: Vec<_> = t
                .channels()
                .iter()
                .map(|c| {
                    // Through the shortest decimal form, so 0.8 prints as 0.8, not 0.800000011920929.
                    let default: Vec<f64> =
                        c.default_components().iter().map(|x| x.to_string().parse().unwrap_or(0.0)).collect();
                    json!({"name": c.name, "type": c.ty.name(), "default": default})
                })
                .collect();
            println!("{}", serde_json::Value::Array(list));
        } else {
            // Specs, so that a line can be given back to `octex new --channel`.
            for c in t.channels() {
                println!("{c}");
            }
        }
        return Ok(());
    };
    let done = match action {
        Action::Add { spec } => {
            let d = octex::ChannelDesc::parse(&spec).map_err(|e| anyhow::anyhow!("{file}: add {spec}: {e}"))?;
            if t.channel_index(&d.name).is_some() {
                anyhow::bail!("{file}: add {spec}: the octex already has a channel {:?}", d.name);
            }
            let line = format!("added {d} to {file}");
            t.add_channel(d).with_context(|| format!("{file}: add {spec}"))?;
            line
        }
        Action::Remove { name } => {
            let d = t.remove_channel(&name).with_context(|| format!("{file}: remove {name}"))?;
            format!("removed {d} from {file}")
        }
        Action::Rename { old, new } => {
            t.require_channel(&old).with_context(|| format!("{file}: rename {old}"))?;
            octex::tree::check_channel_name(&new).map_err(|e| anyhow::anyhow!("{file}: rename {old} {new}: {e}"))?;
            t.rename_channel(&old, &new).with_context(|| format!("{file}: rename {old} {new}"))?;
            format!("renamed {old} to {new} in {file}")
        }
    };
    super::save(&t, &args.file)?;
    let names: Vec<String> = t.channels().iter().map(|c| c.name.clone()).collect();
    println!("{done} (channels now: {})", names.join(", "));
    Ok(())
}
