//! `proxypose batch` end to end with the tiny model folder (`fixtures/tiny`):
//! two shards over a jobs file of generate jobs (one with a missing video)
//! and a re-solve job, a second run that redoes nothing, `--status`, bad
//! jobs files, and a shard killed in the middle of a job.
//!
//! Needs the ONNX Runtime library (see `common::ort_lib`); without it the
//! tests print a line and pass.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use nalgebra::{Vector2, Vector3};
use proxypose::video::{open_video, VideoWriter, WriterOptions};
use proxypose_solver::pose::so3_exp;
use proxypose_solver::{canonical_pose, render, AntiAlias, Cube, Intrinsics, Pose, RgbImage};

use common::{fixtures, ort_lib};

const BIN: &str = env!("CARGO_BIN_EXE_proxypose");

fn s(p: &Path) -> &str {
    p.to_str().expect("test paths are UTF-8")
}

fn batch(args: &[&str], lib: &Path, env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(BIN);
    c.arg("batch").args(args).env("ORT_DYLIB_PATH", lib);
    for k in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_STEP",
    ] {
        c.env_remove(k);
    }
    c.envs(env.iter().copied());
    c.output().expect("running the proxypose binary")
}

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// A source video: a gradient with a drifting bright square, `n` frames.
fn source_video(path: &Path, n: usize) {
    let (w, h) = (64u32, 64u32);
    let mut wr = VideoWriter::create(path, WriterOptions::default()).unwrap();
    for f in 0..n as u32 {
        let mut data = Vec::with_capacity((3 * w * h) as usize);
        for y in 0..h {
            for x in 0..w {
                let inside = (x + 64 - f) % 64 < 16 && (20..36).contains(&y);
                let v = if inside { 230 } else { (x * 3) as u8 };
                data.extend_from_slice(&[v, (y * 3) as u8, 90]);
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
}

/// A proxy video with a cube turning from its canonical pose at the centre
/// of a 128x128 view (the re-solve job's input; the tiny model's proxies
/// show no cube).
fn cube_proxy(path: &Path) {
    let k = Intrinsics::from_fov_deg(128, 128, 45.0).unwrap();
    let cube = Cube::for_image(k.height, k.fy);
    let p0 = canonical_pose(&k, Vector2::new(64.0, 64.0));
    let mut wr = VideoWriter::create(path, WriterOptions::default()).unwrap();
    for n in 0..8 {
        let w = Vector3::new(0.2, 1.0, 0.1).normalize() * (2f64.to_radians() * n as f64);
        let p = Pose::new(so3_exp(&w) * p0.r, p0.t);
        wr.write_frame(&render(&cube, &p, &k, AntiAlias::Supersample(2)))
            .unwrap();
    }
    wr.finish().unwrap();
}

fn frames(path: &Path) -> usize {
    let mut v = open_video(path).unwrap();
    let mut n = 0;
    while v.next_frame().unwrap().is_some() {
        n += 1;
    }
    n
}

fn records(out: &Path) -> Vec<serde_json::Value> {
    let mut all = vec![];
    for e in std::fs::read_dir(out.join("status")).unwrap() {
        let text = std::fs::read_to_string(e.unwrap().path()).unwrap();
        all.extend(text.lines().map(|l| serde_json::from_str(l).unwrap()));
    }
    all
}

fn count(records: &[serde_json::Value], id: &str, event: &str) -> usize {
    records
        .iter()
        .filter(|r| r["id"] == id && r["event"] == event)
        .count()
}

fn tiny() -> PathBuf {
    fixtures().join("tiny")
}

/// Two shards of five jobs: shard 0 takes g1, g3 (the missing video) and
/// p5 (a re-solve), shard 1 takes g2 and g4; each job's folder holds
/// exactly its outputs; the failing job makes its shard exit 1 and the shard
/// goes on; the second run (shards from the Slurm variables) redoes nothing.
#[test]
fn shards_run_their_jobs_and_a_second_run_redoes_nothing() {
    let Some(lib) = ort_lib() else { return };
    let dir = tempfile::tempdir().unwrap();
    source_video(&dir.path().join("v.mp4"), 6);
    cube_proxy(&dir.path().join("cube.mp4"));
    let jobs = dir.path().join("jobs.jsonl");
    let g = r#""steps": 1, "cfg": 1, "pad_short": true"#;
    std::fs::write(
        &jobs,
        format!(
            "{{\"id\": \"g1\", \"video\": \"v.mp4\", \"query\": [32, 32], {g}}}\n\
             {{\"id\": \"g2\", \"video\": \"v.mp4\", \"query\": [20, 40], {g}, \"save_inputs\": true}}\n\
             {{\"id\": \"g3\", \"video\": \"gone.mp4\", \"query\": [32, 32], {g}}}\n\
             \n\
             {{\"id\": \"g4\", \"video\": \"v.mp4\", \"query\": [40, 20], {g}, \"seed\": 7}}\n\
             {{\"id\": \"p5\", \"proxy\": \"cube.mp4\", \"query\": [64, 64], \"tum\": true}}\n"
        ),
    )
    .unwrap();
    let out = dir.path().join("out");
    let t = tiny();
    let common = [s(&jobs), "--out", s(&out), "--models", s(&t)];
    let mut a0 = common.to_vec();
    a0.extend(["--shard", "0/2"]);
    let o = batch(&a0, &lib, &[]);
    let (stdout, stderr) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{stdout}\n{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("1 of shard 0/2's 3 jobs failed (g3)"),
        "{stderr}"
    );
    assert!(
        stdout.contains("gone.mp4: no such file or folder"),
        "{stdout}"
    );
    assert!(
        stdout.contains("shard 0/2: 2 done, 1 failed, 0 skipped of 3 jobs; model loaded once"),
        "{stdout}"
    );
    let mut a1 = common.to_vec();
    a1.extend(["--shard", "1/2"]);
    let o = batch(&a1, &lib, &[]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    // Two generate jobs, one model load: the sessions are reused.
    assert!(
        stdout.contains("shard 1/2: 2 done, 0 failed, 0 skipped of 2 jobs; model loaded once"),
        "{stdout}"
    );
    // Names not hidden (batch's own: partial folders, locks).
    let listing = |p: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(p)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| !n.starts_with('.'))
            .collect();
        v.sort();
        v
    };
    assert_eq!(listing(&out), ["g1", "g2", "g4", "p5", "status"]);
    // The failed job wrote nothing, so it left no partial folder either.
    assert!(!out.join(".g3.partial").exists());
    assert_eq!(listing(&out.join("g1")), ["proxy.mp4"]);
    assert_eq!(listing(&out.join("g2")), ["inputs", "proxy.mp4"]);
    assert!(out.join("g2/inputs/camera.json").is_file());
    assert_eq!(listing(&out.join("p5")), ["track.json", "track.tum"]);
    assert_eq!(frames(&out.join("g1/proxy.mp4")), 6);
    let track: proxypose_solver::TrackFile =
        serde_json::from_str(&std::fs::read_to_string(out.join("p5/track.json")).unwrap()).unwrap();
    track.validate().unwrap();
    assert_eq!(track.frames.len(), 8);
    assert_eq!(
        listing(&out.join("status")),
        ["0-of-2.jsonl", "1-of-2.jsonl"]
    );
    let r = records(&out);
    for id in ["g1", "g2", "g4", "p5"] {
        assert_eq!(
            (count(&r, id, "started"), count(&r, id, "done")),
            (1, 1),
            "{id}"
        );
    }
    let failed: Vec<_> = r.iter().filter(|r| r["event"] == "failed").collect();
    assert_eq!(failed.len(), 1);
    assert_eq!(failed[0]["id"], "g3");
    assert!(failed[0]["error"].as_str().unwrap().contains("gone.mp4"));
    assert!(failed[0]["seconds"].as_f64().unwrap() >= 0.0);

    // Again, as array tasks 1 and 2 of a 1-based array of two: nothing is
    // redone (g3 failed before and is skipped too), no file is touched.
    let before = std::fs::metadata(out.join("g1/proxy.mp4"))
        .unwrap()
        .modified()
        .unwrap();
    for task in ["1", "2"] {
        let env = [
            ("SLURM_ARRAY_TASK_ID", task),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
        ];
        let o = batch(&common, &lib, &env);
        let (stdout, stderr) = text(&o);
        assert!(o.status.success(), "{stdout}\n{stderr}");
        assert!(stdout.contains(" 0 done, 0 failed, "), "{stdout}");
        assert!(stdout.contains("model not loaded"), "{stdout}");
    }
    let after = std::fs::metadata(out.join("g1/proxy.mp4"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(before, after);
    let r2 = records(&out);
    assert_eq!(r2.len(), r.len() + 5);
    let skipped = r2.iter().filter(|r| r["event"] == "skipped").count();
    assert_eq!(skipped, 5);

    // --status: the totals and the failed job.
    let o = batch(&["--status", s(&out), s(&jobs)], &lib, &[]);
    let (stdout, _) = text(&o);
    assert!(o.status.success());
    assert!(
        stdout.contains("5 jobs: 4 done, 1 failed, 0 interrupted, 0 pending"),
        "{stdout}"
    );
    assert!(stdout.contains("failed: g3: "), "{stdout}");
    // --retry-failed runs g3 again (and it fails again); nothing else runs.
    let mut retry = a0.clone();
    retry.push("--retry-failed");
    let o = batch(&retry, &lib, &[]);
    let (stdout, _) = text(&o);
    assert_eq!(o.status.code(), Some(1));
    assert!(stdout.contains("0 done, 1 failed, 2 skipped"), "{stdout}");
}

/// Bad jobs files and arguments: one error line naming the file and line
/// (exit 1), or clap's usage error (exit 2); nothing is written.
#[test]
fn bad_jobs_files_and_shards_are_refused_before_any_work() {
    let Some(lib) = ort_lib() else { return };
    let dir = tempfile::tempdir().unwrap();
    let jobs = dir.path().join("jobs.jsonl");
    let out = dir.path().join("out");
    let t = tiny();
    let ok = r#"{"id": "a", "video": "v.mp4", "query": [3, 2]}"#;
    for (content, needles) in [
        (
            format!("{ok}\n{{\"id\": \"a\""),
            vec!["jobs.jsonl:2:", "not a JSON object"],
        ),
        (
            format!("{ok}\n{ok}"),
            vec!["jobs.jsonl:2:", "also the id of line 1"],
        ),
        (
            r#"{"id": "a", "video": "v.mp4", "query": [3, 2], "fov": 3}"#.to_string(),
            vec!["jobs.jsonl:1:", "unknown key \"fov\""],
        ),
        (
            r#"{"id": "a", "video": "v.mp4", "query": [3, 2], "cfg": -1}"#.to_string(),
            vec!["jobs.jsonl:1:", "--cfg"],
        ),
    ] {
        std::fs::write(&jobs, content).unwrap();
        let o = batch(&[s(&jobs), "--out", s(&out), "--models", s(&t)], &lib, &[]);
        let (_, stderr) = text(&o);
        assert_eq!(o.status.code(), Some(1), "{stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(stderr.starts_with("proxypose: error: "), "{stderr}");
        for n in needles {
            assert!(stderr.contains(n), "{stderr} lacks {n}");
        }
        assert!(!out.exists());
    }
    std::fs::write(&jobs, ok).unwrap();
    for shard in ["2/2", "1", "x/3"] {
        let args = [
            s(&jobs),
            "--out",
            s(&out),
            "--models",
            s(&t),
            "--shard",
            shard,
        ];
        let o = batch(&args, &lib, &[]);
        assert_eq!(o.status.code(), Some(2), "{shard}");
        assert!(text(&o).1.contains("--shard"), "{}", text(&o).1);
    }
    let gaps = [
        ("SLURM_ARRAY_TASK_ID", "7"),
        ("SLURM_ARRAY_TASK_COUNT", "2"),
        ("SLURM_ARRAY_TASK_MIN", "1"),
    ];
    let o = batch(
        &[s(&jobs), "--out", s(&out), "--models", s(&t)],
        &lib,
        &gaps,
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).1.contains("give --shard"), "{}", text(&o).1);
    assert!(!out.exists());
}

/// A shard killed (SIGKILL, as a pre-empted Slurm task's last signal) in the
/// middle of a slow job: the job's folder does not exist, only its hidden
/// partial folder; `--status` calls it interrupted; the next run skips the
/// finished job and redoes the killed one, whole.
#[test]
fn a_job_killed_midway_leaves_no_output_and_is_redone() {
    let Some(lib) = ort_lib() else { return };
    let dir = tempfile::tempdir().unwrap();
    source_video(&dir.path().join("v.mp4"), 6);
    let jobs = dir.path().join("jobs.jsonl");
    // 400 sampling steps of the tiny model: several seconds on a CPU.
    std::fs::write(
        &jobs,
        "{\"id\": \"fast\", \"video\": \"v.mp4\", \"query\": [32, 32], \"steps\": 1, \"pad_short\": true}\n\
         {\"id\": \"slow\", \"video\": \"v.mp4\", \"query\": [32, 32], \"steps\": 400, \"pad_short\": true}\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let t = tiny();
    let args = [s(&jobs), "--out", s(&out), "--models", s(&t)];
    let mut child = Command::new(BIN)
        .arg("batch")
        .args(args)
        .env("ORT_DYLIB_PATH", &lib)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let status_file = out.join("status/0-of-1.jsonl");
    let started = Instant::now();
    loop {
        let text = std::fs::read_to_string(&status_file).unwrap_or_default();
        if text.contains(r#""id":"slow","index":1,"shard":"0/1","event":"started""#) {
            break;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the shard ended before the slow job started"
        );
        assert!(started.elapsed() < Duration::from_secs(120), "{text}");
        std::thread::sleep(Duration::from_millis(50));
    }
    // Into the sampling loop, then the kill.
    std::thread::sleep(Duration::from_millis(1500));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the slow job ended before the kill; make it slower"
    );
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(out.join("fast/proxy.mp4").is_file());
    assert!(!out.join("slow").exists());
    assert!(out.join(".slow.partial").is_dir());
    let o = batch(&["--status", s(&out)], &lib, &[]);
    let (stdout, _) = text(&o);
    assert!(
        stdout.contains("2 jobs: 1 done, 0 failed, 1 interrupted"),
        "{stdout}"
    );
    assert!(stdout.contains("interrupted: slow: started "), "{stdout}");
    let o = batch(&args, &lib, &[]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("1 done, 0 failed, 1 skipped of 2 jobs"),
        "{stdout}"
    );
    assert_eq!(frames(&out.join("slow/proxy.mp4")), 6);
    assert!(!out.join(".slow.partial").exists());
    let r = records(&out);
    assert_eq!(count(&r, "slow", "started"), 2);
    assert_eq!(count(&r, "slow", "done"), 1);
    assert_eq!(count(&r, "fast", "skipped"), 1);
}

/// A points job resumes in its partial folder: a point whose proxy an
/// interrupted attempt finished is not generated again (its file is kept as
/// it is), the others are, and the folder is published whole.
#[test]
fn a_points_job_resumes_its_finished_points() {
    let Some(lib) = ort_lib() else { return };
    let dir = tempfile::tempdir().unwrap();
    source_video(&dir.path().join("v.mp4"), 6);
    std::fs::write(
        dir.path().join("points.json"),
        r#"{"frame_index": 0, "groups": {"g": [[20, 20], [44, 40]]}}"#,
    )
    .unwrap();
    let jobs = dir.path().join("jobs.jsonl");
    std::fs::write(
        &jobs,
        r#"{"id": "pts", "video": "v.mp4", "points": "points.json", "steps": 1, "cfg": 1, "pad_short": true}"#,
    )
    .unwrap();
    let out = dir.path().join("out");
    // What a killed attempt left: point 0's proxy, and a writer's temporary.
    let partial = out.join(".pts.partial/proxies");
    std::fs::create_dir_all(&partial).unwrap();
    std::fs::write(partial.join("g-0.mp4"), "finished before").unwrap();
    std::fs::write(partial.join(".g-1.mp4.x7Yz.partial"), "cut").unwrap();
    let t = tiny();
    let o = batch(&[s(&jobs), "--out", s(&out), "--models", s(&t)], &lib, &[]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert_eq!(
        stdout.matches("skipped: its outputs exist").count(),
        1,
        "{stdout}"
    );
    let proxies = out.join("pts/proxies");
    assert_eq!(
        std::fs::read_to_string(proxies.join("g-0.mp4")).unwrap(),
        "finished before"
    );
    assert_eq!(frames(&proxies.join("g-1.mp4")), 6);
    assert_eq!(std::fs::read_dir(&proxies).unwrap().count(), 2);
    assert!(!out.join(".pts.partial").exists());
}
