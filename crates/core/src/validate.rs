//! Validation of two calibrations against each other (`calibration.md` §5.3): each one's
//! accuracy on the other's shots, and the direction difference of the two on all shots.

use nalgebra::Vector3;

use crate::angles::direction;
use crate::coeff::Coefficients;
use crate::error::Error;
use crate::geometry::turn;
use crate::grouping::runs;
use crate::shot::Shot;
use crate::shot::MIN_SHOTS;

/// Mean, population standard deviation and maximum of per-shot angles, degrees, with the angles.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorStats {
    /// Mean.
    pub mean_deg: f64,
    /// Population standard deviation.
    pub stddev_deg: f64,
    /// Maximum.
    pub max_deg: f64,
    /// The per-shot values, degrees.
    pub values_deg: Vec<f64>,
}

impl ErrorStats {
    fn of(values_rad: Vec<f64>) -> Self {
        let n = values_rad.len().max(1) as f64;
        let mean = values_rad.iter().sum::<f64>() / n;
        let var = (values_rad.iter().map(|e| e * e).sum::<f64>() / n - mean * mean).max(0.0);
        Self {
            mean_deg: mean.to_degrees(),
            stddev_deg: var.sqrt().to_degrees(),
            max_deg: values_rad.iter().copied().fold(0.0, f64::max).to_degrees(),
            values_deg: values_rad.iter().map(|e| e.to_degrees()).collect(),
        }
    }
}

/// The result of validating calibration A against calibration B.
#[derive(Debug, Clone, PartialEq)]
pub struct Validation {
    /// B's coefficients on A's shots.
    pub b_on_a: ErrorStats,
    /// A's coefficients on B's shots.
    pub a_on_b: ErrorStats,
    /// The chord between A's and B's calibrated directions, over the shots of both.
    pub difference: ErrorStats,
}

fn usable(shots: &[Shot]) -> Result<Vec<&Shot>, Error> {
    let u: Vec<&Shot> = shots.iter().filter(|s| s.usable()).collect();
    if u.len() < MIN_SHOTS {
        return Err(Error::TooFewShots {
            found: u.len(),
            needed: MIN_SHOTS,
        });
    }
    Ok(u)
}

/// The accuracy of `c` on `shots` (§5.3): for each group of two or more shots, each member's
/// chord to the direction of the group's turned and summed G and M, without Heeb's dip constraint.
pub fn accuracy(shots: &[Shot], c: &Coefficients) -> Result<ErrorStats, Error> {
    usable(shots)?;
    let groups: Vec<i32> = shots.iter().map(|s| s.group).collect();
    let mut errs = Vec::new();
    for run in runs(&groups, |i| shots[i].in_fit())
        .into_iter()
        .filter(|r| r.len() >= 2)
    {
        let gm: Vec<(Vector3<f64>, Vector3<f64>)> = run
            .iter()
            .map(|&i| {
                (
                    c.apply_g(&shots[i].first.g_scaled()),
                    c.apply_m(&shots[i].first.m_scaled()),
                )
            })
            .collect();
        let (gf, mf) = gm[0];
        let (mut gs, mut ms) = (gf, mf);
        for (g, m) in &gm[1..] {
            let (tg, tm) = turn(g, m, &gf, &mf);
            gs += tg;
            ms += tm;
        }
        let v0 = direction(&gs, &ms).into_inner();
        errs.extend(
            gm.iter()
                .map(|(g, m)| (direction(g, m).into_inner() - v0).norm()),
        );
    }
    Ok(ErrorStats::of(errs))
}

/// Validates calibration `ca` (fitted on `a`) against `cb` (fitted on `b`).
pub fn validate(
    a: &[Shot],
    ca: &Coefficients,
    b: &[Shot],
    cb: &Coefficients,
) -> Result<Validation, Error> {
    let b_on_a = accuracy(a, cb)?;
    let a_on_b = accuracy(b, ca)?;
    let mut diff = Vec::new();
    for s in usable(a)?.into_iter().chain(usable(b)?) {
        let (g, m) = (s.first.g_scaled(), s.first.m_scaled());
        let da = direction(&ca.apply_g(&g), &ca.apply_m(&m)).into_inner();
        let db = direction(&cb.apply_g(&g), &cb.apply_m(&m)).into_inner();
        diff.push((da - db).norm());
    }
    Ok(Validation {
        b_on_a,
        a_on_b,
        difference: ErrorStats::of(diff),
    })
}

/// The angle, degrees, between the directions of the two sensor sets of each shot under their
/// own calibrations (`calibration.md` §4.5), for every usable shot with a second set; `None`
/// for the others.
#[must_use]
pub fn sensor_difference(shots: &[Shot], c1: &Coefficients, c2: &Coefficients) -> Vec<Option<f64>> {
    shots
        .iter()
        .map(|s| {
            let r2 = s.second.as_ref().filter(|_| s.usable())?;
            let d1 = direction(
                &c1.apply_g(&s.first.g_scaled()),
                &c1.apply_m(&s.first.m_scaled()),
            );
            let d2 = direction(&c2.apply_g(&r2.g_scaled()), &c2.apply_m(&r2.m_scaled()));
            Some(d1.angle(&d2).to_degrees())
        })
        .collect()
}

/// Per-shot diagnostics under a calibration: calibrated |G|, |M| and the G–M angle (degrees).
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostics {
    /// |G| of each shot (1 for a perfect calibration).
    pub g_norm: Vec<f64>,
    /// |M| of each shot.
    pub m_norm: Vec<f64>,
    /// Angle between G and M, degrees (90 + dip for a perfect calibration).
    pub gm_angle_deg: Vec<f64>,
}

/// Calibrated |G|, |M| and G–M angle of every shot under `c` (what mag_cal and BRIC check).
#[must_use]
pub fn diagnostics(shots: &[Shot], c: &Coefficients) -> Diagnostics {
    let mut d = Diagnostics {
        g_norm: Vec::new(),
        m_norm: Vec::new(),
        gm_angle_deg: Vec::new(),
    };
    for s in shots {
        let g = c.apply_g(&s.first.g_scaled());
        let m = c.apply_m(&s.first.m_scaled());
        d.g_norm.push(g.norm());
        d.m_norm.push(m.norm());
        d.gm_angle_deg.push(g.angle(&m).to_degrees());
    }
    d
}
