//! Small dense linear programs in inequality form, min c'x s.t. A x <= b, by a
//! primal-dual interior-point method (Mehrotra's predictor-corrector).
//!
//! The planner's minimax subproblems (Sec. 3 of the paper: min r s.t. every
//! working-set row |h_i + G_i (c - c_lin)| <= r, inside a trust box) have a
//! few dozen free coefficients and up to thousands of dense rows. Each
//! iteration of the method here costs one product A' (Y / S) A (n x n, the
//! normal equations) and its Cholesky factor, O(m n^2), with no sparse
//! bookkeeping: for these LPs that is most of what a general conic solver
//! spends per iteration on its sparse KKT system, and the rest not at all.
//!
//! The method (Wright, "Primal-Dual Interior-Point Methods", 1997, ch. 10):
//! slacks s = b - A x > 0 and multipliers y > 0 of the rows; each iteration
//! solves the Newton system of A x + s = b, A' y + c = 0, s_i y_i = sigma mu
//! twice (the affine predictor, sigma = 0, then the corrector with sigma =
//! (mu_aff / mu)^3 and the predictor's second-order term), and steps 0.995 of
//! the way to the boundary, primal and dual separately. It stops when the
//! residuals and the duality gap s'y are below `tol` relative to the data
//! (the dual residual below [`DUAL_FLOOR`] at the least).

use nalgebra::{DMatrix, DVector};

use crate::error::{check_finite, Error, Result};

/// The most iterations [`solve_inequality_lp`] accepts as a cap.
pub const MAX_LP_ITERATIONS: usize = 1000;

/// The dual residual |A' y + c| is only as accurate as the solves with the
/// normal equations, whose condition number reaches ~1e15 as the slacks of
/// the active rows vanish: it is accepted below this (relative to 1 + |c|)
/// however small `tol` is. The objective's error is bounded by the duality
/// gap plus |x| times this residual.
pub const DUAL_FLOOR: f64 = 1e-8;

/// A solution of min c'x s.t. A x <= b.
#[derive(Debug, Clone)]
pub struct LpSolution {
    /// The primal solution (n).
    pub x: DVector<f64>,
    /// The rows' multipliers y >= 0 (m): A' y + c = 0 at the optimum.
    pub y: DVector<f64>,
    /// Interior-point iterations taken.
    pub iterations: usize,
}

/// The largest alpha in (0, 1] with v + alpha dv >= 0 (v > 0): 1 over the
/// largest of 1 and every -dv_i / v_i, in four running maxima (one would wait
/// on each comparison; this runs four times per iteration over every row).
fn step_to_boundary(v: &DVector<f64>, dv: &DVector<f64>) -> f64 {
    let (v, dv) = (v.as_slice(), dv.as_slice());
    let (cv, cd) = (v.chunks_exact(4), dv.chunks_exact(4));
    let mut top = [1.0f64; 4];
    for (&vi, &d) in cv.remainder().iter().zip(cd.remainder()) {
        let t = -d / vi;
        if t > top[0] {
            top[0] = t;
        }
    }
    for (x, d) in cv.zip(cd) {
        for l in 0..4 {
            let t = -d[l] / x[l];
            if t > top[l] {
                top[l] = t;
            }
        }
    }
    1.0 / top[0].max(top[1]).max(top[2].max(top[3]))
}

/// `tol` in (0, 1e-3] and `max_iter` in 1..=[`MAX_LP_ITERATIONS`] (both entry points).
fn check_stopping(tol: f64, max_iter: usize) -> Result<()> {
    if !(tol > 0.0 && tol <= 1e-3) {
        return Err(Error::invalid("tol", "in (0, 1e-3]", tol));
    }
    if !(1..=MAX_LP_ITERATIONS).contains(&max_iter) {
        return Err(Error::invalid(
            "max_iter",
            format!("in 1..={MAX_LP_ITERATIONS}"),
            max_iter,
        ));
    }
    Ok(())
}

/// min c'x s.t. A x <= b, A (m, n) dense; the LP must have an optimum (the
/// planner's always has: a bounded trust box and a feasible point).
///
/// Errors: `DimensionMismatch` for inconsistent shapes or an empty A, `NotFinite` for a NaN
/// or infinite entry, `InvalidParameter`
/// for `tol` outside (0, 1e-3] or `max_iter` outside 1..=[`MAX_LP_ITERATIONS`],
/// `NoConvergence` when the residuals do not fall below `tol` within
/// `max_iter` iterations or the normal equations turn singular on the way
/// (an infeasible or unbounded LP ends there), and `Singular` when they
/// cannot be factored at the start (A rank deficient, e.g. a zero column).
pub fn solve_inequality_lp(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    c: &DVector<f64>,
    tol: f64,
    max_iter: usize,
) -> Result<LpSolution> {
    let (m, n) = a.shape();
    if b.len() != m || c.len() != n {
        return Err(Error::shape(
            "b, c",
            format!("({m},) and ({n},) for A ({m}, {n})"),
            format!("({},) and ({},)", b.len(), c.len()),
        ));
    }
    if m == 0 || n == 0 {
        return Err(Error::shape(
            "A",
            "at least one row and one column",
            format!("({m}, {n})"),
        ));
    }
    check_finite("A", a.as_slice())?;
    check_finite("b", b.as_slice())?;
    check_finite("c", c.as_slice())?;
    check_stopping(tol, max_iter)?;
    interior_point(&Dense(a), b, c, tol, max_iter)
}

/// The rows of an LP's A as the interior-point method uses them, each
/// product into a buffer of the caller's (the method allocates its vectors
/// once per LP, not once per operation: for the planner's LPs of a few
/// hundred rows and a handful of variables the allocations were most of an
/// iteration).
trait Rows {
    /// out = A x (m).
    fn mul_into(&self, x: &DVector<f64>, out: &mut DVector<f64>);
    /// out = A' y (n).
    fn tr_mul_into(&self, y: &DVector<f64>, out: &mut DVector<f64>);
    /// The normal equations A' diag(d) A (n x n).
    fn normal(&self, d: &DVector<f64>) -> DMatrix<f64>;
}

/// A dense A.
struct Dense<'a>(&'a DMatrix<f64>);

impl Rows for Dense<'_> {
    fn mul_into(&self, x: &DVector<f64>, out: &mut DVector<f64>) {
        mat_vec(self.0, x.as_slice(), out.as_mut_slice());
    }
    fn tr_mul_into(&self, y: &DVector<f64>, out: &mut DVector<f64>) {
        mat_tr_vec(self.0, y.as_slice(), out.as_mut_slice());
    }
    fn normal(&self, d: &DVector<f64>) -> DMatrix<f64> {
        weighted_gram(self.0, d)
    }
}

/// out = M z for a column-major M (R x k): one axpy per column (a matrix
/// times a vector by nalgebra's `*` on dynamic sizes goes through its
/// blocked matrix-matrix kernel, which packs both operands first).
fn mat_vec(mat: &DMatrix<f64>, z: &[f64], out: &mut [f64]) {
    out.fill(0.0);
    let rows = mat.nrows();
    if rows == 0 {
        return;
    }
    // The columns as plain slices (a column view's own iterator is strided
    // and stays scalar).
    for (col, &zj) in mat.as_slice().chunks_exact(rows).zip(z) {
        for (o, &a) in out[..rows].iter_mut().zip(col) {
            *o += a * zj;
        }
    }
}

/// The dot product of two equal-length slices with four running sums
/// (one sum would wait on each add: the LPs' products are short dots).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    let mut acc = [0.0; 4];
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// out = M' v for a column-major M (R x k): one dot product per column.
fn mat_tr_vec(mat: &DMatrix<f64>, v: &[f64], out: &mut [f64]) {
    let rows = mat.nrows();
    if rows == 0 {
        out.fill(0.0);
        return;
    }
    for (o, col) in out.iter_mut().zip(mat.as_slice().chunks_exact(rows)) {
        *o = dot(col, v);
    }
}

/// The vectors of one interior-point iteration, allocated once per LP.
struct Work {
    /// m-vectors: A x or A dx, the residual A x + s - b, the weights y / s,
    /// the Newton step's w, ds, dy, the predictor's ds, dy, the
    /// complementarity target and 1 / s.
    ax: DVector<f64>,
    r_p: DVector<f64>,
    d: DVector<f64>,
    w: DVector<f64>,
    ds: DVector<f64>,
    dy: DVector<f64>,
    ds_a: DVector<f64>,
    dy_a: DVector<f64>,
    r_c: DVector<f64>,
    inv_s: DVector<f64>,
    /// n-vectors: A' y or A' w, the residual A' y + c, the Newton right-hand side.
    aty: DVector<f64>,
    r_d: DVector<f64>,
    rhs: DVector<f64>,
}

impl Work {
    fn new(m: usize, n: usize) -> Self {
        let (vm, vn) = (|| DVector::zeros(m), || DVector::zeros(n));
        Work {
            ax: vm(),
            r_p: vm(),
            d: vm(),
            w: vm(),
            ds: vm(),
            dy: vm(),
            ds_a: vm(),
            dy_a: vm(),
            r_c: vm(),
            inv_s: vm(),
            aty: vn(),
            r_d: vn(),
            rhs: vn(),
        }
    }
}

/// The method on validated data (m rows, n variables; see the module doc).
fn interior_point<A: Rows>(
    a: &A,
    b: &DVector<f64>,
    c: &DVector<f64>,
    tol: f64,
    max_iter: usize,
) -> Result<LpSolution> {
    let (m, n) = (b.len(), c.len());
    let scale_p = 1.0 + b.amax();
    let scale_d = 1.0 + c.amax();
    // Start at x = 0 with every slack at least 1 and unit multipliers (the
    // method does not need a feasible start: the residuals fall with the steps).
    let mut x = DVector::zeros(n);
    let mut s = b.map(|bi| bi.max(0.0) + 1.0);
    let mut y = DVector::from_element(m, 1.0);
    let mut wk = Work::new(m, n);
    let per_row = 1.0 / m.max(1) as f64;
    for it in 0..max_iter {
        a.mul_into(&x, &mut wk.ax);
        {
            let (r, ax, sv, bv) = (
                wk.r_p.as_mut_slice(),
                &wk.ax.as_slice()[..m],
                &s.as_slice()[..m],
                &b.as_slice()[..m],
            );
            for i in 0..m {
                r[i] = ax[i] + sv[i] - bv[i]; // A x + s - b
            }
        }
        a.tr_mul_into(&y, &mut wk.aty);
        for ((r, &aty), &cj) in wk.r_d.iter_mut().zip(wk.aty.iter()).zip(c.iter()) {
            *r = aty + cj; // A' y + c
        }
        let gap = s.dot(&y);
        let obj = c.dot(&x);
        if wk.r_p.amax() <= tol * scale_p
            && wk.r_d.amax() <= tol.max(DUAL_FLOOR) * scale_d
            && gap <= tol * (1.0 + obj.abs())
        {
            return Ok(LpSolution {
                x,
                y,
                iterations: it,
            });
        }
        let mu = gap * per_row;
        // Normal equations H = A' (Y / S) A, factored once for both solves.
        {
            // 1 / s once: the Newton steps below divide by s four times more.
            let (d, inv, yv, sv) = (
                wk.d.as_mut_slice(),
                &mut wk.inv_s.as_mut_slice()[..m],
                &y.as_slice()[..m],
                &s.as_slice()[..m],
            );
            for i in 0..m {
                inv[i] = 1.0 / sv[i];
                d[i] = yv[i] * inv[i];
            }
        }
        let h = a.normal(&wk.d);
        // Singular at the start: A is rank deficient (the LP has no unique
        // solution to step toward). Later: the iterates are running off (an
        // infeasible or unbounded LP drives some y_i / s_i to 0 or infinity).
        let chol = match factor(h) {
            Ok(ch) => ch,
            Err(e) if it == 0 => return Err(e),
            Err(_) => {
                return Err(Error::NoConvergence {
                    what: "the interior-point LP".into(),
                    detail: format!(
                    "singular normal equations at iteration {it} (an infeasible or unbounded LP?)"
                ),
                })
            }
        };
        // The affine predictor: complementarity target r_c = -S y.
        {
            let (r, sv, yv) = (
                wk.r_c.as_mut_slice(),
                &s.as_slice()[..m],
                &y.as_slice()[..m],
            );
            for i in 0..m {
                r[i] = -(sv[i] * yv[i]);
            }
        }
        newton_step(a, &chol, &s, &y, &mut wk);
        std::mem::swap(&mut wk.ds, &mut wk.ds_a);
        std::mem::swap(&mut wk.dy, &mut wk.dy_a);
        let (ap, ad) = (
            step_to_boundary(&s, &wk.ds_a),
            step_to_boundary(&y, &wk.dy_a),
        );
        let mu_aff: f64 = s
            .iter()
            .zip(wk.ds_a.iter())
            .zip(y.iter().zip(wk.dy_a.iter()))
            .map(|((&si, &dsi), (&yi, &dyi))| (si + ap * dsi) * (yi + ad * dyi))
            .sum::<f64>()
            * per_row;
        let sigma = (mu_aff / mu.max(f64::MIN_POSITIVE)).powi(3).min(1.0);
        // The corrector: centring and the predictor's second-order term.
        let centre = sigma * mu;
        {
            let (r, sv, yv) = (
                wk.r_c.as_mut_slice(),
                &s.as_slice()[..m],
                &y.as_slice()[..m],
            );
            let (dsa, dya) = (&wk.ds_a.as_slice()[..m], &wk.dy_a.as_slice()[..m]);
            for i in 0..m {
                r[i] = -(sv[i] * yv[i]) - dsa[i] * dya[i] + centre;
            }
        }
        let dx = newton_step(a, &chol, &s, &y, &mut wk);
        let ap = (0.995 * step_to_boundary(&s, &wk.ds)).min(1.0);
        let ad = (0.995 * step_to_boundary(&y, &wk.dy)).min(1.0);
        x.axpy(ap, &dx, 1.0);
        s.axpy(ap, &wk.ds, 1.0);
        y.axpy(ad, &wk.dy, 1.0);
        if !(x
            .iter()
            .chain(s.iter())
            .chain(y.iter())
            .all(|v| v.is_finite()))
        {
            break; // diverging (an unbounded or infeasible LP)
        }
    }
    Err(Error::NoConvergence {
        what: "the interior-point LP".into(),
        detail: format!("residuals above tol = {tol:e} after {max_iter} iterations (an infeasible or unbounded LP?)"),
    })
}

/// The Newton step of A x + s = b, A' y + c = 0, S dy + Y ds = r_c (the
/// residuals and r_c in `wk`) by the factored normal equations: dx
/// returned, ds and dy into `wk`.
fn newton_step<A: Rows>(
    a: &A,
    chol: &nalgebra::Cholesky<f64, nalgebra::Dyn>,
    s: &DVector<f64>,
    y: &DVector<f64>,
    wk: &mut Work,
) -> DVector<f64> {
    let m = s.len();
    {
        let (w, rc, yv) = (
            wk.w.as_mut_slice(),
            &wk.r_c.as_slice()[..m],
            &y.as_slice()[..m],
        );
        let (rp, inv) = (&wk.r_p.as_slice()[..m], &wk.inv_s.as_slice()[..m]);
        for i in 0..m {
            w[i] = (rc[i] + yv[i] * rp[i]) * inv[i];
        }
    }
    a.tr_mul_into(&wk.w, &mut wk.aty);
    for ((r, &rd), &aty) in wk.rhs.iter_mut().zip(wk.r_d.iter()).zip(wk.aty.iter()) {
        *r = -rd - aty;
    }
    let dx = chol.solve(&wk.rhs);
    a.mul_into(&dx, &mut wk.ax);
    let (ds, dy) = (
        &mut wk.ds.as_mut_slice()[..m],
        &mut wk.dy.as_mut_slice()[..m],
    );
    let (rp, ax, rc) = (
        &wk.r_p.as_slice()[..m],
        &wk.ax.as_slice()[..m],
        &wk.r_c.as_slice()[..m],
    );
    let (yv, inv) = (&y.as_slice()[..m], &wk.inv_s.as_slice()[..m]);
    for i in 0..m {
        ds[i] = -rp[i] - ax[i];
        dy[i] = (rc[i] - yv[i] * ds[i]) * inv[i];
    }
    dx
}

/// The Cholesky factor of the normal equations, regularized on the diagonal
/// by up to 1e-8 of its largest entry when they are (numerically) singular.
fn factor(h: DMatrix<f64>) -> Result<nalgebra::Cholesky<f64, nalgebra::Dyn>> {
    let singular = || Error::Singular {
        what: "the interior-point LP's normal equations".into(),
    };
    let top = h.diagonal().amax();
    if !(top.is_finite() && top > 0.0) {
        return Err(singular());
    }
    for reg in [0.0, 1e-14, 1e-12, 1e-10, 1e-8] {
        let mut hr = h.clone();
        for i in 0..hr.nrows() {
            hr[(i, i)] += reg * top;
        }
        if let Some(ch) = hr.cholesky() {
            return Ok(ch);
        }
    }
    Err(singular())
}

/// The planner's minimax subproblem in the free coordinates z (k): min r over
/// (z, r) s.t. |h_i + (G N z)_i| <= r for every row i of G (R, p), |(B z)_j|
/// <= delta for every row of the trust box B (nb, k) and r >= 0, with N (p, k)
/// the null basis of the equalities: the LP of [`solve_inequality_lp`] in
/// x = (z, r) with those rows, solved by the same method without forming them
/// ([`Minimax`]: G N is one product of the core, not a round trip through the
/// caller's threaded BLAS, and each pair of opposite rows enters the normal
/// equations once). Returns that LP's solution (x = (z, r)).
///
/// Errors: `DimensionMismatch` for inconsistent shapes, `InvalidParameter` for
/// a `delta` not finite and positive (and `tol`, `max_iter` as there),
/// `NotFinite`, and the method's `NoConvergence` and `Singular`.
pub fn solve_minimax_lp(
    g: &DMatrix<f64>,
    h: &DVector<f64>,
    null_basis: &DMatrix<f64>,
    trust_box: &DMatrix<f64>,
    delta: f64,
    tol: f64,
    max_iter: usize,
) -> Result<LpSolution> {
    let (r, p) = g.shape();
    let k = null_basis.ncols();
    if h.len() != r || null_basis.nrows() != p || trust_box.ncols() != k {
        return Err(Error::shape(
            "h, N, box",
            format!("({r},), ({p}, k) and (nb, k) for G ({r}, {p})"),
            format!(
                "({},), {:?} and {:?}",
                h.len(),
                null_basis.shape(),
                trust_box.shape()
            ),
        ));
    }
    if !(delta.is_finite() && delta > 0.0) {
        return Err(Error::invalid("delta", "finite and > 0", delta));
    }
    check_finite("G", g.as_slice())?;
    check_finite("h", h.as_slice())?;
    check_finite("N", null_basis.as_slice())?;
    check_finite("box", trust_box.as_slice())?;
    check_stopping(tol, max_iter)?;
    let nb = trust_box.nrows();
    let rows = Minimax {
        gn: g * null_basis,
        trust_box,
        diff: std::cell::RefCell::new(vec![0.0; r + nb]),
    };
    let m = 2 * r + 2 * nb + 1;
    let mut b = DVector::zeros(m);
    b.rows_mut(0, r).copy_from(&(-h));
    b.rows_mut(r, r).copy_from(h);
    b.rows_mut(2 * r, 2 * nb).fill(delta);
    let mut c = DVector::zeros(k + 1);
    c[k] = 1.0;
    interior_point(&rows, &b, &c, tol, max_iter)
}

/// The rows of the minimax LP in x = (z, r): (GN, -1), (-GN, -1), (B, 0),
/// (-B, 0), (0, -1) (R, R, nb, nb, 1 rows), used without forming them: each
/// pair of opposite rows enters the normal equations once, with the sum of
/// its two weights (half the product of the dense rows).
struct Minimax<'a> {
    gn: DMatrix<f64>,
    trust_box: &'a DMatrix<f64>,
    /// R + nb numbers for A' y's row differences (y1 - y2, y3 - y4).
    diff: std::cell::RefCell<Vec<f64>>,
}

impl Minimax<'_> {
    /// (R, nb, k).
    fn dims(&self) -> (usize, usize, usize) {
        (self.gn.nrows(), self.trust_box.nrows(), self.gn.ncols())
    }
}

/// M' diag(w) M (w >= 0) for a dense M (R x k): entry by entry for a few
/// columns (k <= [`GRAM_DIRECT`]: the paper's harmonics, k = 4), where the
/// products are tiny and the blocked kernel's packing cost more than they
/// do; otherwise by [`gram`] of the rows scaled by sqrt(w).
fn weighted_gram(mat: &DMatrix<f64>, w: &DVector<f64>) -> DMatrix<f64> {
    let k = mat.ncols();
    if k <= GRAM_DIRECT {
        let mut out = DMatrix::zeros(k, k);
        let mut wa = vec![0.0; mat.nrows()];
        for a in 0..k {
            for ((o, &x), &wi) in wa.iter_mut().zip(mat.column(a).iter()).zip(w.iter()) {
                *o = wi * x;
            }
            for b in a..k {
                let v = dot(&wa, mat.column(b).as_slice());
                out[(a, b)] = v;
                out[(b, a)] = v;
            }
        }
        return out;
    }
    let sq = w.map(f64::sqrt);
    let mut sm = mat.clone();
    for mut col in sm.column_iter_mut() {
        col.component_mul_assign(&sq);
    }
    gram(&sm)
}

/// Up to this many columns [`weighted_gram`] forms each entry as a dot product.
const GRAM_DIRECT: usize = 12;

/// A' A by a blocked matrix product (nalgebra's `*`, matrixmultiply's
/// kernel) instead of `tr_mul`, which forms each entry as its own dot
/// product: for the nonlinear planner's LPs (up to ~2,000 rows x 68 free
/// coefficients, tens of iterations each) this product is most of an LP.
fn gram(a: &DMatrix<f64>) -> DMatrix<f64> {
    a.transpose() * a
}

impl Rows for Minimax<'_> {
    fn mul_into(&self, x: &DVector<f64>, out: &mut DVector<f64>) {
        let (r, nb, k) = self.dims();
        let t = x[k];
        let z = &x.as_slice()[..k];
        let out = out.as_mut_slice();
        let (u, rest) = out.split_at_mut(r);
        let (minus_u, rest) = rest.split_at_mut(r);
        let (v, rest) = rest.split_at_mut(nb);
        let (minus_v, last) = rest.split_at_mut(nb);
        mat_vec(&self.gn, z, u);
        mat_vec(self.trust_box, z, v);
        for (mu, ui) in minus_u.iter_mut().zip(u.iter_mut()) {
            *mu = -*ui - t;
            *ui -= t;
        }
        for (mv, vi) in minus_v.iter_mut().zip(v.iter()) {
            *mv = -vi;
        }
        last[0] = -t;
    }
    fn tr_mul_into(&self, y: &DVector<f64>, out: &mut DVector<f64>) {
        let (r, nb, k) = self.dims();
        let y = y.as_slice();
        let (y1, y2) = (&y[..r], &y[r..2 * r]);
        let (y3, y4) = (&y[2 * r..2 * r + nb], &y[2 * r + nb..2 * r + 2 * nb]);
        // (GN, -1)' y1 + (-GN, -1)' y2 + (B, 0)' y3 + (-B, 0)' y4, the
        // differences formed in the difference buffers (no allocation).
        let mut diff = self.diff.borrow_mut();
        let (dz, db) = diff.split_at_mut(r);
        for ((o, a), b) in dz.iter_mut().zip(y1).zip(y2) {
            *o = a - b;
        }
        for ((o, a), b) in db.iter_mut().zip(y3).zip(y4) {
            *o = a - b;
        }
        let out = out.as_mut_slice();
        mat_tr_vec(&self.gn, dz, &mut out[..k]);
        for (j, o) in out[..k].iter_mut().enumerate() {
            *o += dot(self.trust_box.column(j).as_slice(), db);
        }
        out[k] = -y1.iter().sum::<f64>() - y2.iter().sum::<f64>() - y[2 * r + 2 * nb];
    }
    fn normal(&self, d: &DVector<f64>) -> DMatrix<f64> {
        let (r, nb, k) = self.dims();
        let (d1, d2) = (d.rows(0, r), d.rows(r, r));
        let (d3, d4) = (d.rows(2 * r, nb), d.rows(2 * r + nb, nb));
        let mut h = DMatrix::zeros(k + 1, k + 1);
        let hz = weighted_gram(&self.gn, &(d1 + d2)) + weighted_gram(self.trust_box, &(d3 + d4));
        h.view_mut((0, 0), (k, k)).copy_from(&hz);
        // (GN, -1) d1 and (-GN, -1) d2: the z-r block is GN' (d2 - d1).
        let hzr = self.gn.tr_mul(&(d2 - d1));
        h.view_mut((0, k), (k, 1)).copy_from(&hzr);
        h.view_mut((k, 0), (1, k)).copy_from(&hzr.transpose());
        h[(k, k)] = d1.sum() + d2.sum() + d[2 * r + 2 * nb];
        h
    }
}
