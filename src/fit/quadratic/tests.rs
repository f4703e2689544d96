//! The segment problem against its oracles: the frame Jacobian against
//! finite differences, one Schur step against the dense KKT solve of the
//! full normal equations, kept against recomputed frame factors.

use super::jacobian::linearise;
use super::problem::SegmentProblem;
use super::*;
use crate::fit::data::Samples;
use crate::fit::linalg::exp_so3;
use crate::fit::{basis, deformation_matrix, GAMMA_33, RIGID_COEFFICIENTS};
use crate::synth::cube::{synthetic_cube, CubeOptions};
use nalgebra::{DMatrix, DVector, Vector3};

fn setup(dense: bool, prior: f64) -> (Samples, State, LmSettings) {
    let mut c = synthetic_cube(&CubeOptions {
        frames: 4,
        deformation: 0.3,
        seed: 9,
        ..Default::default()
    });
    // Frame 2 incomplete (general path), the others complete.
    for j in [1usize, 5, 40, 100] {
        c.positions.set(2, j, None);
    }
    let s = Samples::new(&c.positions).unwrap();
    let mut st = crate::fit::rigid::fit_rigid(&s);
    crate::fit::frame::orient(&s, &mut st, crate::fit::LocalFrame::First);
    let set = LmSettings {
        bound: 0.5,
        volume: true,
        fix_rotation: Some(0),
        principal: true,
        max_iterations: 10,
        function_tolerance: 1e-10,
        step_tolerance: 1e-10,
        gradient_tolerance: 1e-10,
        dense_schur: dense,
        prior,
    };
    init_coefficients(&s, &mut st, &set);
    // Perturb the shape off its constraints a little.
    for (j, p) in st.shape.iter_mut().enumerate() {
        p.x += 1e-3 * (j as f64).sin();
    }
    (s, st, set)
}

/// World residual of sample k of frame f after moving frame slot `a` by h.
fn world_residual(
    st: &State,
    f: usize,
    w: &Vector3<f64>,
    j: usize,
    a: usize,
    h: f64,
    volume: bool,
) -> Vector3<f64> {
    let mut rot = st.rot[f];
    let mut t = st.trans[f];
    let mut c = st.coef[f];
    if a < 3 {
        let mut th = Vector3::zeros();
        th[a] = h;
        rot *= exp_so3(&th);
    } else if a < 6 {
        let mut dt = Vector3::zeros();
        dt[a - 3] = h;
        t += st.rot[f] * dt;
    } else {
        c[a - 6] += h;
        if volume {
            c[GAMMA_33] = 1.0 / (c[0] * c[3]);
        }
    }
    let b = SVector::<f64, 9>::from(basis(&st.shape[j]));
    rot * (deformation_matrix(&c) * b) * st.sigma + t - w
}

#[test]
fn frame_jacobian_matches_finite_differences() {
    let (s, st, set) = setup(false, 0.0);
    let f = 1;
    let d = deformation_matrix(&st.coef[f]);
    for k in s.range(f).take(20) {
        let j = s.marker[k] as usize;
        let l = linearise(&st, f, &d, &s.w[k], j, set.volume);
        for a in 0..NF {
            if a == 6 + GAMMA_33 {
                continue;
            }
            let h = 1e-6;
            let num = st.rot[f].transpose()
                * (world_residual(&st, f, &s.w[k], j, a, h, true)
                    - world_residual(&st, f, &s.w[k], j, a, -h, true))
                / (2.0 * h);
            let an: Vector3<f64> = l.jf.column(a).into();
            assert!((num - an).norm() < 1e-7, "slot {a}: {num} vs {an}");
        }
    }
}

// Long on purpose: the oracle builds the whole dense KKT system itself,
// sharing nothing with the code it checks.
/// One damped step by the Schur complement equals the dense KKT solve
/// of the full normal equations (the test oracle ignores all structure).
fn check_against_dense(dense_schur: bool, prior: f64) {
    let (s, st, set) = setup(dense_schur, prior);
    let pb = SegmentProblem::new(&s, &set);
    let lambda = 1e-3;
    let mut ws = vec![FrameSys::empty(); pb.frames.len()];
    let step = pb.step(&st, lambda, &mut ws).unwrap();
    let nfr = pb.frames.len();
    let ns = pb.ns;
    let n = NF * nfr + ns;
    let mut jt_j = DMatrix::<f64>::zeros(n, n);
    let mut g = DVector::<f64>::zeros(n);
    for (q, &f) in pb.frames.iter().enumerate() {
        let d = deformation_matrix(&st.coef[f]);
        for k in s.range(f) {
            let j = s.marker[k] as usize;
            let l = linearise(&st, f, &d, &s.w[k], j, set.volume);
            let mut row = DMatrix::<f64>::zeros(3, n);
            row.view_mut((0, NF * q), (3, NF)).copy_from(&l.jf);
            row.view_mut((0, NF * nfr + 3 * j), (3, 3)).copy_from(&l.js);
            row.view_mut((0, n - 1), (3, 1)).copy_from(&l.ju);
            jt_j += row.transpose() * &row;
            g += row.transpose() * DVector::from_column_slice(l.r.as_slice());
        }
        // Prior residuals √λ_i (c_k − c_rigid,k), λ_i = ρ n_i.
        let lam = prior * s.range(f).len() as f64;
        for k in 0..18 {
            if k != GAMMA_33 {
                let a = NF * q + 6 + k;
                jt_j[(a, a)] += lam;
                g[a] += lam * (st.coef[f][k] - RIGID_COEFFICIENTS[k]);
            }
        }
    }
    // Same fixed slots as the solver (no bound is active here).
    let mut inactive = vec![false; n];
    for q in 0..nfr {
        inactive[NF * q + 6 + GAMMA_33] = true;
    }
    inactive[0] = true;
    inactive[1] = true;
    inactive[2] = true;
    let mut hd = jt_j.clone();
    for a in 0..n {
        if inactive[a] {
            hd.row_mut(a).fill(0.0);
            hd.column_mut(a).fill(0.0);
            hd[(a, a)] = 1.0;
            g[a] = 0.0;
        } else {
            hd[(a, a)] += lambda * jt_j[(a, a)].max(DAMP_FLOOR);
        }
    }
    let (ca, cc) = super::gauge::constraints(&st.shape, set.principal);
    let k = ca.nrows();
    let mut kkt = DMatrix::<f64>::zeros(n + k, n + k);
    kkt.view_mut((0, 0), (n, n)).copy_from(&hd);
    kkt.view_mut((n, NF * nfr), (k, ns)).copy_from(&ca);
    kkt.view_mut((NF * nfr, n), (ns, k))
        .copy_from(&ca.transpose());
    let mut rhs = DVector::<f64>::zeros(n + k);
    rhs.rows_mut(0, n).copy_from(&(-&g));
    rhs.rows_mut(n, k).copy_from(&cc);
    let x = kkt.lu().solve(&rhs).unwrap();
    let scale = x.rows(0, n).amax();
    let mut worst: f64 = 0.0;
    for q in 0..nfr {
        for a in 0..NF {
            worst = worst.max((step.frame_steps[q][a] - x[NF * q + a]).abs());
        }
    }
    for a in 0..ns {
        worst = worst.max((step.ds[a] - x[NF * nfr + a]).abs());
    }
    assert!(
        worst < 1e-8 * scale,
        "dense_schur={dense_schur}: {worst} (scale {scale})"
    );
    let dx = x.rows(0, n).into_owned();
    let pred = -(g.dot(&dx) + 0.5 * dx.dot(&(&jt_j * &dx)));
    assert!(
        (pred - step.predicted).abs() < 1e-8 * pred.abs(),
        "{pred} vs {}",
        step.predicted
    );
}

/// Long takes recompute each frame's factor in the back-substitution
/// (`FACTOR_BUDGET`): the step must equal the one from kept factors, on
/// complete (structured) and incomplete (general) frames, with and
/// without the prior and the general path forced.
#[test]
fn recomputed_factors_give_the_same_step() {
    for (dense, prior) in [(false, 0.0), (false, 0.1), (true, 0.0)] {
        let (s, st, set) = setup(dense, prior);
        let mut pb = SegmentProblem::new(&s, &set);
        assert!(pb.store);
        let mut ws = vec![FrameSys::empty(); pb.frames.len()];
        let kept = pb.step(&st, 1e-3, &mut ws).unwrap();
        pb.store = false;
        let redone = pb.step(&st, 1e-3, &mut []).unwrap();
        let scale = kept.ds.amax().max(1e-300);
        assert!((&kept.ds - &redone.ds).amax() <= 1e-12 * scale);
        for (a, b) in kept.frame_steps.iter().zip(&redone.frame_steps) {
            assert!((a - b).amax() <= 1e-12 * (1.0 + a.amax()), "{a} vs {b}");
        }
        assert!((kept.predicted - redone.predicted).abs() <= 1e-12 * kept.predicted.abs());
        assert_eq!(kept.bounds_active, redone.bounds_active);
    }
}

#[test]
fn structured_schur_step_matches_dense_solve() {
    check_against_dense(false, 0.0);
}

#[test]
fn regularised_step_matches_dense_solve() {
    check_against_dense(false, 0.05);
    check_against_dense(true, 0.05);
}

#[test]
fn general_schur_step_matches_dense_solve() {
    check_against_dense(true, 0.0);
}
