//! Orientation of the local frame (the gauge R_i G, Gᵀ s_j of eq. 1).
//!
//! - `Principal`: axes = eigenvectors of the rest shape's scatter Σ s sᵀ in
//!   decreasing eigenvalue order; each axis signed so that the third moment
//!   Σ (e·s)³ is positive (when it is ~0, e.g. a symmetric shape, so that the
//!   marker with the largest |e·s| — lowest index on ties — is positive);
//!   then the third axis flipped if needed for a right-handed frame.
//! - `First`: the axes of the shape as seen in the first valid frame, i.e.
//!   R of the first valid frame is the identity.
//! - `Optimal`: starts as `Principal`; for the quadratic model
//!   `frame_search` then scores candidate orientations and screens the
//!   LM, which optimises the orientation of the local axes (3 shared
//!   parameters, realised by leaving the global rotation gauge free, see
//!   `quadratic`), from the principal axes and the best 24 candidates on a
//!   sub-problem; the winner is fitted in full beside the `Principal` fit and
//!   kept only where it is better (`fit::optimal_lm`). For the rigid and
//!   weighted models it equals `Principal` (there is nothing to optimise).

use crate::fit::data::{Samples, State};
use crate::fit::LocalFrame;
use nalgebra::{Matrix3, Vector3};

/// Rotate a rigid state's gauge: shape → Gᵀ·shape... expressed with the new
/// axes `e` (columns, in the old local frame): s' = eᵀ s, R' = R e.
pub fn apply_axes(st: &mut State, e: &Matrix3<f64>) {
    for s in st.shape.iter_mut() {
        *s = e.transpose() * *s;
    }
    for r in st.rot.iter_mut() {
        *r *= e;
    }
}

pub fn principal_axes(shape: &[Vector3<f64>]) -> Matrix3<f64> {
    let mut m = Matrix3::zeros();
    for s in shape {
        m += s * s.transpose();
    }
    let eig = m.symmetric_eigen();
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| {
        eig.eigenvalues[b]
            .partial_cmp(&eig.eigenvalues[a])
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let rms3 = (m.trace() / shape.len().max(1) as f64).powf(1.5);
    let mut e = Matrix3::zeros();
    for (c, &i) in idx.iter().enumerate() {
        let mut v: Vector3<f64> = eig.eigenvectors.column(i).into();
        let third: f64 = shape.iter().map(|s| v.dot(s).powi(3)).sum();
        let sign = if third.abs() > 1e-9 * rms3 * shape.len() as f64 {
            third.signum()
        } else {
            let mut best = 0.0f64;
            let mut sg = 1.0;
            for s in shape {
                let p = v.dot(s);
                if p.abs() > best * (1.0 + 1e-9) {
                    best = p.abs();
                    sg = p.signum();
                }
            }
            sg
        };
        v *= sign;
        e.set_column(c, &v);
    }
    if e.determinant() < 0.0 {
        let c2: Vector3<f64> = -e.column(2);
        e.set_column(2, &c2);
    }
    e
}

/// Put a rigid state into the requested local frame.
pub fn orient(s: &Samples, st: &mut State, frame: LocalFrame) {
    match frame {
        LocalFrame::Principal | LocalFrame::Optimal => {
            let e = principal_axes(&st.shape);
            apply_axes(st, &e);
        }
        LocalFrame::First => {
            if let Some(f) = s.valid_frames().next() {
                let e = st.rot[f].transpose();
                apply_axes(st, &e);
                st.rot[f] = Matrix3::identity();
            }
        }
    }
}
