//! dgkf's QC report: a processed output MCAP read back (streamed) into one self-contained
//! HTML page — heading raw / forward / smoothed, the heading correction with its ±σ band,
//! innovations and NIS against the χ² bound and the gate, the GNSS accounting, the track,
//! and the error against the truth where the log has one — as inline SVG drawn by plotters,
//! with no network access, no script and no framework. Each figure can also be written as
//! its own SVG file (`dgkf report --svg-dir`), for docs.
#![deny(missing_docs)]

pub mod data;
pub mod html;
pub mod plot;

use std::path::{Path, PathBuf};

pub use html::{write_index, IndexEntry};
pub use plot::Figure;

/// Errors while making a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The output MCAP could not be read.
    #[error(transparent)]
    Read(#[from] dgkf_reader::ReadError),
    /// The file has no `/dgkf/forward/heading` messages.
    #[error("{path}: not a dgkf output: it has no /dgkf/forward/heading messages (dgkf report reads what dgkf process wrote)")]
    NotAnOutput {
        /// The file.
        path: PathBuf,
    },
    /// A dgkf message that does not parse.
    #[error(
        "{path}: topic {topic}: the message at log time {log_time_s:.3} s does not parse: {detail}"
    )]
    Message {
        /// The file.
        path: PathBuf,
        /// Its topic.
        topic: String,
        /// Its log time, s.
        log_time_s: f64,
        /// What is wrong.
        detail: String,
    },
    /// A figure could not be drawn.
    #[error("{path}: drawing the figures: {detail}")]
    Plot {
        /// The file.
        path: PathBuf,
        /// The plotting library's error.
        detail: String,
    },
    /// The page or a figure could not be written.
    #[error(transparent)]
    Write(#[from] dgkf_writer::WriteError),
}

/// A rendered report.
#[derive(Clone, Debug)]
pub struct Report {
    /// The HTML page.
    pub html: String,
    /// Its figures (also inline in the page).
    pub figures: Vec<Figure>,
    /// Forward epochs in the output.
    pub epochs: u64,
}

/// Reads the output MCAP at `input` and renders its report.
pub fn render(input: &Path) -> Result<Report, ReportError> {
    let d = data::read(input)?;
    let figures = plot::figures(&d).map_err(|detail| ReportError::Plot {
        path: input.to_path_buf(),
        detail,
    })?;
    let html = html::page(input, &d, &figures);
    Ok(Report {
        html,
        figures,
        epochs: d.forward.messages,
    })
}

/// Renders the report of `input` and writes it to `output` (atomically), and each figure
/// to `svg_dir/<name>.svg` when given.
pub fn write(input: &Path, output: &Path, svg_dir: Option<&Path>) -> Result<Report, ReportError> {
    dgkf_writer::atomic::check_output(output, &[input])?;
    let report = render(input)?;
    if let Some(dir) = svg_dir {
        std::fs::create_dir_all(dir).map_err(|source| dgkf_writer::WriteError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        for f in &report.figures {
            dgkf_writer::atomic::write_all(dir.join(format!("{}.svg", f.name)), f.svg.as_bytes())?;
        }
    }
    dgkf_writer::atomic::write_all(output, report.html.as_bytes())?;
    Ok(report)
}
