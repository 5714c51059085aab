//! The nonlinear stable inverse's bindings: the one-shot call's helpers
//! (options, warm start, directions, the result dict) and the
//! `NonlinearSolver` class that keeps one family's grid between solves.

use nalgebra::DMatrix;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::convert::{array, detached, family_member, int_arg, samples_dict, to_py, vec1, InArray};
use super::robot::PyRobot;
use super::zero_dynamics::PyZeroDynamics;
use crate::error::Error;
use crate::inversion::nonlinear::{NonlinearOptions, NonlinearSolution, NonlinearSolver};
use crate::limits::{MAX_ANDERSON, MAX_ITERATIONS, MAX_NODES, MIN_NODES};

/// The iteration's options from their Python arguments.
pub(super) fn options(
    py: Python<'_>,
    nodes: &Bound<'_, PyAny>,
    tol: f64,
    max_iter: &Bound<'_, PyAny>,
    anderson: &Bound<'_, PyAny>,
) -> PyResult<NonlinearOptions> {
    Ok(NonlinearOptions {
        nodes: int_arg(py, "nodes", nodes, MIN_NODES as i64, MAX_NODES as i64)? as usize,
        tol,
        max_iter: int_arg(py, "max_iter", max_iter, 1, MAX_ITERATIONS as i64)? as usize,
        anderson: int_arg(py, "anderson", anderson, 0, MAX_ANDERSON as i64)? as usize,
    })
}

/// The (n_c, p) directions, if any.
pub(super) fn directions(
    py: Python<'_>,
    nc: usize,
    d: Option<InArray<'_>>,
) -> PyResult<Option<DMatrix<f64>>> {
    d.map(|d| {
        let flat = array(py, "directions", &d, &[nc as isize, -1])?;
        Ok(DMatrix::from_row_slice(nc, flat.len() / nc, &flat))
    })
    .transpose()
}

/// A warm start (rho, th0): both or neither.
pub(super) type Warm = Option<(Vec<f64>, Vec<f64>)>;

pub(super) fn warm_start(
    py: Python<'_>,
    rho: Option<InArray<'_>>,
    th0: Option<InArray<'_>>,
) -> PyResult<Warm> {
    match (rho, th0) {
        (Some(r), Some(t)) => Ok(Some((
            array(py, "warm_rho", &r, &[-1, -1])?,
            array(py, "warm_th0", &t, &[-1])?,
        ))),
        (None, None) => Ok(None),
        _ => Err(to_py(
            py,
            Error::invalid("warm start", "both rho and th0, or neither", "one of them"),
        )),
    }
}

/// The dict of a solution: the samples' arrays plus the iteration record
/// and the warm-start state (rho, th0).
pub(super) fn solution_dict<'py>(
    py: Python<'py>,
    mut sol: NonlinearSolution,
    n_q: usize,
    tangents: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let t = std::mem::take(&mut sol.samples.t);
    let d = samples_dict(py, vec![sol.samples], t, tangents, false)?;
    d.set_item("tangent_iterations", sol.tangent_iterations)?;
    d.set_item("rho", super::convert::vec2(py, sol.rho, n_q)?)?;
    d.set_item("th0", vec1(py, sol.th0))?;
    d.set_item("iterations", sol.iterations)?;
    d.set_item("history", vec1(py, sol.history))?;
    d.set_item("residual_v", sol.residual_v)?;
    d.set_item("residual_q", sol.residual_q)?;
    Ok(d)
}

/// Repeated nonlinear stable inverses of one family at one tf (the grid
/// and the family's columns built once; chord steps with the last
/// tangents' factorization). Build it with `flexspace_rs.NonlinearSolver`.
#[pyclass(name = "NonlinearSolver", module = "flexspace_rs._core")]
pub struct PyNonlinearSolver {
    inner: NonlinearSolver,
    n_q: usize,
}

#[pymethods]
impl PyNonlinearSolver {
    /// The solver for the family `family` with ends y0, yf over tf; `coeffs`
    /// (n, 2) gives its size.
    #[new]
    #[pyo3(signature = (robot, zd, y0, yf, tf, coeffs, nodes, tol, max_iter, anderson, family="harmonic"))]
    #[allow(clippy::too_many_arguments)]
    #[rustfmt::skip]
    fn new<'py>(
        py: Python<'py>, robot: PyRef<'py, PyRobot>, zd: PyRef<'py, PyZeroDynamics>, y0: Bound<'py, PyAny>, yf: Bound<'py, PyAny>,
        tf: f64, coeffs: InArray<'py>, nodes: &Bound<'py, PyAny>, tol: f64, max_iter: &Bound<'py, PyAny>, anderson: &Bound<'py, PyAny>,
        family: &str,
    ) -> PyResult<Self> {
        let member = family_member(py, family, &y0, &yf, tf, &coeffs)?;
        let opt = options(py, nodes, tol, max_iter, anderson)?;
        let (robot, zd) = (&robot.inner, &zd.inner);
        let inner = detached(py, || NonlinearSolver::new(robot, zd, &member, opt))?;
        Ok(PyNonlinearSolver { inner, n_q: zd.n_q() })
    }

    /// The solve for `coeffs` (n, 2), the same dict as
    /// `Robot.nonlinear_stable_inverse`; with `directions` (n_c, p) also the
    /// tangents, whose factorization serves the next solves' chord steps.
    #[pyo3(signature = (coeffs, warm_rho=None, warm_th0=None, directions=None))]
    fn solve<'py>(
        &mut self,
        py: Python<'py>,
        coeffs: InArray<'py>,
        warm_rho: Option<InArray<'py>>,
        warm_th0: Option<InArray<'py>>,
        directions: Option<InArray<'py>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let nc = self.inner.n_coeffs();
        let c = array(py, "coeffs", &coeffs, &[(nc / 2) as isize, 2])?;
        let dirs = self::directions(py, nc, directions)?;
        let warm = warm_start(py, warm_rho, warm_th0)?;
        let inner = &mut self.inner;
        let sol = detached(py, || {
            let w = warm.as_ref().map(|(r, t)| (r.as_slice(), t.as_slice()));
            inner.solve(&c, w, dirs.as_ref())
        })?;
        solution_dict(py, sol, self.n_q, dirs.is_some())
    }

    /// Whether a factorization for chord steps is held (after a tangent solve).
    #[getter]
    fn has_chord(&self) -> bool {
        self.inner.has_chord()
    }
}
