//! Rendered images: linear float pixels with coverage, PNG (8-bit sRGB) and OpenEXR (float,
//! linear) output, and the comparison metrics the tests use.

use std::path::Path;

use glam::Vec3;
use octex::{Error, Result};

use crate::shade::linear_to_srgb;

/// A rendered image: linear RGB premultiplied by coverage (the background not yet added),
/// and the fraction of each pixel's samples that hit the model.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Linear RGB, premultiplied by coverage, row-major from the top-left.
    pub color: Vec<Vec3>,
    /// Coverage in [0, 1] per pixel.
    pub coverage: Vec<f32>,
    /// The background composited under the image on output (linear).
    pub background: Vec3,
}

impl Frame {
    /// A blank (uncovered) frame.
    pub fn new(width: u32, height: u32) -> Frame {
        let n = width as usize * height as usize;
        Frame { width, height, color: vec![Vec3::ZERO; n], coverage: vec![0.0; n], background: Vec3::ZERO }
    }

    /// The pixel's colour over the background, linear.
    #[inline]
    pub fn composited(&self, x: u32, y: u32) -> Vec3 {
        let i = (y * self.width + x) as usize;
        self.color[i] + self.background * (1.0 - self.coverage[i])
    }

    /// The coverage of pixel `(x, y)`.
    #[inline]
    pub fn coverage_at(&self, x: u32, y: u32) -> f32 {
        self.coverage[(y * self.width + x) as usize]
    }

    /// The composited image as 8-bit sRGB, RGB row-major.
    pub fn to_srgb8(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.color.len() * 3);
        for y in 0..self.height {
            for x in 0..self.width {
                let c = self.composited(x, y);
                for v in c.to_array() {
                    out.push((linear_to_srgb(v) * 255.0 + 0.5) as u8);
                }
            }
        }
        out
    }

    /// The image as 8-bit RGBA, row-major: RGB exactly as [`Frame::to_srgb8`] (and so the
    /// PNG `octex render` writes: sRGB over the background), A the coverage.
    pub fn to_srgba8(&self) -> Vec<u8> {
        let rgb = self.to_srgb8();
        let mut out = Vec::with_capacity(self.coverage.len() * 4);
        for (c, &a) in rgb.chunks_exact(3).zip(&self.coverage) {
            out.extend_from_slice(c);
            out.push((a.clamp(0.0, 1.0) * 255.0 + 0.5) as u8);
        }
        out
    }

    /// Writes the image by extension: `.png` (8-bit sRGB over the background) or `.exr`
    /// (linear float RGBA, premultiplied, alpha = coverage).
    ///
    /// # Errors
    /// [`Error::Unsupported`] for another extension, [`Error::Io`] / [`Error::Image`] when
    /// writing fails.
    pub fn save(&self, path: &Path) -> Result<()> {
        let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("png") => self.save_png(path),
            Some("exr") => self.save_exr(path),
            _ => Err(Error::Unsupported(format!("{}: output must be .png or .exr", path.display()))),
        }
    }

    /// Writes an 8-bit sRGB PNG.
    ///
    /// # Errors
    /// [`Error::Image`] when encoding or writing fails.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        image::save_buffer(path, &self.to_srgb8(), self.width, self.height, image::ExtendedColorType::Rgb8)
            .map_err(|e| Error::Image { path: path.to_path_buf(), reason: e.to_string() })
    }

    /// Writes a linear float OpenEXR (RGBA, premultiplied alpha = coverage).
    ///
    /// # Errors
    /// [`Error::Image`] when encoding or writing fails.
    pub fn save_exr(&self, path: &Path) -> Result<()> {
        let w = self.width as usize;
        exr::prelude::write_rgba_file(path, w, self.height as usize, |x, y| {
            let i = y * w + x;
            let c = self.color[i];
            (c.x, c.y, c.z, self.coverage[i])
        })
        .map_err(|e| Error::Image { path: path.to_path_buf(), reason: e.to_string() })
    }
}

/// Peak signal-to-noise ratio in dB between two sRGB 8-bit-equivalent images (values in
/// 0..1), over the pixels where `mask` is true; infinite for identical images.
pub fn psnr(a: &[Vec3], b: &[Vec3], mask: &[bool]) -> f64 {
    let mut se = 0.0f64;
    let mut n = 0usize;
    for ((x, y), &m) in a.iter().zip(b).zip(mask) {
        if !m {
            continue;
        }
        let d = *x - *y;
        se += (d.x as f64).powi(2) + (d.y as f64).powi(2) + (d.z as f64).powi(2);
        n += 3;
    }
    if n == 0 || se == 0.0 {
        return f64::INFINITY;
    }
    10.0 * (1.0 / (se / n as f64)).log10()
}

/// The frame's composited pixels as display (sRGB-encoded) values in 0..1, for metrics.
pub fn display_values(f: &Frame) -> Vec<Vec3> {
    let mut out = Vec::with_capacity(f.color.len());
    for y in 0..f.height {
        for x in 0..f.width {
            let c = f.composited(x, y);
            out.push(Vec3::new(linear_to_srgb(c.x), linear_to_srgb(c.y), linear_to_srgb(c.z)));
        }
    }
    out
}

/// A coverage mask (coverage >= `threshold`), eroded by `radius` pixels (a pixel stays when
/// its whole (2r+1)^2 neighbourhood is in the mask): "away from silhouettes".
pub fn eroded_mask(f: &Frame, threshold: f32, radius: u32) -> Vec<bool> {
    let (w, h) = (f.width as i64, f.height as i64);
    let r = radius as i64;
    let inside = |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && f.coverage[(y * w + x) as usize] >= threshold;
    let mut out = vec![false; f.coverage.len()];
    for y in 0..h {
        for x in 0..w {
            out[(y * w + x) as usize] = (-r..=r).all(|dy| (-r..=r).all(|dx| inside(x + dx, y + dy)));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn psnr_of_known_error() {
        let a = vec![Vec3::splat(0.5); 4];
        let b = vec![Vec3::splat(0.6); 4];
        let p = psnr(&a, &b, &[true; 4]);
        assert!((p - 20.0).abs() < 1e-3, "{p}");
        assert!(psnr(&a, &a, &[true; 4]).is_infinite());
    }

    #[test]
    fn png_and_exr_write() {
        let dir = tempfile::tempdir().unwrap();
        let mut f = Frame::new(4, 3);
        f.color[5] = Vec3::new(0.2, 0.4, 0.8);
        f.coverage[5] = 1.0;
        f.save(&dir.path().join("a.png")).unwrap();
        f.save(&dir.path().join("a.exr")).unwrap();
        assert!(f.save(&dir.path().join("a.bmp")).is_err());
        let img = image::open(dir.path().join("a.png")).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (4, 3));
        assert!(img.get_pixel(1, 1)[2] > 200);
        let rgba = f.to_srgba8();
        assert_eq!(&rgba[5 * 4..5 * 4 + 3], &f.to_srgb8()[5 * 3..5 * 3 + 3]);
        assert_eq!((rgba[5 * 4 + 3], rgba[3]), (255, 0), "alpha is the coverage");
    }
}
