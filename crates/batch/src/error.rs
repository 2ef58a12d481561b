//! The batch's errors: what stops a batch (or a merge) before or after its logs, each naming
//! the file and the cause. A log that cannot be processed is not one of them: it is recorded in
//! the summary with its one-line error and the batch goes on.

use std::path::PathBuf;

/// Why a batch or a merge stopped (the CLI exits 2: 1 means a gate failed). An I/O cause is
/// the error's `source()`, not part of its message: print the chain (`{:#}` with anyhow) to
/// see it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BatchError {
    /// A gate's threshold is out of its range.
    #[error("{0}")]
    Gate(String),
    /// An input named on the command line does not exist.
    #[error("{}: no such file or folder", path.display())]
    MissingInput {
        /// The input as given.
        path: PathBuf,
    },
    /// Nothing to process.
    #[error("no .mcap logs among the inputs")]
    NoLogs,
    /// Two logs would be written under one name.
    #[error("{} and {} would both be written as `{name}`: rename one", first.display(), second.display())]
    NameClash {
        /// The log named first.
        first: PathBuf,
        /// The other log.
        second: PathBuf,
        /// The name both would take.
        name: String,
    },
    /// A log's output would land on an input.
    #[error("the output {} of {} would overwrite the input {}", output.display(), log.display(), input.display())]
    OverwritesInput {
        /// The output file.
        output: PathBuf,
        /// The log it belongs to.
        log: PathBuf,
        /// The input it would overwrite.
        input: PathBuf,
    },
    /// A side file (summary, JUnit, index page) cannot be written where asked.
    #[error("{0}")]
    SideFile(String),
    /// The output folder cannot be made.
    #[error("cannot make the output folder {}", path.display())]
    OutDir {
        /// The folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Writing a side file failed.
    #[error("writing {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Writing the summary to the caller's stream (stdout) failed.
    #[error("writing the output to stdout: {0}")]
    Stdout(std::io::Error),
    /// The index page of `--html` could not be written.
    #[error(transparent)]
    Index(#[from] dgkf_report::ReportError),
    /// A summary given to `merge` cannot be read.
    #[error("cannot read the summary {}", path.display())]
    ReadSummary {
        /// The summary file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A file given to `merge` is not a batch summary.
    #[error("{} is not a batch summary: {detail}", path.display())]
    NotSummary {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        detail: String,
    },
    /// The summaries given to `merge` are not every shard of one batch, each once.
    #[error("{0}")]
    Shards(String),
}
