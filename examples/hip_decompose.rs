//! Vicon walk: the fitted hip centres against CGM 2.4's, the error split
//! along CGM's pelvis axes (anterior, lateral-left, proximal).
//!
//! `cargo run --release --example hip_decompose`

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
            println!(
                "{:>9} {child}: mean |e| {:.1} mm, mean e (ant, left, prox) = ({:+.1}, {:+.1}, {:+.1}) mm, cond {:.3}, rot {:.1}°, residual {:.1} mm, frames {}",
                model.as_str(), dist / n, m.x, m.y, m.z, j.conditioning, j.rotation_deg, j.residual, n
            );
        }
    }
    Ok(())
}
