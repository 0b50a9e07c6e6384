//! The sequence least-squares problem shared by the smoothing and the bundle
//! adjustment, in the form the Levenberg–Marquardt driver [`crate::lm`] solves.
//!
//! Unknowns: a left perturbation `(w, dt)` of every free frame's reference pose
//! (block-banded part) and the log depth scalars of the extra tracks (the
//! dense border). An observation of track `q` sees the reference-frame point
//! `Y = s_q a − b_q` (`s_0 = 1`, `b_0 = 0`), imaged at `π(R_n Y + t_n)`; with one
//! track and `a` the cube-frame point this is the smoothing problem.

use nalgebra::{DMatrix, DVector, Matrix2x6, Matrix3, Matrix6, Vector2, Vector3, Vector6};

use super::banded::{BandedCholesky, BlockBanded};
use super::{CostTerms, DepthTerm, SmoothOptions};
use crate::camera::Intrinsics;
use crate::error::SolveError;
use crate::lm::{self, LeastSquares};
use crate::math;
use crate::pnp::{in_front, largest_sigma, project_with_jacobian, Correspondence};
use crate::pose::{rotation_accel_from_steps, rotation_step, so3_log, Pose};

/// One usable 2D–3D correspondence, its point already in the track's form `a`.
#[derive(Debug, Clone, Copy)]
struct Obs {
    frame: usize,
    track: usize,
    point: Vector3<f64>,
    image: Vector2<f64>,
    weight: f64,
}

/// Current estimate: reference poses of all frames and `ln s_q` for q ≥ 1.
#[derive(Debug, Clone)]
pub(crate) struct State {
    pub poses: Vec<Pose>,
    pub log_scales: Vec<f64>,
}

/// What [`Problem::run`] returns.
#[derive(Debug, Clone)]
pub(crate) struct Outcome {
    pub state: State,
    pub iterations: usize,
    pub converged: bool,
    pub initial: CostTerms,
    pub last: CostTerms,
    pub sigma_px: f64,
    /// Per frame, largest 1-sigma, degrees; 0 for a fixed frame.
    pub rot_std_deg: Vec<f64>,
    /// Per frame, largest 1-sigma, scene units; 0 for a fixed frame.
    pub trans_std: Vec<f64>,
    /// Per extra track, 1-sigma of `ln s_q`.
    pub log_scale_std: Vec<f64>,
}

pub(crate) struct Problem<'a> {
    k: &'a Intrinsics,
    opts: SmoothOptions,
    n_frames: usize,
    n_tracks: usize,
    /// First free frame (1 when the first frame is held fixed).
    first: usize,
    obs: Vec<Obs>,
    /// Observations of frame n are `obs[frame_start[n]..frame_start[n + 1]]`.
    frame_start: Vec<usize>,
    offsets: Vec<Vector3<f64>>,
    /// Soft priors on the reference track's depth `t_n.z` (see [`DepthTerm`]).
    depth: Vec<DepthTerm>,
    /// Factor on the rotation acceleration term centred on frame n (1 where
    /// absent).
    rot_accel_scale: Vec<f64>,
}

/// Linearisation at one state: `A = Σ JᵀWJ`, `g = Σ JᵀWr` in the block layout.
pub(crate) struct Linear {
    cost: CostTerms,
    /// `Σ weight ρ' e²`, px², for the noise estimate.
    weighted_sq: f64,
    a: BlockBanded,
    g: Vec<Vector6<f64>>,
    /// `border[j][i]`: coupling of free frame i with scale j.
    border: Vec<Vec<Vector6<f64>>>,
    /// Diagonal of the scale block (each residual sees at most one scale).
    s: Vec<f64>,
    gs: Vec<f64>,
}

/// A step of all unknowns.
pub(crate) struct Step {
    x: Vec<Vector6<f64>>,
    s: Vec<f64>,
}

impl Step {
    fn dot(&self, x: &[Vector6<f64>], s: &[f64]) -> f64 {
        self.x.iter().zip(x).map(|(a, b)| a.dot(b)).sum::<f64>()
            + self.s.iter().zip(s).map(|(a, b)| a * b).sum::<f64>()
    }
}

impl<'a> Problem<'a> {
    pub fn new(k: &'a Intrinsics, opts: SmoothOptions, n_frames: usize, n_tracks: usize) -> Self {
        Problem {
            k,
            opts,
            n_frames,
            n_tracks,
            first: usize::from(opts.fix_first),
            obs: Vec::new(),
            frame_start: Vec::new(),
            offsets: vec![Vector3::zeros(); n_tracks],
            depth: Vec::new(),
            rot_accel_scale: Vec::new(),
        }
    }

    /// Multiplies the rotation acceleration term centred on frame n by
    /// `scale[n]` (frames past the slice's end, and unusable factors, keep 1).
    pub fn set_rot_accel_scale(&mut self, scale: &[f64]) {
        self.rot_accel_scale = scale
            .iter()
            .map(|&s| if s.is_finite() && s >= 0.0 { s } else { 1.0 })
            .collect();
    }

    /// The factor on the rotation acceleration term centred on frame `n`.
    fn rot_accel_factor(&self, n: usize) -> f64 {
        self.rot_accel_scale.get(n).copied().unwrap_or(1.0)
    }

    /// Adds the depth priors `terms` on the reference poses' `t.z`; terms of
    /// frames outside the track or with a weight that is not positive are
    /// skipped.
    pub fn set_depth(&mut self, terms: &[DepthTerm]) {
        self.depth = terms
            .iter()
            .filter(|d| d.frame < self.n_frames && d.is_usable())
            .copied()
            .collect();
    }

    /// Adds a usable correspondence of `track` in `frame`, its point given in
    /// the track's form `a` (see the module documentation).
    pub fn push(&mut self, frame: usize, track: usize, point: Vector3<f64>, c: &Correspondence) {
        self.obs.push(Obs {
            frame,
            track,
            point,
            image: c.image,
            weight: c.weight,
        });
    }

    /// Sets `b_q` of track `track`.
    pub fn set_offset(&mut self, track: usize, b: Vector3<f64>) {
        self.offsets[track] = b;
    }

    /// Groups the observations by frame; call after the last [`Self::push`].
    pub fn finish(&mut self) {
        self.obs.sort_by_key(|o| o.frame);
        self.frame_start = vec![0; self.n_frames + 1];
        for o in &self.obs {
            self.frame_start[o.frame + 1] += 1;
        }
        for n in 0..self.n_frames {
            self.frame_start[n + 1] += self.frame_start[n];
        }
    }

    fn free(&self) -> usize {
        self.n_frames - self.first
    }

    fn n_border(&self) -> usize {
        self.n_tracks - 1
    }

    fn frame_obs(&self, n: usize) -> &[Obs] {
        &self.obs[self.frame_start[n]..self.frame_start[n + 1]]
    }

    /// The observation's point in the reference cube frame, and `s_q a` (the
    /// derivative of that point with respect to `ln s_q`).
    #[inline]
    fn reference_point(&self, o: &Obs, state: &State) -> (Vector3<f64>, Vector3<f64>) {
        if o.track == 0 {
            (o.point, Vector3::zeros())
        } else {
            let sa = o.point * math::exp(state.log_scales[o.track - 1]);
            (sa - self.offsets[o.track], sa)
        }
    }

    /// Bandwidth (in frames) of the normal matrix: how far apart the
    /// smoothness terms couple frames.
    fn bandwidth(&self) -> usize {
        if self.opts.has_accel() {
            2
        } else {
            1
        }
    }

    /// The smoothness parts of the cost (the reprojection part left 0).
    fn smoothness_cost(&self, poses: &[Pose]) -> CostTerms {
        let o = &self.opts;
        let mut c = CostTerms::default();
        for w in poses.windows(2) {
            c.translation += o.w_t * (w[1].t - w[0].t).norm_squared();
            c.rotation += o.w_r * so3_log(&(w[1].r * w[0].r.transpose())).norm_squared();
        }
        if o.has_accel() {
            let (loss_t, loss_r) = o.accel_losses();
            let mut phi_prev: Option<Vector3<f64>> = None;
            for (n, w) in poses.windows(2).enumerate() {
                let phi = so3_log(&(w[1].r * w[0].r.transpose()));
                if let Some(prev) = phi_prev {
                    c.accel_rotation += o.w_ar
                        * self.rot_accel_factor(n)
                        * loss_r.eval((phi - prev).norm_squared()).0;
                }
                phi_prev = Some(phi);
            }
            for w in poses.windows(3) {
                let a = w[2].t - w[1].t * 2.0 + w[0].t;
                c.accel_translation += o.w_at * loss_t.eval(a.norm_squared()).0;
            }
        }
        c
    }

    /// The depth priors' part of the cost.
    fn depth_cost(&self, poses: &[Pose]) -> f64 {
        self.depth
            .iter()
            .map(|d| d.weight * d.loss().eval((poses[d.frame].t.z - d.target).powi(2)).0)
            .sum()
    }

    /// Adds one smoothness residual `r` (3-vector) with weight `w` to the
    /// normal equations: `parts` are `(frame, offset, J)` with `J` its 3×3
    /// Jacobian with respect to that frame's rotation (offset 0) or
    /// translation (offset 3) perturbation. Fixed frames are skipped.
    fn add_prior(&self, lin: &mut Linear, w: f64, r: &Vector3<f64>, parts: &[Part]) {
        for &(fp, op, ref jp) in parts {
            let Some(ip) = fp.checked_sub(self.first) else {
                continue;
            };
            add_v3(&mut lin.g[ip], op, &(jp.transpose() * r * w));
            // Only blocks on or below the diagonal are stored; within a
            // diagonal block every ordered pair lands, so it stays symmetric.
            for &(fq, oq, ref jq) in parts {
                match fq.checked_sub(self.first) {
                    Some(iq) if iq <= ip => {
                        add3(lin.a.lower_mut(ip, iq), op, oq, &(jp.transpose() * jq * w));
                    }
                    _ => {}
                }
            }
        }
    }

    /// Cost at `state`; `None` when a point is at or behind the camera.
    fn cost(&self, state: &State) -> Option<CostTerms> {
        let mut reproj = 0.0;
        for n in 0..self.n_frames {
            let pose = &state.poses[n];
            for o in self.frame_obs(n) {
                let p = pose.apply(&self.reference_point(o, state).0);
                if !in_front(p.z) {
                    return None;
                }
                let e2 = (self.k.project(&p) - o.image).norm_squared();
                reproj += o.weight * self.opts.loss.eval(e2).0;
            }
        }
        let c = CostTerms {
            reprojection: reproj,
            depth: self.depth_cost(&state.poses),
            ..self.smoothness_cost(&state.poses)
        };
        c.total().is_finite().then_some(c)
    }

    /// Errors unless every observation is in front of the camera at `state`.
    pub fn check_start(&self, state: &State) -> Result<(), SolveError> {
        for n in 0..self.n_frames {
            for o in self.frame_obs(n) {
                let p = state.poses[n].apply(&self.reference_point(o, state).0);
                if !(in_front(p.z) && self.k.project(&p).iter().all(|v| v.is_finite())) {
                    return Err(SolveError::InvalidInput(format!(
                        "frame {n}: a correspondence of track {} is at or behind the camera \
                         at its initial pose",
                        o.track
                    )));
                }
            }
        }
        Ok(())
    }

    /// Reprojection residual (px) of one observation at `pose` (its frame's
    /// reference pose), with its Jacobians with respect to a left perturbation
    /// of that pose (2×6) and to `ln s_q` (zero for the reference track).
    #[inline]
    fn residual(
        &self,
        o: &Obs,
        pose: &Pose,
        state: &State,
    ) -> Option<(Vector2<f64>, Matrix2x6<f64>, Vector2<f64>)> {
        let (y, sa) = self.reference_point(o, state);
        let (uv, j) = project_with_jacobian(pose, &y, self.k)?;
        // d(u, v)/d ln s = dπ/dP · R_n (s a); dπ/dP is the dt block.
        let js = if o.track > 0 {
            j.fixed_view::<2, 3>(0, 3) * (pose.r * sa)
        } else {
            Vector2::zeros()
        };
        Some((uv - o.image, j, js))
    }

    /// Solves the damped system `(A + λ diag(d)) h = −g` with the border
    /// eliminated by its Schur complement; `dx` holds `d` of the frames, `ds`
    /// of the scales.
    fn solve_damped(
        &self,
        lin: &Linear,
        lambda: f64,
        dx: &[Vector6<f64>],
        ds: &[f64],
    ) -> Option<Step> {
        let mut a = lin.a.clone();
        for (blk, d) in a.diag_mut().iter_mut().zip(dx) {
            for r in 0..6 {
                blk[(r, r)] += lambda * d[r];
            }
        }
        let chol = a.factor()?;
        let mut y: Vec<Vector6<f64>> = lin.g.iter().map(|g| -g).collect();
        chol.solve_in_place(&mut y);
        let nb = self.n_border();
        if nb == 0 {
            return Some(Step {
                x: y,
                s: Vec::new(),
            });
        }
        let (x_cols, reduced) = Self::schur(&chol, lin, |j| lin.s[j] + lambda * ds[j]);
        let rhs = DVector::from_fn(nb, |j, _| {
            -lin.gs[j]
                - lin.border[j]
                    .iter()
                    .zip(&y)
                    .map(|(c, v)| c.dot(v))
                    .sum::<f64>()
        });
        let hs = reduced.cholesky()?.solve(&rhs);
        for (j, col) in x_cols.iter().enumerate() {
            for (yi, xi) in y.iter_mut().zip(col) {
                *yi -= xi * hs[j];
            }
        }
        let s: Vec<f64> = hs.iter().copied().collect();
        s.iter().all(|v| v.is_finite()).then_some(Step { x: y, s })
    }

    /// `X = A⁻¹ C` (one column of blocks per scale) and the Schur complement
    /// `S − Cᵀ X` with diagonal `s_diag(j)`.
    fn schur(
        chol: &BandedCholesky,
        lin: &Linear,
        s_diag: impl Fn(usize) -> f64,
    ) -> (Vec<Vec<Vector6<f64>>>, DMatrix<f64>) {
        let nb = lin.border.len();
        let x_cols: Vec<Vec<Vector6<f64>>> = lin
            .border
            .iter()
            .map(|c| {
                let mut x = c.clone();
                chol.solve_in_place(&mut x);
                x
            })
            .collect();
        let reduced = DMatrix::from_fn(nb, nb, |i, j| {
            let cx: f64 = lin.border[i]
                .iter()
                .zip(&x_cols[j])
                .map(|(c, x)| c.dot(x))
                .sum();
            if i == j {
                s_diag(i) - cx
            } else {
                -cx
            }
        });
        (x_cols, (&reduced + reduced.transpose()) * 0.5)
    }

    /// Levenberg–Marquardt from `state`, which [`Self::check_start`] accepted.
    pub fn run(&self, state: State) -> Outcome {
        let Some(lin) = self.linearize(&state) else {
            // check_start rules this out; report the start unchanged.
            return self.outcome(state, None, 0, false, CostTerms::default());
        };
        let initial = lin.cost;
        if self.free() == 0 && self.n_border() == 0 {
            return self.outcome(state, Some(&lin), 0, true, initial);
        }
        let o = &self.opts;
        let settings = lm::Settings {
            max_iterations: o.max_iterations,
            initial_damping: o.initial_damping,
            step_tolerance: o.step_tolerance,
            cost_tolerance: o.cost_tolerance,
        };
        let min = lm::minimize(self, state, lin, &settings);
        self.outcome(
            min.params,
            Some(&min.normal),
            min.iterations,
            min.converged,
            initial,
        )
    }

    /// The damping diagonal `d` (in the unknowns' order: 6 per free frame,
    /// then the scales) as the frames' 6-vectors and the scales' slice.
    fn split_diagonal<'d>(&self, d: &'d [f64]) -> (Vec<Vector6<f64>>, &'d [f64]) {
        let (x, s) = d.split_at(6 * self.free());
        (
            x.chunks_exact(6).map(Vector6::from_column_slice).collect(),
            s,
        )
    }

    /// `state` moved by `alpha · h` (`alpha` = 1 is the step itself, to the bit).
    fn moved(&self, state: &State, h: &Step, alpha: f64) -> State {
        let mut poses = state.poses.clone();
        for (p, d) in poses[self.first..].iter_mut().zip(&h.x) {
            let d = d * alpha;
            *p = p.perturbed(
                &d.fixed_rows::<3>(0).into_owned(),
                &d.fixed_rows::<3>(3).into_owned(),
            );
        }
        let log_scales = state
            .log_scales
            .iter()
            .zip(&h.s)
            .map(|(a, b)| a + alpha * b)
            .collect();
        State { poses, log_scales }
    }

    /// Packs the result, with uncertainties from the undamped normal matrix at
    /// the final state: covariance `σ² (JᵀWJ)⁻¹`, the pose blocks of which are
    /// `(A⁻¹)_ii + X_i (S − CᵀX)⁻¹ X_iᵀ` with the border.
    fn outcome(
        &self,
        state: State,
        lin: Option<&Linear>,
        iterations: usize,
        converged: bool,
        initial: CostTerms,
    ) -> Outcome {
        let n = self.n_frames;
        let nb = self.n_border();
        let mut out = Outcome {
            iterations,
            converged,
            initial,
            last: lin.map_or(initial, |l| l.cost),
            sigma_px: f64::NAN,
            rot_std_deg: vec![0.0; n],
            trans_std: vec![0.0; n],
            log_scale_std: vec![f64::INFINITY; nb],
            state,
        };
        for i in self.first..n {
            out.rot_std_deg[i] = f64::INFINITY;
            out.trans_std[i] = f64::INFINITY;
        }
        let Some(lin) = lin else { return out };

        // Fitted parameters: 6 per free frame that has data, plus the scales;
        // frames without data are pinned by the smoothness terms alone.
        let with_data = (self.first..n)
            .filter(|&f| !self.frame_obs(f).is_empty())
            .count();
        let dof = 2 * self.obs.len() as i64 - 6 * with_data as i64 - nb as i64;
        let sigma_fit = if dof > 0 {
            (lin.weighted_sq / dof as f64).sqrt()
        } else {
            0.0
        };
        let sigma = sigma_fit.max(self.opts.min_pixel_sigma);
        out.sigma_px = sigma;
        if self.free() == 0 {
            if nb > 0 {
                // Only scales are free: S is diagonal.
                for j in 0..nb {
                    out.log_scale_std[j] = sigma / lin.s[j].sqrt();
                }
            }
            return out;
        }
        let Some(chol) = lin.a.factor() else {
            return out;
        };
        let mut blocks = chol.inverse_diagonal_blocks();
        if nb > 0 {
            let (x_cols, reduced) = Self::schur(&chol, lin, |j| lin.s[j]);
            let Some(rinv) = reduced.cholesky().map(|c| c.inverse()) else {
                return out;
            };
            for (i, blk) in blocks.iter_mut().enumerate() {
                let xi = DMatrix::from_fn(6, nb, |r, j| x_cols[j][i][r]);
                let extra = &xi * &rinv * xi.transpose();
                *blk += Matrix6::from_fn(|r, c| extra[(r, c)]);
            }
            for j in 0..nb {
                out.log_scale_std[j] = sigma * rinv[(j, j)].max(0.0).sqrt();
            }
        }
        for (i, blk) in blocks.iter().enumerate() {
            let cov = blk * (sigma * sigma);
            out.rot_std_deg[self.first + i] =
                largest_sigma(cov.fixed_view::<3, 3>(0, 0).into_owned()).to_degrees();
            out.trans_std[self.first + i] =
                largest_sigma(cov.fixed_view::<3, 3>(3, 3).into_owned());
        }
        out
    }
}

/// The unknowns, in the order of [`LeastSquares::diagonal`] and the damping:
/// 6 per free frame (rotation, then translation), then the log scales.
impl LeastSquares for Problem<'_> {
    type Params = State;
    type Normal = Linear;
    type Step = Step;
    type Diagonal = Vec<f64>;

    fn linearize(&self, state: &State) -> Option<Linear> {
        let m = self.free();
        let nb = self.n_border();
        let mut lin = Linear {
            cost: CostTerms::default(),
            weighted_sq: 0.0,
            a: BlockBanded::zeros(m, self.bandwidth()),
            g: vec![Vector6::zeros(); m],
            border: vec![vec![Vector6::zeros(); m]; nb],
            s: vec![0.0; nb],
            gs: vec![0.0; nb],
        };
        let loss = self.opts.loss;
        for n in 0..self.n_frames {
            let pose = &state.poses[n];
            let free = n.checked_sub(self.first);
            let mut a_n = Matrix6::zeros();
            let mut g_n = Vector6::zeros();
            for o in self.frame_obs(n) {
                let (r, j, js) = self.residual(o, pose, state)?;
                let e2 = r.norm_squared();
                let (rho, w_irls) = loss.eval(e2);
                let w = o.weight * w_irls;
                lin.cost.reprojection += o.weight * rho;
                lin.weighted_sq += w * e2;
                let jw = j.transpose() * w;
                if free.is_some() {
                    a_n += jw * j;
                    g_n += jw * r;
                }
                if o.track > 0 {
                    let q = o.track - 1;
                    lin.s[q] += w * js.norm_squared();
                    lin.gs[q] += w * js.dot(&r);
                    if let Some(i) = free {
                        lin.border[q][i] += jw * js;
                    }
                }
            }
            if let Some(i) = free {
                lin.a.diag_mut()[i] += a_n;
                lin.g[i] += g_n;
            }
        }
        let o = &self.opts;
        let eye = Matrix3::identity();
        // Each inter-frame rotation and its Jacobians, shared by the velocity
        // and the acceleration terms.
        let steps: Vec<_> = state
            .poses
            .windows(2)
            .map(|w| rotation_step(&w[0].r, &w[1].r))
            .collect();
        for (n, (w, (phi, j0, j1))) in state.poses.windows(2).zip(&steps).enumerate() {
            let dt = w[1].t - w[0].t;
            lin.cost.translation += o.w_t * dt.norm_squared();
            lin.cost.rotation += o.w_r * phi.norm_squared();
            if o.w_t > 0.0 {
                self.add_prior(&mut lin, o.w_t, &dt, &[(n, 3, -eye), (n + 1, 3, eye)]);
            }
            if o.w_r > 0.0 {
                self.add_prior(&mut lin, o.w_r, phi, &[(n, 0, *j0), (n + 1, 0, *j1)]);
            }
        }
        if o.has_accel() {
            let (loss_t, loss_r) = o.accel_losses();
            for (i, w) in state.poses.windows(3).enumerate() {
                // The middle frame.
                let n = i + 1;
                let a = w[2].t - w[1].t * 2.0 + w[0].t;
                let (rho, w_irls) = loss_t.eval(a.norm_squared());
                lin.cost.accel_translation += o.w_at * rho;
                if o.w_at > 0.0 {
                    let parts = [(n - 1, 3, eye), (n, 3, eye * -2.0), (n + 1, 3, eye)];
                    self.add_prior(&mut lin, o.w_at * w_irls, &a, &parts);
                }
                let (b, [j0, j1, j2]) = rotation_accel_from_steps(&steps[i], &steps[n]);
                let (rho, w_irls) = loss_r.eval(b.norm_squared());
                let w_ar = o.w_ar * self.rot_accel_factor(n);
                lin.cost.accel_rotation += w_ar * rho;
                if w_ar > 0.0 {
                    let parts = [(n - 1, 0, j0), (n, 0, j1), (n + 1, 0, j2)];
                    self.add_prior(&mut lin, w_ar * w_irls, &b, &parts);
                }
            }
        }
        for d in &self.depth {
            // r = t.z − target; a left perturbation moves t by dt alone, so
            // the Jacobian is the unit vector of dt's z.
            let r = state.poses[d.frame].t.z - d.target;
            let (rho, w_irls) = d.loss().eval(r * r);
            lin.cost.depth += d.weight * rho;
            if let Some(i) = d.frame.checked_sub(self.first) {
                let w = d.weight * w_irls;
                lin.g[i][5] += w * r;
                lin.a.diag_mut()[i][(5, 5)] += w;
            }
        }
        lin.cost.total().is_finite().then_some(lin)
    }

    fn normal_cost(&self, lin: &Linear) -> f64 {
        lin.cost.total()
    }

    fn trial_cost(&self, state: &State) -> Option<f64> {
        self.cost(state).map(|c| c.total())
    }

    fn diagonal(&self, lin: &Linear) -> Vec<f64> {
        lin.a
            .diag()
            .iter()
            .flat_map(|b| (0..6).map(move |r| b[(r, r)]))
            .chain(lin.s.iter().copied())
            .collect()
    }

    fn solve(&self, lin: &Linear, lambda: f64, d: &[f64]) -> Option<Step> {
        let (dx, ds) = self.split_diagonal(d);
        self.solve_damped(lin, lambda, &dx, ds)
    }

    fn predicted_decrease(&self, lin: &Linear, h: &Step, lambda: f64, d: &[f64]) -> f64 {
        // The decrease of the model |r + J h|²: λ hᵀDh − gᵀh.
        let (d_x, d_s) = self.split_diagonal(d);
        let dh_x: Vec<Vector6<f64>> =
            h.x.iter()
                .zip(&d_x)
                .map(|(a, d)| d.component_mul(a) * lambda)
                .collect();
        let dh_s: Vec<f64> = h.s.iter().zip(d_s).map(|(a, d)| a * d * lambda).collect();
        h.dot(&dh_x, &dh_s) - h.dot(&lin.g, &lin.gs)
    }

    fn apply(&self, state: &State, h: &Step) -> State {
        self.moved(state, h, 1.0)
    }

    fn apply_scaled(&self, state: &State, h: &Step, alpha: f64) -> Option<State> {
        Some(self.moved(state, h, alpha))
    }

    fn is_small(&self, state: &State, h: &Step, tol: f64) -> bool {
        h.x.iter().zip(&state.poses[self.first..]).all(|(d, p)| {
            d.fixed_rows::<3>(0).norm() <= tol
                && d.fixed_rows::<3>(3).norm() <= tol * (p.t.norm() + tol)
        }) && h.s.iter().all(|v| v.abs() <= tol)
    }
}

/// One frame's share of a smoothness residual: frame, offset of the 3×3
/// Jacobian's columns in the frame's 6-vector (0 rotation, 3 translation), and
/// the Jacobian.
type Part = (usize, usize, Matrix3<f64>);

#[inline]
fn add3(m: &mut Matrix6<f64>, r: usize, c: usize, v: &Matrix3<f64>) {
    let mut view = m.fixed_view_mut::<3, 3>(r, c);
    view += v;
}

#[inline]
fn add_v3(g: &mut Vector6<f64>, r: usize, v: &Vector3<f64>) {
    let mut view = g.fixed_rows_mut::<3>(r);
    view += v;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pnp::RobustLoss;
    use crate::refine::synth::{rigid_body, setup, trajectory, Gauss};
    use crate::refine::AccelLoss;
    use proptest::prelude::*;
    use proptest::test_runner::RngSeed;

    /// A 3-track bundle problem over `n` frames, started from the truth moved
    /// by `jitter` (radians / scene units) and log scales `ls`.
    fn problem_and_state<'a>(
        k: &'a Intrinsics,
        n: usize,
        opts: SmoothOptions,
        seed: u64,
        jitter: f64,
        ls: [f64; 2],
    ) -> (Problem<'a>, State) {
        let data = rigid_body(
            &[(256.0, 256.0), (330.0, 210.0), (190.0, 300.0)],
            &[1.0, 1.3, 0.8],
            n,
            0.7,
            seed,
        );
        let mut p = Problem::new(k, opts, n, 3);
        let t11 = data[0].0[0];
        let r11t = t11.r.transpose();
        for (q, (truth, corr)) in data.iter().enumerate() {
            if q > 0 {
                p.set_offset(q, r11t * t11.t);
            }
            for (f, frame) in corr.iter().enumerate() {
                for c in frame {
                    let a = if q == 0 {
                        c.object
                    } else {
                        r11t * truth[0].apply(&c.object)
                    };
                    p.push(f, q, a, c);
                }
            }
        }
        p.finish();
        let mut rng = Gauss(seed ^ 0xabc);
        let poses = data[0]
            .0
            .iter()
            .map(|t| t.perturbed(&rng.vec3(jitter), &rng.vec3(jitter * 0.3)))
            .collect();
        (
            p,
            State {
                poses,
                log_scales: ls.to_vec(),
            },
        )
    }

    fn loss_of(i: u8) -> RobustLoss {
        match i % 3 {
            0 => RobustLoss::L2,
            1 => RobustLoss::Huber { scale_px: 0.8 },
            _ => RobustLoss::Cauchy { scale_px: 0.8 },
        }
    }

    /// Acceleration losses with scales below the jittered accelerations
    /// (a few mm and degrees), so that the robust branches are exercised.
    fn accel_loss_of(i: u8, scale: f64) -> AccelLoss {
        match i % 3 {
            0 => AccelLoss::L2,
            1 => AccelLoss::Huber { scale },
            _ => AccelLoss::Cauchy { scale },
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 24,
            rng_seed: RngSeed::Fixed(0xba_0001),
            ..ProptestConfig::default()
        })]

        /// Each observation's residual Jacobian (pose and log scale) against
        /// central differences.
        #[test]
        fn reprojection_jacobians_match_central_differences(
            seed in 0u64..1000, jitter in 0.0..0.05f64, l1 in -0.3..0.3f64, l2 in -0.3..0.3f64,
        ) {
            let (k, _) = setup();
            let (p, state) = problem_and_state(&k, 4, SmoothOptions::default(), seed, jitter, [l1, l2]);
            let h = 1e-6;
            for o in &p.obs {
                let pose = state.poses[o.frame];
                let (r, j, js) = p.residual(o, &pose, &state).unwrap();
                for c in 0..6 {
                    let mut d = Vector6::zeros();
                    d[c] = h;
                    let at = |d: Vector6<f64>| {
                        let q = pose.perturbed(
                            &d.fixed_rows::<3>(0).into_owned(),
                            &d.fixed_rows::<3>(3).into_owned(),
                        );
                        p.residual(o, &q, &state).unwrap().0
                    };
                    let num = (at(d) - at(-d)) / (2.0 * h);
                    let err = (num - j.column(c)).norm();
                    prop_assert!(err < 1e-4 * (1.0 + num.norm()), "col {c}: {num} vs {}", j.column(c));
                }
                if o.track > 0 {
                    let at = |e: f64| {
                        let mut s = state.clone();
                        s.log_scales[o.track - 1] += e;
                        p.residual(o, &pose, &s).unwrap().0
                    };
                    let num = (at(h) - at(-h)) / (2.0 * h);
                    prop_assert!((num - js).norm() < 1e-4 * (1.0 + num.norm()), "{num} vs {js}");
                } else {
                    prop_assert!(js == Vector2::zeros());
                }
                prop_assert!(r.iter().all(|v| v.is_finite()));
            }
        }

        /// The assembled gradient `g = JᵀWr` is half the gradient of the total
        /// cost (reprojection with any loss, all four smoothness terms with
        /// any acceleration loss, the border), whether or not the first frame
        /// is free.
        #[test]
        fn assembled_gradient_matches_cost_differences(
            seed in 0u64..1000, jitter in 0.0..0.05f64, l1 in -0.2..0.2f64, l2 in -0.2..0.2f64,
            loss in 0u8..3, accel in 0u8..9, fix_first in any::<bool>(),
        ) {
            let (k, _) = setup();
            let opts = SmoothOptions {
                loss: loss_of(loss),
                accel_loss_t: accel_loss_of(accel, 0.002),
                accel_loss_r: accel_loss_of(accel / 3, 0.5),
                fix_first,
                w_t: 3000.0,
                w_r: 400.0,
                ..SmoothOptions::default()
            };
            let (mut p, state) = problem_and_state(&k, 5, opts, seed, jitter, [l1, l2]);
            // Depth priors inside and beyond their Cauchy scale, on a fixed
            // frame too.
            let terms: Vec<DepthTerm> = [(0, 1.03), (1, 0.97), (3, 1.2)]
                .iter()
                .map(|&(frame, f)| DepthTerm {
                    frame,
                    target: state.poses[frame].t.z * f,
                    weight: 2e4,
                    loss_scale: 0.05,
                })
                .collect();
            p.set_depth(&terms);
            let lin = p.linearize(&state).unwrap();
            prop_assert!(lin.cost.depth > 0.0);
            let total = lin.cost.total();
            prop_assert!((total - p.cost(&state).unwrap().total()).abs() < 1e-9 * total);
            let h = 1e-6;
            let m = p.free();
            for i in 0..m {
                for c in 0..6 {
                    let step = |e: f64| {
                        let mut x = vec![Vector6::zeros(); m];
                        x[i][c] = e;
                        p.cost(&p.apply(&state, &Step { x, s: vec![0.0; 2] })).unwrap().total()
                    };
                    let num = (step(h) - step(-h)) / (4.0 * h);
                    let g = lin.g[i][c];
                    prop_assert!((num - g).abs() < 1e-5 * (1.0 + total), "frame {i} coord {c}: {num} vs {g}");
                }
            }
            for j in 0..2 {
                let step = |e: f64| {
                    let mut s = vec![0.0; 2];
                    s[j] = e;
                    p.cost(&p.apply(&state, &Step { x: vec![Vector6::zeros(); m], s })).unwrap().total()
                };
                let num = (step(h) - step(-h)) / (4.0 * h);
                prop_assert!((num - lin.gs[j]).abs() < 1e-5 * (1.0 + total), "scale {j}: {num} vs {}", lin.gs[j]);
            }
        }
    }

    /// The bordered solve against a dense solve of the same damped system,
    /// with the acceleration terms (bandwidth 2) and without (bandwidth 1).
    #[test]
    fn bordered_solve_matches_dense() {
        let (k, _) = setup();
        let first_order = SmoothOptions {
            w_t: 3000.0,
            w_r: 400.0,
            w_at: 0.0,
            w_ar: 0.0,
            ..SmoothOptions::default()
        };
        for (fix_first, base) in [
            (true, SmoothOptions::default()),
            (false, SmoothOptions::default()),
            (true, first_order),
        ] {
            let opts = SmoothOptions { fix_first, ..base };
            let (p, state) = problem_and_state(&k, 6, opts, 3, 0.02, [0.1, -0.1]);
            let lin = p.linearize(&state).unwrap();
            assert_eq!(lin.a.bandwidth(), if opts.has_accel() { 2 } else { 1 });
            let m = p.free();
            let dim = 6 * m + 2;
            let mut dense = DMatrix::<f64>::zeros(dim, dim);
            dense
                .view_mut((0, 0), (6 * m, 6 * m))
                .copy_from(&lin.a.to_dense());
            let mut rhs = DVector::<f64>::zeros(dim);
            for i in 0..m {
                for r in 0..6 {
                    rhs[6 * i + r] = -lin.g[i][r];
                    for j in 0..2 {
                        dense[(6 * i + r, 6 * m + j)] = lin.border[j][i][r];
                        dense[(6 * m + j, 6 * i + r)] = lin.border[j][i][r];
                    }
                }
            }
            let lambda = 0.01;
            let dx: Vec<Vector6<f64>> = (0..m).map(|i| Vector6::repeat(1.0 + i as f64)).collect();
            let ds = [2.0, 3.0];
            for i in 0..m {
                for r in 0..6 {
                    dense[(6 * i + r, 6 * i + r)] += lambda * dx[i][r];
                }
            }
            for j in 0..2 {
                dense[(6 * m + j, 6 * m + j)] = lin.s[j] + lambda * ds[j];
                rhs[6 * m + j] = -lin.gs[j];
            }
            let want = dense.clone().lu().solve(&rhs).unwrap();
            let got = p.solve_damped(&lin, lambda, &dx, &ds).unwrap();
            let flat: Vec<f64> = got
                .x
                .iter()
                .flat_map(|v| v.iter().copied())
                .chain(got.s.iter().copied())
                .collect();
            let err = (DVector::from_vec(flat) - &want).norm() / want.norm();
            assert!(err < 1e-9, "fix_first {fix_first}: {err}");

            // Marginal covariances: the diagonal blocks of the dense inverse.
            for i in 0..6 * m {
                dense[(i, i)] -= lambda * dx[i / 6][i % 6];
            }
            for j in 0..2 {
                dense[(6 * m + j, 6 * m + j)] = lin.s[j];
            }
            let inv = dense.try_inverse().unwrap();
            let out = p.outcome(state.clone(), Some(&lin), 0, true, lin.cost);
            let sigma = out.sigma_px;
            for i in 0..m {
                let blk = inv.view((6 * i, 6 * i), (6, 6)) * (sigma * sigma);
                let rot = largest_sigma(blk.fixed_view::<3, 3>(0, 0).into_owned()).to_degrees();
                let tr = largest_sigma(blk.fixed_view::<3, 3>(3, 3).into_owned());
                let f = p.first + i;
                assert!(
                    (rot - out.rot_std_deg[f]).abs() < 1e-8 * rot,
                    "{rot} {}",
                    out.rot_std_deg[f]
                );
                assert!((tr - out.trans_std[f]).abs() < 1e-8 * tr);
            }
            for j in 0..2 {
                let sd = sigma * inv[(6 * m + j, 6 * m + j)].sqrt();
                assert!((sd - out.log_scale_std[j]).abs() < 1e-8 * sd);
            }
        }
    }

    /// Without observations the normal matrix is the smoothness terms' `JᵀJ`:
    /// check it (and `g = Jᵀr`), band by band, against a Jacobian of the
    /// stacked residuals `√w r` taken by central differences, computed here
    /// independently of the assembly.
    #[test]
    fn smoothness_normal_matrix_is_jtj_of_numeric_jacobian() {
        let (k, _) = setup();
        let n = 7;
        for fix_first in [true, false] {
            let opts = SmoothOptions {
                w_t: 300.0,
                w_r: 50.0,
                w_at: 2e4,
                w_ar: 900.0,
                accel_loss_t: AccelLoss::L2,
                accel_loss_r: AccelLoss::L2,
                fix_first,
                ..SmoothOptions::default()
            };
            let mut p = Problem::new(&k, opts, n, 1);
            p.finish();
            let mut rng = Gauss(17);
            let poses = trajectory(&k, (250.0, 260.0), n)
                .iter()
                .map(|t| t.perturbed(&rng.vec3(0.05), &rng.vec3(0.01)))
                .collect();
            let state = State {
                poses,
                log_scales: Vec::new(),
            };
            let stacked = |s: &State| -> DVector<f64> {
                let mut r = Vec::new();
                let phi: Vec<Vector3<f64>> = s
                    .poses
                    .windows(2)
                    .map(|w| so3_log(&(w[1].r * w[0].r.transpose())))
                    .collect();
                for (w, f) in s.poses.windows(2).zip(&phi) {
                    r.extend((w[1].t - w[0].t).iter().map(|v| v * opts.w_t.sqrt()));
                    r.extend(f.iter().map(|v| v * opts.w_r.sqrt()));
                }
                for (w, f) in s.poses.windows(3).zip(phi.windows(2)) {
                    let a = w[2].t - w[1].t * 2.0 + w[0].t;
                    r.extend(a.iter().map(|v| v * opts.w_at.sqrt()));
                    r.extend((f[1] - f[0]).iter().map(|v| v * opts.w_ar.sqrt()));
                }
                DVector::from_vec(r)
            };
            let m = p.free();
            let r0 = stacked(&state);
            let h = 1e-6;
            let mut jac = DMatrix::<f64>::zeros(r0.len(), 6 * m);
            for i in 0..m {
                for c in 0..6 {
                    let at = |e: f64| {
                        let mut x = vec![Vector6::zeros(); m];
                        x[i][c] = e;
                        stacked(&p.apply(&state, &Step { x, s: Vec::new() }))
                    };
                    jac.set_column(6 * i + c, &((at(h) - at(-h)) / (2.0 * h)));
                }
            }
            let lin = p.linearize(&state).unwrap();
            assert_eq!(lin.a.bandwidth(), 2);
            let want = jac.transpose() * &jac;
            let got = lin.a.to_dense();
            let err = (&got - &want).norm() / want.norm();
            assert!(
                err < 1e-7,
                "fix_first {fix_first}: normal matrix error {err}"
            );
            let g = jac.transpose() * &r0;
            for i in 0..m {
                for c in 0..6 {
                    let (a, b) = (lin.g[i][c], g[6 * i + c]);
                    assert!((a - b).abs() < 1e-6 * g.norm(), "g[{i}][{c}]: {a} vs {b}");
                }
            }
            assert!((lin.cost.total() - r0.norm_squared()).abs() < 1e-9 * r0.norm_squared());
        }
    }
}
