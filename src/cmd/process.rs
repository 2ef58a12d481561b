//! `dgkf process`.

use std::path::Path;

use dgkf_engine::{process, ProcessError, ProcessOptions};
use dgkf_writer::WriteError;
use std::path::PathBuf;

use crate::{input_err, settings, Failure};

/// The flags of `dgkf process`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Input MCAP log.
    pub input: PathBuf,
    /// Output MCAP (default: INPUT.corrected.mcap beside the input).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// TOML configuration (every key optional; see docs/usage.md).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Also run the RTS smoother over the whole log (/dgkf/smoothed/*).
    #[arg(long)]
    pub smooth: bool,
    /// Write the run report (JSON) here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Also write the HTML QC report of the output here (as `dgkf report` makes it).
    #[arg(long, value_name = "FILE")]
    pub html: Option<PathBuf>,
    /// Do not copy the input channels into the output.
    #[arg(long)]
    pub no_passthrough: bool,
    /// Fail on the first bad record instead of skipping it.
    #[arg(long)]
    pub strict: bool,
    /// Drop GNSS records in a window START:DURATION (seconds from the first GNSS record)
    /// to test dead reckoning; repeatable.
    #[arg(
        long = "gnss-outage",
        value_name = "START:DURATION",
        value_parser = parse_outage,
        allow_hyphen_values = true
    )]
    pub gnss_outage: Vec<(f64, f64)>,
}

/// `START:DURATION` in seconds (start ≥ 0, duration > 0).
pub(crate) fn parse_outage(s: &str) -> Result<(f64, f64), String> {
    let (a, d) = s
        .split_once(':')
        .ok_or_else(|| format!("`{s}` is not START:DURATION (seconds)"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|_| format!("`{v}` in `{s}` is not a number of seconds"))
    };
    let (start, duration) = (num(a)?, num(d)?);
    if !(start.is_finite() && start >= 0.0 && duration.is_finite() && duration > 0.0) {
        return Err(format!(
            "`{s}`: START must be >= 0 and DURATION > 0 (seconds)"
        ));
    }
    Ok((start, duration))
}

pub(crate) fn default_output(input: &Path) -> PathBuf {
    let stem = input
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "output".into());
    input.with_file_name(format!("{stem}.corrected.mcap"))
}

pub fn run(args: Args) -> Result<(), Failure> {
    let Args {
        input,
        output,
        config,
        smooth,
        report,
        html,
        no_passthrough,
        strict,
        gnss_outage,
    } = args;
    let settings = settings(config.as_deref())?;
    let output = output.unwrap_or_else(|| default_output(&input));
    // The page is opened (under a temporary name) before anything is read: one that cannot be
    // written fails first, and a failed run leaves none.
    let page = match &html {
        Some(h) => {
            for (what, other) in [
                ("output", Some(output.as_path())),
                ("report", report.as_deref()),
            ] {
                if other.is_some_and(|o| dgkf_writer::atomic::same_file(h, o)) {
                    return Err(Failure::Usage(anyhow::anyhow!(
                        "refusing to write {}: it is also the {what}",
                        h.display()
                    )));
                }
            }
            Some(dgkf_report::Pending::create(h, None, &[&input]).map_err(super::report::failure)?)
        }
        None => None,
    };
    let options = ProcessOptions {
        smooth,
        no_passthrough,
        strict,
        gnss_outages: gnss_outage,
        report,
        no_progress: false,
        command_line: Some(crate::command_line()),
    };
    let rep = process(&input, &output, &settings, &options).map_err(|e| match e {
        // Outputs that would destroy data (refused before anything is read) are a usage error.
        ProcessError::Write(WriteError::Refused { .. }) => Failure::Usage(e.into()),
        e => input_err(e.into()),
    })?;
    eprintln!("dgkf: {}, wrote {}", rep.summary(), output.display());
    for w in &rep.warnings {
        eprintln!("dgkf: warning: {w}");
    }
    if let (Some(h), Some(page)) = (&html, page) {
        let page = page.finish(&output).map_err(super::report::failure)?;
        super::report::wrote(&page, h);
    }
    for (topic, c) in &rep.channels {
        if c.derived_velocities > 0 {
            eprintln!(
                "dgkf: no GNSS velocity topic: {} velocities derived from the positions of {topic}",
                c.derived_velocities
            );
        }
    }
    Ok(())
}
