//! The true motion of the vehicles whose body does not point along the velocity
//! (docs/vehicles.md): a multirotor (body yaw free of the velocity, tilted by its acceleration),
//! a fixed-wing aircraft in wind (body along the air velocity, so it crabs; banked coordinated
//! turns) and a walker (a path with a gait's bounce, surge and sway); and, for every vehicle,
//! `ImuScenario::motion` (a car's from scenario.rs) and the scenario's checks.
//!
//! Everything is in closed form — velocity, acceleration and the attitude's Euler angles with
//! their exact rates — so the IMU built from it (`ω_nb^b` from the Euler rates, `f^b` from the
//! acceleration, imu.rs) is what a perfect IMU on that body measures.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use dgkf_core::units::wrap_heading_deg;
use nalgebra::{UnitQuaternion, Vector3};

use super::scenario::{Gait, ImuScenario, Leg, Motion, Vehicle};

/// Gravity of the attitude laws (thrust along body z, the coordinated turn), m/s².
pub(super) const G0_MPS2: f64 = 9.80665;

/// The raised-cosine ramp at fraction `u` of a leg: `s = u − sin(2πu)/(2π)` from 0 to 1, its
/// derivatives `s' = 1 − cos 2πu` and `s'' = 2π sin 2πu` (both zero at the ends), and its
/// integral `∫₀ᵘ s = u²/2 + (cos 2πu − 1)/(4π²)` (1/2 over the whole leg).
#[derive(Clone, Copy, Debug)]
struct Ramp {
    s: f64,
    ds: f64,
    dds: f64,
    int: f64,
}

impl Ramp {
    /// The ramp `tau` s into a leg of `duration_s`.
    fn at(tau: f64, duration_s: f64) -> Ramp {
        let u = if duration_s > 0.0 {
            tau / duration_s
        } else {
            0.0
        };
        let (sn, cs) = (TAU * u).sin_cos();
        Ramp {
            s: u - sn / TAU,
            ds: 1.0 - cs,
            dds: TAU * sn,
            int: 0.5 * u * u + (cs - 1.0) / (TAU * TAU),
        }
    }
}

/// The leg that `t` falls in and the time into it, with the legs before it; `t` is held to the
/// scenario's span (before the start: the start, past the end: the end of the last leg).
fn locate(legs: &[Leg], t: f64) -> (&[Leg], Leg, f64) {
    let mut start = 0.0;
    for (i, leg) in legs.iter().enumerate() {
        if t < start + leg.duration_s || i + 1 == legs.len() {
            return (&legs[..i], *leg, (t - start).clamp(0.0, leg.duration_s));
        }
        start += leg.duration_s;
    }
    (legs, Leg::default(), 0.0)
}

/// An attitude as Euler angles, rad — heading ψ (clockwise from north), pitch θ (nose up), roll
/// φ (right side down) — and their rates, rad/s: base_link → ENU is `Rz(π/2 − ψ) Ry(−θ) Rx(φ)`.
#[derive(Clone, Copy, Debug, Default)]
struct Euler {
    heading: f64,
    pitch: f64,
    roll: f64,
    heading_rate: f64,
    pitch_rate: f64,
    roll_rate: f64,
}

impl Euler {
    /// The motion of a body in this attitude with velocity `v` and acceleration `a` (ENU).
    fn motion(&self, v: Vector3<f64>, a: Vector3<f64>) -> Motion {
        let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), FRAC_PI_2 - self.heading);
        let ry = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -self.pitch);
        let rx = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), self.roll);
        // ω_nb^b = (Ry(−θ) Rx(φ))ᵀ (0, 0, −ψ') + Rx(φ)ᵀ (0, −θ', 0) + (φ', 0, 0)
        let omega = (ry * rx).inverse() * Vector3::new(0.0, 0.0, -self.heading_rate)
            + rx.inverse() * Vector3::new(0.0, -self.pitch_rate, 0.0)
            + Vector3::new(self.roll_rate, 0.0, 0.0);
        Motion {
            q_nb: rz * ry * rx,
            velocity_enu_mps: v,
            accel_enu_mps2: a,
            omega_nb_b_radps: omega,
            heading_deg: wrap_heading_deg(self.heading.to_degrees()),
        }
    }
}

/// Forward and right unit vectors (ENU) of heading `h` (rad clockwise from north); the forward
/// one turns at `h'` times the right one.
fn forward_right(h: f64) -> (Vector3<f64>, Vector3<f64>) {
    let (sh, ch) = h.sin_cos();
    (Vector3::new(sh, ch, 0.0), Vector3::new(ch, -sh, 0.0))
}

/// A multirotor at `t`: velocity from `initial_velocity_enu_mps` by the legs' velocity changes,
/// body yaw from `heading_deg` by their yaw rates and changes, independently; the body tilted
/// so that its z axis carries the specific force (thrust only).
pub(super) fn multirotor(sc: &ImuScenario, t: f64) -> Motion {
    let (done, leg, tau) = locate(&sc.legs, t);
    let mut v = Vector3::from(sc.initial_velocity_enu_mps);
    let mut yaw = sc.heading_deg.to_radians();
    for l in done {
        v += Vector3::from(l.velocity_change_enu_mps);
        yaw += (l.yaw_rate_deg_s * l.duration_s + l.yaw_change_deg).to_radians();
    }
    let (t_leg, r) = (leg.duration_s, Ramp::at(tau, leg.duration_s));
    let dv = Vector3::from(leg.velocity_change_enu_mps);
    let (rate, dyaw) = (
        leg.yaw_rate_deg_s.to_radians(),
        leg.yaw_change_deg.to_radians(),
    );
    let (v, a) = (v + dv * r.s, dv * (r.ds / t_leg));
    let jerk = dv * (r.dds / (t_leg * t_leg));
    let yaw_rate = rate + dyaw * r.ds / t_leg;
    thrust_attitude(yaw + rate * tau + dyaw * r.s, yaw_rate, &a, &jerk).motion(v, a)
}

/// A multirotor's attitude at heading ψ (rate ψ'): body z along the specific force `a − g`. In
/// the heading's frame (forward f, left l, up) `θ = −atan2(a_f, g + a_u)` and
/// `φ = −atan2(a_l, √(a_f² + (g + a_u)²))`; their rates from the jerk `j` and ψ', which turns the
/// horizontal acceleration in that frame (`a_f' = j_f − ψ' a_l`, `a_l' = j_l + ψ' a_f`).
fn thrust_attitude(heading: f64, heading_rate: f64, a: &Vector3<f64>, j: &Vector3<f64>) -> Euler {
    let (fwd, right) = forward_right(heading);
    let (a_f, a_l) = (a.dot(&fwd), -a.dot(&right));
    let da_f = j.dot(&fwd) - heading_rate * a_l;
    let da_l = -j.dot(&right) + heading_rate * a_f;
    let (g_z, dg_z) = (G0_MPS2 + a.z, j.z);
    let h = a_f.hypot(g_z);
    let dh = (a_f * da_f + g_z * dg_z) / h;
    // d/dt atan2(y, x) = (x y' − y x') / (x² + y²)
    Euler {
        heading,
        heading_rate,
        pitch: -a_f.atan2(g_z),
        pitch_rate: -(g_z * da_f - a_f * dg_z) / (h * h),
        roll: -a_l.atan2(h),
        roll_rate: -(h * da_l - a_l * dh) / (a_l * a_l + h * h),
    }
}

/// The coordinated turn rate at `bank_deg` and `airspeed_mps`: `ψ' = g tan(bank)/V`, rad/s.
pub(super) fn turn_rate_radps(bank_deg: f64, airspeed_mps: f64) -> f64 {
    G0_MPS2 * bank_deg.to_radians().tan() / airspeed_mps
}

/// A fixed-wing aircraft at `t`: airspeed from `initial_speed_mps` by the legs' speed changes,
/// turn rate ramped from leg to leg towards each leg's `bank_deg`; the body along the air
/// velocity (level, no sideslip), the ground velocity that plus the wind, and the bank of the
/// coordinated turn `tan φ = V ψ'/g` (no lateral specific force).
pub(super) fn fixed_wing(sc: &ImuScenario, t: f64) -> Motion {
    let (done, leg, tau) = locate(&sc.legs, t);
    let (mut speed, mut rate) = (sc.initial_speed_mps, 0.0);
    let mut heading = sc.heading_deg.to_radians();
    for l in done {
        let end_speed = speed + l.speed_change_mps;
        let end_rate = turn_rate_radps(l.bank_deg, end_speed);
        // ∫ of the ramped rate over the leg: the mean of its ends.
        heading += 0.5 * (rate + end_rate) * l.duration_s;
        (speed, rate) = (end_speed, end_rate);
    }
    let (t_leg, r) = (leg.duration_s, Ramp::at(tau, leg.duration_s));
    let dr = turn_rate_radps(leg.bank_deg, speed + leg.speed_change_mps) - rate;
    let heading = heading + rate * tau + dr * t_leg * r.int;
    let airspeed = speed + leg.speed_change_mps * r.s;
    let d_airspeed = leg.speed_change_mps * r.ds / t_leg;
    let (turn, d_turn) = (rate + dr * r.s, dr * r.ds / t_leg);
    let (fwd, right) = forward_right(heading);
    let [wind_e, wind_n] = sc.wind_en_mps;
    let v = fwd * airspeed + Vector3::new(wind_e, wind_n, 0.0);
    let a = fwd * d_airspeed + right * (airspeed * turn);
    let x = airspeed * turn / G0_MPS2;
    let dx = (d_airspeed * turn + airspeed * d_turn) / G0_MPS2;
    Euler {
        heading,
        heading_rate: turn,
        roll: x.atan(),
        roll_rate: dx / (1.0 + x * x),
        ..Euler::default()
    }
    .motion(v, a)
}

/// A walker at `t`: walking speed from `initial_speed_mps` by the legs' speed changes, course
/// from `heading_deg` by their yaw rates and changes; the gait adds surge along the course,
/// bounce to the vertical velocity and sway to the body's yaw and roll (pitch stays 0).
pub(super) fn walker(sc: &ImuScenario, t: f64) -> Motion {
    let (done, leg, tau) = locate(&sc.legs, t);
    let (mut speed, mut course) = (sc.initial_speed_mps, sc.heading_deg.to_radians());
    for l in done {
        speed += l.speed_change_mps;
        course += (l.yaw_rate_deg_s * l.duration_s + l.yaw_change_deg).to_radians();
    }
    let (t_leg, r) = (leg.duration_s, Ramp::at(tau, leg.duration_s));
    let dv = leg.speed_change_mps;
    let walking = [
        speed + dv * r.s,
        dv * r.ds / t_leg,
        dv * r.dds / (t_leg * t_leg),
    ];
    let (rate, dyaw) = (
        leg.yaw_rate_deg_s.to_radians(),
        leg.yaw_change_deg.to_radians(),
    );
    let course = course + rate * tau + dyaw * r.s;
    let course_rate = rate + dyaw * r.ds / t_leg;
    let g = GaitNow::at(&sc.gait, t, walking);
    let (speed, d_speed) = (walking[0] + g.surge[0], walking[1] + g.surge[1]);
    let (fwd, right) = forward_right(course);
    let up = Vector3::z();
    let v = fwd * speed + up * g.bounce[1];
    let a = fwd * d_speed + right * (speed * course_rate) + up * g.bounce[2];
    Euler {
        heading: course + g.yaw[0],
        heading_rate: course_rate + g.yaw[1],
        roll: g.roll[0],
        roll_rate: g.roll[1],
        ..Euler::default()
    }
    .motion(v, a)
}

/// The gait's oscillations at one instant, each as value, first and second derivative:
/// `x = e A sin ωt` with `e = walking speed / gait.speed_mps`, so
/// `x' = e' A sin ωt + e A ω cos ωt` and `x'' = e'' A sin ωt + 2 e' A ω cos ωt − e A ω² sin ωt`.
struct GaitNow {
    /// Along-course speed oscillation, m/s.
    surge: [f64; 3],
    /// Height oscillation, m.
    bounce: [f64; 3],
    /// Body yaw sway, rad.
    yaw: [f64; 3],
    /// Body roll sway, rad.
    roll: [f64; 3],
}

impl GaitNow {
    /// At `t` s for the walking speed `walking` (value, first and second derivative).
    fn at(gait: &Gait, t: f64, walking: [f64; 3]) -> GaitNow {
        if gait.speed_mps <= 0.0 {
            // validate: no gait amplitudes then.
            let zero = [0.0; 3];
            return GaitNow {
                surge: zero,
                bounce: zero,
                yaw: zero,
                roll: zero,
            };
        }
        let e = walking.map(|x| x / gait.speed_mps);
        let osc = |amplitude: f64, w: f64| {
            let (s, c) = (w * t).sin_cos();
            [
                amplitude * e[0] * s,
                amplitude * (e[1] * s + e[0] * w * c),
                amplitude * (e[2] * s + 2.0 * e[1] * w * c - e[0] * w * w * s),
            ]
        };
        let (step, stride) = (TAU * gait.step_hz, PI * gait.step_hz);
        GaitNow {
            surge: osc(gait.surge_mps, step),
            bounce: osc(gait.bounce_m, step),
            yaw: osc(gait.yaw_sway_deg.to_radians(), stride),
            roll: osc(gait.roll_sway_deg.to_radians(), stride),
        }
    }
}

impl Vehicle {
    /// The name in a scenario file.
    pub fn name(self) -> &'static str {
        match self {
            Vehicle::Car => "car",
            Vehicle::Multirotor => "multirotor",
            Vehicle::FixedWing => "fixed-wing",
            Vehicle::Walker => "walker",
        }
    }
}

/// Each vehicle-specific key, whether it is set (or not finite) and the vehicles that read it.
type Keys<const N: usize> = [(&'static str, bool, &'static [Vehicle]); N];

/// The keys of a leg beyond `duration_s`.
fn leg_keys(l: &Leg) -> Keys<7> {
    use Vehicle::*;
    [
        ("accel_mps2", l.accel_mps2 != 0.0, &[Car]),
        (
            "yaw_rate_deg_s",
            l.yaw_rate_deg_s != 0.0,
            &[Car, Multirotor, Walker],
        ),
        ("pitch_rate_deg_s", l.pitch_rate_deg_s != 0.0, &[Car]),
        (
            "yaw_change_deg",
            l.yaw_change_deg != 0.0,
            &[Multirotor, Walker],
        ),
        (
            "velocity_change_enu_mps",
            l.velocity_change_enu_mps != [0.0; 3],
            &[Multirotor],
        ),
        (
            "speed_change_mps",
            l.speed_change_mps != 0.0,
            &[FixedWing, Walker],
        ),
        ("bank_deg", l.bank_deg != 0.0, &[FixedWing]),
    ]
}

/// The scenario's vehicle-specific keys.
fn scenario_keys(sc: &ImuScenario) -> Keys<4> {
    use Vehicle::*;
    [
        (
            "initial_velocity_enu_mps",
            sc.initial_velocity_enu_mps != [0.0; 3],
            &[Multirotor],
        ),
        (
            "initial_speed_mps",
            sc.initial_speed_mps != 0.0,
            &[FixedWing, Walker],
        ),
        ("wind_en_mps", sc.wind_en_mps != [0.0; 2], &[FixedWing]),
        ("gait", sc.gait != Gait::default(), &[Walker]),
    ]
}

/// A key set for a vehicle that does not read it is an error naming both.
fn check_keys<const N: usize>(keys: Keys<N>, vehicle: Vehicle, at: &str) -> Result<(), String> {
    match keys
        .iter()
        .find(|(_, set, who)| *set && !who.contains(&vehicle))
    {
        Some((key, _, who)) => Err(format!(
            "{at}{key} is not read by vehicle = \"{}\" (it is for {})",
            vehicle.name(),
            who.iter().map(|v| v.name()).collect::<Vec<_>>().join(", ")
        )),
        None => Ok(()),
    }
}

/// The motion and the checks of a scenario, by its vehicle's kind.
impl ImuScenario {
    /// The true motion at `t` (s from the start), by the vehicle's kind.
    pub fn motion(&self, t: f64) -> Motion {
        match self.vehicle {
            Vehicle::Car => self.car_motion(t),
            Vehicle::Multirotor => multirotor(self, t),
            Vehicle::FixedWing => fixed_wing(self, t),
            Vehicle::Walker => walker(self, t),
        }
    }

    /// The scenario's checks: the common ones, a car's laps, then the vehicle's own.
    pub(crate) fn validate(&self) -> Result<(), String> {
        if !matches!(self.encoding.as_str(), "json" | "ros2" | "px4") {
            return Err(format!(
                "encoding must be \"json\", \"ros2\" or \"px4\", got {:?}",
                self.encoding
            ));
        }
        for (n, v) in [
            ("imu_rate_hz", self.imu_rate_hz),
            ("gnss_rate_hz", self.gnss_rate_hz),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 10_000.0) {
                return Err(format!("{n} must be in (0, 10000], got {v}"));
            }
        }
        if self.legs.is_empty()
            || self
                .legs
                .iter()
                .any(|l| l.duration_s.is_nan() || l.duration_s <= 0.0)
        {
            return Err("legs must be non-empty, each with a positive duration_s".into());
        }
        if !(self.vibration_hz.is_finite() && self.vibration_hz >= 0.0) {
            return Err(format!(
                "vibration_hz must be 0 or positive, got {}",
                self.vibration_hz
            ));
        }
        if self.duration_s() * self.imu_rate_hz > 5e7 {
            return Err("too many IMU records (duration × rate > 5e7)".into());
        }
        self.validate_laps()?;
        validate(self)
    }
}

/// The vehicle-specific checks: only the vehicle's own keys are set, and (other than for a
/// car, whose checks are the scenario's) its numbers are finite and physical.
pub(super) fn validate(sc: &ImuScenario) -> Result<(), String> {
    check_keys(scenario_keys(sc), sc.vehicle, "")?;
    for (i, l) in sc.legs.iter().enumerate() {
        check_keys(leg_keys(l), sc.vehicle, &format!("legs[{i}]: "))?;
    }
    if sc.vehicle == Vehicle::Car {
        return Ok(());
    }
    let g = &sc.gait;
    let numbers = [sc.heading_deg, sc.initial_speed_mps, g.step_hz, g.speed_mps]
        .into_iter()
        .chain(sc.initial_velocity_enu_mps)
        .chain(sc.wind_en_mps)
        .chain([g.bounce_m, g.surge_mps, g.yaw_sway_deg, g.roll_sway_deg])
        .chain(sc.legs.iter().flat_map(|l| {
            [
                l.yaw_rate_deg_s,
                l.yaw_change_deg,
                l.speed_change_mps,
                l.bank_deg,
            ]
            .into_iter()
            .chain(l.velocity_change_enu_mps)
        }));
    if numbers.into_iter().any(|x| !x.is_finite()) {
        return Err(format!(
            "{} scenario: numbers must be finite",
            sc.vehicle.name()
        ));
    }
    match sc.vehicle {
        Vehicle::Multirotor => validate_multirotor(sc),
        Vehicle::FixedWing => validate_speeds(sc, 5.0, "airspeed"),
        Vehicle::Walker => {
            validate_speeds(sc, 0.0, "walking speed")?;
            validate_gait(g)
        }
        Vehicle::Car => Ok(()),
    }
}

/// A multirotor's thrust stays upward: no leg descends with more than half of g.
fn validate_multirotor(sc: &ImuScenario) -> Result<(), String> {
    match sc.legs.iter().position(|l| {
        // peak vertical acceleration of the raised cosine: 2Δv/T
        2.0 * l.velocity_change_enu_mps[2] / l.duration_s < -0.5 * G0_MPS2
    }) {
        Some(i) => Err(format!(
            "legs[{i}]: the vertical velocity change needs a downward acceleration above g/2"
        )),
        None => Ok(()),
    }
}

/// The speed (airspeed, walking speed) at the start and at every leg's end is at least
/// `min_mps` (the ramps are monotone, so it is in between too); banks stay below 80°.
fn validate_speeds(sc: &ImuScenario, min_mps: f64, what: &str) -> Result<(), String> {
    let mut speed = sc.initial_speed_mps;
    if speed < min_mps {
        return Err(format!(
            "initial_speed_mps: the {what} must be at least {min_mps} m/s"
        ));
    }
    for (i, l) in sc.legs.iter().enumerate() {
        speed += l.speed_change_mps;
        if speed < min_mps {
            return Err(format!(
                "legs[{i}]: the {what} must stay at least {min_mps} m/s"
            ));
        }
        if l.bank_deg.abs() >= 80.0 {
            return Err(format!("legs[{i}]: bank_deg must be within ±80"));
        }
    }
    Ok(())
}

/// A gait's amplitudes are zero or positive, and need a positive step frequency and speed;
/// the surge stays below the speed (no walking backwards).
fn validate_gait(g: &Gait) -> Result<(), String> {
    let amplitudes = [g.bounce_m, g.surge_mps, g.yaw_sway_deg, g.roll_sway_deg];
    if amplitudes.iter().any(|&a| a < 0.0) || g.step_hz < 0.0 || g.speed_mps < 0.0 {
        return Err("gait: amplitudes, step_hz and speed_mps must be zero or positive".into());
    }
    if amplitudes.iter().any(|&a| a > 0.0) && (g.step_hz <= 0.0 || g.speed_mps <= 0.0) {
        return Err("gait: amplitudes need a positive step_hz and speed_mps".into());
    }
    if g.surge_mps >= g.speed_mps && g.surge_mps > 0.0 {
        return Err("gait: surge_mps must be below speed_mps".into());
    }
    Ok(())
}
