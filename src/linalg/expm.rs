//! The one Van Loan exponential: the integrals of `e^{J (w - s)}` against the
//! monomials `s^m / m!` up to cubics, read off one augmented matrix
//! exponential. The spline inverse integrates its cubic accelerations span by
//! span with it, the nonlinear inverse its cubic remainder step by step.
#![allow(non_snake_case)]

use nalgebra::DMatrix;

/// `K_m(w) = int_0^w e^{J (w - s)} s^m / m! ds`, m = 0..=3, and `e^{J w}`,
/// from the exponential of the block matrix [[J, I, 0, 0, 0], [0, 0, I, 0, 0],
/// .., [0, .., 0]] w (Van Loan, 1978).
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polynomial_step_matches_quadrature() {
        let J = DMatrix::from_row_slice(2, 2, &[-3.0, 2.0, -1.0, -0.5]);
        let h = 0.3;
        let (E, K) = polynomial_step(&J, h);
        assert!((E - (&J * h).exp()).amax() < 1e-14);
        let (x, w) = crate::model::modes::gauss_legendre(20);
        let fact = [1.0, 1.0, 2.0, 6.0];
        for m in 0..4 {
            let mut q = DMatrix::zeros(2, 2);
            for (xi, wi) in x.iter().zip(&w) {
                let s = 0.5 * h * (xi + 1.0);
                q += (&J * (h - s)).exp() * (s.powi(m as i32) / fact[m] * 0.5 * h * wi);
            }
            assert!((&K[m] - q).amax() < 1e-15, "m = {m}");
        }
    }
}
