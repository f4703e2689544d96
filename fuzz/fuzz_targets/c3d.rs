//! `cargo +nightly fuzz run c3d fuzz/corpus/c3d`: any bytes must give Ok or
//! a format error, never a panic, an abort or a huge allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    match quadrig::io::c3d::from_bytes(data, "fuzz.c3d") {
        Ok(c) => {
            assert_eq!(c.labels.len(), c.markers());
            let n = c.frames() * c.markers();
            assert_eq!(c.residuals.as_ref().map(|r| r.len()), Some(n));
        }
        Err(quadrig::Error::Format { .. }) => {}
        Err(e) => panic!("unexpected error kind: {e}"),
    }
});
