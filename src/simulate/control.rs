//! Joint-torque laws evaluated inside a simulation: zero torque, a tabulated
//! feed-forward torque, a PD on the joint angles toward a tabulated reference,
//! and sums of these.

use crate::error::{check_finite, Error, Result};

/// How a [`Table`] interpolates between its samples.
#[derive(Debug, Clone, PartialEq)]
pub enum Interpolation {
    /// Piecewise linear: second-order accurate.
    Linear,
    /// Piecewise cubic through 4 neighbouring samples (Lagrange), fourth-order
    /// accurate where the signal is smooth. Stencils never reach across a
    /// break time (a sample time where the signal has a kink, as the stable
    /// inverse's torque has at 0 and tf), so accuracy holds up to the kinks.
    Cubic { breaks: Vec<f64> },
}

/// Samples of a vector signal on strictly increasing times, interpolated and
/// held constant outside the table.
#[derive(Debug, Clone)]
pub struct Table {
    t: Vec<f64>,
    /// Row-major, `t.len() x width`.
    values: Vec<f64>,
    width: usize,
    /// For cubic interpolation: the index ranges [lo, hi] of the smooth pieces.
    pieces: Option<Vec<(usize, usize)>>,
}

impl Table {
    pub fn new(what: &str, t: Vec<f64>, values: Vec<f64>, width: usize) -> Result<Self> {
        if t.is_empty() {
            return Err(Error::shape(
                format!("{what} times"),
                "(n,) with n >= 1",
                "(0,)",
            ));
        }
        if values.len() != t.len() * width {
            return Err(Error::shape(
                format!("{what} values"),
                format!("({}, {width})", t.len()),
                format!("{} entries", values.len()),
            ));
        }
        check_finite(&format!("{what} times"), &t)?;
        check_finite(&format!("{what} values"), &values)?;
        if let Some(i) = t.windows(2).position(|w| w[1] <= w[0]) {
            return Err(Error::invalid(
                format!("{what} times"),
                "strictly increasing",
                format!("t[{}] = {} after {}", i + 1, t[i + 1], t[i]),
            ));
        }
        Ok(Table {
            t,
            values,
            width,
            pieces: None,
        })
    }

    /// The same table interpolated as asked.
    pub fn with_interpolation(mut self, how: Interpolation) -> Result<Self> {
        match how {
            Interpolation::Linear => self.pieces = None,
            Interpolation::Cubic { breaks } => {
                check_finite("breaks", &breaks)?;
                let n = self.t.len();
                let mut cuts = vec![0];
                for b in breaks {
                    if b <= self.t[0] || b >= self.t[n - 1] {
                        continue;
                    }
                    // The nearest table time (b may sit an ulp above or below it).
                    let mut i = self.t.partition_point(|&ti| ti < b);
                    if i > 0 && (self.t[i - 1] - b).abs() < (self.t[i] - b).abs() {
                        i -= 1;
                    }
                    if (self.t[i] - b).abs() > 1e-9 * b.abs().max(1.0) {
                        return Err(Error::invalid(
                            "breaks",
                            "times that are among the table's times",
                            b,
                        ));
                    }
                    cuts.push(i);
                }
                cuts.push(n - 1);
                cuts.sort_unstable();
                cuts.dedup();
                self.pieces = Some(cuts.windows(2).map(|w| (w[0], w[1])).collect());
            }
        }
        Ok(self)
    }

    pub fn width(&self) -> usize {
        self.width
    }

    /// Linear interpolation at `t` into `out` (length `width`).
    pub fn eval(&self, t: f64, out: &mut [f64]) {
        let w = self.width;
        let n = self.t.len();
        if n == 1 || t <= self.t[0] {
            out.copy_from_slice(&self.values[..w]);
            return;
        }
        if t >= self.t[n - 1] {
            out.copy_from_slice(&self.values[(n - 1) * w..]);
            return;
        }
        // First index with self.t[i] > t (at least 1, also for a NaN t, so that
        // i - 1 is always a row: a NaN t gives a NaN value, never a panic).
        let i = self.t.partition_point(|&ti| ti <= t).max(1);
        if let Some(pieces) = &self.pieces {
            // The piece holding [t_{i-1}, t_i], and a 4-sample stencil inside it.
            let p = pieces
                .iter()
                .find(|(lo, hi)| *lo < i && i <= *hi)
                .copied()
                .unwrap_or((0, n - 1));
            if p.1 - p.0 >= 3 {
                let s0 = (i - 1).saturating_sub(1).max(p.0).min(p.1 - 3);
                let x: [f64; 4] = std::array::from_fn(|j| self.t[s0 + j]);
                let l: [f64; 4] = std::array::from_fn(|j| {
                    (0..4)
                        .filter(|&m| m != j)
                        .map(|m| (t - x[m]) / (x[j] - x[m]))
                        .product()
                });
                for (k, o) in out.iter_mut().enumerate() {
                    *o = (0..4).map(|j| l[j] * self.values[(s0 + j) * w + k]).sum();
                }
                return;
            }
        }
        let (t0, t1) = (self.t[i - 1], self.t[i]);
        let s = (t - t0) / (t1 - t0);
        for (j, o) in out.iter_mut().enumerate() {
            let (a, b) = (self.values[(i - 1) * w + j], self.values[i * w + j]);
            *o = a + s * (b - a);
        }
    }
}

/// A joint-torque law `u(t, theta, dtheta)` [N m].
#[derive(Debug, Clone)]
pub enum Controller {
    /// u = 0.
    Zero,
    /// u = u_table(t).
    Feedforward(Table),
    /// `u_k = kp_k (theta_ref,k(t) - theta_k) + kd_k (dtheta_ref,k(t) - dtheta_k)`,
    /// the reference tabulated as 4 columns (theta_ref, dtheta_ref).
    JointPd {
        kp: [f64; 2],
        kd: [f64; 2],
        reference: Table,
    },
    /// The sum of several laws.
    Sum(Vec<Controller>),
    /// Full-state feedback about a planned trajectory ([`crate::simulate::tracking`]).
    Tracking(crate::simulate::tracking::TrackingFeedback),
}

impl Controller {
    pub fn feedforward(t: Vec<f64>, u: Vec<f64>) -> Result<Self> {
        Ok(Controller::Feedforward(Table::new(
            "feed-forward torque",
            t,
            u,
            2,
        )?))
    }

    /// A feed-forward torque interpolated as asked.
    pub fn feedforward_with(t: Vec<f64>, u: Vec<f64>, how: Interpolation) -> Result<Self> {
        let table = Table::new("feed-forward torque", t, u, 2)?.with_interpolation(how)?;
        Ok(Controller::Feedforward(table))
    }

    /// `reference` row-major (n, 4): theta_1, theta_2, dtheta_1, dtheta_2.
    pub fn joint_pd(kp: [f64; 2], kd: [f64; 2], t: Vec<f64>, reference: Vec<f64>) -> Result<Self> {
        for k in 0..2 {
            if !(kp[k].is_finite() && kp[k] >= 0.0) {
                return Err(Error::invalid(format!("kp[{k}]"), "finite and >= 0", kp[k]));
            }
            if !(kd[k].is_finite() && kd[k] >= 0.0) {
                return Err(Error::invalid(format!("kd[{k}]"), "finite and >= 0", kd[k]));
            }
        }
        Ok(Controller::JointPd {
            kp,
            kd,
            reference: Table::new("PD reference", t, reference, 4)?,
        })
    }

    /// Torque at time t for joint angles `theta` and rates `dtheta`.
    pub fn torque(&self, t: f64, theta: [f64; 2], dtheta: [f64; 2]) -> [f64; 2] {
        match self {
            Controller::Zero => [0.0, 0.0],
            Controller::Feedforward(table) => {
                let mut u = [0.0; 2];
                table.eval(t, &mut u);
                u
            }
            Controller::JointPd { kp, kd, reference } => {
                let mut r = [0.0; 4];
                reference.eval(t, &mut r);
                [
                    kp[0] * (r[0] - theta[0]) + kd[0] * (r[2] - dtheta[0]),
                    kp[1] * (r[1] - theta[1]) + kd[1] * (r[3] - dtheta[1]),
                ]
            }
            Controller::Sum(parts) => parts.iter().fold([0.0, 0.0], |acc, c| {
                let u = c.torque(t, theta, dtheta);
                [acc[0] + u[0], acc[1] + u[1]]
            }),
            // Needs the whole state: simulations call torque_of_state.
            Controller::Tracking(_) => [f64::NAN; 2],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_interpolate_and_hold() {
        let tab = Table::new(
            "x",
            vec![0.0, 1.0, 3.0],
            vec![0.0, 10.0, 2.0, 20.0, 6.0, 0.0],
            2,
        )
        .unwrap();
        let mut o = [0.0; 2];
        tab.eval(0.5, &mut o);
        assert_eq!(o, [1.0, 15.0]);
        tab.eval(2.0, &mut o);
        assert_eq!(o, [4.0, 10.0]);
        tab.eval(-1.0, &mut o);
        assert_eq!(o, [0.0, 10.0]);
        tab.eval(9.0, &mut o);
        assert_eq!(o, [6.0, 0.0]);
        assert!(Table::new("x", vec![0.0, 0.0], vec![0.0; 4], 2).is_err());
        assert!(Table::new("x", vec![0.0, 1.0], vec![0.0; 3], 2).is_err());
        assert!(Table::new("x", vec![0.0, f64::NAN], vec![0.0; 4], 2).is_err());
    }

    #[test]
    fn cubic_tables_are_fourth_order_and_respect_breaks() {
        // |t| sin t has a kink at 0: with 0 as a break, cubic stays 4th order.
        let f = |t: f64| t.abs() * t.sin() + t * t * t;
        let err = |n: usize| {
            let t: Vec<f64> = (0..=n).map(|i| -1.0 + 2.0 * i as f64 / n as f64).collect();
            let v: Vec<f64> = t.iter().map(|&x| f(x)).collect();
            let tab = Table::new("f", t, v, 1)
                .unwrap()
                .with_interpolation(Interpolation::Cubic { breaks: vec![0.0] })
                .unwrap();
            let mut o = [0.0];
            (0..997)
                .map(|i| {
                    let x = -0.999 + 1.998 * i as f64 / 996.0;
                    tab.eval(x, &mut o);
                    (o[0] - f(x)).abs()
                })
                .fold(0.0, f64::max)
        };
        let (e1, e2) = (err(40), err(80));
        assert!(e1 / e2 > 12.0, "{e1} {e2}");
        let t = vec![0.0, 1.0, 2.0, 3.0];
        assert!(Table::new("f", t, vec![0.0; 4], 1)
            .unwrap()
            .with_interpolation(Interpolation::Cubic { breaks: vec![1.5] })
            .is_err());
    }

    #[test]
    fn pd_plus_feedforward_adds_up() {
        let ff = Controller::feedforward(vec![0.0, 1.0], vec![1.0, 2.0, 1.0, 2.0]).unwrap();
        let pd = Controller::joint_pd(
            [10.0, 20.0],
            [1.0, 2.0],
            vec![0.0],
            vec![1.0, 1.0, 0.0, 0.0],
        )
        .unwrap();
        let u = Controller::Sum(vec![ff, pd]).torque(0.5, [0.5, 0.0], [0.1, -0.1]);
        assert!((u[0] - (1.0 + 5.0 - 0.1)).abs() < 1e-14);
        assert!((u[1] - (2.0 + 20.0 + 0.2)).abs() < 1e-14);
        assert!(Controller::joint_pd([-1.0, 0.0], [0.0, 0.0], vec![0.0], vec![0.0; 4]).is_err());
    }
}
