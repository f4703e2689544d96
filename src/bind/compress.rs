//! Compressed keys: per segment, the principal components of the per-frame
//! displacement over its region, enough to keep a share `energy` of it.
//!
//! The displacement of frame i over the region is X_i = Σ_k c'_ik O_k
//! (exact keys O_k, rows of O, weights and attenuation included), so
//! X = C' O with C' the F × 18 values and O the 18 × 3n offsets. Its SVD
//! never needs the F × 3n matrix: with P = O Oᵀ (18 × 18) and
//! M = P^½ C'ᵀC' P^½ = Z Σ² Zᵀ,
//!
//! ```text
//! X = Σ_j (C' P^½ z_j) (P^+½ z_j)ᵀ O
//! ```
//!
//! term j being the j-th singular pair (values u_j = C' P^½ z_j, offsets
//! (P^+½ z_j)ᵀ O, orthogonal on both sides). The first n terms with
//! Σ_{j≤n} σ_j² ≥ energy · Σ σ_j² are kept (the best rank-n approximation);
//! the residual is Σ_{j>n} σ_j² / Σ σ_j², exact. Each kept key is scaled so
//! that its largest |value| over the take is 1 (a slider in [−1, 1]).
//! Uncentred on purpose: value 0 is the rest shape.

use nalgebra::{DMatrix, SymmetricEigen};

/// The kept components of one segment.
pub struct Compressed {
    /// n × 3m: offsets of the kept keys.
    pub offsets: DMatrix<f64>,
    /// F × n: their values per frame.
    pub values: DMatrix<f64>,
    /// Relative energy left out.
    pub residual: f64,
}

/// P^½ and P^+½ of a symmetric positive semi-definite matrix (eigenvalues
/// below 1e-12 of the largest treated as 0).
fn roots(p: &DMatrix<f64>) -> (DMatrix<f64>, DMatrix<f64>) {
    let e = SymmetricEigen::new(p.clone());
    let top = e.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let n = p.nrows();
    let mut half = DMatrix::zeros(n, n);
    let mut inv = DMatrix::zeros(n, n);
    for (j, &l) in e.eigenvalues.iter().enumerate() {
        if l > 1e-12 * top && l > 0.0 {
            let q = e.eigenvectors.column(j);
            half += q * q.transpose() * l.sqrt();
            inv += q * q.transpose() / l.sqrt();
        }
    }
    (half, inv)
}

/// Principal components of X = values · offsets keeping `energy` of ‖X‖².
pub fn compress(offsets: &DMatrix<f64>, values: &DMatrix<f64>, energy: f64) -> Compressed {
    let frames = values.nrows();
    let width = offsets.ncols();
    let p = offsets * offsets.transpose();
    let (half, inv) = roots(&p);
    let m = &half * (values.transpose() * values) * &half;
    let e = SymmetricEigen::new(m);
    let mut order: Vec<usize> = (0..e.eigenvalues.len()).collect();
    order.sort_by(|&a, &b| e.eigenvalues[b].total_cmp(&e.eigenvalues[a]));
    let sig2: Vec<f64> = order.iter().map(|&j| e.eigenvalues[j].max(0.0)).collect();
    let total: f64 = sig2.iter().sum();
    if total <= 0.0 {
        return Compressed {
            offsets: DMatrix::zeros(0, width),
            values: DMatrix::zeros(frames, 0),
            residual: 0.0,
        };
    }
    let mut kept = 0;
    let mut acc = 0.0;
    while kept < sig2.len() && acc < energy * total {
        acc += sig2[kept];
        kept += 1;
    }
    let dropped: f64 = sig2[kept..].iter().sum();
    let mut out_o = DMatrix::zeros(kept, width);
    let mut out_v = DMatrix::zeros(frames, kept);
    for (slot, &j) in order.iter().take(kept).enumerate() {
        let z = e.eigenvectors.column(j);
        let u = values * (&half * z);
        let g = &inv * z;
        let o = g.transpose() * offsets;
        let peak = u.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        let s = if peak > 0.0 { peak } else { 1.0 };
        out_v.set_column(slot, &(u / s));
        out_o.set_row(slot, &(o * s));
    }
    Compressed {
        offsets: out_o,
        values: out_v,
        residual: (dropped / total).clamp(0.0, 1.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn residual_is_the_energy_left_out() {
        // Rank-2 displacement plus a small third component.
        let frames = 40;
        let values = DMatrix::from_fn(frames, 3, |i, k| {
            let t = i as f64 * 0.3;
            [t.sin(), (0.7 * t).cos(), 0.01 * (2.3 * t).sin()][k]
        });
        let offsets = DMatrix::from_fn(3, 12, |k, c| ((k * 7 + c * 3) % 5) as f64 - 2.0);
        let x = &values * &offsets;
        for energy in [0.5, 0.99, 1.0] {
            let c = compress(&offsets, &values, energy);
            let approx = &c.values * &c.offsets;
            let left = (&x - approx).norm_squared() / x.norm_squared();
            assert!((left - c.residual).abs() < 1e-9, "{left} {}", c.residual);
            assert!(c.residual <= 1.0 - energy + 1e-12);
            let peak = c.values.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            assert!((peak - 1.0).abs() < 1e-12);
        }
        assert_eq!(compress(&offsets, &values, 0.99).values.ncols(), 2);
    }
}
