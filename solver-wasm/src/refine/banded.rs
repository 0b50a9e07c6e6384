//! Symmetric positive-definite block-banded systems with 6×6 blocks: the
//! normal equations of a pose sequence whose couplings reach at most `b`
//! frames apart (b = 1 for first-order smoothness terms, b = 2 once the
//! acceleration terms couple `n − 1`, `n` and `n + 1`).
//!
//! Block Cholesky keeps the band (a banded matrix has a banded factor), so
//! factoring, solving and recovering the inverse's diagonal blocks cost
//! O(m b²) block operations for m blocks: the sequence optimisers never build
//! an m×m matrix.

use nalgebra::{Matrix6, Vector6};

/// A symmetric block-banded matrix of `m` 6×6 blocks and bandwidth `b`:
/// `bands[k][i]` is block `(i + k, i)` for `k = 0..=b` (`bands[0]` the
/// diagonal); block `(i, i + k)` is its transpose.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct BlockBanded {
    bands: Vec<Vec<Matrix6<f64>>>,
}

/// `A = L Lᵀ` with `L` block lower-banded of the same bandwidth, laid out as
/// [`BlockBanded`]: `bands[0][i]` the lower-triangular diagonal blocks.
#[derive(Debug, Clone)]
pub(crate) struct BandedCholesky {
    bands: Vec<Vec<Matrix6<f64>>>,
    /// `L_ii⁻¹`, kept from the factorisation: every solve and the selected
    /// inverse need them, and a 6×6 product is cheaper than a triangular solve
    /// per column.
    inv_diag: Vec<Matrix6<f64>>,
}

/// Lower-triangular Cholesky factor of a 6×6 block; `None` unless positive definite.
#[inline]
fn chol6(a: &Matrix6<f64>) -> Option<Matrix6<f64>> {
    let l = a.cholesky()?.unpack();
    l.iter().all(|v| v.is_finite()).then_some(l)
}

/// `L⁻¹` for lower-triangular `L` by forward substitution, column by column.
fn inverse_lower(l: &Matrix6<f64>) -> Matrix6<f64> {
    let mut inv = Matrix6::zeros();
    for c in 0..6 {
        // Column c of L⁻¹ is zero above row c.
        inv[(c, c)] = 1.0 / l[(c, c)];
        for i in c + 1..6 {
            let mut s = 0.0;
            for j in c..i {
                s -= l[(i, j)] * inv[(j, c)];
            }
            inv[(i, c)] = s / l[(i, i)];
        }
    }
    inv
}

/// Block `(a, b)` of a symmetric matrix stored as bands (either order).
#[inline]
fn sym_block(bands: &[Vec<Matrix6<f64>>], a: usize, b: usize) -> Matrix6<f64> {
    if a >= b {
        bands[a - b][b]
    } else {
        bands[b - a][a].transpose()
    }
}

impl BlockBanded {
    /// `m` zero blocks on the diagonal, bandwidth `bandwidth` (in blocks).
    pub fn zeros(m: usize, bandwidth: usize) -> Self {
        BlockBanded {
            bands: (0..=bandwidth)
                .map(|k| vec![Matrix6::zeros(); m.saturating_sub(k)])
                .collect(),
        }
    }

    /// Number of block rows.
    pub fn len(&self) -> usize {
        self.bands[0].len()
    }

    /// Bandwidth in blocks.
    pub fn bandwidth(&self) -> usize {
        self.bands.len() - 1
    }

    /// The diagonal blocks.
    pub fn diag(&self) -> &[Matrix6<f64>] {
        &self.bands[0]
    }

    /// The diagonal blocks, for damping.
    pub fn diag_mut(&mut self) -> &mut [Matrix6<f64>] {
        &mut self.bands[0]
    }

    /// Block `(i, j)` for `i ≥ j`, `i − j ≤ bandwidth`; the symmetric block
    /// `(j, i)` is its transpose and is not stored.
    ///
    /// Panics outside the band: a coupling the caller did not size the band for
    /// is a bug, not data.
    #[inline]
    pub fn lower_mut(&mut self, i: usize, j: usize) -> &mut Matrix6<f64> {
        &mut self.bands[i - j][j]
    }

    /// Block Cholesky factorisation; `None` when the matrix is not (numerically)
    /// positive definite. An empty matrix has an empty factor.
    ///
    /// Column by column: `L_jj = chol(A_jj − Σ_l L_jl L_jlᵀ)` and
    /// `L_ij = (A_ij − Σ_l L_il L_jlᵀ) L_jj⁻ᵀ` for the `b` blocks below, the sums
    /// over the earlier columns `l` inside both rows' band.
    pub fn factor(&self) -> Option<BandedCholesky> {
        let m = self.len();
        let bw = self.bandwidth();
        let mut l = BlockBanded::zeros(m, bw).bands;
        let mut inv_diag = Vec::with_capacity(m);
        for j in 0..m {
            let mut s = self.bands[0][j];
            for k in 1..=bw.min(j) {
                let ljl = &l[k][j - k];
                s -= ljl * ljl.transpose();
            }
            let ljj = chol6(&s)?;
            let inv = inverse_lower(&ljj);
            for k in 1..=bw {
                let i = j + k;
                if i >= m {
                    break;
                }
                let mut b = self.bands[k][j];
                // Earlier columns c with both (i, c) and (j, c) in the band.
                for c in i.saturating_sub(bw)..j {
                    b -= l[i - c][c] * l[j - c][c].transpose();
                }
                l[k][j] = b * inv.transpose();
            }
            l[0][j] = ljj;
            inv_diag.push(inv);
        }
        Some(BandedCholesky { bands: l, inv_diag })
    }

    /// `A x`, for tests and residual checks.
    #[cfg(test)]
    pub fn mul(&self, x: &[Vector6<f64>]) -> Vec<Vector6<f64>> {
        let m = self.len();
        let mut y: Vec<Vector6<f64>> = (0..m).map(|i| self.bands[0][i] * x[i]).collect();
        for (k, band) in self.bands.iter().enumerate().skip(1) {
            for (j, blk) in band.iter().enumerate() {
                y[j + k] += blk * x[j];
                y[j] += blk.transpose() * x[j + k];
            }
        }
        y
    }

    /// The full matrix, for tests.
    #[cfg(test)]
    pub fn to_dense(&self) -> nalgebra::DMatrix<f64> {
        let m = self.len();
        let mut a = nalgebra::DMatrix::zeros(6 * m, 6 * m);
        for (k, band) in self.bands.iter().enumerate() {
            for (j, blk) in band.iter().enumerate() {
                let i = j + k;
                a.fixed_view_mut::<6, 6>(6 * i, 6 * j).copy_from(blk);
                a.fixed_view_mut::<6, 6>(6 * j, 6 * i)
                    .copy_from(&blk.transpose());
            }
        }
        a
    }
}

impl BandedCholesky {
    /// Overwrites `b` with `A⁻¹ b`.
    pub fn solve_in_place(&self, b: &mut [Vector6<f64>]) {
        let m = self.inv_diag.len();
        debug_assert_eq!(b.len(), m);
        let bw = self.bands.len() - 1;
        // L y = b
        for i in 0..m {
            let mut r = b[i];
            for k in 1..=bw.min(i) {
                r -= self.bands[k][i - k] * b[i - k];
            }
            b[i] = self.inv_diag[i] * r;
        }
        // Lᵀ x = y
        for i in (0..m).rev() {
            let mut r = b[i];
            for k in 1..=bw {
                if i + k >= m {
                    break;
                }
                r -= self.bands[k][i].transpose() * b[i + k];
            }
            b[i] = self.inv_diag[i].transpose() * r;
        }
    }

    /// The diagonal blocks `(A⁻¹)_ii`, in O(m b²).
    ///
    /// Takahashi's selected inversion: `Lᵀ Σ = L⁻¹` is block lower triangular,
    /// so, from the last column back, with `G_kj = L_kj L_jj⁻¹`,
    /// `Σ_ji = −Σ_k G_kjᵀ Σ_ki` for the `b` blocks `i > j` of the band and
    /// `Σ_jj = (L_jj L_jjᵀ)⁻¹ − Σ_k G_kjᵀ Σ_kj`, the sums over `k = j+1..=j+b`.
    /// Only the band of `Σ` is ever needed, so only it is computed.
    pub fn inverse_diagonal_blocks(&self) -> Vec<Matrix6<f64>> {
        let m = self.inv_diag.len();
        let bw = self.bands.len() - 1;
        let mut sigma = BlockBanded::zeros(m, bw).bands;
        let mut g = vec![Matrix6::zeros(); bw];
        for j in (0..m).rev() {
            let li = &self.inv_diag[j];
            let reach = bw.min(m - 1 - j);
            for k in 1..=reach {
                g[k - 1] = self.bands[k][j] * li;
            }
            // Off-diagonal blocks of column j first: Σ_jj needs them.
            for d in 1..=reach {
                let i = j + d;
                let mut s = Matrix6::zeros();
                for k in 1..=reach {
                    s -= g[k - 1].transpose() * sym_block(&sigma, j + k, i);
                }
                // Stored as Σ_ij = Σ_jiᵀ.
                sigma[d][j] = s.transpose();
            }
            let mut s = li.transpose() * li;
            for k in 1..=reach {
                s -= g[k - 1].transpose() * sigma[k][j];
            }
            sigma[0][j] = (s + s.transpose()) * 0.5;
        }
        sigma.swap_remove(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;
    use proptest::prelude::*;
    use proptest::test_runner::RngSeed;

    /// An SPD block-banded matrix `BᵀB + εI`, with `B` block upper-banded
    /// (bandwidth `bw`) from `vals`; `scale` spreads the block magnitudes so
    /// that the matrix is not trivially well conditioned.
    fn spd(m: usize, bw: usize, vals: &[f64], scale: f64) -> BlockBanded {
        let mut it = vals.iter().cycle().copied();
        let mut next_block = |s: f64| Matrix6::from_fn(|_, _| it.next().unwrap() * s);
        // b[k][i]: block (i, i + k) of B.
        let b: Vec<Vec<Matrix6<f64>>> = (0..=bw)
            .map(|k| {
                (0..m.saturating_sub(k))
                    .map(|i| {
                        if k == 0 {
                            next_block(scale.powi(i as i32 % 3)) + Matrix6::identity()
                        } else {
                            next_block(1.0)
                        }
                    })
                    .collect()
            })
            .collect();
        let bij = |r: usize, c: usize| (c >= r && c - r <= bw).then(|| b[c - r][r]);
        // (BᵀB)_ij = Σ_r B_riᵀ B_rj over the rows r that reach both columns.
        let mut a = BlockBanded::zeros(m, bw);
        for i in 0..m {
            for j in i.saturating_sub(bw)..=i {
                let mut s = Matrix6::zeros();
                for r in i.saturating_sub(bw)..=j {
                    if let (Some(x), Some(y)) = (bij(r, i), bij(r, j)) {
                        s += x.transpose() * y;
                    }
                }
                if i == j {
                    s += Matrix6::identity() * 1e-3;
                }
                *a.lower_mut(i, j) = s;
            }
        }
        a
    }

    fn flat(x: &[Vector6<f64>]) -> DVector<f64> {
        DVector::from_iterator(6 * x.len(), x.iter().flat_map(|v| v.iter().copied()))
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 96,
            rng_seed: RngSeed::Fixed(0x5eed_b10c),
            ..ProptestConfig::default()
        })]

        #[test]
        fn matches_dense_solve_and_inverse(
            m in 1usize..14,
            bw in 1usize..4,
            vals in prop::collection::vec(-1.0..1.0f64, 97),
            rhs in prop::collection::vec(-10.0..10.0f64, 72),
            scale in 0.1..10.0f64,
        ) {
            let a = spd(m, bw, &vals, scale);
            let dense = a.to_dense();
            // The generator's band really is full: the test exercises every
            // coupling the factorisation handles.
            if m > bw {
                prop_assert!(a.bands[bw][0].norm() > 0.0);
            }
            let b: Vec<Vector6<f64>> =
                (0..m).map(|i| Vector6::from_fn(|r, _| rhs[(6 * i + r) % rhs.len()])).collect();
            let chol = a.factor().expect("SPD");
            let mut x = b.clone();
            chol.solve_in_place(&mut x);
            let xd = dense.clone().cholesky().unwrap().solve(&flat(&b));
            let err = (flat(&x) - &xd).norm() / xd.norm().max(1e-300);
            prop_assert!(err < 1e-9, "solve error {err}");
            // Residual check independent of the dense solver.
            let ax = a.mul(&x);
            prop_assert!((flat(&ax) - flat(&b)).norm() < 1e-8 * flat(&b).norm().max(1.0));

            let inv = dense.try_inverse().unwrap();
            let blocks = chol.inverse_diagonal_blocks();
            prop_assert_eq!(blocks.len(), m);
            for (i, blk) in blocks.iter().enumerate() {
                let d = inv.view((6 * i, 6 * i), (6, 6));
                let err = (blk - d).norm() / d.norm();
                prop_assert!(err < 1e-9, "block {i}: {err}");
            }
        }
    }

    /// A wider band than the couplings need changes nothing: the factor's extra
    /// bands stay zero and the answers agree with the narrow layout.
    #[test]
    fn zero_outer_band_is_harmless() {
        let vals: Vec<f64> = (0..97)
            .map(|i| ((i * 37 % 97) as f64 / 48.5) - 1.0)
            .collect();
        let narrow = spd(9, 1, &vals, 3.0);
        let mut wide = BlockBanded::zeros(9, 2);
        for i in 0..9usize {
            for j in i.saturating_sub(1)..=i {
                *wide.lower_mut(i, j) = narrow.bands[i - j][j];
            }
        }
        let (cn, cw) = (narrow.factor().unwrap(), wide.factor().unwrap());
        assert!(cw.bands[2].iter().all(|b| b.norm() == 0.0));
        let (bn, bw) = (cn.inverse_diagonal_blocks(), cw.inverse_diagonal_blocks());
        for (a, b) in bn.iter().zip(&bw) {
            assert!((a - b).norm() < 1e-12 * a.norm());
        }
    }

    #[test]
    fn rejects_indefinite() {
        let mut a = BlockBanded::zeros(3, 2);
        for d in a.diag_mut() {
            *d = Matrix6::identity();
        }
        // Coupling two frames apart too strong for the diagonal.
        *a.lower_mut(2, 0) = Matrix6::identity() * 2.0;
        assert!(a.factor().is_none());
        // No unknowns: an empty factor that solves the empty system.
        let empty = BlockBanded::zeros(0, 2).factor().unwrap();
        empty.solve_in_place(&mut []);
        assert!(empty.inverse_diagonal_blocks().is_empty());
    }
}
