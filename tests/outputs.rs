//! Outputs never destroy data (issue 14, "Never lose data"): an output or report that is the
//! input under another spelling, a hard link, the output itself, a symlink or a special file is
//! refused before anything is read (exit 2, nothing changed); a report that cannot be written
//! leaves no output MCAP; a signal removes the unfinished outputs and exits 128 + the signal.

mod common;
use common::*;

use std::path::{Path, PathBuf};
use std::process::Command;

/// The shipped sample copied into `dir` as `in.mcap`.
fn input_in(dir: &Path) -> PathBuf {
    let input = dir.join("in.mcap");
    std::fs::copy(root().join("data/sample.mcap"), &input).unwrap();
    input
}

/// Runs `dgkf process` in `dir` and returns (exit code, stderr).
fn process_in(dir: &Path, args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_dgkf"))
        .current_dir(dir)
        .arg("process")
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn outputs_that_name_the_input_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let input = input_in(d);
    let before = std::fs::read(&input).unwrap();
    std::fs::create_dir(d.join("sub")).unwrap();
    std::fs::hard_link(&input, d.join("link.mcap")).unwrap();
    for args in [
        // Another spelling of the input's path.
        &["in.mcap", "-o", "./in.mcap"][..],
        &["in.mcap", "-o", "sub/../in.mcap"],
        &["./sub/../in.mcap", "-o", "in.mcap"],
        // A hard link is the same file.
        &["in.mcap", "-o", "link.mcap"],
        // The report naming the input, or the output.
        &["in.mcap", "-o", "out.mcap", "--report", "./in.mcap"],
        &["in.mcap", "-o", "out.mcap", "--report", "out.mcap"],
        &["in.mcap", "-o", "out.mcap", "--report", "sub/../out.mcap"],
    ] {
        let (code, err) = process_in(d, args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(
            err.starts_with("dgkf: error: refusing to write")
                && (err.contains("is the input") || err.contains("is the output MCAP")),
            "{args:?}: {err}"
        );
        assert_eq!(err.lines().count(), 1, "{err}");
        assert_eq!(std::fs::read(&input).unwrap(), before, "{args:?}");
        assert_eq!(names(d), ["in.mcap", "link.mcap", "sub"], "{args:?}");
    }
    // A different file of the same name elsewhere is fine.
    let (code, err) = process_in(d, &["in.mcap", "-o", "sub/in.mcap", "--report", "r.json"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(d.join("sub/in.mcap").exists() && d.join("r.json").exists());
}

#[test]
fn symlinks_and_special_files_are_refused_as_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    input_in(d);
    std::fs::write(d.join("keep.mcap"), b"keep").unwrap();
    std::os::unix::fs::symlink("keep.mcap", d.join("alias.mcap")).unwrap();
    for (args, why) in [
        (&["in.mcap", "-o", "/dev/null"][..], "is not a regular file"),
        (&["in.mcap", "-o", "sub"], "is not a regular file"),
        (&["in.mcap", "-o", "alias.mcap"], "is a symbolic link"),
        (
            &["in.mcap", "-o", "out.mcap", "--report", "alias.mcap"],
            "is a symbolic link",
        ),
    ] {
        std::fs::create_dir_all(d.join("sub")).unwrap();
        let (code, err) = process_in(d, args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(err.contains(why), "{args:?}: {err}");
    }
    assert_eq!(std::fs::read(d.join("keep.mcap")).unwrap(), b"keep");
    assert!(std::fs::symlink_metadata(d.join("alias.mcap"))
        .unwrap()
        .file_type()
        .is_symlink());
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::metadata("/dev/null")
        .unwrap()
        .file_type()
        .is_char_device());
    assert_eq!(names(d), ["alias.mcap", "in.mcap", "keep.mcap", "sub"]);
}

#[test]
fn a_report_that_cannot_be_written_leaves_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    input_in(d);
    let (code, err) = process_in(
        d,
        &[
            "in.mcap",
            "-o",
            "out.mcap",
            "--report",
            "missing/r.json",
            "--smooth",
        ],
    );
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.starts_with("dgkf: error: missing/r.json") && err.contains("No such file"),
        "{err}"
    );
    assert_eq!(names(d), ["in.mcap"]);
}

/// A log long enough that a run is still going when the signal comes (the test waits for the
/// output's temporary file to appear first).
fn long_log(dir: &Path) -> PathBuf {
    let input = dir.join("long.mcap");
    let sc = dgkf_sim::Scenario {
        duration_s: 3600.0,
        gnss_outlier_every: 0,
        gnss_outages: vec![],
        ..dgkf_sim::Scenario::built_in("reference").unwrap()
    };
    dgkf_sim::simulate(&sc, 3, &input).unwrap();
    input
}

#[test]
fn a_signal_removes_the_unfinished_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let input = long_log(d);
    for (signal, code) in [("TERM", 143), ("INT", 130), ("HUP", 129)] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_dgkf"))
            .current_dir(d)
            .args(["process", "long.mcap", "-o", "out.mcap", "--smooth"])
            .args(["--report", "out.json"])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // Wait until the run is under way: both outputs exist under temporary names.
        let started = std::time::Instant::now();
        while names(d).iter().filter(|n| n.ends_with(".tmp")).count() < 2 {
            assert!(
                child.try_wait().unwrap().is_none(),
                "the run ended before the signal: make the log longer"
            );
            assert!(started.elapsed().as_secs() < 60, "no temporary outputs");
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        let pid = child.id().to_string();
        let sent = Command::new("kill")
            .args([&format!("-{signal}"), &pid])
            .status()
            .unwrap();
        assert!(sent.success());
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(code), "SIG{signal}: {err}");
        assert!(err.contains("unfinished output file(s) removed"), "{err}");
        assert_eq!(names(d), ["long.mcap"], "SIG{signal}: {err}");
    }
    assert!(input.exists());
}

/// A temporary folder that cannot take the smoother's tape is named, with TMPDIR, before the
/// run starts (before: "smoother storage: No such file or directory" at some epoch); the
/// report gives the tape file's largest size; without --smooth no temporary file is needed.
#[test]
fn a_missing_tmpdir_is_named_and_the_tape_size_reported() {
    let dir = tempfile::tempdir().unwrap();
    let sample = root().join("data/sample.mcap");
    let out = dir.path().join("out.mcap");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_dgkf"))
        .args([
            "process",
            sample.to_str().unwrap(),
            "--smooth",
            "-o",
            out.to_str().unwrap(),
        ])
        .env("TMPDIR", dir.path().join("missing"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("the smoother's temporary file cannot be made in")
            && err.contains(
                "missing (the system temporary folder; TMPDIR sets it): No such file or directory"
            )
            && err.lines().count() == 1,
        "{err}"
    );
    assert!(!out.exists());
    let r = process(&sample, &out, &["--smooth"]);
    // 1200 epochs of dg9 fit in the 8 MB kept in memory.
    assert_eq!(r["smoother_temp_file_bytes"], 0, "{r}");
    let r = process(&sample, &out, &[]);
    assert!(r.get("smoother_temp_file_bytes").is_none(), "{r}");
}
