//! Controllers and integration methods of a simulate call, from the
//! Python-side description (a list of parts, a method name and its options);
//! and the tracking controller's gains ([`tracking_linearization`],
//! [`riccati_sweep`]: `crate::simulate::tracking`).

use numpy::{PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

use super::convert::{array, arrayd, detached, pair, real_vec, to_py, InArray, IntoPy};
use super::robot::PyRobot;
use crate::error::Error;
use crate::limits::check_output_size;
use crate::simulate::control::{Controller, Interpolation};
use crate::simulate::integrate::Rk45Options;
use crate::simulate::Method;

/// The torque law of a simulate call's `parts` (`("feedforward", t, u[, breaks])`
/// and `("pd", kp, kd, t, ref)` tuples, summed).
pub(super) fn controller<'py>(
    py: Python<'py>,
    parts: Vec<Bound<'py, PyAny>>,
) -> PyResult<Controller> {
    let mut laws = Vec::new();
    for part in parts {
        let form = "a tuple (\"feedforward\", t, u[, breaks]), (\"pd\", kp, kd, t, ref) or (\"tracking\", t, x_ref, gains, index, breaks)";
        let part: Vec<Bound<'py, PyAny>> = match part.extract() {
            Ok(items) if !part.is_instance_of::<pyo3::types::PyString>() => items,
            _ => {
                let got = part
                    .get_type()
                    .name()
                    .map(|n| n.to_string())
                    .unwrap_or_default();
                return Err(to_py(py, Error::invalid("controller part", form, got)));
            }
        };
        let kind: String = match part.first().map(|k| k.extract()) {
            Some(Ok(k)) => k,
            _ => {
                return Err(to_py(
                    py,
                    Error::invalid(
                        "controller part",
                        form,
                        format!("{} items without a name", part.len()),
                    ),
                ))
            }
        };
        let n_items = match kind.as_str() {
            "feedforward" => 3..=4,
            "pd" => 5..=5,
            "tracking" => 6..=6,
            _ => 0..=usize::MAX,
        };
        if !n_items.contains(&part.len()) {
            return Err(to_py(
                py,
                Error::invalid(
                    format!("controller part {kind:?}"),
                    form,
                    format!("{} items", part.len()),
                ),
            ));
        }
        let law = match kind.as_str() {
            "feedforward" => {
                let tt: PyReadonlyArrayDyn<f64> = part[1].extract()?;
                let uu: PyReadonlyArrayDyn<f64> = part[2].extract()?;
                let tt = array(py, "feed-forward t", &tt, &[-1])?;
                let uu = array(py, "feed-forward u", &uu, &[tt.len() as isize, 2])?;
                // Optional 4th item: the break times of a cubic table (None: linear).
                let breaks = match part.get(3) {
                    Some(b) if !b.is_none() => Some(real_vec(py, "breaks", b)?),
                    _ => None,
                };
                match breaks {
                    None => Controller::feedforward(tt, uu).py_err(py)?,
                    Some(b) => {
                        Controller::feedforward_with(tt, uu, Interpolation::Cubic { breaks: b })
                            .py_err(py)?
                    }
                }
            }
            "pd" => {
                let kp = pair(py, "kp", &part[1])?;
                let kd = pair(py, "kd", &part[2])?;
                let tt: PyReadonlyArrayDyn<f64> = part[3].extract()?;
                let rr: PyReadonlyArrayDyn<f64> = part[4].extract()?;
                let tt = array(py, "PD reference t", &tt, &[-1])?;
                let rr = array(py, "PD reference", &rr, &[tt.len() as isize, 4])?;
                Controller::joint_pd(kp, kd, tt, rr).py_err(py)?
            }
            // ("tracking", t, x_ref (m, nx), gains (m, 2 nx), index (nx,), breaks): simulate::tracking.
            "tracking" => {
                let tt: PyReadonlyArrayDyn<f64> = part[1].extract()?;
                let tt = array(py, "tracking t", &tt, &[-1])?;
                let index = real_vec(py, "tracking index", &part[4])?;
                let (m, nx) = (tt.len() as isize, index.len() as isize);
                let xx: PyReadonlyArrayDyn<f64> = part[2].extract()?;
                let kk: PyReadonlyArrayDyn<f64> = part[3].extract()?;
                let xx = array(py, "tracking x_ref", &xx, &[m, nx])?;
                let kk = array(py, "tracking gains", &kk, &[m, 2 * nx])?;
                let breaks = real_vec(py, "breaks", &part[5])?;
                let law =
                    crate::simulate::tracking::TrackingFeedback::new(tt, xx, kk, index, breaks);
                Controller::Tracking(law.py_err(py)?)
            }
            other => {
                return Err(to_py(
                    py,
                    Error::invalid(
                        "controller part",
                        "\"feedforward\", \"pd\" or \"tracking\"",
                        other,
                    ),
                ))
            }
        };
        laws.push(law);
    }
    Ok(match laws.len() {
        0 => Controller::Zero,
        1 => laws.remove(0),
        _ => Controller::Sum(laws),
    })
}

/// The integration method: "rk45" with its tolerances and step limits, or
/// "rk4" with the fixed step `max_step` (its step budget is checked by the
/// integrator itself).
pub(super) fn integration_method(
    py: Python<'_>,
    method: &str,
    rtol: f64,
    atol: f64,
    max_step: f64,
    max_steps: usize,
) -> PyResult<Method> {
    match method {
        "rk45" => Ok(Method::Rk45(Rk45Options {
            rtol,
            atol,
            max_step,
            max_steps,
        })),
        "rk4" => Ok(Method::Rk4 { step: max_step }),
        other => Err(to_py(
            py,
            Error::invalid("method", "\"rk45\" or \"rk4\"", format!("{other:?}")),
        )),
    }
}

/// A (m, nx, nx) and B (m, nx, 2) of the robot's nonlinear dynamics (1) about
/// the states psi, dpsi (m, n_dof) and torques u (m, 2), by central
/// differences of relative step `rel_step`, the nodes in parallel.
#[pyfunction]
pub(super) fn tracking_linearization<'py>(
    py: Python<'py>,
    robot: PyRef<'py, PyRobot>,
    psi: InArray<'py>,
    dpsi: InArray<'py>,
    u: InArray<'py>,
    rel_step: f64,
) -> PyResult<(
    Bound<'py, numpy::PyArrayDyn<f64>>,
    Bound<'py, numpy::PyArrayDyn<f64>>,
)> {
    let nd = robot.inner.n_dof();
    let u = array(py, "u", &u, &[-1, 2])?;
    let m = u.len() / 2;
    let psi = array(py, "psi", &psi, &[m as isize, nd as isize])?;
    let dpsi = array(py, "dpsi", &dpsi, &[m as isize, nd as isize])?;
    let nx = 2 * nd;
    check_output_size("u", &format!("{m} nodes"), m as f64, nx * nx + 2 * nx).py_err(py)?;
    let inner = &robot.inner;
    let (a, b) = detached(py, || {
        crate::simulate::tracking::linearize_along(inner, &psi, &dpsi, &u, rel_step)
    })?;
    Ok((arrayd(py, a, &[m, nx, nx])?, arrayd(py, b, &[m, nx, 2])?))
}

/// Gains K (m, 2, nx) of the finite-horizon LQR on the grid t (m,), A (m, nx,
/// nx), B (m, nx, 2), Q, Qf (nx, nx), R (2, 2): the Riccati equation swept backward.
#[pyfunction]
#[allow(non_snake_case)]
pub(super) fn riccati_sweep<'py>(
    py: Python<'py>,
    t: InArray<'py>,
    A: InArray<'py>,
    B: InArray<'py>,
    Q: InArray<'py>,
    R: InArray<'py>,
    Qf: InArray<'py>,
) -> PyResult<Bound<'py, numpy::PyArrayDyn<f64>>> {
    let t = array(py, "t", &t, &[-1])?;
    let m = t.len() as isize;
    let nx = Q.shape().first().copied().unwrap_or(0) as isize;
    let q = array(py, "Q", &Q, &[nx, nx])?;
    let qf = array(py, "Qf", &Qf, &[nx, nx])?;
    let r = array(py, "R", &R, &[2, 2])?;
    let a = array(py, "A", &A, &[m, nx, nx])?;
    let b = array(py, "B", &B, &[m, nx, 2])?;
    let k = detached(py, || {
        crate::simulate::tracking::riccati_sweep(&t, &a, &b, &q, &r, &qf)
    })?;
    arrayd(py, k, &[t.len(), 2, nx as usize])
}
