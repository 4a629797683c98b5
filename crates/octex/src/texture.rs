//! Classic 2D textures (the UV baseline): RGBA8 texels with a MIP chain, bilinear and
//! trilinear lookups.

/// A 2D RGBA8 texture with its MIP chain. (Placeholder, filled in by the mesh work.)
#[derive(Debug, Clone)]
pub struct Texture2D {
    /// Width of level 0.
    pub width: u32,
    /// Height of level 0.
    pub height: u32,
}
