//! Clamped-free assumed modes of an Euler-Bernoulli link (MODEL.md Sec. 3) and
//! their modal integrals.
//!
//! `phi_j(x) = cosh(b_j x) - cos(b_j x) - s_j (sinh(b_j x) - sin(b_j x))`, with
//! `b_j l` the j-th root of `1 + cos z cosh z = 0` and
//! `s_j = (cosh b_j l + cos b_j l) / (sinh b_j l + sin b_j l)`, so that
//! `int_0^l phi_j^2 = l` and `phi_j(l) = 2 (-1)^(j+1)`.
//!
//! For higher modes `cosh - s sinh` cancels catastrophically (cosh(17.3) ~ 1.6e7),
//! so the hyperbolic part is evaluated as `((1-s) e^z + (1+s) e^-z) / 2` with
//! `1 - s` computed without cancellation.

use crate::error::{Error, Result};

/// The j-th (1-based) root of `1 + cos z cosh z = 0`, to machine precision.
///
/// Newton on the well-scaled form `g(z) = cos z + 1 / cosh z`, started from the
/// asymptote `(2j - 1) pi / 2`.
pub fn clamped_free_root(j: usize) -> f64 {
    assert!(j >= 1, "mode numbers start at 1");
    let mut z = (2.0 * j as f64 - 1.0) * std::f64::consts::FRAC_PI_2;
    if j == 1 {
        z = 1.875;
    }
    for _ in 0..100 {
        let g = z.cos() + 1.0 / z.cosh();
        let dg = -z.sin() - z.tanh() / z.cosh();
        let step = g / dg;
        z -= step;
        if step.abs() < 1e-16 * z {
            break;
        }
    }
    z
}

/// The clamped-free modes of one link and the integrals the dynamics need.
#[derive(Debug, Clone)]
pub struct LinkModes {
    /// Link length l [m].
    pub length: f64,
    /// b_j [1/m], j = 1..n.
    pub beta: Vec<f64>,
    /// s_j.
    pub s: Vec<f64>,
    /// 1 - s_j, computed without cancellation.
    one_minus_s: Vec<f64>,
    /// `int_0^l phi_j dx` [m].
    pub int_phi: Vec<f64>,
    /// `int_0^l x phi_j dx` [m^2].
    pub int_x_phi: Vec<f64>,
    /// `int_0^l phi_i phi_j dx` [m], row-major n x n.
    pub int_phi_phi: Vec<f64>,
    /// `phi_j(l)`.
    pub tip: Vec<f64>,
    /// `phi_j'(l)` [1/m].
    pub tip_slope: Vec<f64>,
}

impl LinkModes {
    /// Modes 1..=n of a clamped-free link of length `length`.
    pub fn new(length: f64, n: usize) -> Result<Self> {
        if !(length.is_finite() && length > 0.0) {
            return Err(Error::invalid("link length", "finite and > 0", length));
        }
        if !(1..=crate::model::params::MAX_MODES).contains(&n) {
            return Err(Error::invalid("n_modes", "an integer in 1..=6", n));
        }
        let mut beta = Vec::with_capacity(n);
        let mut s = Vec::with_capacity(n);
        let mut oms = Vec::with_capacity(n);
        for j in 1..=n {
            let z = clamped_free_root(j);
            let den = z.sinh() + z.sin();
            beta.push(z / length);
            s.push((z.cosh() + z.cos()) / den);
            // sinh z - cosh z = -e^-z exactly, so 1 - s has no cancellation.
            oms.push((z.sin() - z.cos() - (-z).exp()) / den);
        }
        let mut m = LinkModes {
            length,
            beta,
            s,
            one_minus_s: oms,
            int_phi: vec![0.0; n],
            int_x_phi: vec![0.0; n],
            int_phi_phi: vec![0.0; n * n],
            tip: vec![0.0; n],
            tip_slope: vec![0.0; n],
        };
        m.integrate();
        Ok(m)
    }

    pub fn n(&self) -> usize {
        self.beta.len()
    }

    /// `(phi_j, phi_j', phi_j'')` at `x` [m].
    pub fn shape(&self, j: usize, x: f64) -> (f64, f64, f64) {
        let b = self.beta[j];
        let z = b * x;
        let (s, oms) = (self.s[j], self.one_minus_s[j]);
        let (ep, em) = (z.exp(), (-z).exp());
        let ops = 1.0 + s;
        // cosh z - s sinh z and sinh z - s cosh z, without cancellation.
        let ch = 0.5 * (oms * ep + ops * em);
        let sh = 0.5 * (oms * ep - ops * em);
        let (c, sn) = (z.cos(), z.sin());
        let phi = ch - c + s * sn;
        let dphi = b * (sh + sn + s * c);
        let ddphi = b * b * (ch + c - s * sn);
        (phi, dphi, ddphi)
    }

    /// `phi_j(x)`.
    pub fn phi(&self, j: usize, x: f64) -> f64 {
        self.shape(j, x).0
    }

    fn integrate(&mut self) {
        let n = self.n();
        let l = self.length;
        // Composite Gauss-Legendre: the integrands are smooth with at most
        // ~2 n half-waves, so 16 panels of 16 points are exact to rounding.
        let (gx, gw) = gauss_legendre(16);
        let panels = 16;
        let h = l / panels as f64;
        let mut vals = vec![0.0; n];
        for p in 0..panels {
            let a = p as f64 * h;
            for (xi, wi) in gx.iter().zip(&gw) {
                let x = a + 0.5 * h * (xi + 1.0);
                let w = 0.5 * h * wi;
                for (j, v) in vals.iter_mut().enumerate() {
                    *v = self.phi(j, x);
                }
                for i in 0..n {
                    self.int_phi[i] += w * vals[i];
                    self.int_x_phi[i] += w * x * vals[i];
                    for j in 0..n {
                        self.int_phi_phi[i * n + j] += w * vals[i] * vals[j];
                    }
                }
            }
        }
        for j in 0..n {
            let (phi, dphi, _) = self.shape(j, l);
            self.tip[j] = phi;
            self.tip_slope[j] = dphi;
        }
    }
}

/// Gauss-Legendre nodes and weights on [-1, 1] with `n` points.
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n {
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            // Legendre recurrence for P_n(z) and P_n'(z).
            let (mut p0, mut p1) = (1.0, z);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            dp = n as f64 * (z * p1 - p0) / (z * z - 1.0);
            let dz = p1 / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        x[i] = z;
        w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
    (x, w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roots_match_the_tabulated_values() {
        let table = [
            1.875104068711961,
            4.694091132974175,
            7.854757438237613,
            10.995540734875467,
            14.13716839104647,
            17.278759532088237,
        ];
        for (j, r) in table.iter().enumerate() {
            let z = clamped_free_root(j + 1);
            assert!((z - r).abs() < 1e-13, "root {}: {z} vs {r}", j + 1);
            assert!((1.0 + z.cos() * z.cosh()).abs() < 1e-9 * z.cosh());
        }
    }

    #[test]
    fn modes_are_normalized_orthogonal_with_tip_plus_minus_two() {
        for &l in &[5.0, 0.7, 12.0] {
            let m = LinkModes::new(l, 6).unwrap();
            for i in 0..6 {
                for j in 0..6 {
                    let want = if i == j { l } else { 0.0 };
                    let got = m.int_phi_phi[i * 6 + j];
                    assert!((got - want).abs() < 1e-12 * l, "l={l} ({i},{j}): {got}");
                }
                let sign = if i % 2 == 0 { 2.0 } else { -2.0 };
                assert!((m.tip[i] - sign).abs() < 1e-12, "tip {i}: {}", m.tip[i]);
                // phi(0) = phi'(0) = 0, phi''(l) = 0 (clamped-free).
                let (p0, d0, _) = m.shape(i, 0.0);
                assert!(p0.abs() < 1e-14 && d0.abs() < 1e-14 * m.beta[i]);
                let (_, _, dd) = m.shape(i, l);
                assert!(dd.abs() < 1e-9 * m.beta[i].powi(2), "phi''(l) = {dd}");
            }
        }
    }

    #[test]
    fn modal_integrals_match_closed_forms() {
        // int phi = [sinh z - sin z - s (cosh z + cos z) + 2 s] / b, z = b l;
        // int x phi by parts with phi's antiderivative, checked against
        // an independent 200-point trapezoid-free Simpson rule.
        let m = LinkModes::new(5.0, 3).unwrap();
        for j in 0..3 {
            let (b, s) = (m.beta[j], m.s[j]);
            let z = b * 5.0;
            let closed = (z.sinh() - z.sin() - s * (z.cosh() + z.cos()) + 2.0 * s) / b;
            assert!(
                (m.int_phi[j] - closed).abs() < 1e-12,
                "{j}: {} vs {closed}",
                m.int_phi[j]
            );
            let n = 20000;
            let h = 5.0 / n as f64;
            let simpson: f64 = (0..=n)
                .map(|k| {
                    let x = k as f64 * h;
                    let w = if k == 0 || k == n {
                        1.0
                    } else if k % 2 == 1 {
                        4.0
                    } else {
                        2.0
                    };
                    w * x * m.phi(j, x)
                })
                .sum::<f64>()
                * h
                / 3.0;
            assert!(
                (m.int_x_phi[j] - simpson).abs() < 1e-11,
                "{j}: {} vs {simpson}",
                m.int_x_phi[j]
            );
        }
    }

    #[test]
    fn gauss_legendre_integrates_polynomials_exactly() {
        let (x, w) = gauss_legendre(8);
        for deg in 0..16 {
            let got: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(deg)).sum();
            let want = if deg % 2 == 0 {
                2.0 / (deg as f64 + 1.0)
            } else {
                0.0
            };
            assert!((got - want).abs() < 1e-14, "deg {deg}");
        }
    }
}
