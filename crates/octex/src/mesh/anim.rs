//! Vertex animation from glTF: morph targets, skins, the node hierarchy and animation
//! channels, evaluated into deformed positions and normals per vertex.
//!
//! The octex is indexed by the mesh's *reference pose* ([`Mesh::positions`]: the file's rest
//! pose, node transforms and default morph weights applied, skins evaluated with the joints
//! at rest). [`Animation::pose`] gives where each of those vertices is at a time, so a
//! renderer shades the deformed surface with texture looked up at the reference position.

use glam::{Mat3, Mat4, Quat, Vec3};

use super::Mesh;

/// One node of the glTF hierarchy, with its rest transform.
#[derive(Debug, Clone, PartialEq)]
pub struct AnimNode {
    /// The node's name in the file (may be empty).
    pub name: String,
    /// The parent node, `None` for a root.
    pub parent: Option<u32>,
    /// Rest translation.
    pub translation: Vec3,
    /// Rest rotation.
    pub rotation: Quat,
    /// Rest scale.
    pub scale: Vec3,
    /// Rest morph weights of the mesh this node draws (the node's `weights`, else the mesh's,
    /// else zeros); empty when it draws no morphed mesh.
    pub weights: Vec<f32>,
}

/// A skin: the nodes acting as joints and their inverse bind matrices.
#[derive(Debug, Clone, PartialEq)]
pub struct Skin {
    /// Joint `j` is node `joints[j]`.
    pub joints: Vec<u32>,
    /// One inverse bind matrix per joint (identity where the file gives none).
    pub inverse_bind: Vec<Mat4>,
}

/// A morph target of one [`Instance`]: displacements for each of its vertices.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MorphTarget {
    /// Position displacement per vertex of the instance (in the mesh's local space).
    pub positions: Vec<Vec3>,
    /// Normal displacement per vertex, or empty.
    pub normals: Vec<Vec3>,
}

/// One glTF primitive drawn by one node: a contiguous range of the mesh's vertices.
#[derive(Debug, Clone, PartialEq)]
pub struct Instance {
    /// The node that draws it (its transform places it, unless it is skinned).
    pub node: u32,
    /// The skin deforming it, an index into [`Animation::skins`].
    pub skin: Option<u32>,
    /// Its first vertex in the mesh.
    pub first_vertex: u32,
    /// Its number of vertices.
    pub vertex_count: u32,
    /// Its morph targets (weights come from the node).
    pub targets: Vec<MorphTarget>,
}

/// What an animation channel drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Property {
    /// The node's translation (3 values per key).
    Translation,
    /// The node's rotation, a quaternion `x y z w` (4 values per key).
    Rotation,
    /// The node's scale (3 values per key).
    Scale,
    /// The morph weights of the node's mesh (one value per target per key).
    Weights,
}

/// How a channel interpolates between keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interpolation {
    /// Linear (spherical linear for rotations).
    Linear,
    /// The previous key's value until the next key.
    Step,
    /// Cubic Hermite spline with in/out tangents (glTF `CUBICSPLINE`).
    CubicSpline,
}

/// One animation channel: keyframes for one property of one node.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// The node animated.
    pub node: u32,
    /// What is animated.
    pub property: Property,
    /// Interpolation mode.
    pub interpolation: Interpolation,
    /// Key times in seconds, non-decreasing.
    pub times: Vec<f32>,
    /// Key values, flattened: `width` values per key (for [`Interpolation::CubicSpline`],
    /// `3 * width`: in-tangent, value, out-tangent).
    pub values: Vec<f32>,
    /// Values per key (3, 4 or the number of morph targets).
    pub width: usize,
}

/// A named animation (glTF `animation`): channels played together.
#[derive(Debug, Clone, PartialEq)]
pub struct Clip {
    /// The animation's name (may be empty).
    pub name: String,
    /// Its channels.
    pub channels: Vec<Channel>,
}

impl Clip {
    /// The time of the last key of any channel (0 for no keys).
    pub fn duration(&self) -> f32 {
        self.channels.iter().filter_map(|c| c.times.last().copied()).fold(0.0, f32::max)
    }
}

/// The animation data of a mesh loaded from glTF.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Animation {
    /// Every node of the file, in file order.
    pub nodes: Vec<AnimNode>,
    /// Node indices with every parent before its children.
    pub order: Vec<u32>,
    /// The skins.
    pub skins: Vec<Skin>,
    /// The drawn primitives, in vertex order (they cover the mesh's vertices).
    pub instances: Vec<Instance>,
    /// Vertex positions in the local space of their glTF mesh (before morphs and skinning).
    pub local_positions: Vec<Vec3>,
    /// Vertex normals in the same space.
    pub local_normals: Vec<Vec3>,
    /// Up to four joints per vertex (indices into its skin's `joints`); zeros when unskinned.
    pub joints: Vec<[u16; 4]>,
    /// The joint weights per vertex (summing to 1 for skinned vertices).
    pub weights: Vec<[f32; 4]>,
    /// The animations; [`Animation::pose`] plays the first.
    pub clips: Vec<Clip>,
}

impl Animation {
    /// Length in seconds of the first clip (0 when there is none).
    pub fn duration(&self) -> f32 {
        self.clips.first().map_or(0.0, Clip::duration)
    }

    /// Deformed positions and unit normals, one per mesh vertex (the mesh's vertex order), at
    /// `time` seconds into the first clip (clamped to its keys: before the first key holds
    /// the first value, after the last the last; callers wanting a loop pass
    /// `time % duration()`). With no clip this is the rest pose, equal to the reference
    /// positions.
    ///
    /// When `mesh` is not the mesh this animation was loaded with (a different vertex
    /// count), its own positions and normals are returned unchanged.
    pub fn pose(&self, mesh: &Mesh, time: f32) -> (Vec<Vec3>, Vec<Vec3>) {
        self.pose_clip(0, mesh, time)
    }

    /// As [`Animation::pose`], for clip `clip` (the rest pose when there is no such clip).
    pub fn pose_clip(&self, clip: usize, mesh: &Mesh, time: f32) -> (Vec<Vec3>, Vec<Vec3>) {
        if mesh.positions.len() != self.local_positions.len() {
            return (mesh.positions.clone(), mesh.normals.clone());
        }
        self.evaluate(self.clips.get(clip), time)
    }

    /// The rest pose (no clip): what loading stores as the reference positions.
    pub fn rest_pose(&self) -> (Vec<Vec3>, Vec<Vec3>) {
        self.evaluate(None, 0.0)
    }

    /// World matrices of every node at `time` in `clip` (rest transforms where no channel
    /// drives them), and each node's morph weights.
    pub fn node_matrices(&self, clip: Option<&Clip>, time: f32) -> (Vec<Mat4>, Vec<Vec<f32>>) {
        let mut t: Vec<Vec3> = self.nodes.iter().map(|n| n.translation).collect();
        let mut r: Vec<Quat> = self.nodes.iter().map(|n| n.rotation).collect();
        let mut s: Vec<Vec3> = self.nodes.iter().map(|n| n.scale).collect();
        let mut w: Vec<Vec<f32>> = self.nodes.iter().map(|n| n.weights.clone()).collect();
        let mut buf = Vec::new();
        for ch in clip.map_or(&[][..], |c| &c.channels[..]) {
            let n = ch.node as usize;
            if n >= self.nodes.len() || !sample(ch, time, &mut buf) {
                continue;
            }
            match ch.property {
                Property::Translation => t[n] = Vec3::new(buf[0], buf[1], buf[2]),
                Property::Scale => s[n] = Vec3::new(buf[0], buf[1], buf[2]),
                Property::Rotation => {
                    r[n] = Quat::from_xyzw(buf[0], buf[1], buf[2], buf[3]).normalize();
                }
                Property::Weights => {
                    for (dst, &v) in w[n].iter_mut().zip(&buf) {
                        *dst = v;
                    }
                }
            }
        }
        let mut world = vec![Mat4::IDENTITY; self.nodes.len()];
        for &n in &self.order {
            let n = n as usize;
            let local = Mat4::from_scale_rotation_translation(s[n], r[n], t[n]);
            world[n] = match self.nodes[n].parent {
                Some(p) => world[p as usize] * local,
                None => local,
            };
        }
        (world, w)
    }

    fn evaluate(&self, clip: Option<&Clip>, time: f32) -> (Vec<Vec3>, Vec<Vec3>) {
        let (world, weights) = self.node_matrices(clip, time);
        let nv = self.local_positions.len();
        let mut pos = self.local_positions.clone();
        let mut nrm = self.local_normals.clone();
        nrm.resize(nv, Vec3::Z);
        for inst in &self.instances {
            let first = inst.first_vertex as usize;
            let count = inst.vertex_count as usize;
            if first + count > nv {
                continue;
            }
            let ws = weights.get(inst.node as usize).map_or(&[][..], |w| &w[..]);
            for (target, &w) in inst.targets.iter().zip(ws) {
                if w == 0.0 {
                    continue;
                }
                for (p, d) in pos[first..first + count].iter_mut().zip(&target.positions) {
                    *p += *d * w;
                }
                for (n, d) in nrm[first..first + count].iter_mut().zip(&target.normals) {
                    *n += *d * w;
                }
            }
            let skin = inst.skin.and_then(|s| self.skins.get(s as usize));
            match skin {
                Some(skin) => {
                    let jm: Vec<Mat4> = skin
                        .joints
                        .iter()
                        .zip(&skin.inverse_bind)
                        .map(|(&j, ibm)| world.get(j as usize).copied().unwrap_or(Mat4::IDENTITY) * *ibm)
                        .collect();
                    let fallback = world.get(inst.node as usize).copied().unwrap_or(Mat4::IDENTITY);
                    for v in first..first + count {
                        let (js, wts) = (self.joints.get(v), self.weights.get(v));
                        let mut m = Mat4::ZERO;
                        let mut total = 0.0;
                        if let (Some(js), Some(wts)) = (js, wts) {
                            for k in 0..4 {
                                if wts[k] != 0.0 {
                                    if let Some(j) = jm.get(js[k] as usize) {
                                        m += *j * wts[k];
                                        total += wts[k];
                                    }
                                }
                            }
                        }
                        let m = if total > 0.0 { m * (1.0 / total) } else { fallback };
                        pos[v] = m.transform_point3(pos[v]);
                        nrm[v] = normal_matrix(&m) * nrm[v];
                    }
                }
                None => {
                    let m = world.get(inst.node as usize).copied().unwrap_or(Mat4::IDENTITY);
                    let nm = normal_matrix(&m);
                    for v in first..first + count {
                        pos[v] = m.transform_point3(pos[v]);
                        nrm[v] = nm * nrm[v];
                    }
                }
            }
        }
        for n in &mut nrm {
            *n = n.try_normalize().unwrap_or(Vec3::Z);
        }
        (pos, nrm)
    }
}

/// The inverse transpose of the linear part (normals stay perpendicular under non-uniform
/// scale); the linear part itself when it is singular.
pub(crate) fn normal_matrix(m: &Mat4) -> Mat3 {
    let l = Mat3::from_mat4(*m);
    let d = l.determinant();
    if d.abs() > 1e-30 && d.is_finite() {
        l.inverse().transpose()
    } else {
        l
    }
}

/// Samples a channel at `time` into `out` (`width` values); false when it has no keys.
fn sample(ch: &Channel, time: f32, out: &mut Vec<f32>) -> bool {
    let n = ch.times.len();
    let w = ch.width;
    let cubic = ch.interpolation == Interpolation::CubicSpline;
    let stride = if cubic { 3 * w } else { w };
    if n == 0 || ch.values.len() < n * stride || w == 0 {
        return false;
    }
    // The value (not tangent) of key k.
    let val = |k: usize| {
        let o = k * stride + if cubic { w } else { 0 };
        &ch.values[o..o + w]
    };
    out.clear();
    let k = ch.times.partition_point(|&t| t <= time);
    if k == 0 || time.is_nan() {
        out.extend_from_slice(val(0));
        return true;
    }
    if k >= n {
        out.extend_from_slice(val(n - 1));
        return true;
    }
    let (k0, k1) = (k - 1, k);
    let (t0, t1) = (ch.times[k0], ch.times[k1]);
    let dt = t1 - t0;
    let u = if dt > 0.0 { ((time - t0) / dt).clamp(0.0, 1.0) } else { 0.0 };
    match ch.interpolation {
        Interpolation::Step => out.extend_from_slice(val(k0)),
        Interpolation::Linear if ch.property == Property::Rotation && w == 4 => {
            let q = |s: &[f32]| Quat::from_xyzw(s[0], s[1], s[2], s[3]).normalize();
            let r = q(val(k0)).slerp(q(val(k1)), u);
            out.extend_from_slice(&r.to_array());
        }
        Interpolation::Linear => {
            out.extend(val(k0).iter().zip(val(k1)).map(|(a, b)| a + (b - a) * u));
        }
        Interpolation::CubicSpline => {
            let (u2, u3) = (u * u, u * u * u);
            let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
            let h10 = u3 - 2.0 * u2 + u;
            let h01 = -2.0 * u3 + 3.0 * u2;
            let h11 = u3 - u2;
            let out_tan = &ch.values[k0 * stride + 2 * w..k0 * stride + 3 * w];
            let in_tan = &ch.values[k1 * stride..k1 * stride + w];
            let (v0, v1) = (val(k0), val(k1));
            out.extend((0..w).map(|i| h00 * v0[i] + h10 * dt * out_tan[i] + h01 * v1[i] + h11 * dt * in_tan[i]));
            if ch.property == Property::Rotation && w == 4 {
                let q = Quat::from_xyzw(out[0], out[1], out[2], out[3]).normalize();
                out.copy_from_slice(&q.to_array());
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn channel(interp: Interpolation, times: Vec<f32>, values: Vec<f32>) -> Channel {
        Channel { node: 0, property: Property::Translation, interpolation: interp, times, values, width: 3 }
    }

    #[test]
    fn linear_step_and_cubic_sampling() {
        let mut out = Vec::new();
        let lin = channel(Interpolation::Linear, vec![0.0, 2.0], vec![0.0, 0.0, 0.0, 2.0, 4.0, 6.0]);
        assert!(sample(&lin, 1.0, &mut out));
        assert_eq!(out, vec![1.0, 2.0, 3.0]);
        sample(&lin, -5.0, &mut out);
        assert_eq!(out, vec![0.0; 3]);
        sample(&lin, 9.0, &mut out);
        assert_eq!(out, vec![2.0, 4.0, 6.0]);
        let step = Channel { interpolation: Interpolation::Step, ..lin.clone() };
        sample(&step, 1.9, &mut out);
        assert_eq!(out, vec![0.0; 3]);
        sample(&step, 2.0, &mut out);
        assert_eq!(out, vec![2.0, 4.0, 6.0]);
        // Cubic with zero tangents: smoothstep between the values, midpoint exact.
        let mut v = vec![0.0; 3];
        v.extend([0.0, 0.0, 0.0]);
        v.extend([0.0; 3]);
        v.extend([0.0; 3]);
        v.extend([2.0, 4.0, 6.0]);
        v.extend([0.0; 3]);
        let cub = channel(Interpolation::CubicSpline, vec![0.0, 2.0], v);
        sample(&cub, 1.0, &mut out);
        assert_eq!(out, vec![1.0, 2.0, 3.0]);
        sample(&cub, 0.5, &mut out);
        assert!((out[0] - 2.0 * (3.0 * 0.0625 - 2.0 * 0.015625)).abs() < 1e-6);
    }
}
