//! The planner's survey (`crate::survey`) and its LPs (`crate::lp`): conversions only.

use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyArray1, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::convert::{array, detached_serial, family_member, int_arg, vec1, vec2, InArray, IntoPy};
use super::robot::PyRobot;
use super::zero_dynamics::PyZeroDynamics;
use crate::family::OutputFamily;
use crate::inversion::TorqueModel;
use crate::lp::{solve_inequality_lp, solve_minimax_lp};
use crate::survey::{
    components, exchange_round, grid_peaks, group_signals, survey_linear, Component, Group,
    Request, Round, MAX_ROUNDS,
};

/// The (rows, cols) `array`, without its per-element walk when `a` is
/// contiguous (the survey's values are tens of thousands of numbers, converted
/// on every call); the core checks that they are finite.
fn matrix(
    py: Python<'_>,
    what: &str,
    a: &InArray<'_>,
    rows: usize,
    cols: usize,
) -> PyResult<Vec<f64>> {
    match a.as_slice() {
        Ok(v) if a.shape() == [rows, cols] => Ok(v.to_vec()),
        _ => array(py, what, a, &[rows as isize, cols as isize]),
    }
}

/// A float64 array of `shape` as a row-major slice: borrowed when it is
/// contiguous and of that shape (the affine maps are hundreds of kB, passed
/// on every call), else converted (its shape checked, naming `what`).
fn borrowed<'a>(
    py: Python<'_>,
    what: &str,
    a: &'a InArray<'_>,
    shape: &[usize],
) -> PyResult<std::borrow::Cow<'a, [f64]>> {
    match a.as_slice() {
        Ok(v) if a.shape() == shape => Ok(std::borrow::Cow::Borrowed(v)),
        _ => {
            let want: Vec<isize> = shape.iter().map(|&n| n as isize).collect();
            Ok(std::borrow::Cow::Owned(array(py, what, a, &want)?))
        }
    }
}

/// What planner_survey and planner_round both take: the rounds, the family
/// member at `coeffs`, the torque model, the grid and the components.
#[allow(clippy::too_many_arguments)]
fn survey_inputs(
    py: Python<'_>,
    rounds: &Bound<'_, PyAny>,
    family: &str,
    y0: &Bound<'_, PyAny>,
    yf: &Bound<'_, PyAny>,
    tf: f64,
    coeffs: &InArray<'_>,
    torque: &str,
    grid: &InArray<'_>,
    (groups, index, eps): (&[String], &[i64], &[f64]),
) -> PyResult<(usize, OutputFamily, TorqueModel, Vec<f64>, Vec<Component>)> {
    let rounds = int_arg(py, "rounds", rounds, 0, MAX_ROUNDS as i64)? as usize;
    let family = family_member(py, family, y0, yf, tf, coeffs)?;
    let torque = TorqueModel::parse(torque).py_err(py)?;
    let grid = array(py, "grid", grid, &[-1])?;
    let comps = components(groups, index, eps).py_err(py)?;
    Ok((rounds, family, torque, grid, comps))
}

fn indices(py: Python<'_>, v: Vec<usize>) -> Bound<'_, PyArray1<i64>> {
    Array1::from_vec(v.into_iter().map(|i| i as i64).collect()).into_pyarray(py)
}

/// The local peaks of |values[:, k]| (values (m, k)) at or above floors[k]:
/// (sample indices, components), component by component.
#[pyfunction]
pub(super) fn grid_peaks_of<'py>(
    py: Python<'py>,
    values: InArray<'py>,
    floors: InArray<'py>,
) -> PyResult<(Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<i64>>)> {
    let floors = array(py, "floors", &floors, &[-1])?;
    let m = values.shape().first().copied().unwrap_or(0);
    let r = matrix(py, "values", &values, m, floors.len())?;
    let (idx, comp) = grid_peaks(&r, m, &floors).py_err(py)?;
    Ok((indices(py, idx), indices(py, comp)))
}

/// The dense values x_ref + J (c - c_ref) (m, k) of the groups affine in the
/// coefficients, from their values `x_ref` (m, k) and Jacobian `jac` (m, k, p)
/// at c_ref, with `dc` = c - c_ref (p,): one single-threaded pass in the
/// calling thread (numpy's threaded BLAS product waited milliseconds for a
/// core on a loaded 2-core machine; einsum's loop took 0.1-0.2 ms).
#[pyfunction]
#[pyo3(name = "affine_values")]
pub(super) fn affine_values_of<'py>(
    py: Python<'py>,
    x_ref: InArray<'py>,
    jac: InArray<'py>,
    dc: InArray<'py>,
) -> PyResult<Bound<'py, numpy::PyArrayDyn<f64>>> {
    let dc = array(py, "dc", &dc, &[-1])?;
    let (m, k) = match x_ref.shape() {
        [m, k] => (*m, *k),
        _ => (0, 0),
    };
    let x = matrix(py, "x_ref", &x_ref, m, k)?;
    let j = borrowed(py, "jac", &jac, &[m, k, dc.len()])?;
    let out = detached_serial(py, || crate::survey::affine_values(&x, &j, &dc))?;
    // (m, k) also when k = 0 (an inverse with nothing affine).
    super::convert::arrayd(py, out, &[m, k])
}

/// Cubic Hermite samples between nodes (`crate::survey::hermite_samples`):
/// f (n, r) node values, left and right (n - 1, r) step slopes, idx (m,)
/// steps, w (4, m) weights; (m, r). Contiguous float64 inputs are read in
/// place.
#[pyfunction]
pub(super) fn hermite_samples<'py>(
    py: Python<'py>,
    f: InArray<'py>,
    left: InArray<'py>,
    right: InArray<'py>,
    idx: numpy::PyReadonlyArray1<'py, i64>,
    w: InArray<'py>,
) -> PyResult<Bound<'py, numpy::PyArrayDyn<f64>>> {
    let (n, r) = match f.shape() {
        [n, r] => (*n, *r),
        _ => (0, 0),
    };
    let f = borrowed(py, "f", &f, &[n, r])?;
    let steps = n.saturating_sub(1);
    let left = borrowed(py, "left", &left, &[steps, r])?;
    let right = borrowed(py, "right", &right, &[steps, r])?;
    let idx = idx
        .as_slice()
        .map(std::borrow::Cow::Borrowed)
        .unwrap_or_else(|_| std::borrow::Cow::Owned(idx.as_array().iter().copied().collect()));
    let m = idx.len();
    let w = borrowed(py, "w", &w, &[4, m])?;
    let out = detached_serial(py, || {
        crate::survey::hermite_samples(&f, &left, &right, r, &idx, &w)
    })?;
    super::convert::arrayd(py, out, &[m, r])
}

/// The groups' signals (values (m, k) and, with derivatives, (m, k, n_c))
/// at times `t` by the closed-form stable inverse of the family member, the
/// groups side by side in the order given (`crate::survey::group_signals`).
#[pyfunction]
#[pyo3(signature = (robot, zd, y0, yf, tf, coeffs, family, torque, t, groups, derivatives))]
#[allow(clippy::too_many_arguments)]
pub(super) fn planner_signals<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    zd: &PyZeroDynamics,
    y0: Bound<'py, PyAny>,
    yf: Bound<'py, PyAny>,
    tf: f64,
    coeffs: InArray<'py>,
    family: &str,
    torque: &str,
    t: InArray<'py>,
    groups: Vec<String>,
    derivatives: bool,
) -> PyResult<(Bound<'py, PyAny>, Option<Bound<'py, PyAny>>)> {
    let family = family_member(py, family, &y0, &yf, tf, &coeffs)?;
    let torque = TorqueModel::parse(torque).py_err(py)?;
    let t = array(py, "t", &t, &[-1])?;
    let groups = groups
        .iter()
        .map(|g| Group::parse(g))
        .collect::<crate::Result<Vec<_>>>()
        .py_err(py)?;
    let (r, z) = (&robot.inner, &zd.inner);
    let (v, d) = detached_serial(py, || {
        group_signals(r, z, &family, torque, &t, &groups, derivatives)
    })?;
    let (m, p) = (t.len(), family.n_coeffs());
    let k = v.len().checked_div(m).unwrap_or(0);
    let values = super::convert::arrayd(py, v, &[m, k])?.into_any();
    let jac = if derivatives {
        Some(super::convert::arrayd(py, d, &[m, k, p])?.into_any())
    } else {
        None
    };
    Ok((values, jac))
}

/// The survey of components (groups, index, eps) with dense values (m, k) on
/// `grid`, refined by the closed-form stable inverse of the family member
/// (y0, yf, tf, coeffs, family); a dict of ratios, times, peak_t,
/// peak_component, peak_ratio and, with derivatives, peak_h and peak_G.
#[pyfunction]
#[pyo3(signature = (robot, zd, y0, yf, tf, coeffs, family, torque, grid, values, groups, index, eps, floor, rounds, derivatives))]
#[allow(clippy::too_many_arguments)]
pub(super) fn planner_survey<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    zd: &PyZeroDynamics,
    y0: Bound<'py, PyAny>,
    yf: Bound<'py, PyAny>,
    tf: f64,
    coeffs: InArray<'py>,
    family: &str,
    torque: &str,
    grid: InArray<'py>,
    values: InArray<'py>,
    groups: Vec<String>,
    index: Vec<i64>,
    eps: Vec<f64>,
    floor: Option<f64>,
    rounds: Bound<'py, PyAny>,
    derivatives: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let (rounds, family, torque, grid, comps) = survey_inputs(
        py,
        &rounds,
        family,
        &y0,
        &yf,
        tf,
        &coeffs,
        torque,
        &grid,
        (&groups, &index, &eps),
    )?;
    let values = matrix(py, "values", &values, grid.len(), comps.len())?;
    let (r, z) = (&robot.inner, &zd.inner);
    let s = detached_serial(py, || {
        let req = Request {
            floor,
            rounds,
            derivatives,
            ..Request::new(&grid, &values, &comps)
        };
        survey_linear(r, z, &family, torque, &req)
    })?;
    let d = PyDict::new(py);
    survey_items(py, &d, s, family.n_coeffs())?;
    Ok(d)
}

/// A survey's entries in `d`: ratios, times, peak_t, peak_component,
/// peak_ratio and, with derivatives, peak_h and peak_G (P, p).
fn survey_items(
    py: Python<'_>,
    d: &Bound<'_, PyDict>,
    s: crate::survey::Survey,
    p: usize,
) -> PyResult<()> {
    d.set_item("ratios", vec1(py, s.ratios))?;
    d.set_item("times", vec1(py, s.times))?;
    d.set_item("peak_t", vec1(py, s.peak_t))?;
    d.set_item("peak_component", indices(py, s.peak_component))?;
    d.set_item("peak_ratio", vec1(py, s.peak_ratio))?;
    if let (Some(h), Some(g)) = (s.peak_h, s.peak_g) {
        d.set_item("peak_h", vec1(py, h))?;
        d.set_item("peak_G", vec2(py, g, p)?)?;
    }
    Ok(())
}

/// One exchange round of the fixed-tf loop at coefficients `coeffs`
/// (`crate::survey::exchange_round`): the dense values x_ref + jac dc (m, k)
/// of the affine components (groups, index, eps) on `grid`, and either their
/// grid samples at or above `level` (dict keys grid_idx, grid_component) or,
/// when there are none, their survey as `planner_survey` returns it.
#[pyfunction]
#[pyo3(signature = (robot, zd, y0, yf, tf, coeffs, family, torque, grid, x_ref, jac, dc, level, groups, index, eps, floor, rounds))]
#[allow(clippy::too_many_arguments)]
pub(super) fn planner_round<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    zd: &PyZeroDynamics,
    y0: Bound<'py, PyAny>,
    yf: Bound<'py, PyAny>,
    tf: f64,
    coeffs: InArray<'py>,
    family: &str,
    torque: &str,
    grid: InArray<'py>,
    x_ref: InArray<'py>,
    jac: InArray<'py>,
    dc: InArray<'py>,
    level: f64,
    groups: Vec<String>,
    index: Vec<i64>,
    eps: Vec<f64>,
    floor: Option<f64>,
    rounds: Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let (rounds, family, torque, grid, comps) = survey_inputs(
        py,
        &rounds,
        family,
        &y0,
        &yf,
        tf,
        &coeffs,
        torque,
        &grid,
        (&groups, &index, &eps),
    )?;
    let (m, k) = (grid.len(), comps.len());
    let x_ref = borrowed(py, "x_ref", &x_ref, &[m, k])?;
    let dc = array(py, "dc", &dc, &[-1])?;
    let jac = borrowed(py, "jac", &jac, &[m, k, dc.len()])?;
    let (r, z) = (&robot.inner, &zd.inner);
    let (x, round) = detached_serial(py, || {
        let req = Request {
            floor,
            rounds,
            derivatives: true,
            ..Request::new(&grid, &[], &comps)
        };
        exchange_round(r, z, &family, torque, &x_ref, &jac, &dc, level, &req)
    })?;
    let d = PyDict::new(py);
    d.set_item("values", super::convert::arrayd(py, x, &[m, k])?)?;
    match round {
        Round::Violations(idx, comp) => {
            d.set_item("grid_idx", indices(py, idx))?;
            d.set_item("grid_component", indices(py, comp))?;
        }
        Round::Survey(s) => survey_items(py, &d, s, family.n_coeffs())?,
    }
    Ok(d)
}

/// The LPs' `max_iter` argument: an int in 1..=`MAX_LP_ITERATIONS`.
fn lp_iterations(py: Python<'_>, max_iter: &Bound<'_, PyAny>) -> PyResult<usize> {
    Ok(int_arg(
        py,
        "max_iter",
        max_iter,
        1,
        crate::lp::MAX_LP_ITERATIONS as i64,
    )? as usize)
}

/// min c'x s.t. A x <= b (A (m, n), b (m,), c (n,)) by the core's dense
/// interior-point method: (x (n,), iterations).
#[pyfunction]
#[pyo3(signature = (a, b, c, tol, max_iter))]
pub(super) fn inequality_lp<'py>(
    py: Python<'py>,
    a: InArray<'py>,
    b: InArray<'py>,
    c: InArray<'py>,
    tol: f64,
    max_iter: Bound<'py, PyAny>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, usize)> {
    let max_iter = lp_iterations(py, &max_iter)?;
    let b = array(py, "b", &b, &[-1])?;
    let c = array(py, "c", &c, &[-1])?;
    let a = matrix(py, "A", &a, b.len(), c.len())?;
    let (m, n) = (b.len(), c.len());
    let sol = detached_serial(py, move || {
        let a = nalgebra::DMatrix::from_row_slice(m, n, &a);
        solve_inequality_lp(
            &a,
            &nalgebra::DVector::from_vec(b),
            &nalgebra::DVector::from_vec(c),
            tol,
            max_iter,
        )
    })?;
    Ok((vec1(py, sol.x.as_slice().to_vec()), sol.iterations))
}

/// The planner's minimax LP min r s.t. |h + G N z| <= r, |box z| <= delta,
/// r >= 0 (G (R, p), h (R,), N (p, k), box (nb, k)) by the core's
/// interior-point method: (x = (z, r) (k + 1,), iterations).
#[pyfunction]
#[pyo3(signature = (g, h, null_basis, trust_box, delta, tol, max_iter))]
#[allow(clippy::too_many_arguments)]
pub(super) fn minimax_lp<'py>(
    py: Python<'py>,
    g: InArray<'py>,
    h: InArray<'py>,
    null_basis: InArray<'py>,
    trust_box: InArray<'py>,
    delta: f64,
    tol: f64,
    max_iter: Bound<'py, PyAny>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, usize)> {
    let max_iter = lp_iterations(py, &max_iter)?;
    let h = array(py, "h", &h, &[-1])?;
    let (r, p, k) = (
        h.len(),
        null_basis.shape().first().copied().unwrap_or(0),
        null_basis.shape().get(1).copied().unwrap_or(0),
    );
    let nb = trust_box.shape().first().copied().unwrap_or(0);
    let g = matrix(py, "G", &g, r, p)?;
    let n = matrix(py, "null_basis", &null_basis, p, k)?;
    let bx = matrix(py, "trust_box", &trust_box, nb, k)?;
    let sol = detached_serial(py, move || {
        solve_minimax_lp(
            &nalgebra::DMatrix::from_row_slice(r, p, &g),
            &nalgebra::DVector::from_vec(h),
            &nalgebra::DMatrix::from_row_slice(p, k, &n),
            &nalgebra::DMatrix::from_row_slice(nb, k, &bx),
            delta,
            tol,
            max_iter,
        )
    })?;
    Ok((vec1(py, sol.x.as_slice().to_vec()), sol.iterations))
}

/// Registers this file's functions (one line in `mod.rs`).
pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(inequality_lp, m)?)?;
    m.add_function(wrap_pyfunction!(minimax_lp, m)?)?;
    m.add_function(wrap_pyfunction!(grid_peaks_of, m)?)?;
    m.add_function(wrap_pyfunction!(affine_values_of, m)?)?;
    m.add_function(wrap_pyfunction!(hermite_samples, m)?)?;
    m.add_function(wrap_pyfunction!(planner_survey, m)?)?;
    m.add_function(wrap_pyfunction!(planner_round, m)?)?;
    m.add_function(wrap_pyfunction!(planner_signals, m)?)?;
    Ok(())
}
