//! The octree texture (stub while the tree lands).
