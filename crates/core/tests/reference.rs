//! Heeb's algorithm against TopoDroid 6.5.0's own results on every reference data set
//! (`tests/data/reference`, copied from the project's shared data; see `tests/data/README.md`).
//! Tolerances are those a float64 implementation meets against TopoDroid's float32 code.

use common::{data_dir, load_csv};
use distoxcal_core::grouping::{assign, Policy};
use distoxcal_core::{calibrate_heeb, Coefficients, HeebSettings};
use serde_json::Value;
use std::path::{Path, PathBuf};

mod common;

fn vec3(v: &Value) -> [f64; 3] {
    let a = v.as_array().unwrap();
    [
        a[0].as_f64().unwrap(),
        a[1].as_f64().unwrap(),
        a[2].as_f64().unwrap(),
    ]
}

fn close(what: &str, got: f64, want: f64, tol: f64, file: &str) {
    assert!(
        (got - want).abs() <= tol,
        "{file}: {what}: got {got}, want {want} (tolerance {tol})"
    );
}

fn check(file: &Path) {
    let name = file.file_name().unwrap().to_string_lossy().to_string();
    let r: Value = serde_json::from_str(&std::fs::read_to_string(file).unwrap()).unwrap();
    let mut shots = load_csv(&data_dir().join(r["input"].as_str().unwrap()));
    let set = r.get("sensor_set").and_then(Value::as_u64).unwrap_or(1) as u8;
    match r["policy"].as_str().unwrap() {
        "file" => {}
        p => {
            let policy = if p == "four" {
                Policy::Four
            } else {
                Policy::First16
            };
            let groups = assign(&shots, policy).unwrap();
            let want: Vec<i32> = r["groups"]
                .as_array()
                .unwrap()
                .iter()
                .map(|g| g.as_i64().unwrap() as i32)
                .collect();
            assert_eq!(groups, want, "{name}: groups");
            for (s, g) in shots.iter_mut().zip(groups) {
                s.group = g;
            }
        }
    }
    let nonlinear = r["algorithm"] == "nonlinear";
    let settings = HeebSettings::default().with_nonlinear(nonlinear);
    let rep = calibrate_heeb(&shots, set, &settings).unwrap();
    let it = r["iterations"].as_i64().unwrap();
    assert!(
        (i64::from(rep.iterations) - it).abs() <= 1,
        "{name}: iterations {} vs {it}",
        rep.iterations
    );
    assert_eq!(
        rep.termination.is_success(),
        r["converged"].as_bool().unwrap(),
        "{name}: converged"
    );
    let c = &rep.coefficients;
    for (key, m) in [("aG", &c.a_g), ("aM", &c.a_m)] {
        for (k, row) in r[key].as_array().unwrap().iter().enumerate() {
            for (l, want) in vec3(row).iter().enumerate() {
                close(&format!("{key}[{k}][{l}]"), m[(k, l)], *want, 1e-4, &name);
            }
        }
    }
    for (key, v) in [("bG", &c.b_g), ("bM", &c.b_m), ("nL", &c.n_l)] {
        for (k, want) in vec3(&r[key]).iter().enumerate() {
            close(&format!("{key}[{k}]"), v[k], *want, 1e-4, &name);
        }
    }
    close(
        "delta_deg",
        rep.figures.delta_deg.unwrap(),
        r["delta_deg"].as_f64().unwrap(),
        1e-3,
        &name,
    );
    close(
        "stddev",
        rep.figures.delta_stddev_deg.unwrap(),
        r["delta_stddev_deg"].as_f64().unwrap(),
        1e-3,
        &name,
    );
    close(
        "max_error",
        rep.figures.max_error_deg,
        r["max_error_deg"].as_f64().unwrap(),
        1e-3,
        &name,
    );
    close(
        "delta_bh",
        rep.figures.delta_bh,
        r["delta_bh"].as_f64().unwrap(),
        1e-3,
        &name,
    );
    close(
        "dip",
        rep.figures.dip_deg,
        r["dip_deg"].as_f64().unwrap(),
        0.01,
        &name,
    );
    close(
        "roll_diff",
        rep.figures.roll_diff_deg.unwrap(),
        r["roll_diff_deg"].as_f64().unwrap(),
        0.01,
        &name,
    );
    close(
        "roll_diff_td",
        rep.figures.roll_diff_topodroid_deg.unwrap(),
        r["roll_diff_topodroid_deg"].as_f64().unwrap(),
        0.01,
        &name,
    );
    for (k, want) in r["shot_errors_deg"].as_array().unwrap().iter().enumerate() {
        close(
            &format!("shot {k} error"),
            rep.figures.shot_errors_deg[k].unwrap(),
            want.as_f64().unwrap(),
            1e-3,
            &name,
        );
    }
    let hex = r["coeff_hex"].as_str().unwrap();
    let want: Vec<u8> = (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
        .collect();
    let got = c.to_block();
    for w in 0..24 {
        let a = i32::from(i16::from_le_bytes([got[2 * w], got[2 * w + 1]]));
        let b = i32::from(i16::from_le_bytes([want[2 * w], want[2 * w + 1]]));
        assert!((a - b).abs() <= 1, "{name}: block word {w}: {a} vs {b}");
    }
    assert_eq!(&got[48..], &want[48..], "{name}: non-linear bytes");
    let back = Coefficients::from_block(&want).unwrap();
    assert!(
        (back.a_g - c.a_g).amax() < 2.0 / 16384.0,
        "{name}: decoded block"
    );
}

#[test]
fn every_reference_heeb_result() {
    let mut n = 0;
    let mut files: Vec<PathBuf> = std::fs::read_dir(data_dir().join("reference"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    for f in files {
        let s = f.to_string_lossy();
        if s.ends_with(".linear.json") || s.ends_with(".nonlinear.json") {
            check(&f);
            n += 1;
        }
    }
    assert_eq!(n, 30);
}

#[test]
fn logo_reproduces_the_honest_figures() {
    // beyond.md §2: Heeb linear with all 14 groups.
    for (name, ins, logo, mean, max) in [
        ("distox2-a", 0.478, 0.552, 0.483, 1.174),
        ("distox2-b", 0.515, 0.578, 0.517, 1.407),
    ] {
        let shots = load_csv(&data_dir().join(format!("real/{name}.csv")));
        let settings = HeebSettings::default();
        let full = calibrate_heeb(&shots, 1, &settings).unwrap();
        let s = distoxcal_core::crossval::in_sample(&shots, 1, &full.coefficients).unwrap();
        let l = distoxcal_core::crossval::leave_one_group_out(&shots, 1, |w| {
            calibrate_heeb(w, 1, &settings).map(|r| r.coefficients)
        })
        .unwrap();
        assert!(
            (s.rms_deg - ins).abs() < 0.002,
            "{name} in-sample {}",
            s.rms_deg
        );
        assert!(
            (l.rms_deg - logo).abs() < 0.002,
            "{name} logo {}",
            l.rms_deg
        );
        assert!(
            (l.mean_deg - mean).abs() < 0.002,
            "{name} logo mean {}",
            l.mean_deg
        );
        assert!(
            (l.max_deg - max).abs() < 0.002,
            "{name} logo max {}",
            l.max_deg
        );
    }
}

#[test]
fn figures_of_heeb_results_match_heeb_own() {
    for name in ["distox2-a", "distox2-b", "distox1-c"] {
        let shots = load_csv(&data_dir().join(format!("real/{name}.csv")));
        for nl in [false, true] {
            let r = calibrate_heeb(&shots, 1, &HeebSettings::default().with_nonlinear(nl)).unwrap();
            let f = distoxcal_core::figures::evaluate(&shots, 1, &r.coefficients, None).unwrap();
            // One more pass from converged coefficients: the same figures to rounding.
            close(
                "delta",
                f.delta_deg.unwrap(),
                r.figures.delta_deg.unwrap(),
                2e-3,
                name,
            );
            close("max", f.max_error_deg, r.figures.max_error_deg, 5e-3, name);
            close("dip", f.dip_deg, r.figures.dip_deg, 0.01, name);
            close(
                "roll",
                f.roll_diff_deg.unwrap(),
                r.figures.roll_diff_deg.unwrap(),
                1e-6,
                name,
            );
            if r.termination.is_success() {
                close("delta_bh", f.delta_bh, r.figures.delta_bh, 2e-3, name);
            }
        }
    }
}
