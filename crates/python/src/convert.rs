//! What crosses the binding: numpy arrays in, checked for shape and turned into the engine's
//! shots and coefficients; coefficients and optional figures out as numpy arrays.

use distoxcal_core::{self as core, Coefficients, Reading, Shot, Status};
use nalgebra::{Matrix3, Vector3};
use numpy::ndarray::ArrayView2;
use numpy::npyffi::flags::NPY_ARRAY_WRITEABLE;
use numpy::{
    Element, IntoPyArray, PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::errors::{argument_error, engine_error};

/// Refuses array `what` unless it has `cols` columns.
pub fn check_shape(what: &str, view: &ArrayView2<'_, f64>, cols: usize) -> PyResult<()> {
    if view.ncols() != cols {
        return Err(argument_error(
            what,
            format!(
                "{what}: expected an array of shape (n, {cols}), got {:?}",
                view.shape()
            ),
        ));
    }
    Ok(())
}

/// The readings of an array of shape (n, 6).
pub fn readings(view: &ArrayView2<'_, f64>) -> Vec<Reading> {
    view.rows()
        .into_iter()
        .map(|r| Reading::from_raw([r[0], r[1], r[2], r[3], r[4], r[5]]))
        .collect()
}

/// Builds engine shots from the numpy arrays, checking every shape.
pub fn shots_from(
    raw: &PyReadonlyArray2<'_, f64>,
    groups: &PyReadonlyArray1<'_, i64>,
    status: &PyReadonlyArray1<'_, i8>,
    raw2: Option<&PyReadonlyArray2<'_, f64>>,
) -> PyResult<Vec<Shot>> {
    let raw = raw.as_array();
    check_shape("raw", &raw, 6)?;
    let n = raw.nrows();
    let groups = groups.as_array();
    let status = status.as_array();
    for (what, len) in [("groups", groups.len()), ("status", status.len())] {
        if len != n {
            return Err(engine_error(core::Error::LengthMismatch {
                what,
                expected: n,
                found: len,
            }));
        }
    }
    let second = match raw2 {
        Some(r2) => {
            let r2 = r2.as_array();
            check_shape("raw2", &r2, 6)?;
            if r2.nrows() != n {
                return Err(engine_error(core::Error::LengthMismatch {
                    what: "raw2",
                    expected: n,
                    found: r2.nrows(),
                }));
            }
            Some(readings(&r2))
        }
        None => None,
    };
    let first = readings(&raw);
    Ok(first
        .into_iter()
        .enumerate()
        .map(|(i, r)| Shot {
            first: r,
            second: second.as_ref().map(|s| s[i]),
            group: i32::try_from(groups[i]).unwrap_or(if groups[i] < 0 { -1 } else { i32::MAX }),
            status: if status[i] == 0 {
                Status::Normal
            } else {
                Status::Deleted
            },
        })
        .collect())
}

/// Coefficients as the one shape that crosses the bindings: a vector of 27, aG (9, row-major),
/// bG, aM (9, row-major), bM, nL.
pub fn coefficients_vec<'py>(py: Python<'py>, c: &Coefficients) -> Bound<'py, PyAny> {
    let mut v = Vec::with_capacity(27);
    for (a, b) in [(&c.a_g, &c.b_g), (&c.a_m, &c.b_m)] {
        for i in 0..3 {
            for j in 0..3 {
                v.push(a[(i, j)]);
            }
        }
        v.extend(b.iter());
    }
    v.extend(c.n_l.iter());
    frozen(py, v)
}

/// Coefficients from a flat vector of 27: aG (9, row-major), bG, aM (9), bM, nL.
pub fn coefficients_of_vec(v: &PyReadonlyArray1<'_, f64>) -> PyResult<Coefficients> {
    let v = v.as_array();
    if v.len() != 27 {
        return Err(argument_error(
            "coefficients",
            format!(
                "coefficients: expected 27 values (aG, bG, aM, bM, nL), got {}",
                v.len()
            ),
        ));
    }
    Ok(Coefficients {
        a_g: Matrix3::from_fn(|i, j| v[3 * i + j]),
        b_g: Vector3::new(v[9], v[10], v[11]),
        a_m: Matrix3::from_fn(|i, j| v[12 + 3 * i + j]),
        b_m: Vector3::new(v[21], v[22], v[23]),
        n_l: Vector3::new(v[24], v[25], v[26]),
    })
}

/// Per-shot figures as an array, NaN for `None`.
pub fn optional_errors<'py>(py: Python<'py>, v: &[Option<f64>]) -> Bound<'py, PyAny> {
    frozen(py, v.iter().map(|e| e.unwrap_or(f64::NAN)).collect())
}

/// Refuses a sensor set the shots do not have.
pub fn check_set(sensor_set: u8, has_second: bool) -> PyResult<()> {
    if !(1..=2).contains(&sensor_set) || (sensor_set == 2 && !has_second) {
        return Err(argument_error(
            "sensor_set",
            format!("sensor_set {sensor_set}: the shots have no such sensor set"),
        ));
    }
    Ok(())
}

/// The arrays of one shot set: raw readings (n, 6), groups and status.
pub type ShotArrays<'py> = (
    PyReadonlyArray2<'py, f64>,
    PyReadonlyArray1<'py, i64>,
    PyReadonlyArray1<'py, i8>,
);

/// The `(saturated, g_zero)` flags of shots as two boolean arrays.
pub fn flag_arrays<'py>(py: Python<'py>, shots: &[Shot]) -> (Bound<'py, PyAny>, Bound<'py, PyAny>) {
    let (sat, gz): (Vec<bool>, Vec<bool>) = shots
        .iter()
        .map(|s| {
            let f = s.flags();
            (f.saturated, f.g_zero)
        })
        .unzip();
    (
        sat.into_pyarray(py).into_any(),
        gz.into_pyarray(py).into_any(),
    )
}

/// `v` as a read-only numpy array: a result's arrays are values, as the Python API hands them
/// out (cleared here, the Python side need not call `setflags` on each).
pub fn frozen<'py, T: Element>(py: Python<'py>, v: Vec<T>) -> Bound<'py, PyAny> {
    // Copied into numpy's own memory: cheaper, for a result's small arrays, than handing numpy
    // the vector with an owner object.
    let a: Bound<'py, PyArray1<T>> = PyArray1::from_slice(py, &v);
    // SAFETY: the array was just made and nothing else holds it; clearing WRITEABLE is what
    // numpy's PyArray_CLEARFLAGS does.
    unsafe { (*a.as_array_ptr()).flags &= !NPY_ARRAY_WRITEABLE };
    a.into_any()
}
