//! C3D reader: header, the whole parameter section (queryable through
//! [`Parameters`]), 3D point data with the residual word, and the EVENT
//! group. Analog samples are skipped (they are counted in the frame stride).
//!
//! Written here rather than taken from a crate: `c3dio` 0.8 reads the
//! residual's sign wrongly for float storage (valid and missing samples
//! swapped in places) and rejects `ezc3d_vicon_upperlimb.c3d`; `c3d-rs` 0.1
//! panics on MIPS files and fails on DEC files.
//!
//! The whole file is read into memory and decoded in one pass over the
//! frames (in parallel with rayon). Every count read from the file is
//! checked against the file size before anything is allocated, so corrupt
//! input gives an [`Error::Format`] and never a panic or a huge allocation.
//! The frame rate must pass [`check_rate`]; when POINT:SCALE and the header
//! scale disagree in sign, the data size decides between float and int16
//! storage (`storage`); coordinates beyond
//! [`crate::capture::MAX_COORDINATE_MM`] are marked missing with a warning.

mod params;
mod points;
mod processor;

pub use params::{decode_label, Group, ParamData, Parameter, Parameters};
pub use processor::Processor;

use crate::capture::{check_rate, Capture, Event, PointKind, Units};
use crate::error::{Error, Result};
use crate::markers::Positions;
use std::collections::HashMap;
use std::path::Path;

/// Everything read from a C3D file: the capture plus the raw parameters.
#[derive(Clone, Debug)]
pub struct C3dFile {
    pub capture: Capture,
    pub parameters: Parameters,
    pub processor: Processor,
    /// True when points are stored as float32 (POINT:SCALE < 0).
    pub float_storage: bool,
    /// POINT:SCALE (negative for float storage).
    pub scale: f64,
    /// Analog words per 3D frame (skipped).
    pub analog_words_per_frame: usize,
}

/// Read a C3D file.
pub fn read(path: impl AsRef<Path>) -> Result<Capture> {
    read_file(path).map(|f| f.capture)
}

/// Read a C3D file, keeping the parameter section.
pub fn read_file(path: impl AsRef<Path>) -> Result<C3dFile> {
    let path = path.as_ref();
    let bytes = super::read_bytes(path, sniff)?;
    parse(&bytes, &super::source_name(path)).map_err(|m| Error::format(path, m))
}

/// Decode C3D bytes; `name` is used for messages and `Capture::source`.
pub fn from_bytes(bytes: &[u8], name: &str) -> Result<Capture> {
    file_from_bytes(bytes, name).map(|f| f.capture)
}

/// Decode C3D bytes, keeping the parameter section.
pub fn file_from_bytes(bytes: &[u8], name: &str) -> Result<C3dFile> {
    parse(bytes, name).map_err(|m| Error::format(name, m))
}

/// Byte 2 of every C3D file is 0x50.
fn check_key(bytes: &[u8]) -> std::result::Result<(), String> {
    match bytes.get(1) {
        Some(&k) if k != 0x50 => Err(format!(
            "not a C3D file: byte 2 is 0x{k:02x}, expected 0x50"
        )),
        _ => Ok(()),
    }
}

/// The signature check on the first bytes of a file (`io::read_bytes`):
/// the key byte, for files long enough to hold a header (shorter ones are
/// reported as truncated by `parse`).
fn sniff(prefix: &[u8]) -> std::result::Result<(), String> {
    if prefix.len() < 512 {
        return Ok(());
    }
    check_key(prefix)
}

/// The fields of the 512-byte header that the reader uses.
struct Header {
    param_block: usize,
    points: usize,
    analog_words: usize,
    first_frame: u32,
    last_frame: u32,
    scale: f32,
    data_block: usize,
    rate: f32,
}

fn header(bytes: &[u8], proc: Processor) -> Header {
    let w = |i: usize| proc.u16([bytes[2 * i], bytes[2 * i + 1]]);
    let f = |i: usize| {
        proc.f32([
            bytes[2 * i],
            bytes[2 * i + 1],
            bytes[2 * i + 2],
            bytes[2 * i + 3],
        ])
    };
    Header {
        param_block: bytes[0] as usize,
        points: w(1) as usize,
        analog_words: w(2) as usize,
        first_frame: w(3) as u32,
        last_frame: w(4) as u32,
        scale: f(6),
        data_block: w(8) as usize,
        rate: f(10),
    }
}

// Long on purpose: the file read in its own order (header, parameter
// section, point scale and storage, data blocks), every step checked
// against the bytes before the next; see the module docs.
fn parse(bytes: &[u8], name: &str) -> std::result::Result<C3dFile, String> {
    if bytes.is_empty() {
        return Err("file is empty".into());
    }
    if bytes.len() < 512 {
        return Err(format!(
            "file is truncated: {} bytes, shorter than the 512-byte C3D header",
            bytes.len()
        ));
    }
    check_key(bytes)?;
    let param_block = bytes[0] as usize;
    if param_block == 0 {
        return Err("header points to parameter block 0 (blocks are numbered from 1)".into());
    }
    let param_start = (param_block - 1) * 512;
    if param_start + 4 > bytes.len() {
        return Err(format!(
            "parameter block {param_block} (byte {param_start}) lies past the end of the file ({} bytes)",
            bytes.len()
        ));
    }
    let (proc, parameters, mut warnings) = params::parse(bytes, param_start)?;
    let h = header(bytes, proc);
    debug_assert_eq!(h.param_block, param_block);
    let get = |g: &str, p: &str| parameters.get(g, p);

    let points = h.points;
    let scale = point_scale(get("POINT", "SCALE").and_then(|p| p.first_float()), h.scale);
    if points > 0 && (!scale.is_finite() || scale == 0.0) {
        return Err(format!(
            "POINT:SCALE is {scale}; cannot scale the point data"
        ));
    }
    if let Some(used) = get("POINT", "USED").and_then(|p| p.first_count()) {
        if used as usize != points {
            warnings.push(format!(
                "POINT:USED is {used} but the header says {points} points; used the header"
            ));
        }
    }

    // Frames: the header holds 16-bit frame numbers; longer takes carry
    // TRIAL:ACTUAL_START_FIELD / ACTUAL_END_FIELD (two 16-bit words each).
    let mut first_frame = h.first_frame as u64;
    let mut frames = if h.last_frame >= h.first_frame {
        (h.last_frame - h.first_frame + 1) as u64
    } else {
        0
    };
    let field = |p: &str| {
        get("TRIAL", p).and_then(|p| {
            let w = p.words();
            (w.len() >= 2).then(|| w[0] as u64 + w[1] as u64 * 65536)
        })
    };
    if let (Some(s), Some(e)) = (field("ACTUAL_START_FIELD"), field("ACTUAL_END_FIELD")) {
        let header_clipped = h.last_frame == 65535 || h.last_frame < h.first_frame;
        if e >= s && (e - s + 1 > 65535 || header_clipped) {
            first_frame = s;
            frames = e - s + 1;
        }
    }

    let data_block = if h.data_block > 0 {
        h.data_block
    } else {
        get("POINT", "DATA_START")
            .and_then(|p| p.first_count())
            .unwrap_or(0) as usize
    };
    if data_block == 0 {
        return Err("header gives no data start block".into());
    }
    let data_start = (data_block - 1) * 512;
    let have = bytes.len().saturating_sub(data_start) as u128;
    let words = (points * 4 + h.analog_words) as u128 * frames as u128;
    let float_storage = match storage(scale, h.scale, words, have) {
        Storage::Agreed(float) => float,
        Storage::BySize(float, warning) => {
            warnings.push(warning);
            float
        }
    };
    let scale = if float_storage {
        -scale.abs()
    } else {
        scale.abs()
    };
    let word = if float_storage { 4 } else { 2 };
    let stride = (points * 4 + h.analog_words) * word;
    let need = words * word as u128;
    if need > have {
        if data_start >= bytes.len() && need > 0 {
            return Err(format!(
                "data block {data_block} (byte {data_start}) lies past the end of the file ({} bytes)",
                bytes.len()
            ));
        }
        let hint = if float_storage && words > 0 && (words * 2..words * 3).contains(&have) {
            " (exactly the size of int16 data: POINT:SCALE's sign may be wrong)"
        } else {
            ""
        };
        return Err(format!(
            "file is truncated or its counts are wrong: {frames} frames x ({points} points x 4 + \
             {} analog) x {word} bytes = {need} bytes of data, but only {have} bytes follow \
             block {data_block}{hint}",
            h.analog_words
        ));
    }
    if stride == 0 && frames > 1 << 20 {
        return Err(format!(
            "absurd frame count {frames} for a file without point or analog data"
        ));
    }
    let frames = frames as usize;

    // Labels: POINT:LABELS, LABELS2, LABELS3, ... concatenated, first `points`.
    let mut raw_labels: Vec<String> = Vec::with_capacity(points);
    let mut bad_utf8 = 0;
    let mut k = 1;
    while raw_labels.len() < points {
        let pname = if k == 1 {
            "LABELS".to_string()
        } else {
            format!("LABELS{k}")
        };
        let Some(p) = get("POINT", &pname) else { break };
        for b in p.strings_raw() {
            if raw_labels.len() == points {
                break;
            }
            let (s, bad) = decode_label(b);
            if bad {
                bad_utf8 += 1;
            }
            raw_labels.push(s);
        }
        k += 1;
    }
    if bad_utf8 > 0 {
        warnings.push(format!(
            "{bad_utf8} point label(s) are not valid UTF-8; decoded with replacement characters"
        ));
    }
    if raw_labels.len() < points {
        warnings.push(format!(
            "POINT:LABELS has {} labels for {points} points",
            raw_labels.len()
        ));
        raw_labels.resize(points, String::new());
    }
    let kinds = point_kinds(&parameters, &raw_labels, &mut warnings);
    let labels = super::unique_labels(raw_labels, &mut warnings);

    let units = match get("POINT", "UNITS").and_then(|p| p.strings().into_iter().next()) {
        Some(u) => Units::parse(&u).unwrap_or_else(|| {
            warnings.push(format!("POINT:UNITS {u:?} not recognised; assumed mm"));
            Units::Millimetres
        }),
        None => {
            warnings.push("no POINT:UNITS; assumed mm".into());
            Units::Millimetres
        }
    };

    let rate = frame_rate(
        get("POINT", "RATE").and_then(|p| p.first_float()),
        h.rate as f64,
        &mut warnings,
    )?;

    // With zero frames the data pointer may point anywhere.
    let decoded = points::decode(
        bytes.get(data_start..).unwrap_or(&[]),
        points::Layout {
            proc,
            float_storage,
            scale,
            frames,
            points,
            stride,
        },
    );
    if decoded.non_finite > 0 {
        warnings.push(format!(
            "{} samples had non-finite coordinates; treated as missing",
            decoded.non_finite
        ));
    }
    let positions = Positions::new(frames, points, decoded.positions)
        .map_err(|e| format!("internal: decoded positions rejected: {e}"))?;

    let events = read_events(&parameters, &mut warnings);

    let mut capture = Capture {
        labels,
        positions,
        kinds,
        rate,
        units,
        first_frame: first_frame as i64,
        residuals: Some(decoded.residuals),
        camera_masks: Some(decoded.camera_masks),
        events,
        warnings,
        source: name.to_string(),
        subject: subject_measurements(&parameters),
    };
    capture.drop_implausible();
    capture.flag_segment_axes();
    Ok(C3dFile {
        capture,
        parameters,
        processor: proc,
        float_storage,
        scale,
        analog_words_per_frame: h.analog_words,
    })
}

/// POINT:SCALE when the file has it, else the header's scale word.
fn point_scale(param: Option<f64>, header: f32) -> f64 {
    param.unwrap_or(header as f64)
}

/// How the point storage (float32 or scaled int16) was decided.
enum Storage {
    /// POINT:SCALE and the header agree (or only one is there): float when
    /// negative.
    Agreed(bool),
    /// They disagree in sign; the data size decided (with a warning).
    BySize(bool, String),
}

/// Point storage from the sign of the scale, checked against the size of
/// the data section: float data takes 4 bytes a word, int16 data 2. In
/// every shared file the section is within 0.5 % of one of the two (int16
/// files hold 1.002× their int16 size, float files 2.0–2.005×).
/// - POINT:SCALE and the header scale disagree in sign (one was flipped):
///   the sign is not trusted; a section with room for `words` float32
///   words is float (int16 would leave half of it unread), else int16.
/// - Both say int16, but the section holds 4 to 6 bytes a word: that is
///   float data (read as int16 every coordinate would be noise); read as
///   float, with a warning.
///
/// Both saying float with room only for int16 is left to the caller's
/// truncation check (a cut float file must not be decoded as int16).
fn storage(param: f64, header: f32, words: u128, have: u128) -> Storage {
    let header = header as f64;
    let disagree = header.is_finite() && header != 0.0 && (param < 0.0) != (header < 0.0);
    if disagree {
        let float = words * 4 <= have;
        return Storage::BySize(
            float,
            format!(
                "POINT:SCALE {param} and the header scale {header} disagree in sign; the data \
                 section ({have} bytes for {words} words) holds {}, read as such",
                if float { "float32 data" } else { "int16 data" }
            ),
        );
    }
    if param > 0.0 && words > 0 && (words * 4..words * 6).contains(&have) {
        return Storage::BySize(
            true,
            format!(
                "POINT:SCALE {param} says int16 storage but the data section ({have} bytes for \
                 {words} words) holds float32 data; read as float (the scale's sign is wrong)"
            ),
        );
    }
    Storage::Agreed(param < 0.0)
}

/// The frame rate: POINT:RATE when it is plausible (`check_rate`), else the
/// header's rate with a warning; an error when neither is.
fn frame_rate(
    param: Option<f64>,
    header: f64,
    warnings: &mut Vec<String>,
) -> std::result::Result<f64, String> {
    match param {
        Some(r) if check_rate(r).is_ok() => Ok(r),
        Some(r) => {
            let h = check_rate(header)
                .map_err(|m| format!("POINT:RATE {r} and the header rate: {m}"))?;
            warnings.push(format!(
                "POINT:RATE {r} is not a plausible frame rate; used the header rate {h} Hz"
            ));
            Ok(h)
        }
        None => check_rate(header).map_err(|m| format!("header rate (no POINT:RATE): {m}")),
    }
}

/// The standard POINT parameters listing model outputs by label (read also
/// when TYPE_GROUPS does not name them); each one's kind is `kind_of_type`
/// of its name.
const STANDARD_TYPE_GROUPS: [&str; 7] = [
    "ANGLES",
    "FORCES",
    "MOMENTS",
    "POWERS",
    "SCALARS",
    "REACTIONS",
    "MODELED_MARKERS",
];

/// Kind of a type named in POINT:TYPE_GROUPS ("ANGLE", "MODELED_MARKER",
/// ...; singular or plural).
fn kind_of_type(name: &str) -> Option<PointKind> {
    let n = name.trim().to_ascii_uppercase();
    let n = n.strip_suffix('S').unwrap_or(&n);
    Some(match n {
        "ANGLE" => PointKind::Angle,
        "FORCE" => PointKind::Force,
        "MOMENT" => PointKind::Moment,
        "POWER" => PointKind::Power,
        "SCALAR" => PointKind::Scalar,
        "REACTION" => PointKind::Reaction,
        "MODELED_MARKER" | "MODELLED_MARKER" => PointKind::Modeled,
        _ => return None,
    })
}

/// What each point holds (see `PointKind`): the labels listed in the POINT
/// parameters named by POINT:TYPE_GROUPS (pairs of parameter name and type
/// name, as Vicon Nexus writes them) or, without it, the standard ones;
/// each parameter continued in NAME2, NAME3, ... like LABELS. Labels are
/// matched as stored (trimmed, before duplicates are renamed).
fn point_kinds(params: &Parameters, raw: &[String], warnings: &mut Vec<String>) -> Vec<PointKind> {
    let mut groups: Vec<(String, PointKind)> = Vec::new();
    if let Some(p) = params.get("POINT", "TYPE_GROUPS") {
        let names = p.strings();
        for pair in names.chunks(2) {
            let param = pair[0].trim().to_ascii_uppercase();
            let kind = pair
                .get(1)
                .and_then(|t| kind_of_type(t))
                .or_else(|| kind_of_type(&param));
            match kind {
                Some(k) if !param.is_empty() => groups.push((param, k)),
                _ => warnings.push(format!(
                    "POINT:TYPE_GROUPS names an unknown point type {pair:?}; its points are read as markers"
                )),
            }
        }
    }
    for param in STANDARD_TYPE_GROUPS {
        if let (false, Some(kind)) = (groups.iter().any(|(g, _)| g == param), kind_of_type(param)) {
            groups.push((param.to_string(), kind));
        }
    }
    let mut kind_of: HashMap<String, PointKind> = HashMap::new();
    for (param, kind) in &groups {
        for k in 1.. {
            let name = if k == 1 {
                param.clone()
            } else {
                format!("{param}{k}")
            };
            let Some(p) = params.get("POINT", &name) else {
                break;
            };
            for label in p.strings().into_iter().filter(|l| !l.is_empty()) {
                kind_of.entry(label).or_insert(*kind);
            }
        }
    }
    raw.iter()
        .map(|l| {
            if l.is_empty() {
                PointKind::Marker
            } else {
                kind_of.get(l).copied().unwrap_or(PointKind::Marker)
            }
        })
        .collect()
}

/// The subject's measurements (`Capture::subject`): every PROCESSING
/// parameter holding one finite number (Vicon Nexus writes the Plug-in
/// Gait / CGM subject parameters there: `Bodymass`, `Height`,
/// `LKneeWidth`, ...; the Vicon CGM sample stores 69 such values).
fn subject_measurements(parameters: &Parameters) -> Vec<(String, f64)> {
    let Some(group) = parameters.group("PROCESSING") else {
        return Vec::new();
    };
    group
        .params
        .iter()
        .filter(|p| !matches!(p.data, ParamData::Char(_)) && p.len() == 1)
        .filter_map(|p| {
            let v = p.first_float()?;
            v.is_finite().then(|| (p.name.clone(), v))
        })
        .collect()
}

/// EVENT:LABELS / CONTEXTS / TIMES (minutes, seconds pairs), first
/// EVENT:USED of them.
fn read_events(params: &Parameters, warnings: &mut Vec<String>) -> Vec<Event> {
    let Some(times) = params.get("EVENT", "TIMES") else {
        return Vec::new();
    };
    let t = times.floats();
    let labels = params
        .get("EVENT", "LABELS")
        .map(|p| p.strings())
        .unwrap_or_default();
    let contexts = params
        .get("EVENT", "CONTEXTS")
        .map(|p| p.strings())
        .unwrap_or_default();
    let available = t.len() / 2;
    let used = params
        .get("EVENT", "USED")
        .and_then(|p| p.first_count())
        .map(|u| u as usize)
        .unwrap_or(available);
    if used > available {
        warnings.push(format!(
            "EVENT:USED is {used} but EVENT:TIMES holds {available} times; read {available}"
        ));
    }
    (0..used.min(available))
        .map(|i| Event {
            label: labels.get(i).cloned().unwrap_or_default(),
            context: contexts.get(i).cloned().unwrap_or_default(),
            time: t[2 * i] * 60.0 + t[2 * i + 1],
        })
        .collect()
}
