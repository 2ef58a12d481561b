//! ROS 2 CDR input: the real drive decodes (checked against its README), and a DG log whose
//! GNSS comes as ROS messages processes end to end, with a truncated CDR record skipped.

mod common;
use common::*;

use dgkf_reader::{McapSource, Sample, SampleStream, StreamOptions};
use std::collections::BTreeMap;

#[test]
fn real_drive_decodes_every_ros_channel() {
    let path = shared().join("data/drive_0708.mcap");
    let mut s = SampleStream::new(McapSource::open(&path).unwrap(), StreamOptions::default());
    let (mut imu, mut gnss) = (Vec::new(), Vec::new());
    while let Some(x) = s.next_sample() {
        match x.unwrap() {
            Sample::Imu(i) => imu.push(i),
            Sample::Gnss(g) => gnss.push(g),
            _ => {}
        }
    }
    let stats = s.stats();
    assert_eq!(stats["/imu/data"].used, 54858, "{:?}", stats["/imu/data"]);
    assert_eq!(imu.len(), 54858);
    assert_eq!(stats["/gnss/fix"].used, 2197);
    assert!(gnss.len() >= 2190, "{}", gnss.len());
    // Near 40.097 N, 105.147 W; sigma from the covariance ≈ 0.05–0.06 m/s.
    let g = gnss[gnss.len() / 2];
    assert!(
        (g.latitude_deg - 40.097).abs() < 0.01 && (g.longitude_deg + 105.147).abs() < 0.01,
        "{g:?}"
    );
    let sig = g.velocity_sigma_mps.unwrap();
    assert!((0.03..0.1).contains(&sig), "{sig}");
    // At rest at the start the accelerometer reads ≈ g, mostly on its z axis (the mount is
    // turned ~180° about z: R_base_from_imu[2][2] = 0.993), and the rotated reading on
    // base_link z is ≈ +9.8 as the README says.
    let a = imu[10].linear_acceleration_mps2;
    let norm = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    assert!((norm - 9.8).abs() < 0.3 && a[2] > 9.0, "{a:?}");
    let base_z = 0.117716 * a[0] + 0.011024 * a[1] + 0.992986 * a[2];
    assert!((base_z - 9.8).abs() < 0.3, "{base_z}");
    // /tf_static: base_link → imu_link with the README's rotation (R[0][0] = −0.98866).
    let t = &s.frames().transforms;
    assert_eq!(t.len(), 1);
    assert_eq!(
        (t[0].frame_id.as_str(), t[0].child_frame_id.as_str()),
        ("base_link", "imu_link")
    );
    let [x, y, z, w] = t[0].rotation;
    let r00 = 1.0 - 2.0 * (y * y + z * z);
    let r10 = 2.0 * (x * y + z * w);
    assert!(
        (r00 + 0.98866).abs() < 1e-4 && (r10 - 0.093239).abs() < 1e-4,
        "{:?}",
        t[0].rotation
    );
}

fn twist(stamp_ns: i64, ve: f64, vn: f64, var: f64) -> Vec<u8> {
    let mut w = dgkf_writer::CdrWriter::default();
    w.header(stamp_ns, "gnss");
    for v in [ve, vn, 0.0, 0.0, 0.0, 0.0] {
        w.f64(v);
    }
    for i in 0..36 {
        w.f64(if i == 0 || i == 7 { var } else { 0.0 });
    }
    w.finish()
}

fn fix(stamp_ns: i64, lat: f64, lon: f64) -> Vec<u8> {
    let mut w = dgkf_writer::CdrWriter::default();
    w.header(stamp_ns, "gnss")
        .u8(2)
        .u16(1)
        .f64(lat)
        .f64(lon)
        .f64(150.0);
    for _ in 0..9 {
        w.f64(0.0004);
    }
    w.u8(2);
    w.finish()
}

#[test]
fn dg_log_with_ros_gnss_processes_and_skips_truncated_cdr() {
    let dir = tempfile::tempdir().unwrap();
    let native = root().join("data/sample.mcap");
    let buf = std::fs::read(&native).unwrap();
    let mixed = dir.path().join("mixed.mcap");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&mixed).unwrap());
        let mut w = mcap::Writer::new(f).unwrap();
        let dg_schema = w
            .add_schema("dgkf.DirectionalGyro", "jsonschema", b"{}")
            .unwrap();
        let dg = w
            .add_channel(dg_schema, "/dg", "json", &BTreeMap::new())
            .unwrap();
        let tw_schema = w
            .add_schema(
                "geometry_msgs/msg/TwistWithCovarianceStamped",
                "ros2msg",
                b"",
            )
            .unwrap();
        let tw = w
            .add_channel(tw_schema, "/gnss/fix_velocity", "cdr", &BTreeMap::new())
            .unwrap();
        let fx_schema = w
            .add_schema("sensor_msgs/msg/NavSatFix", "ros2msg", b"")
            .unwrap();
        let fx = w
            .add_channel(fx_schema, "/gnss/fix", "cdr", &BTreeMap::new())
            .unwrap();
        let mut put = |ch: u16, t: u64, data: &[u8]| put(&mut w, ch, 0, t, data);
        let mut n = 0;
        for m in mcap::MessageStream::new(&buf).unwrap() {
            let m = m.unwrap();
            match m.channel.topic.as_str() {
                "/dg" => put(dg, m.log_time, &m.data),
                "/gnss" => {
                    let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                    let t = time_ns(&v);
                    let get = |k: &str| v[k].as_f64().unwrap();
                    put(
                        fx,
                        m.log_time,
                        &fix(t, get("latitude_deg"), get("longitude_deg")),
                    );
                    let bytes = twist(t, get("velocity_east_mps"), get("velocity_north_mps"), 0.01);
                    if n == 500 {
                        put(tw, m.log_time, &bytes[..bytes.len() - 9]); // truncated
                    } else if n == 600 {
                        put(tw, m.log_time, &twist(t, f64::NAN, 1.0, 0.01)); // NaN velocity
                    } else if n == 700 {
                        // A stamp whose nanosec is not below 1e9 (read as +1.5 s before).
                        let mut b = bytes.clone();
                        b[8..12].copy_from_slice(&1_500_000_000u32.to_le_bytes());
                        put(tw, m.log_time, &b);
                    } else {
                        put(tw, m.log_time, &bytes);
                    }
                    n += 1;
                }
                _ => {}
            }
        }
        w.finish().unwrap();
    }
    let out = dir.path().join("o.mcap");
    let r = process(&mixed, &out, &[]);
    assert_eq!(r["channels"]["/gnss/fix_velocity"]["role"], "gnss");
    assert_eq!(
        r["channels"]["/gnss/fix_velocity"]["skipped"]["truncated cdr"],
        1
    );
    assert_eq!(
        r["channels"]["/gnss/fix_velocity"]["skipped"]["not finite"],
        1
    );
    assert_eq!(
        r["channels"]["/gnss/fix_velocity"]["skipped"]["out of range"], 1,
        "{}",
        r["channels"]["/gnss/fix_velocity"]
    );
    assert_eq!(r["gnss"]["epochs"], 1197);
    let (ch, _) = read_mcap(&out);
    // The three skipped records and the run's summary line.
    assert_eq!(ch["/dgkf/log"].messages.len(), 4);
    assert_eq!(
        ch["/gnss/fix_velocity"].encoding, "cdr",
        "ROS channels pass through"
    );
}

/// The strapdown core on the real drive's first seconds (at rest): the mounting from
/// `/tf_static` is the README's matrix, levelling puts the rotated specific force on base_link's
/// up axis, and the uncorrected mechanisation turns at the large z-gyro bias (the README's
/// "about −620 deg/h": base_link's z rate averages +625 deg/h at rest, a counter-clockwise turn,
/// so the heading reading falls at that rate less the vertical Earth rate).
#[test]
fn real_drive_mounting_levelling_and_raw_heading_drift() {
    use dgkf_nav::{level_from_specific_force, Mounting, Strapdown};
    use nalgebra::{Matrix3, Vector3};
    let path = shared().join("data/drive_0708.mcap");
    let mut s = SampleStream::new(McapSource::open(&path).unwrap(), StreamOptions::default());
    let mut imu = Vec::new();
    while let Some(x) = s.next_sample() {
        if let Sample::Imu(i) = x.unwrap() {
            imu.push(i);
            if imu.len() == 1000 {
                break;
            }
        }
    }
    let [x, y, z, w] = s.frames().transforms[0].rotation;
    let m = Mounting::from_ros_quaternion(x, y, z, w).unwrap();
    let readme = Matrix3::new(
        -0.98866, -0.092586, 0.118231, 0.093239, -0.995644, 0.0, 0.117716, 0.011024, 0.992986,
    );
    assert!((m.matrix() - readme).abs().max() < 1e-5, "{}", m.matrix());
    let base = |v: [f64; 3]| m.to_base(&Vector3::from(v));
    // Levelling on the first second (the car is at rest).
    let f_mean = imu[..100]
        .iter()
        .map(|i| base(i.linear_acceleration_mps2))
        .sum::<Vector3<f64>>()
        / 100.0;
    assert!(f_mean.z > 9.7 && f_mean.xy().norm() < 0.3, "{f_mean}");
    let q = level_from_specific_force(&f_mean, 0.0).unwrap();
    let mut sd = Strapdown::new(q, 40.097f64.to_radians(), -105.147f64.to_radians(), 1600.0);
    for k in 1..1000 {
        let dt = (imu[k].time_ns - imu[k - 1].time_ns) as f64 * 1e-9;
        let i = imu[k - 1];
        sd.step(
            &base(i.angular_velocity_radps),
            &base(i.linear_acceleration_mps2),
            dt,
        );
    }
    let span_s = (imu[999].time_ns - imu[0].time_ns) as f64 * 1e-9;
    let z_rate_deg_h = imu[..999]
        .iter()
        .map(|i| base(i.angular_velocity_radps).z)
        .sum::<f64>()
        / 999.0
        * 3600f64.to_degrees();
    assert!((550.0..700.0).contains(&z_rate_deg_h), "{z_rate_deg_h}");
    let earth_up_deg_h = 15.041 * 40.097f64.to_radians().sin();
    let drift_deg_h = ((sd.heading_deg() + 180.0).rem_euclid(360.0) - 180.0) / span_s * 3600.0;
    assert!(
        (drift_deg_h + (z_rate_deg_h - earth_up_deg_h)).abs() < 0.01 * z_rate_deg_h,
        "heading drift {drift_deg_h} deg/h, z rate {z_rate_deg_h} deg/h"
    );
}

/// Every message of a ROS 1 MCAP written by an independent writer (`rosbags`, via
/// tests/data/make_ros1.py) decodes to the same sample as its ROS 2 original: Imu, NavSatFix,
/// TwistWithCovarianceStamped, TwistStamped and TFMessage, from `ros1` messages with
/// `ros1msg` schemas named `pkg/Type` (before: not read at all).
#[test]
fn a_ros1_mcap_decodes_as_its_ros2_original() {
    use dgkf_reader::decode::ChannelDecoder;
    use dgkf_reader::samples::{ros2_schema_name, ROLES};
    let read = |name: &str| std::fs::read(root().join("tests/data").join(name)).unwrap();
    let (ros1, ros2) = (read("ros1_pair.ros1.mcap"), read("ros1_pair.ros2.mcap"));
    let decode = |m: &mcap::Message| {
        let schema = m.channel.schema.as_deref().unwrap();
        let name = ros2_schema_name(&schema.name);
        let role = ROLES
            .into_iter()
            .find(|r| r.schemas().contains(&&*name))
            .unwrap_or_else(|| panic!("{name}"));
        let decoder = ChannelDecoder::for_schema(Some(schema)).unwrap();
        decoder
            .decode(role, &m.channel.message_encoding, &m.data)
            .unwrap()
    };
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    let ros2_messages = mcap::MessageStream::new(&ros2).unwrap();
    for (a, b) in mcap::MessageStream::new(&ros1).unwrap().zip(ros2_messages) {
        let (a, b) = (a.unwrap(), b.unwrap());
        assert_eq!(a.channel.topic, b.channel.topic);
        assert_eq!(
            (
                a.channel.message_encoding.as_str(),
                b.channel.message_encoding.as_str()
            ),
            ("ros1", "cdr")
        );
        assert_eq!(
            decode(&a),
            decode(&b),
            "{} at {}",
            a.channel.topic,
            a.log_time
        );
        *counts.entry(a.channel.topic.clone()).or_default() += 1;
    }
    assert_eq!(
        counts,
        BTreeMap::from([
            ("/gnss/fix".to_string(), 13),
            ("/gnss/fix_velocity".to_string(), 13),
            ("/gps/vel".to_string(), 13),
            ("/imu/data".to_string(), 301),
            ("/tf_static".to_string(), 1),
        ])
    );
}

/// ROS 1 serialisation of the drive's message types (little-endian, packed, strings without
/// the NUL, a header with `seq` and an unsigned time), from their decoded ROS 2 fields.
struct Ros1(Vec<u8>);

impl Ros1 {
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f64s(&mut self, v: &[f64]) -> &mut Self {
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
        self
    }
    fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32);
        self.0.extend_from_slice(s.as_bytes());
        self
    }
    fn header(&mut self, stamp_ns: i64, frame: &str) -> &mut Self {
        self.u32(0)
            .u32((stamp_ns / 1_000_000_000) as u32)
            .u32((stamp_ns % 1_000_000_000) as u32)
            .string(frame)
    }
}

/// The message `data` of ROS 2 type `schema`, re-encoded for ROS 1.
fn to_ros1(schema: &str, data: &[u8]) -> Vec<u8> {
    use dgkf_reader::cdr;
    let mut w = Ros1(Vec::new());
    match schema {
        "sensor_msgs/msg/Imu" => {
            let m = cdr::imu(data).unwrap();
            w.header(m.stamp_ns, &m.frame_id)
                .f64s(&m.orientation_xyzw)
                .f64s(&m.orientation_covariance)
                .f64s(&m.angular_velocity)
                .f64s(&[0.0; 9])
                .f64s(&m.linear_acceleration)
                .f64s(&[0.0; 9]);
        }
        "sensor_msgs/msg/NavSatFix" => {
            let f = cdr::nav_sat_fix(data).unwrap();
            w.header(f.stamp_ns, "gnss");
            w.0.push(f.status as u8);
            w.0.extend_from_slice(&1u16.to_le_bytes());
            w.f64s(&[f.latitude_deg, f.longitude_deg, f.altitude_m])
                .f64s(&f.position_covariance);
            w.0.push(f.position_covariance_type);
        }
        "geometry_msgs/msg/TwistWithCovarianceStamped" => {
            let t = cdr::twist_with_covariance_stamped(data).unwrap();
            w.header(t.stamp_ns, "gnss")
                .f64s(&t.linear)
                .f64s(&[0.0; 3])
                .f64s(&t.covariance);
        }
        "tf2_msgs/msg/TFMessage" => {
            let tfs = cdr::tf_message(data).unwrap();
            w.u32(tfs.len() as u32);
            for t in tfs {
                w.header(0, &t.frame_id)
                    .string(&t.child_frame_id)
                    .f64s(&t.translation)
                    .f64s(&t.rotation);
            }
        }
        other => panic!("{other}"),
    }
    w.0
}

/// The real drive as a ROS 1 MCAP gives the same headings as the ROS 2 one (the bar
/// is 0.01°; they are equal). `scripts/ros1_from_ros2.py` makes the same file with `rosbags`
/// (docs/usage.md, "ROS 1 MCAPs").
#[test]
fn the_real_drive_as_ros1_gives_the_ros2_headings() {
    let dir = tempfile::tempdir().unwrap();
    let drive = shared().join("data/drive_0708.mcap");
    let ros1 = dir.path().join("drive_ros1.mcap");
    let buf = std::fs::read(&drive).unwrap();
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .create(std::io::BufWriter::new(
            std::fs::File::create(&ros1).unwrap(),
        ))
        .unwrap();
    let mut ids: BTreeMap<String, u16> = BTreeMap::new();
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_deref().unwrap().name.clone();
        let id = *ids.entry(m.channel.topic.clone()).or_insert_with(|| {
            let sid = w
                .add_schema(&schema.replace("/msg/", "/"), "ros1msg", b"")
                .unwrap();
            w.add_channel(sid, &m.channel.topic, "ros1", &BTreeMap::new())
                .unwrap()
        });
        put(&mut w, id, 0, m.log_time, &to_ros1(&schema, &m.data));
    }
    w.finish().unwrap();
    let (a, b) = (
        dir.path().join("ros1.out.mcap"),
        dir.path().join("ros2.out.mcap"),
    );
    process(&ros1, &a, &["--smooth"]);
    process(&drive, &b, &["--smooth"]);
    for topic in ["/dgkf/forward/heading", "/dgkf/smoothed/heading"] {
        let (ha, hb) = (heading_track(&a, topic), heading_track(&b, topic));
        assert_eq!(ha.len(), hb.len());
        assert!(ha.len() > 2000, "{}", ha.len());
        assert_eq!(ha, hb, "{topic}");
    }
}
