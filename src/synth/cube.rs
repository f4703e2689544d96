//! The synthetic cube of the paper's experiments (Sec. 4.1): 156 surface
//! points of a cube of side 2 moving rigidly and deforming with the
//! quadratic model.
//!
//! Points (exactly 156, no duplicates): on each of the 12 edges the 5
//! interior points at {−2/3, −1/3, 0, 1/3, 2/3} along the edge (60 points),
//! and on each of the 6 faces the 4×4 interior grid at {−3/4, −1/4, 1/4, 3/4}
//! (96 points). No corners. The centroid is the origin.
//!
//! Motion: R_i = exp([ω(τ_i)]×)·exp([ω(τ_0)]×)ᵀ with ω a sum of sinusoids
//! (≈ 1 rad per axis), so R_0 = I: the deformation is defined in the shape's
//! own frame (the fit's `LocalFrame::First` convention). Translations are
//! sums of sinusoids (≈ 3 units per axis).
//!
//! Deformation (same convention as `fit`: w = R·scale·[Γ Ω Λ] s̃(s/scale) + t):
//! every free entry except the Γ diagonal is a smooth random signal (sum of
//! three sinusoids, 0.5–3 cycles over the take) scaled so that its maximum
//! |value − rigid| is exactly d. The Γ diagonal follows the volume
//! constraint: ln Γ11 and ln Γ22 are such signals, ln Γ33 = −ln Γ11 − ln Γ22,
//! and the two are scaled together so that the largest |Γkk − 1| of the
//! three is exactly d (so Γ33 also stays within ±d of 1).
//!
//! Noise: Gaussian with standard deviation `noise` on every coordinate of
//! the observed samples. Missing: every sample independently with
//! probability `missing`, plus (if `gap` > 0) one run of `gap` consecutive
//! frames per marker at a random start. `clean` has every sample, noise-free.

use crate::error::{Error, Result};
use crate::fit::{basis, deformation_matrix, GAMMA_33, RIGID_COEFFICIENTS};
use crate::markers::Positions;
use crate::synth::SplitMix64;
use nalgebra::{Matrix3, SVector, Vector3};
use std::f64::consts::PI;

#[derive(Clone, Debug)]
pub struct CubeOptions {
    pub frames: usize,
    /// Maximum |coefficient − rigid value| (d).
    pub deformation: f64,
    pub noise: f64,
    pub missing: f64,
    pub gap: usize,
    pub seed: u64,
}

impl Default for CubeOptions {
    fn default() -> Self {
        CubeOptions {
            frames: 500,
            deformation: 0.3,
            noise: 0.0,
            missing: 0.0,
            gap: 0,
            seed: 0,
        }
    }
}

#[derive(Clone, Debug)]
pub struct CubeData {
    /// Observed samples (noisy, with missing samples as NaN).
    pub positions: Positions,
    /// Every sample, noise-free.
    pub clean: Positions,
    pub rotations: Vec<Matrix3<f64>>,
    pub translations: Vec<Vector3<f64>>,
    pub coefficients: Vec<[f64; 18]>,
    /// Rest shape, capture units, centred.
    pub rest_shape: Vec<Vector3<f64>>,
    /// RMS radius of the rest shape.
    pub scale: f64,
}

/// The 156 cube points (see module docs).
pub fn cube_points() -> Vec<Vector3<f64>> {
    let mut pts = Vec::with_capacity(CUBE_POINTS);
    let edge = [-2.0 / 3.0, -1.0 / 3.0, 0.0, 1.0 / 3.0, 2.0 / 3.0];
    for axis in 0..3 {
        for &a in &[-1.0, 1.0] {
            for &b in &[-1.0, 1.0] {
                for &e in &edge {
                    let mut p = Vector3::zeros();
                    p[axis] = e;
                    p[(axis + 1) % 3] = a;
                    p[(axis + 2) % 3] = b;
                    pts.push(p);
                }
            }
        }
    }
    let grid = [-0.75, -0.25, 0.25, 0.75];
    for axis in 0..3 {
        for &side in &[-1.0, 1.0] {
            for &u in &grid {
                for &v in &grid {
                    let mut p = Vector3::zeros();
                    p[axis] = side;
                    p[(axis + 1) % 3] = u;
                    p[(axis + 2) % 3] = v;
                    pts.push(p);
                }
            }
        }
    }
    pts
}

/// A smooth random signal over `n` frames with max |x| = 1.
fn signal(rng: &mut SplitMix64, n: usize) -> Vec<f64> {
    let comps: Vec<(f64, f64, f64)> = (0..3)
        .map(|_| {
            (
                0.5 + 2.5 * rng.next_f64(),
                2.0 * PI * rng.next_f64(),
                0.3 + 0.7 * rng.next_f64(),
            )
        })
        .collect();
    let x: Vec<f64> = (0..n)
        .map(|i| {
            let tau = i as f64 / n.max(1) as f64;
            comps
                .iter()
                .map(|(f, ph, a)| a * (2.0 * PI * f * tau + ph).sin())
                .sum()
        })
        .collect();
    let m = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    x.iter()
        .map(|v| if m > 0.0 { v / m } else { 0.0 })
        .collect()
}

fn rot_exp(w: &Vector3<f64>) -> Matrix3<f64> {
    nalgebra::Rotation3::new(*w).into_inner()
}

impl CubeOptions {
    /// Check the options (the rules `quadrig.synthetic_cube` applies):
    /// frames in 1..=[`MAX_SYNTHETIC_SAMPLES`](super::MAX_SYNTHETIC_SAMPLES)
    /// / 156, deformation and missing fraction in [0, 1), noise ≥ 0.
    pub fn validate(&self) -> Result<()> {
        if self.frames == 0 {
            return Err(Error::invalid("frames must be at least 1"));
        }
        super::check_size("synthetic cube", self.frames, CUBE_POINTS)?;
        if !(0.0..1.0).contains(&self.deformation) {
            return Err(Error::invalid(format!(
                "deformation must be in [0, 1), got {}",
                self.deformation
            )));
        }
        if !(self.noise.is_finite() && self.noise >= 0.0) {
            return Err(Error::invalid(format!(
                "noise must be >= 0, got {}",
                self.noise
            )));
        }
        if !(0.0..1.0).contains(&self.missing) {
            return Err(Error::invalid(format!(
                "missing must be in [0, 1), got {}",
                self.missing
            )));
        }
        Ok(())
    }
}

/// Points of the cube (`cube_points`).
pub const CUBE_POINTS: usize = 156;

/// [`synthetic_cube`] for options from outside (Python, command line):
/// validated first, so a bad or oversized request is an error, not a
/// panic or an aborted allocation.
pub fn try_synthetic_cube(o: &CubeOptions) -> Result<CubeData> {
    o.validate()?;
    Ok(synthetic_cube(o))
}

// Long on purpose: the paper's recipe in order (points, motion,
// deformation per frame, noise, missing samples and gaps).
/// Generate the cube; options are trusted (tests, examples); use
/// [`try_synthetic_cube`] for anything a user passed.
pub fn synthetic_cube(o: &CubeOptions) -> CubeData {
    let n = o.frames;
    let mut rng = SplitMix64::new(o.seed ^ 0x5155_4144_5249_4721);
    let rest = cube_points();
    let np = rest.len();
    let scale = (rest.iter().map(|p| p.norm_squared()).sum::<f64>() / np as f64).sqrt();
    let d = o.deformation;

    // Rigid motion.
    let om: Vec<Vec<f64>> = (0..3).map(|_| signal(&mut rng, n)).collect();
    let tr: Vec<Vec<f64>> = (0..3).map(|_| signal(&mut rng, n)).collect();
    let omega = |i: usize| Vector3::new(om[0][i], om[1][i], om[2][i]);
    let r0t = if n > 0 {
        rot_exp(&omega(0)).transpose()
    } else {
        Matrix3::identity()
    };
    let rotations: Vec<Matrix3<f64>> = (0..n).map(|i| rot_exp(&omega(i)) * r0t).collect();
    let translations: Vec<Vector3<f64>> = (0..n)
        .map(|i| Vector3::new(3.0 * tr[0][i], 3.0 * tr[1][i], 3.0 * tr[2][i]))
        .collect();

    // Deformation signals.
    let mut coefficients = vec![RIGID_COEFFICIENTS; n];
    for k in 0..18 {
        if k == 0 || k == 3 || k == GAMMA_33 {
            continue;
        }
        let x = signal(&mut rng, n);
        for i in 0..n {
            coefficients[i][k] = RIGID_COEFFICIENTS[k] + d * x[i];
        }
    }
    let l1 = signal(&mut rng, n);
    let l2 = signal(&mut rng, n);
    let dev = |a: f64| -> f64 {
        (0..n).fold(0.0f64, |m, i| {
            let (x, y) = (a * l1[i], a * l2[i]);
            m.max((x.exp() - 1.0).abs())
                .max((y.exp() - 1.0).abs())
                .max(((-x - y).exp() - 1.0).abs())
        })
    };
    let alpha = if d > 0.0 && dev(1.0) > 0.0 {
        let (mut lo, mut hi) = (0.0, 1.0);
        while dev(hi) < d {
            hi *= 2.0;
        }
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if dev(mid) < d {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    } else {
        0.0
    };
    for i in 0..n {
        let (x, y) = (alpha * l1[i], alpha * l2[i]);
        coefficients[i][0] = x.exp();
        coefficients[i][3] = y.exp();
        coefficients[i][GAMMA_33] = 1.0 / (coefficients[i][0] * coefficients[i][3]);
    }

    let mut clean = Positions::missing(n, np);
    for i in 0..n {
        let m = deformation_matrix(&coefficients[i]);
        for (j, p) in rest.iter().enumerate() {
            let b = SVector::<f64, 9>::from(basis(&(p / scale)));
            let w = rotations[i] * (m * b) * scale + translations[i];
            clean.set(i, j, Some(w));
        }
    }
    let mut positions = clean.clone();
    if o.noise > 0.0 {
        for i in 0..n {
            for j in 0..np {
                let w = positions.get(i, j).unwrap();
                let e = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * o.noise;
                positions.set(i, j, Some(w + e));
            }
        }
    }
    if o.missing > 0.0 {
        for i in 0..n {
            for j in 0..np {
                if rng.next_f64() < o.missing {
                    positions.set(i, j, None);
                }
            }
        }
    }
    if o.gap > 0 && n > 0 {
        for j in 0..np {
            let len = o.gap.min(n);
            let start = rng.below(n - len + 1);
            for i in start..start + len {
                positions.set(i, j, None);
            }
        }
    }
    CubeData {
        positions,
        clean,
        rotations,
        translations,
        coefficients,
        rest_shape: rest,
        scale,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cube_has_156_distinct_points() {
        let p = cube_points();
        assert_eq!(p.len(), 156);
        for a in 0..p.len() {
            for b in a + 1..p.len() {
                assert!((p[a] - p[b]).norm() > 1e-9);
            }
        }
        assert!(p.iter().sum::<Vector3<f64>>().norm() < 1e-12);
    }

    #[test]
    fn signals_reach_d_and_volume_holds() {
        let c = synthetic_cube(&CubeOptions {
            frames: 200,
            deformation: 0.2,
            ..Default::default()
        });
        for k in 0..18 {
            let m = c
                .coefficients
                .iter()
                .map(|v| (v[k] - RIGID_COEFFICIENTS[k]).abs())
                .fold(0.0, f64::max);
            assert!(m <= 0.2 + 1e-9, "{k} {m}");
        }
        let diag = c
            .coefficients
            .iter()
            .flat_map(|v| [v[0] - 1.0, v[3] - 1.0, v[5] - 1.0])
            .fold(0.0f64, |m, x| m.max(x.abs()));
        assert!((diag - 0.2).abs() < 1e-9);
        for v in &c.coefficients {
            assert!((v[0] * v[3] * v[5] - 1.0).abs() < 1e-12);
        }
        assert!((c.rotations[0] - Matrix3::identity()).norm() < 1e-12);
    }
}
