//! Running a plan: a pool of `jobs` workers takes the logs in order, each log processed by
//! `dgkf_engine::process` (or reused when up to date), its gates judged and its HTML page made;
//! then the index page, the summary and the JUnit XML. One bad log never stops the batch: its
//! error is recorded and the workers go on.

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use dgkf_engine::config::Settings;
use dgkf_engine::{process, ProcessOptions};
use serde_json::Value;

use crate::error::BatchError;
use crate::fresh::up_to_date;
use crate::listing::Log;
use crate::plan::Plan;
use crate::result::{LogResult, Status};
use crate::summary::Summary;

/// What a caller is told while a batch runs (the CLI draws its progress bar from it). Called
/// from the worker threads.
pub trait Progress: Sync {
    /// A worker took `log`.
    fn started(&self, log: &Log);
    /// `log` is done (`done` of `total` logs so far).
    fn finished(&self, log: &Log, result: &LogResult, done: usize, total: usize);
    /// Every log is done; the index page, summary and JUnit XML are written next.
    fn all_done(&self) {}
}

/// No progress reported.
#[derive(Clone, Copy, Debug, Default)]
pub struct Quiet;

impl Progress for Quiet {
    fn started(&self, _: &Log) {}
    fn finished(&self, _: &Log, _: &LogResult, _: usize, _: usize) {}
}

/// An error and its causes on one line (`error: cause: cause`), as the summary and the index
/// page record a log's.
pub(crate) fn one_line(e: &dyn std::error::Error) -> String {
    let mut line = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        line += &format!(": {c}");
        cause = c.source();
    }
    line
}

/// A log's one-line result for the index page, from its report.
pub(crate) fn summary_line(r: &Value) -> String {
    let n = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
    format!(
        "ok: {} epochs ({} coasted, {} rejected), final gamma {:.2} ± {:.2} arcmin",
        r["epochs"],
        r["gnss"]["coast_epochs"],
        r["gnss"]["rejected"],
        n(&r["final"]["gamma_arcmin"]),
        n(&r["final"]["gamma_sigma_arcmin"])
    )
}

/// Writes the HTML report of `output` into `pending`, unless an earlier run's page at `path`
/// is newer than the output (then `pending` is dropped and the page left as it is).
fn make_page(
    pending: dgkf_report::Pending,
    output: &Path,
    path: &Path,
    reused: bool,
) -> Result<(), String> {
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    if reused && modified(path).is_some() && modified(path) >= modified(output) {
        return Ok(());
    }
    pending.finish(output).map(|_| ()).map_err(|e| one_line(&e))
}

/// Processes one log of `plan` (or reuses its earlier output): its report, or its one-line
/// error, and whether it was reused.
fn one_log(
    plan: &Plan,
    settings: &Settings,
    config_toml: &str,
    log: &Log,
) -> (Result<Value, String>, bool) {
    let o = &plan.options;
    let out_dir = &o.out_dir;
    let (output, report) = (log.output(out_dir), log.report(out_dir));
    let earlier = (!o.force && log.problem.is_none())
        .then(|| up_to_date(&log.input, &output, &report, config_toml, o.smooth))
        .flatten();
    let reused = earlier.is_some();
    let mut page = None;
    let result = match &log.problem {
        Some(p) => Err(p.clone()),
        None => Ok(()),
    }
    .and_then(|()| {
        output
            .parent()
            .map_or(Ok(()), std::fs::create_dir_all)
            .map_err(|e| format!("cannot make {}: {e}", output.display()))
    })
    .and_then(|()| {
        // The page opened first: one that cannot be written fails the log before it is
        // processed, and leaves nothing.
        page = o
            .html
            .then(|| {
                dgkf_report::Pending::create(
                    &out_dir.join(log.html()),
                    None,
                    &[&log.input, &output, &report],
                )
                .map_err(|e| one_line(&e))
            })
            .transpose()?;
        Ok(())
    })
    .and_then(|()| match earlier {
        Some(r) => Ok(r),
        None => {
            let options = ProcessOptions {
                smooth: o.smooth,
                no_passthrough: false,
                strict: false,
                gnss_outages: Vec::new(),
                report: Some(report.clone()),
                no_progress: true,
                command_line: o.command_line.clone(),
            };
            // A panic is a bug, but one log's bug must not lose the batch.
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                process(&log.input, &output, settings, &options)
            }))
            .map_err(|panic| {
                let what = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                format!(
                    "{}: internal error (a bug, please report it): {what}",
                    log.input.display()
                )
            })
            .and_then(|r| {
                r.map(|r| serde_json::to_value(&r).unwrap_or(Value::Null))
                    .map_err(|e| one_line(&e))
            })
        }
    })
    .and_then(|r| {
        if let Some(p) = page.take() {
            make_page(p, &output, &out_dir.join(log.html()), reused)?;
        }
        Ok(r)
    });
    (result, reused)
}

/// Runs `plan` with `settings` on `plan.jobs` workers (at least one), telling `progress`;
/// writes the index page (`html`), the summary and the JUnit XML, and returns the summary.
/// A panic inside `process` is caught and recorded as that log's error; one elsewhere (a
/// `progress` callback, the HTML page) ends the batch.
pub fn run(
    plan: &Plan,
    settings: &Settings,
    progress: &dyn Progress,
) -> Result<Summary, BatchError> {
    let o = &plan.options;
    let logs = &plan.logs;
    let config_toml = settings.source.to_toml();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let mut results: Vec<Option<LogResult>> = (0..logs.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..plan.jobs.max(1))
            .map(|_| {
                let (next, done, config_toml) = (&next, &done, &config_toml);
                scope.spawn(move || {
                    let mut mine = Vec::new();
                    loop {
                        let index = next.fetch_add(1, Ordering::Relaxed);
                        let Some(log) = logs.get(index) else {
                            return mine;
                        };
                        let start = Instant::now();
                        progress.started(log);
                        let (result, reused) = one_log(plan, settings, config_toml, log);
                        let wall_time_s = start.elapsed().as_secs_f64();
                        let output = Some(log.output(&o.out_dir).display().to_string());
                        let base = LogResult {
                            error: None,
                            gates_failed: Vec::new(),
                            input: log.input.display().to_string(),
                            name: log.name.clone(),
                            output: None,
                            report: None,
                            status: Status::Error,
                            up_to_date: false,
                            wall_time_s,
                        };
                        let result = match result {
                            Ok(report) => {
                                let gates_failed = o.gates.failed(&report);
                                LogResult {
                                    status: if gates_failed.is_empty() {
                                        Status::Ok
                                    } else {
                                        Status::GateFailed
                                    },
                                    up_to_date: reused,
                                    gates_failed,
                                    output,
                                    report: Some(report),
                                    ..base
                                }
                            }
                            Err(e) => LogResult {
                                error: Some(e),
                                ..base
                            },
                        };
                        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                        progress.finished(log, &result, n, logs.len());
                        mine.push((index, result));
                    }
                })
            })
            .collect();
        for h in handles {
            match h.join() {
                Ok(mine) => mine.into_iter().for_each(|(i, r)| results[i] = Some(r)),
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
    });
    progress.all_done();
    // Every index was taken by exactly one worker, and the workers were joined.
    let results: Vec<LogResult> = results.into_iter().flatten().collect();
    if let Some(index) = &plan.index {
        let entries: Vec<dgkf_report::IndexEntry> = logs
            .iter()
            .zip(&results)
            .map(|(log, r)| dgkf_report::IndexEntry {
                log: log.name.clone(),
                report: (r.status != Status::Error).then(|| log.html()),
                note: match r.status {
                    Status::Error => format!("error: {}", r.error.as_deref().unwrap_or("")),
                    Status::GateFailed => format!("gate failed: {}", r.gates_failed.join("; ")),
                    Status::Ok => r
                        .report
                        .as_ref()
                        .map_or_else(|| "ok".to_string(), summary_line),
                },
                ok: r.status == Status::Ok,
            })
            .collect();
        dgkf_report::write_index(index, "dgkf batch", &entries)?;
    }
    let summary = Summary::new(results.into_iter().map(|r| (r, None)).collect(), o.shard);
    summary.write(
        Some(&plan.summary),
        o.junit.as_deref(),
        &mut std::io::sink(),
    )?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("outer")]
    struct Outer(#[source] std::io::Error);

    #[test]
    fn an_error_is_one_line_with_its_causes() {
        let e = Outer(std::io::Error::other("inner"));
        assert_eq!(one_line(&e), "outer: inner");
    }

    #[test]
    fn the_index_line_reads_the_report() {
        let r = serde_json::json!({
            "epochs": 10, "gnss": {"coast_epochs": 2, "rejected": 1},
            "final": {"gamma_arcmin": 1.234, "gamma_sigma_arcmin": 0.5},
        });
        assert_eq!(
            summary_line(&r),
            "ok: 10 epochs (2 coasted, 1 rejected), final gamma 1.23 ± 0.50 arcmin"
        );
    }
}
