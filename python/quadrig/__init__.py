"""quadrig: soft-tissue-aware rigs from optical motion capture.

A thin Python face over the Rust core (``quadrig._core``, typed in
``_core.pyi``); every public function and class of the core is re-exported
here by name.

Long fits release the GIL. ``fit_body(..., progress=FitProgress())`` can be
polled from another thread (``segments_done``, ``segments_total``,
``fraction``, ``iterations``, ``stage``, ``segment``) and stopped with
``progress.cancel()``, after which ``fit_body`` raises ``quadrig.Cancelled``
(an ``Exception``, not a ``ValueError``).

Bad arguments raise TypeError (wrong type) or ValueError (wrong value) whose
message starts with the argument's name, e.g. ``model: expected one of
'rigid', 'weighted', 'quadratic', got None``.
"""

from . import _core
from ._core import (
    BODY_MARKER_SET_NAMES,
    COEFFICIENT_NAMES,
    MARKER_SET_NAMES,
    MIN_MARKERS,
    SEGMENT_FOLDER_MAP,
    SEGMENT_MAP_SUFFIX,
    Animation,
    Body,
    Bound,
    Cancelled,
    Capture,
    FitProgress,
    Joint,
    SegmentFit,
    body_method,
    body_spec,
    check_fit_options,
    check_positions,
    check_segment_map,
    default_up_axis,
    find_segment_map,
    fit_body,
    fit_defaults,
    fit_segment,
    load_segment_map,
    match_labels,
    match_marker_set,
    parent_order,
    parse_segment_map,
    read,
    read_c3d,
    read_trc,
    seen_markers,
    segment_labels,
    segment_take,
    segments_from_groups,
    synthetic_chain,
    synthetic_cube,
    synthetic_humanoid,
    write_atomic,
)

__version__ = _core.__version__

__all__ = [
    "BODY_MARKER_SET_NAMES",
    "COEFFICIENT_NAMES",
    "MARKER_SET_NAMES",
    "MIN_MARKERS",
    "SEGMENT_FOLDER_MAP",
    "SEGMENT_MAP_SUFFIX",
    "Animation",
    "Body",
    "Bound",
    "Cancelled",
    "Capture",
    "FitProgress",
    "Joint",
    "SegmentFit",
    "body_method",
    "body_spec",
    "check_fit_options",
    "check_positions",
    "check_segment_map",
    "default_up_axis",
    "find_segment_map",
    "fit_body",
    "fit_defaults",
    "fit_segment",
    "load_segment_map",
    "match_labels",
    "match_marker_set",
    "parent_order",
    "parse_segment_map",
    "read",
    "read_c3d",
    "read_trc",
    "seen_markers",
    "segment_labels",
    "segment_take",
    "segments_from_groups",
    "synthetic_chain",
    "synthetic_cube",
    "synthetic_humanoid",
    "write_atomic",
]
