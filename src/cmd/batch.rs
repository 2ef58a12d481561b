//! `dgkf batch`: many logs in one call (issue 15) — one output MCAP and one report per input,
//! a summary JSON over all of them, gates a CI system can read (exit status, JUnit XML), the
//! logs processed in parallel. One bad file never stops the batch: it is recorded with its
//! one-line error.

use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use dgkf_engine::{process, ProcessOptions};
use std::collections::BTreeMap;

use serde_json::value::RawValue;
use serde_json::{json, Value};

use crate::{settings, Failure};

/// The flags of `dgkf batch` (or `dgkf batch merge`).
#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct Args {
    #[command(subcommand)]
    pub command: Option<BatchCommand>,
    /// Input MCAP logs, or folders of them (`*.mcap`).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Also look for logs in the folders' subfolders.
    #[arg(long)]
    pub recursive: bool,
    /// Folder for the outputs: `NAME.corrected.mcap` and `NAME.report.json` per log, NAME its
    /// path relative to the inputs' common folder.
    #[arg(long, required = true)]
    pub out_dir: Option<PathBuf>,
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
    /// Process every log again, also those whose output is up to date.
    #[arg(long)]
    pub force: bool,
    /// Also write each log's HTML QC report (`NAME.html`, as `dgkf report` makes it) and
    /// OUT_DIR/index.html linking them.
    #[arg(long)]
    pub html: bool,
    /// Process only share I of N (0 ≤ I < N): the logs whose name hashes to I, whatever the
    /// order they are listed in; `dgkf batch merge` joins the shards' summaries.
    #[arg(long, value_name = "I/N", value_parser = parse_shard)]
    pub shard: Option<Shard>,
    #[command(flatten)]
    pub gates: Gates,
}

/// `dgkf batch merge`.
#[derive(Debug, clap::Subcommand)]
pub enum BatchCommand {
    /// Join the summaries of a sharded batch into one summary, JUnit XML and exit status.
    Merge(MergeArgs),
}

/// The flags of `dgkf batch merge`.
#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// The shards' summary JSON files (every shard of one batch, each once).
    #[arg(required = true)]
    pub summaries: Vec<PathBuf>,
    /// Write the merged summary here (default: stdout).
    #[arg(long)]
    pub summary: Option<PathBuf>,
    /// Write JUnit XML here.
    #[arg(long)]
    pub junit: Option<PathBuf>,
}

/// Share `index` of `count` of a batch's logs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl Shard {
    /// Whether the log named `name` is in this share: FNV-1a of the name, mod `count` (stable
    /// across machines, runs and listing orders).
    fn takes(&self, name: &str) -> bool {
        let hash = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        });
        hash % self.count == self.index
    }
}

/// `I/N` with 0 ≤ I < N.
fn parse_shard(s: &str) -> Result<Shard, String> {
    let (i, n) = s
        .split_once('/')
        .ok_or_else(|| format!("`{s}` is not I/N (e.g. 0/4)"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<u64>()
            .map_err(|_| format!("`{v}` in `{s}` is not a whole number"))
    };
    let (index, count) = (num(i)?, num(n)?);
    if count == 0 || index >= count {
        return Err(format!("`{s}`: I/N needs N ≥ 1 and 0 ≤ I < N"));
    }
    Ok(Shard { index, count })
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
        // A value the report lacks (or a non-finite one, written as null) fails its gate.
        let missing = |gate: &str, what: &str| format!("{gate}: the report has no {what}");
        if let Some(max) = self.max_heading_sigma_deg {
            match num(&report["final"]["gamma_sigma_arcmin"]) {
                Some(sigma) if sigma / 60.0 <= max => {}
                Some(sigma) => failed.push(format!(
                    "max-heading-sigma-deg: final heading sigma {:.3}° > {max}°",
                    sigma / 60.0
                )),
                None => failed.push(missing("max-heading-sigma-deg", "final heading sigma")),
            }
        }
        let gnss = &report["gnss"];
        let (measured, rejected) = (num(&gnss["epochs"]), num(&gnss["rejected"]));
        if self.max_rejected_fraction.is_some() && (measured.is_none() || rejected.is_none()) {
            failed.push(missing("max-rejected-fraction", "GNSS update counts"));
        }
        if self.min_measured_fraction.is_some()
            && (measured.is_none() || num(&report["epochs"]).is_none())
        {
            failed.push(missing("min-measured-fraction", "epoch counts"));
        }
        if let (Some(max), Some(m), Some(r)) = (self.max_rejected_fraction, measured, rejected) {
            // `gnss.epochs` counts every GNSS update, the rejected ones among them.
            let share = if m > 0.0 { r / m } else { 0.0 };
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
    /// Why it cannot be read, found while listing (not opened).
    problem: Option<String>,
}

impl Log {
    /// Its output MCAP in `out_dir`.
    fn output(&self, out_dir: &Path) -> PathBuf {
        out_dir.join(format!("{}.corrected.mcap", self.name))
    }

    /// Its report in `out_dir`.
    fn report(&self, out_dir: &Path) -> PathBuf {
        out_dir.join(format!("{}.report.json", self.name))
    }

    /// Its HTML report in `out_dir` (`--html`), relative to the folder.
    fn html(&self) -> String {
        format!("{}.html", self.name)
    }
}

/// What became of one log.
#[derive(Debug)]
struct Outcome {
    status: &'static str,
    /// The output was up to date and not made again.
    up_to_date: bool,
    error: Option<String>,
    gates_failed: Vec<String>,
    report: Option<Value>,
    wall_time_s: f64,
}

/// The `.mcap` files of `inputs` (folders listed, sorted, earlier outputs under `out_dir` left
/// out), each once, and the paths that cannot be logs (an unreadable folder, a FIFO or
/// device named `*.mcap`) with why. Links to files are followed, links to folders are not
/// (a link loop would never end); a missing input is a usage error.
type Listing = (Vec<PathBuf>, Vec<(PathBuf, String)>);

fn list(inputs: &[PathBuf], recursive: bool, out_dir: &Path) -> Result<Listing, String> {
    fn walk(dir: &Path, recursive: bool, skip: &Path, found: &mut Listing) {
        let entries = match std::fs::read_dir(dir) {
            Ok(e) => e,
            Err(e) => {
                found.1.push((
                    dir.to_path_buf(),
                    format!("cannot list the folder {}: {e}", dir.display()),
                ));
                return;
            }
        };
        for entry in entries {
            let Ok(entry) = entry else { continue };
            let path = entry.path();
            let Ok(kind) = entry.file_type() else {
                continue;
            };
            // An earlier batch's outputs are not inputs.
            let output = path.to_string_lossy().ends_with(".corrected.mcap")
                && path.canonicalize().is_ok_and(|p| p.starts_with(skip));
            let mcap = path.extension().is_some_and(|e| e == "mcap");
            if output {
                continue;
            }
            if kind.is_dir() {
                if recursive {
                    walk(&path, recursive, skip, found);
                }
            } else if mcap {
                let regular = std::fs::metadata(&path).map(|m| m.file_type());
                match regular {
                    Ok(t) if t.is_file() => found.0.push(path),
                    // A link to a folder is not followed.
                    Ok(t) if t.is_dir() => {}
                    _ => found.1.push((path.clone(), not_regular(&path))),
                }
            }
        }
    }
    let skip = out_dir
        .canonicalize()
        .unwrap_or_else(|_| out_dir.to_path_buf());
    let mut found: Listing = (Vec::new(), Vec::new());
    for input in inputs {
        match std::fs::metadata(input) {
            Ok(m) if m.is_dir() => walk(input, recursive, &skip, &mut found),
            Ok(m) if m.is_file() => found.0.push(input.clone()),
            Ok(_) => found.1.push((input.clone(), not_regular(input))),
            Err(_) => return Err(format!("{}: no such file or folder", input.display())),
        }
    }
    // The same file twice (a link, another spelling): once, under its first path in order.
    found.0.sort();
    let mut seen = std::collections::BTreeSet::new();
    found
        .0
        .retain(|p| seen.insert(p.canonicalize().unwrap_or_else(|_| p.clone())));
    Ok(found)
}

/// Why `path` is not read: it is no regular file (opening a FIFO would wait forever).
fn not_regular(path: &Path) -> String {
    format!(
        "{}: not a regular file (a FIFO, device, socket or broken link)",
        path.display()
    )
}

/// `path` made absolute as given (links not resolved, `.` and `..` taken out by name).
fn absolute(path: &Path) -> PathBuf {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    out
}

/// Names from the paths as given, relative to their common folder, without a `.mcap`
/// extension; an error names two logs that would share a name.
fn name(logs: Vec<PathBuf>) -> Result<Vec<Log>, String> {
    let absolute: Vec<PathBuf> = logs.iter().map(|p| absolute(p)).collect();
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
    let mut names: BTreeMap<String, PathBuf> = BTreeMap::new();
    let mut out = Vec::new();
    for (input, abs) in logs.into_iter().zip(absolute) {
        let mut rel = common
            .as_ref()
            .and_then(|c| abs.strip_prefix(c).ok())
            .unwrap_or(&abs)
            .to_path_buf();
        if rel.extension().is_some_and(|e| e == "mcap") {
            rel.set_extension("");
        }
        let parts: Vec<String> = rel
            .components()
            .filter_map(|c| match c {
                Component::Normal(s) => Some(s.to_string_lossy().into_owned()),
                _ => None,
            })
            .collect();
        let name = parts.join("/");
        if let Some(other) = names.insert(name.clone(), input.clone()) {
            return Err(format!(
                "{} and {} would both be written as `{name}`: rename one",
                other.display(),
                input.display()
            ));
        }
        out.push(Log {
            input,
            name,
            problem: None,
        });
    }
    Ok(out)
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
            // Not XML characters.
            '\u{FFFE}' | '\u{FFFF}' => "\u{FFFD}".to_string(),
            c => c.to_string(),
        })
        .collect()
}

/// JUnit XML from the summary's `logs`: one test case per log; a gate failure is a
/// `failure`, a log that could not be processed an `error`.
fn junit(logs: &[Value]) -> String {
    let status = |l: &Value| l["status"].as_str().unwrap_or("").to_string();
    let failures = logs.iter().filter(|l| status(l) == "gate_failed").count();
    let errors = logs.iter().filter(|l| status(l) == "error").count();
    let time_of = |l: &Value| l["wall_time_s"].as_f64().unwrap_or(0.0);
    let time: f64 = logs.iter().map(time_of).sum();
    let mut x = format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<testsuites tests=\"{n}\" failures=\"{failures}\" errors=\"{errors}\" time=\"{time:.3}\">\n  <testsuite name=\"dgkf batch\" tests=\"{n}\" failures=\"{failures}\" errors=\"{errors}\" time=\"{time:.3}\">\n",
        n = logs.len(),
    );
    for l in logs {
        x += &format!(
            "    <testcase classname=\"dgkf\" name=\"{}\" time=\"{:.3}\"",
            xml(l["name"].as_str().unwrap_or("")),
            time_of(l)
        );
        let (tag, message) = match status(l).as_str() {
            "gate_failed" => {
                let gates: Vec<&str> = l["gates_failed"]
                    .as_array()
                    .map(|g| g.iter().filter_map(Value::as_str).collect())
                    .unwrap_or_default();
                ("failure", gates.join("; "))
            }
            "error" => ("error", l["error"].as_str().unwrap_or("").to_string()),
            _ => {
                x += "/>\n";
                continue;
            }
        };
        let kind = if tag == "failure" { "gate" } else { "error" };
        x += &format!(
            ">\n      <{tag} message=\"{m}\" type=\"{kind}\">{m}</{tag}>\n    </testcase>\n",
            m = xml(&message)
        );
    }
    x + "  </testsuite>\n</testsuites>\n"
}

/// One log's summary entry: its value, and its text as the summary holds it (`batch merge`
/// copies the text: a number parsed and written again may differ in its last bit).
struct Entry {
    value: Value,
    text: String,
}

impl Entry {
    /// The entry of `value`, pretty-printed at the depth of the summary's `logs`.
    fn new(value: Value) -> Self {
        let text = serde_json::to_string_pretty(&value)
            .unwrap_or_default()
            .replace('\n', "\n    ");
        Entry { value, text }
    }
}

/// The summary of `logs` (sorted by name), with the counts, and the batch's exit: what
/// `batch` writes and `batch merge` rebuilds from shards, byte for byte.
fn finish(
    mut logs: Vec<Entry>,
    shard: Option<Shard>,
    summary_path: Option<&Path>,
    junit_path: Option<&Path>,
) -> Result<(), Failure> {
    logs.sort_by(|a, b| a.value["name"].as_str().cmp(&b.value["name"].as_str()));
    let count = |s: &str| logs.iter().filter(|l| l.value["status"] == s).count();
    let (ok, gate_failed, error) = (count("ok"), count("gate_failed"), count("error"));
    let mut summary = json!({
        "version": env!("CARGO_PKG_VERSION"),
        "logs": [],
        "counts": {"ok": ok, "gate_failed": gate_failed, "error": error},
    });
    if let Some(shard) = shard {
        summary["shard"] = json!({"index": shard.index, "count": shard.count});
    }
    let list = if logs.is_empty() {
        "[]".to_string()
    } else {
        let entries: Vec<String> = logs.iter().map(|l| format!("    {}", l.text)).collect();
        format!("[\n{}\n  ]", entries.join(",\n"))
    };
    let text = serde_json::to_string_pretty(&summary)
        .unwrap_or_default()
        .replacen("\"logs\": []", &format!("\"logs\": {list}"), 1)
        + "\n";
    match summary_path {
        Some(path) => write_atomically(path, &text)?,
        // Exit 2, not 1 (a gate failed).
        None => crate::write_stdout(&text).map_err(|e| match e {
            Failure::Input(e) => Failure::Usage(e),
            e => e,
        })?,
    }
    let logs: Vec<Value> = logs.into_iter().map(|l| l.value).collect();
    if let Some(path) = junit_path {
        write_atomically(path, &junit(&logs))?;
    }
    eprintln!(
        "dgkf: {} log(s): {ok} ok, {gate_failed} failed a gate, {error} could not be processed{}",
        logs.len(),
        summary_path.map_or_else(String::new, |p| format!("; summary {}", p.display()))
    );
    for l in &logs {
        let input = l["input"].as_str().unwrap_or("");
        match l["status"].as_str() {
            // The error names the file itself.
            Some("error") => eprintln!("dgkf: error: {}", l["error"].as_str().unwrap_or("")),
            Some("gate_failed") => {
                let gates: Vec<&str> = l["gates_failed"]
                    .as_array()
                    .map(|g| g.iter().filter_map(Value::as_str).collect())
                    .unwrap_or_default();
                eprintln!("dgkf: gate failed: {input}: {}", gates.join("; "))
            }
            _ => {}
        }
    }
    match (error, gate_failed) {
        (0, 0) => Ok(()),
        (0, _) => Err(Failure::Exit(1)),
        _ => Err(Failure::Exit(2)),
    }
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
    pending.finish(output).map(|_| ()).map_err(one_line)
}

/// An error and its causes on one line, as the summary and the index page record a log's.
fn one_line(e: impl Into<anyhow::Error>) -> String {
    format!("{:#}", e.into())
}

/// A log's one-line result for the index page, from its report.
fn summary_line(r: &Value) -> String {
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

/// Writes `text` to `path` through a temporary name in the same folder.
fn write_atomically(path: &Path, text: &str) -> Result<(), Failure> {
    // Exit 2: in `batch`, 1 means a gate failed.
    let fail =
        |e: std::io::Error| Failure::Usage(anyhow::anyhow!("writing {}: {e}", path.display()));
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

/// The report of an earlier run of this log when its output is up to date: the output and
/// report newer than the input, written by this dgkf version for an input of the same size
/// with the same configuration and smoothing (the report records them, as the output's `dgkf`
/// metadata does). An input replaced by one of the same size and an older time (`cp -p`) is
/// not noticed: `--force`.
fn up_to_date(
    input: &Path,
    output: &Path,
    report: &Path,
    config_toml: &str,
    smooth: bool,
) -> Option<Value> {
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let made = modified(input)?;
    // Strictly newer: a file written in the same clock tick as the input may predate it.
    if modified(output)? <= made || modified(report)? <= made {
        return None;
    }
    let bytes = std::fs::metadata(input).ok()?.len();
    let r: Value = serde_json::from_str(&std::fs::read_to_string(report).ok()?).ok()?;
    let same = r["version"] == env!("CARGO_PKG_VERSION")
        && r["input_bytes"] == bytes
        && r["config"] == config_toml
        && r["smoothed"] == smooth
        && r["output"] == output.display().to_string()
        && r["input"] == input.display().to_string();
    same.then_some(r)
}

/// Where `path` resolves to, whether or not it exists yet (its folder's links resolved).
fn resolved(path: &Path) -> PathBuf {
    if let Ok(p) = path.canonicalize() {
        return p;
    }
    let abs = absolute(path);
    match (
        abs.parent().and_then(|d| d.canonicalize().ok()),
        abs.file_name(),
    ) {
        (Some(dir), Some(name)) => dir.join(name),
        _ => abs,
    }
}

/// A side file (`--summary`, `--junit`) may be written at `path`: not a link, a folder or a
/// special file, not one of `taken` (the inputs, the outputs, the other side file), its
/// folder writable. Checked before any log is processed.
fn check_side_file(flag: &str, path: &Path, taken: &[PathBuf]) -> Result<(), String> {
    if let Ok(m) = std::fs::symlink_metadata(path) {
        if !m.file_type().is_file() {
            return Err(format!(
                "{flag} {}: not a regular file (a link, folder or device is not overwritten)",
                path.display()
            ));
        }
    }
    let at = resolved(path);
    if taken.contains(&at) {
        return Err(format!(
            "{flag} {} is an input or an output of the batch",
            path.display()
        ));
    }
    let dir = at.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| format!("{flag} {}: {e}", path.display()))?;
    let probe = dir.join(format!(".dgkf-probe-{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(|e| {
        format!(
            "{flag} {}: cannot write in {}: {e}",
            path.display(),
            dir.display()
        )
    })?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// `dgkf batch merge`: the shards' summaries, each log once, every shard of one batch once.
fn merge(args: MergeArgs) -> Result<(), Failure> {
    let usage = |e: String| Failure::Usage(anyhow::anyhow!(e));
    let mut logs = Vec::new();
    let mut shards = std::collections::BTreeMap::new();
    let mut names = std::collections::BTreeMap::new();
    for path in &args.summaries {
        let text = std::fs::read_to_string(path)
            .map_err(|e| usage(format!("cannot read the summary {}: {e}", path.display())))?;
        let not_summary =
            |e: String| usage(format!("{} is not a batch summary: {e}", path.display()));
        let top: BTreeMap<String, Box<RawValue>> =
            serde_json::from_str(&text).map_err(|e| not_summary(e.to_string()))?;
        let s: Value = serde_json::from_str(&text).map_err(|e| not_summary(e.to_string()))?;
        let these: Vec<Box<RawValue>> = top
            .get("logs")
            .ok_or_else(|| not_summary("no `logs` list".to_string()))
            .and_then(|l| serde_json::from_str(l.get()).map_err(|e| not_summary(e.to_string())))?;
        let shard = (s["shard"]["index"].as_u64(), s["shard"]["count"].as_u64());
        if let (Some(i), Some(n)) = shard {
            if let Some(other) = shards.insert((i, n), path.clone()) {
                return Err(usage(format!(
                    "shard {i}/{n} twice: {} and {}",
                    other.display(),
                    path.display()
                )));
            }
        } else {
            shards.insert((0, 1), path.clone());
        }
        for raw in these {
            let l: Value =
                serde_json::from_str(raw.get()).map_err(|e| not_summary(e.to_string()))?;
            let Some(name) = l["name"].as_str().map(str::to_string) else {
                return Err(not_summary("a log without a `name`".to_string()));
            };
            if let Some(other) = names.insert(name.clone(), path.clone()) {
                return Err(usage(format!(
                    "log `{name}` is in two summaries: {} and {}",
                    other.display(),
                    path.display()
                )));
            }
            logs.push(Entry {
                value: l,
                text: raw.get().to_string(),
            });
        }
    }
    // Every shard of one batch: the same N, each index once.
    let counts: std::collections::BTreeSet<u64> = shards.keys().map(|k| k.1).collect();
    if counts.len() > 1 {
        return Err(usage(format!(
            "the summaries are shards of different splits (N = {counts:?})"
        )));
    }
    let n = counts.into_iter().next().unwrap_or(1);
    let missing: Vec<String> = (0..n)
        .filter(|i| !shards.contains_key(&(*i, n)))
        .map(|i| format!("{i}/{n}"))
        .collect();
    if !missing.is_empty() {
        return Err(usage(format!(
            "shard(s) {} missing from the summaries",
            missing.join(", ")
        )));
    }
    let mut taken: Vec<PathBuf> = args.summaries.iter().map(|p| resolved(p)).collect();
    if let Some(p) = &args.summary {
        check_side_file("--summary", p, &taken).map_err(usage)?;
        taken.push(resolved(p));
    }
    if let Some(p) = &args.junit {
        check_side_file("--junit", p, &taken).map_err(usage)?;
    }
    finish(logs, None, args.summary.as_deref(), args.junit.as_deref())
}

pub fn run(args: Args) -> Result<(), Failure> {
    if let Some(BatchCommand::Merge(m)) = args.command {
        return merge(m);
    }
    let usage = |e: String| Failure::Usage(anyhow::anyhow!(e));
    args.gates.check().map_err(usage)?;
    let settings = settings(args.config.as_deref())?;
    let out_dir = args
        .out_dir
        .clone()
        .ok_or_else(|| usage("--out-dir is needed".to_string()))?;
    let (found, problems) = list(&args.inputs, args.recursive, &out_dir).map_err(usage)?;
    if found.is_empty() && problems.is_empty() {
        return Err(usage("no .mcap logs among the inputs".to_string()));
    }
    let problem_paths: Vec<PathBuf> = problems.iter().map(|p| p.0.clone()).collect();
    let mut logs = name(found.into_iter().chain(problem_paths).collect()).map_err(usage)?;
    for log in &mut logs {
        log.problem = problems
            .iter()
            .find(|p| p.0 == log.input)
            .map(|p| p.1.clone());
    }
    logs.sort_by(|a, b| a.name.cmp(&b.name));
    // No output may land on an input, nor a side file on either.
    let inputs: Vec<PathBuf> = logs.iter().map(|l| resolved(&l.input)).collect();
    let mut taken = inputs.clone();
    for log in &logs {
        let page = args.html.then(|| out_dir.join(log.html()));
        for file in [log.output(&out_dir), log.report(&out_dir)]
            .into_iter()
            .chain(page)
        {
            let at = resolved(&file);
            if let Some(i) = inputs.iter().position(|p| *p == at) {
                return Err(usage(format!(
                    "the output {} of {} would overwrite the input {}",
                    file.display(),
                    log.input.display(),
                    logs[i].input.display()
                )));
            }
            taken.push(at);
        }
    }
    // Shards sharing an out-dir each get their own default summary.
    let summary_path = args.summary.clone().unwrap_or_else(|| match args.shard {
        Some(sh) => out_dir.join(format!("summary.shard-{}-of-{}.json", sh.index, sh.count)),
        None => out_dir.join("summary.json"),
    });
    check_side_file("--summary", &summary_path, &taken).map_err(usage)?;
    taken.push(resolved(&summary_path));
    if let Some(j) = &args.junit {
        check_side_file("--junit", j, &taken).map_err(usage)?;
        taken.push(resolved(j));
    }
    let index_path = args.html.then(|| match args.shard {
        Some(sh) => out_dir.join(format!("index.shard-{}-of-{}.html", sh.index, sh.count)),
        None => out_dir.join("index.html"),
    });
    if let Some(p) = &index_path {
        check_side_file("the index page", p, &taken).map_err(usage)?;
    }
    std::fs::create_dir_all(&out_dir).map_err(|e| {
        usage(format!(
            "cannot make the output folder {}: {e}",
            out_dir.display()
        ))
    })?;
    if let Some(shard) = args.shard {
        logs.retain(|l| shard.takes(&l.name));
    }
    let jobs = args.jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |j| j as usize,
    );
    let jobs = jobs.clamp(1, logs.len().max(1));
    let options = |report: PathBuf| ProcessOptions {
        smooth: args.smooth,
        no_passthrough: false,
        strict: false,
        gnss_outages: Vec::new(),
        report: Some(report),
        no_progress: true,
        command_line: Some(crate::command_line()),
    };
    let config_toml = settings.source.to_toml();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let bar = BatchBar::new(logs.len());
    let mut outcomes: Vec<Option<Outcome>> = (0..logs.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..jobs)
            .map(|_| {
                let (next, done, logs, settings, options, gates, bar) =
                    (&next, &done, &logs, &settings, &options, &args.gates, &bar);
                let out_dir = &out_dir;
                let (force, smooth, config_toml) = (args.force, args.smooth, &config_toml);
                let html = args.html;
                scope.spawn(move || {
                    let mut mine = Vec::new();
                    loop {
                        let index = next.fetch_add(1, Ordering::Relaxed);
                        let Some(log) = logs.get(index) else {
                            return mine;
                        };
                        let (output, report) = (log.output(out_dir), log.report(out_dir));
                        let start = Instant::now();
                        bar.start(&log.name);
                        let earlier = (!force && log.problem.is_none())
                            .then(|| up_to_date(&log.input, &output, &report, config_toml, smooth))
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
                            // The page opened first: one that cannot be written fails the log
                            // before it is processed, and leaves nothing.
                            page = html
                                .then(|| {
                                    dgkf_report::Pending::create(
                                        &out_dir.join(log.html()),
                                        None,
                                        &[&log.input, &output, &report],
                                    )
                                    .map_err(one_line)
                                })
                                .transpose()?;
                            Ok(())
                        })
                        .and_then(|()| match earlier {
                            Some(r) => Ok(r),
                            // A panic is a bug, but one log's bug must not lose the batch.
                            None => std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                                process(&log.input, &output, settings, &options(report))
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
                                    .map_err(one_line)
                            }),
                        })
                        .and_then(|r| {
                            if let Some(p) = page.take() {
                                make_page(p, &output, &out_dir.join(log.html()), reused)?;
                            }
                            Ok(r)
                        });
                        let wall_time_s = start.elapsed().as_secs_f64();
                        let outcome = match result {
                            Ok(report) => {
                                let gates_failed = gates.failed(&report);
                                Outcome {
                                    status: if gates_failed.is_empty() {
                                        "ok"
                                    } else {
                                        "gate_failed"
                                    },
                                    up_to_date: reused,
                                    error: None,
                                    gates_failed,
                                    report: Some(report),
                                    wall_time_s,
                                }
                            }
                            Err(e) => Outcome {
                                status: "error",
                                up_to_date: false,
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
                        let how = if outcome.up_to_date {
                            " (up to date)".to_string()
                        } else {
                            format!(" ({wall_time_s:.1} s)")
                        };
                        bar.finish(
                            &log.name,
                            format!(
                                "dgkf: [{n}/{}] {} {}{how}{detail}",
                                logs.len(),
                                log.name,
                                outcome.status
                            ),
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
    drop(bar);
    let outcomes: Vec<Outcome> = outcomes
        .into_iter()
        .map(|o| o.expect("every log processed"))
        .collect();
    if let Some(index) = &index_path {
        let entries: Vec<dgkf_report::IndexEntry> = logs
            .iter()
            .zip(&outcomes)
            .map(|(log, o)| dgkf_report::IndexEntry {
                log: log.name.clone(),
                report: (o.status != "error").then(|| log.html()),
                note: match o.status {
                    "error" => format!("error: {}", o.error.as_deref().unwrap_or("")),
                    "gate_failed" => format!("gate failed: {}", o.gates_failed.join("; ")),
                    _ => o
                        .report
                        .as_ref()
                        .map_or_else(|| "ok".to_string(), summary_line),
                },
                ok: o.status == "ok",
            })
            .collect();
        dgkf_report::write_index(index, "dgkf batch", &entries)
            .map_err(|e| Failure::Usage(e.into()))?;
    }
    let entries = logs
        .iter()
        .zip(outcomes)
        .map(|(log, o)| {
            Entry::new(json!({
                "input": log.input.display().to_string(),
                "name": log.name,
                "output": (o.status != "error")
                    .then(|| log.output(&out_dir).display().to_string()),
                "status": o.status,
                "up_to_date": o.up_to_date,
                "error": o.error,
                "gates_failed": o.gates_failed,
                "wall_time_s": o.wall_time_s,
                "report": o.report,
            }))
        })
        .collect();
    finish(
        entries,
        args.shard,
        Some(&summary_path),
        args.junit.as_deref(),
    )
}

/// The batch's progress on stderr. On a terminal: a bar over the logs (done / all, the
/// estimated time left, the logs in flight), each finished log's line printed above it.
/// Elsewhere (CI logs, files): just the lines.
struct BatchBar {
    bar: Option<indicatif::ProgressBar>,
    running: std::sync::Mutex<Vec<String>>,
}

impl BatchBar {
    fn new(logs: usize) -> Self {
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

    fn start(&self, name: &str) {
        let mut running = self.running.lock().unwrap_or_else(|e| e.into_inner());
        running.push(name.to_string());
        self.show_running(&running);
    }

    /// One log done: its line (above the bar on a terminal), the bar advanced.
    fn finish(&self, name: &str, line: String) {
        let mut running = self.running.lock().unwrap_or_else(|e| e.into_inner());
        running.retain(|n| n != name);
        match &self.bar {
            Some(bar) => {
                bar.println(line);
                bar.inc(1);
                self.show_running(&running);
            }
            None => eprintln!("{line}"),
        }
    }
}

impl Drop for BatchBar {
    fn drop(&mut self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_paths_below_the_common_folder() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        for p in [
            "a/x.mcap",
            "b/x.mcap",
            "b/c/y.mcap",
            "b/notes.txt",
            "b/x.MCAP",
        ] {
            std::fs::create_dir_all(d.join(p).parent().unwrap()).unwrap();
            std::fs::write(d.join(p), b"").unwrap();
        }
        let out = d.join("out");
        std::fs::create_dir_all(out.join("z")).unwrap();
        std::fs::write(out.join("z/old.corrected.mcap"), b"").unwrap();
        std::fs::write(out.join("z/log.mcap"), b"").unwrap();
        // A link loop is not followed; a link to a log is.
        std::os::unix::fs::symlink(d, d.join("b/c/up")).unwrap();
        std::os::unix::fs::symlink(d.join("b/notes.txt"), d.join("b/c/link.mcap")).unwrap();
        std::os::unix::fs::symlink(d.join("a/x.mcap"), d.join("b/c/same.mcap")).unwrap();
        let (found, problems) = list(&[d.to_path_buf()], true, &out).unwrap();
        assert!(problems.is_empty(), "{problems:?}");
        let names: Vec<String> = name(found).unwrap().into_iter().map(|l| l.name).collect();
        assert_eq!(names, ["a/x", "b/c/link", "b/c/y", "b/x", "out/z/log"]);
        // Not recursive: only the folder's own files; a file given twice counts once; the
        // name of a file given as it is keeps any extension but `.mcap`.
        let given = [d.join("b"), d.join("b/x.mcap"), d.join("b/../b/x.MCAP")];
        let (found, _) = list(&given, false, &out).unwrap();
        let mut names: Vec<String> = name(found).unwrap().into_iter().map(|l| l.name).collect();
        names.sort();
        assert_eq!(names, ["x", "x.MCAP"]);
        assert!(list(&[d.join("missing")], false, &out).is_err());
        // Two logs one name: refused, both named.
        std::fs::write(d.join("b/c/x.mcap"), b"").unwrap();
        let e = name(vec![d.join("a/x.mcap"), d.join("b/c/../x.mcap")]);
        assert!(e.is_ok());
        let e = name(vec![d.join("x.mcap"), d.join("./x.mcap").join("../x.mcap")]).unwrap_err();
        assert!(e.contains("would both be written as `x`"), "{e}");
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
        assert!(failed[1].contains("0.2500"), "{failed:?}");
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
            json!({"name": "a", "status": "ok", "wall_time_s": 1.0}),
            json!({"name": "b<&>", "status": "error", "error": "bad \"magic\"", "wall_time_s": 0.5}),
            json!({"name": "c", "status": "gate_failed", "gates_failed": ["g1", "g2"]}),
        ];
        let x = junit(&logs);
        assert!(x.contains("tests=\"3\" failures=\"1\" errors=\"1\""), "{x}");
        assert!(x.contains("name=\"b&lt;&amp;&gt;\""), "{x}");
        assert!(x.contains("message=\"bad &quot;magic&quot;\""), "{x}");
        assert!(
            x.contains("<failure message=\"g1; g2\" type=\"gate\">"),
            "{x}"
        );
    }

    #[test]
    fn every_log_is_in_exactly_one_shard() {
        let names: Vec<String> = (0..200)
            .map(|k| format!("logs/{k}/run.{}", k * 7))
            .collect();
        for n in [1u64, 2, 3, 7] {
            let mut sizes = vec![0usize; n as usize];
            for name in &names {
                let takers: Vec<u64> = (0..n)
                    .filter(|&i| Shard { index: i, count: n }.takes(name))
                    .collect();
                assert_eq!(takers.len(), 1, "{name} in {takers:?} of {n}");
                sizes[takers[0] as usize] += 1;
            }
            // A fair split: no shard empty or holding more than twice its share.
            assert!(
                sizes
                    .iter()
                    .all(|&s| s > 0 && s <= 2 * names.len() / n as usize),
                "{sizes:?}"
            );
        }
        assert_eq!(parse_shard("2/7"), Ok(Shard { index: 2, count: 7 }));
        for bad in ["7/7", "1/0", "a/3", "3", "-1/3"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
    }
}
