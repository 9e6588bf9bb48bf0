//! # distoxcal-core
//!
//! The calibration engine of distoxcal, for cave-survey instruments of the DistoX family.
//!
//! A DistoX measures gravity `g` with an accelerometer and the magnetic field `m` with a
//! magnetometer, each in raw 16-bit counts. A calibration maps them to the true directions in the
//! device frame (X along the laser):
//!
//! ```text
//! G = aG·(g + D(g)·nL) + bG        M = aM·m + bM        (g, m scaled by 1/24000)
//! ```
//!
//! with `D(g) = diag(gx² − ½, gy² − ½, gz² − ½)` and `nL = 0` for a linear calibration. Shots are
//! taken in groups: one direction at several rolls. Beat Heeb's algorithm ([`heeb`]) finds the
//! coefficients that make each group agree on one direction and every shot on one magnetic dip.
//!
//! The crate is pure: no files, no sockets. Module by module it follows the specification of
//! TopoDroid's calibration (`calibration.md`): [`shot`] (§1), [`grouping`] (§2), [`heeb`] (§3.1),
//! [`coeff`] (§4.1, §4.2), [`angles`] (§4.5).
//!
//! ```
//! use distoxcal_core::{calibrate_heeb, HeebSettings, Reading, Shot};
//! use nalgebra::{Rotation3, Vector3};
//!
//! // A perfect instrument: 14 directions at 4 rolls, dip 60 degrees.
//! let dip = 60f64.to_radians();
//! let mut shots = Vec::new();
//! for (k, (az, cl)) in [(0., 0.), (90., 0.), (180., 0.), (270., 0.), (45., 45.), (135., 45.),
//!     (225., 45.), (315., 45.), (45., -45.), (135., -45.), (225., -45.), (315., -45.),
//!     (0., 88.), (0., -88.)].iter().enumerate() {
//!     for roll in [0f64, 90., 180., 270.] {
//!         let r = Rotation3::from_axis_angle(&Vector3::z_axis(), f64::to_radians(*az))
//!             * Rotation3::from_axis_angle(&Vector3::y_axis(), f64::to_radians(*cl))
//!             * Rotation3::from_axis_angle(&Vector3::x_axis(), (roll + 7.0 * k as f64).to_radians());
//!         let g = r.inverse() * Vector3::new(0.0, 0.0, 14000.0);
//!         let m = r.inverse() * Vector3::new(dip.cos(), 0.0, dip.sin()) * 19000.0;
//!         shots.push(Shot { first: Reading { g, m }, group: k as i32 + 1, ..Shot::default() });
//!     }
//! }
//! let report = calibrate_heeb(&shots, 1, &HeebSettings::default()).unwrap();
//! assert!(report.termination.is_success());
//! assert!((report.figures.dip_deg - 60.0).abs() < 1e-6);
//! assert!(report.figures.max_error_deg < 1e-6);
//! let block = report.coefficients.to_block();
//! assert_eq!(block.len(), 52);
//! ```

#![deny(missing_docs)]

pub mod angles;
pub mod checks;
pub mod coeff;
pub mod coverage;
pub mod crossval;
mod error;
pub mod figures;
pub mod fit;
pub mod geometry;
pub mod grouping;
pub mod heeb;
mod lanes;
pub mod min;
pub mod ml;
pub mod shot;
pub mod termination;
pub mod validate;

pub use angles::{angles as angles_of, direction, unit_of, Angles};
pub use coeff::{Coefficients, BLOCK_LEN};
pub use error::Error;
pub use grouping::Policy;
pub use heeb::{calibrate as calibrate_heeb, HeebReport, HeebSettings};
pub use shot::{decode_word, Reading, Shot, ShotFlags, Status, FM, FN, FV, MIN_SHOTS};
pub use termination::Termination;
