//! Seeded random proxy sequences like the sample cases, for stress-testing the
//! tracker on more videos than the six samples (shared by
//! `examples/synthetic_report.rs` and `tests/synthetic_regression.rs`).
//!
//! A sequence is 49 frames at 512×512, 45° field of view, starting from the
//! canonical pose of a random query pixel, with a smooth random 6-DoF motion,
//! rendered by area-averaging 2×2 sub-samples per pixel (as the released
//! renderer does), then degraded: per-face and global colour drift, Gaussian
//! blur, noise and the 4:2:0 chroma round trip of yuv420p video. "Wobble" is
//! rendered-but-not-true motion: each frame is drawn from a slightly jittered
//! pose with its projected vertices nudged, and scored against the smooth
//! truth, as a diffusion model's proxy wobbles about the motion it means.
//! Dropout frames fade the cube towards black, as a failed generation frame.
#![allow(dead_code)]

use nalgebra::{Vector2, Vector3};
use proxypose_solver::math;
use proxypose_solver::pose::so3_exp;
use proxypose_solver::synth::{
    add_gaussian_noise, chroma_420_round_trip, color_transform, gaussian_blur, Rng,
};
use proxypose_solver::{
    canonical_pose, polygon_coverage, visible_faces, AntiAlias, Cube, Face, Intrinsics, Pose,
    RgbImage,
};

/// Frames per sequence, as the generator makes them.
pub const FRAMES: usize = 49;

/// The kinds of difficulty, after the sample cases, plus one that recedes
/// far enough for single small faces to dominate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Clean,
    Soft,
    Diffusion,
    Fast,
    Dropout,
    Slow,
    Far,
}

impl Kind {
    pub const ALL: [Kind; 7] = [
        Kind::Clean,
        Kind::Soft,
        Kind::Diffusion,
        Kind::Fast,
        Kind::Dropout,
        Kind::Slow,
        Kind::Far,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Kind::Clean => "clean",
            Kind::Soft => "soft",
            Kind::Diffusion => "diffusion",
            Kind::Fast => "fast",
            Kind::Dropout => "dropout",
            Kind::Slow => "slow",
            Kind::Far => "far",
        }
    }

    pub fn parse(s: &str) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// Sequence `index` of a run with `base_seed`: kinds cycle so that any prefix
/// of a run covers them evenly, and the seed depends on the index alone, so a
/// sequence is the same whether or not others are generated with it.
pub fn spec(base_seed: u64, index: usize) -> (Kind, u64) {
    let kind = Kind::ALL[index % Kind::ALL.len()];
    (
        kind,
        base_seed
            .wrapping_mul(0x9E37_79B9)
            .wrapping_add(index as u64),
    )
}

/// What was drawn for one sequence (printed with its results).
#[derive(Debug, Clone, Copy, Default)]
pub struct Params {
    pub speed_deg: f64,
    pub z_end: f64,
    pub blur: f64,
    pub noise: f64,
    pub face_drift: f64,
    pub jitter_deg: f64,
    pub wobble_px: f64,
}

pub struct Sequence {
    pub kind: Kind,
    pub seed: u64,
    pub intrinsics: Intrinsics,
    pub cube: Cube,
    pub query: [f64; 2],
    /// The smooth true poses the track is scored against.
    pub truth: Vec<Pose>,
    pub frames: Vec<RgbImage>,
    /// Faded frames.
    pub dropped: Vec<usize>,
    pub params: Params,
}

pub fn range(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.uniform()
}

pub fn unit(rng: &mut Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(rng.normal(), rng.normal(), rng.normal());
        if v.norm() > 1e-3 {
            return v.normalize();
        }
    }
}

/// A smooth random scalar path on `0..FRAMES`: a sum of two sinusoids with
/// random phases and periods of 25–120 frames, amplitude about 1.
pub fn wave(rng: &mut Rng) -> impl Fn(f64) -> f64 {
    let p = [
        range(rng, 25.0, 60.0),
        range(rng, 60.0, 120.0),
        range(rng, 0.0, std::f64::consts::TAU),
        range(rng, 0.0, std::f64::consts::TAU),
    ];
    move |s: f64| {
        0.6 * math::sin(std::f64::consts::TAU * s / p[0] + p[2])
            + 0.4 * math::sin(std::f64::consts::TAU * s / p[1] + p[3])
    }
}

/// The smooth true trajectory.
fn motion(rng: &mut Rng, kind: Kind, p0: &Pose, params: &mut Params) -> Vec<Pose> {
    let speed = match kind {
        Kind::Fast => range(rng, 7.0, 13.0),
        Kind::Slow => range(rng, 0.8, 2.0),
        _ => range(rng, 2.5, 5.5),
    };
    let z_end = match kind {
        Kind::Far => range(rng, 2.0, 2.5),
        Kind::Dropout => range(rng, 1.4, 2.3),
        // Samples move between depth 0.7 and 1.1; now and then one recedes.
        _ if rng.uniform() < 0.2 => range(rng, 1.5, 2.2),
        _ => range(rng, 0.7, 1.15),
    };
    params.speed_deg = speed;
    params.z_end = z_end;
    // Angular velocity: a main axis plus a slowly turning component, and a
    // speed that breathes by ±30 %.
    let (a0, a1, a2) = (unit(rng), unit(rng), unit(rng));
    let (w1, w2, w3) = (wave(rng), wave(rng), wave(rng));
    let lateral = if kind == Kind::Fast { 0.12 } else { 0.06 };
    let (wx, wy, wz) = (wave(rng), wave(rng), wave(rng));
    let a_start = p0.t.x / p0.t.z;
    let b_start = p0.t.y / p0.t.z;
    let da = range(rng, -lateral, lateral);
    let db = range(rng, -lateral, lateral);
    let mut r = p0.r;
    let mut out = Vec::with_capacity(FRAMES);
    for n in 0..FRAMES {
        let s = n as f64;
        if n > 0 {
            let axis = (a0 + 0.6 * w1(s) * a1 + 0.6 * w2(s) * a2).normalize();
            let w = axis * (speed * (1.0 + 0.3 * w3(s))).to_radians();
            r = so3_exp(&w) * r;
        }
        let e = 0.5 - 0.5 * math::cos(std::f64::consts::PI * s / (FRAMES - 1) as f64);
        // Depth and image position of the centre relative to where they start,
        // so that frame 1 stays the canonical pose.
        let z = 1.0 + (z_end - 1.0) * e + 0.04 * (wz(s) - wz(0.0));
        let a = (a_start + da * e + 0.03 * (wx(s) - wx(0.0))).clamp(-0.24, 0.24);
        let b = (b_start + db * e + 0.03 * (wy(s) - wy(0.0))).clamp(-0.24, 0.24);
        let t = if n == 0 {
            p0.t
        } else {
            Vector3::new(a * z, b * z, z)
        };
        out.push(Pose::new(if n == 0 { p0.r } else { r }, t));
    }
    out
}

/// Renders the cube's visible faces with `colors` (8-bit levels, by face
/// index), each projected vertex moved by `nudge[vertex]`, 2×2 supersampled.
fn render_faces(
    cube: &Cube,
    pose: &Pose,
    k: &Intrinsics,
    colors: &[[f64; 3]; 6],
    nudge: &[Vector2<f64>; 8],
) -> RgbImage {
    let (w, h) = (k.width as usize, k.height as usize);
    let mut acc = vec![0.0f64; w * h * 3];
    for (face, corners) in visible_faces(cube, pose, k) {
        let v = face.vertices();
        let poly: Vec<Vector2<f64>> = (0..4).map(|i| corners[i] + nudge[v[i]]).collect();
        let c = colors[face.index()];
        polygon_coverage(
            &poly,
            k.width,
            k.height,
            AntiAlias::Supersample(2),
            |x, y, cov| {
                let i = (y as usize * w + x as usize) * 3;
                for ch in 0..3 {
                    acc[i + ch] += cov * c[ch];
                }
            },
        )
        .unwrap();
    }
    RgbImage {
        width: k.width,
        height: k.height,
        data: acc
            .iter()
            .map(|v| (v + 0.5).floor().clamp(0.0, 255.0) as u8)
            .collect(),
    }
}

/// Generates one sequence; the same `(kind, seed)` gives the same frames.
pub fn generate(kind: Kind, seed: u64) -> Sequence {
    let mut rng = Rng::new(seed);
    let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
    let cube = Cube::for_image(512, k.fy);
    let query = [range(&mut rng, 150.0, 362.0), range(&mut rng, 150.0, 362.0)];
    let p0 = canonical_pose(&k, Vector2::new(query[0], query[1]));
    let mut params = Params::default();
    let truth = motion(&mut rng, kind, &p0, &mut params);

    let (frames, dropped) = render_proxy(&mut rng, kind, seed, &k, &cube, &truth, &mut params);
    Sequence {
        kind,
        seed,
        intrinsics: k,
        cube,
        query,
        truth,
        frames,
        dropped,
        params,
    }
}

/// Renders the proxy frames of the true poses `truth` (frame 1 the
/// canonical render, later frames jittered and wobbled) and degrades them as
/// `kind` does, drawing from `rng` (`seed` seeds the per-frame noise):
/// the frames and the faded ones. The sequences of [`generate`] are this on
/// their 49 true poses; the long trajectories of `chain_seq` call it once per
/// window, as each window is its own generation.
pub fn render_proxy(
    rng: &mut Rng,
    kind: Kind,
    seed: u64,
    k: &Intrinsics,
    cube: &Cube,
    truth: &[Pose],
    params: &mut Params,
) -> (Vec<RgbImage>, Vec<usize>) {
    let n_frames = truth.len();
    // Degradations in the ranges of the sample kinds.
    let (blur, noise, face_drift, global_drift, jitter_deg, wobble_px) = match kind {
        Kind::Clean => (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        Kind::Soft => (
            range(rng, 0.4, 1.0),
            range(rng, 1.0, 3.0),
            range(rng, 0.0, 10.0),
            1.0,
            range(rng, 0.0, 0.1),
            0.0,
        ),
        Kind::Diffusion => (
            range(rng, 1.0, 2.0),
            range(rng, 2.0, 5.0),
            range(rng, 10.0, 30.0),
            1.0,
            range(rng, 0.1, 0.35),
            range(rng, 0.1, 0.5),
        ),
        Kind::Slow => (
            range(rng, 0.3, 1.0),
            range(rng, 0.5, 2.5),
            range(rng, 0.0, 10.0),
            0.5,
            range(rng, 0.0, 0.1),
            0.0,
        ),
        _ => (
            range(rng, 0.3, 1.5),
            range(rng, 0.5, 3.5),
            range(rng, 0.0, 15.0),
            0.7,
            range(rng, 0.0, 0.15),
            range(rng, 0.0, 0.2),
        ),
    };
    params.blur = blur;
    params.noise = noise;
    params.face_drift = face_drift;
    params.jitter_deg = jitter_deg;
    params.wobble_px = wobble_px;

    // Per-face colour: a fixed offset plus a drift to a second offset over the
    // sequence, each of norm up to `face_drift` levels.
    let offsets: Vec<[Vector3<f64>; 2]> = (0..6)
        .map(|_| [0, 1].map(|_| unit(rng) * face_drift * rng.uniform().sqrt()))
        .collect();
    // Global drift: gains and offsets moving linearly from one draw to another.
    let draw_global = |rng: &mut Rng| -> ([f64; 3], [f64; 3]) {
        (
            [0; 3].map(|_| 1.0 + global_drift * range(rng, -0.06, 0.03)),
            [0; 3].map(|_| global_drift * range(rng, -8.0, 8.0)),
        )
    };
    let g0 = draw_global(rng);
    let g1 = draw_global(rng);

    // Dropout: 2–4 faded frames (sometimes two in a row), away from frame 1.
    let mut dropped = Vec::new();
    // (A short last window of a long trajectory has no room for them.)
    let fades = if n_frames < 40 {
        0
    } else if kind == Kind::Dropout {
        2 + (rng.next_u64() % 3) as usize
    } else if kind == Kind::Far && rng.uniform() < 0.3 {
        1
    } else {
        0
    };
    while dropped.len() < fades {
        let f = 4 + (rng.next_u64() % (n_frames as u64 - 6)) as usize;
        if dropped.iter().any(|&d: &usize| d.abs_diff(f) < 4) {
            continue;
        }
        dropped.push(f);
        if rng.uniform() < 0.25 {
            dropped.push(f + 1);
        }
    }
    dropped.sort_unstable();
    let fade: Vec<f64> = (0..n_frames)
        .map(|n| {
            if dropped.contains(&n) {
                range(rng, 0.06, 0.3)
            } else {
                1.0
            }
        })
        .collect();

    let mut frames = Vec::with_capacity(n_frames);
    for (n, truth_n) in truth.iter().enumerate() {
        let e = n as f64 / (n_frames - 1) as f64;
        // Frame 1 is the canonical render: no wobble there.
        let (pose, nudge) = if n == 0 {
            (*truth_n, [Vector2::zeros(); 8])
        } else {
            let w =
                Vector3::new(rng.normal(), rng.normal(), rng.normal()) * jitter_deg.to_radians();
            // Translation jitter of the same visual size as the rotation's.
            let dt = Vector3::new(rng.normal(), rng.normal(), 0.3 * rng.normal())
                * (jitter_deg.to_radians() * 0.5 * cube.edge);
            (
                truth_n.perturbed(&w, &dt),
                std::array::from_fn(|_| Vector2::new(rng.normal(), rng.normal()) * wobble_px),
            )
        };
        let colors: [[f64; 3]; 6] = std::array::from_fn(|i| {
            let base = Face::ALL[i].color().map(f64::from);
            let off = offsets[i][0] * (1.0 - e) + offsets[i][1] * e;
            std::array::from_fn(|c| (base[c] + off[c]).clamp(0.0, 255.0) * fade[n])
        });
        let mut img = render_faces(cube, &pose, k, &colors, &nudge);
        if global_drift > 0.0 {
            let gain: [f64; 3] = std::array::from_fn(|c| g0.0[c] * (1.0 - e) + g1.0[c] * e);
            let off: [f64; 3] = std::array::from_fn(|c| g0.1[c] * (1.0 - e) + g1.1[c] * e);
            // Offsets lift the black background too, as a colour-graded video's.
            let m = [
                [gain[0], 0.0, 0.0],
                [0.0, gain[1], 0.0],
                [0.0, 0.0, gain[2]],
            ];
            img = color_transform(&img, &m, off);
        }
        img = gaussian_blur(&img, blur);
        img = add_gaussian_noise(&img, noise, seed.wrapping_mul(1000).wrapping_add(n as u64));
        frames.push(chroma_420_round_trip(&img));
    }
    (frames, dropped)
}
