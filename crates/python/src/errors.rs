//! The engine's errors as Python exceptions: one class per variant, all under `DistoxcalError`.
//!
//! This is the one place where the bindings make a Python exception: the engine's refusals
//! through [`engine_error`], bad arguments (shapes, names) through [`argument_error`]. Every class
//! carries `exit_code` and `http_status`, set once in [`register_errors`].

use distoxcal_core::Error;
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(
    distoxcal._core,
    DistoxcalError,
    PyException,
    "Root of every distoxcal error."
);
create_exception!(
    distoxcal._core,
    EngineError,
    DistoxcalError,
    "The engine refused its input."
);
create_exception!(
    distoxcal._core,
    ArgumentError,
    DistoxcalError,
    "An argument of an engine function has a bad shape or value; `what` names it."
);
create_exception!(
    distoxcal._core,
    DegenerateInputError,
    EngineError,
    "The shots are degenerate (for example G parallel to M): no finite calibration exists; `what` says which."
);
create_exception!(
    distoxcal._core,
    TooFewShotsError,
    EngineError,
    "Fewer usable shots than the algorithm needs."
);
create_exception!(
    distoxcal._core,
    TooFewGroupedError,
    EngineError,
    "Fewer shots with a positive group than needed."
);
create_exception!(
    distoxcal._core,
    NonFiniteReadingError,
    EngineError,
    "A raw reading is NaN or infinite."
);
create_exception!(
    distoxcal._core,
    BlockLengthError,
    EngineError,
    "A coefficient block of the wrong length."
);
create_exception!(
    distoxcal._core,
    LengthMismatchError,
    EngineError,
    "Arrays of one shot set differ in length."
);
create_exception!(
    distoxcal._core,
    TooFewToGroupError,
    EngineError,
    "Too few shots to assign groups."
);
create_exception!(
    distoxcal._core,
    SingularMatrixError,
    EngineError,
    "The shots do not cover enough directions."
);

/// A bad argument (a shape, a name, a length), naming the argument in `what`.
pub fn argument_error(what: &str, msg: impl Into<String>) -> PyErr {
    Python::attach(|py| {
        let err = ArgumentError::new_err(msg.into());
        // Setting an attribute on a fresh exception instance cannot fail.
        let _ = err.value(py).setattr("what", what);
        err
    })
}

/// Converts an engine error to its Python exception, with the failing values as attributes.
pub fn engine_error(e: Error) -> PyErr {
    let msg = e.to_string();
    Python::attach(|py| {
        let (err, attrs): (PyErr, Vec<(&str, Py<PyAny>)>) = match &e {
            Error::TooFewShots { found, needed } => (
                TooFewShotsError::new_err(msg),
                vec![
                    (
                        "found",
                        found.into_pyobject(py).unwrap().into_any().unbind(),
                    ),
                    (
                        "needed",
                        needed.into_pyobject(py).unwrap().into_any().unbind(),
                    ),
                ],
            ),
            Error::TooFewGrouped { found, needed } => (
                TooFewGroupedError::new_err(msg),
                vec![
                    (
                        "found",
                        found.into_pyobject(py).unwrap().into_any().unbind(),
                    ),
                    (
                        "needed",
                        needed.into_pyobject(py).unwrap().into_any().unbind(),
                    ),
                ],
            ),
            Error::TooFewToGroup { found, needed } => (
                TooFewToGroupError::new_err(msg),
                vec![
                    (
                        "found",
                        found.into_pyobject(py).unwrap().into_any().unbind(),
                    ),
                    (
                        "needed",
                        needed.into_pyobject(py).unwrap().into_any().unbind(),
                    ),
                ],
            ),
            Error::NonFiniteReading { index, value } => (
                NonFiniteReadingError::new_err(msg),
                vec![
                    (
                        "index",
                        index.into_pyobject(py).unwrap().into_any().unbind(),
                    ),
                    (
                        "value",
                        value.into_pyobject(py).unwrap().into_any().unbind(),
                    ),
                ],
            ),
            Error::BlockLength { len } => (
                BlockLengthError::new_err(msg),
                vec![("value", len.into_pyobject(py).unwrap().into_any().unbind())],
            ),
            Error::LengthMismatch {
                what,
                expected,
                found,
            } => (
                LengthMismatchError::new_err(msg),
                vec![
                    ("what", what.into_pyobject(py).unwrap().into_any().unbind()),
                    (
                        "expected",
                        expected.into_pyobject(py).unwrap().into_any().unbind(),
                    ),
                    (
                        "found",
                        found.into_pyobject(py).unwrap().into_any().unbind(),
                    ),
                ],
            ),
            Error::Singular { what } => (
                SingularMatrixError::new_err(msg),
                vec![("what", what.into_pyobject(py).unwrap().into_any().unbind())],
            ),
            Error::Degenerate { what } => (
                DegenerateInputError::new_err(msg),
                vec![("what", what.into_pyobject(py).unwrap().into_any().unbind())],
            ),
            _ => (EngineError::new_err(msg), vec![]),
        };
        let value = err.value(py);
        for (k, v) in attrs {
            // Setting an attribute on a fresh exception instance cannot fail.
            let _ = value.setattr(k, v);
        }
        err
    })
}

/// Adds the exception classes to the module, each with its `exit_code` and `http_status`.
///
/// The engine refusing its input exits 1 and answers 422; a bad argument exits 2 and answers 400.
/// Subclasses inherit these unless they set their own.
pub fn register_errors(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    for (t, exit, http) in [
        (py.get_type::<DistoxcalError>(), 1, 422),
        (py.get_type::<ArgumentError>(), 2, 400),
    ] {
        t.setattr("exit_code", exit)?;
        t.setattr("http_status", http)?;
    }
    m.add("ArgumentError", py.get_type::<ArgumentError>())?;
    m.add(
        "DegenerateInputError",
        py.get_type::<DegenerateInputError>(),
    )?;
    m.add("DistoxcalError", py.get_type::<DistoxcalError>())?;
    m.add("EngineError", py.get_type::<EngineError>())?;
    m.add("TooFewShotsError", py.get_type::<TooFewShotsError>())?;
    m.add("TooFewGroupedError", py.get_type::<TooFewGroupedError>())?;
    m.add(
        "NonFiniteReadingError",
        py.get_type::<NonFiniteReadingError>(),
    )?;
    m.add("BlockLengthError", py.get_type::<BlockLengthError>())?;
    m.add("LengthMismatchError", py.get_type::<LengthMismatchError>())?;
    m.add("TooFewToGroupError", py.get_type::<TooFewToGroupError>())?;
    m.add("SingularMatrixError", py.get_type::<SingularMatrixError>())?;
    Ok(())
}
