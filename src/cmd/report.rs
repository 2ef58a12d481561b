//! `dgkf report`.

use std::path::{Path, PathBuf};

use dgkf_report::ReportError;
use dgkf_writer::WriteError;

use crate::{input_err, Failure};

/// The flags of `dgkf report`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A dgkf output MCAP (what `dgkf process` wrote).
    pub input: PathBuf,
    /// The HTML page (default: the input's name with .html, beside it).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Also write each figure as DIR/<name>.svg.
    #[arg(long, value_name = "DIR")]
    pub svg_dir: Option<PathBuf>,
}

pub(crate) fn default_output(input: &Path) -> PathBuf {
    input.with_extension("html")
}

/// A refused output path is a usage error; anything else a failure of the run.
pub(crate) fn failure(e: ReportError) -> Failure {
    match e {
        ReportError::Write(WriteError::Refused { .. }) => Failure::Usage(e.into()),
        e => input_err(e.into()),
    }
}

pub fn run(args: Args) -> Result<(), Failure> {
    let Args {
        input,
        output,
        svg_dir,
    } = args;
    let output = output.unwrap_or_else(|| default_output(&input));
    let report = dgkf_report::write(&input, &output, svg_dir.as_deref()).map_err(failure)?;
    wrote(&report, &output);
    Ok(())
}

/// The one line on stderr for a page written (`report`, `process --html`).
pub(crate) fn wrote(report: &dgkf_report::Report, page: &Path) {
    eprintln!(
        "dgkf: report of {} epochs ({} figures), wrote {}",
        report.epochs,
        report.figures.len(),
        page.display()
    );
}
