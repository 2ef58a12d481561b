//! Strapdown IMU logs through `process` (issue 6): the software DG on the real drive with no
//! configuration meets the issue's targets against the GNSS course (forward, smoothed, inside
//! three 20 s GNSS outages; velocity-only runs and is reported too), and on the simulated drive
//! both encodings give the same result.

mod common;
use common::*;

use dgkf_reader::{McapSource, Sample, SampleStream, StreamOptions};
use std::collections::BTreeMap;
use std::path::Path;

/// Heading on `topic` of `out` vs the GNSS course over ground of `input` on straight fast
/// epochs (speed > 5 m/s, course rate < 2°/s over ±1 record) — the metric of
/// `../shared/tools/heading_vs_course.py`, taken at the epochs (the GNSS velocity records).
/// `windows_s`: only epochs inside these `(start, duration)` windows, s from the first GNSS
/// record (the tool's `WINDOWS`). Returns (RMS deg, epochs compared).
fn heading_vs_course(
    input: &Path,
    out: &Path,
    topic: &str,
    windows_s: &[(f64, f64)],
) -> (f64, usize) {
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
        let rel_s = (gnss[k].0 - gnss[0].0) as f64 * 1e-9;
        let inside =
            windows_s.is_empty() || windows_s.iter().any(|&(a, d)| rel_s >= a && rel_s < a + d);
        if let (true, true, true, Some(h)) = (
            gnss[k].2 > 5.0,
            straight,
            inside,
            interpolate(&heading, gnss[k].0),
        ) {
            sum_sq += wrap(h - gnss[k].1).powi(2);
            n += 1;
        }
    }
    ((sum_sq / n.max(1) as f64).sqrt(), n)
}

/// The output heading at `t` (ns), linear between the neighbouring messages across the
/// 0/360 wrap (as the tool's unwrap and interp); None outside the output's span.
fn interpolate(heading: &BTreeMap<i64, f64>, t: i64) -> Option<f64> {
    let (&t0, &h0) = heading.range(..=t).next_back()?;
    if t0 == t {
        return Some(h0);
    }
    let (&t1, &h1) = heading.range(t..).next()?;
    let d = (h1 - h0 + 540.0).rem_euclid(360.0) - 180.0;
    Some(h0 + d * (t - t0) as f64 / (t1 - t0) as f64)
}

/// `dgkf simulate` of an IMU scenario given as TOML text (written to `dir/NAME.toml`), seed
/// `seed`: the log's path.
fn simulate_toml(dir: &Path, name: &str, toml: &str, seed: u64) -> std::path::PathBuf {
    let sc = dir.join(format!("{name}.toml"));
    std::fs::write(&sc, toml).unwrap();
    let log = dir.join(format!("{name}.mcap"));
    let seed = seed.to_string();
    dgkf_ok(&[
        "simulate",
        "--scenario",
        sc.to_str().unwrap(),
        "--seed",
        &seed,
        "-o",
        log.to_str().unwrap(),
    ]);
    log
}

/// The three 20 s GNSS outages of the issue, s from the first GNSS record.
const OUTAGES: [(f64, f64); 3] = [(150.0, 20.0), (300.0, 20.0), (420.0, 20.0)];

#[test]
fn real_drive_meets_the_issue_targets_as_a_software_dg() {
    let dir = tempfile::tempdir().unwrap();
    let input = shared().join("data/drive_0708.mcap");
    let out = dir.path().join("drive.mcap");
    let r = process(&input, &out, &["--smooth"]);
    assert_eq!(r["model"], "ins");
    assert_eq!(r["state_names"].as_array().unwrap().len(), 12);
    let gnss = &r["gnss"];
    assert!(gnss["epochs"].as_u64().unwrap() > 1900, "{gnss}");
    // RTK positions (1 cm) are measurements at every epoch.
    assert!(gnss["position_updates"].as_u64().unwrap() > 1900, "{gnss}");
    let (fwd, n) = heading_vs_course(&input, &out, "/dgkf/forward/heading", &[]);
    let (smo, _) = heading_vs_course(&input, &out, "/dgkf/smoothed/heading", &[]);
    eprintln!("real drive, heading vs course on {n} straight fast epochs: forward {fwd:.3}°, smoothed {smo:.3}° RMS");
    // The independent tool counts the same epochs (the output starts at the alignment).
    assert_eq!(n, 822);
    // Issue 13's no-regression bounds (issue 6's targets were 0.75° and 0.6°; the public
    // Python filter: 0.73° forward).
    assert!(fwd <= 0.65, "forward {fwd}");
    assert!(smo <= 0.25, "smoothed {smo}");
    assert!(smo <= fwd);
    // Its positions are on time and its velocity lags them (issue 17): found from the log.
    let latency = &gnss["latency"];
    assert_eq!(latency["latency_s"], 0.0, "{latency}");
    assert_eq!(latency["velocity_lag_source"], "estimated", "{latency}");
    let lag = latency["velocity_lag_s"].as_f64().unwrap();
    assert!((0.08..0.16).contains(&lag), "{latency}");
    // The GNSS noise matched to the innovations (issue 17): the receiver's velocity sigma is
    // cautious (scale ~0.37) but grows in hard acceleration (~0.017 s per m/s²), its position
    // sigma ~0.6 of what it states; with them the NIS is near its dimension.
    let noise = &gnss["velocity_noise"];
    assert_eq!(noise["source"], "innovations", "{noise}");
    assert_eq!(noise["per_accel_source"], "innovations", "{noise}");
    let scale = noise["sigma_scale"].as_f64().unwrap();
    assert!((0.25..0.5).contains(&scale), "{noise}");
    let per_accel = noise["sigma_per_accel_s"].as_f64().unwrap();
    assert!((0.005..0.04).contains(&per_accel), "{noise}");
    let measured = noise["measured_mps"].as_f64().unwrap();
    assert!((0.015..0.025).contains(&measured), "{noise}");
    let position = &gnss["position_noise"];
    assert_eq!(position["source"], "innovations", "{position}");
    assert!(
        (0.4..0.8).contains(&position["sigma_scale"].as_f64().unwrap()),
        "{position}"
    );
    let ratio = nis_per_dimension(&out);
    eprintln!("real drive: NIS / dimension {ratio:.2}");
    assert!((0.7..=1.5).contains(&ratio), "NIS / dimension {ratio}");
    // With the receiver's stated noise, the velocity lag takes the mean NIS from 13.1 to 2.0.
    let stated = "[gnss]\nvelocity_sigma_scale = 1.0\nposition_sigma_scale = 1.0\n\
                  velocity_sigma_per_accel_s = 0.0\n";
    let nis_with = |name: &str, toml: String| {
        let config = dir.path().join(format!("{name}.toml"));
        std::fs::write(&config, toml).unwrap();
        let out = dir.path().join(format!("{name}.mcap"));
        let r = process(&input, &out, &["--config", config.to_str().unwrap()]);
        assert_eq!(r["gnss"]["velocity_noise"]["source"], "config");
        (r["gnss"]["nis_mean"].as_f64().unwrap(), r)
    };
    let (nis, _) = nis_with("stated", stated.to_string());
    let (nis_no_lag, no_lag) = nis_with("no_lag", format!("{stated}velocity_lag_s = 0.0\n"));
    assert_eq!(no_lag["gnss"]["latency"]["velocity_lag_source"], "config");
    assert!(nis < 3.0, "{nis}");
    assert!(nis_no_lag > 4.0 * nis, "{nis_no_lag} vs {nis}");

    // Three 20 s GNSS outages cut in: < 0.6° inside them (the public filter: 0.46°).
    let cut = dir.path().join("drive_outages.mcap");
    let mut args = vec!["--smooth"];
    for w in ["150:20", "300:20", "420:20"] {
        args.extend(["--gnss-outage", w]);
    }
    let r = process(&input, &cut, &args);
    assert!(
        r["gnss"]["dropped_in_outages"].as_u64().unwrap() >= 239,
        "{}",
        r["gnss"]
    );
    let (fwd_out, n_out) = heading_vs_course(&input, &cut, "/dgkf/forward/heading", &OUTAGES);
    let (smo_out, _) = heading_vs_course(&input, &cut, "/dgkf/smoothed/heading", &OUTAGES);
    eprintln!("real drive, inside the outages ({n_out} epochs): forward {fwd_out:.3}°, smoothed {smo_out:.3}° RMS");
    assert!(n_out > 100, "{n_out}");
    // No worse than before issue 13 (0.307° forward, 0.261° smoothed; issue 6: < 0.6°).
    assert!(smo_out <= 0.261, "smoothed in outages {smo_out}");
    assert!(fwd_out <= 0.307, "forward in outages {fwd_out}");
}

/// Three windows of the outage sweep (`scripts/outage_sweep.py`, docs/strapdown.md): the
/// forward and the smoothed heading's worst windows with more than one straight fast epoch
/// (178 s, 318 s) and a typical one (448 s), each a 20 s outage of its own; each inside the
/// issue's worst-window targets (forward < 0.8°, smoothed < 0.5°).
#[test]
fn outage_sweep_windows_meet_the_worst_window_targets() {
    let dir = tempfile::tempdir().unwrap();
    let input = shared().join("data/drive_0708.mcap");
    // 338 s has one straight fast epoch, 12 s into the outage at the start of a turn: the
    // heading there must be the filter's, not interpolated between sparse coast epochs.
    for (start, min_epochs) in [(178.0, 10), (318.0, 10), (338.0, 1), (448.0, 10)] {
        let out = dir.path().join(format!("sweep-{start}.mcap"));
        let window = format!("{start}:20");
        process(
            &input,
            &out,
            &["--smooth", "--no-passthrough", "--gnss-outage", &window],
        );
        let w = [(start, 20.0)];
        let (fwd, n) = heading_vs_course(&input, &out, "/dgkf/forward/heading", &w);
        let (smo, _) = heading_vs_course(&input, &out, "/dgkf/smoothed/heading", &w);
        eprintln!("outage at {start} s ({n} epochs): forward {fwd:.3}°, smoothed {smo:.3}° RMS");
        assert!(n >= min_epochs, "{n} epochs at {start} s");
        assert!(fwd < 0.8, "forward {fwd} at {start} s");
        assert!(smo < 0.5, "smoothed {smo} at {start} s");
        // Through the outage the heading track keeps the GNSS records' 4 Hz after its first
        // second (dgkf_core::epoch::CoastClock).
        // The outage: the widest gap between innovations (measured epochs).
        let (ch, _) = read_mcap(&out);
        let measured: Vec<i64> = ch["/dgkf/innovation"]
            .messages
            .iter()
            .map(|(_, m)| time_ns(m))
            .collect();
        let (a, b) = measured
            .windows(2)
            .map(|w| (w[0], w[1]))
            .max_by_key(|(a, b)| b - a)
            .unwrap();
        assert!(
            (b - a - 20_000_000_000).abs() < 500_000_000,
            "outage {a}..{b}"
        );
        let inside: Vec<i64> = headings(&out, "/dgkf/forward/heading")
            .into_iter()
            .map(|(t, _)| t)
            .filter(|&t| t >= a + 1_000_000_000 && t < b)
            .collect();
        let widest = inside.windows(2).map(|w| w[1] - w[0]).max().unwrap();
        assert!(
            inside.len() >= 75 && widest < 300_000_000,
            "{} coast epochs, {widest} ns apart at most, at {start} s",
            inside.len()
        );
    }
}

#[test]
fn real_drive_velocity_only_still_works() {
    // The seed's scheme: GNSS velocity only (`[gnss] use_positions = false`).
    let dir = tempfile::tempdir().unwrap();
    let input = shared().join("data/drive_0708.mcap");
    let config = dir.path().join("velocity_only.toml");
    std::fs::write(&config, "[gnss]\nuse_positions = false\n").unwrap();
    let out = dir.path().join("drive.mcap");
    let r = process(
        &input,
        &out,
        &["--smooth", "--config", config.to_str().unwrap()],
    );
    assert_eq!(r["gnss"]["position_updates"], 0, "{}", r["gnss"]);
    let (fwd, n) = heading_vs_course(&input, &out, "/dgkf/forward/heading", &[]);
    let (smo, _) = heading_vs_course(&input, &out, "/dgkf/smoothed/heading", &[]);
    eprintln!("real drive, velocity only: forward {fwd:.3}°, smoothed {smo:.3}° RMS ({n} epochs)");
    assert_eq!(n, 822);
    // Within about a degree, smoothing better than forward; positions make both better.
    assert!(
        fwd < 1.1 && smo < 0.7 && smo < fwd,
        "forward {fwd}, smoothed {smo}"
    );
}

/// Heading messages of `topic` in `out`: (time ns, heading deg).
fn headings(out: &Path, topic: &str) -> Vec<(i64, f64)> {
    let (ch, _) = read_mcap(out);
    ch[topic]
        .messages
        .iter()
        .map(|(_, m)| (time_ns(m), m["heading_deg"].as_f64().unwrap()))
        .collect()
}

/// `[mounting]` overrides `/tf_static`: the tf's own rotation as roll/pitch/yaw gives the same
/// headings; 1° more yaw turns the vehicle's heading by 1° once the filter has learnt the IMU's
/// heading from the accelerations (the GNSS fixes the IMU's heading; the mounting carries it
/// to the vehicle) — unless the GNSS course aids the heading, which takes most of it out. A
/// common time offset on both sensors only moves the output in time.
#[test]
fn mounting_config_and_time_offsets_act_as_documented() {
    let dir = tempfile::tempdir().unwrap();
    let input = shared().join("data/drive_0708.mcap");
    // The course aid (on by default on a car) would hold the heading to the course whatever
    // the mounting says: here it is off, and checked at the end.
    const NO_AID: &str = "[imu]\ncourse_aid = \"never\"\n";
    let base = dir.path().join("tf.mcap");
    let no_aid = dir.path().join("no-aid.toml");
    std::fs::write(&no_aid, NO_AID).unwrap();
    process(&input, &base, &["--config", no_aid.to_str().unwrap()]);
    // The tf's rotation, read as the tool reads it.
    let mut s = SampleStream::new(McapSource::open(&input).unwrap(), StreamOptions::default());
    while s.frames().transforms.is_empty() {
        s.next().unwrap().unwrap();
    }
    let [x, y, z, w] = s.frames().transforms[0].rotation;
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
    let (roll, pitch, yaw) = q.euler_angles();
    let run = |name: &str, toml: String| {
        let config = dir.path().join(format!("{name}.toml"));
        std::fs::write(&config, toml).unwrap();
        let out = dir.path().join(format!("{name}.mcap"));
        process(&input, &out, &["--config", config.to_str().unwrap()]);
        headings(&out, "/dgkf/forward/heading")
    };
    let mounting = |yaw_extra_deg: f64| {
        format!(
            "{NO_AID}[mounting]\nroll_deg = {}\npitch_deg = {}\nyaw_deg = {}\n",
            roll.to_degrees(),
            pitch.to_degrees(),
            yaw.to_degrees() + yaw_extra_deg
        )
    };
    let wrap = |d: f64| (d + 540.0).rem_euclid(360.0) - 180.0;
    let reference = headings(&base, "/dgkf/forward/heading");
    let same = run("same", mounting(0.0));
    assert_eq!(same.len(), reference.len());
    let worst = same
        .iter()
        .zip(&reference)
        .map(|(a, b)| {
            assert_eq!(a.0, b.0);
            wrap(a.1 - b.1).abs()
        })
        .fold(0.0, f64::max);
    assert!(worst < 1e-6, "{worst}°");
    // The mean heading difference at the epochs two runs share, from the 200th (each run
    // finds its heading at its own time).
    let mean_after_200 = |a: &[(i64, f64)], b: &[(i64, f64)]| {
        let b: BTreeMap<i64, f64> = b.iter().copied().collect();
        let d: Vec<f64> = a
            .iter()
            .skip(200)
            .filter_map(|(t, h)| b.get(t).map(|hb| wrap(h - hb)))
            .collect();
        assert!(d.len() > 1500, "{} common epochs", d.len());
        d.iter().sum::<f64>() / d.len() as f64
    };
    // The course alignment starts both at the course; after it the offset is the mounting's.
    let turned = run("turned", mounting(1.0));
    let mean = mean_after_200(&turned, &reference);
    assert!((mean - 1.0).abs() < 0.1, "{mean}");
    // 10 ms on both clocks: the same headings, 10 ms later.
    let shifted = run(
        "shifted",
        format!("{NO_AID}time_offset_s = 0.01\n[gnss]\ntime_offset_s = 0.01\n"),
    );
    assert_eq!(shifted.len(), reference.len());
    for (a, b) in shifted.iter().zip(&reference) {
        assert_eq!(a.0 - b.0, 10_000_000);
        assert!(wrap(a.1 - b.1).abs() < 1e-6, "{} vs {}", a.1, b.1);
    }
    // With the course aid (the default), the car's heading follows its course: a mounting yaw
    // 1° off is mostly taken out.
    let aided = |name: &str, extra: f64| {
        let toml = mounting(extra).replace(NO_AID, "");
        run(name, toml)
    };
    let (aided_reference, aided_turned) = (aided("aided", 0.0), aided("aided-turned", 1.0));
    let mean = mean_after_200(&aided_turned, &aided_reference);
    eprintln!("mounting yaw +1°, course aid on: heading moved by {mean:.3}°");
    assert!(mean.abs() < 0.3, "{mean}");
}

/// The mean NIS over the mean dimension of `/dgkf/innovation` (the innovation's non-zero
/// entries: a masked component is 0), as scripts/consistency.py computes it.
fn nis_per_dimension(out: &Path) -> f64 {
    let (ch, _) = read_mcap(out);
    let updates = &ch["/dgkf/innovation"].messages;
    let nis: f64 = updates
        .iter()
        .map(|(_, m)| m["nis"].as_f64().unwrap())
        .sum();
    let dim: usize = updates
        .iter()
        .map(|(_, m)| {
            let v = m["innovation"].as_array().unwrap();
            v.iter().filter(|x| x.as_f64() != Some(0.0)).count()
        })
        .sum();
    nis / dim as f64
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
    // The report's own p95 (a bounded histogram: at most 1 % high; truth interpolated at the
    // epoch rather than the record before it) agrees with the exact one.
    let report_p95 = reports[0]["truth"]["smoothed"]["p95_arcmin"]
        .as_f64()
        .unwrap();
    assert!(
        report_p95 >= 0.98 * p95s[0] && report_p95 <= 1.02 * p95s[0],
        "{report_p95} vs {}",
        p95s[0]
    );
    let metric =
        |r: &serde_json::Value, track: &str| r["truth"][track]["rms_arcmin"].as_f64().unwrap();
    for track in ["forward", "smoothed"] {
        let p95 = |r: &serde_json::Value| r["truth"][track]["p95_arcmin"].as_f64().unwrap();
        assert_eq!(p95(&reports[0]), p95(&reports[1]), "{track} p95");
        let (a, b) = (metric(&reports[0], track), metric(&reports[1], track));
        eprintln!(
            "simulated drive, {track} heading vs truth: {a:.3}′ (JSON) / {b:.3}′ (ROS 2) RMS"
        );
        assert!((a - b).abs() < 1e-3, "{track}: {a} vs {b}");
    }
    // Smoothing uses the whole drive: better than the forward pass, and within 20′ (7.8′ on
    // seed 3; 2–8′ on seeds 1–5).
    let (f, s) = (
        metric(&reports[0], "forward"),
        metric(&reports[0], "smoothed"),
    );
    assert!(s < f && s < 20.0, "forward {f}′, smoothed {s}′");
}

/// Vehicle acceleration is not read as tilt: with a perfect IMU on the simulated drive (hard
/// braking and accelerating at 1.2–1.5 m/s², which as tilt would be 7–9°, turns at 10°/s) the
/// tilt corrections the filter feeds back stay a fraction of a degree and the heading follows
/// the truth (what is left is the course's noise at the alignment).
#[test]
fn acceleration_is_not_read_as_tilt() {
    let dir = tempfile::tempdir().unwrap();
    let log = simulate_toml(
        dir.path(),
        "perfect",
        "encoding = \"json\"\ngyro_bias_deg_h = [0.0, 0.0, 0.0]\n\
         gyro_noise_deg_s = [0.0, 0.0, 0.0]\ngyro_vibration_deg_s = [0.0, 0.0, 0.0]\n\
         accel_bias_mps2 = [0.0, 0.0, 0.0]\naccel_noise_mps2 = 0.0\n",
        1,
    );
    let out = dir.path().join("perfect.out.mcap");
    let r = process(&log, &out, &["--smooth"]);
    let (ch, _) = read_mcap(&out);
    // Closed loop: each epoch's state is the correction fed back; their running sum is the
    // total tilt the filter put into the platform.
    let (mut beta, mut alpha, mut worst) = (0.0f64, 0.0f64, 0.0f64);
    for (_, m) in &ch["/dgkf/forward/state"].messages {
        let x = m["x"].as_array().unwrap();
        beta += x[0].as_f64().unwrap();
        alpha += x[3].as_f64().unwrap();
        worst = worst.max(beta.abs().max(alpha.abs()));
    }
    let worst_deg = worst.to_degrees();
    let fwd = r["truth"]["forward"]["rms_arcmin"].as_f64().unwrap();
    eprintln!(
        "perfect IMU: largest total tilt correction {worst_deg:.3}°, forward heading {fwd:.2}′ RMS"
    );
    assert!(worst_deg < 0.5, "{worst_deg}°");
    assert!(fwd < 10.0, "{fwd}′");
}

/// RMS of the forward heading's error after the log's first minute, arcmin: the yaw bank's
/// acquisition (a few tens of arcmin, inside its sigma) decides the first seconds after it and
/// would dominate an RMS over the whole log.
fn forward_after_60_s_arcmin(out: &Path) -> f64 {
    let (ch, _) = read_mcap(out);
    let t0 = time_ns(&ch["/truth"].messages[0].1);
    rms(truth_errors(&ch, "/dgkf/forward/heading")
        .into_iter()
        .filter(|e| e.0 - t0 > 60_000_000_000)
        .map(|e| e.1 * 60.0))
}

/// GNSS velocity outliers (+5 m/s on every 37th record) are rejected by the software DG's
/// check against the mechanisation: the forward heading stays near the clean log's, and without
/// the check (`outlier_velocity_mps = 0`) it is clearly worse.
#[test]
fn gnss_outliers_on_an_imu_log_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, every: usize, limit: f64| {
        let log = simulate_toml(
            dir.path(),
            name,
            &format!("encoding = \"json\"\ngnss_outlier_every = {every}\n"),
            3,
        );
        let config = dir.path().join(format!("{name}.cfg.toml"));
        std::fs::write(&config, format!("[imu]\noutlier_velocity_mps = {limit}\n")).unwrap();
        let out = dir.path().join(format!("{name}.out.mcap"));
        let report = process(&log, &out, &["--config", config.to_str().unwrap()]);
        (report, forward_after_60_s_arcmin(&out))
    };
    let fwd = |r: &(serde_json::Value, f64)| r.1;
    let clean = run("clean", 0, 2.0);
    assert_eq!(clean.0["gnss"]["outliers_rejected"], 0);
    let checked = run("checked", 37, 2.0);
    let unchecked = run("unchecked", 37, 0.0);
    let rejected = checked.0["gnss"]["outliers_rejected"].as_u64().unwrap();
    eprintln!(
        "outliers: {rejected} rejected; forward {:.2}′ clean, {:.2}′ checked, {:.2}′ unchecked",
        fwd(&clean),
        fwd(&checked),
        fwd(&unchecked)
    );
    // 31 outliers in the log, one or two of them before the first GNSS record was measured.
    assert!((25..=31).contains(&rejected), "{rejected}");
    assert_eq!(unchecked.0["gnss"]["outliers_rejected"], 0);
    assert!(fwd(&checked) < 1.2 * fwd(&clean));
    assert!(fwd(&unchecked) > 1.5 * fwd(&checked));
}

/// An antenna 1.5 m ahead, 0.5 m left of and 1.2 m above the IMU: its velocity in turns and
/// its position differ from the IMU's; `[gnss] antenna_lever_arm_m` takes that out and the
/// heading is as good as with the antenna on the IMU.
#[test]
fn the_antenna_lever_arm_is_compensated_when_configured() {
    let dir = tempfile::tempdir().unwrap();
    let arm = "[1.5, 0.5, 1.2]";
    let log = simulate_toml(
        dir.path(),
        "arm",
        &format!("encoding = \"json\"\ngnss_lever_arm_m = {arm}\n"),
        3,
    );
    let run = |name: &str, arm: &str| {
        let config = dir.path().join(format!("{name}.toml"));
        // The IMU noise fixed at the simulated IMU's white noise: measured from the log it
        // also counts the simulator's pure 23 Hz vibration (docs/vehicles.md), which hides the
        // lever arm's effect behind a wider sigma.
        std::fs::write(
            &config,
            format!(
                "[imu]\ngyro_noise_deg_rt_h = [1.2, 1.2, 1.2]\naccel_noise_mps_rt_h = 1.2\n\
                 [gnss]\nantenna_lever_arm_m = {arm}\n"
            ),
        )
        .unwrap();
        let out = dir.path().join(format!("{name}.out.mcap"));
        let r = process(
            &log,
            &out,
            &["--smooth", "--config", config.to_str().unwrap()],
        );
        (
            forward_after_60_s_arcmin(&out),
            r["truth"]["smoothed"]["rms_arcmin"].as_f64().unwrap(),
        )
    };
    let ignored = run("ignored", "[0.0, 0.0, 0.0]");
    let compensated = run("compensated", arm);
    eprintln!("lever arm 1.5/0.5/1.2 m: forward after 60 s/smoothed {ignored:.2?}′ ignored, {compensated:.2?}′ compensated");
    // The simulated drive without a lever arm (seed 3): 2.0′ forward after 60 s, 1.35′
    // smoothed (when written); compensated 2.1′ and 1.40′, ignored 4.5′ and 3.2′.
    assert!(
        compensated.0 < 2.5 && compensated.1 < 1.8,
        "{compensated:?}"
    );
    assert!(
        ignored.0 > 1.5 * compensated.0 && ignored.1 > 2.0 * compensated.1,
        "{ignored:?}"
    );
}

/// A bag that records each NavSatFix after the velocity of the same stamp gives the same
/// result: the fix is attached to the queued velocity when it comes.
#[test]
fn fixes_recorded_after_their_velocities_still_count() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("ros.mcap");
    dgkf_ok(&[
        "simulate",
        "--scenario",
        "imu-drive-ros",
        "--seed",
        "3",
        "-o",
        log.to_str().unwrap(),
    ]);
    // Rewrite with every /gnss/fix moved after the next /gnss/fix_velocity message.
    let swapped = dir.path().join("swapped.mcap");
    {
        let buf = std::fs::read(&log).unwrap();
        let f = std::io::BufWriter::new(std::fs::File::create(&swapped).unwrap());
        let mut w = mcap::Writer::new(f).unwrap();
        let mut ids = BTreeMap::new();
        let mut held: Option<(u16, u64, Vec<u8>)> = None;
        for m in mcap::MessageStream::new(&buf).unwrap() {
            let m = m.unwrap();
            let id = copied_channel(&mut w, &mut ids, &m.channel);
            if m.channel.topic == "/gnss/fix" {
                held = Some((id, m.log_time, m.data.to_vec()));
                continue;
            }
            put(&mut w, id, 0, m.log_time, &m.data);
            if m.channel.topic == "/gnss/fix_velocity" {
                if let Some((fid, t, data)) = held.take() {
                    put(&mut w, fid, 0, t, &data);
                }
            }
        }
        w.finish().unwrap();
    }
    let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
    let ra = process(&log, &a, &[]);
    let rb = process(&swapped, &b, &[]);
    assert!(
        ra["gnss"]["position_updates"].as_u64().unwrap() > 1000,
        "{}",
        ra["gnss"]
    );
    assert_eq!(
        ra["gnss"]["position_updates"],
        rb["gnss"]["position_updates"]
    );
    assert_eq!(
        headings(&a, "/dgkf/forward/heading"),
        headings(&b, "/dgkf/forward/heading")
    );
}

/// The software DG's own sigma is honest on the simulated drive (seeds 1–3): the forward and
/// smoothed heading errors against the truth stay inside ±3σ at every epoch (issue 17), and
/// the normalised squared error averages below 2 (the defaults are cautious, not
/// overconfident: 0.16–0.23).
#[test]
fn simulated_drive_errors_stay_inside_the_filters_sigma() {
    let dir = tempfile::tempdir().unwrap();
    for seed in ["1", "2", "3"] {
        let log = dir.path().join(format!("drive{seed}.mcap"));
        dgkf_ok(&[
            "simulate",
            "--scenario",
            "imu-drive",
            "--seed",
            seed,
            "-o",
            log.to_str().unwrap(),
        ]);
        let out = dir.path().join(format!("drive{seed}.out.mcap"));
        let r = process(&log, &out, &["--smooth"]);
        // The simulator's stated sigmas are its noise: the innovations' match finds them
        // (the velocity's ~10 % low), and no acceleration term.
        let (v, p) = (&r["gnss"]["velocity_noise"], &r["gnss"]["position_noise"]);
        eprintln!("seed {seed}: velocity {v}, position {p}");
        assert_eq!(v["source"], "innovations", "{v}");
        assert!(
            (0.8..1.1).contains(&v["sigma_scale"].as_f64().unwrap()),
            "{v}"
        );
        assert!(v["sigma_per_accel_s"].as_f64().unwrap() < 0.005, "{v}");
        assert!(
            (0.9..1.1).contains(&p["sigma_scale"].as_f64().unwrap()),
            "{p}"
        );
        let (ch, _) = read_mcap(&out);
        for topic in ["/dgkf/forward/heading", "/dgkf/smoothed/heading"] {
            let (mut inside, mut nees, mut n) = (0usize, 0.0, 0usize);
            for (_, e, sigma) in truth_errors(&ch, topic) {
                inside += usize::from(e.abs() <= 3.0 * sigma);
                nees += (e / sigma).powi(2);
                n += 1;
            }
            let (share, nees) = (inside as f64 / n as f64, nees / n as f64);
            eprintln!(
                "seed {seed} {topic}: {:.1} % inside 3σ, NEES {nees:.2} ({n} epochs)",
                100.0 * share
            );
            assert!(n > 1000, "{n}");
            assert!(
                inside == n && nees < 2.0,
                "seed {seed} {topic}: {share} {nees}"
            );
        }
    }
}

#[test]
fn an_imu_log_that_never_moves_is_one_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let log = simulate_toml(
        dir.path(),
        "still",
        "encoding = \"ros2\"\n[[legs]]\nduration_s = 30.0\n",
        1,
    );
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
        err.contains("still.mcap") && err.contains("never moved"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1);
    assert!(!out.exists());
}

/// The chi-square gate is on for IMU logs (issue 17), except in the first 10 s after the
/// heading is found, at rest, and for the update after two rejected in a row. On the real
/// drive a 5σ gate then rejects about 1 % of the updates (scripts/gate_rejections.py:
/// docs/strapdown.md lists them); the rejected ones are marked in /dgkf/innovation with the
/// threshold, never more than two in a row, and the heading is as good against the course.
#[test]
fn the_gate_is_on_for_imu_logs() {
    let dir = tempfile::tempdir().unwrap();
    let input = shared().join("data/drive_0708.mcap");
    let out = dir.path().join("drive.mcap");
    let r = process(&input, &out, &["--no-passthrough"]);
    let rejected = r["gnss"]["rejected"].as_u64().unwrap();
    assert!((1..=30).contains(&rejected), "{}", r["gnss"]);
    assert!(
        r["gnss"]["gate_nis"].as_f64().unwrap() > 28.0,
        "{}",
        r["gnss"]
    );
    let (ch, _) = read_mcap(&out);
    let updates = &ch["/dgkf/innovation"].messages;
    let first = time_ns(&updates[0].1);
    let speed: std::collections::BTreeMap<i64, f64> = ch["/dgkf/location"]
        .messages
        .iter()
        .map(|(_, m)| {
            let v = &m["velocity"];
            (
                time_ns(m),
                v["x"].as_f64().unwrap().hypot(v["y"].as_f64().unwrap()),
            )
        })
        .collect();
    let marked: Vec<i64> = updates
        .iter()
        .filter(|(_, m)| m["rejected"] == true)
        .inspect(|(_, m)| assert!(m["nis"].as_f64() > m["gate_nis"].as_f64(), "{m}"))
        .map(|(_, m)| time_ns(m))
        .collect();
    // The look-ahead gate used some of them late; the report counts the rest.
    let late = updates
        .iter()
        .filter(|(_, m)| m["reinstated"] == true)
        .inspect(|(_, m)| assert_eq!(m["rejected"], true, "{m}"))
        .count() as u64;
    assert!(late > 0, "{}", r["gnss"]);
    assert_eq!(r["gnss"]["reinstated"], late, "{}", r["gnss"]);
    assert_eq!(marked.len() as u64, rejected + late);
    // A run of rejections ends at two: the third is taken.
    let flags: Vec<bool> = updates.iter().map(|(_, m)| m["rejected"] == true).collect();
    assert!(
        flags.windows(3).all(|w| !w.iter().all(|&x| x)),
        "three rejected in a row"
    );
    for t in &marked {
        assert!(t - first >= 10_000_000_000, "rejected while settling: {t}");
        assert!(speed[t] > 0.5, "rejected at rest: {t}");
    }
    // `gate_nis` is the gate each update met: none while the filter settles.
    assert!(updates[0].1["gate_nis"].is_null(), "{}", updates[0].1);
    assert!(updates.iter().any(|(_, m)| m["gate_nis"].is_number()));
    let (fwd, n) = heading_vs_course(&input, &out, "/dgkf/forward/heading", &[]);
    assert_eq!(n, 822);
    assert!(fwd < 0.2, "forward {fwd}° RMS vs course with the gate on");
    // `[imu] gate = false` turns it off: nothing rejected.
    let config = dir.path().join("no-gate.toml");
    std::fs::write(&config, "[imu]\ngate = false\n").unwrap();
    let plain = dir.path().join("plain.mcap");
    let r = process(
        &input,
        &plain,
        &["--no-passthrough", "--config", config.to_str().unwrap()],
    );
    assert_eq!(r["gnss"]["rejected"], 0, "{}", r["gnss"]);
    assert!(r["gnss"]["gate_nis"].is_null(), "{}", r["gnss"]);
}

/// The real drive with no configuration rejects no record in error (issue 17), by the test
/// of `scripts/gate_rejections.py`: a group of rejected records (fewer than two updates the
/// gate passed between them) is judged by the next two updates the gate passed after it —
/// their NIS summed with the records rejected (the default run) and with them used (a second
/// run with the gate off and the default run's matched GNSS noise fixed); within 10 % of each
/// other they cannot tell. No record the run keeps rejected may make those updates better
/// when used (rejected in error), none it used late worse. Without the look-ahead
/// (`[imu] gate_look_ahead = 0`) the same test finds records rejected in error.
#[test]
fn the_gate_rejects_no_record_in_error_on_the_drive() {
    const TIE: f64 = 0.1;
    let dir = tempfile::tempdir().unwrap();
    let input = shared().join("data/drive_0708.mcap");
    let innovations = |out: &Path| -> Vec<(i64, serde_json::Value)> {
        let (ch, _) = read_mcap(out);
        ch["/dgkf/innovation"]
            .messages
            .iter()
            .map(|(_, m)| (time_ns(m), m.clone()))
            .collect()
    };
    let run = |name: &str, config: &str| {
        let path = dir.path().join(format!("{name}.toml"));
        std::fs::write(&path, config).unwrap();
        let out = dir.path().join(format!("{name}.mcap"));
        let r = process(
            &input,
            &out,
            &["--no-passthrough", "--config", path.to_str().unwrap()],
        );
        (r, innovations(&out))
    };
    #[derive(Default)]
    struct Judged {
        kept_outliers: usize,
        kept_in_error: usize,
        late_right: usize,
        late_in_error: usize,
        cannot_tell: usize,
    }
    let judge = |look_ahead: usize| -> Judged {
        let (r, inn) = run(
            &format!("default-{look_ahead}"),
            &format!("[imu]\ngate_look_ahead = {look_ahead}\n"),
        );
        let g = &r["gnss"];
        let (_, used) = run(
            &format!("used-{look_ahead}"),
            &format!(
                "[gnss]\nvelocity_sigma_scale = {}\nvelocity_sigma_per_accel_s = {}\n\
                 position_sigma_scale = {}\n[imu]\ngate = false\n",
                g["velocity_noise"]["sigma_scale"],
                g["velocity_noise"]["sigma_per_accel_s"],
                g["position_noise"]["sigma_scale"]
            ),
        );
        let used: BTreeMap<i64, f64> = used
            .iter()
            .map(|(t, m)| (*t, m["nis"].as_f64().unwrap()))
            .collect();
        let flag = |n: usize, key: &str| inn[n].1[key] == true;
        // A judge: an update the gate passed (not one taken with no gate).
        let judge = |n: usize| !flag(n, "rejected") && inn[n].1["gate_nis"].is_number();
        let rejected: Vec<usize> = (0..inn.len()).filter(|&n| flag(n, "rejected")).collect();
        assert!(!rejected.is_empty());
        let mut groups: Vec<Vec<usize>> = vec![];
        for n in rejected {
            match groups.last_mut() {
                Some(g) if (g[g.len() - 1] + 1..n).filter(|&k| judge(k)).count() < 2 => g.push(n),
                _ => groups.push(vec![n]),
            }
        }
        let mut j = Judged::default();
        for g in &groups {
            let after: Vec<usize> = (g[g.len() - 1] + 1..inn.len())
                .filter(|&n| judge(n))
                .take(2)
                .collect();
            assert_eq!(after.len(), 2, "the drive goes on after its rejections");
            let nis_rejected: f64 = after
                .iter()
                .map(|&n| inn[n].1["nis"].as_f64().unwrap())
                .sum();
            let nis_used: f64 = after
                .iter()
                .map(|&n| {
                    let t = inn[n].0;
                    *used
                        .get(&t)
                        .unwrap_or_else(|| panic!("no update at {t} ns with the gate off"))
                })
                .sum();
            let late = flag(g[0], "reinstated");
            assert!(
                g.iter().all(|&n| flag(n, "reinstated") == late),
                "a group is judged whole"
            );
            let count = if (nis_used - nis_rejected).abs() <= TIE * nis_used.min(nis_rejected) {
                &mut j.cannot_tell
            } else {
                match (late, nis_used > nis_rejected) {
                    (false, true) => &mut j.kept_outliers,
                    (false, false) => &mut j.kept_in_error,
                    (true, false) => &mut j.late_right,
                    (true, true) => &mut j.late_in_error,
                }
            };
            *count += g.len();
        }
        j
    };
    let j = judge(2);
    assert!(j.kept_outliers > 0, "the drive has outliers to reject");
    assert_eq!(j.kept_in_error, 0, "records rejected in error");
    assert!(j.late_right > 0);
    assert_eq!(j.late_in_error, 0, "outliers used late");
    assert!(
        j.cannot_tell < j.kept_outliers + j.late_right,
        "the test decides most"
    );
    let without = judge(0);
    assert_eq!(without.late_right + without.late_in_error, 0);
    assert!(
        without.kept_in_error > 0,
        "without the look-ahead the gate rejects good records"
    );
}

/// A receiver error lasting several records (the simulated drive's GNSS north velocity 1 m/s
/// off for 3 s, four times) is not vouched for by its own records: the look-ahead judges a
/// rejection only by updates the gate passed, not by the ones the run rule takes after two
/// rejected in a row, so it uses only a quarter of them late (those the gate's passed records
/// vouch for once the filter has taken some of the error) and leaves the heading no worse than
/// a final rejection does (judged by the run rule's too, it used all 40 late and the forward
/// heading's RMS error against the truth grew from 10.7′ to 18.3′).
#[test]
fn a_lasting_receiver_error_does_not_vouch_for_itself() {
    let dir = tempfile::tempdir().unwrap();
    let clean = dir.path().join("clean.mcap");
    simulate_to(&clean, "imu-drive", 1);
    let biased = dir.path().join("biased.mcap");
    {
        let buf = std::fs::read(&clean).unwrap();
        let mut w = mcap::Writer::new(std::io::BufWriter::new(
            std::fs::File::create(&biased).unwrap(),
        ))
        .unwrap();
        let mut ids = BTreeMap::new();
        let mut first = None;
        for m in mcap::MessageStream::new(&buf).unwrap() {
            let m = m.unwrap();
            let t_s = (m.log_time - *first.get_or_insert(m.log_time)) as f64 * 1e-9;
            let mut data = m.data.to_vec();
            if m.channel.topic == "/gnss"
                && [60.0, 120.0, 180.0, 240.0]
                    .iter()
                    .any(|s| (*s..s + 3.0).contains(&t_s))
            {
                let mut j: serde_json::Value = serde_json::from_slice(&data).unwrap();
                j["velocity_north_mps"] = (j["velocity_north_mps"].as_f64().unwrap() + 1.0).into();
                data = serde_json::to_vec(&j).unwrap();
            }
            let id = copied_channel(&mut w, &mut ids, &m.channel);
            put(&mut w, id, m.sequence, m.log_time, &data);
        }
        w.finish().unwrap();
    }
    let run = |look_ahead: usize| {
        let config = dir.path().join(format!("la{look_ahead}.toml"));
        std::fs::write(&config, format!("[imu]\ngate_look_ahead = {look_ahead}\n")).unwrap();
        let out = dir.path().join(format!("out{look_ahead}.mcap"));
        process(
            &biased,
            &out,
            &["--no-passthrough", "--config", config.to_str().unwrap()],
        )
    };
    let (with, without) = (run(2), run(0));
    let rms = |r: &serde_json::Value| r["truth"]["forward"]["rms_arcmin"].as_f64().unwrap();
    assert!(
        without["gnss"]["rejected"].as_u64().unwrap() >= 20,
        "{}",
        without["gnss"]
    );
    let late = with["gnss"]["reinstated"].as_u64().unwrap_or(0);
    assert!(
        late * 3 < without["gnss"]["rejected"].as_u64().unwrap(),
        "{late} of the biased records used late"
    );
    assert!(
        rms(&with) <= rms(&without) * 1.02,
        "forward {:.2}′ with the look-ahead, {:.2}′ without",
        rms(&with),
        rms(&without)
    );
}
