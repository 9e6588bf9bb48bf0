//! Robust maximum-likelihood calibration (`beyond.md` §3).
//!
//! Unknowns: the calibration (held inverted, see [`model`]), the dip, for each group its laser
//! direction (azimuth, clino) and for each shot its roll; the roll of the first fitted shot is
//! held fixed, which removes the one gauge freedom (a common roll of the device frame). Residuals
//! are raw counts minus predicted counts, divided by each sensor's noise level, which is
//! estimated from the data (a median absolute deviation, so outliers do not inflate it). The
//! robust loss (scipy's vocabulary: `soft_l1`, `huber`, `cauchy`, or `linear`, with `f_scale` in
//! units of the noise level) is applied by iterative reweighting inside Levenberg-Marquardt.
//!
//! The solver is our own: the per-group and per-shot unknowns make the normal equations
//! block-sparse, and eliminating them (a Schur complement) leaves a 28-by-28 dense solve per
//! step. A general-purpose dense Levenberg-Marquardt on all ~110 unknowns costs about a hundred
//! times more per step, which the speed target (2 ms for 56 shots) does not allow.
//!
//! The final coefficients are turned into Heeb's gauge (aG symmetric in y, z) so that they
//! compare with Heeb's, and the Cramér-Rao bound ([`bound`]) of the calibration is propagated to
//! the laser direction over the sphere.

pub mod bound;
pub mod model;
mod settings;
mod solver;
mod unknowns;

use nalgebra::{Matrix3, Vector3};

use crate::angles::{angles, unit_of};
use crate::coeff::Coefficients;
use crate::error::Error;
use crate::grouping::runs;
use crate::shot::{Shot, FN};
use crate::termination::Termination;

pub use bound::Bound;
use model::Inverse;
pub use settings::{Loss, MlSettings};
use unknowns::{Data, Vars};

/// What the maximum-likelihood fit found.
#[derive(Debug, Clone, PartialEq)]
pub struct MlReport {
    /// The coefficients, in Heeb's gauge.
    pub coefficients: Coefficients,
    /// Magnetic dip, degrees.
    pub dip_deg: f64,
    /// Levenberg-Marquardt iterations, both stages.
    pub iterations: u32,
    /// How the fit ended.
    pub termination: Termination,
    /// Estimated noise of G and of M, raw counts.
    pub sigma_g: f64,
    /// See `sigma_g`.
    pub sigma_m: f64,
    /// Robust weight of each shot (the smallest of its six residuals'), in shot order; `None`
    /// for shots not in the fit.
    pub weights: Vec<Option<f64>>,
    /// Shots named outliers, 0-based in shot order.
    pub outliers: Vec<usize>,
    /// The Cramér-Rao bound of the calibration's direction error, when asked for.
    pub bound: Option<Bound>,
    /// Final robust cost.
    pub cost: f64,
}

fn data(shots: &[Shot], set: u8) -> Result<Data, Error> {
    let groups: Vec<i32> = shots.iter().map(|s| s.group).collect();
    let mut d = Data {
        g: Vec::new(),
        m: Vec::new(),
        runs: Vec::new(),
        index: Vec::new(),
    };
    for run in runs(&groups, |i| shots[i].in_fit()) {
        let start = d.g.len();
        for i in run {
            let r = shots[i].reading(set).ok_or(Error::LengthMismatch {
                what: "second sensor set",
                expected: shots.len(),
                found: i,
            })?;
            d.g.push(r.g_scaled());
            d.m.push(r.m_scaled());
            d.index.push(i);
        }
        d.runs.push((start, d.g.len()));
    }
    if d.g.len() < crate::shot::MIN_SHOTS {
        return Err(Error::TooFewGrouped {
            found: d.g.len(),
            needed: crate::shot::MIN_SHOTS,
        });
    }
    Ok(d)
}

/// Starting unknowns from a calibration: each shot's angles under it, each group's direction
/// the mean of its shots'.
fn start_vars(c: &Coefficients, dip: f64, d: &Data) -> Result<Vars, Error> {
    let inv = Inverse::from_coefficients(c, dip).ok_or(Error::Singular {
        what: "start calibration",
    })?;
    let mut v = Vars {
        c: inv,
        az: Vec::new(),
        cl: Vec::new(),
        roll: vec![0.0; d.g.len()],
    };
    for &(s, e) in &d.runs {
        let mut u = Vector3::zeros();
        for i in s..e {
            let a = angles(&c.apply_g(&d.g[i]), &c.apply_m(&d.m[i]));
            u += unit_of(a.azimuth, a.clino);
            v.roll[i] = a.roll;
        }
        v.az.push(u.y.atan2(u.x));
        v.cl.push((u.z / u.norm()).clamp(-1.0, 1.0).asin());
    }
    Ok(v)
}

/// Turns coefficients about the laser axis so that aG is symmetric in (y, z), Heeb's gauge.
#[must_use]
pub fn to_heeb_gauge(c: &Coefficients) -> Coefficients {
    let a = &c.a_g;
    let phi = (a[(1, 2)] - a[(2, 1)]).atan2(a[(1, 1)] + a[(2, 2)]);
    let (s, co) = phi.sin_cos();
    let q = Matrix3::new(1.0, 0.0, 0.0, 0.0, co, -s, 0.0, s, co);
    let mut out = Coefficients {
        a_g: q * c.a_g,
        b_g: q * c.b_g,
        a_m: q * c.a_m,
        b_m: q * c.b_m,
        n_l: c.n_l,
    };
    let yz = 0.5 * (out.a_g[(1, 2)] + out.a_g[(2, 1)]);
    out.a_g[(1, 2)] = yz;
    out.a_g[(2, 1)] = yz;
    out
}

/// Rounds non-linear terms to what the device stores (`calibration.md` §4.2).
fn quantised_nl(n: &Vector3<f64>) -> Vector3<f64> {
    n.map(|v| (v * FN).round().clamp(-127.0, 127.0) / FN)
}

/// Runs the maximum-likelihood fit on sensor set `set` of `shots`, from the calibration `start`
/// (Heeb's, normally) and its dip in degrees.
pub fn calibrate(
    shots: &[Shot],
    set: u8,
    start: &Coefficients,
    start_dip_deg: f64,
    settings: &MlSettings,
) -> Result<MlReport, Error> {
    let d = data(shots, set)?;
    let c0 = start.unit_scaled(&d.g, &d.m);
    let mut vars = start_vars(&c0, start_dip_deg.to_radians(), &d)?;
    if !settings.nonlinear {
        vars.c.n = Vector3::zeros();
    }
    let mut sol = solver::Solver::new(&d, settings);
    sol.estimate_noise(&vars);
    let first = sol.minimise(&mut vars);
    sol.estimate_noise(&vars);
    let mut second = sol.minimise(&mut vars);
    if settings.nonlinear {
        // The device stores the non-linear terms as bytes, within ±127/2796: round them and fit
        // the rest again around them, as Heeb's iteration does.
        let q = quantised_nl(&vars.c.n);
        if q != vars.c.n {
            vars.c.n = q;
            sol.freeze_nl = true;
            let third = sol.minimise(&mut vars);
            second = solver::Outcome {
                iterations: second.iterations + third.iterations,
                converged: second.converged && third.converged,
                cost: third.cost,
            };
        }
    }
    let iterations = first.iterations + second.iterations;
    let termination = if first.converged && second.converged {
        Termination::Converged
    } else {
        Termination::MaxIterations
    };
    let (chi, w) = sol.shot_figures(&vars);

    let mut weights = vec![None; shots.len()];
    let mut outliers = Vec::new();
    for (k, &i) in d.index.iter().enumerate() {
        weights[i] = Some(w[k]);
        if chi[k] > settings.outlier_threshold {
            outliers.push(i);
        }
    }
    outliers.sort_unstable();
    let bound = if settings.bound {
        let inliers: Vec<bool> = d
            .index
            .iter()
            .map(|i| outliers.binary_search(i).is_err())
            .collect();
        bound::of_fit(&sol, &vars, &inliers)
    } else {
        None
    };
    let mut c = vars.c.to_coefficients().ok_or(Error::Singular {
        what: "fitted calibration",
    })?;
    if settings.nonlinear {
        c.n_l = quantised_nl(&c.n_l);
    }
    let c = to_heeb_gauge(&c);
    Ok(MlReport {
        coefficients: c,
        dip_deg: vars.c.dip.to_degrees(),
        iterations,
        termination,
        sigma_g: sol.sigma[0],
        sigma_m: sol.sigma[1],
        weights,
        outliers,
        bound,
        cost: second.cost,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn losses_match_scipy() {
        let z = 4.0;
        assert!((Loss::SoftL1.rho(z) - 2.0 * (5f64.sqrt() - 1.0)).abs() < 1e-15);
        assert!((Loss::Huber.rho(z) - 3.0).abs() < 1e-15);
        assert!((Loss::Cauchy.rho(z) - 5f64.ln()).abs() < 1e-15);
        for l in [Loss::Linear, Loss::SoftL1, Loss::Huber, Loss::Cauchy] {
            let h = 1e-6;
            let num = (l.rho(z + h) - l.rho(z - h)) / (2.0 * h);
            assert!((num - l.weight(z)).abs() < 1e-8, "{l:?}");
        }
    }

    #[test]
    fn gauge_turn_keeps_directions() {
        let c = Coefficients {
            a_g: Matrix3::new(1.7, 0.01, 0.02, 0.03, 1.69, 0.05, -0.02, -0.04, 1.72),
            b_g: Vector3::new(0.01, 0.02, -0.03),
            a_m: Matrix3::new(1.3, 0.02, 0.0, 0.01, 1.28, 0.03, 0.02, -0.01, 1.31),
            b_m: Vector3::new(0.02, -0.01, 0.04),
            n_l: Vector3::zeros(),
        };
        let h = to_heeb_gauge(&c);
        assert!((h.a_g[(1, 2)] - h.a_g[(2, 1)]).abs() < 1e-15);
        let (g, m) = (Vector3::new(0.3, 0.4, 0.5), Vector3::new(0.6, -0.2, 0.1));
        let d0 = crate::angles::direction(&c.apply_g(&g), &c.apply_m(&m));
        let d1 = crate::angles::direction(&h.apply_g(&g), &h.apply_m(&m));
        assert!((d0.into_inner() - d1.into_inner()).norm() < 1e-12);
    }
}
