//! `octex info`: describe an .otx file.

use std::path::PathBuf;

use serde_json::json;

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
    let t = octex::io::load(&args.file)?;
    let file_bytes = std::fs::metadata(&args.file).map(|m| m.len()).unwrap_or(0);
    let s = t.stats();
    let packed = t.pack();
    let channels: Vec<_> =
        t.channels().iter().map(|c| json!({"name": c.name, "type": c.ty.name(), "default": c.default})).collect();
    let root = t.root_cube();
    let v = json!({
        "file": args.file.display().to_string(),
        "nodes": s.nodes,
        "leaves": s.leaves,
        "parents": s.parents,
        "max_depth": s.max_depth,
        "avg_children_per_parent": s.avg_children_per_parent,
        "avg_potential_children_per_parent": s.avg_potential_per_parent,
        "samples": s.samples,
        "normal_tagged_samples": s.extra_samples,
        "leaves_per_depth": s.leaves_per_depth,
        "memory_bytes": s.memory.total(),
        "memory": s.memory,
        "packed_memory_bytes": packed.memory_bytes(),
        "file_bytes": file_bytes,
        "channels": channels,
        "root": {"origin": root.origin.to_array(), "size": root.size},
        "mesh_fingerprint": format!("{:016x}", t.mesh_fingerprint()),
        "normal_threshold_deg": t.normal_threshold_deg(),
    });
    if args.json {
        println!("{v}");
        return Ok(());
    }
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
