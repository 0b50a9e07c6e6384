//! DiffSynth's "Wan" flow-matching schedule (docs/conventions.md, Generation:
//! Scheduler).
//!
//! Noise levels σ ∈ [0, 1] (σ = 1: pure noise) and timesteps `t = 1000 σ` are
//! both dimensionless; timesteps are what the model is conditioned on. Values
//! are computed in `f64` and stored as `f32`, the precision the model sees.

use ndarray::{Array, ArrayView, Dimension};

use super::{GenerateError, Result};

/// Sampling steps of the released pipeline.
pub const DEFAULT_STEPS: usize = 50;
/// Timestep shift of the released pipeline.
pub const DEFAULT_SHIFT: f32 = 5.0;
/// How far behind the global timestep the first latent frame is re-noised,
/// in timesteps (of 1000).
pub const DEFAULT_FIRST_FRAME_OFFSET: f32 = 500.0;
/// Timesteps per unit σ (the model's training range).
pub const TRAIN_TIMESTEPS: f32 = 1000.0;

/// One sampling step, everything the sampler and a progress display need.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// Position in the schedule, from 0.
    pub index: usize,
    /// Global timestep (0..=1000) the model is conditioned on.
    pub timestep: f32,
    /// Noise level σ of this step.
    pub sigma: f32,
    /// Noise level after this step's Euler update; 0 after the last step.
    pub sigma_next: f32,
    /// The first latent frame's timestep, `max(timestep − offset, 0)`.
    pub first_timestep: f32,
    /// Schedule entry whose σ `add_noise` uses for the first frame (the one
    /// nearest to `first_timestep`); `None` when `first_timestep` is 0 and the
    /// frame is used clean.
    pub first_index: Option<usize>,
    /// Noise level the first frame is re-noised to: σ of `first_index`, or 0.
    pub first_sigma: f32,
}

/// `x` rounded to bfloat16 (round to nearest, ties to even, as PyTorch
/// converts), returned as `f32`. The released sampler hands the model the
/// first frame's timestep as a bfloat16 tensor, so the model was conditioned
/// on these values.
pub fn bf16(x: f32) -> f32 {
    if !x.is_finite() {
        return x;
    }
    let b = x.to_bits();
    let rounded = b.wrapping_add(0x7FFF + ((b >> 16) & 1)) & 0xFFFF_0000;
    f32::from_bits(rounded)
}

/// A flow-matching schedule: `steps` decreasing noise levels.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    sigmas: Vec<f32>,
    timesteps: Vec<f32>,
    first_frame_offset: f32,
}

impl Schedule {
    /// `steps` levels `linspace(1, 0, steps + 1)[:-1]`, shifted by
    /// `σ ← shift·σ / (1 + (shift − 1)·σ)`; the first frame runs
    /// `first_frame_offset` timesteps behind.
    pub fn new(steps: usize, shift: f32, first_frame_offset: f32) -> Result<Self> {
        if steps == 0 {
            return Err(GenerateError::Invalid(
                "the schedule needs at least 1 step".into(),
            ));
        }
        if !(shift.is_finite() && shift > 0.0) {
            return Err(GenerateError::Invalid(format!(
                "timestep shift must be a positive number, not {shift}"
            )));
        }
        if !(first_frame_offset.is_finite() && first_frame_offset >= 0.0) {
            return Err(GenerateError::Invalid(format!(
                "first-frame offset must be a timestep ≥ 0, not {first_frame_offset}"
            )));
        }
        let s = f64::from(shift);
        let sigmas: Vec<f32> = (0..steps)
            .map(|i| {
                let u = 1.0 - i as f64 / steps as f64;
                (s * u / (1.0 + (s - 1.0) * u)) as f32
            })
            .collect();
        let timesteps = sigmas.iter().map(|&x| x * TRAIN_TIMESTEPS).collect();
        Ok(Schedule {
            sigmas,
            timesteps,
            first_frame_offset,
        })
    }

    /// The released pipeline's schedule with `steps` steps: shift 5, offset 500.
    pub fn wan(steps: usize) -> Result<Self> {
        Self::new(steps, DEFAULT_SHIFT, DEFAULT_FIRST_FRAME_OFFSET)
    }

    /// Number of steps.
    pub fn len(&self) -> usize {
        self.sigmas.len()
    }

    /// Always false: a schedule has at least one step.
    pub fn is_empty(&self) -> bool {
        self.sigmas.is_empty()
    }

    /// Noise levels, decreasing from 1.
    pub fn sigmas(&self) -> &[f32] {
        &self.sigmas
    }

    /// Timesteps, `1000 σ`.
    pub fn timesteps(&self) -> &[f32] {
        &self.timesteps
    }

    /// First-frame offset, timesteps.
    pub fn first_frame_offset(&self) -> f32 {
        self.first_frame_offset
    }

    /// Index of the schedule entry whose timestep is nearest to `t`; the
    /// earlier one on a tie (as `argmin` picks).
    pub fn nearest_index(&self, t: f32) -> usize {
        let mut best = 0;
        for (i, &ti) in self.timesteps.iter().enumerate() {
            if (ti - t).abs() < (self.timesteps[best] - t).abs() {
                best = i;
            }
        }
        best
    }

    /// Step `index` (panics past the end, like slice indexing).
    pub fn step(&self, index: usize) -> Step {
        let timestep = self.timesteps[index];
        let first_timestep = (timestep - self.first_frame_offset).max(0.0);
        let first_index = (first_timestep > 0.0).then(|| self.nearest_index(first_timestep));
        Step {
            index,
            timestep,
            sigma: self.sigmas[index],
            sigma_next: self.sigmas.get(index + 1).copied().unwrap_or(0.0),
            first_timestep,
            first_index,
            first_sigma: first_index.map_or(0.0, |j| self.sigmas[j]),
        }
    }

    /// All steps in order.
    pub fn steps(&self) -> impl ExactSizeIterator<Item = Step> + '_ {
        (0..self.len()).map(|i| self.step(i))
    }

    /// `(1 − σ) x0 + σ ε` with σ of the entry nearest to timestep `t`
    /// (DiffSynth's `add_noise`; note it does not use `t / 1000` itself).
    pub fn add_noise<D: Dimension>(
        &self,
        x0: ArrayView<'_, f32, D>,
        noise: ArrayView<'_, f32, D>,
        t: f32,
    ) -> Array<f32, D> {
        mix(x0, noise, self.sigmas[self.nearest_index(t)])
    }
}

/// `(1 − σ) x0 + σ ε`.
pub fn mix<D: Dimension>(
    x0: ArrayView<'_, f32, D>,
    noise: ArrayView<'_, f32, D>,
    sigma: f32,
) -> Array<f32, D> {
    let mut out = x0.to_owned();
    out.zip_mut_with(&noise, |a, &e| *a = (1.0 - sigma) * *a + sigma * e);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bf16_rounds_to_nearest_even() {
        assert_eq!(bf16(500.0), 500.0);
        // 8 significant bits: spacing 2 between 256 and 512.
        assert_eq!(bf16(495.934_94), 496.0);
        assert_eq!(bf16(497.0), 496.0); // tie: to the even mantissa
        assert_eq!(bf16(499.0), 500.0); // tie: to the even mantissa
        assert_eq!(bf16(0.0), 0.0);
        assert_eq!(bf16(1.0 + 1.0 / 256.0), 1.0);
        assert_eq!(bf16(1.0 + 3.0 / 256.0), 1.0 + 4.0 / 256.0);
    }
    use ndarray::arr1;

    #[test]
    fn wan_50_endpoints() {
        let s = Schedule::wan(50).unwrap();
        assert_eq!(s.len(), 50);
        let first = s.step(0);
        assert_eq!(first.sigma, 1.0);
        assert_eq!(first.timestep, 1000.0);
        assert_eq!(first.first_timestep, 500.0);
        let last = s.step(49);
        assert_eq!(last.sigma_next, 0.0);
        // σ = 5/50 / (1 + 4/50) = 0.0925…, timestep 92.6 < 500: first frame clean.
        assert!((last.sigma - 0.1 / 1.08).abs() < 1e-7);
        assert_eq!(last.first_timestep, 0.0);
        assert_eq!(last.first_index, None);
        assert_eq!(last.first_sigma, 0.0);
        assert!(s.sigmas().windows(2).all(|w| w[1] < w[0]));
    }

    #[test]
    fn shift_one_is_linear() {
        let s = Schedule::new(4, 1.0, 0.0).unwrap();
        assert_eq!(s.sigmas(), &[1.0, 0.75, 0.5, 0.25]);
        // Offset 0: the first frame follows the global timestep exactly.
        for st in s.steps() {
            assert_eq!(st.first_index, Some(st.index));
            assert_eq!(st.first_sigma, st.sigma);
        }
    }

    #[test]
    fn nearest_index_and_add_noise() {
        let s = Schedule::new(4, 1.0, 0.0).unwrap();
        assert_eq!(s.nearest_index(2000.0), 0);
        assert_eq!(s.nearest_index(620.0), 2);
        assert_eq!(s.nearest_index(0.0), 3);
        // Tie between 750 and 500: the earlier entry.
        assert_eq!(s.nearest_index(625.0), 1);
        let x0 = arr1(&[1.0f32, -2.0]);
        let e = arr1(&[0.0f32, 2.0]);
        // t = 510 → σ = 0.5, not 0.51.
        let y = s.add_noise(x0.view(), e.view(), 510.0);
        assert_eq!(y, arr1(&[0.5, 0.0]));
    }

    #[test]
    fn rejects_bad_settings() {
        assert!(Schedule::new(0, 5.0, 500.0).is_err());
        assert!(Schedule::new(10, 0.0, 500.0).is_err());
        assert!(Schedule::new(10, f32::NAN, 500.0).is_err());
        assert!(Schedule::new(10, 5.0, -1.0).is_err());
    }
}
