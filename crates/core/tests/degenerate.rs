//! Degenerate input is refused where the fit is made, never returned as a result with NaN
//! coefficients (issue 13, defect 2); inputs in `tests/data/repro` (see its README).

mod common;

use distoxcal_core::fit::{fit, Algorithm, FitSettings};
use distoxcal_core::{Error, Shot};

fn load(name: &str) -> Vec<Shot> {
    common::load_csv(&common::data_dir().join("repro").join(name))
}

const ALL: [Algorithm; 5] = [
    Algorithm::Heeb { nonlinear: false },
    Algorithm::Heeb { nonlinear: true },
    Algorithm::Min,
    Algorithm::Ml { nonlinear: false },
    Algorithm::Ml { nonlinear: true },
];

#[test]
fn g_parallel_to_m_is_refused_by_every_algorithm() {
    let shots = load("g-equals-m.csv");
    for alg in ALL {
        match fit(&shots, 1, alg, &FitSettings::default()) {
            Err(Error::Degenerate { what }) => assert!(what.contains("parallel"), "{what}"),
            other => panic!("{alg:?}: expected a refusal, got {other:?}"),
        }
    }
}

#[test]
fn a_result_is_finite() {
    for name in ["distox1-c-first20.csv", "random-readings.csv"] {
        let shots = load(name);
        for alg in ALL {
            if let Ok(r) = fit(&shots, 1, alg, &FitSettings::default()) {
                assert!(r.coefficients.is_finite(), "{name} {alg:?}");
                assert!(r.figures.max_error_deg.is_finite(), "{name} {alg:?}");
            }
        }
    }
}
