//! Spectral tools on real matrices: eigenvalues, the matrix sign function
//! (scaled Newton iteration, LU only: it needs no eigenvectors and no Schur
//! reordering; `P_s = (I - sign A) / 2` projects onto the stable subspace),
//! orthonormal range bases of projectors, and diagonalizations
//! `J = V diag(lambda) V^-1` whose exponentials cost one complex exponential
//! per eigenvalue.
#![allow(non_snake_case)]

use nalgebra::{Complex, DMatrix, DVector};

use crate::error::{Error, Result};

/// Relative accuracy to which `V diag(lambda) V^-1` must reproduce J for the
/// diagonalization to be used.
pub const DIAGONALIZATION_TOL: f64 = 1e-12;

/// `J = V diag(lambda) V^-1` for a real matrix with distinct eigenvalues.
/// Complex eigenvalues come in conjugate pairs with conjugate eigenvectors, so
/// every real function of J computed through it is real up to rounding.
#[derive(Debug, Clone)]
pub struct Diagonalization {
    pub lambda: Vec<Complex<f64>>,
    pub V: DMatrix<Complex<f64>>,
    pub V_inv: DMatrix<Complex<f64>>,
}

impl Diagonalization {
    /// Diagonalize `J` (n x n) or return None when its eigenvalues are not
    /// distinct, or `||V diag(lambda) V^-1 - J||_F > DIAGONALIZATION_TOL ||J||_F`,
    /// or V is too ill-conditioned (`||V||_F ||V^-1||_F > 1e6`; the paper's
    /// `J_s`, `J_u` have about 50) for `e^{J t}` through it to keep 1e-10.
    pub fn new(J: &DMatrix<f64>) -> Option<Self> {
        if J.nrows() == 0 {
            return None;
        }
        Self::with_eigenvalues(J, eigenvalues(J).ok()?)
    }

    /// [`Diagonalization::new`] with J's eigenvalues known (to rounding).
    pub fn with_eigenvalues(J: &DMatrix<f64>, mut lam: Vec<Complex<f64>>) -> Option<Self> {
        let n = J.nrows();
        if n == 0 || lam.len() != n {
            return None;
        }
        let scale = lam.iter().map(|z| z.norm()).fold(0.0, f64::max);
        if !(scale > 0.0) {
            return None;
        }
        // Exactly conjugate pairs, upper half-plane first.
        for z in lam.iter_mut() {
            if z.im.abs() <= 1e-12 * scale {
                z.im = 0.0;
            }
        }
        lam.sort_by(|a, b| a.re.total_cmp(&b.re).then(b.im.total_cmp(&a.im)));
        let mut lambda = Vec::with_capacity(n);
        let mut cols: Vec<DVector<Complex<f64>>> = Vec::with_capacity(n);
        let Jc = J.map(|x| Complex::new(x, 0.0));
        let mut i = 0;
        while i < lam.len() {
            let z = lam[i];
            let v = null_vector(&Jc, z)?;
            lambda.push(z);
            cols.push(v.clone());
            if z.im != 0.0 {
                // Its conjugate must be next; it takes the conjugate vector.
                let w = *lam.get(i + 1)?;
                if (w - z.conj()).norm() > 1e-9 * scale {
                    return None;
                }
                lambda.push(z.conj());
                cols.push(v.map(|c| c.conj()));
                i += 2;
            } else {
                i += 1;
            }
        }
        for a in 0..n {
            for b in a + 1..n {
                if (lambda[a] - lambda[b]).norm() <= 1e-9 * scale {
                    return None;
                }
            }
        }
        let V = DMatrix::from_columns(&cols);
        let V_inv = V.clone().try_inverse()?;
        if V.norm() * V_inv.norm() > 1e6 {
            return None;
        }
        // Rayleigh refinement: the eigenvalues given may be A's, off by rounding.
        let Jc_V = &Jc * &V;
        for k in 0..n {
            lambda[k] = V_inv.row(k).transpose().dot(&Jc_V.column(k));
        }
        for k in 1..n {
            if lambda[k - 1].im > 0.0 && cols[k] == cols[k - 1].map(|c| c.conj()) {
                lambda[k] = lambda[k - 1].conj();
            }
        }
        for l in lambda.iter_mut() {
            if l.im.abs() <= 1e-12 * scale {
                l.im = 0.0;
            }
        }
        let L = DMatrix::from_diagonal(&DVector::from_vec(lambda.clone()));
        let back = (&V * L * &V_inv).map(|c| c.re);
        if !((back - J).norm() <= DIAGONALIZATION_TOL * J.norm()) {
            return None;
        }
        Some(Diagonalization { lambda, V, V_inv })
    }

    /// `e^{J t}`, real.
    pub fn exp(&self, t: f64) -> DMatrix<f64> {
        let n = self.lambda.len();
        let mut out = DMatrix::zeros(n, n);
        for (k, l) in self.lambda.iter().enumerate() {
            let e = (l * t).exp();
            for r in 0..n {
                let a = self.V[(r, k)] * e;
                for c in 0..n {
                    out[(r, c)] += (a * self.V_inv[(k, c)]).re;
                }
            }
        }
        out
    }
}

/// Unit null vector of `J - z I` by inverse iteration: two solves with the
/// shift `z (1 + 1e-10)` (so that no pivot is exactly zero) leave the other
/// eigenvectors' share at `(1e-10 |z| / gap)^2`. The caller checks the result.
fn null_vector(J: &DMatrix<Complex<f64>>, z: Complex<f64>) -> Option<DVector<Complex<f64>>> {
    let n = J.nrows();
    let mut m = J.clone();
    let shift = z + z * 1e-10 + Complex::new(1e-300, 0.0);
    for i in 0..n {
        m[(i, i)] -= shift;
    }
    let lu = m.lu();
    // A start with a share of every eigenvector.
    let mut v = DVector::from_fn(n, |i, _| {
        Complex::new(1.0 + 0.37 * i as f64, 0.11 * i as f64)
    });
    for _ in 0..2 {
        v = lu.solve(&v)?;
        let norm = v.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return None;
        }
        v /= Complex::new(norm, 0.0);
    }
    // A fixed phase: the largest component real and positive.
    let big = (0..n).max_by(|&a, &b| v[a].norm().total_cmp(&v[b].norm()))?;
    let phase = v[big].conj() / v[big].norm();
    Some(v.map(|c| c * phase))
}

pub fn inverse(what: &str, m: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    m.clone()
        .try_inverse()
        .ok_or_else(|| Error::Singular { what: what.into() })
}

/// Eigenvalues of a real square matrix via a real Schur form that cannot
/// iterate without end.
pub fn eigenvalues(m: &DMatrix<f64>) -> Result<Vec<Complex<f64>>> {
    let schur = nalgebra::linalg::Schur::try_new(m.clone(), 1e-14, 10_000).ok_or_else(|| {
        Error::NoConvergence {
            what: "Schur decomposition of A".into(),
            detail: "QR iteration exceeded 10000 sweeps".into(),
        }
    })?;
    Ok(schur.complex_eigenvalues().iter().copied().collect())
}

/// The matrix sign function by Newton's iteration with determinant scaling,
/// `S <- (mu S + (mu S)^-1) / 2`, `mu = |det S|^(-1/n)` (Higham, *Functions of
/// Matrices*, Sec. 5.5).
pub fn matrix_sign(a: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = a.nrows();
    let mut s = a.clone();
    for it in 0..100 {
        let lu = s.clone().lu();
        let inv = lu.try_inverse().ok_or_else(|| Error::Singular {
            what: "A (an eigenvalue at zero) in the sign iteration".into(),
        })?;
        let det = lu.determinant().abs();
        let mu = if it < 20 && det.is_finite() && det > 0.0 {
            det.powf(-1.0 / n as f64)
        } else {
            1.0
        };
        let next = (&s * mu + inv / mu) * 0.5;
        let change = (&next - &s).norm();
        let size = next.norm();
        s = next;
        if change <= 1e-13 * size {
            return Ok(s);
        }
    }
    Err(Error::NoConvergence {
        what: "matrix sign iteration".into(),
        detail: "no convergence in 100 Newton steps (A is close to non-hyperbolic)".into(),
    })
}

/// Orthonormal basis of the range of a projector: the first `rank` columns of
/// Q in a column-pivoted QR of it. (nalgebra's SVD returned a singular vector
/// 7e-3 off for one physical robot; pivoted QR reproduces the subspace to
/// rounding, and the caller checks `A X = X J` anyway.)
pub fn range_basis(p: &DMatrix<f64>, rank: usize) -> Result<DMatrix<f64>> {
    let n = p.nrows();
    let qr = p.clone().col_piv_qr();
    let r = qr.r();
    let diag: Vec<f64> = (0..n.min(p.ncols())).map(|i| r[(i, i)].abs()).collect();
    let top = diag.iter().cloned().fold(0.0, f64::max);
    let found = diag.iter().filter(|&&d| d > 1e-6 * top).count();
    if found != rank {
        return Err(Error::NoConvergence {
            what: "invariant subspace".into(),
            detail: format!("projector has rank {found}, eigenvalue count says {rank}"),
        });
    }
    Ok(qr.q().columns(0, rank).into_owned())
}
