//! The whole-body kinematic fit (issue #17): one articulated skeleton
//! fitted to the whole take at once (multi-body kinematic optimisation,
//! Lu & O'Connor 1999), on the reusable LM (`crate::solver`).
//!
//! Minimises ½ Σ_i Σ_k |T_b(k)(i)·m_k − y_k(i)|² over the visible samples
//! (`problem`), with per-frame root translation and joint rotations
//! eliminated by Schur (`solver::dynamic`), and shared bone offsets,
//! marker offsets and hinge axes in the reduced system; the gauge is
//! fixed by linear rows (`init`), the hips of a pelvis with ASIS/PSIS
//! markers carry the Harrington prior (`hip_regression`) with weight
//! `hip_prior_weight` per frame (the prior counts like that fraction of a
//! marker seen at the regression centre in every frame).
//!
//! **Soft tissue** (`soft_tissue`, off by default): on bones with ≥ 4
//! markers the paper's quadratic deformation per frame with the prior
//! toward rigid (`soft`), fitted by block-coordinate descent on one joint
//! objective J after the rigid fit: per round (a) the per-frame
//! coefficients given the body, (b) the body LM on the de-deformed targets;
//! J is recorded after each half-step and a (b) that raises it is not kept,
//! so J never increases (`SoftTissueFit::costs`); `rounds` 0 runs one (a)
//! and leaves the rigid fit as it is (the shape keys of a body rig,
//! `SoftTissueOptions::shape_keys`). The residuals reported
//! are those of the deformed model. Measured (18 Dec 2026): on the 26
//! bone-pin segments (`docs/bonepins.md`, knee hinge2) ρ = 0.03 gives
//! 4.76° / 9.62 mm against the rigid body's 4.83° / 9.78 (Kabsch 4.90° /
//! 10.24), but with ρ chosen leave one lab out 4.85° / 9.88; on the
//! synthetic chains (`tests/body_articulated.rs`) 1.40° / 2.62 mm against
//! the rigid body's 1.07° / 2.47. Hence off by default. It costs 1 + up to
//! `rounds` runs of the LM.
//!
//! **Coarse to fine** (`coarse_to_fine`, on by default; takes of ≥ 400
//! frames, 2·`coarse::SUBSAMPLE_FRAMES`): the LM first fits every k-th frame (`coarse`), then the full
//! take from there; `max_iterations` bounds the work of both.
//! **Reweighting** (`reweight`, covariance by default since 22 Dec 2026,
//! session 14; `ArticulatedOptions::unweighted` without): per-marker inverse
//! covariances of the residual in the bone frame (the paper's Sec. 2.3
//! weights) by reweighted rounds after the unweighted fit (`reweight`).
//! Measured 22 Dec 2026 (default floor 0.1): bone pins 4.63° / 9.38 mm
//! with the floor chosen leave one lab out, 4.60° / 9.32 at the default
//! (unweighted 4.83° / 9.79, Kabsch 4.90° / 10.24); chains and humanoid
//! (poses, centres, lengths) better; numbers in `kinematic::reweight`.
//!
//! Measured (18 Dec 2026, `examples/body_speed --cmu`, release, 2 cores,
//! load ≈ 2): CMU 01_01 (15 bones, 41 markers, 2751 frames) 13.9 s wall,
//! 24.7 s CPU, stopped at the 50-iteration limit (cost 8.78e7 → 1.77e6,
//! still falling ≈ 0.1 % an iteration; bone RMS 1.9–8.5 mm). The step is
//! block-sparse (`problem`): 0.18–0.20 ms CPU per frame and iteration on
//! the humanoid, flat from 500 to 50,000 frames. Bone pins:
//! `docs/bonepins.md`.
//!
//! Why it stops at the limit (19 Dec 2026, per-block step norms of the LM
//! rows): the tail is not over-damped (λ 2e-5–2e-4 of the Marquardt
//! scale, gain ratio ≈ 0.6 by the λ updates: near Gauss–Newton steps) but slides along
//! near-null directions: in iterations 20–50 the forearms' marker offsets
//! move 14–20 mm an iteration as a rigid rotation of the forearm's marker
//! cloud (about the hinge2's second axis, then about axes 60° from it),
//! compensated by every frame's θ1, θ2 and the hand's rotation (one
//! marker, FIN). That is the second axis turning relative to the markers
//! (the gauge row fixes only the component along it), poorly determined by
//! a walk. Fixing all three components (an experiment, not kept) removes
//! that slide but leaves others: cost 1.793e6 at 50 iterations, worse.
//! Run to 400 iterations from the initialisation the fit reaches 1.7350e6
//! (still 1e-7 an iteration above the 1e-8 function tolerance), with the
//! bone table of the coarse-to-fine fit below; today's 50-iteration table
//! is a point on the way (its L_forearm 4.09 mm is not the minimum's 5.09).
//!
//! With the coarse start (19 Dec 2026, `body_speed --cmu`, before/after
//! back to back, load 6–7): the subsample (306 frames, k = 9) takes its
//! 50 iterations (worth 6 full ones), the full LM the remaining 44: cost
//! 1.7691e6 → 1.7355e6 (the 400-iteration minimum within 0.03 %; the full
//! LM passes 1.7691e6 at its 11th iteration, ≈ 17 full iterations' work
//! in all against 50), wall 47.6 → 45.2 s, CPU 31.7 → 29.8 s; bone RMS
//! lower on 13 of 15 bones (L_upper_arm 7.85 → 7.33 mm), L_forearm 4.09 →
//! 5.09 (the minimum's), L_hand 1.87 → 1.88. Still at the iteration limit,
//! so the < 5 s bar is not met: at 0.2 ms per frame-iteration it allows
//! ≈ 15–18 iterations' work, and no stopping rule is met that early.
//!
//! Since 22 Dec 2026 the coarse stage may use half the budget's work
//! (`coarse::coarse_iterations`; it was capped at `max_iterations` of its
//! own, worth 6 full ones): on CMU 01_01 it converges in 151 subsample
//! iterations (worth 17) and the full LM after 20 more, by the function
//! tolerance, in 11.6 s wall / 21.1 s CPU (17.2 / 31.8 s at the limit
//! before, same machine, idle); the cost 1.8127e6 includes `init`'s split
//! rule prior (with the old prior: 1.7310e6 converged against 1.7311e6 at
//! the limit). The humanoid's 200 frames have no coarse stage. Later that
//! day the step got cheaper per iteration (`problem`, "Measured": one
//! triangle of the symmetric products, one marker pass in the
//! back-substitution): the same 151 + 20 iterations and cost 1.8127e6 at
//! 14 % less CPU back to back twice under load 7–8 (20.5 / 19.8 → 17.5 /
//! 17.2 s), less near idle (load 1.7–1.9: 12.6 / 13.3 → 12.1 / 11.9 s
//! wall, 23.0 / 24.3 → 22.6 / 21.9 s CPU). More coarse levels, a pose solve before the
//! full LM and extrapolated steps were measured and not kept (`coarse`):
//! every level ends in its own ≈ 20-iteration tail, so the bar stays unmet.
//! With the knee rules' chord and the shoulder rule (`joint_width`, same
//! day) CMU's objective changed (shoulder priors; cost 2.070e6): coarse 97
//! + full 17 iterations, 8.3–8.7 s wall, 16.6 s CPU on the idle machine.
//!
//! The tail is not cut by stopping or damping it (22 Dec 2026,
//! `examples/humanoid_fit`, seeds 1–10): Ceres' default function tolerance
//! 1e-6 stops 1 of 10 seeds before the limit, 1e-5 stops 2, with the same
//! centres, lengths and poses to the printed digits (the cost still falls
//! by more than 1e-5 an iteration at the 50th). Holding every marker
//! offset near its initial value by a Tikhonov prior of weight w per frame
//! (an experiment, not kept) makes the LM converge (w = 1e-3: 9 of 10 by
//! the function tolerance, 13–34 iterations, mean 24) but costs the pose:
//! 1.48° / 2.18 mm → 2.07° / 2.56 (0.96 of Kabsch in rotation; w = 1e-2
//! 2.38° / 3.12): the slide of the offsets in the tail is what brings the
//! bones onto the bone poses. A shorter tail needs better steps along the
//! curved valley (e.g. geodesic acceleration), not an earlier stop.
//!
//! **Function tolerance 1e-5** (since 22 Dec 2026, session 14; 1e-6,
//! Ceres' default, before, and 1e-8 until session 11). On CMU 01_01
//! (`body_speed --cmu`, idle, 3 runs each) the LM's last iterations at
//! 1e-6 each lowered the cost by 1e-5 to 5e-7 of itself: 72 + 8 iterations
//! against 65 + 6 at 1e-5, the same cost 2.0699e6, every bone length and
//! joint-marker distance within 0.1 mm; wall 3.5 → 2.9 s. Reweighted
//! (covariance, the rounds on the subsample, `reweight`) the rounds'
//! LMs stop earlier too: 4 rounds in 129 → 68 iterations, the whole take
//! 14 → 7, lengths within 0.2 mm, wall 7.6–8.9 → 4.5–4.7 s. The humanoid
//! (`humanoid_fit`, 200 frames, no coarse stage; most seeds at the
//! 50-iteration limit) barely moves: 48.1 → 46.4 iterations on average,
//! bone pose 1.46° → 1.45° (2.15 mm), centres and lengths the same
//! (6.6 mm, 4.05 %); reweighted 19.0 → 11.3 iterations, 0.77° / 0.92 →
//! 0.78° / 0.93 mm, 4.9 mm, 2.75 %. The bone pins (`bonepin_body`, all
//! columns: 49 s) are unchanged within 0.07 mm: body hinge2 4.83° / 9.79,
//! reweighted f = 0.03 / 0.1 / 0.3 4.62° / 9.34, 4.61° / 9.27, 4.60° /
//! 9.31 (at 1e-6 4.61° / 9.40, 4.60° / 9.31, 4.59° / 9.33), leave one
//! lab out 4.65° / 9.33 (4.63° / 9.36). Stopping only the rounds at 1e-4
//! is not the same: their weights are then those of an unconverged fit,
//! and the whole take's LM runs 35 iterations (10.0 s).
//!
//! Before, at 1e-6 (1e-8 until 22 Dec 2026, session 11). On CMU 01_01, whose LM does converge, the last iterations
//! at 1e-8 bought a relative cost decrease of 4e-6 in all: 97 + 17
//! iterations, cost 2.069890e6, against 83 + 7 and 2.0699e6 at 1e-6, with
//! the same bone lengths and joint-marker distances to 0.1 mm (L_shank
//! 433.5, L_forearm 340.5 mm; LKNE 54.7 mm from its centre). Wall time on
//! the idle machine 6.5–7.3 → 4.4–5.2 s (`body_speed --cmu`, 8.9 s CPU).
//! The humanoid (10 seeds) is unchanged to the printed digits (8 of 10
//! seeds at the 50-iteration limit either way), and so are the bone pins
//! (`examples/bonepin_body`: 26 segments 4.83° / 9.79 mm, reweighted 4.60°
//! / 9.32, leave one lab out 4.63° / 9.38; the FOROIT hip 20.3 → 19.9 mm).
//! The coarse stage keeps the full LM's tolerance: stopping it at 1e-4
//! or 1e-3 leaves the full LM 19 or 36 iterations (6.9 / 10.0 s).
//!
//! **Measured widths on the humanoid** (22 Dec 2026, session 11;
//! `humanoid_fit --measured`: `SyntheticHumanoid::subject`, the knee,
//! ankle and elbow widths a lab measures, to ± 3 mm): mean centre 6.6 →
//! 6.4 mm, worst centre per seed 15.2 → 13.9 (largest 21.2 → 18.5), worst
//! length 4.05 → 3.84 % (largest 7.28 → 7.29: the SCoRE forearm, no width
//! rule), pose 1.46° / 2.15 → 1.45° / 2.15 mm; left knees 11.0 → 8.9 mm,
//! ankles 8.4 / 10.4 → 7.5 / 9.4, but right knees 7.9 → 10.3: their
//! lateral (x) error is −8 mm on average already at the initialisation,
//! so with the width right the rule's other inputs (the fitted flexion
//! axis, the hip it takes the chord from, KNE's ± 4 mm placement) set
//! the knee error; the anthropometric width (≈ 5 mm wider than the
//! generator's nominal knee) had offset that on the right.
//!
//! **What bounds the humanoid's bone lengths** (22 Dec 2026, session 13;
//! `humanoid_fit`, seeds 1–10, worst bone length per seed, mean and
//! largest; issue #17 asks within 2 %). Not the solver: with rigid bones
//! and no noise (`--soft-tissue 0 --iterations 400`) and both priors
//! weak (`--marker-prior 1e-5 --hip-prior 1e-5`) the fit recovers the
//! skeleton, 0.05 % (0.10), mean centre 0.1 mm. At the default priors the
//! same rigid take gives 2.00 % (4.44), mean centre 3.4 mm, nonzero cost:
//! the joint-marker priors hold each rule's centre, and the rules are off
//! by the fitted axes they lean on (the ankles 2–8 mm high in the shank,
//! so the shanks −1 to −2 %); the joint-marker prior alone weak gives
//! 0.34 % (0.64), the hip prior alone 1.72 %. With the 15 mm soft tissue
//! the priors are what hold the lengths, and weaker is worse: 0.05
//! (default) 4.05 % (7.28), 0.01 4.70 % (9.07), 0.001 11.45 % (18.78).
//! Holding the joint-marker centre only along its width direction
//! (marker → centre; an experiment, not kept): rigid 1.38 %, soft 5.55 %
//! (with 0.3 of the weight across it: 1.42 % / 4.37 %). More frames help
//! a little (1000 frames: 3.11 % (5.20), mean centre 5.2 mm), and the
//! reweighted fit at its floor of 0.1 more (2.75 % (4.72), `reweight`).
//! The rules applied again in the fitted skeleton (its axes, proximal
//! centres and marker offsets; the medial side taken from the fitted
//! centre, since the midline's sign rule put seed 3's ankles lateral with
//! the fitted axes) and the body refitted (an experiment, commit 25f8019,
//! reverted): rigid 2.00 → 1.60 % (two passes 1.58), soft 4.05 → 3.82 %
//! (mean centre 6.6 → 6.2 mm), reweighted 2.75 → 2.68 % at one more LM:
//! the rules' own errors (the anthropometric widths, the placement) stay.
//! So within 2 % under soft tissue needs rules closer to the truth or a
//! soft-tissue model the fit can identify; the priors' weight is not it.
//!
//! **Humanoid** (`examples/humanoid_fit`, seeds 1–10, 200 frames, merged
//! main 19 Dec 2026): mean joint-centre error over the 14 joints 8.4 mm
//! (10.2 on 18 Dec, 14.7 before the joint-marker rule of `joint_width`),
//! hands 6.8 / 6.0 mm (15.6 / 15.5), bone pose 1.48° / 2.18 mm against
//! Kabsch's 2.14° / 3.84 (31 % / 43 % below), worst bone length per seed
//! 2.7–8.2 % (thighs and forearms: the knee rule's centre and a knee axis
//! 13–24° off move it along the thigh); 9 of 10 seeds at the 50-iteration
//! limit (3 on 18 Dec). What changed: `init`'s wrist prior holds the
//! centre's offset from the WRA/WRB markers it was placed from (it held the
//! offset from the first elbow estimate: forearms 5–12 % short, seed 5's
//! elbow 46.8 mm off, now 6.5) and pass two carries the ankle rule's point
//! into the re-tracked shank frame. With `reweight` (covariance, default
//! floor): mean centre 7.2 mm, bone pose 1.08° / 1.38 mm (50 % / 36 % of
//! Kabsch), worst length 2.7–8.1 %, 5 of 10 at the limit.

use crate::error::{Error, Result};
use crate::joints::JointOptions;
use crate::kinematic::coarse::coarse_start;
use crate::kinematic::drift::{drift_warnings, relative_to_markers, PlacedBy};
use crate::kinematic::init::{initialise, InitOptions};
use crate::kinematic::joint_width::JointWidths;
use crate::kinematic::params::{local_rotation, BodyState, Kind, Layout};
use crate::kinematic::problem::{marker_rows, pose, BodyProblem};
use crate::kinematic::problem::{Prior, Ref};
use crate::kinematic::reweight::{ReweightOptions, Reweighting};
use crate::kinematic::skeleton::{
    Animation, BodySpec, Bone, Dof, JointModel, MarkerAttach, Skeleton,
};
use crate::kinematic::soft::{SoftTissueFit, SoftTissueOptions};
use crate::kinematic::symmetry::symmetry_warnings;
use crate::markers::Positions;
use crate::progress::FitProgress;
use crate::solver::{minimize, MinimizerOptions, Summary};
use nalgebra::{Matrix3, Vector3};

/// Options of `fit_articulated`; checked by `validate` only.
#[derive(Clone, Debug)]
pub struct ArticulatedOptions {
    pub max_iterations: usize,
    /// Relative cost decrease below which the LM stops (default 1e-5;
    /// module docs, "Function tolerance 1e-5").
    pub function_tolerance: f64,
    pub parameter_tolerance: f64,
    pub gradient_tolerance: f64,
    /// Weight of the hip-regression prior per frame (0 turns it off).
    pub hip_prior_weight: f64,
    /// Weight per frame of the prior keeping a joint centre placed from a
    /// joint marker (bones with 1–2 markers, no SCoRE) near that marker.
    pub marker_prior_weight: f64,
    /// Millimetres per capture unit (the regression is in mm).
    pub mm_per_unit: f64,
    /// SCoRE/SARA thresholds for the initial joint centres.
    pub joints: JointOptions,
    /// The quadratic soft-tissue term on bones with enough markers (module
    /// docs, `kinematic::soft`); None: rigid bones.
    pub soft_tissue: Option<SoftTissueOptions>,
    /// Start the full LM from a fit on every k-th frame (`coarse`; takes
    /// of ≥ 2·`coarse::SUBSAMPLE_FRAMES` frames). `max_iterations` then
    /// bounds the work of both stages in full-take iterations.
    pub coarse_to_fine: bool,
    /// Per-marker weights by reweighted rounds after the unweighted fit
    /// (`kinematic::reweight`; default covariance weights, `Some(
    /// ReweightOptions::default())`); None: unweighted (`unweighted`). With `soft_tissue` only
    /// at its `rounds` 0 (the half-step of a body rig's shape keys, run on
    /// the reweighted fit).
    pub reweight: Option<ReweightOptions>,
    /// The subject's measured joint widths for the joint-marker rules
    /// (`joint_width::JointWidths`, e.g. from `Capture::subject`); none
    /// given: the anthropometric proportions.
    pub joint_widths: JointWidths,
    /// Elastic knees and elbows: weight w of the prior w·d on each hinge
    /// and hinge2 joint's per-frame translation d (`kinematic::params`,
    /// "Joint laxity"); None: ideal joints (bones that stay attached, as a
    /// rig needs). With `reweight`, the rounds' objective is the markers'
    /// alone. Measured on the bone pins (`docs/bonepins.md`, "Elastic
    /// knees"): held out, no better than the ideal joints (4.63° / 9.53 mm
    /// against 4.60° / 9.32, reweighted), so off.
    pub joint_laxity: Option<f64>,
    /// Hinge and hinge2 centres that move with the flexion angle θ along a
    /// path o + A₁θ + A₂θ² fitted over the take (`kinematic::params`,
    /// "Centre translation with flexion"), with a ridge prior of this
    /// weight per frame on A; None: fixed centres. On the humanoid
    /// (`humanoid_fit --flexion W`, 10 seeds, 22 Dec 2026), whose soft
    /// tissue grows with the joint angles: w = 0.01 worst length 4.86 %,
    /// bone pose 1.41° / 2.75 mm; w = 0.1 3.75 %, 1.41° / 2.46; against
    /// fixed centres' 4.05 %, 1.46° / 2.15: off.
    pub flexion_translation: Option<f64>,
}

impl Default for ArticulatedOptions {
    fn default() -> Self {
        ArticulatedOptions {
            max_iterations: 50,
            function_tolerance: 1e-5,
            parameter_tolerance: 1e-10,
            gradient_tolerance: 1e-10,
            hip_prior_weight: 0.05,
            marker_prior_weight: 0.05,
            mm_per_unit: 1.0,
            joints: JointOptions::default(),
            soft_tissue: None,
            coarse_to_fine: true,
            reweight: Some(ReweightOptions::default()),
            joint_widths: JointWidths::default(),
            joint_laxity: None,
            flexion_translation: None,
        }
    }
}

impl ArticulatedOptions {
    /// The defaults without per-marker weights (`reweight` None): the
    /// unweighted body fit, the default until 22 Dec 2026 (session 14).
    pub fn unweighted() -> Self {
        ArticulatedOptions {
            reweight: None,
            ..Self::default()
        }
    }
    pub fn validate(&self) -> Result<()> {
        self.minimizer().validate()?;
        if self.max_iterations == 0 {
            return Err(Error::invalid("max_iterations must be at least 1"));
        }
        for (name, v) in [
            ("hip_prior_weight", self.hip_prior_weight),
            ("marker_prior_weight", self.marker_prior_weight),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(format!(
                    "{name} must be a non-negative finite number, got {v}"
                )));
            }
        }
        let w = &self.joint_widths;
        for (joint, pair) in [("knee", w.knee), ("ankle", w.ankle), ("elbow", w.elbow)] {
            for (side, v) in ["left", "right"].iter().zip(pair) {
                if v.is_some_and(|v| !(v.is_finite() && v > 0.0)) {
                    return Err(Error::invalid(format!(
                        "joint_widths: the {side} {joint} width must be a positive number \
                         of millimetres, got {}",
                        v.unwrap()
                    )));
                }
            }
        }
        if !(self.mm_per_unit.is_finite() && self.mm_per_unit > 0.0) {
            return Err(Error::invalid(format!(
                "mm_per_unit must be positive, got {}",
                self.mm_per_unit
            )));
        }
        if let Some(s) = &self.soft_tissue {
            s.validate()?;
        }
        // The knee models (`kinematic::params`): a positive weight each,
        // and not with the soft tissue (a combination never measured).
        for (name, weight) in [
            ("joint_laxity", self.joint_laxity),
            ("flexion_translation", self.flexion_translation),
        ] {
            let Some(w) = weight else { continue };
            if !(w.is_finite() && w > 0.0) {
                return Err(Error::invalid(format!(
                    "{name} must be a positive finite weight, got {w}"
                )));
            }
            if self.soft_tissue.is_some() {
                return Err(Error::invalid(format!(
                    "{name} and soft_tissue cannot both be set"
                )));
            }
        }
        if let Some(r) = &self.reweight {
            r.validate()?;
            // Soft tissue's rounds 0 (a body rig's shape keys) is one
            // half-step after the (reweighted) rigid fit, so the two
            // compose; its rounds refit the body unweighted.
            if self.soft_tissue.as_ref().is_some_and(|s| s.rounds > 0) {
                return Err(Error::invalid(
                    "reweight and soft_tissue with rounds ≥ 1 cannot both be set \
                     (soft_tissue rounds 0, the shape keys' half-step, can); reweight \
                     is on by default: start from ArticulatedOptions::unweighted()",
                ));
            }
        }
        Ok(())
    }
    /// The initialisation's share of these options (`kinematic::init`).
    pub fn init_options(&self) -> InitOptions<'_> {
        InitOptions {
            joints: &self.joints,
            hip_prior_weight: self.hip_prior_weight,
            marker_prior_weight: self.marker_prior_weight,
            mm_per_unit: self.mm_per_unit,
            widths: &self.joint_widths,
        }
    }
    fn minimizer(&self) -> MinimizerOptions {
        MinimizerOptions {
            max_iterations: self.max_iterations,
            function_tolerance: self.function_tolerance,
            parameter_tolerance: self.parameter_tolerance,
            gradient_tolerance: self.gradient_tolerance,
            cost_floor: 0.0,
        }
    }
}

/// A fitted articulated body.
#[derive(Clone, Debug)]
pub struct ArticulatedFit {
    pub animation: Animation,
    pub markers: Vec<MarkerAttach>,
    /// RMS residual per attached marker (same order), capture units.
    pub marker_rms: Vec<f64>,
    /// RMS residual of each bone's markers (NaN for a bone without).
    pub bone_rms: Vec<f64>,
    pub summary: Summary,
    pub warnings: Vec<String>,
    /// Where each bone's initial joint centre came from: "root", "score",
    /// "regression" or "marker".
    pub centre_source: Vec<String>,
    /// Per deforming bone, its local marker frame and per-frame quadratic
    /// coefficients (with `ArticulatedOptions::soft_tissue`).
    pub soft_tissue: Option<SoftTissueFit>,
    /// The coarse stage's LM on the subsample (`coarse`), if it ran.
    pub coarse: Option<Summary>,
    /// What the reweighted rounds did (with `ArticulatedOptions::reweight`).
    pub reweighting: Option<Reweighting>,
    /// The measured joint widths the joint-marker rules take in place of
    /// the anthropometric proportions: those given whose lateral marker is
    /// attached (`JointWidths::used_by`; Plug-in Gait names, mm); empty
    /// when none was given or none applies.
    pub joint_widths: Vec<(String, f64)>,
}

/// Checks the spec against the take and the joint models.
fn check_spec(positions: &Positions, spec: &BodySpec) -> Result<()> {
    if spec.labels.len() != positions.markers() {
        return Err(Error::invalid(format!(
            "body spec has {} labels, the take has {} marker columns",
            spec.labels.len(),
            positions.markers()
        )));
    }
    spec.validate()?;
    if positions.frames() < 2 {
        return Err(Error::invalid(format!(
            "a body fit needs at least 2 frames, got {}",
            positions.frames()
        )));
    }
    for (b, bone) in spec.bones.iter().enumerate() {
        match (b, bone.joint) {
            (0, JointModel::Free | JointModel::Auto) => {}
            (0, j) => {
                return Err(Error::invalid(format!(
                    "body root '{}' must have a free joint, got {}",
                    bone.name,
                    j.as_str()
                )))
            }
            (_, JointModel::Free) => {
                return Err(Error::invalid(format!(
                    "body bone '{}': only the root has a free joint",
                    bone.name
                )))
            }
            _ => {}
        }
        let leaf = !spec.bones.iter().any(|o| o.parent == Some(b));
        if bone.markers.is_empty() && leaf {
            return Err(Error::invalid(format!(
                "body bone '{}' has no markers and no children: nothing places it",
                bone.name
            )));
        }
    }
    Ok(())
}

/// Fit `spec`'s skeleton to the take (module docs).
pub fn fit_articulated(
    positions: &Positions,
    spec: &BodySpec,
    options: &ArticulatedOptions,
    progress: Option<&FitProgress>,
) -> Result<ArticulatedFit> {
    options.validate()?;
    check_spec(positions, spec)?;
    if let Some(p) = progress {
        p.begin(1);
        p.segment_started("body");
    }
    let mut init = initialise(positions, spec, &options.init_options())?;
    if let Some(w) = options.joint_laxity {
        init.layout = init.layout.with_laxity(w);
        init.state.frames.lax = vec![Vector3::zeros(); positions.frames() * spec.bones.len()];
    }
    if let Some(w) = options.flexion_translation {
        init.layout = init.layout.with_flexion_translation();
        let weight = (w * positions.frames() as f64).sqrt();
        for b in (0..spec.bones.len()).filter(|&b| init.layout.bones[b].flex_col.is_some()) {
            for j in 0..2 {
                init.priors.push(Prior {
                    terms: vec![(Ref::Flexion(b, j), Matrix3::identity())],
                    target: Vector3::zeros(),
                    weight,
                });
            }
        }
    }
    let mut problem = BodyProblem {
        layout: &init.layout,
        positions,
        priors: init.priors.clone(),
        factors: None,
    };
    let rule_before = relative_to_markers(&init.layout, &init.state, &init.rule_columns);
    let score_before = relative_to_markers(&init.layout, &init.state, &init.score_columns);
    let mut x = init.state;
    let callback = |_: usize, _: f64| progress.map_or(true, |p| p.iteration());
    let mut minimizer = options.minimizer();
    let mut coarse = match options.coarse_to_fine {
        true => coarse_start(
            &init.layout,
            positions,
            &init.priors,
            &mut x,
            &minimizer,
            options.reweight.as_ref(),
            &callback,
        )?,
        false => None,
    };
    if let Some(c) = &coarse {
        minimizer.max_iterations = minimizer.max_iterations.saturating_sub(c.worth).max(1);
    }
    // Reweighted on the coarse subsample (`coarse`, "Reweighting on the
    // subsample"): its weights carried to the whole take, one weighted LM.
    let coarse_weights = coarse.as_mut().and_then(|c| c.reweighting.take());
    let factors = coarse_weights
        .as_ref()
        .map(|r| r.factors(&init.layout, &x, positions));
    problem.factors = factors.as_ref();
    let mut summary = minimize(&mut problem, &mut x, &minimizer, &callback)?;
    let mut reweighting = coarse_weights;
    if let (Some(o), None) = (&options.reweight, &reweighting) {
        let (last, r) = crate::kinematic::reweight::run(
            &init.layout,
            positions,
            &init.priors,
            &mut x,
            o,
            &options.minimizer(),
            &callback,
        )?;
        summary = last.unwrap_or(summary);
        reweighting = Some(r);
    }
    let mut soft = None;
    if let Some(o) = &options.soft_tissue {
        let mut s = SoftTissueFit::new(&init.layout, &x, o, positions.frames());
        if !s.bones.is_empty() {
            let bcd = Rounds {
                layout: &init.layout,
                positions,
                priors: &init.priors,
                options: o,
            };
            if o.rounds == 0 {
                bcd.half_step(&x, &mut s);
            } else if let Some(last) = bcd.run(&mut x, &mut s, &options.minimizer(), &callback)? {
                summary = last;
            }
        }
        soft = Some(s);
    }
    let mut warnings = init.warnings;
    for (columns, before, by) in [
        (&init.rule_columns, &rule_before, PlacedBy::Rule),
        (&init.score_columns, &score_before, PlacedBy::Score),
    ] {
        warnings.extend(drift_warnings(
            spec,
            columns,
            by,
            before,
            &relative_to_markers(&init.layout, &x, columns),
            options.mm_per_unit,
        ));
    }
    if !summary.converged() {
        warnings.push(format!("body fit: {}", summary.message));
    }
    let targets = soft
        .as_ref()
        .map(|s| s.targets(&init.layout, &x, positions));
    let (marker_rms, bone_rms) = residuals(
        &init.layout,
        &x,
        targets.as_ref().unwrap_or(positions),
        spec.bones.len(),
    );
    let animation = animation(&init.layout, &x, spec, positions)?;
    warnings.extend(symmetry_warnings(&animation.skeleton, options.mm_per_unit));
    let markers: Vec<MarkerAttach> = (0..init.layout.marker_bone.len())
        .map(|k| MarkerAttach {
            label: spec.labels[init.layout.marker_column[k]].clone(),
            bone: init.layout.marker_bone[k],
            offset: x.shared.markers[k],
        })
        .collect();
    let attached: Vec<String> = markers.iter().map(|m| m.label.clone()).collect();
    let fit = ArticulatedFit {
        animation,
        markers,
        marker_rms,
        bone_rms,
        summary,
        warnings,
        centre_source: init.centre_source.iter().map(|s| s.to_string()).collect(),
        soft_tissue: soft,
        coarse: coarse.map(|c| c.summary),
        reweighting,
        joint_widths: options.joint_widths.used_by(&attached),
    };
    if let Some(p) = progress {
        p.segment_done();
        p.set_stage(crate::progress::Stage::Done);
    }
    Ok(fit)
}

/// The soft-tissue rounds (module docs, `kinematic::soft`).
struct Rounds<'a> {
    layout: &'a Layout,
    positions: &'a Positions,
    priors: &'a [Prior],
    options: &'a SoftTissueOptions,
}

impl Rounds<'_> {
    /// J at state x with the coefficients of `s`.
    fn joint_cost(&self, x: &BodyState, s: &SoftTissueFit) -> f64 {
        let targets = s.targets(self.layout, x, self.positions);
        let problem = BodyProblem {
            layout: self.layout,
            positions: &targets,
            priors: self.priors.to_vec(),
            factors: None,
        };
        crate::solver::Problem::cost(&problem, x) + s.prior_cost(self.layout, x, self.positions)
    }

    /// One (a) on the rigid fit x, which stays (`rounds` 0: a body rig's
    /// shape keys); J before and after it in `costs`.
    fn half_step(&self, x: &BodyState, s: &mut SoftTissueFit) {
        s.costs.push(self.joint_cost(x, s));
        s.fit_deformations(self.layout, x, self.positions);
        s.costs.push(self.joint_cost(x, s));
    }

    /// Rounds of (a) + (b) from the rigid fit x; returns the summary of the
    /// last body LM whose state was kept.
    fn run(
        &self,
        x: &mut BodyState,
        s: &mut SoftTissueFit,
        minimizer: &MinimizerOptions,
        callback: &dyn Fn(usize, f64) -> bool,
    ) -> Result<Option<Summary>> {
        let mut last = None;
        let mut before = self.joint_cost(x, s);
        s.costs.push(before);
        for _ in 0..self.options.rounds {
            s.fit_deformations(self.layout, x, self.positions);
            let after_a = self.joint_cost(x, s);
            s.costs.push(after_a);
            let targets = s.targets(self.layout, x, self.positions);
            let mut problem = BodyProblem {
                layout: self.layout,
                positions: &targets,
                priors: self.priors.to_vec(),
                factors: None,
            };
            let mut y = x.clone();
            let summary = minimize(&mut problem, &mut y, minimizer, callback)?;
            let after_b = self.joint_cost(&y, s);
            s.rounds += 1;
            if after_b > after_a {
                s.costs.push(after_a);
                s.rejected = true;
                break;
            }
            *x = y;
            s.costs.push(after_b);
            last = Some(summary);
            if before - after_b <= self.options.tolerance * before {
                break;
            }
            before = after_b;
        }
        s.refresh(x);
        Ok(last)
    }
}

/// RMS residual per marker and per bone.
fn residuals(l: &Layout, x: &BodyState, pos: &Positions, bones: usize) -> (Vec<f64>, Vec<f64>) {
    let nm = l.marker_bone.len();
    let mut ss = vec![(0.0, 0usize); nm];
    for i in 0..pos.frames() {
        let p = pose(l, x, i);
        for (k, acc) in ss.iter_mut().enumerate() {
            if let Some(y) = pos.get(i, l.marker_column[k]) {
                acc.0 += (marker_rows(l, x, &p, i, k, None) - y).norm_squared();
                acc.1 += 1;
            }
        }
    }
    let rms = |(s, n): (f64, usize)| {
        if n > 0 {
            (s / n as f64).sqrt()
        } else {
            f64::NAN
        }
    };
    let per_bone = (0..bones)
        .map(|b| {
            let t = (0..nm)
                .filter(|&k| l.marker_bone[k] == b)
                .fold((0.0, 0), |a, k| (a.0 + ss[k].0, a.1 + ss[k].1));
            rms(t)
        })
        .collect();
    (ss.into_iter().map(rms).collect(), per_bone)
}

/// The skeleton and its motion from the fitted state.
fn animation(l: &Layout, x: &BodyState, spec: &BodySpec, pos: &Positions) -> Result<Animation> {
    let nb = l.bones.len();
    let bones = (0..nb)
        .map(|b| {
            let dof = match l.bones[b].kind {
                Kind::Root => Dof::Free,
                Kind::Spherical => Dof::Spherical,
                Kind::Hinge => Dof::Hinge {
                    axis: x.shared.axes[b],
                },
                Kind::Hinge2 => Dof::Hinge2 {
                    flex: x.shared.axes[b],
                    second: x.shared.seconds[b],
                },
            };
            Bone {
                name: spec.bones[b].name.clone(),
                parent: spec.bones[b].parent,
                dof,
                offset: if b == 0 {
                    Vector3::zeros()
                } else {
                    x.shared.offsets[b]
                },
                tail: tail(l, x, spec, b),
            }
        })
        .collect();
    let nf = pos.frames();
    let mut rotations = Vec::with_capacity(nf * nb);
    for i in 0..nf {
        for b in 0..nb {
            rotations.push(crate::fit::linalg::quaternion_of(&local_rotation(
                l, x, i, b,
            )));
        }
    }
    let all: Vec<usize> = l.marker_column.clone();
    let valid = (0..nf)
        .map(|i| all.iter().filter(|&&c| pos.get(i, c).is_some()).count() >= 3)
        .collect();
    let mut animation =
        Animation::new(Skeleton { bones }, rotations, x.frames.root.clone(), valid)?;
    if l.lax() || l.flexes() {
        animation.centre_shift = (0..nf)
            .flat_map(|i| {
                (0..nb).map(move |b| {
                    let theta = x.frames.angles[i * nb + b][0];
                    x.shared.offset_at(l, b, theta) - x.shared.offsets[b] + x.frames.lax_at(i, b)
                })
            })
            .collect();
    }
    Ok(animation)
}

/// The single child's joint centre, else the farthest marker.
fn tail(l: &Layout, x: &BodyState, spec: &BodySpec, b: usize) -> Vector3<f64> {
    let children: Vec<usize> = (0..spec.bones.len())
        .filter(|&c| spec.bones[c].parent == Some(b))
        .collect();
    if children.len() == 1 {
        return x.shared.offsets[children[0]];
    }
    (0..l.marker_bone.len())
        .filter(|&k| l.marker_bone[k] == b)
        .map(|k| x.shared.markers[k])
        .max_by(|a, c| a.norm().total_cmp(&c.norm()))
        .unwrap_or_else(Vector3::zeros)
}
