//! One frame in, one result out: detection, face assignment and PnP.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::cube::{Cube, Face};
use crate::detect::{DetectOptions, Detector, Quad};
use crate::error::SolveError;
use crate::image::FrameRef;
use crate::matching::{
    front_winding, front_winding_quad, identity_colors, is_front_facing, match_quads,
    project_faces, FaceMatch, MatchOptions,
};
use crate::pnp::{face_pose_candidates, refine_pose, Correspondence, LmOptions, RobustLoss};
use crate::pose::Pose;

/// Settings of the per-frame solver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SolveOptions {
    /// Face detector settings.
    pub detect: DetectOptions,
    /// Quad-to-face assignment settings.
    pub matching: MatchOptions,
    /// Transition of the Huber loss on corner reprojection errors, px.
    pub huber_px: f64,
    /// A frame whose reprojection RMS exceeds this (px) is not trusted: it gets
    /// the prior (status `predicted`) when there is one.
    pub max_rms_px: f64,
    /// A face whose own reprojection RMS exceeds this (px) and three times every
    /// other face's is dropped from the frame's solution.
    pub outlier_face_px: f64,
    /// How far (degrees) a frame's rotation may plausibly stray from the
    /// constant-velocity prediction: a solution `d` degrees away costs
    /// `(d / this)²` on top of its reprojection RMS (px) when solutions are
    /// compared. A lone face (or a face and a sliver) fits two rotations
    /// about equally (the planar ambiguity), and the RMS difference between
    /// them is often smaller than the decoder's effect on the corners; the
    /// motion says which is the track. Default 20.
    pub prior_rot_sigma_deg: f64,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            detect: DetectOptions::default(),
            matching: MatchOptions::default(),
            huber_px: 1.5,
            max_rms_px: 4.0,
            outlier_face_px: 2.0,
            prior_rot_sigma_deg: 20.0,
        }
    }
}

/// How a frame's pose was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameStatus {
    /// From faces detected in the frame.
    Detected,
    /// No usable face: the pose is the prior (prediction).
    Predicted,
    /// No usable face and no prior: no pose.
    Lost,
}

/// A detected face assigned to a cube face.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FaceObservation {
    /// The cube face.
    pub face: Face,
    /// The colour its pixels matched.
    pub color: Face,
    /// Observed corners, px: `corners[i]` is vertex `face.vertices()[i]`.
    pub corners: [Vector2<f64>; 4],
    /// Quad area, px².
    pub area: f64,
    /// Whether the corners were refined to sub-pixel accuracy.
    pub refined: bool,
    /// Corners that are not observed (where the image border cuts the face,
    /// see [`Quad::clipped`]): `corners[i]` is no vertex when `clipped[i]`.
    #[serde(default, skip_serializing_if = "none_clipped")]
    pub clipped: [bool; 4],
}

fn none_clipped(c: &[bool; 4]) -> bool {
    !c.iter().any(|&c| c)
}

impl FaceObservation {
    /// The 2D–3D correspondences of this face: its four corners, less those
    /// the image border cut.
    pub fn correspondences(&self, cube: &Cube) -> Vec<Correspondence> {
        // Unrefined corners (polygon vertices on the contour) are good to about
        // a pixel, refined ones to a fraction of one.
        let w = if self.refined { 1.0 } else { 0.25 };
        let v = self.face.vertices();
        (0..4)
            .filter(|&i| !self.clipped[i])
            .map(|i| Correspondence {
                object: cube.vertex(v[i]),
                image: self.corners[i],
                weight: w,
            })
            .collect()
    }

    /// Whether the image border cut the face (some corners are unobserved).
    pub fn is_clipped(&self) -> bool {
        !none_clipped(&self.clipped)
    }
}

/// Result of solving one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameResult {
    /// How the pose was obtained.
    pub status: FrameStatus,
    /// Cube pose (cube → camera), when known.
    pub pose: Option<Pose>,
    /// Faces used for the pose.
    pub faces: Vec<FaceObservation>,
    /// All quads the detector found (used or not).
    pub quads: Vec<Quad>,
    /// Reprojection RMS over the used corners, px (NaN without faces).
    pub rms_px: f64,
    /// 1-σ rotation uncertainty, degrees (NaN without faces).
    pub rot_std_deg: f64,
    /// 1-σ translation uncertainty, scene units (NaN without faces).
    pub trans_std: f64,
}

impl FrameResult {
    /// A frame left to the prediction `prior`: no face used, `quads` kept as
    /// found.
    pub fn predicted(quads: Vec<Quad>, prior: Pose) -> Self {
        FrameResult {
            status: FrameStatus::Predicted,
            pose: Some(prior),
            faces: Vec::new(),
            quads,
            rms_px: f64::NAN,
            rot_std_deg: f64::NAN,
            trans_std: f64::NAN,
        }
    }
}

/// Solves frames one at a time; holds the detector's buffers.
#[derive(Debug, Clone)]
pub struct FrameSolver {
    /// Camera of the frames.
    pub intrinsics: Intrinsics,
    /// The proxy cube.
    pub cube: Cube,
    /// Settings.
    pub options: SolveOptions,
    detector: Detector,
}

/// All correspondences of a set of face observations.
pub fn correspondences(faces: &[FaceObservation], cube: &Cube) -> Vec<Correspondence> {
    faces.iter().flat_map(|f| f.correspondences(cube)).collect()
}

impl FrameSolver {
    /// A solver for frames of camera `intrinsics` showing `cube`.
    pub fn new(
        intrinsics: Intrinsics,
        cube: Cube,
        options: SolveOptions,
    ) -> Result<Self, SolveError> {
        intrinsics.validate()?;
        if !(cube.edge.is_finite() && cube.edge > 0.0) {
            return Err(SolveError::InvalidInput(format!(
                "cube edge must be positive, got {}",
                cube.edge
            )));
        }
        if !(options.huber_px > 0.0 && options.max_rms_px > 0.0) {
            return Err(SolveError::InvalidInput(
                "huber_px and max_rms_px must be positive".into(),
            ));
        }
        Ok(FrameSolver {
            intrinsics,
            cube,
            options,
            detector: Detector::new(options.detect)?,
        })
    }

    /// Detects faces in `frame` and solves its pose. `prior` is a pose estimate
    /// (the previous pose or a prediction) used to assign quads to faces;
    /// without it faces are identified by colour. `colors[c]` is the face that
    /// detector colour `c` shows (`None`: no belief); use
    /// [`identity_colors`] for the standard palette.
    pub fn solve(
        &mut self,
        frame: &FrameRef<'_>,
        prior: Option<&Pose>,
        colors: &[Option<Face>; 6],
    ) -> Result<FrameResult, SolveError> {
        if frame.width != self.intrinsics.width || frame.height != self.intrinsics.height {
            return Err(SolveError::InvalidFrame(format!(
                "frame is {}x{} but the camera is {}x{}",
                frame.width, frame.height, self.intrinsics.width, self.intrinsics.height
            )));
        }
        let quads = self.detector.detect(frame);
        Ok(self.solve_quads(quads, prior, colors))
    }

    /// [`FrameSolver::solve`] on quads already detected.
    pub fn solve_quads(
        &self,
        quads: Vec<Quad>,
        prior: Option<&Pose>,
        colors: &[Option<Face>; 6],
    ) -> FrameResult {
        let best = match prior {
            Some(p) => self.solve_with_prior(&quads, p, colors),
            None => self.solve_without_prior(&quads, colors, None),
        };
        self.frame_result(quads, best, prior)
    }

    /// [`FrameSolver::solve_quads`] without a prior (every assignment the
    /// colours and geometry allow), where of the solutions that fit about
    /// equally well the one nearest the pose `near` wins: a tracker's
    /// re-solve after its prediction failed, which must not turn a lone
    /// face by 90° or 180° about its normal at random.
    pub fn solve_quads_near(
        &self,
        quads: Vec<Quad>,
        near: &Pose,
        colors: &[Option<Face>; 6],
    ) -> FrameResult {
        let best = self.solve_without_prior(&quads, colors, Some(near));
        self.frame_result(quads, best, None)
    }

    /// The result of a solve: detected when `best` fits within
    /// [`SolveOptions::max_rms_px`], else predicted at `prior` or lost.
    fn frame_result(
        &self,
        quads: Vec<Quad>,
        best: Option<Solved>,
        prior: Option<&Pose>,
    ) -> FrameResult {
        match (best, prior) {
            (Some(s), _) if s.rms <= self.options.max_rms_px => FrameResult {
                status: FrameStatus::Detected,
                pose: Some(s.pose),
                faces: s.faces,
                quads,
                rms_px: s.rms,
                rot_std_deg: s.rot_std_deg,
                trans_std: s.trans_std,
            },
            (_, Some(p)) => FrameResult::predicted(quads, *p),
            (_, None) => FrameResult {
                status: FrameStatus::Lost,
                pose: None,
                faces: Vec::new(),
                quads,
                rms_px: f64::NAN,
                rot_std_deg: f64::NAN,
                trans_std: f64::NAN,
            },
        }
    }

    fn lm(&self) -> LmOptions {
        LmOptions {
            loss: RobustLoss::Huber {
                scale_px: self.options.huber_px,
            },
            ..LmOptions::default()
        }
    }

    fn observations(quads: &[Quad], matches: &[FaceMatch]) -> Vec<FaceObservation> {
        matches
            .iter()
            .map(|m| {
                let q = &quads[m.quad];
                let (qc, qk) = front_winding_quad(q);
                let mut corners = [Vector2::zeros(); 4];
                let mut clipped = [false; 4];
                for k in 0..4 {
                    corners[(k + m.shift) % 4] = qc[k];
                    clipped[(k + m.shift) % 4] = qk[k];
                }
                FaceObservation {
                    face: m.face,
                    color: q.color,
                    corners,
                    area: q.area,
                    refined: q.refined,
                    clipped,
                }
            })
            .collect()
    }

    /// Assigns quads under `init`, refines, then re-assigns under the refined
    /// pose once (a better pose can fix an assignment made under a poor one).
    fn fit_from(&self, quads: &[Quad], init: &Pose, colors: &[Option<Face>; 6]) -> Option<Solved> {
        let mut pose = *init;
        let mut last: Option<Solved> = None;
        for _ in 0..2 {
            let m = match_quads(
                quads,
                &self.cube,
                &pose,
                &self.intrinsics,
                colors,
                &self.options.matching,
            );
            if m.is_empty() {
                return last;
            }
            let mut faces = Self::observations(quads, &m);
            // A border-cut face holds two or three corners: it adds to a
            // whole face's pose, and cannot fix one alone.
            if faces.iter().all(|f| f.is_clipped()) {
                faces.clear();
            }
            if faces.is_empty() {
                return last;
            }
            if let Some(l) = &last {
                if l.faces
                    .iter()
                    .map(|f| f.face)
                    .eq(faces.iter().map(|f| f.face))
                {
                    return last;
                }
            }
            let (faces, r) = self.refine_dropping_outliers(faces, &pose);
            let penalty =
                self.color_penalty(&faces, colors) + self.visibility_penalty(&r.pose, &faces);
            pose = r.pose;
            last = Some(Solved {
                pose: r.pose,
                rms: r.rms_px,
                score: r.rms_px + penalty,
                faces,
                rot_std_deg: r.rot_std_deg,
                trans_std: r.trans_std,
            });
        }
        last
    }

    /// Refines over all faces, then drops the worst face while its reprojection
    /// error stands far above the others' (a sliver seen edge-on, a merged or
    /// clipped region): one bad quad must not drag a frame.
    fn refine_dropping_outliers(
        &self,
        faces: Vec<FaceObservation>,
        init: &Pose,
    ) -> (Vec<FaceObservation>, crate::pnp::PnpResult) {
        let whole: Vec<FaceObservation> =
            faces.iter().filter(|f| !f.is_clipped()).copied().collect();
        let cut = whole.len() < faces.len();
        let (kept, r) = self.drop_outliers(faces, init);
        // Cut faces that leave the fit untrusted go, so that they never cost
        // a frame its whole faces' pose.
        if cut && r.rms_px > self.options.max_rms_px && !whole.is_empty() {
            return self.drop_outliers(whole, init);
        }
        (kept, r)
    }

    /// [`Self::refine_dropping_outliers`] on the faces as given.
    fn drop_outliers(
        &self,
        mut faces: Vec<FaceObservation>,
        init: &Pose,
    ) -> (Vec<FaceObservation>, crate::pnp::PnpResult) {
        let lm = self.lm();
        let mut r = refine_pose(
            &correspondences(&faces, &self.cube),
            &self.intrinsics,
            init,
            &lm,
        );
        while faces.len() > 1 {
            let errs: Vec<f64> = faces
                .iter()
                .map(|f| {
                    crate::pnp::reprojection_rms(
                        &r.pose,
                        &f.correspondences(&self.cube),
                        &self.intrinsics,
                    )
                })
                .collect();
            let (worst, &e) = errs
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1))
                .unwrap();
            let others = errs
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != worst)
                .map(|(_, e)| *e)
                .fold(0.0, f64::max);
            if e < self.options.outlier_face_px.max(3.0 * others) {
                break;
            }
            if faces.iter().filter(|f| !f.is_clipped()).count() == 1 && !faces[worst].is_clipped() {
                // Without their whole face the cut ones cannot stand.
                faces.retain(|f| !f.is_clipped());
            } else {
                faces.remove(worst);
            }
            r = refine_pose(
                &correspondences(&faces, &self.cube),
                &self.intrinsics,
                &r.pose,
                &lm,
            );
        }
        (faces, r)
    }

    fn color_penalty(&self, faces: &[FaceObservation], colors: &[Option<Face>; 6]) -> f64 {
        faces
            .iter()
            .filter(|f| colors[f.color.index()].is_some_and(|b| b != f.face))
            .count() as f64
            * 2.0
    }

    /// Faces the pose shows large but that no quad matched make a pose less
    /// plausible (it resolves which way round a lone face is).
    fn visibility_penalty(&self, pose: &Pose, faces: &[FaceObservation]) -> f64 {
        let proj = project_faces(&self.cube, pose, &self.intrinsics);
        let mut p = 0.0;
        for f in Face::ALL {
            if faces.iter().any(|o| o.face == f) || !is_front_facing(&self.cube, pose, f) {
                continue;
            }
            if let Some(c) = proj[f.index()] {
                let a = crate::detect::polygon::signed_area(&c).abs();
                if a > 2.0 * self.options.detect.min_area_for(self.intrinsics.height) {
                    p += 1.0;
                }
            }
        }
        p
    }

    fn solve_with_prior(
        &self,
        quads: &[Quad],
        prior: &Pose,
        colors: &[Option<Face>; 6],
    ) -> Option<Solved> {
        let motion = |s: &Solved| self.motion_cost(&s.pose, prior);
        let mut best = self.fit_from(quads, prior, colors)?;
        let mut best_total = best.score + motion(&best);
        // IPPE on the largest assigned whole face gives starts independent of
        // the prior, which matters after fast motion.
        let Some(big) = best
            .faces
            .iter()
            .filter(|f| !f.is_clipped())
            .max_by(|a, c| a.area.total_cmp(&c.area))
            .copied()
        else {
            return Some(best);
        };
        for (cand, _) in face_pose_candidates(&self.cube, big.face, &big.corners, &self.intrinsics)
        {
            if let Some(s) = self.fit_from(quads, &cand, colors) {
                // The solution reached from the prior is the tracking hypothesis;
                // another start must explain the corners clearly better to win
                // (a lone face's two IPPE branches often fit about equally).
                let total = s.score + motion(&s);
                let clearly = total < 0.7 * best_total && total + 0.3 < best_total;
                if s.faces.len() >= best.faces.len() && clearly {
                    best = s;
                    best_total = total;
                }
            }
        }
        Some(best)
    }

    /// The cost of `pose` straying from the predicted `prior`, in the units
    /// of a solution's score (see [`SolveOptions::prior_rot_sigma_deg`]).
    pub fn motion_cost(&self, pose: &Pose, prior: &Pose) -> f64 {
        let sigma = self.options.prior_rot_sigma_deg;
        if !(sigma.is_finite() && sigma > 0.0) {
            return 0.0;
        }
        (crate::pose::rotation_angle(&pose.r, &prior.r).to_degrees() / sigma).powi(2)
    }

    fn solve_without_prior(
        &self,
        quads: &[Quad],
        colors: &[Option<Face>; 6],
        near: Option<&Pose>,
    ) -> Option<Solved> {
        let mut found: Vec<Solved> = Vec::new();
        // Hypotheses from the two largest quads: their colour names the face,
        // the four cyclic orders and two IPPE solutions give eight starts each.
        for q in quads.iter().filter(|q| !q.is_clipped()).take(2) {
            let face = colors[q.color.index()].unwrap_or(q.color);
            let qc = front_winding(&q.corners);
            for shift in 0..4 {
                let mut corners = [Vector2::zeros(); 4];
                for (k, c) in qc.iter().enumerate() {
                    corners[(k + shift) % 4] = *c;
                }
                for (cand, _) in face_pose_candidates(&self.cube, face, &corners, &self.intrinsics)
                {
                    found.extend(self.fit_from(quads, &cand, colors));
                }
            }
        }
        let most = found.iter().map(|s| s.faces.len()).max()?;
        found.retain(|s| s.faces.len() == most);
        let Some(near) = near else {
            // The first of the best scores, as the search order found them.
            return found
                .into_iter()
                .reduce(|b, s| if s.score < b.score { s } else { b });
        };
        // A square face fits its corners equally well turned by 90°, 180° or
        // 270° about its normal: among the solutions that are not clearly
        // worse than the best (the rule of `solve_with_prior`), the one
        // nearest the prediction is the tracking hypothesis, never an
        // arbitrary turn of a lone face.
        let best = found.iter().map(|s| s.score).fold(f64::INFINITY, f64::min);
        found
            .into_iter()
            .filter(|s| !(best < 0.7 * s.score && best + 0.3 < s.score))
            .map(|s| (crate::pose::rotation_angle(&s.pose.r, &near.r), s))
            .reduce(|b, c| if c.0 < b.0 { c } else { b })
            .map(|(_, s)| s)
    }
}

struct Solved {
    pose: Pose,
    rms: f64,
    score: f64,
    faces: Vec<FaceObservation>,
    rot_std_deg: f64,
    trans_std: f64,
}

/// Solves a single frame with a fresh solver and the standard palette.
pub fn solve_frame(
    frame: &FrameRef<'_>,
    intrinsics: &Intrinsics,
    cube: &Cube,
    prior: Option<&Pose>,
    options: &SolveOptions,
) -> Result<FrameResult, SolveError> {
    FrameSolver::new(*intrinsics, *cube, *options)?.solve(frame, prior, &identity_colors())
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix3, Rotation3, Vector3};

    use super::*;
    use crate::matching::identity_colors;
    use crate::pose::rotation_angle;
    use crate::render::{render, AntiAlias};

    /// A lone face fits its corners equally well turned by 90°, 180° or 270°
    /// about its normal: the re-solve keeps the turn nearest the pose it is
    /// given, whichever that is.
    #[test]
    fn re_solve_near_a_pose_keeps_a_lone_face_s_turn_nearest_it() {
        let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
        let cube = Cube::for_image(512, k.fy);
        let truth = Pose::new(Matrix3::identity(), Vector3::new(0.02, -0.01, 1.0));
        let img = render(&cube, &truth, &k, AntiAlias::Supersample(2));
        let mut s = FrameSolver::new(k, cube, SolveOptions::default()).unwrap();
        let quads = s
            .solve(&img.as_frame(), None, &identity_colors())
            .unwrap()
            .quads;
        assert_eq!(quads.len(), 1, "one face in view");
        for turn in [0.0f64, 90.0, 180.0, 270.0] {
            // The pose the tracker predicted: this turn about the view axis
            // and 8° more, off any of the lone face's solutions.
            let about = |deg: f64| {
                Rotation3::from_axis_angle(&Vector3::z_axis(), deg.to_radians()).into_inner()
            };
            let near = Pose::new(about(turn + 8.0), truth.t);
            let r = s.solve_quads_near(quads.clone(), &near, &identity_colors());
            assert_eq!(r.status, FrameStatus::Detected);
            let got = r.pose.unwrap();
            let off = rotation_angle(&got.r, &about(turn)).to_degrees();
            assert!(off < 2.0, "turn {turn}: {off:.2} deg from it");
        }
    }
}
