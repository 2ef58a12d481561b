//! Flight logs (issue 13): the real multirotor flight with no configuration — heading against
//! the autopilot's own (magnetometer-aided) yaw, the metric of
//! `../shared/tools/heading_vs_reference.py`, the acquisition time after take-off and the
//! report's alignment and rest periods.

mod common;
use common::*;

use std::path::Path;

/// The reference CSV: (log time s, yaw deg clockwise from north, GNSS speed m/s or NaN).
fn reference(path: &Path) -> Vec<(f64, f64, f64)> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (t, yaw, speed) = (col("time_s"), col("yaw_deg"), col("gps_speed_mps"));
    lines
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let yaw = f[yaw].parse().ok()?;
            let speed = f[speed].parse().unwrap_or(f64::NAN);
            Some((f[t].parse().unwrap(), yaw, speed))
        })
        .collect()
}

/// The reference at `t` s: yaw through cos/sin as the tool interpolates it, and the speed.
fn reference_at(r: &[(f64, f64, f64)], t: f64) -> Option<(f64, f64)> {
    let k = r.partition_point(|x| x.0 <= t);
    if k == 0 || k == r.len() {
        return None;
    }
    let (a, b) = (r[k - 1], r[k]);
    let u = (t - a.0) / (b.0 - a.0);
    let (sa, ca) = a.1.to_radians().sin_cos();
    let (sb, cb) = b.1.to_radians().sin_cos();
    let yaw = (sa + u * (sb - sa)).atan2(ca + u * (cb - ca)).to_degrees();
    Some((yaw, a.2 + u * (b.2 - a.2)))
}

/// RMS of `topic`'s `field` minus the reference, deg: (all epochs, epochs above 3 m/s).
fn heading_vs_reference(out: &Path, topic: &str, field: &str, r: &[(f64, f64, f64)]) -> (f64, f64) {
    let (ch, _) = read_mcap(out);
    let wrap = |d: f64| (d + 540.0).rem_euclid(360.0) - 180.0;
    let (mut all, mut fast) = (Vec::new(), Vec::new());
    for (_, m) in &ch[topic].messages {
        let t = time_ns(m) as f64 * 1e-9;
        if let Some((yaw, speed)) = reference_at(r, t) {
            let e = wrap(m[field].as_f64().unwrap() - yaw);
            all.push(e);
            if speed > 3.0 {
                fast.push(e);
            }
        }
    }
    let rms = |v: &[f64]| (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt();
    assert!(fast.len() > 300, "{}", fast.len());
    (rms(&all), rms(&fast))
}

#[test]
fn real_copter_flight_meets_the_issue_targets_with_no_configuration() {
    let dir = tempfile::tempdir().unwrap();
    let input = shared().join("data/flight_copter_1018.mcap");
    let out = dir.path().join("flight.mcap");
    let report = process(&input, &out, &["--smooth"]);
    let r = reference(&shared().join("data/flight_copter_1018.reference.csv"));
    let fwd = "/dgkf/forward/heading";
    let (fwd_all, fwd_fast) = heading_vs_reference(&out, fwd, "heading_deg", &r);
    let (smo_all, smo_fast) =
        heading_vs_reference(&out, "/dgkf/smoothed/heading", "heading_deg", &r);
    // The raw (software-DG) heading drifted by about 1°/s when a hover yawing in place was
    // taken as rest; now it stays with the reference too.
    let (raw_all, _) = heading_vs_reference(&out, fwd, "raw_heading_deg", &r);
    assert!(raw_all < 8.0, "raw heading {raw_all}");
    eprintln!(
        "flight vs the autopilot's yaw: forward {fwd_all:.2}° ({fwd_fast:.2}° above 3 m/s), \
         smoothed {smo_all:.2}° ({smo_fast:.2}° above 3 m/s) RMS"
    );
    assert!(smo_fast < 6.5, "smoothed above 3 m/s {smo_fast}");
    assert!(smo_all < 8.0, "smoothed once aligned {smo_all}");
    assert!(fwd_fast < 10.0, "forward above 3 m/s {fwd_fast}");

    // The copter stands on the ground for about 8 s: that is the first rest period, and the
    // heading is acquired by the yaw bank within 30 s of its end (the take-off).
    let a = &report["alignment"];
    assert_eq!(a["method"], "yaw-bank", "{a}");
    let rest = &report["rest_periods_s"][0];
    let start = r[0].0;
    let takeoff = rest[1].as_f64().unwrap();
    assert!(
        (6.0..10.0).contains(&(takeoff - start)),
        "rest ends {}",
        takeoff - start
    );
    let acquired = a["time_s"].as_f64().unwrap() - takeoff;
    assert!(
        (0.0..30.0).contains(&acquired),
        "acquired {acquired} s after take-off"
    );
    // What the yaw bank says of its heading then, and what the filter says at the end, cover
    // the errors: honest sigmas.
    assert!(a["heading_sigma_deg"].as_f64().unwrap() < 5.0, "{a}");
    let nis = report["gnss"]["nis_mean"].as_f64().unwrap();
    assert!((0.5..3.0).contains(&nis), "NIS mean {nis}");
}
