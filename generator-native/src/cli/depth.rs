//! `--depth` and `--da3` on `track`, `chain` and `generate`: a depth map of
//! the video sets the track's metric scale and is a soft prior on its depth
//! (docs/depth.md). The command line only reads the file; every rule on the
//! maps is the solver's (`proxypose_solver::depth`).

use std::path::{Path, PathBuf};

use clap::Args;
use proxypose_solver::{DepthInfo, DepthMaps, TrackResult, TrackSettings};

use super::Flat;
use crate::generate::da3::{read_depth, DepthFile};
use crate::video::open_video;

/// A depth map of the tracked video.
#[derive(Debug, Clone, Args)]
#[command(next_help_heading = "Metric depth")]
pub struct DepthArgs {
    /// Per-frame metric depth of the video: .npz with "depth" [N, H, W] in
    /// metres, one map per video frame (at any resolution: map pixel = video
    /// pixel × map size / video size), and optionally "intrinsics" [N, 3, 3]
    /// in map pixels (then they are the camera, unless --fov-deg or --focal
    /// is given). The map's depth at the tracked point in frame 1 sets the
    /// metric scale: the track is written in metres ("units": "m"). Its depth
    /// in later frames is a soft prior on the track's, where the two agree.
    #[arg(long, value_name = "FILE.npz", conflicts_with = "da3")]
    pub depth: Option<PathBuf>,
    /// A Depth Anything 3 result (.npz with "depth" and "intrinsics"): as
    /// --depth, with its intrinsics required.
    #[arg(long, value_name = "FILE.npz")]
    pub da3: Option<PathBuf>,
}

impl DepthArgs {
    /// The file asked for, and whether it must have intrinsics.
    pub fn file(&self) -> Option<(&Path, bool)> {
        match (&self.depth, &self.da3) {
            (Some(p), _) => Some((p.as_path(), false)),
            (None, Some(p)) => Some((p.as_path(), true)),
            (None, None) => None,
        }
    }

    /// Reads the file for the video at `video` (for its size); `None`
    /// without either option.
    pub fn load_for(&self, video: &Path) -> anyhow::Result<Option<Loaded>> {
        let Some((path, need_k)) = self.file() else {
            return Ok(None);
        };
        let info = open_video(video).flat()?.info().clone();
        load(path, need_k, info.width, info.height).map(Some)
    }
}

/// A depth file as read, with its path for messages.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The file.
    pub path: PathBuf,
    /// What it holds.
    pub file: DepthFile,
}

impl Loaded {
    /// The maps.
    pub fn maps(&self) -> &DepthMaps {
        &self.file.maps
    }

    /// The camera its intrinsics give a video (focal length and principal
    /// point, as `generate --da3` reads them), when it has them.
    pub fn camera(&self) -> Option<proxypose_solver::CameraSpec> {
        self.file.camera.map(|c| c.spec())
    }

    /// `settings` with this map's camera where it has intrinsics and
    /// `camera_given` is false (no --fov-deg or --focal): the map is of the
    /// tracked video, so its camera is the track's.
    pub fn settings_for(&self, mut settings: TrackSettings, camera_given: bool) -> TrackSettings {
        if !camera_given {
            if let Some(c) = self.camera() {
                settings.camera = c;
            }
        }
        settings
    }

    /// Applies the map to a finished track of the video it is of
    /// ([`TrackResult::apply_depth`] in the track's own camera, with the
    /// tracker options it was made with); errors name the file.
    pub fn apply(
        &self,
        result: &mut TrackResult,
        settings: &TrackSettings,
    ) -> anyhow::Result<DepthInfo> {
        let k = result.intrinsics;
        result
            .apply_depth(&k, self.maps(), &settings.tracker, &Default::default())
            .map_err(|e| self.error(e))
    }

    /// A solver error about the maps, naming the file.
    pub fn error(&self, e: impl std::fmt::Display) -> anyhow::Error {
        anyhow::anyhow!("{}: {e}", self.path.display())
    }

    /// Prints what the map did, and its warning.
    pub fn report(&self, info: &DepthInfo) {
        if let Some(w) = &info.warning {
            eprintln!("proxypose: warning: {}: {w}", self.path.display());
        }
        println!(
            "  depth: {:.4} m per unit from {} (prior on in {} of {} frames; map noise {:.1} %)",
            info.scale_m,
            self.path.display(),
            info.used,
            info.frames,
            100.0 * info.map_noise_rel
        );
    }
}

/// Reads the depth file `path` for a `width × height` video; `need_k`: its
/// intrinsics are required (`--da3`).
pub fn load(path: &Path, need_k: bool, width: u32, height: u32) -> anyhow::Result<Loaded> {
    let file = read_depth(path, width, height).flat()?;
    if need_k && file.camera.is_none() {
        anyhow::bail!(
            "{}: no \"intrinsics\" array; a Depth Anything 3 result has them (use --depth for \
             a file of depth alone)",
            path.display()
        );
    }
    Ok(Loaded {
        path: path.to_path_buf(),
        file,
    })
}
