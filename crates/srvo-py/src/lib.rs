//! `srvo._srvo`: the thin pyo3 layer over `vo-core` and `srvo-synth`.
//!
//! Numpy arrays come in as read-only views, checked for dtype, shape and contiguity before any
//! work; heavy calls run with the GIL released through [`arrays::run_detached`]; results go back
//! as owned arrays or frozen classes. No algorithm lives here.
#![deny(missing_docs)]

mod arrays;
mod camera;
mod errors;
mod odometry;
mod rectify;
mod render;
mod track;

use pyo3::prelude::*;

/// The compiled core of srvo.
#[pymodule(gil_used = false)]
fn _srvo(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    m.add_class::<camera::Camera>()?;
    m.add_class::<rectify::Rectifier>()?;
    m.add_class::<render::Scene>()?;
    m.add_class::<render::Renderer>()?;
    m.add_function(wrap_pyfunction!(track::build_pyramid, m)?)?;
    m.add_function(wrap_pyfunction!(track::select_pixels, m)?)?;
    m.add_function(wrap_pyfunction!(track::motion_hypotheses, m)?)?;
    m.add_class::<track::Tracker>()?;
    m.add_class::<odometry::Odometry>()?;
    m.add_class::<odometry::OdometryResult>()?;
    m.add_class::<track::TrackingResult>()?;
    Ok(())
}
