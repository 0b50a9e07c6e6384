//! `proxypose chain` end to end (issue #13): window proxies of a long
//! synthetic trajectory rendered as the chained generation makes them
//! (`support/windows.rs`), chained by the binary and scored against the whole truth; a
//! windows manifest; and the bad inputs, each one error naming the file with
//! nothing written.

use std::path::Path;
use std::process::{Command, Output};

use proxypose::video::open_video;
use proxypose_solver::metrics::{evaluate, EvalOptions};
use proxypose_solver::TrackFile;

#[path = "support/windows.rs"]
mod support;
use support::{camera, truth, windows, write_black, write_window, SIZE};

const BIN: &str = env!("CARGO_BIN_EXE_proxypose");

fn s(p: &Path) -> &str {
    p.to_str().expect("test paths are UTF-8")
}

fn proxypose(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .output()
        .expect("running the proxypose binary")
}

fn ok(args: &[&str]) -> String {
    let out = proxypose(args);
    assert!(
        out.status.success(),
        "proxypose {args:?} failed ({:?}):\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Exit code 1, one error line naming `file` and containing `needle`.
fn fails(args: &[&str], file: &str, needle: &str) {
    let out = proxypose(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "proxypose {args:?}: {err}");
    assert_eq!(err.lines().count(), 1, "not one line: {err:?}");
    assert!(err.starts_with("proxypose: error: "), "{err}");
    assert!(err.contains(file), "error does not name {file}: {err}");
    assert!(err.contains(needle), "error lacks {needle:?}: {err}");
}

fn load(p: &Path) -> TrackFile {
    let tf: TrackFile = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    tf.validate().unwrap();
    tf
}

#[test]
fn window_proxies_chain_into_one_track_of_the_whole_video() {
    let dir = tempfile::tempdir().unwrap();
    let gt = truth(120);
    let ws = windows(dir.path(), &gt);
    assert_eq!(ws.len(), 3);
    let (out, csv, tum, vis) = (
        dir.path().join("t.json"),
        dir.path().join("t.csv"),
        dir.path().join("t.tum"),
        dir.path().join("o.mp4"),
    );
    let mut args = vec!["chain"];
    args.extend(ws.iter().map(|p| s(p)));
    args.extend(["--out", s(&out), "--csv", s(&csv), "--tum", s(&tum)]);
    args.extend(["--vis", s(&vis)]);
    let stdout = ok(&args);
    assert!(stdout.contains("3 windows, 120 frames"), "{stdout}");
    let tf = load(&out);
    assert_eq!(tf.frames.len(), 120);
    let chain = tf.chain.as_ref().unwrap();
    assert_eq!(chain.windows.len(), 3);
    assert_eq!(chain.windows[2].frames, [96, 119]);
    assert!(tf.frames[48].overlap && tf.frames[96].overlap);
    assert_eq!(tf.frames[49].window, Some(1));
    let m = evaluate(&tf.poses(), &gt, &camera(SIZE), &EvalOptions::default()).unwrap();
    println!(
        "chained 3 windows: ARE {:.3} deg, max {:.3} deg, ATE {:.2} mm",
        m.are_deg, m.max_rot_err_deg, m.ate_mm
    );
    // (At 256 px a window alone ends about 1.3° off: the chain adds little.)
    assert!(
        m.are_deg < 1.5 && m.max_rot_err_deg < 3.0,
        "ARE {} max {}",
        m.are_deg,
        m.max_rot_err_deg
    );
    // Depth at the end: the windows' scales compose (truth 1.476).
    assert!(m.ate_mm < 15.0, "ATE {}", m.ate_mm);
    assert_eq!(std::fs::read_to_string(&csv).unwrap().lines().count(), 121);
    assert_eq!(std::fs::read_to_string(&tum).unwrap().lines().count(), 121);
    let mut v = open_video(&vis).unwrap();
    let mut n = 0;
    while v.next_frame().unwrap().is_some() {
        n += 1;
    }
    assert_eq!(n, 120);
    // Without the pass: the composed poses, a little noisier but the same
    // track.
    let raw = dir.path().join("raw.json");
    let mut args = vec!["chain"];
    args.extend(ws.iter().map(|p| s(p)));
    args.extend(["--out", s(&raw), "--no-smooth"]);
    ok(&args);
    let r = load(&raw);
    assert!(!r.smoothed && tf.smoothed);
    let mr = evaluate(&r.poses(), &gt, &camera(SIZE), &EvalOptions::default()).unwrap();
    assert!(mr.are_deg < 2.0, "ARE {}", mr.are_deg);
}

#[test]
fn bad_windows_are_one_error_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let gt = truth(60);
    let w0 = dir.path().join("w0.mp4");
    write_window(&w0, &gt, [0, 48], SIZE);
    let out = dir.path().join("t.json");
    // Windows of different sizes.
    let big = dir.path().join("big.mp4");
    write_window(&big, &gt, [48, 59], 320);
    fails(
        &["chain", s(&w0), s(&big), "--out", s(&out)],
        "big.mp4",
        "320x320",
    );
    // A window whose first frame shows no cube.
    let black = dir.path().join("black.mp4");
    write_black(&black, 5);
    fails(
        &["chain", s(&w0), s(&black), "--out", s(&out)],
        "black.mp4",
        "no cube face in frame 1",
    );
    // A manifest naming a missing file, and one that is not a manifest.
    let manifest = dir.path().join("windows.json");
    std::fs::write(
        &manifest,
        serde_json::json!({
            "format": "proxypose.windows/1",
            "source_frames": 60,
            "window_frames": 49,
            "source_camera": {"fx": 309.0, "fy": 309.0, "cx": 127.5, "cy": 127.5, "width": 256, "height": 256},
            "windows": [
                {"index": 0, "frames": [0, 48], "proxy": "w0.mp4", "query": [140.0, 120.0],
                 "proxy_query": [140.0, 120.0],
                 "crop": {"x0": 0, "y0": 0, "width": 256, "height": 256, "out_width": 256, "out_height": 256},
                 "camera": {"fx": 309.0, "fy": 309.0, "cx": 127.5, "cy": 127.5, "width": 256, "height": 256}},
                {"index": 1, "frames": [48, 59], "proxy": "gone.mp4", "query": [150.0, 120.0],
                 "proxy_query": [150.0, 120.0],
                 "crop": {"x0": 0, "y0": 0, "width": 256, "height": 256, "out_width": 256, "out_height": 256},
                 "camera": {"fx": 309.0, "fy": 309.0, "cx": 127.5, "cy": 127.5, "width": 256, "height": 256}}
            ]
        })
        .to_string(),
    )
    .unwrap();
    fails(
        &["chain", "--windows", s(&manifest), "--out", s(&out)],
        "windows.json",
        "gone.mp4",
    );
    let junk = dir.path().join("junk.json");
    std::fs::write(&junk, "{}").unwrap();
    fails(
        &["chain", "--windows", s(&junk), "--out", s(&out)],
        "junk.json",
        "proxypose.windows/1",
    );
    fails(
        &["chain", s(&w0), "nope.mp4", "--out", s(&out)],
        "nope.mp4",
        "no such",
    );
    assert!(!out.exists());
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        left.iter().all(|n| [
            "w0.mp4",
            "big.mp4",
            "black.mp4",
            "windows.json",
            "junk.json"
        ]
        .contains(&n.as_str())),
        "{left:?}"
    );
}
