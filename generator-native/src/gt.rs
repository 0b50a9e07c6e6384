//! Ground-truth pose files (`gt.json`, as in the project's sample cases):
//! `intrinsics`, `query`, `cube_edge`, `frames[i].R` (3×3 row-major) and
//! `frames[i].t` (docs/conventions.md, Files: Ground truth). Extra fields
//! (`preset`, `seed`, `dropped_frames`, ...) are accepted; `dropped_frames` is
//! kept.

use std::path::{Path, PathBuf};

use proxypose_solver::track_file::FileIntrinsics;
use proxypose_solver::{Cube, Intrinsics, Pose};
use serde::{Deserialize, Serialize};

/// Why a ground-truth file could not be used. `Display` is one line that names
/// the file.
#[derive(Debug, thiserror::Error)]
pub enum GtError {
    /// The file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The reason.
        source: std::io::Error,
    },
    /// The file is not JSON of the expected shape.
    #[error("{}: not a ground-truth file: {reason}", path.display())]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong, with line and column where serde_json says.
        reason: String,
    },
}

/// One frame of a ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GtFrame {
    /// Rotation cube → camera, row-major.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// Translation, scene units.
    pub t: [f64; 3],
}

/// A whole ground-truth file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    /// Camera of the proxy video.
    pub intrinsics: FileIntrinsics,
    /// The marked pixel, px (absent in some files).
    #[serde(default)]
    pub query: Option<[f64; 2]>,
    /// Cube edge, scene units.
    pub cube_edge: f64,
    /// 0-based frames where the proxy was deliberately degraded away.
    #[serde(default)]
    pub dropped_frames: Vec<usize>,
    /// One pose per frame.
    pub frames: Vec<GtFrame>,
}

impl GroundTruth {
    /// Reads and checks `path`.
    pub fn load(path: impl AsRef<Path>) -> Result<GroundTruth, GtError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| GtError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text).map_err(|reason| GtError::Malformed {
            path: path.to_path_buf(),
            reason,
        })
    }

    /// Parses and checks a ground truth from JSON text; the error is a one-line
    /// reason.
    pub fn parse(text: &str) -> Result<GroundTruth, String> {
        let gt: GroundTruth = serde_json::from_str(text).map_err(|e| e.to_string())?;
        gt.validate()?;
        Ok(gt)
    }

    /// Checks the camera, the cube and every pose.
    pub fn validate(&self) -> Result<(), String> {
        self.camera().validate().map_err(|e| e.to_string())?;
        if !(self.cube_edge.is_finite() && self.cube_edge > 0.0) {
            return Err(format!(
                "cube_edge must be positive, got {}",
                self.cube_edge
            ));
        }
        if self.frames.is_empty() {
            return Err("no frames".into());
        }
        for (i, f) in self.frames.iter().enumerate() {
            // Files carry ~16 digits, but allow hand-written ones with fewer.
            if !Pose::from_rows(f.r, f.t).is_valid(1e-4) {
                return Err(format!("frame {i}: R is not a rotation or t is not finite"));
            }
        }
        if let Some(&d) = self
            .dropped_frames
            .iter()
            .find(|&&d| d >= self.frames.len())
        {
            return Err(format!(
                "dropped frame {d} is beyond the {} frames",
                self.frames.len()
            ));
        }
        Ok(())
    }

    /// The camera.
    pub fn camera(&self) -> Intrinsics {
        self.intrinsics.into()
    }

    /// The cube.
    pub fn cube(&self) -> Cube {
        Cube::new(self.cube_edge)
    }

    /// The poses, one per frame.
    pub fn poses(&self) -> Vec<Pose> {
        self.frames
            .iter()
            .map(|f| Pose::from_rows(f.r, f.t))
            .collect()
    }

    /// A ground truth of these poses (for generators of test videos).
    pub fn from_poses(
        k: &Intrinsics,
        cube: &Cube,
        query: Option<[f64; 2]>,
        poses: &[Pose],
    ) -> Self {
        GroundTruth {
            intrinsics: (*k).into(),
            query,
            cube_edge: cube.edge,
            dropped_frames: Vec::new(),
            frames: poses
                .iter()
                .map(|p| GtFrame {
                    r: p.rows(),
                    t: p.t.into(),
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_rejects_bad_rotations() {
        let k = Intrinsics::from_fov_deg(64, 48, 45.0).unwrap();
        let cube = Cube::for_image(48, k.fy);
        let p = proxypose_solver::canonical_pose(&k, nalgebra::Vector2::new(30.0, 20.0));
        let gt = GroundTruth::from_poses(&k, &cube, Some([30.0, 20.0]), &[p, p]);
        let text = serde_json::to_string(&gt).unwrap();
        let back = GroundTruth::parse(&text).unwrap();
        assert_eq!(back.frames.len(), 2);
        let bad = text.replacen("[[", "[[2.0, 0, 0], [", 1);
        assert!(GroundTruth::parse(&bad).is_err());
        let err = GroundTruth::parse("{\"frames\": [").unwrap_err();
        assert!(!err.contains('\n'), "{err}");
    }
}
