//! `proxypose batch`: many generate/track jobs from a jobs file, spread
//! over the tasks of a Slurm array (or any set of processes) and
//! restartable.
//!
//! - [`job`]: the jobs file (one JSON object a line), each job checked by its
//!   command's own argument parser before any job runs;
//! - [`shard`]: which jobs a process takes (index modulo shard count), from
//!   `--shard I/N` or the Slurm array task's variables;
//! - [`status`]: the per-shard status files and the state of each job;
//! - [`run`]: a shard's loop: skip what is complete, build each job in a
//!   hidden partial folder, rename it into `DIR/ID/` when whole, record.
//!
//! What runs a job (the model kept loaded between jobs) is the command
//! line's (`cli/batch.rs`); this module does not know how a job is run.

pub mod job;
pub mod run;
pub mod shard;
pub mod status;

pub use job::{Defaults, Job, JobArgs, JobKind};
pub use run::{run_shard, Options, Report};
pub use shard::Shard;
