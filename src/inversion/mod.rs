//! The stable inverse.

mod harmonic;
pub mod nonlinear;

pub use harmonic::*;
