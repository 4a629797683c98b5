//! # octex: octree textures for models with no UV parameterization
//!
//! An *octex* stores a model's texture in 3D, in a sparse adaptive octree around the model's
//! reference pose (DeBry, Gibbs, Petty and Robins, *Painting and Rendering Textures on
//! Unparameterized Models*, SIGGRAPH 2002). The texture coordinate of a surface point is its
//! undeformed model-space position, so there are no seams, no stretching and no unwrapping;
//! detail exists only where paint (or a baked texture) put it.
//!
//! The main types, re-exported here:
//! - [`Mesh`]: the reference surface, loaded from OBJ, PLY, STL, OFF or glTF, or built in.
//! - [`Surface`]: a mesh with its bounding-volume hierarchy, for cell/surface queries.
//! - [`Octex`]: the editable tree, with named, typed channels.
//! - [`PackedOctex`]: its compact read-only form, for rendering and lookups.
//! - [`export()`]: an octex baked into UV-textured glTF, OBJ or vertex-coloured files.
//!
//! ```
//! use octex::{mesh, ChannelDesc, Octex, Surface};
//! let mesh = mesh::builtin("sphere").unwrap();
//! let surface = Surface::new(&mesh);
//! let tex = Octex::new(&surface, vec![ChannelDesc::color("diffuse", [1.0, 0.5, 0.25])]).unwrap();
//! let c = tex.get_value(glam::Vec3::new(0.0, 0.0, 1.0), None, 0);
//! assert!((c[1] - 0.5).abs() < 0.01);
//! ```

pub mod bake;
pub mod error;
pub mod export;
pub mod geom;
pub mod info;
pub mod io;
pub mod memory;
pub mod mesh;
pub mod packed;
pub mod paint;
pub mod sample;
pub mod surface;
pub mod texture;
pub mod tree;

pub use error::{Error, Result};
pub use export::{export, ExportOptions, ExportReport, UvSource};
pub use geom::Aabb;
pub use info::info_json;
pub use mesh::{Bvh, RayHit};
pub use mesh::{Material, Mesh};
pub use packed::{Accessor, PackedMemory, PackedOctex};
pub use sample::Footprints;
pub use surface::Surface;
pub use texture::Texture2D;
pub use tree::{
    ChannelDesc, ChannelSpecError, ChannelType, CompactPolicy, Filter, Limits, NodeId, Octex, RootCube, Stats, Value,
};
