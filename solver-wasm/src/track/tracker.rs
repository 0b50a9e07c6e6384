//! The streaming tracker: detection, face assignment and per-frame PnP of each
//! pushed frame, with a constant-velocity prediction and re-matching of
//! frames whose fit is far worse than the recent ones'.

use nalgebra::{Vector2, Vector3};

use super::{
    InitSource, TrackResult, TrackedFrame, TrackerOptions, COLOR_THRESHOLD_LOOSEST,
    COLOR_THRESHOLD_STEP, LONE_FACE_GATE_FRAMES,
};
use crate::camera::Intrinsics;
use crate::canonical::canonical_pose;
use crate::cube::{Cube, Face};
use crate::detect::polygon::signed_area;
use crate::detect::{Detector, Quad};
use crate::error::SolveError;
use crate::frame::{correspondences, FaceObservation, FrameResult, FrameSolver, FrameStatus};
use crate::image::FrameRef;
use crate::matching::{
    front_winding, identity_colors, is_front_facing, project_faces, quad_face_distance,
};
use crate::pnp::reprojection_rms;
use crate::pose::{Pose, Velocity};

/// Streaming tracker. Create with the camera and (optionally) the query pixel,
/// [`push`](Tracker::push) every frame, then [`finish`](Tracker::finish).
#[derive(Debug, Clone)]
pub struct Tracker {
    pub(super) intrinsics: Intrinsics,
    pub(super) cube: Cube,
    pub(super) options: TrackerOptions,
    pub(super) query: Option<Vector2<f64>>,
    pub(super) init: InitSource,
    pub(super) registration: [f64; 2],
    pub(super) silhouette_shift: f64,
    pub(super) detector: Detector,
    pub(super) solver: FrameSolver,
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
        if !(0.0..1.0).contains(&options.min_area_ratio) {
            return Err(SolveError::InvalidInput(format!(
                "min_area_ratio must be in [0, 1), got {}",
                options.min_area_ratio
            )));
        }
        if !(options.long_run_rot_accel_scale.is_finite()
            && options.long_run_rot_accel_scale >= 0.0)
        {
            return Err(SolveError::InvalidInput(format!(
                "long_run_rot_accel_scale must be finite and >= 0, got {}",
                options.long_run_rot_accel_scale
            )));
        }
        if !(options.motion_prior_min_scale >= 0.0 && options.motion_prior_min_scale <= 1.0) {
            return Err(SolveError::InvalidInput(format!(
                "motion_prior_min_scale must be in [0, 1], got {}",
                options.motion_prior_min_scale
            )));
        }
        for (name, v) in [
            ("max_color_erosion_px", options.max_color_erosion_px),
            ("max_lone_face_jump", options.max_lone_face_jump),
            (
                "suspect_persistent_rot_std_deg",
                options.suspect_persistent_rot_std_deg,
            ),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SolveError::InvalidInput(format!(
                    "{name} must be finite and >= 0 (0 turns it off), got {v}"
                )));
            }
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
        self.push_with(frame.width, frame.height, &mut |d| d.detect(frame))
    }

    /// [`push`](Self::push) of a `width × height` frame that `detect` finds
    /// the faces of with the detector it is given (up to four times on frame
    /// 1, which may loosen the colour threshold and recalibrate the detector
    /// in between): a frame held in another form
    /// ([`Detector::detect_yuv420`]) then tracks as its pixels would.
    pub(crate) fn push_with(
        &mut self,
        width: u32,
        height: u32,
        detect: &mut dyn FnMut(&mut Detector) -> Vec<Quad>,
    ) -> Result<&TrackedFrame, SolveError> {
        self.check_size(width, height)?;
        let mut quads = detect(&mut self.detector);
        if !self.frames.is_empty() {
            return self.push_quads(width, height, quads);
        }
        quads = self.loosen_color_threshold(quads, detect);
        // Frame 1 calibrates on, and learns the colours from, whole faces.
        quads.retain(|q| !q.is_clipped());
        let calibrated = self.calibrate(&quads);
        let mut quads = if calibrated {
            detect(&mut self.detector)
        } else {
            quads
        };
        quads.retain(|q| !q.is_clipped());
        let tracked = self.first_frame(quads)?;
        self.frames.push(tracked);
        Ok(self.frames.last().unwrap())
    }

    /// Frame 1's `quads`, detected again with a looser colour threshold
    /// while their colour erosion exceeds
    /// [`TrackerOptions::max_color_erosion_px`]; the detector and the
    /// options keep the threshold found.
    fn loosen_color_threshold(
        &mut self,
        mut quads: Vec<Quad>,
        detect: &mut dyn FnMut(&mut Detector) -> Vec<Quad>,
    ) -> Vec<Quad> {
        let limit = self.options.max_color_erosion_px;
        let mut opts = self.options.solve.detect;
        let min_area = 1.6 * opts.min_area_for(self.intrinsics.height);
        while limit > 0.0
            && color_erosion_px(&quads, min_area).is_some_and(|e| e > limit)
            && opts.color_threshold + COLOR_THRESHOLD_STEP <= COLOR_THRESHOLD_LOOSEST
        {
            opts.color_threshold += COLOR_THRESHOLD_STEP;
            let Ok(d) = Detector::new(opts) else { break };
            self.detector = d;
            self.options.solve.detect = opts;
            self.solver.options.detect = opts;
            quads = detect(&mut self.detector);
        }
        quads
    }

    /// The detector frames after the first are detected with (frame 1 may
    /// recalibrate it): a clone detects any later frame on another thread to
    /// the same quads [`push`](Self::push) would find.
    pub fn detector(&self) -> &Detector {
        &self.detector
    }

    /// Matches and solves the next frame from the quads [`detector`](Self::detector)
    /// found in its `width × height` pixels, elsewhere. Frame 1 must come
    /// through [`push`](Self::push), since it calibrates the detector on its
    /// own pixels; with the same quads the result is that of `push`.
    pub fn push_quads(
        &mut self,
        width: u32,
        height: u32,
        quads: Vec<Quad>,
    ) -> Result<&TrackedFrame, SolveError> {
        self.check_size(width, height)?;
        if self.frames.is_empty() {
            return Err(SolveError::InvalidInput(
                "frame 1 calibrates the detector on its pixels: push it, not its quads".into(),
            ));
        }
        let tracked = self.next_frame(quads);
        self.frames.push(tracked);
        Ok(self.frames.last().unwrap())
    }

    fn check_size(&self, width: u32, height: u32) -> Result<(), SolveError> {
        let k = &self.intrinsics;
        if width != k.width || height != k.height {
            return Err(SolveError::InvalidFrame(format!(
                "frame {} is {}x{} but the video is {}x{}",
                self.frames.len(),
                width,
                height,
                k.width,
                k.height
            )));
        }
        Ok(())
    }

    fn first_frame(&mut self, quads: Vec<Quad>) -> Result<TrackedFrame, SolveError> {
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
                let v = p.apply(&Vector3::new(h, h, -h));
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
            let best = Face::ALL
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
                        clipped: [false; 4],
                    });
                }
            }
        }
        let rms = if faces.is_empty() {
            f64::NAN
        } else {
            reprojection_rms(&pose, &correspondences(&faces, &self.cube), &k)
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

    fn next_frame(&mut self, quads: Vec<Quad>) -> TrackedFrame {
        let last = self.frames.last().unwrap();
        let (prev_pose, prev_index) = (last.pose, last.index);
        let prior = self.velocity.predict(&prev_pose);
        let quads = if last.status == FrameStatus::Detected {
            self.drop_eroded(quads, &prior)
        } else {
            quads
        };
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
            let alt = self.solver.solve_quads_near(quads, &prior, &self.colors);
            let better = alt.status == FrameStatus::Detected
                && (r.status != FrameStatus::Detected
                    || alt.faces.len() > r.faces.len()
                    || (alt.faces.len() == r.faces.len() && alt.rms_px < 0.7 * r.rms_px));
            if better {
                r = alt;
                rematched = true;
            }
        }
        if self.lone_face_jumps(&r, &prior) {
            r = FrameResult::predicted(r.quads, prior);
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

    /// Whether `r`, solved from one whole face alone, puts the cube farther from
    /// the prediction `prior` than [`TrackerOptions::max_lone_face_jump`]
    /// allows while the last detected frame is recent and saw two whole faces.
    fn lone_face_jumps(&self, r: &FrameResult, prior: &Pose) -> bool {
        let limit = self.options.max_lone_face_jump;
        let (FrameStatus::Detected, Some(pose)) = (r.status, r.pose) else {
            return false;
        };
        // The prediction is good only from a frame that two faces fixed: after
        // lone faces, whose poses scatter by degrees, it may be far off.
        let recent = self
            .frames
            .iter()
            .rev()
            .take(LONE_FACE_GATE_FRAMES)
            .find(|f| f.status == FrameStatus::Detected)
            .is_some_and(|f| f.faces.iter().filter(|o| !o.is_clipped()).count() >= 2);
        let lone = matches!(r.faces.as_slice(), [f] if !f.is_clipped());
        limit > 0.0 && recent && lone && prior.t.z > 0.0 && {
            (pose.t - prior.t).norm() > limit * prior.t.z
        }
    }

    /// `quads` less those far smaller than the face their colour names is
    /// predicted to be under `prior` ([`TrackerOptions::min_area_ratio`]).
    fn drop_eroded(&self, mut quads: Vec<Quad>, prior: &Pose) -> Vec<Quad> {
        let ratio = self.options.min_area_ratio;
        if ratio <= 0.0 {
            return quads;
        }
        let proj = project_faces(&self.cube, prior, &self.intrinsics);
        let large = 3.0
            * self
                .options
                .solve
                .detect
                .min_area_for(self.intrinsics.height);
        quads.retain(|q| {
            let Some(face) = self.colors[q.color.index()] else {
                return true;
            };
            let predicted = match proj[face.index()] {
                Some(c) if is_front_facing(&self.cube, prior, face) => signed_area(&c).abs(),
                _ => 0.0,
            };
            // A cut face's visible area is not its area; matching checks
            // its corners against the prediction instead.
            q.is_clipped() || predicted < large || q.area >= ratio * predicted
        });
        quads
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

/// The median colour erosion (px) of the whole refined quads of at least
/// `min_area` px²: (area − labelled pixels) / perimeter, how far inside the
/// refined outline the colour threshold stops labelling; `None` without
/// such quads.
pub fn color_erosion_px(quads: &[Quad], min_area: f64) -> Option<f64> {
    let mut e: Vec<f64> = quads
        .iter()
        .filter(|q| q.refined && !q.is_clipped() && q.area >= min_area)
        .map(|q| {
            let perimeter: f64 = (0..4)
                .map(|i| (q.corners[i] - q.corners[(i + 1) % 4]).norm())
                .sum();
            (q.area - q.pixels as f64) / perimeter.max(1.0)
        })
        .collect();
    if e.is_empty() {
        return None;
    }
    e.sort_by(|a, b| a.total_cmp(b));
    Some(e[e.len() / 2])
}
