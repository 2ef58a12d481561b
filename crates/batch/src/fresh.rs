//! Freshness: a log whose output and report an earlier run of the same dgkf version made from
//! the same input and configuration is not processed again (`--force` does).

use std::path::Path;

use serde_json::Value;

/// The report of an earlier run of this log when its output is up to date: the output and
/// report newer than the input, written by this dgkf version for an input of the same size
/// with the same configuration and smoothing (the report records them, as the output's `dgkf`
/// metadata does). An input replaced by one of the same size and an older time (`cp -p`) is
/// not noticed: `--force`.
pub fn up_to_date(
    input: &Path,
    output: &Path,
    report: &Path,
    config_toml: &str,
    smooth: bool,
) -> Option<Value> {
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let made = modified(input)?;
    // Strictly newer: a file written in the same clock tick as the input may predate it.
    if modified(output)? <= made || modified(report)? <= made {
        return None;
    }
    let bytes = std::fs::metadata(input).ok()?.len();
    let r: Value = serde_json::from_str(&std::fs::read_to_string(report).ok()?).ok()?;
    let same = r["version"] == dgkf_engine::VERSION
        && r["input_bytes"] == bytes
        && r["config"] == config_toml
        && r["smoothed"] == smooth
        && r["output"] == output.display().to_string()
        && r["input"] == input.display().to_string();
    same.then_some(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, SystemTime};

    fn touch(path: &Path, at: SystemTime) {
        let f = std::fs::File::options().write(true).open(path).unwrap();
        f.set_modified(at).unwrap();
    }

    #[test]
    fn only_a_matching_newer_report_is_up_to_date() {
        let dir = tempfile::tempdir().unwrap();
        let (input, output, report) = (
            dir.path().join("in.mcap"),
            dir.path().join("in.corrected.mcap"),
            dir.path().join("in.report.json"),
        );
        std::fs::write(&input, b"12345").unwrap();
        std::fs::write(&output, b"out").unwrap();
        let write_report = |version: &str, smoothed: bool| {
            let r = serde_json::json!({
                "version": version, "input_bytes": 5, "config": "[model]\n",
                "smoothed": smoothed, "output": output.display().to_string(),
                "input": input.display().to_string(),
            });
            std::fs::write(&report, r.to_string()).unwrap();
        };
        write_report(dgkf_engine::VERSION, true);
        let t0 = SystemTime::now() - Duration::from_secs(100);
        touch(&input, t0);
        touch(&output, t0 + Duration::from_secs(10));
        touch(&report, t0 + Duration::from_secs(10));
        assert!(up_to_date(&input, &output, &report, "[model]\n", true).is_some());
        // Another configuration or smoothing: made again.
        assert!(up_to_date(&input, &output, &report, "[gnss]\n", true).is_none());
        assert!(up_to_date(&input, &output, &report, "[model]\n", false).is_none());
        // Another version's report.
        write_report("0.0.0-other", true);
        touch(&report, t0 + Duration::from_secs(10));
        assert!(up_to_date(&input, &output, &report, "[model]\n", true).is_none());
        write_report(dgkf_engine::VERSION, true);
        // The input newer than the output, or the same tick: made again.
        touch(&report, t0 + Duration::from_secs(10));
        touch(&input, t0 + Duration::from_secs(10));
        assert!(up_to_date(&input, &output, &report, "[model]\n", true).is_none());
        touch(&input, t0);
        assert!(up_to_date(&input, &output, &report, "[model]\n", true).is_some());
        // An input of another size.
        std::fs::write(&input, b"123456").unwrap();
        touch(&input, t0);
        assert!(up_to_date(&input, &output, &report, "[model]\n", true).is_none());
        // No output: made again.
        std::fs::write(&input, b"12345").unwrap();
        touch(&input, t0);
        std::fs::remove_file(&output).unwrap();
        assert!(up_to_date(&input, &output, &report, "[model]\n", true).is_none());
    }
}
