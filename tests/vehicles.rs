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
    assert_eq!(r["alignment"]["levelled_in_motion"], true);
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

/// A short manoeuvre, then 150 s of hover (`data/scenarios/multirotor-hover.toml`): the heading
/// found in the manoeuvre is unobservable in the hover and drifts with the gyro bias errors;
/// its sigma must say so. Before the azimuth's coupling into the velocities took only the true
/// horizontal specific force (`Ins::interval_system_matrix`), the noise and the tilt errors
/// made the hover look observed: seed 2 had 5 % of its smoothed epochs inside ±3σ, seed 3 39 %.
#[test]
fn a_heading_that_drifts_in_a_hover_says_so_through_its_sigma() {
    let dir = tempfile::tempdir().unwrap();
    let scenario =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("data/scenarios/multirotor-hover.toml");
    for seed in ["1", "2", "3"] {
        let log = dir.path().join(format!("hover.{seed}.mcap"));
        dgkf_ok(&[
            "simulate",
            "--scenario",
            scenario.to_str().unwrap(),
            "--seed",
            seed,
            "-o",
            log.to_str().unwrap(),
        ]);
        let out = dir.path().join(format!("hover.{seed}.out.mcap"));
        let report = process(&log, &out, &["--smooth"]);
        assert_eq!(report["alignment"]["method"], "yaw-bank", "{report}");
        let (ch, _) = read_mcap(&out);
        for topic in ["/dgkf/smoothed/heading", "/dgkf/forward/heading"] {
            let errors = truth_errors(&ch, topic);
            let inside = errors.iter().filter(|e| e.1.abs() <= 3.0 * e.2).count();
            let share = inside as f64 / errors.len() as f64;
            let last = errors.last().unwrap();
            eprintln!(
                "hover seed {seed} {topic}: {:.1} % inside ±3σ, last error {:.1}° σ {:.1}°",
                100.0 * share,
                last.1,
                last.2
            );
            assert!(errors.len() > 700, "{} epochs", errors.len());
            assert!(share >= 0.95, "seed {seed} {topic}: {share} inside ±3σ");
            // After 150 s without a heading measurement the sigma is no longer a few degrees.
            assert!(
                last.2 > 10.0,
                "seed {seed} {topic}: final sigma {}°",
                last.2
            );
        }
    }
}

/// The GNSS latency is found from the log: the fixed-wing's GNSS stamps made 0.15 s late
/// (`[gnss] time_offset_s`) are found 0.15 s late, and the heading is as without the delay;
/// `[gnss] latency_s` fixes it and the report says so.
#[test]
fn gnss_latency_is_estimated_from_the_log_and_fixed_by_config() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("fw.mcap");
    dgkf_ok(&[
        "simulate",
        "--scenario",
        "fixed-wing",
        "-o",
        log.to_str().unwrap(),
    ]);
    let run = |name: &str, toml: &str| {
        let config = dir.path().join(format!("{name}.toml"));
        std::fs::write(&config, toml).unwrap();
        let out = dir.path().join(format!("{name}.out.mcap"));
        process(
            &log,
            &out,
            &["--smooth", "--config", config.to_str().unwrap()],
        )
    };
    let smoothed = |r: &serde_json::Value| r["truth"]["smoothed"]["rms_arcmin"].as_f64().unwrap();
    let clean = run("clean", "");
    assert_eq!(clean["gnss"]["latency"]["source"], "estimated");
    assert!(
        clean["gnss"]["latency"]["latency_s"].as_f64().unwrap() < 0.02,
        "{}",
        clean["gnss"]
    );
    let late = run("late", "[gnss]\ntime_offset_s = 0.15\n");
    let latency = &late["gnss"]["latency"];
    eprintln!(
        "GNSS 0.15 s late: latency {latency}, smoothed {:.2}′ (on time {:.2}′)",
        smoothed(&late),
        smoothed(&clean)
    );
    let found = latency["latency_s"].as_f64().unwrap();
    assert!((found - 0.15).abs() < 0.02, "{latency}");
    // The curve: one mean NIS per probed latency, lowest near the delay.
    let curve = latency["nis_by_latency"].as_array().unwrap();
    assert_eq!(curve.len(), 11);
    let best = curve
        .iter()
        .min_by(|a, b| a[1].as_f64().unwrap().total_cmp(&b[1].as_f64().unwrap()))
        .unwrap();
    assert!((best[0].as_f64().unwrap() - 0.15).abs() < 0.06, "{curve:?}");
    assert!(smoothed(&late) < 1.1 * smoothed(&clean) + 1.0);
    let fixed = run("fixed", "[gnss]\ntime_offset_s = 0.15\nlatency_s = 0.15\n");
    assert_eq!(fixed["gnss"]["latency"]["source"], "config");
    assert_eq!(fixed["gnss"]["latency"]["latency_s"], 0.15);
    assert!(fixed["gnss"]["latency"].get("nis_by_latency").is_none());
}

/// A slow IMU still levels at rest: the simulated drive's IMU at 5 Hz (its 19 s stop at the
/// start is 95 samples) — the rest is a duration, not a sample count.
#[test]
fn a_5_hz_imu_levels_at_rest() {
    let dir = tempfile::tempdir().unwrap();
    let sc = dir.path().join("slow.toml");
    let drive = std::fs::read_to_string(root().join("data/scenarios/imu-drive.toml")).unwrap();
    std::fs::write(
        &sc,
        drive.replace("imu_rate_hz = 100.0", "imu_rate_hz = 5.0"),
    )
    .unwrap();
    let log = dir.path().join("slow.mcap");
    dgkf_ok(&[
        "simulate",
        "--scenario",
        sc.to_str().unwrap(),
        "-o",
        log.to_str().unwrap(),
    ]);
    let out = dir.path().join("slow.out.mcap");
    let r = process(&log, &out, &[]);
    assert_eq!(
        r["alignment"]["levelled_in_motion"], false,
        "{}",
        r["alignment"]
    );
    let rest = f64s(&r["rest_periods_s"][0]);
    let t0 = time_ns(&read_mcap(&out).0["/truth"].messages[0].1) as f64 * 1e-9;
    assert!(
        rest[0] - t0 < 2.0 && rest[1] - t0 > 15.0,
        "{rest:?} from {t0}"
    );
}
