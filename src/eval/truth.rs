//! Bone-pin ground truth poses (STA open data, Cereatti et al. 2017): CSV
//! `frame,segment,R00..R22,tx_mm,ty_mm,tz_mm`, frames 1-based, R row-major
//! local→global: p_global = R · p_local + t.

use crate::error::{Error, Result};
use crate::motion::RigidMotion;
use nalgebra::{Matrix3, Vector3};
use std::path::Path;

/// Per segment (in order of first appearance) the true bone motion; frames
/// without a row are invalid (identity).
pub fn read_truth_poses(path: &Path) -> Result<Vec<(String, RigidMotion)>> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut rows: Vec<(usize, String, Matrix3<f64>, Vector3<f64>)> = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let cols: Vec<&str> = line.split(',').map(str::trim).collect();
        let bad = |what: &str| Error::format(path, format!("line {}: {what}", n + 1));
        if cols.len() != 14 {
            return Err(bad(&format!("{} columns, expected 14", cols.len())));
        }
        let frame: usize = cols[0]
            .parse()
            .map_err(|_| bad("frame is not an integer"))?;
        if frame == 0 {
            return Err(bad("frames are 1-based, got 0"));
        }
        let v: Vec<f64> = cols[2..]
            .iter()
            .map(|c| c.parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| bad("non-numeric pose value"))?;
        let r = Matrix3::from_row_slice(&v[..9]);
        let t = Vector3::new(v[9], v[10], v[11]);
        rows.push((frame - 1, cols[1].to_string(), r, t));
    }
    let frames = rows.iter().map(|r| r.0 + 1).max().unwrap_or(0);
    let mut out: Vec<(String, RigidMotion)> = Vec::new();
    for (f, seg, r, t) in rows {
        let k = match out.iter().position(|(n, _)| *n == seg) {
            Some(k) => k,
            None => {
                out.push((
                    seg.clone(),
                    RigidMotion {
                        rotations: vec![Matrix3::identity(); frames],
                        translations: vec![Vector3::zeros(); frames],
                        valid: vec![false; frames],
                    },
                ));
                out.len() - 1
            }
        };
        let m = &mut out[k].1;
        m.rotations[f] = r;
        m.translations[f] = t;
        m.valid[f] = true;
    }
    Ok(out)
}
