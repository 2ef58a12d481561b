//! Vehicles whose heading is not their course (issue 13): the simulated multirotor, fixed-wing
//! and walker (docs/vehicles.md), processed with no configuration — the heading against the
//! truth, and against the filter's own sigma, from the alignment on.

mod common;
use common::*;

use std::path::Path;

/// Simulates built-in `scenario` (seed 1), processes it with `--smooth` and no config, and
/// checks both headings: smoothed RMS below `smoothed_max_deg`, forward below
/// `forward_max_deg`, and at least 95 % of the epochs inside ±3σ. Returns the report and the
/// log's first truth time, s.
fn check(
    dir: &Path,
    scenario: &str,
    smoothed_max_deg: f64,
    forward_max_deg: f64,
) -> (serde_json::Value, f64) {
    let log = dir.join(format!("{scenario}.mcap"));
    dgkf_ok(&[
        "simulate",
        "--scenario",
        scenario,
        "-o",
        log.to_str().unwrap(),
    ]);
    let out = dir.join(format!("{scenario}.out.mcap"));
    let report = process(&log, &out, &["--smooth"]);
    let (ch, _) = read_mcap(&out);
    for (topic, max_deg) in [
        ("/dgkf/smoothed/heading", smoothed_max_deg),
        ("/dgkf/forward/heading", forward_max_deg),
    ] {
        let errors = truth_errors(&ch, topic);
        let inside = errors.iter().filter(|e| e.1.abs() <= 3.0 * e.2).count();
        let share = inside as f64 / errors.len() as f64;
        let rms_deg = rms(errors.iter().map(|e| e.1));
        eprintln!(
            "{scenario} {topic}: {rms_deg:.3}° RMS vs truth, {:.1} % inside ±3σ ({} epochs)",
            100.0 * share,
            errors.len()
        );
        assert!(errors.len() > 300, "{scenario}: {} epochs", errors.len());
        assert!(rms_deg < max_deg, "{scenario} {topic}: {rms_deg}°");
        assert!(share >= 0.95, "{scenario} {topic}: {share} inside ±3σ");
    }
    // The heading is found by the yaw bank, not taken from the course.
    assert_eq!(report["alignment"]["method"], "yaw-bank", "{report}");
    assert!(report["alignment"]["heading_sigma_deg"].as_f64().unwrap() <= 3.0);
    let t0_s = time_ns(&ch["/truth"].messages[0].1) as f64 * 1e-9;
    (report, t0_s)
}

/// Starts in the air flying sideways (no rest), hovers and yaws in place, flies backwards.
#[test]
fn simulated_multirotor_heading_without_course_or_rest() {
    let dir = tempfile::tempdir().unwrap();
    // Issue 13: smoothed < 2°; seeds 1–3 in docs/vehicles.md (scripts/vehicle_figures.py).
    let (r, _) = check(dir.path(), "multirotor", 2.0, 3.0);
    // Never at rest: no rest period, levelled in motion.
    assert!(r["rest_periods_s"].as_array().unwrap().is_empty(), "{r}");
}

/// 10 Hz IMU, crabbing 12–17° into the wind, banked turns.
#[test]
fn simulated_fixed_wing_heading_with_crab_and_a_10_hz_imu() {
    let dir = tempfile::tempdir().unwrap();
    // Issue 13: smoothed < 2°; seeds 1–3 in docs/vehicles.md.
    let (r, _) = check(dir.path(), "fixed-wing", 2.0, 2.5);
    // The aliased vibration (0.4°/s on x and y, 0.2°/s on z, at 47.3 Hz read at 10 Hz) is
    // measured from the log per axis, not the car's default.
    let gyro = f64s(&r["imu_noise"]["gyro_noise_deg_rt_h"]);
    assert!(
        (7.5..9.5).contains(&gyro[0]) && (7.5..9.5).contains(&gyro[1]),
        "{gyro:?}"
    );
    assert!((3.5..5.5).contains(&gyro[2]), "{gyro:?}");
    assert_eq!(r["imu_noise"]["gyro_source"][2], "measured");
}

/// A pedestrian at 1.3 m/s with a gait and a GNSS course jittering by tens of degrees.
#[test]
fn simulated_walker_heading_at_walking_speed() {
    let dir = tempfile::tempdir().unwrap();
    // Issue 13: smoothed < 5°; seeds 1–3 in docs/vehicles.md.
    let (r, t0) = check(dir.path(), "walker", 5.0, 5.0);
    // It stands for 10 s at the start, 10 s at a crossing and at the end: rests found from
    // the IMU (the GNSS speed, σ 0.4 m/s, is mostly noise then).
    let rest = r["rest_periods_s"].as_array().unwrap();
    let first = f64s(&rest[0]);
    assert!(
        first[0] - t0 < 2.0 && first[1] - t0 > 8.0,
        "{rest:?} from {t0}"
    );
    assert_eq!(rest.len(), 3, "{rest:?}");
}
