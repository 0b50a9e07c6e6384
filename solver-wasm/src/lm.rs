//! Levenberg–Marquardt: the one accept/reject/damping loop behind per-frame
//! PnP ([`crate::pnp::refine_pose`]) and the sequence problems
//! ([`crate::refine`]), so that both stop, damp and accept alike.
//!
//! A problem says how to linearise, solve a damped step and apply it
//! ([`LeastSquares`]); [`minimize`] owns the iteration: Moré's scaling of the
//! damping, Nielsen's schedule for it ([`Damping`]), the gain-ratio test and
//! the stopping rules.

/// Settings of [`minimize`], as the callers' option structs give them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Settings {
    /// Most damped linear solves (accepted and rejected steps together).
    pub max_iterations: usize,
    /// Initial damping relative to the normal matrix's diagonal.
    pub initial_damping: f64,
    /// Passed to [`LeastSquares::is_small`]: a step below it ends the run.
    pub step_tolerance: f64,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub cost_tolerance: f64,
}

/// A least-squares problem `min Σ ρ(r)` as the driver sees it: linearised
/// into normal equations `A h = −g` at an estimate, solved with the diagonal
/// damping `A + λ diag(d)`, and stepped.
///
/// The unknowns are numbered by the problem; `d` and
/// [`LeastSquares::diagonal`] use that numbering.
pub(crate) trait LeastSquares {
    /// An estimate of the unknowns.
    type Params;
    /// The (IRLS-weighted) normal equations and the cost at one estimate.
    type Normal;
    /// A step of all unknowns.
    type Step;

    /// The normal equations at `x`; `None` when they cannot be formed (a
    /// point behind the camera, a non-finite cost), which ends the run.
    fn linearize(&self, x: &Self::Params) -> Option<Self::Normal>;

    /// The cost at the estimate `normal` was formed at.
    fn normal_cost(&self, normal: &Self::Normal) -> f64;

    /// The cost at a trial estimate; `None` rejects the step.
    fn trial_cost(&self, x: &Self::Params) -> Option<f64>;

    /// The normal matrix's diagonal, one entry per unknown, in a buffer of
    /// the problem's choosing: an array keeps a small fixed-size problem off
    /// the heap, which per-frame PnP, run thousands of times, notices.
    type Diagonal: Clone + AsRef<[f64]> + AsMut<[f64]>;

    /// The diagonal of the normal matrix.
    fn diagonal(&self, normal: &Self::Normal) -> Self::Diagonal;

    /// Solves `(A + λ diag(d)) h = −g`; `None` when the damped matrix is not
    /// positive definite (the step is then rejected and the damping raised).
    fn solve(&self, normal: &Self::Normal, lambda: f64, d: &[f64]) -> Option<Self::Step>;

    /// The decrease of the quadratic model that `h`, the solution of
    /// [`Self::solve`] with the same `lambda` and `d`, predicts:
    /// `λ hᵀ diag(d) h − gᵀh`. The problem's to compute, as only it knows the
    /// layout of `h` and `g`.
    fn predicted_decrease(
        &self,
        normal: &Self::Normal,
        h: &Self::Step,
        lambda: f64,
        d: &[f64],
    ) -> f64;

    /// `x` moved by `h`.
    fn apply(&self, x: &Self::Params, h: &Self::Step) -> Self::Params;

    /// `x` moved by `alpha · h`, to extrapolate a step that did better than
    /// its model predicted (see [`minimize`]); `None`, the default, where the
    /// problem does not extrapolate.
    fn apply_scaled(
        &self,
        _x: &Self::Params,
        _h: &Self::Step,
        _alpha: f64,
    ) -> Option<Self::Params> {
        None
    }

    /// Whether `h` is below `tol` in every unknown (in the problem's own
    /// relative or absolute sense): the estimate has stopped moving.
    fn is_small(&self, x: &Self::Params, h: &Self::Step, tol: f64) -> bool;
}

/// Where [`minimize`] stopped.
pub(crate) struct Minimum<P: LeastSquares> {
    /// The last accepted estimate.
    pub params: P::Params,
    /// Its normal equations (undamped), for the uncertainties.
    pub normal: P::Normal,
    /// Damped linear solves performed.
    pub iterations: usize,
    /// Whether a stopping rule (zero cost, a small step or a small cost
    /// change) was met, rather than the iteration limit or a failure.
    pub converged: bool,
}

/// Levenberg–Marquardt from `x`, whose normal equations are `normal`.
///
/// Each iteration damps the normal matrix by `λ diag(d)`, with `d` the running
/// maximum of its diagonal (Moré's scaling, which makes the damping invariant
/// to the units of each unknown) floored at 1e-12 of its largest entry, and
/// accepts the step when the actual decrease of the cost is a positive
/// fraction of the predicted one; λ then follows [`Damping`]. An accepted
/// step that lowered the cost by more than predicted is lengthened while
/// that lowers it further ([`extrapolate`], for problems that give
/// [`LeastSquares::apply_scaled`]). The run stops at zero cost, at an
/// accepted step that is small or lowers the cost by less than
/// `cost_tolerance`, at a rejected step that is small (the minimum, to
/// rounding), when λ overflows, when the normal equations at an accepted
/// estimate cannot be formed, or after `max_iterations` solves.
#[inline]
pub(crate) fn minimize<P: LeastSquares>(
    problem: &P,
    mut x: P::Params,
    mut normal: P::Normal,
    settings: &Settings,
) -> Minimum<P> {
    let mut scale = problem.diagonal(&normal);
    let mut d = scale.clone();
    let mut damping = Damping::new(settings.initial_damping);
    let mut converged = false;
    let mut iterations = 0;

    while iterations < settings.max_iterations {
        let cost = problem.normal_cost(&normal);
        if cost == 0.0 {
            converged = true;
            break;
        }
        iterations += 1;
        let diagonal = problem.diagonal(&normal);
        for (s, a) in scale.as_mut().iter_mut().zip(diagonal.as_ref()) {
            *s = s.max(*a);
        }
        // Directions nothing constrains (a frame with no data and zero
        // smoothness weights) get a tiny diagonal so that the damped system
        // stays definite; their gradient is zero, so they do not move.
        let largest = scale
            .as_ref()
            .iter()
            .fold(f64::MIN_POSITIVE, |a, &b| a.max(b));
        let floor = 1e-12 * largest;
        for (di, s) in d.as_mut().iter_mut().zip(scale.as_ref()) {
            *di = s.max(floor);
        }
        let lambda = damping.lambda;
        let Some(h) = problem.solve(&normal, lambda, d.as_ref()) else {
            if !damping.reject() {
                break;
            }
            continue;
        };
        let small_step = problem.is_small(&x, &h, settings.step_tolerance);
        let predicted = problem.predicted_decrease(&normal, &h, lambda, d.as_ref());
        let mut trial = problem.apply(&x, &h);
        let trial_cost = problem.trial_cost(&trial);
        let gain = match trial_cost {
            Some(c) if predicted > 0.0 => (cost - c) / predicted,
            _ => -1.0,
        };
        if let (true, Some(c)) = (gain > 1.0, trial_cost) {
            trial = extrapolate(problem, &x, &h, trial, c);
        }
        if gain > 0.0 {
            let Some(next) = problem.linearize(&trial) else {
                break;
            };
            x = trial;
            normal = next;
            damping.accept(gain);
            if small_step || cost - problem.normal_cost(&normal) <= settings.cost_tolerance * cost {
                converged = true;
                break;
            }
        } else {
            // A tiny step that does not help: we sit at the minimum to rounding.
            if small_step {
                converged = true;
                break;
            }
            if !damping.reject() {
                break;
            }
        }
    }
    Minimum {
        params: x,
        normal,
        iterations,
        converged,
    }
}

/// Longest extrapolated step, as a multiple of the solved one.
const MAX_EXTRAPOLATION: f64 = 16.0;

/// The best of `trial` (`x` moved by `h`, at cost `cost`) and `x` moved by
/// 2h, 4h, … up to [`MAX_EXTRAPOLATION`] while the cost keeps falling.
///
/// A gain above 1 means the quadratic model overstated the curvature along
/// `h`. Under a robust loss it does so step after step: the reweighted
/// squares majorise the loss, so plain steps fall short by about the same
/// fraction each time and converge only linearly (docs/measurements.md,
/// "Extrapolated steps"). A cost evaluation is far cheaper than a linear
/// solve, and a longer step is kept only where it lowers the cost.
fn extrapolate<P: LeastSquares>(
    problem: &P,
    x: &P::Params,
    h: &P::Step,
    trial: P::Params,
    cost: f64,
) -> P::Params {
    let (mut best, mut best_cost) = (trial, cost);
    let mut alpha = 2.0;
    while alpha <= MAX_EXTRAPOLATION {
        let Some(longer) = problem.apply_scaled(x, h, alpha) else {
            break;
        };
        match problem.trial_cost(&longer) {
            Some(c) if c < best_cost => (best, best_cost) = (longer, c),
            _ => break,
        }
        alpha *= 2.0;
    }
    best
}

/// Nielsen's damping schedule: the damping factor λ and its growth rate ν.
/// A good step relaxes λ by as much as the model was right; repeated bad
/// steps raise it ever faster, so a poor start escapes in few solves.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Damping {
    /// Current damping, relative to the normal matrix's diagonal.
    lambda: f64,
    nu: f64,
}

impl Damping {
    /// Starts at `lambda`.
    fn new(lambda: f64) -> Self {
        Damping { lambda, nu: 2.0 }
    }

    /// After an accepted step with gain ratio `gain` (actual over predicted
    /// decrease): relax the damping the more the model was right.
    fn accept(&mut self, gain: f64) {
        self.lambda *= (1.0 - (2.0 * gain - 1.0).powi(3)).max(1.0 / 3.0);
        self.nu = 2.0;
    }

    /// After a rejected step: damp harder, faster each time. `false` once λ
    /// is no longer finite (give up).
    fn reject(&mut self) -> bool {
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

    /// `min (x − 5)²` whose normal "matrix" overstates the curvature by
    /// `overstate`, as reweighted squares do under a robust loss: each plain
    /// step covers only `1 / overstate` of the way.
    struct Overstated {
        overstate: f64,
        extrapolates: bool,
    }

    impl LeastSquares for Overstated {
        type Params = f64;
        /// (x, its cost)
        type Normal = (f64, f64);
        type Step = f64;
        type Diagonal = [f64; 1];

        fn linearize(&self, x: &f64) -> Option<(f64, f64)> {
            Some((*x, (x - 5.0).powi(2)))
        }
        fn normal_cost(&self, n: &(f64, f64)) -> f64 {
            n.1
        }
        fn trial_cost(&self, x: &f64) -> Option<f64> {
            Some((x - 5.0).powi(2))
        }
        fn diagonal(&self, _: &(f64, f64)) -> [f64; 1] {
            [self.overstate]
        }
        fn solve(&self, n: &(f64, f64), lambda: f64, d: &[f64]) -> Option<f64> {
            Some(-(n.0 - 5.0) / (self.overstate + lambda * d[0]))
        }
        fn predicted_decrease(&self, n: &(f64, f64), h: &f64, lambda: f64, d: &[f64]) -> f64 {
            lambda * d[0] * h * h - (n.0 - 5.0) * h
        }
        fn apply(&self, x: &f64, h: &f64) -> f64 {
            x + h
        }
        fn apply_scaled(&self, x: &f64, h: &f64, alpha: f64) -> Option<f64> {
            self.extrapolates.then(|| x + alpha * h)
        }
        fn is_small(&self, _: &f64, h: &f64, tol: f64) -> bool {
            h.abs() <= tol
        }
    }

    #[test]
    fn steps_that_beat_their_model_are_extrapolated() {
        let settings = Settings {
            max_iterations: 1000,
            initial_damping: 1e-3,
            step_tolerance: 1e-12,
            cost_tolerance: 1e-10,
        };
        let run = |overstate, extrapolates| {
            let p = Overstated {
                overstate,
                extrapolates,
            };
            let start = p.linearize(&-3.0).unwrap();
            minimize(&p, -3.0, start, &settings)
        };
        for overstate in [3.0, 4.0, 9.0] {
            let plain = run(overstate, false);
            let longer = run(overstate, true);
            assert!(plain.converged && longer.converged, "{overstate}");
            assert!(
                (plain.params - 5.0).abs() < 1e-3,
                "{overstate}: {}",
                plain.params
            );
            assert!(
                (longer.params - 5.0).abs() < 1e-3,
                "{overstate}: {}",
                longer.params
            );
            // The plain steps converge linearly, the extrapolated ones in
            // far fewer solves.
            assert!(
                2 * longer.iterations <= plain.iterations,
                "{overstate}: {} against {}",
                longer.iterations,
                plain.iterations
            );
        }
        // A model that is right gains 1 (to rounding), and a doubled step
        // overshoots: the run is the plain one.
        let (plain, longer) = (run(1.0, false), run(1.0, true));
        assert!(longer.converged);
        assert_eq!(longer.params.to_bits(), plain.params.to_bits());
        assert_eq!(longer.iterations, plain.iterations);
    }
}
