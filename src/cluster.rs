//! Batch builds split over a cluster: `linemap plan`, `linemap run-task`, `linemap stitch`.
//!
//! A batch of logs (`build A.log B.log ... --out-dir D`) is independent work per log, so a
//! job runner can spread it over machines. The split is three steps over files in a
//! shared folder `D`, and needs nothing from the runner but an index per task (Slurm job
//! arrays' `SLURM_ARRAY_TASK_ID`, Kubernetes Indexed Jobs' `JOB_COMPLETION_INDEX`):
//!
//! 1. **Plan** ([`Plan::new`], [`Plan::write`]): `D/plan.json` holds a format version, the
//!    tasks ([`Task`], one per log), each input's SHA-256, the full effective [`Config`],
//!    which optional outputs to write ([`Outputs`]) and the plan's own hash: the SHA-256
//!    of its canonical JSON without the hash field. A plan whose text was changed by hand
//!    no longer matches its hash and is refused ([`Plan::load`]).
//! 2. **Run a task** ([`run_task`]): re-hashes the task's input and refuses a changed one,
//!    then builds it exactly as `build` does into `D/tasks/<hash12>-<K>/`, named by the
//!    plan's hash and the task, so a retried or requeued task rewrites the same files
//!    (each written atomically, [`crate::output`]), and last writes the task's result
//!    ([`TaskResult`], `task.json`). A log that fails to build is a result too (`ok:
//!    false`, like a failed input of `build`'s batch), not a failed task: the runner's
//!    dependent stitch job still runs and reports it.
//! 3. **Stitch** ([`stitch`]): checks that every task has a result (else it names the
//!    missing tasks and writes nothing), then gathers the maps' output sets and
//!    `batch.json` ([`batch_json`], the shape `build` writes) into `D` in one
//!    all-or-nothing [`LinkedSet`] (whole after a kill at any instant; the task
//!    outputs it reads are checked against their sets' manifests).
//!
//! Plan, every task and stitch write the same bytes as `build INPUT... --out-dir D` for
//! every file but those holding wall-clock times: `<stem>.<method>.report.json` (its
//! `timings_secs` and `time_s` fields) and `batch.json` (`time_s`). Tasks run the same code on the same
//! config, and the pipeline is deterministic whatever the thread count.
//!
//! Paths: a plan stores its inputs as they were given and the folder it was made in
//! ([`Plan::working_dir`]); a task run from another folder reads a relative input from
//! there ([`Plan::resolve`]). Run every step from the same folder (what Slurm does by
//! default) and the reports and `batch.json` name the inputs as `build` does.
//!
//! [`Task`] is an enum so that other kinds of work (the tiles of one map) can be added,
//! each with its own run and stitch arm.

use std::io::Read;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::Digest;

use crate::config::Config;
use crate::error::{Error, Result};
use crate::extract::Method;
use crate::output::{LinkedSet, OutputSet, TEMP_PREFIX, json_bytes, write_json};

/// Version of the `plan.json` format; a plan of another version is refused.
pub const PLAN_FORMAT: u32 = 1;
/// File name of the plan in its folder.
pub const PLAN_FILE: &str = "plan.json";
/// Folder (beside the plan) of the tasks' outputs.
pub const TASKS_DIR: &str = "tasks";
/// File name of a task's result in its folder.
pub const TASK_RESULT: &str = "task.json";
/// Hex digits of the plan's hash in a task folder's name.
pub const HASH_PREFIX_LEN: usize = 12;
/// A tile task's result besides `task.json`: its segments, counts and the log's load
/// figures.
pub const TILE_FILE: &str = "tile.json";
/// A tile task's core points ([`crate::tiles::points_bytes`]).
pub const TILE_POINTS: &str = "tile.points.bin";

/// What a tile task writes in [`TILE_FILE`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TileFile {
    /// What loading the log found (the same for every tile).
    pub load: crate::io::LoadStats,
    /// The tile's result, its points left out (they are in [`TILE_POINTS`]).
    pub result: crate::tiles::TileResult,
}

/// The message for tasks without a result (`missing`: "K (what)" each).
fn missing_tasks(missing: &[String], plan: &Plan, plan_path: &Path) -> String {
    format!(
        "{} of {} tasks have no result yet: task {}; run `linemap run-task {} --task K` for \
         each, then stitch again",
        missing.len(),
        plan.tasks.len(),
        missing.join(", task "),
        plan_path.display()
    )
}

/// Reads the results of every tile task of a tiled plan, in tile order, with the load
/// figures of the first. Refuses, naming every task without a result, when one is
/// missing, and a result of another plan or tile.
pub fn gather_tiles(
    plan_path: &Path,
    plan: &Plan,
) -> Result<(Vec<crate::tiles::TileResult>, crate::io::LoadStats, f64)> {
    let plan_error = |reason: String| Error::Plan {
        reason,
        path: plan_path.to_path_buf(),
    };
    let mut missing = Vec::new();
    let mut out = Vec::with_capacity(plan.tasks.len());
    let mut load = None;
    let mut size = 0.0;
    for (k, task) in plan.tasks.iter().enumerate() {
        let Task::Tile { tile, size_m, .. } = task else {
            return Err(plan_error(format!("task {k} is not a tile of the map")));
        };
        size = *size_m;
        let dir = plan.task_dir(plan_path, k);
        let done = dir.join(TASK_RESULT);
        if !done.is_file() {
            missing.push(format!("{k} ({})", task.describe()));
            continue;
        }
        let read = |name: &str| {
            let path = dir.join(name);
            std::fs::read(&path).map_err(|source| Error::Io {
                action: "reading task output",
                source,
                path,
            })
        };
        let r: TaskResult = serde_json::from_slice(&read(TASK_RESULT)?)
            .map_err(|e| plan_error(format!("task {k}: {e} in {}", done.display())))?;
        if r.plan_hash != plan.plan_hash || r.task != k {
            return Err(plan_error(format!(
                "task {k}: its result {} is of task {} of plan {}, not of this plan {}",
                done.display(),
                r.task,
                r.plan_hash,
                plan.plan_hash
            )));
        }
        let file: TileFile = serde_json::from_slice(&read(TILE_FILE)?)
            .map_err(|e| plan_error(format!("task {k}: {e} in its {TILE_FILE}")))?;
        if file.result.tile != *tile {
            return Err(plan_error(format!(
                "task {k}: its {TILE_FILE} is of tile {}, not tile {}",
                file.result.tile.index, tile.index
            )));
        }
        let points = crate::tiles::points_from_bytes(&read(TILE_POINTS)?)
            .map_err(|e| plan_error(format!("task {k}: {TILE_POINTS}: {e}")))?;
        load.get_or_insert(file.load);
        out.push(crate::tiles::TileResult {
            points,
            ..file.result
        });
    }
    if !missing.is_empty() {
        return Err(plan_error(missing_tasks(&missing, plan, plan_path)));
    }
    let load = load.ok_or_else(|| plan_error("the plan has no tasks".into()))?;
    Ok((out, load, size))
}
/// The environment variables a task index is taken from, in order: Slurm job arrays,
/// then Kubernetes Indexed Jobs.
pub const TASK_INDEX_VARS: [&str; 2] = ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"];
/// A plan longer than this is refused (a plan of ten thousand logs is a few megabytes).
const MAX_PLAN_BYTES: u64 = 64 << 20;
/// Read buffer of [`sha256_file`].
const HASH_BUF_BYTES: usize = 1 << 20;

/// The optional outputs of `build` a plan's tasks write (the flags of the same names).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Outputs {
    /// `--png`.
    pub png: bool,
    /// `--svg`.
    pub svg: bool,
    /// `--svg-points`.
    #[serde(default)]
    pub svg_points: bool,
    /// `--geo-origin LAT,LON,HEADING`, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geo_origin: Option<[f64; 3]>,
    /// `--dxf`.
    pub dxf: bool,
    /// `--geojson`.
    pub geojson: bool,
    /// `--mcap`.
    pub mcap: bool,
    /// `--ros-map`.
    pub ros_map: bool,
    /// `--grid-png`.
    pub grid_png: bool,
    /// `--filter-png`.
    pub filter_png: bool,
}

/// One unit of work of a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Task {
    /// One log of a batch, built whole as `build` builds it.
    Log {
        /// The input as given to `plan` (relative to [`Plan::working_dir`] when relative).
        input: PathBuf,
        /// SHA-256 of the input's bytes, lower-case hex.
        sha256: String,
    },
    /// One tile of one map built in tiles ([`crate::tiles`]); stitch merges the tiles.
    Tile {
        /// The log, as given to `plan` (relative to [`Plan::working_dir`] when relative).
        input: PathBuf,
        /// SHA-256 of the input's bytes, lower-case hex.
        sha256: String,
        /// Tile side, metres.
        size_m: f64,
        /// The tile.
        tile: crate::tiles::TileSpec,
    },
}

impl Task {
    /// What the task works on, for messages.
    pub fn describe(&self) -> String {
        match self {
            Task::Log { input, .. } => input.display().to_string(),
            Task::Tile { input, tile, .. } => format!(
                "{}, tile {} at [{}, {}] m",
                input.display(),
                tile.index,
                tile.core[0],
                tile.core[1]
            ),
        }
    }

    /// The task's input and its hash in the plan.
    fn input(&self) -> (&Path, &str) {
        match self {
            Task::Log { input, sha256 } | Task::Tile { input, sha256, .. } => (input, sha256),
        }
    }
}

/// A batch cut into tasks: what `D/plan.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// [`PLAN_FORMAT`] of the linemap that wrote it.
    pub format: u32,
    /// The version of linemap that wrote it (part of the hash: another version may build
    /// other bytes).
    pub tool_version: String,
    /// The folder `plan` ran in: relative inputs are relative to it.
    pub working_dir: PathBuf,
    /// The optional outputs every task writes.
    pub outputs: Outputs,
    /// The full effective configuration every task builds with.
    pub config: Config,
    /// The tasks, in the order of the batch.
    pub tasks: Vec<Task>,
    /// SHA-256 of the plan's canonical JSON (compact, this field left out), hex.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub plan_hash: String,
}

impl Plan {
    /// A plan of one [`Task::Log`] per input, with each input's hash read now.
    pub fn new(inputs: &[PathBuf], config: Config, outputs: Outputs) -> Result<Plan> {
        let working_dir = std::env::current_dir().map_err(|source| Error::Io {
            action: "finding the current folder",
            source,
            path: ".".into(),
        })?;
        let tasks = inputs
            .iter()
            .map(|input| {
                Ok(Task::Log {
                    input: input.clone(),
                    sha256: sha256_file(input)?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let mut plan = Plan {
            format: PLAN_FORMAT,
            tool_version: env!("CARGO_PKG_VERSION").into(),
            working_dir,
            outputs,
            config,
            tasks,
            plan_hash: String::new(),
        };
        plan.plan_hash = plan.content_hash()?;
        Ok(plan)
    }

    /// A plan of one [`Task::Tile`] per tile of the map of `input`, built in tiles of
    /// `size_m` ([`crate::tiles::plan_tiles`]).
    pub fn new_tiled(
        input: &Path,
        config: Config,
        outputs: Outputs,
        size_m: f64,
        tiles: &[crate::tiles::TileSpec],
    ) -> Result<Plan> {
        let mut plan = Plan::new(&[input.to_path_buf()], config, outputs)?;
        let sha256 = match &plan.tasks[0] {
            Task::Log { sha256, .. } | Task::Tile { sha256, .. } => sha256.clone(),
        };
        plan.tasks = tiles
            .iter()
            .map(|t| Task::Tile {
                input: input.to_path_buf(),
                sha256: sha256.clone(),
                size_m,
                tile: *t,
            })
            .collect();
        plan.plan_hash = plan.content_hash()?;
        Ok(plan)
    }

    /// True when the plan's tasks are the tiles of one map.
    pub fn is_tiled(&self) -> bool {
        matches!(self.tasks.first(), Some(Task::Tile { .. }))
    }

    /// SHA-256 (hex) of the plan's canonical JSON: compact, fields in declaration order,
    /// without `plan_hash`.
    pub fn content_hash(&self) -> Result<String> {
        let unhashed = Plan {
            plan_hash: String::new(),
            ..self.clone()
        };
        let bytes =
            serde_json::to_vec(&unhashed).map_err(|e| Error::Config(format!("json: {e}")))?;
        Ok(hex(&sha2::Sha256::digest(&bytes)))
    }

    /// Writes the plan to `dir/plan.json` atomically; returns the path.
    pub fn write(&self, dir: &Path) -> Result<PathBuf> {
        let path = dir.join(PLAN_FILE);
        write_json(&path, self)?;
        Ok(path)
    }

    /// Reads a plan, refusing another format version and a plan whose content does not
    /// match its hash (edited by hand, or cut short).
    pub fn load(path: &Path) -> Result<Plan> {
        let io_error = |source| Error::Io {
            action: "reading plan",
            source,
            path: path.to_path_buf(),
        };
        let file = std::fs::File::open(path).map_err(io_error)?;
        let size = file.metadata().map_err(io_error)?.len();
        let (bytes, over) = crate::io::read_capped(file, MAX_PLAN_BYTES, size).map_err(io_error)?;
        let bad = |reason: String| Error::Plan {
            reason,
            path: path.to_path_buf(),
        };
        if over {
            return Err(bad(format!(
                "longer than the limit of {MAX_PLAN_BYTES} bytes"
            )));
        }
        let de = &mut serde_json::Deserializer::from_slice(&bytes);
        let plan: Plan = serde_path_to_error::deserialize(de)
            .map_err(|e| bad(format!("not a plan: at {}: {}", e.path(), e.inner())))?;
        if plan.format != PLAN_FORMAT {
            return Err(bad(format!(
                "format {} (this linemap reads format {PLAN_FORMAT}; make the plan again)",
                plan.format
            )));
        }
        let hash = plan.content_hash()?;
        if hash != plan.plan_hash {
            return Err(bad(format!(
                "the plan's content does not match its hash (plan_hash {}, content {hash}): \
                 it was changed after `linemap plan` wrote it; make it again",
                plan.plan_hash
            )));
        }
        plan.config.validate()?;
        Ok(plan)
    }

    /// The folder of task `k`'s outputs: `tasks/<hash12>-<k>` beside the plan file.
    pub fn task_dir(&self, plan_path: &Path, k: usize) -> PathBuf {
        let prefix = &self.plan_hash[..HASH_PREFIX_LEN.min(self.plan_hash.len())];
        plan_folder(plan_path)
            .join(TASKS_DIR)
            .join(format!("{prefix}-{k}"))
    }

    /// Where to read `input`: as it is when absolute or when this process runs in the
    /// plan's [`Plan::working_dir`], else relative to that folder.
    pub fn resolve(&self, input: &Path) -> PathBuf {
        let same_dir = std::env::current_dir().is_ok_and(|cwd| {
            cwd == self.working_dir
                || std::fs::canonicalize(&cwd).ok() == std::fs::canonicalize(&self.working_dir).ok()
        });
        if input.is_absolute() || same_dir {
            input.to_path_buf()
        } else {
            self.working_dir.join(input)
        }
    }

    /// The output stem (`<stem>.<method>`) of a log's files.
    fn stem(&self, input: &Path) -> String {
        format!(
            "{}.{}",
            crate::pipeline::output_stem(input),
            self.config.extract.method
        )
    }
}

/// The folder a plan file is in (`.` for a bare file name).
fn plan_folder(plan_path: &Path) -> &Path {
    plan_path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// What one task did: `tasks/<hash12>-<K>/task.json`, written last.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskResult {
    /// The plan's hash.
    pub plan_hash: String,
    /// The task's index in the plan.
    pub task: usize,
    /// The log built, as the plan names it.
    pub input: PathBuf,
    /// Whether it built.
    pub ok: bool,
    /// The build's error, when it failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Segments of the map.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub segments: Option<usize>,
    /// Mean per-point error, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error_mean_m: Option<f64>,
    /// Wall-clock seconds of the build.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_s: Option<f64>,
    /// The output files in the task's folder, in the order stitch commits them (the map
    /// last); empty when the build failed.
    pub files: Vec<String>,
}

/// One input's outcome in `batch.json` (written by `build`'s batch mode and by
/// [`stitch`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BatchEntry {
    /// The input, as given.
    pub input: PathBuf,
    /// Whether it built.
    pub ok: bool,
    /// The error, when it failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Segments of the map.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub segments: Option<usize>,
    /// Mean per-point error, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error_mean_m: Option<f64>,
    /// Wall-clock seconds of the build.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_s: Option<f64>,
}

/// The content of `batch.json`: the count of inputs (`total`), of those done (the
/// entries) and of failures, the method and every entry. A batch that is still running
/// (or was stopped) has fewer entries done than inputs.
pub fn batch_json(entries: &[BatchEntry], total: usize, method: Method) -> serde_json::Value {
    serde_json::json!({
        "inputs": total,
        "done": entries.len(),
        "failed": entries.iter().filter(|e| !e.ok).count(),
        "method": method,
        "entries": entries,
    })
}

/// The task index: `explicit` (`--task K`) when given, else the first of
/// [`TASK_INDEX_VARS`] that `var` finds.
pub fn task_index(explicit: Option<usize>, var: impl Fn(&str) -> Option<String>) -> Result<usize> {
    if let Some(k) = explicit {
        return Ok(k);
    }
    for name in TASK_INDEX_VARS {
        if let Some(v) = var(name) {
            return v.trim().parse::<usize>().map_err(|_| {
                Error::Config(format!(
                    "the task index {name}={v:?} is not a whole number >= 0"
                ))
            });
        }
    }
    Err(Error::Config(format!(
        "no task index: give --task K, or run as a job array task ({} is set by Slurm \
         arrays, {} by Kubernetes Indexed Jobs)",
        TASK_INDEX_VARS[0], TASK_INDEX_VARS[1]
    )))
}

/// SHA-256 of a file's bytes (lower-case hex), read in 1 MiB pieces.
pub fn sha256_file(path: &Path) -> Result<String> {
    let io_error = |source| Error::Io {
        action: "hashing",
        source,
        path: path.to_path_buf(),
    };
    let mut file = std::fs::File::open(path).map_err(io_error)?;
    let mut hasher = sha2::Sha256::new();
    let mut buf = vec![0u8; HASH_BUF_BYTES];
    loop {
        let n = match file.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(io_error(e)),
        };
        hasher.update(&buf[..n]);
    }
    Ok(hex(&hasher.finalize()))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Builds one log into a folder, as `build` does; returns the report.
pub type BuildLog<'a> = &'a dyn Fn(&Path, &Path) -> Result<crate::pipeline::Report>;

/// Runs task `k` of the plan at `plan_path`: checks the index and the input's hash
/// (errors name the plan, the task and the file; nothing is written), builds with
/// `build(input, task_dir)`, then writes the result (`task.json`) atomically, last. A
/// build that fails is returned as a result with `ok: false`.
pub fn run_task(plan_path: &Path, plan: &Plan, k: usize, build: BuildLog) -> Result<TaskResult> {
    let Some(task) = plan.tasks.get(k) else {
        return Err(Error::Plan {
            reason: format!(
                "task {k} is out of range: the plan has {} tasks (0 to {})",
                plan.tasks.len(),
                plan.tasks.len().saturating_sub(1)
            ),
            path: plan_path.to_path_buf(),
        });
    };
    let dir = plan.task_dir(plan_path, k);
    let (input, sha256) = task.input();
    let path = plan.resolve(input);
    let now = sha256_file(&path).map_err(|e| Error::Plan {
        reason: format!("task {k} ({}): {e}", input.display()),
        path: plan_path.to_path_buf(),
    })?;
    if now != sha256 {
        return Err(Error::Plan {
            reason: format!(
                "task {k}: the input {} changed since the plan was made (sha256 \
                 {sha256} in the plan, {now} now): make the plan again",
                path.display()
            ),
            path: plan_path.to_path_buf(),
        });
    }
    let mut result = TaskResult {
        plan_hash: plan.plan_hash.clone(),
        task: k,
        input: input.to_path_buf(),
        ok: false,
        error: None,
        segments: None,
        error_mean_m: None,
        time_s: None,
        files: Vec::new(),
    };
    match task {
        Task::Log { .. } => {
            let built = build(&path, &dir);
            result.ok = built.is_ok();
            match built {
                Ok(r) => {
                    result.segments = Some(r.segments.count);
                    result.error_mean_m = Some(r.error.mean_m);
                    result.time_s = Some(r.timings_secs.total);
                    result.files = output_files(&dir, &plan.stem(input))?;
                }
                Err(e) => result.error = Some(e.to_string()),
            }
        }
        Task::Tile { tile, .. } => {
            // A tile that fails (a bad log) fails the task: stitch cannot go on without it.
            let t = std::time::Instant::now();
            let (loaded, load) = crate::io::load(&path, &plan.config.io)?;
            let crate::io::Input::Scans(scans) = loaded else {
                return Err(Error::Plan {
                    reason: format!("task {k}: {} is not a log of scans", path.display()),
                    path: plan_path.to_path_buf(),
                });
            };
            let boxes = crate::tiles::scan_boxes(&scans, &plan.config);
            let tile_result = crate::tiles::run_tile(&scans, &boxes, tile, &plan.config)?;
            let mut set = OutputSet::new(&dir)?;
            set.stage(
                TILE_POINTS,
                &crate::tiles::points_bytes(&tile_result.points),
            )?;
            let meta = TileFile {
                load,
                result: crate::tiles::TileResult {
                    points: Vec::new(),
                    ..tile_result.clone()
                },
            };
            set.stage(TILE_FILE, &json_bytes(&meta)?)?;
            set.commit()?;
            result.ok = true;
            result.segments = Some(tile_result.segments.len());
            result.time_s = Some(t.elapsed().as_secs_f64());
            result.files = vec![TILE_POINTS.into(), TILE_FILE.into()];
        }
    }
    write_json(&dir.join(TASK_RESULT), &result)?;
    Ok(result)
}

/// The files of output stem `stem` in `dir`, the report and then the map last (the
/// order `build` commits them in).
fn output_files(dir: &Path, stem: &str) -> Result<Vec<String>> {
    let read = std::fs::read_dir(dir).map_err(|source| Error::Io {
        action: "listing task folder",
        source,
        path: dir.to_path_buf(),
    })?;
    let prefix = format!("{stem}.");
    let mut names: Vec<String> = read
        .flatten()
        // A set's files are links (`crate::output::linked`): followed.
        .filter(|e| e.path().is_file())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix) && !n.starts_with(TEMP_PREFIX))
        .collect();
    let rank = |n: &str| match &n[prefix.len()..] {
        "lines.json" => 2,
        "report.json" => 1,
        _ => 0,
    };
    names.sort_by(|a, b| (rank(a), a).cmp(&(rank(b), b)));
    Ok(names)
}

/// What [`stitch`] gathered.
#[derive(Debug, Clone)]
pub struct Stitched {
    /// Every task's entry, in plan order.
    pub entries: Vec<BatchEntry>,
    /// The files written.
    pub written: Vec<PathBuf>,
    /// `batch.json`.
    pub summary: PathBuf,
}

/// Gathers the tasks' outputs of the plan at `plan_path` into `out_dir`: every map's
/// output set (superseding the optional files `optional` of a stem that this plan does
/// not write, as `build` does) and `batch.json`, in one all-or-nothing commit. Refuses,
/// writing nothing, when a task has no result or a result of another plan.
pub fn stitch(
    plan_path: &Path,
    plan: &Plan,
    out_dir: &Path,
    optional: &[&str],
) -> Result<Stitched> {
    let plan_error = |reason: String| Error::Plan {
        reason,
        path: plan_path.to_path_buf(),
    };
    let mut results = Vec::with_capacity(plan.tasks.len());
    let mut missing = Vec::new();
    for (k, task) in plan.tasks.iter().enumerate() {
        let path = plan.task_dir(plan_path, k).join(TASK_RESULT);
        if !path.is_file() {
            missing.push(format!("{k} ({})", task.describe()));
            continue;
        }
        let bytes = std::fs::read(&path).map_err(|source| Error::Io {
            action: "reading task result",
            source,
            path: path.clone(),
        })?;
        let r: TaskResult = serde_json::from_slice(&bytes)
            .map_err(|e| plan_error(format!("task {k}: {e} in its result {}", path.display())))?;
        if r.plan_hash != plan.plan_hash || r.task != k {
            return Err(plan_error(format!(
                "task {k}: its result {} is of task {} of plan {}, not of this plan {}",
                path.display(),
                r.task,
                r.plan_hash,
                plan.plan_hash
            )));
        }
        results.push(r);
    }
    if !missing.is_empty() {
        return Err(plan_error(missing_tasks(&missing, plan, plan_path)));
    }
    let mut set = LinkedSet::new(out_dir)?;
    let mut entries = Vec::with_capacity(results.len());
    for (k, (task, r)) in plan.tasks.iter().zip(&results).enumerate() {
        match task {
            Task::Tile { .. } => {
                return Err(plan_error(format!(
                    "task {k} is a tile: a tiled plan is stitched into one map \
                     (gather_tiles), not gathered as a batch"
                )));
            }
            Task::Log { input, .. } => {
                if r.ok {
                    let dir = plan.task_dir(plan_path, k);
                    for name in &r.files {
                        let path = dir.join(name);
                        let bytes = crate::output::read_output(
                            &path,
                            plan.config.io.max_input_bytes,
                            "reading task output",
                        )?;
                        set.stage(name, &bytes)?;
                    }
                    let stem = plan.stem(input);
                    for suffix in optional {
                        set.supersede(&format!("{stem}.{suffix}"));
                    }
                }
                entries.push(BatchEntry {
                    input: input.clone(),
                    ok: r.ok,
                    error: r.error.clone(),
                    segments: r.segments,
                    error_mean_m: r.error_mean_m,
                    time_s: r.time_s,
                });
            }
        }
    }
    let summary = set.path("batch.json");
    set.stage(
        "batch.json",
        &json_bytes(&batch_json(
            &entries,
            entries.len(),
            plan.config.extract.method,
        ))?,
    )?;
    let written = set.commit()?;
    Ok(Stitched {
        entries,
        written,
        summary,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(pairs: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            pairs
                .iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn task_index_prefers_the_flag_then_slurm_then_kubernetes() {
        let both = [("SLURM_ARRAY_TASK_ID", "3"), ("JOB_COMPLETION_INDEX", "5")];
        assert_eq!(task_index(Some(7), env(&both)).unwrap(), 7);
        assert_eq!(task_index(None, env(&both)).unwrap(), 3);
        assert_eq!(
            task_index(None, env(&[("JOB_COMPLETION_INDEX", "5")])).unwrap(),
            5
        );
        let err = task_index(None, env(&[])).unwrap_err().to_string();
        assert!(
            err.contains("--task") && err.contains("SLURM_ARRAY_TASK_ID"),
            "{err}"
        );
        let err = task_index(None, env(&[("SLURM_ARRAY_TASK_ID", "-1")]))
            .unwrap_err()
            .to_string();
        assert!(err.contains("SLURM_ARRAY_TASK_ID=\"-1\""), "{err}");
    }

    #[test]
    fn sha256_of_a_file_is_the_known_digest() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("abc");
        std::fs::write(&p, b"abc").unwrap();
        assert_eq!(
            sha256_file(&p).unwrap(),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn a_plan_round_trips_and_an_edit_breaks_its_hash() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("a.log");
        std::fs::write(&log, b"FLASER 1 1.0 0 0 0 0 0 0 0 h 0\n").unwrap();
        let mut cfg = Config::default();
        cfg.grid.resolution_m = 0.1 + 0.2; // not a short decimal: must round-trip exactly
        let plan = Plan::new(&[log], cfg, Outputs::default()).unwrap();
        let path = plan.write(dir.path()).unwrap();
        assert_eq!(Plan::load(&path).unwrap(), plan);
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replace("\"png\": false", "\"png\": true")).unwrap();
        let err = Plan::load(&path).unwrap_err().to_string();
        assert!(
            err.contains("does not match its hash") && err.contains("plan.json"),
            "{err}"
        );
    }
}
