//! The paper's closed-form stable inverse (11)-(15) for the harmonic family (5)
//! (MODEL.md Sec. 6), with pre- and post-actuation, the station motion from
//! momentum, the torque, and the derivatives of everything with respect to the
//! coefficients.
//!
//! In scaled time `s = t / tf`, `J_f = tf J`, `B_f = B / tf` and
//! `y_d''(s) = sum_i C_i sin(w_i s)`, `w_i = 2 pi i`, `C_i = diag(dy) w_i c_i`.
//! With `R_i = (I + J_f^2 / w_i^2)^-1`, the bounded solutions of (10) are
//!
//! ```text
//! q~1(s) = sum_i R_i [ (e^{J_sf s}     - cos(w_i s)) B_sf - J_sf B_sf sin(w_i s) / w_i ] diag(dy) c_i   (11), q~1(0) = 0
//! q~2(s) = sum_i R_i [ (e^{J_uf (s-1)} - cos(w_i s)) B_uf - J_uf B_uf sin(w_i s) / w_i ] diag(dy) c_i   (12), q~2(1) = 0
//! ```
//!
//! and (13): `qbar = X_u e^{J_u t} q~2(0)` before 0 (pre-actuation),
//! `X_s q~1 + X_u q~2` on [0, tf], `X_s e^{J_s (t - tf)} q~1(1)` after tf
//! (post-actuation). Everything is linear in c except the torque (15), so each
//! signal is stored as a base plus one column per coefficient; the columns are
//! the exact derivatives.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector};

use crate::dynamics::{Robot, TH1, TH2};
use crate::error::{check_finite, Error, Result};
use crate::trajectory::Harmonic;
use crate::zero_dynamics::ZeroDynamics;

/// How the torque of (15) is computed from the inverse's psi*.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TorqueModel {
    /// The theta rows of the nonlinear equations (1): `[M(psi) psi'' + H(psi, psi')]_theta`.
    Nonlinear,
    /// The theta rows of the linearized equations: `[M_ref psi'']_theta`.
    Linear,
}

impl TorqueModel {
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "nonlinear" => Ok(TorqueModel::Nonlinear),
            "linear" => Ok(TorqueModel::Linear),
            other => Err(Error::invalid(
                "torque",
                "\"nonlinear\" or \"linear\"",
                format!("{other:?}"),
            )),
        }
    }
}

/// Decay of the pre- and post-actuation tails at which the horizon is cut.
pub const TAIL_DECAY: f64 = 1e-6;

/// The stable inverse sampled at times `t`. Arrays are row-major with one row
/// per time; the coefficient derivatives `d*_dc` have shape
/// `(m, width, n_c)` with coefficient index `2 i + k` for `c[i][k]`.
#[derive(Debug, Clone, Default)]
pub struct InverseSamples {
    pub t: Vec<f64>,
    pub n_q: usize,
    pub n_dof: usize,
    pub n_c: usize,
    pub y_d: Vec<f64>,
    pub dy_d: Vec<f64>,
    pub ddy_d: Vec<f64>,
    pub q: Vec<f64>,
    pub dq: Vec<f64>,
    pub ddq: Vec<f64>,
    pub v: Vec<f64>,
    pub dv: Vec<f64>,
    pub ddv: Vec<f64>,
    pub theta: Vec<f64>,
    pub psi: Vec<f64>,
    pub dpsi: Vec<f64>,
    pub ddpsi: Vec<f64>,
    pub u: Vec<f64>,
    pub dq_dc: Vec<f64>,
    pub dv_dc: Vec<f64>,
    pub ddv_dc: Vec<f64>,
    pub du_dc: Vec<f64>,
    /// `(t_start, t_end)`: where the tails have decayed to `TAIL_DECAY`.
    pub horizon: (f64, f64),
}

/// The closed-form stable inverse of one trajectory.
pub struct StableInverse<'a> {
    robot: &'a Robot,
    zd: &'a ZeroDynamics,
    traj: Harmonic,
    torque: TorqueModel,
    /// Per harmonic: `P_i = R_i B_f diag(dy)` and `P'_i = R_i J_f B_f diag(dy) / w_i`, stable and unstable.
    ps: Vec<(DMatrix<f64>, DMatrix<f64>)>,
    pu: Vec<(DMatrix<f64>, DMatrix<f64>)>,
    /// q~1(1) and q~2(0) per harmonic (n_s x 2 and n_u x 2 blocks).
    q1_end: Vec<DMatrix<f64>>,
    q2_start: Vec<DMatrix<f64>>,
}

impl<'a> StableInverse<'a> {
    pub fn new(
        robot: &'a Robot,
        zd: &'a ZeroDynamics,
        traj: Harmonic,
        torque: TorqueModel,
    ) -> Result<Self> {
        if zd.n_q() != 2 * robot.n_modes() {
            return Err(Error::shape(
                "zero dynamics",
                format!("{} elastic coordinates", 2 * robot.n_modes()),
                format!("{}", zd.n_q()),
            ));
        }
        let tf = traj.tf;
        let d = traj.delta();
        let Dy = DMatrix::from_diagonal(&DVector::from_column_slice(&d));
        let coeffs =
            |J: &DMatrix<f64>, B: &DMatrix<f64>| -> Result<Vec<(DMatrix<f64>, DMatrix<f64>)>> {
                let (Jf, Bf) = (J * tf, B / tf);
                let n = J.nrows();
                (0..traj.n_harmonics())
                    .map(|i| {
                        let w = 2.0 * std::f64::consts::PI * (i + 1) as f64;
                        let R = (DMatrix::identity(n, n) + &Jf * &Jf / (w * w))
                            .try_inverse()
                            .ok_or_else(|| Error::Singular {
                                what: format!("I + J_f^2 / w_{}^2 (resonance)", i + 1),
                            })?;
                        let P = &R * &Bf * &Dy;
                        let Pp = &R * &Jf * &Bf * &Dy / w;
                        Ok((P, Pp))
                    })
                    .collect()
            };
        let ps = coeffs(&zd.J_s, &zd.B_s)?;
        let pu = coeffs(&zd.J_u, &zd.B_u)?;
        let mut inv = StableInverse {
            robot,
            zd,
            traj,
            torque,
            ps,
            pu,
            q1_end: vec![],
            q2_start: vec![],
        };
        inv.q1_end = (0..inv.traj.n_harmonics())
            .map(|i| inv.q1_harmonic(i, 1.0, &(&zd.J_s * tf).exp()))
            .collect();
        let eu = (&zd.J_u * (-tf)).exp();
        inv.q2_start = (0..inv.traj.n_harmonics())
            .map(|i| inv.q2_harmonic(i, 0.0, &eu))
            .collect();
        Ok(inv)
    }

    pub fn trajectory(&self) -> &Harmonic {
        &self.traj
    }

    /// `(t_start, t_end)` of the horizon: `-t_pre` and `tf + t_post`.
    pub fn horizon(&self) -> (f64, f64) {
        let (pre, post) = self.zd.tail_lengths(TAIL_DECAY);
        (-pre, self.traj.tf + post)
    }

    /// Harmonic i's share of q~1(s), n_s x 2, given `e^{J_sf s}`.
    fn q1_harmonic(&self, i: usize, s: f64, exp_s: &DMatrix<f64>) -> DMatrix<f64> {
        let w = 2.0 * std::f64::consts::PI * (i + 1) as f64;
        let (P, Pp) = &self.ps[i];
        exp_s * P - P * (w * s).cos() - Pp * (w * s).sin()
    }

    /// Harmonic i's share of q~2(s), n_u x 2, given `e^{J_uf (s - 1)}`.
    fn q2_harmonic(&self, i: usize, s: f64, exp_u: &DMatrix<f64>) -> DMatrix<f64> {
        let w = 2.0 * std::f64::consts::PI * (i + 1) as f64;
        let (P, Pp) = &self.pu[i];
        exp_u * P - P * (w * s).cos() - Pp * (w * s).sin()
    }

    /// `(q~1, q~2)` at time t for the trajectory's coefficients (for tests).
    pub fn decoupled(&self, t: f64) -> (DVector<f64>, DVector<f64>) {
        let c = self.flat_coeffs();
        let (a, b) = self.decoupled_columns(t);
        (&a * &c, &b * &c)
    }

    fn flat_coeffs(&self) -> DVector<f64> {
        DVector::from_iterator(
            2 * self.traj.n_harmonics(),
            self.traj.coeffs.iter().flatten().copied(),
        )
    }

    /// `q~1` and `q~2` as (n_s x n_c) and (n_u x n_c) maps from the flat coefficients.
    fn decoupled_columns(&self, t: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        let zd = self.zd;
        let tf = self.traj.tf;
        let nh = self.traj.n_harmonics();
        let (ns, nu) = (zd.J_s.nrows(), zd.J_u.nrows());
        let mut a = DMatrix::zeros(ns, 2 * nh);
        let mut b = DMatrix::zeros(nu, 2 * nh);
        let s = t / tf;
        if s <= 0.0 {
            let e = (&zd.J_u * t).exp();
            for i in 0..nh {
                b.columns_mut(2 * i, 2).copy_from(&(&e * &self.q2_start[i]));
            }
        } else if s >= 1.0 {
            let e = (&zd.J_s * (t - tf)).exp();
            for i in 0..nh {
                a.columns_mut(2 * i, 2).copy_from(&(&e * &self.q1_end[i]));
            }
        } else {
            let es = (&zd.J_s * t).exp();
            let eu = (&zd.J_u * (t - tf)).exp();
            for i in 0..nh {
                a.columns_mut(2 * i, 2)
                    .copy_from(&self.q1_harmonic(i, s, &es));
                b.columns_mut(2 * i, 2)
                    .copy_from(&self.q2_harmonic(i, s, &eu));
            }
        }
        (a, b)
    }

    /// `qbar(t)` as a (2 nq x n_c) map from the flat coefficients.
    fn qbar_columns(&self, t: f64) -> DMatrix<f64> {
        let (a, b) = self.decoupled_columns(t);
        &self.zd.X_s * a + &self.zd.X_u * b
    }

    /// Evaluate everything at the times `t` [s], with coefficient derivatives
    /// when `derivatives` is set.
    pub fn evaluate(&self, t: &[f64], derivatives: bool) -> Result<InverseSamples> {
        let c = self.flat_coeffs();
        evaluate_family(
            self.robot,
            self.zd,
            self,
            &c,
            t,
            self.torque,
            derivatives,
            self.horizon(),
        )
    }
}

impl FamilyColumns for StableInverse<'_> {
    fn n_c(&self) -> usize {
        2 * self.traj.n_harmonics()
    }

    fn tf(&self) -> f64 {
        self.traj.tf
    }

    fn y0(&self) -> [f64; 2] {
        self.traj.y0
    }

    fn output_columns(&self, ti: f64) -> OutputColumns {
        let nh = self.traj.n_harmonics();
        let nc = 2 * nh;
        let tf = self.traj.tf;
        let d = self.traj.delta();
        let s = ti / tf;
        let inside = s > 0.0 && s < 1.0;
        // Output: base + columns (2 x n_c) for y - y0, y', y''.
        let (mut Y, mut dY, mut ddY) = (
            DMatrix::zeros(2, nc),
            DMatrix::zeros(2, nc),
            DMatrix::zeros(2, nc),
        );
        let mut y_base = DVector::from_column_slice(&if s >= 1.0 { d } else { [0.0, 0.0] });
        let mut dy_base = DVector::zeros(2);
        if inside {
            y_base = DVector::from_column_slice(&[d[0] * s, d[1] * s]);
            dy_base = DVector::from_column_slice(&[d[0] / tf, d[1] / tf]);
            for i in 0..nh {
                let w = 2.0 * std::f64::consts::PI * (i + 1) as f64;
                let (sn, cs) = (w * s).sin_cos();
                for k in 0..2 {
                    Y[(k, 2 * i + k)] = -d[k] * sn / w;
                    dY[(k, 2 * i + k)] = -d[k] / tf * cs;
                    ddY[(k, 2 * i + k)] = d[k] / (tf * tf) * w * sn;
                }
            }
        }
        (y_base, dy_base, Y, dY, ddY)
    }

    fn qbar_columns(&self, t: f64) -> DMatrix<f64> {
        StableInverse::qbar_columns(self, t)
    }
}

/// `(y_base, dy_base, Y, dY, ddY)`: the output relative to y0 and its rate as
/// a base (2,) plus columns (2 x n_c) per coefficient, and the acceleration's columns.
pub type OutputColumns = (
    DVector<f64>,
    DVector<f64>,
    DMatrix<f64>,
    DMatrix<f64>,
    DMatrix<f64>,
);

/// An output family linear in its flat coefficients, with its exact linear stable inverse.
pub trait FamilyColumns {
    fn n_c(&self) -> usize;
    fn tf(&self) -> f64;
    fn y0(&self) -> [f64; 2];
    /// The output at t as maps of the coefficients.
    fn output_columns(&self, t: f64) -> OutputColumns;
    /// `qbar(t)` of (13) as a (2 nq x n_c) map of the coefficients.
    fn qbar_columns(&self, t: f64) -> DMatrix<f64>;
}

/// Everything at the times `t` [s] for any family whose output and linear
/// inverse are linear maps of its flat coefficients `c` (the harmonics of (5),
/// the splines of `family`), with coefficient derivatives when `derivatives`
/// is set.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_family<F: FamilyColumns + ?Sized>(
    robot: &Robot,
    zd: &ZeroDynamics,
    fam: &F,
    coeffs: &DVector<f64>,
    t: &[f64],
    torque: TorqueModel,
    derivatives: bool,
    horizon: (f64, f64),
) -> Result<InverseSamples> {
    check_finite("t", t)?;
    let nq = zd.n_q();
    let nd = robot.n_dof();
    let nc = fam.n_c();
    if coeffs.len() != nc {
        return Err(Error::shape(
            "coefficients",
            format!("({nc},)"),
            format!("({},)", coeffs.len()),
        ));
    }
    let c = coeffs.clone();
    let m = t.len();
    let mut out = InverseSamples {
        t: t.to_vec(),
        n_q: nq,
        n_dof: nd,
        n_c: nc,
        horizon,
        ..Default::default()
    };
    let reserve = |w: usize| Vec::with_capacity(m * w);
    out.y_d = reserve(2);
    out.dy_d = reserve(2);
    out.ddy_d = reserve(2);
    out.q = reserve(nq);
    out.dq = reserve(nq);
    out.ddq = reserve(nq);
    out.v = reserve(3);
    out.dv = reserve(3);
    out.ddv = reserve(3);
    out.theta = reserve(2);
    out.psi = reserve(nd);
    out.dpsi = reserve(nd);
    out.ddpsi = reserve(nd);
    out.u = reserve(2);
    if derivatives {
        out.dq_dc = reserve(nq * nc);
        out.dv_dc = reserve(3 * nc);
        out.ddv_dc = reserve(3 * nc);
        out.du_dc = reserve(2 * nc);
    }
    let A_low = zd.A.rows(nq, nq).into_owned();
    let Bz_low = zd.B_z.rows(nq, nq).into_owned();
    for &ti in t {
        let (y_base, dy_base, Y, dY, ddY) = fam.output_columns(ti);
        let Qbar = fam.qbar_columns(ti);
        let Q = Qbar.rows(0, nq).into_owned();
        let dQ = Qbar.rows(nq, nq).into_owned();
        let ddQ = &A_low * &Qbar + &Bz_low * &ddY;
        // Station (Sec. 5) and joints: theta = T_y y - G q.
        let V = &zd.S_q * &Q + &zd.S_y * &Y;
        let v_base = &zd.S_y * &y_base;
        let dV = &zd.S_q * &dQ + &zd.S_y * &dY;
        let dv_base = &zd.S_y * &dy_base;
        let ddV = &zd.S_q * &ddQ + &zd.S_y * &ddY;
        let y0 = DVector::from_column_slice(&fam.y0());
        let Th = &zd.T_y * &Y - &zd.G * &Q;
        let th_base = &zd.T_y * (&y_base + &y0);
        let dTh = &zd.T_y * &dY - &zd.G * &dQ;
        let dth_base = &zd.T_y * &dy_base;
        let ddTh = &zd.T_y * &ddY - &zd.G * &ddQ;
        // Values at the trajectory's own coefficients.
        let yv = &y_base + &Y * &c + &y0;
        let dyv = &dy_base + &dY * &c;
        let ddyv = &ddY * &c;
        let (q, dq, ddq) = (&Q * &c, &dQ * &c, &ddQ * &c);
        let (v, dv, ddv) = (&v_base + &V * &c, &dv_base + &dV * &c, &ddV * &c);
        let (th, dth, ddth) = (&th_base + &Th * &c, &dth_base + &dTh * &c, &ddTh * &c);
        let stack = |a: &DVector<f64>, b: &DVector<f64>, q: &DVector<f64>| {
            let mut p = Vec::with_capacity(nd);
            p.extend_from_slice(a.as_slice());
            p.extend_from_slice(b.as_slice());
            p.extend_from_slice(q.as_slice());
            p
        };
        let psi = stack(&v, &th, &q);
        let dpsi = stack(&dv, &dth, &dq);
        let ddpsi = stack(&ddv, &ddth, &ddq);
        let u = torque_at(robot, zd, torque, &psi, &dpsi, &ddpsi)?;
        out.y_d.extend_from_slice(yv.as_slice());
        out.dy_d.extend_from_slice(dyv.as_slice());
        out.ddy_d.extend_from_slice(ddyv.as_slice());
        out.q.extend_from_slice(q.as_slice());
        out.dq.extend_from_slice(dq.as_slice());
        out.ddq.extend_from_slice(ddq.as_slice());
        out.v.extend_from_slice(v.as_slice());
        out.dv.extend_from_slice(dv.as_slice());
        out.ddv.extend_from_slice(ddv.as_slice());
        out.theta.extend_from_slice(th.as_slice());
        out.u.extend_from_slice(&u);
        if derivatives {
            push_rows(&mut out.dq_dc, &Q);
            push_rows(&mut out.dv_dc, &V);
            push_rows(&mut out.ddv_dc, &dV);
            // Torque: directional derivative along each coefficient's column.
            let mut du = DMatrix::zeros(2, nc);
            for j in 0..nc {
                let dir = |a: &DMatrix<f64>, b: &DMatrix<f64>, q: &DMatrix<f64>| {
                    stack(
                        &a.column(j).into_owned(),
                        &b.column(j).into_owned(),
                        &q.column(j).into_owned(),
                    )
                };
                let (p1, p2, p3) = (
                    dir(&V, &Th, &Q),
                    dir(&dV, &dTh, &dQ),
                    dir(&ddV, &ddTh, &ddQ),
                );
                let g = torque_directional(robot, zd, torque, &psi, &dpsi, &ddpsi, &p1, &p2, &p3)?;
                du[(0, j)] = g[0];
                du[(1, j)] = g[1];
            }
            push_rows(&mut out.du_dc, &du);
        }
        out.psi.extend_from_slice(&psi);
        out.dpsi.extend_from_slice(&dpsi);
        out.ddpsi.extend_from_slice(&ddpsi);
    }
    Ok(out)
}

/// (15): the joint torque that makes psi* happen.
fn torque_at(
    robot: &Robot,
    zd: &ZeroDynamics,
    torque: TorqueModel,
    psi: &[f64],
    dpsi: &[f64],
    ddpsi: &[f64],
) -> Result<[f64; 2]> {
    match torque {
        TorqueModel::Nonlinear => {
            let f = robot.inverse_dynamics(psi, dpsi, ddpsi)?;
            Ok([f[TH1], f[TH2]])
        }
        TorqueModel::Linear => {
            let f = &zd.M_ref * DVector::from_column_slice(ddpsi);
            Ok([f[TH1], f[TH2]])
        }
    }
}

/// Derivative of the torque along `(d psi, d dpsi, d ddpsi)`: exact for the
/// linear torque; a central difference (relative step 1e-6, error ~1e-10
/// relative) for the nonlinear one, whose dependence on psi is trigonometric.
#[allow(clippy::too_many_arguments)]
fn torque_directional(
    robot: &Robot,
    zd: &ZeroDynamics,
    torque: TorqueModel,
    psi: &[f64],
    dpsi: &[f64],
    ddpsi: &[f64],
    a: &[f64],
    b: &[f64],
    c: &[f64],
) -> Result<[f64; 2]> {
    if torque == TorqueModel::Linear {
        return torque_at(
            robot,
            zd,
            torque,
            &vec![0.0; psi.len()],
            &vec![0.0; psi.len()],
            c,
        );
    }
    let size = a
        .iter()
        .chain(b)
        .chain(c)
        .fold(0.0f64, |m, x| m.max(x.abs()));
    if size == 0.0 {
        return Ok([0.0, 0.0]);
    }
    let h = 1e-6 / size.max(1e-300)
        * 1.0f64.max(psi.iter().fold(0.0f64, |m, x| m.max(x.abs())).min(1.0));
    let shift = |x: &[f64], dx: &[f64], s: f64| -> Vec<f64> {
        x.iter().zip(dx).map(|(x, d)| x + s * d).collect()
    };
    let up = torque_at(
        robot,
        zd,
        torque,
        &shift(psi, a, h),
        &shift(dpsi, b, h),
        &shift(ddpsi, c, h),
    )?;
    let dn = torque_at(
        robot,
        zd,
        torque,
        &shift(psi, a, -h),
        &shift(dpsi, b, -h),
        &shift(ddpsi, c, -h),
    )?;
    Ok([(up[0] - dn[0]) / (2.0 * h), (up[1] - dn[1]) / (2.0 * h)])
}

fn push_rows(out: &mut Vec<f64>, m: &DMatrix<f64>) {
    for r in 0..m.nrows() {
        for c in 0..m.ncols() {
            out.push(m[(r, c)]);
        }
    }
}
