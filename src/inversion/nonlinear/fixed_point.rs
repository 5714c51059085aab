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
//! and `g_c d` the family's exact linear columns. With the grid recursions'
//! states kept as unknowns the system is banded (a step's stencil spans at
//! most 3 nodes either way), so one banded LU and one back-substitution give
//! every direction exactly ([`TangentSolver::Banded`]); GMRES on the
//! eliminated system is kept as the reference ([`TangentSolver::Gmres`]).
//!
//! The steps of [`nonlinear_stable_inverse_of`]: setup ([`Problem::new`]: grid,
//! operator, linear inverse, node map), iteration ([`Problem::iterate`]: Picard
//! with Anderson mixing on `x = g(x)`), sample assembly ([`Problem::samples`])
//! and tangents ([`Problem::tangents`]). They stay in one file (~700 lines
//! with its tests) because they are one algorithm sharing one `Problem`: the
//! tangents differentiate exactly the iteration's discrete map.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::inversion::{
    evaluate_family, exponent_window, FamilyColumns, InverseSamples, TorqueModel,
};
use crate::limits::{MAX_ANDERSON, MIN_NODES};
use crate::linalg::anderson::Anderson;
use crate::linalg::banded::BandedLu;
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
        if self.nodes < MIN_NODES {
            return Err(Error::invalid(
                "nodes",
                format!(">= {MIN_NODES}"),
                self.nodes,
            ));
        }
        if !(self.tol.is_finite() && self.tol > 0.0) {
            return Err(Error::invalid("tol", "finite and > 0", self.tol));
        }
        if self.max_iter == 0 {
            return Err(Error::invalid("max_iter", ">= 1", self.max_iter));
        }
        if self.anderson > MAX_ANDERSON {
            return Err(Error::invalid(
                "anderson",
                format!("a memory in 0..={MAX_ANDERSON}"),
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
    /// Most GMRES steps any direction's tangent took; 1 for the banded
    /// solve (one direct solve for every direction); 0 without tangents.
    pub tangent_iterations: usize,
    /// Relative residual after each iteration.
    pub history: Vec<f64>,
    /// Largest |v row| and |q row| of (1) at the nodes [N, N m].
    pub residual_v: f64,
    pub residual_q: f64,
}

/// How the tangent systems `(I - g_x) dx = g_c d` are solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TangentSolver {
    /// One banded LU of the system with the grid recursions as unknowns
    /// ([`RemainderOperator::linearized`]), then one back-substitution for
    /// all directions: exact to rounding.
    #[default]
    Banded,
    /// Restarted GMRES on the eliminated system, one direction at a time, to
    /// a relative change of [`TANGENT_TOL`] (the reference for the banded
    /// solve).
    Gmres,
}

/// The nonlinear stable inverse of any output family (coefficients `c`) whose
/// exact linear inverse carries the desired output; with `tangents` (the
/// directions, n_c x p, and the solver), also the directional derivatives of
/// its signals along the directions' columns in the flat coefficients:
/// `samples.n_c = p` and `dq_dc`, `dv_dc`, `ddv_dc`, `du_dc` hold them (same
/// layout as the linear inverse's coefficient derivatives).
///
/// They are the exact tangent of the fixed point `x = g(x, c)` (not a
/// difference of solves): `(I - g_x) dx = g_c d`, with `g_x` assembled from
/// each node's Jacobian of the nonlinear map (exact, forward-mode dual
/// numbers in the node's few inputs) and the grid operator, and `g_c` from
/// the family's exact linear columns.
pub fn nonlinear_stable_inverse_of(
    robot: &Robot,
    zd: &ZeroDynamics,
    fam: &(dyn FamilyColumns + Sync),
    c: &DVector<f64>,
    opt: &NonlinearOptions,
    warm: Option<(&[f64], &[f64])>,
    tangents: Option<(&DMatrix<f64>, TangentSolver)>,
) -> Result<NonlinearSolution> {
    if let Some((d, _)) = tangents {
        if d.nrows() != fam.n_c() {
            return Err(Error::shape(
                "directions",
                format!("({}, p)", fam.n_c()),
                format!("({}, {})", d.nrows(), d.ncols()),
            ));
        }
        crate::error::check_finite("directions", d.as_slice())?;
    }
    let grid = Grid::new(
        robot,
        zd,
        fam.tf(),
        fam.y0(),
        opt,
        tangents.map(|(d, _)| d.ncols()),
    )?;
    let pb = Problem::new(robot, zd, &grid, grid.family_inputs(robot, zd, fam, c)?);
    let directions = tangents.map(|(d, solver)| (grid.family_columns(fam, d), d.ncols(), solver));
    Ok(pb.solve(warm, opt, None, directions, None)?.0)
}

/// Relative change of the GMRES tangent iteration at which it stops (the
/// planner needs far less).
pub const TANGENT_TOL: f64 = 1e-8;

/// Most chord steps a solve takes before it falls back to the plain
/// iteration (a chord from a near reference needs 2-5).
pub const CHORD_MAX_ITER: usize = 12;

/// One application of the map (rho, th0) -> psi, psi', psi'' -> new (rho, th0').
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

/// What every solve on one grid shares, whatever the coefficients: the
/// uniform grid over the horizon, the remainder's solution operator, the
/// constant maps of the node inputs and where the centre of mass stays.
pub(super) struct Grid {
    pub(super) t: Vec<f64>,
    nq: usize,
    nd: usize,
    pub(super) op: RemainderOperator,
    A_low: DMatrix<f64>,
    Bz_low: DMatrix<f64>,
    N_inv: DMatrix<f64>,
    /// `M_v2 M_v1^-1` of the node map's momentum elimination.
    elim: DMatrix<f64>,
    /// The centre of mass (at rest at y0 with the station at the origin).
    com: [f64; 2],
}

impl Grid {
    /// The grid of a family over tf starting at rest at `y0` (checked for
    /// size before allocating; `directions` the tangents to be asked for).
    pub(super) fn new(
        robot: &Robot,
        zd: &ZeroDynamics,
        tf: f64,
        y0: [f64; 2],
        opt: &NonlinearOptions,
        directions: Option<usize>,
    ) -> Result<Self> {
        opt.validate()?;
        let nq = zd.n_q();
        let nd = robot.n_dof();
        exponent_window(zd, tf)?;
        let (pre, post) = zd.tail_lengths(TAIL_DECAY);
        let per_node =
            InverseSamples::values_per_time(nq, nd, directions.unwrap_or(0), directions.is_some());
        check_grid(tf, pre, post, opt.nodes, per_node)?;
        let (t, k0, kf) = uniform_grid(tf, pre, post, opt.nodes);
        let op = RemainderOperator::new(zd, &t, k0, kf)?;
        let singular = |what: &str| Error::Singular { what: what.into() };
        let N_inv = zd.N.clone().try_inverse().ok_or_else(|| singular("N"))?;
        let Mv1_inv = zd
            .M_v1
            .clone()
            .try_inverse()
            .ok_or_else(|| singular("M_v1"))?;
        let mut rest = vec![0.0; nd];
        let th_start = crate::zero_dynamics::theta_of_y(y0);
        rest[3] = th_start[0];
        rest[4] = th_start[1];
        Ok(Grid {
            t,
            nq,
            nd,
            op,
            A_low: zd.A.rows(nq, nq).into_owned(),
            Bz_low: zd.B_z.rows(nq, nq).into_owned(),
            N_inv,
            elim: &zd.M_v2 * &Mv1_inv,
            com: robot.center_of_mass(&rest)?,
        })
    }

    /// Inputs a node map takes: `[q, q', q'' (n_q each), th0, y, y', y'' (2 each)]`.
    pub(super) fn inputs(&self) -> usize {
        3 * self.nq + 7
    }

    /// The linear inverse's share of every node's inputs (n x n_in,
    /// row-major; th0's entry zero): q, q', q'' of the linear inverse and the
    /// output.
    fn linear_inputs(&self, lin: &InverseSamples) -> Vec<f64> {
        let (nq, nin) = (self.nq, self.inputs());
        let mut w = Vec::with_capacity(self.t.len() * nin);
        for k in 0..self.t.len() {
            w.extend_from_slice(&lin.q[k * nq..(k + 1) * nq]);
            w.extend_from_slice(&lin.dq[k * nq..(k + 1) * nq]);
            w.extend_from_slice(&lin.ddq[k * nq..(k + 1) * nq]);
            w.push(0.0);
            w.extend_from_slice(&lin.y_d[2 * k..2 * k + 2]);
            w.extend_from_slice(&lin.dy_d[2 * k..2 * k + 2]);
            w.extend_from_slice(&lin.ddy_d[2 * k..2 * k + 2]);
        }
        w
    }

    /// The linear inverse's share of the node inputs for the coefficients c.
    pub(super) fn family_inputs(
        &self,
        robot: &Robot,
        zd: &ZeroDynamics,
        fam: &dyn FamilyColumns,
        c: &DVector<f64>,
    ) -> Result<Vec<f64>> {
        let n = self.t.len();
        let horizon = (self.t[0], self.t[n - 1]);
        let lin = evaluate_family(
            robot,
            zd,
            fam,
            c,
            &self.t,
            TorqueModel::Linear,
            false,
            horizon,
        )?;
        Ok(self.linear_inputs(&lin))
    }

    /// The node inputs' exact linear maps of the coefficients along the
    /// columns of `D` (`g_c d`: q, q' from qbar's columns, q'' from (8), the
    /// output's columns), row-major (n, n_in, p).
    pub(super) fn family_columns(
        &self,
        fam: &(dyn FamilyColumns + Sync),
        D: &DMatrix<f64>,
    ) -> Vec<f64> {
        let (nq, p) = (self.nq, D.ncols());
        let nin = self.inputs();
        let per_node: Vec<Vec<f64>> = self
            .t
            .par_iter()
            .map(|&tk| {
                let Q = fam.qbar_columns(tk) * D;
                let (_, _, Y, dY, ddY) = fam.output_columns(tk);
                let ddY = ddY * D;
                let mut b = DMatrix::zeros(nin, p);
                b.rows_mut(0, 2 * nq).copy_from(&Q);
                b.rows_mut(2 * nq, nq)
                    .copy_from(&(&self.A_low * &Q + &self.Bz_low * &ddY));
                b.rows_mut(3 * nq + 1, 2).copy_from(&(Y * D));
                b.rows_mut(3 * nq + 3, 2).copy_from(&(dY * D));
                b.rows_mut(3 * nq + 5, 2).copy_from(&ddY);
                row_major(&b)
            })
            .collect();
        per_node.concat()
    }
}

/// The banded factorization a tangent solve made (kept for later chord
/// steps) and the state's tangents, one (rho, th0) vector per direction.
type BandedTangents = (BandedLu, Vec<Vec<f64>>);

/// The fixed point `x = g(x)` of the module doc on its grid, x = (rho (n x
/// n_q), th0 (n)), for one set of coefficients: everything the iteration and
/// the tangents share.
pub(super) struct Problem<'a> {
    g: &'a Grid,
    t: &'a [f64],
    nq: usize,
    nd: usize,
    op: &'a RemainderOperator,
    /// The family's exact linear inverse's share of the node inputs (n x
    /// n_in, [`Grid::family_inputs`]): it carries y_d''.
    lin: Vec<f64>,
    A_low: &'a DMatrix<f64>,
    N_inv: &'a DMatrix<f64>,
    node: NodeMap<'a>,
    zd: &'a ZeroDynamics,
}

impl<'a> Problem<'a> {
    /// The problem on `g` for the linear inverse's node inputs `lin`.
    pub(super) fn new(robot: &'a Robot, zd: &'a ZeroDynamics, g: &'a Grid, lin: Vec<f64>) -> Self {
        Problem {
            g,
            t: &g.t,
            nq: g.nq,
            nd: g.nd,
            op: &g.op,
            lin,
            A_low: &g.A_low,
            N_inv: &g.N_inv,
            node: NodeMap::new(robot, zd, &g.elim, g.com),
            zd,
        }
    }

    /// The solve from `warm` (chord steps with `chord` when given), with the
    /// tangents along `directions` (their direct inputs `g_c D`, (n, n_in,
    /// p) row-major, p and the solver) when asked; also the banded
    /// factorization the tangents made, for later chord steps, with the
    /// state's tangents (one (rho, th0) vector per direction). `fallback`:
    /// where the plain iteration starts when the chord's does not converge
    /// (`warm` when not given).
    pub(super) fn solve(
        &self,
        warm: Option<(&[f64], &[f64])>,
        opt: &NonlinearOptions,
        chord: Option<&BandedLu>,
        directions: Option<(Vec<f64>, usize, TangentSolver)>,
        fallback: Option<(&[f64], &[f64])>,
    ) -> Result<(NonlinearSolution, Option<BandedTangents>)> {
        let x0 = self.warm_state(warm)?;
        let plain = fallback.map(|f| self.warm_state(Some(f))).transpose()?;
        let (x, last, iterations, history) = self.converge(x0, opt, chord, plain)?;
        let mut samples = self.samples(&last);
        let (mut tangent_iterations, mut lu) = (0, None);
        if let Some((base, p, solver)) = directions {
            (tangent_iterations, lu) = self.tangents(&x, &base, p, solver, opt, &mut samples)?;
        }
        let n = self.t.len();
        let sol = NonlinearSolution {
            samples,
            rho: x.as_slice()[..n * self.nq].to_vec(),
            th0: x.as_slice()[n * self.nq..].to_vec(),
            iterations,
            tangent_iterations,
            history,
            residual_v: last.res_v,
            residual_q: last.res_q,
        };
        Ok((sol, lu))
    }

    /// The starting state: zero, or a previous solution on the same grid.
    fn warm_state(&self, warm: Option<(&[f64], &[f64])>) -> Result<DVector<f64>> {
        let (n, nq) = (self.t.len(), self.nq);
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
        Ok(x)
    }

    /// The inputs of node k's map for the state x: q, q' from the linear
    /// inverse plus the operator's response `qbar_r` to rho, q'' from (8),
    /// th0 and the output.
    fn node_inputs(&self, x: &DVector<f64>, qbar_r: &[f64], k: usize) -> Vec<f64> {
        let (n, nq) = (self.t.len(), self.nq);
        let nin = self.g.inputs();
        let mut w = self.lin[k * nin..(k + 1) * nin].to_vec();
        let rho = &x.as_slice()[k * nq..(k + 1) * nq];
        let qb = &qbar_r[k * 2 * nq..(k + 1) * 2 * nq];
        for i in 0..2 * nq {
            w[i] += qb[i];
        }
        for m in 0..nq {
            for i in 0..2 * nq {
                w[2 * nq + m] += self.A_low[(m, i)] * qb[i];
            }
            for i in 0..nq {
                w[2 * nq + m] -= self.N_inv[(m, i)] * rho[i];
            }
        }
        w[3 * nq] = x[n * nq + k];
        w
    }

    /// One application of the map at x.
    fn evaluate(&self, x: &DVector<f64>) -> Result<Eval> {
        let (n, nq, nd) = (self.t.len(), self.nq, self.nd);
        let qbar_r = self.op.solve(&x.as_slice()[..n * nq], nq);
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
        let outs: Vec<_> = (0..n)
            .into_par_iter()
            .map(|k| self.node.eval(&self.node_inputs(x, &qbar_r, k)))
            .collect::<Result<_>>()?;
        for o in outs {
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
    }

    /// Iteration: Picard with Anderson mixing from x until the largest v/q
    /// row residual of (1), relative to the largest elastic force, is below
    /// the tolerance. Returns the fixed point, the map's evaluation there,
    /// the iterations and the residual history.
    fn iterate(
        &self,
        mut x: DVector<f64>,
        opt: &NonlinearOptions,
        chord: Option<&BandedLu>,
    ) -> Result<(DVector<f64>, Eval, usize, Vec<f64>)> {
        let (n, nq) = (self.t.len(), self.nq);
        let max_iter = match chord {
            Some(_) => opt.max_iter.min(CHORD_MAX_ITER),
            None => opt.max_iter,
        };
        let mut acc = Anderson::new(opt.anderson);
        let mut history = Vec::new();
        let mut iterations = 0;
        loop {
            let e = self.evaluate(&x)?;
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
                return Ok((x, e, iterations, history));
            }
            if iterations >= max_iter {
                return Err(Error::NoConvergence {
                    what: "nonlinear stable inversion".into(),
                    detail: format!(
                        "relative residual {rel:.3e} after {iterations} iterations (tolerance {:.1e})",
                        opt.tol
                    ),
                });
            }
            let mut gx = DVector::zeros(n * nq + n);
            gx.rows_mut(0, n * nq).copy_from_slice(&e.rho);
            gx.rows_mut(n * nq, n)
                .copy_from_slice(&self.op.integrate(&e.dth0));
            if let Some(lu) = chord {
                // The chord step x + (I - g_x(x_ref))^-1 (g(x) - x): the same
                // fixed point, a map that contracts like Newton's near x_ref.
                let r = &gx - &x;
                let mut rhs = self
                    .op
                    .linearized_residual(&r.as_slice()[..n * nq], &r.as_slice()[n * nq..]);
                lu.solve(&mut rhs, 1);
                gx = &x + DVector::from_vec(self.op.linearized_state(&rhs, 1, 0));
            }
            x = acc.step(x, gx);
            iterations += 1;
        }
    }

    /// [`Problem::iterate`] by chord steps with `chord` (the factored
    /// `I - g_x` of a nearby fixed point on this grid) when given, and by
    /// plain Picard/Anderson from the same start (or from `plain` when
    /// given) when those do not converge within [`CHORD_MAX_ITER`] steps (a
    /// reference too far away).
    fn converge(
        &self,
        x0: DVector<f64>,
        opt: &NonlinearOptions,
        chord: Option<&BandedLu>,
        plain: Option<DVector<f64>>,
    ) -> Result<(DVector<f64>, Eval, usize, Vec<f64>)> {
        if chord.is_some() {
            if let Ok(done) = self.iterate(x0.clone(), opt, chord) {
                return Ok(done);
            }
        }
        self.iterate(plain.unwrap_or(x0), opt, None)
    }

    /// Sample assembly: the signals of the map's evaluation at the fixed
    /// point, split from psi = (v, theta, q) into the linear inverse's layout.
    fn samples(&self, last: &Eval) -> InverseSamples {
        let (t, nd, nq) = (self.t, self.nd, self.nq);
        let nin = self.g.inputs();
        let output = |at: usize| -> Vec<f64> {
            self.lin
                .chunks(nin)
                .flat_map(|w| [w[3 * nq + at], w[3 * nq + at + 1]])
                .collect()
        };
        let mut s = InverseSamples {
            t: t.to_vec(),
            n_q: self.nq,
            n_dof: nd,
            n_c: 0,
            horizon: (t[0], t[t.len() - 1]),
            y_d: output(1),
            dy_d: output(3),
            ddy_d: output(5),
            u: last.u.clone(),
            psi: last.psi.clone(),
            dpsi: last.dpsi.clone(),
            ddpsi: last.ddpsi.clone(),
            ..Default::default()
        };
        // (field, source, psi's entries) per signal.
        let parts: [(&mut Vec<f64>, &Vec<f64>, std::ops::Range<usize>); 7] = [
            (&mut s.v, &last.psi, 0..3),
            (&mut s.dv, &last.dpsi, 0..3),
            (&mut s.ddv, &last.ddpsi, 0..3),
            (&mut s.theta, &last.psi, 3..5),
            (&mut s.q, &last.psi, 5..nd),
            (&mut s.dq, &last.dpsi, 5..nd),
            (&mut s.ddq, &last.ddpsi, 5..nd),
        ];
        for (field, source, range) in parts {
            for node in source.chunks(nd) {
                field.extend_from_slice(&node[range.clone()]);
            }
        }
        s
    }

    /// Tangents: the derivatives of the signals at the fixed point x along
    /// the columns of `D`, into `s` (`n_c`, `dq_dc`, `dv_dc`, `ddv_dc`,
    /// `du_dc`). Returns the most GMRES steps a direction took (1 banded),
    /// and for the banded solver its factorization and the state tangents.
    fn tangents(
        &self,
        x: &DVector<f64>,
        base: &[f64],
        p: usize,
        solver: TangentSolver,
        opt: &NonlinearOptions,
        s: &mut InverseSamples,
    ) -> Result<(usize, Option<BandedTangents>)> {
        let (n, nq) = (self.t.len(), self.nq);
        let nin = self.node.inputs();
        let nout = nq + 12;
        let qbar_r = self.op.solve(&x.as_slice()[..n * nq], nq);
        // Each node's exact Jacobian (dual numbers).
        let jac: Vec<Vec<f64>> = (0..n)
            .into_par_iter()
            .map(|k| self.node.jacobian_exact(&self.node_inputs(x, &qbar_r, k)))
            .collect::<Result<_>>()?;
        let (states, steps, lu) = match solver {
            TangentSolver::Banded => {
                let (states, lu) = self.tangent_states_banded(&jac, base, p)?;
                (states, 1, Some(lu))
            }
            TangentSolver::Gmres => {
                let (states, steps) = self.tangent_states_gmres(&jac, base, p, opt)?;
                (states, steps, None)
            }
        };
        // Per direction, every node's tangents of q (its inputs) and of v,
        // v', v'', u (its outputs), `kept` a node; then gathered into (n,
        // width, p) row-major.
        let kept = nq + 8;
        let per_dir: Vec<Vec<f64>> = states
            .par_iter()
            .enumerate()
            .map(|(j, xj)| {
                let dqbar = self.op.solve(&xj[..n * nq], nq);
                let (mut dw, mut o) = (vec![0.0; nin], vec![0.0; nout]);
                let mut out = Vec::with_capacity(n * kept);
                for k in 0..n {
                    self.input_tangent(base, p, j, xj, &dqbar, k, &mut dw);
                    o.iter_mut().for_each(|v| *v = 0.0);
                    gemv(&jac[k], &dw, &mut o, 1.0);
                    out.extend_from_slice(&dw[..nq]);
                    out.extend_from_slice(&o[nq + 1..nq + 4]);
                    out.extend_from_slice(&o[nq + 4..nq + 7]);
                    out.extend_from_slice(&o[nq + 10..nq + 12]);
                }
                out
            })
            .collect();
        let gather = |width: usize, at: usize| {
            let mut v = vec![0.0; n * width * p];
            for (j, nodes) in per_dir.iter().enumerate() {
                for (k, node) in nodes.chunks(kept).enumerate() {
                    for i in 0..width {
                        v[(k * width + i) * p + j] = node[at + i];
                    }
                }
            }
            v
        };
        s.n_c = p;
        s.dq_dc = gather(nq, 0);
        s.dv_dc = gather(3, nq);
        s.ddv_dc = gather(3, nq + 3);
        s.du_dc = gather(2, nq + 6);
        Ok((steps, lu.map(|lu| (lu, states))))
    }

    /// Node k's input tangent for the state tangent x along direction j
    /// (`dqbar` the operator's response to x's rho), into dw (n_in).
    #[allow(clippy::too_many_arguments)]
    fn input_tangent(
        &self,
        base: &[f64],
        p: usize,
        j: usize,
        x: &[f64],
        dqbar: &[f64],
        k: usize,
        dw: &mut [f64],
    ) {
        let (n, nq) = (self.t.len(), self.nq);
        let nin = dw.len();
        for (i, d) in dw.iter_mut().enumerate() {
            *d = base[(k * nin + i) * p + j];
        }
        let qb = &dqbar[k * 2 * nq..(k + 1) * 2 * nq];
        for i in 0..2 * nq {
            dw[i] += qb[i];
            for m in 0..nq {
                dw[2 * nq + m] += self.A_low[(m, i)] * qb[i];
            }
        }
        for m in 0..nq {
            for i in 0..nq {
                dw[2 * nq + m] -= self.N_inv[(m, i)] * x[k * nq + i];
            }
        }
        dw[3 * nq] += x[n * nq + k];
    }

    /// The state tangents by one banded LU ([`RemainderOperator::linearized`]):
    /// node k's local Jacobian is `jac_k P` with `P` the node's inputs in its
    /// unknowns `[z, th0, rho]` (q, q' = X z; q'' = A_low X z - N^-1 rho), and
    /// the sources are `jac_k` times the direct inputs.
    fn tangent_states_banded(
        &self,
        jac: &[Vec<f64>],
        base: &[f64],
        p: usize,
    ) -> Result<(Vec<Vec<f64>>, BandedLu)> {
        let (n, nq) = (self.t.len(), self.nq);
        let nin = self.node.inputs();
        let b = self.op.node_block();
        let nz = 2 * nq;
        let mut X = DMatrix::zeros(2 * nq, nz);
        let ns = self.zd.X_s.ncols();
        X.columns_mut(0, ns).copy_from(&self.zd.X_s);
        X.columns_mut(ns, nz - ns).copy_from(&self.zd.X_u);
        let mut P = DMatrix::zeros(nin, b);
        P.view_mut((0, 0), (2 * nq, nz)).copy_from(&X);
        P.view_mut((2 * nq, 0), (nq, nz))
            .copy_from(&(self.A_low * &X));
        P.view_mut((2 * nq, nz + 1), (nq, nq))
            .copy_from(&(-self.N_inv));
        P[(3 * nq, nz)] = 1.0;
        let (local, sources): (Vec<Vec<f64>>, Vec<DMatrix<f64>>) = (0..n)
            .into_par_iter()
            .map(|k| {
                let J = DMatrix::from_row_slice(nq + 1, nin, &jac[k][..(nq + 1) * nin]);
                let Bk = DMatrix::from_row_slice(nin, p, &base[k * nin * p..(k + 1) * nin * p]);
                (row_major(&(&J * &P)), &J * Bk)
            })
            .unzip();
        let mut rho_src = Vec::with_capacity(n * nq * p);
        let mut dth0_src = Vec::with_capacity(n * p);
        for m in &sources {
            rho_src.extend_from_slice(&row_major(&m.rows(0, nq).into_owned()));
            dth0_src.extend(m.row(nq).iter());
        }
        let lu = self
            .op
            .linearized(&local)
            .factor()
            .map_err(|col| Error::Singular {
                what: format!("the linearized nonlinear inverse (I - g_x), at unknown {col}"),
            })?;
        let mut sol = self.op.linearized_rhs(&rho_src, &dth0_src, p);
        lu.solve(&mut sol, p);
        let states = (0..p)
            .map(|c| self.op.linearized_state(&sol, p, c))
            .collect();
        Ok((states, lu))
    }

    /// The state tangents by GMRES, one direction at a time: G is affine,
    /// `G(x) = T x + G(0)`; solve `(I - T) x = G(0)` (the plain iteration
    /// x <- G(x) need not contract; Anderson with a short memory stalls on
    /// the late coefficients), restarted from its last iterate until the
    /// change G(x) - x is small blockwise. Returns the most steps taken.
    fn tangent_states_gmres(
        &self,
        jac: &[Vec<f64>],
        base: &[f64],
        p: usize,
        opt: &NonlinearOptions,
    ) -> Result<(Vec<Vec<f64>>, usize)> {
        let (n, nq) = (self.t.len(), self.nq);
        let nin = self.node.inputs();
        let rows = n * nq + n;
        let tangent = |j: usize| -> Result<(Vec<f64>, usize)> {
            let apply = |x: &DVector<f64>| -> DVector<f64> {
                let x = x.as_slice();
                let dqbar = self.op.solve(&x[..n * nq], nq);
                let mut gx = DVector::zeros(rows);
                let mut dth0 = vec![0.0; n];
                let mut dw = vec![0.0; nin];
                let mut o = vec![0.0; nq + 1];
                for k in 0..n {
                    self.input_tangent(base, p, j, x, &dqbar, k, &mut dw);
                    o.iter_mut().for_each(|v| *v = 0.0);
                    gemv(&jac[k][..(nq + 1) * nin], &dw, &mut o, 1.0);
                    gx.rows_mut(k * nq, nq).copy_from_slice(&o[..nq]);
                    dth0[k] = o[nq];
                }
                gx.rows_mut(n * nq, n)
                    .copy_from_slice(&self.op.integrate(&dth0));
                gx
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
            let g0 = apply(&DVector::zeros(rows));
            let op = |v: &DVector<f64>| v - (apply(v) - &g0);
            let mut x = DVector::zeros(rows);
            let mut used = 0;
            loop {
                let gx = apply(&x);
                let rel = change(&gx, &x);
                if rel <= TANGENT_TOL {
                    return Ok((x.as_slice().to_vec(), used));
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
        let steps = per_dir.iter().map(|d| d.1).max().unwrap_or(0);
        Ok((per_dir.into_iter().map(|d| d.0).collect(), steps))
    }
}
