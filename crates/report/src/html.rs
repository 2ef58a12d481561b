//! The HTML page around the figures, and a batch's index page.

use std::fmt::Write;
use std::path::Path;

use serde_json::Value;

use crate::data::LogData;
use crate::plot::Figure;
use crate::ReportError;

/// No network, no script: only inline styles (a figure's SVG is part of the page).
const HEAD: &str = r#"<meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="default-src 'none'; style-src 'unsafe-inline'; img-src data:">
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>
body { font-family: sans-serif; margin: 1.5em auto; max-width: 1000px; color: #222; }
h1 { font-size: 1.4em; } h2 { font-size: 1.15em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.5em 0; }
td, th { border: 1px solid #ccc; padding: 2px 8px; text-align: left; font-size: 0.9em; }
td.n { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1em 0; } figure svg { max-width: 100%; height: auto; display: block; }
figcaption { font-size: 0.9em; color: #444; }
code { font-size: 0.9em; } .warn { color: #a40; }
</style>"#;

/// Escapes text for HTML.
pub fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c if c.is_control() && c != '\n' => o.push('\u{fffd}'),
            c => o.push(c),
        }
    }
    o
}

fn row(out: &mut String, key: &str, value: &str) {
    let _ = writeln!(
        out,
        "<tr><th>{}</th><td>{}</td></tr>",
        escape(key),
        escape(value)
    );
}

fn num(v: &Value) -> String {
    match v {
        Value::Number(n) => match n.as_f64() {
            Some(f) if n.is_f64() => format!("{f:.4}"),
            _ => n.to_string(),
        },
        Value::Null => "—".into(),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The page for one output.
pub fn page(input: &Path, d: &LogData, figures: &[Figure]) -> String {
    let name = input.file_name().map_or_else(
        || input.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let mut o = String::new();
    let _ = writeln!(
        o,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n{HEAD}\n<title>dgkf report: {}</title>\n</head>\n<body>",
        escape(&name)
    );
    let _ = writeln!(o, "<h1>dgkf report: {}</h1>", escape(&name));
    o.push_str("<h2>Run</h2>\n<table>\n");
    for key in [
        "input",
        "input_sha256",
        "input_bytes",
        "model",
        "smooth",
        "version",
        "command_line",
    ] {
        if let Some(v) = d.metadata.get(key) {
            row(&mut o, key, v);
        }
    }
    row(&mut o, "forward epochs", &d.forward.seen().to_string());
    row(&mut o, "smoothed epochs", &d.smoothed.seen().to_string());
    o.push_str("</table>\n");
    summary_tables(&mut o, d);
    o.push_str("<h2>Figures</h2>\n");
    for f in figures {
        let _ = writeln!(
            o,
            "<figure id=\"fig-{}\">\n{}\n<figcaption>{}</figcaption>\n</figure>",
            f.name,
            f.svg.trim(),
            escape(&f.caption)
        );
    }
    run_log(&mut o, d);
    o.push_str("</body>\n</html>\n");
    o
}

/// The run's summary line, the `/dgkf/log` counts by level and the first warnings, and
/// the skipped records per channel of the attached report.
fn run_log(o: &mut String, d: &LogData) {
    o.push_str("<h2>Run log (/dgkf/log)</h2>\n");
    if let Some(s) = &d.log_summary {
        let _ = writeln!(o, "<p><code>{}</code></p>", escape(s));
    }
    let level = |l: u8| match l {
        1 => "debug",
        2 => "info",
        3 => "warning",
        4 => "error",
        5 => "fatal",
        _ => "unknown",
    };
    let counts: Vec<String> = d
        .log_levels
        .iter()
        .map(|(l, n)| format!("{n} {}", level(*l)))
        .collect();
    let _ = writeln!(
        o,
        "<p>{} ({}){}</p>",
        crate::plot::count(d.log_count, "message"),
        escape(&counts.join(", ")),
        if d.log_lines.is_empty() {
            String::new()
        } else {
            format!("; the first {} besides the summary:", d.log_lines.len())
        }
    );
    if !d.log_lines.is_empty() {
        o.push_str("<table>\n<tr><th>time, s</th><th>level</th><th>message</th></tr>\n");
        for (t, l, text) in &d.log_lines {
            let _ = writeln!(
                o,
                "<tr><td class=\"n\">{:.3}</td><td>{}</td><td><code>{}</code></td></tr>",
                d.t_s(*t),
                level(*l),
                escape(text)
            );
        }
        o.push_str("</table>\n");
    }
    let skipped: Vec<(String, String, String)> = d
        .report
        .as_ref()
        .and_then(|r| r["channels"].as_object())
        .into_iter()
        .flatten()
        .flat_map(|(topic, c)| {
            c["skipped"]
                .as_object()
                .into_iter()
                .flatten()
                .map(move |(why, n)| (topic.clone(), why.clone(), num(n)))
        })
        .collect();
    if !skipped.is_empty() {
        o.push_str("<p>Skipped input records, by channel and reason:</p>\n<table>\n<tr><th>topic</th><th>reason</th><th>records</th></tr>\n");
        for (topic, why, n) in skipped {
            let _ = writeln!(
                o,
                "<tr><td>{}</td><td>{}</td><td class=\"n\">{}</td></tr>",
                escape(&topic),
                escape(&why),
                escape(&n)
            );
        }
        o.push_str("</table>\n");
    }
}

/// The tables from the `report.json` attachment (GNSS accounting, truth, reference,
/// warnings); without it, the counts the messages give.
fn summary_tables(o: &mut String, d: &LogData) {
    o.push_str("<h2>GNSS accounting</h2>\n<table>\n");
    match d.report.as_ref().map(|r| &r["gnss"]) {
        Some(Value::Object(g)) => {
            for (k, v) in g {
                match v {
                    Value::Array(a) if k == "outages_s" => {
                        let windows: Vec<String> = a
                            .iter()
                            .map(|w| format!("{} s for {} s", num(&w[0]), num(&w[1])))
                            .collect();
                        row(
                            o,
                            "outages (from the first GNSS record)",
                            &windows.join("; "),
                        );
                    }
                    Value::Number(_) if k == "nis_mean" && d.accepted_count == 0 => {
                        row(o, k, "— (no accepted update)");
                    }
                    Value::Object(_) | Value::Array(_) => {}
                    v => {
                        let _ = writeln!(
                            o,
                            "<tr><th>{}</th><td class=\"n\">{}</td></tr>",
                            escape(k),
                            escape(&num(v))
                        );
                    }
                }
            }
        }
        _ => {
            row(o, "updates", &d.updates.seen().to_string());
            row(o, "rejected", &d.rejected_count.to_string());
            if d.reinstated_count > 0 {
                row(o, "used late", &d.reinstated_count.to_string());
            }
            row(o, "coasted epochs", &d.coasted_count.to_string());
        }
    }
    o.push_str("</table>\n");
    let Some(r) = d.report.as_ref() else {
        return;
    };
    for (section, title, unit) in [
        ("truth", "Against the simulator's truth", "rms_arcmin"),
        (
            "reference",
            "Against the on-board attitude (reference)",
            "rms_deg",
        ),
    ] {
        let Some(Value::Object(s)) = r.get(section) else {
            continue;
        };
        let _ = writeln!(
            o,
            "<h2>{title}</h2>\n<table>\n<tr><th>track</th><th>{unit}</th><th>epochs</th></tr>"
        );
        for (track, m) in s {
            let _ = writeln!(
                o,
                "<tr><th>{}</th><td class=\"n\">{}</td><td class=\"n\">{}</td></tr>",
                escape(track),
                escape(&num(&m[unit])),
                escape(&num(&m["epochs"]))
            );
        }
        o.push_str("</table>\n");
    }
    if let Some(Value::Array(w)) = r.get("warnings") {
        o.push_str("<h2>Warnings</h2>\n<ul>\n");
        for w in w {
            let _ = writeln!(
                o,
                "<li class=\"warn\">{}</li>",
                escape(w.as_str().unwrap_or(""))
            );
        }
        o.push_str("</ul>\n");
    }
}

/// A relative file path as a URL path: every byte but the unreserved ones and `/`
/// percent-encoded, and `./` in front, so that no name can read as a scheme (`javascript:`)
/// or carry a query or fragment.
pub fn url_path(path: &str) -> String {
    let mut o = String::from("./");
    for b in path.bytes() {
        match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'~' | b'/' => {
                o.push(b as char)
            }
            _ => {
                let _ = write!(o, "%{b:02X}");
            }
        }
    }
    o
}

/// One log of a batch's index page.
#[derive(Clone, Debug)]
pub struct IndexEntry {
    /// The log's name as the batch lists it.
    pub log: String,
    /// Its report page, relative to the index (`None`: it failed).
    pub report: Option<String>,
    /// What to say beside it (the log's summary line or its error).
    pub note: String,
    /// Did it pass (processed, and every gate held)?
    pub ok: bool,
}

/// Writes a batch's index page linking every log's report.
pub fn write_index(path: &Path, title: &str, entries: &[IndexEntry]) -> Result<(), ReportError> {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n{HEAD}\n<title>{}</title>\n</head>\n<body>\n<h1>{}</h1>",
        escape(title),
        escape(title)
    );
    let passed = entries.iter().filter(|e| e.ok).count();
    let _ = writeln!(
        o,
        "<p>{passed} of {} logs passed.</p>\n<table>\n<tr><th>log</th><th>result</th><th>report</th></tr>",
        entries.len()
    );
    for e in entries {
        let link = e.report.as_ref().map_or_else(
            || "—".to_string(),
            |r| format!("<a href=\"{}\">report</a>", escape(&url_path(r))),
        );
        let _ = writeln!(
            o,
            "<tr><td>{}</td><td class=\"{}\">{}</td><td>{link}</td></tr>",
            escape(&e.log),
            if e.ok { "" } else { "warn" },
            escape(&e.note)
        );
    }
    o.push_str("</table>\n</body>\n</html>\n");
    dgkf_writer::atomic::write_all(path, o.as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links_and_text_are_inert() {
        assert_eq!(url_path("a/b c#1?.html"), "./a/b%20c%231%3F.html");
        assert_eq!(
            url_path("javascript:alert(1).html"),
            "./javascript%3Aalert%281%29.html"
        );
        assert_eq!(url_path("c%41.html"), "./c%2541.html");
        assert_eq!(escape("<script>&\"'"), "&lt;script&gt;&amp;&quot;&#39;");
    }
}
