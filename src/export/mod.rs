//! Writers that turn a [`crate::rig::Rig`] into files for other tools, and
//! an articulated [`crate::kinematic::Animation`] into BVH.

pub mod bvh;
pub mod bvh_read;
pub mod euler;
pub mod gltf;
pub mod gltf_bound;
mod gltf_buffer;
