//! flexspace_rs: the numerical core of optimal motion planning for a flexible
//! space robot by stable inversion (the paper in `shared/paper/`, pinned down
//! by `shared/design/MODEL.md`).
//!
//! The data flow one way: [`params`] -> [`modes`] -> [`dynamics`] ->
//! [`zero_dynamics`] -> [`inversion`], with [`integrate`], [`control`] and
//! [`simulate`] on the side to verify by simulation; [`batch`] runs many
//! simulations or inversions across the cores. [`python`] is the pyo3
//! boundary and nothing here depends on it.

pub mod batch;
pub mod control;
pub mod dual;
pub mod dynamics;
pub mod error;
pub mod family;
pub mod integrate;
pub mod inversion;
pub mod modes;
pub mod nonlinear_inversion;
pub mod params;
pub mod simulate;
pub mod tracking;
pub mod trajectory;
pub mod zero_dynamics;

#[cfg(feature = "python")]
mod python;

pub use dynamics::Robot;
pub use error::{Error, Result};
pub use params::{RobotParams, RootConvention};
