//! Depth maps made from a synthetic track's ground truth (issue #19), for
//! `examples/depth_report.rs` and `tests/depth_prior.rs`.
//!
//! The tracked surface is the plane through the true cube centre that faces
//! the camera in frame 1 and turns with the cube; each map pixel holds that
//! plane's depth along its ray, in metres (the unitless truth times the
//! true scale), at half the video's resolution (so the DA3 pixel rule is
//! exercised), then damaged as a monocular depth network damages it:
//! multiplicative per-pixel noise, a bias smooth in time and across the
//! image, and holes (scattered pixels and, in some frames, the whole
//! neighbourhood of the tracked point). `wrong_from` scales every frame from
//! there on, as a network that changed its mind about the scene's scale.
#![allow(dead_code)]

use nalgebra::Vector2;
use proxypose_solver::math;
use proxypose_solver::synth::Rng;
use proxypose_solver::{DepthMaps, Intrinsics, Pose};

/// How a map is damaged.
#[derive(Debug, Clone, Copy)]
pub struct MapSpec {
    /// True metres per scene unit.
    pub scale_m: f64,
    /// Per-pixel relative noise (1-σ).
    pub noise: f64,
    /// Amplitude of the smooth relative bias.
    pub bias: f64,
    /// Fraction of scattered hole pixels.
    pub holes: f64,
    /// Every this many frames (from frame 2 on), no depth near the tracked
    /// point; 0 for never.
    pub blind_every: usize,
    /// From this frame on, every depth multiplied by the factor.
    pub wrong_from: Option<(usize, f64)>,
}

impl MapSpec {
    /// A good map: 3–10 % noise, a 2 % smooth bias, 5 % holes, blind every
    /// 17th frame, drawn from `rng`.
    pub fn good(rng: &mut Rng) -> MapSpec {
        MapSpec {
            scale_m: 0.5 + 2.5 * rng.uniform(),
            noise: 0.03 + 0.07 * rng.uniform(),
            bias: 0.02,
            holes: 0.05,
            blind_every: 17,
            wrong_from: None,
        }
    }
}

/// The maps of the unitless true poses `truth` in camera `k`.
pub fn depth_maps(k: &Intrinsics, truth: &[Pose], spec: &MapSpec, seed: u64) -> DepthMaps {
    let mut rng = Rng::new(seed ^ 0xdeb7);
    let (w, h) = ((k.width / 2) as usize, (k.height / 2) as usize);
    let phase = std::f64::consts::TAU * rng.uniform();
    let period = 60.0 + 120.0 * rng.uniform();
    let normal0 = -(truth[0].t.normalize());
    let r0t = truth[0].r.transpose();
    let mut data = Vec::with_capacity(truth.len() * w * h);
    for (n, p) in truth.iter().enumerate() {
        let c = p.t * spec.scale_m;
        let normal = p.r * r0t * normal0;
        let centre = k.project(&p.t);
        let blind = spec.blind_every > 0 && n > 0 && n % spec.blind_every == 0;
        let wrong = match spec.wrong_from {
            Some((from, f)) if n >= from => f,
            _ => 1.0,
        };
        let time_bias =
            spec.bias * 0.7 * math::sin(std::f64::consts::TAU * n as f64 / period + phase);
        for y in 0..h {
            for x in 0..w {
                // Map pixel (x, y) is video pixel (x W / w, y H / h).
                let px = Vector2::new(
                    x as f64 * f64::from(k.width) / w as f64,
                    y as f64 * f64::from(k.height) / h as f64,
                );
                let hole = rng.uniform() < spec.holes || (blind && (px - centre).norm() < 16.0);
                let d = k.unproject(&px);
                let lambda = normal.dot(&c) / normal.dot(&d);
                let noise = rng.normal() * spec.noise;
                let v = if hole || !(lambda.is_finite() && lambda > 0.0) {
                    f32::NAN
                } else {
                    let bias = time_bias + spec.bias * 0.3 * (px.x / f64::from(k.width) - 0.5);
                    (lambda * (1.0 + bias) * (1.0 + noise) * wrong) as f32
                };
                data.push(v);
            }
        }
    }
    DepthMaps::new(truth.len(), h, w, data).unwrap()
}

/// Mean relative depth error `|z / z_true − 1|` of `poses` against `truth`
/// (both unitless, or both in metres).
pub fn depth_error(poses: &[Pose], truth: &[Pose]) -> f64 {
    poses
        .iter()
        .zip(truth)
        .map(|(p, t)| (p.t.z / t.t.z - 1.0).abs())
        .sum::<f64>()
        / poses.len() as f64
}

/// Metric ATE without any alignment, mm: the mean distance of `poses`
/// times `scale` to `truth` times `true_scale`.
pub fn metric_ate_mm(poses: &[Pose], scale: f64, truth: &[Pose], true_scale: f64) -> f64 {
    1000.0
        * poses
            .iter()
            .zip(truth)
            .map(|(p, t)| (p.t * scale - t.t * true_scale).norm())
            .sum::<f64>()
        / poses.len() as f64
}
