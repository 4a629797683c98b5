//! Channel types and the encoding of values into their stored bytes.

use half::f16;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// A channel value: up to four components. Unused components are 0, except alpha, which is
/// 1 for channels without alpha.
pub type Value = [f32; 4];

/// How a channel stores each sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ChannelType {
    /// 8-bit RGB colour (3 bytes).
    Rgb8,
    /// 8-bit RGBA colour (4 bytes).
    Rgba8,
    /// 16-bit float RGB colour (6 bytes).
    Rgb16f,
    /// 16-bit float RGBA colour (8 bytes).
    Rgba16f,
    /// One 32-bit float (4 bytes), for bump, displacement, roughness.
    F32,
}

impl ChannelType {
    /// Every type, in the order of their file codes.
    pub const ALL: [ChannelType; 5] =
        [ChannelType::Rgb8, ChannelType::Rgba8, ChannelType::Rgb16f, ChannelType::Rgba16f, ChannelType::F32];

    /// Bytes per sample.
    pub const fn bytes(self) -> usize {
        match self {
            ChannelType::Rgb8 => 3,
            ChannelType::Rgba8 => 4,
            ChannelType::Rgb16f => 6,
            ChannelType::Rgba16f => 8,
            ChannelType::F32 => 4,
        }
    }

    /// Number of components.
    pub const fn components(self) -> usize {
        match self {
            ChannelType::Rgb8 | ChannelType::Rgb16f => 3,
            ChannelType::Rgba8 | ChannelType::Rgba16f => 4,
            ChannelType::F32 => 1,
        }
    }

    /// The name used in files, JSON and on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            ChannelType::Rgb8 => "rgb8",
            ChannelType::Rgba8 => "rgba8",
            ChannelType::Rgb16f => "rgb16f",
            ChannelType::Rgba16f => "rgba16f",
            ChannelType::F32 => "f32",
        }
    }

    /// The type for a name given by [`ChannelType::name`].
    pub fn from_name(name: &str) -> Result<ChannelType> {
        Self::ALL.into_iter().find(|t| t.name() == name).ok_or_else(|| {
            Error::InvalidParameter(format!(
                "unknown channel type {name:?} (expected rgb8, rgba8, rgb16f, rgba16f or f32)"
            ))
        })
    }

    /// The file code of this type.
    pub const fn code(self) -> u8 {
        match self {
            ChannelType::Rgb8 => 0,
            ChannelType::Rgba8 => 1,
            ChannelType::Rgb16f => 2,
            ChannelType::Rgba16f => 3,
            ChannelType::F32 => 4,
        }
    }

    /// The type for a file code.
    pub fn from_code(code: u8) -> Option<ChannelType> {
        Self::ALL.get(code as usize).copied()
    }

    /// Encodes `v` into `out` (`out.len() == self.bytes()`). 8-bit values are clamped to 0..1
    /// and rounded.
    #[inline]
    pub fn encode(self, v: Value, out: &mut [u8]) {
        #[inline]
        fn u8c(x: f32) -> u8 {
            (x.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
        }
        match self {
            ChannelType::Rgb8 => {
                out[0] = u8c(v[0]);
                out[1] = u8c(v[1]);
                out[2] = u8c(v[2]);
            }
            ChannelType::Rgba8 => {
                for i in 0..4 {
                    out[i] = u8c(v[i]);
                }
            }
            ChannelType::Rgb16f | ChannelType::Rgba16f => {
                for i in 0..self.components() {
                    // Saturate: a finite value past the half range must not become infinite.
                    let x = v[i].clamp(-f16::MAX.to_f32(), f16::MAX.to_f32());
                    out[2 * i..2 * i + 2].copy_from_slice(&f16::from_f32(x).to_le_bytes());
                }
            }
            ChannelType::F32 => out[..4].copy_from_slice(&v[0].to_le_bytes()),
        }
    }

    /// True when every component of the stored sample `b` is a finite number (8-bit types
    /// always are; half and single floats may hold infinities and NaNs).
    pub fn stored_is_finite(self, b: &[u8]) -> bool {
        match self {
            ChannelType::Rgb8 | ChannelType::Rgba8 => true,
            ChannelType::Rgb16f | ChannelType::Rgba16f => {
                b.chunks_exact(2).all(|h| u16::from_le_bytes([h[0], h[1]]) & 0x7C00 != 0x7C00)
            }
            ChannelType::F32 => b.chunks_exact(4).all(|f| f32::from_le_bytes([f[0], f[1], f[2], f[3]]).is_finite()),
        }
    }

    /// Decodes a stored sample.
    #[inline(always)]
    pub fn decode(self, b: &[u8]) -> Value {
        const K: f32 = 1.0 / 255.0;
        match self {
            ChannelType::Rgb8 => [b[0] as f32 * K, b[1] as f32 * K, b[2] as f32 * K, 1.0],
            ChannelType::Rgba8 => [b[0] as f32 * K, b[1] as f32 * K, b[2] as f32 * K, b[3] as f32 * K],
            ChannelType::Rgb16f => {
                let h = |i: usize| f16::from_le_bytes([b[2 * i], b[2 * i + 1]]).to_f32();
                [h(0), h(1), h(2), 1.0]
            }
            ChannelType::Rgba16f => {
                let h = |i: usize| f16::from_le_bytes([b[2 * i], b[2 * i + 1]]).to_f32();
                [h(0), h(1), h(2), h(3)]
            }
            ChannelType::F32 => [f32::from_le_bytes([b[0], b[1], b[2], b[3]]), 0.0, 0.0, 0.0],
        }
    }

    /// `v` after a round trip through the stored form.
    pub fn quantize(self, v: Value) -> Value {
        let mut b = [0u8; 8];
        self.encode(v, &mut b[..self.bytes()]);
        self.decode(&b[..self.bytes()])
    }
}

/// A channel's name, type and base value (what an empty octex holds, and what erasing
/// returns to).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelDesc {
    /// Unique name, e.g. `diffuse`, `specular`, `bump`.
    pub name: String,
    /// Storage type.
    #[serde(rename = "type")]
    pub ty: ChannelType,
    /// Base value.
    pub default: Value,
}

impl ChannelDesc {
    /// An 8-bit RGB colour channel.
    pub fn color(name: &str, rgb: [f32; 3]) -> ChannelDesc {
        ChannelDesc { name: name.into(), ty: ChannelType::Rgb8, default: [rgb[0], rgb[1], rgb[2], 1.0] }
    }

    /// A 32-bit float scalar channel.
    pub fn scalar(name: &str, v: f32) -> ChannelDesc {
        ChannelDesc { name: name.into(), ty: ChannelType::F32, default: [v, 0.0, 0.0, 0.0] }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_type_round_trips_representable_values() {
        let v = [0.0, 0.5019608, 1.0, 0.2509804];
        for t in ChannelType::ALL {
            let q = t.quantize(v);
            for i in 0..t.components() {
                assert!((q[i] - v[i]).abs() < 2e-3, "{t:?} {q:?}");
            }
            assert_eq!(t.quantize(q), q, "{t:?} quantize is idempotent");
            assert_eq!(ChannelType::from_code(t.code()), Some(t));
            assert_eq!(ChannelType::from_name(t.name()).unwrap(), t);
        }
    }
}
