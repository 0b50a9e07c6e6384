//! PnP: the cube's pose from 2D–3D correspondences.
//!
//! Two building blocks (DESIGN.md: "IPPE-square on one face to start, then all
//! correspondences"):
//!
//! - [`ippe`] / [`face_pose_candidates`]: Infinitesimal Plane-based Pose
//!   Estimation (Collins & Bartoli 2014) for one planar target, giving both
//!   candidate poses of the classic planar two-fold ambiguity;
//! - [`refine_pose`]: Levenberg–Marquardt over every correspondence of a frame,
//!   with an optional robust loss (Huber or Cauchy) and 1-sigma uncertainties.
//!
//! [`project_with_jacobian`] is the shared projection model (pixel position and
//! its derivative with respect to a left perturbation of the pose) that the
//! temporal smoothing and the bundle adjustment reuse.
//!
//! Units: pixels for image quantities, the cube's scene units for translations,
//! radians inside the optimiser, degrees only in reported uncertainties.

use nalgebra::{
    DMatrix, Matrix2, Matrix2x3, Matrix2x6, Matrix3, Matrix6, SymmetricEigen, Vector2, Vector3,
    Vector6,
};
use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::cube::{Cube, Face};
use crate::error::SolveError;
use crate::pose::{orthonormalize, skew, so3_exp, Pose};

// ---------------------------------------------------------------------------
// Projection model
// ---------------------------------------------------------------------------

/// Whether a camera-frame depth is strictly in front of the camera; false for NaN.
#[inline]
fn in_front(z: f64) -> bool {
    z > 0.0
}

/// Projects the cube-frame point `x` under `pose` and `k`, with the Jacobian of
/// the pixel position with respect to a left perturbation of the pose.
///
/// Returns the pixel `(u, v)` and the 2×6 Jacobian `d(u, v) / d(w, dt)`, where
/// the perturbed pose is [`Pose::perturbed`]`(w, dt)` = `(exp(w) R, t + dt)`:
/// columns 0..3 are per radian of `w` (camera-frame axis-angle), columns 3..6
/// per scene unit of `dt`. Returns `None` when the point is at or behind the
/// camera (`z <= 0` in the camera frame) or the result is not finite.
#[inline]
pub fn project_with_jacobian(
    pose: &Pose,
    x: &Vector3<f64>,
    k: &Intrinsics,
) -> Option<(Vector2<f64>, Matrix2x6<f64>)> {
    let rx = pose.r * x;
    let p = rx + pose.t;
    if !in_front(p.z) {
        return None;
    }
    let iz = 1.0 / p.z;
    let (xn, yn) = (p.x * iz, p.y * iz);
    let uv = Vector2::new(k.fx * xn + k.cx, k.fy * yn + k.cy);
    let dproj = Matrix2x3::new(
        k.fx * iz,
        0.0,
        -k.fx * xn * iz,
        0.0,
        k.fy * iz,
        -k.fy * yn * iz,
    );
    // exp(w) R x ≈ R x + w × (R x) = R x − [R x]× w.
    let drot = dproj * (-skew(&rx));
    let mut jac = Matrix2x6::zeros();
    jac.fixed_view_mut::<2, 3>(0, 0).copy_from(&drot);
    jac.fixed_view_mut::<2, 3>(0, 3).copy_from(&dproj);
    if uv.iter().chain(jac.iter()).all(|v| v.is_finite()) {
        Some((uv, jac))
    } else {
        None
    }
}

// ---------------------------------------------------------------------------
// IPPE
// ---------------------------------------------------------------------------

/// Smallest/largest eigenvalue ratio of a point set's 2×2 scatter below which
/// the set counts as collinear (a width ratio of 1e-6).
const COLLINEAR_RATIO: f64 = 1e-12;

/// Hartley normalisation: centroid to the origin, mean distance to √2.
/// Returns `(centroid, scale)`, or `None` when the points coincide.
fn hartley(points: &[Vector2<f64>]) -> Option<(Vector2<f64>, f64)> {
    let n = points.len() as f64;
    let c = points.iter().sum::<Vector2<f64>>() / n;
    let mean_dist = points.iter().map(|p| (p - c).norm()).sum::<f64>() / n;
    if !(mean_dist.is_finite() && mean_dist > f64::MIN_POSITIVE * 1e3) {
        return None;
    }
    Some((c, std::f64::consts::SQRT_2 / mean_dist))
}

/// Whether the points span a plane region rather than a line or a point.
fn spans_2d(points: &[Vector2<f64>], centroid: &Vector2<f64>) -> bool {
    let mut s = Matrix2::zeros();
    for p in points {
        let d = p - centroid;
        s += d * d.transpose();
    }
    let e = s.symmetric_eigenvalues();
    let (lo, hi) = (e.min(), e.max());
    hi > 0.0 && lo > COLLINEAR_RATIO * hi
}

/// Normalised DLT homography mapping `src` (plane coordinates) to `dst`
/// (normalised image coordinates), up to scale. Exact for four points in
/// general position. `None` when the solution is not unique.
fn homography_dlt(src: &[Vector2<f64>], dst: &[Vector2<f64>]) -> Option<Matrix3<f64>> {
    let (cs, ss) = hartley(src)?;
    let (cd, sd) = hartley(dst)?;
    let n = src.len();
    // Four points give 8 equations; pad to 9 rows so that the SVD returns the
    // full right singular basis, null vector included.
    let rows = (2 * n).max(9);
    let mut a = DMatrix::<f64>::zeros(rows, 9);
    for (i, (s, d)) in src.iter().zip(dst).enumerate() {
        let (x, y) = ((s.x - cs.x) * ss, (s.y - cs.y) * ss);
        let (u, v) = ((d.x - cd.x) * sd, (d.y - cd.y) * sd);
        let r0 = 2 * i;
        let r1 = r0 + 1;
        for (j, val) in [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v]
            .into_iter()
            .enumerate()
        {
            a[(r0, j)] = val;
        }
        for (j, val) in [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u]
            .into_iter()
            .enumerate()
        {
            a[(r1, j)] = val;
        }
    }
    let svd = a.try_svd(false, true, f64::EPSILON, 0)?;
    let v_t = svd.v_t?;
    let sv = &svd.singular_values;
    let mut order: Vec<usize> = (0..sv.len()).collect();
    order.sort_by(|&i, &j| sv[i].total_cmp(&sv[j]));
    let (smallest, second, largest) = (order[0], order[1], order[sv.len() - 1]);
    // A second (near-)zero singular value means a family of homographies fits:
    // collinear or coincident points.
    if sv[second].is_nan() || sv[second] <= 1e-10 * sv[largest] {
        return None;
    }
    let h = v_t.row(smallest);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let t_src = Matrix3::new(ss, 0.0, -ss * cs.x, 0.0, ss, -ss * cs.y, 0.0, 0.0, 1.0);
    let t_dst_inv = Matrix3::new(1.0 / sd, 0.0, cd.x, 0.0, 1.0 / sd, cd.y, 0.0, 0.0, 1.0);
    let hm = t_dst_inv * hn * t_src;
    hm.iter().all(|v| v.is_finite()).then_some(hm)
}

/// A rotation taking the z axis onto the unit vector `v`.
fn rotation_z_to(v: &Vector3<f64>) -> Matrix3<f64> {
    let axis = Vector3::z().cross(v);
    let s = axis.norm();
    if s < 1e-300 {
        // v is the z axis itself (the principal point): no rotation needed.
        return Matrix3::identity();
    }
    so3_exp(&(axis * (s.atan2(v.z) / s)))
}

/// The two IPPE rotations for a plane whose origin images at normalised
/// coordinates `(p, q)` with homography Jacobian `jac` there.
fn ippe_rotations(jac: &Matrix2<f64>, p: f64, q: f64) -> Option<[Matrix3<f64>; 2]> {
    // In the frame Rv, the origin lies on the optical axis and the projection
    // there is scaled orthographic: J = (1/z) B R̃[0..2, 0..2].
    let rv = rotation_z_to(&Vector3::new(p, q, 1.0).normalize());
    let b = Matrix2::new(
        rv[(0, 0)] - p * rv[(2, 0)],
        rv[(0, 1)] - p * rv[(2, 1)],
        rv[(1, 0)] - q * rv[(2, 0)],
        rv[(1, 1)] - q * rv[(2, 1)],
    );
    let a = b.try_inverse()? * jac;
    // The top-left 2×2 block of a rotation has largest singular value 1, so
    // that singular value of A is the inverse depth.
    let ata = a.transpose() * a;
    let tr = ata.trace();
    let disc = ((ata[(0, 0)] - ata[(1, 1)]).powi(2) + 4.0 * ata[(0, 1)].powi(2)).sqrt();
    let gamma = (0.5 * (tr + disc)).sqrt();
    if !(gamma.is_finite() && gamma > 1e-300) {
        return None;
    }
    let m = a / gamma;
    let b0 = (1.0 - m[(0, 0)].powi(2) - m[(1, 0)].powi(2))
        .max(0.0)
        .sqrt();
    let mut b1 = (1.0 - m[(0, 1)].powi(2) - m[(1, 1)].powi(2))
        .max(0.0)
        .sqrt();
    // Third components must make the two columns orthogonal.
    if m[(0, 0)] * m[(0, 1)] + m[(1, 0)] * m[(1, 1)] > 0.0 {
        b1 = -b1;
    }
    let complete = |s: f64| {
        let c0 = Vector3::new(m[(0, 0)], m[(1, 0)], s * b0);
        let c1 = Vector3::new(m[(0, 1)], m[(1, 1)], s * b1);
        let c2 = c0.cross(&c1);
        // Re-project: when the plane faces the camera b0, b1 come from the
        // square root of a rounding-level number and orthogonality suffers.
        orthonormalize(&(rv * Matrix3::from_columns(&[c0, c1, c2])))
    };
    Some([complete(1.0), complete(-1.0)])
}

/// Translation minimising the algebraic (cross-product) error in normalised
/// image coordinates for a known rotation; exact for noise-free data.
fn translation_for_rotation(
    r: &Matrix3<f64>,
    object: &[Vector2<f64>],
    image_n: &[Vector2<f64>],
) -> Option<Vector3<f64>> {
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for (o, m) in object.iter().zip(image_n) {
        let y = r.fixed_view::<3, 2>(0, 0) * o;
        // x_cam − u z_cam = 0 and y_cam − v z_cam = 0, linear in t.
        let rows = [
            (Vector3::new(1.0, 0.0, -m.x), m.x * y.z - y.x),
            (Vector3::new(0.0, 1.0, -m.y), m.y * y.z - y.y),
        ];
        for (row, rhs) in rows {
            ata += row * row.transpose();
            atb += row * rhs;
        }
    }
    let t = ata.cholesky()?.solve(&atb);
    t.iter().all(|v| v.is_finite()).then_some(t)
}

/// RMS reprojection error (px) of plane points under `pose`; `None` when a
/// point is at or behind the camera.
fn plane_rms(
    pose: &Pose,
    object: &[Vector2<f64>],
    image_px: &[Vector2<f64>],
    k: &Intrinsics,
) -> Option<f64> {
    let mut sum = 0.0;
    for (o, m) in object.iter().zip(image_px) {
        let p = pose.apply(&Vector3::new(o.x, o.y, 0.0));
        if !in_front(p.z) {
            return None;
        }
        sum += (k.project(&p) - m).norm_squared();
    }
    let rms = (sum / object.len() as f64).sqrt();
    rms.is_finite().then_some(rms)
}

/// IPPE (Collins & Bartoli 2014) for a planar target.
///
/// `object[i]` are 2D coordinates (scene units) of points on the plane `z = 0`
/// of the object frame, `image_px[i]` their observations in pixels. Returns the
/// candidate poses (object frame → camera, `X_cam = R X_obj + t`) with their
/// RMS reprojection error in px (per point, Euclidean), best first. Normally two;
/// a candidate that puts a point at or behind the camera is dropped. Exact for
/// noise-free data, including with exactly four points.
///
/// Errors: fewer than 4 points, lengths that differ, non-finite numbers,
/// unusable intrinsics, or degenerate geometry (coincident or collinear object
/// or image points, the plane seen edge-on, no candidate in front of the camera).
pub fn ippe(
    object: &[Vector2<f64>],
    image_px: &[Vector2<f64>],
    k: &Intrinsics,
) -> Result<Vec<(Pose, f64)>, SolveError> {
    let bad = |m: &str| Err(SolveError::InvalidInput(format!("IPPE: {m}")));
    if object.len() != image_px.len() {
        return bad("object and image point counts differ");
    }
    if object.len() < 4 {
        return bad("needs at least 4 points");
    }
    if !object
        .iter()
        .chain(image_px)
        .all(|p| p.x.is_finite() && p.y.is_finite())
    {
        return bad("non-finite coordinates");
    }
    k.validate()?;
    let n = object.len() as f64;
    // Work about the centroid: IPPE linearises at the plane origin, and the
    // centroid is the best-conditioned choice of that origin.
    let centroid = object.iter().sum::<Vector2<f64>>() / n;
    let centred: Vec<Vector2<f64>> = object.iter().map(|p| p - centroid).collect();
    let image_n: Vec<Vector2<f64>> = image_px.iter().map(|p| k.unproject(p).xy()).collect();
    let image_c = image_n.iter().sum::<Vector2<f64>>() / n;
    if !spans_2d(&centred, &Vector2::zeros()) {
        return bad("object points are collinear or coincident");
    }
    if !spans_2d(&image_n, &image_c) {
        return bad("image points are collinear or coincident (plane seen edge-on)");
    }
    let Some(mut h) = homography_dlt(&centred, &image_n) else {
        return bad("homography is not unique (degenerate points)");
    };
    // The origin must image at a finite point.
    if h[(2, 2)].is_nan() || h[(2, 2)].abs() <= 1e-12 * h.norm() {
        return bad("plane origin maps to infinity");
    }
    h /= h[(2, 2)];
    let (p, q) = (h[(0, 2)], h[(1, 2)]);
    let jac = Matrix2::new(
        h[(0, 0)] - p * h[(2, 0)],
        h[(0, 1)] - p * h[(2, 1)],
        h[(1, 0)] - q * h[(2, 0)],
        h[(1, 1)] - q * h[(2, 1)],
    );
    let Some(rots) = ippe_rotations(&jac, p, q) else {
        return bad("homography Jacobian is degenerate");
    };
    let mut out = Vec::with_capacity(2);
    for r in rots {
        let Some(tc) = translation_for_rotation(&r, &centred, &image_n) else {
            continue;
        };
        // Undo the centring: X_cam = R (X − c) + tc.
        let t = tc - r.fixed_view::<3, 2>(0, 0) * centroid;
        let pose = Pose::new(r, t);
        if let Some(rms) = plane_rms(&pose, object, image_px, k) {
            out.push((pose, rms));
        }
    }
    if out.is_empty() {
        return bad("no candidate pose puts the points in front of the camera");
    }
    out.sort_by(|a, b| a.1.total_cmp(&b.1));
    Ok(out)
}

/// The plane frame of `face`: origin at the face centre, x and y along the
/// face's edges, z along the outward normal. Returned as the cube-frame
/// rotation `M = [x y z]` and origin `c`, so `X_cube = M X_plane + c`.
fn face_frame(cube: &Cube, face: Face) -> (Matrix3<f64>, Vector3<f64>) {
    let (a, s) = face.axis_sign();
    let (b, c) = ((a + 1) % 3, (a + 2) % 3);
    let unit = |i: usize| {
        let mut e = Vector3::zeros();
        e[i] = 1.0;
        e
    };
    // e_b × e_c = e_a, so swap the in-plane axes on negative faces to keep
    // the frame right-handed with z outward.
    let (x, y) = if s > 0.0 {
        (unit(b), unit(c))
    } else {
        (unit(c), unit(b))
    };
    (
        Matrix3::from_columns(&[x, y, face.normal()]),
        cube.face_center(face),
    )
}

/// Candidate cube poses from one detected face.
///
/// `corners_px[i]` is the observation (px) of cube vertex `face.vertices()[i]`.
/// Runs [`ippe`] in the face's plane frame and maps each solution to the cube
/// frame (`X_cam = R X_cube + t`, translation in scene units). Returns
/// `(pose, rms_px)` pairs, best first: normally two (the planar ambiguity);
/// candidates that show the face from behind are dropped. Empty for degenerate
/// input (coincident, collinear or non-finite corners, unusable intrinsics).
pub fn face_pose_candidates(
    cube: &Cube,
    face: Face,
    corners_px: &[Vector2<f64>; 4],
    k: &Intrinsics,
) -> Vec<(Pose, f64)> {
    let (m, c) = face_frame(cube, face);
    let object: [Vector2<f64>; 4] = cube
        .face_corners(face)
        .map(|v| (m.transpose() * (v - c)).xy());
    let Ok(cands) = ippe(&object, corners_px, k) else {
        return Vec::new();
    };
    cands
        .into_iter()
        .filter_map(|(plane_pose, rms)| {
            // X_cam = Rp Mᵀ (X_cube − c) + tp.
            let r = plane_pose.r * m.transpose();
            let pose = Pose::new(r, plane_pose.t - r * c);
            let centre = pose.apply(&c);
            let normal = r * face.normal();
            (normal.dot(&centre) < 0.0).then_some((pose, rms))
        })
        .collect()
}

// ---------------------------------------------------------------------------
// Levenberg–Marquardt refinement
// ---------------------------------------------------------------------------

/// One 2D–3D correspondence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Correspondence {
    /// Point in the cube frame, scene units.
    pub object: Vector3<f64>,
    /// Its observation, px.
    pub image: Vector2<f64>,
    /// Relative weight (inverse variance relative to a weight-1 point); must be
    /// finite and positive for the correspondence to be used.
    pub weight: f64,
}

impl Correspondence {
    /// A correspondence with weight 1.
    pub fn new(object: Vector3<f64>, image: Vector2<f64>) -> Self {
        Correspondence {
            object,
            image,
            weight: 1.0,
        }
    }

    /// Whether the numbers are finite and the weight positive; other
    /// correspondences are skipped by the optimisers.
    pub(crate) fn usable(&self) -> bool {
        self.object
            .iter()
            .chain(self.image.iter())
            .all(|v| v.is_finite())
            && self.weight.is_finite()
            && self.weight > 0.0
    }
}

/// Loss applied to each correspondence's reprojection error (Euclidean, px).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum RobustLoss {
    /// Plain least squares.
    #[default]
    L2,
    /// Huber loss: quadratic up to `scale_px`, linear beyond (solved by
    /// iteratively reweighted least squares).
    Huber {
        /// Transition point, px (e.g. 1–2 px for sub-pixel corner detections).
        scale_px: f64,
    },
    /// Cauchy (Lorentzian) loss `c² ln(1 + e²/c²)` with `c = scale_px`: close
    /// to L2 below `c`, logarithmic beyond, so a gross outlier's pull fades
    /// instead of staying constant as with Huber. Not convex: use it from a
    /// start that is already near the solution.
    Cauchy {
        /// Scale `c`, px.
        scale_px: f64,
    },
}

impl RobustLoss {
    /// Cost `ρ(e²)` scaled so that L2 is `e²`, and the IRLS weight `ρ'(e²)`.
    #[inline]
    pub(crate) fn eval(self, e2: f64) -> (f64, f64) {
        match self {
            RobustLoss::L2 => (e2, 1.0),
            RobustLoss::Huber { scale_px } => {
                let d = scale_px;
                if e2 <= d * d {
                    (e2, 1.0)
                } else {
                    let e = e2.sqrt();
                    (2.0 * d * e - d * d, d / e)
                }
            }
            RobustLoss::Cauchy { scale_px } => {
                let c2 = scale_px * scale_px;
                let z = e2 / c2;
                (c2 * z.ln_1p(), 1.0 / (1.0 + z))
            }
        }
    }

    /// Whether the loss's parameters are usable (a finite, positive scale).
    pub(crate) fn is_valid(self) -> bool {
        match self {
            RobustLoss::L2 => true,
            RobustLoss::Huber { scale_px } | RobustLoss::Cauchy { scale_px } => {
                scale_px.is_finite() && scale_px > 0.0
            }
        }
    }
}

/// Settings of [`refine_pose`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LmOptions {
    /// Most damped linear solves (accepted and rejected steps together).
    pub max_iterations: usize,
    /// Loss on the reprojection error.
    pub loss: RobustLoss,
    /// Stop when a step is below this: radians for the rotation, and relative
    /// to `|t|` for the translation.
    pub step_tolerance: f64,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub cost_tolerance: f64,
    /// Initial damping relative to the diagonal of the normal equations.
    pub initial_damping: f64,
    /// Floor on the assumed pixel noise (1-sigma per coordinate, px) for the
    /// reported uncertainties, so that a perfect fit does not claim a perfect pose.
    pub min_pixel_sigma: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        LmOptions {
            max_iterations: 50,
            loss: RobustLoss::L2,
            step_tolerance: 1e-10,
            cost_tolerance: 1e-12,
            initial_damping: 1e-3,
            min_pixel_sigma: 0.1,
        }
    }
}

/// Outcome of [`refine_pose`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PnpResult {
    /// Refined pose, cube frame → camera.
    pub pose: Pose,
    /// RMS reprojection error over the used correspondences (per point,
    /// Euclidean, unweighted), px; infinite when it cannot be evaluated.
    pub rms_px: f64,
    /// Damped linear solves performed.
    pub iterations: usize,
    /// Whether a stopping criterion (small step or small cost change) was met,
    /// rather than the iteration limit or a failure.
    pub converged: bool,
    /// Largest 1-sigma rotation uncertainty (any axis, camera frame), degrees.
    pub rot_std_deg: f64,
    /// Largest 1-sigma translation uncertainty (any direction), scene units.
    pub trans_std: f64,
}

/// RMS reprojection error (px; per point, Euclidean, unweighted) of `pose` over
/// the usable correspondences (finite, positive weight). Infinite when none is
/// usable or one lies at or behind the camera.
pub fn reprojection_rms(pose: &Pose, corr: &[Correspondence], k: &Intrinsics) -> f64 {
    let mut sum = 0.0;
    let mut n = 0usize;
    for c in corr.iter().filter(|c| c.usable()) {
        let p = pose.apply(&c.object);
        if !in_front(p.z) {
            return f64::INFINITY;
        }
        sum += (k.project(&p) - c.image).norm_squared();
        n += 1;
    }
    if n == 0 {
        return f64::INFINITY;
    }
    let rms = (sum / n as f64).sqrt();
    if rms.is_finite() {
        rms
    } else {
        f64::INFINITY
    }
}

/// Normal equations of the (IRLS-weighted) problem at one pose.
struct Normal {
    /// Robust cost `Σ w ρ(e²)`, px².
    cost: f64,
    /// `Σ w ρ' e²`, px², for the noise estimate.
    weighted_sq: f64,
    /// `Σ w ρ' JᵀJ`.
    a: Matrix6<f64>,
    /// `Σ w ρ' Jᵀ r`.
    g: Vector6<f64>,
}

fn normal_equations(
    pose: &Pose,
    corr: &[Correspondence],
    k: &Intrinsics,
    loss: RobustLoss,
) -> Option<Normal> {
    let mut out = Normal {
        cost: 0.0,
        weighted_sq: 0.0,
        a: Matrix6::zeros(),
        g: Vector6::zeros(),
    };
    for c in corr {
        let (uv, j) = project_with_jacobian(pose, &c.object, k)?;
        let r = uv - c.image;
        let e2 = r.norm_squared();
        let (rho, w_irls) = loss.eval(e2);
        let w = c.weight * w_irls;
        out.cost += c.weight * rho;
        out.weighted_sq += w * e2;
        out.a += j.transpose() * j * w;
        out.g += j.transpose() * r * w;
    }
    out.cost.is_finite().then_some(out)
}

fn robust_cost(
    pose: &Pose,
    corr: &[Correspondence],
    k: &Intrinsics,
    loss: RobustLoss,
) -> Option<f64> {
    let mut cost = 0.0;
    for c in corr {
        let p = pose.apply(&c.object);
        if !in_front(p.z) {
            return None;
        }
        cost += c.weight * loss.eval((k.project(&p) - c.image).norm_squared()).0;
    }
    cost.is_finite().then_some(cost)
}

/// Largest standard deviations (rotation in degrees, translation in scene
/// units) from the information matrix `a` and per-coordinate pixel noise `sigma`.
fn uncertainties(a: &Matrix6<f64>, sigma: f64) -> (f64, f64) {
    let Some(inv) = a.cholesky().map(|c| c.inverse()) else {
        return (f64::INFINITY, f64::INFINITY);
    };
    let cov = inv * (sigma * sigma);
    let largest = |m: Matrix3<f64>| {
        let m = (m + m.transpose()) * 0.5;
        SymmetricEigen::new(m).eigenvalues.max().max(0.0).sqrt()
    };
    let rot = largest(cov.fixed_view::<3, 3>(0, 0).into_owned()).to_degrees();
    let trans = largest(cov.fixed_view::<3, 3>(3, 3).into_owned());
    let fix = |v: f64| if v.is_finite() { v } else { f64::INFINITY };
    (fix(rot), fix(trans))
}

/// Levenberg–Marquardt refinement of a pose over 2D–3D correspondences.
///
/// Minimises `Σ weight · ρ(|π(R X + t) − x|²)` (px²) over the six parameters of
/// a left perturbation `(w, dt)` as in [`Pose::perturbed`], with the analytic
/// Jacobian of [`project_with_jacobian`], Marquardt scaling of the damping and
/// Nielsen's damping updates. A robust loss (see [`RobustLoss`]) is handled by
/// iteratively reweighted least squares.
///
/// Correspondences with non-finite numbers or a non-positive weight are
/// skipped. With fewer than 3 usable ones, unusable intrinsics or options, an
/// invalid `init`, or a point at or behind the camera at `init`, the result is
/// `init` with `converged = false`, zero iterations and infinite uncertainties.
/// A trial step that moves a point behind the camera is rejected.
///
/// Uncertainties: covariance `σ² (JᵀWJ)⁻¹` at the solution, with the
/// per-coordinate noise `σ = max(sqrt(Σ w e² / (2n − 6)), min_pixel_sigma)`
/// (`σ = min_pixel_sigma` when n = 3).
pub fn refine_pose(
    corr: &[Correspondence],
    k: &Intrinsics,
    init: &Pose,
    opts: &LmOptions,
) -> PnpResult {
    let used: Vec<Correspondence> = corr.iter().copied().filter(|c| c.usable()).collect();
    let failed = |pose: &Pose| PnpResult {
        pose: *pose,
        rms_px: reprojection_rms(pose, &used, k),
        iterations: 0,
        converged: false,
        rot_std_deg: f64::INFINITY,
        trans_std: f64::INFINITY,
    };
    let opts_ok = opts.loss.is_valid()
        && opts.step_tolerance >= 0.0
        && opts.cost_tolerance >= 0.0
        && opts.initial_damping.is_finite()
        && opts.initial_damping > 0.0
        && opts.min_pixel_sigma.is_finite()
        && opts.min_pixel_sigma >= 0.0;
    if used.len() < 3 || k.validate().is_err() || !init.is_valid(1e-6) || !opts_ok {
        return failed(init);
    }
    let Some(mut normal) = normal_equations(init, &used, k, opts.loss) else {
        return failed(init);
    };

    let mut pose = *init;
    // Moré's scaling: the running maximum of diag(JᵀJ) keeps the damping
    // invariant to the units of rotation (rad) and translation (scene units).
    let mut scale = Vector6::from_fn(|i, _| normal.a[(i, i)]);
    let mut damping = crate::damping::Damping::new(opts.initial_damping);
    let mut converged = false;
    let mut iterations = 0;

    while iterations < opts.max_iterations {
        if normal.cost == 0.0 {
            converged = true;
            break;
        }
        iterations += 1;
        for i in 0..6 {
            scale[i] = scale[i].max(normal.a[(i, i)]);
        }
        let floor = 1e-12 * scale.max().max(f64::MIN_POSITIVE);
        let d = scale.map(|s| s.max(floor));
        let mut damped = normal.a;
        for i in 0..6 {
            damped[(i, i)] += damping.lambda * d[i];
        }
        let Some(chol) = damped.cholesky() else {
            if !damping.reject() {
                break;
            }
            continue;
        };
        let h = -chol.solve(&normal.g);
        let w = h.fixed_rows::<3>(0).into_owned();
        let dt = h.fixed_rows::<3>(3).into_owned();
        let tol = opts.step_tolerance;
        let small_step = w.norm() <= tol && dt.norm() <= tol * (pose.t.norm() + tol);
        let trial = pose.perturbed(&w, &dt);
        // Predicted decrease of the quadratic model 2gᵀh + hᵀAh.
        let predicted = h.dot(&(d.component_mul(&h) * damping.lambda)) - normal.g.dot(&h);
        let new_cost = robust_cost(&trial, &used, k, opts.loss);
        let gain = match new_cost {
            Some(c) if predicted > 0.0 => (normal.cost - c) / predicted,
            _ => -1.0,
        };
        if gain > 0.0 {
            let old_cost = normal.cost;
            let Some(next) = normal_equations(&trial, &used, k, opts.loss) else {
                break;
            };
            pose = trial;
            normal = next;
            damping.accept(gain);
            if small_step || old_cost - normal.cost <= opts.cost_tolerance * old_cost {
                converged = true;
                break;
            }
        } else {
            // A tiny step that does not help: we sit at the minimum to rounding.
            if small_step {
                converged = true;
                break;
            }
            if !damping.reject() {
                break;
            }
        }
    }

    let n = used.len();
    let dof = 2 * n as i64 - 6;
    let sigma_fit = if dof > 0 {
        (normal.weighted_sq / dof as f64).sqrt()
    } else {
        0.0
    };
    let sigma = sigma_fit.max(opts.min_pixel_sigma);
    let (rot_std_deg, trans_std) = uncertainties(&normal.a, sigma);
    PnpResult {
        pose,
        rms_px: reprojection_rms(&pose, &used, k),
        iterations,
        converged,
        rot_std_deg,
        trans_std,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canonical::canonical_pose;
    use crate::pose::rotation_angle;
    use proptest::prelude::*;
    use proptest::test_runner::RngSeed;

    fn setup() -> (Intrinsics, Cube) {
        let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
        let cube = Cube::for_image(512, k.fy);
        (k, cube)
    }

    fn pose_error(a: &Pose, b: &Pose) -> (f64, f64) {
        (rotation_angle(&a.r, &b.r), (a.t - b.t).norm())
    }

    /// Cosine between the outward normal and the direction to the camera;
    /// positive when the face is visible.
    fn facing(pose: &Pose, cube: &Cube, face: Face) -> f64 {
        let c = pose.apply(&cube.face_center(face));
        -(pose.r * face.normal()).dot(&c) / c.norm()
    }

    fn face_pixels(pose: &Pose, cube: &Cube, face: Face, k: &Intrinsics) -> [Vector2<f64>; 4] {
        cube.face_corners(face).map(|v| k.project(&pose.apply(&v)))
    }

    /// The correspondences a detector would give: four per face.
    fn face_correspondences(
        pose: &Pose,
        cube: &Cube,
        faces: &[Face],
        k: &Intrinsics,
    ) -> Vec<Correspondence> {
        faces
            .iter()
            .flat_map(|&f| {
                cube.face_corners(f)
                    .map(|v| Correspondence::new(v, k.project(&pose.apply(&v))))
            })
            .collect()
    }

    /// Deterministic Gaussian noise (SplitMix64 + Box–Muller), so the noise
    /// tests need no extra dependency and never flake.
    struct Gauss(u64);

    impl Gauss {
        fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^= z >> 31;
            ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }

        fn normal(&mut self) -> f64 {
            let (u1, u2) = (self.uniform(), self.uniform());
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        }

        fn vec2(&mut self, sigma: f64) -> Vector2<f64> {
            Vector2::new(self.normal(), self.normal()) * sigma
        }

        fn unit3(&mut self) -> Vector3<f64> {
            Vector3::new(self.normal(), self.normal(), self.normal()).normalize()
        }
    }

    const VISIBLE: [Face; 3] = [Face::NegZ, Face::PosX, Face::PosY];

    fn canonical(k: &Intrinsics, q: (f64, f64)) -> Pose {
        canonical_pose(k, Vector2::new(q.0, q.1))
    }

    fn vec3(r: f64) -> impl Strategy<Value = Vector3<f64>> {
        (-r..r, -r..r, -r..r).prop_map(|(a, b, c)| Vector3::new(a, b, c))
    }

    /// A pose with the cube centre inside the image, 0.5 to 3 units deep.
    fn random_pose() -> impl Strategy<Value = Pose> {
        (vec3(3.0), 100.0..412.0f64, 100.0..412.0f64, 0.5..3.0f64).prop_map(|(w, u, v, z)| {
            let (k, _) = setup();
            Pose::from_axis_angle(w, k.unproject(&Vector2::new(u, v)) * z)
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 256,
            rng_seed: RngSeed::Fixed(0x5eed_0001),
            ..ProptestConfig::default()
        })]

        #[test]
        fn jacobian_matches_central_differences(
            w in vec3(3.0), t in vec3(1.0), z in 1.5..5.0f64, x in vec3(0.5),
        ) {
            let (k, _) = setup();
            let pose = Pose::from_axis_angle(w, Vector3::new(t.x, t.y, z));
            let (uv, jac) = project_with_jacobian(&pose, &x, &k).unwrap();
            prop_assert!((uv - k.project(&pose.apply(&x))).norm() < 1e-12);
            let h = 1e-6;
            for i in 0..6 {
                let mut d = Vector6::zeros();
                d[i] = h;
                let shift = |d: &Vector6<f64>| {
                    let p = pose.perturbed(&d.fixed_rows::<3>(0).into(), &d.fixed_rows::<3>(3).into());
                    k.project(&p.apply(&x))
                };
                let fd = (shift(&d) - shift(&-d)) / (2.0 * h);
                let col = jac.column(i);
                prop_assert!((fd - col).norm() < 1e-5 * (1.0 + col.norm()), "column {i}: fd {fd:?} vs {col:?}");
            }
        }

        #[test]
        fn ippe_recovers_random_pose_from_each_visible_face(pose in random_pose()) {
            let (k, cube) = setup();
            let mut tried = 0;
            for face in Face::ALL {
                // Faces close to edge-on are not detected in practice.
                if facing(&pose, &cube, face) < 0.2 {
                    continue;
                }
                tried += 1;
                let cands = face_pose_candidates(&cube, face, &face_pixels(&pose, &cube, face, &k), &k);
                prop_assert!(!cands.is_empty());
                let (best, rms) = cands[0];
                let (er, et) = pose_error(&best, &pose);
                prop_assert!(er < 1e-9 && et < 1e-9, "{face:?}: rot {er:e} rad, trans {et:e}");
                prop_assert!(rms < 1e-9);
                prop_assert!(best.is_valid(1e-12));
            }
            prop_assert!(tried > 0);
        }

        #[test]
        fn lm_recovers_random_pose_from_all_visible_faces(pose in random_pose()) {
            let (k, cube) = setup();
            let faces: Vec<Face> = Face::ALL.into_iter().filter(|&f| facing(&pose, &cube, f) > 0.05).collect();
            let corr = face_correspondences(&pose, &cube, &faces, &k);
            // Start from IPPE on the most frontal face, as the tracker does.
            let front = *faces.iter().max_by(|a, b| facing(&pose, &cube, **a).total_cmp(&facing(&pose, &cube, **b))).unwrap();
            let init = face_pose_candidates(&cube, front, &face_pixels(&pose, &cube, front, &k), &k)[0].0;
            let res = refine_pose(&corr, &k, &init, &LmOptions::default());
            let (er, et) = pose_error(&res.pose, &pose);
            prop_assert!(res.converged);
            prop_assert!(er < 1e-9 && et < 1e-9, "rot {er:e} rad, trans {et:e}");
            prop_assert!(res.rms_px < 1e-9);
        }

        #[test]
        fn degenerate_or_arbitrary_corners_never_panic(
            c in proptest::collection::vec((-1e3..1e3f64, -1e3..1e3f64), 4),
            collapse in 0usize..4,
        ) {
            let (k, cube) = setup();
            let mut corners: [Vector2<f64>; 4] = std::array::from_fn(|i| Vector2::new(c[i].0, c[i].1));
            // Sometimes make two corners coincide.
            if collapse > 0 {
                corners[collapse] = corners[0];
            }
            for face in Face::ALL {
                for (p, rms) in face_pose_candidates(&cube, face, &corners, &k) {
                    prop_assert!(p.is_valid(1e-9) && rms.is_finite());
                }
            }
        }
    }

    #[test]
    fn projection_rejects_points_at_or_behind_camera() {
        let (k, _) = setup();
        let pose = Pose::identity();
        assert!(project_with_jacobian(&pose, &Vector3::new(0.1, 0.0, 0.0), &k).is_none());
        assert!(project_with_jacobian(&pose, &Vector3::new(0.1, 0.0, -1.0), &k).is_none());
        assert!(project_with_jacobian(&pose, &Vector3::new(f64::NAN, 0.0, 1.0), &k).is_none());
        assert!(project_with_jacobian(&pose, &Vector3::new(0.0, 0.0, f64::NAN), &k).is_none());
        let (uv, _) = project_with_jacobian(&pose, &Vector3::new(0.0, 0.0, 1.0), &k).unwrap();
        assert!((uv - Vector2::new(k.cx, k.cy)).norm() < 1e-12);
    }

    #[test]
    fn canonical_pose_from_faces_and_all_visible_corners() {
        let (k, cube) = setup();
        for q in [(256.0, 256.0), (300.0, 200.0), (60.0, 450.0)] {
            let truth = canonical(&k, q);
            let visible: Vec<Face> = Face::ALL
                .into_iter()
                .filter(|&f| facing(&truth, &cube, f) > 0.0)
                .collect();
            assert_eq!(visible, VISIBLE);
            let corr = face_correspondences(&truth, &cube, &VISIBLE, &k);
            assert_eq!(corr.len(), 12);
            let mut distinct: Vec<usize> = VISIBLE.iter().flat_map(|f| f.vertices()).collect();
            distinct.sort_unstable();
            distinct.dedup();
            assert_eq!(distinct.len(), 7);
            for face in VISIBLE {
                let cands =
                    face_pose_candidates(&cube, face, &face_pixels(&truth, &cube, face, &k), &k);
                // Both branches of the planar ambiguity show the face from the front
                // here, and the data separate them clearly.
                assert_eq!(cands.len(), 2, "{face:?}");
                assert!(
                    cands[1].1 > 1e3 * cands[0].1.max(1e-9),
                    "{face:?}: {cands:?}"
                );
                let (er, et) = pose_error(&cands[0].0, &truth);
                assert!(er < 1e-9 && et < 1e-9, "{q:?} {face:?}: {er:e} {et:e}");
                // The other branch is a genuinely different pose.
                assert!(pose_error(&cands[1].0, &truth).0 > 0.1);
                for start in [cands[0].0, cands[1].0] {
                    let res = refine_pose(&corr, &k, &start, &LmOptions::default());
                    let (er, et) = pose_error(&res.pose, &truth);
                    assert!(
                        res.converged && er < 1e-9 && et < 1e-9,
                        "{q:?} {face:?}: {res:?}"
                    );
                    assert!(res.rms_px < 1e-9, "{res:?}");
                    // A perfect fit reports the uncertainty of the noise floor.
                    assert!(res.rot_std_deg > 0.0 && res.rot_std_deg < 0.2, "{res:?}");
                    assert!(res.trans_std > 0.0 && res.trans_std < 0.01, "{res:?}");
                }
            }
        }
    }

    #[test]
    fn ippe_with_more_points_and_an_offset_origin() {
        let (k, _) = setup();
        let truth =
            Pose::from_axis_angle(Vector3::new(2.5, 0.3, -0.4), Vector3::new(0.05, -0.1, 1.2));
        // An off-centre, irregular target: IPPE must not assume a centred square.
        let object: Vec<Vector2<f64>> = [
            (0.3, 0.2),
            (0.42, 0.21),
            (0.4, 0.33),
            (0.29, 0.35),
            (0.36, 0.27),
            (0.33, 0.24),
        ]
        .iter()
        .map(|&(x, y)| Vector2::new(x, y))
        .collect();
        let image: Vec<Vector2<f64>> = object
            .iter()
            .map(|o| k.project(&truth.apply(&Vector3::new(o.x, o.y, 0.0))))
            .collect();
        let cands = ippe(&object, &image, &k).unwrap();
        let (er, et) = pose_error(&cands[0].0, &truth);
        assert!(er < 1e-9 && et < 1e-9, "{er:e} {et:e}");
        assert!(cands[0].1 < 1e-9);
    }

    /// Results of [`noise_study`]: RMS errors, rotation in degrees and
    /// translation as a fraction of the depth.
    #[derive(Debug)]
    struct NoiseStats {
        /// IPPE on one face, the branch nearer the truth.
        ippe_rot: f64,
        ippe_trans: f64,
        /// Fraction of frames where the lower-RMS branch is the wrong one.
        ippe_flips: f64,
        /// LM over all 12 corners, started from IPPE's best branch.
        lm_rot: f64,
        lm_trans: f64,
        /// Mean reported largest 1-sigma of LM.
        lm_rot_std: f64,
        lm_trans_std: f64,
    }

    fn noise_study(sigma: f64, trials: usize, seed: u64) -> NoiseStats {
        let (k, cube) = setup();
        let truth = canonical(&k, (300.0, 200.0));
        let depth = truth.t.norm();
        let clean = face_correspondences(&truth, &cube, &VISIBLE, &k);
        let mut rng = Gauss(seed);
        let mut acc = [0.0; 7];
        for _ in 0..trials {
            let corr: Vec<Correspondence> = clean
                .iter()
                .map(|c| Correspondence {
                    image: c.image + rng.vec2(sigma),
                    ..*c
                })
                .collect();
            // Corners 4..8 are the +x face's.
            let face: [Vector2<f64>; 4] = std::array::from_fn(|i| corr[4 + i].image);
            let cands = face_pose_candidates(&cube, Face::PosX, &face, &k);
            let errs: Vec<(f64, f64)> = cands.iter().map(|c| pose_error(&c.0, &truth)).collect();
            let nearest = (0..errs.len())
                .min_by(|&i, &j| errs[i].0.total_cmp(&errs[j].0))
                .unwrap();
            acc[0] += errs[nearest].0.to_degrees().powi(2);
            acc[1] += (errs[nearest].1 / depth).powi(2);
            acc[2] += f64::from(u8::from(nearest != 0));
            let res = refine_pose(&corr, &k, &cands[0].0, &LmOptions::default());
            assert!(res.converged, "{res:?}");
            let (er, et) = pose_error(&res.pose, &truth);
            acc[3] += er.to_degrees().powi(2);
            acc[4] += (et / depth).powi(2);
            acc[5] += res.rot_std_deg;
            acc[6] += res.trans_std / depth;
        }
        let n = trials as f64;
        NoiseStats {
            ippe_rot: (acc[0] / n).sqrt(),
            ippe_trans: (acc[1] / n).sqrt(),
            ippe_flips: acc[2] / n,
            lm_rot: (acc[3] / n).sqrt(),
            lm_trans: (acc[4] / n).sqrt(),
            lm_rot_std: acc[5] / n,
            lm_trans_std: acc[6] / n,
        }
    }

    #[test]
    fn pixel_noise_degrades_gracefully() {
        let levels = [0.25, 0.5, 1.0];
        let stats: Vec<NoiseStats> = levels.iter().map(|&s| noise_study(s, 300, 42)).collect();
        for (s, st) in levels.iter().zip(&stats) {
            eprintln!("sigma {s} px: {st:?}");
        }
        // sigma 0.5 px on a ~77 px face seen at 55 degrees.
        let half = &stats[1];
        assert!(half.ippe_rot < 1.0, "{half:?}");
        assert!(half.ippe_trans < 0.01, "{half:?}");
        assert!(half.ippe_flips < 0.02, "{half:?}");
        assert!(half.lm_rot < 0.5, "{half:?}");
        assert!(half.lm_trans < 0.005, "{half:?}");
        assert!(
            half.lm_rot < half.ippe_rot,
            "all corners must beat one face"
        );
        // Errors scale about linearly with the noise: no threshold effects
        // (except the planar ambiguity of one face, which LM removes).
        for w in stats.windows(2) {
            for (a, b) in [
                (w[0].ippe_rot, w[1].ippe_rot),
                (w[0].ippe_trans, w[1].ippe_trans),
                (w[0].lm_rot, w[1].lm_rot),
                (w[0].lm_trans, w[1].lm_trans),
            ] {
                let ratio = b / a;
                assert!((1.6..2.5).contains(&ratio), "{a} -> {b}: ratio {ratio}");
            }
        }
        // The reported largest 1-sigma must match the actual errors: the RMS
        // rotation angle over three axes lies between 1 and √3 largest sigmas.
        for st in &stats {
            for (err, std) in [(st.lm_rot, st.lm_rot_std), (st.lm_trans, st.lm_trans_std)] {
                let r = err / std;
                assert!((0.8..2.0).contains(&r), "error {err} vs reported {std}");
            }
        }
    }

    #[test]
    fn lm_converges_from_perturbed_start() {
        let (k, cube) = setup();
        let mut rng = Gauss(7);
        for q in [(256.0, 256.0), (300.0, 200.0), (120.0, 380.0)] {
            let truth = canonical(&k, q);
            let corr = face_correspondences(&truth, &cube, &VISIBLE, &k);
            for _ in 0..10 {
                let w = rng.unit3() * 10f64.to_radians();
                let dt = rng.unit3() * (0.05 * truth.t.norm());
                let init = truth.perturbed(&w, &dt);
                let res = refine_pose(&corr, &k, &init, &LmOptions::default());
                let (er, et) = pose_error(&res.pose, &truth);
                assert!(res.converged && er < 1e-9 && et < 1e-9, "{res:?}");
                assert!(res.iterations < 30, "{} iterations", res.iterations);
                // With noise it still converges, close to the truth.
                let noisy: Vec<Correspondence> = corr
                    .iter()
                    .map(|c| Correspondence {
                        image: c.image + rng.vec2(0.5),
                        ..*c
                    })
                    .collect();
                let res = refine_pose(&noisy, &k, &init, &LmOptions::default());
                let (er, _) = pose_error(&res.pose, &truth);
                assert!(res.converged && er.to_degrees() < 2.0, "{res:?}");
                assert!(res.rms_px < 1.0);
            }
        }
    }

    #[test]
    fn huber_resists_one_gross_outlier() {
        let (k, cube) = setup();
        let truth = canonical(&k, (300.0, 200.0));
        let clean = face_correspondences(&truth, &cube, &VISIBLE, &k);
        let mut rng = Gauss(99);
        let huber = LmOptions {
            loss: RobustLoss::Huber { scale_px: 1.0 },
            ..LmOptions::default()
        };
        let (mut l2_err, mut hub_err) = ((0.0, 0.0), (0.0, 0.0));
        let trials = 50;
        for trial in 0..trials {
            let mut corr: Vec<Correspondence> = clean
                .iter()
                .map(|c| Correspondence {
                    image: c.image + rng.vec2(0.3),
                    ..*c
                })
                .collect();
            // One detected corner is off by 20 px.
            let dir = rng.unit3();
            corr[trial % 12].image += Vector2::new(dir.x, dir.y).normalize() * 20.0;
            let init = truth.perturbed(&(rng.unit3() * 0.05), &(rng.unit3() * 0.01));
            let a = refine_pose(&corr, &k, &init, &LmOptions::default());
            let b = refine_pose(&corr, &k, &init, &huber);
            assert!(a.converged && b.converged);
            let (ar, at) = pose_error(&a.pose, &truth);
            let (br, bt) = pose_error(&b.pose, &truth);
            l2_err.0 += ar.to_degrees() / trials as f64;
            l2_err.1 += at / trials as f64;
            hub_err.0 += br.to_degrees() / trials as f64;
            hub_err.1 += bt / trials as f64;
        }
        eprintln!("mean error with a 20 px outlier: L2 {l2_err:?}, Huber {hub_err:?}");
        assert!(
            hub_err.0 < 0.3 * l2_err.0,
            "rotation: L2 {l2_err:?} Huber {hub_err:?}"
        );
        assert!(
            hub_err.1 < 0.3 * l2_err.1,
            "translation: L2 {l2_err:?} Huber {hub_err:?}"
        );
    }

    #[test]
    fn degenerate_inputs_fail_cleanly() {
        let (k, cube) = setup();
        let truth = canonical(&k, (256.0, 256.0));
        let good = face_pixels(&truth, &cube, Face::PosX, &k);
        let square: Vec<Vector2<f64>> = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
            .iter()
            .map(|&(x, y)| Vector2::new(x, y) * 0.06)
            .collect();
        let img = good.to_vec();
        assert!(ippe(&square[..3], &img[..3], &k).is_err());
        assert!(ippe(&square, &img[..3], &k).is_err());
        let line: Vec<Vector2<f64>> = (0..4)
            .map(|i| Vector2::new(0.02 * f64::from(i), 0.01 * f64::from(i)))
            .collect();
        assert!(ippe(&line, &img, &k).is_err());
        assert!(ippe(&[Vector2::zeros(); 4], &img, &k).is_err());
        assert!(ippe(&square, &[img[0]; 4], &k).is_err());
        let img_line: Vec<Vector2<f64>> = (0..4)
            .map(|i| Vector2::new(200.0 + 10.0 * f64::from(i), 250.0 + 3.0 * f64::from(i)))
            .collect();
        assert!(ippe(&square, &img_line, &k).is_err());
        let mut nan = img.clone();
        nan[2].x = f64::NAN;
        assert!(ippe(&square, &nan, &k).is_err());
        let bad_k = Intrinsics { fx: f64::NAN, ..k };
        assert!(ippe(&square, &img, &bad_k).is_err());

        let same = [Vector2::new(100.0, 100.0); 4];
        assert!(face_pose_candidates(&cube, Face::PosX, &same, &k).is_empty());
        let mut pts = good;
        pts[1] = Vector2::new(f64::INFINITY, 0.0);
        assert!(face_pose_candidates(&cube, Face::PosX, &pts, &k).is_empty());
        // Corners in mirrored order would show the face from behind.
        let mirrored = [good[0], good[3], good[2], good[1]];
        assert!(face_pose_candidates(&cube, Face::PosX, &mirrored, &k).is_empty());

        let corr = face_correspondences(&truth, &cube, &VISIBLE, &k);
        let opts = LmOptions::default();
        for (what, res) in [
            ("empty", refine_pose(&[], &k, &truth, &opts)),
            ("two points", refine_pose(&corr[..2], &k, &truth, &opts)),
            (
                "NaN pose",
                refine_pose(
                    &corr,
                    &k,
                    &Pose::new(truth.r, Vector3::new(f64::NAN, 0.0, 1.0)),
                    &opts,
                ),
            ),
            (
                "behind camera",
                refine_pose(&corr, &k, &Pose::new(truth.r, -truth.t), &opts),
            ),
            (
                "bad intrinsics",
                refine_pose(&corr, &k.with_nan(), &truth, &opts),
            ),
            (
                "bad Huber scale",
                refine_pose(
                    &corr,
                    &k,
                    &truth,
                    &LmOptions {
                        loss: RobustLoss::Huber { scale_px: 0.0 },
                        ..opts
                    },
                ),
            ),
        ] {
            assert!(!res.converged && res.iterations == 0, "{what}: {res:?}");
            assert!(res.rot_std_deg.is_infinite(), "{what}");
        }
        assert!(reprojection_rms(&truth, &[], &k).is_infinite());
        assert!(reprojection_rms(&Pose::new(truth.r, -truth.t), &corr, &k).is_infinite());

        // Unusable correspondences are skipped, not fatal.
        let mut mixed = corr.clone();
        mixed[0].image.x = f64::NAN;
        mixed[1].weight = 0.0;
        mixed[2].weight = -1.0;
        mixed[3].object.z = f64::INFINITY;
        let init = truth.perturbed(&Vector3::new(0.05, 0.0, 0.0), &Vector3::zeros());
        let res = refine_pose(&mixed, &k, &init, &opts);
        assert!(
            res.converged && pose_error(&res.pose, &truth).0 < 1e-9,
            "{res:?}"
        );
        assert!(res.rms_px < 1e-9, "{res:?}");

        // Three coplanar collinear points: rank-deficient, must not panic.
        let col: Vec<Correspondence> = (0..3)
            .map(|i| {
                Correspondence::new(
                    Vector3::new(0.01 * f64::from(i), 0.0, 0.0),
                    Vector2::new(256.0 + 5.0 * f64::from(i), 256.0),
                )
            })
            .collect();
        let res = refine_pose(
            &col,
            &k,
            &Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 1.0)),
            &opts,
        );
        assert!(res.pose.is_valid(1e-6));
    }

    trait WithNan {
        fn with_nan(self) -> Self;
    }

    impl WithNan for Intrinsics {
        fn with_nan(self) -> Self {
            Intrinsics {
                cx: f64::NAN,
                ..self
            }
        }
    }
}
