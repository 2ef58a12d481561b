//! `dgkf batch`: many logs in one call (issue 15) — one output MCAP and one report per input,
//! a summary JSON over all of them, gates a CI system can read (exit status, JUnit XML), the
//! logs processed in parallel. One bad file never stops the batch: it is recorded with its
//! one-line error.

use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use dgkf_engine::{process, ProcessOptions};
use serde_json::{json, Value};

use crate::{input_err, settings, Failure};

/// The flags of `dgkf batch`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Input MCAP logs, or folders of them (`*.mcap`).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Also look for logs in the folders' subfolders.
    #[arg(long)]
    pub recursive: bool,
    /// Folder for the outputs: `NAME.corrected.mcap` and `NAME.report.json` per log, NAME its
    /// path relative to the inputs' common folder.
    #[arg(long)]
    pub out_dir: PathBuf,
    /// Logs processed at once (default: the number of cores).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub jobs: Option<u32>,
    /// Also run the RTS smoother over each log.
    #[arg(long)]
    pub smooth: bool,
    /// TOML configuration for every log (see docs/usage.md).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write the summary JSON here (default: OUT_DIR/summary.json).
    #[arg(long)]
    pub summary: Option<PathBuf>,
    /// Write JUnit XML here: one test case per log, failed by its gates or its error.
    #[arg(long)]
    pub junit: Option<PathBuf>,
    #[command(flatten)]
    pub gates: Gates,
}

/// Pass/fail thresholds on each log's report (unset: not checked).
#[derive(Clone, Copy, Debug, Default, clap::Args)]
pub struct Gates {
    /// Fail a log whose final heading sigma (the report's `final.gamma_sigma_arcmin`) exceeds
    /// this, deg.
    #[arg(long, value_name = "DEG", allow_hyphen_values = true)]
    pub max_heading_sigma_deg: Option<f64>,
    /// Fail a log with more than this share of its GNSS updates rejected by the gate.
    #[arg(long, value_name = "FRACTION", allow_hyphen_values = true)]
    pub max_rejected_fraction: Option<f64>,
    /// Fail a log with less than this share of its epochs measured by GNSS (not coasted).
    #[arg(long, value_name = "FRACTION", allow_hyphen_values = true)]
    pub min_measured_fraction: Option<f64>,
    /// Fail a log with `/truth` whose heading RMS error (smoothed, else forward) exceeds
    /// this, arcmin.
    #[arg(long, value_name = "ARCMIN", allow_hyphen_values = true)]
    pub max_truth_rms_arcmin: Option<f64>,
}

impl Gates {
    /// Each threshold is a finite number of its range.
    fn check(&self) -> Result<(), String> {
        let fraction = |name: &str, v: Option<f64>| match v {
            Some(v) if !(0.0..=1.0).contains(&v) => {
                Err(format!("--{name} must be within 0..1, got {v}"))
            }
            _ => Ok(()),
        };
        let positive = |name: &str, v: Option<f64>| match v {
            Some(v) if !(v.is_finite() && v >= 0.0) => {
                Err(format!("--{name} must be a number >= 0, got {v}"))
            }
            _ => Ok(()),
        };
        fraction("max-rejected-fraction", self.max_rejected_fraction)?;
        fraction("min-measured-fraction", self.min_measured_fraction)?;
        positive("max-heading-sigma-deg", self.max_heading_sigma_deg)?;
        positive("max-truth-rms-arcmin", self.max_truth_rms_arcmin)
    }

    /// The gates `report` fails, each as one line naming the value and the threshold.
    pub fn failed(&self, report: &Value) -> Vec<String> {
        let num = |v: &Value| v.as_f64();
        let mut failed = Vec::new();
        if let (Some(max), Some(sigma)) = (
            self.max_heading_sigma_deg,
            num(&report["final"]["gamma_sigma_arcmin"]),
        ) {
            let deg = sigma / 60.0;
            if deg > max {
                failed.push(format!(
                    "max-heading-sigma-deg: final heading sigma {deg:.3}° > {max}°"
                ));
            }
        }
        let gnss = &report["gnss"];
        let (measured, rejected) = (num(&gnss["epochs"]), num(&gnss["rejected"]));
        if let (Some(max), Some(m), Some(r)) = (self.max_rejected_fraction, measured, rejected) {
            let share = if m + r > 0.0 { r / (m + r) } else { 0.0 };
            if share > max {
                failed.push(format!(
                    "max-rejected-fraction: {share:.4} of the GNSS updates rejected > {max}"
                ));
            }
        }
        if let (Some(min), Some(m), Some(all)) =
            (self.min_measured_fraction, measured, num(&report["epochs"]))
        {
            let share = if all > 0.0 { m / all } else { 0.0 };
            if share < min {
                failed.push(format!(
                    "min-measured-fraction: {share:.4} of the epochs measured < {min}"
                ));
            }
        }
        if let Some(max) = self.max_truth_rms_arcmin {
            let truth = &report["truth"];
            let rms = num(&truth["smoothed"]["rms_arcmin"])
                .or_else(|| num(&truth["forward"]["rms_arcmin"]));
            match rms {
                Some(rms) if rms > max => failed.push(format!(
                    "max-truth-rms-arcmin: heading RMS error {rms:.3}′ > {max}′"
                )),
                Some(_) => {}
                None => failed.push(
                    "max-truth-rms-arcmin: the log has no /truth to compare with".to_string(),
                ),
            }
        }
        failed
    }
}

/// One log of the batch.
#[derive(Clone, Debug)]
struct Log {
    input: PathBuf,
    /// Its path relative to the inputs' common folder, without `.mcap`.
    name: String,
}

/// What became of one log.
#[derive(Debug)]
struct Outcome {
    status: &'static str,
    error: Option<String>,
    gates_failed: Vec<String>,
    report: Option<Value>,
    wall_time_s: f64,
}

/// The `.mcap` files of `inputs` (folders listed, sorted, earlier outputs under `out_dir` left
/// out), each once.
fn list(inputs: &[PathBuf], recursive: bool, out_dir: &Path) -> Result<Vec<PathBuf>, String> {
    fn walk(
        dir: &Path,
        recursive: bool,
        skip: &Path,
        found: &mut Vec<PathBuf>,
    ) -> Result<(), String> {
        let entries = std::fs::read_dir(dir)
            .map_err(|e| format!("cannot list the folder {}: {e}", dir.display()))?;
        for entry in entries {
            let path = entry
                .map_err(|e| format!("cannot list the folder {}: {e}", dir.display()))?
                .path();
            // An earlier batch's outputs are not inputs.
            let output = path.to_string_lossy().ends_with(".corrected.mcap")
                && path.canonicalize().is_ok_and(|p| p.starts_with(skip));
            if output {
                continue;
            }
            if path.is_dir() {
                if recursive {
                    walk(&path, recursive, skip, found)?;
                }
            } else if path.extension().is_some_and(|e| e == "mcap") {
                found.push(path);
            }
        }
        Ok(())
    }
    let skip = out_dir
        .canonicalize()
        .unwrap_or_else(|_| out_dir.to_path_buf());
    let mut found = Vec::new();
    for input in inputs {
        if input.is_dir() {
            walk(input, recursive, &skip, &mut found)?;
        } else if input.exists() {
            found.push(input.clone());
        } else {
            return Err(format!("{}: no such file or folder", input.display()));
        }
    }
    let mut seen = std::collections::BTreeSet::new();
    found.retain(|p| seen.insert(p.canonicalize().unwrap_or_else(|_| p.clone())));
    found.sort();
    Ok(found)
}

/// Names from the paths relative to their common folder (distinct paths, distinct names).
fn name(logs: Vec<PathBuf>) -> Vec<Log> {
    let absolute: Vec<PathBuf> = logs
        .iter()
        .map(|p| p.canonicalize().unwrap_or_else(|_| p.clone()))
        .collect();
    let mut common: Option<PathBuf> = absolute
        .first()
        .and_then(|p| p.parent().map(Path::to_path_buf));
    for p in &absolute {
        while let Some(c) = &common {
            if p.starts_with(c) {
                break;
            }
            common = c.parent().map(Path::to_path_buf);
        }
    }
    logs.into_iter()
        .zip(absolute)
        .map(|(input, abs)| {
            let rel = common
                .as_ref()
                .and_then(|c| abs.strip_prefix(c).ok())
                .unwrap_or(&abs);
            let parts: Vec<String> = rel
                .with_extension("")
                .components()
                .filter_map(|c| match c {
                    Component::Normal(s) => Some(s.to_string_lossy().into_owned()),
                    _ => None,
                })
                .collect();
            Log {
                input,
                name: parts.join("/"),
            }
        })
        .collect()
}

/// Escapes text for an XML attribute.
fn xml(s: &str) -> String {
    s.chars()
        .map(|c| match c {
            '&' => "&amp;".to_string(),
            '<' => "&lt;".to_string(),
            '>' => "&gt;".to_string(),
            '"' => "&quot;".to_string(),
            '\n' => "&#10;".to_string(),
            c if (c as u32) < 0x20 && c != '\t' => " ".to_string(),
            c => c.to_string(),
        })
        .collect()
}

/// JUnit XML: one test case per log; a gate failure is a `failure`, a log that could not be
/// processed an `error`.
fn junit(logs: &[Log], outcomes: &[Outcome]) -> String {
    let failures = outcomes
        .iter()
        .filter(|o| o.status == "gate_failed")
        .count();
    let errors = outcomes.iter().filter(|o| o.status == "error").count();
    let time: f64 = outcomes.iter().map(|o| o.wall_time_s).sum();
    let mut x = format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<testsuites tests=\"{}\" failures=\"{failures}\" errors=\"{errors}\" time=\"{time:.3}\">\n  <testsuite name=\"dgkf batch\" tests=\"{}\" failures=\"{failures}\" errors=\"{errors}\" time=\"{time:.3}\">\n",
        logs.len(),
        logs.len()
    );
    for (log, o) in logs.iter().zip(outcomes) {
        x += &format!(
            "    <testcase classname=\"dgkf\" name=\"{}\" time=\"{:.3}\"",
            xml(&log.name),
            o.wall_time_s
        );
        match o.status {
            "gate_failed" => {
                let message = o.gates_failed.join("; ");
                x += &format!(
                    ">\n      <failure message=\"{}\" type=\"gate\">{}</failure>\n    </testcase>\n",
                    xml(&message),
                    xml(&message)
                );
            }
            "error" => {
                let message = o.error.clone().unwrap_or_default();
                x += &format!(
                    ">\n      <error message=\"{}\" type=\"error\">{}</error>\n    </testcase>\n",
                    xml(&message),
                    xml(&message)
                );
            }
            _ => x += "/>\n",
        }
    }
    x + "  </testsuite>\n</testsuites>\n"
}

/// Writes `text` to `path` through a temporary name in the same folder.
fn write_atomically(path: &Path, text: &str) -> Result<(), Failure> {
    let fail = |e: std::io::Error| input_err(anyhow::anyhow!("writing {}: {e}", path.display()));
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(fail)?;
    }
    let tmp = path.with_file_name(format!(
        ".{}.tmp{}",
        path.file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
        std::process::id()
    ));
    std::fs::write(&tmp, text).map_err(fail)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        fail(e)
    })
}

pub fn run(args: Args) -> Result<(), Failure> {
    let usage = |e: String| Failure::Usage(anyhow::anyhow!(e));
    args.gates.check().map_err(usage)?;
    let settings = settings(args.config.as_deref())?;
    std::fs::create_dir_all(&args.out_dir).map_err(|e| {
        usage(format!(
            "cannot make the output folder {}: {e}",
            args.out_dir.display()
        ))
    })?;
    let logs = name(list(&args.inputs, args.recursive, &args.out_dir).map_err(usage)?);
    if logs.is_empty() {
        return Err(usage("no .mcap logs among the inputs".to_string()));
    }
    let jobs = args.jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |j| j as usize,
    );
    let jobs = jobs.clamp(1, logs.len());
    let options = |report: PathBuf| ProcessOptions {
        smooth: args.smooth,
        no_passthrough: false,
        strict: false,
        gnss_outages: Vec::new(),
        report: Some(report),
    };
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let mut outcomes: Vec<Option<Outcome>> = (0..logs.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..jobs)
            .map(|_| {
                let (next, done, logs, settings, options, gates) =
                    (&next, &done, &logs, &settings, &options, &args.gates);
                let out_dir = &args.out_dir;
                scope.spawn(move || {
                    let mut mine = Vec::new();
                    loop {
                        let index = next.fetch_add(1, Ordering::Relaxed);
                        let Some(log) = logs.get(index) else {
                            return mine;
                        };
                        let output = out_dir.join(format!("{}.corrected.mcap", log.name));
                        let report = out_dir.join(format!("{}.report.json", log.name));
                        let start = Instant::now();
                        let result = output
                            .parent()
                            .map_or(Ok(()), std::fs::create_dir_all)
                            .map_err(|e| format!("cannot make {}: {e}", output.display()))
                            .and_then(|()| {
                                process(&log.input, &output, settings, &options(report))
                                    .map_err(|e| format!("{:#}", anyhow::Error::from(e)))
                            });
                        let wall_time_s = start.elapsed().as_secs_f64();
                        let outcome = match result {
                            Ok(r) => {
                                let report = serde_json::to_value(&r).unwrap_or(Value::Null);
                                let gates_failed = gates.failed(&report);
                                Outcome {
                                    status: if gates_failed.is_empty() {
                                        "ok"
                                    } else {
                                        "gate_failed"
                                    },
                                    error: None,
                                    gates_failed,
                                    report: Some(report),
                                    wall_time_s,
                                }
                            }
                            Err(e) => Outcome {
                                status: "error",
                                error: Some(e),
                                gates_failed: Vec::new(),
                                report: None,
                                wall_time_s,
                            },
                        };
                        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                        let detail = match outcome.status {
                            "error" => format!(": {}", outcome.error.as_deref().unwrap_or("")),
                            "gate_failed" => format!(": {}", outcome.gates_failed.join("; ")),
                            _ => String::new(),
                        };
                        eprintln!(
                            "dgkf: [{n}/{}] {} {} ({wall_time_s:.1} s){detail}",
                            logs.len(),
                            log.name,
                            outcome.status
                        );
                        mine.push((index, outcome));
                    }
                })
            })
            .collect();
        for h in handles {
            match h.join() {
                Ok(mine) => mine.into_iter().for_each(|(i, o)| outcomes[i] = Some(o)),
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
    });
    let outcomes: Vec<Outcome> = outcomes
        .into_iter()
        .map(|o| o.expect("every log processed"))
        .collect();
    let count = |s: &str| outcomes.iter().filter(|o| o.status == s).count();
    let (ok, gate_failed, error) = (count("ok"), count("gate_failed"), count("error"));
    let summary = json!({
        "version": env!("CARGO_PKG_VERSION"),
        "logs": logs.iter().zip(&outcomes).map(|(log, o)| json!({
            "input": log.input.display().to_string(),
            "name": log.name,
            "output": args.out_dir.join(format!("{}.corrected.mcap", log.name)).display().to_string(),
            "status": o.status,
            "error": o.error,
            "gates_failed": o.gates_failed,
            "wall_time_s": o.wall_time_s,
            "report": o.report,
        })).collect::<Vec<_>>(),
        "counts": {"ok": ok, "gate_failed": gate_failed, "error": error},
    });
    let summary_path = args
        .summary
        .clone()
        .unwrap_or_else(|| args.out_dir.join("summary.json"));
    write_atomically(
        &summary_path,
        &(serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n"),
    )?;
    if let Some(path) = &args.junit {
        write_atomically(path, &junit(&logs, &outcomes))?;
    }
    eprintln!(
        "dgkf: {} logs: {ok} ok, {gate_failed} failed a gate, {error} could not be processed; summary {}",
        logs.len(),
        summary_path.display()
    );
    for (log, o) in logs.iter().zip(&outcomes) {
        match o.status {
            // The error names the file itself.
            "error" => eprintln!("dgkf: error: {}", o.error.as_deref().unwrap_or("")),
            "gate_failed" => eprintln!(
                "dgkf: gate failed: {}: {}",
                log.input.display(),
                o.gates_failed.join("; ")
            ),
            _ => {}
        }
    }
    match (error, gate_failed) {
        (0, 0) => Ok(()),
        (0, _) => Err(Failure::Exit(1)),
        _ => Err(Failure::Exit(2)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_paths_below_the_common_folder() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        for p in ["a/x.mcap", "b/x.mcap", "b/c/y.mcap", "b/notes.txt"] {
            std::fs::create_dir_all(d.join(p).parent().unwrap()).unwrap();
            std::fs::write(d.join(p), b"").unwrap();
        }
        let out = d.join("out");
        std::fs::create_dir_all(out.join("z")).unwrap();
        std::fs::write(out.join("z/old.corrected.mcap"), b"").unwrap();
        std::fs::write(out.join("z/log.mcap"), b"").unwrap();
        let found = list(&[d.to_path_buf()], true, &out).unwrap();
        let names: Vec<String> = name(found).into_iter().map(|l| l.name).collect();
        assert_eq!(names, ["a/x", "b/c/y", "b/x", "out/z/log"]);
        // Not recursive: only the folder's own files; a file given twice counts once.
        let found = list(&[d.join("b"), d.join("b/x.mcap")], false, &out).unwrap();
        assert_eq!(
            name(found).into_iter().map(|l| l.name).collect::<Vec<_>>(),
            ["x"]
        );
        assert!(list(&[d.join("missing")], false, &out).is_err());
    }

    #[test]
    fn gates_name_the_value_and_the_threshold() {
        let report = json!({
            "epochs": 100,
            "gnss": {"epochs": 80, "rejected": 20},
            "final": {"gamma_sigma_arcmin": 30.0},
            "truth": {"forward": {"rms_arcmin": 5.0}},
        });
        let gates = Gates {
            max_heading_sigma_deg: Some(0.4),
            max_rejected_fraction: Some(0.1),
            min_measured_fraction: Some(0.9),
            max_truth_rms_arcmin: Some(4.0),
        };
        let failed = gates.failed(&report);
        assert_eq!(failed.len(), 4, "{failed:?}");
        assert!(failed[0].contains("0.500°"), "{failed:?}");
        assert!(failed[1].contains("0.2000"), "{failed:?}");
        assert!(failed[2].contains("0.8000"), "{failed:?}");
        assert!(failed[3].contains("5.000"), "{failed:?}");
        let loose = Gates {
            max_heading_sigma_deg: Some(1.0),
            max_rejected_fraction: Some(0.5),
            min_measured_fraction: Some(0.5),
            max_truth_rms_arcmin: Some(10.0),
        };
        assert!(loose.failed(&report).is_empty());
        assert!(Gates::default().failed(&report).is_empty());
        assert!(Gates {
            max_rejected_fraction: Some(1.5),
            ..Gates::default()
        }
        .check()
        .is_err());
    }

    #[test]
    fn junit_escapes_and_counts() {
        let logs = vec![
            Log {
                input: "a.mcap".into(),
                name: "a".into(),
            },
            Log {
                input: "b.mcap".into(),
                name: "b<&>".into(),
            },
        ];
        let outcomes = vec![
            Outcome {
                status: "ok",
                error: None,
                gates_failed: vec![],
                report: None,
                wall_time_s: 1.0,
            },
            Outcome {
                status: "error",
                error: Some("bad \"magic\"".into()),
                gates_failed: vec![],
                report: None,
                wall_time_s: 0.5,
            },
        ];
        let x = junit(&logs, &outcomes);
        assert!(x.contains("tests=\"2\" failures=\"0\" errors=\"1\""), "{x}");
        assert!(x.contains("name=\"b&lt;&amp;&gt;\""), "{x}");
        assert!(x.contains("message=\"bad &quot;magic&quot;\""), "{x}");
    }
}
