//! The mass matrix M(psi) (the force map on unit accelerations, lower
//! triangle only) and the forward dynamics `psi'' = M^-1 (B u - H - C psi' -
//! K psi)` by an L D L^T solve with the translation block eliminated.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector};

use crate::error::{check_finite, check_len, Error, Result};
use crate::model::params::MAX_MODES;

use super::kinematics::{Kin, LinkKin, V2};
use super::robot::{Robot, TH0, TH1, TH2, X0, Y0};

impl Robot {
    /// `M(psi)` assembled from each link's reduced inertia (module doc):
    /// with `xi_k = L_k psi'`, `L_k = [J_root; c_k^T; S_k]`,
    ///
    /// ```text
    ///   L^T M_red L = m J_r^T J_r + c w^T + w c^T + h mu_S^T + mu_S h^T + aa c c^T + S^T Phi S,
    ///   w = J_r^T s + S^T chi,  h = J_r^T n,  mu_S = S^T mu,  aa = m2 + q^T Phi q + I_bk,
    /// ```
    ///
    /// each term over the few coordinates it touches, plus the station's `m0`, `I0`.
    /// Only the lower triangle (`j <= i`) is written, which is all the solve
    /// reads; [`Robot::mass_matrix`] mirrors it, so M is exactly symmetric.
    #[inline(always)]
    pub(super) fn mass_matrix_lower<const N: usize, const D: usize, const E: usize>(
        &self,
        kin: &Kin<f64, N>,
        m: &mut [[f64; D]; D],
    ) {
        let pr = &self.params;
        m[X0][X0] = pr.station_mass;
        m[Y0][Y0] = pr.station_mass;
        m[TH0][TH0] = pr.station_inertia;
        let drp = V2::new(-kin.rp.y, kin.rp.x);
        // Columns of the root Jacobians: J_r1 = [I2, R'(th0) p, 0], and
        // J_r2 = J_r1 + u1(l1) c1^T + n1 phi1(l1)^T S1 (link 2 hangs on link 1's tip).
        let zero = V2::new(0.0, 0.0);
        let mut jr = [[zero; D]; 2];
        jr[0][X0] = V2::new(1.0, 0.0);
        jr[0][Y0] = V2::new(0.0, 1.0);
        jr[0][TH0] = drp;
        jr[1] = jr[0];
        jr[1][TH0] = drp + kin.u_tip;
        jr[1][TH1] = kin.u_tip;
        for j in 0..N {
            jr[1][5 + j] = kin.links[0].n.scalef(self.tip_1[j]);
        }
        // Link 1's J_r touches x0, y0, th0 and c1 th0, th1; link 2's J_r and c2
        // touch at most x0 .. th2 and q1 (E = 5 + N). Constant bounds: unrolled loops.
        self.add_link_mass::<N, D, 3, 4, E, 5>(m, 0, &jr[0], &kin.links[0]);
        self.add_link_mass::<N, D, E, E, D, E>(m, 1, &jr[1], &kin.links[1]);
    }

    /// One link's `L^T M_red L` (see [`Robot::mass_matrix_lower`]) added to the
    /// lower triangle of `m`: `J_r` nonzero in columns `..JR`, `c_k` in `TH0..CE`,
    /// `w` in `..W`, `q_k` at `Q0..` (`Q0 >= JR`). The loops have constant bounds and
    /// unroll, so the `j <= i` tests vanish at compile time.
    #[inline(always)]
    pub(super) fn add_link_mass<
        const N: usize,
        const D: usize,
        const JR: usize,
        const CE: usize,
        const W: usize,
        const Q0: usize,
    >(
        &self,
        m: &mut [[f64; D]; D],
        k: usize,
        J: &[V2<f64>; D],
        K: &LinkKin<f64, N>,
    ) {
        let li = &self.links[k];
        let c = &self.root_angle_gradient[k];
        let s = K.n.scalef(li.m1) - K.e.scale(K.mu_q);
        let aa = li.m2 + K.q_phi_q + self.params.hub_inertia[k];
        let mut w = [0.0; D];
        let mut h = [0.0; D];
        for i in 0..JR {
            w[i] = J[i].dot(s);
            h[i] = J[i].dot(K.n);
        }
        for j in 0..N {
            w[Q0 + j] += li.chi[j];
        }
        for i in 0..JR {
            for j in 0..JR {
                if j <= i {
                    m[i][j] += li.m * J[i].dot(J[j]);
                }
            }
        }
        // c w^T + w c^T: each product c_i w_j lands on entry (i, j) and its
        // mirror, i.e. once on the lower one, twice on the diagonal.
        for i in TH0..CE {
            for j in 0..W {
                let t = c[i] * w[j];
                if j < i {
                    m[i][j] += t;
                } else if j > i {
                    m[j][i] += t;
                } else {
                    m[i][i] += t + t;
                }
            }
        }
        for i in 0..JR {
            for j in 0..N {
                m[Q0 + j][i] += h[i] * li.mu[j];
            }
        }
        for i in TH0..CE {
            for j in TH0..CE {
                if j <= i {
                    m[i][j] += aa * (c[i] * c[j]);
                }
            }
        }
        for i in 0..N {
            for j in 0..=i {
                m[Q0 + i][Q0 + j] += li.phi[i * MAX_MODES + j];
            }
        }
    }

    /// Inertia matrix `M(psi)` of (1), symmetric positive definite. psi: (n_dof,) [m, rad].
    pub fn mass_matrix(&self, psi: &[f64]) -> Result<DMatrix<f64>> {
        self.check_state(psi, None)?;
        let nd = self.n_dof;
        Ok(with_sizes!(self.n_modes, |N, D, E| {
            let mut m = [[0.0; D]; D];
            self.mass_matrix_lower::<N, D, E>(&self.kinematics::<f64, N>(psi), &mut m);
            DMatrix::from_fn(nd, nd, |i, j| if j <= i { m[i][j] } else { m[j][i] })
        }))
    }

    /// Forward dynamics: `psi'' = M^-1 (B u - H - C psi' - K psi)`. u: (2,) [N m].
    pub fn accelerations(&self, psi: &[f64], dpsi: &[f64], u: &[f64]) -> Result<DVector<f64>> {
        self.check_state(psi, Some(dpsi))?;
        check_len("u", u, 2)?;
        check_finite("u", u)?;
        let mut out = DVector::zeros(self.n_dof);
        self.accelerations_unchecked(psi, dpsi, [u[0], u[1]], out.as_mut_slice())?;
        Ok(out)
    }

    /// Forward dynamics into `out` (n_dof,), allocating nothing, with the
    /// shapes known right and the inputs finite: the kernel of every
    /// simulation step.
    pub(crate) fn accelerations_unchecked(
        &self,
        psi: &[f64],
        dpsi: &[f64],
        u: [f64; 2],
        out: &mut [f64],
    ) -> Result<()> {
        let ok = with_sizes!(self.n_modes, |N, D, E| self
            .forward_dynamics::<N, D, E>(psi, dpsi, u, out));
        if ok {
            Ok(())
        } else {
            Err(Error::Singular {
                what: "mass matrix M(psi)".into(),
            })
        }
    }

    #[inline(always)]
    pub(super) fn forward_dynamics<const N: usize, const D: usize, const E: usize>(
        &self,
        psi: &[f64],
        dpsi: &[f64],
        u: [f64; 2],
        out: &mut [f64],
    ) -> bool {
        let kin = self.kinematics::<f64, N>(psi);
        let mut m = [[0.0; D]; D];
        self.mass_matrix_lower::<N, D, E>(&kin, &mut m);
        let mut f = [0.0; D];
        self.inertial_forces(&kin, Some(dpsi), None, &mut f);
        for i in 0..D {
            f[i] = -f[i] - self.damping_diag[i] * dpsi[i] - self.stiffness_diag[i] * psi[i];
        }
        f[TH1] += u[0];
        f[TH2] += u[1];
        let ok = solve_mass(&mut m, &mut f, 1.0 / self.translation_mass);
        out.copy_from_slice(&f);
        ok
    }
}

/// Solve `M x = b` in place (M overwritten) for the symmetric positive
/// definite mass matrix, false when it is not positive definite.
///
/// The translation block is `M_tt = m_tot I` exactly (x0 and y0 are coupled to
/// nothing but through momentum), so x0 and y0 are eliminated with the known
/// reciprocal `inv_mass = 1 / m_tot`: `S = M_rr - M_rt M_tr / m_tot`,
/// `S x_r = b_r - M_rt b_t / m_tot`, `x_t = (b_t - M_tr x_r) / m_tot`. `S` is
/// factored as `L D L^T` (right-looking, no square roots): the solve is bound by
/// the latency of its pivot chain, which this keeps short.
#[inline(always)]
fn solve_mass<const D: usize>(a: &mut [[f64; D]; D], b: &mut [f64; D], inv_mass: f64) -> bool {
    const R: usize = 2;
    for i in R..D {
        for j in R..=i {
            a[i][j] -= (a[i][X0] * a[j][X0] + a[i][Y0] * a[j][Y0]) * inv_mass;
        }
        b[i] -= (a[i][X0] * b[X0] + a[i][Y0] * b[Y0]) * inv_mass;
    }
    let mut dinv = [0.0; D];
    for j in R..D {
        let d = a[j][j];
        if !(d > 0.0) {
            return false;
        }
        let inv = 1.0 / d;
        dinv[j] = inv;
        let mut c = [0.0; D];
        for i in j + 1..D {
            c[i] = a[i][j];
        }
        for i in j + 1..D {
            let l = c[i] * inv;
            for k in j + 1..=i {
                a[i][k] -= l * c[k];
            }
            a[i][j] = l;
        }
    }
    // L y = b_r, D z = y, L^T x_r = z.
    for k in R..D {
        let bk = b[k];
        for i in k + 1..D {
            b[i] -= a[i][k] * bk;
        }
    }
    for i in R..D {
        b[i] *= dinv[i];
    }
    for k in (R..D).rev() {
        let bk = b[k];
        for i in R..k {
            b[i] -= a[k][i] * bk;
        }
    }
    for t in [X0, Y0] {
        let mut s = b[t];
        for i in R..D {
            s -= a[i][t] * b[i];
        }
        b[t] = s * inv_mass;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::params::RobotParams;

    #[test]
    fn mass_matrix_solve_solves() {
        let robot = Robot::new(RobotParams::default()).unwrap();
        let psi = [0.1, -0.2, 0.3, -0.7, 1.4, 0.05, -0.02, 0.03, 0.01];
        let m = robot.mass_matrix(&psi).unwrap();
        let x = [1.0, -2.0, 0.5, 0.3, -0.1, 2.0, 0.0, -1.0, 0.25];
        let mut a = [[0.0; 9]; 9];
        let mut b = [0.0; 9];
        for i in 0..9 {
            for j in 0..9 {
                a[i][j] = m[(i, j)];
                b[i] += m[(i, j)] * x[j];
            }
        }
        assert!(solve_mass(&mut a, &mut b, 1.0 / robot.translation_mass));
        for i in 0..9 {
            assert!((b[i] - x[i]).abs() < 1e-10, "{i}: {}", b[i]);
        }
        let mut bad = [[332.2, 0.0, 0.0], [0.0, 332.2, 0.0], [0.0, 0.0, -1.0]];
        assert!(!solve_mass(&mut bad, &mut [0.0; 3], 1.0 / 332.2));
    }
}
