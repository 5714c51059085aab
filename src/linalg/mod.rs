//! Linear algebra with nothing physical in it.

pub mod dual;
pub mod expm;
pub mod spectral;
