//! The exact Jacobian of one node's map ([`NodeMap::tangent_outputs`]) by
//! forward-mode dual numbers: the same steps as [`NodeMap::eval`] carried out
//! on [`Dual`] inputs, `CHUNK` input columns per pass.
//!
//! Only [`Robot::inertial_forces_into`] (generic over the scalar) touches the
//! model, so the pieces `eval` takes from the f64-only model functions are
//! rebuilt from it:
//! - the station columns of M: `M e_j = [M psi'' + H](psi, 0, e_j)`, j = x0, y0, th0;
//! - the centre of mass's gradient: the linear momentum is `M_{x0,y0} psi' =
//!   m c'`, so `dc/dpsi = M_{x0,y0} / m` (m = M_{x0 x0}, the total mass); its
//!   value still comes from [`Robot::center_of_mass`];
//! - the rows of M that the momentum `M_v psi' = 0` needs are those columns
//!   transposed (M is symmetric).
//!
//! M and H do not depend on x0, y0 (translation), so the station columns are
//! taken before x0, y0 are known.
#![allow(non_snake_case)]

use nalgebra::{Matrix3, Vector3};

use crate::error::{Error, Result};
use crate::linalg::dual::Dual;
use crate::model::{MAX_DOF, TH0};

use super::node_map::NodeMap;

/// Input columns differentiated per pass (the tangents each dual carries).
const CHUNK: usize = 8;

type D = Dual<CHUNK>;

/// `A x = b` for a dual 3 x 3 system whose value matrix is factored in `lu`:
/// `x = A0^-1 b0`, each tangent `x_k = A0^-1 (b_k - A_k x)`.
fn solve3(
    lu: &nalgebra::LU<f64, nalgebra::U3, nalgebra::U3>,
    A: &[[D; 3]; 3],
    b: &[D; 3],
) -> Option<[D; 3]> {
    let x0 = lu.solve(&Vector3::from_fn(|i, _| b[i].re))?;
    let mut x = [D::from(0.0); 3];
    for i in 0..3 {
        x[i].re = x0[i];
    }
    for k in 0..CHUNK {
        let rhs = Vector3::from_fn(|i, _| {
            b[i].eps[k] - (0..3).map(|j| A[i][j].eps[k] * x0[j]).sum::<f64>()
        });
        let xk = lu.solve(&rhs)?;
        for i in 0..3 {
            x[i].eps[k] = xk[i];
        }
    }
    Some(x)
}

impl NodeMap<'_> {
    /// Exact Jacobian of [`NodeMap::tangent_outputs`] at w: row-major (n_out x n_in).
    pub(super) fn jacobian_exact(&self, w: &[f64]) -> Result<Vec<f64>> {
        let nin = self.inputs();
        let nq = self.zd.n_q();
        let nout = nq + 12;
        let mut jac = vec![0.0; nout * nin];
        for first in (0..nin).step_by(CHUNK) {
            let seeded: Vec<D> = w
                .iter()
                .enumerate()
                .map(|(i, &wi)| {
                    let d = D::from(wi);
                    if (first..first + CHUNK).contains(&i) {
                        d.with_tangent(i - first, 1.0)
                    } else {
                        d
                    }
                })
                .collect();
            let out = self.outputs_dual(&seeded)?;
            for (r, o) in out.iter().enumerate() {
                for k in 0..CHUNK.min(nin - first) {
                    jac[r * nin + first + k] = o.eps[k];
                }
            }
        }
        Ok(jac)
    }

    /// [`NodeMap::tangent_outputs`] over dual inputs (see the module doc).
    fn outputs_dual(&self, w: &[D]) -> Result<Vec<D>> {
        let robot = self.robot;
        let nq = self.zd.n_q();
        let nd = robot.n_dof();
        let zero = D::from(0.0);
        let (q, dq, ddq) = (&w[0..nq], &w[nq..2 * nq], &w[2 * nq..3 * nq]);
        let (y, dy, ddy) = (
            &w[3 * nq + 1..3 * nq + 3],
            &w[3 * nq + 3..3 * nq + 5],
            &w[3 * nq + 5..3 * nq + 7],
        );
        let out = |y: &[D], x: &[D], i: usize| {
            let mut s = y[0] * self.T_y[2 * i] + y[1] * self.T_y[2 * i + 1];
            for j in 0..nq {
                s -= x[j] * self.G[i * nq + j];
            }
            s
        };
        let (mut psi, mut dpsi, mut ddpsi) = ([zero; MAX_DOF], [zero; MAX_DOF], [zero; MAX_DOF]);
        psi[TH0] = w[3 * nq];
        for i in 0..2 {
            // theta = T_y y - G q and its derivatives.
            psi[3 + i] = out(y, q, i);
            dpsi[3 + i] = out(dy, dq, i);
            ddpsi[3 + i] = out(ddy, ddq, i);
        }
        psi[5..nd].copy_from_slice(q);
        dpsi[5..nd].copy_from_slice(dq);
        ddpsi[5..nd].copy_from_slice(ddq);
        // The station columns of M (x0, y0 still zero: M does not depend on them).
        let rest = [zero; MAX_DOF];
        let mut col = [[zero; MAX_DOF]; 3];
        for (j, c) in col.iter_mut().enumerate() {
            let mut e = [zero; MAX_DOF];
            e[j] = D::from(1.0);
            robot.inertial_forces_into(&psi[..nd], &rest[..nd], &e[..nd], &mut c[..nd])?;
        }
        // The centre of mass: value from the model, tangents from M_{x0,y0} / m.
        let values: Vec<f64> = psi[..nd].iter().map(|p| p.re).collect();
        let c_val = robot.center_of_mass(&values)?;
        let mass = col[0][0].re;
        for i in 0..2 {
            let mut c = D::from(c_val[i]);
            for k in 0..CHUNK {
                c.eps[k] = (2..nd).map(|j| col[i][j].re * psi[j].eps[k]).sum::<f64>() / mass;
            }
            psi[i] = D::from(self.c_target[i]) - c;
        }
        let M_vv: [[D; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| col[j][i]));
        let lu = Matrix3::from_fn(|i, j| M_vv[i][j].re).lu();
        let singular = || Error::Singular {
            what: "station block of M".into(),
        };
        // Momentum: M_v psi' = 0 gives the station's rates.
        let mut b = [zero; 3];
        for (i, bi) in b.iter_mut().enumerate() {
            for j in 3..nd {
                *bi += col[i][j] * dpsi[j];
            }
            *bi = -*bi;
        }
        let dv = solve3(&lu, &M_vv, &b).ok_or_else(singular)?;
        dpsi[..3].copy_from_slice(&dv);
        // M psi'' + H with the station's accelerations zero; its v rows give them.
        let mut f = [zero; MAX_DOF];
        robot.inertial_forces_into(&psi[..nd], &dpsi[..nd], &ddpsi[..nd], &mut f[..nd])?;
        let fv = [-f[0], -f[1], -f[2]];
        let ddv = solve3(&lu, &M_vv, &fv).ok_or_else(singular)?;
        ddpsi[..3].copy_from_slice(&ddv);
        for (i, fi) in f.iter_mut().enumerate().take(nd) {
            for (j, dd) in ddv.iter().enumerate() {
                *fi += col[j][i] * *dd;
            }
        }
        // rho = R_q - M_v2 M_v1^-1 R_v with R = (M - M_ref) psi'' + H.
        let mut R = [zero; MAX_DOF];
        for i in 0..nd {
            let mut r = f[i];
            for j in 0..nd {
                r -= ddpsi[j] * self.M_ref[i * nd + j];
            }
            R[i] = r;
        }
        let mut outs = Vec::with_capacity(nq + 12);
        for k in 0..nq {
            let mut r = R[5 + k];
            for m in 0..3 {
                r -= R[m] * self.elim[k * 3 + m];
            }
            outs.push(r);
        }
        outs.push(dpsi[TH0]);
        outs.extend_from_slice(&psi[..3]);
        outs.extend_from_slice(&dpsi[..3]);
        outs.extend_from_slice(&ddpsi[..3]);
        // The theta rows of (1): the joint torques.
        for i in 3..5 {
            outs.push(f[i] + dpsi[i] * self.c_diag[i] + psi[i] * self.k_diag[i]);
        }
        Ok(outs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::params::RobotParams;
    use crate::model::Robot;
    use crate::zero_dynamics::ZeroDynamics;

    /// The dual Jacobian against a twice Richardson-extrapolated central
    /// difference (error O(h^6)) and against the plain central difference the tangents
    /// used before, at a strongly nonlinear node: large joint angles, rates
    /// and modal amplitudes.
    #[test]
    fn dual_jacobian_matches_extrapolated_differences() {
        for modes in [1, 2, 3] {
            let robot = Robot::new(RobotParams {
                n_modes: modes,
                ..Default::default()
            })
            .unwrap();
            let zd = ZeroDynamics::new(&robot, [0.3, 1.2]).unwrap();
            let elim = &zd.M_v2 * zd.M_v1.clone().try_inverse().unwrap();
            let node = NodeMap::new(&robot, &zd, &elim, [0.4, -0.2]);
            let nin = node.inputs();
            let nq = zd.n_q();
            let w: Vec<f64> = (0..nin)
                .map(|i| match i {
                    _ if i < nq => 0.02 * (1.0 + i as f64).sin(),
                    _ if i < 3 * nq => 0.3 * (2.0 + i as f64).cos(),
                    _ if i == 3 * nq => 0.7,
                    _ => 1.1 * (0.5 * i as f64).sin(),
                })
                .collect();
            let exact = node.jacobian_exact(&w).unwrap();
            // Central differences at h, h/2, h/4, extrapolated twice: O(h^6).
            let at = |scale: f64| {
                let h: Vec<f64> = w.iter().map(|x| scale * x.abs().max(0.1)).collect();
                node.jacobian(&w, &h).unwrap()
            };
            let (d1, d2, d4) = (at(1e-2), at(5e-3), at(2.5e-3));
            let plain = at(1e-6);
            let nout = exact.len() / nin;
            for r in 0..nout {
                let row = |m: &[f64]| m[r * nin..(r + 1) * nin].to_vec();
                let scale = row(&exact).iter().fold(1e-300f64, |a, b| a.max(b.abs()));
                for i in 0..nin {
                    let k = r * nin + i;
                    let (r1, r2) = ((4.0 * d2[k] - d1[k]) / 3.0, (4.0 * d4[k] - d2[k]) / 3.0);
                    let richardson = (16.0 * r2 - r1) / 15.0;
                    let (e_rich, e_plain) = (
                        (exact[k] - richardson).abs() / scale,
                        (exact[k] - plain[k]).abs() / scale,
                    );
                    assert!(
                        e_rich < 1e-10,
                        "modes {modes}, output {r}, input {i}: {e_rich:e}"
                    );
                    assert!(
                        e_plain < 1e-7,
                        "modes {modes}, output {r}, input {i}: {e_plain:e}"
                    );
                }
            }
        }
    }
}
