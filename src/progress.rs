//! Progress and cancellation of a body fit, shared between the fitting
//! threads and an observer (the Python layer, a UI timer).
//!
//! The fit only writes atomics (and, once per segment, a short-lived lock
//! for the name of the segment last started); the observer only reads them
//! or sets the cancel flag. Nothing here calls back into the observer, so
//! rayon threads never touch Python.

use std::sync::atomic::{AtomicBool, AtomicU8, AtomicUsize, Ordering};
use std::sync::Mutex;

/// Where a body fit is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Not started yet.
    Idle,
    /// Fitting segments (in parallel).
    Segments,
    /// Building the skeleton tree.
    Tree,
    /// Estimating the joints.
    Joints,
    /// Finished with a body.
    Done,
    /// Stopped by `cancel`.
    Cancelled,
    /// Stopped by an error.
    Failed,
}

impl Stage {
    const ALL: [Stage; 7] = [
        Stage::Idle,
        Stage::Segments,
        Stage::Tree,
        Stage::Joints,
        Stage::Done,
        Stage::Cancelled,
        Stage::Failed,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Stage::Idle => "idle",
            Stage::Segments => "segments",
            Stage::Tree => "tree",
            Stage::Joints => "joints",
            Stage::Done => "done",
            Stage::Cancelled => "cancelled",
            Stage::Failed => "failed",
        }
    }

    fn code(self) -> u8 {
        Stage::ALL.iter().position(|s| *s == self).unwrap_or(0) as u8
    }

    fn from_code(c: u8) -> Stage {
        Stage::ALL.get(c as usize).copied().unwrap_or(Stage::Idle)
    }
}

/// Thread-safe progress of one body fit and its cancel flag.
///
/// `crate::body::fit_body_observed` resets the counters when it starts (the
/// cancel flag is kept: a fit cancelled before it started stops at once),
/// counts segments and Levenberg–Marquardt iterations as they finish, and
/// checks the flag before each segment, after every LM iteration (through
/// `fit_segment_with`'s progress callback), before the tree and before each
/// joint. Counters only grow during a fit, so `fraction` is monotone.
#[derive(Debug)]
pub struct FitProgress {
    segments_total: AtomicUsize,
    segments_started: AtomicUsize,
    segments_done: AtomicUsize,
    joints_total: AtomicUsize,
    joints_done: AtomicUsize,
    iterations: AtomicUsize,
    stage: AtomicU8,
    cancelled: AtomicBool,
    segment: Mutex<Option<String>>,
}

impl Default for FitProgress {
    fn default() -> Self {
        FitProgress {
            segments_total: AtomicUsize::new(0),
            segments_started: AtomicUsize::new(0),
            segments_done: AtomicUsize::new(0),
            joints_total: AtomicUsize::new(0),
            joints_done: AtomicUsize::new(0),
            iterations: AtomicUsize::new(0),
            stage: AtomicU8::new(Stage::Idle.code()),
            cancelled: AtomicBool::new(false),
            segment: Mutex::new(None),
        }
    }
}

const ORD: Ordering = Ordering::SeqCst;

impl FitProgress {
    pub fn new() -> Self {
        Self::default()
    }

    /// Ask the fit to stop; it returns `Error::Cancelled` soon after.
    pub fn cancel(&self) {
        self.cancelled.store(true, ORD);
    }
    pub fn is_cancelled(&self) -> bool {
        self.cancelled.load(ORD)
    }
    pub fn segments_total(&self) -> usize {
        self.segments_total.load(ORD)
    }
    /// Segments whose fit began (a segment not begun when the fit was
    /// cancelled is never begun).
    pub fn segments_started(&self) -> usize {
        self.segments_started.load(ORD)
    }
    pub fn segments_done(&self) -> usize {
        self.segments_done.load(ORD)
    }
    pub fn joints_total(&self) -> usize {
        self.joints_total.load(ORD)
    }
    pub fn joints_done(&self) -> usize {
        self.joints_done.load(ORD)
    }
    /// LM iterations so far, summed over segments.
    pub fn iterations(&self) -> usize {
        self.iterations.load(ORD)
    }
    pub fn stage(&self) -> Stage {
        Stage::from_code(self.stage.load(ORD))
    }
    /// The segment most recently begun (segments run in parallel).
    pub fn segment(&self) -> Option<String> {
        self.segment.lock().map(|s| s.clone()).unwrap_or(None)
    }

    /// Share of the work done, in [0, 1]: each segment counts one unit and
    /// the tree with its joints one more; 1 once the fit is done.
    pub fn fraction(&self) -> f64 {
        if self.stage() == Stage::Done {
            return 1.0;
        }
        let total = self.segments_total();
        if total == 0 {
            return 0.0;
        }
        let joints = match self.joints_total() {
            0 => 0.0,
            n => self.joints_done() as f64 / n as f64,
        };
        let done = self.segments_done() as f64 + joints;
        (done / (total + 1) as f64).clamp(0.0, 1.0)
    }

    // -- updates, from the fit ------------------------------------------------

    pub(crate) fn begin(&self, segments: usize) {
        self.segments_total.store(segments, ORD);
        self.segments_started.store(0, ORD);
        self.segments_done.store(0, ORD);
        self.joints_total.store(0, ORD);
        self.joints_done.store(0, ORD);
        self.iterations.store(0, ORD);
        if let Ok(mut s) = self.segment.lock() {
            *s = None;
        }
        self.set_stage(Stage::Segments);
    }
    pub(crate) fn set_stage(&self, stage: Stage) {
        self.stage.store(stage.code(), ORD);
    }
    /// The last stage of a whole fit from its outcome: done, cancelled or
    /// failed.
    pub(crate) fn finish<T>(&self, out: &crate::error::Result<T>) {
        self.set_stage(match out {
            Ok(_) => Stage::Done,
            Err(crate::error::Error::Cancelled) => Stage::Cancelled,
            Err(_) => Stage::Failed,
        });
    }
    pub(crate) fn segment_started(&self, name: &str) {
        self.segments_started.fetch_add(1, ORD);
        if let Ok(mut s) = self.segment.lock() {
            *s = Some(name.to_string());
        }
    }
    pub(crate) fn segment_done(&self) {
        self.segments_done.fetch_add(1, ORD);
    }
    /// One LM iteration finished; false once cancelled (the LM callback).
    pub(crate) fn iteration(&self) -> bool {
        self.iterations.fetch_add(1, ORD);
        !self.is_cancelled()
    }
    pub(crate) fn set_joints_total(&self, n: usize) {
        self.joints_total.store(n, ORD);
    }
    pub(crate) fn joint_done(&self) {
        self.joints_done.fetch_add(1, ORD);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stage_codes_round_trip() {
        for s in Stage::ALL {
            assert_eq!(Stage::from_code(s.code()), s);
        }
        assert_eq!(Stage::from_code(200), Stage::Idle);
    }

    #[test]
    fn fraction_counts_segments_then_joints() {
        let p = FitProgress::new();
        assert_eq!(p.fraction(), 0.0);
        p.begin(3);
        p.segment_started("a");
        assert_eq!(p.segment().as_deref(), Some("a"));
        p.segment_done();
        assert!((p.fraction() - 0.25).abs() < 1e-12);
        p.segment_done();
        p.segment_done();
        p.set_joints_total(2);
        p.joint_done();
        assert!((p.fraction() - 3.5 / 4.0).abs() < 1e-12);
        p.set_stage(Stage::Done);
        assert_eq!(p.fraction(), 1.0);
        assert!(p.iteration());
        p.cancel();
        assert!(!p.iteration());
        assert_eq!(p.iterations(), 2);
        // A new fit resets the counters but keeps the cancel flag.
        p.begin(2);
        assert_eq!((p.segments_done(), p.iterations()), (0, 0));
        assert!(p.is_cancelled());
    }
}
