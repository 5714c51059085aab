//! The nonlinear inverse's uniform grid and its linear solution operator for
//! the remainder: for a given `rho(t)` on the nodes, the bounded solution of
//! `qbar' = A qbar + B_r rho`, the stable part integrated forward and the
//! unstable part backward, with `rho` interpolated by cubics on each step and
//! the step integrals taken exactly ([`crate::linalg::expm::polynomial_step`]).
#![allow(non_snake_case)]

use nalgebra::DMatrix;

use crate::error::{Error, Result};
use crate::limits::{check_output_size, MAX_NODES};
use crate::linalg::banded::Banded;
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
#[allow(clippy::neg_cmp_op_on_partial_ord)] // a NaN must fail the check too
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

    /// Unknowns a node holds in the linearized fixed point
    /// ([`RemainderOperator::linearized`]): `[z_s, z_u, th0, rho]`.
    pub(super) fn node_block(&self) -> usize {
        self.ns + self.nu + 1 + self.nq
    }

    /// The linearized fixed point `(I - g_x) dx = r` with the recursions of
    /// [`RemainderOperator::solve`] kept as unknowns, so that it is banded:
    /// node by node, the unknowns `[z_s, z_u, th0, rho]` and the rows
    ///
    /// ```text
    /// z_s,0 = 0,       z_s,k+1 - E_s z_s,k - W_fwd rho[s..s+4] = 0    (forward)
    /// z_u,n-1 = 0,     z_u,k - E_u z_u,k+1 + W_bwd rho[s..s+4] = 0    (backward)
    /// th0_0 = r,       th0_k+1 - th0_k - sum_j w_j (L_th x)_{s+j} = r (running quadrature)
    /// rho_k - (L_rho x)_k = r                                          (the node map)
    /// ```
    ///
    /// where `local[k]` (row-major, (n_q + 1) x node_block) is node k's
    /// Jacobian of its map's (rho, th0') in the node's own unknowns, and
    /// `qbar_k = [X_s X_u] z_k`. Every step's stencil lies within 3 nodes,
    /// so the band is 4 blocks minus one wide on either side.
    pub(super) fn linearized(&self, local: &[Vec<f64>]) -> Banded {
        let (nq, ns, nu) = (self.nq, self.ns, self.nu);
        let b = self.node_block();
        let n = self.steps.len() + 1;
        let (zs, zu, th, rh) = (0, ns, ns + nu, ns + nu + 1);
        let mut a = Banded::zeros(n * b, 4 * b - 1, 4 * b - 1);
        // Row-major (rows x cols) block `m` at (row0, col0), times `sign`.
        let put = |a: &mut Banded, row0: usize, col0: usize, m: &[f64], cols: usize, sign: f64| {
            for (i, row) in m.chunks(cols).enumerate() {
                for (j, &v) in row.iter().enumerate() {
                    if v != 0.0 {
                        a.add(row0 + i, col0 + j, sign * v);
                    }
                }
            }
        };
        // Each pattern's weights per stencil node: [W_0 .. W_3] apart.
        let part = |w: &[f64], j: usize| -> Vec<f64> {
            w.chunks(4 * nq)
                .flat_map(|r| r[j * nq..(j + 1) * nq].to_vec())
                .collect()
        };
        let split: Vec<_> = (self.w_fwd.iter().zip(&self.w_bwd))
            .map(|(f, b)| {
                let f: [Vec<f64>; 4] = std::array::from_fn(|j| part(f, j));
                let b: [Vec<f64>; 4] = std::array::from_fn(|j| part(b, j));
                (f, b)
            })
            .collect();
        for k in 0..n {
            let at = k * b;
            for i in 0..b {
                a.add(at + i, at + i, 1.0);
            }
            // The node map: rho_k - L_rho x_k.
            put(&mut a, at + rh, at, &local[k][..nq * b], b, -1.0);
            if k + 1 < n {
                let (s, idx) = self.steps[k];
                let next = at + b;
                // Forward step k: row z_s,k+1.
                put(&mut a, next + zs, at + zs, &self.E_s, ns, -1.0);
                // Backward step k: row z_u,k.
                put(&mut a, at + zu, next + zu, &self.E_u, nu, -1.0);
                for j in 0..4 {
                    let col = (s + j) * b + rh;
                    put(&mut a, next + zs, col, &split[idx].0[j], nq, -1.0);
                    put(&mut a, at + zu, col, &split[idx].1[j], nq, 1.0);
                    // Row th0_k+1: the quadrature of th0' over step k.
                    let (_, w) = self.quad[k];
                    put(
                        &mut a,
                        next + th,
                        (s + j) * b,
                        &local[s + j][nq * b..],
                        b,
                        -w[j],
                    );
                }
                a.add(next + th, at + th, -1.0);
            }
        }
        a
    }

    /// The right-hand side of [`RemainderOperator::linearized`] (n
    /// node_block x p, row-major) for sources added to the node map's
    /// outputs: `rho_src` (n x n_q x p) to rho and `dth0_src` (n x p) to
    /// th0' (entering th0 through the quadrature).
    pub(super) fn linearized_rhs(&self, rho_src: &[f64], dth0_src: &[f64], p: usize) -> Vec<f64> {
        let (nq, b) = (self.nq, self.node_block());
        let n = self.steps.len() + 1;
        let (th, rh) = (self.ns + self.nu, self.ns + self.nu + 1);
        let mut r = vec![0.0; n * b * p];
        for k in 0..n {
            r[(k * b + rh) * p..(k * b + rh + nq) * p]
                .copy_from_slice(&rho_src[k * nq * p..(k + 1) * nq * p]);
        }
        for (k, (s, w)) in self.quad.iter().enumerate() {
            let row = ((k + 1) * b + th) * p;
            for j in 0..4 {
                for c in 0..p {
                    r[row + c] += w[j] * dth0_src[(s + j) * p + c];
                }
            }
        }
        r
    }

    /// The right-hand side of [`RemainderOperator::linearized`] (one
    /// column) whose solution's (rho, th0) part solves `(I - g_x) dx = r`
    /// for a residual of the fixed point itself, `r = g(x) - x`: `r_rho` (n x
    /// n_q) on the node map's rows, `r_th0` (n) as the running quadrature's
    /// differences (the recursions' rows hold exactly: zero).
    pub(super) fn linearized_residual(&self, r_rho: &[f64], r_th0: &[f64]) -> Vec<f64> {
        let (nq, b) = (self.nq, self.node_block());
        let n = self.steps.len() + 1;
        let (th, rh) = (self.ns + self.nu, self.ns + self.nu + 1);
        let mut r = vec![0.0; n * b];
        for k in 0..n {
            r[k * b + rh..k * b + rh + nq].copy_from_slice(&r_rho[k * nq..(k + 1) * nq]);
            r[k * b + th] = if k == 0 {
                r_th0[0]
            } else {
                r_th0[k] - r_th0[k - 1]
            };
        }
        r
    }

    /// The (rho, th0) part of a solution of [`RemainderOperator::linearized`]
    /// for column `c` of `p`: one state of the fixed point (n n_q + n).
    pub(super) fn linearized_state(&self, sol: &[f64], p: usize, c: usize) -> Vec<f64> {
        let (nq, b) = (self.nq, self.node_block());
        let n = self.steps.len() + 1;
        let (th, rh) = (self.ns + self.nu, self.ns + self.nu + 1);
        let mut x = vec![0.0; n * nq + n];
        for k in 0..n {
            for i in 0..nq {
                x[k * nq + i] = sol[(k * b + rh + i) * p + c];
            }
            x[n * nq + k] = sol[(k * b + th) * p + c];
        }
        x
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
