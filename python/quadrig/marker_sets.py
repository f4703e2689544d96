"""Segment maps of standard marker sets, so that a capture made with one of
them fits without a map file (``quadrig fit`` and the add-on's segment
discovery try them when the take has no map of its own).

Only segments that a set covers with at least 3 markers on one body segment
are listed (a rigid fit needs 3): Plug-in Gait's thigh and shank carry two
markers each plus a wand, so for plain Plug-in Gait only the pelvis, head,
thorax, feet and hands are fitted; the CGM 2.x sets add thigh and tibia
clusters. Labels are matched as in ``quadrig.segment_map`` (exactly, or
through a unique ``Subject:`` prefix); a segment lists every label that
different variants of the set use for its markers, and a take uses those it
has.
"""

from .segment_map import SegmentMap

MIN_MARKERS = 3
# A set is used only when its fitted segments hold at least this fraction of
# the take's markers: a take that merely shares a few labels (OpenSim's
# walking2 has Plug-in Gait's head, thorax and pelvis, 12 of its 44 markers)
# is not one.
MIN_COVERAGE = 0.5


def _sides(segments):
    """Expand ``{"{s}_thigh": ["{x}THI", ...]}`` into L and R segments."""
    out = {}
    for name, labels in segments.items():
        if "{s}" in name:
            for s in ("L", "R"):
                out[name.format(s=s)] = [lab.format(x=s) for lab in labels]
        else:
            out[name] = list(labels)
    return out


# CGM 2.x (pyCGM2's lower limb with thigh and tibia clusters; the Vicon
# walking01 capture in ../shared/data).
CGM2 = SegmentMap(
    _sides(
        {
            "pelvis": ["LASI", "RASI", "LPSI", "RPSI", "SACR"],
            "{s}_thigh": ["{x}THI", "{x}THAP", "{x}THAD", "{x}KNE", "{x}KNM"],
            "{s}_shank": ["{x}TIB", "{x}TIAP", "{x}TIAD", "{x}ANK", "{x}MED"],
            "{s}_foot": ["{x}HEE", "{x}TOE", "{x}FMH", "{x}VMH", "{x}SMH"],
        }
    ),
    {
        "L_thigh": "pelvis",
        "R_thigh": "pelvis",
        "L_shank": "L_thigh",
        "R_shank": "R_thigh",
        "L_foot": "L_shank",
        "R_foot": "R_shank",
    },
)

# Plug-in Gait full body, with the CMU database's variant of it (waist
# markers LFWT/RFWT/LBWT/RBWT for the pelvis, RBAC for RBAK, MT5 on the foot).
# The limbs between pelvis and feet, thorax and hands carry fewer than 3
# markers per segment: feet and hands are roots of their own.
PLUG_IN_GAIT = SegmentMap(
    _sides(
        {
            "head": ["LFHD", "RFHD", "LBHD", "RBHD"],
            "thorax": ["C7", "T10", "CLAV", "STRN", "RBAK", "RBAC"],
            "pelvis": ["LASI", "RASI", "LPSI", "RPSI", "SACR", "LFWT", "RFWT", "LBWT", "RBWT"],
            "{s}_foot": ["{x}HEE", "{x}TOE", "{x}MT5"],
            "{s}_hand": ["{x}WRA", "{x}WRB", "{x}FIN"],
        }
    ),
    {"thorax": "pelvis", "head": "thorax"},
)

MARKER_SETS = {"CGM 2": CGM2, "Plug-in Gait": PLUG_IN_GAIT}


def match(labels):
    """The standard marker set that best covers ``labels``: (name,
    SegmentMap restricted to the segments with at least 3 of its markers
    present, with the take's own labels), or None when no set gives 2 such
    segments holding ``MIN_COVERAGE`` of the labels. Ties go to the set
    listed first in ``MARKER_SETS``. The set's parents come along where
    both segments are present."""
    best = None
    for name, ms in MARKER_SETS.items():
        _, present = ms.check_labels(labels)
        segs = {s: ls for s, ls in present.items() if len(ls) >= MIN_MARKERS}
        covered = sum(len(ls) for ls in segs.values())
        if len(segs) < 2 or covered < MIN_COVERAGE * len(labels):
            continue
        if best is None or len(segs) > len(best[1].segments):
            # The set's joints between segments the take has; a segment
            # whose parent is missing becomes a root of its own (the
            # skeleton is then a forest) rather than being joined to a
            # segment it does not articulate with.
            tree = {c: p for c, p in ms.parents.items() if c in segs and p in segs}
            best = (name, SegmentMap(segs, tree))
    return best
