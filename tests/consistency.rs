//! Consistency of the filter with its own sigma on long simulated runs (issue 4): the heading
//! error stays inside ±3σ on ≥ 98 % of epochs and the normalised innovation squared averages
//! near its dimension (2) — for the seed's model on the seed's projection truth, and for the
//! consistent model on a physical integrator's truth, both in the paper's closed loop.

mod common;
use common::*;

use dgkf_sim::{Integrator, Scenario};

struct Totals {
    forward: GammaConsistency,
    smoothed: GammaConsistency,
    nis_sum: f64,
    raw_last_50s_arcmin: Vec<f64>,
}

/// Simulates and replays `seeds` runs of a built-in paper scenario with the given truth and
/// model (the model is also the closed-loop device's filter).
fn run(
    name: &str,
    integrator: Integrator,
    model: &str,
    seeds: std::ops::RangeInclusive<u64>,
) -> Totals {
    let dir = tempfile::tempdir().unwrap();
    let sc = Scenario {
        integrator,
        device_model: model.parse().unwrap(),
        ..Scenario::built_in(name).unwrap()
    };
    let mut t = Totals {
        forward: GammaConsistency::default(),
        smoothed: GammaConsistency::default(),
        nis_sum: 0.0,
        raw_last_50s_arcmin: Vec::new(),
    };
    for seed in seeds {
        let (log, out, report) = sim(dir.path(), name, &sc, seed);
        for (total, topic) in [
            (&mut t.forward, "/dgkf/forward/state"),
            (&mut t.smoothed, "/dgkf/smoothed/state"),
        ] {
            let c = GammaConsistency::of(&log, &out, topic);
            total.epochs += c.epochs;
            total.inside_3_sigma += c.inside_3_sigma;
            total.nees_sum += c.nees_sum;
        }
        let epochs = report["gnss"]["epochs"].as_f64().unwrap();
        t.nis_sum += report["gnss"]["nis_mean"].as_f64().unwrap() * epochs;
        t.raw_last_50s_arcmin.push(
            report["truth"]["raw"]["mean_abs_last_50s_arcmin"]
                .as_f64()
                .unwrap(),
        );
    }
    t
}

fn check(label: &str, t: &Totals) {
    for (track, c) in [("forward", &t.forward), ("smoothed", &t.smoothed)] {
        let frac = c.inside_3_sigma as f64 / c.epochs as f64;
        let nees = c.nees_sum / c.epochs as f64;
        eprintln!(
            "{label} {track}: {:.2}% of {} epochs inside 3 sigma, mean (err/sigma)^2 {nees:.2}",
            frac * 100.0,
            c.epochs
        );
        assert!(c.epochs >= 4 * 5900, "{label} {track}: {} epochs", c.epochs);
        assert!(frac >= 0.98, "{label} {track}: only {frac} inside 3 sigma");
        assert!((0.2..2.0).contains(&nees), "{label} {track}: NEES {nees}");
    }
    let nis = t.nis_sum / t.forward.epochs as f64;
    eprintln!("{label}: mean NIS {nis:.3} (dimension 2)");
    assert!((nis - 2.0).abs() < 0.2, "{label}: mean NIS {nis}");
}

#[test]
fn seed_model_is_consistent_on_the_seeds_projection_truth() {
    for name in ["paper-basic", "paper-turns"] {
        let t = run(name, Integrator::Projection, "dg9", 1..=4);
        check(&format!("{name} projection dg9"), &t);
    }
}

#[test]
fn consistent_model_is_consistent_on_a_physical_integrator_and_its_loop_holds() {
    for name in ["paper-basic", "paper-turns"] {
        let t = run(name, Integrator::Physical, "dg9-consistent", 1..=4);
        check(&format!("{name} physical dg9-consistent"), &t);
        // The closed loop does not diverge: the DG's own error at the end stays at the
        // arcminute level of its estimate (the seed's model here: tests/closed_loop.rs).
        let mean = t.raw_last_50s_arcmin.iter().sum::<f64>() / 4.0;
        eprintln!("{name}: DG's own error, last 50 s, mean of 4 seeds {mean:.1} arcmin");
        assert!(mean < 15.0, "{name}: DG's own error {mean} arcmin");
    }
}

/// The seed's model on a physical integrator in its own closed loop: measured, not hidden —
/// its sigma no longer describes its error.
#[test]
fn seed_model_is_inconsistent_on_a_physical_integrator() {
    let t = run("paper-basic", Integrator::Physical, "dg9", 1..=4);
    let frac = t.forward.inside_3_sigma as f64 / t.forward.epochs as f64;
    let nees = t.forward.nees_sum / t.forward.epochs as f64;
    let mean = t.raw_last_50s_arcmin.iter().sum::<f64>() / 4.0;
    eprintln!(
        "paper-basic physical dg9 forward: {:.2}% inside 3 sigma, mean (err/sigma)^2 {nees:.1}, DG's own error last 50 s {mean:.1} arcmin",
        frac * 100.0
    );
    assert!(frac < 0.9 || nees > 5.0, "{frac} {nees}");
}
