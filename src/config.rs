//! The configuration tree: one struct per stage, every default written once, in the
//! stage's own module. A config file (JSON, or TOML by its `.toml` extension) names only
//! the keys it changes; `linemap config` prints the full default tree.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Largest config file read, bytes (1 MiB): `linemap config` prints the full tree in a
/// few kilobytes, so this is only a bound on what `--config` may pull into memory.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// The whole configuration of a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Loading.
    pub io: crate::io::IoConfig,
    /// Registration of odometry-only logs.
    pub register: crate::register::RegisterConfig,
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
    /// Building one map as tiles (`--tile-size`).
    pub tiles: crate::tiles::TilesConfig,
    /// Worker threads; 0 = one per core. Results do not depend on it.
    pub threads: usize,
}

/// Most worker threads accepted (`threads`, `--threads`): more only cost start-up time
/// (5,000 threads took over a minute on a 41-scan log).
pub const MAX_THREADS: usize = 256;

/// Widest band a wall may have, metres (`*.band.max_m`): the merge step's histogram of
/// band spreads has a bin per 2 mm of it for every segment.
const MAX_BAND_M: f64 = 1.0;

/// Checks `v` against a range and names the key, its unit and the value in the error.
fn check(key: &str, unit: &str, v: f64, ok: bool, want: &str) -> Result<()> {
    if v.is_finite() && ok {
        Ok(())
    } else {
        Err(Error::Config(format!(
            "{key} must be {want} ({unit}), got {v}"
        )))
    }
}

impl Config {
    /// The margin around each tile, metres ([`crate::tiles::TilesConfig::margin_m`]).
    pub fn tiles_margin_m(&self) -> f64 {
        self.tiles.margin_m
    }

    /// Checks the settings of every section (the loader, the filter, the per-scan
    /// extractor, the three methods, merge, the error figure): finite numbers in their
    /// ranges, with key, unit and value in the message.
    pub fn validate(&self) -> Result<()> {
        self.tiles.validate()?;
        if self.threads > MAX_THREADS {
            return Err(Error::Config(format!(
                "threads must be 0 (one per core) to {MAX_THREADS}, got {}",
                self.threads
            )));
        }
        let io = &self.io;
        check(
            "io.sentinel_margin_m",
            "m",
            io.sentinel_margin_m,
            io.sentinel_margin_m >= 0.0,
            ">= 0",
        )?;
        check(
            "io.sentinel_min_share",
            "share",
            io.sentinel_min_share,
            (0.0..=1.0).contains(&io.sentinel_min_share),
            "from 0 to 1",
        )?;
        if let Some(r) = io.max_range_m {
            check("io.max_range_m", "m", r, r > 0.0, "> 0")?;
        }
        if io.max_beams_per_scan == 0 || io.max_input_bytes == 0 {
            return Err(Error::Config(format!(
                "io.max_beams_per_scan ({}) and io.max_input_bytes ({}) must be at least 1",
                io.max_beams_per_scan, io.max_input_bytes
            )));
        }
        for (key, v) in [
            ("io.fixed_frame", &io.fixed_frame),
            ("io.base_frame", &io.base_frame),
        ] {
            if v.trim_start_matches('/').is_empty() {
                return Err(Error::Config(format!("{key} must name a frame, got '{v}'")));
            }
        }
        for (key, v) in [("io.start", &io.start), ("io.end", &io.end)] {
            if let Some(v) = v {
                crate::io::window::TimeMark::parse(v)
                    .map_err(|e| Error::Config(format!("{key}: {e}")))?;
            }
        }
        // The filter, offline and EM sections, whether this run uses them or not: a
        // batch of runs fails on its first build, not on the one that switches method.
        self.grid.validate()?;
        self.register.validate()?;
        self.extract.offline.validate()?;
        self.extract.em.validate()?;
        self.render.validate()?;
        self.eval.validate()?;
        let inc = &self.extract.incremental;
        if let Some(name) = &inc.scan_extractor
            && crate::scan_lines::by_name(name).is_none()
        {
            return Err(Error::Config(format!(
                "extract.incremental.scan_extractor must be one of {}, got '{name}'",
                crate::scan_lines::names().join(", ")
            )));
        }
        let sm = &inc.split_merge;
        let m = &self.merge;
        let pre = "extract.incremental.split_merge";
        check(
            &format!("{pre}.cluster_gap_m"),
            "m",
            sm.cluster_gap_m,
            sm.cluster_gap_m >= 0.0,
            ">= 0",
        )?;
        check(
            &format!("{pre}.cluster_gap_per_m"),
            "m per m",
            sm.cluster_gap_per_m,
            sm.cluster_gap_per_m >= 0.0,
            ">= 0",
        )?;
        check(
            &format!("{pre}.split_threshold_m"),
            "m",
            sm.split_threshold_m,
            sm.split_threshold_m > 0.0,
            "> 0",
        )?;
        check(
            &format!("{pre}.min_length_m"),
            "m",
            sm.min_length_m,
            sm.min_length_m >= 0.0,
            ">= 0",
        )?;
        check(
            &format!("{pre}.sigma_floor_m"),
            "m",
            sm.sigma_floor_m,
            sm.sigma_floor_m >= 0.0,
            ">= 0",
        )?;
        if sm.min_points < 2 {
            return Err(Error::Config(format!(
                "{pre}.min_points must be >= 2 (points), got {}",
                sm.min_points
            )));
        }
        let pre = "extract.incremental";
        check(
            &format!("{pre}.combine_distance_m"),
            "m",
            inc.combine_distance_m,
            inc.combine_distance_m >= 0.0,
            ">= 0",
        )?;
        check(
            &format!("{pre}.combine_overlap_m"),
            "m",
            inc.combine_overlap_m,
            true,
            "a number",
        )?;
        check(
            &format!("{pre}.reconcile_angle_deg"),
            "degrees",
            inc.reconcile_angle_deg,
            (0.0..=90.0).contains(&inc.reconcile_angle_deg),
            "within 0..=90",
        )?;
        for (pre, b) in [
            ("extract.incremental.band", &inc.band),
            ("merge.band", &m.band),
        ] {
            check(
                &format!("{pre}.sigmas"),
                "standard deviations",
                b.sigmas,
                b.sigmas > 0.0,
                "> 0",
            )?;
            check(
                &format!("{pre}.min_m"),
                "m",
                b.min_m,
                b.min_m >= 0.0,
                ">= 0",
            )?;
            check(
                &format!("{pre}.max_m"),
                "m",
                b.max_m,
                b.max_m >= b.min_m && b.max_m <= MAX_BAND_M,
                ">= min_m and <= 1 (a band wider than a metre is not one wall)",
            )?;
            check(
                &format!("{pre}.opposite_max_m"),
                "m",
                b.opposite_max_m,
                b.opposite_max_m >= 0.0,
                ">= 0",
            )?;
            check(
                &format!("{pre}.expected_max_m"),
                "m",
                b.expected_max_m,
                (0.0..=MAX_BAND_M).contains(&b.expected_max_m),
                "within 0..=1 (a band wider than a metre is not one wall)",
            )?;
        }
        check(
            "merge.max_angle_deg",
            "degrees",
            m.max_angle_deg,
            (0.0..=90.0).contains(&m.max_angle_deg),
            "within 0..=90",
        )?;
        check(
            "merge.max_gap_m",
            "m",
            m.max_gap_m,
            m.max_gap_m >= 0.0,
            ">= 0",
        )?;
        check("merge.extend_m", "m", m.extend_m, m.extend_m >= 0.0, ">= 0")?;
        check(
            "merge.max_trim_m",
            "m",
            m.max_trim_m,
            m.max_trim_m >= 0.0,
            ">= 0",
        )?;
        check(
            "merge.min_corner_deg",
            "degrees",
            m.min_corner_deg,
            (0.0..=90.0).contains(&m.min_corner_deg),
            "within 0..=90",
        )?;
        check(
            "merge.sigma_floor_m",
            "m",
            m.sigma_floor_m,
            m.sigma_floor_m >= 0.0,
            ">= 0",
        )?;
        check(
            "merge.view_distance_m",
            "m",
            m.view_distance_m,
            m.view_distance_m > 0.0,
            "> 0",
        )?;
        check(
            "merge.heading_sigma_deg",
            "degrees",
            m.heading_sigma_deg,
            (0.0..=10.0).contains(&m.heading_sigma_deg),
            "within 0..=10",
        )?;
        check(
            "merge.position_sigma_m",
            "m",
            m.position_sigma_m,
            (0.0..=1.0).contains(&m.position_sigma_m),
            "within 0..=1",
        )?;
        check(
            "merge.support_bin_m",
            "m",
            m.support_bin_m,
            m.support_bin_m >= 0.01,
            ">= 0.01",
        )?;
        check(
            "merge.min_supported_share",
            "share",
            m.min_supported_share,
            (0.0..=1.0).contains(&m.min_supported_share),
            "within 0..=1",
        )?;
        check(
            "report.max_distance_m",
            "m",
            self.report.max_distance_m,
            self.report.max_distance_m > 0.0,
            "> 0",
        )?;
        Ok(())
    }

    /// Reads a config file: TOML when the name ends in `.toml`, JSON otherwise. Keys not
    /// given keep their defaults; unknown keys are errors.
    ///
    /// At most [`MAX_CONFIG_BYTES`] are read, whatever the file is (a pipe or
    /// `/dev/zero` too); more is an error.
    pub fn from_file(path: &Path) -> Result<Config> {
        let io_error = |source| Error::Io {
            action: "reading config",
            source,
            path: path.to_path_buf(),
        };
        let file = std::fs::File::open(path).map_err(io_error)?;
        let size = file.metadata().map_err(io_error)?.len();
        let (bytes, over) =
            crate::io::read_capped(file, MAX_CONFIG_BYTES, size).map_err(io_error)?;
        if over {
            return Err(Error::Config(format!(
                "the config file exceeds the limit of {MAX_CONFIG_BYTES} bytes (reading \
                 stopped one byte past it; a full config is a few kilobytes): {}",
                path.display()
            )));
        }
        let text = String::from_utf8(bytes).map_err(|e| {
            Error::Config(format!(
                "not UTF-8 text (byte {} is not): {}",
                e.utf8_error().valid_up_to(),
                path.display()
            ))
        })?;
        let is_toml = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
        let parsed = if is_toml {
            toml::from_str(&text).map_err(|e| e.to_string())
        } else if !text.trim_start().starts_with('{') {
            // serde reads a struct from a JSON array too, field by position.
            Err("a JSON config must be an object of sections, {...}".to_string())
        } else {
            // The path names the key of a value of the wrong type ("grid.epochs: invalid
            // type: string ..."), which serde_json's own message does not.
            let de = &mut serde_json::Deserializer::from_str(&text);
            serde_path_to_error::deserialize(de).map_err(|e| match e.path().to_string() {
                p if p == "." => e.inner().to_string(),
                p => format!("{p}: {}", e.inner()),
            })
        };
        let cfg: Config = parsed.map_err(|e| Error::Config(format!("{e}: {}", path.display())))?;
        // Checked here too, so an out-of-range value names the file it came from (the
        // run checks again after the command-line flags are applied).
        cfg.validate().map_err(|e| match e {
            Error::Config(m) => Error::Config(format!("{m}: {}", path.display())),
            e => e,
        })?;
        Ok(cfg)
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
        assert_eq!(c.extract.method, crate::extract::Method::Offline);
        assert_eq!(c.extract.incremental.combine_distance_m, 0.2);
        assert_eq!(c.merge, crate::merge::MergeConfig::default());

        let (_d, p) = write("c.toml", "threads = 1\n[merge]\nextend_m = 0.5\n");
        let c = Config::from_file(&p).unwrap();
        assert_eq!(c.threads, 1);
        assert_eq!(c.merge.extend_m, 0.5);
        assert!(c.merge.merge);
    }

    /// A config file is read only up to MAX_CONFIG_BYTES, whatever it is: a large file,
    /// or a pipe whose size is not known (`--config /dev/zero` used to read until it was
    /// killed, at 23.6 GB).
    #[test]
    fn config_files_are_read_only_up_to_the_limit() {
        let pad = " ".repeat(MAX_CONFIG_BYTES as usize);
        let (_d, p) = write("big.json", &format!("{pad}{{}}"));
        let e = Config::from_file(&p).unwrap_err().to_string();
        assert!(
            e.contains("exceeds the limit of 1048576 bytes") && e.contains("big.json"),
            "{e}"
        );
        // At the limit it is read.
        let (_d, p) = write("at.json", &format!("{}{{}}", &pad[2..]));
        assert_eq!(Config::from_file(&p).unwrap(), Config::default());
        #[cfg(unix)]
        {
            let dir = tempfile::tempdir().unwrap();
            let fifo = dir.path().join("c.fifo.json");
            let made = std::process::Command::new("mkfifo").arg(&fifo).status();
            assert!(made.is_ok_and(|s| s.success()));
            let q = fifo.clone();
            std::thread::spawn(move || {
                use std::io::Write;
                if let Ok(mut f) = std::fs::OpenOptions::new().write(true).open(&q) {
                    let _ = f.write_all(format!("{pad}{pad}{{}}").as_bytes());
                }
            });
            let e = Config::from_file(&fifo).unwrap_err().to_string();
            assert!(
                e.contains("exceeds the limit") && e.contains("c.fifo.json"),
                "{e}"
            );
        }
        // Not UTF-8: an error naming the byte and the file.
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bin.json");
        std::fs::write(&p, b"{\"threads\": 1}\xff").unwrap();
        let e = Config::from_file(&p).unwrap_err().to_string();
        assert!(
            e.contains("UTF-8") && e.contains("byte 14") && e.contains("bin.json"),
            "{e}"
        );
    }

    #[test]
    fn unknown_keys_are_errors_naming_the_file() {
        let (_d, p) = write("c.json", r#"{"merge": {"extend_metres": 0.5}}"#);
        let e = Config::from_file(&p).unwrap_err().to_string();
        assert!(e.contains("extend_metres") && e.contains("c.json"), "{e}");
    }

    /// A value of the wrong type names its key and the file, in JSON and TOML; a JSON
    /// array is not a config.
    #[test]
    fn type_errors_name_the_key() {
        let (_d, p) = write("c.json", r#"{"grid": {"epochs": "x"}}"#);
        let e = Config::from_file(&p).unwrap_err().to_string();
        assert!(e.contains("grid.epochs") && e.contains("c.json"), "{e}");
        let (_d, p) = write("c.toml", "[grid]\nepochs = \"x\"\n");
        let e = Config::from_file(&p).unwrap_err().to_string();
        assert!(e.contains("epochs") && e.contains("c.toml"), "{e}");
        let (_d, p) = write("c.json", r#"[{"lenient": true}]"#);
        let e = Config::from_file(&p).unwrap_err().to_string();
        assert!(e.contains("object") && e.contains("c.json"), "{e}");
    }

    /// The error of reading a config file `name` holding `text`, which validates it.
    fn invalid(name: &str, text: &str) -> String {
        let (_d, p) = write(name, text);
        let e = Config::from_file(&p).unwrap_err().to_string();
        assert!(e.ends_with(name), "{e}");
        e
    }

    /// Issue 11: negative, NaN and zero thresholds are errors naming the key and unit,
    /// and the config file when it held them (they used to name the key only, checked
    /// after the flags were applied).
    #[test]
    fn bad_thresholds_are_errors() {
        assert!(Config::default().validate().is_ok());
        let e = invalid(
            "c.json",
            r#"{"extract": {"incremental": {"split_merge": {"split_threshold_m": -1}}}}"#,
        );
        assert!(
            e.contains("split_threshold_m") && e.contains("-1") && e.contains("(m)"),
            "{e}"
        );
        let e = invalid(
            "c.toml",
            "[extract.incremental.split_merge]\nsplit_threshold_m = nan\n",
        );
        assert!(e.contains("split_threshold_m") && e.contains("NaN"), "{e}");
        let e = invalid("c.json", r#"{"report": {"max_distance_m": 0}}"#);
        assert!(e.contains("report.max_distance_m"), "{e}");
        let e = invalid(
            "c.json",
            r#"{"merge": {"band": {"min_m": 0.2, "max_m": 0.1}}}"#,
        );
        assert!(e.contains("merge.band.max_m"), "{e}");
        // A band of kilometres would size the merge step's histogram by it.
        let e = invalid("c.json", r#"{"merge": {"band": {"max_m": 1e300}}}"#);
        assert!(e.contains("merge.band.max_m"), "{e}");
    }

    #[test]
    fn defaults_round_trip_through_json() {
        let text = serde_json::to_string(&Config::default()).unwrap();
        let back: Config = serde_json::from_str(&text).unwrap();
        assert_eq!(back, Config::default());
    }
}

/// Issue 11: every numeric field of every section is checked. The test walks the
/// default tree, so a field added later without a check fails here.
#[cfg(test)]
mod every_field {
    use super::*;

    /// Float keys where a negative value means something.
    const NEGATIVE_OK: &[&str] = &["extract.incremental.combine_overlap_m"];
    /// Integer keys where 0 means something (a count of none, "one per core", a seed).
    const ZERO_OK: &[&str] = &[
        "threads",
        "io.sentinel_min_count",
        "extract.offline.refine_iterations",
        "extract.offline.reject_neighbours",
        "extract.em.seed",
        "register.fastslam.seed",
        "render.margin_px",
        "grid.neighbourhood_cells",
        "tiles.auto_above_returns",
    ];

    /// Every numeric leaf of the default tree as (dotted key, is float).
    fn leaves(v: &toml::Value, pre: &str, out: &mut Vec<(String, bool)>) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let key = if pre.is_empty() {
                        k.clone()
                    } else {
                        format!("{pre}.{k}")
                    };
                    leaves(v, &key, out);
                }
            }
            toml::Value::Float(_) => out.push((pre.to_string(), true)),
            toml::Value::Integer(_) => out.push((pre.to_string(), false)),
            _ => {}
        }
    }

    /// The default tree with `key` set to `value`, validated.
    fn with(key: &str, value: toml::Value) -> Result<()> {
        let mut tree = toml::Value::try_from(Config::default()).unwrap();
        let mut node = &mut tree;
        let parts: Vec<&str> = key.split('.').collect();
        for p in &parts[..parts.len() - 1] {
            node = node.get_mut(*p).unwrap();
        }
        node.as_table_mut()
            .unwrap()
            .insert(parts[parts.len() - 1].to_string(), value);
        let cfg: Config = tree
            .try_into()
            .map_err(|e: toml::de::Error| Error::Config(e.to_string()))?;
        cfg.validate()
    }

    #[test]
    fn every_numeric_field_is_checked() {
        let mut keys = Vec::new();
        leaves(
            &toml::Value::try_from(Config::default()).unwrap(),
            "",
            &mut keys,
        );
        // Optional fields are absent from the default tree: check them by name.
        keys.push(("io.max_range_m".into(), true));
        eprintln!("{} numeric fields", keys.len());
        assert!(keys.len() > 80, "{} numeric fields", keys.len());
        let mut unchecked = Vec::new();
        for (key, float) in &keys {
            let leaf = key.rsplit('.').next().unwrap();
            let bad: Vec<toml::Value> = if *float {
                let mut b = vec![
                    toml::Value::Float(f64::NAN),
                    toml::Value::Float(f64::INFINITY),
                ];
                if !NEGATIVE_OK.contains(&key.as_str()) {
                    b.push(toml::Value::Float(-1.0));
                }
                b
            } else if ZERO_OK.contains(&key.as_str()) {
                vec![]
            } else {
                vec![toml::Value::Integer(0)]
            };
            for b in bad {
                match with(key, b.clone()) {
                    Ok(()) => unchecked.push(format!("{key} = {b}")),
                    Err(e) => {
                        let e = e.to_string();
                        assert!(
                            e.contains(leaf),
                            "{key} = {b}: the error does not name it: {e}"
                        );
                    }
                }
            }
        }
        assert!(
            unchecked.is_empty(),
            "taken without complaint: {unchecked:#?}"
        );
        assert!(with("threads", toml::Value::Integer(5000)).is_err());
    }
}
