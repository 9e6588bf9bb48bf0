//! Heeb's algorithm on the real DistoX2 set `distox2-a`, linear and non-linear, both policies.

use criterion::{criterion_group, criterion_main, Criterion};
use distoxcal_core::grouping::{assign, Policy};
use distoxcal_core::{calibrate_heeb, HeebSettings, Reading, Shot};
use std::hint::black_box;

fn load() -> Vec<Shot> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/data/real/distox2-a.csv"
    );
    let text = std::fs::read_to_string(path).expect("tests/data/real/distox2-a.csv");
    text.lines()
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

fn bench(c: &mut Criterion) {
    let shots = load();
    for (name, policy) in [("four", Policy::Four), ("first16", Policy::First16)] {
        let groups = assign(&shots, policy).unwrap();
        let grouped: Vec<Shot> = shots
            .iter()
            .zip(&groups)
            .map(|(s, &g)| Shot { group: g, ..*s })
            .collect();
        for nonlinear in [false, true] {
            let settings = HeebSettings::default().with_nonlinear(nonlinear);
            let label = format!(
                "heeb/{}/{name}",
                if nonlinear { "nonlinear" } else { "linear" }
            );
            c.bench_function(&label, |b| {
                b.iter(|| calibrate_heeb(black_box(&grouped), 1, &settings).unwrap())
            });
        }
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
