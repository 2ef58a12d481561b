//! `dgkf batch`: the flags mapped onto `dgkf_batch` (which plans, runs, summarises and merges),
//! the progress bar, and the lines printed at the end.

use std::path::PathBuf;

use dgkf_batch::{BatchOptions, Plan, Shard, Status, Summary};

use crate::{settings, Failure};

mod bar;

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
    #[arg(long, value_name = "I/N", value_parser = Shard::parse)]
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

impl From<Gates> for dgkf_batch::Gates {
    fn from(g: Gates) -> Self {
        dgkf_batch::Gates {
            max_heading_sigma_deg: g.max_heading_sigma_deg,
            max_rejected_fraction: g.max_rejected_fraction,
            min_measured_fraction: g.min_measured_fraction,
            max_truth_rms_arcmin: g.max_truth_rms_arcmin,
        }
    }
}

/// A batch's own errors are usage errors (exit 2: 1 means a gate failed).
fn usage(e: dgkf_batch::BatchError) -> Failure {
    Failure::Usage(e.into())
}

pub fn run(args: Args) -> Result<(), Failure> {
    if let Some(BatchCommand::Merge(m)) = args.command {
        let summary = dgkf_batch::merge(&m.summaries, m.summary.as_deref(), m.junit.as_deref())
            .map_err(usage)?;
        summary
            .write(
                m.summary.as_deref(),
                m.junit.as_deref(),
                &mut std::io::stdout().lock(),
            )
            .map_err(usage)?;
        return finish(&summary, m.summary.as_deref());
    }
    let gates = dgkf_batch::Gates::from(args.gates);
    gates
        .check()
        .map_err(|e| Failure::Usage(anyhow::anyhow!(e)))?;
    let settings = settings(args.config.as_deref())?;
    let out_dir = args
        .out_dir
        .ok_or_else(|| Failure::Usage(anyhow::anyhow!("--out-dir is needed")))?;
    let plan = Plan::new(BatchOptions {
        inputs: args.inputs,
        recursive: args.recursive,
        out_dir,
        jobs: args.jobs.map(|j| j as usize),
        smooth: args.smooth,
        summary: args.summary,
        junit: args.junit,
        force: args.force,
        html: args.html,
        shard: args.shard,
        gates,
        command_line: Some(crate::command_line()),
    })
    .map_err(usage)?;
    let bar = bar::BatchBar::new(plan.logs.len());
    let summary = dgkf_batch::run(&plan, &settings, &bar).map_err(usage)?;
    drop(bar);
    finish(&summary, Some(&plan.summary))
}

/// The batch's lines on stderr (the counts, then each log that failed) and its exit status.
fn finish(summary: &Summary, path: Option<&std::path::Path>) -> Result<(), Failure> {
    let c = summary.counts;
    eprintln!(
        "dgkf: {} log(s): {} ok, {} failed a gate, {} could not be processed{}",
        summary.logs.len(),
        c.ok,
        c.gate_failed,
        c.error,
        path.map_or_else(String::new, |p| format!("; summary {}", p.display()))
    );
    for l in &summary.logs {
        match l.status {
            // The error names the file itself.
            Status::Error => eprintln!("dgkf: error: {}", l.error.as_deref().unwrap_or("")),
            Status::GateFailed => eprintln!(
                "dgkf: gate failed: {}: {}",
                l.input,
                l.gates_failed.join("; ")
            ),
            Status::Ok => {}
        }
    }
    match summary.exit_code() {
        0 => Ok(()),
        code => Err(Failure::Exit(code)),
    }
}
