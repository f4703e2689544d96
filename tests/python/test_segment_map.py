"""Segment map files (``quadrig.segment_map``): both layouts, and errors that
name the file and the problem."""

import json
import pathlib

import pytest
from quadrig import segment_map

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"


def test_plain_layout():
    m = segment_map.load(DATA / "qtm_walking_hybrid_1_1.segments.json")
    assert list(m.segments)[:2] == ["pelvis", "R_thigh"]
    assert m.segments["pelvis"] == ["R_ASIS", "L_ASIS", "SACRUM"]
    assert m.parents == {}


def test_rich_layout_with_parent_pairs():
    m = segment_map.load(DATA / "segments" / "vicon_pycgm2_cgm24_walking01.json")
    assert m.segments["R_thigh"] == ["RTHI", "RTHAP", "RTHAD", "RKNE"]
    assert m.parents["R_shank"] == "R_thigh" and "pelvis" not in m.parents
    order = m.parent_order()
    assert order.index("pelvis") < order.index("R_thigh") < order.index("R_shank")
    missing, present = m.check_labels(["LASI", "RASI", "RTHI"])
    assert present["pelvis"] == ["LASI", "RASI"] and present["R_thigh"] == ["RTHI"]
    assert "LPSI" in missing and "RTHI" not in missing


def test_rich_layout_with_a_child_parent_dict():
    text = json.dumps(
        {"segments": {"a": ["1", "2", "3"], "b": ["4", "5", "6"]}, "parents": {"b": "a"}}
    )
    m = segment_map.parse(text)
    assert m.parents == {"b": "a"} and m.parent_order() == ["a", "b"]
    # A plain map may have a segment called "segments".
    m = segment_map.parse(json.dumps({"segments": ["x", "y", "z"]}))
    assert m.segments == {"segments": ["x", "y", "z"]}


@pytest.mark.parametrize(
    "text, words",
    [
        ("{", "not valid JSON"),
        ("[1, 2]", "must be a JSON object"),
        ("{}", "no segments"),
        ('{"a": "LASI"}', "markers must be a list"),
        ('{"a": ["X"], "b": ["X"]}', "'X' is in two segments"),
        ('{"segments": [{"name": "a"}]}', "'name' and 'markers'"),
        ('{"segments": {"a": ["1"]}, "parents": {"a": "zz"}}', "'zz', which is not a segment"),
        (
            '{"segments": {"a": ["1"], "b": ["2"]}, "parents": {"a": "b", "b": "a"}}',
            "cycle",
        ),
        ('{"segments": {"a": ["1"]}, "parents": 3}', "'parents' must be"),
    ],
)
def test_errors_name_the_file_and_the_problem(text, words):
    with pytest.raises(segment_map.SegmentMapError, match="legs.json") as e:
        segment_map.parse(text, "legs.json")
    assert words in str(e.value)


def test_unreadable_file(tmp_path):
    with pytest.raises(segment_map.SegmentMapError, match="cannot read"):
        segment_map.load(tmp_path / "nope.json")


def test_labels_match_through_a_subject_prefix():
    m = segment_map.parse(json.dumps({"pelvis": ["LASI", "RASI", "SACR"]}))
    missing, present = m.check_labels(["Bob:LASI", "Bob:RASI", "SACR", "Ann:X"])
    assert present == {"pelvis": ["Bob:LASI", "Bob:RASI", "SACR"]} and missing == []
    # Two subjects carry the marker: ambiguous, so not found.
    missing, present = m.check_labels(["Bob:LASI", "Ann:LASI", "RASI", "SACR"])
    assert missing == ["LASI"] and present == {"pelvis": ["RASI", "SACR"]}
