//! The software DG (issue 6): a strapdown IMU log turned into DG epochs for the `ins` model.
//!
//! Levelling and the gyro biases come from the IMU samples while the vehicle is at rest at
//! the start (until GNSS first reports a speed of `stop_speed_mps`; at least
//! [`LEVEL_SAMPLES`]); the heading comes from the GNSS course the first time the speed
//! exceeds `align_speed_mps` (no output before that); from then on every GNSS velocity record
//! is an epoch — the virtual DG's heading reading, its two integrators (the mechanised north
//! and east velocity, carried from the last IMU sample to the GNSS time), its platform
//! attitude and, when the record's position is good enough, the mechanised minus the GNSS
//! position — and a coast epoch is written every second without GNSS. While stopped (GNSS
//! speed below `stop_speed_mps`) the epoch carries a zero-angular-rate update on the z gyro.
//! After each epoch the filter's estimate is fed back into the mechanisation (attitude,
//! velocity, position and biases together) and the filter's state reset to zero.

use std::collections::VecDeque;

use dgkf_core::epoch::COAST_INTERVAL_NS;
use dgkf_core::units::{heading_difference_deg, ns_to_s};
use dgkf_core::{
    DgReading, EastChannel, Epoch, GnssMeasurement, NavState, Platform, PositionResidual, ZeroRate,
};
use dgkf_filter::ins::idx;
use dgkf_reader::{GnssSample, ImuSample, Sample};
use nalgebra::Vector3;

use crate::source::{EpochSource, SourceCounts};
use crate::{level_from_specific_force, Mounting, Strapdown};

/// The outlier check applies within this of the last measured epoch, ns.
const OUTLIER_RECENT_NS: i64 = 2_000_000_000;
/// Fewest IMU samples averaged for levelling and the initial gyro biases.
pub const LEVEL_SAMPLES: usize = 100;
/// Gyro white noise per sample assumed for the zero-rate update's sigma, rad/s.
/// (Written `0.2·π / 180`, not `0.2 * DEG`: the two round differently in the last bit, and the
/// drive's figures were measured with this one.)
const GYRO_SAMPLE_SIGMA_RADPS: f64 = 0.2 * std::f64::consts::PI / 180.0;

/// The antenna's lever arm `r_b` (base_link, m) on the platform (ENU, m) and the velocity it
/// adds (m/s): `C_nb r` and `C_nb (ω_nb × r)`, with `rate_nb_b` the latest bias-corrected body
/// rate. The measurement model leaves out the lever arm's attitude sensitivity (`−ψ × C_nb r`:
/// 1 cm per metre of lever arm and 0.6° of error).
fn lever_arm_enu(
    r_b: [f64; 3],
    rate_nb_b: &Vector3<f64>,
    sd: &Strapdown,
) -> (Vector3<f64>, Vector3<f64>) {
    let r = Vector3::from(r_b);
    (sd.q_nb * r, sd.q_nb * rate_nb_b.cross(&r))
}

/// Accumulates over the interval since the last epoch.
#[derive(Clone, Copy, Debug, Default)]
struct Interval {
    specific_force_enu: Vector3<f64>,
    z_rate_residual: f64,
    n: usize,
}

/// How the software DG turns an IMU log into epochs (`[imu]`, `[mounting]`, `[gnss]`), SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoftwareDgSettings {
    /// GNSS speed above which the course initialises the heading, m/s.
    pub align_speed_mps: f64,
    /// Largest course rate at which the course is taken as the initial heading, deg/s.
    pub align_max_course_rate_degps: f64,
    /// GNSS speed below which the vehicle counts as stopped, m/s.
    pub stop_speed_mps: f64,
    /// The mounting from `[mounting]` (None: from `/tf_static`, else identity).
    pub mounting: Option<Mounting>,
    /// Use GNSS positions as measurements (`[gnss] use_positions`).
    pub use_positions: bool,
    /// Positions whose horizontal sigma exceeds this are not used, m.
    pub position_sigma_max_m: f64,
    /// GNSS velocity outlier threshold, m/s (None: no check).
    pub outlier_velocity_mps: Option<f64>,
    /// The GNSS antenna relative to the IMU in base_link (FLU), m.
    pub lever_arm_m: [f64; 3],
}

impl Default for SoftwareDgSettings {
    fn default() -> Self {
        SoftwareDgSettings {
            align_speed_mps: 5.0,
            align_max_course_rate_degps: 2.0,
            stop_speed_mps: 0.2,
            mounting: None,
            use_positions: true,
            position_sigma_max_m: 0.5,
            outlier_velocity_mps: Some(2.0),
            lever_arm_m: [0.0; 3],
        }
    }
}

/// The software DG.
pub struct SoftwareDg {
    settings: SoftwareDgSettings,
    /// GNSS velocity sigma for records without one, m/s.
    default_velocity_sigma_mps: f64,
    mounting: Mounting,
    mounting_fixed: bool,
    level: (Vector3<f64>, Vector3<f64>, usize),
    sd: Option<Strapdown>,
    gyro_bias_radps: Vector3<f64>,
    accel_bias_mps2: Vector3<f64>,
    /// The previous sample in base_link: (time ns, rate rad/s, specific force m/s²).
    previous: Option<(i64, Vector3<f64>, Vector3<f64>)>,
    latest_gnss: Option<GnssSample>,
    aligned: bool,
    interval: Interval,
    last_epoch_ns: Option<i64>,
    ready: VecDeque<Epoch>,
    /// Epochs with a GNSS position measurement.
    positions_used: usize,
    /// GNSS records rejected as outliers.
    outliers: usize,
    /// Time of the last measured epoch, ns.
    last_measured_ns: Option<i64>,
    /// The attitude at the end of levelling (until the first epoch takes it).
    levelled: Option<nalgebra::UnitQuaternion<f64>>,
    /// Course rate between the two latest GNSS records, deg/s (None: not known yet).
    course_rate_degps: Option<f64>,
    /// The latest bias-corrected body rate relative to the platform, base_link, rad/s.
    rate_nb_b: Vector3<f64>,
}

impl SoftwareDg {
    /// A software DG; its mounting is `settings.mounting`, else `/tf_static`'s when it comes,
    /// else the identity. GNSS records without a velocity sigma get
    /// `default_velocity_sigma_mps`.
    pub fn new(settings: SoftwareDgSettings, default_velocity_sigma_mps: f64) -> Self {
        SoftwareDg {
            settings,
            default_velocity_sigma_mps,
            mounting_fixed: settings.mounting.is_some(),
            mounting: settings.mounting.unwrap_or_else(Mounting::identity),
            level: (Vector3::zeros(), Vector3::zeros(), 0),
            sd: None,
            gyro_bias_radps: Vector3::zeros(),
            accel_bias_mps2: Vector3::zeros(),
            previous: None,
            latest_gnss: None,
            aligned: false,
            interval: Interval::default(),
            last_epoch_ns: None,
            ready: VecDeque::new(),
            positions_used: 0,
            outliers: 0,
            last_measured_ns: None,
            levelled: None,
            course_rate_degps: None,
            rate_nb_b: Vector3::zeros(),
        }
    }

    /// The mounting from a ROS `/tf_static` rotation (x, y, z, w), unless fixed by config.
    pub fn set_mounting_from_tf(&mut self, rotation: [f64; 4]) {
        if !self.mounting_fixed {
            let [x, y, z, w] = rotation;
            if let Some(m) = Mounting::from_ros_quaternion(x, y, z, w) {
                self.mounting = m;
                self.mounting_fixed = true;
                // A mounting that arrives late (a /tf_static recorded after the first IMU
                // samples) restarts the levelling, unless the heading is already aligned.
                if !self.aligned {
                    self.level = (Vector3::zeros(), Vector3::zeros(), 0);
                    self.sd = None;
                    self.previous = None;
                }
            }
        }
    }

    fn base(&self, v: [f64; 3]) -> Vector3<f64> {
        self.mounting.to_base(&Vector3::from(v))
    }

    fn imu(&mut self, s: &ImuSample) {
        let (w, f) = (
            self.base(s.angular_velocity_radps),
            self.base(s.linear_acceleration_mps2),
        );
        let Some(sd) = self.sd.as_mut() else {
            // Levelling: average while at rest — before the first GNSS record, or while GNSS
            // says stopped — and start mechanising once the vehicle moves (at least
            // LEVEL_SAMPLES averaged; a log that starts moving levels on its first samples).
            let stop = self.settings.stop_speed_mps;
            let moving = self
                .latest_gnss
                .is_some_and(|g| g.velocity_north_mps.hypot(g.velocity_east_mps) >= stop);
            if !moving || self.level.2 < LEVEL_SAMPLES {
                self.level.0 += f;
                self.level.1 += w;
                self.level.2 += 1;
            }
            if let (true, true, Some(g)) = (moving, self.level.2 >= LEVEL_SAMPLES, self.latest_gnss)
            {
                let n = self.level.2 as f64;
                let (f0, w0) = (self.level.0 / n, self.level.1 / n);
                if let Some(q) = level_from_specific_force(&f0, 0.0) {
                    let lat = g.latitude_deg.to_radians();
                    let sd = Strapdown::new(q, lat, g.longitude_deg.to_radians(), g.altitude_m);
                    // At rest the gyros read the Earth rate plus their biases; the heading is
                    // not known yet, so only the vertical Earth rate is removed (the horizontal
                    // part, ≤ Ω cos φ, is left to the filter's bias prior).
                    self.gyro_bias_radps =
                        w0 - Vector3::new(0.0, 0.0, sd.earth.rate_radps * lat.sin());
                    self.levelled = Some(sd.q_nb);
                    self.sd = Some(sd);
                }
            }
            self.previous = Some((s.time_ns, w, f));
            return;
        };
        // Each sample is rotated into base_link once; the interval up to this sample is
        // mechanised with the previous one's readings.
        if let Some((t_p, w_p, f_p)) = self.previous {
            let dt = ns_to_s(s.time_ns - t_p);
            if dt > 0.0 && dt < 1.0 {
                let w_p = w_p - self.gyro_bias_radps;
                let f_p = f_p - self.accel_bias_mps2;
                sd.step(&w_p, &f_p, dt);
                let earth_b = sd.q_nb.inverse() * sd.earth.rate_enu_radps(sd.latitude_rad);
                self.interval.specific_force_enu += sd.specific_force_enu_mps2;
                self.interval.z_rate_residual += w_p.z - earth_b.z;
                self.rate_nb_b = w_p - earth_b;
                self.interval.n += 1;
            }
        }
        self.previous = Some((s.time_ns, w, f));
        // A coast epoch every second without GNSS (after alignment).
        if let (true, Some(last)) = (self.aligned, self.last_epoch_ns) {
            if s.time_ns - last >= COAST_INTERVAL_NS {
                let sd = self.sd.as_ref().expect("levelled");
                // Where the mechanisation is: no GNSS record to say otherwise.
                let nav = NavState {
                    latitude_deg: sd.latitude_rad.to_degrees(),
                    longitude_deg: sd.longitude_rad.to_degrees(),
                    altitude_m: sd.height_m,
                    velocity_enu_mps: sd.velocity_enu_mps.into(),
                };
                self.epoch(s.time_ns, nav, None);
            }
        }
    }

    fn gnss(&mut self, g: &GnssSample) {
        let previous = self.latest_gnss.replace(*g);
        let course = g.velocity_east_mps.atan2(g.velocity_north_mps).to_degrees();
        // Course rate over the last two records (deg/s); unknown counts as turning.
        let course_rate = previous.and_then(|p| {
            let dt = ns_to_s(g.time_ns - p.time_ns);
            let before = p.velocity_east_mps.atan2(p.velocity_north_mps).to_degrees();
            let d = heading_difference_deg(course, before).abs();
            (dt > 0.0).then(|| d / dt)
        });
        // Steady over the last three records: both rates known and below the limit.
        let steady = match (course_rate, self.course_rate_degps) {
            (Some(now), Some(before)) => {
                now.max(before) < self.settings.align_max_course_rate_degps
            }
            _ => false,
        };
        self.course_rate_degps = course_rate;
        let rate_nb_b = self.rate_nb_b;
        let Some(sd) = self.sd.as_mut() else {
            return;
        };
        sd.height_m = g.altitude_m;
        let speed = g.velocity_north_mps.hypot(g.velocity_east_mps);
        if !self.aligned {
            // The course is the heading only when driving straight: wait for speed and a
            // steady course (while turning, course and heading differ by the sideslip).
            if speed <= self.settings.align_speed_mps || !steady {
                self.interval = Interval::default();
                return;
            }
            // Heading from the course: γ = reading − course, removed from the platform; the
            // velocity integrated with the unknown heading is replaced by GNSS's.
            let gamma = heading_difference_deg(sd.heading_deg(), course);
            let psi = Vector3::new(0.0, 0.0, gamma.to_radians());
            sd.remove_platform_error(&psi);
            // The levelled attitude, turned like the platform, for the first epoch's prior.
            self.levelled = self
                .levelled
                .map(|q| nalgebra::UnitQuaternion::from_scaled_axis(psi) * q);
            // GNSS measures the antenna: the IMU is C_nb r behind it, ω × r slower.
            let (arm_enu, v_arm) = lever_arm_enu(self.settings.lever_arm_m, &rate_nb_b, sd);
            sd.velocity_enu_mps = Vector3::new(
                g.velocity_east_mps - v_arm.x,
                g.velocity_north_mps - v_arm.y,
                0.0,
            );
            // The position integrated with the unknown heading is replaced too.
            let (r_n, r_e) = sd.earth.radii_m(g.latitude_deg.to_radians());
            sd.latitude_rad = g.latitude_deg.to_radians() - arm_enu.y / (r_n + g.altitude_m);
            sd.longitude_rad = g.longitude_deg.to_radians()
                - arm_enu.x / ((r_e + g.altitude_m) * sd.latitude_rad.cos());
            self.aligned = true;
        } else if let Some(limit) = self.settings.outlier_velocity_mps {
            // A GNSS velocity this far from the mechanisation, within a few seconds of the last
            // measured epoch (so not after an outage, when the mechanisation may have drifted),
            // is an outlier: no epoch (coasting continues), counted in the report.
            let recent = self
                .last_measured_ns
                .is_some_and(|t| g.time_ns - t <= OUTLIER_RECENT_NS);
            let (_, v_arm) = lever_arm_enu(self.settings.lever_arm_m, &rate_nb_b, sd);
            let dv = (sd.velocity_enu_mps.x + v_arm.x - g.velocity_east_mps)
                .hypot(sd.velocity_enu_mps.y + v_arm.y - g.velocity_north_mps);
            if recent && dv > limit {
                self.outliers += 1;
                return;
            }
        }
        self.last_measured_ns = Some(g.time_ns);
        self.epoch(g.time_ns, g.nav(), Some(g));
    }

    /// An epoch at `time_ns`: measured with GNSS record `fix`, or a coast epoch (`None`).
    fn epoch(&mut self, time_ns: i64, nav: NavState, fix: Option<&GnssSample>) {
        let sd = self.sd.as_ref().expect("levelled");
        let n = self.interval.n.max(1) as f64;
        let f = if self.interval.n > 0 {
            self.interval.specific_force_enu / n
        } else {
            sd.specific_force_enu_mps2
        };
        // The mechanisation stands at the last IMU sample, up to one IMU interval before the
        // epoch: velocity and position are carried forward to the epoch's time.
        let lag_s = self
            .previous
            .map_or(0.0, |(t, _, _)| ns_to_s((time_ns - t).clamp(0, 50_000_000)));
        // The antenna's offset and velocity from the IMU's: C_nb r and C_nb (ω_nb × r).
        let (arm_enu, v_arm) = lever_arm_enu(self.settings.lever_arm_m, &self.rate_nb_b, sd);
        let (v_e, v_n) = (
            sd.velocity_enu_mps.x + sd.specific_force_enu_mps2.x * lag_s + v_arm.x,
            sd.velocity_enu_mps.y + sd.specific_force_enu_mps2.y * lag_s + v_arm.y,
        );
        let zero_rate = fix
            .filter(|g| {
                let speed = g.velocity_north_mps.hypot(g.velocity_east_mps);
                speed < self.settings.stop_speed_mps && self.interval.n > 0
            })
            .map(|_| ZeroRate {
                residual_radps: self.interval.z_rate_residual / n,
                sigma_radps: GYRO_SAMPLE_SIGMA_RADPS / n.sqrt(),
            });
        let position_residual = fix
            .and_then(|g| g.position_sigma_m.map(|sigma| (g, sigma)))
            .filter(|&(_, sigma)| {
                self.settings.use_positions && sigma <= self.settings.position_sigma_max_m
            })
            .map(|(g, sigma_m)| {
                let (r_n, r_e) = sd.earth.radii_m(sd.latitude_rad);
                let h = sd.height_m;
                PositionResidual {
                    north_m: (sd.latitude_rad - g.latitude_deg.to_radians()) * (r_n + h)
                        + sd.velocity_enu_mps.y * lag_s
                        + arm_enu.y,
                    east_m: (sd.longitude_rad - g.longitude_deg.to_radians())
                        * (r_e + h)
                        * sd.latitude_rad.cos()
                        + sd.velocity_enu_mps.x * lag_s
                        + arm_enu.x,
                    sigma_m,
                }
            });
        self.positions_used += usize::from(position_residual.is_some());
        self.ready.push_back(Epoch {
            time_ns,
            nav,
            gnss: fix.map(|g| GnssMeasurement {
                position_residual,
                ..g.measurement(self.default_velocity_sigma_mps)
            }),
            dg: DgReading {
                heading_deg: sd.heading_deg(),
                accel_mps2: f.y,
                velocity_mps: v_n,
                control: [0.0; 3],
                east: Some(EastChannel {
                    accel_mps2: f.x,
                    velocity_mps: v_e,
                }),
            },
            accel_en_mps2: [f.x, f.y],
            platform: Some(Platform {
                body_to_platform: sd.c_nb(),
                zero_rate,
                levelled_attitude: self
                    .levelled
                    .take()
                    .map(|q| q.to_rotation_matrix().into_inner()),
            }),
            truth_heading_deg: None,
        });
        self.interval = Interval::default();
        self.last_epoch_ns = Some(time_ns);
    }
}

impl EpochSource for SoftwareDg {
    fn push(&mut self, sample: &Sample) {
        match sample {
            Sample::Imu(s) => self.imu(s),
            Sample::Gnss(g) => self.gnss(g),
            _ => {}
        }
    }
    fn pop(&mut self) -> Option<Epoch> {
        self.ready.pop_front()
    }
    fn finish(&mut self) -> SourceCounts {
        SourceCounts {
            position_updates: self.positions_used,
            outliers_rejected: self.outliers,
            ..Default::default()
        }
    }
    fn transforms(&mut self, transforms: &[dgkf_reader::cdr::RosTransform]) {
        if let (false, Some(t)) = (self.mounting_fixed, transforms.first()) {
            self.set_mounting_from_tf(t.rotation);
        }
    }
    fn feedback(&mut self, x: &[f64]) {
        let Some(sd) = self.sd.as_mut() else {
            return;
        };
        // The estimate is of the mechanisation's errors: remove them all together.
        sd.remove_platform_error(&Vector3::new(x[idx::BETA], -x[idx::ALPHA], x[idx::GAMMA]));
        sd.velocity_enu_mps.y -= x[idx::DV_N];
        sd.velocity_enu_mps.x -= x[idx::DV_E];
        let (r_n, r_e) = sd.earth.radii_m(sd.latitude_rad);
        sd.latitude_rad -= x[idx::DP_N] / (r_n + sd.height_m);
        sd.longitude_rad -= x[idx::DP_E] / ((r_e + sd.height_m) * sd.latitude_rad.cos());
        for k in 0..3 {
            self.gyro_bias_radps[k] += x[idx::BG + k];
        }
        self.accel_bias_mps2.x += x[idx::BA];
        self.accel_bias_mps2.y += x[idx::BA + 1];
    }
    fn closed_loop(&self) -> bool {
        true
    }
}
