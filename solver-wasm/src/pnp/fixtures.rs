//! Shared test fixtures of the PnP tests: the default camera and cube, the
//! corners a detector would see, deterministic noise and random poses.

use nalgebra::{Vector2, Vector3};
use proptest::prelude::*;

use super::Correspondence;
use crate::camera::Intrinsics;
use crate::canonical::canonical_pose;
use crate::cube::{Cube, Face};
use crate::math;
use crate::pose::{rotation_angle, Pose};

pub(super) fn setup() -> (Intrinsics, Cube) {
    let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
    let cube = Cube::for_image(512, k.fy);
    (k, cube)
}

pub(super) fn pose_error(a: &Pose, b: &Pose) -> (f64, f64) {
    (rotation_angle(&a.r, &b.r), (a.t - b.t).norm())
}

/// Cosine between the outward normal and the direction to the camera;
/// positive when the face is visible.
pub(super) fn facing(pose: &Pose, cube: &Cube, face: Face) -> f64 {
    let c = pose.apply(&cube.face_center(face));
    -(pose.r * face.normal()).dot(&c) / c.norm()
}

pub(super) fn face_pixels(
    pose: &Pose,
    cube: &Cube,
    face: Face,
    k: &Intrinsics,
) -> [Vector2<f64>; 4] {
    cube.face_corners(face).map(|v| k.project(&pose.apply(&v)))
}

/// The correspondences a detector would give: four per face.
pub(super) fn face_correspondences(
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
pub(super) struct Gauss(pub(super) u64);

impl Gauss {
    pub(super) fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    pub(super) fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * math::ln(u1)).sqrt() * math::cos(std::f64::consts::TAU * u2)
    }

    pub(super) fn vec2(&mut self, sigma: f64) -> Vector2<f64> {
        Vector2::new(self.normal(), self.normal()) * sigma
    }

    pub(super) fn unit3(&mut self) -> Vector3<f64> {
        Vector3::new(self.normal(), self.normal(), self.normal()).normalize()
    }
}

pub(super) const VISIBLE: [Face; 3] = [Face::NegZ, Face::PosX, Face::PosY];

pub(super) fn canonical(k: &Intrinsics, q: (f64, f64)) -> Pose {
    canonical_pose(k, Vector2::new(q.0, q.1))
}

pub(super) fn vec3(r: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-r..r, -r..r, -r..r).prop_map(|(a, b, c)| Vector3::new(a, b, c))
}

/// A pose with the cube centre inside the image, 0.5 to 3 units deep.
pub(super) fn random_pose() -> impl Strategy<Value = Pose> {
    (vec3(3.0), 100.0..412.0f64, 100.0..412.0f64, 0.5..3.0f64).prop_map(|(w, u, v, z)| {
        let (k, _) = setup();
        Pose::from_axis_angle(w, k.unproject(&Vector2::new(u, v)) * z)
    })
}
