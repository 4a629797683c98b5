//! Paint scripts: the JSON that `octex paint --script` applies (and the studio can replay).
//!
//! ```json
//! {
//!   "views": [
//!     {
//!       "camera": {"eye": [0, 0, 3], "target": [0, 0, 0], "up": [0, 1, 0],
//!                  "fov_y": 40, "width": 1024, "height": 768},
//!       "strokes": [
//!         {"channel": "diffuse", "color": [1, 0, 0], "radius": 12, "hardness": 0.8,
//!          "opacity": 1.0, "spacing": 0.25, "mode": "paint",
//!          "points": [[100, 200], [140, 210, 0.5], [180, 230]]}
//!       ]
//!     }
//!   ],
//!   "settings": {"max_depth": 14, "max_nodes": 20000000, "frozen": false, "normal_threshold_deg": 90}
//! }
//! ```
//!
//! Every field but `camera` (its `eye`) and `points` has a default: channel `diffuse`, colour
//! red, radius 12 px, hardness 0.8, opacity 1, spacing 0.25, mode `paint`; settings keep the
//! octex's own values. A stroke may also say `"mirror": "x"` (`"y"`, `"z"`: paint it mirrored
//! across the plane through the model's bounding box centre, or through the origin with
//! `"mirror_through": "origin"`) and `"pieces": [n1, n2, ...]` (a live stroke of the studio,
//! applied after its first n1 points, n2 points, ..., then whole; see
//! [`Stroke::pieces`]). Any channel of the octex may be painted, by name. A scalar (`f32`)
//! channel takes `"value": 0.5` (or `"color": 0.5`) and needs one to paint; a colour channel
//! takes `"color"`. A stroke giving both, a colour on a scalar channel or a number on a colour
//! channel is an error naming the stroke and the channel. Unknown fields are errors. Every
//! error names the field, e.g.
//! `views[0].strokes[2].radius: invalid type: string "big", expected a number at line 7 column 22`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::apply::{Settings, StrokeReport};
use super::brush::{Brush, BrushColor, BrushMode};
use super::camera::Camera;
use super::live::{Axis, Mirror, MirrorPlane};
use super::session::Session;
use super::stroke::{Stroke, StrokePoint};
use crate::error::{Error, Result};
use crate::surface::Surface;
use crate::tree::{ChannelDesc, Octex};

/// Largest script accepted, in bytes.
pub const MAX_SCRIPT_BYTES: usize = 64 << 20;

/// A paint script: views (a camera and its strokes) and settings.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Script {
    /// The views, applied in order.
    #[serde(default)]
    pub views: Vec<View>,
    /// Settings for every stroke of the script.
    #[serde(default)]
    pub settings: Settings,
}

/// One camera and the strokes painted through it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct View {
    /// The camera (required).
    pub camera: Camera,
    /// Strokes, applied in order.
    #[serde(default)]
    pub strokes: Vec<Stroke>,
}

fn default_channel() -> String {
    Brush::default().channel
}
fn default_radius() -> f32 {
    Brush::default().radius
}
fn default_hardness() -> f32 {
    Brush::default().hardness
}
fn default_opacity() -> f32 {
    Brush::default().opacity
}
fn default_spacing() -> f32 {
    Brush::default().spacing
}

/// The JSON form of a stroke: the brush's fields and the points, flat.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StrokeJson {
    #[serde(default = "default_channel")]
    channel: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    color: Option<BrushColor>,
    /// Scalar channels may say `value` instead of `color` (the studio does).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    value: Option<f32>,
    #[serde(default = "default_radius")]
    radius: f32,
    #[serde(default = "default_hardness")]
    hardness: f32,
    #[serde(default = "default_opacity")]
    opacity: f32,
    #[serde(default = "default_spacing")]
    spacing: f32,
    #[serde(default)]
    mode: BrushMode,
    points: Vec<StrokePoint>,
    /// Symmetry: `"x"`, `"y"` or `"z"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mirror: Option<Axis>,
    /// Where the mirror plane passes: `"center"` (of the bounding box, the default) or
    /// `"origin"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mirror_through: Option<MirrorPlane>,
    /// A live stroke's pieces (see [`Stroke::pieces`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pieces: Vec<u32>,
}

impl From<StrokeJson> for Stroke {
    fn from(j: StrokeJson) -> Stroke {
        let color = match (j.value, j.color) {
            (Some(v), _) => BrushColor::Scalar(v),
            (None, Some(c)) => c,
            (None, None) => BrushColor::default(),
        };
        Stroke {
            brush: Brush {
                channel: j.channel,
                color,
                radius: j.radius,
                hardness: j.hardness,
                opacity: j.opacity,
                spacing: j.spacing,
                mode: j.mode,
            },
            points: j.points,
            mirror: j.mirror.map(|axis| Mirror { axis, through: j.mirror_through.unwrap_or_default() }),
            pieces: j.pieces,
        }
    }
}

impl From<Stroke> for StrokeJson {
    fn from(s: Stroke) -> StrokeJson {
        let b = s.brush;
        // A scalar is written as `value`, the field scalar channels document.
        let (color, value) = match b.color {
            BrushColor::Scalar(v) => (None, Some(v)),
            c => (Some(c), None),
        };
        StrokeJson {
            channel: b.channel,
            color,
            value,
            radius: b.radius,
            hardness: b.hardness,
            opacity: b.opacity,
            spacing: b.spacing,
            mode: b.mode,
            points: s.points,
            mirror: s.mirror.map(|m| m.axis),
            mirror_through: s.mirror.map(|m| m.through).filter(|t| *t != MirrorPlane::Center),
            pieces: s.pieces,
        }
    }
}

impl Serialize for Stroke {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        StrokeJson::from(self.clone()).serialize(s)
    }
}

impl<'de> Deserialize<'de> for Stroke {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let j = StrokeJson::deserialize(d)?;
        if j.color.is_some() && j.value.is_some() {
            return Err(serde::de::Error::custom(
                "give either \"color\" (colour channels) or \"value\" (scalar channels), not both",
            ));
        }
        Ok(Stroke::from(j))
    }
}

/// Rewrites serde's type names into words a script author knows.
fn plain(msg: &str) -> String {
    let mut m = msg.to_string();
    for t in ["f32", "f64", "u8", "u16", "u32", "u64", "usize", "i64"] {
        m = m.replace(&format!("expected {t}"), "expected a number");
    }
    m.replace("expected a boolean", "expected true or false")
}

/// Prefixes an error from a validation step (whose message starts with the field) with the
/// path of the object it is about.
fn at(path: &str, e: Error) -> Error {
    match e {
        Error::InvalidParameter(m) => Error::InvalidParameter(format!("{path}.{m}")),
        Error::Limits(m) => Error::Limits(format!("{path}: {m}")),
        other => other,
    }
}

impl Script {
    /// Parses and checks a script (everything that does not depend on the octex).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the field: a JSON syntax or type error (with its
    /// line and column), an unknown field, a missing camera or points, or a value out of range.
    pub fn from_json(text: &str) -> Result<Script> {
        if text.len() > MAX_SCRIPT_BYTES {
            return Err(Error::InvalidParameter(format!("script: larger than {MAX_SCRIPT_BYTES} bytes")));
        }
        // serde also fills structs from arrays; a script is an object.
        if !text.trim_start().starts_with('{') {
            return Err(Error::InvalidParameter(
                "script: expected a JSON object {\"views\": [...], \"settings\": {...}}".into(),
            ));
        }
        let de = &mut serde_json::Deserializer::from_str(text);
        let script: Script = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            let msg = plain(&e.inner().to_string());
            if path == "." || path.is_empty() {
                Error::InvalidParameter(format!("script: {msg}"))
            } else {
                Error::InvalidParameter(format!("{path}: {msg}"))
            }
        })?;
        script.validate()?;
        Ok(script)
    }

    /// Checks ranges: cameras, brushes, points, settings.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the field.
    pub fn validate(&self) -> Result<()> {
        self.settings.validate().map_err(|e| at("settings", e))?;
        for (i, v) in self.views.iter().enumerate() {
            // Camera messages already start with "camera.".
            v.camera.validate().map_err(|e| at(&format!("views[{i}]"), e))?;
            let px = v.camera.width as usize * v.camera.height as usize;
            if px > super::apply::MAX_PAINT_PIXELS {
                return Err(Error::InvalidParameter(format!(
                    "views[{i}].camera: at most {} pixels may be painted through",
                    super::apply::MAX_PAINT_PIXELS
                )));
            }
            for (j, s) in v.strokes.iter().enumerate() {
                s.validate().map_err(|e| at(&format!("views[{i}].strokes[{j}]"), e))?;
            }
        }
        Ok(())
    }

    /// Checks the script against the octex it will paint: channels exist and colours fit them.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the stroke's `channel` or `color`.
    pub fn check_against(&self, tex: &Octex) -> Result<()> {
        for (i, v) in self.views.iter().enumerate() {
            for (j, s) in v.strokes.iter().enumerate() {
                let path = format!("views[{i}].strokes[{j}]");
                let Some(c) = tex.channel_index(&s.brush.channel) else {
                    let names: Vec<String> = tex.channels().into_iter().map(|c| c.name).collect();
                    return Err(Error::InvalidParameter(format!(
                        "{path}.channel: the octex has no channel {:?} (it has {})",
                        s.brush.channel,
                        names.join(", ")
                    )));
                };
                if s.brush.mode == BrushMode::Paint {
                    let desc = tex.channel(c);
                    s.brush.color.value_for(desc.ty).map_err(|e| match e {
                        Error::InvalidParameter(m) => {
                            Error::InvalidParameter(format!("{path}.{m} (channel {:?})", desc.name))
                        }
                        other => other,
                    })?;
                }
                s.dabs().map_err(|e| at(&path, e))?;
            }
        }
        Ok(())
    }

    /// Number of strokes in all views.
    pub fn stroke_count(&self) -> usize {
        self.views.iter().map(|v| v.strokes.len()).sum()
    }

    /// Applies every stroke, in order, to the session (each one undoable). Checks the whole
    /// script first, so that an invalid script changes nothing.
    ///
    /// # Errors
    /// As [`Script::check_against`] and [`Session::apply_stroke`].
    pub fn run(&self, session: &mut Session) -> Result<StrokeReport> {
        self.validate()?;
        self.check_against(session.octex())?;
        let mut total = StrokeReport::default();
        for (i, v) in self.views.iter().enumerate() {
            for (j, s) in v.strokes.iter().enumerate() {
                let r = session
                    .apply_stroke(&v.camera, s, &self.settings)
                    .map_err(|e| at(&format!("views[{i}].strokes[{j}]"), e))?;
                total.absorb(r);
            }
        }
        Ok(total)
    }

    /// Reads and parses a script file (at most [`MAX_SCRIPT_BYTES`]), as `octex paint
    /// --script` does.
    ///
    /// # Errors
    /// [`Error::Io`] naming the file; [`Error::InvalidParameter`] as
    /// [`Script::from_json`], prefixed with the file's name.
    pub fn load(path: &Path) -> Result<Script> {
        let bytes = crate::io::read_file_bounded(path, MAX_SCRIPT_BYTES as u64)?;
        let text = String::from_utf8(bytes)
            .map_err(|_| Error::io(path, std::io::Error::new(std::io::ErrorKind::InvalidData, "not UTF-8 text")))?;
        Script::from_json(&text).map_err(|e| in_file(path, e))
    }

    /// Paints the whole script onto `tex` over `surface` (the mesh it was made for), with
    /// the engine and settings `octex paint` uses (no undo history is kept). The script is
    /// checked against the octex first, so an invalid script changes nothing.
    ///
    /// # Errors
    /// As [`Script::run`]. A stroke that fails after the checks (rare: limits) leaves the
    /// strokes before it applied and itself undone.
    pub fn paint(&self, tex: &mut Octex, surface: Surface) -> Result<StrokeReport> {
        self.validate()?;
        self.check_against(tex)?;
        // The session owns the tree while it paints; a one-node stand-in holds its place.
        let stand_in = Octex::with_root(tex.root_cube(), 0.0, 0, vec![ChannelDesc::scalar("-", 0.0)])?;
        let mut session = Session::with_undo_budget(std::mem::replace(tex, stand_in), surface, 0);
        let result = self.run(&mut session);
        *tex = session.into_octex();
        result
    }
}

/// Prefixes a script error with the file it came from.
pub fn in_file(path: &Path, e: Error) -> Error {
    match e {
        Error::InvalidParameter(m) => Error::InvalidParameter(format!("{}: {m}", path.display())),
        Error::Limits(m) => Error::Limits(format!("{}: {m}", path.display())),
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = r#"{
      "views": [
        {
          "camera": {"eye": [0, 0, 3], "target": [0, 0, 0], "up": [0, 1, 0],
                     "fov_y": 40, "width": 1024, "height": 768},
          "strokes": [
            {"channel": "diffuse", "color": [1, 0, 0], "radius": 12, "hardness": 0.8,
             "opacity": 1.0, "spacing": 0.25, "mode": "paint",
             "points": [[100, 200], [140, 210, 0.5], [180, 230]]}
          ]
        }
      ],
      "settings": {"max_depth": 14, "max_nodes": 20000000, "frozen": false, "normal_threshold_deg": 90}
    }"#;

    fn err(text: &str) -> String {
        Script::from_json(text).unwrap_err().to_string()
    }

    #[test]
    fn the_issue_example_parses() {
        let s = Script::from_json(EXAMPLE).unwrap();
        assert_eq!(s.views.len(), 1);
        let st = &s.views[0].strokes[0];
        assert_eq!(st.points.len(), 3);
        assert_eq!(st.points[1].pressure, 0.5);
        assert_eq!(st.brush.color, BrushColor::Rgb([1.0, 0.0, 0.0]));
        assert_eq!(s.settings.max_depth, Some(14));
        // Round trip through serde.
        let again = Script::from_json(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!(again, s);
    }

    #[test]
    fn everything_but_camera_and_points_has_a_default() {
        let s = Script::from_json(r#"{"views": [{"camera": {"eye": [0, 0, 3]}, "strokes": [{"points": [[1, 2]]}]}]}"#)
            .unwrap();
        let b = &s.views[0].strokes[0].brush;
        assert_eq!(*b, Brush::default());
        assert_eq!(s.settings, Settings::default());
        assert!(Script::from_json("{}").unwrap().views.is_empty());
        assert!(err(r#"{"views": [{"strokes": []}]}"#).contains("views[0]: missing field `camera`"));
        assert!(err(r#"{"views": [{"camera": {"eye": [0, 0, 3]}, "strokes": [{}]}]}"#)
            .contains("views[0].strokes[0]: missing field `points`"));
    }

    #[test]
    fn errors_name_the_field() {
        let bad_radius = EXAMPLE.replace("\"radius\": 12", "\"radius\": \"big\"");
        let e = err(&bad_radius);
        assert!(e.contains("views[0].strokes[0].radius: invalid type: string \"big\", expected a number"), "{e}");
        let e = err(&EXAMPLE.replace("\"radius\": 12", "\"radius\": -3"));
        assert!(e.contains("views[0].strokes[0].radius: must be"), "{e}");
        let e = err(&EXAMPLE.replace("\"hardness\"", "\"hardnes\""));
        assert!(e.contains("views[0].strokes[0]") && e.contains("unknown field `hardnes`"), "{e}");
        let e = err(&EXAMPLE.replace("\"fov_y\": 40", "\"fov_y\": 400"));
        assert!(e.contains("views[0].camera.fov_y"), "{e}");
        let e = err(&EXAMPLE.replace("\"mode\": \"paint\"", "\"mode\": \"smudge\""));
        assert!(e.contains("views[0].strokes[0].mode") && e.contains("smudge"), "{e}");
        let e = err(&EXAMPLE.replace("[140, 210, 0.5]", "[140]"));
        assert!(e.contains("views[0].strokes[0].points[1]"), "{e}");
        let e = err(&EXAMPLE.replace("[140, 210, 0.5]", "[140, 210, 7]"));
        assert!(e.contains("views[0].strokes[0].points[1]: pressure"), "{e}");
        let e = err(&EXAMPLE.replace("\"max_depth\": 14", "\"max_depth\": 40"));
        assert!(e.contains("settings.max_depth"), "{e}");
        let e = err(&EXAMPLE.replace("\"frozen\": false", "\"frozen\": 1"));
        assert!(e.contains("settings.frozen"), "{e}");
        let e = err("{\"views\": [");
        assert!(e.contains("line 1"), "{e}");
        let e = err("[]");
        assert!(e.starts_with("invalid parameter: script:"), "{e}");
    }

    /// A script of two views over `strokes` (JSON stroke objects without points), each stroke
    /// given one point.
    fn two_views(first: &[&str], second: &[&str]) -> String {
        let view = |ss: &[&str]| {
            let ss: Vec<String> = ss.iter().map(|x| format!("{{{x}, \"points\": [[1, 2]]}}")).collect();
            format!("{{\"camera\": {{\"eye\": [0, 0, 3]}}, \"strokes\": [{}]}}", ss.join(", "))
        };
        format!("{{\"views\": [{}, {}]}}", view(first), view(second))
    }

    #[test]
    fn strokes_must_fit_the_channel_they_paint_and_errors_name_the_stroke() {
        let m = crate::mesh::builtin("sphere").unwrap();
        let surface = crate::Surface::new(&m);
        let chans = vec![
            crate::ChannelDesc::color("diffuse", [1.0; 3]),
            crate::ChannelDesc::scalar("height", 0.0),
            crate::ChannelDesc { name: "decal".into(), ty: crate::ChannelType::Rgba16f, default: [0.0; 4] },
        ];
        let tex = Octex::new(&surface, chans).unwrap();
        let check = |text: &str| Script::from_json(text).and_then(|s| s.check_against(&tex)).map_err(|e| e.to_string());
        // Every channel by name, each with what it takes.
        check(&two_views(
            &[r#""channel": "height", "value": 0.5"#, r#""channel": "height", "color": -2"#],
            &[r#""channel": "decal", "color": [1, 0, 0, 0.5]"#, r#""channel": "diffuse", "color": [0, 1, 0]"#],
        ))
        .unwrap();
        // Erasing needs no value.
        check(&two_views(&[r#""channel": "height", "mode": "erase""#], &[])).unwrap();
        let e =
            check(&two_views(&[r#""channel": "height", "value": 1"#], &[r#""channel": "height", "color": [1, 0, 0]"#]))
                .unwrap_err();
        assert!(e.contains("views[1].strokes[0].value: a scalar channel (f32)") && e.contains("\"height\""), "{e}");
        let e = check(&two_views(&[r#""channel": "height""#], &[])).unwrap_err();
        assert!(e.contains("views[0].strokes[0].value"), "a scalar stroke with no value: {e}");
        let e =
            check(&two_views(&[r#""channel": "diffuse""#, r#""channel": "diffuse", "value": 0.5"#], &[])).unwrap_err();
        assert!(e.contains("views[0].strokes[1].color: a colour channel (rgb8)") && e.contains("\"diffuse\""), "{e}");
        let e = check(&two_views(&[], &[r#""channel": "decal", "color": 0.5"#])).unwrap_err();
        assert!(e.contains("views[1].strokes[0].color: a colour channel (rgba16f)"), "{e}");
        let e = check(&two_views(&[], &[r#""channel": "diffuse", "color": [1, 0, 0], "value": 1"#])).unwrap_err();
        assert!(e.contains("views[1].strokes[0]") && e.contains("not both"), "{e}");
        let e = check(&two_views(&[r#""channel": "roughness", "value": 1"#], &[])).unwrap_err();
        assert!(e.contains("views[0].strokes[0].channel") && e.contains("diffuse, height, decal"), "{e}");
    }

    #[test]
    fn scalar_strokes_are_written_as_value_and_read_back() {
        let s = Script::from_json(&two_views(&[r#""channel": "height", "value": 0.25"#], &[])).unwrap();
        let text = serde_json::to_string(&s).unwrap();
        assert!(text.contains("\"value\":0.25") && !text.contains("\"color\""), "{text}");
        assert_eq!(Script::from_json(&text).unwrap(), s);
    }

    #[test]
    fn scalar_channels_take_a_value() {
        let s = Script::from_json(r#"{"views": [{"camera": {"eye": [0, 0, 3]}, "strokes": [{"channel": "bump", "value": 0.5, "points": [[1, 2]]}]}]}"#).unwrap();
        assert_eq!(s.views[0].strokes[0].brush.color, BrushColor::Scalar(0.5));
    }
}
