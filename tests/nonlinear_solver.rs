//! The repeated-solve path of the nonlinear inverse (`NonlinearSolver`: the
//! grid and the family's columns built once, chord steps with the last
//! tangents' factorization) against the one-shot Picard/Anderson solve of
//! the same coefficients: the same fixed point to 1e-10 of each signal's
//! scale, the same tangents, far fewer steps near the reference, and the
//! fallback to the plain iteration when the chord's reference is far.
#![allow(non_snake_case)]

use flexspace_rs::family::spline::BSplineBasis;
use flexspace_rs::family::OutputFamily;
use flexspace_rs::inversion::nonlinear::{
    nonlinear_stable_inverse, NonlinearOptions, NonlinearSolution, NonlinearSolver,
};
use flexspace_rs::zero_dynamics::ZeroDynamics;
use flexspace_rs::{Robot, RobotParams};
use nalgebra::DMatrix;

const DEG: f64 = std::f64::consts::PI / 180.0;
const Y0: [f64; 2] = [-45.0 * DEG, 45.0 * DEG];
const YF: [f64; 2] = [40.0 * DEG, 140.0 * DEG];
const TF: f64 = 11.5;
const PIECES: usize = 9;

fn opt() -> NonlinearOptions {
    NonlinearOptions {
        nodes: 601,
        tol: 1e-13,
        ..Default::default()
    }
}

/// A rest-to-rest spline maneuver (its fixed coefficients in place), its
/// free coefficients moved by `shift` along a fixed pattern.
fn coeffs(shift: f64) -> Vec<f64> {
    let b = BSplineBasis::new(PIECES).unwrap();
    let mut c: Vec<f64> = (0..2 * PIECES)
        .map(|i| 0.5 + 0.2 * ((i as f64) * 0.9).sin() + shift * ((i as f64) * 1.7).cos())
        .collect();
    for (j, v) in b.fixed() {
        c[2 * j] = v;
        c[2 * j + 1] = v;
    }
    c
}

fn case() -> (Robot, ZeroDynamics) {
    let robot = Robot::new(RobotParams::default()).unwrap();
    let zd = ZeroDynamics::new(&robot, [(Y0[0] + YF[0]) / 2.0, (Y0[1] + YF[1]) / 2.0]).unwrap();
    (robot, zd)
}

fn family(c: &[f64]) -> OutputFamily {
    OutputFamily::new("spline", Y0, YF, TF, c.to_vec()).unwrap()
}

/// Largest difference of a and b relative to b's largest entry.
fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(1e-300f64, |m, x| m.max(x.abs()));
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
        / scale
}

/// Every signal of two solutions agrees to `tol` of its own scale.
fn assert_same(a: &NonlinearSolution, b: &NonlinearSolution, tol: f64, what: &str) {
    let (s, r) = (&a.samples, &b.samples);
    assert_eq!(s.t, r.t, "{what}: the grid");
    for (name, x, y) in [
        ("q", &s.q, &r.q),
        ("dq", &s.dq, &r.dq),
        ("v", &s.v, &r.v),
        ("dv", &s.dv, &r.dv),
        ("ddv", &s.ddv, &r.ddv),
        ("theta", &s.theta, &r.theta),
        ("u", &s.u, &r.u),
        ("y_d", &s.y_d, &r.y_d),
        ("ddy_d", &s.ddy_d, &r.ddy_d),
        ("dq_dc", &s.dq_dc, &r.dq_dc),
        ("du_dc", &s.du_dc, &r.du_dc),
        ("ddv_dc", &s.ddv_dc, &r.ddv_dc),
    ] {
        let d = rel_diff(x, y);
        assert!(d < tol, "{what}: {name} differs by {d:e} of its scale");
    }
}

fn directions() -> DMatrix<f64> {
    let mut D = DMatrix::zeros(2 * PIECES, 3);
    D[(8, 0)] = 1.0;
    D[(11, 1)] = 1.0;
    D[(6, 2)] = 0.6;
    D[(9, 2)] = -0.8;
    D
}

#[test]
fn chord_solves_equal_the_one_shot_solves_and_take_fewer_steps() {
    let (robot, zd) = case();
    let D = directions();
    let c0 = coeffs(0.0);
    let mut solver = NonlinearSolver::new(&robot, &zd, &family(&c0), opt()).unwrap();
    assert!(!solver.has_chord());
    // Without a factorization: the plain iteration, as the one-shot call.
    let first = solver.solve(&c0, None, None).unwrap();
    let once = nonlinear_stable_inverse(&robot, &zd, &family(&c0), &opt(), None, None).unwrap();
    assert_same(&first, &once, 1e-12, "first solve");
    assert_eq!(first.iterations, once.iterations);
    // With tangents: the same tangents as the one-shot call's.
    let warm = (first.rho.as_slice(), first.th0.as_slice());
    let with_tangents = solver.solve(&c0, Some(warm), Some(&D)).unwrap();
    let once_t =
        nonlinear_stable_inverse(&robot, &zd, &family(&c0), &opt(), Some(warm), Some(&D)).unwrap();
    assert_same(&with_tangents, &once_t, 1e-11, "tangent solve");
    assert!(solver.has_chord());
    // Trials near the reference, warm from it: chord steps converge to the
    // one-shot fixed point in a few steps.
    for shift in [1e-4, 1e-3, 1e-2] {
        let c = coeffs(shift);
        let chord = solver.solve(&c, Some(warm), None).unwrap();
        let plain =
            nonlinear_stable_inverse(&robot, &zd, &family(&c), &opt(), Some(warm), None).unwrap();
        assert_same(&chord, &plain, 1e-10, &format!("shift {shift}"));
        assert!(chord.history.last().unwrap() <= &opt().tol);
        assert!(
            chord.iterations <= 6 && chord.iterations < plain.iterations,
            "shift {shift}: {} chord steps against {} plain",
            chord.iterations,
            plain.iterations
        );
    }
}

#[test]
fn a_far_reference_falls_back_to_the_plain_iteration() {
    let (robot, zd) = case();
    let c_ref = coeffs(0.0);
    let mut solver = NonlinearSolver::new(&robot, &zd, &family(&c_ref), opt()).unwrap();
    solver.solve(&c_ref, None, Some(&directions())).unwrap();
    // Far from the reference and cold: the chord does not converge within
    // its cap, and the plain iteration from zero gives the one-shot answer.
    let c = coeffs(0.3);
    let got = solver.solve(&c, None, None).unwrap();
    let once = nonlinear_stable_inverse(&robot, &zd, &family(&c), &opt(), None, None).unwrap();
    assert_same(&got, &once, 1e-10, "far trial");
    // The record is the plain iteration's (the chord's steps were dropped).
    assert_eq!(got.iterations, once.iterations);
}

#[test]
fn bad_coefficients_and_directions_are_reported() {
    let (robot, zd) = case();
    let c = coeffs(0.0);
    let mut solver = NonlinearSolver::new(&robot, &zd, &family(&c), opt()).unwrap();
    let short = solver.solve(&c[..4], None, None).unwrap_err().to_string();
    assert!(short.contains("coefficients"), "{short}");
    let mut nan = c.clone();
    nan[7] = f64::NAN;
    let bad = solver.solve(&nan, None, None).unwrap_err().to_string();
    assert!(bad.contains("coefficients"), "{bad}");
    let D = DMatrix::zeros(3, 2);
    let wrong = solver.solve(&c, None, Some(&D)).unwrap_err().to_string();
    assert!(wrong.contains("directions"), "{wrong}");
    let warm = solver
        .solve(&c, Some((&[0.0; 3], &[0.0; 2])), None)
        .unwrap_err()
        .to_string();
    assert!(warm.contains("warm_start"), "{warm}");
}
