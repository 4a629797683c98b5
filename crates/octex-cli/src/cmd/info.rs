//! `octex info`: describe an .otx file.

use std::path::PathBuf;

/// Arguments of `octex info`.
#[derive(clap::Args)]
pub struct Args {
    /// The .otx file.
    pub file: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs `octex info`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let t = super::load_otx(&args.file)?;
    if args.json {
        println!("{}", octex::info_json(&t, Some(&args.file)));
        return Ok(());
    }
    let file_bytes = std::fs::metadata(&args.file).map(|m| m.len()).unwrap_or(0);
    let s = t.stats();
    let packed = t.pack();
    println!("{}", args.file.display());
    println!("  nodes        {} ({} leaves, {} parents)", s.nodes, s.leaves, s.parents);
    println!("  depth        {} (leaves per depth {:?})", s.max_depth, s.leaves_per_depth);
    println!(
        "  children     {:.2} per parent ({:.2} potential)",
        s.avg_children_per_parent, s.avg_potential_per_parent
    );
    println!("  samples      {} ({} normal-tagged)", s.samples, s.extra_samples);
    println!("  memory       {} bytes editable, {} bytes packed", s.memory.total(), packed.memory_bytes());
    println!("  file         {file_bytes} bytes");
    for c in t.channels() {
        println!("  channel      {} ({}, base {:?})", c.name, c.ty.name(), &c.default[..c.ty.components()]);
    }
    println!("  mesh         {:016x}", t.mesh_fingerprint());
    Ok(())
}
