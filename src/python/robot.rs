//! The `Robot` class: the model's evaluations, simulations and the stable
//! inverses, each converting its arguments, calling one core function with
//! the GIL released, and converting the result.
//!
//! The bindings with many arguments declare them compactly (`rustfmt::skip`),
//! a group of arguments a line, as `_core.pyi` does; the conversions they
//! share are the helpers below and in [`super::convert`].
#![allow(non_snake_case)]

use nalgebra::DVector;
use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::controllers::{controller, integration_method};
use super::convert::{
    array, arrayd, checked, concat, detached, detached_serial, family_member, int_arg, mat,
    one_or_each, pair, samples_dict, vec1, InArray, IntoPy, OutVector,
};
use super::nonlinear;
use super::zero_dynamics::PyZeroDynamics;
use crate::family::OutputFamily;
use crate::inversion::nonlinear::nonlinear_stable_inverse;
use crate::inversion::{stable_inverse, stable_inverse_many, TorqueModel};
use crate::limits::MAX_STEPS;
use crate::model::params::{RobotParams, RootConvention};
use crate::model::Robot;
use crate::simulate::batch::simulate_many;
use crate::simulate::integrate::{Rk45Options, Stats};
use crate::simulate::{simulate, Flight, Method, Model};
use crate::zero_dynamics::ZeroDynamics;

/// The robot's dynamics (Rust core). Build it from `flexspace_rs.Robot`.
#[pyclass(name = "Robot", module = "flexspace_rs._core", frozen)]
pub struct PyRobot {
    pub(super) inner: Robot,
}

impl PyRobot {
    /// `psi`, `dpsi` as (n_dof,) vectors, shapes and finiteness checked.
    fn state(
        &self,
        py: Python<'_>,
        psi: &InArray<'_>,
        dpsi: &InArray<'_>,
    ) -> PyResult<(Vec<f64>, Vec<f64>)> {
        let nd = self.inner.n_dof() as isize;
        Ok((
            array(py, "psi", psi, &[nd])?,
            array(py, "dpsi", dpsi, &[nd])?,
        ))
    }
    /// `func(psi)` of the model at an (n_dof,) `psi`, every output value checked finite.
    fn at_psi<T: AsRef<[f64]>>(
        &self,
        py: Python<'_>,
        func: &str,
        psi: &InArray<'_>,
        f: impl FnOnce(&Robot, &[f64]) -> crate::error::Result<T>,
    ) -> PyResult<T> {
        let psi = array(py, "psi", psi, &[self.inner.n_dof() as isize])?;
        let out = f(&self.inner, &psi).py_err(py)?;
        checked(py, func, out, &[&psi])
    }

    /// `func(psi, dpsi)` of the model at a state, every output value checked finite.
    fn at_state<T: AsRef<[f64]>>(
        &self,
        py: Python<'_>,
        func: &str,
        psi: &InArray<'_>,
        dpsi: &InArray<'_>,
        f: impl FnOnce(&Robot, &[f64], &[f64]) -> crate::error::Result<T>,
    ) -> PyResult<T> {
        let (psi, dpsi) = self.state(py, psi, dpsi)?;
        let out = f(&self.inner, &psi, &dpsi).py_err(py)?;
        checked(py, func, out, &[&psi, &dpsi])
    }

    /// `func(psi, dpsi, x)` of the model with a third vector argument `x` =
    /// (its name, its array, its length), every output value checked finite.
    fn at_state_and(
        &self,
        py: Python<'_>,
        func: &str,
        psi: &InArray<'_>,
        dpsi: &InArray<'_>,
        (what, x, len): (&str, &InArray<'_>, isize),
        f: impl FnOnce(&Robot, &[f64], &[f64], &[f64]) -> crate::error::Result<DVector<f64>>,
    ) -> PyResult<Vec<f64>> {
        let (psi, dpsi) = self.state(py, psi, dpsi)?;
        let x = array(py, what, x, &[len])?;
        let out = f(&self.inner, &psi, &dpsi, &x).py_err(py)?;
        checked(py, func, out.as_slice().to_vec(), &[&psi, &dpsi, &x])
    }
}

/// The integration settings `simulate` and `simulate_many` share: the method
/// (with its step budget, `None` for the default) and the model flown (the
/// nonlinear one, or the linearization at `linear_psi_ref`).
fn integration(
    py: Python<'_>,
    nd: usize,
    (method, rtol, atol, max_step): (&str, f64, f64, f64),
    linear_psi_ref: Option<InArray<'_>>,
    max_steps: Option<&Bound<'_, PyAny>>,
) -> PyResult<(Method, Model)> {
    let max_steps = match max_steps {
        None => Rk45Options::default().max_steps,
        Some(m) => int_arg(py, "max_steps", m, 1, MAX_STEPS as i64)? as usize,
    };
    let method = integration_method(py, method, rtol, atol, max_step, max_steps)?;
    let model = match linear_psi_ref {
        None => Model::Nonlinear,
        Some(p) => Model::Linear {
            psi_ref: array(py, "psi_ref", &p, &[nd as isize])?,
        },
    };
    Ok((method, model))
}

/// Flights as a dict of numpy arrays: t, psi, dpsi (m, n_dof), u, y (m, 2)
/// and the counters steps, rejected, evaluations for one flight; or, for a
/// batch (`stacked`), every array but t along a leading axis (n, m, ...) and
/// the counters as (n,) arrays.
fn flights_dict<'py>(
    py: Python<'py>,
    t: Vec<f64>,
    flights: &[Flight],
    nd: usize,
    stacked: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let (n, m) = (flights.len(), t.len());
    let lead = if stacked { vec![n, m] } else { vec![m] };
    let d = PyDict::new(py);
    d.set_item("t", vec1(py, t))?;
    let signals: [(&str, usize, fn(&Flight) -> &[f64]); 4] = [
        ("psi", nd, |f| &f.psi),
        ("dpsi", nd, |f| &f.dpsi),
        ("u", 2, |f| &f.u),
        ("y", 2, |f| &f.y),
    ];
    for (name, width, get) in signals {
        let shape: Vec<usize> = lead.iter().copied().chain([width]).collect();
        d.set_item(name, arrayd(py, concat(flights.iter().map(get)), &shape)?)?;
    }
    let counters: [(&str, fn(&Stats) -> usize); 3] = [
        ("steps", |s| s.steps),
        ("rejected", |s| s.rejected),
        ("evaluations", |s| s.evaluations),
    ];
    for (name, get) in counters {
        let counts: Vec<i64> = flights.iter().map(|f| get(&f.stats) as i64).collect();
        match (stacked, counts.first()) {
            (true, _) => d.set_item(name, Array1::from_vec(counts).into_pyarray(py))?,
            (false, Some(c)) => d.set_item(name, *c)?,
            (false, None) => return Err(super::convert::internal("no flight to convert".into())),
        }
    }
    Ok(d)
}

#[pymethods]
impl PyRobot {
    #[new]
    #[pyo3(signature = (link_length, link_density, link_EI, tip_mass, hub_inertia, station_mass, station_inertia, mount_offset, n_modes, zeta, root_convention))]
    #[allow(clippy::too_many_arguments)]
    #[rustfmt::skip]
    fn new(
        py: Python<'_>, link_length: Bound<'_, PyAny>, link_density: Bound<'_, PyAny>, link_EI: Bound<'_, PyAny>,
        tip_mass: Bound<'_, PyAny>, hub_inertia: Bound<'_, PyAny>, station_mass: f64, station_inertia: f64,
        mount_offset: Bound<'_, PyAny>, n_modes: &Bound<'_, PyAny>, zeta: f64, root_convention: &str,
    ) -> PyResult<Self> {
        let max_modes = crate::model::params::MAX_MODES as i64;
        let params = RobotParams {
            link_length: pair(py, "link_length", &link_length)?,
            link_density: pair(py, "link_density", &link_density)?,
            link_EI: pair(py, "link_EI", &link_EI)?,
            tip_mass: pair(py, "tip_mass", &tip_mass)?,
            hub_inertia: pair(py, "hub_inertia", &hub_inertia)?,
            station_mass,
            station_inertia,
            mount_offset: pair(py, "mount_offset", &mount_offset)?,
            n_modes: int_arg(py, "n_modes", n_modes, 1, max_modes)? as usize,
            zeta,
            root_convention: RootConvention::parse(root_convention).py_err(py)?,
        };
        Ok(PyRobot { inner: Robot::new(params).py_err(py)? })
    }

    #[getter]
    fn n_dof(&self) -> usize {
        self.inner.n_dof()
    }

    fn mass_matrix<'py>(&self, psi: InArray<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let py = psi.py();
        let m = self.at_psi(py, "mass_matrix", &psi, |r, p| r.mass_matrix(p))?;
        mat(py, &m)
    }

    fn bias_forces<'py>(&self, psi: InArray<'py>, dpsi: InArray<'py>) -> OutVector<'py> {
        let py = psi.py();
        let h = self.at_state(py, "bias_forces", &psi, &dpsi, |r, p, d| {
            Ok(r.bias_forces(p, d)?.as_slice().to_vec())
        })?;
        Ok(vec1(py, h))
    }

    #[rustfmt::skip]
    fn inverse_dynamics<'py>(&self, psi: InArray<'py>, dpsi: InArray<'py>, ddpsi: InArray<'py>) -> OutVector<'py> {
        let (py, nd) = (psi.py(), self.inner.n_dof() as isize);
        let ddpsi = ("ddpsi", &ddpsi, nd);
        Ok(vec1(py, self.at_state_and(py, "inverse_dynamics", &psi, &dpsi, ddpsi, Robot::inverse_dynamics)?))
    }

    #[rustfmt::skip]
    fn accelerations<'py>(&self, psi: InArray<'py>, dpsi: InArray<'py>, u: InArray<'py>) -> OutVector<'py> {
        let py = psi.py();
        Ok(vec1(py, self.at_state_and(py, "accelerations", &psi, &dpsi, ("u", &u, 2), Robot::accelerations)?))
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

    fn output<'py>(&self, psi: InArray<'py>) -> OutVector<'py> {
        let py = psi.py();
        Ok(vec1(
            py,
            self.at_psi(py, "output", &psi, Robot::output)?.to_vec(),
        ))
    }

    fn kinetic_energy(&self, psi: InArray<'_>, dpsi: InArray<'_>) -> PyResult<f64> {
        let e = self.at_state(psi.py(), "kinetic_energy", &psi, &dpsi, |r, p, d| {
            Ok([r.kinetic_energy(p, d)?])
        })?;
        Ok(e[0])
    }

    fn potential_energy(&self, psi: InArray<'_>) -> PyResult<f64> {
        let e = self.at_psi(psi.py(), "potential_energy", &psi, |r, p| {
            Ok([r.potential_energy(p)?])
        })?;
        Ok(e[0])
    }

    fn linear_momentum<'py>(&self, psi: InArray<'py>, dpsi: InArray<'py>) -> OutVector<'py> {
        let py = psi.py();
        let p = self.at_state(py, "linear_momentum", &psi, &dpsi, Robot::linear_momentum)?;
        Ok(vec1(py, p.to_vec()))
    }

    fn angular_momentum(&self, psi: InArray<'_>, dpsi: InArray<'_>) -> PyResult<f64> {
        let h = self.at_state(psi.py(), "angular_momentum", &psi, &dpsi, |r, p, d| {
            Ok([r.angular_momentum(p, d)?])
        })?;
        Ok(h[0])
    }

    fn center_of_mass<'py>(&self, psi: InArray<'py>) -> OutVector<'py> {
        let py = psi.py();
        Ok(vec1(
            py,
            self.at_psi(py, "center_of_mass", &psi, Robot::center_of_mass)?
                .to_vec(),
        ))
    }

    fn free_vibration_frequencies<'py>(&self, psi: InArray<'py>) -> OutVector<'py> {
        let (py, func) = (psi.py(), "free_vibration_frequencies");
        Ok(vec1(
            py,
            self.at_psi(py, func, &psi, Robot::free_vibration_frequencies)?,
        ))
    }

    fn beam_frequencies<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec1(py, self.inner.beam_frequencies().to_vec())
    }

    /// `parts`: a list of `("feedforward", t, u)` and `("pd", kp, kd, t, ref)` tuples.
    #[pyo3(signature = (t, psi0, dpsi0, parts, method, rtol, atol, max_step, linear_psi_ref=None, max_steps=None))]
    #[allow(clippy::too_many_arguments)]
    #[rustfmt::skip]
    fn simulate<'py>(
        &self, py: Python<'py>, t: InArray<'py>, psi0: InArray<'py>, dpsi0: InArray<'py>, parts: Vec<Bound<'py, PyAny>>,
        method: &str, rtol: f64, atol: f64, max_step: f64, linear_psi_ref: Option<InArray<'py>>, max_steps: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let nd = self.inner.n_dof();
        let (method, model) = integration(py, nd, (method, rtol, atol, max_step), linear_psi_ref, max_steps)?;
        let t = array(py, "t", &t, &[-1])?;
        let psi0 = array(py, "psi0", &psi0, &[nd as isize])?;
        let dpsi0 = array(py, "dpsi0", &dpsi0, &[nd as isize])?;
        let law = controller(py, parts)?;
        let robot = &self.inner;
        let flight = detached(py, || simulate(robot, &t, &psi0, &dpsi0, &law, &model, &method))?;
        flights_dict(py, t, &[flight], nd, false)
    }

    /// Simulations from the initial states `psi0`, `dpsi0` ((n, n_dof) each) in
    /// parallel, sampled at the shared times `t`; `parts` holds one controller
    /// (a parts list as for `simulate`) shared by all, or one per state.
    /// Returns a dict of stacked arrays: psi, dpsi (n, m, n_dof), u, y (n, m, 2),
    /// steps, rejected, evaluations (n,).
    #[pyo3(signature = (t, psi0, dpsi0, parts, method, rtol, atol, max_step, linear_psi_ref=None, max_steps=None))]
    #[allow(clippy::too_many_arguments)]
    #[rustfmt::skip]
    fn simulate_many<'py>(
        &self, py: Python<'py>, t: InArray<'py>, psi0: InArray<'py>, dpsi0: InArray<'py>, parts: Vec<Vec<Bound<'py, PyAny>>>,
        method: &str, rtol: f64, atol: f64, max_step: f64, linear_psi_ref: Option<InArray<'py>>, max_steps: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let nd = self.inner.n_dof();
        let (method, model) = integration(py, nd, (method, rtol, atol, max_step), linear_psi_ref, max_steps)?;
        let t = array(py, "t", &t, &[-1])?;
        let psi0 = array(py, "psi0", &psi0, &[-1, nd as isize])?;
        let n = psi0.len() / nd;
        let dpsi0 = array(py, "dpsi0", &dpsi0, &[n as isize, nd as isize])?;
        one_or_each(py, "controllers", parts.len(), n, "initial state")?;
        let laws = parts.into_iter().map(|p| controller(py, p)).collect::<PyResult<Vec<_>>>()?;
        let robot = &self.inner;
        let flights = detached(py, || simulate_many(robot, &t, &psi0, &dpsi0, &laws, &model, &method))?;
        flights_dict(py, t, &flights, nd, true)
    }

    /// The nonlinear stable inverse on its own uniform grid; returns a dict of
    /// arrays plus the iteration record and the warm-start state (rho, th0).
    /// `directions` (n_c, p): also the directional derivatives of the signals
    /// along its columns (dq_dc, dv_dc, ddv_dc, du_dc with p columns).
    #[pyo3(signature = (zd, y0, yf, tf, coeffs, nodes, tol, max_iter, anderson, warm_rho=None, warm_th0=None, family="harmonic", directions=None))]
    #[allow(clippy::too_many_arguments)]
    #[rustfmt::skip]
    fn nonlinear_stable_inverse<'py>(
        &self, py: Python<'py>, zd: &PyZeroDynamics, y0: Bound<'py, PyAny>, yf: Bound<'py, PyAny>, tf: f64, coeffs: InArray<'py>,
        nodes: &Bound<'py, PyAny>, tol: f64, max_iter: &Bound<'py, PyAny>, anderson: &Bound<'py, PyAny>,
        warm_rho: Option<InArray<'py>>, warm_th0: Option<InArray<'py>>, family: &str, directions: Option<InArray<'py>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let family = family_member(py, family, &y0, &yf, tf, &coeffs)?;
        let directions = nonlinear::directions(py, family.n_coeffs(), directions)?;
        let opt = nonlinear::options(py, nodes, tol, max_iter, anderson)?;
        let warm = nonlinear::warm_start(py, warm_rho, warm_th0)?;
        let (robot, zd) = (&self.inner, &zd.inner);
        let sol = detached(py, || {
            let w = warm.as_ref().map(|(r, t)| (r.as_slice(), t.as_slice()));
            nonlinear_stable_inverse(robot, zd, &family, &opt, w, directions.as_ref())
        })?;
        nonlinear::solution_dict(py, sol, zd.n_q(), directions.is_some())
    }

    /// Stable inverses of n trajectories of one family in parallel, sampled at
    /// the shared times `t`: trajectory i has `y0s[i]`, `yfs[i]` (n, 2), `tfs[i]`
    /// (n,), `coeffs[i]` (n, k, 2) and is inverted on `zds[i]` (or on `zds[0]`
    /// for all). Returns a dict of the arrays of `stable_inverse` stacked along
    /// a leading axis of length n, and horizon (n, 2).
    #[pyo3(signature = (zds, y0s, yfs, tfs, coeffs, t, torque, derivatives, family))]
    #[allow(clippy::too_many_arguments)]
    #[rustfmt::skip]
    fn stable_inverse_many<'py>(
        &self, py: Python<'py>, zds: Vec<PyRef<'py, PyZeroDynamics>>,
        y0s: InArray<'py>, yfs: InArray<'py>, tfs: InArray<'py>, coeffs: InArray<'py>, t: InArray<'py>, torque: &str, derivatives: bool, family: &str,
    ) -> PyResult<Bound<'py, PyDict>> {
        let tfs = array(py, "tfs", &tfs, &[-1])?;
        let n = tfs.len();
        let y0s = array(py, "y0s", &y0s, &[n as isize, 2])?;
        let yfs = array(py, "yfs", &yfs, &[n as isize, 2])?;
        let c = array(py, "coeffs", &coeffs, &[n as isize, -1, 2])?;
        let t = array(py, "t", &t, &[-1])?;
        let torque = TorqueModel::parse(torque).py_err(py)?;
        one_or_each(py, "zero dynamics", zds.len(), n, "trajectory")?;
        let width = c.len().checked_div(n).unwrap_or(0);
        let mut items = Vec::with_capacity(n);
        for i in 0..n {
            let zd = &zds[if zds.len() == 1 { 0 } else { i }];
            let (y0, yf) = ([y0s[2 * i], y0s[2 * i + 1]], [yfs[2 * i], yfs[2 * i + 1]]);
            let ci = c[i * width..(i + 1) * width].to_vec();
            items.push((&zd.inner, OutputFamily::new(family, y0, yf, tfs[i], ci).py_err(py)?));
        }
        let robot = &self.inner;
        let all = detached(py, || stable_inverse_many(robot, &items, &t, torque, derivatives))?;
        samples_dict(py, all, t, derivatives, true)
    }

    fn zero_dynamics(&self, py: Python<'_>, y_ref: Bound<'_, PyAny>) -> PyResult<PyZeroDynamics> {
        let y_ref = pair(py, "y_ref", &y_ref)?;
        let robot = &self.inner;
        Ok(PyZeroDynamics {
            inner: detached(py, || ZeroDynamics::new(robot, y_ref))?,
        })
    }

    /// The closed-form stable inverse at times `t`; returns a dict of arrays.
    #[pyo3(signature = (zd, y0, yf, tf, coeffs, t, torque, derivatives, family="harmonic"))]
    #[allow(clippy::too_many_arguments)]
    #[rustfmt::skip]
    fn stable_inverse<'py>(
        &self, py: Python<'py>, zd: &PyZeroDynamics, y0: Bound<'py, PyAny>, yf: Bound<'py, PyAny>, tf: f64,
        coeffs: InArray<'py>, t: InArray<'py>, torque: &str, derivatives: bool, family: &str,
    ) -> PyResult<Bound<'py, PyDict>> {
        let family = family_member(py, family, &y0, &yf, tf, &coeffs)?;
        let t = array(py, "t", &t, &[-1])?;
        let torque = TorqueModel::parse(torque).py_err(py)?;
        let (robot, zd) = (&self.inner, &zd.inner);
        let s = detached_serial(py, || stable_inverse(robot, zd, &family, &t, torque, derivatives))?;
        samples_dict(py, vec![s], t, derivatives, false)
    }
}
