//! Bezier patch models (the Utah teapot); owned by the renderer work.
