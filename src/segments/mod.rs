//! Segmentation, one implementation for the core, the CLI and the add-on:
//! segment map files (`map`), standard marker sets (`marker_sets`), the
//! label-prefix rule (`prefix`) and the policy choosing between them, with
//! the minimum of markers per segment (`policy`).

mod json;
pub mod map;
pub mod marker_sets;
pub mod policy;
pub mod prefix;
pub mod skeletons;

pub use map::{find_beside, match_labels, SegmentMap};
pub use policy::{default_up_axis, for_take, segment, Method, Segmentation, MIN_MARKERS};
