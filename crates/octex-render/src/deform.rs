//! Built-in deformers: `bend` and `twist` about an axis, acting on posed positions and
//! normals while the reference pose (the texture coordinates) stays put.

use std::str::FromStr;

use glam::{Mat3, Vec3};
use octex::{Aabb, Error, Result};

use crate::scene::RenderMesh;

/// A coordinate axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// x
    X,
    /// y
    Y,
    /// z
    Z,
}

impl Axis {
    fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}

/// What a deformer does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeformKind {
    /// Bends the model along `axis` into a circular arc; the arc turns towards -x (towards
    /// -y for the x axis), the end at the axis minimum stays put.
    Bend,
    /// Twists the model about a line along `axis` through its centre, the rotation growing
    /// linearly from 0 at the axis minimum.
    Twist,
}

/// A deformer: kind, total angle in degrees, axis. Text form `bend:DEG[:axis]` or
/// `twist:DEG[:axis]` (axis `x`, `y` or `z`, default `y`).
///
/// ```
/// let d: octex_render::Deformer = "bend:45:z".parse().unwrap();
/// assert_eq!(d.degrees, 45.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deformer {
    /// Bend or twist.
    pub kind: DeformKind,
    /// The total angle over the model's extent along the axis, degrees.
    pub degrees: f32,
    /// The axis the model is bent or twisted along.
    pub axis: Axis,
}

impl FromStr for Deformer {
    type Err = Error;
    fn from_str(s: &str) -> Result<Deformer> {
        let bad = || Error::InvalidParameter(format!("deformer `{s}`: expected bend:DEG[:x|y|z] or twist:DEG[:x|y|z]"));
        let parts: Vec<&str> = s.split(':').collect();
        if parts.len() < 2 || parts.len() > 3 {
            return Err(bad());
        }
        let kind = match parts[0] {
            "bend" => DeformKind::Bend,
            "twist" => DeformKind::Twist,
            _ => return Err(bad()),
        };
        let degrees: f32 = parts[1].parse().map_err(|_| bad())?;
        if !degrees.is_finite() || degrees.abs() > 3600.0 {
            return Err(bad());
        }
        let axis = match parts.get(2).copied().unwrap_or("y") {
            "x" | "X" => Axis::X,
            "y" | "Y" => Axis::Y,
            "z" | "Z" => Axis::Z,
            _ => return Err(bad()),
        };
        Ok(Deformer { kind, degrees, axis })
    }
}

impl Deformer {
    /// The same deformer with its angle scaled by `t` (animation: 0 at the first frame).
    pub fn scaled(&self, t: f32) -> Deformer {
        Deformer { degrees: self.degrees * t, ..*self }
    }

    /// The deformed position of `p`, for a model whose reference bounds are `b`.
    pub fn apply_point(&self, b: &Aabb, p: Vec3) -> Vec3 {
        let a = self.axis.index();
        let (ib, ic) = match self.axis {
            Axis::X => (1, 2),
            Axis::Y => (0, 2),
            Axis::Z => (0, 1),
        };
        let lo = b.min[a];
        let len = (b.max[a] - b.min[a]).max(1e-12);
        let center = b.center();
        let theta = self.degrees.to_radians();
        let s = p[a] - lo;
        let mut q = p;
        match self.kind {
            DeformKind::Bend => {
                if theta.abs() < 1e-7 {
                    return p;
                }
                let radius = len / theta;
                let u = p[ib] - center[ib];
                let r = radius + u;
                let phi = s / radius;
                q[a] = lo + r * phi.sin();
                q[ib] = center[ib] + r * phi.cos() - radius;
            }
            DeformKind::Twist => {
                let phi = theta * s / len;
                let (sn, cs) = phi.sin_cos();
                let u = p[ib] - center[ib];
                let w = p[ic] - center[ic];
                q[ib] = center[ib] + cs * u - sn * w;
                q[ic] = center[ic] + sn * u + cs * w;
            }
        }
        q
    }

    /// The Jacobian of the deformation at `p` (central differences; the maps are smooth).
    pub fn jacobian(&self, b: &Aabb, p: Vec3) -> Mat3 {
        let h = (b.extent().length() * 1e-4).max(1e-7);
        let col = |d: Vec3| (self.apply_point(b, p + d * h) - self.apply_point(b, p - d * h)) / (2.0 * h);
        Mat3::from_cols(col(Vec3::X), col(Vec3::Y), col(Vec3::Z))
    }

    /// The deformed normal at `p`: the inverse transpose of the Jacobian applied to `n`.
    pub fn apply_normal(&self, b: &Aabb, p: Vec3, n: Vec3) -> Vec3 {
        let j = self.jacobian(b, p);
        if j.determinant().abs() < 1e-12 {
            return n;
        }
        (j.inverse().transpose() * n).try_normalize().unwrap_or(n)
    }
}

/// Applies deformers in order to the posed positions and normals of `mesh`; each one is
/// measured against the bounds of the pose it receives, so `bend` then `twist` composes as
/// expected. The reference pose is untouched.
pub fn deform(mesh: &mut RenderMesh, deformers: &[Deformer]) {
    for d in deformers {
        let b = mesh.bounds();
        let (ps, ns) = (&mut mesh.positions, &mut mesh.normals);
        for (p, n) in ps.iter_mut().zip(ns.iter_mut()) {
            *n = d.apply_normal(&b, *p, *n);
            *p = d.apply_point(&b, *p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_forms() {
        assert_eq!("bend:45".parse::<Deformer>().unwrap().axis, Axis::Y);
        assert_eq!("twist:-90:x".parse::<Deformer>().unwrap().kind, DeformKind::Twist);
        for bad in ["bend", "bend:x", "wobble:3", "bend:10:w", "bend:1:y:2", "bend:nan"] {
            assert!(bad.parse::<Deformer>().is_err(), "{bad}");
        }
    }

    #[test]
    fn bend_preserves_arc_length_of_the_axis_and_turns_the_end() {
        let b = Aabb::new(Vec3::new(-0.5, 0.0, -0.5), Vec3::new(0.5, 2.0, 0.5));
        let d: Deformer = "bend:90".parse().unwrap();
        let top = d.apply_point(&b, Vec3::new(0.0, 2.0, 0.0));
        // A quarter circle of length 2: radius 4/pi, centre at x = -r.
        let r = 4.0 / std::f32::consts::PI;
        assert!((top - Vec3::new(-r, r, 0.0)).length() < 1e-4, "{top:?}");
        let n = d.apply_normal(&b, Vec3::new(0.5, 2.0, 0.0), Vec3::X);
        assert!((n - Vec3::Y).length() < 1e-3, "{n:?}");
        // The fixed end does not move.
        assert!((d.apply_point(&b, Vec3::new(0.3, 0.0, 0.1)) - Vec3::new(0.3, 0.0, 0.1)).length() < 1e-6);
    }

    #[test]
    fn twist_rotates_about_the_axis() {
        let b = Aabb::new(Vec3::new(-1.0, 0.0, -1.0), Vec3::new(1.0, 1.0, 1.0));
        let d: Deformer = "twist:90".parse().unwrap();
        let p = d.apply_point(&b, Vec3::new(1.0, 1.0, 0.0));
        assert!((p - Vec3::new(0.0, 1.0, 1.0)).length() < 1e-5, "{p:?}");
        let n = d.apply_normal(&b, Vec3::new(1.0, 1.0, 0.0), Vec3::X);
        assert!(n.dot(Vec3::Z) > 0.8, "{n:?}");
    }
}
