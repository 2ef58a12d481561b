//! The `process` pipeline of dgkf: reads an MCAP log, turns it into epochs (the hardware DG's
//! records or the software DG), estimates (forward Kalman filter, RTS smoother) and writes the
//! output MCAP and the report. The CLI (`src/main.rs`) only parses flags and calls in.

pub mod config;
pub mod pipeline;
pub mod tape;

pub use config::{Config, Settings};
pub use pipeline::{process, ProcessError, ProcessOptions, Report};

/// The tool's version.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
