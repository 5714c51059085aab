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
//! the exact derivatives. The torque's derivatives are exact too: the
//! nonlinear theta rows of (1) are evaluated once on dual numbers carrying
//! every coefficient direction ([`crate::linalg::dual`]).
//!
//! With `J = V diag(lambda) V^-1` ([`crate::zero_dynamics::Diagonalization`]),
//! `X e^{J t} W = sum_k Re(e^{lambda_k t} (X V)_k (V^-1 W)_k)`: every phase of
//! (13) is a short sum of complex exponentials with coefficient rows formed
//! once per trajectory, so a sample costs a few exponentials and small
//! products, and nothing is allocated per sample.
#![allow(non_snake_case)]

use nalgebra::{Complex, DMatrix, DVector};

use crate::error::{check_finite, Error, Result};
use crate::family::harmonic::Harmonic;
use crate::linalg::dual::Dual;
use crate::model::{Robot, MAX_DOF, TH1, TH2};
use crate::zero_dynamics::{Diagonalization, ZeroDynamics, TAIL_DECAY};

use super::{InverseSamples, TorqueModel};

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
    /// The phases of (13) as sums of exponentials, when J_s and J_u diagonalize.
    modal: Option<ModalInverse>,
}

/// `Re sum_k w_k e^{lambda_k (t - shift)} a_k b_k^T`: the `X e^{J (t - shift)} W`
/// of one phase of (13) through the eigenvectors, one term per eigenvalue in
/// the upper half-plane (weight 2 for a complex pair).
#[derive(Debug, Clone)]
struct ExpSum {
    shift: f64,
    lambda: Vec<Complex<f64>>,
    /// Real and imaginary parts of `w_k a_k b_k^T` (2 nq x n_c, column-major)
    /// and of `w_k a_k (b_k . c)` at the trajectory's coefficients (2 nq),
    /// with `a_k = (X V)[:, k]`, `b_k = (V^-1 W)[k, :]`.
    ab: Vec<(Vec<f64>, Vec<f64>)>,
    abc: Vec<(Vec<f64>, Vec<f64>)>,
}

impl ExpSum {
    /// No terms (an empty stable or unstable part).
    fn new_empty(shift: f64) -> Self {
        ExpSum {
            shift,
            lambda: vec![],
            ab: vec![],
            abc: vec![],
        }
    }

    /// `X e^{J t'} W` through the diagonalization `d` of J.
    fn new(
        d: &Diagonalization,
        X: &DMatrix<f64>,
        W: &DMatrix<f64>,
        c: &DVector<f64>,
        shift: f64,
    ) -> Self {
        let XV = X.map(|x| Complex::new(x, 0.0)) * &d.V;
        let VW = &d.V_inv * W.map(|x| Complex::new(x, 0.0));
        let cc = c.map(|x| Complex::new(x, 0.0));
        let mut out = ExpSum::new_empty(shift);
        let split = |v: &mut dyn Iterator<Item = Complex<f64>>| -> (Vec<f64>, Vec<f64>) {
            v.map(|z| (z.re, z.im)).unzip()
        };
        for (k, &l) in d.lambda.iter().enumerate() {
            // Conjugate pairs are adjacent, upper half-plane first.
            if l.im < 0.0 {
                continue;
            }
            let w = Complex::new(if l.im > 0.0 { 2.0 } else { 1.0 }, 0.0);
            let a = XV.column(k) * w;
            let b = VW.row(k);
            let ab = &a * b;
            let bc = b.transpose().dot(&cc);
            out.lambda.push(l);
            out.ab.push(split(&mut ab.iter().copied()));
            out.abc.push(split(&mut a.iter().map(|z| z * bc)));
        }
        out
    }

    /// `out += Re sum_k ...` at the coefficients (2 nq,).
    #[inline]
    fn add_values(&self, t: f64, out: &mut [f64]) {
        for (l, (re, im)) in self.lambda.iter().zip(&self.abc) {
            let e = (l * (t - self.shift)).exp();
            for ((o, a), b) in out.iter_mut().zip(re).zip(im) {
                *o += e.re * a - e.im * b;
            }
        }
    }

    /// `out += Re sum_k ...` as columns (2 nq x n_c).
    #[inline]
    fn add_columns(&self, t: f64, out: &mut DMatrix<f64>) {
        let out = out.as_mut_slice();
        for (l, (re, im)) in self.lambda.iter().zip(&self.ab) {
            let e = (l * (t - self.shift)).exp();
            for ((o, a), b) in out.iter_mut().zip(re).zip(im) {
                *o += e.re * a - e.im * b;
            }
        }
    }
}

/// The harmonic inverse of (13) in modal form.
#[derive(Debug, Clone)]
struct ModalInverse {
    /// 0 < t < tf: `X_s e^{J_s t} [P_i]` and `X_u e^{J_u (t - tf)} [P^u_i]`.
    inside: [ExpSum; 2],
    /// t <= 0: `X_u e^{J_u t} [q~2(0)_i]`; t >= tf: `X_s e^{J_s (t - tf)} [q~1(1)_i]`.
    pre: ExpSum,
    post: ExpSum,
    /// Per harmonic, the trigonometric part inside: `-(X_s P_i + X_u P^u_i)`
    /// (times cos) and `-(X_s P'_i + X_u P'^u_i)` (times sin), 2 nq x 2, and
    /// the same times the harmonic's two coefficients.
    trig: Vec<(DMatrix<f64>, DMatrix<f64>)>,
    trig_c: Vec<(Vec<f64>, Vec<f64>)>,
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
            modal: None,
        };
        inv.q1_end = (0..inv.traj.n_harmonics())
            .map(|i| inv.q1_harmonic(i, 1.0, &(&zd.J_s * tf).exp()))
            .collect();
        let eu = (&zd.J_u * (-tf)).exp();
        inv.q2_start = (0..inv.traj.n_harmonics())
            .map(|i| inv.q2_harmonic(i, 0.0, &eu))
            .collect();
        inv.modal = inv.modal_form();
        Ok(inv)
    }

    /// The sums of exponentials of (13), when both J_s and J_u diagonalize
    /// (an empty part needs none).
    fn modal_form(&self) -> Option<ModalInverse> {
        let zd = self.zd;
        let (ns, nu) = (zd.J_s.nrows(), zd.J_u.nrows());
        let n2 = zd.A.nrows();
        let tf = self.traj.tf;
        let c = self.flat_coeffs();
        let stack = |blocks: &[DMatrix<f64>], rows: usize| {
            let mut m = DMatrix::zeros(rows, 2 * blocks.len());
            for (i, b) in blocks.iter().enumerate() {
                m.columns_mut(2 * i, 2).copy_from(b);
            }
            m
        };
        let part = |d: &Option<Diagonalization>, X: &DMatrix<f64>, W: DMatrix<f64>, shift: f64| {
            if X.ncols() == 0 {
                return Some(ExpSum::new_empty(shift));
            }
            Some(ExpSum::new(d.as_ref()?, X, &W, &c, shift))
        };
        let P_s: Vec<DMatrix<f64>> = self.ps.iter().map(|p| p.0.clone()).collect();
        let P_u: Vec<DMatrix<f64>> = self.pu.iter().map(|p| p.0.clone()).collect();
        let inside = [
            part(&zd.diag_s, &zd.X_s, stack(&P_s, ns), 0.0)?,
            part(&zd.diag_u, &zd.X_u, stack(&P_u, nu), tf)?,
        ];
        let pre = part(&zd.diag_u, &zd.X_u, stack(&self.q2_start, nu), 0.0)?;
        let post = part(&zd.diag_s, &zd.X_s, stack(&self.q1_end, ns), tf)?;
        let mut trig = Vec::with_capacity(self.ps.len());
        let mut trig_c = Vec::with_capacity(self.ps.len());
        for (i, ((P, Pp), (Pu, Ppu))) in self.ps.iter().zip(&self.pu).enumerate() {
            let cos = -(&zd.X_s * P + &zd.X_u * Pu);
            let sin = -(&zd.X_s * Pp + &zd.X_u * Ppu);
            let ci = DVector::from_column_slice(&[c[2 * i], c[2 * i + 1]]);
            debug_assert_eq!(cos.nrows(), n2);
            trig_c.push((
                (&cos * &ci).as_slice().to_vec(),
                (&sin * &ci).as_slice().to_vec(),
            ));
            trig.push((cos, sin));
        }
        Some(ModalInverse {
            inside,
            pre,
            post,
            trig,
            trig_c,
        })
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

    fn output_values(&self, ti: f64, c: &DVector<f64>) -> [[f64; 2]; 3] {
        // (5) directly: y - y0 = dy (s - sum_i c_i sin(w_i s) / w_i), and derivatives.
        let tf = self.traj.tf;
        let d = self.traj.delta();
        let s = ti / tf;
        if s <= 0.0 {
            return [[0.0; 2]; 3];
        }
        if s >= 1.0 {
            return [d, [0.0; 2], [0.0; 2]];
        }
        let (mut y, mut dy, mut ddy) = ([s; 2], [1.0; 2], [0.0; 2]);
        for i in 0..self.traj.n_harmonics() {
            let w = 2.0 * std::f64::consts::PI * (i + 1) as f64;
            let (sn, cs) = (w * s).sin_cos();
            for k in 0..2 {
                let cik = c[2 * i + k];
                y[k] -= cik * sn / w;
                dy[k] -= cik * cs;
                ddy[k] += cik * w * sn;
            }
        }
        for k in 0..2 {
            y[k] *= d[k];
            dy[k] *= d[k] / tf;
            ddy[k] *= d[k] / (tf * tf);
        }
        [y, dy, ddy]
    }

    fn output_columns_into(&self, ti: f64, out: &mut OutputBuf) {
        let tf = self.traj.tf;
        let d = self.traj.delta();
        let s = ti / tf;
        out.Y.fill(0.0);
        out.dY.fill(0.0);
        out.ddY.fill(0.0);
        out.dy_base = [0.0; 2];
        out.y_base = if s >= 1.0 { d } else { [0.0; 2] };
        if s > 0.0 && s < 1.0 {
            out.y_base = [d[0] * s, d[1] * s];
            out.dy_base = [d[0] / tf, d[1] / tf];
            for i in 0..self.traj.n_harmonics() {
                let w = 2.0 * std::f64::consts::PI * (i + 1) as f64;
                let (sn, cs) = (w * s).sin_cos();
                for k in 0..2 {
                    out.Y[(k, 2 * i + k)] = -d[k] * sn / w;
                    out.dY[(k, 2 * i + k)] = -d[k] / tf * cs;
                    out.ddY[(k, 2 * i + k)] = d[k] / (tf * tf) * w * sn;
                }
            }
        }
    }

    fn qbar_values_into(&self, t: f64, c: &DVector<f64>, out: &mut [f64]) {
        let Some(m) = &self.modal else {
            out.copy_from_slice((self.qbar_columns(t) * c).as_slice());
            return;
        };
        if !c
            .iter()
            .zip(self.traj.coeffs.iter().flatten())
            .all(|(a, b)| a == b)
        {
            // Coefficients other than the trajectory's own: through the columns.
            let mut cols = DMatrix::zeros(out.len(), c.len());
            self.qbar_columns_into(t, &mut cols);
            out.copy_from_slice((cols * c).as_slice());
            return;
        }
        out.fill(0.0);
        let s = t / self.traj.tf;
        if s <= 0.0 {
            m.pre.add_values(t, out);
        } else if s >= 1.0 {
            m.post.add_values(t, out);
        } else {
            m.inside[0].add_values(t, out);
            m.inside[1].add_values(t, out);
            for (i, (cc, sc)) in m.trig_c.iter().enumerate() {
                let w = 2.0 * std::f64::consts::PI * (i + 1) as f64;
                let (sn, cs) = (w * s).sin_cos();
                for ((o, a), b) in out.iter_mut().zip(cc).zip(sc) {
                    *o += a * cs + b * sn;
                }
            }
        }
    }

    fn qbar_columns_into(&self, t: f64, out: &mut DMatrix<f64>) {
        let Some(m) = &self.modal else {
            out.copy_from(&self.qbar_columns(t));
            return;
        };
        out.fill(0.0);
        let s = t / self.traj.tf;
        if s <= 0.0 {
            m.pre.add_columns(t, out);
        } else if s >= 1.0 {
            m.post.add_columns(t, out);
        } else {
            m.inside[0].add_columns(t, out);
            m.inside[1].add_columns(t, out);
            for (i, (cm, sm)) in m.trig.iter().enumerate() {
                let w = 2.0 * std::f64::consts::PI * (i + 1) as f64;
                let (sn, cs) = (w * s).sin_cos();
                for r in 0..out.nrows() {
                    for k in 0..2 {
                        out[(r, 2 * i + k)] += cm[(r, k)] * cs + sm[(r, k)] * sn;
                    }
                }
            }
        }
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

/// The output columns of [`OutputColumns`] in buffers reused from sample to sample.
#[derive(Debug, Clone)]
pub struct OutputBuf {
    pub y_base: [f64; 2],
    pub dy_base: [f64; 2],
    /// 2 x n_c each.
    pub Y: DMatrix<f64>,
    pub dY: DMatrix<f64>,
    pub ddY: DMatrix<f64>,
}

impl OutputBuf {
    pub fn new(n_c: usize) -> Self {
        OutputBuf {
            y_base: [0.0; 2],
            dy_base: [0.0; 2],
            Y: DMatrix::zeros(2, n_c),
            dY: DMatrix::zeros(2, n_c),
            ddY: DMatrix::zeros(2, n_c),
        }
    }
}

/// An output family linear in its flat coefficients, with its exact linear stable inverse.
///
/// The `*_into` and `*_values` methods have defaults built on the two column
/// maps; a family overrides them to evaluate without allocating.
pub trait FamilyColumns {
    fn n_c(&self) -> usize;
    fn tf(&self) -> f64;
    fn y0(&self) -> [f64; 2];
    /// The output at t as maps of the coefficients.
    fn output_columns(&self, t: f64) -> OutputColumns;
    /// `qbar(t)` of (13) as a (2 nq x n_c) map of the coefficients.
    fn qbar_columns(&self, t: f64) -> DMatrix<f64>;

    /// [`FamilyColumns::output_columns`] into `out`.
    fn output_columns_into(&self, t: f64, out: &mut OutputBuf) {
        let (y_base, dy_base, Y, dY, ddY) = self.output_columns(t);
        out.y_base = [y_base[0], y_base[1]];
        out.dy_base = [dy_base[0], dy_base[1]];
        out.Y.copy_from(&Y);
        out.dY.copy_from(&dY);
        out.ddY.copy_from(&ddY);
    }

    /// `(y_d - y0, y_d', y_d'')` at t for the coefficients c.
    fn output_values(&self, t: f64, c: &DVector<f64>) -> [[f64; 2]; 3] {
        let (y_base, dy_base, Y, dY, ddY) = self.output_columns(t);
        let (y, dy, ddy) = (y_base + Y * c, dy_base + dY * c, ddY * c);
        [[y[0], y[1]], [dy[0], dy[1]], [ddy[0], ddy[1]]]
    }

    /// [`FamilyColumns::qbar_columns`] into `out` (2 nq x n_c).
    fn qbar_columns_into(&self, t: f64, out: &mut DMatrix<f64>) {
        out.copy_from(&self.qbar_columns(t));
    }

    /// `qbar(t) c` into `out` (2 nq,).
    fn qbar_values_into(&self, t: f64, c: &DVector<f64>, out: &mut [f64]) {
        out.copy_from_slice((self.qbar_columns(t) * c).as_slice());
    }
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
    let c = coeffs;
    let m = t.len();
    let mut out = InverseSamples::with_capacity(nq, nd, nc, m, derivatives);
    out.t = t.to_vec();
    out.horizon = horizon;
    let maps = Maps::new(zd);
    let y0 = fam.y0();
    let mut qbar = vec![0.0; 2 * nq];
    let mut ws = derivatives.then(|| Columns::new(nq, nc));
    for &ti in t {
        // psi* = (v, theta, q) and its derivatives (Secs. 5-6).
        let (mut psi, mut dpsi, mut ddpsi) = ([0.0; MAX_DOF], [0.0; MAX_DOF], [0.0; MAX_DOF]);
        let (y, dy, ddy) = match &mut ws {
            None => {
                let [y, dy, ddy] = fam.output_values(ti, c);
                fam.qbar_values_into(ti, c, &mut qbar);
                maps.values(&qbar, [y, dy, ddy], y0, [&mut psi, &mut dpsi, &mut ddpsi]);
                (y, dy, ddy)
            }
            Some(w) => {
                fam.output_columns_into(ti, &mut w.out);
                fam.qbar_columns_into(ti, &mut w.Qbar);
                w.derived(&maps);
                w.values(&maps, c, y0, [&mut psi, &mut dpsi, &mut ddpsi])
            }
        };
        let (psi, dpsi, ddpsi) = (&psi[..nd], &dpsi[..nd], &ddpsi[..nd]);
        let u = torque_at(robot, &maps, torque, psi, dpsi, ddpsi)?;
        out.y_d.extend_from_slice(&[y[0] + y0[0], y[1] + y0[1]]);
        out.dy_d.extend_from_slice(&dy);
        out.ddy_d.extend_from_slice(&ddy);
        out.q.extend_from_slice(&psi[5..]);
        out.dq.extend_from_slice(&dpsi[5..]);
        out.ddq.extend_from_slice(&ddpsi[5..]);
        out.v.extend_from_slice(&psi[..3]);
        out.dv.extend_from_slice(&dpsi[..3]);
        out.ddv.extend_from_slice(&ddpsi[..3]);
        out.theta.extend_from_slice(&psi[3..5]);
        out.u.extend_from_slice(&u);
        if let Some(w) = &mut ws {
            push_rows(&mut out.dq_dc, &w.Qbar.rows(0, nq));
            push_rows(&mut out.dv_dc, &w.V);
            push_rows(&mut out.ddv_dc, &w.dV);
            let du = w.torque_columns(robot, &maps, torque, psi, dpsi, ddpsi)?;
            push_rows(&mut out.du_dc, &du);
        }
        out.psi.extend_from_slice(psi);
        out.dpsi.extend_from_slice(dpsi);
        out.ddpsi.extend_from_slice(ddpsi);
    }
    Ok(out)
}

/// The constant maps of Secs. 5-6 from `(qbar, y_d)` to psi*, dense row-major.
struct Maps<'z> {
    zd: &'z ZeroDynamics,
    nq: usize,
    /// The q'' rows of (8): `q'' = A_low qbar + Bz_low y_d''`.
    A_low: DMatrix<f64>,
    Bz_low: DMatrix<f64>,
    /// The theta rows of M_ref (2 x n_dof), for the linear torque.
    M_theta: DMatrix<f64>,
    rows: RowMajor,
}

/// The maps of [`Maps`] row-major, for the column products.
struct RowMajor {
    A_low: Vec<f64>,
    Bz_low: Vec<f64>,
    S_q: Vec<f64>,
    S_y: Vec<f64>,
    G: Vec<f64>,
    T_y: Vec<f64>,
}

/// Row-major copy of a matrix (for the hot loops that index it by hand).
pub(crate) fn row_major(m: &DMatrix<f64>) -> Vec<f64> {
    m.transpose().as_slice().to_vec()
}

impl<'z> Maps<'z> {
    fn new(zd: &'z ZeroDynamics) -> Self {
        let nq = zd.n_q();
        let A_low = zd.A.rows(nq, nq).into_owned();
        let Bz_low = zd.B_z.rows(nq, nq).into_owned();
        let rows = RowMajor {
            A_low: row_major(&A_low),
            Bz_low: row_major(&Bz_low),
            S_q: row_major(&zd.S_q),
            S_y: row_major(&zd.S_y),
            G: row_major(&zd.G),
            T_y: row_major(&zd.T_y),
        };
        Maps {
            zd,
            nq,
            A_low,
            Bz_low,
            M_theta: zd.M_ref.rows(TH1, 2).into_owned(),
            rows,
        }
    }

    /// psi*, psi*', psi*'' from `qbar = (q, q')` and `(y - y0, y', y'')`:
    /// `q'' = A_low qbar + Bz_low y''`, `v = S_q q + S_y (y - y0)`, `theta = T_y y - G q`.
    fn values(&self, qbar: &[f64], y: [[f64; 2]; 3], y0: [f64; 2], out: [&mut [f64; MAX_DOF]; 3]) {
        let (zd, nq) = (self.zd, self.nq);
        let [psi, dpsi, ddpsi] = out;
        for i in 0..nq {
            psi[5 + i] = qbar[i];
            dpsi[5 + i] = qbar[nq + i];
            let mut a = self.Bz_low[(i, 0)] * y[2][0] + self.Bz_low[(i, 1)] * y[2][1];
            for (j, qj) in qbar.iter().enumerate() {
                a += self.A_low[(i, j)] * qj;
            }
            ddpsi[5 + i] = a;
        }
        let ya = [y[0][0] + y0[0], y[0][1] + y0[1]];
        for (d, p) in [psi, dpsi, ddpsi].into_iter().enumerate() {
            let yd = y[d];
            for r in 0..3 {
                let mut a = zd.S_y[(r, 0)] * yd[0] + zd.S_y[(r, 1)] * yd[1];
                for j in 0..nq {
                    a += zd.S_q[(r, j)] * p[5 + j];
                }
                p[r] = a;
            }
            let yt = if d == 0 { ya } else { yd };
            for r in 0..2 {
                let mut a = zd.T_y[(r, 0)] * yt[0] + zd.T_y[(r, 1)] * yt[1];
                for j in 0..nq {
                    a -= zd.G[(r, j)] * p[5 + j];
                }
                p[3 + r] = a;
            }
        }
    }
}

/// The coefficient columns of everything at one time (derivatives wanted).
struct Columns {
    out: OutputBuf,
    /// 2 nq x n_c; rows 0..nq are Q, nq..2nq dQ.
    Qbar: DMatrix<f64>,
    ddQ: DMatrix<f64>,
    V: DMatrix<f64>,
    dV: DMatrix<f64>,
    ddV: DMatrix<f64>,
    Th: DMatrix<f64>,
    dTh: DMatrix<f64>,
    ddTh: DMatrix<f64>,
    /// Scratch for the torque's dual numbers.
    duals: Vec<Dual<DUAL_WIDTH>>,
}

/// Coefficient directions carried per dual-number pass of the torque.
const DUAL_WIDTH: usize = 8;

impl Columns {
    fn new(nq: usize, nc: usize) -> Self {
        Columns {
            out: OutputBuf::new(nc),
            Qbar: DMatrix::zeros(2 * nq, nc),
            ddQ: DMatrix::zeros(nq, nc),
            V: DMatrix::zeros(3, nc),
            dV: DMatrix::zeros(3, nc),
            ddV: DMatrix::zeros(3, nc),
            Th: DMatrix::zeros(2, nc),
            dTh: DMatrix::zeros(2, nc),
            ddTh: DMatrix::zeros(2, nc),
            duals: vec![Dual::from(0.0); 4 * MAX_DOF],
        }
    }

    /// ddQ, V, dV, ddV, Th, dTh, ddTh from Qbar and the output columns.
    fn derived(&mut self, maps: &Maps) {
        let (r, nq) = (&maps.rows, maps.nq);
        let (o, Qb) = (&self.out, &self.Qbar);
        // q'' rows of (8), then station (Sec. 5) and joints: theta = T_y y - G q.
        affine(&mut self.ddQ, &r.A_low, Qb, 0, &r.Bz_low, &o.ddY, 1.0);
        affine(&mut self.V, &r.S_q, Qb, 0, &r.S_y, &o.Y, 1.0);
        affine(&mut self.dV, &r.S_q, Qb, nq, &r.S_y, &o.dY, 1.0);
        affine(&mut self.ddV, &r.S_q, &self.ddQ, 0, &r.S_y, &o.ddY, 1.0);
        affine(&mut self.Th, &r.G, Qb, 0, &r.T_y, &o.Y, -1.0);
        affine(&mut self.dTh, &r.G, Qb, nq, &r.T_y, &o.dY, -1.0);
        affine(&mut self.ddTh, &r.G, &self.ddQ, 0, &r.T_y, &o.ddY, -1.0);
    }

    /// The values at the coefficients c, base plus columns times c, into
    /// psi*, psi*', psi*''. Returns `(y - y0, y', y'')`.
    fn values(
        &self,
        maps: &Maps,
        c: &DVector<f64>,
        y0: [f64; 2],
        out: [&mut [f64; MAX_DOF]; 3],
    ) -> ([f64; 2], [f64; 2], [f64; 2]) {
        let (zd, nq) = (maps.zd, maps.nq);
        let o = &self.out;
        let dot = |m: &DMatrix<f64>, r: usize| -> f64 {
            (0..c.len()).map(|j| m[(r, j)] * c[j]).sum::<f64>()
        };
        let y = [o.y_base[0] + dot(&o.Y, 0), o.y_base[1] + dot(&o.Y, 1)];
        let dy = [o.dy_base[0] + dot(&o.dY, 0), o.dy_base[1] + dot(&o.dY, 1)];
        let ddy = [dot(&o.ddY, 0), dot(&o.ddY, 1)];
        let [psi, dpsi, ddpsi] = out;
        let yb = [o.y_base[0] + y0[0], o.y_base[1] + y0[1]];
        for r in 0..3 {
            // v = S_y y_base + V c, v' = S_y y'_base + V' c.
            let vb = zd.S_y[(r, 0)] * o.y_base[0] + zd.S_y[(r, 1)] * o.y_base[1];
            let dvb = zd.S_y[(r, 0)] * o.dy_base[0] + zd.S_y[(r, 1)] * o.dy_base[1];
            psi[r] = vb + dot(&self.V, r);
            dpsi[r] = dvb + dot(&self.dV, r);
            ddpsi[r] = dot(&self.ddV, r);
        }
        for r in 0..2 {
            let tb = zd.T_y[(r, 0)] * yb[0] + zd.T_y[(r, 1)] * yb[1];
            let dtb = zd.T_y[(r, 0)] * o.dy_base[0] + zd.T_y[(r, 1)] * o.dy_base[1];
            psi[3 + r] = tb + dot(&self.Th, r);
            dpsi[3 + r] = dtb + dot(&self.dTh, r);
            ddpsi[3 + r] = dot(&self.ddTh, r);
        }
        for i in 0..nq {
            psi[5 + i] = dot(&self.Qbar, i);
            dpsi[5 + i] = dot(&self.Qbar, nq + i);
            ddpsi[5 + i] = dot(&self.ddQ, i);
        }
        (y, dy, ddy)
    }

    /// The torque's coefficient columns (2 x n_c): exact for the linear torque;
    /// for the nonlinear one the theta rows of (1) on dual numbers whose
    /// tangents are the coefficient columns of (psi*, psi*', psi*''), eight
    /// coefficients per pass.
    fn torque_columns(
        &mut self,
        robot: &Robot,
        maps: &Maps,
        torque: TorqueModel,
        psi: &[f64],
        dpsi: &[f64],
        ddpsi: &[f64],
    ) -> Result<DMatrix<f64>> {
        let nq = maps.nq;
        let nd = psi.len();
        let Columns {
            V,
            dV,
            ddV,
            Th,
            dTh,
            ddTh,
            Qbar,
            ddQ,
            duals,
            ..
        } = self;
        let nc = V.ncols();
        let mut du = DMatrix::zeros(2, nc);
        // Coordinate i of column j of (psi, psi', psi''): (v, theta, q) blocks.
        let blocks = [
            (&*V, &*Th, &*Qbar, 0),
            (&*dV, &*dTh, &*Qbar, nq),
            (&*ddV, &*ddTh, &*ddQ, 0),
        ];
        let col = |d: usize, i: usize, j: usize| -> f64 {
            let (v, th, q, off) = blocks[d];
            match i {
                0..=2 => v[(i, j)],
                3 | 4 => th[(i - 3, j)],
                _ => q[(off + i - 5, j)],
            }
        };
        if torque == TorqueModel::Linear {
            for j in 0..nc {
                for k in 0..2 {
                    du[(k, j)] = (0..nd).map(|i| maps.M_theta[(k, i)] * col(2, i, j)).sum();
                }
            }
            return Ok(du);
        }
        // (psi, psi', psi'', forces) as duals, n_dof each, reused.
        let (x, rest) = duals.split_at_mut(3 * nd);
        let f = &mut rest[..nd];
        for start in (0..nc).step_by(DUAL_WIDTH) {
            let width = DUAL_WIDTH.min(nc - start);
            for (d, base) in [psi, dpsi, ddpsi].into_iter().enumerate() {
                for i in 0..nd {
                    let mut eps = [0.0; DUAL_WIDTH];
                    for (l, e) in eps.iter_mut().enumerate().take(width) {
                        *e = col(d, i, start + l);
                    }
                    x[d * nd + i] = Dual::new(base[i], eps);
                }
            }
            let (p, rest) = x.split_at(nd);
            let (dp, ddp) = rest.split_at(nd);
            robot.inertial_forces_into(p, dp, ddp, f)?;
            for l in 0..width {
                du[(0, start + l)] = f[TH1].eps[l];
                du[(1, start + l)] = f[TH2].eps[l];
            }
        }
        Ok(du)
    }
}

/// `out = sign (A B[off.., :]) + C D` for small dense matrices, without
/// allocating; `A` and `C` are given row-major (`Maps::rows`).
fn affine(
    out: &mut DMatrix<f64>,
    A: &[f64],
    B: &DMatrix<f64>,
    off: usize,
    C: &[f64],
    D: &DMatrix<f64>,
    sign: f64,
) {
    let n = out.nrows();
    let (ka, kc) = (A.len() / n, C.len() / n);
    let (bn, dn) = (B.nrows(), D.nrows());
    let (Bs, Ds) = (B.as_slice(), D.as_slice());
    for (j, col) in out.as_mut_slice().chunks_exact_mut(n).enumerate() {
        let b = &Bs[j * bn + off..j * bn + off + ka];
        let d = &Ds[j * dn..j * dn + kc];
        for (r, o) in col.iter_mut().enumerate() {
            let s: f64 = A[r * ka..(r + 1) * ka]
                .iter()
                .zip(b)
                .map(|(x, y)| x * y)
                .sum();
            let t: f64 = C[r * kc..(r + 1) * kc]
                .iter()
                .zip(d)
                .map(|(x, y)| x * y)
                .sum();
            *o = sign * s + t;
        }
    }
}

/// (15): the joint torque that makes psi* happen: the theta rows of
/// `M(psi) psi'' + H(psi, psi')` (C and K have none), or of `M_ref psi''`.
fn torque_at(
    robot: &Robot,
    maps: &Maps,
    torque: TorqueModel,
    psi: &[f64],
    dpsi: &[f64],
    ddpsi: &[f64],
) -> Result<[f64; 2]> {
    match torque {
        TorqueModel::Nonlinear => {
            check_finite("psi", psi)?;
            check_finite("dpsi", dpsi)?;
            check_finite("ddpsi", ddpsi)?;
            let mut f = [0.0; MAX_DOF];
            let nd = psi.len();
            robot.inertial_forces_into(psi, dpsi, ddpsi, &mut f[..nd])?;
            Ok([f[TH1], f[TH2]])
        }
        TorqueModel::Linear => {
            let row = |k: usize| {
                (0..ddpsi.len())
                    .map(|i| maps.M_theta[(k, i)] * ddpsi[i])
                    .sum()
            };
            Ok([row(0), row(1)])
        }
    }
}

fn push_rows<S: nalgebra::RawStorage<f64, nalgebra::Dyn, nalgebra::Dyn>>(
    out: &mut Vec<f64>,
    m: &nalgebra::Matrix<f64, nalgebra::Dyn, nalgebra::Dyn, S>,
) {
    for r in 0..m.nrows() {
        for c in 0..m.ncols() {
            out.push(m[(r, c)]);
        }
    }
}
