//! `cargo +nightly fuzz run trc fuzz/corpus/trc`: any bytes must give Ok or
//! a format error, never a panic, an abort or a huge allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    match quadrig::io::trc::from_bytes(data, "fuzz.trc") {
        Ok(c) => assert_eq!(c.labels.len(), c.markers()),
        Err(quadrig::Error::Format { .. }) => {}
        Err(e) => panic!("unexpected error kind: {e}"),
    }
});
