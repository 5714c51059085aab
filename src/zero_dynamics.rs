//! The linearized zero dynamics (6)-(8) of the paper and their split into the
//! non-hyperbolic (station) part and the stable and unstable parts (9)-(10)
//! (MODEL.md Sec. 5).
//!
//! At rest at `psi_ref = (0, 0, 0, theta(y_ref), 0)` the equations are
//! `M_ref psi'' + C psi' + K psi = B u`. Holding `y = y_d` gives
//! `theta = T_y y_d - G q`; the input-free v rows (6) and q rows (7) are
//!
//! ```text
//! M_v1 v'' + M_q1 q'' + M_y1 y_d'' = 0
//! M_v2 v'' + M_q2 q'' + M_q3 q' + M_q4 q + M_y2 y_d'' = 0
//! ```
//!
//! and eliminating v'' gives (8): `qbar' = A qbar + B_z y_d''` with
//! `qbar = (q, q')`, `N = M_q2 - M_v2 M_v1^-1 M_q1`, `E = M_y2 - M_v2 M_v1^-1 M_y1`,
//! `A = [[0, I], [-N^-1 M_q4, -N^-1 M_q3]]`, `B_z = [[0], [-N^-1 E]]`.
//!
//! The invariant subspaces of A come from the matrix sign function
//! ([`crate::linalg::spectral::matrix_sign`]): `P_s = (I - sign A) / 2`
//! projects onto the stable subspace.
//!
//! `J_s` and `J_u` are then diagonalized once, `J = V diag(lambda) V^-1`, with
//! each eigenvector the null vector of `J - lambda I` (inverse iteration), so that
//! the inverse's `e^{J t}` costs one complex exponential per eigenvalue
//! (see [`crate::linalg::spectral::Diagonalization`]); where the decomposition does not reproduce J to
//! `1e-12` relative it is not used and `e^{J t}` falls back to Pade.
#![allow(non_snake_case)]

use std::sync::OnceLock;

use nalgebra::{Complex, DMatrix};

use crate::error::{check_finite, Error, Result};
use crate::linalg::spectral::{eigenvalues, inverse, matrix_sign, range_basis, Diagonalization};
use crate::model::params::RobotParams;
use crate::model::{Robot, TH0, TH1, TH2};

/// Decay of the pre- and post-actuation tails at which the horizon is cut
/// (the inverse and its grids use it; defined here, below both).
pub const TAIL_DECAY: f64 = 1e-6;

/// Largest `|A X - X J| / |A|` (entrywise) accepted for the invariant bases.
pub const INVARIANCE_TOL: f64 = 1e-8;

/// Relative distance from the imaginary axis below which an eigenvalue makes
/// A non-hyperbolic: `|Re lambda| < HYPERBOLIC_TOL * |lambda|max`.
pub const HYPERBOLIC_TOL: f64 = 1e-9;

/// `theta(y) = T_y y`: joint angles for given tip angles when q = 0.
pub fn theta_of_y(y: [f64; 2]) -> [f64; 2] {
    [y[0], y[1] - y[0]]
}

#[derive(Debug, Clone)]
pub struct ZeroDynamics {
    /// The parameters of the robot they were built for (an inverse with
    /// another robot would be silently wrong).
    pub robot_params: RobotParams,
    /// Tip angles of the reference configuration [rad].
    pub y_ref: [f64; 2],
    /// `(0, 0, 0, theta(y_ref), 0)`.
    pub psi_ref: Vec<f64>,
    pub M_ref: DMatrix<f64>,
    pub M_v1: DMatrix<f64>,
    pub M_q1: DMatrix<f64>,
    pub M_y1: DMatrix<f64>,
    pub M_v2: DMatrix<f64>,
    pub M_q2: DMatrix<f64>,
    pub M_q3: DMatrix<f64>,
    pub M_q4: DMatrix<f64>,
    pub M_y2: DMatrix<f64>,
    /// `theta = T_y y_d - G q`.
    pub T_y: DMatrix<f64>,
    pub G: DMatrix<f64>,
    pub N: DMatrix<f64>,
    pub E: DMatrix<f64>,
    /// (8): 2 nq x 2 nq and 2 nq x 2.
    pub A: DMatrix<f64>,
    pub B_z: DMatrix<f64>,
    /// Eigenvalues of A (from a real Schur form).
    pub eigenvalues: Vec<Complex<f64>>,
    /// Orthonormal real bases of the stable and unstable invariant subspaces (9).
    pub X_s: DMatrix<f64>,
    pub X_u: DMatrix<f64>,
    /// (10): `J_s = X_s^T A X_s`, `J_u = X_u^T A X_u`, `[B_s; B_u] = [X_s X_u]^-1 B_z`.
    pub J_s: DMatrix<f64>,
    pub J_u: DMatrix<f64>,
    pub B_s: DMatrix<f64>,
    pub B_u: DMatrix<f64>,
    /// Station from momentum (Sec. 5): `v = S_q q + S_y (y_d - y_d(0))`,
    /// `S_q = -M_v1^-1 M_q1`, `S_y = -M_v1^-1 M_y1`.
    pub S_q: DMatrix<f64>,
    pub S_y: DMatrix<f64>,
    /// `J_s = V diag(lambda) V^-1` and the same for `J_u`, when well conditioned.
    pub diag_s: Option<Diagonalization>,
    pub diag_u: Option<Diagonalization>,
    /// `tail_lengths(TAIL_DECAY)`, computed on first use.
    tails: OnceLock<(f64, f64)>,
}

impl ZeroDynamics {
    /// The linearized zero dynamics at rest at the tip angles `y_ref` [rad].
    /// Fails with `NotHyperbolic` when an eigenvalue of A is on the imaginary axis.
    pub fn new(robot: &Robot, y_ref: [f64; 2]) -> Result<Self> {
        check_finite("y_ref", &y_ref)?;
        let n = robot.n_modes();
        let nq = 2 * n;
        let nd = robot.n_dof();
        let mut psi_ref = vec![0.0; nd];
        let th = theta_of_y(y_ref);
        psi_ref[TH1] = th[0];
        psi_ref[TH2] = th[1];
        let M = robot.mass_matrix(&psi_ref)?;
        let blk = |r: usize, c: usize, nr: usize, nc: usize| M.view((r, c), (nr, nc)).into_owned();
        let M_vv = blk(0, 0, 3, 3);
        let M_vth = blk(0, TH1, 3, 2);
        let M_vq = blk(0, 5, 3, nq);
        let M_qv = blk(5, 0, nq, 3);
        let M_qth = blk(5, TH1, nq, 2);
        let M_qq = blk(5, 5, nq, nq);
        let T_y = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, -1.0, 1.0]);
        // y = D psi  =>  theta = T_y y - G q, G = [[g1^T, 0], [-g1^T, g2^T]].
        let D = robot.output_matrix();
        let mut G = DMatrix::zeros(2, nq);
        for j in 0..nq {
            let d1 = D[(0, 5 + j)];
            let d2 = D[(1, 5 + j)];
            G[(0, j)] = d1;
            G[(1, j)] = d2 - d1;
        }
        // (6): the v rows, M_v1 v'' + M_q1 q'' + M_y1 y_d'' = 0.
        let M_v1 = M_vv;
        let M_q1 = &M_vq - &M_vth * &G;
        let M_y1 = &M_vth * &T_y;
        // (7): the q rows, M_v2 v'' + M_q2 q'' + M_q3 q' + M_q4 q + M_y2 y_d'' = 0.
        let M_v2 = M_qv;
        let M_q2 = &M_qq - &M_qth * &G;
        let M_q3 = robot.damping_matrix().view((5, 5), (nq, nq)).into_owned();
        let M_q4 = robot.stiffness_matrix().view((5, 5), (nq, nq)).into_owned();
        let M_y2 = &M_qth * &T_y;
        // (8): v'' eliminated, qbar' = A qbar + B_z y_d''.
        let Mv1_inv = inverse("M_v1 (station inertia block)", &M_v1)?;
        let N = &M_q2 - &M_v2 * &Mv1_inv * &M_q1;
        let E = &M_y2 - &M_v2 * &Mv1_inv * &M_y1;
        let N_inv = inverse("N (q block of the zero dynamics)", &N)?;
        let mut A = DMatrix::zeros(2 * nq, 2 * nq);
        A.view_mut((0, nq), (nq, nq))
            .copy_from(&DMatrix::identity(nq, nq));
        A.view_mut((nq, 0), (nq, nq)).copy_from(&(-&N_inv * &M_q4));
        A.view_mut((nq, nq), (nq, nq)).copy_from(&(-&N_inv * &M_q3));
        let mut B_z = DMatrix::zeros(2 * nq, 2);
        B_z.view_mut((nq, 0), (nq, 2)).copy_from(&(-&N_inv * &E));

        let eig = eigenvalues(&A)?;
        let lmax = eig.iter().map(|z| z.norm()).fold(0.0, f64::max);
        // The eigenvalue nearest the imaginary axis decides hyperbolicity.
        if let Some(z) = eig.iter().min_by(|a, b| a.re.abs().total_cmp(&b.re.abs())) {
            if z.re.abs() < HYPERBOLIC_TOL * lmax {
                return Err(Error::NotHyperbolic {
                    re: z.re,
                    im: z.im,
                    tol: HYPERBOLIC_TOL,
                });
            }
        }
        let n_s = eig.iter().filter(|z| z.re < 0.0).count();
        let n_u = 2 * nq - n_s;
        let S = matrix_sign(&A)?;
        let I = DMatrix::<f64>::identity(2 * nq, 2 * nq);
        let X_s = if n_s > 0 {
            range_basis(&((&I - &S) * 0.5), n_s)?
        } else {
            DMatrix::zeros(2 * nq, 0)
        };
        let X_u = if n_u > 0 {
            range_basis(&((&I + &S) * 0.5), n_u)?
        } else {
            DMatrix::zeros(2 * nq, 0)
        };
        let J_s = X_s.transpose() * &A * &X_s;
        let J_u = X_u.transpose() * &A * &X_u;
        let mut X = DMatrix::zeros(2 * nq, 2 * nq);
        X.view_mut((0, 0), (2 * nq, n_s)).copy_from(&X_s);
        X.view_mut((0, n_s), (2 * nq, n_u)).copy_from(&X_u);
        let Bt = X.lu().solve(&B_z).ok_or_else(|| Error::Singular {
            what: "[X_s X_u] (invariant bases)".into(),
        })?;
        let B_s = Bt.rows(0, n_s).into_owned();
        let B_u = Bt.rows(n_s, n_u).into_owned();
        let S_q = -&Mv1_inv * &M_q1;
        let S_y = -&Mv1_inv * &M_y1;
        // J_s and J_u have A's stable and unstable eigenvalues.
        let diag_s = Diagonalization::with_eigenvalues(
            &J_s,
            eig.iter().copied().filter(|z| z.re < 0.0).collect(),
        );
        let diag_u = Diagonalization::with_eigenvalues(
            &J_u,
            eig.iter().copied().filter(|z| z.re > 0.0).collect(),
        );
        debug_assert_eq!(TH0, 2);
        let zd = ZeroDynamics {
            robot_params: robot.params.clone(),
            y_ref,
            psi_ref,
            M_ref: M,
            M_v1,
            M_q1,
            M_y1,
            M_v2,
            M_q2,
            M_q3,
            M_q4,
            M_y2,
            T_y,
            G,
            N,
            E,
            A,
            B_z,
            eigenvalues: eig,
            X_s,
            X_u,
            J_s,
            J_u,
            B_s,
            B_u,
            S_q,
            S_y,
            diag_s,
            diag_u,
            tails: OnceLock::new(),
        };
        zd.check_invariant()?;
        Ok(zd)
    }

    /// Refuse a robot other than the one these zero dynamics were built for.
    pub fn check_robot(&self, robot: &Robot) -> Result<()> {
        if self.robot_params != robot.params {
            return Err(Error::invalid(
                "zero dynamics",
                "built from this robot",
                "zero dynamics of a robot with other parameters",
            ));
        }
        Ok(())
    }

    /// The bases X_s, X_u really span invariant subspaces of A: `A X = X J`
    /// to [`INVARIANCE_TOL`] of |A|. (nalgebra's SVD of the projector can
    /// return a singular vector off by 1e-2, which made the inverse silently
    /// wrong; until the split is made robust this turns it into a
    /// ConvergenceError.)
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // a NaN must fail the check too
    fn check_invariant(&self) -> Result<()> {
        let scale = self.A.amax();
        for (name, X, J) in [
            ("stable", &self.X_s, &self.J_s),
            ("unstable", &self.X_u, &self.J_u),
        ] {
            if X.ncols() == 0 {
                continue;
            }
            let r = (&self.A * X - X * J).amax();
            if !(r <= INVARIANCE_TOL * scale) {
                return Err(Error::NoConvergence {
                    what: format!("the {name} invariant subspace of the zero dynamics"),
                    detail: format!(
                        "|A X - X J| = {r:.3e} is {:.1e} of |A| (at most {INVARIANCE_TOL:.0e}): the basis is inaccurate",
                        r / scale
                    ),
                });
            }
        }
        Ok(())
    }

    pub fn n_q(&self) -> usize {
        self.G.ncols()
    }

    /// Slowest decay rates `(sigma_s, sigma_u)` [1/s] of the post- and
    /// pre-actuation tails: `min |Re lambda|` over each part (infinite if empty).
    pub fn decay_rates(&self) -> (f64, f64) {
        let s = self
            .eigenvalues
            .iter()
            .filter(|z| z.re < 0.0)
            .map(|z| -z.re)
            .fold(f64::INFINITY, f64::min);
        let u = self
            .eigenvalues
            .iter()
            .filter(|z| z.re > 0.0)
            .map(|z| z.re)
            .fold(f64::INFINITY, f64::min);
        (s, u)
    }

    /// Tail lengths `(t_pre, t_post)` [s] after which `||e^{-J_u t}||_2` and
    /// `||e^{J_s t}||_2` have fallen below `decay` (and stay there): the
    /// pre- and post-actuation horizon.
    pub fn tail_lengths(&self, decay: f64) -> (f64, f64) {
        // The planner asks for the default horizon on every evaluation.
        if decay == TAIL_DECAY {
            return *self.tails.get_or_init(|| self.compute_tail_lengths(decay));
        }
        self.compute_tail_lengths(decay)
    }

    fn compute_tail_lengths(&self, decay: f64) -> (f64, f64) {
        let tail = |J: &DMatrix<f64>, sign: f64, rate: f64| -> f64 {
            if J.nrows() == 0 || !rate.is_finite() {
                return 0.0;
            }
            let norm_at = |t: f64| (J * (sign * t)).exp().norm(); // Frobenius >= 2-norm
            let mut t = (1.0 / decay).ln() / rate;
            // Non-normal transients: extend until a window of one decay time stays below.
            for _ in 0..200 {
                let w = 1.0 / rate;
                if (0..=8).all(|k| norm_at(t + k as f64 * w / 8.0) <= decay) {
                    break;
                }
                t += 0.5 * w;
            }
            t
        };
        let (rs, ru) = self.decay_rates();
        (tail(&self.J_u, -1.0, ru), tail(&self.J_s, 1.0, rs))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::params::{RobotParams, RootConvention};

    #[test]
    fn diagonalizations_reproduce_the_exponentials() {
        let deg = std::f64::consts::PI / 180.0;
        for (zeta, conv) in [
            (0.01, RootConvention::Chord),
            (0.0, RootConvention::Chord),
            (0.05, RootConvention::Tangent),
        ] {
            let robot = Robot::new(RobotParams {
                zeta,
                root_convention: conv,
                ..Default::default()
            })
            .unwrap();
            let zd = ZeroDynamics::new(&robot, [-2.5 * deg, 92.5 * deg]).unwrap();
            // The inverse only needs the decaying directions: e^{J_s t}, e^{-J_u t}, t >= 0.
            for (J, d, sign) in [(&zd.J_s, &zd.diag_s, 1.0), (&zd.J_u, &zd.diag_u, -1.0)] {
                if J.nrows() == 0 {
                    // The tangent convention is minimum-phase: no unstable part.
                    assert!(d.is_none());
                    continue;
                }
                let d = d.as_ref().expect("distinct, well-conditioned eigenvalues");
                for t in [0.0, 0.01, 0.1, 0.4, 0.9, 2.5, 10.0].map(|t| sign * t) {
                    let pade = (J * t).exp();
                    let err = (d.exp(t) - &pade).norm();
                    assert!(err < 1e-11 * (1.0 + pade.norm()), "{conv:?} t={t}: {err}");
                }
            }
        }
    }

    #[test]
    fn defective_or_repeated_eigenvalues_are_refused() {
        let jordan = DMatrix::from_row_slice(2, 2, &[-1.0, 1.0, 0.0, -1.0]);
        assert!(Diagonalization::new(&jordan).is_none());
        let repeated = DMatrix::from_row_slice(2, 2, &[-2.0, 0.0, 0.0, -2.0]);
        assert!(Diagonalization::new(&repeated).is_none());
        let nearly = DMatrix::from_row_slice(2, 2, &[-1.0, 1.0, 1e-14, -1.0]);
        assert!(Diagonalization::new(&nearly).is_none());
        let fine = DMatrix::from_row_slice(2, 2, &[-1.0, 2.0, -3.0, -1.5]);
        let d = Diagonalization::new(&fine).unwrap();
        assert!((d.exp(0.7) - (&fine * 0.7).exp()).norm() < 1e-14);
    }
}
