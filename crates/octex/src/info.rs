//! What `octex info --json` prints about an octex: one JSON object, shared by the CLI, the
//! Python `Octex.info()` and the C `octex_info_json`.

use std::path::Path;

use serde_json::{json, Value};

use crate::tree::Octex;

/// The description of `octex`: node counts, depth, children per parent, samples, memory
/// (editable and packed), channels, root cube, mesh fingerprint and normal threshold.
///
/// `file` is the `.otx` it was read from or saved to: its path and size go in `file` and
/// `file_bytes` (both `null` without one; `file_bytes` is 0 when the file cannot be read).
///
/// # Complexity
/// A walk of the tree and a pack: O(nodes).
pub fn info_json(octex: &Octex, file: Option<&Path>) -> Value {
    let s = octex.stats();
    let packed = octex.pack();
    let channels: Vec<_> =
        octex.channels().iter().map(|c| json!({"name": c.name, "type": c.ty.name(), "default": c.default})).collect();
    let root = octex.root_cube();
    let (file, file_bytes) = match file {
        Some(p) => {
            (Value::from(p.display().to_string()), Value::from(std::fs::metadata(p).map(|m| m.len()).unwrap_or(0)))
        }
        None => (Value::Null, Value::Null),
    };
    json!({
        "file": file,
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
        "mesh_fingerprint": format!("{:016x}", octex.mesh_fingerprint()),
        "normal_threshold_deg": octex.normal_threshold_deg(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{mesh, ChannelDesc, Surface};

    #[test]
    fn info_describes_the_tree_and_its_file() {
        let m = mesh::builtin("square").unwrap();
        let t = Octex::new(&Surface::new(&m), vec![ChannelDesc::scalar("bump", 0.5)]).unwrap();
        let v = info_json(&t, None);
        assert_eq!(v["nodes"], 1);
        assert_eq!(v["file"], Value::Null);
        assert_eq!(v["channels"][0]["type"], "f32");
        assert_eq!(v["mesh_fingerprint"], format!("{:016x}", m.fingerprint()));
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.otx");
        crate::io::save(&t, &p).unwrap();
        let v = info_json(&t, Some(&p));
        assert_eq!(v["file_bytes"], std::fs::metadata(&p).unwrap().len());
        assert_eq!(v["file"], p.display().to_string());
    }
}
