//! The [`Engine`] of the studio: the core's mesh, tree, `.otx` I/O and paint engine, the same
//! code `octex paint` runs.

use std::path::Path;

use glam::Vec3;
use octex::paint::{self, BrushColor, BrushMode, Session, StrokePoint};
use octex::{Aabb, ChannelDesc, ChannelType, Mesh, NodeId, Octex, Surface};

use crate::engine::{
    Applied, Camera, Changed, ChannelInfo, Color, Engine, EngineStats, MeshBuffers, NodeSink, Settings, Snapshot,
    Stroke,
};

/// A model and its octex, painted with `octex::paint::Session` (which keeps the undo
/// journal and the projected surface of the last camera).
pub struct CoreEngine {
    buffers: MeshBuffers,
    session: Session,
    slots: u32,
    stats: EngineStats,
}

/// The channels of a new octex: one white `diffuse` colour, as `octex paint` starts.
pub fn new_channels() -> Vec<ChannelDesc> {
    vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])]
}

impl CoreEngine {
    /// Loads `model` (`builtin:NAME` or a path) and the octex at `otx`, or a new white one
    /// when the file does not exist. An existing octex must have been made for this mesh.
    ///
    /// # Errors
    /// The core's error, as a message naming the file.
    pub fn open(model: &str, otx: &Path, force: bool) -> Result<CoreEngine, String> {
        let mesh = octex::mesh::load_model(model).map_err(|e| e.to_string())?;
        let surface = Surface::new(&mesh);
        let tex = if otx.exists() {
            octex::io::load_for(otx, &mesh, force).map_err(|e| format!("{}: {e}", otx.display()))?
        } else {
            Octex::new(&surface, new_channels()).map_err(|e| e.to_string())?
        };
        let mut e = CoreEngine {
            buffers: buffers(&mesh),
            session: Session::new(tex, surface),
            slots: 1,
            stats: EngineStats::default(),
        };
        e.refresh_stats();
        Ok(e)
    }

    /// The tree.
    pub fn octex(&self) -> &Octex {
        self.session.octex()
    }

    fn refresh_stats(&mut self) {
        let s = self.octex().stats();
        self.slots = s.slots as u32;
        self.stats =
            EngineStats { nodes: s.nodes, leaves: s.leaves, memory_bytes: s.memory.total(), max_depth: s.max_depth };
    }

    /// Live slots whose cells overlap `region`, with all their ancestors; raises the slot
    /// count to cover them (slots only ever grow, so no full scan is needed).
    fn slots_in(&mut self, region: &Aabb) -> Vec<u32> {
        let mut out = Vec::new();
        if region.min.x > region.max.x {
            return out;
        }
        let tex = self.session.octex();
        let mut stack = vec![(Octex::ROOT, tex.root_cell())];
        while let Some((n, cell)) = stack.pop() {
            out.push(n.0);
            for (o, c) in tex.children(n) {
                let cc = cell.octant(o);
                if overlaps(&cc, region) {
                    stack.push((c, cc));
                }
            }
        }
        let top = out.iter().copied().max().unwrap_or(0) + 1;
        self.slots = self.slots.max(top);
        self.stats.nodes = tex.node_count();
        out
    }
}

/// [`Snapshot`] of the core: the session's shared copy of the tree.
struct TreeSnapshot(std::sync::Arc<Octex>);

impl Snapshot for TreeSnapshot {
    fn save(&self, path: &Path) -> Result<(), String> {
        octex::io::save(&self.0, path).map_err(|e| e.to_string())
    }
}

fn overlaps(a: &Aabb, b: &Aabb) -> bool {
    a.min.x <= b.max.x
        && a.max.x >= b.min.x
        && a.min.y <= b.max.y
        && a.max.y >= b.min.y
        && a.min.z <= b.max.z
        && a.max.z >= b.min.z
}

fn buffers(mesh: &Mesh) -> MeshBuffers {
    MeshBuffers {
        positions: mesh.positions.iter().flat_map(|p| p.to_array()).collect(),
        normals: mesh.normals.iter().flat_map(|n| n.to_array()).collect(),
        indices: mesh.triangles.iter().flatten().copied().collect(),
    }
}

/// The core's camera for a protocol camera.
pub fn to_camera(c: &Camera) -> paint::Camera {
    let mut cam = paint::Camera::new(c.eye.into(), c.target.into(), c.up.into(), c.width, c.height);
    cam.fov_y = c.fov_y;
    cam
}

/// The core's stroke for a protocol stroke.
pub fn to_stroke(s: &Stroke) -> paint::Stroke {
    let color = match s.color {
        Color::Scalar(v) => BrushColor::Scalar(v),
        Color::Rgb(c) => BrushColor::Rgb(c),
        Color::Rgba(c) => BrushColor::Rgba(c),
    };
    let brush = paint::Brush {
        channel: s.channel.clone(),
        color,
        radius: s.radius,
        hardness: s.hardness,
        opacity: s.opacity,
        spacing: s.spacing,
        mode: if s.mode == "erase" { BrushMode::Erase } else { BrushMode::Paint },
    };
    let points =
        s.points.iter().map(|p| StrokePoint { x: p[0], y: p[1], pressure: p.get(2).copied().unwrap_or(1.0) }).collect();
    paint::Stroke { brush, points, mirror: None, pieces: Vec::new() }
}

/// The core's settings for protocol settings.
pub fn to_settings(s: &Settings) -> paint::Settings {
    paint::Settings {
        max_depth: s.max_depth,
        max_nodes: s.max_nodes,
        frozen: s.frozen,
        normal_threshold_deg: s.normal_threshold_deg,
        ..paint::Settings::default()
    }
}

impl Engine for CoreEngine {
    fn mesh(&self) -> &MeshBuffers {
        &self.buffers
    }

    fn channels(&self) -> Vec<ChannelInfo> {
        self.octex()
            .channels()
            .into_iter()
            .map(|c| ChannelInfo {
                kind: if matches!(c.ty, ChannelType::F32) { "scalar" } else { "color" },
                name: c.name,
                default: c.default,
            })
            .collect()
    }

    fn root_cell(&self) -> ([f32; 3], f32) {
        let c = self.octex().root_cell();
        (c.min.to_array(), (c.max - c.min).max_element())
    }

    fn slot_count(&self) -> u32 {
        self.slots
    }

    fn write_node(&self, slot: u32, sink: &mut dyn NodeSink) -> bool {
        if slot >= self.slots {
            return false;
        }
        let n = NodeId(slot);
        let tex = self.octex();
        for (o, c) in tex.children(n) {
            sink.child(o, c.0);
        }
        let per_channel: Vec<Vec<(Option<Vec3>, octex::Value)>> =
            (0..tex.channel_count()).map(|c| tex.node_samples(n, c)).collect();
        let count = per_channel.first().map_or(0, |s| s.len());
        let mut values = Vec::with_capacity(per_channel.len());
        for k in 0..count {
            values.clear();
            values.extend(per_channel.iter().map(|s| s.get(k).map_or([0.0; 4], |v| v.1)));
            let normal = per_channel[0][k].0.map(|v| v.to_array());
            sink.sample(normal, &values);
        }
        true
    }

    fn apply_stroke(&mut self, camera: &Camera, stroke: &Stroke, settings: &Settings) -> Result<Applied, String> {
        stroke.validate(camera)?;
        let cam = to_camera(camera);
        let st = to_stroke(stroke);
        let set = to_settings(settings);
        let t = std::time::Instant::now();
        let report = self.session.apply_stroke(&cam, &st, &set).map_err(|e| e.to_string())?;
        let paint_ms = t.elapsed().as_secs_f64() * 1e3;
        let changed = self.slots_in(&report.dirty);
        let warning = if report.limit_hit {
            Some("the node limit was reached: detail stopped growing".to_string())
        } else if report.frozen_blocked {
            Some("frozen: paint recoloured existing cells only".to_string())
        } else {
            None
        };
        Ok(Applied {
            changed: Changed::Nodes(changed),
            added: report.nodes_added,
            removed: report.nodes_removed,
            warning,
            paint_ms,
        })
    }

    fn prepare_view(&mut self, camera: &Camera) -> Result<(), String> {
        self.session.prepare_view(&to_camera(camera)).map_err(|e| e.to_string())
    }

    fn undo(&mut self) -> Option<Changed> {
        let region = self.session.undo()?;
        Some(Changed::Nodes(self.slots_in(&region)))
    }

    fn redo(&mut self) -> Option<Changed> {
        let region = self.session.redo()?;
        Some(Changed::Nodes(self.slots_in(&region)))
    }

    fn settings(&self) -> Settings {
        let l = self.octex().limits();
        Settings {
            max_depth: Some(l.max_depth),
            max_nodes: Some(l.max_nodes),
            frozen: Some(l.frozen),
            normal_threshold_deg: Some(self.octex().normal_threshold_deg()),
        }
    }

    fn idle(&mut self) {
        // Off the pointer-to-pixel path: the copy the next stroke's undo step needs, and the
        // full statistics for the status bar.
        self.session.prepare();
        self.refresh_stats();
    }

    fn history(&self) -> (bool, bool) {
        (self.session.can_undo(), self.session.can_redo())
    }

    fn save(&self, path: &Path) -> Result<(), String> {
        octex::io::save(self.octex(), path).map_err(|e| e.to_string())
    }

    fn snapshot(&mut self) -> Box<dyn Snapshot> {
        Box::new(TreeSnapshot(self.session.snapshot()))
    }

    fn stats(&self) -> EngineStats {
        self.stats
    }

    fn sample(&self, p: [f32; 3], normal: Option<[f32; 3]>, channel: usize) -> [f32; 4] {
        self.octex().get_value(p.into(), normal.map(Vec3::from), channel)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::GpuPool;

    fn dab(e: &mut CoreEngine, x: f32, y: f32, color: [f32; 3]) -> Applied {
        let cam = Camera {
            eye: [0.0, 0.0, 3.0],
            target: [0.0; 3],
            up: [0.0, 1.0, 0.0],
            fov_y: 40.0,
            width: 400,
            height: 400,
        };
        let stroke: Stroke = serde_json::from_value(serde_json::json!({
            "color": color, "radius": 16, "points": [[x, y]]
        }))
        .unwrap();
        e.apply_stroke(&cam, &stroke, &Settings::default()).unwrap()
    }

    #[test]
    fn the_grid_names_the_deepest_node_of_each_top_cell() {
        use crate::gpu::{GRID_DEPTH, GRID_DEPTH_SHIFT, GRID_SIDE};
        let dir = tempfile::tempdir().unwrap();
        let mut e = CoreEngine::open("builtin:sphere", &dir.path().join("s.otx"), false).unwrap();
        let mut pool = GpuPool::new(&e);
        let mut deep = 0;
        for i in 0..8 {
            let a = dab(&mut e, 120.0 + 25.0 * i as f32, 200.0, [1.0, 0.0, 0.0]);
            pool.update(&e, &a.changed);
        }
        for z in 0..GRID_SIDE {
            for y in 0..GRID_SIDE {
                for x in 0..GRID_SIDE {
                    // Walk the node texels from the root along the cell's octants.
                    let (mut slot, mut depth) = (0u32, 0u32);
                    while depth < GRID_DEPTH {
                        let b = GRID_DEPTH - 1 - depth;
                        let o = ((x >> b) & 1) | ((y >> b) & 1) << 1 | ((z >> b) & 1) << 2;
                        let c = pool.node_texel(slot as usize * 8 + o);
                        if c == 0 {
                            break;
                        }
                        slot = c - 1;
                        depth += 1;
                    }
                    deep += usize::from(depth == GRID_DEPTH);
                    assert_eq!(pool.grid_texel(x, y, z), (slot + 1) | depth << GRID_DEPTH_SHIFT, "cell {x} {y} {z}");
                }
            }
        }
        assert!(deep > 0, "some cells reach the grid's depth");
    }

    #[test]
    fn a_dab_sends_only_a_few_rows() {
        let dir = tempfile::tempdir().unwrap();
        let mut e = CoreEngine::open("builtin:sphere", &dir.path().join("s.otx"), false).unwrap();
        for i in 0..6 {
            dab(&mut e, 150.0 + 20.0 * i as f32, 200.0, [1.0, 0.0, 0.0]);
        }
        let mut pool = GpuPool::new(&e);
        let full = pool.take_message(serde_json::json!({}), false).len();
        let a = dab(&mut e, 220.0, 160.0, [0.0, 0.0, 1.0]);
        pool.update(&e, &a.changed);
        let msg = pool.take_message(serde_json::json!({}), false);
        let Changed::Nodes(n) = &a.changed else { panic!() };
        eprintln!("nodes {} changed {} full {full} dab {}", e.stats().nodes, n.len(), msg.len());
        assert!(msg.len() * 4 < full, "a dab sent {} of {full} bytes", msg.len());
    }
}
