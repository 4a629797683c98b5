//! Vertex animation from glTF: morph targets, skins, the node hierarchy and animation
//! channels.

/// The animation data of a glTF mesh.
#[derive(Debug, Clone, Default)]
pub struct Animation {}
