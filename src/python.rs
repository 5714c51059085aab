//! The pyo3 boundary: numpy arrays in and out, errors mapped to the exception
//! classes of `flexspace_rs.errors`, the GIL released around long work.
//! No physics lives here.
#![allow(non_snake_case)]

use nalgebra::DMatrix;
use numpy::ndarray::{Array1, Array2, Array3, ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict};

use crate::batch::map_parallel;
use crate::control::{Controller, Interpolation};
use crate::dynamics::Robot;
use crate::error::{check_finite, Error};
use crate::family::OutputFamily;
use crate::integrate::Rk45Options;
use crate::inversion::{InverseSamples, TorqueModel, TAIL_DECAY};
use crate::nonlinear_inversion::NonlinearOptions;
use crate::params::{RobotParams, RootConvention};
use crate::simulate::{simulate, Method, Model};
use crate::zero_dynamics::ZeroDynamics;

/// Map a core error to its Python class in `flexspace_rs.errors`.
fn to_py(py: Python<'_>, e: Error) -> PyErr {
    let class = match &e {
        Error::InvalidParameter { .. }
        | Error::DimensionMismatch { .. }
        | Error::NotFinite { .. } => "InvalidParameterError",
        Error::NotHyperbolic { .. } => "NotHyperbolicError",
        Error::Singular { .. } => "SingularMatrixError",
        Error::NoConvergence { .. } => "ConvergenceError",
        Error::Integration { .. } => "IntegrationError",
    };
    let msg = e.to_string();
    match py
        .import("flexspace_rs.errors")
        .and_then(|m| m.getattr(class))
        .and_then(|c| c.call1((msg.clone(),)))
    {
        Ok(obj) => PyErr::from_value(obj),
        Err(_) => PyValueError::new_err(msg),
    }
}

trait IntoPy<T> {
    fn py_err(self, py: Python<'_>) -> PyResult<T>;
}

impl<T> IntoPy<T> for Result<T, Error> {
    fn py_err(self, py: Python<'_>) -> PyResult<T> {
        self.map_err(|e| to_py(py, e))
    }
}

/// A float64 array of exactly `shape` (-1 for any length), as a flat row-major vector.
fn array(
    py: Python<'_>,
    what: &str,
    a: &PyReadonlyArrayDyn<'_, f64>,
    shape: &[isize],
) -> PyResult<Vec<f64>> {
    let got = a.shape();
    let fits = got.len() == shape.len()
        && got
            .iter()
            .zip(shape)
            .all(|(&g, &s)| s < 0 || g == s as usize);
    if !fits {
        let want: Vec<String> = shape
            .iter()
            .map(|&s| {
                if s < 0 {
                    "n".to_string()
                } else {
                    s.to_string()
                }
            })
            .collect();
        let found: Vec<String> = got.iter().map(|g| g.to_string()).collect();
        return Err(to_py(
            py,
            Error::shape(
                what,
                format!("({},)", want.join(", "))
                    .replace(",)", ")")
                    .replace("(n)", "(n,)"),
                format!("({})", found.join(", ")),
            ),
        ));
    }
    let v: Vec<f64> = a.as_array().iter().copied().collect();
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(to_py(
            py,
            Error::NotFinite {
                what: format!("{what} (flat index {i})"),
                found: format!("{}", v[i]),
            },
        ));
    }
    Ok(v)
}

fn vec1<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    Array1::from_vec(v).into_pyarray(py)
}

/// A broken invariant of the core (never an input's fault): an error, not a panic.
fn internal(what: String) -> PyErr {
    PyRuntimeError::new_err(format!(
        "flexspace_rs internal error: {what} (please report it)"
    ))
}

fn vec2<'py>(py: Python<'py>, v: Vec<f64>, cols: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (n, rows) = (v.len(), if cols == 0 { 0 } else { v.len() / cols });
    Array2::from_shape_vec((rows, cols), v)
        .map(|a| a.into_pyarray(py))
        .map_err(|_| internal(format!("{n} values do not fill rows of {cols}")))
}

fn vec3<'py>(
    py: Python<'py>,
    v: Vec<f64>,
    mid: usize,
    last: usize,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let n = v.len();
    let rows = if mid * last == 0 { 0 } else { n / (mid * last) };
    Array3::from_shape_vec((rows, mid, last), v)
        .map(|a| a.into_pyarray(py))
        .map_err(|_| internal(format!("{n} values do not fill blocks of {mid} x {last}")))
}

/// An integer argument in `lo..=hi`; anything else (a float, a bool, an int
/// too large for i64) is an InvalidParameterError, not an OverflowError.
fn int_arg(py: Python<'_>, what: &str, x: &Bound<'_, PyAny>, lo: i64, hi: i64) -> PyResult<i64> {
    let range = format!("an integer in {lo}..={hi}");
    let got = || {
        x.repr()
            .map(|r| r.to_string())
            .unwrap_or_else(|_| "?".into())
    };
    match x.extract::<i64>() {
        Ok(v) if !x.is_instance_of::<PyBool>() && (lo..=hi).contains(&v) => Ok(v),
        _ => Err(to_py(py, Error::invalid(what, range, got()))),
    }
}

/// A result that overflowed for finite but huge inputs is an error, never a
/// silent NaN or inf handed back.
fn checked<T: AsRef<[f64]>>(py: Python<'_>, func: &str, out: T, inputs: &[&[f64]]) -> PyResult<T> {
    if let Some(i) = out.as_ref().iter().position(|v| !v.is_finite()) {
        let big = inputs
            .iter()
            .flat_map(|x| x.iter())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        return Err(to_py(
            py,
            Error::invalid(
                "the state",
                format!("small enough for {func} to be finite in double precision"),
                format!(
                    "entries up to {big:e} ({func} entry {i} = {})",
                    out.as_ref()[i]
                ),
            ),
        ));
    }
    Ok(out)
}

fn mat<'py>(py: Python<'py>, m: &DMatrix<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let mut v = Vec::with_capacity(m.len());
    for r in 0..m.nrows() {
        for c in 0..m.ncols() {
            v.push(m[(r, c)]);
        }
    }
    // Shape from the matrix itself: an 8 x 0 basis stays (8, 0), not (0, 0).
    Array2::from_shape_vec((m.nrows(), m.ncols()), v)
        .map(|a| a.into_pyarray(py))
        .map_err(|_| internal(format!("a {} x {} matrix", m.nrows(), m.ncols())))
}

/// A sequence of real numbers. numpy would turn complex entries into floats
/// with only a warning (a silently wrong answer): arrays of other than real
/// dtypes are refused.
fn real_vec(py: Python<'_>, what: &str, x: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    if let Ok(kind) = x.getattr("dtype").and_then(|d| d.getattr("kind")) {
        let kind: String = kind.extract().unwrap_or_default();
        if !matches!(kind.as_str(), "u" | "i" | "f") {
            return Err(to_py(
                py,
                Error::invalid(
                    what,
                    "real numbers",
                    format!("an array of dtype kind {kind:?}"),
                ),
            ));
        }
    }
    x.extract()
}

/// Two finite real numbers.
fn pair(py: Python<'_>, what: &str, x: &Bound<'_, PyAny>) -> PyResult<[f64; 2]> {
    let v = real_vec(py, what, x)?;
    if v.len() != 2 {
        return Err(to_py(
            py,
            Error::shape(what, "(2,)", format!("({},)", v.len())),
        ));
    }
    check_finite(what, &v).py_err(py)?;
    Ok([v[0], v[1]])
}

/// The robot's dynamics (Rust core). Build it from `flexspace_rs.Robot`.
#[pyclass(name = "Robot", module = "flexspace_rs._core", frozen)]
pub struct PyRobot {
    inner: Robot,
}

impl PyRobot {
    /// `psi`, `dpsi` as (n_dof,) vectors, shapes and finiteness checked.
    fn state(
        &self,
        py: Python<'_>,
        psi: &PyReadonlyArrayDyn<'_, f64>,
        dpsi: &PyReadonlyArrayDyn<'_, f64>,
    ) -> PyResult<(Vec<f64>, Vec<f64>)> {
        let nd = self.inner.n_dof() as isize;
        Ok((
            array(py, "psi", psi, &[nd])?,
            array(py, "dpsi", dpsi, &[nd])?,
        ))
    }
}

#[pymethods]
impl PyRobot {
    #[new]
    #[pyo3(signature = (link_length, link_density, link_EI, tip_mass, hub_inertia, station_mass, station_inertia, mount_offset, n_modes, zeta, root_convention))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        link_length: Bound<'_, PyAny>,
        link_density: Bound<'_, PyAny>,
        link_EI: Bound<'_, PyAny>,
        tip_mass: Bound<'_, PyAny>,
        hub_inertia: Bound<'_, PyAny>,
        station_mass: f64,
        station_inertia: f64,
        mount_offset: Bound<'_, PyAny>,
        n_modes: &Bound<'_, PyAny>,
        zeta: f64,
        root_convention: &str,
    ) -> PyResult<Self> {
        let n_modes = int_arg(py, "n_modes", n_modes, 1, crate::params::MAX_MODES as i64)?;
        let params = RobotParams {
            link_length: pair(py, "link_length", &link_length)?,
            link_density: pair(py, "link_density", &link_density)?,
            link_EI: pair(py, "link_EI", &link_EI)?,
            tip_mass: pair(py, "tip_mass", &tip_mass)?,
            hub_inertia: pair(py, "hub_inertia", &hub_inertia)?,
            station_mass,
            station_inertia,
            mount_offset: pair(py, "mount_offset", &mount_offset)?,
            n_modes: n_modes as usize,
            zeta,
            root_convention: RootConvention::parse(root_convention).py_err(py)?,
        };
        Ok(PyRobot {
            inner: Robot::new(params).py_err(py)?,
        })
    }

    #[getter]
    fn n_dof(&self) -> usize {
        self.inner.n_dof()
    }

    fn mass_matrix<'py>(
        &self,
        py: Python<'py>,
        psi: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let nd = self.inner.n_dof() as isize;
        let psi = array(py, "psi", &psi, &[nd])?;
        let m = self.inner.mass_matrix(&psi).py_err(py)?;
        checked(py, "mass_matrix", m.as_slice(), &[&psi])?;
        mat(py, &m)
    }

    fn bias_forces<'py>(
        &self,
        py: Python<'py>,
        psi: PyReadonlyArrayDyn<'py, f64>,
        dpsi: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (psi, dpsi) = self.state(py, &psi, &dpsi)?;
        let h = self.inner.bias_forces(&psi, &dpsi).py_err(py)?;
        Ok(vec1(
            py,
            checked(py, "bias_forces", h.as_slice().to_vec(), &[&psi, &dpsi])?,
        ))
    }

    fn inverse_dynamics<'py>(
        &self,
        py: Python<'py>,
        psi: PyReadonlyArrayDyn<'py, f64>,
        dpsi: PyReadonlyArrayDyn<'py, f64>,
        ddpsi: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (psi, dpsi) = self.state(py, &psi, &dpsi)?;
        let ddpsi = array(py, "ddpsi", &ddpsi, &[self.inner.n_dof() as isize])?;
        let f = self
            .inner
            .inverse_dynamics(&psi, &dpsi, &ddpsi)
            .py_err(py)?;
        let f = checked(
            py,
            "inverse_dynamics",
            f.as_slice().to_vec(),
            &[&psi, &dpsi, &ddpsi],
        )?;
        Ok(vec1(py, f))
    }

    fn accelerations<'py>(
        &self,
        py: Python<'py>,
        psi: PyReadonlyArrayDyn<'py, f64>,
        dpsi: PyReadonlyArrayDyn<'py, f64>,
        u: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (psi, dpsi) = self.state(py, &psi, &dpsi)?;
        let u = array(py, "u", &u, &[2])?;
        let a = self.inner.accelerations(&psi, &dpsi, &u).py_err(py)?;
        Ok(vec1(
            py,
            checked(
                py,
                "accelerations",
                a.as_slice().to_vec(),
                &[&psi, &dpsi, &u],
            )?,
        ))
    }

    fn damping_matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        mat(py, self.inner.damping_matrix())
    }

    fn stiffness_matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        mat(py, self.inner.stiffness_matrix())
    }

    fn input_matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        mat(py, self.inner.input_matrix())
    }

    fn output_matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        mat(py, self.inner.output_matrix())
    }

    fn output<'py>(
        &self,
        py: Python<'py>,
        psi: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let psi = array(py, "psi", &psi, &[self.inner.n_dof() as isize])?;
        let y = self.inner.output(&psi).py_err(py)?;
        Ok(vec1(py, checked(py, "output", y, &[&psi])?.to_vec()))
    }

    fn kinetic_energy(
        &self,
        py: Python<'_>,
        psi: PyReadonlyArrayDyn<'_, f64>,
        dpsi: PyReadonlyArrayDyn<'_, f64>,
    ) -> PyResult<f64> {
        let (psi, dpsi) = self.state(py, &psi, &dpsi)?;
        let e = self.inner.kinetic_energy(&psi, &dpsi).py_err(py)?;
        Ok(checked(py, "kinetic_energy", [e], &[&psi, &dpsi])?[0])
    }

    fn potential_energy(&self, py: Python<'_>, psi: PyReadonlyArrayDyn<'_, f64>) -> PyResult<f64> {
        let psi = array(py, "psi", &psi, &[self.inner.n_dof() as isize])?;
        let e = self.inner.potential_energy(&psi).py_err(py)?;
        Ok(checked(py, "potential_energy", [e], &[&psi])?[0])
    }

    fn linear_momentum<'py>(
        &self,
        py: Python<'py>,
        psi: PyReadonlyArrayDyn<'py, f64>,
        dpsi: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (psi, dpsi) = self.state(py, &psi, &dpsi)?;
        Ok(vec1(
            py,
            checked(
                py,
                "linear_momentum",
                self.inner.linear_momentum(&psi, &dpsi).py_err(py)?,
                &[&psi, &dpsi],
            )?
            .to_vec(),
        ))
    }

    fn angular_momentum(
        &self,
        py: Python<'_>,
        psi: PyReadonlyArrayDyn<'_, f64>,
        dpsi: PyReadonlyArrayDyn<'_, f64>,
    ) -> PyResult<f64> {
        let (psi, dpsi) = self.state(py, &psi, &dpsi)?;
        let h = self.inner.angular_momentum(&psi, &dpsi).py_err(py)?;
        Ok(checked(py, "angular_momentum", [h], &[&psi, &dpsi])?[0])
    }

    fn center_of_mass<'py>(
        &self,
        py: Python<'py>,
        psi: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let psi = array(py, "psi", &psi, &[self.inner.n_dof() as isize])?;
        Ok(vec1(
            py,
            checked(
                py,
                "center_of_mass",
                self.inner.center_of_mass(&psi).py_err(py)?,
                &[&psi],
            )?
            .to_vec(),
        ))
    }

    fn free_vibration_frequencies<'py>(
        &self,
        py: Python<'py>,
        psi: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let psi = array(py, "psi", &psi, &[self.inner.n_dof() as isize])?;
        Ok(vec1(
            py,
            checked(
                py,
                "free_vibration_frequencies",
                self.inner.free_vibration_frequencies(&psi).py_err(py)?,
                &[&psi],
            )?,
        ))
    }

    fn beam_frequencies<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec1(py, self.inner.beam_frequencies().to_vec())
    }

    /// `parts`: a list of `("feedforward", t, u)` and `("pd", kp, kd, t, ref)` tuples.
    #[pyo3(signature = (t, psi0, dpsi0, parts, method, rtol, atol, max_step, linear_psi_ref=None, max_steps=None))]
    #[allow(clippy::too_many_arguments)]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        t: PyReadonlyArrayDyn<'py, f64>,
        psi0: PyReadonlyArrayDyn<'py, f64>,
        dpsi0: PyReadonlyArrayDyn<'py, f64>,
        parts: Vec<Bound<'py, PyAny>>,
        method: &str,
        rtol: f64,
        atol: f64,
        max_step: f64,
        linear_psi_ref: Option<PyReadonlyArrayDyn<'py, f64>>,
        max_steps: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let nd = self.inner.n_dof() as isize;
        let max_steps = match max_steps {
            None => Rk45Options::default().max_steps,
            Some(m) => int_arg(py, "max_steps", m, 1, 1_000_000_000)? as usize,
        };
        let t = array(py, "t", &t, &[-1])?;
        let psi0 = array(py, "psi0", &psi0, &[nd])?;
        let dpsi0 = array(py, "dpsi0", &dpsi0, &[nd])?;
        let (controller, method) =
            controller_and_method(py, parts, method, rtol, atol, max_step, max_steps, &t)?;
        let model = match linear_psi_ref {
            None => Model::Nonlinear,
            Some(p) => Model::Linear {
                psi_ref: array(py, "psi_ref", &p, &[nd])?,
            },
        };
        let robot = &self.inner;
        let sim = py
            .detach(|| simulate(robot, &t, &psi0, &dpsi0, &controller, &model, &method))
            .py_err(py)?;
        let nd = nd as usize;
        let d = PyDict::new(py);
        d.set_item("t", vec1(py, sim.t))?;
        d.set_item("psi", vec2(py, sim.psi, nd)?)?;
        d.set_item("dpsi", vec2(py, sim.dpsi, nd)?)?;
        d.set_item("u", vec2(py, sim.u, 2)?)?;
        d.set_item("y", vec2(py, sim.y, 2)?)?;
        d.set_item("steps", sim.stats.steps)?;
        d.set_item("rejected", sim.stats.rejected)?;
        d.set_item("evaluations", sim.stats.evaluations)?;
        Ok(d)
    }

    /// The nonlinear stable inverse on its own uniform grid; returns a dict of
    /// arrays plus the iteration record and the warm-start state (rho, th0).
    /// `directions` (n_c, p): also the directional derivatives of the signals
    /// along its columns (dq_dc, dv_dc, ddv_dc, du_dc with p columns).
    #[pyo3(signature = (zd, y0, yf, tf, coeffs, nodes, tol, max_iter, anderson, warm_rho=None, warm_th0=None, family="harmonic", directions=None))]
    #[allow(clippy::too_many_arguments)]
    fn nonlinear_stable_inverse<'py>(
        &self,
        py: Python<'py>,
        zd: &PyZeroDynamics,
        y0: Bound<'py, PyAny>,
        yf: Bound<'py, PyAny>,
        tf: f64,
        coeffs: PyReadonlyArrayDyn<'py, f64>,
        nodes: &Bound<'py, PyAny>,
        tol: f64,
        max_iter: &Bound<'py, PyAny>,
        anderson: &Bound<'py, PyAny>,
        warm_rho: Option<PyReadonlyArrayDyn<'py, f64>>,
        warm_th0: Option<PyReadonlyArrayDyn<'py, f64>>,
        family: &str,
        directions: Option<PyReadonlyArrayDyn<'py, f64>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (y0, yf) = (pair(py, "y0", &y0)?, pair(py, "yf", &yf)?);
        let c = array(py, "coeffs", &coeffs, &[-1, 2])?;
        let nc = c.len();
        let directions = match directions {
            None => None,
            Some(d) => {
                let flat = array(py, "directions", &d, &[nc as isize, -1])?;
                let p = flat.len() / nc.max(1);
                Some(DMatrix::from_row_slice(nc, p, &flat))
            }
        };
        let traj = OutputFamily::new(family, y0, yf, tf, c).py_err(py)?;
        let nodes = int_arg(py, "nodes", nodes, 16, MAX_NODES as i64)? as usize;
        let max_iter = int_arg(py, "max_iter", max_iter, 1, 1_000_000)? as usize;
        let anderson = int_arg(py, "anderson", anderson, 0, 50)? as usize;
        self.same_robot(py, zd)?;
        exponent_window(&zd.inner, tf).py_err(py)?;
        nonlinear_grid(&zd.inner, tf, nodes).py_err(py)?;
        let warm = match (warm_rho, warm_th0) {
            (Some(r), Some(t)) => Some((
                array(py, "warm_rho", &r, &[-1, -1])?,
                array(py, "warm_th0", &t, &[-1])?,
            )),
            (None, None) => None,
            _ => {
                return Err(to_py(
                    py,
                    Error::invalid("warm start", "both rho and th0, or neither", "one of them"),
                ))
            }
        };
        let opt = NonlinearOptions {
            nodes,
            tol,
            max_iter,
            anderson,
        };
        let (robot, zd) = (&self.inner, &zd.inner);
        let sol = py
            .detach(|| {
                let w = warm.as_ref().map(|(r, t)| (r.as_slice(), t.as_slice()));
                traj.nonlinear_stable_inverse(robot, zd, &opt, w, directions.as_ref())
                    .and_then(|sol| finite_samples(&sol.samples).map(|_| sol))
            })
            .map_err(|e| match e {
                // Every input was finite: a NaN inside means the iteration ran away.
                Error::NotFinite { what, found } => Error::NoConvergence {
                    what: "nonlinear stable inversion".into(),
                    detail: format!(
                        "the iteration diverged ({what} became {found}); try a longer tf, a smaller maneuver or method='linear'"
                    ),
                },
                other => other,
            })
            .py_err(py)?;
        let d = samples_dict(py, sol.samples, directions.is_some())?;
        d.set_item("tangent_iterations", sol.tangent_iterations)?;
        d.set_item("rho", vec2(py, sol.rho, zd.n_q())?)?;
        d.set_item("th0", vec1(py, sol.th0))?;
        d.set_item("iterations", sol.iterations)?;
        d.set_item("history", vec1(py, sol.history))?;
        d.set_item("residual_v", sol.residual_v)?;
        d.set_item("residual_q", sol.residual_q)?;
        Ok(d)
    }

    /// Simulations from the initial states `psi0`, `dpsi0` ((n, n_dof) each) in
    /// parallel, sampled at the shared times `t`; `parts` holds one controller
    /// (a parts list as for `simulate`) shared by all, or one per state.
    /// Returns a dict of stacked arrays: psi, dpsi (n, m, n_dof), u, y (n, m, 2),
    /// steps, rejected, evaluations (n,).
    #[pyo3(signature = (t, psi0, dpsi0, parts, method, rtol, atol, max_step, linear_psi_ref=None, max_steps=None))]
    #[allow(clippy::too_many_arguments)]
    fn simulate_many<'py>(
        &self,
        py: Python<'py>,
        t: PyReadonlyArrayDyn<'py, f64>,
        psi0: PyReadonlyArrayDyn<'py, f64>,
        dpsi0: PyReadonlyArrayDyn<'py, f64>,
        parts: Vec<Vec<Bound<'py, PyAny>>>,
        method: &str,
        rtol: f64,
        atol: f64,
        max_step: f64,
        linear_psi_ref: Option<PyReadonlyArrayDyn<'py, f64>>,
        max_steps: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let nd = self.inner.n_dof();
        let max_steps = match max_steps {
            None => Rk45Options::default().max_steps,
            Some(m) => int_arg(py, "max_steps", m, 1, 1_000_000_000)? as usize,
        };
        let t = array(py, "t", &t, &[-1])?;
        let psi0 = array(py, "psi0", &psi0, &[-1, nd as isize])?;
        let n = psi0.len() / nd;
        let dpsi0 = array(py, "dpsi0", &dpsi0, &[n as isize, nd as isize])?;
        if !(parts.len() == 1 || parts.len() == n) {
            return Err(to_py(
                py,
                Error::shape(
                    "controllers",
                    format!("1 or {n} (one per initial state)"),
                    format!("{}", parts.len()),
                ),
            ));
        }
        let mut laws = Vec::with_capacity(parts.len());
        let mut the_method = None;
        for p in parts {
            let (c, m) = controller_and_method(py, p, method, rtol, atol, max_step, max_steps, &t)?;
            laws.push(c);
            the_method = Some(m);
        }
        let method = the_method.expect("at least one controller");
        let model = match linear_psi_ref {
            None => Model::Nonlinear,
            Some(p) => Model::Linear {
                psi_ref: array(py, "psi_ref", &p, &[nd as isize])?,
            },
        };
        let robot = &self.inner;
        let sims = py
            .detach(|| {
                crate::batch::simulate_many(robot, &t, &psi0, &dpsi0, &laws, &model, &method)
            })
            .py_err(py)?;
        let m = t.len();
        let cat = |f: &dyn Fn(&crate::simulate::Trajectory) -> &Vec<f64>| -> Vec<f64> {
            concat(sims.iter().map(|s| f(s).as_slice()))
        };
        let d = PyDict::new(py);
        d.set_item("t", vec1(py, t.clone()))?;
        d.set_item("psi", arrayd(py, cat(&|s| &s.psi), &[n, m, nd])?)?;
        d.set_item("dpsi", arrayd(py, cat(&|s| &s.dpsi), &[n, m, nd])?)?;
        d.set_item("u", arrayd(py, cat(&|s| &s.u), &[n, m, 2])?)?;
        d.set_item("y", arrayd(py, cat(&|s| &s.y), &[n, m, 2])?)?;
        let count = |f: &dyn Fn(&crate::integrate::Stats) -> usize| -> Vec<i64> {
            sims.iter().map(|s| f(&s.stats) as i64).collect()
        };
        d.set_item(
            "steps",
            Array1::from_vec(count(&|s| s.steps)).into_pyarray(py),
        )?;
        d.set_item(
            "rejected",
            Array1::from_vec(count(&|s| s.rejected)).into_pyarray(py),
        )?;
        d.set_item(
            "evaluations",
            Array1::from_vec(count(&|s| s.evaluations)).into_pyarray(py),
        )?;
        Ok(d)
    }

    /// Stable inverses of n trajectories of one family in parallel, sampled at
    /// the shared times `t`: trajectory i has `y0s[i]`, `yfs[i]` (n, 2), `tfs[i]`
    /// (n,), `coeffs[i]` (n, k, 2) and is inverted on `zds[i]` (or on `zds[0]`
    /// for all). Returns a dict of the arrays of `stable_inverse` stacked along
    /// a leading axis of length n, and horizon (n, 2).
    #[pyo3(signature = (zds, y0s, yfs, tfs, coeffs, t, torque, derivatives, family))]
    #[allow(clippy::too_many_arguments)]
    fn stable_inverse_many<'py>(
        &self,
        py: Python<'py>,
        zds: Vec<PyRef<'py, PyZeroDynamics>>,
        y0s: PyReadonlyArrayDyn<'py, f64>,
        yfs: PyReadonlyArrayDyn<'py, f64>,
        tfs: PyReadonlyArrayDyn<'py, f64>,
        coeffs: PyReadonlyArrayDyn<'py, f64>,
        t: PyReadonlyArrayDyn<'py, f64>,
        torque: &str,
        derivatives: bool,
        family: &str,
    ) -> PyResult<Bound<'py, PyDict>> {
        let tfs = array(py, "tfs", &tfs, &[-1])?;
        let n = tfs.len();
        let y0s = array(py, "y0s", &y0s, &[n as isize, 2])?;
        let yfs = array(py, "yfs", &yfs, &[n as isize, 2])?;
        let c = array(py, "coeffs", &coeffs, &[n as isize, -1, 2])?;
        let t = array(py, "t", &t, &[-1])?;
        let torque = TorqueModel::parse(torque).py_err(py)?;
        if !(zds.len() == 1 || zds.len() == n) {
            return Err(to_py(
                py,
                Error::shape(
                    "zero dynamics",
                    format!("1 or {n} (one per trajectory)"),
                    format!("{}", zds.len()),
                ),
            ));
        }
        let width = if n == 0 { 0 } else { c.len() / n };
        let mut items = Vec::with_capacity(n);
        for i in 0..n {
            let zd = &zds[if zds.len() == 1 { 0 } else { i }];
            self.same_robot(py, zd)?;
            let y0 = [y0s[2 * i], y0s[2 * i + 1]];
            let yf = [yfs[2 * i], yfs[2 * i + 1]];
            let traj = OutputFamily::new(
                family,
                y0,
                yf,
                tfs[i],
                c[i * width..(i + 1) * width].to_vec(),
            )
            .py_err(py)?;
            // As in stable_inverse: exponentials only within the window where tails are not exactly 0.
            let (lo, hi) = exponent_window(&zd.inner, tfs[i]).py_err(py)?;
            let inside: Vec<f64> = t.iter().map(|&x| x.clamp(lo, hi)).collect();
            items.push((&zd.inner, traj, inside, tfs[i]));
        }
        let robot = &self.inner;
        let all = py
            .detach(|| {
                map_parallel(&items, |(zd, traj, inside, tf)| {
                    traj.stable_inverse(robot, zd, inside, torque, derivatives)
                        .and_then(|s| finite_samples(&s).map(|_| s))
                        .map_err(|e| match e {
                            Error::NotFinite { what, found } => Error::invalid(
                                "the maneuver",
                                "slow and small enough for the stable inverse to stay finite",
                                format!("tf = {tf:e} s: {what} = {found}"),
                            ),
                            other => other,
                        })
                })
            })
            .py_err(py)?;
        stacked_samples_dict(py, all, t, derivatives)
    }

    fn zero_dynamics(&self, py: Python<'_>, y_ref: Bound<'_, PyAny>) -> PyResult<PyZeroDynamics> {
        let y_ref = pair(py, "y_ref", &y_ref)?;
        let inner = ZeroDynamics::new(&self.inner, y_ref).py_err(py)?;
        check_invariant(&inner).py_err(py)?;
        Ok(PyZeroDynamics {
            inner,
            params: self.inner.params.clone(),
        })
    }

    /// The closed-form stable inverse at times `t`; returns a dict of arrays.
    #[pyo3(signature = (zd, y0, yf, tf, coeffs, t, torque, derivatives, family="harmonic"))]
    #[allow(clippy::too_many_arguments)]
    fn stable_inverse<'py>(
        &self,
        py: Python<'py>,
        zd: &PyZeroDynamics,
        y0: Bound<'py, PyAny>,
        yf: Bound<'py, PyAny>,
        tf: f64,
        coeffs: PyReadonlyArrayDyn<'py, f64>,
        t: PyReadonlyArrayDyn<'py, f64>,
        torque: &str,
        derivatives: bool,
        family: &str,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (y0, yf) = (pair(py, "y0", &y0)?, pair(py, "yf", &yf)?);
        let c = array(py, "coeffs", &coeffs, &[-1, 2])?;
        let t = array(py, "t", &t, &[-1])?;
        let torque = TorqueModel::parse(torque).py_err(py)?;
        let traj = OutputFamily::new(family, y0, yf, tf, c).py_err(py)?;
        self.same_robot(py, zd)?;
        // Far outside the horizon every tail has decayed to exactly 0 in f64:
        // evaluating there at the window's edge gives the same numbers without
        // matrix exponentials of huge arguments (which never return).
        let (lo, hi) = exponent_window(&zd.inner, tf).py_err(py)?;
        let inside: Vec<f64> = t.iter().map(|&x| x.clamp(lo, hi)).collect();
        let robot = &self.inner;
        let zd = &zd.inner;
        let mut s = py
            .detach(|| {
                traj.stable_inverse(robot, zd, &inside, torque, derivatives)
                    .and_then(|s| finite_samples(&s).map(|_| s))
            })
            .map_err(|e| match e {
                // Every input was finite: a NaN inside is an overflow of the maneuver's scale.
                Error::NotFinite { what, found } => Error::invalid(
                    "the maneuver",
                    "slow and small enough for the stable inverse to stay finite",
                    format!("tf = {tf:e} s: {what} = {found}"),
                ),
                other => other,
            })
            .py_err(py)?;
        s.t = t;
        samples_dict(py, s, derivatives)
    }
}

/// The torque law of a simulate call's `parts` (`("feedforward", t, u[, breaks])`
/// and `("pd", kp, kd, t, ref)` tuples, summed) and its integration method.
#[allow(clippy::too_many_arguments)]
fn controller_and_method<'py>(
    py: Python<'py>,
    parts: Vec<Bound<'py, PyAny>>,
    method: &str,
    rtol: f64,
    atol: f64,
    max_step: f64,
    max_steps: usize,
    t: &[f64],
) -> PyResult<(Controller, Method)> {
    let mut laws = Vec::new();
    for part in parts {
        let form = "a tuple (\"feedforward\", t, u[, breaks]) or (\"pd\", kp, kd, t, ref)";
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
            // ("tracking", t, x_ref (m, nx), gains (m, 2 nx), index (nx,), breaks): crate::tracking.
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
                let law = crate::tracking::TrackingFeedback::new(tt, xx, kk, index, breaks);
                Controller::Tracking(law.py_err(py)?)
            }
            other => {
                return Err(to_py(
                    py,
                    Error::invalid("controller part", "\"feedforward\" or \"pd\"", other),
                ))
            }
        };
        laws.push(law);
    }
    let controller = match laws.len() {
        0 => Controller::Zero,
        1 => laws.pop().unwrap(),
        _ => Controller::Sum(laws),
    };
    let method = match method {
        "rk45" => Method::Rk45(Rk45Options {
            rtol,
            atol,
            max_step,
            max_steps,
        }),
        "rk4" => {
            if !(max_step.is_finite() && max_step > 0.0) {
                return Err(to_py(
                    py,
                    Error::invalid("step", "finite and > 0 for rk4", max_step),
                ));
            }
            // ceil(dt / step) steps per interval: refuse a count that would never end.
            let steps: f64 = t
                .windows(2)
                .map(|w| ((w[1] - w[0]) / max_step).ceil().max(1.0))
                .sum();
            if !(steps <= MAX_RK4_STEPS) {
                return Err(to_py(
                    py,
                    Error::invalid(
                        "step",
                        format!("large enough for at most {MAX_RK4_STEPS:.0e} RK4 steps over t"),
                        format!(
                            "{max_step:e} s ({steps:.3e} steps over [{}, {}])",
                            t[0],
                            t[t.len() - 1]
                        ),
                    ),
                ));
            }
            Method::Rk4 { step: max_step }
        }
        other => {
            return Err(to_py(
                py,
                Error::invalid("method", "\"rk45\" or \"rk4\"", format!("{other:?}")),
            ))
        }
    };
    Ok((controller, method))
}

/// A float64 array of the given shape from a row-major buffer.
fn arrayd<'py>(
    py: Python<'py>,
    v: Vec<f64>,
    shape: &[usize],
) -> PyResult<Bound<'py, numpy::PyArrayDyn<f64>>> {
    let n = v.len();
    ArrayD::from_shape_vec(IxDyn(shape), v)
        .map(|a| a.into_pyarray(py))
        .map_err(|_| {
            internal(format!(
                "{n} values do not fill an array of shape {shape:?}"
            ))
        })
}

/// The slices one after the other, copied once (memcpy per slice).
fn concat<'a>(parts: impl Iterator<Item = &'a [f64]> + Clone) -> Vec<f64> {
    let mut v = Vec::with_capacity(parts.clone().map(|p| p.len()).sum());
    for p in parts {
        v.extend_from_slice(p);
    }
    v
}

/// `samples_dict` of many inverses, each array stacked along a leading axis.
fn stacked_samples_dict<'py>(
    py: Python<'py>,
    all: Vec<InverseSamples>,
    t: Vec<f64>,
    derivatives: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let n = all.len();
    let m = t.len();
    let (nq, nd, nc) = all
        .first()
        .map(|s| (s.n_q, s.n_dof, s.n_c))
        .unwrap_or((0, 0, 0));
    let d = PyDict::new(py);
    d.set_item("t", vec1(py, t))?;
    type Field = fn(&InverseSamples) -> &Vec<f64>;
    let mut fields: Vec<(&str, Field, Vec<usize>)> = vec![
        ("y_d", |s| &s.y_d, vec![n, m, 2]),
        ("dy_d", |s| &s.dy_d, vec![n, m, 2]),
        ("ddy_d", |s| &s.ddy_d, vec![n, m, 2]),
        ("q", |s| &s.q, vec![n, m, nq]),
        ("dq", |s| &s.dq, vec![n, m, nq]),
        ("ddq", |s| &s.ddq, vec![n, m, nq]),
        ("v", |s| &s.v, vec![n, m, 3]),
        ("dv", |s| &s.dv, vec![n, m, 3]),
        ("ddv", |s| &s.ddv, vec![n, m, 3]),
        ("theta", |s| &s.theta, vec![n, m, 2]),
        ("psi", |s| &s.psi, vec![n, m, nd]),
        ("dpsi", |s| &s.dpsi, vec![n, m, nd]),
        ("ddpsi", |s| &s.ddpsi, vec![n, m, nd]),
        ("u", |s| &s.u, vec![n, m, 2]),
    ];
    if derivatives {
        fields.extend([
            ("dq_dc", (|s| &s.dq_dc) as Field, vec![n, m, nq, nc]),
            ("dv_dc", |s| &s.dv_dc, vec![n, m, 3, nc]),
            ("ddv_dc", |s| &s.ddv_dc, vec![n, m, 3, nc]),
            ("du_dc", |s| &s.du_dc, vec![n, m, 2, nc]),
        ]);
    }
    // The copies (and the first touch of their pages) in parallel too, field by field.
    let stacked = py
        .detach(|| {
            map_parallel(&fields, |(_, f, _)| {
                Ok(concat(all.iter().map(|s| f(s).as_slice())))
            })
        })
        .py_err(py)?;
    for ((name, _, shape), v) in fields.iter().zip(stacked) {
        d.set_item(*name, arrayd(py, v, shape)?)?;
    }
    let horizon: Vec<f64> = all
        .iter()
        .flat_map(|s| [s.horizon.0, s.horizon.1])
        .collect();
    d.set_item("horizon", arrayd(py, horizon, &[n, 2])?)?;
    Ok(d)
}

/// Most RK4 steps one simulation may take (the adaptive method's default
/// `max_steps` is of the same order).
const MAX_RK4_STEPS: f64 = 2e6;
/// Most grid nodes of the nonlinear inverse (about 4 kB each).
const MAX_NODES: usize = 1_000_000;
/// Largest `|J| t` a matrix exponential of the inverse may see: beyond ~1e30
/// nalgebra's scaling-and-squaring overflows and never returns.
const MAX_EXPONENT: f64 = 1e20;

impl PyRobot {
    fn same_robot(&self, py: Python<'_>, zd: &PyZeroDynamics) -> PyResult<()> {
        if zd.params != self.inner.params {
            return Err(to_py(
                py,
                Error::invalid(
                    "zero dynamics",
                    "built from this robot",
                    "zero dynamics of a robot with other parameters",
                ),
            ));
        }
        Ok(())
    }
}

/// The times within which the inverse's exponentials are evaluated, (lo, hi):
/// 60 tail lengths past the horizon every tail is below 1e-360, i.e. exactly
/// zero in f64 (the tails are submultiplicative: ||e^{J k T}|| <= ||e^{J T}||^k).
/// Fails when tf itself is too long for the matrix exponential.
fn exponent_window(zd: &ZeroDynamics, tf: f64) -> Result<(f64, f64), Error> {
    let jn = zd.J_s.norm().max(zd.J_u.norm());
    if !(jn * tf <= MAX_EXPONENT) {
        return Err(Error::invalid(
            "tf",
            format!(
                "at most {:.3e} s for these zero dynamics (|J| tf <= {MAX_EXPONENT:.0e}: beyond it the matrix exponentials overflow)",
                MAX_EXPONENT / jn
            ),
            format!("{tf:e} s"),
        ));
    }
    let (pre, post) = zd.tail_lengths(TAIL_DECAY);
    Ok((-60.0 * pre, tf + 60.0 * post))
}

/// Largest `|A X - X J| / |A|` (entrywise) accepted for the invariant bases.
const INVARIANCE_TOL: f64 = 1e-8;

/// The bases X_s, X_u really span invariant subspaces of A: `A X = X J`.
/// (nalgebra's SVD of the projector can return a singular vector off by 1e-2,
/// which made the inverse silently wrong; until the split is made robust this
/// turns it into a ConvergenceError.)
fn check_invariant(zd: &ZeroDynamics) -> Result<(), Error> {
    let scale = zd.A.amax();
    for (name, X, J) in [("stable", &zd.X_s, &zd.J_s), ("unstable", &zd.X_u, &zd.J_u)] {
        if X.ncols() == 0 {
            continue;
        }
        let r = (&zd.A * X - X * J).amax();
        if !(r <= INVARIANCE_TOL * scale) {
            return Err(Error::NoConvergence {
                what: format!("the {name} invariant subspace of the zero dynamics"),
                detail: format!(
                    "|A X - X J| = {r:.3e} is {:.1e} of |A| (at most {INVARIANCE_TOL:.0e}): the basis is inaccurate",
                    r / scale
                ),
            });
        }
    }
    Ok(())
}

/// The nonlinear inverse's uniform grid (as `nonlinear_inversion::uniform_grid`
/// builds it), checked before anything is allocated: not too many nodes, and
/// each tail, if any, at least 3 steps long (a cubic stencil must fit in it).
fn nonlinear_grid(zd: &ZeroDynamics, tf: f64, nodes: usize) -> Result<(), Error> {
    let (pre, post) = zd.tail_lengths(TAIL_DECAY);
    let span = pre + tf + post;
    let m = ((nodes as f64 - 1.0) * tf / span).round().max(8.0);
    let h = tf / m;
    let (k_pre, k_post) = ((pre / h).ceil(), (post / h).ceil());
    let n = k_pre + m + k_post + 1.0;
    if !(n <= MAX_NODES as f64) {
        return Err(Error::invalid(
            "the nonlinear inverse's grid",
            format!("at most {MAX_NODES} nodes (try method='linear', a longer tf or more damping)"),
            format!("{n:.3e} nodes: step tf/m = {h:.3e} s over tails of {pre:.4} s and {post:.4} s (tf = {tf:e} s)"),
        ));
    }
    for (name, k, len) in [
        ("pre-actuation", k_pre, pre),
        ("post-actuation", k_post, post),
    ] {
        if k > 0.0 && k < 3.0 {
            let need = (3.0 * span / len).ceil() + 1.0;
            return Err(Error::invalid(
                "nodes",
                format!("at least {need:.0} for tf = {tf:e} s (the {name} tail of {len:.3} s needs 3 grid steps)"),
                format!("{nodes}: a step tf/m of {h:.4} s gives it {k:.0}"),
            ));
        }
    }
    Ok(())
}

/// Every signal of an inverse finite, or the first that is not.
fn finite_samples(s: &InverseSamples) -> Result<(), Error> {
    for (what, v) in [
        ("q", &s.q),
        ("dq", &s.dq),
        ("ddq", &s.ddq),
        ("v", &s.v),
        ("dv", &s.dv),
        ("ddv", &s.ddv),
        ("psi", &s.psi),
        ("dpsi", &s.dpsi),
        ("ddpsi", &s.ddpsi),
        ("u", &s.u),
        ("du_dc", &s.du_dc),
        ("dq_dc", &s.dq_dc),
    ] {
        crate::error::check_finite(what, v)?;
    }
    Ok(())
}

/// The signals of an inverse as a dict of numpy arrays.
fn samples_dict<'py>(
    py: Python<'py>,
    s: InverseSamples,
    derivatives: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let (nq, nd, nc) = (s.n_q, s.n_dof, s.n_c);
    let d = PyDict::new(py);
    d.set_item("t", vec1(py, s.t))?;
    d.set_item("y_d", vec2(py, s.y_d, 2)?)?;
    d.set_item("dy_d", vec2(py, s.dy_d, 2)?)?;
    d.set_item("ddy_d", vec2(py, s.ddy_d, 2)?)?;
    d.set_item("q", vec2(py, s.q, nq)?)?;
    d.set_item("dq", vec2(py, s.dq, nq)?)?;
    d.set_item("ddq", vec2(py, s.ddq, nq)?)?;
    d.set_item("v", vec2(py, s.v, 3)?)?;
    d.set_item("dv", vec2(py, s.dv, 3)?)?;
    d.set_item("ddv", vec2(py, s.ddv, 3)?)?;
    d.set_item("theta", vec2(py, s.theta, 2)?)?;
    d.set_item("psi", vec2(py, s.psi, nd)?)?;
    d.set_item("dpsi", vec2(py, s.dpsi, nd)?)?;
    d.set_item("ddpsi", vec2(py, s.ddpsi, nd)?)?;
    d.set_item("u", vec2(py, s.u, 2)?)?;
    d.set_item("horizon", (s.horizon.0, s.horizon.1))?;
    if derivatives {
        d.set_item("dq_dc", vec3(py, s.dq_dc, nq, nc)?)?;
        d.set_item("dv_dc", vec3(py, s.dv_dc, 3, nc)?)?;
        d.set_item("ddv_dc", vec3(py, s.ddv_dc, 3, nc)?)?;
        d.set_item("du_dc", vec3(py, s.du_dc, 2, nc)?)?;
    }
    Ok(d)
}

/// The linearized zero dynamics at a reference configuration (MODEL.md Sec. 5).
#[pyclass(name = "ZeroDynamics", module = "flexspace_rs._core", frozen)]
pub struct PyZeroDynamics {
    inner: ZeroDynamics,
    /// The parameters of the robot it was built for (an inverse with another
    /// robot would be silently wrong).
    params: RobotParams,
}

#[pymethods]
impl PyZeroDynamics {
    /// A dict of every matrix of (6)-(10) as numpy arrays.
    fn matrices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let z = &self.inner;
        let d = PyDict::new(py);
        for (name, m) in [
            ("M_ref", &z.M_ref),
            ("M_v1", &z.M_v1),
            ("M_q1", &z.M_q1),
            ("M_y1", &z.M_y1),
            ("M_v2", &z.M_v2),
            ("M_q2", &z.M_q2),
            ("M_q3", &z.M_q3),
            ("M_q4", &z.M_q4),
            ("M_y2", &z.M_y2),
            ("T_y", &z.T_y),
            ("G", &z.G),
            ("N", &z.N),
            ("E", &z.E),
            ("A", &z.A),
            ("B_z", &z.B_z),
            ("X_s", &z.X_s),
            ("X_u", &z.X_u),
            ("J_s", &z.J_s),
            ("J_u", &z.J_u),
            ("B_s", &z.B_s),
            ("B_u", &z.B_u),
            ("S_q", &z.S_q),
            ("S_y", &z.S_y),
        ] {
            d.set_item(name, mat(py, m)?)?;
        }
        Ok(d)
    }

    #[getter]
    fn y_ref(&self) -> (f64, f64) {
        (self.inner.y_ref[0], self.inner.y_ref[1])
    }

    #[getter]
    fn psi_ref<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec1(py, self.inner.psi_ref.clone())
    }

    /// Eigenvalues of A as (re, im) rows.
    fn eigenvalues<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        vec2(
            py,
            self.inner
                .eigenvalues
                .iter()
                .flat_map(|z| [z.re, z.im])
                .collect(),
            2,
        )
    }

    fn tail_lengths(&self, py: Python<'_>, decay: f64) -> PyResult<(f64, f64)> {
        // 1 / decay must stay finite: the tails are ln(1 / decay) / rate long.
        if !(decay.is_finite() && (1e-300..1.0).contains(&decay)) {
            return Err(to_py(
                py,
                Error::invalid("decay", "in [1e-300, 1)", format!("{decay:?}")),
            ));
        }
        Ok(self.inner.tail_lengths(decay))
    }
}

/// A trajectory of the family ("harmonic" (5) or "spline") sampled at `t`:
/// (y_d, dy_d, ddy_d), each (m, 2).
#[pyfunction]
#[pyo3(signature = (y0, yf, tf, coeffs, t, family="harmonic"))]
fn trajectory_samples<'py>(
    py: Python<'py>,
    y0: Bound<'py, PyAny>,
    yf: Bound<'py, PyAny>,
    tf: f64,
    coeffs: PyReadonlyArrayDyn<'py, f64>,
    t: PyReadonlyArrayDyn<'py, f64>,
    family: &str,
) -> PyResult<(
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
)> {
    let (y0, yf) = (pair(py, "y0", &y0)?, pair(py, "yf", &yf)?);
    let c = array(py, "coeffs", &coeffs, &[-1, 2])?;
    let t = array(py, "t", &t, &[-1])?;
    let traj = OutputFamily::new(family, y0, yf, tf, c).py_err(py)?;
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

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyRobot>()?;
    m.add_class::<PyZeroDynamics>()?;
    m.add_function(wrap_pyfunction!(trajectory_samples, m)?)?;
    m.add("HYPERBOLIC_TOL", crate::zero_dynamics::HYPERBOLIC_TOL)?;
    m.add("TAIL_DECAY", crate::inversion::TAIL_DECAY)?;
    Ok(())
}
