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
pub fn check_finite(what: &str, x: &[f64]) -> Result<()> {
    if let Some((i, v)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Error::NotFinite {
            what: format!("{what}[{i}]"),
            found: format!("{v}"),
        });
    }
    Ok(())
}
