"""Segment maps: which marker labels make which body segment, as JSON files
kept beside captures and reused across takes (``quadrig fit --segments``,
the add-on's *Group by Segment Map*).

Two layouts are read:

- ``{"R_thigh": ["R_THIGH_1", ...], ...}``: segment -> marker labels;
- ``{"segments": ..., "parents": ...}`` where ``segments`` is that mapping or
  a list of ``{"name": ..., "markers": [...]}`` and ``parents`` is
  ``{child: parent}`` or a list of ``[parent, child]`` pairs (optional; other
  keys such as ``"file"`` or ``"notes"`` are ignored).

A thin face over the core's parser (``quadrig._core``, Rust
``segments::map``): every value's type is checked before use, and a bad map
(wrong types, duplicate names, unknown parents, cycles, invalid UTF-8, deep
nesting, a file over 16 MiB) raises ``SegmentMapError`` naming the file and
the problem.
"""

from dataclasses import dataclass, field

from . import _core

SIDECAR_SUFFIX = _core.SEGMENT_MAP_SUFFIX
FOLDER_MAP = _core.SEGMENT_FOLDER_MAP


class SegmentMapError(ValueError):
    """The map is malformed; the message names the file and what is wrong."""


@dataclass
class SegmentMap:
    segments: dict  # name -> list of labels, in file order
    parents: dict = field(default_factory=dict)  # child -> parent (may be empty)

    def check_labels(self, labels):
        """(missing, present): the map's labels found in none of ``labels``
        (in map order), and the map with each found label replaced by the
        capture's own: the same label, or else the one label whose marker
        part after a ``Subject:`` prefix is it (``LASI`` -> ``Bob:LASI``;
        two subjects with that marker: not found)."""
        missing, present = _core.match_labels(list(self.segments.items()), list(labels))
        return missing, dict(present)

    def parent_pairs(self):
        """``parents`` as (parent, child) pairs, the order of ``Body.tree``
        and of ``fit_body(parents=...)``."""
        return [(p, c) for c, p in self.parents.items()]

    def parent_order(self):
        """Segment names, every parent before its children."""
        return _core.parent_order(list(self.segments.items()), self.parent_pairs())

    def core_args(self, source="segment map"):
        """(segments, parents, source) as the core's policy takes a map."""
        return (list(self.segments.items()), self.parent_pairs(), str(source))


def _wrap(parts):
    segments, parents = parts
    return SegmentMap(dict(segments), {c: p for p, c in parents})


def parse(text, source="segment map"):
    """A ``SegmentMap`` from JSON text (or bytes); ``SegmentMapError`` names
    ``source``."""
    try:
        return _wrap(_core.parse_segment_map(text, str(source)))
    except ValueError as e:
        raise SegmentMapError(str(e)) from None


def find_beside(capture_path):
    """The segment map kept beside a capture, or None: ``<take>.segments.json``
    (``walk01.c3d`` -> ``walk01.segments.json``), else ``segments.json`` in
    the same folder (one map for a session's takes)."""
    import pathlib

    found = _core.find_segment_map(str(capture_path))
    return None if found is None else pathlib.Path(found)


def load(path):
    """``parse`` of a file; ``SegmentMapError`` also for an unreadable file."""
    try:
        return _wrap(_core.load_segment_map(str(path)))
    except (ValueError, OSError) as e:
        raise SegmentMapError(str(e)) from None
