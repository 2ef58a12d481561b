//! What docs/usage.md quotes of the binary is what the binary prints (issue 16: quoted error
//! messages listed fewer choices than the binary printed, summary lines were from older code).
//! Each case makes the files a quoted example names, runs the command in a folder holding them
//! (the messages name files as given) and requires its one stderr line, verbatim, in the docs.

mod common;
use common::*;

use std::path::Path;

/// Runs `dgkf ARGS` in `dir`; its stderr's first line.
fn line_in(dir: &Path, args: &[&str]) -> String {
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_dgkf"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run dgkf");
    let stderr = String::from_utf8_lossy(&run.stderr).into_owned();
    stderr.lines().next().unwrap_or_default().to_string()
}

#[test]
fn usage_quotes_the_binary() {
    let usage = std::fs::read_to_string(root().join("docs/usage.md")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let sample = std::fs::read(root().join("data/sample.mcap")).unwrap();
    std::fs::write(dir.path().join("sample.mcap"), &sample).unwrap();
    std::fs::write(dir.path().join("in.mcap"), &sample).unwrap();
    std::fs::write(dir.path().join("truncated.mcap"), &sample[..200_000]).unwrap();
    std::fs::write(dir.path().join("notes.mcap"), "meeting notes\n").unwrap();
    // The configuration files of the "Configuration and usage" and "Numbers the analysis
    // cannot use" examples, as their comments and messages describe them.
    for (name, text) in [
        ("bad.toml", "[gnss]\ngate_sigmas = 3.0\n"),
        ("neg.toml", "[gnss]\ngate_sigma = -1\n"),
        ("ins.toml", "[model]\nkind = \"ins\"\n"),
        ("kind.toml", "[model]\nkind = \"dg10\"\n"),
        ("tiny-radius.toml", "[model]\nearth_radius_m = 1e-308\n"),
        (
            "neg-prior.toml",
            "[gyro]\nx_systematic_sigma0_deg_h = -2.0\n",
        ),
        (
            "lever4.toml",
            "[gnss]\nantenna_lever_arm_m = [1.0, 0.5, 1.2, 7.0]\n",
        ),
    ] {
        std::fs::write(dir.path().join(name), text).unwrap();
    }
    let cases: [&[&str]; 12] = [
        &["process", "notes.mcap"],
        &["process", "truncated.mcap"],
        &["process", "sample.mcap", "--config", "ins.toml"],
        &["process", "sample.mcap", "--config", "bad.toml"],
        &["process", "sample.mcap", "--config", "neg.toml"],
        &["process", "sample.mcap", "--config", "kind.toml"],
        &["simulate", "--scenario", "nope", "-o", "x.mcap"],
        &["observability", "--heading-deg", "nan"],
        &["observability", "--config", "tiny-radius.toml"],
        &["process", "sample.mcap", "--config", "neg-prior.toml"],
        &["process", "sample.mcap", "--config", "lever4.toml"],
        &["process", "in.mcap", "-o", "./in.mcap"],
    ];
    let mut stale = Vec::new();
    for args in cases {
        let line = line_in(dir.path(), args);
        assert!(line.starts_with("dgkf: error: "), "{args:?}: {line}");
        // A whole line of the docs, not a part of one.
        if !usage.lines().any(|l| l == line) {
            stale.push(format!("dgkf {}\n  prints: {line}", args.join(" ")));
        }
    }
    // The real drive's summary line (usage.md, "Troubleshooting").
    let drive = shared().join("data/drive_0708.mcap");
    let args = [
        "process",
        drive.to_str().unwrap(),
        "--smooth",
        "-o",
        "drive.mcap",
    ];
    let line = line_in(dir.path(), &args);
    assert!(
        line.starts_with("dgkf: ") && line.contains(" epochs ("),
        "{line}"
    );
    if !usage.lines().any(|l| l == line) {
        stale.push(format!("dgkf {}\n  prints: {line}", args.join(" ")));
    }
    assert!(
        stale.is_empty(),
        "docs/usage.md does not quote these as the binary prints them:\n{}",
        stale.join("\n")
    );
}
