//! `octex.Octex`: an octree texture, and the module functions that read one (render).

use std::path::PathBuf;
use std::sync::{Arc, OnceLock, RwLock, RwLockReadGuard, RwLockWriteGuard};
use std::time::Instant;

use numpy::PyArray1;
use numpy::PyArrayMethods;
use octex::paint::{Script, View};
use octex::{ChannelDesc, Footprints, PackedOctex};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{f32_rows, nrows, slice};
use crate::errors::{param, IntoPy};
use crate::mesh::Mesh;
use crate::paint::{settings, Camera, PaintReport, Stroke};

/// The state behind an `Octex` object: the editable tree, its packed (read-only) form made
/// on first lookup and dropped by every change, and the file it was last read or written.
pub(crate) struct State {
    pub(crate) tex: octex::Octex,
    packed: OnceLock<Arc<PackedOctex>>,
    file: Option<PathBuf>,
}

impl State {
    pub(crate) fn packed(&self) -> Arc<PackedOctex> {
        self.packed.get_or_init(|| Arc::new(self.tex.pack())).clone()
    }
}

/// An octree texture (an *octex*): named, typed channels stored in a sparse adaptive octree
/// around a mesh's reference pose.
///
/// Make one with ``Octex.new(mesh)``, ``Octex.load(path, mesh)`` or ``octex.bake(mesh)``.
/// Lookups (``sample``) may run from many threads at once; painting waits for them and they
/// for it. Heavy calls release the GIL.
#[pyclass(module = "octex", frozen)]
pub struct Octex {
    state: RwLock<State>,
}

impl Octex {
    pub(crate) fn wrap(tex: octex::Octex, file: Option<PathBuf>) -> Octex {
        Octex { state: RwLock::new(State { tex, packed: OnceLock::new(), file }) }
    }

    // A panic while the lock is held is a bug that already reached Python as an exception;
    // the tree is only swapped whole, so the data behind a poisoned lock is still whole.
    pub(crate) fn read(&self) -> RwLockReadGuard<'_, State> {
        self.state.read().unwrap_or_else(|e| e.into_inner())
    }

    fn write(&self) -> RwLockWriteGuard<'_, State> {
        self.state.write().unwrap_or_else(|e| e.into_inner())
    }

    fn paint_with(&self, py: Python<'_>, mesh: &Mesh, script: &Script) -> octex::Result<PaintReport> {
        py.detach(|| {
            let surface = (*mesh.surface()).clone();
            let mut st = self.write();
            octex::io::check_mesh(&st.tex, &mesh.mesh)?;
            let start = Instant::now();
            let result = script.paint(&mut st.tex, surface);
            st.packed = OnceLock::new();
            let r = result?;
            Ok(PaintReport::new(&r, script.stroke_count(), st.tex.node_count(), start.elapsed().as_secs_f64()))
        })
    }
}

/// The channel list of `Octex.new`: a dict ``{name: (type, default)}`` (the default a number
/// or a sequence; ``(type,)`` or a bare type name for the type's default) or a list of
/// ``NAME:TYPE[=DEFAULT]`` specs, read by the core's channel-spec parser so that the rules and
/// messages are those of ``octex new --channel``.
fn channel_specs(obj: &Bound<'_, PyAny>) -> PyResult<Vec<ChannelDesc>> {
    let mut specs: Vec<String> = Vec::new();
    if let Ok(d) = obj.cast::<PyDict>() {
        for (k, v) in d.iter() {
            let name: String = k.extract().map_err(|_| param("channels: names must be strings"))?;
            let (ty, default): (String, Option<Bound<'_, PyAny>>) = if let Ok(t) = v.extract::<String>() {
                (t, None)
            } else {
                let items: Vec<Bound<'_, PyAny>> = v.extract().map_err(|_| {
                    param(format!("channels[{name:?}]: expected (type, default), e.g. (\"rgb8\", (1, 1, 1))"))
                })?;
                match items.as_slice() {
                    [t] => (t.extract()?, None),
                    [t, d] => (t.extract()?, Some(d.clone())),
                    _ => return Err(param(format!("channels[{name:?}]: expected (type, default)"))),
                }
            };
            let mut spec = format!("{name}:{ty}");
            if let Some(d) = default {
                let nums: Vec<f32> = match d.extract::<f32>() {
                    Ok(x) => vec![x],
                    Err(_) => d.extract().map_err(|_| {
                        param(format!("channels[{name:?}]: the default must be a number or a sequence of numbers"))
                    })?,
                };
                let text: Vec<String> = nums.iter().map(|x| x.to_string()).collect();
                spec.push('=');
                spec.push_str(&text.join(","));
            }
            specs.push(spec);
        }
    } else {
        specs = obj.extract().map_err(|_| {
            param("channels: expected a dict {name: (type, default)} or a list of \"NAME:TYPE[=DEFAULT]\" specs")
        })?;
    }
    specs.iter().map(|s| ChannelDesc::parse(s).map_err(|e| crate::errors::to_py(e.into()))).collect()
}

#[pymethods]
impl Octex {
    /// A one-node octex around ``mesh``, every channel at its default (as ``octex new``).
    ///
    /// ``channels``: ``{"diffuse": ("rgb8", (1, 1, 1)), "roughness": ("f32", 0.5)}`` or
    /// ``["diffuse:rgb8=1,1,1", "roughness:f32=0.5"]``; types are ``rgb8``, ``rgba8``,
    /// ``rgb16f``, ``rgba16f`` and ``f32``. Default: one white ``diffuse`` channel.
    ///
    /// Raises ``ParameterError`` for a bad channel name, type or default.
    #[staticmethod]
    #[pyo3(signature = (mesh, channels=None))]
    fn new(py: Python<'_>, mesh: &Mesh, channels: Option<&Bound<'_, PyAny>>) -> PyResult<Octex> {
        let descs = match channels {
            Some(c) => channel_specs(c)?,
            None => vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])],
        };
        let tex = py.detach(|| octex::Octex::new(&mesh.surface(), descs)).py_err()?;
        Ok(Octex::wrap(tex, None))
    }

    /// Reads an ``.otx`` file made for ``mesh``. With ``force=True`` an octex made for another
    /// mesh is accepted and rebound to this one (the CLI's ``--force``). What a file does not
    /// store is derived from ``mesh``, as the CLI does: the area each normal-tagged sample
    /// stands for and which way each cell's surface faces.
    ///
    /// Raises ``IoError``, ``FormatError`` (with the byte offset) for a malformed file, and
    /// ``MeshMismatchError`` when the file was made for another mesh.
    #[staticmethod]
    #[pyo3(signature = (path, mesh, force=false))]
    fn load(py: Python<'_>, path: PathBuf, mesh: &Mesh, force: bool) -> PyResult<Octex> {
        let tex = py
            .detach(|| {
                let mut tex = octex::io::load_for(&path, &mesh.mesh, force)?;
                // What a file does not store, from the mesh, as the CLI does after a load:
                // the areas of normal-tagged samples and the way each cell's surface faces.
                if tex.has_unknown_sample_areas() {
                    tex.update_sample_areas(&mesh.surface());
                }
                Ok::<_, octex::Error>(tex)
            })
            .py_err()?;
        Ok(Octex::wrap(tex, Some(path)))
    }

    /// Writes the octex to ``path`` atomically (temporary file, fsync, rename), as the CLI
    /// saves.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        py.detach(|| {
            // A read lock: lookups go on while the file is written.
            octex::io::save(&self.read().tex, &path)?;
            self.write().file = Some(path.clone());
            Ok(())
        })
        .py_err()
    }

    /// The dict ``octex info --json`` prints: node counts, depth, memory, channels, root
    /// cube, mesh fingerprint. ``file`` and ``file_bytes`` are those of the file last read or
    /// written (``None`` for an octex never saved).
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text = py.detach(|| {
            let st = self.read();
            octex::info_json(&st.tex, st.file.as_deref()).to_string()
        });
        py.import("json")?.call_method1("loads", (text,))
    }

    /// The channels as ``(name, type)`` pairs, in order.
    #[getter]
    fn channels(&self) -> Vec<(String, &'static str)> {
        self.read().tex.channels().into_iter().map(|c| (c.name, c.ty.name())).collect()
    }

    /// Number of nodes in the tree.
    #[getter]
    fn node_count(&self) -> usize {
        self.read().tex.node_count()
    }

    /// The fingerprint of the mesh this octex was made for (16 hex digits).
    #[getter]
    fn mesh_fingerprint(&self) -> String {
        format!("{:016x}", self.read().tex.mesh_fingerprint())
    }

    /// The file last read or written, or ``None``.
    #[getter]
    fn file(&self) -> Option<PathBuf> {
        self.read().file.clone()
    }

    /// Paints ``strokes`` seen through ``camera`` onto the octex with the engine of ``octex
    /// paint`` (the same script would give the same file). Keyword settings are the script's
    /// ``settings``: ``max_depth`` (at most 20), ``max_nodes``, ``frozen``,
    /// ``normal_threshold_deg``, ``prune_epsilon``, ``prune_epsilon_per_depth``; unset ones
    /// keep the octex's own.
    ///
    /// Everything is checked before anything is painted (channels exist, colours fit them).
    /// Raises ``ParameterError`` naming the stroke and field, ``MeshMismatchError`` for a
    /// mesh this octex was not made for.
    #[pyo3(signature = (mesh, camera, strokes, *, max_depth=None, max_nodes=None, frozen=None, normal_threshold_deg=None, prune_epsilon=None, prune_epsilon_per_depth=None))]
    fn paint(
        &self,
        py: Python<'_>,
        mesh: &Mesh,
        camera: &Camera,
        strokes: Vec<PyRef<'_, Stroke>>,
        max_depth: Option<u32>,
        max_nodes: Option<u64>,
        frozen: Option<bool>,
        normal_threshold_deg: Option<f64>,
        prune_epsilon: Option<f64>,
        prune_epsilon_per_depth: Option<f64>,
    ) -> PyResult<PaintReport> {
        let settings =
            settings(max_depth, max_nodes, frozen, normal_threshold_deg, prune_epsilon, prune_epsilon_per_depth)?;
        let script = Script {
            views: vec![View { camera: camera.camera, strokes: strokes.iter().map(|s| s.stroke.clone()).collect() }],
            settings,
        };
        script.validate().py_err()?;
        self.paint_with(py, mesh, &script).py_err()
    }

    /// Applies a paint script file (the JSON of ``octex paint --script``) to the octex.
    ///
    /// Raises ``IoError`` for an unreadable file, ``ParameterError`` naming the file and the
    /// field for a malformed script (nothing is painted then).
    fn paint_script(&self, py: Python<'_>, mesh: &Mesh, path: PathBuf) -> PyResult<PaintReport> {
        let script = py.detach(|| Script::load(&path)).py_err()?;
        // Errors name the file, as the CLI's do.
        self.paint_with(py, mesh, &script).map_err(|e| octex::paint::script::in_file(&path, e)).py_err()
    }

    /// Looks the octex up at ``points`` (float32 (N, 3), model space, reference pose) in
    /// ``channel``; returns float32 (N, C), C = 3 for RGB channels, 4 for RGBA, 1 for scalars
    /// (colour channels in 0..1, display values).
    ///
    /// ``normals`` (N, 3) choose among the samples of thin parts (a zero row means none);
    /// ``footprint`` is the filter width in model units (0 = the finest detail), one number or
    /// one per point. The same numbers as ``octex sample`` (which prints them rounded to 6
    /// decimals). Runs on all cores without the GIL; safe from several threads at once.
    ///
    /// Raises ``ParameterError`` for an unknown channel, a bad shape, a non-finite point or
    /// a negative footprint.
    #[pyo3(signature = (points, normals=None, footprint=None, channel="diffuse"))]
    fn sample<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        normals: Option<&Bound<'py, PyAny>>,
        footprint: Option<&Bound<'py, PyAny>>,
        channel: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let pts = f32_rows(points, 3, "points")?;
        let n = nrows(&pts);
        let nrm = normals.map(|a| f32_rows(a, 3, "normals")).transpose()?;
        let (uniform, widths) = match footprint {
            None => (0.0, None),
            Some(f) => match f.extract::<f32>() {
                Ok(w) => (w, None),
                Err(_) => {
                    let np = py.import("numpy")?;
                    let a = np.call_method1("ascontiguousarray", (f, "float32"))?;
                    let a = a
                        .cast_into::<PyArray1<f32>>()
                        .map_err(|_| param(format!("footprint: expected a number or an array of shape ({n},)")))?;
                    (0.0, Some(a.readonly()))
                }
            },
        };
        let p: &[[f32; 3]] = bytemuck::cast_slice(slice(&pts)?);
        let nr: Option<&[[f32; 3]]> = match &nrm {
            Some(a) => Some(bytemuck::cast_slice(slice(a)?)),
            None => None,
        };
        let w: Option<&[f32]> = match &widths {
            Some(a) => Some(a.as_slice().map_err(|e| param(e.to_string()))?),
            None => None,
        };
        let (out, c) = py
            .detach(|| {
                let packed = self.read().packed();
                let ch = packed.find_channel(channel)?;
                let c = packed.channels()[ch].ty.components();
                let fp = match w {
                    Some(w) => Footprints::PerPoint(w),
                    None => Footprints::Uniform(uniform),
                };
                let mut out = vec![0.0f32; n * c];
                packed.par_sample_into(ch, p, nr, fp, &mut out)?;
                Ok((out, c))
            })
            .py_err()?;
        Ok(PyArray1::from_vec(py, out).reshape([n, c])?.into_any())
    }

    fn __repr__(&self) -> String {
        let st = self.read();
        let names: Vec<String> = st.tex.channels().iter().map(|c| format!("{}:{}", c.name, c.ty.name())).collect();
        format!("Octex(nodes={}, channels=[{}])", st.tex.node_count(), names.join(", "))
    }
}
