//! Long inputs (issue 3): peak memory must not grow with log length. Simulates a 10 min and a
//! 3 h log and processes both with `--smooth`; the peak RSS the binary reports (`peak_rss_kb`,
//! Linux VmHWM) may differ by less than 2× while the input grows 18×.
//!
//! Ignored by default (it writes ~100 MB of temporary files and wants an optimised build);
//! `.ci/run` runs it: `cargo test --release --test memory -- --ignored`.

mod common;
use common::*;

fn run(dir: &std::path::Path, minutes: f64) -> (u64, u64) {
    let input = dir.join(format!("long-{minutes}.mcap"));
    let sc = dgkf_sim::Scenario {
        duration_s: minutes * 60.0,
        dg_period_s: 0.1,
        heading_period_s: 600.0,
        gnss_outlier_every: 0,
        gnss_outages: vec![],
        ..dgkf_sim::Scenario::built_in("reference").unwrap()
    };
    dgkf_sim::simulate(&sc, 5, &input).unwrap();
    let out = dir.join(format!("long-{minutes}.out.mcap"));
    let r = process(&input, &out, &["--smooth"]);
    let epochs = r["epochs"].as_u64().unwrap();
    let rss = r["peak_rss_kb"].as_u64().expect("peak_rss_kb (Linux)");
    std::fs::remove_file(&input).unwrap();
    std::fs::remove_file(&out).unwrap();
    (epochs, rss)
}

#[test]
#[ignore = "long: run by .ci/run with --release"]
fn peak_memory_does_not_grow_with_log_length() {
    let dir = tempfile::tempdir().unwrap();
    let (short_epochs, short_rss) = run(dir.path(), 10.0);
    let (long_epochs, long_rss) = run(dir.path(), 180.0);
    eprintln!(
        "10 min: {short_epochs} epochs, peak {short_rss} kB; 3 h: {long_epochs} epochs, peak {long_rss} kB"
    );
    assert!(long_epochs as f64 > 10.0 * short_epochs as f64);
    assert!(
        (long_rss as f64) < 2.0 * short_rss as f64,
        "peak RSS grew from {short_rss} kB to {long_rss} kB"
    );
}
