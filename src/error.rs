//! The one error type of the core. Every fallible public function returns
//! `Result<_, Error>`; `python/convert.rs` maps each variant to a Python exception class.

use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// A physical parameter or option is outside its valid range.
    #[error("{what} must be {expected}, got {found}")]
    InvalidParameter {
        what: String,
        expected: String,
        found: String,
    },
    /// An array has the wrong length or shape.
    #[error("{what} must have shape {expected}, got {found}")]
    DimensionMismatch {
        what: String,
        expected: String,
        found: String,
    },
    /// A value that must be finite is NaN or infinite.
    #[error("{what} must be finite, got {found}")]
    NotFinite { what: String, found: String },
    /// The linearized zero dynamics have an eigenvalue on (or too near) the
    /// imaginary axis, so stable inversion has no bounded solution.
    #[error(
        "zero dynamics are not hyperbolic: eigenvalue {re:.6e}{im:+.6e}i has |Re| <= {tol:.1e} * |lambda|max; \
         stable inversion needs every eigenvalue off the imaginary axis (an over-damped arm, zeta >> 1, has a mode \
         this slow, at a rate ~ 1/zeta: lower zeta; otherwise add damping or use the chord convention)"
    )]
    NotHyperbolic { re: f64, im: f64, tol: f64 },
    /// A matrix that must be invertible is singular to working precision.
    #[error("{what} is singular to working precision")]
    Singular { what: String },
    /// A numerical iteration did not converge.
    #[error("{what} did not converge: {detail}")]
    NoConvergence { what: String, detail: String },
    /// The integrator could not continue (step size collapse, too many steps,
    /// non-finite state).
    #[error("integration failed at t = {t}: {detail}")]
    Integration { t: f64, detail: String },
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn invalid(
        what: impl Into<String>,
        expected: impl Into<String>,
        found: impl ToString,
    ) -> Self {
        Error::InvalidParameter {
            what: what.into(),
            expected: expected.into(),
            found: found.to_string(),
        }
    }

    pub fn shape(
        what: impl Into<String>,
        expected: impl Into<String>,
        found: impl Into<String>,
    ) -> Self {
        Error::DimensionMismatch {
            what: what.into(),
            expected: expected.into(),
            found: found.into(),
        }
    }
}

/// Check that a slice has length `n`.
pub fn check_len(what: &str, x: &[f64], n: usize) -> Result<()> {
    if x.len() != n {
        return Err(Error::shape(
            what,
            format!("({n},)"),
            format!("({},)", x.len()),
        ));
    }
    Ok(())
}

/// Check that every entry of a slice is finite.
#[allow(clippy::eq_op)] // v - v on purpose: 0 for a finite v, NaN otherwise
pub fn check_finite(what: &str, x: &[f64]) -> Result<()> {
    // v - v is 0 for a finite v and NaN otherwise: one pass over 8 lanes
    // (vectorized; it runs on every sample the inverse returns), and the
    // search for the first bad entry only when there is one.
    let mut lanes = [0.0f64; 8];
    let mut chunks = x.chunks_exact(8);
    for c in &mut chunks {
        for (l, v) in lanes.iter_mut().zip(c) {
            *l += v - v;
        }
    }
    let rest: f64 = chunks.remainder().iter().map(|v| v - v).sum();
    if lanes.iter().sum::<f64>() + rest == 0.0 {
        return Ok(());
    }
    if let Some((i, v)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Error::NotFinite {
            what: format!("{what}[{i}]"),
            found: format!("{v}"),
        });
    }
    Ok(())
}

#[cfg(test)]
mod finite_tests {
    use super::*;

    /// The 8-lane fast path and its remainder: a NaN or an infinity at any
    /// position of any length is found, and named by its index.
    #[test]
    fn every_non_finite_entry_is_found_at_its_index() {
        for n in 0..21 {
            let x: Vec<f64> = (0..n).map(|i| 1e300 * (i as f64 - 7.5)).collect();
            assert!(check_finite("x", &x).is_ok(), "n = {n}");
            for i in 0..n {
                for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    let mut y = x.clone();
                    y[i] = bad;
                    let e = check_finite("x", &y).unwrap_err().to_string();
                    assert!(e.contains(&format!("x[{i}]")), "n = {n}, i = {i}: {e}");
                }
            }
        }
    }
}
