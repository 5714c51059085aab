//! The robot's model (MODEL.md Secs. 2-4), one algorithm a file:
//!
//! - [`params`]: the physical parameters and their checks;
//! - [`modes`]: the clamped-beam assumed modes and their integrals;
//! - [`robot`]: the robot, its constant matrices, the output (3);
//! - `kinematics`: the configuration's kinematics;
//! - `forces`: `M psi'' + H` of (1), the bias forces, the inverse dynamics;
//! - `mass_matrix`: M and the forward dynamics;
//! - `energy`: energies, momenta, centre of mass.

/// Runs `$body` with `$N` (modes per link), `$D` (`5 + 2 N` coordinates) and
/// optionally `$E` (`5 + N`, where link 2's coordinates begin) as
/// constants, so that every loop of the kernels has compile-time bounds and
/// every buffer its exact size on the stack. `n_modes` is validated to 1..=6.
macro_rules! with_sizes {
    ($n:expr, |$N:ident, $D:ident| $body:expr) => {
        with_sizes!($n, |$N, $D, _E| $body)
    };
    ($n:expr, |$N:ident, $D:ident, $E:ident| $body:expr) => {
        match $n {
            1 => {
                const $N: usize = 1;
                const $D: usize = 7;
                const $E: usize = 6;
                $body
            }
            2 => {
                const $N: usize = 2;
                const $D: usize = 9;
                const $E: usize = 7;
                $body
            }
            3 => {
                const $N: usize = 3;
                const $D: usize = 11;
                const $E: usize = 8;
                $body
            }
            4 => {
                const $N: usize = 4;
                const $D: usize = 13;
                const $E: usize = 9;
                $body
            }
            5 => {
                const $N: usize = 5;
                const $D: usize = 15;
                const $E: usize = 10;
                $body
            }
            _ => {
                const $N: usize = 6;
                const $D: usize = 17;
                const $E: usize = 11;
                $body
            }
        }
    };
}

mod energy;
mod forces;
mod kinematics;
mod mass_matrix;
pub mod modes;
pub mod params;
pub mod robot;

pub use crate::linalg::dual::Real;
pub use robot::{Robot, MAX_DOF, TH0, TH1, TH2, X0, Y0};
