//! Calibration shots: raw readings, group, status and flags (`calibration.md` §1.1, §1.2).

use nalgebra::Vector3;

/// Scale of raw G and M readings and of the offset coefficients (`FV`).
pub const FV: f64 = 24000.0;
/// Scale of the matrix coefficients (`FM` = 2^14).
pub const FM: f64 = 16384.0;
/// Scale of the non-linear coefficients (`FN`).
pub const FN: f64 = 2796.0;
/// A reading whose absolute value reaches this is at the 16-bit limit: saturated.
pub const SATURATION: f64 = 32767.0;
/// Fewest usable shots, and fewest grouped shots, a calibration needs.
pub const MIN_SHOTS: usize = 16;

/// Decodes a 16-bit word as TopoDroid does (`calibration.md` §1.1): a value above 32768 becomes
/// negative; 0x8000 stays +32768, the saturation marker.
#[must_use]
pub fn decode_word(u: u16) -> i32 {
    let v = i32::from(u);
    if v > 32768 {
        v - 65536
    } else {
        v
    }
}

/// Whether a shot takes part in calibrations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Status {
    /// A normal shot.
    #[default]
    Normal,
    /// Deleted, recoverably: kept, but left out of every computation.
    Deleted,
}

/// One sensor set's reading: G and M in raw counts.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reading {
    /// Accelerometer, raw counts.
    pub g: Vector3<f64>,
    /// Magnetometer, raw counts.
    pub m: Vector3<f64>,
}

impl Reading {
    /// A reading from the six raw counts `gx gy gz mx my mz`.
    #[must_use]
    pub fn from_raw(raw: [f64; 6]) -> Self {
        Self {
            g: Vector3::new(raw[0], raw[1], raw[2]),
            m: Vector3::new(raw[3], raw[4], raw[5]),
        }
    }

    /// G scaled by 1/[`FV`].
    #[must_use]
    pub fn g_scaled(&self) -> Vector3<f64> {
        self.g / FV
    }

    /// M scaled by 1/[`FV`].
    #[must_use]
    pub fn m_scaled(&self) -> Vector3<f64> {
        self.m / FV
    }

    /// Any G or M component at the 16-bit limits (|value| >= 32767). This covers TopoDroid's own
    /// test (an M component of +32768) and also catches saturated G and negative limits.
    #[must_use]
    pub fn is_saturated(&self) -> bool {
        self.g
            .iter()
            .chain(self.m.iter())
            .any(|v| v.abs() >= SATURATION)
    }

    /// All three G components are zero.
    #[must_use]
    pub fn is_g_zero(&self) -> bool {
        self.g.iter().all(|&v| v == 0.0)
    }
}

/// A calibration shot: one or two sensor sets, a group and a status.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Shot {
    /// The first (or only) sensor set.
    pub first: Reading,
    /// The second sensor set, on instruments that have one (Cavway X1).
    pub second: Option<Reading>,
    /// Group: > 0 in the fit, 0 not used, < 0 excluded (`calibration.md` §2.4).
    pub group: i32,
    /// Normal or deleted.
    pub status: Status,
}

impl Shot {
    /// Whether the shot is fitted: normal status and a positive group.
    #[must_use]
    pub fn in_fit(&self) -> bool {
        self.status == Status::Normal && self.group > 0
    }

    /// Whether the shot is usable at all: normal status and a group that is not negative.
    #[must_use]
    pub fn usable(&self) -> bool {
        self.status == Status::Normal && self.group >= 0
    }

    /// The shot's flags.
    #[must_use]
    pub fn flags(&self) -> ShotFlags {
        let second_sat = self.second.is_some_and(|r| r.is_saturated());
        // With two sensor sets a shot is G-zero only if both sets read zero G.
        let g_zero = self.first.is_g_zero() && self.second.is_none_or(|r| r.is_g_zero());
        ShotFlags {
            saturated: self.first.is_saturated() || second_sat,
            g_zero,
        }
    }

    /// The reading of sensor set `set` (1 or 2), if the shot has it.
    #[must_use]
    pub fn reading(&self, set: u8) -> Option<&Reading> {
        match set {
            1 => Some(&self.first),
            2 => self.second.as_ref(),
            _ => None,
        }
    }
}

/// Per-shot warnings. Flagged shots stay in the fit, as in TopoDroid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ShotFlags {
    /// A G or M reading at the 16-bit limits.
    pub saturated: bool,
    /// G reads (0, 0, 0).
    pub g_zero: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decode_word_follows_topodroid() {
        assert_eq!(decode_word(0), 0);
        assert_eq!(decode_word(0x7fff), 32767);
        assert_eq!(decode_word(0x8000), 32768);
        assert_eq!(decode_word(0x8001), -32767);
        assert_eq!(decode_word(0xffff), -1);
    }

    #[test]
    fn saturation_at_either_limit() {
        let r = Reading::from_raw([32767.0, 0.0, 0.0, 1.0, 2.0, 3.0]);
        assert!(r.is_saturated());
        let r = Reading::from_raw([1.0, 0.0, 0.0, 1.0, -32767.0, 3.0]);
        assert!(r.is_saturated());
        let r = Reading::from_raw([32766.0, 0.0, 0.0, 1.0, -32766.0, 3.0]);
        assert!(!r.is_saturated());
    }

    #[test]
    fn g_zero_needs_both_sets() {
        let zero = Reading::from_raw([0.0, 0.0, 0.0, 1.0, 2.0, 3.0]);
        let some = Reading::from_raw([0.0, 5.0, 0.0, 1.0, 2.0, 3.0]);
        let s = Shot {
            first: zero,
            ..Shot::default()
        };
        assert!(s.flags().g_zero);
        let s = Shot {
            first: zero,
            second: Some(some),
            ..Shot::default()
        };
        assert!(!s.flags().g_zero);
    }
}
