//! dgkf as a library: configuration and the `process` pipeline that wires the reader, the
//! filter and the writer together. The binary (`src/main.rs`) only parses flags and calls in.

pub mod config;
pub mod pipeline;
pub mod software_dg;
pub mod tape;

pub use config::{Config, Settings};
pub use pipeline::{process, ProcessError, ProcessOptions, Report};

/// The tool's version.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
