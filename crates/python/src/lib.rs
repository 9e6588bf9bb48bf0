//! `distoxcal._core`: thin Python bindings of the distoxcal engine.
//!
//! Arrays come in as numpy arrays, are checked for shape and copied into the engine's types
//! ([`convert`]); results go back as numpy arrays and as the frozen classes of [`records`],
//! each declared once, which the Python package builds its objects from. Long work releases
//! the GIL.

use distoxcal_core as core;
use pyo3::prelude::*;

mod calibrated;
mod checks;
mod convert;
mod errors;
mod fit;
mod grouping;
mod quality;
mod records;

use errors::register_errors;
use records::register_records;

/// The compiled engine of distoxcal.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("FV", core::FV)?;
    m.add("FM", core::FM)?;
    m.add("FN", core::FN)?;
    m.add("MIN_EPS", core::heeb::MIN_EPS)?;
    m.add("MIN_MAX_ITERATIONS", core::heeb::MIN_MAX_ITERATIONS)?;
    m.add("MIN_SHOTS", core::MIN_SHOTS)?;
    m.add_function(wrap_pyfunction!(fit::fit, m)?)?;
    m.add_function(wrap_pyfunction!(fit::min_residuals, m)?)?;
    m.add_function(wrap_pyfunction!(fit::min_params, m)?)?;
    m.add_function(wrap_pyfunction!(fit::time_engine, m)?)?;
    m.add_function(wrap_pyfunction!(quality::coverage_grid, m)?)?;
    m.add_function(wrap_pyfunction!(quality::coverage, m)?)?;
    m.add_function(wrap_pyfunction!(quality::validate, m)?)?;
    m.add_function(wrap_pyfunction!(quality::sensor_difference, m)?)?;
    m.add_function(wrap_pyfunction!(quality::diagnostics, m)?)?;
    m.add_function(wrap_pyfunction!(checks::check_survey, m)?)?;
    m.add_function(wrap_pyfunction!(checks::raw_check, m)?)?;
    m.add_function(wrap_pyfunction!(grouping::assign_groups, m)?)?;
    m.add_function(wrap_pyfunction!(grouping::group_runs, m)?)?;
    m.add_function(wrap_pyfunction!(grouping::shot_flags, m)?)?;
    m.add_function(wrap_pyfunction!(calibrated::angles, m)?)?;
    m.add_function(wrap_pyfunction!(calibrated::encode_block_py, m)?)?;
    m.add_function(wrap_pyfunction!(calibrated::decode_block, m)?)?;
    m.add_function(wrap_pyfunction!(calibrated::apply, m)?)?;
    m.add_function(wrap_pyfunction!(calibrated::decode_words, m)?)?;
    register_errors(m)?;
    register_records(m)?;
    Ok(())
}
