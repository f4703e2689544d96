//! The segmentation module (`quadrig::segments`): map parsing against
//! hostile files (each case asserts the class of message it gives, always
//! naming the file), the label rule, parent order, marker sets, the prefix
//! rule and the auto policy with its small-group skip.

use quadrig::segments::{
    self, for_take, map::MAX_MAP_BYTES, marker_sets, Method, SegmentMap, MIN_MARKERS,
};
use quadrig::Error;
use std::path::Path;

fn err(text: &str) -> String {
    match SegmentMap::parse(text, "legs.json") {
        Ok(m) => panic!("{text:?} parsed: {m:?}"),
        Err(e @ Error::Format { .. }) => {
            let msg = e.to_string();
            assert!(msg.starts_with("legs.json: "), "{msg}");
            msg
        }
        Err(e) => panic!("not a format error: {e:?}"),
    }
}

fn labels(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// (text, words of the message): wrong types at every level, empty and
/// duplicate names, parents that are not a tree, bad top levels.
const HOSTILE: &[(&str, &str)] = &[
    ("{", "not valid JSON"),
    ("", "not valid JSON"),
    ("NaN", "not valid JSON"),
    ("[1, 2]", "must be a JSON object"),
    ("\"pelvis\"", "must be a JSON object"),
    ("null", "must be a JSON object"),
    ("{}", "no segments"),
    (
        r#"{"segments": []}"#,
        "'segments' is an empty list: no segments",
    ),
    (
        r#"{"a": "LASI"}"#,
        "segment 'a': markers must be a list of label strings",
    ),
    (
        r#"{"a": ["X", 3]}"#,
        "segment 'a': markers must be a list of label strings",
    ),
    (
        r#"{"a": [["X"]]}"#,
        "segment 'a': markers must be a list of label strings",
    ),
    (
        r#"{"a": null}"#,
        "segment 'a': markers must be a list of label strings",
    ),
    (r#"{"a": []}"#, "segment 'a' lists no markers"),
    (
        r#"{"a": ["X", ""]}"#,
        "segment 'a': a marker label is empty",
    ),
    (
        r#"{"": ["X", "Y", "Z"]}"#,
        "segment name '' is not a non-empty string",
    ),
    (
        r#"{"a": ["X"], "b": ["X"]}"#,
        "marker 'X' is in two segments ('a' and 'b')",
    ),
    (r#"{"a": ["X", "X"]}"#, "segment 'a' lists marker 'X' twice"),
    (r#"{"a": ["X"], "a": ["Y"]}"#, "segment 'a' is given twice"),
    (
        r#"{"segments": [{"name": "a"}]}"#,
        "segments[0] must be an object with 'name' and 'markers'",
    ),
    (
        r#"{"segments": [{"name": 3, "markers": ["X"]}]}"#,
        "segment name 3 is not a non-empty string",
    ),
    (
        r#"{"segments": [{"name": null, "markers": ["X"]}]}"#,
        "segment name None is not a non-empty string",
    ),
    (
        r#"{"segments": [{"name": "a", "markers": "X"}]}"#,
        "segment 'a': markers must be a list",
    ),
    (
        r#"{"segments": [{"name": "a", "markers": ["X"]}, {"name": "a", "markers": ["Y"]}]}"#,
        "segment 'a' is given twice",
    ),
    (
        r#"{"segments": {"a": ["1"]}, "parents": {"a": "zz"}}"#,
        "parents name 'zz', which is not a segment",
    ),
    (
        r#"{"segments": {"a": ["1"]}, "parents": [["zz", "a"]]}"#,
        "parents name 'zz', which is not a segment",
    ),
    (
        r#"{"segments": {"a": ["1"], "b": ["2"]}, "parents": {"a": "b", "b": "a"}}"#,
        "parents form a cycle through",
    ),
    (
        r#"{"segments": {"a": ["1"]}, "parents": {"a": "a"}}"#,
        "parents form a cycle through 'a'",
    ),
    (
        r#"{"segments": {"a": ["1"]}, "parents": 3}"#,
        "'parents' must be {child: parent} or a list",
    ),
    (
        r#"{"segments": {"a": ["1"]}, "parents": "a"}"#,
        "'parents' must be {child: parent} or a list",
    ),
    (
        r#"{"segments": {"a": ["1"]}, "parents": [["a"]]}"#,
        "'parents' must be {child: parent} or a list",
    ),
    (
        r#"{"segments": {"a": ["1"]}, "parents": [1, 2]}"#,
        "'parents' must be {child: parent} or a list",
    ),
    (
        r#"{"segments": {"a": ["1"], "b": ["2"]}, "parents": [[["a"], "b"]]}"#,
        "parents: segment names must be strings, not ['a']",
    ),
    (
        r#"{"segments": {"a": ["1"], "b": ["2"]}, "parents": {"b": ["a"]}}"#,
        "parents: segment names must be strings, not ['a']",
    ),
    (
        r#"{"segments": {"a": ["1"], "b": ["2"], "c": ["3"]}, "parents": [["a", "c"], ["b", "c"]]}"#,
        "segment 'c' has two parents ('a' and 'b')",
    ),
    (
        r#"{"segments": {"a": ["1"], "b": ["2"]}, "parents": {"b": "a", "b": "a"}}"#,
        "segment 'b' has two parents",
    ),
    (
        r#"{"segments": {"a": ["1"]}, "segments": {"b": ["2"]}}"#,
        "'segments' is given twice",
    ),
    (
        r#"{"segments": {"a": ["1"]}, "file": 7}"#,
        "'file' must be a string, not 7",
    ),
];

#[test]
fn hostile_maps_name_the_file_and_the_problem() {
    assert!(HOSTILE.len() >= 30);
    for (text, words) in HOSTILE {
        let msg = err(text);
        assert!(msg.contains(words), "{text:?}: {msg:?} lacks {words:?}");
    }
}

#[test]
fn deep_nesting_is_an_error_not_a_stack_overflow() {
    let n = 100_000;
    let text = "[".repeat(n) + &"]".repeat(n);
    assert!(err(&text).contains("not valid JSON: recursion limit exceeded"));
    let text = format!("{{\"a\": {}{}}}", "[".repeat(n), "]".repeat(n));
    assert!(err(&text).contains("recursion limit exceeded"));
}

#[test]
fn files_invalid_utf8_bom_huge_and_missing() {
    let dir = tempdir();
    let bad = dir.join("bad.json");
    std::fs::write(&bad, b"{\"a\": [\"X\xff\"]}").unwrap();
    let msg = SegmentMap::load(&bad).unwrap_err().to_string();
    assert!(msg.starts_with(&bad.display().to_string()), "{msg}");
    assert!(
        msg.contains("not UTF-8 text (invalid byte at offset 9)"),
        "{msg}"
    );
    // A byte-order mark (Windows editors) is skipped.
    let bom = dir.join("bom.json");
    std::fs::write(&bom, b"\xef\xbb\xbf{\"a\": [\"X\", \"Y\", \"Z\"]}").unwrap();
    assert_eq!(
        SegmentMap::load(&bom).unwrap().segments[0].1,
        labels(&["X", "Y", "Z"])
    );
    let huge = dir.join("huge.json");
    let f = std::fs::File::create(&huge).unwrap();
    f.set_len(MAX_MAP_BYTES + 1).unwrap();
    let msg = SegmentMap::load(&huge).unwrap_err().to_string();
    assert!(msg.contains("a segment map is at most"), "{msg}");
    let msg = SegmentMap::load(&dir.join("nope.json"))
        .unwrap_err()
        .to_string();
    assert!(
        msg.ends_with("nope.json: cannot read: No such file or directory"),
        "{msg}"
    );
    let msg = SegmentMap::load(&dir).unwrap_err().to_string();
    assert!(msg.contains("cannot read"), "{msg}");
    let text = " ".repeat(MAX_MAP_BYTES as usize + 1);
    assert!(err(&text).contains("a segment map is at most"));
}

fn tempdir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("quadrig-segments-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn both_layouts_and_parent_order() {
    let m = SegmentMap::parse(r#"{"thigh": ["A", "B", "C"], "pelvis": ["D"]}"#, "m").unwrap();
    assert_eq!(m.segments[0].0, "thigh");
    assert!(m.parents.is_empty());
    // A plain map may have a segment called "segments".
    let m = SegmentMap::parse(r#"{"segments": ["x", "y", "z"]}"#, "m").unwrap();
    assert_eq!(
        m.segments,
        vec![("segments".into(), labels(&["x", "y", "z"]))]
    );
    let text = r#"{"file": "c3d/x.c3d", "notes": "n", "extra": [1],
        "segments": [{"name": "shank", "markers": ["S1"]}, {"name": "thigh", "markers": ["T1"]},
                     {"name": "pelvis", "markers": ["P1"]}],
        "parents": [["thigh", "shank"], ["pelvis", "thigh"]]}"#;
    let m = SegmentMap::parse(text, "m").unwrap();
    assert_eq!(m.file.as_deref(), Some("c3d/x.c3d"));
    assert_eq!(m.parent_of("shank"), Some("thigh"));
    assert_eq!(m.parent_order(), ["pelvis", "thigh", "shank"]);
    let m = SegmentMap::parse(
        r#"{"segments": {"b": ["1"], "a": ["2"]}, "parents": {"b": "a"}}"#,
        "m",
    )
    .unwrap();
    // (parent, child), the order of Body::tree.
    assert_eq!(m.parents, vec![("a".to_string(), "b".to_string())]);
    assert_eq!(m.parent_order(), ["a", "b"]);
    // Parts built elsewhere get the same checks.
    let e = SegmentMap::from_parts(
        vec![("a".into(), labels(&["X"]))],
        vec![("a".into(), "q".into())],
        "py",
    )
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "py: parents name 'q', which is not a segment"
    );
}

#[test]
fn labels_match_through_a_unique_subject_prefix() {
    let m = SegmentMap::parse(r#"{"pelvis": ["LASI", "RASI", "SACR"]}"#, "m").unwrap();
    let (missing, present) = m.check_labels(&labels(&["Bob:LASI", "Bob:RASI", "SACR", "Ann:X"]));
    assert!(missing.is_empty());
    assert_eq!(present[0].1, labels(&["Bob:LASI", "Bob:RASI", "SACR"]));
    let (missing, present) = m.check_labels(&labels(&["Bob:LASI", "Ann:LASI", "RASI", "SACR"]));
    assert_eq!(missing, ["LASI"]);
    assert_eq!(present[0].1, labels(&["RASI", "SACR"]));
}

#[test]
fn marker_sets_need_half_the_take() {
    let cgm: Vec<String> = ["LASI", "RASI", "LPSI", "RPSI", "LHEE", "LTOE", "LFMH"]
        .iter()
        .map(|s| format!("Bob:{s}"))
        .collect();
    let (name, m) = marker_sets::match_set(&cgm).unwrap();
    assert_eq!(name, "CGM 2");
    assert_eq!(
        m.segment("L_foot").unwrap(),
        labels(&["Bob:LHEE", "Bob:LTOE", "Bob:LFMH"])
    );
    assert!(m.parents.is_empty());
    // The same 7 among 8 others: under half the take.
    let mut more = cgm.clone();
    more.extend((0..8).map(|k| format!("X{k}")));
    assert!(marker_sets::match_set(&more).is_none());
    assert!(marker_sets::match_set(&labels(&["LASI", "RASI", "LPSI"])).is_none());
    assert_eq!(marker_sets::names(), ["CGM 2", "Plug-in Gait"]);
    assert_eq!(
        marker_sets::set_map("Plug-in Gait").unwrap().segments.len(),
        7
    );
}

#[test]
fn prefix_policy_skips_small_groups_with_a_warning() {
    let labs = labels(&[
        "L_1", "L_2", "R_1", "R_2", "R_3", "pelvis_a", "pelvis_b", "pelvis_c", "_x", "C7",
    ]);
    let seg = segments::segment(&labs, None, Method::Prefix, None).unwrap();
    assert_eq!(seg.method, "PREFIX");
    let names: Vec<&str> = seg.segments.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["R", "pelvis"]);
    assert_eq!(
        seg.skipped,
        vec![("L".to_string(), labels(&["L_1", "L_2"]))]
    );
    assert_eq!(
        seg.warnings,
        [
            "2 marker(s) without a segment prefix skipped: _x, C7",
            "1 prefix group(s) with fewer than 3 markers skipped: L (L_1, L_2)"
        ]
    );
    assert_eq!(seg.unassigned, labels(&["_x", "C7"]));
    let only_small = labels(&["L_1", "L_2", "C7"]);
    let e = segments::segment(&only_small, None, Method::Prefix, None).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("no segments: no group of at least 3 markers"),
        "{e}"
    );
    assert_eq!(MIN_MARKERS, 3);
}

#[test]
fn map_policy_drops_small_segments_and_their_joints() {
    let m = SegmentMap::parse(
        r#"{"segments": {"pelvis": ["A", "B", "C"], "thigh": ["D", "E", "F"], "shank": ["G", "H", "NOPE"]},
            "parents": {"thigh": "pelvis", "shank": "thigh"}}"#,
        "legs.json",
    )
    .unwrap();
    let labs = labels(&["A", "B", "C", "D", "E", "F", "G", "H", "Z"]);
    let seg = segments::segment(&labs, None, Method::Auto, Some((&m, "legs.json"))).unwrap();
    assert_eq!(
        (seg.method.as_str(), seg.source.as_str()),
        ("MAP", "legs.json")
    );
    assert_eq!(seg.segments.len(), 2);
    assert_eq!(
        seg.parents,
        vec![("pelvis".to_string(), "thigh".to_string())]
    );
    assert_eq!(seg.missing, ["NOPE"]);
    assert_eq!(seg.unassigned, ["Z"]);
    assert_eq!(
        seg.warnings,
        [
            "1 label(s) of the segment map are not in the capture: NOPE",
            "1 segment(s) with fewer than 3 markers skipped: shank (G, H)"
        ]
    );
    let e =
        segments::segment(&labels(&["Q"]), None, Method::Map, Some((&m, "legs.json"))).unwrap_err();
    assert_eq!(
        e.to_string(),
        "legs.json: none of the segment map's 9 labels is a marker of the take"
    );
}

#[test]
fn auto_for_a_take_finds_the_map_beside_it() {
    let dir = tempdir().join("auto");
    std::fs::create_dir_all(&dir).unwrap();
    let take = dir.join("walk.c3d");
    let labs = labels(&["a_1", "a_2", "a_3", "LASI"]);
    let seg = for_take(&take, &labs, None, Method::Auto, None).unwrap();
    assert_eq!(seg.source, "prefix");
    std::fs::write(
        dir.join("segments.json"),
        r#"{"pelvis": ["a_1", "a_2", "LASI"]}"#,
    )
    .unwrap();
    let seg = for_take(&take, &labs, None, Method::Auto, None).unwrap();
    assert!(seg.source.ends_with("auto/segments.json"), "{}", seg.source);
    std::fs::write(dir.join("walk.segments.json"), "{").unwrap();
    let e = for_take(&take, &labs, None, Method::Auto, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("walk.segments.json: not valid JSON"), "{e}");
    let e = for_take(
        &dir.join("other.c3d"),
        &labels(&["X", "Y"]),
        None,
        Method::Prefix,
        None,
    );
    assert!(e.unwrap_err().to_string().starts_with("no segments"));
    std::fs::remove_dir_all(&dir).unwrap();
    let e = for_take(
        &dir.join("run.c3d"),
        &labels(&["X", "Y"]),
        None,
        Method::Auto,
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("No segment map beside the take (run.segments.json or segments.json)"),
        "{e}"
    );
}

#[test]
fn up_axis_rule() {
    assert_eq!(segments::default_up_axis(Path::new("a/walk.TRC")), "Y");
    assert_eq!(segments::default_up_axis(Path::new("walk.c3d")), "Z");
}

#[test]
fn evaluation_maps_use_the_same_parser_and_name_their_capture() {
    use quadrig::eval::segments::SegmentMap as EvalMap;
    let dir = tempdir().join("eval");
    std::fs::create_dir_all(&dir).unwrap();
    let plain = dir.join("plain.json");
    std::fs::write(&plain, r#"{"pelvis": ["A", "B", "C"]}"#).unwrap();
    let msg = EvalMap::load(&plain).unwrap_err().to_string();
    assert!(msg.contains("plain.json: no 'file'"), "{msg}");
    let bad = dir.join("bad.json");
    std::fs::write(
        &bad,
        r#"{"file": "x.c3d", "segments": {"a": ["A"], "b": ["A"]}}"#,
    )
    .unwrap();
    let msg = EvalMap::load(&bad).unwrap_err().to_string();
    assert!(
        msg.contains("bad.json: marker 'A' is in two segments"),
        "{msg}"
    );
    let rich = dir.join("rich.json");
    std::fs::write(
        &rich,
        r#"{"file": "c3d/x.c3d", "segments": {"a": ["A"], "b": ["B"]}, "parents": {"b": "a"}}"#,
    )
    .unwrap();
    let m = EvalMap::load(&rich).unwrap();
    assert_eq!(m.file_name(), "x.c3d");
    assert_eq!(m.parents, Some(vec![("a".to_string(), "b".to_string())]));
    std::fs::remove_dir_all(&dir).unwrap();
}
