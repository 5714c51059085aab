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
//! of the nonlinear map (exact, by dual numbers in the node's 3 n_q + 7 inputs)
//! and `g_c d` the family's exact linear columns, solved by GMRES.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::inversion::{
    evaluate_family, exponent_window, FamilyColumns, InverseSamples, TorqueModel,
};
use crate::linalg::anderson::Anderson;
use crate::linalg::krylov::gmres;
use crate::linalg::{gemv, row_major};
use crate::model::{Robot, TH0};
use crate::zero_dynamics::{ZeroDynamics, TAIL_DECAY};

use super::grid::{check_grid, uniform_grid, RemainderOperator};
use super::node_map::NodeMap;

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
/// map (exact, forward-mode dual numbers in the node's few inputs) and the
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

/// Relative change of the tangent iteration at which it stops (the planner
/// needs far less).
pub const TANGENT_TOL: f64 = 1e-8;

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
        // Each node's exact Jacobian (dual numbers).
        let jac: Vec<Vec<f64>> = ws
            .par_iter()
            .map(|w| node.jacobian_exact(w))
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
