//! The focal length from a Depth Anything 3 result (`.npz`).
//!
//! DA3 estimates intrinsics for the images it processed, which it resizes
//! (e.g. to 504 px on the long side); its `intrinsics` (`[N, 3, 3]` or
//! `[3, 3]`) are in those pixels. They are rescaled to the source video by
//! the ratio of the sizes, per axis, as the released pipeline does: the
//! processed size comes from `depth` (`[N, H, W]`), `conf`, or
//! `processed_images` (`[N, H, W, 3]`). The focal length is the mean of `fx`
//! and `fy` over frames after rescaling (square pixels). The released
//! pipeline's camera is frame 0's ([`Da3Camera::frame0`]): its focal lengths
//! and principal point, each axis scaled by the size ratio.

use std::path::Path;

use proxypose_solver::{Da3Camera, DepthMaps};

use super::npy::Npz;
use super::{GenerateError, Result};

/// Reads `path` and returns the focal length in pixels of the `width ×
/// height` source video.
pub fn focal_from_da3(path: &Path, width: u32, height: u32) -> Result<Da3Camera> {
    let bad = |msg: String| GenerateError::Invalid(format!("{}: {msg}", path.display()));
    let mut z = Npz::open(path)?;
    let (shape, k) = z.read_f32("intrinsics")?;
    let frames = match shape.as_slice() {
        [3, 3] => 1,
        [n, 3, 3] if *n > 0 => *n,
        _ => {
            return Err(bad(format!(
                "\"intrinsics\" has shape {shape:?}, expected [N, 3, 3] or [3, 3]"
            )))
        }
    };
    let processed = ["depth", "conf", "processed_images"]
        .iter()
        .find(|n| z.has(n))
        .map(|n| -> Result<(usize, usize)> {
            let (s, _) = z.read_f32(n)?;
            match s.as_slice() {
                [_, h, w] if *n != "processed_images" => Ok((*w, *h)),
                [h, w] if *n != "processed_images" => Ok((*w, *h)),
                [_, h, w, 3] => Ok((*w, *h)),
                _ => Err(bad(format!(
                    "\"{n}\" has shape {s:?}, cannot tell the image size"
                ))),
            }
        })
        .transpose()?
        .ok_or_else(|| {
            bad(
                "no \"depth\", \"conf\" or \"processed_images\" to tell the size the \
                 intrinsics are in"
                    .into(),
            )
        })?;
    Da3Camera::from_intrinsics(&k, frames, processed, (width, height))
        .map_err(|e| bad(e.to_string()))
}

/// A depth file (`--depth`, `--da3`): the maps and, when the file has
/// `intrinsics`, the camera they give for a `width × height` video.
#[derive(Debug, Clone)]
pub struct DepthFile {
    /// `depth`, metres, one map per frame of the video it was made from.
    pub maps: DepthMaps,
    /// The camera of `intrinsics` ([`focal_from_da3`]); `None` without them.
    pub camera: Option<Da3Camera>,
}

/// Reads `depth` (`[N, H, W]`, metres; `[H, W]` is one frame) and, when
/// present, `intrinsics` from `path` for a `width × height` video. Errors,
/// each naming the file: no `depth`, another shape, no valid depth at all,
/// or unusable intrinsics. The maths on the maps is the solver's
/// ([`proxypose_solver::depth`]); this only reads the arrays.
pub fn read_depth(path: &Path, width: u32, height: u32) -> Result<DepthFile> {
    let bad = |msg: String| GenerateError::Invalid(format!("{}: {msg}", path.display()));
    let mut z = Npz::open(path)?;
    if !z.has("depth") {
        return Err(bad(format!(
            "no \"depth\" array (it has {:?}); a depth file needs \"depth\" of shape [N, H, W] \
             in metres",
            z.names()
        )));
    }
    let (shape, data) = z.read_f32("depth")?;
    let (n, h, w) = match shape.as_slice() {
        [h, w] => (1, *h, *w),
        [n, h, w] => (*n, *h, *w),
        _ => {
            return Err(bad(format!(
                "\"depth\" has shape {shape:?}, expected [N, H, W]"
            )))
        }
    };
    let maps = DepthMaps::new(n, h, w, data).map_err(|e| bad(e.to_string()))?;
    let camera = if z.has("intrinsics") {
        drop(z);
        Some(focal_from_da3(path, width, height)?)
    } else {
        None
    };
    Ok(DepthFile { maps, camera })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::{Array3, Array4};
    use ndarray_npy::NpzWriter;
    use std::fs::File;

    fn write(path: &Path, k: &Array3<f32>, depth: Option<(usize, usize)>) {
        let mut w = NpzWriter::new(File::create(path).unwrap());
        w.add_array("intrinsics", k).unwrap();
        if let Some((h, wd)) = depth {
            w.add_array("depth", &Array3::<f32>::zeros((k.shape()[0], h, wd)))
                .unwrap();
        }
        w.finish().unwrap();
    }

    #[test]
    fn rescales_to_the_source_size() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("da3.npz");
        // Two frames at 504x280 (a 1920x1080 video's processed size ≈).
        let mut k = Array3::<f32>::zeros((2, 3, 3));
        for (f, fx) in [(0, 400.0), (1, 420.0)] {
            k[[f, 0, 0]] = fx;
            k[[f, 1, 1]] = fx;
            k[[f, 2, 2]] = 1.0;
        }
        write(&p, &k, Some((280, 504)));
        let r = focal_from_da3(&p, 1008, 560).unwrap();
        assert_eq!(r.processed, (504, 280));
        assert_eq!(r.frames, 2);
        assert!((r.focal - 820.0).abs() < 1e-9, "{r:?}");
        assert_eq!(r.frame0, [800.0, 800.0, 0.0, 0.0]);
        k[[0, 0, 2]] = 250.0;
        k[[0, 1, 2]] = 141.0;
        k[[0, 1, 1]] = 401.0;
        write(&p, &k, Some((280, 504)));
        let r = focal_from_da3(&p, 1008, 560).unwrap();
        assert_eq!(r.frame0, [800.0, 802.0, 500.0, 282.0]);
    }

    #[test]
    fn reads_depth_and_refuses_bad_files() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.npz");
        let mut k = Array3::<f32>::zeros((2, 3, 3));
        k[[0, 0, 0]] = 100.0;
        k[[0, 1, 1]] = 100.0;
        k[[1, 0, 0]] = 100.0;
        k[[1, 1, 1]] = 100.0;
        let mut w = NpzWriter::new(File::create(&p).unwrap());
        w.add_array("intrinsics", &k).unwrap();
        w.add_array("depth", &Array3::<f32>::from_elem((2, 4, 8), 1.5))
            .unwrap();
        w.finish().unwrap();
        let d = read_depth(&p, 16, 8).unwrap();
        assert_eq!((d.maps.frames(), d.maps.size()), (2, (8, 4)));
        assert!((d.camera.unwrap().focal - 200.0).abs() < 1e-9);
        // No depth; all NaN: one error naming the file.
        let mut w = NpzWriter::new(File::create(&p).unwrap());
        w.add_array("intrinsics", &k).unwrap();
        w.finish().unwrap();
        let e = read_depth(&p, 16, 8).unwrap_err().to_string();
        assert!(e.contains("d.npz") && e.contains("no \"depth\""), "{e}");
        let mut w = NpzWriter::new(File::create(&p).unwrap());
        w.add_array("depth", &Array3::<f32>::from_elem((2, 4, 8), f32::NAN))
            .unwrap();
        w.finish().unwrap();
        let e = read_depth(&p, 16, 8).unwrap_err().to_string();
        assert!(e.contains("d.npz") && e.contains("no valid depth"), "{e}");
    }

    #[test]
    fn says_what_is_missing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("da3.npz");
        write(&p, &Array3::<f32>::ones((1, 3, 3)), None);
        let e = focal_from_da3(&p, 640, 480).unwrap_err().to_string();
        assert!(e.contains("da3.npz") && e.contains("depth"), "{e}");
        let mut w = NpzWriter::new(File::create(&p).unwrap());
        w.add_array("intrinsics", &Array4::<f32>::ones((1, 1, 3, 3)))
            .unwrap();
        w.finish().unwrap();
        let e = focal_from_da3(&p, 640, 480).unwrap_err().to_string();
        assert!(e.contains("[1, 1, 3, 3]"), "{e}");
        std::fs::write(&p, b"nope").unwrap();
        assert!(focal_from_da3(&p, 640, 480).is_err());
    }
}
