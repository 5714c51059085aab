//! Forward-mode automatic differentiation: a scalar trait the dynamics are
//! written against, implemented by `f64` (values) and by [`Dual`] (values plus
//! `N` directional derivatives carried alongside, exact to rounding).
//!
//! `x = re + sum_k eps_k d_k` with `eps_j eps_k = 0`: every operation applies
//! the chain rule to the `N` tangents, so `f(x0 + eps d)` returns `f(x0)` and
//! the directional derivatives `f'(x0) d_k` in one pass.

use std::ops::{Add, AddAssign, Mul, Neg, Sub, SubAssign};

/// The arithmetic the dynamics need: a field with `sin_cos`.
pub trait Real:
    Copy
    + From<f64>
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Neg<Output = Self>
    + Mul<f64, Output = Self>
    + AddAssign
    + SubAssign
{
    fn sin_cos(self) -> (Self, Self);
    /// The value without the tangents.
    fn value(self) -> f64;
}

impl Real for f64 {
    #[inline(always)]
    fn sin_cos(self) -> (f64, f64) {
        f64::sin_cos(self)
    }
    #[inline(always)]
    fn value(self) -> f64 {
        self
    }
}

/// A value with `N` tangents.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dual<const N: usize> {
    pub re: f64,
    pub eps: [f64; N],
}

impl<const N: usize> Dual<N> {
    /// `re` with the given tangents.
    #[inline(always)]
    pub fn new(re: f64, eps: [f64; N]) -> Self {
        Dual { re, eps }
    }

    /// The same value with tangent `k` set to `v`.
    #[inline(always)]
    pub fn with_tangent(mut self, k: usize, v: f64) -> Self {
        self.eps[k] = v;
        self
    }
}

impl<const N: usize> From<f64> for Dual<N> {
    #[inline(always)]
    fn from(re: f64) -> Self {
        Dual { re, eps: [0.0; N] }
    }
}

impl<const N: usize> Add for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn add(mut self, o: Self) -> Self {
        self.re += o.re;
        for k in 0..N {
            self.eps[k] += o.eps[k];
        }
        self
    }
}

impl<const N: usize> Sub for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn sub(mut self, o: Self) -> Self {
        self.re -= o.re;
        for k in 0..N {
            self.eps[k] -= o.eps[k];
        }
        self
    }
}

impl<const N: usize> Mul for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        let mut eps = [0.0; N];
        for k in 0..N {
            eps[k] = self.re * o.eps[k] + self.eps[k] * o.re;
        }
        Dual {
            re: self.re * o.re,
            eps,
        }
    }
}

impl<const N: usize> Mul<f64> for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(mut self, s: f64) -> Self {
        self.re *= s;
        for k in 0..N {
            self.eps[k] *= s;
        }
        self
    }
}

impl<const N: usize> Neg for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self * -1.0
    }
}

impl<const N: usize> AddAssign for Dual<N> {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}

impl<const N: usize> SubAssign for Dual<N> {
    #[inline(always)]
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}

impl<const N: usize> Real for Dual<N> {
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.re.sin_cos();
        let mut ds = [0.0; N];
        let mut dc = [0.0; N];
        for k in 0..N {
            ds[k] = c * self.eps[k];
            dc[k] = -s * self.eps[k];
        }
        (Dual { re: s, eps: ds }, Dual { re: c, eps: dc })
    }
    #[inline(always)]
    fn value(self) -> f64 {
        self.re
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f<T: Real>(x: T, y: T) -> T {
        let (s, c) = (x * y).sin_cos();
        s * x + c * c * 3.0 - y
    }

    #[test]
    fn tangents_are_the_directional_derivatives() {
        let (x, y) = (0.7, -1.3);
        let d = f(Dual::new(x, [1.0, 0.0]), Dual::new(y, [0.0, 1.0]));
        let h = 1e-6;
        let fx = (f(x + h, y) - f(x - h, y)) / (2.0 * h);
        let fy = (f(x, y + h) - f(x, y - h)) / (2.0 * h);
        assert!((d.re - f(x, y)).abs() < 1e-15);
        assert!((d.eps[0] - fx).abs() < 1e-8 && (d.eps[1] - fy).abs() < 1e-8);
    }
}
