//! The Cramér-Rao bound of a calibration (`beyond.md` §3): the covariance of the calibration
//! from the Fisher information of the fit (the local unknowns eliminated), propagated to the
//! calibrated laser direction of shots in orientations spread over the sphere.

use nalgebra::{DMatrix, SMatrix, Vector3};

use super::model::{frame, predict, Inverse, P};
use super::solver::Solver;
use super::unknowns::Vars;
use crate::angles::direction;

/// The predicted direction error of a calibration over the sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bound {
    /// RMS over the sphere, degrees.
    pub rms_deg: f64,
    /// Worst orientation, degrees.
    pub max_deg: f64,
}

/// Orientations spread evenly over the sphere (a Fibonacci lattice) with rolls spread evenly
/// too: `(azimuth, clino, roll)` in radians.
#[must_use]
pub fn sphere(count: usize) -> Vec<(f64, f64, f64)> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let frac = 2f64.sqrt() - 1.0;
    (0..count)
        .map(|k| {
            let z = 1.0 - (2.0 * k as f64 + 1.0) / count as f64;
            let roll = ((k as f64 * frac).fract()) * std::f64::consts::TAU;
            (
                (k as f64 * golden).rem_euclid(std::f64::consts::TAU),
                z.asin(),
                roll,
            )
        })
        .collect()
}

/// Orientations the bound is averaged over.
pub const ORIENTATIONS: usize = 128;

/// The calibrated direction of scaled readings under an inverted calibration.
fn calibrated(
    c: &Inverse,
    ai: &(nalgebra::Matrix3<f64>, nalgebra::Matrix3<f64>),
    g: &Vector3<f64>,
    m: &Vector3<f64>,
) -> Vector3<f64> {
    let lin = g + crate::coeff::nonlinear_term(g, &c.n);
    let gg = ai.0 * (lin - c.cg);
    let mm = ai.1 * (m - c.cm);
    direction(&gg, &mm).into_inner()
}

/// The bound of a fitted calibration, or `None` if its information matrix is singular.
pub(crate) fn of_fit(sol: &Solver<'_>, v: &Vars, inliers: &[bool]) -> Option<Bound> {
    let nrm = sol.normal(v, Some(inliers));
    // The roll gauge must sit on a shot that is counted: the first inlier's roll is held fixed
    // (an outlier's roll carries no information, so fixing it would fix nothing).
    let first = inliers.iter().position(|&x| x)?;
    let (gj, &(gs, _)) = sol
        .d
        .runs
        .iter()
        .enumerate()
        .find(|(_, &(s, e))| (s..e).contains(&first))?;
    let gauge = (gj, 2 + first - gs);
    // Information of the calibration with the local unknowns eliminated (λ = 0).
    let (cov, free) = {
        let mut s = DMatrix::from_iterator(P, P, nrm.a.iter().copied());
        for (j, c) in nrm.c.iter().enumerate() {
            let mut cd = c.clone();
            let mut bc = nrm.bc[j].clone();
            if j == gauge.0 {
                let q = gauge.1;
                cd.row_mut(q).fill(0.0);
                cd.column_mut(q).fill(0.0);
                cd[(q, q)] = 1.0;
                bc.column_mut(q).fill(0.0);
            }
            // A shot left out (an outlier) leaves its roll unconstrained and uncoupled.
            for q in 0..cd.nrows() {
                if cd[(q, q)] == 0.0 {
                    cd[(q, q)] = 1.0;
                }
            }
            let cinv = cd.try_inverse()?;
            s -= &bc * cinv * bc.transpose();
        }
        let free: Vec<usize> = (0..P)
            .filter(|&p| s[(p, p)] > 0.0 && (sol.settings.nonlinear || p < super::model::NL))
            .collect();
        let sf = DMatrix::from_fn(free.len(), free.len(), |a, b| s[(free[a], free[b])]);
        (sf.try_inverse()?, free)
    };
    let base = v.c.to_vec();
    // One perturbed calibration per free parameter: forward differences, whose relative error
    // (about the step, 1e-6) is far below what a bound needs.
    let base_inv = (v.c.bg.try_inverse()?, v.c.bm.try_inverse()?);
    let mut perturbed = Vec::with_capacity(free.len());
    for &p in &free {
        let h = 1e-6 * base[p].abs().max(1.0);
        let mut plus = base;
        plus[p] += h;
        let cp = Inverse::from_vec(&plus);
        let ap = (cp.bg.try_inverse()?, cp.bm.try_inverse()?);
        perturbed.push((cp, ap, h));
    }
    let (mut sum, mut max) = (0.0, 0.0f64);
    let orient = sphere(ORIENTATIONS);
    for &(az, cl, roll) in &orient {
        let f = frame(az, cl, roll, v.c.dip);
        let (g, m) = predict(&v.c, &f);
        let d0 = calibrated(&v.c, &base_inv, &g, &m);
        let mut j = SMatrix::<f64, 3, P>::zeros();
        for (col, (cp, ap, h)) in perturbed.iter().enumerate() {
            j.set_column(col, &((calibrated(cp, ap, &g, &m) - d0) / *h));
        }
        let jf = j.columns(0, free.len());
        let var = (jf * &cov * jf.transpose()).trace();
        sum += var;
        max = max.max(var);
    }
    Some(Bound {
        rms_deg: (sum / orient.len() as f64).sqrt().to_degrees(),
        max_deg: max.sqrt().to_degrees(),
    })
}
