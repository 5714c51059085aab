//! The nonlinear inverse's uniform grid and its linear solution operator for
//! the remainder: for a given `rho(t)` on the nodes, the bounded solution of
//! `qbar' = A qbar + B_r rho`, the stable part integrated forward and the
//! unstable part backward, with `rho` interpolated by cubics on each step and
//! the step integrals taken exactly ([`crate::linalg::expm::polynomial_step`]).
#![allow(non_snake_case)]

use nalgebra::DMatrix;

use crate::error::{Error, Result};
use crate::limits::{check_output_size, MAX_NODES};
use crate::linalg::expm::polynomial_step;
use crate::linalg::{gemv, row_major};
use crate::zero_dynamics::ZeroDynamics;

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
pub(super) fn cubic_weights(K: &[DMatrix<f64>; 4], h: f64, x: [f64; 4]) -> [DMatrix<f64>; 4] {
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
pub(super) fn cubic_quadrature(h: f64, x: [f64; 4]) -> [f64; 4] {
    let V = DMatrix::from_fn(4, 4, |i, m| x[i].powi(m as i32));
    let a = V.try_inverse().expect("distinct stencil nodes");
    std::array::from_fn(|j| (0..4).map(|m| a[(m, j)] * h / (m as f64 + 1.0)).sum())
}

/// The first node of the 4-node stencil for step [k, k+1] that stays inside
/// the piece (-inf, 0], [0, tf] or [tf, inf) holding the step.
pub(super) fn stencil_start(k: usize, n: usize, k0: usize, kf: usize) -> usize {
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
pub(super) struct RemainderOperator {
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

impl RemainderOperator {
    pub(super) fn new(zd: &ZeroDynamics, t: &[f64], k0: usize, kf: usize) -> Result<Self> {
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
    pub(super) fn solve(&self, rho: &[f64], nq: usize) -> Vec<f64> {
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
    pub(super) fn integrate(&self, f: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; f.len()];
        for (k, (s, w)) in self.quad.iter().enumerate() {
            out[k + 1] = out[k] + (0..4).map(|j| w[j] * f[s + j]).sum::<f64>();
        }
        out
    }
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
