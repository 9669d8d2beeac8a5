//! `linemap run-task`: one task of a plan, built as `build` builds it.

use std::path::{Path, PathBuf};

use crate::error::Result;

use super::build::build_one;
use super::outputs::outputs_args;

/// Arguments of `linemap run-task`.
#[derive(Debug, clap::Args)]
pub struct RunTaskArgs {
    /// The plan (`plan.json` written by `linemap plan`).
    pub plan: PathBuf,
    /// The task to run, from 0 (default: `SLURM_ARRAY_TASK_ID`, else
    /// `JOB_COMPLETION_INDEX`).
    #[arg(long, value_name = "K")]
    pub task: Option<usize>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `linemap run-task`: one task of a plan, built as `build` builds it.
pub(super) fn run_task(args: RunTaskArgs) -> Result<()> {
    let plan = crate::cluster::Plan::load(&args.plan)?;
    let k = crate::cluster::task_index(args.task, |v| std::env::var(v).ok())?;
    let build = |input: &Path, out_dir: &Path| {
        build_one(
            &outputs_args(plan.outputs, out_dir, args.quiet),
            &plan.config,
            input,
        )
    };
    let result = crate::cluster::run_task(&args.plan, &plan, k, &build)?;
    if let Some(e) = &result.error {
        // Recorded for stitch, like a failed input of a batch: the task itself succeeded.
        eprintln!("linemap: error: {e}");
    }
    if !args.quiet {
        say!(
            "task {k} of {}: {}; wrote {}",
            plan.tasks.len(),
            if result.ok { "built" } else { "failed" },
            plan.task_dir(&args.plan, k)
                .join(crate::cluster::TASK_RESULT)
                .display()
        );
    }
    Ok(())
}
