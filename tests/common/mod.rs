//! Helpers for the end-to-end tests: run the real binary, read its output MCAP.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub const ARCMIN: f64 = std::f64::consts::PI / 180.0 / 60.0;

pub fn dgkf(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dgkf"))
        .args(args)
        .output()
        .expect("run dgkf")
}

/// `dgkf process INPUT -o OUT` must fail with exit `code` ([`dgkf_fails`]); returns the
/// one-line error.
pub fn process_fails(input: &Path, out: &Path, code: i32) -> String {
    dgkf_fails(
        &[
            "process",
            input.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ],
        code,
    )
}

/// `dgkf simulate --scenario SCENARIO --seed SEED -o LOG` (its folder made first).
pub fn simulate_to(log: &Path, scenario: &str, seed: u64) {
    std::fs::create_dir_all(log.parent().unwrap()).unwrap();
    dgkf_ok(&[
        "simulate",
        "--scenario",
        scenario,
        "--seed",
        &seed.to_string(),
        "-o",
        log.to_str().unwrap(),
    ]);
}

/// Runs dgkf and asserts success, returning stderr.
pub fn dgkf_ok(args: &[&str]) -> String {
    let out = dgkf(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "dgkf {args:?} failed: {err}");
    err
}

/// Runs dgkf and asserts that it fails with exit `code` and a one-line error, returning it.
pub fn dgkf_fails(args: &[&str], code: i32) -> String {
    let out = dgkf(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(code), "dgkf {args:?}: {err}");
    assert_eq!(err.trim().lines().count(), 1, "dgkf {args:?}: {err}");
    err
}

/// The names in `dir`, sorted.
pub fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn shared() -> PathBuf {
    root().join("..").join("shared")
}

/// One channel of an MCAP file: schema name, schema text, encoding and messages
/// (log time, JSON value if the encoding is json).
#[derive(Debug, Default)]
pub struct ChannelData {
    pub schema: String,
    pub schema_text: String,
    pub encoding: String,
    pub messages: Vec<(u64, serde_json::Value)>,
}

pub fn read_mcap(path: &Path) -> (BTreeMap<String, ChannelData>, Vec<mcap::records::Metadata>) {
    let buf = std::fs::read(path).expect("read output");
    let mut out: BTreeMap<String, ChannelData> = BTreeMap::new();
    for m in mcap::MessageStream::new(&buf).expect("mcap") {
        let m = m.expect("message");
        let c = out.entry(m.channel.topic.clone()).or_default();
        if let Some(s) = &m.channel.schema {
            c.schema = s.name.clone();
            c.schema_text = String::from_utf8_lossy(&s.data).into_owned();
        }
        c.encoding = m.channel.message_encoding.clone();
        // Invalid JSON can only be a passed-through bad input record: kept as Null.
        let v = if c.encoding == "json" {
            serde_json::from_slice(&m.data).unwrap_or(serde_json::Value::Null)
        } else {
            serde_json::Value::Null
        };
        c.messages.push((m.log_time, v));
    }
    for c in out.values_mut() {
        c.messages.sort_by_key(|m| m.0);
    }
    let summary = mcap::Summary::read(&buf)
        .expect("summary")
        .expect("has summary");
    let metas = summary
        .metadata_indexes
        .iter()
        .map(|idx| mcap::read::metadata(&buf, idx).expect("metadata"))
        .collect();
    (out, metas)
}

pub fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

pub fn time_ns(v: &serde_json::Value) -> i64 {
    v["timestamp"]["sec"].as_i64().unwrap() * 1_000_000_000
        + v["timestamp"]["nsec"].as_i64().unwrap()
}

/// `dgkf process INPUT -o OUT --report OUT.json EXTRA…`; asserts success, returns the report.
pub fn process(input: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let rep = out.with_extension("report.json");
    let mut args = vec![
        "process",
        input.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--report",
        rep.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    dgkf_ok(&args);
    serde_json::from_slice(&std::fs::read(&rep).expect("report")).expect("report JSON")
}

/// Simulates `sc` with `seed` and replays it with the scenario's own config (`--smooth`):
/// (log, output, report).
pub fn sim(
    dir: &Path,
    name: &str,
    sc: &dgkf_sim::Scenario,
    seed: u64,
) -> (PathBuf, PathBuf, serde_json::Value) {
    let log = dir.join(format!("{name}-{seed}.mcap"));
    dgkf_sim::simulate(sc, seed, &log).unwrap();
    let cfg = dir.join(format!("{name}.toml"));
    std::fs::write(&cfg, sc.config_toml()).unwrap();
    let out = dir.join(format!("{name}-{seed}.out.mcap"));
    let report = process(&log, &out, &["--config", cfg.to_str().unwrap(), "--smooth"]);
    (log, out, report)
}

/// The heading error state's consistency with the filter's own sigma, over the epochs of
/// `topic` (an `dgkf.ErrorState` channel of `out`) that fall on a `/truth` record of `log`.
#[derive(Default)]
pub struct GammaConsistency {
    /// Epochs compared.
    pub epochs: usize,
    /// Epochs with |x̂_γ − x_γ| ≤ 3σ_γ.
    pub inside_3_sigma: usize,
    /// Σ ((x̂_γ − x_γ)/σ_γ)².
    pub nees_sum: f64,
}

impl GammaConsistency {
    pub fn of(log: &Path, out: &Path, topic: &str) -> GammaConsistency {
        let (inp, _) = read_mcap(log);
        let (o, _) = read_mcap(out);
        let truth: Vec<(i64, f64)> = inp["/truth"]
            .messages
            .iter()
            .map(|(_, m)| (time_ns(m), f64s(&m["x"])[1]))
            .collect();
        let mut c = GammaConsistency::default();
        for (_, m) in &o[topic].messages {
            let Ok(i) = truth.binary_search_by_key(&time_ns(m), |p| p.0) else {
                continue;
            };
            let (x, s) = (f64s(&m["x"]), f64s(&m["sigma"]));
            let e = x[1] - truth[i].1;
            c.inside_3_sigma += usize::from(e.abs() <= 3.0 * s[1]);
            c.nees_sum += (e / s[1]).powi(2);
            c.epochs += 1;
        }
        c
    }
}

/// The id in `w` of the input channel `ch` (keyed by topic), its schema and channel added on
/// first use — for tests that rewrite a log.
pub fn copied_channel<W: std::io::Write + std::io::Seek>(
    w: &mut mcap::Writer<W>,
    ids: &mut BTreeMap<String, u16>,
    ch: &mcap::Channel,
) -> u16 {
    if let Some(&id) = ids.get(&ch.topic) {
        return id;
    }
    let sid = match &ch.schema {
        Some(s) => w.add_schema(&s.name, &s.encoding, &s.data).unwrap(),
        None => 0,
    };
    let id = w
        .add_channel(sid, &ch.topic, &ch.message_encoding, &BTreeMap::new())
        .unwrap();
    ids.insert(ch.topic.clone(), id);
    id
}

/// Writes `data` on `channel` at log = publish time `t_ns`, with `sequence`.
pub fn put<W: std::io::Write + std::io::Seek>(
    w: &mut mcap::Writer<W>,
    channel: u16,
    sequence: u32,
    t_ns: u64,
    data: &[u8],
) {
    let header = mcap::records::MessageHeader {
        channel_id: channel,
        sequence,
        log_time: t_ns,
        publish_time: t_ns,
    };
    w.write_to_known_channel(&header, data).unwrap();
}

/// The largest |device − replay| / σ over every state of every epoch: the closed-loop device's
/// own estimates (`/sim/device_state` of the simulated log) against `process`'s forward states
/// of the same log (`n` states each, times equal).
pub fn device_vs_replay_sigma(
    log: &BTreeMap<String, ChannelData>,
    out: &BTreeMap<String, ChannelData>,
    n: usize,
) -> f64 {
    let device = &log["/sim/device_state"].messages;
    let replay = &out["/dgkf/forward/state"].messages;
    assert_eq!(device.len(), replay.len(), "device and replay epochs");
    let mut worst = 0.0f64;
    for ((_, d), (_, r)) in device.iter().zip(replay) {
        assert_eq!(time_ns(d), time_ns(r));
        let (xd, xr, s) = (f64s(&d["x"]), f64s(&r["x"]), f64s(&r["sigma"]));
        assert_eq!(xd.len(), n);
        for i in 0..n {
            worst = worst.max((xd[i] - xr[i]).abs() / s[i]);
        }
    }
    worst
}

/// `topic`'s heading against the output's passed-through `/truth`, interpolated between its
/// records (epochs moved back by the GNSS latency fall between them): (time ns, error deg
/// wrapped to ±180, the message's heading sigma deg), epochs outside the truth skipped.
pub fn truth_errors(ch: &BTreeMap<String, ChannelData>, topic: &str) -> Vec<(i64, f64, f64)> {
    let truth: Vec<(i64, f64)> = ch["/truth"]
        .messages
        .iter()
        .map(|(_, m)| (time_ns(m), m["heading_deg"].as_f64().unwrap()))
        .collect();
    let wrap = |d: f64| (d + 540.0).rem_euclid(360.0) - 180.0;
    ch[topic]
        .messages
        .iter()
        .filter_map(|(_, m)| {
            let t = time_ns(m);
            let k = truth.partition_point(|r| r.0 <= t);
            let (a, b) = (
                truth.get(k.checked_sub(1)?)?,
                truth.get(k).unwrap_or(&truth[k - 1]),
            );
            let u = if b.0 > a.0 {
                (t - a.0) as f64 / (b.0 - a.0) as f64
            } else {
                0.0
            };
            if a.0 != t && b.0 <= a.0 {
                return None;
            }
            let true_deg = a.1 + u * wrap(b.1 - a.1);
            let e = wrap(m["heading_deg"].as_f64().unwrap() - true_deg);
            Some((t, e, m["heading_sigma_deg"].as_f64().unwrap()))
        })
        .collect()
}

/// RMS of the errors, in the errors' unit.
pub fn rms(errors: impl IntoIterator<Item = f64>) -> f64 {
    let (sum, n) = errors
        .into_iter()
        .fold((0.0, 0usize), |(s, n), e| (s + e * e, n + 1));
    (sum / n as f64).sqrt()
}

/// An output's `(heading_deg, heading_sigma_deg)` on `topic` by epoch time, ns.
pub fn heading_track(out: &Path, topic: &str) -> BTreeMap<i64, (f64, f64)> {
    let (ch, _) = read_mcap(out);
    ch[topic]
        .messages
        .iter()
        .map(|(_, m)| {
            let h = (
                m["heading_deg"].as_f64().unwrap(),
                m["heading_sigma_deg"].as_f64().unwrap(),
            );
            (time_ns(m), h)
        })
        .collect()
}

/// How far a drive with one record or one fault skipped may be from the clean run once both
/// have settled, deg. Each run matches the GNSS noise to its own innovations and gates its
/// own updates (issue 17), so a skipped record moves the noise estimate slightly and with it
/// the gate's decisions: up to 0.12° was seen, below the drive's heading σ (0.24°).
pub const SAME_AS_CLEAN_DEG: f64 = 0.2;

/// Issue 14's bar for a faulty log: at every epoch it shares with the clean run, the forward
/// heading is within 3σ + 0.5° of the clean one (σ the larger of the two), over at least
/// `min_common` common epochs. Returns the largest difference once both have settled (10 s
/// after the later first epoch: each run finds its own heading, from its own noise estimate,
/// at its own time, and differs by its degree-wide sigma at first), deg.
pub fn assert_within_3_sigma_of(clean: &Path, faulty: &Path, min_common: usize) -> f64 {
    let topic = "/dgkf/forward/heading";
    let (clean, faulty) = (heading_track(clean, topic), heading_track(faulty, topic));
    let wrap = |d: f64| (d + 540.0).rem_euclid(360.0) - 180.0;
    let first = |track: &std::collections::BTreeMap<i64, (f64, f64)>| {
        track.keys().next().copied().unwrap_or_default()
    };
    let settled = first(&clean).max(first(&faulty)) + 10_000_000_000;
    let (mut common, mut worst) = (0, 0.0f64);
    for (t, (h, s)) in &faulty {
        if let Some((hc, sc)) = clean.get(t) {
            common += 1;
            let d = wrap(h - hc).abs();
            if *t >= settled {
                worst = worst.max(d);
            }
            assert!(
                d <= 3.0 * s.max(*sc) + 0.5,
                "at {t}: {d}° (σ {s}°, clean σ {sc}°)"
            );
        }
    }
    assert!(common >= min_common, "{common} common epochs");
    worst
}
