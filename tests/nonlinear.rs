//! The nonlinear stable inverse's tangents: exact derivatives of its fixed
//! point with respect to the family's coefficients, against central
//! differences of converged solves.
#![allow(non_snake_case)]

mod common;
use common::spline_coeffs;
use flexspace_rs::family::spline::BSplineBasis;
use flexspace_rs::family::OutputFamily;
use flexspace_rs::inversion::nonlinear::{nonlinear_stable_inverse, NonlinearOptions};
use flexspace_rs::zero_dynamics::ZeroDynamics;
use flexspace_rs::{Robot, RobotParams};
use nalgebra::DMatrix;

const DEG: f64 = std::f64::consts::PI / 180.0;
const Y0: [f64; 2] = [-45.0 * DEG, 45.0 * DEG];
const YF: [f64; 2] = [40.0 * DEG, 140.0 * DEG];

fn opt() -> NonlinearOptions {
    NonlinearOptions {
        nodes: 601,
        tol: 1e-13,
        ..Default::default()
    }
}

/// The largest relative difference between the tangent columns and central
/// differences of solves at c +- h d, over q, v, v' and u.
fn tangent_error(kind: &str, c: Vec<f64>, tf: f64, D: &DMatrix<f64>) -> f64 {
    let robot = Robot::new(RobotParams::default()).unwrap();
    let zd = ZeroDynamics::new(&robot, [(Y0[0] + YF[0]) / 2.0, (Y0[1] + YF[1]) / 2.0]).unwrap();
    let fam = |c: Vec<f64>| OutputFamily::new(kind, Y0, YF, tf, c).unwrap();
    let sol =
        nonlinear_stable_inverse(&robot, &zd, &fam(c.clone()), &opt(), None, Some(D)).unwrap();
    let s = &sol.samples;
    let p = D.ncols();
    assert_eq!(s.n_c, p);
    assert!(sol.tangent_iterations > 0);
    let h = 1e-5;
    let mut worst = 0.0f64;
    for j in 0..p {
        let shifted = |sign: f64| {
            let cj = common::along_column(&c, D, j, sign * h);
            nonlinear_stable_inverse(&robot, &zd, &fam(cj), &opt(), None, None)
                .unwrap()
                .samples
        };
        let (up, down) = (shifted(1.0), shifted(-1.0));
        for (val_up, val_down, tan, width) in [
            (&up.q, &down.q, &s.dq_dc, s.n_q),
            (&up.v, &down.v, &s.dv_dc, 3),
            (&up.dv, &down.dv, &s.ddv_dc, 3),
            (&up.u, &down.u, &s.du_dc, 2),
        ] {
            let fd: Vec<f64> = val_up
                .iter()
                .zip(val_down)
                .map(|(a, b)| (a - b) / (2.0 * h))
                .collect();
            let scale = fd.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let err = (0..fd.len())
                .map(|r| (fd[r] - tan[r * p + j]).abs())
                .fold(0.0, f64::max);
            assert!(scale > 0.0 && width > 0);
            worst = worst.max(err / scale);
        }
    }
    worst
}

#[test]
fn spline_tangents_match_central_differences() {
    let n = 9;
    let b = BSplineBasis::new(n).unwrap();
    let c = spline_coeffs(&b, n, 0.2, 0.9);
    // Two free entries and one mixed direction (the fixed ones stay put).
    let mut D = DMatrix::zeros(2 * n, 3);
    D[(8, 0)] = 1.0;
    D[(11, 1)] = 1.0;
    D[(6, 2)] = 0.6;
    D[(9, 2)] = -0.8;
    let err = tangent_error("spline", c, 11.5, &D);
    assert!(err < 1e-6, "relative error {err:.2e}");
}

#[test]
fn harmonic_tangents_match_central_differences() {
    // Directions that keep both column sums (rest to rest).
    let c = vec![1.1, 0.9, -0.1, 0.2, 0.0, -0.1];
    let D = DMatrix::from_row_slice(
        6,
        2,
        &[0.7, 0.0, 0.0, 0.5, -0.7, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.5],
    );
    let err = tangent_error("harmonic", c, 12.0, &D);
    assert!(err < 1e-6, "relative error {err:.2e}");
}

#[test]
fn directions_of_the_wrong_size_are_refused() {
    let robot = Robot::new(RobotParams::default()).unwrap();
    let zd = ZeroDynamics::new(&robot, [0.0, 1.5]).unwrap();
    let fam = OutputFamily::new("harmonic", Y0, YF, 12.0, vec![1.0, 1.0]).unwrap();
    let err =
        nonlinear_stable_inverse(&robot, &zd, &fam, &opt(), None, Some(&DMatrix::zeros(3, 1)))
            .unwrap_err();
    assert!(err.to_string().contains("directions"), "{err}");
}
