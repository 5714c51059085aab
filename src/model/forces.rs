//! The generalized inertial force `M(psi) psi'' + H(psi, psi')` of (1), link
//! by link (a recursive Newton-Euler pass over two bodies), allocation-free
//! and over any [`Real`]; the bias forces H and the inverse dynamics.
#![allow(non_snake_case)]

use nalgebra::DVector;

use crate::error::{check_finite, check_len, Error, Result};
use crate::model::params::MAX_MODES;
use crate::model::Real;

use super::kinematics::{Kin, LinkKin, V2};
use super::robot::{Robot, TH0, TH1, TH2, X0, Y0};

impl Robot {
    /// One link's reduced force `(F_V, F_a, F_q)` (module doc) for root
    /// acceleration `A` and, when given, the root angle and modal accelerations
    /// `(a'', q'')` and the root angle and modal rates `(a', q')`.
    #[inline(always)]
    pub(super) fn link_force<T: Real, const N: usize>(
        &self,
        k: usize,
        kin: &LinkKin<T, N>,
        A: V2<T>,
        acc: Option<(T, &[T])>,
        vel: Option<(T, &[T])>,
    ) -> (V2<T>, T, [T; N]) {
        let li = &self.links[k];
        let (e, nn) = (kin.e, kin.n);
        let s = nn.scalef(li.m1) - e.scale(kin.mu_q);
        let nA = nn.dot(A);
        let mut FV = A.scalef(li.m);
        let mut Fa = s.dot(A);
        let mut Fq = [T::from(0.0); N];
        for i in 0..N {
            Fq[i] = nA * li.mu[i];
        }
        if let Some((dda, ddq)) = acc {
            let mu_ddq = (0..N).fold(T::from(0.0), |s, j| s + ddq[j] * li.mu[j]);
            let chi_ddq = (0..N).fold(T::from(0.0), |s, j| s + ddq[j] * li.chi[j]);
            FV = FV + s.scale(dda) + nn.scale(mu_ddq);
            Fa += dda * (kin.q_phi_q + T::from(li.m2)) + chi_ddq;
            for i in 0..N {
                let mut acc = dda * li.chi[i];
                for j in 0..N {
                    acc += ddq[j] * li.phi[i * MAX_MODES + j];
                }
                Fq[i] += acc;
            }
        }
        if let Some((da, dq)) = vel {
            let mu_dq = (0..N).fold(T::from(0.0), |s, j| s + dq[j] * li.mu[j]);
            let phiq_dq = (0..N).fold(T::from(0.0), |s, j| s + dq[j] * kin.phi_q[j]);
            let da2 = da * da;
            FV = FV - (e.scalef(li.m1) + nn.scale(kin.mu_q)).scale(da2) - e.scale(da * mu_dq * 2.0);
            Fa += da * phiq_dq * 2.0;
            for i in 0..N {
                Fq[i] -= da2 * kin.phi_q[i];
            }
        }
        (FV, Fa, Fq)
    }

    /// `M(psi) ddpsi + H(psi, dpsi)` into `out`, with `H` left out when `dpsi`
    /// is None and `M ddpsi` when `ddpsi` is.
    #[inline(always)]
    pub(super) fn inertial_forces<T: Real, const N: usize>(
        &self,
        kin: &Kin<T, N>,
        dpsi: Option<&[T]>,
        ddpsi: Option<&[T]>,
        out: &mut [T],
    ) {
        let pr = &self.params;
        let [L1, L2] = &self.links;
        let [K1, K2] = &kin.links;
        let zero = T::from(0.0);
        // Joint 1: r_J1 = r0 + R(th0) p, so r_J1'' = r0'' + R' p th0'' - th0'^2 R p.
        // Joint 2 = link 1's tip: r_J2'' = r_J1'' + a1'' u1(l1) + n1 w1''(l1)
        //   - a1'^2 (l1 e1 + w1(l1) n1) - 2 a1' w1'(l1) e1.
        let drp = V2::new(-kin.rp.y, kin.rp.x);
        let (mut A1, mut A2) = (V2::new(zero, zero), V2::new(zero, zero));
        let (mut acc1, mut acc2) = (None, None);
        let (mut dda1, mut dda2) = (zero, zero);
        if let Some(dd) = ddpsi {
            A1 = V2::new(dd[X0], dd[Y0]) + drp.scale(dd[TH0]);
            (dda1, dda2) = self.root_rates::<T, N>(dd);
            let ddq1 = &dd[L1.q0..L1.q0 + N];
            let mut tip_ddq = zero;
            for j in 0..N {
                tip_ddq += ddq1[j] * self.tip_1[j];
            }
            A2 = A1 + kin.u_tip.scale(dda1) + K1.n.scale(tip_ddq);
            acc1 = Some((dda1, ddq1));
            acc2 = Some((dda2, &dd[L2.q0..L2.q0 + N]));
        }
        let (mut vel1, mut vel2) = (None, None);
        if let Some(d) = dpsi {
            let th0 = d[TH0];
            let (da1, da2) = self.root_rates::<T, N>(d);
            let dq1 = &d[L1.q0..L1.q0 + N];
            let mut tip_dq = zero;
            for j in 0..N {
                tip_dq += dq1[j] * self.tip_1[j];
            }
            let l1 = pr.link_length[0];
            let centripetal = kin.rp.scale(th0 * th0);
            A1 = A1 - centripetal;
            A2 = A2
                - centripetal
                - (K1.e.scalef(l1) + K1.n.scale(kin.w_tip)).scale(da1 * da1)
                - K1.e.scale(da1 * tip_dq * 2.0);
            vel1 = Some((da1, dq1));
            vel2 = Some((da2, &d[L2.q0..L2.q0 + N]));
        }
        let (F2V, F2a, F2q) = self.link_force(1, K2, A2, acc2, vel2);
        let (mut F1V, mut F1a, mut F1q) = self.link_force(0, K1, A1, acc1, vel1);
        // Link 2's root force is a tip force on link 1.
        F1V = F1V + F2V;
        F1a += kin.u_tip.dot(F2V);
        let nF = K1.n.dot(F2V);
        for j in 0..N {
            F1q[j] += nF * self.tip_1[j];
        }
        // Back to psi: J_root1^T F1V + c_k (F_a + I_bk a_k'') + S_k^T F_q, station.
        let g1 = F1a + dda1 * pr.hub_inertia[0];
        let g2 = F2a + dda2 * pr.hub_inertia[1];
        out[X0] = F1V.x;
        out[Y0] = F1V.y;
        out[TH0] = drp.dot(F1V) + g1 + g2;
        if let Some(dd) = ddpsi {
            out[X0] += dd[X0] * pr.station_mass;
            out[Y0] += dd[Y0] * pr.station_mass;
            out[TH0] += dd[TH0] * pr.station_inertia;
        }
        out[TH1] = g1 + g2;
        out[TH2] = g2;
        for j in 0..N {
            out[L1.q0 + j] = F1q[j];
            out[L2.q0 + j] = F2q[j];
        }
        if let Some(slope) = &self.tip_slope_1 {
            for j in 0..N {
                out[L1.q0 + j] += g2 * slope[j];
            }
        }
    }

    /// `M(psi) ddpsi + H(psi, dpsi)`: the inertial part of (1), over any [`Real`]
    /// (with [`crate::linalg::dual::Dual`] it returns exact directional derivatives).
    /// psi, dpsi, ddpsi, out: (n_dof,). Damping, stiffness and input are not included.
    pub fn inertial_forces_into<T: Real>(
        &self,
        psi: &[T],
        dpsi: &[T],
        ddpsi: &[T],
        out: &mut [T],
    ) -> Result<()> {
        let nd = self.n_dof;
        for (what, len) in [
            ("psi", psi.len()),
            ("dpsi", dpsi.len()),
            ("ddpsi", ddpsi.len()),
            ("out", out.len()),
        ] {
            if len != nd {
                return Err(Error::shape(what, format!("({nd},)"), format!("({len},)")));
            }
        }
        with_sizes!(self.n_modes, |N, _D| {
            let kin = self.kinematics::<T, N>(psi);
            self.inertial_forces(&kin, Some(dpsi), Some(ddpsi), out)
        });
        Ok(())
    }

    /// Centrifugal and Coriolis terms `H(psi, psi')` of (1). Units of generalized force.
    pub fn bias_forces(&self, psi: &[f64], dpsi: &[f64]) -> Result<DVector<f64>> {
        self.check_state(psi, Some(dpsi))?;
        let mut h = DVector::zeros(self.n_dof);
        with_sizes!(self.n_modes, |N, _D| {
            let kin = self.kinematics::<f64, N>(psi);
            self.inertial_forces(&kin, Some(dpsi), None, h.as_mut_slice())
        });
        Ok(h)
    }

    /// `M(psi) psi'' + H(psi, psi') + C psi' + K psi`: the generalized forces
    /// the accelerations `ddpsi` need (the left-hand side of (1)).
    pub fn inverse_dynamics(
        &self,
        psi: &[f64],
        dpsi: &[f64],
        ddpsi: &[f64],
    ) -> Result<DVector<f64>> {
        self.check_state(psi, Some(dpsi))?;
        check_len("ddpsi", ddpsi, self.n_dof)?;
        check_finite("ddpsi", ddpsi)?;
        let mut f = DVector::zeros(self.n_dof);
        self.inertial_forces_into(psi, dpsi, ddpsi, f.as_mut_slice())?;
        for i in 0..self.n_dof {
            f[i] += self.damping_diag[i] * dpsi[i] + self.stiffness_diag[i] * psi[i];
        }
        Ok(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::dual::Dual;
    use crate::model::params::{RobotParams, RootConvention};

    #[test]
    fn inertial_forces_have_exact_directional_derivatives() {
        let robot = Robot::new(RobotParams {
            root_convention: RootConvention::Tangent,
            n_modes: 3,
            ..Default::default()
        })
        .unwrap();
        let nd = robot.n_dof();
        let psi: Vec<f64> = (0..nd).map(|i| 0.3 * (i as f64 * 1.7).sin()).collect();
        let dpsi: Vec<f64> = (0..nd).map(|i| 0.5 * (i as f64 * 0.9).cos()).collect();
        let ddpsi: Vec<f64> = (0..nd).map(|i| (i as f64 * 2.3).sin()).collect();
        let dirs: Vec<Vec<f64>> = (0..3)
            .map(|k| (0..nd).map(|i| ((i + 7 * k) as f64).cos()).collect())
            .collect();
        let seed = |x: &[f64], d: usize| -> Vec<Dual<3>> {
            x.iter()
                .enumerate()
                .map(|(i, &v)| Dual::new(v, [0.0; 3]).with_tangent(d, dirs[d][i]))
                .collect()
        };
        // Direction 0 moves psi, 1 moves dpsi, 2 moves ddpsi.
        let (p, dp, ddp) = (seed(&psi, 0), seed(&dpsi, 1), seed(&ddpsi, 2));
        let mut out = vec![Dual::<3>::from(0.0); nd];
        robot.inertial_forces_into(&p, &dp, &ddp, &mut out).unwrap();
        let f = |p: &[f64], d: &[f64], dd: &[f64]| {
            let mut o = vec![0.0; nd];
            robot.inertial_forces_into(p, d, dd, &mut o).unwrap();
            o
        };
        let h = 1e-6;
        let shift = |x: &[f64], d: &[f64], s: f64| -> Vec<f64> {
            x.iter().zip(d).map(|(a, b)| a + s * b).collect()
        };
        for k in 0..3 {
            let (pp, pm) = match k {
                0 => (
                    f(&shift(&psi, &dirs[0], h), &dpsi, &ddpsi),
                    f(&shift(&psi, &dirs[0], -h), &dpsi, &ddpsi),
                ),
                1 => (
                    f(&psi, &shift(&dpsi, &dirs[1], h), &ddpsi),
                    f(&psi, &shift(&dpsi, &dirs[1], -h), &ddpsi),
                ),
                _ => (
                    f(&psi, &dpsi, &shift(&ddpsi, &dirs[2], h)),
                    f(&psi, &dpsi, &shift(&ddpsi, &dirs[2], -h)),
                ),
            };
            for i in 0..nd {
                let fd = (pp[i] - pm[i]) / (2.0 * h);
                assert!(
                    (out[i].eps[k] - fd).abs() < 1e-7 * (1.0 + fd.abs()),
                    "direction {k}, row {i}: {} vs {fd}",
                    out[i].eps[k]
                );
            }
        }
    }
}
