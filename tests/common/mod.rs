//! Test helper: where the shared data lives. `QUADRIG_SHARED` if set, else
//! `<crate root>/../shared`.

use std::path::PathBuf;

pub fn shared() -> PathBuf {
    if let Some(p) = std::env::var_os("QUADRIG_SHARED") {
        return PathBuf::from(p);
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared")
}

pub fn data(rel: &str) -> PathBuf {
    shared().join("data").join(rel)
}
