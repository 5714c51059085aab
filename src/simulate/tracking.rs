//! Full-state tracking feedback about a planned trajectory, evaluated inside
//! the integrator: `u_fb = -K(t) (x - x*(t))` with the gain K (2 x nx) and the
//! planned state x* tabulated on the plan's grid and interpolated (the gains
//! come from a time-varying LQR, computed in Python: `flexspace_rs.tracking`).
//! Added to the planned torque u*(t) (a feed-forward [`Controller`] part) it
//! is the tracking controller u = u*(t) - K(t) (x - x*(t)).
//!
//! Sensor model: the controller measures nx coordinates of the simulated
//! state y = (psi, dpsi), chosen by `index` (for a truth model with more modes
//! than the planning model, the planning model's coordinates: the first
//! n_modes modal coordinates of each link).

use crate::error::{Error, Result};
use crate::model::{TH1, TH2};
use crate::simulate::control::{Controller, Interpolation, Table};

/// Largest measured state a tracking law takes (2 x MAX_DOF).
pub const MAX_STATE: usize = 2 * crate::model::MAX_DOF;

/// `u_fb(t, x) = -K(t) (x_meas - x*(t))`, K and x* in one table of width 3 nx
/// per time: x* (nx), then K row-major (2 x nx).
#[derive(Debug, Clone)]
pub struct TrackingFeedback {
    table: Table,
    /// Entry j of the measured state is entry `index[j]` of y = (psi, dpsi).
    index: Vec<usize>,
}

impl TrackingFeedback {
    /// `x_ref` row-major (m, nx), `gains` row-major (m, 2 nx) (K's two rows
    /// side by side), `index` (nx,) integers >= 0 as floats; `breaks`: sample
    /// times where the signals have kinks, for cubic interpolation (empty:
    /// linear).
    pub fn new(
        t: Vec<f64>,
        x_ref: Vec<f64>,
        gains: Vec<f64>,
        index: Vec<f64>,
        breaks: Vec<f64>,
    ) -> Result<Self> {
        let nx = index.len();
        if nx == 0 || nx > MAX_STATE {
            return Err(Error::shape(
                "tracking index",
                format!("(nx,) with 1 <= nx <= {MAX_STATE}"),
                format!("({nx},)"),
            ));
        }
        let index = index
            .iter()
            .enumerate()
            .map(|(j, &v)| {
                if v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v < MAX_STATE as f64 {
                    Ok(v as usize)
                } else {
                    Err(Error::invalid(
                        format!("tracking index[{j}]"),
                        format!("an integer in [0, {MAX_STATE})"),
                        v,
                    ))
                }
            })
            .collect::<Result<Vec<usize>>>()?;
        let m = t.len();
        if x_ref.len() != m * nx || gains.len() != m * 2 * nx {
            return Err(Error::shape(
                "tracking x_ref and gains",
                format!("({m}, {nx}) and ({m}, {})", 2 * nx),
                format!("{} and {} entries", x_ref.len(), gains.len()),
            ));
        }
        let mut values = Vec::with_capacity(m * 3 * nx);
        for i in 0..m {
            values.extend_from_slice(&x_ref[i * nx..(i + 1) * nx]);
            values.extend_from_slice(&gains[i * 2 * nx..(i + 1) * 2 * nx]);
        }
        let table = Table::new("tracking table", t, values, 3 * nx)?;
        let table = if breaks.is_empty() {
            table
        } else {
            table.with_interpolation(Interpolation::Cubic { breaks })?
        };
        Ok(TrackingFeedback { table, index })
    }

    /// The feedback torque at time t for the state (psi, dpsi); NaN when the
    /// index reaches past the state (the simulation then stops with an error).
    pub fn torque(&self, t: f64, psi: &[f64], dpsi: &[f64]) -> [f64; 2] {
        let nx = self.index.len();
        let mut row = [0.0; 3 * MAX_STATE];
        self.table.eval(t, &mut row[..3 * nx]);
        let nd = psi.len();
        let mut u = [0.0; 2];
        for (j, &i) in self.index.iter().enumerate() {
            let x = if i < nd {
                psi[i]
            } else {
                dpsi.get(i - nd).copied().unwrap_or(f64::NAN)
            };
            let dx = x - row[j];
            u[0] -= row[nx + j] * dx;
            u[1] -= row[2 * nx + j] * dx;
        }
        u
    }
}

impl Controller {
    /// The torque at time t for the full state (psi, dpsi): what a simulation
    /// calls. Laws of the joints alone go through [`Controller::torque`].
    pub fn torque_of_state(&self, t: f64, psi: &[f64], dpsi: &[f64]) -> [f64; 2] {
        match self {
            Controller::Tracking(law) => law.torque(t, psi, dpsi),
            Controller::Sum(parts) => parts.iter().fold([0.0, 0.0], |acc, c| {
                let u = c.torque_of_state(t, psi, dpsi);
                [acc[0] + u[0], acc[1] + u[1]]
            }),
            joint_law => joint_law.torque(t, [psi[TH1], psi[TH2]], [dpsi[TH1], dpsi[TH2]]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn feedback_is_minus_k_times_the_deviation() {
        // nx = 2, measuring psi[3] and dpsi[0] of a 5-coordinate state.
        let t = vec![0.0, 2.0];
        let x_ref = vec![1.0, 0.0, 3.0, 2.0];
        let gains = vec![1.0, 2.0, 3.0, 4.0, 3.0, 6.0, 7.0, 8.0];
        let law = TrackingFeedback::new(t, x_ref, gains, vec![3.0, 5.0], vec![]).unwrap();
        let psi = [0.0, 0.0, 0.0, 2.5, 0.0];
        let dpsi = [0.5, 0.0, 0.0, 0.0, 0.0];
        // At t = 1: x* = (2, 1), K = [[2, 4], [5, 6]], dx = (0.5, -0.5).
        let u = law.torque(1.0, &psi, &dpsi);
        assert!((u[0] - -(2.0 * 0.5 - 4.0 * 0.5)).abs() < 1e-14, "{u:?}");
        assert!((u[1] - -(5.0 * 0.5 - 6.0 * 0.5)).abs() < 1e-14, "{u:?}");
        // On the reference the feedback is zero, and it adds to a feed-forward.
        let on = law.torque(0.0, &[0.0, 0.0, 0.0, 1.0, 0.0], &[0.0; 5]);
        assert_eq!(on, [0.0, 0.0]);
        let ff = Controller::feedforward(vec![0.0], vec![1.0, -1.0]).unwrap();
        let sum = Controller::Sum(vec![ff, Controller::Tracking(law.clone())]);
        assert_eq!(
            sum.torque_of_state(0.0, &[0.0, 0.0, 0.0, 1.0, 0.0], &[0.0; 5]),
            [1.0, -1.0]
        );
        // An index past the state gives NaN, not a panic.
        assert!(law.torque(0.0, &[0.0; 4], &[0.0; 1])[0].is_nan());
    }

    #[test]
    fn bad_tables_are_refused() {
        let t = vec![0.0, 1.0];
        assert!(
            TrackingFeedback::new(t.clone(), vec![0.0; 2], vec![0.0; 4], vec![-1.0], vec![])
                .is_err()
        );
        assert!(
            TrackingFeedback::new(t.clone(), vec![0.0; 2], vec![0.0; 4], vec![0.5], vec![])
                .is_err()
        );
        assert!(
            TrackingFeedback::new(t.clone(), vec![0.0; 3], vec![0.0; 4], vec![0.0], vec![])
                .is_err()
        );
        assert!(TrackingFeedback::new(t, vec![0.0; 2], vec![0.0; 4], vec![], vec![]).is_err());
    }
}
