//! Nielsen's damping schedule for Levenberg–Marquardt, shared by per-frame PnP
//! and the sequence optimisers.

/// The damping factor λ and its growth rate ν.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Damping {
    /// Current damping, relative to the normal matrix's diagonal.
    pub lambda: f64,
    nu: f64,
}

impl Damping {
    /// Starts at `lambda`.
    pub fn new(lambda: f64) -> Self {
        Damping { lambda, nu: 2.0 }
    }

    /// After an accepted step with gain ratio `gain` (actual over predicted
    /// decrease): relax the damping the more the model was right.
    pub fn accept(&mut self, gain: f64) {
        self.lambda *= (1.0 - (2.0 * gain - 1.0).powi(3)).max(1.0 / 3.0);
        self.nu = 2.0;
    }

    /// After a rejected step: damp harder, faster each time. `false` once λ
    /// is no longer finite (give up).
    pub fn reject(&mut self) -> bool {
        self.lambda *= self.nu;
        self.nu *= 2.0;
        self.lambda.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule() {
        let mut d = Damping::new(1.0);
        assert!(d.reject());
        assert_eq!(d.lambda, 2.0);
        assert!(d.reject());
        assert_eq!(d.lambda, 8.0);
        d.accept(1.0);
        assert!((d.lambda - 8.0 / 3.0).abs() < 1e-12);
        d.accept(0.5);
        assert!((d.lambda - 8.0 / 3.0).abs() < 1e-12);
        assert!(d.reject());
        assert!((d.lambda - 16.0 / 3.0).abs() < 1e-12);
        let mut big = Damping::new(f64::MAX);
        assert!(!big.reject());
    }
}
