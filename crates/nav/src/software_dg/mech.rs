//! One mechanisation of the software DG: the strapdown platform, the IMU bias corrections fed
//! back by the filter, the interval's accumulators, and the epoch it makes at a GNSS (or coast)
//! time. The yaw bank runs several of these, one per heading hypothesis.

use std::collections::VecDeque;

use dgkf_core::units::{heading_difference_deg, ns_to_s, s_to_ns};
use dgkf_core::{
    DgReading, EastChannel, Epoch, GnssMeasurement, HeadingAid, NavState, Platform,
    PositionResidual, ZeroRate,
};
use dgkf_filter::ins::idx;
use dgkf_reader::GnssSample;
use nalgebra::{UnitQuaternion, Vector3};

use crate::Strapdown;

use super::settings::{gnss_stopped, SoftwareDgSettings};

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
    /// Some sample of the interval was not at rest (IMU not quiet).
    moved: bool,
}

/// What an epoch needs beyond the mechanisation.
pub(super) struct EpochContext<'a> {
    pub settings: &'a SoftwareDgSettings,
    /// GNSS records without a velocity sigma get this, m/s.
    pub default_velocity_sigma_mps: f64,
    /// Time of the last IMU sample, ns.
    pub last_imu_ns: Option<i64>,
    /// The GNSS course as a heading measurement: (course deg, sigma rad).
    pub course: Option<(f64, f64)>,
}

/// One mechanisation and its corrections.
#[derive(Clone, Debug)]
pub(super) struct Mech {
    pub sd: Strapdown,
    pub gyro_bias_radps: Vector3<f64>,
    pub accel_bias_mps2: Vector3<f64>,
    interval: Interval,
    /// The latest bias-corrected body rate relative to the platform, base_link, rad/s.
    rate_nb_b: Vector3<f64>,
    /// The attitude at the end of levelling (until the first epoch takes it).
    pub levelled: Option<UnitQuaternion<f64>>,
    /// The GNSS velocity's lag behind its record, s (`SoftwareDgSettings::velocity_lag_s`).
    velocity_lag_s: f64,
    /// The mechanised velocity's change over each of the last IMU intervals, oldest first:
    /// (interval end ns, interval s, change ENU m/s), as far back as the lag reaches.
    increments: VecDeque<(i64, f64, Vector3<f64>)>,
}

impl Mech {
    /// A mechanisation levelled at `sd` with the gyro biases `gyro_bias_radps`, for a GNSS
    /// velocity `velocity_lag_s` behind its record.
    pub fn new(sd: Strapdown, gyro_bias_radps: Vector3<f64>, velocity_lag_s: f64) -> Self {
        Mech {
            levelled: Some(sd.q_nb),
            sd,
            gyro_bias_radps,
            accel_bias_mps2: Vector3::zeros(),
            interval: Interval::default(),
            rate_nb_b: Vector3::zeros(),
            velocity_lag_s,
            increments: VecDeque::new(),
        }
    }

    /// Turns the platform (and the levelled attitude) by `psi_enu`, rad.
    pub fn rotate(&mut self, psi_enu: &Vector3<f64>) {
        self.sd.remove_platform_error(psi_enu);
        // The velocity increments kept for the GNSS velocity lag turn with the platform.
        let turn = UnitQuaternion::from_scaled_axis(*psi_enu);
        for (_, _, dv) in &mut self.increments {
            *dv = turn * *dv;
        }
        self.levelled = self
            .levelled
            .map(|q| UnitQuaternion::from_scaled_axis(*psi_enu) * q);
    }

    /// Mechanises one IMU interval of `dt_s` ending at `time_ns` with the body rate `w` and
    /// specific force `f` (base_link, before the bias corrections); `quiet`: the IMU was at
    /// rest.
    pub fn step(
        &mut self,
        time_ns: i64,
        w: &Vector3<f64>,
        f: &Vector3<f64>,
        dt_s: f64,
        quiet: bool,
    ) {
        let w = w - self.gyro_bias_radps;
        let f = f - self.accel_bias_mps2;
        let sd = &mut self.sd;
        let before = sd.velocity_enu_mps;
        sd.step(&w, &f, dt_s);
        if self.velocity_lag_s > 0.0 {
            self.increments
                .push_back((time_ns, dt_s, sd.velocity_enu_mps - before));
            // An epoch is never before the latest IMU sample: older intervals than the lag
            // are not needed again.
            let oldest_ns = time_ns - s_to_ns(self.velocity_lag_s);
            while self.increments.front().is_some_and(|i| i.0 <= oldest_ns) {
                self.increments.pop_front();
            }
        }
        let earth_b = sd.q_nb.inverse() * sd.earth.rate_enu_radps(sd.latitude_rad);
        self.interval.specific_force_enu += sd.specific_force_enu_mps2;
        self.interval.z_rate_residual += w.z - earth_b.z;
        self.interval.moved |= !quiet;
        self.rate_nb_b = w - earth_b;
        self.interval.n += 1;
    }

    /// Forgets the interval (nothing to make an epoch of).
    pub fn clear_interval(&mut self) {
        self.interval = Interval::default();
    }

    /// How much the mechanised velocity changed over the GNSS velocity's lag before
    /// `time_ns` (ENU, m/s): a GNSS velocity is what the mechanisation was that long before
    /// its record's stamp, so this carries it forward to the stamp. `lag_s` of that is after
    /// the latest IMU sample, at its specific force.
    fn change_over_velocity_lag_enu(&self, time_ns: i64, lag_s: f64) -> Vector3<f64> {
        let tau_s = self.velocity_lag_s;
        if tau_s <= 0.0 {
            return Vector3::zeros();
        }
        let from_ns = time_ns - s_to_ns(tau_s);
        let mut change = self.sd.specific_force_enu_mps2 * lag_s.min(tau_s);
        for &(end_ns, dt_s, dv) in self.increments.iter().rev() {
            let start_ns = end_ns - s_to_ns(dt_s);
            if end_ns <= from_ns {
                break;
            }
            // The share of this interval after `from_ns`.
            let share = if start_ns >= from_ns || dt_s <= 0.0 {
                1.0
            } else {
                ns_to_s(end_ns - from_ns) / dt_s
            };
            change += dv * share;
        }
        change.z = 0.0;
        change
    }

    /// `g`'s velocity at its stamp (east, north, m/s): carried forward by the mechanisation's
    /// change over the velocity lag.
    fn gnss_velocity_at_stamp(&self, g: &GnssSample, lag_s: f64) -> (f64, f64) {
        let change = self.change_over_velocity_lag_enu(g.time_ns, lag_s);
        (
            g.velocity_east_mps + change.x,
            g.velocity_north_mps + change.y,
        )
    }

    /// The horizontal distance between the mechanised antenna velocity and `g`'s, m/s.
    pub fn velocity_miss_mps(&self, g: &GnssSample, settings: &SoftwareDgSettings) -> f64 {
        let sd = &self.sd;
        let (_, v_arm) = lever_arm_enu(settings.lever_arm_m, &self.rate_nb_b, sd);
        let (g_e, g_n) = self.gnss_velocity_at_stamp(g, 0.0);
        (sd.velocity_enu_mps.x + v_arm.x - g_e).hypot(sd.velocity_enu_mps.y + v_arm.y - g_n)
    }

    /// Replaces the mechanised velocity and position by the GNSS record's (at the IMU, i.e.
    /// less the lever arm): the heading has just been set and what was integrated with the
    /// unknown heading is worthless.
    pub fn reset_to_gnss(&mut self, g: &GnssSample, settings: &SoftwareDgSettings) {
        let (arm_enu, v_arm) = lever_arm_enu(settings.lever_arm_m, &self.rate_nb_b, &self.sd);
        // The record's velocity at its stamp (it lags by the velocity lag).
        let (g_e, g_n) = self.gnss_velocity_at_stamp(g, 0.0);
        let sd = &mut self.sd;
        sd.velocity_enu_mps = Vector3::new(g_e - v_arm.x, g_n - v_arm.y, 0.0);
        let (r_n, r_e) = sd.earth.radii_m(g.latitude_deg.to_radians());
        sd.latitude_rad = g.latitude_deg.to_radians() - arm_enu.y / (r_n + g.altitude_m);
        sd.longitude_rad = g.longitude_deg.to_radians()
            - arm_enu.x / ((r_e + g.altitude_m) * sd.latitude_rad.cos());
    }

    /// Where the mechanisation is (a coast epoch's navigation state).
    pub fn nav(&self) -> NavState {
        let sd = &self.sd;
        NavState {
            latitude_deg: sd.latitude_rad.to_degrees(),
            longitude_deg: sd.longitude_rad.to_degrees(),
            altitude_m: sd.height_m,
            velocity_enu_mps: sd.velocity_enu_mps.into(),
        }
    }

    /// An epoch at `time_ns`: measured with GNSS record `fix`, or a coast epoch (`None`).
    pub fn epoch(
        &mut self,
        time_ns: i64,
        nav: NavState,
        fix: Option<&GnssSample>,
        ctx: &EpochContext,
    ) -> Epoch {
        let settings = ctx.settings;
        let sd = &self.sd;
        let n = self.interval.n.max(1) as f64;
        let f = if self.interval.n > 0 {
            self.interval.specific_force_enu / n
        } else {
            sd.specific_force_enu_mps2
        };
        // The mechanisation stands at the last IMU sample, up to one IMU interval before the
        // epoch: velocity and position are carried forward to the epoch's time.
        let lag_s = ctx
            .last_imu_ns
            .map_or(0.0, |t| ns_to_s((time_ns - t).clamp(0, 50_000_000)));
        // The antenna's offset and velocity from the IMU's: C_nb r and C_nb (ω_nb × r).
        let (arm_enu, v_arm) = lever_arm_enu(settings.lever_arm_m, &self.rate_nb_b, sd);
        let (v_e, v_n) = (
            sd.velocity_enu_mps.x + sd.specific_force_enu_mps2.x * lag_s + v_arm.x,
            sd.velocity_enu_mps.y + sd.specific_force_enu_mps2.y * lag_s + v_arm.y,
        );
        // At rest — GNSS says stopped and the IMU was quiet over the whole interval — the
        // z gyro measures its bias (a vehicle yawing in place has no GNSS speed either).
        let zero_rate = fix
            .filter(|g| {
                gnss_stopped(g, settings, ctx.default_velocity_sigma_mps)
                    && self.interval.n > 0
                    && !self.interval.moved
            })
            .map(|_| ZeroRate {
                residual_radps: self.interval.z_rate_residual / n,
                sigma_radps: GYRO_SAMPLE_SIGMA_RADPS / n.sqrt(),
            });
        let position_residual = fix
            .and_then(|g| g.position_sigma_m.map(|sigma| (g, sigma)))
            .filter(|&(_, sigma)| settings.use_positions && sigma <= settings.position_sigma_max_m)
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
                    sigma_m: (sigma_m * settings.position_sigma_scale)
                        .max(settings.position_sigma_floor_m),
                }
            });
        let e = Epoch {
            time_ns,
            nav,
            gnss: fix.map(|g| {
                let (velocity_east_mps, velocity_north_mps) = self.gnss_velocity_at_stamp(g, lag_s);
                let m = g.measurement(ctx.default_velocity_sigma_mps);
                GnssMeasurement {
                    position_residual,
                    velocity_north_mps,
                    velocity_east_mps,
                    // σ² = σ_record² + (k |a|)² (`velocity_sigma_per_accel_s`).
                    velocity_sigma_mps: m
                        .velocity_sigma_mps
                        .hypot(settings.velocity_sigma_per_accel_s * f.x.hypot(f.y)),
                }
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
                heading_aid: ctx.course.map(|(course_deg, sigma_rad)| HeadingAid {
                    residual_rad: heading_difference_deg(sd.heading_deg(), course_deg).to_radians(),
                    sigma_rad,
                }),
            }),
            truth_heading_deg: None,
            reference_heading_deg: None,
        };
        self.interval = Interval::default();
        e
    }

    /// Moves the mechanised position by (`north_m`, `east_m`) back (a position residual
    /// taken out whole).
    pub fn shift_position_m(&mut self, north_m: f64, east_m: f64) {
        let sd = &mut self.sd;
        let (r_n, r_e) = sd.earth.radii_m(sd.latitude_rad);
        sd.latitude_rad -= north_m / (r_n + sd.height_m);
        sd.longitude_rad -= east_m / ((r_e + sd.height_m) * sd.latitude_rad.cos());
    }

    /// Applies the filter's estimate of this mechanisation's errors (`ins` states) and the
    /// filter restarts from zero.
    pub fn feedback(&mut self, x: &[f64]) {
        let sd = &mut self.sd;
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
}
