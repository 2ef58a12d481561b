//! The batch's progress on stderr. On a terminal: a bar over the logs (done / all, the
//! estimated time left, the logs in flight), each finished log's line printed above it.
//! Elsewhere (CI logs, files): just the lines.

use dgkf_batch::{Log, LogResult, Progress, Status};

/// The bar (on a terminal) and the logs in flight.
pub(crate) struct BatchBar {
    bar: Option<indicatif::ProgressBar>,
    running: std::sync::Mutex<Vec<String>>,
}

impl BatchBar {
    pub(crate) fn new(logs: usize) -> Self {
        use std::io::IsTerminal;
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::new(logs as u64);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "dgkf batch [{bar:30}] {pos}/{len} logs ({eta} left) {msg}",
            ) {
                bar.set_style(style.progress_chars("=> "));
            }
            bar.enable_steady_tick(std::time::Duration::from_millis(200));
            bar
        });
        BatchBar {
            bar,
            running: std::sync::Mutex::new(Vec::new()),
        }
    }

    /// The names in flight, for the bar's message.
    fn show_running(&self, running: &[String]) {
        if let Some(bar) = &self.bar {
            bar.set_message(running.join(", "));
        }
    }
}

impl Progress for BatchBar {
    fn started(&self, log: &Log) {
        let mut running = self.running.lock().unwrap_or_else(|e| e.into_inner());
        running.push(log.name.clone());
        self.show_running(&running);
    }

    /// One log done: its line (above the bar on a terminal), the bar advanced.
    fn finished(&self, log: &Log, result: &LogResult, done: usize, total: usize) {
        let line = progress_line(&log.name, result, done, total);
        let mut running = self.running.lock().unwrap_or_else(|e| e.into_inner());
        running.retain(|n| *n != log.name);
        match &self.bar {
            Some(bar) => {
                bar.println(line);
                bar.inc(1);
                self.show_running(&running);
            }
            None => eprintln!("{line}"),
        }
    }

    fn all_done(&self) {
        self.clear();
    }
}

impl BatchBar {
    /// The bar cleared (the lines above it stay).
    fn clear(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

impl Drop for BatchBar {
    fn drop(&mut self) {
        self.clear();
    }
}

/// One log's progress line: `dgkf: [n/N] NAME STATUS (time)` and why it failed.
fn progress_line(name: &str, r: &LogResult, done: usize, total: usize) -> String {
    let detail = match r.status {
        Status::Error => format!(": {}", r.error.as_deref().unwrap_or("")),
        Status::GateFailed => format!(": {}", r.gates_failed.join("; ")),
        Status::Ok => String::new(),
    };
    let how = if r.up_to_date {
        " (up to date)".to_string()
    } else {
        format!(" ({:.1} s)", r.wall_time_s)
    };
    format!(
        "dgkf: [{done}/{total}] {name} {}{how}{detail}",
        r.status.as_str()
    )
}
