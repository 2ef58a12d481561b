//! Inputs of flight stacks (issue 13), through the real binary: px4_msgs logs decoded by the
//! schema text they carry (SensorCombined + SensorGps of two versions, and an older
//! VehicleGpsPosition), mavros' TwistStamped GNSS velocity, and a NavSatFix-only log whose
//! velocity is derived from the positions. The px4 logs are the simulated ROS 2 drive
//! transcoded (`dgkf_sim::px4`), so each run can be held against the ROS run of the same drive.

mod common;
use common::*;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use dgkf_sim::px4::{transcode_to_px4, GpsLayout, ATTITUDE_TOPIC, GPS_TOPIC, IMU_TOPIC};

/// A folder for this file's logs (kept under the target directory).
fn dir() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("px4-tests");
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Headings of one output: (time ns, heading deg) of the forward and the smoothed track.
struct Headings {
    forward: Vec<(i64, f64)>,
    smoothed: Vec<(i64, f64)>,
}

fn headings(out: &Path) -> Headings {
    let (o, _) = read_mcap(out);
    let track = |topic: &str| -> Vec<(i64, f64)> {
        o.get(topic)
            .map(|c| {
                c.messages
                    .iter()
                    .map(|(_, m)| (time_ns(m), m["heading_deg"].as_f64().unwrap()))
                    .collect()
            })
            .unwrap_or_default()
    };
    Headings {
        forward: track("/dgkf/forward/heading"),
        smoothed: track("/dgkf/smoothed/heading"),
    }
}

/// The largest heading difference between two tracks with the same epochs, deg.
fn largest_difference_deg(a: &[(i64, f64)], b: &[(i64, f64)]) -> f64 {
    assert!(!a.is_empty());
    assert_eq!(a.len(), b.len(), "epochs");
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            assert_eq!(x.0, y.0, "epoch times");
            dgkf_core::units::heading_difference_deg(x.1, y.1).abs()
        })
        .fold(0.0, f64::max)
}

/// The simulated ROS 2 drive (`imu-drive-ros`, seed 1) and its `--smooth` run.
struct Reference {
    log: PathBuf,
    headings: Headings,
    report: serde_json::Value,
}

fn reference() -> &'static Reference {
    static R: OnceLock<Reference> = OnceLock::new();
    R.get_or_init(|| {
        let log = dir().join("ros.mcap");
        let sc = dgkf_sim::imu::ImuScenario::built_in("imu-drive-ros").unwrap();
        dgkf_sim::imu::simulate_imu(&sc, 1, &log).unwrap();
        let out = dir().join("ros.out.mcap");
        let report = process(&log, &out, &["--smooth"]);
        Reference {
            log,
            headings: headings(&out),
            report,
        }
    })
}

/// `dgkf info` of `log`: the role column of each topic.
fn info_roles(log: &Path) -> BTreeMap<String, String> {
    let out = dgkf(&["info", log.to_str().unwrap()]);
    assert!(out.status.success());
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .filter(|l| l.starts_with('/'))
        .map(|l| {
            let cols: Vec<&str> = l.split_whitespace().collect();
            (cols[0].to_string(), cols[cols.len() - 1].to_string())
        })
        .collect()
}

#[test]
fn a_px4_log_gives_the_ros_logs_headings_at_every_epoch() {
    let r = reference();
    let px4 = dir().join("px4-f64.mcap");
    let stats = transcode_to_px4(&r.log, &px4, GpsLayout::SensorGpsF64, None).unwrap();
    assert!(stats.imu > 20_000 && stats.gnss > 1000, "{stats:?}");
    let roles = info_roles(&px4);
    assert_eq!(roles[IMU_TOPIC], "imu");
    assert_eq!(roles[GPS_TOPIC], "gnss");
    assert_eq!(roles["/truth"], "truth");
    let out = dir().join("px4-f64.out.mcap");
    let report = process(&px4, &out, &["--smooth"]);
    assert_eq!(report["epochs"], r.report["epochs"]);
    let h = headings(&out);
    let fwd = largest_difference_deg(&h.forward, &r.headings.forward);
    let smo = largest_difference_deg(&h.smoothed, &r.headings.smoothed);
    assert!(fwd < 0.01 && smo < 0.01, "forward {fwd}°, smoothed {smo}°");
    let ch = &report["channels"];
    assert_eq!(ch[IMU_TOPIC]["role"], "imu");
    assert_eq!(ch[IMU_TOPIC]["used"], stats.imu as u64);
    assert_eq!(ch[GPS_TOPIC]["used"], stats.gnss as u64);
}

#[test]
fn two_gnss_layouts_of_the_same_readings_give_the_same_run() {
    let r = reference();
    let runs: Vec<Headings> = [GpsLayout::SensorGpsV114, GpsLayout::VehicleGpsPositionOld]
        .into_iter()
        .map(|layout| {
            let px4 = dir().join(format!("px4-{layout:?}.mcap"));
            transcode_to_px4(&r.log, &px4, layout, None).unwrap();
            let roles = info_roles(&px4);
            assert_eq!(roles[GPS_TOPIC], "gnss", "{layout:?}");
            let out = dir().join(format!("px4-{layout:?}.out.mcap"));
            process(&px4, &out, &[]);
            headings(&out)
        })
        .collect();
    // The same numbers from two layouts: the same headings.
    let d = largest_difference_deg(&runs[0].forward, &runs[1].forward);
    assert!(d < 1e-9, "{d}°");
    // 1e-7° positions (~1 cm, half the simulated 2 cm sigma of the position updates) instead
    // of float64 move the heading a little (0.033° measured).
    let d = largest_difference_deg(&runs[0].forward, &r.headings.forward);
    assert!(d < 0.1, "{d}°");
}

/// Rewrites `input` into `output` message by message: `f` gives each message's replacements
/// as (topic, schema name, schema text, data); the channels are declared on first use.
fn rewrite(
    input: &Path,
    output: &Path,
    mut f: impl FnMut(usize, &mcap::Message) -> Vec<(String, String, Vec<u8>, Vec<u8>)>,
) {
    let buf = std::fs::read(input).unwrap();
    let file = std::io::BufWriter::new(std::fs::File::create(output).unwrap());
    let mut w = mcap::Writer::new(file).unwrap();
    let mut ids = BTreeMap::new();
    for (k, m) in mcap::MessageStream::new(&buf).unwrap().enumerate() {
        let m = m.unwrap();
        for (topic, schema, text, data) in f(k, &m) {
            let ch = match ids.get(&topic) {
                Some(&id) => id,
                None => {
                    let enc = if schema.starts_with("dgkf.") {
                        "jsonschema"
                    } else {
                        "ros2msg"
                    };
                    let sid = w.add_schema(&schema, enc, &text).unwrap();
                    let msg_enc = if enc == "jsonschema" { "json" } else { "cdr" };
                    let id = w
                        .add_channel(sid, &topic, msg_enc, &BTreeMap::new())
                        .unwrap();
                    ids.insert(topic.clone(), id);
                    id
                }
            };
            put(&mut w, ch, m.sequence, m.log_time, &data);
        }
    }
    w.finish().unwrap();
}

/// The message as it is.
fn same(m: &mcap::Message) -> Vec<(String, String, Vec<u8>, Vec<u8>)> {
    let s = m.channel.schema.as_ref().unwrap();
    vec![(
        m.channel.topic.clone(),
        s.name.clone(),
        s.data.to_vec(),
        m.data.to_vec(),
    )]
}

#[test]
fn bad_px4_messages_are_skipped_and_counted_and_a_bad_schema_names_its_field() {
    let r = reference();
    let px4 = dir().join("px4-for-bad.mcap");
    transcode_to_px4(&r.log, &px4, GpsLayout::SensorGpsF64, None).unwrap();
    let bad = dir().join("px4-bad.mcap");
    let (mut imu, mut gps) = (0, 0);
    rewrite(&px4, &bad, |_, m| {
        let mut out = same(m);
        let data = &mut out[0].3;
        if m.channel.topic == IMU_TOPIC {
            imu += 1;
            match imu {
                5000 => data.truncate(20),
                // accelerometer_timestamp_relative at 24 after the header: invalid.
                6000 => data[28..32].copy_from_slice(&i32::MAX.to_le_bytes()),
                _ => {}
            }
        } else if m.channel.topic == GPS_TOPIC {
            gps += 1;
            if gps == 300 {
                // fix_type at 64 after the header (f64 latitude at 24, …): a 2D fix.
                data[68] = 2;
            }
        }
        out
    });
    let report = process(&bad, &dir().join("px4-bad.out.mcap"), &[]);
    let ch = &report["channels"];
    assert_eq!(ch[IMU_TOPIC]["skipped"]["truncated cdr"], 1, "{ch}");
    assert_eq!(ch[IMU_TOPIC]["skipped"]["invalid accelerometer"], 1, "{ch}");
    assert_eq!(ch[GPS_TOPIC]["skipped"]["no fix"], 1, "{ch}");

    // A SensorCombined definition without gyro_rad: one line naming the topic and field.
    let broken = dir().join("px4-broken-schema.mcap");
    rewrite(&px4, &broken, |k, m| {
        let mut out = if k < 2000 { same(m) } else { Vec::new() };
        if let Some(o) = out.first_mut().filter(|o| o.0 == IMU_TOPIC) {
            o.2 = String::from_utf8(o.2.clone())
                .unwrap()
                .replace("float32[3] gyro_rad", "float32[3] gyro")
                .into_bytes();
        }
        out
    });
    let err = dgkf_fails(
        &[
            "process",
            broken.to_str().unwrap(),
            "-o",
            dir().join("x.mcap").to_str().unwrap(),
        ],
        1,
    );
    assert!(
        err.contains("topic /fmu/out/sensor_combined")
            && err.contains("px4_msgs/SensorCombined: field `gyro_rad` is missing"),
        "{err}"
    );
}

/// `geometry_msgs/msg/TwistStamped` (linear ENU, no covariance) of `(east, north, up)`.
fn twist_stamped(stamp_ns: i64, linear: [f64; 3]) -> Vec<u8> {
    let mut w = dgkf_writer::CdrWriter::default();
    w.header(stamp_ns, "gps");
    for v in [linear[0], linear[1], linear[2], 0.0, 0.0, 0.0] {
        w.f64(v);
    }
    w.finish()
}

#[test]
fn mavros_twist_stamped_on_a_gps_topic_is_the_gnss_velocity() {
    let r = reference();
    let mavros = dir().join("mavros.mcap");
    let stamped = "geometry_msgs/msg/TwistStamped".to_string();
    rewrite(&r.log, &mavros, |_, m| {
        if m.channel.topic != "/gnss/fix_velocity" {
            return same(m);
        }
        let t = dgkf_reader::cdr::twist_with_covariance_stamped(&m.data).unwrap();
        vec![
            // Another twist first (its channel comes first): not a GNSS topic, not used.
            (
                "/mavros/local_position/velocity_body".into(),
                stamped.clone(),
                Vec::new(),
                twist_stamped(t.stamp_ns, [50.0, 0.0, 0.0]),
            ),
            (
                "/mavros/global_position/raw/gps_vel".into(),
                stamped.clone(),
                Vec::new(),
                twist_stamped(t.stamp_ns, t.linear),
            ),
        ]
    });
    let roles = info_roles(&mavros);
    assert_eq!(roles["/mavros/global_position/raw/gps_vel"], "gnss");
    assert_eq!(roles["/mavros/local_position/velocity_body"], "-");
    // No covariance: the configured default sigma, here the simulated receiver's 0.05 m/s.
    let cfg = dir().join("mavros.toml");
    std::fs::write(&cfg, "[gnss]\nvelocity_sigma_mps = 0.05\n").unwrap();
    let out = dir().join("mavros.out.mcap");
    process(
        &mavros,
        &out,
        &["--smooth", "--config", cfg.to_str().unwrap()],
    );
    let h = headings(&out);
    let d = largest_difference_deg(&h.smoothed, &r.headings.smoothed);
    assert!(d < 0.01, "{d}°");
}

#[test]
fn a_navsatfix_only_log_derives_its_velocity_from_the_positions() {
    let r = reference();
    let fixes = dir().join("fix-only.mcap");
    rewrite(&r.log, &fixes, |_, m| {
        if m.channel.topic == "/gnss/fix_velocity" {
            Vec::new()
        } else {
            same(m)
        }
    });
    let info = dgkf(&["info", fixes.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(
        text.contains("no GNSS velocity channel: process derives the velocity from the positions of /gnss/fix"),
        "{text}"
    );
    let out = dir().join("fix-only.out.mcap");
    let rep = out.with_extension("report.json");
    let err = dgkf_ok(&[
        "process",
        fixes.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--report",
        rep.to_str().unwrap(),
        "--smooth",
    ]);
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(&rep).unwrap()).unwrap();
    let fix = &report["channels"]["/gnss/fix"];
    let derived = fix["derived_velocities"].as_u64().unwrap();
    // One velocity at each fix but the first and the last (central differences).
    assert_eq!(derived + 2, fix["used"].as_u64().unwrap(), "{fix}");
    assert!(
        err.contains(&format!(
            "{derived} velocities derived from the positions of /gnss/fix"
        )),
        "{err}"
    );
    let rms = report["truth"]["smoothed"]["rms_arcmin"].as_f64().unwrap();
    let reference_rms = r.report["truth"]["smoothed"]["rms_arcmin"]
        .as_f64()
        .unwrap();
    eprintln!("smoothed rms: derived {rms}', ros {reference_rms}'");
    // Measured: 3.27' both (√2 · 2 cm / 0.5 s = 0.06 m/s, near the receiver's own 0.05 m/s, pins the
    // heading as well as the receiver's own velocity here).
    assert!(rms < 1.5 * reference_rms, "{rms}' vs {reference_rms}'");
}

/// Every attitude sample the reader streams from `log`, with the true heading at its time.
fn attitudes_against_truth(log: &Path) -> Vec<(dgkf_reader::AttitudeSample, f64)> {
    use dgkf_reader::{McapSource, Sample, SampleStream, StreamOptions};
    let mut stream = SampleStream::new(McapSource::open(log).unwrap(), StreamOptions::default());
    let (mut truth, mut attitudes) = (BTreeMap::new(), Vec::new());
    while let Some(s) = stream.next_sample() {
        match s.unwrap() {
            Sample::Truth(t) => {
                truth.insert(t.time_ns, t.heading_deg);
            }
            Sample::Attitude(a) => attitudes.push(a),
            _ => {}
        }
    }
    attitudes
        .into_iter()
        .map(|a| (a, truth[&a.time_ns]))
        .collect()
}

/// `dgkf simulate --scenario multirotor --encoding px4`: SensorCombined, SensorGps and the
/// truth's VehicleAttitude with their PX4 definitions; processed, the same headings as the
/// ROS 2 encoding of the same seed.
#[test]
fn the_multirotor_in_px4_gives_the_ros_encodings_headings() {
    let (ros, px4) = (
        dir().join("multirotor-ros.mcap"),
        dir().join("multirotor-px4.mcap"),
    );
    for (log, extra) in [(&ros, None), (&px4, Some("px4"))] {
        let mut args = vec!["simulate", "--scenario", "multirotor", "--seed", "3", "-o"];
        args.push(log.to_str().unwrap());
        if let Some(e) = extra {
            args.extend(["--encoding", e]);
        }
        dgkf_ok(&args);
    }
    let roles = info_roles(&px4);
    assert_eq!(roles[IMU_TOPIC], "imu");
    assert_eq!(roles[GPS_TOPIC], "gnss");
    assert_eq!(roles[ATTITUDE_TOPIC], "attitude");
    let (ch, _) = read_mcap(&px4);
    assert_eq!(ch[ATTITUDE_TOPIC].schema, "px4_msgs/msg/VehicleAttitude");
    assert!(ch[ATTITUDE_TOPIC].schema_text.contains("float32[4] q"));
    assert!(
        !ch.contains_key("/tf_static"),
        "the mounting is in SensorCombined"
    );

    // The attitude samples reach the stream API, one per IMU sample, with the true heading
    // (float32 quaternion components: 1e-7 relative, a few 1e-5 degrees).
    let att = attitudes_against_truth(&px4);
    assert_eq!(att.len(), ch[IMU_TOPIC].messages.len());
    for (a, truth) in &att {
        let h = a.heading_deg(None).unwrap();
        let d = dgkf_core::units::heading_difference_deg(h, *truth).abs();
        assert!(d < 1e-4, "{a:?}: {h}° vs the truth's {truth}°");
    }
    // The ROS 2 simulator's Imu says it has no orientation (covariance[0] = −1).
    assert!(attitudes_against_truth(&ros).is_empty());

    let (ros_out, px4_out) = (
        dir().join("multirotor-ros.out.mcap"),
        dir().join("multirotor-px4.out.mcap"),
    );
    let r = process(&ros, &ros_out, &["--smooth"]);
    let p = process(&px4, &px4_out, &["--smooth"]);
    assert_eq!(p["epochs"], r["epochs"]);
    let (hr, hp) = (headings(&ros_out), headings(&px4_out));
    let fwd = largest_difference_deg(&hp.forward, &hr.forward);
    let smo = largest_difference_deg(&hp.smoothed, &hr.smoothed);
    eprintln!("multirotor px4 vs ros: forward {fwd}°, smoothed {smo}°");
    // Not bit-identical: PX4's float32 rates and specific forces (1e-7 relative: ~1e-7 rad/s
    // on a 1 rad/s turn, ~1e-6 m/s² of gravity) and float32 NED velocities (~1e-6 m/s) stand
    // for the ROS log's float64, and the mounting is applied once more in f64. Measured:
    // 1.7e-6° forward, 6e-7° smoothed; the bound leaves 50 times that, far below anything a
    // changed decision (a rejected update, another rest period) would give (tenths of a degree).
    assert!(fwd < 1e-4 && smo < 1e-4, "forward {fwd}°, smoothed {smo}°");

    // The report's `reference.*`: the headings against the log's own VehicleAttitude — here
    // the truth's, so the same as `truth.*` (which is in arcmin); none for the ROS log.
    assert!(r.get("reference").is_none(), "{r}");
    for track in ["forward", "smoothed"] {
        let reference = &p["reference"][track];
        let truth = &p["truth"][track];
        let rms = reference["rms_deg"].as_f64().unwrap();
        let true_rms = truth["rms_arcmin"].as_f64().unwrap() / 60.0;
        eprintln!("multirotor px4 {track}: {rms}° RMS vs VehicleAttitude, {true_rms}° vs truth");
        assert!((rms - true_rms).abs() < 1e-4, "{reference} vs {truth}");
        assert_eq!(reference["epochs"], truth["epochs"]);
        let p95 = reference["p95_deg"].as_f64().unwrap();
        assert!((p95 - truth["p95_arcmin"].as_f64().unwrap() / 60.0).abs() < 0.02 * p95);
    }
}
