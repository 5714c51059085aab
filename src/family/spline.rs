//! Output families beyond the paper's harmonics: clamped B-splines of degree 5,
//! and the exact stable inverse of any piecewise-polynomial desired
//! acceleration.
//!
//! `y_d,k(t) = y0_k + dy_k sum_j c_jk B_j(t / tf)` on [0, tf], with `B_j` the
//! clamped (open uniform) B-splines of degree 5 on [0, 1]. Rest to rest is
//! linear in the coefficients: position, velocity and acceleration at both
//! ends fix `c_0 = c_1 = c_2 = 0` and `c_{N-3} = c_{N-2} = c_{N-1} = 1`
//! (per output). The desired acceleration is a cubic on every knot span, so
//! (11)-(12) integrate exactly span by span:
//! `int_0^w e^{J (w - s)} s^m ds = m! K_m(w)`, all `K_m` from one augmented
//! matrix exponential (Van Loan, see `nonlinear_inversion`). When `J_s` and
//! `J_u` diagonalize (the paper's do) every time costs scalars only: through
//! the eigenvectors `K_m(a) = V diag(a^{m+1} phi_{m+1}(lambda a)) V^-1`, with
//! `phi_k(x) = sum_i x^i / (i + k)!` ([`phi`]), instead of two augmented
//! matrix exponentials per time.
#![allow(non_snake_case)]

use nalgebra::{Complex, DMatrix, DVector};

use crate::model::Robot;
use crate::error::{check_finite, Error, Result};
use crate::inversion::{
    evaluate_family, FamilyColumns, InverseSamples, OutputColumns, StableInverse, TorqueModel,
    TAIL_DECAY,
};
use crate::inversion::nonlinear::{
    nonlinear_stable_inverse_of, nonlinear_stable_inverse_with_tangents, NonlinearOptions,
    NonlinearSolution,
};
use crate::family::harmonic::{Harmonic, OutputSample};
use crate::zero_dynamics::ZeroDynamics;

/// Degree of the spline family (so that the desired acceleration is C^2).
pub const SPLINE_DEGREE: usize = 5;

/// Clamped B-splines of degree 5 with `n_basis` functions on [0, 1].
#[derive(Debug, Clone, PartialEq)]
pub struct BSplineBasis {
    pub n_basis: usize,
    knots: Vec<f64>,
    /// Per span l and basis j: B_j''(s_l + x) = sum_m poly[l][j][m] x^m.
    acc_poly: Vec<Vec<[f64; 4]>>,
}

impl BSplineBasis {
    /// At least 7 functions, so that one coefficient per output is free.
    pub fn new(n_basis: usize) -> Result<Self> {
        let p = SPLINE_DEGREE;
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
        let mut knots = vec![0.0; p + 1];
        knots.extend((1..spans).map(|i| i as f64 / spans as f64));
        knots.extend(vec![1.0; p + 1]);
        let mut b = BSplineBasis {
            n_basis,
            knots,
            acc_poly: vec![],
        };
        let xs = [0.1, 0.4, 0.6, 0.9];
        let V = DMatrix::from_fn(4, 4, |i, m| (xs[i] / spans as f64).powi(m as i32));
        let Vinv = V.try_inverse().expect("distinct points");
        for l in 0..spans {
            let s_l = l as f64 / spans as f64;
            let samples: Vec<Vec<f64>> = xs
                .iter()
                .map(|x| b.eval(s_l + x / spans as f64, 2))
                .collect();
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

    /// The `d`-th derivative of every basis function at `s` in [0, 1].
    pub fn eval(&self, s: f64, d: usize) -> Vec<f64> {
        derivative(&self.knots, SPLINE_DEGREE, s.clamp(0.0, 1.0), d)
    }

    /// The cubic `B_j''(s_l + x)` of span l as coefficients in x.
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

/// `K_m(w) = int_0^w e^{J (w - s)} s^m / m! ds`, m = 0..=3, and `e^{J w}`.
pub fn polynomial_step(J: &DMatrix<f64>, w: f64) -> (DMatrix<f64>, [DMatrix<f64>; 4]) {
    let n = J.nrows();
    let mut big = DMatrix::zeros(5 * n, 5 * n);
    big.view_mut((0, 0), (n, n)).copy_from(&(J * w));
    for b in 0..4 {
        big.view_mut((b * n, (b + 1) * n), (n, n))
            .copy_from(&(DMatrix::identity(n, n) * w));
    }
    let e = big.exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        std::array::from_fn(|m| e.view((0, (m + 1) * n), (n, n)).into_owned()),
    )
}

/// The exact stable inverse of the spline family (11)-(13) as linear maps of
/// the coefficients: `qbar(t) = Q(t) c.ravel()` (index 2 j + k for c[j][k]).
pub struct SplineInverse<'a> {
    zd: &'a ZeroDynamics,
    basis: BSplineBasis,
    tf: f64,
    y0: [f64; 2],
    dy: [f64; 2],
    /// q~1 at every knot (n_s x 2N) and q~2 at every knot (n_u x 2N).
    z_s: Vec<DMatrix<f64>>,
    z_u: Vec<DMatrix<f64>>,
    B_s: DMatrix<f64>,
    B_u: DMatrix<f64>,
    /// The same recursion in the eigenvectors of `J_s`, `J_u` (when they diagonalize).
    modal: Option<[ModalPart; 2]>,
}

/// One part (stable or unstable) of the spline inverse in eigen-coordinates:
/// `z = V w`, `J = V diag(lambda) V^-1`.
struct ModalPart {
    /// Eigenvalues of the integrated matrix: `J_s` forward, `-J_u` backward in time.
    lambda: Vec<Complex<f64>>,
    V: DMatrix<Complex<f64>>,
    /// `V^-1 B` (n x 2).
    W: DMatrix<Complex<f64>>,
    /// `V^-1 z` at every knot (n x 2N).
    z: Vec<DMatrix<Complex<f64>>>,
}

/// `phi_k(x) = sum_i x^i / (i + k)! = (e^x - sum_{i<k} x^i / i!) / x^k`: with
/// it `int_0^a e^{lambda (a - s)} s^m / m! ds = a^{m+1} phi_{m+1}(lambda a)`.
/// The series where the closed form would cancel (|x| < 2), else the closed form.
pub fn phi(k: usize, x: Complex<f64>) -> Complex<f64> {
    let fact = |n: usize| (1..=n).map(|i| i as f64).product::<f64>();
    if x.norm() < 2.0 {
        // Terms fall like 2^i / (i + k)!: 30 of them reach rounding.
        let mut term = Complex::new(1.0 / fact(k), 0.0);
        let mut sum = term;
        for i in 1..30 {
            term = term * x / (i + k) as f64;
            sum += term;
        }
        sum
    } else {
        let mut poly = Complex::new(0.0, 0.0);
        let mut term = Complex::new(1.0, 0.0);
        for i in 0..k {
            poly += term;
            term = term * x / (i + 1) as f64;
        }
        (x.exp() - poly) / x.powu(k as u32)
    }
}

impl<'a> SplineInverse<'a> {
    pub fn new(
        zd: &'a ZeroDynamics,
        basis: BSplineBasis,
        y0: [f64; 2],
        yf: [f64; 2],
        tf: f64,
    ) -> Result<Self> {
        if !(tf.is_finite() && tf > 0.0) {
            return Err(Error::invalid("tf", "finite and > 0", tf));
        }
        let dy = [yf[0] - y0[0], yf[1] - y0[1]];
        let spans = basis.spans();
        let w = tf / spans as f64;
        let (B_s, B_u) = (zd.B_s.clone(), zd.B_u.clone());
        let mut inv = SplineInverse {
            zd,
            basis,
            tf,
            y0,
            dy,
            z_s: vec![],
            z_u: vec![],
            B_s,
            B_u,
            modal: None,
        };
        let nc = 2 * inv.basis.n_basis;
        let (Es, Ks) = polynomial_step(&zd.J_s, w);
        let mut z = DMatrix::zeros(zd.J_s.nrows(), nc);
        inv.z_s.push(z.clone());
        for l in 0..spans {
            z = &Es * &z + inv.forced(&Ks, &inv.B_s, l, false);
            inv.z_s.push(z.clone());
        }
        let (Eu, Ku) = polynomial_step(&(-&zd.J_u), w);
        let mut z = DMatrix::zeros(zd.J_u.nrows(), nc);
        let mut back = vec![z.clone()];
        for l in (0..spans).rev() {
            z = &Eu * &z - inv.forced(&Ku, &inv.B_u, l, true);
            back.push(z.clone());
        }
        back.reverse();
        inv.z_u = back;
        inv.modal = inv.modal_parts();
        Ok(inv)
    }

    /// The knot states and input maps in eigen-coordinates, when both parts diagonalize.
    fn modal_parts(&self) -> Option<[ModalPart; 2]> {
        let (ds, du) = (self.zd.diag_s.as_ref()?, self.zd.diag_u.as_ref()?);
        let cplx = |m: &DMatrix<f64>| m.map(|x| Complex::new(x, 0.0));
        let part = |d: &crate::zero_dynamics::Diagonalization,
                    sign: f64,
                    B: &DMatrix<f64>,
                    z: &[DMatrix<f64>]| ModalPart {
            lambda: d.lambda.iter().map(|l| l * sign).collect(),
            V: d.V.clone(),
            W: &d.V_inv * cplx(B),
            z: z.iter().map(|zk| &d.V_inv * cplx(zk)).collect(),
        };
        Some([
            part(ds, 1.0, &self.B_s, &self.z_s),
            part(du, -1.0, &self.B_u, &self.z_u),
        ])
    }

    /// One part's state at offset `a` into span l from the knot state `z0`:
    /// `Re V (diag(e^{lambda a}) z0 + sign F)`, F the forced response of the
    /// span's acceleration cubics (reversed for the backward part).
    fn modal_state(
        &self,
        p: &ModalPart,
        knot: usize,
        l: usize,
        a: f64,
        reversed: bool,
    ) -> DMatrix<f64> {
        let n = p.lambda.len();
        let nb = self.basis.n_basis;
        let spans = self.basis.spans() as f64;
        let fact = [1.0, 1.0, 2.0, 6.0];
        // K_m(a) per eigenvalue, m = 0..=3.
        let K: Vec<[Complex<f64>; 4]> = p
            .lambda
            .iter()
            .map(|&l| std::array::from_fn(|m| phi(m + 1, l * a) * a.powi(m as i32 + 1)))
            .collect();
        let mut w = DMatrix::from_fn(n, 2 * nb, |i, c| {
            p.z[knot][(i, c)] * (p.lambda[i] * a).exp()
        });
        let sign = if reversed { -1.0 } else { 1.0 };
        for j in 0..nb {
            let mut poly = self.basis.acceleration_poly(l, j);
            if reversed {
                poly = reverse_poly(poly, 1.0 / spans);
            }
            if poly.iter().all(|&x| x == 0.0) {
                continue;
            }
            for i in 0..n {
                let g: Complex<f64> = (0..4)
                    .map(|m| K[i][m] * (poly[m] * fact[m] / self.tf.powi(m as i32 + 2)))
                    .sum();
                for k in 0..2 {
                    w[(i, 2 * j + k)] += g * p.W[(i, k)] * (sign * self.dy[k]);
                }
            }
        }
        (&p.V * w).map(|x| x.re)
    }

    /// `sum_m a_m m! K_m B` per coefficient for span l (or a part of it: the
    /// length is in K), the acceleration polynomial taken from the span's left
    /// end (forward) or, reversed, from its right end (backward).
    fn forced(
        &self,
        K: &[DMatrix<f64>; 4],
        B: &DMatrix<f64>,
        l: usize,
        reversed: bool,
    ) -> DMatrix<f64> {
        let spans = self.basis.spans() as f64;
        let nb = self.basis.n_basis;
        let fact = [1.0, 1.0, 2.0, 6.0];
        let mut out = DMatrix::zeros(B.nrows(), 2 * nb);
        for j in 0..nb {
            let mut a = self.basis.acceleration_poly(l, j); // in x = s - s_l, x in [0, 1/spans]
            if reversed {
                a = reverse_poly(a, 1.0 / spans);
            }
            // In real time sigma = tf x: coefficient a_m / tf^m; y'' = dy / tf^2 B''.
            let mut M = DMatrix::zeros(B.nrows(), B.nrows());
            for m in 0..4 {
                M += &K[m] * (a[m] * fact[m] / self.tf.powi(m as i32 + 2));
            }
            for k in 0..2 {
                out.set_column(2 * j + k, &(&M * B.column(k) * self.dy[k]));
            }
        }
        out
    }

    /// `(q~1, q~2)` at time t as maps of the flat coefficients.
    pub fn decoupled_columns(&self, t: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        let Some([ps, pu]) = &self.modal else {
            return self.decoupled_columns_expm(t);
        };
        let spans = self.basis.spans();
        let w = self.tf / spans as f64;
        let nc = 2 * self.basis.n_basis;
        let free = |p: &ModalPart, knot: usize, dt: f64| {
            let e = DMatrix::from_fn(p.lambda.len(), nc, |i, c| {
                p.z[knot][(i, c)] * (p.lambda[i] * dt).exp()
            });
            (&p.V * e).map(|x| x.re)
        };
        if t <= 0.0 {
            // Backward from 0 with -J_u: e^{J_u t} = e^{(-J_u) (-t)}.
            return (DMatrix::zeros(ps.lambda.len(), nc), free(pu, 0, -t));
        }
        if t >= self.tf {
            return (
                free(ps, spans, t - self.tf),
                DMatrix::zeros(pu.lambda.len(), nc),
            );
        }
        let l = ((t / w).floor() as usize).min(spans - 1);
        let (a, b) = (t - l as f64 * w, (l + 1) as f64 * w - t);
        (
            self.modal_state(ps, l, l, a, false),
            self.modal_state(pu, l + 1, l, b, true),
        )
    }

    /// [`SplineInverse::decoupled_columns`] by augmented matrix exponentials
    /// (any J_s, J_u; the reference for the modal path).
    pub fn decoupled_columns_expm(&self, t: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        let zd = self.zd;
        let spans = self.basis.spans();
        let w = self.tf / spans as f64;
        if t <= 0.0 {
            return (
                DMatrix::zeros(zd.J_s.nrows(), self.z_s[0].ncols()),
                (&zd.J_u * t).exp() * &self.z_u[0],
            );
        }
        if t >= self.tf {
            return (
                (&zd.J_s * (t - self.tf)).exp() * &self.z_s[spans],
                DMatrix::zeros(zd.J_u.nrows(), self.z_u[0].ncols()),
            );
        }
        let l = ((t / w).floor() as usize).min(spans - 1);
        let (a, b) = (t - l as f64 * w, (l + 1) as f64 * w - t);
        let (Es, Ks) = polynomial_step(&zd.J_s, a);
        let (Eu, Ku) = polynomial_step(&(-&zd.J_u), b);
        let zs = &Es * &self.z_s[l] + self.forced(&Ks, &self.B_s, l, false);
        let zu = &Eu * &self.z_u[l + 1] - self.forced(&Ku, &self.B_u, l, true);
        (zs, zu)
    }

    /// `qbar(t)` as a (2 nq x 2N) map.
    pub fn qbar_columns(&self, t: f64) -> DMatrix<f64> {
        let (a, b) = self.decoupled_columns(t);
        &self.zd.X_s * a + &self.zd.X_u * b
    }

    /// Output columns at t: `(Y, dY, ddY)`, each 2 x 2N, with `y_d - y0 = Y c`.
    pub fn output_columns(&self, t: f64) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let nb = self.basis.n_basis;
        let s = (t / self.tf).clamp(0.0, 1.0);
        let inside = t > 0.0 && t < self.tf;
        let b0 = self.basis.eval(s, 0);
        let (b1, b2) = if inside {
            (self.basis.eval(s, 1), self.basis.eval(s, 2))
        } else {
            (vec![0.0; nb], vec![0.0; nb])
        };
        let mut Y = DMatrix::zeros(2, 2 * nb);
        let mut dY = DMatrix::zeros(2, 2 * nb);
        let mut ddY = DMatrix::zeros(2, 2 * nb);
        for j in 0..nb {
            for k in 0..2 {
                Y[(k, 2 * j + k)] = self.dy[k] * b0[j];
                dY[(k, 2 * j + k)] = self.dy[k] * b1[j] / self.tf;
                ddY[(k, 2 * j + k)] = self.dy[k] * b2[j] / (self.tf * self.tf);
            }
        }
        (Y, dY, ddY)
    }
}

/// p(x) on [0, w] re-expanded in x' = w - x: coefficients of p(w - x').
fn reverse_poly(a: [f64; 4], w: f64) -> [f64; 4] {
    // p(w - x') = sum_m a_m (w - x')^m = sum_m a_m sum_r C(m, r) w^(m-r) (-x')^r
    let binom = [
        [1.0, 0.0, 0.0, 0.0],
        [1.0, 1.0, 0.0, 0.0],
        [1.0, 2.0, 1.0, 0.0],
        [1.0, 3.0, 3.0, 1.0],
    ];
    std::array::from_fn(|r| {
        (r..4)
            .map(|m| {
                a[m] * binom[m][r] * w.powi((m - r) as i32) * if r % 2 == 1 { -1.0 } else { 1.0 }
            })
            .sum()
    })
}

impl FamilyColumns for SplineInverse<'_> {
    fn n_c(&self) -> usize {
        2 * self.basis.n_basis
    }

    fn tf(&self) -> f64 {
        self.tf
    }

    fn y0(&self) -> [f64; 2] {
        self.y0
    }

    fn output_columns(&self, t: f64) -> OutputColumns {
        let (Y, dY, ddY) = SplineInverse::output_columns(self, t);
        (DVector::zeros(2), DVector::zeros(2), Y, dY, ddY)
    }

    fn qbar_columns(&self, t: f64) -> DMatrix<f64> {
        SplineInverse::qbar_columns(self, t)
    }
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

/// A desired output of either family, as the Python API names them.
#[derive(Debug, Clone)]
pub enum OutputFamily {
    /// The paper's harmonics (5).
    Harmonic(Harmonic),
    /// Clamped quintic B-splines; `coeffs` row-major (n_basis x 2).
    Spline {
        basis: BSplineBasis,
        y0: [f64; 2],
        yf: [f64; 2],
        tf: f64,
        coeffs: Vec<f64>,
    },
}

impl OutputFamily {
    /// `kind`: "harmonic" or "spline"; `coeffs` row-major (n x 2).
    pub fn new(kind: &str, y0: [f64; 2], yf: [f64; 2], tf: f64, coeffs: Vec<f64>) -> Result<Self> {
        check_finite("y0", &y0)?;
        check_finite("yf", &yf)?;
        if !(tf.is_finite() && tf > 0.0) {
            return Err(Error::invalid("tf", "finite and > 0", tf));
        }
        if coeffs.len() % 2 != 0 || coeffs.is_empty() {
            return Err(Error::shape(
                "coeffs",
                "(n, 2) with n >= 1",
                format!("{} entries", coeffs.len()),
            ));
        }
        match kind {
            "harmonic" => Ok(OutputFamily::Harmonic(Harmonic::new(
                y0,
                yf,
                tf,
                coeffs.chunks_exact(2).map(|r| [r[0], r[1]]).collect(),
            )?)),
            "spline" => {
                let basis = BSplineBasis::new(coeffs.len() / 2)?;
                check_spline_coeffs(&basis, &coeffs)?;
                Ok(OutputFamily::Spline {
                    basis,
                    y0,
                    yf,
                    tf,
                    coeffs,
                })
            }
            other => Err(Error::invalid(
                "family",
                "\"harmonic\" or \"spline\"",
                format!("{other:?}"),
            )),
        }
    }

    pub fn tf(&self) -> f64 {
        match self {
            OutputFamily::Harmonic(h) => h.tf,
            OutputFamily::Spline { tf, .. } => *tf,
        }
    }

    /// `y_d`, `y_d'`, `y_d''` at t [s], constant outside [0, tf].
    pub fn sample(&self, t: f64) -> OutputSample {
        match self {
            OutputFamily::Harmonic(h) => h.sample(t),
            OutputFamily::Spline {
                basis,
                y0,
                yf,
                tf,
                coeffs,
            } => {
                let s = (t / tf).clamp(0.0, 1.0);
                let inside = t > 0.0 && t < *tf;
                let mut out = OutputSample {
                    y: *y0,
                    dy: [0.0; 2],
                    ddy: [0.0; 2],
                };
                let dyv = [yf[0] - y0[0], yf[1] - y0[1]];
                let b: Vec<Vec<f64>> = (0..3)
                    .map(|d| {
                        if d == 0 || inside {
                            basis.eval(s, d)
                        } else {
                            vec![0.0; basis.n_basis]
                        }
                    })
                    .collect();
                for j in 0..basis.n_basis {
                    for k in 0..2 {
                        let c = coeffs[2 * j + k] * dyv[k];
                        out.y[k] += c * b[0][j];
                        out.dy[k] += c * b[1][j] / tf;
                        out.ddy[k] += c * b[2][j] / (tf * tf);
                    }
                }
                out
            }
        }
    }

    /// The paper's linear stable inverse (closed form, or exact span by span).
    pub fn stable_inverse(
        &self,
        robot: &Robot,
        zd: &ZeroDynamics,
        t: &[f64],
        torque: TorqueModel,
        derivatives: bool,
    ) -> Result<InverseSamples> {
        match self {
            OutputFamily::Harmonic(h) => {
                StableInverse::new(robot, zd, h.clone(), torque)?.evaluate(t, derivatives)
            }
            OutputFamily::Spline {
                basis,
                y0,
                yf,
                tf,
                coeffs,
            } => {
                let inv = SplineInverse::new(zd, basis.clone(), *y0, *yf, *tf)?;
                let (pre, post) = zd.tail_lengths(TAIL_DECAY);
                let c = DVector::from_column_slice(coeffs);
                evaluate_family(
                    robot,
                    zd,
                    &inv,
                    &c,
                    t,
                    torque,
                    derivatives,
                    (-pre, tf + post),
                )
            }
        }
    }

    /// The nonlinear stable inverse (see `nonlinear_inversion`).
    pub fn nonlinear_stable_inverse(
        &self,
        robot: &Robot,
        zd: &ZeroDynamics,
        opt: &NonlinearOptions,
        warm: Option<(&[f64], &[f64])>,
        directions: Option<&DMatrix<f64>>,
    ) -> Result<NonlinearSolution> {
        let run = |fam: &dyn FamilyColumns, c: DVector<f64>| match directions {
            None => nonlinear_stable_inverse_of(robot, zd, fam, &c, opt, warm),
            Some(d) => nonlinear_stable_inverse_with_tangents(robot, zd, fam, &c, opt, warm, d),
        };
        match self {
            OutputFamily::Harmonic(h) => {
                let inv = StableInverse::new(robot, zd, h.clone(), TorqueModel::Linear)?;
                run(
                    &inv,
                    DVector::from_iterator(2 * h.n_harmonics(), h.coeffs.iter().flatten().copied()),
                )
            }
            OutputFamily::Spline {
                basis,
                y0,
                yf,
                tf,
                coeffs,
            } => {
                let inv = SplineInverse::new(zd, basis.clone(), *y0, *yf, *tf)?;
                run(&inv, DVector::from_column_slice(coeffs))
            }
        }
    }
}
