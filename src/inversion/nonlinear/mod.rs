//! The nonlinear stable inverse.

mod fixed_point;

pub use fixed_point::*;
