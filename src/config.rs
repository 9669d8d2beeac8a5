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

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, text: &str) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        (dir, p)
    }

    #[test]
    fn json_and_toml_override_only_what_they_name() {
        let (_d, p) = write(
            "c.json",
            r#"{"extract": {"method": "offline", "incremental": {"combine_distance_m": 0.2}}}"#,
        );
        let c = Config::from_file(&p).unwrap();
        assert_eq!(c.extract.method, crate::Method::Offline);
        assert_eq!(c.extract.incremental.combine_distance_m, 0.2);
        assert_eq!(c.merge, crate::merge::MergeConfig::default());

        let (_d, p) = write("c.toml", "threads = 1\n[merge]\nextend_m = 0.5\n");
        let c = Config::from_file(&p).unwrap();
        assert_eq!(c.threads, 1);
        assert_eq!(c.merge.extend_m, 0.5);
        assert!(c.merge.merge);
    }

    #[test]
    fn unknown_keys_are_errors_naming_the_file() {
        let (_d, p) = write("c.json", r#"{"merge": {"extend_metres": 0.5}}"#);
        let e = Config::from_file(&p).unwrap_err().to_string();
        assert!(e.contains("extend_metres") && e.contains("c.json"), "{e}");
    }

    #[test]
    fn defaults_round_trip_through_json() {
        let text = serde_json::to_string(&Config::default()).unwrap();
        let back: Config = serde_json::from_str(&text).unwrap();
        assert_eq!(back, Config::default());
    }
}
