//! Hostile input for the readers, the synthetic generators and the file
//! writer (issue 13): each case builds its bad input here (from the real
//! files in tests/data where useful) and asserts the clean error naming
//! what is wrong, or the correct result. Table-driven; no timings. Reads
//! that could hang (FIFOs) run on a thread with a timeout.

use quadrig::capture::{Capture, MAX_COORDINATE_MM, MAX_RATE_HZ, MIN_RATE_HZ};
#[path = "common/demo_rig.rs"]
mod demo_rig;
use demo_rig::demo_rig;
use quadrig::export::gltf::{write as write_gltf, GltfOptions};
use quadrig::io::{self, c3d, trc};
use quadrig::synth::chain::{synthetic_chain, ChainKind, ChainOptions};
use quadrig::synth::cube::{try_synthetic_cube, CubeOptions, CUBE_POINTS};
use quadrig::synth::MAX_SYNTHETIC_SAMPLES;
use quadrig::Error;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

fn local(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// A fresh empty folder for one test.
fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("quadrig-hostile-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The message of a format error (panics on anything else).
fn format_message(r: quadrig::Result<Capture>, case: &str) -> String {
    match r {
        Err(Error::Format { message, .. }) => message,
        Err(e) => panic!("{case}: expected a format error, got {e}"),
        Ok(c) => panic!("{case}: expected an error, got {} frames", c.frames()),
    }
}

// ---------------------------------------------------------------- C3D ---

/// Offset of the data of parameter GROUP:NAME (after its type, dimensions
/// and dimension bytes) in a C3D file, walking the parameter records.
fn param_data(b: &[u8], group: &str, name: &str) -> usize {
    let start = (b[0] as usize - 1) * 512;
    let mips = b[start + 3] == 86;
    let i16_at = |i: usize| {
        if mips {
            i16::from_be_bytes([b[i], b[i + 1]])
        } else {
            i16::from_le_bytes([b[i], b[i + 1]])
        }
    };
    let (mut pos, mut gid) = (start + 4, None);
    let mut params = Vec::new();
    loop {
        let n = (b[pos] as i8).unsigned_abs() as usize;
        let id = b[pos + 1] as i8;
        if n == 0 || id == 0 {
            break;
        }
        let label = String::from_utf8_lossy(&b[pos + 2..pos + 2 + n]).to_string();
        let next = i16_at(pos + 2 + n);
        let body = pos + 4 + n;
        if id < 0 && label == group {
            gid = Some(-id);
        } else if id > 0 && label == name {
            params.push((id, body + 2 + b[body + 1] as usize));
        }
        if next <= 0 {
            break;
        }
        pos = pos + 2 + n + next as usize;
    }
    let gid = gid.unwrap_or_else(|| panic!("no group {group}"));
    params
        .into_iter()
        .find(|(id, _)| *id == gid)
        .unwrap_or_else(|| panic!("no parameter {group}:{name}"))
        .1
}

/// Write a float in the file's processor format (Intel or MIPS only).
fn put_f32(b: &mut [u8], at: usize, v: f32) {
    let start = (b[0] as usize - 1) * 512;
    let bytes = match b[start + 3] {
        84 => v.to_le_bytes(),
        86 => v.to_be_bytes(),
        p => panic!("test writes floats for Intel or MIPS files, not processor {p}"),
    };
    b[at..at + 4].copy_from_slice(&bytes);
}

fn put_u16(b: &mut [u8], word: usize, v: u16) {
    let start = (b[0] as usize - 1) * 512;
    let bytes = if b[start + 3] == 86 {
        v.to_be_bytes()
    } else {
        v.to_le_bytes()
    };
    b[2 * word..2 * word + 2].copy_from_slice(&bytes);
}

const INT_FILE: &str = "c3dorg_eb015pi_intel_int.c3d";
const FLOAT_FILE: &str = "c3dorg_sample02_sgi_real_mips_float.c3d";
const INTEL_FLOAT_FILE: &str = "qtm_walking_hybrid_1_1.c3d";

type Mutation = fn(&mut Vec<u8>);

#[test]
fn corrupt_c3d_headers_and_parameters_give_clean_errors() {
    let cases: &[(&str, &str, Mutation, &str)] = &[
        ("empty", INT_FILE, |b| b.clear(), "file is empty"),
        (
            "shorter than a header",
            INT_FILE,
            |b| b.truncate(511),
            "511 bytes, shorter than the 512-byte C3D header",
        ),
        (
            "cut inside the data",
            INT_FILE,
            |b| b.truncate(b.len() - 700),
            "file is truncated or its counts are wrong",
        ),
        (
            "cut inside the parameters",
            INT_FILE,
            |b| b.truncate(512 + 300),
            "lies past the end of the file",
        ),
        ("wrong key byte", INT_FILE, |b| b[1] = 0x00, "expected 0x50"),
        (
            "parameter block 0",
            INT_FILE,
            |b| b[0] = 0,
            "parameter block 0",
        ),
        (
            "parameter block past the end",
            INT_FILE,
            |b| {
                b.truncate(100 * 512);
                b[0] = 255;
            },
            "parameter block 255 (byte 130048) lies past the end of the file (51200 bytes)",
        ),
        (
            "unknown processor",
            INT_FILE,
            |b| b[512 + 3] = 0,
            "unknown processor type 0",
        ),
        (
            "65535 points",
            INT_FILE,
            |b| put_u16(b, 1, 65535),
            "65535 points x 4",
        ),
        (
            "65535 frames",
            INT_FILE,
            |b| {
                put_u16(b, 3, 1);
                put_u16(b, 4, 65535);
            },
            "65535 frames x",
        ),
        (
            "65535 analog words",
            INT_FILE,
            |b| put_u16(b, 2, 65535),
            "65535 analog",
        ),
        (
            "data block past the end",
            INT_FILE,
            |b| put_u16(b, 8, 65000),
            "data block 65000 (byte 33279488) lies past the end",
        ),
        (
            "POINT:SCALE infinite",
            INT_FILE,
            |b| {
                let i = param_data(b, "POINT", "SCALE");
                put_f32(b, i, f32::INFINITY);
            },
            "POINT:SCALE is inf",
        ),
        (
            "POINT:SCALE zero",
            INT_FILE,
            |b| {
                let i = param_data(b, "POINT", "SCALE");
                put_f32(b, i, 0.0);
            },
            "POINT:SCALE is 0",
        ),
        (
            "POINT:SCALE NaN",
            FLOAT_FILE,
            |b| {
                let i = param_data(b, "POINT", "SCALE");
                put_f32(b, i, f32::NAN);
            },
            "POINT:SCALE is NaN",
        ),
        (
            "POINT:RATE and header rate zero",
            INT_FILE,
            |b| {
                let i = param_data(b, "POINT", "RATE");
                put_f32(b, i, 0.0);
                b[20..24].copy_from_slice(&0f32.to_le_bytes());
            },
            "POINT:RATE 0 and the header rate: frame rate 0 Hz is not plausible",
        ),
        (
            "rates 1e-30",
            INT_FILE,
            |b| {
                let i = param_data(b, "POINT", "RATE");
                put_f32(b, i, 1e-30);
                b[20..24].copy_from_slice(&1e-30f32.to_le_bytes());
            },
            "is not plausible",
        ),
        (
            "rates 1e9",
            FLOAT_FILE,
            |b| {
                let i = param_data(b, "POINT", "RATE");
                put_f32(b, i, 1e9);
                b[20..24].copy_from_slice(&1e9f32.to_be_bytes());
            },
            "frame rate 1e9 Hz is not plausible",
        ),
        (
            "rates negative",
            INTEL_FLOAT_FILE,
            |b| {
                let i = param_data(b, "POINT", "RATE");
                put_f32(b, i, -100.0);
                b[20..24].copy_from_slice(&(-100f32).to_le_bytes());
            },
            "frame rate -100 Hz is not plausible",
        ),
        (
            "rates NaN",
            INTEL_FLOAT_FILE,
            |b| {
                let i = param_data(b, "POINT", "RATE");
                put_f32(b, i, f32::NAN);
                b[20..24].copy_from_slice(&f32::NAN.to_le_bytes());
            },
            "frame rate NaN Hz is not plausible",
        ),
    ];
    for (case, file, mutate, words) in cases {
        let mut b = std::fs::read(local(file)).unwrap();
        mutate(&mut b);
        let m = format_message(c3d::from_bytes(&b, "bad.c3d"), case);
        assert!(m.contains(words), "{case}: {m:?} lacks {words:?}");
    }
}

/// The positions as bits, so NaN == NaN.
fn bits(c: &Capture) -> Vec<u64> {
    c.positions.as_slice().iter().map(|v| v.to_bits()).collect()
}

#[test]
fn flipped_point_scale_sign_is_decided_by_the_data_size() {
    for file in [INT_FILE, FLOAT_FILE, INTEL_FLOAT_FILE] {
        let good = std::fs::read(local(file)).unwrap();
        let want = c3d::file_from_bytes(&good, file).unwrap();
        let mut b = good.clone();
        let i = param_data(&b, "POINT", "SCALE");
        put_f32(&mut b, i, -(want.scale as f32));
        let got = c3d::file_from_bytes(&b, file).unwrap();
        assert_eq!(got.float_storage, want.float_storage, "{file}");
        assert_eq!(got.scale, want.scale, "{file}");
        assert_eq!(bits(&got.capture), bits(&want.capture), "{file}");
        let w = got.capture.warnings.join("\n");
        let kind = if want.float_storage {
            "holds float32 data"
        } else {
            "holds int16 data"
        };
        assert!(
            w.contains("disagree in sign") && w.contains(kind),
            "{file}: {w}"
        );
    }
}

#[test]
fn both_scale_signs_flipped_are_caught_by_the_data_size() {
    // Float data claimed as int16 by both scales: read as float, warned.
    for file in [FLOAT_FILE, INTEL_FLOAT_FILE] {
        let good = std::fs::read(local(file)).unwrap();
        let want = c3d::file_from_bytes(&good, file).unwrap();
        let mut b = good.clone();
        let i = param_data(&b, "POINT", "SCALE");
        put_f32(&mut b, i, -(want.scale as f32));
        put_f32(&mut b, 12, -(want.scale as f32));
        let got = c3d::file_from_bytes(&b, file).unwrap();
        assert!(got.float_storage, "{file}");
        assert_eq!(bits(&got.capture), bits(&want.capture), "{file}");
        let w = got.capture.warnings.join("\n");
        assert!(
            w.contains("says int16 storage but the data section"),
            "{file}: {w}"
        );
    }
    // Int16 data claimed as float by both: too short for float, an error
    // that says why (never decoded as the wrong type).
    let mut b = std::fs::read(local(INT_FILE)).unwrap();
    let i = param_data(&b, "POINT", "SCALE");
    let s = f32::from_le_bytes(b[i..i + 4].try_into().unwrap());
    put_f32(&mut b, i, -s);
    put_f32(&mut b, 12, -s);
    let m = format_message(c3d::from_bytes(&b, "x.c3d"), "both negative");
    assert!(
        m.contains("truncated") && m.contains("exactly the size of int16 data"),
        "{m}"
    );
    // A float file cut in half is reported as cut, not read as int16.
    let good = std::fs::read(local(INTEL_FLOAT_FILE)).unwrap();
    let m = format_message(
        c3d::from_bytes(&good[..good.len() * 6 / 10], "x.c3d"),
        "cut",
    );
    assert!(m.contains("truncated"), "{m}");
}

#[test]
fn implausible_point_rate_falls_back_to_a_plausible_header_rate() {
    for bad in [0.0f32, 1e-30, 1e9, f32::INFINITY] {
        let mut b = std::fs::read(local(INTEL_FLOAT_FILE)).unwrap();
        let want = c3d::from_bytes(&b, "x.c3d").unwrap();
        let i = param_data(&b, "POINT", "RATE");
        put_f32(&mut b, i, bad);
        let c = c3d::from_bytes(&b, "x.c3d").unwrap();
        assert_eq!(c.rate, want.rate, "POINT:RATE {bad}");
        let w = c.warnings.join("\n");
        assert!(w.contains("used the header rate"), "{bad}: {w}");
    }
}

#[test]
fn absurd_int16_scale_marks_every_sample_missing() {
    let mut b = std::fs::read(local(INT_FILE)).unwrap();
    let i = param_data(&b, "POINT", "SCALE");
    put_f32(&mut b, i, 1e30);
    b[12..16].copy_from_slice(&1e30f32.to_le_bytes());
    let c = c3d::from_bytes(&b, "x.c3d").unwrap();
    assert!(c.positions.as_slice().iter().all(|v| v.is_nan()));
    let w = c.warnings.join("\n");
    assert!(w.contains("mm from the origin"), "{w}");
    assert!(c.residuals.unwrap().iter().all(|r| r.is_nan()));
}

#[test]
fn huge_and_non_finite_float_coordinates_are_missing_and_named() {
    let good = std::fs::read(local(INTEL_FLOAT_FILE)).unwrap();
    let want = c3d::file_from_bytes(&good, "x.c3d").unwrap();
    let (f, p) = (0..want.capture.frames())
        .flat_map(|f| (0..want.capture.markers()).map(move |p| (f, p)))
        .find(|&(f, p)| want.capture.positions.get(f, p).is_some())
        .unwrap();
    let data = (u16::from_le_bytes([good[16], good[17]]) as usize - 1) * 512;
    let stride = (want.capture.markers() * 4 + want.analog_words_per_frame) * 4;
    for (v, words) in [
        (1e30f32, "mm from the origin"),
        (-3e7, "mm from the origin"),
        (f32::INFINITY, "non-finite"),
        (f32::NAN, "non-finite"),
    ] {
        let mut b = good.clone();
        put_f32(&mut b, data + f * stride + 16 * p + 4, v);
        let c = c3d::from_bytes(&b, "x.c3d").unwrap();
        assert!(c.positions.get(f, p).is_none(), "{v}");
        let w = c.warnings.join("\n");
        assert!(w.contains(words), "{v}: {w}");
        if words.contains("origin") {
            let label = &c.labels[p];
            let frame = c.first_frame + f as i64;
            assert!(w.contains(&format!("{label} from frame {frame}")), "{w}");
        }
        // Every other sample as before.
        let (mut a, mut z) = (bits(&c), bits(&want.capture));
        a.drain(3 * (f * c.markers() + p)..3 * (f * c.markers() + p) + 3);
        z.drain(3 * (f * c.markers() + p)..3 * (f * c.markers() + p) + 3);
        assert_eq!(a, z, "{v}");
    }
}

// ---------------------------------------------------- non-regular files ---

/// `io::read` on a thread: a hang (FIFO opened for reading) fails the
/// test after 10 s instead of blocking the suite.
fn read_with_timeout(path: &Path) -> quadrig::Result<Capture> {
    let (tx, rx) = mpsc::channel();
    let p = path.to_path_buf();
    std::thread::spawn(move || {
        let _ = tx.send(io::read(&p));
    });
    rx.recv_timeout(Duration::from_secs(10))
        .unwrap_or_else(|_| panic!("reading {} hung", path.display()))
}

#[cfg(unix)]
#[test]
fn non_regular_files_are_refused_before_reading() {
    let d = scratch("special");
    let make_fifo = |name: &str| {
        let p = d.join(name);
        let ok = std::process::Command::new("mkfifo")
            .arg(&p)
            .status()
            .unwrap()
            .success();
        assert!(ok, "mkfifo {name}");
        p
    };
    let link = |name: &str, to: &Path| {
        let p = d.join(name);
        std::os::unix::fs::symlink(to, &p).unwrap();
        p
    };
    let cases: Vec<(PathBuf, &str)> = vec![
        (
            make_fifo("pipe.trc"),
            "is a FIFO (named pipe), not a capture file",
        ),
        (
            make_fifo("pipe.c3d"),
            "is a FIFO (named pipe), not a capture file",
        ),
        (link("zero.c3d", Path::new("/dev/zero")), "is a device"),
        (link("zero.trc", Path::new("/dev/zero")), "is a device"),
        (link("null.trc", Path::new("/dev/null")), "is a device"),
        (
            {
                let p = d.join("folder.c3d");
                std::fs::create_dir(&p).unwrap();
                p
            },
            "is a directory",
        ),
        (
            {
                let p = d.join("pipe_link.trc");
                std::os::unix::fs::symlink(d.join("pipe.trc"), &p).unwrap();
                p
            },
            "is a FIFO",
        ),
    ];
    for (path, words) in cases {
        match read_with_timeout(&path) {
            Err(Error::Format { path: p, message }) => {
                assert_eq!(p, path);
                assert!(message.contains(words), "{}: {message}", path.display());
            }
            other => panic!("{}: expected a format error, got {other:?}", path.display()),
        }
    }
    // A dangling link and a missing file: I/O errors naming the path.
    let dangling = link("gone.c3d", &d.join("nothing-here.c3d"));
    let e = read_with_timeout(&dangling).unwrap_err();
    assert!(
        matches!(e, Error::Io { .. }) && e.to_string().contains("gone.c3d"),
        "{e}"
    );
    // A link to a regular file reads as the file does.
    let good = link("good.c3d", &local(INT_FILE));
    let c = read_with_timeout(&good).unwrap();
    let want = c3d::read(local(INT_FILE)).unwrap();
    assert_eq!(bits(&c), bits(&want));
    // Big sparse files: refused from their first bytes or their size,
    // never read whole.
    for (name, len, words) in [
        ("sparse.c3d", 3u64 << 30, "not a C3D file: byte 2 is 0x00"),
        (
            "sparse.trc",
            3 << 30,
            "not a TRC file: line 1 should start with PathFileType",
        ),
        (
            "huge.c3d",
            5 << 30,
            "is 5368709120 bytes, more than the 4294967296-byte limit",
        ),
    ] {
        let p = d.join(name);
        std::fs::File::create(&p).unwrap().set_len(len).unwrap();
        let m = format_message(read_with_timeout(&p), name);
        assert!(m.contains(words), "{name}: {m}");
        std::fs::remove_file(&p).unwrap();
    }
    // Empty regular files.
    for name in ["empty.c3d", "empty.trc"] {
        let p = d.join(name);
        std::fs::write(&p, b"").unwrap();
        let m = format_message(read_with_timeout(&p), name);
        assert_eq!(m, "file is empty");
    }
    std::fs::remove_dir_all(&d).unwrap();
}

// ---------------------------------------------------------------- TRC ---

/// A 3-marker TRC text (A, B, C) with header `values` (DataRate
/// CameraRate NumFrames NumMarkers Units) and the given rows.
fn trc_with(values: &str, rows: &str) -> String {
    format!(
        "PathFileType\t4\t(X/Y/Z)\tt.trc\n\
         DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n\
         {values}\n\
         Frame#\tTime\tA\t\t\tB\t\t\tC\t\t\n\
         \t\tX1\tY1\tZ1\tX2\tY2\tZ2\tX3\tY3\tZ3\n\n{rows}"
    )
}

const VALUES: &str = "100\t100\t3\t3\tmm";

/// Row `frame` with the nine coordinates 10 f + 1 ..= 10 f + 9.
fn row(frame: i64) -> String {
    let v: Vec<String> = (1..=9).map(|k| (10 * frame + k).to_string()).collect();
    format!("{frame}\t{}\t{}\n", frame as f64 / 100.0, v.join("\t"))
}

fn rows(frames: &[i64]) -> String {
    frames.iter().map(|&f| row(f)).collect()
}

fn trc(text: &str) -> quadrig::Result<Capture> {
    trc::from_bytes(text.as_bytes(), "t.trc")
}

/// Rows start at line 7 (blank line 6 after the X1 Y1 Z1 row).
#[test]
fn trc_rows_that_do_not_match_the_header_are_errors_naming_the_line() {
    let good = rows(&[1, 2, 3]);
    let cut_middle = good.replace("24\t25\t26\t", ""); // frame 2 loses B
    let cut_end = good.replace("\t37\t38\t39", ""); // frame 3 loses C
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "marker missing in the middle",
            cut_middle,
            "line 8: row has 8 fields, fewer than the 11",
        ),
        (
            "marker missing at the end",
            cut_end,
            "line 9: row has 8 fields, fewer than the 11",
        ),
        (
            "one coordinate missing",
            good.replace("\t15\t", "\t"),
            "line 7: row has 10 fields, fewer",
        ),
        (
            "extra column",
            good.replace("29\n", "29\t99\n"),
            "line 8: row has 12 fields, more than the 11",
        ),
        (
            "space separated and short",
            "1 0 1 2 3 4 5 6\n".to_string(),
            "line 7: row has 8 fields, fewer",
        ),
        (
            "non-numeric coordinate",
            good.replace("\t25\t", "\tabc\t"),
            "line 8: value \"abc\" for marker B is not a number",
        ),
        (
            "non-numeric frame",
            good.replace("3\t0.03", "x3\t0.03"),
            "line 9: frame number \"x3\" is not a whole number",
        ),
        (
            "fractional frame",
            good.replace("2\t0.02", "2.5\t0.02"),
            "line 8: frame number \"2.5\" is not a whole number",
        ),
        (
            "non-numeric time",
            good.replace("2\t0.02", "2\tnoon"),
            "line 8: time \"noon\" is not a number",
        ),
        (
            "hex coordinate",
            good.replace("\t11\t", "\t0x1f\t"),
            "line 7: value \"0x1f\" for marker A is not a number",
        ),
    ];
    for (case, body, words) in cases {
        let m = format_message(trc(&trc_with(VALUES, &body)), case);
        assert!(m.contains(words), "{case}: {m:?} lacks {words:?}");
    }
}

#[test]
fn trc_layout_variants_read_the_same_numbers() {
    let plain = trc_with(VALUES, &rows(&[1, 2, 3]));
    let want = trc(&plain).unwrap();
    assert_eq!((want.frames(), want.markers()), (3, 3));
    assert_eq!(want.positions.get(1, 1).unwrap().x, 24.0);
    assert!(want.warnings.is_empty(), "{:?}", want.warnings);
    let variants: Vec<(&str, String)> = vec![
        ("BOM", format!("\u{feff}{plain}")),
        ("CRLF", plain.replace('\n', "\r\n")),
        (
            "BOM and CRLF",
            format!("\u{feff}{}", plain.replace('\n', "\r\n")),
        ),
        ("trailing tabs", plain.replace("9\n", "9\t\t\n")),
        ("blanks, not tabs", {
            let body = rows(&[1, 2, 3]).replace('\t', "  ");
            trc_with(VALUES, &body)
        }),
        ("padded fields", plain.replace("\t2", "\t   2")),
        ("no trailing newline", plain.trim_end().to_string()),
    ];
    for (case, text) in variants {
        let c = trc(&text).unwrap_or_else(|e| panic!("{case}: {e}"));
        assert_eq!(bits(&c), bits(&want), "{case}");
        assert_eq!(c.labels, want.labels, "{case}");
        assert!(c.warnings.is_empty(), "{case}: {:?}", c.warnings);
    }
    // UTF-16 with a byte order mark (Windows "Unicode" text), both orders.
    for be in [false, true] {
        let mut b: Vec<u8> = if be {
            vec![0xfe, 0xff]
        } else {
            vec![0xff, 0xfe]
        };
        for u in plain.encode_utf16() {
            b.extend(if be { u.to_be_bytes() } else { u.to_le_bytes() });
        }
        let c = trc::from_bytes(&b, "t.trc").unwrap();
        assert_eq!(bits(&c), bits(&want), "UTF-16 be={be}");
        assert!(c.warnings.is_empty(), "{:?}", c.warnings);
        // An odd byte after the last line: a row that is not a row.
        b.push(b'x');
        let m = format_message(trc::from_bytes(&b, "t.trc"), "odd byte");
        assert!(m.starts_with("line 10: frame number \"\u{fffd}\""), "{m}");
    }
}

#[test]
fn trc_frame_numbers_that_do_not_count_up_are_warned() {
    let cases: &[(&str, &[i64], &str)] = &[
        (
            "shuffled",
            &[1, 3, 2],
            "in 2 rows (first at line 8: frame 3 after 1",
        ),
        (
            "repeated",
            &[1, 2, 2],
            "in 1 rows (first at line 9: frame 2 after 2",
        ),
        (
            "skipped",
            &[1, 2, 5],
            "in 1 rows (first at line 9: frame 5 after 2",
        ),
        (
            "backwards",
            &[3, 2, 1],
            "in 2 rows (first at line 8: frame 2 after 3",
        ),
    ];
    for (case, frames, words) in cases {
        let c = trc(&trc_with(VALUES, &rows(frames))).unwrap();
        assert_eq!(c.frames(), 3, "{case}");
        assert_eq!(c.first_frame, frames[0], "{case}");
        // Rows kept in file order.
        let x: Vec<f64> = (0..3).map(|f| c.positions.get(f, 0).unwrap().x).collect();
        let want: Vec<f64> = frames.iter().map(|&f| (10 * f + 1) as f64).collect();
        assert_eq!(x, want, "{case}");
        let w = c.warnings.join("\n");
        assert!(w.contains(words), "{case}: {w}");
    }
    let c = trc(&trc_with(VALUES, &rows(&[7, 8, 9]))).unwrap();
    assert!(c.warnings.is_empty(), "{:?}", c.warnings);
    assert_eq!(c.first_frame, 7);
}

#[test]
fn trc_time_column_that_disagrees_is_warned() {
    let good = rows(&[1, 2, 3, 4]);
    let cases: &[(&str, String, &str)] = &[
        (
            "time goes back",
            good.replace("3\t0.03\t", "3\t0.005\t"),
            "the Time column does not increase in 1 rows (first at line 9: 0.005 s after 0.02 s)",
        ),
        (
            "time repeats",
            good.replace("3\t0.03\t", "3\t0.02\t"),
            "does not increase in 1 rows (first at line 9",
        ),
        (
            "rate disagrees with time",
            good.replace("\t0.0", "\t0.00"),
            "DataRate is 100 Hz but the Time column steps 0.001 s (1000.0000 Hz)",
        ),
    ];
    for (case, body, words) in cases {
        let c = trc(&trc_with("100\t100\t4\t3\tmm", body)).unwrap();
        assert_eq!(c.rate, 100.0, "{case}");
        let w = c.warnings.join("\n");
        assert!(w.contains(words), "{case}: {w}");
    }
    // Times rounded to a few digits (as in the shared files) are fine.
    let body = good.replace("0.03", "0.0301");
    assert!(trc(&trc_with("100\t100\t4\t3\tmm", &body))
        .unwrap()
        .warnings
        .is_empty());
}

#[test]
fn trc_absurd_rates_are_rejected() {
    let body = rows(&[1, 2, 3]);
    for rate in ["0", "-5", "1e-30", "1e9", "30001", "0.09"] {
        let values = format!("{rate}\t100\t3\t3\tmm");
        let m = format_message(trc(&trc_with(&values, &body)), rate);
        assert!(
            m.starts_with("line 3: DataRate: frame rate") && m.contains("is not plausible"),
            "{rate}: {m}"
        );
    }
    for rate in ["NaN", "inf", "fast"] {
        let values = format!("{rate}\t100\t3\t3\tmm");
        let m = format_message(trc(&trc_with(&values, &body)), rate);
        assert!(
            m.contains(&format!(
                "header value \"{rate}\" for DataRate is not a number"
            )),
            "{rate}: {m}"
        );
    }
    for rate in [MIN_RATE_HZ, 60.0, MAX_RATE_HZ] {
        let values = format!("{rate}\t100\t3\t3\tmm");
        assert_eq!(trc(&trc_with(&values, &body)).unwrap().rate, rate);
    }
    // CameraRate stands in when DataRate is absent, under the same rule.
    let text = |cam: &str| {
        format!(
            "PathFileType\t4\nOrigDataRate\tCameraRate\tUnits\n100\t{cam}\tmm\n\
             Frame#\tTime\tA\t\t\n\t\tX1\tY1\tZ1\n1\t0\t1\t2\t3\n"
        )
    };
    assert_eq!(trc(&text("250")).unwrap().rate, 250.0);
    let m = format_message(trc(&text("1e-30")), "CameraRate");
    assert!(m.contains("line 3: CameraRate: frame rate 1e-30"), "{m}");
    let m = format_message(trc(&text("x").replace("CameraRate", "Rate")), "none");
    // (OrigDataRate is not the data's rate.)
    assert!(m.contains("DataRate is missing"), "{m}");
}

#[test]
fn trc_huge_and_non_finite_coordinates_are_missing_with_a_warning() {
    let good = rows(&[1, 2, 3]);
    // (replacement of marker B's x in frame 2, units, missing?, warning)
    let cases: &[(&str, &str, bool, &str)] = &[
        ("1e308", "mm", true, "mm from the origin"),
        ("-1e308", "mm", true, "mm from the origin"),
        ("1.0000001e7", "mm", true, "B from frame 2"),
        ("1e7", "mm", false, ""),
        ("2e4", "m", true, "B from frame 2"),
        ("9e3", "m", false, ""),
        ("2e6", "cm", true, "mm from the origin"),
        ("inf", "mm", true, "1 coordinates are infinite"),
        ("-inf", "mm", true, "infinite"),
        ("1e309", "mm", true, "infinite"),
        ("NaN", "mm", true, "1 samples had only some coordinates"),
        ("nan", "mm", true, "only some coordinates"),
        ("", "mm", true, "only some coordinates"),
    ];
    for (v, units, missing, words) in cases {
        let body = good.replace("\t24\t", &format!("\t{v}\t"));
        let values = format!("100\t100\t3\t3\t{units}");
        let c = trc(&trc_with(&values, &body)).unwrap_or_else(|e| panic!("{v}: {e}"));
        assert_eq!(c.positions.get(1, 1).is_none(), *missing, "{v} {units}");
        assert!(c.positions.get(1, 0).is_some() && c.positions.get(1, 2).is_some());
        let w = c.warnings.join("\n");
        if words.is_empty() {
            assert!(c.warnings.is_empty(), "{v}: {w}");
        } else {
            assert!(w.contains(words), "{v}: {w}");
            assert_eq!(c.warnings.len(), 1, "one warning says why: {w}");
        }
    }
    // The bound is the documented one.
    assert_eq!(MAX_COORDINATE_MM, 1e7);
}

#[test]
fn trc_header_and_structure_damage() {
    let body = rows(&[1, 2, 3]);
    let cases: Vec<(&str, String, &str)> = vec![
        ("empty", String::new(), "file is empty"),
        ("only a BOM", "\u{feff}".into(), "file is empty"),
        (
            "blank lines",
            "\n\n  \n".into(),
            "ends before the PathFileType line",
        ),
        (
            "not TRC",
            "Hello\tworld\n".into(),
            "should start with PathFileType",
        ),
        (
            "no header keys",
            "PathFileType\t4\n".into(),
            "ends before the header keys line",
        ),
        (
            "keys without DataRate",
            "PathFileType\t4\nFoo\tBar\n1\t2\n".into(),
            "line 2 should hold the header keys",
        ),
        (
            "no values",
            "PathFileType\t4\nDataRate\tUnits\n".into(),
            "ends before the header values line",
        ),
        (
            "no marker names",
            "PathFileType\t4\nDataRate\tUnits\n100\tmm\n".into(),
            "ends before the marker names line",
        ),
        (
            "names line without Frame#",
            "PathFileType\t4\nDataRate\tUnits\n100\tmm\nA\tB\n".into(),
            "line 4 should start with Frame#",
        ),
        (
            "NumFrames not a number",
            trc_with("100\t100\tmany\t3\tmm", &body),
            "line 3: header value \"many\" for NumFrames is not a number",
        ),
        (
            "NumMarkers negative",
            trc_with("100\t100\t3\t-3\tmm", &body),
            "header value \"-3\" for NumMarkers is not a number",
        ),
        (
            "unknown units",
            trc_with("100\t100\t3\t3\tparsecs", &body),
            "Units \"parsecs\" not recognised",
        ),
        (
            "NaN frame number in the first row",
            trc_with(VALUES, &rows(&[1, 2]).replacen("1\t", "NaN\t", 1)),
            "line 7: frame number \"NaN\" is not a whole number",
        ),
        (
            "two coordinate-name rows",
            trc_with(VALUES, &format!("X1\tY1\n{}", row(1))),
            "line 7: frame number \"X1\" is not a whole number",
        ),
        (
            "second name row inside data",
            trc_with(VALUES, &format!("{}X\tY\n{}", row(1), row(2))),
            "line 8: frame number \"X\" is not a whole number",
        ),
    ];
    for (case, text, words) in cases {
        let m = format_message(trc(&text), case);
        assert!(m.contains(words), "{case}: {m:?} lacks {words:?}");
    }
}

#[test]
fn trc_absurd_header_counts_cost_nothing() {
    let body = rows(&[1, 2, 3]);
    for (values, words) in [
        (
            "100\t100\t1000000000000000000\t3\tmm",
            "NumFrames is 1000000000000000000 but the file has 3 data rows",
        ),
        (
            "100\t100\t3\t1000000000000\tmm",
            "NumMarkers is 1000000000000 but line 4 names 3 markers",
        ),
    ] {
        let c = trc(&trc_with(values, &body)).unwrap();
        assert_eq!((c.frames(), c.markers()), (3, 3));
        let w = c.warnings.join("\n");
        assert!(w.contains(words), "{w}");
    }
    // Header only: a take of no frames.
    let c = trc(&trc_with(VALUES, "")).unwrap();
    assert_eq!((c.frames(), c.markers()), (0, 3));
    // Invalid UTF-8 in a name: replaced, warned.
    let mut b = trc_with(VALUES, &body).into_bytes();
    let i = b.windows(3).position(|w| w == b"\tB\t").unwrap();
    b[i + 1] = 0xff;
    let c = trc::from_bytes(&b, "t.trc").unwrap();
    assert!(c.labels[1].contains('\u{fffd}'));
    assert!(c.warnings.iter().any(|w| w.contains("not valid text")));
}

#[test]
fn real_trc_rows_survive_a_dropped_marker_only_as_an_error() {
    // The case on a real file: one marker's three columns removed
    // from one row in the middle.
    let text = std::fs::read_to_string(local("opensim_dataWithNaNsWithSpaces_head.trc")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let at = 20;
    let mut fields: Vec<&str> = lines[at].split('\t').collect();
    fields.drain(2 + 3 * 5..2 + 3 * 6);
    lines[at] = fields.join("\t");
    let m = format_message(trc(&lines.join("\n")), "dropped marker");
    assert!(
        m.contains(&format!(
            "line {}: row has 125 fields, fewer than the 128",
            at + 1
        )),
        "{m}"
    );
}

// ---------------------------------------------------------- synthetic ---

#[test]
fn synthetic_generators_refuse_oversized_takes() {
    let cube = |frames| {
        try_synthetic_cube(&CubeOptions {
            frames,
            ..CubeOptions::default()
        })
    };
    let cap = MAX_SYNTHETIC_SAMPLES / CUBE_POINTS;
    for frames in [10usize.pow(8), cap + 1, usize::MAX] {
        let e = cube(frames).unwrap_err();
        assert!(
            matches!(e, Error::InvalidInput(_))
                && e.to_string()
                    .contains(&format!("synthetic cube: {frames} frames"))
                && e.to_string().contains(&format!("at most {cap} frames")),
            "{e}"
        );
    }
    assert!(CubeOptions {
        frames: cap,
        ..CubeOptions::default()
    }
    .validate()
    .is_ok());
    assert!(cube(0).unwrap_err().to_string().contains("at least 1"));
    assert_eq!(cube(20).unwrap().positions.frames(), 20);
    let bad = |o: CubeOptions, words: &str| {
        let e = try_synthetic_cube(&o).unwrap_err();
        assert!(e.to_string().contains(words), "{e}");
    };
    bad(
        CubeOptions {
            deformation: f64::NAN,
            ..CubeOptions::default()
        },
        "deformation",
    );
    bad(
        CubeOptions {
            noise: -1.0,
            ..CubeOptions::default()
        },
        "noise",
    );
    bad(
        CubeOptions {
            missing: 1.0,
            ..CubeOptions::default()
        },
        "missing",
    );

    let chain = |kind, frames, markers_per_segment| {
        synthetic_chain(&ChainOptions {
            kind,
            frames,
            markers_per_segment,
            ..ChainOptions::default()
        })
    };
    for (kind, frames, per) in [
        (ChainKind::Leg, 10usize.pow(9), None),
        (ChainKind::TwoLegs, 10usize.pow(9), Some(64)),
        (ChainKind::Arm, usize::MAX, Some(3)),
    ] {
        let e = chain(kind, frames, per).unwrap_err();
        assert!(
            e.to_string()
                .contains(&format!("synthetic chain: {frames} frames")),
            "{e}"
        );
    }
    assert_eq!(
        chain(ChainKind::Leg, 50, None).unwrap().positions.frames(),
        50
    );
}

// -------------------------------------------------------------- writes ---

fn entries(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn gltf_export_replaces_whole_files_or_leaves_the_old_ones() {
    let d = scratch("gltf");
    let opts = GltfOptions::default();
    // Re-export over a valid file: the new one whole, no temp left.
    let glb = d.join("rig.glb");
    write_gltf(&demo_rig(10), &glb, &opts).unwrap();
    let small = std::fs::read(&glb).unwrap();
    write_gltf(&demo_rig(200), &glb, &opts).unwrap();
    let big = std::fs::read(&glb).unwrap();
    assert!(big.len() > small.len());
    let declared = u32::from_le_bytes(big[8..12].try_into().unwrap()) as usize;
    assert_eq!(declared, big.len(), "GLB header length");
    assert_eq!(entries(&d), ["rig.glb"]);

    // .gltf whose .bin cannot be written (a folder is in the way): error
    // naming the .bin, the earlier .gltf and .bin untouched, no temp.
    let gltf = d.join("scene.gltf");
    write_gltf(&demo_rig(10), &gltf, &opts).unwrap();
    let (old_text, old_bin) = (
        std::fs::read(&gltf).unwrap(),
        std::fs::read(d.join("scene.bin")).unwrap(),
    );
    let blocked = d.join("other.gltf");
    std::fs::create_dir(d.join("other.bin")).unwrap();
    let e = write_gltf(&demo_rig(20), &blocked, &opts).unwrap_err();
    assert!(e.to_string().contains("other.bin"), "{e}");
    assert!(!blocked.exists());
    write_gltf(&demo_rig(20), &gltf, &opts).unwrap();
    assert_ne!(std::fs::read(&gltf).unwrap(), old_text);
    assert_ne!(std::fs::read(d.join("scene.bin")).unwrap(), old_bin);
    assert_eq!(
        entries(&d),
        ["other.bin", "rig.glb", "scene.bin", "scene.gltf"]
    );

    // Target is a folder: refused, folder intact.
    let e = write_gltf(
        &demo_rig(10),
        &d.join("other.bin").join("..").join("rig.glb"),
        &opts,
    );
    assert!(e.is_ok(), "a path through .. is a normal path: {e:?}");
    let dir_glb = d.join("dir.glb");
    std::fs::create_dir(&dir_glb).unwrap();
    let e = write_gltf(&demo_rig(10), &dir_glb, &opts).unwrap_err();
    assert!(
        e.to_string().contains("dir.glb") && e.to_string().contains("directory"),
        "{e}"
    );
    assert!(dir_glb.is_dir());
    std::fs::remove_dir_all(&d).unwrap();
}
