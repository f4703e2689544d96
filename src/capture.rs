//! A motion capture take as read from a file (C3D or TRC): labels,
//! trajectories, rate, units. Format code lives in `crate::io`.

use crate::markers::Positions;
use serde::Serialize;
use std::collections::HashMap;

/// Relative tolerance of `Capture::flag_segment_axes`: axis lengths equal,
/// and their cosines zero, to 0.5 % (int16 storage quantises a 100 mm axis
/// to ~0.1 %).
pub const AXIS_TOLERANCE: f64 = 5e-3;

/// Plausible frame rates of a capture, Hz. Optical systems run from a few
/// Hz to a few kHz (10 kHz windowed); the upper bound stays below Blender's
/// largest `fps` (32767, the add-on sets `fps` to the rounded rate), the
/// lower one keeps `fps_base` (= fps / rate) at most 10. A rate outside
/// (0, 1e-30, 1e9, NaN) is a corrupt header, not a take.
pub const MIN_RATE_HZ: f64 = 0.1;
pub const MAX_RATE_HZ: f64 = 30_000.0;

/// Check a frame rate read from a file or given by a caller against
/// [`MIN_RATE_HZ`]..=[`MAX_RATE_HZ`]; the message names the value.
pub fn check_rate(rate: f64) -> Result<f64, String> {
    if (MIN_RATE_HZ..=MAX_RATE_HZ).contains(&rate) {
        Ok(rate)
    } else {
        // 1e-30 and 1e9 as such, not as 32 digits.
        let shown = if rate == 0.0 || (1e-3..1e7).contains(&rate.abs()) {
            format!("{rate}")
        } else {
            format!("{rate:e}")
        };
        Err(format!(
            "frame rate {shown} Hz is not plausible (expected {MIN_RATE_HZ} to {MAX_RATE_HZ} Hz)"
        ))
    }
}

/// Largest plausible |coordinate| of a position, in mm (10 km). Larger
/// values (±1e308 in a text file, int16 data with an absurd scale) are not
/// measurements; the readers mark them missing with a warning
/// ([`Capture::drop_implausible`]) instead of letting them overflow later
/// sums.
pub const MAX_COORDINATE_MM: f64 = 1e7;

/// Serialized as its spelling, "mm", "cm" or "m" (`crate::names`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Units {
    Millimetres,
    Centimetres,
    Metres,
}

impl Units {
    pub fn as_str(self) -> &'static str {
        match self {
            Units::Millimetres => "mm",
            Units::Centimetres => "cm",
            Units::Metres => "m",
        }
    }
    /// Metres per unit.
    pub fn to_metres(self) -> f64 {
        match self {
            Units::Millimetres => 1e-3,
            Units::Centimetres => 1e-2,
            Units::Metres => 1.0,
        }
    }
    /// Parse a units string as found in files ("mm", "m", "cm", case and
    /// surrounding blanks ignored).
    pub fn parse(s: &str) -> Option<Units> {
        match s.trim().to_ascii_lowercase().as_str() {
            "mm" | "millimeters" | "millimetres" => Some(Units::Millimetres),
            "cm" | "centimeters" | "centimetres" => Some(Units::Centimetres),
            "m" | "meters" | "metres" => Some(Units::Metres),
            _ => None,
        }
    }
}

// `FromStr` takes the one spelling ("mm", "cm", "m"); `parse` reads files.
crate::names::named!(
    Units,
    "units",
    [Units::Millimetres, Units::Centimetres, Units::Metres]
);

/// What a point column of a capture holds. C3D files written by gait
/// software store model outputs as "points" beside the markers: angles,
/// forces, moments, powers and scalars (not positions) and modeled markers
/// (computed positions such as joint centres); they are listed by label in
/// the POINT group (`POINT:TYPE_GROUPS`, or the standard `POINT:ANGLES`,
/// `FORCES`, `MOMENTS`, `POWERS`, `SCALARS`, `REACTIONS`,
/// `MODELED_MARKERS`). Everything else is a `Marker`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PointKind {
    /// A measured marker trajectory (and any point the file does not
    /// classify).
    Marker,
    /// A computed position (joint centre, virtual marker).
    Modeled,
    Angle,
    Force,
    Moment,
    Power,
    Scalar,
    Reaction,
}

impl PointKind {
    pub const ALL: [PointKind; 8] = [
        PointKind::Marker,
        PointKind::Modeled,
        PointKind::Angle,
        PointKind::Force,
        PointKind::Moment,
        PointKind::Power,
        PointKind::Scalar,
        PointKind::Reaction,
    ];
    pub fn as_str(self) -> &'static str {
        match self {
            PointKind::Marker => "marker",
            PointKind::Modeled => "modeled",
            PointKind::Angle => "angle",
            PointKind::Force => "force",
            PointKind::Moment => "moment",
            PointKind::Power => "power",
            PointKind::Scalar => "scalar",
            PointKind::Reaction => "reaction",
        }
    }
    /// Positions in the capture's length unit (markers and modeled markers).
    pub fn is_position(self) -> bool {
        matches!(self, PointKind::Marker | PointKind::Modeled)
    }
}

crate::names::named!(
    PointKind,
    "point kind",
    [
        PointKind::Marker,
        PointKind::Modeled,
        PointKind::Angle,
        PointKind::Force,
        PointKind::Moment,
        PointKind::Power,
        PointKind::Scalar,
        PointKind::Reaction,
    ]
);

/// An event stored in the file (C3D EVENT group).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Event {
    pub label: String,
    pub context: String,
    /// Seconds from the start of the take.
    pub time: f64,
}

#[derive(Clone, Debug)]
pub struct Capture {
    /// Unique, trimmed marker labels, one per marker column.
    pub labels: Vec<String>,
    /// (F, P, 3) in `units`, NaN where missing.
    pub positions: Positions,
    /// What each column holds (one per label); all `Marker` for TRC.
    pub kinds: Vec<PointKind>,
    /// Frames per second.
    pub rate: f64,
    pub units: Units,
    /// Number of the first frame as stored in the file.
    pub first_frame: i64,
    /// Per sample residual as stored (C3D), F×P, NaN where missing or
    /// unavailable.
    pub residuals: Option<Vec<f32>>,
    /// Per sample camera mask (C3D high byte of the residual word), F×P.
    pub camera_masks: Option<Vec<u8>>,
    pub events: Vec<Event>,
    /// Things the reader fixed or noticed (renamed duplicate labels,
    /// frame-count mismatches, ...), for the caller to show.
    pub warnings: Vec<String>,
    /// Source file name, for messages.
    pub source: String,
    /// The subject's measurements as the capture software stored them,
    /// name and value in file order: C3D's PROCESSING group (Vicon
    /// Nexus' Plug-in Gait / CGM subject parameters, e.g. `LKneeWidth`,
    /// `InterAsisDistance`, lengths in millimetres), its single finite
    /// numbers only; empty for TRC and files without the group. The body
    /// fit takes the joint widths from it (`kinematic::JointWidths`).
    pub subject: Vec<(String, f64)>,
}

impl Capture {
    pub fn frames(&self) -> usize {
        self.positions.frames()
    }
    pub fn markers(&self) -> usize {
        self.positions.markers()
    }
    /// The same capture with coordinates (and residuals) in metres.
    pub fn to_metres(&self) -> Capture {
        let s = self.units.to_metres();
        let mut out = self.clone();
        out.positions = self.positions.scaled(s);
        if let Some(r) = &mut out.residuals {
            r.iter_mut().for_each(|v| *v = (*v as f64 * s) as f32);
        }
        out.units = Units::Metres;
        out
    }

    /// Columns holding measured markers (`PointKind::Marker`).
    pub fn marker_columns(&self) -> Vec<usize> {
        self.columns_of(&[PointKind::Marker])
    }

    /// Columns whose kind is one of `kinds`, in file order.
    pub fn columns_of(&self, kinds: &[PointKind]) -> Vec<usize> {
        (0..self.labels.len())
            .filter(|&c| kinds.contains(&self.kinds[c]))
            .collect()
    }

    /// Number of columns of each kind present, in `PointKind::ALL` order.
    pub fn kind_counts(&self) -> Vec<(PointKind, usize)> {
        PointKind::ALL
            .into_iter()
            .map(|k| (k, self.kinds.iter().filter(|&&x| x == k).count()))
            .filter(|&(_, n)| n > 0)
            .collect()
    }

    /// The same take restricted to `columns` (in that order): labels,
    /// kinds, positions, residuals and camera masks.
    pub fn select(&self, columns: &[usize]) -> Capture {
        let (frames, markers) = (self.frames(), self.markers());
        fn pick<T: Copy>(v: &[T], frames: usize, markers: usize, columns: &[usize]) -> Vec<T> {
            (0..frames)
                .flat_map(|f| columns.iter().map(move |&c| v[f * markers + c]))
                .collect()
        }
        Capture {
            labels: columns.iter().map(|&c| self.labels[c].clone()).collect(),
            positions: self.positions.select(columns),
            kinds: columns.iter().map(|&c| self.kinds[c]).collect(),
            residuals: self
                .residuals
                .as_deref()
                .map(|v| pick(v, frames, markers, columns)),
            camera_masks: self
                .camera_masks
                .as_deref()
                .map(|v| pick(v, frames, markers, columns)),
            ..self.clone_header()
        }
    }

    /// Only the measured markers (see `PointKind`): what segment discovery
    /// and fitting should see by default.
    pub fn markers_only(&self) -> Capture {
        self.select(&self.marker_columns())
    }

    fn clone_header(&self) -> Capture {
        Capture {
            labels: Vec::new(),
            positions: Positions::missing(self.frames(), 0),
            kinds: Vec::new(),
            rate: self.rate,
            units: self.units,
            first_frame: self.first_frame,
            residuals: None,
            camera_masks: None,
            events: self.events.clone(),
            warnings: self.warnings.clone(),
            source: self.source.clone(),
            subject: self.subject.clone(),
        }
    }

    /// Mark missing every sample of a position column (see
    /// [`PointKind::is_position`]) with a coordinate beyond
    /// [`MAX_COORDINATE_MM`] from the origin, with its residual and camera
    /// mask; one warning gives the count and the first markers and frames
    /// (as numbered in the file). Columns of other kinds (angles, forces)
    /// are not lengths and are left alone.
    pub fn drop_implausible(&mut self) {
        let limit = MAX_COORDINATE_MM * 1e-3 / self.units.to_metres();
        let (frames, markers) = (self.frames(), self.markers());
        let columns: Vec<usize> = (0..markers)
            .filter(|&m| self.kinds[m].is_position())
            .collect();
        let mut first: Vec<Option<usize>> = vec![None; markers];
        let mut dropped = 0usize;
        for f in 0..frames {
            for &m in &columns {
                let Some(p) = self.positions.get(f, m) else {
                    continue;
                };
                if p.iter().all(|v| v.abs() <= limit) {
                    continue;
                }
                self.positions.set(f, m, None);
                if let Some(r) = &mut self.residuals {
                    r[f * markers + m] = f32::NAN;
                }
                if let Some(c) = &mut self.camera_masks {
                    c[f * markers + m] = 0;
                }
                dropped += 1;
                first[m].get_or_insert(f);
            }
        }
        let named: Vec<String> = (0..markers)
            .filter_map(|m| {
                first[m].map(|f| {
                    format!(
                        "{} from frame {}",
                        self.labels[m],
                        self.first_frame + f as i64
                    )
                })
            })
            .take(5)
            .collect();
        if dropped > 0 {
            self.warnings.push(format!(
                "{dropped} samples lie more than {MAX_COORDINATE_MM:e} mm from the origin \
                 (not a measurement); treated as missing: {}",
                named.join(", ")
            ));
        }
    }

    /// Flag the segment axes that gait models write as points (Vicon
    /// Plug-in Gait / CGM: `PELO`, `PELA`, `PELL`, `PELP`, ...; origin plus
    /// anterior, lateral and proximal axis ends) as `PointKind::Modeled`:
    /// four `Marker` columns named stem + O/A/L/P whose three axes from O are
    /// orthogonal and of equal length (within `AXIS_TOLERANCE`, relative) in
    /// every frame where all four are present, with at least one such frame.
    /// Measured markers never keep that shape. Nexus does not list them in
    /// POINT:TYPE_GROUPS. Adds one warning naming the stems found.
    pub fn flag_segment_axes(&mut self) {
        let mut stems: HashMap<&str, [Option<usize>; 4]> = HashMap::new();
        for (c, l) in self.labels.iter().enumerate() {
            let Some((k, _)) = l.char_indices().last() else {
                continue;
            };
            if self.kinds[c] != PointKind::Marker || k == 0 {
                continue;
            }
            let (stem, last) = l.split_at(k);
            if let Some(k) = "OALP".find(last) {
                stems.entry(stem).or_default()[k] = Some(c);
            }
        }
        let mut found: Vec<(&str, [usize; 4])> = stems
            .into_iter()
            .filter_map(|(stem, q)| {
                let q = [q[0]?, q[1]?, q[2]?, q[3]?];
                self.is_axis_quartet(&q).then_some((stem, q))
            })
            .collect();
        if found.is_empty() {
            return;
        }
        found.sort_by_key(|(_, q)| q[0]);
        for (_, q) in &found {
            for &c in q {
                self.kinds[c] = PointKind::Modeled;
            }
        }
        self.warnings.push(format!(
            "{} points are segment axes computed by a gait model (origin and three orthogonal, \
             equal-length axes in every frame: {}); read as modeled markers, not markers",
            4 * found.len(),
            found.iter().map(|(s, _)| *s).collect::<Vec<_>>().join(", ")
        ));
    }

    fn is_axis_quartet(&self, q: &[usize; 4]) -> bool {
        let mut frames = 0;
        for f in 0..self.frames() {
            let g = |c: usize| self.positions.get(f, c);
            let (Some(o), Some(a), Some(l), Some(p)) = (g(q[0]), g(q[1]), g(q[2]), g(q[3])) else {
                continue;
            };
            let axes = [a - o, l - o, p - o];
            let len = axes.map(|v| v.norm());
            if len[0] <= 0.0 {
                return false;
            }
            let tol = AXIS_TOLERANCE * len[0];
            let square = (0..3).all(|i| (len[i] - len[0]).abs() <= tol)
                && (0..3).all(|i| axes[i].dot(&axes[(i + 1) % 3]).abs() <= tol * len[0]);
            if !square {
                return false;
            }
            frames += 1;
        }
        frames > 0
    }

    /// Index of a marker by exact label.
    pub fn index_of(&self, label: &str) -> Option<usize> {
        self.labels.iter().position(|l| l == label)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    /// Three axis vectors from the origin at a frame.
    type Axes<'a> = &'a dyn Fn(usize) -> [Vector3<f64>; 3];

    /// A take with quartets `stem` + O/A/L/P built by `axes(frame)` plus one
    /// ordinary marker.
    fn take(quartets: &[(&str, Axes)]) -> Capture {
        let frames = 20;
        let mut labels = vec!["LASI".to_string()];
        for (stem, _) in quartets {
            labels.extend("OALP".chars().map(|c| format!("{stem}{c}")));
        }
        let mut pos = Positions::missing(frames, labels.len());
        for f in 0..frames {
            pos.set(f, 0, Some(Vector3::new(f as f64, 1.0, 2.0)));
            for (q, (_, axes)) in quartets.iter().enumerate() {
                let o = Vector3::new(100.0 + f as f64, 50.0 * q as f64, 900.0);
                let a = axes(f);
                pos.set(f, 1 + 4 * q, Some(o));
                for (k, v) in a.iter().enumerate() {
                    pos.set(f, 2 + 4 * q + k, Some(o + v));
                }
            }
        }
        Capture {
            kinds: vec![PointKind::Marker; labels.len()],
            labels,
            positions: pos,
            rate: 100.0,
            units: Units::Millimetres,
            first_frame: 1,
            residuals: None,
            camera_masks: None,
            events: Vec::new(),
            warnings: Vec::new(),
            source: "synthetic".into(),
            subject: Vec::new(),
        }
    }

    fn frame_axes(f: usize, len: f64, stretch: f64) -> [Vector3<f64>; 3] {
        let r = Rotation3::from_euler_angles(0.05 * f as f64, 0.3, -0.02 * f as f64);
        let e = |v: Vector3<f64>| r * v * len;
        [e(Vector3::x()) * stretch, e(Vector3::y()), e(Vector3::z())]
    }

    #[test]
    fn segment_axes_are_recognised_by_their_shape() {
        // PEL: rigid axes; LFE: length varying per frame (Plug-in Gait
        // scales thigh axes by the segment length); BAD: one axis 2 % long;
        // SKEW: equal lengths, 5° off orthogonal.
        let pel = |f| frame_axes(f, 160.0, 1.0);
        let lfe = |f| frame_axes(f, 410.0 + f as f64, 1.0);
        let bad = |f| frame_axes(f, 100.0, 1.02);
        let skew = |f| {
            let [a, b, c] = frame_axes(f, 100.0, 1.0);
            let t = 5f64.to_radians();
            [a, b * t.cos() + a * t.sin(), c]
        };
        let mut c = take(&[("PEL", &pel), ("LFE", &lfe), ("BAD", &bad), ("SKEW", &skew)]);
        c.flag_segment_axes();
        let kinds: Vec<&str> = c.kinds.iter().map(|k| k.as_str()).collect();
        let m = "marker";
        let d = "modeled";
        assert_eq!(
            kinds,
            [m, d, d, d, d, d, d, d, d, m, m, m, m, m, m, m, m],
            "{:?}",
            c.labels
        );
        assert_eq!(c.warnings.len(), 1);
        assert!(c.warnings[0].starts_with("8 points") && c.warnings[0].contains("PEL, LFE"));
        // Three of the four names, or no frame with all four: left alone.
        let mut c = take(&[("PEL", &pel)]);
        c.labels[4] = "PELX".into();
        c.flag_segment_axes();
        assert!(c.kinds.iter().all(|&k| k == PointKind::Marker) && c.warnings.is_empty());
        let mut c = take(&[("PEL", &pel)]);
        for f in 0..c.frames() {
            c.positions.set(f, 3, None);
        }
        c.flag_segment_axes();
        assert!(c.kinds.iter().all(|&k| k == PointKind::Marker));
    }
}
