//! The articulated skeleton (issue #17): bones in a tree, each moved by its
//! joint's degrees of freedom, with constant offsets, and its animation as
//! per-frame local rotations plus a root translation.
//!
//! `skeleton` is the contract shared by everything that makes or consumes an
//! articulated body: the whole-body solver (`fit`), the synthetic humanoid
//! (`crate::synth::humanoid`), the standard marker sets' skeletons
//! (`crate::segments::skeletons`), BVH (`crate::export::bvh`), the rig writer
//! and the add-on's connected armature.
//!
//! The solver: `fit` (entry, options, outputs), `init` (initialisation and
//! gauge), `track` (per-frame rigid tracks for the initialisation),
//! `problem` (residuals, Jacobians, Schur step), `params` (layout, state,
//! step), `hip_regression` (Harrington 2007), `joint_width` (centres
//! from joint markers: Plug-in Gait's rules with anthropometric widths)
//! `soft` (the quadratic soft tissue per frame on bones with ≥ 4
//! markers), `reweight` (per-marker weights by reweighted rounds) and
//! `drift` (a warning when a rule's joint centre slides off its markers),
//! `symmetry` (a warning when mirrored bones differ in length).

pub mod coarse;
pub mod drift;
pub mod fit;
pub mod hip_regression;
pub mod init;
pub mod joint_width;
pub mod params;
pub mod problem;
pub mod reweight;
pub mod skeleton;
pub mod soft;
pub mod symmetry;
pub mod track;

pub use fit::{fit_articulated, ArticulatedFit, ArticulatedOptions};
pub use joint_width::JointWidths;
pub use reweight::{ReweightKind, ReweightOptions, Reweighting};
pub use skeleton::{Animation, BodySpec, Bone, BoneSpec, Dof, JointModel, MarkerAttach, Skeleton};
pub use soft::{SoftBone, SoftTissueFit, SoftTissueOptions};
