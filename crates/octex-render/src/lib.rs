//! # octex-render: a software renderer for octex textures, and the 2D UV baseline
//!
//! A tiled, multi-threaded rasterizer with a perspective [`Camera`], perspective-correct
//! interpolation, stratified supersampling (4 samples per pixel by default) and physically
//! based shading: the glTF metallic-roughness BRDF ([`brdf`]: GGX, Smith, Schlick) under a
//! key light and a uniform environment, with bump mapping. The only texture-specific part is
//! the [`Texturing`] a render is given:
//! - [`OctexTexturing`]: filtered octex lookups at the reference position, with the model-space
//!   footprint of the sample and the reference normal (channels `base_color` or `diffuse`,
//!   `roughness`, `metallic`, `height` or `bump`, `specular`);
//! - [`UvTextures`]: the classic baseline, trilinear mipmapped 2D textures;
//! - [`BaseColor`]: the materials' colours; [`CellView`]: octex leaf cells (paper figure 7).
//!
//! Models are drawn posed and looked up in their reference pose: [`deform()`] bends or
//! twists the posed copy, [`subdivide()`] refines both together.
//!
//! ```
//! use octex_render::{render, BaseColor, Camera, RenderMesh, RenderOptions};
//! let mesh = octex::mesh::bezier::teapot(3);
//! let rm = RenderMesh::from_mesh(&mesh).unwrap();
//! let cam = octex_render::camera::frame_bounds(&rm.bounds(), 64, 48);
//! let (frame, stats) = render(&rm, &cam, &BaseColor::new(&mesh.materials), &RenderOptions::default()).unwrap();
//! assert!(stats.samples > 0 && frame.coverage.iter().any(|&c| c == 1.0));
//! ```

pub mod brdf;
mod brdf_tables;
pub mod camera;
pub mod deform;
pub mod image;
pub mod octex_tex;
pub mod raster;
pub mod scene;
pub mod shade;
pub mod subdivide;
pub mod texturing;

pub use brdf::MetallicRoughness;
pub use camera::Camera;
pub use deform::{deform, Axis, DeformKind, Deformer};
pub use image::Frame;
pub use octex_tex::{CellView, OctexTexturing};
pub use raster::{render, RenderOptions, RenderStats};
pub use scene::RenderMesh;
pub use shade::{ShadeInputs, SurfaceSample, TextureCursor, Texturing};
pub use subdivide::{subdivide, Scheme};
pub use texturing::{BaseColor, UvTextures};
