//! Beat Heeb's calibration algorithm, linear and non-linear, as TopoDroid runs it
//! (`calibration.md` §3.1), in f64.
//!
//! The iteration is TopoDroid's, step for step, rearranged only where algebra allows: the matrix
//! update `(S_XG − X̄·Σgᵀ)·P_G` is accumulated as `Σ X_j·(P_G·(g_j − ḡ))ᵀ`, whose right-hand
//! vectors are fixed for a linear fit, so one pass over the shots per iteration does all the work
//! and nothing is allocated inside the loop.

use nalgebra::{Matrix3, Vector3};

use crate::angles::direction;
use crate::coeff::Coefficients;
use crate::error::Error;
use crate::grouping::runs;
use crate::shot::{Shot, FM, FN, FV};

/// Smallest exit error TopoDroid accepts; a smaller one is raised to it.
pub const MIN_EPS: f64 = 1e-6;
/// Fewest iterations TopoDroid allows as a limit; a smaller limit is raised to it.
pub const MIN_MAX_ITERATIONS: u32 = 10;
/// Fewest usable shots, and fewest grouped shots, a calibration needs.
pub const MIN_SHOTS: usize = 16;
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

/// How an iterative fit ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// The exit criterion was met before the iteration limit.
    Converged,
    /// The iteration limit was reached; the coefficients are those of the last iteration.
    MaxIterations,
}

impl Termination {
    /// Whether the fit converged.
    #[must_use]
    pub fn is_success(self) -> bool {
        self == Self::Converged
    }

    /// A sentence for people.
    #[must_use]
    pub fn text(self) -> &'static str {
        match self {
            Self::Converged => "converged",
            Self::MaxIterations => "not converged: the iteration limit was reached",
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
    /// Mean per-shot error over groups of two or more shots, degrees; `None` without such groups.
    pub delta_deg: Option<f64>,
    /// Population standard deviation of those errors, degrees.
    pub delta_stddev_deg: Option<f64>,
    /// Largest per-shot error over all fitted shots, degrees.
    pub max_error_deg: f64,
    /// Heeb's delta: 100 × the RMS residual of the unit vectors (not degrees).
    pub delta_bh: f64,
    /// Magnetic dip, degrees.
    pub dip_deg: f64,
    /// Mean G/M roll discrepancy within groups, degrees, with the 360° wrap fixed.
    pub roll_diff_deg: Option<f64>,
    /// The same as TopoDroid computes it, without the wrap.
    pub roll_diff_topodroid_deg: Option<f64>,
    /// Per-shot error in degrees, in shot order; `None` for shots not in the fit.
    pub shot_errors_deg: Vec<Option<f64>>,
}

/// The fitted shots of one sensor set, scaled, in run order, with the runs' bounds.
#[derive(Debug, Clone)]
struct Work {
    g: Vec<Vector3<f64>>,
    m: Vec<Vector3<f64>>,
    /// End (exclusive) of each run in `g` and `m`.
    ends: Vec<usize>,
    /// Shot index of each fitted shot.
    index: Vec<usize>,
    /// Shots given.
    total: usize,
}

/// Checks the input (`calibration.md` §3.1.1) and lays out the fitted shots of sensor set `set`.
fn prepare(shots: &[Shot], set: u8) -> Result<Work, Error> {
    let mut usable = 0;
    let mut grouped = 0;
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
    let groups: Vec<i32> = shots.iter().map(|s| s.group).collect();
    let mut w = Work {
        g: Vec::with_capacity(grouped),
        m: Vec::with_capacity(grouped),
        ends: Vec::new(),
        index: Vec::with_capacity(grouped),
        total: shots.len(),
    };
    for run in runs(&groups, |i| shots[i].in_fit()) {
        for i in run {
            let r = shots[i].reading(set).expect("checked above");
            w.g.push(r.g_scaled());
            w.m.push(r.m_scaled());
            w.index.push(i);
        }
        w.ends.push(w.g.len());
    }
    Ok(w)
}

/// Turns the pair `(vg, vm)` about the X axis onto the reference pair `(rg, rm)`, least squares
/// in the YZ plane (`calibration.md` §3.1.3, "Turn").
#[must_use]
#[inline]
pub fn turn(
    vg: &Vector3<f64>,
    vm: &Vector3<f64>,
    rg: &Vector3<f64>,
    rm: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let s = rg.z * vg.y - rg.y * vg.z + rm.z * vm.y - rm.y * vm.z;
    let c = rg.y * vg.y + rg.z * vg.z + rm.y * vm.y + rm.z * vm.z;
    let r = 1.0 / s.hypot(c);
    let (s, c) = (s * r, c * r);
    let rot = |v: &Vector3<f64>| Vector3::new(v.x, c * v.y - s * v.z, c * v.z + s * v.y);
    (rot(vg), rot(vm))
}

/// The ideal unit pair for summed G and M, with the G–M angle whose sine and cosine are `s`, `c`
/// (`calibration.md` §3.1.3, "Opt").
#[must_use]
#[inline]
pub fn opt(gs: &Vector3<f64>, ms: &Vector3<f64>, s: f64, c: f64) -> (Vector3<f64>, Vector3<f64>) {
    let n = gs.cross(ms).normalize();
    let g = (c * ms + s * ms.cross(&n) + gs).normalize();
    let m = c * g + s * n.cross(&g);
    (g, m)
}

/// Sine and cosine of the initial G–M angle from the raw scaled vectors (§3.1.2 step 1).
fn initial_angle(w: &Work) -> (f64, f64) {
    let (mut sa, mut ca) = (0.0, 0.0);
    for (g, m) in w.g.iter().zip(&w.m) {
        sa += g.cross(m).norm();
        ca += g.dot(m);
    }
    normalise_pair(sa, ca)
}

fn normalise_pair(s: f64, c: f64) -> (f64, f64) {
    let r = s.hypot(c);
    (s / r, c / r)
}

/// Mean and inverse scatter matrix `(Σvvᵀ − Σv·v̄ᵀ)⁻¹` of a set of vectors (§3.1.2 steps 2–4).
fn mean_and_inverse_scatter(
    v: &[Vector3<f64>],
    what: &'static str,
) -> Result<(Vector3<f64>, Matrix3<f64>), Error> {
    let n = v.len() as f64;
    let sum: Vector3<f64> = v.iter().sum();
    let mean = sum / n;
    let mut scatter = Matrix3::zeros();
    for x in v {
        let d = x - mean;
        scatter += d * d.transpose();
    }
    let inv = scatter
        .try_inverse()
        .filter(|m| m.iter().all(|x| x.is_finite()));
    inv.map(|p| (mean, p)).ok_or(Error::Singular { what })
}

/// `P·(v − v̄)` for every vector: the right-hand factors of the matrix update (§3.1.4 step 5).
fn projected(v: &[Vector3<f64>], mean: &Vector3<f64>, p: &Matrix3<f64>, out: &mut [Vector3<f64>]) {
    for (o, x) in out.iter_mut().zip(v) {
        *o = p * (x - mean);
    }
}

/// The iteration's state.
struct State {
    c: Coefficients,
    s: f64,
    cos: f64,
    /// g with the non-linear term (the "linearised" g): equal to g for a linear fit.
    gl: Vec<Vector3<f64>>,
    g_mean: Vector3<f64>,
    m_mean: Vector3<f64>,
    /// `P_G·(gl_i − ḡ)` and `P_M·(m_i − m̄)`.
    hg: Vec<Vector3<f64>>,
    hm: Vec<Vector3<f64>>,
    /// Calibrated G and M of the current pass, and the target G (X) of each shot.
    big_g: Vec<Vector3<f64>>,
    big_m: Vec<Vector3<f64>>,
    x: Vec<Vector3<f64>>,
    /// Σ(|X − G|² + |Y − M|²) of the last pass, for Heeb's delta.
    residual: f64,
}

/// Initialisation (§3.1.2).
fn initialise(w: &Work, nonlinear: bool) -> Result<State, Error> {
    let n = w.g.len();
    let (s, cos) = initial_angle(w);
    let (g_mean, pg) = mean_and_inverse_scatter(&w.g, "G scatter matrix")?;
    let (m_mean, pm) = mean_and_inverse_scatter(&w.m, "M scatter matrix")?;
    let mut c = Coefficients::default();
    if nonlinear {
        c.b_g = -g_mean;
        c.b_m = -m_mean;
    }
    let mut hg = vec![Vector3::zeros(); n];
    let mut hm = vec![Vector3::zeros(); n];
    projected(&w.g, &g_mean, &pg, &mut hg);
    projected(&w.m, &m_mean, &pm, &mut hm);
    Ok(State {
        c,
        s,
        cos,
        gl: w.g.clone(),
        g_mean,
        m_mean,
        hg,
        hm,
        big_g: vec![Vector3::zeros(); n],
        big_m: vec![Vector3::zeros(); n],
        x: vec![Vector3::zeros(); n],
        residual: 0.0,
    })
}

/// One pass over the groups (§3.1.4 steps 1–7): ideal pairs, targets, new aG, aM, bG, bM and
/// dip angle. Returns the largest change of an aG or aM entry.
fn iterate_once(w: &Work, st: &mut State) -> f64 {
    let c = &st.c;
    let (mut sa, mut ca) = (0.0, 0.0);
    let mut sum_x = Vector3::zeros();
    let mut sum_y = Vector3::zeros();
    let mut acc_g = Matrix3::zeros();
    let mut acc_m = Matrix3::zeros();
    let mut residual = 0.0;
    let mut start = 0;
    for &end in &w.ends {
        for i in start..end {
            st.big_g[i] = c.b_g + c.a_g * st.gl[i];
            st.big_m[i] = c.b_m + c.a_m * w.m[i];
        }
        let (gf, mf) = (st.big_g[start], st.big_m[start]);
        let (mut gs, mut ms) = (gf, mf);
        for i in start + 1..end {
            let (tg, tm) = turn(&st.big_g[i], &st.big_m[i], &gf, &mf);
            gs += tg;
            ms += tm;
        }
        let (gi, mi) = opt(&gs, &ms, st.s, st.cos);
        sa += ms.cross(&gi).norm();
        ca += ms.dot(&gi);
        for i in start..end {
            let (bg, bm) = (&st.big_g[i], &st.big_m[i]);
            let (x, y) = turn(&gi, &mi, bg, bm);
            sum_x += x;
            sum_y += y;
            acc_g += x * st.hg[i].transpose();
            acc_m += y * st.hm[i].transpose();
            residual += (x - bg).norm_squared() + (y - bm).norm_squared();
            st.x[i] = x;
        }
        start = end;
    }
    (st.s, st.cos) = normalise_pair(sa, ca);
    st.residual = residual;
    let n = w.g.len() as f64;
    // Symmetric constraint on aG(y, z): it fixes the roll about the laser axis (§3.1.4 step 6).
    let yz = 0.5 * (acc_g[(1, 2)] + acc_g[(2, 1)]);
    acc_g[(1, 2)] = yz;
    acc_g[(2, 1)] = yz;
    let change = (acc_g - st.c.a_g).amax().max((acc_m - st.c.a_m).amax());
    st.c.a_g = acc_g;
    st.c.a_m = acc_m;
    st.c.b_g = sum_x / n - acc_g * st.g_mean;
    st.c.b_m = sum_y / n - acc_m * st.m_mean;
    change
}

/// The non-linear step (§3.1.4 step 8): fit nL to the targets, saturate it to the device's
/// bytes, and update the linearised g with its mean and inverse scatter.
fn nonlinear_step(w: &Work, st: &mut State) -> Result<(), Error> {
    let a = st.c.a_g;
    let mut ptp = Matrix3::zeros();
    let mut ptq = Vector3::zeros();
    for (i, g) in w.g.iter().enumerate() {
        let d = Vector3::new(g.x * g.x - 0.5, g.y * g.y - 0.5, g.z * g.z - 0.5);
        let p = a * Matrix3::from_diagonal(&d);
        let q = st.x[i] - a * g - st.c.b_g;
        ptp += p.transpose() * p;
        ptq += p.transpose() * q;
    }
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
    for (gl, g) in st.gl.iter_mut().zip(&w.g) {
        *gl = g + crate::coeff::nonlinear_term(g, &n);
    }
    let (mean, pg) = mean_and_inverse_scatter(&st.gl, "G scatter matrix")?;
    st.g_mean = mean;
    projected(&st.gl, &mean, &pg, &mut st.hg);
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

/// Per-shot errors (§3.1.5 step 5), in radians as chords, in run order, for calibrated `G`, `M`.
fn chord_errors(
    w: &Work,
    big_g: &[Vector3<f64>],
    big_m: &[Vector3<f64>],
    s: f64,
    c: f64,
) -> Vec<f64> {
    let mut err = vec![0.0; w.g.len()];
    let mut start = 0;
    for &end in &w.ends {
        let (gf, mf) = (big_g[start], big_m[start]);
        let (mut gs, mut ms) = (gf, mf);
        for i in start + 1..end {
            let (tg, tm) = turn(&big_g[i], &big_m[i], &gf, &mf);
            gs += tg;
            ms += tm;
        }
        let (gi, mi) = opt(&gs, &ms, s, c);
        let v0 = direction(&gi, &mi);
        for i in start..end {
            err[i] = (v0.into_inner() - direction(&big_g[i], &big_m[i]).into_inner()).norm();
        }
        start = end;
    }
    err
}

/// Roll about the laser axis from `v0` to `v`, degrees in [0, 360) (§3.1.7).
fn roll_between(v0: &Vector3<f64>, v: &Vector3<f64>) -> f64 {
    let r = (v0.y * v.z - v0.z * v.y)
        .atan2(v0.y * v.y + v0.z * v.z)
        .to_degrees();
    r.rem_euclid(360.0)
}

/// Roll difference (§3.1.7): the mean, over the second and later shots of each group, of the
/// difference between the roll of G and of M from the group's first shot. Returns the value
/// with the 360° wrap fixed and TopoDroid's, or `None` when no group has two shots.
#[must_use]
pub fn roll_difference(
    ends: &[usize],
    big_g: &[Vector3<f64>],
    big_m: &[Vector3<f64>],
) -> (Option<f64>, Option<f64>) {
    let (mut fixed, mut raw, mut count) = (0.0, 0.0, 0usize);
    let mut start = 0;
    for &end in ends {
        for i in start + 1..end {
            let x = (roll_between(&big_g[start], &big_g[i])
                - roll_between(&big_m[start], &big_m[i]))
            .abs();
            raw += x;
            fixed += x.min(360.0 - x);
            count += 1;
        }
        start = end;
    }
    if count == 0 {
        (None, None)
    } else {
        (Some(fixed / count as f64), Some(raw / count as f64))
    }
}

/// Runs Heeb's algorithm on sensor set `set` (1, or 2 for a second set) of `shots`.
///
/// Shots take part when their status is normal and their group positive; groups are the runs of
/// [`crate::grouping::runs`]. Errors are refused inputs (too few shots, a singular scatter
/// matrix); not converging is reported in [`HeebReport::termination`].
pub fn calibrate(shots: &[Shot], set: u8, settings: &HeebSettings) -> Result<HeebReport, Error> {
    let settings = settings.effective();
    let w = prepare(shots, set)?;
    let mut st = initialise(&w, settings.nonlinear)?;
    let mut it = 0;
    loop {
        let change = iterate_once(&w, &mut st);
        if settings.nonlinear {
            nonlinear_step(&w, &mut st)?;
        }
        it += 1;
        if !(it < settings.max_iterations && change > settings.eps) {
            break;
        }
    }
    let termination = if it < settings.max_iterations {
        Termination::Converged
    } else {
        Termination::MaxIterations
    };
    Ok(finish(&w, st, it, termination, settings))
}

/// Post-processing (§3.1.5): rescaling, statistics, EnforceMax2, roll difference.
fn finish(
    w: &Work,
    mut st: State,
    iterations: u32,
    termination: Termination,
    settings: HeebSettings,
) -> HeebReport {
    let n = w.g.len() as f64;
    let mut c = st.c;
    check_overflow(&mut c.b_g, &mut c.a_g);
    check_overflow(&mut c.b_m, &mut c.a_m);
    let delta_bh = 100.0 * (st.residual / n).sqrt();
    for i in 0..w.g.len() {
        st.big_g[i] = c.apply_g(&w.g[i]);
        st.big_m[i] = c.apply_m(&w.m[i]);
    }
    let dip_deg = 90.0 - st.s.atan2(st.cos).to_degrees();
    let chords = chord_errors(w, &st.big_g, &st.big_m, st.s, st.cos);
    let (mut sum, mut sum2, mut cnt, mut max) = (0.0, 0.0, 0usize, 0.0f64);
    let mut start = 0;
    for &end in &w.ends {
        for &e in &chords[start..end] {
            max = max.max(e);
            if end - start > 1 {
                sum += e;
                sum2 += e * e;
                cnt += 1;
            }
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
    let (roll_diff_deg, roll_diff_topodroid_deg) = roll_difference(&w.ends, &st.big_g, &st.big_m);
    enforce_max2(&mut c.b_g, &mut c.a_g);
    enforce_max2(&mut c.b_m, &mut c.a_m);
    let mut shot_errors_deg = vec![None; w.total];
    for (k, &i) in w.index.iter().enumerate() {
        shot_errors_deg[i] = Some(chords[k].to_degrees());
    }
    HeebReport {
        coefficients: c,
        iterations,
        termination,
        settings,
        delta_deg,
        delta_stddev_deg,
        max_error_deg: max.to_degrees(),
        delta_bh,
        dip_deg,
        roll_diff_deg,
        roll_diff_topodroid_deg,
        shot_errors_deg,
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
    fn opt_imposes_the_angle() {
        let (g, m) = opt(
            &Vector3::new(0.1, 0.2, 0.9),
            &Vector3::new(0.7, 0.1, 0.5),
            0.6,
            0.8,
        );
        assert!((g.norm() - 1.0).abs() < 1e-12);
        assert!((m.norm() - 1.0).abs() < 1e-12);
        assert!((g.dot(&m) - 0.8).abs() < 1e-12);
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
        fn turn_is_a_roll_that_fits(az in -3.0f64..3.0, vy in -1.0f64..1.0, vz in -1.0f64..1.0) {
            let g = Vector3::new(0.3, vy, vz + 1.5);
            let m = Vector3::new(0.8, vz, -vy + 0.2);
            let rot = |v: &Vector3<f64>| Vector3::new(v.x, az.cos() * v.y - az.sin() * v.z, az.cos() * v.z + az.sin() * v.y);
            let (tg, tm) = turn(&g, &m, &rot(&g), &rot(&m));
            prop_assert!((tg - rot(&g)).norm() < 1e-9);
            prop_assert!((tm - rot(&m)).norm() < 1e-9);
        }
    }
}
