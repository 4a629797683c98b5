//! The camera: the core's shared perspective camera ([`octex::paint::Camera`], the one paint
//! scripts use, so a painted view is the rendered view), plus what rendering adds to it.
//!
//! Its JSON form is the camera object of paint scripts:
//! `{"eye":[0,0,3],"target":[0,0,0],"up":[0,1,0],"fov_y":40,"width":1024,"height":768}`.
//! Screen space has its origin at the top-left corner, x right, y down, in pixels.
//!
//! ```
//! use octex_render::Camera;
//! let cam: Camera = serde_json::from_str(
//!     r#"{"eye":[0,0,3],"target":[0,0,0],"up":[0,1,0],"fov_y":40,"width":1024,"height":768}"#,
//! ).unwrap();
//! let p = cam.project(glam::Vec3::ZERO).unwrap();
//! assert!((p.x - 512.0).abs() < 1e-3 && (p.y - 384.0).abs() < 1e-3);
//! ```

use glam::Vec3;
use octex::Aabb;

pub use octex::paint::camera::MAX_IMAGE_SIDE;
pub use octex::paint::Camera;

/// The camera's orthonormal basis in world space: (right, up, backward), so that the view
/// direction is `-backward`.
pub fn basis(camera: &Camera) -> (Vec3, Vec3, Vec3) {
    let back = (camera.eye - camera.target).normalize();
    let right = camera.up.cross(back).normalize();
    (right, back.cross(right), back)
}

/// A camera that frames the whole of `bounds` from the front, a little above and to the
/// right (a three-quarter view), with the given image size and a 40 degree field of view.
pub fn frame_bounds(bounds: &Aabb, width: u32, height: u32) -> Camera {
    let (center, radius) = if bounds.is_empty() {
        (Vec3::ZERO, 1.0)
    } else {
        (bounds.center(), (0.5 * bounds.extent().length()).max(1e-6))
    };
    let mut cam = Camera::new(Vec3::Z, Vec3::ZERO, Vec3::Y, width, height);
    let half_y = 0.5 * cam.fov_y.to_radians();
    let half_x = (half_y.tan() * cam.aspect()).atan();
    // The bounding sphere fits inside the narrower half-angle, with a 5% margin.
    let dist = 1.05 * radius / half_y.min(half_x).sin();
    let dir = Vec3::new(0.45, 0.35, 1.0).normalize();
    cam.eye = center + dir * dist;
    cam.target = center;
    cam.near = dist * 1e-3;
    if bounds.is_empty() {
        return cam;
    }
    // The sphere is loose around long or flat models: move in until the box's corners fill
    // about 90% of the image along its tighter direction (a few fixed-point steps; the eye
    // stays outside the bounding sphere).
    let mut d = dist;
    for _ in 0..4 {
        let mut extent = 0.0f32;
        for i in 0..8 {
            let p = Vec3::new(
                if i & 1 == 0 { bounds.min.x } else { bounds.max.x },
                if i & 2 == 0 { bounds.min.y } else { bounds.max.y },
                if i & 4 == 0 { bounds.min.z } else { bounds.max.z },
            );
            match cam.project(p) {
                Some(s) => {
                    let nx = (2.0 * s.x / width as f32 - 1.0).abs();
                    let ny = (2.0 * s.y / height as f32 - 1.0).abs();
                    extent = extent.max(nx).max(ny);
                }
                None => extent = f32::INFINITY,
            }
        }
        if !extent.is_finite() || extent <= 0.0 {
            break;
        }
        d = (d * extent / 0.9).max(radius * 1.2);
        cam.eye = center + dir * d;
        cam.near = d * 1e-3;
    }
    cam
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_paint_script_camera() {
        let c: Camera = serde_json::from_str(
            r#"{"eye":[0,0,3],"target":[0,0,0],"up":[0,1,0],"fov_y":40,"width":1024,"height":768}"#,
        )
        .unwrap();
        assert_eq!((c.width, c.fov_y), (1024, 40.0));
        c.validate().unwrap();
        assert!(serde_json::from_str::<Camera>(r#"{"eye":[0,0,3],"fov":3}"#).is_err());
    }

    #[test]
    fn framing_keeps_the_box_inside_the_image() {
        let b = Aabb::new(Vec3::new(-1.0, 0.0, -2.0), Vec3::new(3.0, 1.0, 2.0));
        for (w, h) in [(320, 100), (100, 320)] {
            let c = frame_bounds(&b, w, h);
            c.validate().unwrap();
            for i in 0..8 {
                let p = Vec3::new(
                    if i & 1 == 0 { b.min.x } else { b.max.x },
                    if i & 2 == 0 { b.min.y } else { b.max.y },
                    if i & 4 == 0 { b.min.z } else { b.max.z },
                );
                let s = c.project(p).unwrap();
                assert!(s.x >= 0.0 && s.x <= w as f32 && s.y >= 0.0 && s.y <= h as f32, "{s:?}");
            }
        }
    }

    #[test]
    fn basis_is_orthonormal_and_looks_down_minus_back() {
        let c = frame_bounds(&Aabb::new(Vec3::ZERO, Vec3::ONE), 10, 10);
        let (r, u, b) = basis(&c);
        assert!(r.dot(u).abs() < 1e-5 && r.dot(b).abs() < 1e-5 && u.dot(b).abs() < 1e-5);
        assert!((c.target - c.eye).normalize().dot(-b) > 0.9999);
    }
}
