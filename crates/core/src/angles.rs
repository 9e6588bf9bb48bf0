//! Azimuth, clino and roll from G and M (`calibration.md` §4.5).
//!
//! Frame: X is the laser axis. A perfect device with orientation
//! `R = Rz(azimuth)·Ry(clino)·Rx(roll)` in north-east-down world axes reads `g = Rᵀ·(0, 0, 1)` and
//! `m = Rᵀ·(cos δ, 0, sin δ)`, δ the dip; these functions invert that.

use nalgebra::{Unit, Vector3};
use std::f64::consts::TAU;

/// Azimuth, clino and roll of the laser axis, in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Angles {
    /// Azimuth, clockwise from north, in [0, 2π).
    pub azimuth: f64,
    /// Clino, positive when the laser points up, in [−π/2, π/2].
    pub clino: f64,
    /// Roll about the laser axis, in [0, 2π).
    pub roll: f64,
}

fn wrap_tau(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w >= TAU {
        0.0
    } else {
        w
    }
}

/// The laser axis's components north, west and down, and the unit down vector, in the device frame.
#[must_use]
#[inline]
fn laser_nwd(g: &Vector3<f64>, m: &Vector3<f64>) -> (f64, f64, f64, Vector3<f64>) {
    let gu = g.normalize();
    let mu = m.normalize();
    let w = mu.cross(&gu).normalize();
    let n = gu.cross(&w).normalize();
    (n.x, w.x, gu.x, gu)
}

/// Azimuth, clino and roll from G and M in the device frame (scaled or not).
#[must_use]
pub fn angles(g: &Vector3<f64>, m: &Vector3<f64>) -> Angles {
    let (e_n, e_w, e_d, gu) = laser_nwd(g, m);
    Angles {
        azimuth: wrap_tau((-e_w).atan2(e_n)),
        clino: -e_d.atan2(e_n.hypot(e_w)),
        roll: wrap_tau(gu.y.atan2(gu.z)),
    }
}

/// The unit vector `U(b, c) = (cos c·cos b, cos c·sin b, sin c)` of an azimuth and clino.
#[must_use]
#[inline]
pub fn unit_of(azimuth: f64, clino: f64) -> Vector3<f64> {
    let (sb, cb) = azimuth.sin_cos();
    let (sc, cc) = clino.sin_cos();
    Vector3::new(cc * cb, cc * sb, sc)
}

/// The laser direction from G and M as `U(azimuth, clino)` (north, east, up), without the
/// trigonometric round trip: `(e_N, −e_W, −e_D)` normalised.
#[must_use]
#[inline]
pub fn direction(g: &Vector3<f64>, m: &Vector3<f64>) -> Unit<Vector3<f64>> {
    let (e_n, e_w, e_d, _) = laser_nwd(g, m);
    Unit::new_normalize(Vector3::new(e_n, -e_w, -e_d))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;
    use proptest::prelude::*;

    fn reading(az: f64, cl: f64, roll: f64, dip: f64) -> (Vector3<f64>, Vector3<f64>) {
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), az)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), cl)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), roll);
        let rt = r.inverse();
        (
            rt * Vector3::new(0.0, 0.0, 1.0),
            rt * Vector3::new(dip.cos(), 0.0, dip.sin()),
        )
    }

    fn ang_diff(a: f64, b: f64) -> f64 {
        let d = (a - b).rem_euclid(TAU);
        d.min(TAU - d)
    }

    #[test]
    fn level_north() {
        let (g, m) = reading(0.0, 0.0, 0.0, 1.0);
        let a = angles(&g, &m);
        assert!(a.azimuth.abs() < 1e-12 && a.clino.abs() < 1e-12 && a.roll.abs() < 1e-12);
    }

    proptest! {
        // Ry(+θ) tilts X upward in NED axes (z down), so a positive clino is Ry(+clino).
        #[test]
        fn frame_round_trip(az in 0.0..TAU, cl in -1.5f64..1.5, roll in 0.0..TAU, dip in 0.3f64..1.3) {
            let (g, m) = reading(az, cl, roll, dip);
            let a = angles(&g, &m);
            prop_assert!(ang_diff(a.azimuth, az) < 1e-9);
            prop_assert!((a.clino - cl).abs() < 1e-9);
            prop_assert!(ang_diff(a.roll, roll) < 1e-9);
            let d = direction(&g, &m);
            prop_assert!((d.into_inner() - unit_of(a.azimuth, a.clino)).norm() < 1e-9);
        }
    }
}
