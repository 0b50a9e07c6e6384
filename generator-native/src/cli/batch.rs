//! `proxypose batch`: the jobs of a jobs file, one shard of them per
//! process (a Slurm array task), with the model loaded once per process.
//! The jobs file, sharding, folders and status records are
//! [`crate::batch`]'s; this shell parses the arguments, runs each job with
//! the `generate` / `track` commands' own code and reports.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail};
use clap::{Args, ValueEnum};

use super::generate::{self, DeviceArg};
use super::track;
use crate::batch::status::{self, JobState};
use crate::batch::{job, run_shard, Defaults, JobArgs, Options, Shard};
use crate::generate::run::ModelCache;

/// Arguments of `proxypose batch` (its help text is on `Command::Batch`).
#[derive(Debug, Clone, Args)]
pub struct BatchArgs {
    /// The jobs file (one JSON object a line; see above).
    #[arg(value_name = "JOBS.jsonl", required_unless_present = "status")]
    pub jobs: Option<PathBuf>,
    /// The batch folder: DIR/ID/ per job, DIR/status/ the records.
    #[arg(long, value_name = "DIR", required_unless_present = "status")]
    pub out: Option<PathBuf>,
    /// Run shard I of N (I from 0): the jobs whose place in the file
    /// (0-based) is I modulo N. Default: the Slurm array task's,
    /// (SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN) / SLURM_ARRAY_TASK_STEP
    /// of SLURM_ARRAY_TASK_COUNT, so one sbatch line serves any array size;
    /// outside an array, every job.
    #[arg(long, value_name = "I/N", value_parser = Shard::parse)]
    pub shard: Option<Shard>,
    /// Redo the shard's jobs whose outputs are complete (each folder is
    /// replaced whole once its job is done again) and those that failed.
    #[arg(long)]
    pub force: bool,
    /// Also run the jobs whose latest attempt failed (by default they are
    /// skipped, so that a missing video does not cost an allocation each
    /// resubmission).
    #[arg(long, conflicts_with = "force")]
    pub retry_failed: bool,
    /// The model folder of generate jobs that name none.
    #[arg(long, value_name = "DIR")]
    pub models: Option<PathBuf>,
    /// Where generate jobs that name none run their graphs.
    #[arg(long, value_enum)]
    pub device: Option<DeviceArg>,
    /// Instead of running: print the totals of the batch folder DIR (done,
    /// failed, interrupted, and with JOBS.jsonl pending) and each failed
    /// or interrupted job with its error.
    #[arg(long, value_name = "DIR",
          conflicts_with_all = ["out", "shard", "force", "retry_failed", "models", "device"])]
    pub status: Option<PathBuf>,
}

pub(super) fn run(a: &BatchArgs) -> anyhow::Result<()> {
    if let Some(dir) = &a.status {
        return print_status(dir, a.jobs.as_deref());
    }
    let (Some(jobs_path), Some(out)) = (&a.jobs, &a.out) else {
        bail!("give JOBS.jsonl and --out DIR (or --status DIR)");
    };
    if out.exists() && !out.is_dir() {
        bail!("{}: --out is a file, expected a folder", out.display());
    }
    let defaults = Defaults {
        models: a.models.clone(),
        device: a
            .device
            .and_then(|d| d.to_possible_value())
            .map(|v| v.get_name().to_string()),
    };
    let jobs = job::load(jobs_path, &defaults)?;
    let shard = match a.shard {
        Some(s) => s,
        None => Shard::from_slurm(|k| std::env::var(k).ok())
            .map_err(|e| anyhow!("{e}"))?
            .unwrap_or(Shard::WHOLE),
    };
    let opts = Options {
        force: a.force,
        retry_failed: a.retry_failed,
    };
    // One cache for the whole shard: the sessions are opened by the first
    // generate job and reused by every later one with the same model folder
    // and device.
    let mut cache = ModelCache::new();
    let report = run_shard(out, &jobs, shard, opts, |job, folder| {
        match job.args_in(folder).map_err(|e| anyhow!("{e}"))? {
            JobArgs::Generate(g) => generate::run_cached(&g, &mut cache),
            JobArgs::Track(t) => track::run(&t),
        }
    })?;
    let loads = match cache.loads() {
        0 => "not loaded".to_string(),
        1 => "loaded once".to_string(),
        n => format!("loaded {n} times"),
    };
    println!(
        "shard {shard}: {} done, {} failed, {} skipped of {} jobs; model {loads}",
        report.done.len(),
        report.failed.len(),
        report.skipped.len(),
        report.jobs
    );
    if !report.failed.is_empty() {
        let ids: Vec<&str> = report.failed.iter().map(|(id, _)| id.as_str()).collect();
        bail!(
            "{}: {} of shard {shard}'s {} jobs failed ({}); their errors are in {} and \
             `proxypose batch --status {}` lists them",
            out.display(),
            ids.len(),
            report.jobs,
            ids.join(", "),
            report.status_file.display(),
            out.display()
        );
    }
    Ok(())
}

/// `--status DIR [JOBS.jsonl]`: the totals, then the failed and the
/// interrupted jobs, one line each.
fn print_status(dir: &Path, jobs: Option<&Path>) -> anyhow::Result<()> {
    if !status::status_dir(dir).is_dir() {
        bail!(
            "{}: no status folder {} (not a proxypose batch folder, or nothing ran yet)",
            dir.display(),
            status::status_dir(dir).display()
        );
    }
    let records = status::read_all(dir)?;
    let ids = jobs.map(job::read_ids).transpose()?;
    let states = status::job_states(dir, &records, ids.as_deref());
    let count = |f: fn(&JobState) -> bool| states.iter().filter(|(_, s)| f(s)).count();
    let done = count(|s| matches!(s, JobState::Done));
    let failed = count(|s| matches!(s, JobState::Failed(_)));
    let interrupted = count(|s| matches!(s, JobState::Interrupted(_)));
    let pending = count(|s| matches!(s, JobState::Pending));
    println!(
        "{}: {} jobs: {done} done, {failed} failed, {interrupted} interrupted, {pending} \
         pending",
        dir.display(),
        states.len()
    );
    for (id, state) in &states {
        match state {
            JobState::Failed(r) => println!(
                "failed: {id}: {} (shard {}, {}, {})",
                r.error.as_deref().unwrap_or("no message"),
                r.shard,
                r.host,
                r.time
            ),
            JobState::Interrupted(r) => println!(
                "interrupted: {id}: started {} on {} (shard {}, pid {}) and never finished \
                 (killed, pre-empted, or still running)",
                r.time, r.host, r.shard, r.pid
            ),
            _ => {}
        }
    }
    Ok(())
}
