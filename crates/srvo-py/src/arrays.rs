//! Numpy at the boundary: checked borrows in, owned arrays out, and the GIL-release helper.

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyAnyMethods;

use crate::errors::SrvoError;

/// Describes an object's dtype and shape for an error message ("float64 array of shape (3, 4)").
fn describe(obj: &Bound<'_, PyAny>) -> String {
    let dtype = obj
        .getattr("dtype")
        .and_then(|d| d.str())
        .map(|s| s.to_string());
    let shape = obj
        .getattr("shape")
        .and_then(|s| s.str())
        .map(|s| s.to_string());
    match (dtype, shape) {
        (Ok(d), Ok(s)) => format!("{d} array of shape {s}"),
        _ => obj
            .get_type()
            .name()
            .map_or_else(|_| "an object".to_owned(), |n| n.to_string()),
    }
}

/// Borrows a C-contiguous 2-D array of `T`, or raises a `ValueError` naming what was expected.
pub fn borrow_2d<'py, T: numpy::Element>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    expected: &str,
) -> PyResult<PyReadonlyArray2<'py, T>> {
    let Ok(arr) = obj.extract::<PyReadonlyArray2<'py, T>>() else {
        return Err(PyValueError::new_err(format!(
            "{name}: expected {expected}, got {}",
            describe(obj)
        )));
    };
    if !arr.is_c_contiguous() {
        return Err(PyValueError::new_err(format!(
            "{name}: expected a C-contiguous array (use numpy.ascontiguousarray), got strides {:?}",
            arr.strides()
        )));
    }
    Ok(arr)
}

/// Borrows an `(N, k)` float64 array of points.
pub fn borrow_points<'py>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    k: usize,
) -> PyResult<PyReadonlyArray2<'py, f64>> {
    let expected = format!("(N, {k}) float64 array");
    let arr = borrow_2d::<f64>(obj, name, &expected)?;
    if arr.shape()[1] != k {
        return Err(PyValueError::new_err(format!(
            "{name}: expected {expected}, got shape {:?}",
            arr.shape()
        )));
    }
    Ok(arr)
}

/// Returns a row-major buffer as a `(rows, cols)` numpy array without copying it again.
pub fn array_2d<'py, T: numpy::Element>(
    py: Python<'py>,
    data: Vec<T>,
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, data)
        .reshape([rows, cols])?
        .into_any())
}

/// Runs `f` with the GIL released (any call that may take over about a millisecond goes here).
///
/// A panic inside `f` (a bug: library code returns errors) is caught here and raised as
/// `srvo.SrvoError` naming it, so no `PanicException` ever reaches Python.
///
/// # Errors
/// `SrvoError` when `f` panicked.
pub fn run_detached<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    F: Send + FnOnce() -> T,
    T: Send,
{
    py.detach(|| std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)))
        .map_err(|payload| {
            let message = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_owned());
            SrvoError::new_err(format!(
                "internal error in the engine (a bug, please report it): {message}"
            ))
        })
}
