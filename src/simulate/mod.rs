//! The robot driven by a torque law, integrated in time.

pub mod batch;
pub mod control;
pub mod integrate;
mod run;

pub use run::*;
