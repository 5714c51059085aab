//! The `ZeroDynamics` class: the matrices of (6)-(10), the eigenvalues and
//! the tail lengths of the linearized zero dynamics.
#![allow(non_snake_case)]

use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::convert::{mat, to_py, vec1, vec2};
use crate::error::Error;
use crate::zero_dynamics::ZeroDynamics;

/// The linearized zero dynamics at a reference configuration (MODEL.md Sec. 5).
#[pyclass(name = "ZeroDynamics", module = "flexspace_rs._core", frozen)]
pub struct PyZeroDynamics {
    pub(super) inner: ZeroDynamics,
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
