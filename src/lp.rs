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

/// The largest alpha in (0, 1] with v + alpha dv >= 0 (v > 0).
fn step_to_boundary(v: &DVector<f64>, dv: &DVector<f64>) -> f64 {
    v.iter()
        .zip(dv.iter())
        .filter(|(_, &d)| d < 0.0)
        .map(|(&vi, &d)| -vi / d)
        .fold(1.0, f64::min)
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

/// The rows of an LP's A as the interior-point method uses them.
trait Rows {
    /// A x.
    fn mul(&self, x: &DVector<f64>) -> DVector<f64>;
    /// A' y.
    fn tr_mul(&self, y: &DVector<f64>) -> DVector<f64>;
    /// The normal equations A' diag(d) A (n x n).
    fn normal(&self, d: &DVector<f64>) -> DMatrix<f64>;
}

/// A dense A.
struct Dense<'a>(&'a DMatrix<f64>);

impl Rows for Dense<'_> {
    fn mul(&self, x: &DVector<f64>) -> DVector<f64> {
        self.0 * x
    }
    fn tr_mul(&self, y: &DVector<f64>) -> DVector<f64> {
        self.0.tr_mul(y)
    }
    fn normal(&self, d: &DVector<f64>) -> DMatrix<f64> {
        // sqrt(d) times each column (contiguous: A is column-major).
        let sq = d.map(f64::sqrt);
        let mut sa = self.0.clone();
        for mut col in sa.column_iter_mut() {
            col.component_mul_assign(&sq);
        }
        gram(&sa)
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
    for it in 0..max_iter {
        let r_p = a.mul(&x) + &s - b; // A x + s - b
        let r_d = a.tr_mul(&y) + c; // A' y + c
        let gap = s.dot(&y);
        let obj = c.dot(&x);
        if r_p.amax() <= tol * scale_p
            && r_d.amax() <= tol.max(DUAL_FLOOR) * scale_d
            && gap <= tol * (1.0 + obj.abs())
        {
            return Ok(LpSolution {
                x,
                y,
                iterations: it,
            });
        }
        let mu = gap / m.max(1) as f64;
        // Normal equations H = A' (Y / S) A, factored once for both solves.
        let h = a.normal(&y.component_div(&s));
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
        // The Newton step for the complementarity target r_c (= S dy + Y ds).
        let newton = |r_c: &DVector<f64>| {
            let w = (r_c + y.component_mul(&r_p)).component_div(&s);
            let dx = chol.solve(&(-(&r_d) - a.tr_mul(&w)));
            let ds = -(&r_p) - a.mul(&dx);
            let dy = (r_c - y.component_mul(&ds)).component_div(&s);
            (dx, ds, dy)
        };
        let (_, ds_a, dy_a) = newton(&(-s.component_mul(&y)));
        let (ap, ad) = (step_to_boundary(&s, &ds_a), step_to_boundary(&y, &dy_a));
        let mu_aff = (&s + ap * &ds_a).dot(&(&y + ad * &dy_a)) / m.max(1) as f64;
        let sigma = (mu_aff / mu.max(f64::MIN_POSITIVE)).powi(3).min(1.0);
        let r_c = (-s.component_mul(&y) - ds_a.component_mul(&dy_a)).add_scalar(sigma * mu);
        let (dx, ds, dy) = newton(&r_c);
        let ap = (0.995 * step_to_boundary(&s, &ds)).min(1.0);
        let ad = (0.995 * step_to_boundary(&y, &dy)).min(1.0);
        x += ap * dx;
        s += ap * ds;
        y += ad * dy;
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
}

impl Minimax<'_> {
    /// (R, nb, k).
    fn dims(&self) -> (usize, usize, usize) {
        (self.gn.nrows(), self.trust_box.nrows(), self.gn.ncols())
    }
}

/// M' diag(w) M (w >= 0) for a dense M.
fn weighted_gram(mat: &DMatrix<f64>, w: &DVector<f64>) -> DMatrix<f64> {
    let sq = w.map(f64::sqrt);
    let mut sm = mat.clone();
    for mut col in sm.column_iter_mut() {
        col.component_mul_assign(&sq);
    }
    gram(&sm)
}

/// A' A by a blocked matrix product (nalgebra's `*`, matrixmultiply's
/// kernel) instead of `tr_mul`, which forms each entry as its own dot
/// product: for the nonlinear planner's LPs (up to ~2,000 rows x 68 free
/// coefficients, tens of iterations each) this product is most of an LP.
fn gram(a: &DMatrix<f64>) -> DMatrix<f64> {
    a.transpose() * a
}

impl Rows for Minimax<'_> {
    fn mul(&self, x: &DVector<f64>) -> DVector<f64> {
        let (r, nb, k) = self.dims();
        let z = x.rows(0, k);
        let t = x[k];
        let u = &self.gn * z;
        let v = self.trust_box * z;
        let mut out = DVector::zeros(2 * r + 2 * nb + 1);
        out.rows_mut(0, r).copy_from(&u.add_scalar(-t));
        out.rows_mut(r, r).copy_from(&(-&u).add_scalar(-t));
        out.rows_mut(2 * r, nb).copy_from(&v);
        out.rows_mut(2 * r + nb, nb).copy_from(&(-&v));
        out[2 * r + 2 * nb] = -t;
        out
    }
    fn tr_mul(&self, y: &DVector<f64>) -> DVector<f64> {
        let (r, nb, k) = self.dims();
        let (y1, y2) = (y.rows(0, r), y.rows(r, r));
        let (y3, y4) = (y.rows(2 * r, nb), y.rows(2 * r + nb, nb));
        let mut out = DVector::zeros(k + 1);
        let z = self.gn.tr_mul(&(y1 - y2)) + self.trust_box.tr_mul(&(y3 - y4));
        out.rows_mut(0, k).copy_from(&z);
        out[k] = -y1.sum() - y2.sum() - y[2 * r + 2 * nb];
        out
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
