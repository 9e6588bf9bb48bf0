//! What the maximum-likelihood fit works on: the fitted shots and the unknowns.

use nalgebra::Vector3;

use super::model::Inverse;

/// The fitted shots, scaled, in run order.
pub(crate) struct Data {
    pub g: Vec<Vector3<f64>>,
    pub m: Vec<Vector3<f64>>,
    /// `(start, end)` of each run.
    pub runs: Vec<(usize, usize)>,
    /// Shot index of each fitted shot.
    pub index: Vec<usize>,
}

/// The unknowns.
#[derive(Debug, Clone)]
pub(crate) struct Vars {
    pub c: Inverse,
    pub az: Vec<f64>,
    pub cl: Vec<f64>,
    pub roll: Vec<f64>,
}
