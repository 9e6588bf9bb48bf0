//! Judging calibrations: coverage, validation of one against another, per-shot diagnostics.

use distoxcal_core::{self as core, Shot};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::convert::{
    check_shape, coefficients_of_vec, optional_errors, readings, shots_from, ShotArrays,
};
use crate::errors::{argument_error, engine_error};
use crate::records::{Diagnostics, ErrorStats, Validation};

/// The coverage grid: ring sizes (61, from the north pole down) and every cell's unit vector,
/// shape (4586, 3), in (north, east, up) (`calibration.md` §5.4).
#[pyfunction]
pub fn coverage_grid<'py>(py: Python<'py>) -> (Vec<usize>, Bound<'py, PyAny>) {
    let g = core::coverage::Grid::new();
    let cells = Array2::from_shape_fn((g.len(), 3), |(i, k)| g.cells[i][k]);
    (g.sizes, cells.into_pyarray(py).into_any())
}

/// Coverage percentage and cell values (1 uncovered ... 0 covered) of shots: `kind` "raw",
/// "calibrated" (needs `coefficients`), "g", "m" or "roll" (`calibration.md` §5.4).
#[pyfunction]
#[pyo3(signature = (raw, groups, status, kind, coefficients=None))]
pub fn coverage<'py>(
    py: Python<'py>,
    raw: PyReadonlyArray2<'py, f64>,
    groups: PyReadonlyArray1<'py, i64>,
    status: PyReadonlyArray1<'py, i8>,
    kind: &str,
    coefficients: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<(f64, Bound<'py, PyAny>)> {
    use core::coverage::{self as cov, Sensor};
    let shots = shots_from(&raw, &groups, &status, None)?;
    let grid = cov::Grid::new();
    let c = match kind {
        "raw" => cov::raw(&grid, &shots),
        "calibrated" => {
            let Some(v) = coefficients.as_ref() else {
                return Err(argument_error(
                    "coefficients",
                    "calibrated coverage needs coefficients",
                ));
            };
            cov::calibrated(&grid, &shots, &coefficients_of_vec(v)?)
        }
        "g" => cov::sensor(&grid, &shots, Sensor::G),
        "m" => cov::sensor(&grid, &shots, Sensor::M),
        "roll" => cov::roll(&grid, &shots),
        other => {
            return Err(argument_error(
                "kind",
                format!("kind {other:?}: expected 'raw', 'calibrated', 'g', 'm' or 'roll'"),
            ))
        }
    };
    Ok((c.percent, c.values.into_pyarray(py).into_any()))
}

/// The engine's statistics as a result.
fn stats(py: Python<'_>, s: &core::validate::ErrorStats) -> PyResult<Py<ErrorStats>> {
    Py::new(
        py,
        ErrorStats {
            mean_deg: s.mean_deg,
            stddev_deg: s.stddev_deg,
            max_deg: s.max_deg,
            values_deg: s.values_deg.clone().into_pyarray(py).into_any().unbind(),
        },
    )
}

/// Validation of calibration A (coefficients `ca`, fitted on shots `a`, each shot set a tuple
/// `(raw, groups, status)`) against B: a [`Validation`].
#[pyfunction]
pub fn validate<'py>(
    py: Python<'py>,
    a: ShotArrays<'py>,
    ca: PyReadonlyArray1<'py, f64>,
    b: ShotArrays<'py>,
    cb: PyReadonlyArray1<'py, f64>,
) -> PyResult<Validation> {
    let sa = shots_from(&a.0, &a.1, &a.2, None)?;
    let sb = shots_from(&b.0, &b.1, &b.2, None)?;
    let v = core::validate::validate(
        &sa,
        &coefficients_of_vec(&ca)?,
        &sb,
        &coefficients_of_vec(&cb)?,
    )
    .map_err(engine_error)?;
    Ok(Validation {
        b_on_a: stats(py, &v.b_on_a)?,
        a_on_b: stats(py, &v.a_on_b)?,
        difference: stats(py, &v.difference)?,
    })
}

/// Angle, degrees, between the two sensor sets' calibrated directions per shot (NaN where a
/// shot is not usable).
#[pyfunction]
pub fn sensor_difference<'py>(
    py: Python<'py>,
    raw: PyReadonlyArray2<'py, f64>,
    raw2: PyReadonlyArray2<'py, f64>,
    groups: PyReadonlyArray1<'py, i64>,
    status: PyReadonlyArray1<'py, i8>,
    c1: PyReadonlyArray1<'py, f64>,
    c2: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let shots = shots_from(&raw, &groups, &status, Some(&raw2))?;
    let d = core::validate::sensor_difference(
        &shots,
        &coefficients_of_vec(&c1)?,
        &coefficients_of_vec(&c2)?,
    );
    Ok(optional_errors(py, &d))
}

/// Calibrated |G|, |M| and G-M angle (degrees) of every shot.
#[pyfunction]
pub fn diagnostics<'py>(
    py: Python<'py>,
    raw: PyReadonlyArray2<'py, f64>,
    coefficients: PyReadonlyArray1<'py, f64>,
) -> PyResult<Diagnostics> {
    let v = raw.as_array();
    check_shape("raw", &v, 6)?;
    let shots: Vec<Shot> = readings(&v)
        .into_iter()
        .map(|r| Shot {
            first: r,
            ..Shot::default()
        })
        .collect();
    let dg = core::validate::diagnostics(&shots, &coefficients_of_vec(&coefficients)?);
    Ok(Diagnostics {
        g_norm: dg.g_norm.into_pyarray(py).into_any().unbind(),
        m_norm: dg.m_norm.into_pyarray(py).into_any().unbind(),
        gm_angle_deg: dg.gm_angle_deg.into_pyarray(py).into_any().unbind(),
    })
}
