//! The closed-loop device (the paper's DG corrected in real time by `u = k·x̂`): a replay
//! reproduces the device's own estimates, and open and closed loop give the same corrected
//! heading when the measurement model is exact.

mod common;
use common::*;

use dgkf_sim::Scenario;
use std::path::Path;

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
    let (log, out, _) = sim(dir.path(), "closed", &sc, 4);
    let (inp, _) = read_mcap(&log);
    let (o, _) = read_mcap(&out);
    assert_eq!(inp["/sim/device_state"].messages.len(), 1200);
    let worst = device_vs_replay_sigma(&inp, &o, 9);
    // Round-off only (the device runs the same ForwardFilter on the same records): measured
    // 4.4e-13 σ; docs/model.md quotes it. The bound leaves ×20.
    eprintln!("replay vs device: max |Δx|/σ {worst:.1e}");
    assert!(
        worst < 1e-11,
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
    // so the filter's H (built from GNSS v_E) is the truth's, and the integrator's output
    // linearised in gamma as in dg9's H.
    let exact = Scenario {
        duration_s: 200.0,
        gnss_noise_scale: 0.0,
        integrator: dgkf_sim::Integrator::Linearised,
        ..Scenario::built_in("reference-open").unwrap()
    };
    let closed = Scenario {
        closed_loop_gains: [-0.05; 3],
        ..exact.clone()
    };
    let (_, out_open, _) = sim(dir.path(), "open", &exact, 4);
    let (_, out_closed, _) = sim(dir.path(), "closed", &closed, 4);
    for topic in ["/dgkf/forward/heading", "/dgkf/smoothed/heading"] {
        let d = max_diff_arcmin(
            &headings(&out_open, topic, "heading_deg"),
            &headings(&out_closed, topic, "heading_deg"),
        );
        // Exact model: the loops differ by round-off only, measured 6.8e-12 arcmin (forward
        // and smoothed); docs/model.md quotes it. The bound leaves ×15.
        eprintln!("{topic}: open vs closed loop, max |Δ heading| {d:.1e} arcmin");
        assert!(
            d < 1e-10,
            "{topic}: corrected headings differ by {d} arcmin"
        );
    }
    // …while the DG itself was steered: its raw readings differ by far more.
    let raw = max_diff_arcmin(
        &headings(&out_open, "/dgkf/forward/heading", "raw_heading_deg"),
        &headings(&out_closed, "/dgkf/forward/heading", "raw_heading_deg"),
    );
    eprintln!("raw DG headings, open vs closed loop: max |Δ| {raw:.1} arcmin");
    // Measured 86.9′ (seed 4; docs/model.md: about 85′): the steering is what the DG shows.
    assert!(raw > 50.0, "raw headings differ by only {raw} arcmin");
}

/// MODEL.md's finding: with a physical integrator the seed's closed loop breaks, the consistent
/// form holds — measured over five seeds on a leg with turns and speed changes.
#[test]
fn physical_integrator_breaks_the_paper_form_not_the_consistent_one() {
    let dir = tempfile::tempdir().unwrap();
    let base = Scenario {
        gnss_start_s: 0.0,
        closed_loop_gains: [-0.05; 3],
        integrator: dgkf_sim::Integrator::Physical,
        internal_substeps: 3,
        heading_base_deg: 45.0,
        heading_amplitude_deg: 30.0,
        speed_mps: 20.0,
        speed_amplitude_mps: 5.0,
        speed_period_s: 60.0,
        duration_s: 400.0,
        latitude_deg: 50.0,
        ..Scenario::built_in("reference").unwrap()
    };
    let consistent_sc = Scenario {
        device_model: dgkf_filter::kind::ModelKind::Dg9Consistent,
        ..base.clone()
    };
    let metric =
        |r: &serde_json::Value, track: &str, m: &str| r["truth"][track][m].as_f64().unwrap();
    let (mut paper_fwd, mut cons_fwd, mut paper_raw, mut cons_raw) = (0.0, 0.0, 0.0, 0.0);
    let (mut inside, mut nees, mut n) = (0usize, 0.0, 0usize);
    for seed in 1..=5 {
        let (_, _, p) = sim(dir.path(), "paper", &base, seed);
        let (log, out, c) = sim(dir.path(), "consistent", &consistent_sc, seed);
        paper_fwd += metric(&p, "forward", "rms_arcmin") / 5.0;
        cons_fwd += metric(&c, "forward", "rms_arcmin") / 5.0;
        paper_raw += metric(&p, "raw", "mean_abs_last_50s_arcmin") / 5.0;
        cons_raw += metric(&c, "raw", "mean_abs_last_50s_arcmin") / 5.0;
        // Consistency of the consistent form with its own sigma (truth x is in its states).
        let c = GammaConsistency::of(&log, &out, "/dgkf/forward/state");
        inside += c.inside_3_sigma;
        nees += c.nees_sum;
        n += c.epochs;
    }
    eprintln!("mean over 5 seeds — forward corrected RMS: paper form {paper_fwd:.1}, consistent {cons_fwd:.1} arcmin; DG's own error, last 50 s: {paper_raw:.1} vs {cons_raw:.1} arcmin");
    assert!(paper_fwd > 2.0 * cons_fwd);
    assert!(paper_raw > 2.0 * cons_raw);
    let (frac, nees) = (inside as f64 / n as f64, nees / n as f64);
    eprintln!(
        "consistent form: {:.1}% of {n} epochs inside 3 sigma, mean (err/sigma)^2 {nees:.2}",
        frac * 100.0
    );
    assert!(n >= 5 * 3900);
    assert!(frac >= 0.98, "{frac}");
    assert!((0.2..3.0).contains(&nees), "{nees}");
}
