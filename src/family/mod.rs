//! The desired-output families: plain data, their samples and their
//! rest-to-rest rules, below the inverse that uses them.
//!
//! - [`harmonic`]: the paper's harmonics (5);
//! - [`spline`]: clamped quintic B-splines.

pub mod harmonic;
pub mod spline;

use crate::error::{check_finite, Error, Result};
use harmonic::{Harmonic, OutputSample};
use spline::{check_spline_coeffs, BSplineBasis};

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
    /// `kind`: "harmonic", "spline" (uniform knots) or "spline:graded=a" (the
    /// knots of grading a, [`spline::graded_knot`]); `coeffs` row-major (n x 2).
    pub fn new(kind: &str, y0: [f64; 2], yf: [f64; 2], tf: f64, coeffs: Vec<f64>) -> Result<Self> {
        check_finite("y0", &y0)?;
        check_finite("yf", &yf)?;
        if !(tf.is_finite() && tf > 0.0) {
            return Err(Error::invalid("tf", "finite and > 0", tf));
        }
        if !coeffs.len().is_multiple_of(2) || coeffs.is_empty() {
            return Err(Error::shape(
                "coeffs",
                "(n, 2) with n >= 1",
                format!("{} entries", coeffs.len()),
            ));
        }
        let (kind, grading) = match kind.strip_prefix("spline:graded=") {
            Some(a) => (
                "spline",
                a.parse::<f64>()
                    .map_err(|_| Error::invalid("knot_grading", "a number in [0, 1]", a))?,
            ),
            None => (kind, 0.0),
        };
        match kind {
            "harmonic" => Ok(OutputFamily::Harmonic(Harmonic::new(
                y0,
                yf,
                tf,
                coeffs.chunks_exact(2).map(|r| [r[0], r[1]]).collect(),
            )?)),
            "spline" => {
                let basis = BSplineBasis::graded(coeffs.len() / 2, grading)?;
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
                "\"harmonic\", \"spline\" or \"spline:graded=a\"",
                format!("{other:?}"),
            )),
        }
    }

    /// The number of flat coefficients (2 per harmonic or basis function).
    pub fn n_coeffs(&self) -> usize {
        match self {
            OutputFamily::Harmonic(h) => 2 * h.n_harmonics(),
            OutputFamily::Spline { coeffs, .. } => coeffs.len(),
        }
    }

    /// The rest outputs (y0, yf) [rad] at t <= 0 and t >= tf.
    pub fn ends(&self) -> ([f64; 2], [f64; 2]) {
        match self {
            OutputFamily::Harmonic(h) => (h.y0, h.yf),
            OutputFamily::Spline { y0, yf, .. } => (*y0, *yf),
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
}
