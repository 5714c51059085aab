//! The nonlinear stable inverse: the bounded solution of the full nonlinear
//! zero dynamics of (1) on a uniform grid, by a fixed point of the linear
//! solution operator on the nonlinear remainder.
//!
//! - [`grid`]: the uniform grid and the remainder's solution operator;
//! - `node_map`: the nonlinear map of one node;
//! - `node_jacobian`: its exact Jacobian by dual numbers;
//! - `fixed_point`: the Picard/Anderson iteration and its tangents (one
//!   banded LU of the linearized fixed point, or GMRES as the reference);
//! - `solver`: repeated solves of one family at one tf, the grid built
//!   once and chord steps with the last tangents' factorization.

mod fixed_point;
pub mod grid;
mod node_jacobian;
mod node_map;
mod solver;

pub use fixed_point::*;
pub use solver::NonlinearSolver;

use nalgebra::DMatrix;

use crate::error::{check_finite, Error, Result};
use crate::family::OutputFamily;
use crate::model::Robot;
use crate::zero_dynamics::ZeroDynamics;

use super::{linear_inverse, TorqueModel};

/// The nonlinear stable inverse of `family` on its grid, using the linear
/// operator of `zd`; with `directions` (n_c x p), also the tangents of every
/// signal along its columns (banded solve). `warm` is a previous solution's
/// (rho, th0) on the same grid. Checks the robot, the exponent window and
/// the grid (size and tails) before allocating; a NaN inside (every input
/// was finite) is reported as a diverged iteration.
pub fn nonlinear_stable_inverse(
    robot: &Robot,
    zd: &ZeroDynamics,
    family: &OutputFamily,
    opt: &NonlinearOptions,
    warm: Option<(&[f64], &[f64])>,
    directions: Option<&DMatrix<f64>>,
) -> Result<NonlinearSolution> {
    let tangents = directions.map(|d| (d, TangentSolver::Banded));
    nonlinear_stable_inverse_by(robot, zd, family, opt, warm, tangents)
}

/// [`nonlinear_stable_inverse`] with the tangents' solver chosen.
pub fn nonlinear_stable_inverse_by(
    robot: &Robot,
    zd: &ZeroDynamics,
    family: &OutputFamily,
    opt: &NonlinearOptions,
    warm: Option<(&[f64], &[f64])>,
    tangents: Option<(&DMatrix<f64>, TangentSolver)>,
) -> Result<NonlinearSolution> {
    zd.check_robot(robot)?;
    if let Some((d, _)) = tangents {
        check_finite("directions", d.as_slice())?;
    }
    let (inv, c) = linear_inverse(robot, zd, family, TorqueModel::Linear)?;
    let sol = nonlinear_stable_inverse_of(robot, zd, inv.as_ref(), &c, opt, warm, tangents);
    sol.and_then(|sol| sol.samples.check_finite().map(|_| sol))
        .map_err(diverged_as_no_convergence)
}

/// Every input was finite: a NaN inside means the iteration ran away.
fn diverged_as_no_convergence(e: Error) -> Error {
    match e {
        Error::NotFinite { what, found } => Error::NoConvergence {
            what: "nonlinear stable inversion".into(),
            detail: format!(
                "the iteration diverged ({what} became {found}); try a longer tf, a smaller maneuver or method='linear'"
            ),
        },
        other => other,
    }
}
