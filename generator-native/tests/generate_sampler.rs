//! The generation core against independent references: the schedule against
//! a table from `fixtures/schedule_table.py` and closed forms, the sampler
//! through ONNX Runtime against the oracle graph of `export/make_oracle.py`,
//! and the manifest's and graph checks' error messages.
//!
//! Tests that run a graph need the ONNX Runtime library: `$ORT_DYLIB_PATH`, or
//! `.ort/onnxruntime/capi/` or the venv `.ort/venv` in the workspace, or pip's
//! user site (`scripts/setup-ort.sh`). Without one they print a line and pass.

mod common;

use std::path::Path;

use common::{fixtures, ort_lib};

use ndarray::{s, Array4, Axis};
use proxypose::generate::manifest::Manifest;
use proxypose::generate::onnx::{OnnxVelocity, Runtime};
use proxypose::generate::sampler::{gaussian_noise, Sampler};
use proxypose::generate::schedule::Schedule;
use proxypose::generate::GenerateError;

/// The oracle's `K`: its velocity is `(x − (X0 + K y))/σ`.
const K: f32 = 0.1;

fn runtime() -> Option<Runtime> {
    ort_lib().map(|p| Runtime::load(&p).expect("load ONNX Runtime"))
}

/// The oracle's clean latent, by the formula `make_oracle.py` uses.
fn oracle_x0(dims: [usize; 4]) -> Array4<f32> {
    Array4::from_shape_fn(dims, |(c, f, h, w)| {
        let a = 0.37 * c as f64 + 0.91 * f as f64 + 1.3 * h as f64 + 0.53 * w as f64 + 0.1;
        (0.8 * a.sin()) as f32
    })
}

fn max_abs_diff(a: &Array4<f32>, b: &Array4<f32>) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn schedule_matches_independent_table() {
    let text = std::fs::read_to_string(fixtures().join("schedule_table.json")).unwrap();
    let cases: serde_json::Value = serde_json::from_str(&text).unwrap();
    let cases = cases.as_array().unwrap();
    assert!(cases.len() >= 5);
    for case in cases {
        let steps = case["steps"].as_u64().unwrap() as usize;
        let shift = case["shift"].as_f64().unwrap() as f32;
        let offset = case["offset"].as_f64().unwrap() as f32;
        let sched = Schedule::new(steps, shift, offset).unwrap();
        let rows = case["rows"].as_array().unwrap();
        assert_eq!(rows.len(), sched.len());
        for (st, row) in sched.steps().zip(rows) {
            let at = format!("steps {steps}, shift {shift}, step {}", st.index);
            let close = |got: f32, key: &str, tol: f32| {
                let want = row[key].as_f64().unwrap() as f32;
                assert!((got - want).abs() <= tol, "{at}: {key} {got} vs {want}");
            };
            // numpy works in float32 throughout, the Rust side in f64 rounded
            // once: a few ulps apart at most.
            close(st.sigma, "sigma", 1e-6);
            close(st.sigma_next, "sigma_next", 1e-6);
            close(st.timestep, "timestep", 1e-3);
            close(st.first_timestep, "first_timestep", 1e-3);
            let idx = row["first_index"].as_u64().unwrap() as usize;
            match st.first_index {
                Some(i) => assert_eq!(i, idx, "{at}: first_index"),
                // Clean: the table's argmin still names some entry, but the
                // first frame is not noised at all.
                None => assert_eq!(st.first_timestep, 0.0, "{at}"),
            }
        }
    }
}

#[test]
fn wan_50_matches_closed_form() {
    // σ_i = 5 (1 − i/50) / (1 + 4 (1 − i/50)) = 5 (50 − i) / (250 − 4 i).
    let sched = Schedule::wan(50).unwrap();
    for st in sched.steps() {
        let i = st.index as f64;
        let sigma = 5.0 * (50.0 - i) / (250.0 - 4.0 * i);
        assert!((f64::from(st.sigma) - sigma).abs() < 1e-7, "step {i}");
        assert!((f64::from(st.timestep) - 1000.0 * sigma).abs() < 1e-4);
        let first = (1000.0 * sigma - 500.0).max(0.0);
        assert!((f64::from(st.first_timestep) - first).abs() < 1e-4);
        if let Some(j) = st.first_index {
            // Nearest entry by brute force over the closed form.
            let sj = |j: usize| 5.0 * (50.0 - j as f64) / (250.0 - 4.0 * j as f64);
            let best = (0..50)
                .min_by(|&a, &b| {
                    let da = (1000.0 * sj(a) - first).abs();
                    let db = (1000.0 * sj(b) - first).abs();
                    da.partial_cmp(&db).unwrap()
                })
                .unwrap();
            assert_eq!(j, best, "step {i}");
        }
    }
    // σ falls below 0.5 (timestep 500) after step 41 of 50: from there on the
    // first frame is clean.
    let clean: Vec<_> = sched.steps().filter(|s| s.first_index.is_none()).collect();
    assert_eq!(clean.first().unwrap().index, 42);
}

/// Samples the oracle with guidance `cfg` and checks the end point
/// `X0 + cfg·K·y` (frames ≥ 1) and the clean first frame.
fn run_oracle(rt: &Runtime, cfg: f32, y_scale: f32) {
    let manifest = Manifest::load(&fixtures().join("oracle")).unwrap();
    assert_eq!(manifest.scheduler.steps, 50);
    let dims = manifest.latent.dims();
    let mut model = OnnxVelocity::new(rt, &manifest, 1).unwrap();
    let s = manifest.scheduler;
    let sampler = Sampler::new(
        Schedule::new(s.steps, s.shift, s.first_frame_offset).unwrap(),
        cfg,
    )
    .unwrap();
    let x0 = oracle_x0(dims);
    let y = gaussian_noise(dims, 99) * y_scale;
    let first_clean = x0.index_axis(Axis(1), 0).to_owned();
    let seed = 1234;
    let noise = gaussian_noise(dims, seed);
    let want = &x0 + &(&y * (cfg * K));
    let rest = |a: ndarray::ArrayView4<'_, f32>| a.slice_move(s![.., 1.., .., ..]).to_owned();
    let mut steps = 0;
    let out = sampler
        .sample(&mut model, &y, first_clean.view(), seed, |st, x| {
            assert_eq!(st.index, steps);
            steps += 1;
            // With the exact velocity every Euler step stays on the straight
            // path from the noise to the target: x = (1 − σ) x0 + σ ε.
            let on_path = &want * (1.0 - st.sigma_next) + &noise * st.sigma_next;
            let err = max_abs_diff(&rest(x), &rest(on_path.view()));
            assert!(
                err < 1e-4,
                "cfg {cfg}, y×{y_scale}, step {}: off the path by {err}",
                st.index
            );
        })
        .unwrap();
    assert_eq!(steps, 50);
    let err = max_abs_diff(&rest(out.view()), &rest(want.view()));
    assert!(err < 1e-4, "cfg {cfg}, y×{y_scale}: max error {err}");
    assert_eq!(out.index_axis(Axis(1), 0), first_clean);
    // Same seed, same bytes.
    let again = sampler
        .sample(&mut model, &y, first_clean.view(), seed, |_, _| {})
        .unwrap();
    assert_eq!(out, again);
}

#[test]
fn oracle_recovers_x0_without_guidance() {
    let Some(rt) = runtime() else { return };
    run_oracle(&rt, 1.0, 0.0);
    run_oracle(&rt, 1.0, 1.0);
}

#[test]
fn oracle_with_guidance_combines_branches() {
    let Some(rt) = runtime() else { return };
    // y = 0: both branches agree and guidance changes nothing.
    run_oracle(&rt, 3.0, 0.0);
    // y ≠ 0: only the conditional branch sees y, so the result moves by
    // 3 K y; had the unconditional pass seen y too it would move by K y, and
    // with the branches swapped by −K y.
    run_oracle(&rt, 3.0, 1.0);
}

/// A copy of the oracle folder with its manifest edited by `edit`.
fn edited_oracle(edit: impl FnOnce(&mut serde_json::Value)) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let src = fixtures().join("oracle");
    std::fs::copy(src.join("velocity.onnx"), dir.path().join("velocity.onnx")).unwrap();
    let text = std::fs::read_to_string(src.join("manifest.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    edit(&mut v);
    std::fs::write(dir.path().join("manifest.json"), v.to_string()).unwrap();
    dir
}

/// An edit of a manifest's JSON, as a test case.
type Edit = Box<dyn FnOnce(&mut serde_json::Value)>;

fn manifest_error(edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let dir = edited_oracle(edit);
    match Manifest::load(dir.path()) {
        Ok(_) => panic!("the edited manifest was accepted"),
        Err(e @ GenerateError::Manifest { .. }) => e.to_string(),
        Err(e) => panic!("not a manifest error: {e}"),
    }
}

#[test]
fn broken_manifests_say_what_is_wrong() {
    let e = Manifest::load(Path::new("/nonexistent/models")).unwrap_err();
    assert!(e.to_string().contains("cannot read"), "{e}");

    let cases: Vec<(Edit, &str)> = vec![
        (
            Box::new(|v| v["format"] = "proxypose.models/9".into()),
            "proxypose.models/1",
        ),
        (
            Box::new(|v| v["graphs"]["velocity"]["file"] = "missing.onnx".into()),
            "graphs.velocity.file",
        ),
        (
            Box::new(|v| {
                let g = v["graphs"]["velocity"].clone();
                v["graphs"] = serde_json::json!({ "dit": g });
            }),
            "no \"velocity\" graph",
        ),
        (
            Box::new(|v| {
                v["graphs"]["velocity"]["inputs"][0]["shape"] = serde_json::json!([16, 13, 8, 4])
            }),
            "graphs.velocity.inputs[0] (\"x\"",
        ),
        (
            Box::new(|v| v["graphs"]["velocity"]["inputs"][2]["shape"] = serde_json::json!([2])),
            "expected 1",
        ),
        (
            Box::new(|v| v["graphs"]["velocity"]["inputs"][1]["dtype"] = "float16".into()),
            "float16 is not supported yet",
        ),
        (
            Box::new(|v| v["graphs"]["velocity"]["inputs"][3]["dtype"] = "float64".into()),
            "unknown variant `float64`",
        ),
        (
            Box::new(|v| v["scheduler"]["shfit"] = 3.0.into()),
            "unknown field `shfit`",
        ),
        (
            Box::new(|v| v["scheduler"]["steps"] = 0.into()),
            "scheduler.steps",
        ),
        (Box::new(|v| v["latent"]["frames"] = 0.into()), "latent"),
        (
            Box::new(|v| {
                v["graphs"]["velocity"]["inputs"]
                    .as_array_mut()
                    .unwrap()
                    .pop();
            }),
            "takes 4",
        ),
        (
            Box::new(|v| v["graphs"]["velocity"]["inputs"][1]["name"] = "x".into()),
            "used twice",
        ),
    ];
    for (edit, want) in cases {
        let e = manifest_error(edit);
        assert!(e.contains(want), "{e:?} does not mention {want:?}");
        assert!(e.contains("manifest.json"), "{e:?} does not name the file");
    }

    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("manifest.json"), "{\"format\": ").unwrap();
    let e = Manifest::load(dir.path()).unwrap_err().to_string();
    assert!(e.contains("line 1"), "{e}");

    // Omitted scheduler settings take the released pipeline's.
    let dir = edited_oracle(|v| {
        v.as_object_mut().unwrap().remove("scheduler");
    });
    let m = Manifest::load(dir.path()).unwrap();
    assert_eq!(
        (
            m.scheduler.steps,
            m.scheduler.shift,
            m.scheduler.first_frame_offset,
            m.scheduler.cfg
        ),
        (50, 5.0, 500.0, 3.0)
    );
}

#[test]
fn graph_that_does_not_match_its_manifest_is_refused() {
    let Some(rt) = runtime() else { return };
    let cases: Vec<(Edit, &[&str])> = vec![
        (
            Box::new(|v| v["graphs"]["velocity"]["inputs"][0]["name"] = "latents".into()),
            &["\"latents\" is not in the graph", "\"x\""],
        ),
        (
            // Same element count, so the manifest is fine; the graph's rank is 4.
            Box::new(|v| {
                v["graphs"]["velocity"]["inputs"][1]["shape"] = serde_json::json!([1, 16, 13, 8, 8])
            }),
            &["input \"y\" has shape [16, 13, 8, 8] in the graph"],
        ),
        (
            Box::new(|v| v["graphs"]["velocity"]["outputs"][0]["name"] = "v".into()),
            &["output \"v\" is not in the graph"],
        ),
        (
            Box::new(|v| v["graphs"]["velocity"]["inputs"][3]["shape"] = serde_json::json!([])),
            &[
                "input \"first_timestep\" has shape [1] in the graph",
                "[] in the manifest",
            ],
        ),
    ];
    for (edit, wants) in cases {
        let dir = edited_oracle(edit);
        let m = Manifest::load(dir.path()).unwrap();
        let e = OnnxVelocity::new(&rt, &m, 1).unwrap_err();
        assert!(matches!(e, GenerateError::Graph { .. }), "{e}");
        let e = e.to_string();
        for w in wants {
            assert!(e.contains(w), "{e:?} does not mention {w:?}");
        }
        assert!(e.contains("velocity.onnx"), "{e:?}");
    }

    // Not an ONNX file at all.
    let dir = edited_oracle(|_| {});
    std::fs::write(dir.path().join("velocity.onnx"), b"not a graph").unwrap();
    let m = Manifest::load(dir.path()).unwrap();
    let e = OnnxVelocity::new(&rt, &m, 1).unwrap_err().to_string();
    assert!(e.contains("cannot load"), "{e}");
}

#[test]
fn missing_or_bad_library_is_an_error() {
    let e = Runtime::load(Path::new("/nonexistent/libonnxruntime.so.1.31.1")).unwrap_err();
    assert!(matches!(e, GenerateError::Runtime(_)), "{e}");
    assert!(e.to_string().contains("no such file"), "{e}");
    // A file that is not a shared library: dlopen fails, or (if another test
    // loaded the real one first) the one-library-per-process rule refuses it.
    let e = Runtime::load(&fixtures().join("oracle/manifest.json")).unwrap_err();
    assert!(matches!(e, GenerateError::Runtime(_)), "{e}");
}
