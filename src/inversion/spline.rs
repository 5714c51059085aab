//! The exact stable inverse (11)-(13) of the spline family, or of any
//! piecewise-polynomial desired acceleration: the desired acceleration is a
//! cubic on every knot span, so (11)-(12) integrate exactly span by span:
//! `int_0^w e^{J (w - s)} s^m ds = m! K_m(w)`, all `K_m` from one augmented
//! matrix exponential ([`crate::linalg::expm::polynomial_step`]). When `J_s` and
//! `J_u` diagonalize (the paper's do) every time costs scalars only: through
//! the eigenvectors `K_m(a) = V diag(a^{m+1} phi_{m+1}(lambda a)) V^-1`, with
//! `phi_k(x) = sum_i x^i / (i + k)!` ([`phi`]), instead of two augmented
//! matrix exponentials per time.
#![allow(non_snake_case)]

use nalgebra::{Complex, DMatrix, DVector};

use crate::error::{Error, Result};
use crate::family::spline::BSplineBasis;
use crate::linalg::expm::polynomial_step;
use crate::zero_dynamics::ZeroDynamics;

use super::{FamilyColumns, OutputColumns};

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
        // One step per knot span of width tf h_l: a single one for uniform knots.
        let steps = |J: &DMatrix<f64>| {
            let widths: Vec<f64> = (0..spans).map(|l| tf * inv.basis.span_width(l)).collect();
            if inv.basis.grading == 0.0 {
                vec![polynomial_step(J, widths[0]); spans]
            } else {
                widths.iter().map(|&w| polynomial_step(J, w)).collect()
            }
        };
        let mut z = DMatrix::zeros(zd.J_s.nrows(), nc);
        inv.z_s.push(z.clone());
        for (l, (Es, Ks)) in steps(&zd.J_s).iter().enumerate() {
            z = Es * &z + inv.forced(Ks, &inv.B_s, l, false);
            inv.z_s.push(z.clone());
        }
        let mut z = DMatrix::zeros(zd.J_u.nrows(), nc);
        let mut back = vec![z.clone()];
        for (l, (Eu, Ku)) in steps(&(-&zd.J_u)).iter().enumerate().rev() {
            z = Eu * &z - inv.forced(Ku, &inv.B_u, l, true);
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
        let part = |d: &crate::linalg::spectral::Diagonalization,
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

    /// The forced response of span l's acceleration cubics at offset `a`
    /// (reversed for the backward part), mode by mode: `add(i, j, g)` for each
    /// mode i and each basis function j nonzero on the span, whose columns
    /// (j, k) then carry `g W_ik sign dy_k` (shared by the column maps and the
    /// values).
    fn forced_gains(
        &self,
        p: &ModalPart,
        l: usize,
        a: f64,
        reversed: bool,
        mut add: impl FnMut(usize, usize, Complex<f64>),
    ) {
        let h = self.basis.span_width(l);
        let fact = [1.0, 1.0, 2.0, 6.0];
        // K_m(a) per eigenvalue, m = 0..=3.
        let K: Vec<[Complex<f64>; 4]> = p
            .lambda
            .iter()
            .map(|&l| std::array::from_fn(|m| phi(m + 1, l * a) * a.powi(m as i32 + 1)))
            .collect();
        for j in 0..self.basis.n_basis {
            let mut poly = self.basis.acceleration_poly(l, j);
            if reversed {
                poly = reverse_poly(poly, h);
            }
            if poly.iter().all(|&x| x == 0.0) {
                continue;
            }
            for (i, Ki) in K.iter().enumerate() {
                let g: Complex<f64> = (0..4)
                    .map(|m| Ki[m] * (poly[m] * fact[m] / self.tf.powi(m as i32 + 2)))
                    .sum();
                add(i, j, g);
            }
        }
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
        // e^{lambda_i a} once per eigenvalue, not once per column.
        let e: Vec<Complex<f64>> = p.lambda.iter().map(|&l| (l * a).exp()).collect();
        let mut w = DMatrix::from_fn(n, 2 * self.basis.n_basis, |i, c| p.z[knot][(i, c)] * e[i]);
        let sign = if reversed { -1.0 } else { 1.0 };
        self.forced_gains(p, l, a, reversed, |i, j, g| {
            for k in 0..2 {
                w[(i, 2 * j + k)] += g * p.W[(i, k)] * (sign * self.dy[k]);
            }
        });
        (&p.V * w).map(|x| x.re)
    }

    /// The convolutions of (11) (forward, stable part) and (12) (backward,
    /// unstable part) over one knot span: `sum_m a_m m! K_m B` per
    /// coefficient for span l (or a part of it: the length is in K), the
    /// acceleration polynomial taken from the span's left end (forward) or,
    /// reversed, from its right end (backward).
    fn forced(
        &self,
        K: &[DMatrix<f64>; 4],
        B: &DMatrix<f64>,
        l: usize,
        reversed: bool,
    ) -> DMatrix<f64> {
        let h = self.basis.span_width(l);
        let nb = self.basis.n_basis;
        let fact = [1.0, 1.0, 2.0, 6.0];
        let mut out = DMatrix::zeros(B.nrows(), 2 * nb);
        for j in 0..nb {
            let mut a = self.basis.acceleration_poly(l, j); // in x = s - s_l, x in [0, h_l]
            if reversed {
                a = reverse_poly(a, h);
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
        let nc = 2 * self.basis.n_basis;
        let free = |p: &ModalPart, knot: usize, dt: f64| {
            let ex: Vec<Complex<f64>> = p.lambda.iter().map(|&l| (l * dt).exp()).collect();
            let e = DMatrix::from_fn(p.lambda.len(), nc, |i, c| p.z[knot][(i, c)] * ex[i]);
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
        let (l, a, b) = self.span_offsets(t);
        (
            self.modal_state(ps, l, l, a, false),
            self.modal_state(pu, l + 1, l, b, true),
        )
    }

    /// `(q~1 c, q~2 c)` at time t for the flat coefficients c, without the
    /// column maps (the modal path: n complex numbers per part instead of
    /// n x 2N); None when the parts do not diagonalize.
    pub fn decoupled_values(
        &self,
        t: f64,
        c: &DVector<f64>,
    ) -> Option<(DVector<f64>, DVector<f64>)> {
        let [ps, pu] = self.modal.as_ref()?;
        let spans = self.basis.spans();
        let free = |p: &ModalPart, knot: usize, dt: f64| {
            let n = p.lambda.len();
            let zc = &p.z[knot] * c.map(|x| Complex::new(x, 0.0));
            let w = DVector::from_fn(n, |i, _| zc[i] * (p.lambda[i] * dt).exp());
            (&p.V * w).map(|x| x.re)
        };
        Some(if t <= 0.0 {
            (DVector::zeros(ps.lambda.len()), free(pu, 0, -t))
        } else if t >= self.tf {
            (
                free(ps, spans, t - self.tf),
                DVector::zeros(pu.lambda.len()),
            )
        } else {
            let (l, a, b) = self.span_offsets(t);
            (
                self.modal_value(ps, l, l, a, false, c),
                self.modal_value(pu, l + 1, l, b, true, c),
            )
        })
    }

    /// [`SplineInverse::modal_state`] times the flat coefficients c.
    fn modal_value(
        &self,
        p: &ModalPart,
        knot: usize,
        l: usize,
        a: f64,
        reversed: bool,
        c: &DVector<f64>,
    ) -> DVector<f64> {
        let n = p.lambda.len();
        let zc = &p.z[knot] * c.map(|x| Complex::new(x, 0.0));
        let mut w = DVector::from_fn(n, |i, _| zc[i] * (p.lambda[i] * a).exp());
        let sign = if reversed { -1.0 } else { 1.0 };
        self.forced_gains(p, l, a, reversed, |i, j, g| {
            for k in 0..2 {
                w[i] += g * p.W[(i, k)] * (sign * self.dy[k] * c[2 * j + k]);
            }
        });
        (&p.V * w).map(|x| x.re)
    }

    /// [`SplineInverse::decoupled_columns`] by augmented matrix exponentials
    /// (any J_s, J_u; the reference for the modal path).
    pub fn decoupled_columns_expm(&self, t: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        let zd = self.zd;
        let spans = self.basis.spans();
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
        let (l, a, b) = self.span_offsets(t);
        let (Es, Ks) = polynomial_step(&zd.J_s, a);
        let (Eu, Ku) = polynomial_step(&(-&zd.J_u), b);
        let zs = &Es * &self.z_s[l] + self.forced(&Ks, &self.B_s, l, false);
        let zu = &Eu * &self.z_u[l + 1] - self.forced(&Ku, &self.B_u, l, true);
        (zs, zu)
    }

    /// The span l holding t in (0, tf) and the times from its ends: (l, t - tf s_l, tf s_{l+1} - t).
    fn span_offsets(&self, t: f64) -> (usize, f64, f64) {
        let l = self.basis.span_of(t / self.tf);
        let start = self.tf * self.basis.span_start(l);
        let a = (t - start).max(0.0);
        (
            l,
            a,
            (start + self.tf * self.basis.span_width(l) - t).max(0.0),
        )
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

    fn qbar_values_into(&self, t: f64, c: &DVector<f64>, out: &mut [f64]) {
        match self.decoupled_values(t, c) {
            Some((a, b)) => out.copy_from_slice((&self.zd.X_s * a + &self.zd.X_u * b).as_slice()),
            None => out.copy_from_slice((SplineInverse::qbar_columns(self, t) * c).as_slice()),
        }
    }
}
