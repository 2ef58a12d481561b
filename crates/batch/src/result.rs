//! What became of each log: its typed result as the summary records it, and the counts —
//! the vocabulary the summary, the JUnit XML and the worker pool share.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// What became of one log.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Processed (or up to date), every gate passed.
    Ok,
    /// Processed, but a gate failed.
    GateFailed,
    /// Not processed: its error says why.
    Error,
}

impl Status {
    /// As the summary writes it.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::GateFailed => "gate_failed",
            Status::Error => "error",
        }
    }
}

/// One log's entry in the summary (fields in the summary's alphabetical key order).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LogResult {
    /// Why it could not be processed (one line: the error and its causes).
    pub error: Option<String>,
    /// The gates it failed, each naming the value and the threshold.
    #[serde(default)]
    pub gates_failed: Vec<String>,
    /// The input as listed.
    #[serde(default)]
    pub input: String,
    /// Its name in the batch (path below the inputs' common folder, without `.mcap`).
    pub name: String,
    /// Its output MCAP (none when it could not be processed).
    pub output: Option<String>,
    /// Its run report as `dgkf process` wrote it (none when it could not be processed).
    pub report: Option<Value>,
    /// What became of it.
    pub status: Status,
    /// The output was up to date and not made again (summaries before it was recorded lack
    /// it: read as false).
    #[serde(default)]
    pub up_to_date: bool,
    /// Its wall time in this batch (listing to report), s.
    #[serde(default)]
    pub wall_time_s: f64,
}

/// How many logs ended each way.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    /// Not processed.
    pub error: usize,
    /// A gate failed.
    pub gate_failed: usize,
    /// Processed, gates passed.
    pub ok: usize,
}
