//! What the pipeline benches share: a criterion group of a decode against `process` and
//! `process --smooth` of the same log, and interleaved rounds of the three.

use std::path::Path;

use criterion::{BatchSize, Criterion, Throughput};
use dgkf_engine::{process, Config, ProcessOptions};

/// `process` of `log` into `out`, with or without the smoother. The previous output is
/// deleted first: `process` replaces its output by rename, and on the development VM (ext4
/// mounted with `discard`) freeing a 4 MB file takes 3–7 ms — the file system's time, not the
/// pipeline's — so criterion runs it outside the timing.
fn run(log: &Path, out: &Path, smooth: bool) {
    let settings = Config::default().settings("default").unwrap();
    let options = ProcessOptions {
        smooth,
        ..Default::default()
    };
    process(log, out, &settings, &options).unwrap();
}

/// The criterion group `group`: `decode_name` (`decode`, counting `messages`), `process` and
/// `process_smooth` of `log`, `samples` samples each.
pub fn group(
    c: &mut Criterion,
    group: &str,
    samples: usize,
    messages: u64,
    (decode_name, decode): (&str, &dyn Fn()),
    log: &Path,
    out: &Path,
) {
    let mut g = c.benchmark_group(group);
    g.sample_size(samples);
    g.throughput(Throughput::Elements(messages));
    g.bench_function(decode_name, |b| b.iter(decode));
    for (name, smooth) in [("process", false), ("process_smooth", true)] {
        g.bench_function(name, |b| {
            b.iter_batched(
                || {
                    let _ = std::fs::remove_file(out);
                },
                |()| run(log, out, smooth),
                BatchSize::PerIteration,
            )
        });
    }
    g.finish();
}

/// `rounds` rounds of decode, process and process --smooth one after another, so a shared
/// machine's drifting speed reaches all three alike; `each` sees every round's times (s).
/// Returns the medians, s.
pub fn interleaved(
    rounds: usize,
    decode: &dyn Fn(),
    log: &Path,
    out: &Path,
    mut each: impl FnMut(usize, [f64; 3]),
) -> [f64; 3] {
    let time = |f: &dyn Fn()| {
        let t = std::time::Instant::now();
        f();
        t.elapsed().as_secs_f64()
    };
    let mut runs: [Vec<f64>; 3] = Default::default();
    for round in 1..=rounds {
        let mut times = [time(decode), 0.0, 0.0];
        for (i, smooth) in [(1, false), (2, true)] {
            let _ = std::fs::remove_file(out);
            times[i] = time(&|| run(log, out, smooth));
        }
        for (r, t) in runs.iter_mut().zip(times) {
            r.push(t);
        }
        each(round, times);
    }
    runs.map(|mut v| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    })
}
