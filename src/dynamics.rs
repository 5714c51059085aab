//! The nonlinear equations of motion (1), `M(psi) psi'' + H(psi, psi') + C psi' + K psi = B u`,
//! with the output (3) `y = D psi`, energies, momenta and centre of mass
//! (MODEL.md Secs. 2-4).
//!
//! Every material point of link k is written in the basis `b(x) = (1, x, phi_1(x), .., phi_n(x))`:
//!
//! ```text
//!   r(x)   = sum_a b_a(x) P_a          (positions,  P_a in R^2)
//!   r'(x)  = sum_a b_a(x) J_a psi'     (velocities, J_a in R^{2 x n_dof})
//!   r''(x) = sum_a b_a(x) (J_a psi'' + kappa_a)   (kappa_a: velocity-product terms)
//! ```
//!
//! so with the state-independent Gram matrix `G_ab = int rho b_a b_b dx + m_e b_a(l) b_b(l)`
//! (tip mass included) the link's share of Lagrange's equations is exact:
//! `M = sum_ab G_ab J_a^T J_b` and `H = sum_ab G_ab J_a^T kappa_b`, because
//! `d/dt dT/dpsi' - dT/dpsi = int J^T r'' dm` for `T = 1/2 int |r'|^2 dm`.
//! The hubs and the station add `I_bk c_k c_k^T`, `I0` and `m0` with constant
//! coefficients `c_k = d a_k / d psi`, so they contribute nothing to `H`.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector, Vector2};

use crate::error::{check_finite, check_len, Error, Result};
use crate::modes::LinkModes;
use crate::params::{RobotParams, RootConvention};

/// Indices into psi.
pub const X0: usize = 0;
pub const Y0: usize = 1;
pub const TH0: usize = 2;
pub const TH1: usize = 3;
pub const TH2: usize = 4;

/// Link axis `e(a) = (-sin a, cos a)` (arm angle zero along the station's y axis).
#[inline]
fn axis(a: f64) -> Vector2<f64> {
    Vector2::new(-a.sin(), a.cos())
}

/// Deflection direction `n(a) = (-cos a, -sin a) = de/da`.
#[inline]
fn normal(a: f64) -> Vector2<f64> {
    Vector2::new(-a.cos(), -a.sin())
}

/// `R(a) p`.
#[inline]
fn rotate(a: f64, p: [f64; 2]) -> Vector2<f64> {
    let (s, c) = a.sin_cos();
    Vector2::new(c * p[0] - s * p[1], s * p[0] + c * p[1])
}

#[inline]
fn cross(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Positions, Jacobians and velocity-product accelerations of one link in the
/// basis `b(x)`. `kappa` is filled only when velocities are given.
struct LinkState {
    P: Vec<Vector2<f64>>,
    J: Vec<DMatrix<f64>>,
    kappa: Vec<Vector2<f64>>,
}

/// The robot: parameters plus everything that does not depend on the state.
#[derive(Debug, Clone)]
pub struct Robot {
    pub params: RobotParams,
    pub modes: [LinkModes; 2],
    n_modes: usize,
    n_dof: usize,
    /// Gram matrix of each link's basis, tip mass included.
    gram: [DMatrix<f64>; 2],
    /// `int rho b_a dx + m_e b_a(l)`: the mass moments of each basis function.
    moment: [DVector<f64>; 2],
    /// `b_a(l1)`: the basis at link 1's tip (link 2's root).
    tip_basis_1: DVector<f64>,
    /// `c_k = d a_k / d psi`, the root angle of each link.
    root_angle_gradient: [DVector<f64>; 2],
    damping: DMatrix<f64>,
    stiffness: DMatrix<f64>,
    input: DMatrix<f64>,
    output: DMatrix<f64>,
    /// Clamped-beam natural frequencies `w_kj` [rad/s], link-major.
    beam_frequencies: Vec<f64>,
}

impl Robot {
    /// Build the robot and its state-independent quantities.
    pub fn new(params: RobotParams) -> Result<Self> {
        params.validate()?;
        let n = params.n_modes;
        let nd = params.n_dof();
        let modes = [
            LinkModes::new(params.link_length[0], n)?,
            LinkModes::new(params.link_length[1], n)?,
        ];
        let mut gram = [DMatrix::zeros(n + 2, n + 2), DMatrix::zeros(n + 2, n + 2)];
        let mut moment = [DVector::zeros(n + 2), DVector::zeros(n + 2)];
        for k in 0..2 {
            let (rho, l, me) = (
                params.link_density[k],
                params.link_length[k],
                params.tip_mass[k],
            );
            let m = &modes[k];
            // int rho b_a b_b dx
            let mut int_b = vec![0.0; n + 2];
            int_b[0] = l;
            int_b[1] = l * l / 2.0;
            let g = &mut gram[k];
            g[(0, 0)] = rho * l;
            g[(0, 1)] = rho * l * l / 2.0;
            g[(1, 1)] = rho * l.powi(3) / 3.0;
            for j in 0..n {
                int_b[2 + j] = m.int_phi[j];
                g[(0, 2 + j)] = rho * m.int_phi[j];
                g[(1, 2 + j)] = rho * m.int_x_phi[j];
                for i in 0..n {
                    g[(2 + i, 2 + j)] = rho * m.int_phi_phi[i * n + j];
                }
            }
            let mut btip = vec![1.0, l];
            btip.extend_from_slice(&m.tip);
            for a in 0..n + 2 {
                for b in a..n + 2 {
                    g[(a, b)] += me * btip[a] * btip[b];
                    g[(b, a)] = g[(a, b)];
                }
                moment[k][a] = rho * int_b[a] + me * btip[a];
            }
        }
        let mut tip_basis_1 = DVector::zeros(n + 2);
        tip_basis_1[0] = 1.0;
        tip_basis_1[1] = params.link_length[0];
        for j in 0..n {
            tip_basis_1[2 + j] = modes[0].tip[j];
        }

        let mut c1 = DVector::zeros(nd);
        c1[TH0] = 1.0;
        c1[TH1] = 1.0;
        let mut c2 = c1.clone();
        c2[TH2] = 1.0;
        if params.root_convention == RootConvention::Tangent {
            for j in 0..n {
                c2[5 + j] = modes[0].tip_slope[j];
            }
        }

        let mut damping = DMatrix::zeros(nd, nd);
        let mut stiffness = DMatrix::zeros(nd, nd);
        let mut beam_frequencies = Vec::with_capacity(2 * n);
        for k in 0..2 {
            let (rho, l, ei) = (
                params.link_density[k],
                params.link_length[k],
                params.link_EI[k],
            );
            for j in 0..n {
                let idx = 5 + k * n + j;
                let kjj = ei * modes[k].beta[j].powi(4) * l; // EI b^4 l = EI int phi''^2
                let mkj = rho * l;
                let w = (kjj / mkj).sqrt();
                stiffness[(idx, idx)] = kjj;
                damping[(idx, idx)] = 2.0 * params.zeta * w * mkj;
                beam_frequencies.push(w);
            }
        }
        let mut input = DMatrix::zeros(nd, 2);
        input[(TH1, 0)] = 1.0;
        input[(TH2, 1)] = 1.0;
        let mut output = DMatrix::zeros(2, nd);
        output[(0, TH1)] = 1.0;
        output[(1, TH1)] = 1.0;
        output[(1, TH2)] = 1.0;
        for j in 0..n {
            output[(0, 5 + j)] = modes[0].tip[j] / params.link_length[0];
            output[(1, 5 + n + j)] = modes[1].tip[j] / params.link_length[1];
        }
        Ok(Robot {
            params,
            modes,
            n_modes: n,
            n_dof: nd,
            gram,
            moment,
            tip_basis_1,
            root_angle_gradient: [c1, c2],
            damping,
            stiffness,
            input,
            output,
            beam_frequencies,
        })
    }

    pub fn n_dof(&self) -> usize {
        self.n_dof
    }

    pub fn n_modes(&self) -> usize {
        self.n_modes
    }

    /// Index of `q_kj` (k = 0, 1 the link; j = 0.. the mode) in psi.
    pub fn q_index(&self, k: usize, j: usize) -> usize {
        5 + k * self.n_modes + j
    }

    /// Modal damping `C` (Sec. 4): `c_kj = 2 zeta w_kj m_kj` on the q block.
    pub fn damping_matrix(&self) -> &DMatrix<f64> {
        &self.damping
    }

    /// Stiffness `K`: `EI_k b_kj^4 l_k` on the q diagonal.
    pub fn stiffness_matrix(&self) -> &DMatrix<f64> {
        &self.stiffness
    }

    /// Input matrix `B = [0_3x2; I_2; 0]`.
    pub fn input_matrix(&self) -> &DMatrix<f64> {
        &self.input
    }

    /// Output matrix `D` of (3): `y1 = th1 + w1(l1)/l1`, `y2 = th1 + th2 + w2(l2)/l2`.
    pub fn output_matrix(&self) -> &DMatrix<f64> {
        &self.output
    }

    /// Clamped-beam natural frequencies `w_kj = sqrt(EI b^4 / rho)` [rad/s], link-major.
    pub fn beam_frequencies(&self) -> &[f64] {
        &self.beam_frequencies
    }

    /// Root angle `a_k = c_k . psi` of link k.
    fn root_angle(&self, k: usize, psi: &[f64]) -> f64 {
        self.root_angle_gradient[k]
            .iter()
            .zip(psi)
            .map(|(c, p)| c * p)
            .sum()
    }

    fn check_state(&self, psi: &[f64], dpsi: Option<&[f64]>) -> Result<()> {
        let nd = self.n_dof;
        check_len("psi", psi, nd)?;
        check_finite("psi", psi)?;
        if let Some(d) = dpsi {
            check_len("dpsi", d, nd)?;
            check_finite("dpsi", d)?;
        }
        Ok(())
    }

    /// The basis expansion of both links at `psi` (and `dpsi` for kappa).
    fn link_states(&self, psi: &[f64], dpsi: Option<&[f64]>) -> [LinkState; 2] {
        let n = self.n_modes;
        let nd = self.n_dof;
        let p = self.params.mount_offset;
        let th0 = psi[TH0];
        // Link 1.
        let a1 = self.root_angle(0, psi);
        let (e1, n1) = (axis(a1), normal(a1));
        let c1 = &self.root_angle_gradient[0];
        let mut P = Vec::with_capacity(n + 2);
        let mut J = Vec::with_capacity(n + 2);
        let mut kappa = Vec::with_capacity(n + 2);
        let rp = rotate(th0, p);
        let drp = Vector2::new(-rp.y, rp.x); // d/dth0 R(th0) p
        P.push(Vector2::new(psi[X0], psi[Y0]) + rp);
        let mut J0 = DMatrix::zeros(2, nd);
        J0[(0, X0)] = 1.0;
        J0[(1, Y0)] = 1.0;
        J0[(0, TH0)] = drp.x;
        J0[(1, TH0)] = drp.y;
        J.push(J0);
        P.push(e1);
        J.push(outer(&n1, c1));
        for j in 0..n {
            let qj = psi[5 + j];
            P.push(qj * n1);
            let mut Jj = outer(&(-qj * e1), c1);
            Jj[(0, 5 + j)] += n1.x;
            Jj[(1, 5 + j)] += n1.y;
            J.push(Jj);
        }
        if let Some(d) = dpsi {
            let w0 = d[TH0];
            let w1 = dot(c1, d);
            kappa.push(-w0 * w0 * rp);
            kappa.push(-w1 * w1 * e1);
            for j in 0..n {
                let (qj, dqj) = (psi[5 + j], d[5 + j]);
                kappa.push(-2.0 * dqj * w1 * e1 - qj * w1 * w1 * n1);
            }
        }
        let link1 = LinkState { P, J, kappa };

        // Link 2: its root is link 1's tip.
        let a2 = self.root_angle(1, psi);
        let (e2, n2) = (axis(a2), normal(a2));
        let c2 = &self.root_angle_gradient[1];
        let tb = &self.tip_basis_1;
        let mut P = Vec::with_capacity(n + 2);
        let mut J = Vec::with_capacity(n + 2);
        let mut kappa = Vec::with_capacity(n + 2);
        let mut root = Vector2::zeros();
        let mut Jroot = DMatrix::zeros(2, nd);
        for a in 0..n + 2 {
            root += tb[a] * link1.P[a];
            Jroot += tb[a] * &link1.J[a];
        }
        P.push(root);
        J.push(Jroot);
        P.push(e2);
        J.push(outer(&n2, c2));
        for j in 0..n {
            let qj = psi[5 + n + j];
            P.push(qj * n2);
            let mut Jj = outer(&(-qj * e2), c2);
            Jj[(0, 5 + n + j)] += n2.x;
            Jj[(1, 5 + n + j)] += n2.y;
            J.push(Jj);
        }
        if let Some(d) = dpsi {
            let mut k0 = Vector2::zeros();
            for a in 0..n + 2 {
                k0 += tb[a] * link1.kappa[a];
            }
            let w2 = dot(c2, d);
            kappa.push(k0);
            kappa.push(-w2 * w2 * e2);
            for j in 0..n {
                let (qj, dqj) = (psi[5 + n + j], d[5 + n + j]);
                kappa.push(-2.0 * dqj * w2 * e2 - qj * w2 * w2 * n2);
            }
        }
        [link1, LinkState { P, J, kappa }]
    }

    /// Inertia matrix `M(psi)` of (1), symmetric positive definite. psi: (n_dof,) [m, rad].
    pub fn mass_matrix(&self, psi: &[f64]) -> Result<DMatrix<f64>> {
        self.check_state(psi, None)?;
        let links = self.link_states(psi, None);
        Ok(self.mass_matrix_from(&links))
    }

    fn mass_matrix_from(&self, links: &[LinkState; 2]) -> DMatrix<f64> {
        let nd = self.n_dof;
        let pr = &self.params;
        let mut M = DMatrix::zeros(nd, nd);
        for (k, link) in links.iter().enumerate() {
            let g = &self.gram[k];
            for a in 0..link.J.len() {
                // sum_b G_ab J_b
                let mut GJ = DMatrix::zeros(2, nd);
                for b in 0..link.J.len() {
                    GJ += g[(a, b)] * &link.J[b];
                }
                M += link.J[a].transpose() * GJ;
            }
            let c = &self.root_angle_gradient[k];
            M += pr.hub_inertia[k] * c * c.transpose();
        }
        M[(X0, X0)] += pr.station_mass;
        M[(Y0, Y0)] += pr.station_mass;
        M[(TH0, TH0)] += pr.station_inertia;
        // Symmetrize away rounding.
        let Mt = M.transpose();
        (M + Mt) * 0.5
    }

    /// Centrifugal and Coriolis terms `H(psi, psi')` of (1). Units of generalized force.
    pub fn bias_forces(&self, psi: &[f64], dpsi: &[f64]) -> Result<DVector<f64>> {
        self.check_state(psi, Some(dpsi))?;
        let links = self.link_states(psi, Some(dpsi));
        Ok(self.bias_forces_from(&links))
    }

    fn bias_forces_from(&self, links: &[LinkState; 2]) -> DVector<f64> {
        let mut H = DVector::zeros(self.n_dof);
        for (k, link) in links.iter().enumerate() {
            let g = &self.gram[k];
            for a in 0..link.J.len() {
                let mut gk = Vector2::zeros();
                for b in 0..link.J.len() {
                    gk += g[(a, b)] * link.kappa[b];
                }
                H += link.J[a].transpose() * gk;
            }
        }
        H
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
        let links = self.link_states(psi, Some(dpsi));
        let M = self.mass_matrix_from(&links);
        let H = self.bias_forces_from(&links);
        let (psi, dpsi, ddpsi) = (col(psi), col(dpsi), col(ddpsi));
        Ok(M * ddpsi + H + &self.damping * dpsi + &self.stiffness * psi)
    }

    /// Forward dynamics: `psi'' = M^-1 (B u - H - C psi' - K psi)`. u: (2,) [N m].
    pub fn accelerations(&self, psi: &[f64], dpsi: &[f64], u: &[f64]) -> Result<DVector<f64>> {
        self.check_state(psi, Some(dpsi))?;
        check_len("u", u, 2)?;
        check_finite("u", u)?;
        let links = self.link_states(psi, Some(dpsi));
        let M = self.mass_matrix_from(&links);
        let H = self.bias_forces_from(&links);
        let rhs = &self.input * col(u) - H - &self.damping * col(dpsi) - &self.stiffness * col(psi);
        let chol = M.cholesky().ok_or_else(|| Error::Singular {
            what: "mass matrix M(psi)".into(),
        })?;
        Ok(chol.solve(&rhs))
    }

    /// Kinetic energy `T = 1/2 psi'^T M psi'` [J].
    pub fn kinetic_energy(&self, psi: &[f64], dpsi: &[f64]) -> Result<f64> {
        let M = self.mass_matrix(psi)?;
        self.check_state(psi, Some(dpsi))?;
        let d = col(dpsi);
        Ok(0.5 * d.dot(&(M * &d)))
    }

    /// Elastic potential energy `V = 1/2 q^T K_qq q` [J].
    pub fn potential_energy(&self, psi: &[f64]) -> Result<f64> {
        self.check_state(psi, None)?;
        let p = col(psi);
        Ok(0.5 * p.dot(&(&self.stiffness * &p)))
    }

    /// System centre of mass [m].
    pub fn center_of_mass(&self, psi: &[f64]) -> Result<[f64; 2]> {
        self.check_state(psi, None)?;
        let links = self.link_states(psi, None);
        let c = self.first_moment(psi, &links) / self.params.total_mass();
        Ok([c.x, c.y])
    }

    fn first_moment(&self, psi: &[f64], links: &[LinkState; 2]) -> Vector2<f64> {
        let mut s = self.params.station_mass * Vector2::new(psi[X0], psi[Y0]);
        for (k, link) in links.iter().enumerate() {
            for (a, Pa) in link.P.iter().enumerate() {
                s += self.moment[k][a] * Pa;
            }
        }
        s
    }

    /// Linear momentum of the whole system [kg m/s].
    pub fn linear_momentum(&self, psi: &[f64], dpsi: &[f64]) -> Result<[f64; 2]> {
        self.check_state(psi, Some(dpsi))?;
        let links = self.link_states(psi, None);
        let p = self.momentum_from(dpsi, &links);
        Ok([p.x, p.y])
    }

    fn momentum_from(&self, dpsi: &[f64], links: &[LinkState; 2]) -> Vector2<f64> {
        let d = col(dpsi);
        let mut p = self.params.station_mass * Vector2::new(dpsi[X0], dpsi[Y0]);
        for (k, link) in links.iter().enumerate() {
            for (a, Ja) in link.J.iter().enumerate() {
                let v = Ja * &d;
                p += self.moment[k][a] * Vector2::new(v[0], v[1]);
            }
        }
        p
    }

    /// Angular momentum about the system centre of mass [kg m^2/s]: the
    /// orbital part of every mass element plus `I0 th0'` and `I_bk a_k'`.
    pub fn angular_momentum(&self, psi: &[f64], dpsi: &[f64]) -> Result<f64> {
        self.check_state(psi, Some(dpsi))?;
        let links = self.link_states(psi, None);
        let d = col(dpsi);
        let pr = &self.params;
        let r0 = Vector2::new(psi[X0], psi[Y0]);
        let v0 = Vector2::new(dpsi[X0], dpsi[Y0]);
        // About the origin first: sum_ab G_ab P_a x (J_b psi').
        let mut L = pr.station_mass * cross(&r0, &v0) + pr.station_inertia * dpsi[TH0];
        for (k, link) in links.iter().enumerate() {
            let g = &self.gram[k];
            let vel: Vec<Vector2<f64>> = link
                .J
                .iter()
                .map(|Jb| {
                    let v = Jb * &d;
                    Vector2::new(v[0], v[1])
                })
                .collect();
            for (a, Pa) in link.P.iter().enumerate() {
                for (b, vb) in vel.iter().enumerate() {
                    L += g[(a, b)] * cross(Pa, vb);
                }
            }
            L += pr.hub_inertia[k] * dot(&self.root_angle_gradient[k], dpsi);
        }
        // Shift to the centre of mass: L_c = L_O - r_c x P.
        let rc = self.first_moment(psi, &links) / pr.total_mass();
        let p = self.momentum_from(dpsi, &links);
        Ok(L - cross(&rc, &p))
    }

    /// Output (3): `y = D psi` [rad].
    pub fn output(&self, psi: &[f64]) -> Result<[f64; 2]> {
        self.check_state(psi, None)?;
        let y = &self.output * col(psi);
        Ok([y[0], y[1]])
    }

    /// Natural frequencies [rad/s] of the free-floating, unactuated robot
    /// linearized at `psi` (zero velocity): the elastic coordinates after
    /// condensing out the rigid ones, `(M_qq - M_qr M_rr^-1 M_rq) q'' + K_qq q = 0`.
    /// Ascending, 2 n_modes entries.
    pub fn free_vibration_frequencies(&self, psi: &[f64]) -> Result<Vec<f64>> {
        let M = self.mass_matrix(psi)?;
        let nq = 2 * self.n_modes;
        let Mrr = M.view((0, 0), (5, 5)).into_owned();
        let Mrq = M.view((0, 5), (5, nq)).into_owned();
        let Mqq = M.view((5, 5), (nq, nq)).into_owned();
        let chol_r = Mrr.cholesky().ok_or_else(|| Error::Singular {
            what: "rigid block of M".into(),
        })?;
        let S = &Mqq - Mrq.transpose() * chol_r.solve(&Mrq);
        let L = S
            .cholesky()
            .ok_or_else(|| Error::Singular {
                what: "condensed elastic mass matrix".into(),
            })?
            .l();
        let Linv = L.clone().try_inverse().ok_or_else(|| Error::Singular {
            what: "condensed elastic mass matrix".into(),
        })?;
        let Kq = self.stiffness.view((5, 5), (nq, nq)).into_owned();
        let A = &Linv * Kq * Linv.transpose();
        let A = (&A + A.transpose()) * 0.5;
        let mut w: Vec<f64> = A
            .symmetric_eigenvalues()
            .iter()
            .map(|l| l.max(0.0).sqrt())
            .collect();
        w.sort_by(|a, b| a.total_cmp(b));
        Ok(w)
    }
}

fn outer(v: &Vector2<f64>, c: &DVector<f64>) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(2, c.len());
    for j in 0..c.len() {
        m[(0, j)] = v.x * c[j];
        m[(1, j)] = v.y * c[j];
    }
    m
}

fn dot(c: &DVector<f64>, x: &[f64]) -> f64 {
    c.iter().zip(x).map(|(a, b)| a * b).sum()
}

pub(crate) fn col(x: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(x)
}
