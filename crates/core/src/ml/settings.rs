//! The settings of the maximum-likelihood fit: its robust loss and its limits.

/// A robust loss `ρ(z)` of the squared scaled residual `z = (r / f_scale)²` (scipy's names).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Loss {
    /// Plain least squares.
    Linear,
    /// `2(√(1 + z) − 1)`.
    SoftL1,
    /// `z` up to 1, then `2√z − 1`.
    Huber,
    /// `ln(1 + z)`.
    Cauchy,
}

impl Loss {
    /// `ρ(z)`.
    #[must_use]
    pub fn rho(self, z: f64) -> f64 {
        match self {
            Self::Linear => z,
            Self::SoftL1 => 2.0 * ((1.0 + z).sqrt() - 1.0),
            Self::Huber => {
                if z <= 1.0 {
                    z
                } else {
                    2.0 * z.sqrt() - 1.0
                }
            }
            Self::Cauchy => z.ln_1p(),
        }
    }

    /// `ρ'(z)`: the weight of a residual in the reweighted least squares.
    #[must_use]
    pub fn weight(self, z: f64) -> f64 {
        match self {
            Self::Linear => 1.0,
            Self::SoftL1 => 1.0 / (1.0 + z).sqrt(),
            Self::Huber => {
                if z <= 1.0 {
                    1.0
                } else {
                    1.0 / z.sqrt()
                }
            }
            Self::Cauchy => 1.0 / (1.0 + z),
        }
    }
}

/// Settings of the maximum-likelihood fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MlSettings {
    /// Fit Heeb's quadratic G term too.
    pub nonlinear: bool,
    /// Robust loss.
    pub loss: Loss,
    /// Residual scale of the loss, in units of the estimated noise level.
    pub f_scale: f64,
    /// Iteration limit of each Levenberg-Marquardt stage.
    pub max_iterations: u32,
    /// A shot is named an outlier when the squared normalised residual of its G or its M
    /// reading (three components) exceeds this; 25 is a chance of about 1.4e-5 for clean data.
    pub outlier_threshold: f64,
    /// Compute the Cramér-Rao bound.
    pub bound: bool,
}

impl Default for MlSettings {
    fn default() -> Self {
        Self {
            nonlinear: false,
            loss: Loss::SoftL1,
            f_scale: 3.0,
            max_iterations: 100,
            outlier_threshold: 25.0,
            bound: true,
        }
    }
}

impl MlSettings {
    /// Chooses the non-linear model.
    #[must_use]
    pub fn with_nonlinear(mut self, nonlinear: bool) -> Self {
        self.nonlinear = nonlinear;
        self
    }

    /// Sets the robust loss and its scale.
    #[must_use]
    pub fn with_loss(mut self, loss: Loss, f_scale: f64) -> Self {
        self.loss = loss;
        self.f_scale = f_scale;
        self
    }

    /// Sets the iteration limit.
    #[must_use]
    pub fn with_max_iterations(mut self, max_iterations: u32) -> Self {
        self.max_iterations = max_iterations;
        self
    }

    /// Sets whether to compute the bound.
    #[must_use]
    pub fn with_bound(mut self, bound: bool) -> Self {
        self.bound = bound;
        self
    }
}
