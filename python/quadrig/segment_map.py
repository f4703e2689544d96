"""Segment maps: which marker labels make which body segment, as JSON files
kept beside captures and reused across takes (``quadrig fit --segments``,
the add-on's *Group by Segment Map*).

Two layouts are read:

- ``{"R_thigh": ["R_THIGH_1", ...], ...}``: segment -> marker labels;
- ``{"segments": ..., "parents": ...}`` where ``segments`` is that mapping or
  a list of ``{"name": ..., "markers": [...]}`` and ``parents`` is
  ``{child: parent}`` or a list of ``[parent, child]`` pairs (optional; other
  keys such as ``"file"`` or ``"notes"`` are ignored).

Plain Python (no numpy, no bpy): the format is checked here, the labels
against a capture by the caller.
"""

import json
from dataclasses import dataclass, field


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
        have = set(labels)
        by_marker = {}
        for lab in labels:
            if ":" in lab:
                by_marker.setdefault(lab.rsplit(":", 1)[1], []).append(lab)

        def find(lab):
            if lab in have:
                return lab
            cands = by_marker.get(lab, [])
            return cands[0] if len(cands) == 1 else None

        missing, present = [], {}
        for s, ls in self.segments.items():
            present[s] = []
            for lab in ls:
                got = find(lab)
                if got is None:
                    missing.append(lab)
                else:
                    present[s].append(got)
        return missing, present

    def parent_order(self):
        """Segment names, every parent before its children."""
        done, out = set(), []

        def visit(name):
            if name in done:
                return
            done.add(name)
            parent = self.parents.get(name)
            if parent is not None:
                visit(parent)
            out.append(name)

        for name in self.segments:
            visit(name)
        return out


def _fail(source, message):
    raise SegmentMapError(f"{source}: {message}")


def _segments(raw, source):
    if isinstance(raw, dict):
        items = list(raw.items())
    elif isinstance(raw, list):
        items = []
        for k, s in enumerate(raw):
            if not isinstance(s, dict) or "name" not in s or "markers" not in s:
                _fail(source, f"segments[{k}] must be an object with 'name' and 'markers'")
            items.append((s["name"], s["markers"]))
    else:
        _fail(source, "'segments' must map names to marker lists or list {name, markers}")
    out, owner = {}, {}
    for name, labels in items:
        if not isinstance(name, str) or not name:
            _fail(source, f"segment name {name!r} is not a non-empty string")
        if name in out:
            _fail(source, f"segment {name!r} is given twice")
        if not isinstance(labels, list) or not all(isinstance(x, str) for x in labels):
            _fail(source, f"segment {name!r}: markers must be a list of label strings")
        for lab in labels:
            if lab in owner:
                _fail(source, f"marker {lab!r} is in two segments ({owner[lab]!r} and {name!r})")
            owner[lab] = name
        out[name] = list(labels)
    if not out:
        _fail(source, "no segments")
    return out


def _parents(raw, segments, source):
    if raw is None:
        return {}
    if isinstance(raw, dict):
        pairs = [(p, c) for c, p in raw.items()]
    elif isinstance(raw, list) and all(isinstance(x, list) and len(x) == 2 for x in raw):
        pairs = [tuple(x) for x in raw]
    else:
        _fail(source, "'parents' must be {child: parent} or a list of [parent, child] pairs")
    parents = {}
    for p, c in pairs:
        for n in (p, c):
            if n not in segments:
                _fail(source, f"parents name {n!r}, which is not a segment")
        if c in parents:
            _fail(source, f"segment {c!r} has two parents ({parents[c]!r} and {p!r})")
        parents[c] = p
    for start in parents:
        seen, n = {start}, parents[start]
        while n in parents:
            if n in seen:
                _fail(source, f"parents form a cycle through {n!r}")
            seen.add(n)
            n = parents[n]
    return parents


def parse(text, source="segment map"):
    """A ``SegmentMap`` from JSON text; ``SegmentMapError`` names ``source``."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        _fail(source, f"not valid JSON: {e}")
    if not isinstance(data, dict):
        _fail(source, "must be a JSON object")
    raw = data.get("segments")
    if isinstance(raw, dict) or (
        isinstance(raw, list) and raw and all(isinstance(s, dict) for s in raw)
    ):
        segments = _segments(data["segments"], source)
        return SegmentMap(segments, _parents(data.get("parents"), segments, source))
    return SegmentMap(_segments(data, source))


SIDECAR_SUFFIX = ".segments.json"
FOLDER_MAP = "segments.json"


def find_beside(capture_path):
    """The segment map kept beside a capture, or None: ``<take>.segments.json``
    (``walk01.c3d`` -> ``walk01.segments.json``), else ``segments.json`` in
    the same folder (one map for a session's takes)."""
    import pathlib

    p = pathlib.Path(capture_path)
    for cand in (p.with_name(p.stem + SIDECAR_SUFFIX), p.with_name(FOLDER_MAP)):
        if cand.is_file():
            return cand
    return None


def load(path):
    """``parse`` of a file; ``SegmentMapError`` also for an unreadable file."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as e:
        raise SegmentMapError(f"{path}: cannot read: {e.strerror or e}") from e
    return parse(text, str(path))
