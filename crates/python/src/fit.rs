//! The fit (`_core.fit`) and the min algorithm's error function, for checking its minimum.

use distoxcal_core::fit::{Algorithm, Extras, FitSettings};
use distoxcal_core::min::MinSettings;
use distoxcal_core::ml::{Loss, MlSettings};
use distoxcal_core::{self as core, Coefficients, HeebSettings, Status};
use nalgebra::{Matrix3, Vector3};
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use std::hint::black_box;
use std::time::Instant;

use crate::convert::{
    check_set, coefficients_of_vec, coefficients_vec, flag_arrays, optional_errors, shots_from,
};
use crate::errors::{argument_error, engine_error};
use crate::records::{Fit, MinFit, MlFit, Spread};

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

/// Fits a calibration of sensor set `sensor_set` (1 or 2) with `algorithm` ("linear" and
/// "nonlinear" are Heeb's; "min" TopoDroid's error minimisation; "ml" and "ml-nonlinear" robust
/// maximum likelihood, the second with the quadratic G term).
///
/// Returns a [`Fit`]. With `crossval`, also the in-sample and leave-one-group-out figures, or,
/// when the cross-validation cannot run, `crossval_error`, the reason: a fit that computed is
/// never failed by its cross-validation. The GIL is released while the engine works.
#[pyfunction]
#[pyo3(signature = (raw, groups, status, *, algorithm="linear", eps=1e-6,
    max_iterations=200, beta=3.0, gamma=0.05, loss="soft_l1", f_scale=3.0, bound=true,
    outlier_threshold=25.0, crossval=false, raw2=None, sensor_set=1))]
#[allow(clippy::too_many_arguments)]
pub fn fit<'py>(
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
) -> PyResult<Fit> {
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
    let work = || {
        let rep = core::fit::fit(&shots, sensor_set, alg, &settings)?;
        let cv = crossval.then(|| {
            core::fit::cross_validate(&shots, sensor_set, alg, &settings, &rep.coefficients)
        });
        Ok::<_, core::Error>((rep, cv))
    };
    let (rep, cv) = py.detach(work).map_err(engine_error)?;
    let (min, ml) = match rep.extras {
        Extras::Heeb => (None, None),
        Extras::Min {
            objective,
            gradient_max,
            d,
            reason,
        } => {
            let m = MinFit {
                objective,
                gradient_max,
                d,
                reason,
            };
            (Some(Py::new(py, m)?), None)
        }
        Extras::Ml {
            sigma_g,
            sigma_m,
            weights,
            outliers,
            bound,
            start_iterations,
        } => {
            let m = MlFit {
                sigma_g,
                sigma_m,
                weights: optional_errors(py, &weights).unbind(),
                outliers,
                bound_rms_deg: bound.map(|b| b.rms_deg),
                bound_max_deg: bound.map(|b| b.max_deg),
                start_iterations,
            };
            (None, Some(Py::new(py, m)?))
        }
    };
    let (mut in_sample, mut logo, mut crossval_error) = (None, None, None);
    match cv {
        Some(Ok((ins, lo))) => {
            in_sample = Some(Py::new(py, spread(py, &ins))?);
            logo = Some(Py::new(py, spread(py, &lo))?);
        }
        Some(Err(e)) => crossval_error = Some(e.to_string()),
        None => {}
    }
    let (saturated, g_zero) = flag_arrays(py, &shots);
    let ungrouped = shots
        .iter()
        .filter(|s| s.group == 0 && s.status == Status::Normal)
        .count();
    let f = rep.figures;
    Ok(Fit {
        coefficients: coefficients_vec(py, &rep.coefficients).unbind(),
        block: PyBytes::new(py, &rep.coefficients.to_block()).unbind(),
        iterations: rep.iterations,
        converged: rep.termination.is_success(),
        message: rep.termination.text().to_owned(),
        eps: rep.heeb_settings.eps,
        max_iterations: rep.heeb_settings.max_iterations,
        delta_deg: f.delta_deg,
        delta_stddev_deg: f.delta_stddev_deg,
        max_error_deg: f.max_error_deg,
        delta_bh: f.delta_bh,
        dip_deg: f.dip_deg,
        roll_diff_deg: f.roll_diff_deg,
        roll_diff_topodroid_deg: f.roll_diff_topodroid_deg,
        shot_errors_deg: optional_errors(py, &f.shot_errors_deg).unbind(),
        saturated: saturated.unbind(),
        g_zero: g_zero.unbind(),
        min,
        ml,
        in_sample,
        logo,
        crossval_error,
        ungrouped,
    })
}

/// A spread of the engine's cross-validation as a result.
fn spread(py: Python<'_>, s: &core::crossval::Spread) -> Spread {
    Spread {
        mean_deg: s.mean_deg,
        rms_deg: s.rms_deg,
        max_deg: s.max_deg,
        shot_deg: optional_errors(py, &s.shot_deg).unbind(),
    }
}

/// The residuals whose sum of squares is the min algorithm's error function E at the parameter
/// vector `params` (24: aG symmetric in y,z as 8, bG, aM, bM, d), each matrix taken at the size
/// the shots fix (`‖aG‖ = √3 / s_g`, `‖aM‖ = √3 / s_m`, s the readings' RMS spread about their
/// mean). For checking a minimum with another minimiser.
#[pyfunction]
#[pyo3(signature = (raw, groups, status, params, *, beta=3.0, gamma=0.05))]
pub fn min_residuals<'py>(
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
pub fn min_params<'py>(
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

/// Times the engine alone, for the benchmark of the Python API against it
/// (`benches/api_vs_engine.py`): `calls` fits of the shots with `algorithm` and the default
/// settings, each timed on its own, with the GIL released; returns the seconds of each. The
/// shots are converted once, before the first.
#[pyfunction]
#[pyo3(signature = (raw, groups, status, *, algorithm="linear", calls=1000))]
pub fn time_engine<'py>(
    py: Python<'py>,
    raw: PyReadonlyArray2<'py, f64>,
    groups: PyReadonlyArray1<'py, i64>,
    status: PyReadonlyArray1<'py, i8>,
    algorithm: &str,
    calls: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let shots = shots_from(&raw, &groups, &status, None)?;
    let (alg, settings) = fit_options(algorithm, 1e-6, 200, 3.0, 0.05, "soft_l1", 3.0, true, 25.0)?;
    let times = py
        .detach(|| {
            (0..calls)
                .map(|_| {
                    let t = Instant::now();
                    let r = core::fit::fit(black_box(&shots), 1, alg, &settings);
                    let took = t.elapsed().as_secs_f64();
                    black_box(r).map(|_| took)
                })
                .collect::<Result<Vec<f64>, _>>()
        })
        .map_err(engine_error)?;
    Ok(times.into_pyarray(py).into_any())
}
