//! The nonlinear stable inverse of one family at one tf, solved again and
//! again for different coefficients (the planner's trials at a fixed tf):
//! what does not depend on the coefficients is built once, and the banded
//! factorization of the last tangents is kept for chord steps.
//!
//! Per solve, the one-shot [`nonlinear_stable_inverse`](super::nonlinear_stable_inverse)
//! rebuilds the grid operator and evaluates the family's linear inverse at
//! every node; here the linear inverse's node inputs are one product of
//! their exact columns (computed once) with the coefficients. And where the
//! one-shot call iterates Picard/Anderson on `x = g(x)` (~20 steps warm),
//! a solve after a tangent call iterates the chord map
//! `x + (I - g_x(x_ref))^-1 (g(x) - x)` with the tangents' factorization
//! `I - g_x(x_ref)` at the fixed point x_ref they were taken at: it has the
//! same fixed point and contracts at a rate set by the distance to x_ref
//! (2-5 steps for the planner's trial steps). A chord that does not converge
//! within [`CHORD_MAX_ITER`](super::CHORD_MAX_ITER) steps falls back to the plain iteration from the
//! same start, so a solve converges whenever the one-shot call would.
//!
//! A solve without a warm start after a tangent call starts from that
//! call's fixed point moved along its state tangents to the new
//! coefficients (first order: the chord starts O(step^2) from its fixed
//! point, one or two steps fewer than from the old state); when its chord
//! does not converge (a step too long for it), the plain iteration starts
//! from the last solve's state, as it would without the prediction.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use crate::error::{check_finite, Error, Result};
use crate::family::OutputFamily;
use crate::inversion::{linear_inverse, TorqueModel};
use crate::linalg::banded::BandedLu;
use crate::model::Robot;
use crate::zero_dynamics::ZeroDynamics;

use super::fixed_point::{Grid, Problem};
use super::{diverged_as_no_convergence, NonlinearOptions, NonlinearSolution, TangentSolver};

/// Repeated nonlinear stable inverses of one family (kind, ends, tf, size)
/// on one grid, for any coefficients (see the module doc).
pub struct NonlinearSolver {
    robot: Robot,
    zd: ZeroDynamics,
    opt: NonlinearOptions,
    n_c: usize,
    grid: Grid,
    /// The linear inverse's node inputs at the coefficients `c_ref` the
    /// solver was made with (n x n_in, evaluated directly) and their exact
    /// columns (n, n_in, n_c), row-major: the inputs of c are `offset +
    /// columns (c - c_ref)` (the family is affine in c). Taken about c_ref,
    /// not zero: the columns of single basis functions are large and cancel
    /// in their sum, so `columns c` alone leaves rounding of ~1e-13 of the
    /// inputs that the fixed point cannot iterate below; `c - c_ref` is the
    /// planner's short step.
    offset: Vec<f64>,
    columns: Vec<f64>,
    c_ref: Vec<f64>,
    /// The factorization of `I - g_x` the last tangents made.
    chord: Option<BandedLu>,
    /// The last tangents' directions and their direct inputs.
    direct: Option<(DMatrix<f64>, Vec<f64>)>,
    /// The last tangent solve's state, for a start without a warm one.
    predictor: Option<Predictor>,
    /// The last solve's (rho, th0): the start when the predicted one fails.
    last: Option<(Vec<f64>, Vec<f64>)>,
}

/// A solve's state x = (rho, th0) at coefficients `c` with its tangents
/// along the columns of `D`: the first-order start `x + S a` for the
/// coefficients `c + D a` (+ a part outside D's span, not predicted).
struct Predictor {
    c: Vec<f64>,
    x: DVector<f64>,
    /// (D^T D)^-1 D^T: the step's coordinates along D (least squares).
    coords: DMatrix<f64>,
    /// The state tangents, one column per direction.
    S: DMatrix<f64>,
}

impl Predictor {
    fn new(
        c: &[f64],
        sol: &NonlinearSolution,
        D: &DMatrix<f64>,
        states: &[Vec<f64>],
    ) -> Option<Self> {
        let x = DVector::from_iterator(
            sol.rho.len() + sol.th0.len(),
            sol.rho.iter().chain(&sol.th0).copied(),
        );
        let coords = (D.transpose() * D).try_inverse()? * D.transpose();
        let S = DMatrix::from_fn(x.len(), states.len(), |i, j| states[j][i]);
        Some(Predictor {
            c: c.to_vec(),
            x,
            coords,
            S,
        })
    }

    /// The predicted (rho, th0) for c (rho's n n_q entries first).
    fn start(&self, c: &[f64]) -> Vec<f64> {
        let dc = DVector::from_iterator(c.len(), c.iter().zip(&self.c).map(|(a, b)| a - b));
        (&self.x + &self.S * (&self.coords * dc))
            .as_slice()
            .to_vec()
    }
}

impl NonlinearSolver {
    /// The solver of `family`'s members (its coefficients only give the
    /// size) with the options `opt` (grid nodes, tolerance, iterations).
    pub fn new(
        robot: &Robot,
        zd: &ZeroDynamics,
        family: &OutputFamily,
        opt: NonlinearOptions,
    ) -> Result<Self> {
        zd.check_robot(robot)?;
        let (fam, c_ref) = linear_inverse(robot, zd, family, TorqueModel::Linear)?;
        let n_c = fam.n_c();
        let grid = Grid::new(robot, zd, fam.tf(), fam.y0(), &opt, Some(n_c))?;
        let offset = grid.family_inputs(robot, zd, fam.as_ref(), &c_ref)?;
        let columns = grid.family_columns(fam.as_ref(), &DMatrix::identity(n_c, n_c));
        Ok(NonlinearSolver {
            robot: robot.clone(),
            zd: zd.clone(),
            opt,
            n_c,
            grid,
            offset,
            columns,
            c_ref: c_ref.as_slice().to_vec(),
            chord: None,
            direct: None,
            predictor: None,
            last: None,
        })
    }

    /// Flat coefficients the family takes.
    pub fn n_coeffs(&self) -> usize {
        self.n_c
    }

    /// Whether a factorization for chord steps is held.
    pub fn has_chord(&self) -> bool {
        self.chord.is_some()
    }

    /// The solve for the flat coefficients `c` from `warm` (a previous
    /// solution's (rho, th0) on this grid), by chord steps when a tangent
    /// call came before; with `directions` (n_c x p) also the tangents
    /// along them (banded), whose factorization is kept for the next solves.
    /// Without `warm`, after a tangent solve: from that solve's state moved
    /// along its tangents to c (first order: the chord starts O(|c - c_t|^2)
    /// from the fixed point instead of O(|c - c_t|) from c_t's), else cold.
    pub fn solve(
        &mut self,
        c: &[f64],
        warm: Option<(&[f64], &[f64])>,
        directions: Option<&DMatrix<f64>>,
    ) -> Result<NonlinearSolution> {
        if c.len() != self.n_c {
            return Err(Error::shape(
                "coefficients",
                format!("({},)", self.n_c),
                format!("({},)", c.len()),
            ));
        }
        check_finite("coefficients", c)?;
        if let Some(d) = directions {
            if d.nrows() != self.n_c {
                return Err(Error::shape(
                    "directions",
                    format!("({}, p)", self.n_c),
                    format!("({}, {})", d.nrows(), d.ncols()),
                ));
            }
            check_finite("directions", d.as_slice())?;
        }
        let step: Vec<f64> = c.iter().zip(&self.c_ref).map(|(a, b)| a - b).collect();
        let lin = self.apply_columns(
            &self.offset,
            &DMatrix::from_column_slice(self.n_c, 1, &step),
        );
        let base = directions.map(|d| (self.direct_inputs(d), d.ncols(), TangentSolver::Banded));
        let predicted = match (warm, &self.predictor) {
            (None, Some(p)) => Some(p.start(c)),
            _ => None,
        };
        let nr = self.grid.t.len() * self.zd.n_q();
        let pb = Problem::new(&self.robot, &self.zd, &self.grid, lin);
        // A step too long for the predicted start (its chord does not
        // converge): the plain iteration from the last solve's state, as
        // without the prediction.
        let (start, fallback) = match &predicted {
            Some(x) => (
                Some((&x[..nr], &x[nr..])),
                self.last
                    .as_ref()
                    .map(|(r, t)| (r.as_slice(), t.as_slice())),
            ),
            None => (warm, None),
        };
        let (sol, lu) = pb
            .solve(start, &self.opt, self.chord.as_ref(), base, fallback)
            .and_then(|r| r.0.samples.check_finite().map(|_| r))
            .map_err(diverged_as_no_convergence)?;
        self.last = Some((sol.rho.clone(), sol.th0.clone()));
        if let (Some((lu, states)), Some(d)) = (lu, directions) {
            self.chord = Some(lu);
            self.predictor = Predictor::new(c, &sol, d, &states);
        }
        Ok(sol)
    }

    /// The tangents' direct inputs `g_c D` ((n, n_in, p) row-major), kept
    /// for the next tangent solve along the same directions (the planner's
    /// are always the same).
    fn direct_inputs(&mut self, D: &DMatrix<f64>) -> Vec<f64> {
        match &self.direct {
            Some((kept, base)) if kept == D => base.clone(),
            _ => {
                let zero = vec![0.0; self.offset.len() * D.ncols()];
                let base = self.apply_columns(&zero, D);
                self.direct = Some((D.clone(), base.clone()));
                base
            }
        }
    }

    /// `start + columns D` node by node ((n, n_in, p) row-major, p = D's columns).
    fn apply_columns(&self, start: &[f64], D: &DMatrix<f64>) -> Vec<f64> {
        let (nin, n_c, p) = (self.grid.inputs(), self.n_c, D.ncols());
        let mut out = start.to_vec();
        out.par_chunks_mut(nin * p)
            .zip(self.columns.par_chunks(nin * n_c))
            .for_each(|(o, cols)| {
                let B = DMatrix::from_row_slice(nin, n_c, cols) * D;
                for i in 0..nin {
                    for j in 0..p {
                        o[i * p + j] += B[(i, j)];
                    }
                }
            });
        out
    }
}
