//! Where IMU-log scenarios come from: the built-ins by name ([`IMU_BUILT_IN`]) — the drive, and
//! the vehicle scenarios (docs/vehicles.md; each also as data/scenarios/NAME.toml)
//! `multirotor`, `fixed-wing` and `walker`, all in the ROS 2 encoding — and scenario files
//! (`ImuScenario::from_toml`, checked by `ImuScenario::validate`, vehicle.rs).

use super::scenario::{Gait, ImuScenario, Leg, Vehicle};
use crate::SimError;

/// A multirotor leg: velocity change (east, north, up) and body yaw change over `duration_s`.
fn hop(duration_s: f64, dv_enu_mps: [f64; 3], yaw_change_deg: f64) -> Leg {
    Leg {
        duration_s,
        velocity_change_enu_mps: dv_enu_mps,
        yaw_change_deg,
        ..Leg::default()
    }
}

/// `multirotor`: 213 s of flight that starts in the air, flying sideways at 3.6 m/s (body yaw
/// 300°, course 34°): stops, yaws in place (90°, −120°, 180° at up to 60°/s), climbs and
/// descends at 1–2 m/s, flies backwards at 6 m/s, sideways while yawing, forwards at 7 m/s,
/// strafes left; accelerations of 1.7–3.3 m/s² tilt it by 10–19°. A 100 Hz MEMS IMU with motor
/// vibration (3 deg/s RMS at 37 Hz on x and y, 1.5 on z; accelerometer noise 0.7 m/s²), gyro
/// biases of 250–400 deg/h; GNSS at 5 Hz (velocity σ 0.2 m/s, position σ 1.5 m).
pub(super) fn multirotor() -> ImuScenario {
    let hover = |duration_s| hop(duration_s, [0.0; 3], 0.0);
    ImuScenario {
        encoding: "ros2".into(),
        vehicle: Vehicle::Multirotor,
        latitude_deg: 30.16,
        longitude_deg: -97.96,
        height_m: 250.0,
        heading_deg: 300.0,
        initial_velocity_enu_mps: [2.0, 3.0, 0.0],
        legs: vec![
            hover(12.0),                        // sideways at 3.6 m/s (course 34°)
            hop(4.0, [-2.0, -3.0, 0.0], 0.0),   // stop
            hover(4.0),                         // hover
            hop(3.0, [0.0; 3], 90.0),           // yaw in place to 30°
            hover(3.0),                         //
            hop(3.0, [0.0, 0.0, 2.0], 0.0),     // climb at 2 m/s
            hover(8.0),                         //
            hop(3.0, [0.0, 0.0, -2.0], 0.0),    // level off
            hop(5.0, [-3.0, -5.2, 0.0], 0.0),   // backwards to 6 m/s (course 210°)
            hover(20.0),                        // backwards
            hop(5.0, [7.33, 2.7, 0.0], 0.0),    // to sideways right at 5 m/s (course 120°)
            hop(20.0, [0.0; 3], -60.0),         // sideways, yawing to 330°
            hop(7.0, [-7.83, 8.56, 0.0], 0.0),  // forwards at 7 m/s
            hop(4.0, [0.0, 0.0, -1.5], 0.0),    // descend at 1.5 m/s
            hover(20.0),                        //
            hop(4.0, [0.0, 0.0, 1.5], 0.0),     // level off
            hop(6.0, [3.5, -6.06, 0.0], 0.0),   // stop
            hover(5.0),                         //
            hop(4.0, [0.0; 3], -120.0),         // yaw in place to 210°
            hover(2.0),                         //
            hop(6.0, [0.0; 3], 180.0),          // yaw in place to 30°
            hover(3.0),                         //
            hop(4.0, [-3.464, 2.0, 0.0], 0.0),  // strafe left at 4 m/s (course 300°)
            hover(15.0),                        //
            hop(5.0, [5.0, 3.0, 1.0], 0.0),     // forwards-right at 5.2 m/s, climbing 1 m/s
            hop(20.0, [0.0; 3], 45.0),          // yawing to 75° (course 17°)
            hop(4.0, [0.0, 0.0, -1.0], 0.0),    // level off
            hop(6.0, [-1.536, -5.0, 0.0], 0.0), // stop
            hover(8.0),                         // hover
        ],
        imu_rate_hz: 100.0,
        gnss_rate_hz: 5.0,
        mounting_rpy_deg: [0.0; 3],
        gyro_bias_deg_h: [250.0, -300.0, 400.0],
        gyro_noise_deg_s: [0.3, 0.3, 0.3],
        gyro_vibration_deg_s: [3.0, 3.0, 1.5],
        vibration_hz: 37.0,
        accel_bias_mps2: [0.1, -0.08, 0.15],
        accel_noise_mps2: 0.7,
        gnss_velocity_sigma_mps: 0.2,
        gnss_position_sigma_m: 1.5,
        ..ImuScenario::default()
    }
}

/// A fixed-wing leg: airspeed change and the bank at its end.
fn fly(duration_s: f64, speed_change_mps: f64, bank_deg: f64) -> Leg {
    Leg {
        duration_s,
        speed_change_mps,
        bank_deg,
        ..Leg::default()
    }
}

/// `fixed-wing`: 290 s of level flight in a 5 m/s wind from the west, in a racetrack of north and
/// south legs (crosswind: crab 11.8–17.4°) at airspeeds of 16–24 m/s, joined by 180° turns
/// banked 30°, −25°, 35° and a 360° turn banked −25° (turn rates 14.6–16.4°/s, 3 s roll-in and
/// roll-out); no rest. A 10 Hz IMU (instantaneous samples) with gyro biases of 120–240 deg/h;
/// GNSS at 5 Hz (velocity σ 0.1 m/s, position σ 1.5 m).
pub(super) fn fixed_wing() -> ImuScenario {
    let straight = |duration_s| fly(duration_s, 0.0, 0.0);
    ImuScenario {
        encoding: "ros2".into(),
        vehicle: Vehicle::FixedWing,
        latitude_deg: 47.4,
        longitude_deg: 8.5,
        height_m: 800.0,
        heading_deg: 0.0,
        initial_speed_mps: 20.0,
        wind_en_mps: [5.0, 0.0],
        legs: vec![
            straight(30.0),        // north at 20 m/s: crab 14.0°
            fly(3.0, 0.0, 30.0),   // roll in: 16.2°/s
            fly(8.1, 0.0, 30.0),   // right turn, 180°
            straight(3.0),         // roll out
            straight(30.0),        // south
            fly(10.0, -4.0, 0.0),  // slow to 16 m/s
            straight(20.0),        // crab 17.4°
            fly(3.0, 0.0, -25.0),  // roll in: −16.4°/s
            fly(8.0, 0.0, -25.0),  // left turn, 180°
            straight(3.0),         // roll out
            straight(20.0),        // north
            fly(10.0, 8.0, 0.0),   // speed up to 24 m/s
            straight(20.0),        // crab 11.8°
            fly(3.0, 0.0, 35.0),   // roll in: 16.4°/s
            fly(8.0, 0.0, 35.0),   // right turn, 180°
            straight(3.0),         // roll out
            straight(30.0),        // south
            fly(10.0, -6.0, 0.0),  // slow to 18 m/s
            straight(10.0),        // crab 15.5°
            fly(3.0, 0.0, -25.0),  // roll in: −14.6°/s
            fly(21.7, 0.0, -25.0), // left turn, 360°
            straight(3.0),         // roll out
            straight(30.0),        // south
        ],
        imu_rate_hz: 10.0,
        gnss_rate_hz: 5.0,
        mounting_rpy_deg: [0.0; 3],
        gyro_bias_deg_h: [120.0, -180.0, 240.0],
        gyro_noise_deg_s: [0.08, 0.08, 0.08],
        gyro_vibration_deg_s: [0.4, 0.4, 0.2],
        vibration_hz: 47.3,
        accel_bias_mps2: [0.1, -0.06, 0.12],
        accel_noise_mps2: 0.3,
        gnss_velocity_sigma_mps: 0.1,
        gnss_position_sigma_m: 1.5,
        ..ImuScenario::default()
    }
}

/// A walker leg: walking speed change and course change.
fn walk(duration_s: f64, speed_change_mps: f64, yaw_change_deg: f64) -> Leg {
    Leg {
        duration_s,
        speed_change_mps,
        yaw_change_deg,
        ..Leg::default()
    }
}

/// `walker`: 241 s of a pedestrian with a handheld IMU: standing 10 s, then walking at 1.3 m/s
/// with a 1.8 Hz gait (bounce ±0.04 m, surge ±0.3 m/s, yaw sway ±4°, roll sway ±2° at the stride
/// frequency), street corners of ±90° in 3 s (up to 60°/s), a stop of 10 s, a 180° turn in 6 s.
/// A 100 Hz phone-grade IMU (gyro biases of 200–450 deg/h); GNSS at 4 Hz with velocity σ
/// 0.4 m/s (the course jitters by tens of degrees) and position σ 3 m.
pub(super) fn walker() -> ImuScenario {
    let on = |duration_s| walk(duration_s, 0.0, 0.0);
    ImuScenario {
        encoding: "ros2".into(),
        vehicle: Vehicle::Walker,
        latitude_deg: 51.5,
        longitude_deg: -0.12,
        height_m: 20.0,
        heading_deg: 60.0,
        initial_speed_mps: 0.0,
        gait: Gait {
            step_hz: 1.8,
            speed_mps: 1.3,
            bounce_m: 0.04,
            surge_mps: 0.3,
            yaw_sway_deg: 4.0,
            roll_sway_deg: 2.0,
        },
        legs: vec![
            on(10.0),              // standing
            walk(2.0, 1.3, 0.0),   // start walking
            on(40.0),              //
            walk(3.0, 0.0, 90.0),  // right at the corner
            on(30.0),              //
            walk(3.0, 0.0, -90.0), // left at the corner
            on(40.0),              //
            walk(2.0, -1.3, 0.0),  // stop at a crossing
            on(10.0),              //
            walk(2.0, 1.3, 0.0),   // walk on
            on(25.0),              //
            walk(6.0, 0.0, 180.0), // turn back
            on(30.0),              //
            walk(3.0, 0.0, 90.0),  // right at the corner
            on(25.0),              //
            walk(2.0, -1.3, 0.0),  // stop
            on(8.0),               // standing
        ],
        imu_rate_hz: 100.0,
        gnss_rate_hz: 4.0,
        mounting_rpy_deg: [0.0; 3],
        gyro_bias_deg_h: [300.0, -200.0, 450.0],
        gyro_noise_deg_s: [0.1, 0.1, 0.1],
        gyro_vibration_deg_s: [0.0; 3],
        vibration_hz: 0.0,
        accel_bias_mps2: [0.05, -0.08, 0.1],
        accel_noise_mps2: 0.08,
        gnss_velocity_sigma_mps: 0.4,
        gnss_position_sigma_m: 3.0,
        ..ImuScenario::default()
    }
}

/// Built-in IMU-log scenarios: `imu-drive` (native JSON) and `imu-drive-ros` (ROS 2 CDR), and
/// the vehicles of docs/vehicles.md (ROS 2 CDR): `multirotor`, `fixed-wing`, `walker`.
pub const IMU_BUILT_IN: [&str; 5] = [
    "imu-drive",
    "imu-drive-ros",
    "multirotor",
    "fixed-wing",
    "walker",
];

impl ImuScenario {
    /// Parses a TOML scenario file's text.
    pub fn from_toml(text: &str, name: &str) -> Result<ImuScenario, SimError> {
        let s: ImuScenario = toml::from_str(text).map_err(|e| SimError::BadScenario {
            path: name.to_string(),
            message: crate::one_line(&e),
        })?;
        s.validate().map_err(|message| SimError::BadScenario {
            path: name.to_string(),
            message,
        })?;
        Ok(s)
    }

    /// A built-in IMU scenario by name.
    pub fn built_in(name: &str) -> Option<ImuScenario> {
        match name {
            "imu-drive" => Some(ImuScenario::default()),
            "imu-drive-ros" => Some(ImuScenario {
                encoding: "ros2".into(),
                ..ImuScenario::default()
            }),
            "multirotor" => Some(multirotor()),
            "fixed-wing" => Some(fixed_wing()),
            "walker" => Some(walker()),
            _ => None,
        }
    }

    /// Is this TOML text an IMU-log scenario (it has `legs` or `encoding`)?
    pub fn is_imu_toml(text: &str) -> bool {
        toml::from_str::<toml::Table>(text)
            .map(|t| t.contains_key("legs") || t.contains_key("encoding"))
            .unwrap_or(false)
    }
}
