//! The caps on work and memory. Every entry point that allocates in
//! proportion to its input estimates the size first and refuses past a cap
//! with [`Error::InvalidParameter`] naming the argument, the estimate and the
//! cap, before anything is allocated. The constants are exported to Python as
//! attributes of `flexspace_rs._core` (the one place Python reads them from).

use crate::error::{Error, Result};

/// Most f64 values (8 bytes each) one call may return: 2^28, i.e. 2 GiB of
/// output. Batch calls hold their items and the stacked copy at once, so
/// their peak is about twice this.
pub const MAX_OUTPUT_VALUES: usize = 1 << 28;

/// Most grid nodes of the nonlinear inverse (about 4 kB of work space each).
pub const MAX_NODES: usize = 1_000_000;

/// Fewest grid nodes of the nonlinear inverse.
pub const MIN_NODES: usize = 16;

/// Most fixed-point iterations one nonlinear inverse may be given.
pub const MAX_ITERATIONS: usize = 100_000;

/// Longest Anderson memory of the nonlinear inverse.
pub const MAX_ANDERSON: usize = 50;

/// Most steps (accepted and rejected) one adaptive simulation may be given.
pub const MAX_STEPS: usize = 1_000_000_000;

/// Most RK4 steps one simulation may take (the adaptive method's default
/// `max_steps` is of the same order).
pub const MAX_RK4_STEPS: f64 = 2e6;

/// Refuse an output of `count` items of `per_item` values each past
/// [`MAX_OUTPUT_VALUES`]. `what` names the argument that sets the size and
/// `items` says what is counted (e.g. "1000 states x 1e6 times"). In floats,
/// so that a product that would overflow `usize` is refused too.
pub fn check_output_size(what: &str, items: &str, count: f64, per_item: usize) -> Result<()> {
    let values = count * per_item as f64;
    if values <= MAX_OUTPUT_VALUES as f64 {
        return Ok(());
    }
    Err(Error::invalid(
        what,
        format!(
            "small enough for at most {MAX_OUTPUT_VALUES} output values ({} GiB)",
            (MAX_OUTPUT_VALUES * 8) >> 30
        ),
        format!(
            "{items} of {per_item} values each: {values:.3e} values ({:.3e} GB)",
            values * 8e-9
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_past_the_cap_are_refused_and_name_the_argument() {
        assert!(check_output_size("t", "10 times", 10.0, 40).is_ok());
        let e = check_output_size("t", "1e8 times", 1e8, 40).unwrap_err();
        let m = e.to_string();
        assert!(matches!(e, Error::InvalidParameter { .. }));
        assert!(
            m.starts_with("t must be small enough for at most 268435456 output values (2 GiB)"),
            "{m}"
        );
        assert!(
            m.contains("1e8 times of 40 values each: 4.000e9 values (3.200e1 GB)"),
            "{m}"
        );
        // A product past usize is refused, not wrapped around.
        assert!(check_output_size("t", "many", 1e300, usize::MAX).is_err());
    }
}
