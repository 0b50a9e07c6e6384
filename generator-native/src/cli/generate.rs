//! `proxypose generate`: a proxy video from a source video and one marked
//! pixel, with the model folder's ONNX graphs.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use proxypose_solver::{Cube, SolveError, TrackFile, Tracker, TrackerOptions};

use super::args::{check_output_file, check_parent, parse_pixel, positive};
use super::Flat;
use crate::generate::onnx::{Device, SessionOptions};
use crate::generate::run::{
    generate, track_in_source, CameraChoice, GenerateRequest, Generated, Stage,
};
use crate::video::{write_atomic, OutputKind, Quality, VideoWriter, WriterOptions};

/// Where the graphs run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DeviceArg {
    /// ONNX Runtime's CPU provider (fine for the tiny test model; the real
    /// 14B model needs a GPU).
    Cpu,
    /// The CUDA provider: needs onnxruntime-gpu's library and an NVIDIA GPU.
    Cuda,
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
    #[arg(long, value_name = "U,V", value_parser = parse_pixel, allow_hyphen_values = true)]
    pub query: [f64; 2],
    /// The model folder (manifest.json, the ONNX graphs, the prompt
    /// embedding), e.g. one made by generator-native/export/export_wan.py.
    #[arg(long, value_name = "DIR")]
    pub models: PathBuf,
    /// Horizontal field of view of the square crop the model sees, degrees.
    /// Default 45, the camera the model was trained with.
    #[arg(long, value_name = "DEG", conflicts_with_all = ["focal", "da3"])]
    pub fov_deg: Option<f64>,
    /// Focal length of the source video, source pixels (instead of --fov-deg).
    #[arg(long, value_name = "PX", conflicts_with = "da3")]
    pub focal: Option<f64>,
    /// Read the focal length from a Depth Anything 3 result (.npz with
    /// "intrinsics" and "depth"), rescaled to the source video's size.
    #[arg(long, value_name = "FILE.npz")]
    pub da3: Option<PathBuf>,
    /// Frames to generate, from the start of the video; at most the model's
    /// clip length (49), which is the default. A shorter video is padded with
    /// its last frame and only its own frames are written.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub frames: Option<u32>,
    /// Flow-matching sampling steps. Default: the manifest's (50).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub steps: Option<u32>,
    /// Classifier-free guidance scale (1: conditional branch only, half the
    /// cost). Default: the manifest's (3.0).
    #[arg(long, value_name = "S")]
    pub cfg: Option<f32>,
    /// First-frame noise-schedule offset, timesteps of 1000. Default: the
    /// manifest's (500).
    #[arg(long, value_name = "T")]
    pub noise_offset: Option<f32>,
    /// Seed of the initial noise: the same seed, inputs and model give the
    /// same video.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub seed: u64,
    /// Where the graphs run.
    #[arg(long, value_enum, default_value = "cpu")]
    pub device: DeviceArg,
    /// Intra-op threads for ONNX Runtime (0: its choice).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub threads: usize,
    /// The ONNX Runtime shared library (libonnxruntime.so.1.31.1 from PyPI's
    /// onnxruntime or onnxruntime-gpu wheel). Default: $ORT_DYLIB_PATH.
    #[arg(long, value_name = "PATH")]
    pub ort_lib: Option<PathBuf>,
    /// The proxy video to write (.mp4, .webm, or a folder for PNG frames).
    #[arg(long, value_name = "PROXY.mp4")]
    pub out: PathBuf,
    /// Also track the proxy and write the track here, in the source video's
    /// camera (proxypose.track/1 JSON).
    #[arg(long, value_name = "TRACK.json")]
    pub track: Option<PathBuf>,
    /// H.264/VP9 quality of the proxy video (constant rate factor; lower is
    /// better). Default 18.
    #[arg(long, value_name = "CRF", default_value_t = 18, value_parser = clap::value_parser!(u8).range(0..=51))]
    pub crf: u8,
}

impl GenerateArgs {
    fn camera(&self) -> anyhow::Result<CameraChoice> {
        Ok(match (&self.da3, self.focal, self.fov_deg) {
            (Some(p), _, _) => CameraChoice::Da3(p.clone()),
            (None, Some(f), _) => {
                positive(&f.to_string()).map_err(|e| anyhow::anyhow!("--focal: {e}"))?;
                CameraChoice::SourceFocalPx(f)
            }
            (None, None, Some(d)) => CameraChoice::CropFovDeg(d),
            (None, None, None) => CameraChoice::default(),
        })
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
    // Outputs are checked before any work, so a long run cannot end in a
    // path error.
    OutputKind::from_path(&a.out).flat()?;
    check_parent(&a.out, "proxy video")?;
    if let Some(t) = &a.track {
        check_output_file(t, "track")?;
    }
    if !a.video.exists() {
        anyhow::bail!("{}: no such file or folder", a.video.display());
    }
    let req = GenerateRequest {
        video: a.video.clone(),
        query: a.query,
        models: a.models.clone(),
        camera: a.camera()?,
        frames: a.frames.map(|n| n as usize),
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
    };
    let bar = bar();
    let g = generate(&req, |stage| match stage {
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

    let mut writer = VideoWriter::create(
        &a.out,
        WriterOptions {
            fps: g.fps,
            quality: Quality::Crf(a.crf),
            pad_odd: true,
            // A seed names one video, byte for byte.
            deterministic: true,
        },
    )
    .flat()?;
    for f in &g.frames {
        writer.write_frame(f).flat()?;
    }
    let out = writer.finish().flat()?;
    // The proxy is kept whatever happens to its track: it is the expensive
    // part, and a track can be redone from it.
    let detected = match &a.track {
        None => None,
        Some(path) => Some(track_proxy(&g, path).map_err(|e| {
            anyhow::anyhow!("{e} (the proxy video was written to {})", out.display())
        })?),
    };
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
    let c = g.crop;
    println!(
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
    println!("  wrote: {}", wrote.join(", "));
    Ok(())
}

/// Tracks the generated frames in the proxy camera and writes the track in
/// the source camera; returns the number of frames where the cube was found.
fn track_proxy(g: &Generated, path: &Path) -> anyhow::Result<usize> {
    let k = g.proxy_camera;
    let cube = Cube::for_image(k.height, k.fy);
    let fail = |e: SolveError| anyhow::anyhow!("{}: tracking the proxy: {e}", path.display());
    let mut tracker =
        Tracker::new(k, cube, Some(g.proxy_query), TrackerOptions::default()).map_err(fail)?;
    for f in &g.frames {
        let r = tracker.push(&f.as_frame()).map_err(fail)?;
        if r.index == 0 && r.faces.is_empty() {
            anyhow::bail!(
                "{}: the generated proxy shows no cube face in frame 1, so it cannot be tracked",
                path.display()
            );
        }
    }
    let result = tracker.finish().map_err(fail)?;
    let tf = track_in_source(&TrackFile::from_result(&result), &g.crop, &g.source_camera);
    let json = serde_json::to_string_pretty(&tf).context("serialising the track")? + "\n";
    write_atomic(path, json.as_bytes()).flat()?;
    Ok(result.frames.iter().filter(|f| !f.faces.is_empty()).count())
}
