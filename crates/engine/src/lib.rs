//! The `process` pipeline of dgkf: reads an MCAP log, turns it into epochs (the hardware DG's
//! records or the software DG), estimates (forward Kalman filter, RTS smoother) and writes the
//! output MCAP and the report. The CLI (`src/main.rs`) only parses flags and calls in.

pub mod calibrate;
mod channel;
pub mod config;
mod epochs;
mod error;
mod estimate;
pub mod observability;
mod process;
mod progress;
mod read;
pub mod report;
pub mod tape;
mod write;

pub use config::{Config, Settings};
pub use error::ProcessError;
pub use process::{check_outputs, process, ProcessOptions};
pub use report::Report;

/// The tool's version.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
