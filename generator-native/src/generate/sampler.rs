//! The sampling loop: Euler steps of the flow-matching ODE with
//! classifier-free guidance and first-frame re-noising (docs/conventions.md,
//! Generation: Scheduler).

use ndarray::{s, Array4, ArrayView3, ArrayView4, Axis};

use super::schedule::{bf16, mix, Schedule, Step};
use super::{GenerateError, Result};

/// Guidance scale of the released pipeline.
pub const DEFAULT_CFG: f32 = 3.0;

/// A model that predicts the flow-matching velocity `dx/dσ` of proxy latents.
pub trait Velocity {
    /// Velocity for proxy latents `x` (`[C, F, H, W]`) given source latents `y`
    /// (same shape; zeros on the unconditional branch), the global timestep
    /// and the first latent frame's timestep (0..=1000). `cond` says which
    /// guidance branch this is, for models that care; one graph serves both.
    fn velocity(
        &mut self,
        x: &Array4<f32>,
        y: &Array4<f32>,
        timestep: f32,
        first_timestep: f32,
        cond: bool,
    ) -> Result<Array4<f32>>;
}

impl<V: Velocity + ?Sized> Velocity for &mut V {
    fn velocity(
        &mut self,
        x: &Array4<f32>,
        y: &Array4<f32>,
        timestep: f32,
        first_timestep: f32,
        cond: bool,
    ) -> Result<Array4<f32>> {
        (**self).velocity(x, y, timestep, first_timestep, cond)
    }
}

/// Schedule plus guidance: everything that fixes a run but the inputs.
#[derive(Debug, Clone)]
pub struct Sampler {
    schedule: Schedule,
    cfg: f32,
}

impl Sampler {
    /// A sampler with guidance scale `cfg` (`v = v_u + cfg (v_c − v_u)`;
    /// 1 runs the conditional branch only).
    pub fn new(schedule: Schedule, cfg: f32) -> Result<Self> {
        if !cfg.is_finite() {
            return Err(GenerateError::Invalid(format!(
                "guidance scale must be a number, not {cfg}"
            )));
        }
        Ok(Sampler { schedule, cfg })
    }

    /// The schedule.
    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// The guidance scale.
    pub fn cfg(&self) -> f32 {
        self.cfg
    }

    /// Model evaluations a run makes: one or two per step.
    pub fn evaluations(&self) -> usize {
        self.schedule.len() * if self.uses_uncond() { 2 } else { 1 }
    }

    fn uses_uncond(&self) -> bool {
        // Exactly 1 makes the unconditional term vanish; skipping it halves the
        // cost and changes nothing.
        self.cfg != 1.0
    }

    /// Samples proxy latents from Gaussian noise drawn with `seed`
    /// ([`gaussian_noise`]); see [`Sampler::sample_from_noise`].
    pub fn sample<V: Velocity + ?Sized>(
        &self,
        model: &mut V,
        y: &Array4<f32>,
        first_clean: ArrayView3<'_, f32>,
        seed: u64,
        progress: impl FnMut(&Step, ArrayView4<'_, f32>),
    ) -> Result<Array4<f32>> {
        let d = y.dim();
        let noise = gaussian_noise([d.0, d.1, d.2, d.3], seed);
        self.sample_from_noise(model, y, first_clean, noise, progress)
    }

    /// Integrates from `noise` (σ = 1) to clean proxy latents (σ = 0).
    ///
    /// `y` are the source video's latents and `first_clean` the clean latent
    /// `[C, H, W]` of the first proxy frame (the canonical render, encoded
    /// alone). Each step the first frame is replaced by `first_clean` noised
    /// with the first frame of `noise` to the step's first-frame level (clean
    /// once that is 0) for the conditional branch, and to the global level for
    /// the unconditional branch, which also sees `y = 0`. The same noise is
    /// reused so that the first frame's path is a straight line, like the
    /// others'. The result's first frame is `first_clean`. `progress` is
    /// called after each step with the step and the latents it produced (at
    /// noise level `sigma_next`; the first frame is not yet restored).
    pub fn sample_from_noise<V: Velocity + ?Sized>(
        &self,
        model: &mut V,
        y: &Array4<f32>,
        first_clean: ArrayView3<'_, f32>,
        noise: Array4<f32>,
        mut progress: impl FnMut(&Step, ArrayView4<'_, f32>),
    ) -> Result<Array4<f32>> {
        let (c, f, h, w) = y.dim();
        if noise.dim() != y.dim() {
            return Err(GenerateError::Invalid(format!(
                "noise has shape {:?}, the source latents {:?}",
                noise.shape(),
                y.shape()
            )));
        }
        if first_clean.dim() != (c, h, w) {
            return Err(GenerateError::Invalid(format!(
                "first-frame latent has shape {:?}, expected [{c}, {h}, {w}]",
                first_clean.shape()
            )));
        }
        if f == 0 {
            return Err(GenerateError::Invalid("latents have no frames".into()));
        }
        let first_noise = noise.index_axis(Axis(1), 0).to_owned();
        let zeros = self
            .uses_uncond()
            .then(|| Array4::<f32>::zeros(y.raw_dim()));
        let mut x = noise;
        for step in self.schedule.steps() {
            let first = mix(first_clean, first_noise.view(), step.first_sigma);
            x.index_axis_mut(Axis(1), 0).assign(&first);
            // The first frame's timestep goes in as the released sampler
            // gives it, rounded through bfloat16.
            let vc = model.velocity(&x, y, step.timestep, bf16(step.first_timestep), true)?;
            check_shape(&vc, &x)?;
            let v = match &zeros {
                None => vc,
                Some(zeros) => {
                    let mut xu = x.clone();
                    let first_u = mix(first_clean, first_noise.view(), step.sigma);
                    xu.index_axis_mut(Axis(1), 0).assign(&first_u);
                    let vu = model.velocity(&xu, zeros, step.timestep, step.timestep, false)?;
                    check_shape(&vu, &x)?;
                    let g = self.cfg;
                    let mut v = vu;
                    v.zip_mut_with(&vc, |u, &c| *u += g * (c - *u));
                    v
                }
            };
            let dt = step.sigma_next - step.sigma;
            x.zip_mut_with(&v, |a, &b| *a += b * dt);
            progress(&step, x.view());
        }
        x.slice_mut(s![.., 0, .., ..]).assign(&first_clean);
        Ok(x)
    }
}

fn check_shape(v: &Array4<f32>, x: &Array4<f32>) -> Result<()> {
    if v.dim() != x.dim() {
        return Err(GenerateError::Model(format!(
            "returned a velocity of shape {:?} for latents {:?}",
            v.shape(),
            x.shape()
        )));
    }
    Ok(())
}

/// SplitMix64 (Steele, Lea and Flood 2014): tiny, fast, and fully specified,
/// so a seed names the same noise on every platform and in every version.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator started at `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1]: 53 random bits, never 0 (Box–Muller takes its log).
    pub fn next_open01(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Two independent standard normal samples (Box–Muller).
    pub fn next_gaussian_pair(&mut self) -> (f64, f64) {
        let r = (-2.0 * self.next_open01().ln()).sqrt();
        let a = std::f64::consts::TAU * self.next_open01();
        (r * a.cos(), r * a.sin())
    }
}

/// Standard normal noise of `shape` in row-major order, from
/// [`SplitMix64`] and Box–Muller in `f64`, rounded to `f32`. The same seed
/// gives the same bytes wherever `ln`, `cos` and `sin` round the same (all
/// mainstream x86-64 and aarch64 builds).
pub fn gaussian_noise(shape: [usize; 4], seed: u64) -> Array4<f32> {
    let n: usize = shape.iter().product();
    let mut rng = SplitMix64::new(seed);
    let mut data = Vec::with_capacity(n + 1);
    while data.len() < n {
        let (a, b) = rng.next_gaussian_pair();
        data.push(a as f32);
        data.push(b as f32);
    }
    data.truncate(n);
    Array4::from_shape_vec(shape, data).expect("length is the shape's product")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Records what the sampler feeds the model and returns a fixed velocity.
    #[derive(Default)]
    struct Recorder {
        calls: Vec<(bool, f32, f32, f32, f32)>,
        first_frames: Vec<Array4<f32>>,
    }

    impl Velocity for Recorder {
        fn velocity(
            &mut self,
            x: &Array4<f32>,
            y: &Array4<f32>,
            timestep: f32,
            first_timestep: f32,
            cond: bool,
        ) -> Result<Array4<f32>> {
            let y_sum: f32 = y.iter().map(|v| v.abs()).sum();
            self.calls
                .push((cond, timestep, first_timestep, y_sum, x[[0, 0, 0, 0]]));
            self.first_frames
                .push(x.slice(s![.., 0..1, .., ..]).to_owned());
            Ok(Array4::from_elem(x.raw_dim(), if cond { 2.0 } else { 1.0 }))
        }
    }

    fn inputs() -> (Array4<f32>, Array4<f32>, Array4<f32>) {
        let y = Array4::from_elem((2, 3, 2, 2), 0.5);
        let clean = Array4::from_elem((2, 1, 2, 2), 4.0);
        let noise = Array4::from_elem((2, 3, 2, 2), -1.0);
        (y, clean, noise)
    }

    #[test]
    fn branches_see_the_documented_inputs() {
        let sched = Schedule::wan(10).unwrap();
        let sampler = Sampler::new(sched.clone(), 3.0).unwrap();
        let (y, clean, noise) = inputs();
        let mut m = Recorder::default();
        let mut seen = vec![];
        let out = sampler
            .sample_from_noise(&mut m, &y, clean.index_axis(Axis(1), 0), noise, |s, _| {
                seen.push(s.index)
            })
            .unwrap();
        assert_eq!(seen, (0..10).collect::<Vec<_>>());
        assert_eq!(m.calls.len(), sampler.evaluations());
        for (k, st) in sched.steps().enumerate() {
            let (cond, t, ft, ysum, x0) = m.calls[2 * k];
            assert!(cond);
            assert_eq!((t, ft), (st.timestep, bf16(st.first_timestep)));
            assert_eq!(ysum, 0.5 * 24.0);
            // First frame: 4 (1 − σ') − σ' at the first-frame level σ'.
            let want = 4.0 * (1.0 - st.first_sigma) - st.first_sigma;
            assert!((x0 - want).abs() < 1e-6, "step {k}: {x0} vs {want}");
            let (cond, t, ft, ysum, x0) = m.calls[2 * k + 1];
            assert!(!cond);
            assert_eq!((t, ft), (st.timestep, st.timestep));
            assert_eq!(ysum, 0.0);
            let want = 4.0 * (1.0 - st.sigma) - st.sigma;
            assert!((x0 - want).abs() < 1e-6, "step {k}: {x0} vs {want}");
        }
        // v = 1 + 3 (2 − 1) = 4 everywhere; Σ dσ = −1: non-first frames end at −1 − 4.
        assert!(out
            .slice(s![.., 1.., .., ..])
            .iter()
            .all(|&v| (v + 5.0).abs() < 1e-5));
        assert!(out.slice(s![.., 0, .., ..]).iter().all(|&v| v == 4.0));
    }

    #[test]
    fn cfg_one_skips_the_unconditional_pass() {
        let sampler = Sampler::new(Schedule::wan(5).unwrap(), 1.0).unwrap();
        let (y, clean, noise) = inputs();
        let mut m = Recorder::default();
        let out = sampler
            .sample_from_noise(&mut m, &y, clean.index_axis(Axis(1), 0), noise, |_, _| {})
            .unwrap();
        assert_eq!(m.calls.len(), 5);
        assert!(m.calls.iter().all(|c| c.0));
        assert!((out[[1, 2, 1, 1]] + 3.0).abs() < 1e-5);
    }

    #[test]
    fn shape_mismatches_are_errors() {
        let sampler = Sampler::new(Schedule::wan(2).unwrap(), 3.0).unwrap();
        let (y, clean, _) = inputs();
        let mut m = Recorder::default();
        let bad_noise = Array4::zeros((2, 3, 2, 3));
        let e = sampler
            .sample_from_noise(
                &mut m,
                &y,
                clean.index_axis(Axis(1), 0),
                bad_noise,
                |_, _| {},
            )
            .unwrap_err();
        assert!(e.to_string().contains("noise"), "{e}");
        let bad_first = Array4::zeros((3, 1, 2, 2));
        let e = sampler
            .sample(&mut m, &y, bad_first.index_axis(Axis(1), 0), 1, |_, _| {})
            .unwrap_err();
        assert!(e.to_string().contains("first-frame"), "{e}");
        assert!(Sampler::new(Schedule::wan(2).unwrap(), f32::NAN).is_err());
    }

    #[test]
    fn noise_is_seeded_and_standard() {
        let a = gaussian_noise([16, 13, 8, 8], 7);
        let b = gaussian_noise([16, 13, 8, 8], 7);
        let c = gaussian_noise([16, 13, 8, 8], 8);
        assert_eq!(a, b);
        assert_ne!(a, c);
        let n = a.len() as f64;
        let mean = a.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let var = a
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / n;
        // 13312 samples: standard errors 0.009 (mean) and 0.012 (variance).
        assert!(mean.abs() < 0.04, "{mean}");
        assert!((var - 1.0).abs() < 0.05, "{var}");
        // Pinned so that a change of algorithm is noticed: SplitMix64(0)'s first
        // output is the published 0xE220A8397B1DCDAF.
        assert_eq!(SplitMix64::new(0).next_u64(), 0xE220_A839_7B1D_CDAF);
    }
}
