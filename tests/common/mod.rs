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

/// Runs dgkf and asserts success, returning stderr.
pub fn dgkf_ok(args: &[&str]) -> String {
    let out = dgkf(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "dgkf {args:?} failed: {err}");
    err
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
