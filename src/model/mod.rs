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
        // (N, D, E) for each size; the last row also serves any other n.
        with_sizes!(@rows $n, $N, $D, $E, $body;
            [1, 7, 6], [2, 9, 7], [3, 11, 8], [4, 13, 9], [5, 15, 10]; [6, 17, 11])
    };
    (@rows $n:expr, $N:ident, $D:ident, $E:ident, $body:expr;
        $([$nv:literal, $dv:literal, $ev:literal]),*; [$nl:literal, $dl:literal, $el:literal]) => {
        match $n {
            $($nv => {
                const $N: usize = $nv;
                const $D: usize = $dv;
                const $E: usize = $ev;
                $body
            })*
            _ => {
                const $N: usize = $nl;
                const $D: usize = $dl;
                const $E: usize = $el;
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
