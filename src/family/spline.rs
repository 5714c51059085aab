//! Clamped B-splines of degree 5: the spline family's basis and its
//! rest-to-rest rule.
//!
//! `y_d,k(t) = y0_k + dy_k sum_j c_jk B_j(t / tf)` on [0, tf], with `B_j` the
//! clamped B-splines of degree 5 on [0, 1], their interior knots uniform or
//! graded toward both ends ([`graded_knot`]). Rest to rest is
//! linear in the coefficients: position, velocity and acceleration at both
//! ends fix `c_0 = c_1 = c_2 = 0` and `c_{N-3} = c_{N-2} = c_{N-1} = 1`
//! (per output). The desired acceleration is a cubic on every knot span
//! ([`BSplineBasis::acceleration_poly`]), which the inverse integrates exactly.
#![allow(non_snake_case)]

use nalgebra::DMatrix;

use crate::error::{check_finite, Error, Result};

/// Degree of the spline family (so that the desired acceleration is C^2).
pub const SPLINE_DEGREE: usize = 5;

/// The knot grading `a` in [0, 1] of the spline family: 0 uniform knots, 1
/// the Chebyshev-Lobatto spacing (densest at both ends).
pub const MAX_KNOT_GRADING: f64 = 1.0;

/// The interior knot at uniform position `x` in [0, 1] for grading `a`:
/// `(1 - a) x + a (1 - cos(pi x)) / 2`, a blend of the uniform and the
/// Chebyshev-Lobatto points (increasing in x for every a in [0, 1], symmetric
/// about 1/2). The same map for every size keeps the families nested: the
/// knots of S spans are among those of k S spans.
pub fn graded_knot(x: f64, a: f64) -> f64 {
    (1.0 - a) * x + a * 0.5 * (1.0 - (std::f64::consts::PI * x).cos())
}

/// Clamped B-splines of degree 5 with `n_basis` functions on [0, 1].
#[derive(Debug, Clone, PartialEq)]
pub struct BSplineBasis {
    pub n_basis: usize,
    /// The knot grading (0: uniform), see [`graded_knot`].
    pub grading: f64,
    knots: Vec<f64>,
    /// The span ends s_0 = 0 < s_1 < ... < s_S = 1 (the distinct knots).
    breaks: Vec<f64>,
    /// Per span l and basis j: B_j''(s_l + x) = sum_m poly[l][j][m] x^m.
    acc_poly: Vec<Vec<[f64; 4]>>,
}

impl BSplineBasis {
    /// At least 7 functions, so that one coefficient per output is free; uniform knots.
    pub fn new(n_basis: usize) -> Result<Self> {
        Self::graded(n_basis, 0.0)
    }

    /// `n_basis` functions on the knots of grading `a` in [0, 1] ([`graded_knot`]).
    pub fn graded(n_basis: usize, a: f64) -> Result<Self> {
        let p = SPLINE_DEGREE;
        if !(a.is_finite() && (0.0..=MAX_KNOT_GRADING).contains(&a)) {
            return Err(Error::invalid(
                "knot_grading",
                "in [0, 1] (0: uniform knots, 1: Chebyshev-Lobatto)",
                a,
            ));
        }
        if !(p + 2..=400).contains(&n_basis) {
            return Err(Error::invalid(
                "spline size",
                format!(
                    "{}..=400 basis functions (6 are fixed by rest-to-rest)",
                    p + 2
                ),
                n_basis,
            ));
        }
        let spans = n_basis - p;
        let mut breaks: Vec<f64> = (0..=spans)
            .map(|i| graded_knot(i as f64 / spans as f64, a))
            .collect();
        (breaks[0], breaks[spans]) = (0.0, 1.0);
        let mut knots = vec![0.0; p + 1];
        knots.extend(&breaks[1..spans]);
        knots.extend(vec![1.0; p + 1]);
        let mut b = BSplineBasis {
            n_basis,
            grading: a,
            knots,
            breaks,
            acc_poly: vec![],
        };
        let xs = [0.1, 0.4, 0.6, 0.9];
        for l in 0..spans {
            let (s_l, h) = (b.breaks[l], b.span_width(l));
            let V = DMatrix::from_fn(4, 4, |i, m| (xs[i] * h).powi(m as i32));
            let Vinv = V.try_inverse().expect("distinct points");
            let samples: Vec<Vec<f64>> = xs.iter().map(|x| b.eval(s_l + x * h, 2)).collect();
            let polys = (0..n_basis)
                .map(|j| {
                    std::array::from_fn(|m| (0..4).map(|i| Vinv[(m, i)] * samples[i][j]).sum())
                })
                .collect();
            b.acc_poly.push(polys);
        }
        Ok(b)
    }

    pub fn spans(&self) -> usize {
        self.n_basis - SPLINE_DEGREE
    }

    /// The left end s_l of span l in [0, 1].
    pub fn span_start(&self, l: usize) -> f64 {
        self.breaks[l]
    }

    /// The width s_{l+1} - s_l of span l.
    pub fn span_width(&self, l: usize) -> f64 {
        self.breaks[l + 1] - self.breaks[l]
    }

    /// The span l with s_l <= s < s_{l+1} (the last one for s >= 1).
    pub fn span_of(&self, s: f64) -> usize {
        let spans = self.spans();
        self.breaks[1..spans].partition_point(|&b| b <= s)
    }

    /// The `d`-th derivative of every basis function at `s` in [0, 1].
    pub fn eval(&self, s: f64, d: usize) -> Vec<f64> {
        derivative(&self.knots, SPLINE_DEGREE, s.clamp(0.0, 1.0), d)
    }

    /// The cubic `B_j''(s_l + x)` of span l as coefficients in x, x in [0, span_width(l)].
    pub fn acceleration_poly(&self, l: usize, j: usize) -> [f64; 4] {
        self.acc_poly[l][j]
    }

    /// Indices fixed by rest to rest, and their values (per output).
    pub fn fixed(&self) -> [(usize, f64); 6] {
        let n = self.n_basis;
        [
            (0, 0.0),
            (1, 0.0),
            (2, 0.0),
            (n - 3, 1.0),
            (n - 2, 1.0),
            (n - 1, 1.0),
        ]
    }
}

/// Cox-de Boor: all basis functions of degree p at s (count knots.len() - p - 1).
fn basis(knots: &[f64], p: usize, s: f64) -> Vec<f64> {
    let m = knots.len() - 1;
    let last = (0..m).rev().find(|&i| knots[i] < knots[i + 1]).unwrap_or(0);
    let mut b: Vec<f64> = (0..m)
        .map(|i| {
            let inside = knots[i] <= s && s < knots[i + 1];
            if inside || (i == last && s == knots[m]) {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    for q in 1..=p {
        b = (0..m - q)
            .map(|i| {
                let mut v = 0.0;
                let d1 = knots[i + q] - knots[i];
                if d1 > 0.0 {
                    v += (s - knots[i]) / d1 * b[i];
                }
                let d2 = knots[i + q + 1] - knots[i + 1];
                if d2 > 0.0 {
                    v += (knots[i + q + 1] - s) / d2 * b[i + 1];
                }
                v
            })
            .collect();
    }
    b
}

/// `B'_{i,p} = p (B_{i,p-1} / (u_{i+p} - u_i) - B_{i+1,p-1} / (u_{i+p+1} - u_{i+1}))`, applied d times.
fn derivative(knots: &[f64], p: usize, s: f64, d: usize) -> Vec<f64> {
    if d == 0 {
        return basis(knots, p, s);
    }
    let lower = derivative(knots, p - 1, s, d - 1);
    let n = knots.len() - p - 1;
    (0..n)
        .map(|i| {
            let mut v = 0.0;
            let d1 = knots[i + p] - knots[i];
            if d1 > 0.0 {
                v += p as f64 / d1 * lower[i];
            }
            let d2 = knots[i + p + 1] - knots[i + 1];
            if d2 > 0.0 {
                v -= p as f64 / d2 * lower[i + 1];
            }
            v
        })
        .collect()
}

/// Tolerance on the six coefficients that rest to rest fixes.
pub const FIXED_TOL: f64 = 1e-9;

/// Check spline coefficients `c` (n_basis x 2, row-major): finite, and the
/// rest-to-rest entries at their values.
pub fn check_spline_coeffs(basis: &BSplineBasis, c: &[f64]) -> Result<()> {
    let n = basis.n_basis;
    if c.len() != 2 * n {
        return Err(Error::shape(
            "coeffs",
            format!("({n}, 2)"),
            format!("{} entries", c.len()),
        ));
    }
    check_finite("coeffs", c)?;
    for (j, v) in basis.fixed() {
        for k in 0..2 {
            let got = c[2 * j + k];
            if (got - v).abs() > FIXED_TOL {
                return Err(Error::invalid(
                    format!("coeffs[{j}, {k}]"),
                    format!("{v} (the first three spline coefficients are 0 and the last three 1, so that the output starts and ends at rest)"),
                    got,
                ));
            }
        }
    }
    Ok(())
}
