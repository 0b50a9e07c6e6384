//! Robust losses on a reprojection error, evaluated for iteratively
//! reweighted least squares.

use serde::{Deserialize, Serialize};

/// Loss applied to each correspondence's reprojection error (Euclidean, px).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum RobustLoss {
    /// Plain least squares.
    #[default]
    L2,
    /// Huber loss: quadratic up to `scale_px`, linear beyond (solved by
    /// iteratively reweighted least squares).
    Huber {
        /// Transition point, px (e.g. 1–2 px for sub-pixel corner detections).
        scale_px: f64,
    },
    /// Cauchy (Lorentzian) loss `c² ln(1 + e²/c²)` with `c = scale_px`: close
    /// to L2 below `c`, logarithmic beyond, so a gross outlier's pull fades
    /// instead of staying constant as with Huber. Not convex: use it from a
    /// start that is already near the solution.
    Cauchy {
        /// Scale `c`, px.
        scale_px: f64,
    },
}

impl RobustLoss {
    /// Cost `ρ(e²)` scaled so that L2 is `e²`, and the IRLS weight `ρ'(e²)`.
    #[inline]
    pub(crate) fn eval(self, e2: f64) -> (f64, f64) {
        match self {
            RobustLoss::L2 => (e2, 1.0),
            RobustLoss::Huber { scale_px } => {
                let d = scale_px;
                if e2 <= d * d {
                    (e2, 1.0)
                } else {
                    let e = e2.sqrt();
                    (2.0 * d * e - d * d, d / e)
                }
            }
            RobustLoss::Cauchy { scale_px } => {
                let c2 = scale_px * scale_px;
                let z = e2 / c2;
                (c2 * crate::math::ln_1p(z), 1.0 / (1.0 + z))
            }
        }
    }

    /// Whether the loss's parameters are usable (a finite, positive scale).
    pub(crate) fn is_valid(self) -> bool {
        match self {
            RobustLoss::L2 => true,
            RobustLoss::Huber { scale_px } | RobustLoss::Cauchy { scale_px } => {
                scale_px.is_finite() && scale_px > 0.0
            }
        }
    }
}
