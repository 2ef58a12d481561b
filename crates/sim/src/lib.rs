//! Synthetic directional-gyro logs with known truth.
//!
//! The truth error state follows the dg9 model of MODEL.md (or, with a physical integrator, its
//! consistent form) with the exact discretisation, propagated at `internal_substeps` per DG
//! record (60 Hz by default) and started from a draw of the prior; the DG outputs are
//! `heading = true + gamma`, `accel = g·beta + dan_c + dan_r + noise`, and the integrator output
//! is the seed's projection idealisation `v_N cos γ − v_E sin γ + dv_n` (or its linearisation,
//! or a physical integrator's `v_N + dv_n`); the GNSS velocity is the true velocity plus white
//! noise with a per-record sigma. An optional feedback
//! `u = k ∘ x_true[beta, gamma, dv_n]` is applied and recorded in each `/dg` record's control.
#![deny(missing_docs)]

mod device;
mod dg;
pub mod imu;
pub mod px4;
pub mod rng;
mod scenario;

pub use dg::{simulate, SimStats};
pub use scenario::{Integrator, Scenario, BUILT_IN};

/// Errors of the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// Unknown built-in scenario and no such file.
    #[error("scenario `{0}` is neither a built-in ({1}) nor a readable file")]
    UnknownScenario(String, String),
    /// Bad scenario file.
    #[error("{path}: {message}")]
    BadScenario {
        /// File.
        path: String,
        /// Problem.
        message: String,
    },
    /// Writing failed.
    #[error(transparent)]
    Write(#[from] dgkf_writer::WriteError),
    /// Discretisation failed.
    #[error(transparent)]
    Filter(#[from] dgkf_filter::FilterError),
    /// The px4 transcoding of a simulated log failed.
    #[error(transparent)]
    Px4(#[from] Box<px4::Px4Error>),
}

/// A (TOML) error message on one line.
pub(crate) fn one_line(e: &impl std::fmt::Display) -> String {
    e.to_string()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}
