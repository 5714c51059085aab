//! Conversions between numpy / Python values and the core's types, and the
//! one mapping of core errors (and panics) to `flexspace_rs.errors` classes.
//! Shapes and finiteness of arrays are checked here; nothing numerical.
#![allow(non_snake_case)]

use std::panic::{catch_unwind, AssertUnwindSafe};

use nalgebra::DMatrix;
use numpy::ndarray::{Array1, Array2, ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict};

use crate::error::{check_finite, Error};
use crate::family::OutputFamily;
use crate::inversion::samples::signals;
use crate::inversion::InverseSamples;
use crate::parallel::map_parallel;

/// Map a core error to its Python class in `flexspace_rs.errors`.
pub(super) fn to_py(py: Python<'_>, e: Error) -> PyErr {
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

pub(super) trait IntoPy<T> {
    fn py_err(self, py: Python<'_>) -> PyResult<T>;
}

impl<T> IntoPy<T> for Result<T, Error> {
    fn py_err(self, py: Python<'_>) -> PyResult<T> {
        self.map_err(|e| to_py(py, e))
    }
}

/// A NumPy float64 argument, of a shape [`array`] checks.
pub(super) type InArray<'py> = PyReadonlyArrayDyn<'py, f64>;
/// A NumPy float64 vector result.
pub(super) type OutVector<'py> = PyResult<Bound<'py, PyArray1<f64>>>;

/// A member of the named output family from its Python arguments: the `y0`,
/// `yf` pairs and the (n, 2) `coeffs`.
pub(super) fn family_member(
    py: Python<'_>,
    family: &str,
    y0: &Bound<'_, PyAny>,
    yf: &Bound<'_, PyAny>,
    tf: f64,
    coeffs: &InArray<'_>,
) -> PyResult<OutputFamily> {
    let (y0, yf) = (pair(py, "y0", y0)?, pair(py, "yf", yf)?);
    let c = array(py, "coeffs", coeffs, &[-1, 2])?;
    OutputFamily::new(family, y0, yf, tf, c).py_err(py)
}

/// `got` items (of `what`) where one shared by all or one per each of `n`
/// (each an `each`) is wanted.
pub(super) fn one_or_each(
    py: Python<'_>,
    what: &str,
    got: usize,
    n: usize,
    each: &str,
) -> PyResult<()> {
    if got == 1 || got == n {
        return Ok(());
    }
    let want = format!("1 or {n} (one per {each})");
    Err(to_py(py, Error::shape(what, want, format!("{got}"))))
}

/// A float64 array of exactly `shape` (-1 for any length), as a flat row-major vector.
pub(super) fn array(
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

pub(super) fn vec1<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    Array1::from_vec(v).into_pyarray(py)
}

/// A broken invariant of the core (never an input's fault): an error, not a panic.
pub(super) fn internal(what: String) -> PyErr {
    PyRuntimeError::new_err(format!(
        "flexspace_rs internal error: {what} (please report it)"
    ))
}

pub(super) fn vec2<'py>(
    py: Python<'py>,
    v: Vec<f64>,
    cols: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (n, rows) = (v.len(), v.len().checked_div(cols).unwrap_or(0));
    Array2::from_shape_vec((rows, cols), v)
        .map(|a| a.into_pyarray(py))
        .map_err(|_| internal(format!("{n} values do not fill rows of {cols}")))
}

/// An integer argument in `lo..=hi`; anything else (a float, a bool, an int
/// too large for i64) is an InvalidParameterError, not an OverflowError.
pub(super) fn int_arg(
    py: Python<'_>,
    what: &str,
    x: &Bound<'_, PyAny>,
    lo: i64,
    hi: i64,
) -> PyResult<i64> {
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
pub(super) fn checked<T: AsRef<[f64]>>(
    py: Python<'_>,
    func: &str,
    out: T,
    inputs: &[&[f64]],
) -> PyResult<T> {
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

pub(super) fn mat<'py>(py: Python<'py>, m: &DMatrix<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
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
pub(super) fn real_vec(py: Python<'_>, what: &str, x: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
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
pub(super) fn pair(py: Python<'_>, what: &str, x: &Bound<'_, PyAny>) -> PyResult<[f64; 2]> {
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

/// `f` with the GIL released; its error mapped to its Python class, and a
/// panic (a broken invariant of the core, never an input's fault) to an
/// internal error instead of reaching Python. Its parallel work runs in the
/// process's own pool (`parallel::in_process_pool`: safe in forked workers).
pub(super) fn detached<T: Send>(
    py: Python<'_>,
    f: impl FnOnce() -> Result<T, Error> + Send,
) -> PyResult<T> {
    caught(
        py.detach(|| crate::parallel::in_process_pool(|| catch_unwind(AssertUnwindSafe(f)))),
        py,
    )
}

/// [`detached`] for work without parallel iterators, run in the calling
/// thread: entering the pool hands the call to one of its threads and
/// wakes the caller again when it is done, which cost more than the
/// planner's small calls themselves (an LP of a few hundred microseconds,
/// a survey round, an affine map; hundreds of them per plan).
pub(super) fn detached_serial<T: Send>(
    py: Python<'_>,
    f: impl FnOnce() -> Result<T, Error> + Send,
) -> PyResult<T> {
    caught(py.detach(|| catch_unwind(AssertUnwindSafe(f))), py)
}

fn caught<T>(r: std::thread::Result<Result<T, Error>>, py: Python<'_>) -> PyResult<T> {
    match r {
        Ok(r) => r.py_err(py),
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic".into());
            Err(internal(what))
        }
    }
}

/// A float64 array of the given shape from a row-major buffer.
pub(super) fn arrayd<'py>(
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
pub(super) fn concat<'a>(parts: impl Iterator<Item = &'a [f64]> + Clone) -> Vec<f64> {
    let mut v = Vec::with_capacity(parts.clone().map(|p| p.len()).sum());
    for p in parts {
        v.extend_from_slice(p);
    }
    v
}

/// Inverse samples as a dict of numpy arrays, every signal of
/// [`crate::inversion::samples::SIGNALS`] (the coefficient derivatives only
/// with `derivatives`) shaped `(m, rows[, n_c])` for one inverse, or stacked
/// along a leading axis `(n, m, rows[, n_c])` for a batch (`stacked`); `t` the
/// shared times and `horizon` a pair, or an (n, 2) array for a batch.
pub(super) fn samples_dict<'py>(
    py: Python<'py>,
    mut all: Vec<InverseSamples>,
    t: Vec<f64>,
    derivatives: bool,
    stacked: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let (n, m) = (all.len(), t.len());
    let (nq, nd, nc) = all
        .first()
        .map(|s| (s.n_q, s.n_dof, s.n_c))
        .unwrap_or((0, 0, 0));
    let lead = if stacked { vec![n, m] } else { vec![m] };
    let sigs: Vec<_> = signals(derivatives).collect();
    let values = if stacked {
        // The copies (and the first touch of their pages) in parallel too, signal by signal.
        let all = &all;
        detached(py, || {
            map_parallel(&sigs, |sig| {
                Ok(concat(all.iter().map(|s| (sig.get)(s).as_slice())))
            })
        })?
    } else {
        let one = all
            .first_mut()
            .ok_or_else(|| internal("no inverse to convert".into()))?;
        sigs.iter().map(|sig| sig.take(one)).collect()
    };
    let d = PyDict::new(py);
    d.set_item("t", vec1(py, t))?;
    for (sig, v) in sigs.iter().zip(values) {
        let shape: Vec<usize> = lead
            .iter()
            .copied()
            .chain(sig.sample_shape(nq, nd, nc))
            .collect();
        d.set_item(sig.name, arrayd(py, v, &shape)?)?;
    }
    if stacked {
        let horizon: Vec<f64> = all
            .iter()
            .flat_map(|s| [s.horizon.0, s.horizon.1])
            .collect();
        d.set_item("horizon", arrayd(py, horizon, &[n, 2])?)?;
    } else {
        d.set_item("horizon", (all[0].horizon.0, all[0].horizon.1))?;
    }
    Ok(d)
}
