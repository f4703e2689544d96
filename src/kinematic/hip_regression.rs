//! Hip joint centres from the pelvis markers by Harrington et al. (2007,
//! J Biomech 40:595–602), used as a weak prior where the motion does not
//! determine the hips (a walk rotates the hip ~16°: SCoRE is ill posed).
//!
//! Pelvis frame: origin O at the ASIS midpoint, z toward the right ASIS,
//! x anterior (from the PSIS midpoint, or the sacrum marker, toward O,
//! made orthogonal to z), y = z × x superior. With the pelvis width
//! PW = |RASI − LASI| and depth PD = |O − PSIS midpoint| (mm):
//!
//! ```text
//! x = −0.24 PD − 9.9      y = −0.30 PW − 10.9      z = ±(0.33 PW + 7.3)
//! ```
//!
//! (+ right hip, − left). Harrington report a mean error of 5 mm (adults,
//! against MRI) for this regression, the best of those compared; Davis et
//! al. (1991, Hum Mov Sci 10:575–587: x = −(0.1288 LL − 10.2),
//! θ = 28.4°, β = 18°, needing leg length LL) is not implemented here.
//! The CMU set's waist markers (LFWT/RFWT front, LBWT/RBWT back) are
//! accepted in place of ASIS/PSIS: they sit a few cm from the bony
//! landmarks, so the prior is only a prior.

use crate::kinematic::joint_width::marker_name;
use crate::markers::Positions;
use nalgebra::{Matrix3, Vector3};

/// Columns of the pelvis markers found by label.
#[derive(Clone, Debug, PartialEq)]
pub struct PelvisMarkers {
    pub lasi: usize,
    pub rasi: usize,
    /// PSIS markers (or one sacrum marker, twice).
    pub lpsi: usize,
    pub rpsi: usize,
}

/// Finds LASI/RASI/LPSI/RPSI (or SACR), or the CMU LFWT/RFWT/LBWT/RBWT,
/// among `labels` (case-insensitive, a subject prefix `name:` ignored).
pub fn find_pelvis_markers(labels: &[String]) -> Option<PelvisMarkers> {
    let find = |names: &[&str]| {
        labels.iter().position(|l| {
            let base = marker_name(l);
            names.iter().any(|n| base.eq_ignore_ascii_case(n))
        })
    };
    let lasi = find(&["LASI", "LFWT"])?;
    let rasi = find(&["RASI", "RFWT"])?;
    let (lpsi, rpsi) = match (find(&["LPSI", "LBWT"]), find(&["RPSI", "RBWT"])) {
        (Some(l), Some(r)) => (l, r),
        _ => {
            let s = find(&["SACR"])?;
            (s, s)
        }
    };
    Some(PelvisMarkers {
        lasi,
        rasi,
        lpsi,
        rpsi,
    })
}

/// Left and right hip centres (world) at frame f, None when a pelvis
/// marker is missing. `mm_per_unit` converts the capture's units.
pub fn harrington(
    p: &Positions,
    m: &PelvisMarkers,
    f: usize,
    mm_per_unit: f64,
) -> Option<[Vector3<f64>; 2]> {
    let (la, ra) = (p.get(f, m.lasi)?, p.get(f, m.rasi)?);
    let back = (p.get(f, m.lpsi)? + p.get(f, m.rpsi)?) * 0.5;
    let o = (la + ra) * 0.5;
    let z = (ra - la).try_normalize(1e-12)?;
    let fwd = o - back;
    let x = (fwd - z * z.dot(&fwd)).try_normalize(1e-12)?;
    let y = z.cross(&x);
    let frame = Matrix3::from_columns(&[x, y, z]);
    let (pw, pd) = ((ra - la).norm() * mm_per_unit, fwd.norm() * mm_per_unit);
    let hx = -0.24 * pd - 9.9;
    let hy = -0.30 * pw - 10.9;
    let hz = 0.33 * pw + 7.3;
    let at = |side: f64| o + frame * Vector3::new(hx, hy, side * hz) / mm_per_unit;
    Some([at(-1.0), at(1.0)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regression_in_a_known_pelvis() {
        // ASIS 240 mm apart on z, PSIS midpoint 160 mm behind on −x.
        let labels: Vec<String> = ["LASI", "RASI", "LPSI", "RPSI"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let m = find_pelvis_markers(&labels).unwrap();
        let mut p = Positions::missing(1, 4);
        p.set(0, 0, Some(Vector3::new(0.0, 0.0, -120.0)));
        p.set(0, 1, Some(Vector3::new(0.0, 0.0, 120.0)));
        p.set(0, 2, Some(Vector3::new(-160.0, 0.0, -40.0)));
        p.set(0, 3, Some(Vector3::new(-160.0, 0.0, 40.0)));
        let [l, r] = harrington(&p, &m, 0, 1.0).unwrap();
        let expect_r = Vector3::new(
            -0.24 * 160.0 - 9.9,
            -0.30 * 240.0 - 10.9,
            0.33 * 240.0 + 7.3,
        );
        assert!((r - expect_r).norm() < 1e-9, "{r}");
        assert!((l - Vector3::new(expect_r.x, expect_r.y, -expect_r.z)).norm() < 1e-9);
        // Metres give the same centre in metres.
        let mut pm = Positions::missing(1, 4);
        for j in 0..4 {
            pm.set(0, j, p.get(0, j).map(|v| v / 1000.0));
        }
        let [_, rm] = harrington(&pm, &m, 0, 1000.0).unwrap();
        assert!((rm * 1000.0 - r).norm() < 1e-9);
        let cmu: Vec<String> = ["s:LFWT", "s:RFWT", "s:LBWT", "s:RBWT"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        assert_eq!(find_pelvis_markers(&cmu), Some(m));
    }
}
