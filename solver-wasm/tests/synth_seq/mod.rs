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
use proxypose_solver::pose::{so3_exp, so3_log};
use proxypose_solver::synth::{
    add_gaussian_noise, chroma_420_round_trip, color_transform, gaussian_blur, Rng,
};
use proxypose_solver::track::{TrackResult, Tracker};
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
    /// Decoder-like ringing (overshoot at edges), noise fixed per 4-frame group.
    Ringing,
    /// Chroma blurred and desaturated, face colours drifting more.
    Bleed,
    /// Temporally smooth corner wobble of 1–2 px: a cube not quite rigid.
    Wobble,
    /// Per-frame brightness gain on a dark textured background.
    Flicker,
    /// Fast rotation, 12–20°/frame.
    Spin,
    /// Directional motion blur over the inter-frame interval at 5–12°/frame
    /// (the paper's failure case: fast motion blurred by the VAE).
    MotionBlur,
    /// A black blob erases part of the cube for 3–6 frames.
    Partial,
    /// A 256×256 video.
    LowRes,
    /// 121 frames.
    Long,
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

    /// The kinds of harder damage of `../shared/data/cases-hard` (less the
    /// crf-32 re-encoding, which only an encoder makes) plus motion blur and
    /// spin up to 20°/frame.
    pub const HARD: [Kind; 9] = [
        Kind::Ringing,
        Kind::Bleed,
        Kind::Wobble,
        Kind::Flicker,
        Kind::Spin,
        Kind::MotionBlur,
        Kind::Partial,
        Kind::LowRes,
        Kind::Long,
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
            Kind::Ringing => "ringing",
            Kind::Bleed => "bleed",
            Kind::Wobble => "wobble",
            Kind::Flicker => "flicker",
            Kind::Spin => "spin",
            Kind::MotionBlur => "motion-blur",
            Kind::Partial => "partial",
            Kind::LowRes => "lowres",
            Kind::Long => "long",
        }
    }

    pub fn parse(s: &str) -> Option<Kind> {
        Kind::ALL
            .into_iter()
            .chain(Kind::HARD)
            .find(|k| k.name() == s)
    }

    /// Frames of a sequence of this kind.
    pub fn frames(self) -> usize {
        if self == Kind::Long {
            121
        } else {
            FRAMES
        }
    }

    /// Image size (square) of a sequence of this kind.
    pub fn size(self) -> u32 {
        if self == Kind::LowRes {
            256
        } else {
            512
        }
    }

    fn is_hard(self) -> bool {
        Kind::HARD.contains(&self)
    }
}

/// Sequence `index` of a run with `base_seed`: kinds cycle so that any prefix
/// of a run covers them evenly, and the seed depends on the index alone, so a
/// sequence is the same whether or not others are generated with it.
pub fn spec(base_seed: u64, index: usize) -> (Kind, u64) {
    spec_in(&Kind::ALL, base_seed, index)
}

/// [`spec`] over the kinds `kinds` (e.g. [`Kind::HARD`]).
pub fn spec_in(kinds: &[Kind], base_seed: u64, index: usize) -> (Kind, u64) {
    let kind = kinds[index % kinds.len()];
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
    /// Frames where a blob erases part of the cube ([`Kind::Partial`]).
    pub occluded: Vec<usize>,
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
    let n_frames = kind.frames();
    let speed = match kind {
        Kind::Fast => range(rng, 7.0, 13.0),
        Kind::Spin => range(rng, 12.0, 20.0),
        Kind::MotionBlur => range(rng, 5.0, 12.0),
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
    let lateral = if matches!(kind, Kind::Fast | Kind::Spin | Kind::MotionBlur) {
        0.12
    } else {
        0.06
    };
    let (wx, wy, wz) = (wave(rng), wave(rng), wave(rng));
    let a_start = p0.t.x / p0.t.z;
    let b_start = p0.t.y / p0.t.z;
    let da = range(rng, -lateral, lateral);
    let db = range(rng, -lateral, lateral);
    let mut r = p0.r;
    let mut out = Vec::with_capacity(n_frames);
    for n in 0..n_frames {
        let s = n as f64;
        if n > 0 {
            let axis = (a0 + 0.6 * w1(s) * a1 + 0.6 * w2(s) * a2).normalize();
            let w = axis * (speed * (1.0 + 0.3 * w3(s))).to_radians();
            r = so3_exp(&w) * r;
        }
        let e = 0.5 - 0.5 * math::cos(std::f64::consts::PI * s / (n_frames - 1) as f64);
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
    to_image(k, &render_faces_over(cube, pose, k, colors, nudge, None))
}

/// [`render_faces`] unrounded, over `background` (RGB levels per pixel; black
/// when `None`): faces do not overlap, so each pixel is the background plus
/// each face's coverage times its difference from it.
fn render_faces_over(
    cube: &Cube,
    pose: &Pose,
    k: &Intrinsics,
    colors: &[[f64; 3]; 6],
    nudge: &[Vector2<f64>; 8],
    background: Option<&[f64]>,
) -> Vec<f64> {
    let (w, h) = (k.width as usize, k.height as usize);
    let mut acc = background.map_or_else(|| vec![0.0f64; w * h * 3], <[f64]>::to_vec);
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
                    let b = background.map_or(0.0, |b| b[i + ch]);
                    acc[i + ch] += cov * (c[ch] - b);
                }
            },
        )
        .unwrap();
    }
    acc
}

fn to_image(k: &Intrinsics, acc: &[f64]) -> RgbImage {
    RgbImage {
        width: k.width,
        height: k.height,
        data: acc
            .iter()
            .map(|v| (v + 0.5).floor().clamp(0.0, 255.0) as u8)
            .collect(),
    }
}

/// Tracks the frames of `s` from its true query with `opts`.
pub fn track(s: &Sequence, opts: proxypose_solver::track::TrackerOptions) -> TrackResult {
    let mut t = Tracker::new(s.intrinsics, s.cube, Some(s.query), opts).unwrap();
    for f in &s.frames {
        t.push(&f.as_frame()).unwrap();
    }
    t.finish().unwrap()
}

/// Generates one sequence; the same `(kind, seed)` gives the same frames.
pub fn generate(kind: Kind, seed: u64) -> Sequence {
    let mut rng = Rng::new(seed);
    let size = kind.size();
    let k = Intrinsics::from_fov_deg(size, size, 45.0).unwrap();
    let cube = Cube::for_image(size, k.fy);
    let lo = 150.0 * f64::from(size) / 512.0;
    let hi = f64::from(size) - lo;
    let query = [range(&mut rng, lo, hi), range(&mut rng, lo, hi)];
    let p0 = canonical_pose(&k, Vector2::new(query[0], query[1]));
    let mut params = Params::default();
    let truth = motion(&mut rng, kind, &p0, &mut params);

    let (frames, dropped, occluded) =
        render_proxy_damaged(&mut rng, kind, seed, &k, &cube, &truth, &mut params);
    Sequence {
        kind,
        seed,
        intrinsics: k,
        cube,
        query,
        truth,
        frames,
        dropped,
        occluded,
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
    let (frames, dropped, _) = render_proxy_damaged(rng, kind, seed, k, cube, truth, params);
    (frames, dropped)
}

/// [`render_proxy`] and the frames a blob erases ([`Kind::Partial`]). The
/// harder kinds' own damage draws from a second generator seeded by `seed`,
/// so the sample kinds' sequences stay what they were.
pub fn render_proxy_damaged(
    rng: &mut Rng,
    kind: Kind,
    seed: u64,
    k: &Intrinsics,
    cube: &Cube,
    truth: &[Pose],
    params: &mut Params,
) -> (Vec<RgbImage>, Vec<usize>, Vec<usize>) {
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
        Kind::Bleed => (
            range(rng, 0.3, 1.5),
            range(rng, 0.5, 3.5),
            range(rng, 10.0, 25.0),
            1.0,
            range(rng, 0.0, 0.15),
            range(rng, 0.0, 0.2),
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

    let hard = HardDamage::draw(kind, seed, k, cube, truth);
    let mut frames = Vec::with_capacity(n_frames);
    for (n, truth_n) in truth.iter().enumerate() {
        let e = n as f64 / (n_frames - 1) as f64;
        // Frame 1 is the canonical render: no wobble there.
        let (pose, mut nudge) = if n == 0 {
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
        let mut img = if kind.is_hard() {
            hard.add_wobble(n, &mut nudge);
            hard.render(n, truth, &pose, cube, k, &colors, &nudge)
        } else {
            render_faces(cube, &pose, k, &colors, &nudge)
        };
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
        if kind.is_hard() {
            img = hard.after_blur(img);
        }
        // Ringing's noise is fixed per 4-frame group, as a video VAE decodes
        // four frames from one latent.
        let noise_frame = if kind == Kind::Ringing { n / 4 * 4 } else { n };
        img = add_gaussian_noise(
            &img,
            noise,
            seed.wrapping_mul(1000).wrapping_add(noise_frame as u64),
        );
        frames.push(chroma_420_round_trip(&img));
    }
    (frames, dropped, hard.occluded_frames())
}

/// A smooth scalar path over frame numbers.
type Path = Box<dyn Fn(f64) -> f64>;

/// The damage of the harder kinds ([`Kind::HARD`]), drawn once per sequence.
struct HardDamage {
    kind: Kind,
    /// Wobble: per vertex, an amplitude (px) and a smooth path per axis.
    wobble: Vec<(f64, Path, Path)>,
    /// Flicker: the background (RGB levels per pixel) and per-frame gains.
    background: Option<Vec<f64>>,
    gains: Vec<f64>,
    /// Motion blur: the shutter as a fraction of the frame interval.
    shutter: f64,
    /// Partial: the erased frames and, per frame, the blob's centre and radius.
    blob: Vec<Option<(Vector2<f64>, f64)>>,
    /// Ringing: overshoot gain and the width of the blur it is measured against.
    ring: (f64, f64),
    /// Bleed: chroma blur (px) and the chroma kept (desaturation).
    bleed: (f64, f64),
}

impl HardDamage {
    fn draw(kind: Kind, seed: u64, k: &Intrinsics, cube: &Cube, truth: &[Pose]) -> HardDamage {
        let mut rng = Rng::new(seed ^ 0x4841_5244_0000_0001);
        let n = truth.len();
        let scale = f64::from(k.height) / 512.0;
        let mut d = HardDamage {
            kind,
            wobble: Vec::new(),
            background: None,
            gains: vec![1.0; n],
            shutter: 0.0,
            blob: vec![None; n],
            ring: (0.0, 0.0),
            bleed: (0.0, 1.0),
        };
        match kind {
            Kind::Wobble => {
                let amp = range(&mut rng, 1.0, 2.0) * scale;
                d.wobble = (0..8)
                    .map(|_| {
                        let a = amp * range(&mut rng, 0.6, 1.0);
                        let (wx, wy) = (wave(&mut rng), wave(&mut rng));
                        (
                            a,
                            Box::new(move |s: f64| wx(s) - wx(0.0)) as Path,
                            Box::new(move |s: f64| wy(s) - wy(0.0)) as Path,
                        )
                    })
                    .collect();
            }
            Kind::Flicker => {
                d.background = Some(dark_texture(&mut rng, k));
                let depth = range(&mut rng, 0.06, 0.15);
                d.gains = (0..n)
                    .map(|i| {
                        if i == 0 {
                            1.0
                        } else {
                            1.0 + depth * (2.0 * rng.uniform() - 1.0)
                        }
                    })
                    .collect();
            }
            Kind::MotionBlur => d.shutter = range(&mut rng, 0.5, 1.0),
            Kind::Partial => {
                let len = 3 + (rng.next_u64() % 4) as usize;
                let start = 8 + (rng.next_u64() % (n as u64 - len as u64 - 10)) as usize;
                let offset = Vector2::new(rng.normal(), rng.normal()) * 0.25;
                let radius = range(&mut rng, 0.3, 0.55);
                for (f, b) in d.blob.iter_mut().enumerate().skip(start).take(len) {
                    let t = truth[f].t;
                    let c = k.project(&t);
                    let size = k.fy * cube.edge / t.z;
                    *b = Some((c + offset * size, radius * size));
                }
            }
            Kind::Ringing => {
                d.ring = (range(&mut rng, 0.4, 0.9), range(&mut rng, 1.0, 2.0) * scale)
            }
            Kind::Bleed => {
                d.bleed = (
                    range(&mut rng, 1.5, 3.5) * scale,
                    range(&mut rng, 0.8, 0.92),
                )
            }
            _ => {}
        }
        d
    }

    fn add_wobble(&self, n: usize, nudge: &mut [Vector2<f64>; 8]) {
        for (v, (a, wx, wy)) in nudge.iter_mut().zip(&self.wobble) {
            let s = n as f64;
            *v += Vector2::new(wx(s), wy(s)) * *a;
        }
    }

    /// Frame `n` drawn at `pose` (the true pose, jittered), averaged over the
    /// shutter for motion blur, over the background, with the frame's gain and
    /// blob.
    #[allow(clippy::too_many_arguments)]
    fn render(
        &self,
        n: usize,
        truth: &[Pose],
        pose: &Pose,
        cube: &Cube,
        k: &Intrinsics,
        colors: &[[f64; 3]; 6],
        nudge: &[Vector2<f64>; 8],
    ) -> RgbImage {
        let bg = self.background.as_deref().filter(|_| n > 0);
        let mut acc = if self.shutter > 0.0 && n > 0 {
            // Sub-frames over a shutter centred on the frame; the jitter of the
            // frame (`pose` against the truth) moves them all.
            const SUB: usize = 9;
            let jitter = pose.compose(&truth[n].inverse());
            let mut sum = vec![0.0; (k.width * k.height * 3) as usize];
            for j in 0..SUB {
                let u = self.shutter * (j as f64 / (SUB - 1) as f64 - 0.5);
                let p = jitter.compose(&along(truth, n, u));
                for (s, v) in sum
                    .iter_mut()
                    .zip(render_faces_over(cube, &p, k, colors, nudge, bg))
                {
                    *s += v / SUB as f64;
                }
            }
            sum
        } else {
            render_faces_over(cube, pose, k, colors, nudge, bg)
        };
        let g = self.gains[n];
        if g != 1.0 {
            acc.iter_mut().for_each(|v| *v *= g);
        }
        if let Some((c, r)) = self.blob[n] {
            let w = k.width as usize;
            for (i, px) in acc.chunks_exact_mut(3).enumerate() {
                let p = Vector2::new((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
                // Anti-aliased over one pixel.
                let keep = ((p - c).norm() - r + 0.5).clamp(0.0, 1.0);
                px.iter_mut().for_each(|v| *v *= keep);
            }
        }
        to_image(k, &acc)
    }

    fn after_blur(&self, img: RgbImage) -> RgbImage {
        match self.kind {
            Kind::Ringing => {
                let (gain, width) = self.ring;
                let smooth = gaussian_blur(&img, width);
                let mut out = img.clone();
                for ((o, &a), &b) in out.data.iter_mut().zip(&img.data).zip(&smooth.data) {
                    let v = f64::from(a) + gain * (f64::from(a) - f64::from(b));
                    *o = (v + 0.5).floor().clamp(0.0, 255.0) as u8;
                }
                out
            }
            Kind::Bleed => bleed(&img, self.bleed.0, self.bleed.1),
            _ => img,
        }
    }

    fn occluded_frames(&self) -> Vec<usize> {
        (0..self.blob.len())
            .filter(|&i| self.blob[i].is_some())
            .collect()
    }
}

/// The true pose `u` frames after frame `n` (|u| ≤ ½), along the geodesic to
/// the neighbouring frame (the last frame extrapolates from the one before).
fn along(truth: &[Pose], n: usize, u: f64) -> Pose {
    let (a, b, s) = if u >= 0.0 && n + 1 < truth.len() {
        (truth[n], truth[n + 1], u)
    } else if n > 0 {
        (truth[n], truth[n - 1], -u)
    } else {
        return truth[n];
    };
    let w = so3_log(&(b.r * a.r.transpose()));
    Pose::new(so3_exp(&(w * s)) * a.r, a.t + (b.t - a.t) * s)
}

/// A dark textured background (mean level 8–14, spread 4–7 per channel, each
/// channel its own): white noise blurred to blobs of 8–14 px, as the harder
/// sample's (frame 1 keeps the canonical black).
fn dark_texture(rng: &mut Rng, k: &Intrinsics) -> Vec<f64> {
    let noise = RgbImage {
        width: k.width,
        height: k.height,
        data: (0..k.width * k.height * 3)
            .map(|_| (rng.uniform() * 255.0) as u8)
            .collect(),
    };
    let blurred = gaussian_blur(&noise, range(rng, 8.0, 14.0) * f64::from(k.height) / 512.0);
    // Blurring shrinks the spread; stretch it back about the mean.
    let mean = blurred.data.iter().map(|&v| f64::from(v)).sum::<f64>() / blurred.data.len() as f64;
    let var = blurred
        .data
        .iter()
        .map(|&v| (f64::from(v) - mean).powi(2))
        .sum::<f64>()
        / blurred.data.len() as f64;
    let level = range(rng, 8.0, 14.0);
    let spread = range(rng, 4.0, 7.0);
    blurred
        .data
        .iter()
        .map(|&v| (level + spread * (f64::from(v) - mean) / var.sqrt()).clamp(0.0, 60.0))
        .collect()
}

/// Chroma blurred by `sigma` px and scaled by `keep` about neutral (BT.601).
fn bleed(img: &RgbImage, sigma: f64, keep: f64) -> RgbImage {
    let ycc: Vec<[f64; 3]> = img
        .data
        .chunks_exact(3)
        .map(|p| {
            let [r, g, b] = [p[0], p[1], p[2]].map(f64::from);
            let y = 0.299 * r + 0.587 * g + 0.114 * b;
            [y, b - y, r - y]
        })
        .collect();
    // Chroma differences span −255..255: store them halved about 128.
    let chroma = RgbImage {
        width: img.width,
        height: img.height,
        data: ycc
            .iter()
            .flat_map(|c| {
                [c[1], c[2], 0.0].map(|v| (128.0 + 0.5 * v + 0.5).floor().clamp(0.0, 255.0) as u8)
            })
            .collect(),
    };
    let smooth = gaussian_blur(&chroma, sigma);
    let mut out = img.clone();
    for ((o, c), s) in out
        .data
        .chunks_exact_mut(3)
        .zip(&ycc)
        .zip(smooth.data.chunks_exact(3))
    {
        let db = keep * 2.0 * (f64::from(s[0]) - 128.0);
        let dr = keep * 2.0 * (f64::from(s[1]) - 128.0);
        let y = c[0];
        let (b, r) = (y + db, y + dr);
        let g = (y - 0.299 * r - 0.114 * b) / 0.587;
        for (o, v) in o.iter_mut().zip([r, g, b]) {
            *o = (v + 0.5).floor().clamp(0.0, 255.0) as u8;
        }
    }
    out
}
