//! The browser API (`src/wasm.rs`) inside WebAssembly: every exported binding
//! called with real JS values (objects made by `JSON.parse`, as a page makes
//! them) and its JS result read back, on proxy videos made by the crate's own
//! renderer. Each result is also computed with the native (non-binding) Rust
//! API in the same wasm instance and the two must agree to 1e-6.
//!
//! wasm32 only; run with wasm-bindgen-cli's runner (Node.js):
//! `CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUNNER=wasm-bindgen-test-runner
//! cargo test --release --target wasm32-unknown-unknown -p proxypose-solver --test wasm_bindings`
//! (`scripts/test-web.sh` does). On the host this file is empty.
#![cfg(target_arch = "wasm32")]

use nalgebra::{Vector2, Vector3};
use serde::Deserialize;
use serde_json::json;
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use wasm_bindgen_test::wasm_bindgen_test;

use proxypose_solver::math;
use proxypose_solver::metrics::{evaluate, mask_excluding, EvalOptions, Metrics};
use proxypose_solver::pose::{rotation_angle, so3_exp};
use proxypose_solver::refine::SmoothOptions;
use proxypose_solver::synth::rgb_to_i420;
use proxypose_solver::track::{TrackResult, Tracker, TrackerOptions};
use proxypose_solver::wasm::{self as api, JsTracker};
mod golden_rgb;
mod golden_track;
mod synth_seq;

use proxypose_solver::{
    bundle_tracks, canonical_pose, chain_tracks, option_table, render, track_csv, track_json,
    track_tum, AntiAlias, CameraSpec, CropResize, Cube, Face, FrameRate, Intrinsics, Pose,
    RgbImage, TrackFile, TrackSettings, Yuv420Ref, YuvColour,
};

// ---------------------------------------------------------------- helpers

/// Agreement required between a binding's result and the native computation.
const NATIVE_TOL: f64 = 1e-6;

/// A JS value as a page would pass it: `JSON.parse` of the text.
fn js(v: serde_json::Value) -> JsValue {
    js_sys::JSON::parse(&v.to_string()).expect("JSON.parse")
}

/// `JSON.stringify` of a JS value, parsed natively (what a download writes).
fn stringify(v: &JsValue) -> serde_json::Value {
    let text: String = js_sys::JSON::stringify(v).expect("JSON.stringify").into();
    serde_json::from_str(&text).expect("JSON.stringify gives JSON")
}

fn from_js<T: for<'de> Deserialize<'de>>(v: &JsValue) -> T {
    serde_wasm_bindgen::from_value(v.clone()).expect("result has the documented shape")
}

/// The message of a thrown JS value (a `JsError` arrives as a JS `Error`).
fn message(v: JsValue) -> String {
    match v.dyn_into::<js_sys::Error>() {
        Ok(e) => e.message().into(),
        Err(v) => panic!("thrown value is not an Error: {v:?}"),
    }
}

fn ok<T>(r: Result<T, JsError>) -> T {
    r.unwrap_or_else(|e| panic!("binding failed: {}", message(e.into())))
}

/// The error message of a call that must fail (an `Err`, not a trap).
fn err<T>(r: Result<T, JsError>) -> String {
    match r {
        Ok(_) => panic!("expected an error"),
        Err(e) => message(e.into()),
    }
}

fn rgba(img: &RgbImage) -> Vec<u8> {
    img.data
        .chunks_exact(3)
        .flat_map(|p| [p[0], p[1], p[2], 255])
        .collect()
}

fn max_abs_diff<'a>(
    a: impl IntoIterator<Item = &'a f64>,
    b: impl IntoIterator<Item = &'a f64>,
) -> f64 {
    let (a, b): (Vec<f64>, Vec<f64>) = (
        a.into_iter().copied().collect(),
        b.into_iter().copied().collect(),
    );
    assert_eq!(a.len(), b.len(), "length mismatch");
    a.iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn flat(r: &[[f64; 3]; 3]) -> Vec<f64> {
    r.iter().flatten().copied().collect()
}

fn opt(v: Option<f64>) -> Vec<f64> {
    v.into_iter().collect()
}

/// Two track documents describe the same track to within `tol`: every
/// number (poses, per-frame poses, corners, RMS, uncertainties, camera,
/// registration) and every label.
fn assert_docs_close(a: &TrackFile, b: &TrackFile, tol: f64) {
    assert_eq!(a.format, b.format);
    assert_eq!(a.init, b.init);
    assert_eq!(a.smoothed, b.smoothed);
    assert_eq!(
        (a.intrinsics.width, a.intrinsics.height),
        (b.intrinsics.width, b.intrinsics.height)
    );
    let ka = [
        a.intrinsics.fx,
        a.intrinsics.fy,
        a.intrinsics.cx,
        a.intrinsics.cy,
    ];
    let kb = [
        b.intrinsics.fx,
        b.intrinsics.fy,
        b.intrinsics.cx,
        b.intrinsics.cy,
    ];
    assert!(max_abs_diff(&ka, &kb) <= tol, "intrinsics {ka:?} vs {kb:?}");
    assert!((a.cube_edge - b.cube_edge).abs() <= tol);
    assert_eq!(a.query.is_some(), b.query.is_some());
    if let (Some(qa), Some(qb)) = (a.query, b.query) {
        assert!(max_abs_diff(&qa, &qb) <= tol, "query {qa:?} vs {qb:?}");
    }
    assert!(max_abs_diff(&a.registration_px, &b.registration_px) <= tol);
    assert!((a.silhouette_shift_px - b.silhouette_shift_px).abs() <= tol);
    assert_eq!(a.frames.len(), b.frames.len());
    for (fa, fb) in a.frames.iter().zip(&b.frames) {
        let i = fa.index;
        assert_eq!(fa.index, fb.index);
        assert_eq!(fa.status, fb.status, "frame {i}");
        assert_eq!(fa.faces, fb.faces, "frame {i}");
        assert_eq!(fa.suspect, fb.suspect, "frame {i}");
        let d = [
            max_abs_diff(&flat(&fa.r), &flat(&fb.r)),
            max_abs_diff(&fa.t, &fb.t),
            max_abs_diff(&opt(fa.rms_px), &opt(fb.rms_px)),
            max_abs_diff(&opt(fa.rot_std_deg), &opt(fb.rot_std_deg)),
            max_abs_diff(
                &fa.r_frame.as_ref().map(flat).unwrap_or_default(),
                &fb.r_frame.as_ref().map(flat).unwrap_or_default(),
            ),
            max_abs_diff(
                &fa.t_frame.unwrap_or_default(),
                &fb.t_frame.unwrap_or_default(),
            ),
        ];
        assert!(d.iter().all(|&x| x <= tol), "frame {i}: differences {d:?}");
        assert_eq!(fa.corners.len(), fb.corners.len(), "frame {i}");
        for (ca, cb) in fa.corners.iter().zip(&fb.corners) {
            assert_eq!(
                (&ca.face, &ca.color, ca.refined),
                (&cb.face, &cb.color, cb.refined)
            );
            let pa: Vec<f64> = ca.corners.iter().flatten().copied().collect();
            let pb: Vec<f64> = cb.corners.iter().flatten().copied().collect();
            assert!(max_abs_diff(&pa, &pb) <= tol, "frame {i} face {}", ca.face);
        }
    }
}

/// Largest rotation (degrees) and translation (scene units) error of a
/// document's poses against the truth.
fn pose_errors(doc: &TrackFile, truth: &[Pose]) -> (f64, f64) {
    assert_eq!(doc.frames.len(), truth.len());
    doc.frames
        .iter()
        .zip(truth)
        .fold((0.0, 0.0), |(er, et), (f, p)| {
            let q = Pose::from_rows(f.r, f.t);
            (
                er.max(rotation_angle(&q.r, &p.r).to_degrees()),
                et.max((q.t - p.t).norm()),
            )
        })
}

// ---------------------------------------------------------------- scenes

const W: u32 = 512;
const H: u32 = 384;
const FOV_DEG: f64 = 50.0;
const FRAMES: usize = 16;
const QUERY: [f64; 2] = [225.0, 200.0];

fn camera() -> (Intrinsics, Cube) {
    let k = Intrinsics::from_fov_deg(W, H, FOV_DEG).unwrap();
    (k, Cube::for_image(H, k.fy))
}

/// The cube's rigid motion in camera coordinates relative to frame 1:
/// a steady turn about a tilted axis with a wobble, and a drift.
fn motion(n: usize) -> Pose {
    let s = n as f64;
    let axis = Vector3::new(0.3, 1.0, 0.2).normalize();
    let w = axis * (1.5f64.to_radians() * s) + Vector3::new(0.0, 0.0, 0.1 * math::sin(s / 5.0));
    Pose::new(
        so3_exp(&w),
        Vector3::new(
            0.03 * math::sin(s / 5.0),
            0.02 * math::sin(s / 4.0),
            0.08 * math::sin(s / 9.0),
        ),
    )
}

/// A proxy video: the true poses and the rendered frames (2×2
/// supersampled, as the released renderer).
struct Video {
    poses: Vec<Pose>,
    frames: Vec<RgbImage>,
}

impl Video {
    fn new(poses: Vec<Pose>) -> Video {
        let (k, cube) = camera();
        for (n, p) in poses.iter().enumerate() {
            for v in cube.vertices() {
                let x = k.project(&p.apply(&v));
                assert!(
                    x.x > 8.0 && x.y > 8.0 && x.x < f64::from(W) - 8.0 && x.y < f64::from(H) - 8.0,
                    "scene set-up: frame {n} leaves the image"
                );
            }
        }
        let frames = poses
            .iter()
            .map(|p| render(&cube, p, &k, AntiAlias::Supersample(2)))
            .collect();
        Video { poses, frames }
    }
}

/// The proxy of query `QUERY`: canonical first frame, then `motion`, the
/// cube turning about its own centre.
fn main_video() -> Video {
    let (k, _) = camera();
    let p0 = canonical_pose(&k, Vector2::new(QUERY[0], QUERY[1]));
    Video::new(
        (0..FRAMES)
            .map(|n| {
                let m = motion(n);
                Pose::new(m.r * p0.r, p0.t + m.t)
            })
            .collect(),
    )
}

/// The proxy of a second query pixel on the same rigid surface, whose true
/// depth is `scale` times the first's: it moves rigidly with the first
/// cube, and is drawn at unit depth (pose `(R, t / scale)`), as generated.
fn second_video(first: &Video, query: [f64; 2], scale: f64) -> Video {
    let (k, _) = camera();
    let p0 = canonical_pose(&k, Vector2::new(query[0], query[1]));
    let real0 = Pose::new(p0.r, p0.t * scale);
    let first_inv = first.poses[0].inverse();
    Video::new(
        first
            .poses
            .iter()
            .map(|p| {
                let real = p.compose(&first_inv).compose(&real0);
                Pose::new(real.r, real.t / scale)
            })
            .collect(),
    )
}

fn config(query: [f64; 2]) -> JsValue {
    js(json!({ "fov_deg": FOV_DEG, "query": query }))
}

/// Tracks a video through the binding: pushes RGBA frames, checks each
/// push report, and returns the tracker and the `finish()` document.
fn track_js(video: &Video, cfg: JsValue) -> (JsTracker, JsValue) {
    #[derive(Deserialize)]
    struct Report {
        index: usize,
        status: String,
        faces: usize,
        rms_px: Option<f64>,
    }
    let mut t = ok(JsTracker::new(W, H, cfg));
    let mut rms_sum = 0.0;
    for (i, f) in video.frames.iter().enumerate() {
        let r: Report = from_js(&ok(t.push(&rgba(f), W, H)));
        assert_eq!(r.index, i);
        assert_eq!(r.status, "detected", "frame {i}");
        assert!((1..=3).contains(&r.faces), "frame {i}: {} faces", r.faces);
        let rms = r.rms_px.expect("a detected frame has an RMS");
        assert!(rms < 1.5, "frame {i}: RMS {rms} px");
        rms_sum += rms;
    }
    let mean_rms = rms_sum / video.frames.len() as f64;
    assert!(mean_rms < 0.4, "mean RMS {mean_rms} px");
    assert_eq!(t.frames(), video.frames.len());
    let doc = ok(t.finish());
    (t, doc)
}

/// The same track through the native API (RGB frames, no JS anywhere).
fn track_native(video: &Video, query: [f64; 2], opts: TrackerOptions) -> TrackResult {
    let (k, cube) = camera();
    let mut t = Tracker::new(k, cube, Some(query), opts).unwrap();
    for f in &video.frames {
        t.push(&f.as_frame()).unwrap();
    }
    t.finish().unwrap()
}

// ---------------------------------------------------------------- tests

/// The wasm32 build tracks the fixed runs of tests/golden_track bit for bit
/// as the native build did when it wrote `golden.txt` (`tests/bit_parity.rs`
/// checks the native side): the page's tracks are the command line's.
#[wasm_bindgen_test]
fn tracks_are_bit_identical_to_the_native_build() {
    if let Err(report) = golden_track::check(&golden_track::run_all()) {
        panic!("the wasm32 build's track differs from the native build's:\n{report}");
    }
}

/// The wasm32 build converts YUV to RGB with the native build's bytes
/// (tests/golden_rgb): the SIMD128 kernel where the build has it, the
/// portable passes where not.
#[wasm_bindgen_test]
fn conversions_are_bit_identical_to_the_native_build() {
    if let Err(report) = golden_rgb::check(&golden_rgb::lines()) {
        panic!("the wasm32 build's conversion differs from the native build's:\n{report}");
    }
}

#[wasm_bindgen_test]
fn tracker_tracks_rendered_motion_and_matches_native() {
    let video = main_video();
    let cfg = js(json!({
        "fov_deg": FOV_DEG,
        "query": QUERY,
        "tracker": { "rematch_factor": 4.0, "smooth": { "w_at": 2e5 } },
    }));
    let (t, doc_js) = track_js(&video, cfg);
    let doc: TrackFile = from_js(&doc_js);
    doc.validate().unwrap();
    assert_eq!(doc.format, "proxypose.track/1");
    assert!(doc.smoothed);
    assert_eq!(doc.query, Some(QUERY));
    let (k, cube) = camera();
    assert!(
        (doc.intrinsics.fx - k.fx).abs() < 1e-9,
        "fov_deg was not applied"
    );
    assert!((doc.cube_edge - cube.edge).abs() < 1e-12);
    assert!(doc
        .frames
        .iter()
        .all(|f| !f.corners.is_empty() && f.r_frame.is_some()));

    let (rot, trans) = pose_errors(&doc, &video.poses);
    assert!(
        rot < 0.5 && trans < 8e-3,
        "max errors {rot:.3} deg, {trans:.5}"
    );

    // The same computation natively, with the options the config names.
    let mut opts = TrackerOptions {
        rematch_factor: 4.0,
        ..Default::default()
    };
    opts.smooth = Some(SmoothOptions {
        w_at: 2e5,
        ..Default::default()
    });
    let native = TrackFile::from_result(&track_native(&video, QUERY, opts));
    assert_docs_close(&doc, &native, NATIVE_TOL);
    // Default options differ (w_at), so the config is really read.
    let default = TrackFile::from_result(&track_native(&video, QUERY, TrackerOptions::default()));
    let d = max_abs_diff(
        doc.frames.iter().flat_map(|f| &f.t),
        default.frames.iter().flat_map(|f| &f.t),
    );
    assert!(
        d > 1e-9,
        "the smoothing weight in the config made no difference"
    );

    // `JSON.stringify` of the result is the native file.
    let file: TrackFile = serde_json::from_value(stringify(&doc_js)).unwrap();
    let native_file: TrackFile =
        serde_json::from_str(&serde_json::to_string(&native).unwrap()).unwrap();
    assert_docs_close(&file, &native_file, NATIVE_TOL);
    // `track()` returns the finished document again.
    let again: TrackFile = from_js(&ok(t.track()));
    assert_docs_close(&again, &doc, 0.0);
}

#[wasm_bindgen_test]
fn query_is_detected_when_the_config_leaves_it_out() {
    let video = main_video();
    let (_, doc_js) = track_js(&video, js(json!({ "fov_deg": FOV_DEG })));
    let doc: TrackFile = from_js(&doc_js);
    assert_eq!(stringify(&doc_js)["init"], "detected");
    let q = doc.query.expect("the query found in frame 1");
    assert!(
        (q[0] - QUERY[0]).abs() < 0.5 && (q[1] - QUERY[1]).abs() < 0.5,
        "{q:?}"
    );
    let (rot, _) = pose_errors(&doc, &video.poses);
    assert!(rot < 0.5, "max rotation error {rot:.3} deg");
}

#[wasm_bindgen_test]
fn bad_options_and_inputs_are_errors_not_panics() {
    // Settings objects that cannot be used.
    let e = err(JsTracker::new(W, H, js(json!({ "fov_deg": "wide" }))));
    assert!(e.contains("tracker settings"), "{e}");
    let e = err(JsTracker::new(W, H, js(json!({ "fov_deg": -10.0 }))));
    assert!(e.contains("field of view"), "{e}");
    let e = err(JsTracker::new(W, H, js(json!({ "cube_edge": 0.0 }))));
    assert!(e.contains("cube_edge"), "{e}");
    let e = err(JsTracker::new(
        W,
        H,
        js(json!({ "tracker": { "smooth": { "w_at": "x" } } })),
    ));
    assert!(e.contains("tracker settings"), "{e}");
    let e = err(JsTracker::new(W, H, js(json!({ "query": [1.0] }))));
    assert!(e.contains("tracker settings"), "{e}");
    let nan = js_sys::Object::new();
    js_sys::Reflect::set(&nan, &"focal_px".into(), &f64::NAN.into()).unwrap();
    assert!(!err(JsTracker::new(W, H, nan.into())).is_empty());
    assert!(!err(JsTracker::new(0, H, JsValue::UNDEFINED)).is_empty());
    assert!(!err(JsTracker::new(W, H, JsValue::from_str("45"))).is_empty());

    // `undefined` and `null` mean defaults.
    ok(JsTracker::new(W, H, JsValue::UNDEFINED));
    let mut t = ok(JsTracker::new(W, H, JsValue::NULL));

    // Frames of the wrong size; finishing with nothing tracked.
    let e = err(t.push(&[0u8; 100], W, H));
    assert!(e.contains("bytes"), "{e}");
    assert!(!err(t.push(&vec![0u8; (W * H * 4) as usize], W + 1, H)).is_empty());
    assert_eq!(t.frames(), 0);
    assert!(!err(t.resmooth(JsValue::NULL)).is_empty());
    assert!(!err(t.track()).is_empty());
    assert!(!err(t.finish()).is_empty());
    assert!(!err(t.finish()).is_empty(), "a second finish must fail too");

    // A finished tracker: no more frames, no second finish, bad weights.
    let video = Video::new(main_video().poses[..3].to_vec());
    let (mut t, _) = track_js(&video, config(QUERY));
    let e = err(t.push(&rgba(&video.frames[0]), W, H));
    assert!(e.contains("finished"), "{e}");
    let e = err(t.finish());
    assert!(e.contains("finished"), "{e}");
    let e = err(t.resmooth(js(json!({ "w_at": "heavy" }))));
    assert!(e.contains("smoothing settings"), "{e}");
    assert!(!err(t.resmooth(js(json!({ "w_at": -1.0 })))).is_empty());
    ok(t.track());

    // The free functions.
    let doc = ok(t.track());
    assert!(!err(api::bundle(js(json!([])), JsValue::NULL)).is_empty());
    let e = err(api::bundle(js(json!({ "not": "a list" })), JsValue::NULL));
    assert!(e.contains("tracks"), "{e}");
    let e = err(api::bundle(
        js_sys::Array::of2(&doc, &doc).into(),
        js(json!({ "smooth": { "w_t": "x" } })),
    ));
    assert!(e.contains("tracker settings"), "{e}");
    let e = err(api::bundle(js_sys::Array::of1(&doc).into(), JsValue::NULL));
    assert!(e.contains("two or more"), "{e}");
    // A track that cannot be bundled is named by its index.
    let mut bare = stringify(&doc);
    for f in bare["frames"].as_array_mut().unwrap() {
        f["corners"] = json!([]);
    }
    let e = err(api::bundle(
        js_sys::Array::of2(&doc, &js(bare)).into(),
        JsValue::NULL,
    ));
    assert!(e.starts_with("track 1: ") && e.contains("corners"), "{e}");
    // The text writers refuse what is not a track document.
    for e in [
        err(api::track_csv_js(js(json!({ "format": "x" })))),
        err(api::track_tum_js(js(json!([])), Some(24.0))),
        err(api::track_json_js(js(json!(null)), JsValue::NULL)),
    ] {
        assert!(e.contains("track"), "{e}");
    }
    let e = err(api::track_json_js(
        doc.clone(),
        js(json!({ "fov_deg": "wide" })),
    ));
    assert!(e.contains("tracker settings"), "{e}");
    let e = err(api::render_canonical(W, H, js(json!({ "fov_deg": 400.0 }))));
    assert!(e.contains("field of view"), "{e}");
    let e = err(api::metrics(
        doc.clone(),
        js(json!({ "frames": [] })),
        JsValue::NULL,
    ));
    assert!(e.contains("ground truth"), "{e}");
    let (k, _) = camera();
    let gt = js(json!({
        "intrinsics": { "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": W, "height": H },
        "frames": [{ "R": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "t": [0.0, 0.0, 1.0] }],
    }));
    let e = err(api::metrics(doc.clone(), gt, JsValue::NULL));
    assert!(e.contains("3 frames"), "{e}");
    let e = err(api::metrics(
        js(json!({ "format": "x" })),
        JsValue::NULL,
        JsValue::NULL,
    ));
    assert!(e.contains("track"), "{e}");
    let e = err(api::proxy_camera(
        1280,
        720,
        2000.0,
        10.0,
        512,
        JsValue::NULL,
    ));
    assert!(e.contains("outside"), "{e}");
}

#[wasm_bindgen_test]
fn resmooth_uses_new_weights_without_detecting_again() {
    let video = main_video();
    let (mut t, first_js) = track_js(&video, config(QUERY));
    let first: TrackFile = from_js(&first_js);
    let mut native = track_native(&video, QUERY, TrackerOptions::default());
    assert_docs_close(&first, &TrackFile::from_result(&native), NATIVE_TOL);

    // Much stiffer motion prior: other poses, same observations.
    let stiff = js(json!({ "w_at": 1e9, "w_ar": 1e9 }));
    let s: TrackFile = from_js(&ok(t.resmooth(stiff)));
    assert!(s.smoothed);
    let moved = max_abs_diff(
        s.frames.iter().flat_map(|f| &f.t),
        first.frames.iter().flat_map(|f| &f.t),
    );
    assert!(
        moved > 1e-4,
        "new weights changed the poses by only {moved}"
    );
    for (a, b) in s.frames.iter().zip(&first.frames) {
        assert_eq!(a.corners, b.corners, "frame {}: corners changed", a.index);
        assert_eq!(a.r_frame, b.r_frame);
        assert_eq!(a.t_frame, b.t_frame);
    }
    let opts = TrackerOptions {
        smooth: Some(SmoothOptions {
            w_at: 1e9,
            w_ar: 1e9,
            ..Default::default()
        }),
        ..Default::default()
    };
    native.resmooth(&opts).unwrap();
    assert_docs_close(&s, &TrackFile::from_result(&native), NATIVE_TOL);
    assert_docs_close(&from_js(&ok(t.track())), &s, 0.0);

    // `null`: no smoothing, the per-frame poses.
    let raw: TrackFile = from_js(&ok(t.resmooth(JsValue::NULL)));
    assert!(!raw.smoothed);
    for f in &raw.frames {
        assert_eq!(Some(f.r), f.r_frame);
        assert_eq!(Some(f.t), f.t_frame);
    }
    let (rot, trans) = pose_errors(&raw, &video.poses);
    assert!(
        rot < 2.0 && trans < 0.012,
        "per-frame errors {rot:.3} deg, {trans:.5}"
    );

    // `{}`: the default weights again give the first result back.
    let back: TrackFile = from_js(&ok(t.resmooth(js(json!({})))));
    assert_docs_close(&back, &first, 1e-9);
}

#[wasm_bindgen_test]
fn bundle_of_two_tracks_recovers_the_depth_scale() {
    const SCALE: f64 = 1.25;
    const QUERY_2: [f64; 2] = [300.0, 180.0];
    let v1 = main_video();
    let v2 = second_video(&v1, QUERY_2, SCALE);
    let (_, d1) = track_js(&v1, config(QUERY));
    let (_, d2) = track_js(&v2, config(QUERY_2));
    let tracks = js_sys::Array::of2(&d1, &d2);

    #[derive(Deserialize)]
    struct Report {
        tracks: Vec<TrackFile>,
        scales: Vec<f64>,
        scale_std: Vec<f64>,
        iterations: usize,
        initial_cost: f64,
        final_cost: f64,
        converged: bool,
        sigma_px: f64,
    }
    let out: Report = from_js(&ok(api::bundle(tracks.into(), js(json!({})))));
    assert_eq!(out.tracks.len(), 2);
    assert_eq!(out.scales[0], 1.0);
    assert!(
        (out.scales[1] - SCALE).abs() < 0.01,
        "scale {} ± {}",
        out.scales[1],
        out.scale_std[1]
    );
    assert!(out.converged && out.iterations > 0);
    assert!(out.final_cost <= out.initial_cost && out.sigma_px < 0.5);
    for (doc, video) in out.tracks.iter().zip([&v1, &v2]) {
        assert!(doc.smoothed);
        let (rot, trans) = pose_errors(doc, &video.poses);
        assert!(
            rot < 0.3 && trans < 5e-3,
            "bundled errors {rot:.3} deg, {trans:.5}"
        );
    }

    // Natively: the solver's one bundle function on the same documents, in
    // the same wasm instance.
    let docs: [TrackFile; 2] = [from_js(&d1), from_js(&d2)];
    let results: Vec<TrackResult> = docs.iter().map(TrackFile::to_result).collect();
    let native = bundle_tracks(&results, &TrackerOptions::default()).unwrap();
    assert!(max_abs_diff(&out.scales, &native.scales) <= NATIVE_TOL);
    assert!(max_abs_diff(&out.scale_std, &native.scale_std) <= NATIVE_TOL);
    assert_eq!(out.iterations, native.iterations);
    for (doc, want) in out.tracks.iter().zip(native.documents()) {
        assert_docs_close(doc, &want, NATIVE_TOL);
        assert_eq!(doc.bundle, want.bundle);
    }
    let b = out.tracks[1].bundle.expect("a bundled document says so");
    assert_eq!((b.track, b.tracks), (1, 2));
    assert!((b.depth_scale - out.scales[1]).abs() <= NATIVE_TOL);
    // The tracker options reach the adjustment: another prior, another result.
    let stiff: Report = from_js(&ok(api::bundle(
        js_sys::Array::of2(&d1, &d2).into(),
        js(json!({ "smooth": { "w_at": 1e9 } })),
    )));
    assert!((stiff.scales[1] - out.scales[1]).abs() > 1e-9);
}

/// Two generation windows of one video, chained through the binding: the
/// solver's one chain function, the same document natively, every frame
/// with its window, and the whole motion recovered.
#[wasm_bindgen_test]
fn chain_of_two_windows_is_the_native_chain() {
    let video = main_video();
    let (k, _) = camera();
    let split = 7;
    // Window 1 re-canonicalised at the true centre's pixel at its first
    // frame, at unit depth there.
    let ps = video.poses[split];
    let q = k.project(&ps.t);
    let c0 = canonical_pose(&k, q);
    let off = ps.r.transpose() * c0.r;
    let w1 = Video::new(
        video.poses[split..]
            .iter()
            .enumerate()
            .map(|(j, p)| {
                if j == 0 {
                    c0
                } else {
                    Pose::new(p.r * off, p.t / ps.t.z)
                }
            })
            .collect(),
    );
    let w0 = Video::new(video.poses[..=split].to_vec());
    let (_, d0) = track_js(&w0, config(QUERY));
    let (_, d1) = track_js(&w1, config([q.x, q.y]));
    let out: TrackFile = from_js(&ok(api::chain(
        js_sys::Array::of2(&d0, &d1).into(),
        js(json!({})),
    )));
    assert_eq!(out.frames.len(), FRAMES);
    assert_eq!(out.frames[split].window, Some(0));
    assert!(out.frames[split].overlap);
    assert_eq!(out.frames[split + 1].window, Some(1));
    assert_eq!(out.chain.as_ref().unwrap().windows.len(), 2);
    let (rot, trans) = pose_errors(&out, &video.poses);
    assert!(
        rot < 0.5 && trans < 5e-3,
        "chained errors {rot:.3} deg, {trans:.5}"
    );
    let docs: [TrackFile; 2] = [from_js(&d0), from_js(&d1)];
    let results: Vec<TrackResult> = docs.iter().map(TrackFile::to_result).collect();
    let native = chain_tracks(&results, &TrackerOptions::default())
        .unwrap()
        .document();
    assert_docs_close(&out, &native, NATIVE_TOL);
    assert_eq!(out.chain, native.chain);
}

/// `applyDepth` is the native depth step: the same metric document, in
/// metres at the map's scale; a map of another size is an error.
#[wasm_bindgen_test]
fn apply_depth_is_the_native_one() {
    let video = main_video();
    let (_, doc) = track_js(&video, config(QUERY));
    let (h, w) = ((H / 2) as usize, (W / 2) as usize);
    let scale = 1.8;
    let depth: Vec<f32> = video
        .poses
        .iter()
        .flat_map(|p| std::iter::repeat_n((p.t.z * scale) as f32, h * w))
        .collect();
    let out_js = ok(api::apply_depth_js(
        doc.clone(),
        depth.clone(),
        FRAMES,
        h,
        w,
        JsValue::NULL,
    ));
    let out: TrackFile = from_js(&out_js);
    assert_eq!(out.units.as_deref(), Some("m"));
    // Bundling it is refused, as `proxypose bundle` refuses it, and naming it.
    let e = err(api::bundle(
        js_sys::Array::of2(&doc, &out_js).into(),
        JsValue::NULL,
    ));
    assert!(e.starts_with("track 1: ") && e.contains("unitless"), "{e}");
    let info = out.depth.clone().unwrap();
    assert!((info.scale_m - scale).abs() < 1e-3 * scale, "{info:?}");
    let native_doc: TrackFile = from_js(&doc);
    let mut r = native_doc.to_result();
    let maps = proxypose_solver::DepthMaps::new(FRAMES, h, w, depth.clone()).unwrap();
    let native_info = r
        .apply_depth(
            &native_doc.camera(),
            &maps,
            &TrackerOptions::default(),
            &proxypose_solver::DepthOptions::default(),
        )
        .unwrap();
    let mut native = TrackFile::from_result(&r);
    native.to_metric(native_info).unwrap();
    assert_docs_close(&out, &native, NATIVE_TOL);
    let e = err(api::apply_depth_js(
        doc,
        depth[1..].to_vec(),
        FRAMES,
        h,
        w,
        JsValue::NULL,
    ));
    assert!(e.contains("depth maps of shape"), "{e}");
}

/// `depthCamera` is the native rule for a depth file's intrinsics: the
/// camera settings of [`proxypose_solver::Da3Camera::spec`], and its errors.
#[wasm_bindgen_test]
fn depth_camera_is_the_native_one() {
    let k = |fx: f32, cx: f32| [fx, 0.0, cx, 0.0, fx + 1.0, cx - 2.0, 0.0, 0.0, 1.0];
    let ks: Vec<f32> = k(300.0, 160.0).into_iter().chain(k(310.0, 0.0)).collect();
    let got: CameraSpec = from_js(&ok(api::depth_camera_js(ks.clone(), 2, 320, 240, 640, 480)));
    let native = proxypose_solver::Da3Camera::from_intrinsics(&ks, 2, (320, 240), (640, 480))
        .unwrap()
        .spec();
    assert_eq!(got, native);
    assert_eq!(got.principal_point, Some([320.0, 316.0]));
    let e = err(api::depth_camera_js(ks, 3, 320, 240, 640, 480));
    assert!(e.contains("9 per frame"), "{e}");
}

/// The page's downloads are the command line's files: the wasm writers give
/// the native writers' text, byte for byte, for the same track, settings and
/// frame rate, and the option table is the native one.
#[wasm_bindgen_test]
fn text_files_and_tables_are_the_native_ones() {
    let video = Video::new(main_video().poses[..6].to_vec());
    let cfg =
        json!({ "fov_deg": FOV_DEG, "query": QUERY, "tracker": { "smooth": { "w_at": 2e5 } } });
    let (t, doc_js) = track_js(&video, js(cfg.clone()));
    let settings_js = ok(t.settings());
    let settings: TrackSettings = from_js(&settings_js);
    let given: TrackSettings = serde_json::from_value(cfg).unwrap();
    assert_eq!(settings, given.normalized());
    let doc: TrackFile = from_js(&doc_js);

    let json_text = ok(api::track_json_js(doc_js.clone(), settings_js.clone()));
    assert_eq!(json_text, track_json(&doc, Some(&settings)).unwrap());
    let v: serde_json::Value = serde_json::from_str(&json_text).unwrap();
    assert_eq!(v["settings"]["tracker"]["smooth"]["w_at"], 2e5);
    assert_eq!(v["generator"]["name"], "proxypose");
    assert_eq!(
        ok(api::track_json_js(doc_js.clone(), JsValue::NULL)),
        track_json(&doc, None).unwrap()
    );
    assert_eq!(ok(api::track_csv_js(doc_js.clone())), track_csv(&doc));
    for fps in [
        Some(24.0),
        Some(29.97002997002997),
        Some(12.5),
        None,
        Some(-1.0),
    ] {
        let rate = FrameRate::from_estimate_or_default(fps);
        assert_eq!(
            ok(api::track_tum_js(doc_js.clone(), fps)),
            track_tum(&doc, rate)
        );
        let r = stringify(&ok(api::frame_rate_js(fps)));
        assert_eq!(
            (r["num"].as_u64(), r["den"].as_u64()),
            (Some(u64::from(rate.num)), Some(u64::from(rate.den)))
        );
    }
    // The same text from the native result the document came from.
    let native = track_native(
        &video,
        QUERY,
        TrackerOptions {
            smooth: Some(SmoothOptions {
                w_at: 2e5,
                ..Default::default()
            }),
            ..Default::default()
        },
    );
    let native_doc = TrackFile::from_result(&native);
    assert_docs_close(&doc, &native_doc, NATIVE_TOL);
    if doc == native_doc {
        assert_eq!(track_json(&native_doc, Some(&settings)).unwrap(), json_text);
    }

    // optionTable: the native table (both through JSON.stringify, which
    // writes 45.0 as 45).
    let table = stringify(&ok(api::option_table_js()));
    assert_eq!(
        table,
        stringify(&js(serde_json::to_value(option_table()).unwrap()))
    );
    let w_at = table
        .as_array()
        .unwrap()
        .iter()
        .find(|o| o["id"] == "w_at")
        .unwrap();
    assert_eq!(w_at["key"], "tracker.smooth.w_at");
    assert_eq!(w_at["default"], SmoothOptions::default().w_at);
}

#[wasm_bindgen_test]
fn render_canonical_is_the_first_proxy_frame() {
    let video = main_video();
    let img = ok(api::render_canonical(W, H, config(QUERY)));
    assert_eq!(img.len(), (W * H * 4) as usize);
    // Frame 1 of the video is the canonical pose of the query, rendered the
    // same way: byte for byte the same image.
    assert!(
        img == rgba(&video.frames[0]),
        "canonical frame differs from the native render"
    );
    let lit = img.chunks_exact(4).filter(|p| p[..3] != [0, 0, 0]).count();
    assert!(lit > 1000, "only {lit} cube pixels");

    // No query: the image centre.
    let (k, cube) = camera();
    let centre = ok(api::render_canonical(
        W,
        H,
        js(json!({ "fov_deg": FOV_DEG })),
    ));
    let p = canonical_pose(&k, Vector2::new(k.cx, k.cy));
    assert!(centre == rgba(&render(&cube, &p, &k, AntiAlias::Supersample(2))));
    assert!(centre != img);
}

#[wasm_bindgen_test]
fn metrics_against_ground_truth_match_native() {
    let video = main_video();
    let (k, cube) = camera();
    let (_, doc_js) = track_js(&video, config(QUERY));
    let doc: TrackFile = from_js(&doc_js);
    let gt_frames: Vec<_> = video
        .poses
        .iter()
        .map(|p| json!({ "R": p.rows(), "t": [p.t.x, p.t.y, p.t.z] }))
        .collect();
    let gt = json!({
        "intrinsics": { "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": W, "height": H },
        "query": QUERY,
        "cube_edge": cube.edge,
        "frames": gt_frames,
        "dropped_frames": [4, 9],
        "anything_else": "ignored",
    });

    let m: Metrics = from_js(&ok(api::metrics(
        doc_js.clone(),
        js(gt.clone()),
        JsValue::NULL,
    )));
    let mut opts = EvalOptions {
        vertices: cube.vertices().to_vec(),
        ..Default::default()
    };
    let native = evaluate(&doc.poses(), &video.poses, &k, &opts).unwrap();
    let fields = |m: &Metrics| {
        vec![
            m.ate,
            m.are_deg,
            m.rpe_t,
            m.rpe_r_deg,
            m.dist_2d_px,
            m.max_rot_err_deg,
            m.frac_rot_above,
            m.scale,
            m.add.unwrap(),
            m.add_s.unwrap(),
        ]
    };
    assert!(max_abs_diff(&fields(&m), &fields(&native)) <= NATIVE_TOL);
    assert_eq!(
        (m.frames, m.pairs, m.per_frame.len()),
        (FRAMES, FRAMES - 1, FRAMES)
    );
    assert!(
        m.are_deg < 0.2 && m.ate_mm < 2.0 && m.dist_2d_px < 0.5,
        "{m:?}"
    );

    // Options: leave the dropped frames out, another threshold.
    let cfg = js(json!({ "exclude_dropped": true, "rot_threshold_deg": 0.01 }));
    let m2: Metrics = from_js(&ok(api::metrics(doc_js.clone(), js(gt.clone()), cfg)));
    opts.mask = Some(mask_excluding(FRAMES, &[4, 9]).unwrap());
    opts.rot_threshold_deg = 0.01;
    let native2 = evaluate(&doc.poses(), &video.poses, &k, &opts).unwrap();
    assert!(max_abs_diff(&fields(&m2), &fields(&native2)) <= NATIVE_TOL);
    assert_eq!((m2.frames, m2.per_frame.len()), (FRAMES - 2, FRAMES));
    assert_eq!(m2.rot_threshold_deg, 0.01);

    // A known error: the truth with frame 6 turned by 2° about the camera
    // axis scores 2° there and nothing elsewhere.
    let mut exact = stringify(&doc_js);
    for (f, p) in exact["frames"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .zip(&video.poses)
    {
        f["R"] = json!(p.rows());
        f["t"] = json!([p.t.x, p.t.y, p.t.z]);
    }
    let zero: Metrics = from_js(&ok(api::metrics(
        js(exact.clone()),
        js(gt.clone()),
        JsValue::NULL,
    )));
    assert!(
        zero.are_deg < 1e-9 && zero.ate < 1e-9 && zero.dist_2d_px < 1e-6,
        "{zero:?}"
    );
    let turn = so3_exp(&Vector3::new(0.0, 0.0, 2f64.to_radians()));
    let p6 = Pose::new(turn * video.poses[6].r, video.poses[6].t);
    exact["frames"][6]["R"] = json!(p6.rows());
    let one: Metrics = from_js(&ok(api::metrics(js(exact), js(gt), JsValue::NULL)));
    assert!(
        (one.max_rot_err_deg - 2.0).abs() < 1e-9,
        "{}",
        one.max_rot_err_deg
    );
    assert!(
        (one.are_deg - 2.0 / FRAMES as f64).abs() < 1e-9,
        "{}",
        one.are_deg
    );
}

#[wasm_bindgen_test]
fn small_bindings_describe_the_solver() {
    assert_eq!(api::version(), env!("CARGO_PKG_VERSION"));

    // defaultConfig: the Rust defaults, and a tracker accepts it as is.
    let dc = ok(api::default_config());
    let c: TrackSettings = from_js(&dc);
    assert_eq!(c.camera.fov_deg, Some(45.0));
    assert_eq!(c.tracker, TrackerOptions::default());
    assert_eq!(stringify(&dc)["query"], serde_json::Value::Null);
    ok(JsTracker::new(W, H, dc));

    #[derive(Deserialize)]
    struct F {
        label: String,
        color_name: String,
        rgb: [u8; 3],
        normal: [f64; 3],
        vertices: [usize; 4],
    }
    let faces: Vec<F> = from_js(&ok(api::faces()));
    assert_eq!(faces.len(), 6);
    let unit: Vec<[f64; 3]> = from_js(&ok(api::unit_vertices()));
    assert_eq!(unit.len(), 8);
    for (v, n) in unit.iter().zip(Cube::new(1.0).vertices()) {
        assert_eq!(*v, <[f64; 3]>::from(n));
        assert!(v.iter().all(|c| c.abs() == 0.5));
    }
    for (f, face) in faces.iter().zip(Face::ALL) {
        assert_eq!(f.label, face.label());
        assert_eq!(f.color_name, face.color_name());
        assert_eq!(f.rgb, face.color());
        assert_eq!(f.vertices, face.vertices());
        // The four vertices lie on the face's plane, half an edge out.
        let n = Vector3::from(f.normal);
        for &i in &f.vertices {
            assert!((Vector3::from(unit[i]).dot(&n) - 0.5).abs() < 1e-12);
        }
    }
    assert_eq!(
        faces.iter().find(|f| f.label == "-z").unwrap().rgb,
        [255, 255, 255]
    );

    // proxyCamera: a 1280×720 source clicked at (900, 300) to a 512 proxy,
    // 60° on the crop, by the released rules: the solver's ProxyGeometry,
    // bit for bit.
    #[derive(Deserialize)]
    struct ProxyCamera {
        crop: CropResize,
        query: [f64; 2],
        intrinsics: proxypose_solver::track_file::FileIntrinsics,
        fov_deg: f64,
        source_intrinsics: proxypose_solver::track_file::FileIntrinsics,
    }
    let pc: ProxyCamera = from_js(&ok(api::proxy_camera(
        1280,
        720,
        900.0,
        300.0,
        512,
        js(json!({ "fov_deg": 60.0 })),
    )));
    let g = proxypose_solver::ProxyGeometry::new(
        (1280, 720),
        [900.0, 300.0],
        512,
        proxypose_solver::SourceFocal::CropFovDeg(60.0),
        proxypose_solver::PrincipalPointRule::Released,
        None,
    )
    .unwrap();
    let crop = CropResize::square_around(1280, 720, Vector2::new(900.0, 300.0), 512).unwrap();
    assert_eq!(pc.crop, crop);
    assert_eq!(g.crop, crop);
    assert_eq!((crop.width, crop.height, crop.out_width), (720, 720, 512));
    let s: f64 = 512.0 / 720.0;
    assert_eq!(
        pc.query,
        [((900.0 - 540.0) * s).trunc(), (300.0 * s).trunc()]
    );
    assert_eq!(pc.query, g.proxy_query);
    let (k, ks) = (&pc.intrinsics, &pc.source_intrinsics);
    assert_eq!(
        [k.fx, k.fy, k.cx, k.cy],
        [g.proxy_camera.fx, g.proxy_camera.fy, 256.0, 256.0]
    );
    assert_eq!(
        [ks.fx, ks.cx, ks.cy],
        [g.source_camera.fx, g.source_camera.cx, g.source_camera.cy]
    );
    assert_eq!((k.width, k.height), (512, 512));
    assert!((pc.fov_deg - 60.0).abs() < 1e-9, "{}", pc.fov_deg);
    let pc: ProxyCamera = from_js(&ok(api::proxy_camera(
        1280,
        720,
        900.0,
        300.0,
        512,
        js(json!({ "focal_px": 1000.0, "principal_point": "source-centre" })),
    )));
    assert!((pc.intrinsics.fx - 1000.0 * s).abs() < 1e-9);
    assert!(pc.intrinsics.cx < 256.0, "{}", pc.intrinsics.cx);
    for bad in [
        json!({ "fov_deg": 60.0, "focal_px": 900.0 }),
        json!({ "principal_point": "middle" }),
    ] {
        assert!(api::proxy_camera(1280, 720, 900.0, 300.0, 512, js(bad)).is_err());
    }
}

/// The annotator's points file through the bindings: checked, against the
/// video's size too, and given back as the solver's own text of it.
#[wasm_bindgen_test]
fn points_files_read_and_write() {
    let text = r#"{"video_path": "swing.mp4", "frame_index": 0,
        "groups": {"group_1": [[10, 20]], "group_0": [[651, 150], [700.5, 160]]}}"#;
    let doc: serde_json::Value = serde_json::from_str(text).unwrap();
    let back = ok(api::points_file(js(doc.clone()), 1280, 720));
    let v: serde_json::Value = serde_json::from_str(&back).unwrap();
    assert_eq!(v["groups"]["group_0"], json!([[651, 150], [700.5, 160]]));
    assert_eq!(v["video_path"], json!("swing.mp4"));
    let native = proxypose_solver::points_file::PointsFile::parse(text).unwrap();
    assert_eq!(back, native.to_json());
    let e = err(api::points_file(js(doc), 650, 720));
    assert!(
        e.contains("group \"group_0\" point 0 (651, 150) is outside the 650x720 video"),
        "{e}"
    );
    assert!(err(api::points_file(js(json!({ "groups": {} })), 0, 0)).contains("no groups"));
    let bad = json!({ "groups": { "g": [[1]] } });
    assert!(err(api::points_file(js(bad), 0, 0)).contains("is not [u, v]"));
}

/// trackInSource, sourceTrackGeometry, proxyTrackGeometry and trackInProxy:
/// a proxy track taken to its source camera (as `generate --track` writes
/// it) and back, bit for bit what the native ProxyGeometry gives, and the
/// source track's geometry the generation's (its released camera exactly).
#[wasm_bindgen_test]
fn tracks_move_between_the_source_and_proxy_cameras() {
    let g = proxypose_solver::ProxyGeometry::new(
        (1920, 1080),
        [1500.0, 300.0],
        512,
        proxypose_solver::SourceFocal::default(),
        proxypose_solver::PrincipalPointRule::Released,
        None,
    )
    .unwrap();
    let k = g.proxy_camera;
    let doc = json!({
        "format": "proxypose.track/1",
        "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": 512, "height": 512},
        "cube_edge": 0.12, "query": g.proxy_query, "registration_px": [0.25, -0.5],
        "frames": [{"index": 0, "status": "detected",
            "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [0.01, -0.02, 1.0], "faces": 1, "rms_px": 0.1,
            "corners": [{"face": "-z", "color": "white", "area": 900.5, "refined": true,
                "corners": [[100.5, 120.25], [130.0, 121.0], [131.0, 150.0], [99.0, 149.5]]}]}]
    });
    let geometry = ok(api::proxy_camera(
        1920,
        1080,
        1500.0,
        300.0,
        512,
        JsValue::NULL,
    ));
    let source_js = ok(api::track_in_source_js(js(doc.clone()), geometry.clone()));
    let tf: TrackFile = serde_json::from_value(doc.clone()).unwrap();
    let native = g.track_in_source(&tf);
    let source: TrackFile = from_js(&source_js);
    assert_eq!(source, native, "the wasm mapping is the native one");
    assert_eq!(
        (source.intrinsics.width, source.intrinsics.height),
        (1920, 1080)
    );

    let back_geometry = ok(api::source_track_geometry(source_js.clone(), 512, 512));
    assert_eq!(
        stringify(&back_geometry),
        stringify(&geometry),
        "the generation's geometry"
    );
    let again = ok(api::proxy_track_geometry(
        js(doc.clone()),
        1920,
        1080,
        1500.0,
        300.0,
    ));
    let (a, b) = (stringify(&again), stringify(&geometry));
    assert_eq!((&a["crop"], &a["query"]), (&b["crop"], &b["query"]));
    let proxy: TrackFile = from_js(&ok(api::track_in_proxy_js(
        source_js.clone(),
        back_geometry,
    )));
    assert_eq!(proxy.intrinsics, tf.intrinsics);
    assert_eq!(proxy.query, tf.query);
    for (p, q) in proxy.frames[0].corners[0]
        .corners
        .iter()
        .zip(&tf.frames[0].corners[0].corners)
    {
        assert!((p[0] - q[0]).abs() < 1e-9 && (p[1] - q[1]).abs() < 1e-9);
    }
    let e = err(api::source_track_geometry(source_js.clone(), 512, 400));
    assert!(e.contains("square"), "{e}");
    let e = err(api::source_track_geometry(js(doc.clone()), 500, 500));
    assert!(e.contains("released crop"), "{e}");
    let e = err(api::proxy_track_geometry(js(doc), 1920, 1080, 100.0, 300.0));
    assert!(e.contains("another point"), "{e}");
    assert!(api::track_in_source_js(source_js, js(json!({ "crop": 1 }))).is_err());
}

/// windowsManifest: a `generate --frames N` manifest as the page reads it,
/// each window's camera, query and geometry the native manifest's (so that
/// trackInSource moves a window's track exactly as `proxypose chain
/// --windows` does), and the manifests the command line refuses refused
/// with its words.
#[wasm_bindgen_test]
fn windows_manifests_read_as_the_command_line_reads_them() {
    use proxypose_solver::windows_manifest::{WindowEntry, WindowsManifest, WINDOWS_FORMAT};
    let geometry = |q: [f64; 2]| {
        proxypose_solver::ProxyGeometry::new(
            (1920, 1080),
            q,
            512,
            proxypose_solver::SourceFocal::default(),
            proxypose_solver::PrincipalPointRule::Released,
            None,
        )
        .unwrap()
    };
    let (g0, g1) = (geometry([900.0, 500.0]), geometry([1300.0, 420.0]));
    let entry =
        |index: usize, frames: [usize; 2], g: &proxypose_solver::ProxyGeometry, q| WindowEntry {
            index,
            frames,
            proxy: format!("window-{index:03}.mp4"),
            query: q,
            proxy_query: g.proxy_query,
            crop: g.crop,
            camera: g.proxy_camera.into(),
        };
    let m = WindowsManifest {
        format: WINDOWS_FORMAT.into(),
        source: Some("long.mp4".into()),
        source_frames: 60,
        window_frames: 49,
        source_camera: g0.source_camera.into(),
        windows: vec![
            entry(0, [0, 48], &g0, [900.0, 500.0]),
            entry(1, [48, 59], &g1, [1300.0, 420.0]),
        ],
    };
    let doc = serde_json::to_value(&m).unwrap();
    let out = stringify(&ok(api::windows_manifest(js(doc.clone()))));
    assert_eq!(out["source"], json!("long.mp4"));
    let k1 = g1.proxy_camera;
    let w1 = &out["windows"][1];
    assert_eq!(w1["proxy"], json!("window-001.mp4"));
    assert_eq!(w1["frames"], json!([48, 59]));
    let camera: proxypose_solver::CameraSpec =
        serde_json::from_value(w1["camera"].clone()).unwrap();
    assert_eq!(
        camera,
        proxypose_solver::CameraSpec::focal_centre(k1.fx, k1.cx, k1.cy)
    );
    let query: [f64; 2] = serde_json::from_value(w1["query"].clone()).unwrap();
    assert_eq!(query, g1.proxy_query);
    // A window's track in the source camera through the binding's geometry
    // is the command line's (track_in_source with the window's crop).
    let track = json!({
        "format": "proxypose.track/1",
        "intrinsics": {"fx": k1.fx, "fy": k1.fy, "cx": k1.cx, "cy": k1.cy, "width": 512, "height": 512},
        "cube_edge": 0.12, "query": g1.proxy_query,
        "frames": [{"index": 0, "status": "detected",
            "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [0.01, -0.02, 1.0], "faces": 1, "rms_px": 0.1,
            "corners": [{"face": "-z", "color": "white", "area": 900.5, "refined": true,
                "corners": [[100.5, 120.25], [130.0, 121.0], [131.0, 150.0], [99.0, 149.5]]}]}]
    });
    let geometry_js = js(w1["geometry"].clone());
    let moved: TrackFile = from_js(&ok(api::track_in_source_js(js(track.clone()), geometry_js)));
    let tf: TrackFile = serde_json::from_value(track).unwrap();
    let native = proxypose_solver::proxy_geometry::track_in_source(
        &tf,
        &m.windows[1].crop,
        &m.source_camera.into(),
    );
    assert_eq!(moved, native);
    // Refusals: a gap between windows, a window of another focal length,
    // a file that is no manifest.
    let mut gap = doc.clone();
    gap["windows"][1]["frames"] = json!([49, 59]);
    let e = err(api::windows_manifest(js(gap)));
    assert!(e.contains("window 1 must start on frame 48"), "{e}");
    let mut wide = doc;
    wide["windows"][1]["camera"]["fx"] = json!(k1.fx * 1.1);
    let e = err(api::windows_manifest(js(wide)));
    assert!(e.starts_with("window 1: its camera"), "{e}");
    let e = err(api::windows_manifest(js(json!({}))));
    assert!(e.starts_with("not a proxypose.windows/1 file"), "{e}");
}

/// `pushYuv` frames come back from `frameRgba` as the solver's own
/// conversion of them (what the page shows under the track); a frame
/// pushed as RGBA has none.
#[wasm_bindgen_test]
fn frame_rgba_is_the_converted_frame_the_tracker_read() {
    let video = main_video();
    let mut t = ok(JsTracker::new(W, H, config(QUERY)));
    assert!(t.frame_rgba().is_none(), "no frame pushed yet");
    let half = (W / 2) as usize;
    let layout = js(json!({
        "format": "I420", "width": W, "height": H,
        "planes": [
            { "offset": 0, "stride": W },
            { "offset": (W * H) as usize, "stride": half },
            { "offset": (W * H) as usize + half * (H / 2) as usize, "stride": half },
        ],
    }));
    for f in &video.frames[..2] {
        let i420 = rgb_to_i420(f);
        ok(t.push_yuv(&i420, layout.clone()));
        let want = Yuv420Ref::packed(W, H, &i420, YuvColour::default())
            .unwrap()
            .to_rgb();
        let shown = t.frame_rgba().expect("a converted frame");
        assert_eq!(shown, rgba(&want));
        // What the page converts after the solve is what was shown here.
        assert_eq!(ok(api::yuv_rgba(&i420, layout.clone())), shown);
    }
    let e = err(api::yuv_rgba(&[0u8; 16], layout.clone()));
    assert!(e.contains("plane 1 starts at byte"), "{e}");
    ok(t.push(&rgba(&video.frames[2]), W, H));
    assert!(
        t.frame_rgba().is_none(),
        "an RGBA frame is not a converted one"
    );
}
