//! The closed-loop device (the paper's DG corrected in real time by `u = k·x̂`): a replay
//! reproduces the device's own estimates, and open and closed loop give the same corrected
//! heading when the measurement model is exact.

mod common;
use common::*;

use dgkf_sim::Scenario;
use std::path::{Path, PathBuf};

fn sim(dir: &Path, name: &str, sc: &Scenario) -> (PathBuf, PathBuf) {
    let log = dir.join(format!("{name}.mcap"));
    dgkf_sim::simulate(sc, 4, &log).unwrap();
    let cfg = dir.join(format!("{name}.toml"));
    std::fs::write(&cfg, sc.config_toml()).unwrap();
    let out = dir.join(format!("{name}.out.mcap"));
    dgkf_ok(&[
        "process",
        log.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--smooth",
    ]);
    (log, out)
}

fn headings(out: &Path, topic: &str, field: &str) -> Vec<f64> {
    let (ch, _) = read_mcap(out);
    ch[topic]
        .messages
        .iter()
        .map(|(_, m)| m[field].as_f64().unwrap())
        .collect()
}

fn max_diff_arcmin(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| ((x - y + 180.0).rem_euclid(360.0) - 180.0).abs() * 60.0)
        .fold(0.0, f64::max)
}

#[test]
fn replay_reproduces_the_devices_own_estimates() {
    let dir = tempfile::tempdir().unwrap();
    let sc = Scenario {
        duration_s: 120.0,
        ..Scenario::built_in("reference-closed").unwrap()
    };
    let (log, out) = sim(dir.path(), "closed", &sc);
    let (inp, _) = read_mcap(&log);
    let (o, _) = read_mcap(&out);
    let device = &inp["/sim/device_state"].messages;
    let replay = &o["/dgkf/forward/state"].messages;
    assert_eq!(device.len(), replay.len());
    assert_eq!(device.len(), 1200);
    let mut worst = 0.0f64;
    for ((_, d), (_, r)) in device.iter().zip(replay) {
        assert_eq!(time_ns(d), time_ns(r));
        let (xd, xr, s) = (f64s(&d["x"]), f64s(&r["x"]), f64s(&r["sigma"]));
        for i in 0..9 {
            worst = worst.max((xd[i] - xr[i]).abs() / s[i]);
        }
    }
    assert!(
        worst < 1e-9,
        "replay differs from the device by {worst} sigma"
    );
    // The control is recorded in every /dg record and is not zero.
    let u: Vec<f64> = inp["/dg"]
        .messages
        .iter()
        .map(|(_, m)| m["control"]["gamma_radps"].as_f64().unwrap())
        .collect();
    assert!(u.iter().any(|v| v.abs() > 1e-7));
}

#[test]
fn open_and_closed_loop_give_the_same_corrected_heading() {
    let dir = tempfile::tempdir().unwrap();
    // Exact measurement model: GNSS velocities without noise (their recorded sigma unchanged),
    // so the filter's H (built from GNSS v_E) is the truth's.
    let exact = Scenario {
        duration_s: 200.0,
        gnss_noise_scale: 0.0,
        ..Scenario::built_in("reference-open").unwrap()
    };
    let closed = Scenario {
        closed_loop_gains: [-0.05; 3],
        ..exact.clone()
    };
    let (_, out_open) = sim(dir.path(), "open", &exact);
    let (_, out_closed) = sim(dir.path(), "closed", &closed);
    for topic in ["/dgkf/forward/heading", "/dgkf/smoothed/heading"] {
        let d = max_diff_arcmin(
            &headings(&out_open, topic, "heading_deg"),
            &headings(&out_closed, topic, "heading_deg"),
        );
        assert!(d < 1e-6, "{topic}: corrected headings differ by {d} arcmin");
    }
    // …while the DG itself was steered: its raw readings differ by far more.
    let raw = max_diff_arcmin(
        &headings(&out_open, "/dgkf/forward/heading", "raw_heading_deg"),
        &headings(&out_closed, "/dgkf/forward/heading", "raw_heading_deg"),
    );
    assert!(raw > 10.0, "raw headings differ by only {raw} arcmin");
}
