//! The HTML QC report (issue 16): `dgkf report`, `process --html`, and (run by `.ci/run`,
//! which installs Debian's chromium where it is missing) the pages rendered in headless
//! Chromium: a screenshot that is not blank, no console errors, every plot laid out.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::*;

/// Every page's figures: all but the truth one, which only simulated logs have.
const FIGURES: &[&str] = dgkf_report::FIGURE_NAMES.split_at(6).0;

fn figure_ids(html: &str) -> Vec<String> {
    html.match_indices("<figure id=\"fig-")
        .map(|(i, m)| {
            let rest = &html[i + m.len()..];
            rest[..rest.find('"').unwrap()].to_string()
        })
        .collect()
}

/// `dgkf report OUT -o PAGE --svg-dir DIR`; returns the page.
fn report(out: &Path, page: &Path, svg_dir: &Path) -> String {
    let err = dgkf_ok(&[
        "report",
        out.to_str().unwrap(),
        "-o",
        page.to_str().unwrap(),
        "--svg-dir",
        svg_dir.to_str().unwrap(),
    ]);
    assert!(err.starts_with("dgkf: report of "), "{err}");
    std::fs::read_to_string(page).unwrap()
}

/// The three logs the issue names, processed: the sample (`--smooth`), a simulated IMU log
/// (`--smooth`, with /truth) and the real drive.
fn outputs(dir: &Path) -> Vec<(&'static str, PathBuf)> {
    let sample = dir.join("sample.out.mcap");
    process(&root().join("data/sample.mcap"), &sample, &["--smooth"]);
    let log = dir.join("imu.mcap");
    simulate_to(&log, "imu-drive-ros", 2);
    let imu = dir.join("imu.out.mcap");
    process(&log, &imu, &["--smooth"]);
    let drive = dir.join("drive.out.mcap");
    process(
        &shared().join("data/drive_0708.mcap"),
        &drive,
        &["--smooth", "--no-passthrough"],
    );
    vec![("sample", sample), ("imu", imu), ("drive", drive)]
}

#[test]
fn report_draws_every_figure_of_the_sample_a_simulated_log_and_the_drive() {
    let dir = tempfile::tempdir().unwrap();
    for (name, out) in outputs(dir.path()) {
        let page = dir.path().join(format!("{name}.html"));
        let svgs = dir.path().join(format!("{name}-svg"));
        let html = report(&out, &page, &svgs);
        let ids = figure_ids(&html);
        let mut expect: Vec<String> = FIGURES.iter().map(|s| s.to_string()).collect();
        // Simulated logs carry /truth: their page adds the error against it.
        if name != "drive" {
            expect.push("truth".into());
        }
        assert_eq!(ids, expect, "{name}");
        for id in &ids {
            let svg = std::fs::read_to_string(svgs.join(format!("{id}.svg"))).unwrap();
            assert!(
                svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
                "{id}"
            );
            assert!(
                html.contains(svg.trim()),
                "{name}: {id}.svg is the page's figure"
            );
        }
        // Self-contained: no script, no link to anything outside the page.
        for banned in ["<script", "src=\"http", "href=\"http", "<link"] {
            assert!(!html.contains(banned), "{name}: {banned}");
        }
        // The run's provenance and accounting come from the output's metadata and report.
        assert!(html.contains("input_sha256"), "{name}");
        assert!(html.contains("nis_mean"), "{name}");
        assert!(html.contains("dgkf process"), "{name}: the command line");
    }
    // The sample's page says what its report says.
    let html = std::fs::read_to_string(dir.path().join("sample.html")).unwrap();
    assert!(
        html.contains("1199 measured, 1 rejected by the gate, 0 coasted"),
        "sample"
    );
    assert!(html.contains("gate: 28.74"), "sample: the gate line");
    // The drive's gate used most of the records it rejected late (its look-ahead): the page
    // counts them apart, as the report does.
    let html = std::fs::read_to_string(dir.path().join("drive.html")).unwrap();
    assert!(
        html.contains("2007 measured, 10 used late, 9 rejected by the gate, 8 coasted"),
        "drive"
    );
}

#[test]
fn process_html_writes_the_same_page_as_report() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.mcap");
    let page = dir.path().join("o.html");
    let err = dgkf_ok(&[
        "process",
        root().join("data/sample.mcap").to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--html",
        page.to_str().unwrap(),
    ]);
    assert!(err.contains("figures), wrote"), "{err}");
    let again = dir.path().join("again.html");
    dgkf_ok(&[
        "report",
        out.to_str().unwrap(),
        "-o",
        again.to_str().unwrap(),
    ]);
    assert_eq!(
        std::fs::read(&page).unwrap(),
        std::fs::read(&again).unwrap()
    );
    // Default name: the output's, with .html.
    dgkf_ok(&["report", out.to_str().unwrap()]);
    assert!(dir.path().join("o.html").exists());
}

#[test]
fn report_errors_are_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let sample = root().join("data/sample.mcap");
    let page = dir.path().join("p.html");
    // An input log, not an output.
    let e = dgkf_fails(
        &[
            "report",
            sample.to_str().unwrap(),
            "-o",
            page.to_str().unwrap(),
        ],
        1,
    );
    assert!(e.contains("not a dgkf output"), "{e}");
    assert!(!page.exists());
    // No such file.
    let e = dgkf_fails(
        &["report", "/nonexistent.mcap", "-o", page.to_str().unwrap()],
        1,
    );
    assert!(e.contains("/nonexistent.mcap"), "{e}");
    // Not an MCAP.
    let junk = dir.path().join("junk.mcap");
    std::fs::write(&junk, b"not an mcap at all").unwrap();
    let e = dgkf_fails(
        &[
            "report",
            junk.to_str().unwrap(),
            "-o",
            page.to_str().unwrap(),
        ],
        1,
    );
    assert!(e.contains("not an MCAP file"), "{e}");
    // The page may not overwrite the output it reads, nor process --html its output.
    let out = dir.path().join("o.mcap");
    process(&sample, &out, &[]);
    let before = std::fs::read(&out).unwrap();
    let e = dgkf_fails(
        &["report", out.to_str().unwrap(), "-o", out.to_str().unwrap()],
        2,
    );
    assert!(e.contains("refusing to write"), "{e}");
    let e = dgkf_fails(
        &[
            "process",
            sample.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--html",
            out.to_str().unwrap(),
        ],
        2,
    );
    assert!(e.contains("refusing to write"), "{e}");
    assert_eq!(std::fs::read(&out).unwrap(), before);
    assert!(!page.exists());
    // Nothing but the files this test made.
    assert_eq!(names(dir.path()), ["junk.mcap", "o.mcap", "o.report.json"]);
}

/// An MCAP with one `/dgkf/forward/heading` message of this JSON (a crafted "output").
fn crafted(path: &Path, heading_json: &str) {
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(path).unwrap(),
    ))
    .unwrap();
    let schema = w
        .add_schema(
            "dgkf.Heading",
            "jsonschema",
            dgkf_writer::schemas::HEADING.as_bytes(),
        )
        .unwrap();
    let ch = w
        .add_channel(schema, "/dgkf/forward/heading", "json", &Default::default())
        .unwrap();
    let header = mcap::records::MessageHeader {
        channel_id: ch,
        sequence: 0,
        log_time: 1,
        publish_time: 1,
    };
    w.write_to_known_channel(&header, heading_json.as_bytes())
        .unwrap();
    w.finish().unwrap();
}

/// What a hostile pass found: values dgkf never writes, a FIFO, figure files that would
/// overwrite the input or the page, a page that cannot be written — each one line, nothing
/// left behind, no input changed.
#[test]
fn hostile_inputs_and_paths_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let page = d.join("p.html");
    for (name, json) in [
        (
            "huge.mcap",
            r#"{"timestamp":{"sec":1,"nsec":0},"heading_deg":-4e9,"heading_sigma_deg":0.1,"raw_heading_deg":1,"gamma_arcmin":0}"#,
        ),
        (
            "late.mcap",
            r#"{"timestamp":{"sec":9223372036,"nsec":900000000},"heading_deg":1,"heading_sigma_deg":0.1,"raw_heading_deg":1,"gamma_arcmin":0}"#,
        ),
    ] {
        let f = d.join(name);
        crafted(&f, json);
        let e = dgkf_fails(
            &["report", f.to_str().unwrap(), "-o", page.to_str().unwrap()],
            1,
        );
        assert!(
            e.contains(name) && e.contains("/dgkf/forward/heading"),
            "{e}"
        );
        assert!(e.contains("is not a"), "{e}");
    }
    // A FIFO is refused at once (opening one would wait for a writer).
    let fifo = d.join("fifo.mcap");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    for cmd in ["report", "process"] {
        let started = std::time::Instant::now();
        let e = dgkf_fails(
            &[cmd, fifo.to_str().unwrap(), "-o", page.to_str().unwrap()],
            1,
        );
        assert!(e.contains("is not a regular file"), "{e}");
        assert!(started.elapsed().as_secs() < 20, "{cmd} waited on the FIFO");
    }
    std::fs::remove_file(&fifo).unwrap();
    // An input that --svg-dir would overwrite, and a page that is a figure's file.
    let out = d.join("o.mcap");
    process(&root().join("data/sample.mcap"), &out, &[]);
    let svg = d.join("svg");
    std::fs::create_dir_all(&svg).unwrap();
    let input = svg.join("heading.svg");
    std::fs::copy(&out, &input).unwrap();
    let before = std::fs::read(&input).unwrap();
    let e = dgkf_fails(
        &[
            "report",
            input.to_str().unwrap(),
            "-o",
            page.to_str().unwrap(),
            "--svg-dir",
            svg.to_str().unwrap(),
        ],
        2,
    );
    assert!(e.contains("refusing to write"), "{e}");
    assert_eq!(std::fs::read(&input).unwrap(), before);
    let clash = d.join("fig");
    let e = dgkf_fails(
        &[
            "report",
            out.to_str().unwrap(),
            "-o",
            clash.join("nis.svg").to_str().unwrap(),
            "--svg-dir",
            clash.to_str().unwrap(),
        ],
        2,
    );
    assert!(e.contains("is also the page"), "{e}");
    // --svg-dir naming a file, or the page itself.
    let json = d.join("o.report.json");
    for (dir, why) in [(&json, "is not a folder"), (&page, "is also the page")] {
        let e = dgkf_fails(
            &[
                "report",
                out.to_str().unwrap(),
                "-o",
                page.to_str().unwrap(),
                "--svg-dir",
                dir.to_str().unwrap(),
            ],
            2,
        );
        assert!(e.contains(why), "{e}");
    }
    // A page in a missing folder fails before the log is read: the old output stays.
    let old = d.join("old.mcap");
    std::fs::write(&old, b"old").unwrap();
    let e = dgkf_fails(
        &[
            "process",
            root().join("data/sample.mcap").to_str().unwrap(),
            "-o",
            old.to_str().unwrap(),
            "--html",
            d.join("missing/r.html").to_str().unwrap(),
        ],
        1,
    );
    assert!(e.contains("missing/r.html"), "{e}");
    assert_eq!(std::fs::read(&old).unwrap(), b"old");
    assert!(!page.exists());
    // Nothing left but what the test made.
    let mut left: Vec<String> = walk(d);
    left.sort();
    assert_eq!(
        left,
        [
            "huge.mcap",
            "late.mcap",
            "o.mcap",
            "o.report.json",
            "old.mcap",
            "svg/heading.svg"
        ]
    );
}

fn walk(d: &Path) -> Vec<String> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(d).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            out.extend(walk(&p).into_iter().map(|f| format!("{name}/{f}")));
        } else {
            out.push(p.file_name().unwrap().to_string_lossy().into_owned());
        }
    }
    out
}

/// Headless Chromium as the machine guide starts it (no network, a fresh profile).
fn chromium(profile: &Path, args: &[&str]) -> (bool, String, String) {
    let o = Command::new("chromium")
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--enable-logging=stderr",
            "--v=0",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .output()
        .expect("chromium (Debian's package; .ci/run installs it)");
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// What a screenshot shows: (share of pixels that are not white, pixels of the forward
/// track's blue).
fn screenshot_content(png_path: &Path) -> (f64, usize) {
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(png_path).unwrap(),
    ));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let px = &buf[..info.buffer_size()];
    let (mut ink, mut blue, mut n) = (0usize, 0usize, 0usize);
    for p in px.chunks(channels) {
        n += 1;
        let (r, g, b) = (p[0] as i32, p[1] as i32, p[2] as i32);
        ink += usize::from(r < 235 || g < 235 || b < 235);
        blue += usize::from((r - 31).abs() < 40 && (g - 119).abs() < 40 && (b - 180).abs() < 40);
    }
    (ink as f64 / n as f64, blue)
}

/// Checks one page in Chromium; returns its figures' laid-out sizes.
fn check_in_chromium(page: &Path, work: &Path) -> Vec<(String, f64, f64, usize)> {
    let name = page.file_stem().unwrap().to_string_lossy().into_owned();
    // 1. The page as written: it loads with no console message (its policy forbids scripts
    //    and any network load, so anything that tried would be reported), and it paints.
    let shot = work.join(format!("{name}.png"));
    let (ok, _, err) = chromium(
        &work.join(format!("{name}-profile")),
        &[
            &format!("--screenshot={}", shot.display()),
            "--window-size=1000,2400",
            &format!("file://{}", page.display()),
        ],
    );
    assert!(ok, "chromium on {name}: {err}");
    let console: Vec<&str> = err.lines().filter(|l| l.contains(":CONSOLE")).collect();
    assert!(console.is_empty(), "{name}: console messages: {console:#?}");
    let (ink, blue) = screenshot_content(&shot);
    assert!(
        ink > 0.03,
        "{name}: the screenshot is blank ({ink:.4} inked)"
    );
    assert!(
        blue > 500,
        "{name}: no forward track drawn ({blue} blue pixels)"
    );
    // 2. A copy with a probe script (and no policy): every figure's SVG is laid out with
    //    a real size and holds drawn marks; --dump-dom prints what the script found.
    let html = std::fs::read_to_string(page).unwrap();
    let start = html
        .find("<meta http-equiv=\"Content-Security-Policy\"")
        .unwrap();
    let end = start + html[start..].find('>').unwrap() + 1;
    let probe = r#"<script>
const r = [...document.querySelectorAll('figure')].map(f => {
  const s = f.querySelector('svg'); const b = s ? s.getBoundingClientRect() : {width: 0, height: 0};
  const marks = s ? s.querySelectorAll('polyline, circle, line, rect, polygon, path').length : 0;
  return [f.id, b.width, b.height, marks];
});
document.body.setAttribute('data-probe', JSON.stringify(r));
</script>"#;
    let probed = format!(
        "{}{}",
        &html[..start],
        html[end..].replace("</body>", &format!("{probe}\n</body>"))
    );
    let probed_path = work.join(format!("{name}.probe.html"));
    std::fs::write(&probed_path, probed).unwrap();
    let (ok, dom, err) = chromium(
        &work.join(format!("{name}-profile2")),
        &["--dump-dom", &format!("file://{}", probed_path.display())],
    );
    assert!(ok, "chromium --dump-dom on {name}: {err}");
    let at = dom.find("data-probe=\"").expect("the probe ran") + "data-probe=\"".len();
    let json = dom[at..at + dom[at..].find('"').unwrap()].replace("&quot;", "\"");
    let figures: Vec<(String, f64, f64, usize)> = serde_json::from_str(&json).unwrap();
    for (id, w, h, marks) in &figures {
        assert!(*w > 400.0 && *h > 150.0, "{name}: {id} laid out {w}×{h}");
        assert!(*marks > 20, "{name}: {id} has {marks} marks");
    }
    figures
}

/// Run by `.ci/run` after it installs Debian's chromium where missing:
/// `cargo test --test report -- --ignored`.
#[test]
#[ignore = "needs Debian's chromium; .ci/run runs it"]
fn reports_render_in_headless_chromium() {
    let dir = tempfile::tempdir().unwrap();
    for (name, out) in outputs(dir.path()) {
        let page = dir.path().join(format!("{name}.html"));
        report(&out, &page, &dir.path().join(format!("{name}-svg")));
        let figures = check_in_chromium(&page, dir.path());
        let n = if name == "drive" { 6 } else { 7 };
        assert_eq!(figures.len(), n, "{name}: {figures:?}");
    }
    // The check can fail: a page with a script that its policy blocks is reported.
    let bad = dir.path().join("bad.html");
    let html = std::fs::read_to_string(dir.path().join("sample.html"))
        .unwrap()
        .replace("</body>", "<script>console.log('x')</script></body>");
    std::fs::write(&bad, html).unwrap();
    let (_, _, err) = chromium(
        &dir.path().join("bad-profile"),
        &["--dump-dom", &format!("file://{}", bad.display())],
    );
    assert!(
        err.contains(":CONSOLE"),
        "a blocked script is reported: {err}"
    );
}
