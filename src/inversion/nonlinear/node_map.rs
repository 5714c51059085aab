//! The map of one grid node of the nonlinear inverse: from the zero-dynamics
//! state, the station angle and the output at the node to psi, psi', psi''
//! (the station from the vanishing momenta), the reduced remainder rho and
//! the residual of the v and q rows of (1). Its exact Jacobian (the tangents'
//! `g_x`) is in `node_jacobian`; the central differences here check it.
#![allow(non_snake_case)]

use nalgebra::DMatrix;

use crate::error::{Error, Result};
use crate::linalg::row_major;
use crate::model::{Robot, MAX_DOF, TH0};
use crate::zero_dynamics::ZeroDynamics;

/// The map of one node: from its zero-dynamics state, station angle and
/// output, `w = [q, q', q'' (n_q each), th0, y, y', y'' (2 each)]`, to psi,
/// psi', psi'' (station from the vanishing momenta), the reduced remainder rho
/// and the residual of the v and q rows of (1).
pub(super) struct NodeMap<'a> {
    pub(super) robot: &'a Robot,
    pub(super) zd: &'a ZeroDynamics,
    /// `M_v2 M_v1^-1` (n_q x 3), row-major.
    pub(super) elim: Vec<f64>,
    /// Where the centre of mass stays.
    pub(super) c_target: [f64; 2],
    /// `T_y` (2 x 2), `G` (2 x n_q), `M_ref` (n_dof x n_dof), row-major.
    pub(super) T_y: Vec<f64>,
    pub(super) G: Vec<f64>,
    pub(super) M_ref: Vec<f64>,
    /// The diagonals of C and K.
    pub(super) c_diag: Vec<f64>,
    pub(super) k_diag: Vec<f64>,
}

pub(super) struct NodeOut {
    pub(super) psi: [f64; MAX_DOF],
    pub(super) dpsi: [f64; MAX_DOF],
    pub(super) ddpsi: [f64; MAX_DOF],
    pub(super) rho: [f64; MAX_DOF],
    /// The joint torques: the theta rows of (1).
    pub(super) u: [f64; 2],
    pub(super) res_v: f64,
    pub(super) res_q: f64,
    pub(super) scale: f64,
}

impl<'a> NodeMap<'a> {
    pub(super) fn new(
        robot: &'a Robot,
        zd: &'a ZeroDynamics,
        elim: &DMatrix<f64>,
        c_target: [f64; 2],
    ) -> Self {
        NodeMap {
            robot,
            zd,
            elim: row_major(elim),
            c_target,
            T_y: row_major(&zd.T_y),
            G: row_major(&zd.G),
            M_ref: row_major(&zd.M_ref),
            c_diag: robot.damping_matrix().diagonal().iter().copied().collect(),
            k_diag: robot
                .stiffness_matrix()
                .diagonal()
                .iter()
                .copied()
                .collect(),
        }
    }

    pub(super) fn inputs(&self) -> usize {
        3 * self.zd.n_q() + 7
    }

    pub(super) fn eval(&self, w: &[f64]) -> Result<NodeOut> {
        let robot = self.robot;
        let nq = self.zd.n_q();
        let nd = robot.n_dof();
        let (q, dq, ddq) = (&w[0..nq], &w[nq..2 * nq], &w[2 * nq..3 * nq]);
        let out = |y: &[f64], x: &[f64], i: usize| {
            self.T_y[2 * i] * y[0] + self.T_y[2 * i + 1] * y[1]
                - (0..nq).map(|j| self.G[i * nq + j] * x[j]).sum::<f64>()
        };
        let (y, dy, ddy) = (
            &w[3 * nq + 1..3 * nq + 3],
            &w[3 * nq + 3..3 * nq + 5],
            &w[3 * nq + 5..3 * nq + 7],
        );
        let mut o = NodeOut {
            psi: [0.0; MAX_DOF],
            dpsi: [0.0; MAX_DOF],
            ddpsi: [0.0; MAX_DOF],
            rho: [0.0; MAX_DOF],
            u: [0.0; 2],
            res_v: 0.0,
            res_q: 0.0,
            scale: 0.0,
        };
        o.psi[TH0] = w[3 * nq];
        for i in 0..2 {
            // theta = T_y y - G q and its derivatives.
            o.psi[3 + i] = out(y, q, i);
            o.dpsi[3 + i] = out(dy, dq, i);
            o.ddpsi[3 + i] = out(ddy, ddq, i);
        }
        o.psi[5..nd].copy_from_slice(q);
        o.dpsi[5..nd].copy_from_slice(dq);
        o.ddpsi[5..nd].copy_from_slice(ddq);
        let c = robot.center_of_mass(&o.psi[..nd])?;
        o.psi[0] = self.c_target[0] - c[0];
        o.psi[1] = self.c_target[1] - c[1];
        let M = robot.mass_matrix(&o.psi[..nd])?;
        let lu = nalgebra::Matrix3::from_fn(|i, j| M[(i, j)]).lu();
        let singular = || Error::Singular {
            what: "station block of M".into(),
        };
        // Momentum: M_v psi' = 0 gives the station's rates.
        let b =
            nalgebra::Vector3::from_fn(|i, _| (3..nd).map(|j| M[(i, j)] * o.dpsi[j]).sum::<f64>());
        let dv = -lu.solve(&b).ok_or_else(singular)?;
        o.dpsi[..3].copy_from_slice(dv.as_slice());
        // M psi'' + H with the station's accelerations still zero; its v rows
        // then give them: M_vv v'' = -(M_v,rest psi''_rest + H_v).
        let mut f = [0.0; MAX_DOF];
        robot.inertial_forces_into(&o.psi[..nd], &o.dpsi[..nd], &o.ddpsi[..nd], &mut f[..nd])?;
        let ddv = -lu
            .solve(&nalgebra::Vector3::new(f[0], f[1], f[2]))
            .ok_or_else(singular)?;
        o.ddpsi[..3].copy_from_slice(ddv.as_slice());
        for (i, fi) in f.iter_mut().enumerate().take(nd) {
            *fi += (0..3).map(|j| M[(i, j)] * ddv[j]).sum::<f64>();
        }
        // The remainder R = (M - M_ref) psi'' + H, reduced: rho = R_q - M_v2 M_v1^-1 R_v.
        let mut R = [0.0; MAX_DOF];
        for i in 0..nd {
            R[i] = f[i]
                - (0..nd)
                    .map(|j| self.M_ref[i * nd + j] * o.ddpsi[j])
                    .sum::<f64>();
        }
        for k in 0..nq {
            o.rho[k] = R[5 + k] - (0..3).map(|m| self.elim[k * 3 + m] * R[m]).sum::<f64>();
        }
        // Every row of (1): the v and q rows' residual, the theta rows' torque.
        for i in 0..nd {
            let elastic = self.k_diag[i] * o.psi[i];
            let full = f[i] + self.c_diag[i] * o.dpsi[i] + elastic;
            o.scale = o.scale.max(elastic.abs());
            match i {
                0..=2 => o.res_v = o.res_v.max(full.abs()),
                3 | 4 => o.u[i - 3] = full,
                _ => o.res_q = o.res_q.max(full.abs()),
            }
        }
        Ok(o)
    }

    /// What the tangents follow, `[rho (n_q), th0', v, v', v'' (3 each), u (2)]`.
    #[cfg(test)]
    pub(super) fn tangent_outputs(&self, w: &[f64]) -> Result<Vec<f64>> {
        let o = self.eval(w)?;
        let mut out = o.rho[..self.zd.n_q()].to_vec();
        out.push(o.dpsi[TH0]);
        out.extend_from_slice(&o.psi[..3]);
        out.extend_from_slice(&o.dpsi[..3]);
        out.extend_from_slice(&o.ddpsi[..3]);
        out.extend_from_slice(&o.u);
        Ok(out)
    }

    /// Central-difference Jacobian of [`NodeMap::tangent_outputs`] at w, steps
    /// `h`: row-major (n_out x n_in); the check of [`NodeMap::jacobian_exact`].
    #[cfg(test)]
    pub(super) fn jacobian(&self, w: &[f64], h: &[f64]) -> Result<Vec<f64>> {
        let nin = self.inputs();
        let mut jac = Vec::new();
        let mut wp = w.to_vec();
        for i in 0..nin {
            wp[i] = w[i] + h[i];
            let up = self.tangent_outputs(&wp)?;
            wp[i] = w[i] - h[i];
            let down = self.tangent_outputs(&wp)?;
            wp[i] = w[i];
            if jac.is_empty() {
                jac = vec![0.0; up.len() * nin];
            }
            for (r, (a, b)) in up.iter().zip(&down).enumerate() {
                jac[r * nin + i] = (a - b) / (2.0 * h[i]);
            }
        }
        Ok(jac)
    }
}
