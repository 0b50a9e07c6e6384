//! The windows manifest (`proxypose.windows/1`) that `proxypose generate
//! --frames N` writes beside the proxies of a long video's generation
//! windows (docs/long-videos.md): per window its source frames, proxy file,
//! query, crop and proxy camera, and the source camera. `proxypose chain
//! --windows` and the page read it through [`WindowsManifest::from_value`],
//! so both accept and refuse the same files with the same words.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::camera::{CameraSpec, CropResize, Intrinsics};
use crate::chain::check_window_camera;
use crate::error::SolveError;
use crate::proxy_geometry::ProxyGeometry;
use crate::track_file::FileIntrinsics;

/// Format tag of a windows manifest.
pub const WINDOWS_FORMAT: &str = "proxypose.windows/1";

/// One window of a windows manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowEntry {
    /// 0-based window index.
    pub index: usize,
    /// Source frames `[first, last]` (inclusive, 0-based) the window covers;
    /// it starts on the last frame of the window before.
    pub frames: [usize; 2],
    /// The window's proxy video, relative to the manifest's folder.
    pub proxy: String,
    /// The window's query in source pixels: where the tracked surface point
    /// was at its first frame (window 0's is the user's).
    pub query: [f64; 2],
    /// The same query in the window's proxy pixels (its canonical first
    /// frame is drawn from it).
    pub proxy_query: [f64; 2],
    /// The crop from source to proxy pixels.
    pub crop: CropResize,
    /// The window proxy's camera.
    pub camera: FileIntrinsics,
}

impl WindowEntry {
    /// The camera to track this window's proxy in: the manifest's focal
    /// length and principal point, so that its track is the one generation
    /// made it for.
    pub fn camera_spec(&self) -> CameraSpec {
        let k: Intrinsics = self.camera.into();
        CameraSpec::focal_centre(k.fx, k.cx, k.cy)
    }

    /// How this window's proxy relates to the source (its crop, the two
    /// cameras and its query): what moves its track into the source camera,
    /// the one camera the windows are chained in.
    pub fn geometry(&self, source_camera: &FileIntrinsics) -> ProxyGeometry {
        ProxyGeometry {
            crop: self.crop,
            source_camera: (*source_camera).into(),
            proxy_camera: self.camera.into(),
            proxy_query: self.proxy_query,
        }
    }
}

/// The windows manifest (`proxypose.windows/1`) of a long video.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowsManifest {
    /// Always [`WINDOWS_FORMAT`].
    pub format: String,
    /// The source video, as given to `generate`.
    #[serde(default)]
    pub source: Option<String>,
    /// Source frames the windows cover.
    pub source_frames: usize,
    /// Frames of one window (the model's clip length).
    pub window_frames: usize,
    /// The source video's camera: the chained track's.
    pub source_camera: FileIntrinsics,
    /// The windows, in order.
    pub windows: Vec<WindowEntry>,
}

impl WindowsManifest {
    /// Reads a parsed manifest document (the page's `JSON.parse`, the
    /// command line's file) and checks it ([`WindowsManifest::check`]).
    /// Errors say what is wrong; the shells put the file's name in front.
    pub fn from_value(v: Value) -> Result<WindowsManifest, SolveError> {
        let m: WindowsManifest = serde_json::from_value(v)
            .map_err(|e| SolveError::InvalidInput(format!("not a {WINDOWS_FORMAT} file ({e})")))?;
        m.check()?;
        Ok(m)
    }

    /// Checks the manifest's shape: its format, one window or more, each
    /// starting on the last frame of the one before and covering two or
    /// more. A chain is only as good as its seams, so a gap is refused
    /// rather than bridged.
    pub fn check(&self) -> Result<(), SolveError> {
        let bad = |m: String| Err(SolveError::InvalidInput(m));
        if self.format != WINDOWS_FORMAT {
            return bad(format!(
                "format is {:?}, expected {WINDOWS_FORMAT:?}",
                self.format
            ));
        }
        if self.windows.is_empty() {
            return bad("the manifest lists no windows".into());
        }
        let mut next = 0;
        for (i, w) in self.windows.iter().enumerate() {
            if w.index != i || w.frames[0] != next || w.frames[1] <= w.frames[0] {
                return bad(format!(
                    "window {i} covers frames {:?} (index {}); window {i} must start on frame \
                     {next}, the last frame of the window before, and cover two or more",
                    w.frames, w.index
                ));
            }
            next = w.frames[1];
        }
        Ok(())
    }

    /// Checks every window's camera against window 0's (size and focal
    /// length, [`check_window_camera`]), naming the window: chaining would
    /// refuse them only after every window was tracked.
    pub fn check_cameras(&self) -> Result<(), SolveError> {
        let k0: Intrinsics = self.windows[0].camera.into();
        for w in &self.windows {
            check_window_camera(&w.camera.into(), &k0).map_err(|e| {
                SolveError::InvalidInput(format!("window {}: {}", w.index, e.reason()))
            })?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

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

    fn read(m: &WindowsManifest) -> Result<WindowsManifest, SolveError> {
        WindowsManifest::from_value(serde_json::to_value(m).unwrap())
    }

    #[test]
    fn manifests_are_checked_whole() {
        let good = manifest(vec![
            entry(0, [0, 48], "a.mp4"),
            entry(1, [48, 59], "b.mp4"),
        ]);
        assert_eq!(read(&good).unwrap(), good);
        good.check_cameras().unwrap();
        // A window that does not start on the last frame of the one before.
        let gap = manifest(vec![
            entry(0, [0, 48], "a.mp4"),
            entry(1, [49, 59], "b.mp4"),
        ]);
        let e = read(&gap).unwrap_err().reason();
        assert!(e.contains("must start on frame 48"), "{e}");
        let mut other = good.clone();
        other.format = "proxypose.track/1".into();
        let e = read(&other).unwrap_err().reason();
        assert!(e.contains("expected"), "{e}");
        let e = WindowsManifest::from_value(serde_json::json!({}))
            .unwrap_err()
            .reason();
        assert!(e.starts_with("not a proxypose.windows/1 file"), "{e}");
        let none = manifest(vec![]);
        assert!(read(&none).unwrap_err().reason().contains("no windows"));
        // A window camera of another focal length.
        let mut wide = good;
        wide.windows[1].camera.fx *= 1.1;
        let e = wide.check_cameras().unwrap_err().reason();
        assert!(e.starts_with("window 1: "), "{e}");
    }

    /// A window's settings and geometry are the manifest's camera, query
    /// and crop, and the source camera.
    #[test]
    fn a_window_is_tracked_in_its_own_camera_and_chained_in_the_source_one() {
        let m = manifest(vec![entry(0, [0, 48], "a.mp4")]);
        let w = &m.windows[0];
        let k: Intrinsics = w.camera.into();
        assert_eq!(w.camera_spec(), CameraSpec::focal_centre(k.fx, k.cx, k.cy));
        let g = w.geometry(&m.source_camera);
        assert_eq!(g.crop, w.crop);
        assert_eq!(g.proxy_query, w.proxy_query);
        assert_eq!(g.proxy_camera, k);
        assert_eq!(g.source_camera, m.source_camera.into());
    }
}
