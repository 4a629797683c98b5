//! A bounding-volume hierarchy over a mesh's triangles.

/// A BVH over triangles.
#[derive(Debug, Clone, Default)]
pub struct Bvh {}

/// A ray hit.
#[derive(Debug, Clone, Copy)]
pub struct RayHit {}
