//! The binding's results: frozen Python classes, each declared once here.
//!
//! [`record!`] declares a class and its fields in one place: the struct, its read-only
//! attributes, `_asdict()` (the fields by name, for the Python API's JSON-ready dicts) and a
//! `__repr__` all follow from that one list. `_core.pyi` declares the same classes; stubtest
//! (`make lint`) checks that both name the same attributes, and `tests/test_core_records.py`
//! that every attribute's value has the type the stub gives it.

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

/// Declares a frozen result class with read-only attributes, `_asdict()` and `__repr__`. A
/// field whose name ends in `_` (`from_`) keeps that name as an attribute and drops it in
/// `_asdict()`.
macro_rules! record {
    ($(#[doc = $doc:literal])* $name:ident {
        $($(#[doc = $fdoc:literal])* $field:ident : $ty:ty),* $(,)?
    }) => {
        $(#[doc = $doc])*
        #[pyclass(frozen, get_all, module = "distoxcal._core")]
        pub struct $name {
            $($(#[doc = $fdoc])* pub $field: $ty,)*
        }

        #[pymethods]
        impl $name {
            /// The fields as a dict, by name.
            fn _asdict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                let d = PyDict::new(py);
                $(d.set_item(stringify!($field).trim_end_matches('_'), &self.$field)?;)*
                Ok(d)
            }

            fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
                Ok(format!(
                    "{}({})",
                    stringify!($name),
                    self._asdict(py)?.repr()?.to_str()?,
                ))
            }
        }
    };
}

record! {
    /// A fitted calibration (`_core.fit`): its coefficients as a vector of 27 (aG row-major, bG,
    /// aM, bM, nL) and its 52-byte block, how the fit ended, Heeb's settings as applied, its
    /// figures (`shot_errors_deg` NaN outside the fit), the shots' flags, what only its
    /// algorithm reports (`min`, `ml`), and the cross-validation when asked for (`in_sample` and
    /// `logo`, or `crossval_error`, why it could not run), and how many normal shots have no
    /// group (group 0, left out of the fit).
    Fit {
        coefficients: Py<PyAny>,
        block: Py<PyBytes>,
        iterations: u32,
        converged: bool,
        message: String,
        eps: f64,
        max_iterations: u32,
        delta_deg: Option<f64>,
        delta_stddev_deg: Option<f64>,
        max_error_deg: f64,
        delta_bh: f64,
        dip_deg: f64,
        roll_diff_deg: Option<f64>,
        roll_diff_topodroid_deg: Option<f64>,
        shot_errors_deg: Py<PyAny>,
        saturated: Py<PyAny>,
        g_zero: Py<PyAny>,
        min: Option<Py<MinFit>>,
        ml: Option<Py<MlFit>>,
        in_sample: Option<Py<Spread>>,
        logo: Option<Py<Spread>>,
        crossval_error: Option<String>,
        ungrouped: usize,
    }
}

record! {
    /// What the min algorithm adds: its error function and largest gradient component at the
    /// result, the fitted cosine `d` of the G–M angle, and the minimiser's words on how it ended.
    MinFit {
        objective: f64,
        gradient_max: f64,
        d: f64,
        reason: String,
    }
}

record! {
    /// What the maximum-likelihood fit adds: the noise of G and M (counts), each shot's robust
    /// weight (NaN outside the fit), the outliers (shot indices), the Cramér-Rao bound (None when
    /// not computed) and the iterations of its Heeb start.
    MlFit {
        sigma_g: f64,
        sigma_m: f64,
        weights: Py<PyAny>,
        outliers: Vec<usize>,
        bound_rms_deg: Option<f64>,
        bound_max_deg: Option<f64>,
        start_iterations: u32,
    }
}

record! {
    /// A spread of direction errors, degrees: mean, RMS, largest, and per shot (NaN where none).
    Spread {
        mean_deg: f64,
        rms_deg: f64,
        max_deg: f64,
        shot_deg: Py<PyAny>,
    }
}

record! {
    /// Statistics of angles, degrees: mean, population standard deviation, largest, the values.
    ErrorStats {
        mean_deg: f64,
        stddev_deg: f64,
        max_deg: f64,
        values_deg: Py<PyAny>,
    }
}

record! {
    /// Calibration A against B (`_core.validate`): B's shots under A, A's under B, and the
    /// angle between the two calibrations' directions of the same shots.
    Validation {
        b_on_a: Py<ErrorStats>,
        a_on_b: Py<ErrorStats>,
        difference: Py<ErrorStats>,
    }
}

record! {
    /// Calibrated |G|, |M| and G–M angle (degrees) of every shot.
    Diagnostics {
        g_norm: Py<PyAny>,
        m_norm: Py<PyAny>,
        gm_angle_deg: Py<PyAny>,
    }
}

record! {
    /// The checks of one survey leg: its stations, forward and back shots, mean length (m), each
    /// shot's angle to its kind's mean direction with their RMS and largest, the angle between
    /// forward and reversed back, and the flags.
    LegCheck {
        from_: String,
        to: String,
        shots: usize,
        length: f64,
        spread_deg: Vec<f64>,
        spread_rms_deg: f64,
        spread_max_deg: f64,
        roll_flagged: bool,
        back_shots: usize,
        back_deg: Option<f64>,
        back_flagged: bool,
    }
}

record! {
    /// A triangle of legs: its stations, misclosure (m), loop length (m), misclosure in percent
    /// of it, the angular error per leg that would explain it, and whether that is flagged.
    Triangle {
        stations: Vec<String>,
        closure: f64,
        loop_length: f64,
        percent: f64,
        closure_deg: f64,
        flagged: bool,
    }
}

record! {
    /// The checks of survey shots (`_core.check_survey`): legs and triangles.
    SurveyCheck {
        legs: Vec<Py<LegCheck>>,
        triangles: Vec<Py<Triangle>>,
    }
}

record! {
    /// One leg of raw check shots under a calibration: forward and back shots, the forward
    /// shots' RMS spread and the forward/back angle (degrees).
    RawLeg {
        leg: String,
        forward: usize,
        back: usize,
        spread_rms_deg: f64,
        back_deg: Option<f64>,
    }
}

record! {
    /// Raw check shots under a calibration (`_core.raw_check`): each leg, the RMS over legs of
    /// the spreads and of the forward/back angles, and the score calibrations are ranked by.
    RawCheck {
        legs: Vec<Py<RawLeg>>,
        spread_rms_deg: f64,
        back_rms_deg: Option<f64>,
        score_deg: f64,
    }
}

/// Adds every result class to the module.
pub fn register_records(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Fit>()?;
    m.add_class::<MinFit>()?;
    m.add_class::<MlFit>()?;
    m.add_class::<Spread>()?;
    m.add_class::<ErrorStats>()?;
    m.add_class::<Validation>()?;
    m.add_class::<Diagnostics>()?;
    m.add_class::<LegCheck>()?;
    m.add_class::<Triangle>()?;
    m.add_class::<SurveyCheck>()?;
    m.add_class::<RawLeg>()?;
    m.add_class::<RawCheck>()?;
    Ok(())
}
