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
//! stay linear.
//!
//! **Peaks** (the hot loop of binding: the far-field clamp and the heat map
//! need max_i |d_i(x)| over every frame, for every vertex): `max_norms`
//! evaluates max_i |Σ_t (A_t B_t)[i, p]| for a block of points as matrix
//! products, one F × n product per term and displacement component, in
//! frame chunks that stay in cache. Each φ_k has one non-zero component
//! (row(k)), so component r of d_i(x) is Σ_{k: row(k) = r} c'_ik φ_k,r(x):
//! `SparseField` splits the 18 coefficients into their three rows (7, 6 and
//! 5 of them) and needs 18 multiply-adds per frame and point instead of the
//! 54 of the dense 18 × 3 product (rotations keep lengths, so the local
//! frame is enough). Inner dimensions are padded to `MIN_INNER` with zeros,
//! the smallest nalgebra hands to its blocked, SIMD `matrixmultiply` kernel
//! (below, it loops column by column).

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

/// Points per block of the peak computations.
pub const BLOCK: usize = 32;

/// Frames per chunk in `max_norms`: three chunk × BLOCK buffers of f64
/// (3 × 512 × 32 × 8 bytes = 393 kB) stay in a core's L2 cache.
pub const FRAME_CHUNK: usize = 512;

/// The smallest inner dimension nalgebra's `gemm` gives to `matrixmultiply`
/// (its `SMALL_DIM` is 5: every dimension must exceed it).
pub const MIN_INNER: usize = 6;

/// `m` with zero columns appended up to `MIN_INNER` (the product with a
/// matching zero-padded right factor is unchanged).
pub fn pad_columns(m: &DMatrix<f64>) -> DMatrix<f64> {
    if m.ncols() >= MIN_INNER || m.ncols() == 0 {
        return m.clone();
    }
    let mut out = DMatrix::zeros(m.nrows(), MIN_INNER);
    out.columns_mut(0, m.ncols()).copy_from(m);
    out
}

/// One term of `max_norms`: `a` F × K (the values) times `b`, which is
/// K × n for one displacement component (`component: Some(c)`, c in 0..3)
/// or K × 3n with column 3p + c for component c of point p (`None`).
pub struct Term<'a> {
    pub component: Option<usize>,
    pub a: &'a DMatrix<f64>,
    pub b: DMatrix<f64>,
}

/// For n points: max over the F frames of |d_i(p)|, d_i(p) the sum of the
/// terms' products (row i; columns of point p).
pub fn max_norms(terms: &[Term<'_>], frames: usize, n: usize) -> Vec<f64> {
    let mut m2 = vec![0.0f64; n];
    if n == 0 || frames == 0 {
        return m2;
    }
    let chunk = FRAME_CHUNK.min(frames);
    let mut buf = DMatrix::<f64>::zeros(chunk, 3 * n);
    let mut i0 = 0;
    while i0 < frames {
        let len = chunk.min(frames - i0);
        buf.fill(0.0);
        for t in terms {
            let a = t.a.rows(i0, len);
            match t.component {
                Some(c) => buf
                    .columns_with_step_mut(c, n, 2)
                    .rows_mut(0, len)
                    .gemm(1.0, &a, &t.b, 1.0),
                None => buf.rows_mut(0, len).gemm(1.0, &a, &t.b, 1.0),
            }
        }
        for (p, m) in m2.iter_mut().enumerate() {
            let (x, y, z) = (
                buf.column(3 * p),
                buf.column(3 * p + 1),
                buf.column(3 * p + 2),
            );
            for i in 0..len {
                *m = m.max(x[i] * x[i] + y[i] * y[i] + z[i] * z[i]);
            }
        }
        i0 += len;
    }
    m2.into_iter().map(f64::sqrt).collect()
}

/// A segment's F × 18 coefficient deviations split by displacement
/// component (module docs): for peaks of its field d_i(x) at any point.
pub struct SparseField {
    scale: f64,
    /// Per component r: the coefficients k with row(k) = r.
    keys: [Vec<usize>; 3],
    /// Per component r: F × max(|keys[r]|, MIN_INNER), those columns of C'.
    values: [DMatrix<f64>; 3],
}

impl SparseField {
    /// The field of a segment of normalisation length `scale` (its fit's)
    /// with per-frame deviations `dev` (F × 18, the exact keys' values).
    pub fn new(scale: f64, dev: &DMatrix<f64>) -> SparseField {
        let keys: [Vec<usize>; 3] = std::array::from_fn(|r| {
            (0..KEYS)
                .filter(|&k| COEFFICIENT_POSITIONS[k].0 == r)
                .collect()
        });
        let values = std::array::from_fn(|r| {
            let ks = &keys[r];
            let mut m = DMatrix::zeros(dev.nrows(), ks.len().max(MIN_INNER));
            for (q, &k) in ks.iter().enumerate() {
                m.set_column(q, &dev.column(k));
            }
            m
        });
        SparseField {
            scale,
            keys,
            values,
        }
    }

    /// max_i |d_i(x)| for each local point (any number; blocks of `BLOCK`).
    pub fn peaks(&self, points: &[Vector3<f64>]) -> Vec<f64> {
        let frames = self.values[0].nrows();
        points
            .chunks(BLOCK)
            .flat_map(|chunk| {
                let bases: Vec<[f64; 9]> = chunk.iter().map(|x| basis(&(x / self.scale))).collect();
                let terms: Vec<Term<'_>> = (0..3)
                    .map(|r| {
                        let ks = &self.keys[r];
                        let b = DMatrix::from_fn(self.values[r].ncols(), chunk.len(), |q, p| {
                            if q < ks.len() {
                                self.scale * bases[p][COEFFICIENT_POSITIONS[ks[q]].1]
                            } else {
                                0.0
                            }
                        });
                        Term {
                            component: Some(r),
                            a: &self.values[r],
                            b,
                        }
                    })
                    .collect();
                max_norms(&terms, frames, chunk.len())
            })
            .collect()
    }
}

/// The far-field bound of a segment: the largest model displacement
/// |d_i(s_j)| of any of its markers over the take.
pub fn marker_limit(field: &SparseField, fit: &SegmentFit) -> f64 {
    field.peaks(&fit.rest_shape).into_iter().fold(0.0, f64::max)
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
    fn sparse_peaks_are_the_largest_norm_of_the_dense_field() {
        let mut rng = 0x2545f4914f6cdd1du64;
        let mut next = move || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let frames = 1_100; // more than two frame chunks
        let dev = DMatrix::from_fn(frames, KEYS, |_, _| 0.1 * next());
        let points: Vec<Vector3<f64>> = (0..45)
            .map(|_| Vector3::new(next(), next(), next()) * 40.0)
            .collect();
        let scale = 29.0;
        let got = SparseField::new(scale, &dev).peaks(&points);
        for (p, x) in points.iter().enumerate() {
            let b = basis(&(x / scale));
            let phi: Vec<Vector3<f64>> = (0..KEYS)
                .map(|k| {
                    let (row, col) = COEFFICIENT_POSITIONS[k];
                    let mut v = Vector3::zeros();
                    v[row] = scale * b[col];
                    v
                })
                .collect();
            let want = (0..frames)
                .map(|i| {
                    (0..KEYS)
                        .map(|k| phi[k] * dev[(i, k)])
                        .sum::<Vector3<f64>>()
                        .norm()
                })
                .fold(0.0, f64::max);
            assert!(
                (got[p] - want).abs() <= 1e-12 * want,
                "{p}: {} {want}",
                got[p]
            );
        }
    }

    #[test]
    fn max_norms_sums_terms_per_component_and_pads() {
        // On x: a padded term and a plain one; on z: one; and a dense term
        // (both components of both points). 3 frames, 2 points.
        let a1 = pad_columns(&DMatrix::from_row_slice(3, 1, &[1.0, -3.0, 2.0]));
        let a2 = DMatrix::from_row_slice(3, 1, &[0.5, 0.0, 0.0]);
        let mut b1 = DMatrix::zeros(MIN_INNER, 2);
        b1[(0, 0)] = 1.0;
        b1[(0, 1)] = 2.0;
        let terms = [
            Term {
                component: Some(0),
                a: &a1,
                b: b1,
            },
            Term {
                component: Some(0),
                a: &a2,
                b: DMatrix::from_row_slice(1, 2, &[2.0, 0.0]),
            },
            Term {
                component: Some(2),
                a: &a2,
                b: DMatrix::from_row_slice(1, 2, &[0.0, 8.0]),
            },
            Term {
                component: None,
                a: &a2,
                b: DMatrix::from_row_slice(1, 6, &[0.0, 0.0, 0.0, 0.0, 6.0, 0.0]),
            },
        ];
        let m = max_norms(&terms, 3, 2);
        // Point 0: x = [2, -3, 2]; point 1: x = [2, -6, 4], y = [3, 0, 0],
        // z = [4, 0, 0].
        assert!((m[0] - 3.0).abs() < 1e-12, "{m:?}");
        assert!((m[1] - 6.0).abs() < 1e-12, "{m:?}");
        let m = max_norms(&terms[1..], 3, 2);
        assert!((m[1] - 5.0).abs() < 1e-12, "{m:?}");
    }
}
