//! `dgkf batch` end to end (issue 15): many logs in one call, one output and report each, a
//! summary and JUnit XML that name the broken files, the exit status a CI system reads.

mod common;
use common::*;

use std::path::Path;

fn summary(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The batch: the four paper scenarios × 5 seeds, the shipped sample, the real drive
/// and two broken files (truncated, garbage) in one call give 22 reports and exit 2, the two
/// broken files named in the summary, the JUnit XML and on stderr; the same logs with a gate
/// that exactly one of them fails give exit 1 and name that log.
#[test]
fn a_batch_reports_every_log_and_names_the_broken_ones() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = dir.path().join("logs");
    for scenario in [
        "paper-basic",
        "paper-compensated",
        "paper-drift-2degh",
        "paper-turns",
    ] {
        for seed in 1..=5 {
            simulate_to(
                &inputs.join(scenario).join(format!("seed{seed}.mcap")),
                scenario,
                seed,
            );
        }
    }
    let sample = root().join("data/sample.mcap");
    std::fs::copy(&sample, inputs.join("sample.mcap")).unwrap();
    let bytes = std::fs::read(&sample).unwrap();
    std::fs::write(inputs.join("truncated.mcap"), &bytes[..bytes.len() / 3]).unwrap();
    std::fs::write(
        inputs.join("garbage.mcap"),
        b"this is not an MCAP file at all",
    )
    .unwrap();
    let drive = shared().join("data/drive_0708.mcap");
    let out = dir.path().join("out");
    let junit = dir.path().join("junit.xml");
    let run = dgkf(&[
        "batch",
        inputs.to_str().unwrap(),
        drive.to_str().unwrap(),
        "--recursive",
        "--out-dir",
        out.to_str().unwrap(),
        "--junit",
        junit.to_str().unwrap(),
        "--jobs",
        "2",
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{stderr}");
    let s = summary(&out.join("summary.json"));
    assert_eq!(
        s["counts"],
        serde_json::json!({"ok": 22, "gate_failed": 0, "error": 2}),
        "{stderr}"
    );
    let logs = s["logs"].as_array().unwrap();
    assert_eq!(logs.len(), 24);
    let reports = logs
        .iter()
        .filter_map(|l| l["output"].as_str())
        .filter(|o| Path::new(&o.replace(".corrected.mcap", ".report.json")).exists())
        .count();
    assert_eq!(reports, 22);
    for broken in ["truncated", "garbage"] {
        let log = logs
            .iter()
            .find(|l| {
                l["input"]
                    .as_str()
                    .unwrap()
                    .ends_with(&format!("{broken}.mcap"))
            })
            .unwrap();
        assert_eq!(log["status"], "error", "{log}");
        let error = log["error"].as_str().unwrap();
        assert!(error.contains(&format!("{broken}.mcap")), "{error}");
        assert!(stderr.contains(error), "{stderr}");
        // No output is left for a log that could not be processed, nor named.
        assert!(log["output"].is_null(), "{log}");
        assert!(!out.join(format!("{broken}.corrected.mcap")).exists());
    }
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert!(
        xml.contains("tests=\"24\" failures=\"0\" errors=\"2\""),
        "{xml}"
    );
    assert_eq!(xml.matches("<testcase ").count(), 24);
    assert_eq!(xml.matches("<error ").count(), 2);
    // Each log's summary carries its report: the simulated ones their truth metrics.
    let paper = logs
        .iter()
        .find(|l| l["name"].as_str().unwrap().ends_with("paper-turns/seed3"))
        .unwrap();
    assert!(
        paper["report"]["truth"]["forward"]["rms_arcmin"]
            .as_f64()
            .is_some(),
        "{paper}"
    );

    // A gate exactly one log fails: the final heading sigma between the largest and the next.
    let mut sigmas: Vec<(f64, String)> = logs
        .iter()
        .filter(|l| l["status"] == "ok")
        .map(|l| {
            (
                l["report"]["final"]["gamma_sigma_arcmin"].as_f64().unwrap() / 60.0,
                l["input"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    sigmas.sort_by(|a, b| b.0.total_cmp(&a.0));
    assert!(sigmas[0].0 > sigmas[1].0, "{sigmas:?}");
    let threshold = format!("{}", 0.5 * (sigmas[0].0 + sigmas[1].0));
    std::fs::remove_file(inputs.join("truncated.mcap")).unwrap();
    std::fs::remove_file(inputs.join("garbage.mcap")).unwrap();
    let out2 = dir.path().join("out2");
    let run = dgkf(&[
        "batch",
        inputs.to_str().unwrap(),
        drive.to_str().unwrap(),
        "--recursive",
        "--out-dir",
        out2.to_str().unwrap(),
        "--max-heading-sigma-deg",
        &threshold,
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{stderr}");
    let s = summary(&out2.join("summary.json"));
    assert_eq!(
        s["counts"],
        serde_json::json!({"ok": 21, "gate_failed": 1, "error": 0}),
        "{stderr}"
    );
    let failed = s["logs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|l| l["status"] == "gate_failed")
        .unwrap();
    assert_eq!(failed["input"].as_str().unwrap(), sigmas[0].1);
    assert!(
        stderr.contains(&format!(
            "gate failed: {}: max-heading-sigma-deg",
            sigmas[0].1
        )),
        "{stderr}"
    );
}

/// Bad flags and inputs are usage errors (exit 2) before anything runs.
#[test]
fn batch_usage_errors_are_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let batch_fails = |input: &Path, extra: &[&str]| {
        let mut args = vec![
            "batch",
            input.to_str().unwrap(),
            "--out-dir",
            out.to_str().unwrap(),
        ];
        args.extend(extra);
        dgkf_fails(&args, 2)
    };
    let e = batch_fails(&dir.path().join("missing.mcap"), &[]);
    assert!(e.contains("missing.mcap: no such file or folder"), "{e}");
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = batch_fails(&empty, &[]);
    assert!(e.contains("no .mcap logs"), "{e}");
    let sample = root().join("data/sample.mcap");
    let e = batch_fails(&sample, &["--min-measured-fraction", "-1"]);
    assert!(
        e.contains("--min-measured-fraction must be within 0..1"),
        "{e}"
    );
}

/// The summary without what differs from run to run (wall time, peak memory).
fn comparable(mut s: serde_json::Value) -> serde_json::Value {
    for l in s["logs"].as_array_mut().unwrap() {
        l["wall_time_s"] = serde_json::Value::Null;
        if let Some(r) = l["report"].as_object_mut() {
            r.remove("peak_rss_kb");
        }
    }
    s
}

/// Shards: for N = 1, 2, 3, 7 the shards' summaries merged (`dgkf batch merge`) equal the
/// unsharded batch's summary, wall times and peak memory aside; the merged JUnit XML has one
/// case per log; a missing or repeated shard is refused.
#[test]
fn sharded_batches_merge_to_the_unsharded_summary() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = dir.path().join("logs");
    for scenario in ["paper-basic", "paper-turns"] {
        for seed in 1..=4 {
            simulate_to(
                &inputs.join(scenario).join(format!("{seed}.mcap")),
                scenario,
                seed,
            );
        }
    }
    std::fs::write(inputs.join("broken.mcap"), b"not an mcap").unwrap();
    let out = dir.path().join("out");
    let batch = |extra: &[&str]| {
        let mut args = vec![
            "batch",
            inputs.to_str().unwrap(),
            "--recursive",
            "--out-dir",
            out.to_str().unwrap(),
            "--max-truth-rms-arcmin",
            "4",
        ];
        args.extend(extra);
        dgkf(&args)
    };
    let full = dir.path().join("full.json");
    let run = batch(&["--summary", full.to_str().unwrap()]);
    assert_eq!(
        run.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let full = comparable(summary(&full));
    assert_eq!(full["logs"].as_array().unwrap().len(), 9);
    for n in [1, 2, 3, 7] {
        let mut parts = Vec::new();
        for i in 0..n {
            let part = dir.path().join(format!("shard-{i}-of-{n}.json"));
            let shard = format!("{i}/{n}");
            // --force: the same outputs again, not reused from the run before.
            let run = batch(&[
                "--shard",
                &shard,
                "--summary",
                part.to_str().unwrap(),
                "--force",
            ]);
            assert!(run.status.code().is_some_and(|c| c <= 2), "{run:?}");
            parts.push(part);
        }
        let merged = dir.path().join(format!("merged-{n}.json"));
        let junit = dir.path().join(format!("merged-{n}.xml"));
        let mut args = vec!["batch", "merge"];
        args.extend(parts.iter().map(|p| p.to_str().unwrap()));
        args.extend([
            "--summary",
            merged.to_str().unwrap(),
            "--junit",
            junit.to_str().unwrap(),
        ]);
        let run = dgkf(&args);
        // The broken log: exit 2, as the unsharded batch.
        assert_eq!(
            run.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        assert_eq!(comparable(summary(&merged)), full, "N = {n}");
        let xml = std::fs::read_to_string(&junit).unwrap();
        assert_eq!(xml.matches("<testcase ").count(), 9, "{xml}");
        if n == 3 {
            let mut args = vec!["batch", "merge"];
            args.extend(parts[..2].iter().map(|p| p.to_str().unwrap()));
            let e = dgkf_fails(&args, 2);
            assert!(e.contains("shard(s) 2/3 missing"), "{e}");
            let p0 = parts[0].to_str().unwrap();
            let e = dgkf_fails(&["batch", "merge", p0, p0], 2);
            assert!(e.contains("shard 0/3 twice"), "{e}");
        }
    }
}

/// A rerun reuses the logs whose output is up to date (newer than the input, same dgkf
/// version, configuration and smoothing) and makes the others again; `--force` makes all.
#[test]
fn a_rerun_makes_only_what_is_out_of_date() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = dir.path().join("logs");
    for seed in [1, 2] {
        simulate_to(&inputs.join(format!("{seed}.mcap")), "paper-basic", seed);
    }
    let out = dir.path().join("out");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "batch",
            inputs.to_str().unwrap(),
            "--out-dir",
            out.to_str().unwrap(),
        ];
        args.extend(extra);
        let stderr = dgkf_ok(&args);
        let s = summary(&out.join("summary.json"));
        let reused: Vec<bool> = s["logs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| l["up_to_date"].as_bool().unwrap())
            .collect();
        (reused, stderr)
    };
    assert_eq!(run(&[]).0, [false, false]);
    let modified = |name: &str| {
        std::fs::metadata(out.join(name))
            .unwrap()
            .modified()
            .unwrap()
    };
    let before = modified("1.corrected.mcap");
    let (reused, stderr) = run(&[]);
    assert_eq!(reused, [true, true], "{stderr}");
    assert!(stderr.contains("1 ok (up to date)"), "{stderr}");
    assert_eq!(modified("1.corrected.mcap"), before);
    // A newer input is made again, the other reused; its report still counts in the summary.
    std::thread::sleep(std::time::Duration::from_millis(20));
    let log = inputs.join("2.mcap");
    std::fs::write(&log, std::fs::read(&log).unwrap()).unwrap();
    assert_eq!(run(&[]).0, [true, false]);
    // Another configuration or smoothing: every log again; --force: every log again.
    assert_eq!(run(&["--smooth"]).0, [false, false]);
    assert_eq!(run(&["--smooth"]).0, [true, true]);
    assert_eq!(run(&["--smooth", "--force"]).0, [false, false]);
    let config = dir.path().join("c.toml");
    std::fs::write(&config, "[gnss]\ngate_sigma = 4.0\n").unwrap();
    assert_eq!(
        run(&["--smooth", "--config", config.to_str().unwrap()]).0,
        [false, false]
    );
    let s = summary(&out.join("summary.json"));
    assert!(s["logs"][0]["report"]["config"]
        .as_str()
        .unwrap()
        .contains("gate_sigma = 4.0"));
}

/// On a terminal the batch draws one bar over the logs (done / all, the logs in flight) and
/// prints each finished log's line above it; the single-log bars stay hidden. The terminal is
/// `script`'s pseudo-terminal (util-linux, in every Debian system).
#[test]
fn a_batch_on_a_terminal_shows_one_bar_over_the_logs() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = dir.path().join("logs");
    for seed in 1..=3 {
        simulate_to(&inputs.join(format!("s{seed}.mcap")), "paper-basic", seed);
    }
    std::fs::write(inputs.join("garbage.mcap"), b"not an MCAP file").unwrap();
    let out = dir.path().join("out");
    let command = format!(
        "{} batch {} --out-dir {} --jobs 2",
        env!("CARGO_BIN_EXE_dgkf"),
        inputs.display(),
        out.display()
    );
    let run = std::process::Command::new("script")
        .args(["-qec", &command, "/dev/null"])
        .output()
        .expect("script (util-linux) runs");
    let tty = String::from_utf8_lossy(&run.stdout);
    assert_eq!(run.status.code(), Some(2), "{tty}");
    assert!(tty.contains("dgkf batch ["), "{tty}");
    assert!(tty.contains("/4 logs"), "{tty}");
    assert!(tty.contains("4/4 logs"), "{tty}");
    for name in ["s1", "s2", "s3"] {
        assert!(tty.contains(&format!("] {name} ok (")), "{tty}");
    }
    assert!(tty.contains("] garbage error"), "{tty}");
    // No single-log bar ("dgkf: reading NAME").
    assert!(!tty.contains("dgkf: reading"), "{tty}");
    // Without a terminal: the lines only.
    let plain = dgkf(&[
        "batch",
        inputs.to_str().unwrap(),
        "--out-dir",
        out.to_str().unwrap(),
        "--force",
    ]);
    let stderr = String::from_utf8_lossy(&plain.stderr);
    assert!(!stderr.contains("dgkf batch ["), "{stderr}");
    assert!(stderr.contains("] s1 ok ("), "{stderr}");
}

/// `--html`: a QC page per log beside its output and an index page linking them, naming the
/// log that could not be processed; a rerun with nothing out of date leaves the pages alone.
#[test]
fn batch_html_writes_a_page_per_log_and_an_index() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = dir.path().join("logs");
    simulate_to(&inputs.join("paper/seed1.mcap"), "paper-basic", 1);
    std::fs::copy(root().join("data/sample.mcap"), inputs.join("sample.mcap")).unwrap();
    std::fs::write(inputs.join("garbage.mcap"), b"not an MCAP file").unwrap();
    let out = dir.path().join("out");
    let args = [
        "batch",
        inputs.to_str().unwrap(),
        "--recursive",
        "--out-dir",
        out.to_str().unwrap(),
        "--html",
    ];
    let run = dgkf(&args);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{stderr}");
    let index = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(index.contains("2 of 3 logs passed"), "{index}");
    for page in ["paper/seed1.html", "sample.html"] {
        assert!(index.contains(&format!("<a href=\"./{page}\">")), "{index}");
        let html = std::fs::read_to_string(out.join(page)).unwrap();
        assert_eq!(html.matches("<figure id=\"fig-").count(), 7, "{page}");
    }
    assert!(!out.join("garbage.html").exists());
    assert!(index.contains("garbage.mcap: not an MCAP file"), "{index}");
    assert!(
        index.contains("ok: 1200 epochs (0 coasted, 1 rejected)"),
        "{index}"
    );
    // A rerun: nothing out of date, so no page is made again.
    let made = std::fs::metadata(out.join("sample.html"))
        .unwrap()
        .modified()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    let run = dgkf(&args);
    assert_eq!(run.status.code(), Some(2));
    let again = std::fs::metadata(out.join("sample.html"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(made, again);
    let index = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(index.contains("2 of 3 logs passed"), "{index}");
}
