//! `proxypose generate` end to end on the tiny model folder
//! (`fixtures/tiny`, made by `export/export_wan.py --tiny`): a randomly
//! initialised Wan, so its proxies are noise, but every graph, shape and
//! step of the real pipeline runs. Also: the graphs through `ort` against
//! PyTorch's outputs saved by the exporter, broken folders, bad inputs, a
//! track mapped back to the source camera, and a points file's tracks and
//! bundle.
//!
//! Needs the ONNX Runtime library (see `common::ort_lib`); without it the
//! tests print a line and pass.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use nalgebra::{Vector2, Vector3};
use proxypose::generate::manifest::Manifest;
use proxypose::generate::npy::Npz;
use proxypose::generate::onnx::{Graph, Runtime, SessionOptions};
use proxypose::generate::run::{cameras, track_in_source, CameraChoice, PrincipalPoint};
use proxypose::video::{open_video, VideoWriter, WriterOptions};
use proxypose_solver::pose::so3_exp;
use proxypose_solver::{
    canonical_pose, render, AntiAlias, CropResize, Cube, Face, Pose, RgbImage, TrackFile, Tracker,
    TrackerOptions,
};

use common::{fixtures, ort_lib};

const BIN: &str = env!("CARGO_BIN_EXE_proxypose");

fn tiny() -> PathBuf {
    fixtures().join("tiny")
}

fn s(p: &Path) -> &str {
    p.to_str().expect("test paths are UTF-8")
}

/// `generate VIDEO --query Q --models MODELS --out OUT` and then `extra`.
fn generate_args<'a>(
    video: &'a Path,
    query: &'a str,
    models: &'a Path,
    out: &'a Path,
    extra: &[&'a str],
) -> Vec<&'a str> {
    let mut a = vec![
        "generate",
        s(video),
        "--query",
        query,
        "--models",
        s(models),
        "--out",
        s(out),
    ];
    a.extend_from_slice(extra);
    a
}

fn proxypose(args: &[&str], lib: &Path) -> Output {
    Command::new(BIN)
        .args(args)
        .env("ORT_DYLIB_PATH", lib)
        .output()
        .expect("running the proxypose binary")
}

fn ok(args: &[&str], lib: &Path) -> String {
    let out = proxypose(args, lib);
    assert!(
        out.status.success(),
        "proxypose {args:?} failed ({:?}):\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Requires exit code 1 with one error line containing every `needle`.
fn fails(args: &[&str], lib: &Path, needles: &[&str]) -> String {
    let out = proxypose(args, lib);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "proxypose {args:?}: {err}");
    assert_eq!(err.lines().count(), 1, "not one line: {err:?}");
    assert!(err.starts_with("proxypose: error: "), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "error lacks {n:?}: {err}");
    }
    err
}

/// A source video: a textured disc drifting over a gradient, `n` frames.
fn source_video(dir: &Path, name: &str, n: usize, w: u32, h: u32) -> PathBuf {
    let path = dir.join(name);
    let mut wr = VideoWriter::create(&path, WriterOptions::default()).unwrap();
    for f in 0..n {
        let (cx, cy) = (30.0 + 1.5 * f as f64, 40.0 + 0.5 * f as f64);
        let mut data = Vec::with_capacity((3 * w * h) as usize);
        for y in 0..h {
            for x in 0..w {
                let d = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt();
                let inside = d < 18.0;
                data.extend_from_slice(&[
                    if inside { 220 } else { (x * 2) as u8 },
                    if inside {
                        ((x + y) % 40 * 5) as u8
                    } else {
                        (y * 2) as u8
                    },
                    if inside { 40 } else { 90 },
                ]);
            }
        }
        wr.write_frame(&RgbImage {
            width: w,
            height: h,
            data,
        })
        .unwrap();
    }
    wr.finish().unwrap();
    path
}

fn frames_of(path: &Path) -> Vec<RgbImage> {
    let mut src = open_video(path).unwrap();
    let mut out = vec![];
    while let Some(f) = src.next_frame().unwrap() {
        out.push(f);
    }
    out
}

/// A copy of the tiny folder to break.
fn tiny_copy(dir: &Path) -> PathBuf {
    let to = dir.join("models");
    std::fs::create_dir_all(&to).unwrap();
    for e in std::fs::read_dir(tiny()).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
    to
}

fn edit_manifest(models: &Path, f: impl FnOnce(&mut serde_json::Value)) {
    let p = models.join("manifest.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

#[test]
fn generates_a_49_frame_proxy_repeatably() {
    let Some(lib) = ort_lib() else { return };
    let dir = tempfile::tempdir().unwrap();
    let video = source_video(dir.path(), "source.mp4", 55, 120, 96);
    let t = tiny();
    let run = |seed: &str, out: &Path| {
        let extra = ["--steps", "3", "--seed", seed];
        ok(&generate_args(&video, "60,50", &t, out, &extra), &lib)
    };
    let a = dir.path().join("a.mp4");
    let stdout = run("5", &a);
    assert!(
        stdout.contains("generated 49 proxy frames of 64x64"),
        "{stdout}"
    );
    assert!(stdout.contains("3 steps"), "{stdout}");
    let frames = frames_of(&a);
    assert_eq!(frames.len(), 49);
    assert_eq!((frames[0].width, frames[0].height), (64, 64));
    // The same seed gives the same bytes; another seed, another video.
    let b = dir.path().join("b.mp4");
    run("5", &b);
    assert!(
        std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
        "the same seed gave different videos"
    );
    let c = dir.path().join("c.mp4");
    run("6", &c);
    assert!(
        std::fs::read(&a).unwrap() != std::fs::read(&c).unwrap(),
        "another seed gave the same video"
    );
}

#[test]
fn short_videos_and_frame_counts() {
    let Some(lib) = ort_lib() else { return };
    let dir = tempfile::tempdir().unwrap();
    let video = source_video(dir.path(), "short.mp4", 12, 80, 64);
    let out = dir.path().join("p.mp4");
    let t = tiny();
    // Refused by default, naming the length the model needs.
    let args = generate_args(&video, "40,30", &t, &out, &["--steps", "2", "--cfg", "1"]);
    fails(
        &args,
        &lib,
        &["short.mp4", "has 12 frames", "needs 49", "--pad-short"],
    );
    assert!(!out.exists());
    // --pad-short repeats the last frame and writes the video's own frames.
    let extra = ["--steps", "2", "--cfg", "1", "--pad-short"];
    let stdout = ok(&generate_args(&video, "40,30", &t, &out, &extra), &lib);
    assert!(stdout.contains("12 source frames used"), "{stdout}");
    assert_eq!(frames_of(&out).len(), 12);
    // A PNG folder and --frames.
    let png = dir.path().join("frames");
    let extra = ["--steps", "1", "--frames", "5", "--pad-short"];
    ok(&generate_args(&video, "40,30", &t, &png, &extra), &lib);
    assert_eq!(std::fs::read_dir(&png).unwrap().count(), 5);
    let bad = dir.path().join("bad.mp4");
    let args = generate_args(&video, "40,30", &t, &bad, &["--frames", "50"]);
    fails(&args, &lib, &["--frames 50", "49"]);
    assert!(!bad.exists());
}

#[test]
fn broken_model_folders_are_named() {
    let Some(lib) = ort_lib() else { return };
    let dir = tempfile::tempdir().unwrap();
    let video = source_video(dir.path(), "v.mp4", 6, 64, 64);
    let out = dir.path().join("p.mp4");
    let run = |models: &Path, needles: &[&str]| {
        let args = generate_args(&video, "32,32", models, &out, &["--steps", "1"]);
        let e = fails(&args, &lib, needles);
        assert!(!out.exists(), "output left after: {e}");
        e
    };
    // Missing graph file.
    let m = tiny_copy(&dir.path().join("1"));
    std::fs::remove_file(m.join("decoder.onnx")).unwrap();
    run(&m, &["decoder.onnx", "does not exist"]);
    // Malformed manifest.
    let m = tiny_copy(&dir.path().join("2"));
    std::fs::write(m.join("manifest.json"), "{\"format\": ").unwrap();
    run(&m, &["manifest.json"]);
    // A shape that does not fit the latent.
    let m = tiny_copy(&dir.path().join("3"));
    edit_manifest(&m, |v| {
        v["graphs"]["encoder"]["inputs"][0]["shape"] = serde_json::json!([1, 3, 49, 64, 32])
    });
    run(&m, &["graphs.encoder.inputs[0]", "[1, 3, 49, 64, 32]"]);
    // A manifest shape the graph does not have (same element count).
    let m = tiny_copy(&dir.path().join("4"));
    edit_manifest(&m, |v| {
        v["graphs"]["first_frame_encoder"]["inputs"][0]["shape"] =
            serde_json::json!([1, 3, 1, 32, 128])
    });
    run(&m, &["first_frame_encoder.onnx", "in the graph"]);
    // Wrong input name.
    let m = tiny_copy(&dir.path().join("5"));
    edit_manifest(&m, |v| {
        v["graphs"]["velocity"]["inputs"][4]["name"] = serde_json::json!("text")
    });
    run(&m, &["dit.onnx", "\"text\""]);
    // Missing prompt embedding; no video block.
    let m = tiny_copy(&dir.path().join("6"));
    std::fs::remove_file(m.join("prompt.npy")).unwrap();
    run(&m, &["prompt.file", "prompt.npy"]);
    let m = tiny_copy(&dir.path().join("7"));
    edit_manifest(&m, |v| {
        v.as_object_mut().unwrap().remove("video");
    });
    run(&m, &["manifest.json", "cannot generate"]);
    // A prompt file of the wrong shape.
    let m = tiny_copy(&dir.path().join("8"));
    std::fs::copy(
        fixtures().join("oracle/velocity.onnx"),
        m.join("prompt.npy"),
    )
    .unwrap();
    run(&m, &["prompt.npy"]);
    run(&dir.path().join("nowhere"), &["nowhere"]);
}

#[test]
fn bad_inputs_are_refused_before_work() {
    let Some(lib) = ort_lib() else { return };
    let dir = tempfile::tempdir().unwrap();
    let video = source_video(dir.path(), "v.mp4", 6, 64, 48);
    let out = dir.path().join("p.mp4");
    let t = tiny();
    let npz = dir.path().join("da3.npz");
    std::fs::write(&npz, b"not a zip").unwrap();
    let run = |a: Vec<&str>, needles: &[&str]| {
        fails(&a, &lib, needles);
        assert!(!out.exists());
    };
    let at = |q, extra| generate_args(&video, q, &t, &out, extra);
    run(
        at("70,20", &[]),
        &["query pixel (70, 20) is outside the 64x48 video"],
    );
    run(at("20,20", &["--focal", "-5"]), &["--focal -5"]);
    run(
        at("20,20", &["--fov-deg", "0"]),
        &["--fov-deg 0", "field of view"],
    );
    run(
        at("20,20", &["--device", "cuda"]),
        &[
            "--device cuda",
            "no CUDA execution provider",
            "onnxruntime-gpu",
        ],
    );
    let da3 = ["--da3", s(&npz)];
    run(at("20,20", &da3), &["da3.npz"]);
    // A depth file without "depth", or of another frame count than the
    // source's: refused before the model runs, no proxy and no track.
    let track = dir.path().join("t.json");
    let depth = dir.path().join("depth.npz");
    let write_depth = |frames: usize, name: &str| {
        let mut w = ndarray_npy::NpzWriter::new(std::fs::File::create(&depth).unwrap());
        w.add_array(name, &ndarray::Array3::<f32>::ones((frames, 12, 16)))
            .unwrap();
        w.finish().unwrap();
    };
    let with_depth = ["--depth", s(&depth), "--track", s(&track)];
    write_depth(6, "conf");
    run(at("20,20", &with_depth), &["depth.npz", "no \"depth\""]);
    write_depth(5, "depth");
    run(
        at("20,20", &with_depth),
        &["depth.npz", "5 depth maps", "6 frames"],
    );
    assert!(!track.exists());
    let text = dir.path().join("notes.txt");
    std::fs::write(&text, "hello").unwrap();
    run(generate_args(&text, "1,1", &t, &out, &[]), &["notes.txt"]);
    let missing = Path::new("/nonexistent.mp4");
    run(
        generate_args(missing, "1,1", &t, &out, &[]),
        &["/nonexistent.mp4"],
    );
    let bad_ext = dir.path().join("p.avi");
    fails(
        &generate_args(&video, "1,1", &t, &bad_ext, &[]),
        &lib,
        &["p.avi"],
    );
    // No ONNX Runtime library.
    fails(
        &at("20,20", &[]),
        Path::new("/nonexistent/libonnxruntime.so"),
        &["ONNX Runtime", "/nonexistent"],
    );
    assert!(!out.exists());
}

/// `ort` feeds and reads every graph as PyTorch does: PyTorch's outputs on
/// fixed inputs, saved by the exporter in `reference.npz`.
#[test]
fn graphs_agree_with_pytorch_through_ort() {
    let Some(lib) = ort_lib() else { return };
    let rt = Runtime::load(&lib).unwrap();
    let m = Manifest::load(&tiny()).unwrap();
    let mut refs = Npz::open(&tiny().join("reference.npz")).unwrap();
    let mut get = |n: &str| refs.read_f32(n).unwrap().1;
    let rel = |got: &[f32], want: &[f32]| {
        let scale = want.iter().fold(0f32, |a, v| a.max(v.abs()));
        got.iter()
            .zip(want)
            .fold(0f32, |a, (g, w)| a.max((g - w).abs()))
            / scale
    };
    let mut dit = Graph::open(&rt, &m, "velocity", SessionOptions::default()).unwrap();
    let prompt = m.load_prompt().unwrap();
    let (x, y, t, ft) = (
        get("dit_x"),
        get("dit_y"),
        get("dit_timestep"),
        get("dit_first_timestep"),
    );
    let v = dit.run(&[&x, &y, &t, &ft, &prompt]).unwrap();
    let e = rel(&v, &get("dit_velocity"));
    assert!(e < 1e-4, "DiT: relative error {e}");
    // The proxy's first-frame timestep matters: the graph is not ignoring it.
    let v2 = dit.run(&[&x, &y, &t, &t, &prompt]).unwrap();
    assert!(rel(&v2, &v) > 1e-3);
    let mut enc = Graph::open(&rt, &m, "first_frame_encoder", SessionOptions::default()).unwrap();
    let z = enc.run(&[&get("first_image")]).unwrap();
    let e = rel(&z, &get("first_latent"));
    assert!(e < 1e-4, "first-frame encoder: relative error {e}");
}

/// A track made in the proxy camera, mapped back, reprojects onto the source
/// pixels that the crop maps to the proxy's corners.
#[test]
fn tracks_map_back_to_the_source_camera() {
    let (sw, sh) = (640u32, 400u32);
    let q = Vector2::new(470.0, 150.0);
    let crop = CropResize::square_around(sw, sh, q, 256).unwrap();
    let fov = CameraChoice::CropFovDeg(45.0);
    let (source, proxy) = cameras(&fov, PrincipalPoint::Released, sw, sh, &crop).unwrap();
    let pq = crop.forward(&q);
    let cube = Cube::for_image(proxy.height, proxy.fy);
    let p0 = canonical_pose(&proxy, pq);
    let mut tracker =
        Tracker::new(proxy, cube, Some([pq.x, pq.y]), TrackerOptions::default()).unwrap();
    let poses: Vec<Pose> = (0..8)
        .map(|n| {
            let w = Vector3::new(0.2, 1.0, 0.1).normalize() * (2f64.to_radians() * n as f64);
            Pose::new(
                so3_exp(&w) * p0.r,
                p0.t + Vector3::new(0.004 * n as f64, 0.0, 0.01),
            )
        })
        .collect();
    for p in &poses {
        let img = render(&cube, p, &proxy, AntiAlias::Supersample(2));
        tracker.push(&img.as_frame()).unwrap();
    }
    let result = tracker.finish().unwrap();
    let tf = TrackFile::from_result(&result);
    let back = track_in_source(&tf, &crop, &source);
    assert_eq!((back.intrinsics.width, back.intrinsics.height), (sw, sh));
    let bq = back.query.unwrap();
    assert!((bq[0] - q.x).abs() < 1e-9 && (bq[1] - q.y).abs() < 1e-9);
    let k = back.camera();
    let video_k = proxypose_solver::Intrinsics {
        cx: k.cx + back.registration_px[0],
        cy: k.cy + back.registration_px[1],
        ..k
    };
    let mut worst = 0f64;
    for (f, pf) in back.frames.iter().zip(&tf.frames) {
        assert_eq!(f.r, pf.r);
        let pose = Pose::new(nalgebra::Matrix3::from_fn(|i, j| f.r[i][j]), f.t.into());
        for face in &f.corners {
            let id = (0..6)
                .filter_map(Face::from_index)
                .find(|f| f.label() == face.face)
                .unwrap();
            for (c, v) in face.corners.iter().zip(cube.face_corners(id)) {
                let p = video_k.project(&pose.apply(&v));
                worst = worst.max((p - Vector2::new(c[0], c[1])).norm());
            }
        }
    }
    // Corners are within a proxy pixel's worth (2.5 source px per proxy px).
    assert!(worst < 2.5, "{worst}");
}

/// The tiny model's proxies show no cube: `--track` then fails with exit
/// code 1 and says so, and the proxy video, the expensive part, is kept.
#[test]
fn a_track_of_a_proxy_without_a_cube_keeps_the_proxy() {
    let Some(lib) = ort_lib() else { return };
    let dir = tempfile::tempdir().unwrap();
    let video = source_video(dir.path(), "v.mp4", 6, 64, 64);
    let out = dir.path().join("p.mp4");
    let track = dir.path().join("t.json");
    let t = tiny();
    let base = generate_args(&video, "32,32", &t, &out, &["--steps", "1", "--pad-short"]);
    let mut args = base.clone();
    args.extend(["--track", s(&track)]);
    fails(
        &args,
        &lib,
        &["t.json", "no cube face in frame 1", "was written to"],
    );
    assert!(out.is_file() && !track.exists());
    // --vis needs --track: a usage error, before any work.
    std::fs::remove_file(&out).unwrap();
    let mut args = base.clone();
    args.extend(["--vis", "o.mp4"]);
    let o = proxypose(&args, &lib);
    assert_eq!(o.status.code(), Some(2));
    assert!(!out.exists());
}

/// `--start` skips source frames; `--da3` reads the focal length from a Depth
/// Anything 3 result, rescaled from its processed size to the source's.
#[test]
fn start_frame_and_da3_focal() {
    let Some(lib) = ort_lib() else { return };
    let dir = tempfile::tempdir().unwrap();
    let video = source_video(dir.path(), "v.mp4", 12, 64, 64);
    let out = dir.path().join("p.mp4");
    let t = tiny();
    let base = generate_args(&video, "32,32", &t, &out, &["--steps", "1", "--pad-short"]);
    let mut args = base.clone();
    args.extend(["--start", "8"]);
    let stdout = ok(&args, &lib);
    assert!(stdout.contains("4 source frames used"), "{stdout}");
    assert_eq!(frames_of(&out).len(), 4);
    std::fs::remove_file(&out).unwrap();
    let mut args = base.clone();
    args.extend(["--start", "12"]);
    fails(&args, &lib, &["--start 12", "only 12 frames"]);
    assert!(!out.exists());

    // DA3 at 32x32 with fx = fy = 100 px: 200 px in the 64x64 source, and
    // the 64x64 crop keeps it.
    let npz = dir.path().join("da3.npz");
    let mut w = ndarray_npy::NpzWriter::new(std::fs::File::create(&npz).unwrap());
    let mut k = ndarray::Array3::<f32>::zeros((2, 3, 3));
    for f in 0..2 {
        k[[f, 0, 0]] = 100.0;
        k[[f, 1, 1]] = 100.0;
        k[[f, 2, 2]] = 1.0;
    }
    w.add_array("intrinsics", &k).unwrap();
    w.add_array("depth", &ndarray::Array3::<f32>::ones((2, 32, 32)))
        .unwrap();
    w.finish().unwrap();
    let mut args = base.clone();
    args.extend(["--da3", s(&npz)]);
    let stdout = ok(&args, &lib);
    assert!(stdout.contains("proxy camera: focal 200.00 px"), "{stdout}");

    // --save-inputs beside a model run: the frames read, the first frame and
    // the camera, written with the proxy.
    std::fs::remove_file(&out).unwrap();
    let inputs = dir.path().join("inputs");
    let mut args = base.clone();
    args.extend(["--save-inputs", s(&inputs)]);
    let stdout = ok(&args, &lib);
    assert!(stdout.contains("inputs"), "{stdout}");
    assert!(out.is_file());
    assert_eq!(std::fs::read_dir(inputs.join("clip")).unwrap().count(), 12);
    assert!(inputs.join("first_proxy_frame.png").is_file());
    let cam: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(inputs.join("camera.json")).unwrap())
            .unwrap();
    assert_eq!(cam["crop_box"], serde_json::json!([0, 0, 64, 64]));
    assert_eq!(cam["query"], serde_json::json!([32.0, 32.0]));
}

/// A stand-in proxy for the point whose prepared inputs are in `inputs`
/// (`--steps 0 --save-inputs`): `n` frames of the cube in the proxy camera
/// written there, moving with `motion` as part of one rigid surface at
/// `scale` times the depth it is drawn at (the tiny model's proxies show no
/// cube, so the tracks need these).
fn stand_in_proxy(inputs: &Path, out: &Path, n: usize, scale: f64) {
    let cam: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(inputs.join("camera.json")).unwrap())
            .unwrap();
    let i = &cam["intrinsics"];
    let f = |k: &str| i[k].as_f64().unwrap();
    let k = proxypose_solver::Intrinsics {
        fx: f("fx"),
        fy: f("fy"),
        cx: f("cx"),
        cy: f("cy"),
        width: i["width"].as_u64().unwrap() as u32,
        height: i["height"].as_u64().unwrap() as u32,
    };
    let q = Vector2::new(
        cam["query"][0].as_f64().unwrap(),
        cam["query"][1].as_f64().unwrap(),
    );
    let cube = Cube::for_image(k.height, k.fy);
    let p0 = canonical_pose(&k, q);
    let mut wr = VideoWriter::create(
        out,
        WriterOptions {
            quality: proxypose::video::Quality::Crf(0),
            ..WriterOptions::default()
        },
    )
    .unwrap();
    for n in 0..n {
        let w = Vector3::new(0.3, 1.0, 0.2).normalize() * (2f64.to_radians() * n as f64);
        let m = Pose::new(so3_exp(&w), Vector3::new(0.01, -0.005, 0.03) * n as f64);
        let real = Pose::new(m.r * p0.r, m.r * (p0.t * scale) + m.t);
        let p = Pose::new(real.r, real.t / scale);
        wr.write_frame(&render(&cube, &p, &k, AntiAlias::Supersample(2)))
            .unwrap();
    }
    wr.finish().unwrap();
}

/// `--points` with `--track`: a file of two groups (two points and one)
/// gives three proxies, three tracks and one bundle track; a broken file is
/// one error and writes nothing. (At 64 px and 8 frames the depth scalar is
/// loosely determined; its accuracy is checked at 256 px by
/// `cli::generate::tests::a_group_of_crop_centre_tracks_is_bundled`.)
#[test]
fn a_points_file_gives_tracks_and_a_bundle_per_group() {
    let Some(lib) = ort_lib() else { return };
    let dir = tempfile::tempdir().unwrap();
    let video = source_video(dir.path(), "v.mp4", 8, 160, 90);
    let points = dir.path().join("points.json");
    std::fs::write(
        &points,
        r#"{"frame_index": 0, "groups": {"group_0": [[40, 40], [120, 50]], "group_1": [[80, 45]]}}"#,
    )
    .unwrap();
    let (proxies, tracks, inputs) = (
        dir.path().join("proxies"),
        dir.path().join("tracks"),
        dir.path().join("inputs"),
    );
    let t = tiny();
    let common = [
        "generate",
        s(&video),
        "--points",
        s(&points),
        "--models",
        s(&t),
        "--pad-short",
    ];
    let mut args = common.to_vec();
    args.extend(["--out", s(&proxies), "--track", s(&tracks)]);
    args.extend(["--steps", "1", "--cfg", "1"]);
    // The tiny model's proxies show no cube: the first track fails, saying
    // so, and its proxy is kept.
    fails(&args, &lib, &["group_0-0.json", "no cube face in frame 1"]);
    assert!(proxies.join("group_0-0.mp4").is_file());
    assert!(!tracks.join("group_0-0.json").exists());
    // Stand-ins with a cube replace the proxies; the run again tracks each
    // existing proxy (no model run) and bundles group_0.
    let mut prep = common.to_vec();
    prep.extend(["--steps", "0", "--save-inputs", s(&inputs)]);
    ok(&prep, &lib);
    for (name, scale) in [("group_0-0", 1.0), ("group_0-1", 1.3), ("group_1-0", 1.0)] {
        stand_in_proxy(
            &inputs.join(name),
            &proxies.join(format!("{name}.mp4")),
            8,
            scale,
        );
    }
    let stdout = ok(&args, &lib);
    assert_eq!(
        stdout.matches("tracked the existing proxy").count(),
        3,
        "{stdout}"
    );
    for name in ["group_0-0", "group_0-1", "group_1-0"] {
        let tf: TrackFile = serde_json::from_str(
            &std::fs::read_to_string(tracks.join(format!("{name}.json"))).unwrap(),
        )
        .unwrap();
        tf.validate().unwrap();
        assert_eq!((tf.intrinsics.width, tf.intrinsics.height), (160, 90));
    }
    let bundle: TrackFile =
        serde_json::from_str(&std::fs::read_to_string(tracks.join("group_0.bundle.json")).unwrap())
            .unwrap();
    let m = bundle.bundle.unwrap();
    assert_eq!((m.track, m.tracks), (0, 2));
    assert!(!tracks.join("group_1.bundle.json").exists());
    assert!(
        stdout.contains("group group_0: bundle adjustment of 2 tracks"),
        "{stdout}"
    );
    // Everything exists: all skipped.
    let stdout = ok(&args, &lib);
    assert_eq!(stdout.matches("skipped").count(), 4, "{stdout}");
    // `track --points` re-solves the same proxies into the same bytes, and
    // `bundle --points` bundles those tracks into the same bundle track.
    let (tracks2, bundles) = (dir.path().join("tracks2"), dir.path().join("bundles"));
    let tp = [
        "track",
        s(&proxies),
        "--points",
        s(&points),
        "--source",
        s(&video),
        "--out",
        s(&tracks2),
    ];
    let stdout = ok(&tp, &lib);
    assert_eq!(stdout.matches("cube found in").count(), 3, "{stdout}");
    for name in [
        "group_0-0.json",
        "group_0-1.json",
        "group_1-0.json",
        "group_0.bundle.json",
    ] {
        assert_eq!(
            std::fs::read(tracks.join(name)).unwrap(),
            std::fs::read(tracks2.join(name)).unwrap(),
            "{name}"
        );
    }
    assert!(ok(&tp, &lib).contains("point group_1-0: skipped"));
    ok(
        &[
            "bundle",
            s(&tracks2),
            "--points",
            s(&points),
            "--out",
            s(&bundles),
        ],
        &lib,
    );
    assert_eq!(
        std::fs::read(tracks.join("group_0.bundle.json")).unwrap(),
        std::fs::read(bundles.join("group_0.bundle.json")).unwrap()
    );
    assert!(!bundles.join("group_1.bundle.json").exists());
    // A missing proxy or a file for --out: one error before any work.
    let lone = dir.path().join("lone");
    std::fs::create_dir(&lone).unwrap();
    std::fs::copy(proxies.join("group_0-0.mp4"), lone.join("group_0-0.mp4")).unwrap();
    let never3 = dir.path().join("never3");
    let mut tl = tp.to_vec();
    tl[1] = s(&lone);
    tl[7] = s(&never3);
    fails(&tl, &lib, &["no proxy for point group_0-1"]);
    assert!(!never3.exists());
    let mut tf = tp.to_vec();
    tf[7] = "t.json";
    fails(&tf, &lib, &["t.json: with --points, --out is a folder"]);
    // A broken file: one error, nothing written.
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, r#"{"groups": {"g": [[10, 10], [160, 10]]}}"#).unwrap();
    let never = dir.path().join("never");
    let never_t = dir.path().join("never_t");
    let mut b = vec![
        "generate",
        s(&video),
        "--points",
        s(&bad),
        "--models",
        s(&t),
    ];
    b.extend(["--out", s(&never), "--track", s(&never_t), "--pad-short"]);
    fails(&b, &lib, &["bad.json", "outside the 160x90 video"]);
    assert!(!never.exists() && !never_t.exists());
}
