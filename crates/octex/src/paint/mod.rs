//! Painting into an octex (paper sections 4 and 5).
//!
//! The pipeline of one stroke ([`apply_stroke`]): a [`Camera`] looks at the reference mesh;
//! the stroke's dabs give a per-pixel [`Coverage`] (the maximum over the stroke's dabs, so one
//! stroke never stacks beyond its opacity); the mesh is rasterized into a [`DepthBuffer`] only
//! over the stroke's rectangle; each visible, front-facing pixel is unprojected back to a
//! model-space point (the paper's z-buffer method) with its triangle's normal; the tree is
//! refined top-down where the paint varies, down to about a pixel on screen, and the paint is
//! composited into the samples facing the surface normal (thin parts keep both sides apart);
//! then the stroke's nodes are pruned and the filtered (MIP) samples refreshed.
//!
//! # The facade: [`Session`]
//!
//! The CLI (`octex paint`), the studio and the bindings drive the engine through one type:
//!
//! ```text
//! Session::new(octex: Octex, surface: Surface) -> Session
//! session.apply_stroke(&Camera, &Stroke, &Settings) -> Result<StrokeReport>   // undoable
//! session.begin_stroke(&Camera, &Brush, Option<Mirror>, &Settings)   // a live stroke...
//! session.extend_stroke(&[StrokePoint]) -> Result<StrokeReport>       // ...painted per piece
//! session.end_stroke(&[StrokePoint]) -> Result<StrokeReport>          // one undo step
//! session.cancel_stroke() -> Option<Aabb> // back to the tree before it (also after a panic)
//! session.undo() -> Option<Aabb>          // the model-space region that changed
//! session.redo() -> Option<Aabb>
//! session.can_undo() / can_redo()
//! session.prepare()                       // idle time: take the next undo snapshot now
//! session.snapshot() -> Arc<Octex>        // that copy, shared: save it on another thread
//! session.prepare_view(&Camera)           // idle time: project for the view the user stopped at
//! session.set_background_compaction(true) // a due compaction leaves the stroke call...
//! session.poll_compaction() -> bool       // ...idle time: put it in place (true: changed everywhere)
//! session.generation() -> u64             // bumped by every change
//! session.changes_since(g) -> Option<Aabb>   // region to re-upload; None = everything
//! session.octex() / surface() / into_octex() / replace_octex(Octex)
//! ```
//!
//! [`StrokeReport`] says `nodes_added`, `nodes_removed`, `limit_hit` (node limit),
//! `depth_limited`, `frozen_blocked`, `pixels_painted`, `changed_nodes` (ids composited; some
//! may have been pruned since), `dirty` (model-space box of the changed cells) and per-phase
//! `timings`. A GPU view that packed the tree at generation `g` re-packs the cells overlapping
//! `changes_since(g)`. Scripts ([`Script`]) are the JSON of `octex paint`; the studio can send
//! a camera and a stroke in the same JSON and replay them bit for bit: the engine is
//! deterministic (no result depends on thread count or timing).

pub mod apply;
pub mod brush;
pub mod camera;
pub mod live;
mod morton;
pub mod raster;
pub mod script;
pub mod session;
pub mod stroke;
pub mod undo;
mod walk;

pub use apply::{
    apply_coverage_with, apply_stroke, apply_stroke_with, Scratch, Settings, StrokeReport, StrokeTimings,
    PAINT_BYTES_PER_PIXEL,
};
pub use brush::{Brush, BrushColor, BrushMode};
pub use camera::Camera;
pub use live::{Axis, Mirror, MirrorPlane};
pub use raster::{DepthBuffer, ProjectedSurface, ScreenRect};
pub use script::{Script, View};
pub use session::Session;
pub use stroke::{dab_work, stroke_work, Coverage, Dab, DabTrail, Stroke, StrokePoint, MAX_STROKE_WORK};
pub use undo::Journal;
