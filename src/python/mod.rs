//! The pyo3 boundary: registration of the `_core` module, one binding file
//! per area, the conversions and the error mapping in one place
//! ([`convert`]). No numerics and no domain logic live here: every check of
//! a precondition is in the core function it guards.
//!
//! - [`convert`]: numpy arrays in and out, errors and panics to exceptions;
//! - [`robot`]: the `Robot` class (model, simulations, inverses);
//! - [`zero_dynamics`]: the `ZeroDynamics` class;
//! - [`nonlinear`]: the nonlinear inverse's `NonlinearSolver` class and the
//!   conversions it shares with `Robot.nonlinear_stable_inverse`;
//! - [`controllers`]: torque laws and integration methods of a simulation;
//! - [`family`]: samples of a desired output.

// The bindings spell out their numpy return tuples as Python sees them.
#![allow(clippy::type_complexity)]

mod controllers;
mod convert;
mod family;
mod nonlinear;
mod robot;
mod survey;
mod zero_dynamics;

use pyo3::prelude::*;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<robot::PyRobot>()?;
    m.add_class::<zero_dynamics::PyZeroDynamics>()?;
    m.add_class::<nonlinear::PyNonlinearSolver>()?;
    m.add_function(wrap_pyfunction!(family::trajectory_samples, m)?)?;
    m.add_function(wrap_pyfunction!(controllers::tracking_linearization, m)?)?;
    m.add_function(wrap_pyfunction!(controllers::riccati_sweep, m)?)?;
    survey::register(m)?;
    // Constants shared with Python: read from here, never copied.
    m.add("HYPERBOLIC_TOL", crate::zero_dynamics::HYPERBOLIC_TOL)?;
    m.add("TAIL_DECAY", crate::zero_dynamics::TAIL_DECAY)?;
    m.add("INVARIANCE_TOL", crate::zero_dynamics::INVARIANCE_TOL)?;
    m.add("MAX_OUTPUT_VALUES", crate::limits::MAX_OUTPUT_VALUES)?;
    m.add("MAX_NODES", crate::limits::MAX_NODES)?;
    m.add("MIN_NODES", crate::limits::MIN_NODES)?;
    m.add("MAX_ITERATIONS", crate::limits::MAX_ITERATIONS)?;
    m.add("MAX_ANDERSON", crate::limits::MAX_ANDERSON)?;
    m.add("MAX_STEPS", crate::limits::MAX_STEPS)?;
    m.add("MAX_RK4_STEPS", crate::limits::MAX_RK4_STEPS)?;
    m.add("MAX_EXPONENT", crate::inversion::MAX_EXPONENT)?;
    m.add("MAX_MODES", crate::model::params::MAX_MODES)?;
    m.add("DEFAULT_ROBOT_PARAMS", default_robot_params(m.py())?)?;
    Ok(())
}

/// The core's `RobotParams::default()` as a dict of `RobotParams`'s field
/// names, so that a test holds the Python defaults to the Rust ones.
fn default_robot_params(py: Python<'_>) -> PyResult<Bound<'_, pyo3::types::PyDict>> {
    let p = crate::model::params::RobotParams::default();
    let d = pyo3::types::PyDict::new(py);
    d.set_item("link_length", p.link_length.to_vec())?;
    d.set_item("link_density", p.link_density.to_vec())?;
    d.set_item("link_EI", p.link_EI.to_vec())?;
    d.set_item("tip_mass", p.tip_mass.to_vec())?;
    d.set_item("hub_inertia", p.hub_inertia.to_vec())?;
    d.set_item("station_mass", p.station_mass)?;
    d.set_item("station_inertia", p.station_inertia)?;
    d.set_item("mount_offset", p.mount_offset.to_vec())?;
    d.set_item("n_modes", p.n_modes)?;
    d.set_item("zeta", p.zeta)?;
    let convention = match p.root_convention {
        crate::model::params::RootConvention::Chord => "chord",
        crate::model::params::RootConvention::Tangent => "tangent",
    };
    d.set_item("root_convention", convention)?;
    Ok(d)
}
