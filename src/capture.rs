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

    /// Index of a marker by exact label.
    pub fn index_of(&self, label: &str) -> Option<usize> {
        self.labels.iter().position(|l| l == label)
    }
}
