//! Videos longer than one generation window: tracks of consecutive window
//! proxies chained into one track of the whole video (issue #13; the one
//! implementation behind `proxypose chain`, `proxypose generate --frames N`
//! beyond the model's length, and the page).
//!
//! **Windows.** The video model makes proxies of a fixed length (49 frames),
//! so a long video is cut into windows that overlap by one frame: window `w`
//! covers source frames `[48 w, 48 w + 48]` (in general, window `w` starts on
//! the last frame of window `w − 1`). Each window's proxy starts again from
//! the canonical first frame ([`crate::canonical_pose`]) at the image
//! position of the tracked surface point at its first frame, with its cube
//! again at unit depth. A window's track therefore knows the surface's motion
//! *relative to the window's first frame*, and its translations in units of
//! the depth the surface had there.
//!
//! **Composition.** With `C_k = (R_k, t_k)` window `w`'s pose in its frame
//! `k` and `(R̃_s, t̃_s)` the chained pose at the window's first frame `s`
//! (reached by window `w − 1`; window 0 is taken as it is):
//!
//! - rotation: `R̃_{s+k} = R_k R_0ᵀ R̃_s` — the window's motion relative to its
//!   first frame, in the camera frame, applied after the pose reached;
//! - translation: `t̃_{s+k} = σ_w t_k` with `σ_w = t̃_s.z / t_0.z` — the
//!   window's translations scaled by the depth reached (its cube starts at
//!   depth `t_0.z = 1`).
//!
//! Equivalently window `w`'s cube is a rigid object in the chained frame:
//! its point `X` is the chained frame's point `X' = σ_w O_wᵀ X` with the
//! offset `O_w = R_0ᵀ R̃_s`, since `R̃_{s+k} X' + t̃_{s+k} = σ_w (R_k X + t_k)`
//! projects to the same pixel. That is how the window's corners enter the
//! one smoothing pass over the whole track ([`crate::smooth_track`], with the
//! tracker's noise-scaled priors): every frame's corners, the overlap frame's
//! from both windows that see it, moved into window 0's registered camera as
//! [`crate::bundle_tracks`] moves them (the windows' principal points and
//! pixel registrations may differ). The offsets and scales are fixed at the
//! composed poses, so the smoothing removes the seams at the boundaries but
//! cannot undo what a window got wrong at its end: errors of the relative
//! motion accumulate from window to window ([`ChainDrift`]).
//!
//! Units: the chained translations are in window 0's scene units (frame 1's
//! cube centre at depth 1); rotations as everywhere (`X_cam = R X_cube + t`,
//! the cube being window 0's).

use nalgebra::{Matrix3, Vector2};
use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::depth::{
    depth_prior, pixel_sigma, relative_std, DepthInfo, DepthMaps, DepthOptions, DepthPrior,
};
use crate::error::SolveError;
use crate::frame::FrameStatus;
use crate::pnp::Correspondence;
use crate::pose::{rotation_angle, Pose};
use crate::refine::SmoothOptions;
use crate::track::{TrackResult, TrackedFrame, TrackerOptions};
use crate::track_bundle::{describe_camera, same_lens};
use crate::track_file::TrackFile;

/// Frames of the video model's generation window (the released model's).
pub const WINDOW_FRAMES: usize = 49;

/// Source frames of window `w` when windows of `window_frames` frames overlap
/// by one: `[w (window_frames − 1), w (window_frames − 1) + window_frames − 1]`
/// (inclusive), the last window cut at `total_frames − 1`. `None` when the
/// window starts at or past the last frame (a window of one frame would
/// track nothing), or when `window_frames < 2`.
pub fn window_range(w: usize, window_frames: usize, total_frames: usize) -> Option<[usize; 2]> {
    if window_frames < 2 {
        return None;
    }
    let start = w.checked_mul(window_frames - 1)?;
    if start + 1 >= total_frames {
        return None;
    }
    Some([start, (start + window_frames - 1).min(total_frames - 1)])
}

/// The windows covering `total_frames` source frames:
/// [`window_range`] for `w = 0, 1, …` while there is one. One window of
/// `total_frames` when it fits.
pub fn window_ranges(window_frames: usize, total_frames: usize) -> Vec<[usize; 2]> {
    (0..)
        .map_while(|w| window_range(w, window_frames, total_frames))
        .collect()
}

/// Where one frame of the chained track came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ChainFrame {
    /// The window whose track gave the frame its composed pose (for an
    /// overlap frame the earlier of its two windows, whose motion reached it).
    pub window: usize,
    /// The frame's index in that window's track.
    pub window_frame: usize,
    /// Whether the frame is seen by two windows (the last of one, the first
    /// of the next); both windows' corners enter the smoothing.
    pub overlap: bool,
    /// Accumulated 1-σ rotation drift at this frame, degrees: the windows'
    /// end-of-window rotation uncertainties before this frame's window, and
    /// this frame's own in its window, added in quadrature (independent
    /// windows: a random walk).
    pub drift_rot_std_deg: f64,
    /// Accumulated 1-σ relative depth drift (dimensionless) likewise: each
    /// window's end translation uncertainty over its end depth.
    pub drift_depth_rel_std: f64,
}

/// One window of a chained track.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChainWindow {
    /// Chained (source) frames `[first, last]` it covers, inclusive.
    pub frames: [usize; 2],
    /// Its query pixel (its track's), in its own camera.
    pub query: Option<[f64; 2]>,
    /// `σ_w`: its scene unit in window 0's, the chained depth at its first
    /// frame over its own (1 for window 0).
    pub depth_scale: f64,
    /// `O_w = R_0ᵀ R̃_s`, row-major: its cube's axes in the chained cube's
    /// (identity for window 0).
    pub offset: [[f64; 3]; 3],
    /// Frames of its track detected (not predicted).
    pub detected: usize,
    /// Frames of its track flagged suspect.
    pub suspect: usize,
    /// Rotation between its last pose and its first, degrees (how far the
    /// surface turned within the window).
    pub turn_deg: f64,
}

/// Drift statistics of a chained track without ground truth: what the
/// windows' own uncertainties say the accumulated error is.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ChainDrift {
    /// 1-σ rotation drift at the last frame, degrees.
    pub rot_std_deg: f64,
    /// [`Self::rot_std_deg`] per 100 frames (a linear rate over the track).
    pub rot_std_deg_per_100: f64,
    /// 1-σ relative depth drift at the last frame.
    pub depth_rel_std: f64,
    /// [`Self::depth_rel_std`] per 100 frames.
    pub depth_rel_std_per_100: f64,
    /// Largest rotation between the chained smoothed pose of an overlap frame
    /// and the pose its earlier window's own track gave it (after the
    /// composition), degrees: the seam the smoothing had to close.
    pub max_seam_deg: f64,
    /// Mean of the same over the overlap frames, degrees.
    pub mean_seam_deg: f64,
}

/// The outcome of [`chain_tracks`].
#[derive(Debug, Clone, PartialEq)]
pub struct ChainedTrack {
    /// The whole track, one frame per source frame, in window 0's camera and
    /// units: `pose` after the smoothing pass (when asked for), `frame_pose`
    /// the composed per-frame pose, `faces` the observations of the window
    /// the frame came from ([`ChainFrame::window`]; its corners in window
    /// 0's registered pixels, its face labels the window's own cube's).
    /// Since the cube differs from window to window, re-smoothing it as a
    /// single track would be wrong: re-chain the windows instead.
    pub track: TrackResult,
    /// Per frame, where it came from.
    pub frames: Vec<ChainFrame>,
    /// Per window.
    pub windows: Vec<ChainWindow>,
    /// Drift statistics.
    pub drift: ChainDrift,
    /// The smoothing the pass ran with (after the noise scaling), `None` when
    /// it did not run.
    pub smooth: Option<SmoothOptions>,
    /// What a depth map did ([`chain_tracks_with_depth`]); the track itself
    /// stays in window 0's units, [`Self::document`] writes it in metres.
    pub depth: Option<DepthInfo>,
}

/// A depth map for [`chain_tracks_with_depth`]: the maps, one per chained
/// frame, and the camera of the video they were made from (the chained
/// track's pixels are projected in it).
#[derive(Debug, Clone, Copy)]
pub struct ChainDepth<'a> {
    /// The maps.
    pub maps: &'a DepthMaps,
    /// Camera of the mapped video.
    pub camera: Intrinsics,
    /// The prior's settings.
    pub options: DepthOptions,
}

/// The `chain` block of a chained track document ([`crate::TrackFile::chain`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChainInfo {
    /// The windows, in order.
    pub windows: Vec<ChainWindow>,
    /// Drift statistics over the whole track.
    pub drift: ChainDrift,
    /// The smoothing pass's settings (after the noise scaling); absent when
    /// the composed poses were kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub smooth: Option<SmoothOptions>,
}

impl ChainedTrack {
    /// The poses, one per frame.
    pub fn poses(&self) -> Vec<Pose> {
        self.track.poses()
    }

    /// The `proxypose.track/1` document: the whole track, each frame with
    /// its window and overlap flag, and the `chain` block.
    pub fn document(&self) -> TrackFile {
        let mut doc = TrackFile::from_result(&self.track);
        for (f, c) in doc.frames.iter_mut().zip(&self.frames) {
            f.window = Some(c.window);
            f.overlap = c.overlap;
        }
        doc.chain = Some(ChainInfo {
            windows: self.windows.clone(),
            drift: self.drift,
            smooth: self.smooth,
        });
        if let Some(d) = &self.depth {
            doc.to_metric(d.clone())
                .expect("a chained track starts unitless with a checked scale");
        }
        doc
    }
}

/// What makes window `w` unusable for chaining after `prev` (not yet
/// wrapped with its index).
fn check_window(r: &TrackResult, first: &TrackResult) -> Result<(), SolveError> {
    let bad = |m: String| Err(SolveError::InvalidInput(m));
    if r.frames.len() < 2 {
        return bad(format!(
            "a window needs two or more frames (it overlaps the next by one), got {}",
            r.frames.len()
        ));
    }
    if !same_lens(&r.intrinsics, &first.intrinsics) {
        return bad(format!(
            "its camera ({}) differs from window 0's ({}) in size or focal length; windows of one \
             video share one camera",
            describe_camera(&r.intrinsics),
            describe_camera(&first.intrinsics)
        ));
    }
    let rel = (r.cube_edge - first.cube_edge).abs() / first.cube_edge;
    if rel.is_nan() || rel > 1e-6 {
        return bad(format!(
            "its cube edge {} differs from window 0's {}",
            r.cube_edge, first.cube_edge
        ));
    }
    for f in &r.frames {
        for p in [&f.pose, &f.frame_pose] {
            if !p.is_valid(1e-6) || p.t.z <= 0.0 {
                return bad(format!(
                    "frame {}: the pose is not a finite rigid transform with the cube in front \
                     of the camera",
                    f.index
                ));
            }
        }
    }
    Ok(())
}

/// The composition of one window onto the pose its first frame reached.
#[derive(Debug, Clone, Copy)]
struct Anchor {
    /// `R_0ᵀ R̃_s`.
    offset: Matrix3<f64>,
    /// `σ_w`.
    scale: f64,
}

impl Anchor {
    fn new(first: &Pose, reached: &Pose) -> Anchor {
        Anchor {
            offset: first.r.transpose() * reached.r,
            scale: reached.t.z / first.t.z,
        }
    }

    /// A window pose in the chained frame: `(R_k O_w, σ_w t_k)`.
    fn apply(&self, p: &Pose) -> Pose {
        Pose::new(p.r * self.offset, p.t * self.scale)
    }
}

/// Chains the tracks of consecutive windows of one video into one track.
///
/// `windows[w]` is window `w`'s track (as [`crate::Tracker::finish`] or a
/// track document gives it), each window starting on the last frame of the
/// one before (one frame of overlap); all in one camera size and focal
/// length (principal points and pixel registrations may differ, as each
/// window's crop's may: see the module documentation), one cube edge, every
/// pose finite with the cube in front. A single window is returned as
/// chained of one (smoothed again by the pass).
///
/// `options.smooth` is the smoothing pass over the whole track (`None`: the
/// composed poses are kept); its acceleration weights are scaled to the
/// corner noise of all windows' frames together, as
/// [`crate::bundle_tracks`] scales them. Frame 1 is held at window 0's first
/// pose when [`SmoothOptions::fix_first`]. Flags: a frame is suspect when
/// its window's track flagged it (either window for an overlap frame), when
/// the pass's rotation uncertainty exceeds
/// [`TrackerOptions::suspect_rot_std_deg`], or when a frame with two or more
/// faces ends further than [`TrackerOptions::suspect_disagreement_deg`]
/// from its composed per-frame pose.
///
/// Errors name the window (`SolveError::Track`, 0-based) at fault.
pub fn chain_tracks(
    windows: &[TrackResult],
    options: &TrackerOptions,
) -> Result<ChainedTrack, SolveError> {
    chain_tracks_with_depth(windows, options, None)
}

/// [`chain_tracks`] with a depth map of the whole video: after the pass, the
/// map sets the metric scale ([`ChainedTrack::depth`]) and, where it agrees
/// with the chained track within the map's noise and the track's predicted
/// drift ([`ChainFrame::drift_depth_rel_std`] times
/// [`DepthOptions::drift_factor`], with each frame's own uncertainty), is a
/// soft prior on its depth in a second pass ([`crate::depth::depth_prior`]):
/// the drift a chain cannot close by itself. Without `options.smooth` the
/// map only sets the scale. Errors as [`chain_tracks`], and a map of another
/// frame count or without depth at the tracked point in frame 1.
pub fn chain_tracks_with_depth(
    windows: &[TrackResult],
    options: &TrackerOptions,
    depth: Option<ChainDepth<'_>>,
) -> Result<ChainedTrack, SolveError> {
    let Some(first) = windows.first() else {
        return Err(SolveError::InvalidInput(
            "chaining needs one or more window tracks, got none".into(),
        ));
    };
    for (w, r) in windows.iter().enumerate() {
        check_window(r, first).map_err(|e| e.in_track(w))?;
    }
    let k = first.video_intrinsics();
    let (reg0, c0) = (first.registration_px, &first.intrinsics);

    let total: usize = 1 + windows.iter().map(|r| r.frames.len() - 1).sum::<usize>();
    let mut frames: Vec<TrackedFrame> = Vec::with_capacity(total);
    let mut info: Vec<ChainFrame> = Vec::with_capacity(total);
    let mut corr: Vec<Vec<Correspondence>> = Vec::with_capacity(total);
    let mut chain_windows = Vec::with_capacity(windows.len());
    let (mut drift_r2, mut drift_d2) = (0.0f64, 0.0f64);
    let mut seam_frames = Vec::new();
    for (w, r) in windows.iter().enumerate() {
        let start = frames.len().saturating_sub(1);
        let anchor = match frames.last() {
            None => Anchor::new(&r.frames[0].pose, &r.frames[0].pose),
            Some(reached) => Anchor::new(&r.frames[0].pose, &reached.pose),
        };
        // Corners into window 0's registered pixels (registration and
        // principal point differences apart, as bundle_tracks does), cube
        // points into the chained frame.
        let shift = Vector2::new(
            (reg0[0] - r.registration_px[0]) + (c0.cx - r.intrinsics.cx),
            (reg0[1] - r.registration_px[1]) + (c0.cy - r.intrinsics.cy),
        );
        let offset_t = anchor.offset.transpose();
        let window_corr: Vec<Vec<Correspondence>> = r
            .correspondences()
            .into_iter()
            .map(|cs| {
                cs.into_iter()
                    .map(|c| Correspondence {
                        object: offset_t * c.object * anchor.scale,
                        image: c.image + shift,
                        weight: c.weight,
                    })
                    .collect()
            })
            .collect();
        let depth_rel = |f: &TrackedFrame| relative_std(f.trans_std, f.pose.t.z);
        let finite_or_zero = |v: f64| if v.is_finite() { v } else { 0.0 };
        for (j, (f, c)) in r.frames.iter().zip(window_corr).enumerate() {
            let drift_rot = (drift_r2 + finite_or_zero(f.rot_std_deg).powi(2)).sqrt();
            let drift_depth = (drift_d2 + depth_rel(f).powi(2)).sqrt();
            if j == 0 && w > 0 {
                // The overlap frame: the earlier window's pose stands, both
                // windows' corners and flags count.
                let n = frames.len() - 1;
                corr[n].extend(c);
                frames[n].suspect |= f.suspect;
                info[n].overlap = true;
                seam_frames.push(n);
                continue;
            }
            let mut g = f.clone();
            g.index = frames.len();
            g.pose = anchor.apply(&f.pose);
            g.frame_pose = anchor.apply(&f.frame_pose);
            g.trans_std *= anchor.scale;
            g.frame_trans_std *= anchor.scale;
            for face in &mut g.faces {
                face.corners = face.corners.map(|p| p + shift);
            }
            frames.push(g);
            corr.push(c);
            info.push(ChainFrame {
                window: w,
                window_frame: j,
                overlap: false,
                drift_rot_std_deg: drift_rot,
                drift_depth_rel_std: drift_depth,
            });
        }
        let last = r.frames.last().expect("two or more frames");
        drift_r2 += finite_or_zero(last.rot_std_deg).powi(2);
        drift_d2 += depth_rel(last).powi(2);
        chain_windows.push(ChainWindow {
            frames: [start, frames.len() - 1],
            query: r.query,
            depth_scale: anchor.scale,
            offset: Pose::new(anchor.offset, Default::default()).rows(),
            detected: r
                .frames
                .iter()
                .filter(|f| f.status == FrameStatus::Detected)
                .count(),
            suspect: r.frames.iter().filter(|f| f.suspect).count(),
            turn_deg: rotation_angle(&last.pose.r, &r.frames[0].pose.r).to_degrees(),
        });
    }

    let mut track = TrackResult {
        intrinsics: first.intrinsics,
        cube_edge: first.cube_edge,
        query: first.query,
        init: first.init,
        registration_px: first.registration_px,
        silhouette_shift_px: first.silhouette_shift_px,
        frames,
        smoothed: false,
    };
    let composed: Vec<Pose> = track.frames.iter().map(|f| f.pose).collect();
    let mut used = None;
    let mut depth_info = None;
    if let Some(opts) = options.smooth {
        if track.frames.len() > 1 {
            // The noise scale of all windows' frames together, as one track's.
            let opts = pooled(windows).noise_scaled_smooth_options(opts, options);
            // The priors of each window's own smoothing (long single-face
            // runs, the final run), over the whole chain.
            let mut s =
                track.smooth_with_track_priors(&corr, &composed, &k, &opts, &[], options)?;
            if let Some(d) = &depth {
                let prior = chain_prior(&track, &s, &info, d)?;
                if !prior.terms.is_empty() {
                    s = track.smooth_with_track_priors(
                        &corr,
                        &composed,
                        &k,
                        &opts,
                        &prior.terms,
                        options,
                    )?;
                }
                depth_info = Some(prior.info);
            }
            for (n, f) in track.frames.iter_mut().enumerate() {
                f.pose = s.poses[n];
                if n > 0 || !opts.fix_first {
                    f.rot_std_deg = s.rot_std_deg[n];
                    f.trans_std = s.trans_std[n];
                }
            }
            track.smoothed = true;
            used = Some(opts);
        }
    }
    if let (Some(d), None) = (&depth, &depth_info) {
        // No pass: the map only sets the scale.
        let off = DepthOptions {
            prior: false,
            ..d.options
        };
        let prior = depth_prior(&composed, &[], &d.camera, d.maps, 1.0, &off)?;
        depth_info = Some(prior.info);
    }
    for f in track.frames.iter_mut().skip(1) {
        let moved = rotation_angle(&f.pose.r, &f.frame_pose.r).to_degrees();
        f.suspect |= f.rot_std_deg > options.suspect_rot_std_deg
            || (f.faces.len() >= 2 && moved > options.suspect_disagreement_deg);
    }

    let n = track.frames.len();
    let seams: Vec<f64> = seam_frames
        .iter()
        .map(|&i| rotation_angle(&track.frames[i].pose.r, &composed[i].r).to_degrees())
        .collect();
    let end = info.last().copied().expect("one frame or more");
    let per_100 = 100.0 / (n.max(2) - 1) as f64;
    let drift = ChainDrift {
        rot_std_deg: end.drift_rot_std_deg,
        rot_std_deg_per_100: end.drift_rot_std_deg * per_100,
        depth_rel_std: end.drift_depth_rel_std,
        depth_rel_std_per_100: end.drift_depth_rel_std * per_100,
        max_seam_deg: seams.iter().copied().fold(0.0, f64::max),
        mean_seam_deg: if seams.is_empty() {
            0.0
        } else {
            seams.iter().sum::<f64>() / seams.len() as f64
        },
    };
    Ok(ChainedTrack {
        track,
        frames: info,
        windows: chain_windows,
        drift,
        smooth: used,
        depth: depth_info,
    })
}

/// The depth prior of a chained track from its first pass `s`: the track's
/// expected relative depth error at each frame is its own uncertainty and
/// the windows' predicted drift (scaled by [`DepthOptions::drift_factor`]),
/// in quadrature.
fn chain_prior(
    track: &TrackResult,
    s: &crate::refine::SmoothResult,
    info: &[ChainFrame],
    d: &ChainDepth<'_>,
) -> Result<DepthPrior, SolveError> {
    let expected: Vec<f64> = s
        .poses
        .iter()
        .zip(&s.trans_std)
        .zip(info)
        .map(|((p, sd), c)| {
            let own = relative_std(*sd, p.t.z);
            let drift = d.options.drift_factor * c.drift_depth_rel_std;
            (own * own + drift * drift).sqrt()
        })
        .collect();
    depth_prior(
        &s.poses,
        &expected,
        &d.camera,
        d.maps,
        pixel_sigma(track),
        &d.options,
    )
}

/// All windows' frames as one track, for the noise scale of the pass's prior.
fn pooled(windows: &[TrackResult]) -> TrackResult {
    let mut all = windows[0].clone();
    all.frames = windows
        .iter()
        .flat_map(|r| r.frames.iter())
        .map(|f| TrackedFrame {
            faces: Vec::new(),
            ..f.clone()
        })
        .collect();
    all
}

/// Drift of a track against ground truth, from its per-frame errors
/// ([`crate::metrics::Metrics::per_frame`]): the least-squares slope through
/// the origin of the error against the frame index, per 100 frames, and the
/// mean error over each successive 100 frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeasuredDrift {
    /// Rotation error growth, degrees per 100 frames.
    pub rot_deg_per_100: f64,
    /// Position error growth of the cube centre, scene units per 100 frames.
    pub trans_per_100: f64,
    /// Mean rotation error of frames `[100 i, 100 i + 99]`, degrees.
    pub rot_deg_by_100: Vec<f64>,
    /// Mean position error of frames `[100 i, 100 i + 99]`, scene units.
    pub trans_by_100: Vec<f64>,
}

impl MeasuredDrift {
    /// From per-frame errors (frames left out of the metrics are skipped).
    pub fn of(per_frame: &[crate::metrics::FrameError]) -> MeasuredDrift {
        let slope = |get: &dyn Fn(&crate::metrics::FrameError) -> Option<f64>| {
            let (mut nn, mut ne) = (0.0, 0.0);
            for f in per_frame {
                if let Some(e) = get(f) {
                    let x = f.index as f64;
                    nn += x * x;
                    ne += x * e;
                }
            }
            if nn > 0.0 {
                100.0 * ne / nn
            } else {
                0.0
            }
        };
        let by_100 = |get: &dyn Fn(&crate::metrics::FrameError) -> Option<f64>| {
            per_frame
                .chunks(100)
                .map(|c| {
                    let v: Vec<f64> = c.iter().filter_map(get).collect();
                    if v.is_empty() {
                        0.0
                    } else {
                        v.iter().sum::<f64>() / v.len() as f64
                    }
                })
                .collect()
        };
        MeasuredDrift {
            rot_deg_per_100: slope(&|f| f.rot_deg),
            trans_per_100: slope(&|f| f.trans),
            rot_deg_by_100: by_100(&|f| f.rot_deg),
            trans_by_100: by_100(&|f| f.trans),
        }
    }
}

/// Checks that window `w`'s camera could be chained after window 0's, for
/// shells that want to refuse before tracking: the same image size and
/// focal length.
pub fn check_window_camera(k: &Intrinsics, first: &Intrinsics) -> Result<(), SolveError> {
    if same_lens(k, first) {
        Ok(())
    } else {
        Err(SolveError::InvalidInput(format!(
            "its camera ({}) differs from window 0's ({}) in size or focal length; windows of \
             one video share one camera",
            describe_camera(k),
            describe_camera(first)
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canonical::canonical_pose;
    use crate::cube::Cube;
    use crate::pose::so3_exp;
    use crate::render::{render, AntiAlias};
    use crate::track::Tracker;
    use nalgebra::Vector3;
    use proptest::prelude::*;

    fn camera() -> (Intrinsics, Cube) {
        let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
        (k, Cube::for_image(512, k.fy))
    }

    /// A smooth true trajectory of `n` frames from the canonical pose of
    /// (250, 240): a steady turn and a slow drift in depth and across.
    fn truth(n: usize) -> Vec<Pose> {
        let (k, _) = camera();
        let p0 = canonical_pose(&k, Vector2::new(250.0, 240.0));
        (0..n)
            .map(|i| {
                let s = i as f64;
                let w = Vector3::new(0.3, 1.0, 0.2).normalize() * (2f64.to_radians() * s);
                let z = 1.0 + 0.006 * s;
                let t = Vector3::new(p0.t.x + 0.001 * s, p0.t.y - 0.0005 * s, 1.0) * z;
                Pose::new(so3_exp(&w) * p0.r, t)
            })
            .collect()
    }

    /// Window proxy poses for true poses `truth[s..=e]`: re-canonicalised at
    /// the projection of the true centre, unit depth at the first frame.
    fn window_poses(truth: &[Pose], s: usize, e: usize) -> Vec<Pose> {
        let (k, _) = camera();
        let q = k.project(&truth[s].t);
        let c0 = canonical_pose(&k, q);
        let off = truth[s].r.transpose() * c0.r;
        let z = truth[s].t.z;
        (s..=e)
            .map(|i| Pose::new(truth[i].r * off, truth[i].t / z))
            .collect()
    }

    fn track(poses: &[Pose]) -> TrackResult {
        let (k, cube) = camera();
        let q = k.project(&poses[0].t);
        let mut t = Tracker::new(k, cube, Some([q.x, q.y]), TrackerOptions::default()).unwrap();
        for p in poses {
            t.push(&render(&cube, p, &k, AntiAlias::Supersample(2)).as_frame())
                .unwrap();
        }
        t.finish().unwrap()
    }

    #[test]
    fn window_ranges_overlap_by_one_frame() {
        assert_eq!(window_range(0, 49, 300), Some([0, 48]));
        assert_eq!(window_range(1, 49, 300), Some([48, 96]));
        assert_eq!(window_range(6, 49, 300), Some([288, 299]));
        assert_eq!(window_range(7, 49, 300), None);
        assert_eq!(window_ranges(49, 150).len(), 4);
        assert_eq!(window_ranges(49, 150)[3], [144, 149]);
        assert_eq!(window_ranges(49, 49), vec![[0, 48]]);
        assert_eq!(window_ranges(49, 20), vec![[0, 19]]);
        // A last window of one frame would track nothing.
        assert_eq!(window_ranges(49, 97), vec![[0, 48], [48, 96]]);
        assert!(window_ranges(1, 10).is_empty());
    }

    #[test]
    fn exact_windows_compose_to_the_truth() {
        // Tracks that are the exact window poses (no tracking), chained
        // without smoothing: the composition alone gives the truth back.
        let gt = truth(97);
        let mut windows = Vec::new();
        for [s, e] in window_ranges(49, gt.len()) {
            let mut r = track(&window_poses(&gt, s, s + 1));
            let poses = window_poses(&gt, s, e);
            let f0 = r.frames[0].clone();
            r.frames = poses
                .iter()
                .enumerate()
                .map(|(i, p)| TrackedFrame {
                    index: i,
                    pose: *p,
                    frame_pose: *p,
                    ..f0.clone()
                })
                .collect();
            windows.push(r);
        }
        let o = TrackerOptions {
            smooth: None,
            ..TrackerOptions::default()
        };
        let c = chain_tracks(&windows, &o).unwrap();
        assert_eq!(c.track.frames.len(), 97);
        for (f, g) in c.track.frames.iter().zip(&gt) {
            assert!(rotation_angle(&f.pose.r, &g.r) < 1e-9, "frame {}", f.index);
            assert!((f.pose.t - g.t).norm() < 1e-9, "frame {}", f.index);
        }
        assert_eq!(c.frames[48].window, 0);
        assert!(c.frames[48].overlap && !c.frames[47].overlap);
        assert_eq!((c.frames[49].window, c.frames[49].window_frame), (1, 1));
        assert_eq!(c.windows[1].frames, [48, 96]);
        assert!((c.windows[1].depth_scale - gt[48].t.z).abs() < 1e-9);
        assert!(c.smooth.is_none() && !c.track.smoothed);
        // The document carries the windows and reads back.
        let doc = c.document();
        assert_eq!(doc.frames[48].window, Some(0));
        assert!(doc.frames[48].overlap && !doc.frames[49].overlap);
        let text = crate::track_text::track_json(&doc, None).unwrap();
        let back: TrackFile = serde_json::from_str(&text).unwrap();
        assert_eq!(back.chain.as_ref().unwrap().windows.len(), 2);
        assert_eq!(back.frames[49].window, Some(1));
        back.validate().unwrap();
    }

    #[test]
    fn tracked_windows_chain_and_smooth_across_the_boundary() {
        let gt = truth(97);
        let windows: Vec<TrackResult> = window_ranges(49, gt.len())
            .iter()
            .map(|&[s, e]| track(&window_poses(&gt, s, e)))
            .collect();
        let c = chain_tracks(&windows, &TrackerOptions::default()).unwrap();
        assert!(c.track.smoothed && c.smooth.is_some());
        let mut worst = 0.0f64;
        for (f, g) in c.track.frames.iter().zip(&gt) {
            worst = worst.max(rotation_angle(&f.pose.r, &g.r).to_degrees());
            assert!((f.pose.t - g.t).norm() < 0.01 * g.t.z, "frame {}", f.index);
        }
        assert!(worst < 0.5, "worst {worst}");
        // The drift the windows' uncertainties give grows along the track.
        assert!(c.frames[96].drift_rot_std_deg > c.frames[10].drift_rot_std_deg);
        assert!(c.drift.rot_std_deg > 0.0 && c.drift.max_seam_deg < 0.5);
        // The overlap frame's corners from both windows: the smoothed pose
        // explains window 1's first frame as well as window 0's last.
        assert_eq!(c.frames.iter().filter(|f| f.overlap).count(), 1);
    }

    #[test]
    fn refusals_name_the_window() {
        let gt = truth(60);
        let a = track(&window_poses(&gt, 0, 10));
        let b = track(&window_poses(&gt, 10, 20));
        let o = TrackerOptions::default();
        let err = |ws: &[TrackResult]| match chain_tracks(ws, &o) {
            Err(SolveError::Track { index, error }) => (index, error.reason()),
            other => panic!("{other:?}"),
        };
        assert!(chain_tracks(&[], &o).is_err());
        let mut wide = b.clone();
        wide.intrinsics.width += 2;
        let (i, m) = err(&[a.clone(), wide]);
        assert!(i == 1 && m.contains("camera"), "{m}");
        let mut short = b.clone();
        short.frames.truncate(1);
        let (i, m) = err(&[a.clone(), short]);
        assert!(i == 1 && m.contains("two or more frames"), "{m}");
        let mut behind = b.clone();
        behind.frames[3].pose.t.z = -1.0;
        let (i, m) = err(&[a.clone(), behind]);
        assert!(i == 1 && m.contains("frame 3"), "{m}");
        let mut edge = b;
        edge.cube_edge *= 1.1;
        let (i, m) = err(&[a, edge]);
        assert!(i == 1 && m.contains("cube edge"), "{m}");
    }

    #[test]
    fn measured_drift_is_the_slope_of_the_error() {
        let per_frame: Vec<crate::metrics::FrameError> = (0..250)
            .map(|i| crate::metrics::FrameError {
                index: i,
                included: true,
                rot_deg: Some(0.01 * i as f64),
                trans: Some(0.0002 * i as f64),
                dist_2d_px: None,
                rpe_t: None,
                rpe_r_deg: None,
                add: None,
                add_s: None,
            })
            .collect();
        let d = MeasuredDrift::of(&per_frame);
        assert!((d.rot_deg_per_100 - 1.0).abs() < 1e-12);
        assert!((d.trans_per_100 - 0.02).abs() < 1e-12);
        assert_eq!(d.rot_deg_by_100.len(), 3);
        assert!((d.rot_deg_by_100[0] - 0.495).abs() < 1e-12);
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 64,
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_0013),
            ..ProptestConfig::default()
        })]
        /// The composition is the window's motion relative to its first
        /// frame applied after the pose reached, and its cube's points in
        /// the chained frame project where the window's project.
        #[test]
        fn composition_keeps_relative_motion_and_projections(
            w0 in prop::array::uniform3(-2.0f64..2.0),
            w1 in prop::array::uniform3(-2.0f64..2.0),
            wr in prop::array::uniform3(-2.0f64..2.0),
            t1 in prop::array::uniform3(-0.2f64..0.2),
            z in 0.5f64..3.0,
            x in prop::array::uniform3(-0.1f64..0.1),
        ) {
            let (k, _) = camera();
            let first = Pose::new(so3_exp(&Vector3::from(w0)), Vector3::new(0.05, -0.03, 1.0));
            let later = Pose::new(
                so3_exp(&Vector3::from(w1)),
                Vector3::new(t1[0], t1[1], 1.0 + t1[2]),
            );
            let reached = Pose::new(so3_exp(&Vector3::from(wr)), Vector3::new(0.1, 0.2, z));
            let a = Anchor::new(&first, &reached);
            prop_assert!((a.apply(&first).r - reached.r).norm() < 1e-9);
            prop_assert!((a.apply(&first).t.z - z).abs() < 1e-9);
            let p = a.apply(&later);
            let rel = later.r * first.r.transpose();
            prop_assert!((p.r - rel * reached.r).norm() < 1e-9);
            let x = Vector3::from(x);
            let chained_point = a.offset.transpose() * x * a.scale;
            let d = k.project(&p.apply(&chained_point)) - k.project(&later.apply(&x));
            prop_assert!(d.norm() < 1e-7);
        }
    }
}
