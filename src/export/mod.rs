//! Writers that turn a [`crate::rig::Rig`] into files for other tools.

pub mod gltf;
mod gltf_buffer;
