//! The maximum-likelihood fit on the synthetic sets, whose truth is known.

use common::data_dir;
use distoxcal_core::ml::{self, MlSettings};
use distoxcal_core::{
    calibrate_heeb, direction, unit_of, Coefficients, HeebSettings, Reading, Shot,
};
use nalgebra::Vector3;
use std::path::Path;

mod common;

fn rows(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.trim().parse().unwrap()).collect())
        .collect()
}

fn shots(name: &str) -> Vec<Shot> {
    common::load_csv(&data_dir().join(format!("synthetic/{name}/calib.csv")))
}

/// RMS angle, degrees, between calibrated and true laser directions over the noise-free test set.
fn test_error(name: &str, c: &Coefficients) -> f64 {
    let t = rows(&data_dir().join(format!("synthetic/{name}/test.csv")));
    let mut s = 0.0;
    for v in &t {
        let r = Reading::from_raw([v[0], v[1], v[2], v[3], v[4], v[5]]);
        let d = direction(&c.apply_g(&r.g_scaled()), &c.apply_m(&r.m_scaled()));
        let u: Vector3<f64> = unit_of(v[6].to_radians(), v[7].to_radians());
        s += d.angle(&u).powi(2);
    }
    (s / t.len() as f64).sqrt().to_degrees()
}

fn fit(name: &str, settings: &MlSettings) -> (ml::MlReport, f64, f64) {
    let s = shots(name);
    let h = calibrate_heeb(
        &s,
        1,
        &HeebSettings::default().with_nonlinear(settings.nonlinear),
    )
    .unwrap();
    let r = ml::calibrate(&s, 1, &h.coefficients, h.figures.dip_deg, settings).unwrap();
    let (eh, em) = (
        test_error(name, &h.coefficients),
        test_error(name, &r.coefficients),
    );
    eprintln!(
        "{name}: heeb {eh:.4} ml {em:.4} bound {:?} outliers {:?} sigma {:.1} {:.1} it {} {:?}",
        r.bound, r.outliers, r.sigma_g, r.sigma_m, r.iterations, r.termination
    );
    (r, eh, em)
}

#[test]
fn names_exactly_the_disturbed_shots() {
    let (r, eh, em) = fit("outliers", &MlSettings::default());
    assert_eq!(r.outliers, vec![2, 34]);
    assert!(em < eh, "ml {em} should beat heeb {eh} with outliers");
    assert!(r.termination.is_success());
    for i in [2, 34] {
        assert!(r.weights[i].unwrap() < 0.3);
    }
}

#[test]
fn names_none_on_clean_data() {
    for name in ["clean", "noisy", "nonlinear"] {
        let (r, _, _) = fit(
            name,
            &MlSettings::default().with_nonlinear(name == "nonlinear"),
        );
        assert!(r.outliers.is_empty(), "{name}: {:?}", r.outliers);
        assert!(r.termination.is_success());
    }
}

#[test]
fn clean_data_is_as_good_as_heeb_and_the_bound_is_plausible() {
    let (r, eh, em) = fit("clean", &MlSettings::default());
    assert!(em < 1.1 * eh, "ml {em} vs heeb {eh}");
    let b = r.bound.unwrap();
    assert!(b.rms_deg > 0.02 && b.rms_deg < 0.5 && b.max_deg >= b.rms_deg);
    let truth: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(data_dir().join("synthetic/clean/truth.json")).unwrap(),
    )
    .unwrap();
    assert!((r.dip_deg - truth["dip"].as_f64().unwrap()).abs() < 0.2);
}

#[test]
fn nonlinear_model_recovers_the_quadratic_term() {
    let (r, eh, em) = fit("nonlinear", &MlSettings::default().with_nonlinear(true));
    let truth: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(data_dir().join("synthetic/nonlinear/truth.json")).unwrap(),
    )
    .unwrap();
    let nl: Vec<f64> = truth["nL"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    for (k, want) in nl.iter().enumerate() {
        let got = r.coefficients.n_l[k];
        assert!((got - want).abs() < 0.01, "nL[{k}] {got} vs {want}");
    }
    assert!(em < 1.1 * eh);
}
