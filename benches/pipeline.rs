//! Throughput of `process` (reader + filter + smoother + writer) against the bare decode of
//! the same log (read every record, decode every DG/GNSS/truth JSON message, in time order).
//! `cargo bench --bench pipeline`; docs/performance.md quotes the results.

use std::path::Path;

mod common;

use criterion::{criterion_group, Criterion};
use dgkf_reader::{McapSource, SampleStream, StreamOptions};

fn decode_all(path: &Path) -> usize {
    let mut s = SampleStream::new(McapSource::open(path).unwrap(), StreamOptions::default());
    let mut n = 0;
    while let Some(sample) = s.next_sample() {
        sample.unwrap();
        n += 1;
    }
    n
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("reference.mcap");
    let scenario = dgkf_sim::Scenario::built_in("reference").unwrap();
    dgkf_sim::simulate(&scenario, 1, &log).unwrap();
    let messages = decode_all(&log) as u64;
    let out = dir.path().join("out.mcap");
    let decode = || {
        decode_all(&log);
    };
    common::group(
        c,
        "reference_400s",
        20,
        messages,
        ("decode", &decode),
        &log,
        &out,
    );
}

/// Medians over rounds that run the three one after another, so a shared machine's drifting
/// speed (it moves by tens of per cent over minutes here) reaches all three alike: the ratios
/// the issue asks for, measured side by side. Printed before criterion's own runs.
fn interleaved() {
    const ROUNDS: usize = 21;
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("reference.mcap");
    let scenario = dgkf_sim::Scenario::built_in("reference").unwrap();
    dgkf_sim::simulate(&scenario, 1, &log).unwrap();
    let out = dir.path().join("out.mcap");
    let decode = || {
        decode_all(&log);
    };
    let [d, p, s] = common::interleaved(ROUNDS, &decode, &log, &out, |_, _| {}).map(|t| t * 1e3);
    println!(
        "interleaved, median of {ROUNDS} rounds: decode {d:.1} ms, process {p:.1} ms ({:.2}x), \
         process --smooth {s:.1} ms ({:.2}x)",
        p / d,
        s / d
    );
}

criterion_group!(benches, bench);

fn main() {
    interleaved();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
