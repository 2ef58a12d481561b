//! The east channel end to end (issue 5): logs with `accel_east_mps2` / `velocity_east_mps`
//! from `crates/sim`, replayed with `dg15` / `dg15-consistent`.

mod common;
use common::*;

use dgkf_sim::Scenario;

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Forward corrected heading error over the last 50 s, per seed, for `model` replaying the
/// built-in scenario `name` (the model is also the closed-loop device's).
fn forward_last_50s(name: &str, model: &str, seeds: std::ops::RangeInclusive<u64>) -> Vec<f64> {
    let dir = tempfile::tempdir().unwrap();
    let sc = Scenario {
        device_model: model.parse().unwrap(),
        ..Scenario::built_in(name).unwrap()
    };
    seeds
        .map(|seed| {
            let (_, _, r) = sim(dir.path(), name, &sc, seed);
            r["truth"]["forward"]["mean_abs_last_50s_arcmin"]
                .as_f64()
                .unwrap()
        })
        .collect()
}

#[test]
fn replay_reproduces_an_east_channel_device() {
    let dir = tempfile::tempdir().unwrap();
    let sc = Scenario {
        duration_s: 120.0,
        ..Scenario::built_in("paper-north-east").unwrap()
    };
    let (log, out, report) = sim(dir.path(), "east", &sc, 2);
    assert_eq!(report["model"], "dg15");
    assert_eq!(report["state_names"].as_array().unwrap().len(), 15);
    let (inp, _) = read_mcap(&log);
    let (o, _) = read_mcap(&out);
    // The DG records carry the east channel; truth has 15 states.
    let dg = &inp["/dg"].messages[10].1;
    assert!(dg["accel_east_mps2"].is_f64() && dg["velocity_east_mps"].is_f64());
    assert_eq!(
        inp["/truth"].messages[0].1["x"].as_array().unwrap().len(),
        15
    );
    let worst = device_vs_replay_sigma(&inp, &o, 15);
    assert!(
        worst < 1e-9,
        "replay differs from the device by {worst} sigma"
    );
    // Innovations have four components.
    let inn = &o["/dgkf/innovation"].messages[5].1;
    assert_eq!(inn["innovation"].as_array().unwrap().len(), 4);
}

#[test]
fn east_model_on_a_log_without_the_east_channel_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.toml");
    std::fs::write(&cfg, "[model]\nkind = \"dg15\"\n").unwrap();
    let out = dgkf(&[
        "process",
        root().join("data/sample.mcap").to_str().unwrap(),
        "-o",
        dir.path().join("o.mcap").to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("sample.mcap")
            && err.contains("dg15")
            && err.contains("accel_east_mps2 and velocity_east_mps"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(!dir.path().join("o.mcap").exists());
}

/// Paper form on the seed's projection truth: with the east channel heading north is no
/// worse than 45° (within 1.5×), while dg9 on the same logs is several times worse at north.
/// (docs/results.md has the ten-seed figures; three seeds here.)
#[test]
fn east_channel_removes_the_north_weakness() {
    let at_45 = mean(&forward_last_50s("paper-basic-east", "dg15", 1..=3));
    let north = mean(&forward_last_50s("paper-north-east", "dg15", 1..=3));
    let north_dg9 = mean(&forward_last_50s("paper-north-east", "dg9", 1..=3));
    eprintln!("dg15: 45° {at_45:.1}′, north {north:.1}′; dg9 north {north_dg9:.1}′");
    assert!(north <= 1.5 * at_45, "{north} vs {at_45}");
    assert!(north_dg9 >= 3.0 * north, "{north_dg9} vs {north}");
}

/// Consistent form on a physical integrator, north–south leg with speed changes: the east
/// channel learns heading from north acceleration; without it there is nothing to learn from.
#[test]
fn consistent_east_channel_learns_heading_from_north_acceleration() {
    let with = mean(&forward_last_50s(
        "north-south-speed-east",
        "dg15-consistent",
        1..=3,
    ));
    let without = mean(&forward_last_50s(
        "north-south-speed-east",
        "dg9-consistent",
        1..=3,
    ));
    eprintln!(
        "north-south with speed changes: dg15-consistent {with:.1}′, dg9-consistent {without:.1}′"
    );
    assert!(without >= 3.0 * with, "{without} vs {with}");
}
