//! The robot: its parameters and everything that does not depend on the
//! state, the output (3) and the free vibration. The equations of motion (1),
//! `M(psi) psi'' + H(psi, psi') + C psi' + K psi = B u`, are computed by the
//! sibling files, one algorithm a file: `kinematics`, `forces` (M psi'' + H),
//! `mass_matrix` (M and the forward dynamics), `energy` (energies, momenta,
//! centre of mass). How, in short:
//!
//! The nonlinear equations of motion (1), `M(psi) psi'' + H(psi, psi') + C psi' + K psi = B u`,
//! with the output (3) `y = D psi`, energies, momenta and centre of mass
//! (MODEL.md Secs. 2-4).
//!
//! Each link k is seen from its root: with the root's velocity `V`, the root
//! angle rate `a' = c_k . psi'` and the link's own modal rates `q_k'`, a material
//! point moves as
//!
//! ```text
//!   r'(x)  = V + a' u(x) + n w'(x),            u(x) = x n - w(x) e,   w = phi(x) . q_k
//!   r''(x) = A + a'' u(x) + n w''(x) - a'^2 (x e + w n) - 2 a' w'(x) e      (A = V')
//! ```
//!
//! (`e`, `n` the link's axis and deflection direction, `de/da = n`, `dn/da = -e`).
//! So the link's kinetic energy `1/2 int |r'|^2 dm` is a quadratic form in the
//! reduced velocity `xi = (V, a', q_k')` whose coefficients are the modal
//! integrals (tip mass included): `m = int dm`, `m1 = int x dm`, `m2 = int x^2 dm`,
//! `mu = int phi dm`, `chi = int x phi dm`, `Phi = int phi phi^T dm`:
//!
//! ```text
//!   M_red = [[ m I,               s,                    n mu^T ],
//!            [ s^T,               m2 + q^T Phi q,       chi^T  ],
//!            [ mu n^T,            chi,                  Phi    ]],   s = m1 n - (mu . q) e
//! ```
//!
//! and Lagrange's equations, `d/dt dT/dpsi' - dT/dpsi = int J^T r'' dm` (J =
//! dr'/dpsi'), give the link's reduced force `F = int (r'', u . r'', phi n . r'') dm`:
//!
//! ```text
//!   F_V = m A + s a'' + n (mu . q'') - a'^2 (m1 e + (mu . q) n) - 2 a' (mu . q') e
//!   F_a = s . A + (m2 + q^T Phi q) a'' + chi . q'' + 2 a' q^T Phi q'
//!   F_q = mu (n . A) + chi a'' + Phi q'' - a'^2 Phi q
//! ```
//!
//! Link 2's root is link 1's tip, so link 2's root force acts on link 1 as a
//! tip force and is carried back by link 1's tip kinematics (a recursive
//! Newton-Euler pass over two bodies). The generalized force `M psi'' + H` is
//! then `J_root^T F_V + c_k F_a + S_k^T F_q` summed over the links, plus the
//! station (`m0`, `I0`) and the hubs `I_bk c_k (c_k . psi'')`, whose angular
//! velocities are linear in psi' with constant coefficients and so add nothing
//! to `H`. Everything is exact for MODEL.md's kinematics (terms quadratic in q
//! included), costs O(n_dof) per evaluation, and allocates nothing. `M` is the
//! same map applied to the unit vectors.
//!
//! The scalar type is generic ([`Real`]): with [`crate::linalg::dual::Dual`] the same code
//! returns exact directional derivatives (used by the inverse's torque derivatives).
#![allow(non_snake_case)]

use nalgebra::DMatrix;

use crate::error::{check_finite, check_len, Error, Result};
use crate::model::modes::LinkModes;
use crate::model::params::{RobotParams, RootConvention, MAX_MODES};

/// Indices into psi.
pub const X0: usize = 0;
pub const Y0: usize = 1;
pub const TH0: usize = 2;
pub const TH1: usize = 3;
pub const TH2: usize = 4;

/// Largest number of generalized coordinates, `5 + 2 MAX_MODES`.
pub const MAX_DOF: usize = 5 + 2 * MAX_MODES;

/// The state-independent inertia of one link in its reduced coordinates
/// (tip mass included), and where its coordinates sit in psi.
#[derive(Debug, Clone)]
pub(super) struct LinkInertia {
    /// `int dm`, `int x dm`, `int x^2 dm`.
    pub(super) m: f64,
    pub(super) m1: f64,
    pub(super) m2: f64,
    /// `int phi_j dm`, `int x phi_j dm`.
    pub(super) mu: [f64; MAX_MODES],
    pub(super) chi: [f64; MAX_MODES],
    /// `int phi_i phi_j dm`, row-major with stride MAX_MODES.
    pub(super) phi: [f64; MAX_MODES * MAX_MODES],
    /// Index of `q_k1` in psi.
    pub(super) q0: usize,
}

/// The robot: parameters plus everything that does not depend on the state.
#[derive(Debug, Clone)]
pub struct Robot {
    pub params: RobotParams,
    pub modes: [LinkModes; 2],
    pub(super) n_modes: usize,
    pub(super) n_dof: usize,
    pub(super) links: [LinkInertia; 2],
    /// `phi_1j(l1)`: link 1's modes at its tip (link 2's root).
    pub(super) tip_1: [f64; MAX_MODES],
    /// Tangent convention: `phi_1j'(l1)`, link 2's root angle turning with
    /// link 1's tip slope (`a2 = th0 + th1 + th2 + w1'(l1)`).
    pub(super) tip_slope_1: Option<[f64; MAX_MODES]>,
    /// `c_k = d a_k / d psi`.
    pub(super) root_angle_gradient: [[f64; MAX_DOF]; 2],
    /// `m0 + m_1 + m_2`, the translation block of M (summed as there).
    pub(super) translation_mass: f64,
    pub(super) damping: DMatrix<f64>,
    pub(super) stiffness: DMatrix<f64>,
    /// Diagonals of C and K.
    pub(super) damping_diag: [f64; MAX_DOF],
    pub(super) stiffness_diag: [f64; MAX_DOF],
    pub(super) input: DMatrix<f64>,
    pub(super) output: DMatrix<f64>,
    /// Clamped-beam natural frequencies `w_kj` [rad/s], link-major.
    pub(super) beam_frequencies: Vec<f64>,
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
        let tip_slope_1 = (params.root_convention == RootConvention::Tangent).then(|| {
            let mut s = [0.0; MAX_MODES];
            s[..n].copy_from_slice(&modes[0].tip_slope);
            s
        });

        // Modal integrals of each link in its basis b(x) = (1, x, phi_1, .., phi_n):
        // int rho b_a b_b dx + m_e b_a(l) b_b(l).
        let links: Vec<LinkInertia> = (0..2)
            .map(|k| {
                let (rho, l, me) = (
                    params.link_density[k],
                    params.link_length[k],
                    params.tip_mass[k],
                );
                let md = &modes[k];
                let mut li = LinkInertia {
                    m: rho * l + me,
                    m1: rho * l * l / 2.0 + me * l,
                    m2: rho * l.powi(3) / 3.0 + me * l * l,
                    mu: [0.0; MAX_MODES],
                    chi: [0.0; MAX_MODES],
                    phi: [0.0; MAX_MODES * MAX_MODES],
                    q0: 5 + k * n,
                };
                for j in 0..n {
                    li.mu[j] = rho * md.int_phi[j] + me * md.tip[j];
                    li.chi[j] = rho * md.int_x_phi[j] + me * l * md.tip[j];
                    for i in 0..n {
                        // Symmetric to the last bit, so that M is.
                        let pij = rho * md.int_phi_phi[i * n + j] + me * md.tip[i] * md.tip[j];
                        let pji = rho * md.int_phi_phi[j * n + i] + me * md.tip[j] * md.tip[i];
                        li.phi[i * MAX_MODES + j] = 0.5 * (pij + pji);
                    }
                }
                li
            })
            .collect();
        let mut tip_1 = [0.0; MAX_MODES];
        tip_1[..n].copy_from_slice(&modes[0].tip);
        let mut root_angle_gradient = [[0.0; MAX_DOF]; 2];
        for c in root_angle_gradient.iter_mut() {
            c[TH0] = 1.0;
            c[TH1] = 1.0;
        }
        root_angle_gradient[1][TH2] = 1.0;
        if let Some(slope) = &tip_slope_1 {
            root_angle_gradient[1][5..5 + n].copy_from_slice(&slope[..n]);
        }
        // M's translation block is this total mass times I, summed as in M.
        let translation_mass = (params.station_mass + links[0].m) + links[1].m;

        let mut damping = DMatrix::zeros(nd, nd);
        let mut stiffness = DMatrix::zeros(nd, nd);
        let mut damping_diag = [0.0; MAX_DOF];
        let mut stiffness_diag = [0.0; MAX_DOF];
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
                stiffness_diag[idx] = kjj;
                damping_diag[idx] = damping[(idx, idx)];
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
        let links: [LinkInertia; 2] = links.try_into().expect("two links");
        Ok(Robot {
            params,
            modes,
            n_modes: n,
            n_dof: nd,
            links,
            tip_1,
            tip_slope_1,
            root_angle_gradient,
            translation_mass,
            damping,
            stiffness,
            damping_diag,
            stiffness_diag,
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

    pub(super) fn check_state(&self, psi: &[f64], dpsi: Option<&[f64]>) -> Result<()> {
        let nd = self.n_dof;
        check_len("psi", psi, nd)?;
        check_finite("psi", psi)?;
        if let Some(d) = dpsi {
            check_len("dpsi", d, nd)?;
            check_finite("dpsi", d)?;
        }
        Ok(())
    }

    /// Output (3): `y = D psi` [rad].
    pub fn output(&self, psi: &[f64]) -> Result<[f64; 2]> {
        self.check_state(psi, None)?;
        let D = &self.output;
        let mut y = [0.0; 2];
        for (k, yk) in y.iter_mut().enumerate() {
            *yk = (0..self.n_dof).map(|i| D[(k, i)] * psi[i]).sum();
        }
        Ok(y)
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
