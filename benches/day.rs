//! The 24 h log (data/scenarios/day.toml: 200 Hz IMU, 10 Hz GNSS, ROS 2, 1.4 GB): `process`
//! and `process --smooth` against a bare decode of the same file — the `mcap` crate's message
//! stream (its sans-io `LinearReader`, chunks decompressed and CRC-checked) and a CDR decode of
//! every IMU message, on one core. docs/performance.md quotes the results.
//!
//! `cargo bench --bench day` simulates the log into `TMPDIR` first (~35 s, 1.4 GB);
//! `DGKF_DAY_LOG=day.mcap cargo bench --bench day` uses one made by
//! `dgkf simulate --scenario data/scenarios/day.toml --seed 1 -o day.mcap`;
//! `DGKF_DAY_ROUNDS=3` runs interleaved rounds instead of criterion ([`rounds`]).

use std::io::Read;
use std::path::{Path, PathBuf};

use criterion::{criterion_group, Criterion};
mod common;

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader};

/// Reads every record of `path`, decompressing its chunks, and decodes every
/// `sensor_msgs/msg/Imu` message. Returns (messages, IMU messages).
fn bare_decode(path: &Path) -> (u64, u64) {
    let mut file = std::fs::File::open(path).unwrap();
    let mut reader = LinearReader::new();
    let mut imu_channels = std::collections::HashSet::new();
    let mut imu_schemas = std::collections::HashSet::new();
    let (mut messages, mut imu) = (0u64, 0u64);
    while let Some(event) = reader.next_event() {
        match event.unwrap() {
            LinearReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need)).unwrap();
                reader.notify_read(n);
            }
            LinearReadEvent::Record { opcode, data } => {
                match mcap::parse_record(opcode, data).unwrap() {
                    Record::Schema { header, .. } if header.name == "sensor_msgs/msg/Imu" => {
                        imu_schemas.insert(header.id);
                    }
                    Record::Channel(c) if imu_schemas.contains(&c.schema_id) => {
                        imu_channels.insert(c.id);
                    }
                    Record::Message { header, data } => {
                        messages += 1;
                        if imu_channels.contains(&header.channel_id) {
                            std::hint::black_box(dgkf_reader::cdr::imu(&data).unwrap());
                            imu += 1;
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    (messages, imu)
}

/// The log: `DGKF_DAY_LOG`, or simulated into `dir`.
fn day_log(dir: &Path) -> PathBuf {
    if let Some(path) = std::env::var_os("DGKF_DAY_LOG") {
        return PathBuf::from(path);
    }
    let text = include_str!("../data/scenarios/day.toml");
    let scenario = dgkf_sim::imu::ImuScenario::from_toml(text, "day.toml").unwrap();
    let log = dir.join("day.mcap");
    dgkf_sim::imu::simulate_imu(&scenario, 1, &log).unwrap();
    log
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let log = day_log(dir.path());
    let (messages, imu) = bare_decode(&log);
    println!("{}: {messages} messages, {imu} IMU", log.display());
    let out = dir.path().join("out.mcap");
    let decode = || {
        bare_decode(&log);
    };
    common::group(
        c,
        "day_24h",
        10,
        messages,
        ("bare_decode", &decode),
        &log,
        &out,
    );
}

/// `DGKF_DAY_ROUNDS=R`: R rounds of the three one after another instead of criterion's ten
/// samples each (a 24 h log takes minutes per sample), the median of each printed with its
/// ratio to the bare decode: on a shared machine whose speed drifts over minutes, rounds that
/// interleave the three are the fair reading of the ratios. Peak RSS is the `dgkf` binary's
/// (docs/performance.md), not this process's.
fn rounds(n: usize) {
    let dir = tempfile::tempdir().unwrap();
    let log = day_log(dir.path());
    let out = dir.path().join("out.mcap");
    let decode = || {
        bare_decode(&log);
    };
    let [d, p, s] = common::interleaved(n, &decode, &log, &out, |round, [d, p, s]| {
        println!(
            "round {round}: bare decode {d:.2} s, process {p:.2} s, process --smooth {s:.2} s"
        );
    });
    println!(
        "median of {n} rounds: bare decode {d:.2} s, process {p:.2} s ({:.2}x), \
         process --smooth {s:.2} s ({:.2}x)",
        p / d,
        s / d
    );
}

criterion_group!(benches, bench);

fn main() {
    if let Some(n) = std::env::var("DGKF_DAY_ROUNDS")
        .ok()
        .and_then(|n| n.parse().ok())
    {
        return rounds(n);
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
