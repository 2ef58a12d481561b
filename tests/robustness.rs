//! Robustness (issue 3): unusable files, bad records, bad GNSS, corruption — clean errors,
//! nothing lost, no panics.

mod common;
use common::*;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Copies `input` to `output`, letting `edit` replace each message by any number of messages
/// (same channel). `compress` picks zstd chunks or uncompressed ones.
fn rewrite(
    input: &Path,
    output: &Path,
    compress: bool,
    mut edit: impl FnMut(&str, usize, u64, &[u8]) -> Vec<(u64, Vec<u8>)>,
) {
    rewrite_to_topics(input, output, compress, &[], |topic, i, t, data| {
        edit(topic, i, t, data)
            .into_iter()
            .map(|(t, d)| (topic.to_string(), t, d))
            .collect()
    })
}

/// As [`rewrite`], but `edit` also names each new message's topic: an input topic keeps its
/// channel; one the input does not have takes the schema and encoding of the input topic
/// `like` pairs it with, else of the message's own channel.
fn rewrite_to_topics(
    input: &Path,
    output: &Path,
    compress: bool,
    like: &[(&str, &str)],
    mut edit: impl FnMut(&str, usize, u64, &[u8]) -> Vec<(String, u64, Vec<u8>)>,
) {
    let buf = std::fs::read(input).unwrap();
    let f = std::io::BufWriter::new(std::fs::File::create(output).unwrap());
    let mut w = mcap::WriteOptions::new()
        .compression(if compress {
            Some(mcap::Compression::Zstd)
        } else {
            None
        })
        .create(f)
        .unwrap();
    let mut ids: BTreeMap<String, u16> = BTreeMap::new();
    let mut index: BTreeMap<String, usize> = BTreeMap::new();
    let channels: BTreeMap<String, mcap::Channel> = mcap::MessageStream::new(&buf)
        .unwrap()
        .map(|m| {
            let ch = m.unwrap().channel;
            (ch.topic.clone(), (*ch).clone())
        })
        .collect();
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        let topic = m.channel.topic.clone();
        let i = index.entry(topic.clone()).or_default();
        for (to, t, data) in edit(&topic, *i, m.log_time, &m.data) {
            let mut ch = match like.iter().find(|(new, _)| *new == to) {
                Some((_, old)) => channels[*old].clone(),
                None => channels.get(&to).cloned().unwrap_or((*m.channel).clone()),
            };
            ch.topic = to;
            let id = copied_channel(&mut w, &mut ids, &ch);
            put(&mut w, id, 0, t, &data);
        }
        *i += 1;
    }
    w.finish().unwrap();
}

fn sample() -> PathBuf {
    root().join("data/sample.mcap")
}

#[test]
fn bad_records_are_skipped_counted_logged_and_strict_fails() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad_records.mcap");
    let mut previous_dg: Vec<Vec<u8>> = Vec::new();
    rewrite(&sample(), &bad, true, |topic, i, t, data| {
        let mut out = vec![(t, data.to_vec())];
        match (topic, i) {
            ("/dg", 100) => out.push((t + 1, b"{not json".to_vec())),
            ("/dg", 200) => {
                let mut v: serde_json::Value = serde_json::from_slice(data).unwrap();
                v["heading_deg"] = "north".into();
                out.push((t + 1, serde_json::to_vec(&v).unwrap()));
            }
            ("/dg", 300) => out.push((t, data.to_vec())), // duplicate timestamp
            ("/dg", 400) => out.push((t + 1, previous_dg[350].clone())), // backwards
            ("/gnss", 50) | ("/gnss", 60) | ("/gnss", 70) => {
                let mut v: serde_json::Value = serde_json::from_slice(data).unwrap();
                v["timestamp"]["nsec"] =
                    (v["timestamp"]["nsec"].as_u64().unwrap() + 1_000_000).into();
                let text = match i {
                    50 => {
                        v["velocity_north_mps"] = 400.0.into();
                        serde_json::to_string(&v).unwrap()
                    }
                    60 => {
                        v["latitude_deg"] = 95.0.into();
                        serde_json::to_string(&v).unwrap()
                    }
                    _ => serde_json::to_string(&v).unwrap().replacen(
                        "\"velocity_east_mps\":",
                        "\"velocity_east_mps\":1e999,\"x\":",
                        1,
                    ),
                };
                out.push((t + 1_000_000, text.into_bytes()));
            }
            _ => {}
        }
        if topic == "/dg" {
            previous_dg.push(data.to_vec());
        }
        out
    });
    let out = dir.path().join("o.mcap");
    let r = process(&bad, &out, &[]);
    assert_eq!(
        r["epochs"], 1200,
        "bad GNSS records dropped, good ones all used"
    );
    let dg = &r["channels"]["/dg"]["skipped"];
    assert_eq!(dg["invalid json"], 2, "{dg}");
    assert_eq!(dg["duplicate timestamp"], 1, "{dg}");
    assert_eq!(dg["timestamp backwards"], 1, "{dg}");
    let gn = &r["channels"]["/gnss"]["skipped"];
    assert_eq!(gn["out of range"], 2, "{gn}");
    assert_eq!(gn["invalid json"], 1, "{gn}");
    let (ch, _) = read_mcap(&out);
    let log = &ch["/dgkf/log"];
    assert_eq!(log.schema, "foxglove.Log");
    // Seven skipped records (level 3) and the run's summary line (level 2, last).
    assert_eq!(log.messages.len(), 8);
    let text: Vec<String> = log
        .messages
        .iter()
        .map(|(_, m)| m["message"].as_str().unwrap().to_string())
        .collect();
    let levels: Vec<u64> = log
        .messages
        .iter()
        .map(|(_, m)| m["level"].as_u64().unwrap())
        .collect();
    assert_eq!(levels.iter().filter(|l| **l == 3).count(), 7, "{text:?}");
    assert_eq!(levels.last(), Some(&2), "{text:?}");
    assert!(
        text.last()
            .unwrap()
            .starts_with(&format!("dgkf {} (dg9): ", env!("CARGO_PKG_VERSION")))
            && text.last().unwrap().contains(" epochs ("),
        "{text:?}"
    );
    assert!(
        text.iter()
            .any(|t| t.contains("/gnss") && t.contains("speed 400.0 m/s")),
        "{text:?}"
    );

    // --strict: the first bad record (the /dg one at 4.5 s) is an error naming file, topic,
    // time and reason.
    let o2 = dir.path().join("strict.mcap");
    let res = dgkf(&[
        "process",
        bad.to_str().unwrap(),
        "-o",
        o2.to_str().unwrap(),
        "--strict",
    ]);
    assert_eq!(res.status.code(), Some(1));
    let err = String::from_utf8_lossy(&res.stderr);
    assert_eq!(err.trim().lines().count(), 1);
    assert!(
        err.contains("bad_records.mcap")
            && err.contains("topic /dg")
            && err.contains("invalid json"),
        "{err}"
    );
    assert!(!o2.exists());
}

#[test]
fn gnss_outliers_are_gated_and_outages_coasted() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("bad-gnss.mcap");
    let sc = dgkf_sim::Scenario::built_in("bad-gnss").unwrap();
    let stats = dgkf_sim::simulate(&sc, 2, &input).unwrap();
    assert!(stats.gnss_outliers >= 15);
    let out = dir.path().join("o.mcap");
    let r = process(&input, &out, &[]);
    assert_eq!(
        r["gnss"]["rejected"].as_u64().unwrap() as usize,
        stats.gnss_outliers
    );
    let gap = r["gnss"]["longest_gap_s"].as_f64().unwrap();
    assert!((gap - 20.1).abs() < 0.05, "longest gap {gap}");
    let (ch, _) = read_mcap(&out);
    let innov = &ch["/dgkf/innovation"].messages;
    let rejected: Vec<&serde_json::Value> = innov
        .iter()
        .map(|m| &m.1)
        .filter(|m| m["rejected"] == true)
        .collect();
    assert_eq!(rejected.len(), stats.gnss_outliers);
    for m in &rejected {
        // y2 = integrator − GNSS north velocity: the +5 m/s outlier shows as ≈ −5 m/s.
        let nu = f64s(&m["innovation"])[1];
        assert!((nu + sc.gnss_outlier_mps).abs() < 1.0, "{nu}");
    }
    // The 20 s outage (60..80 s) is coasted: predict-only epochs with a growing sigma, no
    // innovation for them, the first 1 s after the last record and then at the GNSS
    // records' interval (0.1 s); the 5 s one (140..145 s) likewise.
    let coast = r["gnss"]["coast_epochs"].as_u64().unwrap();
    // 1.0, 1.1, …, 20.0 s into the 20.1 s gap (191) and 1.0 … 5.0 s into the 5.1 s one (41).
    assert_eq!(coast, 191 + 41, "coast epochs");
    assert_eq!(
        r["epochs"].as_u64().unwrap(),
        r["gnss"]["epochs"].as_u64().unwrap() + coast
    );
    assert_eq!(innov.len() as u64, r["gnss"]["epochs"].as_u64().unwrap());
    let heading = &ch["/dgkf/forward/heading"].messages;
    let t0 = time_ns(&heading[0].1);
    let rel = |m: &serde_json::Value| (time_ns(m) - t0) as f64 * 1e-9;
    let sigmas: Vec<f64> = heading
        .iter()
        .map(|m| &m.1)
        .filter(|m| (60.0..80.0).contains(&rel(m)))
        .map(|m| m["heading_sigma_deg"].as_f64().unwrap())
        .collect();
    assert!(sigmas.len() >= 180, "{} epochs in the outage", sigmas.len());
    assert!(
        sigmas.windows(2).all(|w| w[1] > w[0]),
        "sigma grows while coasting: {sigmas:?}"
    );
    assert_eq!(
        ch["/dgkf/location"].messages.len() as u64,
        r["gnss"]["epochs"].as_u64().unwrap(),
        "no fix while coasting"
    );

    // With the gate off the outliers are taken in: nothing rejected, the NIS mean more than
    // doubles.
    let cfg = dir.path().join("nogate.toml");
    std::fs::write(&cfg, "[gnss]\ngate_sigma = 0.0\n").unwrap();
    let r2 = process(
        &input,
        &dir.path().join("o2.mcap"),
        &["--config", cfg.to_str().unwrap()],
    );
    assert_eq!(r2["gnss"]["rejected"], 0);
    assert!(
        r2["gnss"]["nis_mean"].as_f64().unwrap() > 2.0 * r["gnss"]["nis_mean"].as_f64().unwrap()
    );
}

#[test]
fn unusable_files_fail_with_one_line_and_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let bytes = std::fs::read(sample()).unwrap();
    std::fs::write(d.join("empty.mcap"), b"").unwrap();
    std::fs::write(d.join("text.mcap"), b"this is not an mcap file at all\n").unwrap();
    std::fs::write(d.join("trunc.mcap"), &bytes[..bytes.len() / 2]).unwrap();
    // Bad chunk CRC: an uncompressed copy with one payload byte changed.
    let plain = d.join("plain.mcap");
    rewrite(&sample(), &plain, false, |_, _, t, data| {
        vec![(t, data.to_vec())]
    });
    let mut p = std::fs::read(&plain).unwrap();
    let at = p.windows(12).position(|w| w == b"\"heading_deg").unwrap() + 40;
    p[at] ^= 0x01;
    std::fs::write(d.join("crc.mcap"), &p).unwrap();
    // No GNSS: only the DG channel.
    rewrite(
        &sample(),
        &d.join("nognss.mcap"),
        true,
        |topic, _, t, data| {
            if topic == "/gnss" {
                vec![]
            } else {
                vec![(t, data.to_vec())]
            }
        },
    );
    // No heading source: GNSS and truth only.
    rewrite(
        &sample(),
        &d.join("nodg.mcap"),
        true,
        |topic, _, t, data| {
            if topic == "/dg" {
                vec![]
            } else {
                vec![(t, data.to_vec())]
            }
        },
    );
    let cases: [(&str, &str); 8] = [
        ("nodg.mcap", "no heading source channel (looked for schema dgkf.DirectionalGyro or dgkf.Imu or sensor_msgs/msg/Imu or px4_msgs/msg/SensorCombined); channels in the file: /gnss (dgkf.GnssVelocity), /truth (dgkf.Truth)"),
        ("missing.mcap", "No such file"),
        ("empty.mcap", "file is empty"),
        ("text.mcap", "not an MCAP file"),
        ("trunc.mcap", "ended in the middle of a record"),
        ("crc.mcap", "CRC"),
        ("nognss.mcap", "no GNSS velocity channel (looked for schema dgkf.GnssVelocity or geometry_msgs/msg/TwistWithCovarianceStamped or geometry_msgs/msg/TwistStamped or px4_msgs/msg/SensorGps or px4_msgs/msg/VehicleGpsPosition); channels in the file: /dg (dgkf.DirectionalGyro), /truth (dgkf.Truth)"),
        ("../sample-as-dir", "directory"),
    ];
    std::fs::create_dir(
        d.join("../sample-as-dir")
            .canonicalize()
            .unwrap_or(d.join("sample-as-dir")),
    )
    .ok();
    for (name, expect) in cases {
        let input = if name.starts_with("..") {
            d.to_path_buf()
        } else {
            d.join(name)
        };
        let out = d.join(format!("{name}.out.mcap").replace("../", ""));
        let err = process_fails(&input, &out, 1);
        assert!(err.contains(expect), "{name}: {err}");
        assert!(!out.exists(), "{name}: output left behind");
    }
    let leftovers: Vec<_> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

/// The real drive with its IMU silent for `len_s` from `from_s` after the first record while
/// GNSS goes on (issue 14, IMU stalls).
fn drive_with_imu_stall(dir: &Path, from_s: f64, len_s: f64) -> PathBuf {
    let out = dir.join(format!("stall-{from_s}-{len_s}.mcap"));
    let mut t0 = None;
    rewrite(
        &shared().join("data/drive_0708.mcap"),
        &out,
        true,
        |topic, _, t, data| {
            let t0 = *t0.get_or_insert(t);
            let s = (t as i64 - t0 as i64) as f64 * 1e-9;
            if topic == "/imu/data" && s >= from_s && s < from_s + len_s {
                vec![]
            } else {
                vec![(t, data.to_vec())]
            }
        },
    );
    out
}

/// An IMU stall after the heading was found ends the run with one line naming the gap and
/// the key, and leaves no output (an IMU that stops before the GNSS does only leaves the last
/// GNSS records unused) (before: 30 s or 10 min of stall went unpropagated and the
/// headings came out 60–150° off with σ 0.15°); one before it restarts the levelling, and the
/// headings after it agree with the clean run's within 3σ + 0.5°.
#[test]
fn an_imu_stall_is_never_carried_as_a_small_sigma() {
    let dir = tempfile::tempdir().unwrap();
    for len_s in [30.0, 120.0] {
        let log = drive_with_imu_stall(dir.path(), 200.0, len_s);
        let out = dir.path().join("stalled.out.mcap");
        let err = process_fails(&log, &out, 1);
        assert!(
            err.contains("the IMU has no sample for") && err.contains("[imu] max_gap_s"),
            "{err}"
        );
        assert!(
            err.contains(log.file_name().unwrap().to_str().unwrap()),
            "{err}"
        );
        assert!(!out.exists());
    }
    // An IMU that stops 20 s before the GNSS does: those GNSS records are unused, counted.
    let log = drive_with_imu_stall(dir.path(), 530.0, 100.0);
    let r = process(&log, &dir.path().join("ends.out.mcap"), &[]);
    let dropped = r["gnss"]["dropped_in_imu_gap"].as_u64().unwrap();
    assert!((50..=90).contains(&dropped), "{dropped}");
    // Inside the first rest (38 s), before the heading is found: the levelling starts again.
    let clean_out = dir.path().join("clean.mcap");
    process(&shared().join("data/drive_0708.mcap"), &clean_out, &[]);
    let log = drive_with_imu_stall(dir.path(), 10.0, 15.0);
    let out = dir.path().join("early.out.mcap");
    process(&log, &out, &[]);
    assert_within_3_sigma_of(&clean_out, &out, 1500);
    // `[imu] max_gap_s` is checked as a number with its key named.
    let cfg = dir.path().join("gap.toml");
    std::fs::write(&cfg, "[imu]\nmax_gap_s = 0.01\n").unwrap();
    let err = dgkf_fails(
        &[
            "process",
            log.to_str().unwrap(),
            "--config",
            cfg.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ],
        2,
    );
    assert!(
        err.contains("[imu] max_gap_s must be between 0.05 and 60 s"),
        "{err}"
    );
}

/// A transform: parent, child, ROS quaternion x, y, z, w.
type Tf<'a> = (&'a str, &'a str, [f64; 4]);

/// The real drive with its `/tf_static` replaced by `transforms`.
fn drive_with_tf(dir: &Path, name: &str, transforms: &[Tf]) -> PathBuf {
    let out = dir.join(format!("{name}.mcap"));
    rewrite(
        &shared().join("data/drive_0708.mcap"),
        &out,
        true,
        |topic, _, t, data| {
            if topic != "/tf_static" {
                return vec![(t, data.to_vec())];
            }
            let stamp = dgkf_reader::cdr::tf_message(data).unwrap();
            assert_eq!(stamp.len(), 1);
            vec![(t, tf_message(t, transforms))]
        },
    );
    out
}

/// A `tf2_msgs/msg/TFMessage` (ROS 2 CDR) of `transforms`, stamped `t`.
fn tf_message(t: u64, transforms: &[Tf]) -> Vec<u8> {
    let mut w = dgkf_writer::CdrWriter::default();
    w.u32(transforms.len() as u32);
    for (parent, child, q) in transforms {
        w.header(t as i64, parent).string(child);
        for v in [0.0, 0.0, 0.0].iter().chain(q) {
            w.f64(*v);
        }
    }
    w.finish()
}

/// The drive's own mounting base_link → imu_link, as a unit quaternion.
fn drive_mounting() -> nalgebra::UnitQuaternion<f64> {
    let buf = std::fs::read(shared().join("data/drive_0708.mcap")).unwrap();
    let m = mcap::MessageStream::new(&buf)
        .unwrap()
        .map(Result::unwrap)
        .find(|m| m.channel.topic == "/tf_static")
        .unwrap();
    let [x, y, z, w] = dgkf_reader::cdr::tf_message(&m.data).unwrap()[0].rotation;
    nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
}

fn xyzw(q: nalgebra::UnitQuaternion<f64>) -> [f64; 4] {
    [q.i, q.j, q.k, q.w]
}

/// `/tf_static` is matched by the IMU's `frame_id` (before: its first transform was taken
/// whatever frame it was for, so another frame's transform first, a chain through a chassis
/// frame or the inverse direction each gave headings off by the wrong rotation, with a small
/// sigma; a zero quaternion fell back to the identity silently). A chain or an inverse is
/// composed to the same mounting (headings within 3σ + 0.5° of the clean run's, in fact
/// 1e-6°); a zero quaternion on the way is an error naming the transform; an IMU frame no
/// transform names is said in the report and on stderr.
#[test]
fn tf_static_is_matched_by_the_imus_frame() {
    let dir = tempfile::tempdir().unwrap();
    let clean = dir.path().join("clean.out.mcap");
    process(&shared().join("data/drive_0708.mcap"), &clean, &[]);
    let mount = drive_mounting();
    let yaw30 = nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, 30f64.to_radians());
    let cases: [(&str, Vec<Tf>); 3] = [
        (
            "other-first",
            vec![
                ("base_link", "gnss_antenna", xyzw(yaw30)),
                ("base_link", "imu_link", xyzw(mount)),
            ],
        ),
        (
            "chain",
            vec![
                ("chassis", "imu_link", xyzw(yaw30.inverse() * mount)),
                ("base_link", "chassis", xyzw(yaw30)),
            ],
        ),
        (
            "inverse",
            vec![("imu_link", "base_link", xyzw(mount.inverse()))],
        ),
    ];
    for (name, tfs) in cases {
        let log = drive_with_tf(dir.path(), name, &tfs);
        let out = dir.path().join(format!("{name}.out.mcap"));
        let r = process(&log, &out, &[]);
        assert!(r.get("warnings").is_none(), "{name}: {r}");
        let worst = assert_within_3_sigma_of(&clean, &out, 1900);
        assert!(worst < 1e-3, "{name}: {worst}°");
    }
    // A zero quaternion between base_link and the IMU: one line naming the transform.
    let log = drive_with_tf(
        dir.path(),
        "zero",
        &[
            ("base_link", "chassis", xyzw(yaw30)),
            ("chassis", "imu_link", [0.0; 4]),
        ],
    );
    let out = dir.path().join("zero.out.mcap");
    let err = process_fails(&log, &out, 1);
    assert!(
        err.contains("zero.mcap")
            && err.contains("/tf_static transform chassis → imu_link")
            && err.contains("not a unit quaternion"),
        "{err}"
    );
    assert!(!out.exists());
    // Only another frame's transform: the mounting is unknown (taken as the identity, the
    // drive's heading would be 174° off the course with σ 0.5°), said in one line naming the
    // key to set.
    let log = drive_with_tf(
        dir.path(),
        "unmatched",
        &[("base_link", "gnss", xyzw(mount))],
    );
    let out = dir.path().join("unmatched.out.mcap");
    let err = process_fails(&log, &out, 1);
    assert!(
        err.contains(
            "no /tf_static transform names the IMU's frame imu_link (it has base_link → gnss)"
        ) && err.contains("[mounting]"),
        "{err}"
    );
    assert!(!out.exists());
    // The IMU's frame as the tree's root (its transforms go to other sensors): along
    // base_link, said as a warning in the report and on stderr.
    let log = drive_with_tf(dir.path(), "root", &[("imu_link", "gnss", xyzw(yaw30))]);
    let report = dir.path().join("root.json");
    let o = dgkf(&[
        "process",
        log.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("dgkf: warning: the IMU's frame imu_link is the root of /tf_static's tree"),
        "{stderr}"
    );
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert!(
        r["warnings"][0].as_str().unwrap().contains("imu_link"),
        "{r}"
    );
    // A /tf_static recorded 100 s in, after the heading was found with the IMU along
    // base_link: an error (before: applied mid-run, 115° off at σ 0.5°).
    let log = dir.path().join("late-tf.mcap");
    let mut tf = None;
    rewrite_to_topics(
        &shared().join("data/drive_0708.mcap"),
        &log,
        true,
        &[],
        |topic, i, t, data| match topic {
            "/tf_static" => {
                tf = Some(data.to_vec());
                vec![]
            }
            "/imu/data" if i == 10_000 => vec![
                ("/tf_static".to_string(), t, tf.take().unwrap()),
                (topic.to_string(), t, data.to_vec()),
            ],
            _ => vec![(topic.to_string(), t, data.to_vec())],
        },
    );
    let err = process_fails(&log, &out, 1);
    assert!(
        err.contains("/tf_static's transform for the IMU (base_link → imu_link) came after the heading had been found"),
        "{err}"
    );
    // No /tf_static at all: a warning that the IMU is taken along base_link.
    let log = dir.path().join("no-tf.mcap");
    rewrite(
        &shared().join("data/drive_0708.mcap"),
        &log,
        true,
        |topic, _, t, data| {
            if topic == "/tf_static" {
                vec![]
            } else {
                vec![(t, data.to_vec())]
            }
        },
    );
    let o = dgkf(&[
        "process",
        log.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("dgkf: warning: no /tf_static transform was read (the IMU's frame is imu_link): the IMU is taken as mounted along base_link"),
        "{stderr}"
    );
}

/// `/tf_static` read as tf2 reads it: a later transform for the IMU replaces the earlier one
/// until the heading is found (the drive with a wrong mounting first and its own 10 s later
/// gives the clean headings; before: the first was kept, headings 30° off); after that, one
/// that changes the mounting is an error naming both (before: ignored), one that repeats it is
/// fine; two topics of static transforms are refused with the `[topics] tf_static` key (before:
/// the first was used, the second ignored), and the key picks one.
#[test]
fn later_and_rival_static_transforms_are_read_as_tf2_does() {
    let dir = tempfile::tempdir().unwrap();
    let drive = shared().join("data/drive_0708.mcap");
    let clean = dir.path().join("clean.out.mcap");
    process(&drive, &clean, &[]);
    let own = xyzw(drive_mounting());
    let yaw30 = xyzw(
        nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, 30f64.to_radians())
            * drive_mounting(),
    );
    // `first` at the drive's /tf_static, `then` (if any) just before IMU record `at`.
    let with_tf = |name: &str, first: [f64; 4], then: Option<(usize, [f64; 4])>| {
        let log = dir.path().join(format!("{name}.mcap"));
        rewrite_to_topics(&drive, &log, true, &[], |topic, i, t, data| {
            let mut out = Vec::new();
            match (topic, then) {
                ("/tf_static", _) => out.push((
                    topic.to_string(),
                    t,
                    tf_message(t, &[("base_link", "imu_link", first)]),
                )),
                ("/imu/data", Some((at, q))) if i == at => out.push((
                    "/tf_static".to_string(),
                    t,
                    tf_message(t, &[("base_link", "imu_link", q)]),
                )),
                _ => {}
            }
            if topic != "/tf_static" {
                out.push((topic.to_string(), t, data.to_vec()));
            }
            out
        });
        log
    };
    let out = dir.path().join("tf.out.mcap");
    // 10 s in: the IMU still levelling at rest, samples long out of the reorder window.
    let log = with_tf("replaced", yaw30, Some((1000, own)));
    process(&log, &out, &[]);
    // The levelling starts again with the new mounting, so the first epochs (σ of degrees)
    // differ; every epoch is inside 3σ + 0.5° of the clean run (kept, the 30° mounting was
    // 30° off throughout).
    let worst = assert_within_3_sigma_of(&clean, &out, 1900);
    eprintln!("replaced /tf_static: worst heading difference from the clean run {worst:.4} deg");
    assert!(worst < 5.0, "{worst}");
    let log = with_tf("repeated", own, Some((10_000, own)));
    process(&log, &out, &[]);
    assert!(assert_within_3_sigma_of(&clean, &out, 1900) < 1e-6);
    let log = with_tf("changed", own, Some((10_000, yaw30)));
    let failed = dir.path().join("changed.out.mcap");
    let err = process_fails(&log, &failed, 1);
    assert!(
        err.contains("a later /tf_static gives the IMU's mounting (base_link → imu_link) a rotation 30.000° from the one in use since the heading was found"),
        "{err}"
    );
    assert!(!failed.exists());
    // The drive's transforms also on a robot's namespaced topic.
    let log = dir.path().join("two-tf.mcap");
    rewrite_to_topics(&drive, &log, true, &[], |topic, _, t, data| {
        let mut out = vec![(topic.to_string(), t, data.to_vec())];
        if topic == "/tf_static" {
            out.push(("/robot/tf_static".to_string(), t, data.to_vec()));
        }
        out
    });
    let err = process_fails(&log, &failed, 1);
    assert!(
        err.contains("two channels could be the static transforms: /tf_static (tf2_msgs/msg/TFMessage) and /robot/tf_static (tf2_msgs/msg/TFMessage); set [topics] tf_static = \"/tf_static\" (or the other) to choose"),
        "{err}"
    );
    let config = dir.path().join("tf.toml");
    std::fs::write(&config, "[topics]\ntf_static = \"/robot/tf_static\"\n").unwrap();
    process(&log, &out, &["--config", config.to_str().unwrap()]);
    assert!(assert_within_3_sigma_of(&clean, &out, 1900) < 1e-6);
}

/// A second channel that could have a role is refused, naming both and the `[topics]` key
/// (before: the first channel took the role silently, whichever the user meant); `[topics]`
/// picks one, a `[topics]` key naming a topic the file lacks or one of another schema is
/// named as such (before: velocities were derived from the fixes and the run ended in "the
/// GNSS speed never exceeded 5 m/s"); a `/tf` of moving frames is not `/tf_static`.
#[test]
fn a_second_channel_for_a_role_is_refused_unless_topics_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let drive = shared().join("data/drive_0708.mcap");
    let clean = dir.path().join("clean.out.mcap");
    process(&drive, &clean, &[]);
    // A raw copy of the IMU on /imu/data_raw, recorded as mavros and many drivers do.
    let log = dir.path().join("two-imus.mcap");
    rewrite_to_topics(&drive, &log, true, &[], |topic, _, t, data| {
        let mut out = vec![(topic.to_string(), t, data.to_vec())];
        if topic == "/imu/data" {
            out.push(("/imu/data_raw".to_string(), t, data.to_vec()));
        }
        out
    });
    let out = dir.path().join("two.out.mcap");
    let args = |config: &Path| {
        vec![
            "process".to_string(),
            log.display().to_string(),
            "-o".into(),
            out.display().to_string(),
            "--config".into(),
            config.display().to_string(),
        ]
    };
    let run_fails = |config: &Path| {
        let a = args(config);
        dgkf_fails(&a.iter().map(String::as_str).collect::<Vec<_>>(), 1)
    };
    let empty = dir.path().join("empty.toml");
    std::fs::write(&empty, "").unwrap();
    let err = run_fails(&empty);
    assert_eq!(
        err.trim_end(),
        format!("dgkf: error: {}: two channels could be the IMU: /imu/data (sensor_msgs/msg/Imu) and /imu/data_raw (sensor_msgs/msg/Imu); set [topics] imu = \"/imu/data\" (or the other) to choose", log.display())
    );
    assert!(!out.exists());
    let chosen = dir.path().join("chosen.toml");
    std::fs::write(&chosen, "[topics]\nimu = \"/imu/data\"\n").unwrap();
    let a = args(&chosen);
    dgkf_ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(assert_within_3_sigma_of(&clean, &out, 1900), 0.0);
    // A [topics] key naming no channel, or a channel of another schema.
    let wrong = dir.path().join("wrong.toml");
    std::fs::write(
        &wrong,
        "[topics]\nimu = \"/imu/data\"\ngnss = \"/gnss/velocity\"\n",
    )
    .unwrap();
    let err = run_fails(&wrong);
    assert!(
        err.contains(
            "[topics] gnss = \"/gnss/velocity\" names no channel with messages in the file"
        ) && err.contains("/gnss/fix_velocity (geometry_msgs/msg/TwistWithCovarianceStamped)"),
        "{err}"
    );
    // A key names its topic even where another role's schema would claim it.
    std::fs::write(
        &wrong,
        "[topics]\nimu = \"/imu/data\"\ngnss_fix = \"/gnss/fix_velocity\"\n",
    )
    .unwrap();
    let err = run_fails(&wrong);
    assert!(
        err.contains("[topics] gnss_fix = \"/gnss/fix_velocity\" names a channel of schema geometry_msgs/msg/TwistWithCovarianceStamped; the GNSS fix role takes sensor_msgs/msg/NavSatFix"),
        "{err}"
    );
    std::fs::write(
        &wrong,
        "[topics]\nimu = \"/imu/data\"\ngnss = \"/gnss/fix\"\n",
    )
    .unwrap();
    let err = run_fails(&wrong);
    assert!(
        err.contains("[topics] gnss = \"/gnss/fix\" names a channel of schema sensor_msgs/msg/NavSatFix; the GNSS velocity role takes dgkf.GnssVelocity or geometry_msgs/msg/TwistWithCovarianceStamped"),
        "{err}"
    );
    // /tf (moving frames, here odom → base_link turning) recorded before /tf_static.
    let log = dir.path().join("tf.mcap");
    let mut turn = 0.0f64;
    rewrite_to_topics(
        &drive,
        &log,
        true,
        &[("/tf", "/tf_static")],
        |topic, i, t, data| {
            let mut out = Vec::new();
            if (topic == "/imu/data" && i % 10 == 0) || topic == "/tf_static" {
                turn += 0.01;
                let mut w = dgkf_writer::CdrWriter::default();
                w.u32(1).header(t as i64, "odom").string("base_link");
                let (s, c) = (turn / 2.0).sin_cos();
                for v in [1.0, 2.0, 0.0, 0.0, 0.0, s, c] {
                    w.f64(v);
                }
                out.push(("/tf".to_string(), t, w.finish()));
            }
            out.push((topic.to_string(), t, data.to_vec()));
            out
        },
    );
    let out = dir.path().join("tf.out.mcap");
    process(&log, &out, &[]);
    assert_eq!(assert_within_3_sigma_of(&clean, &out, 1900), 0.0);
}

/// The real drive with the stamp of each record moved by `by_ns(topic, index)` ns (0: the
/// record as it is).
fn drive_restamped(output: &Path, mut by_ns: impl FnMut(&str, usize) -> i64) {
    rewrite(
        &shared().join("data/drive_0708.mcap"),
        output,
        true,
        |topic, i, t, data| match by_ns(topic, i) {
            0 => vec![(t, data.to_vec())],
            by => vec![(t, restamped(data, by))],
        },
    );
}

/// `data` (a ROS 2 CDR message starting with a header) with its stamp moved by `by_ns`.
fn restamped(data: &[u8], by_ns: i64) -> Vec<u8> {
    let mut d = data.to_vec();
    let sec = i32::from_le_bytes(d[4..8].try_into().unwrap());
    let nsec = u32::from_le_bytes(d[8..12].try_into().unwrap());
    let stamp = i64::from(sec) * 1_000_000_000 + i64::from(nsec) + by_ns;
    d[4..8].copy_from_slice(&(stamp.div_euclid(1_000_000_000) as i32).to_le_bytes());
    d[8..12].copy_from_slice(&(stamp.rem_euclid(1_000_000_000) as u32).to_le_bytes());
    d
}

/// One record stamped 5 s in the future (IMU and GNSS velocity) is skipped alone and counted
/// (before: it became its channel's reference, and the 500 IMU samples / 20 GNSS records after
/// it were skipped as "backwards"); an IMU clock that steps back 1 s while its log times go on
/// is an error naming the step (before: 100 samples were skipped and the rest of the IMU ran
/// 1 s behind the GNSS, a 4.5° bias).
#[test]
fn a_stamp_out_of_line_is_skipped_alone_and_a_clock_step_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let drive = shared().join("data/drive_0708.mcap");
    let clean = dir.path().join("clean.out.mcap");
    process(&drive, &clean, &[]);
    let log = dir.path().join("glitch.mcap");
    drive_restamped(&log, |topic, i| match (topic, i) {
        ("/imu/data", 20_000) | ("/gnss/fix_velocity", 1000) => 5_000_000_000,
        _ => 0,
    });
    let out = dir.path().join("glitch.out.mcap");
    let r = process(&log, &out, &[]);
    for topic in ["/imu/data", "/gnss/fix_velocity"] {
        assert_eq!(
            r["channels"][topic]["skipped"],
            serde_json::json!({"timestamp out of line": 1}),
            "{topic}: {}",
            r["channels"][topic]
        );
    }
    let worst = assert_within_3_sigma_of(&clean, &out, 1900);
    assert!(worst < SAME_AS_CLEAN_DEG, "{worst}°");
    // The IMU's clock steps back 1 s at its 30 000th sample and keeps that offset.
    let log = dir.path().join("step.mcap");
    drive_restamped(&log, |topic, i| {
        if topic == "/imu/data" && i >= 30_000 {
            -1_000_000_000
        } else {
            0
        }
    });
    let out = dir.path().join("step.out.mcap");
    let err = process_fails(&log, &out, 1);
    assert!(
        err.contains("step.mcap: topic /imu/data: the header stamps step back 1.000 s after t = ")
            && err.contains("the sensor's clock was reset"),
        "{err}"
    );
    assert!(!out.exists());
}

/// Glitches in a row and on a channel's first records are skipped alone: the IMU's first
/// record and four in a row at its 20 000th stamped 5 s ahead, two GNSS velocities in a row
/// likewise and the second one 5 s back (before: the first record's glitch, or a second glitch confirming the first, made
/// the channel's later records "backwards" until a clock-step error); an IMU clock that
/// steps forward 3 s while its log times do not jump is an error naming the step (before: it
/// was taken as real time, the IMU 3 s ahead of the GNSS).
#[test]
fn glitches_in_a_row_are_skipped_alone_and_a_forward_clock_step_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let drive = shared().join("data/drive_0708.mcap");
    let clean = dir.path().join("clean.out.mcap");
    process(&drive, &clean, &[]);
    let log = dir.path().join("glitches.mcap");
    drive_restamped(&log, |topic, i| {
        let glitch = match topic {
            "/imu/data" => i == 0 || (20_000..20_004).contains(&i),
            "/gnss/fix_velocity" => (1000..1002).contains(&i),
            _ => false,
        };
        // The GNSS's second record 5 s back: it disputes the first, the third decides.
        let back = topic == "/gnss/fix_velocity" && i == 1;
        match (glitch, back) {
            (true, _) => 5_000_000_000,
            (_, true) => -5_000_000_000,
            _ => 0,
        }
    });
    let out = dir.path().join("glitches.out.mcap");
    let r = process(&log, &out, &[]);
    for (topic, n) in [("/imu/data", 5), ("/gnss/fix_velocity", 3)] {
        assert_eq!(
            r["channels"][topic]["skipped"],
            serde_json::json!({"timestamp out of line": n}),
            "{topic}: {}",
            r["channels"][topic]
        );
    }
    let worst = assert_within_3_sigma_of(&clean, &out, 1900);
    eprintln!("glitches: worst heading difference from the clean run {worst:.4} deg");
    assert!(worst < 0.5, "{worst}");
    let log = dir.path().join("forward.mcap");
    drive_restamped(&log, |topic, i| {
        if topic == "/imu/data" && i >= 30_000 {
            3_000_000_000
        } else {
            0
        }
    });
    let out = dir.path().join("forward.out.mcap");
    let err = process_fails(&log, &out, 1);
    assert!(
        err.contains("forward.mcap: topic /imu/data: the header stamps step forward 3.0")
            && err.contains("while their log times do not jump with them")
            && err.contains("the sensor's clock was reset"),
        "{err}"
    );
}

/// A NavSatFix as the drive's: `f` re-encoded with `status` at (`lat`, `lon`).
fn nav_sat_fix(f: &dgkf_reader::cdr::RosFix, status: i8, lat: f64, lon: f64) -> Vec<u8> {
    let mut w = dgkf_writer::CdrWriter::default();
    w.header(f.stamp_ns, "gnss")
        .u8(status as u8)
        .u16(1)
        .f64(lat)
        .f64(lon)
        .f64(f.altitude_m);
    for v in f.position_covariance {
        w.f64(v);
    }
    w.u8(f.position_covariance_type);
    w.finish()
}

/// The real drive with its GNSS edited: `edit(index, fix)` gives a fix's (status, lat, lon),
/// `zero(index)` whether the velocity record of that index reads 0 (as receivers publish
/// during no-fix).
fn drive_with_fixes(
    dir: &Path,
    name: &str,
    edit: impl Fn(usize, &dgkf_reader::cdr::RosFix) -> (i8, f64, f64),
    zero: impl Fn(usize) -> bool,
) -> PathBuf {
    let out = dir.join(format!("{name}.mcap"));
    rewrite(
        &shared().join("data/drive_0708.mcap"),
        &out,
        true,
        |topic, i, t, data| {
            let data = match topic {
                "/gnss/fix" => {
                    let f = dgkf_reader::cdr::nav_sat_fix(data).unwrap();
                    let (status, lat, lon) = edit(i, &f);
                    nav_sat_fix(&f, status, lat, lon)
                }
                "/gnss/fix_velocity" if zero(i) => {
                    let v = dgkf_reader::cdr::twist_with_covariance_stamped(data).unwrap();
                    let mut w = dgkf_writer::CdrWriter::default();
                    w.header(v.stamp_ns, "gnss");
                    for x in [0.0; 6].iter().chain(&v.covariance) {
                        w.f64(*x);
                    }
                    w.finish()
                }
                _ => data.to_vec(),
            };
            vec![(t, data)]
        },
    );
    out
}

/// GNSS sanity: fixes at (0, 0), at longitude +400 or 1 km from their neighbours are skipped
/// and counted, and so are the zero velocities a receiver publishes while it says "no fix"
/// (before: all used, a (0, 0) fix giving the next velocities latitude 0); the headings stay
/// within 3σ + 0.5° of the clean run's. A log whose fixes all say "no fix" ends with the counts
/// of what was skipped and why (before: "the GNSS speed never exceeded 5 m/s").
#[test]
fn gnss_records_no_receiver_would_mean_are_skipped_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let drive = shared().join("data/drive_0708.mcap");
    let clean = dir.path().join("clean.out.mcap");
    process(&drive, &clean, &[]);
    // 40 fixes (10 s) of "no fix" at +75 s while moving, with zero velocities; then bad places.
    let lost = 1300..1340;
    let log = drive_with_fixes(
        dir.path(),
        "gnss-faults",
        |i, f| match i {
            _ if lost.contains(&i) => (-1, f.latitude_deg, f.longitude_deg),
            500 => (2, 0.0, 0.0),
            600 => (2, f.latitude_deg, 400.0),
            700 => (2, f.latitude_deg + 0.01, f.longitude_deg),
            _ => (f.status, f.latitude_deg, f.longitude_deg),
        },
        |i| lost.contains(&i),
    );
    let out = dir.path().join("gnss-faults.out.mcap");
    let r = process(&log, &out, &[]);
    let skipped = |topic: &str| r["channels"][topic]["skipped"].clone();
    assert_eq!(
        skipped("/gnss/fix"),
        serde_json::json!({"no fix": 41, "out of range": 1, "position jump": 1}),
        "{r}"
    );
    let no_fix = skipped("/gnss/fix_velocity")["no fix"].as_u64().unwrap();
    assert!((39..=41).contains(&no_fix), "{no_fix}");
    assert_within_3_sigma_of(&clean, &out, 1800);
    // One fix 20 m or 150 m off with its cm covariance: the software DG does not use the
    // position (it is not where the last fix and the velocities put it); the headings stay
    // (before: 177° off at σ 0.14°, then 20° off for 25 s).
    for off_m in [20.0, 150.0] {
        let name = format!("glitch-{off_m}");
        let log = drive_with_fixes(
            dir.path(),
            &name,
            |i, f| match i {
                1000 => (
                    f.status,
                    f.latitude_deg + off_m / 111_000.0,
                    f.longitude_deg,
                ),
                _ => (f.status, f.latitude_deg, f.longitude_deg),
            },
            |_| false,
        );
        let out = dir.path().join(format!("{name}.out.mcap"));
        let r = process(&log, &out, &[]);
        assert_eq!(
            r["gnss"]["position_outliers"], 1,
            "{off_m} m: {}",
            r["gnss"]
        );
        let worst = assert_within_3_sigma_of(&clean, &out, 2000);
        assert!(worst < SAME_AS_CLEAN_DEG, "{off_m} m: {worst}°");
    }
    // Every fix "no fix".
    let log = drive_with_fixes(
        dir.path(),
        "no-fix",
        |_, f| (-1, f.latitude_deg, f.longitude_deg),
        |_| false,
    );
    let out = dir.path().join("no-fix.out.mcap");
    let err = process_fails(&log, &out, 1);
    assert!(
        err.contains("records skipped: /gnss/fix: 2197 no fix; /gnss/fix_velocity: 2197 no fix"),
        "{err}"
    );
}

/// Misleading errors (issue 14): a log whose clock jumps 3 years between two epochs ends
/// naming the jump (before: it was carried over as a gap, or ended in "innovation covariance
/// S not positive definite"); an IMU whose header stamps are all 0 ends naming that (before:
/// "the software DG never levelled").
#[test]
fn a_time_jump_and_unstamped_messages_are_named() {
    let dir = tempfile::tempdir().unwrap();
    const YEARS_3_S: i64 = 3 * 365 * 86_400;
    let log = dir.path().join("years.mcap");
    let mut t0 = None;
    rewrite(&sample(), &log, true, |_, _, t, data| {
        let t0 = *t0.get_or_insert(t);
        if t - t0 < 60_000_000_000 {
            return vec![(t, data.to_vec())];
        }
        let mut v: serde_json::Value = serde_json::from_slice(data).unwrap();
        let sec = v["timestamp"]["sec"].as_i64().unwrap();
        v["timestamp"]["sec"] = (sec + YEARS_3_S).into();
        vec![(
            t + YEARS_3_S as u64 * 1_000_000_000,
            serde_json::to_vec(&v).unwrap(),
        )]
    });
    let out = dir.path().join("years.out.mcap");
    let err = process_fails(&log, &out, 1);
    assert!(
        err.contains("years.mcap: the time jumps from t = ")
            && err.contains("(1095.0 days): a clock that jumped, or logs joined into one"),
        "{err}"
    );
    assert!(!out.exists());
    let log = dir.path().join("unstamped.mcap");
    rewrite(
        &shared().join("data/drive_0708.mcap"),
        &log,
        true,
        |topic, _, t, data| {
            let mut d = data.to_vec();
            if topic == "/imu/data" {
                d[4..12].fill(0);
            }
            vec![(t, d)]
        },
    );
    let err = process_fails(&log, &out, 1);
    assert!(
        err.contains("no IMU sample was usable: all were skipped; records skipped: /imu/data: 54858 zero stamp"),
        "{err}"
    );
}

/// Channels on different clocks, and a channel logged late (issue 14). The real drive with its
/// IMU stamped on a clock 3600.25 s behind (a boot clock) ends naming the offset and the key
/// (before: "the GNSS speed never exceeded 5 m/s"; `time_offset_s` was capped at ±60 s), and
/// with that key set gives the clean headings. The drive with every GNSS record written 3 s
/// after its stamp (a receiver logged late) is read whole: the reorder window widens to take
/// it (before: the GNSS records came "out of order", all dropped).
#[test]
fn a_boot_clock_is_named_and_a_channel_logged_late_is_waited_for() {
    let dir = tempfile::tempdir().unwrap();
    let drive = shared().join("data/drive_0708.mcap");
    let clean = dir.path().join("clean.out.mcap");
    process(&drive, &clean, &[]);
    let log = dir.path().join("boot-clock.mcap");
    drive_restamped(&log, |topic, _| {
        if topic == "/imu/data" {
            -3_600_250_000_000
        } else {
            0
        }
    });
    let out = dir.path().join("boot-clock.out.mcap");
    let err = process_fails(&log, &out, 1);
    assert!(
        err.contains(
            "boot-clock.mcap: the IMU's header stamps and the GNSS velocity's differ by 3600.2"
        ) && err.contains("set [imu] time_offset_s = 3600.25"),
        "{err}"
    );
    assert!(!out.exists());
    let config = dir.path().join("boot.toml");
    std::fs::write(&config, "[imu]\ntime_offset_s = 3600.25\n").unwrap();
    process(&log, &out, &["--config", config.to_str().unwrap()]);
    assert!(assert_within_3_sigma_of(&clean, &out, 1900) < 1e-6);
    // GNSS velocity and fixes written 3 s after their stamps, among the IMU's records.
    let log = dir.path().join("late.mcap");
    let late_ns = 3_000_000_000u64;
    let mut waiting: std::collections::VecDeque<(String, u64, Vec<u8>)> = Default::default();
    rewrite_to_topics(&drive, &log, true, &[], |topic, _, t, data| {
        if topic.starts_with("/gnss") {
            waiting.push_back((topic.to_string(), t + late_ns, data.to_vec()));
            return vec![];
        }
        let mut out = Vec::new();
        while waiting.front().is_some_and(|w| w.1 <= t) {
            out.push(waiting.pop_front().unwrap());
        }
        out.push((topic.to_string(), t, data.to_vec()));
        out
    });
    let out = dir.path().join("late.out.mcap");
    let r = process(&log, &out, &[]);
    assert!(
        r["channels"]["/gnss/fix_velocity"]
            .get("skipped")
            .is_none_or(|s| {
                s.as_object()
                    .unwrap()
                    .values()
                    .map(|v| v.as_u64().unwrap())
                    .sum::<u64>()
                    < 10
            }),
        "{}",
        r["channels"]
    );
    assert_within_3_sigma_of(&clean, &out, 1900);
}

/// The real drive written grouped by topic: every IMU record, then every fix, then every
/// velocity, in 1 MB chunks (with or without chunk indexes in the summary).
fn drive_grouped_by_topic(path: &Path, indexed: bool) {
    let buf = std::fs::read(shared().join("data/drive_0708.mcap")).unwrap();
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(1 << 20))
        .emit_chunk_indexes(indexed)
        .create(std::io::BufWriter::new(
            std::fs::File::create(path).unwrap(),
        ))
        .unwrap();
    let mut ids = BTreeMap::new();
    for topic in ["/tf_static", "/imu/data", "/gnss/fix", "/gnss/fix_velocity"] {
        for m in mcap::MessageStream::new(&buf).unwrap() {
            let m = m.unwrap();
            if m.channel.topic == topic {
                let id = copied_channel(&mut w, &mut ids, &m.channel);
                put(&mut w, id, m.sequence, m.log_time, &m.data);
            }
        }
    }
    w.finish().unwrap();
}

/// Records grouped by topic (a legal MCAP whose chunks overlap in log time) are read in
/// log-time order through the summary's chunk indexes (before: the GNSS records came "out of
/// order" and all were dropped); the headings are the clean run's. Without chunk indexes the
/// file cannot be put in order in bounded memory: one line says so and what to do.
#[test]
fn records_grouped_by_topic_are_read_in_log_time_order() {
    let dir = tempfile::tempdir().unwrap();
    let clean = dir.path().join("clean.out.mcap");
    process(&shared().join("data/drive_0708.mcap"), &clean, &[]);
    let log = dir.path().join("grouped.mcap");
    drive_grouped_by_topic(&log, true);
    let out = dir.path().join("grouped.out.mcap");
    let r = process(&log, &out, &[]);
    for topic in ["/imu/data", "/gnss/fix_velocity", "/gnss/fix"] {
        assert_eq!(
            r["channels"][topic]["skipped"],
            serde_json::json!({}),
            "{topic}: {}",
            r["channels"][topic]
        );
    }
    assert!(assert_within_3_sigma_of(&clean, &out, 2000) < 1e-6);
    let log = dir.path().join("grouped-unindexed.mcap");
    drive_grouped_by_topic(&log, false);
    let err = process_fails(&log, &out, 1);
    assert!(
        err.contains("grouped-unindexed.mcap: topic /gnss/fix_velocity: its records come more than the reorder window (2 s) after later records of other channels, 10 in a row: the file is not in log-time order"),
        "{err}"
    );
    // Indexed, but with one message outside the chunks (at the data section's end): not
    // merged (the merge reads chunks only, and would drop it), and the error says why.
    let log = dir.path().join("grouped-loose.mcap");
    drive_grouped_by_topic(&log, true);
    with_loose_message(&log);
    let err = process_fails(&log, &out, 1);
    assert!(
        err.contains("grouped-loose.mcap: topic /gnss/fix_velocity: its records come more than the reorder window (2 s) after later records of other channels, 10 in a row: the file's chunks overlap in log time and it also has messages outside chunks, which dgkf does not merge; sort the file (mcap sort)"),
        "{err}"
    );
}

/// Appends a copy of the file's first IMU message as a message record outside chunks, at the
/// end of the data section: the chunks keep their offsets; the summary's offsets and the
/// footer move on by its length, and the two CRCs that cover what moved are cleared (0: not
/// computed).
fn with_loose_message(path: &Path) {
    use mcap::records::op;
    let buf = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&buf).unwrap().unwrap();
    let imu = summary
        .channels
        .values()
        .find(|c| c.topic == "/imu/data")
        .unwrap();
    let first = mcap::MessageStream::new(&buf)
        .unwrap()
        .map(Result::unwrap)
        .find(|m| m.channel.id == imu.id)
        .unwrap();
    let mut record = vec![op::MESSAGE];
    record.extend_from_slice(&((2 + 4 + 8 + 8 + first.data.len()) as u64).to_le_bytes());
    record.extend_from_slice(&imu.id.to_le_bytes());
    record.extend_from_slice(&0u32.to_le_bytes());
    record.extend_from_slice(&first.log_time.to_le_bytes());
    record.extend_from_slice(&first.log_time.to_le_bytes());
    record.extend_from_slice(&first.data);
    let shift = record.len() as u64;
    // Footer: opcode, length, summary start, summary offset start, CRC; then the magic.
    let footer = buf.len() - 8 - (1 + 8 + 8 + 8 + 4);
    let u64_at = |at: usize| u64::from_le_bytes(buf[at..at + 8].try_into().unwrap());
    let summary_start = u64_at(footer + 9) as usize;
    // Data end: opcode, length, CRC (the record just before the summary).
    let data_end = summary_start - (1 + 8 + 4);
    assert_eq!(buf[data_end], op::DATA_END);
    let mut out = buf[..data_end].to_vec();
    out.extend_from_slice(&record);
    out.extend_from_slice(&buf[data_end..data_end + 9]);
    out.extend_from_slice(&0u32.to_le_bytes());
    let mut rest = buf[summary_start..].to_vec();
    let mut at = 0;
    while at < footer - summary_start {
        let len = u64::from_le_bytes(rest[at + 1..at + 9].try_into().unwrap()) as usize;
        if rest[at] == op::SUMMARY_OFFSET {
            let start = u64::from_le_bytes(rest[at + 10..at + 18].try_into().unwrap());
            rest[at + 10..at + 18].copy_from_slice(&(start + shift).to_le_bytes());
        }
        at += 9 + len;
    }
    let f = footer - summary_start;
    for field in [f + 9, f + 17] {
        let v = u64::from_le_bytes(rest[field..field + 8].try_into().unwrap());
        if v != 0 {
            rest[field..field + 8].copy_from_slice(&(v + shift).to_le_bytes());
        }
    }
    rest[f + 25..f + 29].copy_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&rest);
    std::fs::write(path, out).unwrap();
    // Still a valid MCAP, with every chunk where its index says.
    let patched = std::fs::read(path).unwrap();
    assert_eq!(
        mcap::MessageStream::new(&patched).unwrap().count(),
        mcap::MessageStream::new(&buf).unwrap().count() + 1
    );
    let again = mcap::Summary::read(&patched).unwrap().unwrap();
    assert_eq!(again.chunk_indexes, summary.chunk_indexes);
}

/// A channel whose message encoding says `json` but whose bytes are ROS 2 CDR is named as such
/// in the one-line error (before: "the GNSS speed never exceeded 5 m/s").
#[test]
fn cdr_bytes_under_a_json_encoding_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let buf = std::fs::read(shared().join("data/drive_0708.mcap")).unwrap();
    let log = dir.path().join("json-says.mcap");
    let mut w = mcap::WriteOptions::new()
        .create(std::io::BufWriter::new(
            std::fs::File::create(&log).unwrap(),
        ))
        .unwrap();
    let mut ids = BTreeMap::new();
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        let mut ch = (*m.channel).clone();
        if ch.topic == "/imu/data" {
            ch.message_encoding = "json".into();
        }
        let id = copied_channel(&mut w, &mut ids, &ch);
        put(&mut w, id, m.sequence, m.log_time, &m.data);
    }
    w.finish().unwrap();
    drop(w);
    let out = dir.path().join("json-says.out.mcap");
    let err = process_fails(&log, &out, 1);
    assert!(
        err.contains("no IMU sample was usable: all were skipped; records skipped: /imu/data: 54858 ROS 2 CDR bytes, not json"),
        "{err}"
    );
}

/// An IMU whose stamps jitter by ±4 ms at 100 Hz (so some go back from the one before) is put
/// in order, not skipped (before: 7 % of the samples were "timestamp backwards" at ±8 ms);
/// the headings stay within 3σ + 0.5° of the clean run's.
#[test]
fn a_jittery_imu_is_put_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let drive = shared().join("data/drive_0708.mcap");
    let clean = dir.path().join("clean.out.mcap");
    process(&drive, &clean, &[]);
    let log = dir.path().join("jitter.mcap");
    let mut state = 0x2545_f491_4f6c_dd1du64;
    drive_restamped(&log, |topic, _| {
        if topic != "/imu/data" {
            return 0;
        }
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % 8_000_001) as i64 - 4_000_000
    });
    let out = dir.path().join("jitter.out.mcap");
    let r = process(&log, &out, &[]);
    assert_eq!(
        r["channels"]["/imu/data"]["skipped"],
        serde_json::json!({}),
        "{r}"
    );
    assert_within_3_sigma_of(&clean, &out, 2000);
}

/// A receiver whose positions all move 500 m from its 1000th fix on (a datum or correction
/// service change) re-anchors the software DG's position after 8 rejected fixes (before: the
/// 500 m residual was fused, NIS 80 000 on average and the latency probe's minimum lost);
/// the headings are the clean run's.
#[test]
fn a_permanent_position_shift_re_anchors() {
    let dir = tempfile::tempdir().unwrap();
    let clean = dir.path().join("clean.out.mcap");
    let rc = process(&shared().join("data/drive_0708.mcap"), &clean, &[]);
    let log = drive_with_fixes(
        dir.path(),
        "shift",
        |i, f| {
            let north_deg = if i >= 1000 { 500.0 / 111_000.0 } else { 0.0 };
            (f.status, f.latitude_deg + north_deg, f.longitude_deg)
        },
        |_| false,
    );
    let out = dir.path().join("shift.out.mcap");
    let r = process(&log, &out, &[]);
    assert_eq!(r["gnss"]["position_outliers"], 8, "{}", r["gnss"]);
    let latency = |r: &serde_json::Value| r["gnss"]["latency"]["latency_s"].as_f64().unwrap();
    assert!((latency(&r) - latency(&rc)).abs() < 1e-3, "{}", r["gnss"]);
    let nis = |r: &serde_json::Value| r["gnss"]["nis_mean"].as_f64().unwrap();
    assert!(nis(&r) < 1.1 * nis(&rc), "{} vs {}", nis(&r), nis(&rc));
    let worst = assert_within_3_sigma_of(&clean, &out, 1900);
    assert!(worst < SAME_AS_CLEAN_DEG, "{worst}°");
}

#[test]
fn imu_logs_coast_through_outages_whatever_their_gnss_rate() {
    // The simulator's GNSS records fall on IMU sample times, so the coast epoch due at the
    // end of an outage, or 1 s after the last record with 1 Hz GNSS, is at the time of the
    // next record: that record is the epoch there (no second epoch at one time).
    let dir = tempfile::tempdir().unwrap();
    for gnss_rate_hz in [4.0, 1.0] {
        let mut sc = dgkf_sim::imu::ImuScenario::built_in("imu-drive").unwrap();
        sc.gnss_rate_hz = gnss_rate_hz;
        let input = dir.path().join(format!("imu-{gnss_rate_hz}.mcap"));
        dgkf_sim::imu::simulate_imu(&sc, 3, &input).unwrap();
        let out = dir.path().join(format!("imu-{gnss_rate_hz}.out.mcap"));
        let r = process(&input, &out, &["--smooth", "--gnss-outage", "100:30"]);
        let (ch, _) = read_mcap(&out);
        for topic in ["/dgkf/forward/heading", "/dgkf/smoothed/heading"] {
            let t: Vec<i64> = ch[topic].messages.iter().map(|m| time_ns(&m.1)).collect();
            assert!(
                t.windows(2).all(|w| w[1] > w[0]),
                "{topic} at {gnss_rate_hz} Hz"
            );
        }
        // Inside the 30 s outage: from 1 s after its last record, one coast epoch per GNSS
        // interval.
        let coast = r["gnss"]["coast_epochs"].as_u64().unwrap() as f64;
        let expected = (30.0 - 1.0) * gnss_rate_hz;
        assert!(
            (coast - expected).abs() <= 1.0,
            "{coast} coast epochs at {gnss_rate_hz} Hz, {expected} expected"
        );
    }
}
