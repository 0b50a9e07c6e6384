//! Sequence tracking (paper Algorithm S1/S2): the streaming [`Tracker`]
//! (frames pushed one at a time; only per-frame correspondences and poses are
//! kept, never frames), its frame-1 calibration of the proxy renderer, and the
//! post-processing of the [`TrackResult`] (temporal smoothing with
//! noise-scaled priors, suspect flags).

mod calibrate;
mod postprocess;
mod tracker;

use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::cube::Cube;
use crate::frame::{correspondences, FaceObservation, FrameStatus, SolveOptions};
use crate::pnp::Correspondence;
use crate::pose::Pose;
use crate::refine::SmoothOptions;

pub use calibrate::calibrate_first_frame;
pub use tracker::{color_erosion_px, Tracker};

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
    /// Single-face frames, and every frame of the track's final run without
    /// two faces, are flagged suspect when their rotation uncertainty exceeds
    /// this (degrees). A lone face's tilt is fixed mostly by the motion on
    /// both sides of it (at the end of a track, one side only), and the
    /// smoothed pose drifts where the uncertainty, which assumes unbiased
    /// corners, says little (docs/measurements.md, Harder damage).
    pub suspect_tail_rot_std_deg: f64,
    /// Frames are flagged suspect when their rotation uncertainty, widened
    /// for the misfit that persists from frame to frame, exceeds this
    /// (degrees): the smoothed uncertainty times `√((1 + ρ)/(1 − ρ))`, ρ the
    /// track's [`TrackResult::residual_persistence`], up to the frame's own
    /// per-frame uncertainty. Default 0.4; 0 turns it off.
    ///
    /// The smoothed uncertainty assumes independent corner errors, but the
    /// corners of a cube that is not quite rigid are off the same way for
    /// tens of frames, which smoothing does not average away, so frames
    /// several degrees off read well under the other limits
    /// (docs/measurements.md, Harder damage).
    pub suspect_persistent_rot_std_deg: f64,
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
    /// on a cleaner video, and the defaults were chosen on videos of this
    /// RMS and more. What the unscaled weights did on cleaner proxies (lone
    /// faces at a track's end drifted, far cubes' depths lagged):
    /// docs/measurements.md, History of choices (Single-face tails; Depth of
    /// small, far cubes).
    pub clean_prior_reference_px: f64,
    /// Smallest scale of [`SmoothOptions::w_ar`] and [`SmoothOptions::w_at`]
    /// that [`Self::clean_prior_reference_px`] applies. Default 1/3: near
    /// noise-free corners still carry small biases that the RMS does not
    /// show, so the prior must not vanish with the RMS (the floors tried:
    /// docs/measurements.md, History of choices, Notes from source comments).
    pub clean_prior_min_scale: f64,
    /// A quad whose area is below this fraction of the area predicted for the
    /// face its colour names is left out of the frame, when that face is
    /// predicted large (at least 3× the detector's minimum area) and the
    /// previous frame was detected. 0 keeps every quad. Default 0.4.
    ///
    /// A face part erased (an occluding blob, a failed generation patch) still
    /// passes the detector as a smaller quad whose corners are not the face's;
    /// under a good prediction a real face never shrinks this much in one
    /// frame, while one such fragment, fitted alone, can throw the pose and
    /// the velocity off for the frames after it.
    pub min_area_ratio: f64,
    /// Factor on the smoothing's rotation acceleration weight
    /// ([`SmoothOptions::w_ar`]) over each run of at least
    /// [`Self::long_run_min_frames`] consecutive single-face frames. Default
    /// 0.4; 1 turns it off.
    ///
    /// Over a long run of weakly fixed lone faces the zero-acceleration prior
    /// holds a real steady acceleration back frame after frame, and the tilt
    /// error that adds up grows with the run's length (docs/measurements.md,
    /// Harder damage).
    pub long_run_rot_accel_scale: f64,
    /// Fewest consecutive single-face frames that
    /// [`Self::long_run_rot_accel_scale`] applies to. Default 10; 0 turns it
    /// off.
    pub long_run_min_frames: usize,
    /// Smallest factor on [`SmoothOptions::w_ar`] over the track's final run
    /// without two faces, where that prior is loosened to the angular
    /// acceleration the track shows on its frames fixed by two or more
    /// faces: the factor is `(1.54 σ_px / √w_ar / a)²`, `a` the 90th
    /// percentile of their acceleration norms (rad/frame²) and `σ_px` the
    /// smoothing's pixel noise,
    /// clamped to `[this, 1]`. 1 turns it off. Default 0.03.
    ///
    /// A lone face seen nearly face-on fixes its tilt hardly at all (0.2 px
    /// of corner error is several degrees), so in a final run the tilt is the
    /// prior's one-sided extrapolation; a prior much stiffer than the track's
    /// real acceleration (a fast spin) carries the last well-fixed angular
    /// velocity on and the error grows with the square of the run's length
    /// (docs/measurements.md, Harder damage). Runs with faces on both sides
    /// are held by them and keep the prior.
    pub motion_prior_min_scale: f64,
    /// Widest colour erosion (px) that frame 1's faces may show before the
    /// detector's colour threshold is loosened, in steps of
    /// [`COLOR_THRESHOLD_STEP`] up to [`COLOR_THRESHOLD_LOOSEST`]: the
    /// erosion is the band inside a refined face outline that the threshold
    /// leaves unlabelled, (area − labelled pixels) / perimeter, the median
    /// over frame 1's faces. Default 1.2; 0 turns it off.
    ///
    /// Where a video's chroma is blurred by a few pixels, a face's outer
    /// pixels keep its luma but lose enough of its colour to fall outside the
    /// threshold; the labels then stop pixels short of the outline, and once the
    /// cube recedes its smaller faces no longer pass as quads
    /// (docs/measurements.md, Harder damage). Videos that label their faces
    /// up to their outlines keep the threshold they were given.
    pub max_color_erosion_px: f64,
    /// Largest distance, as a fraction of the predicted depth, that a frame
    /// solved from one whole face alone (no other face, whole or cut by the
    /// border) may put the cube from the prediction while the last detected
    /// frame is at most [`LONE_FACE_GATE_FRAMES`] back and saw two whole
    /// faces (after lone faces, whose poses scatter by degrees, the
    /// prediction may be far off); beyond it the frame is predicted
    /// instead. Default 0.15; 0 turns it off.
    ///
    /// A lone face's depth comes from its size, so a fragment of it (a blob
    /// erasing part of the face) fitted as the whole face lands the cube far
    /// behind where it is, and the smoothing, whose translation prior is
    /// robust so that real changes of motion pass, follows it
    /// (docs/measurements.md, Harder damage).
    pub max_lone_face_jump: f64,
}

/// How many frames back the last detected frame may lie for
/// [`TrackerOptions::max_lone_face_jump`] to apply: the prediction is then
/// still good to a few per cent of the depth.
pub const LONE_FACE_GATE_FRAMES: usize = 6;

/// How much [`TrackerOptions::max_color_erosion_px`] loosens the colour
/// threshold at a time (RGB distance).
pub const COLOR_THRESHOLD_STEP: f64 = 30.0;

/// The loosest colour threshold [`TrackerOptions::max_color_erosion_px`]
/// goes to (RGB distance): looser ones let mixtures of two faces' colours at
/// their shared edges pass as either (docs/measurements.md, Harder damage).
pub const COLOR_THRESHOLD_LOOSEST: f64 = 130.0;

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
            suspect_persistent_rot_std_deg: 0.4,
            clean_prior_reference_px: 0.5,
            clean_prior_min_scale: 1.0 / 3.0,
            min_area_ratio: 0.4,
            long_run_rot_accel_scale: 0.4,
            long_run_min_frames: 10,
            motion_prior_min_scale: 0.03,
            max_color_erosion_px: 1.2,
            max_lone_face_jump: 0.15,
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

/// `k` with its principal point moved by the registration offset `off` (px):
/// the camera that maps poses to the proxy video's pixels.
fn registered(k: &Intrinsics, off: [f64; 2]) -> Intrinsics {
    Intrinsics {
        cx: k.cx + off[0],
        cy: k.cy + off[1],
        ..*k
    }
}
