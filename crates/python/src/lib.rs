//! `distoxcal._core`: thin Python bindings of the distoxcal engine.
//!
//! Arrays come in as numpy arrays, are checked for shape, copied into the engine's types, and
//! results go back as plain arrays and dicts; the Python package builds its objects from them.

use distoxcal_core::fit::{Algorithm, Extras, FitSettings};
use distoxcal_core::grouping::{self, Policy};
use distoxcal_core::min::MinSettings;
use distoxcal_core::ml::{Loss, MlSettings};
use distoxcal_core::{self as core, Coefficients, HeebSettings, Reading, Shot, Status};
use nalgebra::{Matrix3, Vector3};
use numpy::ndarray::{Array1, Array2, ArrayView2};
use numpy::{IntoPyArray, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

mod errors;
use errors::{argument_error, engine_error, register_errors};

fn check_shape(what: &str, view: &ArrayView2<'_, f64>, cols: usize) -> PyResult<()> {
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

fn readings(view: &ArrayView2<'_, f64>) -> Vec<Reading> {
    view.rows()
        .into_iter()
        .map(|r| Reading::from_raw([r[0], r[1], r[2], r[3], r[4], r[5]]))
        .collect()
}

/// Builds engine shots from the numpy arrays, checking every shape.
fn shots_from(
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
fn coefficients_vec<'py>(py: Python<'py>, c: &Coefficients) -> Bound<'py, PyAny> {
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
    v.into_pyarray(py).into_any()
}

/// Options of every algorithm, from keyword arguments.
#[allow(clippy::too_many_arguments)]
fn fit_options(
    algorithm: &str,
    eps: f64,
    max_iterations: u32,
    beta: f64,
    gamma: f64,
    loss: &str,
    f_scale: f64,
    bound: bool,
    outlier_threshold: f64,
) -> PyResult<(Algorithm, FitSettings)> {
    let alg = match algorithm {
        "linear" => Algorithm::Heeb { nonlinear: false },
        "nonlinear" => Algorithm::Heeb { nonlinear: true },
        "min" => Algorithm::Min,
        "ml" => Algorithm::Ml { nonlinear: false },
        "ml-nonlinear" => Algorithm::Ml { nonlinear: true },
        other => {
            return Err(argument_error(
                "algorithm",
                format!(
                    "algorithm {other:?}: expected 'linear', 'nonlinear', 'min', 'ml' or \
                     'ml-nonlinear'"
                ),
            ))
        }
    };
    let loss = match loss {
        "linear" => Loss::Linear,
        "soft_l1" => Loss::SoftL1,
        "huber" => Loss::Huber,
        "cauchy" => Loss::Cauchy,
        other => {
            return Err(argument_error(
                "loss",
                format!("loss {other:?}: expected 'linear', 'soft_l1', 'huber' or 'cauchy'"),
            ))
        }
    };
    let mut ml = MlSettings::default()
        .with_loss(loss, f_scale)
        .with_bound(bound);
    ml.outlier_threshold = outlier_threshold;
    let settings = FitSettings {
        heeb: HeebSettings::default()
            .with_eps(eps)
            .with_max_iterations(max_iterations),
        min: MinSettings::default().with_beta(beta).with_gamma(gamma),
        ml,
    };
    Ok((alg, settings))
}

fn optional_errors<'py>(py: Python<'py>, v: &[Option<f64>]) -> Bound<'py, PyAny> {
    v.iter()
        .map(|e| e.unwrap_or(f64::NAN))
        .collect::<Vec<_>>()
        .into_pyarray(py)
        .into_any()
}

/// Fits a calibration of sensor set `sensor_set` (1 or 2) with `algorithm` ("linear" and
/// "nonlinear" are Heeb's; "min" TopoDroid's error minimisation; "ml" and "ml-nonlinear" robust
/// maximum likelihood, the second with the quadratic G term).
///
/// Returns a dict of plain values: the `coefficients` (a vector of 27, see
/// [`coefficients_vec`]) and the 52-byte `block`, `iterations`, `converged`, `message`, the
/// effective `eps` and `max_iterations`, the figures and `shot_errors_deg` (NaN for shots not
/// in the fit), the `saturated` and `g_zero` flags, and what only the algorithm reports (min:
/// `objective`, `gradient_max`, `d`; ml: `sigma_g`, `sigma_m`, `weights`, `outliers`,
/// `bound_rms_deg`, `bound_max_deg`). With `crossval`, also `in_sample` and `logo` (the
/// leave-one-group-out figures), each `mean_deg rms_deg max_deg shot_deg`, or, when the
/// cross-validation cannot run, `crossval_error`, the reason: a fit that computed is never
/// failed by its cross-validation.
#[pyfunction]
#[pyo3(signature = (raw, groups, status, *, algorithm="linear", eps=1e-6,
    max_iterations=200, beta=3.0, gamma=0.05, loss="soft_l1", f_scale=3.0, bound=true,
    outlier_threshold=25.0, crossval=false, raw2=None, sensor_set=1))]
#[allow(clippy::too_many_arguments)]
fn fit<'py>(
    py: Python<'py>,
    raw: PyReadonlyArray2<'py, f64>,
    groups: PyReadonlyArray1<'py, i64>,
    status: PyReadonlyArray1<'py, i8>,
    algorithm: &str,
    eps: f64,
    max_iterations: u32,
    beta: f64,
    gamma: f64,
    loss: &str,
    f_scale: f64,
    bound: bool,
    outlier_threshold: f64,
    crossval: bool,
    raw2: Option<PyReadonlyArray2<'py, f64>>,
    sensor_set: u8,
) -> PyResult<Bound<'py, PyDict>> {
    let shots = shots_from(&raw, &groups, &status, raw2.as_ref())?;
    check_set(sensor_set, raw2.is_some())?;
    let (alg, settings) = fit_options(
        algorithm,
        eps,
        max_iterations,
        beta,
        gamma,
        loss,
        f_scale,
        bound,
        outlier_threshold,
    )?;
    let (rep, cv) = py
        .detach(|| {
            let rep = core::fit::fit(&shots, sensor_set, alg, &settings)?;
            let cv = crossval.then(|| {
                core::fit::cross_validate(&shots, sensor_set, alg, &settings, &rep.coefficients)
            });
            Ok((rep, cv))
        })
        .map_err(engine_error)?;
    let d = PyDict::new(py);
    d.set_item("coefficients", coefficients_vec(py, &rep.coefficients))?;
    d.set_item("block", PyBytes::new(py, &rep.coefficients.to_block()))?;
    d.set_item("iterations", rep.iterations)?;
    d.set_item("converged", rep.termination.is_success())?;
    d.set_item("message", rep.termination.text())?;
    d.set_item("eps", rep.heeb_settings.eps)?;
    d.set_item("max_iterations", rep.heeb_settings.max_iterations)?;
    let f = &rep.figures;
    d.set_item("delta_deg", f.delta_deg)?;
    d.set_item("delta_stddev_deg", f.delta_stddev_deg)?;
    d.set_item("max_error_deg", f.max_error_deg)?;
    d.set_item("delta_bh", f.delta_bh)?;
    d.set_item("dip_deg", f.dip_deg)?;
    d.set_item("roll_diff_deg", f.roll_diff_deg)?;
    d.set_item("roll_diff_topodroid_deg", f.roll_diff_topodroid_deg)?;
    d.set_item("shot_errors_deg", optional_errors(py, &f.shot_errors_deg))?;
    let flags: Vec<_> = shots.iter().map(Shot::flags).collect();
    d.set_item(
        "saturated",
        flags
            .iter()
            .map(|f| f.saturated)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    d.set_item(
        "g_zero",
        flags
            .iter()
            .map(|f| f.g_zero)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    match &rep.extras {
        Extras::Heeb => {}
        Extras::Min {
            objective,
            gradient_max,
            d: dd,
            reason,
        } => {
            d.set_item("objective", objective)?;
            d.set_item("gradient_max", gradient_max)?;
            d.set_item("d", dd)?;
            d.set_item("reason", reason)?;
        }
        Extras::Ml {
            sigma_g,
            sigma_m,
            weights,
            outliers,
            bound,
            start_iterations,
        } => {
            d.set_item("sigma_g", sigma_g)?;
            d.set_item("sigma_m", sigma_m)?;
            d.set_item("weights", optional_errors(py, weights))?;
            d.set_item("outliers", outliers.clone())?;
            d.set_item("bound_rms_deg", bound.map(|b| b.rms_deg))?;
            d.set_item("bound_max_deg", bound.map(|b| b.max_deg))?;
            d.set_item("start_iterations", start_iterations)?;
        }
    }
    match cv {
        Some(Ok((ins, logo))) => {
            d.set_item("in_sample", spread_dict(py, &ins)?)?;
            d.set_item("logo", spread_dict(py, &logo)?)?;
        }
        Some(Err(e)) => d.set_item("crossval_error", e.to_string())?,
        None => {}
    }
    Ok(d)
}

fn check_set(sensor_set: u8, has_second: bool) -> PyResult<()> {
    if !(1..=2).contains(&sensor_set) || (sensor_set == 2 && !has_second) {
        return Err(argument_error(
            "sensor_set",
            format!("sensor_set {sensor_set}: the shots have no such sensor set"),
        ));
    }
    Ok(())
}

fn spread_dict<'py>(py: Python<'py>, s: &core::crossval::Spread) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("mean_deg", s.mean_deg)?;
    d.set_item("rms_deg", s.rms_deg)?;
    d.set_item("max_deg", s.max_deg)?;
    d.set_item("shot_deg", optional_errors(py, &s.shot_deg))?;
    Ok(d)
}

/// The residuals whose sum of squares is the min algorithm's error function E at the parameter
/// vector `params` (24: aG symmetric in y,z as 8, bG, aM, bM, d), each matrix taken at the size
/// the shots fix (`‖aG‖ = √3 / s_g`, `‖aM‖ = √3 / s_m`, s the readings' RMS spread about their
/// mean). For checking a minimum with another minimiser.
#[pyfunction]
#[pyo3(signature = (raw, groups, status, params, *, beta=3.0, gamma=0.05))]
fn min_residuals<'py>(
    py: Python<'py>,
    raw: PyReadonlyArray2<'py, f64>,
    groups: PyReadonlyArray1<'py, i64>,
    status: PyReadonlyArray1<'py, i8>,
    params: PyReadonlyArray1<'py, f64>,
    beta: f64,
    gamma: f64,
) -> PyResult<Bound<'py, PyAny>> {
    use levenberg_marquardt::LeastSquaresProblem;
    let shots = shots_from(&raw, &groups, &status, None)?;
    let p = params.as_array();
    if p.len() != core::min::PARAMS {
        return Err(argument_error(
            "params",
            format!(
                "params: expected {} values, got {}",
                core::min::PARAMS,
                p.len()
            ),
        ));
    }
    let pv = nalgebra::DVector::from_iterator(p.len(), p.iter().copied());
    let settings = MinSettings::default().with_beta(beta).with_gamma(gamma);
    let start = Coefficients {
        a_g: Matrix3::identity(),
        b_g: Vector3::zeros(),
        a_m: Matrix3::identity(),
        b_m: Vector3::zeros(),
        n_l: Vector3::zeros(),
    };
    let mut prob =
        core::min::MinProblem::new(&shots, 1, &settings, &start, 0.0).map_err(engine_error)?;
    prob.set_params(&pv);
    let r = prob
        .residuals()
        .map(|r| r.as_slice().to_vec())
        .unwrap_or_default();
    Ok(r.into_pyarray(py).into_any())
}

/// The min algorithm's parameter vector (see [`min_residuals`]) of `coefficients` (27) and `d`.
#[pyfunction]
fn min_params<'py>(
    py: Python<'py>,
    coefficients: PyReadonlyArray1<'py, f64>,
    d: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let c = coefficients_of_vec(&coefficients)?;
    Ok(core::min::params_of(&c, d)
        .as_slice()
        .to_vec()
        .into_pyarray(py)
        .into_any())
}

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
fn assign_groups<'py>(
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
fn group_runs(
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
fn shot_flags<'py>(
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
    let flags: Vec<_> = shots.iter().map(Shot::flags).collect();
    Ok((
        flags
            .iter()
            .map(|f| f.saturated)
            .collect::<Vec<_>>()
            .into_pyarray(py)
            .into_any(),
        flags
            .iter()
            .map(|f| f.g_zero)
            .collect::<Vec<_>>()
            .into_pyarray(py)
            .into_any(),
    ))
}

/// Azimuth, clino and roll in degrees, shape (n, 3), from G and M in the device frame, shape
/// (n, 6) (`calibration.md` §4.5). Raw readings give the uncalibrated angles.
#[pyfunction]
fn angles<'py>(py: Python<'py>, gm: PyReadonlyArray2<'py, f64>) -> PyResult<Bound<'py, PyAny>> {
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
fn encode_block_py<'py>(
    py: Python<'py>,
    coefficients: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyBytes>> {
    let c = coefficients_of_vec(&coefficients)?;
    Ok(PyBytes::new(py, &c.to_block()))
}

/// Decodes a block of 52 (or 104) bytes into the coefficients of each sensor set, each a
/// vector of 27 (aG bG aM bM nL).
#[pyfunction]
fn decode_block<'py>(py: Python<'py>, block: &[u8]) -> PyResult<Vec<Bound<'py, PyAny>>> {
    let sets = Coefficients::from_blocks(block).map_err(engine_error)?;
    Ok(sets.iter().map(|c| coefficients_vec(py, c)).collect())
}

/// Calibrated G and M, shape (n, 6), of raw readings, shape (n, 6), under `coefficients` (27).
#[pyfunction]
fn apply<'py>(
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

/// Coefficients from a flat vector of 27: aG (9, row-major), bG, aM (9), bM, nL.
fn coefficients_of_vec(v: &PyReadonlyArray1<'_, f64>) -> PyResult<Coefficients> {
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

/// The coverage grid: ring sizes (61, from the north pole down) and every cell's unit vector,
/// shape (4586, 3), in (north, east, up) (`calibration.md` §5.4).
#[pyfunction]
fn coverage_grid<'py>(py: Python<'py>) -> (Vec<usize>, Bound<'py, PyAny>) {
    let g = core::coverage::Grid::new();
    let cells = Array2::from_shape_fn((g.len(), 3), |(i, k)| g.cells[i][k]);
    (g.sizes, cells.into_pyarray(py).into_any())
}

/// Coverage percentage and cell values (1 uncovered ... 0 covered) of shots: `kind` "raw",
/// "calibrated" (needs `coefficients`), "g", "m" or "roll" (`calibration.md` §5.4).
#[pyfunction]
#[pyo3(signature = (raw, groups, status, kind, coefficients=None))]
fn coverage<'py>(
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

fn stats_dict<'py>(
    py: Python<'py>,
    s: &core::validate::ErrorStats,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("mean_deg", s.mean_deg)?;
    d.set_item("stddev_deg", s.stddev_deg)?;
    d.set_item("max_deg", s.max_deg)?;
    d.set_item("values_deg", s.values_deg.clone().into_pyarray(py))?;
    Ok(d)
}

/// The arrays of one shot set: raw readings (n, 6), groups and status.
type ShotArrays<'py> = (
    PyReadonlyArray2<'py, f64>,
    PyReadonlyArray1<'py, i64>,
    PyReadonlyArray1<'py, i8>,
);

/// Validation of calibration A (coefficients `ca`, fitted on shots `a`, each shot set a tuple
/// `(raw, groups, status)`) against B: `b_on_a`, `a_on_b` and `difference`, each with
/// `mean_deg stddev_deg max_deg values_deg`.
#[pyfunction]
fn validate<'py>(
    py: Python<'py>,
    a: ShotArrays<'py>,
    ca: PyReadonlyArray1<'py, f64>,
    b: ShotArrays<'py>,
    cb: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let sa = shots_from(&a.0, &a.1, &a.2, None)?;
    let sb = shots_from(&b.0, &b.1, &b.2, None)?;
    let v = core::validate::validate(
        &sa,
        &coefficients_of_vec(&ca)?,
        &sb,
        &coefficients_of_vec(&cb)?,
    )
    .map_err(engine_error)?;
    let d = PyDict::new(py);
    d.set_item("b_on_a", stats_dict(py, &v.b_on_a)?)?;
    d.set_item("a_on_b", stats_dict(py, &v.a_on_b)?)?;
    d.set_item("difference", stats_dict(py, &v.difference)?)?;
    Ok(d)
}

/// Angle, degrees, between the two sensor sets' calibrated directions per shot (NaN where a
/// shot is not usable).
#[pyfunction]
fn sensor_difference<'py>(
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

/// Calibrated |G|, |M| and G-M angle (degrees) of every shot: a dict of three arrays.
#[pyfunction]
fn diagnostics<'py>(
    py: Python<'py>,
    raw: PyReadonlyArray2<'py, f64>,
    coefficients: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyDict>> {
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
    let d = PyDict::new(py);
    d.set_item("g_norm", dg.g_norm.into_pyarray(py))?;
    d.set_item("m_norm", dg.m_norm.into_pyarray(py))?;
    d.set_item("gm_angle_deg", dg.gm_angle_deg.into_pyarray(py))?;
    Ok(d)
}

/// Checks of survey shots (`calibration.md` §5.2, done right): a dict with `legs` and
/// `triangles`, lists of dicts.
#[pyfunction]
#[pyo3(signature = (from_, to, length, azimuth, clino, *, roll_spread_deg=0.5, back_deg=1.0))]
#[allow(clippy::too_many_arguments)]
fn check_survey<'py>(
    py: Python<'py>,
    from_: Vec<String>,
    to: Vec<String>,
    length: Vec<f64>,
    azimuth: Vec<f64>,
    clino: Vec<f64>,
    roll_spread_deg: f64,
    back_deg: f64,
) -> PyResult<Bound<'py, PyDict>> {
    use core::checks::{check, CheckSettings, SurveyShot};
    let n = from_.len();
    for (what, len) in [
        ("to", to.len()),
        ("length", length.len()),
        ("azimuth", azimuth.len()),
        ("clino", clino.len()),
    ] {
        if len != n {
            return Err(engine_error(core::Error::LengthMismatch {
                what,
                expected: n,
                found: len,
            }));
        }
    }
    let shots: Vec<SurveyShot> = (0..n)
        .map(|i| SurveyShot {
            from: from_[i].clone(),
            to: to[i].clone(),
            length: length[i],
            azimuth_deg: azimuth[i],
            clino_deg: clino[i],
            roll_deg: None,
        })
        .collect();
    let r = check(
        &shots,
        &CheckSettings {
            roll_spread_deg,
            back_deg,
        },
    );
    let legs = pyo3::types::PyList::empty(py);
    for l in &r.legs {
        let d = PyDict::new(py);
        d.set_item("from", &l.from)?;
        d.set_item("to", &l.to)?;
        d.set_item("shots", l.shots)?;
        d.set_item("length", l.length)?;
        d.set_item("spread_deg", l.spread_deg.clone())?;
        d.set_item("spread_rms_deg", l.spread_rms_deg)?;
        d.set_item("spread_max_deg", l.spread_max_deg)?;
        d.set_item("roll_flagged", l.roll_flagged)?;
        d.set_item("back_shots", l.back_shots)?;
        d.set_item("back_deg", l.back_deg)?;
        d.set_item("back_flagged", l.back_flagged)?;
        legs.append(d)?;
    }
    let tris = pyo3::types::PyList::empty(py);
    for t in &r.triangles {
        let d = PyDict::new(py);
        d.set_item("stations", t.stations.to_vec())?;
        d.set_item("closure", t.closure)?;
        d.set_item("loop_length", t.loop_length)?;
        d.set_item("percent", t.percent)?;
        d.set_item("closure_deg", t.closure_deg)?;
        d.set_item("flagged", t.flagged)?;
        tris.append(d)?;
    }
    let out = PyDict::new(py);
    out.set_item("legs", legs)?;
    out.set_item("triangles", tris)?;
    Ok(out)
}

/// Raw check shots judged under a calibration: per leg the forward shots' spread and the
/// forward/back angle, and over legs their RMS and the score calibrations are ranked by.
#[pyfunction]
fn raw_check<'py>(
    py: Python<'py>,
    raw: PyReadonlyArray2<'py, f64>,
    status: PyReadonlyArray1<'py, i8>,
    legs: Vec<String>,
    back: Vec<bool>,
    coefficients: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let n = raw.as_array().nrows();
    let groups = Array1::<i64>::zeros(n).into_pyarray(py);
    let shots = shots_from(&raw, &groups.readonly(), &status, None)?;
    if legs.len() != n || back.len() != n {
        return Err(engine_error(core::Error::LengthMismatch {
            what: "legs",
            expected: n,
            found: legs.len().min(back.len()),
        }));
    }
    let tags: Vec<(String, bool)> = legs.into_iter().zip(back).collect();
    let r = core::checks::raw_check(&shots, &tags, &coefficients_of_vec(&coefficients)?);
    let list = pyo3::types::PyList::empty(py);
    for l in &r.legs {
        let d = PyDict::new(py);
        d.set_item("leg", &l.leg)?;
        d.set_item("forward", l.forward)?;
        d.set_item("back", l.back)?;
        d.set_item("spread_rms_deg", l.spread_rms_deg)?;
        d.set_item("back_deg", l.back_deg)?;
        list.append(d)?;
    }
    let out = PyDict::new(py);
    out.set_item("legs", list)?;
    out.set_item("spread_rms_deg", r.spread_rms_deg)?;
    out.set_item("back_rms_deg", r.back_rms_deg)?;
    out.set_item("score_deg", r.score_deg)?;
    Ok(out)
}

/// Decodes 16-bit words as TopoDroid does (`calibration.md` §1.1): above 32768 is negative.
#[pyfunction]
fn decode_words<'py>(py: Python<'py>, words: PyReadonlyArray1<'py, u16>) -> Bound<'py, PyAny> {
    words
        .as_array()
        .iter()
        .map(|&w| i64::from(core::decode_word(w)))
        .collect::<Vec<_>>()
        .into_pyarray(py)
        .into_any()
}

/// The compiled engine of distoxcal.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("FV", core::FV)?;
    m.add("FM", core::FM)?;
    m.add("FN", core::FN)?;
    m.add("MIN_EPS", core::heeb::MIN_EPS)?;
    m.add("MIN_MAX_ITERATIONS", core::heeb::MIN_MAX_ITERATIONS)?;
    m.add("MIN_SHOTS", core::heeb::MIN_SHOTS)?;
    m.add_function(wrap_pyfunction!(fit, m)?)?;
    m.add_function(wrap_pyfunction!(min_residuals, m)?)?;
    m.add_function(wrap_pyfunction!(min_params, m)?)?;
    m.add_function(wrap_pyfunction!(coverage_grid, m)?)?;
    m.add_function(wrap_pyfunction!(coverage, m)?)?;
    m.add_function(wrap_pyfunction!(validate, m)?)?;
    m.add_function(wrap_pyfunction!(sensor_difference, m)?)?;
    m.add_function(wrap_pyfunction!(diagnostics, m)?)?;
    m.add_function(wrap_pyfunction!(check_survey, m)?)?;
    m.add_function(wrap_pyfunction!(raw_check, m)?)?;
    m.add_function(wrap_pyfunction!(assign_groups, m)?)?;
    m.add_function(wrap_pyfunction!(group_runs, m)?)?;
    m.add_function(wrap_pyfunction!(shot_flags, m)?)?;
    m.add_function(wrap_pyfunction!(angles, m)?)?;
    m.add_function(wrap_pyfunction!(encode_block_py, m)?)?;
    m.add_function(wrap_pyfunction!(decode_block, m)?)?;
    m.add_function(wrap_pyfunction!(apply, m)?)?;
    m.add_function(wrap_pyfunction!(decode_words, m)?)?;
    register_errors(m)?;
    Ok(())
}
