//! Full-body marker-set skeletons: the standard sets as complete trees of
//! bones, resolved against a take's labels into a `BodySpec`.

use crate::kinematic::JointModel;

/// The anatomical full-body tree every full-body set and the synthetic
/// humanoid (`crate::synth::humanoid`) use: (bone, parent, joint model),
/// parents first. Hips, shoulders, the spine (pelvis–thorax), neck, ankles
/// and wrists are spherical; knees and elbows flexion plus one more
/// rotation (`Hinge2`: the knee's axial rotation, the forearm's
/// pronation).
pub const FULL_BODY: [(&str, Option<&str>, JointModel); 15] = [
    ("pelvis", None, JointModel::Free),
    ("thorax", Some("pelvis"), JointModel::Spherical),
    ("head", Some("thorax"), JointModel::Spherical),
    ("L_thigh", Some("pelvis"), JointModel::Spherical),
    ("L_shank", Some("L_thigh"), JointModel::Hinge2),
    ("L_foot", Some("L_shank"), JointModel::Spherical),
    ("R_thigh", Some("pelvis"), JointModel::Spherical),
    ("R_shank", Some("R_thigh"), JointModel::Hinge2),
    ("R_foot", Some("R_shank"), JointModel::Spherical),
    ("L_upper_arm", Some("thorax"), JointModel::Spherical),
    ("L_forearm", Some("L_upper_arm"), JointModel::Hinge2),
    ("L_hand", Some("L_forearm"), JointModel::Spherical),
    ("R_upper_arm", Some("thorax"), JointModel::Spherical),
    ("R_forearm", Some("R_upper_arm"), JointModel::Hinge2),
    ("R_hand", Some("R_forearm"), JointModel::Spherical),
];
