//! Nonlinear stable inversion: the bounded (pre- and post-actuated) solution of
//! the FULL nonlinear zero dynamics of (1) for a desired output, beyond the
//! paper's linearization (Devasia, Chen & Paden, "Nonlinear inversion-based
//! output tracking", IEEE TAC 41(7), 1996: iterate the linear non-causal
//! solution operator on the nonlinear remainder).
//!
//! Holding `y = y_d`, the v and q rows of (1) carry no input. Split them at the
//! reference `psi_ref` of the zero dynamics:
//!
//! ```text
//! [M_ref psi'' + C psi' + K psi]_{v,q} = -R,   R = [(M(psi) - M_ref) psi'' + H(psi, psi')]_{v,q}
//! ```
//!
//! and eliminate v'' as in (8): `qbar' = A qbar + B_z y_d'' + B_r rho`, with
//! `B_r = [0; -N^-1]` and the reduced remainder `rho = R_q - M_v2 M_v1^-1 R_v`.
//! For a given `rho(t)` the bounded solution is the paper's closed form for
//! `y_d''` plus, for `rho`, the stable part integrated forward and the unstable
//! part backward on a uniform grid, with `rho` interpolated by cubics on each
//! step and the step integrals `int_0^h e^{J (h - s)} s^m ds` taken exactly from
//! one augmented matrix exponential (Van Loan). The fixed point `rho = rho(psi(rho))`
//! is found by Picard iteration with Anderson mixing.
//!
//! The station is exact: the generalized momenta of (x0, y0, th0) vanish for a
//! robot that starts at rest, `M_v(psi) psi' = 0` (linear momentum and the
//! angular momentum about the centre of mass), so x0, y0 follow from the fixed
//! centre of mass and th0 from integrating `th0'` along the grid, and v'' from
//! the v rows of (1) themselves. At the fixed point every v and q row of (1)
//! holds at every node; the reported residual is their largest violation.
//!
//! Derivatives with respect to the family's coefficients
//! ([`nonlinear_stable_inverse_with_tangents`]) are the tangent of the fixed
//! point `x = g(x, c)` (x = (rho, th0)): `(I - g_x) dx = g_c d` for each
//! direction d, with `g_x` the grid operator followed by each node's Jacobian
//! of the nonlinear map (central differences in the node's 3 n_q + 7 inputs)
//! and `g_c d` the family's exact linear columns, solved by GMRES.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::inversion::{
    evaluate_family, exponent_window, row_major, FamilyColumns, InverseSamples, TorqueModel,
};
use crate::limits::{check_output_size, MAX_NODES};
use crate::linalg::expm::polynomial_step;
use crate::model::{Robot, MAX_DOF, TH0};
use crate::zero_dynamics::{ZeroDynamics, TAIL_DECAY};

/// Options of the fixed-point iteration.
#[derive(Debug, Clone, Copy)]
pub struct NonlinearOptions {
    /// Target number of grid nodes over the horizon (the spacing divides tf exactly).
    pub nodes: usize,
    /// Stop when the largest v/q-row residual of (1), relative to the largest
    /// elastic force `|K q|`, is below this.
    pub tol: f64,
    pub max_iter: usize,
    /// Anderson memory; 0 is plain Picard.
    pub anderson: usize,
}

impl Default for NonlinearOptions {
    fn default() -> Self {
        NonlinearOptions {
            nodes: 4001,
            tol: 1e-11,
            max_iter: 200,
            anderson: 6,
        }
    }
}

impl NonlinearOptions {
    pub fn validate(&self) -> Result<()> {
        if self.nodes < 16 {
            return Err(Error::invalid("nodes", ">= 16", self.nodes));
        }
        if !(self.tol.is_finite() && self.tol > 0.0) {
            return Err(Error::invalid("tol", "finite and > 0", self.tol));
        }
        if self.max_iter == 0 {
            return Err(Error::invalid("max_iter", ">= 1", self.max_iter));
        }
        if self.anderson > 50 {
            return Err(Error::invalid(
                "anderson",
                "a memory in 0..=50",
                self.anderson,
            ));
        }
        Ok(())
    }
}

/// The nonlinear stable inverse on its grid, with how it converged.
#[derive(Debug, Clone)]
pub struct NonlinearSolution {
    /// Signals at the grid nodes (`t`), same layout as the linear inverse; the
    /// coefficient derivatives (along the directions, `n_c` of them) only from
    /// [`nonlinear_stable_inverse_with_tangents`].
    pub samples: InverseSamples,
    /// The converged remainder rho (nodes x n_q, row-major) and station angle,
    /// to warm-start a neighbouring solve on the same grid.
    pub rho: Vec<f64>,
    pub th0: Vec<f64>,
    pub iterations: usize,
    /// Most iterations any direction's tangent took (0 without tangents).
    pub tangent_iterations: usize,
    /// Relative residual after each iteration.
    pub history: Vec<f64>,
    /// Largest |v row| and |q row| of (1) at the nodes [N, N m].
    pub residual_v: f64,
    pub residual_q: f64,
}

/// A uniform grid of spacing `h = tf / m` covering `[-pre, tf + post]`, with 0
/// and tf on nodes. Returns (t, index of 0, index of tf).
pub fn uniform_grid(tf: f64, pre: f64, post: f64, nodes: usize) -> (Vec<f64>, usize, usize) {
    let span = pre + tf + post;
    let m = ((nodes as f64 - 1.0) * tf / span).round().max(8.0) as usize;
    let h = tf / m as f64;
    let k_pre = (pre / h).ceil() as usize;
    let k_post = (post / h).ceil() as usize;
    let mut t: Vec<f64> = (0..k_pre + m + k_post + 1)
        .map(|k| (k as f64 - k_pre as f64) * h)
        .collect();
    t[k_pre + m] = tf; // m h may miss tf by an ulp
    (t, k_pre, k_pre + m)
}

/// The grid of [`uniform_grid`] checked before anything is allocated: not
/// more than [`MAX_NODES`] nodes, an output of `per_node` values a node
/// within [`crate::limits::MAX_OUTPUT_VALUES`], and each tail, if any, at
/// least 3 steps long (a cubic stencil must fit in it).
pub fn check_grid(tf: f64, pre: f64, post: f64, nodes: usize, per_node: usize) -> Result<()> {
    let span = pre + tf + post;
    let m = ((nodes as f64 - 1.0) * tf / span).round().max(8.0);
    let h = tf / m;
    let (k_pre, k_post) = ((pre / h).ceil(), (post / h).ceil());
    let n = k_pre + m + k_post + 1.0;
    if !(n <= MAX_NODES as f64) {
        return Err(Error::invalid(
            "the nonlinear inverse's grid",
            format!("at most {MAX_NODES} nodes (try method='linear', a longer tf or more damping)"),
            format!("{n:.3e} nodes: step tf/m = {h:.3e} s over tails of {pre:.4} s and {post:.4} s (tf = {tf:e} s)"),
        ));
    }
    check_output_size("directions", &format!("{n} grid nodes"), n, per_node)?;
    for (name, k, len) in [
        ("pre-actuation", k_pre, pre),
        ("post-actuation", k_post, post),
    ] {
        if k > 0.0 && k < 3.0 {
            let need = (3.0 * span / len).ceil() + 1.0;
            return Err(Error::invalid(
                "nodes",
                format!("at least {need:.0} for tf = {tf:e} s (the {name} tail of {len:.3} s needs 3 grid steps)"),
                format!("{nodes}: a step tf/m of {h:.4} s gives it {k:.0}"),
            ));
        }
    }
    Ok(())
}

/// Weights of one step for a cubic through 4 nodes at `x_j` (in units of h,
/// measured in the integration variable): `W_j = int_0^h e^{J(h-s)} L_j(s/h) ds`.
fn cubic_weights(K: &[DMatrix<f64>; 4], h: f64, x: [f64; 4]) -> [DMatrix<f64>; 4] {
    // Lagrange basis coefficients in x: L_j(x) = sum_m a[m][j] x^m.
    let V = DMatrix::from_fn(4, 4, |i, m| x[i].powi(m as i32));
    let a = V.try_inverse().expect("distinct stencil nodes");
    let fact = [1.0, 1.0, 2.0, 6.0];
    std::array::from_fn(|j| {
        let mut w = DMatrix::zeros(K[0].nrows(), K[0].ncols());
        for m in 0..4 {
            // int e^{J(h-s)} (s/h)^m ds = m! h^-m K_m
            w += &K[m] * (a[(m, j)] * fact[m] / h.powi(m as i32));
        }
        w
    })
}

/// `int_0^h L_j(s/h) ds` for the same stencil: scalar quadrature weights.
fn cubic_quadrature(h: f64, x: [f64; 4]) -> [f64; 4] {
    let V = DMatrix::from_fn(4, 4, |i, m| x[i].powi(m as i32));
    let a = V.try_inverse().expect("distinct stencil nodes");
    std::array::from_fn(|j| (0..4).map(|m| a[(m, j)] * h / (m as f64 + 1.0)).sum())
}

/// The first node of the 4-node stencil for step [k, k+1] that stays inside
/// the piece (-inf, 0], [0, tf] or [tf, inf) holding the step.
fn stencil_start(k: usize, n: usize, k0: usize, kf: usize) -> usize {
    let (lo, hi) = if k < k0 {
        (0, k0)
    } else if k < kf {
        (k0, kf)
    } else {
        (kf, n - 1)
    };
    let s = k.saturating_sub(1).max(lo);
    s.min(hi.saturating_sub(3)).max(lo)
}

/// The linear non-causal solution operator on the grid: the bounded solution
/// of `qbar' = A qbar + B_r rho` for a remainder sampled at the nodes. Dense
/// row-major storage: one step is `z_{k+1} = E z_k + W rho[s..s+4]`, the four
/// stencil nodes' remainders being contiguous.
struct RemainderOperator {
    nq: usize,
    ns: usize,
    nu: usize,
    /// `[X_s X_u]` (2 n_q x (n_s + n_u)).
    X: Vec<f64>,
    E_s: Vec<f64>,
    E_u: Vec<f64>,
    /// Per stencil pattern: `[W_0 .. W_3]` (n_s x 4 n_q forward, n_u x 4 n_q backward).
    w_fwd: Vec<Vec<f64>>,
    w_bwd: Vec<Vec<f64>>,
    /// Per step: stencil start and pattern index.
    steps: Vec<(usize, usize)>,
    /// Scalar quadrature per step for th0.
    quad: Vec<(usize, [f64; 4])>,
}

/// `y += sign A x` for a row-major A (y.len() x x.len()).
#[inline]
fn gemv(a: &[f64], x: &[f64], y: &mut [f64], sign: f64) {
    let cols = x.len();
    for (i, yi) in y.iter_mut().enumerate() {
        let row = &a[i * cols..(i + 1) * cols];
        *yi += sign * row.iter().zip(x).map(|(r, v)| r * v).sum::<f64>();
    }
}

impl RemainderOperator {
    fn new(zd: &ZeroDynamics, t: &[f64], k0: usize, kf: usize) -> Result<Self> {
        let nq = zd.n_q();
        let n = t.len();
        let h = t[1] - t[0];
        let N_inv =
            zd.N.clone()
                .try_inverse()
                .ok_or_else(|| Error::Singular { what: "N".into() })?;
        let mut B_r = DMatrix::zeros(2 * nq, nq);
        B_r.view_mut((nq, 0), (nq, nq)).copy_from(&(-N_inv));
        let (ns, nu) = (zd.X_s.ncols(), zd.X_u.ncols());
        let mut X = DMatrix::zeros(2 * nq, ns + nu);
        X.view_mut((0, 0), (2 * nq, ns)).copy_from(&zd.X_s);
        X.view_mut((0, ns), (2 * nq, nu)).copy_from(&zd.X_u);
        let Bt = X.clone().lu().solve(&B_r).ok_or_else(|| Error::Singular {
            what: "[X_s X_u]".into(),
        })?;
        let (Bs, Bu) = (Bt.rows(0, ns).into_owned(), Bt.rows(ns, nu).into_owned());
        let (E_s, Ks) = polynomial_step(&zd.J_s, h);
        let (E_u, Ku) = polynomial_step(&(-&zd.J_u), h);
        let mut steps = Vec::with_capacity(n - 1);
        let mut quad = Vec::with_capacity(n - 1);
        // Weights depend only on the stencil's offset pattern: one set per pattern.
        let (mut offsets, mut w_fwd, mut w_bwd) = (Vec::new(), Vec::new(), Vec::new());
        let side_by_side = |w: [DMatrix<f64>; 4]| {
            let mut m = DMatrix::zeros(w[0].nrows(), 4 * nq);
            for (j, wj) in w.iter().enumerate() {
                m.view_mut((0, j * nq), (wj.nrows(), nq)).copy_from(wj);
            }
            row_major(&m)
        };
        for k in 0..n - 1 {
            let s = stencil_start(k, n, k0, kf);
            let off = s as isize - k as isize;
            let idx = match offsets.iter().position(|&o| o == off) {
                Some(i) => i,
                None => {
                    // Forward: integration variable s = tau - t_k; nodes at (s + j - k) h.
                    let xf: [f64; 4] = std::array::from_fn(|j| (off + j as isize) as f64);
                    // Backward: variable s' = t_{k+1} - tau; nodes at (k + 1 - (s + j)) h.
                    let xb: [f64; 4] = std::array::from_fn(|j| 1.0 - (off + j as isize) as f64);
                    w_fwd.push(side_by_side(cubic_weights(&Ks, h, xf).map(|w| w * &Bs)));
                    w_bwd.push(side_by_side(cubic_weights(&Ku, h, xb).map(|w| w * &Bu)));
                    offsets.push(off);
                    offsets.len() - 1
                }
            };
            steps.push((s, idx));
            let xf: [f64; 4] = std::array::from_fn(|j| (off + j as isize) as f64);
            quad.push((s, cubic_quadrature(h, xf)));
        }
        Ok(RemainderOperator {
            nq,
            ns,
            nu,
            X: row_major(&X),
            E_s: row_major(&E_s),
            E_u: row_major(&E_u),
            w_fwd,
            w_bwd,
            steps,
            quad,
        })
    }

    /// qbar at every node (row-major, n x 2 n_q) for the remainder `rho` (n x n_q).
    fn solve(&self, rho: &[f64], nq: usize) -> Vec<f64> {
        debug_assert_eq!(nq, self.nq);
        let n = self.steps.len() + 1;
        let (ns, nu) = (self.ns, self.nu);
        let stencil = |s: usize| &rho[s * nq..(s + 4) * nq];
        // z = [z_s; z_u] per node.
        let nz = ns + nu;
        let mut z = vec![0.0; n * nz];
        for k in 0..n - 1 {
            let (s, idx) = self.steps[k];
            let (head, tail) = z.split_at_mut((k + 1) * nz);
            let (prev, next) = (&head[k * nz..k * nz + ns], &mut tail[..ns]);
            gemv(&self.E_s, prev, next, 1.0);
            gemv(&self.w_fwd[idx], stencil(s), next, 1.0);
        }
        for k in (0..n - 1).rev() {
            let (s, idx) = self.steps[k];
            let (head, tail) = z.split_at_mut((k + 1) * nz);
            let (next, prev) = (&mut head[k * nz + ns..(k + 1) * nz], &tail[ns..nz]);
            gemv(&self.E_u, prev, next, 1.0);
            gemv(&self.w_bwd[idx], stencil(s), next, -1.0);
        }
        let mut out = vec![0.0; n * 2 * nq];
        for k in 0..n {
            gemv(
                &self.X,
                &z[k * nz..(k + 1) * nz],
                &mut out[k * 2 * nq..(k + 1) * 2 * nq],
                1.0,
            );
        }
        out
    }

    /// Cumulative integral from node 0 of a sampled scalar.
    fn integrate(&self, f: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; f.len()];
        for (k, (s, w)) in self.quad.iter().enumerate() {
            out[k + 1] = out[k] + (0..4).map(|j| w[j] * f[s + j]).sum::<f64>();
        }
        out
    }
}

/// GMRES for `A x = b` from x = 0 (modified Gram-Schmidt Arnoldi, Givens
/// rotations), at most `max_iter` steps or until `|b - A x| <= tol |b|`.
/// Returns x and the steps taken.
fn gmres(
    a: &dyn Fn(&DVector<f64>) -> DVector<f64>,
    b: &DVector<f64>,
    tol: f64,
    max_iter: usize,
) -> (DVector<f64>, usize) {
    let beta = b.norm();
    if !(beta > 0.0) || max_iter == 0 {
        return (DVector::zeros(b.len()), 0);
    }
    let mut V = vec![b / beta];
    let mut H: Vec<Vec<f64>> = Vec::new(); // column j: h_{0..=j+1, j}
    let (mut cs, mut sn): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    let mut g = vec![beta];
    let mut steps = 0;
    for j in 0..max_iter {
        let mut w = a(&V[j]);
        let mut h = Vec::with_capacity(j + 2);
        for v in &V {
            let d = v.dot(&w);
            w.axpy(-d, v, 1.0);
            h.push(d);
        }
        let norm = w.norm();
        h.push(norm);
        // The earlier rotations, then this column's own.
        for i in 0..j {
            let (c, s) = (cs[i], sn[i]);
            let (x, y) = (h[i], h[i + 1]);
            h[i] = c * x + s * y;
            h[i + 1] = -s * x + c * y;
        }
        let r = h[j].hypot(h[j + 1]);
        let (c, s) = if r > 0.0 {
            (h[j] / r, h[j + 1] / r)
        } else {
            (1.0, 0.0)
        };
        h[j] = r;
        h[j + 1] = 0.0;
        cs.push(c);
        sn.push(s);
        g.push(-s * g[j]);
        g[j] *= c;
        H.push(h);
        steps = j + 1;
        if g[j + 1].abs() <= tol * beta || !(norm > 1e-300) {
            break;
        }
        V.push(w / norm);
    }
    // Back-substitute the triangular system H y = g.
    let m = steps;
    let mut y = vec![0.0; m];
    for i in (0..m).rev() {
        let mut acc = g[i];
        for k in i + 1..m {
            acc -= H[k][i] * y[k];
        }
        y[i] = acc / H[i][i];
    }
    let mut x = DVector::zeros(b.len());
    for (k, yk) in y.iter().enumerate() {
        x.axpy(*yk, &V[k], 1.0);
    }
    (x, steps)
}

/// Anderson mixing (type II) for the fixed point x = g(x).
struct Anderson {
    memory: usize,
    dx: Vec<DVector<f64>>,
    df: Vec<DVector<f64>>,
    last: Option<(DVector<f64>, DVector<f64>)>,
}

impl Anderson {
    fn new(memory: usize) -> Self {
        Anderson {
            memory,
            dx: vec![],
            df: vec![],
            last: None,
        }
    }

    /// Next iterate from x and g(x).
    fn step(&mut self, x: DVector<f64>, gx: DVector<f64>) -> DVector<f64> {
        let f = &gx - &x;
        if self.memory == 0 {
            return gx;
        }
        if let Some((x0, f0)) = self.last.take() {
            self.dx.push(&x - x0);
            self.df.push(&f - f0);
            if self.dx.len() > self.memory {
                self.dx.remove(0);
                self.df.remove(0);
            }
        }
        self.last = Some((x.clone(), f.clone()));
        let finite = |v: &DVector<f64>| v.iter().all(|a| a.is_finite());
        if !finite(&f) || !self.df.iter().all(finite) || !self.dx.iter().all(finite) {
            // A diverging iterate: forget the history (an SVD of inf never ends).
            self.dx.clear();
            self.df.clear();
            self.last = None;
            return gx;
        }
        if self.df.is_empty() {
            return gx;
        }
        // gamma = argmin |f - F gamma| by modified Gram-Schmidt on the few
        // columns of F (O(len m^2), dropping columns that add nothing new).
        let m = self.df.len();
        let mut Q: Vec<DVector<f64>> = Vec::with_capacity(m);
        let mut R = DMatrix::zeros(m, m);
        let mut kept = Vec::with_capacity(m);
        let big = self.df.iter().map(|c| c.norm()).fold(0.0, f64::max);
        for (i, col) in self.df.iter().enumerate() {
            let mut v = col.clone();
            for (r, q) in Q.iter().enumerate() {
                let d = q.dot(&v);
                R[(r, i)] = d;
                v.axpy(-d, q, 1.0);
            }
            let norm = v.norm();
            if !(norm > 1e-12 * big) {
                continue;
            }
            R[(Q.len(), i)] = norm;
            Q.push(v / norm);
            kept.push(i);
        }
        if kept.is_empty() {
            return gx;
        }
        // R restricted to the kept columns is upper triangular: back-substitute.
        let rhs: Vec<f64> = Q.iter().map(|q| q.dot(&f)).collect();
        let mut gamma = vec![0.0; m];
        for r in (0..kept.len()).rev() {
            let mut acc = rhs[r];
            for c in r + 1..kept.len() {
                acc -= R[(r, kept[c])] * gamma[kept[c]];
            }
            gamma[kept[r]] = acc / R[(r, kept[r])];
        }
        let mut next = gx;
        for (i, g) in gamma.iter().enumerate() {
            next -= (&self.dx[i] + &self.df[i]) * *g;
        }
        next
    }
}

/// The nonlinear stable inverse of any output family (coefficients `c`) whose
/// exact linear inverse carries the desired output.
pub fn nonlinear_stable_inverse_of(
    robot: &Robot,
    zd: &ZeroDynamics,
    fam: &dyn FamilyColumns,
    c: &DVector<f64>,
    opt: &NonlinearOptions,
    warm: Option<(&[f64], &[f64])>,
) -> Result<NonlinearSolution> {
    fixed_point(robot, zd, fam, c, opt, warm, None)
}

/// [`nonlinear_stable_inverse_of`] with the directional derivatives of its
/// signals along the columns of `directions` (n_c x p) in the flat
/// coefficients: `samples.n_c = p` and `dq_dc`, `dv_dc`, `ddv_dc`, `du_dc` hold
/// them (same layout as the linear inverse's coefficient derivatives).
///
/// They are the exact tangent of the fixed point `x = g(x, c)` (not a
/// difference of solves): `(I - g_x) dx = g_c d`, solved by GMRES, with `g_x` assembled from each node's Jacobian of the nonlinear
/// map (central differences of the node's few inputs, ~1e-9 relative) and the
/// grid operator, and `g_c` from the family's exact linear columns.
pub fn nonlinear_stable_inverse_with_tangents(
    robot: &Robot,
    zd: &ZeroDynamics,
    fam: &dyn FamilyColumns,
    c: &DVector<f64>,
    opt: &NonlinearOptions,
    warm: Option<(&[f64], &[f64])>,
    directions: &DMatrix<f64>,
) -> Result<NonlinearSolution> {
    if directions.nrows() != fam.n_c() {
        return Err(Error::shape(
            "directions",
            format!("({}, p)", fam.n_c()),
            format!("({}, {})", directions.nrows(), directions.ncols()),
        ));
    }
    crate::error::check_finite("directions", directions.as_slice())?;
    fixed_point(robot, zd, fam, c, opt, warm, Some(directions))
}

/// Relative change of the tangent iteration at which it stops (the node
/// Jacobians are good to ~1e-9; the planner needs far less).
pub const TANGENT_TOL: f64 = 1e-8;

/// The map of one node: from its zero-dynamics state, station angle and
/// output, `w = [q, q', q'' (n_q each), th0, y, y', y'' (2 each)]`, to psi,
/// psi', psi'' (station from the vanishing momenta), the reduced remainder rho
/// and the residual of the v and q rows of (1).
struct NodeMap<'a> {
    robot: &'a Robot,
    zd: &'a ZeroDynamics,
    /// `M_v2 M_v1^-1` (n_q x 3), row-major.
    elim: Vec<f64>,
    /// Where the centre of mass stays.
    c_target: [f64; 2],
    /// `T_y` (2 x 2), `G` (2 x n_q), `M_ref` (n_dof x n_dof), row-major.
    T_y: Vec<f64>,
    G: Vec<f64>,
    M_ref: Vec<f64>,
    /// The diagonals of C and K.
    c_diag: Vec<f64>,
    k_diag: Vec<f64>,
}

struct NodeOut {
    psi: [f64; MAX_DOF],
    dpsi: [f64; MAX_DOF],
    ddpsi: [f64; MAX_DOF],
    rho: [f64; MAX_DOF],
    /// The joint torques: the theta rows of (1).
    u: [f64; 2],
    res_v: f64,
    res_q: f64,
    scale: f64,
}

impl<'a> NodeMap<'a> {
    fn new(
        robot: &'a Robot,
        zd: &'a ZeroDynamics,
        elim: &DMatrix<f64>,
        c_target: [f64; 2],
    ) -> Self {
        NodeMap {
            robot,
            zd,
            elim: row_major(elim),
            c_target,
            T_y: row_major(&zd.T_y),
            G: row_major(&zd.G),
            M_ref: row_major(&zd.M_ref),
            c_diag: robot.damping_matrix().diagonal().iter().copied().collect(),
            k_diag: robot
                .stiffness_matrix()
                .diagonal()
                .iter()
                .copied()
                .collect(),
        }
    }

    fn inputs(&self) -> usize {
        3 * self.zd.n_q() + 7
    }

    fn eval(&self, w: &[f64]) -> Result<NodeOut> {
        let robot = self.robot;
        let nq = self.zd.n_q();
        let nd = robot.n_dof();
        let (q, dq, ddq) = (&w[0..nq], &w[nq..2 * nq], &w[2 * nq..3 * nq]);
        let out = |y: &[f64], x: &[f64], i: usize| {
            self.T_y[2 * i] * y[0] + self.T_y[2 * i + 1] * y[1]
                - (0..nq).map(|j| self.G[i * nq + j] * x[j]).sum::<f64>()
        };
        let (y, dy, ddy) = (
            &w[3 * nq + 1..3 * nq + 3],
            &w[3 * nq + 3..3 * nq + 5],
            &w[3 * nq + 5..3 * nq + 7],
        );
        let mut o = NodeOut {
            psi: [0.0; MAX_DOF],
            dpsi: [0.0; MAX_DOF],
            ddpsi: [0.0; MAX_DOF],
            rho: [0.0; MAX_DOF],
            u: [0.0; 2],
            res_v: 0.0,
            res_q: 0.0,
            scale: 0.0,
        };
        o.psi[TH0] = w[3 * nq];
        for i in 0..2 {
            // theta = T_y y - G q and its derivatives.
            o.psi[3 + i] = out(y, q, i);
            o.dpsi[3 + i] = out(dy, dq, i);
            o.ddpsi[3 + i] = out(ddy, ddq, i);
        }
        o.psi[5..nd].copy_from_slice(q);
        o.dpsi[5..nd].copy_from_slice(dq);
        o.ddpsi[5..nd].copy_from_slice(ddq);
        let c = robot.center_of_mass(&o.psi[..nd])?;
        o.psi[0] = self.c_target[0] - c[0];
        o.psi[1] = self.c_target[1] - c[1];
        let M = robot.mass_matrix(&o.psi[..nd])?;
        let lu = nalgebra::Matrix3::from_fn(|i, j| M[(i, j)]).lu();
        let singular = || Error::Singular {
            what: "station block of M".into(),
        };
        // Momentum: M_v psi' = 0 gives the station's rates.
        let b =
            nalgebra::Vector3::from_fn(|i, _| (3..nd).map(|j| M[(i, j)] * o.dpsi[j]).sum::<f64>());
        let dv = -lu.solve(&b).ok_or_else(singular)?;
        o.dpsi[..3].copy_from_slice(dv.as_slice());
        // M psi'' + H with the station's accelerations still zero; its v rows
        // then give them: M_vv v'' = -(M_v,rest psi''_rest + H_v).
        let mut f = [0.0; MAX_DOF];
        robot.inertial_forces_into(&o.psi[..nd], &o.dpsi[..nd], &o.ddpsi[..nd], &mut f[..nd])?;
        let ddv = -lu
            .solve(&nalgebra::Vector3::new(f[0], f[1], f[2]))
            .ok_or_else(singular)?;
        o.ddpsi[..3].copy_from_slice(ddv.as_slice());
        for (i, fi) in f.iter_mut().enumerate().take(nd) {
            *fi += (0..3).map(|j| M[(i, j)] * ddv[j]).sum::<f64>();
        }
        // The remainder R = (M - M_ref) psi'' + H, reduced: rho = R_q - M_v2 M_v1^-1 R_v.
        let mut R = [0.0; MAX_DOF];
        for i in 0..nd {
            R[i] = f[i]
                - (0..nd)
                    .map(|j| self.M_ref[i * nd + j] * o.ddpsi[j])
                    .sum::<f64>();
        }
        for k in 0..nq {
            o.rho[k] = R[5 + k] - (0..3).map(|m| self.elim[k * 3 + m] * R[m]).sum::<f64>();
        }
        // Every row of (1): the v and q rows' residual, the theta rows' torque.
        for i in 0..nd {
            let elastic = self.k_diag[i] * o.psi[i];
            let full = f[i] + self.c_diag[i] * o.dpsi[i] + elastic;
            o.scale = o.scale.max(elastic.abs());
            match i {
                0..=2 => o.res_v = o.res_v.max(full.abs()),
                3 | 4 => o.u[i - 3] = full,
                _ => o.res_q = o.res_q.max(full.abs()),
            }
        }
        Ok(o)
    }

    /// What the tangents follow, `[rho (n_q), th0', v, v', v'' (3 each), u (2)]`.
    fn tangent_outputs(&self, w: &[f64]) -> Result<Vec<f64>> {
        let o = self.eval(w)?;
        let mut out = o.rho[..self.zd.n_q()].to_vec();
        out.push(o.dpsi[TH0]);
        out.extend_from_slice(&o.psi[..3]);
        out.extend_from_slice(&o.dpsi[..3]);
        out.extend_from_slice(&o.ddpsi[..3]);
        out.extend_from_slice(&o.u);
        Ok(out)
    }

    /// Central-difference Jacobian of [`NodeMap::tangent_outputs`] at w, steps
    /// `h`: row-major (n_out x n_in).
    fn jacobian(&self, w: &[f64], h: &[f64]) -> Result<Vec<f64>> {
        let nin = self.inputs();
        let mut jac = Vec::new();
        let mut wp = w.to_vec();
        for i in 0..nin {
            wp[i] = w[i] + h[i];
            let up = self.tangent_outputs(&wp)?;
            wp[i] = w[i] - h[i];
            let down = self.tangent_outputs(&wp)?;
            wp[i] = w[i];
            if jac.is_empty() {
                jac = vec![0.0; up.len() * nin];
            }
            for (r, (a, b)) in up.iter().zip(&down).enumerate() {
                jac[r * nin + i] = (a - b) / (2.0 * h[i]);
            }
        }
        Ok(jac)
    }
}

/// The fixed point `rho = rho(psi(rho))` of the module doc on the uniform grid,
/// with the tangents along `directions` when given.
#[allow(clippy::too_many_arguments)]
fn fixed_point(
    robot: &Robot,
    zd: &ZeroDynamics,
    fam: &dyn FamilyColumns,
    c: &DVector<f64>,
    opt: &NonlinearOptions,
    warm: Option<(&[f64], &[f64])>,
    directions: Option<&DMatrix<f64>>,
) -> Result<NonlinearSolution> {
    opt.validate()?;
    let nq = zd.n_q();
    let nd = robot.n_dof();
    let tf = fam.tf();
    exponent_window(zd, tf)?;
    let (pre, post) = zd.tail_lengths(TAIL_DECAY);
    let per_node = InverseSamples::values_per_time(
        nq,
        nd,
        directions.map_or(0, |d| d.ncols()),
        directions.is_some(),
    );
    check_grid(tf, pre, post, opt.nodes, per_node)?;
    let (t, k0, kf) = uniform_grid(tf, pre, post, opt.nodes);
    let n = t.len();
    let op = RemainderOperator::new(zd, &t, k0, kf)?;
    // The family's exact linear inverse carries y_d''; the grid operator carries rho.
    let lin = evaluate_family(
        robot,
        zd,
        fam,
        c,
        &t,
        TorqueModel::Linear,
        false,
        (t[0], t[n - 1]),
    )?;
    let N_inv =
        zd.N.clone()
            .try_inverse()
            .ok_or_else(|| Error::Singular { what: "N".into() })?;
    let A_low = zd.A.rows(nq, nq).into_owned();
    let Mv1_inv = zd
        .M_v1
        .clone()
        .try_inverse()
        .ok_or_else(|| Error::Singular {
            what: "M_v1".into(),
        })?;
    // The centre of mass stays where it was at rest at y0 with the station at the origin.
    let mut rest = vec![0.0; robot.n_dof()];
    let th_start = crate::zero_dynamics::theta_of_y(fam.y0());
    rest[3] = th_start[0];
    rest[4] = th_start[1];
    let node = NodeMap::new(
        robot,
        zd,
        &(&zd.M_v2 * &Mv1_inv),
        robot.center_of_mass(&rest)?,
    );

    // State of the iteration: rho (n x nq) and th0 (n).
    let mut x = DVector::zeros(n * nq + n);
    if let Some((rho, th0)) = warm {
        if rho.len() != n * nq || th0.len() != n {
            return Err(Error::shape(
                "warm_start (from a solve on the same grid)",
                format!("rho ({n}, {nq}) and th0 ({n},)"),
                format!("{} and {} entries", rho.len(), th0.len()),
            ));
        }
        x.rows_mut(0, n * nq).copy_from_slice(rho);
        x.rows_mut(n * nq, n).copy_from_slice(th0);
    }

    // The inputs of node k's map for the state x: q, q' from the linear
    // inverse plus the operator's response to rho, q'' from (8).
    let node_inputs = |x: &DVector<f64>, qbar_r: &[f64], k: usize| -> Vec<f64> {
        let rho = &x.as_slice()[k * nq..(k + 1) * nq];
        let qb = DVector::from_column_slice(&qbar_r[k * 2 * nq..(k + 1) * 2 * nq]);
        let row = |a: &Vec<f64>, w: usize| DVector::from_column_slice(&a[k * w..(k + 1) * w]);
        let ddq = row(&lin.ddq, nq) + &A_low * &qb - &N_inv * DVector::from_column_slice(rho);
        let mut w = Vec::with_capacity(node.inputs());
        w.extend((row(&lin.q, nq) + qb.rows(0, nq)).iter());
        w.extend((row(&lin.dq, nq) + qb.rows(nq, nq)).iter());
        w.extend(ddq.iter());
        w.push(x[n * nq + k]);
        w.extend_from_slice(&lin.y_d[2 * k..2 * k + 2]);
        w.extend_from_slice(&lin.dy_d[2 * k..2 * k + 2]);
        w.extend_from_slice(&lin.ddy_d[2 * k..2 * k + 2]);
        w
    };

    struct Eval {
        psi: Vec<f64>,
        dpsi: Vec<f64>,
        ddpsi: Vec<f64>,
        u: Vec<f64>,
        rho: Vec<f64>,
        dth0: Vec<f64>,
        res_v: f64,
        res_q: f64,
        scale: f64,
    }
    // One application of the map: (rho, th0) -> psi, psi', psi'' -> new (rho, th0').
    let evaluate = |x: &DVector<f64>| -> Result<Eval> {
        let qbar_r = op.solve(&x.as_slice()[..n * nq], nq);
        let mut e = Eval {
            psi: Vec::with_capacity(n * nd),
            dpsi: Vec::with_capacity(n * nd),
            ddpsi: Vec::with_capacity(n * nd),
            u: Vec::with_capacity(n * 2),
            rho: Vec::with_capacity(n * nq),
            dth0: Vec::with_capacity(n),
            res_v: 0.0,
            res_q: 0.0,
            scale: 0.0,
        };
        for k in 0..n {
            let o = node.eval(&node_inputs(x, &qbar_r, k))?;
            e.res_v = e.res_v.max(o.res_v);
            e.res_q = e.res_q.max(o.res_q);
            e.scale = e.scale.max(o.scale);
            e.rho.extend_from_slice(&o.rho[..nq]);
            e.dth0.push(o.dpsi[TH0]);
            e.psi.extend_from_slice(&o.psi[..nd]);
            e.dpsi.extend_from_slice(&o.dpsi[..nd]);
            e.ddpsi.extend_from_slice(&o.ddpsi[..nd]);
            e.u.extend_from_slice(&o.u);
        }
        Ok(e)
    };

    let mut acc = Anderson::new(opt.anderson);
    let mut history = Vec::new();
    let mut iterations = 0;
    let last = loop {
        let e = evaluate(&x)?;
        let rel = e.res_v.max(e.res_q) / e.scale.max(1e-300);
        history.push(rel);
        // Diverging: the residual is far above the elastic forces, or it grew
        // by orders of magnitude from the best iterate so far.
        let best = history.iter().cloned().fold(f64::INFINITY, f64::min);
        if !rel.is_finite() || rel > 1e3 || (iterations > 3 && rel > 1e6 * best) {
            return Err(Error::NoConvergence {
                what: "nonlinear stable inversion".into(),
                detail: format!("the iteration diverged after {iterations} steps (try a longer tf or a smaller maneuver)"),
            });
        }
        if rel <= opt.tol {
            break e;
        }
        if iterations >= opt.max_iter {
            return Err(Error::NoConvergence {
                what: "nonlinear stable inversion".into(),
                detail: format!(
                    "relative residual {rel:.3e} after {iterations} iterations (tolerance {:.1e})",
                    opt.tol
                ),
            });
        }
        let th0_new = op.integrate(&e.dth0);
        let mut gx = DVector::zeros(n * nq + n);
        gx.rows_mut(0, n * nq).copy_from_slice(&e.rho);
        gx.rows_mut(n * nq, n).copy_from_slice(&th0_new);
        x = acc.step(x, gx);
        iterations += 1;
    };

    // Assemble the signals at the converged state.
    let mut s = InverseSamples {
        t: t.clone(),
        n_q: nq,
        n_dof: nd,
        n_c: 0,
        horizon: (t[0], t[n - 1]),
        y_d: lin.y_d.clone(),
        dy_d: lin.dy_d.clone(),
        ddy_d: lin.ddy_d.clone(),
        ..Default::default()
    };
    for k in 0..n {
        let (p, d, dd) = (
            &last.psi[k * nd..(k + 1) * nd],
            &last.dpsi[k * nd..(k + 1) * nd],
            &last.ddpsi[k * nd..(k + 1) * nd],
        );
        s.q.extend_from_slice(&p[5..]);
        s.dq.extend_from_slice(&d[5..]);
        s.ddq.extend_from_slice(&dd[5..]);
        s.v.extend_from_slice(&p[..3]);
        s.dv.extend_from_slice(&d[..3]);
        s.ddv.extend_from_slice(&dd[..3]);
        s.theta.extend_from_slice(&p[3..5]);
    }
    s.u = last.u;
    s.psi = last.psi;
    s.dpsi = last.dpsi;
    s.ddpsi = last.ddpsi;
    let mut tangent_iterations = 0;
    if let Some(D) = directions {
        let p = D.ncols();
        let qbar_r = op.solve(&x.as_slice()[..n * nq], nq);
        let ws: Vec<Vec<f64>> = (0..n).map(|k| node_inputs(&x, &qbar_r, k)).collect();
        let nin = node.inputs();
        // Steps of the node Jacobians: 1e-6 of each input's largest value on the grid.
        let h: Vec<f64> = (0..nin)
            .map(|i| 1e-6 * ws.iter().map(|w| w[i].abs()).fold(1e-6, f64::max))
            .collect();
        let jac: Vec<Vec<f64>> = ws
            .par_iter()
            .map(|w| node.jacobian(w, &h))
            .collect::<Result<_>>()?;
        // g_c d: each node input's share from the linear inverse, along each
        // direction (q, q' from qbar's columns, q'' from (8), the output's columns).
        let Bz_low = zd.B_z.rows(nq, nq).into_owned();
        let base: Vec<DMatrix<f64>> = t
            .iter()
            .map(|&tk| {
                let Q = fam.qbar_columns(tk) * D;
                let (_, _, Y, dY, ddY) = fam.output_columns(tk);
                let ddY = ddY * D;
                let mut b = DMatrix::zeros(nin, p);
                b.rows_mut(2 * nq, nq)
                    .copy_from(&(&A_low * &Q + &Bz_low * &ddY));
                b.rows_mut(0, 2 * nq).copy_from(&Q);
                b.rows_mut(3 * nq + 1, 2).copy_from(&(Y * D));
                b.rows_mut(3 * nq + 3, 2).copy_from(&(dY * D));
                b.rows_mut(3 * nq + 5, 2).copy_from(&ddY);
                b
            })
            .collect();
        // dx = g_x dx + g_c d, one direction at a time, in parallel: each
        // node's input and output tangents (n_in, n_out) and the GMRES steps.
        // Flat row-major storage; during the solve only the first n_q + 1
        // output rows (rho, th0') are needed.
        let rows = n * nq + n;
        let nout = nq + 12;
        let (A_flat, N_flat) = (row_major(&A_low), row_major(&N_inv));
        let tangent = |j: usize| -> Result<(Vec<(DVector<f64>, DVector<f64>)>, usize)> {
            let base_j: Vec<f64> = base
                .iter()
                .flat_map(|b| b.column(j).iter().copied().collect::<Vec<_>>())
                .collect();
            // Node k's input tangent for the state x, into dw (n_in).
            let input = |x: &[f64], dqbar: &[f64], k: usize, dw: &mut [f64]| {
                dw.copy_from_slice(&base_j[k * nin..(k + 1) * nin]);
                let qb = &dqbar[k * 2 * nq..(k + 1) * 2 * nq];
                for i in 0..2 * nq {
                    dw[i] += qb[i];
                }
                gemv(&A_flat, qb, &mut dw[2 * nq..3 * nq], 1.0);
                gemv(
                    &N_flat,
                    &x[k * nq..(k + 1) * nq],
                    &mut dw[2 * nq..3 * nq],
                    -1.0,
                );
                dw[3 * nq] += x[n * nq + k];
            };
            let apply = |x: &DVector<f64>| -> DVector<f64> {
                let x = x.as_slice();
                let dqbar = op.solve(&x[..n * nq], nq);
                let mut gx = DVector::zeros(rows);
                let mut dth0 = vec![0.0; n];
                let mut dw = vec![0.0; nin];
                let mut o = vec![0.0; nq + 1];
                for k in 0..n {
                    input(x, &dqbar, k, &mut dw);
                    o.iter_mut().for_each(|v| *v = 0.0);
                    gemv(&jac[k][..(nq + 1) * nin], &dw, &mut o, 1.0);
                    gx.rows_mut(k * nq, nq).copy_from_slice(&o[..nq]);
                    dth0[k] = o[nq];
                }
                gx.rows_mut(n * nq, n).copy_from_slice(&op.integrate(&dth0));
                gx
            };
            // Every node's (input, output) tangents at x.
            let nodes_at = |x: &DVector<f64>| -> Vec<(DVector<f64>, DVector<f64>)> {
                let dqbar = op.solve(&x.as_slice()[..n * nq], nq);
                (0..n)
                    .map(|k| {
                        let mut dw = vec![0.0; nin];
                        input(x.as_slice(), &dqbar, k, &mut dw);
                        let mut o = vec![0.0; nout];
                        gemv(&jac[k], &dw, &mut o, 1.0);
                        (DVector::from_vec(dw), DVector::from_vec(o))
                    })
                    .collect()
            };
            // Relative change, the rho and th0 blocks apart (th0 against at
            // least 1e-4 rad per unit step: a direction that hardly turns the
            // station must not wait for rounding).
            let change = |gx: &DVector<f64>, x: &DVector<f64>| {
                [(0, n * nq, 1e-300), (n * nq, n, 1e-4)]
                    .iter()
                    .map(|&(a, len, floor)| {
                        (gx.rows(a, len) - x.rows(a, len)).amax()
                            / gx.rows(a, len).amax().max(floor)
                    })
                    .fold(0.0, f64::max)
            };
            // G is affine, G(x) = T x + G(0): solve (I - T) x = G(0) by GMRES
            // (the plain iteration x <- G(x) need not contract; Anderson with a
            // short memory stalls on the late coefficients), restarted from
            // its last iterate until the change G(x) - x is small blockwise.
            let g0 = apply(&DVector::zeros(rows));
            let op = |v: &DVector<f64>| v - (apply(v) - &g0);
            let mut x = DVector::zeros(rows);
            let mut used = 0;
            loop {
                let gx = apply(&x);
                let rel = change(&gx, &x);
                if rel <= TANGENT_TOL {
                    return Ok((nodes_at(&x), used));
                }
                if used >= opt.max_iter || !rel.is_finite() {
                    return Err(Error::NoConvergence {
                        what: "tangent of the nonlinear stable inverse".into(),
                        detail: format!(
                            "direction {j}: relative change {rel:.1e} after {used} GMRES steps"
                        ),
                    });
                }
                let r = &gx - &x; // = G(0) - (I - T) x
                let (dx, steps) = gmres(&op, &r, 0.1 * TANGENT_TOL, opt.max_iter - used);
                x += dx;
                used += steps.max(1);
            }
        };
        let per_dir = (0..p)
            .into_par_iter()
            .map(tangent)
            .collect::<Result<Vec<_>>>()?;
        tangent_iterations = per_dir.iter().map(|d| d.1).max().unwrap_or(0);
        s.n_c = p;
        // (n, width, p) row-major from the input (dw) or output (o) tangents.
        let gather = |width: usize, row0: usize, input: bool| {
            let mut v = vec![0.0; n * width * p];
            for (j, (nodes, _)) in per_dir.iter().enumerate() {
                for (k, (dw, o)) in nodes.iter().enumerate() {
                    let m = if input { dw } else { o };
                    for i in 0..width {
                        v[(k * width + i) * p + j] = m[row0 + i];
                    }
                }
            }
            v
        };
        s.dq_dc = gather(nq, 0, true);
        s.dv_dc = gather(3, nq + 1, false);
        s.ddv_dc = gather(3, nq + 4, false);
        s.du_dc = gather(2, nq + 10, false);
    }
    let rho = x.as_slice()[..n * nq].to_vec();
    let th0 = x.as_slice()[n * nq..].to_vec();
    Ok(NonlinearSolution {
        samples: s,
        rho,
        th0,
        iterations,
        tangent_iterations,
        history,
        residual_v: last.res_v,
        residual_q: last.res_q,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cubic_weights_integrate_cubics_exactly() {
        let J = DMatrix::from_row_slice(1, 1, &[-2.0]);
        let h = 0.25;
        let (_, K) = polynomial_step(&J, h);
        for x in [
            [-1.0, 0.0, 1.0, 2.0],
            [0.0, 1.0, 2.0, 3.0],
            [-2.0, -1.0, 0.0, 1.0],
        ] {
            let w = cubic_weights(&K, h, x);
            let f = |s: f64| 1.0 - 2.0 * s + 0.5 * s * s * s; // s in seconds
            let got: f64 = (0..4).map(|j| w[j][(0, 0)] * f(x[j] * h)).sum();
            let (gx, gw) = crate::model::modes::gauss_legendre(12);
            let want: f64 = gx
                .iter()
                .zip(&gw)
                .map(|(xi, wi)| {
                    let s = 0.5 * h * (xi + 1.0);
                    (-2.0 * (h - s)).exp() * f(s) * 0.5 * h * wi
                })
                .sum();
            assert!((got - want).abs() < 1e-15, "{got} vs {want}");
        }
    }

    #[test]
    fn grid_has_zero_and_tf_on_nodes() {
        let (t, k0, kf) = uniform_grid(12.24, 1.5, 1.6, 2001);
        assert_eq!(t[k0], 0.0);
        assert_eq!(t[kf], 12.24);
        assert!(t[0] <= -1.5 && *t.last().unwrap() >= 12.24 + 1.6);
        let h = t[1] - t[0];
        assert!(t.windows(2).all(|w| ((w[1] - w[0]) - h).abs() < 1e-12));
    }
}
