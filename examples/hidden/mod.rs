//! Synthetic cubes whose data never show the true local axes (issue 14),
//! shared by `examples/frame_search.rs` and `tests/fit_frame_search.rs`.
//!
//! The paper's cube (`synthetic_cube`: motion R_i, t_i and coefficients,
//! R_0 = I) drives `points` of its 156 points (seeded subset, which breaks
//! the cube's symmetry so the principal axes are defined), and the whole
//! capture is rotated by a seeded random rotation G, so no frame (not the
//! first either) shows the true axes. Two constructions:
//!
//! - `recentred` (the "same data, true axes ≈ 0 %"): the subset's
//!   rest shape is re-centred on its own centroid before the model is
//!   applied, w_ij = G (R_i scale [Γ Ω Λ]_i s̃((s_j − c̄)/scale) + t_i), so
//!   the true axes reproduce the data exactly; noise (σ, Gaussian per
//!   coordinate) and missing samples (each independently) are added here.
//! - not re-centred: the generator's samples of the subset (shifting the
//!   centroid moves quadratic terms into Γ's lower triangle, so even the
//!   true axes leave a residual; last session's construction).
use nalgebra::{Matrix3, SVector, UnitQuaternion, Vector3};
use quadrig::fit::{basis, deformation_matrix};
use quadrig::markers::Positions;
use quadrig::synth::cube::{synthetic_cube, CubeOptions};
use quadrig::synth::SplitMix64;

pub struct Hidden {
    pub positions: Positions,
    /// The same data without G (the true axes are those of frame 0).
    pub plain: Positions,
    /// True local axes in capture coordinates per frame (G R_i).
    pub axes: Vec<Matrix3<f64>>,
}

pub struct Case {
    pub seed: u64,
    pub frames: usize,
    pub points: usize,
    pub d: f64,
    pub noise: f64,
    pub missing: f64,
    pub recentred: bool,
}

fn random_rotation(rng: &mut SplitMix64) -> Matrix3<f64> {
    let q = nalgebra::Quaternion::new(rng.normal(), rng.normal(), rng.normal(), rng.normal());
    UnitQuaternion::from_quaternion(q)
        .to_rotation_matrix()
        .into_inner()
}

// One recipe: subset, rotation, then either construction per sample.
pub fn hidden_cube(c: &Case) -> Hidden {
    let cube = synthetic_cube(&CubeOptions {
        frames: c.frames,
        deformation: c.d,
        noise: if c.recentred { 0.0 } else { c.noise },
        missing: if c.recentred { 0.0 } else { c.missing },
        gap: 0,
        seed: c.seed,
    });
    let mut rng = SplitMix64::new(0x9e37 ^ c.seed);
    let mut idx: Vec<usize> = (0..156).collect();
    for i in (1..idx.len()).rev() {
        idx.swap(i, rng.below(i + 1));
    }
    let mut keep = idx[..c.points.min(156)].to_vec();
    keep.sort_unstable();
    let g = random_rotation(&mut rng);
    let centre = keep
        .iter()
        .map(|&k| cube.rest_shape[k])
        .sum::<Vector3<f64>>()
        / keep.len() as f64;
    let mut noise = SplitMix64::new(0x6e6f_6973 ^ c.seed);
    let (mut positions, mut plain) = (
        Positions::missing(c.frames, keep.len()),
        Positions::missing(c.frames, keep.len()),
    );
    for f in 0..c.frames {
        let m = deformation_matrix(&cube.coefficients[f]);
        for (j, &k) in keep.iter().enumerate() {
            let w = if c.recentred {
                let s = (cube.rest_shape[k] - centre) / cube.scale;
                let local = m * SVector::<f64, 9>::from(basis(&s)) * cube.scale;
                let e = Vector3::new(noise.normal(), noise.normal(), noise.normal()) * c.noise;
                let gone = noise.next_f64() < c.missing;
                (!gone).then(|| cube.rotations[f] * local + cube.translations[f] + e)
            } else {
                cube.positions.get(f, k)
            };
            positions.set(f, j, w.map(|w| g * w));
            plain.set(f, j, w);
        }
    }
    let axes = cube.rotations.iter().map(|r| g * r).collect();
    Hidden {
        positions,
        plain,
        axes,
    }
}

/// Mean angle (degrees) between the fitted and the true axes over the
/// frames, modulo the model's symmetries (`fit::axes_angle`).
pub fn mean_angle_deg(h: &Hidden, rotations: &[Matrix3<f64>]) -> f64 {
    let n = h.axes.len();
    (0..n)
        .map(|i| quadrig::fit::axes_angle(&h.axes[i], &rotations[i]))
        .sum::<f64>()
        .to_degrees()
        / n as f64
}
