//! A warning when mirrored bones of the fitted skeleton differ in length
//! (issue #17: never a rig with a silently wrong limb).
//!
//! Bones named `L_x` and `R_x` (the spelling of the marker sets'
//! skeletons, `segments::skeletons`) are the two sides of one body, so
//! their joints should sit at about the same distance from their parents'
//! origins (`Bone::offset`: the thigh's offset is the hip from the pelvis
//! origin, the shank's the knee from the hip, the upper arm's the shoulder
//! from the thorax origin). Adults' long bones differ left to right by a
//! few per cent; this fit's own differences on the symmetric synthetic
//! humanoid (`examples/humanoid_fit`, seeds 1–10, 22 Dec 2026) reach 9.4 %
//! (seed 7's forearms −7.3 / +2.1 %, seed 10's thighs −7.0 / +2.3). A
//! difference above `SYMMETRY_WARN` is outside both: a joint centre on one
//! side is likely misplaced. Measured on CMU 01_01 (22 Dec 2026): the
//! shoulders from the thorax origin 511 / 418 mm (18 %: the left one lands
//! 20 mm from LSHO, the right 130 mm) were named until `init`'s shoulder
//! rule (now 464 / 451 mm, 2.9 %: nothing is named); before `init`'s
//! split rule prior the shanks 568 / 457 mm (20 %) were too.

use crate::kinematic::skeleton::Skeleton;

/// The words every symmetry warning carries (what callers and tests match).
pub const SYMMETRY_MARK: &str = "a joint centre on one side is likely misplaced";

/// Relative left–right difference, |a − b| / max(a, b), above which a pair
/// is named (module docs).
pub const SYMMETRY_WARN: f64 = 0.15;

/// The (left, right) bone index pairs `L_x` / `R_x` that both have a parent.
pub fn mirrored_pairs(skeleton: &Skeleton) -> Vec<(usize, usize)> {
    let bones = &skeleton.bones;
    bones
        .iter()
        .enumerate()
        .filter(|(_, b)| b.parent.is_some())
        .filter_map(|(l, b)| {
            let x = b.name.strip_prefix("L_")?;
            let r = bones
                .iter()
                .position(|o| o.parent.is_some() && o.name.strip_prefix("R_") == Some(x))?;
            Some((l, r))
        })
        .collect()
}

/// One warning per mirrored pair whose offsets differ by more than
/// `SYMMETRY_WARN`.
pub fn symmetry_warnings(skeleton: &Skeleton, mm_per_unit: f64) -> Vec<String> {
    let bones = &skeleton.bones;
    mirrored_pairs(skeleton)
        .into_iter()
        .filter_map(|(l, r)| {
            let (a, b) = (bones[l].offset.norm(), bones[r].offset.norm());
            let rel = (a - b).abs() / a.max(b);
            (rel > SYMMETRY_WARN).then(|| {
                let parent = |i: usize| {
                    bones[bones[i].parent.expect("paired bones have parents")]
                        .name
                        .as_str()
                };
                format!(
                    "bones {} / {}: their joints sit {:.0} / {:.0} mm from their parents' \
                     ({} / {}) origins, {:.0} % apart (more than {:.0} %): {SYMMETRY_MARK}",
                    bones[l].name,
                    bones[r].name,
                    a * mm_per_unit,
                    b * mm_per_unit,
                    parent(l),
                    parent(r),
                    100.0 * rel,
                    100.0 * SYMMETRY_WARN
                )
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematic::skeleton::{Bone, Dof};
    use nalgebra::Vector3;

    fn bone(name: &str, parent: Option<usize>, length: f64) -> Bone {
        Bone {
            name: name.into(),
            parent,
            dof: if parent.is_none() {
                Dof::Free
            } else {
                Dof::Spherical
            },
            offset: Vector3::new(0.0, 0.0, -length),
            tail: Vector3::zeros(),
        }
    }

    #[test]
    fn a_pair_past_the_bound_is_named_and_one_within_it_is_not() {
        let sk = Skeleton {
            bones: vec![
                bone("pelvis", None, 0.0),
                bone("L_thigh", Some(0), 100.0),
                bone("R_thigh", Some(0), 100.0),
                bone("L_shank", Some(1), 400.0),
                bone("R_shank", Some(2), 460.0),
                bone("L_foot", Some(3), 400.0),
                bone("R_foot", Some(4), 480.0),
            ],
        };
        assert_eq!(mirrored_pairs(&sk), vec![(1, 2), (3, 4), (5, 6)]);
        // 13 % and 16.7 %: only the feet.
        let w = symmetry_warnings(&sk, 1.0);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(w[0].starts_with("bones L_foot / R_foot:"), "{}", w[0]);
        assert!(
            w[0].contains("400 / 480 mm") && w[0].contains("17 %"),
            "{}",
            w[0]
        );
        // In metres the same numbers in mm.
        let m = Skeleton {
            bones: sk
                .bones
                .iter()
                .map(|b| Bone {
                    offset: b.offset / 1000.0,
                    ..b.clone()
                })
                .collect(),
        };
        assert_eq!(symmetry_warnings(&m, 1000.0), w);
    }
}
