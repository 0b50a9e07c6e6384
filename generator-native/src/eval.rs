//! Scoring a track against ground truth: the numbers `proxypose eval` prints
//! and the Python package's `proxypose.evaluate` returns, computed here once
//! so that both shells give the same ones.

use std::path::Path;

use anyhow::bail;
use proxypose_solver::metrics::{evaluate, EvalOptions, Metrics};
use proxypose_solver::track_file::FileIntrinsics;
use proxypose_solver::TrackFile;

use crate::gt::GroundTruth;

/// Metrics of a track against its ground truth, with the suspect-flag counts.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// The paper's metrics (over all frames; lengths in scene units and mm).
    pub metrics: Metrics,
    /// Frames the track flags suspect.
    pub suspect: usize,
    /// Frames whose rotation error exceeds the threshold.
    pub above: usize,
    /// Of those, how many the track flags suspect.
    pub above_flagged: usize,
}

/// Whether two cameras see the same view: one field of view and principal
/// point relative to the image (so a track of a resized video still compares).
fn same_view(a: &FileIntrinsics, b: &FileIntrinsics) -> bool {
    let (aw, ah) = (f64::from(a.width), f64::from(a.height));
    let (bw, bh) = (f64::from(b.width), f64::from(b.height));
    let rel = |x: f64, y: f64| (x - y).abs() <= 1e-3 * x.abs().max(y.abs());
    // Within a pixel of the smaller image: centres at w/2 and (w - 1)/2 agree.
    let px = 1.0 / aw.min(bw).min(ah).min(bh);
    rel(a.fx / aw, b.fx / bw)
        && rel(a.fy / ah, b.fy / bh)
        && (a.cx / aw - b.cx / bw).abs() <= px
        && (a.cy / ah - b.cy / bh).abs() <= px
}

fn describe(k: &FileIntrinsics) -> String {
    format!(
        "{}x{}, fx {:.3}, fy {:.3}, centre ({:.2}, {:.2})",
        k.width, k.height, k.fx, k.fy, k.cx, k.cy
    )
}

/// Evaluates `track` against `gt` on every frame; `what` and `gt_path` name
/// the track and the ground truth in errors.
pub fn evaluate_track(
    track: &TrackFile,
    gt: &GroundTruth,
    rot_threshold_deg: f64,
    what: &Path,
    gt_path: &Path,
) -> anyhow::Result<Evaluation> {
    // Scale is aligned at frame 1, so both depths there must be positive.
    for (path, z) in [(gt_path, gt.frames[0].t[2]), (what, track.frames[0].t[2])] {
        if z.is_nan() || z <= 0.0 {
            bail!(
                "{}: frame 0: the cube is at or behind the camera (depth {z}); the first frame's depth sets the scale",
                path.display()
            );
        }
    }
    if track.frames.len() != gt.frames.len() {
        bail!(
            "{}: the track has {} frames but the ground truth has {}",
            what.display(),
            track.frames.len(),
            gt.frames.len()
        );
    }
    let metrics = evaluate(
        &track.poses(),
        &gt.poses(),
        &gt.camera(),
        &EvalOptions {
            rot_threshold_deg,
            mask: None,
            vertices: gt.cube().vertices().to_vec(),
        },
    )
    .map_err(|e| anyhow::anyhow!("{}: {}", what.display(), crate::pipeline::solve_reason(&e)))?;
    let above: Vec<usize> = metrics
        .per_frame
        .iter()
        .filter(|e| e.rot_deg.is_some_and(|r| r > rot_threshold_deg))
        .map(|e| e.index)
        .collect();
    Ok(Evaluation {
        suspect: track.frames.iter().filter(|f| f.suspect).count(),
        above_flagged: above.iter().filter(|&&i| track.frames[i].suspect).count(),
        above: above.len(),
        metrics,
    })
}

impl Evaluation {
    /// The metrics as one JSON object (`proxypose eval --json`): the
    /// [`Metrics`] fields (with per-frame errors), then `suspect_frames`,
    /// `frames_above_threshold` and `frames_above_threshold_suspect`.
    pub fn to_json_value(&self) -> serde_json::Result<serde_json::Value> {
        let mut v = serde_json::to_value(&self.metrics)?;
        if let Some(o) = v.as_object_mut() {
            o.insert("suspect_frames".into(), self.suspect.into());
            o.insert("frames_above_threshold".into(), self.above.into());
            o.insert(
                "frames_above_threshold_suspect".into(),
                self.above_flagged.into(),
            );
        }
        Ok(v)
    }
}

/// The warning to give when `track` was solved in another camera than the
/// ground truth's (`what` and `gt_path` name the two files), or `None` when
/// both see the same view. The track is scored all the same: that is how a
/// wrong camera shows.
pub fn camera_mismatch(
    track: &TrackFile,
    gt: &GroundTruth,
    what: &Path,
    gt_path: &Path,
) -> Option<String> {
    (!same_view(&track.intrinsics, &gt.intrinsics)).then(|| {
        format!(
            "{}: its camera ({}) is not that of the ground truth {} ({}); the poses were solved in another camera",
            what.display(),
            describe(&track.intrinsics),
            gt_path.display(),
            describe(&gt.intrinsics)
        )
    })
}
