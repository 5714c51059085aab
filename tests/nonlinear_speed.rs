//! The nonlinear inverse's tangents with exact node Jacobians (dual numbers)
//! and one banded LU of the linearized fixed point: against
//! Richardson-extrapolated differences of tight solves for 1 and 2 modes a
//! link, against the GMRES solve of the same tangent equations, linear in the
//! direction, and each direction's tangent independent of the other
//! directions solved with it. The repeated-solve path (`NonlinearSolver`:
//! the grid and the family's columns built once, chord steps with the last
//! tangents' factorization) against the one-shot solve of the same
//! coefficients: the same fixed point and tangents, far fewer steps near
//! the reference, the fallback to the plain iteration from a far one.
#![allow(non_snake_case)]

use flexspace_rs::family::spline::BSplineBasis;
use flexspace_rs::family::OutputFamily;
use flexspace_rs::inversion::nonlinear::{
    nonlinear_stable_inverse, nonlinear_stable_inverse_by, NonlinearOptions, NonlinearSolution,
    NonlinearSolver, TangentSolver, TANGENT_TOL,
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

/// A rest-to-rest spline maneuver (its fixed coefficients in place).
fn coeffs() -> Vec<f64> {
    let b = BSplineBasis::new(PIECES).unwrap();
    let mut c: Vec<f64> = (0..2 * PIECES)
        .map(|i| 0.5 + 0.2 * ((i as f64) * 0.9).sin())
        .collect();
    for (j, v) in b.fixed() {
        c[2 * j] = v;
        c[2 * j + 1] = v;
    }
    c
}

struct Case {
    robot: Robot,
    zd: ZeroDynamics,
}

impl Case {
    fn new(modes: usize) -> Self {
        let robot = Robot::new(RobotParams {
            n_modes: modes,
            ..Default::default()
        })
        .unwrap();
        let zd = ZeroDynamics::new(&robot, [(Y0[0] + YF[0]) / 2.0, (Y0[1] + YF[1]) / 2.0]).unwrap();
        Case { robot, zd }
    }

    fn solve(&self, c: &[f64], D: Option<&DMatrix<f64>>) -> NonlinearSolution {
        let fam = OutputFamily::new("spline", Y0, YF, TF, c.to_vec()).unwrap();
        nonlinear_stable_inverse(&self.robot, &self.zd, &fam, &opt(), None, D).unwrap()
    }

    fn solve_by(&self, c: &[f64], D: &DMatrix<f64>, solver: TangentSolver) -> NonlinearSolution {
        let fam = OutputFamily::new("spline", Y0, YF, TF, c.to_vec()).unwrap();
        nonlinear_stable_inverse_by(&self.robot, &self.zd, &fam, &opt(), None, Some((D, solver)))
            .unwrap()
    }
}

/// The tangent signals (q, v, v', u) along direction j, as one vector.
fn tangent(sol: &NonlinearSolution, j: usize) -> Vec<f64> {
    let s = &sol.samples;
    let p = s.n_c;
    [&s.dq_dc, &s.dv_dc, &s.ddv_dc, &s.du_dc]
        .iter()
        .flat_map(|t| (0..t.len() / p).map(move |r| t[r * p + j]))
        .collect()
}

/// The signals the tangents follow, as one vector.
fn signals(sol: &NonlinearSolution) -> Vec<f64> {
    let s = &sol.samples;
    [&s.q, &s.v, &s.dv, &s.u]
        .iter()
        .flat_map(|v| v.iter().copied())
        .collect()
}

fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(1e-300f64, |m, x| m.max(x.abs()));
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
        / scale
}

/// Directions in the free coefficients: two unit ones, a mixed one.
fn directions() -> DMatrix<f64> {
    let mut D = DMatrix::zeros(2 * PIECES, 3);
    D[(8, 0)] = 1.0;
    D[(11, 1)] = 1.0;
    D[(6, 2)] = 0.6;
    D[(9, 2)] = -0.8;
    D
}

#[test]
fn tangents_match_extrapolated_differences_and_gmres_for_every_mode_count() {
    let c = coeffs();
    let D = directions();
    // (3 modes a link: the node Jacobian's own test; its iteration here is slow.)
    for modes in [1, 2] {
        let case = Case::new(modes);
        let sol = case.solve(&c, Some(&D));
        let gmres = case.solve_by(&c, &D, TangentSolver::Gmres);
        assert_eq!(sol.tangent_iterations, 1);
        assert!(gmres.tangent_iterations > 1);
        for j in 0..D.ncols() {
            let err = rel_diff(&tangent(&gmres, j), &tangent(&sol, j));
            eprintln!("{modes} modes, direction {j}: GMRES vs banded {err:.2e}");
            // GMRES stops at a relative change of TANGENT_TOL (the banded
            // solve is 1e-10 from the differences below, GMRES ~7e-9).
            assert!(err < TANGENT_TOL, "{modes} modes, direction {j}: {err:.2e}");
            // Central differences at h and h/2, extrapolated: O(h^4).
            let diff = |h: f64| {
                let at = |sign: f64| {
                    let cj: Vec<f64> = c
                        .iter()
                        .enumerate()
                        .map(|(i, x)| x + sign * h * D[(i, j)])
                        .collect();
                    signals(&case.solve(&cj, None))
                };
                let (up, down) = (at(1.0), at(-1.0));
                up.iter()
                    .zip(&down)
                    .map(|(a, b)| (a - b) / (2.0 * h))
                    .collect::<Vec<_>>()
            };
            let (d1, d2) = (diff(2e-3), diff(1e-3));
            let fd: Vec<f64> = d1
                .iter()
                .zip(&d2)
                .map(|(a, b)| (4.0 * b - a) / 3.0)
                .collect();
            let err = rel_diff(&tangent(&sol, j), &fd);
            eprintln!("{modes} modes, direction {j}: banded vs differences {err:.2e}");
            // The banded solve is exact to rounding: what is left is the
            // differences' O(h^4) truncation and the solves' 1e-13 (seen
            // <= 9e-11; GMRES to TANGENT_TOL = 1e-8 needed 5e-8 here).
            assert!(
                err < 5e-10,
                "{modes} modes, direction {j}: relative error {err:.2e}"
            );
        }
    }
}

#[test]
fn tangents_are_linear_and_independent_of_the_other_directions() {
    let case = Case::new(2);
    let c = coeffs();
    let D3 = directions();
    // Seven columns, solved in parallel: the three,
    // their sum, a zero column, the first again, the sum scaled.
    let mut D = DMatrix::zeros(2 * PIECES, 7);
    for j in 0..3 {
        D.set_column(j, &D3.column(j));
    }
    let sum = D3.column(0) + D3.column(1) + D3.column(2);
    D.set_column(3, &sum);
    D.set_column(5, &D3.column(0));
    D.set_column(6, &(sum * -2.5));
    let many = case.solve(&c, Some(&D));
    let alone = case.solve(&c, Some(&D3));
    for j in 0..3 {
        let err = rel_diff(&tangent(&many, j), &tangent(&alone, j));
        assert!(
            err < 1e-12,
            "direction {j} with 7 vs 3 directions: {err:.2e}"
        );
    }
    assert_eq!(tangent(&many, 5), tangent(&many, 0));
    assert!(tangent(&many, 4).iter().all(|&x| x == 0.0));
    let parts: Vec<f64> = (0..tangent(&many, 0).len())
        .map(|r| (0..3).map(|j| tangent(&many, j)[r]).sum())
        .collect();
    let err = rel_diff(&tangent(&many, 3), &parts);
    assert!(err < 1e-7, "sum of directions: {err:.2e}");
    let scaled: Vec<f64> = parts.iter().map(|x| -2.5 * x).collect();
    let err = rel_diff(&tangent(&many, 6), &scaled);
    assert!(err < 1e-7, "scaled sum: {err:.2e}");
}

/// The maneuver of [`coeffs`] with its free coefficients moved by `shift`
/// along a fixed pattern (the fixed end entries kept).
fn shifted(shift: f64) -> Vec<f64> {
    let b = BSplineBasis::new(PIECES).unwrap();
    let fixed: Vec<usize> = b.fixed().iter().map(|(j, _)| *j).collect();
    coeffs()
        .iter()
        .enumerate()
        .map(|(i, x)| {
            if fixed.contains(&(i / 2)) {
                *x
            } else {
                x + shift * ((i as f64) * 1.7).cos()
            }
        })
        .collect()
}

fn family(c: &[f64]) -> OutputFamily {
    OutputFamily::new("spline", Y0, YF, TF, c.to_vec()).unwrap()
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

#[test]
fn chord_solves_equal_the_one_shot_solves_and_take_fewer_steps() {
    let Case { robot, zd } = Case::new(2);
    let D = directions();
    let c0 = coeffs();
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
        let c = shifted(shift);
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
    let Case { robot, zd } = Case::new(2);
    let c_ref = coeffs();
    let mut solver = NonlinearSolver::new(&robot, &zd, &family(&c_ref), opt()).unwrap();
    let base = solver.solve(&c_ref, None, Some(&directions())).unwrap();
    // Far from the reference: the chord from the tangents' first-order
    // prediction does not converge within its cap, and the plain iteration
    // from the last solve's state (the reference's) gives the one-shot
    // answer from that warm start.
    let c = shifted(0.3);
    let got = solver.solve(&c, None, None).unwrap();
    let warm = Some((base.rho.as_slice(), base.th0.as_slice()));
    let once = nonlinear_stable_inverse(&robot, &zd, &family(&c), &opt(), warm, None).unwrap();
    assert_same(&got, &once, 1e-10, "far trial");
    // The record is the plain iteration's (the chord's steps were dropped).
    assert_eq!(got.iterations, once.iterations);
}

#[test]
fn bad_coefficients_and_directions_are_reported() {
    let Case { robot, zd } = Case::new(2);
    let c = coeffs();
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
