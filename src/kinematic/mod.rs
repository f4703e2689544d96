//! The articulated skeleton (issue #17): bones in a tree, each moved by its
//! joint's degrees of freedom, with constant offsets, and its animation as
//! per-frame local rotations plus a root translation.
//!
//! `skeleton` is the contract shared by everything that makes or consumes an
//! articulated body: the whole-body solver (`fit`), the synthetic humanoid
//! (`crate::synth::humanoid`), the standard marker sets' skeletons
//! (`crate::segments::skeletons`), BVH (`crate::export::bvh`), the rig writer
//! and the add-on's connected armature.

pub mod skeleton;

pub use skeleton::{Animation, BodySpec, Bone, BoneSpec, Dof, JointModel, MarkerAttach, Skeleton};
