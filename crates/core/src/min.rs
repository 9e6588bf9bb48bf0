//! TopoDroid's alternative error-minimisation algorithm (`calibration.md` §3.2), with its
//! error function minimised properly.
//!
//! TopoDroid's own iteration blends steps (alpha) and adds a term that is not part of its error
//! function (delta); it mostly stops at its iteration limit. Here the error function
//!
//! ```text
//! E = (1/n) Σ [ (|G|² − 1)² + (|M|² − 1)² + β (G·M − d)² ] + γ (Q_G + Q_M)
//! ```
//!
//! is minimised by Levenberg-Marquardt (the levenberg-marquardt crate), over the calibration and
//! `d`, the cosine of the G–M angle. `Q_G = (1/n) Σ_groups Σ_members (mean G.x − G.x)²` runs over
//! the real groups (TopoDroid used blocks of four rows); G.x and M.x do not change with the roll,
//! so they are the same for all shots of a group. n counts the usable shots, group 0 included.
//! The roll of the device frame is fixed as in Heeb's algorithm: aG symmetric in (y, z).
//!
//! E alone has a trivial minimum: zero matrices and unit offsets make every G and every M the
//! same unit vector, and E = 0 whatever the shots. So each matrix's size is fixed: E is minimised
//! subject to `‖aG‖ = √3 / s_g` and `‖aM‖ = √3 / s_m` (Frobenius norms), where `s_g` and `s_m`
//! are the RMS distances of the scaled readings g and m from their means. That is the size of a
//! rotation that maps readings of that spread to unit vectors; the zero matrices are excluded,
//! and so is any collapse towards them. The minimiser works on the same 24 parameters, each
//! matrix taken at the fixed size ([`coefficients_of`]).

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt, TerminationReason};
use nalgebra::{DMatrix, DVector, Dyn, Matrix3, Owned, Vector3};

use crate::coeff::Coefficients;
use crate::error::Error;
use crate::grouping::runs;
use crate::shot::Shot;
use crate::termination::Termination;

/// Number of parameters: aG (8, symmetric in y, z), bG (3), aM (9), bM (3), d.
pub const PARAMS: usize = 24;

/// Settings of the min algorithm. `Default` is TopoDroid's preference defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MinSettings {
    /// Weight of the G·M term (TopoDroid's beta).
    pub beta: f64,
    /// Weight of the group terms (TopoDroid's gamma).
    pub gamma: f64,
    /// Limit on evaluations, in multiples of the number of parameters plus one.
    pub patience: usize,
}

impl Default for MinSettings {
    fn default() -> Self {
        Self {
            beta: 3.0,
            gamma: 0.05,
            patience: 200,
        }
    }
}

impl MinSettings {
    /// Sets beta.
    #[must_use]
    pub fn with_beta(mut self, beta: f64) -> Self {
        self.beta = beta;
        self
    }

    /// Sets gamma.
    #[must_use]
    pub fn with_gamma(mut self, gamma: f64) -> Self {
        self.gamma = gamma;
        self
    }
}

/// What the min algorithm found.
#[derive(Debug, Clone, PartialEq)]
pub struct MinReport {
    /// The coefficients (linear: the algorithm has no non-linear term).
    pub coefficients: Coefficients,
    /// The fitted cosine of the G–M angle.
    pub d: f64,
    /// Magnetic dip from `d`, degrees.
    pub dip_deg: f64,
    /// The error function at the result.
    pub objective: f64,
    /// Largest component of the gradient of E at the result.
    pub gradient_max: f64,
    /// Residual evaluations.
    pub evaluations: usize,
    /// How the minimisation ended.
    pub termination: Termination,
    /// The minimiser's own words for it.
    pub reason: String,
}

/// The matrices' sizes the min algorithm holds fixed: Frobenius norms of aG and aM.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sizes {
    /// `‖aG‖`.
    pub g: f64,
    /// `‖aM‖`.
    pub m: f64,
}

impl Sizes {
    /// `√3` over the RMS distance of the scaled readings `g` and `m` from their means.
    #[must_use]
    pub fn of_readings(g: &[Vector3<f64>], m: &[Vector3<f64>]) -> Self {
        let size = |v: &[Vector3<f64>]| {
            let n = v.len() as f64;
            let mean = v.iter().sum::<Vector3<f64>>() / n;
            let ms = v.iter().map(|x| (x - mean).norm_squared()).sum::<f64>() / n;
            3f64.sqrt() / ms.sqrt()
        };
        Self {
            g: size(g),
            m: size(m),
        }
    }
}

/// The residuals whose sum of squares is E, over parameter vectors.
#[derive(Debug, Clone)]
pub struct MinProblem {
    g: Vec<Vector3<f64>>,
    m: Vec<Vector3<f64>>,
    runs: Vec<Vec<usize>>,
    beta: f64,
    gamma: f64,
    sizes: Sizes,
    p: DVector<f64>,
}

/// The parameters of aG (8; the symmetric y, z element counts twice in its norm) and of aM (9).
const G_BLOCK: std::ops::Range<usize> = 0..8;
const M_BLOCK: std::ops::Range<usize> = 11..20;
const G_YZ: usize = 5;

fn weight(i: usize) -> f64 {
    if i == G_YZ {
        2.0
    } else {
        1.0
    }
}

/// The Frobenius norm of the matrix of parameters `block`.
fn block_norm(p: &DVector<f64>, block: std::ops::Range<usize>) -> f64 {
    block.map(|i| weight(i) * p[i] * p[i]).sum::<f64>().sqrt()
}

/// `p` with each matrix scaled to its fixed size.
fn sized(p: &DVector<f64>, sizes: Sizes) -> DVector<f64> {
    let mut q = p.clone();
    for (block, k) in [(G_BLOCK, sizes.g), (M_BLOCK, sizes.m)] {
        let n = block_norm(p, block.clone());
        for i in block {
            q[i] = p[i] * k / n;
        }
    }
    q
}

/// Parameter vector of coefficients (aG read symmetric in y, z) and d.
#[must_use]
pub fn params_of(c: &Coefficients, d: f64) -> DVector<f64> {
    let a = &c.a_g;
    let yz = 0.5 * (a[(1, 2)] + a[(2, 1)]);
    let v = [
        a[(0, 0)],
        a[(0, 1)],
        a[(0, 2)],
        a[(1, 0)],
        a[(1, 1)],
        yz,
        a[(2, 0)],
        a[(2, 2)],
        c.b_g.x,
        c.b_g.y,
        c.b_g.z,
        c.a_m[(0, 0)],
        c.a_m[(0, 1)],
        c.a_m[(0, 2)],
        c.a_m[(1, 0)],
        c.a_m[(1, 1)],
        c.a_m[(1, 2)],
        c.a_m[(2, 0)],
        c.a_m[(2, 1)],
        c.a_m[(2, 2)],
        c.b_m.x,
        c.b_m.y,
        c.b_m.z,
        d,
    ];
    DVector::from_row_slice(&v)
}

/// Coefficients and d of a parameter vector, each matrix scaled to its size in `sizes`.
#[must_use]
pub fn coefficients_of(p: &DVector<f64>, sizes: Sizes) -> (Coefficients, f64) {
    raw_coefficients_of(&sized(p, sizes))
}

fn raw_coefficients_of(p: &DVector<f64>) -> (Coefficients, f64) {
    let a_g = Matrix3::new(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[5], p[7]);
    let a_m = Matrix3::new(
        p[11], p[12], p[13], p[14], p[15], p[16], p[17], p[18], p[19],
    );
    let c = Coefficients {
        a_g,
        b_g: Vector3::new(p[8], p[9], p[10]),
        a_m,
        b_m: Vector3::new(p[20], p[21], p[22]),
        n_l: Vector3::zeros(),
    };
    (c, p[23])
}

/// ∂G/∂p for the G parameters: for each of the 11 (aG 8, bG 3), the (row, column of g or
/// offset) they feed. Index 3 means the offset.
const G_MAP: [&[(usize, usize)]; 11] = [
    &[(0, 0)],
    &[(0, 1)],
    &[(0, 2)],
    &[(1, 0)],
    &[(1, 1)],
    &[(1, 2), (2, 1)],
    &[(2, 0)],
    &[(2, 2)],
    &[(0, 3)],
    &[(1, 3)],
    &[(2, 3)],
];

impl MinProblem {
    /// The problem for sensor set `set` of `shots`, starting at `start` with `d`; the matrices'
    /// sizes are fixed by the readings ([`Sizes::of_readings`]).
    pub fn new(
        shots: &[Shot],
        set: u8,
        settings: &MinSettings,
        start: &Coefficients,
        d: f64,
    ) -> Result<Self, Error> {
        let groups: Vec<i32> = shots.iter().map(|s| s.group).collect();
        let mut g = Vec::new();
        let mut m = Vec::new();
        let mut pos = vec![usize::MAX; shots.len()];
        for (i, s) in shots.iter().enumerate() {
            if s.usable() {
                let r = s.reading(set).ok_or(Error::LengthMismatch {
                    what: "second sensor set",
                    expected: shots.len(),
                    found: i,
                })?;
                pos[i] = g.len();
                g.push(r.g_scaled());
                m.push(r.m_scaled());
            }
        }
        if g.len() < crate::shot::MIN_SHOTS {
            return Err(Error::TooFewShots {
                found: g.len(),
                needed: crate::shot::MIN_SHOTS,
            });
        }
        let runs = runs(&groups, |i| shots[i].in_fit())
            .into_iter()
            .map(|r| r.into_iter().map(|i| pos[i]).collect())
            .collect();
        Ok(Self {
            sizes: Sizes::of_readings(&g, &m),
            g,
            m,
            runs,
            beta: settings.beta,
            gamma: settings.gamma,
            p: params_of(start, d),
        })
    }

    /// The sizes the problem holds fixed.
    #[must_use]
    pub fn sizes(&self) -> Sizes {
        self.sizes
    }

    fn rows(&self) -> usize {
        3 * self.g.len() + 2 * self.runs.iter().map(Vec::len).sum::<usize>()
    }

    /// E at the current parameters.
    #[must_use]
    pub fn objective(&self) -> f64 {
        self.residuals().map_or(f64::NAN, |r| r.norm_squared())
    }

    /// 2·Jᵀr, the gradient of E, at the current parameters.
    #[must_use]
    pub fn gradient(&self) -> DVector<f64> {
        match (self.residuals(), self.jacobian()) {
            (Some(r), Some(j)) => 2.0 * j.transpose() * r,
            _ => DVector::from_element(PARAMS, f64::NAN),
        }
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for MinProblem {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.p.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.p.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let (c, d) = coefficients_of(&self.p, self.sizes);
        let n = self.g.len();
        let s = 1.0 / (n as f64).sqrt();
        let (sb, sg) = (self.beta.sqrt() * s, self.gamma.sqrt() * s);
        let mut r = DVector::zeros(self.rows());
        let big_g: Vec<Vector3<f64>> = self.g.iter().map(|g| c.apply_g(g)).collect();
        let big_m: Vec<Vector3<f64>> = self.m.iter().map(|m| c.apply_m(m)).collect();
        for i in 0..n {
            r[3 * i] = s * (big_g[i].norm_squared() - 1.0);
            r[3 * i + 1] = s * (big_m[i].norm_squared() - 1.0);
            r[3 * i + 2] = sb * (big_g[i].dot(&big_m[i]) - d);
        }
        let mut at = 3 * n;
        for run in &self.runs {
            let k = run.len() as f64;
            let gx = run.iter().map(|&i| big_g[i].x).sum::<f64>() / k;
            let mx = run.iter().map(|&i| big_m[i].x).sum::<f64>() / k;
            for &i in run {
                r[at] = sg * (gx - big_g[i].x);
                r[at + 1] = sg * (mx - big_m[i].x);
                at += 2;
            }
        }
        r.iter().all(|v| v.is_finite()).then_some(r)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let mut j = self.sized_jacobian();
        // The chain rule through the scaling of each matrix to its size k: with q its
        // parameters and N their norm, d(k q_i / N)/d q_j = k (δ_ij / N − q_i w_j q_j / N³).
        for (block, k) in [(G_BLOCK, self.sizes.g), (M_BLOCK, self.sizes.m)] {
            let n = block_norm(&self.p, block.clone());
            let q = self.p.rows(block.start, block.len());
            let full = j.columns(block.start, block.len()).clone_owned();
            let along = &full * (q * (k / n)) / n;
            for (c, i) in block.enumerate() {
                let col = full.column(c) * (k / n) - &along * (weight(i) * self.p[i] / n);
                j.set_column(i, &col);
            }
        }
        j.iter().all(|v| v.is_finite()).then_some(j)
    }
}

impl MinProblem {
    /// The Jacobian over the parameters of the sized coefficients.
    fn sized_jacobian(&self) -> DMatrix<f64> {
        let (c, _) = coefficients_of(&self.p, self.sizes);
        let n = self.g.len();
        let s = 1.0 / (n as f64).sqrt();
        let (sb, sg) = (self.beta.sqrt() * s, self.gamma.sqrt() * s);
        let mut j = DMatrix::zeros(self.rows(), PARAMS);
        let ext = |v: &Vector3<f64>, col: usize| if col == 3 { 1.0 } else { v[col] };
        for i in 0..n {
            let (g, m) = (&self.g[i], &self.m[i]);
            let (bg, bm) = (c.apply_g(g), c.apply_m(m));
            for (p, map) in G_MAP.iter().enumerate() {
                for &(row, col) in *map {
                    j[(3 * i, p)] += s * 2.0 * bg[row] * ext(g, col);
                    j[(3 * i + 2, p)] += sb * bm[row] * ext(g, col);
                }
            }
            for row in 0..3 {
                for col in 0..4 {
                    let p = 11 + if col == 3 { 9 + row } else { 3 * row + col };
                    j[(3 * i + 1, p)] = s * 2.0 * bm[row] * ext(m, col);
                    j[(3 * i + 2, p)] = sb * bg[row] * ext(m, col);
                }
            }
            j[(3 * i + 2, 23)] = -sb;
        }
        // Group terms: ∂(mean x − x_i) over aG row X (p 0..3, offset cancels) and aM row X.
        let mut at = 3 * n;
        for run in &self.runs {
            let k = run.len() as f64;
            let mg = run.iter().map(|&i| self.g[i]).sum::<Vector3<f64>>() / k;
            let mm = run.iter().map(|&i| self.m[i]).sum::<Vector3<f64>>() / k;
            for &i in run {
                for l in 0..3 {
                    j[(at, l)] = sg * (mg[l] - self.g[i][l]);
                    j[(at + 1, 11 + l)] = sg * (mm[l] - self.m[i][l]);
                }
                at += 2;
            }
        }
        j
    }
}

/// Gauss-Newton steps from Levenberg-Marquardt's result while they lower E: the minimiser is
/// stopped once E changes by less than 1e-8 relative, and these take the gradient on down to
/// rounding. Each step solves the normal equations `JᵀJ·δ = −Jᵀr` (24 unknowns) by their
/// eigenvectors, leaving out the directions `J` does not see (each matrix's scale, which its
/// fixed size takes away): a least-squares solve of the whole Jacobian gives the same step at
/// many times the cost.
fn polish(problem: &mut MinProblem) {
    let Some((mut r, mut j)) = problem.residuals().zip(problem.jacobian()) else {
        return;
    };
    let mut e = r.norm_squared();
    let mut grad = (j.tr_mul(&r) * 2.0).amax();
    for _ in 0..8 {
        let Some(step) = normal_step(&j, &r) else {
            return;
        };
        let before = problem.p.clone();
        problem.set_params(&(&before + &step));
        let Some((r2, j2)) = problem.residuals().zip(problem.jacobian()) else {
            problem.set_params(&before);
            return;
        };
        let (e2, g2) = (r2.norm_squared(), (j2.tr_mul(&r2) * 2.0).amax());
        // Near the minimum E only changes by rounding: judge the step by the gradient then.
        if !(e2 <= e * (1.0 + 1e-12) && g2 < grad) {
            problem.set_params(&before);
            return;
        }
        (e, grad, r, j) = (e2, g2, r2, j2);
    }
}

/// The Gauss-Newton step `−(JᵀJ)⁺·Jᵀr`, eigenvalues below 1e-12 of the largest left out.
fn normal_step(j: &DMatrix<f64>, r: &DVector<f64>) -> Option<DVector<f64>> {
    let jtj = j.tr_mul(j);
    let jtr = j.tr_mul(r);
    let eig = jtj.symmetric_eigen();
    let top = eig.eigenvalues.amax();
    if !(top.is_finite() && top > 0.0) {
        return None;
    }
    let q = &eig.eigenvectors;
    let mut coords = q.tr_mul(&jtr);
    for (c, &l) in coords.iter_mut().zip(eig.eigenvalues.iter()) {
        *c = if l > 1e-12 * top { -*c / l } else { 0.0 };
    }
    Some(q * coords)
}

/// Minimises E for sensor set `set` of `shots`, from `start` (Heeb's linear calibration,
/// normally; it is rescaled to unit vectors first).
pub fn calibrate(
    shots: &[Shot],
    set: u8,
    start: &Coefficients,
    settings: &MinSettings,
) -> Result<MinReport, Error> {
    let mut problem = MinProblem::new(shots, set, settings, start, 0.0)?;
    // The min algorithm has no non-linear term; the start takes the fixed sizes.
    let c0 = Coefficients {
        n_l: Vector3::zeros(),
        ..start.unit_scaled(&problem.g, &problem.m)
    };
    let (c0, _) = coefficients_of(&params_of(&c0, 0.0), problem.sizes);
    let d0 = problem
        .g
        .iter()
        .zip(&problem.m)
        .map(|(g, m)| c0.apply_g(g).dot(&c0.apply_m(m)))
        .sum::<f64>()
        / problem.g.len() as f64;
    problem.set_params(&params_of(&c0, d0));
    // Levenberg-Marquardt brings the parameters near the minimum, where Gauss-Newton steps
    // (polish) converge fast; asked for the last digits itself, it took twice as many steps
    // (42 evaluations on distox2-a against 15), each a QR of the whole Jacobian.
    let lm = LevenbergMarquardt::new()
        .with_ftol(1e-8)
        .with_xtol(1e-8)
        .with_gtol(1e-15)
        .with_patience(settings.patience);
    let (mut problem, report) = lm.minimize(problem);
    polish(&mut problem);
    // Each matrix at its size: the parameters a result reports, and the gradient there.
    let (c, d) = coefficients_of(&problem.p, problem.sizes);
    problem.set_params(&params_of(&c, d));
    let converged = report.termination.was_successful()
        || matches!(
            report.termination,
            TerminationReason::NoImprovementPossible(_)
        );
    let grad = problem.gradient();
    Ok(MinReport {
        coefficients: c,
        d,
        dip_deg: d.clamp(-1.0, 1.0).asin().to_degrees(),
        objective: problem.objective(),
        gradient_max: grad.amax(),
        evaluations: report.number_of_evaluations,
        termination: if converged {
            Termination::Converged
        } else {
            Termination::MaxIterations
        },
        reason: format!("{:?}", report.termination),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shot::Reading;
    use levenberg_marquardt::differentiate_numerically;

    fn problem() -> MinProblem {
        let mut shots = Vec::new();
        for k in 0..24 {
            let t = k as f64 * 0.7;
            let raw = [
                14000.0 * t.cos(),
                9000.0 * t.sin(),
                5000.0 + 300.0 * t,
                12000.0 * (t * 1.3).sin(),
                15000.0 * t.cos(),
                -4000.0 + 500.0 * t.sin(),
            ];
            shots.push(Shot {
                first: Reading::from_raw(raw),
                group: 1 + k / 4,
                ..Shot::default()
            });
        }
        let c = Coefficients {
            a_g: Matrix3::new(1.7, 0.01, -0.02, 0.02, 1.71, 0.03, -0.01, 0.03, 1.69),
            b_g: Vector3::new(0.05, -0.02, 0.01),
            a_m: Matrix3::new(1.28, 0.02, 0.01, -0.03, 1.3, 0.02, 0.01, -0.07, 1.27),
            b_m: Vector3::new(-0.04, 0.02, -0.01),
            n_l: Vector3::zeros(),
        };
        MinProblem::new(&shots, 1, &MinSettings::default(), &c, 0.8).unwrap()
    }

    #[test]
    fn jacobian_matches_numerical_differentiation() {
        let mut p = problem();
        let num = differentiate_numerically(&mut p).unwrap();
        let ana = p.jacobian().unwrap();
        let err = (&num - &ana).amax();
        assert!(err < 1e-6 * ana.amax().max(1.0), "max difference {err}");
    }

    #[test]
    fn params_round_trip() {
        let p = problem();
        let (c, d) = coefficients_of(&p.p, p.sizes());
        let (c2, d2) = coefficients_of(&params_of(&c, d), p.sizes());
        assert!((c2.a_g - c.a_g).amax() < 1e-12 && d2 == d);
        assert!((c.a_g.norm() - p.sizes().g).abs() < 1e-12);
        assert!((c.a_m.norm() - p.sizes().m).abs() < 1e-12);
    }
}
