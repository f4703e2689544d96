//! Temporal coarse-to-fine start of the body fit (issue #17, speed).
//!
//! The shared parameters (bone offsets, marker offsets, hinge axes) are
//! fixed by the whole take, but a subsample of its frames fixes them
//! nearly as well at a fraction of the cost per LM iteration (the Schur
//! step is linear in the frames, `problem`). So on a long take:
//!
//! 1. **Coarse**: every k-th frame (`stride`: k = ⌊F / SUBSAMPLE_FRAMES⌋
//!    up to MAX_STRIDE, so the subsample has SUBSAMPLE_FRAMES to
//!    2·SUBSAMPLE_FRAMES frames, more on takes past 13·SUBSAMPLE_FRAMES;
//!    takes shorter than 2·SUBSAMPLE_FRAMES are fitted whole) is fitted
//!    from the initialisation by the same LM and stopping rules, with up
//!    to half the work of the options' limit (`coarse_iterations`: with
//!    50 and k = 13 (CMU 01_01), 324 subsample iterations, worth 25 full
//!    ones). Every
//!    prior row is scaled by √(F_sub / F), so the subsample's objective is
//!    the full one's estimate times F_sub / F (the priors count per frame,
//!    `init`; the gauge rows only fix exact null directions, where any
//!    weight gives the same minimiser).
//! 2. **Poses**: every frame's pose from the subsample's fitted poses,
//!    interpolated between its two nearest samples (slerp of each local
//!    rotation, linear in hinge angles and the root translation): a pose
//!    consistent with the coarse shared parameters, not the
//!    initialisation's (whose bone frames the coarse fit moved).
//! 3. **Fine**: the full LM from there, to the same stopping rules
//!    (`fit`), so the result is a minimum of the full objective; its
//!    first steps, with the per-frame blocks eliminated exactly by Schur,
//!    fix the interpolation's error. Its iteration limit is the options'
//!    less the coarse stage's iterations counted at F_sub / F each
//!    (`Coarse::worth`), so `max_iterations` bounds the same work.
//!
//! **Reweighting on the subsample** (with `ArticulatedOptions::reweight`,
//! 22 Dec 2026, session 13): the reweighted rounds (`reweight`) run on the
//! subsample after rule 1's LM, each round's LM with rule 1's limit;
//! their per-marker covariances (or Huber's c) are then turned with the
//! interpolated poses into the whole take's row factors
//! (`Reweighting::factors`), and rule 3 is one weighted LM. Per-marker
//! covariances are 6 numbers each, and 200 frames estimate them about as
//! well as all of them. Before, the rounds ran on the whole take, 1 + up
//! to 4 full LMs. Measured (release, 2 cores): CMU 01_01 `quadrig fit
//! --reweight covariance` end to end 33.5 s → 8.7–9.2 s (the unweighted
//! fit 5.1–5.4 s; 4 rounds, 129 subsample iterations, then 14 full),
//! bone lengths within 2.5 mm of the rounds on every frame; the bone pins
//! (`BONEPIN_COLUMNS=reweight`, f = 0.1) 4.60° / 9.32 → 4.60° / 9.31 mm,
//! leave one lab out 4.63° / 9.38 → 4.63° / 9.36; the humanoid at 1000
//! frames (seed 3, `tests/body_articulated.rs`) bone pose 0.273° / 0.472
//! mm against 0.274° / 0.494 with the rounds on every frame (unweighted
//! 0.834° / 1.587); the Vicon CGM walk's centres move by at most 1 mm
//! (`tests/body_cgm.rs`). Takes of < 400 frames (no coarse stage) are
//! reweighted on every frame as before. Fewer rounds are not cheaper
//! (`body_speed --cmu --reweight-rounds N`): 4 rounds take 129 subsample
//! and 14 full iterations, 2 rounds 101 and 21, 1 round 23 and 44: the
//! whole take's LM then has to move to the last weights' minimum, which
//! the rounds had not reached.
//!
//! A per-frame pose solve given the shared parameters (the brief's
//! alternative to 2) was not needed on CMU 01_01: the interpolated start
//! costs 3.29e6, 1.8× the coarse stage's estimate (1.98e5 · F / F_sub =
//! 1.82e6), and the full LM's first step takes it to 1.786e6, below that.
//!
//! Measured (19 Dec 2026, `examples/body_speed`, before/after back to
//! back, 50-iteration limit, load 6–7; `fit`'s docs for CMU in full): CMU
//! 01_01 cost 1.7691e6 → 1.7355e6 (a 400-iteration fit without the coarse
//! start: 1.7350e6), wall 47.6 → 45.2 s; humanoid 2000 frames (k = 6)
//! cost 1.2370e5 → 1.2342e5, wall 41.1 → 34.2 s (coarse 50 + full 41
//! iterations); 500 frames unchanged (too short). Both still stop at the
//! limit. Bone pins (`examples/bonepin_body`, `docs/bonepins.md`): only
//! the two takes of ≥ 600 frames change; rigid body, knee hinge2, 26
//! segments 4.83° / 9.78 → 4.83° / 9.79 mm (FOROIT 1.88° / 5.29 → 1.92° /
//! 5.37, LMAM 2.02° / 5.03 → 1.94° / 5.01), FOROIT hip centre 18.4 → 19.6
//! mm; at 250 iterations both starts give the same 4.89° / 9.78 (the same
//! minimum), so the 50-iteration differences are where each path stopped.
//! Humanoid (`examples/humanoid_fit`, 200 frames): unchanged, too short.
//!
//! With the coarse stage's own budget (`coarse_iterations`, 22 Dec 2026,
//! idle): CMU 01_01 coarse 151 + full 20 iterations, both ending by the
//! function tolerance, 17.2 → 11.6 s wall; humanoid (`body_speed
//! --humanoid`) 2000 frames 61 + 6 iterations, 4.2 s, cost 1.2342e5 →
//! 1.2000e5; 10,000 frames 80 + 22, 32.6 s, converged; 0.127 / 0.130 /
//! 0.133 ms per frame-iteration at 500 / 2000 / 10,000 frames.
//!
//! Tried for the < 5 s bar and not kept (22 Dec 2026, CMU 01_01,
//! `body_speed --cmu`, load 5–7, so CPU seconds; today 151 + 20
//! iterations, 21.9 s CPU, cost 1.8127e6 in every variant below):
//!
//! - **More levels** (strides 9 → 3 → all, each level's iterations
//!   counted at F_level / F against the one budget, each started from the
//!   previous level's fit interpolated): stride 3 converges in 20
//!   iterations from stride 9's fit, but the full LM still takes 17 (151 +
//!   20 + 17, 23.5 s CPU); 27 → 9 → 3: 191 + 65 + 20 + 18 (22.2 s); 27 →
//!   9: 191 + 65 + 20 (21.6 s). Every level ends in its own tail of ≈ 20
//!   iterations (the cost's excess over the level's minimum about halves
//!   an iteration until the 1e-8 function tolerance): a better start at a
//!   level shortens its tail only by the logarithm of the excess.
//! - **One coarser level**: stride 27 (102 frames) or 18 (153) converges
//!   in 191 / 111 iterations, but the interpolated start costs 7.29e7 /
//!   1.95e7 (4.4 / 6.7 Hz samples miss the motion between them) and the
//!   full LM takes 42 (its limit) / 43 iterations.
//! - **A pose solve** of every frame given the coarse shared parameters
//!   before the full LM (the LM on the poses only: the back-substitution
//!   with δs = 0, ≈ 0.15 s an iteration here): after stride 9 it takes the
//!   start 3.336e6 → 1.8130e6 in 6 iterations, and the full LM then takes
//!   24 (against 20 without); after 9 → 3, 1.8517e6 → 1.812695e6 in 5 and
//!   16 full; after 27 / 18, 7 / 6 iterations to 1.8187e6 / 1.8151e6 and
//!   41 / 38 full. The interpolation's error is what the full LM's first
//!   step removes anyway; its tail is the shared parameters' slide.
//! - **Extrapolated steps** (after an accepted step, x + 2^j·δ while the
//!   cost falls; cost evaluations only): longer in 8 of 229 iterations,
//!   and the coarse LM then ran to its limit (224 iterations): the steps
//!   are already as long as the curved valley allows.
//!
//! So the full take's ≈ 20 tail iterations stay, and the time is per
//! iteration (`problem`, "Measured", 22 Dec 2026).
//!
//! **SUBSAMPLE_FRAMES 300 → 200** (22 Dec 2026, session 12, near idle,
//! `body_speed`, the two builds alternated): with the function tolerance
//! at 1e-6 (`fit`) the tails are short, and the smaller subsample wins.
//! CMU 01_01, k 9 → 13 (306 → 211 frames): coarse 83 + full 7 → 72 + 8
//! iterations, the same cost 2.0699e6 (and bone lengths), wall 4.92 →
//! 4.13 s (means of 4 runs: 5.12 4.61 4.50 5.45 → 3.72 4.25 3.89 4.67).
//! Smaller still loses: 150 (k 18) 70 + 14, 5.3 s (mean of 3); 100 (k
//! 27) 83 + 17, 5.5 s; the interpolated start costs 7.7e6 / 1.9e7 / 7.3e7
//! at 200 / 150 / 100. Humanoid (`--humanoid --sizes 500,2000`): 500
//! frames now has a coarse stage (k 2): 50 iterations at the limit, cost
//! 3.9363e4 in 2.45 s → 50 + 20 ending by the function tolerance, 3.8426e4
//! in 2.20 s; 2000 frames 59 + 4 → 57 + 5, the same 1.2533e5, 3.24 →
//! 2.18 s. Bone pins (`BONEPIN_COLUMNS=reweight`): the 26 segments and
//! the leave-one-lab-out rows the same to the printed digits (hinge2
//! 4.83° / 9.79, reweighted f = 0.1 4.60° / 9.32, LOLO 4.63° / 9.38);
//! FOROIT's body 1.94° / 5.39 → 1.96° / 5.44, LMAM 1.92° / 5.00 → 1.91° /
//! 5.00.
//!
//! **The stride's bound** (`MAX_STRIDE`, same session): with k = ⌊F /
//! SUBSAMPLE_FRAMES⌋ alone long takes were sampled too sparsely for the
//! interpolation (rule 2) to start the fine stage anywhere near: the
//! humanoid (`body_speed --humanoid`, 100 Hz) at 10,000 frames, k 50
//! (200 frames) started the full LM at cost 2.5e9 and stopped at the
//! iteration limit (83 + 48, cost 5.5301e5, 54.7 s; k 33 at 300 frames:
//! 72 + 13, 5.5058e5, 13.0 s), and at 50,000 frames, k 250 / 166, both
//! ended at the limit far from the minimum, 491 / 526 per frame against
//! 52–55 (200 s / 194 s). Bounded at 13 (CMU 01_01's k, 108 ms at 120
//! Hz; k 18 there already lost, above): 10,000 frames 81 + 13 iterations,
//! 5.5058e5, 15.9 s; 50,000 frames 146 + 15, converged, 2.5925e6 (51.9
//! per frame), 104 s. Bounded at 20: 15.6 s and 133 s, 2.6156e6. Takes
//! up to 13·200 = 2600 frames are unchanged.

use crate::error::Result;
use crate::kinematic::params::{BodyState, Frames, Layout};
use crate::kinematic::problem::{BodyProblem, Prior};
use crate::kinematic::reweight::{ReweightOptions, Reweighting};
use crate::markers::Positions;
use crate::solver::{minimize, MinimizerOptions, Summary};

/// Frames the coarse subsample aims at (module docs, rule 1).
pub const SUBSAMPLE_FRAMES: usize = 200;

/// The largest stride (module docs, "The stride's bound"): sparser
/// samples miss the motion between them.
pub const MAX_STRIDE: usize = 13;

/// The subsample stride k for a take of `frames` frames (1: no coarse
/// stage).
pub fn stride(frames: usize) -> usize {
    (frames / SUBSAMPLE_FRAMES).clamp(1, MAX_STRIDE)
}

/// The coarse LM's iteration limit: half the work of `max_iterations`
/// full-take iterations, counted at F_sub / F each (module docs, rule 1).
pub fn coarse_iterations(max_iterations: usize, frames: usize, sub_frames: usize) -> usize {
    (max_iterations * frames / (2 * sub_frames.max(1))).max(1)
}

/// The coarse stage's LM and what it cost.
pub struct Coarse {
    pub summary: Summary,
    /// Its iterations in full-take iterations, ⌈n · F_sub / F⌉ (the step
    /// is linear in the frames): what `fit` takes off the full LM's
    /// iteration limit, so the limit bounds the same work as without the
    /// coarse stage.
    pub worth: usize,
    /// The reweighted rounds run on the subsample after its LM (module
    /// docs, "Reweighting on the subsample"), when asked for and the
    /// coarse LM accepted a step.
    pub reweighting: Option<Reweighting>,
}

/// The coarse stage and the pose interpolation (module docs, 1–2): moves
/// `x` to the coarse start of the full fit (unless the coarse LM accepted
/// no step); None (x unchanged) when the take is too short to subsample.
/// With `reweight`, the reweighted rounds run on the subsample after its
/// LM (module docs, "Reweighting on the subsample").
pub fn coarse_start(
    layout: &Layout,
    positions: &Positions,
    priors: &[Prior],
    x: &mut BodyState,
    minimizer: &MinimizerOptions,
    reweight: Option<&ReweightOptions>,
    callback: &dyn Fn(usize, f64) -> bool,
) -> Result<Option<Coarse>> {
    let nf = positions.frames();
    let k = stride(nf);
    if k < 2 {
        return Ok(None);
    }
    let samples: Vec<usize> = (0..nf).step_by(k).collect();
    let sub_positions = subsample_positions(positions, &samples)?;
    let scale = (samples.len() as f64 / nf as f64).sqrt();
    let mut problem = BodyProblem {
        layout,
        positions: &sub_positions,
        priors: priors
            .iter()
            .map(|p| Prior {
                weight: p.weight * scale,
                ..p.clone()
            })
            .collect(),
        factors: None,
    };
    let mut sub = BodyState {
        frames: subsample_frames(&x.frames, &samples),
        shared: x.shared.clone(),
    };
    let own = MinimizerOptions {
        max_iterations: coarse_iterations(minimizer.max_iterations, nf, samples.len()),
        ..minimizer.clone()
    };
    let summary = minimize(&mut problem, &mut sub, &own, callback)?;
    let worth = |iterations: usize| (iterations * samples.len()).div_ceil(nf);
    if summary.accepted_steps() == 0 {
        // No step helped (e.g. a non-finite start): keep the initialisation.
        return Ok(Some(Coarse {
            worth: worth(summary.iterations.len()),
            summary,
            reweighting: None,
        }));
    }
    // Each round has its own LM limit, as the rounds on the whole take do
    // (`reweight::run`), so they are not counted in `worth`.
    let reweighting = match reweight {
        Some(o) => Some(
            crate::kinematic::reweight::run(
                layout,
                &sub_positions,
                &problem.priors,
                &mut sub,
                o,
                &own,
                callback,
            )?
            .1,
        ),
        None => None,
    };
    interpolate_frames(&sub.frames, &samples, &mut x.frames);
    x.shared = sub.shared;
    Ok(Some(Coarse {
        worth: worth(summary.iterations.len()),
        summary,
        reweighting,
    }))
}

/// The take at frames `samples` only.
fn subsample_positions(positions: &Positions, samples: &[usize]) -> Result<Positions> {
    let (nm, all) = (positions.markers(), positions.as_slice());
    let mut data = Vec::with_capacity(samples.len() * nm * 3);
    for &i in samples {
        data.extend_from_slice(&all[i * nm * 3..(i + 1) * nm * 3]);
    }
    Positions::new(samples.len(), nm, data)
}

/// The per-frame parameters at frames `samples` only.
fn subsample_frames(f: &Frames, samples: &[usize]) -> Frames {
    let nb = f.bones;
    let pick = |i: usize| i * nb..(i + 1) * nb;
    Frames {
        bones: nb,
        quats: samples
            .iter()
            .flat_map(|&i| f.quats[pick(i)].iter().copied())
            .collect(),
        angles: samples
            .iter()
            .flat_map(|&i| f.angles[pick(i)].iter().copied())
            .collect(),
        root: samples.iter().map(|&i| f.root[i]).collect(),
        lax: match f.lax.is_empty() {
            true => Vec::new(),
            false => samples
                .iter()
                .flat_map(|&i| f.lax[pick(i)].iter().copied())
                .collect(),
        },
    }
}

/// Every frame of `out` from the fitted subsample `sub` (at frames
/// `samples`, increasing from 0): between samples s_j ≤ i < s_{j+1} with
/// t = (i − s_j)/(s_{j+1} − s_j), slerp of the rotations and linear in the
/// angles and the root; after the last sample, its pose.
fn interpolate_frames(sub: &Frames, samples: &[usize], out: &mut Frames) {
    let nb = sub.bones;
    let nf = out.root.len();
    for i in 0..nf {
        let j = samples.partition_point(|&s| s <= i) - 1;
        let (a, t) = match samples.get(j + 1) {
            Some(&next) => (j, (i - samples[j]) as f64 / (next - samples[j]) as f64),
            None => (j, 0.0),
        };
        let b = (a + 1).min(samples.len() - 1);
        out.root[i] = sub.root[a].lerp(&sub.root[b], t);
        for c in 0..nb {
            let (qa, qb) = (sub.quats[a * nb + c], sub.quats[b * nb + c]);
            out.quats[i * nb + c] = qa.try_slerp(&qb, t, 1e-12).unwrap_or(qa);
            let (ea, eb) = (sub.angles[a * nb + c], sub.angles[b * nb + c]);
            out.angles[i * nb + c] = [ea[0] + t * (eb[0] - ea[0]), ea[1] + t * (eb[1] - ea[1])];
            if !sub.lax.is_empty() {
                out.lax[i * nb + c] = sub.lax[a * nb + c].lerp(&sub.lax[b * nb + c], t);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematic::fit::{fit_articulated, ArticulatedOptions};
    use crate::kinematic::skeleton::JointModel;
    use crate::synth::chain::{synthetic_chain, ChainKind, ChainOptions};
    use nalgebra::{UnitQuaternion, Vector3};

    /// The synthetic arm (shoulder spherical, elbow hinge2) at 900 frames,
    /// fitted with and without the coarse stage at one iteration limit.
    #[test]
    fn the_coarse_start_fits_as_well_within_the_same_work() {
        let c = synthetic_chain(&ChainOptions {
            kind: ChainKind::Arm,
            frames: 900,
            noise_mm: 1.0,
            ..Default::default()
        })
        .unwrap();
        let joints = [JointModel::Free, JointModel::Spherical, JointModel::Hinge2];
        let spec = c.body_spec(|s| joints[s]);
        let fit = |coarse_to_fine| {
            // Unweighted: with reweighting the two paths' weights differ
            // (the rounds run on the subsample), so their costs do too.
            let o = ArticulatedOptions {
                max_iterations: 20,
                coarse_to_fine,
                reweight: None,
                ..Default::default()
            };
            fit_articulated(&c.positions, &spec, &o, None).unwrap()
        };
        let (with, without) = (fit(true), fit(false));
        assert!(without.coarse.is_none());
        let coarse = with.coarse.as_ref().expect("900 frames are subsampled");
        // Every 4th frame: 225 frames.
        assert_eq!(stride(900), 4);
        assert!(coarse.final_cost < coarse.initial_cost);
        // The fine stage's limit is the options' less the coarse work.
        let worth = (coarse.iterations.len() * 225).div_ceil(900);
        assert!(with.summary.iterations.len() <= 20 - worth);
        // As low a cost within the same work.
        let (a, b) = (with.summary.final_cost, without.summary.final_cost);
        assert!(a <= b * (1.0 + 1e-6), "with {a:.6e}, without {b:.6e}");
    }

    #[test]
    fn the_stride_keeps_a_few_hundred_frames_up_to_its_bound() {
        assert_eq!(stride(10), 1);
        assert_eq!(stride(399), 1);
        assert_eq!(stride(400), 2);
        assert_eq!(stride(2751), 13);
        assert_eq!(stride(50_000), MAX_STRIDE);
        for n in [400usize, 2600, 2751] {
            let m = n.div_ceil(stride(n));
            assert!(
                (SUBSAMPLE_FRAMES..=2 * SUBSAMPLE_FRAMES).contains(&m),
                "{n}: {m}"
            );
        }
    }

    #[test]
    fn interpolation_hits_the_samples_and_goes_between() {
        let q = |a: f64| UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, a));
        let sub = Frames {
            bones: 1,
            quats: vec![q(0.0), q(0.4)],
            angles: vec![[0.0, 1.0], [1.0, 3.0]],
            root: vec![Vector3::zeros(), Vector3::new(4.0, 0.0, 0.0)],
            lax: Vec::new(),
        };
        let mut out = Frames {
            bones: 1,
            quats: vec![q(9.0); 6],
            angles: vec![[9.0, 9.0]; 6],
            root: vec![Vector3::repeat(9.0); 6],
            lax: Vec::new(),
        };
        interpolate_frames(&sub, &[0, 4], &mut out);
        assert_eq!(out.root[0], Vector3::zeros());
        assert!((out.root[1] - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
        assert!((out.quats[2].angle_to(&q(0.2))).abs() < 1e-12);
        assert!((out.angles[3][1] - 2.5).abs() < 1e-12);
        // After the last sample: its pose.
        assert_eq!(out.root[5], Vector3::new(4.0, 0.0, 0.0));
        assert!((out.quats[5].angle_to(&q(0.4))).abs() < 1e-12);
    }
}
