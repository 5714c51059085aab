//! flexspace_rs: the numerical core of optimal motion planning for a flexible
//! space robot by stable inversion (the paper in `shared/paper/`, pinned down
//! by `shared/design/MODEL.md`).
//!
//! The data flow one way, one folder per stage:
//!
//! ```text
//! model -> zero_dynamics -> inversion(family) ;  model -> simulate
//! ```
//!
//! - [`model`]: parameters, modes and the equations of motion (1), output (3),
//!   energies and momenta, one algorithm a file;
//! - [`linalg`]: dual numbers, the Van Loan exponential, spectral tools,
//!   GMRES and Anderson mixing (nothing physical);
//! - [`family`]: the desired-output families (harmonic (5), spline): plain
//!   data, samples and rest-to-rest rules;
//! - [`zero_dynamics`]: the linearized zero dynamics (6)-(10), their
//!   hyperbolic split and tail lengths;
//! - [`inversion`]: the stable inverse of each family (11)-(15), the one
//!   struct of inverse samples, and the nonlinear inverse;
//! - [`simulate`]: integrators, controllers, runs and batches;
//! - [`survey`]: the planner's peaks of the bounded signals at one iterate;
//! - [`lp`]: the planner's small dense LPs (its minimax subproblems);
//! - [`limits`]: the caps on memory and work every entry point checks;
//! - [`parallel`]: items across the cores, first error by index;
//! - [`error`]: the one error type;
//! - `python` (feature `python`): the pyo3 boundary; nothing here depends on it.

// Numerical loops index several arrays by the equations' own indices (i, j,
// k of the paper and MODEL.md); iterator chains would hide which is which.
#![allow(clippy::needless_range_loop)]
// `!(x > 0.0)` and the like are written so that NaN fails the check with the
// value, where `x <= 0.0` would let it through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod error;
pub mod family;
pub mod inversion;
pub mod limits;
pub mod linalg;
pub mod lp;
pub mod model;
pub mod parallel;
pub mod simulate;
pub mod survey;
pub mod zero_dynamics;

#[cfg(feature = "python")]
mod python;

pub use error::{Error, Result};
pub use model::params::{RobotParams, RootConvention};
pub use model::Robot;
