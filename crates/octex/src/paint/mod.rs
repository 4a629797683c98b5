//! Painting into an octex (paper sections 4 and 5).
//!
//! The pipeline of one stroke: a [`Camera`] looks at the reference mesh; the stroke's dabs
//! give a per-pixel coverage; the mesh is rasterized into a depth buffer only where the stroke
//! lies; each painted pixel is unprojected back to a model-space point and normal; the tree
//! is refined top-down where the paint varies, down to about a pixel on screen, and the paint
//! is composited into the samples facing the surface normal.

pub mod apply;
pub mod brush;
pub mod camera;
pub mod raster;
pub mod script;
pub mod session;
pub mod stroke;
pub mod undo;

pub use apply::{apply_stroke, apply_stroke_with, Scratch, Settings, StrokeReport, StrokeTimings};
pub use brush::{Brush, BrushColor, BrushMode};
pub use camera::Camera;
pub use raster::{DepthBuffer, ProjectedSurface, ScreenRect};
pub use script::{Script, View};
pub use session::Session;
pub use stroke::{Coverage, Dab, Stroke, StrokePoint};
pub use undo::Journal;
