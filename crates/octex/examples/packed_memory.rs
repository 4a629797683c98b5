//! Prints what each part of a packed tree takes: `cargo run --release -p octex --example
//! packed_memory -- [--model MESH] FILE.otx...`. Loads each file, packs it
//! ([`octex::Octex::pack`]) and prints [`octex::PackedOctex::memory`] in bytes and bytes per
//! leaf. With `--model`, each tree is opened as the tools open it with its mesh (what the
//! file does not store, the cells' facings and tagged samples' areas, derived from it).

fn main() {
    let mut paths: Vec<String> = std::env::args().skip(1).collect();
    let mesh = if paths.first().is_some_and(|a| a == "--model") {
        let m = paths.get(1).cloned().expect("usage: packed_memory [--model MESH] FILE.otx...");
        paths.drain(..2);
        Some(octex::mesh::load_model(&m).unwrap_or_else(|e| panic!("{m}: {e}")))
    } else {
        None
    };
    assert!(!paths.is_empty(), "usage: packed_memory [--model MESH] FILE.otx...");
    let surface = mesh.as_ref().map(octex::Surface::new);
    for path in &paths {
        let mut tex = octex::io::load(std::path::Path::new(path)).unwrap_or_else(|e| panic!("{path}: {e}"));
        if let Some(s) = &surface {
            tex.update_sample_areas(s);
        }
        let t0 = std::time::Instant::now();
        let packed = tex.pack();
        let tp = t0.elapsed();
        let leaves = packed.leaf_count().max(1) as f64;
        let m = packed.memory();
        println!(
            "{path}: {} nodes, {} leaves, packed in {:.1} ms: {:.3} bytes/leaf ({} bytes)",
            packed.node_count(),
            packed.leaf_count(),
            tp.as_secs_f64() * 1e3,
            m.total() as f64 / leaves,
            m.total()
        );
        for (name, b) in [
            ("structure", m.structure),
            ("leaf samples", m.leaf_samples),
            ("filtered", m.filtered),
            ("missing", m.missing),
            ("tagged", m.tagged),
            ("sides", m.sides),
            ("codes", m.codes),
            ("parent dirs", m.parent_dirs),
            ("grid", m.grid),
        ] {
            println!("  {name:<13} {b:>11} bytes {:>7.3} /leaf", b as f64 / leaves);
        }
    }
}
