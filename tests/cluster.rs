//! Integration tests: cluster (`linemap plan`, `run-task`, `stitch`: a batch of logs split
//! into the tasks of a job array gives the bytes `build` gives; bad plans are refused with
//! the task and file named, writing nothing).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crate::support::assert_success;

fn linemap() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_linemap"));
    // A test run inside a Slurm job or a Kubernetes pod must not pick up its index.
    c.env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX");
    c
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("data")
        .join(name)
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// `linemap plan INPUTS... --out-dir dir -q EXTRA...`; returns the plan's path.
fn plan(dir: &Path, inputs: &[PathBuf], extra: &[&str]) -> PathBuf {
    let out = linemap()
        .arg("plan")
        .args(inputs)
        .arg("--out-dir")
        .arg(dir)
        .arg("-q")
        .args(extra)
        .output()
        .unwrap();
    assert_success(&out);
    dir.join("plan.json")
}

fn run_task(plan: &Path, k: usize) -> Output {
    linemap()
        .arg("run-task")
        .arg(plan)
        .arg("--task")
        .arg(k.to_string())
        .arg("-q")
        .output()
        .unwrap()
}

fn stitch(plan: &Path) -> Output {
    linemap()
        .arg("stitch")
        .arg(plan)
        .arg("-q")
        .output()
        .unwrap()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// The JSON without its wall-clock fields (`timings_secs`, `time_s`).
fn without_times(v: &serde_json::Value) -> serde_json::Value {
    match v {
        serde_json::Value::Object(m) => m
            .iter()
            .filter(|(k, _)| *k != "timings_secs" && *k != "time_s")
            .map(|(k, v)| (k.clone(), without_times(v)))
            .collect(),
        serde_json::Value::Array(a) => a.iter().map(without_times).collect(),
        other => other.clone(),
    }
}

/// The one task folder of task `k` (`tasks/<hash12>-<k>`).
fn task_dir(plan_dir: &Path, k: usize) -> PathBuf {
    let hash = json(&plan_dir.join("plan.json"))["plan_hash"]
        .as_str()
        .unwrap()
        .to_string();
    plan_dir.join("tasks").join(format!("{}-{k}", &hash[..12]))
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn plan_tasks_and_stitch_give_the_bytes_of_build() {
    let dir = tempfile::tempdir().unwrap();
    let (planned, built) = (dir.path().join("plan"), dir.path().join("build"));
    let inputs = [data("office.log.gz"), data("hall.log.gz")];
    let flags = ["--method", "offline", "--svg", "--geojson"];
    let p = plan(&planned, &inputs, &flags);
    for k in 0..2 {
        assert_success(&run_task(&p, k));
    }
    assert_success(&stitch(&p));
    let out = linemap()
        .arg("build")
        .args(&inputs)
        .arg("--out-dir")
        .arg(&built)
        .arg("-q")
        .args(flags)
        .output()
        .unwrap();
    assert_success(&out);
    let mut expected = names(&built);
    expected.extend(["plan.json".into(), "tasks".into()]);
    expected.sort();
    assert_eq!(names(&planned), expected);
    for stem in ["office", "hall"] {
        for ext in ["lines.json", "svg", "geojson"] {
            let name = format!("{stem}.offline.{ext}");
            let a = std::fs::read(built.join(&name)).unwrap();
            assert!(a.len() > 100, "{name} is nearly empty");
            assert!(
                a == std::fs::read(planned.join(&name)).unwrap(),
                "{name} differs between build and plan + run-task + stitch"
            );
        }
        // The report differs only in its timings.
        let name = format!("{stem}.offline.report.json");
        assert_eq!(
            without_times(&json(&built.join(&name))),
            without_times(&json(&planned.join(&name)))
        );
    }
    let batch = json(&planned.join("batch.json"));
    assert_eq!(batch["inputs"], 2);
    assert_eq!(batch["failed"], 0);
    assert_eq!(
        without_times(&batch),
        without_times(&json(&built.join("batch.json")))
    );
}

#[test]
fn a_rerun_task_rewrites_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let p = plan(
        dir.path(),
        &[data("office.log.gz"), data("hall.log.gz")],
        &[],
    );
    assert_success(&run_task(&p, 1));
    let t = task_dir(dir.path(), 1);
    let map = t.join("hall.incremental.lines.json");
    let first = std::fs::read(&map).unwrap();
    let result = json(&t.join("task.json"));
    assert_eq!(result["ok"], true);
    assert_eq!(result["task"], 1);
    assert_eq!(
        result["files"],
        serde_json::json!([
            "hall.incremental.report.json",
            "hall.incremental.lines.json"
        ])
    );
    assert_success(&run_task(&p, 1));
    assert!(std::fs::read(&map).unwrap() == first);
    assert_eq!(
        without_times(&json(&t.join("task.json"))),
        without_times(&result)
    );
    // Nothing else: no task 0 folder, no temporary files.
    assert_eq!(names(&dir.path().join("tasks")).len(), 1);
    assert_eq!(
        names(&t),
        [
            ".linemap",
            "hall.incremental.lines.json",
            "hall.incremental.report.json",
            "task.json"
        ]
    );
}

#[test]
fn the_task_index_comes_from_slurm_or_kubernetes() {
    let dir = tempfile::tempdir().unwrap();
    // Planned with relative inputs from the repository; run from elsewhere: a task
    // reads them relative to the folder the plan was made in.
    let out = linemap()
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "plan",
            "data/office.log.gz",
            "data/hall.log.gz",
            "-q",
            "--out-dir",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_success(&out);
    let p = dir.path().join("plan.json");
    let out = linemap()
        .current_dir(dir.path())
        .arg("run-task")
        .arg(&p)
        .arg("-q")
        .env("SLURM_ARRAY_TASK_ID", "1")
        .output()
        .unwrap();
    assert_success(&out);
    assert!(task_dir(dir.path(), 1).join("task.json").is_file());
    assert!(!task_dir(dir.path(), 0).exists());
    let result = json(&task_dir(dir.path(), 1).join("task.json"));
    assert_eq!(result["input"], "data/hall.log.gz");
    let out = linemap()
        .arg("run-task")
        .arg(&p)
        .arg("-q")
        .env("JOB_COMPLETION_INDEX", "0")
        .output()
        .unwrap();
    assert_success(&out);
    assert!(task_dir(dir.path(), 0).join("task.json").is_file());
    // Neither: a clear error.
    let out = linemap().arg("run-task").arg(&p).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(
        err.contains("--task") && err.contains("SLURM_ARRAY_TASK_ID"),
        "{err}"
    );
}

#[test]
fn an_input_changed_since_planning_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("office.log.gz");
    std::fs::copy(data("office.log.gz"), &log).unwrap();
    let planned = dir.path().join("plan");
    let p = plan(&planned, &[data("hall.log.gz"), log.clone()], &[]);
    let sha = json(&p)["tasks"][1]["sha256"].as_str().unwrap().to_string();
    std::fs::copy(data("circle.log.gz"), &log).unwrap();
    let out = run_task(&p, 1);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    for want in ["task 1", "office.log.gz", "plan.json", "changed", &sha] {
        assert!(err.contains(want), "{want:?} missing in: {err}");
    }
    assert!(
        !planned.join("tasks").exists(),
        "a refused task wrote {:?}",
        names(&planned.join("tasks"))
    );
}

#[test]
fn a_task_index_out_of_range_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = plan(
        dir.path(),
        &[data("office.log.gz"), data("hall.log.gz")],
        &[],
    );
    let out = run_task(&p, 2);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    for want in ["task 2", "2 tasks", "plan.json"] {
        assert!(err.contains(want), "{want:?} missing in: {err}");
    }
    assert!(!dir.path().join("tasks").exists());
    let out = linemap()
        .arg("run-task")
        .arg(&p)
        .env("SLURM_ARRAY_TASK_ID", "x")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("SLURM_ARRAY_TASK_ID=\"x\""));
}

#[test]
fn a_stitch_with_a_task_missing_names_it_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = [
        data("office.log.gz"),
        data("hall.log.gz"),
        data("circle.log.gz"),
    ];
    let p = plan(dir.path(), &inputs, &[]);
    assert_success(&run_task(&p, 0));
    let before = names(dir.path());
    let out = stitch(&p);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    for want in ["task 1", "hall.log.gz", "task 2", "circle.log.gz", "2 of 3"] {
        assert!(err.contains(want), "{want:?} missing in: {err}");
    }
    assert!(!err.contains("office"), "task 0 is there: {err}");
    assert_eq!(names(dir.path()), before, "stitch wrote something");
    assert!(!dir.path().join("batch.json").exists());
}

#[test]
fn a_log_that_fails_is_a_result_and_stitch_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    let broken = dir.path().join("broken.log");
    std::fs::write(&broken, "FLASER 3 1.0 2.0\n").unwrap();
    let out_dir = dir.path().join("out");
    let p = plan(&out_dir, &[data("circle.log.gz"), broken], &[]);
    for k in 0..2 {
        // A log that does not build is recorded, not a failed task: the dependent
        // stitch job must still run.
        assert_success(&run_task(&p, k));
    }
    let failed = json(&task_dir(&out_dir, 1).join("task.json"));
    assert_eq!(failed["ok"], false);
    assert!(
        failed["error"].as_str().unwrap().contains("line 1"),
        "{failed}"
    );
    let out = stitch(&p);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("1 of 2 inputs failed"),
        "{}",
        stderr(&out)
    );
    let batch = json(&out_dir.join("batch.json"));
    assert_eq!(batch["failed"], 1);
    assert!(out_dir.join("circle.incremental.lines.json").is_file());
}
