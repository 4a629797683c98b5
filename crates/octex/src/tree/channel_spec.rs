//! Channel specs: the `NAME:TYPE[=DEFAULT]` text that names a channel on the command line
//! (`octex new --channel`, `octex channels F.otx add`) and in the bindings.
//!
//! ```
//! use octex::{ChannelDesc, ChannelType};
//! let d: ChannelDesc = "roughness:f32=0.5".parse().unwrap();
//! assert_eq!((d.name.as_str(), d.ty, d.default[0]), ("roughness", ChannelType::F32, 0.5));
//! let c = ChannelDesc::parse("base_color:rgb8=0.8,0.1,0.1").unwrap();
//! assert_eq!(c.to_string(), "base_color:rgb8=0.8,0.1,0.1");
//! assert!(ChannelDesc::parse("height:f32=1,2,3").is_err()); // a scalar takes one number
//! ```
//!
//! - `NAME`: 1 to 255 bytes of ASCII letters, digits, `_`, `-` and `.`, starting with a letter
//!   or `_` (see [`check_channel_name`]).
//! - `TYPE`: `rgb8`, `rgba8`, `rgb16f`, `rgba16f` or `f32` (any letter case).
//! - `DEFAULT`: comma-separated numbers. A scalar (`f32`) takes one; an RGB type takes `R,G,B`
//!   or one number (a grey); an RGBA type takes `R,G,B,A`, `R,G,B` (opaque) or one number
//!   (an opaque grey). 8-bit components lie in 0..=1; half floats within ±65504.
//!   Without a default, colours are opaque white and scalars 0.
//!
//! Colour channels hold display (sRGB-encoded) values whatever their storage, as baking and
//! painting write them; scalar channels hold plain numbers (the renderer reads `roughness`,
//! `metallic` and `height` as is).

use std::fmt;
use std::str::FromStr;

use super::channel::{ChannelDesc, ChannelType, Value};
use crate::error::Error;

/// Longest channel name, in bytes (the file stores the length in one byte).
pub const MAX_CHANNEL_NAME_BYTES: usize = 255;

/// Largest finite half float: the range of `rgb16f` and `rgba16f` components.
const HALF_MAX: f32 = 65504.0;

/// What is wrong with a channel spec or a channel name. Every message names the spec, the
/// channel or the text at fault, so that one line is enough for a user.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ChannelSpecError {
    /// Not of the form `NAME:TYPE[=DEFAULT]`.
    #[error("channel spec {spec:?}: expected NAME:TYPE[=DEFAULT], e.g. roughness:f32=0.5")]
    Syntax {
        /// The whole spec.
        spec: String,
    },
    /// The name is empty, too long or has characters a name may not have.
    #[error("channel name {name:?}: {reason}")]
    BadName {
        /// The name given.
        name: String,
        /// Why it is not a name.
        reason: &'static str,
    },
    /// The type is none of `rgb8`, `rgba8`, `rgb16f`, `rgba16f`, `f32`.
    #[error("channel {name:?}: unknown type {ty:?} (expected rgb8, rgba8, rgb16f, rgba16f or f32)")]
    UnknownType {
        /// The channel's name.
        name: String,
        /// The type given.
        ty: String,
    },
    /// The default has a number of components the type cannot take.
    #[error("channel {name:?}: an {ty} default takes {}, got {got} in {text:?}", expected_lengths(*ty))]
    DefaultLength {
        /// The channel's name.
        name: String,
        /// The channel's type.
        ty: ChannelType,
        /// How many components were given.
        got: usize,
        /// The default as given.
        text: String,
    },
    /// A component of the default is not a finite number.
    #[error("channel {name:?}: default component {text:?} is not a finite number")]
    BadNumber {
        /// The channel's name.
        name: String,
        /// The component as given.
        text: String,
    },
    /// A component of the default lies outside what the type stores.
    #[error("channel {name:?}: default component {value} is out of range for {ty} ({})", range_text(*ty))]
    DefaultRange {
        /// The channel's name.
        name: String,
        /// The channel's type.
        ty: ChannelType,
        /// The component at fault.
        value: f32,
    },
}

impl From<ChannelSpecError> for Error {
    fn from(e: ChannelSpecError) -> Error {
        Error::InvalidParameter(e.to_string())
    }
}

fn expected_lengths(ty: ChannelType) -> &'static str {
    match ty {
        ChannelType::F32 => "one number",
        ChannelType::Rgb8 | ChannelType::Rgb16f => "R,G,B or one number (a grey)",
        ChannelType::Rgba8 | ChannelType::Rgba16f => "R,G,B,A, R,G,B (opaque) or one number (an opaque grey)",
    }
}

fn range_text(ty: ChannelType) -> &'static str {
    match ty {
        ChannelType::Rgb8 | ChannelType::Rgba8 => "8-bit components lie in 0..=1",
        ChannelType::Rgb16f | ChannelType::Rgba16f => "half floats lie within -65504..=65504",
        ChannelType::F32 => "any finite number",
    }
}

impl fmt::Display for ChannelType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Checks that `name` can name a channel: 1 to [`MAX_CHANNEL_NAME_BYTES`] bytes of ASCII
/// letters, digits, `_`, `-` and `.`, starting with a letter or `_`. (Files may hold any
/// UTF-8 name of 1 to 255 bytes; this is the rule for names made from now on, chosen so that
/// a name survives a shell, a JSON key, a Python attribute-like lookup and a glTF export.)
///
/// # Errors
/// [`ChannelSpecError::BadName`] saying what is wrong.
pub fn check_channel_name(name: &str) -> Result<(), ChannelSpecError> {
    let bad = |reason| Err(ChannelSpecError::BadName { name: name.to_string(), reason });
    let Some(first) = name.chars().next() else {
        return bad("must not be empty");
    };
    if name.len() > MAX_CHANNEL_NAME_BYTES {
        return bad("is longer than 255 bytes");
    }
    if !(first.is_ascii_alphabetic() || first == '_') {
        return bad("must start with a letter or _");
    }
    if !name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.')) {
        return bad("may hold only ASCII letters, digits, _, - and .");
    }
    Ok(())
}

impl ChannelType {
    /// The type called `name` (`rgb8`, `rgba8`, `rgb16f`, `rgba16f`, `f32`), in any letter
    /// case; `None` for anything else.
    pub fn parse_name(name: &str) -> Option<ChannelType> {
        Self::ALL.into_iter().find(|t| t.name().eq_ignore_ascii_case(name))
    }

    /// The base value used when a spec gives none: opaque white for colours, 0 for scalars.
    pub const fn default_value(self) -> Value {
        match self {
            ChannelType::F32 => [0.0, 0.0, 0.0, 0.0],
            _ => [1.0, 1.0, 1.0, 1.0],
        }
    }
}

/// Parses the `DEFAULT` part of a spec for a channel `name` of type `ty`.
fn parse_default(name: &str, ty: ChannelType, text: &str) -> Result<Value, ChannelSpecError> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let mut nums = Vec::with_capacity(parts.len());
    // The length is checked before the numbers, so that "1,2,3" on a scalar says so
    // whatever the numbers are.
    let ok_len = match ty {
        ChannelType::F32 => parts.len() == 1,
        ChannelType::Rgb8 | ChannelType::Rgb16f => matches!(parts.len(), 1 | 3),
        ChannelType::Rgba8 | ChannelType::Rgba16f => matches!(parts.len(), 1 | 3 | 4),
    };
    if !ok_len {
        return Err(ChannelSpecError::DefaultLength {
            name: name.to_string(),
            ty,
            got: parts.len(),
            text: text.to_string(),
        });
    }
    for p in &parts {
        match p.parse::<f32>() {
            Ok(x) if x.is_finite() => nums.push(x),
            _ => return Err(ChannelSpecError::BadNumber { name: name.to_string(), text: p.to_string() }),
        }
    }
    let in_range = |x: f32| match ty {
        ChannelType::Rgb8 | ChannelType::Rgba8 => (0.0..=1.0).contains(&x),
        ChannelType::Rgb16f | ChannelType::Rgba16f => x.abs() <= HALF_MAX,
        ChannelType::F32 => true,
    };
    if let Some(&value) = nums.iter().find(|&&x| !in_range(x)) {
        return Err(ChannelSpecError::DefaultRange { name: name.to_string(), ty, value });
    }
    Ok(match (ty, nums.as_slice()) {
        (ChannelType::F32, &[v]) => [v, 0.0, 0.0, 0.0],
        (_, &[g]) => [g, g, g, 1.0],
        (_, &[r, g, b]) => [r, g, b, 1.0],
        (_, &[r, g, b, a]) => [r, g, b, a],
        // The length was checked above.
        _ => ty.default_value(),
    })
}

impl ChannelDesc {
    /// Parses a channel spec `NAME:TYPE[=DEFAULT]` (`NAME` as [`check_channel_name`] allows; `TYPE` one of `rgb8`, `rgba8`,
    /// `rgb16f`, `rgba16f`, `f32`, any letter case; `DEFAULT` comma-separated numbers: one for a
    /// scalar or a grey, `R,G,B`, or `R,G,B,A` for an RGBA type).
    ///
    /// # Errors
    /// A [`ChannelSpecError`] naming what is wrong: the form, the name, the type, or the
    /// default's length, numbers or range.
    pub fn parse(spec: &str) -> Result<ChannelDesc, ChannelSpecError> {
        let (head, default) = match spec.split_once('=') {
            Some((h, d)) => (h, Some(d.trim())),
            None => (spec, None),
        };
        let Some((name, ty)) = head.rsplit_once(':') else {
            return Err(ChannelSpecError::Syntax { spec: spec.to_string() });
        };
        let (name, ty_text) = (name.trim(), ty.trim());
        check_channel_name(name)?;
        let ty = ChannelType::parse_name(ty_text)
            .ok_or_else(|| ChannelSpecError::UnknownType { name: name.to_string(), ty: ty_text.to_string() })?;
        let default = match default {
            Some(d) => parse_default(name, ty, d)?,
            None => ty.default_value(),
        };
        Ok(ChannelDesc { name: name.to_string(), ty, default })
    }

    /// The default's components that the type stores (one for scalars, three or four for
    /// colours).
    pub fn default_components(&self) -> &[f32] {
        &self.default[..self.ty.components()]
    }
}

impl FromStr for ChannelDesc {
    type Err = ChannelSpecError;

    fn from_str(s: &str) -> Result<ChannelDesc, ChannelSpecError> {
        ChannelDesc::parse(s)
    }
}

/// The spec form, `NAME:TYPE=DEFAULT`, which [`ChannelDesc::parse`] reads back to an equal
/// descriptor (numbers are written in their shortest exact form).
impl fmt::Display for ChannelDesc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}=", self.name, self.ty)?;
        for (i, x) in self.default_components().iter().enumerate() {
            if i > 0 {
                f.write_str(",")?;
            }
            write!(f, "{x}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &str) -> ChannelDesc {
        ChannelDesc::parse(s).unwrap_or_else(|e| panic!("{s}: {e}"))
    }

    fn e(s: &str) -> ChannelSpecError {
        ChannelDesc::parse(s).expect_err(s)
    }

    #[test]
    fn every_type_parses_with_and_without_a_default() {
        assert_eq!(p("diffuse:rgb8"), ChannelDesc::color("diffuse", [1.0; 3]));
        assert_eq!(p("height:f32"), ChannelDesc::scalar("height", 0.0));
        assert_eq!(p("roughness:f32=0.5"), ChannelDesc::scalar("roughness", 0.5));
        assert_eq!(p("h:f32=-2.5e-3").default, [-2.5e-3, 0.0, 0.0, 0.0]);
        assert_eq!(p("c:rgb8=0.8,0.1,0.2").default, [0.8, 0.1, 0.2, 1.0]);
        assert_eq!(p("c:rgb8=0.25").default, [0.25, 0.25, 0.25, 1.0]);
        assert_eq!(p("c:rgba8=0.1,0.2,0.3,0.4").default, [0.1, 0.2, 0.3, 0.4]);
        assert_eq!(p("c:rgba8=0.1,0.2,0.3").default, [0.1, 0.2, 0.3, 1.0]);
        assert_eq!(p("c:rgba8").default, [1.0; 4]);
        assert_eq!(p("e:rgb16f=4,0,-1").ty, ChannelType::Rgb16f);
        assert_eq!(p("e:rgba16f=0").default, [0.0, 0.0, 0.0, 1.0]);
        // Spaces around the parts, and the type in any case.
        assert_eq!(p(" base_color : RGB8 = 1, 0.5 ,0 "), ChannelDesc::color("base_color", [1.0, 0.5, 0.0]));
    }

    #[test]
    fn errors_say_what_is_wrong() {
        assert!(matches!(e("diffuse"), ChannelSpecError::Syntax { .. }));
        assert!(matches!(e("diffuse=1,1,1"), ChannelSpecError::Syntax { .. }));
        assert!(matches!(e(":rgb8"), ChannelSpecError::BadName { .. }));
        assert!(matches!(e("1st:rgb8"), ChannelSpecError::BadName { .. }));
        assert!(matches!(e("my name:rgb8"), ChannelSpecError::BadName { .. }));
        assert!(matches!(e("a:b:rgb8"), ChannelSpecError::BadName { .. }));
        assert!(matches!(e(&format!("{}:f32", "a".repeat(256))), ChannelSpecError::BadName { .. }));
        p(&format!("{}:f32", "a".repeat(255)));
        assert_eq!(e("x:rgb9"), ChannelSpecError::UnknownType { name: "x".into(), ty: "rgb9".into() });
        assert!(matches!(e("x:"), ChannelSpecError::UnknownType { .. }));
        for (spec, got) in [("x:f32=1,2,3", 3), ("x:rgb8=1,0", 2), ("x:rgb8=1,0,0,1", 4), ("x:rgba16f=1,2", 2)] {
            assert!(matches!(e(spec), ChannelSpecError::DefaultLength { got: g, .. } if g == got), "{spec}");
        }
        assert!(matches!(e("x:f32="), ChannelSpecError::BadNumber { .. }));
        assert!(matches!(e("x:f32=big"), ChannelSpecError::BadNumber { .. }));
        assert!(matches!(e("x:f32=nan"), ChannelSpecError::BadNumber { .. }));
        assert!(matches!(e("x:f32=inf"), ChannelSpecError::BadNumber { .. }));
        assert!(matches!(e("x:rgb8=1,,1"), ChannelSpecError::BadNumber { .. }));
        assert!(matches!(e("x:rgb8=255,0,0"), ChannelSpecError::DefaultRange { value, .. } if value == 255.0));
        assert!(matches!(e("x:rgba8=0,0,0,-0.5"), ChannelSpecError::DefaultRange { .. }));
        assert!(matches!(e("x:rgb16f=70000,0,0"), ChannelSpecError::DefaultRange { .. }));
        // Messages name the channel and the offending part.
        let m = e("rough:f32=1,2,3").to_string();
        assert!(m.contains("\"rough\"") && m.contains("one number") && m.contains("got 3"), "{m}");
        let m = e("x:rgb9").to_string();
        assert!(m.contains("rgb9") && m.contains("expected rgb8"), "{m}");
        let m = Error::from(e("bad name:f32")).to_string();
        assert!(m.starts_with("invalid parameter: channel name \"bad name\""), "{m}");
    }

    #[test]
    fn display_reads_back_to_the_same_descriptor() {
        // Values that have no short decimal form must survive too.
        let odd = 1.0f32 / 3.0;
        for d in [
            ChannelDesc::color("diffuse", [1.0, 0.5, 0.25]),
            ChannelDesc::scalar("height", -odd),
            ChannelDesc { name: "decal".into(), ty: ChannelType::Rgba8, default: [odd, 0.0, 1.0, 0.5] },
            ChannelDesc { name: "e".into(), ty: ChannelType::Rgb16f, default: [1e-7, 60000.0, -3.0, 1.0] },
            ChannelDesc { name: "f".into(), ty: ChannelType::Rgba16f, default: [0.1, 0.2, 0.3, 0.4] },
        ] {
            let s = d.to_string();
            assert_eq!(ChannelDesc::parse(&s).unwrap(), d, "{s}");
        }
        assert_eq!(ChannelDesc::scalar("metallic", 1.0).to_string(), "metallic:f32=1");
    }

    #[test]
    fn names_follow_the_rule() {
        for ok in ["diffuse", "_x", "base_color", "layer-2.mask", "A9"] {
            check_channel_name(ok).unwrap();
        }
        for bad in ["", "9a", "-a", ".a", "a b", "a:b", "a=b", "é", "a\u{0}"] {
            assert!(check_channel_name(bad).is_err(), "{bad:?}");
        }
    }
}
