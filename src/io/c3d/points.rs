//! Decoding of the 3D point section: per frame, `points` × (x, y, z,
//! residual word) followed by analog samples that are skipped.

use super::processor::Processor;
use rayon::prelude::*;

pub struct Layout {
    pub proc: Processor,
    pub float_storage: bool,
    /// POINT:SCALE; |scale| scales int16 coordinates and the residual byte.
    pub scale: f64,
    pub frames: usize,
    pub points: usize,
    /// Bytes per frame, analog included.
    pub stride: usize,
}

pub struct Decoded {
    pub positions: Vec<f64>,
    pub residuals: Vec<f32>,
    pub camera_masks: Vec<u8>,
    pub non_finite: usize,
}

/// One sample: coordinates (None = missing), residual, camera mask.
/// The residual word is a signed 16-bit value (for float storage the 4th
/// float holds it as a number): negative means invalid, otherwise the high
/// byte is the camera mask and the low byte the residual in |scale| units.
/// Exactly (0, 0, 0) is also missing (some writers mark gaps that way).
#[inline]
fn sample(l: &Layout, b: &[u8]) -> (Option<[f64; 3]>, f32, u8, bool) {
    let (xyz, word) = if l.float_storage {
        let f = |i: usize| {
            l.proc
                .f32([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]])
        };
        let r = f(3);
        let word = if r.is_finite() { r as i32 } else { -1 };
        ([f(0) as f64, f(1) as f64, f(2) as f64], word)
    } else {
        let s = l.scale.abs();
        let i = |k: usize| l.proc.i16([b[2 * k], b[2 * k + 1]]);
        (
            [i(0) as f64 * s, i(1) as f64 * s, i(2) as f64 * s],
            i(3) as i32,
        )
    };
    if word < 0 {
        return (None, f32::NAN, 0, false);
    }
    if !xyz.iter().all(|v| v.is_finite()) {
        return (None, f32::NAN, 0, true);
    }
    if xyz == [0.0; 3] {
        return (None, f32::NAN, 0, false);
    }
    let residual = ((word & 0xff) as f64 * l.scale.abs()) as f32;
    let camera = ((word >> 8) & 0xff) as u8;
    (Some(xyz), residual, camera, false)
}

/// Decode all frames. `data` starts at the first frame and holds at least
/// `frames * stride` bytes (checked by the caller).
pub fn decode(data: &[u8], l: Layout) -> Decoded {
    let p = l.points;
    let mut positions = vec![f64::NAN; l.frames * p * 3];
    let mut residuals = vec![f32::NAN; l.frames * p];
    let mut camera_masks = vec![0u8; l.frames * p];
    if p == 0 || l.frames == 0 {
        return Decoded {
            positions,
            residuals,
            camera_masks,
            non_finite: 0,
        };
    }
    let word = if l.float_storage { 4 } else { 2 };
    let non_finite: usize = positions
        .par_chunks_mut(p * 3)
        .zip(residuals.par_chunks_mut(p))
        .zip(camera_masks.par_chunks_mut(p))
        .enumerate()
        .map(|(f, ((pos, res), cam))| {
            let frame = &data[f * l.stride..f * l.stride + p * 4 * word];
            let mut bad = 0;
            for (j, b) in frame.chunks_exact(4 * word).enumerate() {
                let (xyz, r, c, nf) = sample(&l, b);
                if let Some(xyz) = xyz {
                    pos[3 * j..3 * j + 3].copy_from_slice(&xyz);
                    res[j] = r;
                    cam[j] = c;
                }
                bad += nf as usize;
            }
            bad
        })
        .sum();
    Decoded {
        positions,
        residuals,
        camera_masks,
        non_finite,
    }
}
