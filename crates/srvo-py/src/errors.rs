//! Rust errors as Python exceptions.
//!
//! Bad input (a wrong camera, shape, size or argument) is a `ValueError`; failures of the
//! engine itself derive from `srvo.SrvoError`. The orphan rule forbids `From<VoError> for PyErr`
//! here, hence the local wrapper (polars' `PyPolarsErr` pattern).

use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use srvo_synth::SynthError;
use vo_core::VoError;

create_exception!(
    srvo._srvo,
    SrvoError,
    PyException,
    "Base class of srvo's engine errors."
);
create_exception!(
    srvo._srvo,
    ConvergenceError,
    SrvoError,
    "An iterative computation (undistortion, crop search, optimisation) did not converge."
);

/// Adds the exception classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("SrvoError", m.py().get_type::<SrvoError>())?;
    m.add("ConvergenceError", m.py().get_type::<ConvergenceError>())?;
    Ok(())
}

/// An engine error on its way to Python.
pub enum PyEngineError {
    /// From `vo-core`.
    Vo(VoError),
    /// From the renderer.
    Synth(SynthError),
}

impl From<VoError> for PyEngineError {
    fn from(e: VoError) -> Self {
        Self::Vo(e)
    }
}

impl From<SynthError> for PyEngineError {
    fn from(e: SynthError) -> Self {
        Self::Synth(e)
    }
}

impl From<PyEngineError> for PyErr {
    fn from(e: PyEngineError) -> Self {
        match e {
            PyEngineError::Vo(e) => vo_to_pyerr(&e),
            PyEngineError::Synth(SynthError::Camera(e)) => vo_to_pyerr(&e),
            PyEngineError::Synth(e) => PyValueError::new_err(e.to_string()),
        }
    }
}

fn vo_to_pyerr(e: &VoError) -> PyErr {
    match e {
        VoError::NoConvergence(_) => ConvergenceError::new_err(e.to_string()),
        VoError::InvalidCamera(_)
        | VoError::SizeMismatch { .. }
        | VoError::BadBuffer { .. }
        | VoError::InvalidArgument(_)
        | VoError::ImageTooLarge { .. }
        | VoError::TooFewPyramidLevels { .. }
        | VoError::NonFinite { .. } => PyValueError::new_err(e.to_string()),
        // The engine ran but the data could not support it (blank images, lost points).
        VoError::NotEnoughTexture { .. } | VoError::TooFewPoints { .. } => {
            SrvoError::new_err(e.to_string())
        }
    }
}

/// Converts an engine result for Python.
pub fn to_py<T, E: Into<PyEngineError>>(r: Result<T, E>) -> PyResult<T> {
    r.map_err(|e| PyErr::from(e.into()))
}
