//! Multi-query bundle adjustment of finished tracks (paper Sec. 3.3): the
//! one implementation behind `proxypose bundle` and the browser's `bundle`.
//!
//! [`crate::refine::bundle_adjust`] is the optimiser; this module turns
//! tracks into its input and its output back into tracks: it checks that the
//! tracks can be bundled (naming the track at fault), moves every track's
//! corners into the first track's pixel registration, starts from one
//! documented initialisation, gives the motion prior the same noise scaling
//! a single track's smoothing gets, and writes the poses, their
//! uncertainties and each track's depth scale back.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::error::SolveError;
use crate::pose::Pose;
use crate::refine::{bundle_adjust, BundleTrack, SmoothOptions};
use crate::track::{TrackResult, TrackerOptions};
use crate::track_file::TrackFile;

/// Which poses of the first track start the adjustment's shared motion (the
/// other tracks contribute their frame-1 pose only, which fixes their rigid
/// offset; see [`bundle_adjust`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BundleInit {
    /// The track's final poses ([`crate::TrackedFrame::pose`]: smoothed when
    /// the track was smoothed). The choice of [`bundle_tracks`].
    Smoothed,
    /// The poses of each frame's own faces
    /// ([`crate::TrackedFrame::frame_pose`]).
    PerFrame,
}

/// How one track took part in a bundle adjustment, stored in its track
/// document ([`TrackFile::bundle`]) so that a bundled file says what it is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BundleMembership {
    /// This track's place among the bundled tracks, 0-based; track 0 sets
    /// the scale.
    pub track: usize,
    /// How many tracks were bundled.
    pub tracks: usize,
    /// Depth scalar `s` of this track: its true depth and size relative to
    /// track 0's (1 for track 0), given that every proxy starts at unit depth.
    pub depth_scale: f64,
    /// 1-σ of `depth_scale` (0 for track 0).
    pub depth_scale_std: f64,
    /// Damped linear solves the adjustment ran.
    pub iterations: usize,
    /// Whether it met a stopping criterion.
    pub converged: bool,
    /// Cost at the start, px².
    pub initial_cost_px2: f64,
    /// Cost at the result, px².
    pub final_cost_px2: f64,
    /// Pixel noise behind the uncertainties (1-σ per coordinate), px.
    pub sigma_px: f64,
    /// The smoothing settings the adjustment ran with: the tracker options'
    /// after the noise scaling of the acceleration weights.
    pub smooth: SmoothOptions,
}

/// The outcome of [`bundle_tracks`].
#[derive(Debug, Clone, PartialEq)]
pub struct BundledTracks {
    /// The input tracks with the bundled poses (`smoothed` set, suspect flags
    /// as they were).
    pub tracks: Vec<TrackResult>,
    /// Depth scalar of each track relative to track 0 (`scales[0] = 1`).
    pub scales: Vec<f64>,
    /// 1-σ of each scale (0 for track 0).
    pub scale_std: Vec<f64>,
    /// Damped linear solves performed.
    pub iterations: usize,
    /// Cost at the start, px².
    pub initial_cost: f64,
    /// Cost at the result, px².
    pub final_cost: f64,
    /// Whether a stopping criterion was met.
    pub converged: bool,
    /// Pixel noise behind the uncertainties, px.
    pub sigma_px: f64,
    /// The smoothing settings used (after noise scaling).
    pub smooth: SmoothOptions,
}

impl BundledTracks {
    /// How track `q` took part.
    pub fn membership(&self, q: usize) -> BundleMembership {
        BundleMembership {
            track: q,
            tracks: self.tracks.len(),
            depth_scale: self.scales[q],
            depth_scale_std: self.scale_std[q],
            iterations: self.iterations,
            converged: self.converged,
            initial_cost_px2: self.initial_cost,
            final_cost_px2: self.final_cost,
            sigma_px: self.sigma_px,
            smooth: self.smooth,
        }
    }

    /// One `proxypose.track/1` document per track, each with its
    /// [`BundleMembership`].
    pub fn documents(&self) -> Vec<TrackFile> {
        self.tracks
            .iter()
            .enumerate()
            .map(|(q, r)| {
                let mut doc = TrackFile::from_result(r);
                doc.bundle = Some(self.membership(q));
                doc
            })
            .collect()
    }
}

/// Relative tolerance of [`same_lens`]: far below any real difference of
/// two cameras, far above the rounding of a number written to JSON and read.
const CAMERA_RTOL: f64 = 1e-6;

/// Whether two tracks' cameras can be bundled: the same image size and focal
/// lengths. The principal points may differ (see [`bundle_tracks`]).
pub(crate) fn same_lens(a: &Intrinsics, b: &Intrinsics) -> bool {
    let close = |p: f64, q: f64| (p - q).abs() <= CAMERA_RTOL * p.abs().max(1.0);
    a.width == b.width && a.height == b.height && close(a.fx, b.fx) && close(a.fy, b.fy)
}

/// A camera in words, for error messages.
pub(crate) fn describe_camera(k: &Intrinsics) -> String {
    format!(
        "{}x{}, f {:.3}, centre ({:.3}, {:.3})",
        k.width, k.height, k.fx, k.cx, k.cy
    )
}

fn init_poses(r: &TrackResult, init: BundleInit) -> Vec<Pose> {
    r.frames
        .iter()
        .map(|f| match init {
            BundleInit::Smoothed => f.pose,
            BundleInit::PerFrame => f.frame_pose,
        })
        .collect()
}

/// What makes track `q` unusable for bundling with `first` (the error is
/// not yet wrapped with the track's index).
fn check_track(r: &TrackResult, first: &TrackResult, init: BundleInit) -> Result<(), SolveError> {
    let bad = |m: String| Err(SolveError::InvalidInput(m));
    if r.frames.is_empty() {
        return bad("the track has no frames".into());
    }
    if !same_lens(&r.intrinsics, &first.intrinsics) {
        return bad(format!(
            "its camera ({}) differs from track 0's ({}) in size or focal length; bundle \
             adjustment needs tracks of proxies of one video",
            describe_camera(&r.intrinsics),
            describe_camera(&first.intrinsics)
        ));
    }
    if r.frames.len() != first.frames.len() {
        return bad(format!(
            "{} frames, but track 0 has {}",
            r.frames.len(),
            first.frames.len()
        ));
    }
    if r.frames.iter().all(|f| f.faces.is_empty()) {
        return bad(
            "the track has no face corners (bundle adjustment needs a track document with its \
             per-frame corners, as the tracker writes it)"
                .into(),
        );
    }
    let poses = init_poses(r, init);
    for (f, p) in r.frames.iter().zip(&poses) {
        if !p.is_valid(1e-6) {
            return bad(format!(
                "frame {}: the pose is not a finite rigid transform",
                f.index
            ));
        }
        if !f.faces.is_empty() && p.t.z <= 0.0 {
            return bad(format!(
                "frame {}: the cube is at or behind the camera (t = [{}, {}, {}]); a track with \
                 face corners has it in front",
                f.index, p.t.x, p.t.y, p.t.z
            ));
        }
    }
    Ok(())
}

/// Bundle adjustment of tracks of one rigid surface: proxies generated from
/// the same source video for different query pixels, tracked separately
/// (paper Sec. 3.3). Track 0 sets the scale; every other track gets a depth
/// scalar. Needs two or more tracks, all with the same image size, focal
/// length and frame count and with their per-frame face corners.
///
/// `options.smooth` gives the motion prior and the losses (`None`: the
/// default [`SmoothOptions`], since without a prior a frame no track detected
/// would have no data at all); the acceleration weights are scaled to the
/// corner noise of all tracks' frames together, exactly as a single track's
/// smoothing scales them to its own (see
/// [`TrackerOptions::clean_prior_reference_px`]): the weights are px², so
/// the same numbers assume smoother motion on cleaner corners.
///
/// Each track is projected by its own camera: the principal points may
/// differ, as they do for the released pipeline's proxies (each proxy's at
/// its own crop's centre, so each track's source camera has its principal
/// point at its own crop's centre). All those cameras share one optical
/// centre, axes and focal length, so the poses of every track are in one 3D
/// frame and the rigid-surface model holds there unchanged; only the pixel
/// mapping differs, by a translation of the image. Re-solving every track in
/// one common camera instead would reinterpret its corners as other poses
/// (a principal point moved by `d` px turns the view by about
/// `atan(d / f)`) than the ones the model drew the proxy for. Since a
/// principal-point difference is an image translation, every track's corners
/// are moved by the difference of its registered camera
/// ([`TrackResult::video_intrinsics`]: intrinsics plus its own pixel
/// registration [`TrackResult::registration_px`]) to track 0's, and track
/// 0's registered camera projects them all: exactly the per-track
/// projection, with the same residuals and Jacobians.
///
/// Starts from [`BundleInit::Smoothed`]: the smoothed poses are already near
/// the optimum of the same prior, while per-frame poses of weak single-face
/// frames are not (both starts compared: docs/measurements.md, History of
/// choices, Notes from source comments).
///
/// The result's tracks have the bundled poses, `smoothed = true`, and the
/// adjustment's rotation and translation uncertainty of the shared motion on
/// every frame after the first (frame 1 keeps its own, as smoothing leaves
/// it). Errors name the track (`SolveError::Track`, 0-based) where one is
/// at fault.
pub fn bundle_tracks(
    tracks: &[TrackResult],
    options: &TrackerOptions,
) -> Result<BundledTracks, SolveError> {
    bundle_tracks_from(tracks, options, BundleInit::Smoothed)
}

/// [`bundle_tracks`] with the initialisation given, for measuring the
/// choice; use [`bundle_tracks`].
pub fn bundle_tracks_from(
    tracks: &[TrackResult],
    options: &TrackerOptions,
    init: BundleInit,
) -> Result<BundledTracks, SolveError> {
    let Some(first) = tracks.first() else {
        return Err(SolveError::InvalidInput(
            "bundle adjustment needs two or more tracks, got none".into(),
        ));
    };
    if tracks.len() < 2 {
        return Err(SolveError::InvalidInput(
            "bundle adjustment needs two or more tracks of one video, got one".into(),
        ));
    }
    for (q, r) in tracks.iter().enumerate() {
        check_track(r, first, init).map_err(|e| e.in_track(q))?;
    }
    let smooth =
        pooled(tracks).noise_scaled_smooth_options(options.smooth.unwrap_or_default(), options);
    let k = first.video_intrinsics();
    let (reg0, c0) = (first.registration_px, &first.intrinsics);
    let input: Vec<BundleTrack> = tracks
        .iter()
        .map(|r| {
            // Registration and principal point differences apart, so that
            // tracks of one camera are shifted exactly as before (+ 0.0).
            let shift = Vector2::new(
                (reg0[0] - r.registration_px[0]) + (c0.cx - r.intrinsics.cx),
                (reg0[1] - r.registration_px[1]) + (c0.cy - r.intrinsics.cy),
            );
            let mut correspondences = r.correspondences();
            for c in correspondences.iter_mut().flatten() {
                c.image += shift;
            }
            BundleTrack {
                correspondences,
                init: init_poses(r, init),
            }
        })
        .collect();
    let out = bundle_adjust(&input, &k, &smooth)?;
    let bundled = tracks
        .iter()
        .zip(&out.poses)
        .map(|(r, poses)| {
            let mut r = r.clone();
            for (n, (f, p)) in r.frames.iter_mut().zip(poses).enumerate() {
                f.pose = *p;
                // As smoothing does: frame 1 is held at the canonical pose
                // by default and keeps its own uncertainty.
                if n > 0 {
                    f.rot_std_deg = out.rot_std_deg[n];
                    f.trans_std = out.trans_std[n];
                }
            }
            r.smoothed = true;
            r
        })
        .collect();
    Ok(BundledTracks {
        tracks: bundled,
        scales: out.scales,
        scale_std: out.scale_std,
        iterations: out.iterations,
        initial_cost: out.initial_cost,
        final_cost: out.final_cost,
        converged: out.converged,
        sigma_px: out.sigma_px,
        smooth,
    })
}

/// All tracks' frames as one track, for the noise scale of the shared prior:
/// its median RMS is the median over every track's detected frames after
/// the first, the pixel noise the adjustment's cost is made of.
fn pooled(tracks: &[TrackResult]) -> TrackResult {
    let mut all = tracks[0].clone();
    all.frames = tracks
        .iter()
        .flat_map(|r| r.frames.iter())
        .map(|f| crate::track::TrackedFrame {
            faces: Vec::new(),
            ..f.clone()
        })
        .collect();
    all
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canonical::canonical_pose;
    use crate::cube::Cube;
    use crate::pose::{rotation_angle, so3_exp};
    use crate::render::{render, AntiAlias};
    use crate::track::Tracker;
    use nalgebra::Vector3;

    const QUERY: [f64; 2] = [250.0, 240.0];
    const QUERY_2: [f64; 2] = [300.0, 200.0];

    fn camera() -> (Intrinsics, Cube) {
        let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
        (k, Cube::for_image(512, k.fy))
    }

    /// The true poses of track 0 and of a rigidly attached second proxy
    /// whose true depth is `scale` times the first's (drawn at unit depth).
    fn truth(n: usize, scale: f64) -> (Vec<Pose>, Vec<Pose>) {
        let (k, _) = camera();
        let p0 = canonical_pose(&k, Vector2::new(QUERY[0], QUERY[1]));
        let a: Vec<Pose> = (0..n)
            .map(|i| {
                let s = i as f64;
                let w = Vector3::new(0.3, 1.0, 0.2).normalize() * (2f64.to_radians() * s);
                Pose::new(
                    so3_exp(&w) * p0.r,
                    p0.t + Vector3::new(0.004 * s, -0.002 * s, 0.01 * s),
                )
            })
            .collect();
        let q0 = canonical_pose(&k, Vector2::new(QUERY_2[0], QUERY_2[1]));
        let real0 = Pose::new(q0.r, q0.t * scale);
        let inv = a[0].inverse();
        let b = a
            .iter()
            .map(|p| {
                let real = p.compose(&inv).compose(&real0);
                Pose::new(real.r, real.t / scale)
            })
            .collect();
        (a, b)
    }

    fn track(poses: &[Pose], query: [f64; 2]) -> TrackResult {
        let (k, cube) = camera();
        let mut t = Tracker::new(k, cube, Some(query), TrackerOptions::default()).unwrap();
        for p in poses {
            t.push(&render(&cube, p, &k, AntiAlias::Supersample(2)).as_frame())
                .unwrap();
        }
        t.finish().unwrap()
    }

    #[test]
    fn recovers_the_depth_scale_and_updates_poses_and_uncertainties() {
        let (a, b) = truth(12, 1.25);
        let tracks = [track(&a, QUERY), track(&b, QUERY_2)];
        let o = TrackerOptions::default();
        let out = bundle_tracks(&tracks, &o).unwrap();
        assert_eq!(out.scales[0], 1.0);
        assert!((out.scales[1] - 1.25).abs() < 0.01, "{:?}", out.scales);
        assert!(out.converged && out.final_cost <= out.initial_cost);
        // Rendered corners are near noise-free: the prior is scaled as a
        // single track's smoothing scales it.
        let want = pooled(&tracks).noise_scaled_smooth_options(SmoothOptions::default(), &o);
        assert_eq!(out.smooth, want);
        assert!(out.smooth.w_at < SmoothOptions::default().w_at);
        for (r, truth) in out.tracks.iter().zip([&a, &b]) {
            assert!(r.smoothed);
            for (f, p) in r.frames.iter().zip(truth) {
                assert!(rotation_angle(&f.pose.r, &p.r).to_degrees() < 0.3);
                if f.index > 0 {
                    assert_eq!(f.rot_std_deg, out.tracks[0].frames[f.index].rot_std_deg);
                    assert!(f.trans_std.is_finite() && f.trans_std > 0.0);
                }
            }
        }
        let docs = out.documents();
        assert_eq!(docs[1].bundle.unwrap().depth_scale, out.scales[1]);
        // The files carry both uncertainties of the bundled poses.
        let f = &docs[1].frames[3];
        assert_eq!(f.trans_std, Some(out.tracks[1].frames[3].trans_std));
        assert_eq!(f.rot_std_deg, Some(out.tracks[1].frames[3].rot_std_deg));
        assert_eq!(docs[1].bundle.unwrap().track, 1);
        // The per-frame start reaches the same result on clean tracks.
        let pf = bundle_tracks_from(&tracks, &o, BundleInit::PerFrame).unwrap();
        assert!((pf.scales[1] - out.scales[1]).abs() < 1e-4);
    }

    #[test]
    fn refusals_name_the_track() {
        let (a, b) = truth(6, 1.1);
        let (ta, tb) = (track(&a, QUERY), track(&b, QUERY_2));
        let o = TrackerOptions::default();
        let index = |tracks: &[TrackResult]| match bundle_tracks(tracks, &o) {
            Err(SolveError::Track { index, error }) => (index, error.reason()),
            other => panic!("{other:?}"),
        };
        assert!(bundle_tracks(std::slice::from_ref(&ta), &o).is_err());
        assert!(bundle_tracks(&[], &o).is_err());
        let mut short = tb.clone();
        short.frames.pop();
        let (i, m) = index(&[ta.clone(), short]);
        assert_eq!(i, 1);
        assert!(m.contains("5 frames"), "{m}");
        let mut other = tb.clone();
        other.intrinsics.fx *= 1.01;
        let (i, m) = index(&[ta.clone(), other]);
        assert!(i == 1 && m.contains("camera"), "{m}");
        let mut wide = tb.clone();
        wide.intrinsics.width += 2;
        let (i, m) = index(&[ta.clone(), wide]);
        assert!(i == 1 && m.contains("size or focal"), "{m}");
        let mut bare = tb.clone();
        bare.frames.iter_mut().for_each(|f| f.faces.clear());
        let (i, m) = index(&[ta.clone(), bare]);
        assert!(i == 1 && m.contains("corners"), "{m}");
        let mut behind = ta.clone();
        behind.frames[2].pose.t.z = -1.0;
        let (i, m) = index(&[behind, tb.clone()]);
        assert!(
            i == 0 && m.contains("frame 2") && m.contains("behind"),
            "{m}"
        );
    }

    /// `track` described in a camera whose principal point is `d` px
    /// further: the same observations, as a track of the released
    /// pipeline's crop-centre camera is to one of another crop.
    fn moved_principal_point(track: &TrackResult, d: [f64; 2]) -> TrackResult {
        let mut r = track.clone();
        r.intrinsics.cx += d[0];
        r.intrinsics.cy += d[1];
        let d = Vector2::new(d[0], d[1]);
        for f in &mut r.frames {
            for face in &mut f.faces {
                face.corners = face.corners.map(|c| c + d);
            }
        }
        r
    }

    #[test]
    fn tracks_in_cameras_with_different_principal_points_bundle_as_one() {
        let (a, b) = truth(10, 1.2);
        let (ta, tb) = (track(&a, QUERY), track(&b, QUERY_2));
        let o = TrackerOptions::default();
        let same = bundle_tracks(&[ta.clone(), tb.clone()], &o).unwrap();
        // Track 1 in a camera whose principal point is elsewhere (its pixels
        // moved with it): the same adjustment, its own camera kept.
        let moved = moved_principal_point(&tb, [37.5, -21.25]);
        let out = bundle_tracks(&[ta.clone(), moved.clone()], &o).unwrap();
        assert!(
            (out.scales[1] - same.scales[1]).abs() < 1e-9,
            "{:?}",
            out.scales
        );
        assert!((out.scales[1] - 1.2).abs() < 0.01);
        assert_eq!(out.tracks[1].intrinsics, moved.intrinsics);
        for (f, g) in out.tracks[1].frames.iter().zip(&same.tracks[1].frames) {
            assert!((f.pose.t - g.pose.t).norm() < 1e-9);
            assert!(rotation_angle(&f.pose.r, &g.pose.r) < 1e-9);
        }
        // Either track may set the scale.
        let swapped = bundle_tracks(&[moved, ta], &o).unwrap();
        assert!((swapped.scales[1] * out.scales[1] - 1.0).abs() < 0.01);
    }
}
