//! Groups: assignment by policy and the contiguous runs the fit uses (`calibration.md` §2).

use nalgebra::Vector3;

use crate::angles::direction;
use crate::error::Error;
use crate::shot::{Shot, Status};

/// A grouping policy (`calibration.md` §2.1, §2.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Policy {
    /// TopoDroid's "four at a time": every four shots form a group.
    Four,
    /// PocketTopo's "only first 16": four groups of four, then every shot its own group.
    First16,
    /// By angular distance, the policy TopoDroid dropped, made to work: consecutive shots whose
    /// uncalibrated laser direction stays within `tolerance_deg` of their group's running mean
    /// direction form one group; a shot further away starts the next. The laser direction does
    /// not change with the roll, which a calibration group is made of. A shot without a
    /// direction (G-zero) gets group 0.
    Angle {
        /// Degrees, 0 to 180.
        tolerance_deg: f64,
    },
}

/// Degrees: the default tolerance of [`Policy::Angle`] (TopoDroid's group distance).
pub const DEFAULT_ANGLE_TOLERANCE_DEG: f64 = 40.0;

/// Fewest usable shots a policy assigns groups to.
pub const MIN_TO_GROUP: usize = 4;

/// Assigns groups by `policy` as TopoDroid's `doComputeGroups` does (`calibration.md` §2.2),
/// from the beginning: deleted shots keep their group; every other shot, negative groups
/// included, is counted in order; a G-zero shot gets group 0 but still takes its slot.
///
/// Returns the new group of every shot.
///
/// [`Policy::Angle`] groups any number of shots.
pub fn assign(shots: &[Shot], policy: Policy) -> Result<Vec<i32>, Error> {
    let usable = shots.iter().filter(|s| s.status == Status::Normal).count();
    if usable < MIN_TO_GROUP && !matches!(policy, Policy::Angle { .. }) {
        return Err(Error::TooFewToGroup {
            found: usable,
            needed: MIN_TO_GROUP,
        });
    }
    Ok(assign_from(shots, policy, None))
}

/// Assigns groups by `policy` from shot `start` on (`calibration.md` §2.3): the start shot keeps
/// its group, which continues for the next three counted shots; later shots are renumbered.
/// With `start = None` it assigns from the beginning. Shots before `start` keep their groups.
#[must_use]
pub fn assign_from(shots: &[Shot], policy: Policy, start: Option<usize>) -> Vec<i32> {
    if let Policy::Angle { tolerance_deg } = policy {
        return assign_by_angle(shots, tolerance_deg, start);
    }
    let mut groups: Vec<i32> = shots.iter().map(|s| s.group).collect();
    let (mut group, mut cnt, first) = match start {
        None => (1, 0u32, 0),
        Some(i) if i < shots.len() => (shots[i].group, 1, i + 1),
        Some(_) => return groups,
    };
    for (k, s) in shots.iter().enumerate().skip(first) {
        if s.status != Status::Normal {
            continue;
        }
        groups[k] = if s.flags().g_zero { 0 } else { group };
        cnt += 1;
        let next = match policy {
            Policy::Four | Policy::Angle { .. } => cnt.is_multiple_of(4),
            Policy::First16 => cnt.is_multiple_of(4) || cnt >= 16,
        };
        if next {
            group += 1;
        }
    }
    groups
}

/// The uncalibrated laser direction of a shot's first sensor set, `None` where undefined.
fn laser_direction(s: &Shot) -> Option<Vector3<f64>> {
    let d = direction(&s.first.g, &s.first.m).into_inner();
    d.iter().all(|x| x.is_finite()).then_some(d)
}

/// Degrees between `u` and `v`; 0 when either is zero.
fn angle_deg(u: &Vector3<f64>, v: &Vector3<f64>) -> f64 {
    let (nu, nv) = (u.norm(), v.norm());
    if nu == 0.0 || nv == 0.0 {
        return 0.0;
    }
    (u.dot(v) / (nu * nv)).clamp(-1.0, 1.0).acos().to_degrees()
}

/// [`Policy::Angle`]: from the beginning (groups from 1), or from `start`, which keeps its
/// group; the running mean then starts from the members of its run up to it.
fn assign_by_angle(shots: &[Shot], tolerance_deg: f64, start: Option<usize>) -> Vec<i32> {
    let mut groups: Vec<i32> = shots.iter().map(|s| s.group).collect();
    let dirs: Vec<Option<Vector3<f64>>> = shots.iter().map(laser_direction).collect();
    let kept = |i: usize| shots[i].status != Status::Normal;
    let (mut group, first, mut total) = match start {
        None => (1, 0, None),
        Some(i) if i < shots.len() => {
            let run = runs(&groups, |k| !kept(k) && dirs[k].is_some())
                .into_iter()
                .find(|r| r.contains(&i));
            let total = match run {
                Some(r) => r
                    .iter()
                    .filter(|&&k| k <= i)
                    .filter_map(|&k| dirs[k])
                    .reduce(|a, b| a + b),
                None => dirs[i],
            };
            (groups[i], i + 1, total)
        }
        Some(_) => return groups,
    };
    for k in first..shots.len() {
        if kept(k) {
            continue;
        }
        let Some(d) = dirs[k] else {
            groups[k] = 0;
            continue;
        };
        if total.is_some_and(|t| angle_deg(&t, &d) > tolerance_deg) {
            group += 1;
            total = None;
        }
        groups[k] = group;
        total = Some(total.map_or(d, |t| t + d));
    }
    groups
}

/// The groups as the fit sees them (`calibration.md` §2.4): runs of shots that share a positive
/// group number, contiguous in shot order; shots with group ≤ 0 between members do not break a run,
/// and a number that comes back after another positive group starts a new run.
///
/// `in_fit[i]` says whether shot `i` takes part. Returns each run's member indices, in order.
#[must_use]
pub fn runs(groups: &[i32], in_fit: impl Fn(usize) -> bool) -> Vec<Vec<usize>> {
    let mut out: Vec<Vec<usize>> = Vec::new();
    let mut current: Option<i32> = None;
    for (i, &g) in groups.iter().enumerate() {
        if g <= 0 || !in_fit(i) {
            continue;
        }
        if current == Some(g) {
            if let Some(last) = out.last_mut() {
                last.push(i);
            }
        } else {
            out.push(vec![i]);
            current = Some(g);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shot::Reading;

    fn shot(group: i32) -> Shot {
        Shot {
            first: Reading::from_raw([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
            group,
            ..Shot::default()
        }
    }

    #[test]
    fn four_and_first16() {
        let shots: Vec<Shot> = (0..24).map(|_| shot(-3)).collect();
        let four = assign(&shots, Policy::Four).unwrap();
        assert_eq!(&four[..9], &[1, 1, 1, 1, 2, 2, 2, 2, 3]);
        assert_eq!(four[23], 6);
        let p = assign(&shots, Policy::First16).unwrap();
        assert_eq!(&p[12..20], &[4, 4, 4, 4, 5, 6, 7, 8]);
    }

    #[test]
    fn g_zero_takes_a_slot_and_deleted_keep_their_group() {
        let mut shots: Vec<Shot> = (0..8).map(|_| shot(9)).collect();
        shots[1].first.g = nalgebra::Vector3::zeros();
        shots[2].status = Status::Deleted;
        let g = assign(&shots, Policy::Four).unwrap();
        assert_eq!(g, vec![1, 0, 9, 1, 1, 2, 2, 2]);
    }

    #[test]
    fn renumber_from_a_shot() {
        let mut shots: Vec<Shot> = (0..10).map(|_| shot(1)).collect();
        shots[3].group = 7;
        let g = assign_from(&shots, Policy::Four, Some(3));
        assert_eq!(g, vec![1, 1, 1, 7, 7, 7, 7, 8, 8, 8]);
    }

    #[test]
    fn runs_are_contiguous() {
        let groups = [1, 0, 1, 2, 2, -1, 2, 1, 1, 3];
        let r = runs(&groups, |_| true);
        assert_eq!(r, vec![vec![0, 2], vec![3, 4, 6], vec![7, 8], vec![9]]);
        let r = runs(&groups, |i| i != 0);
        assert_eq!(r[0], vec![2]);
    }

    #[test]
    fn angle_groups_by_the_running_mean_and_ignore_the_roll() {
        // Directions 0, 25, 50, 75 and 100 degrees in azimuth, level, at several rolls; the
        // third is 37.5 from the mean of the first two, the fourth 52.5 from that of three.
        let shots: Vec<Shot> = [0f64, 25., 50., 75., 100.]
            .iter()
            .enumerate()
            .map(|(k, az)| {
                let (a, r) = (az.to_radians(), (90.0 * k as f64).to_radians());
                let rot = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), a)
                    * nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), r);
                let g = rot.inverse() * Vector3::new(0.0, 0.0, 16000.0);
                let m = rot.inverse() * Vector3::new(8000.0, 0.0, 14000.0);
                Shot {
                    first: Reading { g, m },
                    ..Shot::default()
                }
            })
            .collect();
        let at = |t: f64| assign(&shots, Policy::Angle { tolerance_deg: t }).unwrap();
        assert_eq!(at(40.0), vec![1, 1, 1, 2, 2]);
        assert_eq!(at(20.0), vec![1, 2, 3, 4, 5]);
        assert_eq!(at(180.0), vec![1; 5]);
        let mut more = shots.clone();
        more[3].group = 7;
        let from = assign_from(
            &more,
            Policy::Angle {
                tolerance_deg: 40.0,
            },
            Some(3),
        );
        assert_eq!(from, vec![0, 0, 0, 7, 7]);
    }

    #[test]
    fn too_few_to_group() {
        let shots: Vec<Shot> = (0..3).map(|_| shot(1)).collect();
        assert!(matches!(
            assign(&shots, Policy::Four),
            Err(Error::TooFewToGroup { found: 3, .. })
        ));
    }
}
