//! The Python module `quadrig._core`: a thin pyo3 layer over the core.
//! Every conversion (arguments, enums, arrays, errors, serde views) lives
//! in `conversion`; each area of the core registers its own functions and
//! classes from one file here.

use pyo3::prelude::*;

mod body;
mod capture;
mod conversion;
mod export;
pub(crate) mod fit;
mod humanoid;
mod progress;
mod segments;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", crate::version())?;
    m.add_function(wrap_pyfunction!(conversion::check_positions, m)?)?;
    body::register(m)?;
    capture::register(m)?;
    export::register(m)?;
    humanoid::register(m)?;
    fit::register(m)?;
    progress::register(m)?;
    segments::register(m)?;
    Ok(())
}
