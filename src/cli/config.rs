//! `linemap config`: the full default configuration.

use crate::config::Config;
use crate::error::{Error, Result};

/// Prints the default configuration as JSON.
pub(super) fn run() -> Result<()> {
    let text = serde_json::to_string_pretty(&Config::default())
        .map_err(|e| Error::Config(e.to_string()))?;
    say!("{text}");
    Ok(())
}
