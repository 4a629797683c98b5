//! numpy in and out: inputs are taken as C-contiguous arrays of the needed dtype (no copy
//! when they already are), shapes are checked with messages that name the argument.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::param;

/// `numpy.ascontiguousarray(obj, dtype)`.
fn contiguous<'py>(obj: &Bound<'py, PyAny>, dtype: &str) -> PyResult<Bound<'py, PyAny>> {
    let np = obj.py().import("numpy")?;
    np.call_method1("ascontiguousarray", (obj, dtype))
}

/// `obj` as a read-only (N, cols) float32 array (N may be 0).
pub fn f32_rows<'py>(obj: &Bound<'py, PyAny>, cols: usize, name: &str) -> PyResult<PyReadonlyArray2<'py, f32>> {
    rows(obj, "float32", cols, name)
}

/// `obj` as a read-only (N, cols) uint32 array.
pub fn u32_rows<'py>(obj: &Bound<'py, PyAny>, cols: usize, name: &str) -> PyResult<PyReadonlyArray2<'py, u32>> {
    rows(obj, "uint32", cols, name)
}

fn rows<'py, T: numpy::Element>(
    obj: &Bound<'py, PyAny>,
    dtype: &str,
    cols: usize,
    name: &str,
) -> PyResult<PyReadonlyArray2<'py, T>> {
    if dtype == "uint32" {
        // A negative or fractional index would wrap or truncate silently in a cast.
        let np = obj.py().import("numpy")?;
        let a = np.call_method1("asarray", (obj,))?;
        let kind: String = a.getattr("dtype")?.getattr("kind")?.extract()?;
        if kind == "f" || kind == "c" {
            return Err(param(format!("{name}: expected integers, got an array of {}", a.getattr("dtype")?)));
        }
        if a.getattr("size")?.extract::<usize>()? > 0 && a.call_method0("min")?.lt(0)? {
            return Err(param(format!("{name}: indices must not be negative")));
        }
    }
    let a = contiguous(obj, dtype).map_err(|e| param(format!("{name}: not an array of numbers ({e})")))?;
    let shape: Vec<usize> = a.getattr("shape")?.extract()?;
    if shape.len() != 2 || shape[1] != cols {
        return Err(param(format!("{name}: expected an array of shape (N, {cols}), got shape {shape:?}")));
    }
    let a = a.cast_into::<PyArray2<T>>().map_err(PyErr::from)?;
    Ok(a.readonly())
}

/// `rows` as a read-only numpy array of shape (len / cols, cols).
pub fn readonly_rows<'py, T: numpy::Element>(
    py: Python<'py>,
    flat: Vec<T>,
    cols: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let n = flat.len() / cols;
    let a = PyArray1::from_vec(py, flat).reshape([n, cols])?;
    let kw = PyDict::new(py);
    kw.set_item("write", false)?;
    a.call_method("setflags", (), Some(&kw))?;
    Ok(a.into_any())
}

/// The flat slice of a checked (N, cols) array.
pub fn slice<'a, T: numpy::Element>(a: &'a PyReadonlyArray2<'_, T>) -> PyResult<&'a [T]> {
    a.as_slice().map_err(|e| param(e.to_string()))
}

/// Number of rows of a checked array.
pub fn nrows<T: numpy::Element>(a: &PyReadonlyArray2<'_, T>) -> usize {
    a.shape()[0]
}
