//! The desired-output families sampled at given times.

use numpy::PyArray2;
use pyo3::prelude::*;

use super::convert::{array, family_member, to_py, vec2, InArray, IntoPy};
use crate::error::Error;
use crate::limits::check_output_size;

/// A trajectory of the family ("harmonic" (5) or "spline") sampled at `t`:
/// (y_d, dy_d, ddy_d), each (m, 2).
#[pyfunction]
#[pyo3(signature = (y0, yf, tf, coeffs, t, family="harmonic"))]
pub(super) fn trajectory_samples<'py>(
    py: Python<'py>,
    y0: Bound<'py, PyAny>,
    yf: Bound<'py, PyAny>,
    tf: f64,
    coeffs: InArray<'py>,
    t: InArray<'py>,
    family: &str,
) -> PyResult<(
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
)> {
    let traj = family_member(py, family, &y0, &yf, tf, &coeffs)?;
    let t = array(py, "t", &t, &[-1])?;
    check_output_size("t", &format!("{} times", t.len()), t.len() as f64, 6).py_err(py)?;
    let (mut y, mut dy, mut ddy) = (
        Vec::with_capacity(2 * t.len()),
        Vec::with_capacity(2 * t.len()),
        Vec::with_capacity(2 * t.len()),
    );
    for &ti in &t {
        let s = traj.sample(ti);
        y.extend_from_slice(&s.y);
        dy.extend_from_slice(&s.dy);
        ddy.extend_from_slice(&s.ddy);
    }
    for (what, v) in [("y_d", &y), ("dy_d", &dy), ("ddy_d", &ddy)] {
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(to_py(
                py,
                Error::invalid(
                    "the maneuver",
                    "slow and small enough for the trajectory to stay finite",
                    format!("tf = {tf:e} s: {what} at t = {} is {}", t[i / 2], v[i]),
                ),
            ));
        }
    }
    Ok((vec2(py, y, 2)?, vec2(py, dy, 2)?, vec2(py, ddy, 2)?))
}
