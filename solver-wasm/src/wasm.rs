//! The solver's browser API (wasm-bindgen), compiled only for `wasm32`.
//!
//! Structured values cross the boundary as plain JS objects through
//! serde-wasm-bindgen: options are deserialised into the crate's own option
//! types (every field optional, defaults from the Rust side), results are the
//! same documents the native command line writes (`proxypose.track/1`, the
//! metrics of [`crate::metrics::evaluate`]). Nothing here decides anything the
//! native path does not: the frame loop ([`TrackSession`]), smoothing, bundle
//! adjustment ([`bundle_tracks`]), metrics and the file writers
//! ([`crate::track_text`]) are the crate's public entry points, so a track
//! solved here matches the native one on the same decoded frames and its
//! JSON, CSV and TUM files are the command line's, byte for byte.
//!
//! Objects are serialised "JSON compatible" (maps as plain objects, `None` as
//! `null`) so that `JSON.stringify` of a result is the native file.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use wasm_bindgen::prelude::*;

use crate::camera::{CameraSpec, CropResize};
use crate::canonical::canonical_pose;
use crate::chain::chain_tracks;
use crate::cube::{Cube, Face};
use crate::da3_camera::Da3Camera;
use crate::depth::{DepthMaps, DepthOptions};
use crate::error::SolveError;
use crate::image::{rotate_clockwise, FrameRef, PixelFormat};
use crate::metrics::{evaluate, mask_excluding, EvalOptions};
use crate::options::option_table;
use crate::points_file::PointsFile;
use crate::pose::Pose;
use crate::proxy_geometry::{PrincipalPointRule, ProxyGeometry, SourceFocal};
use crate::refine::SmoothOptions;
use crate::render::{render, AntiAlias};
use crate::session::{TrackSession, TrackSettings};
use crate::track::{TrackResult, TrackerOptions};
use crate::track_bundle::bundle_tracks;
use crate::track_file::{FileIntrinsics, TrackFile};
use crate::track_text::{track_csv, track_json, track_tum, FrameRate};
use crate::windows_manifest::WindowsManifest;
use crate::yuv::{Yuv420Ref, YuvColour};

type JsResult<T> = Result<T, JsError>;

/// The error as JS sees it: `Error(message)`. A setting's error starts with
/// its key (`"fov_deg: ..."`, see [`SolveError::InvalidSetting`]) and a
/// track's with `"track i: "`, so a page can name them its own way.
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

/// An array of track documents and a tracker options object from JS, each
/// document checked (errors start with `"track i: "`, 0-based).
fn tracks_and_options(
    tracks: JsValue,
    tracker: JsValue,
) -> JsResult<(Vec<TrackFile>, Vec<TrackResult>, TrackerOptions)> {
    let docs: Vec<TrackFile> = from_js_required(tracks, "tracks")?;
    let opts: TrackerOptions = from_js(tracker, "tracker settings")?;
    let results = docs
        .iter()
        .enumerate()
        .map(|(i, d)| {
            d.validate()
                .map(|_| d.to_result())
                .map_err(|e| e.in_track(i))
        })
        .collect::<Result<_, _>>()
        .map_err(js_err)?;
    Ok((docs, results, opts))
}

/// A track document from JS, checked.
fn doc_from_js(doc: JsValue) -> JsResult<TrackFile> {
    let d: TrackFile = from_js_required(doc, "track")?;
    d.validate().map_err(js_err)?;
    Ok(d)
}

/// The default [`TrackSettings`] (the camera's default explicit), for a
/// settings object to start from.
/// Packed RGB bytes as opaque RGBA, for `new ImageData`.
fn opaque_rgba(rgb: &[u8]) -> Vec<u8> {
    // Filled in place, pixel by fixed-size pixel, which compiles to a
    // tight loop (pushing four bytes at a time does not).
    let mut out = vec![255u8; rgb.len() / 3 * 4];
    for (o, p) in out.chunks_exact_mut(4).zip(rgb.chunks_exact(3)) {
        o[..3].copy_from_slice(p);
    }
    out
}

/// One decoded YUV 4:2:0 frame (the bytes and `layout` that
/// [`pushYuv`](JsTracker::push_yuv) takes) as opaque RGBA bytes, upright:
/// the pixels [`frameRgba`](JsTracker::frame_rgba) gives for it. The page
/// keeps a solve's frames as planes and converts them after the track is
/// shown, so that showing the track waits for no frame but the first.
#[wasm_bindgen(js_name = yuvRgba)]
pub fn yuv_rgba(data: &[u8], layout: JsValue) -> JsResult<Vec<u8>> {
    let layout: YuvFrameLayout = from_js_required(layout, "YUV frame layout")?;
    let frame = layout.frame(data).map_err(js_err)?;
    let img = rotate_clockwise(frame.to_rgb(), layout.rotation);
    Ok(opaque_rgba(&img.data))
}

#[wasm_bindgen(js_name = defaultConfig)]
pub fn default_config() -> JsResult<JsValue> {
    to_js(&TrackSettings::default().normalized())
}

/// The user-facing settings, one entry each (see
/// [`crate::options::OptionInfo`]): `{id, key, cli, group, label, kind,
/// default, unit, min, min_exclusive, max, max_exclusive, help, advanced}`.
/// A settings panel is built from it; `key` is the dotted path of the value
/// in the settings object the [`JsTracker`] constructor takes.
#[wasm_bindgen(js_name = optionTable)]
pub fn option_table_js() -> JsResult<JsValue> {
    to_js(&option_table())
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
    /// The stream's matrix tag as its container and bitstream state it (e.g.
    /// `"bt709"`); `null` for untagged video (BT.601, see
    /// [`YuvColour::from_tags`]). Not `VideoFrame.colorSpace`, which Chromium
    /// fills with BT.709 for untagged streams.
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

/// Streaming tracker: `new Tracker(w, h, settings)`, `push(rgba, w, h)` per
/// frame, `finish()` for the track, then `resmooth(weights)` as often as
/// wanted. A thin binding of [`TrackSession`], the frame loop the command
/// line runs too.
#[wasm_bindgen(js_name = Tracker)]
pub struct JsTracker {
    session: TrackSession,
}

#[wasm_bindgen(js_class = Tracker)]
impl JsTracker {
    /// A tracker for a `width × height` proxy video; `settings` as
    /// [`TrackSettings`] (`{fov_deg | focal_px [, principal_point], query,
    /// cube_edge, tracker}`, any field may be left out).
    #[wasm_bindgen(constructor)]
    pub fn new(width: u32, height: u32, settings: JsValue) -> JsResult<JsTracker> {
        let s: TrackSettings = from_js(settings, "tracker settings")?;
        Ok(JsTracker {
            session: TrackSession::new(width, height, &s).map_err(js_err)?,
        })
    }

    /// Tracks one frame of RGBA bytes (rows top to bottom, no padding), e.g.
    /// `ImageData.data`. Returns `{index, status, faces, rms_px}`. Frame 1
    /// without a usable cube throws ("no cube face found in frame 1 (is this
    /// a proxy video?)" when it shows none) and the tracker takes no more.
    pub fn push(&mut self, rgba: &[u8], width: u32, height: u32) -> JsResult<JsValue> {
        let frame = FrameRef::new(width, height, rgba, PixelFormat::Rgba8).map_err(js_err)?;
        to_js(&self.session.push(&frame).map_err(js_err)?)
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
        to_js(
            &self
                .session
                .push_yuv420(&frame, layout.rotation)
                .map_err(js_err)?,
        )
    }

    /// The last frame given to [`pushYuv`](JsTracker::push_yuv) as the
    /// solver converted and tracked it, as opaque RGBA bytes (its rows top
    /// to bottom, after the display rotation), for `new ImageData`; null
    /// after a frame given any other way. The page shows these: the pixels
    /// under the track are the tracked ones, and the browser converts no
    /// frame a second time.
    #[wasm_bindgen(js_name = frameRgba)]
    pub fn frame_rgba(&mut self) -> Option<Vec<u8>> {
        let f = self.session.converted_frame()?;
        Some(opaque_rgba(f.data))
    }

    /// Frames pushed so far.
    #[wasm_bindgen(getter)]
    pub fn frames(&self) -> usize {
        self.session.frames()
    }

    /// The settings in use (the camera's default explicit, the smoothing of
    /// the last [`resmooth`](JsTracker::resmooth)): what [`track_json_js`]
    /// records.
    pub fn settings(&self) -> JsResult<JsValue> {
        to_js(self.session.settings())
    }

    /// Smooths (as configured), flags suspect frames and returns the
    /// `proxypose.track/1` document. The tracker keeps the result for
    /// [`resmooth`](JsTracker::resmooth) and [`track`](JsTracker::track).
    pub fn finish(&mut self) -> JsResult<JsValue> {
        let r = self.session.finish().map_err(js_err)?;
        to_js(&TrackFile::from_result(r))
    }

    /// The current track document (after [`finish`](JsTracker::finish)).
    pub fn track(&self) -> JsResult<JsValue> {
        to_js(&TrackFile::from_result(
            self.session.result().map_err(js_err)?,
        ))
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
        let r = self.session.resmooth(opts).map_err(js_err)?;
        to_js(&TrackFile::from_result(r))
    }
}

/// Outcome of [`bundle`] as JS sees it.
#[derive(Serialize)]
struct BundleReport {
    /// One document per input track, with the bundled poses and its
    /// `bundle` block.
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
/// (the same source video, different query pixels): [`bundle_tracks`].
/// `tracks` is an array of two or more `proxypose.track/1` documents with
/// per-frame corners (as [`JsTracker::finish`] returns), `tracker` a
/// [`TrackerOptions`] object (its `smooth` gives the prior; `null`: all
/// defaults). Returns `{tracks, scales, scale_std, iterations,
/// initial_cost, final_cost, converged, sigma_px}`. Errors about one track
/// start with `"track i: "` (0-based). A track with `units` (made metric by
/// a depth map) is refused, as `proxypose bundle` refuses it.
#[wasm_bindgen]
pub fn bundle(tracks: JsValue, tracker: JsValue) -> JsResult<JsValue> {
    let (docs, results, opts) = tracks_and_options(tracks, tracker)?;
    // The priors' weights are per scene unit², so a track in metres would
    // be smoothed s² times too stiff or too loose; and every track's scale
    // is what the adjustment estimates.
    if let Some((i, u)) = docs
        .iter()
        .enumerate()
        .find_map(|(i, d)| d.units.as_ref().map(|u| (i, u)))
    {
        return Err(JsError::new(&format!(
            "track {i}: a track in {u:?} (made with a depth map); bundle adjustment takes \
             unitless tracks"
        )));
    }
    let out = bundle_tracks(&results, &opts).map_err(js_err)?;
    to_js(&BundleReport {
        tracks: out.documents(),
        scales: out.scales,
        scale_std: out.scale_std,
        iterations: out.iterations,
        initial_cost: out.initial_cost,
        final_cost: out.final_cost,
        converged: out.converged,
        sigma_px: out.sigma_px,
    })
}

/// Tracks of consecutive generation windows of one long video chained into
/// one track: [`chain_tracks`], as `proxypose chain` runs it. `tracks` is an
/// array of the windows' `proxypose.track/1` documents in order (each window
/// starting on the last frame of the one before, with per-frame corners as
/// [`JsTracker::finish`] returns them), `tracker` a [`TrackerOptions`]
/// object (its `smooth` is the pass over the whole track, `null` in it keeps
/// the composed poses; `null`: all defaults). Returns the chained
/// `proxypose.track/1` document: every frame with its `window` and
/// `overlap`, and the `chain` block (windows, drift statistics). Errors
/// about one window start with `"track i: "` (0-based).
#[wasm_bindgen]
pub fn chain(tracks: JsValue, tracker: JsValue) -> JsResult<JsValue> {
    let (_, results, opts) = tracks_and_options(tracks, tracker)?;
    let out = chain_tracks(&results, &opts).map_err(js_err)?;
    to_js(&out.document())
}

/// One window of [`windows_manifest`]: what tracking its proxy and moving
/// its track into the source camera take.
#[derive(Serialize)]
struct ManifestWindow {
    index: usize,
    frames: [usize; 2],
    /// The proxy's file name, relative to the manifest's folder.
    proxy: String,
    /// The camera to track the proxy in (`focal_px`, `principal_point`), as
    /// the fields of [`TrackSettings`].
    camera: CameraSpec,
    /// The query to track it from, proxy px.
    query: [f64; 2],
    /// Its crop and cameras, in the form of [`proxy_camera`], for
    /// [`track_in_source_js`].
    geometry: ProxyCamera,
}

/// A windows manifest (`proxypose.windows/1`, as `JSON.parse` gives it)
/// checked as `proxypose chain --windows` checks it
/// ([`WindowsManifest::from_value`], [`WindowsManifest::check_cameras`]):
/// `{source, source_camera, windows: [{index, frames, proxy, camera, query,
/// geometry}]}`. Errors say what is wrong, without the file's name.
#[wasm_bindgen(js_name = windowsManifest)]
pub fn windows_manifest(doc: JsValue) -> JsResult<JsValue> {
    #[derive(Serialize)]
    struct Manifest {
        source: Option<String>,
        source_camera: FileIntrinsics,
        windows: Vec<ManifestWindow>,
    }
    let v: serde_json::Value = from_js_required(doc, "windows manifest")?;
    let m = WindowsManifest::from_value(v)
        .and_then(|m| m.check_cameras().map(|_| m))
        .map_err(|e| JsError::new(&e.reason()))?;
    let windows = m
        .windows
        .iter()
        .map(|w| ManifestWindow {
            index: w.index,
            frames: w.frames,
            proxy: w.proxy.clone(),
            camera: w.camera_spec(),
            query: w.proxy_query,
            geometry: ProxyCamera::of(&w.geometry(&m.source_camera)),
        })
        .collect();
    to_js(&Manifest {
        source: m.source.clone(),
        source_camera: m.source_camera,
        windows,
    })
}

/// A track made metric by a depth map of its video, as `proxypose track
/// --depth` does ([`TrackResult::apply_depth`] in the track's camera, then
/// [`TrackFile::to_metric`]): `track` a unitless `proxypose.track/1`
/// document with per-frame corners (not a chained one: chain with the map
/// instead), `depth` the maps in metres, `frames × height × width` row-major
/// (NaN for holes), one map per frame of the track's video, `tracker` the
/// [`TrackerOptions`] it was made with (`null`: defaults). Returns the
/// metric document (`units` `"m"`, and its `depth` block saying what the
/// map did and why part of it was not used).
#[wasm_bindgen(js_name = applyDepth)]
pub fn apply_depth_js(
    track: JsValue,
    depth: Vec<f32>,
    frames: usize,
    height: usize,
    width: usize,
    tracker: JsValue,
) -> JsResult<JsValue> {
    let doc = doc_from_js(track)?;
    if doc.units.is_some() || doc.chain.is_some() || doc.bundle.is_some() {
        return Err(JsError::new(
            "track: a depth map applies to a unitless track of one proxy (a chained track is \
             chained again with the map)",
        ));
    }
    let opts: TrackerOptions = from_js(tracker, "tracker settings")?;
    let maps = DepthMaps::new(frames, height, width, depth).map_err(js_err)?;
    let mut r = doc.to_result();
    let info = r
        .apply_depth(&doc.camera(), &maps, &opts, &DepthOptions::default())
        .map_err(js_err)?;
    let mut out = TrackFile::from_result(&r);
    out.to_metric(info).map_err(js_err)?;
    to_js(&out)
}

/// The camera a depth file's `intrinsics` give its video, as `proxypose
/// track --depth` takes it ([`Da3Camera::from_intrinsics`], then
/// [`Da3Camera::spec`]): `intrinsics` `frames` row-major 3 × 3 matrices in
/// the pixels of the `map_width × map_height` maps, for a `video_width ×
/// video_height` video. Returns the camera settings (`focal_px`,
/// `principal_point`, px) to track with.
#[wasm_bindgen(js_name = depthCamera)]
pub fn depth_camera_js(
    intrinsics: Vec<f32>,
    frames: usize,
    map_width: usize,
    map_height: usize,
    video_width: u32,
    video_height: u32,
) -> JsResult<JsValue> {
    let c = Da3Camera::from_intrinsics(
        &intrinsics,
        frames,
        (map_width, map_height),
        (video_width, video_height),
    )
    .map_err(js_err)?;
    to_js(&c.spec())
}

/// The JSON file of a track document, as the command line writes it
/// ([`track_json`]): `doc` a `proxypose.track/1` object, `settings` the
/// [`TrackSettings`] it was made with (e.g. [`JsTracker::settings`]) or
/// `null`.
#[wasm_bindgen(js_name = trackJson)]
pub fn track_json_js(doc: JsValue, settings: JsValue) -> JsResult<String> {
    let d = doc_from_js(doc)?;
    let s: Option<TrackSettings> = if settings.is_null() || settings.is_undefined() {
        None
    } else {
        Some(from_js_required(settings, "tracker settings")?)
    };
    track_json(&d, s.as_ref()).map_err(js_err)
}

/// The CSV file of a track document ([`track_csv`]; columns in
/// [`crate::track_text::CSV_HEADER`]).
#[wasm_bindgen(js_name = trackCsv)]
pub fn track_csv_js(doc: JsValue) -> JsResult<String> {
    Ok(track_csv(&doc_from_js(doc)?))
}

/// The TUM trajectory file of a track document ([`track_tum`]); `fps` is the
/// video's frame rate estimate (normalised by [`FrameRate::from_estimate`];
/// 24 when `undefined` or unusable).
#[wasm_bindgen(js_name = trackTum)]
pub fn track_tum_js(doc: JsValue, fps: Option<f64>) -> JsResult<String> {
    Ok(track_tum(
        &doc_from_js(doc)?,
        FrameRate::from_estimate_or_default(fps),
    ))
}

/// The frame rate a track's timestamps use for a rate estimate (frames per
/// second; `undefined` or unusable: 24): `{num, den, fps}`, the estimate
/// snapped to the stream's nominal rate ([`FrameRate::from_estimate`]).
#[wasm_bindgen(js_name = frameRate)]
pub fn frame_rate_js(estimate: Option<f64>) -> JsResult<JsValue> {
    #[derive(Serialize)]
    struct Rate {
        num: u32,
        den: u32,
        fps: f64,
    }
    let r = FrameRate::from_estimate_or_default(estimate);
    to_js(&Rate {
        num: r.num,
        den: r.den,
        fps: r.fps(),
    })
}

/// The canonical first frame (paper Sec. 3.1) of `config.query` (image
/// centre when `null`) as `width × height` RGBA bytes, anti-aliased as the
/// released renderer (2× supersampling).
#[wasm_bindgen(js_name = renderCanonical)]
pub fn render_canonical(width: u32, height: u32, config: JsValue) -> JsResult<Vec<u8>> {
    let c: TrackSettings = from_js(config, "camera settings")?;
    let k = c.camera.intrinsics(width, height).map_err(js_err)?;
    let cube = c.camera.cube(&k).map_err(js_err)?;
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
/// query, the query and the camera in proxy pixels, and the source camera
/// (the solver's [`ProxyGeometry`], the rule `proxypose generate` follows).
#[derive(Serialize, Deserialize)]
struct ProxyCamera {
    crop: CropResize,
    query: [f64; 2],
    intrinsics: FileIntrinsics,
    #[serde(default)]
    fov_deg: f64,
    source_intrinsics: FileIntrinsics,
}

impl ProxyCamera {
    fn of(g: &ProxyGeometry) -> ProxyCamera {
        ProxyCamera {
            crop: g.crop,
            query: g.proxy_query,
            intrinsics: g.proxy_camera.into(),
            fov_deg: g.proxy_camera.fov_deg(),
            source_intrinsics: g.source_camera.into(),
        }
    }

    fn geometry(&self) -> ProxyGeometry {
        ProxyGeometry {
            crop: self.crop,
            source_camera: self.source_intrinsics.into(),
            proxy_camera: self.intrinsics.into(),
            proxy_query: self.query,
        }
    }
}

/// The camera options of [`proxy_camera`], as `proxypose generate` takes
/// them.
#[derive(Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
struct ProxyCameraConfig {
    /// Horizontal field of view of the square crop, degrees (45 when
    /// neither this nor `focal_px` is given: the released default).
    fov_deg: Option<f64>,
    /// Focal length of the source video, source px.
    focal_px: Option<f64>,
    /// "released" (default), "crop-centre" or "source-centre".
    principal_point: PrincipalPointRule,
}

/// Maps a query pixel clicked on a `width × height` source video to the
/// `out × out` proxy generated from it, by the released rules
/// (docs/generation.md): `{crop, query, intrinsics, fov_deg,
/// source_intrinsics}`, the query truncated to whole proxy pixels as the
/// first proxy frame is rendered. `config`: `{fov_deg}` of the crop or
/// `{focal_px}` of the source, and `principal_point`, as `proxypose generate
/// --fov-deg/--focal/--proxy-principal-point` take them.
#[wasm_bindgen(js_name = proxyCamera)]
pub fn proxy_camera(
    width: u32,
    height: u32,
    u: f64,
    v: f64,
    out: u32,
    config: JsValue,
) -> JsResult<JsValue> {
    let c: ProxyCameraConfig = if config.is_undefined() || config.is_null() {
        ProxyCameraConfig::default()
    } else {
        from_js(config, "camera settings")?
    };
    let focal =
        match (c.focal_px, c.fov_deg) {
            (Some(_), Some(_)) => return Err(JsError::new(
                "camera settings: give fov_deg (of the crop) or focal_px (of the source), not both",
            )),
            (Some(f), None) => SourceFocal::Px(f),
            (None, Some(d)) => SourceFocal::CropFovDeg(d),
            (None, None) => SourceFocal::default(),
        };
    let g = ProxyGeometry::new((width, height), [u, v], out, focal, c.principal_point, None)
        .map_err(js_err)?;
    to_js(&ProxyCamera::of(&g))
}

/// The geometry of a track in the source camera (as `proxypose generate
/// --track` writes it) of a `width × height` proxy video, in the form of
/// [`proxy_camera`]: the crop, the proxy's camera and query (the ones to
/// re-solve the proxy with) and the source camera
/// ([`ProxyGeometry::of_source_track`]). Errors say why no released crop
/// explains the track.
#[wasm_bindgen(js_name = sourceTrackGeometry)]
pub fn source_track_geometry(track: JsValue, width: u32, height: u32) -> JsResult<JsValue> {
    let d = doc_from_js(track)?;
    let g = ProxyGeometry::of_source_track(&d, (width, height)).map_err(js_err)?;
    to_js(&ProxyCamera::of(&g))
}

/// The geometry of a track in the proxy camera (as `proxypose track` writes
/// it) of a proxy generated from a `width × height` source queried at
/// `(u, v)` (source px), in the form of [`proxy_camera`]
/// ([`ProxyGeometry::of_proxy_track`]).
#[wasm_bindgen(js_name = proxyTrackGeometry)]
pub fn proxy_track_geometry(
    track: JsValue,
    width: u32,
    height: u32,
    u: f64,
    v: f64,
) -> JsResult<JsValue> {
    let d = doc_from_js(track)?;
    let g = ProxyGeometry::of_proxy_track(&d, (width, height), [u, v]).map_err(js_err)?;
    to_js(&ProxyCamera::of(&g))
}

/// A track in the proxy camera of `geometry` (as [`proxy_camera`] and
/// [`source_track_geometry`] return it) expressed in its source camera, as
/// `proxypose generate --track` writes it
/// ([`crate::proxy_geometry::track_in_source`]).
#[wasm_bindgen(js_name = trackInSource)]
pub fn track_in_source_js(track: JsValue, geometry: JsValue) -> JsResult<JsValue> {
    let d = doc_from_js(track)?;
    let g: ProxyCamera = from_js_required(geometry, "proxy geometry")?;
    to_js(&g.geometry().track_in_source(&d))
}

/// The inverse of [`track_in_source_js`]: a track in the source camera of
/// `geometry` expressed in its proxy camera.
#[wasm_bindgen(js_name = trackInProxy)]
pub fn track_in_proxy_js(track: JsValue, geometry: JsValue) -> JsResult<JsValue> {
    let d = doc_from_js(track)?;
    let g: ProxyCamera = from_js_required(geometry, "proxy geometry")?;
    to_js(&g.geometry().track_in_proxy(&d))
}

/// Checks a points document (the released annotator's points.json, as
/// `JSON.parse` gives it: `{video_path, frame_index, groups: {name: [[u, v],
/// ...]}}`, source px) and returns the file's text as the solver writes it
/// (groups in name order; `JSON.parse` it back for the document). With
/// `width` and `height` above 0 (the source video's size) every point must
/// lie on the video. Errors say what is wrong, as `proxypose generate
/// --points` says it.
#[wasm_bindgen(js_name = pointsFile)]
pub fn points_file(doc: JsValue, width: u32, height: u32) -> JsResult<String> {
    let v: serde_json::Value = from_js_required(doc, "points")?;
    let p = PointsFile::from_value(&v).map_err(|e| JsError::new(&e.reason()))?;
    if width > 0 && height > 0 {
        p.check(width, height)
            .map_err(|e| JsError::new(&e.reason()))?;
    }
    Ok(p.to_json())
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
