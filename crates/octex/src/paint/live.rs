//! Live strokes (a stroke painted piece by piece while the pointer moves) and symmetry.
//!
//! # Pieces
//!
//! Within one stroke the coverage of a pixel is the maximum over the stroke's dabs
//! ([`Coverage`]), so painting a stroke whole composites `T1 = mix(T0, c, a)` with `a` that
//! maximum. A live stroke arrives in pieces; after the pieces so far a pixel has taken
//! coverage `a`, and a new piece raises it to `a' >= a`. Compositing the *increase*
//!
//! ```text
//! alpha = (a' - a) / (1 - a)            mix(mix(T0, c, a), c, alpha) = mix(T0, c, a')
//! ```
//!
//! (`T0 + a (c - T0) + alpha (1 - a)(c - T0) = T0 + a' (c - T0)`) gives, after the last
//! piece, the whole stroke's value up to the rounding of the samples each piece stores. The
//! dabs of the pieces are the dabs of the whole stroke ([`DabTrail`]), so `a'` after the last
//! piece is the whole stroke's coverage exactly; with one piece, `alpha = a` bit for bit and
//! the stroke is [`apply_stroke`](super::apply_stroke) exactly. Replaying the same pieces
//! ([`Stroke::pieces`](super::Stroke::pieces)) gives the same tree bit for bit.
//!
//! # Symmetry
//!
//! A [`Mirror`] paints the stroke a second time, reflected across a model-space plane
//! perpendicular to an axis. The reflected stroke is painted through the reflected camera
//! (eye, target and up reflected): that camera sees the reflected model exactly as the
//! original camera sees the model, left and right swapped, so the reflected stroke is the same
//! screen polyline with `x` replaced by `width - x`. On a symmetric model this paints the
//! mirror image of the stroke, hidden surfaces and back faces excluded as for any stroke; on
//! an asymmetric one it paints where the reflected view's rays meet the model. The two halves
//! are composited one after the other, so where they overlap (near the plane) paint of
//! opacity `o` reaches `1 - (1 - o)^2`.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::apply::{apply_coverage_with, Scratch, Settings, StrokeReport};
use super::brush::Brush;
use super::camera::Camera;
use super::raster::ProjectedSurface;
use super::stroke::{stroke_work, Coverage, Dab, DabTrail, StrokePoint};
use crate::error::{Error, Result};
use crate::geom::Aabb;
use crate::surface::Surface;
use crate::tree::Octex;

/// A model-space axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    /// The x axis (a mirror across the plane x = const).
    X,
    /// The y axis.
    Y,
    /// The z axis.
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

/// Where a mirror plane passes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MirrorPlane {
    /// Through the centre of the model's bounding box.
    #[default]
    Center,
    /// Through the model-space origin.
    Origin,
}

/// Symmetry: a model-space plane perpendicular to `axis`, through `through`.
///
/// In scripts: `"mirror": "x"` (through the bounding box centre), with
/// `"mirror_through": "origin"` for the plane through the origin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Mirror {
    /// The plane's normal axis.
    pub axis: Axis,
    /// The point the plane passes through.
    pub through: MirrorPlane,
}

impl Mirror {
    /// The plane's coordinate along [`Mirror::axis`] for a model with bounding box `bounds`.
    pub fn offset(&self, bounds: &Aabb) -> f32 {
        match self.through {
            MirrorPlane::Center => bounds.center()[self.axis.index()],
            MirrorPlane::Origin => 0.0,
        }
    }

    /// `p` reflected across the plane at coordinate `offset`.
    pub fn reflect_point(&self, p: Vec3, offset: f32) -> Vec3 {
        let mut q = p;
        q[self.axis.index()] = 2.0 * offset - p[self.axis.index()];
        q
    }

    /// The direction `v` reflected.
    pub fn reflect_vector(&self, v: Vec3) -> Vec3 {
        let mut w = v;
        w[self.axis.index()] = -v[self.axis.index()];
        w
    }

    /// The camera whose image of the reflected model is `camera`'s image of the model with
    /// left and right swapped: a point seen at `(x, y)` through `camera` is seen reflected at
    /// `(width - x, y)` through it.
    pub fn camera(&self, camera: &Camera, offset: f32) -> Camera {
        Camera {
            eye: self.reflect_point(camera.eye, offset),
            target: self.reflect_point(camera.target, offset),
            up: self.reflect_vector(camera.up),
            ..*camera
        }
    }
}

/// One image a live stroke paints through: the stroke's own camera, or the mirrored one.
#[derive(Debug)]
struct Pass {
    projected: ProjectedSurface,
    trail: DabTrail,
    /// Coverage laid so far per pixel of the image (the maximum over the dabs so far);
    /// allocated with the first dab.
    laid: Vec<f32>,
    /// The mirrored pass: screen x becomes `width - x`.
    flip: bool,
}

impl Pass {
    fn new(projected: ProjectedSurface, brush: &Brush, flip: bool) -> Pass {
        Pass { projected, trail: DabTrail::new(brush), laid: Vec::new(), flip }
    }

    #[allow(clippy::too_many_arguments)]
    fn piece(
        &mut self,
        tex: &mut Octex,
        surface: &Surface,
        brush: &Brush,
        points: &[StrokePoint],
        finish: bool,
        settings: &Settings,
        scratch: &mut Scratch,
        dabs: &mut Vec<Dab>,
        work: &mut u64,
    ) -> Result<StrokeReport> {
        let cam = *self.projected.camera();
        dabs.clear();
        if self.flip {
            let w = cam.width as f32;
            let flipped: Vec<StrokePoint> = points.iter().map(|p| StrokePoint { x: w - p.x, ..*p }).collect();
            self.trail.extend(&flipped, dabs)?;
        } else {
            self.trail.extend(points, dabs)?;
        }
        if finish {
            dabs.extend(self.trail.finish());
        }
        // The work budget counts the whole stroke, both images when mirrored: each piece is
        // checked, with what the pieces before it cost, before it is painted.
        *work = stroke_work(dabs, points.len(), cam.width, cam.height, *work)?;
        if dabs.is_empty() {
            return Ok(StrokeReport::default());
        }
        let clock = std::time::Instant::now();
        let mut cov = Coverage::from_dabs_reusing(
            dabs,
            brush.hardness,
            cam.width,
            cam.height,
            std::mem::take(&mut scratch.coverage),
        );
        if self.laid.is_empty() {
            self.laid = vec![0.0; cam.width as usize * cam.height as usize];
        }
        let r = cov.rect();
        let (w, rw) = (cam.width as usize, r.width() as usize);
        if rw > 0 {
            for (row, vals) in cov.values_mut().chunks_mut(rw).enumerate() {
                let at = (r.y0 as usize + row) * w + r.x0 as usize;
                for (v, laid) in vals.iter_mut().zip(&mut self.laid[at..at + rw]) {
                    let (old, new) = (*laid, v.max(*laid));
                    // The increase, composited over what the earlier pieces left (the module
                    // docs derive it); exactly `new` when nothing was laid here before.
                    *v = if new > old { (new - old) / (1.0 - old) } else { 0.0 };
                    *laid = new;
                }
            }
        }
        let took = clock.elapsed();
        let mut report = apply_coverage_with(tex, surface, &self.projected, brush, cov, settings, scratch)?;
        report.timings.coverage += took;
        Ok(report)
    }
}

/// A stroke being painted piece by piece, through its camera and, with a [`Mirror`], the
/// mirrored camera. [`Session`](super::Session) holds it between
/// [`begin_stroke`](super::Session::begin_stroke) and
/// [`end_stroke`](super::Session::end_stroke).
#[derive(Debug)]
pub struct LiveStroke {
    brush: Brush,
    settings: Settings,
    primary: Pass,
    mirrored: Option<Pass>,
    dabs: Vec<Dab>,
    points: usize,
    mirror: Option<Mirror>,
    /// The work of the pieces laid so far, both passes ([`stroke_work`]).
    work: u64,
}

impl LiveStroke {
    /// A stroke of `brush` seen through `projected`'s camera, and through `mirrored`'s (the
    /// [`Mirror::camera`] of it) when mirrored.
    pub(crate) fn new(
        projected: ProjectedSurface,
        mirrored: Option<(Mirror, ProjectedSurface)>,
        brush: Brush,
        settings: Settings,
    ) -> LiveStroke {
        let mirror = mirrored.as_ref().map(|m| m.0);
        LiveStroke {
            primary: Pass::new(projected, &brush, false),
            mirrored: mirrored.map(|(_, p)| Pass::new(p, &brush, true)),
            brush,
            settings,
            dabs: Vec::new(),
            points: 0,
            mirror,
            work: 0,
        }
    }

    /// The brush.
    pub fn brush(&self) -> &Brush {
        &self.brush
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        self.primary.projected.camera()
    }

    /// The mirror, if any.
    pub fn mirror(&self) -> Option<Mirror> {
        self.mirror
    }

    /// Points received so far.
    pub fn point_count(&self) -> usize {
        self.points
    }

    /// Paints the dabs that `points` add to the stroke (and, with `finish`, its closing dab).
    pub(crate) fn extend(
        &mut self,
        tex: &mut Octex,
        surface: &Surface,
        points: &[StrokePoint],
        finish: bool,
        scratch: &mut Scratch,
    ) -> Result<StrokeReport> {
        for (i, p) in points.iter().enumerate() {
            if !(p.x.is_finite() && p.y.is_finite()) {
                return Err(Error::InvalidParameter(format!(
                    "points[{}]: coordinates must be finite",
                    self.points + i
                )));
            }
            if !(0.0..=1.0).contains(&p.pressure) {
                return Err(Error::InvalidParameter(format!(
                    "points[{}]: pressure must be between 0 and 1",
                    self.points + i
                )));
            }
        }
        if self.points == 0 && points.is_empty() && finish {
            return Err(Error::InvalidParameter("points: a stroke needs at least one point".into()));
        }
        self.points += points.len();
        let (b, s) = (&self.brush, &self.settings);
        let (dabs, work) = (&mut self.dabs, &mut self.work);
        let mut report = self.primary.piece(tex, surface, b, points, finish, s, scratch, dabs, work)?;
        if let Some(m) = &mut self.mirrored {
            report.absorb(m.piece(tex, surface, b, points, finish, s, scratch, dabs, work)?);
        }
        Ok(report)
    }

    /// The projected surfaces back (the session's caches).
    pub(crate) fn into_projected(self) -> (ProjectedSurface, Option<ProjectedSurface>) {
        (self.primary.projected, self.mirrored.map(|m| m.projected))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mirrored_camera_sees_reflected_points_at_the_mirrored_pixel() {
        let cam = Camera::new(Vec3::new(0.7, 0.4, 2.6), Vec3::new(0.1, -0.05, 0.0), Vec3::Y, 640, 480);
        for axis in [Axis::X, Axis::Y, Axis::Z] {
            let m = Mirror { axis, through: MirrorPlane::Center };
            let b = Aabb { min: Vec3::new(-0.3, -0.2, -0.4), max: Vec3::new(0.5, 0.6, 0.2) };
            let off = m.offset(&b);
            let mc = m.camera(&cam, off);
            mc.validate().unwrap();
            for p in [Vec3::new(0.1, 0.2, 0.3), Vec3::new(-0.4, 0.0, 0.1), Vec3::new(0.3, -0.3, -0.2)] {
                let s = cam.project(p).unwrap();
                let t = mc.project(m.reflect_point(p, off)).unwrap();
                assert!((t.x - (640.0 - s.x)).abs() < 1e-2 && (t.y - s.y).abs() < 1e-2, "{axis:?} {p}: {s} vs {t}");
                assert!((t.z - s.z).abs() <= 1e-5 * s.z.abs().max(1e-6), "same depth");
            }
        }
        let o = Mirror { axis: Axis::Y, through: MirrorPlane::Origin };
        assert_eq!(o.offset(&Aabb { min: Vec3::ONE, max: Vec3::splat(3.0) }), 0.0);
        assert_eq!(o.reflect_point(Vec3::new(1.0, 2.0, 3.0), 0.0), Vec3::new(1.0, -2.0, 3.0));
    }
}
