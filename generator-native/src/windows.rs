//! Videos longer than one generation window (issue #13; docs/long-videos.md):
//! the windows manifest file that `proxypose generate --frames N` writes
//! beside its window proxies (its type and checks are the solver's
//! [`WindowsManifest`], which the page reads too; here the file and its
//! proxies on disk), the tracking of one window's proxy, and the chaining
//! of the windows' tracks with the solver's [`proxypose_solver::chain_tracks`] (the one
//! implementation, shared with the page), used by `proxypose chain` and by
//! the windowed `proxypose generate`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use proxypose_solver::chain::{chain_tracks_with_depth, ChainDepth};
use proxypose_solver::frame::FrameStatus;
use proxypose_solver::{
    CameraSpec, ChainedTrack, CropResize, Intrinsics, RgbImage, SolveError, TrackFile, TrackResult,
    TrackSession, TrackSettings, TrackerOptions,
};

use crate::generate::run::track_in_source;
use crate::pipeline::{track_video, TrackRun};
use crate::video::open_video;

pub use proxypose_solver::windows_manifest::{WindowEntry, WindowsManifest, WINDOWS_FORMAT};

/// Reads and checks a manifest file (the solver's
/// [`WindowsManifest::from_value`]) and that every window's proxy file is
/// there (paths relative to the manifest's folder). Errors name the
/// manifest.
pub fn load_manifest(path: &Path) -> anyhow::Result<(WindowsManifest, Vec<PathBuf>)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| anyhow::anyhow!("{}: not a {WINDOWS_FORMAT} file ({e})", path.display()))?;
    let m = WindowsManifest::from_value(v)
        .map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e.reason()))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut files = Vec::with_capacity(m.windows.len());
    for (i, w) in m.windows.iter().enumerate() {
        let file = dir.join(&w.proxy);
        if !file.exists() {
            bail!(
                "{}: window {i}'s proxy {} does not exist",
                path.display(),
                file.display()
            );
        }
        files.push(file);
    }
    Ok((m, files))
}

/// How a window's first frame that shows no cube is reported: the file and
/// why a chain cannot go on without it.
fn no_cube(path: &Path) -> anyhow::Error {
    anyhow::anyhow!(
        "{}: the window's proxy shows no cube face in frame 1, so it cannot be tracked (each \
         window's track starts from its own first frame)",
        path.display()
    )
}

/// Tracks one window's proxy video at `path` with the solver's frame loop
/// (as `proxypose track` does): camera `camera`, query `query` (`None`: found
/// in its first frame).
pub fn track_window_file(
    path: &Path,
    camera: CameraSpec,
    query: Option<[f64; 2]>,
    tracker: TrackerOptions,
) -> anyhow::Result<TrackRun> {
    let settings = TrackSettings {
        camera,
        query,
        tracker,
    };
    track_video(path, &settings, |_, _| {}).map_err(|e| match e {
        crate::pipeline::TrackError::Solve {
            source: SolveError::FirstFrame { faces: 0, .. },
            ..
        } => no_cube(path),
        e => anyhow::anyhow!("{e}"),
    })
}

/// Tracks a window's frames held in memory (a proxy just generated, written
/// to `path`) in camera `k` from `query`.
pub fn track_window_frames(
    frames: &[RgbImage],
    k: Intrinsics,
    query: [f64; 2],
    tracker: TrackerOptions,
    path: &Path,
) -> anyhow::Result<TrackResult> {
    let settings = TrackSettings {
        camera: CameraSpec::focal_centre(k.fx, k.cx, k.cy),
        query: Some(query),
        tracker,
    };
    let fail = |e: SolveError| match e {
        SolveError::FirstFrame { faces: 0, .. } => no_cube(path),
        e => anyhow::anyhow!("{}: tracking the window's proxy: {e}", path.display()),
    };
    let mut session = TrackSession::with_intrinsics(k, &settings).map_err(fail)?;
    for f in frames {
        session.push(&f.as_frame()).map_err(fail)?;
    }
    session.finish().map_err(fail)?;
    session.into_result().map_err(fail)
}

/// A window's proxy track in the source camera (the windows' proxies are
/// crops of their own, the chain is solved in the one camera they share).
pub fn window_in_source(r: &TrackResult, w: &WindowEntry, source: &Intrinsics) -> TrackResult {
    track_in_source(&TrackFile::from_result(r), &w.crop, source).to_result()
}

/// The source pixel of the cube centre of a window's track (in its proxy
/// camera) at its last frame: the next window's query.
pub fn next_query(r: &TrackResult, crop: &CropResize) -> [f64; 2] {
    let last = r.frames.last().expect("a track has frames");
    let p = r.intrinsics.project(&last.pose.t);
    let s = crop.inverse(&p);
    [s.x, s.y]
}

/// Checks that the windows' proxies at `files` have one size: what
/// chaining them needs before any is tracked. Errors name the file.
pub fn check_window_sizes(files: &[PathBuf]) -> anyhow::Result<(u32, u32)> {
    let mut first: Option<(u32, u32)> = None;
    for f in files {
        let v = open_video(f).map_err(|e| anyhow::anyhow!("{e}"))?;
        let size = (v.info().width, v.info().height);
        match first {
            None => first = Some(size),
            Some(s) if s != size => bail!(
                "{}: {}x{}, but the first window {} is {}x{}; the windows of one video share \
                 one size and camera",
                f.display(),
                size.0,
                size.1,
                files[0].display(),
                s.0,
                s.1
            ),
            Some(_) => {}
        }
    }
    first.ok_or_else(|| anyhow::anyhow!("no windows given"))
}

/// Checks the windows' cameras of a manifest against window 0's (size and
/// focal length), naming the manifest and the window.
pub fn check_manifest_cameras(m: &WindowsManifest, path: &Path) -> anyhow::Result<()> {
    m.check_cameras()
        .map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e.reason()))
}

/// Chains the windows' tracks with the solver, an error naming the window's
/// file (`files[w]`) at fault.
pub fn chain_window_tracks(
    tracks: &[TrackResult],
    files: &[PathBuf],
    options: &TrackerOptions,
    depth: Option<ChainDepth<'_>>,
) -> anyhow::Result<ChainedTrack> {
    chain_tracks_with_depth(tracks, options, depth).map_err(|e| match e {
        SolveError::Track { index, error } if index < files.len() => {
            anyhow::anyhow!("{}: {}", files[index].display(), error.reason())
        }
        e => anyhow::anyhow!(
            "{}: chaining the windows failed: {}",
            files[0].display(),
            e.reason()
        ),
    })
}

/// One line of what a chained track is: windows, frames, detections,
/// suspects, the drift the windows' uncertainties predict.
pub fn chain_summary(c: &ChainedTrack) -> String {
    let frames = &c.track.frames;
    let detected = frames
        .iter()
        .filter(|f| f.status == FrameStatus::Detected)
        .count();
    let suspect = frames.iter().filter(|f| f.suspect).count();
    format!(
        "{} windows, {} frames: {detected} detected, {suspect} suspect; drift (1-σ from the \
         windows' uncertainties) {:.3}° and {:.2} % of depth at the end, {:.3}° per 100 frames; \
         largest seam {:.3}°",
        c.windows.len(),
        frames.len(),
        c.drift.rot_std_deg,
        100.0 * c.drift.depth_rel_std,
        c.drift.rot_std_deg_per_100,
        c.drift.max_seam_deg
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    use proxypose_solver::{canonical_pose, render, AntiAlias, Cube, Tracker};

    fn entry(index: usize, frames: [usize; 2], proxy: &str) -> WindowEntry {
        let k = Intrinsics::from_fov_deg(64, 64, 45.0).unwrap();
        WindowEntry {
            index,
            frames,
            proxy: proxy.into(),
            query: [30.0, 30.0],
            proxy_query: [30.0, 30.0],
            crop: CropResize::square_around(64, 64, Vector2::new(30.0, 30.0), 64).unwrap(),
            camera: k.into(),
        }
    }

    fn manifest(windows: Vec<WindowEntry>) -> WindowsManifest {
        let k = Intrinsics::from_fov_deg(64, 64, 45.0).unwrap();
        WindowsManifest {
            format: WINDOWS_FORMAT.into(),
            source: None,
            source_frames: 60,
            window_frames: 49,
            source_camera: k.into(),
            windows,
        }
    }

    fn write(dir: &Path, m: &WindowsManifest) -> PathBuf {
        let p = dir.join("windows.json");
        std::fs::write(&p, serde_json::to_string(m).unwrap()).unwrap();
        p
    }

    #[test]
    fn manifests_are_checked_whole() {
        let dir = tempfile::tempdir().unwrap();
        for f in ["a.mp4", "b.mp4"] {
            std::fs::write(dir.path().join(f), b"x").unwrap();
        }
        let good = manifest(vec![
            entry(0, [0, 48], "a.mp4"),
            entry(1, [48, 59], "b.mp4"),
        ]);
        let (m, files) = load_manifest(&write(dir.path(), &good)).unwrap();
        assert_eq!(m, good);
        assert_eq!(files[1], dir.path().join("b.mp4"));
        // The solver's checks (windows_manifest.rs) come with the file's name.
        let gap = manifest(vec![
            entry(0, [0, 48], "a.mp4"),
            entry(1, [49, 59], "b.mp4"),
        ]);
        let e = load_manifest(&write(dir.path(), &gap)).unwrap_err();
        assert!(e.to_string().contains("windows.json"), "{e}");
        let missing = manifest(vec![
            entry(0, [0, 48], "a.mp4"),
            entry(1, [48, 59], "c.mp4"),
        ]);
        let e = load_manifest(&write(dir.path(), &missing)).unwrap_err();
        assert!(e.to_string().contains("c.mp4") && e.to_string().contains("does not exist"));
        // A window camera of another focal length.
        let mut wide = good;
        wide.windows[1].camera.fx *= 1.1;
        let p = write(dir.path(), &wide);
        let e = check_manifest_cameras(&wide, &p).unwrap_err();
        assert!(e.to_string().contains("window 1"), "{e}");
    }

    /// The next window's query is the source pixel of the last cube centre.
    #[test]
    fn next_query_is_the_last_centre_in_source_pixels() {
        let k = Intrinsics::from_fov_deg(128, 128, 45.0).unwrap();
        let cube = Cube::for_image(128, k.fy);
        let mut t = Tracker::new(k, cube, Some([60.0, 70.0]), TrackerOptions::default()).unwrap();
        let p0 = canonical_pose(&k, Vector2::new(60.0, 70.0));
        t.push(&render(&cube, &p0, &k, AntiAlias::Supersample(2)).as_frame())
            .unwrap();
        let r = t.finish().unwrap();
        // A crop of a 256x200 source scaled by 2 (128 px out of 64).
        let crop = CropResize {
            x0: 40,
            y0: 10,
            width: 64,
            height: 64,
            out_width: 128,
            out_height: 128,
        };
        let q = next_query(&r, &crop);
        let back = crop.forward(&Vector2::new(q[0], q[1]));
        assert!((back - Vector2::new(60.0, 70.0)).norm() < 1e-9);
    }
}
