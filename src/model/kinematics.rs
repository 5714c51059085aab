//! The kinematics at one configuration: each link's axis and deflection
//! directions, its modal sums, and link 1's tip (link 2's root), over any
//! [`Real`] (f64, or dual numbers for exact derivatives).
#![allow(non_snake_case)]

use std::ops::{Add, Mul, Sub};

use crate::model::params::MAX_MODES;
use crate::model::Real;

use super::robot::{Robot, TH0, TH1, TH2, X0, Y0};

/// A planar vector over any [`Real`].
#[derive(Debug, Clone, Copy)]
pub(super) struct V2<T> {
    pub(super) x: T,
    pub(super) y: T,
}

impl<T: Real> V2<T> {
    #[inline(always)]
    pub(super) fn new(x: T, y: T) -> Self {
        V2 { x, y }
    }
    #[inline(always)]
    pub(super) fn dot(self, o: Self) -> T {
        self.x * o.x + self.y * o.y
    }
    #[inline(always)]
    pub(super) fn cross(self, o: Self) -> T {
        self.x * o.y - self.y * o.x
    }
    #[inline(always)]
    pub(super) fn scale(self, s: T) -> Self {
        V2::new(self.x * s, self.y * s)
    }
    #[inline(always)]
    pub(super) fn scalef(self, s: f64) -> Self {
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

/// What the state-dependent part of one link's kinematics needs.
#[derive(Debug, Clone, Copy)]
pub(super) struct LinkKin<T, const N: usize> {
    pub(super) e: V2<T>,
    pub(super) n: V2<T>,
    /// `mu . q`, `Phi q`, `q^T Phi q`.
    pub(super) mu_q: T,
    pub(super) phi_q: [T; N],
    pub(super) q_phi_q: T,
}

/// The kinematics at one configuration psi.
#[derive(Debug, Clone, Copy)]
pub(super) struct Kin<T, const N: usize> {
    /// `R(th0) p`: joint 1 from the station's centre of mass.
    pub(super) rp: V2<T>,
    pub(super) links: [LinkKin<T, N>; 2],
    /// Link 1's tip deflection `w1(l1)` and `u1(l1) = l1 n1 - w1(l1) e1`.
    pub(super) w_tip: T,
    pub(super) u_tip: V2<T>,
}

impl Robot {
    /// Root angle rates `(a1', a2')` for velocities (or positions, accelerations) `x`:
    /// `a1 = th0 + th1`, `a2 = a1 + th2` (+ `w1'(l1)` in the tangent convention).
    #[inline(always)]
    pub(super) fn root_rates<T: Real, const N: usize>(&self, x: &[T]) -> (T, T) {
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
    pub(super) fn kinematics<T: Real, const N: usize>(&self, psi: &[T]) -> Kin<T, N> {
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

    /// Roots of both links: `r_J1 = r0 + R(th0) p`, `r_J2 = r_J1 + l1 e1 + w1(l1) n1`.
    pub(super) fn roots<const N: usize>(&self, psi: &[f64], kin: &Kin<f64, N>) -> [V2<f64>; 2] {
        let r1 = V2::new(psi[X0], psi[Y0]) + kin.rp;
        let K1 = &kin.links[0];
        let r2 = r1 + K1.e.scalef(self.params.link_length[0]) + K1.n.scale(kin.w_tip);
        [r1, r2]
    }
}
