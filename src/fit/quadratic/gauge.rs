//! Gauge freedoms of the quadratic model (module docs of `quadratic`): the
//! linear(ised) equality constraints on the rest-shape step that fix the
//! centroid, the RMS radius and (principal frame) the second moments, and
//! the exact per-axis scaling move `gauge_centre`.

use crate::fit::coeffs::bounds;
use crate::fit::data::State;
use crate::fit::{COEFFICIENT_POSITIONS, GAMMA_33};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// Constraint rows A (k × (3P+1)) and right-hand sides c with A δ = c:
/// the centroid Σ ŝ_j = 0 (rows 0–2), the RMS radius (1/P) Σ |ŝ_j|² = 1
/// (row 3) and, for the principal frame, Σ xy = Σ yz = Σ zx = 0 (rows
/// 4–6), each linearised at `shape` with its current violation as c.
pub(super) fn constraints(shape: &[Vector3<f64>], principal: bool) -> (DMatrix<f64>, DVector<f64>) {
    let np = shape.len();
    let ns = 3 * np + 1;
    let k = if principal { 7 } else { 4 };
    let mut a = DMatrix::zeros(k, ns);
    let mut c = DVector::zeros(k);
    let mut cen = Vector3::zeros();
    let mut ms = 0.0;
    let mut mom = Matrix3::zeros();
    for (j, p) in shape.iter().enumerate() {
        cen += p;
        ms += p.norm_squared();
        mom += p * p.transpose();
        for d in 0..3 {
            a[(d, 3 * j + d)] = 1.0;
            a[(3, 3 * j + d)] = 2.0 * p[d] / np as f64;
        }
        if principal {
            // Σ x y, Σ y z, Σ z x
            for (row, (u, v)) in [(0usize, 1usize), (1, 2), (2, 0)].iter().enumerate() {
                a[(4 + row, 3 * j + u)] = p[*v];
                a[(4 + row, 3 * j + v)] = p[*u];
            }
        }
    }
    for d in 0..3 {
        c[d] = -cen[d];
    }
    c[3] = 1.0 - ms / np as f64;
    if principal {
        c[4] = -mom[(0, 1)];
        c[5] = -mom[(1, 2)];
        c[6] = -mom[(2, 0)];
    }
    (a, c)
}

pub(super) fn state_norm(st: &State, frames: &[usize]) -> f64 {
    let mut n2 = st.sigma * st.sigma;
    for &f in frames {
        n2 += st.trans[f].norm_squared() + st.coef[f].iter().map(|v| v * v).sum::<f64>();
    }
    n2 += st.shape.iter().map(|p| p.norm_squared()).sum::<f64>();
    n2.sqrt()
}

/// Move the state along the exact per-axis scaling gauge (module docs) to
/// Σ_i ln Γkk,i = 0, then renormalise the RMS radius. Returns false (and
/// leaves the state alone) if the result would leave the bounds.
pub fn gauge_centre(st: &mut State, frames: &[usize], bound: f64, volume: bool) -> bool {
    if frames.is_empty() {
        return false;
    }
    let n = frames.len() as f64;
    let mut a = [0.0f64; 3];
    for (q, k) in [0usize, 3, GAMMA_33].iter().enumerate() {
        a[q] = (frames.iter().map(|&f| st.coef[f][*k].ln()).sum::<f64>() / n).exp();
    }
    if a.iter().all(|v| (v - 1.0).abs() < 1e-15) {
        return false;
    }
    let mut out = st.clone();
    for p in out.shape.iter_mut() {
        for d in 0..3 {
            p[d] *= a[d];
        }
    }
    let n2 = out.shape.len() as f64;
    let rho = (out.shape.iter().map(|p| p.norm_squared()).sum::<f64>() / n2).sqrt();
    for p in out.shape.iter_mut() {
        *p /= rho;
    }
    out.sigma *= rho;
    let div = [
        a[0],
        a[1],
        a[2],
        a[0] * a[0] / rho,
        a[1] * a[1] / rho,
        a[2] * a[2] / rho,
        a[0] * a[1] / rho,
        a[1] * a[2] / rho,
        a[2] * a[0] / rho,
    ];
    for &f in frames {
        let c = &mut out.coef[f];
        for k in 0..18 {
            c[k] /= div[COEFFICIENT_POSITIONS[k].1];
        }
        if volume {
            c[GAMMA_33] = 1.0 / (c[0] * c[3]);
        }
        for (k, v) in c.iter().enumerate() {
            let (lo, hi) = bounds(k, bound);
            if *v < lo || *v > hi {
                return false;
            }
        }
    }
    *st = out;
    true
}
