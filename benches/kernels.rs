//! Criterion benchmarks of every Rust kernel, on the paper's robot (Table 1).
//!
//! `cargo bench --bench kernels` (add `-- <filter>` to run some). Inputs are
//! built outside the timed closures; results go through `black_box`. The
//! figures are recorded in BENCHMARKS.md.
#![allow(non_snake_case)]

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use flexspace_rs::family::harmonic::Harmonic;
use flexspace_rs::family::OutputFamily;
use flexspace_rs::inversion::{stable_inverse_many, HarmonicInverse, TorqueModel};
use flexspace_rs::simulate::batch::simulate_many;
use flexspace_rs::simulate::control::Controller;
use flexspace_rs::simulate::integrate::{rk4, Rk45Options};
use flexspace_rs::simulate::{simulate, Method, Model, RobotOde};
use flexspace_rs::zero_dynamics::ZeroDynamics;
use flexspace_rs::{Robot, RobotParams};

const DEG: f64 = std::f64::consts::PI / 180.0;
const Y0: [f64; 2] = [-45.0 * DEG, 45.0 * DEG];
const YF: [f64; 2] = [40.0 * DEG, 140.0 * DEG];

/// The "lively" state the Python benchmark uses too: the arm at y = Y0, both
/// links bent and every joint and mode moving.
fn lively() -> (Vec<f64>, Vec<f64>) {
    let psi = vec![
        0.0,
        0.0,
        0.0,
        -45.0 * DEG,
        90.0 * DEG,
        0.05,
        -0.01,
        0.04,
        0.01,
    ];
    let dpsi = vec![0.0, 0.0, 0.0, 0.3, -0.4, 0.1, 0.05, -0.1, 0.02];
    (psi, dpsi)
}

fn dynamics(c: &mut Criterion) {
    let robot = Robot::new(RobotParams::default()).unwrap();
    let (psi, dpsi) = lively();
    let u = [1.5, -0.7];
    c.bench_function("mass_matrix", |b| {
        b.iter(|| black_box(robot.mass_matrix(black_box(&psi)).unwrap()))
    });
    c.bench_function("bias_forces", |b| {
        b.iter(|| {
            black_box(
                robot
                    .bias_forces(black_box(&psi), black_box(&dpsi))
                    .unwrap(),
            )
        })
    });
    c.bench_function("accelerations", |b| {
        b.iter(|| {
            black_box(
                robot
                    .accelerations(black_box(&psi), black_box(&dpsi), black_box(&u))
                    .unwrap(),
            )
        })
    });
}

fn integration(c: &mut Criterion) {
    let robot = Robot::new(RobotParams::default()).unwrap();
    let (psi, dpsi) = lively();
    let mut y0 = psi.clone();
    y0.extend_from_slice(&dpsi);
    let h = 1e-3;
    let ctrl = Controller::Zero;
    let mut ode = RobotOde::new(&robot, &ctrl, &Model::Nonlinear).unwrap();
    c.bench_function("rk4_step", |b| {
        b.iter(|| black_box(rk4(&mut ode, black_box(&[0.0, h]), black_box(&y0), h).unwrap()))
    });
    let t: Vec<f64> = (0..=300).map(|i| i as f64 * 0.1).collect();
    let method = Method::Rk45(Rk45Options {
        rtol: 1e-8,
        atol: 1e-10,
        ..Default::default()
    });
    let mut g = c.benchmark_group("simulation");
    g.sample_size(20);
    g.bench_function("rk45_30s_rtol1e-8", |b| {
        b.iter(|| {
            black_box(
                simulate(
                    &robot,
                    black_box(&t),
                    &psi,
                    &dpsi,
                    &ctrl,
                    &Model::Nonlinear,
                    &method,
                )
                .unwrap(),
            )
        })
    });
    g.finish();
}

fn inversion(c: &mut Criterion) {
    let robot = Robot::new(RobotParams::default()).unwrap();
    let mid = [(Y0[0] + YF[0]) / 2.0, (Y0[1] + YF[1]) / 2.0];
    c.bench_function("zero_dynamics", |b| {
        b.iter(|| black_box(ZeroDynamics::new(&robot, black_box(mid)).unwrap()))
    });
    let zd = ZeroDynamics::new(&robot, mid).unwrap();
    let tf = 12.24;
    let traj = Harmonic::new(Y0, YF, tf, vec![[0.9, 1.2], [0.25, -0.35], [-0.15, 0.15]]).unwrap();
    let (a, b_) = HarmonicInverse::new(&robot, &zd, traj.clone(), TorqueModel::Nonlinear)
        .unwrap()
        .horizon();
    let m = 2000;
    let t: Vec<f64> = (0..m)
        .map(|i| a + (b_ - a) * i as f64 / (m - 1) as f64)
        .collect();
    let mut g = c.benchmark_group("stable_inverse_2000");
    for (name, derivatives) in [("values", false), ("with_derivatives", true)] {
        g.bench_function(name, |b| {
            b.iter(|| {
                let inv = HarmonicInverse::new(
                    &robot,
                    &zd,
                    black_box(traj.clone()),
                    TorqueModel::Nonlinear,
                )
                .unwrap();
                black_box(inv.evaluate(black_box(&t), derivatives).unwrap())
            })
        });
    }
    g.finish();
}

/// The batches against the loops of single calls (the speed-up on this machine's cores).
fn batches(c: &mut Criterion) {
    let robot = Robot::new(RobotParams::default()).unwrap();
    let (psi, dpsi) = lively();
    let n = 16;
    let (mut psi0, mut dpsi0) = (Vec::new(), Vec::new());
    for i in 0..n {
        let mut p = psi.clone();
        p[5] += 0.002 * i as f64;
        psi0.extend_from_slice(&p);
        dpsi0.extend_from_slice(&dpsi);
    }
    let nd = robot.n_dof();
    let t: Vec<f64> = (0..=50).map(|i| i as f64 * 0.1).collect();
    let method = Method::Rk45(Rk45Options::default());
    let ctrl = [Controller::Zero];
    let mut g = c.benchmark_group("batch_16_simulations_5s");
    g.sample_size(10);
    g.bench_function("loop", |b| {
        b.iter(|| {
            for i in 0..n {
                black_box(
                    simulate(
                        &robot,
                        &t,
                        &psi0[i * nd..(i + 1) * nd],
                        &dpsi0[i * nd..(i + 1) * nd],
                        &ctrl[0],
                        &Model::Nonlinear,
                        &method,
                    )
                    .unwrap(),
                );
            }
        })
    });
    g.bench_function("simulate_many", |b| {
        b.iter(|| {
            black_box(
                simulate_many(&robot, &t, &psi0, &dpsi0, &ctrl, &Model::Nonlinear, &method)
                    .unwrap(),
            )
        })
    });
    g.finish();
    let mid = [(Y0[0] + YF[0]) / 2.0, (Y0[1] + YF[1]) / 2.0];
    let zd = ZeroDynamics::new(&robot, mid).unwrap();
    let c0 = vec![[0.9, 1.2], [0.25, -0.35], [-0.15, 0.15]];
    let items: Vec<(&ZeroDynamics, OutputFamily)> = (0..n)
        .map(|i| {
            (
                &zd,
                OutputFamily::Harmonic(
                    Harmonic::new(Y0, YF, 10.0 + 0.25 * i as f64, c0.clone()).unwrap(),
                ),
            )
        })
        .collect();
    let ts: Vec<f64> = (0..2000).map(|i| -1.5 + 17.0 * i as f64 / 1999.0).collect();
    let mut g = c.benchmark_group("batch_16_inverses_2000_derivatives");
    g.sample_size(10);
    g.bench_function("loop", |b| {
        b.iter(|| {
            for (z, family) in &items {
                let OutputFamily::Harmonic(tr) = family else {
                    unreachable!()
                };
                let inv =
                    HarmonicInverse::new(&robot, z, tr.clone(), TorqueModel::Nonlinear).unwrap();
                black_box(inv.evaluate(&ts, true).unwrap());
            }
        })
    });
    g.bench_function("stable_inverse_many", |b| {
        b.iter(|| {
            black_box(
                stable_inverse_many(&robot, &items, &ts, TorqueModel::Nonlinear, true).unwrap(),
            )
        })
    });
    g.finish();
}

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
}

criterion_group! {
    name = kernels;
    config = config();
    targets = dynamics, integration, inversion, batches
}
criterion_main!(kernels);
