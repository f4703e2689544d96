//! Python face of `crate::progress`: `quadrig.FitProgress`, polled from any
//! Python thread while `fit_body(..., progress=...)` runs with the GIL
//! released, and the exception `quadrig.Cancelled`.

use crate::progress::FitProgress;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

pyo3::create_exception!(
    quadrig,
    Cancelled,
    pyo3::exceptions::PyException,
    "Raised by `fit_body` when its `FitProgress` was cancelled. Not a \
     ValueError: handlers of bad input do not swallow it."
);

/// Progress of one `fit_body` call, and its cancel switch.
///
/// Pass it as `fit_body(..., progress=p)` and read it from another thread
/// while the fit runs (the fit releases the GIL). Counters are reset when a
/// fit starts; `cancel()` is kept, so a cancelled object cancels every later
/// fit it is passed to: use one object per fit. Passing an object to a
/// second fit while the first still runs raises ValueError.
#[pyclass(name = "FitProgress", module = "quadrig", frozen)]
pub struct PyFitProgress {
    pub(crate) inner: Arc<FitProgress>,
    /// A fit is running with this object (`claim`).
    in_use: AtomicBool,
}

/// A running fit's hold on a `FitProgress`; released when dropped.
pub struct Claim<'a>(&'a AtomicBool);

impl Drop for Claim<'_> {
    fn drop(&mut self) {
        self.0.store(false, Ordering::SeqCst);
    }
}

impl PyFitProgress {
    /// Hold this object for one fit; ValueError when another fit holds it
    /// (two fits would add their counts into one: "6 of 3 segments").
    pub fn claim(&self) -> PyResult<Claim<'_>> {
        self.in_use
            .compare_exchange(false, true, Ordering::SeqCst, Ordering::SeqCst)
            .map(|_| Claim(&self.in_use))
            .map_err(|_| {
                PyValueError::new_err(
                    "progress: this FitProgress is in use by a fit that is still running; \
                     pass a new FitProgress() to each fit",
                )
            })
    }
}

#[pymethods]
impl PyFitProgress {
    #[new]
    #[pyo3(text_signature = "()")]
    fn new() -> Self {
        PyFitProgress {
            inner: Arc::new(FitProgress::new()),
            in_use: AtomicBool::new(false),
        }
    }

    /// Ask the fit to stop. It raises `quadrig.Cancelled` soon after:
    /// segments not begun are skipped, running ones stop after their current
    /// Levenberg–Marquardt iteration. Safe from any thread.
    fn cancel(&self) {
        self.inner.cancel();
    }

    #[getter]
    fn cancelled(&self) -> bool {
        self.inner.is_cancelled()
    }

    #[getter]
    fn segments_total(&self) -> usize {
        self.inner.segments_total()
    }

    /// Segments whose fit began (never more after a cancel).
    #[getter]
    fn segments_started(&self) -> usize {
        self.inner.segments_started()
    }

    #[getter]
    fn segments_done(&self) -> usize {
        self.inner.segments_done()
    }

    #[getter]
    fn joints_total(&self) -> usize {
        self.inner.joints_total()
    }

    #[getter]
    fn joints_done(&self) -> usize {
        self.inner.joints_done()
    }

    /// Levenberg–Marquardt iterations so far, summed over segments.
    #[getter]
    fn iterations(&self) -> usize {
        self.inner.iterations()
    }

    /// Share of the work done in [0, 1], monotone during a fit: one unit per
    /// segment and one for the tree and joints.
    #[getter]
    fn fraction(&self) -> f64 {
        self.inner.fraction()
    }

    /// "idle", "segments", "tree", "joints", "done", "cancelled" or "failed".
    #[getter]
    fn stage(&self) -> &'static str {
        self.inner.stage().as_str()
    }

    /// The segment most recently begun (they run in parallel), or None.
    #[getter]
    fn segment(&self) -> Option<String> {
        self.inner.segment()
    }

    fn __repr__(&self) -> String {
        let p = &self.inner;
        format!(
            "FitProgress(stage={:?}, segments_done={}, segments_total={}, iterations={}, cancelled={})",
            p.stage().as_str(),
            p.segments_done(),
            p.segments_total(),
            p.iterations(),
            if p.is_cancelled() { "True" } else { "False" }
        )
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyFitProgress>()?;
    m.add("Cancelled", m.py().get_type::<Cancelled>())?;
    Ok(())
}
