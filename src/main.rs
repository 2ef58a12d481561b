//! The `dgkf` command line: flags → validated settings → the library.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use dgkf_engine::config::{Config, Settings};
use dgkf_engine::{process, ProcessOptions};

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
    Process {
        /// Input MCAP log.
        input: PathBuf,
        /// Output MCAP (default: INPUT.corrected.mcap beside the input).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// TOML configuration (every key optional; see docs/usage.md).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Also run the RTS smoother over the whole log (/dgkf/smoothed/*).
        #[arg(long)]
        smooth: bool,
        /// Write the run report (JSON) here.
        #[arg(long)]
        report: Option<PathBuf>,
        /// Do not copy the input channels into the output.
        #[arg(long)]
        no_passthrough: bool,
        /// Fail on the first bad record instead of skipping it.
        #[arg(long)]
        strict: bool,
        /// Drop GNSS records in a window START:DURATION (seconds from the first GNSS record)
        /// to test dead reckoning; repeatable.
        #[arg(
            long = "gnss-outage",
            value_name = "START:DURATION",
            value_parser = parse_outage,
            allow_hyphen_values = true
        )]
        gnss_outage: Vec<(f64, f64)>,
    },
    /// Write a synthetic log with /truth.
    Simulate {
        /// Built-in scenario name or a scenario TOML file.
        #[arg(long, default_value = "reference")]
        scenario: String,
        /// Random seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output MCAP.
        #[arg(short, long)]
        output: PathBuf,
        /// Also write the `process` configuration matching the scenario's error model and
        /// its device filter (so a replay reproduces the device's estimates).
        #[arg(long)]
        config_out: Option<PathBuf>,
    },
    /// List channels, message counts, rates, time span and detected roles.
    Info {
        /// Input MCAP.
        input: PathBuf,
        /// TOML configuration (for [topics] overrides).
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Observability of the model at one operating point.
    Observability {
        /// TOML configuration.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Latitude, deg.
        #[arg(long, default_value_t = 50.0, allow_negative_numbers = true)]
        latitude_deg: f64,
        /// Speed, m/s.
        #[arg(long, default_value_t = 20.0)]
        speed_mps: f64,
        /// Heading, deg clockwise from north.
        #[arg(long, default_value_t = 45.0, allow_negative_numbers = true)]
        heading_deg: f64,
        /// Vehicle east acceleration, m/s² (matters for the consistent-form model).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        accel_east_mps2: f64,
        /// Vehicle north acceleration, m/s² (matters for the consistent form with the east
        /// channel, `dg15-consistent`).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        accel_north_mps2: f64,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// `START:DURATION` in seconds (start ≥ 0, duration > 0).
fn parse_outage(s: &str) -> Result<(f64, f64), String> {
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

/// Exit codes (docs/usage.md): 0 success, 1 the input or a run failed, 2 usage or config error.
enum Failure {
    Input(anyhow::Error),
    Usage(anyhow::Error),
}

fn settings(config: Option<&Path>) -> Result<Settings, Failure> {
    let (cfg, name) = match config {
        Some(p) => (
            Config::load(p).map_err(|e| Failure::Usage(e.into()))?,
            p.display().to_string(),
        ),
        None => (Config::default(), "default configuration".to_string()),
    };
    cfg.settings(&name).map_err(|e| Failure::Usage(e.into()))
}

fn default_output(input: &Path) -> PathBuf {
    let stem = input
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "output".into());
    input.with_file_name(format!("{stem}.corrected.mcap"))
}

fn run(cli: Cli) -> Result<(), Failure> {
    let input_err = |e: anyhow::Error| Failure::Input(e);
    match cli.command {
        Command::Process {
            input,
            output,
            config,
            smooth,
            report,
            no_passthrough,
            strict,
            gnss_outage,
        } => {
            let settings = settings(config.as_deref())?;
            let output = output.unwrap_or_else(|| default_output(&input));
            if output == input {
                return Err(Failure::Usage(anyhow::anyhow!(
                    "the output {} would overwrite the input",
                    output.display()
                )));
            }
            let options = ProcessOptions {
                smooth,
                no_passthrough,
                strict,
                gnss_outages: gnss_outage,
            };
            let rep =
                process(&input, &output, &settings, &options).map_err(|e| input_err(e.into()))?;
            if let Some(path) = report {
                let text = serde_json::to_vec_pretty(&rep).map_err(|e| input_err(e.into()))?;
                dgkf_writer::atomic::write_all(&path, &text).map_err(|e| input_err(e.into()))?;
            }
            eprintln!(
                "dgkf: {} epochs ({} measured, {} coasted; {} rejected by the gate), final gamma {:.2} ± {:.2} arcmin, wrote {}",
                rep.epochs,
                rep.gnss.epochs,
                rep.gnss.coast_epochs,
                rep.gnss.rejected,
                rep.final_estimate.gamma_arcmin,
                rep.final_estimate.gamma_sigma_arcmin,
                output.display()
            );
            Ok(())
        }
        Command::Simulate {
            scenario,
            seed,
            output,
            config_out,
        } => {
            // Strapdown IMU logs (issue 6): a built-in name or a TOML file with `legs`.
            let imu = match dgkf_sim::imu::ImuScenario::built_in(&scenario) {
                Some(s) => Some(s),
                None => match std::fs::read_to_string(&scenario) {
                    Ok(text) if dgkf_sim::imu::ImuScenario::is_imu_toml(&text) => Some(
                        dgkf_sim::imu::ImuScenario::from_toml(&text, &scenario)
                            .map_err(|e| Failure::Usage(e.into()))?,
                    ),
                    _ => None,
                },
            };
            if let Some(imu) = imu {
                if config_out.is_some() {
                    return Err(Failure::Usage(anyhow::anyhow!(
                        "--config-out is for DG scenarios; `{scenario}` is an IMU-log scenario"
                    )));
                }
                let st = dgkf_sim::imu::simulate_imu(&imu, seed, &output)
                    .map_err(|e| input_err(e.into()))?;
                eprintln!(
                    "dgkf: simulated {:.0} s of strapdown IMU ({} IMU, {} GNSS records, {} GNSS outliers, {}), wrote {}",
                    imu.duration_s(),
                    st.imu_records,
                    st.gnss_records,
                    st.gnss_outliers,
                    imu.encoding,
                    output.display()
                );
                return Ok(());
            }
            let sc =
                dgkf_sim::Scenario::resolve(&scenario).map_err(|e| Failure::Usage(e.into()))?;
            if let Some(path) = config_out {
                dgkf_writer::atomic::write_all(&path, sc.config_toml().as_bytes())
                    .map_err(|e| input_err(e.into()))?;
            }
            let stats = dgkf_sim::simulate(&sc, seed, &output).map_err(|e| input_err(e.into()))?;
            eprintln!(
                "dgkf: simulated {:.0} s ({} DG, {} GNSS records, {} GNSS outliers), wrote {}",
                stats.duration_s,
                stats.dg_records,
                stats.gnss_records,
                stats.gnss_outliers,
                output.display()
            );
            Ok(())
        }
        Command::Info { input, config } => {
            let settings = settings(config.as_deref())?;
            let channels = dgkf_reader::info::summarize(&input, &settings.topics)
                .map_err(|e| input_err(e.into()))?;
            let mut out = std::io::stdout().lock();
            let (first, last) = channels.iter().fold((u64::MAX, 0), |(a, b), c| {
                (a.min(c.first_ns), b.max(c.last_ns))
            });
            let _ = writeln!(out, "{}", input.display());
            if channels.is_empty() {
                let _ = writeln!(out, "no messages");
                return Ok(());
            }
            let _ = writeln!(
                out,
                "time span: {:.3} s ({:.3} .. {:.3} s log time)",
                (last - first) as f64 * 1e-9,
                first as f64 * 1e-9,
                last as f64 * 1e-9
            );
            let _ = writeln!(
                out,
                "{:<28} {:<46} {:>9} {:>9} {:>8}  role",
                "topic", "schema (encoding)", "messages", "rate Hz", "span s"
            );
            for c in &channels {
                let _ = writeln!(
                    out,
                    "{:<28} {:<46} {:>9} {:>9.2} {:>8.1}  {}",
                    c.topic,
                    format!("{} ({})", c.schema, c.encoding),
                    c.messages,
                    c.rate_hz(),
                    (c.last_ns - c.first_ns) as f64 * 1e-9,
                    c.role.map(|r| r.name()).unwrap_or("-")
                );
            }
            Ok(())
        }
        Command::Observability {
            config,
            latitude_deg,
            speed_mps,
            heading_deg,
            accel_east_mps2,
            accel_north_mps2,
            json,
        } => {
            let settings = settings(config.as_deref())?;
            let text = dgkf_engine::observability::observability_text(
                &settings,
                latitude_deg,
                speed_mps,
                heading_deg,
                accel_east_mps2,
                accel_north_mps2,
                json,
            );
            print!("{text}");
            Ok(())
        }
    }
}

fn main() -> ExitCode {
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
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_process_flags() {
        let cli = Cli::try_parse_from(["dgkf", "process", "in.mcap", "--smooth", "-o", "o.mcap"])
            .unwrap();
        match cli.command {
            Command::Process { smooth, output, .. } => {
                assert!(smooth);
                assert_eq!(output, Some(PathBuf::from("o.mcap")));
            }
            _ => panic!(),
        }
        assert!(Cli::try_parse_from(["dgkf", "process"]).is_err());
        assert!(Cli::try_parse_from(["dgkf", "observability", "--latitude-deg", "-30"]).is_ok());
        assert_eq!(
            default_output(Path::new("a/b.mcap")),
            PathBuf::from("a/b.corrected.mcap")
        );
    }
}
