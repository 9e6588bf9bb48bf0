//! How an iterative fit ended: shared by every algorithm.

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
