//! The `proxypose` command line: argument definitions (clap) and one module per
//! command. Every failure ends as one line on stderr,
//! `proxypose: error: FILE: what went wrong`, and exit code 1; usage errors are
//! clap's (exit code 2).

pub mod args;
mod batch;
pub mod bundle;
mod chain;
pub(crate) mod demo;
pub mod depth;
mod eval;
mod generate;
mod generate_windows;
mod init;
mod page;
mod points;
mod render;
mod track;

use std::path::Path;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use proxypose_solver::TrackFile;

pub use batch::BatchArgs;
pub use bundle::BundleArgs;
pub use chain::ChainArgs;
pub use demo::DemoArgs;
pub use eval::EvalArgs;
pub use generate::GenerateArgs;
pub use init::InitArgs;
pub use page::PageArgs;
pub use render::RenderArgs;
pub use track::TrackArgs;

/// 6-DoF tracking of a coloured proxy cube in a video.
///
/// A proxy video shows a coloured cube that moves like the surface under one
/// marked pixel of a source video. `proxypose track` finds the cube's faces in
/// every frame, solves its pose and smooths the sequence; the other commands
/// make, compare and combine such tracks. Lengths are in scene units (the
/// cube centre starts at depth 1), pixels are image pixels with their centres
/// at integer coordinates, angles are degrees unless an option says otherwise.
#[derive(Debug, Parser)]
#[command(
    name = "proxypose",
    version,
    propagate_version = true,
    max_term_width = 100
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Track the proxy cube through a video and write its poses.
    Track(Box<TrackArgs>),
    /// Jointly refine tracks of several proxies of one rigid surface
    /// (multi-query bundle adjustment).
    Bundle(BundleArgs),
    /// Chain the proxies of consecutive generation windows of one long video
    /// into one track.
    Chain(ChainArgs),
    /// Render a proxy video from a pose track or a ground truth.
    Render(RenderArgs),
    /// Render the canonical first proxy frame of a query pixel.
    Init(InitArgs),
    /// Compare a track with ground truth (ATE, ARE, RPE, 2D-dist, ADD).
    Eval(EvalArgs),
    /// Track the bundled example proxy video and score it against its ground
    /// truth.
    Demo(DemoArgs),
    /// Generate a proxy video from a source video and a marked pixel with the
    /// ONNX export of the ProxyPose diffusion model (ONNX Runtime).
    Generate(Box<GenerateArgs>),
    /// Write a static results page: the tracks, their proxy and source
    /// videos, and the <proxypose-viewer> element that shows them.
    Page(PageArgs),
    /// Run the jobs of a jobs file (generate or re-solve, one JSON object a
    /// line), one shard per process or Slurm array task, resumable.
    ///
    /// JOBS.jsonl holds one JSON object a line. A generate job: {"id": "cup",
    /// "video": "cup.mp4", "query": [300, 200], "models": "models/", ...} (or
    /// "points": "points.json" instead of "query"); a re-solve job: {"id":
    /// "cup-again", "proxy": "cup/proxy.mp4", ...}. Every other key is an
    /// option of `proxypose generate` (of `track` for a "proxy" job) without
    /// its dashes ("fov_deg": 50, "pad_short": true, "seed": 3; for a proxy
    /// job "principal_point": [256, 256]); relative paths are relative to
    /// the jobs file's folder.
    /// The outputs are batch's to name, in DIR/ID/: a query job writes
    /// proxy.mp4, and with "track": true track.json, "vis": true
    /// overlay.mp4, "save_inputs": true inputs/; a points job proxies/,
    /// tracks/, overlays/, inputs/ (the GROUP-K files of `generate
    /// --points`); a proxy job track.json, and with "csv", "tum", "vis",
    /// "timing": true track.csv, track.tum, overlay.mp4, timing.json. The
    /// whole file is checked before any job runs.
    ///
    /// A job is built in DIR/.ID.partial/ and renamed to DIR/ID/ when
    /// complete, so DIR/ID/ exists only whole; a job whose folder exists is
    /// skipped (--force redoes it), so a resubmitted or pre-empted array
    /// redoes only what is missing. A failing job is recorded and the shard
    /// goes on; the process then exits with status 1. Every event goes to
    /// DIR/status/I-of-N.jsonl. The model is loaded once per process. See
    /// docs/batch.md.
    Batch(Box<BatchArgs>),
}

/// Runs one parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Track(a) => track::run(&a),
        Command::Bundle(a) => bundle::run(&a),
        Command::Chain(a) => chain::run(&a),
        Command::Render(a) => render::run(&a),
        Command::Init(a) => init::run(&a),
        Command::Eval(a) => eval::run(&a),
        Command::Demo(a) => demo::run(&a),
        Command::Generate(a) => generate::run(&a),
        Command::Page(a) => page::run(&a),
        Command::Batch(a) => batch::run(&a),
    }
}

/// The text of a caught panic (its `&str` or `String` payload).
pub(crate) fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// The binary's entry point: parses the arguments (clap exits 2 on a usage
/// error), runs, and turns any error, or a panic, into one line and exit code 1.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    // Ctrl-C or a scheduler's SIGTERM: outputs half written are removed and
    // finished ones kept, so that a rerun redoes exactly what is missing.
    // Exit status 128 + the signal's number, as a shell reports it.
    let _ = ctrlc::set_handler(|| {
        let n = crate::video::remove_partial_outputs();
        eprintln!(
            "\nproxypose: interrupted: {n} output(s) being written were removed; finished outputs \
             are kept"
        );
        std::process::exit(130);
    });
    // The default hook would print a multi-line report; the message goes out
    // below as the one error line instead.
    std::panic::set_hook(Box::new(|_| {}));
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run(cli)));
    let message = match outcome {
        Ok(Ok(())) => return ExitCode::SUCCESS,
        Ok(Err(e)) => format!("{e:#}"),
        Err(panic) => {
            let what = panic_message(panic.as_ref());
            // `proxypose eval ... | head`: the reader went away. Like other
            // Unix tools, stop quietly with SIGPIPE's exit status (128 + 13).
            if what.starts_with("failed printing to stdout") && what.contains("Broken pipe") {
                return ExitCode::from(141);
            }
            format!("internal error (please report): {what}")
        }
    };
    eprintln!("proxypose: error: {}", one_line(&message));
    ExitCode::from(1)
}

/// Joins a multi-line message into one line.
pub(crate) fn one_line(s: &str) -> String {
    s.split('\n')
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

/// Turns a typed error whose message already names its file and cause into an
/// [`anyhow::Error`] of that one message (`{:#}` would repeat the causes).
pub(crate) trait Flat<T> {
    fn flat(self) -> anyhow::Result<T>;
}

impl<T, E: std::fmt::Display> Flat<T> for Result<T, E> {
    fn flat(self) -> anyhow::Result<T> {
        self.map_err(|e| anyhow::anyhow!("{e}"))
    }
}

/// Reads and checks a `proxypose.track/1` file.
pub fn load_track(path: &Path) -> anyhow::Result<TrackFile> {
    let text = args::read_text(path)?;
    let tf: TrackFile = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a proxypose.track/1 file", path.display()))?;
    tf.validate().map_err(|e| {
        anyhow::anyhow!("{}: {}", path.display(), crate::pipeline::solve_reason(&e))
    })?;
    Ok(tf)
}

/// A progress bar on stderr; hidden when stderr is not a terminal (indicatif
/// draws only to a terminal).
fn progress_bar(len: Option<u64>, what: &str) -> ProgressBar {
    let bar = match len {
        Some(n) if n > 0 => ProgressBar::new(n),
        _ => ProgressBar::no_length(),
    };
    let style = ProgressStyle::with_template(
        "{prefix:>8} [{bar:30}] {pos}/{len} frames  {per_sec}  eta {eta}",
    )
    .unwrap_or_else(|_| ProgressStyle::default_bar())
    .progress_chars("=> ");
    bar.set_style(style);
    bar.set_prefix(what.to_string());
    bar
}
