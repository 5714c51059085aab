//! From the zero dynamics' state to the robot: psi* of (14) (the station from
//! the v rows, the joint angles `theta = T_y y_d - G q`, q'' from (8)) and the
//! torque of (15) (the theta rows of (1) at psi*), as values or as exact
//! coefficient columns (the torque's through dual numbers).
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector};

use crate::error::{check_finite, Error, Result};
use crate::linalg::dual::Dual;
use crate::linalg::row_major;
use crate::model::{Robot, MAX_DOF, TH1, TH2};
use crate::zero_dynamics::ZeroDynamics;

use super::OutputBuf;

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

/// The constant maps of Secs. 5-6 from `(qbar, y_d)` to psi*, dense row-major.
pub(super) struct Maps<'z> {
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
pub(super) struct RowMajor {
    A_low: Vec<f64>,
    Bz_low: Vec<f64>,
    S_q: Vec<f64>,
    S_y: Vec<f64>,
    G: Vec<f64>,
    T_y: Vec<f64>,
}

impl<'z> Maps<'z> {
    pub(super) fn new(zd: &'z ZeroDynamics) -> Self {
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

    /// (14): psi*, psi*', psi*'' from `qbar = (q, q')` and `(y - y0, y', y'')`:
    /// `q'' = A_low qbar + Bz_low y''`, `v = S_q q + S_y (y - y0)`, `theta = T_y y - G q`.
    pub(super) fn values(
        &self,
        qbar: &[f64],
        y: [[f64; 2]; 3],
        y0: [f64; 2],
        out: [&mut [f64; MAX_DOF]; 3],
    ) {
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
pub(super) struct Columns {
    pub(super) out: OutputBuf,
    /// 2 nq x n_c; rows 0..nq are Q, nq..2nq dQ.
    pub(super) Qbar: DMatrix<f64>,
    pub(super) ddQ: DMatrix<f64>,
    pub(super) V: DMatrix<f64>,
    pub(super) dV: DMatrix<f64>,
    pub(super) ddV: DMatrix<f64>,
    pub(super) Th: DMatrix<f64>,
    pub(super) dTh: DMatrix<f64>,
    pub(super) ddTh: DMatrix<f64>,
    /// Scratch for the torque's dual numbers.
    pub(super) duals: Vec<Dual<DUAL_WIDTH>>,
}

/// Coefficient directions carried per dual-number pass of the torque.
const DUAL_WIDTH: usize = 8;

impl Columns {
    pub(super) fn new(nq: usize, nc: usize) -> Self {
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
    pub(super) fn derived(&mut self, maps: &Maps) {
        let (r, nq) = (&maps.rows, maps.nq);
        self.derived_station(maps);
        let (o, Qb) = (&self.out, &self.Qbar);
        // q'' rows of (8), then station (Sec. 5) and joints: theta = T_y y - G q.
        affine(&mut self.ddQ, &r.A_low, Qb, 0, &r.Bz_low, &o.ddY, 1.0);
        affine(&mut self.ddV, &r.S_q, &self.ddQ, 0, &r.S_y, &o.ddY, 1.0);
        affine(&mut self.Th, &r.G, Qb, 0, &r.T_y, &o.Y, -1.0);
        affine(&mut self.dTh, &r.G, Qb, nq, &r.T_y, &o.dY, -1.0);
        affine(&mut self.ddTh, &r.G, &self.ddQ, 0, &r.T_y, &o.ddY, -1.0);
    }

    /// V and dV alone (the station and its rate, Sec. 5): all that the
    /// groups affine in the coefficients need besides Qbar.
    pub(super) fn derived_station(&mut self, maps: &Maps) {
        let (r, nq) = (&maps.rows, maps.nq);
        let (o, Qb) = (&self.out, &self.Qbar);
        affine(&mut self.V, &r.S_q, Qb, 0, &r.S_y, &o.Y, 1.0);
        affine(&mut self.dV, &r.S_q, Qb, nq, &r.S_y, &o.dY, 1.0);
    }

    /// v, v' (psi*[0..3], psi*'[0..3]) and q, q' (psi*[5..], psi*'[5..]) at
    /// the coefficients c, base plus columns times c: the part of
    /// [`Columns::values`] that [`Columns::derived_station`] provides for.
    pub(super) fn station_values(
        &self,
        maps: &Maps,
        c: &DVector<f64>,
        psi: &mut [f64; MAX_DOF],
        dpsi: &mut [f64; MAX_DOF],
    ) {
        let (zd, nq) = (maps.zd, maps.nq);
        let o = &self.out;
        let dot = |m: &DMatrix<f64>, r: usize| -> f64 {
            (0..c.len()).map(|j| m[(r, j)] * c[j]).sum::<f64>()
        };
        for r in 0..3 {
            // v = S_y y_base + V c, v' = S_y y'_base + V' c.
            let vb = zd.S_y[(r, 0)] * o.y_base[0] + zd.S_y[(r, 1)] * o.y_base[1];
            let dvb = zd.S_y[(r, 0)] * o.dy_base[0] + zd.S_y[(r, 1)] * o.dy_base[1];
            psi[r] = vb + dot(&self.V, r);
            dpsi[r] = dvb + dot(&self.dV, r);
        }
        for i in 0..nq {
            psi[5 + i] = dot(&self.Qbar, i);
            dpsi[5 + i] = dot(&self.Qbar, nq + i);
        }
    }

    /// The values at the coefficients c, base plus columns times c, into
    /// psi*, psi*', psi*''. Returns `(y - y0, y', y'')`.
    pub(super) fn values(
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
        self.station_values(maps, c, psi, dpsi);
        let yb = [o.y_base[0] + y0[0], o.y_base[1] + y0[1]];
        for r in 0..3 {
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
            ddpsi[5 + i] = dot(&self.ddQ, i);
        }
        (y, dy, ddy)
    }

    /// The torque's coefficient columns (2 x n_c): exact for the linear torque;
    /// for the nonlinear one the theta rows of (1) on dual numbers whose
    /// tangents are the coefficient columns of (psi*, psi*', psi*''), eight
    /// coefficients per pass. `state`: (psi*, psi*', psi*'').
    pub(super) fn torque_columns(
        &mut self,
        robot: &Robot,
        maps: &Maps,
        torque: TorqueModel,
        state: [&[f64]; 3],
    ) -> Result<DMatrix<f64>> {
        let nq = maps.nq;
        let nd = state[0].len();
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
            for (d, base) in state.into_iter().enumerate() {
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
pub(super) fn affine(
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
/// `M(psi) psi'' + H(psi, psi')` (C and K have none), or of `M_ref psi''`,
/// at `state` = (psi, psi', psi'').
pub(super) fn torque_at(
    robot: &Robot,
    maps: &Maps,
    torque: TorqueModel,
    state: [&[f64]; 3],
) -> Result<[f64; 2]> {
    let [psi, dpsi, ddpsi] = state;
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

pub(super) fn push_rows<S: nalgebra::RawStorage<f64, nalgebra::Dyn, nalgebra::Dyn>>(
    out: &mut Vec<f64>,
    m: &nalgebra::Matrix<f64, nalgebra::Dyn, nalgebra::Dyn, S>,
) {
    for r in 0..m.nrows() {
        for c in 0..m.ncols() {
            out.push(m[(r, c)]);
        }
    }
}
