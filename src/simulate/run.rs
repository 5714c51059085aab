//! The robot driven by a torque law, integrated in time: the verification side
//! of the method (does the robot do what the inverse promised?).
#![allow(non_snake_case)]

use nalgebra::DMatrix;

use crate::error::{check_finite, check_len, Error, Result};
use crate::limits::check_output_size;
use crate::model::{Robot, TH1, TH2};
use crate::simulate::control::Controller;
use crate::simulate::integrate::{dopri5, rk4, OdeRhs, Rk45Options, Stats};

/// Which equations of motion to integrate.
#[derive(Debug, Clone)]
pub enum Model {
    /// The full nonlinear equations (1).
    Nonlinear,
    /// `M(psi_ref) psi'' + C psi' + K psi = B u`, linearized at rest at `psi_ref`.
    Linear { psi_ref: Vec<f64> },
}

/// The integration method.
#[derive(Debug, Clone, Copy)]
pub enum Method {
    /// Classical RK4 with at most this step [s].
    Rk4 { step: f64 },
    /// Dormand-Prince 5(4).
    Rk45(Rk45Options),
}

/// One simulated flight of the robot, sampled: row-major arrays of `t.len()`
/// rows (not the desired output, which is a family member).
#[derive(Debug, Clone)]
pub struct Flight {
    pub t: Vec<f64>,
    pub psi: Vec<f64>,
    pub dpsi: Vec<f64>,
    pub u: Vec<f64>,
    pub y: Vec<f64>,
    pub stats: Stats,
}

/// The robot and a torque law as a first-order system `y = (psi, dpsi)`,
/// `y' = (dpsi, psi'')`, for the integrators of [`crate::simulate::integrate`].
pub struct RobotOde<'a> {
    robot: &'a Robot,
    controller: &'a Controller,
    linear: Option<LinearModel>,
}

/// `psi'' = M_ref^-1 (B u - C psi' - K psi)` with `M_ref^-1` formed once.
struct LinearModel {
    /// Row-major `n_dof x n_dof`.
    M_inv: Vec<f64>,
    damping: Vec<f64>,
    stiffness: Vec<f64>,
    rhs: Vec<f64>,
}

impl<'a> RobotOde<'a> {
    /// The right-hand side of `model` under `controller`.
    pub fn new(robot: &'a Robot, controller: &'a Controller, model: &Model) -> Result<Self> {
        let linear = match model {
            Model::Nonlinear => None,
            Model::Linear { psi_ref } => {
                let M: DMatrix<f64> = robot.mass_matrix(psi_ref)?;
                let chol = M.cholesky().ok_or_else(|| Error::Singular {
                    what: "M(psi_ref)".into(),
                })?;
                let inv = chol.inverse();
                let nd = robot.n_dof();
                Some(LinearModel {
                    M_inv: (0..nd * nd).map(|k| inv[(k / nd, k % nd)]).collect(),
                    damping: robot.damping_matrix().diagonal().iter().copied().collect(),
                    stiffness: robot
                        .stiffness_matrix()
                        .diagonal()
                        .iter()
                        .copied()
                        .collect(),
                    rhs: vec![0.0; nd],
                })
            }
        };
        Ok(RobotOde {
            robot,
            controller,
            linear,
        })
    }

    fn torque(&self, t: f64, psi: &[f64], dpsi: &[f64]) -> [f64; 2] {
        self.controller.torque_of_state(t, psi, dpsi)
    }
}

impl OdeRhs for RobotOde<'_> {
    fn dim(&self) -> usize {
        2 * self.robot.n_dof()
    }

    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<()> {
        let nd = self.robot.n_dof();
        let (psi, dpsi) = y.split_at(nd);
        if psi.iter().chain(dpsi).any(|v| !v.is_finite()) {
            return Err(Error::Integration {
                t,
                detail: "the state became non-finite".into(),
            });
        }
        let u = self.torque(t, psi, dpsi);
        if !(u[0].is_finite() && u[1].is_finite()) {
            return Err(Error::Integration {
                t,
                detail: format!("the torque became non-finite: {u:?}"),
            });
        }
        let (dq, ddq) = dy.split_at_mut(nd);
        dq.copy_from_slice(dpsi);
        match &mut self.linear {
            None => self
                .robot
                .accelerations_unchecked(psi, dpsi, u, ddq)
                .map_err(|e| match e {
                    Error::Singular { what } => Error::Integration {
                        t,
                        detail: format!("{what} became singular"),
                    },
                    other => other,
                })?,
            Some(lin) => {
                // B u - C psi' - K psi (C and K are diagonal).
                for i in 0..nd {
                    lin.rhs[i] = -lin.damping[i] * dpsi[i] - lin.stiffness[i] * psi[i];
                }
                lin.rhs[TH1] += u[0];
                lin.rhs[TH2] += u[1];
                for (i, o) in ddq.iter_mut().enumerate() {
                    let row = &lin.M_inv[i * nd..(i + 1) * nd];
                    *o = row.iter().zip(&lin.rhs).map(|(a, b)| a * b).sum();
                }
            }
        }
        Ok(())
    }
}

/// f64 values of one sample of a simulation (t, psi, psi', u, y).
pub fn values_per_time(n_dof: usize) -> usize {
    1 + 2 * n_dof + 4
}

/// Simulate from `(psi0, dpsi0)` at `t[0]`, sampled at the times `t`; the
/// output is checked against [`crate::limits::MAX_OUTPUT_VALUES`] first.
pub fn simulate(
    robot: &Robot,
    t: &[f64],
    psi0: &[f64],
    dpsi0: &[f64],
    controller: &Controller,
    model: &Model,
    method: &Method,
) -> Result<Flight> {
    let nd = robot.n_dof();
    check_len("psi0", psi0, nd)?;
    check_finite("psi0", psi0)?;
    check_len("dpsi0", dpsi0, nd)?;
    check_finite("dpsi0", dpsi0)?;
    check_output_size(
        "t",
        &format!("{} times", t.len()),
        t.len() as f64,
        values_per_time(nd),
    )?;
    let mut rhs = RobotOde::new(robot, controller, model)?;
    let mut y0 = psi0.to_vec();
    y0.extend_from_slice(dpsi0);
    let sol = match method {
        Method::Rk4 { step } => rk4(&mut rhs, t, &y0, *step)?,
        Method::Rk45(opt) => dopri5(&mut rhs, t, &y0, opt)?,
    };
    let m = t.len();
    let mut out = Flight {
        t: t.to_vec(),
        psi: Vec::with_capacity(m * nd),
        dpsi: Vec::with_capacity(m * nd),
        u: Vec::with_capacity(2 * m),
        y: Vec::with_capacity(2 * m),
        stats: sol.stats,
    };
    for (i, row) in sol.y.chunks_exact(2 * nd).enumerate() {
        let (psi, dpsi) = row.split_at(nd);
        out.psi.extend_from_slice(psi);
        out.dpsi.extend_from_slice(dpsi);
        out.u.extend_from_slice(&rhs.torque(t[i], psi, dpsi));
        out.y.extend_from_slice(&robot.output(psi)?);
    }
    Ok(out)
}
