//! Vicon walk: the fitted hip centres against CGM 2.4's, the error split
//! along CGM's pelvis axes (anterior, lateral-left, proximal).
//!
//! `cargo run --release --features eval --example hip_decompose`

use nalgebra::Vector3;
use quadrig::eval::file_joints::fit_map_body;
use quadrig::eval::segments::SegmentMap;
use quadrig::fit::Model;
use quadrig::joints::JointKind;

fn main() -> quadrig::Result<()> {
    // `-- path/to/map.json`: another segment map of the same file.
    let p = std::env::args().nth(1).map_or_else(
        || {
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("tests/data/segments/vicon_pycgm2_cgm24_walking01.json")
        },
        std::path::PathBuf::from,
    );
    let map = SegmentMap::load(&p)?;
    let cap = quadrig::io::read(quadrig::eval::shared_data_dir().join(&map.file))?;
    let col = |l: &str| cap.index_of(l).expect(l);
    let kinds = [
        ("L_thigh", JointKind::Universal),
        ("R_thigh", JointKind::Universal),
        ("L_shank", JointKind::Hinge),
        ("R_shank", JointKind::Hinge),
    ];
    for model in [Model::Rigid, Model::Weighted, Model::Quadratic] {
        let body = fit_map_body(&cap, &map, model, &kinds)?;
        for (child, label) in [("L_thigh", "LHJC_CGM_2.4"), ("R_thigh", "RHJC_CGM_2.4")] {
            let j = body.joint_of_child(child).unwrap();
            let (o, a, l, pr, r) = (
                col("PELO"),
                col("PELA"),
                col("PELL"),
                col("PELP"),
                col(label),
            );
            let mut sum = Vector3::zeros();
            let mut n = 0.0;
            let mut dist = 0.0;
            for f in 0..cap.frames() {
                let g = |c| cap.positions.get(f, c);
                let (Some(po), Some(pa), Some(pl), Some(pp), Some(pr_)) =
                    (g(o), g(a), g(l), g(pr), g(r))
                else {
                    continue;
                };
                let c = j.centre_world[f];
                if !c.iter().all(|v| v.is_finite()) {
                    continue;
                }
                let e = c - pr_;
                let ax = [
                    (pa - po).normalize(),
                    (pl - po).normalize(),
                    (pp - po).normalize(),
                ];
                sum += Vector3::new(e.dot(&ax[0]), e.dot(&ax[1]), e.dot(&ax[2]));
                dist += e.norm();
                n += 1.0;
            }
            let m = sum / n;
            // How well the segment motions agree with each centre: the
            // SCoRE residual RMS |R1 d1 + t1 − R2 d2 − t2| at the fitted
            // centre, and at CGM's (d1 = its mean in the parent frame, d2
            // the best match in the child frame).
            let (pm, cm) = (
                &body.segments[body.segment_index(&j.parent).unwrap()]
                    .1
                    .motion,
                &body.segments[body.segment_index(child).unwrap()].1.motion,
            );
            let both: Vec<usize> = (0..cap.frames())
                .filter(|&f| pm.valid[f] && cm.valid[f])
                .collect();
            let local = |mot: &quadrig::motion::RigidMotion, f: usize, p: Vector3<f64>| {
                mot.rotations[f].transpose() * (p - mot.translations[f])
            };
            let refs: Vec<usize> = both
                .iter()
                .copied()
                .filter(|&f| cap.positions.get(f, r).is_some())
                .collect();
            let d1 = refs
                .iter()
                .map(|&f| local(pm, f, cap.positions.get(f, r).unwrap()))
                .sum::<Vector3<f64>>()
                / refs.len() as f64;
            let d2 = both
                .iter()
                .map(|&f| local(cm, f, pm.apply(f, &d1)))
                .sum::<Vector3<f64>>()
                / both.len() as f64;
            let rms = |a: &Vector3<f64>, b: &Vector3<f64>| {
                (both
                    .iter()
                    .map(|&f| (pm.apply(f, a) - cm.apply(f, b)).norm_squared())
                    .sum::<f64>()
                    / both.len() as f64)
                    .sqrt()
            };
            println!(
                "{:>9} {child}: mean |e| {:.1} mm, mean e (ant, left, prox) = ({:+.1}, {:+.1}, {:+.1}) mm, cond {:.3}, rot {:.1}°, residual {:.2} mm (at CGM's centre {:.2} mm), frames {}",
                model.as_str(), dist / n, m.x, m.y, m.z, j.conditioning, j.rotation_deg, j.residual,
                rms(&d1, &d2), n
            );
        }
    }
    Ok(())
}
