//! `proxypose._native`: the extension module behind the `proxypose` Python
//! package, a thin layer over the crates every other shell uses.
//!
//! Rule: nothing here decides anything. Videos are decoded by the `proxypose`
//! crate's [`open_video`] (what the command line runs), tracked by the solver's
//! [`TrackSession`] (through [`track_video`] for a file), written by its
//! `track_text` writers, bundle-adjusted by [`bundle_tracks`] and scored by
//! [`evaluate_track`]; options are parsed by the command line's own argument
//! definitions, so a keyword is checked, and refused, as its `--option` is. Why:
//! one implementation of each thing, so a track made from Python is the
//! command line's track, byte for byte.
//!
//! Every call that works on frames releases the GIL (`Python::detach`). Errors
//! are Python exceptions with the command line's messages: a missing file is
//! `FileNotFoundError`, another I/O failure `OSError`, an unknown option
//! `TypeError`, anything else `ValueError`.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use clap::Parser;
use nalgebra::Vector2;
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use proxypose::cli::bundle::options as bundle_options;
use proxypose::cli::depth::{load as load_depth, Loaded};
use proxypose::cli::{load_track, Cli, Command, TrackArgs};
use proxypose::eval::{camera_mismatch, evaluate_track};
use proxypose::gt::GroundTruth;
use proxypose::pipeline::{cli_reason, track_video, TrackError};
use proxypose::video::{open_video, write_atomic, FrameSource, VideoError};
use proxypose_solver::track_text::MAX_FPS;
use proxypose_solver::{
    bundle_tracks, canonical_pose, option_table, track_csv, track_json, track_tum, AntiAlias,
    CameraSpec, Cube, FrameRate, Intrinsics, PixelFormat, Pose, SolveError, TrackFile, TrackResult,
    TrackSession, TrackSettings, TrackerOptions,
};

/// A message as a `ValueError`.
fn value_error(m: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(m.to_string())
}

/// A video error as the exception a Python user expects: a missing input is
/// `FileNotFoundError`, a failed read or write `OSError`, a file that is not a
/// usable video `ValueError`; the message is the command line's.
fn video_error(e: VideoError) -> PyErr {
    match e {
        VideoError::NotFound { .. } => PyFileNotFoundError::new_err(e.to_string()),
        VideoError::Io { .. } => PyOSError::new_err(e.to_string()),
        e => value_error(e),
    }
}

/// An error of `anyhow` (the command line's file readers) as an exception,
/// `FileNotFoundError` where its cause is a missing file; the message is the
/// one line the command line prints.
fn any_error(e: anyhow::Error) -> PyErr {
    let missing = e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::NotFound)
    });
    let m = format!("{e:#}");
    if missing {
        PyFileNotFoundError::new_err(m)
    } else {
        value_error(m)
    }
}

/// A solver error in the command line's terms ([`cli_reason`]), prefixed with
/// what it is about when that is a file.
fn solve_error(e: &SolveError, settings: &TrackSettings, what: Option<&Path>) -> PyErr {
    let reason = cli_reason(e, settings);
    match what {
        Some(p) => value_error(format!("{}: {reason}", p.display())),
        None => value_error(reason),
    }
}

/// A command-line parse of `proxypose <command> <argv...>`, its errors as
/// `proxypose` prints them (without clap's "error: " and usage lines): an
/// unknown option as `TypeError`, a bad value as `ValueError`.
fn parse_cli(command: &[&str], argv: &[String]) -> PyResult<Command> {
    let mut all: Vec<String> = vec!["proxypose".into()];
    all.extend(command.iter().map(|s| s.to_string()));
    all.extend(argv.iter().cloned());
    Cli::try_parse_from(all).map(|c| c.command).map_err(|e| {
        let text = e.render().to_string();
        let line = text
            .lines()
            .next()
            .unwrap_or("")
            .trim_start_matches("error: ")
            .to_string();
        match e.kind() {
            clap::error::ErrorKind::UnknownArgument => PyTypeError::new_err(line),
            _ => value_error(line),
        }
    })
}

/// `proxypose track`'s arguments for the options in `argv` (the input is a
/// placeholder: the shell gives the frames itself).
fn track_args(argv: &[String]) -> PyResult<TrackArgs> {
    let mut v = argv.to_vec();
    v.extend(["--".into(), "-".into()]);
    match parse_cli(&["track"], &v)? {
        Command::Track(a) => Ok(*a),
        _ => unreachable!("parsed as the track command"),
    }
}

/// The frame rate `fps` asks for, by the command line's `--fps` rule; `None`
/// keeps `default`.
fn fps_or(fps: Option<f64>, default: FrameRate) -> PyResult<FrameRate> {
    match fps {
        None => Ok(default),
        Some(v) if v.is_finite() && v > 0.0 => FrameRate::from_estimate(v).ok_or_else(|| {
            value_error(format!(
                "fps must be at most {MAX_FPS} frames per second, got {v}"
            ))
        }),
        Some(v) => Err(value_error(format!(
            "fps must be a finite number > 0, got {v}"
        ))),
    }
}

/// A finished track: the document the command line writes, the result it
/// came from (for re-smoothing), the settings it was made with and the frame
/// rate of its timestamps.
#[pyclass(module = "proxypose._native", frozen)]
struct Track {
    file: TrackFile,
    result: TrackResult,
    settings: Option<TrackSettings>,
    fps: FrameRate,
}

impl Track {
    fn from_result(result: TrackResult, settings: Option<TrackSettings>, fps: FrameRate) -> Self {
        Track {
            file: TrackFile::from_result(&result),
            result,
            settings,
            fps,
        }
    }

    fn from_file(file: TrackFile, settings: Option<TrackSettings>, fps: FrameRate) -> Self {
        Track {
            result: file.to_result(),
            file,
            settings,
            fps,
        }
    }
}

#[pymethods]
impl Track {
    /// The `proxypose.track/1` JSON text, as `proxypose track --out` writes it.
    fn json(&self) -> PyResult<String> {
        track_json(&self.file, self.settings.as_ref()).map_err(value_error)
    }

    /// The CSV text, as `proxypose track --csv` writes it.
    fn csv(&self) -> String {
        track_csv(&self.file)
    }

    /// The TUM text, as `proxypose track --tum` writes it; `fps` overrides the
    /// track's frame rate as `--fps` does.
    #[pyo3(signature = (fps=None))]
    fn tum(&self, fps: Option<f64>) -> PyResult<String> {
        Ok(track_tum(&self.file, fps_or(fps, self.fps)?))
    }

    /// Rotations, row-major, one per frame.
    fn rotations(&self) -> Vec<[[f64; 3]; 3]> {
        self.file.frames.iter().map(|f| f.r).collect()
    }

    /// Translations, one per frame.
    fn translations(&self) -> Vec<[f64; 3]> {
        self.file.frames.iter().map(|f| f.t).collect()
    }

    /// "detected" or "predicted", one per frame.
    fn statuses(&self) -> Vec<String> {
        self.file
            .frames
            .iter()
            .map(|f| {
                serde_json::to_value(f.status)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_string))
                    .unwrap_or_default()
            })
            .collect()
    }

    /// Suspect flags, one per frame.
    fn suspect(&self) -> Vec<bool> {
        self.file.frames.iter().map(|f| f.suspect).collect()
    }

    /// Faces used, one per frame.
    fn faces(&self) -> Vec<usize> {
        self.file.frames.iter().map(|f| f.faces).collect()
    }

    /// Reprojection RMS, px (NaN where predicted).
    fn rms_px(&self) -> Vec<f64> {
        self.file
            .frames
            .iter()
            .map(|f| f.rms_px.unwrap_or(f64::NAN))
            .collect()
    }

    /// 1-σ rotation uncertainty, degrees (NaN where unknown).
    fn rot_std_deg(&self) -> Vec<f64> {
        self.file
            .frames
            .iter()
            .map(|f| f.rot_std_deg.unwrap_or(f64::NAN))
            .collect()
    }

    /// `(fx, fy, cx, cy, width, height)`.
    fn intrinsics(&self) -> (f64, f64, f64, f64, u32, u32) {
        let k = self.file.intrinsics;
        (k.fx, k.fy, k.cx, k.cy, k.width, k.height)
    }

    /// The query pixel, or `None`.
    fn query(&self) -> Option<[f64; 2]> {
        self.file.query
    }

    /// Cube edge, scene units.
    fn cube_edge(&self) -> f64 {
        self.file.cube_edge
    }

    /// Frames per second of the timestamps.
    fn fps(&self) -> f64 {
        self.fps.fps()
    }

    /// Whether temporal smoothing ran.
    fn smoothed(&self) -> bool {
        self.file.smoothed
    }

    /// The settings block as JSON, or `None` when unknown.
    fn settings(&self) -> PyResult<Option<String>> {
        self.settings
            .as_ref()
            .map(|s| serde_json::to_string(&s.normalized()))
            .transpose()
            .map_err(value_error)
    }

    /// The `bundle` block as JSON, or `None` for a track that was not
    /// bundle-adjusted.
    fn bundle(&self) -> PyResult<Option<String>> {
        self.file
            .bundle
            .as_ref()
            .map(serde_json::to_string)
            .transpose()
            .map_err(value_error)
    }

    /// The track re-smoothed with the smoothing options in `argv` (command-line
    /// form) on the kept corners, without detecting again: the solver's
    /// `TrackResult::resmooth`, as the page's re-solve runs it.
    fn resmooth(&self, py: Python<'_>, argv: Vec<String>) -> PyResult<Track> {
        // The priors' weights are per scene unit², and the map is not kept.
        if let Some(u) = &self.file.units {
            return Err(value_error(format!(
                "a track in {u:?} (made with a depth map) is not re-smoothed: its priors are \
                 per scene unit; track again with the new options and depth="
            )));
        }
        let a = track_args(&argv)?;
        let base = self.settings.map(|s| s.tracker).unwrap_or_default();
        let mut options = a.smooth.apply_prior_scale(base);
        options.smooth = (!a.no_smooth).then(|| {
            a.smooth
                .apply(base.smooth.unwrap_or_default(), a.detect.huber_px)
        });
        let mut result = self.result.clone();
        py.detach(|| result.resmooth(&options))
            .map_err(value_error)?;
        let settings = self.settings.map(|s| TrackSettings {
            tracker: options,
            ..s
        });
        Ok(Track::from_result(result, settings, self.fps))
    }

    /// Writes `text` to `path` as the command line writes its outputs (a
    /// temporary name, then a rename).
    #[staticmethod]
    fn write(path: PathBuf, text: &str) -> PyResult<()> {
        write_atomic(&path, text.as_bytes()).map_err(video_error)
    }
}

/// Tracks the video or frame folder at `path` as `proxypose track` does
/// (the same decoder, frame loop and smoothing), with the options in `argv`;
/// returns the track and the decoder's warnings.
#[pyfunction]
#[pyo3(signature = (path, argv, fps=None))]
fn track_path(
    py: Python<'_>,
    path: PathBuf,
    argv: Vec<String>,
    fps: Option<f64>,
) -> PyResult<(Track, Vec<String>)> {
    let a = track_args(&argv)?;
    let depth = a.depth.load_for(&path).map_err(any_error)?;
    let settings = match &depth {
        Some(d) => d.settings_for(a.settings(), a.camera.given()),
        None => a.settings(),
    };
    let run = py
        .detach(|| track_video(&path, &settings, |_, _| {}))
        .map_err(|e| match e {
            TrackError::Video(v) => video_error(v),
            e => value_error(e),
        })?;
    let fps = fps_or(fps, run.fps)?;
    let mut warnings = run.info.warnings;
    let track = finished(
        py,
        run.result,
        run.settings,
        fps,
        depth.as_ref(),
        &mut warnings,
    )?;
    Ok((track, warnings))
}

/// The Track of a finished `result`, made metric by `depth` when there is
/// one (as `proxypose track --depth` does), the map's warning added to
/// `warnings`.
fn finished(
    py: Python<'_>,
    mut result: TrackResult,
    settings: TrackSettings,
    fps: FrameRate,
    depth: Option<&Loaded>,
    warnings: &mut Vec<String>,
) -> PyResult<Track> {
    let Some(d) = depth else {
        return Ok(Track::from_result(result, Some(settings), fps));
    };
    let info = py
        .detach(|| d.apply(&mut result, &settings))
        .map_err(any_error)?;
    if let Some(w) = &info.warning {
        warnings.push(format!("{}: {w}", d.path.display()));
    }
    let mut track = Track::from_result(result, Some(settings), fps);
    track.file.to_metric(info).map_err(value_error)?;
    Ok(track)
}

/// A streaming tracker: the solver's `TrackSession`, made at the first frame
/// (whose size it takes).
#[pyclass(module = "proxypose._native")]
struct Tracker {
    settings: TrackSettings,
    session: Option<TrackSession>,
    fps: FrameRate,
    /// The depth file asked for (`--depth`/`--da3`: whether intrinsics are
    /// required), read at the first frame for its size, as the command line
    /// reads it for the video's.
    depth_file: Option<(PathBuf, bool)>,
    camera_given: bool,
    depth: Option<Loaded>,
    warnings: Vec<String>,
}

#[pymethods]
impl Tracker {
    /// A tracker with the options in `argv` (command-line form).
    #[new]
    #[pyo3(signature = (argv, fps=None))]
    fn new(argv: Vec<String>, fps: Option<f64>) -> PyResult<Self> {
        let a = track_args(&argv)?;
        Ok(Tracker {
            settings: a.settings(),
            session: None,
            fps: fps_or(fps, FrameRate::from_estimate_or_default(None))?,
            depth_file: a.depth.file().map(|(p, k)| (p.to_path_buf(), k)),
            camera_given: a.camera.given(),
            depth: None,
            warnings: Vec::new(),
        })
    }

    /// Warnings of the finished track (a depth map valid only in part).
    fn warnings(&self) -> Vec<String> {
        self.warnings.clone()
    }

    /// Tracks one frame of `width × height` pixels of `channels` (3: RGB, 4:
    /// RGBA) bytes each, rows top to bottom; returns `(index, status, faces,
    /// rms_px)`.
    fn push(
        &mut self,
        py: Python<'_>,
        data: &[u8],
        width: u32,
        height: u32,
        channels: u32,
    ) -> PyResult<(usize, String, usize, Option<f64>)> {
        let format = match channels {
            3 => PixelFormat::Rgb8,
            4 => PixelFormat::Rgba8,
            c => {
                return Err(value_error(format!(
                    "a frame has 3 (RGB) or 4 (RGBA) channels, got {c}"
                )))
            }
        };
        if self.session.is_none() {
            if let Some((path, need_k)) = &self.depth_file {
                let d = load_depth(path, *need_k, width, height).map_err(any_error)?;
                self.settings = d.settings_for(self.settings, self.camera_given);
                self.depth = Some(d);
            }
        }
        let settings = self.settings;
        if self.session.is_none() {
            self.session = Some(
                TrackSession::new(width, height, &settings)
                    .map_err(|e| solve_error(&e, &settings, None))?,
            );
        }
        let session = self.session.as_mut().expect("made above");
        let stride = width as usize * format.channels();
        let report = py
            .detach(|| session.push_strided(width, height, data, stride, format))
            .map_err(|e| solve_error(&e, &settings, None))?;
        let status = serde_json::to_value(report.status)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        Ok((report.index, status, report.faces, report.rms_px))
    }

    /// Frames tracked so far.
    fn frames(&self) -> usize {
        self.session.as_ref().map_or(0, TrackSession::frames)
    }

    /// Smooths the track (as the options say), flags suspect frames and
    /// returns it.
    fn finish(&mut self, py: Python<'_>) -> PyResult<Track> {
        let settings = self.settings;
        let Some(session) = self.session.as_mut() else {
            return Err(value_error("no frames were tracked"));
        };
        let result = py
            .detach(|| session.finish().cloned())
            .map_err(|e| solve_error(&e, &settings, None))?;
        let made_with = *session.settings();
        let track = finished(
            py,
            result,
            made_with,
            self.fps,
            self.depth.as_ref(),
            &mut self.warnings,
        )?;
        Ok(track)
    }
}

/// Frames of a video or frame folder, decoded by the command line's decoder.
#[pyclass(module = "proxypose._native")]
struct FrameReader {
    /// Behind a lock because Python objects may be shared between threads;
    /// only one call uses the decoder at a time anyway.
    source: Mutex<Box<dyn FrameSource>>,
}

impl FrameReader {
    fn source(&self) -> std::sync::MutexGuard<'_, Box<dyn FrameSource>> {
        self.source.lock().unwrap_or_else(|p| p.into_inner())
    }
}

#[pymethods]
impl FrameReader {
    /// Opens `path` (the first frame is decoded here).
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let source = py.detach(|| open_video(&path)).map_err(video_error)?;
        Ok(FrameReader {
            source: Mutex::new(source),
        })
    }

    /// `(width, height, fps or None, frame count or None, rotation, format,
    /// warnings)`.
    #[allow(clippy::type_complexity)]
    fn info(&self) -> (u32, u32, Option<f64>, Option<u64>, u32, String, Vec<String>) {
        let source = self.source();
        let i = source.info();
        (
            i.width,
            i.height,
            i.fps,
            i.frame_count,
            i.rotation,
            i.format.clone(),
            i.warnings.clone(),
        )
    }

    /// The next frame as `(rgb bytes, width, height)`, or `None` at the end.
    fn next<'py>(&mut self, py: Python<'py>) -> PyResult<Option<(Bound<'py, PyBytes>, u32, u32)>> {
        // `&mut self`: PyO3 refuses a second caller while this one decodes,
        // so the lock is never contended.
        let source = self.source.get_mut().unwrap_or_else(|p| p.into_inner());
        let frame = py.detach(|| source.next_frame()).map_err(video_error)?;
        Ok(frame.map(|f| (PyBytes::new(py, &f.data), f.width, f.height)))
    }
}

/// Reads and checks a track file as the command line does; the settings
/// block is kept when there is one.
#[pyfunction]
fn read_track(path: PathBuf) -> PyResult<Track> {
    let file = load_track(&path).map_err(any_error)?;
    let settings = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|mut v| v.get_mut("settings").map(serde_json::Value::take))
        .and_then(|s| serde_json::from_value::<TrackSettings>(s).ok());
    Ok(Track::from_file(
        file,
        settings,
        FrameRate::from_estimate_or_default(None),
    ))
}

/// Multi-query bundle adjustment of `tracks` with the options in `argv`
/// (`proxypose bundle`'s): the refined tracks and `(scales, scale_std,
/// iterations, converged, initial_cost, final_cost)`.
#[pyfunction]
#[allow(clippy::type_complexity)]
fn bundle(
    py: Python<'_>,
    tracks: Vec<PyRef<'_, Track>>,
    argv: Vec<String>,
) -> PyResult<(Vec<Track>, (Vec<f64>, Vec<f64>, usize, bool, f64, f64))> {
    let mut v: Vec<String> = ["track0.json", "track1.json", "--out", "-"]
        .map(String::from)
        .to_vec();
    v.extend(argv);
    let options: TrackerOptions = match parse_cli(&["bundle"], &v)? {
        Command::Bundle(a) => bundle_options(&a),
        _ => unreachable!("parsed as the bundle command"),
    };
    // The priors' weights are per scene unit², and every track's scale is
    // what the adjustment estimates.
    if let Some((i, u)) = tracks
        .iter()
        .enumerate()
        .find_map(|(i, t)| t.file.units.as_ref().map(|u| (i, u)))
    {
        return Err(value_error(format!(
            "track {i}: a track in {u:?} (made with a depth map); bundle adjustment takes \
             unitless tracks: track the proxies without depth=/da3="
        )));
    }
    let results: Vec<TrackResult> = tracks.iter().map(|t| t.result.clone()).collect();
    let fps: Vec<FrameRate> = tracks.iter().map(|t| t.fps).collect();
    let ba = py
        .detach(|| bundle_tracks(&results, &options))
        .map_err(value_error)?;
    let docs = ba.documents();
    let out = docs
        .into_iter()
        .zip(fps)
        .map(|(d, f)| Track::from_file(d, None, f))
        .collect();
    Ok((
        out,
        (
            ba.scales.clone(),
            ba.scale_std.clone(),
            ba.iterations,
            ba.converged,
            ba.initial_cost,
            ba.final_cost,
        ),
    ))
}

/// The metrics `proxypose eval --json` prints for `track` against a ground
/// truth (given as a file, or as JSON text named `gt_name`), and the camera
/// warning it gives, if any.
#[pyfunction]
#[pyo3(signature = (track, track_name, gt_path, gt_text, rot_threshold_deg))]
fn evaluate(
    py: Python<'_>,
    track: &Track,
    track_name: PathBuf,
    gt_path: PathBuf,
    gt_text: Option<String>,
    rot_threshold_deg: f64,
) -> PyResult<(String, Option<String>)> {
    if !(rot_threshold_deg.is_finite() && rot_threshold_deg >= 0.0) {
        return Err(value_error(format!(
            "rot_threshold_deg must be a finite number >= 0, got {rot_threshold_deg}"
        )));
    }
    let gt = match gt_text {
        Some(text) => GroundTruth::parse(&text).map_err(|r| {
            value_error(format!(
                "{}: not a ground-truth file: {r}",
                gt_path.display()
            ))
        })?,
        None => GroundTruth::load(&gt_path).map_err(|e| match &e {
            proxypose::gt::GtError::Read { source, .. }
                if source.kind() == std::io::ErrorKind::NotFound =>
            {
                PyFileNotFoundError::new_err(e.to_string())
            }
            _ => value_error(e),
        })?,
    };
    let warning = camera_mismatch(&track.file, &gt, &track_name, &gt_path);
    let e = py
        .detach(|| evaluate_track(&track.file, &gt, rot_threshold_deg, &track_name, &gt_path))
        .map_err(any_error)?;
    let json =
        serde_json::to_string(&e.to_json_value().map_err(value_error)?).map_err(value_error)?;
    Ok((json, warning))
}

/// The camera a user gives (the command line's `--fov-deg`, `--focal`,
/// `--principal-point`) for a `width × height` image: the solver's
/// intrinsics and default cube, errors in the command line's terms.
fn camera(
    width: u32,
    height: u32,
    fov_deg: Option<f64>,
    focal_px: Option<f64>,
    principal_point: Option<[f64; 2]>,
) -> PyResult<(Intrinsics, Cube, TrackSettings)> {
    let settings = TrackSettings {
        camera: CameraSpec {
            fov_deg,
            focal_px,
            principal_point,
            cube_edge: None,
        },
        ..TrackSettings::default()
    };
    let err = |e: SolveError| solve_error(&e, &settings, None);
    let k = settings.camera.intrinsics(width, height).map_err(err)?;
    let cube = settings.camera.cube(&k).map_err(err)?;
    Ok((k, cube, settings))
}

/// `(fx, fy, cx, cy, cube_edge)` of the camera a user gives.
#[pyfunction]
#[pyo3(signature = (width, height, fov_deg=None, focal_px=None, principal_point=None))]
fn camera_of(
    width: u32,
    height: u32,
    fov_deg: Option<f64>,
    focal_px: Option<f64>,
    principal_point: Option<[f64; 2]>,
) -> PyResult<(f64, f64, f64, f64, f64)> {
    let (k, cube, _) = camera(width, height, fov_deg, focal_px, principal_point)?;
    Ok((k.fx, k.fy, k.cx, k.cy, cube.edge))
}

/// The canonical first-frame pose `(R rows, t)` of `query` in that camera.
#[pyfunction]
#[pyo3(signature = (query, width, height, fov_deg=None, focal_px=None, principal_point=None))]
fn canonical(
    query: [f64; 2],
    width: u32,
    height: u32,
    fov_deg: Option<f64>,
    focal_px: Option<f64>,
    principal_point: Option<[f64; 2]>,
) -> PyResult<([[f64; 3]; 3], [f64; 3])> {
    let (k, _, _) = camera(width, height, fov_deg, focal_px, principal_point)?;
    let q = Vector2::new(query[0], query[1]);
    if !(q.x.is_finite() && q.y.is_finite() && k.contains(&q)) {
        return Err(value_error(format!(
            "query pixel ({}, {}) is outside the {width}x{height} image",
            query[0], query[1]
        )));
    }
    let p = canonical_pose(&k, q);
    Ok((p.rows(), p.t.into()))
}

/// Proxy frames of the poses (`R` rows, `t`), rendered by the solver's
/// renderer as `proxypose render` renders them; `width × height × 3` RGB bytes
/// a frame, all frames in one buffer.
#[pyfunction]
#[pyo3(signature = (rotations, translations, width, height, fov_deg, cube_edge=None, aa="ss2"))]
#[allow(clippy::too_many_arguments)]
fn render_frames<'py>(
    py: Python<'py>,
    rotations: Vec<[[f64; 3]; 3]>,
    translations: Vec<[f64; 3]>,
    width: u32,
    height: u32,
    fov_deg: f64,
    cube_edge: Option<f64>,
    aa: &str,
) -> PyResult<Bound<'py, PyBytes>> {
    if rotations.len() != translations.len() {
        return Err(value_error(format!(
            "{} rotations but {} translations",
            rotations.len(),
            translations.len()
        )));
    }
    let aa = match aa {
        "exact" => AntiAlias::Exact,
        "ss2" => AntiAlias::Supersample(2),
        "ss4" => AntiAlias::Supersample(4),
        other => {
            return Err(value_error(format!(
                "aa must be \"exact\", \"ss2\" or \"ss4\", got {other:?}"
            )))
        }
    };
    let (k, default_cube, _) = camera(width, height, Some(fov_deg), None, None)?;
    let cube = match cube_edge {
        None => default_cube,
        Some(e) if e.is_finite() && e > 0.0 => Cube::new(e),
        Some(e) => return Err(value_error(format!("cube_edge must be positive, got {e}"))),
    };
    let poses: Vec<Pose> = rotations
        .iter()
        .zip(&translations)
        .map(|(r, t)| Pose::from_rows(*r, *t))
        .collect();
    if let Some(i) = poses.iter().position(|p| !p.is_valid(1e-4)) {
        return Err(value_error(format!(
            "frame {i}: R is not a rotation or t is not finite"
        )));
    }
    let data = py.detach(|| {
        let mut renderer = proxypose_solver::Renderer::new();
        let mut frame = proxypose_solver::RgbImage::new(k.width, k.height);
        let mut out = Vec::with_capacity(poses.len() * frame.data.len());
        for p in &poses {
            renderer.render_into(&cube, p, &k, aa, &mut frame);
            out.extend_from_slice(&frame.data);
        }
        out
    });
    Ok(PyBytes::new(py, &data))
}

/// The solver's option table as JSON (`proxypose.options()`).
#[pyfunction]
fn option_table_json() -> PyResult<String> {
    serde_json::to_string(&option_table()).map_err(value_error)
}

/// The tracking options of `proxypose track` as Python keywords: `(keyword,
/// value name or "" for a switch, help, heading)`, from the command line's
/// own definitions (whose help comes from the option table), in `--help`
/// order.
#[pyfunction]
fn track_options() -> Vec<(String, String, String, String)> {
    use clap::CommandFactory;
    let cli = Cli::command();
    let Some(track) = cli.find_subcommand("track") else {
        return Vec::new();
    };
    track
        .get_arguments()
        .filter(|a| !a.is_positional() && a.get_long().is_some())
        .map(|a| {
            let takes_value = a.get_action().takes_values();
            (
                a.get_long().unwrap_or_default().replace('-', "_"),
                if takes_value {
                    a.get_value_names()
                        .and_then(|n| n.first().map(|s| s.to_string()))
                        .unwrap_or_default()
                } else {
                    String::new()
                },
                {
                    let help = a.get_help().map(|h| h.to_string()).unwrap_or_default();
                    let values: Vec<String> = a
                        .get_possible_values()
                        .iter()
                        .map(|v| format!("{:?}", v.get_name()))
                        .collect();
                    if takes_value && !values.is_empty() {
                        format!("{help} (one of {})", values.join(", "))
                    } else {
                        help
                    }
                },
                a.get_help_heading().unwrap_or("").to_string(),
            )
        })
        .collect()
}

/// The `proxypose` version (the workspace's one version).
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

/// The extension module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Track>()?;
    m.add_class::<Tracker>()?;
    m.add_class::<FrameReader>()?;
    m.add_function(wrap_pyfunction!(track_path, m)?)?;
    m.add_function(wrap_pyfunction!(read_track, m)?)?;
    m.add_function(wrap_pyfunction!(bundle, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(camera_of, m)?)?;
    m.add_function(wrap_pyfunction!(canonical, m)?)?;
    m.add_function(wrap_pyfunction!(render_frames, m)?)?;
    m.add_function(wrap_pyfunction!(option_table_json, m)?)?;
    m.add_function(wrap_pyfunction!(track_options, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    Ok(())
}
