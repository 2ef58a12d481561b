//! `batch merge`: the summaries of a sharded batch joined into one, each log once, every shard
//! of one batch once; each log's entry copied as its shard wrote it, so that the merge equals
//! the unsharded summary byte for byte (wall times and peak memory aside).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde_json::value::RawValue;
use serde_json::Value;

use crate::error::BatchError;
use crate::files::{check_side_file, resolved};
use crate::result::LogResult;
use crate::summary::Summary;

/// Merges the shards' summaries `paths`, after checking that the merged summary and JUnit
/// XML may be written at `summary` and `junit` (none: not written).
pub fn merge(
    paths: &[PathBuf],
    summary: Option<&Path>,
    junit: Option<&Path>,
) -> Result<Summary, BatchError> {
    let mut logs = Vec::new();
    let mut shards = BTreeMap::new();
    let mut names = BTreeMap::new();
    for path in paths {
        let text = std::fs::read_to_string(path).map_err(|source| BatchError::ReadSummary {
            path: path.clone(),
            source,
        })?;
        let not_summary = |detail: String| BatchError::NotSummary {
            path: path.clone(),
            detail,
        };
        let top: BTreeMap<String, Box<RawValue>> =
            serde_json::from_str(&text).map_err(|e| not_summary(e.to_string()))?;
        let these: Vec<Box<RawValue>> = top
            .get("logs")
            .ok_or_else(|| not_summary("no `logs` list".to_string()))
            .and_then(|l| serde_json::from_str(l.get()).map_err(|e| not_summary(e.to_string())))?;
        // The shard from its own text: the logs are read one by one below, not all at once.
        let shard: Value = top
            .get("shard")
            .map_or(Ok(Value::Null), |r| serde_json::from_str(r.get()))
            .map_err(|e| not_summary(e.to_string()))?;
        let shard = (shard["index"].as_u64(), shard["count"].as_u64());
        if let (Some(i), Some(n)) = shard {
            if let Some(other) = shards.insert((i, n), path.clone()) {
                return Err(BatchError::Shards(format!(
                    "shard {i}/{n} twice: {} and {}",
                    other.display(),
                    path.display()
                )));
            }
        } else {
            shards.insert((0, 1), path.clone());
        }
        for raw in these {
            let l: Value =
                serde_json::from_str(raw.get()).map_err(|e| not_summary(e.to_string()))?;
            let Some(name) = l["name"].as_str().map(str::to_string) else {
                return Err(not_summary("a log without a `name`".to_string()));
            };
            if let Some(other) = names.insert(name.clone(), path.clone()) {
                return Err(BatchError::Shards(format!(
                    "log `{name}` is in two summaries: {} and {}",
                    other.display(),
                    path.display()
                )));
            }
            let log: LogResult =
                serde_json::from_value(l).map_err(|e| not_summary(format!("log `{name}`: {e}")))?;
            logs.push((log, Some(raw.get().to_string())));
        }
    }
    // Every shard of one batch: the same N, each index once.
    let counts: BTreeSet<u64> = shards.keys().map(|k| k.1).collect();
    if counts.len() > 1 {
        return Err(BatchError::Shards(format!(
            "the summaries are shards of different splits (N = {counts:?})"
        )));
    }
    let n = counts.into_iter().next().unwrap_or(1);
    let missing: Vec<String> = (0..n)
        .filter(|i| !shards.contains_key(&(*i, n)))
        .map(|i| format!("{i}/{n}"))
        .collect();
    if !missing.is_empty() {
        return Err(BatchError::Shards(format!(
            "shard(s) {} missing from the summaries",
            missing.join(", ")
        )));
    }
    let mut taken: Vec<PathBuf> = paths.iter().map(|p| resolved(p)).collect();
    if let Some(p) = summary {
        check_side_file("--summary", p, &taken)?;
        taken.push(resolved(p));
    }
    if let Some(p) = junit {
        check_side_file("--junit", p, &taken)?;
    }
    Ok(Summary::new(logs, None))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::result::Status;
    use crate::shard::Shard;
    use crate::summary::tests::result;

    /// Writes the summary of `names` as shard `shard` into `dir`.
    fn shard_file(dir: &Path, names: &[&str], shard: Option<Shard>) -> PathBuf {
        let logs = names
            .iter()
            .map(|n| (result(n, Status::Ok), None))
            .collect();
        let s = Summary::new(logs, shard);
        let path = dir.join(format!("{}.json", names.join("-")));
        std::fs::write(&path, s.text()).unwrap();
        path
    }

    #[test]
    fn shards_merge_to_the_whole_and_refuse_a_bad_set() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let whole = Summary::new(
            ["a", "b", "c"]
                .iter()
                .map(|n| (result(n, Status::Ok), None))
                .collect(),
            None,
        );
        let s0 = shard_file(d, &["c", "a"], Some(Shard { index: 0, count: 2 }));
        let s1 = shard_file(d, &["b"], Some(Shard { index: 1, count: 2 }));
        let merged = merge(&[s1.clone(), s0.clone()], None, None).unwrap();
        assert_eq!(merged.text(), whole.text());
        // An entry's text is copied, not parsed and written again.
        let exact = std::fs::read_to_string(&s1)
            .unwrap()
            .replace("0.25", "0.2500000000000000000001");
        std::fs::write(&s1, &exact).unwrap();
        let merged = merge(&[s0.clone(), s1.clone()], None, None).unwrap();
        assert!(merged.text().contains("0.2500000000000000000001"));
        let err = |paths: &[PathBuf]| merge(paths, None, None).unwrap_err().to_string();
        assert!(err(std::slice::from_ref(&s0)).contains("shard(s) 1/2 missing"));
        assert!(err(&[s0.clone(), s0.clone()]).contains("shard 0/2 twice"));
        let other = shard_file(d, &["x"], Some(Shard { index: 1, count: 3 }));
        assert!(err(&[s0.clone(), other]).contains("different splits"));
        let again = shard_file(d, &["b", "z"], Some(Shard { index: 0, count: 2 }));
        assert!(err(&[again, s1.clone()]).contains("log `b` is in two summaries"));
        std::fs::write(d.join("bad.json"), "{\"counts\": {}}").unwrap();
        assert!(err(&[d.join("bad.json")]).contains("no `logs` list"));
        std::fs::write(d.join("bad.json"), "{\"logs\": [{\"status\": \"ok\"}]}").unwrap();
        assert!(err(&[d.join("bad.json")]).contains("a log without a `name`"));
        assert!(err(&[d.join("missing.json")]).contains("cannot read the summary"));
        // An entry of an older summary (no `up_to_date`, `gates_failed` or `wall_time_s`).
        std::fs::write(
            d.join("old.json"),
            "{\"logs\": [{\"name\": \"o\", \"status\": \"ok\", \"output\": null}]}",
        )
        .unwrap();
        let old = merge(&[d.join("old.json")], None, None).unwrap();
        assert_eq!(old.logs[0].name, "o");
        assert!(!old.logs[0].up_to_date);
        // The merged summary may not overwrite a shard's.
        let e = merge(&[s0.clone(), s1.clone()], Some(&s0), None).unwrap_err();
        assert!(e.to_string().contains("an input or an output"), "{e}");
    }
}
