//! The canonical first-frame pose of a query pixel (paper Sec. 3.1;
//! docs/conventions.md, Canonical first frame).
//!
//! The cube's body diagonal points along the viewing ray of the query pixel,
//! with the released model's roll, at depth 1; the vertex `(+x, +y, −z) * edge / 2`
//! (where the three visible faces −z, +x, +y meet) projects onto the query pixel.

use nalgebra::{Matrix3, Vector2, Vector3};

use crate::camera::Intrinsics;
use crate::math;
use crate::pose::Pose;

fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = math::sin_cos(a);
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

fn rot_y(a: f64) -> Matrix3<f64> {
    let (s, c) = math::sin_cos(a);
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Canonical first-frame pose for query pixel `query` (px) under `k`.
///
/// The translation has depth 1 (scene units), independent of the cube edge.
pub fn canonical_pose(k: &Intrinsics, query: Vector2<f64>) -> Pose {
    // The released renderer's camera has x left and y up; build there, then flip.
    let tp = Vector3::new(-(query.x - k.cx) / k.fx, -(query.y - k.cy) / k.fy, 1.0);
    let z = tp.normalize();
    let ey = Vector3::y();
    let y = (ey - z * ey.dot(&z)).normalize();
    let x = y.cross(&z);
    let basis = Matrix3::from_columns(&[x, y, z]);
    let rp = basis * rot_x(-math::atan(1.0 / 2f64.sqrt())) * rot_y(std::f64::consts::FRAC_PI_4);
    let d = Matrix3::from_diagonal(&Vector3::new(-1.0, -1.0, 1.0));
    Pose::new(d * rp, d * tp)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cube::{Cube, Face};

    const F: f64 = 618.038_671_967_512_3;

    #[test]
    fn design_test_vector_off_centre() {
        let k = Intrinsics::from_focal(512, 512, F).unwrap();
        let p = canonical_pose(&k, Vector2::new(300.0, 200.0));
        let t = [0.071_192_956_0, -0.090_609_216_8, 1.0];
        let r = [
            [-0.743_545_081_8, -0.046_052_237_4, -0.667_098_120_8],
            [0.458_560_379_4, -0.761_212_688_3, -0.458_560_379_4],
            [-0.486_685_822_5, -0.646_865_082_2, 0.587_113_682_0],
        ];
        for i in 0..3 {
            // The vector is printed to 10 decimals; 1e-9 is its own rounding bound.
            assert!((p.t[i] - t[i]).abs() < 1e-9, "t[{i}] = {}", p.t[i]);
            for (j, rij) in r[i].iter().enumerate() {
                assert!(
                    (p.r[(i, j)] - rij).abs() < 1e-9,
                    "R[{i}][{j}] = {}",
                    p.r[(i, j)]
                );
            }
        }
        assert!(p.is_valid(1e-12));
    }

    #[test]
    fn design_test_vector_centre() {
        let k = Intrinsics::from_focal(512, 512, F).unwrap();
        let p = canonical_pose(&k, Vector2::new(256.0, 256.0));
        let s2 = 0.5f64.sqrt();
        let s6 = (1.0f64 / 6.0).sqrt();
        let s3 = (1.0f64 / 3.0).sqrt();
        let r = [[-s2, 0.0, -s2], [s6, -2.0 * s6, -s6], [-s3, -s3, s3]];
        assert!((p.t - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-15);
        for (i, row) in r.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!((p.r[(i, j)] - v).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn shared_vertex_projects_on_query_and_three_faces_face_camera() {
        for (w, h, q) in [(512, 512, (300.0, 200.0)), (1920, 1080, (100.0, 900.0))] {
            let k = Intrinsics::from_fov_deg(w, h, 45.0).unwrap();
            let cube = Cube::for_image(h, k.fy);
            let p = canonical_pose(&k, Vector2::new(q.0, q.1));
            let h2 = 0.5 * cube.edge;
            let shared = p.apply(&Vector3::new(h2, h2, -h2));
            // The vertex lies on the query ray (at depth slightly below 1).
            let proj = k.project(&shared);
            assert!((proj - Vector2::new(q.0, q.1)).norm() < 1e-9, "{proj:?}");
            let ray = k.unproject(&Vector2::new(q.0, q.1)).normalize();
            assert!((p.t.normalize() - ray).norm() < 1e-12);
            for face in Face::ALL {
                let c = p.apply(&cube.face_center(face));
                let n = p.r * face.normal();
                let visible = n.dot(&c) < 0.0;
                let expect = matches!(face, Face::NegZ | Face::PosX | Face::PosY);
                assert_eq!(visible, expect, "{face:?}");
            }
        }
    }
}
