//! `proxypose generate --steps 0 --save-inputs DIR`: what the model is given,
//! checked against an independent computation of the released pipeline's
//! rules (docs/generation.md, Fidelity) on synthetic sources of real-world
//! sizes, with queries near each edge and in the centre.
//!
//! The model folder is the tiny one with its manifest rescaled to 512 × 512
//! (no graph runs with `--steps 0`, so the graphs' own sizes do not matter):
//! the crops are then resized as the released model's are. Sources are PNG
//! folders, so the test knows every source pixel exactly.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_proxypose");
const SIDE: u32 = 512;

/// The checked-in fixtures folder.
fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

fn s(p: &Path) -> &str {
    p.to_str().expect("test paths are UTF-8")
}

fn proxypose(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        // --steps 0 needs no ONNX Runtime: make sure none is found.
        .env("ORT_DYLIB_PATH", "/nonexistent/libonnxruntime.so")
        .output()
        .expect("running the proxypose binary")
}

fn fails(args: &[&str], needles: &[&str]) {
    let out = proxypose(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "proxypose {args:?}: {err}");
    assert_eq!(err.lines().count(), 1, "not one line: {err:?}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "error lacks {n:?}: {err}");
    }
}

/// The tiny model folder with a manifest that says 512 × 512 (latents
/// 64 × 64): the graphs are linked, not copied.
fn models_512(dir: &Path) -> PathBuf {
    let to = dir.join("models512");
    std::fs::create_dir_all(&to).unwrap();
    for e in std::fs::read_dir(fixtures().join("tiny")).unwrap() {
        let e = e.unwrap();
        if e.file_name() != "manifest.json" {
            std::os::unix::fs::symlink(e.path(), to.join(e.file_name())).unwrap();
        }
    }
    let text = std::fs::read_to_string(fixtures().join("tiny/manifest.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["video"]["width"] = SIDE.into();
    v["video"]["height"] = SIDE.into();
    v["latent"]["width"] = (SIDE / 8).into();
    v["latent"]["height"] = (SIDE / 8).into();
    fn rescale(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => {
                for (k, x) in m.iter_mut() {
                    if k == "shape" {
                        if let Some(a) = x.as_array_mut().filter(|a| a.len() == 5) {
                            for d in &mut a[3..] {
                                *d = match d.as_u64() {
                                    Some(64) => 512.into(),
                                    Some(8) => 64.into(),
                                    _ => d.clone(),
                                };
                            }
                        }
                    } else {
                        rescale(x);
                    }
                }
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(rescale),
            _ => {}
        }
    }
    rescale(&mut v["graphs"]);
    std::fs::write(to.join("manifest.json"), v.to_string()).unwrap();
    to
}

/// Source pixel (x, y, channel) of frame `f`: detail at every scale, so
/// that area averaging or a shifted sample grid would show.
fn pixel(x: u32, y: u32, c: u32, f: u32) -> u8 {
    let base = (x * 3 + y * 5 + c * 70 + f * 9) % 256;
    let fine = ((x ^ y) & 1) * 60;
    let blob = if (x / 37 + y / 23).is_multiple_of(2) {
        40
    } else {
        0
    };
    ((base + fine + blob) % 256) as u8
}

fn source(dir: &Path, name: &str, w: u32, h: u32, frames: u32) -> PathBuf {
    let path = dir.join(name);
    std::fs::create_dir_all(&path).unwrap();
    for f in 0..frames {
        let img = image::RgbImage::from_fn(w, h, |x, y| {
            image::Rgb([pixel(x, y, 0, f), pixel(x, y, 1, f), pixel(x, y, 2, f)])
        });
        img.save(path.join(format!("{f:03}.png"))).unwrap();
    }
    path
}

/// The released crop: `side = min(W, H)`, `x1 = int(clip(u − side // 2, 0,
/// W − side))`, likewise y.
fn released_crop(w: u32, h: u32, u: f64, v: f64) -> [u32; 4] {
    let side = w.min(h);
    let start =
        |q: f64, len: u32| (q - f64::from(side / 2)).clamp(0.0, f64::from(len - side)) as u32;
    let (x1, y1) = (start(u, w), start(v, h));
    [x1, y1, x1 + side, y1 + side]
}

/// A bilinear resize with half-pixel centres in floating point, edge pixels
/// repeated, no averaging (what OpenCV's INTER_LINEAR computes, without its
/// fixed-point weights), of channel `c` of frame `f` inside `crop`.
fn bilinear(crop: [u32; 4], f: u32, c: u32, ox: u32, oy: u32) -> f64 {
    let side = f64::from(crop[2] - crop[0]);
    let scale = side / f64::from(SIDE);
    let at = |d: u32| {
        let p = ((f64::from(d) + 0.5) * scale - 0.5).max(0.0);
        let i = p.floor().min(side - 1.0);
        (i as u32, if i >= side - 1.0 { 0.0 } else { p - i })
    };
    let ((x0, fx), (y0, fy)) = (at(ox), at(oy));
    let last = crop[2] - crop[0] - 1;
    let src = |x: u32, y: u32| f64::from(pixel(crop[0] + x.min(last), crop[1] + y.min(last), c, f));
    let top = src(x0, y0) * (1.0 - fx) + src(x0 + 1, y0) * fx;
    let bottom = src(x0, y0 + 1) * (1.0 - fx) + src(x0 + 1, y0 + 1) * fx;
    top * (1.0 - fy) + bottom * fy
}

fn prepare(video: &Path, q: &str, models: &Path, out: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        "generate",
        s(video),
        "--query",
        q,
        "--models",
        s(models),
        "--steps",
        "0",
        "--save-inputs",
        s(out),
    ];
    args.extend_from_slice(extra);
    let o = proxypose(&args);
    assert!(
        o.status.success(),
        "proxypose {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap()
}

#[test]
fn saved_inputs_follow_the_released_rules() {
    let dir = tempfile::tempdir().unwrap();
    let models = models_512(dir.path());
    let f = 0.5 * f64::from(SIDE) / 22.5f64.to_radians().tan();
    for (w, h) in [(1920u32, 1080u32), (1280, 720), (720, 1280), (480, 480)] {
        let video = source(dir.path(), &format!("src{w}x{h}"), w, h, 2);
        let (wf, hf) = (f64::from(w), f64::from(h));
        let queries = [
            (wf / 2.0, hf / 2.0),
            (wf / 2.0 + 0.7, hf / 2.0 - 0.3),
            (3.0, hf / 2.0),
            (wf - 2.0, hf / 3.0),
            (wf / 3.0, 1.0),
            (2.0 * wf / 3.0, hf - 1.0),
        ];
        for (i, &(u, v)) in queries.iter().enumerate() {
            let out = dir.path().join(format!("in{w}x{h}_{i}"));
            let q = format!("{u},{v}");
            prepare(&video, &q, &models, &out, &["--pad-short"]);
            let cam: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(out.join("camera.json")).unwrap())
                    .unwrap();
            let want = released_crop(w, h, u, v);
            let got: Vec<u32> = cam["crop_box"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_u64().unwrap() as u32)
                .collect();
            assert_eq!(got, want, "{w}x{h} query {q}");
            // Query: int((u − x1) · s), truncated.
            let sc = f64::from(SIDE) / f64::from(want[2] - want[0]);
            let wq = [
                ((u - f64::from(want[0])) * sc).trunc(),
                ((v - f64::from(want[1])) * sc).trunc(),
            ];
            let gq = [
                cam["query"][0].as_f64().unwrap(),
                cam["query"][1].as_f64().unwrap(),
            ];
            assert_eq!(gq, wq, "{w}x{h} query {q}");
            // Intrinsics: 45° on the crop, principal point at its centre.
            let k = &cam["intrinsics"];
            for (name, want) in [
                ("fx", f),
                ("fy", f),
                ("cx", 256.0),
                ("cy", 256.0),
                ("width", 512.0),
                ("height", 512.0),
            ] {
                let g = k[name].as_f64().unwrap();
                assert!((g - want).abs() < 1e-9, "{w}x{h} {q}: {name} {g} vs {want}");
            }
            // Pixels: the frames read, against the float bilinear resize.
            let clip: Vec<_> = std::fs::read_dir(out.join("clip"))
                .unwrap()
                .map(|e| e.unwrap().file_name().into_string().unwrap())
                .collect();
            assert_eq!(clip.len(), 2, "{clip:?}");
            for fr in 0..2u32 {
                let img = image::open(out.join(format!("clip/{fr:03}.png")))
                    .unwrap()
                    .to_rgb8();
                assert_eq!(img.dimensions(), (SIDE, SIDE));
                let (mut sum, mut worst) = (0.0, 0f64);
                for (x, y, p) in img.enumerate_pixels() {
                    for c in 0..3 {
                        let d = (f64::from(p[c as usize]) - bilinear(want, fr, c, x, y)).abs();
                        sum += d;
                        worst = worst.max(d);
                    }
                }
                let mean = sum / f64::from(3 * SIDE * SIDE);
                assert!(
                    mean <= 0.5 && worst <= 1.0,
                    "{w}x{h} {q} frame {fr}: mean {mean}, max {worst}"
                );
            }
            // The first proxy frame: the cube's corner is on the query.
            let first = image::open(out.join("first_proxy_frame.png"))
                .unwrap()
                .to_rgb8();
            assert_eq!(first.dimensions(), (SIDE, SIDE));
            let p = first.get_pixel(wq[0] as u32, wq[1] as u32);
            assert!(
                p.0.iter().any(|&c| c > 40),
                "{w}x{h} {q}: {p:?} at the query"
            );
        }
    }
}

#[test]
fn a_short_clip_is_refused_naming_the_length() {
    let dir = tempfile::tempdir().unwrap();
    let models = fixtures().join("tiny");
    let video = source(dir.path(), "v", 80, 60, 49);
    let out = dir.path().join("in");
    let stdout = prepare(&video, "40,30", &models, &out, &[]);
    assert!(
        stdout.contains("prepared the inputs of 49 frames"),
        "{stdout}"
    );
    assert_eq!(std::fs::read_dir(out.join("clip")).unwrap().count(), 49);
    // From --start 1 only 48 are left: refused, naming 49; nothing written.
    let out2 = dir.path().join("in2");
    let args = [
        "generate",
        s(&video),
        "--query",
        "40,30",
        "--models",
        s(&models),
        "--steps",
        "0",
        "--save-inputs",
        s(&out2),
        "--start",
        "1",
    ];
    fails(
        &args,
        &["48 frames from --start 1", "needs 49", "--pad-short"],
    );
    assert!(!out2.exists());
    // A second run replaces a previous run's inputs; another folder is kept.
    prepare(&video, "10,10", &models, &out, &[]);
    let cam = std::fs::read_to_string(out.join("camera.json")).unwrap();
    assert!(cam.contains("\"crop_box\""), "{cam}");
    let other = dir.path().join("other");
    std::fs::create_dir(&other).unwrap();
    std::fs::write(other.join("notes.txt"), "mine").unwrap();
    let mut args = args.to_vec();
    args[9] = s(&other);
    args.truncate(10);
    fails(&args, &["other", "notes.txt", "refusing"]);
    assert!(other.join("notes.txt").is_file());
    // --steps 0 without --save-inputs, or with --out: usage errors.
    let mut a = args.clone();
    a.truncate(8);
    fails(&a, &["--save-inputs"]);
    let mut a = args.clone();
    a[9] = s(&out);
    a.extend(["--out", "p.mp4"]);
    fails(&a, &["--steps 0", "--out"]);
}

/// `--points`: the released annotator's file, one set of inputs per point
/// with its own crop; a broken file is one error and nothing is written.
#[test]
fn a_points_file_gives_one_input_folder_per_point() {
    let dir = tempfile::tempdir().unwrap();
    let models = fixtures().join("tiny");
    let video = source(dir.path(), "v", 160, 90, 51);
    let points = dir.path().join("points.json");
    std::fs::write(
        &points,
        r#"{"video_path": "/elsewhere/v.mp4", "frame_index": 2,
            "groups": {"group_0": [[20, 30], [150.5, 80]], "group_1": [[80, 45]]}}"#,
    )
    .unwrap();
    let out = dir.path().join("inputs");
    let run = |pts: &Path, out: &Path| {
        vec![
            "generate".to_string(),
            s(&video).to_string(),
            "--points".to_string(),
            s(pts).to_string(),
            "--models".to_string(),
            s(&models).to_string(),
            "--steps".to_string(),
            "0".to_string(),
            "--save-inputs".to_string(),
            s(out).to_string(),
        ]
    };
    let args = run(&points, &out);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = proxypose(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8(o.stdout).unwrap();
    assert!(stdout.contains("point 3/3 group_1-0 (80, 45)"), "{stdout}");
    for (name, (u, v)) in [
        ("group_0-0", (20.0, 30.0)),
        ("group_0-1", (150.5, 80.0)),
        ("group_1-0", (80.0, 45.0)),
    ] {
        let cam: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join(name).join("camera.json")).unwrap(),
        )
        .unwrap();
        let want = released_crop(160, 90, u, v);
        assert_eq!(cam["crop_box"], serde_json::json!(want), "{name}");
        assert_eq!(cam["frames"], 49, "{name}: frames 2..51");
    }
    // Again: every point is done, so every point is skipped; --force redoes.
    let o = proxypose(&args);
    let stdout = String::from_utf8(o.stdout).unwrap();
    assert_eq!(
        stdout.matches("skipped: its outputs exist").count(),
        3,
        "{stdout}"
    );
    let mut forced = args.clone();
    forced.push("--force");
    let stdout = String::from_utf8(proxypose(&forced).stdout).unwrap();
    assert!(!stdout.contains("skipped"), "{stdout}");
    assert!(
        stdout.contains("prepared the inputs of 49 frames"),
        "{stdout}"
    );
    // Broken files: one error naming the file, nothing written.
    for (text, needle) in [
        (r#"{"frame_index": 0, "groups": {}}"#, "no groups"),
        (
            r#"{"groups": {"g": [[10, 10], [160, 10]]}}"#,
            "point 1 (160, 10) is outside the 160x90 video",
        ),
        (
            r#"{"frame_index": 51, "groups": {"g": [[10, 10]]}}"#,
            "frame_index 51: the video",
        ),
    ] {
        let bad = dir.path().join("bad.json");
        std::fs::write(&bad, text).unwrap();
        let out = dir.path().join("never");
        let args = run(&bad, &out);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        fails(&args, &["bad.json", needle]);
        assert!(!out.exists(), "{text}");
    }
}
