//! `proxypose generate`: a proxy video from a source video and one marked
//! pixel, with the model folder's ONNX graphs.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};

use super::args::{check_distinct, check_output_file, check_parent, is_inside, parse_pixel};
use super::depth::Loaded;
use super::{points, Flat};
use crate::generate::onnx::{Device, SessionOptions};
use crate::generate::points as points_file;
use crate::generate::prep::ShortClip;
use crate::generate::run::{
    generate_cached, proxy_geometry, CameraChoice, GenerateRequest, Generated, Inputs, ModelCache,
    PrincipalPoint, Stage,
};
use crate::overlay::SourcePanel;
use crate::video::{
    open_video, while_locked, OutputKind, PartialGuard, Quality, VideoWriter, WriterOptions,
};
use proxypose_solver::TrackerOptions;

/// Where the graphs run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DeviceArg {
    /// ONNX Runtime's CPU provider (fine for the tiny test model; the real
    /// 14B model needs a GPU).
    Cpu,
    /// The CUDA provider: needs onnxruntime-gpu's library and an NVIDIA GPU.
    Cuda,
}

/// Where the proxy camera's principal point is (see [`PrincipalPoint`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PrincipalPointArg {
    /// The released pipeline's rule.
    Released,
    /// The crop's centre.
    CropCentre,
    /// The source's centre mapped through the crop.
    SourceCentre,
}

/// Arguments of `proxypose generate`.
#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct GenerateArgs {
    /// The source video (MP4, WebM, GIF, ... or a folder of numbered
    /// PNG/JPEG frames).
    pub video: PathBuf,
    /// The marked pixel, "U,V" in source-video pixels (x right, y down, pixel
    /// centres at integers). The proxy cube's corner sits there in frame 1.
    #[arg(long, value_name = "U,V", value_parser = parse_pixel, allow_hyphen_values = true,
          required_unless_present = "points")]
    pub query: Option<[f64; 2]>,
    /// Instead of --query: the released annotator's points file
    /// ({"video_path": ..., "frame_index": N, "groups": {"group_0": [[u, v],
    /// ...], ...}}). One proxy per point, each with its own crop, from frame
    /// N on; --out, --save-inputs, --track and --vis are then folders,
    /// holding GROUP-K.mp4, GROUP-K/, GROUP-K.json and GROUP-K.mp4 for point
    /// K of each group, and --track also GROUP.bundle.json for every group
    /// of two or more points (their multi-query bundle adjustment). The
    /// whole file is checked before any work.
    #[arg(long, value_name = "points.json", conflicts_with_all = ["query", "start"])]
    pub points: Option<PathBuf>,
    /// With --points: redo a point whose outputs all exist already (by
    /// default it is skipped, so that an interrupted run can be resumed; a
    /// point whose proxy exists but not its track is only tracked).
    #[arg(long, requires = "points")]
    pub force: bool,
    /// The model folder (manifest.json, the ONNX graphs, the prompt
    /// embedding), e.g. one made by generator-native/export/export_wan.py.
    #[arg(long, value_name = "DIR")]
    pub models: PathBuf,
    /// Horizontal field of view of the square crop the model sees, degrees
    /// (0.5 to 160). Default 45, the camera the model was trained with.
    #[arg(long, value_name = "DEG", conflicts_with_all = ["focal", "da3"])]
    pub fov_deg: Option<f64>,
    /// Focal length of the source video, source pixels (instead of --fov-deg).
    #[arg(long, value_name = "PX", conflicts_with = "da3")]
    pub focal: Option<f64>,
    /// Read the camera from a Depth Anything 3 result (.npz with
    /// "intrinsics" and "depth"): frame 0's, rescaled to the source video's
    /// size, as the released pipeline does (fx and fy averaged).
    /// With --track, its "depth" (if any) also makes the track metric, as
    /// --depth does.
    #[arg(long, value_name = "FILE.npz")]
    pub da3: Option<PathBuf>,
    /// With --track: per-frame metric depth of the source video (.npz with
    /// "depth" [N, H, W] in metres, one map per source frame, and optionally
    /// "intrinsics", then the camera as with --da3): the depth at the
    /// tracked point in the first frame sets the metric scale (the track is
    /// written in metres, "units": "m"), later frames' depth is a soft prior
    /// on the track's where the two agree (docs/depth.md).
    #[arg(long, value_name = "FILE.npz", conflicts_with_all = ["da3", "points"], requires = "track")]
    pub depth: Option<PathBuf>,
    /// Set for the per-point runs of --points: their tracks are bundled,
    /// and a bundle of tracks each scaled by its own map sample would mix
    /// scales, so --da3's depth is not applied to them.
    #[arg(skip)]
    pub no_depth: bool,
    /// Proxy frames to write, from --start on; default the model's clip
    /// length (49). The model still sees 49 source frames (see --pad-short
    /// for a shorter video). More than that (with --query): windows of 49
    /// frames overlapping by one, generated in order, each from the track
    /// so far; --out is then a folder of window proxies and windows.json,
    /// and --track the chained track (docs/long-videos.md).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub frames: Option<u32>,
    /// Source frames to skip: the clip starts at this frame (0-based), and
    /// the query pixel is where the surface is in that frame.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub start: usize,
    /// A video with fewer frames than the model's clip (49) from --start on
    /// is refused by default (the graphs have a fixed length and the
    /// released pipeline never pads); with this the last frame is repeated
    /// to fill the clip, and only the video's own frames are written. Not
    /// the released pipeline.
    #[arg(long)]
    pub pad_short: bool,
    /// The proxy camera's principal point. "released" (default, reproduces
    /// the released pipeline): the crop's centre, (256, 256) at 512, or with
    /// --da3 DA3's principal point mapped through the crop. "crop-centre":
    /// always the crop's centre. "source-centre": the source video's centre
    /// mapped through the crop, the geometric camera of a crop of a centred
    /// camera (off the proxy's centre when the query is near the source's
    /// edge; choose it when the source's principal point is known to be its
    /// centre and the poses must be in that camera, not the model's).
    #[arg(long, value_enum, value_name = "RULE", default_value = "released")]
    pub proxy_principal_point: PrincipalPointArg,
    /// Flow-matching sampling steps. Default: the manifest's (50). 0: only
    /// prepare the model's inputs (needs --save-inputs; no --out, no ONNX
    /// Runtime).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(0..=1000))]
    pub steps: Option<u32>,
    /// Write what the model is given into this folder: clip/000.png, ...
    /// (the source clip as the VAE encoder receives it: RGB8 after crop and
    /// resize), first_proxy_frame.png (the canonical first proxy frame) and
    /// camera.json (crop_box [x1, y1, x2, y2] in source pixels, intrinsics
    /// {fx, fy, cx, cy, width, height} at the model's size, query [u, v] in
    /// proxy pixels as the first frame is rendered from it).
    #[arg(long, value_name = "DIR")]
    pub save_inputs: Option<PathBuf>,
    /// Classifier-free guidance scale, >= 0 (1: conditional branch only, half
    /// the cost). Default: the manifest's (3.0).
    #[arg(long, value_name = "S", value_parser = guidance_scale)]
    pub cfg: Option<f32>,
    /// First-frame noise-schedule offset, timesteps of 1000 (0 to 1000).
    /// Default: the manifest's (500).
    #[arg(long, value_name = "T", value_parser = timestep_offset)]
    pub noise_offset: Option<f32>,
    /// Seed of the initial noise: the same seed, inputs, model, device and
    /// --threads give the same video, byte for byte (ONNX Runtime splits its
    /// sums by thread count).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub seed: u64,
    /// Where the graphs run.
    #[arg(long, value_enum, default_value = "cpu")]
    pub device: DeviceArg,
    /// Intra-op threads for ONNX Runtime, 0 to 1024 (0: its choice).
    #[arg(long, value_name = "N", default_value_t = 0, value_parser = thread_count)]
    pub threads: usize,
    /// The ONNX Runtime shared library (libonnxruntime.so.1.31.1 from PyPI's
    /// onnxruntime or onnxruntime-gpu wheel). Default: $ORT_DYLIB_PATH.
    #[arg(long, value_name = "PATH")]
    pub ort_lib: Option<PathBuf>,
    /// The proxy video to write (.mp4, .webm, or a folder for PNG frames);
    /// required unless --steps 0.
    #[arg(long, value_name = "PROXY.mp4")]
    pub out: Option<PathBuf>,
    /// Also track the proxy and write the track here, in the source video's
    /// camera (proxypose.track/1 JSON). With --points a folder (see there).
    #[arg(long, value_name = "TRACK.json")]
    pub track: Option<PathBuf>,
    /// Also write an overlay video (with --track): the proxy frames with the
    /// detected faces, the reprojected cube and its axes, beside the source
    /// video with the axes at the tracked point. With --points a folder.
    #[arg(long, value_name = "OVERLAY.mp4", requires = "track")]
    pub vis: Option<PathBuf>,
    /// H.264/VP9 quality of the proxy video (constant rate factor, 0 to 51;
    /// lower is better).
    #[arg(long, value_name = "CRF", default_value_t = 18, value_parser = clap::value_parser!(u8).range(0..=51))]
    pub crf: u8,
}

/// A guidance scale: a finite number >= 0 (negative would push away from
/// the source video).
fn guidance_scale(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("must be a finite number >= 0, got {s}")),
    }
}

/// A timestep offset: 0 to 1000 (the schedule's timesteps run from 1000 to 0).
fn timestep_offset(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if (0.0..=1000.0).contains(&v) => Ok(v),
        _ => Err(format!("must be a timestep from 0 to 1000, got {s}")),
    }
}

/// Intra-op threads: far more than cores only makes ONNX Runtime spawn them.
fn thread_count(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if n <= 1024 => Ok(n),
        _ => Err(format!("must be a whole number from 0 to 1024, got {s}")),
    }
}

impl GenerateArgs {
    fn camera(&self) -> CameraChoice {
        // A depth file with intrinsics is the camera, as a DA3 result is.
        let depth_k = self.depth.as_ref().filter(|p| {
            self.focal.is_none()
                && self.fov_deg.is_none()
                && crate::generate::npy::Npz::open(p).is_ok_and(|z| z.has("intrinsics"))
        });
        match (self.da3.as_ref().or(depth_k), self.focal, self.fov_deg) {
            (Some(p), _, _) => CameraChoice::Da3(p.clone()),
            // Intrinsics::from_focal refuses absurd values, naming them.
            (None, Some(f), _) => CameraChoice::SourceFocalPx(f),
            (None, None, Some(d)) => CameraChoice::CropFovDeg(d),
            (None, None, None) => CameraChoice::default(),
        }
    }
}

fn bar() -> ProgressBar {
    let bar = ProgressBar::new(0);
    let style =
        ProgressStyle::with_template("{prefix:>9} [{bar:30}] {pos}/{len}  {elapsed} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
    bar.set_style(style);
    bar
}

pub(super) fn run(a: &GenerateArgs) -> anyhow::Result<()> {
    run_cached(a, &mut ModelCache::new())
}

/// [`run`] with the model's sessions kept in `cache` for the next call.
pub(crate) fn run_cached(a: &GenerateArgs, cache: &mut ModelCache) -> anyhow::Result<()> {
    if let Some(points) = &a.points {
        return run_points(a, points, cache);
    }
    if let Some(clip) = super::generate_windows::windowed(a)? {
        return super::generate_windows::run(a, cache, clip);
    }
    let Some(query) = a.query else {
        anyhow::bail!("give --query U,V or --points FILE");
    };
    let prepare_only = a.steps == Some(0);
    if prepare_only && a.save_inputs.is_none() {
        anyhow::bail!(
            "--steps 0 prepares the model's inputs only; give --save-inputs DIR to write them"
        );
    }
    let out_path = match (&a.out, prepare_only) {
        (Some(p), _) => Some(p.as_path()),
        (None, true) => None,
        (None, false) => anyhow::bail!(
            "--out PROXY.mp4 is required (only --steps 0 with --save-inputs runs without it)"
        ),
    };
    if prepare_only && (a.track.is_some() || out_path.is_some()) {
        anyhow::bail!("--steps 0 runs no model, so there is no proxy for --out or --track");
    }
    // Outputs are checked before any work, so a long run cannot end in a
    // path error.
    let mut outputs = vec![];
    outputs.extend(out_path.map(|p| (p, "--out")));
    outputs.extend(a.track.as_deref().map(|p| (p, "--track")));
    outputs.extend(a.vis.as_deref().map(|p| (p, "--vis")));
    outputs.extend(a.save_inputs.as_deref().map(|p| (p, "--save-inputs")));
    check_distinct(
        &[
            (a.video.as_path(), "the source video"),
            (a.models.as_path(), "the --models folder"),
        ],
        &outputs,
    )?;
    // The model folder's files are the user's, and expensive to remake.
    for (p, what) in &outputs {
        if is_inside(p, &a.models) || is_inside(&a.models, p) {
            anyhow::bail!(
                "{}: {what} would write into the --models folder {}; choose another output name",
                p.display(),
                a.models.display()
            );
        }
    }
    if let Some(out) = out_path {
        OutputKind::from_path(out).flat()?;
        check_parent(out, "proxy video")?;
    }
    if let Some(t) = &a.track {
        check_output_file(t, "track")?;
    }
    if let Some(v) = &a.vis {
        OutputKind::from_path(v).flat()?;
        check_parent(v, "overlay video")?;
    }
    if let Some(d) = &a.save_inputs {
        check_inputs_dir(d)?;
    }
    if !a.video.exists() {
        anyhow::bail!("{}: no such file or folder", a.video.display());
    }
    // A bad depth file is refused before the long generation.
    let depth = if a.track.is_some() {
        source_depth(a)?
    } else {
        None
    };
    if let Some(d) = &depth {
        check_depth_frames(d, &a.video)?;
    }
    let req = request(a, query);
    let bar = bar();
    let g = generate_cached(&req, cache, |stage| match stage {
        Stage::Loading => bar.set_prefix("loading"),
        Stage::Reading(n, total) => {
            bar.set_prefix("reading");
            bar.set_length(total as u64);
            bar.set_position(n as u64);
        }
        Stage::Encoding => bar.set_prefix("encoding"),
        Stage::Step(n, total) => {
            if n == 1 {
                bar.reset();
            }
            bar.set_prefix("sampling");
            bar.set_length(total as u64);
            bar.set_position(n as u64);
        }
        Stage::Decoding => bar.set_prefix("decoding"),
    });
    bar.finish_and_clear();
    let g = g.flat()?;
    let c = g.crop;
    let crop_line = format!(
        "  crop: {}x{} at ({}, {}) -> {}x{}; proxy camera: focal {:.2} px, centre ({:.2}, {:.2}); query ({:.2}, {:.2})",
        c.width,
        c.height,
        c.x0,
        c.y0,
        c.out_width,
        c.out_height,
        g.proxy_camera.fx,
        g.proxy_camera.cx,
        g.proxy_camera.cy,
        g.proxy_query[0],
        g.proxy_query[1]
    );
    if let (Some(dir), Some(inputs)) = (&a.save_inputs, &g.inputs) {
        save_inputs(dir, &g, inputs)?;
    }
    let Some(out_path) = out_path else {
        println!(
            "prepared the inputs of {} frames of {}x{} from {} (no model run)",
            g.frames_read,
            g.proxy_camera.width,
            g.proxy_camera.height,
            a.video.display()
        );
        println!("{crop_line}");
        if let Some(d) = &a.save_inputs {
            println!("  wrote: {}", d.display());
        }
        return Ok(());
    };

    let out = write_proxy(out_path, &g, a.crf)?;
    // The proxy is kept whatever happens to its track: it is the expensive
    // part, and a track can be redone from it.
    let kept = |e: anyhow::Error| {
        anyhow::anyhow!("{e} (the proxy video was written to {})", out.display())
    };
    let detected = track_and_vis(a, &g, &out, query, depth.as_ref()).map_err(kept)?;
    let t = g.timing;
    println!(
        "generated {} proxy frames of {}x{} from {} ({} steps, cfg {}, seed {}; {} source frames used)",
        g.frames.len(),
        g.proxy_camera.width,
        g.proxy_camera.height,
        a.video.display(),
        g.steps,
        g.cfg,
        a.seed,
        g.frames_read
    );
    println!("{crop_line}");
    println!(
        "  time: load {:.1} s, read {:.1} s, encode {:.1} s, sample {:.1} s ({:.2} s/step), decode {:.1} s",
        t.load_s,
        t.read_s,
        t.encode_s,
        t.sample_s,
        t.sample_s / g.steps.max(1) as f64,
        t.decode_s
    );
    // `proxypose track` assumes a centred principal point; the proxy's follows
    // the crop, so say how to track it again with the right camera.
    let k = g.proxy_camera;
    println!(
        "  to track it again: proxypose track {} --query {:.4},{:.4} --focal {:.4} --principal-point {:.4},{:.4}",
        out.display(),
        g.proxy_query[0],
        g.proxy_query[1],
        k.fx,
        k.cx,
        k.cy
    );
    let mut wrote = vec![out.display().to_string()];
    if let (Some(p), Some(detected)) = (&a.track, detected) {
        println!(
            "  track: cube found in {detected} of {} frames",
            g.frames.len()
        );
        wrote.push(p.display().to_string());
    }
    wrote.extend(a.vis.as_ref().map(|p| p.display().to_string()));
    wrote.extend(a.save_inputs.as_ref().map(|p| p.display().to_string()));
    println!("  wrote: {}", wrote.join(", "));
    Ok(())
}

/// The generation request of one query from the command's arguments.
pub(super) fn request(a: &GenerateArgs, query: [f64; 2]) -> GenerateRequest {
    GenerateRequest {
        video: a.video.clone(),
        query,
        models: a.models.clone(),
        camera: a.camera(),
        principal_point: match a.proxy_principal_point {
            PrincipalPointArg::Released => PrincipalPoint::Released,
            PrincipalPointArg::CropCentre => PrincipalPoint::CropCentre,
            PrincipalPointArg::SourceCentre => PrincipalPoint::SourceCentre,
        },
        short: if a.pad_short {
            ShortClip::PadLast
        } else {
            ShortClip::Refuse
        },
        keep_inputs: a.save_inputs.is_some(),
        frames: a.frames.map(|n| n as usize),
        start: a.start,
        steps: a.steps.map(|n| n as usize),
        cfg: a.cfg,
        noise_offset: a.noise_offset,
        seed: a.seed,
        session: SessionOptions {
            device: match a.device {
                DeviceArg::Cpu => Device::Cpu,
                DeviceArg::Cuda => Device::Cuda,
            },
            threads: a.threads,
        },
        ort_lib: a.ort_lib.clone(),
    }
}

/// Writes a generated proxy video at `path` (H.264/VP9 at quality `crf`,
/// or PNG frames); returns the path written.
pub(super) fn write_proxy(path: &Path, g: &Generated, crf: u8) -> anyhow::Result<PathBuf> {
    let mut writer = VideoWriter::create(
        path,
        WriterOptions {
            fps: g.fps,
            quality: Quality::Crf(crf),
            pad_odd: true,
            // A seed names one video, byte for byte.
            deterministic: true,
        },
    )
    .flat()?;
    for f in &g.frames {
        writer.write_frame(f).flat()?;
    }
    writer.finish().flat()
}

/// `--track` and `--vis` of one query: tracks `g`'s frames (the proxy
/// written to `out`) and writes the track and the overlay; returns the frames
/// where the cube was found (`None` without `--track`).
fn track_and_vis(
    a: &GenerateArgs,
    g: &Generated,
    out: &Path,
    query: [f64; 2],
    depth: Option<&Loaded>,
) -> anyhow::Result<Option<usize>> {
    let Some(path) = &a.track else {
        return Ok(None);
    };
    // The proxy is tracked as written (decoded from `out`), not from the
    // frames before encoding: then this track is the one `track --points`,
    // the page and the Python package get from the same file.
    let panel = SourcePanel {
        path: a.video.clone(),
        query: Some(query),
    };
    let maps = depth
        .map(|d| {
            d.maps()
                .frames_range(a.start, g.frames.len())
                .map_err(|e| d.error(e))
        })
        .transpose()?;
    let (_, detected) = points::track_proxy_file(
        &g.geometry(),
        &TrackerOptions::default(),
        out,
        path,
        a.vis.as_deref().map(|v| (v, &panel)),
        g.fps,
        maps.as_ref().zip(depth),
    )?;
    Ok(Some(detected))
}

/// The depth file of `--depth`, or of `--da3` when it holds "depth", for
/// the source video; `None` without either.
pub(super) fn source_depth(a: &GenerateArgs) -> anyhow::Result<Option<Loaded>> {
    if a.no_depth {
        return Ok(None);
    }
    let path = match (&a.depth, &a.da3) {
        (Some(p), _) => p,
        (None, Some(p)) if crate::generate::npy::Npz::open(p).is_ok_and(|z| z.has("depth")) => p,
        _ => return Ok(None),
    };
    let info = open_video(&a.video).flat()?.info().clone();
    super::depth::load(path, false, info.width, info.height).map(Some)
}

/// Refuses a depth file whose map count is not `video`'s frame count (one
/// map a source frame): with another count its frames cannot be told apart.
pub(super) fn check_depth_frames(d: &Loaded, video: &Path) -> anyhow::Result<()> {
    let total = super::generate_windows::video_frames(video)?;
    if d.maps().frames() != total {
        return Err(d.error(format!(
            "{} depth maps, but {} has {total} frames (one map a source frame)",
            d.maps().frames(),
            video.display()
        )));
    }
    Ok(())
}

/// Tracks a proxy that an earlier run wrote (`one.out`) without running the
/// model again: the crop and cameras follow from the source's size, the
/// query and the options alone, and the frames are read from the proxy.
fn track_existing(one: &GenerateArgs, query: [f64; 2], source: (u32, u32)) -> anyhow::Result<()> {
    let (Some(out), Some(track)) = (&one.out, &one.track) else {
        return Ok(());
    };
    let req = request(one, query);
    let size = {
        let video = open_video(out).flat()?;
        video.info().width
    };
    let geometry = proxy_geometry(
        &req.video,
        &req.camera,
        req.principal_point,
        source,
        query,
        size,
    )
    .flat()?;
    let panel = SourcePanel {
        path: one.video.clone(),
        query: Some(query),
    };
    let fps = crate::pipeline::frame_rate(open_video(&one.video).flat()?.info()).fps();
    let (frames, detected) = points::track_proxy_file(
        &geometry,
        &TrackerOptions::default(),
        out,
        track,
        one.vis.as_deref().map(|v| (v, &panel)),
        fps,
        None,
    )?;
    println!(
        "  tracked the existing proxy {}: cube found in {detected} of {frames} frames; wrote {}",
        out.display(),
        track.display()
    );
    Ok(())
}

/// `generate --points FILE`: the file checked whole against the video, then
/// one run per point with its own outputs, then with `--track` one bundle
/// adjustment per group of two or more points.
fn run_points(a: &GenerateArgs, file: &Path, cache: &mut ModelCache) -> anyhow::Result<()> {
    let folders = [
        (&a.out, "--out"),
        (&a.save_inputs, "--save-inputs"),
        (&a.track, "--track"),
        (&a.vis, "--vis"),
    ];
    for (dir, what) in folders {
        if let Some(d) = dir {
            points::check_folder(d, what)?;
        }
    }
    if let (Some(o), Some(v)) = (&a.out, &a.vis) {
        if super::args::same_path(o, v) {
            anyhow::bail!(
                "{}: --out and --vis are the same folder, and both write GROUP-K.mp4; choose \
                 another --vis folder",
                v.display()
            );
        }
    }
    if a.steps == Some(0) && a.track.is_some() {
        anyhow::bail!("--steps 0 runs no model, so there is no proxy for --track");
    }
    if a.track.is_some() && a.out.is_none() {
        anyhow::bail!("--track with --points needs --out PROXIES/ (the proxies it tracks)");
    }
    if !a.video.exists() {
        anyhow::bail!("{}: no such file or folder", a.video.display());
    }
    let points = points_file::load(file)?;
    let mut source = open_video(&a.video).flat()?;
    let (w, h) = (source.info().width, source.info().height);
    points_file::check(&points, file, w, h)?;
    for n in 0..=points.frame_index {
        if source.next_frame().flat()?.is_none() {
            anyhow::bail!(
                "{}: frame_index {}: the video {} has only {n} frames",
                file.display(),
                points.frame_index,
                a.video.display()
            );
        }
    }
    drop(source);
    for (d, _) in folders {
        if let Some(d) = d {
            std::fs::create_dir_all(d)
                .map_err(|e| anyhow::anyhow!("{}: cannot create the folder ({e})", d.display()))?;
        }
    }
    let all = points.points();
    let mut ran = std::collections::HashSet::new();
    // The estimate of the time left is the mean time of the points run so
    // far (skipped ones take none) times the points left: every point runs
    // the same graphs on a clip of the same size.
    let (mut spent, mut timed) = (0.0f64, 0usize);
    for (i, (name, q)) in all.iter().enumerate() {
        println!(
            "point {}/{} {name} ({}, {}) of {}",
            i + 1,
            all.len(),
            q[0],
            q[1],
            file.display()
        );
        let one = GenerateArgs {
            query: Some(*q),
            points: None,
            no_depth: true,
            force: false,
            start: points.frame_index,
            out: a.out.as_ref().map(|d| d.join(format!("{name}.mp4"))),
            save_inputs: a.save_inputs.as_ref().map(|d| d.join(name)),
            track: a.track.as_ref().map(|d| d.join(format!("{name}.json"))),
            vis: a.vis.as_ref().map(|d| d.join(format!("{name}.mp4"))),
            ..a.clone()
        };
        // Outputs are written whole or not at all, so existing ones are
        // complete.
        let proxy_done = one.out.as_ref().is_none_or(|p| p.is_file())
            && one
                .save_inputs
                .as_ref()
                .is_none_or(|d| d.join("camera.json").is_file());
        let tracked = [&one.track, &one.vis]
            .iter()
            .all(|p| p.as_ref().is_none_or(|p| p.is_file()));
        if proxy_done && !a.force {
            if tracked {
                println!("  skipped: its outputs exist (--force redoes it)");
            } else {
                ran.insert(name.clone());
                track_existing(&one, *q, (w, h))?;
            }
            continue;
        }
        ran.insert(name.clone());
        let t = std::time::Instant::now();
        run_cached(&one, cache)?;
        spent += t.elapsed().as_secs_f64();
        timed += 1;
        let left = all.len() - i - 1;
        if left > 0 {
            println!(
                "  {:.1} s; {left} point(s) left, about {:.0} s",
                t.elapsed().as_secs_f64(),
                spent / timed as f64 * left as f64
            );
        }
    }
    let Some(track_dir) = &a.track else {
        return Ok(());
    };
    points::bundle_groups(
        &points,
        (track_dir, track_dir),
        &TrackerOptions::default(),
        a.force,
        &ran,
    )
}

/// Refuses a `--save-inputs` folder that exists and holds anything but a
/// previous run's inputs (so that a typo cannot replace a folder of other
/// files), or whose parent cannot take it.
fn check_inputs_dir(dir: &Path) -> anyhow::Result<()> {
    if dir.exists() {
        if !dir.is_dir() {
            anyhow::bail!(
                "{}: --save-inputs is a file, expected a folder",
                dir.display()
            );
        }
        let ours = ["clip", "first_proxy_frame.png", "camera.json"];
        let entries = std::fs::read_dir(dir)
            .map_err(|e| anyhow::anyhow!("{}: cannot read the folder: {e}", dir.display()))?;
        for e in entries {
            let name = e?.file_name();
            if !ours.iter().any(|o| name == *o) {
                anyhow::bail!(
                    "{}: --save-inputs folder exists and holds {}, not only a previous run's \
                     inputs; refusing to replace it",
                    dir.display(),
                    name.to_string_lossy()
                );
            }
        }
    }
    check_parent(dir, "--save-inputs folder")
}

/// `camera.json` of `--save-inputs`: the crop, the proxy camera and the query
/// as the model's inputs were made from them.
#[derive(serde::Serialize)]
struct SavedCamera {
    format: &'static str,
    /// `[x1, y1, x2, y2]`, source px (x2, y2 exclusive).
    crop_box: [u32; 4],
    /// The proxy camera at the model's size.
    intrinsics: proxypose_solver::track_file::FileIntrinsics,
    /// The query in proxy pixels, as the first proxy frame is rendered.
    query: [f64; 2],
    /// The source video's size, px.
    source_size: [u32; 2],
    /// Source frames in `clip/`.
    frames: usize,
}

/// Writes `--save-inputs`: the folder is built under a temporary name beside
/// `dir` and renamed into place, so `dir` is a whole set or untouched.
fn save_inputs(dir: &Path, g: &Generated, inputs: &Inputs) -> anyhow::Result<()> {
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let err = |what: &str, e: &dyn std::fmt::Display| {
        anyhow::anyhow!("{}: writing {what}: {e}", dir.display())
    };
    let (tmp, _partial) = PartialGuard::create(
        || {
            tempfile::Builder::new()
                .prefix(".save-inputs-")
                .suffix(".partial")
                .tempdir_in(&parent)
        },
        |t| t.path().to_path_buf(),
    )
    .map_err(|e| err("a temporary folder", &e))?;
    // Each file appears with the interrupt handler held off (see
    // `while_locked`).
    let png = |path: &Path, img: &proxypose_solver::RgbImage| -> anyhow::Result<()> {
        while_locked(|| {
            image::save_buffer(
                path,
                &img.data,
                img.width,
                img.height,
                image::ExtendedColorType::Rgb8,
            )
        })
        .map_err(|e| err(&path.display().to_string(), &e))
    };
    let clip = tmp.path().join("clip");
    while_locked(|| std::fs::create_dir(&clip)).map_err(|e| err("clip/", &e))?;
    for (i, f) in inputs.clip.iter().enumerate() {
        png(&clip.join(format!("{i:03}.png")), f)?;
    }
    png(
        &tmp.path().join("first_proxy_frame.png"),
        &inputs.first_proxy_frame,
    )?;
    let c = g.crop;
    let cam = SavedCamera {
        format: "proxypose.inputs/1",
        crop_box: [c.x0, c.y0, c.x0 + c.width, c.y0 + c.height],
        intrinsics: g.proxy_camera.into(),
        query: g.proxy_query,
        source_size: [g.source_camera.width, g.source_camera.height],
        frames: inputs.clip.len(),
    };
    let json = serde_json::to_string_pretty(&cam).map_err(|e| err("camera.json", &e))?;
    while_locked(|| std::fs::write(tmp.path().join("camera.json"), json + "\n"))
        .map_err(|e| err("camera.json", &e))?;
    if dir.exists() {
        std::fs::remove_dir_all(dir).map_err(|e| err("(removing the previous inputs)", &e))?;
    }
    let tmp = tmp.keep();
    std::fs::rename(&tmp, dir).map_err(|e| {
        let _ = std::fs::remove_dir_all(&tmp);
        err("(renaming the folder into place)", &e)
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::run::{cameras, GenerateTiming};
    use nalgebra::{Vector2, Vector3};
    use proxypose_solver::pose::so3_exp;
    use proxypose_solver::{
        canonical_pose, render, AntiAlias, CropResize, Cube, DepthMaps, Pose, TrackFile,
    };

    /// A rendered stand-in for a generated proxy, cut off-centre from a
    /// 640x400 source.
    fn generated(poses_out: &mut Vec<Pose>) -> Generated {
        stand_in(
            [520.0, 120.0],
            |p0, n| {
                let w = Vector3::new(0.1, 1.0, 0.2).normalize() * (1.5f64.to_radians() * n as f64);
                Pose::new(
                    so3_exp(&w) * p0.r,
                    p0.t + Vector3::new(0.0, 0.002 * n as f64, 0.01 * n as f64),
                )
            },
            poses_out,
        )
    }

    /// A rendered stand-in for the proxy of query `q` of a 640x400 source:
    /// frame `n` shows the cube at `pose(canonical pose, n)`.
    fn stand_in(
        q: [f64; 2],
        pose: impl Fn(&Pose, usize) -> Pose,
        poses_out: &mut Vec<Pose>,
    ) -> Generated {
        let q = Vector2::new(q[0], q[1]);
        let crop = CropResize::square_around(640, 400, q, 256).unwrap();
        let (source, proxy) = cameras(
            &CameraChoice::CropFovDeg(45.0),
            PrincipalPoint::Released,
            640,
            400,
            &crop,
        )
        .unwrap();
        let pq = crop.forward(&q);
        let cube = Cube::for_image(proxy.height, proxy.fy);
        let p0 = canonical_pose(&proxy, pq);
        let frames = (0..10)
            .map(|n| {
                let p = pose(&p0, n);
                poses_out.push(p);
                render(&cube, &p, &proxy, AntiAlias::Supersample(2))
            })
            .collect();
        Generated {
            frames,
            inputs: None,
            proxy_camera: proxy,
            source_camera: source,
            crop,
            proxy_query: [pq.x, pq.y],
            fps: 24.0,
            frames_read: 10,
            steps: 1,
            cfg: 3.0,
            timing: GenerateTiming::default(),
        }
    }

    #[test]
    fn the_proxy_track_is_written_in_the_source_camera() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.json");
        let mut truth = vec![];
        let g = generated(&mut truth);
        let (result, detected) =
            points::track_proxy(&g.geometry(), &TrackerOptions::default(), &g.frames, &path)
                .unwrap();
        assert_eq!(detected, 10);
        assert_eq!(result.intrinsics, g.proxy_camera);
        let tf: TrackFile = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        tf.validate().unwrap();
        assert_eq!((tf.intrinsics.width, tf.intrinsics.height), (640, 400));
        assert!((tf.intrinsics.fx - g.source_camera.fx).abs() < 1e-9);
        let q = tf.query.unwrap();
        assert!((q[0] - 520.0).abs() < 1e-9 && (q[1] - 120.0).abs() < 1e-9);
        for (f, p) in tf.poses().iter().zip(&truth) {
            let e = proxypose_solver::pose::rotation_angle(&f.r, &p.r).to_degrees();
            assert!(e < 0.5, "{e}");
        }
    }

    /// `generate --track --depth`: the map is of the source video (here at
    /// a third of its size in each axis), sampled where the track's centre
    /// projects in the source camera, so the track written in the source
    /// camera is in metres at the true scale.
    #[test]
    fn a_depth_map_of_the_source_makes_the_proxy_track_metric() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.json");
        let mut truth = vec![];
        let g = generated(&mut truth);
        let scale = 2.4;
        let (w, h) = (640 / 3, 400 / 3);
        let mut data = Vec::new();
        for p in &truth {
            // A fronto-parallel plane through the true centre.
            data.extend(std::iter::repeat_n((p.t.z * scale) as f32, w * h));
        }
        let maps = DepthMaps::new(truth.len(), h, w, data).unwrap();
        let loaded = super::super::depth::Loaded {
            path: dir.path().join("d.npz"),
            file: crate::generate::da3::DepthFile {
                maps: maps.clone(),
                camera: None,
            },
        };
        points::track_proxy_with_depth(
            &g.geometry(),
            &TrackerOptions::default(),
            &g.frames,
            &path,
            Some((&maps, &loaded)),
        )
        .unwrap();
        let tf: TrackFile = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(tf.units.as_deref(), Some("m"));
        assert!((tf.depth.as_ref().unwrap().scale_m - scale).abs() < 1e-4 * scale);
        for (f, p) in tf.frames.iter().zip(&truth) {
            assert!((f.t[2] / (p.t.z * scale) - 1.0).abs() < 0.01, "{:?}", f.t);
        }
        // A map of another frame count: an error naming the file, no track.
        let other = dir.path().join("u.json");
        let short = maps.frames_range(0, 6).unwrap();
        let e = points::track_proxy_with_depth(
            &g.geometry(),
            &TrackerOptions::default(),
            &g.frames,
            &other,
            Some((&short, &loaded)),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("d.npz") && e.contains("6 frames"), "{e}");
        assert!(!other.exists());
    }

    /// What `generate --track` writes names its proxy's geometry: the
    /// solver recovers the generation's crop, query and camera from the
    /// file and the proxy's size, and tracking the proxy in them (the page's
    /// re-solve) writes the same bytes.
    #[test]
    fn the_source_track_gives_back_the_generation_geometry() {
        let dir = tempfile::tempdir().unwrap();
        let g = crate::generate::run::proxy_geometry(
            Path::new("source.mp4"),
            &CameraChoice::CropFovDeg(45.0),
            PrincipalPoint::Released,
            (640, 400),
            [520.3, 120.7],
            256,
        )
        .unwrap();
        let k = g.proxy_camera;
        let cube = Cube::for_image(k.height, k.fy);
        let p0 = canonical_pose(&k, Vector2::new(g.proxy_query[0], g.proxy_query[1]));
        let frames: Vec<_> = (0..8)
            .map(|n| {
                let w = Vector3::new(0.1, 1.0, 0.2).normalize() * (2f64.to_radians() * n as f64);
                let p = Pose::new(so3_exp(&w) * p0.r, p0.t);
                render(&cube, &p, &k, AntiAlias::Supersample(2))
            })
            .collect();
        let first = dir.path().join("a.json");
        points::track_proxy(&g, &TrackerOptions::default(), &frames, &first).unwrap();
        let text = std::fs::read_to_string(&first).unwrap();
        let tf: TrackFile = serde_json::from_str(&text).unwrap();
        let r = proxypose_solver::ProxyGeometry::of_source_track(&tf, (256, 256)).unwrap();
        assert_eq!(r, g, "the generation's geometry, bit for bit");
        let again = dir.path().join("b.json");
        points::track_proxy(&r, &TrackerOptions::default(), &frames, &again).unwrap();
        assert_eq!(std::fs::read_to_string(&again).unwrap(), text);
    }

    #[test]
    fn a_proxy_without_a_cube_is_an_error_and_no_track() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.json");
        let mut truth = vec![];
        let mut g = generated(&mut truth);
        for f in &mut g.frames {
            f.data.iter_mut().for_each(|v| *v = 0);
        }
        let e = points::track_proxy(&g.geometry(), &TrackerOptions::default(), &g.frames, &path)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no cube face in frame 1"), "{e}");
        assert!(!path.exists());
    }

    /// Two proxies of one rigid surface, each cut around its own query with
    /// the released crop-centre camera, so that their tracks in the source
    /// camera have different principal points: the group's bundle adjustment
    /// takes them and finds the second proxy's true depth.
    #[test]
    fn a_group_of_crop_centre_tracks_is_bundled() {
        let dir = tempfile::tempdir().unwrap();
        let motion = |n: usize| {
            let w = Vector3::new(0.3, 1.0, 0.2).normalize() * (2f64.to_radians() * n as f64);
            Pose::new(so3_exp(&w), Vector3::new(0.02, -0.01, 0.03) * n as f64)
        };
        let scale = 1.25;
        // Track 0's poses: the motion applied to its canonical pose.
        let mut truth_a = vec![];
        let a = stand_in(
            [520.0, 120.0],
            |p0, n| {
                let m = motion(n);
                Pose::new(m.r * p0.r, m.r * p0.t + m.t)
            },
            &mut truth_a,
        );
        // Track 1: the same motion of its cube at `scale` times the depth,
        // drawn at unit depth.
        let b = stand_in(
            [200.0, 250.0],
            |p0, n| {
                let m = motion(n);
                let real = Pose::new(m.r * p0.r, m.r * (p0.t * scale) + m.t);
                Pose::new(real.r, real.t / scale)
            },
            &mut vec![],
        );
        let paths = [dir.path().join("g-0.json"), dir.path().join("g-1.json")];
        points::track_proxy(
            &a.geometry(),
            &TrackerOptions::default(),
            &a.frames,
            &paths[0],
        )
        .unwrap();
        points::track_proxy(
            &b.geometry(),
            &TrackerOptions::default(),
            &b.frames,
            &paths[1],
        )
        .unwrap();
        let files: Vec<TrackFile> = paths
            .iter()
            .map(|p| serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap())
            .collect();
        assert!((files[0].intrinsics.cx - files[1].intrinsics.cx).abs() > 100.0);
        let out = dir.path().join("g.bundle.json");
        let ba = points::bundle_group(&paths, &TrackerOptions::default(), &out).unwrap();
        eprintln!(
            "depth scalar {:.4} ± {:.4} (true {scale}), {} iterations",
            ba.scales[1], ba.scale_std[1], ba.iterations
        );
        assert!((ba.scales[1] - scale).abs() < 0.02, "{:?}", ba.scales);
        let doc: TrackFile = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        doc.validate().unwrap();
        let m = doc.bundle.unwrap();
        assert_eq!((m.track, m.tracks), (0, 2));
        for (f, p) in doc.poses().iter().zip(&truth_a) {
            let e = proxypose_solver::pose::rotation_angle(&f.r, &p.r).to_degrees();
            assert!(e < 0.5, "{e}");
        }
    }
}
