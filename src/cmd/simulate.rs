//! `dgkf simulate`.

use std::path::PathBuf;

use crate::{input_err, Failure};

/// The flags of `dgkf simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Built-in scenario name or a scenario TOML file.
    #[arg(long, default_value = "reference")]
    pub scenario: String,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output MCAP.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Also write the `process` configuration matching the scenario's error model and
    /// its device filter (so a replay reproduces the device's estimates).
    #[arg(long)]
    pub config_out: Option<PathBuf>,
    /// The encoding of an IMU-log scenario, overriding its `encoding` key: `json`, `ros2` or
    /// `px4` (px4_msgs SensorCombined, SensorGps and VehicleAttitude, as PX4 publishes them
    /// over its ROS 2 bridge).
    #[arg(long, value_parser = ["json", "ros2", "px4"])]
    pub encoding: Option<String>,
}

pub fn run(args: Args) -> Result<(), Failure> {
    let Args {
        scenario,
        seed,
        output,
        config_out,
        encoding,
    } = args;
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
    if let Some(mut imu) = imu {
        if let Some(e) = encoding {
            imu.encoding = e;
        }
        if config_out.is_some() {
            return Err(Failure::Usage(anyhow::anyhow!(
                "--config-out is for DG scenarios; `{scenario}` is an IMU-log scenario"
            )));
        }
        let st =
            dgkf_sim::imu::simulate_imu(&imu, seed, &output).map_err(|e| input_err(e.into()))?;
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
    if encoding.is_some() {
        return Err(Failure::Usage(anyhow::anyhow!(
            "--encoding is for IMU-log scenarios; `{scenario}` is a DG scenario"
        )));
    }
    let sc = dgkf_sim::Scenario::resolve(&scenario).map_err(|e| Failure::Usage(e.into()))?;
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
