//! The quadratic model as a displacement field over a segment's local frame
//! (paper eqs. 17–19 with the coefficient convention of `crate::fit`).
//!
//! With ŝ = x / scale, the model position of a local point x at frame i is
//! `scale · [Γ_i Ω_i Λ_i] s̃(ŝ)`, and since the rigid case gives x back, the
//! local displacement is linear in the coefficients' deviations from rigid:
//!
//! ```text
//! d_i(x) = Σ_k c'_ik φ_k(x),   c'_ik = c_ik − c_rigid,k,
//! φ_k(x) = scale · e_row(k) · s̃_col(k)(ŝ)          (18 entries, Γ33 included)
//! ```
//!
//! so one key per coefficient reproduces the model exactly, with Γ33 a key
//! of its own (value Γ33 − 1) even under the volume constraint: the values
//! stay linear. `frame_max` evaluates max_i |Σ_t V_t O_t| for blocks of
//! vertices as matrix products (the hot loop of binding).

use nalgebra::{DMatrix, Vector3};

use crate::fit::{basis, SegmentFit, COEFFICIENT_POSITIONS, RIGID_COEFFICIENTS};

/// Number of exact keys per segment (every coefficient, Γ33 included).
pub const KEYS: usize = 18;

/// φ_k(x) for the 18 coefficients, local frame.
pub fn key_fields(fit: &SegmentFit, x: &Vector3<f64>) -> [Vector3<f64>; KEYS] {
    let b = basis(&(x / fit.scale));
    let mut out = [Vector3::zeros(); KEYS];
    for (k, o) in out.iter_mut().enumerate() {
        let (row, col) = COEFFICIENT_POSITIONS[k];
        o[row] = fit.scale * b[col];
    }
    out
}

/// c'_ik = c_ik − c_rigid,k as an F × 18 matrix (the exact keys' values).
pub fn deviations(fit: &SegmentFit) -> DMatrix<f64> {
    let f = fit.coefficients.len();
    DMatrix::from_fn(f, KEYS, |i, k| {
        fit.coefficients[i][k] - RIGID_COEFFICIENTS[k]
    })
}

/// True when the fit deforms at all (the rig builder's rule: a quadratic
/// fit, or coefficients off rigid somewhere).
pub fn deformable(fit: &SegmentFit) -> bool {
    fit.model == crate::fit::Model::Quadratic
        || fit.coefficients.iter().any(|c| *c != RIGID_COEFFICIENTS)
}

/// Key fields of `points` as a K × 3n matrix (column 3v + c), each field
/// mapped by `map` (a rotation, a weight).
pub fn field_matrix(
    fit: &SegmentFit,
    points: &[Vector3<f64>],
    map: impl Fn(usize, &Vector3<f64>) -> Vector3<f64>,
) -> DMatrix<f64> {
    let mut o = DMatrix::zeros(KEYS, 3 * points.len());
    for (v, x) in points.iter().enumerate() {
        for (k, phi) in key_fields(fit, x).iter().enumerate() {
            let m = map(v, phi);
            for c in 0..3 {
                o[(k, 3 * v + c)] = m[c];
            }
        }
    }
    o
}

/// Vertices per block in `frame_max` (a block's F × 3n buffer stays in
/// cache: 2,751 frames × 96 columns × 8 bytes = 2.1 MB).
pub const BLOCK: usize = 32;

/// For n points: max over frames i of |Σ_t (V_t O_t)[i, 3v..3v+3]|, each
/// term a values matrix V_t (F × K_t) and offsets O_t (K_t × 3n).
pub fn frame_max(terms: &[(&DMatrix<f64>, &DMatrix<f64>)], frames: usize, n: usize) -> Vec<f64> {
    let mut buf = DMatrix::<f64>::zeros(frames, 3 * n);
    for (v, o) in terms {
        buf.gemm(1.0, v, o, 1.0);
    }
    (0..n)
        .map(|p| {
            let (x, y, z) = (
                buf.column(3 * p),
                buf.column(3 * p + 1),
                buf.column(3 * p + 2),
            );
            let mut m2: f64 = 0.0;
            for i in 0..frames {
                m2 = m2.max(x[i] * x[i] + y[i] * y[i] + z[i] * z[i]);
            }
            m2.sqrt()
        })
        .collect()
}

/// The far-field bound of a segment: the largest model displacement
/// |d_i(s_j)| of any of its markers over the take.
pub fn marker_limit(fit: &SegmentFit, dev: &DMatrix<f64>) -> f64 {
    let frames = fit.coefficients.len();
    fit.rest_shape
        .chunks(BLOCK)
        .map(|chunk| {
            let o = field_matrix(fit, chunk, |_, phi| *phi);
            frame_max(&[(dev, &o)], frames, chunk.len())
                .into_iter()
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::deformation_matrix;
    use nalgebra::SVector;

    #[test]
    fn key_fields_reproduce_the_model() {
        let mut c = RIGID_COEFFICIENTS;
        for (k, v) in c.iter_mut().enumerate() {
            *v += 0.03 * (k as f64 + 1.0) * if k % 2 == 0 { 1.0 } else { -1.0 };
        }
        let scale = 37.0;
        let x = Vector3::new(12.0, -5.0, 20.0);
        let b = basis(&(x / scale));
        let model = deformation_matrix(&c) * SVector::<f64, 9>::from_column_slice(&b) * scale;
        let fit_like = |x: &Vector3<f64>| {
            let b = basis(&(x / scale));
            let mut out = [Vector3::zeros(); KEYS];
            for (k, o) in out.iter_mut().enumerate() {
                let (row, col) = COEFFICIENT_POSITIONS[k];
                o[row] = scale * b[col];
            }
            out
        };
        let d: Vector3<f64> = fit_like(&x)
            .iter()
            .enumerate()
            .map(|(k, phi)| phi * (c[k] - RIGID_COEFFICIENTS[k]))
            .sum();
        assert!((x + d - model).norm() < 1e-12);
    }

    #[test]
    fn frame_max_is_the_largest_norm() {
        let v = DMatrix::from_row_slice(3, 1, &[1.0, -3.0, 2.0]);
        let o = DMatrix::from_row_slice(1, 6, &[1.0, 0.0, 0.0, 0.0, 2.0, 2.0]);
        let m = frame_max(&[(&v, &o)], 3, 2);
        assert!((m[0] - 3.0).abs() < 1e-12);
        assert!((m[1] - 3.0 * 8f64.sqrt()).abs() < 1e-12);
    }
}
