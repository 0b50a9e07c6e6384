//! Streaming sequence tracker (paper Algorithm S1/S2): frames are pushed one at
//! a time; only per-frame correspondences and poses are kept, never frames.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::canonical::canonical_pose;
use crate::cube::{Cube, Face};
use crate::detect::Detector;
use crate::error::SolveError;
use crate::frame::{correspondences, FaceObservation, FrameSolver, FrameStatus, SolveOptions};
use crate::image::FrameRef;
use crate::matching::{front_winding, identity_colors, project_faces, quad_face_distance};
use crate::pnp::Correspondence;
use crate::pose::{rotation_angle, Pose, Velocity};
use crate::refine::{smooth_track, SmoothOptions};

/// How the first frame's pose was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitSource {
    /// The canonical pose of the query pixel the caller gave.
    Query,
    /// The query pixel was found in frame 1 (the vertex where the visible faces
    /// meet), then the canonical pose of that pixel was used.
    Detected,
}

/// Settings of the sequence tracker.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrackerOptions {
    /// Per-frame detection and PnP.
    pub solve: SolveOptions,
    /// Temporal smoothing run by [`Tracker::finish`]; `None` keeps per-frame poses.
    pub smooth: Option<SmoothOptions>,
    /// Estimate the proxy video's pixel registration from frame 1 when the query
    /// is given (see [`Tracker::registration`]).
    pub auto_register: bool,
    /// A frame whose RMS exceeds this multiple of the running median RMS is
    /// re-solved against all face assignments.
    pub rematch_factor: f64,
    /// Frames whose rotation uncertainty exceeds this (degrees) are flagged suspect.
    pub suspect_rot_std_deg: f64,
    /// Frames whose per-frame and smoothed rotations differ by more than this
    /// (degrees) are flagged suspect.
    pub suspect_disagreement_deg: f64,
    /// Frames of the track's final run of single-face frames (no frame with
    /// two or more faces after them) are flagged suspect when their rotation
    /// uncertainty exceeds this (degrees). A lone face's tilt is fixed mostly
    /// by the motion on both sides of it; at the end of a track there is one
    /// side only, and the smoothed pose drifts where the uncertainty, which
    /// assumes unbiased corners, says little.
    pub suspect_tail_rot_std_deg: f64,
    /// Typical per-frame corner RMS (px, the median over detected frames) at
    /// and above which the smoothing's acceleration weights
    /// [`SmoothOptions::w_ar`] and [`SmoothOptions::w_at`] are used as given;
    /// below it both are scaled by `(RMS / this)²`, to no less than
    /// [`Self::clean_prior_min_scale`] of them. 0 turns the scaling off.
    /// Default 0.5.
    ///
    /// The weights are in px², so against pixel noise σ they say the angular
    /// acceleration has a standard deviation of σ/√w_ar and the translation
    /// acceleration one of σ/√w_at: the same weights assume smoother motion
    /// on a cleaner video. The defaults were chosen on videos with a typical
    /// RMS of 0.5–1.4 px. On cleaner ones (0.07–0.3 px) the rotation prior
    /// allowed about 0.05°/frame², and over a final run of single-face
    /// frames, whose tilt the corners fix only weakly, it carried the angular
    /// velocity of the frames before on and drifted 5–7° away from per-frame
    /// poses within 1° of the truth. The translation prior allowed about
    /// 0.3 mm/frame² against a cube receding with 1–3 mm/frame²; where the
    /// corners say least about depth (a small, far cube: corner shifts per
    /// unit of depth fall as 1/z²) the smoothed depth lagged the motion, and
    /// the synthetic `far` sequences' ATE was 3.2 mm against 2.7 mm with the
    /// scaled weight.
    pub clean_prior_reference_px: f64,
    /// Smallest scale of [`SmoothOptions::w_ar`] and [`SmoothOptions::w_at`]
    /// that [`Self::clean_prior_reference_px`] applies. Default 1/3: near
    /// noise-free corners still carry small biases that the RMS does not
    /// show, and without a floor the inter-frame rotation error (RPE-r) of
    /// the synthetic sequences rose by half (for `w_at`, a floor of 1/5 or
    /// 1/10 left their ATE as it was or raised it, 1.15 → 1.18 and 1.24 mm
    /// on seed 1, and raised RPE-t by 10–30 %).
    pub clean_prior_min_scale: f64,
}

impl Default for TrackerOptions {
    fn default() -> Self {
        TrackerOptions {
            solve: SolveOptions::default(),
            smooth: Some(SmoothOptions::default()),
            auto_register: true,
            rematch_factor: 3.0,
            suspect_rot_std_deg: 1.5,
            suspect_disagreement_deg: 3.0,
            suspect_tail_rot_std_deg: 0.5,
            clean_prior_reference_px: 0.5,
            clean_prior_min_scale: 1.0 / 3.0,
        }
    }
}

/// What the tracker keeps of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackedFrame {
    /// 0-based frame index.
    pub index: usize,
    /// How the pose was obtained.
    pub status: FrameStatus,
    /// Pose (after smoothing once [`Tracker::finish`] ran).
    pub pose: Pose,
    /// Pose from this frame's faces alone (the prediction when none).
    pub frame_pose: Pose,
    /// Faces used, with observed corners in video pixels.
    pub faces: Vec<FaceObservation>,
    /// Reprojection RMS of the used corners, px (NaN when predicted).
    pub rms_px: f64,
    /// 1-σ rotation uncertainty, degrees.
    pub rot_std_deg: f64,
    /// 1-σ translation uncertainty, scene units.
    pub trans_std: f64,
    /// 1-σ rotation uncertainty of this frame's faces alone, degrees.
    pub frame_rot_std_deg: f64,
    /// 1-σ translation uncertainty of this frame's faces alone, scene units.
    pub frame_trans_std: f64,
    /// Whether the frame was re-matched against all face assignments.
    pub rematched: bool,
    /// Whether the pose should not be trusted.
    pub suspect: bool,
}

/// The result of tracking a whole sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackResult {
    /// Camera of the proxy video.
    pub intrinsics: Intrinsics,
    /// Cube edge, scene units.
    pub cube_edge: f64,
    /// Query pixel (given, or found in frame 1).
    pub query: Option<[f64; 2]>,
    /// How frame 1's pose was obtained.
    pub init: InitSource,
    /// Offset (px) of the proxy video's pixel grid found in frame 1: detected
    /// positions are the design projections plus this.
    pub registration_px: [f64; 2],
    /// Inward correction of silhouette edges found in frame 1, px.
    pub silhouette_shift_px: f64,
    /// Per-frame results.
    pub frames: Vec<TrackedFrame>,
    /// Whether temporal smoothing ran.
    pub smoothed: bool,
}

impl TrackResult {
    /// The poses, one per frame.
    pub fn poses(&self) -> Vec<Pose> {
        self.frames.iter().map(|f| f.pose).collect()
    }

    /// The camera that maps the poses to the proxy video's pixels (the
    /// intrinsics with the registration offset applied).
    pub fn video_intrinsics(&self) -> Intrinsics {
        registered(&self.intrinsics, self.registration_px)
    }

    /// Per-frame correspondences in video pixels (for smoothing and bundle
    /// adjustment).
    pub fn correspondences(&self) -> Vec<Vec<Correspondence>> {
        let cube = Cube::new(self.cube_edge);
        self.frames
            .iter()
            .map(|f| correspondences(&f.faces, &cube))
            .collect()
    }
}

fn registered(k: &Intrinsics, off: [f64; 2]) -> Intrinsics {
    Intrinsics {
        cx: k.cx + off[0],
        cy: k.cy + off[1],
        ..*k
    }
}

/// Streaming tracker. Create with the camera and (optionally) the query pixel,
/// [`push`](Tracker::push) every frame, then [`finish`](Tracker::finish).
#[derive(Debug, Clone)]
pub struct Tracker {
    intrinsics: Intrinsics,
    cube: Cube,
    options: TrackerOptions,
    query: Option<Vector2<f64>>,
    init: InitSource,
    registration: [f64; 2],
    silhouette_shift: f64,
    detector: Detector,
    solver: FrameSolver,
    frames: Vec<TrackedFrame>,
    velocity: Velocity,
    colors: [Option<Face>; 6],
}

impl Tracker {
    /// A tracker for a proxy video of camera `intrinsics` showing `cube`.
    /// `query` is the marked pixel (px) the proxy was generated for; without it
    /// the tracker finds it in frame 1.
    pub fn new(
        intrinsics: Intrinsics,
        cube: Cube,
        query: Option<[f64; 2]>,
        options: TrackerOptions,
    ) -> Result<Self, SolveError> {
        let solver = FrameSolver::new(intrinsics, cube, options.solve)?;
        if let Some(q) = query {
            let v = Vector2::new(q[0], q[1]);
            if !(v.x.is_finite() && v.y.is_finite() && intrinsics.contains(&v)) {
                return Err(SolveError::InvalidInput(format!(
                    "query pixel ({}, {}) is outside the {}x{} image",
                    q[0], q[1], intrinsics.width, intrinsics.height
                )));
            }
        }
        let (r, m) = (
            options.clean_prior_reference_px,
            options.clean_prior_min_scale,
        );
        if !(r.is_finite() && r >= 0.0 && (0.0..=1.0).contains(&m)) {
            return Err(SolveError::InvalidInput(format!(
                "clean_prior_reference_px must be finite and >= 0 and clean_prior_min_scale \
                 in [0, 1], got {r} and {m}"
            )));
        }
        if options.rematch_factor.is_nan() || options.rematch_factor <= 1.0 {
            return Err(SolveError::InvalidInput(
                "rematch_factor must exceed 1".into(),
            ));
        }
        Ok(Tracker {
            intrinsics,
            cube,
            options,
            query: query.map(|q| Vector2::new(q[0], q[1])),
            init: if query.is_some() {
                InitSource::Query
            } else {
                InitSource::Detected
            },
            registration: [0.0; 2],
            silhouette_shift: 0.0,
            detector: Detector::new(options.solve.detect)?,
            solver,
            frames: Vec::new(),
            velocity: Velocity::default(),
            colors: identity_colors(),
        })
    }

    /// Frames pushed so far.
    pub fn frames(&self) -> &[TrackedFrame] {
        &self.frames
    }

    /// The query pixel in use, px: the one given, or the canonical corner
    /// found in frame 1 (`None` before frame 1 when none was given).
    pub fn query(&self) -> Option<[f64; 2]> {
        self.query.map(|q| [q.x, q.y])
    }

    /// The registration offset in use (px, see [`TrackResult::registration_px`]).
    pub fn registration(&self) -> [f64; 2] {
        self.registration
    }

    /// Detects, matches and solves the next frame.
    pub fn push(&mut self, frame: &FrameRef<'_>) -> Result<&TrackedFrame, SolveError> {
        let k = &self.intrinsics;
        if frame.width != k.width || frame.height != k.height {
            return Err(SolveError::InvalidFrame(format!(
                "frame {} is {}x{} but the video is {}x{}",
                self.frames.len(),
                frame.width,
                frame.height,
                k.width,
                k.height
            )));
        }
        let quads = self.detector.detect(frame);
        let index = self.frames.len();
        let tracked = if index == 0 {
            let calibrated = self.calibrate(&quads);
            let quads = if calibrated {
                self.detector.detect(frame)
            } else {
                quads
            };
            self.first_frame(quads)?
        } else {
            self.next_frame(quads)
        };
        self.frames.push(tracked);
        Ok(self.frames.last().unwrap())
    }

    fn first_frame(&mut self, quads: Vec<crate::detect::Quad>) -> Result<TrackedFrame, SolveError> {
        let pose = match self.query {
            Some(q) => canonical_pose(&self.intrinsics, q),
            None => {
                let found = quads.len();
                let r = self.solver.solve_quads(quads.clone(), None, &self.colors);
                let p = r.pose.ok_or_else(|| {
                    SolveError::InvalidInput(if found == 0 {
                        "no cube face found in frame 1, and no query pixel was given".into()
                    } else {
                        format!(
                            "the {found} face(s) found in frame 1 give no cube pose, and no query pixel was given"
                        )
                    })
                })?;
                // The canonical vertex (+x, +y, −z) sits on the query pixel.
                let h = 0.5 * self.cube.edge;
                let v = p.apply(&nalgebra::Vector3::new(h, h, -h));
                let q = self.intrinsics.project(&v);
                if !(v.z > 0.0 && self.intrinsics.contains(&q)) {
                    return Err(SolveError::InvalidInput(
                        "frame 1 does not show the cube's canonical corner; give the query pixel"
                            .into(),
                    ));
                }
                self.query = Some(q);
                canonical_pose(&self.intrinsics, q)
            }
        };
        let r = self.solver.solve_quads(quads, Some(&pose), &self.colors);
        // Frame 1's faces tell which colour shows which face, under the known pose.
        let k = self.solver.intrinsics;
        let proj = project_faces(&self.cube, &pose, &k);
        let mut faces = Vec::new();
        for q in &r.quads {
            let qc = front_winding(&q.corners);
            let best = crate::cube::Face::ALL
                .iter()
                .filter_map(|f| proj[f.index()].map(|p| (*f, quad_face_distance(&qc, &p))))
                .min_by(|a, b| a.1 .0.total_cmp(&b.1 .0));
            if let Some((f, (d, shift))) = best {
                if d < 0.5 * q.area.sqrt() {
                    self.colors[q.color.index()] = Some(f);
                    let mut corners = [Vector2::zeros(); 4];
                    for (i, c) in qc.iter().enumerate() {
                        corners[(i + shift) % 4] = *c;
                    }
                    faces.push(FaceObservation {
                        face: f,
                        color: q.color,
                        corners,
                        area: q.area,
                        refined: q.refined,
                    });
                }
            }
        }
        let rms = if faces.is_empty() {
            f64::NAN
        } else {
            crate::pnp::reprojection_rms(&pose, &correspondences(&faces, &self.cube), &k)
        };
        Ok(TrackedFrame {
            index: 0,
            status: FrameStatus::Detected,
            pose,
            frame_pose: pose,
            faces,
            rms_px: rms,
            rot_std_deg: 0.0,
            trans_std: 0.0,
            frame_rot_std_deg: 0.0,
            frame_trans_std: 0.0,
            rematched: false,
            suspect: false,
        })
    }

    fn next_frame(&mut self, quads: Vec<crate::detect::Quad>) -> TrackedFrame {
        let last = self.frames.last().unwrap();
        let (prev_pose, prev_index) = (last.pose, last.index);
        let prior = self.velocity.predict(&prev_pose);
        let mut r = self
            .solver
            .solve_quads(quads.clone(), Some(&prior), &self.colors);
        let mut rematched = false;
        // A wrong assignment (a 90° flip after fast motion, a face taken for its
        // neighbour) shows as an RMS far above the recent frames': re-solve from
        // every assignment the colours and geometry allow, and keep the better.
        let typical = self.typical_rms();
        let bad = match r.status {
            FrameStatus::Detected => r.rms_px > (self.options.rematch_factor * typical).max(1.5),
            _ => !quads.is_empty(),
        };
        if bad {
            let alt = self.solver.solve_quads(quads, None, &self.colors);
            let better = alt.status == FrameStatus::Detected
                && (r.status != FrameStatus::Detected
                    || alt.faces.len() > r.faces.len()
                    || (alt.faces.len() == r.faces.len() && alt.rms_px < 0.7 * r.rms_px));
            if better {
                r = alt;
                rematched = true;
            }
        }
        let (pose, status) = match (r.status, r.pose) {
            (FrameStatus::Detected, Some(p)) => (p, FrameStatus::Detected),
            _ => (prior, FrameStatus::Predicted),
        };
        if status == FrameStatus::Detected {
            let v = Velocity::between(&prev_pose, &pose);
            // A weakly determined frame (one small face) would throw the
            // prediction of the next one off: keep the previous rotational
            // velocity and trust only its translation.
            if r.rot_std_deg > self.options.suspect_rot_std_deg {
                self.velocity.v = v.v;
            } else {
                self.velocity = v;
            }
        }
        TrackedFrame {
            index: prev_index + 1,
            status,
            pose,
            frame_pose: pose,
            faces: r.faces,
            rms_px: r.rms_px,
            rot_std_deg: r.rot_std_deg,
            trans_std: r.trans_std,
            frame_rot_std_deg: r.rot_std_deg,
            frame_trans_std: r.trans_std,
            rematched,
            suspect: false,
        }
    }

    /// Measures the proxy renderer's pixel registration and silhouette dilation
    /// on frame 1, whose pose is known when the query is given, and sets the
    /// camera and detector to correct them. Returns whether anything changed.
    fn calibrate(&mut self, quads: &[crate::detect::Quad]) -> bool {
        if !self.options.auto_register || self.init != InitSource::Query {
            return false;
        }
        let Some(q) = self.query else { return false };
        let pose = canonical_pose(&self.intrinsics, q);
        let Some(c) = calibrate_first_frame(quads, &self.cube, &pose, &self.intrinsics) else {
            return false;
        };
        self.registration = [c.0, c.1];
        self.solver.intrinsics = registered(&self.intrinsics, self.registration);
        let mut opts = self.options.solve.detect;
        opts.silhouette_shift_px = c.2;
        // Measured on frame 1's faces; faces that shrink with distance get a
        // proportionally smaller correction (see DetectOptions).
        let areas: Vec<f64> = quads
            .iter()
            .filter(|q| q.refined && q.area > 800.0)
            .map(|q| q.area)
            .collect();
        opts.silhouette_ref_area = areas.iter().sum::<f64>() / areas.len().max(1) as f64;
        self.silhouette_shift = c.2;
        match Detector::new(opts) {
            Ok(d) => {
                self.detector = d;
                true
            }
            Err(_) => false,
        }
    }

    /// Median RMS of the last few detected frames (1 px before there are any).
    fn typical_rms(&self) -> f64 {
        let mut v: Vec<f64> = self
            .frames
            .iter()
            .rev()
            .filter(|f| f.status == FrameStatus::Detected && f.rms_px.is_finite() && f.index > 0)
            .take(9)
            .map(|f| f.rms_px)
            .collect();
        if v.is_empty() {
            return 1.0;
        }
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2].max(0.3)
    }

    /// Smooths the sequence (when enabled), flags suspect frames and returns the
    /// track.
    pub fn finish(self) -> Result<TrackResult, SolveError> {
        if self.frames.is_empty() {
            return Err(SolveError::InvalidInput("no frames were tracked".into()));
        }
        let mut r = TrackResult {
            intrinsics: self.intrinsics,
            cube_edge: self.cube.edge,
            query: self.query.map(|q| [q.x, q.y]),
            init: self.init,
            registration_px: self.registration,
            silhouette_shift_px: self.silhouette_shift,
            frames: self.frames,
            smoothed: false,
        };
        r.resmooth(&self.options)?;
        Ok(r)
    }
}

impl TrackResult {
    /// Re-runs temporal smoothing (`options.smooth`; `None` restores the
    /// per-frame poses) from the per-frame poses and correspondences, and
    /// re-flags suspect frames: new weights cost one smoothing, no detection.
    pub fn resmooth(&mut self, options: &TrackerOptions) -> Result<(), SolveError> {
        let k = self.video_intrinsics();
        for f in &mut self.frames {
            f.pose = f.frame_pose;
            f.rot_std_deg = f.frame_rot_std_deg;
            f.trans_std = f.frame_trans_std;
        }
        self.smoothed = false;
        if let Some(mut opts) = options.smooth {
            if self.frames.len() > 1 {
                opts = self.noise_scaled(opts, options);
                let corr = self.correspondences();
                let init: Vec<Pose> = self.frames.iter().map(|f| f.frame_pose).collect();
                let s = smooth_track(&corr, &init, &k, &opts)?;
                for (i, f) in self.frames.iter_mut().enumerate() {
                    f.pose = s.poses[i];
                    if f.index > 0 {
                        f.rot_std_deg = s.rot_std_deg[i];
                        f.trans_std = s.trans_std[i];
                    }
                }
                self.smoothed = true;
            }
        }
        self.flag_suspects(&k, options);
        Ok(())
    }

    /// `opts` with both acceleration weights (`w_ar`, `w_at`) multiplied by
    /// [`Self::clean_prior_scale`], so that the motion each prior allows, in
    /// rad/frame² and scene units/frame², stays the same on cleaner corners
    /// (both weights are px²; see [`TrackerOptions::clean_prior_reference_px`]).
    fn noise_scaled(&self, mut opts: SmoothOptions, o: &TrackerOptions) -> SmoothOptions {
        let s = self.clean_prior_scale(o);
        opts.w_ar *= s;
        opts.w_at *= s;
        opts
    }

    /// `opts` with the acceleration weights scaled to this track's corner
    /// noise exactly as [`Self::resmooth`] scales them, for refinements run
    /// outside this module (multi-query bundle adjustment), so that they
    /// assume the same motion prior a single track gets.
    pub fn noise_scaled_smooth_options(
        &self,
        opts: SmoothOptions,
        tracker_opts: &TrackerOptions,
    ) -> SmoothOptions {
        self.noise_scaled(opts, tracker_opts)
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

    /// Flags frames whose final pose should not be trusted: poorly determined
    /// (large rotation uncertainty), inconsistent (the pose does not explain
    /// the frame's own faces, or a multi-face measurement disagrees with the
    /// sequence), or bridged over a gap of several undetected frames.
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
        // Whether a frame with two or more faces comes at or after each index.
        let mut multi_after = vec![false; n + 1];
        for i in (0..n).rev() {
            multi_after[i] = multi_after[i + 1] || self.frames[i].faces.len() >= 2;
        }
        for i in 1..n {
            let tail = !multi_after[i] && self.frames[i].rot_std_deg > o.suspect_tail_rot_std_deg;
            let gap =
                predicted[i] && (predicted[i - 1] || (i + 1 < n && predicted[i + 1]) || i + 1 == n);
            let f = &mut self.frames[i];
            let reproj =
                crate::pnp::reprojection_rms(&f.pose, &correspondences(&f.faces, &cube), k);
            let disagree = f.faces.len() >= 2
                && rotation_angle(&f.pose.r, &f.frame_pose.r).to_degrees()
                    > o.suspect_disagreement_deg;
            f.suspect = gap
                || tail
                || f.rot_std_deg > o.suspect_rot_std_deg
                || (reproj.is_finite() && reproj > (4.0 * typical).max(2.0))
                || disagree;
        }
    }
}

/// Fits the proxy renderer's registration `(dx, dy)` (px: where the design
/// projection lands in the video) and silhouette dilation `δ` (px, outline
/// edges pushed outwards) to frame 1's fitted edge lines under its known pose:
/// each line's offset from its true edge is `n·(dx, dy) + δ·[silhouette]`.
/// `None` unless enough lines of both kinds agree to a fraction of a pixel.
/// `quads` must come from a detector with no silhouette shift.
pub fn calibrate_first_frame(
    quads: &[crate::detect::Quad],
    cube: &Cube,
    pose: &Pose,
    k: &Intrinsics,
) -> Option<(f64, f64, f64)> {
    let proj = project_faces(cube, pose, k);
    let mut rows: Vec<([f64; 3], f64)> = Vec::new();
    for q in quads.iter().filter(|q| q.refined && q.area > 800.0) {
        let (Some(lines), Some(p)) = (q.lines, proj[q.color.index()]) else {
            continue;
        };
        for (i, l) in lines.iter().enumerate() {
            if l.samples < 8 {
                continue;
            }
            let mid = (q.corners[i] + q.corners[(i + 1) % 4]) / 2.0;
            // The true edge of this face nearest to the detected one.
            let (dist, m) = (0..4)
                .map(|j| {
                    let m = (p[j] + p[(j + 1) % 4]) / 2.0;
                    ((m - mid).norm(), m)
                })
                .min_by(|a, b| a.0.total_cmp(&b.0))?;
            if dist > 4.0 {
                continue;
            }
            let sil = if l.silhouette { 1.0 } else { 0.0 };
            rows.push(([l.normal.x, l.normal.y, sil], l.offset - l.normal.dot(&m)));
        }
    }
    let n_sil = rows.iter().filter(|r| r.0[2] > 0.5).count();
    if rows.len() < 8 || n_sil < 3 || rows.len() - n_sil < 2 {
        return None;
    }
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    for (a, b) in &rows {
        let a = nalgebra::Vector3::from(*a);
        ata += a * a.transpose();
        atb += a * *b;
    }
    let x = ata.try_inverse()? * atb;
    let rms = (rows
        .iter()
        .map(|(a, b)| (nalgebra::Vector3::from(*a).dot(&x) - b).powi(2))
        .sum::<f64>()
        / rows.len() as f64)
        .sqrt();
    let ok = x.iter().all(|v| v.is_finite()) && x.xy().norm() < 2.0 && x.z.abs() < 1.0 && rms < 0.4;
    ok.then_some((x.x, x.y, x.z))
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let clean = track_with_rms(&[0.0, 0.05, 0.06, 0.04]).noise_scaled(base, &o);
        assert!((clean.w_at - base.w_at / 3.0).abs() < 1e-9 * base.w_at);
        assert!((clean.w_ar - base.w_ar / 3.0).abs() < 1e-9 * base.w_ar);
        assert_eq!((clean.w_t, clean.w_r), (7.0, 3.0));
        assert_eq!(clean.accel_loss_t, base.accel_loss_t);
        let noisy = track_with_rms(&[0.0, 0.8, 0.9, 0.7]).noise_scaled(base, &o);
        assert_eq!((noisy.w_at, noisy.w_ar), (base.w_at, base.w_ar));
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
        ] {
            assert!(Tracker::new(k, cube, None, bad).is_err());
        }
    }
}
