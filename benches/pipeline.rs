//! Throughput of `process` (reader + filter + smoother + writer) against the bare decode of
//! the same log (read every record, decode every DG/GNSS/truth JSON message, in time order).
//! `cargo bench --bench pipeline`; docs/performance.md quotes the results.

use std::path::Path;

use criterion::{criterion_group, BatchSize, Criterion, Throughput};
use dgkf_engine::{process, Config, ProcessOptions};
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
    let settings = Config::default().settings("default").unwrap();
    let out = dir.path().join("out.mcap");

    let mut g = c.benchmark_group("reference_400s");
    g.sample_size(20);
    g.throughput(Throughput::Elements(messages));
    g.bench_function("decode", |b| b.iter(|| decode_all(&log)));
    for (name, smooth) in [("process", false), ("process_smooth", true)] {
        let options = ProcessOptions {
            smooth,
            ..Default::default()
        };
        // The previous iteration's output is deleted outside the timing: `process` replaces
        // its output by rename, and on the development VM (ext4 mounted with `discard`)
        // freeing a 4 MB file takes 3–7 ms — the file system's time, not the pipeline's.
        g.bench_function(name, |b| {
            b.iter_batched(
                || {
                    let _ = std::fs::remove_file(&out);
                },
                |()| process(&log, &out, &settings, &options).unwrap(),
                BatchSize::PerIteration,
            )
        });
    }
    g.finish();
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
    let settings = Config::default().settings("default").unwrap();
    let out = dir.path().join("out.mcap");
    let time = |f: &mut dyn FnMut()| {
        let t = std::time::Instant::now();
        f();
        t.elapsed().as_secs_f64() * 1e3
    };
    let mut runs: [Vec<f64>; 3] = Default::default();
    for _ in 0..ROUNDS {
        runs[0].push(time(&mut || {
            decode_all(&log);
        }));
        for (i, smooth) in [(1, false), (2, true)] {
            let _ = std::fs::remove_file(&out);
            let options = ProcessOptions {
                smooth,
                ..Default::default()
            };
            runs[i].push(time(&mut || {
                process(&log, &out, &settings, &options).unwrap();
            }));
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let [d, p, s] = runs.each_mut().map(median);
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
