//! The batch's summary: the typed results of its logs (sorted by name), the counts, the shard; its
//! text, which `batch` writes and `batch merge` rebuilds from the shards byte for byte; the
//! exit status a CI system reads.

use std::io::Write;
use std::path::Path;

use serde::Serialize;

use crate::error::BatchError;
use crate::files::write_atomically;
use crate::junit::junit;
use crate::result::{Counts, LogResult, Status};
use crate::shard::Shard;

/// A batch's (or a merge's) summary.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    /// The logs, sorted by name.
    pub logs: Vec<LogResult>,
    /// The counts of `logs`.
    pub counts: Counts,
    /// The share of the batch this summary covers (none: all of it).
    pub shard: Option<Shard>,
    /// Each log's entry as the summary's text holds it (`batch merge` copies a shard's text:
    /// a number parsed and written again may differ in its last bit).
    texts: Vec<String>,
}

/// The summary's top level, its `logs` written apart (fields in key order).
#[derive(Serialize)]
struct Top {
    counts: Counts,
    logs: [(); 0],
    #[serde(skip_serializing_if = "Option::is_none")]
    shard: Option<Shard>,
    version: &'static str,
}

impl Summary {
    /// The summary of `logs`, each with its text (none: written from its value).
    pub(crate) fn new(logs: Vec<(LogResult, Option<String>)>, shard: Option<Shard>) -> Self {
        let mut logs: Vec<(LogResult, String)> = logs
            .into_iter()
            .map(|(log, text)| {
                let text = text.unwrap_or_else(|| {
                    serde_json::to_string_pretty(&log)
                        .unwrap_or_default()
                        .replace('\n', "\n    ")
                });
                (log, text)
            })
            .collect();
        logs.sort_by(|a, b| a.0.name.cmp(&b.0.name));
        let count = |s: Status| logs.iter().filter(|l| l.0.status == s).count();
        let counts = Counts {
            error: count(Status::Error),
            gate_failed: count(Status::GateFailed),
            ok: count(Status::Ok),
        };
        let (logs, texts) = logs.into_iter().unzip();
        Summary {
            logs,
            counts,
            shard,
            texts,
        }
    }

    /// The summary as written: pretty JSON, keys sorted, each log's entry as its text.
    pub fn text(&self) -> String {
        let top = Top {
            counts: self.counts,
            logs: [],
            shard: self.shard,
            version: dgkf_engine::VERSION,
        };
        let list = if self.texts.is_empty() {
            "[]".to_string()
        } else {
            let entries: Vec<String> = self.texts.iter().map(|t| format!("    {t}")).collect();
            format!("[\n{}\n  ]", entries.join(",\n"))
        };
        serde_json::to_string_pretty(&top)
            .unwrap_or_default()
            .replacen("\"logs\": []", &format!("\"logs\": {list}"), 1)
            + "\n"
    }

    /// Writes the summary to `path` (none: to `stdout`) and the JUnit XML to `junit`.
    pub fn write(
        &self,
        path: Option<&Path>,
        junit_path: Option<&Path>,
        stdout: &mut dyn Write,
    ) -> Result<(), BatchError> {
        let text = self.text();
        match path {
            Some(path) => write_atomically(path, &text)?,
            None => stdout
                .write_all(text.as_bytes())
                .and_then(|_| stdout.flush())
                .map_err(BatchError::Stdout)?,
        }
        if let Some(path) = junit_path {
            write_atomically(path, &junit(&self.logs))?;
        }
        Ok(())
    }

    /// The batch's exit status: 0 every log ok, 1 a gate failed, 2 a log could not be
    /// processed.
    pub fn exit_code(&self) -> u8 {
        match (self.counts.error, self.counts.gate_failed) {
            (0, 0) => 0,
            (0, _) => 1,
            _ => 2,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use serde_json::Value;

    pub(crate) fn result(name: &str, status: Status) -> LogResult {
        LogResult {
            error: (status == Status::Error).then(|| format!("{name}: broken")),
            gates_failed: Vec::new(),
            input: format!("{name}.mcap"),
            name: name.to_string(),
            output: (status != Status::Error).then(|| format!("out/{name}.corrected.mcap")),
            report: (status != Status::Error).then(|| serde_json::json!({"epochs": 3})),
            status,
            up_to_date: false,
            wall_time_s: 0.25,
        }
    }

    #[test]
    fn the_summary_is_sorted_counted_and_reads_back() {
        let s = Summary::new(
            vec![
                (result("b", Status::Error), None),
                (result("a", Status::Ok), None),
                (result("c", Status::GateFailed), None),
            ],
            Some(Shard { index: 1, count: 3 }),
        );
        assert_eq!(
            s.counts,
            Counts {
                error: 1,
                gate_failed: 1,
                ok: 1
            }
        );
        assert_eq!(s.exit_code(), 2);
        let text = s.text();
        let v: Value = serde_json::from_str(&text).unwrap();
        let names: Vec<&str> = v["logs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| l["name"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["a", "b", "c"]);
        assert_eq!(v["shard"], serde_json::json!({"count": 3, "index": 1}));
        assert_eq!(v["version"], dgkf_engine::VERSION);
        // Each entry reads back as the typed result it was written from.
        let back: LogResult = serde_json::from_value(v["logs"][1].clone()).unwrap();
        assert_eq!(back, result("b", Status::Error));
        // Keys sorted at every level, as the summary has always been written.
        let keys: Vec<&String> = v.as_object().unwrap().keys().collect();
        assert_eq!(keys, ["counts", "logs", "shard", "version"]);
        assert!(text.find("\"error\"").unwrap() < text.find("\"wall_time_s\"").unwrap());
        let none = Summary::new(Vec::new(), None);
        assert!(none.text().contains("\"logs\": []"), "{}", none.text());
        assert_eq!(none.exit_code(), 0);
        let gate = Summary::new(vec![(result("c", Status::GateFailed), None)], None);
        assert_eq!(gate.exit_code(), 1);
    }

    #[test]
    fn a_given_text_is_written_as_it_is() {
        let exact = "{\"name\": \"a\", \"wall_time_s\": 0.30000000000000004}";
        let s = Summary::new(vec![(result("a", Status::Ok), Some(exact.into()))], None);
        assert!(s.text().contains(exact), "{}", s.text());
        let mut out = Vec::new();
        s.write(None, None, &mut out).unwrap();
        assert_eq!(String::from_utf8(out).unwrap(), s.text());
    }
}
