//! The engine's errors as Python exceptions: one class per variant, all under `DistoxcalError`.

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

/// Adds the exception classes to the module.
pub fn register_errors(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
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
