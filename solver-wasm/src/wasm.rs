//! The solver's browser API (wasm-bindgen), compiled only for `wasm32`.
//!
//! Structured values cross the boundary as plain JS objects through
//! serde-wasm-bindgen: options are deserialised into the crate's own option
//! types (every field optional, defaults from the Rust side), results are the
//! same documents the native command line writes (`proxypose.track/1`, the
//! metrics of [`crate::metrics::evaluate`]). Nothing here decides anything the
//! native path does not: the tracker, smoothing, bundle adjustment and metrics
//! are the crate's public entry points, so a track solved here matches the
//! native one on the same decoded frames.
//!
//! Objects are serialised "JSON compatible" (maps as plain objects, `None` as
//! `null`) so that `JSON.stringify` of a result is the native file.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use wasm_bindgen::prelude::*;

use crate::camera::{CropResize, Intrinsics};
use crate::canonical::canonical_pose;
use crate::cube::{Cube, Face};
use crate::error::SolveError;
use crate::frame::FrameStatus;
use crate::image::{rotate_clockwise, FrameRef, PixelFormat, RgbImage};
use crate::metrics::{evaluate, mask_excluding, EvalOptions};
use crate::pose::Pose;
use crate::refine::{bundle_adjust, BundleTrack, SmoothOptions};
use crate::render::{render, AntiAlias};
use crate::track::{TrackResult, Tracker, TrackerOptions};
use crate::track_file::{FileIntrinsics, TrackFile};
use crate::yuv::{Yuv420Ref, YuvColour};

type JsResult<T> = Result<T, JsError>;

fn js_err(e: SolveError) -> JsError {
    JsError::new(&e.to_string())
}

fn to_js<T: Serialize>(v: &T) -> JsResult<JsValue> {
    v.serialize(&serde_wasm_bindgen::Serializer::json_compatible())
        .map_err(|e| JsError::new(&format!("cannot convert the result to JS: {e}")))
}

/// Deserialises an options object; `undefined` and `null` mean "all defaults".
fn from_js<T: for<'de> Deserialize<'de> + Default>(v: JsValue, what: &str) -> JsResult<T> {
    if v.is_undefined() || v.is_null() {
        return Ok(T::default());
    }
    serde_wasm_bindgen::from_value(v).map_err(|e| JsError::new(&format!("{what}: {e}")))
}

fn from_js_required<T: for<'de> Deserialize<'de>>(v: JsValue, what: &str) -> JsResult<T> {
    serde_wasm_bindgen::from_value(v).map_err(|e| JsError::new(&format!("{what}: {e}")))
}

/// Camera and query settings shared by the tracker and the renderer.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct CameraConfig {
    /// Horizontal field of view, degrees (45 when neither this nor
    /// `focal_px` is given).
    pub fov_deg: Option<f64>,
    /// Focal length, px; wins over `fov_deg`.
    pub focal_px: Option<f64>,
    /// Principal point `[cx, cy]`, px (with `focal_px`; the image centre
    /// otherwise). A proxy cropped off-centre from its source has its
    /// principal point where the crop put the source's.
    pub principal_point: Option<[f64; 2]>,
    /// Query pixel `[u, v]` the proxy was generated for; `null` lets the
    /// tracker find it in frame 1.
    pub query: Option<[f64; 2]>,
    /// Cube edge, scene units; default `0.15 h / f` (DESIGN.md).
    pub cube_edge: Option<f64>,
}

impl CameraConfig {
    fn intrinsics(&self, width: u32, height: u32) -> Result<Intrinsics, SolveError> {
        match (self.focal_px, self.fov_deg) {
            (Some(f), _) => {
                let mut k = Intrinsics::from_focal(width, height, f)?;
                if let Some([cx, cy]) = self.principal_point {
                    k.cx = cx;
                    k.cy = cy;
                    k.validate()?;
                }
                Ok(k)
            }
            (None, Some(fov)) => Intrinsics::from_fov_deg(width, height, fov),
            (None, None) => Intrinsics::from_fov_deg(width, height, crate::camera::DEFAULT_FOV_DEG),
        }
    }

    fn cube(&self, k: &Intrinsics) -> Result<Cube, SolveError> {
        match self.cube_edge {
            Some(e) if !(e.is_finite() && e > 0.0) => Err(SolveError::InvalidInput(format!(
                "cube_edge must be positive, got {e}"
            ))),
            Some(e) => Ok(Cube::new(e)),
            None => Ok(Cube::for_image(k.height, k.fy)),
        }
    }
}

/// Everything a tracker is created with: the camera, the query and the
/// [`TrackerOptions`] (detector thresholds under `tracker.solve.detect`,
/// smoothing weights under `tracker.smooth`, `null` there for none).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct TrackConfig {
    /// Camera, query and cube.
    #[serde(flatten)]
    pub camera: CameraConfig,
    /// Tracker settings; missing fields take their defaults.
    pub tracker: TrackerOptions,
}

/// The default [`TrackConfig`], for a settings panel to start from.
#[wasm_bindgen(js_name = defaultConfig)]
pub fn default_config() -> JsResult<JsValue> {
    let mut c = TrackConfig::default();
    c.camera.fov_deg = Some(crate::camera::DEFAULT_FOV_DEG);
    to_js(&c)
}

/// The solver crate's version.
#[wasm_bindgen]
pub fn version() -> String {
    env!("CARGO_PKG_VERSION").into()
}

/// Where one plane starts in a frame's buffer and how far apart its rows are,
/// bytes (WebCodecs' `PlaneLayout`).
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct PlaneLayout {
    /// Offset of the plane's first byte.
    pub offset: usize,
    /// Bytes from one row to the next.
    pub stride: usize,
}

/// How a decoded YUV frame's bytes are laid out and coloured, as the page
/// reads them off a WebCodecs `VideoFrame` (see [`JsTracker::push_yuv`]).
#[derive(Debug, Clone, Deserialize)]
pub struct YuvFrameLayout {
    /// `"I420"` (three planes) or `"NV12"` (luma, interleaved chroma).
    pub format: String,
    /// Width of the planes (the frame's visible rectangle), px.
    pub width: u32,
    /// Height of the planes, px.
    pub height: u32,
    /// Each plane's offset and stride in the buffer, as `copyTo` returns them.
    pub planes: Vec<PlaneLayout>,
    /// The stream's matrix tag (`VideoColorSpace.matrix`, e.g. `"bt709"`);
    /// `null` for untagged video (BT.601, see [`YuvColour::from_tags`]).
    #[serde(default)]
    pub matrix: Option<String>,
    /// The stream's range tag; `null` for untagged video (limited).
    #[serde(default)]
    pub full_range: Option<bool>,
    /// Clockwise display rotation of the stream, degrees (0, 90, 180, 270).
    #[serde(default)]
    pub rotation: u32,
}

impl YuvFrameLayout {
    /// The frame in `data`, its planes checked against the buffer.
    fn frame<'a>(&self, data: &'a [u8]) -> Result<Yuv420Ref<'a>, SolveError> {
        let colour = YuvColour::from_tags(self.matrix.as_deref(), self.full_range);
        let plane = |i: usize| -> Result<(&'a [u8], usize), SolveError> {
            let p = self.planes.get(i).ok_or_else(|| {
                SolveError::InvalidFrame(format!("{} frame layout lacks plane {i}", self.format))
            })?;
            let bytes = data.get(p.offset..).ok_or_else(|| {
                SolveError::InvalidFrame(format!(
                    "plane {i} starts at byte {} of a {}-byte frame",
                    p.offset,
                    data.len()
                ))
            })?;
            Ok((bytes, p.stride))
        };
        let (w, h) = (self.width, self.height);
        match self.format.as_str() {
            "I420" => {
                let ((y, ys), (u, us), (v, vs)) = (plane(0)?, plane(1)?, plane(2)?);
                if us != vs {
                    return Err(SolveError::InvalidFrame(format!(
                        "I420 chroma planes have strides {us} and {vs}"
                    )));
                }
                Yuv420Ref::new(w, h, y, ys, u, v, us, colour)
            }
            "NV12" => {
                let ((y, ys), (uv, uvs)) = (plane(0)?, plane(1)?);
                Yuv420Ref::nv12(w, h, y, ys, uv, uvs, colour)
            }
            other => Err(SolveError::InvalidFrame(format!(
                "pixel format {other} is not YUV 4:2:0 (I420 or NV12)"
            ))),
        }
    }
}

/// What [`JsTracker::push`] reports about one frame.
#[derive(Serialize)]
struct PushReport {
    index: usize,
    status: FrameStatus,
    faces: usize,
    rms_px: Option<f64>,
}

/// A finished track and what re-smoothing it needs.
struct Solved {
    result: TrackResult,
    options: TrackerOptions,
}

/// Streaming tracker: `new Tracker(w, h, config)`, `push(rgba, w, h)` per
/// frame, `finish()` for the track, then `resmooth(weights)` as often as
/// wanted.
#[wasm_bindgen(js_name = Tracker)]
pub struct JsTracker {
    tracker: Option<Tracker>,
    /// Reused RGB buffer of [`JsTracker::push_yuv`]'s conversion.
    scratch: RgbImage,
    pushed: usize,
    options: TrackerOptions,
    solved: Option<Solved>,
}

#[wasm_bindgen(js_class = Tracker)]
impl JsTracker {
    /// A tracker for a `width × height` proxy video; `config` as
    /// [`TrackConfig`] (any field may be left out).
    #[wasm_bindgen(constructor)]
    pub fn new(width: u32, height: u32, config: JsValue) -> JsResult<JsTracker> {
        let c: TrackConfig = from_js(config, "tracker settings")?;
        let k = c.camera.intrinsics(width, height).map_err(js_err)?;
        let cube = c.camera.cube(&k).map_err(js_err)?;
        let tracker = Tracker::new(k, cube, c.camera.query, c.tracker).map_err(js_err)?;
        Ok(JsTracker {
            tracker: Some(tracker),
            scratch: RgbImage::new(0, 0),
            pushed: 0,
            options: c.tracker,
            solved: None,
        })
    }

    /// Tracks one frame of RGBA bytes (rows top to bottom, no padding), e.g.
    /// `ImageData.data`. Returns `{index, status, faces, rms_px}`.
    pub fn push(&mut self, rgba: &[u8], width: u32, height: u32) -> JsResult<JsValue> {
        let t = self
            .tracker
            .as_mut()
            .ok_or_else(|| JsError::new("the tracker has finished; create a new one"))?;
        // RGBA from the page, RGB from `push_yuv`'s conversion.
        let format = if rgba.len() == width as usize * height as usize * 3 {
            PixelFormat::Rgb8
        } else {
            PixelFormat::Rgba8
        };
        let frame = FrameRef::new(width, height, rgba, format).map_err(js_err)?;
        let f = t.push(&frame).map_err(js_err)?;
        self.pushed += 1;
        to_js(&PushReport {
            index: f.index,
            status: f.status,
            faces: f.faces.len(),
            rms_px: f.rms_px.is_finite().then_some(f.rms_px),
        })
    }

    /// Tracks one decoded YUV 4:2:0 frame: the bytes of WebCodecs'
    /// `VideoFrame.copyTo(buffer)` (I420 or NV12) and `layout` as
    /// [`YuvFrameLayout`]. The solver converts it to RGB itself, with the
    /// same code the command line runs on FFmpeg's planes of the same file,
    /// so both track the same pixels. Returns what [`push`](JsTracker::push)
    /// returns.
    #[wasm_bindgen(js_name = pushYuv)]
    pub fn push_yuv(&mut self, data: &[u8], layout: JsValue) -> JsResult<JsValue> {
        let layout: YuvFrameLayout = from_js_required(layout, "YUV frame layout")?;
        let frame = layout.frame(data).map_err(js_err)?;
        let mut rgb = std::mem::take(&mut self.scratch);
        frame.to_rgb_into(&mut rgb);
        let rgb = rotate_clockwise(rgb, layout.rotation);
        let report = self.push(&rgb.data, rgb.width, rgb.height);
        self.scratch = rgb;
        report
    }

    /// Frames pushed so far.
    #[wasm_bindgen(getter)]
    pub fn frames(&self) -> usize {
        self.pushed
    }

    /// Smooths (as configured), flags suspect frames and returns the
    /// `proxypose.track/1` document. The tracker keeps the result for
    /// [`resmooth`](JsTracker::resmooth) and [`track`](JsTracker::track).
    pub fn finish(&mut self) -> JsResult<JsValue> {
        let t = self
            .tracker
            .take()
            .ok_or_else(|| JsError::new("the tracker has already finished"))?;
        let result = t.finish().map_err(js_err)?;
        let doc = TrackFile::from_result(&result);
        self.solved = Some(Solved {
            result,
            options: self.options,
        });
        to_js(&doc)
    }

    /// The current track document (after [`finish`](JsTracker::finish)).
    pub fn track(&self) -> JsResult<JsValue> {
        to_js(&TrackFile::from_result(&self.solved()?.result))
    }

    /// Re-runs the temporal smoothing with new weights on the kept
    /// correspondences and per-frame poses, without detecting again.
    /// `smooth` is a [`SmoothOptions`] object (missing fields default) or
    /// `null` for no smoothing. Returns the new track document.
    pub fn resmooth(&mut self, smooth: JsValue) -> JsResult<JsValue> {
        let opts: Option<SmoothOptions> = if smooth.is_null() || smooth.is_undefined() {
            None
        } else {
            Some(from_js_required(smooth, "smoothing settings")?)
        };
        let s = self
            .solved
            .as_mut()
            .ok_or_else(|| JsError::new("finish the track before re-smoothing it"))?;
        s.options.smooth = opts;
        s.result.resmooth(&s.options).map_err(js_err)?;
        to_js(&TrackFile::from_result(&s.result))
    }
}

impl JsTracker {
    fn solved(&self) -> JsResult<&Solved> {
        self.solved
            .as_ref()
            .ok_or_else(|| JsError::new("the track is not finished"))
    }
}

/// Outcome of [`bundle`] as JS sees it.
#[derive(Serialize)]
struct BundleReport {
    /// One document per input track, with the bundled poses.
    tracks: Vec<TrackFile>,
    scales: Vec<f64>,
    scale_std: Vec<f64>,
    iterations: usize,
    initial_cost: f64,
    final_cost: f64,
    converged: bool,
    sigma_px: f64,
}

/// Multi-query bundle adjustment of several tracks of one rigid surface
/// (the same source video, different query pixels). `tracks` is an array of
/// `proxypose.track/1` documents with per-frame corners (as
/// [`JsTracker::finish`] returns), `smooth` a [`SmoothOptions`] object.
/// Returns `{tracks, scales, scale_std, iterations, initial_cost,
/// final_cost, converged, sigma_px}`.
#[wasm_bindgen]
pub fn bundle(tracks: JsValue, smooth: JsValue) -> JsResult<JsValue> {
    let docs: Vec<TrackFile> = from_js_required(tracks, "tracks")?;
    let opts: SmoothOptions = from_js(smooth, "smoothing settings")?;
    let results: Vec<TrackResult> = docs
        .iter()
        .map(|d| d.validate().map(|_| d.to_result()))
        .collect::<Result<_, _>>()
        .map_err(js_err)?;
    let first = results
        .first()
        .ok_or_else(|| JsError::new("bundle adjustment needs at least one track"))?;
    let k = first.video_intrinsics();
    let bt: Vec<BundleTrack> = results
        .iter()
        .map(|r| {
            // Each proxy video has its own pixel registration; moving its
            // observations by the difference puts every track in the first
            // track's camera, the one camera the adjustment takes.
            let shift = Vector2::new(
                first.registration_px[0] - r.registration_px[0],
                first.registration_px[1] - r.registration_px[1],
            );
            let mut corr = r.correspondences();
            for c in corr.iter_mut().flatten() {
                c.image += shift;
            }
            BundleTrack {
                correspondences: corr,
                init: r.frames.iter().map(|f| f.frame_pose).collect(),
            }
        })
        .collect();
    let out = bundle_adjust(&bt, &k, &opts).map_err(js_err)?;
    let tracks = results
        .iter()
        .zip(&out.poses)
        .map(|(r, poses)| {
            let mut r = r.clone();
            for (i, (f, p)) in r.frames.iter_mut().zip(poses).enumerate() {
                f.pose = *p;
                f.rot_std_deg = out.rot_std_deg[i];
                f.trans_std = out.trans_std[i];
            }
            r.smoothed = true;
            TrackFile::from_result(&r)
        })
        .collect();
    to_js(&BundleReport {
        tracks,
        scales: out.scales,
        scale_std: out.scale_std,
        iterations: out.iterations,
        initial_cost: out.initial_cost,
        final_cost: out.final_cost,
        converged: out.converged,
        sigma_px: out.sigma_px,
    })
}

/// The canonical first frame (paper Sec. 3.1) of `config.query` (image
/// centre when `null`) as `width × height` RGBA bytes, anti-aliased as the
/// released renderer (2× supersampling).
#[wasm_bindgen(js_name = renderCanonical)]
pub fn render_canonical(width: u32, height: u32, config: JsValue) -> JsResult<Vec<u8>> {
    let c: CameraConfig = from_js(config, "camera settings")?;
    let k = c.intrinsics(width, height).map_err(js_err)?;
    let cube = c.cube(&k).map_err(js_err)?;
    let q = c.query.unwrap_or([k.cx, k.cy]);
    let pose = canonical_pose(&k, Vector2::new(q[0], q[1]));
    let rgb = render(&cube, &pose, &k, AntiAlias::Supersample(2));
    let mut out = Vec::with_capacity(rgb.data.len() / 3 * 4);
    for px in rgb.data.chunks_exact(3) {
        out.extend_from_slice(&[px[0], px[1], px[2], 255]);
    }
    Ok(out)
}

/// Ground truth of a test case (`gt.json`); other fields are ignored.
#[derive(Deserialize)]
struct GroundTruth {
    intrinsics: FileIntrinsics,
    frames: Vec<GtFrame>,
    #[serde(default)]
    dropped_frames: Vec<usize>,
}

#[derive(Deserialize)]
struct GtFrame {
    #[serde(rename = "R")]
    r: [[f64; 3]; 3],
    t: [f64; 3],
}

/// Options of [`metrics`].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct MetricsConfig {
    /// Leave the case's `dropped_frames` out of the means.
    pub exclude_dropped: bool,
    /// Threshold of `frac_rot_above`, degrees.
    pub rot_threshold_deg: f64,
}

impl Default for MetricsConfig {
    fn default() -> Self {
        MetricsConfig {
            exclude_dropped: false,
            rot_threshold_deg: crate::metrics::DEFAULT_ROT_THRESHOLD_DEG,
        }
    }
}

/// The paper's metrics of a track document against a `gt.json` object
/// (poses relative to frame 1, depth aligned there): the [`crate::Metrics`]
/// fields (`ate`, `are_deg`, `rpe_t`, `rpe_r_deg`, `dist_2d_px`, ...,
/// `per_frame`). ADD and ADD-S use the cube's vertices.
#[wasm_bindgen]
pub fn metrics(track: JsValue, gt: JsValue, config: JsValue) -> JsResult<JsValue> {
    let doc: TrackFile = from_js_required(track, "track")?;
    let gt: GroundTruth = from_js_required(gt, "ground truth")?;
    let c: MetricsConfig = from_js(config, "metrics settings")?;
    doc.validate().map_err(js_err)?;
    let gt_poses: Vec<Pose> = gt
        .frames
        .iter()
        .map(|f| Pose::from_rows(f.r, f.t))
        .collect();
    let pred = doc.poses();
    if pred.len() != gt_poses.len() {
        return Err(JsError::new(&format!(
            "the track has {} frames but the ground truth {}",
            pred.len(),
            gt_poses.len()
        )));
    }
    let mask = if c.exclude_dropped {
        Some(mask_excluding(gt_poses.len(), &gt.dropped_frames).map_err(js_err)?)
    } else {
        None
    };
    let opts = EvalOptions {
        rot_threshold_deg: c.rot_threshold_deg,
        mask,
        vertices: doc.cube().vertices().to_vec(),
    };
    let m = evaluate(&pred, &gt_poses, &gt.intrinsics.into(), &opts).map_err(js_err)?;
    to_js(&m)
}

/// What a proxy made from a source video sees: the square crop around the
/// query (DESIGN.md "Input prep"), the query and the camera in proxy pixels.
#[derive(Serialize)]
struct ProxyCamera {
    crop: CropResize,
    query: [f64; 2],
    intrinsics: FileIntrinsics,
    fov_deg: f64,
}

/// Maps a query pixel clicked on a `width × height` source video to the
/// `out × out` proxy generated from it: `{crop, query, intrinsics, fov_deg}`.
/// `config` gives the source camera (`fov_deg` or `focal_px`).
#[wasm_bindgen(js_name = proxyCamera)]
pub fn proxy_camera(
    width: u32,
    height: u32,
    u: f64,
    v: f64,
    out: u32,
    config: JsValue,
) -> JsResult<JsValue> {
    let c: CameraConfig = from_js(config, "camera settings")?;
    let k = c.intrinsics(width, height).map_err(js_err)?;
    let q = Vector2::new(u, v);
    if !k.contains(&q) {
        return Err(JsError::new(&format!(
            "query ({u}, {v}) is outside the {width}x{height} source video"
        )));
    }
    let crop = CropResize::square_around(width, height, q, out).map_err(js_err)?;
    let kp = k.through(&crop);
    let qp = crop.forward(&q);
    to_js(&ProxyCamera {
        crop,
        query: [qp.x, qp.y],
        intrinsics: kp.into(),
        fov_deg: kp.fov_deg(),
    })
}

/// Face labels, colours (RGB), outward normals and vertex indices (into
/// [`unit_vertices`]) in the solver's order, so that drawing code never keeps
/// its own copy of the palette or the cube's numbering.
#[wasm_bindgen]
pub fn faces() -> JsResult<JsValue> {
    #[derive(Serialize)]
    struct F {
        label: &'static str,
        color_name: &'static str,
        rgb: [u8; 3],
        normal: [f64; 3],
        vertices: [usize; 4],
    }
    let v: Vec<F> = Face::ALL
        .iter()
        .map(|f| F {
            label: f.label(),
            color_name: f.color_name(),
            rgb: f.color(),
            normal: f.normal().into(),
            vertices: f.vertices(),
        })
        .collect();
    to_js(&v)
}

/// The cube's eight vertices for edge 1 in the solver's index order, as
/// `[[x, y, z], ...]`: scale by the track's `cube_edge`.
#[wasm_bindgen(js_name = unitVertices)]
pub fn unit_vertices() -> JsResult<JsValue> {
    let v: Vec<[f64; 3]> = Cube::new(1.0)
        .vertices()
        .iter()
        .map(|p| (*p).into())
        .collect();
    to_js(&v)
}
