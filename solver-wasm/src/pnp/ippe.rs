//! IPPE (Collins & Bartoli 2014): both poses of a planar target, and the
//! cube-pose candidates of one detected face.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

use super::homography::{homography_dlt, spans_2d};
use super::projection::in_front;
use crate::camera::Intrinsics;
use crate::cube::{Cube, Face};
use crate::error::SolveError;
use crate::math;
use crate::pose::{orthonormalize, so3_exp, Pose};

/// A rotation taking the z axis onto the unit vector `v`.
fn rotation_z_to(v: &Vector3<f64>) -> Matrix3<f64> {
    let axis = Vector3::z().cross(v);
    let s = axis.norm();
    if s < 1e-300 {
        // v is the z axis itself (the principal point): no rotation needed.
        return Matrix3::identity();
    }
    so3_exp(&(axis * (math::atan2(s, v.z) / s)))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pnp::fixtures::{face_pixels, facing, pose_error, random_pose, setup};
    use proptest::prelude::*;
    use proptest::test_runner::RngSeed;

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 256,
            rng_seed: RngSeed::Fixed(0x5eed_0001),
            ..ProptestConfig::default()
        })]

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
}
