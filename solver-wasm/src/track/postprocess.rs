//! Post-processing of a tracked sequence: temporal smoothing from the
//! per-frame poses, with acceleration priors scaled to the corners' noise, and
//! the suspect flags.

use super::{TrackResult, TrackerOptions};
use crate::camera::Intrinsics;
use crate::cube::{Cube, Face};
use crate::error::SolveError;
use crate::frame::{correspondences, FrameStatus};
use crate::matching::project_faces;
use crate::pnp::{reprojection_rms, Correspondence};
use crate::pose::{rotation_angle, Pose, Velocity};
use crate::refine::{smooth_track_with_priors, DepthTerm, SmoothOptions, SmoothResult};
use nalgebra::Vector2;

/// A corner's key (4 × face index + corner) and its residual, px.
type CornerResidual = (usize, Vector2<f64>);

impl TrackResult {
    /// Re-runs temporal smoothing (`options.smooth`; `None` restores the
    /// per-frame poses) from the per-frame poses and correspondences, and
    /// re-flags suspect frames: new weights cost one smoothing, no detection.
    pub fn resmooth(&mut self, options: &TrackerOptions) -> Result<(), SolveError> {
        self.resmooth_with_depth(options, &[])
    }

    /// [`Self::resmooth`] with soft priors on some frames' depth (see
    /// [`DepthTerm`]; [`crate::depth`] makes them from a depth map).
    pub fn resmooth_with_depth(
        &mut self,
        options: &TrackerOptions,
        depth: &[DepthTerm],
    ) -> Result<(), SolveError> {
        let k = self.video_intrinsics();
        for f in &mut self.frames {
            f.pose = f.frame_pose;
            f.rot_std_deg = f.frame_rot_std_deg;
            f.trans_std = f.frame_trans_std;
        }
        self.smoothed = false;
        if let Some(s) = self.smoothing(options, depth)? {
            for (i, f) in self.frames.iter_mut().enumerate() {
                f.pose = s.poses[i];
                if f.index > 0 {
                    f.rot_std_deg = s.rot_std_deg[i];
                    f.trans_std = s.trans_std[i];
                }
            }
            self.smoothed = true;
        }
        self.flag_suspects(&k, options);
        Ok(())
    }

    /// The smoothing that [`Self::resmooth_with_depth`] applies, from the
    /// per-frame poses, with its solves and costs; `None` when `options`
    /// has no smoothing or the track has one frame. The track is left as it
    /// is. Its priors are those of the track: the acceleration weights
    /// scaled to the corner noise ([`Self::noise_scaled_smooth_options`]),
    /// the weaker rotation prior over long single-face runs
    /// ([`TrackerOptions::long_run_rot_accel_scale`]) and a final run's prior
    /// matched to the track's own motion
    /// ([`TrackerOptions::motion_prior_min_scale`]).
    pub fn smoothing(
        &self,
        options: &TrackerOptions,
        depth: &[DepthTerm],
    ) -> Result<Option<SmoothResult>, SolveError> {
        let Some(opts) = options.smooth.filter(|_| self.frames.len() > 1) else {
            return Ok(None);
        };
        let opts = self.noise_scaled_smooth_options(opts, options);
        let init: Vec<Pose> = self.frames.iter().map(|f| f.frame_pose).collect();
        let k = self.video_intrinsics();
        self.smooth_with_track_priors(&self.correspondences(), &init, &k, &opts, depth, options)
            .map(Some)
    }

    /// Smooths `corr` (this track's correspondences, `k` its camera) from
    /// `init` with `opts`, under the priors this track's faces call for:
    /// long single-face runs' weaker rotation prior
    /// ([`TrackerOptions::long_run_rot_accel_scale`]) and a final run's prior
    /// matched to the track's own motion
    /// ([`TrackerOptions::motion_prior_min_scale`], a second smoothing from
    /// the first; the solves are both runs', the costs the second's). The
    /// one place these priors are set, for a track and for chained windows.
    pub(crate) fn smooth_with_track_priors(
        &self,
        corr: &[Vec<Correspondence>],
        init: &[Pose],
        k: &Intrinsics,
        opts: &SmoothOptions,
        depth: &[DepthTerm],
        options: &TrackerOptions,
    ) -> Result<SmoothResult, SolveError> {
        let mut scale = self.long_run_rot_accel_scale(options);
        let first = smooth_track_with_priors(corr, init, k, opts, depth, &scale)?;
        let n = self.frames.len();
        let tail = (0..n)
            .rev()
            .find(|&i| self.frames[i].faces.len() >= 2)
            .map_or(0, |i| i + 1);
        if tail >= n {
            return Ok(first);
        }
        let m = self.motion_prior_scale(&first, opts, options);
        if m >= 1.0 {
            return Ok(first);
        }
        // From the acceleration term centred on the last multi-face frame on:
        // those are what carry the motion into the tail.
        for v in &mut scale[tail.saturating_sub(1)..] {
            *v *= m;
        }
        let mut second = smooth_track_with_priors(corr, &first.poses, k, opts, depth, &scale)?;
        second.iterations += first.iterations;
        Ok(second)
    }

    /// The factor on the rotation acceleration weight of the final run
    /// without two faces (see [`TrackerOptions::motion_prior_min_scale`]):
    /// `(1.54 σ_a / a)²`, with `a` the 90th percentile of the acceleration
    /// norms of the smoothed track `first` over frames that, with both
    /// neighbours, see two or more faces, and `σ_a = σ_px / √w_ar` the prior's standard deviation
    /// per component (1.54 σ_a is the median norm of such a 3-vector), so
    /// that the prior allows the motion the well-fixed frames show; clamped
    /// to `[tracker.motion_prior_min_scale, 1]`, and 1 when that is off or
    /// fewer than 5 such frames exist.
    pub(crate) fn motion_prior_scale(
        &self,
        first: &SmoothResult,
        opts: &SmoothOptions,
        tracker: &TrackerOptions,
    ) -> f64 {
        let floor = tracker.motion_prior_min_scale;
        let n = self.frames.len();
        // Written to refuse NaN too: a setting or estimate that is not a
        // number leaves the prior as it is.
        let usable = floor < 1.0 && opts.w_ar > 0.0 && first.sigma_px.is_finite();
        if !usable || n < 3 {
            return 1.0;
        }
        let p = &first.poses;
        let mut acc: Vec<f64> = (1..n - 1)
            .filter(|&i| (i - 1..=i + 1).all(|j| self.frames[j].faces.len() >= 2))
            .map(|i| {
                (Velocity::between(&p[i], &p[i + 1]).w - Velocity::between(&p[i - 1], &p[i]).w)
                    .norm()
            })
            .collect();
        if acc.len() < 5 {
            return 1.0;
        }
        acc.sort_by(|a, b| a.total_cmp(b));
        // The 90th percentile, not the median: a final run often turns faster
        // than the track's typical frame, and a prior fitted to the median
        // held fast spins' final runs back (docs/measurements.md, Harder
        // damage).
        let typical = acc[((acc.len() as f64 * 0.9) as usize).min(acc.len() - 1)];
        let sigma_a = first.sigma_px / opts.w_ar.sqrt();
        if typical.is_nan() || typical <= 0.0 {
            return 1.0;
        }
        (1.54 * sigma_a / typical)
            .powi(2)
            .clamp(floor.max(0.0), 1.0)
    }

    /// The factor on the rotation acceleration prior of each frame:
    /// [`TrackerOptions::long_run_rot_accel_scale`] on the frames of a run of
    /// at least [`TrackerOptions::long_run_min_frames`] consecutive
    /// single-face frames, 1 elsewhere.
    pub(crate) fn long_run_rot_accel_scale(&self, o: &TrackerOptions) -> Vec<f64> {
        let n = self.frames.len();
        let mut out = vec![1.0; n];
        let mut i = 0;
        while i < n {
            if self.frames[i].faces.len() != 1 {
                i += 1;
                continue;
            }
            let end = (i..n)
                .find(|&j| self.frames[j].faces.len() != 1)
                .unwrap_or(n);
            if o.long_run_min_frames > 0 && end - i >= o.long_run_min_frames {
                out[i..end].fill(o.long_run_rot_accel_scale);
            }
            i = end;
        }
        out
    }

    /// `opts` with both acceleration weights (`w_ar`, `w_at`) scaled to this
    /// track's corner noise, as [`Self::resmooth`] smooths with them: by
    /// `(RMS / tracker.clean_prior_reference_px)²` below that reference, to no
    /// less than `tracker.clean_prior_min_scale`, with RMS the median
    /// per-frame corner RMS of the detected frames after the first (see
    /// [`TrackerOptions::clean_prior_reference_px`]). Everything else in
    /// `opts` is kept; `opts` is returned as given when the scaling is off or
    /// no frame after the first was detected.
    ///
    /// Both weights are px², so against pixel noise σ they allow an
    /// acceleration of σ/√w: without the scaling a cleaner video would get a
    /// stiffer prior in rad/frame² and scene units/frame², though its motion
    /// is no smoother. Use it for any other optimisation of this track's
    /// poses with the tracker's priors, e.g. [`crate::refine::bundle_adjust`].
    pub fn noise_scaled_smooth_options(
        &self,
        mut opts: SmoothOptions,
        tracker: &TrackerOptions,
    ) -> SmoothOptions {
        let s = self.clean_prior_scale(tracker);
        opts.w_ar *= s;
        opts.w_at *= s;
        opts
    }

    /// The factor on the acceleration weights for this track's corner
    /// noise (see [`TrackerOptions::clean_prior_reference_px`]); 1 when the
    /// scaling is off or no frame after the first was detected.
    fn clean_prior_scale(&self, o: &TrackerOptions) -> f64 {
        let reference = o.clean_prior_reference_px;
        if reference.is_nan() || reference <= 0.0 {
            return 1.0;
        }
        // Frame 1's pose is the canonical one, not fitted: its RMS measures
        // the proxy's registration more than the corners' noise.
        let mut rms: Vec<f64> = self
            .frames
            .iter()
            .filter(|f| f.index > 0 && f.status == FrameStatus::Detected && f.rms_px.is_finite())
            .map(|f| f.rms_px)
            .collect();
        if rms.is_empty() {
            return 1.0;
        }
        rms.sort_by(|a, b| a.total_cmp(b));
        let typical = rms[rms.len() / 2];
        let floor = o.clean_prior_min_scale.clamp(0.0, 1.0);
        (typical / reference).powi(2).clamp(floor, 1.0)
    }

    /// Per frame, the correlation of its corner residuals (detected corner
    /// minus the projection of the final pose) with the previous frame's, at
    /// the corners both saw, in `[-1, 1]`; `None` unless both frames are
    /// detected frames after the first and share at least four corners.
    /// Frame 1's pose is the canonical one, not fitted: its misfit measures
    /// the registration.
    pub fn residual_correlations(&self) -> Vec<Option<f64>> {
        let cube = Cube::new(self.cube_edge);
        let k = self.video_intrinsics();
        let residuals: Vec<Option<Vec<CornerResidual>>> = self
            .frames
            .iter()
            .map(|f| {
                if f.index == 0 || f.status != FrameStatus::Detected {
                    return None;
                }
                let proj = project_faces(&cube, &f.pose, &k);
                Some(
                    f.faces
                        .iter()
                        .filter_map(|o| proj[o.face.index()].map(|p| (o, p)))
                        .flat_map(|(o, p)| {
                            (0..4).map(move |j| (4 * o.face.index() + j, o.corners[j] - p[j]))
                        })
                        .collect(),
                )
            })
            .collect();
        let mut out = vec![None; residuals.len()];
        for (i, w) in residuals.windows(2).enumerate() {
            let (Some(a), Some(b)) = (&w[0], &w[1]) else {
                continue;
            };
            let (mut dot, mut a2, mut b2, mut shared) = (0.0, 0.0, 0.0, 0);
            for (c, r) in b {
                if let Some((_, q)) = a.iter().find(|(d, _)| d == c) {
                    dot += r.dot(q);
                    a2 += q.norm_squared();
                    b2 += r.norm_squared();
                    shared += 1;
                }
            }
            let c = dot / (a2 * b2).sqrt();
            out[i + 1] = (shared >= 4 && c.is_finite()).then_some(c);
        }
        out
    }

    /// How much of the corners' misfit persists from one frame to the next:
    /// the median of [`Self::residual_correlations`], clamped to `[0, 1]`;
    /// 0 when no frame has one.
    ///
    /// Independent corner noise gives near 0 (a little more, as the smoothed
    /// pose's own error is smooth); a proxy cube that is not quite rigid, or
    /// whose faces are biased by the same blur every frame, gives near 1, and
    /// then smoothing over neighbouring frames does not average its error
    /// away.
    pub fn residual_persistence(&self) -> f64 {
        let mut lag1: Vec<f64> = self.residual_correlations().into_iter().flatten().collect();
        if lag1.is_empty() {
            return 0.0;
        }
        lag1.sort_by(|a, b| a.total_cmp(b));
        lag1[lag1.len() / 2].clamp(0.0, 1.0)
    }

    /// Flags frames whose final pose should not be trusted: poorly determined
    /// (large rotation uncertainty, or a large one once the misfit that
    /// persists from frame to frame is counted), inconsistent (the pose does not explain
    /// the frame's own faces, a multi-face measurement disagrees with the
    /// sequence, or a face was assigned against its colour), or bridged over
    /// a gap of several undetected frames.
    fn flag_suspects(&mut self, k: &Intrinsics, o: &TrackerOptions) {
        let cube = Cube::new(self.cube_edge);
        let mut rms: Vec<f64> = self
            .frames
            .iter()
            .filter(|f| f.status == FrameStatus::Detected && f.rms_px.is_finite())
            .map(|f| f.rms_px)
            .collect();
        rms.sort_by(|a, b| a.total_cmp(b));
        let typical = rms.get(rms.len() / 2).copied().unwrap_or(1.0).max(0.3);
        let n = self.frames.len();
        let predicted: Vec<bool> = self
            .frames
            .iter()
            .map(|f| f.status != FrameStatus::Detected)
            .collect();
        // The face each colour shows: its own, or the one frame 1 showed it on
        // (the tracker's colour belief).
        let mut colour_face = Face::ALL;
        for o in self.frames.first().map_or(&[][..], |f| &f.faces[..]) {
            colour_face[o.color.index()] = o.face;
        }
        // Whether a frame with two or more faces comes at or after each index.
        let mut multi_after = vec![false; n + 1];
        for i in (0..n).rev() {
            multi_after[i] = multi_after[i + 1] || self.frames[i].faces.len() >= 2;
        }
        // Against noise whose frame-to-frame correlation is ρ, averaging over
        // frames gains (1 − ρ)/(1 + ρ) of what it gains against independent
        // noise (an AR(1) process's variance inflation), and never more than
        // the frame's own solve: so the smoothed uncertainty, which assumes
        // independent corners, is widened by √((1 + ρ)/(1 − ρ)) up to the
        // per-frame one.
        let limit = o.suspect_persistent_rot_std_deg;
        let rho = if limit > 0.0 {
            self.residual_persistence().min(0.99)
        } else {
            0.0
        };
        let widen = ((1.0 + rho) / (1.0 - rho)).sqrt();
        for i in 1..n {
            let persistent = {
                let f = &self.frames[i];
                let own = if f.frame_rot_std_deg.is_nan() {
                    f.rot_std_deg
                } else {
                    f.rot_std_deg.max(f.frame_rot_std_deg)
                };
                limit > 0.0 && (f.rot_std_deg * widen).min(own) > limit
            };
            let tail = (!multi_after[i] || self.frames[i].faces.len() == 1)
                && self.frames[i].rot_std_deg > o.suspect_tail_rot_std_deg;
            let gap =
                predicted[i] && (predicted[i - 1] || (i + 1 < n && predicted[i + 1]) || i + 1 == n);
            let f = &mut self.frames[i];
            let reproj = reprojection_rms(&f.pose, &correspondences(&f.faces, &cube), k);
            let disagree = f.faces.len() >= 2
                && rotation_angle(&f.pose.r, &f.frame_pose.r).to_degrees()
                    > o.suspect_disagreement_deg;
            // A quad taken for a face other than the one its colour shows:
            // geometry overruled colour, which a wrong prediction also does.
            let against_colour = f
                .faces
                .iter()
                .any(|o| colour_face[o.color.index()] != o.face);
            f.suspect = gap
                || against_colour
                || persistent
                || tail
                || f.rot_std_deg > o.suspect_rot_std_deg
                || (reproj.is_finite() && reproj > (4.0 * typical).max(2.0))
                || disagree;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canonical::canonical_pose;
    use crate::track::{InitSource, TrackedFrame, Tracker};
    use nalgebra::Vector2;

    fn track_with_rms(rms: &[f64]) -> TrackResult {
        let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
        let pose = canonical_pose(&k, Vector2::new(256.0, 256.0));
        let frames = rms
            .iter()
            .enumerate()
            .map(|(index, &rms_px)| TrackedFrame {
                index,
                status: if rms_px.is_finite() {
                    FrameStatus::Detected
                } else {
                    FrameStatus::Predicted
                },
                pose,
                frame_pose: pose,
                faces: Vec::new(),
                rms_px,
                rot_std_deg: 0.0,
                trans_std: 0.0,
                frame_rot_std_deg: 0.0,
                frame_trans_std: 0.0,
                rematched: false,
                suspect: false,
            })
            .collect();
        TrackResult {
            intrinsics: k,
            cube_edge: 0.124,
            query: None,
            init: InitSource::Query,
            registration_px: [0.0; 2],
            silhouette_shift_px: 0.0,
            frames,
            smoothed: false,
        }
    }

    /// A fixed misfit of about 1 px that differs from corner to corner.
    fn wobble(c: usize) -> Vector2<f64> {
        Vector2::new(((c * 7) % 5) as f64 - 2.0, ((c * 3) % 4) as f64 - 1.5) * 0.5
    }

    /// +1 on even frames, −1 on odd ones.
    fn sign(n: usize) -> f64 {
        if n.is_multiple_of(2) {
            1.0
        } else {
            -1.0
        }
    }

    /// A 12-frame track whose frames see faces −z and +y at the canonical
    /// pose, each corner moved by `offset(frame, corner)` px, with the given
    /// smoothed and per-frame rotation uncertainties.
    fn track_with_misfit(
        offset: impl Fn(usize, usize) -> Vector2<f64>,
        rot_std_deg: f64,
        frame_rot_std_deg: f64,
    ) -> TrackResult {
        let mut r = track_with_rms(&[0.5; 12]);
        let k = r.intrinsics;
        let proj = crate::matching::project_faces(&Cube::new(r.cube_edge), &r.frames[0].pose, &k);
        for (n, f) in r.frames.iter_mut().enumerate() {
            f.faces = [Face::NegZ, Face::PosY]
                .iter()
                .enumerate()
                .map(|(i, &face)| {
                    let p = proj[face.index()].unwrap();
                    crate::frame::FaceObservation {
                        face,
                        color: face,
                        corners: std::array::from_fn(|j| p[j] + offset(n, 4 * i + j)),
                        area: 5000.0,
                        refined: true,
                        clipped: [false; 4],
                    }
                })
                .collect();
            if n > 0 {
                f.rot_std_deg = rot_std_deg;
                f.frame_rot_std_deg = frame_rot_std_deg;
            }
        }
        r
    }

    /// The same misfit every frame persists (ρ = 1); a misfit whose sign
    /// alternates from frame to frame does not (ρ = 0 after clamping).
    #[test]
    fn residual_persistence_tells_a_steady_misfit_from_a_changing_one() {
        let steady = track_with_misfit(|_, c| wobble(c), 0.3, 0.6);
        assert!(
            steady.residual_persistence() > 0.99,
            "{}",
            steady.residual_persistence()
        );
        let changing = track_with_misfit(|n, c| wobble(c) * sign(n), 0.3, 0.6);
        assert_eq!(changing.residual_persistence(), 0.0);
        // Too few shared corners give no evidence either way.
        let mut bare = track_with_misfit(|_, c| wobble(c), 0.3, 0.6);
        for f in &mut bare.frames {
            f.faces.clear();
        }
        assert_eq!(bare.residual_persistence(), 0.0);
    }

    /// A smoothed uncertainty of 0.3° passes where the misfit changes from
    /// frame to frame, and is flagged where it persists, since smoothing
    /// then gains nothing over the per-frame 0.6°; 0 turns the rule off.
    #[test]
    fn a_persistent_misfit_widens_the_uncertainty_the_flag_reads() {
        let o = TrackerOptions::default();
        let flags = |r: &mut TrackResult, o: &TrackerOptions| {
            let k = r.intrinsics;
            r.flag_suspects(&k, o);
            r.frames[1..].iter().filter(|f| f.suspect).count()
        };
        let mut steady = track_with_misfit(|_, c| wobble(c), 0.3, 0.6);
        assert_eq!(flags(&mut steady, &o), 11);
        let mut changing = track_with_misfit(|n, c| wobble(c) * sign(n), 0.3, 0.6);
        assert_eq!(flags(&mut changing, &o), 0);
        // Where it does not persist, the limit reads the smoothed one as is.
        let mut loose = track_with_misfit(|n, c| wobble(c) * sign(n), 0.45, 0.9);
        assert_eq!(flags(&mut loose, &o), 11);
        let off = TrackerOptions {
            suspect_persistent_rot_std_deg: 0.0,
            ..o
        };
        let mut steady = track_with_misfit(|_, c| wobble(c), 0.3, 0.6);
        assert_eq!(flags(&mut steady, &off), 0);
    }

    /// A face assigned against its colour flags its frame: geometry overruled
    /// colour, as a wrong prediction makes it do. Frame 1's own pairs of
    /// colour and face are the belief, not the palette.
    #[test]
    fn a_face_assigned_against_its_colour_is_suspect() {
        let mut r = track_with_rms(&[0.5; 4]);
        let k = r.intrinsics;
        let cube = Cube::new(r.cube_edge);
        let proj = crate::matching::project_faces(&cube, &r.frames[0].pose, &k);
        let seen = |face: Face, color: Face| crate::frame::FaceObservation {
            face,
            color,
            corners: proj[face.index()].unwrap(),
            area: 5000.0,
            refined: true,
            clipped: [false; 4],
        };
        // Frame 1 showed blue on −z (its own face) and green on +y.
        r.frames[0].faces = vec![seen(Face::NegZ, Face::NegY), seen(Face::PosY, Face::PosX)];
        // Blue on its own face, against frame 1's belief.
        r.frames[1].faces = vec![seen(Face::NegY, Face::NegY)];
        r.frames[2].faces = vec![seen(Face::PosY, Face::PosX)];
        // Green on its own face, against frame 1's belief too.
        r.frames[3].faces = vec![seen(Face::PosX, Face::PosX)];
        r.flag_suspects(&k, &TrackerOptions::default());
        let flags: Vec<bool> = r.frames.iter().map(|f| f.suspect).collect();
        assert_eq!(flags, [false, true, false, true]);
    }

    /// Both acceleration priors get the noise scale: each weight is px², so
    /// scaling only one would loosen rotation and not translation on the
    /// same clean corners. The velocity weights and the losses are kept.
    #[test]
    fn both_acceleration_priors_scale_with_the_corner_noise() {
        let o = TrackerOptions::default();
        let base = SmoothOptions {
            w_t: 7.0,
            w_r: 3.0,
            ..SmoothOptions::default()
        };
        let clean = track_with_rms(&[0.0, 0.05, 0.06, 0.04]).noise_scaled_smooth_options(base, &o);
        assert!((clean.w_at - base.w_at / 3.0).abs() < 1e-9 * base.w_at);
        assert!((clean.w_ar - base.w_ar / 3.0).abs() < 1e-9 * base.w_ar);
        assert_eq!((clean.w_t, clean.w_r), (7.0, 3.0));
        assert_eq!(clean.accel_loss_t, base.accel_loss_t);
        let noisy = track_with_rms(&[0.0, 0.8, 0.9, 0.7]).noise_scaled_smooth_options(base, &o);
        assert_eq!((noisy.w_at, noisy.w_ar), (base.w_at, base.w_ar));
    }

    /// A track of corner RMS 0.3 px whose frame `i` sees `counts[i]` faces.
    fn track_with_faces(counts: &[usize]) -> TrackResult {
        let mut t = track_with_rms(&vec![0.3; counts.len()]);
        let face = crate::frame::FaceObservation {
            face: crate::cube::Face::NegZ,
            color: crate::cube::Face::NegZ,
            corners: [Vector2::zeros(); 4],
            area: 1000.0,
            refined: true,
            clipped: [false; 4],
        };
        for (f, &c) in t.frames.iter_mut().zip(counts) {
            f.faces = vec![face; c];
        }
        t
    }

    /// Only runs of at least `long_run_min_frames` single-face frames get
    /// the weaker rotation prior; frames with no face or two end a run.
    #[test]
    fn long_single_face_runs_get_the_weaker_rotation_prior() {
        let counts = [3, 1, 1, 1, 2, 1, 1, 1, 1, 0, 1, 1, 1, 1, 1];
        let t = track_with_faces(&counts);
        let o = TrackerOptions {
            long_run_min_frames: 5,
            long_run_rot_accel_scale: 0.25,
            ..TrackerOptions::default()
        };
        let s = t.long_run_rot_accel_scale(&o);
        let want: Vec<f64> = (0..counts.len())
            .map(|i| if i >= 10 { 0.25 } else { 1.0 })
            .collect();
        assert_eq!(s, want);
        let off = TrackerOptions {
            long_run_min_frames: 0,
            ..o
        };
        assert!(t.long_run_rot_accel_scale(&off).iter().all(|&v| v == 1.0));
    }

    /// The factor matches the prior's spread to the median acceleration of
    /// the frames fixed by two faces: a track turning with a steady angular
    /// acceleration `a` gets `(1.54 σ / √w_ar / a)²`, single-face frames do
    /// not count, and a slower motion or a floor of 1 leaves the prior.
    #[test]
    fn motion_prior_follows_the_track_s_own_acceleration() {
        use crate::pose::so3_exp;
        use crate::refine::CostTerms;
        use nalgebra::Vector3;
        let n = 12;
        let counts: Vec<usize> = (0..n).map(|i| if i < 9 { 2 } else { 1 }).collect();
        let t = track_with_faces(&counts);
        // Angular velocity 10°/frame about z, growing by `a` per frame, and a
        // much larger acceleration over the single-face frames.
        let result = |a: f64| {
            let mut r = t.frames[0].pose.r;
            let poses = (0..n)
                .map(|i| {
                    let step = if i >= 9 { 20.0 * a } else { a };
                    if i > 0 {
                        r = so3_exp(&Vector3::new(
                            0.0,
                            0.0,
                            (10.0 + step * i as f64).to_radians(),
                        )) * r;
                    }
                    Pose::new(r, t.frames[0].pose.t)
                })
                .collect();
            SmoothResult {
                poses,
                iterations: 0,
                initial_cost: 0.0,
                final_cost: 0.0,
                final_terms: CostTerms::default(),
                converged: true,
                rot_std_deg: vec![0.0; n],
                trans_std: vec![0.0; n],
                sigma_px: 0.2,
            }
        };
        let o = TrackerOptions::default();
        let opts = SmoothOptions {
            w_ar: 1e4,
            ..SmoothOptions::default()
        };
        let a = 1.0f64;
        let sigma_a = 0.2 / 1e4f64.sqrt();
        let want = (1.54 * sigma_a / a.to_radians()).powi(2);
        let got = t.motion_prior_scale(&result(a), &opts, &o);
        assert!((got - want).abs() < 1e-6 * want, "{got} against {want}");
        // A motion the prior allows keeps it; so does a floor of 1.
        assert_eq!(t.motion_prior_scale(&result(0.01), &opts, &o), 1.0);
        let off = TrackerOptions {
            motion_prior_min_scale: 1.0,
            ..o
        };
        assert_eq!(t.motion_prior_scale(&result(a), &opts, &off), 1.0);
        // A fast motion stops at the floor.
        let floor = t.motion_prior_scale(&result(20.0), &opts, &o);
        assert_eq!(floor, o.motion_prior_min_scale);
        // Unequal accelerations: the fastest tenth sets the factor, not the
        // median (frames 1–7 see two faces with both neighbours).
        let steps = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0];
        let mut mixed = result(0.0);
        let (mut r, mut angle) = (t.frames[0].pose.r, 10.0f64);
        for i in 1..n {
            r = so3_exp(&Vector3::new(0.0, 0.0, angle.to_radians())) * r;
            mixed.poses[i] = Pose::new(r, t.frames[0].pose.t);
            angle += steps.get(i - 1).copied().unwrap_or(20.0);
        }
        mixed.sigma_px = 2.0;
        let want = (1.54 * (2.0 / 1e4f64.sqrt()) / 4.0f64.to_radians()).powi(2);
        let got = t.motion_prior_scale(&mixed, &opts, &o);
        assert!((got - want).abs() < 1e-6 * want, "{got} against {want}");
    }

    #[test]
    fn rotation_prior_scales_with_the_corner_noise_below_the_reference() {
        let o = TrackerOptions::default();
        // Frame 1 and predicted frames do not count; the median does.
        let t = track_with_rms(&[9.0, 0.2, f64::NAN, 0.4, 0.3, 5.0]);
        assert!((t.clean_prior_scale(&o) - (0.4f64 / 0.5).powi(2)).abs() < 1e-12);
        // Noisy videos keep the weight; clean ones get the floor.
        assert_eq!(
            track_with_rms(&[0.0, 0.8, 0.9, 0.7]).clean_prior_scale(&o),
            1.0
        );
        let clean = track_with_rms(&[0.0, 0.05, 0.06, 0.04]);
        assert!((clean.clean_prior_scale(&o) - 1.0 / 3.0).abs() < 1e-12);
        let off = TrackerOptions {
            clean_prior_reference_px: 0.0,
            ..o
        };
        assert_eq!(clean.clean_prior_scale(&off), 1.0);
        assert_eq!(track_with_rms(&[0.1]).clean_prior_scale(&o), 1.0);
        // Out-of-range settings are refused.
        let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
        let cube = Cube::new(0.124);
        for bad in [
            TrackerOptions {
                clean_prior_min_scale: 1.5,
                ..o
            },
            TrackerOptions {
                clean_prior_reference_px: f64::NAN,
                ..o
            },
            TrackerOptions {
                max_color_erosion_px: -1.0,
                ..o
            },
            TrackerOptions {
                max_lone_face_jump: f64::NAN,
                ..o
            },
            TrackerOptions {
                suspect_persistent_rot_std_deg: -0.4,
                ..o
            },
        ] {
            assert!(Tracker::new(k, cube, None, bad).is_err());
        }
    }
}
