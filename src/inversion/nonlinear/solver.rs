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
#![allow(non_snake_case)]

use nalgebra::DMatrix;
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
        let pb = Problem::new(&self.robot, &self.zd, &self.grid, lin);
        let (sol, lu) = pb
            .solve(warm, &self.opt, self.chord.as_ref(), base)
            .and_then(|r| r.0.samples.check_finite().map(|_| r))
            .map_err(diverged_as_no_convergence)?;
        if lu.is_some() {
            self.chord = lu;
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
