//! Physics the equations of motion must obey (MODEL.md Sec. 4).
#![allow(non_snake_case)]

use flexspace_rs::simulate::control::Controller;
use flexspace_rs::simulate::integrate::Rk45Options;
use flexspace_rs::simulate::{simulate, Flight, Method, Model};
use flexspace_rs::{Robot, RobotParams, RootConvention};
use nalgebra::DMatrix;

/// A small deterministic generator, so the tests need no extra crates.
struct Lcg(u64);
impl Lcg {
    fn uniform(&mut self, a: f64, b: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        a + (b - a) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
    fn state(&mut self, nd: usize, scale_q: f64) -> Vec<f64> {
        (0..nd)
            .map(|i| match i {
                0 | 1 => self.uniform(-1.0, 1.0),
                2..=4 => self.uniform(-3.0, 3.0),
                _ => self.uniform(-scale_q, scale_q),
            })
            .collect()
    }
}

/// The nonlinear robot under `ctrl` integrated by RK45 at `(rtol, atol)`.
fn nonlinear_flight(
    robot: &Robot,
    t: &[f64],
    psi0: &[f64],
    dpsi0: &[f64],
    ctrl: &Controller,
    (rtol, atol): (f64, f64),
) -> Flight {
    let opt = Rk45Options {
        rtol,
        atol,
        ..Default::default()
    };
    simulate(
        robot,
        t,
        psi0,
        dpsi0,
        ctrl,
        &Model::Nonlinear,
        &Method::Rk45(opt),
    )
    .unwrap()
}

fn robots() -> Vec<Robot> {
    let mut out = vec![Robot::new(RobotParams::default()).unwrap()];
    let tangent = RobotParams {
        root_convention: RootConvention::Tangent,
        ..Default::default()
    };
    out.push(Robot::new(tangent).unwrap());
    // Every parameter off the paper's.
    let mut odd = RobotParams::default();
    (odd.link_length, odd.link_density, odd.link_EI) = ([3.0, 6.5], [0.5, 0.1], [300.0, 80.0]);
    (odd.tip_mass, odd.hub_inertia, odd.mount_offset) = ([0.4, 1.2], [3.0, 7.0], [-0.7, 1.3]);
    (odd.station_mass, odd.station_inertia) = (50.0, 90.0);
    (odd.n_modes, odd.zeta, odd.root_convention) = (3, 0.0, RootConvention::Tangent);
    out.push(Robot::new(odd).unwrap());
    out
}

#[test]
fn mass_matrix_is_spd_with_total_mass_on_the_translation_diagonal() {
    let mut rng = Lcg(1);
    for robot in robots() {
        for _ in 0..50 {
            let psi = rng.state(robot.n_dof(), 0.3);
            let M = robot.mass_matrix(&psi).unwrap();
            assert!((&M - M.transpose()).amax() < 1e-12);
            let eig = M.clone().symmetric_eigenvalues();
            assert!(eig.min() > 0.0, "not positive definite: {eig}");
            let m = robot.params.total_mass();
            assert!((M[(0, 0)] - m).abs() < 1e-10 && (M[(1, 1)] - m).abs() < 1e-10);
            assert!(M[(0, 1)].abs() < 1e-12);
        }
    }
    let paper = Robot::new(RobotParams::default()).unwrap();
    assert!((paper.mass_matrix(&[0.0; 9]).unwrap()[(0, 0)] - 332.2).abs() < 1e-12);
}

#[test]
fn bias_forces_equal_the_christoffel_form_of_finite_differences_of_M() {
    let mut rng = Lcg(2);
    for robot in robots() {
        let nd = robot.n_dof();
        for _ in 0..5 {
            let psi = rng.state(nd, 0.3);
            let dpsi = rng.state(nd, 0.5);
            let h = 1e-6;
            // dM[k] = dM/dpsi_k by central differences.
            let dM: Vec<DMatrix<f64>> = (0..nd)
                .map(|k| {
                    let (mut p, mut m) = (psi.clone(), psi.clone());
                    p[k] += h;
                    m[k] -= h;
                    (robot.mass_matrix(&p).unwrap() - robot.mass_matrix(&m).unwrap()) / (2.0 * h)
                })
                .collect();
            let H = robot.bias_forces(&psi, &dpsi).unwrap();
            for i in 0..nd {
                let mut c = 0.0;
                for j in 0..nd {
                    for k in 0..nd {
                        c += (dM[k][(i, j)] - 0.5 * dM[i][(j, k)]) * dpsi[j] * dpsi[k];
                    }
                }
                assert!(
                    (H[i] - c).abs() < 1e-6 * (1.0 + c.abs()),
                    "H[{i}] = {} vs Christoffel {c}",
                    H[i]
                );
            }
            // T = 1/2 dpsi^T M dpsi.
            let M = robot.mass_matrix(&psi).unwrap();
            let d = nalgebra::DVector::from_column_slice(&dpsi);
            let T = robot.kinetic_energy(&psi, &dpsi).unwrap();
            assert!((T - 0.5 * d.dot(&(M * &d))).abs() < 1e-12 * T.max(1.0));
        }
    }
}

#[test]
fn inverse_and_forward_dynamics_agree() {
    let mut rng = Lcg(3);
    for robot in robots() {
        let nd = robot.n_dof();
        let psi = rng.state(nd, 0.2);
        let dpsi = rng.state(nd, 0.4);
        let u = [rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0)];
        let dd = robot.accelerations(&psi, &dpsi, &u).unwrap();
        let f = robot.inverse_dynamics(&psi, &dpsi, dd.as_slice()).unwrap();
        let bu = robot.input_matrix() * nalgebra::DVector::from_column_slice(&u);
        let scale = robot.mass_matrix(&psi).unwrap().amax() * dd.amax();
        assert!(
            (&f - &bu).amax() < 1e-12 * scale,
            "{} (scale {scale})",
            (f - bu).amax()
        );
    }
}

fn total_energy(robot: &Robot, psi: &[f64], dpsi: &[f64]) -> f64 {
    robot.kinetic_energy(psi, dpsi).unwrap() + robot.potential_energy(psi).unwrap()
}

#[test]
fn energy_is_conserved_without_input_and_damping() {
    let mut rng = Lcg(4);
    for convention in [RootConvention::Chord, RootConvention::Tangent] {
        let robot = Robot::new(RobotParams {
            zeta: 0.0,
            root_convention: convention,
            ..Default::default()
        })
        .unwrap();
        let nd = robot.n_dof();
        let psi0 = rng.state(nd, 0.05);
        let dpsi0: Vec<f64> = rng.state(nd, 0.05).iter().map(|v| 0.1 * v).collect();
        let t: Vec<f64> = (0..=40).map(|i| i as f64 * 0.5).collect();
        let sim = nonlinear_flight(&robot, &t, &psi0, &dpsi0, &Controller::Zero, (1e-11, 1e-13));
        let e0 = total_energy(&robot, &psi0, &dpsi0);
        for (i, ti) in t.iter().enumerate() {
            let e = total_energy(
                &robot,
                &sim.psi[i * nd..(i + 1) * nd],
                &sim.dpsi[i * nd..(i + 1) * nd],
            );
            assert!(
                ((e - e0) / e0).abs() < 1e-8,
                "{convention:?} t={}: relative drift {}",
                ti,
                (e - e0) / e0
            );
        }
    }
}

#[test]
fn momenta_and_centre_of_mass_are_conserved_under_torques_from_rest() {
    for robot in robots() {
        let nd = robot.n_dof();
        let mut psi0 = vec![0.0; nd];
        psi0[3] = -0.7;
        psi0[4] = 1.5;
        let dpsi0 = vec![0.0; nd];
        let tt: Vec<f64> = (0..=100).map(|i| i as f64 * 0.1).collect();
        let u: Vec<f64> = tt
            .iter()
            .flat_map(|&t| [3.0 * (0.9 * t).sin(), -2.0 * (1.7 * t).cos()])
            .collect();
        let ctrl = Controller::feedforward(tt.clone(), u).unwrap();
        let sim = nonlinear_flight(&robot, &tt, &psi0, &dpsi0, &ctrl, (1e-10, 1e-12));
        let c0 = robot.center_of_mass(&psi0).unwrap();
        let mut moved = 0.0f64;
        for i in 0..tt.len() {
            let psi = &sim.psi[i * nd..(i + 1) * nd];
            let dpsi = &sim.dpsi[i * nd..(i + 1) * nd];
            let p = robot.linear_momentum(psi, dpsi).unwrap();
            let l = robot.angular_momentum(psi, dpsi).unwrap();
            let c = robot.center_of_mass(psi).unwrap();
            assert!(p[0].abs() < 1e-8 && p[1].abs() < 1e-8, "p = {p:?}");
            assert!(l.abs() < 1e-7, "L = {l}");
            assert!((c[0] - c0[0]).abs() < 1e-9 && (c[1] - c0[1]).abs() < 1e-9);
            moved = moved.max(psi[0].abs() + psi[2].abs());
        }
        // The arm really did move the station: conservation was not trivial.
        assert!(moved > 1e-3, "the station did not move: {moved}");
    }
}

#[test]
fn paper_station_displacement_from_centre_of_mass_conservation() {
    // MODEL.md Sec. 1: from y = (-45, 45) deg to (40, 140) deg with q = 0 and
    // th0 held at zero, the station ends at (+0.0339, +0.0118) m.
    let robot = Robot::new(RobotParams::default()).unwrap();
    let deg = std::f64::consts::PI / 180.0;
    let mut a = vec![0.0; 9];
    a[3] = -45.0 * deg;
    a[4] = 90.0 * deg;
    let mut b = vec![0.0; 9];
    b[3] = 40.0 * deg;
    b[4] = 100.0 * deg;
    let ca = robot.center_of_mass(&a).unwrap();
    let cb = robot.center_of_mass(&b).unwrap();
    // The station's shift that brings the centre of mass back: r0 -> r0 - (cb - ca).
    let (x0, y0) = (-(cb[0] - ca[0]), -(cb[1] - ca[1]));
    // By hand: the arm's first moment about joint 1 is
    // (rho l^2/2 + m_e1 l + rho l^2 + m_e2 l) e(a1) + (rho l^2/2 + m_e2 l) e(a2) = 8.5 e(a1) + 3 e(a2).
    let e = |a: f64| [-(a * deg).sin(), (a * deg).cos()];
    let (e1a, e1b, e2a, e2b) = (e(-45.0), e(40.0), e(45.0), e(140.0));
    let hand = [
        -(8.5 * (e1b[0] - e1a[0]) + 3.0 * (e2b[0] - e2a[0])) / 332.2,
        -(8.5 * (e1b[1] - e1a[1]) + 3.0 * (e2b[1] - e2a[1])) / 332.2,
    ];
    assert!(
        (x0 - hand[0]).abs() < 1e-14 && (y0 - hand[1]).abs() < 1e-14,
        "{x0} {y0} vs {hand:?}"
    );
    // The paper prints four decimals (x0 = 0.03396 appears truncated to 0.0339).
    assert!((x0 - 0.0339).abs() < 1e-4, "x0 = {x0}");
    assert!((y0 - 0.0118).abs() < 1e-4, "y0 = {y0}");
}

#[test]
fn both_conventions_differ_only_through_link_1_tip_slope() {
    let chord = Robot::new(RobotParams::default()).unwrap();
    let tangent = Robot::new(RobotParams {
        root_convention: RootConvention::Tangent,
        ..Default::default()
    })
    .unwrap();
    let mut psi = vec![0.0, 0.0, 0.1, -0.5, 1.2, 0.0, 0.0, 0.02, -0.01];
    let (mc, mt) = (
        chord.mass_matrix(&psi).unwrap(),
        tangent.mass_matrix(&psi).unwrap(),
    );
    // With q1 = 0 the geometry is the same, but M differs in the q1 columns.
    assert!(
        (chord.center_of_mass(&psi).unwrap()[0] - tangent.center_of_mass(&psi).unwrap()[0]).abs()
            < 1e-15
    );
    assert!(
        (mc.view((0, 0), (5, 5)).into_owned() - mt.view((0, 0), (5, 5)).into_owned()).amax()
            < 1e-12
    );
    assert!((mc[(5, 4)] - mt[(5, 4)]).abs() > 1e-3);
    // A tangent robot's link 2 turns with link 1's tip slope: the tip shifts.
    psi[5] = 0.05;
    let dc = chord.center_of_mass(&psi).unwrap();
    let dt = tangent.center_of_mass(&psi).unwrap();
    assert!((dc[0] - dt[0]).abs() > 1e-5);
}

#[test]
fn bad_states_are_refused_with_the_argument_named() {
    let robot = Robot::new(RobotParams::default()).unwrap();
    let e = robot.mass_matrix(&[0.0; 7]).unwrap_err().to_string();
    assert!(
        e.contains("psi") && e.contains("(9,)") && e.contains("(7,)"),
        "{e}"
    );
    let mut psi = [0.0; 9];
    psi[4] = f64::NAN;
    assert!(robot
        .mass_matrix(&psi)
        .unwrap_err()
        .to_string()
        .contains("psi[4]"));
    assert!(robot
        .accelerations(&[0.0; 9], &[0.0; 9], &[0.0; 3])
        .unwrap_err()
        .to_string()
        .contains("u"));
}

#[test]
fn free_vibration_frequencies_are_the_elastic_eigenvalues_of_m_inverse_k() {
    // Independent route: the nonzero eigenvalues of M^-1 K over all 9 coordinates
    // (the 5 rigid ones are zero) are the squared frequencies.
    for robot in robots() {
        let nd = robot.n_dof();
        let mut psi = vec![0.0; nd];
        psi[3] = -45f64.to_radians();
        psi[4] = 90f64.to_radians();
        let w = robot.free_vibration_frequencies(&psi).unwrap();
        assert_eq!(w.len(), nd - 5);
        let M = robot.mass_matrix(&psi).unwrap();
        let A = M.try_inverse().unwrap() * robot.stiffness_matrix();
        let mut lam: Vec<f64> = A
            .complex_eigenvalues()
            .iter()
            .map(|z| z.re)
            .filter(|&l| l > 1e-9)
            .collect();
        lam.sort_by(|a, b| a.total_cmp(b));
        assert_eq!(lam.len(), w.len());
        for (l, w) in lam.iter().zip(&w) {
            assert!((l.sqrt() - w).abs() < 1e-9 * w, "{} vs {w}", l.sqrt());
        }
    }
}
