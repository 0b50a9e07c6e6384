//! `proxypose generate --frames N` with N beyond the model's clip length
//! (issue #13; docs/long-videos.md): the windows of the model's length,
//! overlapping by one frame, generated in order, the query of each from the
//! track so far, one proxy per window and the windows manifest in the `--out`
//! folder, and with `--track` the chained track in the source camera.
//!
//! A window whose proxy and manifest entry exist already is not generated
//! again, only tracked: a long run that stopped (or whose window showed no
//! cube) is resumed by running the same command.

use std::path::{Path, PathBuf};

use anyhow::bail;
use proxypose_solver::chain::window_ranges;
use proxypose_solver::{track_json, CameraSpec, Intrinsics, TrackResult, TrackerOptions};

use super::generate::{request, GenerateArgs};
use super::Flat;
use crate::generate::manifest::Manifest;
use crate::generate::prep::ShortClip;
use crate::generate::run::{generate_cached, ModelCache};
use crate::video::{open_video, write_atomic};
use crate::windows::{
    chain_summary, chain_window_tracks, load_manifest, next_query, track_window_file,
    track_window_frames, window_in_source, WindowEntry, WindowsManifest, WINDOWS_FORMAT,
};
use proxypose_solver::chain::ChainDepth;

/// File name of the windows manifest in the `--out` folder.
pub const MANIFEST_NAME: &str = "windows.json";

/// The clip length of the model folder, when `a` asks for more frames than
/// that with one query (the windowed run); `None` otherwise.
pub(super) fn windowed(a: &GenerateArgs) -> anyhow::Result<Option<usize>> {
    let Some(n) = a.frames else { return Ok(None) };
    if a.points.is_some() {
        return Ok(None);
    }
    let spec = Manifest::load(&a.models)
        .flat()?
        .check_generation()
        .flat()?;
    Ok((n as usize > spec.frames).then_some(spec.frames))
}

fn proxy_name(w: usize) -> String {
    format!("window-{w:03}.mp4")
}

/// Source frames from `start` on, counted by decoding (a container's count
/// may be an estimate).
fn frames_from(video: &Path, start: usize) -> anyhow::Result<usize> {
    let n = video_frames(video)?;
    if n <= start + 1 {
        bail!(
            "{}: {n} frames, so nothing from --start {start} on to track",
            video.display()
        );
    }
    Ok(n - start)
}

/// A video's frames, counted by decoding.
pub(super) fn video_frames(video: &Path) -> anyhow::Result<usize> {
    let mut v = open_video(video).flat()?;
    let mut n = 0usize;
    while v.next_frame().flat()?.is_some() {
        n += 1;
    }
    Ok(n)
}

/// The windowed run.
pub(super) fn run(a: &GenerateArgs, cache: &mut ModelCache, clip: usize) -> anyhow::Result<()> {
    let Some(query) = a.query else {
        bail!("give --query U,V (a points file runs one window of the model's length)");
    };
    let Some(dir) = &a.out else {
        bail!("--frames beyond the model's {clip}: give --out DIR, the folder for the window proxies and {MANIFEST_NAME}");
    };
    let want = a.frames.map(|n| n as usize).unwrap_or(clip);
    if dir.exists() && !dir.is_dir() || !dir.exists() && dir.extension().is_some() {
        bail!(
            "{}: --frames {want} is beyond the model's clip of {clip} frames, so it runs windows \
             and --out is a folder (one proxy per window and {MANIFEST_NAME})",
            dir.display()
        );
    }
    if a.steps == Some(0) || a.save_inputs.is_some() || a.vis.is_some() {
        bail!(
            "--frames beyond the model's {clip} runs the windows in order, each tracked for the \
             next one's query: --steps 0 and --save-inputs do not apply, and the overlay is \
             `proxypose chain --windows {} --vis FILE`",
            dir.join(MANIFEST_NAME).display()
        );
    }
    if let Some(t) = &a.track {
        super::args::check_output_file(t, "track")?;
        if super::args::is_inside(t, &a.models) {
            bail!(
                "{}: --track would write into the --models folder",
                t.display()
            );
        }
    }
    if super::args::is_inside(dir, &a.models) || super::args::is_inside(&a.models, dir) {
        bail!(
            "{}: --out would write into the --models folder {}",
            dir.display(),
            a.models.display()
        );
    }
    if !a.video.exists() {
        bail!("{}: no such file or folder", a.video.display());
    }
    let total = want.min(frames_from(&a.video, a.start)?);
    // A bad depth file is refused before any window is generated.
    let depth = if a.track.is_some() {
        super::generate::source_depth(a)?
    } else {
        None
    };
    let maps = depth
        .as_ref()
        .map(|d| {
            super::generate::check_depth_frames(d, &a.video)?;
            d.maps()
                .frames_range(a.start, total)
                .map_err(|e| d.error(e))
        })
        .transpose()?;
    let ranges = window_ranges(clip, total);
    std::fs::create_dir_all(dir)
        .map_err(|e| anyhow::anyhow!("{}: cannot create the folder ({e})", dir.display()))?;
    let manifest_path = dir.join(MANIFEST_NAME);
    // A previous run's windows, kept where their proxies exist.
    let previous: Vec<WindowEntry> = if manifest_path.is_file() {
        load_manifest(&manifest_path)
            .map(|(m, _)| m.windows)
            .unwrap_or_default()
    } else {
        Vec::new()
    };
    let mut manifest: Option<WindowsManifest> = None;
    let mut tracks: Vec<TrackResult> = Vec::new();
    let mut files: Vec<PathBuf> = Vec::new();
    let tracker = TrackerOptions::default();
    let kept = |e: anyhow::Error| {
        anyhow::anyhow!(
            "{e} (the windows done so far are in {}; the same command resumes)",
            manifest_path.display()
        )
    };
    for (w, [s, e]) in ranges.iter().copied().enumerate() {
        let (first, last) = (a.start + s, a.start + e);
        let path = dir.join(proxy_name(w));
        let q = match (tracks.last(), &manifest) {
            (Some(prev), Some(m)) => next_query(prev, &m.windows[w - 1].crop),
            _ => query,
        };
        let reuse = previous
            .get(w)
            .filter(|p| p.frames == [first, last] && path.is_file() && (w > 0 || p.query == q))
            .cloned();
        let (entry, track, source_camera) = match reuse {
            Some(p) => {
                println!(
                    "window {}/{} (source frames {first}-{last}): its proxy exists, tracking it",
                    w + 1,
                    ranges.len()
                );
                let k: Intrinsics = p.camera.into();
                let cam = CameraSpec::focal_centre(k.fx, k.cx, k.cy);
                let run = track_window_file(&path, cam, Some(p.proxy_query), tracker);
                let source_camera = manifest
                    .as_ref()
                    .map(|m| m.source_camera.into())
                    .unwrap_or_else(|| previous_source_camera(&manifest_path).unwrap_or(k));
                (p, run.map(|r| r.result), source_camera)
            }
            None => {
                println!(
                    "window {}/{} (source frames {first}-{last}): query ({:.2}, {:.2})",
                    w + 1,
                    ranges.len(),
                    q[0],
                    q[1]
                );
                let mut req = request(a, q);
                req.start = first;
                req.frames = Some(last - first + 1);
                // The last window of several may have fewer source frames
                // than the model's clip: its last frame fills the clip, and
                // only its own frames are written. (A video shorter than one
                // clip is refused without --pad-short, as without windows.)
                if last - first + 1 < clip && ranges.len() > 1 {
                    req.short = ShortClip::PadLast;
                }
                let g = generate_cached(&req, cache, |_| {}).flat()?;
                super::generate::write_proxy(&path, &g, a.crf)?;
                let entry = WindowEntry {
                    index: w,
                    frames: [first, last],
                    proxy: proxy_name(w),
                    query: q,
                    proxy_query: g.proxy_query,
                    crop: g.crop,
                    camera: g.proxy_camera.into(),
                };
                let track =
                    track_window_frames(&g.frames, g.proxy_camera, g.proxy_query, tracker, &path);
                (entry, track, g.source_camera)
            }
        };
        let m = manifest.get_or_insert_with(|| WindowsManifest {
            format: WINDOWS_FORMAT.into(),
            source: Some(a.video.display().to_string()),
            source_frames: total,
            window_frames: clip,
            source_camera: source_camera.into(),
            windows: Vec::new(),
        });
        m.windows.push(entry);
        let text = serde_json::to_string_pretty(&*m)? + "\n";
        write_atomic(&manifest_path, text.as_bytes()).flat()?;
        tracks.push(track.map_err(kept)?);
        files.push(path);
    }
    let m = manifest.expect("one window or more");
    println!(
        "generated {} windows of {} source frames from {}; wrote {} and its proxies",
        m.windows.len(),
        total,
        a.video.display(),
        manifest_path.display()
    );
    if let Some(out) = &a.track {
        let source: Intrinsics = m.source_camera.into();
        let in_source: Vec<TrackResult> = tracks
            .iter()
            .zip(&m.windows)
            .map(|(r, e)| window_in_source(r, e, &source))
            .collect();
        let chain_depth = maps.as_ref().map(|maps| ChainDepth {
            maps,
            camera: source,
            options: Default::default(),
        });
        let c = chain_window_tracks(&in_source, &files, &tracker, chain_depth)?;
        if let (Some(d), Some(info)) = (&depth, &c.depth) {
            d.report(info);
        }
        let json = track_json(&c.document(), None).flat()?;
        write_atomic(out, json.as_bytes()).flat()?;
        println!("  track: {}; wrote {}", chain_summary(&c), out.display());
    }
    Ok(())
}

/// The source camera a previous run's manifest recorded.
fn previous_source_camera(path: &Path) -> Option<Intrinsics> {
    load_manifest(path)
        .ok()
        .map(|(m, _)| m.source_camera.into())
}
