//! The desired output trajectory family (5) of the paper:
//!
//! ```text
//! y_d,k(t) = y0_k + dy_k [ s - sum_i c_ik / (2 pi i) sin(2 pi i s) ],  s = t / tf in [0, 1],
//! sum_i c_ik = 1,  dy = yf - y0,
//! ```
//!
//! held at `y0` before 0 and at `yf` after `tf`. The column sums make `y_d'`
//! vanish at both ends; `y_d''` vanishes there for any coefficients, so the
//! maneuver is rest-to-rest. `c = (1, 0, .., 0)` is the cycloid, the paper's
//! "heuristic sinusoidal acceleration profile".

use crate::error::{check_finite, Error, Result};

/// Tolerance on the column sums of the coefficients.
pub const COLUMN_SUM_TOL: f64 = 1e-9;

/// Largest |yf - y0| [rad], speed and acceleration [rad/s^2] of a maneuver.
pub const MAX_SCALE: f64 = 1e150;

/// The phases of the harmonics 1..=n at scaled time s: `(w_i, sin(w_i s),
/// cos(w_i s))` with `w_i = 2 pi i`, by the angle-addition recurrence from
/// the first harmonic's (one `sin_cos` per sample instead of one per
/// harmonic: the inverse evaluates these at every sample of every call).
/// The recurrence's rounding grows like i eps, as the rounding of the
/// argument `w_i s` of a direct `sin_cos` does.
pub fn phases(s: f64, n: usize) -> impl Iterator<Item = (f64, f64, f64)> {
    let w1 = 2.0 * std::f64::consts::PI;
    let (s1, c1) = (w1 * s).sin_cos();
    (0..n).scan((0.0, 1.0), move |(sn, cs), i| {
        (*sn, *cs) = (*sn * c1 + *cs * s1, *cs * c1 - *sn * s1);
        Some((w1 * (i + 1) as f64, *sn, *cs))
    })
}

#[derive(Debug, Clone, PartialEq)]
pub struct Harmonic {
    pub y0: [f64; 2],
    pub yf: [f64; 2],
    pub tf: f64,
    /// `coeffs[i][k]` = c_(i+1),k: harmonic i + 1 of output k.
    pub coeffs: Vec<[f64; 2]>,
}

/// Value, rate and acceleration of the two outputs at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputSample {
    pub y: [f64; 2],
    pub dy: [f64; 2],
    pub ddy: [f64; 2],
}

impl Harmonic {
    pub fn new(y0: [f64; 2], yf: [f64; 2], tf: f64, coeffs: Vec<[f64; 2]>) -> Result<Self> {
        check_finite("y0", &y0)?;
        check_finite("yf", &yf)?;
        if !(tf.is_finite() && tf > 0.0) {
            return Err(Error::invalid("tf", "finite and > 0", tf));
        }
        if coeffs.is_empty() {
            return Err(Error::shape("coeffs", "(n, 2) with n >= 1", "(0, 2)"));
        }
        let flat: Vec<f64> = coeffs.iter().flatten().copied().collect();
        check_finite("coeffs", &flat)?;
        for k in 0..2 {
            let s: f64 = coeffs.iter().map(|c| c[k]).sum();
            if (s - 1.0).abs() > COLUMN_SUM_TOL {
                return Err(Error::invalid(
                    format!("coeffs[:, {k}]"),
                    "a column summing to 1 (so that the output starts and ends at rest)",
                    format!("a sum of {s}"),
                ));
            }
        }
        let h = Harmonic { y0, yf, tf, coeffs };
        h.check_scale()?;
        Ok(h)
    }

    /// The maneuver's size and speed must stay far inside f64: otherwise y_d'
    /// and y_d'' (and everything the inverse builds from them) overflow.
    fn check_scale(&self) -> Result<()> {
        let d = self.delta();
        let dmax = d[0].abs().max(d[1].abs());
        let csum = (0..2)
            .map(|k| {
                self.coeffs
                    .iter()
                    .enumerate()
                    .map(|(i, c)| c[k].abs() * 2.0 * std::f64::consts::PI * (i + 1) as f64)
                    .sum::<f64>()
            })
            .fold(0.0, f64::max);
        let peak = dmax * (1.0 + csum) / (self.tf * self.tf);
        let fine = |v: f64| v.is_finite() && v <= MAX_SCALE;
        if !(fine(dmax) && fine(dmax / self.tf) && fine(peak)) {
            return Err(Error::invalid(
                "the maneuver's peak acceleration |yf - y0| (1 + sum_i |c_ik| 2 pi i) / tf^2",
                format!(
                    "finite and <= {MAX_SCALE:.0e} rad/s^2 (a longer tf or a smaller maneuver)"
                ),
                format!(
                    "{peak:.3e} (tf = {:e} s, |yf - y0| = {dmax:e} rad)",
                    self.tf
                ),
            ));
        }
        Ok(())
    }

    /// The cycloid: c = (1, 0, ..., 0) with `n` harmonics.
    pub fn cycloidal(y0: [f64; 2], yf: [f64; 2], tf: f64, n: usize) -> Result<Self> {
        let mut c = vec![[0.0, 0.0]; n.max(1)];
        c[0] = [1.0, 1.0];
        Harmonic::new(y0, yf, tf, c)
    }

    pub fn n_harmonics(&self) -> usize {
        self.coeffs.len()
    }

    pub fn delta(&self) -> [f64; 2] {
        [self.yf[0] - self.y0[0], self.yf[1] - self.y0[1]]
    }

    /// `y_d`, `y_d'`, `y_d''` at time t [s].
    pub fn sample(&self, t: f64) -> OutputSample {
        let tf = self.tf;
        if t <= 0.0 {
            return OutputSample {
                y: self.y0,
                dy: [0.0; 2],
                ddy: [0.0; 2],
            };
        }
        if t >= tf {
            return OutputSample {
                y: self.yf,
                dy: [0.0; 2],
                ddy: [0.0; 2],
            };
        }
        let s = t / tf;
        let d = self.delta();
        let mut out = OutputSample {
            y: [s, s],
            dy: [1.0, 1.0],
            ddy: [0.0; 2],
        };
        for (c, (w, sn, cs)) in self.coeffs.iter().zip(phases(s, self.coeffs.len())) {
            for k in 0..2 {
                out.y[k] -= c[k] * sn / w;
                out.dy[k] -= c[k] * cs;
                out.ddy[k] += c[k] * w * sn;
            }
        }
        for k in 0..2 {
            out.y[k] = self.y0[k] + d[k] * out.y[k];
            out.dy[k] *= d[k] / tf;
            out.ddy[k] *= d[k] / (tf * tf);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_finite_differences_and_ends_are_at_rest() {
        let tr = Harmonic::new(
            [-0.7, 0.8],
            [0.7, 2.4],
            3.0,
            vec![[0.8, 1.3], [0.5, -0.6], [-0.3, 0.3]],
        )
        .unwrap();
        let h = 1e-5;
        for &t in &[0.3, 1.1, 2.9] {
            let (a, b, c) = (tr.sample(t - h), tr.sample(t), tr.sample(t + h));
            for k in 0..2 {
                assert!(((c.y[k] - a.y[k]) / (2.0 * h) - b.dy[k]).abs() < 1e-8);
                assert!(((c.dy[k] - a.dy[k]) / (2.0 * h) - b.ddy[k]).abs() < 1e-8);
            }
        }
        for t in [0.0, 3.0] {
            let s = tr.sample(t);
            assert!(s.dy.iter().chain(&s.ddy).all(|v| v.abs() < 1e-12));
        }
        let s = tr.sample(3.0 - 1e-12);
        assert!((s.y[0] - 0.7).abs() < 1e-9 && s.dy[0].abs() < 1e-9 && s.ddy[0].abs() < 1e-9);
    }

    #[test]
    fn coefficients_must_sum_to_one() {
        let e = Harmonic::new([0.0; 2], [1.0; 2], 1.0, vec![[0.5, 1.0], [0.4, 0.0]]).unwrap_err();
        assert!(e.to_string().contains("coeffs[:, 0]"), "{e}");
        assert!(Harmonic::new([0.0; 2], [1.0; 2], -1.0, vec![[1.0, 1.0]]).is_err());
        assert!(Harmonic::new([0.0; 2], [1.0; 2], 1.0, vec![]).is_err());
        assert!(Harmonic::cycloidal([0.0; 2], [1.0; 2], 1.0, 3).is_ok());
    }
}
