//! `octex paint`: apply a JSON script of strokes to an octex.

use std::path::PathBuf;
use std::time::Instant;

use octex::paint::script::in_file;
use octex::paint::Script;
use octex::{ChannelDesc, Octex, Surface};

/// Arguments of `octex paint`.
#[derive(clap::Args)]
pub struct Args {
    /// The model: a mesh file (obj, ply, stl, off, gltf, glb) or builtin:NAME.
    pub model: String,
    /// The .otx to paint; when it does not exist, painting starts from a white octex.
    pub octex: PathBuf,
    /// The paint script (JSON: views of a camera and strokes, and settings).
    #[arg(long)]
    pub script: PathBuf,
    /// Where to write the result (default: over OCTEX).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Paint an octex even if it was made for another mesh.
    #[arg(long)]
    pub force: bool,
}

/// Runs `octex paint`. Nothing is written unless the whole script applies.
pub fn run(args: Args) -> anyhow::Result<()> {
    super::files::check_input(&args.script)?;
    let script = Script::load(&args.script)?;

    let mesh = super::load_model(&args.model)?;
    let surface = Surface::new(&mesh);
    let (mut tex, fresh) = if args.octex.exists() {
        (super::load_otx_for(&args.octex, &mesh, args.force)?, false)
    } else {
        (Octex::new(&surface, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])])?, true)
    };

    let start = Instant::now();
    let report = script.paint(&mut tex, surface).map_err(|e| in_file(&args.script, e))?;
    let elapsed = start.elapsed();
    let out = args.output.as_ref().unwrap_or(&args.octex);
    super::save(&tex, out)?;

    let mut notes = Vec::new();
    if fresh {
        notes.push("started from white".to_string());
    }
    if report.limit_hit {
        notes.push(format!("node limit {} reached", tex.limits().max_nodes));
    }
    if report.depth_limited {
        notes.push(format!("depth limit {} reached", tex.limits().max_depth));
    }
    if report.frozen_blocked {
        notes.push("frozen: no nodes created".to_string());
    }
    let notes = if notes.is_empty() { String::new() } else { format!(" ({})", notes.join("; ")) };
    println!(
        "painted {} strokes in {} views: +{} nodes, -{} pruned, {} nodes now, {:.1} ms -> {}{}",
        script.stroke_count(),
        script.views.len(),
        report.nodes_added,
        report.nodes_removed,
        tex.node_count(),
        elapsed.as_secs_f64() * 1e3,
        out.display(),
        notes
    );
    Ok(())
}
