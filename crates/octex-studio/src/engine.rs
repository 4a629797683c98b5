//! What the server needs from a paintable document, as a trait.
//!
//! The server, the GPU pool and the protocol talk to an [`Engine`]; the implementation that
//! wraps the core (`octex::Octex` + the paint engine) lives in `core_engine.rs`. Keeping the
//! seam narrow lets the server be tested on its own (tests wrap an engine to slow its saves or
//! make it panic) and keeps the protocol independent of the tree's internals.
//!
//! Cameras, strokes and settings are the core's types, so the page sends exactly the JSON of
//! `octex paint` scripts: `width`/`height` are the canvas size in CSS pixels, stroke points
//! CSS pixels from the canvas's top-left corner.

use std::path::Path;
use std::sync::Arc;

use serde::Serialize;

pub use octex::paint::{Brush, Camera, Mirror, Settings, Stroke, StrokePoint};

/// The most points one message may carry (a bound on the work one message can ask for).
pub const MAX_STROKE_POINTS: usize = 100_000;

/// The largest brush radius the studio accepts, in CSS pixels.
pub const MAX_RADIUS_PX: f32 = 4096.0;

/// Checks the bounds the studio adds to the core's own checks; the message names the field.
///
/// # Errors
/// A message naming the field: too many points, a radius over [`MAX_RADIUS_PX`], a camera of
/// an unreasonable field of view.
pub fn check_stroke(brush: &Brush, points: usize, camera: &Camera) -> Result<(), String> {
    if points > MAX_STROKE_POINTS {
        return Err(format!("stroke.points: more than {MAX_STROKE_POINTS} points"));
    }
    if !(brush.radius > 0.0 && brush.radius <= MAX_RADIUS_PX) {
        return Err(format!("stroke.radius: must be in 0..{MAX_RADIUS_PX} pixels"));
    }
    if !(camera.fov_y >= 0.1 && camera.fov_y <= 179.0) {
        return Err("camera.fov_y: must be in 0.1..179 degrees".into());
    }
    camera.validate().map_err(|e| e.to_string())?;
    brush.validate().map_err(|e| format!("stroke.{}", strip(&e.to_string())))?;
    Ok(())
}

/// The core's "invalid parameter: " prefix off a message.
pub(crate) fn strip(m: &str) -> &str {
    m.strip_prefix("invalid parameter: ").unwrap_or(m)
}

/// `text` with its control characters (line breaks, tabs, escapes) written as Rust escapes:
/// a message for the page (a file name, a quoted field) stays one line.
pub(crate) fn one_line(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// A channel as the page sees it.
#[derive(Debug, Clone, Serialize)]
pub struct ChannelInfo {
    /// Channel name.
    pub name: String,
    /// `color` (RGB/RGBA) or `scalar`.
    pub kind: &'static str,
    /// The storage type (`rgb8`, `rgba8`, `rgb16f`, `rgba16f`, `f32`).
    #[serde(rename = "type")]
    pub ty: String,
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
    /// Adds one sample: its normal tag and one value per channel (the primary sample first).
    fn sample(&mut self, normal: Option<[f32; 3]>, values: &[[f32; 4]]);
    /// The node's filtered sample (the 3D MIP level), one value per channel, and whether all
    /// its potential children exist (then a point in a missing octant is off the surface
    /// and takes the filtered value, as the core's lookups do).
    fn filtered(&mut self, values: &[[f32; 4]], all_children: bool);
    /// Adds one side record of a parent at a thin part: the filtered sample of the surface
    /// facing `normal` (`None`: of the untagged samples), one value per channel. A filtered
    /// lookup whose normal faces a side reads its record instead of the filtered sample
    /// (`octex::Octex::get_filtered`). Nodes without side records never call it.
    fn side(&mut self, normal: Option<[f32; 3]>, values: &[[f32; 4]]) {
        let _ = (normal, values);
    }
}

/// Which nodes a change touched.
#[derive(Debug, Clone, PartialEq)]
pub enum Changed {
    /// These slots (and their parents) may differ; other slots are as they were.
    Nodes(Vec<u32>),
    /// Anything may differ: rewrite every slot.
    All,
}

/// What one piece of a stroke did.
#[derive(Debug, Clone)]
pub struct Applied {
    /// Slots to rewrite.
    pub changed: Changed,
    /// Nodes created.
    pub added: usize,
    /// Nodes removed by pruning.
    pub removed: usize,
    /// Pixels that took paint.
    pub pixels: usize,
    /// The stroke ended as an undo step (only for the last piece: a stroke that painted
    /// nothing is none).
    pub recorded: bool,
    /// A warning for the user (node limit reached ...).
    pub warning: Option<String>,
    /// Time spent in the paint engine itself, milliseconds (the rest is finding the changed
    /// slots).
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
    /// Bytes held by the undo and redo steps (what they do not share with the tree).
    pub undo_bytes: usize,
    /// Undo and redo steps held.
    pub undo_steps: usize,
}

/// A copy of a document's octex taken at one moment, to be written while painting goes on.
pub trait Snapshot: Send + Sync {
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
    /// The model's bounding box (min, max).
    fn bounds(&self) -> ([f32; 3], [f32; 3]);
    /// One more than the largest node slot in use (slot 0 is the root).
    fn slot_count(&self) -> u32;
    /// Depth of the node in `slot` (meaningful for live slots).
    fn depth(&self, slot: u32) -> u8;
    /// Writes node `slot` into `sink`; returns false if the slot holds no node.
    fn write_node(&self, slot: u32, sink: &mut dyn NodeSink) -> bool;
    /// Whether `slot` holds a node ([`Engine::write_node`]'s answer, without writing it:
    /// the GPU pool asks for every slot a change touched).
    fn is_live(&self, slot: u32) -> bool {
        struct Nothing;
        impl NodeSink for Nothing {
            fn child(&mut self, _: usize, _: u32) {}
            fn sample(&mut self, _: Option<[f32; 3]>, _: &[[f32; 4]]) {}
            fn filtered(&mut self, _: &[[f32; 4]], _: bool) {}
        }
        self.write_node(slot, &mut Nothing)
    }
    /// Starts a live stroke of `brush` seen from `camera` (mirrored by `mirror`).
    ///
    /// # Errors
    /// A message for the user when the stroke, camera or settings are invalid.
    fn begin_stroke(
        &mut self,
        camera: &Camera,
        brush: &Brush,
        mirror: Option<Mirror>,
        settings: &Settings,
    ) -> Result<(), String>;
    /// Paints the next piece of the live stroke (the last one with `finish`, which ends it
    /// as one undo step unless it painted nothing).
    ///
    /// # Errors
    /// A message for the user; the stroke is cancelled then.
    fn extend_stroke(&mut self, points: &[StrokePoint], finish: bool) -> Result<Applied, String>;
    /// Abandons the live stroke (or a stroke a panic interrupted), restoring the tree before
    /// it; `None` when none was open.
    fn cancel_stroke(&mut self) -> Option<Changed>;
    /// Whether a stroke is open.
    fn stroke_open(&self) -> bool;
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
    /// Adds a channel (`NAME:TYPE[=DEFAULT]`). Clears the undo history (the journal's trees
    /// have the old channels).
    ///
    /// # Errors
    /// A message naming the spec's problem.
    fn add_channel(&mut self, spec: &str) -> Result<(), String>;
    /// Whether the model has a UV texture to start from ([`Engine::bake`]).
    fn can_bake(&self) -> bool {
        false
    }
    /// Replaces the octex by one baked from the model's UV texture (the `octex bake` engine).
    /// Clears the undo history.
    ///
    /// # Errors
    /// A message when the model has no texture or the bake fails.
    fn bake(&mut self) -> Result<(), String> {
        Err("this model has no texture to bake".into())
    }
    /// The octex's own limits and normal threshold (what a stroke without settings uses).
    fn settings(&self) -> Settings;
    /// Work that can wait until the change has been sent (caches for the next stroke,
    /// statistics). Called after every change.
    fn idle(&mut self) {}
    /// Idle-time work that changes the tree's slots but no lookup (a background layout
    /// compaction put in place): what to send the pages, `None` when nothing changed. Never
    /// changes anything while a stroke is open.
    fn poll(&mut self) -> Option<Changed> {
        None
    }
    /// True while [`Engine::poll`] has work coming (so the painter polls soon).
    fn poll_pending(&self) -> bool {
        false
    }
    /// (can undo, can redo).
    fn history(&self) -> (bool, bool);
    /// Writes the octex to `path` atomically.
    ///
    /// # Errors
    /// A message naming the file.
    fn save(&self, path: &Path) -> Result<(), String>;
    /// The octex as of the last complete change, cheaply (shared with the undo journal's next
    /// copy), to be saved on another thread without holding the document; while a stroke is
    /// open, the tree before it.
    fn snapshot(&mut self) -> Arc<dyn Snapshot>;
    /// Size figures.
    fn stats(&self) -> EngineStats;
    /// Looks up `channel` at `p` (with `normal` for tagged samples).
    fn sample(&self, p: [f32; 3], normal: Option<[f32; 3]>, channel: usize) -> [f32; 4];
}
