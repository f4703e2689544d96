//! Python bindings of the exporters. `export_rig` is the entry the Body class
//! calls (`Body.export_gltf(path, up_axis)`); `_export_demo_gltf` exports the
//! built-in demo rig so the binding can be tested on its own.

use std::path::PathBuf;

use pyo3::prelude::*;

use super::conversion::{extract, Arg};
use crate::export::demo::demo_rig;
use crate::export::gltf::{write, GltfOptions, UpAxis};
use crate::rig::Rig;

/// `up_axis=`: "Z" (the default) or "Y".
pub fn up_axis_arg(arg: &Arg<'_>) -> PyResult<UpAxis> {
    arg.or("up_axis", UpAxis::default())
}

/// Write `rig` as glTF 2.0 (`.glb` or `.gltf` + `.bin` by extension) with the
/// GIL released. A bad extension raises ValueError, an I/O failure OSError.
pub fn export_rig(py: Python<'_>, rig: &Rig, path: PathBuf, up_axis: UpAxis) -> PyResult<()> {
    Ok(py.detach(|| write(rig, &path, &GltfOptions { up_axis }))?)
}

/// write_atomic(path: StrPath, data: bytes) -> None
///
/// Write `data` to `path` atomically (temporary file in the same folder,
/// fsync, rename; see `crate::io::atomic`) with the GIL released: on
/// failure the earlier file is left as it was and OSError names the path.
#[pyfunction]
fn write_atomic(py: Python<'_>, path: PathBuf, data: &[u8]) -> PyResult<()> {
    Ok(py.detach(|| crate::io::atomic::write_atomic(&path, data))?)
}

/// _export_demo_gltf(path: StrPath, up_axis: UpAxis = 'Z', frames: int = 24) -> None
///
/// Export the demo rig (3 bones, 3 meshes, `frames` frames at 100 Hz).
#[pyfunction]
#[pyo3(
    signature = (path, up_axis = Arg::Absent, frames = Arg::Absent),
    text_signature = "(path, up_axis='Z', frames=24)"
)]
fn _export_demo_gltf<'py>(
    py: Python<'py>,
    path: &Bound<'py, PyAny>,
    up_axis: Arg<'py>,
    frames: Arg<'py>,
) -> PyResult<()> {
    let path: PathBuf = extract(path, "path")?;
    let up = up_axis_arg(&up_axis)?;
    let frames: usize = frames.or("frames", 24)?;
    export_rig(py, &demo_rig(frames), path, up)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(_export_demo_gltf, m)?)?;
    m.add_function(wrap_pyfunction!(write_atomic, m)?)
}
