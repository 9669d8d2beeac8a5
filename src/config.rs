//! The configuration tree: one struct per stage, every default written once, in the
//! stage's own module. A config file (JSON, or TOML by its `.toml` extension) names only
//! the keys it changes; `linemap config` prints the full default tree.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The whole configuration of a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Loading.
    pub io: crate::io::IoConfig,
    /// Occupancy grid and dynamic-beam filter.
    pub grid: crate::grid::GridConfig,
    /// Line extraction: the method and its parameters.
    pub extract: crate::extract::ExtractConfig,
    /// Merging and extending segments.
    pub merge: crate::merge::MergeConfig,
    /// The error figure.
    pub report: crate::report::ReportConfig,
    /// PNG rendering.
    pub render: crate::render::RenderConfig,
    /// Truth-based evaluation (`linemap eval`, `linemap compare`).
    pub eval: crate::eval::EvalConfig,
    /// Worker threads; 0 = one per core. Results do not depend on it.
    pub threads: usize,
}

impl Config {
    /// Reads a config file: TOML when the name ends in `.toml`, JSON otherwise. Keys not
    /// given keep their defaults; unknown keys are errors.
    pub fn from_file(path: &Path) -> Result<Config> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            action: "reading config",
            source,
            path: path.to_path_buf(),
        })?;
        let is_toml = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
        let parsed = if is_toml {
            toml::from_str(&text).map_err(|e| e.to_string())
        } else {
            serde_json::from_str(&text).map_err(|e| e.to_string())
        };
        parsed.map_err(|e| Error::Config(format!("{e}: {}", path.display())))
    }
}
