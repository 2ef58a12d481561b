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
    row(&mut o, "forward epochs", &d.forward.messages.to_string());
    row(&mut o, "smoothed epochs", &d.smoothed.messages.to_string());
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
    if d.log_count > 0 {
        let _ = writeln!(
            o,
            "<h2>Run log (/dgkf/log: the summary, warnings, skipped input records)</h2>\n<p>{} messages; the first {}:</p>\n<ul>",
            d.log_count,
            d.log_lines.len()
        );
        for l in &d.log_lines {
            let _ = writeln!(o, "<li><code>{}</code></li>", escape(l));
        }
        o.push_str("</ul>\n");
    }
    o.push_str("</body>\n</html>\n");
    o
}

/// The tables from the `report.json` attachment (GNSS accounting, truth, reference,
/// warnings); without it, the counts the messages give.
fn summary_tables(o: &mut String, d: &LogData) {
    o.push_str("<h2>GNSS accounting</h2>\n<table>\n");
    let u = &d.innovation;
    match d.report.as_ref().map(|r| &r["gnss"]) {
        Some(Value::Object(g)) => {
            for (k, v) in g {
                match v {
                    Value::Array(a) if k == "outages_s" => {
                        row(o, k, &format!("{} windows", a.len()));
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
            row(o, "updates", &u.messages.to_string());
            row(o, "rejected", &u.rejected_count.to_string());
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
            |r| format!("<a href=\"{}\">report</a>", escape(r)),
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
