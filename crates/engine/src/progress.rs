//! Progress of a run on stderr.

use std::path::Path;

/// Progress of a run on stderr — only when stderr is a terminal (batch jobs and CI logs get
/// nothing): the bytes of the input read, then the smoothing phase. Cleared when dropped.
pub(crate) struct Progress(pub(crate) indicatif::ProgressBar);

impl Progress {
    pub(crate) fn new(input: &Path, len: u64, shown: bool) -> Self {
        use std::io::IsTerminal;
        if !shown || !std::io::stderr().is_terminal() {
            return Progress(indicatif::ProgressBar::hidden());
        }
        let bar = indicatif::ProgressBar::new(len);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{msg} [{bar:30}] {bytes}/{total_bytes} ({eta})",
        ) {
            bar.set_style(style.progress_chars("=> "));
        }
        let name = input.file_name().unwrap_or_default().to_string_lossy();
        bar.set_message(format!("dgkf: reading {name}"));
        Progress(bar)
    }
    pub(crate) fn phase(&self, what: &str) {
        self.0.set_message(format!("dgkf: {what}"));
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.0.finish_and_clear();
    }
}
