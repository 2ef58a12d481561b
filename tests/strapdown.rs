//! Strapdown IMU logs through `process` (issue 6, in progress): the software DG runs end to end
//! on the real drive with no configuration, and on the simulated drive both encodings give the
//! same result.

mod common;
use common::*;

use dgkf_reader::{McapSource, Sample, SampleStream, StreamOptions};
use std::collections::BTreeMap;
use std::path::Path;

/// Heading on `topic` of `out` vs the GNSS course over ground of `input` on straight fast
/// epochs (speed > 5 m/s, course rate < 2°/s over ±1 record) — the metric of
/// `../shared/tools/heading_vs_course.py`, taken at the epochs (the GNSS velocity records).
/// Returns (RMS deg, epochs compared).
fn heading_vs_course(input: &Path, out: &Path, topic: &str) -> (f64, usize) {
    let mut s = SampleStream::new(McapSource::open(input).unwrap(), StreamOptions::default());
    let mut gnss = Vec::new();
    while let Some(x) = s.next_sample() {
        if let Sample::Gnss(g) = x.unwrap() {
            gnss.push((
                g.time_ns,
                g.velocity_east_mps.atan2(g.velocity_north_mps).to_degrees(),
                g.velocity_east_mps.hypot(g.velocity_north_mps),
            ));
        }
    }
    let (ch, _) = read_mcap(out);
    let heading: BTreeMap<i64, f64> = ch[topic]
        .messages
        .iter()
        .map(|(_, m)| (time_ns(m), m["heading_deg"].as_f64().unwrap()))
        .collect();
    let wrap = |d: f64| (d + 540.0).rem_euclid(360.0) - 180.0;
    let (mut sum_sq, mut n) = (0.0, 0);
    for k in 1..gnss.len() - 1 {
        let rate = |a: (i64, f64, f64), b: (i64, f64, f64)| {
            wrap(b.1 - a.1).abs() / ((b.0 - a.0) as f64 * 1e-9).max(1e-3)
        };
        let straight = rate(gnss[k - 1], gnss[k]).max(rate(gnss[k], gnss[k + 1])) < 2.0;
        if let (true, true, Some(h)) = (gnss[k].2 > 5.0, straight, heading.get(&gnss[k].0)) {
            sum_sq += wrap(h - gnss[k].1).powi(2);
            n += 1;
        }
    }
    ((sum_sq / n.max(1) as f64).sqrt(), n)
}

#[test]
fn real_drive_runs_end_to_end_as_a_software_dg() {
    let dir = tempfile::tempdir().unwrap();
    let input = shared().join("data/drive_0708.mcap");
    let out = dir.path().join("drive.mcap");
    let r = process(&input, &out, &["--smooth"]);
    assert_eq!(r["model"], "ins");
    assert_eq!(r["state_names"].as_array().unwrap().len(), 10);
    assert!(
        r["gnss"]["epochs"].as_u64().unwrap() > 1900,
        "{}",
        r["gnss"]
    );
    let (fwd, n) = heading_vs_course(&input, &out, "/dgkf/forward/heading");
    let (smo, _) = heading_vs_course(&input, &out, "/dgkf/smoothed/heading");
    eprintln!("real drive, heading vs course on {n} straight fast epochs: forward {fwd:.3}°, smoothed {smo:.3}° RMS");
    // The independent tool counts the same epochs.
    assert_eq!(n, 822);
    // Issue 6's targets: smoothed < 0.6° (met), forward < 0.75° (not yet: 1.00° today).
    assert!(smo < 0.6, "smoothed {smo}");
    assert!(fwd < 1.1, "forward {fwd}");
    assert!(smo < fwd);
}

/// The 95th percentile of |smoothed heading − true heading| over the epochs (the truth is
/// copied through into the output at the IMU rate; the record at or before each epoch), arcmin.
fn smoothed_p95_arcmin(out: &Path) -> f64 {
    let (ch, _) = read_mcap(out);
    let truth: BTreeMap<i64, f64> = ch["/truth"]
        .messages
        .iter()
        .map(|(_, m)| (time_ns(m), m["heading_deg"].as_f64().unwrap()))
        .collect();
    let mut errors: Vec<f64> = ch["/dgkf/smoothed/heading"]
        .messages
        .iter()
        .filter_map(|(_, m)| {
            let t = truth.range(..=time_ns(m)).next_back()?.1;
            let d = m["heading_deg"].as_f64().unwrap() - t;
            Some(((d + 540.0).rem_euclid(360.0) - 180.0).abs() * 60.0)
        })
        .collect();
    assert!(errors.len() > 1000, "{}", errors.len());
    errors.sort_by(f64::total_cmp);
    errors[errors.len() * 95 / 100]
}

#[test]
fn simulated_drive_gives_the_same_result_in_both_encodings() {
    let dir = tempfile::tempdir().unwrap();
    let mut reports = Vec::new();
    let mut p95s = Vec::new();
    for name in ["imu-drive", "imu-drive-ros"] {
        let log = dir.path().join(format!("{name}.mcap"));
        dgkf_ok(&[
            "simulate",
            "--scenario",
            name,
            "--seed",
            "3",
            "-o",
            log.to_str().unwrap(),
        ]);
        let out = dir.path().join(format!("{name}.out.mcap"));
        reports.push(process(&log, &out, &["--smooth"]));
        p95s.push(smoothed_p95_arcmin(&out));
    }
    eprintln!(
        "simulated drive, smoothed heading vs truth p95: {:.3}′ (JSON) / {:.3}′ (ROS 2)",
        p95s[0], p95s[1]
    );
    assert!((p95s[0] - p95s[1]).abs() < 1e-3);
    let metric =
        |r: &serde_json::Value, track: &str| r["truth"][track]["rms_arcmin"].as_f64().unwrap();
    for track in ["forward", "smoothed"] {
        let (a, b) = (metric(&reports[0], track), metric(&reports[1], track));
        eprintln!(
            "simulated drive, {track} heading vs truth: {a:.3}′ (JSON) / {b:.3}′ (ROS 2) RMS"
        );
        assert!((a - b).abs() < 1e-3, "{track}: {a} vs {b}");
    }
    // Smoothing uses the whole drive: better than the forward pass, and within a degree.
    let (f, s) = (
        metric(&reports[0], "forward"),
        metric(&reports[0], "smoothed"),
    );
    assert!(s < f && s < 60.0, "forward {f}′, smoothed {s}′");
}

#[test]
fn an_imu_log_that_never_moves_is_one_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let sc = dir.path().join("still.toml");
    std::fs::write(&sc, "encoding = \"ros2\"\n[[legs]]\nduration_s = 30.0\n").unwrap();
    let log = dir.path().join("still.mcap");
    dgkf_ok(&[
        "simulate",
        "--scenario",
        sc.to_str().unwrap(),
        "-o",
        log.to_str().unwrap(),
    ]);
    let out = dir.path().join("still.out.mcap");
    let o = dgkf(&[
        "process",
        log.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("still.mcap") && err.contains("never exceeded 5 m/s"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1);
    assert!(!out.exists());
}
