//! One entry point over every algorithm: Heeb's (linear or not), TopoDroid's min, and the
//! maximum-likelihood fit, with the same figures for each ([`crate::figures`]).

use crate::coeff::Coefficients;
use crate::crossval::{self, Spread};
use crate::error::Error;
pub use crate::figures::refuse_non_finite;
use crate::figures::{evaluate, Figures};
use crate::heeb::{self, HeebSettings};
use crate::min::{self, MinSettings};
use crate::ml::{self, Bound, MlSettings};
use crate::shot::Shot;
use crate::termination::Termination;

/// A calibration algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Algorithm {
    /// Beat Heeb's algorithm, linear or with the quadratic G term.
    Heeb {
        /// With the quadratic G term.
        nonlinear: bool,
    },
    /// TopoDroid's error minimisation, minimised properly.
    Min,
    /// Robust maximum likelihood, started from Heeb's.
    Ml {
        /// With the quadratic G term.
        nonlinear: bool,
    },
}

/// The settings of every algorithm; each uses its own.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FitSettings {
    /// Heeb's settings (also the start of min and ml; its `nonlinear` is set by the algorithm).
    pub heeb: HeebSettings,
    /// The min algorithm's.
    pub min: MinSettings,
    /// The maximum-likelihood fit's (its `nonlinear` is set by the algorithm).
    pub ml: MlSettings,
}

/// What only some algorithms report.
#[derive(Debug, Clone, PartialEq)]
pub enum Extras {
    /// Heeb's algorithm reports nothing more.
    Heeb,
    /// The min algorithm.
    Min {
        /// The error function at the result.
        objective: f64,
        /// Largest gradient component of E there.
        gradient_max: f64,
        /// Fitted cosine of the G–M angle.
        d: f64,
        /// The minimiser's words on how it ended.
        reason: String,
    },
    /// The maximum-likelihood fit.
    Ml {
        /// Noise of G, counts.
        sigma_g: f64,
        /// Noise of M, counts.
        sigma_m: f64,
        /// Per-shot robust weight, `None` outside the fit.
        weights: Vec<Option<f64>>,
        /// Shots named outliers.
        outliers: Vec<usize>,
        /// The Cramér-Rao bound, when computed.
        bound: Option<Bound>,
        /// Iterations of the Heeb start.
        start_iterations: u32,
    },
}

/// A fitted calibration with its figures.
#[derive(Debug, Clone, PartialEq)]
pub struct FitReport {
    /// The algorithm that ran.
    pub algorithm: Algorithm,
    /// The coefficients.
    pub coefficients: Coefficients,
    /// Iterations (Heeb), evaluations (min) or Levenberg-Marquardt steps (ml).
    pub iterations: u32,
    /// How it ended.
    pub termination: Termination,
    /// Heeb's settings as applied.
    pub heeb_settings: HeebSettings,
    /// The figures on the fitted shots.
    pub figures: Figures,
    /// What only this algorithm reports.
    pub extras: Extras,
}

/// Fits sensor set `set` of `shots` with `algorithm`.
///
/// Degenerate shots (G parallel to M, or any that make the fit non-finite) are refused with
/// [`Error::Degenerate`]: a result always has finite coefficients and figures.
pub fn fit(
    shots: &[Shot],
    set: u8,
    algorithm: Algorithm,
    settings: &FitSettings,
) -> Result<FitReport, Error> {
    let report = fit_unchecked(shots, set, algorithm, settings)?;
    refuse_non_finite(&report.coefficients, &report.figures)?;
    Ok(report)
}

fn fit_unchecked(
    shots: &[Shot],
    set: u8,
    algorithm: Algorithm,
    settings: &FitSettings,
) -> Result<FitReport, Error> {
    match algorithm {
        Algorithm::Heeb { nonlinear } => {
            let r = heeb::calibrate(shots, set, &settings.heeb.with_nonlinear(nonlinear))?;
            Ok(FitReport {
                algorithm,
                coefficients: r.coefficients,
                iterations: r.iterations,
                termination: r.termination,
                heeb_settings: r.settings,
                figures: r.figures,
                extras: Extras::Heeb,
            })
        }
        Algorithm::Min => {
            let start = heeb::calibrate(shots, set, &settings.heeb.with_nonlinear(false))?;
            let r = min::calibrate(shots, set, &start.coefficients, &settings.min)?;
            let figures = evaluate(shots, set, &r.coefficients, Some(r.dip_deg))?;
            Ok(FitReport {
                algorithm,
                coefficients: r.coefficients,
                iterations: u32::try_from(r.evaluations).unwrap_or(u32::MAX),
                termination: r.termination,
                heeb_settings: start.settings,
                figures,
                extras: Extras::Min {
                    objective: r.objective,
                    gradient_max: r.gradient_max,
                    d: r.d,
                    reason: r.reason,
                },
            })
        }
        Algorithm::Ml { nonlinear } => {
            let start = heeb::calibrate(shots, set, &settings.heeb.with_nonlinear(nonlinear))?;
            let r = ml::calibrate(
                shots,
                set,
                &start.coefficients,
                start.figures.dip_deg,
                &settings.ml.with_nonlinear(nonlinear),
            )?;
            let figures = evaluate(shots, set, &r.coefficients, Some(r.dip_deg))?;
            Ok(FitReport {
                algorithm,
                coefficients: r.coefficients,
                iterations: r.iterations,
                termination: r.termination,
                heeb_settings: start.settings,
                figures,
                extras: Extras::Ml {
                    sigma_g: r.sigma_g,
                    sigma_m: r.sigma_m,
                    weights: r.weights,
                    outliers: r.outliers,
                    bound: r.bound,
                    start_iterations: start.iterations,
                },
            })
        }
    }
}

/// In-sample and leave-one-group-out figures of `algorithm` on `shots` (`beyond.md` §2), given
/// the coefficients of its fit of all shots.
pub fn cross_validate(
    shots: &[Shot],
    set: u8,
    algorithm: Algorithm,
    settings: &FitSettings,
    full: &Coefficients,
) -> Result<(Spread, Spread), Error> {
    let mut quiet = *settings;
    quiet.ml.bound = false;
    let ins = crossval::in_sample(shots, set, full)?;
    let logo = crossval::leave_one_group_out(shots, set, |w| {
        fit(w, set, algorithm, &quiet).map(|r| r.coefficients)
    })?;
    Ok((ins, logo))
}
