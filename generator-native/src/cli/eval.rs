//! `proxypose eval`: a track against ground truth.

use std::path::PathBuf;

use clap::Args;

use super::{load_track, Flat};
use crate::eval::camera_mismatch;
pub use crate::eval::{evaluate_track, Evaluation};
use crate::gt::GroundTruth;

/// Arguments of `proxypose eval`.
#[derive(Debug, Clone, Args)]
pub struct EvalArgs {
    /// The predicted track (proxypose.track/1 JSON, as `proxypose track` writes).
    #[arg(long, value_name = "FILE")]
    pub pred: PathBuf,
    /// The ground truth (gt.json: intrinsics, cube_edge, and per frame R and t).
    #[arg(long, value_name = "FILE")]
    pub gt: PathBuf,
    /// Print the metrics as one JSON object (with per-frame errors) instead of
    /// a table.
    #[arg(long)]
    pub json: bool,
    /// Rotation error above which a frame counts as failed, degrees.
    #[arg(long, value_name = "DEG", default_value_t = 5.0, value_parser = super::args::non_negative)]
    pub rot_threshold_deg: f64,
}

/// Prints the metrics table and the suspect-flag counts.
pub fn print_table(e: &Evaluation) {
    for (name, value, unit) in e.metrics.table_rows() {
        println!("  {name:<22} {value:>10.3} {unit}");
    }
    println!(
        "  suspect frames: {} of {}; frames with rotation error > {} deg: {}, of which flagged suspect: {}",
        e.suspect,
        e.metrics.frames,
        e.metrics.rot_threshold_deg,
        e.above,
        e.above_flagged
    );
}

pub(super) fn run(a: &EvalArgs) -> anyhow::Result<()> {
    let track = load_track(&a.pred)?;
    let gt = GroundTruth::load(&a.gt).flat()?;
    // Scored all the same (that is how a wrong camera shows), but said.
    if let Some(w) = camera_mismatch(&track, &gt, &a.pred, &a.gt) {
        eprintln!("proxypose: warning: {w}");
    }
    let e = evaluate_track(&track, &gt, a.rot_threshold_deg, &a.pred, &a.gt)?;
    if a.json {
        let v = e.to_json_value()?;
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "{} against {} ({} frames)",
            a.pred.display(),
            a.gt.display(),
            e.metrics.frames
        );
        print_table(&e);
    }
    Ok(())
}
