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
//! The invariant subspaces of A come from the matrix sign function (scaled
//! Newton iteration, LU only), which needs no eigenvectors and no Schur
//! reordering: `P_s = (I - sign A) / 2` projects onto the stable subspace.
#![allow(non_snake_case)]

use nalgebra::{Complex, DMatrix, DVector};

use crate::dynamics::{Robot, TH0, TH1, TH2};
use crate::error::{check_finite, Error, Result};

/// Relative distance from the imaginary axis below which an eigenvalue makes
/// A non-hyperbolic: `|Re lambda| < HYPERBOLIC_TOL * |lambda|max`.
pub const HYPERBOLIC_TOL: f64 = 1e-9;

/// `theta(y) = T_y y`: joint angles for given tip angles when q = 0.
pub fn theta_of_y(y: [f64; 2]) -> [f64; 2] {
    [y[0], y[1] - y[0]]
}

#[derive(Debug, Clone)]
pub struct ZeroDynamics {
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
}

fn inverse(what: &str, m: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    m.clone()
        .try_inverse()
        .ok_or_else(|| Error::Singular { what: what.into() })
}

/// Eigenvalues of a real square matrix via a real Schur form that cannot
/// iterate without end.
pub fn eigenvalues(m: &DMatrix<f64>) -> Result<Vec<Complex<f64>>> {
    let schur = nalgebra::linalg::Schur::try_new(m.clone(), 1e-14, 10_000).ok_or_else(|| {
        Error::NoConvergence {
            what: "Schur decomposition of A".into(),
            detail: "QR iteration exceeded 10000 sweeps".into(),
        }
    })?;
    Ok(schur.complex_eigenvalues().iter().copied().collect())
}

/// The matrix sign function by Newton's iteration with determinant scaling,
/// `S <- (mu S + (mu S)^-1) / 2`, `mu = |det S|^(-1/n)` (Higham, *Functions of
/// Matrices*, Sec. 5.5).
pub fn matrix_sign(a: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = a.nrows();
    let mut s = a.clone();
    for it in 0..100 {
        let lu = s.clone().lu();
        let inv = lu.try_inverse().ok_or_else(|| Error::Singular {
            what: "A (an eigenvalue at zero) in the sign iteration".into(),
        })?;
        let det = lu.determinant().abs();
        let mu = if it < 20 && det.is_finite() && det > 0.0 {
            det.powf(-1.0 / n as f64)
        } else {
            1.0
        };
        let next = (&s * mu + inv / mu) * 0.5;
        let change = (&next - &s).norm();
        let size = next.norm();
        s = next;
        if change <= 1e-13 * size {
            return Ok(s);
        }
    }
    Err(Error::NoConvergence {
        what: "matrix sign iteration".into(),
        detail: "no convergence in 100 Newton steps (A is close to non-hyperbolic)".into(),
    })
}

/// Orthonormal basis of the range of a projector: left singular vectors with
/// singular value > 1/2 (an oblique projector's are 0 or >= 1).
fn range_basis(p: &DMatrix<f64>, rank: usize) -> Result<DMatrix<f64>> {
    let svd = p.clone().svd(true, false);
    let u = svd.u.ok_or_else(|| Error::Singular {
        what: "projector SVD".into(),
    })?;
    let mut idx: Vec<usize> = (0..svd.singular_values.len()).collect();
    idx.sort_by(|&i, &j| svd.singular_values[j].total_cmp(&svd.singular_values[i]));
    let found = svd.singular_values.iter().filter(|&&s| s > 0.5).count();
    if found != rank {
        return Err(Error::NoConvergence {
            what: "invariant subspace".into(),
            detail: format!("projector has rank {found}, eigenvalue count says {rank}"),
        });
    }
    Ok(DMatrix::from_fn(p.nrows(), rank, |r, c| u[(r, idx[c])]))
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
        let M_v1 = M_vv;
        let M_q1 = &M_vq - &M_vth * &G;
        let M_y1 = &M_vth * &T_y;
        let M_v2 = M_qv;
        let M_q2 = &M_qq - &M_qth * &G;
        let M_q3 = robot.damping_matrix().view((5, 5), (nq, nq)).into_owned();
        let M_q4 = robot.stiffness_matrix().view((5, 5), (nq, nq)).into_owned();
        let M_y2 = &M_qth * &T_y;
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
        debug_assert_eq!(TH0, 2);
        Ok(ZeroDynamics {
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
        })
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

    /// The station relation of Sec. 5 applied to `(q, y_d - y_d(0))`.
    pub fn station(&self, q: &DVector<f64>, dy: &DVector<f64>) -> DVector<f64> {
        &self.S_q * q + &self.S_y * dy
    }
}
