//! Grouping the shots, and their flags.

use distoxcal_core::grouping::{self, Policy};
use distoxcal_core::{self as core, Shot};
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::convert::{check_shape, flag_arrays, readings, shots_from};
use crate::errors::{argument_error, engine_error};

fn parse_policy(policy: &str, tolerance: f64) -> PyResult<Policy> {
    match policy {
        "four" => Ok(Policy::Four),
        "first16" => Ok(Policy::First16),
        "angle" if (0.0..=180.0).contains(&tolerance) => Ok(Policy::Angle {
            tolerance_deg: tolerance,
        }),
        "angle" => Err(argument_error(
            "tolerance",
            format!("tolerance {tolerance}: expected degrees from 0 to 180"),
        )),
        other => Err(argument_error(
            "policy",
            format!("policy {other:?}: expected 'four', 'first16' or 'angle'"),
        )),
    }
}

/// Groups by policy `"four"` or `"first16"` (TopoDroid's and PocketTopo's), or `"angle"` (a
/// shot further than `tolerance` degrees from its group's running mean laser direction starts
/// the next group; 40 degrees by default, TopoDroid's), from the start or, with `start`, from
/// that shot on, which keeps its group.
/// Deleted shots keep their group.
#[pyfunction]
#[pyo3(signature = (raw, groups, status, policy, *, start=None, tolerance=40.0))]
#[allow(clippy::too_many_arguments)]
pub fn assign_groups<'py>(
    py: Python<'py>,
    raw: PyReadonlyArray2<'py, f64>,
    groups: PyReadonlyArray1<'py, i64>,
    status: PyReadonlyArray1<'py, i8>,
    policy: &str,
    start: Option<usize>,
    tolerance: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let policy = parse_policy(policy, tolerance)?;
    let shots = shots_from(&raw, &groups, &status, None)?;
    let out = match start {
        None => grouping::assign(&shots, policy).map_err(engine_error)?,
        Some(s) => grouping::assign_from(&shots, policy, Some(s)),
    };
    Ok(out
        .into_iter()
        .map(i64::from)
        .collect::<Vec<_>>()
        .into_pyarray(py)
        .into_any())
}

/// The groups as the fit sees them: the shot indices of each run of a positive group number,
/// contiguous in shot order among the shots `in_fit`.
#[pyfunction]
pub fn group_runs(
    groups: PyReadonlyArray1<'_, i64>,
    in_fit: PyReadonlyArray1<'_, bool>,
) -> PyResult<Vec<Vec<usize>>> {
    let g = groups.as_array();
    let f = in_fit.as_array();
    if f.len() != g.len() {
        return Err(engine_error(core::Error::LengthMismatch {
            what: "in_fit",
            expected: g.len(),
            found: f.len(),
        }));
    }
    let g: Vec<i32> = g
        .iter()
        .map(|&x| i32::try_from(x).unwrap_or(if x < 0 { -1 } else { i32::MAX }))
        .collect();
    Ok(grouping::runs(&g, |i| f[i]))
}

/// Per-shot flags: `(saturated, g_zero)` boolean arrays.
#[pyfunction]
#[pyo3(signature = (raw, raw2=None))]
pub fn shot_flags<'py>(
    py: Python<'py>,
    raw: PyReadonlyArray2<'py, f64>,
    raw2: Option<PyReadonlyArray2<'py, f64>>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let first = raw.as_array();
    check_shape("raw", &first, 6)?;
    let second = match &raw2 {
        Some(r2) => {
            let r2 = r2.as_array();
            check_shape("raw2", &r2, 6)?;
            if r2.nrows() != first.nrows() {
                return Err(engine_error(core::Error::LengthMismatch {
                    what: "raw2",
                    expected: first.nrows(),
                    found: r2.nrows(),
                }));
            }
            Some(readings(&r2))
        }
        None => None,
    };
    let shots: Vec<Shot> = readings(&first)
        .into_iter()
        .enumerate()
        .map(|(i, r)| Shot {
            first: r,
            second: second.as_ref().map(|s| s[i]),
            ..Shot::default()
        })
        .collect();
    Ok(flag_arrays(py, &shots))
}
