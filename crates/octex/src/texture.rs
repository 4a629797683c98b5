//! Classic 2D textures (the UV baseline): RGBA8 texels with a MIP chain, bilinear and
//! trilinear lookups.
//!
//! Conventions: `u` grows to the right, `v = 0` is the **bottom** row of the image (OBJ
//! convention) and `v = 1` the top; lookups wrap (repeat) in both directions. Texel centres lie
//! at `(x + 0.5) / width`. Values are the raw bytes divided by 255 (no sRGB decoding).
//!
//! ```
//! use octex::Texture2D;
//! // 2x1: red on the left, blue on the right.
//! let t = Texture2D::from_rgba8(2, 1, vec![255, 0, 0, 255, 0, 0, 255, 255]).unwrap();
//! assert_eq!(t.levels(), 2);
//! let c = t.bilinear(glam::Vec2::new(0.25, 0.5));
//! assert!((c.x - 1.0).abs() < 1e-6 && c.z.abs() < 1e-6);
//! ```

use std::path::Path;

use glam::{Vec2, Vec4};

use crate::error::{Error, Result};

/// The largest width or height accepted (a 64k x 64k image would already need 16 GiB).
pub const MAX_TEXTURE_DIM: u32 = 32_768;
/// The largest number of level-0 texels accepted (1 GiB of RGBA8 before the MIP chain).
pub const MAX_TEXTURE_TEXELS: u64 = 1 << 28;

/// The largest image file [`Texture2D::load`] reads.
pub const MAX_TEXTURE_FILE_BYTES: u64 = 1 << 30;

/// One MIP level: its size and where its texels start in the shared texel array.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Level {
    width: u32,
    height: u32,
    /// Index of the level's first texel in `Texture2D::texels`.
    offset: usize,
    /// `width` and `height` as floats, to save conversions in lookups.
    fw: f32,
    fh: f32,
}

/// A 2D RGBA8 texture with its full MIP chain (box-filtered down to 1x1; any size, powers of
/// two or not).
#[derive(Debug, Clone, PartialEq)]
pub struct Texture2D {
    /// Width of level 0, in texels.
    pub width: u32,
    /// Height of level 0, in texels.
    pub height: u32,
    levels: Vec<Level>,
    /// All levels, level 0 first, each row-major from the top row of the image.
    texels: Vec<[u8; 4]>,
}

impl Texture2D {
    /// Builds a texture from `width * height` RGBA8 texels, row-major, top row first (the
    /// layout of image files), and computes its MIP chain.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when a size is zero, `rgba.len() != 4 * width * height`, or
    /// the size is beyond [`MAX_TEXTURE_DIM`] / [`MAX_TEXTURE_TEXELS`].
    pub fn from_rgba8(width: u32, height: u32, rgba: Vec<u8>) -> Result<Self> {
        check_size(width, height)?;
        let n = width as usize * height as usize;
        if rgba.len() != 4 * n {
            return Err(Error::InvalidParameter(format!(
                "texture of {width}x{height} needs {} bytes of RGBA8, got {}",
                4 * n,
                rgba.len()
            )));
        }
        // Level sizes first, so the texel array is allocated once.
        let mut levels = Vec::new();
        let (mut w, mut h, mut offset) = (width, height, 0usize);
        loop {
            levels.push(Level { width: w, height: h, offset, fw: w as f32, fh: h as f32 });
            offset += w as usize * h as usize;
            if w == 1 && h == 1 {
                break;
            }
            w = (w / 2).max(1);
            h = (h / 2).max(1);
        }
        let mut texels = Vec::with_capacity(offset);
        texels.extend(rgba.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]));
        for l in 1..levels.len() {
            let (src, dst) = (levels[l - 1], levels[l]);
            let down = downsample(&texels[src.offset..src.offset + n_of(&src)], &src, &dst);
            texels.extend_from_slice(&down);
        }
        Ok(Texture2D { width, height, levels, texels })
    }

    /// A texture of one constant colour (1x1).
    pub fn solid(rgba: [u8; 4]) -> Self {
        Texture2D {
            width: 1,
            height: 1,
            levels: vec![Level { width: 1, height: 1, offset: 0, fw: 1.0, fh: 1.0 }],
            texels: vec![rgba],
        }
    }

    /// Loads a PNG or JPEG file (any colour type; converted to RGBA8).
    ///
    /// # Errors
    /// [`Error::Io`] when the file cannot be opened, is not a regular file or is over
    /// [`MAX_TEXTURE_FILE_BYTES`]; [`Error::Image`] naming the file when it cannot be decoded
    /// or its header gives a size over the limits (checked before decoding).
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = crate::io::read_file_bounded(path, MAX_TEXTURE_FILE_BYTES)?;
        Self::decode(&bytes, path)
    }

    /// Decodes an in-memory PNG or JPEG; `name` is used in error messages (e.g. the file or
    /// the glTF image it came from).
    ///
    /// # Errors
    /// [`Error::Image`] naming `name` when the data cannot be decoded or is too large.
    pub fn decode(bytes: &[u8], name: &Path) -> Result<Self> {
        let img_err = |reason: String| Error::Image { path: name.to_path_buf(), reason };
        let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| img_err(e.to_string()))?;
        if reader.format().is_none() {
            return Err(img_err("not a PNG or JPEG image".into()));
        }
        let mut limits = image::Limits::default();
        limits.max_image_width = Some(MAX_TEXTURE_DIM);
        limits.max_image_height = Some(MAX_TEXTURE_DIM);
        limits.max_alloc = Some(MAX_TEXTURE_TEXELS * 8);
        reader.limits(limits);
        // The size comes from the header: check it before a single texel is decoded (the
        // limits above bound one allocation, but 20000x20000 fits under them and would cost
        // gigabytes before `from_rgba8` refused it).
        let decoder = reader.into_decoder().map_err(|e| img_err(e.to_string()))?;
        let (w, h) = image::ImageDecoder::dimensions(&decoder);
        if w as u64 * h as u64 > MAX_TEXTURE_TEXELS {
            return Err(img_err(format!(
                "{w}x{h} is {} texels, over the limit of {MAX_TEXTURE_TEXELS}",
                w as u64 * h as u64
            )));
        }
        let img = image::DynamicImage::from_decoder(decoder).map_err(|e| img_err(e.to_string()))?;
        let rgba = img.into_rgba8();
        let (w, h) = rgba.dimensions();
        Self::from_rgba8(w, h, rgba.into_raw()).map_err(|e| img_err(e.to_string()))
    }

    /// Number of MIP levels (1 for a 1x1 texture; `1 + floor(log2(max(w, h)))` in general).
    #[inline]
    pub fn levels(&self) -> usize {
        self.levels.len()
    }

    /// Width and height of MIP level `level`.
    ///
    /// # Panics
    /// When `level >= self.levels()`.
    #[inline]
    pub fn level_size(&self, level: usize) -> (u32, u32) {
        let l = &self.levels[level];
        (l.width, l.height)
    }

    /// The texels of one level, row-major, top row first.
    ///
    /// # Panics
    /// When `level >= self.levels()`.
    pub fn level_texels(&self, level: usize) -> &[[u8; 4]] {
        let l = &self.levels[level];
        &self.texels[l.offset..l.offset + n_of(l)]
    }

    /// The texel at column `x`, row `y` (row 0 = top of the image) of `level`.
    ///
    /// # Panics
    /// When `level`, `x` or `y` is out of range.
    #[inline]
    pub fn texel(&self, level: usize, x: u32, y: u32) -> [u8; 4] {
        let l = &self.levels[level];
        assert!(x < l.width && y < l.height, "texel ({x}, {y}) outside level {level}");
        self.texels[l.offset + y as usize * l.width as usize + x as usize]
    }

    /// Bilinear lookup in level 0 at `uv` (repeat wrap, `v = 0` at the bottom), in 0..1.
    #[inline]
    pub fn bilinear(&self, uv: Vec2) -> Vec4 {
        self.bilinear_in(&self.levels[0], uv)
    }

    /// Bilinear lookup in MIP level `level` (clamped to the chain).
    #[inline]
    pub fn bilinear_level(&self, uv: Vec2, level: usize) -> Vec4 {
        let l = level.min(self.levels.len() - 1);
        self.bilinear_in(&self.levels[l], uv)
    }

    /// Trilinear (mipmapped) lookup: `lod` is log2 of the filter footprint in level-0 texels
    /// (0 = level 0, 1 = level 1, ...); it is clamped to the chain and the two nearest levels
    /// are blended.
    #[inline]
    pub fn trilinear(&self, uv: Vec2, lod: f32) -> Vec4 {
        let last = self.levels.len() - 1;
        // NaN compares false: falls into the first branch, level 0.
        let lod = if lod > 0.0 { lod.min(last as f32) } else { 0.0 };
        let l0 = lod as usize; // floor, lod >= 0
        let f = lod - l0 as f32;
        let a = self.bilinear_in(&self.levels[l0], uv);
        if f <= 0.0 || l0 >= last {
            return a;
        }
        let b = self.bilinear_in(&self.levels[l0 + 1], uv);
        a + (b - a) * f
    }

    /// Frees the MIP levels below level 0, for a reader of level 0 alone (`octex bake`):
    /// the chain is a third of the texels more (22 MiB beside a 4096^2 texture's 64 MiB).
    /// Afterwards [`Texture2D::levels`] is 1 and every lookup of a coarser level reads level
    /// 0 (lookups clamp to the chain).
    pub fn drop_mips(&mut self) {
        self.levels.truncate(1);
        self.texels.truncate(n_of(&self.levels[0]));
        self.texels.shrink_to_fit();
    }

    /// Bytes of texel memory, all levels (plus the small level table).
    pub fn memory_bytes(&self) -> usize {
        self.texels.len() * 4 + self.levels.len() * std::mem::size_of::<Level>()
    }

    #[inline(always)]
    fn bilinear_in(&self, l: &Level, uv: Vec2) -> Vec4 {
        // Texel centres at (i + 0.5); image row 0 is the top, v = 0 the bottom.
        let x = uv.x * l.fw - 0.5;
        let y = (1.0 - uv.y) * l.fh - 0.5;
        let xi = floor_i32(x);
        let yi = floor_i32(y);
        let fx = x - xi as f32;
        let fy = y - yi as f32;
        let (w, h) = (l.width, l.height);
        let x0 = wrap(xi, w);
        let y0 = wrap(yi, h);
        let x1 = if x0 + 1 == w { 0 } else { x0 + 1 };
        let y1 = if y0 + 1 == h { 0 } else { y0 + 1 };
        let r0 = l.offset + (y0 * w) as usize;
        let r1 = l.offset + (y1 * w) as usize;
        let t = &self.texels;
        let c00 = to_vec4(t[r0 + x0 as usize]);
        let c10 = to_vec4(t[r0 + x1 as usize]);
        let c01 = to_vec4(t[r1 + x0 as usize]);
        let c11 = to_vec4(t[r1 + x1 as usize]);
        let top = c00 + (c10 - c00) * fx;
        let bot = c01 + (c11 - c01) * fx;
        (top + (bot - top) * fy) * (1.0 / 255.0)
    }
}

#[inline(always)]
fn to_vec4(c: [u8; 4]) -> Vec4 {
    Vec4::new(c[0] as f32, c[1] as f32, c[2] as f32, c[3] as f32)
}

/// `floor(x)` as an integer without a libm call (`f32::floor` is one on baseline x86-64);
/// saturates for huge values and maps NaN to 0, like `as`.
#[inline(always)]
fn floor_i32(x: f32) -> i32 {
    let i = x as i32;
    i.saturating_sub(((i as f32) > x) as i32)
}

/// `i` modulo `n` (repeat wrap), cheap when `i` is already in range.
#[inline(always)]
fn wrap(i: i32, n: u32) -> u32 {
    if (i as u32) < n {
        i as u32
    } else {
        i.rem_euclid(n as i32) as u32
    }
}

fn n_of(l: &Level) -> usize {
    l.width as usize * l.height as usize
}

fn check_size(width: u32, height: u32) -> Result<()> {
    if width == 0 || height == 0 {
        return Err(Error::InvalidParameter(format!("texture size {width}x{height} is empty")));
    }
    if width > MAX_TEXTURE_DIM || height > MAX_TEXTURE_DIM || width as u64 * height as u64 > MAX_TEXTURE_TEXELS {
        return Err(Error::InvalidParameter(format!(
            "texture size {width}x{height} is beyond the limit ({MAX_TEXTURE_DIM} per side, \
             {MAX_TEXTURE_TEXELS} texels)"
        )));
    }
    Ok(())
}

/// Box-filter weights for shrinking `n` texels to `m` (m <= n): for each target texel the
/// source texels it covers and the length of overlap, normalized to sum 1.
fn box_weights(n: u32, m: u32) -> Vec<Vec<(u32, f32)>> {
    let s = n as f64 / m as f64;
    (0..m)
        .map(|j| {
            let (a, b) = (j as f64 * s, (j + 1) as f64 * s);
            let mut v = Vec::with_capacity(3);
            let mut i = a.floor() as u32;
            while (i as f64) < b && i < n {
                let w = (b.min(i as f64 + 1.0) - a.max(i as f64)) / s;
                if w > 1e-9 {
                    v.push((i, w as f32));
                }
                i += 1;
            }
            v
        })
        .collect()
}

/// One MIP step with an exact box filter (2x2 for even sizes, fractional coverage for odd).
///
/// Each output row filters its few source rows horizontally into f32 rows, then vertically:
/// a whole level's horizontal pass held at once cost 16 bytes per texel of half the source
/// (134 MB for a 4096^2 texture, twice its texels). A source row shared by two output rows
/// (odd sizes) is filtered twice, with the same operations, so the result is the same.
fn downsample(src: &[[u8; 4]], s: &Level, d: &Level) -> Vec<[u8; 4]> {
    let wx = box_weights(s.width, d.width);
    let wy = box_weights(s.height, d.height);
    let dw = d.width as usize;
    let mut rows: Vec<[f32; 4]> = Vec::new();
    let mut out = vec![[0u8; 4]; n_of(d)];
    for (y, ws) in wy.iter().enumerate() {
        // Horizontal pass of this output row's source rows.
        rows.clear();
        rows.resize(ws.len() * dw, [0f32; 4]);
        for (r, &(i, _)) in ws.iter().enumerate() {
            let row = &src[i as usize * s.width as usize..(i as usize + 1) * s.width as usize];
            for (x, wsx) in wx.iter().enumerate() {
                let mut acc = [0f32; 4];
                for &(i, w) in wsx {
                    let c = row[i as usize];
                    for k in 0..4 {
                        acc[k] += c[k] as f32 * w;
                    }
                }
                rows[r * dw + x] = acc;
            }
        }
        for x in 0..dw {
            let mut acc = [0f32; 4];
            for (r, &(_, w)) in ws.iter().enumerate() {
                let c = rows[r * dw + x];
                for k in 0..4 {
                    acc[k] += c[k] * w;
                }
            }
            out[y * dw + x] = acc.map(|a| (a + 0.5).clamp(0.0, 255.0) as u8);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The former whole-level pass of [`downsample`] (every source row filtered
    /// horizontally first, then the columns), kept as the oracle of the row-by-row one.
    fn downsample_whole_level(src: &[[u8; 4]], s: &Level, d: &Level) -> Vec<[u8; 4]> {
        let wx = box_weights(s.width, d.width);
        let wy = box_weights(s.height, d.height);
        let mut tmp = vec![[0f32; 4]; d.width as usize * s.height as usize];
        for y in 0..s.height as usize {
            let row = &src[y * s.width as usize..(y + 1) * s.width as usize];
            for (x, ws) in wx.iter().enumerate() {
                let mut acc = [0f32; 4];
                for &(i, w) in ws {
                    for k in 0..4 {
                        acc[k] += row[i as usize][k] as f32 * w;
                    }
                }
                tmp[y * d.width as usize + x] = acc;
            }
        }
        let mut out = vec![[0u8; 4]; n_of(d)];
        for (y, ws) in wy.iter().enumerate() {
            for x in 0..d.width as usize {
                let mut acc = [0f32; 4];
                for &(i, w) in ws {
                    for k in 0..4 {
                        acc[k] += tmp[i as usize * d.width as usize + x][k] * w;
                    }
                }
                out[y * d.width as usize + x] = acc.map(|a| (a + 0.5).clamp(0.0, 255.0) as u8);
            }
        }
        out
    }

    #[test]
    fn downsample_by_rows_equals_the_whole_level_pass() {
        // Odd and even sizes (fractional coverage shares source rows), random texels.
        let mut seed = 0x2002_u64;
        for (w, h) in [(5, 3), (8, 8), (7, 9), (33, 17), (64, 31), (3, 40)] {
            let texels: Vec<[u8; 4]> = (0..w * h)
                .map(|_| {
                    seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    (seed >> 32).to_le_bytes()[..4].try_into().unwrap()
                })
                .collect();
            let s = Level { width: w, height: h, offset: 0, fw: w as f32, fh: h as f32 };
            let (dw, dh) = ((w / 2).max(1), (h / 2).max(1));
            let d = Level { width: dw, height: dh, offset: 0, fw: dw as f32, fh: dh as f32 };
            assert_eq!(downsample(&texels, &s, &d), downsample_whole_level(&texels, &s, &d), "{w}x{h}");
        }
    }

    #[test]
    fn drop_mips_keeps_level_zero() {
        let rgba: Vec<u8> = (0..6 * 4 * 4).map(|i| (i * 7 % 251) as u8).collect();
        let full = Texture2D::from_rgba8(6, 4, rgba).unwrap();
        let mut t = full.clone();
        t.drop_mips();
        assert_eq!(t.levels(), 1);
        assert_eq!(t.level_texels(0), full.level_texels(0));
        let uv = Vec2::new(0.3, 0.7);
        assert_eq!(t.bilinear(uv), full.bilinear(uv));
        assert_eq!(t.trilinear(uv, 2.0), full.bilinear(uv));
        assert_eq!(t.memory_bytes(), 24 * 4 + std::mem::size_of::<Level>());
    }

    #[test]
    fn chain_sizes_npot() {
        let t = Texture2D::from_rgba8(5, 3, vec![7; 60]).unwrap();
        let sizes: Vec<_> = (0..t.levels()).map(|l| t.level_size(l)).collect();
        assert_eq!(sizes, vec![(5, 3), (2, 1), (1, 1)]);
        // A constant image stays constant at every level.
        for l in 0..t.levels() {
            assert!(t.level_texels(l).iter().all(|&c| c == [7; 4]));
        }
        assert_eq!(t.memory_bytes(), (15 + 2 + 1) * 4 + 3 * std::mem::size_of::<Level>());
    }

    #[test]
    fn box_weights_sum_to_one() {
        for (n, m) in [(5, 2), (7, 3), (3, 1), (4, 2), (1, 1)] {
            for ws in box_weights(n, m) {
                let s: f32 = ws.iter().map(|w| w.1).sum();
                assert!((s - 1.0).abs() < 1e-5, "{n}->{m}: {ws:?}");
            }
        }
    }

    #[test]
    fn rejects_bad_sizes() {
        assert!(Texture2D::from_rgba8(0, 4, vec![]).is_err());
        assert!(Texture2D::from_rgba8(2, 2, vec![0; 15]).is_err());
        assert!(Texture2D::from_rgba8(MAX_TEXTURE_DIM + 1, 1, vec![]).is_err());
    }
}

#[cfg(test)]
mod limit_tests {
    use super::*;

    fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
        out.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let start = out.len();
        out.extend_from_slice(kind);
        out.extend_from_slice(data);
        let crc = crc32fast::hash(&out[start..]);
        out.extend_from_slice(&crc.to_be_bytes());
    }

    /// A PNG whose header claims `w` x `h` RGBA8 (the pixel data is a stub).
    fn png_header_only(w: u32, h: u32) -> Vec<u8> {
        let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
        let mut ihdr = Vec::new();
        ihdr.extend_from_slice(&w.to_be_bytes());
        ihdr.extend_from_slice(&h.to_be_bytes());
        ihdr.extend_from_slice(&[8, 6, 0, 0, 0]);
        chunk(&mut out, b"IHDR", &ihdr);
        chunk(&mut out, b"IDAT", &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01]);
        chunk(&mut out, b"IEND", &[]);
        out
    }

    #[test]
    fn a_20000_square_png_is_refused_from_its_header() {
        // Regression (issue 10, item 5): it was decoded (2.7 GB) before the size was checked.
        let e = Texture2D::decode(&png_header_only(20_000, 20_000), Path::new("big.png")).unwrap_err();
        let Error::Image { path, reason } = &e else { panic!("{e:?}") };
        assert_eq!(path, Path::new("big.png"));
        assert!(reason.contains("20000x20000 is 400000000 texels, over the limit"), "{reason}");
    }

    #[test]
    fn a_png_within_the_limits_decodes_to_its_texels() {
        let texels: Vec<u8> = (0..3 * 2 * 4).map(|i| (i * 11) as u8).collect();
        let mut bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut bytes, 3, 2);
            enc.set_color(png::ColorType::Rgba);
            enc.set_depth(png::BitDepth::Eight);
            enc.write_header().unwrap().write_image_data(&texels).unwrap();
        }
        let t = Texture2D::decode(&bytes, Path::new("small.png")).unwrap();
        assert_eq!(t.level_size(0), (3, 2));
        let flat: Vec<u8> = t.level_texels(0).iter().flatten().copied().collect();
        assert_eq!(flat, texels);
    }

    #[cfg(unix)]
    #[test]
    fn load_refuses_dev_zero() {
        let e = Texture2D::load(Path::new("/dev/zero")).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
    }
}
