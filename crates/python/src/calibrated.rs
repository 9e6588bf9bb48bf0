//! Coefficients and what they give: the block, calibrated readings and angles.

use distoxcal_core::{self as core, Coefficients};
use nalgebra::Vector3;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::convert::{check_shape, coefficients_of_vec, coefficients_vec, readings};
use crate::errors::engine_error;

/// Azimuth, clino and roll in degrees, shape (n, 3), from G and M in the device frame, shape
/// (n, 6) (`calibration.md` §4.5). Raw readings give the uncalibrated angles.
#[pyfunction]
pub fn angles<'py>(py: Python<'py>, gm: PyReadonlyArray2<'py, f64>) -> PyResult<Bound<'py, PyAny>> {
    let v = gm.as_array();
    check_shape("gm", &v, 6)?;
    let mut out = Array2::<f64>::zeros((v.nrows(), 3));
    for (i, r) in v.rows().into_iter().enumerate() {
        let a = core::angles_of(
            &Vector3::new(r[0], r[1], r[2]),
            &Vector3::new(r[3], r[4], r[5]),
        );
        out[(i, 0)] = a.azimuth.to_degrees();
        out[(i, 1)] = a.clino.to_degrees();
        out[(i, 2)] = a.roll.to_degrees();
    }
    Ok(out.into_pyarray(py).into_any())
}

/// The 52-byte coefficient block of `coefficients` (a vector of 27: aG bG aM bM nL).
#[pyfunction]
#[pyo3(name = "encode_block")]
pub fn encode_block_py<'py>(
    py: Python<'py>,
    coefficients: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyBytes>> {
    let c = coefficients_of_vec(&coefficients)?;
    Ok(PyBytes::new(py, &c.to_block()))
}

/// Decodes a block of 52 (or 104) bytes into the coefficients of each sensor set, each a
/// vector of 27 (aG bG aM bM nL).
#[pyfunction]
pub fn decode_block<'py>(py: Python<'py>, block: &[u8]) -> PyResult<Vec<Bound<'py, PyAny>>> {
    let sets = Coefficients::from_blocks(block).map_err(engine_error)?;
    Ok(sets.iter().map(|c| coefficients_vec(py, c)).collect())
}

/// Calibrated G and M, shape (n, 6), of raw readings, shape (n, 6), under `coefficients` (27).
#[pyfunction]
pub fn apply<'py>(
    py: Python<'py>,
    raw: PyReadonlyArray2<'py, f64>,
    coefficients: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let c = coefficients_of_vec(&coefficients)?;
    let v = raw.as_array();
    check_shape("raw", &v, 6)?;
    let mut out = Array2::<f64>::zeros((v.nrows(), 6));
    for (i, r) in readings(&v).iter().enumerate() {
        let g = c.apply_g(&r.g_scaled());
        let m = c.apply_m(&r.m_scaled());
        for k in 0..3 {
            out[(i, k)] = g[k];
            out[(i, 3 + k)] = m[k];
        }
    }
    Ok(out.into_pyarray(py).into_any())
}

/// Decodes 16-bit words as TopoDroid does (`calibration.md` §1.1): above 32768 is negative.
#[pyfunction]
pub fn decode_words<'py>(py: Python<'py>, words: PyReadonlyArray1<'py, u16>) -> Bound<'py, PyAny> {
    words
        .as_array()
        .iter()
        .map(|&w| i64::from(core::decode_word(w)))
        .collect::<Vec<_>>()
        .into_pyarray(py)
        .into_any()
}
