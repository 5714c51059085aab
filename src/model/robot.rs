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

use std::ops::{Add, Mul, Sub};

use nalgebra::{DMatrix, DVector};

use crate::error::{check_finite, check_len, Error, Result};
pub use crate::linalg::dual::Real;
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

/// Runs `$body` with `$N` (modes per link), `$D` (`5 + 2 N` coordinates) and
/// optionally `$E` (`5 + N`, where link 2's coordinates begin) as
/// constants, so that every loop of the kernels has compile-time bounds and
/// every buffer its exact size on the stack. `n_modes` is validated to 1..=6.
macro_rules! with_sizes {
    ($n:expr, |$N:ident, $D:ident| $body:expr) => {
        with_sizes!($n, |$N, $D, _E| $body)
    };
    ($n:expr, |$N:ident, $D:ident, $E:ident| $body:expr) => {
        match $n {
            1 => {
                const $N: usize = 1;
                const $D: usize = 7;
                const $E: usize = 6;
                $body
            }
            2 => {
                const $N: usize = 2;
                const $D: usize = 9;
                const $E: usize = 7;
                $body
            }
            3 => {
                const $N: usize = 3;
                const $D: usize = 11;
                const $E: usize = 8;
                $body
            }
            4 => {
                const $N: usize = 4;
                const $D: usize = 13;
                const $E: usize = 9;
                $body
            }
            5 => {
                const $N: usize = 5;
                const $D: usize = 15;
                const $E: usize = 10;
                $body
            }
            _ => {
                const $N: usize = 6;
                const $D: usize = 17;
                const $E: usize = 11;
                $body
            }
        }
    };
}

/// A planar vector over any [`Real`].
#[derive(Debug, Clone, Copy)]
struct V2<T> {
    x: T,
    y: T,
}

impl<T: Real> V2<T> {
    #[inline(always)]
    fn new(x: T, y: T) -> Self {
        V2 { x, y }
    }
    #[inline(always)]
    fn dot(self, o: Self) -> T {
        self.x * o.x + self.y * o.y
    }
    #[inline(always)]
    fn cross(self, o: Self) -> T {
        self.x * o.y - self.y * o.x
    }
    #[inline(always)]
    fn scale(self, s: T) -> Self {
        V2::new(self.x * s, self.y * s)
    }
    #[inline(always)]
    fn scalef(self, s: f64) -> Self {
        V2::new(self.x * s, self.y * s)
    }
}

impl<T: Real> Add for V2<T> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        V2::new(self.x + o.x, self.y + o.y)
    }
}

impl<T: Real> Sub for V2<T> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        V2::new(self.x - o.x, self.y - o.y)
    }
}

impl<T: Real> Mul<T> for V2<T> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, s: T) -> Self {
        self.scale(s)
    }
}

/// The state-independent inertia of one link in its reduced coordinates
/// (tip mass included), and where its coordinates sit in psi.
#[derive(Debug, Clone)]
struct LinkInertia {
    /// `int dm`, `int x dm`, `int x^2 dm`.
    m: f64,
    m1: f64,
    m2: f64,
    /// `int phi_j dm`, `int x phi_j dm`.
    mu: [f64; MAX_MODES],
    chi: [f64; MAX_MODES],
    /// `int phi_i phi_j dm`, row-major with stride MAX_MODES.
    phi: [f64; MAX_MODES * MAX_MODES],
    /// Index of `q_k1` in psi.
    q0: usize,
}

/// What the state-dependent part of one link's kinematics needs.
#[derive(Debug, Clone, Copy)]
struct LinkKin<T, const N: usize> {
    e: V2<T>,
    n: V2<T>,
    /// `mu . q`, `Phi q`, `q^T Phi q`.
    mu_q: T,
    phi_q: [T; N],
    q_phi_q: T,
}

/// The kinematics at one configuration psi.
#[derive(Debug, Clone, Copy)]
struct Kin<T, const N: usize> {
    /// `R(th0) p`: joint 1 from the station's centre of mass.
    rp: V2<T>,
    links: [LinkKin<T, N>; 2],
    /// Link 1's tip deflection `w1(l1)` and `u1(l1) = l1 n1 - w1(l1) e1`.
    w_tip: T,
    u_tip: V2<T>,
}

/// The robot: parameters plus everything that does not depend on the state.
#[derive(Debug, Clone)]
pub struct Robot {
    pub params: RobotParams,
    pub modes: [LinkModes; 2],
    n_modes: usize,
    n_dof: usize,
    links: [LinkInertia; 2],
    /// `phi_1j(l1)`: link 1's modes at its tip (link 2's root).
    tip_1: [f64; MAX_MODES],
    /// Tangent convention: `phi_1j'(l1)`, link 2's root angle turning with
    /// link 1's tip slope (`a2 = th0 + th1 + th2 + w1'(l1)`).
    tip_slope_1: Option<[f64; MAX_MODES]>,
    /// `c_k = d a_k / d psi`.
    root_angle_gradient: [[f64; MAX_DOF]; 2],
    /// `m0 + m_1 + m_2`, the translation block of M (summed as there).
    translation_mass: f64,
    damping: DMatrix<f64>,
    stiffness: DMatrix<f64>,
    /// Diagonals of C and K.
    damping_diag: [f64; MAX_DOF],
    stiffness_diag: [f64; MAX_DOF],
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

    /// Root angle rates `(a1', a2')` for velocities (or positions, accelerations) `x`:
    /// `a1 = th0 + th1`, `a2 = a1 + th2` (+ `w1'(l1)` in the tangent convention).
    #[inline(always)]
    fn root_rates<T: Real, const N: usize>(&self, x: &[T]) -> (T, T) {
        let a1 = x[TH0] + x[TH1];
        let mut a2 = a1 + x[TH2];
        if let Some(slope) = &self.tip_slope_1 {
            for j in 0..N {
                a2 += x[5 + j] * slope[j];
            }
        }
        (a1, a2)
    }

    /// The configuration-dependent kinematics (MODEL.md Sec. 2) at psi.
    #[inline(always)]
    fn kinematics<T: Real, const N: usize>(&self, psi: &[T]) -> Kin<T, N> {
        let [px, py] = self.params.mount_offset;
        let (s0, c0) = psi[TH0].sin_cos();
        let rp = V2::new(c0 * px - s0 * py, s0 * px + c0 * py);
        let (a1, a2) = self.root_rates::<T, N>(psi);
        let link = |k: usize, a: T| {
            let li = &self.links[k];
            let (s, c) = a.sin_cos();
            // e(a) = (-sin a, cos a), n(a) = (-cos a, -sin a).
            let e = V2::new(-s, c);
            let nn = V2::new(-c, -s);
            let q = &psi[li.q0..li.q0 + N];
            let mut mu_q = T::from(0.0);
            let mut phi_q = [T::from(0.0); N];
            let mut q_phi_q = T::from(0.0);
            for i in 0..N {
                mu_q += q[i] * li.mu[i];
                let mut acc = T::from(0.0);
                for j in 0..N {
                    acc += q[j] * li.phi[i * MAX_MODES + j];
                }
                phi_q[i] = acc;
                q_phi_q += q[i] * acc;
            }
            LinkKin {
                e,
                n: nn,
                mu_q,
                phi_q,
                q_phi_q,
            }
        };
        let links = [link(0, a1), link(1, a2)];
        let mut w_tip = T::from(0.0);
        for j in 0..N {
            w_tip += psi[5 + j] * self.tip_1[j];
        }
        let l1 = self.params.link_length[0];
        let u_tip = links[0].n.scalef(l1) - links[0].e.scale(w_tip);
        Kin {
            rp,
            links,
            w_tip,
            u_tip,
        }
    }

    /// One link's reduced force `(F_V, F_a, F_q)` (module doc) for root
    /// acceleration `A` and, when given, the root angle and modal accelerations
    /// `(a'', q'')` and the root angle and modal rates `(a', q')`.
    #[inline(always)]
    fn link_force<T: Real, const N: usize>(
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
            let mut mu_ddq = T::from(0.0);
            let mut chi_ddq = T::from(0.0);
            for j in 0..N {
                mu_ddq += ddq[j] * li.mu[j];
                chi_ddq += ddq[j] * li.chi[j];
            }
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
            let mut mu_dq = T::from(0.0);
            let mut phiq_dq = T::from(0.0);
            for j in 0..N {
                mu_dq += dq[j] * li.mu[j];
                phiq_dq += dq[j] * kin.phi_q[j];
            }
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
    fn inertial_forces<T: Real, const N: usize>(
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
    fn mass_matrix_lower<const N: usize, const D: usize, const E: usize>(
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
    fn add_link_mass<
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

    /// Forward dynamics: `psi'' = M^-1 (B u - H - C psi' - K psi)`. u: (2,) [N m].
    pub fn accelerations(&self, psi: &[f64], dpsi: &[f64], u: &[f64]) -> Result<DVector<f64>> {
        self.check_state(psi, Some(dpsi))?;
        check_len("u", u, 2)?;
        check_finite("u", u)?;
        let mut out = DVector::zeros(self.n_dof);
        self.accelerations_unchecked(psi, dpsi, [u[0], u[1]], out.as_mut_slice())?;
        Ok(out)
    }

    /// [`Robot::accelerations`] into `out` (n_dof,), allocating nothing: the
    /// kernel of every simulation step.
    pub fn accelerations_into(
        &self,
        psi: &[f64],
        dpsi: &[f64],
        u: [f64; 2],
        out: &mut [f64],
    ) -> Result<()> {
        self.check_state(psi, Some(dpsi))?;
        check_finite("u", &u)?;
        check_len("out", out, self.n_dof)?;
        self.accelerations_unchecked(psi, dpsi, u, out)
    }

    /// Forward dynamics with the shapes known right and the inputs finite.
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
    fn forward_dynamics<const N: usize, const D: usize, const E: usize>(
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

    /// Roots of both links: `r_J1 = r0 + R(th0) p`, `r_J2 = r_J1 + l1 e1 + w1(l1) n1`.
    fn roots<const N: usize>(&self, psi: &[f64], kin: &Kin<f64, N>) -> [V2<f64>; 2] {
        let r1 = V2::new(psi[X0], psi[Y0]) + kin.rp;
        let K1 = &kin.links[0];
        let r2 = r1 + K1.e.scalef(self.params.link_length[0]) + K1.n.scale(kin.w_tip);
        [r1, r2]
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
    fn first_moment<const N: usize>(&self, psi: &[f64], kin: &Kin<f64, N>) -> V2<f64> {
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
    fn link_momenta<const N: usize>(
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

    fn angular_momentum_of<const N: usize>(&self, psi: &[f64], dpsi: &[f64]) -> f64 {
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
    use crate::linalg::dual::Dual;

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
