//! A motion capture take as read from a file (C3D or TRC): labels,
//! trajectories, rate, units. Format code lives in `crate::io`.

use crate::markers::Positions;
use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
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

/// What a point column of a capture holds. C3D files written by gait
/// software store model outputs as "points" beside the markers: angles,
/// forces, moments, powers and scalars (not positions) and modeled markers
/// (computed positions such as joint centres); they are listed by label in
/// the POINT group (`POINT:TYPE_GROUPS`, or the standard `POINT:ANGLES`,
/// `FORCES`, `MOMENTS`, `POWERS`, `SCALARS`, `REACTIONS`,
/// `MODELED_MARKERS`). Everything else is a `Marker`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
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
    pub fn parse(s: &str) -> Option<PointKind> {
        PointKind::ALL.into_iter().find(|k| k.as_str() == s)
    }
    /// Positions in the capture's length unit (markers and modeled markers).
    pub fn is_position(self) -> bool {
        matches!(self, PointKind::Marker | PointKind::Modeled)
    }
}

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
        (0..self.labels.len())
            .filter(|&c| {
                self.kinds.get(c).copied().unwrap_or(PointKind::Marker) == PointKind::Marker
            })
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
        }
    }

    /// Index of a marker by exact label.
    pub fn index_of(&self, label: &str) -> Option<usize> {
        self.labels.iter().position(|l| l == label)
    }
}
