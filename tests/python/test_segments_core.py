"""The core's segmentation (``quadrig._core``, Rust ``segments``) through
Python: hostile segment map files give a ``SegmentMapError`` (a
``ValueError``) naming the file and the problem, through ``segment_map``,
the CLI's ``--segments`` and the policy; the policy skips small groups
with a warning; one up-axis rule."""

import json
import pathlib
import subprocess
import sys

import pytest
import quadrig
from quadrig import _core, marker_sets, segment_map

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"
QTM = DATA / "qtm_walking_hybrid_1_1.c3d"

# (file content, words of the message); every one names the file.
HOSTILE = [
    (b"{", "not valid JSON"),
    (b"", "not valid JSON"),
    (b"[1, 2]", "must be a JSON object"),
    (b"null", "must be a JSON object"),
    (b"{}", "no segments"),
    (b'{"segments": []}', "'segments' is an empty list: no segments"),
    (b'{"a": "LASI"}', "segment 'a': markers must be a list of label strings"),
    (b'{"a": ["X", 3]}', "segment 'a': markers must be a list of label strings"),
    (b'{"a": []}', "segment 'a' lists no markers"),
    (b'{"": ["X", "Y", "Z"]}', "segment name '' is not a non-empty string"),
    (b'{"a": ["X"], "b": ["X"]}', "marker 'X' is in two segments ('a' and 'b')"),
    (b'{"a": ["X", "X"]}', "segment 'a' lists marker 'X' twice"),
    (b'{"a": ["X"], "a": ["Y"]}', "segment 'a' is given twice"),
    (b'{"segments": [{"name": "a"}]}', "segments[0] must be an object with 'name' and 'markers'"),
    (b'{"segments": [{"name": 3, "markers": ["X"]}]}', "segment name 3 is not a non-empty"),
    (b'{"segments": {"a": ["1"]}, "parents": {"a": "zz"}}', "'zz', which is not a segment"),
    (
        b'{"segments": {"a": ["1"], "b": ["2"]}, "parents": {"a": "b", "b": "a"}}',
        "parents form a cycle through",
    ),
    (b'{"segments": {"a": ["1"]}, "parents": 3}', "'parents' must be {child: parent}"),
    # Formerly a TypeError (unhashable list) in segment_map._parents.
    (
        b'{"segments": {"a": ["1"], "b": ["2"]}, "parents": [[["a"], "b"]]}',
        "parents: segment names must be strings, not ['a']",
    ),
    (
        b'{"segments": {"a": ["1"], "b": ["2"]}, "parents": {"b": ["a"]}}',
        "parents: segment names must be strings, not ['a']",
    ),
    (
        b'{"segments": {"a": ["1"], "b": ["2"], "c": ["3"]}, "parents": [["a", "c"], ["b", "c"]]}',
        "segment 'c' has two parents ('a' and 'b')",
    ),
    # Formerly UnicodeDecodeError.
    (b'{"a": ["X\xff"]}', "not UTF-8 text (invalid byte at offset 9)"),
    # Formerly RecursionError.
    (b"[" * 100_000 + b"]" * 100_000, "not valid JSON: recursion limit exceeded"),
    (b'{"a": ' + b"[" * 100_000 + b"]" * 100_000 + b"}", "recursion limit exceeded"),
]


def _write(tmp_path, content, name="legs.json"):
    path = tmp_path / name
    path.write_bytes(content)
    return path


@pytest.mark.parametrize("content, words", HOSTILE)
def test_hostile_map_files(tmp_path, content, words):
    path = _write(tmp_path, content)
    with pytest.raises(segment_map.SegmentMapError) as e:
        segment_map.load(path)
    assert isinstance(e.value, ValueError)
    assert str(e.value).startswith(f"{path}: ") and words in str(e.value), str(e.value)


def test_text_and_bytes_parse_alike():
    for content, words in HOSTILE:
        with pytest.raises(segment_map.SegmentMapError, match="legs.json") as e:
            segment_map.parse(content, "legs.json")
        assert words in str(e.value)
    with pytest.raises(segment_map.SegmentMapError, match="recursion limit"):
        segment_map.parse("[" * 100_000 + "]" * 100_000, "deep.json")


def test_bom_is_skipped_and_huge_files_refused(tmp_path):
    path = _write(tmp_path, b'\xef\xbb\xbf{"a": ["X", "Y", "Z"]}')
    assert segment_map.load(path).segments == {"a": ["X", "Y", "Z"]}
    huge = tmp_path / "huge.json"
    with open(huge, "wb") as f:
        f.truncate(16 * 2**20 + 1)
    with pytest.raises(segment_map.SegmentMapError, match="a segment map is at most"):
        segment_map.load(huge)
    with pytest.raises(segment_map.SegmentMapError, match="cannot read: Is a directory"):
        segment_map.load(tmp_path)


@pytest.mark.parametrize(
    "content, words",
    [
        (b'{"a": ["X\xff"]}', "not UTF-8 text"),
        (b"[" * 100_000 + b"]" * 100_000, "recursion limit exceeded"),
        (b'{"segments": {"a": ["1"], "b": ["2"]}, "parents": [[["a"], "b"]]}', "must be strings"),
        (b'{"segments": []}', "'segments' is an empty list"),
    ],
)
def test_cli_segments_with_hostile_files(tmp_path, content, words):
    path = _write(tmp_path, content)
    r = subprocess.run(
        [sys.executable, "-m", "quadrig.cli", "fit", str(QTM), "--segments", str(path)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert r.returncode == 2, r.stdout + r.stderr
    assert f"quadrig: error: --segments: {path}: " in r.stderr and words in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_a_hostile_map_beside_a_take_fails_only_that_take(tmp_path):
    take = tmp_path / "walk.c3d"
    take.write_bytes(QTM.read_bytes())
    _write(tmp_path, b'{"a": ["X\xff"]}', "walk.segments.json")
    r = subprocess.run(
        [sys.executable, "-m", "quadrig.cli", "fit", str(take), "-o", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 1 and "walk.segments.json: not UTF-8 text" in r.stdout, r.stdout


def test_python_maps_get_the_core_checks():
    m = segment_map.SegmentMap({"a": ["X", "Y", "Z"]}, {"a": "q"})
    with pytest.raises(ValueError, match="mine: parents name 'q', which is not a segment"):
        _core.segment_labels(["X", "Y", "Z"], "map", None, m.core_args("mine"))


def test_policy_skips_small_groups_and_reports_how():
    labels = ["L_1", "L_2", "R_1", "R_2", "R_3", "hip_a", "hip_b", "hip_c", "C7"]
    seg = _core.segment_labels(labels, "auto")
    assert seg["method"] == "PREFIX" and seg["source"] == "prefix"
    assert [n for n, _ in seg["segments"]] == ["R", "hip"]
    assert seg["skipped"] == [("L", ["L_1", "L_2"])]
    assert (
        seg["warnings"][-1] == "1 prefix group(s) with fewer than 3 markers skipped: L (L_1, L_2)"
    )
    assert seg["unassigned"] == ["C7"]
    # A never-present marker is no group member.
    seg = _core.segment_labels(["a_1", "a_2", "a_3", "a_4"], "prefix", [True, True, True, False])
    assert seg["segments"] == [("a", ["a_1", "a_2", "a_3"])]
    assert "1 marker(s) never present skipped: a_4" in seg["warnings"]
    with pytest.raises(ValueError, match="no segments: no group of at least 3 markers"):
        _core.segment_labels(["L_1", "L_2"], "prefix")
    with pytest.raises(ValueError, match="unknown segmentation"):
        _core.segment_labels(labels, "guess")
    assert _core.MIN_MARKERS == marker_sets.MIN_MARKERS == 3


def test_a_map_applies_with_its_tree():
    m = segment_map.parse(
        json.dumps(
            {
                "segments": {"hip": ["A", "B", "C"], "thigh": ["D", "E", "F"], "foot": ["G"]},
                "parents": {"thigh": "hip", "foot": "thigh"},
            }
        )
    )
    labels = list("ABCDEFGZ")
    seg = _core.segment_labels(labels, "auto", None, m.core_args("legs.json"))
    assert seg["method"] == "MAP" and seg["source"] == "legs.json"
    assert seg["parents"] == [("hip", "thigh")] and seg["skipped"] == [("foot", ["G"])]
    assert seg["unassigned"] == ["Z"]


def test_up_axis_rule_is_the_core_s():
    assert quadrig.default_up_axis("walk.trc") == "Y"
    assert quadrig.default_up_axis("walk.C3D") == "Z"
