//! dgkf's batch engine: many logs in one call — one output MCAP and one report per input, a
//! summary JSON over all of them, gates a CI system can read (exit status, JUnit XML), the
//! logs processed in parallel, shards of a job array and their merge.
//!
//! The stages, each a module:
//! - [`listing`]: the inputs → the logs (folders listed, each file once) and their names;
//! - [`plan`]: the options → a checked [`Plan`] (no output on an input, side files writable,
//!   the [`shard`]'s share taken);
//! - [`run`]: a pool of workers over `dgkf_engine::process`, reusing up-to-date outputs
//!   ([`fresh`]), judging each report by the [`gates`], reporting [`Progress`];
//! - [`summary`]: the typed [`Summary`] of the logs' [`result`]s, its text and exit status,
//!   with [`junit`];
//!   [`merge`] joins the shards' summaries into the one an unsharded batch writes.
//!
//! ```no_run
//! use dgkf_batch::{BatchOptions, Plan, Quiet};
//! let plan = Plan::new(BatchOptions {
//!     inputs: vec!["logs".into()],
//!     out_dir: "out".into(),
//!     ..BatchOptions::default()
//! })?;
//! let settings = dgkf_engine::Config::default().settings("default configuration")?;
//! let summary = dgkf_batch::run(&plan, &settings, &Quiet)?;
//! std::process::exit(summary.exit_code().into());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![deny(missing_docs)]

pub mod error;
pub mod files;
pub mod fresh;
pub mod gates;
pub mod junit;
pub mod listing;
pub mod merge;
pub mod plan;
pub mod result;
pub mod run;
pub mod shard;
pub mod summary;

pub use error::BatchError;
pub use gates::Gates;
pub use listing::Log;
pub use merge::merge;
pub use plan::{BatchOptions, Plan};
pub use result::{Counts, LogResult, Status};
pub use run::{run, Progress, Quiet};
pub use shard::Shard;
pub use summary::Summary;
