//! Python bindings of the exporters. `export_rig` is the entry the Body class
//! calls (`Body.export_gltf(path, up_axis)`); `_export_demo_gltf` exports the
//! built-in demo rig so the binding can be tested on its own.

use std::path::PathBuf;

use pyo3::prelude::*;

use super::convert::to_pyerr;
use crate::export::demo::demo_rig;
use crate::export::gltf::{write, GltfOptions, UpAxis};
use crate::rig::Rig;

/// Write `rig` as glTF 2.0 (`.glb` or `.gltf` + `.bin` by extension) with the
/// GIL released. `up` is the capture's up axis, "Z" or "Y"; a bad axis or
/// extension raises ValueError, an I/O failure OSError.
pub fn export_rig(py: Python<'_>, rig: &Rig, path: PathBuf, up: &str) -> PyResult<()> {
    let up_axis: UpAxis = up.parse().map_err(to_pyerr)?;
    py.detach(|| write(rig, &path, &GltfOptions { up_axis }))
        .map_err(to_pyerr)
}

/// Write `data` to `path` atomically (temporary file in the same folder,
/// fsync, rename; see `crate::io::atomic`) with the GIL released: on
/// failure the earlier file is left as it was and OSError names the path.
#[pyfunction]
fn write_atomic(py: Python<'_>, path: PathBuf, data: &[u8]) -> PyResult<()> {
    py.detach(|| crate::io::atomic::write_atomic(&path, data))
        .map_err(to_pyerr)
}

/// Export the demo rig (3 bones, 3 meshes, `frames` frames at 100 Hz).
#[pyfunction]
#[pyo3(signature = (path, up_axis = "Z", frames = 24))]
fn _export_demo_gltf(py: Python<'_>, path: PathBuf, up_axis: &str, frames: usize) -> PyResult<()> {
    export_rig(py, &demo_rig(frames), path, up_axis)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(_export_demo_gltf, m)?)?;
    m.add_function(wrap_pyfunction!(write_atomic, m)?)
}
