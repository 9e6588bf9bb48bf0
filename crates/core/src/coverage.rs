//! Angular coverage of calibration shots (`calibration.md` §5.4): a grid of 4586 cells over the
//! sphere, each marked off by the shots' directions near it.
//!
//! Raw coverage uses each group's uncalibrated mean direction; calibrated coverage the same under
//! a calibration, non-linear term included (TopoDroid leaves it out); G and M coverage the raw
//! sensor vectors in the device frame, shot by shot; roll coverage which 30° roll sectors each
//! cell has seen.

use nalgebra::Vector3;
use std::f64::consts::{PI, TAU};

use crate::angles::{angles, unit_of};
use crate::coeff::Coefficients;
use crate::shot::Shot;

/// Clino step between rings, degrees.
pub const DELTA_Y: f64 = 3.0;
/// Number of clino rings, from +90° to −90°.
pub const RINGS: usize = 61;
/// Cells of the equator ring.
pub const AZIMUTH_BIT: usize = 120;

/// The grid: ring sizes and cell directions.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// Number of cells of each ring, from the north pole down.
    pub sizes: Vec<usize>,
    /// Unit vector of every cell, ring by ring.
    pub cells: Vec<Vector3<f64>>,
}

impl Grid {
    /// TopoDroid's grid: ring i at clino 90° − 3i with `⌊120·cos((30 − i)·π/60) + 0.5⌋` cells
    /// (one at each pole), cell j of a ring at azimuth `π + 2πj/size`.
    #[must_use]
    pub fn new() -> Self {
        let mut sizes = vec![0; RINGS];
        sizes[0] = 1;
        sizes[RINGS - 1] = 1;
        sizes[30] = AZIMUTH_BIT;
        for i in 1..30 {
            let t =
                (AZIMUTH_BIT as f64 * ((30 - i) as f64 * PI / 60.0).cos() + 0.5).floor() as usize;
            sizes[i] = t;
            sizes[RINGS - 1 - i] = t;
        }
        let mut cells = Vec::new();
        for (i, &t) in sizes.iter().enumerate() {
            let clino = (90.0 - DELTA_Y * i as f64).to_radians();
            for j in 0..t {
                cells.push(unit_of(PI + TAU * j as f64 / t as f64, clino));
            }
        }
        Self { sizes, cells }
    }

    /// Total number of cells (4586).
    #[must_use]
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// Whether the grid has no cells (never).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }
}

impl Default for Grid {
    fn default() -> Self {
        Self::new()
    }
}

/// A coverage evaluation: the percentage and every cell's value (1 uncovered … 0 covered).
#[derive(Debug, Clone, PartialEq)]
pub struct Coverage {
    /// `100·(1 − ΣV/T)`.
    pub percent: f64,
    /// Cell values, ring by ring as [`Grid::cells`].
    pub values: Vec<f64>,
}

fn percent(values: &[f64]) -> f64 {
    100.0 * (1.0 - values.iter().sum::<f64>() / values.len() as f64)
}

/// Marks the cells near `dir` with multiplicity `cnt`: `V −= k⁴` (or `k⁴·cnt/4` for fewer than
/// four shots) where `k` is the cosine to the cell, clamped at 0.
fn mark(grid: &Grid, values: &mut [f64], dir: &Vector3<f64>, cnt: usize) {
    let w = if cnt >= 4 { 1.0 } else { cnt as f64 / 4.0 };
    for (v, cell) in values.iter_mut().zip(&grid.cells) {
        let k = dir.dot(cell);
        if k > 0.0 {
            *v = (*v - k.powi(4) * w).max(0.0);
        }
    }
}

/// Direction of each counted shot (normal status, group > 0 for the fit's groups; any group ≠ 0
/// with `any_group`), as (azimuth, clino) radians with its group.
fn directions(shots: &[Shot], dir: impl Fn(&Shot) -> (f64, f64)) -> Vec<(i32, f64, f64)> {
    shots
        .iter()
        .filter(|s| s.usable() && s.group != 0)
        .map(|s| {
            let (a, c) = dir(s);
            (s.group, a, c)
        })
        .collect()
}

/// Coverage by group means of the directions given (§5.4 steps 1–6): consecutive shots of one
/// group are averaged as angles (an azimuth more than 1.5π from the running mean is shifted by
/// 2π), and each mean marks the cells with the group's count.
fn by_groups(grid: &Grid, dirs: &[(i32, f64, f64)]) -> Coverage {
    let mut values = vec![1.0; grid.len()];
    let mut k = 0;
    while k < dirs.len() {
        let g = dirs[k].0;
        let (mut sa, mut sc, mut cnt) = (0.0, 0.0, 0usize);
        while k < dirs.len() && dirs[k].0 == g {
            let mut az = dirs[k].1;
            if cnt > 0 && (az - sa / cnt as f64).abs() > 1.5 * PI {
                az += if az > PI { -TAU } else { TAU };
            }
            sa += az;
            sc += dirs[k].2;
            cnt += 1;
            k += 1;
        }
        mark(
            grid,
            &mut values,
            &unit_of(sa / cnt as f64, sc / cnt as f64),
            cnt,
        );
    }
    Coverage {
        percent: percent(&values),
        values,
    }
}

/// Raw coverage: uncalibrated group directions.
#[must_use]
pub fn raw(grid: &Grid, shots: &[Shot]) -> Coverage {
    let dirs = directions(shots, |s| {
        let a = angles(&s.first.g, &s.first.m);
        (a.azimuth, a.clino)
    });
    by_groups(grid, &dirs)
}

/// Calibrated coverage: group directions under `c`, with its non-linear term.
#[must_use]
pub fn calibrated(grid: &Grid, shots: &[Shot], c: &Coefficients) -> Coverage {
    let dirs = directions(shots, |s| {
        let a = angles(
            &c.apply_g(&s.first.g_scaled()),
            &c.apply_m(&s.first.m_scaled()),
        );
        (a.azimuth, a.clino)
    });
    by_groups(grid, &dirs)
}

/// Which sensor vector [`sensor`] covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sensor {
    /// The accelerometer.
    G,
    /// The magnetometer.
    M,
}

/// G or M coverage: each shot's raw sensor vector in the device frame (azimuth atan2(x, y),
/// clino atan2(z, √(x² + y²))), shot by shot with weight k⁴/4.
#[must_use]
pub fn sensor(grid: &Grid, shots: &[Shot], which: Sensor) -> Coverage {
    let mut values = vec![1.0; grid.len()];
    for s in shots.iter().filter(|s| s.in_fit()) {
        let v = match which {
            Sensor::G => s.first.g_scaled(),
            Sensor::M => s.first.m_scaled(),
        };
        let az = v.x.atan2(v.y).rem_euclid(TAU);
        let cl = v.z.atan2(v.x.hypot(v.y));
        mark(grid, &mut values, &unit_of(az, cl), 1);
    }
    Coverage {
        percent: percent(&values),
        values,
    }
}

/// Roll sectors (of 30°) of a roll in degrees, as TopoDroid counts them.
#[must_use]
pub fn roll_sector(roll_deg: f64) -> usize {
    let s = (roll_deg / 15.0).floor() as i64;
    if s <= 0 || s >= 23 {
        0
    } else {
        ((s + 1) / 2) as usize
    }
}

fn bits(centre: usize, width: usize) -> u16 {
    let half = width / 2;
    let mut m = 0u16;
    for d in 0..width {
        m |= 1 << ((centre + 12 + d - half) % 12);
    }
    m
}

/// Roll coverage: every cell collects the 30° roll sectors of the shots whose raw direction is
/// near it (5 sectors centred on the shot's where the cosine exceeds 0.9, 3 above 0.8, 1 above
/// 0.5); a cell's value is the fraction of its 12 sectors unseen.
#[must_use]
pub fn roll(grid: &Grid, shots: &[Shot]) -> Coverage {
    let mut masks = vec![0u16; grid.len()];
    for s in shots.iter().filter(|s| s.usable() && s.group != 0) {
        let a = angles(&s.first.g, &s.first.m);
        let dir = unit_of(a.azimuth, a.clino);
        let sec = roll_sector(a.roll.to_degrees());
        for (m, cell) in masks.iter_mut().zip(&grid.cells) {
            let k = dir.dot(cell);
            if k > 0.9 {
                *m |= bits(sec, 5);
            } else if k > 0.8 {
                *m |= bits(sec, 3);
            } else if k > 0.5 {
                *m |= bits(sec, 1);
            }
        }
    }
    let values: Vec<f64> = masks
        .iter()
        .map(|m| f64::from(12 - m.count_ones()) / 12.0)
        .collect();
    Coverage {
        percent: percent(&values),
        values,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_sizes() {
        let g = Grid::new();
        assert_eq!(g.len(), 4586);
        assert_eq!(g.sizes.len(), 61);
        assert_eq!(
            &g.sizes[..12],
            &[1, 6, 13, 19, 25, 31, 37, 43, 49, 54, 60, 65]
        );
        assert_eq!(
            &g.sizes[26..35],
            &[117, 119, 119, 120, 120, 120, 119, 119, 117]
        );
    }

    #[test]
    fn roll_masks_wrap() {
        assert_eq!(bits(0, 5), 0b1100_0000_0111);
        assert_eq!(bits(11, 3), 0b1100_0000_0001);
        assert_eq!(roll_sector(10.0), 0);
        assert_eq!(roll_sector(20.0), 1);
        assert_eq!(roll_sector(350.0), 0);
        assert_eq!(roll_sector(330.0), 11);
    }

    #[test]
    fn nothing_covers_nothing() {
        let g = Grid::new();
        assert_eq!(raw(&g, &[]).percent, 0.0);
        assert_eq!(roll(&g, &[]).percent, 0.0);
    }
}
