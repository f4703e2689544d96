"""Which markers belong to which body segment, from how the user organised
them in Blender (no math: names and hierarchies only).

A marker source is a collection of marker empties or a marker armature
(``markers.is_marker_armature``). Segments come from, in this order for
"AUTO" (explicit structure first, naming convention last):

- COLLECTIONS: the child collections of the source collection; a child
  collection is a segment, its empties its markers; nesting gives parents;
- ARMATURE: an armature the marker empties are parented to (parent_type
  'BONE'): the bone is the segment, the bone hierarchy gives parents;
- MAP: the segment map stored on a marker armature by *Group by Segment
  Map* (``store_map``; empties get COLLECTIONS instead);
- MARKER_SET: the segments of a standard marker set the labels follow
  (CGM 2, Plug-in Gait), with the set's joints between the segments present;
- PREFIX: the label before its last ``_`` (``R_thigh_M01`` -> ``R_thigh``).

The last three, and the rule that groups under ``MIN_MARKERS`` markers are
skipped with a warning (for every method), are the core's segmentation
policy (``quadrig._core.segment_labels``), the same the CLI uses; this
module only reads the Blender structure (collections, bone parents).

``apply_map`` makes the COLLECTIONS structure from a segment map file
(``quadrig.segment_map``): one child collection per segment, nested by the
map's parents, the listed empties moved into them.
"""

from collections import Counter
from dataclasses import dataclass, field

import bpy
import numpy as np

from . import markers

METHODS = ("AUTO", "COLLECTIONS", "ARMATURE", "MAP", "MARKER_SET", "PREFIX")
MAX_GAP = 0.5


def _core():
    # Imported on first use, not at add-on import time.
    from quadrig import _core

    return _core


def __getattr__(name):
    # ``segments.MIN_MARKERS`` is the core's (defined once, in Rust), read on
    # first use so that importing the add-on does not load the core.
    if name == "MIN_MARKERS":
        return _core().MIN_MARKERS
    raise AttributeError(name)


@dataclass
class MarkerSource:
    """Marker trajectories gathered from Blender.

    id_block: the collection or armature object they come from;
    labels: P unique labels; positions: (F, P, 3) world positions, NaN where
    missing; objects: the P empties (None for a marker armature)."""

    id_block: object
    labels: list
    positions: np.ndarray
    objects: list | None = None

    @property
    def name(self):
        return self.id_block.name


@dataclass
class Segment:
    name: str
    markers: list
    parent: str | None = None
    warnings: list = field(default_factory=list)


@dataclass
class Segmentation:
    method: str
    segments: list  # fitted: at least MIN_MARKERS markers each
    unassigned: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    # Groups under MIN_MARKERS markers, left out of the fit (listed in the
    # panel with why).
    skipped: list = field(default_factory=list)
    # The parents are to be used: one complete tree (collections, bones) or a
    # marker set's joints (segments without a parent there stay roots).
    has_tree: bool = False

    def mapping(self):
        """{segment: [marker labels]} as the core's ``fit_body`` takes it."""
        return {s.name: list(s.markers) for s in self.segments}

    def parents(self):
        """{child: parent} when the structure gave the skeleton (``has_tree``),
        else None (the core then finds the tree itself)."""
        if not self.has_tree:
            return None
        return {s.name: s.parent for s in self.segments if s.parent is not None}

    def problems(self):
        """Warnings of the segmentation and of every fitted segment, in order."""
        out = list(self.warnings)
        for s in self.segments:
            out.extend(s.warnings)
        return out


class SourceError(ValueError):
    """No usable markers or segments; the message says what to fix.
    ``structure``: the user's segmentation it was raised for ("COLLECTIONS",
    "ARMATURE"), or None."""

    def __init__(self, message, structure=None):
        super().__init__(message)
        self.structure = structure


def _unique_labels(objects):
    labels = [markers.marker_label(o) for o in objects]
    counts = Counter(labels)
    # Two empties with one label: fall back to the (unique) object names.
    return [o.name if counts[lab] > 1 else lab for o, lab in zip(objects, labels, strict=True)]


def gather(source, frame_start, frame_end):
    """A ``MarkerSource`` from a collection or a marker armature object."""
    if source is None:
        raise SourceError("no marker source: set a collection or a marker armature")
    # Parent and armature matrices are read from matrix_world: bring them up to date.
    bpy.context.view_layer.update()
    if isinstance(source, bpy.types.Collection):
        objs = markers.marker_empties(source)
        if not objs:
            raise SourceError(f"collection '{source.name}' has no animated empties")
        pos = markers.sample_markers(objs, frame_start, frame_end)
        return MarkerSource(source, _unique_labels(objs), pos, objs)
    if isinstance(source, bpy.types.Object) and source.type == "ARMATURE":
        names, pos = markers.sample_marker_armature(source, frame_start, frame_end)
        if not names:
            raise SourceError(f"armature '{source.name}' has no bones with keyed locations")
        return MarkerSource(source, names, pos, None)
    raise SourceError(f"'{source.name}' is neither a collection nor an armature")


# -- segment maps -------------------------------------------------------------------

MAP_TAG = "quadrig_segment"


def map_collections(collection):
    """Child collections (at any depth) made by ``apply_map``."""
    return [c for c in collection.children_recursive if MAP_TAG in c]


def clear_map(collection):
    """Undo ``apply_map``: its collections removed, their empties moved back
    into ``collection``. Returns how many collections were removed."""
    made = map_collections(collection)
    for child in made:
        for o in list(child.objects):
            if o.name not in collection.objects:
                collection.objects.link(o)
            child.objects.unlink(o)
    for child in made:
        bpy.data.collections.remove(child)
    return len(made)


def check_map(collection, seg_map):
    """(empty by label, missing labels, present map) of ``seg_map`` against
    the marker empties of ``collection``; ``SourceError`` when no listed
    label is a marker here. Changes nothing."""
    by_label = {}
    for o in markers.marker_empties(collection):
        by_label.setdefault(markers.marker_label(o), o)
    missing, present = seg_map.check_labels(list(by_label))
    if not any(present.values()):
        n = sum(len(v) for v in seg_map.segments.values())
        raise SourceError(
            f"none of the segment map's {n} labels is a marker of '{collection.name}'"
        )
    return by_label, missing, present


def apply_map(collection, seg_map):
    """One child collection per segment of ``seg_map`` (a
    ``quadrig.segment_map.SegmentMap``) under ``collection``, nested by its
    parents, each holding the marker empties it lists (moved from wherever
    they are inside ``collection``; unlisted empties stay put). A previous
    map's collections are replaced. Nothing changes when no listed label is
    a marker here (``SourceError``). Returns the labels not found."""
    by_label, missing, present = check_map(collection, seg_map)
    clear_map(collection)
    inside = {collection.name, *(c.name for c in collection.children_recursive)}
    made = {}
    for name in seg_map.parent_order():
        child = bpy.data.collections.new(name)
        child[MAP_TAG] = name
        made.get(seg_map.parents.get(name), collection).children.link(child)
        made[name] = child
        for lab in present[name]:
            o = by_label[lab]
            for c in list(o.users_collection):
                if c.name in inside:
                    c.objects.unlink(o)
            child.objects.link(o)
    return missing


# -- segment maps on marker armatures ---------------------------------------------
# A marker armature's bones cannot be put in collections: the map itself is
# kept on the armature object (its JSON and the file it came from) and used
# by the core's policy (method MAP, first under AUTO).

MAP_PROP = "quadrig_segment_map"
MAP_SOURCE_PROP = "quadrig_segment_map_file"


def check_armature_map(arm, seg_map):
    """The labels of ``seg_map`` not among the keyed bones of the marker
    armature ``arm``; ``SourceError`` when none is. Changes nothing."""
    missing, present = seg_map.check_labels(markers.marker_bones(arm))
    if not any(present.values()):
        n = sum(len(v) for v in seg_map.segments.values())
        raise SourceError(f"none of the segment map's {n} labels is a marker of '{arm.name}'")
    return missing


def store_map(arm, seg_map, source):
    """Keep ``seg_map`` (checked with ``check_armature_map``) on the marker
    armature ``arm`` for Find Segments and Fit Rig. Returns the labels not
    found."""
    import json

    missing = check_armature_map(arm, seg_map)
    arm[MAP_PROP] = json.dumps({"segments": seg_map.segments, "parents": seg_map.parents})
    arm[MAP_SOURCE_PROP] = str(source)
    return missing


def stored_map(id_block):
    """(segments, parents, source) of the map stored on ``id_block`` as the
    core's policy takes it, or None. A damaged property is a ``SourceError``."""
    if not isinstance(id_block, bpy.types.Object) or MAP_PROP not in id_block:
        return None
    from quadrig import segment_map

    source = str(id_block.get(MAP_SOURCE_PROP, id_block.name))
    try:
        m = segment_map.parse(str(id_block[MAP_PROP]), source)
    except segment_map.SegmentMapError as e:
        raise SourceError(f"the segment map stored on '{id_block.name}': {e}") from None
    return m.core_args(source)


# -- Blender structure: collections and bone parents ---------------------------------


def _by_collections(src):
    if not isinstance(src.id_block, bpy.types.Collection) or src.objects is None:
        return None
    label_of = {o.name: lab for o, lab in zip(src.objects, src.labels, strict=True)}
    segments = []

    def walk(coll, parent):
        for child in coll.children:
            labs = [label_of[o.name] for o in child.objects if o.name in label_of]
            # A map-made collection keeps its segment's name if Blender had
            # to rename it (R_thigh.001).
            name = str(child.get(MAP_TAG, child.name))
            if labs:
                segments.append(Segment(name, sorted(labs), parent))
            walk(child, name if labs else parent)

    walk(src.id_block, None)
    if not segments:
        return None
    seg = Segmentation("COLLECTIONS", segments)
    roots = [s for s in segments if s.parent is None]
    if len(roots) == 1 and len(segments) > 1:
        seg.has_tree = True
    elif len(roots) < len(segments):
        seg.warnings.append(
            "nested segment collections ignored: more than one top-level segment collection"
        )
    return seg


def _by_armature(src):
    if src.objects is None:
        return None
    owner = {}
    for o, lab in zip(src.objects, src.labels, strict=True):
        p = o.parent
        if p is not None and p.type == "ARMATURE" and o.parent_type == "BONE" and o.parent_bone:
            owner[lab] = (p, o.parent_bone)
    if not owner:
        return None
    arm = Counter(p for p, _ in owner.values()).most_common(1)[0][0]
    warnings = []
    if len({p for p, _ in owner.values()}) > 1:
        warnings.append(f"markers are parented to several armatures; using '{arm.name}'")
    groups = {}
    for lab, (p, bone) in owner.items():
        if p == arm:
            groups.setdefault(bone, []).append(lab)
    segments = []
    for bone in arm.data.bones:  # parents before children
        if bone.name not in groups:
            continue
        parent = bone.parent
        while parent is not None and parent.name not in groups:
            parent = parent.parent
        segments.append(
            Segment(bone.name, sorted(groups[bone.name]), parent.name if parent else None)
        )
    seg = Segmentation("ARMATURE", segments, warnings=warnings)
    seg.has_tree = len(segments) > 1 and sum(s.parent is None for s in segments) == 1
    return seg


_HOW = {
    "AUTO": "no child collections, bone parents, segment map, standard marker set or "
    "'<segment>_<marker>' labels",
    "MAP": "no segment map: use Group by Segment Map on the marker armature",
    "MARKER_SET": "the labels follow none of the standard marker sets (CGM 2, Plug-in Gait)",
    "COLLECTIONS": "no child collection holds marker empties",
    "ARMATURE": "no marker empty is parented to an armature bone",
    "PREFIX": "no label has the form '<segment>_<marker>'",
}


def _by_core(src, method):
    """MAP, MARKER_SET, PREFIX (AUTO: in that order) by the core's policy, as
    a dict (``quadrig._core.segment_labels``); ``SourceError`` when it finds
    no segment."""
    stored = stored_map(src.id_block)
    if method == "MAP" and stored is None:
        raise SourceError(f"no segments found in '{src.name}': {_HOW['MAP']}")
    present = _core().seen_markers(src.positions)
    try:
        return _core().segment_labels(list(src.labels), method.lower(), present, stored)
    except ValueError as e:
        msg = str(e)
        if not msg.startswith("no segments"):
            raise SourceError(msg) from None
        why = msg.removeprefix("no segments: ")
        how = _HOW[method] if why == _HOW[method] else f"{_HOW[method]} ({why})"
        raise SourceError(f"no segments found in '{src.name}': {how}") from None


def _from_core(found, has_tree=None):
    """A ``Segmentation`` of the core's dict: fitted segments with their
    parents, small groups in ``skipped``."""
    parents = {c: p for p, c in found["parents"]}  # the core gives (parent, child)
    seg = Segmentation(
        found["method"],
        [Segment(n, list(ls), parents.get(n)) for n, ls in found["segments"]],
        unassigned=list(found["unassigned"]),
        warnings=list(found["warnings"]),
        skipped=[Segment(n, list(ls)) for n, ls in found["skipped"]],
    )
    seg.has_tree = bool(parents) if has_tree is None else has_tree and bool(parents)
    need = _core().MIN_MARKERS
    for s in seg.skipped:
        s.warnings.append(f"{s.name}: only {len(s.markers)} marker(s), {need} needed")
    return seg


def _structure(src, method):
    """COLLECTIONS or ARMATURE (AUTO: the first that gives segments) through
    the core's small-group rule, or None."""
    for m in ("COLLECTIONS", "ARMATURE") if method == "AUTO" else (method,):
        seg = _RULES[m](src)
        if seg is None:
            continue
        groups = [(s.name, list(s.markers)) for s in seg.segments]
        pairs = [(s.parent, s.name) for s in seg.segments if s.parent is not None]
        found = _core().segments_from_groups(m, src.name, groups, pairs, list(src.labels))
        found["warnings"] = seg.warnings + found["warnings"]
        return _from_core(found, seg.has_tree)
    return None


_RULES = {"COLLECTIONS": _by_collections, "ARMATURE": _by_armature}


def find_segments(src, method="AUTO"):
    """The ``Segmentation`` of a ``MarkerSource`` by ``method`` (one of
    ``METHODS``), with per-segment warnings; groups under ``MIN_MARKERS``
    markers are skipped with a warning naming them. Raises ``SourceError``
    when the rule finds no segment to fit."""
    if method not in METHODS:
        raise SourceError(f"unknown segmentation {method!r}: one of {', '.join(METHODS)}")
    seg = _structure(src, method) if method in ("AUTO", "COLLECTIONS", "ARMATURE") else None
    if seg is None and method in ("COLLECTIONS", "ARMATURE"):
        raise SourceError(f"no segments found in '{src.name}': {_HOW[method]}", method)
    if seg is not None and not seg.segments:
        names = ", ".join(f"{s.name} ({len(s.markers)})" for s in seg.skipped)
        raise SourceError(
            f"no segments found in '{src.name}': every segment has fewer than "
            f"{_core().MIN_MARKERS} markers: {names}",
            seg.method,
        )
    if seg is None:
        seg = _from_core(_by_core(src, method))
    gaps = dict(zip(src.labels, markers.gap_fraction(src.positions), strict=True))
    for s in seg.segments:
        for lab in s.markers:
            if gaps[lab] > MAX_GAP:
                s.warnings.append(
                    f"{s.name}: marker {lab} missing in {100 * gaps[lab]:.0f}% of frames"
                )
    return seg
