//! The engine's one error type.

/// Everything the engine refuses to compute, with the value that made it refuse.
///
/// Not converging is not an error: it is a [`crate::Termination`] of a result.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Fewer shots are usable (status normal, group not negative) than the algorithm needs.
    #[error("too few calibration shots: {found} usable, at least {needed} needed")]
    TooFewShots {
        /// Usable shots found.
        found: usize,
        /// Shots needed.
        needed: usize,
    },
    /// Fewer usable shots carry a positive group than the algorithm needs.
    #[error(
        "not enough shots with a group: {found} with a positive group, at least {needed} needed"
    )]
    TooFewGrouped {
        /// Shots with a positive group found.
        found: usize,
        /// Shots needed.
        needed: usize,
    },
    /// A raw reading is not a finite number.
    #[error("shot {index}: reading {value} is not a finite number")]
    NonFiniteReading {
        /// 0-based shot index.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A coefficient block does not have 52 (or 104) bytes.
    #[error("a coefficient block has 52 bytes per sensor set, got {len}")]
    BlockLength {
        /// The length that was given.
        len: usize,
    },
    /// Arrays that describe the same shots have different lengths.
    #[error("{what}: expected {expected} entries, got {found}")]
    LengthMismatch {
        /// Which array.
        what: &'static str,
        /// Entries expected.
        expected: usize,
        /// Entries found.
        found: usize,
    },
    /// A grouping policy needs more shots than there are.
    #[error("grouping needs at least {needed} usable shots, found {found}")]
    TooFewToGroup {
        /// Usable shots found.
        found: usize,
        /// Shots needed.
        needed: usize,
    },
    /// A matrix the algorithm must invert is singular: the shots do not span enough directions.
    #[error("the {what} is singular: the shots do not cover enough directions")]
    Singular {
        /// Which matrix.
        what: &'static str,
    },
    /// The shots admit no finite calibration (for example G parallel to M in every shot), or
    /// the fit of them came out non-finite.
    #[error("degenerate input: {what}")]
    Degenerate {
        /// What is degenerate.
        what: &'static str,
    },
}
