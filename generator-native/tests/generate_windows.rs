//! `proxypose generate --frames N` beyond the model's length (issue #13) on
//! the tiny model folder: a 150-frame source runs four windows end to end
//! (the windows manifest, one proxy per window, the chained track in the
//! source camera).
//!
//! The tiny model's proxies are noise, with no cube: each window's track
//! then fails, as a window whose first frame shows no cube must (one error
//! naming its proxy), and everything done so far is kept. The test plays
//! the part of a model that draws the cube: after each failure it replaces
//! the failed window's proxy with a stand-in rendered from that window's
//! manifest entry (its proxy camera and query, the surface's true motion),
//! and runs the same command again, which resumes: windows whose proxies
//! exist are only tracked, the next one is generated from the track so far.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use nalgebra::{Vector2, Vector3};
use proxypose::video::{open_video, VideoWriter, WriterOptions};
use proxypose::windows::load_manifest;
use proxypose_solver::metrics::{evaluate, EvalOptions};
use proxypose_solver::pose::so3_exp;
use proxypose_solver::{
    canonical_pose, render, AntiAlias, Cube, Intrinsics, Pose, RgbImage, TrackFile,
};

use common::{fixtures, ort_lib};

const BIN: &str = env!("CARGO_BIN_EXE_proxypose");
const SIZE: u32 = 64;

fn s(p: &Path) -> &str {
    p.to_str().expect("test paths are UTF-8")
}

fn proxypose(args: &[&str], lib: &Path) -> Output {
    Command::new(BIN)
        .args(args)
        .env("ORT_DYLIB_PATH", lib)
        .output()
        .expect("running the proxypose binary")
}

/// A plain source video of `n` frames (its content does not matter: the
/// tiny model's proxies are noise and the stand-ins replace them).
fn source_video(path: &Path, n: usize) {
    let mut wr = VideoWriter::create(path, WriterOptions::default()).unwrap();
    for f in 0..n {
        let mut data = Vec::with_capacity((3 * SIZE * SIZE) as usize);
        for y in 0..SIZE {
            for x in 0..SIZE {
                data.extend_from_slice(&[(x * 4) as u8, (y * 4) as u8, (f % 200) as u8]);
            }
        }
        wr.write_frame(&RgbImage {
            width: SIZE,
            height: SIZE,
            data,
        })
        .unwrap();
    }
    wr.finish().unwrap();
}

/// The surface's true pose in frame `n`, from window 0's canonical pose
/// `t0`: a steady turn about its centre and a slow drift.
fn truth(t0: &Pose, n: usize) -> Pose {
    let s = n as f64;
    let w = Vector3::new(0.2, 1.0, 0.3).normalize() * (2f64.to_radians() * s);
    Pose::new(
        so3_exp(&w) * t0.r,
        t0.t + Vector3::new(0.0004, -0.0002, 0.002) * s,
    )
}

/// The stand-in proxy of a window: its cube starts at the canonical pose of
/// its query in its proxy camera, attached rigidly to the surface at the
/// point under the query (at the true centre's depth), at unit depth.
fn stand_in(path: &Path, k: &Intrinsics, q: [f64; 2], t0: &Pose, [first, last]: [usize; 2]) {
    let cube = Cube::for_image(k.height, k.fy);
    let c0 = canonical_pose(k, Vector2::new(q[0], q[1]));
    let ts = truth(t0, first);
    let z = ts.t.z;
    let x = c0.t * z;
    let mut wr = VideoWriter::create(
        path,
        WriterOptions {
            quality: proxypose::video::Quality::Crf(0),
            ..WriterOptions::default()
        },
    )
    .unwrap();
    for n in first..=last {
        let tn = truth(t0, n);
        let rel = tn.r * ts.r.transpose();
        let p = if n == first {
            c0
        } else {
            Pose::new(rel * c0.r, (tn.t + rel * (x - ts.t)) / z)
        };
        wr.write_frame(&render(&cube, &p, k, AntiAlias::Supersample(2)))
            .unwrap();
    }
    wr.finish().unwrap();
}

#[test]
fn a_150_frame_source_runs_four_windows_end_to_end() {
    let Some(lib) = ort_lib() else { return };
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("v.mp4");
    source_video(&video, 150);
    let out = dir.path().join("windows");
    let track = dir.path().join("t.json");
    let models: PathBuf = fixtures().join("tiny");
    let args = [
        "generate",
        s(&video),
        "--query",
        "30,34",
        "--models",
        s(&models),
        "--frames",
        "150",
        "--out",
        s(&out),
        "--track",
        s(&track),
        "--steps",
        "1",
        "--cfg",
        "1",
    ];
    let manifest = out.join("windows.json");
    let mut t0 = None;
    let mut runs = 0;
    loop {
        let o = proxypose(&args, &lib);
        runs += 1;
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        if o.status.success() {
            break;
        }
        // A window without a cube: one error naming its proxy; what was
        // done is kept and the chained track is not written.
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains("no cube face in frame 1"), "{err}");
        assert!(err.contains("resumes"), "{err}");
        assert!(!track.exists());
        let (m, files) = load_manifest(&manifest).unwrap();
        let w = m.windows.last().unwrap();
        assert!(err.contains(&format!("window-{:03}.mp4", w.index)), "{err}");
        assert_eq!(m.windows.len(), runs, "one window more a run");
        let k: Intrinsics = w.camera.into();
        let t0 = *t0.get_or_insert_with(|| {
            canonical_pose(&k, Vector2::new(w.proxy_query[0], w.proxy_query[1]))
        });
        // (Window 0's proxy camera is the source's: the crop is the whole
        // 64x64 frame.)
        stand_in(files.last().unwrap(), &k, w.proxy_query, &t0, w.frames);
        assert!(runs <= 4, "{err}");
    }
    assert_eq!(runs, 5, "four failures, one per window, then the track");
    let (m, files) = load_manifest(&manifest).unwrap();
    let frames: Vec<[usize; 2]> = m.windows.iter().map(|w| w.frames).collect();
    assert_eq!(frames, vec![[0, 48], [48, 96], [96, 144], [144, 149]]);
    assert_eq!(m.source_frames, 150);
    for f in &files {
        assert!(open_video(f).unwrap().next_frame().unwrap().is_some());
    }
    // Each later window's query is where the track so far put the surface
    // point: near the true centre's pixel.
    let t0 = t0.unwrap();
    let src: Intrinsics = m.source_camera.into();
    for w in &m.windows[1..] {
        let c = src.project(&truth(&t0, w.frames[0]).t);
        let d = (c - Vector2::new(w.query[0], w.query[1])).norm();
        assert!(d < 1.0, "window {}: query {:?} vs {c:?}", w.index, w.query);
    }
    let tf: TrackFile = serde_json::from_str(&std::fs::read_to_string(&track).unwrap()).unwrap();
    tf.validate().unwrap();
    assert_eq!(tf.frames.len(), 150);
    assert_eq!((tf.intrinsics.width, tf.intrinsics.height), (SIZE, SIZE));
    assert_eq!(tf.chain.as_ref().unwrap().windows.len(), 4);
    assert_eq!(tf.frames[100].window, Some(2));
    let gt: Vec<Pose> = (0..150).map(|n| truth(&t0, n)).collect();
    let e = evaluate(&tf.poses(), &gt, &src, &EvalOptions::default()).unwrap();
    println!(
        "chained 4 windows at 64 px: ARE {:.2} deg, max {:.2} deg, ATE {:.1} mm",
        e.are_deg, e.max_rot_err_deg, e.ate_mm
    );
    // A 10 px cube at 64 px is coarse (measured: about 3° through the first
    // two windows; window 2 loses a lone face's tilt for a while, flagged):
    // the first two windows hold, and every frame far off is flagged.
    let early = e.per_frame[..97].iter().filter_map(|f| f.rot_deg);
    let early_are = early.clone().sum::<f64>() / 97.0;
    assert!(early_are < 5.0, "ARE of frames 0-96 {early_are}");
    for (f, err) in tf.frames.iter().zip(&e.per_frame) {
        let r = err.rot_deg.unwrap();
        assert!(
            r < 10.0 || f.suspect,
            "frame {}: {r}° off, not flagged",
            f.index
        );
    }
    // Everything exists: the same command tracks the four proxies again and
    // generates nothing.
    let o = proxypose(&args, &lib);
    assert!(o.status.success());
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(stdout.matches("its proxy exists").count(), 4, "{stdout}");
    // `proxypose chain --windows` re-solves the same windows to the same
    // track, byte for byte: one implementation behind both commands.
    let again = dir.path().join("again.json");
    let o = proxypose(
        &["chain", "--windows", s(&manifest), "--out", s(&again)],
        &lib,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(&again).unwrap(),
        std::fs::read_to_string(&track).unwrap()
    );
    // The manifest gives the cameras: --fov-deg with it is refused.
    let o = proxypose(
        &[
            "chain",
            "--windows",
            s(&manifest),
            "--fov-deg",
            "50",
            "--out",
            s(&again),
        ],
        &lib,
    );
    assert_eq!(o.status.code(), Some(1));
}
