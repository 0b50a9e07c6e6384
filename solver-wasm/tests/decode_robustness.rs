//! No flip survives a change of decoder: every sample video (`../shared/data`
//! `cases`, `cases-hard`, `cases-page`) is decoded to its yuv420p planes and
//! turned into RGB by the solver's conversion and by five other decoders'
//! conversions (other chroma filters and sitings, and σ = 0.5 noise), which
//! move the pixels next to face edges by as much as two real decoders differ
//! (the page's old canvas path among them: `cases-page/*/frames-page`).
//! On every one the track must keep every frame within 10° of the truth (a
//! flip, a wrong face assignment or a lost track is tens of degrees), and
//! every frame beyond 5° must be flagged suspect.
//!
//! Measured (`ALL=1 cargo run --release -p proxypose-solver --example
//! decode_compare`): worst frame over all 16 videos and 9 decodings 6.03°
//! (diffusion-141's single-face tail, flagged); before the motion cost of
//! `SolveOptions::prior_rot_sigma_deg`, dropout-54 with a bicubic chroma
//! filter flipped to 177° from frame 32 on.

mod common;
mod synth_seq;

use std::path::{Path, PathBuf};
use std::process::Command;

use proxypose_solver::track::TrackerOptions;
use proxypose_solver::{RgbImage, Yuv420Ref, YuvColour};

fn case_dirs() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    let mut dirs = Vec::new();
    for sub in ["cases", "cases-hard", "cases-page"] {
        let Ok(rd) = std::fs::read_dir(root.join(sub)) else {
            continue;
        };
        let mut v: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.join("gt.json").is_file() && p.join("video.mp4").is_file())
            .collect();
        v.sort();
        dirs.extend(v);
    }
    dirs
}

fn planes(path: &Path) -> Vec<u8> {
    let out = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(path)
        .args(["-f", "rawvideo", "-pix_fmt", "yuv420p", "-"])
        .output()
        .expect("ffmpeg must be installed to decode the sample cases");
    assert!(out.status.success(), "ffmpeg failed on {}", path.display());
    out.stdout
}

/// The decodings of one video's yuv420p planes (`yuv`, frames back to back):
/// (name, frames).
fn decodings(case: &common::Case, yuv: &[u8]) -> Vec<(String, Vec<RgbImage>)> {
    let (w, h) = (
        case.intrinsics.width as usize,
        case.intrinsics.height as usize,
    );
    let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
    let n = w * h + 2 * cw * ch;
    let solver = |c: &[u8]| {
        Yuv420Ref::packed(w as u32, h as u32, c, YuvColour::default())
            .unwrap()
            .to_rgb()
    };
    let mut out = vec![
        (
            "solver".to_string(),
            yuv.chunks_exact(n).map(solver).collect(),
        ),
        (
            "solver+noise".to_string(),
            yuv.chunks_exact(n)
                .enumerate()
                .map(|(i, c)| {
                    proxypose_solver::synth::add_gaussian_noise(&solver(c), 0.5, 1000 + i as u64)
                })
                .collect(),
        ),
    ];
    for (kernel, centre) in [
        ("bilinear", false),
        ("nearest", true),
        ("bilinear", true),
        ("bicubic", true),
    ] {
        let frames = yuv
            .chunks_exact(n)
            .map(|c| {
                let (y, rest) = c.split_at(w * h);
                let (u, v) = rest.split_at(cw * ch);
                common::convert_kernel(y, u, v, w, h, kernel, centre)
            })
            .collect();
        let siting = if centre { "centre" } else { "left" };
        out.push((format!("{kernel}/{siting}"), frames));
    }
    out
}

/// (worst frame error, frames beyond 5° not flagged) of one decoding.
fn score(case: &common::Case, frames: &[RgbImage]) -> (f64, Vec<usize>) {
    let (r, m) = common::track_and_score(case, frames, TrackerOptions::default());
    let unflagged = common::unflagged_beyond(&r, &m, 5.0);
    (m.max_rot_err_deg, unflagged)
}

/// The synthetic sequences whose last frames show one face, or one face and
/// slivers (`synthetic_report`'s seed 1: #52 fast, #53 dropout, #34 and #13
/// far, #63 clean), stored as yuv420p and decoded the six ways: the same rule
/// as for the sample videos, and it needs nothing beside the project.
#[test]
fn no_decoder_makes_a_synthetic_single_face_tail_flip() {
    let failures: Vec<String> = std::thread::scope(|s| {
        let hs = [[52usize, 53, 63], [34, 13, 27]].map(|part| {
            s.spawn(move || {
                let mut bad = Vec::new();
                for i in part {
                    let (kind, seed) = synth_seq::spec(1, i);
                    let q = synth_seq::generate(kind, seed);
                    let case = common::Case {
                        name: format!("#{i}"),
                        intrinsics: q.intrinsics,
                        query: q.query,
                        cube: q.cube,
                        poses: q.truth.clone(),
                        dropped: q.dropped.clone(),
                        video: PathBuf::new(),
                    };
                    let yuv: Vec<u8> = q
                        .frames
                        .iter()
                        .flat_map(proxypose_solver::synth::rgb_to_i420)
                        .collect();
                    for (name, frames) in decodings(&case, &yuv) {
                        let (worst, unflagged) = score(&case, &frames);
                        eprintln!("{:6} {name:16} worst {worst:6.2} deg", case.name);
                        if worst >= 10.0 || !unflagged.is_empty() {
                            bad.push(format!(
                                "{} decoded {name}: worst frame {worst:.2} deg, frames beyond 5 deg unflagged {unflagged:?}",
                                case.name
                            ));
                        }
                    }
                }
                bad
            })
        });
        hs.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn no_decoder_makes_a_track_flip() {
    let dirs = case_dirs();
    if dirs.is_empty() {
        eprintln!("skipped: no sample cases beside the project (../shared/data)");
        return;
    }
    // Two threads: the float conversions and 6 × 16 tracks are ~2 min on one core.
    let failures: Vec<String> = std::thread::scope(|s| {
        let (a, b) = dirs.split_at(dirs.len() / 2);
        let hs = [a, b].map(|part| {
            s.spawn(move || {
                let mut bad = Vec::new();
                for dir in part {
                    let case = common::load_case(dir);
                    let mut runs = decodings(&case, &planes(&case.video));
                    let page = dir.join("frames-page");
                    if page.is_dir() {
                        let frames: Vec<RgbImage> = (0..)
                            .map(|i| page.join(format!("{i:03}.png")))
                            .take_while(|p| p.is_file())
                            .flat_map(|p| common::decode(&p, case.intrinsics.width, case.intrinsics.height))
                            .collect();
                        runs.push(("page canvas".into(), frames));
                    }
                    for (name, frames) in &runs {
                        let (worst, unflagged) = score(&case, frames);
                        eprintln!("{:14} {name:16} worst {worst:6.2} deg", case.name);
                        if worst >= 10.0 || !unflagged.is_empty() {
                            bad.push(format!(
                                "{} decoded {name}: worst frame {worst:.2} deg, frames beyond 5 deg unflagged {unflagged:?}",
                                case.name
                            ));
                        }
                    }
                }
                bad
            })
        });
        hs.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    assert!(failures.is_empty(), "{failures:#?}");
}
