//! The `dgkf` command line: flags → validated settings → the library.

use std::path::Path;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use dgkf_engine::config::{Config, Settings};

mod cmd;

/// Post-process directional-gyro / IMU and GNSS logs (MCAP) into corrected heading tracks.
#[derive(Debug, Parser)]
#[command(name = "dgkf", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Estimate the DG errors and write corrected headings to an output MCAP.
    Process(cmd::process::Args),
    /// Write a synthetic log with /truth.
    Simulate(cmd::simulate::Args),
    /// List channels, message counts, rates, time span and detected roles.
    Info(cmd::info::Args),
    /// Observability of the model at one operating point.
    Observability(cmd::observability::Args),
    /// Process many logs: outputs, reports, a summary JSON, gates, JUnit XML.
    Batch(cmd::batch::Args),
    /// Make a self-contained HTML QC report of a processed output MCAP.
    Report(cmd::report::Args),
}

/// Exit codes (docs/usage.md): 0 success, 1 the input or a run failed, 2 usage or config error;
/// `dgkf batch`: 1 a gate failed, 2 a log could not be processed.
pub(crate) enum Failure {
    Input(anyhow::Error),
    Usage(anyhow::Error),
    /// This exit status, its reasons already printed (`dgkf batch`: 1 a gate failed, 2 a log
    /// could not be processed).
    Exit(u8),
}

pub(crate) fn settings(config: Option<&Path>) -> Result<Settings, Failure> {
    let (cfg, name) = match config {
        Some(p) => (
            Config::load(p).map_err(|e| Failure::Usage(e.into()))?,
            p.display().to_string(),
        ),
        None => (Config::default(), "default configuration".to_string()),
    };
    cfg.settings(&name).map_err(|e| Failure::Usage(e.into()))
}

/// Writes a command's output to stdout; a failed write (a full disk, a closed pipe) is an error
/// (exit 1), not a panic or a silent loss.
pub(crate) fn write_stdout(text: &str) -> Result<(), Failure> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|_| out.flush())
        .map_err(|e| input_err(anyhow::anyhow!("writing the output to stdout: {e}")))
}

/// A failure of the run itself (exit 1).
pub(crate) fn input_err(e: anyhow::Error) -> Failure {
    Failure::Input(e)
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Process(args) => cmd::process::run(args),
        Command::Simulate(args) => cmd::simulate::run(args),
        Command::Info(args) => cmd::info::run(args),
        Command::Observability(args) => cmd::observability::run(args),
        Command::Batch(args) => cmd::batch::run(args),
        Command::Report(args) => cmd::report::run(args),
    }
}

/// On SIGINT, SIGTERM or SIGHUP: remove the temporary files of the outputs not yet committed
/// and exit with 128 + the signal (130, 143, 129), as a shell reports a killed command.
fn remove_outputs_on_signals() {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) else {
        return;
    };
    std::thread::spawn(move || {
        if let Some(signal) = signals.forever().next() {
            let removed = dgkf_writer::atomic::remove_uncommitted();
            eprintln!(
                "dgkf: stopped by signal {signal}; {removed} unfinished output file(s) removed"
            );
            std::process::exit(128 + signal);
        }
    });
}

/// The command line as the output's provenance records it: `dgkf` and the arguments, each
/// quoted for a POSIX shell when it needs it (the program's own path is left out, so the
/// same command gives the same output wherever dgkf is installed).
fn command_line() -> String {
    std::iter::once("dgkf".to_string())
        .chain(std::env::args_os().skip(1).map(|a| {
            let a = a.to_string_lossy().into_owned();
            let plain = !a.is_empty()
                && a.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_./=:,@%+".contains(c));
            if plain {
                a
            } else {
                format!("'{}'", a.replace('\'', "'\\''"))
            }
        }))
        .collect::<Vec<_>>()
        .join(" ")
}

fn main() -> ExitCode {
    remove_outputs_on_signals();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(e)) => {
            eprintln!("dgkf: error: {e:#}");
            ExitCode::from(1)
        }
        Err(Failure::Usage(e)) => {
            eprintln!("dgkf: error: {e:#}");
            ExitCode::from(2)
        }
        Err(Failure::Exit(code)) => ExitCode::from(code),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The summary and the reports record the engine's version, the binary says its own: one
    /// number.
    #[test]
    fn one_version() {
        assert_eq!(dgkf_engine::VERSION, env!("CARGO_PKG_VERSION"));
    }

    #[test]
    fn parses_process_flags() {
        let cli = Cli::try_parse_from(["dgkf", "process", "in.mcap", "--smooth", "-o", "o.mcap"])
            .unwrap();
        match cli.command {
            Command::Process(a) => {
                assert!(a.smooth);
                assert_eq!(a.output, Some(std::path::PathBuf::from("o.mcap")));
            }
            _ => panic!(),
        }
        assert!(Cli::try_parse_from(["dgkf", "process"]).is_err());
        assert!(Cli::try_parse_from(["dgkf", "observability", "--latitude-deg", "-30"]).is_ok());
        assert_eq!(
            cmd::process::default_output(Path::new("a/b.mcap")),
            std::path::PathBuf::from("a/b.corrected.mcap")
        );
    }
}
