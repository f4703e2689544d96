//! Python bindings of the exporters: `export_rig`, the entry the Body class
//! calls (`Body.export_gltf(path, up_axis)`), and `write_atomic`.

use std::path::PathBuf;

use pyo3::prelude::*;

use super::conversion::Arg;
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

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(write_atomic, m)?)
}
