//! Proxy cases the project makes itself: rendered with the solver's renderer
//! from the canonical first frame along a smooth trajectory, degraded with
//! [`proxypose_solver::synth`], encoded as H.264 yuv420p by the native
//! writer (deterministic mode, so a spec gives the same bytes on every run),
//! and stored in the sample cases' layout: `NAME/video.mp4` and
//! `NAME/gt.json` (`intrinsics`, `query`, `cube_edge`, `frames[i].R` 3×3
//! row-major and `frames[i].t`, OpenCV camera, `X_cam = R X_cube + t`, plus
//! `dropped_frames`, `generator` and the `spec` it was made from).
//!
//! [`all_cases`] lists the kinds the browser tests use; the `make_cases`
//! binary writes them. [`GENERATOR_VERSION`] names the output: bump it
//! whenever a spec, the trajectory or the degradations change what is
//! written, so that cached copies are made again.

use std::f64::consts::PI;
use std::path::Path;

use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};
use proxypose::gt::GroundTruth;
use proxypose::video::{Quality, VideoWriter, WriterOptions};
use proxypose_solver::pose::{so3_exp, so3_log};
use proxypose_solver::synth::{
    add_gaussian_noise, chroma_420_round_trip, color_transform, gaussian_blur, Rng,
};
use proxypose_solver::{
    canonical_pose, visible_faces, AntiAlias, Cube, Intrinsics, Pose, Renderer, RgbImage,
};
use serde::Serialize;

/// Names what [`write_case`] produces; part of every `gt.json` and of the
/// browser tests' cache key.
pub const GENERATOR_VERSION: &str = "proxypose-cases/2";

/// Horizontal field of view of every case, degrees (the trackers' default).
pub const FOV_DEG: f64 = 45.0;

/// How a case's last frames are posed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Ending {
    /// The free motion goes on to the end.
    Free,
    /// The last `frames` frames look straight at one face (the turn to it
    /// takes the 12 frames before), wobbling by under a degree.
    OneFace {
        /// Frames of the run.
        frames: usize,
    },
    /// As `OneFace`, looking at the edge between two faces.
    TwoFaces {
        /// Frames of the run.
        frames: usize,
    },
}

/// Frames over which the cube turns to an [`Ending`]'s view.
pub const TURN_FRAMES: usize = 12;

/// One generated proxy: its trajectory and its degradations.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseSpec {
    /// Folder name.
    pub name: &'static str,
    /// What it is like, in words.
    pub kind: &'static str,
    /// One of the six kinds standing in for the project's sample cases
    /// (`../shared/data/cases`) when those are absent.
    pub sample: bool,
    /// Frame size, px.
    pub width: u32,
    /// Frame size, px.
    pub height: u32,
    /// Number of frames.
    pub frames: usize,
    /// The marked pixel, px; frame 1 is its canonical pose.
    pub query: [f64; 2],
    /// Seed of the trajectory's phases, the colour drift and the noise.
    pub seed: u64,
    /// Mean rotation per frame, degrees (it varies by ±25% along the run).
    pub rot_deg: f64,
    /// Rotation axis at the start, camera frame (normalised).
    pub axis: [f64; 3],
    /// How far the axis wanders along the run (0: fixed).
    pub axis_wander: f64,
    /// Depth of the cube centre at the last frame (the first is 1).
    pub depth_end: f64,
    /// Where the cube centre's image has moved by the last frame, px.
    pub shift_px: [f64; 2],
    /// Sideways sway of the centre's image, px (amplitude).
    pub sway_px: f64,
    /// The last frames' view.
    pub ending: Ending,
    /// Anti-aliasing: `k × k` supersampling (2 as the released renderer), 0 exact.
    pub supersample: u32,
    /// Colour drift amplitude: channel gains vary by about this fraction,
    /// with cross-talk and offsets to match.
    pub drift: f64,
    /// Gaussian blur sigma, px (0: none).
    pub blur: f64,
    /// Relative frame-to-frame variation of the blur.
    pub blur_var: f64,
    /// An extra 4:2:0 chroma round trip before encoding (a re-encoded proxy).
    pub chroma: bool,
    /// Gaussian noise sigma, 8-bit levels (0: none).
    pub noise: f64,
    /// Frames (0-based) where the cube fades out to 10%, as a failed
    /// generation frame; listed as `dropped_frames`.
    pub fade: Vec<usize>,
    /// H.264 constant rate factor.
    pub crf: u8,
}

impl CaseSpec {
    /// A clean 49-frame 512×512 case of medium motion: the starting point of
    /// every kind.
    pub fn base(name: &'static str, kind: &'static str, seed: u64, query: [f64; 2]) -> Self {
        CaseSpec {
            name,
            kind,
            sample: false,
            width: 512,
            height: 512,
            frames: 49,
            query,
            seed,
            rot_deg: 3.5,
            axis: [0.3, 1.0, 0.2],
            axis_wander: 0.4,
            depth_end: 1.0,
            shift_px: [0.0, 0.0],
            sway_px: 6.0,
            ending: Ending::Free,
            supersample: 2,
            drift: 0.0,
            blur: 0.0,
            blur_var: 0.0,
            chroma: false,
            noise: 0.0,
            fade: Vec::new(),
            crf: 18,
        }
    }

    /// The camera: 45° horizontal field of view, centred principal point.
    pub fn camera(&self) -> Intrinsics {
        Intrinsics::from_fov_deg(self.width, self.height, FOV_DEG).expect("valid camera")
    }

    /// The project's default cube for this camera.
    pub fn cube(&self) -> Cube {
        let k = self.camera();
        Cube::for_image(self.height, k.fy)
    }

    /// The spec as JSON (as stored in `gt.json`).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("serialisable")
    }
}

/// Every generated case: 38 kinds of trajectory and damage, mostly 49
/// frames of 512×512, a few 256×256 and 640×360 ones, one of 73 frames.
/// Each line is a kind; the seeds are fixed, so the list is the data.
#[rustfmt::skip]
pub fn all_cases() -> Vec<CaseSpec> {
    let b = CaseSpec::base;
    let one = |frames| Ending::OneFace { frames };
    let two = |frames| Ending::TwoFaces { frames };
    vec![
        // The six that stand in for ../shared/data/cases.
        CaseSpec { sample: true, supersample: 0, depth_end: 0.75, rot_deg: 3.8, ..b("clean", "exact renders, medium motion, approaching", 50, [311.0, 320.0]) },
        CaseSpec { sample: true, blur: 0.8, noise: 2.0, drift: 0.05, rot_deg: 4.5, ..b("soft", "slight blur, noise and colour drift", 51, [341.0, 219.0]) },
        CaseSpec { sample: true, blur: 1.4, blur_var: 0.3, noise: 4.0, drift: 0.1, chroma: true, crf: 22, ..b("diffusion", "stronger blur, noise, colour drift, 4:2:0 twice, crf 22", 52, [278.0, 270.0]) },
        CaseSpec { sample: true, rot_deg: 8.5, shift_px: [40.0, -30.0], blur: 0.6, noise: 2.0, ..b("fast", "fast rotation and motion", 53, [162.0, 298.0]) },
        CaseSpec { sample: true, depth_end: 1.8, blur: 0.7, noise: 2.0, fade: vec![12, 26, 40], ..b("dropout", "three faded frames (dropped), receding", 54, [203.0, 260.0]) },
        CaseSpec { sample: true, rot_deg: 1.5, depth_end: 1.1, blur: 0.5, noise: 1.5, ..b("slow", "slow motion, mild degradation", 55, [320.0, 327.0]) },
        // Clean renders.
        CaseSpec { depth_end: 1.2, rot_deg: 3.0, ..b("clean-ss2", "2x2 supersampled renders, receding", 60, [200.0, 300.0]) },
        CaseSpec { supersample: 4, axis: [1.0, 0.2, 0.1], ..b("clean-ss4", "4x4 supersampled, another axis", 61, [260.0, 250.0]) },
        // Blur.
        CaseSpec { blur: 1.0, ..b("blur-1", "blur 1 px", 62, [290.0, 240.0]) },
        CaseSpec { blur: 1.8, blur_var: 0.4, ..b("blur-2", "blur 1.8 px, varying", 63, [240.0, 280.0]) },
        CaseSpec { blur: 2.6, noise: 1.0, ..b("blur-3", "heavy blur 2.6 px", 64, [300.0, 200.0]) },
        // Noise.
        CaseSpec { noise: 3.0, ..b("noise-1", "noise 3 levels", 65, [230.0, 230.0]) },
        CaseSpec { noise: 6.0, blur: 0.5, ..b("noise-2", "noise 6 levels", 66, [280.0, 310.0]) },
        CaseSpec { noise: 10.0, blur: 0.7, ..b("noise-3", "heavy noise 10 levels", 67, [330.0, 270.0]) },
        // Colour and compression.
        CaseSpec { drift: 0.08, blur: 0.5, ..b("drift-1", "colour drift 8%", 68, [250.0, 330.0]) },
        CaseSpec { drift: 0.18, blur: 0.6, noise: 2.0, ..b("drift-2", "colour drift 18%", 69, [310.0, 250.0]) },
        CaseSpec { chroma: true, blur: 0.6, ..b("chroma", "4:2:0 chroma twice (re-encoded)", 70, [270.0, 260.0]) },
        CaseSpec { crf: 30, blur: 0.5, noise: 2.0, ..b("crf-30", "heavy H.264 compression, crf 30", 71, [245.0, 295.0]) },
        // Speed.
        CaseSpec { rot_deg: 9.0, blur: 0.5, ..b("fast-1", "fast rotation, 9 deg/frame", 72, [280.0, 280.0]) },
        CaseSpec { rot_deg: 12.0, blur: 0.8, axis: [0.8, 0.6, 0.3], ..b("fast-2", "spin, 12 deg/frame", 73, [168.0, 260.0]) },
        CaseSpec { rot_deg: 7.0, shift_px: [-70.0, 50.0], sway_px: 15.0, noise: 2.0, ..b("fast-3", "fast rotation and fast sideways motion", 74, [330.0, 220.0]) },
        CaseSpec { rot_deg: 1.2, noise: 3.0, ..b("slow-1", "slow, 1.2 deg/frame, noisy", 75, [260.0, 300.0]) },
        CaseSpec { rot_deg: 0.4, axis_wander: 0.0, sway_px: 1.0, blur: 0.8, ..b("slow-2", "nearly still, 0.4 deg/frame", 76, [300.0, 300.0]) },
        // Depth.
        CaseSpec { depth_end: 2.0, blur: 0.5, ..b("far-1", "receding to depth 2: small cube", 77, [250.0, 250.0]) },
        CaseSpec { depth_end: 2.6, noise: 3.0, blur: 0.6, ..b("far-2", "receding to depth 2.6: small, noisy", 78, [290.0, 230.0]) },
        CaseSpec { depth_end: 0.7, rot_deg: 4.0, ..b("near", "approaching to depth 0.7: large cube", 79, [270.0, 290.0]) },
        // Few faces near the end.
        CaseSpec { ending: one(12), ..b("oneface-1", "last 12 frames show one face", 80, [280.0, 260.0]) },
        CaseSpec { ending: one(16), blur: 1.0, noise: 3.0, ..b("oneface-2", "last 16 frames show one face, blur and noise", 81, [240.0, 290.0]) },
        CaseSpec { ending: two(12), ..b("twoface-1", "last 12 frames show two faces", 82, [300.0, 240.0]) },
        CaseSpec { ending: two(16), drift: 0.08, blur: 0.7, ..b("twoface-2", "last 16 frames show two faces, colour drift", 83, [260.0, 310.0]) },
        // Query pixels away from the centre.
        CaseSpec { axis: [0.2, 1.0, -0.4], ..b("query-tl", "query near the top-left corner", 84, [110.0, 120.0]) },
        CaseSpec { blur: 0.6, noise: 2.0, ..b("query-br", "query near the bottom-right corner", 85, [405.0, 400.0]) },
        CaseSpec { rot_deg: 4.0, ..b("query-top", "query near the top edge, fractional", 86, [256.5, 95.25]) },
        // Other sizes and lengths.
        CaseSpec { width: 256, height: 256, ..b("size-256", "256x256", 87, [120.0, 92.0]) },
        CaseSpec { width: 256, height: 256, blur: 0.6, noise: 3.0, drift: 0.06, ..b("size-256-soft", "256x256 with blur, noise and drift", 88, [140.0, 150.0]) },
        CaseSpec { width: 640, height: 360, ..b("size-640x360", "640x360", 89, [400.0, 170.0]) },
        CaseSpec { width: 640, height: 360, blur: 0.8, noise: 2.0, shift_px: [60.0, 0.0], ..b("size-640x360-soft", "640x360 with blur and noise, moving right", 90, [220.0, 200.0]) },
        CaseSpec { frames: 73, blur: 0.6, noise: 2.0, ..b("long", "73 frames", 91, [300.0, 280.0]) },
    ]
}

/// The six kinds that stand in for the sample cases.
pub fn sample_cases() -> Vec<CaseSpec> {
    all_cases().into_iter().filter(|c| c.sample).collect()
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// The rotation that takes unit vector `a` to unit vector `b` about `a × b`.
fn rotation_between(a: &Vector3<f64>, b: &Vector3<f64>) -> Matrix3<f64> {
    Rotation3::rotation_between(a, b)
        .map(|r| r.into_inner())
        .unwrap_or_else(Matrix3::identity)
}

/// The cube-frame direction to turn towards the camera for `ending`: the
/// normal of the face that faces the camera most at `r` (one face), or the
/// mean of the two that do (two faces).
fn ending_direction(r: &Matrix3<f64>, view: &Vector3<f64>, ending: Ending) -> Vector3<f64> {
    let mut normals: Vec<Vector3<f64>> = (0..3)
        .flat_map(|a| {
            [1.0, -1.0].map(|s| {
                let mut n = Vector3::zeros();
                n[a] = s;
                n
            })
        })
        .collect();
    normals.sort_by(|a, b| (r * b).dot(view).total_cmp(&(r * a).dot(view)));
    match ending {
        Ending::TwoFaces { .. } => (normals[0] + normals[1]).normalize(),
        _ => normals[0],
    }
}

/// The ground-truth poses of `spec`: frame 1 the canonical pose of the
/// query, then a rotation about a slowly wandering camera-frame axis at a
/// varying rate, the centre moving in depth, sideways and in a small sway,
/// and for the few-face endings a turn to that view, held with a small
/// wobble.
pub fn trajectory(spec: &CaseSpec) -> Vec<Pose> {
    let k = spec.camera();
    let n = spec.frames;
    let p0 = canonical_pose(&k, Vector2::new(spec.query[0], spec.query[1]));
    let mut rng = Rng::new(spec.seed ^ 0x7472_616a);
    let ph: [f64; 6] = std::array::from_fn(|_| rng.uniform() * 2.0 * PI);
    let c0 = k.project(&p0.t);
    let axis0 = Vector3::from(spec.axis).normalize();

    // Translation: depth and image position of the centre.
    let translations: Vec<Vector3<f64>> = (0..n)
        .map(|i| {
            let s = i as f64 / (n - 1).max(1) as f64;
            let z = 1.0 + (spec.depth_end - 1.0) * smoothstep(s);
            let e = smoothstep(s);
            let u = c0.x + spec.shift_px[0] * e + spec.sway_px * (i as f64 / 9.0 + ph[3]).sin()
                - spec.sway_px * ph[3].sin();
            let v = c0.y + spec.shift_px[1] * e + spec.sway_px * (i as f64 / 7.0 + ph[4]).sin()
                - spec.sway_px * ph[4].sin();
            k.unproject(&Vector2::new(u, v)) * z
        })
        .collect();

    // Free rotation.
    let mut rotations = Vec::with_capacity(n);
    let mut r = p0.r;
    rotations.push(r);
    for i in 1..n {
        let s = i as f64;
        let wander = Vector3::new(
            (s / 7.0 + ph[0]).sin(),
            (s / 11.0 + ph[1]).sin(),
            (s / 5.0 + ph[2]).sin(),
        );
        let axis = (axis0 + spec.axis_wander * wander).normalize();
        let rate = spec.rot_deg * (1.0 + 0.25 * (s / 6.0 + ph[5]).sin());
        r = so3_exp(&(axis * rate.to_radians())) * r;
        rotations.push(r);
    }

    // The few-face endings: turn over TURN_FRAMES frames, then hold.
    let run = match spec.ending {
        Ending::Free => 0,
        Ending::OneFace { frames } | Ending::TwoFaces { frames } => frames,
    };
    if run > 0 {
        let hold = n - run;
        let start = hold - TURN_FRAMES;
        let ra = rotations[start];
        let view_at = |i: usize| -translations[i].normalize();
        let dir = ending_direction(&ra, &view_at(hold), spec.ending);
        let turn = so3_log(&rotation_between(&(ra * dir), &view_at(hold)));
        for (j, rot) in rotations.iter_mut().enumerate().skip(start + 1) {
            if j <= hold {
                let u = (j - start) as f64 / TURN_FRAMES as f64;
                *rot = so3_exp(&(turn * smoothstep(u))) * ra;
            } else {
                // Keep looking at the face or edge as the centre moves, with
                // a wobble well inside the cone where no other face shows.
                let base = so3_exp(&turn) * ra;
                let follow = rotation_between(&(base * dir), &view_at(j));
                let s = j as f64;
                let wobble = Vector3::new((s / 3.0).sin(), (s / 4.0).cos(), (s / 5.0).sin())
                    * 0.4_f64.to_radians();
                *rot = so3_exp(&wobble) * follow * base;
            }
        }
    }
    rotations
        .into_iter()
        .zip(translations)
        .map(|(r, t)| Pose::new(r, t))
        .collect()
}

/// Checks that the whole cube stays in front of the camera and inside the
/// frame (2 px margin) on every frame; the error names the first frame that
/// does not.
pub fn check_framing(spec: &CaseSpec, poses: &[Pose]) -> Result<(), String> {
    let k = spec.camera();
    let cube = spec.cube();
    for (i, p) in poses.iter().enumerate() {
        for v in cube.vertices() {
            let x = p.apply(&v);
            let px = k.project(&x);
            let inside = x.z > 0.0
                && px.x >= 2.0
                && px.y >= 2.0
                && px.x <= f64::from(spec.width) - 3.0
                && px.y <= f64::from(spec.height) - 3.0;
            if !inside {
                return Err(format!(
                    "{}: frame {i}: a cube corner is at ({:.1}, {:.1}), outside the {}x{} frame",
                    spec.name, px.x, px.y, spec.width, spec.height
                ));
            }
        }
    }
    Ok(())
}

/// How many faces each frame shows with at least `min_area` px² of image.
pub fn face_counts(spec: &CaseSpec, poses: &[Pose], min_area: f64) -> Vec<usize> {
    let k = spec.camera();
    let cube = spec.cube();
    poses
        .iter()
        .map(|p| {
            visible_faces(&cube, p, &k)
                .iter()
                .filter(|(_, q)| {
                    let a: f64 = (0..4)
                        .map(|i| {
                            let (a, b) = (q[i], q[(i + 1) % 4]);
                            a.x * b.y - a.y * b.x
                        })
                        .sum();
                    0.5 * a.abs() >= min_area
                })
                .count()
        })
        .collect()
}

/// The colour drift of frame `i`: channel gains, cross-talk and offsets
/// drifting smoothly along the run.
fn drift_transform(spec: &CaseSpec, i: usize) -> ([[f64; 3]; 3], [f64; 3]) {
    let mut rng = Rng::new(spec.seed ^ 0x6472_6966);
    let ph: [f64; 3] = std::array::from_fn(|_| rng.uniform() * 2.0 * PI);
    let cross: [[f64; 3]; 3] = std::array::from_fn(|_| std::array::from_fn(|_| rng.normal()));
    let off: [f64; 3] = std::array::from_fn(|_| rng.normal());
    let s = i as f64 / (spec.frames - 1).max(1) as f64;
    let a = spec.drift;
    let mut m = [[0.0; 3]; 3];
    for (c, row) in m.iter_mut().enumerate() {
        for (d, x) in row.iter_mut().enumerate() {
            *x = if c == d {
                1.0 + a * (PI * s + ph[c]).sin()
            } else {
                0.25 * a * cross[c][d] * (0.5 + 0.5 * s)
            };
        }
    }
    (m, off.map(|o| 25.0 * a * o))
}

/// Frame `i` of `spec` at `pose`, with its degradations, in the order a
/// generated proxy gets them: colour drift, fade, blur, 4:2:0 chroma, noise.
pub fn degraded_frame(spec: &CaseSpec, renderer: &mut Renderer, pose: &Pose, i: usize) -> RgbImage {
    let k = spec.camera();
    let aa = match spec.supersample {
        0 => AntiAlias::Exact,
        s => AntiAlias::Supersample(s),
    };
    let mut img = renderer.render(&spec.cube(), pose, &k, aa);
    if spec.drift > 0.0 {
        let (m, off) = drift_transform(spec, i);
        img = color_transform(&img, &m, off);
    }
    if spec.fade.contains(&i) {
        let f = 0.1;
        img = color_transform(
            &img,
            &[[f, 0.0, 0.0], [0.0, f, 0.0], [0.0, 0.0, f]],
            [0.0; 3],
        );
    }
    if spec.blur > 0.0 {
        let sigma = spec.blur * (1.0 + spec.blur_var * (i as f64 / 4.0 + spec.seed as f64).sin());
        img = gaussian_blur(&img, sigma);
    }
    if spec.chroma {
        img = chroma_420_round_trip(&img);
    }
    if spec.noise > 0.0 {
        img = add_gaussian_noise(&img, spec.noise, spec.seed * 1000 + i as u64);
    }
    img
}

/// The ground truth of `spec` as stored in `gt.json`.
pub fn ground_truth(spec: &CaseSpec, poses: &[Pose]) -> serde_json::Value {
    let mut gt = GroundTruth::from_poses(&spec.camera(), &spec.cube(), Some(spec.query), poses);
    gt.dropped_frames = spec.fade.clone();
    let mut v = serde_json::to_value(&gt).expect("serialisable");
    let o = v.as_object_mut().expect("an object");
    o.insert("generator".into(), GENERATOR_VERSION.into());
    o.insert("spec".into(), spec.to_json());
    v
}

/// Whether `dir` already holds `spec` as this generator version writes it.
pub fn is_current(spec: &CaseSpec, dir: &Path) -> bool {
    let Ok(text) = std::fs::read_to_string(dir.join("gt.json")) else {
        return false;
    };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
        return false;
    };
    dir.join("video.mp4").is_file()
        && v["generator"] == GENERATOR_VERSION
        && v["spec"] == spec.to_json()
}

/// Renders, degrades and encodes `spec` into `dir` (`video.mp4`, then
/// `gt.json`, each written whole under a temporary name first, so a
/// `gt.json` means a finished case).
pub fn write_case(spec: &CaseSpec, dir: &Path) -> Result<(), String> {
    let poses = trajectory(spec);
    check_framing(spec, &poses)?;
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let _ = std::fs::remove_file(dir.join("gt.json"));
    let opts = WriterOptions {
        quality: Quality::Crf(spec.crf),
        deterministic: true,
        ..WriterOptions::default()
    };
    let video = dir.join("video.mp4");
    let fail = |e: proxypose::video::VideoError| format!("{}: {e}", video.display());
    let mut w = VideoWriter::create(&video, opts).map_err(fail)?;
    let mut renderer = Renderer::new();
    for (i, p) in poses.iter().enumerate() {
        w.write_frame(&degraded_frame(spec, &mut renderer, p, i))
            .map_err(fail)?;
    }
    w.finish().map_err(fail)?;
    let gt = serde_json::to_string_pretty(&ground_truth(spec, &poses)).expect("serialisable");
    let tmp = dir.join("gt.json.tmp");
    std::fs::write(&tmp, gt + "\n").map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, dir.join("gt.json")).map_err(|e| format!("{}: {e}", dir.display()))
}
