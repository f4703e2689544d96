//! The C3D parameter section: groups of typed, dimensioned parameters,
//! kept whole so that callers can query any of them (`POINT:LABELS`,
//! `ANALOG:RATE`, vendor groups, ...).
//!
//! Layout (C3D manual ch. 3): a 4-byte section header (byte 3 = processor
//! type), then records. Each record: i8 name length (negative = locked),
//! i8 group id (negative = group, positive = parameter of that group),
//! the name, an i16 offset from itself to the next record (0 = last), then
//! for a parameter: i8 type (-1 char, 1 byte, 2 int16, 4 float), u8 number
//! of dimensions, the dimensions (u8 each), the data, and finally a u8
//! description length and the description.

use super::processor::Processor;

/// The values of one parameter, decoded with the file's processor type.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamData {
    Char(Vec<u8>),
    Byte(Vec<u8>),
    Int(Vec<i16>),
    Float(Vec<f32>),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Parameter {
    pub name: String,
    pub description: String,
    pub locked: bool,
    /// Dimensions as stored, first varying fastest (for char data the first
    /// dimension is the string length). Empty for a scalar.
    pub dims: Vec<usize>,
    pub data: ParamData,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Group {
    pub id: u8,
    pub name: String,
    pub description: String,
    pub locked: bool,
    pub params: Vec<Parameter>,
}

/// All groups of a file, in file order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Parameters {
    pub groups: Vec<Group>,
}

impl Parameters {
    /// A group by name, case-insensitive.
    pub fn group(&self, name: &str) -> Option<&Group> {
        self.groups
            .iter()
            .find(|g| g.name.eq_ignore_ascii_case(name))
    }

    /// A parameter by group and name, case-insensitive.
    pub fn get(&self, group: &str, name: &str) -> Option<&Parameter> {
        self.group(group)?
            .params
            .iter()
            .find(|p| p.name.eq_ignore_ascii_case(name))
    }
}

impl Parameter {
    /// Number of values (product of the dimensions; 1 for a scalar).
    pub fn len(&self) -> usize {
        match &self.data {
            ParamData::Char(v) | ParamData::Byte(v) => v.len(),
            ParamData::Int(v) => v.len(),
            ParamData::Float(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The values as f64 (char data: none).
    pub fn floats(&self) -> Vec<f64> {
        match &self.data {
            ParamData::Char(_) => Vec::new(),
            ParamData::Byte(v) => v.iter().map(|&x| x as f64).collect(),
            ParamData::Int(v) => v.iter().map(|&x| x as f64).collect(),
            ParamData::Float(v) => v.iter().map(|&x| x as f64).collect(),
        }
    }

    /// The first value as f64.
    pub fn first_float(&self) -> Option<f64> {
        self.floats().first().copied()
    }

    /// The values as unsigned 16-bit words (counts such as POINT:USED are
    /// int16 in the file but mean 0..65535). Floats are truncated.
    pub fn words(&self) -> Vec<u32> {
        match &self.data {
            ParamData::Char(_) => Vec::new(),
            ParamData::Byte(v) => v.iter().map(|&x| x as u32).collect(),
            ParamData::Int(v) => v.iter().map(|&x| x as u16 as u32).collect(),
            ParamData::Float(v) => v
                .iter()
                .map(|&x| {
                    if x.is_finite() && x > 0.0 {
                        x.min(u32::MAX as f32) as u32
                    } else {
                        0
                    }
                })
                .collect(),
        }
    }

    /// The first value as an unsigned count.
    pub fn first_count(&self) -> Option<u32> {
        self.words().first().copied()
    }

    /// Char data as strings: the first dimension is the string length, the
    /// others count strings. Bytes are kept raw (decode with
    /// [`decode_label`]); trailing blanks and NULs are not removed here.
    pub fn strings_raw(&self) -> Vec<&[u8]> {
        let ParamData::Char(bytes) = &self.data else {
            return Vec::new();
        };
        match self.dims.first() {
            None => vec![&bytes[..]],
            Some(&0) => Vec::new(),
            Some(&len) => bytes.chunks(len).collect(),
        }
    }

    /// Char data as trimmed strings, decoded lossily.
    pub fn strings(&self) -> Vec<String> {
        self.strings_raw()
            .into_iter()
            .map(|b| decode_label(b).0)
            .collect()
    }
}

/// Decode label bytes: lossy UTF-8, trailing/leading blanks and NULs
/// trimmed. The flag is true when the bytes were not valid UTF-8.
pub fn decode_label(bytes: &[u8]) -> (String, bool) {
    let lossy = String::from_utf8_lossy(bytes);
    let bad = matches!(lossy, std::borrow::Cow::Owned(_));
    let s = lossy
        .trim_matches(|c: char| c.is_whitespace() || c == '\0')
        .to_string();
    (s, bad)
}

/// Parse the parameter section starting at `start` (the section header).
/// Returns the processor type byte's value and the groups. Errors are plain
/// messages; the caller adds the file name.
pub fn parse(bytes: &[u8], start: usize) -> Result<(Processor, Parameters, Vec<String>), String> {
    let mut warnings = Vec::new();
    if start + 4 > bytes.len() {
        return Err(format!(
            "parameter section at byte {start} lies past the end of the file ({} bytes)",
            bytes.len()
        ));
    }
    let proc_byte = bytes[start + 3];
    let processor = Processor::from_byte(proc_byte).ok_or_else(|| {
        format!("unknown processor type {proc_byte} (expected 84 Intel, 85 DEC or 86 MIPS)")
    })?;

    // The section is byte 3's count of blocks long; records must stay
    // inside it (the last record's offset may point past it, into data).
    let nblocks = bytes[start + 2] as usize;
    let end = if nblocks > 0 {
        (start + nblocks * 512).min(bytes.len())
    } else {
        bytes.len()
    };
    let mut groups: Vec<Group> = Vec::new();
    let mut raw: Vec<RawParam> = Vec::new();
    let mut pos = start + 4;
    loop {
        match record(
            bytes,
            pos,
            end,
            processor,
            &mut groups,
            &mut raw,
            &mut warnings,
        ) {
            Ok(Some(next)) => pos = next,
            Ok(None) => break,
            Err(m) if groups.is_empty() && raw.is_empty() => return Err(m),
            Err(m) => {
                warnings.push(format!(
                    "parameter section damaged at byte {pos}: {m}; read the records before it"
                ));
                break;
            }
        }
    }
    for r in raw {
        match groups.iter_mut().find(|g| g.id == r.group) {
            Some(g) => g.params.push(r.param),
            None => {
                warnings.push(format!(
                    "C3D parameter {} belongs to undefined group id {}; kept under group \"G{}\"",
                    r.param.name, r.group, r.group
                ));
                groups.push(Group {
                    id: r.group,
                    name: format!("G{}", r.group),
                    description: String::new(),
                    locked: false,
                    params: vec![r.param],
                });
            }
        }
    }
    Ok((processor, Parameters { groups }, warnings))
}

struct RawParam {
    group: u8,
    param: Parameter,
}

// Long on purpose: one parameter record field by field as the C3D
// specification lays it out, each length checked before it is read.
/// Parse the record at `pos`; `Some(next)` is where the next one starts.
fn record(
    bytes: &[u8],
    pos: usize,
    end: usize,
    processor: Processor,
    groups: &mut Vec<Group>,
    raw: &mut Vec<RawParam>,
    warnings: &mut Vec<String>,
) -> Result<Option<usize>, String> {
    if pos + 2 > end {
        // Ran off the end without a terminating record: keep what we
        // have (some writers end the section exactly at the file end).
        return Ok(None);
    }
    let name_len_raw = bytes[pos] as i8;
    let group_id = bytes[pos + 1] as i8;
    if name_len_raw == 0 || group_id == 0 {
        return Ok(None);
    }
    let locked = name_len_raw < 0;
    let name_len = name_len_raw.unsigned_abs() as usize;
    let name_at = pos + 2;
    let off_at = name_at + name_len;
    if off_at + 2 > end {
        return Err(format!(
            "parameter record at byte {pos} is cut off by the end of the file"
        ));
    }
    let (name, bad_name) = decode_label(&bytes[name_at..off_at]);
    if bad_name {
        warnings.push(format!(
            "parameter name at byte {pos} is not valid UTF-8; read as {name:?}"
        ));
    }
    let next = processor.i16([bytes[off_at], bytes[off_at + 1]]);
    let body = off_at + 2;
    // Where this record's own content may extend to.
    let record_end = if next > 0 {
        (off_at + next as usize).min(end)
    } else {
        end
    };
    let cut = || format!("parameter {name:?} (record at byte {pos}) is cut off");
    if group_id < 0 {
        let id = group_id.unsigned_abs();
        let description = if body < record_end {
            let dl = bytes[body] as usize;
            let d = bytes
                .get(body + 1..(body + 1 + dl).min(record_end))
                .unwrap_or(&[]);
            decode_label(d).0
        } else {
            String::new()
        };
        if groups.iter().any(|g| g.id == id) {
            warnings.push(format!(
                "C3D group id {id} ({name}) is defined twice; kept the first"
            ));
        } else {
            groups.push(Group {
                id,
                name,
                description,
                locked,
                params: Vec::new(),
            });
        }
    } else {
        let mut p = body;
        let need = |p: usize, n: usize| -> Result<(), String> {
            if p + n > end {
                Err(cut())
            } else {
                Ok(())
            }
        };
        need(p, 2)?;
        let ty = bytes[p] as i8;
        let ndims = bytes[p + 1] as usize;
        p += 2;
        need(p, ndims)?;
        let dims: Vec<usize> = bytes[p..p + ndims].iter().map(|&d| d as usize).collect();
        p += ndims;
        // At most 255^7 elements in theory; the data must fit in the file.
        let count = dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
        let elem = match ty {
            -1 | 1 => 1usize,
            2 => 2,
            4 => 4,
            _ => return Err(format!("parameter {name:?} has unknown data type {ty}")),
        };
        let nbytes = count
            .and_then(|c| c.checked_mul(elem))
            .filter(|&n| p + n <= end)
            .ok_or_else(|| {
                format!(
                    "parameter {name:?} declares dimensions {dims:?} that do not fit in the file"
                )
            })?;
        let d = &bytes[p..p + nbytes];
        let data = match ty {
            -1 => ParamData::Char(d.to_vec()),
            1 => ParamData::Byte(d.to_vec()),
            2 => ParamData::Int(
                d.chunks_exact(2)
                    .map(|c| processor.i16([c[0], c[1]]))
                    .collect(),
            ),
            _ => ParamData::Float(
                d.chunks_exact(4)
                    .map(|c| processor.f32([c[0], c[1], c[2], c[3]]))
                    .collect(),
            ),
        };
        p += nbytes;
        let description = if p < record_end {
            let dl = bytes[p] as usize;
            let d = bytes
                .get(p + 1..(p + 1 + dl).min(record_end))
                .unwrap_or(&[]);
            decode_label(d).0
        } else {
            String::new()
        };
        raw.push(RawParam {
            group: group_id as u8,
            param: Parameter {
                name,
                description,
                locked,
                dims,
                data,
            },
        });
    }
    if next <= 0 {
        return Ok(None);
    }
    Ok(Some(off_at + next as usize))
}
