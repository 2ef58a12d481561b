//! The IMU-log scenarios: the drive (legs), the sensors and receiver, and a car's true motion
//! along the drive (the other vehicles', the motion by kind and the checks: vehicle.rs; the
//! built-ins and scenario files: built_in.rs).

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// One leg of the motion. A car (`vehicle = "car"`, the default) uses `accel_mps2`,
/// `yaw_rate_deg_s` and `pitch_rate_deg_s`: for `duration_s` it accelerates along the path, turns
/// and pitches at those constant rates. The other vehicles (docs/vehicles.md) use the fields
/// marked with their names; their changes follow the raised-cosine ramp
/// `s(u) = u − sin(2πu)/(2π)` over the leg (zero rate at both ends, so accelerations and
/// attitudes are continuous).
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Leg {
    /// Length of the leg, s.
    pub duration_s: f64,
    /// Car: acceleration along the path, m/s² (speed is clamped at 0).
    #[serde(default)]
    pub accel_mps2: f64,
    /// Car: heading rate; multirotor: body yaw rate; walker: course rate (constant over the
    /// leg). Deg/s, positive clockwise (a right turn).
    #[serde(default)]
    pub yaw_rate_deg_s: f64,
    /// Car: pitch rate, deg/s, positive nose up.
    #[serde(default)]
    pub pitch_rate_deg_s: f64,
    /// Multirotor: body yaw change; walker: course change over the leg (raised cosine, on top
    /// of `yaw_rate_deg_s`). Deg, positive clockwise.
    #[serde(default)]
    pub yaw_change_deg: f64,
    /// Multirotor: velocity change over the leg, ENU, m/s (raised cosine: the acceleration
    /// `2 sin²(πu) Δv/T` peaks at 2Δv/T mid-leg).
    #[serde(default)]
    pub velocity_change_enu_mps: [f64; 3],
    /// Fixed-wing: airspeed change; walker: walking speed change over the leg, m/s (raised
    /// cosine).
    #[serde(default)]
    pub speed_change_mps: f64,
    /// Fixed-wing: bank at the end of the leg, deg, positive right wing down (a right turn):
    /// the turn rate ramps (raised cosine) from the last leg's to `g·tan(bank)/airspeed`, and
    /// the bank follows the coordinated-turn law `tan(bank) = airspeed·turn rate/g`.
    #[serde(default)]
    pub bank_deg: f64,
}

/// What carries the IMU: how its attitude follows its motion (docs/vehicles.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Vehicle {
    /// Body along the velocity, pitched by the legs (the drive).
    #[default]
    Car,
    /// Body yaw free of the velocity; thrust along body z, so the body tilts with the
    /// horizontal acceleration (`tan tilt = a_h/(g + a_up)`).
    Multirotor,
    /// Body along the air velocity (velocity − wind: crab), level, banked in coordinated turns.
    FixedWing,
    /// Body along the course plus a gait's yaw and roll sway; bounce and surge on the velocity.
    Walker,
}

/// A walker's gait: oscillations of the given amplitudes at `speed_mps`, scaled by the walking
/// speed / `speed_mps` (none when standing).
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gait {
    /// Step frequency, Hz: bounce and surge; the sway goes at half of it (once a stride).
    pub step_hz: f64,
    /// The walking speed at which the amplitudes hold, m/s.
    pub speed_mps: f64,
    /// Vertical bounce amplitude, m (height `± bounce_m`).
    pub bounce_m: f64,
    /// Fore-aft speed oscillation amplitude, m/s.
    pub surge_mps: f64,
    /// Body yaw sway amplitude, deg.
    pub yaw_sway_deg: f64,
    /// Body roll sway amplitude, deg.
    pub roll_sway_deg: f64,
}

/// An IMU-log scenario (TOML; every key optional).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuScenario {
    /// `json` (dgkf.Imu, dgkf.GnssVelocity), `ros2` (sensor_msgs/Imu, NavSatFix, Twist, tf)
    /// or `px4` (px4_msgs SensorCombined, SensorGps, VehicleAttitude: [`crate::px4`]).
    pub encoding: String,
    /// Start position: latitude, deg.
    pub latitude_deg: f64,
    /// Longitude, deg.
    pub longitude_deg: f64,
    /// Height, m.
    pub height_m: f64,
    /// Initial heading of base_link, deg clockwise from north.
    pub heading_deg: f64,
    /// What carries the IMU (`car`, `multirotor`, `fixed-wing`, `walker`).
    pub vehicle: Vehicle,
    /// Multirotor: velocity at the start, ENU, m/s.
    pub initial_velocity_enu_mps: [f64; 3],
    /// Fixed-wing: airspeed at the start; walker: walking speed at the start, m/s.
    pub initial_speed_mps: f64,
    /// Fixed-wing: the steady wind (the air's velocity), east and north, m/s.
    pub wind_en_mps: [f64; 2],
    /// Walker: the gait.
    pub gait: Gait,
    /// The motion, leg after leg.
    pub legs: Vec<Leg>,
    /// IMU rate, Hz.
    pub imu_rate_hz: f64,
    /// GNSS rate, Hz.
    pub gnss_rate_hz: f64,
    /// Mounting base_link → IMU frame, roll/pitch/yaw deg (docs: `Mounting`).
    pub mounting_rpy_deg: [f64; 3],
    /// Gyro bias per IMU axis, deg/h (constant).
    pub gyro_bias_deg_h: [f64; 3],
    /// Gyro white noise per IMU axis, deg/s (per sample).
    pub gyro_noise_deg_s: [f64; 3],
    /// Gyro vibration per IMU axis, deg/s RMS: a sinusoid at `vibration_hz` with a random
    /// phase per axis (engine and road vibration: large per sample, nothing at low frequency).
    pub gyro_vibration_deg_s: [f64; 3],
    /// Vibration frequency, Hz.
    pub vibration_hz: f64,
    /// Accelerometer bias per IMU axis, m/s² (constant).
    pub accel_bias_mps2: [f64; 3],
    /// Accelerometer white noise, m/s² (per sample).
    pub accel_noise_mps2: f64,
    /// GNSS velocity noise per component, m/s.
    pub gnss_velocity_sigma_mps: f64,
    /// GNSS horizontal position noise, m.
    pub gnss_position_sigma_m: f64,
    /// The GNSS antenna's position relative to the IMU in base_link (FLU), m: the GNSS
    /// records are the antenna's motion.
    pub gnss_lever_arm_m: [f64; 3],
    /// Every this many GNSS records one is an outlier (0: none).
    pub gnss_outlier_every: usize,
    /// The outlier's error on the north velocity, m/s.
    pub gnss_outlier_mps: f64,
    /// Start time, Unix s.
    pub start_unix_s: f64,
    /// Car: the legs driven this many times over (a lap must end at rest and level; the
    /// heading carries on from lap to lap). Unset: once. For long logs (data/scenarios/day.toml).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub laps: Option<u32>,
    /// `/truth` rate, Hz (a whole fraction of the IMU rate). Unset: one record per IMU sample.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth_rate_hz: Option<f64>,
}

impl Default for ImuScenario {
    /// `imu-drive`: five minutes with two stops, right and left turns and a hill, an IMU of the
    /// real drive's grade (biases of hundreds of deg/h, one noisy gyro axis, accelerometer
    /// biases of ~10 mg), mounted turned ~180° about z as there.
    fn default() -> Self {
        let leg = |duration_s, accel_mps2, yaw_rate_deg_s, pitch_rate_deg_s| Leg {
            duration_s,
            accel_mps2,
            yaw_rate_deg_s,
            pitch_rate_deg_s,
            ..Leg::default()
        };
        ImuScenario {
            encoding: "json".into(),
            latitude_deg: 40.097,
            longitude_deg: -105.147,
            height_m: 1600.0,
            heading_deg: 30.0,
            vehicle: Vehicle::Car,
            initial_velocity_enu_mps: [0.0; 3],
            initial_speed_mps: 0.0,
            wind_en_mps: [0.0; 2],
            gait: Gait::default(),
            legs: vec![
                leg(20.0, 0.0, 0.0, 0.0),   // at rest: levelling
                leg(10.0, 1.2, 0.0, 0.0),   // to 12 m/s
                leg(30.0, 0.0, 0.0, 0.0),   // straight
                leg(9.0, 0.0, 10.0, 0.0),   // right turn, 90°
                leg(20.0, 0.0, 0.0, 0.0),   // straight
                leg(5.0, 0.0, 0.0, 0.6),    // onto a 3° hill
                leg(30.0, 0.0, 0.0, 0.0),   // climbing
                leg(5.0, 0.0, 0.0, -0.6),   // level again
                leg(8.0, -1.5, 0.0, 0.0),   // stop
                leg(15.0, 0.0, 0.0, 0.0),   // stopped
                leg(8.0, 1.5, 0.0, 0.0),    // to 12 m/s
                leg(18.0, 0.0, -10.0, 0.0), // left turn, 180°
                leg(40.0, 0.0, 0.0, 0.0),   // straight
                leg(6.0, 0.5, 3.0, 0.0),    // a gentle right curve, speeding up
                leg(40.0, 0.0, 0.0, 0.0),   // straight at 15 m/s
                leg(10.0, -1.5, 0.0, 0.0),  // stop
                leg(15.0, 0.0, 0.0, 0.0),   // stopped
            ],
            imu_rate_hz: 100.0,
            gnss_rate_hz: 4.0,
            mounting_rpy_deg: [0.6, -6.8, 174.6],
            gyro_bias_deg_h: [90.0, 260.0, 620.0],
            // The real drive at rest (scripts/strapdown_figures.py, "The start"): per-sample
            // std (0.68, 2.64, 0.06) deg/s on the IMU axes, but its 1 s means scatter only
            // (0.005, 0.017, 0.002) deg/s — vibration, not white noise: white noise of the 1 s
            // scatter (×√100 per sample) plus vibration of the per-sample size.
            gyro_noise_deg_s: [0.05, 0.17, 0.03],
            gyro_vibration_deg_s: [0.68, 2.6, 0.0],
            vibration_hz: 23.0,
            accel_bias_mps2: [0.08, -0.05, 0.1],
            accel_noise_mps2: 0.05,
            gnss_velocity_sigma_mps: 0.05,
            gnss_position_sigma_m: 0.02,
            gnss_lever_arm_m: [0.0; 3],
            gnss_outlier_every: 0,
            gnss_outlier_mps: 5.0,
            start_unix_s: 1_751_990_000.0,
            laps: None,
            truth_rate_hz: None,
        }
    }
}

/// The true motion at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motion {
    /// base_link → ENU.
    pub q_nb: UnitQuaternion<f64>,
    /// Velocity, ENU, m/s.
    pub velocity_enu_mps: Vector3<f64>,
    /// Acceleration relative to the Earth, ENU, m/s².
    pub accel_enu_mps2: Vector3<f64>,
    /// Body rate relative to the platform (ENU) in base_link, rad/s.
    pub omega_nb_b_radps: Vector3<f64>,
    /// Heading of base_link's x axis, deg clockwise from north in [0, 360).
    pub heading_deg: f64,
}

/// base_link (FLU) → ENU for heading ψ (clockwise from north) and pitch θ (nose up):
/// `Rz(π/2 − ψ) · Ry(−θ)`.
fn attitude(heading_rad: f64, pitch_rad: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(
        &Vector3::z_axis(),
        std::f64::consts::FRAC_PI_2 - heading_rad,
    ) * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -pitch_rad)
}

impl ImuScenario {
    /// Total length of the drive (every lap), s.
    pub fn duration_s(&self) -> f64 {
        self.lap_s() * f64::from(self.laps.unwrap_or(1))
    }

    /// Length of one pass over the legs, s.
    fn lap_s(&self) -> f64 {
        self.legs.iter().map(|l| l.duration_s).sum()
    }

    /// A car's motion at `t`: speed, heading and pitch integrated leg by leg (each piecewise
    /// linear in time), the body along the velocity. Lap `k` (of [`ImuScenario::laps`]) starts
    /// at rest and level, turned by `k` times the legs' heading change.
    pub(super) fn car_motion(&self, t: f64) -> Motion {
        let (lap_s, mut heading) = (self.lap_s(), self.heading_deg.to_radians());
        let mut t = t;
        if self.laps.is_some() && t >= lap_s {
            let k = (t / lap_s).floor();
            t -= k * lap_s;
            heading += k * self.lap_turn_rad();
        }
        let (mut speed, mut pitch) = (0.0f64, 0.0f64);
        let (mut accel, mut yaw_rate, mut pitch_rate) = (0.0, 0.0, 0.0);
        let mut start = 0.0;
        for leg in &self.legs {
            let dt = (t - start).clamp(0.0, leg.duration_s);
            let a = leg.accel_mps2;
            // Speed is clamped at zero: a deceleration leg ends at rest.
            let v_end = (speed + a * dt).max(0.0);
            heading += leg.yaw_rate_deg_s.to_radians() * dt;
            pitch += leg.pitch_rate_deg_s.to_radians() * dt;
            if t < start + leg.duration_s {
                accel = if v_end > 0.0 || a > 0.0 { a } else { 0.0 };
                yaw_rate = leg.yaw_rate_deg_s.to_radians();
                pitch_rate = leg.pitch_rate_deg_s.to_radians();
                speed = v_end;
                break;
            }
            speed = v_end;
            start += leg.duration_s;
            (accel, yaw_rate, pitch_rate) = (0.0, 0.0, 0.0);
        }
        let q_nb = attitude(heading, pitch);
        let dir = q_nb * Vector3::x();
        // d(dir)/dt from the heading and pitch rates.
        let (sh, ch) = heading.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        let ddir = Vector3::new(
            ch * cp * yaw_rate - sh * sp * pitch_rate,
            -sh * cp * yaw_rate - ch * sp * pitch_rate,
            cp * pitch_rate,
        );
        // ω_nb: −ψ' about the platform's up axis, then −θ' about the body's y (left) axis.
        let omega_nb_b = q_nb.inverse() * Vector3::new(0.0, 0.0, -yaw_rate)
            + Vector3::new(0.0, -pitch_rate, 0.0);
        Motion {
            q_nb,
            velocity_enu_mps: dir * speed,
            accel_enu_mps2: dir * accel + ddir * speed,
            omega_nb_b_radps: omega_nb_b,
            heading_deg: dgkf_core::units::wrap_heading_deg(heading.to_degrees()),
        }
    }

    /// The heading change over one pass of a car's legs, rad.
    fn lap_turn_rad(&self) -> f64 {
        self.legs
            .iter()
            .map(|l| (l.yaw_rate_deg_s * l.duration_s).to_radians())
            .sum()
    }

    /// `laps` and `truth_rate_hz`: a lap that ends moving or pitched would jump.
    pub(super) fn validate_laps(&self) -> Result<(), String> {
        if let Some(laps) = self.laps {
            if laps == 0 || self.vehicle != Vehicle::Car {
                return Err("laps must be 1 or more, for vehicle = \"car\" only".into());
            }
            let end = Self {
                laps: None,
                ..self.clone()
            }
            .car_motion(self.lap_s());
            let pitch_deg: f64 = self
                .legs
                .iter()
                .map(|l| l.pitch_rate_deg_s * l.duration_s)
                .sum();
            if end.velocity_enu_mps.norm() > 1e-9 || pitch_deg.abs() > 1e-9 {
                return Err(format!(
                    "laps: a lap must end at rest and level, it ends at {:.3} m/s and {pitch_deg:.3}° pitch",
                    end.velocity_enu_mps.norm()
                ));
            }
        }
        if let Some(hz) = self.truth_rate_hz {
            let every = self.imu_rate_hz / hz;
            let samples = self.duration_s() * self.imu_rate_hz;
            if !(hz.is_finite()
                && hz > 0.0
                && every >= 1.0
                && every <= samples
                && (every - every.round()).abs() < 1e-9)
                || self.encoding == "px4"
            {
                return Err(format!(
                    "truth_rate_hz must divide the IMU rate ({} Hz) and needs encoding json or ros2, got {hz}",
                    self.imu_rate_hz
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// data/scenarios/day.toml: 24 h of 10 min laps, each starting where the last ended (at
    /// rest, level, the heading turned by the lap's turns); a lap that ends moving is refused.
    #[test]
    fn laps_join_up() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/scenarios/day.toml");
        let day = ImuScenario::from_toml(&std::fs::read_to_string(path).unwrap(), "day").unwrap();
        assert_eq!(day.duration_s(), 86_400.0);
        assert_eq!((day.imu_rate_hz, day.gnss_rate_hz), (200.0, 10.0));
        let lap = day.lap_s();
        assert_eq!(lap, 600.0);
        for k in [1.0, 2.0, 143.0] {
            let (before, after) = (day.motion(k * lap - 1e-6), day.motion(k * lap));
            assert!((before.velocity_enu_mps - after.velocity_enu_mps).norm() < 1e-9);
            assert!(after.velocity_enu_mps.norm() == 0.0);
            assert!(before.q_nb.angle_to(&after.q_nb) < 1e-9, "lap {k}");
        }
        // The lap turns by +90 − 180 + 18 = −72°.
        let turned = day.motion(lap).heading_deg - day.motion(0.0).heading_deg;
        assert!((turned.rem_euclid(360.0) - 288.0).abs() < 1e-9, "{turned}");
        let mut moving = day.clone();
        moving.legs.pop();
        moving.legs.pop();
        assert!(moving.validate().unwrap_err().contains("must end at rest"));
        let odd = ImuScenario {
            truth_rate_hz: Some(7.0),
            ..day.clone()
        };
        assert!(odd.validate().unwrap_err().contains("truth_rate_hz"));
    }

    /// data/scenarios/NAME.toml is the built-in `NAME`, key for key (imu-drive and the
    /// vehicles).
    #[test]
    fn the_scenario_file_is_the_built_in() {
        for name in ["imu-drive", "multirotor", "fixed-wing", "walker"] {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join(format!("../../data/scenarios/{name}.toml"));
            let text = std::fs::read_to_string(&path).unwrap();
            assert!(ImuScenario::is_imu_toml(&text), "{name}");
            let from_file = ImuScenario::from_toml(&text, name).unwrap();
            assert_eq!(from_file, ImuScenario::built_in(name).unwrap(), "{name}");
        }
    }
}
