//! The zero dynamics (MODEL.md Sec. 5) and the closed-form stable inverse (Sec. 6).
#![allow(non_snake_case)]

mod common;
use common::assert_matches_quadrature;
use flexspace_rs::family::harmonic::Harmonic;
use flexspace_rs::inversion::{HarmonicInverse, TorqueModel};
use flexspace_rs::zero_dynamics::ZeroDynamics;
use flexspace_rs::{Error, Robot, RobotParams, RootConvention};
use nalgebra::{DMatrix, DVector};

const DEG: f64 = std::f64::consts::PI / 180.0;
const Y0: [f64; 2] = [-45.0 * DEG, 45.0 * DEG];
const YF: [f64; 2] = [40.0 * DEG, 140.0 * DEG];

fn midpoint() -> [f64; 2] {
    [(Y0[0] + YF[0]) / 2.0, (Y0[1] + YF[1]) / 2.0]
}

fn paper() -> (Robot, ZeroDynamics) {
    let robot = Robot::new(RobotParams::default()).unwrap();
    let zd = ZeroDynamics::new(&robot, midpoint()).unwrap();
    (robot, zd)
}

#[test]
fn paper_zero_dynamics_split_four_and_four_also_undamped() {
    for zeta in [0.01, 0.0] {
        let robot = Robot::new(RobotParams {
            zeta,
            ..Default::default()
        })
        .unwrap();
        for y in [Y0, midpoint(), YF] {
            let zd = ZeroDynamics::new(&robot, y).unwrap();
            let ns = zd.eigenvalues.iter().filter(|z| z.re < 0.0).count();
            assert_eq!((ns, 8 - ns), (4, 4), "zeta {zeta}: {:?}", zd.eigenvalues);
            assert_eq!((zd.X_s.ncols(), zd.X_u.ncols()), (4, 4));
        }
    }
}

#[test]
fn tangent_convention_without_damping_is_not_hyperbolic() {
    let robot = Robot::new(RobotParams {
        zeta: 0.0,
        root_convention: RootConvention::Tangent,
        ..Default::default()
    })
    .unwrap();
    match ZeroDynamics::new(&robot, midpoint()) {
        Err(Error::NotHyperbolic { re, im, .. }) => {
            assert!(re.abs() < 1e-6 && im.abs() > 0.01, "{re} {im}")
        }
        other => panic!("expected NotHyperbolic, got {other:?}"),
    }
}

#[test]
fn invariant_bases_are_invariant_and_decouple() {
    let (_, zd) = paper();
    let r_s = (&zd.A * &zd.X_s - &zd.X_s * &zd.J_s).amax();
    let r_u = (&zd.A * &zd.X_u - &zd.X_u * &zd.J_u).amax();
    assert!(
        r_s < 1e-10 * zd.A.amax() && r_u < 1e-10 * zd.A.amax(),
        "{r_s} {r_u}"
    );
    // J_s's eigenvalues are exactly A's stable ones.
    let es = flexspace_rs::linalg::spectral::eigenvalues(&zd.J_s).unwrap();
    assert!(es.iter().all(|z| z.re < 0.0));
    let X = DMatrix::from_columns(
        &zd.X_s
            .column_iter()
            .chain(zd.X_u.column_iter())
            .collect::<Vec<_>>(),
    );
    let back = X.columns(0, 4) * &zd.B_s + X.columns(4, 4) * &zd.B_u;
    assert!((back - &zd.B_z).amax() < 1e-12 * zd.B_z.amax());
}

fn sample_coeffs() -> Vec<[f64; 2]> {
    vec![[0.9, 1.2], [0.25, -0.35], [-0.15, 0.15]]
}

/// Composite Gauss-Legendre quadrature of (11)-(12) in real time, independent of
/// the closed forms: q~1(t) = int_0^t e^{J_s (t - tau)} B_s y''(tau) dtau and
/// q~2(t) = -int_t^tf e^{J_u (t - tau)} B_u y''(tau) dtau.
fn quadrature(zd: &ZeroDynamics, tr: &Harmonic, t: f64) -> (DVector<f64>, DVector<f64>) {
    let (x, w) = flexspace_rs::model::modes::gauss_legendre(20);
    let integrate = |a: f64, b: f64, J: &DMatrix<f64>, B: &DMatrix<f64>| -> DVector<f64> {
        let mut acc = DVector::zeros(J.nrows());
        if b <= a {
            return acc;
        }
        let panels = 200;
        let h = (b - a) / panels as f64;
        for p in 0..panels {
            for (xi, wi) in x.iter().zip(&w) {
                let tau = a + h * (p as f64 + 0.5 * (xi + 1.0));
                let dd = tr.sample(tau).ddy;
                acc += (J * (t - tau)).exp() * B * DVector::from_column_slice(&dd) * (0.5 * h * wi);
            }
        }
        acc
    };
    let q1 = integrate(0.0, t.clamp(0.0, tr.tf), &zd.J_s, &zd.B_s);
    let q2 = -integrate(t.clamp(0.0, tr.tf), tr.tf, &zd.J_u, &zd.B_u);
    (q1, q2)
}

#[test]
fn closed_forms_agree_with_quadrature_of_11_12() {
    let (robot, zd) = paper();
    let tr = Harmonic::new(Y0, YF, 12.24, sample_coeffs()).unwrap();
    let inv = HarmonicInverse::new(&robot, &zd, tr.clone(), TorqueModel::Nonlinear).unwrap();
    for &t in &[-7.0, -0.5, 0.0, 0.9, 3.3, 6.12, 10.0, 12.24, 13.0, 20.0] {
        let (a, b) = inv.decoupled(t);
        let (qa, qb) = quadrature(&zd, &tr, t);
        assert_matches_quadrature(t, (&a, &b), (&qa, &qb));
    }
    let (a0, _) = inv.decoupled(0.0);
    let (_, b1) = inv.decoupled(12.24);
    assert!(a0.amax() < 1e-14 && b1.amax() < 1e-14);
}

#[test]
fn inverse_satisfies_8_and_is_continuous_at_both_ends() {
    let (robot, zd) = paper();
    let tf = 12.24;
    let tr = Harmonic::new(Y0, YF, tf, sample_coeffs()).unwrap();
    let inv = HarmonicInverse::new(&robot, &zd, tr, TorqueModel::Nonlinear).unwrap();
    let h = 1e-5;
    let ts: Vec<f64> = vec![-3.0, 2.0, 5.5, 11.0, 15.0];
    let mut all = vec![];
    for &t in &ts {
        all.extend_from_slice(&[t - h, t, t + h]);
    }
    let s = inv.evaluate(&all, false).unwrap();
    let nq = 4;
    for (k, tk) in ts.iter().enumerate() {
        let row = |a: &Vec<f64>, i: usize| DVector::from_column_slice(&a[i * nq..(i + 1) * nq]);
        let (i0, i1, i2) = (3 * k, 3 * k + 1, 3 * k + 2);
        let dq_fd = (row(&s.q, i2) - row(&s.q, i0)) / (2.0 * h);
        let ddq_fd = (row(&s.dq, i2) - row(&s.dq, i0)) / (2.0 * h);
        let scale = row(&s.ddq, i1).amax().max(1e-6);
        assert!(
            (dq_fd - row(&s.dq, i1)).amax() < 1e-7 * (1.0 + row(&s.dq, i1).amax()),
            "dq at {}",
            tk
        );
        assert!(
            (ddq_fd - row(&s.ddq, i1)).amax() < 1e-6 * (1.0 + scale),
            "ddq at {}",
            tk
        );
    }
    // Continuity of q and q' across s = 0 and s = 1.
    for t in [0.0, tf] {
        let e = 1e-9;
        let s = inv.evaluate(&[t - e, t + e], false).unwrap();
        for j in 0..nq {
            assert!(
                (s.q[j] - s.q[nq + j]).abs() < 1e-9 && (s.dq[j] - s.dq[nq + j]).abs() < 1e-8,
                "jump at {t}"
            );
        }
    }
}

#[test]
fn coefficient_derivatives_agree_with_finite_differences() {
    let (robot, zd) = paper();
    let tf = 12.0;
    let c0 = sample_coeffs();
    let times: Vec<f64> = vec![-4.0, 1.0, 6.0, 11.5, 14.0];
    for torque in [TorqueModel::Nonlinear, TorqueModel::Linear] {
        let base = HarmonicInverse::new(
            &robot,
            &zd,
            Harmonic::new(Y0, YF, tf, c0.clone()).unwrap(),
            torque,
        )
        .unwrap();
        let s = base.evaluate(&times, true).unwrap();
        let nc = 6;
        for j in 0..nc {
            // Perturb c[i][k] and keep the column sum by moving c[(i+1)%n][k] the other way:
            // the derivative along that direction is column j minus column j'.
            let (i, k) = (j / 2, j % 2);
            let i2 = (i + 1) % 3;
            let jj = 2 * i2 + k;
            let eps = 1e-6;
            let mut cp = c0.clone();
            let mut cm = c0.clone();
            cp[i][k] += eps;
            cp[i2][k] -= eps;
            cm[i][k] -= eps;
            cm[i2][k] += eps;
            let sp =
                HarmonicInverse::new(&robot, &zd, Harmonic::new(Y0, YF, tf, cp).unwrap(), torque)
                    .unwrap()
                    .evaluate(&times, false)
                    .unwrap();
            let sm =
                HarmonicInverse::new(&robot, &zd, Harmonic::new(Y0, YF, tf, cm).unwrap(), torque)
                    .unwrap()
                    .evaluate(&times, false)
                    .unwrap();
            let check =
                |name: &str, width: usize, plus: &Vec<f64>, minus: &Vec<f64>, d: &Vec<f64>| {
                    for r in 0..times.len() {
                        for w in 0..width {
                            let fd = (plus[r * width + w] - minus[r * width + w]) / (2.0 * eps);
                            let an = d[(r * width + w) * nc + j] - d[(r * width + w) * nc + jj];
                            assert!(
                                (fd - an).abs() < 1e-6 * (1.0 + an.abs()),
                                "{name}[{r},{w}] c{j}: fd {fd} vs {an} ({torque:?})"
                            );
                        }
                    }
                };
            check("q", 4, &sp.q, &sm.q, &s.dq_dc);
            check("v", 3, &sp.v, &sm.v, &s.dv_dc);
            check("dv", 3, &sp.dv, &sm.dv, &s.ddv_dc);
            check("u", 2, &sp.u, &sm.u, &s.du_dc);
        }
    }
}

#[test]
fn station_follows_momentum_and_ends_at_its_trajectory_independent_value() {
    let (robot, zd) = paper();
    let tf = 12.24;
    let tr = Harmonic::cycloidal(Y0, YF, tf, 3).unwrap();
    let inv = HarmonicInverse::new(&robot, &zd, tr, TorqueModel::Nonlinear).unwrap();
    let (_, t_end) = inv.horizon();
    let s = inv.evaluate(&[t_end], false).unwrap();
    let dy = DVector::from_column_slice(&[YF[0] - Y0[0], YF[1] - Y0[1]]);
    let v_end = &zd.S_y * dy;
    for k in 0..3 {
        assert!(
            (s.v[k] - v_end[k]).abs() < 1e-8,
            "v[{k}] = {} vs {}",
            s.v[k],
            v_end[k]
        );
    }
    // The linearized station ends close to the nonlinear centre-of-mass figure
    // of MODEL.md Sec. 1 (x0 ~ 0.0331 m, y0 ~ 0.0111 m with th0 free).
    assert!(
        (s.v[0] - 0.0331).abs() < 3e-3 && (s.v[1] - 0.0111).abs() < 3e-3,
        "{:?}",
        &s.v
    );
}

/// An inverse built once and evaluated in pieces (the planner's survey rounds)
/// gives exactly the numbers of one `stable_inverse` call at all the times.
#[test]
fn a_prepared_inverse_evaluated_in_pieces_equals_one_call() {
    use flexspace_rs::family::OutputFamily;
    use flexspace_rs::inversion::{stable_inverse, PreparedInverse};
    let (robot, zd) = paper();
    let tf = 11.3;
    let family = OutputFamily::Harmonic(Harmonic::new(Y0, YF, tf, sample_coeffs()).unwrap());
    let t: Vec<f64> = (0..90).map(|i| -4.0 + 0.2 * i as f64).collect();
    for (torque, derivatives) in [(TorqueModel::Nonlinear, true), (TorqueModel::Linear, false)] {
        let one = stable_inverse(&robot, &zd, &family, &t, torque, derivatives).unwrap();
        let prepared = PreparedInverse::new(&robot, &zd, &family, torque).unwrap();
        let (a, b) = (
            prepared.evaluate(&t[..37], derivatives).unwrap(),
            prepared.evaluate(&t[37..], derivatives).unwrap(),
        );
        for (whole, first, second) in [
            (&one.q, &a.q, &b.q),
            (&one.u, &a.u, &b.u),
            (&one.dv, &a.dv, &b.dv),
            (&one.du_dc, &a.du_dc, &b.du_dc),
        ] {
            assert_eq!(whole, &[first.as_slice(), second.as_slice()].concat());
        }
        assert_eq!((a.t.as_slice(), a.horizon), (&t[..37], one.horizon));
    }
    // The planner's stacked groups: q, v, v' with their columns alone (no
    // torque computed) are the same numbers as the full inverse's.
    use flexspace_rs::survey::{group_signals, Group};
    let one = stable_inverse(&robot, &zd, &family, &t, TorqueModel::Linear, true).unwrap();
    let (nq, p) = (one.n_q, one.n_c);
    for groups in [
        vec![Group::Q, Group::V, Group::Dv],
        vec![Group::Q, Group::U, Group::V, Group::Dv],
    ] {
        let (v, d) =
            group_signals(&robot, &zd, &family, TorqueModel::Linear, &t, &groups, true).unwrap();
        let k: usize = groups.iter().map(|g| g.width(nq)).sum();
        assert_eq!((v.len(), d.len()), (t.len() * k, t.len() * k * p));
        for l in 0..t.len() {
            let mut want = one.q[l * nq..(l + 1) * nq].to_vec();
            let mut want_d = one.dq_dc[l * nq * p..(l + 1) * nq * p].to_vec();
            if groups.contains(&Group::U) {
                want.extend_from_slice(&one.u[2 * l..2 * l + 2]);
                want_d.extend_from_slice(&one.du_dc[2 * l * p..(2 * l + 2) * p]);
            }
            want.extend_from_slice(&one.v[3 * l..3 * l + 3]);
            want.extend_from_slice(&one.dv[3 * l..3 * l + 3]);
            want_d.extend_from_slice(&one.dv_dc[3 * l * p..(3 * l + 3) * p]);
            want_d.extend_from_slice(&one.ddv_dc[3 * l * p..(3 * l + 3) * p]);
            assert_eq!(
                &v[l * k..(l + 1) * k],
                want.as_slice(),
                "values at t = {}",
                t[l]
            );
            assert_eq!(
                &d[l * k * p..(l + 1) * k * p],
                want_d.as_slice(),
                "columns at t = {}",
                t[l]
            );
        }
    }
    // Its preconditions are its own: zero dynamics of another robot are refused.
    let other = Robot::new(RobotParams {
        tip_mass: [1.0, 1.0],
        ..Default::default()
    })
    .unwrap();
    assert!(PreparedInverse::new(&other, &zd, &family, TorqueModel::Linear).is_err());
}

/// The inverse keeps the part of each (zero dynamics, tf, dy, harmonics)
/// before the coefficients enter and reuses it for the next coefficients:
/// through builds, reuses and evictions (more combinations than it keeps),
/// every evaluation is bit for bit the first one of its combination, and
/// combinations that differ in one input (the reference angles, tf, the
/// target, the number of harmonics) give different numbers.
#[test]
fn kept_bases_give_the_same_numbers_as_fresh_ones_and_never_mix_combinations() {
    let robot = Robot::new(RobotParams::default()).unwrap();
    let zds: Vec<ZeroDynamics> = [midpoint(), [midpoint()[0] + 1e-9, midpoint()[1]]]
        .iter()
        .map(|&y| ZeroDynamics::new(&robot, y).unwrap())
        .collect();
    let t: Vec<f64> = (0..40).map(|i| -2.0 + 0.4 * i as f64).collect();
    let mut combos = vec![];
    for (z, zd) in zds.iter().enumerate() {
        for tf in [10.0, 10.0 + 1e-12, 12.5] {
            for (yf, nh) in [(YF, 3), ([YF[0], YF[1] + 1e-3], 3), (YF, 4)] {
                combos.push((z, zd, tf, yf, nh));
            }
        }
    }
    assert!(
        combos.len() > 16,
        "more combinations than the inverse keeps"
    );
    let eval = |zd: &ZeroDynamics, tf: f64, yf: [f64; 2], nh: usize, k: usize| {
        let mut coeffs = Harmonic::cycloidal(Y0, yf, tf, nh).unwrap().coeffs;
        coeffs[1] = [0.1 * k as f64, -0.05 * k as f64];
        coeffs[0] = [
            1.0 - coeffs[1][0] - coeffs[2][0],
            1.0 - coeffs[1][1] - coeffs[2][1],
        ];
        let traj = Harmonic::new(Y0, yf, tf, coeffs).unwrap();
        let s = HarmonicInverse::new(&robot, zd, traj, TorqueModel::Nonlinear)
            .and_then(|inv| inv.evaluate(&t, true))
            .unwrap();
        [s.q, s.dq_dc, s.u, s.du_dc, s.v].concat()
    };
    // Coefficients 2 right after 1: on the basis kept from 1's build.
    let first: Vec<[Vec<f64>; 2]> = combos
        .iter()
        .map(|&(_, zd, tf, yf, nh)| [eval(zd, tf, yf, nh, 1), eval(zd, tf, yf, nh, 2)])
        .collect();
    // Backwards, 2 before 1: the kept bases evicted meanwhile are built afresh.
    for round in 0..2 {
        for (i, &(_, zd, tf, yf, nh)) in combos.iter().enumerate().rev() {
            assert_eq!(
                eval(zd, tf, yf, nh, 2),
                first[i][1],
                "combination {i}, round {round}"
            );
            assert_eq!(
                eval(zd, tf, yf, nh, 1),
                first[i][0],
                "combination {i}, round {round}"
            );
        }
    }
    let first: Vec<Vec<f64>> = first.into_iter().map(|[a, _]| a).collect();
    for i in 0..combos.len() {
        for j in 0..i {
            assert_ne!(
                first[i], first[j],
                "combinations {j} and {i} gave the same numbers"
            );
        }
    }
}
