//! A stand-in engine used until the core's tree, `.otx` I/O and paint engine land: a plain
//! octree painted with spheres around ray hits. It exists so that the server, the protocol
//! and the page can be built and tested now; `core_engine.rs` replaces it.

use std::io::{Read, Write};
use std::path::Path;

use glam::Vec3;

use crate::engine::{
    Applied, Camera, ChannelInfo, Changed, Engine, EngineStats, MeshBuffers, NodeSink, Settings,
    Stroke,
};

const NONE: u32 = u32::MAX;
const MAGIC: &[u8; 8] = b"OTXPLACE";

#[derive(Clone, PartialEq)]
struct Node {
    children: [u32; 8],
    value: [f32; 4],
}

/// The placeholder document.
pub struct Placeholder {
    mesh: MeshBuffers,
    root_min: Vec3,
    root_size: f32,
    nodes: Vec<Node>,
    undo: Vec<Vec<Node>>,
    redo: Vec<Vec<Node>>,
}

/// Loads `builtin:NAME` (a sphere) or an OFF file.
pub fn load_mesh(spec: &str) -> Result<MeshBuffers, String> {
    if spec.starts_with("builtin:") {
        return Ok(sphere(48, 24));
    }
    let text = std::fs::read_to_string(spec).map_err(|e| format!("{spec}: {e}"))?;
    parse_off(&text).map_err(|e| format!("{spec}: {e}"))
}

/// Parses an OFF mesh (triangulating polygons as fans) and computes vertex normals.
pub fn parse_off(text: &str) -> Result<MeshBuffers, String> {
    let mut tok = text
        .lines()
        .map(|l| l.split('#').next().unwrap_or(""))
        .flat_map(|l| l.split_whitespace());
    if tok.next() != Some("OFF") {
        return Err("not an OFF file".into());
    }
    let mut num = |what: &str| -> Result<f64, String> {
        tok.next().and_then(|t| t.parse::<f64>().ok()).ok_or(format!("bad {what}"))
    };
    let nv = num("vertex count")? as usize;
    let nf = num("face count")? as usize;
    num("edge count")?;
    if nv > 50_000_000 || nf > 50_000_000 {
        return Err("too large".into());
    }
    let mut m = MeshBuffers::default();
    for _ in 0..nv * 3 {
        m.positions.push(num("vertex")? as f32);
    }
    for _ in 0..nf {
        let k = num("face")? as usize;
        let mut f = Vec::with_capacity(k.min(64));
        for _ in 0..k {
            let i = num("index")? as u32;
            if i as usize >= nv {
                return Err("index out of range".into());
            }
            f.push(i);
        }
        for j in 1..k.saturating_sub(1) {
            m.indices.extend_from_slice(&[f[0], f[j], f[j + 1]]);
        }
    }
    compute_normals(&mut m);
    Ok(m)
}

fn compute_normals(m: &mut MeshBuffers) {
    let p = |i: u32| {
        let i = i as usize * 3;
        Vec3::new(m.positions[i], m.positions[i + 1], m.positions[i + 2])
    };
    let mut n = vec![Vec3::ZERO; m.positions.len() / 3];
    for t in m.indices.chunks(3) {
        let f = (p(t[1]) - p(t[0])).cross(p(t[2]) - p(t[0]));
        for &i in t {
            n[i as usize] += f;
        }
    }
    m.normals = n.iter().flat_map(|v| v.normalize_or_zero().to_array()).collect();
}

fn sphere(seg: u32, rings: u32) -> MeshBuffers {
    let mut m = MeshBuffers::default();
    for r in 0..=rings {
        let th = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..=seg {
            let ph = std::f32::consts::TAU * s as f32 / seg as f32;
            m.positions.extend_from_slice(&[th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()]);
        }
    }
    for r in 0..rings {
        for s in 0..seg {
            let a = r * (seg + 1) + s;
            let b = a + seg + 1;
            m.indices.extend_from_slice(&[a, a + 1, b, a + 1, b + 1, b]);
        }
    }
    compute_normals(&mut m);
    m
}

impl Placeholder {
    /// A white octex for `mesh`, or the one saved at `path` when it exists.
    pub fn open(mesh: MeshBuffers, path: &Path) -> Result<Self, String> {
        let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
        for p in mesh.positions.chunks(3) {
            let v = Vec3::new(p[0], p[1], p[2]);
            lo = lo.min(v);
            hi = hi.max(v);
        }
        let size = (hi - lo).max_element().max(1e-6) * 1.02;
        let root_min = (lo + hi) * 0.5 - Vec3::splat(size * 0.5);
        let mut doc = Placeholder {
            mesh,
            root_min,
            root_size: size,
            nodes: vec![Node { children: [NONE; 8], value: [1.0, 1.0, 1.0, 1.0] }],
            undo: Vec::new(),
            redo: Vec::new(),
        };
        if path.exists() {
            doc.nodes = read_nodes(path)?;
        }
        Ok(doc)
    }

    fn ray(&self, cam: &Camera, x: f32, y: f32) -> Option<(Vec3, f32, Vec3)> {
        let eye = Vec3::from(cam.eye);
        let f = (Vec3::from(cam.target) - eye).normalize_or_zero();
        let r = f.cross(Vec3::from(cam.up)).normalize_or_zero();
        let u = r.cross(f);
        let th = (cam.fov_y.to_radians() * 0.5).tan();
        let (w, h) = (cam.width as f32, cam.height as f32);
        let sx = (2.0 * x / w - 1.0) * th * w / h;
        let sy = (1.0 - 2.0 * y / h) * th;
        let d = (f + r * sx + u * sy).normalize();
        let p = |i: u32| {
            let i = i as usize * 3;
            Vec3::new(self.mesh.positions[i], self.mesh.positions[i + 1], self.mesh.positions[i + 2])
        };
        let mut best: Option<(f32, Vec3)> = None;
        for t in self.mesh.indices.chunks(3) {
            let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
            let (e1, e2) = (b - a, c - a);
            let pv = d.cross(e2);
            let det = e1.dot(pv);
            if det.abs() < 1e-12 {
                continue;
            }
            let tv = eye - a;
            let uu = tv.dot(pv) / det;
            if !(0.0..=1.0).contains(&uu) {
                continue;
            }
            let qv = tv.cross(e1);
            let vv = d.dot(qv) / det;
            if vv < 0.0 || uu + vv > 1.0 {
                continue;
            }
            let tt = e2.dot(qv) / det;
            if tt > 0.0 && best.is_none_or(|(bt, _)| tt < bt) {
                best = Some((tt, e1.cross(e2).normalize_or_zero()));
            }
        }
        best.map(|(t, n)| (eye + d * t, t * 2.0 * th / h, n))
    }

    fn dab(&mut self, hit: Vec3, n: Vec3, r: f32, px: f32, s: &Stroke, a: f32, set: &Settings) {
        let mut stack = vec![(0u32, self.root_min, self.root_size, 0u8)];
        let color = if s.mode == "erase" { [1.0; 3] } else { s.color };
        while let Some((id, min, size, depth)) = stack.pop() {
            let c = min + Vec3::splat(size * 0.5);
            let half_diag = size * 0.87;
            let d = (c - hit).length();
            if d > r + half_diag || (c - hit).dot(n).abs() > half_diag + px {
                continue;
            }
            let uniform = d + half_diag < r * s.hardness;
            let leaf = self.nodes[id as usize].children == [NONE; 8];
            let can_split = !set.frozen
                && depth < set.max_depth
                && size > px
                && self.nodes.len() + 8 <= set.max_nodes
                && !uniform;
            if leaf && can_split {
                let v = self.nodes[id as usize].value;
                for o in 0..8 {
                    let k = self.nodes.len() as u32;
                    self.nodes.push(Node { children: [NONE; 8], value: v });
                    self.nodes[id as usize].children[o] = k;
                }
            }
            let node = self.nodes[id as usize].clone();
            if node.children == [NONE; 8] {
                let t = (d / r).clamp(0.0, 1.0);
                let fall = if t <= s.hardness {
                    1.0
                } else {
                    1.0 - (t - s.hardness) / (1.0 - s.hardness).max(1e-6)
                };
                let alpha = a * fall;
                let v = &mut self.nodes[id as usize].value;
                for k in 0..3 {
                    v[k] += (color[k] - v[k]) * alpha;
                }
                continue;
            }
            for o in 0..8 {
                if node.children[o] != NONE {
                    let off = Vec3::new((o & 1) as f32, ((o >> 1) & 1) as f32, (o >> 2) as f32);
                    stack.push((node.children[o], min + off * size * 0.5, size * 0.5, depth + 1));
                }
            }
        }
    }
}

fn read_nodes(path: &Path) -> Result<Vec<Node>, String> {
    let err = |e: String| format!("{}: {e}", path.display());
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| err(e.to_string()))?;
    if bytes.len() < 12 || &bytes[..8] != MAGIC {
        return Err(err("not a placeholder octex".into()));
    }
    let n = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize;
    let rec = 8 * 4 + 16;
    if bytes.len() != 12 + n * rec || n == 0 {
        return Err(err("truncated".into()));
    }
    let w = |o: usize| [bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]];
    let mut nodes = Vec::with_capacity(n);
    for i in 0..n {
        let o = 12 + i * rec;
        let mut children = [NONE; 8];
        for (k, c) in children.iter_mut().enumerate() {
            *c = u32::from_le_bytes(w(o + 4 * k));
            if *c != NONE && *c as usize >= n {
                return Err(err("bad child".into()));
            }
        }
        let mut value = [0f32; 4];
        for (k, v) in value.iter_mut().enumerate() {
            *v = f32::from_le_bytes(w(o + 32 + 4 * k));
        }
        nodes.push(Node { children, value });
    }
    Ok(nodes)
}

impl Engine for Placeholder {
    fn mesh(&self) -> &MeshBuffers {
        &self.mesh
    }
    fn channels(&self) -> Vec<ChannelInfo> {
        vec![ChannelInfo { name: "diffuse".into(), kind: "color", default: [1.0; 4] }]
    }
    fn root_cell(&self) -> ([f32; 3], f32) {
        (self.root_min.to_array(), self.root_size)
    }
    fn slot_count(&self) -> u32 {
        self.nodes.len() as u32
    }
    fn write_node(&self, slot: u32, sink: &mut dyn NodeSink) -> bool {
        let Some(n) = self.nodes.get(slot as usize) else { return false };
        for (o, &c) in n.children.iter().enumerate() {
            if c != NONE {
                sink.child(o, c);
            }
        }
        sink.sample(None, &[n.value]);
        true
    }
    fn apply_stroke(&mut self, cam: &Camera, s: &Stroke, set: &Settings) -> Result<Applied, String> {
        s.validate(cam)?;
        let before = self.nodes.clone();
        let n0 = self.nodes.len();
        let step = (s.radius * s.spacing).max(0.5);
        let mut dabs = vec![s.points[0].clone()];
        for w in s.points.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
            let k = (len / step).floor() as usize;
            for i in 1..=k.min(100_000) {
                let t = i as f32 * step / len;
                let pa = a.get(2).copied().unwrap_or(1.0);
                let pb = b.get(2).copied().unwrap_or(1.0);
                dabs.push(vec![a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, pa + (pb - pa) * t]);
            }
        }
        for d in &dabs {
            let pr = d.get(2).copied().unwrap_or(1.0).clamp(0.0, 1.0);
            if let Some((hit, px, n)) = self.ray(cam, d[0], d[1]) {
                self.dab(hit, n, s.radius * pr * px, px, s, s.opacity * pr, set);
            }
        }
        let mut changed: Vec<u32> =
            (0..self.nodes.len()).filter(|&i| i >= n0 || self.nodes[i] != before[i]).map(|i| i as u32).collect();
        changed.sort_unstable();
        self.undo.push(before);
        self.redo.clear();
        Ok(Applied { changed: Changed::Nodes(changed), added: self.nodes.len() - n0, removed: 0, warning: None })
    }
    fn undo(&mut self) -> Option<Changed> {
        let prev = self.undo.pop()?;
        self.redo.push(std::mem::replace(&mut self.nodes, prev));
        Some(Changed::All)
    }
    fn redo(&mut self) -> Option<Changed> {
        let next = self.redo.pop()?;
        self.undo.push(std::mem::replace(&mut self.nodes, next));
        Some(Changed::All)
    }
    fn history(&self) -> (bool, bool) {
        (!self.undo.is_empty(), !self.redo.is_empty())
    }
    fn save(&self, path: &Path) -> Result<(), String> {
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&(self.nodes.len() as u32).to_le_bytes());
        for n in &self.nodes {
            for c in n.children {
                bytes.extend_from_slice(&c.to_le_bytes());
            }
            for v in n.value {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        let tmp = path.with_extension("otx.tmp");
        let res = (|| {
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(&bytes)?;
            f.sync_all()?;
            std::fs::rename(&tmp, path)
        })();
        res.map_err(|e| format!("{}: {e}", path.display()))
    }
    fn stats(&self) -> EngineStats {
        let leaves = self.nodes.iter().filter(|n| n.children == [NONE; 8]).count();
        EngineStats { nodes: self.nodes.len(), leaves, memory_bytes: self.nodes.len() * 48, max_depth: 0 }
    }
    fn sample(&self, p: [f32; 3], _normal: Option<[f32; 3]>, _channel: usize) -> [f32; 4] {
        let p = Vec3::from(p);
        let (mut id, mut min, mut size) = (0usize, self.root_min, self.root_size);
        loop {
            let c = min + Vec3::splat(size * 0.5);
            let o = (p.x >= c.x) as usize | ((p.y >= c.y) as usize) << 1 | ((p.z >= c.z) as usize) << 2;
            let ch = self.nodes[id].children[o];
            if ch == NONE {
                return self.nodes[id].value;
            }
            let off = Vec3::new((o & 1) as f32, ((o >> 1) & 1) as f32, (o >> 2) as f32);
            min += off * size * 0.5;
            size *= 0.5;
            id = ch as usize;
        }
    }
}
