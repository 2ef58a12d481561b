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

use std::io::Write;
use std::path::{Path, PathBuf};

use dgkf_writer::{atomic, AtomicFile, WriteError};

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
        epochs: d.forward.seen(),
    })
}

/// Every figure a page can have, by name (`--svg-dir` writes `NAME.svg`).
pub const FIGURE_NAMES: [&str; 7] = [
    "heading",
    "correction",
    "innovations",
    "nis",
    "gnss",
    "track",
    "truth",
];

/// A report's files, opened under temporary names before anything is read (so a page that
/// cannot be written fails first, and a failed run leaves none of them): the page and, with
/// an SVG folder, a file per figure. [`Pending::finish`] renders and commits them together.
pub struct Pending {
    page: AtomicFile,
    svgs: Vec<(&'static str, AtomicFile)>,
}

impl Pending {
    /// Opens `page` (and `svg_dir/NAME.svg` per figure), refusing any that is one of
    /// `inputs`, another of them, a link or not a regular file.
    pub fn create(
        page: &Path,
        svg_dir: Option<&Path>,
        inputs: &[&Path],
    ) -> Result<Pending, ReportError> {
        let refuse = |path: &Path, reason: String| {
            ReportError::Write(WriteError::Refused {
                path: path.to_path_buf(),
                reason,
            })
        };
        atomic::check_output(page, inputs)?;
        let mut svg_paths = Vec::new();
        if let Some(dir) = svg_dir {
            if atomic::same_file(dir, page) {
                return Err(refuse(dir, "is also the page (--svg-dir)".into()));
            }
            if dir.exists() && !dir.is_dir() {
                return Err(refuse(dir, "is not a folder (--svg-dir)".into()));
            }
            for name in FIGURE_NAMES {
                let path = dir.join(format!("{name}.svg"));
                atomic::check_output(&path, inputs)?;
                if atomic::same_file(&path, page) {
                    return Err(refuse(&path, "is also the page".into()));
                }
                svg_paths.push((name, path));
            }
        }
        let page = AtomicFile::create(page)?;
        if let Some(dir) = svg_dir {
            std::fs::create_dir_all(dir).map_err(|source| WriteError::Io {
                path: dir.to_path_buf(),
                source,
            })?;
        }
        let svgs = svg_paths
            .into_iter()
            .map(|(name, path)| Ok((name, AtomicFile::create(path)?)))
            .collect::<Result<Vec<_>, WriteError>>()?;
        Ok(Pending { page, svgs })
    }

    /// Renders the report of the output MCAP `input` into the opened files and commits them
    /// (a figure the page does not have leaves no file).
    pub fn finish(self, input: &Path) -> Result<Report, ReportError> {
        let report = render(input)?;
        let Pending { mut page, svgs } = self;
        let io = |path: &Path, source| WriteError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut keep = Vec::new();
        for (name, mut file) in svgs {
            if let Some(f) = report.figures.iter().find(|f| f.name == name) {
                file.write_all(f.svg.as_bytes())
                    .map_err(|e| io(file.path(), e))?;
                keep.push(file);
            }
        }
        page.write_all(report.html.as_bytes())
            .map_err(|e| io(page.path(), e))?;
        for f in keep {
            f.commit()?;
        }
        page.commit()?;
        Ok(report)
    }
}

/// Renders the report of `input` and writes it to `output`, and each figure to
/// `svg_dir/<name>.svg` when given: all under temporary names until the page is made.
pub fn write(input: &Path, output: &Path, svg_dir: Option<&Path>) -> Result<Report, ReportError> {
    Pending::create(output, svg_dir, &[input])?.finish(input)
}
