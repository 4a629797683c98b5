//! Brushes: what a stroke paints (channel, colour, mode) and how a dab falls off.

use std::fmt;

use serde::de::{self, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::error::{Error, Result};
use crate::tree::{ChannelType, Value};

/// Largest brush radius accepted, in pixels (bounds the dab rectangle before clipping).
pub const MAX_RADIUS_PX: f32 = 65536.0;

/// Whether a brush lays paint or takes it away.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BrushMode {
    /// Composite the brush colour over what is there.
    #[default]
    Paint,
    /// Move back towards the channel's default (base) value.
    Erase,
}

/// A brush colour: one number (scalar channels) or three or four components.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BrushColor {
    /// A scalar, for `F32` channels.
    Scalar(f32),
    /// RGB, for colour channels (alpha 1 on RGBA channels).
    Rgb([f32; 3]),
    /// RGBA, for RGBA channels (the alpha is ignored on RGB channels).
    Rgba([f32; 4]),
}

impl Default for BrushColor {
    fn default() -> Self {
        BrushColor::Rgb([1.0, 0.0, 0.0])
    }
}

impl BrushColor {
    /// The channel value this colour paints on a channel of type `ty`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when a scalar is painted on a colour channel or a colour
    /// on a scalar channel, or a component is not finite.
    pub fn value_for(&self, ty: ChannelType) -> Result<Value> {
        let scalar = matches!(ty, ChannelType::F32);
        let v = match (*self, scalar) {
            (BrushColor::Scalar(s), true) => [s, 0.0, 0.0, 0.0],
            (BrushColor::Rgb([r, g, b]), false) => [r, g, b, 1.0],
            (BrushColor::Rgba([r, g, b, a]), false) => {
                if matches!(ty, ChannelType::Rgba8 | ChannelType::Rgba16f) {
                    [r, g, b, a]
                } else {
                    [r, g, b, 1.0]
                }
            }
            (_, true) => {
                return Err(Error::InvalidParameter(format!(
                    "value: a scalar channel ({ty}) takes \"value\": x (or \"color\": x), not a colour"
                )))
            }
            (_, false) => {
                return Err(Error::InvalidParameter(format!(
                    "color: a colour channel ({ty}) takes \"color\": [r, g, b] or [r, g, b, a], not one number"
                )))
            }
        };
        if v.iter().all(|c| c.is_finite()) {
            Ok(v)
        } else {
            Err(Error::InvalidParameter("color: components must be finite".into()))
        }
    }
}

impl Serialize for BrushColor {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        match self {
            BrushColor::Scalar(v) => s.serialize_f32(*v),
            BrushColor::Rgb(c) => c.serialize(s),
            BrushColor::Rgba(c) => c.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for BrushColor {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = BrushColor;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number or [r, g, b] or [r, g, b, a]")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> std::result::Result<BrushColor, E> {
                Ok(BrushColor::Scalar(v as f32))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> std::result::Result<BrushColor, E> {
                Ok(BrushColor::Scalar(v as f32))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> std::result::Result<BrushColor, E> {
                Ok(BrushColor::Scalar(v as f32))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<BrushColor, A::Error> {
                let mut c = [0f32; 4];
                let mut n = 0;
                while let Some(x) = seq.next_element::<f32>()? {
                    if n == 4 {
                        return Err(de::Error::invalid_length(5, &self));
                    }
                    c[n] = x;
                    n += 1;
                }
                match n {
                    1 => Ok(BrushColor::Scalar(c[0])),
                    3 => Ok(BrushColor::Rgb([c[0], c[1], c[2]])),
                    4 => Ok(BrushColor::Rgba(c)),
                    _ => Err(de::Error::invalid_length(n, &self)),
                }
            }
        }
        d.deserialize_any(V)
    }
}

/// A round brush.
#[derive(Debug, Clone, PartialEq)]
pub struct Brush {
    /// The channel painted (by name); the others are left untouched.
    pub channel: String,
    /// What is painted (ignored by [`BrushMode::Erase`]).
    pub color: BrushColor,
    /// Radius in pixels at full pressure.
    pub radius: f32,
    /// 0..1: the fraction of the radius painted at full strength; the rest falls off smoothly
    /// (1 gives a hard edge).
    pub hardness: f32,
    /// 0..1: the most one stroke changes a sample (at full pressure). Dabs of one stroke do not
    /// stack beyond it.
    pub opacity: f32,
    /// Distance between dabs as a fraction of the (pressure-scaled) radius.
    pub spacing: f32,
    /// Paint or erase.
    pub mode: BrushMode,
}

impl Default for Brush {
    fn default() -> Self {
        Brush {
            channel: "diffuse".into(),
            color: BrushColor::default(),
            radius: 12.0,
            hardness: 0.8,
            opacity: 1.0,
            spacing: 0.25,
            mode: BrushMode::Paint,
        }
    }
}

impl Brush {
    /// Checks the numeric fields; the error message starts with the field's name.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a radius outside (0, 65536], hardness or opacity
    /// outside 0..=1, or spacing outside (0, 100].
    pub fn validate(&self) -> Result<()> {
        let bad = |m: &str| Err(Error::InvalidParameter(m.to_string()));
        if !(self.radius > 0.0 && self.radius <= MAX_RADIUS_PX) {
            return bad("radius: must be greater than 0 and at most 65536 pixels");
        }
        if !(0.0..=1.0).contains(&self.hardness) {
            return bad("hardness: must be between 0 and 1");
        }
        if !(0.0..=1.0).contains(&self.opacity) {
            return bad("opacity: must be between 0 and 1");
        }
        if !(self.spacing > 0.0 && self.spacing <= 100.0) {
            return bad("spacing: must be greater than 0 and at most 100");
        }
        if self.channel.is_empty() {
            return bad("channel: must not be empty");
        }
        Ok(())
    }

    /// The dab's strength at `distance` pixels from its centre, for a dab of `radius`:
    /// 1 inside `hardness * radius`, 0 beyond `radius`, a smoothstep between.
    #[inline]
    pub fn falloff(&self, distance: f32, radius: f32) -> f32 {
        falloff(distance, radius, self.hardness)
    }
}

/// See [`Brush::falloff`].
#[inline]
pub fn falloff(distance: f32, radius: f32, hardness: f32) -> f32 {
    if distance >= radius || distance.is_nan() {
        return 0.0;
    }
    let inner = hardness * radius;
    if distance <= inner {
        return 1.0;
    }
    let u = (distance - inner) / (radius - inner);
    1.0 - u * u * (3.0 - 2.0 * u)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn falloff_is_hard_inside_and_zero_outside() {
        assert_eq!(falloff(0.0, 10.0, 0.5), 1.0);
        assert_eq!(falloff(5.0, 10.0, 0.5), 1.0);
        assert_eq!(falloff(10.0, 10.0, 0.5), 0.0);
        let mid = falloff(7.5, 10.0, 0.5);
        assert!((mid - 0.5).abs() < 1e-6);
        assert!(falloff(6.0, 10.0, 0.5) > falloff(9.0, 10.0, 0.5));
        assert_eq!(falloff(9.99, 10.0, 1.0), 1.0);
        assert_eq!(falloff(3.0, 10.0, 0.0), 1.0 - 0.3 * 0.3 * (3.0 - 0.6));
    }

    #[test]
    fn colours_fit_their_channel_types() {
        let rgb = BrushColor::Rgb([1.0, 0.5, 0.0]);
        assert_eq!(rgb.value_for(ChannelType::Rgb8).unwrap(), [1.0, 0.5, 0.0, 1.0]);
        assert!(rgb.value_for(ChannelType::F32).is_err());
        assert_eq!(BrushColor::Scalar(0.25).value_for(ChannelType::F32).unwrap(), [0.25, 0.0, 0.0, 0.0]);
        assert!(BrushColor::Scalar(0.25).value_for(ChannelType::Rgb8).is_err());
        let rgba = BrushColor::Rgba([1.0, 0.0, 0.0, 0.5]);
        assert_eq!(rgba.value_for(ChannelType::Rgba8).unwrap()[3], 0.5);
        assert_eq!(rgba.value_for(ChannelType::Rgb8).unwrap()[3], 1.0);
    }

    #[test]
    fn colours_parse_from_json() {
        let c: BrushColor = serde_json::from_str("[1, 0, 0]").unwrap();
        assert_eq!(c, BrushColor::Rgb([1.0, 0.0, 0.0]));
        let c: BrushColor = serde_json::from_str("0.5").unwrap();
        assert_eq!(c, BrushColor::Scalar(0.5));
        assert!(serde_json::from_str::<BrushColor>("[1, 0]").is_err());
        assert!(serde_json::from_str::<BrushColor>("\"red\"").is_err());
        let m: BrushMode = serde_json::from_str("\"erase\"").unwrap();
        assert_eq!(m, BrushMode::Erase);
    }

    #[test]
    fn validate_names_the_field() {
        let b = Brush { radius: -1.0, ..Brush::default() };
        assert!(b.validate().unwrap_err().to_string().contains("radius"));
        let b = Brush { opacity: 2.0, ..Brush::default() };
        assert!(b.validate().unwrap_err().to_string().contains("opacity"));
        Brush::default().validate().unwrap();
    }
}
