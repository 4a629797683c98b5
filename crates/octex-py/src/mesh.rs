//! `octex.Mesh`: a triangle mesh in its reference pose.

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use glam::{Vec2, Vec3};
use octex::Surface;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;

use crate::arrays::{f32_rows, readonly_rows, slice, u32_rows};
use crate::errors::IntoPy;

/// A triangle mesh in its reference (undeformed) pose: what an octex is indexed by.
///
/// Make one with ``Mesh.load(path)`` (OBJ with MTL, PLY, STL, OFF, glTF/GLB, or
/// ``"builtin:NAME"``), ``Mesh.builtin(name)``, or from arrays:
/// ``Mesh(positions, triangles, uvs=None, normals=None)`` with float32 (V, 3) positions and
/// uint32 (T, 3) triangles (counter-clockwise seen from outside). Meshes are immutable;
/// ``positions``, ``triangles``, ``normals``, ``uvs`` and ``bounds`` are read-only arrays.
#[pyclass(module = "octex", frozen)]
pub struct Mesh {
    pub(crate) mesh: Arc<octex::Mesh>,
    surface: OnceLock<Arc<Surface>>,
    positions: PyOnceLock<Py<PyAny>>,
    triangles: PyOnceLock<Py<PyAny>>,
    normals: PyOnceLock<Py<PyAny>>,
}

impl Mesh {
    pub(crate) fn wrap(py: Python<'_>, mesh: octex::Mesh) -> PyResult<Mesh> {
        // Non-fatal problems (a texture that did not load...) as Python warnings, as the CLI
        // prints them as `warning:` lines.
        if !mesh.warnings.is_empty() {
            let warnings = py.import("warnings")?;
            for w in &mesh.warnings {
                warnings.call_method1("warn", (w.as_str(), py.get_type::<pyo3::exceptions::PyUserWarning>(), 2))?;
            }
        }
        Ok(Mesh {
            mesh: Arc::new(mesh),
            surface: OnceLock::new(),
            positions: PyOnceLock::new(),
            triangles: PyOnceLock::new(),
            normals: PyOnceLock::new(),
        })
    }

    /// The mesh's surface (triangles and BVH), built once, without the GIL held by callers.
    pub(crate) fn surface(&self) -> Arc<Surface> {
        self.surface.get_or_init(|| Arc::new(Surface::new(&self.mesh))).clone()
    }
}

fn vec3s(a: &[f32]) -> Vec<Vec3> {
    a.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect()
}

#[pymethods]
impl Mesh {
    #[new]
    #[pyo3(signature = (positions, triangles, uvs=None, normals=None))]
    fn new(
        py: Python<'_>,
        positions: &Bound<'_, PyAny>,
        triangles: &Bound<'_, PyAny>,
        uvs: Option<&Bound<'_, PyAny>>,
        normals: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Mesh> {
        let p = vec3s(slice(&f32_rows(positions, 3, "positions")?)?);
        let t: Vec<[u32; 3]> =
            slice(&u32_rows(triangles, 3, "triangles")?)?.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let uv = match uvs {
            Some(u) => Some(slice(&f32_rows(u, 2, "uvs")?)?.chunks_exact(2).map(|c| Vec2::new(c[0], c[1])).collect()),
            None => None,
        };
        let n = match normals {
            Some(n) => Some(vec3s(slice(&f32_rows(n, 3, "normals")?)?)),
            None => None,
        };
        let mesh = py.detach(|| octex::Mesh::from_arrays(p, t, uv, n)).py_err()?;
        Mesh::wrap(py, mesh)
    }

    /// Loads a mesh file (``.obj`` with its ``.mtl``, ``.ply``, ``.stl``, ``.off``,
    /// ``.gltf``, ``.glb``) or a built-in model given as ``"builtin:NAME"``, exactly as the
    /// CLI reads a MODEL argument. Warnings (a texture that did not load) are issued with
    /// ``warnings.warn``.
    ///
    /// Raises ``IoError`` when the file cannot be read, ``MeshError`` when it is malformed,
    /// ``UnsupportedError`` for an unknown extension, ``ParameterError`` for an unknown
    /// built-in.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Mesh> {
        let mesh = py
            .detach(|| match path.to_str() {
                Some(spec) => octex::mesh::load_model(spec),
                None => octex::mesh::load(&path),
            })
            .py_err()?;
        Mesh::wrap(py, mesh)
    }

    /// A built-in procedural model by name (``Mesh.builtins()`` lists them).
    #[staticmethod]
    fn builtin(py: Python<'_>, name: &str) -> PyResult<Mesh> {
        let mesh = py.detach(|| octex::mesh::builtin(name)).py_err()?;
        Mesh::wrap(py, mesh)
    }

    /// The built-in models as ``(name, description)`` pairs, as ``octex models`` lists them.
    #[staticmethod]
    fn builtins() -> Vec<(&'static str, &'static str)> {
        octex::mesh::BUILTIN_MODELS.to_vec()
    }

    /// Vertex positions, float32 (V, 3), read-only.
    #[getter]
    fn positions(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.positions
            .get_or_try_init(py, || {
                let flat: Vec<f32> = self.mesh.positions.iter().flat_map(|p| p.to_array()).collect();
                Ok::<_, PyErr>(readonly_rows(py, flat, 3)?.unbind())
            })
            .map(|a| a.clone_ref(py))
    }

    /// Triangles as vertex indices, uint32 (T, 3), read-only.
    #[getter]
    fn triangles(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.triangles
            .get_or_try_init(py, || {
                let flat: Vec<u32> = self.mesh.triangles.iter().flatten().copied().collect();
                Ok::<_, PyErr>(readonly_rows(py, flat, 3)?.unbind())
            })
            .map(|a| a.clone_ref(py))
    }

    /// Unit vertex normals, float32 (V, 3), read-only (computed from the faces when the file
    /// has none).
    #[getter]
    fn normals(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.normals
            .get_or_try_init(py, || {
                let flat: Vec<f32> = self.mesh.normals.iter().flat_map(|p| p.to_array()).collect();
                Ok::<_, PyErr>(readonly_rows(py, flat, 3)?.unbind())
            })
            .map(|a| a.clone_ref(py))
    }

    /// Texture coordinates, float32 (V, 2), or ``None`` when the mesh has none.
    #[getter]
    fn uvs(&self, py: Python<'_>) -> PyResult<Option<Py<PyAny>>> {
        match &self.mesh.uvs {
            Some(uv) => {
                let flat: Vec<f32> = uv.iter().flat_map(|p| p.to_array()).collect();
                Ok(Some(readonly_rows(py, flat, 2)?.unbind()))
            }
            None => Ok(None),
        }
    }

    /// The bounding box, float32 (2, 3): ``[min, max]``.
    #[getter]
    fn bounds(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let b = self.mesh.bounds();
        let flat = [b.min.to_array(), b.max.to_array()].concat();
        Ok(readonly_rows(py, flat, 3)?.unbind())
    }

    /// A short name: the file's stem or the built-in's name.
    #[getter]
    fn name(&self) -> &str {
        &self.mesh.name
    }

    /// The 64-bit fingerprint of the reference geometry, as 16 hex digits (what ``octex
    /// info`` prints as ``mesh_fingerprint``).
    #[getter]
    fn fingerprint(&self) -> String {
        format!("{:016x}", self.mesh.fingerprint())
    }

    /// Whether the mesh has a texture on some material (what ``bake`` reads).
    #[getter]
    fn has_texture(&self) -> bool {
        self.mesh.materials.iter().any(|m| m.texture.is_some())
    }

    /// Non-fatal problems met while loading, one line each.
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.mesh.warnings.clone()
    }

    /// Number of triangles.
    fn __len__(&self) -> usize {
        self.mesh.triangles.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Mesh(name={:?}, vertices={}, triangles={})",
            self.mesh.name,
            self.mesh.positions.len(),
            self.mesh.triangles.len()
        )
    }
}
