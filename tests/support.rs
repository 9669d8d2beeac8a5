//! Shared helpers for the integration tests.

use std::path::PathBuf;

/// `../shared/data` beside the repository, where the real CARMEN logs live.
#[allow(dead_code)]
pub fn shared_data() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data")
}
