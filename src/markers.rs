//! Marker trajectories: F frames × P markers × 3 coordinates, NaN where a
//! marker is missing. This is the one array layout the whole core shares
//! (row-major, the same as a C-contiguous numpy array of shape (F, P, 3)).

use crate::error::{Error, Result};
use nalgebra::Vector3;

#[derive(Clone, Debug, PartialEq)]
pub struct Positions {
    frames: usize,
    markers: usize,
    /// `data[(f * markers + p) * 3 + k]`, NaN for missing samples.
    data: Vec<f64>,
}

impl Positions {
    /// Wrap a flat (F, P, 3) buffer. Every sample must be either fully
    /// finite or fully NaN; infinities and half-missing samples are errors.
    pub fn new(frames: usize, markers: usize, data: Vec<f64>) -> Result<Self> {
        if data.len() != frames * markers * 3 {
            return Err(Error::invalid(format!(
                "positions buffer has {} values, expected frames*markers*3 = {}*{}*3 = {}",
                data.len(),
                frames,
                markers,
                frames * markers * 3
            )));
        }
        for f in 0..frames {
            for p in 0..markers {
                let s = &data[(f * markers + p) * 3..(f * markers + p) * 3 + 3];
                let nan = s.iter().filter(|v| v.is_nan()).count();
                if s.iter().any(|v| v.is_infinite()) || (nan != 0 && nan != 3) {
                    return Err(Error::invalid(format!(
                        "marker {p} at frame {f} has non-finite coordinates {s:?} \
                         (only all-NaN is allowed, meaning missing)"
                    )));
                }
            }
        }
        Ok(Positions {
            frames,
            markers,
            data,
        })
    }

    /// All-missing array.
    pub fn missing(frames: usize, markers: usize) -> Self {
        Positions {
            frames,
            markers,
            data: vec![f64::NAN; frames * markers * 3],
        }
    }

    pub fn frames(&self) -> usize {
        self.frames
    }
    pub fn markers(&self) -> usize {
        self.markers
    }
    pub fn as_slice(&self) -> &[f64] {
        &self.data
    }
    pub fn into_vec(self) -> Vec<f64> {
        self.data
    }

    /// The sample of marker `p` at frame `f`, `None` when missing.
    #[inline]
    pub fn get(&self, f: usize, p: usize) -> Option<Vector3<f64>> {
        let i = (f * self.markers + p) * 3;
        let x = self.data[i];
        if x.is_nan() {
            None
        } else {
            Some(Vector3::new(x, self.data[i + 1], self.data[i + 2]))
        }
    }

    #[inline]
    pub fn set(&mut self, f: usize, p: usize, v: Option<Vector3<f64>>) {
        let i = (f * self.markers + p) * 3;
        let v = v.unwrap_or(Vector3::repeat(f64::NAN));
        self.data[i..i + 3].copy_from_slice(v.as_slice());
    }

    #[inline]
    pub fn is_visible(&self, f: usize, p: usize) -> bool {
        !self.data[(f * self.markers + p) * 3].is_nan()
    }

    /// Per column, whether it is seen in some frame (the `present` mask
    /// of segmentation and marker-set detection).
    pub fn seen_columns(&self) -> Vec<bool> {
        (0..self.markers)
            .map(|p| (0..self.frames).any(|f| self.is_visible(f, p)))
            .collect()
    }

    /// A new array with only the given markers (columns), in that order.
    pub fn select(&self, markers: &[usize]) -> Positions {
        let mut out = Positions::missing(self.frames, markers.len());
        for f in 0..self.frames {
            for (q, &p) in markers.iter().enumerate() {
                out.set(f, q, self.get(f, p));
            }
        }
        out
    }

    /// Fraction of frames in which each marker is missing.
    pub fn missing_fraction(&self) -> Vec<f64> {
        (0..self.markers)
            .map(|p| {
                let miss = (0..self.frames).filter(|&f| !self.is_visible(f, p)).count();
                if self.frames == 0 {
                    1.0
                } else {
                    miss as f64 / self.frames as f64
                }
            })
            .collect()
    }

    /// Multiply every coordinate by `s` (unit conversion).
    pub fn scaled(&self, s: f64) -> Positions {
        Positions {
            frames: self.frames,
            markers: self.markers,
            data: self.data.iter().map(|v| v * s).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_half_missing_and_infinite() {
        assert!(Positions::new(1, 1, vec![0.0, f64::NAN, 0.0]).is_err());
        assert!(Positions::new(1, 1, vec![0.0, f64::INFINITY, 0.0]).is_err());
        assert!(Positions::new(1, 1, vec![0.0, 0.0]).is_err());
        let p = Positions::new(2, 1, vec![1.0, 2.0, 3.0, f64::NAN, f64::NAN, f64::NAN]).unwrap();
        assert_eq!(p.get(0, 0), Some(Vector3::new(1.0, 2.0, 3.0)));
        assert_eq!(p.get(1, 0), None);
        assert_eq!(p.missing_fraction(), vec![0.5]);
    }
}
