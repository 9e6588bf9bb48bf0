//! Degenerate input is refused where the fit is made, never returned as a result with NaN
//! coefficients (issue 13, defect 2); inputs in `tests/data/repro` (see its README).

use distoxcal_core::fit::{fit, Algorithm, FitSettings};
use distoxcal_core::{Error, Reading, Shot};
use std::path::Path;

fn load(name: &str) -> Vec<Shot> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/repro")
        .join(name);
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.trim().parse().unwrap()).collect();
            Shot {
                first: Reading::from_raw([v[0], v[1], v[2], v[3], v[4], v[5]]),
                group: v[6] as i32,
                ..Shot::default()
            }
        })
        .collect()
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
