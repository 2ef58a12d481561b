//! The dg9 contract without Python: a log made by `../shared/tools/dg9_reference.py make
//! --control` and the reference's own forward and smoothed states, committed in tests/data
//! (regenerate with `tests/data/make_golden.py`). dgkf must agree to the same bar as the
//! reference's `compare`: gamma, its sigma and the heading to 1e-4 arcmin, every state to
//! 1e-4 of its sigma. In fact both compute the same floating-point operations, so the test
//! holds them to 1e-8 (arcmin / sigma): any drift from the contract shows up at once.

mod common;
use common::*;

#[test]
fn dg9_matches_independent_reference_state_by_state() {
    let data = root().join("tests/data");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("golden.out.mcap");
    dgkf_ok(&[
        "process",
        data.join("golden_control.mcap").to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--config",
        data.join("golden.toml").to_str().unwrap(),
        "--smooth",
    ]);
    let text = std::fs::read_to_string(data.join("golden_expected.csv")).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let (ch, _) = read_mcap(&out);
    let fw_state = &ch["/dgkf/forward/state"].messages;
    let sm_state = &ch["/dgkf/smoothed/state"].messages;
    let fw_heading = &ch["/dgkf/forward/heading"].messages;
    assert_eq!(fw_state.len(), rows.len());
    assert_eq!(sm_state.len(), rows.len());
    let (mut worst_gamma, mut worst_sigma, mut worst_state, mut worst_heading) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (k, row) in rows.iter().enumerate() {
        let (fx, fs, sx) = (&row[2..11], &row[11..20], &row[20..29]);
        let t_ref = row[0];
        let f = &fw_state[k].1;
        assert!((time_ns(f) as f64 - t_ref).abs() < 1e3, "epoch {k} time");
        let (x, s) = (f64s(&f["x"]), f64s(&f["sigma"]));
        let xs = f64s(&sm_state[k].1["x"]);
        worst_gamma = worst_gamma
            .max((x[1] - fx[1]).abs() / ARCMIN)
            .max((xs[1] - sx[1]).abs() / ARCMIN);
        worst_sigma = worst_sigma.max((s[1] - fs[1]).abs() / ARCMIN);
        for i in 0..9 {
            worst_state = worst_state.max((x[i] - fx[i]).abs() / fs[i]);
        }
        let ref_heading = (row[1] - fx[1].to_degrees()).rem_euclid(360.0);
        let h = fw_heading[k].1["heading_deg"].as_f64().unwrap();
        let d = (h - ref_heading + 180.0).rem_euclid(360.0) - 180.0;
        worst_heading = worst_heading.max(d.abs() * 60.0);
    }
    eprintln!(
        "max diff: gamma {worst_gamma:.2e} arcmin, sigma {worst_sigma:.2e} arcmin, heading {worst_heading:.2e} arcmin, state {worst_state:.2e} sigma"
    );
    const BAR: f64 = 1e-8;
    assert!(worst_gamma < BAR, "gamma differs by {worst_gamma} arcmin");
    assert!(worst_sigma < BAR, "sigma differs by {worst_sigma} arcmin");
    assert!(
        worst_heading < BAR,
        "heading differs by {worst_heading} arcmin"
    );
    assert!(worst_state < BAR, "a state differs by {worst_state} sigma");
}
