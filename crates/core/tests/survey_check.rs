//! The survey check, linear in the legs, gives what the check before it gave (quadratic in the
//! legs, cubic in the stations), bit for bit: on the project's real check files and on random
//! networks of few stations, where pairs repeat, reverse, loop and close many triangles.

use std::collections::HashMap;

use distoxcal_core::checks::{check, CheckReport, CheckSettings, LegCheck, SurveyShot, Triangle};
use nalgebra::Vector3;

fn mean_dir(v: &[Vector3<f64>]) -> Vector3<f64> {
    v.iter()
        .map(|w| w.normalize())
        .sum::<Vector3<f64>>()
        .normalize()
}

/// The check as it was before it was made linear: quadratic in the legs and cubic in the
/// stations, the reference the new one must equal bit for bit.
fn check_before(shots: &[SurveyShot], settings: &CheckSettings) -> CheckReport {
    let mut order: Vec<(String, String)> = Vec::new();
    let mut by_leg: HashMap<(String, String), Vec<Vector3<f64>>> = HashMap::new();
    for s in shots.iter().filter(|s| s.length > 0.0) {
        let key = (s.from.clone(), s.to.clone());
        if !by_leg.contains_key(&key) {
            order.push(key.clone());
        }
        by_leg.entry(key).or_default().push(s.vector());
    }
    let mut legs: Vec<LegCheck> = Vec::new();
    let mut seen: Vec<(String, String)> = Vec::new();
    for k in &order {
        let rev = (k.1.clone(), k.0.clone());
        if seen.contains(&rev) {
            continue;
        }
        seen.push(k.clone());
        let fwd = &by_leg[k];
        let back = if rev != *k { by_leg.get(&rev) } else { None };
        let mut spread: Vec<f64> = Vec::new();
        for set in std::iter::once(fwd).chain(back) {
            let m = mean_dir(set);
            spread.extend(set.iter().map(|w| w.angle(&m).to_degrees()));
        }
        let rms = (spread.iter().map(|a| a * a).sum::<f64>() / spread.len() as f64).sqrt();
        let max = spread.iter().copied().fold(0.0, f64::max);
        let back_deg = back.map(|b| mean_dir(fwd).angle(&(-mean_dir(b))).to_degrees());
        let all = fwd.len() + back.map_or(0, Vec::len);
        legs.push(LegCheck {
            from: k.0.clone(),
            to: k.1.clone(),
            shots: fwd.len(),
            back_shots: back.map_or(0, Vec::len),
            length: fwd
                .iter()
                .chain(back.into_iter().flatten())
                .map(|w| w.norm())
                .sum::<f64>()
                / all as f64,
            spread_deg: spread,
            spread_rms_deg: rms,
            spread_max_deg: max,
            roll_flagged: max > settings.roll_spread_deg,
            back_deg,
            back_flagged: back_deg.is_some_and(|a| a > settings.back_deg),
        });
    }
    let mut edges: HashMap<(String, String), Vector3<f64>> = HashMap::new();
    for k in &order {
        let (a, b) = (k.0.clone(), k.1.clone());
        if a == b {
            continue;
        }
        let mut all: Vec<Vector3<f64>> = by_leg[k].clone();
        if let Some(back) = by_leg.get(&(b.clone(), a.clone())) {
            all.extend(back.iter().map(|w| -w));
        }
        let mean = all.iter().sum::<Vector3<f64>>() / all.len() as f64;
        edges.entry((a.clone(), b.clone())).or_insert(mean);
        edges.entry((b, a)).or_insert(-mean);
    }
    let mut stations: Vec<String> = Vec::new();
    for k in &order {
        for s in [&k.0, &k.1] {
            if !stations.contains(s) {
                stations.push(s.clone());
            }
        }
    }
    let mut triangles = Vec::new();
    for (x, sx) in stations.iter().enumerate() {
        for (y, sy) in stations.iter().enumerate().skip(x + 1) {
            let Some(a) = edges.get(&(sx.clone(), sy.clone())) else {
                continue;
            };
            for sz in stations.iter().skip(y + 1) {
                let (Some(b), Some(c)) = (
                    edges.get(&(sy.clone(), sz.clone())),
                    edges.get(&(sz.clone(), sx.clone())),
                ) else {
                    continue;
                };
                let closure = (a + b + c).norm();
                let lengths = [a.norm(), b.norm(), c.norm()];
                let loop_length: f64 = lengths.iter().sum();
                let deg =
                    (closure / lengths.iter().map(|l| l * l).sum::<f64>().sqrt()).to_degrees();
                triangles.push(Triangle {
                    stations: [sx.clone(), sy.clone(), sz.clone()],
                    closure,
                    loop_length,
                    percent: 100.0 * closure / loop_length,
                    closure_deg: deg,
                    flagged: deg > settings.back_deg,
                });
            }
        }
    }
    CheckReport { legs, triangles }
}

/// The shots of a checks CSV (`from,to,length,azimuth,clino,roll`).
fn read_csv(text: &str) -> Vec<SurveyShot> {
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<&str> = l.split(',').map(str::trim).collect();
            SurveyShot {
                from: v[0].into(),
                to: v[1].into(),
                length: v[2].parse().unwrap(),
                azimuth_deg: v[3].parse().unwrap(),
                clino_deg: v[4].parse().unwrap(),
                roll_deg: None,
            }
        })
        .collect()
}

#[test]
fn the_linear_check_equals_the_old_on_the_real_checks() {
    for text in [
        include_str!("../../../tests/data/checks/survey-good.csv"),
        include_str!("../../../tests/data/checks/survey-bad.csv"),
    ] {
        let shots = read_csv(text);
        let settings = CheckSettings::default();
        let (new, old) = (check(&shots, &settings), check_before(&shots, &settings));
        assert!(!old.legs.is_empty() && !old.triangles.is_empty());
        // Debug text compares NaN too, bit for bit as printed.
        assert_eq!(format!("{new:?}"), format!("{old:?}"));
    }
}

proptest::proptest! {
    #[test]
    fn the_linear_check_equals_the_old(
        legs in proptest::collection::vec(
            (0u8..9, 0u8..9, 0.0f64..30.0, 0.0f64..360.0, -90.0f64..90.0), 0..80),
        zero in proptest::collection::vec(proptest::bool::weighted(0.05), 80),
    ) {
        // Few stations, so pairs repeat, reverse, loop on one station and close triangles.
        let shots: Vec<SurveyShot> = legs
            .iter()
            .zip(&zero)
            .map(|(&(a, b, l, az, cl), &z)| SurveyShot {
                from: format!("S{a}"),
                to: format!("S{b}"),
                length: if z { 0.0 } else { l },
                azimuth_deg: az,
                clino_deg: cl,
                roll_deg: None,
            })
            .collect();
        let settings = CheckSettings { roll_spread_deg: 5.0, back_deg: 10.0 };
        let (new, old) = (check(&shots, &settings), check_before(&shots, &settings));
        proptest::prop_assert_eq!(format!("{:?}", new), format!("{:?}", old));
    }
}
