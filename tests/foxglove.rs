//! Viewing in Foxglove (issue 16): the shipped layout names only topics, fields and frames
//! that processed outputs have, and the output validates against Foxglove's published JSON
//! schemas with an independent validator (Python's `jsonschema`; `.ci/run` installs it).

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use common::*;
use serde_json::Value;

fn layout() -> Value {
    let p = root().join("docs/foxglove/dgkf-layout.json");
    serde_json::from_slice(&std::fs::read(&p).expect("the shipped layout")).expect("layout JSON")
}

/// What a panel of the layout reads: message paths (`/topic.field[0]`), bare topics, frames.
#[derive(Default, Debug)]
struct Wants {
    paths: Vec<(String, String)>,
    topics: Vec<(String, String)>,
    frames: Vec<(String, String)>,
}

fn wants(layout: &Value) -> Wants {
    let mut w = Wants::default();
    let configs = layout["configById"].as_object().expect("configById");
    for (id, c) in configs {
        let kind = id.split('!').next().unwrap();
        let id = id.to_string();
        match kind {
            "Plot" => {
                for p in c["paths"].as_array().expect("Plot paths") {
                    w.paths
                        .push((id.clone(), p["value"].as_str().unwrap().to_string()));
                }
            }
            "map" => {
                w.topics
                    .push((id.clone(), c["followTopic"].as_str().unwrap().to_string()));
                for t in c["topicColors"].as_object().unwrap().keys() {
                    w.topics.push((id.clone(), t.clone()));
                }
            }
            "3D" => {
                w.frames
                    .push((id.clone(), c["followTf"].as_str().unwrap().to_string()));
                for t in c["topics"].as_object().unwrap().keys() {
                    w.topics.push((id.clone(), t.clone()));
                }
                for f in c["transforms"].as_object().unwrap().keys() {
                    w.frames
                        .push((id.clone(), f.strip_prefix("frame:").unwrap().to_string()));
                }
            }
            "RawMessages" => w
                .topics
                .push((id.clone(), c["topicPath"].as_str().unwrap().to_string())),
            "RosOut" => w
                .topics
                .push((id.clone(), c["topicToRender"].as_str().unwrap().to_string())),
            other => panic!("{id}: a panel kind ({other}) this test does not check"),
        }
    }
    w
}

/// Every panel named in the layout tree has a config, and every config is placed.
fn placed(tree: &Value, out: &mut BTreeSet<String>) {
    match tree {
        Value::String(id) => {
            out.insert(id.clone());
        }
        Value::Object(o) => {
            placed(&o["first"], out);
            placed(&o["second"], out);
        }
        other => panic!("layout tree node {other}"),
    }
}

/// Resolves `field.sub[0]` in `m`; `Some(value)` when the path exists (a null counts).
fn resolve<'a>(m: &'a Value, path: &str) -> Option<&'a Value> {
    let mut v = m;
    for part in path.split('.') {
        let (name, index) = match part.split_once('[') {
            Some((n, i)) => (n, Some(i.trim_end_matches(']').parse::<usize>().ok()?)),
            None => (part, None),
        };
        v = v.get(name)?;
        if let Some(i) = index {
            v = v.get(i)?;
        }
    }
    Some(v)
}

/// Checks the layout against one processed output; returns the panels it checked.
fn check_layout_against(out: &Path) -> usize {
    let layout = layout();
    let (ch, _) = read_mcap(out);
    let w = wants(&layout);
    let mut ids = BTreeSet::new();
    placed(&layout["layout"], &mut ids);
    let configs: BTreeSet<String> = layout["configById"]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    assert_eq!(ids, configs, "panels placed vs configured");
    for kind in ["map", "3D", "Plot", "RawMessages", "RosOut"] {
        assert!(
            ids.iter().any(|i| i.starts_with(&format!("{kind}!"))),
            "no {kind} panel"
        );
    }
    for (panel, topic) in &w.topics {
        let c = ch
            .get(topic)
            .unwrap_or_else(|| panic!("{panel}: {topic} is not in {}", out.display()));
        // /dgkf/log may be empty on a clean log; its channel is still declared.
        assert!(
            !c.messages.is_empty() || topic == "/dgkf/log",
            "{panel}: {topic} has no messages"
        );
    }
    for (panel, path) in &w.paths {
        let (topic, field) = path.split_once('.').expect("topic.field");
        let c = ch
            .get(topic)
            .unwrap_or_else(|| panic!("{panel}: {topic} is not in {}", out.display()));
        assert!(!c.messages.is_empty(), "{panel}: {topic} has no messages");
        // Every message has the field, and at least one gives a number to plot (the gate
        // threshold is null throughout when the gate is off).
        let mut numbers = 0;
        for (_, m) in &c.messages {
            let v = resolve(m, field).unwrap_or_else(|| panic!("{panel}: {path} missing in {m}"));
            numbers += usize::from(v.is_number());
            assert!(v.is_number() || v.is_null(), "{panel}: {path} = {v}");
        }
        assert!(
            numbers > 0 || field == "gate_nis",
            "{panel}: {path} never a number"
        );
    }
    let tf = &ch["/dgkf/tf"].messages;
    let frames: BTreeSet<&str> = tf
        .iter()
        .flat_map(|(_, m)| {
            [
                m["parent_frame_id"].as_str().unwrap(),
                m["child_frame_id"].as_str().unwrap(),
            ]
        })
        .collect();
    for (panel, f) in &w.frames {
        assert!(
            frames.contains(f.as_str()),
            "{panel}: frame {f} not in /dgkf/tf"
        );
    }
    ids.len()
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

#[test]
fn the_shipped_layout_names_what_a_processed_sample_has() {
    let dir = tmp();
    let out = dir.path().join("sample.out.mcap");
    process(&root().join("data/sample.mcap"), &out, &["--smooth"]);
    assert_eq!(check_layout_against(&out), 8);
    // With the gate on (the sample's default), the gate threshold is plotted.
    let (ch, _) = read_mcap(&out);
    assert!(
        ch["/dgkf/innovation"].messages[0].1["gate_nis"]
            .as_f64()
            .unwrap()
            > 28.0
    );
}

#[test]
fn the_shipped_layout_names_what_a_processed_imu_log_has() {
    let dir = tmp();
    let log = dir.path().join("imu.mcap");
    simulate_to(&log, "imu-drive-ros", 1);
    let out = dir.path().join("imu.out.mcap");
    process(&log, &out, &["--smooth"]);
    assert_eq!(check_layout_against(&out), 8);
}

/// A path the layout does not have fails the check (the check can fail).
#[test]
#[should_panic(expected = "missing")]
fn a_layout_path_an_output_lacks_is_caught() {
    let m: Value = serde_json::json!({"nis": 1.0, "innovation": [1.0, 2.0]});
    assert!(resolve(&m, "innovation[1]").is_some());
    assert!(resolve(&m, "innovation[2]").is_none());
    resolve(&m, "gate_nis").expect("missing");
}

/// A Python that has `jsonschema`: the one on the PATH, or Debian's (`python3-jsonschema`,
/// which `.ci/run` installs where neither has it).
fn python_with_jsonschema() -> &'static str {
    ["python3", "/usr/bin/python3"]
        .into_iter()
        .find(|p| {
            std::process::Command::new(p)
                .args(["-c", "import jsonschema"])
                .output()
                .is_ok_and(|o| o.status.success())
        })
        .expect("a python3 with jsonschema (Debian: apt-get install python3-jsonschema)")
}

/// Every message of every `foxglove.*` and `dgkf.*` channel of `out`, as JSON lines per
/// schema, validated by Python's `jsonschema` against the schema the channel carries (for
/// `foxglove.*`, Foxglove's own, checked verbatim against our copies).
fn validate_with_python(out: &Path, dir: &Path) -> BTreeMap<String, usize> {
    let (ch, _) = read_mcap(out);
    let mut counts = BTreeMap::new();
    let mut jobs = Vec::new();
    for (topic, c) in &ch {
        if !(c.schema.starts_with("foxglove.") || c.schema.starts_with("dgkf.")) {
            continue;
        }
        if c.schema.starts_with("foxglove.") {
            let ours = dgkf_writer::schemas::by_name(&c.schema).expect("a schema we carry");
            assert_eq!(
                c.schema_text, ours,
                "{topic}: the schema written is our copy"
            );
        }
        let stem = topic.trim_start_matches('/').replace('/', "_");
        let schema: PathBuf = dir.join(format!("{stem}.schema.json"));
        let lines: PathBuf = dir.join(format!("{stem}.jsonl"));
        std::fs::write(&schema, &c.schema_text).unwrap();
        let text: String = c.messages.iter().map(|(_, m)| format!("{m}\n")).collect();
        std::fs::write(&lines, text).unwrap();
        *counts.entry(c.schema.clone()).or_insert(0) += c.messages.len();
        jobs.push(format!(
            "{}\t{}\t{topic}",
            schema.display(),
            lines.display()
        ));
    }
    let script = r#"
import json, sys
import jsonschema
bad = 0
for job in sys.stdin.read().splitlines():
    schema_path, lines_path, topic = job.split("\t")
    schema = json.load(open(schema_path))
    cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
    cls.check_schema(schema)
    v = cls(schema)
    for n, line in enumerate(open(lines_path)):
        for e in v.iter_errors(json.loads(line)):
            bad += 1
            if bad < 10:
                print(f"{topic} message {n}: {e.message}", file=sys.stderr)
print(f"jsonschema {jsonschema.__version__}: {bad} errors")
sys.exit(1 if bad else 0)
"#;
    let mut child = std::process::Command::new(python_with_jsonschema())
        .args(["-c", script])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("python3");
    use std::io::Write;
    child
        .stdin
        .take()
        .unwrap()
        .write_all(jobs.join("\n").as_bytes())
        .unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(
        o.status.success(),
        "jsonschema on {}: {}{}",
        out.display(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    counts
}

/// Run by `.ci/run` (which installs Python's jsonschema where it is missing):
/// `cargo test --test foxglove -- --ignored`.
#[test]
#[ignore = "needs python3 with jsonschema; .ci/run runs it"]
fn outputs_validate_against_foxglove_schemas_with_python_jsonschema() {
    let dir = tmp();
    let out = dir.path().join("sample.out.mcap");
    process(&root().join("data/sample.mcap"), &out, &["--smooth"]);
    let counts = validate_with_python(&out, dir.path());
    for schema in [
        "foxglove.LocationFix",
        "foxglove.PoseInFrame",
        "foxglove.FrameTransform",
        "dgkf.Heading",
        "dgkf.Innovation",
    ] {
        assert!(
            counts.get(schema).copied().unwrap_or(0) >= 1200,
            "{schema}: {counts:?}"
        );
    }
    // The real drive: ROS 2 input, the software DG, skipped records on /dgkf/log.
    let drive = shared().join("data/drive_0708.mcap");
    let out = dir.path().join("drive.out.mcap");
    process(&drive, &out, &["--no-passthrough"]);
    let counts = validate_with_python(&out, dir.path());
    assert!(counts["foxglove.FrameTransform"] > 1000, "{counts:?}");
    // And the validator does reject a message that breaks Foxglove's schema.
    let broken = dir.path().join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    let schema = broken.join("s.json");
    std::fs::write(&schema, dgkf_writer::schemas::FRAME_TRANSFORM).unwrap();
    let lines = broken.join("l.jsonl");
    std::fs::write(
        &lines,
        "{\"timestamp\": {\"sec\": 1, \"nsec\": 0}, \"parent_frame_id\": 3}\n",
    )
    .unwrap();
    let o = std::process::Command::new(python_with_jsonschema())
        .args([
            "-c",
            "import json,sys,jsonschema; s=json.load(open(sys.argv[1])); \
             jsonschema.validate(json.loads(open(sys.argv[2]).readline()), s)",
            schema.to_str().unwrap(),
            lines.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!o.status.success(), "a broken FrameTransform passed");
}
