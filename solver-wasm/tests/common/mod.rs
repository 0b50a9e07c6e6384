//! Helpers shared by the solver's integration tests: the sample cases in
//! `../shared/data/cases` (present on developer machines and in CI, absent in a
//! user's clone) and decoding through the ffmpeg command line and the solver's YUV conversion.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use proxypose_solver::math;
use proxypose_solver::{Cube, Intrinsics, Pose, RgbImage};

/// The folder of sample cases (`PP_CASES` names another sub-folder of
/// `../shared/data`, e.g. `cases-hard`), or `None` (with a message) when it is
/// absent.
pub fn cases_dir() -> Option<PathBuf> {
    cases_dir_in(&std::env::var("PP_CASES").unwrap_or_else(|_| "cases".into()))
}

/// The sub-folder `sub` of `../shared/data` (`cases`, `cases-hard`, …), or
/// `None` (with a message) when it is absent.
pub fn cases_dir_in(sub: &str) -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(sub);
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "skipped: sample cases not found at {} (they live beside the project, not in a clone)",
            dir.display()
        );
        None
    }
}

/// Ground truth of one sample case.
pub struct Case {
    pub name: String,
    pub intrinsics: Intrinsics,
    pub query: [f64; 2],
    pub cube: Cube,
    pub poses: Vec<Pose>,
    pub dropped: Vec<usize>,
    pub video: PathBuf,
}

pub fn load_cases() -> Vec<Case> {
    load_cases_from(cases_dir())
}

/// The cases of `../shared/data/sub` (empty, with a message, when absent).
pub fn load_cases_in(sub: &str) -> Vec<Case> {
    load_cases_from(cases_dir_in(sub))
}

fn load_cases_from(dir: Option<PathBuf>) -> Vec<Case> {
    let Some(dir) = dir else {
        return Vec::new();
    };
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().join("gt.json").is_file())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
        .into_iter()
        .map(|n| load_case(&dir.join(&n)))
        .collect()
}

pub fn load_case(dir: &Path) -> Case {
    let text = std::fs::read_to_string(dir.join("gt.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let k = &v["intrinsics"];
    let f = |x: &serde_json::Value| x.as_f64().unwrap();
    let intrinsics = Intrinsics {
        fx: f(&k["fx"]),
        fy: f(&k["fy"]),
        cx: f(&k["cx"]),
        cy: f(&k["cy"]),
        width: k["width"].as_u64().unwrap() as u32,
        height: k["height"].as_u64().unwrap() as u32,
    };
    let poses = v["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|fr| {
            let r: Vec<Vec<f64>> = serde_json::from_value(fr["R"].clone()).unwrap();
            let t: Vec<f64> = serde_json::from_value(fr["t"].clone()).unwrap();
            Pose::from_rows(
                [
                    [r[0][0], r[0][1], r[0][2]],
                    [r[1][0], r[1][1], r[1][2]],
                    [r[2][0], r[2][1], r[2][2]],
                ],
                [t[0], t[1], t[2]],
            )
        })
        .collect();
    let dropped = v["dropped_frames"]
        .as_array()
        .map(|a| a.iter().map(|x| x.as_u64().unwrap() as usize).collect())
        .unwrap_or_default();
    Case {
        name: dir.file_name().unwrap().to_string_lossy().into_owned(),
        intrinsics,
        query: [f(&v["query"][0]), f(&v["query"][1])],
        cube: Cube::new(f(&v["cube_edge"])),
        poses,
        dropped,
        video: dir.join("video.mp4"),
    }
}

/// Decodes every frame of a video or image file to RGB8: a video's yuv420p
/// planes from the ffmpeg CLI through the solver's own conversion (the
/// pixels the `proxypose` CLI and the page track), an image through
/// ffmpeg's RGB output.
pub fn decode(path: &Path, width: u32, height: u32) -> Vec<RgbImage> {
    let video = path
        .extension()
        .is_some_and(|e| ["mp4", "webm", "mkv", "mov"].contains(&&*e.to_string_lossy()));
    let pix = if video { "yuv420p" } else { "rgb24" };
    let out = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(path)
        .args(["-f", "rawvideo", "-pix_fmt", pix, "-"])
        .output()
        .expect("ffmpeg must be installed to decode the sample cases");
    assert!(out.status.success(), "ffmpeg failed on {}", path.display());
    if video {
        let n = (width * height) as usize + 2 * (width.div_ceil(2) * height.div_ceil(2)) as usize;
        return out
            .stdout
            .chunks_exact(n)
            .map(|c| {
                proxypose_solver::Yuv420Ref::packed(width, height, c, Default::default())
                    .unwrap()
                    .to_rgb()
            })
            .collect();
    }
    let n = (width * height * 3) as usize;
    out.stdout
        .chunks_exact(n)
        .map(|c| RgbImage {
            width,
            height,
            data: c.to_vec(),
        })
        .collect()
}

/// A synthetic proxy video made with the project's renderer: a smooth
/// trajectory from the canonical pose of `query`, optionally degraded like
/// decoded video (blur, noise, 4:2:0 chroma).
pub struct Synthetic {
    pub intrinsics: Intrinsics,
    pub cube: Cube,
    pub query: [f64; 2],
    pub poses: Vec<Pose>,
    pub frames: Vec<RgbImage>,
}

pub fn synthetic(n: usize, query: [f64; 2], spin_deg: f64, degrade: bool, seed: u64) -> Synthetic {
    use nalgebra::{Vector2, Vector3};
    use proxypose_solver::pose::so3_exp;
    use proxypose_solver::synth::{add_gaussian_noise, chroma_420_round_trip, gaussian_blur};
    use proxypose_solver::{canonical_pose, render, AntiAlias};
    let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
    let cube = Cube::for_image(512, k.fy);
    let p0 = canonical_pose(&k, Vector2::new(query[0], query[1]));
    let axis = Vector3::new(0.3, 1.0, 0.2).normalize();
    let poses: Vec<Pose> = (0..n)
        .map(|i| {
            let s = i as f64;
            let w = axis * (spin_deg.to_radians() * s)
                + Vector3::new(0.0, 0.0, 0.15 * math::sin(s / 9.0));
            let dt = Vector3::new(
                0.03 * math::sin(s / 11.0),
                0.02 * math::sin(s / 7.0),
                0.1 * math::sin(s / 30.0),
            );
            Pose::new(so3_exp(&w) * p0.r, p0.t + dt)
        })
        .collect();
    let frames = poses
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let img = render(&cube, p, &k, AntiAlias::Supersample(2));
            if degrade {
                chroma_420_round_trip(&add_gaussian_noise(
                    &gaussian_blur(&img, 1.0),
                    3.0,
                    seed + i as u64,
                ))
            } else {
                img
            }
        })
        .collect();
    Synthetic {
        intrinsics: k,
        cube,
        query,
        poses,
        frames,
    }
}

/// Other decoders' YUV → RGB conversions, to perturb the pixels as another
/// decoder would (BT.601 limited, floating point): `kernel` one of `nearest`,
/// `bilinear`, `bicubic` (Catmull-Rom), `lanczos`; chroma sited at block
/// centres (`centre`) or co-sited with even columns (left).
pub fn convert_kernel(
    y: &[u8],
    u: &[u8],
    v: &[u8],
    w: usize,
    h: usize,
    kernel: &str,
    centre: bool,
) -> RgbImage {
    let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
    let kf = |x: f64| -> f64 {
        let a = x.abs();
        match kernel {
            "nearest" => {
                if a < 0.5 || (a == 0.5 && x > 0.0) {
                    1.0
                } else {
                    0.0
                }
            }
            "bilinear" => (1.0 - a).max(0.0),
            "bicubic" => {
                // Catmull-Rom.
                if a < 1.0 {
                    1.5 * a * a * a - 2.5 * a * a + 1.0
                } else if a < 2.0 {
                    -0.5 * a * a * a + 2.5 * a * a - 4.0 * a + 2.0
                } else {
                    0.0
                }
            }
            "lanczos" => {
                if a < 1e-9 {
                    1.0
                } else if a < 3.0 {
                    let p = std::f64::consts::PI * a;
                    3.0 * math::sin(p) * math::sin(p / 3.0) / (p * p)
                } else {
                    0.0
                }
            }
            _ => panic!(),
        }
    };
    // Taps per output phase: (first chroma index offset, weights). Chroma x of
    // luma column px is px / 2, chroma y of luma row py is py / 2 - 0.25.
    let taps = |pos: f64| -> (i64, Vec<f64>) {
        let base = pos.floor() as i64;
        let ws: Vec<f64> = (base - 3..=base + 4).map(|i| kf(pos - i as f64)).collect();
        let s: f64 = ws.iter().sum();
        (base - 3, ws.iter().map(|w| w / s).collect())
    };
    let hoff = if centre { 0.5 } else { 0.0 };
    let tx: Vec<(i64, Vec<f64>)> = (0..w).map(|x| taps((x as f64 - hoff) / 2.0)).collect();
    let ty: Vec<(i64, Vec<f64>)> = (0..h).map(|y| taps(y as f64 / 2.0 - 0.25)).collect();
    let sample = |plane: &[u8], xx: usize, yy: usize| -> f64 {
        let (x0, wx) = &tx[xx];
        let (y0, wy) = &ty[yy];
        let mut s = 0.0;
        for (dj, wyv) in wy.iter().enumerate() {
            if *wyv == 0.0 {
                continue;
            }
            let jj = (y0 + dj as i64).clamp(0, ch as i64 - 1) as usize;
            for (di, wxv) in wx.iter().enumerate() {
                if *wxv == 0.0 {
                    continue;
                }
                let ii = (x0 + di as i64).clamp(0, cw as i64 - 1) as usize;
                s += wxv * wyv * f64::from(plane[jj * cw + ii]);
            }
        }
        s
    };
    let mut out = RgbImage::new(w as u32, h as u32);
    for yy in 0..h {
        for xx in 0..w {
            let l = (f64::from(y[yy * w + xx]) - 16.0) * 255.0 / 219.0;
            let cb = (sample(u, xx, yy) - 128.0) * 255.0 / 224.0;
            let cr = (sample(v, xx, yy) - 128.0) * 255.0 / 224.0;
            let r = l + 1.402 * cr;
            let g = l - 0.344136 * cb - 0.714136 * cr;
            let b = l + 1.772 * cb;
            let i = (yy * w + xx) * 3;
            out.data[i] = r.round().clamp(0.0, 255.0) as u8;
            out.data[i + 1] = g.round().clamp(0.0, 255.0) as u8;
            out.data[i + 2] = b.round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

/// A tracker of `case` from its true query with every one of `frames`
/// pushed, not yet finished (so its detector can still be asked).
pub fn pushed(
    case: &Case,
    frames: &[RgbImage],
    opts: proxypose_solver::track::TrackerOptions,
) -> proxypose_solver::track::Tracker {
    let mut t =
        proxypose_solver::track::Tracker::new(case.intrinsics, case.cube, Some(case.query), opts)
            .unwrap();
    for f in frames {
        t.push(&f.as_frame()).unwrap();
    }
    t
}

/// The sample cases whose name starts with `prefix`, each with its decoded
/// frames and a tracker of all of them as [`pushed`] makes it: the developer
/// diagnostics' loop.
pub fn pushed_cases(
    prefix: &str,
    opts: proxypose_solver::track::TrackerOptions,
) -> impl Iterator<Item = (Case, Vec<RgbImage>, proxypose_solver::track::Tracker)> + '_ {
    load_cases()
        .into_iter()
        .filter(move |c| c.name.starts_with(prefix))
        .map(move |c| {
            let frames = decode(&c.video, c.intrinsics.width, c.intrinsics.height);
            let t = pushed(&c, &frames, opts);
            (c, frames, t)
        })
}

/// Tracks `frames` of `case` from its true query and scores the track against
/// its ground truth: what the sample tests, the decoding test and
/// `decode_compare` all measure.
pub fn track_and_score(
    case: &Case,
    frames: &[RgbImage],
    opts: proxypose_solver::track::TrackerOptions,
) -> (
    proxypose_solver::TrackResult,
    proxypose_solver::metrics::Metrics,
) {
    use proxypose_solver::metrics::{evaluate, EvalOptions};
    let r = pushed(case, frames, opts).finish().unwrap();
    let m = evaluate(
        &r.poses(),
        &case.poses,
        &case.intrinsics,
        &EvalOptions::default(),
    )
    .unwrap();
    (r, m)
}

/// Indices of the frames more than `deg` off that are not flagged suspect.
pub fn unflagged_beyond(
    r: &proxypose_solver::TrackResult,
    m: &proxypose_solver::metrics::Metrics,
    deg: f64,
) -> Vec<usize> {
    m.per_frame
        .iter()
        .zip(&r.frames)
        .filter(|(e, f)| e.rot_deg.unwrap_or(0.0) > deg && !f.suspect)
        .map(|(_, f)| f.index)
        .collect()
}
