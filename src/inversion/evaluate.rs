//! The inverse of any family whose output and linear inverse are linear maps
//! of its flat coefficients: the [`FamilyColumns`] a family provides, and
//! [`evaluate_family`], which turns them into psi* (14) and the torque (15)
//! at every time, with exact coefficient derivatives when asked for.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector};

use crate::error::{check_finite, Error, Result};
use crate::model::{Robot, MAX_DOF};
use crate::zero_dynamics::ZeroDynamics;

use super::psi_torque::{push_rows, torque_at, Columns, Maps};
use super::{InverseSamples, TorqueModel};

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
        // (14): psi* = (v, theta, q) and its derivatives (Secs. 5-6).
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
        // (15): the torque that makes psi* happen.
        let u = torque_at(robot, &maps, torque, [psi, dpsi, ddpsi])?;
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
            let du = w.torque_columns(robot, &maps, torque, [psi, dpsi, ddpsi])?;
            push_rows(&mut out.du_dc, &du);
        }
        out.psi.extend_from_slice(psi);
        out.dpsi.extend_from_slice(dpsi);
        out.ddpsi.extend_from_slice(ddpsi);
    }
    Ok(out)
}

/// q, v, v' and their coefficient columns alone at the times `t` (the
/// groups the planner's affine maps hold, (13)-(14)): the same numbers as
/// [`evaluate_family`] with derivatives, without the joint angles, the
/// accelerations and the torque, whose columns cost most of a sample. The
/// samples' other signals are left empty. The caller checked `t` (finite,
/// within the exponent window: [`super::PreparedInverse::evaluate_station`]).
pub(crate) fn evaluate_station_columns<F: FamilyColumns + ?Sized>(
    zd: &ZeroDynamics,
    n_dof: usize,
    fam: &F,
    c: &DVector<f64>,
    t: &[f64],
    horizon: (f64, f64),
) -> Result<InverseSamples> {
    let (nq, nc) = (zd.n_q(), fam.n_c());
    if c.len() != nc {
        return Err(Error::shape(
            "coefficients",
            format!("({nc},)"),
            format!("({},)", c.len()),
        ));
    }
    let mut out = InverseSamples {
        n_q: nq,
        n_dof,
        n_c: nc,
        t: t.to_vec(),
        horizon,
        ..Default::default()
    };
    let m = t.len();
    for (v, w) in [(&mut out.q, nq), (&mut out.v, 3), (&mut out.dv, 3)] {
        v.reserve(m * w);
    }
    for (v, w) in [
        (&mut out.dq_dc, nq),
        (&mut out.dv_dc, 3),
        (&mut out.ddv_dc, 3),
    ] {
        v.reserve(m * w * nc);
    }
    let maps = Maps::new(zd);
    let mut w = Columns::new(nq, nc);
    for &ti in t {
        let (mut psi, mut dpsi) = ([0.0; MAX_DOF], [0.0; MAX_DOF]);
        fam.output_columns_into(ti, &mut w.out);
        fam.qbar_columns_into(ti, &mut w.Qbar);
        w.derived_station(&maps);
        w.station_values(&maps, c, &mut psi, &mut dpsi);
        out.q.extend_from_slice(&psi[5..5 + nq]);
        out.v.extend_from_slice(&psi[..3]);
        out.dv.extend_from_slice(&dpsi[..3]);
        push_rows(&mut out.dq_dc, &w.Qbar.rows(0, nq));
        push_rows(&mut out.dv_dc, &w.V);
        push_rows(&mut out.ddv_dc, &w.dV);
    }
    Ok(out)
}
