//! What `generate`, `track` and `bundle` do with the annotator's points file
//! (`--points`): one track per point in the source camera and one bundle
//! track per group. One implementation, so that re-solving the proxies of a
//! `generate --points` run writes the same bytes as the run did.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use proxypose_solver::{
    bundle_tracks, track_json, BundledTracks, CameraSpec, DepthMaps, RgbImage, SolveError,
    TrackFile, TrackResult, TrackSession, TrackSettings, TrackerOptions,
};

use super::depth::Loaded;
use super::Flat;
use crate::generate::run::{track_in_source, ProxyGeometry};
use crate::overlay::{write_overlay, SourcePanel};
use crate::video::{open_video, write_atomic};
use proxypose_solver::points_file::PointsFile;

/// Tracks proxy `frames` in the proxy camera of `geometry` and writes the
/// track to `path` in the source camera; returns the track (proxy camera)
/// and the number of frames where the cube was found.
#[cfg(test)]
pub(super) fn track_proxy(
    geometry: &ProxyGeometry,
    tracker: &TrackerOptions,
    frames: &[RgbImage],
    path: &Path,
) -> anyhow::Result<(TrackResult, usize)> {
    track_proxy_with_depth(geometry, tracker, frames, path, None)
}

/// [`track_proxy`] with a depth map of the source video's frames the proxy
/// covers (`maps`, one per proxy frame, read from `file`): the track is
/// written in metres, the map's depth a prior on the track's
/// ([`TrackResult::apply_depth`], projected in the source camera, where
/// the map was made).
pub(super) fn track_proxy_with_depth(
    geometry: &ProxyGeometry,
    tracker: &TrackerOptions,
    frames: &[RgbImage],
    path: &Path,
    depth: Option<(&DepthMaps, &Loaded)>,
) -> anyhow::Result<(TrackResult, usize)> {
    let k = geometry.proxy_camera;
    // The solver's frame loop, as `proxypose track` and the page run it; the
    // camera is the crop's, computed here rather than typed by a user.
    let settings = TrackSettings {
        camera: CameraSpec::focal_centre(k.fx, k.cx, k.cy),
        query: Some(geometry.proxy_query),
        tracker: *tracker,
    };
    let fail = |e: SolveError| match e {
        SolveError::FirstFrame { faces: 0, .. } => anyhow::anyhow!(
            "{}: the proxy shows no cube face in frame 1, so it cannot be tracked",
            path.display()
        ),
        e => anyhow::anyhow!("{}: tracking the proxy: {e}", path.display()),
    };
    let mut session = TrackSession::with_intrinsics(k, &settings).map_err(fail)?;
    for f in frames {
        session.push(&f.as_frame()).map_err(fail)?;
    }
    session.finish().map_err(fail)?;
    let mut result = session.into_result().map_err(fail)?;
    let metric = depth
        .map(|(maps, file)| {
            let info = result
                .apply_depth(&geometry.source_camera, maps, tracker, &Default::default())
                .map_err(|e| file.error(e))?;
            file.report(&info);
            anyhow::Ok(info)
        })
        .transpose()?;
    let mut tf = track_in_source(
        &TrackFile::from_result(&result),
        &geometry.crop,
        &geometry.source_camera,
    );
    if let Some(info) = metric {
        tf.to_metric(info).map_err(fail)?;
    }
    // In the source camera the proxy's settings no longer describe the
    // numbers, so none are recorded.
    let json = track_json(&tf, None).map_err(fail)?;
    write_atomic(path, json.as_bytes()).flat()?;
    let detected = result.frames.iter().filter(|f| !f.faces.is_empty()).count();
    Ok((result, detected))
}

/// The frames of a proxy video file.
fn read_proxy(path: &Path) -> anyhow::Result<Vec<RgbImage>> {
    let mut video = open_video(path).flat()?;
    let mut frames = vec![];
    while let Some(f) = video.next_frame().flat()? {
        frames.push(f);
    }
    Ok(frames)
}

/// Tracks the proxy video `proxy` of one point ([`track_proxy`]) and with
/// `vis` writes its overlay beside `source`; returns the frames read and
/// those with a cube.
pub(super) fn track_proxy_file(
    geometry: &ProxyGeometry,
    tracker: &TrackerOptions,
    proxy: &Path,
    track: &Path,
    vis: Option<(&Path, &SourcePanel)>,
    fps: f64,
    depth: Option<(&DepthMaps, &Loaded)>,
) -> anyhow::Result<(usize, usize)> {
    let frames = read_proxy(proxy)?;
    if let Some(f) = frames.first() {
        let (w, h) = (geometry.proxy_camera.width, geometry.proxy_camera.height);
        if (f.width, f.height) != (w, h) {
            anyhow::bail!(
                "{}: the proxy is {}x{}, but the crop of its point gives {w}x{h}",
                proxy.display(),
                f.width,
                f.height
            );
        }
    }
    let (result, detected) = track_proxy_with_depth(geometry, tracker, &frames, track, depth)?;
    if let Some((vis, panel)) = vis {
        write_overlay(&result, proxy, Some(panel), vis, fps, |_| {}).flat()?;
    }
    Ok((frames.len(), detected))
}

/// The multi-query bundle adjustment of one group's tracks (`tracks`, in the
/// group's order: its first point sets the scale), written to `out`: the
/// first point's bundled track, whose `bundle` block says how many tracks
/// took part. The solver's [`bundle_tracks`] with the default options, the
/// function `proxypose bundle` runs on the same files (which writes every
/// point's bundled track), so that both give the same numbers.
pub(super) fn bundle_group(
    tracks: &[PathBuf],
    options: &TrackerOptions,
    out: &Path,
) -> anyhow::Result<BundledTracks> {
    let results: Vec<TrackResult> = tracks
        .iter()
        .map(|p| super::load_track(p).map(|f| f.to_result()))
        .collect::<anyhow::Result<_>>()?;
    let ba = bundle_tracks(&results, options).map_err(|e| match e {
        SolveError::Track { index, error } if index < tracks.len() => anyhow::anyhow!(
            "{}: bundle adjustment: {}",
            tracks[index].display(),
            error.reason()
        ),
        e => anyhow::anyhow!(
            "{}: bundle adjustment failed: {}",
            out.display(),
            e.reason()
        ),
    })?;
    let doc = ba.documents().swap_remove(0);
    let json = track_json(&doc, None).flat()?;
    write_atomic(out, json.as_bytes()).flat()?;
    Ok(ba)
}

/// One bundle track per group of two or more points, `OUT/GROUP.bundle.json`
/// from the points' tracks `TRACKS/GROUP-K.json`. A group whose bundle track
/// exists is skipped unless `force` or one of its points was tracked again
/// in this run (`retracked`).
pub(super) fn bundle_groups(
    points: &PointsFile,
    (tracks_dir, out_dir): (&Path, &Path),
    options: &TrackerOptions,
    force: bool,
    retracked: &HashSet<String>,
) -> anyhow::Result<()> {
    if !points.groups.iter().any(|(_, p)| p.len() >= 2) {
        println!("no group has two or more points: no bundle adjustment");
    }
    for (group, pts) in points.groups.iter().filter(|(_, p)| p.len() >= 2) {
        let names: Vec<String> = (0..pts.len()).map(|k| format!("{group}-{k}")).collect();
        let out = out_dir.join(format!("{group}.bundle.json"));
        if out.is_file() && !force && !names.iter().any(|n| retracked.contains(n)) {
            println!("group {group}: skipped: its bundle track exists (--force redoes it)");
            continue;
        }
        let tracks: Vec<PathBuf> = names
            .iter()
            .map(|n| tracks_dir.join(format!("{n}.json")))
            .collect();
        if let Some(missing) = tracks.iter().find(|p| !p.is_file()) {
            anyhow::bail!(
                "{}: no such track for group {group} (the points file names {} points in it)",
                missing.display(),
                pts.len()
            );
        }
        let ba = bundle_group(&tracks, options, &out)?;
        let scales: Vec<String> = ba.scales.iter().map(|s| format!("{s:.4}")).collect();
        println!(
            "group {group}: bundle adjustment of {} tracks: {} iterations, {}, depth scalars [{}]; \
             wrote {}",
            tracks.len(),
            ba.iterations,
            if ba.converged {
                "converged"
            } else {
                "not converged"
            },
            scales.join(", "),
            out.display()
        );
    }
    Ok(())
}

/// A folder option of a `--points` run: refused when it is a file or looks
/// like one (an extension and not there yet), so that a habit of
/// `--out track.json` cannot scatter one file per point next to it.
pub(super) fn check_folder(dir: &Path, what: &str) -> anyhow::Result<()> {
    if dir.exists() && !dir.is_dir() || !dir.exists() && dir.extension().is_some() {
        anyhow::bail!(
            "{}: with --points, {what} is a folder (one output per point)",
            dir.display()
        );
    }
    Ok(())
}
