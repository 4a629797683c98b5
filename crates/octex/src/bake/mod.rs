//! Baking a UV-textured model into an octex of matching detail.
//!
//! A cell stops subdividing once its edge is at most [`BakeOptions::texel_ratio`] (1.5)
//! times the edge of the texels it covers, measured on the surface, or once every texel it
//! covers agrees within [`BakeOptions::epsilon`]. A cell whose texels all equal what its
//! parent stands for is never created: its parent's sample covers it (the paper's missing
//! potential children), so a white texture with one red texel bakes to one thin branch.
//!
//! By default the bake then refines until the octex reproduces the texture at its texel
//! centres ([`BakeOptions::texel_tolerance`], 12/255): a cell of texel size whose texels
//! centred inside it spread more than the tolerance is split further, down to a quarter of a
//! texel, since cells are not aligned with texels and a cell a texel and a half across holds
//! one to four texel centres. Leaves then take the mean of the texels centred in them (each
//! texel stands for the surface point under its centre); a leaf that holds none (a sliver of
//! surface) takes the texel centred nearest it in the least ancestor that holds one, and
//! failing that the bilinear mean. [`texel_fidelity`] measures the result: the spider
//! reads back at 41.9 dB at its texel centres with 2.6 leaves per texel (1.7 times the
//! nodes of the resolution-matched bake, which reads back at 28.1 dB).
//!
//! [`BakeOptions::matched_resolution`] is the paper's bake (its section 7): no refinement
//! past [`BakeOptions::texel_ratio`], leaves take the texture's bilinear value at the
//! surface inside them (the area-weighted mean of the values at the centroids of the
//! clipped triangle pieces), about one leaf per texel, smoother and smaller. With
//! [`BakeOptions::texel_centres`] (files `octex export` wrote) leaves take the texels
//! centred in them whatever the tolerance, so an exported octex bakes back to its own values.
//!
//! Every texture read stays inside the triangle's own UV chart (see the `charts` module): an atlas's
//! gutters (black where it was not padded) and neighbouring charts never bleed into the
//! octex as seams.

mod charts;
mod fidelity;

pub use fidelity::{texel_fidelity, TexelFidelity};

use glam::{Vec2, Vec3};

use crate::error::{Error, Result};
use crate::geom::{barycentric, clip_polygon, Aabb};
use crate::mesh::Mesh;
use crate::surface::Surface;
use rayon::prelude::*;

use crate::tree::{build::child_geometry, ChannelDesc, ChannelType, Limits, NodeId, Octex, Value};

/// Settings of [`bake`].
#[derive(Debug, Clone)]
pub struct BakeOptions {
    /// The channel to bake into: its name, type and base value (default `diffuse`, 8-bit RGB,
    /// white). Colour types take the texture's colour (and alpha); a scalar (`f32`) channel
    /// takes the mean of its red, green and blue (the grey of a greyscale map), as stored.
    pub channel: ChannelDesc,
    /// Texels that differ by at most this much (per component, 0..1) count as equal; 0 means
    /// exactly.
    pub epsilon: f32,
    /// Stop when a cell's edge is at most this many texel edges.
    pub texel_ratio: f32,
    /// Growth limits.
    pub limits: Limits,
    /// Read texels as samples of the surface point under their centres, as `octex export`
    /// writes them: a leaf takes the mean of the texels centred in it (see the module
    /// docs), so an exported octex bakes back to its own values. Off (the default), a leaf
    /// takes that mean only when [`BakeOptions::texel_tolerance`] is set, and the bilinear
    /// texture's mean over its surface otherwise. `octex bake` turns it on for glTF files
    /// `octex export` wrote.
    pub texel_centres: bool,
    /// Refine until the octex reproduces the texture at its texel centres: a cell whose
    /// texels centred inside it spread more than this (per component, 0..1) is split, down
    /// to a quarter of a texel edge, and leaves take the mean of the texels centred in them.
    /// `None` stops at [`BakeOptions::texel_ratio`] texels, as the paper does
    /// ([`BakeOptions::matched_resolution`]). Default [`DEFAULT_TEXEL_TOLERANCE`] (12/255:
    /// the spider at 41.9 dB); [`EXACT_TEXEL_TOLERANCE`] makes every texel centre read its
    /// own texel (the spider: 51.5 dB, 1.3 times the nodes of the default).
    pub texel_tolerance: Option<f32>,
}

/// The default [`BakeOptions::texel_tolerance`]: 12/255. Measured on the spider (its five
/// textures, 5.27 M texel centres), tolerance in 1/255 steps against PSNR at the texel
/// centres and nodes: none 28.1 dB, 10.4 M; 32: 33.2 dB, 11.7 M; 16: 38.9 dB, 15.9 M;
/// 12: 41.9 dB, 17.9 M; 8: 46.0 dB, 20.2 M; 2: 51.5 dB, 23.8 M.
pub const DEFAULT_TEXEL_TOLERANCE: f32 = 12.0 / 255.0;

/// The [`BakeOptions::texel_tolerance`] of `octex bake --exact-texels`: texels centred in one
/// leaf differ by at most 2/255, so every texel centre reads its own texel within 1/255.
pub const EXACT_TEXEL_TOLERANCE: f32 = 2.0 / 255.0;

impl BakeOptions {
    /// The paper's bake (its section 7): leaves of about a texel (at most
    /// [`BakeOptions::texel_ratio`] texel edges), each the bilinear texture's mean over the
    /// surface inside it, with no refinement for fidelity (`texel_tolerance: None`): about
    /// one leaf per texel, the resolution-matched octex the paper compares with a 2D texture.
    pub fn matched_resolution() -> Self {
        BakeOptions { texel_tolerance: None, ..BakeOptions::default() }
    }
}

impl Default for BakeOptions {
    fn default() -> Self {
        BakeOptions {
            channel: ChannelDesc::color("diffuse", [1.0; 3]),
            epsilon: 0.0,
            texel_ratio: 1.5,
            limits: Limits::default(),
            texel_centres: false,
            texel_tolerance: Some(DEFAULT_TEXEL_TOLERANCE),
        }
    }
}

/// Per-triangle texture facts.
struct TriTex {
    uv: [Vec2; 3],
    /// Model-space edge of one texel on this triangle (infinite without a texture).
    texel_edge: f32,
    material: usize,
}

/// A node waiting to be refined. Its cell is not kept (the tree's parent links give it:
/// [`cell_of`]) and its triangles are a range of its chunk's pool: the work list of a
/// level holds millions of these (the spider's 4096^2 export: 1.2 M at depth 10), where a
/// cell and a triangle vector made each 72 bytes and a heap block more.
struct Work {
    node: u32,
    /// Where its triangles start in [`WorkChunk::tris`] (they end where the next one's start).
    start: u32,
    own: Value,
}

/// At most [`PLAN_CHUNK`] nodes of one level waiting to be refined, in order, with their
/// triangle lists end to end. A level is a list of chunks, each freed once it is planned and
/// applied, so a level's list shrinks as the next one grows.
#[derive(Default)]
struct WorkChunk {
    works: Vec<Work>,
    tris: Vec<u32>,
}

impl WorkChunk {
    /// The triangles of work `i`.
    fn tris_of(&self, i: usize) -> &[u32] {
        let start = self.works[i].start as usize;
        let end = self.works.get(i + 1).map_or(self.tris.len(), |w| w.start as usize);
        &self.tris[start..end]
    }

    /// Bytes held (what the memory budget counts).
    fn bytes(&self) -> u64 {
        (self.works.capacity() * std::mem::size_of::<Work>() + self.tris.capacity() * 4) as u64
    }
}

/// Appends a node to be refined to the last chunk of `level`, starting a new chunk when that
/// one holds [`PLAN_CHUNK`] nodes (so that a level is planned in the same chunks as
/// before: the node limit is checked chunk by chunk), or when its pool would pass what a
/// 32-bit offset indexes.
fn push_work(level: &mut Vec<WorkChunk>, node: u32, own: Value, tris: &[u32]) {
    if level.last().is_none_or(|c| c.works.len() >= PLAN_CHUNK || c.tris.len() + tris.len() > u32::MAX as usize) {
        // A level's first chunk grows as needed (a small level, as under a small memory
        // budget, takes little); the next ones, of a level that filled one, take a full
        // chunk's room at once (grown by doubling, they left the allocator fragmented).
        let works = match level.last_mut() {
            Some(full) => {
                full.tris.shrink_to_fit();
                Vec::with_capacity(PLAN_CHUNK)
            }
            None => Vec::new(),
        };
        level.push(WorkChunk { works, tris: Vec::new() });
    }
    let c = level.last_mut().expect("a chunk was just pushed");
    c.works.push(Work { node, start: c.tris.len() as u32, own });
    c.tris.extend_from_slice(tris);
}

/// The cell of `node`: its path from the root (by the parent links and each parent's block)
/// applied to the root cell with [`Aabb::octant`], the very operations that made the cell
/// when its parent was split, so the cell is the same to the bit.
fn cell_of(t: &Octex, root: &Aabb, node: u32) -> Aabb {
    let mut path = [0u8; crate::tree::MAX_DEPTH as usize + 1];
    let mut n = 0;
    let mut s = node;
    loop {
        let parent = t.nodes[s as usize].parent;
        if parent == crate::tree::NONE || n == path.len() {
            break;
        }
        let p = t.nodes[parent as usize];
        let mut m = p.potential;
        for _ in 0..s - p.first_child {
            m &= m - 1;
        }
        path[n] = m.trailing_zeros() as u8;
        n += 1;
        s = parent;
    }
    path[..n].iter().rev().fold(*root, |c, &o| c.octant(o as usize))
}

/// What becomes of one potential child.
enum KidAction {
    /// A leaf of this value.
    Leaf(Value),
    /// A parent standing for this value, refined further.
    Refine(Value),
}

/// The planned split of one node.
struct Plan {
    geometry: Option<crate::tree::build::ChildGeometry>,
    kids: Vec<(usize, KidAction, Vec<u32>)>,
    depth_limited: bool,
}

struct Baker<'a> {
    mesh: &'a Mesh,
    surface: &'a Surface,
    tris: Vec<TriTex>,
    opts: &'a BakeOptions,
    limit_hit: bool,
    memory_limited: bool,
    /// Per material: the one texel its whole texture holds (within epsilon), if it does.
    /// A triangle whose UVs wrap the texture many times is uniform exactly when this is.
    uniform_texture: Vec<Option<[u8; 4]>>,
    /// The octex's root cell (ancestor cells are aligned to it).
    root: Aabb,
    /// The UV charts, bounding every texture read to the triangle's own.
    charts: charts::Charts,
}

/// Bakes `mesh`'s material textures (or base colours) into a new octex with one colour
/// channel.
///
/// # Errors
/// [`Error::InvalidParameter`] when the mesh has no UVs but a texture, or bad options;
/// [`Error::Limits`] is never returned: when a limit (nodes, depth, or the memory budget the
/// tree and the work list share) stops refinement the bake keeps the coarser cells (see
/// [`BakeReport`]).
pub fn bake(mesh: &Mesh, opts: &BakeOptions) -> Result<Octex> {
    bake_with_report(mesh, opts).map(|(t, _)| t)
}

/// What a bake did beyond the tree itself.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BakeReport {
    /// True when the depth or node limit stopped refinement somewhere (or the memory budget:
    /// see `memory_limited`).
    pub limit_hit: bool,
    /// True when the memory budget ([`crate::memory`]) stopped refinement: the tree and the
    /// work list of the cells still to refine would have gone past it.
    pub memory_limited: bool,
}

/// [`bake`], also saying whether a limit stopped it.
///
/// # Errors
/// See [`bake`].
pub fn bake_with_report(mesh: &Mesh, opts: &BakeOptions) -> Result<(Octex, BakeReport)> {
    bake_unfiltered(mesh, opts).map(|(u, report)| (u.finish(), report))
}

/// A baked tree whose filtered (MIP) samples are not computed yet: what
/// [`bake_unfiltered`] gives, so that a caller can measure the bake against its textures
/// and free them before the filtered samples take their memory (`octex bake` of a 4096^2
/// atlas peaked there). [`Unfiltered::finish`] gives the tree [`bake_with_report`] gives.
#[derive(Debug)]
pub struct Unfiltered {
    tree: Octex,
}

impl Unfiltered {
    /// [`texel_fidelity`] of the baked tree: it reads the leaves' samples, which the
    /// filtered ones do not change (a texel centre lies on the surface, so in a cell that
    /// holds a sample of its own), so it is what the finished tree would give.
    pub fn texel_fidelity(&self, mesh: &Mesh, channel: usize) -> TexelFidelity {
        texel_fidelity(mesh, &self.tree, channel)
    }

    /// Computes the filtered samples: the finished tree.
    pub fn finish(mut self) -> Octex {
        self.tree.update_filtered();
        self.tree
    }
}

/// [`bake_with_report`] but for the filtered samples (see [`Unfiltered`]).
///
/// # Errors
/// See [`bake`].
pub fn bake_unfiltered(mesh: &Mesh, opts: &BakeOptions) -> Result<(Unfiltered, BakeReport)> {
    if opts.epsilon.is_nan() || opts.epsilon < 0.0 || opts.texel_ratio.is_nan() || opts.texel_ratio <= 0.0 {
        return Err(Error::InvalidParameter("bake: epsilon must be >= 0 and texel ratio > 0".into()));
    }
    if opts.texel_tolerance.is_some_and(|t| !(0.0..=1.0).contains(&t)) {
        return Err(Error::InvalidParameter("bake: the texel tolerance must be between 0 and 1".into()));
    }
    if opts.limits.max_depth > crate::tree::MAX_DEPTH {
        // The same limit paint and the reader apply.
        return Err(Error::InvalidParameter(format!("max_depth: must be at most {}", crate::tree::MAX_DEPTH)));
    }
    let textured = mesh.materials.iter().any(|m| m.texture.is_some());
    let uvs = mesh.uvs.as_ref();
    if textured && uvs.is_none() {
        return Err(Error::InvalidParameter(format!(
            "{}: the model has a texture but no texture coordinates",
            mesh.name
        )));
    }
    let surface = Surface::new(mesh);
    let tris = (0..mesh.triangles.len())
        .map(|t| {
            let idx = mesh.triangles[t];
            let uv = uvs.map_or([Vec2::ZERO; 3], |u| idx.map(|i| u[i as usize]));
            let material = mesh.material_of(t);
            let texel_edge = match mesh.materials.get(material).and_then(|m| m.texture.as_deref()) {
                Some(tex) => {
                    let [a, b, c] = mesh.triangle(t);
                    let area3 = 0.5 * (b - a).cross(c - a).length();
                    let duv1 = uv[1] - uv[0];
                    let duv2 = uv[2] - uv[0];
                    let area_uv =
                        0.5 * (duv1.x * duv2.y - duv1.y * duv2.x).abs() * tex.width as f32 * tex.height as f32;
                    if area_uv > 0.0 && area3 > 0.0 {
                        (area3 / area_uv).sqrt()
                    } else {
                        f32::INFINITY
                    }
                }
                None => f32::INFINITY,
            };
            TriTex { uv, texel_edge, material }
        })
        .collect();
    let mut t = Octex::new(&surface, vec![opts.channel.clone()])?;
    t.set_limits(opts.limits);
    let uniform_texture = mesh
        .materials
        .iter()
        .map(|m| {
            let tex = m.texture.as_deref()?;
            let first = tex.texel(0, 0, 0);
            let (w, h) = tex.level_size(0);
            let all = (0..h).all(|y| (0..w).all(|x| same_texel(opts.epsilon, first, tex.texel(0, x, y))));
            all.then_some(first)
        })
        .collect();
    let root_cell = t.root_cell();
    let mut b = Baker {
        mesh,
        surface: &surface,
        tris,
        opts,
        limit_hit: false,
        memory_limited: false,
        uniform_texture,
        root: root_cell,
        charts: charts::Charts::new(mesh),
    };
    let all: Vec<u32> = (0..mesh.triangles.len() as u32).collect();
    // The root stands for whatever covers most of the surface.
    let root_value = match b.uniform_value(&root_cell, &all) {
        Some(v) => v,
        None => b.dominant_value(&root_cell, &all),
    };
    t.set_node_value(Octex::ROOT, 0, root_value);
    b.refine(&mut t, WorkChunk { works: vec![Work { node: 0, start: 0, own: root_value }], tris: all });
    let (limit_hit, memory_limited) = (b.limit_hit, b.memory_limited);
    // The charts' mask is freed before the filtered samples are computed.
    drop(b);
    Ok((Unfiltered { tree: t }, BakeReport { limit_hit: limit_hit || memory_limited, memory_limited }))
}

/// The smallest cell edge [`BakeOptions::texel_tolerance`] splits to, in texel edges: two texel
/// centres a texel apart on the surface are in different cells well before it.
const EXACT_MIN_EDGE: f32 = 0.25;
/// Levels above a leaf that [`Baker::ancestor_nearest`] looks for a texel centre in (the
/// fourth is 8 to 16 texels across).
const ANCESTOR_LEVELS: u32 = 4;
/// Texel centres a leaf's triangle piece may span before its value is taken from piece
/// centroids instead (a texture repeated many times over one leaf).
const MAX_LEAF_TEXELS: i64 = 4096;

/// Nodes of one level whose children are checked against the node limit and the memory
/// budget at once, and the size of the work list's chunks (the node limit stops refinement
/// at a chunk's start, so this decides where a limited bake stops).
const PLAN_CHUNK: usize = 1 << 16;
/// Nodes planned at once, in parallel (bounds the plans' memory, not the result: about 500
/// bytes a node, with its children's triangle lists, freed by the thread that applies them
/// while the planning threads' allocators keep them, so a whole chunk's plans at once left
/// about 30 MB more of the spider's 4096^2 export bake resident after they were freed; 2^11
/// against 2^13 took its peak from 330 to 320 MB with the allocator trimmed after each level).
const PLAN_BATCH: usize = 1 << 11;

/// Texels equal within `eps` (per component, 0..1); exactly equal when `eps` is 0.
fn same_texel(eps: f32, a: [u8; 4], b: [u8; 4]) -> bool {
    if eps <= 0.0 {
        a == b
    } else {
        (0..4).all(|k| (a[k] as f32 - b[k] as f32).abs() <= eps * 255.0)
    }
}

/// The texels centred inside a cell: their range and sum per component, and their count.
struct Centres {
    lo: [u8; 4],
    hi: [u8; 4],
    sum: [u64; 4],
    count: u32,
}

impl Centres {
    /// Whether they differ by more than `tolerance` (0..1) in a component.
    fn spread_past(&self, tolerance: f32) -> bool {
        (0..4).any(|k| self.hi[k] > self.lo[k] && f32::from(self.hi[k] - self.lo[k]) > tolerance * 255.0 + 1e-3)
    }
}

impl Baker<'_> {
    fn color_at(&self, tri: usize, p: Vec3) -> Value {
        let tt = &self.tris[tri];
        let m = &self.mesh.materials.get(tt.material);
        match m.and_then(|m| m.texture.as_deref()) {
            Some(tex) => {
                let bc = barycentric(self.surface.triangle(tri as u32), p);
                let uv = tt.uv[0] * bc.x + tt.uv[1] * bc.y + tt.uv[2] * bc.z;
                self.to_channel(self.charts.bilinear(tex, tt.material, tri, uv).to_array())
            }
            None => self.to_channel(m.map_or([1.0; 4], |m| m.base_color)),
        }
    }

    /// A texture colour as the baked channel holds it: as is for colour channels, the mean
    /// of red, green and blue for a scalar one.
    fn to_channel(&self, c: Value) -> Value {
        match self.opts.channel.ty {
            ChannelType::F32 => [(c[0] + c[1] + c[2]) / 3.0, 0.0, 0.0, 0.0],
            _ => c,
        }
    }

    /// Area-weighted mean of the bilinear texture at the surface inside `cell`.
    fn surface_value(&self, cell: &Aabb, tris: &[u32]) -> Value {
        let mut acc = [0.0f64; 4];
        let mut w = 0.0f64;
        for &t in tris {
            if let Some(piece) = crate::geom::clip_triangle(self.surface.triangle(t), cell) {
                let v = self.color_at(t as usize, piece.centroid);
                for k in 0..4 {
                    acc[k] += piece.area as f64 * v[k] as f64;
                }
                w += piece.area as f64;
            }
        }
        if w <= 0.0 {
            return tris.first().map_or([1.0; 4], |&t| {
                let tri = self.surface.triangle(t);
                self.color_at(t as usize, (tri[0] + tri[1] + tri[2]) / 3.0)
            });
        }
        acc.map(|x| (x / w) as f32)
    }

    /// Calls `f` with the surface point and texel of every texel centre of `tris` whose
    /// surface point lies inside `cell` (its lower faces included, its upper ones not, as a
    /// lookup descends: each centre belongs to exactly one cell of a level).
    fn for_centres(&self, cell: &Aabb, tris: &[u32], mut f: impl FnMut(Vec3, [u8; 4])) {
        let mut poly = [Vec3::ZERO; 12];
        for &t in tris {
            let tt = &self.tris[t as usize];
            let Some(tex) = self.mesh.materials.get(tt.material).and_then(|m| m.texture.as_deref()) else {
                continue;
            };
            let tri = self.surface.triangle(t);
            let n = clip_polygon(tri, cell, &mut poly);
            if n < 3 {
                continue;
            }
            let (w, h) = (tex.width as f32, tex.height as f32);
            // Texel space: x right, y down, centres at half-integers.
            let q = tt.uv.map(|uv| Vec2::new(uv.x * w, (1.0 - uv.y) * h));
            let (e1, e2) = (q[1] - q[0], q[2] - q[0]);
            let det = e1.perp_dot(e2);
            if det.abs() < 1e-12 || !det.is_finite() {
                continue;
            }
            let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
            for p in &poly[..n] {
                let bc = barycentric(tri, *p);
                let x = q[0] * bc.x + q[1] * bc.y + q[2] * bc.z;
                lo = lo.min(x);
                hi = hi.max(x);
            }
            let (x0, x1) = ((lo.x - 0.5).ceil() as i64, (hi.x - 0.5).floor() as i64);
            let (y0, y1) = ((lo.y - 0.5).ceil() as i64, (hi.y - 0.5).floor() as i64);
            if x1 < x0 || y1 < y0 || (x1 - x0 + 1).saturating_mul(y1 - y0 + 1) > MAX_LEAF_TEXELS {
                continue;
            }
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let d = Vec2::new(x as f32 + 0.5, y as f32 + 0.5) - q[0];
                    let (b1, b2) = (d.perp_dot(e2) / det, e1.perp_dot(d) / det);
                    let b0 = 1.0 - b1 - b2;
                    if b0.min(b1).min(b2) < -1e-6 {
                        continue;
                    }
                    let p = tri[0] * b0 + tri[1] * b1 + tri[2] * b2;
                    if p.cmplt(cell.min).any() || p.cmpge(cell.max).any() {
                        continue;
                    }
                    let xx = x.rem_euclid(tex.width as i64) as u32;
                    let yy = y.rem_euclid(tex.height as i64) as u32;
                    f(p, tex.texel(0, xx, yy));
                }
            }
        }
    }

    /// The texels centred inside `cell` ([`Baker::for_centres`]), summed up in one pass.
    fn centres(&self, cell: &Aabb, tris: &[u32]) -> Centres {
        let mut c = Centres { lo: [255; 4], hi: [0; 4], sum: [0; 4], count: 0 };
        self.for_centres(cell, tris, |_, t| {
            for k in 0..4 {
                c.lo[k] = c.lo[k].min(t[k]);
                c.hi[k] = c.hi[k].max(t[k]);
                c.sum[k] += u64::from(t[k]);
            }
            c.count += 1;
        });
        c
    }

    /// The mean of `c`'s texels as the baked channel holds it, if it has any.
    fn centre_mean(&self, c: &Centres) -> Option<Value> {
        (c.count > 0).then(|| self.to_channel(c.sum.map(|x| (x as f64 / (255.0 * c.count as f64)) as f32)))
    }

    /// For a leaf `cell` (child of `parent`, whose triangles are `tris`) holding no texel
    /// centre: the texel centred nearest the leaf's centre within the least aligned
    /// ancestor, up to [`ANCESTOR_LEVELS`] above the leaf, that holds one.
    fn ancestor_nearest(&self, cell: &Aabb, parent: &Aabb, tris: &[u32]) -> Option<Value> {
        let centre = (cell.min + cell.max) * 0.5;
        let mut edge = parent.extent().max_element();
        for _ in 1..=ANCESTOR_LEVELS {
            let min = self.root.min + ((centre - self.root.min) / edge).floor() * edge;
            let mut best: Option<(f32, [u8; 4])> = None;
            self.for_centres(&Aabb { min, max: min + Vec3::splat(edge) }, tris, |p, c| {
                let d = p.distance_squared(centre);
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, c));
                }
            });
            if let Some((_, c)) = best {
                return Some(self.to_channel(c.map(|x| x as f32 / 255.0)));
            }
            edge *= 2.0;
        }
        None
    }

    /// The value every texel under `cell` shares (within epsilon), if they do.
    fn uniform_value(&self, cell: &Aabb, tris: &[u32]) -> Option<Value> {
        let eps = self.opts.epsilon;
        let mut first: Option<[u8; 4]> = None;
        let mut poly = [Vec3::ZERO; 12];
        let same = |a: [u8; 4], b: [u8; 4]| same_texel(eps, a, b);
        for &t in tris {
            let tt = &self.tris[t as usize];
            let material = self.mesh.materials.get(tt.material);
            let Some(tex) = material.and_then(|m| m.texture.as_deref()) else {
                let c = material.map_or([1.0; 4], |m| m.base_color).map(|x| (x.clamp(0.0, 1.0) * 255.0 + 0.5) as u8);
                match first {
                    None => first = Some(c),
                    Some(f) if !same(f, c) => return None,
                    _ => {}
                }
                continue;
            };
            let tri = self.surface.triangle(t);
            let n = clip_polygon(tri, cell, &mut poly);
            if n < 3 {
                continue;
            }
            let mut lo = Vec2::splat(f32::INFINITY);
            let mut hi = Vec2::splat(f32::NEG_INFINITY);
            for p in &poly[..n] {
                let bc = barycentric(tri, *p);
                let uv = tt.uv[0] * bc.x + tt.uv[1] * bc.y + tt.uv[2] * bc.z;
                lo = lo.min(uv);
                hi = hi.max(uv);
            }
            // Texels whose bilinear footprint reaches the covered UV range; only the chart's
            // own count. Where some are not the chart's, also those a read with no tap of
            // its chart may fall back on (charts::SEARCH texels further).
            let (w, h) = (tex.width as f32, tex.height as f32);
            let x0 = (lo.x * w - 0.5).floor() as i64;
            let x1 = (hi.x * w - 0.5).floor() as i64 + 1;
            let y0 = ((1.0 - hi.y) * h - 0.5).floor() as i64;
            let y1 = ((1.0 - lo.y) * h - 0.5).floor() as i64 + 1;
            if (x1 - x0 + 1).saturating_mul(y1 - y0 + 1) > 4 * (tex.width as i64) * (tex.height as i64) {
                // Wraps the texture several times: the whole image decides.
                match (self.uniform_texture.get(tt.material).copied().flatten(), first) {
                    (None, _) => return None,
                    (Some(c), None) => first = Some(c),
                    (Some(c), Some(f)) if !same(f, c) => return None,
                    _ => {}
                }
                continue;
            }
            let mut scan = |x0: i64, x1: i64, y0: i64, y1: i64| -> Option<bool> {
                let mut skipped = false;
                for y in y0..=y1 {
                    let yy = y.rem_euclid(tex.height as i64) as u32;
                    for x in x0..=x1 {
                        let xx = x.rem_euclid(tex.width as i64) as u32;
                        if !self.charts.readable(tt.material, t as usize, xx, yy) {
                            skipped = true;
                            continue;
                        }
                        let c = tex.texel(0, xx, yy);
                        match first {
                            None => first = Some(c),
                            Some(f) if !same(f, c) => return None,
                            _ => {}
                        }
                    }
                }
                Some(skipped)
            };
            let r = charts::SEARCH;
            match scan(x0, x1, y0, y1) {
                None => return None,
                Some(true) => scan(x0 - r, x1 + r, y0 - r, y1 + r)?,
                Some(false) => false,
            };
        }
        first.map(|c| self.to_channel(c.map(|x| x as f32 / 255.0)))
    }

    fn min_texel_edge(&self, tris: &[u32]) -> f32 {
        tris.iter().map(|&t| self.tris[t as usize].texel_edge).fold(f32::INFINITY, f32::min)
    }

    /// Decides what to do with the children of one node (pure: runs in parallel).
    #[allow(clippy::too_many_arguments)]
    fn plan(
        &self,
        w: &Work,
        cell: &Aabb,
        wtris: &[u32],
        depth: u8,
        max_depth: u8,
        child_edge: f32,
        cos_half: f32,
        ty: ChannelType,
    ) -> Plan {
        if depth >= max_depth {
            return Plan { geometry: None, kids: Vec::new(), depth_limited: true };
        }
        let mut tris: [Vec<u32>; 8] = Default::default();
        let g = child_geometry(self.surface, cell, wtris, cos_half, Some(&mut tris));
        let own_q = ty.quantize(w.own);
        let eps = self.opts.epsilon;
        let mut kids = Vec::new();
        // A leaf holding no texel centre (a sliver where the surface grazes a cell face)
        // takes the nearest texel centred in the least ancestor that holds one: where the
        // texture came from an octex whose cells are 3 texels or more (an export), that
        // ancestor mostly lies inside the same source cell, so it has that cell's value.
        for o in 0..8 {
            if g.potential & (1 << o) == 0 {
                continue;
            }
            let cc = cell.octant(o);
            let ct = std::mem::take(&mut tris[o]);
            let uniform = self.uniform_value(&cc, &ct);
            let action = match uniform {
                // Equal to what the parent stands for: not created.
                Some(u) if eps > 0.0 && (0..4).all(|c| (u[c] - w.own[c]).abs() <= eps) => continue,
                Some(u) if eps <= 0.0 && ty.quantize(u) == own_q => continue,
                Some(u) => KidAction::Leaf(u),
                None if child_edge <= self.opts.texel_ratio * self.min_texel_edge(&ct) => {
                    let tol = self.opts.texel_tolerance;
                    // The texels centred in the cell, read once for both questions: whether
                    // they spread past the tolerance, and what a leaf takes.
                    let centres = (self.opts.texel_centres || tol.is_some()).then(|| self.centres(&cc, &ct));
                    let split = tol.is_some_and(|tol| {
                        child_edge > EXACT_MIN_EDGE * self.min_texel_edge(&ct)
                            && centres.as_ref().is_some_and(|c| c.spread_past(tol))
                    });
                    if split {
                        KidAction::Refine(self.dominant_value(&cc, &ct))
                    } else {
                        let v = centres
                            .and_then(|c| self.centre_mean(&c).or_else(|| self.ancestor_nearest(&cc, cell, wtris)));
                        KidAction::Leaf(v.unwrap_or_else(|| self.surface_value(&cc, &ct)))
                    }
                }
                None => KidAction::Refine(self.dominant_value(&cc, &ct)),
            };
            kids.push((o, action, ct));
        }
        Plan { geometry: Some(g), kids, depth_limited: false }
    }

    /// Refines the tree breadth first: each level's nodes are planned in parallel, a chunk at
    /// a time, then applied to the tree in order (so the result does not depend on thread
    /// timing).
    fn refine(&mut self, t: &mut Octex, root: WorkChunk) {
        let ty = t.channels[0].desc.ty;
        let cos_half = t.cos_half_threshold();
        let max_depth = t.limits.max_depth;
        // The work list (this level's cells and the next's, with their triangle lists)
        // shares the memory budget with the tree: a texture of fine detail wrapped many
        // times over a model refines to millions of cells, whose lists took gigabytes.
        let budget = crate::memory::max_memory();
        let level_bytes =
            |l: &[WorkChunk]| -> u64 { l.iter().map(WorkChunk::bytes).sum::<u64>() + std::mem::size_of_val(l) as u64 };
        let mut frontier = vec![root];
        while let Some(first) = frontier.first().and_then(|c| c.works.first()) {
            let depth = t.nodes[first.node as usize].depth;
            let child_edge = t.root.cell_size(depth + 1);
            let mut next: Vec<WorkChunk> = Vec::new();
            let mut frontier_bytes = level_bytes(&frontier);
            let mut next_bytes = 0u64;
            for chunk in std::mem::take(&mut frontier) {
                if t.live.saturating_add(chunk.works.len()) > t.limits.max_nodes {
                    // No room for even one child each: stop here, before planning.
                    self.limit_hit = true;
                    break;
                }
                // The chunk's children and their lists cost about what the chunk does (a
                // cell's lists are split between its children): room for those too.
                let chunk_bytes = chunk.bytes();
                let held = (t.memory().total() as u64)
                    .saturating_add(frontier_bytes)
                    .saturating_add(next_bytes)
                    .saturating_add(chunk_bytes.saturating_mul(2));
                if held > budget {
                    self.memory_limited = true;
                    break;
                }
                self.apply_chunk(t, chunk, depth, max_depth, child_edge, cos_half, ty, &mut next);
                // The chunk is freed; the next level's last chunk grew.
                frontier_bytes = frontier_bytes.saturating_sub(chunk_bytes);
                next_bytes = level_bytes(&next);
            }
            if self.memory_limited {
                // Stop everywhere: cells left unrefined keep the value they stand for (and
                // refining the next level now would spend what the dropped cells freed).
                break;
            }
            if let Some(last) = next.last_mut() {
                last.tris.shrink_to_fit();
            }
            // The level's chunks and plans were freed between the tree's new pages.
            crate::memory::release_free_memory();
            frontier = next;
        }
    }

    /// Plans one chunk of a level, [`PLAN_BATCH`] nodes at a time in parallel, and applies
    /// each batch in order (a plan reads only its node's ancestors, which applying a batch of
    /// its level does not change).
    #[allow(clippy::too_many_arguments)]
    fn apply_chunk(
        &mut self,
        t: &mut Octex,
        chunk: WorkChunk,
        depth: u8,
        max_depth: u8,
        child_edge: f32,
        cos_half: f32,
        ty: ChannelType,
        next: &mut Vec<WorkChunk>,
    ) {
        for batch in (0..chunk.works.len()).step_by(PLAN_BATCH) {
            let this = &*self;
            let tree = &*t;
            let plans: Vec<(u32, Plan)> = (batch..(batch + PLAN_BATCH).min(chunk.works.len()))
                .into_par_iter()
                .map(|i| {
                    let w = &chunk.works[i];
                    let cell = cell_of(tree, &this.root, w.node);
                    let plan = this.plan(w, &cell, chunk.tris_of(i), depth, max_depth, child_edge, cos_half, ty);
                    (w.node, plan)
                })
                .collect();
            self.apply_plans(t, plans, next);
        }
    }

    /// Applies one batch of plans to the tree, in order.
    fn apply_plans(&mut self, t: &mut Octex, plans: Vec<(u32, Plan)>, next: &mut Vec<WorkChunk>) {
        for (node, plan) in plans {
            if plan.depth_limited {
                self.limit_hit = true;
                continue;
            }
            let Some(g) = plan.geometry else { continue };
            t.apply_split(node, &g);
            let mask = plan.kids.iter().fold(0u8, |m, k| m | 1 << k.0);
            if mask == 0 {
                continue;
            }
            if !t.create_children_with(node, mask, false) {
                self.limit_hit = true;
                continue;
            }
            let nd = t.nodes[node as usize];
            for (o, action, tris) in plan.kids {
                let s = nd.slot_of(o);
                match action {
                    KidAction::Leaf(v) => t.set_node_value(NodeId(s), 0, v),
                    KidAction::Refine(v) => {
                        // The child's own sample stands for its uniform grandchildren.
                        t.set_node_value(NodeId(s), 0, v);
                        push_work(next, s, v, &tris);
                    }
                }
            }
        }
    }

    /// The value the children of a non-uniform cell most often share (by area), or the
    /// surface mean when none is uniform: what the cell's own sample should stand for.
    fn dominant_value(&self, cell: &Aabb, tris: &[u32]) -> Value {
        let mut best: Option<(Value, f32)> = None;
        let mut groups: Vec<(Value, f32)> = Vec::new();
        for o in 0..8 {
            let cc = cell.octant(o);
            let ct: Vec<u32> = tris
                .iter()
                .copied()
                .filter(|&t| crate::geom::triangle_box_overlap(self.surface.triangle(t), &cc))
                .collect();
            if ct.is_empty() {
                continue;
            }
            if let Some(u) = self.uniform_value(&cc, &ct) {
                let a: f32 = ct
                    .iter()
                    .filter_map(|&t| crate::geom::clip_triangle(self.surface.triangle(t), &cc))
                    .map(|p| p.area)
                    .sum();
                match groups.iter_mut().find(|(v, _)| *v == u) {
                    Some(gp) => gp.1 += a,
                    None => groups.push((u, a)),
                }
            }
        }
        for gp in groups {
            if best.is_none_or(|b| gp.1 > b.1) {
                best = Some(gp);
            }
        }
        best.map_or_else(|| self.surface_value(cell, tris), |b| b.0)
    }
}
