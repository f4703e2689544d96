//! Capture file readers: C3D (`c3d`) and OpenSim TRC (`trc`), both giving
//! a [`Capture`]. [`read`] picks the reader by file extension. Both read
//! through `read_bytes`, which refuses anything but a regular file (a
//! FIFO would hang the read, `/dev/zero` would fill memory) and files over
//! [`MAX_CAPTURE_BYTES`]. Everything the core writes goes through
//! [`atomic::write_atomic`].

pub mod atomic;
pub mod c3d;
pub mod trc;

use crate::capture::Capture;
use crate::error::{Error, Result};
use std::collections::HashSet;
use std::path::Path;

/// Read a capture file, choosing the format by extension (`.c3d`, `.trc`,
/// case-insensitive).
pub fn read(path: impl AsRef<Path>) -> Result<Capture> {
    let path = path.as_ref();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("c3d") => c3d::read(path),
        Some("trc") => trc::read(path),
        _ => Err(Error::format(
            path,
            "unknown capture file type (expected a .c3d or .trc extension)",
        )),
    }
}

/// Split a `Subject:Marker` label into the subject prefix and the marker
/// name. Labels without a colon have no prefix.
pub fn split_subject(label: &str) -> (Option<&str>, &str) {
    match label.split_once(':') {
        Some((subject, marker)) => (Some(subject), marker),
        None => (None, label),
    }
}

/// Largest capture file read: 4 GiB. The longest take in the shared data
/// is 59 MB; an hour of 300 float markers at 200 Hz is 3.5 GB. Bigger
/// inputs (a sparse file, a device behind a symlink) are refused before
/// anything is allocated.
pub const MAX_CAPTURE_BYTES: u64 = 4 << 30;

/// What a path that is not a regular file is, for messages.
fn kind_of(t: std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a FIFO (named pipe)";
        }
        if t.is_char_device() || t.is_block_device() {
            return "a device";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    if t.is_dir() {
        "a directory"
    } else {
        "not a regular file"
    }
}

/// Refuse a path that is not a regular file (after following symlinks) or
/// is larger than [`MAX_CAPTURE_BYTES`]; returns its length.
fn check_regular(path: &Path, meta: &std::fs::Metadata) -> Result<u64> {
    if !meta.is_file() {
        return Err(Error::format(
            path,
            format!(
                "is {}, not a capture file (only regular files are read)",
                kind_of(meta.file_type())
            ),
        ));
    }
    if meta.len() > MAX_CAPTURE_BYTES {
        return Err(Error::format(
            path,
            format!(
                "is {} bytes, more than the {MAX_CAPTURE_BYTES}-byte limit for a capture file",
                meta.len()
            ),
        ));
    }
    Ok(meta.len())
}

/// Bytes read first and shown to a reader's `sniff` check, so that a big
/// file of the wrong kind is refused before the rest is read.
const SNIFF_BYTES: u64 = 512;

/// Read a whole capture file, mapping errors onto `Error::Io` with the
/// path. The path is checked with `stat` before it is opened (opening a
/// FIFO blocks) and the opened file again with `fstat`. The first
/// [`SNIFF_BYTES`] go to `sniff` (the format's signature check; its message
/// becomes a format error) before the rest is read; at most the checked
/// length plus one byte is read, so a file that grows meanwhile is refused
/// rather than read without bound.
pub(crate) fn read_bytes(
    path: &Path,
    sniff: fn(&[u8]) -> std::result::Result<(), String>,
) -> Result<Vec<u8>> {
    use std::io::Read;
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    check_regular(path, &std::fs::metadata(path).map_err(io)?)?;
    let file = std::fs::File::open(path).map_err(io)?;
    let len = check_regular(path, &file.metadata().map_err(io)?)?;
    let mut bytes = Vec::with_capacity(len.min(SNIFF_BYTES) as usize);
    let mut file = file.take(len + 1);
    (&mut file)
        .take(SNIFF_BYTES)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    sniff(&bytes).map_err(|m| Error::format(path, m))?;
    bytes.reserve_exact((len as usize).saturating_sub(bytes.len()));
    file.read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 != len {
        return Err(Error::format(
            path,
            format!(
                "changed while being read (stat said {len} bytes, read {})",
                bytes.len()
            ),
        ));
    }
    Ok(bytes)
}

/// The file name used in messages for a capture read from memory.
pub(crate) fn source_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

/// Make labels unique and non-empty: an empty label becomes `M` and its
/// 1-based column number (`M017`), a repeated one gets `_2`, `_3`, ...
/// (`LASI_2`). Each renaming is reported in `warnings`.
pub(crate) fn unique_labels(raw: Vec<String>, warnings: &mut Vec<String>) -> Vec<String> {
    let given: HashSet<&str> = raw
        .iter()
        .map(|s| s.as_str())
        .filter(|s| !s.is_empty())
        .collect();
    let mut used: HashSet<String> = HashSet::with_capacity(raw.len());
    let mut out = Vec::with_capacity(raw.len());
    for (i, label) in raw.iter().enumerate() {
        if !label.is_empty() && !used.contains(label) {
            used.insert(label.clone());
            out.push(label.clone());
            continue;
        }
        let name = if label.is_empty() {
            let base = format!("M{:03}", i + 1);
            let mut cand = base.clone();
            let mut k = 2;
            while used.contains(&cand) || given.contains(cand.as_str()) {
                cand = format!("{base}_{k}");
                k += 1;
            }
            warnings.push(format!(
                "marker {} has an empty label; named it {cand}",
                i + 1
            ));
            cand
        } else {
            let mut k = 2;
            let mut cand = format!("{label}_{k}");
            while used.contains(&cand) || given.contains(cand.as_str()) {
                k += 1;
                cand = format!("{label}_{k}");
            }
            warnings.push(format!(
                "marker {} repeats the label {label:?}; renamed it {cand}",
                i + 1
            ));
            cand
        };
        used.insert(name.clone());
        out.push(name);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_made_unique_and_reported() {
        let mut w = Vec::new();
        let raw = ["LASI", "", "LASI", "LASI_2", "M002", ""]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let out = unique_labels(raw, &mut w);
        assert_eq!(out, ["LASI", "M002_2", "LASI_3", "LASI_2", "M002", "M006"]);
        assert_eq!(w.len(), 3, "{w:?}");
        assert!(w[1].contains("LASI_3"));
    }

    #[test]
    fn subject_prefix_split() {
        assert_eq!(split_subject("Bob:LASI"), (Some("Bob"), "LASI"));
        assert_eq!(split_subject("LASI"), (None, "LASI"));
    }

    #[test]
    fn unknown_extension_is_format_error() {
        let e = read("/nonexistent/take.xyz").unwrap_err();
        assert!(e.to_string().contains("take.xyz"), "{e}");
    }
}
