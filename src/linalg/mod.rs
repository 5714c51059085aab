//! Linear algebra with nothing physical in it: dual numbers, the Van Loan
//! exponential, spectral tools, GMRES, a banded LU and Anderson mixing, and two small
//! dense helpers for hand-indexed hot loops.

pub mod anderson;
pub mod banded;
pub mod dual;
pub mod expm;
pub mod krylov;
pub mod spectral;

use nalgebra::DMatrix;

/// Row-major copy of a matrix (for the hot loops that index it by hand).
pub fn row_major(m: &DMatrix<f64>) -> Vec<f64> {
    m.transpose().as_slice().to_vec()
}

/// `y += sign A x` for a row-major A (y.len() x x.len()).
#[inline]
pub fn gemv(a: &[f64], x: &[f64], y: &mut [f64], sign: f64) {
    let cols = x.len();
    for (i, yi) in y.iter_mut().enumerate() {
        let row = &a[i * cols..(i + 1) * cols];
        *yi += sign * row.iter().zip(x).map(|(r, v)| r * v).sum::<f64>();
    }
}
