//! Coefficient bounds, the volume constraint and the per-frame linear
//! initialisation of the deformation (paper Sec. 3.1.4).
//!
//! Bounds (half-width b = `FitOptions::bound`): Γ diagonal in [1−b, 1+b],
//! every other free entry in [−b, b].
//!
//! Volume constraint Γ11Γ22Γ33 = 1: Γ33 is not a parameter; it is always
//! computed as 1/(Γ11Γ22), so the constraint holds exactly. Γ33 is kept in its
//! own bounds [1−b, 1+b] by restricting the product: Γ11Γ22 ∈
//! [1/(1+b), 1/(1−b)]. The projection onto this set works in log space
//! (l = ln Γ): the box on l11, l22 and the slab on l11 + l22 are met by
//! shifting both logs equally and, if one hits its box, giving the rest to
//! the other — an exact feasible point in two steps (needs 0 < b < 1).

use nalgebra::{DMatrix, DVector, Vector3};

use crate::fit::{basis, COEFFICIENT_POSITIONS, GAMMA_33, RIGID_COEFFICIENTS};

pub const DIAGONAL: [usize; 3] = [0, 3, 5];

pub fn bounds(k: usize, b: f64) -> (f64, f64) {
    if DIAGONAL.contains(&k) {
        (1.0 - b, 1.0 + b)
    } else {
        (-b, b)
    }
}

/// Project a coefficient vector onto the feasible set (bounds, and the
/// volume constraint when `volume`).
pub fn project(c: &mut [f64; 18], b: f64, volume: bool) {
    for (k, v) in c.iter_mut().enumerate() {
        let (lo, hi) = bounds(k, b);
        *v = v.clamp(lo, hi);
    }
    if volume {
        let (lo, hi) = ((1.0 - b).ln(), (1.0 + b).ln());
        // Shrunk by 1e-14 so that rounding in 1/(Γ11Γ22) cannot leave Γ33's bounds.
        let (slo, shi) = (-hi + 1e-14, -lo - 1e-14);
        let mut l1 = c[0].ln();
        let mut l2 = c[3].ln();
        let s = l1 + l2;
        let target = s.clamp(slo, shi);
        if target != s {
            let d = target - s;
            l1 += d / 2.0;
            l2 += d / 2.0;
            if l1 > hi || l1 < lo {
                let e = l1 - l1.clamp(lo, hi);
                l1 -= e;
                l2 += e;
            }
            if l2 > hi || l2 < lo {
                let e = l2 - l2.clamp(lo, hi);
                l2 -= e;
                l1 += e;
            }
        }
        c[0] = l1.exp();
        c[3] = l2.exp();
        c[GAMMA_33] = 1.0 / (c[0] * c[3]);
    }
}

/// Per-frame linear least squares for [Γ Ω Λ] and a translation correction
/// given the rigid pose and rest shape: each row of the deformation matrix is
/// independent: v_j[r] = Σ_c D[r,c] s̃_j[c] + τ_r with v_j = Rᵀ(w_j − t)/σ.
/// A ridge ((1e-6 + ρ)·n, ρ the LM prior weight) towards the rigid values
/// keeps ill-posed frames rigid. Returns (coefficients before projection, τ).
pub fn linear_init(
    points: &[Vector3<f64>],
    targets: &[Vector3<f64>],
    prior: f64,
) -> ([f64; 18], Vector3<f64>) {
    let mut coef = RIGID_COEFFICIENTS;
    let mut tau = Vector3::zeros();
    let n = points.len();
    let ridge = (1e-6 + prior) * n as f64;
    for row in 0..3 {
        let ks: Vec<usize> = (0..18)
            .filter(|&k| COEFFICIENT_POSITIONS[k].0 == row)
            .collect();
        let m = ks.len() + 1;
        let mut a = DMatrix::<f64>::zeros(m, m);
        let mut rhs = DVector::<f64>::zeros(m);
        let mut phi = vec![0.0; m];
        for (p, v) in points.iter().zip(targets) {
            let b = basis(p);
            for (q, &k) in ks.iter().enumerate() {
                phi[q] = b[COEFFICIENT_POSITIONS[k].1];
            }
            phi[m - 1] = 1.0;
            for q in 0..m {
                rhs[q] += phi[q] * v[row];
                for r in 0..m {
                    a[(q, r)] += phi[q] * phi[r];
                }
            }
        }
        for (q, &k) in ks.iter().enumerate() {
            a[(q, q)] += ridge;
            rhs[q] += ridge * RIGID_COEFFICIENTS[k];
        }
        a[(m - 1, m - 1)] += ridge;
        if let Some(x) = a.lu().solve(&rhs) {
            for (q, &k) in ks.iter().enumerate() {
                coef[k] = x[q];
            }
            tau[row] = x[m - 1];
        }
    }
    (coef, tau)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_is_feasible_and_exact() {
        let b = 0.5;
        for &(g1, g2) in &[(0.5, 0.5), (1.5, 1.5), (0.2, 3.0), (1.0, 1.0), (1.49, 0.51)] {
            let mut c = RIGID_COEFFICIENTS;
            c[0] = g1;
            c[3] = g2;
            c[7] = 0.9;
            project(&mut c, b, true);
            for (k, v) in c.iter().enumerate() {
                let (lo, hi) = bounds(k, b);
                assert!(*v >= lo && *v <= hi, "{k} {v}");
            }
            assert!((c[0] * c[3] * c[5] - 1.0).abs() < 1e-14);
        }
    }
}
