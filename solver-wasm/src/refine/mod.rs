//! Sequence refinement (paper Sec. 3.2–3.3, Supp. A.3): temporal smoothing of
//! one track ([`smooth_track`]) and multi-query bundle adjustment of several
//! tracks of one rigid surface ([`bundle_adjust`]).
//!
//! Both minimise, with Levenberg–Marquardt and analytic Jacobians,
//!
//! `Σ_n Σ_c weight_c · ρ(|π(R_n X_c + t_n) − x_c|²)
//!  + Σ_n [w_t |t_{n+1} − t_n|² + w_r |log(R_{n+1} R_nᵀ)|²]
//!  + Σ_n [w_at ρ_t(|t_{n+1} − 2 t_n + t_{n−1}|²) + w_ar ρ_r(|φ_n − φ_{n−1}|²)]`
//!
//! in px², with `φ_n = log(R_{n+1} R_nᵀ)` the inter-frame rotation. The
//! reprojection error is the Euclidean pixel distance, `ρ` the [`RobustLoss`],
//! `ρ_t`, `ρ_r` the [`AccelLoss`] on each acceleration's norm (all handled by
//! iteratively reweighted least squares); the first-order (velocity) terms are
//! plain least squares.
//!
//! **Why a second-order prior.** The velocity terms pull every frame towards
//! its neighbours, i.e. towards standing still: strong enough to remove the
//! per-frame noise they also make a moving object lag. The acceleration terms
//! cost nothing for constant velocity (linear and geodesic motion), so they
//! can be made strong where the motion is smooth; the robust loss caps the
//! pull at the few frames where the motion really changes abruptly.
//!
//! **Rotation terms.** `|log(R)|` here is the norm of the axis-angle vector `w`
//! (radians). The paper writes the Frobenius norm of the matrix logarithm, and
//! `|log(R)|_F² = |[w]×|_F² = 2 |w|²`: a paper weight `w` equals `w_r = 2 w`
//! here. The rotation acceleration compares consecutive inter-frame rotations
//! as axis-angle vectors in the camera frame (left convention): it vanishes for
//! a constant angular velocity.
//!
//! **Units of the weights.** The cost is in px², so `w_t` is px² per scene
//! unit², `w_r` px² per rad², `w_at` px² per (scene unit / frame²)² and `w_ar`
//! px² per (rad / frame²)². Read as a Gaussian prior against pixel noise `σ`
//! (px per coordinate), a weight `w` says the penalised quantity has standard
//! deviation `σ / √w` (per component), with scene units taken as metres at
//! frame 1's unit depth (see [`crate::metrics::MM_PER_UNIT`]). The released
//! code used `w_t = 200`, `w_r = 40` with a cube edge of 0.5; this project's
//! cube edge is `0.15 h / f` (≈ 0.124 at 512 px and 45°), so its translations
//! are about 4× smaller and the same smoothing needs about 16× the
//! translation weight.
//!
//! **Defaults**: no velocity terms; `w_at = 1.5e5` with Huber at 1 mm/frame²,
//! `w_ar = 3e4` with Huber at 1°/frame², so that at a proxy video's pixel
//! noise the Gaussian core spans its smooth accelerations. Beyond the Huber
//! scales the prior is a Laplace tail (a velocity change of `a` costs
//! `2 w c |a|`), so sudden changes are kept rather than spread over several
//! frames. How they were chosen and what the alternatives did:
//! docs/measurements.md, History of choices, Notes from source comments.
//!
//! **Unknowns** are left perturbations `(exp(w) R, t + dt)` of each free pose
//! (as [`Pose::perturbed`]); frame 1 is held fixed unless
//! [`SmoothOptions::fix_first`] is false. The velocity terms couple
//! consecutive frames and the acceleration terms frames up to two apart, so
//! the normal equations are block-banded with 6×6 blocks (bandwidth 1 or 2;
//! plus a dense border of one column per depth scalar in the bundle
//! adjustment) and are solved by banded block Cholesky (and a Schur complement
//! on the border): time and memory grow linearly with the number of frames.
//!
//! **Uncertainties** are the diagonal blocks of `σ² (JᵀWJ)⁻¹` at the solution,
//! with the pixel noise `σ = max(sqrt(Σ weight ρ' e² / dof), min_pixel_sigma)`
//! (per coordinate; dof = 2 × observations − 6 × free frames with data −
//! scalars). The smoothness terms act as a prior of variance `σ² / w`
//! (reweighted by the robust loss where an acceleration is large), so the
//! numbers are as calibrated as the weights are; read them as relative (which
//! frames are poorly determined) more than absolute.

mod banded;
mod bundle;
mod problem;
mod smooth;

use serde::{Deserialize, Serialize};

use crate::error::SolveError;
use crate::pnp::{Correspondence, RobustLoss};
use crate::pose::Pose;

pub use bundle::bundle_adjust;
pub use smooth::{smooth_track, smooth_track_with_depth, smooth_track_with_priors};

/// Robust loss on the norm of an acceleration residual of the second-order
/// smoothness prior (see [`SmoothOptions::accel_loss_t`] and
/// [`SmoothOptions::accel_loss_r`], which give the unit of the scale).
///
/// Below its scale each loss is the plain square; beyond it the prior's pull
/// stops growing (Huber) or fades (Cauchy), so that a real change of velocity,
/// far larger than the smooth motion's accelerations, is kept instead of being
/// spread over the neighbouring frames.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum AccelLoss {
    /// Plain least squares.
    L2,
    /// Huber: quadratic up to `scale`, linear beyond (convex).
    Huber {
        /// Transition point.
        scale: f64,
    },
    /// Cauchy `c² ln(1 + a²/c²)` with `c = scale`: close to the square below
    /// `c`, logarithmic beyond, so a jump's pull fades instead of staying
    /// constant. Not convex: use it from a start near the solution (the
    /// per-frame poses).
    Cauchy {
        /// Scale `c`.
        scale: f64,
    },
}

impl AccelLoss {
    /// The same loss as a [`RobustLoss`] (whose evaluation is unit-agnostic),
    /// its scale multiplied by `unit`.
    pub(crate) fn to_robust(self, unit: f64) -> RobustLoss {
        match self {
            AccelLoss::L2 => RobustLoss::L2,
            AccelLoss::Huber { scale } => RobustLoss::Huber {
                scale_px: scale * unit,
            },
            AccelLoss::Cauchy { scale } => RobustLoss::Cauchy {
                scale_px: scale * unit,
            },
        }
    }
}

/// Settings of [`smooth_track`] and [`bundle_adjust`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SmoothOptions {
    /// Weight of the velocity term `|t_{n+1} − t_n|²`, px² per scene unit².
    /// Default 0: it biases towards standing still, which the acceleration
    /// term does not, so the latter does the smoothing.
    pub w_t: f64,
    /// Weight of the angular velocity term `|log(R_{n+1} R_nᵀ)|²` (axis-angle
    /// norm), px² per rad². Default 0, as `w_t`.
    pub w_r: f64,
    /// Weight of the translation acceleration `ρ_t(|t_{n+1} − 2t_n + t_{n−1}|²)`,
    /// px² per (scene unit / frame²)²: a prior standard deviation of
    /// `σ_px / √w_at` per component against pixel noise `σ_px`. Default 1.5e5
    /// (2.6 mm/frame² at 1 px).
    pub w_at: f64,
    /// Weight of the rotation acceleration `ρ_r(|φ_n − φ_{n−1}|²)` with
    /// `φ_n = log(R_{n+1} R_nᵀ)`, px² per (rad / frame²)². Default 3e4
    /// (0.33°/frame² at 1 px).
    pub w_ar: f64,
    /// Robust loss on the translation acceleration's norm, scale in scene
    /// units per frame² (0.001 is 1 mm/frame² with frame 1's unit depth taken
    /// as 1 m, as [`crate::metrics`] does). Default Huber at 1 mm/frame².
    pub accel_loss_t: AccelLoss,
    /// Robust loss on the rotation acceleration's norm, scale in degrees per
    /// frame². Default Huber at 1°/frame².
    pub accel_loss_r: AccelLoss,
    /// Loss on each correspondence's reprojection error. Default
    /// Huber with a 1.5 px transition, as the per-frame solver.
    pub loss: RobustLoss,
    /// Most damped linear solves (accepted and rejected steps). Default 100.
    pub max_iterations: usize,
    /// Hold frame 1's pose (and in the bundle adjustment every track's frame 1)
    /// at its initial value, as the paper does: it is the canonical pose the
    /// proxy video was generated from. Set false for a track whose first pose
    /// is itself an estimate. Default true.
    pub fix_first: bool,
    /// Stop when every rotation step is below this (radians), every
    /// translation step below this times `|t|`, and every log-scale step below
    /// this. Default 1e-10.
    pub step_tolerance: f64,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    /// Default 1e-8: the cost is about `2σ²` per correspondence, so for a
    /// 49-frame track this stops once a step moves the estimate by a few
    /// thousandths of its standard deviation. Frames that see a single face
    /// are weakly determined and make Gauss–Newton converge linearly, so a
    /// tighter tolerance costs many iterations for no visible change.
    pub cost_tolerance: f64,
    /// Initial damping relative to the normal matrix's diagonal. Default 1e-3.
    pub initial_damping: f64,
    /// Floor on the estimated pixel noise (1-sigma per coordinate, px) used for
    /// the uncertainties. Default 0.1.
    pub min_pixel_sigma: f64,
}

impl Default for SmoothOptions {
    fn default() -> Self {
        SmoothOptions {
            w_t: 0.0,
            w_r: 0.0,
            w_at: 1.5e5,
            w_ar: 3e4,
            accel_loss_t: AccelLoss::Huber { scale: 0.001 },
            accel_loss_r: AccelLoss::Huber { scale: 1.0 },
            loss: RobustLoss::Huber { scale_px: 1.5 },
            max_iterations: 100,
            fix_first: true,
            step_tolerance: 1e-10,
            cost_tolerance: 1e-8,
            initial_damping: 1e-3,
            min_pixel_sigma: 0.1,
        }
    }
}

impl SmoothOptions {
    /// Whether the acceleration terms are on (and the normal matrix has
    /// bandwidth 2 rather than 1).
    pub(crate) fn has_accel(&self) -> bool {
        self.w_at > 0.0 || self.w_ar > 0.0
    }

    /// The acceleration losses in the solver's units: scene units and radians.
    pub(crate) fn accel_losses(&self) -> (RobustLoss, RobustLoss) {
        (
            self.accel_loss_t.to_robust(1.0),
            self.accel_loss_r.to_robust(1f64.to_radians()),
        )
    }

    fn validate(&self) -> Result<(), SolveError> {
        let finite_nonneg = |v: f64| v.is_finite() && v >= 0.0;
        let weights = [self.w_t, self.w_r, self.w_at, self.w_ar];
        if !weights.iter().all(|&w| finite_nonneg(w)) {
            return Err(SolveError::InvalidInput(format!(
                "smoothness weights must be finite and non-negative, got w_t = {}, w_r = {}, \
                 w_at = {}, w_ar = {}",
                self.w_t, self.w_r, self.w_at, self.w_ar
            )));
        }
        if !self.loss.is_valid() {
            return Err(SolveError::InvalidInput(format!(
                "robust loss needs a finite positive scale, got {:?}",
                self.loss
            )));
        }
        let (lt, lr) = self.accel_losses();
        if !(lt.is_valid() && lr.is_valid()) {
            return Err(SolveError::InvalidInput(format!(
                "acceleration losses need finite positive scales, got {:?} and {:?}",
                self.accel_loss_t, self.accel_loss_r
            )));
        }
        let ok = finite_nonneg(self.step_tolerance)
            && finite_nonneg(self.cost_tolerance)
            && self.initial_damping.is_finite()
            && self.initial_damping > 0.0
            && finite_nonneg(self.min_pixel_sigma);
        if !ok {
            return Err(SolveError::InvalidInput(
                "tolerances and the noise floor must be finite and non-negative, \
                 the initial damping positive"
                    .into(),
            ));
        }
        Ok(())
    }
}

/// The parts of the cost at one estimate, px².
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct CostTerms {
    /// `Σ weight · ρ(e²)` over all correspondences.
    pub reprojection: f64,
    /// `w_t Σ |t_{n+1} − t_n|²`.
    pub translation: f64,
    /// `w_r Σ |log(R_{n+1} R_nᵀ)|²`.
    pub rotation: f64,
    /// `w_at Σ ρ_t(|t_{n+1} − 2t_n + t_{n−1}|²)`.
    pub accel_translation: f64,
    /// `w_ar Σ s_n ρ_r(|φ_n − φ_{n−1}|²)` (`s_n` 1 unless a per-frame factor
    /// is given, see [`smooth_track_with_priors`]).
    pub accel_rotation: f64,
    /// `Σ_n w_n ρ_n((t_n.z − d_n)²)` of the depth priors ([`DepthTerm`]).
    pub depth: f64,
}

impl CostTerms {
    /// The whole cost, px².
    pub fn total(&self) -> f64 {
        self.reprojection
            + self.translation
            + self.rotation
            + self.accel_translation
            + self.accel_rotation
            + self.depth
    }
}

/// Outcome of [`smooth_track`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SmoothResult {
    /// Refined pose of every frame (cube → camera); frame 1 unchanged when held
    /// fixed.
    pub poses: Vec<Pose>,
    /// Damped linear solves performed.
    pub iterations: usize,
    /// Cost at the initial poses, px².
    pub initial_cost: f64,
    /// Cost at the returned poses, px².
    pub final_cost: f64,
    /// The parts of `final_cost`.
    pub final_terms: CostTerms,
    /// Whether a stopping criterion was met (rather than the iteration limit
    /// or a numerical failure).
    pub converged: bool,
    /// Per frame, largest 1-sigma rotation uncertainty (any axis), degrees; 0
    /// for a fixed frame, infinite where the normal matrix is singular.
    pub rot_std_deg: Vec<f64>,
    /// Per frame, largest 1-sigma translation uncertainty, scene units; 0 for
    /// a fixed frame.
    pub trans_std: Vec<f64>,
    /// Pixel noise behind the uncertainties (1-sigma per coordinate), px.
    pub sigma_px: f64,
}

/// A soft prior on one frame's depth: `weight · ρ((t.z − target)²)` (px²)
/// is added to the smoothing cost, `ρ` Cauchy at `loss_scale`, with `t` the
/// frame's translation (the cube centre, the tracked point, in the camera).
///
/// It is how a depth map's measurement of the tracked point enters the
/// smoother ([`crate::depth`] makes them): Cauchy because a map can be wrong
/// by far more than its noise, and a wrong value's pull then fades instead
/// of growing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DepthTerm {
    /// 0-based frame.
    pub frame: usize,
    /// The depth the map says, scene units.
    pub target: f64,
    /// px² per scene unit²: pixel noise² over the map's depth variance.
    pub weight: f64,
    /// Cauchy scale, scene units.
    pub loss_scale: f64,
}

impl DepthTerm {
    fn is_usable(&self) -> bool {
        self.target.is_finite()
            && self.weight.is_finite()
            && self.weight > 0.0
            && self.loss().is_valid()
    }

    fn loss(&self) -> RobustLoss {
        RobustLoss::Cauchy {
            scale_px: self.loss_scale,
        }
    }
}

/// One query's track for [`bundle_adjust`]: its per-frame correspondences
/// (points in that proxy cube's frame, pixels) and initial poses.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BundleTrack {
    /// `correspondences[n]`: frame n's correspondences (empty for a predicted frame).
    pub correspondences: Vec<Vec<Correspondence>>,
    /// `init[n]`: frame n's initial pose. Frame 1's fixes the proxy's rigid
    /// offset from the first track; for the first track every frame's is the
    /// start of the shared motion.
    pub init: Vec<Pose>,
}

/// Outcome of [`bundle_adjust`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BundleResult {
    /// `poses[q][n]`: pose of track q in frame n, in that track's own units
    /// (its input cube, frame-1 depth as in its input), so that it projects
    /// the track's correspondences as the fitted model does. In the first
    /// track's units the cube has edge `scales[q] × edge` and the translation
    /// is `scales[q] × t`.
    pub poses: Vec<Vec<Pose>>,
    /// Depth scalars `s_q` (`s_1 = 1`): track q's true size and depth relative
    /// to the first track's, given that every proxy starts at unit depth.
    pub scales: Vec<f64>,
    /// 1-sigma of each `s_q` (0 for the first track).
    pub scale_std: Vec<f64>,
    /// Damped linear solves performed.
    pub iterations: usize,
    /// Cost at the start (all `s_q = 1`), px².
    pub initial_cost: f64,
    /// Cost at the result, px².
    pub final_cost: f64,
    /// The parts of `final_cost`.
    pub final_terms: CostTerms,
    /// Whether a stopping criterion was met.
    pub converged: bool,
    /// Per frame, largest 1-sigma rotation uncertainty of the shared motion
    /// (the first track's pose), degrees; 0 for a fixed frame.
    pub rot_std_deg: Vec<f64>,
    /// Per frame, largest 1-sigma translation uncertainty of the first track's
    /// pose, scene units; 0 for a fixed frame.
    pub trans_std: Vec<f64>,
    /// Pixel noise behind the uncertainties, px.
    pub sigma_px: f64,
}

/// Checks one track's shape and initial poses.
fn validate_track(
    corr: &[Vec<Correspondence>],
    init: &[Pose],
    what: &str,
) -> Result<(), SolveError> {
    if init.is_empty() {
        return Err(SolveError::InvalidInput(format!("{what}: no frames")));
    }
    if corr.len() != init.len() {
        return Err(SolveError::InvalidInput(format!(
            "{what}: {} frames of correspondences but {} initial poses",
            corr.len(),
            init.len()
        )));
    }
    if let Some(n) = init.iter().position(|p| !p.is_valid(1e-6)) {
        return Err(SolveError::InvalidInput(format!(
            "{what}: initial pose of frame {n} is not a finite proper rigid transform"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod synth;
