//! The spline output family and its exact piecewise-polynomial stable inverse.
#![allow(non_snake_case)]

mod common;
use common::{assert_matches_quadrature, spline_coeffs};
use flexspace_rs::family::spline::BSplineBasis;
use flexspace_rs::inversion::SplineInverse;
use flexspace_rs::zero_dynamics::ZeroDynamics;
use flexspace_rs::{Robot, RobotParams};
use nalgebra::{DMatrix, DVector};

const DEG: f64 = std::f64::consts::PI / 180.0;
const Y0: [f64; 2] = [-45.0 * DEG, 45.0 * DEG];
const YF: [f64; 2] = [40.0 * DEG, 140.0 * DEG];

#[test]
fn basis_is_a_partition_of_unity_with_rest_to_rest_ends() {
    for n in [7, 9, 15] {
        let b = BSplineBasis::new(n).unwrap();
        for i in 0..=50 {
            let s = i as f64 / 50.0;
            let v = b.eval(s, 0);
            assert!((v.iter().sum::<f64>() - 1.0).abs() < 1e-13);
            assert!((b.eval(s, 1).iter().sum::<f64>()).abs() < 1e-10);
        }
        // With c_0..2 = 0 and c_{n-3..n-1} = 1 the output is at rest at both ends.
        let mut c = vec![0.3; n];
        for (j, v) in b.fixed() {
            c[j] = v;
        }
        for (s, want) in [(0.0, 0.0), (1.0, 1.0)] {
            let y: f64 = b.eval(s, 0).iter().zip(&c).map(|(a, b)| a * b).sum();
            let dy: f64 = b.eval(s, 1).iter().zip(&c).map(|(a, b)| a * b).sum();
            let ddy: f64 = b.eval(s, 2).iter().zip(&c).map(|(a, b)| a * b).sum();
            assert!(
                (y - want).abs() < 1e-13 && dy.abs() < 1e-9 && ddy.abs() < 1e-7,
                "{s}: {y} {dy} {ddy}"
            );
        }
    }
    assert!(BSplineBasis::new(6).is_err());
}

#[test]
fn derivatives_match_finite_differences() {
    let b = BSplineBasis::new(10).unwrap();
    let h = 1e-6;
    for &s in &[0.13, 0.5, 0.77] {
        for d in 0..3 {
            let (p, m, mid) = (b.eval(s + h, d), b.eval(s - h, d), b.eval(s, d + 1));
            for j in 0..10 {
                let fd = (p[j] - m[j]) / (2.0 * h);
                assert!(
                    (fd - mid[j]).abs() < 1e-5 * (1.0 + mid[j].abs()),
                    "d{d} j{j}: {fd} vs {}",
                    mid[j]
                );
            }
        }
    }
}

/// Quadrature of (11)-(12) for the spline output, independent of the span recursion.
fn quadrature(
    zd: &ZeroDynamics,
    b: &BSplineBasis,
    c: &[f64],
    tf: f64,
    t: f64,
) -> (DVector<f64>, DVector<f64>) {
    let (x, w) = flexspace_rs::model::modes::gauss_legendre(16);
    let dy = [YF[0] - Y0[0], YF[1] - Y0[1]];
    let ydd = |tau: f64| {
        let v = b.eval(tau / tf, 2);
        let mut out = [0.0; 2];
        for j in 0..b.n_basis {
            for k in 0..2 {
                out[k] += dy[k] * c[2 * j + k] * v[j] / (tf * tf);
            }
        }
        DVector::from_column_slice(&out)
    };
    let integrate = |a: f64, bb: f64, J: &DMatrix<f64>, B: &DMatrix<f64>| {
        let mut acc = DVector::zeros(J.nrows());
        // Panels aligned with the knot spans keep the integrand smooth per panel.
        let spans = b.spans() * 8;
        let edges: Vec<f64> = (0..=spans)
            .map(|i| i as f64 * tf / spans as f64)
            .filter(|&e| e > a && e < bb)
            .collect();
        let mut pts = vec![a];
        pts.extend(edges);
        pts.push(bb);
        for win in pts.windows(2) {
            let (lo, hi) = (win[0], win[1]);
            if hi <= lo {
                continue;
            }
            for (xi, wi) in x.iter().zip(&w) {
                let tau = lo + 0.5 * (hi - lo) * (xi + 1.0);
                acc += (J * (t - tau)).exp() * B * ydd(tau) * (0.5 * (hi - lo) * wi);
            }
        }
        acc
    };
    let tc = t.clamp(0.0, tf);
    (
        integrate(0.0, tc, &zd.J_s, &zd.B_s),
        -integrate(tc, tf, &zd.J_u, &zd.B_u),
    )
}

#[test]
fn spline_inverse_matches_quadrature_of_11_12() {
    let robot = Robot::new(RobotParams::default()).unwrap();
    let zd = ZeroDynamics::new(&robot, [(Y0[0] + YF[0]) / 2.0, (Y0[1] + YF[1]) / 2.0]).unwrap();
    let n = 11;
    let b = BSplineBasis::new(n).unwrap();
    let tf = 11.0;
    let c = spline_coeffs(&b, n, 0.3, 0.7);
    let inv = SplineInverse::new(&zd, b.clone(), Y0, YF, tf).unwrap();
    let cv = DVector::from_column_slice(&c);
    for &t in &[
        -1.2, -0.1, 0.0, 0.37, 2.5, 5.5, 8.01, 10.99, 11.0, 11.5, 13.0,
    ] {
        let (a, bb) = inv.decoupled_columns(t);
        let (qa, qb) = quadrature(&zd, &b, &c, tf, t);
        let (za, zb) = (&a * &cv, &bb * &cv);
        assert_matches_quadrature(t, (&za, &zb), (&qa, &qb));
    }
}

#[test]
fn phi_series_and_closed_form_agree_across_their_switch() {
    use flexspace_rs::inversion::phi;
    use nalgebra::Complex;
    // phi_k(x) = int_0^1 e^{x (1 - s)} s^(k-1) / (k-1)! ds, by Gauss-Legendre.
    let (gx, gw) = flexspace_rs::model::modes::gauss_legendre(40);
    for k in 1..=4 {
        for x in [
            Complex::new(1.999, 0.0),
            Complex::new(2.001, 0.0),
            Complex::new(-1.5, 1.3),
            Complex::new(-0.9, -1.9),
            Complex::new(-6.0, 4.0),
            Complex::new(1e-9, 0.0),
        ] {
            let fact = (1..k).map(|i| i as f64).product::<f64>();
            let want: Complex<f64> = gx
                .iter()
                .zip(&gw)
                .map(|(xi, wi)| {
                    let s = 0.5 * (xi + 1.0);
                    (x * (1.0 - s)).exp() * (s.powi(k as i32 - 1) / fact * 0.5 * wi)
                })
                .sum();
            let got = phi(k, x);
            assert!(
                (got - want).norm() < 1e-14 * want.norm().max(1e-300),
                "phi_{k}({x}) = {got} vs {want}"
            );
        }
    }
}

#[test]
fn modal_and_exponential_paths_agree() {
    let robot = Robot::new(RobotParams::default()).unwrap();
    let zd = ZeroDynamics::new(&robot, [(Y0[0] + YF[0]) / 2.0, (Y0[1] + YF[1]) / 2.0]).unwrap();
    assert!(
        zd.diag_s.is_some() && zd.diag_u.is_some(),
        "the paper's J_s, J_u diagonalize"
    );
    for n in [7, 12, 30] {
        let inv = SplineInverse::new(&zd, BSplineBasis::new(n).unwrap(), Y0, YF, 9.7).unwrap();
        for i in 0..=60 {
            let t = -2.0 + 14.0 * i as f64 / 60.0;
            let (a, b) = inv.decoupled_columns(t);
            let (ea, eb) = inv.decoupled_columns_expm(t);
            let scale = 1.0 + ea.amax().max(eb.amax());
            let err = (&a - &ea).amax().max((&b - &eb).amax());
            assert!(
                err < 1e-12 * scale,
                "n = {n}, t = {t}: {err:.3e} (scale {scale:.3e})"
            );
        }
    }
}

#[test]
fn modal_values_are_the_columns_times_the_coefficients() {
    // decoupled_values (the planner's value-only evaluations) against the
    // column maps of decoupled_columns times c, before, inside and after the motion.
    let robot = Robot::new(RobotParams::default()).unwrap();
    let zd = ZeroDynamics::new(&robot, [(Y0[0] + YF[0]) / 2.0, (Y0[1] + YF[1]) / 2.0]).unwrap();
    for n in [7, 12, 30] {
        let inv = SplineInverse::new(&zd, BSplineBasis::new(n).unwrap(), Y0, YF, 9.7).unwrap();
        let c = DVector::from_fn(2 * n, |i, _| ((i as f64) * 1.7).sin() + 0.3);
        for i in 0..=60 {
            let t = -2.0 + 14.0 * i as f64 / 60.0;
            let (a, b) = inv.decoupled_columns(t);
            let (va, vb) = inv
                .decoupled_values(t, &c)
                .expect("the paper's parts diagonalize");
            let (wa, wb) = (&a * &c, &b * &c);
            let scale = 1.0 + wa.amax().max(wb.amax());
            let err = (&va - &wa).amax().max((&vb - &wb).amax());
            assert!(
                err < 1e-13 * scale,
                "n = {n}, t = {t}: {err:.3e} (scale {scale:.3e})"
            );
        }
    }
}
