//! The robot's model: parameters, assumed modes and the nonlinear equations
//! of motion (1) with the output (3), energies and momenta.

pub mod modes;
pub mod params;
pub mod robot;

pub use crate::linalg::dual::Real;
pub use robot::{Robot, MAX_DOF, TH0, TH1, TH2, X0, Y0};
