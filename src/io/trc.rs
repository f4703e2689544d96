//! OpenSim TRC reader (tab-separated marker text).
//!
//! Line 1: `PathFileType 4 (X/Y/Z) name`; line 2: header keys; line 3:
//! their values (read by key name, split on any run of blanks); line 4:
//! `Frame# Time` and the marker names (one per three columns); line 5: the
//! X1 Y1 Z1 ... row; then one row per frame (`frame time x y z ...`).
//! A UTF-8 byte order mark is skipped (UTF-16 with its mark is decoded),
//! CRLF line ends and blank lines are accepted. Every row must hold exactly the columns the marker names give
//! (trailing empty fields aside): a short or long row is an error naming
//! the line, because a row missing one marker's columns cannot be aligned
//! (all shared TRC files write missing markers as empty fields or `NaN`,
//! which read as missing, like infinite values, with a warning for the
//! latter). The rate must pass [`check_rate`]; coordinates beyond
//! [`crate::capture::MAX_COORDINATE_MM`] are marked missing with a
//! warning. Frame numbers that do not count up by one, and NumFrames that
//! disagrees with the rows, give warnings (the rows win, in file order).

use crate::capture::{check_rate, Capture, Units};
use crate::error::{Error, Result};
use crate::markers::Positions;
use std::path::Path;

/// Header values of a TRC file, by key.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrcHeader {
    pub data_rate: Option<f64>,
    pub camera_rate: Option<f64>,
    pub num_frames: Option<usize>,
    pub num_markers: Option<usize>,
    pub units: Option<String>,
    pub orig_data_rate: Option<f64>,
    pub orig_data_start_frame: Option<i64>,
    pub orig_num_frames: Option<usize>,
}

pub fn read(path: impl AsRef<Path>) -> Result<Capture> {
    let path = path.as_ref();
    let bytes = super::read_bytes(path, sniff)?;
    parse(&bytes, &super::source_name(path)).map_err(|m| Error::format(path, m))
}

/// Decode TRC bytes; `name` is used for messages and `Capture::source`.
pub fn from_bytes(bytes: &[u8], name: &str) -> Result<Capture> {
    parse(bytes, name).map_err(|m| Error::format(name, m))
}

fn blanks(s: &str) -> Vec<&str> {
    s.split([' ', '\t']).filter(|t| !t.is_empty()).collect()
}

fn num(s: &str) -> Option<f64> {
    let v: f64 = s.trim().parse().ok()?;
    v.is_finite().then_some(v)
}

fn parse_header(keys: &str, values: &str) -> std::result::Result<TrcHeader, String> {
    let k = blanks(keys);
    let mut v = blanks(values);
    if v.len() != k.len() {
        // Some writers leave a value empty: fall back to single tabs.
        let tabbed: Vec<&str> = values.split('\t').map(|t| t.trim()).collect();
        let keyed: Vec<&str> = keys.split('\t').map(|t| t.trim()).collect();
        if tabbed.len() >= k.len() && keyed.len() == tabbed.len() {
            v = tabbed;
            return header_from(&keyed, &v);
        }
    }
    header_from(&k, &v)
}

fn header_from(keys: &[&str], values: &[&str]) -> std::result::Result<TrcHeader, String> {
    let mut h = TrcHeader::default();
    for (key, val) in keys.iter().zip(values.iter()) {
        let bad = || format!("header value {val:?} for {key} is not a number");
        let f = || num(val).ok_or_else(bad);
        let u = || {
            let x = f()?;
            if x >= 0.0 && x.fract() == 0.0 {
                Ok(x as usize)
            } else {
                Err(bad())
            }
        };
        match key.to_ascii_lowercase().as_str() {
            "datarate" => h.data_rate = Some(f()?),
            "camerarate" => h.camera_rate = Some(f()?),
            "numframes" => h.num_frames = Some(u()?),
            "nummarkers" => h.num_markers = Some(u()?),
            "units" => h.units = Some(val.to_string()),
            "origdatarate" => h.orig_data_rate = num(val),
            "origdatastartframe" => h.orig_data_start_frame = num(val).map(|x| x as i64),
            "orignumframes" => h.orig_num_frames = num(val).map(|x| x as usize),
            _ => {}
        }
    }
    Ok(h)
}

/// Marker names from the `Frame# Time A _ _ B _ _` line: the tab column
/// 2 + 3k when that gives `expected` names, else every non-blank token
/// after the first two.
fn marker_names(line: &str, expected: Option<usize>) -> Vec<String> {
    let cols: Vec<&str> = line.split('\t').map(|c| c.trim()).collect();
    let by_column: Vec<String> = cols
        .iter()
        .skip(2)
        .step_by(3)
        .map(|s| s.to_string())
        .collect();
    let mut by_column = by_column;
    while by_column.last().is_some_and(|s| s.is_empty()) {
        by_column.pop();
    }
    let tokens: Vec<String> = blanks(line).iter().skip(2).map(|s| s.to_string()).collect();
    match expected {
        Some(n) if by_column.len() == n && by_column.iter().all(|s| !s.is_empty()) => by_column,
        Some(n) if tokens.len() == n => tokens,
        _ if by_column.iter().all(|s| !s.is_empty()) && !by_column.is_empty() => by_column,
        _ => tokens,
    }
}

/// The file's text: UTF-8, or UTF-16 when it starts with a UTF-16 byte
/// order mark (Windows "Unicode" text); a UTF-8 byte order mark is
/// skipped. The flag is true when some bytes were not valid text.
fn decode_text(bytes: &[u8]) -> (String, bool) {
    let utf16 = |be: bool| {
        let units = bytes[2..].chunks(2).map(|c| match (c, be) {
            ([a, b], true) => u16::from_be_bytes([*a, *b]),
            ([a, b], false) => u16::from_le_bytes([*a, *b]),
            _ => 0xfffd,
        });
        let mut bad = bytes.len() % 2 == 1;
        let text = char::decode_utf16(units)
            .map(|c| {
                c.unwrap_or_else(|_| {
                    bad = true;
                    '\u{fffd}'
                })
            })
            .collect();
        (text, bad)
    };
    match bytes {
        [0xff, 0xfe, ..] => utf16(false),
        [0xfe, 0xff, ..] => utf16(true),
        _ => {
            let b = bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(bytes);
            let text = String::from_utf8_lossy(b);
            let bad = matches!(text, std::borrow::Cow::Owned(_));
            (text.into_owned(), bad)
        }
    }
}

/// The first non-blank line of a TRC file starts with PathFileType.
fn check_first_line(first: &str) -> std::result::Result<(), String> {
    if first.trim_start().starts_with("PathFileType") {
        return Ok(());
    }
    Err(format!(
        "not a TRC file: line 1 should start with PathFileType, found {:?}",
        first.chars().take(40).collect::<String>()
    ))
}

/// The signature check on the first bytes of a file (`io::read_bytes`), so
/// that a big file that is not TRC text is refused before it is read.
fn sniff(prefix: &[u8]) -> std::result::Result<(), String> {
    let (text, _) = decode_text(prefix);
    let text = text.trim_start();
    match text.lines().next() {
        Some(first) if text.len() >= "PathFileType".len() => check_first_line(first),
        _ => Ok(()),
    }
}

// Long on purpose: the TRC header lines in file order, then the rows,
// each checked field by field against the header.
fn parse(bytes: &[u8], name: &str) -> std::result::Result<Capture, String> {
    if bytes.is_empty() {
        return Err("file is empty".into());
    }
    let (text, bad) = decode_text(bytes);
    if text.is_empty() {
        return Err("file is empty".into());
    }
    let mut warnings = Vec::new();
    if bad {
        warnings.push("file is not valid text; decoded with replacement characters".into());
    }
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')))
        .filter(|(_, l)| !l.trim().is_empty());
    let mut next = |what: &str| {
        lines
            .next()
            .ok_or_else(|| format!("file ends before the {what} line"))
    };
    let (_, first) = next("PathFileType")?;
    check_first_line(first)?;
    let (_, keys) = next("header keys")?;
    if !keys.to_ascii_lowercase().contains("datarate") {
        return Err("line 2 should hold the header keys (DataRate, NumFrames, ...)".into());
    }
    let (_, values) = next("header values")?;
    let header = parse_header(keys, values).map_err(|m| format!("line 3: {m}"))?;
    let (names_no, names_line) = next("marker names")?;
    if !names_line.trim_start().starts_with("Frame") {
        return Err(format!(
            "line {names_no} should start with Frame# and Time and name the markers"
        ));
    }
    let raw_names = marker_names(names_line, header.num_markers);
    if let Some(n) = header.num_markers {
        if n != raw_names.len() {
            warnings.push(format!(
                "NumMarkers is {n} but line {names_no} names {} markers; used the names",
                raw_names.len()
            ));
        }
    }
    let markers = raw_names.len();
    let labels = super::unique_labels(raw_names, &mut warnings);

    let rate = match (header.data_rate, header.camera_rate) {
        (Some(r), _) => check_rate(r).map_err(|m| format!("line 3: DataRate: {m}"))?,
        (None, Some(r)) => check_rate(r).map_err(|m| format!("line 3: CameraRate: {m}"))?,
        (None, None) => return Err("line 3: DataRate is missing".into()),
    };
    let units = match header.units.as_deref() {
        Some(u) => {
            Units::parse(u).ok_or_else(|| format!("Units {u:?} not recognised (mm, cm, m)"))?
        }
        None => {
            warnings.push("no Units in the header; assumed mm".into());
            Units::Millimetres
        }
    };

    let rows = read_rows(lines, &labels, rate, bytes.len())?;
    warnings.extend(rows.warnings);
    let frames = rows.frames;
    if let Some(n) = header.num_frames {
        if n != frames {
            warnings.push(format!(
                "NumFrames is {n} but the file has {frames} data rows; used the rows"
            ));
        }
    }
    let (data, first_frame) = (rows.data, rows.first_frame);
    let positions = Positions::new(frames, markers, data).map_err(|e| format!("internal: {e}"))?;
    let mut capture = Capture {
        kinds: vec![crate::capture::PointKind::Marker; labels.len()],
        labels,
        positions,
        rate,
        units,
        first_frame: first_frame.unwrap_or(1),
        residuals: None,
        camera_masks: None,
        events: Vec::new(),
        warnings,
        source: name.to_string(),
        subject: Vec::new(),
    };
    capture.drop_implausible();
    capture.flag_segment_axes();
    Ok(capture)
}

/// The data rows of a TRC file.
struct Rows {
    data: Vec<f64>,
    frames: usize,
    first_frame: Option<i64>,
    warnings: Vec<String>,
}

/// The fields of data row `line`: split on tabs when that gives the
/// header's `per_row` columns (trailing empty fields ignored: some writers
/// end rows with a tab), else on runs of blanks when that does. Anything
/// else is an error naming the line: a row short of some marker's columns
/// cannot be told from one short of another's, and guessing shifts every
/// later marker onto its neighbour's data.
fn row_fields(no: usize, line: &str, per_row: usize) -> std::result::Result<Vec<&str>, String> {
    let mut tabbed: Vec<&str> = line.split('\t').map(|t| t.trim()).collect();
    while tabbed.len() > per_row && tabbed.last().is_some_and(|t| t.is_empty()) {
        tabbed.pop();
    }
    if tabbed.len() == per_row {
        return Ok(tabbed);
    }
    let tokens = blanks(line);
    if tokens.len() == per_row {
        return Ok(tokens);
    }
    let n = if line.contains('\t') {
        tabbed.len()
    } else {
        tokens.len()
    };
    let (markers, what) = (
        (per_row - 2) / 3,
        if n < per_row { "fewer" } else { "more" },
    );
    Err(format!(
        "line {no}: row has {n} fields, {what} than the {per_row} (frame, time and x, y, z of \
         {markers} markers) the header's marker names give; write a missing marker as empty \
         fields or NaN so the columns stay aligned"
    ))
}

/// A coordinate field: `Ok(None)` when missing (empty or NaN), `Err(true)`
/// for an infinite value, `Err(false)` when it is not a number.
fn coordinate(s: &str) -> std::result::Result<Option<f64>, bool> {
    if s.is_empty() {
        return Ok(None);
    }
    match s.parse::<f64>() {
        Ok(v) if v.is_nan() => Ok(None),
        Ok(v) if v.is_infinite() => Err(true),
        Ok(v) => Ok(Some(v)),
        Err(_) => Err(false),
    }
}

/// Read the data rows after the marker-name line: skip the X1 Y1 Z1 line,
/// check every row field by field against the header's columns, mark
/// samples with NaN or infinite coordinates missing, and warn about frame
/// numbers that do not count up by one (shuffled, repeated or skipped rows
/// are read in file order).
fn read_rows<'a>(
    lines: impl Iterator<Item = (usize, &'a str)>,
    labels: &[String],
    rate: f64,
    file_len: usize,
) -> std::result::Result<Rows, String> {
    let markers = labels.len();
    let per_row = 2 + 3 * markers;
    let mut data: Vec<f64> = Vec::new();
    let mut frames = 0usize;
    let mut counts = SampleCounts::default();
    let mut first_frame: Option<i64> = None;
    let mut previous: Option<i64> = None;
    let mut out_of_order: Option<(usize, usize, i64, i64)> = None;
    let mut times: Vec<(usize, f64)> = Vec::new();
    let mut names_row_seen = false;
    for (no, line) in lines {
        let Some(first_tok) = blanks(line).first().copied() else {
            continue;
        };
        if frames == 0 && !names_row_seen && first_tok.parse::<f64>().is_err() {
            // The coordinate-name row (X1 Y1 Z1 ...), once, before the data.
            names_row_seen = true;
            continue;
        }
        let frame_no = frame_number(no, first_tok)?;
        let fields = row_fields(no, line, per_row)?;
        if !fields[1].is_empty() {
            let t = num(fields[1]).ok_or_else(|| {
                format!(
                    "line {no}: time {:?} is not a number",
                    fields[1].chars().take(20).collect::<String>()
                )
            })?;
            times.push((no, t));
        }
        first_frame.get_or_insert(frame_no);
        if let Some(p) = previous.filter(|&p| p.checked_add(1) != Some(frame_no)) {
            let o = out_of_order.get_or_insert((0, no, p, frame_no));
            o.0 += 1;
        }
        previous = Some(frame_no);
        // Bound the allocation by the file size (each sample costs at
        // least its two separators).
        if (frames + 1).saturating_mul(markers) > 2 * file_len + 65536 {
            return Err(format!(
                "line {no}: {} rows of {markers} markers cannot come from a file of {file_len} bytes",
                frames + 1
            ));
        }
        row_samples(no, &fields, labels, &mut data, &mut counts)?;
        frames += 1;
    }
    let mut warnings = Vec::new();
    if counts.half_missing > 0 {
        warnings.push(format!(
            "{} samples had only some coordinates; treated as missing",
            counts.half_missing
        ));
    }
    if counts.infinite > 0 {
        warnings.push(format!(
            "{} coordinates are infinite; their samples are treated as missing",
            counts.infinite
        ));
    }
    if let Some((n, no, p, f)) = out_of_order {
        warnings.push(format!(
            "frame numbers do not count up by one in {n} rows (first at line {no}: frame {f} \
             after {p}; shuffled, repeated or skipped rows); rows are read in file order"
        ));
    }
    warnings.extend(time_warnings(&times, rate));
    Ok(Rows {
        data,
        frames,
        first_frame,
        warnings,
    })
}

/// Relative disagreement between the Time column's median step and
/// 1 / DataRate that gets a warning: 5 %. The shared files agree to 0.2 %
/// (times rounded to 4 to 6 digits).
const TIME_STEP_TOLERANCE: f64 = 0.05;

/// Warnings about the Time column (`(line, time)` of the rows that have
/// one): times that do not increase, and a median step that disagrees with
/// the rate. The rate is kept either way (the positions do not depend on
/// the Time column).
fn time_warnings(times: &[(usize, f64)], rate: f64) -> Vec<String> {
    let mut warnings = Vec::new();
    let back: Vec<&[(usize, f64)]> = times.windows(2).filter(|w| w[1].1 <= w[0].1).collect();
    if let Some(w) = back.first() {
        warnings.push(format!(
            "the Time column does not increase in {} rows (first at line {}: {} s after {} s)",
            back.len(),
            w[1].0,
            w[1].1,
            w[0].1
        ));
    }
    let mut steps: Vec<f64> = times.windows(2).map(|w| w[1].1 - w[0].1).collect();
    if steps.is_empty() {
        return warnings;
    }
    steps.sort_by(f64::total_cmp);
    let median = steps[steps.len() / 2];
    if median > 0.0 && (median * rate - 1.0).abs() > TIME_STEP_TOLERANCE {
        warnings.push(format!(
            "DataRate is {rate} Hz but the Time column steps {median} s ({:.4} Hz); used DataRate",
            1.0 / median
        ));
    }
    warnings
}

/// Samples of the rows read so far that were marked missing.
#[derive(Default)]
struct SampleCounts {
    /// Some but not all of x, y, z given.
    half_missing: usize,
    /// Infinite coordinates.
    infinite: usize,
}

/// Append the samples of one row (`fields` as checked by `row_fields`) to
/// `data`; a sample missing any coordinate (empty, NaN, infinite) is
/// missing whole.
fn row_samples(
    no: usize,
    fields: &[&str],
    labels: &[String],
    data: &mut Vec<f64>,
    counts: &mut SampleCounts,
) -> std::result::Result<(), String> {
    for (m, label) in labels.iter().enumerate() {
        let mut xyz = [f64::NAN; 3];
        let (mut present, mut infinite) = (0, 0);
        for (k, v) in xyz.iter_mut().enumerate() {
            let s = fields[2 + 3 * m + k];
            match coordinate(s) {
                Ok(Some(x)) => {
                    *v = x;
                    present += 1;
                }
                Ok(None) => {}
                Err(true) => infinite += 1,
                Err(false) => {
                    return Err(format!(
                        "line {no}: value {:?} for marker {label} is not a number",
                        s.chars().take(20).collect::<String>()
                    ))
                }
            }
        }
        counts.infinite += infinite;
        if present != 3 {
            if present != 0 && infinite == 0 {
                counts.half_missing += 1;
            }
            xyz = [f64::NAN; 3];
        }
        data.extend_from_slice(&xyz);
    }
    Ok(())
}

/// The frame number of a data row: a whole number.
fn frame_number(no: usize, s: &str) -> std::result::Result<i64, String> {
    match num(s) {
        Some(v) if v.fract() == 0.0 && v.abs() < 9e15 => Ok(v as i64),
        _ => Err(format!(
            "line {no}: frame number {:?} is not a whole number",
            s.chars().take(20).collect::<String>()
        )),
    }
}
