//! Evaluation of a predicted pose track against ground truth (paper Sec. 4,
//! "Metrics", and Supp. D; docs/conventions.md, Evaluation).
//!
//! Protocol: both tracks are compared relative to their first frame, with the
//! predicted depth scale aligned at that frame ([`align`]). The tracked point is
//! the cube centre, i.e. the pose's translation. Scene units are those of the
//! tracks; the project's convention puts the first-frame centre at depth 1 and
//! takes that as 1 m, so millimetre figures are 1000 × scene units
//! ([`MM_PER_UNIT`]).
//!
//! Frame indices in this module are 0-based ("frame 1" of the paper is index 0).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::error::SolveError;
use crate::pose::{rotation_angle, so3_log, Pose};

/// Millimetres per scene unit: the first-frame depth (1 scene unit) is taken as 1 m.
pub const MM_PER_UNIT: f64 = 1000.0;

/// Default threshold of [`Metrics::frac_rot_above`], degrees.
pub const DEFAULT_ROT_THRESHOLD_DEG: f64 = 5.0;

/// How far a rotation matrix may be from orthonormal before it is rejected
/// (Frobenius norm of `R Rᵀ − I` and `|det R − 1|`). Loose on purpose: tracks
/// read from files with a few significant digits are still rotations.
const ROTATION_TOL: f64 = 1e-3;

/// Points closer to the camera plane than this (scene units) have no usable
/// projection.
const MIN_DEPTH: f64 = 1e-9;

/// Options of [`evaluate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalOptions {
    /// Rotation error above which a frame counts in [`Metrics::frac_rot_above`],
    /// degrees (default 5).
    pub rot_threshold_deg: f64,
    /// Which frames enter the means: `mask[n] == true` keeps frame `n`; `None`
    /// keeps all. A consecutive pair enters the RPE means only when both of its
    /// frames are kept. Alignment always uses frame 0, kept or not.
    pub mask: Option<Vec<bool>>,
    /// Model vertices in the cube frame, scene units (e.g. [`crate::Cube::vertices`]),
    /// for ADD and ADD-S; empty skips them.
    pub vertices: Vec<Vector3<f64>>,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            rot_threshold_deg: DEFAULT_ROT_THRESHOLD_DEG,
            mask: None,
            vertices: Vec::new(),
        }
    }
}

/// A mask for [`EvalOptions::mask`] that keeps every frame of an `n_frames`-frame
/// track except the 0-based `excluded` ones (e.g. a ground truth's dropped frames).
pub fn mask_excluding(n_frames: usize, excluded: &[usize]) -> Result<Vec<bool>, SolveError> {
    let mut mask = vec![true; n_frames];
    for &i in excluded {
        *mask.get_mut(i).ok_or_else(|| {
            SolveError::InvalidInput(format!(
                "excluded frame {i} is outside a track of {n_frames} frames"
            ))
        })? = false;
    }
    Ok(mask)
}

/// Errors of one frame after alignment. Every field but `index` and `included`
/// is `None` for a frame left out by the mask.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameError {
    /// Frame index, 0-based.
    pub index: usize,
    /// Whether the frame entered the means.
    pub included: bool,
    /// Geodesic angle between the aligned predicted and true rotations, degrees.
    pub rot_deg: Option<f64>,
    /// Distance between the aligned predicted and true cube centres, scene units.
    pub trans: Option<f64>,
    /// Pixel distance between the projected centres; also `None` when either
    /// centre is not in front of the camera.
    pub dist_2d_px: Option<f64>,
    /// RPE-t of the pair (`index − 1`, `index`), scene units; `None` at frame 0
    /// and where either frame of the pair is left out.
    pub rpe_t: Option<f64>,
    /// RPE-r of the pair (`index − 1`, `index`), degrees; `None` as for `rpe_t`.
    pub rpe_r_deg: Option<f64>,
    /// ADD of this frame, scene units; `None` without model vertices.
    pub add: Option<f64>,
    /// ADD-S of this frame, scene units; `None` without model vertices.
    pub add_s: Option<f64>,
}

/// Accuracy of a predicted track against ground truth. Means are over the frames
/// (or consecutive pairs) that the mask keeps; a mean over nothing is 0 with its
/// count 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// ATE: `mean_n ‖t'_n − t_gt,n‖`, the aligned cube centre's position error,
    /// scene units.
    pub ate: f64,
    /// [`Metrics::ate`] in millimetres.
    pub ate_mm: f64,
    /// ARE: `mean_n angle(R'_n R_gt,nᵀ)`, geodesic rotation error, degrees.
    pub are_deg: f64,
    /// RPE-t: `mean_n ‖(t'_{n+1} − t'_n) − (t_gt,n+1 − t_gt,n)‖`, error of the
    /// centre's frame-to-frame displacement in the camera frame, scene units.
    pub rpe_t: f64,
    /// [`Metrics::rpe_t`] in millimetres.
    pub rpe_t_mm: f64,
    /// RPE-r: `mean_n angle(ΔR'_n ΔR_gt,nᵀ)` with `ΔR_n = R_{n+1} R_nᵀ`, error of
    /// the frame-to-frame rotation, degrees.
    pub rpe_r_deg: f64,
    /// 2D-dist: `mean_n ‖π(t'_n) − π(t_gt,n)‖` with `π` the camera projection,
    /// pixels; over the kept frames where both centres are in front of the camera.
    pub dist_2d_px: f64,
    /// Largest rotation error of a kept frame, degrees.
    pub max_rot_err_deg: f64,
    /// Fraction (0..1) of kept frames whose rotation error exceeds
    /// [`Metrics::rot_threshold_deg`].
    pub frac_rot_above: f64,
    /// The threshold behind [`Metrics::frac_rot_above`], degrees.
    pub rot_threshold_deg: f64,
    /// ADD: mean over kept frames of `mean_i ‖T'_n X_i − T_gt,n X_i‖`, scene
    /// units; `None` without model vertices.
    pub add: Option<f64>,
    /// ADD-S: mean over kept frames of `mean_i min_j ‖T'_n X_i − T_gt,n X_j‖`,
    /// scene units; `None` without model vertices.
    pub add_s: Option<f64>,
    /// Depth scale `s = z_gt,0 / z_pred,0` applied to the predicted translations.
    pub scale: f64,
    /// Kept frames (the count behind the per-frame means).
    pub frames: usize,
    /// Kept consecutive pairs (the count behind the RPE means).
    pub pairs: usize,
    /// Kept frames that entered the 2D-dist mean.
    pub frames_2d: usize,
    /// One entry per frame, kept or not.
    pub per_frame: Vec<FrameError>,
}

impl Metrics {
    /// `(name, value, unit)` rows for printing a summary table; lengths in mm.
    pub fn table_rows(&self) -> Vec<(&'static str, f64, &'static str)> {
        let mut rows = vec![
            ("ATE", self.ate_mm, "mm"),
            ("ARE", self.are_deg, "deg"),
            ("RPE-t", self.rpe_t_mm, "mm"),
            ("RPE-r", self.rpe_r_deg, "deg"),
            ("2D-dist", self.dist_2d_px, "px"),
            ("max rot err", self.max_rot_err_deg, "deg"),
            ("rot err > threshold", 100.0 * self.frac_rot_above, "%"),
        ];
        if let Some(add) = self.add {
            rows.push(("ADD", add * MM_PER_UNIT, "mm"));
        }
        if let Some(add_s) = self.add_s {
            rows.push(("ADD-S", add_s * MM_PER_UNIT, "mm"));
        }
        rows
    }
}

/// A predicted track brought into the ground truth's first frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alignment {
    /// Aligned predicted poses `T'_n`, one per frame; `T'_0 = T_gt,0`.
    pub poses: Vec<Pose>,
    /// Depth scale `s = z_gt,0 / z_pred,0` applied to the predicted translations.
    pub scale: f64,
}

/// Aligns `pred` to `gt` at frame 0 (docs/conventions.md, Evaluation): the
/// predicted translations are
/// scaled by `s = z_gt,0 / z_pred,0` (a monocular track knows depth only up to
/// scale), then `T'_n = T_n T_0⁻¹ T_gt,0`, so the predicted motion relative to
/// frame 0 (in the camera frame) is replayed from the true first pose.
///
/// Consequence worth knowing: `T_n ↦ T_n A` for a constant rigid `A` changes
/// nothing here except through `s` (the `A` cancels in `T_n T_0⁻¹`).
///
/// Errors: empty or different-length tracks, non-finite or non-rotation poses,
/// and a first-frame depth `<= 0` in either track.
pub fn align(pred: &[Pose], gt: &[Pose]) -> Result<Alignment, SolveError> {
    check_tracks(pred, gt)?;
    let (p0, g0) = (pred[0], gt[0]);
    if p0.t.z <= 0.0 || g0.t.z <= 0.0 {
        return Err(SolveError::InvalidInput(format!(
            "first-frame depths must be positive to align scale (predicted {}, ground truth {})",
            p0.t.z, g0.t.z
        )));
    }
    let scale = g0.t.z / p0.t.z;
    let scaled = |p: &Pose| Pose::new(p.r, p.t * scale);
    // Right factor shared by every frame: T_0⁻¹ T_gt,0 (with T_0 scaled).
    let anchor = scaled(&p0).inverse().compose(&g0);
    let poses = pred.iter().map(|p| scaled(p).compose(&anchor)).collect();
    Ok(Alignment { poses, scale })
}

/// Evaluates `pred` against `gt` after [`align`]; see [`Metrics`] for the
/// formulas. `k` projects the centres for 2D-dist.
///
/// Errors: as [`align`], plus unusable intrinsics, a mask of the wrong length or
/// that keeps no frame, a non-finite or negative threshold, non-finite vertices.
pub fn evaluate(
    pred: &[Pose],
    gt: &[Pose],
    k: &Intrinsics,
    opts: &EvalOptions,
) -> Result<Metrics, SolveError> {
    k.validate()?;
    let aligned = align(pred, gt)?;
    let n = gt.len();
    let keep = match &opts.mask {
        Some(m) if m.len() != n => {
            return Err(SolveError::InvalidInput(format!(
                "mask has {} entries for {n} frames",
                m.len()
            )))
        }
        Some(m) => m.clone(),
        None => vec![true; n],
    };
    if !keep.iter().any(|&b| b) {
        return Err(SolveError::InvalidInput("mask excludes every frame".into()));
    }
    if !(opts.rot_threshold_deg.is_finite() && opts.rot_threshold_deg >= 0.0) {
        return Err(SolveError::InvalidInput(format!(
            "rotation threshold must be a non-negative number of degrees, got {}",
            opts.rot_threshold_deg
        )));
    }
    check_vertices(&opts.vertices, true)?;
    let with_add = !opts.vertices.is_empty();
    let p = &aligned.poses;

    let mut per_frame = Vec::with_capacity(n);
    for i in 0..n {
        if !keep[i] {
            per_frame.push(FrameError {
                index: i,
                included: false,
                rot_deg: None,
                trans: None,
                dist_2d_px: None,
                rpe_t: None,
                rpe_r_deg: None,
                add: None,
                add_s: None,
            });
            continue;
        }
        let dist_2d_px = (p[i].t.z > MIN_DEPTH && gt[i].t.z > MIN_DEPTH)
            .then(|| (k.project(&p[i].t) - k.project(&gt[i].t)).norm());
        let (rpe_t, rpe_r_deg) = if i > 0 && keep[i - 1] {
            let dt = (p[i].t - p[i - 1].t) - (gt[i].t - gt[i - 1].t);
            let dr_pred = p[i].r * p[i - 1].r.transpose();
            let dr_gt = gt[i].r * gt[i - 1].r.transpose();
            (
                Some(dt.norm()),
                Some(rotation_angle(&dr_pred, &dr_gt).to_degrees()),
            )
        } else {
            (None, None)
        };
        let (add, add_s) = if with_add {
            let (a, s) = pose_add(&p[i], &gt[i], &opts.vertices);
            (Some(a), Some(s))
        } else {
            (None, None)
        };
        per_frame.push(FrameError {
            index: i,
            included: true,
            rot_deg: Some(rotation_angle(&p[i].r, &gt[i].r).to_degrees()),
            trans: Some((p[i].t - gt[i].t).norm()),
            dist_2d_px,
            rpe_t,
            rpe_r_deg,
            add,
            add_s,
        });
    }

    let rot: Vec<f64> = per_frame.iter().filter_map(|f| f.rot_deg).collect();
    let ate = mean(per_frame.iter().filter_map(|f| f.trans)).0;
    let rpe_t = mean(per_frame.iter().filter_map(|f| f.rpe_t));
    let (dist_2d_px, frames_2d) = mean(per_frame.iter().filter_map(|f| f.dist_2d_px));
    let above = rot.iter().filter(|&&e| e > opts.rot_threshold_deg).count();
    Ok(Metrics {
        ate,
        ate_mm: ate * MM_PER_UNIT,
        are_deg: mean(rot.iter().copied()).0,
        rpe_t: rpe_t.0,
        rpe_t_mm: rpe_t.0 * MM_PER_UNIT,
        rpe_r_deg: mean(per_frame.iter().filter_map(|f| f.rpe_r_deg)).0,
        dist_2d_px,
        max_rot_err_deg: rot.iter().copied().fold(0.0, f64::max),
        frac_rot_above: above as f64 / rot.len() as f64,
        rot_threshold_deg: opts.rot_threshold_deg,
        add: with_add.then(|| mean(per_frame.iter().filter_map(|f| f.add)).0),
        add_s: with_add.then(|| mean(per_frame.iter().filter_map(|f| f.add_s)).0),
        scale: aligned.scale,
        frames: rot.len(),
        pairs: rpe_t.1,
        frames_2d,
        per_frame,
    })
}

/// ADD and ADD-S of a whole track after [`align`], scene units, averaged over
/// all frames: `(ADD, ADD-S)` as defined on [`Metrics::add`] and
/// [`Metrics::add_s`]. ADD-S costs `O(V²)` per frame for `V` vertices.
///
/// Errors: as [`align`], plus no vertices or non-finite ones.
pub fn add_metrics(
    pred: &[Pose],
    gt: &[Pose],
    vertices: &[Vector3<f64>],
) -> Result<(f64, f64), SolveError> {
    check_vertices(vertices, false)?;
    let aligned = align(pred, gt)?;
    let per: Vec<(f64, f64)> = aligned
        .poses
        .iter()
        .zip(gt)
        .map(|(p, g)| pose_add(p, g, vertices))
        .collect();
    Ok((
        mean(per.iter().map(|x| x.0)).0,
        mean(per.iter().map(|x| x.1)).0,
    ))
}

/// ADD and ADD-S of one pose pair as given (no alignment), scene units:
/// `mean_i ‖P X_i − G X_i‖` and `mean_i min_j ‖P X_i − G X_j‖`. ADD-S ignores
/// which vertex is which, so it forgives the model's symmetries (a cube turned
/// by 90° about an axis scores 0). `(0, 0)` for no vertices.
pub fn pose_add(pred: &Pose, gt: &Pose, vertices: &[Vector3<f64>]) -> (f64, f64) {
    let moved_gt: Vec<Vector3<f64>> = vertices.iter().map(|x| gt.apply(x)).collect();
    let mut add = 0.0;
    let mut add_s = 0.0;
    for (x, xg) in vertices.iter().zip(&moved_gt) {
        let xp = pred.apply(x);
        add += (xp - xg).norm();
        add_s += moved_gt
            .iter()
            .map(|y| (xp - y).norm_squared())
            .fold(f64::INFINITY, f64::min)
            .sqrt();
    }
    let v = vertices.len().max(1) as f64;
    (add / v, add_s / v)
}

/// Frame-to-frame jitter of one track: how far it departs from constant
/// velocity, the tracker's motion model ([`crate::Velocity`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Jitter {
    /// `sqrt(mean_n ‖t_{n+1} − 2 t_n + t_{n−1}‖²)`, RMS second difference of
    /// the translation, scene units per frame².
    pub trans_rms: f64,
    /// [`Jitter::trans_rms`] in millimetres per frame².
    pub trans_rms_mm: f64,
    /// `sqrt(mean_n ‖ω_n − ω_{n−1}‖²)` with `ω_n = log(R_{n+1} R_nᵀ)` (the
    /// per-frame rotation step as a camera-frame axis-angle vector), RMS change
    /// of angular velocity, degrees per frame².
    pub rot_rms_deg: f64,
    /// Number of second differences (`frames − 2`, or 0 for fewer than 3
    /// frames, where both RMS values are 0).
    pub samples: usize,
}

/// Jitter statistics of a single track (no ground truth, no alignment). A track
/// moving at constant [`crate::Velocity`] scores 0. Non-finite poses give NaN.
pub fn jitter(track: &[Pose]) -> Jitter {
    let steps: Vec<Vector3<f64>> = track
        .windows(2)
        .map(|w| so3_log(&(w[1].r * w[0].r.transpose())))
        .collect();
    let mut t2 = 0.0;
    let mut r2 = 0.0;
    let samples = track.len().saturating_sub(2);
    for n in 1..=samples {
        t2 += (track[n + 1].t - 2.0 * track[n].t + track[n - 1].t).norm_squared();
        r2 += (steps[n] - steps[n - 1]).norm_squared();
    }
    let d = samples.max(1) as f64;
    let trans_rms = (t2 / d).sqrt();
    Jitter {
        trans_rms,
        trans_rms_mm: trans_rms * MM_PER_UNIT,
        rot_rms_deg: (r2 / d).sqrt().to_degrees(),
        samples,
    }
}

/// Mean and count; 0 for an empty sequence.
fn mean(xs: impl Iterator<Item = f64>) -> (f64, usize) {
    let (sum, count) = xs.fold((0.0, 0usize), |(s, c), x| (s + x, c + 1));
    (if count == 0 { 0.0 } else { sum / count as f64 }, count)
}

fn check_tracks(pred: &[Pose], gt: &[Pose]) -> Result<(), SolveError> {
    if pred.is_empty() || gt.is_empty() {
        return Err(SolveError::InvalidInput(format!(
            "tracks must not be empty (predicted {}, ground truth {} frames)",
            pred.len(),
            gt.len()
        )));
    }
    if pred.len() != gt.len() {
        return Err(SolveError::InvalidInput(format!(
            "predicted track has {} frames, ground truth {}",
            pred.len(),
            gt.len()
        )));
    }
    for (name, track) in [("predicted", pred), ("ground-truth", gt)] {
        if let Some(i) = track.iter().position(|p| !p.is_valid(ROTATION_TOL)) {
            return Err(SolveError::InvalidInput(format!(
                "{name} pose of frame {i} is not finite or not a rotation"
            )));
        }
    }
    Ok(())
}

fn check_vertices(vertices: &[Vector3<f64>], allow_empty: bool) -> Result<(), SolveError> {
    if vertices.is_empty() && !allow_empty {
        return Err(SolveError::InvalidInput(
            "ADD needs at least one model vertex".into(),
        ));
    }
    if vertices.iter().any(|v| !v.iter().all(|x| x.is_finite())) {
        return Err(SolveError::InvalidInput(
            "model vertices must be finite".into(),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canonical::canonical_pose;
    use crate::cube::Cube;
    use crate::math;
    use crate::pose::so3_exp;
    use nalgebra::{Matrix3, Vector2};
    use proptest::prelude::*;
    use proptest::test_runner::RngSeed;

    const N: usize = 9;

    fn camera() -> Intrinsics {
        Intrinsics::from_fov_deg(512, 512, 45.0).unwrap()
    }

    /// A moving, turning ground truth starting at the canonical pose of a query,
    /// as the project's test cases do.
    fn gt_track(n: usize) -> Vec<Pose> {
        let first = canonical_pose(&camera(), Vector2::new(300.0, 200.0));
        (0..n)
            .map(|i| {
                let s = i as f64;
                let turn = so3_exp(&(Vector3::new(0.03, -0.05, 0.02) * s));
                let shift = Vector3::new(0.02 * math::sin(0.4 * s), -0.01 * s, 0.015 * s);
                Pose::new(turn * first.r, first.t + shift)
            })
            .collect()
    }

    fn rot_deg(axis: Vector3<f64>, deg: f64) -> Matrix3<f64> {
        so3_exp(&(axis.normalize() * deg.to_radians()))
    }

    fn eval(pred: &[Pose], gt: &[Pose]) -> Metrics {
        evaluate(pred, gt, &camera(), &EvalOptions::default()).unwrap()
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    fn assert_all_zero(m: &Metrics, tol: f64) {
        for (name, v, _) in m.table_rows() {
            assert!(v.abs() < tol, "{name} = {v}");
        }
    }

    #[test]
    fn identical_tracks_score_zero() {
        let gt = gt_track(N);
        let opts = EvalOptions {
            vertices: Cube::new(0.1).vertices().to_vec(),
            ..EvalOptions::default()
        };
        let m = evaluate(&gt, &gt, &camera(), &opts).unwrap();
        assert_all_zero(&m, 1e-9);
        assert_eq!((m.frames, m.pairs, m.frames_2d), (N, N - 1, N));
        assert_eq!(m.scale, 1.0);
        assert_eq!(m.per_frame.len(), N);
        assert!(m.per_frame[0].rpe_t.is_none() && m.per_frame[1].rpe_t.is_some());
    }

    #[test]
    fn translation_offset_after_first_frame() {
        let gt = gt_track(N);
        // 1 cm, not along an axis, so no component is special.
        let offset = Vector3::new(1.0, -2.0, 2.0) / 3.0 * 0.01;
        let pred: Vec<Pose> = gt
            .iter()
            .enumerate()
            .map(|(i, g)| {
                if i == 0 {
                    *g
                } else {
                    Pose::new(g.r, g.t + offset)
                }
            })
            .collect();
        let m = eval(&pred, &gt);
        let n = N as f64;
        assert!(close(m.ate_mm, 10.0 * (n - 1.0) / n, 1e-9), "{}", m.ate_mm);
        // Only the step 0 -> 1 carries the jump.
        assert!(close(m.rpe_t_mm, 10.0 / (n - 1.0), 1e-9), "{}", m.rpe_t_mm);
        assert!(close(m.per_frame[1].rpe_t.unwrap(), 0.01, 1e-12));
        assert!(m.are_deg < 1e-9 && m.rpe_r_deg < 1e-9);
    }

    #[test]
    fn rotation_error_at_one_frame() {
        let gt = gt_track(N);
        let k = 4;
        let err = rot_deg(Vector3::new(1.0, 2.0, -1.0), 2.0);
        let n = N as f64;
        // Error applied in the camera frame and in the cube frame: same angles.
        for r in [err * gt[k].r, gt[k].r * err] {
            let mut pred = gt.clone();
            pred[k].r = r;
            let m = eval(&pred, &gt);
            assert!(close(m.are_deg, 2.0 / n, 1e-9), "{}", m.are_deg);
            // The pairs (k-1, k) and (k, k+1) each see the 2 degrees.
            assert!(close(m.rpe_r_deg, 4.0 / (n - 1.0), 1e-9), "{}", m.rpe_r_deg);
            for f in &m.per_frame[1..] {
                let want = if f.index == k || f.index == k + 1 {
                    2.0
                } else {
                    0.0
                };
                assert!(close(f.rpe_r_deg.unwrap(), want, 1e-9), "{f:?}");
            }
            assert!(close(m.max_rot_err_deg, 2.0, 1e-9));
            assert_eq!(m.frac_rot_above, 0.0);
            assert!(m.ate < 1e-12 && m.rpe_t < 1e-12 && m.dist_2d_px < 1e-9);
            let strict = EvalOptions {
                rot_threshold_deg: 1.0,
                ..EvalOptions::default()
            };
            let m = evaluate(&pred, &gt, &camera(), &strict).unwrap();
            assert!(close(m.frac_rot_above, 1.0 / n, 1e-12));
        }
    }

    #[test]
    fn depth_scaled_prediction_aligns_exactly() {
        let gt = gt_track(N);
        let pred: Vec<Pose> = gt.iter().map(|g| Pose::new(g.r, g.t * 2.0)).collect();
        let m = eval(&pred, &gt);
        assert!(close(m.scale, 0.5, 1e-15));
        assert_all_zero(&m, 1e-9);
    }

    #[test]
    fn constant_right_offset_cancels_except_through_scale() {
        let gt = gt_track(N);
        // A rotation-only A and an A whose shift has no depth at frame 0 leave
        // s = 1, and then T_n T_0⁻¹ = T_gt,n T_gt,0⁻¹: nothing is left to measure,
        // not even that the prediction follows another point of the body.
        let a_rot = Pose::new(rot_deg(Vector3::new(0.3, 1.0, 0.2), 70.0), Vector3::zeros());
        let sideways = gt[0].r.transpose() * Vector3::new(0.03, -0.02, 0.0);
        let a_side = Pose::new(rot_deg(Vector3::x(), 20.0), sideways);
        for a in [a_rot, a_side] {
            let pred: Vec<Pose> = gt.iter().map(|g| g.compose(&a)).collect();
            let m = eval(&pred, &gt);
            assert!(close(m.scale, 1.0, 1e-12));
            assert_all_zero(&m, 1e-9);
        }

        // A shift with depth: s = 1 / 1.1, and only translation suffers. Hand
        // example: GT centre (0.01 i, 0, 1), no rotation; the prediction's centre
        // sits 0.1 deeper, (0.01 i, 0, 1.1). Scaled: (0.01 i / 1.1, 0, 1); aligned:
        // (0.01 i / 1.1, 0, 1). Error 0.01 i (1 - 1 / 1.1) = 0.01 i / 11.
        let gt: Vec<Pose> = (0..N)
            .map(|i| Pose::new(Matrix3::identity(), Vector3::new(0.01 * i as f64, 0.0, 1.0)))
            .collect();
        let a = Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 0.1));
        let pred: Vec<Pose> = gt.iter().map(|g| g.compose(&a)).collect();
        let m = eval(&pred, &gt);
        let n = N as f64;
        assert!(close(m.scale, 1.0 / 1.1, 1e-15));
        assert!(
            close(m.ate, 0.01 / 11.0 * (n - 1.0) / 2.0, 1e-12),
            "{}",
            m.ate
        );
        assert!(close(m.rpe_t, 0.01 / 11.0, 1e-12), "{}", m.rpe_t);
        // At depth 1 the x error maps to fx times itself in pixels.
        let fx = camera().fx;
        assert!(close(m.dist_2d_px, fx * m.ate, 1e-9));
        assert!(m.are_deg < 1e-9 && m.rpe_r_deg < 1e-9);
    }

    #[test]
    fn pixel_offset_of_one_frame() {
        let gt = gt_track(N);
        let k = 5;
        let mut pred = gt.clone();
        pred[k].t.x += 0.004;
        let m = eval(&pred, &gt);
        let want = camera().fx * 0.004 / gt[k].t.z;
        assert!(close(m.per_frame[k].dist_2d_px.unwrap(), want, 1e-9));
        assert!(close(m.dist_2d_px, want / N as f64, 1e-9));
        assert!(close(m.ate, 0.004 / N as f64, 1e-15));
    }

    #[test]
    fn prediction_behind_camera_has_no_pixel_error() {
        let gt = gt_track(N);
        let mut pred = gt.clone();
        pred[3].t.z = -0.5;
        let m = eval(&pred, &gt);
        assert_eq!(m.frames_2d, N - 1);
        assert!(m.per_frame[3].dist_2d_px.is_none());
        assert!(m.per_frame[3].trans.unwrap() > 1.0);
    }

    #[test]
    fn add_of_a_turned_cube() {
        let cube = Cube::new(0.2);
        let v = cube.vertices();
        let h = 0.1;
        let g = Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 1.0));
        // 90 degrees about z: each vertex moves along a chord of its circle of
        // radius h√2, 2 sin(45°) h√2 = 2h, onto another vertex.
        let p = Pose::new(rot_deg(Vector3::z(), 90.0), g.t);
        let (add, add_s) = pose_add(&p, &g, &v);
        assert!(close(add, 2.0 * h, 1e-12) && add_s < 1e-12, "{add} {add_s}");
        // 45 degrees: (h, h, z) goes to (0, h√2, z); nearest vertex (±h, h, z) at
        // h sqrt(1 + (√2 - 1)²) = h sqrt(4 - 2√2).
        let p = Pose::new(rot_deg(Vector3::z(), 45.0), g.t);
        let (add, add_s) = pose_add(&p, &g, &v);
        let chord = 2.0 * math::sin(22.5f64.to_radians()) * h * 2f64.sqrt();
        assert!(close(add, chord, 1e-12), "{add}");
        assert!(
            close(add_s, h * (4.0 - 2.0 * 2f64.sqrt()).sqrt(), 1e-12),
            "{add_s}"
        );

        // On a track, after alignment: one frame turned 90° in the cube frame.
        let gt = gt_track(N);
        let mut pred = gt.clone();
        pred[3].r = gt[3].r * rot_deg(Vector3::x(), 90.0);
        let (add, add_s) = add_metrics(&pred, &gt, &v).unwrap();
        assert!(close(add, 2.0 * h / N as f64, 1e-12) && add_s < 1e-12);
        let opts = EvalOptions {
            vertices: v.to_vec(),
            ..EvalOptions::default()
        };
        let m = evaluate(&pred, &gt, &camera(), &opts).unwrap();
        assert!(close(m.add.unwrap(), add, 1e-15) && close(m.add_s.unwrap(), add_s, 1e-15));
        assert!(close(m.are_deg, 90.0 / N as f64, 1e-9));
        let rows = m.table_rows();
        assert!(rows.iter().any(|r| r.0 == "ADD-S"));
        assert!(!eval(&pred, &gt).table_rows().iter().any(|r| r.0 == "ADD"));
    }

    #[test]
    fn masked_frames_are_skipped_but_listed() {
        let gt = gt_track(N);
        let k = 4;
        let mut pred = gt.clone();
        pred[k] = Pose::new(rot_deg(Vector3::y(), 60.0) * gt[k].r, gt[k].t * 1.5);
        let opts = EvalOptions {
            mask: Some(mask_excluding(N, &[k]).unwrap()),
            vertices: Cube::new(0.1).vertices().to_vec(),
            ..EvalOptions::default()
        };
        let m = evaluate(&pred, &gt, &camera(), &opts).unwrap();
        assert_all_zero(&m, 1e-9);
        assert_eq!((m.frames, m.pairs, m.frames_2d), (N - 1, N - 3, N - 1));
        let f = &m.per_frame[k];
        assert!(!f.included && f.rot_deg.is_none() && f.trans.is_none() && f.add.is_none());
        assert!(m.per_frame[k + 1].included && m.per_frame[k + 1].rpe_t.is_none());
        assert!(m.per_frame[k + 2].rpe_t.is_some());
        // Without the mask the bad frame shows.
        assert!(eval(&pred, &gt).are_deg > 1.0);
        assert!(mask_excluding(N, &[N]).is_err());
    }

    #[test]
    fn rejects_unusable_input() {
        let gt = gt_track(N);
        let k = camera();
        let d = EvalOptions::default();
        assert!(evaluate(&[], &[], &k, &d).is_err());
        assert!(evaluate(&gt[..3], &gt, &k, &d).is_err());
        let mut bad = gt.clone();
        bad[2].t.y = f64::NAN;
        assert!(evaluate(&bad, &gt, &k, &d).is_err());
        assert!(evaluate(&gt, &bad, &k, &d).is_err());
        let mut bad = gt.clone();
        bad[2].r *= 1.1;
        assert!(evaluate(&bad, &gt, &k, &d).is_err());
        let mut behind = gt.clone();
        behind[0].t.z = 0.0;
        assert!(evaluate(&behind, &gt, &k, &d).is_err());
        assert!(align(&gt, &behind).is_err());
        let wrong_mask = EvalOptions {
            mask: Some(vec![true; N - 1]),
            ..EvalOptions::default()
        };
        assert!(evaluate(&gt, &gt, &k, &wrong_mask).is_err());
        let empty_mask = EvalOptions {
            mask: Some(vec![false; N]),
            ..EvalOptions::default()
        };
        assert!(evaluate(&gt, &gt, &k, &empty_mask).is_err());
        let bad_threshold = EvalOptions {
            rot_threshold_deg: f64::NAN,
            ..EvalOptions::default()
        };
        assert!(evaluate(&gt, &gt, &k, &bad_threshold).is_err());
        let bad_k = Intrinsics { fx: -1.0, ..k };
        assert!(evaluate(&gt, &gt, &bad_k, &d).is_err());
        assert!(add_metrics(&gt, &gt, &[]).is_err());
        assert!(add_metrics(&gt, &gt, &[Vector3::new(f64::INFINITY, 0.0, 0.0)]).is_err());
    }

    #[test]
    fn single_frame_track() {
        let gt = gt_track(1);
        let pred = vec![Pose::new(gt[0].r, gt[0].t * 3.0)];
        let m = eval(&pred, &gt);
        assert_all_zero(&m, 1e-12);
        assert_eq!((m.frames, m.pairs), (1, 0));
    }

    #[test]
    fn metrics_round_trip_through_json() {
        let gt = gt_track(N);
        let mut pred = gt.clone();
        pred[2].t.x += 0.01;
        let opts = EvalOptions {
            mask: Some(mask_excluding(N, &[5]).unwrap()),
            ..EvalOptions::default()
        };
        let m = evaluate(&pred, &gt, &camera(), &opts).unwrap();
        let json = serde_json::to_string(&m).unwrap();
        let back: Metrics = serde_json::from_str(&json).unwrap();
        // serde_json's default float parsing may miss the last bit; compare
        // values to a tolerance and the shape exactly.
        assert!(close(back.ate, m.ate, 1e-15) && close(back.dist_2d_px, m.dist_2d_px, 1e-12));
        assert_eq!(
            (back.frames, back.pairs, back.add),
            (m.frames, m.pairs, None)
        );
        for (a, b) in back.per_frame.iter().zip(&m.per_frame) {
            assert_eq!((a.index, a.included), (b.index, b.included));
            assert_eq!(a.trans.is_some(), b.trans.is_some());
            assert_eq!(a.rpe_t.is_some(), b.rpe_t.is_some());
        }
    }

    #[test]
    fn jitter_of_hand_made_tracks() {
        let n = 12;
        let w = Vector3::new(0.02, -0.01, 0.03);
        let v = Vector3::new(0.004, 0.0, -0.002);
        let step = crate::Velocity { w, v };
        let mut smooth = vec![Pose::new(
            rot_deg(Vector3::y(), 30.0),
            Vector3::new(0.0, 0.0, 1.0),
        )];
        for i in 1..n {
            smooth.push(step.predict(&smooth[i - 1]));
        }
        let j = jitter(&smooth);
        assert_eq!(j.samples, n - 2);
        assert!(j.trans_rms < 1e-12 && j.rot_rms_deg < 1e-9, "{j:?}");

        // One interior bump of d: second differences d, -2d, d around it, so
        // RMS = d sqrt(6 / (n - 2)). Rotations about one axis add exactly, so a
        // bump of e degrees in the angle gives e sqrt(6 / (n - 2)) too.
        let (d, e) = (0.003, 1.5);
        let k = 5;
        let bumped: Vec<Pose> = (0..n)
            .map(|i| {
                let bump = if i == k { 1.0 } else { 0.0 };
                let angle = 2.0 * i as f64 + e * bump;
                let t = Vector3::new(0.01 * i as f64 + d * bump, 0.0, 1.0);
                Pose::new(rot_deg(Vector3::new(1.0, 1.0, 0.0), angle), t)
            })
            .collect();
        let j = jitter(&bumped);
        let f = (6.0 / (n - 2) as f64).sqrt();
        assert!(close(j.trans_rms, d * f, 1e-12), "{j:?}");
        assert!(close(j.trans_rms_mm, 1000.0 * d * f, 1e-9));
        assert!(close(j.rot_rms_deg, e * f, 1e-9), "{j:?}");

        let short = jitter(&smooth[..2]);
        assert_eq!(
            (short.samples, short.trans_rms, short.rot_rms_deg),
            (0, 0.0, 0.0)
        );
        assert_eq!(jitter(&[]).samples, 0);
    }

    // ---- invariances -------------------------------------------------------

    fn vec3(r: f64) -> impl Strategy<Value = Vector3<f64>> {
        (-r..r, -r..r, -r..r).prop_map(|(a, b, c)| Vector3::new(a, b, c))
    }

    fn rigid(rot: f64, trans: f64) -> impl Strategy<Value = Pose> {
        (vec3(rot), vec3(trans)).prop_map(|(w, t)| Pose::from_axis_angle(w, t))
    }

    /// A ground truth in front of the camera and a noisy prediction of it.
    fn tracks() -> impl Strategy<Value = (Vec<Pose>, Vec<Pose>)> {
        (3usize..10)
            .prop_flat_map(|n| {
                (
                    prop::collection::vec((vec3(3.0), vec3(0.3), 0.7..2.0f64), n),
                    prop::collection::vec((vec3(0.2), vec3(0.05)), n),
                )
            })
            .prop_map(|(g, noise)| {
                let gt: Vec<Pose> = g
                    .iter()
                    .map(|(w, t, z)| Pose::from_axis_angle(*w, Vector3::new(t.x, t.y, *z)))
                    .collect();
                let pred = gt
                    .iter()
                    .zip(&noise)
                    .map(|(p, (w, t))| p.perturbed(w, t))
                    .collect();
                (gt, pred)
            })
    }

    fn right(track: &[Pose], b: &Pose) -> Vec<Pose> {
        track.iter().map(|p| p.compose(b)).collect()
    }

    fn left(c: &Pose, track: &[Pose]) -> Vec<Pose> {
        track.iter().map(|p| c.compose(p)).collect()
    }

    fn rotation_metrics_match(a: &Metrics, b: &Metrics) -> bool {
        let tol = 1e-7;
        close(a.are_deg, b.are_deg, tol)
            && close(a.rpe_r_deg, b.rpe_r_deg, tol)
            && close(a.max_rot_err_deg, b.max_rot_err_deg, tol)
            && a.per_frame
                .iter()
                .zip(&b.per_frame)
                .all(|(x, y)| close(x.rot_deg.unwrap(), y.rot_deg.unwrap(), tol))
    }

    fn translation_metrics_match(a: &Metrics, b: &Metrics) -> bool {
        let tol = 1e-9;
        close(a.ate, b.ate, tol) && close(a.rpe_t, b.rpe_t, tol)
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 128,
            rng_seed: RngSeed::Fixed(0x6d65_7472),
            ..ProptestConfig::default()
        })]

        /// Frame 0 is the anchor: its aligned pose is the true one, whatever the
        /// prediction.
        #[test]
        fn first_frame_is_exact((gt, pred) in tracks()) {
            let m = eval(&pred, &gt);
            let f = &m.per_frame[0];
            prop_assert!(f.rot_deg.unwrap() < 1e-6 && f.trans.unwrap() < 1e-12);
        }

        /// Re-orienting the cube frame (same rotation on the right of both tracks)
        /// moves neither the centre nor the relative rotations: every metric
        /// holds, and ADD sees the re-oriented model.
        #[test]
        fn invariant_to_cube_frame_rotation((gt, pred) in tracks(), w in vec3(3.0)) {
            let b = Pose::from_axis_angle(w, Vector3::zeros());
            let m = eval(&pred, &gt);
            let mb = eval(&right(&pred, &b), &right(&gt, &b));
            prop_assert!(rotation_metrics_match(&m, &mb));
            prop_assert!(translation_metrics_match(&m, &mb));
            prop_assert!(close(m.dist_2d_px, mb.dist_2d_px, 1e-7));
            prop_assert!(close(m.scale, mb.scale, 1e-12));
            let v = Cube::new(0.1).vertices();
            let vb: Vec<Vector3<f64>> = v.iter().map(|x| b.apply(x)).collect();
            let (add_b, add_s_b) = add_metrics(&right(&pred, &b), &right(&gt, &b), &v).unwrap();
            let (add, add_s) = add_metrics(&pred, &gt, &vb).unwrap();
            prop_assert!(close(add, add_b, 1e-9) && close(add_s, add_s_b, 1e-9));
        }

        /// A rigid change of the cube frame with a shift tracks another body
        /// point (and changes s), so only the rotation metrics must hold.
        #[test]
        fn rotation_metrics_invariant_to_right_rigid((gt, pred) in tracks(), b in rigid(3.0, 0.1)) {
            let (gb, pb) = (right(&gt, &b), right(&pred, &b));
            prop_assume!(gb[0].t.z > 0.1 && pb[0].t.z > 0.1);
            prop_assert!(rotation_metrics_match(&eval(&pred, &gt), &eval(&pb, &gb)));
        }

        /// A fixed camera motion (same rigid transform on the left of both):
        /// rotation errors are conjugated, so their angles hold; distances hold
        /// when it leaves s alone, e.g. when both tracks start at the same centre.
        /// (2D-dist depends on the camera, so it does not hold.)
        #[test]
        fn invariant_to_camera_motion((gt, pred) in tracks(), c in rigid(0.5, 0.2)) {
            let (gc, pc) = (left(&c, &gt), left(&c, &pred));
            prop_assume!(gc[0].t.z > 0.1 && pc[0].t.z > 0.1);
            prop_assert!(rotation_metrics_match(&eval(&pred, &gt), &eval(&pc, &gc)));

            let mut same_start = pred.clone();
            same_start[0].t = gt[0].t;
            let sc = left(&c, &same_start);
            let (m, mc) = (eval(&same_start, &gt), eval(&sc, &gc));
            prop_assert!(close(mc.scale, 1.0, 1e-12));
            prop_assert!(rotation_metrics_match(&m, &mc));
            prop_assert!(translation_metrics_match(&m, &mc));
        }

        /// The depth scale of a prediction is free: scaling all its translations
        /// changes only s.
        #[test]
        fn invariant_to_prediction_scale((gt, pred) in tracks(), k in 0.1..10.0f64) {
            let scaled: Vec<Pose> = pred.iter().map(|p| Pose::new(p.r, p.t * k)).collect();
            let (m, mk) = (eval(&pred, &gt), eval(&scaled, &gt));
            prop_assert!(rotation_metrics_match(&m, &mk));
            prop_assert!(translation_metrics_match(&m, &mk));
            prop_assert!(close(m.dist_2d_px, mk.dist_2d_px, 1e-7));
            prop_assert!(close(m.scale, mk.scale * k, 1e-9));
        }

        /// Prediction = truth with a constant rigid offset on the right, T_gt,n A:
        /// the aligned track is S(T_gt,n T_gt,0⁻¹) T_gt,0 with S scaling
        /// translations by s, so rotations are exact and the centre is off by
        /// (s − 1)(t_gt,n − ΔR_n t_gt,0), ΔR_n = R_gt,n R_gt,0ᵀ.
        #[test]
        fn right_offset_formula((gt, _) in tracks(), a in rigid(3.0, 0.1)) {
            let pred = right(&gt, &a);
            prop_assume!(pred[0].t.z > 0.1);
            let m = eval(&pred, &gt);
            let s = gt[0].t.z / pred[0].t.z;
            prop_assert!(close(m.scale, s, 1e-12));
            prop_assert!(m.are_deg < 1e-6 && m.rpe_r_deg < 1e-6);
            let want: Vec<f64> = gt
                .iter()
                .map(|g| {
                    let dr = g.r * gt[0].r.transpose();
                    ((s - 1.0) * (g.t - dr * gt[0].t)).norm()
                })
                .collect();
            for (f, w) in m.per_frame.iter().zip(&want) {
                prop_assert!(close(f.trans.unwrap(), *w, 1e-9), "{} vs {}", f.trans.unwrap(), w);
            }
            prop_assert!(close(m.ate, want.iter().sum::<f64>() / want.len() as f64, 1e-9));
        }

        /// Jitter measures motion, not where it happens: a fixed camera motion on
        /// the left leaves it, and so does re-orienting the cube frame; a cube-frame
        /// shift moves the centre along a rotating lever, so it only keeps the
        /// rotation part.
        #[test]
        fn jitter_invariances((gt, _) in tracks(), c in rigid(3.0, 1.0), b in rigid(3.0, 0.1)) {
            let j = jitter(&gt);
            let jc = jitter(&left(&c, &gt));
            prop_assert!(close(j.trans_rms, jc.trans_rms, 1e-9) && close(j.rot_rms_deg, jc.rot_rms_deg, 1e-6));
            let rot_only = Pose::new(b.r, Vector3::zeros());
            let jr = jitter(&right(&gt, &rot_only));
            prop_assert!(close(j.trans_rms, jr.trans_rms, 1e-9) && close(j.rot_rms_deg, jr.rot_rms_deg, 1e-6));
            let jb = jitter(&right(&gt, &b));
            prop_assert!(close(j.rot_rms_deg, jb.rot_rms_deg, 1e-6));
        }
    }
}
