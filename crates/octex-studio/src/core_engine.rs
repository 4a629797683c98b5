//! The [`Engine`] of the studio: the core's mesh, tree, `.otx` I/O and paint engine, the same
//! code `octex paint` runs.

use std::path::Path;
use std::sync::Arc;

use glam::Vec3;
use octex::paint::{Session, StrokeReport};
use octex::{Aabb, ChannelDesc, ChannelType, Mesh, NodeId, Octex, Surface};

use crate::engine::{
    strip, Applied, Brush, Camera, Changed, ChannelInfo, Engine, EngineStats, MeshBuffers, Mirror, NodeSink, Settings,
    Snapshot, StrokePoint,
};

/// A model and its octex, painted with `octex::paint::Session` (which keeps the undo
/// journal, the projected surface of the last camera and the live stroke).
pub struct CoreEngine {
    mesh: Mesh,
    buffers: MeshBuffers,
    bounds: Aabb,
    session: Session,
    /// The session's generation when the open stroke began.
    begin_generation: u64,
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
        CoreEngine::open_with_undo_budget(model, otx, force, octex::paint::undo::DEFAULT_UNDO_BUDGET_BYTES)
    }

    /// [`CoreEngine::open`] keeping at most about `budget` bytes of undo snapshots.
    ///
    /// # Errors
    /// As [`CoreEngine::open`].
    pub fn open_with_undo_budget(model: &str, otx: &Path, force: bool, budget: usize) -> Result<CoreEngine, String> {
        let mesh = octex::mesh::load_model(model).map_err(|e| e.to_string())?;
        let tex = if otx.exists() {
            octex::io::load_for(otx, &mesh, force).map_err(|e| format!("{}: {e}", otx.display()))?
        } else {
            Octex::new(&Surface::new(&mesh), new_channels()).map_err(|e| e.to_string())?
        };
        Ok(CoreEngine::with_octex_and_budget(&mesh, tex, budget))
    }

    /// An engine for `mesh` painting `tex` (made for that mesh).
    pub fn with_octex(mesh: &Mesh, tex: Octex) -> CoreEngine {
        CoreEngine::with_octex_and_budget(mesh, tex, octex::paint::undo::DEFAULT_UNDO_BUDGET_BYTES)
    }

    fn with_octex_and_budget(mesh: &Mesh, tex: Octex, budget: usize) -> CoreEngine {
        let surface = Surface::new(mesh);
        let mut e = CoreEngine {
            mesh: mesh.clone(),
            buffers: buffers(mesh),
            bounds: mesh.bounds(),
            session: Session::with_undo_budget(tex, surface, budget),
            begin_generation: 0,
            slots: 1,
            stats: EngineStats::default(),
        };
        // The painter thread answers the pages: its strokes leave compaction to idle time.
        e.session.set_background_compaction(true);
        e.refresh_stats();
        e
    }

    /// The tree.
    pub fn octex(&self) -> &Octex {
        self.session.octex()
    }

    fn refresh_stats(&mut self) {
        let s = self.octex().stats();
        self.slots = s.slots as u32;
        self.stats = EngineStats {
            nodes: s.nodes,
            leaves: s.leaves,
            memory_bytes: s.memory.total(),
            max_depth: s.max_depth,
            undo_bytes: self.session.journal().bytes(),
            undo_steps: self.session.journal().undo_len() + self.session.journal().redo_len(),
        };
    }

    /// Live slots whose cells overlap `region`, with all their ancestors; raises the slot
    /// count to cover them (slots only ever grow, so no full scan is needed).
    fn slots_in(&mut self, region: &Aabb) -> Vec<u32> {
        let mut out = Vec::new();
        if region.is_empty() {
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

    /// What changed since generation `g`, as slots to rewrite.
    fn changed_since(&mut self, g: u64) -> Changed {
        match self.session.changes_since(g) {
            Some(region) if region.min.is_finite() && region.max.is_finite() => Changed::Nodes(self.slots_in(&region)),
            Some(region) if region.is_empty() => Changed::Nodes(Vec::new()),
            _ => {
                self.refresh_stats();
                Changed::All
            }
        }
    }
}

/// [`Snapshot`] of the core: the session's shared copy of the tree.
struct TreeSnapshot(Arc<Octex>);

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

fn warning(r: &StrokeReport) -> Option<String> {
    if r.limit_hit {
        Some("the node limit was reached: detail stopped growing".to_string())
    } else if r.frozen_blocked {
        Some("frozen: paint recoloured existing cells only".to_string())
    } else {
        None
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
                ty: c.ty.name().to_string(),
                name: c.name,
                default: c.default,
            })
            .collect()
    }

    fn root_cell(&self) -> ([f32; 3], f32) {
        let c = self.octex().root_cell();
        (c.min.to_array(), (c.max - c.min).max_element())
    }

    fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        (self.bounds.min.to_array(), self.bounds.max.to_array())
    }

    fn slot_count(&self) -> u32 {
        self.slots
    }

    fn depth(&self, slot: u32) -> u8 {
        self.octex().depth(NodeId(slot))
    }

    fn is_live(&self, slot: u32) -> bool {
        slot < self.slots && self.octex().is_live(NodeId(slot))
    }

    fn write_node(&self, slot: u32, sink: &mut dyn NodeSink) -> bool {
        // Free slots (octants without a child, pruned nodes) hold no node: the pool clears
        // them rather than sending whatever they held last.
        if !self.is_live(slot) {
            return false;
        }
        let n = NodeId(slot);
        let tex = self.octex();
        for (o, c) in tex.children(n) {
            sink.child(o, c.0);
        }
        let channels = tex.channel_count();
        let per_channel: Vec<Vec<(Option<Vec3>, octex::Value)>> =
            (0..channels).map(|c| tex.node_samples(n, c)).collect();
        let count = per_channel.first().map_or(0, |s| s.len());
        let mut values = Vec::with_capacity(channels);
        for k in 0..count {
            values.clear();
            values.extend(per_channel.iter().map(|s| s.get(k).map_or([0.0; 4], |v| v.1)));
            let normal = per_channel[0][k].0.map(|v| v.to_array());
            sink.sample(normal, &values);
        }
        values.clear();
        values.extend((0..channels).map(|c| tex.filtered_value(n, c)));
        let all = tex.child_mask(n) != 0 && tex.child_mask(n) == tex.potential_mask(n);
        sink.filtered(&values, all);
        for (normal, vals) in tex.filtered_sides(n) {
            sink.side(normal.map(|v| v.to_array()), &vals);
        }
        true
    }

    fn begin_stroke(
        &mut self,
        camera: &Camera,
        brush: &Brush,
        mirror: Option<Mirror>,
        settings: &Settings,
    ) -> Result<(), String> {
        self.begin_generation = self.session.generation();
        self.session.begin_stroke(camera, brush, mirror, settings).map_err(|e| strip(&e.to_string()).to_string())
    }

    fn extend_stroke(&mut self, points: &[StrokePoint], finish: bool) -> Result<Applied, String> {
        let g = self.session.generation();
        let t = std::time::Instant::now();
        let r = if finish { self.session.end_stroke(points) } else { self.session.extend_stroke(points) };
        let paint_ms = t.elapsed().as_secs_f64() * 1e3;
        let r = match r {
            Ok(r) => r,
            Err(e) => {
                // The session gave the stroke back: refresh what it had painted. The restored
                // tree may hold fewer slots than the stroke had made, so the slot count is
                // recounted (a stale one made the pool read past the tree and panic).
                let _ = self.changed_since(g);
                self.refresh_stats();
                return Err(strip(&e.to_string()).to_string());
            }
        };
        let changed = self.changed_since(g);
        Ok(Applied {
            changed,
            added: r.nodes_added,
            removed: r.nodes_removed,
            pixels: r.pixels_painted,
            recorded: finish && self.session.generation() != self.begin_generation,
            warning: warning(&r),
            paint_ms,
        })
    }

    fn cancel_stroke(&mut self) -> Option<Changed> {
        let g = self.session.generation();
        self.session.cancel_stroke()?;
        let changed = self.changed_since(g);
        // As after a failed stroke: the restored tree may be smaller.
        self.refresh_stats();
        Some(changed)
    }

    fn stroke_open(&self) -> bool {
        self.session.live_stroke().is_some()
    }

    fn prepare_view(&mut self, camera: &Camera) -> Result<(), String> {
        self.session.prepare_view(camera).map_err(|e| strip(&e.to_string()).to_string())
    }

    fn undo(&mut self) -> Option<Changed> {
        let g = self.session.generation();
        self.session.undo()?;
        Some(self.changed_since(g))
    }

    fn redo(&mut self) -> Option<Changed> {
        let g = self.session.generation();
        self.session.redo()?;
        Some(self.changed_since(g))
    }

    fn add_channel(&mut self, spec: &str) -> Result<(), String> {
        let desc = ChannelDesc::parse(spec).map_err(|e| e.to_string())?;
        let mut tex = self.session.octex().clone();
        tex.add_channel(desc).map_err(|e| strip(&e.to_string()).to_string())?;
        self.session.replace_octex(tex);
        self.refresh_stats();
        Ok(())
    }

    fn can_bake(&self) -> bool {
        self.mesh.uvs.is_some() && self.mesh.materials.iter().any(|m| m.texture.is_some())
    }

    fn bake(&mut self) -> Result<(), String> {
        if !self.can_bake() {
            return Err("this model has no UV texture to bake".into());
        }
        let tex = octex::bake::bake(&self.mesh, &octex::bake::BakeOptions::default()).map_err(|e| e.to_string())?;
        self.session.replace_octex(tex);
        self.refresh_stats();
        Ok(())
    }

    fn settings(&self) -> Settings {
        let l = self.octex().limits();
        Settings {
            max_depth: Some(l.max_depth),
            max_nodes: Some(l.max_nodes),
            frozen: Some(l.frozen),
            normal_threshold_deg: Some(self.octex().normal_threshold_deg()),
            ..Settings::default()
        }
    }

    fn idle(&mut self) {
        // Off the pointer-to-pixel path: the copy the next stroke's undo step needs, and the
        // full statistics for the status bar.
        if self.session.live_stroke().is_none() {
            self.session.prepare();
            self.refresh_stats();
        }
    }

    fn poll(&mut self) -> Option<Changed> {
        let g = self.session.generation();
        if !self.session.poll_compaction() {
            return None;
        }
        Some(self.changed_since(g))
    }

    fn poll_pending(&self) -> bool {
        self.session.compaction_pending()
    }

    fn history(&self) -> (bool, bool) {
        (self.session.can_undo(), self.session.can_redo())
    }

    fn save(&self, path: &Path) -> Result<(), String> {
        octex::io::save(self.octex(), path).map_err(|e| e.to_string())
    }

    fn snapshot(&mut self) -> Arc<dyn Snapshot> {
        Arc::new(TreeSnapshot(self.session.snapshot()))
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
        let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 400, 400);
        let brush = Brush { color: octex::paint::BrushColor::Rgb(color), radius: 16.0, ..Brush::default() };
        e.begin_stroke(&cam, &brush, None, &Settings::default()).unwrap();
        e.extend_stroke(&[StrokePoint::new(x, y)], true).unwrap()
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

    /// The GPU textures rebuilt from the pool's messages, as the page holds them.
    #[derive(Default)]
    struct PageTextures {
        width: usize,
        tex: [Vec<u32>; 5],
        channels: usize,
        cut: Option<u64>,
    }

    impl PageTextures {
        fn apply(&mut self, msg: &[u8]) {
            let (h, spans) = crate::gpu::decode_message(msg).unwrap();
            assert!(msg.len() <= crate::gpu::MAX_MESSAGE_BYTES, "a message of {} bytes", msg.len());
            self.width = h["width"].as_u64().unwrap() as usize;
            self.channels = h["channels"].as_u64().unwrap() as usize;
            self.cut = h["cut_depth"].as_u64();
            for (t, rows) in h["rows"].as_array().unwrap().iter().enumerate() {
                let per = if t == 2 || t == 3 { 4 } else { 1 };
                let n = rows.as_u64().unwrap() as usize * self.width * per;
                if h["full"] == true && h["part"] == 0 {
                    self.tex[t] = vec![0; n];
                } else {
                    self.tex[t].resize(n.max(self.tex[t].len()), 0);
                }
            }
            for (s, v) in spans {
                let per = if s.tex as usize == 2 || s.tex as usize == 3 { 4 } else { 1 };
                let a = s.start as usize * per;
                self.tex[s.tex as usize][a..a + v.len()].copy_from_slice(&v);
            }
        }

        fn half(&self, t: usize, texel: usize) -> [f32; 4] {
            let b = &self.tex[t][texel * 4..texel * 4 + 4];
            std::array::from_fn(|k| half::f16::from_bits(b[k] as u16).to_f32())
        }

        /// The shader's lookup (web/src/shaders/octex.glsl.ts), on the CPU.
        fn lookup(&self, tex: &Octex, p: Vec3, n: Vec3, width: f32, ch: usize) -> [f32; 4] {
            use crate::gpu::{INFO_ALL_CHILDREN, INFO_CUT};
            let c = self.channels;
            let st = 1 + 2 * c;
            let cos_t = tex.normal_threshold_deg().to_radians().cos();
            let q = tex.root_cube().lattice(p).unwrap();
            let size = tex.root_cube().size;
            let lod = if width > 0.0 { (size / width).log2().max(0.0) } else { f32::INFINITY };
            let (d0, t) = if lod.is_finite() { (lod.floor() as u32, lod - lod.floor()) } else { (u32::MAX - 1, 0.0) };
            // The shader's pickRecords: the closest tagged candidate within the threshold, else
            // the first untagged one, else the closest tagged one.
            let choose = |cands: &[([f32; 4], [f32; 4])]| {
                let (mut best, mut bi, mut untagged) = (f32::NEG_INFINITY, None, None);
                for (i, (tag, _)) in cands.iter().enumerate() {
                    if tag[3] < 1.5 {
                        untagged.get_or_insert(i);
                    } else {
                        let d = Vec3::new(tag[0], tag[1], tag[2]).dot(n);
                        if d > best {
                            best = d;
                            bi = Some(i);
                        }
                    }
                }
                match (bi, untagged) {
                    (Some(i), _) if best >= cos_t => i,
                    (_, Some(u)) => u,
                    (Some(i), None) => i,
                    _ => 0,
                }
            };
            let record = |r: usize| (self.half(3, r * (1 + c)), self.half(3, r * (1 + c) + 1 + ch));
            let filtered = |g: usize| {
                let (start, extras, sides) = crate::gpu::info_records(self.tex[1][g]);
                if sides == 0 {
                    return self.half(2, g * st + 1 + c + ch);
                }
                let cands: Vec<_> = (start + extras..start + extras + sides).map(record).collect();
                cands[choose(&cands)].1
            };
            let pick = |g: usize| {
                let (start, count, _) = crate::gpu::info_records(self.tex[1][g]);
                let mut cands = vec![(self.half(2, g * st), self.half(2, g * st + 1 + ch))];
                cands.extend((start..start + count).map(record));
                cands[choose(&cands)].1
            };
            let lerp = |a: [f32; 4], b: [f32; 4]| std::array::from_fn(|k| a[k] + (b[k] - a[k]) * t);
            let (mut g, mut depth) = (0usize, 0u32);
            let mut v0 = None;
            loop {
                let kids = &self.tex[0][g * 8..g * 8 + 8];
                let info = self.tex[1][g];
                let leaf = kids.iter().all(|&k| k == 0);
                let value = |g: usize| if leaf && info & INFO_CUT == 0 { pick(g) } else { filtered(g) };
                if depth == d0 {
                    v0 = Some(value(g));
                }
                if depth == d0 + 1 || leaf {
                    let v1 = value(g);
                    return lerp(v0.unwrap_or(v1), v1);
                }
                let b = 20 - depth;
                let o = ((q[0] >> b) & 1 | ((q[1] >> b) & 1) << 1 | ((q[2] >> b) & 1) << 2) as usize;
                if kids[o] == 0 {
                    let v1 = if info & (INFO_ALL_CHILDREN | INFO_CUT) != 0 { filtered(g) } else { pick(g) };
                    return lerp(v0.unwrap_or(v1), v1);
                }
                g = kids[o] as usize - 1;
                depth += 1;
            }
        }
    }

    /// Surface points (inside triangles) with their normals, facing +z.
    fn front_points(mesh: &Mesh) -> Vec<(Vec3, Vec3)> {
        let mut out = Vec::new();
        for t in 0..mesh.triangles.len() {
            let [a, b, c] = mesh.triangle(t);
            let Some(n) = (b - a).cross(c - a).try_normalize() else { continue };
            if n.z > 0.3 {
                for (u, v) in [(0.2, 0.3), (0.6, 0.1)] {
                    out.push((a + (b - a) * u + (c - a) * v, n));
                }
            }
        }
        out
    }

    fn painted_sphere() -> (CoreEngine, Mesh) {
        let mesh = octex::mesh::builtin("sphere").unwrap();
        let surface = Surface::new(&mesh);
        let tex = Octex::new(
            &surface,
            vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0]), ChannelDesc::scalar("height", 0.25)],
        )
        .unwrap();
        let mut e = CoreEngine::with_octex(&mesh, tex);
        let cam = Camera::new(Vec3::new(0.2, 0.1, 3.0), Vec3::ZERO, Vec3::Y, 400, 400);
        for (i, (color, ch, r)) in [
            (octex::paint::BrushColor::Rgb([1.0, 0.1, 0.0]), "diffuse", 40.0),
            (octex::paint::BrushColor::Rgb([0.0, 0.3, 1.0]), "diffuse", 6.0),
            (octex::paint::BrushColor::Scalar(0.9), "height", 25.0),
        ]
        .into_iter()
        .enumerate()
        {
            let brush = Brush { channel: ch.into(), color, radius: r, hardness: 0.4, ..Brush::default() };
            e.begin_stroke(&cam, &brush, None, &Settings::default()).unwrap();
            let pts: Vec<StrokePoint> =
                (0..12).map(|k| StrokePoint::new(120.0 + 14.0 * k as f32, 170.0 + 20.0 * i as f32)).collect();
            e.extend_stroke(&pts, true).unwrap();
        }
        e.refresh_stats();
        (e, mesh)
    }

    #[test]
    fn the_page_textures_answer_filtered_lookups_as_the_tree_does() {
        let (e, mesh) = painted_sphere();
        let mut page = PageTextures::default();
        let mut pool = GpuPool::new(&e);
        for m in pool.take_messages(serde_json::json!({}), false) {
            page.apply(&m);
        }
        let tex = e.octex();
        let pts = front_points(&mesh);
        let (mut n, mut worst, mut sided) = (0, 0f32, 0);
        for (i, &(p, nrm)) in pts.iter().enumerate() {
            let width = [0.0, 1e-3, 0.004, 0.013, 0.05, 0.3][i % 6];
            for ch in 0..2 {
                let want = tex.get_filtered(p, Some(nrm), width, ch);
                let got = page.lookup(tex, p, nrm, width, ch);
                let d = (0..4).map(|k| (want[k] - got[k]).abs()).fold(0.0, f32::max);
                worst = worst.max(d);
                n += 1;
                assert!(d < 2e-3, "{p} width {width} channel {ch}: tree {want:?}, page {got:?}");
                // Lookups where a thin part's side record, not the mean of its sides, answers.
                let mean = tex.get_filtered_all_sides(p, Some(nrm), width, ch);
                sided += usize::from((0..4).any(|k| (mean[k] - want[k]).abs() > 1e-2));
            }
        }
        eprintln!("{n} lookups, worst difference {worst}, {sided} read a side record");
        assert!(n > 1000 && e.stats().nodes > 1000);
        // (Side records: the wing's test below. On this sphere the untagged samples face
        // their cells' way too (issue 16), so a cell's front-facing surface is one side: at
        // the footprints here, below depth 2, no side record differs from the mean.)
    }

    /// The built-in wing painted red from above and blue from below, over its whole surface.
    fn painted_wing() -> (CoreEngine, Mesh) {
        let mesh = octex::mesh::builtin("wing").unwrap();
        let surface = Surface::new(&mesh);
        let tex = Octex::new(&surface, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])]).unwrap();
        let mut e = CoreEngine::with_octex(&mesh, tex);
        for (eye, color) in [(Vec3::new(0.1, 4.0, 0.2), [1.0, 0.0, 0.0]), (Vec3::new(0.1, -4.0, 0.2), [0.0, 0.0, 1.0])]
        {
            let cam = Camera::new(eye, Vec3::ZERO, Vec3::Z, 300, 300);
            let brush =
                Brush { color: octex::paint::BrushColor::Rgb(color), radius: 40.0, hardness: 1.0, ..Brush::default() };
            e.begin_stroke(&cam, &brush, None, &Settings::default()).unwrap();
            let pts: Vec<StrokePoint> = (0..16)
                .flat_map(|y| (0..16).map(move |x| StrokePoint::new(10.0 + 18.0 * x as f32, 10.0 + 18.0 * y as f32)))
                .collect();
            e.extend_stroke(&pts, true).unwrap();
        }
        e.refresh_stats();
        (e, mesh)
    }

    #[test]
    fn the_page_textures_read_a_thin_wings_side_records_as_the_tree_does() {
        let (e, mesh) = painted_wing();
        let tex = e.octex();
        let root = tex.root_cube().size;
        // Points on both faces, with their normals (the wing's faces are y-up and y-down).
        let mut pts = Vec::new();
        for t in 0..mesh.triangles.len() {
            let [a, b, c] = mesh.triangle(t);
            let Some(n) = (b - a).cross(c - a).try_normalize() else { continue };
            if n.y.abs() > 0.9 && t % 3 == 0 {
                pts.push(((a + b + c) / 3.0, n));
            }
        }
        for max_rows in [crate::gpu::DEFAULT_MAX_ROWS, 4] {
            let mut pool = GpuPool::with_max_rows(&e, max_rows);
            let mut page = PageTextures::default();
            for m in pool.take_messages(serde_json::json!({}), false) {
                page.apply(&m);
            }
            for t in 0..4 {
                let per = if t == 2 || t == 3 { 4 } else { 1 };
                assert!(page.tex[t].len() <= pool.max_rows() as usize * page.width * per, "texture {t}");
            }
            if max_rows != crate::gpu::DEFAULT_MAX_ROWS {
                // (A cut this coarse shows its own level; the bound is what is checked.)
                assert!(page.cut.is_some());
                continue;
            }
            let (mut sided, mut n) = (0, 0);
            for &(p, nrm) in &pts {
                for d in 0..8 {
                    let width = root / (1u32 << d) as f32;
                    let want = tex.get_filtered(p, Some(nrm), width, 0);
                    let got = page.lookup(tex, p, nrm, width, 0);
                    assert!(
                        (0..4).all(|k| (want[k] - got[k]).abs() < 2e-3),
                        "{p} {nrm} depth {d}: {want:?} vs {got:?}"
                    );
                    let mean = tex.get_filtered_all_sides(p, Some(nrm), width, 0);
                    sided += usize::from((0..4).any(|k| (mean[k] - want[k]).abs() > 0.1));
                    n += 1;
                }
            }
            eprintln!("{n} wing lookups, {sided} read a side record");
            assert!(n > 500 && sided > n / 10, "{sided} of {n}");
        }
    }

    #[test]
    fn past_the_extras_bound_a_node_shows_its_primary_sample_and_the_others_read_as_the_tree() {
        let (e, mesh) = painted_wing();
        let tex = e.octex();
        // Records each live node needs: its samples past the primary, and its side records.
        #[derive(Default)]
        struct Records(usize, usize);
        impl NodeSink for Records {
            fn child(&mut self, _: usize, _: u32) {}
            fn sample(&mut self, _: Option<[f32; 3]>, _: &[[f32; 4]]) {
                self.0 += 1;
            }
            fn filtered(&mut self, _: &[[f32; 4]], _: bool) {}
            fn side(&mut self, _: Option<[f32; 3]>, _: &[[f32; 4]]) {
                self.1 += 1;
            }
        }
        let need: std::collections::HashMap<u32, usize> = (0..e.slot_count())
            .filter_map(|s| {
                let mut r = Records::default();
                e.write_node(s, &mut r).then(|| (s, r.0.saturating_sub(1).min(15) + r.1.min(15)))
            })
            .filter(|&(_, k)| k > 0)
            .collect();
        let total: usize = need.values().sum();
        assert!(need.len() > 50, "{} nodes with records", need.len());
        let limit = total / 2;
        let mut pool = GpuPool::with_limits(&e, crate::gpu::DEFAULT_MAX_ROWS, limit);
        let mut page = PageTextures::default();
        for m in pool.take_messages(serde_json::json!({}), false) {
            page.apply(&m);
        }
        // Each node shows all its records or none, within the bound.
        let (mut shown, mut placed) = (0, 0);
        for (&s, &k) in &need {
            let (start, extras, sides) = crate::gpu::info_records(page.tex[1][s as usize]);
            assert!(extras + sides == 0 || extras + sides == k, "slot {s}: {extras} + {sides} of {k}");
            if extras + sides > 0 {
                assert!(start + k <= limit, "slot {s}: records {start}.. past the bound {limit}");
                shown += 1;
                placed += k;
            }
        }
        assert!(
            placed <= limit && shown > 0 && shown < need.len(),
            "{shown} of {} nodes, {placed} records",
            need.len()
        );
        // Finest lookups at leaves: a leaf without its records reads its primary sample, any
        // other as the tree answers (the facing one of its samples).
        let (mut cut_off, mut whole, mut differs) = (0, 0, 0);
        for t in 0..mesh.triangles.len() {
            let [a, b, c] = mesh.triangle(t);
            let Some(nrm) = (b - a).cross(c - a).try_normalize() else { continue };
            for (u, v) in [(1.0 / 3.0, 1.0 / 3.0), (0.6, 0.2), (0.15, 0.7)] {
                let p = a + (b - a) * u + (c - a) * v;
                let (leaf, _, _) = tex.probe_leaf(p);
                if !tex.is_leaf(leaf) {
                    continue;
                }
                let (_, extras, sides) = crate::gpu::info_records(page.tex[1][leaf.0 as usize]);
                let lacks = need.contains_key(&leaf.0) && extras + sides == 0;
                let want = if lacks { tex.node_samples(leaf, 0)[0].1 } else { tex.get_filtered(p, Some(nrm), 0.0, 0) };
                let got = page.lookup(tex, p, nrm, 0.0, 0);
                assert!(
                    (0..4).all(|k| (want[k] - got[k]).abs() < 2e-3),
                    "{p} {nrm}: {want:?} vs {got:?} (lacks {lacks})"
                );
                if lacks {
                    cut_off += 1;
                    let facing = tex.get_filtered(p, Some(nrm), 0.0, 0);
                    differs += usize::from((0..4).any(|k| (facing[k] - want[k]).abs() > 0.1));
                } else if need.contains_key(&leaf.0) {
                    whole += 1;
                }
            }
        }
        eprintln!(
            "{cut_off} lookups at leaves past the bound ({differs} of them where the facing sample \
             is another colour), {whole} at leaves with their records"
        );
        assert!(cut_off > 10 && whole > 10 && differs > 0, "{cut_off} / {whole} / {differs}");
    }

    #[test]
    fn a_tree_too_large_for_the_textures_is_shown_as_a_cut() {
        let (e, mesh) = painted_sphere();
        // Room for about 700 of the tree's nodes.
        let mut pool = GpuPool::with_max_rows(&e, 3);
        let mut page = PageTextures::default();
        for m in pool.take_messages(serde_json::json!({}), false) {
            page.apply(&m);
        }
        let cut = page.cut.expect("a cut") as u8;
        // Every texture but the fixed grid within the bound, the extra records included.
        for t in 0..4 {
            let per = if t == 2 || t == 3 { 4 } else { 1 };
            let most = pool.max_rows() as usize * page.width * per;
            assert!(page.tex[t].len() <= most, "texture {t}: {} texels", page.tex[t].len() / per);
        }
        assert!(cut >= 3 && e.stats().max_depth > cut, "cut at {cut}");
        let tex = e.octex();
        let size = tex.root_cube().size;
        let cell = size / (1u32 << cut) as f32;
        for (p, nrm) in front_points(&mesh) {
            for ch in 0..2 {
                // Coarser than the cut: what the whole tree shows; finer: the cut's level.
                let want = tex.get_filtered(p, Some(nrm), cell * 2.0, ch);
                let got = page.lookup(tex, p, nrm, cell * 2.0, ch);
                assert!((0..4).all(|k| (want[k] - got[k]).abs() < 2e-3), "{p}: {want:?} vs {got:?}");
                let want = tex.get_filtered(p, Some(nrm), cell, ch);
                let got = page.lookup(tex, p, nrm, 0.0, ch);
                assert!((0..4).all(|k| (want[k] - got[k]).abs() < 2e-3), "{p} fine: {want:?} vs {got:?}");
            }
        }
    }

    #[test]
    fn updates_rebuild_the_pool_exactly_and_small_strokes_send_little() {
        let dir = tempfile::tempdir().unwrap();
        let mut e = CoreEngine::open("builtin:sphere", &dir.path().join("s.otx"), false).unwrap();
        let mut pool = GpuPool::new(&e);
        let mut page = PageTextures::default();
        for m in pool.take_messages(serde_json::json!({}), false) {
            page.apply(&m);
        }
        let mut sizes = Vec::new();
        for i in 0..12 {
            let a = dab(&mut e, 120.0 + 15.0 * i as f32, 200.0 + 5.0 * (i % 3) as f32, [i as f32 / 12.0, 0.0, 1.0]);
            pool.update(&e, &a.changed);
            let msgs = pool.take_messages(serde_json::json!({}), false);
            sizes.push(msgs.iter().map(Vec::len).sum::<usize>());
            for m in msgs {
                page.apply(&m);
            }
            if i == 6 {
                if let Some(c) = e.undo() {
                    pool.update(&e, &c);
                }
                for m in pool.take_messages(serde_json::json!({}), false) {
                    page.apply(&m);
                }
            }
        }
        // What the page holds is the server's mirror, texel for texel.
        let mut again = PageTextures::default();
        for m in pool.take_messages(serde_json::json!({}), true) {
            again.apply(&m);
        }
        for t in 0..5 {
            let n = again.tex[t].len();
            assert_eq!(page.tex[t][..n], again.tex[t][..], "texture {t}");
            assert!(page.tex[t][n..].iter().all(|&v| v == 0));
        }
        eprintln!("bytes per dab: {sizes:?}");
        assert!(sizes.iter().skip(1).all(|&b| b < 64 << 10), "{sizes:?}");
    }

    #[test]
    fn a_background_compaction_reaches_the_page_at_a_poll() {
        let dir = tempfile::tempdir().unwrap();
        let mut e = CoreEngine::open("builtin:sphere", &dir.path().join("s.otx"), false).unwrap();
        e.session.set_compaction(Some(octex::CompactPolicy { ratio: 0.0, min_slots: 1 }));
        let mut pool = GpuPool::new(&e);
        let mut page = PageTextures::default();
        for m in pool.take_messages(serde_json::json!({}), false) {
            page.apply(&m);
        }
        let mut swaps = 0;
        for i in 0..6 {
            let a = dab(&mut e, 120.0 + 25.0 * i as f32, 200.0, [1.0, i as f32 / 6.0, 0.0]);
            pool.update(&e, &a.changed);
            // The stroke call left the compaction to the background.
            assert!(e.octex().scattered_slots() > 0 && e.poll_pending());
            // (The last dab comes after a compaction: its slots are the new layout's.)
            if i % 2 == 0 {
                // Idle time until it is in place (a stale one is dropped and started again).
                let t = std::time::Instant::now();
                let changed = loop {
                    if let Some(c) = e.poll() {
                        break c;
                    }
                    assert!(e.poll_pending() && t.elapsed().as_secs() < 120, "no compaction came");
                    std::thread::sleep(std::time::Duration::from_millis(1));
                };
                assert!(matches!(changed, Changed::All));
                assert_eq!(e.octex().scattered_slots(), 0);
                pool.update(&e, &changed);
                swaps += 1;
            }
            for m in pool.take_messages(serde_json::json!({}), false) {
                page.apply(&m);
            }
        }
        assert_eq!(swaps, 3);
        // The nodes the page reaches from the root are those a page opened now gets (the
        // old layout's slots would give wrong children), and it shows the tree.
        let mut again = PageTextures::default();
        for m in GpuPool::new(&e).take_messages(serde_json::json!({}), true) {
            again.apply(&m);
        }
        let mut stack = vec![0usize];
        let mut reached = 0;
        while let Some(g) = stack.pop() {
            reached += 1;
            assert_eq!(page.tex[0][g * 8..g * 8 + 8], again.tex[0][g * 8..g * 8 + 8], "children of {g}");
            stack.extend(again.tex[0][g * 8..g * 8 + 8].iter().filter(|&&k| k != 0).map(|&k| k as usize - 1));
        }
        assert_eq!(reached, e.octex().node_count());
        let mesh = e.mesh.clone();
        let tex = e.octex();
        for (p, nrm) in front_points(&mesh) {
            let want = tex.get_filtered(p, Some(nrm), 0.0, 0);
            let got = page.lookup(tex, p, nrm, 0.0, 0);
            assert!((0..4).all(|k| (want[k] - got[k]).abs() < 2e-3), "{p}: {want:?} vs {got:?}");
        }
    }
    #[test]
    fn free_slots_are_sent_blank_and_live_ones_whole() {
        // Dabs grow the tree, painting the same place white again prunes it: blocks keep
        // free octants and freed slots. Oracle: the nodes a walk from the root reaches.
        let dir = tempfile::tempdir().unwrap();
        let mut e = CoreEngine::open("builtin:sphere", &dir.path().join("s.otx"), false).unwrap();
        for i in 0..6 {
            dab(&mut e, 150.0 + 20.0 * i as f32, 200.0, [1.0, 0.0, 0.0]);
        }
        for i in 0..3 {
            dab(&mut e, 150.0 + 20.0 * i as f32, 200.0, [1.0, 1.0, 1.0]);
        }
        let tex = e.octex();
        let mut reachable = std::collections::HashSet::new();
        let mut stack = vec![Octex::ROOT];
        while let Some(n) = stack.pop() {
            reachable.insert(n.0);
            stack.extend(tex.children(n).map(|(_, c)| c));
        }
        let slots = e.slot_count();
        assert!(
            slots as usize > reachable.len() + 100,
            "free slots to tell apart: {slots} slots, {} nodes",
            reachable.len()
        );
        struct Count(usize);
        impl NodeSink for Count {
            fn child(&mut self, _: usize, _: u32) {}
            fn sample(&mut self, _: Option<[f32; 3]>, _: &[[f32; 4]]) {
                self.0 += 1;
            }
            fn filtered(&mut self, _: &[[f32; 4]], _: bool) {}
        }
        for s in 0..slots + 10 {
            let mut c = Count(0);
            let live = reachable.contains(&s);
            assert_eq!(e.is_live(s), live, "slot {s}");
            assert_eq!(e.write_node(s, &mut c), live, "slot {s}");
            assert_eq!(c.0 > 0, live, "slot {s} wrote {} samples", c.0);
        }
        // The pool's info texel is blank exactly on the free slots.
        let mut pool = GpuPool::new(&e);
        let mut page = PageTextures::default();
        for m in pool.take_messages(serde_json::json!({}), true) {
            page.apply(&m);
        }
        for s in 0..slots as usize {
            let blank = page.tex[0][s * 8..s * 8 + 8].iter().all(|&k| k == 0) && page.tex[1][s] == 0;
            if !reachable.contains(&(s as u32)) {
                assert!(blank, "free slot {s} was sent as a node");
            }
        }
    }
}
