//! What the server needs from a paintable document, as a trait.
//!
//! The server, the GPU pool and the protocol talk to an [`Engine`]; the implementation that
//! wraps the core (`octex::Octex` + the paint engine) lives in `core_engine.rs`. Keeping the
//! seam narrow lets the server be tested on its own and keeps the protocol independent of the
//! tree's internals.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// A perspective camera, exactly the JSON of `octex paint` scripts (`views[].camera`).
///
/// `width` and `height` are the canvas size in CSS pixels; stroke points are CSS pixels from
/// the canvas's top-left corner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Eye position in model space.
    pub eye: [f32; 3],
    /// The point looked at.
    pub target: [f32; 3],
    /// The up direction.
    pub up: [f32; 3],
    /// Vertical field of view, degrees.
    pub fov_y: f32,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

fn default_channel() -> String {
    "diffuse".into()
}
fn default_color() -> Color {
    // As in `octex paint` scripts.
    Color::Rgb([1.0, 0.0, 0.0])
}

/// A brush colour as scripts write it: one number (scalar channels), RGB or RGBA.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Color {
    /// For scalar channels.
    Scalar(f32),
    /// For colour channels.
    Rgb([f32; 3]),
    /// For RGBA channels.
    Rgba([f32; 4]),
}
fn default_radius() -> f32 {
    12.0
}
fn default_hardness() -> f32 {
    0.8
}
fn default_one() -> f32 {
    1.0
}
fn default_spacing() -> f32 {
    0.25
}
fn default_mode() -> String {
    "paint".into()
}

/// One stroke, exactly the JSON of `octex paint` scripts (`views[].strokes[]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stroke {
    /// The channel painted.
    #[serde(default = "default_channel")]
    pub channel: String,
    /// Brush colour (display values 0..1), or the value for scalar channels.
    #[serde(default = "default_color")]
    pub color: Color,
    /// Radius in pixels.
    #[serde(default = "default_radius")]
    pub radius: f32,
    /// Falloff hardness, 0 (soft) to 1 (hard edge).
    #[serde(default = "default_hardness")]
    pub hardness: f32,
    /// Opacity 0..1.
    #[serde(default = "default_one")]
    pub opacity: f32,
    /// Dab spacing as a fraction of the radius.
    #[serde(default = "default_spacing")]
    pub spacing: f32,
    /// `paint` or `erase`.
    #[serde(default = "default_mode")]
    pub mode: String,
    /// `[x, y]` or `[x, y, pressure]` in pixels from the top-left corner.
    pub points: Vec<Vec<f32>>,
}

/// Paint settings, exactly the JSON of `octex paint` scripts (`settings`); a field left out
/// keeps the octex's own value.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    /// Deepest level paint may create.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_depth: Option<u8>,
    /// Node budget.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_nodes: Option<usize>,
    /// Recolour existing nodes only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frozen: Option<bool>,
    /// Samples whose normals differ by more than this are kept apart.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal_threshold_deg: Option<f32>,
}

/// The most points one stroke may have (a bound on the work one message can ask for).
pub const MAX_STROKE_POINTS: usize = 100_000;

impl Stroke {
    /// Checks the ranges the engine relies on; the message names the field.
    pub fn validate(&self, cam: &Camera) -> Result<(), String> {
        if self.points.is_empty() {
            return Err("stroke.points: empty".into());
        }
        if self.points.len() > MAX_STROKE_POINTS {
            return Err(format!("stroke.points: more than {MAX_STROKE_POINTS} points"));
        }
        for (i, p) in self.points.iter().enumerate() {
            if !(p.len() == 2 || p.len() == 3) || p.iter().any(|v| !v.is_finite()) {
                return Err(format!("stroke.points[{i}]: expected [x, y] or [x, y, pressure]"));
            }
        }
        let ok = |v: f32, lo: f32, hi: f32| v.is_finite() && v >= lo && v <= hi;
        if !ok(self.radius, 0.01, 4096.0) {
            return Err("stroke.radius: must be in 0.01..4096".into());
        }
        if !ok(self.hardness, 0.0, 1.0) {
            return Err("stroke.hardness: must be in 0..1".into());
        }
        if !ok(self.opacity, 0.0, 1.0) {
            return Err("stroke.opacity: must be in 0..1".into());
        }
        if !ok(self.spacing, 0.01, 10.0) {
            return Err("stroke.spacing: must be in 0.01..10".into());
        }
        if self.mode != "paint" && self.mode != "erase" {
            return Err("stroke.mode: must be \"paint\" or \"erase\"".into());
        }
        let finite = match self.color {
            Color::Scalar(v) => v.is_finite(),
            Color::Rgb(c) => c.iter().all(|v| v.is_finite()),
            Color::Rgba(c) => c.iter().all(|v| v.is_finite()),
        };
        if !finite {
            return Err("stroke.color: not finite".into());
        }
        if cam.width == 0 || cam.height == 0 || cam.width > 16384 || cam.height > 16384 {
            return Err("camera.width/height: must be in 1..16384".into());
        }
        if !ok(cam.fov_y, 0.1, 179.0) {
            return Err("camera.fov_y: must be in 0.1..179 degrees".into());
        }
        let all = cam.eye.iter().chain(&cam.target).chain(&cam.up);
        if all.into_iter().any(|v| !v.is_finite()) {
            return Err("camera: eye/target/up not finite".into());
        }
        Ok(())
    }
}

/// A channel as the page sees it.
#[derive(Debug, Clone, Serialize)]
pub struct ChannelInfo {
    /// Channel name.
    pub name: String,
    /// `color` (RGB/RGBA) or `scalar`.
    pub kind: &'static str,
    /// The base value.
    pub default: [f32; 4],
}

/// The reference surface, ready to send to the GPU.
#[derive(Debug, Clone, Default)]
pub struct MeshBuffers {
    /// xyz per vertex.
    pub positions: Vec<f32>,
    /// xyz per vertex.
    pub normals: Vec<f32>,
    /// Three per triangle.
    pub indices: Vec<u32>,
}

/// Node contents written into the GPU pool by an engine.
pub trait NodeSink {
    /// Sets the child slot of `octant` (bit 0: x ≥ centre, bit 1: y, bit 2: z).
    fn child(&mut self, octant: usize, child_slot: u32);
    /// Adds one sample: its normal tag and one value per channel.
    /// Samples past the pool's per-node capacity are dropped (the first ones are kept).
    fn sample(&mut self, normal: Option<[f32; 3]>, values: &[[f32; 4]]);
}

/// Which nodes a change touched.
#[derive(Debug, Clone, PartialEq)]
pub enum Changed {
    /// These slots (and their parents) may differ; other slots are as they were.
    Nodes(Vec<u32>),
    /// Anything may differ: rewrite every slot.
    All,
}

/// What one stroke did.
#[derive(Debug, Clone)]
pub struct Applied {
    /// Slots to rewrite.
    pub changed: Changed,
    /// Nodes created.
    pub added: usize,
    /// Nodes removed by pruning.
    pub removed: usize,
    /// A warning for the user (node limit reached ...).
    pub warning: Option<String>,
    /// Time spent in the paint engine itself, milliseconds (the rest of `apply_stroke` is
    /// finding the changed slots).
    pub paint_ms: f64,
}

/// Size figures for the status bar.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct EngineStats {
    /// Live nodes.
    pub nodes: usize,
    /// Leaves.
    pub leaves: usize,
    /// Bytes held by the tree.
    pub memory_bytes: usize,
    /// Deepest level present.
    pub max_depth: u8,
}

/// A copy of a document's octex taken at one moment, to be written while painting goes on.
pub trait Snapshot: Send {
    /// Writes the copy to `path` atomically.
    ///
    /// # Errors
    /// A message naming the file.
    fn save(&self, path: &Path) -> Result<(), String>;
}

/// A paintable document: a model and its octex, with undo.
pub trait Engine: Send {
    /// The reference surface.
    fn mesh(&self) -> &MeshBuffers;
    /// The octex channels.
    fn channels(&self) -> Vec<ChannelInfo>;
    /// The root cell as (min corner, edge length); the cell is a cube.
    fn root_cell(&self) -> ([f32; 3], f32);
    /// One more than the largest node slot in use (slot 0 is the root).
    fn slot_count(&self) -> u32;
    /// Writes node `slot` into `sink`; returns false if the slot holds no node.
    fn write_node(&self, slot: u32, sink: &mut dyn NodeSink) -> bool;
    /// Applies one stroke seen from `camera`.
    ///
    /// # Errors
    /// A message for the user when the stroke or settings are invalid.
    fn apply_stroke(&mut self, camera: &Camera, stroke: &Stroke, settings: &Settings) -> Result<Applied, String>;
    /// Gets ready for strokes seen from `camera` (the view the user stopped at), in idle
    /// time.
    ///
    /// # Errors
    /// A message for the user when the camera is invalid.
    fn prepare_view(&mut self, camera: &Camera) -> Result<(), String>;
    /// Undoes the last stroke; `None` when there is nothing to undo.
    fn undo(&mut self) -> Option<Changed>;
    /// Redoes the last undone stroke; `None` when there is nothing to redo.
    fn redo(&mut self) -> Option<Changed>;
    /// The octex's own limits and normal threshold (what a stroke without settings uses).
    fn settings(&self) -> Settings;
    /// Work that can wait until the change has been sent (caches for the next stroke,
    /// statistics). Called after every change.
    fn idle(&mut self) {}
    /// (can undo, can redo).
    fn history(&self) -> (bool, bool);
    /// Writes the octex to `path` atomically.
    ///
    /// # Errors
    /// A message naming the file.
    fn save(&self, path: &Path) -> Result<(), String>;
    /// The octex as it is now, cheaply (shared with the undo journal's next copy), to be
    /// saved on another thread without holding the document.
    fn snapshot(&mut self) -> Box<dyn Snapshot>;
    /// Size figures.
    fn stats(&self) -> EngineStats;
    /// Looks up `channel` at `p` (with `normal` for tagged samples).
    fn sample(&self, p: [f32; 3], normal: Option<[f32; 3]>, channel: usize) -> [f32; 4];
}
