//! Many simulations in one call, in parallel across the cores
//! ([`crate::parallel::map_parallel`]). Every item is computed by exactly the
//! single call ([`simulate`]), so a batch equals the loop of single calls bit
//! for bit. The whole output (states x times) is checked against
//! [`crate::limits::MAX_OUTPUT_VALUES`] before anything runs.

use crate::error::{Error, Result};
use crate::limits::check_output_size;
use crate::model::Robot;
use crate::parallel::map_parallel;
use crate::simulate::control::Controller;
use crate::simulate::{simulate, Flight, Method, Model};

/// Simulations from the initial states `psi0`, `dpsi0` (row-major, `n x n_dof`
/// each), sampled at the shared times `t`; `controllers` holds one law for
/// every state or a single law they all share.
pub fn simulate_many(
    robot: &Robot,
    t: &[f64],
    psi0: &[f64],
    dpsi0: &[f64],
    controllers: &[Controller],
    model: &Model,
    method: &Method,
) -> Result<Vec<Flight>> {
    let nd = robot.n_dof();
    if !psi0.len().is_multiple_of(nd) || dpsi0.len() != psi0.len() {
        return Err(Error::shape(
            "psi0 and dpsi0",
            format!("(n, {nd}) each"),
            format!("{} and {} entries", psi0.len(), dpsi0.len()),
        ));
    }
    let n = psi0.len() / nd;
    if !(controllers.len() == 1 || controllers.len() == n) {
        return Err(Error::shape(
            "controllers",
            format!("1 or {n} (one per initial state)"),
            format!("{}", controllers.len()),
        ));
    }
    check_output_size(
        "t",
        &format!("{n} states x {} times", t.len()),
        n as f64 * t.len() as f64,
        super::values_per_time(nd),
    )?;
    let items: Vec<usize> = (0..n).collect();
    map_parallel(&items, |&i| {
        let c = &controllers[if controllers.len() == 1 { 0 } else { i }];
        simulate(
            robot,
            t,
            &psi0[i * nd..(i + 1) * nd],
            &dpsi0[i * nd..(i + 1) * nd],
            c,
            model,
            method,
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::params::RobotParams;
    use crate::simulate::integrate::Rk45Options;

    #[test]
    fn batches_equal_the_loop_of_single_calls() {
        let robot = Robot::new(RobotParams::default()).unwrap();
        let nd = robot.n_dof();
        let t: Vec<f64> = (0..=20).map(|i| i as f64 * 0.05).collect();
        let (mut psi0, mut dpsi0) = (vec![], vec![]);
        for i in 0..5 {
            let mut p = vec![0.0; nd];
            p[3] = -0.8 + 0.1 * i as f64;
            p[4] = 1.5;
            p[5] = 0.01 * i as f64;
            psi0.extend_from_slice(&p);
            let mut d = vec![0.0; nd];
            d[3] = 0.2;
            dpsi0.extend_from_slice(&d);
        }
        let method = Method::Rk45(Rk45Options::default());
        let many = simulate_many(
            &robot,
            &t,
            &psi0,
            &dpsi0,
            &[Controller::Zero],
            &Model::Nonlinear,
            &method,
        )
        .unwrap();
        for (i, sim) in many.iter().enumerate() {
            let one = simulate(
                &robot,
                &t,
                &psi0[i * nd..(i + 1) * nd],
                &dpsi0[i * nd..(i + 1) * nd],
                &Controller::Zero,
                &Model::Nonlinear,
                &method,
            )
            .unwrap();
            assert_eq!(sim.psi, one.psi);
            assert_eq!(sim.stats, one.stats);
        }
    }

    #[test]
    fn the_first_failing_item_is_the_error() {
        let robot = Robot::new(RobotParams::default()).unwrap();
        let nd = robot.n_dof();
        let mut psi0 = vec![0.0; 3 * nd];
        psi0[2 * nd + 4] = f64::NAN;
        psi0[nd + 3] = f64::INFINITY;
        let e = simulate_many(
            &robot,
            &[0.0, 1.0],
            &psi0,
            &vec![0.0; 3 * nd],
            &[Controller::Zero],
            &Model::Nonlinear,
            &Method::Rk4 { step: 0.1 },
        )
        .unwrap_err();
        assert_eq!(e.to_string(), "psi0[3] must be finite, got inf");
        let e = simulate_many(
            &robot,
            &[0.0, 1.0],
            &psi0[..nd],
            &vec![0.0; nd],
            &[Controller::Zero, Controller::Zero],
            &Model::Nonlinear,
            &Method::Rk4 { step: 0.1 },
        )
        .unwrap_err();
        assert!(e.to_string().contains("controllers"), "{e}");
    }
}
