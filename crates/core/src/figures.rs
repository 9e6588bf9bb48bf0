//! The figures of any calibration on its shots, as Heeb's post-processing defines them
//! (`calibration.md` §3.1.5–§3.1.7): per-shot chord errors against each group's ideal direction,
//! their mean, standard deviation and maximum, Heeb's delta, the dip and the roll difference.
//!
//! Heeb's algorithm computes these as it finishes; the other algorithms (min, maximum
//! likelihood) are judged by the same definitions through [`evaluate`], so every algorithm's
//! figures compare.

use nalgebra::Vector3;

use crate::angles::direction;
use crate::coeff::Coefficients;
use crate::error::Error;
use crate::geometry::{opt, roll_difference, turn};
use crate::grouping::runs;
use crate::shot::Shot;

/// The figures of a calibration on its shots. Angles in degrees.
#[derive(Debug, Clone, PartialEq)]
pub struct Figures {
    /// Mean per-shot error over groups of two or more shots.
    pub delta_deg: Option<f64>,
    /// Population standard deviation of those errors.
    pub delta_stddev_deg: Option<f64>,
    /// Largest per-shot error over all fitted shots.
    pub max_error_deg: f64,
    /// Heeb's delta: 100 × the RMS distance of the calibrated vectors to one Heeb pass's targets.
    pub delta_bh: f64,
    /// The dip the errors were measured with.
    pub dip_deg: f64,
    /// Roll difference, wrap fixed.
    pub roll_diff_deg: Option<f64>,
    /// Roll difference as TopoDroid computes it.
    pub roll_diff_topodroid_deg: Option<f64>,
    /// Per-shot error in shot order; `None` for shots not in the fit.
    pub shot_errors_deg: Vec<Option<f64>>,
}

/// Refuses a calibration with a non-finite coefficient or figure: such a result is never a
/// calibration (it would be written as zeros), whatever its termination says.
pub fn refuse_non_finite(c: &Coefficients, f: &Figures) -> Result<(), Error> {
    let figures = [
        Some(f.max_error_deg),
        Some(f.delta_bh),
        Some(f.dip_deg),
        f.delta_deg,
        f.delta_stddev_deg,
    ];
    let errors = f.shot_errors_deg.iter().copied();
    if !c.is_finite()
        || !figures
            .into_iter()
            .chain(errors)
            .flatten()
            .all(f64::is_finite)
    {
        return Err(Error::Degenerate {
            what: "the fit came out non-finite: the shots do not determine a calibration",
        });
    }
    Ok(())
}

fn pair(s: f64, c: f64) -> (f64, f64) {
    let r = (s * s + c * c).sqrt();
    (s / r, c / r)
}

/// Evaluates `c` on sensor set `set` of `shots`. With `dip_deg` the ideal pairs use that dip
/// (the maximum-likelihood fit's own); without, the dip is the one a Heeb pass finds.
pub fn evaluate(
    shots: &[Shot],
    set: u8,
    c: &Coefficients,
    dip_deg: Option<f64>,
) -> Result<Figures, Error> {
    let groups: Vec<i32> = shots.iter().map(|s| s.group).collect();
    let runs = runs(&groups, |i| shots[i].in_fit());
    let mut big_g = Vec::new();
    let mut big_m = Vec::new();
    let mut index = Vec::new();
    let mut ends = Vec::new();
    for run in &runs {
        for &i in run {
            let r = shots[i].reading(set).ok_or(Error::LengthMismatch {
                what: "second sensor set",
                expected: shots.len(),
                found: i,
            })?;
            big_g.push(c.apply_g(&r.g_scaled()));
            big_m.push(c.apply_m(&r.m_scaled()));
            index.push(i);
        }
        ends.push(big_g.len());
    }
    if big_g.is_empty() {
        return Err(Error::TooFewGrouped {
            found: 0,
            needed: 1,
        });
    }
    // Start angle from the calibrated vectors, then one Heeb pass for the targets and the dip.
    let (mut sa, mut ca) = (0.0, 0.0);
    for (g, m) in big_g.iter().zip(&big_m) {
        let (gu, mu) = (g.normalize(), m.normalize());
        sa += gu.cross(&mu).norm();
        ca += gu.dot(&mu);
    }
    let (s0, c0) = pair(sa, ca);
    let ideal =
        |start: usize, end: usize, s: f64, co: f64| -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
            let (gf, mf) = (big_g[start], big_m[start]);
            let (mut gs, mut ms) = (gf, mf);
            for i in start + 1..end {
                let (tg, tm) = turn(&big_g[i], &big_m[i], &gf, &mf);
                gs += tg;
                ms += tm;
            }
            let (gi, mi) = opt(&gs, &ms, s, co);
            (gi, mi, ms)
        };
    let (mut sa, mut ca, mut residual) = (0.0, 0.0, 0.0);
    let mut start = 0;
    for &end in &ends {
        let (gi, mi, ms) = ideal(start, end, s0, c0);
        sa += ms.cross(&gi).norm();
        ca += ms.dot(&gi);
        for i in start..end {
            let (x, y) = turn(&gi, &mi, &big_g[i], &big_m[i]);
            residual += (x - big_g[i]).norm_squared() + (y - big_m[i]).norm_squared();
        }
        start = end;
    }
    let (s, co) = match dip_deg {
        Some(d) => {
            let t = (90.0 - d).to_radians();
            (t.sin(), t.cos())
        }
        None => pair(sa, ca),
    };
    let mut shot_errors_deg = vec![None; shots.len()];
    let (mut sum, mut sum2, mut cnt, mut max) = (0.0, 0.0, 0usize, 0.0f64);
    let mut start = 0;
    for &end in &ends {
        let (gi, mi, _) = ideal(start, end, s, co);
        let v0 = direction(&gi, &mi).into_inner();
        for i in start..end {
            let e = (v0 - direction(&big_g[i], &big_m[i]).into_inner()).norm();
            max = max.max(e);
            if end - start > 1 {
                sum += e;
                sum2 += e * e;
                cnt += 1;
            }
            shot_errors_deg[index[i]] = Some(e.to_degrees());
        }
        start = end;
    }
    let (delta_deg, delta_stddev_deg) = if cnt == 0 {
        (None, None)
    } else {
        let mean = sum / cnt as f64;
        (
            Some(mean.to_degrees()),
            Some(
                (sum2 / cnt as f64 - mean * mean)
                    .max(0.0)
                    .sqrt()
                    .to_degrees(),
            ),
        )
    };
    let (roll_diff_deg, roll_diff_topodroid_deg) = roll_difference(&ends, &big_g, &big_m);
    Ok(Figures {
        delta_deg,
        delta_stddev_deg,
        max_error_deg: max.to_degrees(),
        delta_bh: 100.0 * (residual / big_g.len() as f64).sqrt(),
        dip_deg: 90.0 - s.atan2(co).to_degrees(),
        roll_diff_deg,
        roll_diff_topodroid_deg,
        shot_errors_deg,
    })
}
