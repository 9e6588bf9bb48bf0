//! Levenberg-Marquardt with the per-group and per-shot unknowns eliminated (Schur complement),
//! and the robust loss applied by reweighting at every step.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

use super::model::{frame, row_columns, shot_model, Inverse, NL, P};
use super::settings::MlSettings;
use super::unknowns::{Data, Vars};
use crate::shot::FV;

/// How one minimisation ended.
pub(crate) struct Outcome {
    pub iterations: u32,
    pub converged: bool,
    pub cost: f64,
}

/// The normal equations of one step: the calibration block, and for each run its local block
/// (azimuth, clino, then one roll per shot) and its coupling to the calibration.
pub(crate) struct Normal {
    pub a: SMatrix<f64, P, P>,
    pub b: SVector<f64, P>,
    pub c: Vec<DMatrix<f64>>,
    pub bc: Vec<DMatrix<f64>>,
    pub bl: Vec<DVector<f64>>,
}

pub(crate) struct Solver<'a> {
    pub d: &'a Data,
    pub settings: MlSettings,
    /// Noise of G and M, counts.
    pub sigma: [f64; 2],
    /// Hold the non-linear terms where they are (after rounding them to the device's bytes).
    pub freeze_nl: bool,
}

const MIN_SIGMA: f64 = 0.05;

impl<'a> Solver<'a> {
    pub fn new(d: &'a Data, settings: &MlSettings) -> Self {
        Self {
            d,
            settings: *settings,
            sigma: [1.0, 1.0],
            freeze_nl: false,
        }
    }

    /// Residuals in counts (not yet divided by the noise) of shot `i` (run `j`, member `k`).
    fn raw_residual(&self, v: &Vars, i: usize, j: usize) -> [f64; 6] {
        let f = frame(v.az[j], v.cl[j], v.roll[i], v.c.dip);
        let (g, m) = super::model::predict(&v.c, &f);
        let (go, mo) = (&self.d.g[i], &self.d.m[i]);
        [
            (go.x - g.x) * FV,
            (go.y - g.y) * FV,
            (go.z - g.z) * FV,
            (mo.x - m.x) * FV,
            (mo.y - m.y) * FV,
            (mo.z - m.z) * FV,
        ]
    }

    fn each_shot(&self, mut f: impl FnMut(usize, usize, usize)) {
        for (j, &(s, e)) in self.d.runs.iter().enumerate() {
            for i in s..e {
                f(i, j, i - s);
            }
        }
    }

    /// Estimates each sensor's noise from the residuals, in two steps: a robust scale (1.4826
    /// × the median absolute residual) picks the shots that are not outliers, then the RMS of
    /// those shots' residuals, corrected for the unknowns fitted, is the noise. The median alone
    /// would underrate the noise when it is not spread evenly over the three axes, as the
    /// pointing scatter of real shots is not.
    pub fn estimate_noise(&mut self, v: &Vars) {
        let count = self.d.g.len();
        let mut abs: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
        let mut ss = vec![[0.0f64; 2]; count];
        self.each_shot(|i, j, _| {
            let e = self.raw_residual(v, i, j);
            for (k, x) in e.iter().enumerate() {
                abs[k / 3].push(x.abs());
                ss[i][k / 3] += x * x;
            }
        });
        // Degrees of freedom per sensor: G loses the rolls, the groups' clinos and its own
        // coefficients; M the groups' azimuths, the dip and its own coefficients.
        let n = count as f64;
        let groups = self.d.runs.len() as f64;
        let nl = if self.settings.nonlinear { 3.0 } else { 0.0 };
        let used = [n - 1.0 + groups + 12.0 + nl, groups + 1.0 + 12.0];
        for (s, list) in abs.iter_mut().enumerate() {
            list.sort_by(f64::total_cmp);
            let robust = (1.4826 * list[list.len() / 2]).max(MIN_SIGMA);
            let cut = self.settings.outlier_threshold * robust * robust;
            let inliers: Vec<f64> = ss.iter().map(|x| x[s]).filter(|&x| x <= cut).collect();
            let k = inliers.len() as f64;
            let dof = (3.0 * k - used[s] * k / n).max(1.0);
            self.sigma[s] = (inliers.iter().sum::<f64>() / dof).sqrt().max(MIN_SIGMA);
        }
    }

    fn fixed(&self, p: usize) -> bool {
        (!self.settings.nonlinear || self.freeze_nl) && p >= NL
    }

    /// Residuals of shot i divided by the noise.
    fn scaled_residual(&self, v: &Vars, i: usize, j: usize) -> [f64; 6] {
        let mut e = self.raw_residual(v, i, j);
        for (k, x) in e.iter_mut().enumerate() {
            *x /= self.sigma[k / 3];
        }
        e
    }

    /// The robust cost `½ Σ f² ρ((e/f)²)`.
    pub fn cost(&self, v: &Vars) -> f64 {
        let f2 = self.settings.f_scale * self.settings.f_scale;
        let loss = self.settings.loss;
        let mut c = 0.0;
        self.each_shot(|i, j, _| {
            for e in self.scaled_residual(v, i, j) {
                c += 0.5 * f2 * loss.rho(e * e / f2);
            }
        });
        c
    }

    /// Per-shot figures: the larger of the G and M squared normalised residuals, and the
    /// smallest robust weight of the six residuals.
    pub fn shot_figures(&self, v: &Vars) -> (Vec<f64>, Vec<f64>) {
        let f2 = self.settings.f_scale * self.settings.f_scale;
        let mut chi = vec![0.0; self.d.g.len()];
        let mut w = vec![1.0; self.d.g.len()];
        self.each_shot(|i, j, _| {
            let e = self.scaled_residual(v, i, j);
            let cg: f64 = e[..3].iter().map(|x| x * x).sum();
            let cm: f64 = e[3..].iter().map(|x| x * x).sum();
            chi[i] = cg.max(cm);
            w[i] = e
                .iter()
                .map(|x| self.settings.loss.weight(x * x / f2))
                .fold(1.0, f64::min);
        });
        (chi, w)
    }

    /// Builds the normal equations; `weights` gives each shot's weight override (the bound uses
    /// 0 or 1 and no robust weights), else the robust weights are used.
    pub fn normal(&self, v: &Vars, plain: Option<&[bool]>) -> Normal {
        let f2 = self.settings.f_scale * self.settings.f_scale;
        let mut nrm = Normal {
            a: SMatrix::zeros(),
            b: SVector::zeros(),
            c: self
                .d
                .runs
                .iter()
                .map(|&(s, e)| DMatrix::zeros(2 + e - s, 2 + e - s))
                .collect(),
            bc: self
                .d
                .runs
                .iter()
                .map(|&(s, e)| DMatrix::zeros(P, 2 + e - s))
                .collect(),
            bl: self
                .d
                .runs
                .iter()
                .map(|&(s, e)| DVector::zeros(2 + e - s))
                .collect(),
        };
        self.each_shot(|i, j, k| {
            let f = frame(v.az[j], v.cl[j], v.roll[i], v.c.dip);
            let sm = shot_model(&v.c, &f);
            let e = self.scaled_residual(v, i, j);
            let loc = [0, 1, 2 + k];
            // Each row of the calibration Jacobian has five non-zero columns (row_columns):
            // accumulate only those.
            for (r, &er) in e.iter().enumerate() {
                let w = match plain {
                    Some(inl) => f64::from(u8::from(inl[i])),
                    None => self.settings.loss.weight(er * er / f2),
                };
                if w == 0.0 {
                    continue;
                }
                // Jacobian of the scaled residual: −(FV/σ)·∂pred.
                let s = -FV / self.sigma[r / 3];
                let cols = row_columns(r);
                let jc: [f64; 5] = std::array::from_fn(|a| s * sm.jc[(r, cols[a])]);
                let jl: [f64; 3] = std::array::from_fn(|l| s * sm.jl[(r, l)]);
                let we = w * er;
                for a in 0..5 {
                    let wa = w * jc[a];
                    for b in 0..5 {
                        nrm.a[(cols[a], cols[b])] += wa * jc[b];
                    }
                    nrm.b[cols[a]] += jc[a] * we;
                    for l in 0..3 {
                        nrm.bc[j][(cols[a], loc[l])] += wa * jl[l];
                    }
                }
                for l in 0..3 {
                    let wl = w * jl[l];
                    for m in 0..3 {
                        nrm.c[j][(loc[l], loc[m])] += wl * jl[m];
                    }
                    nrm.bl[j][loc[l]] += jl[l] * we;
                }
            }
        });
        nrm
    }

    /// Solves the damped step `(H + λ·diag H)·δ = −g` by eliminating the local unknowns.
    /// Returns the calibration step and each run's local step, or `None` if singular.
    pub fn step(&self, nrm: &Normal, lambda: f64) -> Option<(SVector<f64, P>, Vec<DVector<f64>>)> {
        let mut a = nrm.a;
        let mut rhs = -nrm.b;
        for p in 0..P {
            if self.fixed(p) {
                a.row_mut(p).fill(0.0);
                a.column_mut(p).fill(0.0);
                a[(p, p)] = 1.0;
                rhs[p] = 0.0;
            } else {
                a[(p, p)] += lambda * a[(p, p)].max(1e-12);
            }
        }
        let mut s = DMatrix::from_iterator(P, P, a.iter().copied());
        let mut r = DVector::from_iterator(P, rhs.iter().copied());
        let mut cinvs = Vec::with_capacity(nrm.c.len());
        for (j, c) in nrm.c.iter().enumerate() {
            let mut cd = c.clone();
            for q in 0..cd.nrows() {
                cd[(q, q)] += lambda * cd[(q, q)].max(1e-12);
            }
            // The first fitted shot's roll is the gauge: held fixed.
            if j == 0 {
                cd.row_mut(2).fill(0.0);
                cd.column_mut(2).fill(0.0);
                cd[(2, 2)] = 1.0;
            }
            let mut bc = nrm.bc[j].clone();
            let mut bl = nrm.bl[j].clone();
            if j == 0 {
                bc.column_mut(2).fill(0.0);
                bl[2] = 0.0;
            }
            for p in 0..P {
                if self.fixed(p) {
                    bc.row_mut(p).fill(0.0);
                }
            }
            let cinv = cd.cholesky().map(|ch| ch.inverse())?;
            let bcinv = &bc * &cinv;
            s -= &bcinv * bc.transpose();
            r += &bcinv * &bl;
            cinvs.push((cinv, bc, bl));
        }
        let dtheta = match s.clone().cholesky() {
            Some(ch) => ch.solve(&r),
            None => s.lu().solve(&r)?,
        };
        let mut locals = Vec::with_capacity(cinvs.len());
        for (cinv, bc, bl) in &cinvs {
            locals.push(cinv * (-(bl) - bc.transpose() * &dtheta));
        }
        let mut dt = SVector::<f64, P>::zeros();
        dt.copy_from_slice(dtheta.as_slice());
        Some((dt, locals))
    }

    fn apply(&self, v: &Vars, dt: &SVector<f64, P>, locals: &[DVector<f64>]) -> Vars {
        let mut p = v.c.to_vec();
        for (x, d) in p.iter_mut().zip(dt.iter()) {
            *x += d;
        }
        let mut out = Vars {
            c: Inverse::from_vec(&p),
            az: v.az.clone(),
            cl: v.cl.clone(),
            roll: v.roll.clone(),
        };
        for (j, (&(s, e), dl)) in self.d.runs.iter().zip(locals).enumerate() {
            out.az[j] += dl[0];
            out.cl[j] += dl[1];
            for i in s..e {
                out.roll[i] += dl[2 + i - s];
            }
        }
        out
    }

    /// Levenberg-Marquardt to convergence from `v`, in place.
    pub fn minimise(&self, v: &mut Vars) -> Outcome {
        let mut cost = self.cost(v);
        let mut lambda = 1e-4;
        let mut it = 0;
        let mut converged = false;
        while it < self.settings.max_iterations {
            it += 1;
            let nrm = self.normal(v, None);
            let gnorm = nrm.b.amax();
            if gnorm < 1e-10 {
                converged = true;
                break;
            }
            let mut accepted = false;
            while lambda < 1e10 {
                let Some((dt, locals)) = self.step(&nrm, lambda) else {
                    lambda *= 10.0;
                    continue;
                };
                let trial = self.apply(v, &dt, &locals);
                let c = self.cost(&trial);
                if c.is_finite() && c <= cost {
                    let small = dt.amax() < 1e-12 && locals.iter().all(|l| l.amax() < 1e-12);
                    let rel = (cost - c) / cost.max(1e-300);
                    *v = trial;
                    cost = c;
                    lambda = (lambda / 10.0).max(1e-12);
                    accepted = true;
                    if rel < 1e-10 || small {
                        converged = true;
                    }
                    break;
                }
                lambda *= 4.0;
            }
            if !accepted {
                // No step lowers the cost: a minimum to working precision.
                converged = true;
            }
            if converged {
                break;
            }
        }
        Outcome {
            iterations: it,
            converged,
            cost,
        }
    }
}
