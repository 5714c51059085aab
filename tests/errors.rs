//! Every variant of `flexspace_rs::Error`, each produced by a real call of the
//! public API, with its message checked: what was expected and what came.
#![allow(non_snake_case)]

use flexspace_rs::family::harmonic::Harmonic;
use flexspace_rs::family::OutputFamily;
use flexspace_rs::inversion::nonlinear::{nonlinear_stable_inverse, NonlinearOptions};
use flexspace_rs::inversion::{HarmonicInverse, TorqueModel};
use flexspace_rs::model::params::SCALE_RANGE;
use flexspace_rs::simulate::control::{Controller, Interpolation, Table};
use flexspace_rs::simulate::integrate::Rk45Options;
use flexspace_rs::simulate::{simulate, Flight, Method, Model};
use flexspace_rs::zero_dynamics::ZeroDynamics;
use flexspace_rs::{Error, Robot, RobotParams, RootConvention};

const DEG: f64 = std::f64::consts::PI / 180.0;
const Y0: [f64; 2] = [-45.0 * DEG, 45.0 * DEG];
const YF: [f64; 2] = [40.0 * DEG, 140.0 * DEG];

fn paper() -> Robot {
    Robot::new(RobotParams::default()).unwrap()
}

fn msg<T: std::fmt::Debug>(r: Result<T, Error>) -> (Error, String) {
    let e = r.unwrap_err();
    let m = e.to_string();
    (e, m)
}

/// The message `m` begins with `start` and ends with `end`.
fn assert_says(m: &str, start: &str, end: &str) {
    assert!(m.starts_with(start), "{m}");
    assert!(m.ends_with(end), "{m}");
}

/// The robot left to itself (no torque), integrated by the default RK45.
fn unforced(robot: &Robot, t: &[f64], psi0: &[f64], dpsi0: &[f64]) -> Result<Flight, Error> {
    let method = Method::Rk45(Rk45Options::default());
    simulate(
        robot,
        t,
        psi0,
        dpsi0,
        &Controller::Zero,
        &Model::Nonlinear,
        &method,
    )
}

fn is_invalid(e: &Error) -> bool {
    matches!(e, Error::InvalidParameter { .. })
}

#[test]
fn invalid_parameter_says_what_was_expected_and_what_came() {
    let (e, m) = msg(Robot::new(RobotParams {
        link_EI: [120.0, -1.0],
        ..Default::default()
    }));
    assert!(is_invalid(&e));
    assert_eq!(m, "link_EI[1] must be finite and > 0, got -1");

    let (_, m) = msg(Robot::new(RobotParams {
        n_modes: 0,
        ..Default::default()
    }));
    assert_eq!(m, "n_modes must be an integer in 1..=6, got 0");

    let (_, m) = msg(Robot::new(RobotParams {
        tip_mass: [f64::NAN, 0.1],
        ..Default::default()
    }));
    assert_eq!(m, "tip_mass[0] must be finite and >= 0, got NaN");

    let (_, m) = msg(Robot::new(RobotParams {
        zeta: -0.5,
        ..Default::default()
    }));
    assert_eq!(m, "zeta must be finite and >= 0, got -0.5");

    let (_, m) = msg(RootConvention::parse("elbow"));
    assert_eq!(
        m,
        "root_convention must be \"chord\" or \"tangent\", got \"elbow\""
    );
    let (_, m) = msg(TorqueModel::parse("cubic"));
    assert_eq!(
        m,
        "torque must be \"nonlinear\" or \"linear\", got \"cubic\""
    );

    let (_, m) = msg(Harmonic::new(Y0, YF, 0.0, vec![[1.0, 1.0]]));
    assert_eq!(m, "tf must be finite and > 0, got 0");
    let (_, m) = msg(Harmonic::new(Y0, YF, 10.0, vec![[0.5, 1.0], [0.4, 0.0]]));
    assert!(
        m.starts_with("coeffs[:, 0] must be a column summing to 1"),
        "{m}"
    );
    assert!(m.contains("got a sum of 0.9"), "{m}");

    let (_, m) = msg(Rk45Options {
        rtol: 2.0,
        ..Default::default()
    }
    .validate());
    assert_eq!(m, "rtol must be in (0, 1), got 2");
    let (_, m) = msg(NonlinearOptions {
        nodes: 3,
        ..Default::default()
    }
    .validate());
    assert_eq!(m, "nodes must be >= 16, got 3");

    let (_, m) = msg(Controller::joint_pd(
        [-1.0, 0.0],
        [0.0, 0.0],
        vec![0.0],
        vec![0.0; 4],
    ));
    assert_eq!(m, "kp[0] must be finite and >= 0, got -1");
    let (_, m) = msg(Table::new("u", vec![0.0, 1.0, 1.0], vec![0.0; 3], 1));
    assert_eq!(
        m,
        "u times must be strictly increasing, got t[2] = 1 after 1"
    );
    let (_, m) = msg(Table::new("u", vec![0.0, 1.0, 2.0, 3.0], vec![0.0; 4], 1)
        .unwrap()
        .with_interpolation(Interpolation::Cubic { breaks: vec![1.5] }));
    assert_eq!(
        m,
        "breaks must be times that are among the table's times, got 1.5"
    );
    // A break an ulp above a table time is that time, not the next one.
    let t3: f64 = 3.0 * 0.1; // 0.30000000000000004
    let above = f64::from_bits(t3.to_bits() + 1);
    assert!(above > t3);
    assert!(Table::new("u", vec![0.0, 0.1, t3, 0.4], vec![0.0; 4], 1)
        .unwrap()
        .with_interpolation(Interpolation::Cubic {
            breaks: vec![above]
        })
        .is_ok());
}

#[test]
fn parameters_whose_derived_quantities_overflow_are_refused_by_name() {
    let (lo, hi) = SCALE_RANGE;
    assert!(lo > 0.0 && hi < 1e300);
    // EI 1e300: the modal stiffness of mode 2 is ~1e302, far beyond f64's comfort.
    let (e, m) = msg(Robot::new(RobotParams {
        link_EI: [1e300, 120.0],
        ..Default::default()
    }));
    assert!(is_invalid(&e));
    assert!(
        m.starts_with("modal stiffness EI b^4 l of link 1 mode 1 (from link_EI[0]"),
        "{m}"
    );
    assert!(m.contains("must be within 1e-100..1e100"), "{m}");
    // A vanishing density makes the beam frequency overflow.
    let (_, m) = msg(Robot::new(RobotParams {
        link_density: [0.2, 1e-300],
        ..Default::default()
    }));
    assert!(m.contains("link 2"), "{m}");
    let (_, m) = msg(Robot::new(RobotParams {
        mount_offset: [1e200, 1.0],
        ..Default::default()
    }));
    assert!(m.starts_with("inertia of the whole robot"), "{m}");
    // Extreme but representable parameters still build (a clear error comes
    // later, if at all, from the step that cannot cope).
    for p in [
        RobotParams {
            station_mass: 1e-12,
            ..Default::default()
        },
        RobotParams {
            link_EI: [1e12, 1e12],
            ..Default::default()
        },
        RobotParams {
            link_length: [1e-6, 1e-6],
            ..Default::default()
        },
        // Vanishing inertias and damping are fine: nothing divides by them alone.
        RobotParams {
            hub_inertia: [1e-200, 0.0],
            tip_mass: [0.0, 1e-300],
            station_inertia: 1e-200,
            zeta: 1e-300,
            ..Default::default()
        },
    ] {
        Robot::new(p).unwrap();
    }
}

#[test]
fn a_maneuver_too_fast_for_f64_is_refused() {
    let (e, m) = msg(Harmonic::new(Y0, YF, 1e-100, vec![[1.0, 1.0]]));
    assert!(is_invalid(&e));
    assert!(m.starts_with("the maneuver's peak acceleration"), "{m}");
    assert!(m.contains("tf = 1e-100 s"), "{m}");
    let (_, m) = msg(Harmonic::new(
        [-1e308, 0.0],
        [1e308, 0.0],
        10.0,
        vec![[1.0, 1.0]],
    ));
    assert!(m.contains("|yf - y0| = inf"), "{m}");
    // Short but representable: fine.
    Harmonic::new(Y0, YF, 1e-9, vec![[1.0, 1.0]]).unwrap();
}

#[test]
fn dimension_mismatch_gives_both_shapes() {
    let robot = paper();
    let (e, m) = msg(robot.mass_matrix(&[0.0; 7]));
    assert!(matches!(e, Error::DimensionMismatch { .. }));
    assert_eq!(m, "psi must have shape (9,), got (7,)");
    let (_, m) = msg(robot.accelerations(&[0.0; 9], &[0.0; 9], &[0.0; 3]));
    assert_eq!(m, "u must have shape (2,), got (3,)");
    let (_, m) = msg(robot.bias_forces(&[0.0; 9], &[0.0; 10]));
    assert_eq!(m, "dpsi must have shape (9,), got (10,)");
    let (_, m) = msg(Harmonic::new(Y0, YF, 10.0, vec![]));
    assert_eq!(m, "coeffs must have shape (n, 2) with n >= 1, got (0, 2)");
    let (_, m) = msg(Controller::feedforward(vec![0.0, 1.0], vec![0.0; 3]));
    assert_eq!(
        m,
        "feed-forward torque values must have shape (2, 2), got 3 entries"
    );
    let (_, m) = msg(unforced(&robot, &[0.0, 1.0], &[0.0; 8], &[0.0; 9]));
    assert_eq!(m, "psi0 must have shape (9,), got (8,)");
    let (_, m) = msg(unforced(&robot, &[], &[0.0; 9], &[0.0; 9]));
    assert_eq!(m, "t must have shape (n,) with n >= 1, got (0,)");
    // Zero dynamics of a robot with another number of modes.
    let other = Robot::new(RobotParams {
        n_modes: 3,
        ..Default::default()
    })
    .unwrap();
    let zd = ZeroDynamics::new(&other, [0.0, 1.0]).unwrap();
    let traj = Harmonic::cycloidal(Y0, YF, 10.0, 1).unwrap();
    let (e, m) =
        msg(HarmonicInverse::new(&robot, &zd, traj.clone(), TorqueModel::Linear).map(|_| ()));
    assert!(matches!(e, Error::DimensionMismatch { .. }));
    assert!(
        m.contains("4 elastic coordinates") && m.contains("got 6"),
        "{m}"
    );
    // A warm start from another grid.
    let zd = ZeroDynamics::new(&robot, [0.0, 1.0]).unwrap();
    let opt = NonlinearOptions {
        nodes: 64,
        ..Default::default()
    };
    let (_, m) = msg(nonlinear_stable_inverse(
        &robot,
        &zd,
        &OutputFamily::Harmonic(traj),
        &opt,
        Some((&[0.0; 4], &[0.0; 1])),
        None,
    )
    .map(|_| ()));
    assert_says(
        &m,
        "warm_start (from a solve on the same grid) must have shape rho (",
        "got 4 and 1 entries",
    );
}

#[test]
fn not_finite_names_the_entry() {
    let robot = paper();
    let mut psi = [0.0; 9];
    psi[3] = f64::NAN;
    let (e, m) = msg(robot.mass_matrix(&psi));
    assert!(matches!(e, Error::NotFinite { .. }));
    assert_eq!(m, "psi[3] must be finite, got NaN");
    let (_, m) = msg(ZeroDynamics::new(&robot, [0.0, f64::INFINITY]));
    assert_eq!(m, "y_ref[1] must be finite, got inf");
    let (_, m) = msg(Harmonic::new([0.0, f64::NAN], YF, 10.0, vec![[1.0, 1.0]]));
    assert_eq!(m, "y0[1] must be finite, got NaN");
    let (_, m) = msg(unforced(&robot, &[0.0, f64::NAN], &[0.0; 9], &[0.0; 9]));
    assert_eq!(m, "t[1] must be finite, got NaN");
    let zd = ZeroDynamics::new(&robot, [0.0, 1.0]).unwrap();
    let inv = HarmonicInverse::new(
        &robot,
        &zd,
        Harmonic::cycloidal(Y0, YF, 10.0, 1).unwrap(),
        TorqueModel::Nonlinear,
    )
    .unwrap();
    let (_, m) = msg(inv.evaluate(&[0.0, f64::NEG_INFINITY], false));
    assert_eq!(m, "t[1] must be finite, got -inf");
}

#[test]
fn not_hyperbolic_names_the_eigenvalue_also_for_tiny_damping() {
    for zeta in [0.0, 1e-12] {
        let robot = Robot::new(RobotParams {
            root_convention: RootConvention::Tangent,
            zeta,
            ..Default::default()
        })
        .unwrap();
        let t0 = std::time::Instant::now();
        let (e, m) = msg(ZeroDynamics::new(&robot, [0.0, 1.0]));
        assert!(t0.elapsed().as_secs_f64() < 1.0);
        match e {
            Error::NotHyperbolic { re, im, tol } => {
                assert!(re.abs() < 1e-9 * im.abs(), "{re} {im}");
                assert_eq!(tol, 1e-9);
            }
            other => panic!("unexpected {other}"),
        }
        assert!(
            m.starts_with("zero dynamics are not hyperbolic: eigenvalue "),
            "{m}"
        );
        assert!(m.contains("add damping or use the chord convention"), "{m}");
    }
    // A little more damping: a valid (all-stable) split, never a hang.
    let robot = Robot::new(RobotParams {
        root_convention: RootConvention::Tangent,
        zeta: 1e-6,
        ..Default::default()
    })
    .unwrap();
    let zd = ZeroDynamics::new(&robot, [0.0, 1.0]).unwrap();
    assert_eq!(zd.X_s.ncols() + zd.X_u.ncols(), 8);
}

#[test]
fn singular_mass_matrix_is_reported_not_divided_by() {
    let robot = paper();
    // Finite but absurd coordinates: the mass matrix overflows and is not SPD.
    let (e, m) = msg(robot.accelerations(&[1e200; 9], &[0.0; 9], &[0.0, 0.0]));
    assert!(matches!(e, Error::Singular { .. }), "{e}");
    assert_eq!(m, "mass matrix M(psi) is singular to working precision");
    let (e, m) = msg(robot.free_vibration_frequencies(&[1e200; 9]));
    assert!(matches!(e, Error::Singular { .. }), "{e}");
    assert!(m.ends_with("is singular to working precision"), "{m}");
}

#[test]
fn no_convergence_gives_the_residual_reached() {
    let robot = paper();
    let zd = ZeroDynamics::new(&robot, [(Y0[0] + YF[0]) / 2.0, (Y0[1] + YF[1]) / 2.0]).unwrap();
    let traj = Harmonic::cycloidal(Y0, YF, 12.24, 1).unwrap();
    let opt = NonlinearOptions {
        nodes: 200,
        tol: 1e-15,
        max_iter: 1,
        anderson: 0,
    };
    let (e, m) =
        msg(
            nonlinear_stable_inverse(&robot, &zd, &OutputFamily::Harmonic(traj), &opt, None, None)
                .map(|_| ()),
        );
    assert!(matches!(e, Error::NoConvergence { .. }));
    assert_says(
        &m,
        "nonlinear stable inversion did not converge: relative residual ",
        "after 1 iterations (tolerance 1.0e-15)",
    );
}

#[test]
fn integration_failures_give_the_time() {
    let robot = paper();
    let t = [0.0, 1.0, 2.0];
    let rest = [0.0; 9];
    let ff = Controller::feedforward(vec![0.0, 2.0], vec![1.0, 1.0, 1.0, 1.0]).unwrap();
    // The step limit.
    let opt = Rk45Options {
        max_steps: 20,
        ..Default::default()
    };
    let (e, m) = msg(simulate(
        &robot,
        &t,
        &rest,
        &rest,
        &ff,
        &Model::Nonlinear,
        &Method::Rk45(opt),
    ));
    match e {
        Error::Integration { t, .. } => assert!(t > 0.0 && t < 2.0, "t = {t}"),
        other => panic!("unexpected {other}"),
    }
    assert_says(
        &m,
        "integration failed at t = ",
        "more than 20 steps needed (max_steps)",
    );
    // Step-size collapse: velocities that make the dynamics absurdly fast.
    let (e, m) = msg(unforced(&robot, &t, &rest, &[1e150; 9]));
    assert!(matches!(e, Error::Integration { .. }), "{e}");
    assert!(m.starts_with("integration failed at t = 0: "), "{m}");
    // A torque of 1e12 N m with a fixed step: the state blows up, reported with its time.
    let big = Controller::feedforward(vec![0.0, 2.0], vec![1e12; 4]).unwrap();
    let (e, m) = msg(simulate(
        &robot,
        &t,
        &rest,
        &rest,
        &big,
        &Model::Nonlinear,
        &Method::Rk4 { step: 0.1 },
    ));
    match e {
        Error::Integration { t, .. } => assert!(t > 0.0 && t <= 2.0, "t = {t}"),
        other => panic!("unexpected {other}"),
    }
    assert!(m.starts_with("integration failed at t = "), "{m}");
}

#[test]
fn a_nan_time_in_a_table_gives_nan_not_a_panic() {
    let tab = Table::new("u", vec![0.0, 1.0, 2.0, 3.0], vec![0.0, 1.0, 2.0, 3.0], 1).unwrap();
    let mut o = [0.0];
    tab.eval(f64::NAN, &mut o);
    assert!(o[0].is_nan());
    let tab = tab
        .with_interpolation(Interpolation::Cubic { breaks: vec![] })
        .unwrap();
    tab.eval(f64::NAN, &mut o);
    assert!(o[0].is_nan());
}

/// Outputs past `MAX_OUTPUT_VALUES` are refused before anything is
/// integrated or allocated (issue 19): a 6-mode simulation at more times than
/// the cap allows, and 1000 states x 1e6 times. Only the times exist.
#[test]
fn outputs_past_the_memory_cap_are_refused_at_once() {
    use flexspace_rs::limits::MAX_OUTPUT_VALUES;
    use flexspace_rs::simulate::batch::simulate_many;
    use flexspace_rs::simulate::values_per_time;
    let robot = Robot::new(RobotParams {
        n_modes: 6,
        ..Default::default()
    })
    .unwrap();
    let nd = robot.n_dof();
    let m = MAX_OUTPUT_VALUES / values_per_time(nd) + 1;
    let t: Vec<f64> = (0..m).map(|i| i as f64 * 1e-3).collect();
    let rest = vec![0.0; nd];
    let method = Method::Rk45(Rk45Options::default());
    let start = std::time::Instant::now();
    let (e, msg_) = msg(simulate(
        &robot,
        &t,
        &rest,
        &rest,
        &Controller::Zero,
        &Model::Nonlinear,
        &method,
    ));
    assert!(matches!(e, Error::InvalidParameter { .. }));
    assert!(
        msg_.starts_with("t must be small enough for at most 268435456 output values (2 GiB), got"),
        "{msg_}"
    );
    assert!(
        msg_.contains(&format!("{m} times of 39 values each")),
        "{msg_}"
    );
    let n = 1000;
    let (psi0, dpsi0) = (vec![0.0; n * nd], vec![0.0; n * nd]);
    let (_, msg_) = msg(simulate_many(
        &robot,
        &t[..1_000_000],
        &psi0,
        &dpsi0,
        &[Controller::Zero],
        &Model::Nonlinear,
        &method,
    ));
    assert!(
        msg_.contains("1000 states x 1000000 times of 39 values each"),
        "{msg_}"
    );
    assert!(start.elapsed().as_secs_f64() < 1.0);
}
