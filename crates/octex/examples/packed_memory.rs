//! Prints what each part of a packed tree takes: `cargo run --release -p octex --example
//! packed_memory -- FILE.otx...`. Loads each file, packs it ([`octex::Octex::pack`]) and
//! prints [`octex::PackedOctex::memory`] in bytes and bytes per leaf.

fn main() {
    let paths: Vec<String> = std::env::args().skip(1).collect();
    assert!(!paths.is_empty(), "usage: packed_memory FILE.otx...");
    for path in &paths {
        let tex = octex::io::load(std::path::Path::new(path)).unwrap_or_else(|e| panic!("{path}: {e}"));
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
