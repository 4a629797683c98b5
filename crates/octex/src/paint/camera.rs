//! A perspective pinhole camera and the transforms between model space and screen pixels.
//!
//! Screen space: `x` in pixels from the left edge, `y` in pixels from the **top** edge (the
//! pixel `(i, j)` has its centre at `(i + 0.5, j + 0.5)`), and `z` the depth-buffer value.
//! Depth is *reversed and infinite* (`z = near / view_depth`): 1 on the near plane, falling
//! towards 0 at infinity. Reversed depth keeps f32 precision roughly uniform in relative terms,
//! so unprojecting a depth-buffer value (the paper's z-buffer method) lands within about 1e-6 of
//! the eye distance of the true point, whatever the model's scale, and there is no far plane to
//! choose.
//!
//! The renderer uses the same camera (`octex::paint::Camera`), so that a view painted here is
//! the view rendered there.

use glam::{Mat4, Vec2, Vec3, Vec4, Vec4Swizzles};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Farthest an eye or target may lie from the origin (largest coordinate, model units):
/// beyond it the squared distances the camera computes overflow f32, and a target near the
/// origin is lost in the eye's rounding.
pub const MAX_CAMERA_COORD: f32 = 1e15;

/// The largest image side accepted (pixels); bounds every per-pixel buffer.
pub const MAX_IMAGE_SIDE: u32 = 16384;

/// A perspective camera looking from `eye` at `target`.
///
/// JSON form (as in paint scripts): `{"eye": [0, 0, 3], "target": [0, 0, 0], "up": [0, 1, 0],
/// "fov_y": 40, "width": 1024, "height": 768}`; every field but `eye` has a default (target the
/// origin, up +y, 40 degrees, 1024 x 768, near 0.01).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Eye position in model space.
    pub eye: Vec3,
    /// The point looked at, in model space.
    #[serde(default)]
    pub target: Vec3,
    /// Up direction (need not be orthogonal to the view direction, must not be parallel).
    #[serde(default = "default_up")]
    pub up: Vec3,
    /// Vertical field of view in degrees.
    #[serde(default = "default_fov_y")]
    pub fov_y: f32,
    /// Image width in pixels.
    #[serde(default = "default_width")]
    pub width: u32,
    /// Image height in pixels.
    #[serde(default = "default_height")]
    pub height: u32,
    /// Distance of the near clipping plane from the eye (model units). With reversed depth it
    /// only needs to be smaller than the closest surface painted.
    #[serde(default = "default_near")]
    pub near: f32,
}

fn default_up() -> Vec3 {
    Vec3::Y
}
fn default_fov_y() -> f32 {
    40.0
}
fn default_width() -> u32 {
    1024
}
fn default_height() -> u32 {
    768
}
fn default_near() -> f32 {
    0.01
}

impl Camera {
    /// A camera with the default field of view (40 degrees) and near plane (0.01).
    pub fn new(eye: Vec3, target: Vec3, up: Vec3, width: u32, height: u32) -> Camera {
        Camera { eye, target, up, fov_y: default_fov_y(), width, height, near: default_near() }
    }

    /// A camera at `eye` looking at `target`, framing a sphere of `radius` around the target
    /// so that it just fills the image height.
    pub fn framing(target: Vec3, radius: f32, direction: Vec3, width: u32, height: u32) -> Camera {
        let fov_y = default_fov_y();
        let dist = radius / (0.5 * fov_y.to_radians()).sin();
        let dir = direction.try_normalize().unwrap_or(Vec3::Z);
        let up = if dir.y.abs() > 0.99 { Vec3::Z } else { Vec3::Y };
        Camera { eye: target + dir * dist, target, up, fov_y, width, height, near: dist * 1e-3 }
    }

    /// Checks that the camera is usable: finite values, eye and target within
    /// [`MAX_CAMERA_COORD`] of the origin, eye away from target, up not parallel to the view
    /// direction, field of view in (0, 180), image sides in 1..=16384, near > 0.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str| Err(Error::InvalidParameter(format!("camera.{what}")));
        if !self.eye.is_finite() {
            return bad("eye: not finite");
        }
        if !self.target.is_finite() {
            return bad("target: not finite");
        }
        if !self.up.is_finite() {
            return bad("up: not finite");
        }
        // Before the direction checks: a far eye makes `target - eye` lose the target (and
        // its square overflow), which they would misreport.
        for (name, p) in [("eye", self.eye), ("target", self.target)] {
            let far = p.abs().max_element();
            if far > MAX_CAMERA_COORD {
                return Err(Error::InvalidParameter(format!(
                    "camera.{name}: {far:e} from the origin, too far (at most {MAX_CAMERA_COORD:e} model units)"
                )));
            }
        }
        let dir = self.target - self.eye;
        if dir.length_squared() <= f32::MIN_POSITIVE || !dir.is_finite() {
            return bad("target: must differ from eye");
        }
        if dir.normalize().cross(self.up.normalize_or_zero()).length() < 1e-4 {
            return bad("up: must not be parallel to the view direction");
        }
        if !(self.fov_y > 0.0 && self.fov_y < 180.0) {
            return bad("fov_y: must be between 0 and 180 degrees");
        }
        if self.width == 0 || self.width > MAX_IMAGE_SIDE {
            return Err(Error::InvalidParameter(format!("camera.width: must be 1..={MAX_IMAGE_SIDE}")));
        }
        if self.height == 0 || self.height > MAX_IMAGE_SIDE {
            return Err(Error::InvalidParameter(format!("camera.height: must be 1..={MAX_IMAGE_SIDE}")));
        }
        if !(self.near > 0.0 && self.near.is_finite()) {
            return bad("near: must be positive");
        }
        Ok(())
    }

    /// Width over height.
    pub fn aspect(&self) -> f32 {
        self.width as f32 / self.height.max(1) as f32
    }

    /// `view_from_model`: right-handed look-at; the camera looks down its -z axis.
    pub fn view(&self) -> Mat4 {
        Mat4::look_at_rh(self.eye, self.target, self.up)
    }

    /// `clip_from_view`: reversed, infinite perspective (NDC z = near / view depth).
    pub fn proj(&self) -> Mat4 {
        Mat4::perspective_infinite_reverse_rh(self.fov_y.to_radians(), self.aspect(), self.near)
    }

    /// `screen_from_clip`: NDC x, y in -1..1 to pixels (y down), z unchanged.
    pub fn viewport(&self) -> Mat4 {
        let w = self.width as f32;
        let h = self.height as f32;
        Mat4::from_cols(
            Vec4::new(0.5 * w, 0.0, 0.0, 0.0),
            Vec4::new(0.0, -0.5 * h, 0.0, 0.0),
            Vec4::new(0.0, 0.0, 1.0, 0.0),
            Vec4::new(0.5 * w, 0.5 * h, 0.0, 1.0),
        )
    }

    /// `screen_from_model` = viewport * proj * view (apply to a point, then divide by w).
    pub fn screen_from_model(&self) -> Mat4 {
        self.viewport() * self.proj() * self.view()
    }

    /// `model_from_screen`, the inverse of [`Camera::screen_from_model`].
    pub fn model_from_screen(&self) -> Mat4 {
        self.screen_from_model().inverse()
    }

    /// The focal length in pixels: a segment of length `l` at view depth `d`, parallel to the
    /// image plane, spans `l * focal_px() / d` pixels.
    pub fn focal_px(&self) -> f32 {
        0.5 * self.height as f32 / (0.5 * self.fov_y.to_radians()).tan()
    }

    /// The model-space size of one pixel at view depth `depth`.
    pub fn pixel_footprint(&self, depth: f32) -> f32 {
        depth / self.focal_px()
    }

    /// The distance of `p` in front of the eye along the view axis (negative behind it).
    pub fn view_depth(&self, p: Vec3) -> f32 {
        (self.target - self.eye).normalize_or_zero().dot(p - self.eye)
    }

    /// Projects a model-space point to screen space `(x px, y px, z depth)`, or `None` when
    /// it lies behind the near plane.
    pub fn project(&self, p: Vec3) -> Option<Vec3> {
        Self::project_with(&self.screen_from_model(), p)
    }

    /// [`Camera::project`] with a precomputed `screen_from_model` (for loops).
    #[inline]
    pub fn project_with(screen_from_model: &Mat4, p: Vec3) -> Option<Vec3> {
        let c = *screen_from_model * p.extend(1.0);
        // With the reversed infinite projection, w is the view depth and z = near.
        if c.w <= 0.0 || c.z > c.w {
            return None;
        }
        Some(c.xyz() / c.w)
    }

    /// The model-space point at screen position `(x, y)` and depth-buffer value `z`
    /// (the inverse projection; `z` must be > 0, i.e. not at infinity).
    pub fn unproject(&self, screen: Vec3) -> Vec3 {
        Self::unproject_with(&self.model_from_screen(), screen)
    }

    /// [`Camera::unproject`] with a precomputed `model_from_screen`.
    #[inline]
    pub fn unproject_with(model_from_screen: &Mat4, screen: Vec3) -> Vec3 {
        let m = *model_from_screen * screen.extend(1.0);
        m.xyz() / m.w
    }

    /// The ray through screen position `(x, y)` (pixels): origin at the eye, unit direction.
    pub fn ray(&self, pixel: Vec2) -> (Vec3, Vec3) {
        let far = self.unproject(pixel.extend(0.5));
        (self.eye, (far - self.eye).normalize_or_zero())
    }

    /// True when a screen position lies inside the image.
    pub fn in_view(&self, screen: Vec3) -> bool {
        screen.x >= 0.0
            && screen.y >= 0.0
            && screen.x < self.width as f32
            && screen.y < self.height as f32
            && screen.z > 0.0
            && screen.z <= 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera::new(Vec3::new(0.3, 0.2, 3.0), Vec3::ZERO, Vec3::Y, 640, 480)
    }

    /// Regression (issue 10): an eye 1e30 away was reported as "up: must not be parallel"
    /// by the core (only the CLI's camera reader said it was too far).
    #[test]
    fn a_far_eye_or_target_is_too_far_not_parallel() {
        let mut c = cam();
        c.eye = Vec3::new(1e30, 0.0, 0.0);
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("camera.eye: 1e30 from the origin, too far"), "{e}");
        let mut c = cam();
        c.target = Vec3::new(0.0, -2e15, 0.0);
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("camera.target: 2e15 from the origin, too far"), "{e}");
        // At the limit it is still a camera.
        let mut c = cam();
        c.eye = Vec3::new(0.0, 0.0, MAX_CAMERA_COORD);
        c.validate().unwrap();
    }

    #[test]
    fn project_unproject_round_trip() {
        let c = cam();
        for p in [Vec3::ZERO, Vec3::new(0.5, -0.25, 0.1), Vec3::new(-0.7, 0.6, -0.9)] {
            let s = c.project(p).unwrap();
            let q = c.unproject(s);
            assert!((p - q).length() < 1e-5, "{p} -> {s} -> {q}");
        }
    }

    #[test]
    fn target_projects_to_image_centre_and_y_points_down() {
        let c = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 640, 480);
        let s = c.project(Vec3::ZERO).unwrap();
        assert!((s.x - 320.0).abs() < 1e-3 && (s.y - 240.0).abs() < 1e-3);
        let up = c.project(Vec3::new(0.0, 0.5, 0.0)).unwrap();
        assert!(up.y < 240.0);
        let right = c.project(Vec3::new(0.5, 0.0, 0.0)).unwrap();
        assert!(right.x > 320.0);
        // Depth is reversed: nearer is larger.
        let near = c.project(Vec3::new(0.0, 0.0, 1.0)).unwrap();
        assert!(near.z > s.z);
        assert!((s.z - c.near / 3.0).abs() < 1e-6);
    }

    #[test]
    fn behind_the_eye_does_not_project() {
        assert!(cam().project(Vec3::new(0.0, 0.0, 10.0)).is_none());
    }

    #[test]
    fn footprint_matches_projection() {
        let c = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 640, 480);
        let a = c.project(Vec3::ZERO).unwrap();
        let b = c.project(Vec3::new(0.01, 0.0, 0.0)).unwrap();
        let px = (b.x - a.x) * c.pixel_footprint(3.0);
        assert!((px - 0.01).abs() < 1e-5);
    }

    #[test]
    fn ray_hits_the_projected_point() {
        let c = cam();
        let p = Vec3::new(0.2, 0.1, -0.3);
        let s = c.project(p).unwrap();
        let (o, d) = c.ray(s.truncate());
        let t = (p - o).dot(d);
        assert!((o + d * t - p).length() < 1e-5);
    }

    #[test]
    fn json_defaults_and_unknown_fields() {
        let c: Camera = serde_json::from_str(r#"{"eye": [0, 0, 3]}"#).unwrap();
        assert_eq!(c.width, 1024);
        assert_eq!(c.up, Vec3::Y);
        assert!(serde_json::from_str::<Camera>(r#"{"eye": [0, 0, 3], "zoom": 2}"#).is_err());
        let full = r#"{"eye": [0, 0, 3], "target": [0, 0, 0], "up": [0, 1, 0],
                       "fov_y": 40, "width": 1024, "height": 768}"#;
        let c: Camera = serde_json::from_str(full).unwrap();
        assert_eq!(c.height, 768);
        c.validate().unwrap();
    }

    #[test]
    fn validate_rejects_bad_cameras() {
        let mut c = cam();
        c.target = c.eye;
        assert!(c.validate().is_err());
        let mut c = cam();
        c.up = c.target - c.eye;
        assert!(c.validate().is_err());
        let mut c = cam();
        c.width = 0;
        assert!(c.validate().is_err());
        let mut c = cam();
        c.fov_y = 180.0;
        assert!(c.validate().is_err());
    }
}
