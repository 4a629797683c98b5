//! Encoding baked images: PNG (8 or 16 bits, tagged sRGB for colours and gamma 1.0 for
//! data) with the `png` crate, and OpenEXR (half or float) with the `exr` crate.

use crate::error::{Error, Result};

/// How the numbers of an image are to be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColorSpace {
    /// Display (sRGB-encoded) colour values: PNGs get an `sRGB` chunk.
    Srgb,
    /// Data (roughness, normals, heights): PNGs get `gAMA` 1.0.
    Linear,
}

/// An encoded image.
#[derive(Debug, Clone, PartialEq)]
pub struct Encoded {
    /// The file bytes.
    pub bytes: Vec<u8>,
    /// `png` or `exr`.
    pub extension: &'static str,
    /// MIME type (`image/png`, `image/x-exr`).
    pub mime: &'static str,
    /// Values outside 0..1 that had to be clamped (PNG only).
    pub clamped: u64,
}

/// Encodes `data` (`comps` floats per texel, 1 to 4, row-major from the top row) as a PNG
/// of `bits` (8 or 16) per component, values in 0..1 (clamped; the count is reported).
///
/// # Errors
/// [`Error::InvalidParameter`] for bad sizes; the encoder's errors as [`Error::Unsupported`].
pub fn encode_png(data: &[f32], comps: usize, width: u32, height: u32, bits: u8, space: ColorSpace) -> Result<Encoded> {
    let n = width as usize * height as usize;
    if !(1..=4).contains(&comps) || data.len() != n * comps || !(bits == 8 || bits == 16) {
        return Err(Error::InvalidParameter(format!(
            "png: {} values for {width}x{height}x{comps} at {bits} bits",
            data.len()
        )));
    }
    let mut clamped = 0u64;
    let mut q = |x: f32, max: f32| -> u32 {
        if !(0.0..=1.0).contains(&x) {
            clamped += 1;
        }
        let x = if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) };
        (x * max + 0.5) as u32
    };
    let raw: Vec<u8> = if bits == 8 {
        data.iter().map(|&x| q(x, 255.0) as u8).collect()
    } else {
        let mut v = Vec::with_capacity(data.len() * 2);
        for &x in data {
            v.extend_from_slice(&(q(x, 65535.0) as u16).to_be_bytes());
        }
        v
    };
    let mut out = Vec::with_capacity(raw.len() / 2 + 1024);
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(match comps {
            1 => png::ColorType::Grayscale,
            2 => png::ColorType::GrayscaleAlpha,
            3 => png::ColorType::Rgb,
            _ => png::ColorType::Rgba,
        });
        enc.set_depth(if bits == 8 { png::BitDepth::Eight } else { png::BitDepth::Sixteen });
        // Fast: a 4096^2 texture encodes in a fraction of a second; Balanced is ~3x slower
        // for files ~10% smaller.
        enc.set_compression(png::Compression::Fast);
        match space {
            ColorSpace::Srgb => enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual),
            ColorSpace::Linear => enc.set_source_gamma(png::ScaledFloat::new(1.0)),
        }
        let png_err = |e: png::EncodingError| Error::Unsupported(format!("png encoder: {e}"));
        let mut w = enc.write_header().map_err(png_err)?;
        w.write_image_data(&raw).map_err(png_err)?;
        w.finish().map_err(png_err)?;
    }
    Ok(Encoded { bytes: out, extension: "png", mime: "image/png", clamped })
}

/// Encodes `data` (`comps` floats per texel, 1, 3 or 4) as an OpenEXR file of one layer with
/// channels `Y` or `R G B [A]`, as half floats when `half`, else float32; lossless ZIP
/// compression.
///
/// # Errors
/// [`Error::InvalidParameter`] for bad sizes; the encoder's errors as [`Error::Unsupported`].
pub fn encode_exr(data: &[f32], comps: usize, width: u32, height: u32, half: bool) -> Result<Encoded> {
    use exr::prelude::{
        f16, AnyChannel, AnyChannels, Encoding, FlatSamples, Image, Layer, LayerAttributes, SmallVec, WritableImage,
    };
    let n = width as usize * height as usize;
    if !matches!(comps, 1 | 3 | 4) || data.len() != n * comps {
        return Err(Error::InvalidParameter(format!("exr: {} values for {width}x{height}x{comps}", data.len())));
    }
    let names: &[&str] = match comps {
        1 => &["Y"],
        3 => &["R", "G", "B"],
        _ => &["R", "G", "B", "A"],
    };
    let channels: SmallVec<[AnyChannel<FlatSamples>; 4]> = names
        .iter()
        .enumerate()
        .map(|(c, name)| {
            let plane: Vec<f32> = (0..n).map(|i| data[i * comps + c]).collect();
            let samples = if half {
                FlatSamples::F16(plane.into_iter().map(f16::from_f32).collect())
            } else {
                FlatSamples::F32(plane)
            };
            AnyChannel::new(*name, samples)
        })
        .collect();
    let layer = Layer::new(
        (width as usize, height as usize),
        LayerAttributes::default(),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(channels),
    );
    let image = Image::from_layer(layer);
    let mut cursor = std::io::Cursor::new(Vec::new());
    image.write().to_buffered(&mut cursor).map_err(|e| Error::Unsupported(format!("exr encoder: {e}")))?;
    Ok(Encoded { bytes: cursor.into_inner(), extension: "exr", mime: "image/x-exr", clamped: 0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trips_through_the_image_crate() {
        let data: Vec<f32> = (0..4 * 3 * 3).map(|i| (i % 11) as f32 / 10.0).collect();
        let e = encode_png(&data, 3, 4, 3, 8, ColorSpace::Srgb).unwrap();
        let img = image::load_from_memory(&e.bytes).unwrap().to_rgb8();
        assert_eq!((img.width(), img.height()), (4, 3));
        for (a, b) in img.as_raw().iter().zip(&data) {
            assert_eq!(*a, (b * 255.0 + 0.5) as u8);
        }
        let e16 = encode_png(&[0.0, 0.5, 1.0, 2.0], 1, 2, 2, 16, ColorSpace::Linear).unwrap();
        assert_eq!(e16.clamped, 1);
        let img = image::load_from_memory(&e16.bytes).unwrap().to_luma16();
        assert_eq!(img.as_raw(), &[0, 32768, 65535, 65535]);
    }

    #[test]
    fn exr_round_trips() {
        use exr::prelude::*;
        let data: Vec<f32> = (0..6).map(|i| i as f32 * 1.5 - 2.0).collect();
        let e = encode_exr(&data, 1, 3, 2, false).unwrap();
        let img = read_first_flat_layer_from_file_or_buffer(&e.bytes);
        assert_eq!(img, data);
        fn read_first_flat_layer_from_file_or_buffer(bytes: &[u8]) -> Vec<f32> {
            let image = read()
                .no_deep_data()
                .largest_resolution_level()
                .all_channels()
                .first_valid_layer()
                .all_attributes()
                .from_buffered(std::io::Cursor::new(bytes))
                .unwrap();
            image.layer_data.channel_data.list[0].sample_data.values_as_f32().collect()
        }
    }
}
