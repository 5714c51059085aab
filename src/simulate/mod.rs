//! The robot driven by a torque law, integrated in time: the verification
//! side of the method (does the robot do what the inverse promised?).
//!
//! - [`integrate`]: RK4 (with its step budget) and Dormand-Prince 5(4);
//! - [`control`]: feed-forward torque tables and joint PD laws;
//! - `run`: one simulation ([`simulate`]), its output checked against the cap;
//! - [`batch`]: many simulations in parallel.

pub mod batch;
pub mod control;
pub mod integrate;
mod run;
pub mod tracking;

pub use run::*;
