//! Bicubic Bezier patch models: the Utah teapot (Martin Newell's public patch data).
//!
//! [`teapot`] tessellates the 32 patches into a welded triangle mesh: vertices on shared patch
//! edges are merged, so the surface has no cracks, and normals come from the patch derivatives
//! (averaged where patches meet). Patch corners where a whole edge collapses to a point (the
//! lid's knob, the bottom's centre) have no derivative normal; they take the normal a small step
//! inside the patch, which is the limit of the normals around them.

use std::collections::HashMap;

use glam::Vec3;

use super::Mesh;

/// A bicubic Bezier patch: 4 x 4 control points, `cp[i][j]` with `i` along `u`, `j` along `v`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BezierPatch {
    /// Control points, row `i` along `u`.
    pub cp: [[Vec3; 4]; 4],
}

/// The cubic Bernstein basis at `t` and its derivative.
#[inline]
fn bernstein(t: f32) -> ([f32; 4], [f32; 4]) {
    let s = 1.0 - t;
    (
        [s * s * s, 3.0 * s * s * t, 3.0 * s * t * t, t * t * t],
        [-3.0 * s * s, 3.0 * s * s - 6.0 * s * t, 6.0 * s * t - 3.0 * t * t, 3.0 * t * t],
    )
}

impl BezierPatch {
    /// The point at `(u, v)` and the partial derivatives `dP/du`, `dP/dv`.
    pub fn eval(&self, u: f32, v: f32) -> (Vec3, Vec3, Vec3) {
        let (bu, dbu) = bernstein(u);
        let (bv, dbv) = bernstein(v);
        let mut p = Vec3::ZERO;
        let mut du = Vec3::ZERO;
        let mut dv = Vec3::ZERO;
        for i in 0..4 {
            for j in 0..4 {
                let c = self.cp[i][j];
                p += c * (bu[i] * bv[j]);
                du += c * (dbu[i] * bv[j]);
                dv += c * (bu[i] * dbv[j]);
            }
        }
        (p, du, dv)
    }

    /// The unit outward normal at `(u, v)` (`dP/dv x dP/du`, the orientation of Newell's
    /// data). Where the derivatives are degenerate (a collapsed patch edge) the normal is
    /// taken a small step towards the patch centre; `None` only for a patch degenerate
    /// everywhere near the point.
    pub fn normal(&self, u: f32, v: f32) -> Option<Vec3> {
        const STEPS: [f32; 3] = [0.0, 1e-3, 1e-2];
        for s in STEPS {
            let uu = u + (0.5 - u) * s;
            let vv = v + (0.5 - v) * s;
            let (_, du, dv) = self.eval(uu, vv);
            let n = dv.cross(du);
            let scale = du.length_squared().max(dv.length_squared());
            if scale > 0.0 && n.length_squared() > 1e-10 * scale * scale {
                return n.try_normalize();
            }
        }
        None
    }
}

/// Control-point indices (1-based, as published) of the 32 bicubic patches, row by row.
const PATCHES: [[u16; 16]; 32] = [
    [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16],
    [4, 17, 18, 19, 8, 20, 21, 22, 12, 23, 24, 25, 16, 26, 27, 28],
    [19, 29, 30, 31, 22, 32, 33, 34, 25, 35, 36, 37, 28, 38, 39, 40],
    [31, 41, 42, 1, 34, 43, 44, 5, 37, 45, 46, 9, 40, 47, 48, 13],
    [13, 14, 15, 16, 49, 50, 51, 52, 53, 54, 55, 56, 57, 58, 59, 60],
    [16, 26, 27, 28, 52, 61, 62, 63, 56, 64, 65, 66, 60, 67, 68, 69],
    [28, 38, 39, 40, 63, 70, 71, 72, 66, 73, 74, 75, 69, 76, 77, 78],
    [40, 47, 48, 13, 72, 79, 80, 49, 75, 81, 82, 53, 78, 83, 84, 57],
    [57, 58, 59, 60, 85, 86, 87, 88, 89, 90, 91, 92, 93, 94, 95, 96],
    [60, 67, 68, 69, 88, 97, 98, 99, 92, 100, 101, 102, 96, 103, 104, 105],
    [69, 76, 77, 78, 99, 106, 107, 108, 102, 109, 110, 111, 105, 112, 113, 114],
    [78, 83, 84, 57, 108, 115, 116, 85, 111, 117, 118, 89, 114, 119, 120, 93],
    [121, 122, 123, 124, 125, 126, 127, 128, 129, 130, 131, 132, 133, 134, 135, 136],
    [124, 137, 138, 121, 128, 139, 140, 125, 132, 141, 142, 129, 136, 143, 144, 133],
    [133, 134, 135, 136, 145, 146, 147, 148, 149, 150, 151, 152, 69, 153, 154, 155],
    [136, 143, 144, 133, 148, 156, 157, 145, 152, 158, 159, 149, 155, 160, 161, 69],
    [162, 163, 164, 165, 166, 167, 168, 169, 170, 171, 172, 173, 174, 175, 176, 177],
    [165, 178, 179, 162, 169, 180, 181, 166, 173, 182, 183, 170, 177, 184, 185, 174],
    [174, 175, 176, 177, 186, 187, 188, 189, 190, 191, 192, 193, 194, 195, 196, 197],
    [177, 184, 185, 174, 189, 198, 199, 186, 193, 200, 201, 190, 197, 202, 203, 194],
    [204, 204, 204, 204, 207, 208, 209, 210, 211, 211, 211, 211, 212, 213, 214, 215],
    [204, 204, 204, 204, 210, 217, 218, 219, 211, 211, 211, 211, 215, 220, 221, 222],
    [204, 204, 204, 204, 219, 224, 225, 226, 211, 211, 211, 211, 222, 227, 228, 229],
    [204, 204, 204, 204, 226, 230, 231, 207, 211, 211, 211, 211, 229, 232, 233, 212],
    [212, 213, 214, 215, 234, 235, 236, 237, 238, 239, 240, 241, 242, 243, 244, 245],
    [215, 220, 221, 222, 237, 246, 247, 248, 241, 249, 250, 251, 245, 252, 253, 254],
    [222, 227, 228, 229, 248, 255, 256, 257, 251, 258, 259, 260, 254, 261, 262, 263],
    [229, 232, 233, 212, 257, 264, 265, 234, 260, 266, 267, 238, 263, 268, 269, 242],
    [270, 270, 270, 270, 279, 280, 281, 282, 275, 276, 277, 278, 271, 272, 273, 274],
    [270, 270, 270, 270, 282, 289, 290, 291, 278, 286, 287, 288, 274, 283, 284, 285],
    [270, 270, 270, 270, 291, 298, 299, 300, 288, 295, 296, 297, 285, 292, 293, 294],
    [270, 270, 270, 270, 300, 305, 306, 279, 297, 303, 304, 275, 294, 301, 302, 271],
];

/// The 306 control points (x, y, z with z up, as published).
#[rustfmt::skip]
const POINTS: [[f32; 3]; 306] = [
    [1.4, 0.0, 2.4], [1.4, -0.784, 2.4], [0.784, -1.4, 2.4],
    [0.0, -1.4, 2.4], [1.3375, 0.0, 2.53125], [1.3375, -0.749, 2.53125],
    [0.749, -1.3375, 2.53125], [0.0, -1.3375, 2.53125], [1.4375, 0.0, 2.53125],
    [1.4375, -0.805, 2.53125], [0.805, -1.4375, 2.53125], [0.0, -1.4375, 2.53125],
    [1.5, 0.0, 2.4], [1.5, -0.84, 2.4], [0.84, -1.5, 2.4],
    [0.0, -1.5, 2.4], [-0.784, -1.4, 2.4], [-1.4, -0.784, 2.4],
    [-1.4, 0.0, 2.4], [-0.749, -1.3375, 2.53125], [-1.3375, -0.749, 2.53125],
    [-1.3375, 0.0, 2.53125], [-0.805, -1.4375, 2.53125], [-1.4375, -0.805, 2.53125],
    [-1.4375, 0.0, 2.53125], [-0.84, -1.5, 2.4], [-1.5, -0.84, 2.4],
    [-1.5, 0.0, 2.4], [-1.4, 0.784, 2.4], [-0.784, 1.4, 2.4],
    [0.0, 1.4, 2.4], [-1.3375, 0.749, 2.53125], [-0.749, 1.3375, 2.53125],
    [0.0, 1.3375, 2.53125], [-1.4375, 0.805, 2.53125], [-0.805, 1.4375, 2.53125],
    [0.0, 1.4375, 2.53125], [-1.5, 0.84, 2.4], [-0.84, 1.5, 2.4],
    [0.0, 1.5, 2.4], [0.784, 1.4, 2.4], [1.4, 0.784, 2.4],
    [0.749, 1.3375, 2.53125], [1.3375, 0.749, 2.53125], [0.805, 1.4375, 2.53125],
    [1.4375, 0.805, 2.53125], [0.84, 1.5, 2.4], [1.5, 0.84, 2.4],
    [1.75, 0.0, 1.875], [1.75, -0.98, 1.875], [0.98, -1.75, 1.875],
    [0.0, -1.75, 1.875], [2.0, 0.0, 1.35], [2.0, -1.12, 1.35],
    [1.12, -2.0, 1.35], [0.0, -2.0, 1.35], [2.0, 0.0, 0.9],
    [2.0, -1.12, 0.9], [1.12, -2.0, 0.9], [0.0, -2.0, 0.9],
    [-0.98, -1.75, 1.875], [-1.75, -0.98, 1.875], [-1.75, 0.0, 1.875],
    [-1.12, -2.0, 1.35], [-2.0, -1.12, 1.35], [-2.0, 0.0, 1.35],
    [-1.12, -2.0, 0.9], [-2.0, -1.12, 0.9], [-2.0, 0.0, 0.9],
    [-1.75, 0.98, 1.875], [-0.98, 1.75, 1.875], [0.0, 1.75, 1.875],
    [-2.0, 1.12, 1.35], [-1.12, 2.0, 1.35], [0.0, 2.0, 1.35],
    [-2.0, 1.12, 0.9], [-1.12, 2.0, 0.9], [0.0, 2.0, 0.9],
    [0.98, 1.75, 1.875], [1.75, 0.98, 1.875], [1.12, 2.0, 1.35],
    [2.0, 1.12, 1.35], [1.12, 2.0, 0.9], [2.0, 1.12, 0.9],
    [2.0, 0.0, 0.45], [2.0, -1.12, 0.45], [1.12, -2.0, 0.45],
    [0.0, -2.0, 0.45], [1.5, 0.0, 0.225], [1.5, -0.84, 0.225],
    [0.84, -1.5, 0.225], [0.0, -1.5, 0.225], [1.5, 0.0, 0.15],
    [1.5, -0.84, 0.15], [0.84, -1.5, 0.15], [0.0, -1.5, 0.15],
    [-1.12, -2.0, 0.45], [-2.0, -1.12, 0.45], [-2.0, 0.0, 0.45],
    [-0.84, -1.5, 0.225], [-1.5, -0.84, 0.225], [-1.5, 0.0, 0.225],
    [-0.84, -1.5, 0.15], [-1.5, -0.84, 0.15], [-1.5, 0.0, 0.15],
    [-2.0, 1.12, 0.45], [-1.12, 2.0, 0.45], [0.0, 2.0, 0.45],
    [-1.5, 0.84, 0.225], [-0.84, 1.5, 0.225], [0.0, 1.5, 0.225],
    [-1.5, 0.84, 0.15], [-0.84, 1.5, 0.15], [0.0, 1.5, 0.15],
    [1.12, 2.0, 0.45], [2.0, 1.12, 0.45], [0.84, 1.5, 0.225],
    [1.5, 0.84, 0.225], [0.84, 1.5, 0.15], [1.5, 0.84, 0.15],
    [-1.6, 0.0, 2.025], [-1.6, -0.3, 2.025], [-1.5, -0.3, 2.25],
    [-1.5, 0.0, 2.25], [-2.3, 0.0, 2.025], [-2.3, -0.3, 2.025],
    [-2.5, -0.3, 2.25], [-2.5, 0.0, 2.25], [-2.7, 0.0, 2.025],
    [-2.7, -0.3, 2.025], [-3.0, -0.3, 2.25], [-3.0, 0.0, 2.25],
    [-2.7, 0.0, 1.8], [-2.7, -0.3, 1.8], [-3.0, -0.3, 1.8],
    [-3.0, 0.0, 1.8], [-1.5, 0.3, 2.25], [-1.6, 0.3, 2.025],
    [-2.5, 0.3, 2.25], [-2.3, 0.3, 2.025], [-3.0, 0.3, 2.25],
    [-2.7, 0.3, 2.025], [-3.0, 0.3, 1.8], [-2.7, 0.3, 1.8],
    [-2.7, 0.0, 1.575], [-2.7, -0.3, 1.575], [-3.0, -0.3, 1.35],
    [-3.0, 0.0, 1.35], [-2.5, 0.0, 1.125], [-2.5, -0.3, 1.125],
    [-2.65, -0.3, 0.9375], [-2.65, 0.0, 0.9375], [-2.0, -0.3, 0.9],
    [-1.9, -0.3, 0.6], [-1.9, 0.0, 0.6], [-3.0, 0.3, 1.35],
    [-2.7, 0.3, 1.575], [-2.65, 0.3, 0.9375], [-2.5, 0.3, 1.125],
    [-1.9, 0.3, 0.6], [-2.0, 0.3, 0.9], [1.7, 0.0, 1.425],
    [1.7, -0.66, 1.425], [1.7, -0.66, 0.6], [1.7, 0.0, 0.6],
    [2.6, 0.0, 1.425], [2.6, -0.66, 1.425], [3.1, -0.66, 0.825],
    [3.1, 0.0, 0.825], [2.3, 0.0, 2.1], [2.3, -0.25, 2.1],
    [2.4, -0.25, 2.025], [2.4, 0.0, 2.025], [2.7, 0.0, 2.4],
    [2.7, -0.25, 2.4], [3.3, -0.25, 2.4], [3.3, 0.0, 2.4],
    [1.7, 0.66, 0.6], [1.7, 0.66, 1.425], [3.1, 0.66, 0.825],
    [2.6, 0.66, 1.425], [2.4, 0.25, 2.025], [2.3, 0.25, 2.1],
    [3.3, 0.25, 2.4], [2.7, 0.25, 2.4], [2.8, 0.0, 2.475],
    [2.8, -0.25, 2.475], [3.525, -0.25, 2.49375], [3.525, 0.0, 2.49375],
    [2.9, 0.0, 2.475], [2.9, -0.15, 2.475], [3.45, -0.15, 2.5125],
    [3.45, 0.0, 2.5125], [2.8, 0.0, 2.4], [2.8, -0.15, 2.4],
    [3.2, -0.15, 2.4], [3.2, 0.0, 2.4], [3.525, 0.25, 2.49375],
    [2.8, 0.25, 2.475], [3.45, 0.15, 2.5125], [2.9, 0.15, 2.475],
    [3.2, 0.15, 2.4], [2.8, 0.15, 2.4], [0.0, 0.0, 3.15],
    [0.0, -0.002, 3.15], [0.002, 0.0, 3.15], [0.8, 0.0, 3.15],
    [0.8, -0.45, 3.15], [0.45, -0.8, 3.15], [0.0, -0.8, 3.15],
    [0.0, 0.0, 2.85], [0.2, 0.0, 2.7], [0.2, -0.112, 2.7],
    [0.112, -0.2, 2.7], [0.0, -0.2, 2.7], [-0.002, 0.0, 3.15],
    [-0.45, -0.8, 3.15], [-0.8, -0.45, 3.15], [-0.8, 0.0, 3.15],
    [-0.112, -0.2, 2.7], [-0.2, -0.112, 2.7], [-0.2, 0.0, 2.7],
    [0.0, 0.002, 3.15], [-0.8, 0.45, 3.15], [-0.45, 0.8, 3.15],
    [0.0, 0.8, 3.15], [-0.2, 0.112, 2.7], [-0.112, 0.2, 2.7],
    [0.0, 0.2, 2.7], [0.45, 0.8, 3.15], [0.8, 0.45, 3.15],
    [0.112, 0.2, 2.7], [0.2, 0.112, 2.7], [0.4, 0.0, 2.55],
    [0.4, -0.224, 2.55], [0.224, -0.4, 2.55], [0.0, -0.4, 2.55],
    [1.3, 0.0, 2.55], [1.3, -0.728, 2.55], [0.728, -1.3, 2.55],
    [0.0, -1.3, 2.55], [1.3, 0.0, 2.4], [1.3, -0.728, 2.4],
    [0.728, -1.3, 2.4], [0.0, -1.3, 2.4], [-0.224, -0.4, 2.55],
    [-0.4, -0.224, 2.55], [-0.4, 0.0, 2.55], [-0.728, -1.3, 2.55],
    [-1.3, -0.728, 2.55], [-1.3, 0.0, 2.55], [-0.728, -1.3, 2.4],
    [-1.3, -0.728, 2.4], [-1.3, 0.0, 2.4], [-0.4, 0.224, 2.55],
    [-0.224, 0.4, 2.55], [0.0, 0.4, 2.55], [-1.3, 0.728, 2.55],
    [-0.728, 1.3, 2.55], [0.0, 1.3, 2.55], [-1.3, 0.728, 2.4],
    [-0.728, 1.3, 2.4], [0.0, 1.3, 2.4], [0.224, 0.4, 2.55],
    [0.4, 0.224, 2.55], [0.728, 1.3, 2.55], [1.3, 0.728, 2.55],
    [0.728, 1.3, 2.4], [1.3, 0.728, 2.4], [0.0, 0.0, 0.0],
    [1.5, 0.0, 0.15], [1.5, 0.84, 0.15], [0.84, 1.5, 0.15],
    [0.0, 1.5, 0.15], [1.5, 0.0, 0.075], [1.5, 0.84, 0.075],
    [0.84, 1.5, 0.075], [0.0, 1.5, 0.075], [1.425, 0.0, 0.0],
    [1.425, 0.798, 0.0], [0.798, 1.425, 0.0], [0.0, 1.425, 0.0],
    [-0.84, 1.5, 0.15], [-1.5, 0.84, 0.15], [-1.5, 0.0, 0.15],
    [-0.84, 1.5, 0.075], [-1.5, 0.84, 0.075], [-1.5, 0.0, 0.075],
    [-0.798, 1.425, 0.0], [-1.425, 0.798, 0.0], [-1.425, 0.0, 0.0],
    [-1.5, -0.84, 0.15], [-0.84, -1.5, 0.15], [0.0, -1.5, 0.15],
    [-1.5, -0.84, 0.075], [-0.84, -1.5, 0.075], [0.0, -1.5, 0.075],
    [-1.425, -0.798, 0.0], [-0.798, -1.425, 0.0], [0.0, -1.425, 0.0],
    [0.84, -1.5, 0.15], [1.5, -0.84, 0.15], [0.84, -1.5, 0.075],
    [1.5, -0.84, 0.075], [0.798, -1.425, 0.0], [1.425, -0.798, 0.0],
];

/// The 32 patches of the Utah teapot, converted to y-up (`(x, y, z)` of the data becomes
/// `(x, z, -y)`): the teapot stands on the plane y = 0, about 6.4 units long and 3.15 tall.
pub fn teapot_patches() -> Vec<BezierPatch> {
    PATCHES
        .iter()
        .map(|idx| {
            let mut cp = [[Vec3::ZERO; 4]; 4];
            for i in 0..4 {
                for j in 0..4 {
                    let [x, y, z] = POINTS[idx[4 * i + j] as usize - 1];
                    cp[i][j] = Vec3::new(x, z, -y);
                }
            }
            BezierPatch { cp }
        })
        .collect()
}

/// Welds points closer than a tolerance, with a hash grid (cell = tolerance; a point is
/// compared with the points in its cell and the 26 around it).
struct Welder {
    tol: f32,
    grid: HashMap<(i64, i64, i64), Vec<u32>>,
    positions: Vec<Vec3>,
    normal_sums: Vec<Vec3>,
}

impl Welder {
    fn new(tol: f32) -> Self {
        Welder { tol, grid: HashMap::new(), positions: Vec::new(), normal_sums: Vec::new() }
    }

    fn key(&self, p: Vec3) -> (i64, i64, i64) {
        let q = (p / self.tol).floor();
        (q.x as i64, q.y as i64, q.z as i64)
    }

    fn insert(&mut self, p: Vec3, n: Vec3) -> u32 {
        let (kx, ky, kz) = self.key(p);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(list) = self.grid.get(&(kx + dx, ky + dy, kz + dz)) {
                        for &i in list {
                            if self.positions[i as usize].distance(p) <= self.tol {
                                self.normal_sums[i as usize] += n;
                                return i;
                            }
                        }
                    }
                }
            }
        }
        let i = self.positions.len() as u32;
        self.positions.push(p);
        self.normal_sums.push(n);
        self.grid.entry((kx, ky, kz)).or_default().push(i);
        i
    }
}

/// Tessellates Bezier patches `level` x `level` quads each (`level` is clamped to 1..=256)
/// into one welded mesh: two triangles per quad, quads kept in [`Mesh::polygons`] (collapsed
/// ones as triangles) for subdivision.
pub fn tessellate(name: &str, patches: &[BezierPatch], level: u32) -> Mesh {
    let n = level.clamp(1, 256) as usize;
    let mut bounds = crate::geom::Aabb::EMPTY;
    for p in patches {
        for row in &p.cp {
            for &c in row {
                bounds.grow(c);
            }
        }
    }
    let diag = if bounds.is_empty() { 1.0 } else { bounds.extent().length().max(1e-12) };
    let mut welder = Welder::new(diag * 1e-5);
    let mut polygons = Vec::with_capacity(patches.len() * n * n);
    let mut grid = vec![0u32; (n + 1) * (n + 1)];
    for patch in patches {
        for i in 0..=n {
            for j in 0..=n {
                let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
                let (p, _, _) = patch.eval(u, v);
                let nrm = patch.normal(u, v).unwrap_or(Vec3::ZERO);
                grid[i * (n + 1) + j] = welder.insert(p, nrm);
            }
        }
        for i in 0..n {
            for j in 0..n {
                // (u, v) -> (u, v+1) -> (u+1, v+1) -> (u+1, v): counter-clockwise seen from
                // the side the normal dv x du points to.
                let quad = [
                    grid[i * (n + 1) + j],
                    grid[i * (n + 1) + j + 1],
                    grid[(i + 1) * (n + 1) + j + 1],
                    grid[(i + 1) * (n + 1) + j],
                ];
                let mut face: Vec<u32> = Vec::with_capacity(4);
                for k in 0..4 {
                    if quad[k] != quad[(k + 1) % 4] && !face.contains(&quad[k]) {
                        face.push(quad[k]);
                    }
                }
                if face.len() >= 3 {
                    polygons.push(face);
                }
            }
        }
    }
    let mut triangles = Vec::with_capacity(polygons.len() * 2);
    for f in &polygons {
        for k in 1..f.len() - 1 {
            triangles.push([f[0], f[k], f[k + 1]]);
        }
    }
    let mut mesh = Mesh {
        name: name.to_string(),
        positions: welder.positions,
        normals: Vec::new(),
        triangles,
        polygons,
        ..Default::default()
    };
    let sums = welder.normal_sums;
    mesh.compute_normals();
    // Derivative normals where they exist; face normals only for vertices no patch could
    // give one (none on the teapot).
    for (i, s) in sums.iter().enumerate() {
        if let Some(nrm) = s.try_normalize() {
            mesh.normals[i] = nrm;
        }
    }
    mesh
}

/// The Utah teapot, each of its 32 bicubic patches tessellated `level` x `level`
/// (clamped to 1..=256), shared edges welded, normals from the patch derivatives.
///
/// ```
/// let t = octex::mesh::bezier::teapot(4);
/// assert!(t.triangles.len() > 32 * 4 * 4);
/// ```
pub fn teapot(level: u32) -> Mesh {
    tessellate("teapot", &teapot_patches(), level)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    #[test]
    fn teapot_is_welded_without_open_edges_between_patches() {
        let m = teapot(6);
        // Every directed edge appears at most once, and most edges have their twin: the
        // patches agree on orientation and share their edge vertices.
        let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
        for t in &m.triangles {
            for k in 0..3 {
                *edges.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        assert!(edges.values().all(|&c| c == 1), "a directed edge is used twice");
        let open: Vec<_> = edges.keys().filter(|(a, b)| !edges.contains_key(&(*b, *a))).collect();
        // The handle and spout ends and the lid/body rims are open in Newell's data; nothing
        // else is. Those boundaries have at most a few segments per patch edge.
        assert!(open.len() <= 8 * 6 * 2, "{} open edges", open.len());
    }

    #[test]
    fn teapot_normals_point_out_and_are_unit() {
        let m = teapot(8);
        let mut vol = 0.0f64;
        for t in 0..m.triangles.len() {
            let [a, b, c] = m.triangle(t);
            vol += a.dot(b.cross(c)) as f64 / 6.0;
        }
        assert!(vol > 0.0, "inward-facing triangles (signed volume {vol})");
        for n in &m.normals {
            assert!((n.length() - 1.0).abs() < 1e-3);
        }
        // Vertex normals agree with the faces around them.
        let mut bad = 0;
        for t in 0..m.triangles.len() {
            let [a, b, c] = m.triangle(t);
            let f = (b - a).cross(c - a).normalize_or_zero();
            for &i in &m.triangles[t] {
                if f.dot(m.normals[i as usize]) < 0.0 {
                    bad += 1;
                }
            }
        }
        assert!(bad < m.triangles.len() / 100, "{bad} vertex normals disagree with their faces");
    }

    #[test]
    fn degenerate_corners_get_sane_normals() {
        let m = teapot(4);
        // The lid apex (0, 3.15, 0) points up, the bottom centre (0, 0, 0) down.
        for (i, p) in m.positions.iter().enumerate() {
            if p.distance(Vec3::new(0.0, 3.15, 0.0)) < 1e-4 {
                assert!(m.normals[i].y > 0.99, "apex normal {:?}", m.normals[i]);
            }
            if p.length() < 1e-4 {
                assert!(m.normals[i].y < -0.99, "bottom normal {:?}", m.normals[i]);
            }
        }
    }
}
