"""Which markers belong to which body segment, from how the user organised
them in Blender (no math: names and hierarchies only).

A marker source is a collection of marker empties or a marker armature
(``markers.is_marker_armature``). Segments come from, in this order for
"AUTO" (explicit structure first, naming convention last):

- COLLECTIONS: the child collections of the source collection; a child
  collection is a segment, its empties its markers; nesting gives parents;
- ARMATURE: an armature the marker empties are parented to (parent_type
  'BONE'): the bone is the segment, the bone hierarchy gives parents;
- MARKER_SET: the segments of a standard marker set the labels follow
  (``quadrig.marker_sets``: CGM 2, Plug-in Gait), with the set's joints
  between the segments present;
- PREFIX: the label before its last ``_`` (``R_thigh_M01`` -> ``R_thigh``);
  labels without ``_`` stay unassigned.

``apply_map`` makes the COLLECTIONS structure from a segment map file
(``quadrig.segment_map``): one child collection per segment, nested by the
map's parents, the listed empties moved into them.
"""

from collections import Counter
from dataclasses import dataclass, field

import bpy
import numpy as np

from . import markers

METHODS = ("AUTO", "COLLECTIONS", "ARMATURE", "MARKER_SET", "PREFIX")
MIN_MARKERS = 3
MAX_GAP = 0.5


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
    segments: list
    unassigned: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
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
        """Warnings of the segmentation and of every segment, in order."""
        out = list(self.warnings)
        for s in self.segments:
            out.extend(s.warnings)
        return out


class SourceError(ValueError):
    """No usable markers or segments; the message says what to fix."""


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


# -- the three rules ------------------------------------------------------------------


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


def _by_prefix(src):
    groups = {}
    for lab in src.labels:
        if "_" in lab:
            groups.setdefault(lab.rsplit("_", 1)[0], []).append(lab)
    if not groups:
        return None
    return Segmentation("PREFIX", [Segment(k, sorted(v)) for k, v in sorted(groups.items())])


def _by_marker_set(src):
    from quadrig import marker_sets

    found = marker_sets.match(src.labels)
    if found is None:
        return None
    _, m = found
    segs = [Segment(s, sorted(labels), m.parents.get(s)) for s, labels in m.segments.items()]
    seg = Segmentation("MARKER_SET", segs)
    seg.has_tree = bool(m.parents)
    return seg


_RULES = {
    "COLLECTIONS": _by_collections,
    "ARMATURE": _by_armature,
    "MARKER_SET": _by_marker_set,
    "PREFIX": _by_prefix,
}


def find_segments(src, method="AUTO"):
    """The ``Segmentation`` of a ``MarkerSource`` by ``method`` (one of
    ``METHODS``), with per-segment warnings. Raises ``SourceError`` when the
    rule finds no segment."""
    if method not in METHODS:
        raise SourceError(f"unknown segmentation {method!r}: one of {', '.join(METHODS)}")
    order = ("COLLECTIONS", "ARMATURE", "MARKER_SET", "PREFIX") if method == "AUTO" else (method,)
    seg = None
    for m in order:
        seg = _RULES[m](src)
        if seg is not None:
            break
    if seg is None:
        how = {
            "AUTO": "no child collections, bone parents, standard marker set or "
            "'<segment>_<marker>' labels",
            "MARKER_SET": "the labels follow none of the standard marker sets (CGM 2, "
            "Plug-in Gait)",
            "COLLECTIONS": "no child collection holds marker empties",
            "ARMATURE": "no marker empty is parented to an armature bone",
            "PREFIX": "no label has the form '<segment>_<marker>'",
        }[method]
        raise SourceError(f"no segments found in '{src.name}': {how}")
    assigned = {lab for s in seg.segments for lab in s.markers}
    seg.unassigned = [lab for lab in src.labels if lab not in assigned]
    gaps = dict(zip(src.labels, markers.gap_fraction(src.positions), strict=True))
    for s in seg.segments:
        if len(s.markers) < MIN_MARKERS:
            s.warnings.append(f"{s.name}: only {len(s.markers)} marker(s), {MIN_MARKERS} needed")
        for lab in s.markers:
            if gaps[lab] > MAX_GAP:
                s.warnings.append(
                    f"{s.name}: marker {lab} missing in {100 * gaps[lab]:.0f}% of frames"
                )
    return seg
