//! The perspective camera shared by rendering and painting.

use glam::{Mat4, Vec3, Vec4};
use octex::{Aabb, Error, Result};
use serde::{Deserialize, Serialize};

/// The largest image edge the camera accepts, in pixels (bounds every buffer the renderer
/// allocates: 16384 x 16384 samples x spp).
pub const MAX_IMAGE_EDGE: u32 = 16384;

fn default_up() -> Vec3 {
    Vec3::Y
}
fn default_fov() -> f32 {
    40.0
}
fn default_width() -> u32 {
    1024
}
fn default_height() -> u32 {
    768
}

/// A perspective pinhole camera: where it is, what it looks at, its vertical field of view
/// and its image size.
///
/// Its JSON form is the camera object of paint scripts:
/// `{"eye":[0,0,3],"target":[0,0,0],"up":[0,1,0],"fov_y":40,"width":1024,"height":768}`
/// (`up`, `fov_y`, `width` and `height` have defaults: +y, 40 degrees, 1024 x 768).
///
/// Screen space has its origin at the top-left corner of the image, x to the right and y
/// down, in pixels; pixel `(i, j)` covers `[i, i+1) x [j, j+1)`.
///
/// ```
/// use octex_render::Camera;
/// let cam: Camera = serde_json::from_str(
///     r#"{"eye":[0,0,3],"target":[0,0,0],"up":[0,1,0],"fov_y":40,"width":1024,"height":768}"#,
/// ).unwrap();
/// let p = cam.project(glam::Vec3::ZERO).unwrap();
/// assert!((p.x - 512.0).abs() < 1e-3 && (p.y - 384.0).abs() < 1e-3);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// The centre of projection, in world (= posed model) space.
    pub eye: Vec3,
    /// The point the camera looks at (the image centre).
    pub target: Vec3,
    /// Which way is up; need not be orthogonal to the view direction.
    #[serde(default = "default_up")]
    pub up: Vec3,
    /// Vertical field of view, degrees.
    #[serde(rename = "fov_y", default = "default_fov")]
    pub fov_y_deg: f32,
    /// Image width in pixels.
    #[serde(default = "default_width")]
    pub width: u32,
    /// Image height in pixels.
    #[serde(default = "default_height")]
    pub height: u32,
}

impl Camera {
    /// Checks that the camera can form an image.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a zero or oversized image, a field of view outside
    /// (0, 179] degrees, non-finite numbers, an eye on the target or an up vector parallel to
    /// the view direction.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: &str| Err(Error::InvalidParameter(format!("camera: {m}")));
        if self.width == 0
            || self.height == 0
            || self.width > MAX_IMAGE_EDGE
            || self.height > MAX_IMAGE_EDGE
        {
            return bad(&format!(
                "image size {}x{} must be between 1x1 and {MAX_IMAGE_EDGE}x{MAX_IMAGE_EDGE}",
                self.width, self.height
            ));
        }
        if !(self.fov_y_deg > 0.0 && self.fov_y_deg <= 179.0) {
            return bad(&format!(
                "fov_y {} must be in (0, 179] degrees",
                self.fov_y_deg
            ));
        }
        if !(self.eye.is_finite() && self.target.is_finite() && self.up.is_finite()) {
            return bad("eye, target and up must be finite");
        }
        let f = self.target - self.eye;
        if f.length() <= 1e-12 * self.eye.length().max(1.0) {
            return bad("eye and target coincide");
        }
        if f.normalize().cross(self.up.normalize_or_zero()).length() < 1e-6 {
            return bad("up is parallel to the view direction (or zero)");
        }
        Ok(())
    }

    /// Width over height.
    pub fn aspect(&self) -> f32 {
        self.width as f32 / self.height.max(1) as f32
    }

    /// The distance of the near clipping plane: a thousandth of the eye-target distance.
    pub fn near(&self) -> f32 {
        (self.eye.distance(self.target) * 1e-3).max(1e-6)
    }

    /// `view_from_world`: right-handed, the camera looks down -z.
    pub fn view(&self) -> Mat4 {
        Mat4::look_at_rh(self.eye, self.target, self.up)
    }

    /// `clip_from_view`: perspective with an infinite far plane, depth in [0, 1].
    pub fn proj(&self) -> Mat4 {
        Mat4::perspective_infinite_rh(self.fov_y_deg.to_radians(), self.aspect(), self.near())
    }

    /// `screen_from_clip`: NDC x, y in [-1, 1] to pixels (origin top-left, y down); z kept.
    pub fn viewport(&self) -> Mat4 {
        let (w, h) = (self.width as f32, self.height as f32);
        Mat4::from_cols(
            Vec4::new(0.5 * w, 0.0, 0.0, 0.0),
            Vec4::new(0.0, -0.5 * h, 0.0, 0.0),
            Vec4::new(0.0, 0.0, 1.0, 0.0),
            Vec4::new(0.5 * w, 0.5 * h, 0.0, 1.0),
        )
    }

    /// `screen_from_model` (the model drawn in its posed, world-space coordinates): apply it
    /// to a point with `w = 1` and divide by `w` to get pixel x, y and depth in [0, 1].
    pub fn screen_from_model(&self) -> Mat4 {
        self.viewport() * self.proj() * self.view()
    }

    /// Projects a point to pixel coordinates (x, y) and depth (z in [0, 1]); `None` when
    /// the point is not in front of the near plane.
    pub fn project(&self, p: Vec3) -> Option<Vec3> {
        let c = self.screen_from_model() * p.extend(1.0);
        if c.w <= self.near() * 0.999 {
            return None;
        }
        Some(c.truncate() / c.w)
    }

    /// The camera's orthonormal basis in world space: (right, up, backward), so that the
    /// view direction is `-backward`.
    pub fn basis(&self) -> (Vec3, Vec3, Vec3) {
        let back = (self.eye - self.target).normalize();
        let right = self.up.cross(back).normalize();
        (right, back.cross(right), back)
    }

    /// The world-space ray through pixel coordinates `(x, y)` (pixel centres at `+0.5`):
    /// origin at the eye, unit direction.
    pub fn ray(&self, x: f32, y: f32) -> (Vec3, Vec3) {
        let (r, u, b) = self.basis();
        let t = (0.5 * self.fov_y_deg.to_radians()).tan();
        let nx = (2.0 * x / self.width as f32 - 1.0) * t * self.aspect();
        let ny = (1.0 - 2.0 * y / self.height as f32) * t;
        (self.eye, (r * nx + u * ny - b).normalize())
    }

    /// A camera that frames the whole of `bounds` from the front, a little above and to the
    /// right (a three-quarter view), with the given image size and a 40 degree field of view.
    pub fn framing(bounds: &Aabb, width: u32, height: u32) -> Camera {
        let fov_y_deg: f32 = 40.0;
        let (center, radius) = if bounds.is_empty() {
            (Vec3::ZERO, 1.0)
        } else {
            (bounds.center(), (0.5 * bounds.extent().length()).max(1e-6))
        };
        let aspect = width as f32 / height.max(1) as f32;
        let half_y = 0.5 * fov_y_deg.to_radians();
        let half_x = (half_y.tan() * aspect).atan();
        // The bounding sphere fits inside the narrower half-angle, with a 5% margin.
        let dist = 1.05 * radius / half_y.min(half_x).sin();
        let dir = Vec3::new(0.45, 0.35, 1.0).normalize();
        Camera {
            eye: center + dir * dist,
            target: center,
            up: Vec3::Y,
            fov_y_deg,
            width,
            height,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_paint_script_camera_and_rejects_unknown_fields() {
        let c: Camera = serde_json::from_str(
            r#"{"eye":[0,0,3],"target":[0,0,0],"up":[0,1,0],"fov_y":40,"width":1024,"height":768}"#,
        )
        .unwrap();
        assert_eq!(c.width, 1024);
        assert_eq!(c.fov_y_deg, 40.0);
        c.validate().unwrap();
        assert!(
            serde_json::from_str::<Camera>(r#"{"eye":[0,0,3],"target":[0,0,0],"fov":3}"#).is_err()
        );
        let d: Camera = serde_json::from_str(r#"{"eye":[0,0,3],"target":[0,0,0]}"#).unwrap();
        assert_eq!((d.width, d.height, d.up), (1024, 768, Vec3::Y));
    }

    #[test]
    fn project_and_ray_agree() {
        let c = Camera {
            eye: Vec3::new(1.0, 2.0, 5.0),
            target: Vec3::new(0.1, 0.2, 0.0),
            up: Vec3::Y,
            fov_y_deg: 50.0,
            width: 300,
            height: 200,
        };
        for &(x, y) in &[(10.5f32, 20.5f32), (150.0, 100.0), (299.0, 1.0)] {
            let (o, d) = c.ray(x, y);
            let p = c.project(o + d * 3.7).unwrap();
            assert!(
                (p.x - x).abs() < 1e-2 && (p.y - y).abs() < 1e-2,
                "{p:?} vs {x},{y}"
            );
        }
        assert!(c.project(c.eye - (c.target - c.eye)).is_none());
    }

    #[test]
    fn framing_keeps_the_box_inside_the_image() {
        let b = Aabb::new(Vec3::new(-1.0, 0.0, -2.0), Vec3::new(3.0, 1.0, 2.0));
        let c = Camera::framing(&b, 320, 100);
        c.validate().unwrap();
        for i in 0..8 {
            let p = Vec3::new(
                if i & 1 == 0 { b.min.x } else { b.max.x },
                if i & 2 == 0 { b.min.y } else { b.max.y },
                if i & 4 == 0 { b.min.z } else { b.max.z },
            );
            let s = c.project(p).unwrap();
            assert!(
                s.x >= 0.0 && s.x <= 320.0 && s.y >= 0.0 && s.y <= 100.0,
                "{s:?}"
            );
        }
    }

    #[test]
    fn invalid_cameras_are_errors() {
        let mut c = Camera::framing(&Aabb::new(Vec3::ZERO, Vec3::ONE), 10, 10);
        c.width = 0;
        assert!(c.validate().is_err());
        let mut c = Camera::framing(&Aabb::new(Vec3::ZERO, Vec3::ONE), 10, 10);
        c.target = c.eye;
        assert!(c.validate().is_err());
        let mut c = Camera::framing(&Aabb::new(Vec3::ZERO, Vec3::ONE), 10, 10);
        c.up = c.target - c.eye;
        assert!(c.validate().is_err());
    }
}
