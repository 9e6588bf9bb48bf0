//! Groups: assignment by policy and the contiguous runs the fit uses (`calibration.md` §2).

use crate::error::Error;
use crate::shot::{Shot, Status};

/// A grouping policy (`calibration.md` §2.1, §2.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// TopoDroid's "four at a time": every four shots form a group.
    Four,
    /// PocketTopo's "only first 16": four groups of four, then every shot its own group.
    First16,
}

/// Fewest usable shots a policy assigns groups to.
pub const MIN_TO_GROUP: usize = 4;

/// Assigns groups by `policy` as TopoDroid's `doComputeGroups` does (`calibration.md` §2.2),
/// from the beginning: deleted shots keep their group; every other shot, negative groups
/// included, is counted in order; a G-zero shot gets group 0 but still takes its slot.
///
/// Returns the new group of every shot.
pub fn assign(shots: &[Shot], policy: Policy) -> Result<Vec<i32>, Error> {
    let usable = shots.iter().filter(|s| s.status == Status::Normal).count();
    if usable < MIN_TO_GROUP {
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
            Policy::Four => cnt.is_multiple_of(4),
            Policy::First16 => cnt.is_multiple_of(4) || cnt >= 16,
        };
        if next {
            group += 1;
        }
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
    fn too_few_to_group() {
        let shots: Vec<Shot> = (0..3).map(|_| shot(1)).collect();
        assert!(matches!(
            assign(&shots, Policy::Four),
            Err(Error::TooFewToGroup { found: 3, .. })
        ));
    }
}
