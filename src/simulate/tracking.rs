//! Full-state tracking feedback about a planned trajectory, evaluated inside
//! the integrator: `u_fb = -K(t) (x - x*(t))` with the gain K (2 x nx) and the
//! planned state x* tabulated on the plan's grid and interpolated. Added to the
//! planned torque u*(t) (a feed-forward [`Controller`] part) it is the tracking
//! controller u = u*(t) - K(t) (x - x*(t)) of `flexspace_rs.tracking`.
//!
//! The gains are built here too: [`linearize_along`] (A(t), B(t) of the
//! nonlinear dynamics (1) about the plan, by central differences, the nodes in
//! parallel) and [`riccati_sweep`] (the finite-horizon LQR's Riccati equation
//! swept backward on the plan's grid).
//!
//! Sensor model: the controller measures nx coordinates of the simulated
//! state y = (psi, dpsi), chosen by `index` (for a truth model with more modes
//! than the planning model, the planning model's coordinates: the first
//! n_modes modal coordinates of each link).

use nalgebra::DMatrix;

use crate::error::{check_finite, Error, Result};
use crate::linalg::spectral::eigenvalues;
use crate::model::{Robot, TH1, TH2};
use crate::parallel::map_parallel;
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

/// A (m, nx, nx) and B (m, nx, 2), row-major, of `x' = f(x, u) = (dpsi,
/// psi''(psi, dpsi, u))` of (1) at the m states `(psi_i, dpsi_i)` (each
/// row-major (m, n_dof)) and torques `u_i` (m, 2): column j of A by the
/// central difference of step `rel_step * max(1, |x_j|)`; B by a unit torque
/// step each way (psi'' is affine in u, so that difference is exact up to
/// rounding). The nodes run in parallel.
pub fn linearize_along(
    robot: &Robot,
    psi: &[f64],
    dpsi: &[f64],
    u: &[f64],
    rel_step: f64,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let nd = robot.n_dof();
    let nx = 2 * nd;
    let m = u.len() / 2;
    if u.len() != 2 * m || psi.len() != m * nd || dpsi.len() != m * nd {
        return Err(Error::shape(
            "psi, dpsi and u",
            format!("({m}, {nd}), ({m}, {nd}) and ({m}, 2)"),
            format!("{}, {} and {} entries", psi.len(), dpsi.len(), u.len()),
        ));
    }
    if !(rel_step.is_finite() && rel_step > 0.0) {
        return Err(Error::invalid("rel_step", "finite and > 0", rel_step));
    }
    check_finite("psi", psi)?;
    check_finite("dpsi", dpsi)?;
    check_finite("u", u)?;
    let nodes: Vec<usize> = (0..m).collect();
    let per_node = map_parallel(&nodes, |&i| {
        let mut x: Vec<f64> = psi[i * nd..(i + 1) * nd].to_vec();
        x.extend_from_slice(&dpsi[i * nd..(i + 1) * nd]);
        let ui = [u[2 * i], u[2 * i + 1]];
        let (mut up, mut dn) = (vec![0.0; nd], vec![0.0; nd]);
        let mut a = vec![0.0; nx * nx];
        for r in 0..nd {
            a[r * nx + nd + r] = 1.0; // d psi / dt = dpsi
        }
        for j in 0..nx {
            let h = rel_step * x[j].abs().max(1.0);
            let x0 = x[j];
            x[j] = x0 + h;
            robot.accelerations_unchecked(&x[..nd], &x[nd..], ui, &mut up)?;
            x[j] = x0 - h;
            robot.accelerations_unchecked(&x[..nd], &x[nd..], ui, &mut dn)?;
            x[j] = x0;
            for r in 0..nd {
                a[(nd + r) * nx + j] = (up[r] - dn[r]) / (2.0 * h);
            }
        }
        let mut b = vec![0.0; nx * 2];
        for k in 0..2 {
            let (mut u_up, mut u_dn) = (ui, ui);
            u_up[k] += 1.0;
            u_dn[k] -= 1.0;
            robot.accelerations_unchecked(&x[..nd], &x[nd..], u_up, &mut up)?;
            robot.accelerations_unchecked(&x[..nd], &x[nd..], u_dn, &mut dn)?;
            for r in 0..nd {
                b[(nd + r) * 2 + k] = 0.5 * (up[r] - dn[r]);
            }
        }
        Ok((a, b))
    })?;
    let a = per_node
        .iter()
        .flat_map(|(a, _)| a.iter().copied())
        .collect();
    let b = per_node
        .iter()
        .flat_map(|(_, b)| b.iter().copied())
        .collect();
    Ok((a, b))
}

/// Gains K(t_i) = R^-1 B(t_i)^T P(t_i), row-major (m, 2, nx), of the
/// finite-horizon LQR on the grid t (m,):
/// `-P' = A^T P + P A - P B R^-1 B^T P + Q` swept backward from
/// `P(t_m) = Qf` by RK4, with A (m, nx, nx) and B (m, nx, 2) linear
/// between the nodes and each interval cut into substeps
/// short against the closed loop A - B K (RK4 needs |h lambda| below 2.8; the
/// sweep's rates, lambda_i + lambda_j, are up to twice the closed loop's).
/// Q, Qf (nx, nx) and R (2, 2) are row-major; P is kept symmetric.
pub fn riccati_sweep(
    t: &[f64],
    a: &[f64],
    b: &[f64],
    q: &[f64],
    r: &[f64],
    qf: &[f64],
) -> Result<Vec<f64>> {
    let m = t.len();
    let nx = (q.len() as f64).sqrt().round() as usize;
    if m == 0 || nx == 0 || q.len() != nx * nx || qf.len() != nx * nx || r.len() != 4 {
        return Err(Error::shape(
            "Q, Qf and R",
            "(nx, nx), (nx, nx) and (2, 2)",
            format!("{}, {} and {} entries", q.len(), qf.len(), r.len()),
        ));
    }
    if a.len() != m * nx * nx || b.len() != m * nx * 2 {
        return Err(Error::shape(
            "A and B",
            format!("({m}, {nx}, {nx}) and ({m}, {nx}, 2)"),
            format!("{} and {} entries", a.len(), b.len()),
        ));
    }
    for (what, v) in [("t", t), ("A", a), ("B", b), ("Q", q), ("R", r), ("Qf", qf)] {
        check_finite(what, v)?;
    }
    let a_at = |i: usize| DMatrix::from_row_slice(nx, nx, &a[i * nx * nx..(i + 1) * nx * nx]);
    let b_at = |i: usize| DMatrix::from_row_slice(nx, 2, &b[i * nx * 2..(i + 1) * nx * 2]);
    let r_inv = DMatrix::from_row_slice(2, 2, r)
        .try_inverse()
        .ok_or_else(|| Error::Singular { what: "R".into() })?;
    let q = DMatrix::from_row_slice(nx, nx, q);
    // dP/dt at (P, A, B).
    let rate = |p: &DMatrix<f64>, am: &DMatrix<f64>, bm: &DMatrix<f64>| {
        let pb = p * bm;
        -(am.transpose() * p + p * am - &pb * &r_inv * pb.transpose() + &q)
    };
    let gain = |p: &DMatrix<f64>, bm: &DMatrix<f64>| &r_inv * bm.transpose() * p;
    let mut p = DMatrix::from_row_slice(nx, nx, qf);
    let mut out = vec![0.0; m * 2 * nx];
    let store = |out: &mut [f64], i: usize, k: &DMatrix<f64>| {
        for row in 0..2 {
            for col in 0..nx {
                out[i * 2 * nx + row * nx + col] = k[(row, col)];
            }
        }
    };
    let (mut a1, mut b1) = (a_at(m - 1), b_at(m - 1));
    let mut k1 = gain(&p, &b1);
    store(&mut out, m - 1, &k1);
    for i in (1..m).rev() {
        let (a0, b0) = (a_at(i - 1), b_at(i - 1));
        let closed = &a1 - &b1 * &k1;
        let fastest = eigenvalues(&closed)?
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max);
        let n_sub = ((t[i] - t[i - 1]).abs() * 2.0 * fastest).ceil().max(1.0) as usize;
        let h = (t[i - 1] - t[i]) / n_sub as f64; // negative: backward
                                                  // A, B at the fraction s of the way from node i (0) to node i - 1 (1).
        let am = |s: f64| &a1 * (1.0 - s) + &a0 * s;
        let bm = |s: f64| &b1 * (1.0 - s) + &b0 * s;
        for j in 0..n_sub {
            let (s0, s1) = (j as f64 / n_sub as f64, (j + 1) as f64 / n_sub as f64);
            let sm = 0.5 * (s0 + s1);
            let (a_mid, b_mid) = (am(sm), bm(sm));
            let d1 = rate(&p, &am(s0), &bm(s0));
            let d2 = rate(&(&p + &d1 * (0.5 * h)), &a_mid, &b_mid);
            let d3 = rate(&(&p + &d2 * (0.5 * h)), &a_mid, &b_mid);
            let d4 = rate(&(&p + &d3 * h), &am(s1), &bm(s1));
            p += (d1 + d2 * 2.0 + d3 * 2.0 + d4) * (h / 6.0);
            p = (&p + p.transpose()) * 0.5;
        }
        if p.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid(
                "the LQR weights Q, R",
                "weights under which the Riccati sweep stays finite (lower Q or raise R)",
                format!("a sweep that diverged at t = {:.4} s", t[i - 1]),
            ));
        }
        k1 = gain(&p, &b0);
        store(&mut out, i - 1, &k1);
        (a1, b1) = (a0, b0);
    }
    Ok(out)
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
    fn the_sweep_tends_to_the_scalar_algebraic_riccati_solution() {
        // nx = 1, two inputs: 2 a P - s P^2 + q = 0 with s = b1^2/r1 + b2^2/r2,
        // so P = (a + sqrt(a^2 + s q)) / s, and over a long horizon K(0) = R^-1 B^T P.
        let (a, b, q, r) = (0.7, [1.5, -0.4], 2.0, [0.5, 3.0]);
        let t: Vec<f64> = (0..=400).map(|i| i as f64 * 0.05).collect();
        let m = t.len();
        let k = riccati_sweep(
            &t,
            &vec![a; m],
            &b.repeat(m),
            &[q],
            &[r[0], 0.0, 0.0, r[1]],
            &[0.0],
        )
        .unwrap();
        let s = b[0] * b[0] / r[0] + b[1] * b[1] / r[1];
        let p = (a + (a * a + s * q).sqrt()) / s;
        for j in 0..2 {
            assert!((k[j] - b[j] * p / r[j]).abs() < 1e-9, "{k:?} {p}");
            assert_eq!(k[(m - 1) * 2 + j], 0.0); // P(t_end) = Qf = 0
        }
        assert!(riccati_sweep(&t, &vec![a; m], &b.repeat(m), &[q], &[0.0; 4], &[0.0]).is_err());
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
