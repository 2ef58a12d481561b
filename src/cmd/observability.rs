//! `dgkf observability`.

use std::path::PathBuf;

use crate::{settings, write_stdout, Failure};

/// The flags of `dgkf observability`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// TOML configuration.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Latitude, deg.
    #[arg(long, default_value_t = 50.0, allow_negative_numbers = true)]
    pub latitude_deg: f64,
    /// Speed, m/s.
    #[arg(long, default_value_t = 20.0)]
    pub speed_mps: f64,
    /// Heading, deg clockwise from north.
    #[arg(long, default_value_t = 45.0, allow_negative_numbers = true)]
    pub heading_deg: f64,
    /// Vehicle east acceleration, m/s² (matters for the consistent-form model).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    accel_east_mps2: f64,
    /// Vehicle north acceleration, m/s² (matters for the consistent form with the east
    /// channel, `dg15-consistent`).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    accel_north_mps2: f64,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<(), Failure> {
    let settings = settings(args.config.as_deref())?;
    for (flag, v) in [
        ("--latitude-deg", args.latitude_deg),
        ("--speed-mps", args.speed_mps),
        ("--heading-deg", args.heading_deg),
        ("--accel-east-mps2", args.accel_east_mps2),
        ("--accel-north-mps2", args.accel_north_mps2),
    ] {
        if !v.is_finite() {
            return Err(Failure::Usage(anyhow::anyhow!(
                "{flag} must be a finite number, got {v}"
            )));
        }
    }
    if args.latitude_deg.abs() > 90.0 {
        return Err(Failure::Usage(anyhow::anyhow!(
            "--latitude-deg must be within ±90, got {}",
            args.latitude_deg
        )));
    }
    let text = dgkf_engine::observability::observability_text(
        &settings,
        args.latitude_deg,
        args.speed_mps,
        args.heading_deg,
        args.accel_east_mps2,
        args.accel_north_mps2,
        args.json,
    )
    // A model whose parameters make the analysis overflow: the configuration's fault.
    .map_err(|e| Failure::Usage(anyhow::anyhow!("observability: {e}")))?;
    write_stdout(&text)
}
