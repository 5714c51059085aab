//! The core's dense LP (`flexspace_rs::lp`): closed-form optima, degenerate
//! rows (repeated, zero, redundant), infeasible and unbounded LPs ending in an
//! error rather than a panic, and argument validation.

use flexspace_rs::lp::{solve_inequality_lp, solve_minimax_lp, LpSolution, MAX_LP_ITERATIONS};
use flexspace_rs::Error;
use nalgebra::{DMatrix, DVector};

fn lp(rows: &[&[f64]], b: &[f64], c: &[f64]) -> flexspace_rs::Result<LpSolution> {
    let n = c.len();
    let flat: Vec<f64> = rows.iter().flat_map(|r| r.iter().copied()).collect();
    solve_inequality_lp(
        &DMatrix::from_row_slice(rows.len(), n, &flat),
        &DVector::from_column_slice(b),
        &DVector::from_column_slice(c),
        1e-10,
        200,
    )
}

/// The KKT conditions at a solution: primal feasibility, dual feasibility
/// (A' y + c = 0, y >= 0) and complementarity, to `tol`.
fn assert_kkt(rows: &[&[f64]], b: &[f64], c: &[f64], sol: &LpSolution, tol: f64) {
    let n = c.len();
    let flat: Vec<f64> = rows.iter().flat_map(|r| r.iter().copied()).collect();
    let a = DMatrix::from_row_slice(rows.len(), n, &flat);
    let b = DVector::from_column_slice(b);
    let c = DVector::from_column_slice(c);
    let slack = &b - &a * &sol.x;
    assert!(slack.min() >= -tol, "infeasible: slacks {slack}");
    assert!((a.tr_mul(&sol.y) + &c).amax() <= tol, "dual residual");
    assert!(sol.y.min() >= 0.0, "negative multiplier {}", sol.y);
    assert!(slack.dot(&sol.y).abs() <= tol, "complementarity gap");
}

#[test]
fn a_box_and_a_cut_have_their_vertex() {
    // min -x1 - 2 x2 s.t. 0 <= x <= 1, x1 + x2 <= 1.5: the vertex (0.5, 1), value -2.5.
    let rows: &[&[f64]] = &[&[1., 0.], &[0., 1.], &[-1., 0.], &[0., -1.], &[1., 1.]];
    let (b, c) = ([1., 1., 0., 0., 1.5], [-1., -2.]);
    let sol = lp(rows, &b, &c).unwrap();
    assert!(
        (sol.x[0] - 0.5).abs() < 1e-8 && (sol.x[1] - 1.0).abs() < 1e-8,
        "{}",
        sol.x
    );
    assert_kkt(rows, &b, &c, &sol, 1e-8);
    // The multipliers of the active rows: x2 <= 1 carries 1, the cut 1.
    assert!(
        (sol.y[1] - 1.0).abs() < 1e-7 && (sol.y[4] - 1.0).abs() < 1e-7,
        "{}",
        sol.y
    );
}

#[test]
fn the_chebyshev_fit_of_points_is_their_half_range() {
    // min r s.t. |x - a_i| <= r: r* = (max a - min a) / 2 = 1.85 at x = 0.65.
    let a = [0.3, -1.2, 2.5, 0.9];
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut b = Vec::new();
    for &ai in &a {
        rows.push(vec![1.0, -1.0]);
        b.push(ai);
        rows.push(vec![-1.0, -1.0]);
        b.push(-ai);
    }
    let refs: Vec<&[f64]> = rows.iter().map(|r| r.as_slice()).collect();
    let sol = lp(&refs, &b, &[0.0, 1.0]).unwrap();
    assert!(
        (sol.x[1] - 1.85).abs() < 1e-9 && (sol.x[0] - 0.65).abs() < 1e-9,
        "{}",
        sol.x
    );
    assert_kkt(&refs, &b, &[0.0, 1.0], &sol, 1e-8);
}

#[test]
fn a_minimax_in_a_trust_box_matches_its_closed_form() {
    // min r s.t. |h_i + z| <= r, |z| <= delta, h = (2, 3): the unconstrained
    // optimum z = -2.5 is cut by the box, so z = -delta and r = 3 - delta.
    let delta = 0.4;
    let rows: &[&[f64]] = &[
        &[1., -1.],
        &[1., -1.],
        &[-1., -1.],
        &[-1., -1.],
        &[1., 0.],
        &[-1., 0.],
    ];
    let b = [-2., -3., 2., 3., delta, delta];
    let sol = lp(rows, &b, &[0., 1.]).unwrap();
    assert!(
        (sol.x[0] + delta).abs() < 1e-8 && (sol.x[1] - (3.0 - delta)).abs() < 1e-8,
        "{}",
        sol.x
    );
}

#[test]
fn degenerate_rows_do_not_disturb_the_optimum() {
    // The box-and-cut LP with its cut repeated three times, a zero row
    // (0 <= 1, never active), a redundant row (x1 <= 5) and a second cut
    // through the same vertex (2 x1 + x2 <= 2: a degenerate vertex, three
    // active rows in two dimensions).
    let rows: &[&[f64]] = &[
        &[1., 0.],
        &[0., 1.],
        &[-1., 0.],
        &[0., -1.],
        &[1., 1.],
        &[1., 1.],
        &[1., 1.],
        &[0., 0.],
        &[1., 0.],
        &[2., 1.],
    ];
    let b = [1., 1., 0., 0., 1.5, 1.5, 1.5, 1., 5., 2.];
    let c = [-1., -2.];
    let sol = lp(rows, &b, &c).unwrap();
    assert!(
        (sol.x[0] - 0.5).abs() < 1e-8 && (sol.x[1] - 1.0).abs() < 1e-8,
        "{}",
        sol.x
    );
    assert_kkt(rows, &b, &c, &sol, 1e-8);
}

#[test]
fn a_zero_objective_returns_a_feasible_point() {
    let rows: &[&[f64]] = &[&[1., 0.], &[0., 1.], &[-1., 0.], &[0., -1.]];
    let b = [1., 1., 1., 1.];
    let sol = lp(rows, &b, &[0., 0.]).unwrap();
    assert!(sol.x.amax() <= 1.0 + 1e-9, "{}", sol.x);
}

#[test]
fn an_unbounded_lp_is_an_error_not_a_panic() {
    // min -x s.t. -x <= 0: x runs off to infinity.
    let err = lp(&[&[-1.0]], &[0.0], &[-1.0]).unwrap_err();
    assert!(matches!(err, Error::NoConvergence { .. }), "{err:?}");
}

#[test]
fn an_infeasible_lp_is_an_error_not_a_panic() {
    // x <= -1 and x >= 1.
    let err = lp(&[&[1.0], &[-1.0]], &[-1.0, -1.0], &[1.0]).unwrap_err();
    assert!(matches!(err, Error::NoConvergence { .. }), "{err:?}");
    // The same in two variables with a box (the planner's shape: bounded, but empty).
    let rows: &[&[f64]] = &[&[1., 0.], &[-1., 0.], &[0., 1.], &[0., -1.], &[1., 1.]];
    let err = lp(rows, &[1., 1., 1., 1., -3.], &[0., 1.]).unwrap_err();
    assert!(matches!(err, Error::NoConvergence { .. }), "{err:?}");
}

#[test]
fn a_variable_no_row_holds_is_left_alone_or_unbounded() {
    // x2 appears in no row: the normal equations are singular, and regularized.
    // With no cost on x2 the LP is solved (x2 stays at its start, 0) ...
    let rows: &[&[f64]] = &[&[1., 0.], &[-1., 0.]];
    let sol = lp(rows, &[1., 1.], &[1., 0.]).unwrap();
    assert!(
        (sol.x[0] + 1.0).abs() < 1e-8 && sol.x[1].abs() < 1e-8,
        "{}",
        sol.x
    );
    // ... with a cost it is unbounded: an error.
    let err = lp(rows, &[1., 1.], &[1., 1.]).unwrap_err();
    assert!(
        matches!(err, Error::NoConvergence { .. } | Error::Singular { .. }),
        "{err:?}"
    );
}

#[test]
fn bad_arguments_are_refused() {
    let a = DMatrix::from_row_slice(1, 1, &[1.0]);
    let v = DVector::from_column_slice(&[1.0]);
    for tol in [0.0, -1e-9, 1e-2, f64::NAN] {
        assert!(
            matches!(
                solve_inequality_lp(&a, &v, &v, tol, 10),
                Err(Error::InvalidParameter { .. })
            ),
            "tol = {tol}"
        );
    }
    for max_iter in [0, MAX_LP_ITERATIONS + 1] {
        assert!(matches!(
            solve_inequality_lp(&a, &v, &v, 1e-9, max_iter),
            Err(Error::InvalidParameter { .. })
        ));
    }
    let b2 = DVector::from_column_slice(&[1.0, 2.0]);
    assert!(matches!(
        solve_inequality_lp(&a, &b2, &v, 1e-9, 10),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        solve_inequality_lp(&a, &v, &b2, 1e-9, 10),
        Err(Error::DimensionMismatch { .. })
    ));
    let nan = DMatrix::from_row_slice(1, 1, &[f64::NAN]);
    assert!(matches!(
        solve_inequality_lp(&nan, &v, &v, 1e-9, 10),
        Err(Error::NotFinite { .. })
    ));
    let inf = DVector::from_column_slice(&[f64::INFINITY]);
    assert!(matches!(
        solve_inequality_lp(&a, &inf, &v, 1e-9, 10),
        Err(Error::NotFinite { .. })
    ));
}

#[test]
fn an_empty_lp_is_refused() {
    let r = solve_inequality_lp(
        &DMatrix::zeros(0, 1),
        &DVector::zeros(0),
        &DVector::from_element(1, 1.0),
        1e-9,
        20,
    );
    assert!(matches!(r, Err(Error::DimensionMismatch { .. })), "{r:?}");
    let r = solve_inequality_lp(
        &DMatrix::zeros(2, 0),
        &DVector::from_element(2, 1.0),
        &DVector::zeros(0),
        1e-9,
        20,
    );
    assert!(matches!(r, Err(Error::DimensionMismatch { .. })), "{r:?}");
}

#[test]
fn the_minimax_lp_is_built_as_its_rows_say() {
    // min r s.t. |h_i + (G N z)_i| <= r, |z| <= delta, with G = (1, 1)',
    // N = (1), h = (2, 3): z = -delta, r = 3 - delta (the closed form above).
    let g = DMatrix::from_row_slice(2, 1, &[1.0, 1.0]);
    let h = DVector::from_column_slice(&[2.0, 3.0]);
    let one = DMatrix::from_element(1, 1, 1.0);
    let sol = solve_minimax_lp(&g, &h, &one, &one, 0.4, 1e-10, 200).unwrap();
    assert!(
        (sol.x[0] + 0.4).abs() < 1e-8 && (sol.x[1] - 2.6).abs() < 1e-8,
        "{}",
        sol.x
    );
    // A null basis that mixes: G (2 x 2) on c = N z with N = (1, -1)' / sqrt 2
    // (the equality c1 + c2 = 0): G N = (0, sqrt 2)', so r* = max(|h1|, |h2 +
    // sqrt 2 z|) = |h1| when the box lets row 2 reach 0.
    let g = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, -1.0]);
    let n = DMatrix::from_column_slice(2, 1, &[1.0, -1.0]) / 2f64.sqrt();
    let h = DVector::from_column_slice(&[0.5, 1.0]);
    let sol = solve_minimax_lp(&g, &h, &n, &n, 1.0, 1e-10, 200).unwrap();
    assert!((sol.x[1] - 0.5).abs() < 1e-8, "{}", sol.x);
}

#[test]
fn bad_minimax_arguments_are_refused() {
    let g = DMatrix::from_element(3, 2, 1.0);
    let h = DVector::from_element(3, 1.0);
    let n = DMatrix::identity(2, 2);
    let ok = |r: flexspace_rs::Result<LpSolution>| r.map(|_| ()).unwrap_err();
    // h, N and box each of the wrong length in turn.
    let (h2, i3) = (DVector::from_element(2, 1.0), DMatrix::identity(3, 3));
    for (h, nb, bx) in [(&h2, &n, &n), (&h, &i3, &n), (&h, &n, &i3)] {
        let e = ok(solve_minimax_lp(&g, h, nb, bx, 0.5, 1e-9, 50));
        assert!(matches!(e, Error::DimensionMismatch { .. }), "{e:?}");
    }
    for delta in [0.0, -1.0, f64::INFINITY, f64::NAN] {
        let e = ok(solve_minimax_lp(&g, &h, &n, &n, delta, 1e-9, 50));
        assert!(matches!(e, Error::InvalidParameter { .. }), "{e:?}");
    }
    let mut bad = g.clone();
    bad[(1, 1)] = f64::NAN;
    let e = ok(solve_minimax_lp(&bad, &h, &n, &n, 0.5, 1e-9, 50));
    assert!(matches!(e, Error::NotFinite { .. }), "{e:?}");
}

#[test]
fn the_structured_minimax_lp_matches_its_dense_rows() {
    // The minimax rows used without forming them (pairs of opposite rows once
    // in the normal equations) against the same LP with its rows written out.
    let (r, p, k) = (60, 8, 6);
    let val = |i: usize| ((i as f64) * 12.9898).sin() * 43.7585 % 1.0;
    let g = DMatrix::from_fn(r, p, |i, j| val(i * p + j + 1));
    let h = DVector::from_fn(r, |i, _| val(7000 + i));
    // An orthonormal basis of a k-dimensional subspace (QR of a fixed matrix).
    let n = DMatrix::from_fn(p, k, |i, j| val(9000 + i * k + j))
        .qr()
        .q();
    let delta = 0.3;
    let sol = solve_minimax_lp(&g, &h, &n, &n, delta, 1e-10, 200).unwrap();
    let gn = &g * &n;
    let rows = 2 * r + 2 * p + 1;
    let mut a = DMatrix::zeros(rows, k + 1);
    let mut b = DVector::zeros(rows);
    for i in 0..r {
        for j in 0..k {
            a[(i, j)] = gn[(i, j)];
            a[(r + i, j)] = -gn[(i, j)];
        }
        a[(i, k)] = -1.0;
        a[(r + i, k)] = -1.0;
        b[i] = -h[i];
        b[r + i] = h[i];
    }
    for i in 0..p {
        for j in 0..k {
            a[(2 * r + i, j)] = n[(i, j)];
            a[(2 * r + p + i, j)] = -n[(i, j)];
        }
        b[2 * r + i] = delta;
        b[2 * r + p + i] = delta;
    }
    a[(rows - 1, k)] = -1.0;
    let mut c = DVector::zeros(k + 1);
    c[k] = 1.0;
    let dense = solve_inequality_lp(&a, &b, &c, 1e-10, 200).unwrap();
    assert!(
        (sol.x[k] - dense.x[k]).abs() < 1e-9,
        "{} vs {}",
        sol.x[k],
        dense.x[k]
    );
    assert!((&a * &sol.x - &b).max() < 1e-9, "infeasible");
}
