//! The measurement model of the maximum-likelihood fit (`beyond.md` §3): what a shot of known
//! orientation reads under a calibration, and the derivatives of that reading.
//!
//! The calibration is held inverted, which makes the model linear in it: `g + D(g)·n = Bg·ĝ + cg`
//! and `m = Bm·m̂ + cm` (g, m scaled by 1/24000), with `Bg = aG⁻¹`, `cg = −aG⁻¹·bG`, and the same
//! for M. `ĝ = Rᵀ·(0, 0, 1)` and `m̂ = Rᵀ·(cos δ, 0, sin δ)` for the orientation
//! `R = Rz(azimuth)·Ry(clino)·Rx(roll)` and the dip δ (`calibration.md` §4.5).

use nalgebra::{Matrix3, SMatrix, Vector3};

use crate::coeff::Coefficients;

/// Number of calibration parameters: Bg (9, row-major), cg (3), Bm (9), cm (3), dip, n (3).
pub const P: usize = 28;
/// Offset of cg in the parameter vector.
pub const CG: usize = 9;
/// Offset of Bm.
pub const BM: usize = 12;
/// Offset of cm.
pub const CM: usize = 21;
/// Index of the dip.
pub const DIP: usize = 24;
/// Offset of the non-linear terms n.
pub const NL: usize = 25;

/// The calibration in the inverted form, with the dip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inverse {
    /// `aG⁻¹`.
    pub bg: Matrix3<f64>,
    /// `−aG⁻¹·bG`.
    pub cg: Vector3<f64>,
    /// `aM⁻¹`.
    pub bm: Matrix3<f64>,
    /// `−aM⁻¹·bM`.
    pub cm: Vector3<f64>,
    /// Magnetic dip, radians.
    pub dip: f64,
    /// Non-linear G terms.
    pub n: Vector3<f64>,
}

impl Inverse {
    /// The inverted form of coefficients, or `None` if a matrix is singular.
    #[must_use]
    pub fn from_coefficients(c: &Coefficients, dip: f64) -> Option<Self> {
        let bg = c.a_g.try_inverse()?;
        let bm = c.a_m.try_inverse()?;
        Some(Self {
            bg,
            cg: -(bg * c.b_g),
            bm,
            cm: -(bm * c.b_m),
            dip,
            n: c.n_l,
        })
    }

    /// Back to coefficients, or `None` if a matrix is singular.
    #[must_use]
    pub fn to_coefficients(&self) -> Option<Coefficients> {
        let a_g = self.bg.try_inverse()?;
        let a_m = self.bm.try_inverse()?;
        Some(Coefficients {
            a_g,
            b_g: -(a_g * self.cg),
            a_m,
            b_m: -(a_m * self.cm),
            n_l: self.n,
        })
    }

    /// The parameter vector.
    #[must_use]
    pub fn to_vec(&self) -> [f64; P] {
        let mut p = [0.0; P];
        for k in 0..3 {
            for l in 0..3 {
                p[3 * k + l] = self.bg[(k, l)];
                p[BM + 3 * k + l] = self.bm[(k, l)];
            }
            p[CG + k] = self.cg[k];
            p[CM + k] = self.cm[k];
            p[NL + k] = self.n[k];
        }
        p[DIP] = self.dip;
        p
    }

    /// From a parameter vector.
    #[must_use]
    pub fn from_vec(p: &[f64; P]) -> Self {
        Self {
            bg: Matrix3::from_fn(|k, l| p[3 * k + l]),
            cg: Vector3::new(p[CG], p[CG + 1], p[CG + 2]),
            bm: Matrix3::from_fn(|k, l| p[BM + 3 * k + l]),
            cm: Vector3::new(p[CM], p[CM + 1], p[CM + 2]),
            dip: p[DIP],
            n: Vector3::new(p[NL], p[NL + 1], p[NL + 2]),
        }
    }
}

/// Unit gravity and field in the device frame for an orientation, with their derivatives with
/// respect to azimuth, clino and roll (columns), and of m̂ with respect to the dip.
#[derive(Debug, Clone, Copy)]
pub struct Frame {
    /// ĝ.
    pub g: Vector3<f64>,
    /// m̂.
    pub m: Vector3<f64>,
    /// ∂ĝ/∂(azimuth, clino, roll).
    pub dg: Matrix3<f64>,
    /// ∂m̂/∂(azimuth, clino, roll).
    pub dm: Matrix3<f64>,
    /// ∂m̂/∂dip.
    pub dm_dip: Vector3<f64>,
}

/// `Ry(c)ᵀ·v`.
fn ry_t(c: (f64, f64), v: &Vector3<f64>) -> Vector3<f64> {
    let (s, co) = c;
    Vector3::new(co * v.x - s * v.z, v.y, s * v.x + co * v.z)
}

/// `Rx(ρ)ᵀ·v`.
fn rx_t(r: (f64, f64), v: &Vector3<f64>) -> Vector3<f64> {
    let (s, co) = r;
    Vector3::new(v.x, co * v.y + s * v.z, -s * v.y + co * v.z)
}

/// ĝ and m̂ of an orientation (radians), with derivatives.
#[must_use]
pub fn frame(azimuth: f64, clino: f64, roll: f64, dip: f64) -> Frame {
    let (sa, ca) = azimuth.sin_cos();
    let sc = clino.sin_cos();
    let sr = roll.sin_cos();
    let (sd, cd) = dip.sin_cos();
    let w = Vector3::new(ca * cd, -sa * cd, sd);
    let dw_da = Vector3::new(-sa * cd, -ca * cd, 0.0);
    let dw_dd = Vector3::new(-ca * sd, sa * sd, cd);
    let y = ry_t(sc, &w);
    let dy_dc = Vector3::new(-sc.0 * w.x - sc.1 * w.z, 0.0, sc.1 * w.x - sc.0 * w.z);
    let m = rx_t(sr, &y);
    let dm_dr = Vector3::new(0.0, -sr.0 * y.y + sr.1 * y.z, -sr.1 * y.y - sr.0 * y.z);
    let dm_da = rx_t(sr, &ry_t(sc, &dw_da));
    let dm_dc = rx_t(sr, &dy_dc);
    let dm_dip = rx_t(sr, &ry_t(sc, &dw_dd));
    let (s_c, c_c) = sc;
    let (s_r, c_r) = sr;
    let g = Vector3::new(-s_c, s_r * c_c, c_r * c_c);
    let dg_dc = Vector3::new(-c_c, -s_r * s_c, -c_r * s_c);
    let dg_dr = Vector3::new(0.0, c_r * c_c, -s_r * c_c);
    Frame {
        g,
        m,
        dg: Matrix3::from_columns(&[Vector3::zeros(), dg_dc, dg_dr]),
        dm: Matrix3::from_columns(&[dm_da, dm_dc, dm_dr]),
        dm_dip,
    }
}

/// Solves `g + n·(g² − ½) = u` for g, one component; returns g, ∂g/∂u and ∂g/∂n.
#[must_use]
#[inline]
pub fn unwarp(u: f64, n: f64) -> (f64, f64, f64) {
    let q = u + 0.5 * n;
    let disc = (1.0 + 4.0 * n * q).max(0.0);
    let g = 2.0 * q / (1.0 + disc.sqrt());
    let d = 1.0 / (1.0 + 2.0 * n * g);
    (g, d, -(g * g - 0.5) * d)
}

/// Predicted scaled readings (g, m) of an orientation under a calibration.
#[must_use]
pub fn predict(c: &Inverse, f: &Frame) -> (Vector3<f64>, Vector3<f64>) {
    let u = c.bg * f.g + c.cg;
    let g = Vector3::from_fn(|k, _| unwarp(u[k], c.n[k]).0);
    (g, c.bm * f.m + c.cm)
}

/// The predicted readings of one shot and their derivatives: rows gx gy gz mx my mz; `jc` with
/// respect to the calibration parameters, `jl` with respect to azimuth, clino and roll.
#[derive(Debug, Clone)]
pub struct ShotModel {
    /// Predicted scaled g then m.
    pub pred: [f64; 6],
    /// ∂pred/∂calibration.
    pub jc: SMatrix<f64, 6, P>,
    /// ∂pred/∂(azimuth, clino, roll).
    pub jl: SMatrix<f64, 6, 3>,
}

/// The columns of the calibration parameters that row `r` of [`ShotModel::jc`] can be non-zero
/// in: a G row k depends on row k of Bg, cg_k and n_k; an M row k on row k of Bm, cm_k and the dip.
#[must_use]
pub fn row_columns(r: usize) -> [usize; 5] {
    if r < 3 {
        [3 * r, 3 * r + 1, 3 * r + 2, CG + r, NL + r]
    } else {
        let k = r - 3;
        [BM + 3 * k, BM + 3 * k + 1, BM + 3 * k + 2, CM + k, DIP]
    }
}

/// Prediction and derivatives of one shot.
#[must_use]
pub fn shot_model(c: &Inverse, f: &Frame) -> ShotModel {
    let mut jc = SMatrix::<f64, 6, P>::zeros();
    let mut jl = SMatrix::<f64, 6, 3>::zeros();
    let mut pred = [0.0; 6];
    let u = c.bg * f.g + c.cg;
    let bdg = c.bg * f.dg;
    for k in 0..3 {
        let (g, du, dn) = unwarp(u[k], c.n[k]);
        pred[k] = g;
        for l in 0..3 {
            jc[(k, 3 * k + l)] = du * f.g[l];
            jl[(k, l)] = du * bdg[(k, l)];
        }
        jc[(k, CG + k)] = du;
        jc[(k, NL + k)] = dn;
    }
    let m = c.bm * f.m + c.cm;
    let bdm = c.bm * f.dm;
    let bdip = c.bm * f.dm_dip;
    for k in 0..3 {
        pred[3 + k] = m[k];
        for l in 0..3 {
            jc[(3 + k, BM + 3 * k + l)] = f.m[l];
            jl[(3 + k, l)] = bdm[(k, l)];
        }
        jc[(3 + k, CM + k)] = 1.0;
        jc[(3 + k, DIP)] = bdip[k];
    }
    ShotModel { pred, jc, jl }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::angles::angles;
    use proptest::prelude::*;

    fn calib() -> Inverse {
        Inverse {
            bg: Matrix3::new(0.58, 0.01, -0.02, 0.005, 0.59, 0.01, -0.01, 0.012, 0.57),
            cg: Vector3::new(0.03, -0.02, 0.01),
            bm: Matrix3::new(0.78, 0.02, 0.01, -0.03, 0.8, 0.02, 0.01, -0.02, 0.77),
            cm: Vector3::new(-0.04, 0.02, 0.05),
            dip: 1.1,
            n: Vector3::new(0.02, -0.015, 0.01),
        }
    }

    #[test]
    fn frame_matches_the_angle_convention() {
        let f = frame(0.7, 0.3, 2.0, 1.1);
        let a = angles(&f.g, &f.m);
        assert!((a.azimuth - 0.7).abs() < 1e-12 && (a.clino - 0.3).abs() < 1e-12);
        assert!((a.roll - 2.0).abs() < 1e-12);
        assert!((f.g.dot(&f.m) - 1.1f64.sin()).abs() < 1e-12);
    }

    #[test]
    fn unwarp_inverts_the_warp() {
        for (u, n) in [(0.6, 0.02), (-0.6, -0.03), (0.1, 0.0), (0.9, 0.04)] {
            let (g, du, dn) = unwarp(u, n);
            assert!((g + n * (g * g - 0.5) - u).abs() < 1e-14);
            let h = 1e-7;
            assert!(((unwarp(u + h, n).0 - unwarp(u - h, n).0) / (2.0 * h) - du).abs() < 1e-7);
            assert!(((unwarp(u, n + h).0 - unwarp(u, n - h).0) / (2.0 * h) - dn).abs() < 1e-7);
        }
    }

    proptest! {
        /// The analytic derivatives agree with central differences.
        #[test]
        fn jacobian_matches_differences(az in 0.0f64..6.2, cl in -1.5f64..1.5, roll in 0.0f64..6.2) {
            let c = calib();
            let f = frame(az, cl, roll, c.dip);
            let sm = shot_model(&c, &f);
            let h = 1e-6;
            let p = c.to_vec();
            for j in 0..P {
                let mut a = p;
                let mut b = p;
                a[j] += h;
                b[j] -= h;
                let (ca, cb) = (Inverse::from_vec(&a), Inverse::from_vec(&b));
                let (ga, ma) = predict(&ca, &frame(az, cl, roll, ca.dip));
                let (gb, mb) = predict(&cb, &frame(az, cl, roll, cb.dip));
                for k in 0..3 {
                    prop_assert!(((ga[k] - gb[k]) / (2.0 * h) - sm.jc[(k, j)]).abs() < 1e-6);
                    prop_assert!(((ma[k] - mb[k]) / (2.0 * h) - sm.jc[(3 + k, j)]).abs() < 1e-6);
                }
            }
            let loc = [az, cl, roll];
            for j in 0..3 {
                let mut a = loc;
                let mut b = loc;
                a[j] += h;
                b[j] -= h;
                let (ga, ma) = predict(&c, &frame(a[0], a[1], a[2], c.dip));
                let (gb, mb) = predict(&c, &frame(b[0], b[1], b[2], c.dip));
                for k in 0..3 {
                    prop_assert!(((ga[k] - gb[k]) / (2.0 * h) - sm.jl[(k, j)]).abs() < 1e-6);
                    prop_assert!(((ma[k] - mb[k]) / (2.0 * h) - sm.jl[(3 + k, j)]).abs() < 1e-6);
                }
            }
        }
    }
}
