//! Helpers shared by the benches (included with `#[path]`, not a bench itself).

use std::path::PathBuf;

/// The fr079 log in ../shared/data, or `None` (with a message) when it is missing.
pub fn fr079() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/fr079-gfs/freiburg-079-corrected.log.gz");
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipping: {} not found", p.display());
        None
    }
}
