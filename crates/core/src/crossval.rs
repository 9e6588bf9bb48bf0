//! Leave-one-group-out cross-validation (`beyond.md` §2).
//!
//! For each group of two or more shots, the calibration is fitted on all other shots and the
//! held-out shots' calibrated laser directions are compared with their mean: each shot's angle
//! to it is its cross-validated error. One-shot groups are never held out and not scored. The
//! in-sample figure is the same spread under the fit of all shots.

use nalgebra::Vector3;

use crate::angles::direction;
use crate::coeff::Coefficients;
use crate::error::Error;
use crate::grouping::runs;
use crate::shot::{Shot, Status};

/// Mean, RMS and maximum of per-shot angles, degrees, with the angles themselves.
#[derive(Debug, Clone, PartialEq)]
pub struct Spread {
    /// Mean angle.
    pub mean_deg: f64,
    /// RMS angle.
    pub rms_deg: f64,
    /// Largest angle.
    pub max_deg: f64,
    /// Each scored shot's angle in shot order; `None` for shots not scored.
    pub shot_deg: Vec<Option<f64>>,
}

fn summarise(shot_deg: Vec<Option<f64>>) -> Spread {
    let v: Vec<f64> = shot_deg.iter().flatten().copied().collect();
    let n = v.len().max(1) as f64;
    Spread {
        mean_deg: v.iter().sum::<f64>() / n,
        rms_deg: (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
        max_deg: v.iter().copied().fold(0.0, f64::max),
        shot_deg,
    }
}

/// The groups that are scored: runs of two or more fitted shots.
fn scored_runs(shots: &[Shot]) -> Vec<Vec<usize>> {
    let groups: Vec<i32> = shots.iter().map(|s| s.group).collect();
    runs(&groups, |i| shots[i].in_fit())
        .into_iter()
        .filter(|r| r.len() >= 2)
        .collect()
}

/// Each member's angle, degrees, to the mean calibrated direction of `members` under `c`.
fn angles_to_mean(
    shots: &[Shot],
    set: u8,
    c: &Coefficients,
    members: &[usize],
) -> Result<Vec<f64>, Error> {
    let mut dirs = Vec::with_capacity(members.len());
    for &i in members {
        let r = shots[i].reading(set).ok_or(Error::LengthMismatch {
            what: "second sensor set",
            expected: shots.len(),
            found: i,
        })?;
        dirs.push(direction(
            &c.apply_g(&r.g_scaled()),
            &c.apply_m(&r.m_scaled()),
        ));
    }
    let mean: Vector3<f64> = dirs.iter().map(|d| d.into_inner()).sum();
    Ok(dirs.iter().map(|d| d.angle(&mean).to_degrees()).collect())
}

/// The in-sample spread of `c`: each scored shot's angle to its group's mean direction.
pub fn in_sample(shots: &[Shot], set: u8, c: &Coefficients) -> Result<Spread, Error> {
    let mut out = vec![None; shots.len()];
    for run in scored_runs(shots) {
        for (&i, a) in run.iter().zip(angles_to_mean(shots, set, c, &run)?) {
            out[i] = Some(a);
        }
    }
    Ok(summarise(out))
}

/// The leave-one-group-out spread of the calibration that `fit` computes from shots.
///
/// `fit` gets all shots with the held-out group's shots marked deleted.
pub fn leave_one_group_out(
    shots: &[Shot],
    set: u8,
    mut fit: impl FnMut(&[Shot]) -> Result<Coefficients, Error>,
) -> Result<Spread, Error> {
    let mut out = vec![None; shots.len()];
    let mut work = shots.to_vec();
    for run in scored_runs(shots) {
        for &i in &run {
            work[i].status = Status::Deleted;
        }
        let c = fit(&work)?;
        for &i in &run {
            work[i].status = shots[i].status;
        }
        for (&i, a) in run.iter().zip(angles_to_mean(shots, set, &c, &run)?) {
            out[i] = Some(a);
        }
    }
    Ok(summarise(out))
}
