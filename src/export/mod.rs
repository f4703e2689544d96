//! Writers that turn a [`crate::rig::Rig`] into files for other tools.

pub mod gltf;
pub mod gltf_bound;
mod gltf_buffer;
