//! The exception tree: `octex.Error` and one subclass per kind of core error, each carrying
//! the core's message (the text the CLI prints after `error: `).

use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyType};

pyo3::create_exception!(octex, Error, PyException, "Base class of every error octex raises.");
pyo3::create_exception!(octex, FormatError, Error, "A malformed `.otx` file; `path` and `offset` say where.");
pyo3::create_exception!(
    octex,
    MeshError,
    Error,
    "A malformed mesh file; `path` and `line` (0 for binary formats) say where."
);
pyo3::create_exception!(
    octex,
    ImageError,
    Error,
    "An image (texture) that could not be read or written; `path` names it."
);
pyo3::create_exception!(
    octex,
    ParameterError,
    Error,
    "An argument out of range or inconsistent (the message names it)."
);
pyo3::create_exception!(octex, LimitError, Error, "A configured limit (nodes, depth, size, memory) was reached.");
pyo3::create_exception!(octex, UnsupportedError, Error, "A feature or file variant this build does not support.");
pyo3::create_exception!(
    octex,
    MeshMismatchError,
    Error,
    "The octex was made for another mesh (`expected` and `found` are the fingerprints); pass force=True to use it anyway."
);

static IO_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static OUT_OF_MEMORY_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// `octex.OutOfMemoryError(LimitError, MemoryError)`: an operation past the memory budget
/// (`needed` and `budget` in bytes) or a large allocation the system refused (`budget` is
/// None). Defined in Python because it has two bases.
const OUT_OF_MEMORY_ERROR_SOURCE: &std::ffi::CStr = c"
class OutOfMemoryError(LimitError, MemoryError):
    \"\"\"Past the memory budget (see octex.set_max_memory) or out of memory (also a MemoryError).\"\"\"
";

/// The `octex.OutOfMemoryError` class (made once).
pub fn out_of_memory_error_type(py: Python<'_>) -> PyResult<&Bound<'_, PyType>> {
    OUT_OF_MEMORY_ERROR
        .get_or_try_init(py, || {
            let globals = PyDict::new(py);
            globals.set_item("LimitError", py.get_type::<LimitError>())?;
            globals.set_item("__name__", "octex")?;
            py.run(OUT_OF_MEMORY_ERROR_SOURCE, Some(&globals), None)?;
            let ty = globals
                .get_item("OutOfMemoryError")?
                .ok_or_else(|| Error::new_err("OutOfMemoryError was not defined"))?;
            Ok(ty.cast_into::<PyType>()?.unbind())
        })
        .map(|t| t.bind(py))
}

/// `octex.IoError(Error, OSError)`: an operating-system error, with `errno`, `strerror` and
/// `filename` set. Defined in Python because it has two bases, and because `OSError.__str__`
/// would otherwise rewrite the message once `filename` is set: `str(e)` is the core's
/// message, as the CLI prints it.
const IO_ERROR_SOURCE: &std::ffi::CStr = c"
class IoError(Error, OSError):
    \"\"\"An operating-system I/O error on a file (also an OSError): errno, strerror, filename.\"\"\"

    def __str__(self):
        return str(self.args[0]) if len(self.args) == 1 else OSError.__str__(self)
";

/// The `octex.IoError` class (made once).
pub fn io_error_type(py: Python<'_>) -> PyResult<&Bound<'_, PyType>> {
    IO_ERROR
        .get_or_try_init(py, || {
            let globals = PyDict::new(py);
            globals.set_item("Error", py.get_type::<Error>())?;
            globals.set_item("__name__", "octex")?;
            py.run(IO_ERROR_SOURCE, Some(&globals), None)?;
            let ty = globals.get_item("IoError")?.ok_or_else(|| Error::new_err("IoError was not defined"))?;
            Ok(ty.cast_into::<PyType>()?.unbind())
        })
        .map(|t| t.bind(py))
}

/// The Python exception for a core error: its class by variant, its message the core's, and
/// the variant's fields as attributes.
pub fn to_py(e: octex::Error) -> PyErr {
    Python::attach(|py| match build(py, &e) {
        Ok(err) => err,
        Err(err) => err,
    })
}

fn build(py: Python<'_>, e: &octex::Error) -> PyResult<PyErr> {
    use octex::Error as E;
    let msg = e.to_string();
    let (err, attrs): (PyErr, Vec<(&str, Py<PyAny>)>) = match e {
        E::Io { path, cause } => {
            let err = PyErr::from_value(io_error_type(py)?.call1((msg,))?);
            let errno = cause.raw_os_error().map(|n| n.into_pyobject(py).map(|o| o.into_any().unbind())).transpose()?;
            (
                err,
                vec![
                    ("errno", errno.unwrap_or_else(|| py.None())),
                    ("strerror", cause.to_string().into_pyobject(py)?.into_any().unbind()),
                    ("filename", path.display().to_string().into_pyobject(py)?.into_any().unbind()),
                ],
            )
        }
        E::Format { path, offset, .. } => (
            FormatError::new_err(msg),
            vec![
                ("path", path.display().to_string().into_pyobject(py)?.into_any().unbind()),
                ("offset", offset.into_pyobject(py)?.into_any().unbind()),
            ],
        ),
        E::Mesh { path, line, .. } => (
            MeshError::new_err(msg),
            vec![
                ("path", path.display().to_string().into_pyobject(py)?.into_any().unbind()),
                ("line", line.into_pyobject(py)?.into_any().unbind()),
            ],
        ),
        E::Image { path, .. } => (
            ImageError::new_err(msg),
            vec![("path", path.display().to_string().into_pyobject(py)?.into_any().unbind())],
        ),
        E::InvalidParameter(_) => (ParameterError::new_err(msg), vec![]),
        E::Limits(_) => (LimitError::new_err(msg), vec![]),
        E::OutOfMemory { needed, budget, .. } => (
            PyErr::from_value(out_of_memory_error_type(py)?.call1((msg,))?),
            vec![
                ("needed", needed.into_pyobject(py)?.into_any().unbind()),
                ("budget", budget.into_pyobject(py)?.into_any().unbind()),
            ],
        ),
        E::Unsupported(_) => (UnsupportedError::new_err(msg), vec![]),
        E::MeshMismatch { expected, found } => (
            MeshMismatchError::new_err(msg),
            vec![
                ("expected", format!("{expected:016x}").into_pyobject(py)?.into_any().unbind()),
                ("found", format!("{found:016x}").into_pyobject(py)?.into_any().unbind()),
            ],
        ),
        // The core's enum is non-exhaustive: a variant added later is still an octex.Error.
        _ => (Error::new_err(msg), vec![]),
    };
    let value = err.value(py);
    for (k, v) in attrs {
        value.setattr(k, v)?;
    }
    Ok(err)
}

/// `Result` of the core into `PyResult`.
pub trait IntoPy<T> {
    /// Maps the error with [`to_py`].
    fn py_err(self) -> PyResult<T>;
}

impl<T> IntoPy<T> for octex::Result<T> {
    fn py_err(self) -> PyResult<T> {
        self.map_err(to_py)
    }
}

/// A [`ParameterError`] with `msg`.
pub fn param(msg: impl Into<String>) -> PyErr {
    ParameterError::new_err(msg.into())
}

/// Registers the exception classes in the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("Error", py.get_type::<Error>())?;
    m.add("FormatError", py.get_type::<FormatError>())?;
    m.add("MeshError", py.get_type::<MeshError>())?;
    m.add("ImageError", py.get_type::<ImageError>())?;
    m.add("ParameterError", py.get_type::<ParameterError>())?;
    m.add("LimitError", py.get_type::<LimitError>())?;
    m.add("UnsupportedError", py.get_type::<UnsupportedError>())?;
    m.add("MeshMismatchError", py.get_type::<MeshMismatchError>())?;
    m.add("IoError", io_error_type(py)?)?;
    m.add("OutOfMemoryError", out_of_memory_error_type(py)?)?;
    Ok(())
}
