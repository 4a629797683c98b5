//! `octex.Camera`, `octex.Stroke` and `octex.PaintReport`: the camera and stroke objects of
//! paint scripts. Both are built through the core's JSON forms, so their defaults, checks
//! and messages are those of `octex paint --script`.

use numpy::PyArrayMethods;
use pyo3::prelude::*;
use serde_json::{Map, Value};

use crate::arrays::{readonly_rows, slice};
use crate::errors::{param, IntoPy};
use crate::mesh::Mesh;

/// Deserializes one of the core's script objects, with the script's error wording.
fn from_json<T: serde::de::DeserializeOwned>(what: &str, obj: Map<String, Value>) -> PyResult<T> {
    serde_json::from_value(Value::Object(obj)).map_err(|e| param(format!("{what}: {e}")))
}

fn num(x: f64) -> Value {
    serde_json::Number::from_f64(x).map(Value::Number).unwrap_or(Value::Null)
}

/// A perspective pinhole camera looking from ``eye`` at ``target`` (model space), the
/// camera of paint scripts and ``octex render --camera``. Unset arguments take the script
/// defaults: target the origin, up +y, ``fov_y`` 40 degrees, 1024 x 768, ``near`` 0.01.
/// Screen coordinates are pixels from the top-left corner.
///
/// Raises ``ParameterError`` naming the field for an unusable camera.
#[pyclass(module = "octex", frozen)]
#[derive(Clone)]
pub struct Camera {
    pub(crate) camera: octex::paint::Camera,
}

#[pymethods]
impl Camera {
    #[new]
    #[pyo3(signature = (eye, target=None, up=None, fov_y=None, width=None, height=None, near=None))]
    fn new(
        eye: [f32; 3],
        target: Option<[f32; 3]>,
        up: Option<[f32; 3]>,
        fov_y: Option<f64>,
        width: Option<u32>,
        height: Option<u32>,
        near: Option<f64>,
    ) -> PyResult<Camera> {
        let mut o = Map::new();
        let v3 = |v: [f32; 3]| Value::Array(v.iter().map(|&x| num(x as f64)).collect());
        o.insert("eye".into(), v3(eye));
        if let Some(t) = target {
            o.insert("target".into(), v3(t));
        }
        if let Some(u) = up {
            o.insert("up".into(), v3(u));
        }
        if let Some(f) = fov_y {
            o.insert("fov_y".into(), num(f));
        }
        if let Some(w) = width {
            o.insert("width".into(), w.into());
        }
        if let Some(h) = height {
            o.insert("height".into(), h.into());
        }
        if let Some(n) = near {
            o.insert("near".into(), num(n));
        }
        let camera: octex::paint::Camera = from_json("camera", o)?;
        camera.validate().py_err()?;
        Ok(Camera { camera })
    }

    /// The camera ``octex render`` uses when given none: a three-quarter view that frames
    /// the whole mesh.
    #[staticmethod]
    #[pyo3(signature = (mesh, width=1024, height=768))]
    fn frame(mesh: &Mesh, width: u32, height: u32) -> PyResult<Camera> {
        let camera = octex_render::camera::frame_bounds(&mesh.mesh.bounds(), width, height);
        camera.validate().py_err()?;
        Ok(Camera { camera })
    }

    /// Eye position.
    #[getter]
    fn eye(&self) -> (f32, f32, f32) {
        self.camera.eye.into()
    }
    /// The point looked at.
    #[getter]
    fn target(&self) -> (f32, f32, f32) {
        self.camera.target.into()
    }
    /// Up direction.
    #[getter]
    fn up(&self) -> (f32, f32, f32) {
        self.camera.up.into()
    }
    /// Vertical field of view, degrees.
    #[getter]
    fn fov_y(&self) -> f32 {
        self.camera.fov_y
    }
    /// Image width, pixels.
    #[getter]
    fn width(&self) -> u32 {
        self.camera.width
    }
    /// Image height, pixels.
    #[getter]
    fn height(&self) -> u32 {
        self.camera.height
    }
    /// Near plane distance.
    #[getter]
    fn near(&self) -> f32 {
        self.camera.near
    }

    /// The camera's JSON object, as paint scripts and ``octex render --camera`` read it.
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.camera).map_err(|e| param(e.to_string()))
    }

    fn __repr__(&self) -> String {
        let c = &self.camera;
        format!(
            "Camera(eye={:?}, target={:?}, up={:?}, fov_y={}, width={}, height={}, near={})",
            c.eye.to_array(),
            c.target.to_array(),
            c.up.to_array(),
            c.fov_y,
            c.width,
            c.height,
            c.near
        )
    }
}

/// A brush dragged along screen points, as a paint script's stroke.
///
/// ``points`` is an (N, 2) array of pixel positions from the top-left corner, or (N, 3) with
/// pen pressure (0..1, scales radius and opacity). ``color`` is (r, g, b), (r, g, b, a) or one
/// number for scalar channels. Unset arguments take the script defaults: channel
/// ``"diffuse"``, red, radius 12 px, hardness 0.8, opacity 1, spacing 0.25, mode
/// ``"paint"`` (or ``"erase"``).
///
/// Raises ``ParameterError`` naming the field for a bad value.
#[pyclass(module = "octex", frozen)]
#[derive(Clone)]
pub struct Stroke {
    pub(crate) stroke: octex::paint::Stroke,
}

#[pymethods]
impl Stroke {
    #[new]
    #[pyo3(signature = (points, color=None, radius=None, hardness=None, opacity=None, channel=None, mode=None, spacing=None))]
    fn new(
        points: &Bound<'_, PyAny>,
        color: Option<&Bound<'_, PyAny>>,
        radius: Option<f64>,
        hardness: Option<f64>,
        opacity: Option<f64>,
        channel: Option<String>,
        mode: Option<String>,
        spacing: Option<f64>,
    ) -> PyResult<Stroke> {
        let np = points.py().import("numpy")?;
        let a = np.call_method1("ascontiguousarray", (points, "float32"))?;
        let shape: Vec<usize> = a.getattr("shape")?.extract()?;
        if shape.len() != 2 || !(shape[1] == 2 || shape[1] == 3) {
            return Err(param(format!("points: expected an array of shape (N, 2) or (N, 3), got shape {shape:?}")));
        }
        let arr = a.cast_into::<numpy::PyArray2<f32>>()?.readonly();
        let flat = slice(&arr)?;
        let pts: Vec<Value> =
            flat.chunks_exact(shape[1]).map(|c| Value::Array(c.iter().map(|&x| num(x as f64)).collect())).collect();
        let mut o = Map::new();
        o.insert("points".into(), Value::Array(pts));
        if let Some(c) = color {
            let v = if let Ok(x) = c.extract::<f64>() {
                num(x)
            } else {
                let v: Vec<f64> =
                    c.extract().map_err(|_| param("color: expected a number, (r, g, b) or (r, g, b, a)"))?;
                Value::Array(v.into_iter().map(num).collect())
            };
            o.insert("color".into(), v);
        }
        for (k, v) in [("radius", radius), ("hardness", hardness), ("opacity", opacity), ("spacing", spacing)] {
            if let Some(v) = v {
                o.insert(k.into(), num(v));
            }
        }
        if let Some(c) = channel {
            o.insert("channel".into(), c.into());
        }
        if let Some(m) = mode {
            o.insert("mode".into(), m.into());
        }
        let stroke: octex::paint::Stroke = from_json("stroke", o)?;
        stroke.validate().py_err()?;
        Ok(Stroke { stroke })
    }

    /// The points, float32 (N, 3): x, y (pixels) and pressure.
    #[getter]
    fn points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let flat: Vec<f32> = self.stroke.points.iter().flat_map(|p| [p.x, p.y, p.pressure]).collect();
        readonly_rows(py, flat, 3)
    }
    /// The channel painted.
    #[getter]
    fn channel(&self) -> &str {
        &self.stroke.brush.channel
    }
    /// Brush radius, pixels.
    #[getter]
    fn radius(&self) -> f32 {
        self.stroke.brush.radius
    }
    /// Edge hardness, 0..1.
    #[getter]
    fn hardness(&self) -> f32 {
        self.stroke.brush.hardness
    }
    /// Peak opacity, 0..1.
    #[getter]
    fn opacity(&self) -> f32 {
        self.stroke.brush.opacity
    }
    /// Dab spacing, in radii.
    #[getter]
    fn spacing(&self) -> f32 {
        self.stroke.brush.spacing
    }
    /// ``"paint"`` or ``"erase"``.
    #[getter]
    fn mode(&self) -> PyResult<String> {
        self.json_field("mode")
    }
    /// The colour: a float for scalar channels, else a tuple of 3 or 4 floats.
    #[getter]
    fn color<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        use octex::paint::BrushColor;
        Ok(match self.stroke.brush.color {
            BrushColor::Scalar(v) => v.into_pyobject(py)?.into_any(),
            BrushColor::Rgb(c) => pyo3::types::PyTuple::new(py, c)?.into_any(),
            BrushColor::Rgba(c) => pyo3::types::PyTuple::new(py, c)?.into_any(),
        })
    }

    /// The stroke's JSON object, as paint scripts hold it.
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.stroke).map_err(|e| param(e.to_string()))
    }

    fn __repr__(&self) -> PyResult<String> {
        Ok(format!(
            "Stroke(points={}, channel={:?}, radius={}, mode={:?})",
            self.stroke.points.len(),
            self.stroke.brush.channel,
            self.stroke.brush.radius,
            self.json_field("mode")?
        ))
    }
}

impl Stroke {
    fn json_field(&self, k: &str) -> PyResult<String> {
        let v = serde_json::to_value(&self.stroke).map_err(|e| param(e.to_string()))?;
        Ok(v[k].as_str().unwrap_or_default().to_string())
    }
}

/// What a call to ``Octex.paint`` or ``Octex.paint_script`` did (the numbers ``octex
/// paint`` prints).
#[pyclass(module = "octex", frozen, get_all)]
pub struct PaintReport {
    /// Strokes applied.
    pub strokes: usize,
    /// Nodes created.
    pub nodes_added: usize,
    /// Nodes pruned.
    pub nodes_removed: usize,
    /// Nodes in the tree now.
    pub nodes: usize,
    /// Pixels that received paint.
    pub pixels_painted: usize,
    /// The node limit stopped refinement somewhere.
    pub limit_hit: bool,
    /// The depth limit stopped refinement somewhere.
    pub depth_limited: bool,
    /// The tree was frozen and paint wanted new nodes.
    pub frozen_blocked: bool,
    /// Wall-clock seconds spent painting.
    pub seconds: f64,
}

#[pymethods]
impl PaintReport {
    fn __repr__(&self) -> String {
        format!(
            "PaintReport(strokes={}, nodes_added={}, nodes_removed={}, nodes={}, pixels_painted={}, limit_hit={}, depth_limited={}, frozen_blocked={}, seconds={:.4})",
            self.strokes,
            self.nodes_added,
            self.nodes_removed,
            self.nodes,
            self.pixels_painted,
            self.limit_hit,
            self.depth_limited,
            self.frozen_blocked,
            self.seconds
        )
    }
}

impl PaintReport {
    pub(crate) fn new(r: &octex::paint::StrokeReport, strokes: usize, nodes: usize, seconds: f64) -> PaintReport {
        PaintReport {
            strokes,
            nodes_added: r.nodes_added,
            nodes_removed: r.nodes_removed,
            nodes,
            pixels_painted: r.pixels_painted,
            limit_hit: r.limit_hit,
            depth_limited: r.depth_limited,
            frozen_blocked: r.frozen_blocked,
            seconds,
        }
    }
}

/// Paint settings from keyword arguments, through the script's `settings` JSON.
pub(crate) fn settings(
    max_depth: Option<u32>,
    max_nodes: Option<u64>,
    frozen: Option<bool>,
    normal_threshold_deg: Option<f64>,
    prune_epsilon: Option<f64>,
    prune_epsilon_per_depth: Option<f64>,
) -> PyResult<octex::paint::Settings> {
    let mut o = Map::new();
    if let Some(d) = max_depth {
        o.insert("max_depth".into(), d.into());
    }
    if let Some(n) = max_nodes {
        o.insert("max_nodes".into(), n.into());
    }
    if let Some(f) = frozen {
        o.insert("frozen".into(), f.into());
    }
    for (k, v) in [
        ("normal_threshold_deg", normal_threshold_deg),
        ("prune_epsilon", prune_epsilon),
        ("prune_epsilon_per_depth", prune_epsilon_per_depth),
    ] {
        if let Some(v) = v {
            o.insert(k.into(), num(v));
        }
    }
    let s: octex::paint::Settings = from_json("settings", o)?;
    s.validate().py_err()?;
    Ok(s)
}
