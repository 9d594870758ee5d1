//! `sysid-linalg`: streaming dense least squares by orthogonal factorisation.
//!
//! What it is: [`LeastSquares`] accumulates regression rows (one at a time with
//! [`LeastSquares::push_row`], or many at once from column slices with
//! [`LeastSquares::push_columns`]) into small column-major blocks and folds every block into
//! the `(d+1) x (d+1)` upper-triangular factor `R` of `[Phi | Y]` (TSQR: the QR factorisation
//! of `[R; block]`). Memory is `O(block * d)` whatever the number of rows; the normal
//! equations are never formed, so the accuracy is that of a QR solve (relative error about
//! `eps * cond(Phi)`, not `eps * cond(Phi)^2`).
//!
//! From `R` it gives the estimate, its covariance `sigma^2 (R^T R)^-1`, the residual sum of
//! squares, the 2-norm condition number of the column-scaled regressor (singular values by
//! faer), and a rank check that names the first regressor column that is numerically a
//! combination of the earlier ones.
//!
//! The fold's loops are dispatched at run time to the CPU's best SIMD level (pulp, which
//! faer uses too): about 4 ms for 10^6 rows of 4 regressors on one core.
//!
//! What it is not: no sparse or iterative solvers, no weighting, no regularisation (damping
//! can be had by pushing extra rows), no parallelism (one thread, by design: the server runs
//! one fit per core).
//!
//! Why the fold is written here instead of calling faer's `qr_in_place`: faer's unpivoted QR is
//! rank revealing and skips columns it considers zero, leaving a staircase factor that cannot
//! be folded with the next block (a block where an input is still zero is common in flight
//! logs). The structured Householder fold below also exploits the triangular top of
//! `[R; block]`, which halves the work of a dense QR of the stacked matrix.

/// Rows per block when none is given: 256 rows of up to ~16 columns stay in L1/L2 cache.
pub const DEFAULT_BLOCK_ROWS: usize = 256;

/// A scaled diagonal entry of `R` below this fraction of the largest one marks the column as a
/// numerical combination of the earlier columns: beyond `cond ~ 1e12` a double-precision
/// estimate has no significant digits left.
pub const RANK_TOLERANCE: f64 = 1e-12;

/// Errors of the least-squares solve.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinalgError {
    /// Fewer rows than needed to estimate the parameters and the noise variance.
    #[error(
        "least squares needs more rows than parameters: got {rows} rows for {params} parameters"
    )]
    TooFewRows {
        /// Rows pushed.
        rows: usize,
        /// Unknowns.
        params: usize,
    },
    /// `column` is the index of the regressor column that is (numerically) a combination of
    /// the earlier ones (or zero); estimators turn it into a message naming the regressor.
    #[error(
        "regressor column {column} is a linear combination of the earlier columns \
         (condition number of the scaled regressor {condition:.3e})"
    )]
    RankDeficient {
        /// Index of the first dependent column.
        column: usize,
        /// Condition number of the column-scaled regressor (may be infinite).
        condition: f64,
    },
    /// A regressor or a target was NaN or infinite (or the sums overflowed).
    #[error("the regressors or the targets contain NaN or infinite values")]
    NonFinite,
}

/// The solution of a least-squares problem and its statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct LsSolution {
    /// Estimates, one per regressor column.
    pub theta: Vec<f64>,
    /// Standard errors `sqrt(diag(sigma2 (R^T R)^-1))`.
    pub std: Vec<f64>,
    /// Covariance `sigma2 (R^T R)^-1`, `d x d`, row by row.
    pub covariance: Vec<Vec<f64>>,
    /// Residual sum of squares.
    pub sse: f64,
    /// Noise variance estimate `sse / (rows - d)`.
    pub sigma2: f64,
    /// Rows used.
    pub rows: usize,
    /// 2-norm condition number of the column-scaled regressor (from `R`).
    pub condition_number: f64,
}

/// Streaming least-squares solver for `min |Phi theta - y|` (see the crate docs).
#[derive(Debug, Clone)]
pub struct LeastSquares {
    /// Unknowns `d`.
    d: usize,
    /// Columns of the factor: `d + 1` (regressors and target).
    n: usize,
    /// Upper-triangular factor of `[Phi | Y]`, column-major `n x n`.
    r: Vec<f64>,
    /// Column-major block buffer, `block_rows x n`.
    block: Vec<f64>,
    block_rows: usize,
    /// Rows currently in the block buffer.
    filled: usize,
    /// Rows folded or buffered.
    rows: usize,
}

impl LeastSquares {
    /// A solver for `n_params` unknowns.
    pub fn new(n_params: usize) -> Self {
        Self::with_block_rows(n_params, DEFAULT_BLOCK_ROWS)
    }

    /// A solver for `n_params` unknowns folding `block_rows` rows at a time (at least 1).
    /// The result does not depend on the block size beyond rounding.
    pub fn with_block_rows(n_params: usize, block_rows: usize) -> Self {
        let n = n_params + 1;
        let block_rows = block_rows.max(1);
        LeastSquares {
            d: n_params,
            n,
            r: vec![0.0; n * n],
            block: vec![0.0; block_rows * n],
            block_rows,
            filled: 0,
            rows: 0,
        }
    }

    /// Number of unknowns.
    pub fn n_params(&self) -> usize {
        self.d
    }

    /// Number of rows pushed so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Appends one regression row `phi` (len n_params) with target `y`.
    ///
    /// # Panics
    /// If `phi.len() != n_params` (a programming error of the caller, not a data error).
    pub fn push_row(&mut self, phi: &[f64], y: f64) {
        assert_eq!(phi.len(), self.d, "regression row has the wrong length");
        let b = self.block_rows;
        let i = self.filled;
        for (j, &v) in phi.iter().enumerate() {
            self.block[j * b + i] = v;
        }
        self.block[self.d * b + i] = y;
        self.filled += 1;
        self.rows += 1;
        if self.filled == b {
            self.fold();
        }
    }

    /// Appends `y.len()` rows given column by column: row `i` is
    /// `(columns[0][i], .., columns[d-1][i])` with target `y[i]`. This is the fast path:
    /// regressors of dynamic models are shifted slices of the signals, so the caller needs no
    /// row buffer, and whole blocks are reflected straight from the slices (no copy pass).
    ///
    /// # Panics
    /// If `columns.len() != n_params` or a column is shorter than `y`.
    pub fn push_columns(&mut self, columns: &[&[f64]], y: &[f64]) {
        assert_eq!(columns.len(), self.d, "wrong number of regressor columns");
        assert!(
            columns.iter().all(|c| c.len() >= y.len()),
            "regressor column shorter than the target"
        );
        let b = self.block_rows;
        let mut start = 0;
        let mut sources: Vec<&[f64]> = Vec::with_capacity(self.n);
        while start < y.len() {
            if self.filled == 0 && y.len() - start >= b {
                // A whole block straight from the slices: the first reflection reads them
                // and writes the block, which saves a copy pass.
                sources.clear();
                sources.extend(columns.iter().map(|c| &c[start..start + b]));
                sources.push(&y[start..start + b]);
                pulp::Arch::new().dispatch(Fold {
                    r: &mut self.r,
                    block: &mut self.block,
                    n: self.n,
                    b,
                    m: b,
                    sources: Some(&sources),
                });
                self.rows += b;
                start += b;
                continue;
            }
            let take = (b - self.filled).min(y.len() - start);
            let at = self.filled;
            for (j, col) in columns.iter().enumerate() {
                self.block[j * b + at..j * b + at + take]
                    .copy_from_slice(&col[start..start + take]);
            }
            self.block[self.d * b + at..self.d * b + at + take]
                .copy_from_slice(&y[start..start + take]);
            self.filled += take;
            self.rows += take;
            start += take;
            if self.filled == b {
                self.fold();
            }
        }
    }

    /// Folds the buffered rows into `R` (see [`fold_block`]).
    fn fold(&mut self) {
        let m = self.filled;
        if m == 0 {
            return;
        }
        pulp::Arch::new().dispatch(Fold {
            r: &mut self.r,
            block: &mut self.block,
            n: self.n,
            b: self.block_rows,
            m,
            sources: None,
        });
        self.filled = 0;
    }

    /// Solves. Errors: TooFewRows, RankDeficient{column, condition}, NonFinite.
    pub fn finish(mut self) -> Result<LsSolution, LinalgError> {
        self.fold();
        let (d, n) = (self.d, self.n);
        if self.rows <= d {
            return Err(LinalgError::TooFewRows {
                rows: self.rows,
                params: d,
            });
        }
        if self.r.iter().any(|x| !x.is_finite()) {
            return Err(LinalgError::NonFinite);
        }
        let r = |i: usize, j: usize| self.r[j * n + i];

        // Column norms of Phi equal those of R (Q is orthogonal).
        let col_norm: Vec<f64> = (0..d)
            .map(|j| (0..=j).map(|i| r(i, j) * r(i, j)).sum::<f64>().sqrt())
            .collect();
        let scaled_diag: Vec<f64> = (0..d)
            .map(|j| {
                if col_norm[j] > 0.0 {
                    r(j, j).abs() / col_norm[j]
                } else {
                    0.0
                }
            })
            .collect();
        let largest = scaled_diag.iter().cloned().fold(0.0, f64::max);
        let dependent = scaled_diag
            .iter()
            .position(|&s| s.is_nan() || s <= RANK_TOLERANCE * largest);
        let condition_number = if dependent.is_some() && col_norm.contains(&0.0) {
            f64::INFINITY
        } else {
            scaled_condition(&self.r, n, d, &col_norm)
        };
        if let Some(column) = dependent {
            return Err(LinalgError::RankDeficient {
                column,
                condition: condition_number,
            });
        }

        // theta = R11^-1 r, by back substitution.
        let mut theta: Vec<f64> = (0..d).map(|i| r(i, d)).collect();
        for i in (0..d).rev() {
            let s: f64 = (i + 1..d).map(|k| r(i, k) * theta[k]).sum();
            theta[i] = (theta[i] - s) / r(i, i);
        }
        let sse = r(d, d) * r(d, d);
        let sigma2 = sse / (self.rows - d) as f64;

        // Rinv (upper triangular), column-major, then cov = sigma2 Rinv Rinv^T.
        let mut rinv = vec![0.0; d * d];
        for j in 0..d {
            rinv[j * d + j] = 1.0 / r(j, j);
            for i in (0..j).rev() {
                let mut s = 0.0;
                for k in i + 1..=j {
                    s += r(i, k) * rinv[j * d + k];
                }
                rinv[j * d + i] = -s / r(i, i);
            }
        }
        let mut covariance = vec![vec![0.0; d]; d];
        for (i, row) in covariance.iter_mut().enumerate() {
            for (j, c) in row.iter_mut().enumerate() {
                // Row i of Rinv is nonzero from column i on.
                let s: f64 = (i.max(j)..d)
                    .map(|k| rinv[k * d + i] * rinv[k * d + j])
                    .sum();
                *c = sigma2 * s;
            }
        }
        let std = (0..d).map(|i| covariance[i][i].max(0.0).sqrt()).collect();
        if theta.iter().any(|x| !x.is_finite()) {
            return Err(LinalgError::NonFinite);
        }
        Ok(LsSolution {
            theta,
            std,
            covariance,
            sse,
            sigma2,
            rows: self.rows,
            condition_number,
        })
    }
}

/// One fold, dispatched at run time to the best SIMD level of the CPU: `with_simd` and the
/// loops it inlines are compiled once per level (AVX2, SSE, scalar) and pulp picks one. Results
/// are deterministic on one machine; across SIMD levels they differ by rounding only (lane
/// counts change the summation order).
struct Fold<'a> {
    r: &'a mut [f64],
    block: &'a mut [f64],
    n: usize,
    b: usize,
    m: usize,
    /// `Some` for a full block read straight from the caller's slices.
    sources: Option<&'a [&'a [f64]]>,
}

impl pulp::WithSimd for Fold<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        match self.sources {
            Some(src) => fold_from_sources(simd, self.r, self.block, self.n, self.b, src),
            None => fold_block(simd, self.r, self.block, self.n, self.b, self.m, 0),
        }
    }
}

/// The Householder reflection that zeroes the block part of column `j` of `[R; block]`:
/// returns `(beta, tau, scale)` with the new diagonal `beta`, `H = I - tau v v^T`, `v = [1;
/// scale * x]`, or `None` when the block part is already zero.
#[inline(always)]
fn reflection(x0: f64, tail_sq: f64) -> Option<(f64, f64, f64)> {
    if tail_sq == 0.0 {
        return None;
    }
    let norm = (x0 * x0 + tail_sq).sqrt();
    let beta = if x0 >= 0.0 { -norm } else { norm };
    Some((beta, (beta - x0) / beta, 1.0 / (x0 - beta)))
}

/// Folds `m` buffered rows (column-major, stride `b`) into the `n x n` factor `r`, starting at
/// column `j0`, by Householder reflections on `[R; block]`.
///
/// The reflection for column `j` only touches row `j` of `R` and the block rows, because
/// the rows of `R` below `j` are already zero in column `j`.
#[inline(always)]
fn fold_block<S: pulp::Simd>(
    simd: S,
    r: &mut [f64],
    block: &mut [f64],
    n: usize,
    b: usize,
    m: usize,
    j0: usize,
) {
    for j in j0..n {
        let (head, rest) = block.split_at_mut((j + 1) * b);
        let v = &mut head[j * b..j * b + m];
        let Some((beta, tau, scale)) = reflection(r[j * n + j], dot(simd, v, v)) else {
            continue;
        };
        for x in v.iter_mut() {
            *x *= scale;
        }
        r[j * n + j] = beta;
        let v: &[f64] = v;
        for k in j + 1..n {
            let col = &mut rest[(k - j - 1) * b..(k - j - 1) * b + m];
            let w = tau * (r[k * n + j] + dot(simd, v, col));
            r[k * n + j] -= w;
            axpy(simd, -w, v, col);
        }
    }
}

/// [`fold_block`] for a full block given as `n` source slices of `b` rows (regressors, then
/// the target): the first reflection reads the sources and writes the reflected block.
#[inline(always)]
fn fold_from_sources<S: pulp::Simd>(
    simd: S,
    r: &mut [f64],
    block: &mut [f64],
    n: usize,
    b: usize,
    src: &[&[f64]],
) {
    let s0 = src[0];
    match reflection(r[0], dot(simd, s0, s0)) {
        None => {
            for (k, s) in src.iter().enumerate() {
                block[k * b..(k + 1) * b].copy_from_slice(s);
            }
        }
        Some((beta, tau, scale)) => {
            let (v, rest) = block.split_at_mut(b);
            for (x, s) in v.iter_mut().zip(s0.iter()) {
                *x = s * scale;
            }
            r[0] = beta;
            let v: &[f64] = v;
            for k in 1..n {
                let s = src[k];
                let w = tau * (r[k * n] + dot(simd, v, s));
                r[k * n] -= w;
                let col = &mut rest[(k - 1) * b..k * b];
                for ((c, x), vi) in col.iter_mut().zip(s.iter()).zip(v) {
                    *c = x - w * vi;
                }
            }
        }
    }
    fold_block(simd, r, block, n, b, b, 1);
}

/// Condition number of `R11 D^-1` (`D` = column norms) from its singular values.
fn scaled_condition(r: &[f64], n: usize, d: usize, col_norm: &[f64]) -> f64 {
    if d == 0 {
        return 1.0;
    }
    let m = faer::Mat::<f64>::from_fn(d, d, |i, j| {
        if i <= j {
            r[j * n + i] / col_norm[j]
        } else {
            0.0
        }
    });
    // Sequential on purpose: a d x d SVD gains nothing from threads, and a feature-unified
    // rayon build must not make a fit spawn them.
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::svd::{self, ComputeSvdVectors};
    let par = faer::Par::Seq;
    let mut s = faer::diag::Diag::<f64>::zeros(d);
    let scratch = svd::svd_scratch::<f64>(
        d,
        d,
        ComputeSvdVectors::No,
        ComputeSvdVectors::No,
        par,
        Default::default(),
    );
    let result = svd::svd(
        m.as_ref(),
        s.as_mut(),
        None,
        None,
        par,
        MemStack::new(&mut MemBuffer::new(scratch)),
        Default::default(),
    );
    if result.is_err() {
        return f64::NAN;
    }
    let s = s.column_vector();
    let (smax, smin) = (s[0], s[d - 1]);
    if smin > 0.0 {
        smax / smin
    } else {
        f64::INFINITY
    }
}

/// Dot product of equally long slices, four SIMD accumulators.
#[inline(always)]
fn dot<S: pulp::Simd>(simd: S, a: &[f64], b: &[f64]) -> f64 {
    let (ah, at) = S::as_simd_f64s(a);
    let (bh, bt) = S::as_simd_f64s(b);
    let zero = simd.splat_f64s(0.0);
    let mut acc = [zero; 4];
    let (ac, ar) = ah.split_at(ah.len() / 4 * 4);
    let (bc, br) = bh.split_at(ac.len());
    for (x, y) in ac.chunks_exact(4).zip(bc.chunks_exact(4)) {
        for i in 0..4 {
            acc[i] = simd.mul_add_e_f64s(x[i], y[i], acc[i]);
        }
    }
    for (x, y) in ar.iter().zip(br) {
        acc[0] = simd.mul_add_e_f64s(*x, *y, acc[0]);
    }
    let acc = simd.add_f64s(simd.add_f64s(acc[0], acc[1]), simd.add_f64s(acc[2], acc[3]));
    let mut s = simd.reduce_sum_f64s(acc);
    for (x, y) in at.iter().zip(bt) {
        s += x * y;
    }
    s
}

/// `y += alpha x` for equally long slices.
#[inline(always)]
fn axpy<S: pulp::Simd>(simd: S, alpha: f64, x: &[f64], y: &mut [f64]) {
    let (yh, yt) = S::as_mut_simd_f64s(y);
    let (xh, xt) = S::as_simd_f64s(x);
    let a = simd.splat_f64s(alpha);
    for (yi, xi) in yh.iter_mut().zip(xh) {
        *yi = simd.mul_add_e_f64s(a, *xi, *yi);
    }
    for (yi, xi) in yt.iter_mut().zip(xt) {
        *yi += alpha * xi;
    }
}

/// Convenience: solve min |A x - b| for a dense row-major A (rows x cols).
///
/// The number of columns is taken from the first row; every row must have it.
///
/// # Panics
/// If the rows have different lengths or `b.len() != a_rows.len()`.
pub fn lstsq(a_rows: &[Vec<f64>], b: &[f64]) -> Result<LsSolution, LinalgError> {
    assert_eq!(a_rows.len(), b.len(), "A and b have different row counts");
    let d = a_rows.first().map(|r| r.len()).unwrap_or(0);
    let mut ls = LeastSquares::new(d);
    for (row, &y) in a_rows.iter().zip(b) {
        ls.push_row(row, y);
    }
    ls.finish()
}
