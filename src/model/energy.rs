//! Energies, momenta and the centre of mass: the invariants a simulation is
//! checked against (a free robot keeps its momenta and, undamped, its energy).
#![allow(non_snake_case)]

use crate::error::Result;

use super::kinematics::{Kin, V2};
use super::robot::{Robot, MAX_DOF, TH0, X0, Y0};

impl Robot {
    /// Kinetic energy `T = 1/2 psi'^T M psi'` [J].
    pub fn kinetic_energy(&self, psi: &[f64], dpsi: &[f64]) -> Result<f64> {
        self.check_state(psi, Some(dpsi))?;
        let mut f = [0.0; MAX_DOF];
        let nd = self.n_dof;
        with_sizes!(self.n_modes, |N, _D| {
            let kin = self.kinematics::<f64, N>(psi);
            self.inertial_forces(&kin, None, Some(dpsi), &mut f[..nd])
        });
        Ok(0.5 * f[..nd].iter().zip(dpsi).map(|(a, b)| a * b).sum::<f64>())
    }

    /// Elastic potential energy `V = 1/2 q^T K_qq q` [J].
    pub fn potential_energy(&self, psi: &[f64]) -> Result<f64> {
        self.check_state(psi, None)?;
        Ok(0.5
            * psi
                .iter()
                .zip(&self.stiffness_diag)
                .map(|(p, k)| k * p * p)
                .sum::<f64>())
    }

    /// System centre of mass [m].
    pub fn center_of_mass(&self, psi: &[f64]) -> Result<[f64; 2]> {
        self.check_state(psi, None)?;
        let c = with_sizes!(self.n_modes, |N, _D| {
            self.first_moment(psi, &self.kinematics::<f64, N>(psi))
        })
        .scalef(1.0 / self.params.total_mass());
        Ok([c.x, c.y])
    }

    /// `m0 r0 + sum_k (m r_root + m1 e + (mu . q) n)`.
    pub(super) fn first_moment<const N: usize>(&self, psi: &[f64], kin: &Kin<f64, N>) -> V2<f64> {
        let roots = self.roots(psi, kin);
        let mut s = V2::new(psi[X0], psi[Y0]).scalef(self.params.station_mass);
        for k in 0..2 {
            let (li, K) = (&self.links[k], &kin.links[k]);
            s = s + roots[k].scalef(li.m) + K.e.scalef(li.m1) + K.n.scale(K.mu_q);
        }
        s
    }

    /// Root velocities `V_J1`, `V_J2`, root angle rates and each link's linear
    /// momentum `m V + s a' + n (mu . q')`.
    pub(super) fn link_momenta<const N: usize>(
        &self,
        dpsi: &[f64],
        kin: &Kin<f64, N>,
    ) -> ([V2<f64>; 2], [V2<f64>; 2], [f64; 2]) {
        let drp = V2::new(-kin.rp.y, kin.rp.x);
        let v1 = V2::new(dpsi[X0], dpsi[Y0]) + drp.scale(dpsi[TH0]);
        let (da1, da2) = self.root_rates::<f64, N>(dpsi);
        let tip_dq: f64 = (0..N).map(|j| dpsi[5 + j] * self.tip_1[j]).sum();
        let v2 = v1 + kin.u_tip.scale(da1) + kin.links[0].n.scale(tip_dq);
        let (v, da) = ([v1, v2], [da1, da2]);
        let mut p = [V2::new(0.0, 0.0); 2];
        for k in 0..2 {
            let (li, K) = (&self.links[k], &kin.links[k]);
            let s = K.n.scalef(li.m1) - K.e.scale(K.mu_q);
            let mu_dq: f64 = (0..N).map(|j| dpsi[li.q0 + j] * li.mu[j]).sum();
            p[k] = v[k].scalef(li.m) + s.scale(da[k]) + K.n.scale(mu_dq);
        }
        (p, v, da)
    }

    /// Linear momentum of the whole system [kg m/s].
    pub fn linear_momentum(&self, psi: &[f64], dpsi: &[f64]) -> Result<[f64; 2]> {
        self.check_state(psi, Some(dpsi))?;
        let (p, _, _) = with_sizes!(self.n_modes, |N, _D| {
            self.link_momenta(dpsi, &self.kinematics::<f64, N>(psi))
        });
        let t = V2::new(dpsi[X0], dpsi[Y0]).scalef(self.params.station_mass) + p[0] + p[1];
        Ok([t.x, t.y])
    }

    /// Angular momentum about the system centre of mass [kg m^2/s]: the
    /// orbital part of every mass element plus `I0 th0'` and `I_bk a_k'`.
    pub fn angular_momentum(&self, psi: &[f64], dpsi: &[f64]) -> Result<f64> {
        self.check_state(psi, Some(dpsi))?;
        Ok(with_sizes!(self.n_modes, |N, _D| {
            self.angular_momentum_of::<N>(psi, dpsi)
        }))
    }

    pub(super) fn angular_momentum_of<const N: usize>(&self, psi: &[f64], dpsi: &[f64]) -> f64 {
        let pr = &self.params;
        let kin = self.kinematics::<f64, N>(psi);
        let roots = self.roots(psi, &kin);
        let (p, v, da) = self.link_momenta(dpsi, &kin);
        let r0 = V2::new(psi[X0], psi[Y0]);
        let v0 = V2::new(dpsi[X0], dpsi[Y0]);
        // About the origin: int r x r' dm with r = r_root + x e + w n per link, so
        // r_root x p + (m1 e + (mu . q) n) x V + a' (m2 + q^T Phi q) + chi . q'.
        let mut L = r0.cross(v0) * pr.station_mass + pr.station_inertia * dpsi[TH0];
        let mut P = v0.scalef(pr.station_mass);
        for k in 0..2 {
            let (li, K) = (&self.links[k], &kin.links[k]);
            let chi_dq: f64 = (0..N).map(|j| dpsi[li.q0 + j] * li.chi[j]).sum();
            let rho = K.e.scalef(li.m1) + K.n.scale(K.mu_q);
            L += roots[k].cross(p[k])
                + rho.cross(v[k])
                + da[k] * (li.m2 + K.q_phi_q)
                + chi_dq
                + pr.hub_inertia[k] * da[k];
            P = P + p[k];
        }
        // Shift to the centre of mass: L_c = L_O - r_c x P.
        let rc = self.first_moment(psi, &kin).scalef(1.0 / pr.total_mass());
        L - rc.cross(P)
    }
}
