//! Octex texturing: filtered lookups at the reference position with the sample's
//! model-space footprint and the reference normal, through a per-thread path-caching
//! accessor; and the cell view (paper figure 7).

use glam::Vec3;
use octex::{ChannelType, Filter, Octex, PackedOctex};

use crate::shade::{bump_slopes, srgb3_to_linear, ShadeInputs, SurfaceSample, TextureCursor, Texturing};

/// Shading from an octex's channels, by name (the physically based set of glTF's
/// metallic-roughness model; see [`crate::brdf`]):
/// - `base_color`, else `diffuse`, else the first colour channel but `specular`: the base colour (stored as
///   display values, decoded from sRGB); 0.8 grey when the octex has no colour channel;
/// - `roughness` and `metallic`: scalars read as stored (the first component of a colour
///   channel of that name), default 0.5 and 0;
/// - `height`, else `bump`: a scalar height along the reference normal, times the render's
///   bump scale, turned into a bump-mapped shading normal (Blinn's bump mapping, the paper's
///   bump maps: the surface displaced by the height along its normal);
/// - `specular` (colour): a dielectric's reflectance at normal incidence, default 0.04.
#[derive(Debug, Clone, Copy)]
pub struct OctexTexturing<'a> {
    tree: &'a PackedOctex,
    base_color: Option<usize>,
    specular: Option<usize>,
    roughness: Option<usize>,
    metallic: Option<usize>,
    height: Option<usize>,
    filter: Filter,
}

impl<'a> OctexTexturing<'a> {
    /// Over a packed octex, with box-filtered lookups ([`Filter::Box`]; see
    /// [`OctexTexturing::with_filter`]).
    pub fn new(tree: &'a PackedOctex) -> OctexTexturing<'a> {
        let chans = tree.channels();
        let colour = |i: &usize| chans[*i].ty != ChannelType::F32;
        let named = |n: &str| tree.channel_index(n);
        OctexTexturing {
            tree,
            base_color: named("base_color")
                .filter(colour)
                .or_else(|| named("diffuse").filter(colour))
                .or_else(|| (0..chans.len()).find(|i| colour(i) && chans[*i].name != "specular")),
            specular: named("specular").filter(colour),
            roughness: named("roughness"),
            metallic: named("metallic"),
            height: named("height").or_else(|| named("bump")),
            filter: Filter::Box,
        }
    }

    /// The same texturing with lookups filtered by `filter` ([`Filter::Smooth`]: values
    /// continuous across cell faces, so a magnified view shows no cell edges).
    pub fn with_filter(self, filter: Filter) -> OctexTexturing<'a> {
        OctexTexturing { filter, ..self }
    }

    /// The filter lookups use.
    pub fn filter(&self) -> Filter {
        self.filter
    }

    /// The channels shading reads, as `(role, channel name)`, in the order base colour,
    /// roughness, metallic, height, specular (those the octex has).
    pub fn roles(&self) -> Vec<(&'static str, String)> {
        let chans = self.tree.channels();
        [
            ("base_color", self.base_color),
            ("roughness", self.roughness),
            ("metallic", self.metallic),
            ("height", self.height),
            ("specular", self.specular),
        ]
        .into_iter()
        .filter_map(|(role, c)| c.map(|c| (role, chans[c].name.clone())))
        .collect()
    }
}

impl Texturing for OctexTexturing<'_> {
    fn cursor(&self) -> Box<dyn TextureCursor + '_> {
        Box::new(OctexCursor { t: *self, acc: self.tree.accessor() })
    }
}

struct OctexCursor<'a> {
    t: OctexTexturing<'a>,
    acc: octex::Accessor<'a>,
}

impl TextureCursor for OctexCursor<'_> {
    #[inline]
    fn evaluate(&mut self, s: &SurfaceSample, out: &mut ShadeInputs) -> u32 {
        let n = Some(s.reference_normal);
        let p = s.reference;
        let f = self.t.filter;
        let mut count = 0;
        if let Some(c) = self.t.base_color {
            out.base_color = srgb3_to_linear(self.acc.sample(p, n, s.width, c, f));
            count += 1;
        }
        if let Some(c) = self.t.specular {
            out.specular = srgb3_to_linear(self.acc.sample(p, n, s.width, c, f));
            count += 1;
        }
        if let Some(c) = self.t.roughness {
            out.roughness = self.acc.sample(p, n, s.width, c, f)[0];
            count += 1;
        }
        if let Some(c) = self.t.metallic {
            out.metallic = self.acc.sample(p, n, s.width, c, f)[0];
            count += 1;
        }
        if let Some(c) = self.t.height {
            let acc = &mut self.acc;
            let (du, dv, k) = bump_slopes(s, |q| acc.sample(q, n, s.width, c, f)[0]);
            out.bump_du = du;
            out.bump_dv = dv;
            count += k;
        }
        count
    }
}

/// The octex-cell view: each sample coloured by a hash of the leaf cell it falls in, cell
/// edges darkened; points whose cell is a potential child never created show as holes in
/// near-black, as in the paper's figure 7. Cells smaller than [`CELL_MIN_PIXELS`] on screen
/// are drawn as their ancestor of about that size (a leaf under a pixel would be noise), and
/// an optional depth limit shows the tree as it stood coarser.
#[derive(Debug, Clone, Copy)]
pub struct CellView<'a> {
    tree: &'a Octex,
    max_depth: u8,
}

impl<'a> CellView<'a> {
    /// Over an editable octex (the view needs node identities), down to the leaves.
    pub fn new(tree: &'a Octex) -> CellView<'a> {
        CellView { tree, max_depth: u8::MAX }
    }

    /// Draws no cell deeper than `depth` (the root is depth 0).
    pub fn with_max_depth(self, depth: u8) -> CellView<'a> {
        CellView { max_depth: depth, ..self }
    }
}

impl Texturing for CellView<'_> {
    fn cursor(&self) -> Box<dyn TextureCursor + '_> {
        Box::new(*self)
    }
}

/// Edge lines are this many pixels wide.
const CELL_EDGE_PIXELS: f32 = 0.8;
/// Cells are drawn no smaller than this many pixels across.
pub const CELL_MIN_PIXELS: f32 = 6.0;

impl TextureCursor for CellView<'_> {
    fn evaluate(&mut self, s: &SurfaceSample, out: &mut ShadeInputs) -> u32 {
        let px = s.dp_dx.length().max(s.dp_dy.length());
        let root = self.tree.root_cell();
        let p = s.reference;
        out.specular = Vec3::ZERO;
        let size = root.extent().x;
        let cap = if px > 0.0 { (size / (CELL_MIN_PIXELS * px)).log2().floor().max(0.0) as u32 } else { 64 };
        let cap = cap.min(self.max_depth as u32);
        let (mut node, mut cell, mut depth) = (octex::NodeId(0), root, 0u32);
        if root.contains(p) {
            while depth < cap && !self.tree.is_leaf(node) {
                let c = cell.center();
                let o = (p.x >= c.x) as usize | ((p.y >= c.y) as usize) << 1 | ((p.z >= c.z) as usize) << 2;
                match self.tree.probe_child(node, o) {
                    Some(child) => {
                        node = child;
                        cell = cell.octant(o);
                        depth += 1;
                    }
                    None => {
                        out.base_color = Vec3::splat(0.015);
                        return 1;
                    }
                }
            }
        }
        let h = splitmix(node.0 as u64 ^ ((depth as u64) << 40));
        // A pastel palette: hue from the hash, fixed saturation, value varied a little.
        let hue = (h & 0xffff) as f32 / 65536.0;
        let val = 0.7 + 0.25 * ((h >> 16) & 0xff) as f32 / 255.0;
        out.base_color = srgb3_to_linear(hsv(hue, 0.5, val));
        let d = (p - cell.min).min(cell.max - p).min_element();
        if d < CELL_EDGE_PIXELS * px {
            out.shade_scale = 0.3;
        }
        1
    }
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn hsv(h: f32, s: f32, v: f32) -> [f32; 4] {
    let i = (h * 6.0).floor();
    let f = h * 6.0 - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - f * s), v * (1.0 - (1.0 - f) * s));
    let (r, g, b) = match i as i32 % 6 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [r, g, b, 1.0]
}
