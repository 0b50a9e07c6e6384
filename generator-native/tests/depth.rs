//! `--depth` and `--da3` on `track` and `chain` end to end (issue #19): a
//! rendered proxy and a depth map of it in metres make a metric track
//! (`units` "m", CSV and TUM in metres), and the bad depth files (no
//! "depth", another frame count, all NaN, --da3 without intrinsics) are
//! each one error naming the file, with nothing written.

use std::fs::File;
use std::path::Path;
use std::process::{Command, Output};

use nalgebra::{Vector2, Vector3};
use ndarray::Array3;
use ndarray_npy::NpzWriter;
use proxypose::video::{VideoWriter, WriterOptions};
use proxypose_solver::chain::window_ranges;
use proxypose_solver::pose::so3_exp;
use proxypose_solver::{canonical_pose, render, AntiAlias, Cube, Intrinsics, Pose, TrackFile};

const BIN: &str = env!("CARGO_BIN_EXE_proxypose");
const SIZE: u32 = 256;
/// True metres per scene unit.
const SCALE: f64 = 1.7;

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
        "proxypose {args:?} failed:\n{}",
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
    assert!(err.contains(file), "error does not name {file}: {err}");
    assert!(err.contains(needle), "error lacks {needle:?}: {err}");
}

fn camera() -> Intrinsics {
    Intrinsics::from_fov_deg(SIZE, SIZE, 45.0).unwrap()
}

/// A steady turn, receding.
fn truth(n: usize) -> Vec<Pose> {
    let p0 = canonical_pose(&camera(), Vector2::new(140.0, 120.0));
    (0..n)
        .map(|i| {
            let s = i as f64;
            let w = Vector3::new(0.3, 1.0, 0.2).normalize() * (2.5f64.to_radians() * s);
            Pose::new(so3_exp(&w) * p0.r, p0.t * (1.0 + 0.004 * s))
        })
        .collect()
}

/// Window `[s, e]`'s proxy, re-canonicalised at the true centre's pixel.
fn write_window(path: &Path, gt: &[Pose], [s, e]: [usize; 2]) {
    let k = camera();
    let cube = Cube::for_image(SIZE, k.fy);
    let c0 = canonical_pose(&k, k.project(&gt[s].t));
    let off = gt[s].r.transpose() * c0.r;
    let mut wr = VideoWriter::create(path, WriterOptions::default()).unwrap();
    for i in s..=e {
        let p = if i == s {
            c0
        } else {
            Pose::new(gt[i].r * off, gt[i].t / gt[s].t.z)
        };
        wr.write_frame(&render(&cube, &p, &k, AntiAlias::Supersample(2)))
            .unwrap();
    }
    wr.finish().unwrap();
}

/// A depth file of `gt` at half the video's size: a fronto-parallel plane
/// through the true centre in metres; with `intrinsics`, the camera in map
/// pixels (DA3's).
fn write_depth(path: &Path, gt: &[Pose], intrinsics: bool, fill: Option<f32>) {
    let h = (SIZE / 2) as usize;
    let depth = Array3::from_shape_fn((gt.len(), h, h), |(n, _, _)| {
        fill.unwrap_or((gt[n].t.z * SCALE) as f32)
    });
    let mut w = NpzWriter::new(File::create(path).unwrap());
    w.add_array("depth", &depth).unwrap();
    if intrinsics {
        let k = camera();
        let mut a = Array3::<f32>::zeros((gt.len(), 3, 3));
        for n in 0..gt.len() {
            a[[n, 0, 0]] = (k.fx / 2.0) as f32;
            a[[n, 1, 1]] = (k.fy / 2.0) as f32;
            a[[n, 0, 2]] = (k.cx / 2.0) as f32;
            a[[n, 1, 2]] = (k.cy / 2.0) as f32;
            a[[n, 2, 2]] = 1.0;
        }
        w.add_array("intrinsics", &a).unwrap();
    }
    w.finish().unwrap();
}

fn load(p: &Path) -> TrackFile {
    let tf: TrackFile = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    tf.validate().unwrap();
    tf
}

#[test]
fn track_with_a_depth_map_is_metric() {
    let dir = tempfile::tempdir().unwrap();
    let gt = truth(49);
    let video = dir.path().join("p.mp4");
    write_window(&video, &gt, [0, 48]);
    let npz = dir.path().join("da3.npz");
    write_depth(&npz, &gt, true, None);
    let (out, csv, tum) = (
        dir.path().join("t.json"),
        dir.path().join("t.csv"),
        dir.path().join("t.tum"),
    );
    let q = camera().project(&gt[0].t);
    let query = format!("{},{}", q.x, q.y);
    let stdout = ok(&[
        "track",
        s(&video),
        "--query",
        &query,
        "--da3",
        s(&npz),
        "--out",
        s(&out),
        "--csv",
        s(&csv),
        "--tum",
        s(&tum),
    ]);
    assert!(stdout.contains("depth: 1.7"), "{stdout}");
    let tf = load(&out);
    assert_eq!(tf.units.as_deref(), Some("m"));
    let d = tf.depth.as_ref().unwrap();
    // The scale is the map's depth over the unitless track's, whose depths
    // on these 256-pixel renders are off by 0.13% on average (within 0.3%
    // per frame; the small faces' retried edges read a few hundredths of a
    // pixel wide), so it is within 0.2%; the map's prior then brings every
    // frame's metric depth within 0.15% (0.43% before the retry).
    assert!((d.scale_m - SCALE).abs() < 2e-3 * SCALE, "{d:?}");
    // Metric without alignment: every frame's depth within 0.5% of the truth.
    for (f, g) in tf.frames.iter().zip(&gt) {
        let want = g.t.z * SCALE;
        assert!(
            (f.t[2] / want - 1.0).abs() < 0.005,
            "frame {}: {}",
            f.index,
            f.t[2]
        );
    }
    // The camera is the map's intrinsics, rescaled: the video's.
    assert!((tf.intrinsics.fx - camera().fx).abs() < 1e-3);
    let row = std::fs::read_to_string(&csv).unwrap();
    let tz: f64 = row
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .nth(7)
        .unwrap()
        .parse()
        .unwrap();
    assert!((tz - tf.frames[0].t[2]).abs() < 1e-6, "{tz}");
    let tum_z: f64 = std::fs::read_to_string(&tum)
        .unwrap()
        .lines()
        .find(|l| !l.starts_with('#'))
        .unwrap()
        .split(' ')
        .nth(3)
        .unwrap()
        .parse()
        .unwrap();
    assert!((tum_z - tf.frames[0].t[2]).abs() < 1e-6);

    // A metric track is not bundled (its priors are per scene unit).
    let copy = dir.path().join("copy.json");
    std::fs::copy(&out, &copy).unwrap();
    let bundled = dir.path().join("bundled");
    fails(
        &["bundle", s(&out), s(&copy), "--out", s(&bundled)],
        "t.json",
        "depth map",
    );
    assert!(!bundled.exists());

    // Bad files: one error naming the file, nothing written.
    let bad_out = dir.path().join("bad.json");
    let bad = dir.path().join("bad.npz");
    let run = |flag: &str, file: &Path, needle: &str| {
        fails(
            &[
                "track",
                s(&video),
                "--query",
                &query,
                flag,
                s(file),
                "--out",
                s(&bad_out),
            ],
            "bad.npz",
            needle,
        );
        assert!(!bad_out.exists());
    };
    let mut w = NpzWriter::new(File::create(&bad).unwrap());
    w.add_array("intrinsics", &Array3::<f32>::ones((49, 3, 3)))
        .unwrap();
    w.finish().unwrap();
    run("--depth", &bad, "no \"depth\"");
    write_depth(&bad, &gt[..40], false, None);
    run("--depth", &bad, "40 frames");
    write_depth(&bad, &gt, false, Some(f32::NAN));
    run("--depth", &bad, "no valid depth");
    write_depth(&bad, &gt, false, None);
    run("--da3", &bad, "no \"intrinsics\"");
}

#[test]
fn chain_with_a_depth_map_is_metric() {
    let dir = tempfile::tempdir().unwrap();
    let gt = truth(97);
    let mut args = vec!["chain".to_string()];
    for (w, r) in window_ranges(49, gt.len()).into_iter().enumerate() {
        let p = dir.path().join(format!("w{w}.mp4"));
        write_window(&p, &gt, r);
        args.push(s(&p).to_string());
    }
    let npz = dir.path().join("d.npz");
    write_depth(&npz, &gt, false, None);
    let out = dir.path().join("c.json");
    let mut good = args.clone();
    good.extend(["--depth", s(&npz), "--out", s(&out)].map(String::from));
    let good: Vec<&str> = good.iter().map(String::as_str).collect();
    ok(&good);
    let tf = load(&out);
    assert_eq!(tf.units.as_deref(), Some("m"));
    assert!(tf.chain.is_some());
    let last = tf.frames.last().unwrap().t[2];
    let want = gt.last().unwrap().t.z * SCALE;
    assert!((last / want - 1.0).abs() < 0.02, "{last} vs {want}");

    let short = dir.path().join("short.npz");
    write_depth(&short, &gt[..60], false, None);
    let bad_out = dir.path().join("bad.json");
    let mut bad = args.clone();
    bad.extend(["--depth", s(&short), "--out", s(&bad_out)].map(String::from));
    let bad: Vec<&str> = bad.iter().map(String::as_str).collect();
    fails(&bad, "short.npz", "60 depth maps");
    assert!(!bad_out.exists());
}
