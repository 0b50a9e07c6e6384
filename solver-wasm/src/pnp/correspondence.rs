//! The input of PnP and of the sequence problems: 2D–3D correspondences.

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// One 2D–3D correspondence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Correspondence {
    /// Point in the cube frame, scene units.
    pub object: Vector3<f64>,
    /// Its observation, px.
    pub image: Vector2<f64>,
    /// Relative weight (inverse variance relative to a weight-1 point); must be
    /// finite and positive for the correspondence to be used.
    pub weight: f64,
}

impl Correspondence {
    /// A correspondence with weight 1.
    pub fn new(object: Vector3<f64>, image: Vector2<f64>) -> Self {
        Correspondence {
            object,
            image,
            weight: 1.0,
        }
    }

    /// Whether the numbers are finite and the weight positive; other
    /// correspondences are skipped by the optimisers.
    pub(crate) fn usable(&self) -> bool {
        self.object
            .iter()
            .chain(self.image.iter())
            .all(|v| v.is_finite())
            && self.weight.is_finite()
            && self.weight > 0.0
    }
}
