//! Tracking a proxy video from a file: decode one frame, push it to the
//! solver's streaming [`TrackSession`], drop it, repeat; then smooth. Memory is the
//! decoder's plus a few hundred bytes a frame of the track itself, whatever
//! the video's length.

use std::path::{Path, PathBuf};
use std::sync::mpsc::sync_channel;
use std::time::{Duration, Instant};

pub use proxypose_solver::{CameraSpec, FrameRate, TrackSettings};
use proxypose_solver::{
    DetectedFrame, FrameDetector, FrameReport, SolveError, TrackResult, TrackSession,
};
use serde::Serialize;

use crate::video::{open_video_with_threads, FrameSource, Picture, VideoError, VideoInfo};

/// Frame rate assumed where the input does not tell (a frame folder).
pub const DEFAULT_FPS: f64 = 24.0;

/// The command-line option that sets the camera `c` asks for, for messages:
/// `--fov-deg 45`, `--focal 600`, `--focal 600 --principal-point 300,200`.
pub fn camera_option(c: &CameraSpec) -> String {
    let c = c.normalized();
    match (c.fov_deg, c.focal_px, c.principal_point) {
        (_, Some(f), Some([cx, cy])) => format!("--focal {f} --principal-point {cx},{cy}"),
        (_, Some(f), None) => format!("--focal {f}"),
        (Some(d), None, _) => format!("--fov-deg {d}"),
        (None, None, _) => "--fov-deg".into(),
    }
}

/// The command-line option behind a solver setting key
/// ([`SolveError::InvalidSetting`]'s `field`), with the value `settings`
/// gave it.
pub fn setting_option(field: &str, settings: &TrackSettings) -> String {
    let c = settings.camera;
    let pair = |p: Option<[f64; 2]>| p.map(|[a, b]| format!(" {a},{b}")).unwrap_or_default();
    let num = |v: Option<f64>| v.map(|v| format!(" {v}")).unwrap_or_default();
    match field {
        "fov_deg" => format!("--fov-deg{}", num(c.normalized().fov_deg)),
        "focal_px" => format!("--focal{}", num(c.focal_px)),
        "principal_point" => format!("--principal-point{}", pair(c.principal_point)),
        "query" => format!("--query{}", pair(settings.query)),
        other => other.to_string(),
    }
}

/// A solver error in the command line's terms: a setting named by its
/// option (`--fov-deg 200: ...`), frame-1 refusals with the options to check,
/// anything else as the solver's reason.
pub fn cli_reason(e: &SolveError, settings: &TrackSettings) -> String {
    match e {
        SolveError::InvalidSetting { field, reason } => {
            format!("{}: {reason}", setting_option(field, settings))
        }
        SolveError::FirstFrame {
            faces,
            query,
            query_given,
        } if *faces > 0 => {
            let camera = camera_option(&settings.camera);
            match (query, query_given) {
                (Some(q), true) => format!(
                    "the {faces} face(s) found in frame 1 do not match the canonical cube of \
                     query ({}, {}); check --query and the camera ({camera})",
                    q[0], q[1]
                ),
                (q, _) => format!(
                    "the {faces} face(s) found in frame 1 do not match the canonical cube{}; \
                     give --query and check the camera ({camera})",
                    q.map(|q| format!(" of the corner found at ({:.2}, {:.2})", q[0], q[1]))
                        .unwrap_or_default()
                ),
            }
        }
        e => solve_reason(e),
    }
}

/// Why a video could not be tracked. `Display` is one line naming the file.
#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    /// Reading or decoding the video failed.
    #[error(transparent)]
    Video(#[from] VideoError),
    /// The solver refused the settings or a frame.
    #[error("{}: {reason}", path.display())]
    Solve {
        /// The video.
        path: PathBuf,
        /// The solver's error.
        source: SolveError,
        /// Its message in the command line's terms ([`cli_reason`]).
        reason: String,
    },
}

impl TrackError {
    fn solve(path: &Path, settings: &TrackSettings, source: SolveError) -> TrackError {
        TrackError::Solve {
            path: path.to_path_buf(),
            reason: cli_reason(&source, settings),
            source,
        }
    }
}

/// The message inside a [`SolveError`], without its category prefix.
pub fn solve_reason(e: &SolveError) -> String {
    e.reason()
}

/// Wall-clock time of a run, by stage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Timing {
    /// Frames tracked.
    pub frames: u64,
    /// Decoding and colour conversion (opening included), seconds.
    pub decode_s: f64,
    /// Detection, matching and per-frame PnP, seconds.
    pub track_s: f64,
    /// Temporal smoothing and suspect flags ([`TrackSession::finish`]), seconds.
    pub smooth_s: f64,
    /// The whole run, seconds.
    pub total_s: f64,
    /// `total_s` per frame, milliseconds.
    pub ms_per_frame: f64,
    /// Peak resident memory of the process so far, MiB (Linux only).
    pub peak_rss_mib: Option<f64>,
}

/// A finished tracking run.
#[derive(Debug, Clone)]
pub struct TrackRun {
    /// The track.
    pub result: TrackResult,
    /// The settings it was made with (camera default explicit).
    pub settings: TrackSettings,
    /// What the decoder said about the input.
    pub info: VideoInfo,
    /// Frame rate for timestamps: the input's, normalised
    /// ([`FrameRate::from_estimate`]), or 24 where the input does not tell.
    pub fps: FrameRate,
    /// Stage times.
    pub timing: Timing,
}

/// The input's frame rate, normalised as every shell normalises it
/// ([`FrameRate::from_estimate`]), or [`DEFAULT_FPS`] where it does not tell.
pub fn frame_rate(info: &VideoInfo) -> FrameRate {
    FrameRate::from_estimate_or_default(info.fps)
}

/// Peak resident set size of this process, bytes (`VmHWM`; Linux only).
pub fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Opens `path` and checks the camera and query against its size: what can go
/// wrong before any frame is tracked.
pub fn prepare(
    path: &Path,
    settings: &TrackSettings,
) -> Result<(Box<dyn FrameSource>, TrackSession), TrackError> {
    prepare_with(path, settings, Parallel::default())
}

fn prepare_with(
    path: &Path,
    settings: &TrackSettings,
    parallel: Parallel,
) -> Result<(Box<dyn FrameSource>, TrackSession), TrackError> {
    let source = open_video_with_threads(path, parallel.decoder_threads)?;
    let info = source.info();
    let session = TrackSession::new(info.width, info.height, settings)
        .map_err(|e| TrackError::solve(path, settings, e))?;
    Ok((source, session))
}

/// How [`track_video_with`] spreads a run over the machine's cores. Every
/// choice gives the same track, bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Parallel {
    /// FFmpeg's decoding threads ([`decoder_threading`](crate::video::decoder_threading):
    /// 0 lets FFmpeg pick, 1 decodes on the thread that reads).
    pub decoder_threads: usize,
    /// Decode and detect on threads of their own, ahead of the matching and
    /// PnP (which need the previous pose, so stay in frame order): decoding
    /// and detection then overlap with matching instead of adding to it.
    pub overlap: bool,
    /// Detecting threads when overlapped (at least 1), frames dealt to them
    /// in turn: detection is most of a frame's work and needs no other
    /// frame, so one thread of it would bound the run on a machine with
    /// cores to spare.
    pub detectors: usize,
}

impl Default for Parallel {
    fn default() -> Self {
        Parallel::threads(0)
    }
}

impl Parallel {
    /// The command line's `--threads N`: 1 runs everything on the calling
    /// thread (FFmpeg's included), as before threads were used; any other
    /// count (0: one a core) detects on that many threads, overlapped with
    /// decoding and matching. FFmpeg decodes on one thread of its own where
    /// the detectors number two or fewer (its frame threads then only add
    /// work to cores the detectors already keep busy), with as many threads
    /// as the detectors beyond that, where one decoding thread would bound
    /// the run.
    pub fn threads(n: usize) -> Self {
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        let detectors = if n == 0 { cores } else { n }.clamp(1, MAX_DETECTORS);
        Parallel {
            decoder_threads: match n {
                1 => 1,
                _ if detectors <= 2 => 1,
                _ => detectors,
            },
            overlap: n != 1,
            detectors,
        }
    }
}

/// More detecting threads than this only add memory ([`AHEAD`] frames
/// each): matching, which stays on one thread, is then the bound.
const MAX_DETECTORS: usize = 16;

/// Frames a stage may run ahead of the next, decoded or detected: a bound on
/// memory (a few frames, whatever the video's length) with room to absorb one
/// slow frame.
const AHEAD: usize = 4;

/// Tracks the video or frame folder at `path` with the solver's
/// [`TrackSession`] (the frame loop every shell shares): decode a frame, push
/// it, drop it, with decoding and detection overlapped with matching
/// ([`Parallel::default`]). `progress` is called after every frame with the
/// number of frames done and the input's description.
pub fn track_video(
    path: &Path,
    settings: &TrackSettings,
    progress: impl FnMut(u64, &VideoInfo),
) -> Result<TrackRun, TrackError> {
    track_video_with(path, settings, Parallel::default(), progress)
}

/// [`track_video`] spread over threads as `parallel` says.
///
/// Overlapped, a decoding thread feeds a detecting thread, which feeds this
/// one's matching through channels of [`AHEAD`] frames; frame 1 is tracked
/// here first, since it calibrates the detector. Errors come in frame order,
/// as without threads: the first frame that fails decides the error.
pub fn track_video_with(
    path: &Path,
    settings: &TrackSettings,
    parallel: Parallel,
    mut progress: impl FnMut(u64, &VideoInfo),
) -> Result<TrackRun, TrackError> {
    let start = Instant::now();
    let (mut source, mut session) = prepare_with(path, settings, parallel)?;
    let info = source.info().clone();
    let opened = start.elapsed();
    let solve = |e| TrackError::solve(path, settings, e);
    let (decode, track) = if parallel.overlap {
        track_overlapped(
            source,
            &mut session,
            &info,
            parallel.detectors,
            &solve,
            &mut progress,
        )?
    } else {
        let mut decode = Duration::ZERO;
        let mut track = Duration::ZERO;
        let mut detector: Option<FrameDetector> = None;
        loop {
            let t0 = Instant::now();
            let Some(frame) = source.next_picture()? else {
                break;
            };
            let t1 = Instant::now();
            decode += t1 - t0;
            // Frame 1 calibrates the detector; the later frames go through
            // the same detection the overlapped loop runs on its thread.
            match detector.as_mut() {
                None => {
                    push_first(&mut session, &frame).map_err(solve)?;
                    detector = session.frame_detector();
                }
                Some(d) => {
                    session.push_detected(detect(d, &frame)).map_err(solve)?;
                }
            }
            track += t1.elapsed();
            progress(session.frames() as u64, &info);
        }
        (decode, track)
    };
    let decode = decode + opened;
    let frames = session.frames() as u64;
    if frames == 0 {
        return Err(VideoError::NoFrames {
            path: path.to_path_buf(),
        }
        .into());
    }
    let t2 = Instant::now();
    session.finish().map_err(solve)?;
    let smooth = t2.elapsed();
    let total = start.elapsed();
    let timing = Timing {
        frames,
        decode_s: decode.as_secs_f64(),
        track_s: track.as_secs_f64(),
        smooth_s: smooth.as_secs_f64(),
        total_s: total.as_secs_f64(),
        ms_per_frame: total.as_secs_f64() * 1e3 / frames as f64,
        peak_rss_mib: peak_rss_bytes().map(|b| b as f64 / (1024.0 * 1024.0)),
    };
    let settings = *session.settings();
    Ok(TrackRun {
        fps: frame_rate(&info),
        result: session.into_result().map_err(solve)?,
        settings,
        info,
        timing,
    })
}

/// The overlapped frame loop of [`track_video_with`]; returns the busy time
/// of decoding and of tracking (detection on its threads plus matching on
/// this one), which overlap in wall-clock time.
///
/// Frame `k` after the first goes to detector `k mod n` and is taken back
/// from it in the same turn, so the frames reach matching in order and an
/// error (sent on in a frame's place) arrives where that frame would have.
fn track_overlapped(
    mut source: Box<dyn FrameSource>,
    session: &mut TrackSession,
    info: &VideoInfo,
    detectors: usize,
    solve: &dyn Fn(SolveError) -> TrackError,
    progress: &mut dyn FnMut(u64, &VideoInfo),
) -> Result<(Duration, Duration), TrackError> {
    let n = detectors.max(1);
    std::thread::scope(|scope| {
        let (first_tx, first_rx) = sync_channel::<Result<Picture, VideoError>>(1);
        let (to_detect, frames_rx): (Vec<_>, Vec<_>) = (0..n)
            .map(|_| sync_channel::<Result<Picture, VideoError>>(AHEAD))
            .unzip();
        let decoder = scope.spawn(move || {
            let mut busy = Duration::ZERO;
            let mut k = 0usize;
            loop {
                let t0 = Instant::now();
                let next = source.next_picture().transpose();
                busy += t0.elapsed();
                // Stops at the end, at an error, or when the reader has gone.
                let Some(next) = next else { break };
                let failed = next.is_err();
                let tx = if k == 0 {
                    &first_tx
                } else {
                    &to_detect[(k - 1) % n]
                };
                if tx.send(next).is_err() || failed {
                    break;
                }
                k += 1;
            }
            busy
        });
        let mut track = Duration::ZERO;
        // Frame 1 here, before any detection runs ahead: it calibrates the
        // detector the later frames are detected with.
        let Ok(first) = first_rx.recv() else {
            return Ok((join(decoder), track));
        };
        let t0 = Instant::now();
        push_first(session, &first?).map_err(solve)?;
        track += t0.elapsed();
        progress(session.frames() as u64, info);
        let detector = session
            .frame_detector()
            .expect("a session that took frame 1 detects frames 2 onwards");
        let mut detected = Vec::with_capacity(n);
        let mut detecting = Vec::with_capacity(n);
        for frames in frames_rx {
            let mut detector = detector.clone();
            let (tx, rx) = sync_channel(AHEAD);
            detected.push(rx);
            detecting.push(scope.spawn(move || {
                let mut busy = Duration::ZERO;
                for next in frames {
                    let t0 = Instant::now();
                    let next = next.map(|f| detect(&mut detector, &f));
                    busy += t0.elapsed();
                    let failed = next.is_err();
                    if tx.send(next).is_err() || failed {
                        break;
                    }
                }
                busy
            }));
        }
        // A detector's channel closes once the frames dealt to it are done,
        // so the first closed one in turn is the end of the video.
        for k in 0.. {
            let Ok(next) = detected[k % n].recv() else {
                break;
            };
            let t0 = Instant::now();
            session.push_detected(next?).map_err(solve)?;
            track += t0.elapsed();
            progress(session.frames() as u64, info);
        }
        drop(detected);
        let detect: Duration = detecting.into_iter().map(join).sum();
        Ok((join(decoder), track + detect))
    })
}

/// Tracks frame 1, which calibrates the session's detector.
fn push_first(session: &mut TrackSession, frame: &Picture) -> Result<FrameReport, SolveError> {
    match frame {
        Picture::Rgb(f) => session.push(&f.as_frame()),
        Picture::Yuv420(f) => session.push_yuv420(&f.as_yuv(), 0),
    }
}

/// Detects a frame after the first: a YUV one converted to RGB only where
/// its faces can be ([`FrameDetector::detect_yuv420`], the same quads).
fn detect(detector: &mut FrameDetector, frame: &Picture) -> DetectedFrame {
    match frame {
        Picture::Rgb(f) => detector.detect(&f.as_frame()),
        Picture::Yuv420(f) => detector.detect_yuv420(&f.as_yuv()),
    }
}

/// Waits for a pipeline thread, passing its panic on as this thread's.
fn join<T>(handle: std::thread::ScopedJoinHandle<'_, T>) -> T {
    handle
        .join()
        .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Without --query, a first frame whose faces fit no canonical cube is
    /// reported with the corner that was found, never as "(NaN, NaN)".
    #[test]
    fn a_first_frame_error_without_a_query_names_the_found_corner() {
        let settings = TrackSettings::default();
        let e = SolveError::FirstFrame {
            faces: 2,
            query: Some([38.5, 47.0]),
            query_given: false,
        };
        let m = cli_reason(&e, &settings);
        assert!(m.contains("(38.50, 47.00)") && !m.contains("NaN"), "{m}");
        assert!(m.contains("--query") && m.contains("--fov-deg 45"), "{m}");
        let e = SolveError::FirstFrame {
            faces: 2,
            query: None,
            query_given: false,
        };
        assert!(!cli_reason(&e, &settings).contains("NaN"));
        let e = SolveError::FirstFrame {
            faces: 0,
            query: None,
            query_given: false,
        };
        assert_eq!(
            cli_reason(&e, &settings),
            "no cube face found in frame 1 (is this a proxy video?)"
        );
    }

    /// Settings the solver refuses are named by the options that set them.
    #[test]
    fn refused_settings_name_their_option() {
        let settings = TrackSettings {
            camera: CameraSpec::focal_centre(600.0, 9000.0, 1.0),
            query: Some([1.0, 2.0]),
            ..TrackSettings::default()
        };
        let e = settings.camera.intrinsics(512, 512).unwrap_err();
        let m = cli_reason(&e, &settings);
        assert!(
            m.starts_with("--principal-point 9000,1: principal point"),
            "{m}"
        );
        let fov = TrackSettings {
            camera: CameraSpec::fov(200.0),
            ..TrackSettings::default()
        };
        let e = fov.camera.intrinsics(512, 512).unwrap_err();
        assert!(cli_reason(&e, &fov).starts_with("--fov-deg 200: "));
        assert_eq!(camera_option(&CameraSpec::default()), "--fov-deg 45");
        assert_eq!(setting_option("query", &settings), "--query 1,2");
    }
}
