//! `proxypose track`: video in; track JSON, CSV, TUM and an overlay video out.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use proxypose_solver::frame::FrameStatus;
use proxypose_solver::track::InitSource;
use proxypose_solver::{
    track_csv, track_json, track_tum, FrameRate, TrackFile, TrackResult, TrackerOptions,
};

use super::args::{
    check_distinct, check_output_file, check_parent, parse_pixel, same_path, CameraArgs,
    DetectArgs, SmoothArgs,
};
use super::depth::{DepthArgs, Loaded};
use super::{points, progress_bar, Flat};
use crate::generate::points as points_file;
use crate::generate::run::{proxy_geometry, CameraChoice, PrincipalPoint};
use crate::overlay::{write_overlay, SourcePanel};
use crate::pipeline::{track_video_with, Parallel, TrackRun, TrackSettings};
use crate::video::open_video;
use crate::video::{write_atomic, OutputKind};

/// Arguments of `proxypose track`.
#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct TrackArgs {
    /// The proxy video: MP4/H.264, WebM/VP9, GIF, or a folder of numbered
    /// PNG/JPEG frames.
    #[arg(value_name = "INPUT")]
    pub input: PathBuf,
    /// The marked pixel the proxy was generated for, "U,V" in proxy-video
    /// pixels (x right, y down, pixel centres at integers). Without it the
    /// cube's canonical corner is found in frame 1.
    #[arg(long, value_name = "U,V", value_parser = parse_pixel, allow_hyphen_values = true)]
    pub query: Option<[f64; 2]>,
    /// Focal length.
    #[command(flatten)]
    pub camera: CameraArgs,
    /// The track, as proxypose.track/1 JSON (with the settings it was made
    /// with; the same bytes as the page's download of the same track).
    #[arg(long, value_name = "FILE", default_value = "track.json")]
    pub out: PathBuf,
    /// Also write the poses as CSV, one row a frame: index, status, suspect,
    /// faces, rms_px, tx, ty, tz (scene units), qx, qy, qz, qw, rx, ry, rz
    /// (axis-angle, radians), rot_std_deg.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Also write the poses in the TUM trajectory format
    /// (timestamp tx ty tz qx qy qz qw; timestamp in seconds).
    #[arg(long, value_name = "FILE")]
    pub tum: Option<PathBuf>,
    /// Frame rate for the TUM timestamps and the overlay video, frames per
    /// second, snapped to a nominal rate as the video's is (29.97 is
    /// 30000/1001). Default: the video's, or 24 for a frame folder.
    #[arg(long, value_name = "FPS", value_parser = fps_value)]
    pub fps: Option<FrameRate>,
    /// Also write the run's timing (seconds per stage, ms per frame, peak
    /// memory) as JSON: it varies from run to run, so it is not part of the
    /// track file.
    #[arg(long, value_name = "FILE.json")]
    pub timing: Option<PathBuf>,
    /// Also write an overlay video: the proxy frames with the detected faces
    /// (white), the reprojected cube (magenta) and its axes (x red, y green,
    /// z blue) drawn over them, and a status box (green detected, yellow
    /// predicted, red suspect). .mp4, .webm, or a folder name for PNG frames.
    #[arg(long, value_name = "FILE")]
    pub vis: Option<PathBuf>,
    /// The source video the proxy was generated from: the overlay shows it
    /// beside the proxy with the cube's axes at the tracked point. With
    /// --points, the video the points were marked on (default: the file's
    /// "video_path", relative to the file's folder).
    #[arg(long, value_name = "SOURCE_VIDEO")]
    pub source: Option<PathBuf>,
    /// The released annotator's points file (points.json: {"frame_index": N,
    /// "groups": {"group_0": [[u, v], ...], ...}}, source pixels). INPUT is
    /// then the folder of proxies GROUP-K.mp4 that `generate --points --out`
    /// writes, and --out (and --vis) are folders: one track per point in the
    /// source camera, GROUP-K.json, and one bundle track per group of two or
    /// more points, GROUP.bundle.json — the files `generate --points --track`
    /// writes. The camera options describe the proxy camera as without
    /// --points (--fov-deg of the proxy, default 45; --focal in proxy
    /// pixels); the principal point is the crop's centre, as generated.
    #[arg(long, value_name = "points.json",
          conflicts_with_all = ["query", "source_query", "csv", "tum", "timing", "principal_point",
                                "depth", "da3"])]
    pub points: Option<PathBuf>,
    /// With --points: track again a point whose track exists (by default it
    /// is kept, so an interrupted run goes on where it stopped).
    #[arg(long, requires = "points")]
    pub force: bool,
    /// The marked pixel in source-video pixels, "U,V": it fixes the square crop
    /// the proxy was cut from. Default: a centred crop.
    #[arg(long, value_name = "U,V", value_parser = parse_pixel, requires = "source",
          allow_hyphen_values = true)]
    pub source_query: Option<[f64; 2]>,
    /// Keep the per-frame poses: skip temporal smoothing.
    #[arg(long)]
    pub no_smooth: bool,
    /// Threads: 1 decodes and tracks on one thread; any other count (0: one
    /// a core) detects faces on that many threads, overlapped with decoding
    /// (FFmpeg's own threads too beyond 2) and with the matching of earlier
    /// frames. The track is the same whatever the count.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub threads: usize,
    /// Detector and per-frame solver settings.
    #[command(flatten)]
    pub detect: DetectArgs,
    /// Smoothing settings.
    #[command(flatten)]
    pub smooth: SmoothArgs,
    /// A depth map of the video: metric scale and depth prior.
    #[command(flatten)]
    pub depth: DepthArgs,
}

/// A frame rate (frames per second) normalised by the solver's rule.
fn fps_value(s: &str) -> Result<FrameRate, String> {
    let v = super::args::positive(s)?;
    FrameRate::from_estimate(v).ok_or_else(|| {
        format!(
            "must be at most {} frames per second, got {s}",
            proxypose_solver::track_text::MAX_FPS
        )
    })
}

impl TrackArgs {
    /// The tracking settings these arguments ask for.
    pub fn settings(&self) -> TrackSettings {
        let mut tracker = self
            .smooth
            .apply_prior_scale(self.detect.apply(TrackerOptions::default()));
        tracker.smooth = (!self.no_smooth).then(|| {
            self.smooth
                .apply(tracker.smooth.unwrap_or_default(), self.detect.huber_px)
        });
        TrackSettings {
            camera: self.camera.spec(),
            query: self.query,
            tracker,
        }
    }
}

/// Numbers of the closing summary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Frames in the track.
    pub frames: usize,
    /// Frames posed from their own faces.
    pub detected: usize,
    /// Frames given the constant-velocity prediction.
    pub predicted: usize,
    /// Frames flagged suspect.
    pub suspect: usize,
    /// Mean reprojection RMS over detected frames, px.
    pub mean_rms_px: f64,
}

impl Summary {
    /// Counts over a track.
    pub fn of(r: &TrackResult) -> Summary {
        let det: Vec<f64> = r
            .frames
            .iter()
            .filter(|f| f.status == FrameStatus::Detected)
            .map(|f| f.rms_px)
            .filter(|v| v.is_finite())
            .collect();
        Summary {
            frames: r.frames.len(),
            detected: r
                .frames
                .iter()
                .filter(|f| f.status == FrameStatus::Detected)
                .count(),
            predicted: r
                .frames
                .iter()
                .filter(|f| f.status != FrameStatus::Detected)
                .count(),
            suspect: r.frames.iter().filter(|f| f.suspect).count(),
            mean_rms_px: if det.is_empty() {
                f64::NAN
            } else {
                det.iter().sum::<f64>() / det.len() as f64
            },
        }
    }
}

/// Prints the closing summary of a run to stdout.
pub fn print_summary(run: &TrackRun, input: &Path) {
    let r = &run.result;
    let s = Summary::of(r);
    let t = &run.timing;
    println!(
        "tracked {} ({}, {} frames)",
        input.display(),
        run.info.format,
        s.frames
    );
    if let (InitSource::Detected, Some(q)) = (r.init, r.query) {
        println!(
            "  query: not given; found the cube's corner in frame 1 at ({:.2}, {:.2}) px",
            q[0], q[1]
        );
    }
    println!(
        "  frames: {} detected, {} predicted, {} suspect",
        s.detected, s.predicted, s.suspect
    );
    println!(
        "  mean reprojection RMS: {:.3} px (detected frames)",
        s.mean_rms_px
    );
    println!("  smoothing: {}", if r.smoothed { "on" } else { "off" });
    println!(
        "  time: {:.2} s ({:.2} ms per frame: decode {:.2}, track {:.2}, smooth {:.2})",
        t.total_s,
        t.ms_per_frame,
        1e3 * t.decode_s / t.frames as f64,
        1e3 * t.track_s / t.frames as f64,
        1e3 * t.smooth_s / t.frames as f64
    );
    if let Some(m) = t.peak_rss_mib {
        println!("  peak memory: {m:.1} MiB");
    }
}

/// The paths this run writes, checked before any work.
pub struct Outputs<'a> {
    /// Track JSON.
    pub json: &'a Path,
    /// CSV.
    pub csv: Option<&'a Path>,
    /// TUM.
    pub tum: Option<&'a Path>,
    /// Overlay video.
    pub vis: Option<&'a Path>,
    /// Timing JSON.
    pub timing: Option<&'a Path>,
}

impl Outputs<'_> {
    /// Every output by the option that names it.
    fn named(&self) -> Vec<(&Path, &'static str)> {
        let mut v = vec![(self.json, "--out")];
        v.extend(self.csv.map(|p| (p, "--csv")));
        v.extend(self.tum.map(|p| (p, "--tum")));
        v.extend(self.vis.map(|p| (p, "--vis")));
        v.extend(self.timing.map(|p| (p, "--timing")));
        v
    }

    fn check(&self, input: &Path, source: Option<&Path>) -> anyhow::Result<()> {
        let mut inputs = vec![(input, "the input video")];
        inputs.extend(source.map(|p| (p, "the --source video")));
        check_distinct(&inputs, &self.named())?;
        check_output_file(self.json, "track")?;
        if let Some(p) = self.csv {
            check_output_file(p, "CSV file")?;
        }
        if let Some(p) = self.tum {
            check_output_file(p, "TUM file")?;
        }
        if let Some(p) = self.timing {
            check_output_file(p, "timing file")?;
        }
        if let Some(p) = self.vis {
            OutputKind::from_path(p).flat()?;
            check_parent(p, "overlay video")?;
        }
        Ok(())
    }
}

/// Tracks `input` and writes the outputs; shared with `proxypose demo`.
pub fn track_and_write(
    input: &Path,
    settings: &TrackSettings,
    out: &Outputs<'_>,
    fps_override: Option<FrameRate>,
    source: Option<&SourcePanel>,
    parallel: Parallel,
    depth: Option<&Loaded>,
) -> anyhow::Result<TrackRun> {
    out.check(input, source.map(|s| s.path.as_path()))?;
    if let Some(s) = source {
        if !s.path.exists() {
            anyhow::bail!("{}: no such file or folder", s.path.display());
        }
    }
    let bar = progress_bar(None, "tracking");
    let run = track_video_with(input, settings, parallel, |n, info| {
        if n == 1 {
            for w in &info.warnings {
                bar.suspend(|| eprintln!("proxypose: warning: {w}"));
            }
            if let Some(len) = info.frame_count {
                bar.set_length(len);
            }
        }
        bar.set_position(n);
    });
    bar.finish_and_clear();
    let mut run = run.flat()?;
    if let Some(f) = fps_override {
        run.fps = f;
    }
    let metric = depth
        .map(|d| {
            let info = d.apply(&mut run.result, settings)?;
            d.report(&info);
            anyhow::Ok(info)
        })
        .transpose()?;
    // The track file holds what the track is and how it was made, nothing
    // that varies from run to run: the page writes the same bytes for it.
    let mut track_file = TrackFile::from_result(&run.result);
    if let Some(info) = metric {
        track_file.to_metric(info).flat()?;
    }
    let json = track_json(&track_file, Some(&run.settings)).flat()?;
    let csv = out.csv.map(|_| track_csv(&track_file));
    let tum = out.tum.map(|_| track_tum(&track_file, run.fps));
    drop(track_file);
    let timing = out
        .timing
        .map(|_| serde_json::to_string_pretty(&run.timing).map(|t| t + "\n"))
        .transpose()
        .context("serialising the timing")?;
    // The overlay goes first: it is the output most likely to fail (encoder,
    // disk space), and a failure then leaves no text output of a half-done run.
    if let Some(vis) = out.vis {
        let bar = progress_bar(Some(run.result.frames.len() as u64), "overlay");
        write_overlay(&run.result, input, source, vis, run.fps.fps(), |n| {
            bar.set_position(n)
        })
        .flat()?;
        bar.finish_and_clear();
    }
    write_atomic(out.json, json.as_bytes()).flat()?;
    if let (Some(p), Some(text)) = (out.csv, csv) {
        write_atomic(p, text.as_bytes()).flat()?;
    }
    if let (Some(p), Some(text)) = (out.tum, tum) {
        write_atomic(p, text.as_bytes()).flat()?;
    }
    if let (Some(p), Some(text)) = (out.timing, timing) {
        write_atomic(p, text.as_bytes()).flat()?;
    }
    Ok(run)
}

pub(super) fn run(a: &TrackArgs) -> anyhow::Result<()> {
    if let Some(points) = &a.points {
        return run_points(a, points);
    }
    if a.source.is_some() && a.vis.is_none() {
        anyhow::bail!("--source is shown beside the proxy in the --vis overlay; give --vis too");
    }
    let depth = a.depth.load_for(&a.input)?;
    let settings = match &depth {
        Some(d) => d.settings_for(a.settings(), a.camera.given()),
        None => a.settings(),
    };
    let source = a.source.as_ref().map(|p| SourcePanel {
        path: p.clone(),
        query: a.source_query,
    });
    let outputs = Outputs {
        json: &a.out,
        csv: a.csv.as_deref(),
        tum: a.tum.as_deref(),
        vis: a.vis.as_deref(),
        timing: a.timing.as_deref(),
    };
    let run = track_and_write(
        &a.input,
        &settings,
        &outputs,
        a.fps,
        source.as_ref(),
        Parallel::threads(a.threads),
        depth.as_ref(),
    )?;
    print_summary(&run, &a.input);
    let mut wrote = vec![a.out.display().to_string()];
    wrote.extend(outputs.csv.map(|p| p.display().to_string()));
    wrote.extend(outputs.tum.map(|p| p.display().to_string()));
    wrote.extend(outputs.vis.map(|p| p.display().to_string()));
    wrote.extend(outputs.timing.map(|p| p.display().to_string()));
    println!("  wrote: {}", wrote.join(", "));
    Ok(())
}

/// `track PROXIES --points FILE --out TRACKS`: the proxy of every point of
/// the file tracked in its source's camera, then one bundle track per group,
/// as `generate --points --track` does after generating.
fn run_points(a: &TrackArgs, file: &Path) -> anyhow::Result<()> {
    let points = points_file::load(file)?;
    let source = match (&a.source, &points.video_path) {
        (Some(s), _) => s.clone(),
        (None, Some(v)) => file.parent().unwrap_or(Path::new("")).join(v),
        (None, None) => anyhow::bail!(
            "{}: the points file names no \"video_path\"; give --source VIDEO (the video the \
             points were marked on)",
            file.display()
        ),
    };
    if !a.input.is_dir() {
        anyhow::bail!(
            "{}: with --points, INPUT is the folder of proxies GROUP-K.mp4 (as `generate --points \
             --out` writes them)",
            a.input.display()
        );
    }
    points::check_folder(&a.out, "--out")?;
    if let Some(v) = &a.vis {
        points::check_folder(v, "--vis")?;
        if same_path(v, &a.out) || same_path(v, &a.input) {
            anyhow::bail!(
                "{}: --vis must be a folder of its own (it writes GROUP-K.mp4)",
                v.display()
            );
        }
    }
    if !source.exists() {
        anyhow::bail!(
            "{}: no such file or folder (the source video of {})",
            source.display(),
            file.display()
        );
    }
    let video = open_video(&source).flat()?;
    let (w, h) = (video.info().width, video.info().height);
    let fps = a
        .fps
        .unwrap_or_else(|| crate::pipeline::frame_rate(video.info()))
        .fps();
    drop(video);
    points_file::check(&points, file, w, h)?;
    // Every proxy is looked for before any work, so a missing one cannot end
    // a long run half way.
    let all = points.points();
    let mut proxies = vec![];
    for (name, _) in &all {
        let found = ["mp4", "webm", "gif"]
            .iter()
            .map(|e| a.input.join(format!("{name}.{e}")))
            .chain([a.input.join(name)])
            .find(|p| p.exists());
        match found {
            Some(p) => proxies.push(p),
            None => anyhow::bail!(
                "{}: no proxy for point {name} of {} (looked for {name}.mp4, .webm, .gif and a \
                 frame folder {name}/)",
                a.input.display(),
                file.display()
            ),
        }
    }
    let size = {
        let v = open_video(&proxies[0]).flat()?;
        v.info().width
    };
    let choice = match (a.camera.focal, a.camera.fov_deg) {
        // The proxy's focal length, px, as the source's: the crop scales
        // every focal length by the same factor.
        (Some(f), _) => CameraChoice::SourceFocalPx(f * f64::from(w.min(h)) / f64::from(size)),
        (None, Some(d)) => CameraChoice::CropFovDeg(d),
        (None, None) => CameraChoice::default(),
    };
    let settings = a.settings();
    for d in std::iter::once(&a.out).chain(a.vis.as_ref()) {
        std::fs::create_dir_all(d)
            .map_err(|e| anyhow::anyhow!("{}: cannot create the folder ({e})", d.display()))?;
    }
    let mut retracked = HashSet::new();
    let bar = progress_bar(Some(all.len() as u64), "points");
    for ((name, q), proxy) in all.iter().zip(&proxies) {
        let track = a.out.join(format!("{name}.json"));
        let vis = a.vis.as_ref().map(|d| d.join(format!("{name}.mp4")));
        let done = track.is_file() && vis.as_ref().is_none_or(|v| v.is_file());
        if done && !a.force {
            bar.suspend(|| println!("point {name}: skipped: its track exists (--force redoes it)"));
            bar.inc(1);
            continue;
        }
        let geometry =
            proxy_geometry(&source, &choice, PrincipalPoint::Released, (w, h), *q, size).flat()?;
        let panel = SourcePanel {
            path: source.clone(),
            query: Some(*q),
        };
        let (frames, detected) = points::track_proxy_file(
            &geometry,
            &settings.tracker,
            proxy,
            &track,
            vis.as_deref().map(|v| (v, &panel)),
            fps,
            None,
        )?;
        retracked.insert(name.clone());
        bar.suspend(|| {
            println!(
                "point {name} ({}, {}): cube found in {detected} of {frames} frames of {}; wrote {}",
                q[0],
                q[1],
                proxy.display(),
                track.display()
            )
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    // The bundle's smoothing is the one asked for the tracks.
    let options = crate::cli::bundle::options_of(&a.smooth, a.detect.huber_px);
    points::bundle_groups(&points, (&a.out, &a.out), &options, a.force, &retracked)
}
