//! Heeb's algorithm on the real DistoX2 set `distox2-a`, linear and non-linear, both policies.

use criterion::{criterion_group, criterion_main, Criterion};
use distoxcal_core::grouping::{assign, Policy};
use distoxcal_core::{calibrate_heeb, HeebSettings, Shot};
use std::hint::black_box;

#[path = "../tests/common/mod.rs"]
mod common;

fn bench(c: &mut Criterion) {
    let shots = common::load_csv(&common::data_dir().join("real/distox2-a.csv"));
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
