//! Beat Heeb's calibration algorithm, linear and non-linear, as TopoDroid runs it
//! (`calibration.md` §3.1), in f64.
//!
//! The iteration is TopoDroid's, step for step, with the same convergence test; it is rearranged
//! only where algebra allows, so results differ from a literal transcription by rounding only:
//!
//! * The matrix update `(S_XG − X̄·Σglᵀ)·P_Gᵀ` (§3.1.4 steps 4–5) is `Σ X_j·(P_G·(gl_j − ḡl))ᵀ`,
//!   and with `gl = g + D(g)·nL` that is `(Σ X_j gc_jᵀ + Σ X_j dc_jᵀ·diag(nL))·P_Gᵀ`, where
//!   `gc = g − ḡ` and `dc = d − d̄` are centred over the raw g and `d = g∘g − ½`, fixed for the
//!   whole fit. The same holds for M, without the non-linear term.
//! * The non-linear fit (§3.1.4 step 8) follows from sums as well: `Σ PᵢᵀPᵢ` is `a_Gᵀa_G` times
//!   `Σ d dᵀ` entry by entry, `Σ Pᵢᵀqᵢ` comes from `Σ X dᵀ`, `Σ d gᵀ` and `Σ d`, and the mean
//!   and scatter of gl from those of g and d. Only steps 1 and 2 need the shots one by one.
//! * Normalising takes one square root and one division; the per-shot errors (§3.1.5 step 5)
//!   take the laser direction of §4.5 with two roots instead of four; the roll difference
//!   (§3.1.7) takes one `atan2` per shot instead of two.
//!
//! Sums over many shots are added in a fixed order of partial sums rather than one by one; sums
//! over a run and over the runs keep TopoDroid's order.
//!
//! So an iteration is one pass over the shots, in vector code compiled for the CPU's instruction
//! set (the private `pass` module), and nothing is allocated inside the loop. No fused
//! multiply-adds are used and every instruction set adds in the same order, so which one the
//! CPU has does not change a bit of the results.

use nalgebra::{Matrix3, Vector3};

use crate::coeff::Coefficients;
use crate::error::Error;
use crate::figures::Figures;
use crate::geometry::roll_difference_by;
use crate::shot::{Shot, FM, FN, FV};

mod pass;

pub use crate::shot::MIN_SHOTS;
pub use crate::termination::Termination;
use pass::{Initial, NonlinearSums, Pass, Sums};

/// Smallest exit error TopoDroid accepts; a smaller one is raised to it.
pub const MIN_EPS: f64 = 1e-6;
/// Fewest iterations TopoDroid allows as a limit; a smaller limit is raised to it.
pub const MIN_MAX_ITERATIONS: u32 = 10;
/// EnforceMax2's bound on every coefficient (`calibration.md` §3.1.5).
pub const MAX2: f64 = 1.999_938_96;

/// Settings of Heeb's algorithm. `Default` is TopoDroid's: linear, eps 1e-6, 200 iterations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeebSettings {
    /// Exit error: the iteration stops when no entry of aG or aM moves by more.
    pub eps: f64,
    /// Iteration limit; reaching it means not converged.
    pub max_iterations: u32,
    /// Fit the quadratic G term `nL`.
    pub nonlinear: bool,
}

impl Default for HeebSettings {
    fn default() -> Self {
        Self {
            eps: MIN_EPS,
            max_iterations: 200,
            nonlinear: false,
        }
    }
}

impl HeebSettings {
    /// Sets the exit error.
    #[must_use]
    pub fn with_eps(mut self, eps: f64) -> Self {
        self.eps = eps;
        self
    }

    /// Sets the iteration limit.
    #[must_use]
    pub fn with_max_iterations(mut self, max_iterations: u32) -> Self {
        self.max_iterations = max_iterations;
        self
    }

    /// Chooses the non-linear variant.
    #[must_use]
    pub fn with_nonlinear(mut self, nonlinear: bool) -> Self {
        self.nonlinear = nonlinear;
        self
    }

    /// The settings as TopoDroid applies them (`calibration.md` §3.4): eps raised to at least
    /// 1e-6 (a NaN eps becomes 1e-6), the iteration limit to at least 10.
    #[must_use]
    pub fn effective(self) -> Self {
        Self {
            eps: if self.eps >= MIN_EPS {
                self.eps
            } else {
                MIN_EPS
            },
            max_iterations: self.max_iterations.max(MIN_MAX_ITERATIONS),
            nonlinear: self.nonlinear,
        }
    }
}

/// What Heeb's algorithm found.
#[derive(Debug, Clone, PartialEq)]
pub struct HeebReport {
    /// The coefficients, after the overflow rescaling and EnforceMax2 (`calibration.md` §3.1.5).
    pub coefficients: Coefficients,
    /// Iterations run.
    pub iterations: u32,
    /// Converged, or stopped at the limit.
    pub termination: Termination,
    /// The settings as applied.
    pub settings: HeebSettings,
    /// The figures of §3.1.5–§3.1.7: errors, Heeb's delta (from the last pass), dip, roll
    /// difference.
    pub figures: Figures,
}

/// Checks the input (`calibration.md` §3.1.1) and lays out the fitted shots of sensor set `set`.
fn prepare(shots: &[Shot], set: u8) -> Result<Pass, Error> {
    let mut usable = 0;
    let mut grouped = 0;
    let mut with_dip = 0;
    for (i, s) in shots.iter().enumerate() {
        let r = s.reading(set).ok_or(Error::LengthMismatch {
            what: "second sensor set",
            expected: shots.len(),
            found: i,
        })?;
        if let Some(&v) = r.g.iter().chain(r.m.iter()).find(|v| !v.is_finite()) {
            return Err(Error::NonFiniteReading { index: i, value: v });
        }
        usable += usize::from(s.usable());
        grouped += usize::from(s.in_fit());
        with_dip += usize::from(s.in_fit() && !parallel(&r.g, &r.m));
    }
    if usable < MIN_SHOTS {
        return Err(Error::TooFewShots {
            found: usable,
            needed: MIN_SHOTS,
        });
    }
    if grouped < MIN_SHOTS {
        return Err(Error::TooFewGrouped {
            found: grouped,
            needed: MIN_SHOTS,
        });
    }
    if with_dip == 0 {
        return Err(Error::Degenerate {
            what: "G is parallel to M in every shot of the fit, so there is no magnetic dip to \
                   calibrate against",
        });
    }
    let (index, ends) = fitted_runs(shots, grouped);
    Ok(Pass::new(index, ends, |i| {
        let r = shots[i].reading(set).expect("checked above");
        (r.g, r.m)
    }))
}

/// Whether raw `g` and `m` are parallel (or one is zero): the shot carries no dip.
fn parallel(g: &Vector3<f64>, m: &Vector3<f64>) -> bool {
    g.cross(m).norm() <= 1e-9 * g.norm() * m.norm()
}

/// The runs of [`crate::grouping::runs`] over the fitted shots, flat: the shot indices in run
/// order, and the end (exclusive) of each run among them. `grouped` is the number of fitted
/// shots.
fn fitted_runs(shots: &[Shot], grouped: usize) -> (Vec<usize>, Vec<usize>) {
    let (mut index, mut ends) = (Vec::with_capacity(grouped), Vec::with_capacity(grouped));
    let mut current = None;
    for (i, s) in shots.iter().enumerate().filter(|(_, s)| s.in_fit()) {
        if current != Some(s.group) {
            if !index.is_empty() {
                ends.push(index.len());
            }
            current = Some(s.group);
        }
        index.push(i);
    }
    if !index.is_empty() {
        ends.push(index.len());
    }
    (index, ends)
}

/// Sine and cosine from sums of sines and cosines.
fn normalise_pair(s: f64, c: f64) -> (f64, f64) {
    let r = (s * s + c * c).sqrt();
    (s / r, c / r)
}

/// The inverse of a scatter matrix (§3.1.2 step 4), refused if singular.
fn inverse_scatter(scatter: &Matrix3<f64>, what: &'static str) -> Result<Matrix3<f64>, Error> {
    let inv = scatter
        .try_inverse()
        .filter(|m| m.iter().all(|x| x.is_finite()));
    inv.ok_or(Error::Singular { what })
}

/// The iteration's state.
struct State {
    c: Coefficients,
    s: f64,
    cos: f64,
    /// Means of the linearised g (equal to g for a linear fit) and of m.
    g_mean: Vector3<f64>,
    m_mean: Vector3<f64>,
    /// Inverse scatter matrices of the linearised g and of m.
    pg: Matrix3<f64>,
    pm: Matrix3<f64>,
    /// Mean of the raw g.
    g_raw_mean: Vector3<f64>,
    /// Sums of the non-linear fit; `None` for a linear fit.
    nonlinear: Option<NonlinearSums>,
}

/// Initialisation (§3.1.2).
fn initialise(p: &mut Pass, nonlinear: bool) -> Result<State, Error> {
    let Initial {
        sa,
        ca,
        g_mean,
        g_scatter,
        m_mean,
        m_scatter,
        nonlinear: sums,
    } = p.initial(nonlinear);
    let (s, cos) = normalise_pair(sa, ca);
    let pg = inverse_scatter(&g_scatter, "G scatter matrix")?;
    let pm = inverse_scatter(&m_scatter, "M scatter matrix")?;
    let mut c = Coefficients::default();
    if nonlinear {
        c.b_g = -g_mean;
        c.b_m = -m_mean;
    }
    let nonlinear = sums;
    Ok(State {
        c,
        s,
        cos,
        g_mean,
        m_mean,
        pg,
        pm,
        g_raw_mean: g_mean,
        nonlinear,
    })
}

/// One iteration (§3.1.4 steps 1–7): the pass over the groups (steps 1, 2, and the sums of step
/// 4), then the update. Returns the pass's sums and the largest change of an aG or aM entry.
fn iterate_once(p: &mut Pass, st: &mut State) -> (Sums, f64) {
    let sums = p.pass(&st.c, st.s, st.cos, st.nonlinear.is_some());
    let change = update(st, &sums, p.len() as f64);
    (sums, change)
}

/// §3.1.4 steps 3–7 from the pass's sums over `n` shots: the new dip angle, aG, aM (with the
/// symmetric constraint), bG and bM. Returns the largest change of an aG or aM entry.
fn update(st: &mut State, sums: &Sums, n: f64) -> f64 {
    (st.s, st.cos) = normalise_pair(sums.sa, sums.ca);
    // Σ X·(P_G·(gl − ḡl))ᵀ and Σ Y·(P_M·(m − m̄))ᵀ (steps 4 and 5).
    let mut xg = sums.xg;
    if st.nonlinear.is_some() {
        let n_l = st.c.n_l;
        xg += Matrix3::from_fn(|i, j| sums.xd[(i, j)] * n_l[j]);
    }
    let mut acc_g = mul_transpose(&xg, &st.pg);
    let acc_m = mul_transpose(&sums.ym, &st.pm);
    // Symmetric constraint on aG(y, z): it fixes the roll about the laser axis (step 6).
    let yz = 0.5 * (acc_g[(1, 2)] + acc_g[(2, 1)]);
    acc_g[(1, 2)] = yz;
    acc_g[(2, 1)] = yz;
    let change = amax_difference(&acc_g, &st.c.a_g).max(amax_difference(&acc_m, &st.c.a_m));
    st.c.a_g = acc_g;
    st.c.a_m = acc_m;
    st.c.b_g = offset(&sums.sx, n, &acc_g, &st.g_mean);
    st.c.b_m = offset(&sums.sy, n, &acc_m, &st.m_mean);
    change
}

/// `a·bᵀ`, written out: it runs once per iteration.
fn mul_transpose(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix3<f64> {
    let e =
        |i: usize, j: usize| a[(i, 0)] * b[(j, 0)] + a[(i, 1)] * b[(j, 1)] + a[(i, 2)] * b[(j, 2)];
    Matrix3::new(
        e(0, 0),
        e(0, 1),
        e(0, 2),
        e(1, 0),
        e(1, 1),
        e(1, 2),
        e(2, 0),
        e(2, 1),
        e(2, 2),
    )
}

/// `(a − b).amax()`, written out, with the same treatment of NaN.
fn amax_difference(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let mut m = (a[0] - b[0]).abs();
    for k in 1..9 {
        m = m.max((a[k] - b[k]).abs());
    }
    m
}

/// `s/n − a·mean`, written out (§3.1.4 step 7).
fn offset(s: &Vector3<f64>, n: f64, a: &Matrix3<f64>, mean: &Vector3<f64>) -> Vector3<f64> {
    let e = |i: usize| s[i] / n - (a[(i, 0)] * mean.x + a[(i, 1)] * mean.y + a[(i, 2)] * mean.z);
    Vector3::new(e(0), e(1), e(2))
}

/// The non-linear step (§3.1.4 step 8), from the pass's sums: fit nL to the targets, saturate it
/// to the device's bytes, and update the mean and inverse scatter of the linearised g.
///
/// With `a = a_G`, `b = b_G`, `Pᵢ = a·diag(dᵢ)` and `qᵢ = Xᵢ − a·gᵢ − b`:
/// `(Σ PᵢᵀPᵢ)_kl = (aᵀa)_kl·(Σ d dᵀ)_kl` and
/// `(Σ Pᵢᵀqᵢ)_k = Σ_l a_lk·(Σ X dᵀ)_lk − Σ_l (aᵀa)_kl·(Σ d gᵀ)_kl − (Σd)_k·(aᵀb)_k`.
fn nonlinear_step(st: &mut State, sums: &Sums) -> Result<(), Error> {
    let nl = st.nonlinear.as_ref().expect("a non-linear fit");
    let (a, b) = (st.c.a_g, st.c.b_g);
    let ata = a.transpose() * a;
    let xd = sums.xd + sums.sx * nl.d_mean.transpose();
    let atb = a.transpose() * b;
    let ptp = ata.component_mul(&nl.dd);
    let ptq = Vector3::from_fn(|k, _| {
        let (mut t1, mut t2) = (0.0, 0.0);
        for l in 0..3 {
            t1 += a[(l, k)] * xd[(l, k)];
            t2 += ata[(k, l)] * nl.dg[(k, l)];
        }
        t1 - t2 - nl.d_sum[k] * atb[k]
    });
    let inv = ptp.try_inverse().ok_or(Error::Singular {
        what: "non-linear normal matrix",
    })?;
    let n = (inv * ptq).map(|v| {
        let t = (v * FN).trunc();
        // A NaN stays NaN through clamp; treat it as no correction.
        if t.is_nan() {
            0.0
        } else {
            t.clamp(-127.0, 127.0) / FN
        }
    });
    st.c.n_l = n;
    // gl − ḡl = gc + diag(n)·dc.
    let dn = Matrix3::from_diagonal(&n);
    let gd = nl.gcdc * dn;
    let scatter = nl.gcgc + gd + gd.transpose() + dn * nl.dcdc * dn;
    st.pg = inverse_scatter(&scatter, "G scatter matrix")?;
    st.g_mean = st.g_raw_mean + nl.d_mean.component_mul(&n);
    Ok(())
}

/// checkOverflow (§3.1.5 step 1): scale A and b together so no word exceeds 32768 counts.
fn check_overflow(b: &mut Vector3<f64>, a: &mut Matrix3<f64>) {
    let v = b.amax() * FV;
    let w = a.amax() * FM;
    let m = v.max(w);
    if m > 32768.0 {
        let f = 32768.0 / m;
        *a *= f;
        *b *= f;
    }
}

/// EnforceMax2 (§3.1.5 step 7): scale A and b together so no value reaches 1.99993896.
fn enforce_max2(b: &mut Vector3<f64>, a: &mut Matrix3<f64>) {
    let mu = b.amax().max(a.amax());
    if mu >= MAX2 {
        let f = MAX2 / (mu + 1e-8);
        *a *= f;
        *b *= f;
    }
}

/// Runs Heeb's algorithm on sensor set `set` (1, or 2 for a second set) of `shots`.
///
/// Shots take part when their status is normal and their group positive; groups are the runs of
/// [`crate::grouping::runs`]. Errors are refused inputs (too few shots, a singular scatter
/// matrix); not converging is reported in [`HeebReport::termination`].
pub fn calibrate(shots: &[Shot], set: u8, settings: &HeebSettings) -> Result<HeebReport, Error> {
    let settings = settings.effective();
    let mut p = prepare(shots, set)?;
    let mut st = initialise(&mut p, settings.nonlinear)?;
    let mut it = 0;
    loop {
        let (sums, change) = iterate_once(&mut p, &mut st);
        if settings.nonlinear {
            nonlinear_step(&mut st, &sums)?;
        }
        it += 1;
        // The convergence test (§3.1.4 steps 9–10).
        if !(it < settings.max_iterations && change > settings.eps) {
            break;
        }
    }
    let termination = if it < settings.max_iterations {
        Termination::Converged
    } else {
        Termination::MaxIterations
    };
    let report = finish(&mut p, &st, it, termination, settings, shots.len());
    crate::figures::refuse_non_finite(&report.coefficients, &report.figures)?;
    Ok(report)
}

/// Post-processing (§3.1.5): rescaling, statistics, EnforceMax2, roll difference, for `total`
/// shots given.
fn finish(
    p: &mut Pass,
    st: &State,
    iterations: u32,
    termination: Termination,
    settings: HeebSettings,
    total: usize,
) -> HeebReport {
    let n = p.len() as f64;
    let mut c = st.c;
    check_overflow(&mut c.b_g, &mut c.a_g);
    check_overflow(&mut c.b_m, &mut c.a_m);
    // Steps 2, 3 and 5: the last pass's residual, then the calibrated shots and their errors.
    let residual = p.evaluate(&c, st.s, st.cos);
    let p = &*p;
    let delta_bh = 100.0 * (residual / n).sqrt();
    let dip_deg = 90.0 - st.s.atan2(st.cos).to_degrees();
    let (mut sum, mut sum2, mut cnt, mut max) = (0.0, 0.0, 0usize, 0.0f64);
    let mut shot_errors_deg = vec![None; total];
    let mut start = 0;
    for &end in p.ends() {
        for k in start..end {
            let e = p.error(k);
            max = max.max(e);
            if end - start > 1 {
                sum += e;
                sum2 += e * e;
                cnt += 1;
            }
            shot_errors_deg[p.index()[k]] = Some(e.to_degrees());
        }
        start = end;
    }
    let (delta_deg, delta_stddev_deg) = if cnt == 0 {
        (None, None)
    } else {
        let mean = sum / cnt as f64;
        let var = (sum2 / cnt as f64 - mean * mean).max(0.0);
        (Some(mean.to_degrees()), Some(var.sqrt().to_degrees()))
    };
    let (roll_diff_deg, roll_diff_topodroid_deg) =
        roll_difference_by(p.ends(), |i| p.calibrated(i));
    enforce_max2(&mut c.b_g, &mut c.a_g);
    enforce_max2(&mut c.b_m, &mut c.a_m);
    HeebReport {
        coefficients: c,
        iterations,
        termination,
        settings,
        figures: Figures {
            delta_deg,
            delta_stddev_deg,
            max_error_deg: max.to_degrees(),
            delta_bh,
            dip_deg,
            roll_diff_deg,
            roll_diff_topodroid_deg,
            shot_errors_deg,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn settings_are_raised_as_topodroid_does() {
        let s = HeebSettings::default()
            .with_eps(1e-9)
            .with_max_iterations(3)
            .effective();
        assert_eq!(s.eps, MIN_EPS);
        assert_eq!(s.max_iterations, MIN_MAX_ITERATIONS);
        assert_eq!(
            HeebSettings::default().with_eps(f64::NAN).effective().eps,
            MIN_EPS
        );
    }

    #[test]
    fn overflow_and_max2_scale_together() {
        let mut b = Vector3::new(1.5, 0.0, 0.0);
        let mut a = Matrix3::identity();
        check_overflow(&mut b, &mut a);
        assert!((b.x * FV - 32768.0).abs() < 1e-9);
        let mut b = Vector3::new(0.1, 0.0, 0.0);
        let mut a = Matrix3::identity() * 2.5;
        enforce_max2(&mut b, &mut a);
        assert!(a[(0, 0)] < MAX2 && (b.x - 0.1 * MAX2 / (2.5 + 1e-8)).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn fitted_runs_are_the_grouping_runs(
            shots in proptest::collection::vec((-2i32..5, proptest::bool::weighted(0.9)), 0..40),
        ) {
            let shots: Vec<Shot> = shots
                .into_iter()
                .map(|(group, normal)| Shot {
                    group,
                    status: if normal { crate::shot::Status::Normal } else { crate::shot::Status::Deleted },
                    ..Shot::default()
                })
                .collect();
            let groups: Vec<i32> = shots.iter().map(|s| s.group).collect();
            let want = crate::grouping::runs(&groups, |i| shots[i].in_fit());
            let grouped = shots.iter().filter(|s| s.in_fit()).count();
            let (index, ends) = fitted_runs(&shots, grouped);
            prop_assert_eq!(index, want.concat());
            let want_ends: Vec<usize> =
                want.iter().scan(0, |n, r| { *n += r.len(); Some(*n) }).collect();
            prop_assert_eq!(ends, want_ends);
        }

    }
}
