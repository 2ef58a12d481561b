//! Strapdown IMU logs with known truth: a car drive (stops, turns, a hill) on the WGS-84
//! Earth, an IMU of a consumer MEMS grade mounted like the real drive's, and an RTK-class GNSS
//! receiver, written as native JSON (`dgkf.Imu`, `dgkf.GnssVelocity`) or as ROS 2 CDR
//! (`sensor_msgs/msg/Imu`, `NavSatFix`, `TwistWithCovarianceStamped` in ENU, `/tf_static`),
//! with `/truth` (true heading of base_link) either way. Besides the car, the vehicles whose
//! body yaw is not the course — multirotor, fixed-wing, walker (`vehicle.rs`, docs/vehicles.md).
//!
//! The IMU readings are the exact kinematics: `ω_ib^b = ω_nb^b + C_bn (ω_ie^n + ω_en^n)` and
//! `f^b = C_bn (v̇^n + (2 ω_ie^n + ω_en^n) × v^n − g^n)` on base_link (FLU), rotated into the
//! IMU's frame by the mounting, plus the sensor errors.

mod built_in;
mod scenario;
mod vehicle;
#[cfg(test)]
mod vehicle_tests;

pub use built_in::IMU_BUILT_IN;
pub use scenario::{Gait, ImuScenario, Leg, Motion, Vehicle};

use std::path::Path;

use dgkf_core::earth::Wgs84;
use dgkf_core::units::{s_to_ns, DEG_PER_H};
use dgkf_nav::Mounting;
use dgkf_writer::messages::Time;
use dgkf_writer::CdrWriter;
use dgkf_writer::{AtomicFile, McapOut, WriteError};
use nalgebra::{UnitQuaternion, Vector3};

use crate::px4::{frd_to_ned, transcode_to_px4, GpsLayout, TranscodeStats};
use crate::rng::Rng;
use crate::SimError;

/// What was written.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuStats {
    /// IMU records.
    pub imu_records: usize,
    /// GNSS records (velocity; as many fixes with `ros2`).
    pub gnss_records: usize,
    /// GNSS velocity records with an outlier.
    pub gnss_outliers: usize,
}

/// Simulates `scenario` with `seed` and writes the IMU, GNSS and `/truth` channels: native
/// JSON or ROS 2 CDR (`write_log`), px4_msgs (`simulate_px4`: the ROS 2 log, transcoded by
/// [`crate::px4::transcode_to_px4`]).
pub fn simulate_imu(
    scenario: &ImuScenario,
    seed: u64,
    output: &Path,
) -> Result<ImuStats, SimError> {
    scenario
        .validate()
        .map_err(|message| SimError::BadScenario {
            path: "scenario".into(),
            message,
        })?;
    if scenario.encoding == "px4" {
        return simulate_px4(scenario, seed, output).map(|(stats, _)| stats);
    }
    write_log(scenario, seed, output)
}

/// Writes the log of a validated `scenario` whose encoding is `json` or `ros2`.
fn write_log(scenario: &ImuScenario, seed: u64, output: &Path) -> Result<ImuStats, SimError> {
    let mut sim = ImuSimulation::new(scenario, seed, output)?;
    for k in 0..sim.n_imu {
        let t = k as f64 * sim.dt;
        let t_ns = sim.to_ns(t);
        let m = scenario.motion(t);
        sim.advance_position(k, m.velocity_enu_mps);
        let (gyro, accel) = sim.imu_reading(t, &m);
        sim.imu_record(t_ns, gyro, accel)?;
        if k % sim.gnss_every == 0 {
            sim.gnss_record(t_ns, &m)?;
        }
        if k % sim.truth_every == 0 {
            sim.truth_record(t_ns, &m)?;
        }
    }
    sim.finish()
}

/// Simulates a validated `scenario` (an IMU log whose encoding is `px4`) as px4_msgs: the
/// ROS 2 log of the same seed ([`write_log`]), transcoded ([`transcode_to_px4`], SensorGps of
/// PX4 v1.15 on) with the true attitude of the scenario's motion as VehicleAttitude; `/truth`
/// as in every log.
fn simulate_px4(
    scenario: &ImuScenario,
    seed: u64,
    output: &Path,
) -> Result<(ImuStats, TranscodeStats), SimError> {
    let ros = ImuScenario {
        encoding: "ros2".into(),
        ..scenario.clone()
    };
    let dir = output.parent().filter(|d| !d.as_os_str().is_empty());
    let tmp = tempfile::Builder::new()
        .prefix(".dgkf-px4-")
        .suffix(".mcap")
        .tempfile_in(dir.unwrap_or(Path::new(".")))
        .map_err(|source| WriteError::Io {
            path: output.to_path_buf(),
            source,
        })?;
    let stats = write_log(&ros, seed, tmp.path())?;
    let t0_ns = dgkf_core::units::s_to_ns(scenario.start_unix_s);
    let truth = |t_ns: i64| {
        let t = dgkf_core::units::ns_to_s(t_ns - t0_ns);
        frd_to_ned(&scenario.motion(t).q_nb)
    };
    let px4 = transcode_to_px4(tmp.path(), output, GpsLayout::SensorGpsF64, Some(&truth))
        .map_err(Box::new)?;
    Ok((stats, px4))
}

/// The state of one IMU-log simulation: the sensors, the integrated position, the log being
/// written and the counts.
struct ImuSimulation<'a> {
    scenario: &'a ImuScenario,
    rng: Rng,
    earth: Wgs84,
    /// ROS 2 CDR (sensor frame + tf) rather than native JSON (body frame).
    ros: bool,
    mounting: Mounting,
    imu_from_base: UnitQuaternion<f64>,
    mcap: McapOut<AtomicFile>,
    ch_imu: u16,
    ch_vel: u16,
    /// The NavSatFix channel (ROS only).
    ch_fix: Option<u16>,
    ch_truth: u16,
    t0_ns: i64,
    n_imu: usize,
    /// A GNSS record every this many IMU records.
    gnss_every: usize,
    /// A `/truth` record every this many IMU samples.
    truth_every: usize,
    bias_g: Vector3<f64>,
    bias_a: Vector3<f64>,
    vibration_phase_rad: [f64; 3],
    /// Position (rad, rad, m), integrated from the true velocity.
    lat: f64,
    lon: f64,
    h: f64,
    dt: f64,
    previous_v: Vector3<f64>,
    imu_records: usize,
    gnss_records: usize,
    gnss_outliers: usize,
}

/// The IMU and GNSS channels: native (`/imu`, `/gnss`) or ROS (`/imu/data`,
/// `/gnss/fix_velocity` and `/gnss/fix`).
fn channels(
    mcap: &mut McapOut<AtomicFile>,
    ros: bool,
) -> Result<(u16, u16, Option<u16>), SimError> {
    Ok(if ros {
        (
            mcap.ros_channel("/imu/data", "sensor_msgs/msg/Imu")?,
            mcap.ros_channel(
                "/gnss/fix_velocity",
                "geometry_msgs/msg/TwistWithCovarianceStamped",
            )?,
            Some(mcap.ros_channel("/gnss/fix", "sensor_msgs/msg/NavSatFix")?),
        )
    } else {
        (
            mcap.channel("/imu", "dgkf.Imu")?,
            mcap.channel("/gnss", "dgkf.GnssVelocity")?,
            None,
        )
    })
}

/// The mounting as `/tf_static` base_link → imu_link (ROS).
fn tf_static(
    mcap: &mut McapOut<AtomicFile>,
    mounting: &Mounting,
    t0_ns: i64,
) -> Result<(), SimError> {
    let ch_tf = mcap.ros_channel("/tf_static", "tf2_msgs/msg/TFMessage")?;
    let q = mounting.base_from_imu.into_inner();
    let mut w = CdrWriter::default();
    w.u32(1).header(t0_ns, "base_link").string("imu_link");
    for v in [0.0, 0.0, 0.0, q.i, q.j, q.k, q.w] {
        w.f64(v);
    }
    mcap.encoded(ch_tf, t0_ns as u64, &w.finish())?;
    Ok(())
}

impl<'a> ImuSimulation<'a> {
    /// The log's channels (and the mounting's tf with ROS), the sensor errors drawn at the
    /// start, the starting position and the record counts.
    fn new(scenario: &'a ImuScenario, seed: u64, output: &Path) -> Result<Self, SimError> {
        let mut rng = Rng::new(seed);
        let earth = Wgs84::default();
        let ros = scenario.encoding == "ros2";
        let [mr, mp, my] = scenario.mounting_rpy_deg;
        let mounting = Mounting::from_roll_pitch_yaw_deg(mr, mp, my);
        let imu_from_base = mounting.base_from_imu.inverse();
        let mut mcap = McapOut::new(AtomicFile::create(output)?)?;
        let (ch_imu, ch_vel, ch_fix) = channels(&mut mcap, ros)?;
        let ch_truth = mcap.channel("/truth", "dgkf.Truth")?;
        let t0_ns = s_to_ns(scenario.start_unix_s);
        if ros {
            tf_static(&mut mcap, &mounting, t0_ns)?;
        }
        let duration = scenario.duration_s();
        let n_imu = (duration * scenario.imu_rate_hz).floor() as usize;
        let gnss_every = (scenario.imu_rate_hz / scenario.gnss_rate_hz)
            .round()
            .max(1.0) as usize;
        let bias_g = Vector3::from(scenario.gyro_bias_deg_h) * DEG_PER_H;
        let bias_a = Vector3::from(scenario.accel_bias_mps2);
        // Vibration: amplitude √2 · RMS, a random phase per axis (drawn first, so the noise that
        // follows is the same draw sequence whatever the amplitudes).
        let vibration_phase_rad: [f64; 3] =
            std::array::from_fn(|_| std::f64::consts::PI * rng.normal());
        // Position by integrating the true velocity (trapezoid at the IMU rate).
        let (lat, lon, h) = (
            scenario.latitude_deg.to_radians(),
            scenario.longitude_deg.to_radians(),
            scenario.height_m,
        );
        let dt = 1.0 / scenario.imu_rate_hz;
        Ok(ImuSimulation {
            scenario,
            rng,
            earth,
            ros,
            mounting,
            imu_from_base,
            mcap,
            ch_imu,
            ch_vel,
            ch_fix,
            ch_truth,
            t0_ns,
            n_imu,
            gnss_every,
            truth_every: scenario
                .truth_rate_hz
                .map_or(1, |hz| (scenario.imu_rate_hz / hz).round() as usize),
            bias_g,
            bias_a,
            vibration_phase_rad,
            lat,
            lon,
            h,
            dt,
            previous_v: Vector3::zeros(),
            imu_records: 0,
            gnss_records: 0,
            gnss_outliers: 0,
        })
    }

    /// Log time of `t` s from the start, ns.
    fn to_ns(&self, t: f64) -> i64 {
        self.t0_ns + s_to_ns(t)
    }

    /// The position at IMU record `k` (true velocity `v`): a trapezoid step from the last.
    fn advance_position(&mut self, k: usize, v: Vector3<f64>) {
        let dt = self.dt;
        if k > 0 {
            let (r_n, r_e) = self.earth.radii_m(self.lat);
            let v_mid = (v + self.previous_v) * 0.5;
            self.lat += v_mid.y / (r_n + self.h) * dt;
            self.lon += v_mid.x / ((r_e + self.h) * self.lat.cos()) * dt;
            self.h += v_mid.z * dt;
        }
        self.previous_v = v;
    }

    /// The IMU's gyro and accelerometer readings at `t` in motion `m`: the exact kinematics in
    /// the IMU frame plus biases, vibration and noise, in the frame the encoding carries.
    fn imu_reading(&mut self, t: f64, m: &Motion) -> (Vector3<f64>, Vector3<f64>) {
        let (scenario, earth, lat, h) = (self.scenario, &self.earth, self.lat, self.h);
        let v = m.velocity_enu_mps;
        let w_ie = earth.rate_enu_radps(lat);
        let w_en = earth.transport_rate_enu_radps(lat, h, &v);
        let c_bn = m.q_nb.inverse();
        let omega_b = m.omega_nb_b_radps + c_bn * (w_ie + w_en);
        let g_n = Vector3::new(0.0, 0.0, -earth.gravity_mps2(lat, h));
        let f_b = c_bn * (m.accel_enu_mps2 + (2.0 * w_ie + w_en).cross(&v) - g_n);
        let noise = |rng: &mut Rng, s: [f64; 3]| {
            Vector3::new(
                s[0] * rng.normal(),
                s[1] * rng.normal(),
                s[2] * rng.normal(),
            )
        };
        let vibration = Vector3::from_fn(|i, _| {
            let w = 2.0 * std::f64::consts::PI * scenario.vibration_hz;
            std::f64::consts::SQRT_2
                * scenario.gyro_vibration_deg_s[i].to_radians()
                * (w * t + self.vibration_phase_rad[i]).sin()
        });
        let gyro = self.imu_from_base * omega_b
            + self.bias_g
            + vibration
            + noise(&mut self.rng, scenario.gyro_noise_deg_s).map(f64::to_radians);
        let an = scenario.accel_noise_mps2;
        let accel = self.imu_from_base * f_b + self.bias_a + noise(&mut self.rng, [an, an, an]);
        // dgkf.Imu is in the body frame (FLU, INTERFACES.md): the native encoding carries the
        // same sensor readings rotated into base_link; ROS carries the sensor frame + tf.
        if self.ros {
            (gyro, accel)
        } else {
            (self.mounting.to_base(&gyro), self.mounting.to_base(&accel))
        }
    }

    /// Writes the IMU record at `t_ns` (sensor_msgs/Imu or dgkf.Imu).
    fn imu_record(
        &mut self,
        t_ns: i64,
        gyro: Vector3<f64>,
        accel: Vector3<f64>,
    ) -> Result<(), SimError> {
        if self.ros {
            let mut w = CdrWriter::default();
            w.header(t_ns, "imu_link");
            for v in [0.0, 0.0, 0.0, 0.0] {
                w.f64(v);
            }
            w.f64(-1.0);
            for _ in 0..8 {
                w.f64(0.0);
            }
            for v in gyro.iter() {
                w.f64(*v);
            }
            for _ in 0..9 {
                w.f64(0.0);
            }
            for v in accel.iter() {
                w.f64(*v);
            }
            for _ in 0..9 {
                w.f64(0.0);
            }
            self.mcap.encoded(self.ch_imu, t_ns as u64, &w.finish())?;
        } else {
            self.mcap.json(
                self.ch_imu,
                t_ns as u64,
                &serde_json::json!({
                    "timestamp": Time::from_ns(t_ns),
                    "angular_velocity": {"x": gyro.x, "y": gyro.y, "z": gyro.z},
                    "linear_acceleration": {"x": accel.x, "y": accel.y, "z": accel.z},
                }),
            )?;
        }
        self.imu_records += 1;
        Ok(())
    }

    /// Writes the GNSS record(s) at `t_ns` in motion `m`: the antenna's velocity and position
    /// with noise (and an outlier), as NavSatFix + Twist (ROS) or dgkf.GnssVelocity.
    fn gnss_record(&mut self, t_ns: i64, m: &Motion) -> Result<(), SimError> {
        let (scenario, lat, lon, h) = (self.scenario, self.lat, self.lon, self.h);
        let v = m.velocity_enu_mps;
        let sv = scenario.gnss_velocity_sigma_mps;
        // The antenna: r in base_link, at C_nb r from the IMU, moving with ω_nb × r more.
        let r_b = Vector3::from(scenario.gnss_lever_arm_m);
        let arm_enu = m.q_nb * r_b;
        let v_arm = m.q_nb * m.omega_nb_b_radps.cross(&r_b);
        let (ve, mut vn) = (
            v.x + v_arm.x + sv * self.rng.normal(),
            v.y + v_arm.y + sv * self.rng.normal(),
        );
        let every = scenario.gnss_outlier_every;
        if every > 0 && self.gnss_records % every == every - 1 {
            vn += scenario.gnss_outlier_mps;
            self.gnss_outliers += 1;
        }
        let sp = scenario.gnss_position_sigma_m;
        let (r_n, r_e) = self.earth.radii_m(lat);
        let lat_deg = (lat + (arm_enu.y + sp * self.rng.normal()) / (r_n + h)).to_degrees();
        let lon_deg =
            (lon + (arm_enu.x + sp * self.rng.normal()) / ((r_e + h) * lat.cos())).to_degrees();
        if let Some(ch_fix) = self.ch_fix {
            let mut w = CdrWriter::default();
            w.header(t_ns, "gnss")
                .u8(2)
                .u16(1)
                .f64(lat_deg)
                .f64(lon_deg)
                .f64(h);
            let var = sp * sp;
            for i in 0..9 {
                w.f64(match i {
                    0 | 4 => var,
                    8 => 4.0 * var,
                    _ => 0.0,
                });
            }
            w.u8(2);
            self.mcap.encoded(ch_fix, t_ns as u64, &w.finish())?;
            let mut w = CdrWriter::default();
            w.header(t_ns, "gnss");
            for v in [ve, vn, v.z, 0.0, 0.0, 0.0] {
                w.f64(v);
            }
            for i in 0..36 {
                w.f64(if i == 0 || i == 7 || i == 14 {
                    sv * sv
                } else {
                    0.0
                });
            }
            self.mcap.encoded(self.ch_vel, t_ns as u64, &w.finish())?;
        } else {
            self.mcap.json(
                self.ch_vel,
                t_ns as u64,
                &serde_json::json!({
                    "timestamp": Time::from_ns(t_ns),
                    "latitude_deg": lat_deg, "longitude_deg": lon_deg, "altitude_m": h,
                    "velocity_north_mps": vn, "velocity_east_mps": ve, "velocity_up_mps": v.z,
                    "velocity_sigma_mps": sv, "position_sigma_m": sp,
                }),
            )?;
        }
        self.gnss_records += 1;
        Ok(())
    }

    /// Writes the `/truth` record at `t_ns` (true heading).
    fn truth_record(&mut self, t_ns: i64, m: &Motion) -> Result<(), SimError> {
        self.mcap.json(
            self.ch_truth,
            t_ns as u64,
            &serde_json::json!({
                "timestamp": Time::from_ns(t_ns),
                "heading_deg": m.heading_deg,
            }),
        )?;
        Ok(())
    }

    /// Closes the log.
    fn finish(self) -> Result<ImuStats, SimError> {
        self.mcap.finish()?.commit()?;
        Ok(ImuStats {
            imu_records: self.imu_records,
            gnss_records: self.gnss_records,
            gnss_outliers: self.gnss_outliers,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use dgkf_nav::{level_from_specific_force, Strapdown};
    use dgkf_reader::{McapSource, Sample, SampleStream, StreamOptions};

    fn read(
        path: &Path,
    ) -> (
        Vec<dgkf_reader::ImuSample>,
        Vec<dgkf_reader::TruthSample>,
        usize,
    ) {
        let mut s = SampleStream::new(McapSource::open(path).unwrap(), StreamOptions::default());
        let (mut imu, mut truth, mut gnss) = (Vec::new(), Vec::new(), 0);
        while let Some(x) = s.next_sample() {
            match x.unwrap() {
                Sample::Imu(i) => imu.push(i),
                Sample::Truth(t) => truth.push(t),
                Sample::Gnss(_) => gnss += 1,
                _ => {}
            }
        }
        (imu, truth, gnss)
    }

    /// The IMU readings are the exact kinematics: mechanising a perfect IMU (no biases, no
    /// noise) with dgkf-nav from the true initial attitude follows the true heading through the
    /// whole drive (stops, turns, a hill), with the GNSS height and vertical velocity fed in as
    /// `process` will.
    #[test]
    fn perfect_imu_mechanises_back_to_the_truth() {
        let sc = ImuScenario {
            gyro_bias_deg_h: [0.0; 3],
            gyro_noise_deg_s: [0.0; 3],
            gyro_vibration_deg_s: [0.0; 3],
            accel_bias_mps2: [0.0; 3],
            accel_noise_mps2: 0.0,
            ..ImuScenario::default()
        };
        let dir = std::env::temp_dir().join(format!("dgkf-imu-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("perfect.mcap");
        let stats = simulate_imu(&sc, 1, &path).unwrap();
        let (imu, truth, gnss) = read(&path);
        assert_eq!(imu.len(), stats.imu_records);
        assert_eq!(gnss, stats.gnss_records);
        assert_eq!(truth.len(), imu.len());
        // Native records are in the body frame already.
        let base = |v: [f64; 3]| Vector3::from(v);
        let f0 = base(imu[0].linear_acceleration_mps2);
        let q = level_from_specific_force(&f0, sc.heading_deg).unwrap();
        let mut sd = Strapdown::new(
            q,
            sc.latitude_deg.to_radians(),
            sc.longitude_deg.to_radians(),
            sc.height_m,
        );
        let dt = 1.0 / sc.imu_rate_hz;
        let (mut worst_heading, mut worst_v) = (0.0f64, 0.0f64);
        for (k, sample) in imu.iter().enumerate().take(imu.len() - 1) {
            let t = k as f64 * dt;
            let truth_now = sc.motion(t);
            sd.velocity_enu_mps.z = truth_now.velocity_enu_mps.z;
            sd.step(
                &base(sample.angular_velocity_radps),
                &base(sample.linear_acceleration_mps2),
                dt,
            );
            let next = sc.motion(t + dt);
            let e = ((sd.heading_deg() - next.heading_deg + 540.0) % 360.0) - 180.0;
            worst_heading = worst_heading.max(e.abs());
            let dv = (sd.velocity_enu_mps - next.velocity_enu_mps).xy().norm();
            worst_v = worst_v.max(dv);
        }
        std::fs::remove_dir_all(&dir).ok();
        // Held-rate integration across the legs' corners and the free inertial horizontal
        // channel over 5 minutes: hundredths of a degree, centimetres per second.
        assert!(
            worst_heading < 0.02,
            "heading off by up to {worst_heading} deg"
        );
        assert!(worst_v < 0.1, "velocity off by up to {worst_v} m/s");
    }

    /// Native JSON (body frame) and ROS 2 CDR (sensor frame + /tf_static) carry the same
    /// readings: the ROS samples rotated by the mounting equal the native ones (to a few ulp:
    /// serde_json's default float parser may round 1 ulp off, and the rotation rounds).
    #[test]
    fn both_encodings_carry_the_same_samples() {
        let dir = std::env::temp_dir().join(format!("dgkf-imu-enc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let short = ImuScenario {
            legs: ImuScenario::default().legs[..4].to_vec(),
            ..ImuScenario::default()
        };
        let json = dir.join("j.mcap");
        let ros = dir.join("r.mcap");
        simulate_imu(&short, 5, &json).unwrap();
        simulate_imu(
            &ImuScenario {
                encoding: "ros2".into(),
                ..short.clone()
            },
            5,
            &ros,
        )
        .unwrap();
        let (a, ta, ga) = read(&json);
        let (mut b, tb, gb) = read(&ros);
        let [mr, mp, my] = short.mounting_rpy_deg;
        let m = Mounting::from_roll_pitch_yaw_deg(mr, mp, my);
        for s in &mut b {
            s.angular_velocity_radps = m.to_base(&Vector3::from(s.angular_velocity_radps)).into();
            s.linear_acceleration_mps2 =
                m.to_base(&Vector3::from(s.linear_acceleration_mps2)).into();
        }
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(a.len(), b.len());
        let close = |x: &[f64; 3], y: &[f64; 3]| {
            x.iter()
                .zip(y)
                .all(|(p, q)| (p - q).abs() <= 4.0 * f64::EPSILON * p.abs().max(q.abs()))
        };
        if let Some(k) = (0..a.len()).find(|&k| {
            a[k].time_ns != b[k].time_ns
                || !close(&a[k].angular_velocity_radps, &b[k].angular_velocity_radps)
                || !close(
                    &a[k].linear_acceleration_mps2,
                    &b[k].linear_acceleration_mps2,
                )
        }) {
            panic!("sample {k}: json {:?} vs ros {:?}", a[k], b[k]);
        }
        assert_eq!(ta.len(), tb.len());
        assert!(ta
            .iter()
            .zip(&tb)
            .all(|(x, y)| x.time_ns == y.time_ns && (x.heading_deg - y.heading_deg).abs() < 1e-12));
        assert_eq!(ga, gb);
        assert!(ga > 200);
    }
}
