//! `[gnss]`: the GNSS records' sigmas, gate, clock, antenna and positions, and the keys that
//! fix what the self-calibration would otherwise estimate (latency, velocity lag, sigma
//! scales), with their defaults and range checks.

use serde::{Deserialize, Serialize};

use super::numbers::{check, offset_ns, three_numbers};

/// `[gnss]`.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct GnssSection {
    /// Velocity sigma used when a record carries none, m/s.
    pub velocity_sigma_mps: f64,
    /// Innovation gate in sigma (chi-square equivalent for the update's dimension); 0 = off.
    pub gate_sigma: f64,
    /// Time constant of the low-pass on GNSS velocity differences that gives the vehicle
    /// acceleration to the consistent-form models, s.
    pub accel_filter_tau_s: f64,
    /// IMU logs: use GNSS positions (NavSatFix with a covariance) as measurements.
    pub use_positions: bool,
    /// IMU logs: positions whose horizontal sigma exceeds this are not used, m.
    pub position_sigma_max_m: f64,
    /// IMU logs: a position's sigma is taken as at least this, m (unset: as stated).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position_sigma_floor_m: Option<f64>,
    /// Added to every GNSS timestamp (velocity and position), s.
    pub time_offset_s: f64,
    /// IMU logs: the GNSS antenna's position relative to the IMU in base_link (FLU), m.
    #[serde(deserialize_with = "three_numbers")]
    pub antenna_lever_arm_m: [f64; 3],
    /// IMU logs: the GNSS velocity's latency (valid this long before its stamp), s; unset =
    /// estimated from the log (docs/vehicles.md).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency_s: Option<f64>,
    /// IMU logs: the GNSS velocity's lag behind its record's position (it is the velocity
    /// this long before the stamp, after `latency_s`), s; unset = estimated from the log.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity_lag_s: Option<f64>,
    /// IMU logs: every GNSS velocity sigma (the record's, else `velocity_sigma_mps`) is taken
    /// times this; unset = estimated from the innovations (report `gnss.velocity_noise`,
    /// which also has the log's own scatter).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity_sigma_scale: Option<f64>,
    /// IMU logs: every GNSS position sigma is taken times this (before
    /// `position_sigma_floor_m`); unset = estimated from the innovations (report
    /// `gnss.position_noise`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position_sigma_scale: Option<f64>,
    /// IMU logs: each GNSS velocity sigma grows with the horizontal acceleration, `σ² =
    /// (velocity_sigma_scale σ)² + (this |a|)²`, s; unset = estimated from the innovations.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity_sigma_per_accel_s: Option<f64>,
}

impl Default for GnssSection {
    /// The software DG's position use from [`dgkf_nav::SoftwareDgSettings::default`].
    fn default() -> Self {
        let d = dgkf_nav::SoftwareDgSettings::default();
        GnssSection {
            velocity_sigma_mps: 0.1,
            gate_sigma: 5.0,
            accel_filter_tau_s: 1.0,
            use_positions: d.use_positions,
            position_sigma_max_m: d.position_sigma_max_m,
            position_sigma_floor_m: None,
            time_offset_s: 0.0,
            antenna_lever_arm_m: [0.0; 3],
            latency_s: None,
            velocity_lag_s: None,
            velocity_sigma_scale: None,
            position_sigma_scale: None,
            velocity_sigma_per_accel_s: None,
        }
    }
}

/// A `[gnss]` key in seconds within `0..=max` (None stays None).
fn seconds_within(key: &str, v: Option<f64>, max: f64) -> Result<Option<f64>, String> {
    match v {
        Some(v) if !(0.0..=max).contains(&v) => {
            Err(format!("[gnss] {key} must be within 0..{max} s, got {v}"))
        }
        v => Ok(v),
    }
}

/// A `[gnss] *_sigma_scale`: above 0, at most 10.
fn sigma_scale(key: &str, v: Option<f64>) -> Result<Option<f64>, String> {
    match v {
        Some(v) if !(v > 0.0 && v <= 10.0) => Err(format!(
            "[gnss] {key} must be above 0 and at most 10, got {v}"
        )),
        v => Ok(v),
    }
}

impl GnssSection {
    /// `velocity_sigma_mps`, positive.
    pub(super) fn velocity_sigma_mps(&self) -> Result<f64, String> {
        check("[gnss] velocity_sigma_mps", self.velocity_sigma_mps, true)
    }

    /// `gate_sigma`, 0 (off) or positive.
    pub(super) fn gate_sigma(&self) -> Result<f64, String> {
        let gate = self.gate_sigma;
        if !(gate.is_finite() && gate >= 0.0) {
            return Err(format!(
                "[gnss] gate_sigma must be 0 (off) or positive, got {gate}"
            ));
        }
        Ok(gate)
    }

    /// `accel_filter_tau_s`, 0 or positive.
    pub(super) fn accel_filter_tau_s(&self) -> Result<f64, String> {
        check("[gnss] accel_filter_tau_s", self.accel_filter_tau_s, false)
    }

    /// `time_offset_s` in ns.
    pub(super) fn time_offset_ns(&self) -> Result<i64, String> {
        offset_ns("[gnss] time_offset_s", self.time_offset_s)
    }

    /// `latency_s`, within 0..2 s.
    pub(super) fn latency_s(&self) -> Result<Option<f64>, String> {
        seconds_within("latency_s", self.latency_s, 2.0)
    }

    /// `velocity_lag_s`, within 0..1 s.
    pub(super) fn velocity_lag_s(&self) -> Result<Option<f64>, String> {
        seconds_within("velocity_lag_s", self.velocity_lag_s, 1.0)
    }

    /// `velocity_sigma_scale`.
    pub(super) fn velocity_sigma_scale(&self) -> Result<Option<f64>, String> {
        sigma_scale("velocity_sigma_scale", self.velocity_sigma_scale)
    }

    /// `position_sigma_scale`.
    pub(super) fn position_sigma_scale(&self) -> Result<Option<f64>, String> {
        sigma_scale("position_sigma_scale", self.position_sigma_scale)
    }

    /// `velocity_sigma_per_accel_s`, within 0..1 s.
    pub(super) fn velocity_sigma_per_accel_s(&self) -> Result<Option<f64>, String> {
        seconds_within(
            "velocity_sigma_per_accel_s",
            self.velocity_sigma_per_accel_s,
            1.0,
        )
    }

    /// `antenna_lever_arm_m`, each within 100 m.
    pub(super) fn antenna_lever_arm_m(&self) -> Result<[f64; 3], String> {
        let lever_arm = self.antenna_lever_arm_m;
        if lever_arm.iter().any(|v| !v.is_finite() || v.abs() > 100.0) {
            return Err(format!(
                "[gnss] antenna_lever_arm_m must be finite and within 100 m, got {lever_arm:?}"
            ));
        }
        Ok(lever_arm)
    }

    /// `position_sigma_max_m`, positive.
    pub(super) fn position_sigma_max_m(&self) -> Result<f64, String> {
        check(
            "[gnss] position_sigma_max_m",
            self.position_sigma_max_m,
            true,
        )
    }

    /// `position_sigma_floor_m`, 0 (unset) or positive.
    pub(super) fn position_sigma_floor_m(&self) -> Result<f64, String> {
        check(
            "[gnss] position_sigma_floor_m",
            self.position_sigma_floor_m.unwrap_or(0.0),
            false,
        )
    }
}

#[cfg(test)]
mod tests {
    use crate::config::Config;

    /// The range checks' messages as they were when each was written out in `settings`.
    #[test]
    fn seconds_out_of_range_are_named_with_their_range() {
        for (text, expected) in [
            (
                "[gnss]\nlatency_s = 2.5\n",
                "c: [gnss] latency_s must be within 0..2 s, got 2.5",
            ),
            (
                "[gnss]\nvelocity_lag_s = -0.1\n",
                "c: [gnss] velocity_lag_s must be within 0..1 s, got -0.1",
            ),
            (
                "[gnss]\nvelocity_sigma_per_accel_s = 1.5\n",
                "c: [gnss] velocity_sigma_per_accel_s must be within 0..1 s, got 1.5",
            ),
            (
                "[gnss]\nvelocity_sigma_mps = 0.0\n",
                "c: [gnss] velocity_sigma_mps must be positive, got 0",
            ),
            (
                "[gnss]\ngate_sigma = -1.0\n",
                "c: [gnss] gate_sigma must be 0 (off) or positive, got -1",
            ),
        ] {
            let e = Config::parse(text, "c")
                .unwrap()
                .settings("c")
                .unwrap_err()
                .to_string();
            assert_eq!(e, expected);
        }
    }
}
