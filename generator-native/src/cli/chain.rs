//! `proxypose chain`: the proxies of consecutive generation windows of one
//! long video, tracked and chained into one track (issue #13;
//! docs/long-videos.md).

use std::path::{Path, PathBuf};

use anyhow::bail;
use clap::Args;
use proxypose_solver::chain::ChainDepth;
use proxypose_solver::{track_csv, track_json, track_tum, FrameRate, TrackResult, TrackerOptions};

use super::args::{check_distinct, check_output_file, check_parent, CameraArgs};
use super::depth::{self, DepthArgs};
use super::Flat;
use crate::overlay::write_overlay;
use crate::pipeline::frame_rate;
use crate::video::{open_video, write_atomic, OutputKind, VideoWriter, WriterOptions};
use crate::windows::{
    chain_summary, chain_window_tracks, check_manifest_cameras, check_window_sizes, load_manifest,
    track_window_file, window_in_source,
};

/// Arguments of `proxypose chain`.
#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct ChainArgs {
    /// The windows' proxy videos in order, each starting on the last frame
    /// of the one before (49-frame windows overlapping by one). Each
    /// window's query is found in its first frame; the camera is the one
    /// the options give, the same for all.
    #[arg(
        value_name = "WINDOW.mp4",
        required_unless_present = "windows",
        conflicts_with = "windows"
    )]
    pub inputs: Vec<PathBuf>,
    /// Instead of the videos: the windows manifest that `proxypose generate
    /// --frames N` writes (each window's proxy, source frames, query, crop
    /// and camera). The track is then in the source video's camera.
    #[arg(long, value_name = "MANIFEST.json")]
    pub windows: Option<PathBuf>,
    /// Focal length (without --windows).
    #[command(flatten)]
    pub camera: CameraArgs,
    /// The chained track (proxypose.track/1 JSON with a "chain" block, each
    /// frame with its window).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// A depth map of the whole video (with --windows the source video's,
    /// one map per source frame the windows cover; without, one per chained
    /// frame of the windows' proxies).
    #[command(flatten)]
    pub depth: DepthArgs,
    /// Also write the poses as CSV (as `proxypose track --csv`).
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Also write the poses in the TUM trajectory format.
    #[arg(long, value_name = "FILE")]
    pub tum: Option<PathBuf>,
    /// Also write an overlay video: the windows' proxy frames one after
    /// another (the overlap frame once) with each window's track drawn over
    /// them. .mp4, .webm, or a folder name for PNG frames.
    #[arg(long, value_name = "FILE")]
    pub vis: Option<PathBuf>,
    /// Keep the composed per-window poses: skip the smoothing pass over the
    /// whole track (each window's own track is still smoothed).
    #[arg(long)]
    pub no_smooth: bool,
}

fn check_outputs(a: &ChainArgs, inputs: &[PathBuf]) -> anyhow::Result<()> {
    let mut outs: Vec<(&Path, &str)> = vec![(a.out.as_path(), "--out")];
    outs.extend(a.csv.as_deref().map(|p| (p, "--csv")));
    outs.extend(a.tum.as_deref().map(|p| (p, "--tum")));
    outs.extend(a.vis.as_deref().map(|p| (p, "--vis")));
    let mut ins: Vec<(&Path, &str)> = inputs.iter().map(|p| (p.as_path(), "a window")).collect();
    ins.extend(a.windows.as_deref().map(|p| (p, "the --windows manifest")));
    check_distinct(&ins, &outs)?;
    check_output_file(&a.out, "track")?;
    if let Some(p) = &a.csv {
        check_output_file(p, "CSV file")?;
    }
    if let Some(p) = &a.tum {
        check_output_file(p, "TUM file")?;
    }
    if let Some(p) = &a.vis {
        OutputKind::from_path(p).flat()?;
        check_parent(p, "overlay video")?;
    }
    Ok(())
}

/// The overlay: each window's own track drawn over its proxy, the windows'
/// frames one after another with the overlap frame once.
fn write_chain_overlay(
    windows: &[(PathBuf, TrackResult)],
    out: &Path,
    fps: FrameRate,
) -> anyhow::Result<()> {
    let tmp = tempfile::tempdir()
        .map_err(|e| anyhow::anyhow!("{}: no temporary folder ({e})", out.display()))?;
    let mut writer = VideoWriter::create(
        out,
        WriterOptions {
            fps: fps.fps(),
            ..WriterOptions::default()
        },
    )
    .flat()?;
    for (w, (path, track)) in windows.iter().enumerate() {
        let dir = tmp.path().join(format!("w{w}"));
        std::fs::create_dir_all(&dir).map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
        write_overlay(track, path, None, &dir, fps.fps(), |_| {}).flat()?;
        let mut frames = open_video(&dir).flat()?;
        let mut n = 0;
        while let Some(f) = frames.next_frame().flat()? {
            if w == 0 || n > 0 {
                writer.write_frame(&f).flat()?;
            }
            n += 1;
        }
    }
    writer.finish().flat()?;
    Ok(())
}

pub(super) fn run(a: &ChainArgs) -> anyhow::Result<()> {
    let t0 = std::time::Instant::now();
    // Each window is tracked (and smoothed) as `proxypose track` would;
    // --no-smooth skips only the pass over the whole chain.
    let tracker = TrackerOptions::default();
    let chain_options = TrackerOptions {
        smooth: (!a.no_smooth).then(Default::default),
        ..tracker
    };
    let manifest = match &a.windows {
        Some(p) => {
            let camera_given = a.camera.fov_deg.is_some() || a.camera.focal.is_some();
            if camera_given {
                bail!(
                    "{}: the manifest gives each window's camera; --fov-deg and --focal are for \
                     windows given as videos",
                    p.display()
                );
            }
            let (m, files) = load_manifest(p)?;
            check_manifest_cameras(&m, p)?;
            Some((m, files))
        }
        None => None,
    };
    let files: Vec<PathBuf> = match &manifest {
        Some((_, files)) => files.clone(),
        None => a.inputs.clone(),
    };
    check_outputs(a, &files)?;
    for f in &files {
        if !f.exists() {
            bail!("{}: no such file or folder", f.display());
        }
    }
    check_window_sizes(&files)?;
    // The map is of the video the chained track is in: the source with a
    // manifest, the windows' proxies without.
    let depth = match (a.depth.file(), &manifest) {
        (None, _) => None,
        (Some((p, need_k)), Some((m, _))) => Some(depth::load(
            p,
            need_k,
            m.source_camera.width,
            m.source_camera.height,
        )?),
        (Some(_), None) => a.depth.load_for(&files[0])?,
    };
    let window_camera = match depth.as_ref().and_then(depth::Loaded::camera) {
        Some(c) if !a.camera.given() => c,
        _ => a.camera.spec(),
    };
    // Track every window (each refusal names its file), then chain in one
    // camera: the source's with a manifest, the options' without.
    let mut own = Vec::with_capacity(files.len());
    let mut chained_in = Vec::with_capacity(files.len());
    let mut fps = None;
    for (w, f) in files.iter().enumerate() {
        let run = match &manifest {
            Some((m, _)) => {
                let e = &m.windows[w];
                let k: proxypose_solver::Intrinsics = e.camera.into();
                let size = open_video(f).flat()?.info().clone();
                if (size.width, size.height) != (k.width, k.height) {
                    bail!(
                        "{}: {}x{}, but the manifest's camera of window {w} is {}x{}",
                        f.display(),
                        size.width,
                        size.height,
                        k.width,
                        k.height
                    );
                }
                track_window_file(f, e.camera_spec(), Some(e.proxy_query), tracker)?
            }
            None => track_window_file(f, window_camera, None, tracker)?,
        };
        fps.get_or_insert(frame_rate(&run.info));
        let r = run.result;
        chained_in.push(match &manifest {
            Some((m, _)) => window_in_source(&r, &m.windows[w], &m.source_camera.into()),
            None => r.clone(),
        });
        own.push((f.clone(), r));
    }
    let fps = fps.unwrap_or_else(|| FrameRate::from_estimate_or_default(None));
    let chain_depth = depth.as_ref().map(|d| ChainDepth {
        maps: d.maps(),
        camera: chained_in[0].intrinsics,
        options: Default::default(),
    });
    if let Some(d) = &depth {
        let n = 1 + chained_in.iter().map(|r| r.frames.len() - 1).sum::<usize>();
        if d.maps().frames() != n {
            return Err(d.error(format!(
                "{} depth maps, but the windows chain into {n} frames (one map a frame)",
                d.maps().frames()
            )));
        }
    }
    let c = chain_window_tracks(&chained_in, &files, &chain_options, chain_depth)?;
    if let (Some(d), Some(info)) = (&depth, &c.depth) {
        d.report(info);
    }
    let doc = c.document();
    let json = track_json(&doc, None).flat()?;
    let csv = a.csv.as_ref().map(|_| track_csv(&doc));
    let tum = a.tum.as_ref().map(|_| track_tum(&doc, fps));
    // The overlay first, the output most likely to fail: then no text
    // output of a half-done run is left.
    if let Some(vis) = &a.vis {
        write_chain_overlay(&own, vis, fps)?;
    }
    write_atomic(&a.out, json.as_bytes()).flat()?;
    if let (Some(p), Some(t)) = (&a.csv, csv) {
        write_atomic(p, t.as_bytes()).flat()?;
    }
    if let (Some(p), Some(t)) = (&a.tum, tum) {
        write_atomic(p, t.as_bytes()).flat()?;
    }
    println!(
        "chained {} ({:.2} s)",
        chain_summary(&c),
        t0.elapsed().as_secs_f64()
    );
    let mut wrote = vec![a.out.display().to_string()];
    for p in [&a.csv, &a.tum, &a.vis].into_iter().flatten() {
        wrote.push(p.display().to_string());
    }
    println!("  wrote: {}", wrote.join(", "));
    Ok(())
}
