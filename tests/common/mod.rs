//! Helpers shared by the integration tests (each test file uses some of them).
#![allow(dead_code, non_snake_case)]

use flexspace_rs::family::spline::BSplineBasis;
use nalgebra::{DMatrix, DVector};

/// Spline coefficients `(2 n,)`, `c[2 j + k]` for basis function j and output
/// k: `0.5 + amplitude sin(frequency i)`, with the basis's fixed entries (rest
/// to rest) in both outputs.
pub fn spline_coeffs(b: &BSplineBasis, n: usize, amplitude: f64, frequency: f64) -> Vec<f64> {
    let mut c: Vec<f64> = (0..2 * n)
        .map(|i| 0.5 + amplitude * ((i as f64) * frequency).sin())
        .collect();
    for (j, v) in b.fixed() {
        c[2 * j] = v;
        c[2 * j + 1] = v;
    }
    c
}

/// The coefficients `c + step D[:, j]`: a step along column j of `D`, for
/// finite differences of the coefficient derivatives.
pub fn along_column(c: &[f64], D: &DMatrix<f64>, j: usize, step: f64) -> Vec<f64> {
    c.iter()
        .enumerate()
        .map(|(i, x)| x + step * D[(i, j)])
        .collect()
}

/// The decoupled states `(q~1, q~2)` at `t` agree with their quadratures
/// `(qa, qb)` to 1e-10 relative to `1 + max |q~|`.
pub fn assert_matches_quadrature(
    t: f64,
    (a, b): (&DVector<f64>, &DVector<f64>),
    (qa, qb): (&DVector<f64>, &DVector<f64>),
) {
    let scale = 1.0 + a.amax().max(b.amax());
    assert!(
        (a - qa).amax() < 1e-10 * scale,
        "q~1 at {t}: {}",
        (a - qa).amax()
    );
    assert!(
        (b - qb).amax() < 1e-10 * scale,
        "q~2 at {t}: {}",
        (b - qb).amax()
    );
}
