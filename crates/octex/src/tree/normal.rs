//! 8-bit normals (paper section 5: "even 8 bits per normal can indicate 256 directions").
//!
//! Codes 0..=254 index an octahedral 16x16 grid (the last cell is dropped); 255 means
//! "untagged": a sample that stands for every direction.

use glam::{Vec2, Vec3};

/// The code of a sample that has no normal.
pub const UNTAGGED: u8 = 255;

/// Quantizes a direction to 8 bits (octahedral mapping, 4 bits per axis).
pub fn encode(n: Vec3) -> u8 {
    let n = n.try_normalize().unwrap_or(Vec3::Z);
    let l1 = n.x.abs() + n.y.abs() + n.z.abs();
    let mut p = Vec2::new(n.x, n.y) / l1;
    if n.z < 0.0 {
        p = Vec2::new((1.0 - p.y.abs()) * p.x.signum(), (1.0 - p.x.abs()) * p.y.signum());
    }
    let q = |x: f32| (((x * 0.5 + 0.5) * 16.0) as i32).clamp(0, 15) as u8;
    let code = q(p.x) | (q(p.y) << 4);
    code.min(254)
}

/// [`encode`] of a nonzero, finite direction of any length, without normalizing it first (the
/// octahedral mapping divides by the L1 norm anyway): codes may differ from [`encode`]'s
/// where rounding puts a direction on a cell border.
pub(crate) fn encode_direction(n: Vec3) -> u8 {
    let l1 = n.x.abs() + n.y.abs() + n.z.abs();
    let mut p = Vec2::new(n.x, n.y) / l1;
    if n.z < 0.0 {
        p = Vec2::new((1.0 - p.y.abs()) * p.x.signum(), (1.0 - p.x.abs()) * p.y.signum());
    }
    let q = |x: f32| (((x * 0.5 + 0.5) * 16.0) as i32).clamp(0, 15) as u8;
    (q(p.x) | (q(p.y) << 4)).min(254)
}

/// The unit direction of a code (the centre of its cell); `None` for [`UNTAGGED`].
pub fn decode(code: u8) -> Option<Vec3> {
    if code == UNTAGGED {
        return None;
    }
    // From a table of the 255 directions (filled once by `decode_direction`): the filter
    // pass and lookups decode codes by the million.
    static DIRECTIONS: std::sync::LazyLock<[Vec3; 255]> =
        std::sync::LazyLock::new(|| std::array::from_fn(|c| decode_direction(c as u8)));
    Some(DIRECTIONS[code as usize])
}

/// The centre of code `code`'s cell (0..=254) as a unit direction.
fn decode_direction(code: u8) -> Vec3 {
    let f = |c: u8| (c as f32 + 0.5) / 16.0 * 2.0 - 1.0;
    let p = Vec2::new(f(code & 15), f(code >> 4));
    let z = 1.0 - p.x.abs() - p.y.abs();
    let (x, y) =
        if z < 0.0 { ((1.0 - p.y.abs()) * p.x.signum(), (1.0 - p.x.abs()) * p.y.signum()) } else { (p.x, p.y) };
    Vec3::new(x, y, z).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_stay_close_to_their_direction() {
        let mut worst = 1.0f32;
        for i in 0..2000 {
            // A spiral over the sphere.
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / 2000.0;
            let r = (1.0 - z * z).sqrt();
            let a = i as f32 * 2.399_963;
            let n = Vec3::new(r * a.cos(), r * a.sin(), z);
            let c = encode(n);
            assert_ne!(c, UNTAGGED);
            worst = worst.min(decode(c).unwrap().dot(n));
        }
        // Within about 20 degrees everywhere: ample for a 90-degree merge threshold.
        assert!(worst > 20f32.to_radians().cos(), "worst cos {worst}");
        assert_eq!(decode(UNTAGGED), None);
        // Unnormalized, the same cells but where rounding lands on a border.
        let same = (0..2000)
            .filter(|&i| {
                let n = Vec3::new((i as f32 * 0.37).sin(), (i as f32 * 0.11).cos(), (i as f32 * 0.73).sin() - 0.2);
                encode_direction(n * 3.7) == encode(n)
            })
            .count();
        assert!(same >= 1990, "{same} of 2000");
    }
}
