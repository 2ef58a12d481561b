//! The estimation core of dgkf: error-state models, their exact discretisation, the forward
//! Kalman filter, the fixed-interval RTS smoother and observability analysis.
//!
//! No I/O happens here: callers hand in [`dgkf_core::Epoch`]s and get estimates back; the
//! smoother stores its per-epoch records on a caller-provided [`smoother::Tape`].
//!
//! ```
//! use dgkf_core::Epoch;
//! use dgkf_filter::{dg9::{Dg9, DgParams}, model::ForwardFilter};
//! let model = Dg9 { params: DgParams::default() };
//! let mut kf = ForwardFilter::new(&model, None);
//! let mut e = Epoch::at_operating_point(50.0, [0.0, 0.0], 0.1);
//! for k in 0..10 {
//!     e.time_ns = k * 100_000_000;
//!     kf.step(&e).unwrap();
//! }
//! assert!(kf.estimate().sigma()[1] < DgParams::default().initial_gamma_sigma_rad * 1.01);
//! ```
#![deny(missing_docs)]

pub mod accel;
pub mod dg15;
pub mod dg9;
pub mod disc;
pub mod gate;
pub mod ins;
pub mod kalman;
pub mod kind;
pub mod model;
pub mod observability;
pub mod smoother;

/// Errors of the estimation core.
#[derive(Debug, thiserror::Error)]
pub enum FilterError {
    /// A discretisation interval that is negative or not finite.
    #[error("bad discretisation interval dt = {dt_s} s (epochs must be time-ordered)")]
    BadInterval {
        /// The interval, s.
        dt_s: f64,
    },
    /// Epoch times that do not increase.
    #[error("epoch time {time_ns} ns does not follow the previous epoch {previous_ns} ns")]
    TimeNotIncreasing {
        /// Previous epoch, ns.
        previous_ns: i64,
        /// This epoch, ns.
        time_ns: i64,
    },
    /// A matrix that must be positive definite is not.
    #[error("{what} is not positive definite")]
    NotPositiveDefinite {
        /// Which matrix, with a hint.
        what: &'static str,
    },
    /// NaN or infinity where a number is needed.
    #[error("{what} contains NaN or infinity")]
    NonFinite {
        /// What contained it.
        what: &'static str,
    },
    /// The smoother's record storage failed.
    #[error("smoother storage")]
    Tape(#[source] smoother::TapeError),
}

/// Result type of this crate.
pub type Result<T> = std::result::Result<T, FilterError>;
