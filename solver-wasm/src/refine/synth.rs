//! Synthetic tracks for the refinement tests: a smooth rigid motion, the
//! corners of the faces a detector would see, Gaussian pixel noise from a
//! small deterministic generator (so tests never flake and need no `rand`).

use nalgebra::{Vector2, Vector3};

use crate::camera::Intrinsics;
use crate::canonical::canonical_pose;
use crate::cube::{Cube, Face};
use crate::math;
use crate::pnp::{refine_pose, Correspondence, LmOptions};
use crate::pose::{rotation_angle, so3_exp, Pose};
use crate::refine::SmoothOptions;

/// SplitMix64 with Box–Muller.
pub struct Gauss(pub u64);

impl Gauss {
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    pub fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * math::ln(u1)).sqrt() * math::cos(std::f64::consts::TAU * u2)
    }

    pub fn vec3(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.normal(), self.normal(), self.normal()) * sigma
    }
}

/// The project's default camera and cube at 512×512.
pub fn setup() -> (Intrinsics, Cube) {
    let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
    (k, Cube::for_image(512, k.fy))
}

/// Motion relative to frame 0 (camera-frame rotation about the body's origin,
/// translation offset): about 2°/frame and a slow push away from the camera.
fn motion(n: usize) -> (Vector3<f64>, Vector3<f64>) {
    let x = n as f64;
    let tau = std::f64::consts::TAU;
    let w = Vector3::new(
        0.35 * math::sin(tau * x / 70.0),
        0.45 * (math::sin(tau * x / 95.0 + 0.5) - math::sin(0.5f64)),
        0.25 * (1.0 - math::cos(tau * x / 60.0)),
    );
    let t = Vector3::new(
        0.06 * math::sin(tau * x / 80.0),
        -0.04 * math::sin(tau * x / 55.0),
        0.25 * (1.0 - math::cos(tau * x / 90.0)),
    );
    (w, t)
}

/// True poses of a cube whose frame-0 pose is the canonical pose of `query`:
/// `T_n = (exp(w_n) R_0, t_0 + v_n)`.
pub fn trajectory(k: &Intrinsics, query: (f64, f64), n: usize) -> Vec<Pose> {
    let first = canonical_pose(k, Vector2::new(query.0, query.1));
    (0..n)
        .map(|i| {
            let (w, v) = motion(i);
            Pose::new(so3_exp(&w) * first.r, first.t + v)
        })
        .collect()
}

/// What a detector would report for a cube at `pose`: the four corners of each
/// face seen well enough (facing cosine above 0.2), with isotropic Gaussian
/// noise of `sigma` px per coordinate.
pub fn observe(
    pose: &Pose,
    cube: &Cube,
    k: &Intrinsics,
    rng: &mut Gauss,
    sigma: f64,
) -> Vec<Correspondence> {
    let mut out = Vec::new();
    for face in Face::ALL {
        let c = pose.apply(&cube.face_center(face));
        let facing = -(pose.r * face.normal()).dot(&c) / c.norm();
        if facing < 0.2 {
            continue;
        }
        for v in cube.face_corners(face) {
            let noise = Vector2::new(rng.normal(), rng.normal()) * sigma;
            out.push(Correspondence::new(v, k.project(&pose.apply(&v)) + noise));
        }
    }
    out
}

/// Per-frame PnP from the truth, as a per-frame tracker would give; frame 0
/// is the exact canonical pose.
pub fn per_frame(corr: &[Vec<Correspondence>], truth: &[Pose], k: &Intrinsics) -> Vec<Pose> {
    corr.iter()
        .zip(truth)
        .enumerate()
        .map(|(n, (c, t))| {
            if n == 0 {
                *t
            } else {
                refine_pose(c, k, t, &LmOptions::default()).pose
            }
        })
        .collect()
}

/// Mean rotation error (degrees) and mean translation error (scene units).
pub fn mean_errors(est: &[Pose], truth: &[Pose]) -> (f64, f64) {
    let n = est.len() as f64;
    let r = est
        .iter()
        .zip(truth)
        .map(|(a, b)| rotation_angle(&a.r, &b.r).to_degrees())
        .sum::<f64>();
    let t = est
        .iter()
        .zip(truth)
        .map(|(a, b)| (a.t - b.t).norm())
        .sum::<f64>();
    (r / n, t / n)
}

/// A rigid body carrying `depths.len()` proxies: proxy q's frame-0 pose is the
/// canonical pose of `queries[q]` pushed to depth `depths[q]` (depth 1 for the
/// first), and it moves with the first. Returns, per proxy, the true poses in
/// its own normalised units (cube of the default edge at frame-0 depth 1, as
/// the generator makes it) and the noisy correspondences of that normalised cube.
pub fn rigid_body(
    queries: &[(f64, f64)],
    depths: &[f64],
    n: usize,
    sigma: f64,
    seed: u64,
) -> Vec<(Vec<Pose>, Vec<Vec<Correspondence>>)> {
    let (k, cube) = setup();
    let mut rng = Gauss(seed);
    let body = trajectory(&k, queries[0], n);
    queries
        .iter()
        .zip(depths)
        .map(|(&q, &d)| {
            let can = canonical_pose(&k, Vector2::new(q.0, q.1));
            let true_first = Pose::new(can.r, can.t * d);
            let rel = body[0].inverse().compose(&true_first);
            // A cube d times larger at d times the depth images as the
            // normalised cube at the pose with translation / d.
            let truth: Vec<Pose> = body
                .iter()
                .map(|b| {
                    let p = b.compose(&rel);
                    Pose::new(p.r, p.t / d)
                })
                .collect();
            let corr = truth
                .iter()
                .map(|p| observe(p, &cube, &k, &mut rng, sigma))
                .collect();
            (truth, corr)
        })
        .collect()
}

/// The default options with every smoothness weight 0: per-frame fits with the
/// default loss.
pub fn no_prior() -> SmoothOptions {
    SmoothOptions {
        w_t: 0.0,
        w_r: 0.0,
        w_at: 0.0,
        w_ar: 0.0,
        ..SmoothOptions::default()
    }
}
