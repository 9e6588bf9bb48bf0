//! What the engine's tests and benchmarks share: the project's test data, read as shots.

use distoxcal_core::{Reading, Shot};
use std::path::{Path, PathBuf};

/// The project's `tests/data` folder.
pub fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data")
}

/// The shots of a plain CSV file: a header, then the raw `gx gy gz mx my mz` of each shot (and
/// of its second sensor set when the header has 13 columns), its group last.
pub fn load_csv(path: &Path) -> Vec<Shot> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.trim().parse().unwrap()).collect();
            let first = Reading::from_raw([v[0], v[1], v[2], v[3], v[4], v[5]]);
            let second = (header.len() == 13)
                .then(|| Reading::from_raw([v[6], v[7], v[8], v[9], v[10], v[11]]));
            Shot {
                first,
                second,
                group: *v.last().unwrap() as i32,
                ..Shot::default()
            }
        })
        .collect()
}
