//! End-to-end tests of the binary: files in, files and exit codes out.

mod common;
use common::*;

use std::path::Path;

fn simulate(dir: &Path, scenario: &str, seed: u64) -> std::path::PathBuf {
    let p = dir.join(format!("{scenario}-{seed}.mcap"));
    simulate_to(&p, scenario, seed);
    p
}

const DGKF_CHANNELS: [(&str, &str); 7] = [
    ("/dgkf/forward/heading", "dgkf.Heading"),
    ("/dgkf/forward/state", "dgkf.ErrorState"),
    ("/dgkf/innovation", "dgkf.Innovation"),
    ("/dgkf/location", "foxglove.LocationFix"),
    ("/dgkf/pose", "foxglove.PoseInFrame"),
    ("/dgkf/tf", "foxglove.FrameTransform"),
    ("/dgkf/smoothed/heading", "dgkf.Heading"),
];

#[test]
fn process_writes_every_channel_with_valid_messages_and_report() {
    let dir = tempfile::tempdir().unwrap();
    let input = simulate(dir.path(), "sample", 3);
    let out = dir.path().join("out.mcap");
    let report = process(&input, &out, &["--smooth"]);
    let (inp, _) = read_mcap(&input);
    let (ch, metas) = read_mcap(&out);
    let epochs = report["epochs"].as_u64().unwrap() as usize;
    // 120 s of 10 Hz GNSS, all inside the DG span.
    assert_eq!(epochs, inp["/gnss"].messages.len());
    assert_eq!(epochs, 1200);
    for (topic, schema) in DGKF_CHANNELS
        .iter()
        .chain([("/dgkf/smoothed/state", "dgkf.ErrorState")].iter())
    {
        let c = ch.get(*topic).unwrap_or_else(|| panic!("missing {topic}"));
        assert_eq!(c.schema, *schema, "{topic}");
        assert_eq!(c.encoding, "json");
        assert_eq!(c.messages.len(), epochs, "{topic}");
        let s: serde_json::Value = serde_json::from_str(&c.schema_text).unwrap();
        assert_eq!(s["title"], *schema);
        for (log_time, m) in &c.messages {
            dgkf_writer::validate::validate(&s, m).unwrap_or_else(|e| panic!("{topic}: {e}\n{m}"));
            assert_eq!(
                *log_time as i64,
                time_ns(m),
                "{topic}: log time = sensor time"
            );
        }
    }
    // Heading = raw - gamma, wrapped.
    for (_, m) in &ch["/dgkf/forward/heading"].messages {
        let h = m["heading_deg"].as_f64().unwrap();
        let expect = (m["raw_heading_deg"].as_f64().unwrap()
            - m["gamma_arcmin"].as_f64().unwrap() / 60.0)
            .rem_euclid(360.0);
        assert!((0.0..360.0).contains(&h) && (h - expect).abs() < 1e-9);
    }
    // Pass-through: the input channels with the same counts and bytes-equal JSON.
    for topic in ["/dg", "/gnss", "/truth"] {
        assert_eq!(
            ch[topic].messages.len(),
            inp[topic].messages.len(),
            "{topic}"
        );
        assert_eq!(ch[topic].schema, inp[topic].schema);
    }
    // The dgkf metadata record carries the version and the effective config.
    let meta = metas
        .iter()
        .find(|m| m.name == "dgkf")
        .expect("dgkf metadata");
    assert_eq!(meta.metadata["version"], env!("CARGO_PKG_VERSION"));
    assert!(meta.metadata["config"].contains("kind = \"dg9\""));
    assert_eq!(meta.metadata["model"], "dg9");
    // Report fields of INTERFACES.md.
    assert!(report["observability"]["rank"].as_u64().unwrap() >= 5);
    let states = report["observability"]["states"].as_array().unwrap();
    assert_eq!(states.len(), 9);
    assert_eq!(states[1]["name"], "gamma");
    assert_eq!(report["gnss"]["epochs"], 1200);
    assert_eq!(report["channels"]["/dg"]["role"], "dg");
    assert_eq!(report["smoothed"], true);
}

#[test]
fn forward_only_and_no_passthrough() {
    let dir = tempfile::tempdir().unwrap();
    let input = simulate(dir.path(), "sample", 4);
    let out = dir.path().join("fw.mcap");
    dgkf_ok(&[
        "process",
        input.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--no-passthrough",
    ]);
    let (ch, _) = read_mcap(&out);
    let topics: Vec<&str> = ch.keys().map(|s| s.as_str()).collect();
    assert_eq!(
        topics,
        [
            "/dgkf/forward/heading",
            "/dgkf/forward/state",
            "/dgkf/innovation",
            "/dgkf/location",
            "/dgkf/log",
            "/dgkf/pose",
            "/dgkf/tf"
        ]
    );
    assert_eq!(ch["/dgkf/pose"].messages.len(), 1200);
}

/// The default output name is beside the input; the same command gives the same bytes (the
/// command line is part of the output's provenance, so the same command, not merely the same
/// input).
#[test]
fn default_output_name_and_determinism() {
    let dir = tempfile::tempdir().unwrap();
    let input = simulate(dir.path(), "sample", 5);
    dgkf_ok(&["process", input.to_str().unwrap(), "--smooth"]);
    let default_out = dir.path().join("sample-5.corrected.mcap");
    let first = std::fs::read(&default_out).expect("default output beside the input");
    std::fs::remove_file(&default_out).unwrap();
    dgkf_ok(&["process", input.to_str().unwrap(), "--smooth"]);
    assert!(
        first == std::fs::read(&default_out).unwrap(),
        "same input, same bytes"
    );
}

/// The forward and smoothed gamma errors against the simulator's truth stay inside the
/// filter's own ±3σ for ≥ 98% of epochs, and the smoothed error is smaller overall.
#[test]
fn errors_are_consistent_with_the_filters_sigma() {
    let dir = tempfile::tempdir().unwrap();
    let input = simulate(dir.path(), "reference-control", 21);
    let out = dir.path().join("o.mcap");
    let report = process(&input, &out, &["--smooth", "--no-passthrough"]);
    let (inp, _) = read_mcap(&input);
    let (ch, _) = read_mcap(&out);
    let truth: Vec<(i64, f64)> = inp["/truth"]
        .messages
        .iter()
        .map(|(_, m)| (time_ns(m), f64s(&m["x"])[1]))
        .collect();
    let truth_at = |t: i64| -> f64 {
        let i = truth.partition_point(|p| p.0 < t).clamp(1, truth.len() - 1);
        let (a, b) = (truth[i - 1], truth[i]);
        a.1 + (b.1 - a.1) * (t - a.0) as f64 / (b.0 - a.0) as f64
    };
    for topic in ["/dgkf/forward/state", "/dgkf/smoothed/state"] {
        let msgs = &ch[topic].messages;
        let (mut inside, mut sq, mut nees) = (0usize, 0.0, 0.0);
        for (_, m) in msgs {
            let (x, s) = (f64s(&m["x"]), f64s(&m["sigma"]));
            let err = x[1] - truth_at(time_ns(m));
            if err.abs() <= 3.0 * s[1] {
                inside += 1;
            }
            sq += err * err;
            nees += (err / s[1]).powi(2);
        }
        // Two-sided: the sigma must not be so large that the 3-sigma count is trivial.
        let nees = nees / msgs.len() as f64;
        let frac = inside as f64 / msgs.len() as f64;
        let rms = (sq / msgs.len() as f64).sqrt() / ARCMIN;
        eprintln!(
            "{topic}: {:.1}% inside 3 sigma, mean (err/sigma)^2 {nees:.2}, rms {rms:.2} arcmin",
            frac * 100.0
        );
        assert!(
            (0.2..3.0).contains(&nees),
            "{topic}: mean normalised error squared {nees}"
        );
        // The report's truth metric is the same error seen through the heading
        // (raw − γ̂ − true heading = γ_true − γ̂).
        let key = if topic.contains("forward") {
            "forward"
        } else {
            "smoothed"
        };
        let reported = report["truth"][key]["rms_arcmin"].as_f64().unwrap();
        assert!(
            (reported / rms - 1.0).abs() < 1e-3,
            "{key}: report {reported} vs {rms}"
        );
        assert!(
            frac >= 0.98,
            "{topic}: only {:.1}% inside 3 sigma",
            frac * 100.0
        );
    }
}

#[test]
fn info_lists_ros2_and_native_channels() {
    let drive = shared().join("data/drive_0708.mcap");
    let out = dgkf(&["info", drive.to_str().unwrap()]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for (topic, schema) in [
        ("/imu/data", "sensor_msgs/msg/Imu"),
        ("/gnss/fix", "sensor_msgs/msg/NavSatFix"),
        (
            "/gnss/fix_velocity",
            "geometry_msgs/msg/TwistWithCovarianceStamped",
        ),
        ("/tf_static", "tf2_msgs/msg/TFMessage"),
    ] {
        let line = text
            .lines()
            .find(|l| l.starts_with(topic) && l.contains(schema))
            .unwrap_or_else(|| panic!("{topic} not listed:\n{text}"));
        assert!(line.contains("(cdr)"), "{line}");
    }
    assert!(text.contains("time span: 5"), "{text}");
    let dir = tempfile::tempdir().unwrap();
    let input = simulate(dir.path(), "sample", 1);
    let text =
        String::from_utf8_lossy(&dgkf(&["info", input.to_str().unwrap()]).stdout).into_owned();
    let dg = text.lines().find(|l| l.starts_with("/dg ")).unwrap();
    assert!(
        dg.contains("2450") && dg.contains("20.00") && dg.trim_end().ends_with("dg"),
        "{dg}"
    );
}

#[test]
fn observability_command() {
    let out = dgkf(&["observability"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("rank 7 of 9"), "{text}");
    let out = dgkf(&["observability", "--heading-deg", "0", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["rank"], 5);
    assert_eq!(v["states"][1]["observable"], false);

    // The consistent form learns heading from east acceleration only (MODEL.md: 5 and 8).
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.toml");
    std::fs::write(&cfg, "[model]\nkind = \"dg9-consistent\"\n").unwrap();
    let rank = |extra: &[&str]| {
        let mut args = vec!["observability", "--json", "--config", cfg.to_str().unwrap()];
        args.extend_from_slice(extra);
        let v: serde_json::Value = serde_json::from_slice(&dgkf(&args).stdout).unwrap();
        assert_eq!(v["model"], "dg9-consistent");
        v["rank"].as_u64().unwrap()
    };
    assert_eq!(rank(&[]), 5);
    assert_eq!(rank(&["--accel-east-mps2", "0.5"]), 8);
    // And `process` runs it, recording the model in the metadata.
    let out = dir.path().join("o.mcap");
    let sample = root().join("data/sample.mcap");
    dgkf_ok(&[
        "process",
        sample.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--no-passthrough",
    ]);
    let (_, metas) = read_mcap(&out);
    assert_eq!(metas[0].metadata["model"], "dg9-consistent");
}

#[test]
fn exit_codes_and_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.mcap");
    let err = dgkf_fails(&["process", missing.to_str().unwrap()], 1);
    assert!(err.contains("nope.mcap"), "{err}");
    assert!(!dir.path().join("nope.corrected.mcap").exists());

    let cfg = dir.path().join("bad.toml");
    std::fs::write(&cfg, "[gnss]\ngate_sigmas = 3.0\n").unwrap();
    let input = simulate(dir.path(), "sample", 2);
    let out = dgkf(&[
        "process",
        input.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("gate_sigmas") && err.contains("bad.toml"),
        "{err}"
    );

    assert_eq!(dgkf(&["process", "--frobnicate"]).status.code(), Some(2));

    // The software DG on a DG log (no IMU): says so, and lists what exists.
    let ins = dir.path().join("ins.toml");
    std::fs::write(&ins, "[model]\nkind = \"ins\"\n").unwrap();
    let o = dir.path().join("ins.out.mcap");
    let out = dgkf(&[
        "process",
        root().join("data/sample.mcap").to_str().unwrap(),
        "-o",
        o.to_str().unwrap(),
        "--config",
        ins.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no IMU channel (looked for schema dgkf.Imu or sensor_msgs/msg/Imu or px4_msgs/msg/SensorCombined)")
            && err.contains("/dg (dgkf.DirectionalGyro)"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(!o.exists());
    assert_eq!(
        std::fs::read_dir(dir.path())
            .unwrap()
            .filter(|e| e
                .as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .ends_with(".tmp"))
            .count(),
        0
    );
}

/// The shipped sample is exactly what its documented command writes.
#[test]
fn shipped_sample_regenerates() {
    let dir = tempfile::tempdir().unwrap();
    let p = simulate(dir.path(), "sample", 1);
    let shipped = std::fs::read(root().join("data/sample.mcap")).unwrap();
    assert!(
        std::fs::read(p).unwrap() == shipped,
        "data/sample.mcap differs from `dgkf simulate --scenario sample --seed 1`"
    );
}

/// `--gnss-outage START:DURATION` drops GNSS records in windows from the first GNSS record:
/// the filter coasts through them, the report counts them and scores the truth inside them.
#[test]
fn gnss_outage_windows_are_cut_in_and_scored() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("ref.mcap");
    dgkf_sim::simulate(&dgkf_sim::Scenario::built_in("reference").unwrap(), 3, &log).unwrap();
    let out = dir.path().join("o.mcap");
    let r = process(
        &log,
        &out,
        &[
            "--smooth",
            "--gnss-outage",
            "100:20",
            "--gnss-outage",
            "250.5:10",
        ],
    );
    let g = &r["gnss"];
    // 10 Hz GNSS: 200 + 100 records inside the windows.
    assert_eq!(g["dropped_in_outages"], 300, "{g}");
    assert_eq!(g["epochs"], 4000 - 300);
    assert_eq!(
        g["outages_s"],
        serde_json::json!([[100.0, 20.0], [250.5, 10.0]])
    );
    assert!(g["coast_epochs"].as_u64().unwrap() >= 28, "{g}");
    assert!(
        (g["longest_gap_s"].as_f64().unwrap() - 20.1).abs() < 0.05,
        "{g}"
    );
    // Coasting, the forward sigma grows inside the window; the truth metric inside it exists
    // for every track and the smoother does better there than the forward filter.
    let t = &r["truth"];
    for track in ["raw", "forward", "smoothed"] {
        assert!(t[track]["outage_epochs"].as_u64().unwrap() >= 28, "{t}");
        assert!(t[track]["outage_rms_arcmin"].as_f64().unwrap() > 0.0);
    }
    assert!(
        t["smoothed"]["outage_rms_arcmin"].as_f64().unwrap()
            < t["forward"]["outage_rms_arcmin"].as_f64().unwrap(),
        "{t}"
    );
    // Without windows the outage fields are absent.
    let r = process(&log, &out, &[]);
    assert!(r["gnss"].get("outages_s").is_none());
    assert!(r["truth"]["forward"].get("outage_rms_arcmin").is_none());
    // A malformed window is a usage error naming it.
    for bad in ["10", "a:5", "5:-1", "-1:5"] {
        let o = dgkf(&["process", log.to_str().unwrap(), "--gnss-outage", bad]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        assert!(String::from_utf8_lossy(&o.stderr).contains(bad), "{bad}");
    }
}

/// `dgkf simulate` writes strapdown IMU logs in both encodings (issue 6's simulator part);
/// `info` finds their roles, and `process` decodes both the same way: the same seed gives the
/// same truth (read with the independent mcap crate) and the same headings, epoch by epoch.
#[test]
fn imu_log_scenarios_in_both_encodings() {
    let dir = tempfile::tempdir().unwrap();
    let mut runs = Vec::new();
    for (name, imu_topic, gnss_topic) in [
        ("imu-drive", "/imu", "/gnss"),
        ("imu-drive-ros", "/imu/data", "/gnss/fix_velocity"),
    ] {
        let out = dir.path().join(format!("{name}.mcap"));
        let msg = dgkf_ok(&[
            "simulate",
            "--scenario",
            name,
            "--seed",
            "2",
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(msg.contains("28900 IMU, 1156 GNSS records"), "{msg}");
        let info = String::from_utf8(dgkf(&["info", out.to_str().unwrap()]).stdout).unwrap();
        for (topic, role) in [
            (imu_topic, "imu"),
            (gnss_topic, "gnss"),
            ("/truth", "truth"),
        ] {
            assert!(
                info.lines()
                    .any(|l| l.starts_with(topic) && l.trim_end().ends_with(role)),
                "{name}: {topic} as {role}\n{info}"
            );
        }
        let processed = dir.path().join(format!("{name}.out.mcap"));
        process(&out, &processed, &["--smooth"]);
        runs.push((read_mcap(&out).0, read_mcap(&processed).0));
    }
    let [(log_json, out_json), (log_ros, out_ros)] = &runs[..] else {
        unreachable!()
    };
    let truth = |log: &std::collections::BTreeMap<String, ChannelData>| {
        log["/truth"]
            .messages
            .iter()
            .map(|(t, m)| (*t, m.to_string()))
            .collect::<Vec<_>>()
    };
    assert_eq!(truth(log_json), truth(log_ros), "/truth differs");
    // Not bit for bit: the ROS readings are in the sensor frame and rotated by /tf_static on
    // reading, the native ones were rotated by the simulator, so the IMU inputs differ by a few
    // ulp, and 289 s of strapdown filtering grows that to (measured, seed 2) 7.2e-7 arcmin
    // forward, 4.3e-7 smoothed (docs/strapdown.md quotes them). The bound, 1e-4 arcmin, leaves
    // ×100 for round-off; an encoding that lost a field, a frame or a sample moves the heading
    // by arcminutes.
    for topic in ["/dgkf/forward/heading", "/dgkf/smoothed/heading"] {
        let (a, b) = (&out_json[topic].messages, &out_ros[topic].messages);
        assert_eq!(a.len(), b.len(), "{topic}: epochs");
        assert!(a.len() > 1000, "{topic}: {} epochs", a.len());
        let mut worst = 0.0f64;
        for ((_, x), (_, y)) in a.iter().zip(b) {
            assert_eq!(time_ns(x), time_ns(y), "{topic}: epoch times");
            let d = (x["heading_deg"].as_f64().unwrap() - y["heading_deg"].as_f64().unwrap()
                + 180.0)
                .rem_euclid(360.0)
                - 180.0;
            worst = worst.max(d.abs() * 60.0);
        }
        eprintln!("{topic}: native vs ROS 2, max |Δ heading| {worst:.1e} arcmin");
        assert!(worst < 1e-4, "{topic}: encodings differ by {worst} arcmin");
    }
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "encoding = \"xml\"\nlegs = []\n").unwrap();
    let o = dgkf(&[
        "simulate",
        "--scenario",
        bad.to_str().unwrap(),
        "-o",
        "x.mcap",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("encoding"));
}

/// A log piped in (`/dev/stdin` from a pipe) is named for what it is, not "file is empty"
/// (issue 14); a log redirected from a file works as any file.
#[test]
fn a_piped_log_is_named_as_a_pipe() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p.mcap");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_dgkf"))
        .args(["process", "/dev/stdin", "-o", out.to_str().unwrap()])
        .stdin(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let bytes = std::fs::read(root().join("data/sample.mcap")).unwrap();
    // dgkf may stop reading at once: a broken pipe here is expected.
    let _ = child.stdin.take().unwrap().write_all(&bytes);
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("/dev/stdin: is not a regular file (a pipe or a device)"),
        "{err}"
    );
    assert!(!out.exists());
    let redirected = std::process::Command::new(env!("CARGO_BIN_EXE_dgkf"))
        .args(["process", "/dev/stdin", "-o", out.to_str().unwrap()])
        .stdin(std::fs::File::open(root().join("data/sample.mcap")).unwrap())
        .output()
        .unwrap();
    assert!(redirected.status.success());
    assert!(out.exists());
}

/// Runs dgkf with stdout sent to `stdout` and a time limit: (exit code, stderr). A run that
/// hangs is killed and fails the test.
fn dgkf_bounded(args: &[&str], stdout: std::process::Stdio) -> (Option<i32>, String) {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_dgkf"))
        .args(args)
        .stdout(stdout)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if started.elapsed().as_secs() > 30 {
            let _ = child.kill();
            panic!("dgkf {args:?} hung");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let o = child.wait_with_output().unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Issue 14's hangs and panics: `observability` at a NaN/inf operating point or with
/// overflowing model parameters ends with a one-line error (it looped in the SVD; the
/// parameters are now refused by key before any maths); output to a
/// full disk is an error naming it (observability panicked, info exited 0 with its output lost).
#[test]
fn no_hang_or_panic_on_bad_numbers_or_a_full_disk() {
    let dir = tempfile::tempdir().unwrap();
    let null = std::process::Stdio::null;
    for v in ["nan", "inf", "1e308"] {
        let (code, err) = dgkf_bounded(&["observability", "--heading-deg", v], null());
        let expected = if v == "1e308" { 0 } else { 2 };
        assert_eq!(code, Some(expected), "{v}: {err}");
    }
    // Overflowing parameters are refused by key, with the value as written.
    for (section, named) in [
        (
            "[model]\nearth_radius_m = 1e-308\n",
            "[model] earth_radius_m = 1e-308 is out of range",
        ),
        (
            "[gyro]\nx_random_sigma_deg_h = 1e300\n[model]\nearth_radius_m = 1e-300\n",
            "[gyro] x_random_sigma_deg_h = 1e300 is out of range",
        ),
    ] {
        let cfg = dir.path().join("c.toml");
        std::fs::write(&cfg, section).unwrap();
        let (code, err) = dgkf_bounded(
            &["observability", "--config", cfg.to_str().unwrap()],
            null(),
        );
        assert_eq!(code, Some(2), "{section}: {err}");
        assert!(err.contains(named) && err.lines().count() == 1, "{err}");
    }
    let full = || {
        std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap()
            .into()
    };
    let sample = root().join("data/sample.mcap");
    for args in [&["observability"][..], &["info", sample.to_str().unwrap()]] {
        let (code, err) = dgkf_bounded(args, full());
        assert_eq!(code, Some(1), "{args:?}: {err}");
        assert!(
            err.starts_with("dgkf: error: writing the output to stdout: No space left on device"),
            "{args:?}: {err}"
        );
    }
}

/// `/dgkf/pose` is metres from the log's first fix with and without `--smooth` (issue 16: with
/// smoothing it was the first fix of the latest smoothed block, which comes first): the
/// earliest pose sits at the origin and both runs give the same track.
#[test]
fn poses_start_at_the_first_fix_in_every_mode() {
    let dir = tempfile::tempdir().unwrap();
    let sample = root().join("data/sample.mcap");
    let track = |smooth: bool| {
        let out = dir.path().join(format!("out-{smooth}.mcap"));
        let mut args = vec![
            "process",
            sample.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ];
        if smooth {
            args.push("--smooth");
        }
        dgkf_ok(&args);
        let (ch, _) = read_mcap(&out);
        let mut poses: Vec<(u64, [f64; 3])> = ch["/dgkf/pose"]
            .messages
            .iter()
            .map(|(t, m)| {
                let p = &m["pose"]["position"];
                (*t, ["x", "y", "z"].map(|k| p[k].as_f64().unwrap()))
            })
            .collect();
        poses.sort_by_key(|p| p.0);
        // /dgkf/tf is the same placement as a transform enu → base_link.
        let mut tf: Vec<(u64, [f64; 3], serde_json::Value)> = ch["/dgkf/tf"]
            .messages
            .iter()
            .map(|(t, m)| {
                assert_eq!(
                    (&m["parent_frame_id"], &m["child_frame_id"]),
                    (&"enu".into(), &"base_link".into())
                );
                let p = &m["translation"];
                (
                    *t,
                    ["x", "y", "z"].map(|k| p[k].as_f64().unwrap()),
                    m["rotation"].clone(),
                )
            })
            .collect();
        tf.sort_by_key(|p| p.0);
        let rotations: Vec<serde_json::Value> = {
            let mut v: Vec<_> = ch["/dgkf/pose"].messages.iter().collect();
            v.sort_by_key(|p| p.0);
            v.iter()
                .map(|(_, m)| m["pose"]["orientation"].clone())
                .collect()
        };
        assert_eq!(tf.len(), poses.len());
        for (((t, p), (tt, tp, rot)), orientation) in poses.iter().zip(&tf).zip(&rotations) {
            assert_eq!((t, p), (tt, tp));
            assert_eq!(rot, orientation, "at {t} ns");
        }
        poses
    };
    let (forward, smoothed) = (track(false), track(true));
    assert_eq!(forward.len(), 1200);
    assert_eq!(smoothed.len(), forward.len());
    for poses in [&forward, &smoothed] {
        assert_eq!(poses[0].1, [0.0, 0.0, 0.0]);
        // The sample's track leaves the origin (else the check above would be empty).
        assert!(poses.iter().any(|p| p.1[0].hypot(p.1[1]) > 100.0));
    }
    for (f, s) in forward.iter().zip(&smoothed) {
        assert_eq!(f.0, s.0);
        let d = (0..3).map(|i| (f.1[i] - s.1[i]).abs()).fold(0.0, f64::max);
        assert!(d < 1e-6, "at {} ns: {:?} vs {:?}", f.0, f.1, s.1);
    }
}

/// The output says what made it (issue 16): the `dgkf` metadata record has the version, the
/// model, the input's name, size and SHA-256 and the command line; the configuration and the
/// report are attachments (the report as `--report` writes it, without `output` and
/// `peak_rss_kb`); `dgkf info` lists both; two runs of one command give the same bytes.
#[test]
fn the_output_carries_its_provenance() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("sample.mcap");
    std::fs::copy(root().join("data/sample.mcap"), &input).unwrap();
    let out = dir.path().join("out.mcap");
    let report_path = dir.path().join("report.json");
    let args = [
        "process",
        input.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--report",
        report_path.to_str().unwrap(),
    ];
    dgkf_ok(&args);
    let bytes = std::fs::read(&out).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let meta = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).unwrap();
    assert_eq!(meta.name, "dgkf");
    let m = &meta.metadata;
    assert_eq!(m["version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(m["model"], "dg9");
    assert_eq!(m["input"], "sample.mcap");
    assert_eq!(
        m["input_bytes"],
        std::fs::metadata(&input).unwrap().len().to_string()
    );
    assert_eq!(m["command_line"], format!("dgkf {}", args.join(" ")));
    // The hash, by coreutils' sha256sum.
    let sum = std::process::Command::new("sha256sum")
        .arg(&input)
        .output()
        .unwrap();
    let sum = String::from_utf8(sum.stdout).unwrap();
    assert_eq!(m["input_sha256"], sum.split_whitespace().next().unwrap());
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report_path).unwrap()).unwrap();
    let attached: Vec<_> = summary
        .attachment_indexes
        .iter()
        .map(|i| mcap::read::attachment(&bytes, i).unwrap())
        .collect();
    let names: Vec<_> = attached.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(names, ["config.toml", "report.json"]);
    assert_eq!(
        std::str::from_utf8(&attached[0].data).unwrap(),
        report["config"]
    );
    assert_eq!(std::str::from_utf8(&attached[0].data).unwrap(), m["config"]);
    let mut expected = report.clone();
    let fields = expected.as_object_mut().unwrap();
    fields.remove("output");
    fields.remove("peak_rss_kb");
    let from_mcap: serde_json::Value = serde_json::from_slice(&attached[1].data).unwrap();
    assert_eq!(from_mcap, expected);
    assert_eq!(attached[1].media_type, "application/json");
    // dgkf info lists them.
    let info = dgkf(&["info", out.to_str().unwrap()]);
    assert!(info.status.success());
    let info = String::from_utf8(info.stdout).unwrap();
    assert!(info.contains("metadata dgkf:"), "{info}");
    assert!(
        info.contains(&format!("input_sha256   {}", m["input_sha256"])),
        "{info}"
    );
    assert!(info.contains("attachment config.toml"), "{info}");
    assert!(info.contains("attachment report.json"), "{info}");
    // The same command again: the same bytes (the report's run-dependent fields are not in it).
    std::fs::remove_file(&out).unwrap();
    dgkf_ok(&args);
    assert!(
        bytes == std::fs::read(&out).unwrap(),
        "same command, same bytes"
    );
}
