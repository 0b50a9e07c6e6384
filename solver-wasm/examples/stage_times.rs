//! Time per pipeline stage of a 49-frame 512×512 track, the same frames on
//! every target, to find where the wasm solve loses against native (issue
//! 17). The frames are rendered, blurred, noised and turned into I420 here
//! (untimed), so native and wasm see the same bytes; then each frame goes
//! through the page's path: detection from the I420 planes (converting only
//! the blocks where a face can be), the session's matching, PnP and
//! refinement, and at the end the smoothing; all of it four times (see
//! `run_all`). The whole frame's conversion and segmentation alone are
//! timed too, outside the per-frame total. Each run's last line is a hash of
//! the track's pose bits: equal hashes on two targets mean the same track bit
//! for bit. Last, detection's stages one by one over the same frames (the
//! detect bench's stages, `benches/stages`), so that the two targets can be
//! compared stage by stage.
//!
//! Native: `cargo run --release -p proxypose-solver --example stage_times`.
//! Wasm: `scripts/stage-times.sh` builds it for wasm32 (with and without
//! SIMD) and runs it in Node (`scripts/stage-times.mjs`), beside the native
//! run (and in headless Chromium, `--chromium`). On wasm32 the program has
//! no clock or console of its own, so it imports `host.now_ms` and
//! `host.print` (the runner provides both); it exports `run`, which the
//! runner calls.

use nalgebra::{Vector2, Vector3};
use proxypose_solver::detect::partial_rgb::PartialRgb;
use proxypose_solver::detect::segment::{default_colors, segment};
use proxypose_solver::pose::so3_exp;
use proxypose_solver::synth::{add_gaussian_noise, gaussian_blur, rgb_to_i420};
use proxypose_solver::yuv::{Yuv420Ref, YuvColour};
use proxypose_solver::{
    canonical_pose, AntiAlias, CameraSpec, Cube, DetectOptions, Detector, Intrinsics, Pose,
    Renderer, RgbImage, TrackSession, TrackSettings,
};

use std::hint::black_box;

#[path = "../benches/stages/mod.rs"]
mod stages;

const W: u32 = 512;
const H: u32 = 512;
const FRAMES: usize = 49;
const QUERY: [f64; 2] = [300.0, 200.0];

#[cfg(target_arch = "wasm32")]
mod host {
    #[link(wasm_import_module = "host")]
    extern "C" {
        fn now_ms() -> f64;
        fn print(ptr: *const u8, len: usize);
    }
    pub fn now() -> f64 {
        // SAFETY: the runner's import takes no arguments.
        unsafe { now_ms() }
    }
    pub fn out(s: &str) {
        // SAFETY: the runner reads `len` bytes at `ptr` of this module's
        // memory before returning.
        unsafe { print(s.as_ptr(), s.len()) }
    }
}

#[cfg(not(target_arch = "wasm32"))]
mod host {
    use std::sync::OnceLock;
    use std::time::Instant;
    pub fn now() -> f64 {
        static T0: OnceLock<Instant> = OnceLock::new();
        T0.get_or_init(Instant::now).elapsed().as_secs_f64() * 1e3
    }
    pub fn out(s: &str) {
        println!("{s}");
    }
}

/// The I420 frames of a cube turning and drifting from its canonical pose,
/// blurred and noised like a decoded proxy.
fn frames() -> Vec<Vec<u8>> {
    let k = Intrinsics::from_fov_deg(W, H, 45.0).unwrap();
    let cube = Cube::for_image(H, k.fy);
    let p0 = canonical_pose(&k, Vector2::new(QUERY[0], QUERY[1]));
    let mut renderer = Renderer::new();
    (0..FRAMES)
        .map(|i| {
            let s = i as f64;
            let r = so3_exp(&Vector3::new(0.006 * s, -0.009 * s, 0.004 * s)) * p0.r;
            let t = p0.t + Vector3::new(0.0015 * s, -0.001 * s, 0.004 * s);
            let img = renderer.render(&cube, &Pose::new(r, t), &k, AntiAlias::Supersample(2));
            rgb_to_i420(&add_gaussian_noise(
                &gaussian_blur(&img, 1.0),
                3.0,
                i as u64,
            ))
        })
        .collect()
}

/// One stage's per-frame times, ms.
#[derive(Default)]
struct Stage(Vec<f64>);

impl Stage {
    fn time<T>(&mut self, f: impl FnOnce() -> T) -> T {
        let t0 = host::now();
        let out = f();
        self.0.push(host::now() - t0);
        out
    }
    fn line(&self, name: &str) -> String {
        let mut v = self.0.clone();
        v.sort_by(f64::total_cmp);
        let sum: f64 = v.iter().sum();
        format!(
            "stage {name:<10} frames {:>3}  total {sum:>8.2} ms  median {:>6.3} ms",
            v.len(),
            v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
        )
    }
}

fn run_once(i420: &[Vec<u8>], label: &str) {
    host::out(&format!("{label}:"));
    let settings = TrackSettings {
        camera: CameraSpec {
            fov_deg: Some(45.0),
            ..CameraSpec::default()
        },
        query: Some(QUERY),
        ..TrackSettings::default()
    };
    let mut session = TrackSession::new(W, H, &settings).unwrap();
    let (mut yuv, mut first, mut seg, mut detect, mut pose, mut smooth) = Default::default();
    let (mut all, mut labels) = (Stage::default(), Vec::new());
    let colors = default_colors();
    let mut img = RgbImage::new(0, 0);
    let mut detector = None;
    for (i, data) in i420.iter().enumerate() {
        let t0 = host::now();
        let f = Yuv420Ref::packed(W, H, data, YuvColour::default()).unwrap();
        if i == 0 {
            Stage::time(&mut first, || session.push_yuv420(&f, 0)).unwrap();
            detector = session.frame_detector();
        } else {
            // As the page's worker does: detection from the planes,
            // converting only the blocks where a face can be.
            let d = detector.as_mut().unwrap();
            let found = Stage::time(&mut detect, || d.detect_yuv420(&f));
            Stage::time(&mut pose, || session.push_detected(found)).unwrap();
        }
        all.0.push(host::now() - t0);
        // Outside the per-frame total, for reference: the whole frame's
        // conversion (which the page's path no longer does) and segmentation
        // alone (detection segments the frame itself).
        Stage::time(&mut yuv, || f.to_rgb_into(&mut img));
        let frame = img.as_frame();
        Stage::time(&mut seg, || segment(&frame, &colors, 70.0, &mut labels));
    }
    let track = Stage::time(&mut smooth, || session.finish().map(|r| r.poses())).unwrap();
    // The per-frame total, its stages, then the two outside it.
    for (name, s) in [
        ("frame1", &first),
        ("detect", &detect),
        ("pose", &pose),
        ("smooth", &smooth),
        ("per-frame", &all),
        ("yuv->rgb", &yuv),
        ("segment", &seg),
    ] {
        host::out(&s.line(name));
    }
    // FNV-1a over every pose number's bits.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in &track {
        for x in p.r.iter().chain(p.t.iter()) {
            for b in x.to_bits().to_le_bytes() {
                h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
            }
        }
    }
    host::out(&format!(
        "track {} frames, pose bits hash {h:016x}",
        track.len()
    ));
}

/// Detection's stages on each frame (the whole frame converted first,
/// untimed), each the fastest of a few repeats: the stages' sums over the
/// frames, and detection whole from the planes and from the RGB.
fn detection_stages(i420: &[Vec<u8>]) {
    const REPEATS: usize = 3;
    let fastest = |f: &mut dyn FnMut()| {
        (0..REPEATS)
            .map(|_| {
                let t0 = host::now();
                f();
                host::now() - t0
            })
            .fold(f64::INFINITY, f64::min)
    };
    let opts = DetectOptions::default();
    let mut detector = Detector::new(opts).unwrap();
    let (mut img, mut partial) = (RgbImage::new(0, 0), PartialRgb::new());
    let names = [
        "face blocks' conversion",
        "segmentation",
        "components",
        "contour tracing",
        "polygon fitting",
        "sub-pixel refinement",
        "detect, from the planes",
        "detect, from RGB",
    ];
    let mut sums = [0.0; 8];
    let mut faces = 0;
    for data in i420 {
        let f = Yuv420Ref::packed(W, H, data, YuvColour::default()).unwrap();
        f.to_rgb_into(&mut img);
        let mut st = stages::Stages::new(img.as_frame());
        faces += st.faces();
        let margin = 2 * (opts.edge_window + 4);
        let t = [
            fastest(&mut || partial.convert_for(&f, &opts.colors, opts.color_threshold, margin)),
            fastest(&mut || {
                black_box(st.segment());
            }),
            fastest(&mut || {
                black_box(st.components());
            }),
            fastest(&mut || {
                black_box(st.trace());
            }),
            fastest(&mut || {
                black_box(st.fit());
            }) - fastest(&mut || {
                black_box(st.trace());
            }),
            fastest(&mut || {
                black_box(st.refine());
            }),
            fastest(&mut || {
                black_box(detector.detect_yuv420(&f, &mut partial));
            }),
            fastest(&mut || {
                black_box(detector.detect(&img.as_frame()));
            }),
        ];
        for (s, t) in sums.iter_mut().zip(t) {
            *s += t;
        }
    }
    host::out(&format!(
        "detection stages over {} frames ({faces} faces), fastest of {REPEATS} each:",
        i420.len()
    ));
    for (name, s) in names.iter().zip(sums) {
        host::out(&format!("  {name:<24} total {s:>8.2} ms"));
    }
}

/// Four runs over the same frames: the first cold (fresh memory, and in
/// wasm code the engine has not optimised yet), the second as a reused
/// worker module runs its next video, the fourth once the engine has
/// optimised what it will (Chromium has not by the second); then detection
/// stage by stage.
fn run_all() {
    let i420 = frames();
    run_once(&i420, "first run");
    run_once(&i420, "second run");
    run_once(&i420, "third run");
    run_once(&i420, "fourth run");
    detection_stages(&i420);
}

/// The wasm runner's entry point.
#[cfg(target_arch = "wasm32")]
#[no_mangle]
pub extern "C" fn run() {
    run_all();
}

fn main() {
    #[cfg(not(target_arch = "wasm32"))]
    run_all();
}
