//! Symmetric positive-definite block-tridiagonal systems with 6×6 blocks: the
//! normal equations of a pose sequence whose only couplings are between
//! consecutive frames.
//!
//! Block Cholesky (the block form of the Thomas algorithm) factors, solves and
//! recovers the diagonal blocks of the inverse in O(m) for m blocks, so the
//! sequence optimisers never build an m×m matrix.

use nalgebra::{Matrix6, Vector6};

/// A symmetric block-tridiagonal matrix: `diag[i]` is block (i, i) and
/// `lower[i]` block (i + 1, i); block (i, i + 1) is `lower[i]ᵀ`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct BlockTridiagonal {
    pub diag: Vec<Matrix6<f64>>,
    pub lower: Vec<Matrix6<f64>>,
}

/// `A = L Lᵀ` with `L` block lower-bidiagonal: `diag[i]` lower-triangular
/// blocks (i, i) of `L`, `lower[i]` its block (i + 1, i).
#[derive(Debug, Clone)]
pub(crate) struct BlockCholesky {
    diag: Vec<Matrix6<f64>>,
    lower: Vec<Matrix6<f64>>,
}

/// Lower-triangular Cholesky factor of a 6×6 block; `None` unless positive definite.
#[inline]
fn chol6(a: &Matrix6<f64>) -> Option<Matrix6<f64>> {
    let l = a.cholesky()?.unpack();
    l.iter().all(|v| v.is_finite()).then_some(l)
}

/// `L⁻¹ b` for lower-triangular `L`.
#[inline]
fn forward(l: &Matrix6<f64>, b: &Vector6<f64>) -> Vector6<f64> {
    let mut x = *b;
    for i in 0..6 {
        let mut s = x[i];
        for j in 0..i {
            s -= l[(i, j)] * x[j];
        }
        x[i] = s / l[(i, i)];
    }
    x
}

/// `L⁻ᵀ b` for lower-triangular `L`.
#[inline]
fn backward(l: &Matrix6<f64>, b: &Vector6<f64>) -> Vector6<f64> {
    let mut x = *b;
    for i in (0..6).rev() {
        let mut s = x[i];
        for j in i + 1..6 {
            s -= l[(j, i)] * x[j];
        }
        x[i] = s / l[(i, i)];
    }
    x
}

/// `L⁻¹` for lower-triangular `L`.
fn inverse_lower(l: &Matrix6<f64>) -> Matrix6<f64> {
    let mut inv = Matrix6::zeros();
    for c in 0..6 {
        let col = forward(l, &Vector6::from_fn(|r, _| f64::from(u8::from(r == c))));
        inv.set_column(c, &col);
    }
    inv
}

impl BlockTridiagonal {
    /// `m` zero blocks on the diagonal.
    pub fn zeros(m: usize) -> Self {
        BlockTridiagonal {
            diag: vec![Matrix6::zeros(); m],
            lower: vec![Matrix6::zeros(); m.saturating_sub(1)],
        }
    }

    /// Block Cholesky factorisation; `None` when the matrix is not (numerically)
    /// positive definite. An empty matrix has an empty factor.
    pub fn factor(&self) -> Option<BlockCholesky> {
        let m = self.diag.len();
        let mut diag = Vec::with_capacity(m);
        let mut lower = Vec::with_capacity(m.saturating_sub(1));
        let Some(&first) = self.diag.first() else {
            return Some(BlockCholesky { diag, lower });
        };
        let mut schur = first;
        for i in 0..m {
            let l = chol6(&schur)?;
            if i + 1 < m {
                // L_{i+1,i} L_iiᵀ = A_{i+1,i}, solved row by row as L_ii x = row.
                let e = &self.lower[i];
                let mut li = Matrix6::zeros();
                for r in 0..6 {
                    let row = forward(&l, &e.row(r).transpose());
                    li.set_row(r, &row.transpose());
                }
                schur = self.diag[i + 1] - li * li.transpose();
                lower.push(li);
            }
            diag.push(l);
        }
        Some(BlockCholesky { diag, lower })
    }

    /// `A x`, for tests and residual checks.
    #[cfg(test)]
    pub fn mul(&self, x: &[Vector6<f64>]) -> Vec<Vector6<f64>> {
        let m = self.diag.len();
        (0..m)
            .map(|i| {
                let mut y = self.diag[i] * x[i];
                if i > 0 {
                    y += self.lower[i - 1] * x[i - 1];
                }
                if i + 1 < m {
                    y += self.lower[i].transpose() * x[i + 1];
                }
                y
            })
            .collect()
    }

    /// The full matrix, for tests.
    #[cfg(test)]
    pub fn to_dense(&self) -> nalgebra::DMatrix<f64> {
        let m = self.diag.len();
        let mut a = nalgebra::DMatrix::zeros(6 * m, 6 * m);
        for i in 0..m {
            a.fixed_view_mut::<6, 6>(6 * i, 6 * i)
                .copy_from(&self.diag[i]);
            if i + 1 < m {
                a.fixed_view_mut::<6, 6>(6 * (i + 1), 6 * i)
                    .copy_from(&self.lower[i]);
                a.fixed_view_mut::<6, 6>(6 * i, 6 * (i + 1))
                    .copy_from(&self.lower[i].transpose());
            }
        }
        a
    }
}

impl BlockCholesky {
    /// Overwrites `b` with `A⁻¹ b`.
    pub fn solve_in_place(&self, b: &mut [Vector6<f64>]) {
        let m = self.diag.len();
        debug_assert_eq!(b.len(), m);
        // L y = b
        for i in 0..m {
            let mut r = b[i];
            if i > 0 {
                r -= self.lower[i - 1] * b[i - 1];
            }
            b[i] = forward(&self.diag[i], &r);
        }
        // Lᵀ x = y
        for i in (0..m).rev() {
            let mut r = b[i];
            if i + 1 < m {
                r -= self.lower[i].transpose() * b[i + 1];
            }
            b[i] = backward(&self.diag[i], &r);
        }
    }

    /// The diagonal blocks `(A⁻¹)_ii`, in O(m).
    ///
    /// From `Lᵀ A⁻¹ = L⁻¹` (block lower triangular), read block by block from
    /// the last: `Σ_ii = (L_ii L_iiᵀ)⁻¹ + G_iᵀ Σ_{i+1,i+1} G_i` with
    /// `G_i = L_{i+1,i} L_ii⁻¹` (Takahashi's recurrence for a bidiagonal factor).
    pub fn inverse_diagonal_blocks(&self) -> Vec<Matrix6<f64>> {
        let m = self.diag.len();
        let mut out = vec![Matrix6::zeros(); m];
        for i in (0..m).rev() {
            let li = inverse_lower(&self.diag[i]);
            let mut s = li.transpose() * li;
            if i + 1 < m {
                let g = self.lower[i] * li;
                s += g.transpose() * out[i + 1] * g;
            }
            out[i] = (s + s.transpose()) * 0.5;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;
    use proptest::prelude::*;
    use proptest::test_runner::RngSeed;

    /// An SPD block-tridiagonal matrix `BᵀB + εI`, with `B` block upper
    /// bidiagonal from `vals`; `scale` spreads the block magnitudes so that the
    /// matrix is not trivially well conditioned.
    fn spd(m: usize, vals: &[f64], scale: f64) -> BlockTridiagonal {
        let mut it = vals.iter().cycle().copied();
        let mut next_block = |s: f64| Matrix6::from_fn(|_, _| it.next().unwrap() * s);
        let bd: Vec<Matrix6<f64>> = (0..m)
            .map(|i| next_block(scale.powi(i as i32 % 3)) + Matrix6::identity())
            .collect();
        let bu: Vec<Matrix6<f64>> = (0..m.saturating_sub(1)).map(|_| next_block(1.0)).collect();
        // B has blocks (i, i) = bd[i] and (i, i + 1) = bu[i]; A = BᵀB.
        let mut a = BlockTridiagonal::zeros(m);
        for i in 0..m {
            a.diag[i] = bd[i].transpose() * bd[i] + Matrix6::identity() * 1e-3;
            if i > 0 {
                a.diag[i] += bu[i - 1].transpose() * bu[i - 1];
                a.lower[i - 1] = bu[i - 1].transpose() * bd[i - 1];
            }
        }
        a
    }

    fn flat(x: &[Vector6<f64>]) -> DVector<f64> {
        DVector::from_iterator(6 * x.len(), x.iter().flat_map(|v| v.iter().copied()))
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 64,
            rng_seed: RngSeed::Fixed(0x5eed_b10c),
            ..ProptestConfig::default()
        })]

        #[test]
        fn matches_dense_solve_and_inverse(
            m in 1usize..12,
            vals in prop::collection::vec(-1.0..1.0f64, 97),
            rhs in prop::collection::vec(-10.0..10.0f64, 72),
            scale in 0.1..10.0f64,
        ) {
            let a = spd(m, &vals, scale);
            let dense = a.to_dense();
            let b: Vec<Vector6<f64>> =
                (0..m).map(|i| Vector6::from_fn(|r, _| rhs[(6 * i + r) % rhs.len()])).collect();
            let chol = a.factor().expect("SPD");
            let mut x = b.clone();
            chol.solve_in_place(&mut x);
            let lu = dense.clone().lu();
            let xd = lu.solve(&flat(&b)).unwrap();
            let err = (flat(&x) - &xd).norm() / xd.norm().max(1e-300);
            prop_assert!(err < 1e-9, "solve error {err}");
            // Residual check independent of the dense solver.
            let ax = a.mul(&x);
            prop_assert!((flat(&ax) - flat(&b)).norm() < 1e-8 * flat(&b).norm().max(1.0));

            let inv = dense.try_inverse().unwrap();
            let blocks = chol.inverse_diagonal_blocks();
            for (i, blk) in blocks.iter().enumerate() {
                let d = inv.view((6 * i, 6 * i), (6, 6));
                let err = (blk - d).norm() / d.norm();
                prop_assert!(err < 1e-9, "block {i}: {err}");
            }
        }
    }

    #[test]
    fn rejects_indefinite() {
        let mut a = BlockTridiagonal::zeros(3);
        for d in &mut a.diag {
            *d = Matrix6::identity();
        }
        // Off-diagonal coupling too strong for the diagonal.
        a.lower[1] = Matrix6::identity() * 2.0;
        assert!(a.factor().is_none());
        // No unknowns: an empty factor that solves the empty system.
        let empty = BlockTridiagonal::zeros(0).factor().unwrap();
        empty.solve_in_place(&mut []);
        assert!(empty.inverse_diagonal_blocks().is_empty());
    }
}
