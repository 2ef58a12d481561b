//! Tests of the vehicle scenarios (docs/vehicles.md): their truth is physically consistent (a
//! perfect IMU mechanises back to it; the rates and accelerations are the derivatives of the
//! attitude and velocity), and each has its defining property.

use std::path::{Path, PathBuf};

use dgkf_core::units::heading_difference_deg;
use dgkf_nav::{Mounting, Strapdown};
use dgkf_reader::{GnssSample, ImuSample, McapSource, Sample, SampleStream, StreamOptions};
use nalgebra::Vector3;

use super::vehicle::{turn_rate_radps, G0_MPS2};
use super::{simulate_imu, ImuScenario, Motion};

/// A scratch directory for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dgkf-vehicle-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The IMU samples (rotated into base_link), GNSS records and truth headings of a log.
fn read(path: &Path, mounting: &Mounting) -> (Vec<ImuSample>, Vec<GnssSample>, Vec<f64>) {
    let mut s = SampleStream::new(McapSource::open(path).unwrap(), StreamOptions::default());
    let (mut imu, mut gnss, mut truth) = (Vec::new(), Vec::new(), Vec::new());
    while let Some(x) = s.next_sample() {
        match x.unwrap() {
            Sample::Imu(mut i) => {
                let base = |v: [f64; 3]| mounting.to_base(&Vector3::from(v)).into();
                i.angular_velocity_radps = base(i.angular_velocity_radps);
                i.linear_acceleration_mps2 = base(i.linear_acceleration_mps2);
                imu.push(i);
            }
            Sample::Gnss(g) => gnss.push(g),
            Sample::Truth(t) => truth.push(t.heading_deg),
            _ => {}
        }
    }
    (imu, gnss, truth)
}

/// The built-in `name` with a perfect IMU (no biases, noise or vibration).
fn perfect(name: &str) -> ImuScenario {
    ImuScenario {
        gyro_bias_deg_h: [0.0; 3],
        gyro_noise_deg_s: [0.0; 3],
        gyro_vibration_deg_s: [0.0; 3],
        accel_bias_mps2: [0.0; 3],
        accel_noise_mps2: 0.0,
        ..ImuScenario::built_in(name).unwrap()
    }
}

/// Simulates the perfect-IMU `name` and mechanises it with dgkf-nav from the true initial
/// attitude and velocity (the truth's vertical velocity fed in, as `process` feeds GNSS's),
/// each interval with the mean of the samples at its ends (the samples are instantaneous, so
/// this trapezoid is second order where holding the first sample is first order). Returns the
/// worst heading error, deg, and horizontal velocity error, m/s, against the truth.
fn mechanise_perfect(name: &str, imu_rate_hz: Option<f64>) -> (f64, f64) {
    let mut sc = perfect(name);
    sc.imu_rate_hz = imu_rate_hz.unwrap_or(sc.imu_rate_hz);
    let dir = scratch(&format!("{name}-{}", sc.imu_rate_hz));
    let path = dir.join("perfect.mcap");
    let stats = simulate_imu(&sc, 1, &path).unwrap();
    let [mr, mp, my] = sc.mounting_rpy_deg;
    let (imu, gnss, truth) = read(&path, &Mounting::from_roll_pitch_yaw_deg(mr, mp, my));
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(
        (imu.len(), gnss.len()),
        (stats.imu_records, stats.gnss_records)
    );
    assert_eq!(truth.len(), imu.len());
    let dt = 1.0 / sc.imu_rate_hz;
    let m0 = sc.motion(0.0);
    assert!((truth[0] - m0.heading_deg).abs() < 1e-9);
    let (lat, lon) = (sc.latitude_deg.to_radians(), sc.longitude_deg.to_radians());
    let mut sd = Strapdown::new(m0.q_nb, lat, lon, sc.height_m);
    sd.velocity_enu_mps = m0.velocity_enu_mps;
    let (mut worst_heading, mut worst_v) = (0.0f64, 0.0f64);
    for (k, pair) in imu.windows(2).enumerate() {
        let mean = |f: fn(&ImuSample) -> [f64; 3]| {
            (Vector3::from(f(&pair[0])) + Vector3::from(f(&pair[1]))) * 0.5
        };
        sd.velocity_enu_mps.z = sc.motion(k as f64 * dt).velocity_enu_mps.z;
        sd.step(
            &mean(|s| s.angular_velocity_radps),
            &mean(|s| s.linear_acceleration_mps2),
            dt,
        );
        let next = sc.motion((k + 1) as f64 * dt);
        let e = heading_difference_deg(sd.heading_deg(), next.heading_deg);
        worst_heading = worst_heading.max(e.abs());
        worst_v = worst_v.max((sd.velocity_enu_mps - next.velocity_enu_mps).xy().norm());
    }
    (worst_heading, worst_v)
}

/// A perfect IMU on the multirotor (100 Hz: tilts of up to 19°, yaw at up to 60°/s, sideways
/// and backwards flight, 213 s) mechanises back to the truth: its readings are the body's.
#[test]
fn multirotor_perfect_imu_mechanises_back_to_the_truth() {
    let (heading, v) = mechanise_perfect("multirotor", None);
    eprintln!("multirotor: worst heading {heading:.2e} deg, velocity {v:.2e} m/s");
    assert!(heading < 0.01, "heading off by up to {heading} deg");
    assert!(v < 0.05, "velocity off by up to {v} m/s");
}

/// A perfect IMU on the fixed-wing (banked turns of 15–16°/s, crab, 290 s) mechanises back to
/// the truth: sampled at 100 Hz as tightly as the others; at its own 10 Hz the samples cost
/// the mechanisation (no coning correction) about 0.015° in the roll-ins, and that tilt costs
/// the free inertial velocity tenths of m/s over the flight.
#[test]
fn fixed_wing_perfect_imu_mechanises_back_to_the_truth() {
    let (heading, v) = mechanise_perfect("fixed-wing", Some(100.0));
    eprintln!("fixed-wing at 100 Hz: worst heading {heading:.2e} deg, velocity {v:.2e} m/s");
    assert!(heading < 0.01, "heading off by up to {heading} deg");
    assert!(v < 0.05, "velocity off by up to {v} m/s");
    let (heading, v) = mechanise_perfect("fixed-wing", None);
    eprintln!("fixed-wing at 10 Hz: worst heading {heading:.2e} deg, velocity {v:.2e} m/s");
    assert!(heading < 0.03, "heading off by up to {heading} deg");
    assert!(v < 0.5, "velocity off by up to {v} m/s");
}

/// A perfect IMU on the walker (100 Hz: the gait's bounce, surge and sway, corners, 241 s)
/// mechanises back to the truth.
#[test]
fn walker_perfect_imu_mechanises_back_to_the_truth() {
    let (heading, v) = mechanise_perfect("walker", None);
    eprintln!("walker: worst heading {heading:.2e} deg, velocity {v:.2e} m/s");
    assert!(heading < 0.01, "heading off by up to {heading} deg");
    assert!(v < 0.05, "velocity off by up to {v} m/s");
}

/// The truth sampled every `step_s` over the scenario: (t, motion).
fn samples(sc: &ImuScenario, step_s: f64) -> Vec<(f64, Motion)> {
    let n = (sc.duration_s() / step_s).floor() as usize;
    (0..=n)
        .map(|k| (k as f64 * step_s, sc.motion(k as f64 * step_s)))
        .collect()
}

/// Each vehicle's body rate and acceleration are the derivatives of its attitude and velocity
/// (central differences, h = 0.1 ms, at times off the legs' ends), so the IMU built from them
/// is the body's.
#[test]
fn vehicle_rates_and_accelerations_are_the_truths_derivatives() {
    let h = 1e-4;
    for name in ["multirotor", "fixed-wing", "walker"] {
        let sc = ImuScenario::built_in(name).unwrap();
        let (mut worst_w, mut worst_a) = (0.0f64, 0.0f64);
        for k in 0..(sc.duration_s() / 0.05) as usize {
            let t = 0.0137 + k as f64 * 0.05;
            let m = sc.motion(t);
            let (before, after) = (sc.motion(t - h), sc.motion(t + h));
            let w = (before.q_nb.inverse() * after.q_nb).scaled_axis() / (2.0 * h);
            let a = (after.velocity_enu_mps - before.velocity_enu_mps) / (2.0 * h);
            worst_w = worst_w.max((w - m.omega_nb_b_radps).norm());
            worst_a = worst_a.max((a - m.accel_enu_mps2).norm());
        }
        // Central differences err by h²/6 of the third derivative, and round-off by ~1e-16/h.
        assert!(worst_w < 1e-6, "{name}: body rate off by {worst_w} rad/s");
        assert!(worst_a < 1e-5, "{name}: acceleration off by {worst_a} m/s²");
    }
}

/// Course of an ENU velocity, deg clockwise from north.
fn course_deg(v: &Vector3<f64>) -> f64 {
    v.x.atan2(v.y).to_degrees()
}

/// Heading rate from the truth, deg/s (central difference).
fn heading_rate_deg_s(sc: &ImuScenario, t: f64) -> f64 {
    let h = 1e-3;
    heading_difference_deg(sc.motion(t + h).heading_deg, sc.motion(t - h).heading_deg) / (2.0 * h)
}

/// The multirotor starts in flight, flies with its body yaw unrelated to its course (over
/// 45° apart for most of the moving time: sideways, backwards), yaws in place while hovering,
/// and tilts with its horizontal acceleration exactly as thrust along body z demands,
/// accelerating forwards, backwards, left and right.
#[test]
fn multirotor_flies_sideways_yaws_in_place_and_tilts_with_its_acceleration() {
    let sc = ImuScenario::built_in("multirotor").unwrap();
    let all = samples(&sc, 0.1);
    assert!(all[0].1.velocity_enu_mps.norm() > 3.0, "starts in flight");
    let moving: Vec<_> = all
        .iter()
        .filter(|(_, m)| m.velocity_enu_mps.xy().norm() > 1.0)
        .collect();
    let apart = moving
        .iter()
        .filter(|(_, m)| {
            heading_difference_deg(m.heading_deg, course_deg(&m.velocity_enu_mps)).abs() > 45.0
        })
        .count();
    let fraction = apart as f64 / moving.len() as f64;
    assert!(
        fraction > 0.5,
        "yaw − course > 45° for {fraction} of the moving time"
    );
    let hover_yaw_s = all
        .iter()
        .filter(|(t, m)| {
            m.velocity_enu_mps.norm() < 1e-9 && heading_rate_deg_s(&sc, *t).abs() >= 20.0
        })
        .count() as f64
        * 0.1;
    assert!(
        hover_yaw_s > 5.0,
        "hovering while yawing at 20°/s or more for {hover_yaw_s} s"
    );
    let max_rate = all
        .iter()
        .map(|(t, _)| heading_rate_deg_s(&sc, *t).abs())
        .fold(0.0, f64::max);
    assert!(
        (55.0..=61.0).contains(&max_rate),
        "yaw rate up to {max_rate}°/s"
    );
    let (mut max_tilt, mut quadrants) = (0.0f64, [false; 4]);
    for (_, m) in &all {
        let a = m.accel_enu_mps2;
        let z_up = (m.q_nb * Vector3::z()).z;
        let tilt = z_up.clamp(-1.0, 1.0).acos();
        let expected = a.xy().norm().atan2(G0_MPS2 + a.z);
        assert!(
            (tilt - expected).abs() < 1e-9,
            "tilt {tilt} vs atan(a_h/(g + a_u)) {expected}"
        );
        max_tilt = max_tilt.max(tilt.to_degrees());
        let a_b = m.q_nb.inverse() * Vector3::new(a.x, a.y, 0.0);
        if a.xy().norm() > 1.0 {
            let bearing = a_b.y.atan2(a_b.x).to_degrees(); // 0 forward, 90 left
            quadrants[(((bearing + 405.0) % 360.0) / 90.0) as usize] = true;
        }
    }
    assert!((10.0..=25.0).contains(&max_tilt), "tilt up to {max_tilt}°");
    assert_eq!(
        quadrants, [true; 4],
        "accelerations forward, left, back, right"
    );
    let top = all
        .iter()
        .map(|(_, m)| m.velocity_enu_mps.xy().norm())
        .fold(0.0, f64::max);
    let climb = all
        .iter()
        .map(|(_, m)| m.velocity_enu_mps.z.abs())
        .fold(0.0, f64::max);
    assert!(
        (6.5..=7.5).contains(&top) && climb >= 1.0,
        "speed {top}, climb {climb}"
    );
}

/// The fixed-wing crabs into its crosswind by 10–20° on every straight leg (body yaw − GNSS
/// course), flies at 15–25 m/s airspeed, and turns in coordinated turns banked 20–35°
/// (turn rate g·tan(bank)/airspeed, no lateral specific force).
#[test]
fn fixed_wing_crabs_into_the_wind_and_banks_its_turns() {
    let sc = ImuScenario::built_in("fixed-wing").unwrap();
    let wind = Vector3::new(sc.wind_en_mps[0], sc.wind_en_mps[1], 0.0);
    let (mut crabs, mut max_bank, mut turning_s) = (Vec::new(), 0.0f64, 0.0);
    for (t, m) in samples(&sc, 0.1) {
        let airspeed = (m.velocity_enu_mps - wind).norm();
        assert!(
            (15.0..=25.0).contains(&airspeed),
            "airspeed {airspeed} at {t}"
        );
        let (bank, pitch, _) = m.q_nb.euler_angles();
        assert!(pitch.abs() < 1e-12, "level flight");
        let rate = heading_rate_deg_s(&sc, t).to_radians();
        // The truth's body rate about the vertical is the turn rate of the bank it flies.
        let w_up = (m.q_nb * m.omega_nb_b_radps).z;
        assert!((-w_up - turn_rate_radps(bank.to_degrees(), airspeed)).abs() < 1e-9);
        let f_b = m.q_nb.inverse() * (m.accel_enu_mps2 + Vector3::new(0.0, 0.0, G0_MPS2));
        assert!(
            f_b.y.abs() < 1e-9,
            "lateral specific force {} at {t}",
            f_b.y
        );
        max_bank = max_bank.max(bank.to_degrees().abs());
        if rate.to_degrees().abs() < 1e-6 {
            crabs.push(heading_difference_deg(
                m.heading_deg,
                course_deg(&m.velocity_enu_mps),
            ));
        } else if bank.to_degrees().abs() >= 20.0 {
            turning_s += 0.1;
        }
    }
    let (lo, hi) = crabs.iter().fold((f64::MAX, 0.0f64), |(lo, hi), c| {
        (lo.min(c.abs()), hi.max(c.abs()))
    });
    assert!(
        crabs.len() > 1000 && lo >= 10.0 && hi <= 20.0,
        "crab {lo}–{hi}° on {} straight samples",
        crabs.len()
    );
    assert!(
        (34.9..=35.0 + 1e-9).contains(&max_bank),
        "bank up to {max_bank}°"
    );
    assert!(turning_s > 40.0, "banked 20° or more for {turning_s} s");
}

/// The walker stands for 10 s, then walks at 1.3 m/s on average with its gait (bounce
/// ±0.04 m at 1.8 Hz, yaw sway ±4°); its GNSS course jitters by tens of degrees from fix to
/// fix (velocity σ 0.4 m/s).
#[test]
fn walker_walks_with_a_gait_and_a_jittery_gnss_course() {
    let sc = ImuScenario::built_in("walker").unwrap();
    let all = samples(&sc, 0.01);
    assert!(all
        .iter()
        .take_while(|(t, _)| *t <= 10.0)
        .all(|(_, m)| m.velocity_enu_mps.norm() == 0.0));
    let walking: Vec<_> = all
        .iter()
        .filter(|(_, m)| m.velocity_enu_mps.xy().norm() > 0.9)
        .collect();
    let mean = walking
        .iter()
        .map(|(_, m)| m.velocity_enu_mps.xy().norm())
        .sum::<f64>()
        / walking.len() as f64;
    assert!(
        (mean - 1.3).abs() < 0.02 && walking.len() > 20_000,
        "mean walking speed {mean}"
    );
    // Height from the vertical velocity: ±bounce_m about a level walk.
    let (mut z, mut z_lo, mut z_hi) = (0.0, 0.0f64, 0.0f64);
    for (_, m) in &all {
        z += m.velocity_enu_mps.z * 0.01;
        (z_lo, z_hi) = (z_lo.min(z), z_hi.max(z));
    }
    assert!(
        (z_lo + 0.04).abs() < 0.005 && (z_hi - 0.04).abs() < 0.005,
        "bounce {z_lo}..{z_hi} m"
    );
    let sway = walking
        .iter()
        .map(|(_, m)| heading_difference_deg(m.heading_deg, course_deg(&m.velocity_enu_mps)).abs())
        .fold(0.0, f64::max);
    assert!((3.9..=4.01).contains(&sway), "yaw sway up to {sway}°");
    // The GNSS course from fix to fix while walking.
    let dir = scratch("walker-gnss");
    simulate_imu(&sc, 1, &dir.join("w.mcap")).unwrap();
    let (_, gnss, _) = read(
        &dir.join("w.mcap"),
        &Mounting::from_roll_pitch_yaw_deg(0.0, 0.0, 0.0),
    );
    std::fs::remove_dir_all(&dir).ok();
    let t0 = gnss[0].time_ns;
    let courses: Vec<f64> = gnss
        .iter()
        .filter(|g| {
            sc.motion((g.time_ns - t0) as f64 * 1e-9)
                .velocity_enu_mps
                .xy()
                .norm()
                > 0.9
        })
        .map(|g| g.velocity_east_mps.atan2(g.velocity_north_mps).to_degrees())
        .collect();
    let jumps: Vec<f64> = courses
        .windows(2)
        .map(|c| heading_difference_deg(c[1], c[0]))
        .collect();
    let rms = (jumps.iter().map(|j| j * j).sum::<f64>() / jumps.len() as f64).sqrt();
    assert!(
        jumps.len() > 700 && (15.0..=40.0).contains(&rms),
        "course jumps {rms}° RMS over {} fixes",
        jumps.len()
    );
}

/// A key that the scenario's vehicle does not read is an error naming it and its vehicles; a
/// fixed-wing too slow to fly and a walker walking backwards are refused.
#[test]
fn keys_of_another_vehicle_are_refused() {
    let bad = |text: &str| {
        ImuScenario::from_toml(text, "x.toml")
            .unwrap_err()
            .to_string()
    };
    let leg = "[[legs]]\nduration_s = 5.0\n";
    let e = bad(&format!("{leg}bank_deg = 20.0\n"));
    assert!(
        e.contains("legs[0]: bank_deg") && e.contains("\"car\"") && e.contains("fixed-wing"),
        "{e}"
    );
    let e = bad(&format!(
        "vehicle = \"multirotor\"\n{leg}accel_mps2 = 1.0\n"
    ));
    assert!(e.contains("accel_mps2") && e.contains("for car"), "{e}");
    let e = bad(&format!(
        "vehicle = \"walker\"\nwind_en_mps = [1.0, 0.0]\n{leg}"
    ));
    assert!(e.contains("wind_en_mps"), "{e}");
    let e = bad(&format!(
        "vehicle = \"fixed-wing\"\ninitial_speed_mps = 20.0\n{leg}speed_change_mps = -17.0\n"
    ));
    assert!(e.contains("airspeed"), "{e}");
    let e = bad(&format!(
        "vehicle = \"walker\"\n[gait]\nstep_hz = 2.0\nspeed_mps = 1.0\nsurge_mps = 1.5\n{leg}"
    ));
    assert!(e.contains("surge_mps"), "{e}");
    let e = bad(&format!("vehicle = \"plane\"\n{leg}"));
    assert!(e.contains("unknown variant"), "{e}");
}
