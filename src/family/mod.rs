//! The desired-output families.

pub mod harmonic;
pub mod spline;

pub use spline::*;
