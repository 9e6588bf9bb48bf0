//! Checks of a calibration with survey shots and with raw check shots.

use distoxcal_core as core;
use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::convert::{coefficients_of_vec, shots_from};
use crate::errors::engine_error;
use crate::records::{LegCheck, RawCheck, RawLeg, SurveyCheck, Triangle};

/// Checks of survey shots (`calibration.md` §5.2, done right): a [`SurveyCheck`]. The GIL
/// is released while the engine works, which for a big survey takes a while.
#[pyfunction]
#[pyo3(signature = (from_, to, length, azimuth, clino, *, roll_spread_deg=0.5, back_deg=1.0))]
#[allow(clippy::too_many_arguments)]
pub fn check_survey<'py>(
    py: Python<'py>,
    from_: Vec<String>,
    to: Vec<String>,
    length: Vec<f64>,
    azimuth: Vec<f64>,
    clino: Vec<f64>,
    roll_spread_deg: f64,
    back_deg: f64,
) -> PyResult<SurveyCheck> {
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
    // Long for a big survey: other threads (the workbench's requests, its signal handlers) run
    // meanwhile.
    let settings = CheckSettings {
        roll_spread_deg,
        back_deg,
    };
    let r = py.detach(|| check(&shots, &settings));
    let legs = r
        .legs
        .into_iter()
        .map(|l| {
            Py::new(
                py,
                LegCheck {
                    from_: l.from,
                    to: l.to,
                    shots: l.shots,
                    length: l.length,
                    spread_deg: l.spread_deg,
                    spread_rms_deg: l.spread_rms_deg,
                    spread_max_deg: l.spread_max_deg,
                    roll_flagged: l.roll_flagged,
                    back_shots: l.back_shots,
                    back_deg: l.back_deg,
                    back_flagged: l.back_flagged,
                },
            )
        })
        .collect::<PyResult<_>>()?;
    let triangles = r
        .triangles
        .into_iter()
        .map(|t| {
            Py::new(
                py,
                Triangle {
                    stations: t.stations.to_vec(),
                    closure: t.closure,
                    loop_length: t.loop_length,
                    percent: t.percent,
                    closure_deg: t.closure_deg,
                    flagged: t.flagged,
                },
            )
        })
        .collect::<PyResult<_>>()?;
    Ok(SurveyCheck { legs, triangles })
}

/// Raw check shots judged under a calibration: per leg the forward shots' spread and the
/// forward/back angle, and over legs their RMS and the score calibrations are ranked by.
#[pyfunction]
pub fn raw_check<'py>(
    py: Python<'py>,
    raw: PyReadonlyArray2<'py, f64>,
    status: PyReadonlyArray1<'py, i8>,
    legs: Vec<String>,
    back: Vec<bool>,
    coefficients: PyReadonlyArray1<'py, f64>,
) -> PyResult<RawCheck> {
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
    let legs = r
        .legs
        .into_iter()
        .map(|l| {
            Py::new(
                py,
                RawLeg {
                    leg: l.leg,
                    forward: l.forward,
                    back: l.back,
                    spread_rms_deg: l.spread_rms_deg,
                    back_deg: l.back_deg,
                },
            )
        })
        .collect::<PyResult<_>>()?;
    Ok(RawCheck {
        legs,
        spread_rms_deg: r.spread_rms_deg,
        back_rms_deg: r.back_rms_deg,
        score_deg: r.score_deg,
    })
}
