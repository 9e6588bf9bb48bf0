//! The geometry shared by the algorithms and their figures (`calibration.md` §3.1.3, §3.1.7):
//! turning a G–M pair about the laser axis onto another, the ideal pair of a group, and the
//! roll difference between G and M. Each is written once, for one shot and for lanes of shots
//! ([`crate::lanes`]).

use nalgebra::Vector3;

use crate::lanes::{add, cross, scale, unit, Real, V3};

/// Turns the pair `(vg, vm)` about the X axis onto the reference pair `(rg, rm)`, least squares
/// in the YZ plane (`calibration.md` §3.1.3, "Turn").
#[must_use]
pub fn turn(
    vg: &Vector3<f64>,
    vm: &Vector3<f64>,
    rg: &Vector3<f64>,
    rm: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let (g, m) = turned(arr(vg), arr(vm), arr(rg), arr(rm));
    (g.into(), m.into())
}

/// [`turn`] for one shot or for lanes of shots.
#[inline(always)]
pub(crate) fn turned<T: Real>(vg: V3<T>, vm: V3<T>, rg: V3<T>, rm: V3<T>) -> (V3<T>, V3<T>) {
    let s = rg[2] * vg[1] - rg[1] * vg[2] + rm[2] * vm[1] - rm[1] * vm[2];
    let c = rg[1] * vg[1] + rg[2] * vg[2] + rm[1] * vm[1] + rm[2] * vm[2];
    let r = T::splat(1.0) / (s * s + c * c).sqrt();
    let (s, c) = (s * r, c * r);
    (
        [vg[0], c * vg[1] - s * vg[2], c * vg[2] + s * vg[1]],
        [vm[0], c * vm[1] - s * vm[2], c * vm[2] + s * vm[1]],
    )
}

/// The ideal unit pair for summed G and M, with the G–M angle whose sine and cosine are `s`, `c`
/// (`calibration.md` §3.1.3, "Opt").
#[must_use]
pub fn opt(gs: &Vector3<f64>, ms: &Vector3<f64>, s: f64, c: f64) -> (Vector3<f64>, Vector3<f64>) {
    let (g, m) = ideal(arr(gs), arr(ms), s, c);
    (g.into(), m.into())
}

/// The components of `v`.
fn arr(v: &Vector3<f64>) -> V3<f64> {
    [v.x, v.y, v.z]
}

/// [`opt`] for one run or for lanes of runs.
#[inline(always)]
pub(crate) fn ideal<T: Real>(gs: V3<T>, ms: V3<T>, s: T, c: T) -> (V3<T>, V3<T>) {
    let n = unit(cross(gs, ms));
    let g = unit(add(add(scale(c, ms), scale(s, cross(ms, n))), gs));
    let m = add(scale(c, g), scale(s, cross(n, g)));
    (g, m)
}

/// The roll about the laser axis from `v0` to `v` (§3.1.7) as a plane vector `(x, y)`:
/// TopoDroid's roll is `atan2(y, x)` in degrees, mapped to [0, 360).
fn roll_vector(v0: &Vector3<f64>, v: &Vector3<f64>) -> (f64, f64) {
    (v0.y * v.y + v0.z * v.z, v0.y * v.z - v0.z * v.y)
}

/// Whether the roll of plane vector `(x, y)` lies in [180, 360), that is `atan2(y, x) < 0` or
/// `= ±π`.
fn lower_half((x, y): (f64, f64)) -> bool {
    y < 0.0 || (y == 0.0 && x < 0.0)
}

/// TopoDroid's `roll_G − roll_M` (§3.1.7), both rolls in [0, 360), from their plane vectors,
/// with one `atan2`: the difference is, modulo 360°, the angle `δ` of `z_G·conj(z_M)`, in
/// [−180°, 180°]; it is `δ` itself when both rolls lie in the same half of the circle, and
/// otherwise `δ − 360°` or `δ + 360°` as the sign of the true difference requires.
fn roll_gap(zg: (f64, f64), zm: (f64, f64)) -> f64 {
    let (xg, yg) = zg;
    let (xm, ym) = zm;
    let d = (yg * xm - xg * ym).atan2(xg * xm + yg * ym).to_degrees();
    match (lower_half(zg), lower_half(zm)) {
        (false, true) if d > 0.0 => d - 360.0,
        (true, false) if d < 0.0 => d + 360.0,
        _ => d,
    }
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
    roll_difference_by(ends, |i| (big_g[i], big_m[i]))
}

/// [`roll_difference`] with shot `i`'s G and M given by `gm(i)`.
pub(crate) fn roll_difference_by(
    ends: &[usize],
    gm: impl Fn(usize) -> (Vector3<f64>, Vector3<f64>),
) -> (Option<f64>, Option<f64>) {
    let (mut fixed, mut raw, mut count) = (0.0, 0.0, 0usize);
    let mut start = 0;
    for &end in ends {
        let (g0, m0) = gm(start);
        for i in start + 1..end {
            let (g, m) = gm(i);
            let x = roll_gap(roll_vector(&g0, &g), roll_vector(&m0, &m)).abs();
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn roll_gap_on_the_axes() {
        let (e, n, w, s) = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0));
        for (zg, zm, want) in [
            (e, e, 0.0),
            (n, e, 90.0),
            (e, n, -90.0),
            (w, e, 180.0),
            (e, w, -180.0),
            (s, e, 270.0),
            (e, s, -270.0),
            (s, n, 180.0),
            (n, s, -180.0),
            (w, s, -90.0),
            ((1.0, -1e-300), e, 360.0),
        ] {
            assert_eq!(roll_gap(zg, zm), want, "{zg:?} {zm:?}");
        }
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

    proptest! {
        #[test]
        fn roll_gap_is_the_difference_of_the_rolls(
            ag in -3.2f64..3.2, am in -3.2f64..3.2, rg in 0.1f64..10.0, rm in 0.1f64..10.0,
        ) {
            // TopoDroid's two rolls, each in [0, 360).
            let roll = |(x, y): (f64, f64)| {
                let r = y.atan2(x).to_degrees();
                if r < 0.0 { r + 360.0 } else { r }
            };
            let (zg, zm) = ((rg * ag.cos(), rg * ag.sin()), (rm * am.cos(), rm * am.sin()));
            let want = roll(zg) - roll(zm);
            // Away from the wrap at 0°, where a rounding flips a roll by 360°.
            prop_assume!(roll(zg).min(360.0 - roll(zg)) > 1e-6);
            prop_assume!(roll(zm).min(360.0 - roll(zm)) > 1e-6);
            prop_assert!((roll_gap(zg, zm) - want).abs() < 1e-9, "{} {}", roll_gap(zg, zm), want);
        }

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
