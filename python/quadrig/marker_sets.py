"""Standard marker sets, so that a capture made with one of them fits
without a map file (``quadrig fit`` and the add-on's segment discovery try
them when the take has no map of its own).

The sets (CGM 2 lower limb with its tree; Plug-in Gait full body with the
CMU variant) and the rule live in the core (Rust ``segments::marker_sets``):
only segments with at least ``MIN_MARKERS`` of a set's markers count, and a
set is the take's when such segments hold at least half its markers. Labels
are matched as in ``quadrig.segment_map`` (exactly, or through a unique
``Subject:`` prefix).
"""

from . import _core
from .segment_map import SegmentMap

MIN_MARKERS = _core.MIN_MARKERS
NAMES = tuple(_core.MARKER_SET_NAMES)


def match(labels):
    """The standard marker set that best covers ``labels``: (name,
    SegmentMap restricted to the segments with at least 3 of its markers
    present, with the take's own labels), or None when no set gives 2 such
    segments holding half the labels. Ties go to the set listed first.
    The set's parents come along where both segments are present."""
    found = _core.match_marker_set(list(labels))
    if found is None:
        return None
    name, segments, parents = found
    return name, SegmentMap(dict(segments), {c: p for p, c in parents})
