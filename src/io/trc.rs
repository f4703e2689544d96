//! OpenSim TRC reader (tab-separated marker text).
//!
//! Line 1: `PathFileType 4 (X/Y/Z) name`; line 2: header keys; line 3:
//! their values (read by key name, split on any run of blanks); line 4:
//! `Frame# Time` and the marker names (one per three columns); line 5: the
//! X1 Y1 Z1 ... row; then one row per frame (`frame time x y z ...`).
//! Blank lines are skipped, `NaN` or empty fields are missing, and short
//! rows leave the markers they lack missing. NumFrames that disagrees with
//! the rows gives a warning (the rows win).

use crate::capture::{Capture, Units};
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
    let bytes = super::read_bytes(path)?;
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

fn parse(bytes: &[u8], name: &str) -> std::result::Result<Capture, String> {
    if bytes.is_empty() {
        return Err("file is empty".into());
    }
    let text = String::from_utf8_lossy(bytes);
    let mut warnings = Vec::new();
    if matches!(text, std::borrow::Cow::Owned(_)) {
        warnings.push("file is not valid UTF-8; decoded with replacement characters".into());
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
    if !first.trim_start().starts_with("PathFileType") {
        return Err(format!(
            "not a TRC file: line 1 should start with PathFileType, found {:?}",
            first.chars().take(40).collect::<String>()
        ));
    }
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

    let rate = header
        .data_rate
        .or(header.camera_rate)
        .filter(|r| *r > 0.0)
        .ok_or("DataRate is missing or not positive")?;
    let units = match header.units.as_deref() {
        Some(u) => {
            Units::parse(u).ok_or_else(|| format!("Units {u:?} not recognised (mm, cm, m)"))?
        }
        None => {
            warnings.push("no Units in the header; assumed mm".into());
            Units::Millimetres
        }
    };

    // Rows: skip the X1 Y1 Z1 line (starts with a non-number).
    let mut data: Vec<f64> = Vec::new();
    let mut first_frame: Option<i64> = None;
    let mut frames = 0usize;
    let mut short_rows = 0usize;
    let mut half_missing = 0usize;
    let per_row = 2 + 3 * markers;
    for (no, line) in lines {
        let tokens = blanks(line);
        let Some(first_tok) = tokens.first() else {
            continue;
        };
        if frames == 0 && data.is_empty() && num(first_tok).is_none() {
            // The coordinate-name row (X1 Y1 Z1 ...).
            continue;
        }
        let fields: Vec<&str> = if tokens.len() == per_row || !line.contains('\t') {
            tokens
        } else {
            line.split('\t').map(|t| t.trim()).collect()
        };
        let frame_no = num(fields[0]).ok_or_else(|| {
            format!(
                "line {no}: frame number {:?} is not a number",
                fields[0].chars().take(20).collect::<String>()
            )
        })?;
        if first_frame.is_none() {
            first_frame = Some(frame_no as i64);
        }
        if fields.len() < per_row {
            short_rows += 1;
        }
        // Short rows cost no bytes but still fill every marker: bound the
        // allocation by the file size (a real row spends bytes per sample).
        if (frames + 1).saturating_mul(markers) > 2 * bytes.len() + 65536 {
            return Err(format!(
                "line {no}: {} rows of {markers} markers cannot come from a file of {} bytes",
                frames + 1,
                bytes.len()
            ));
        }
        for (m, label) in labels.iter().enumerate() {
            let mut xyz = [f64::NAN; 3];
            for (k, v) in xyz.iter_mut().enumerate() {
                if let Some(s) = fields.get(2 + 3 * m + k) {
                    if s.is_empty() || s.eq_ignore_ascii_case("nan") {
                        continue;
                    }
                    *v = num(s).ok_or_else(|| {
                        format!(
                            "line {no}: value {:?} for marker {} is not a number",
                            s.chars().take(20).collect::<String>(),
                            label
                        )
                    })?;
                }
            }
            let n_nan = xyz.iter().filter(|v| v.is_nan()).count();
            if n_nan != 0 {
                if n_nan != 3 {
                    half_missing += 1;
                }
                xyz = [f64::NAN; 3];
            }
            data.extend_from_slice(&xyz);
        }
        frames += 1;
    }
    if short_rows > 0 {
        warnings.push(format!(
            "{short_rows} rows have fewer than {per_row} fields; their last markers are missing"
        ));
    }
    if half_missing > 0 {
        warnings.push(format!(
            "{half_missing} samples had only some coordinates; treated as missing"
        ));
    }
    if let Some(n) = header.num_frames {
        if n != frames {
            warnings.push(format!(
                "NumFrames is {n} but the file has {frames} data rows; used the rows"
            ));
        }
    }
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
    };
    capture.flag_segment_axes();
    Ok(capture)
}
