//! JUnit XML from a summary's logs: one test case per log; a gate failure is a `failure`, a
//! log that could not be processed an `error`.

use crate::result::{LogResult, Status};

/// Escapes text for an XML attribute.
pub(crate) fn xml(s: &str) -> String {
    s.chars()
        .map(|c| match c {
            '&' => "&amp;".to_string(),
            '<' => "&lt;".to_string(),
            '>' => "&gt;".to_string(),
            '"' => "&quot;".to_string(),
            '\n' => "&#10;".to_string(),
            c if (c as u32) < 0x20 && c != '\t' => " ".to_string(),
            // Not XML characters.
            '\u{FFFE}' | '\u{FFFF}' => "\u{FFFD}".to_string(),
            c => c.to_string(),
        })
        .collect()
}

/// The JUnit XML of `logs`.
pub fn junit(logs: &[LogResult]) -> String {
    let failures = logs
        .iter()
        .filter(|l| l.status == Status::GateFailed)
        .count();
    let errors = logs.iter().filter(|l| l.status == Status::Error).count();
    let time: f64 = logs.iter().map(|l| l.wall_time_s).sum();
    let mut x = format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<testsuites tests=\"{n}\" failures=\"{failures}\" errors=\"{errors}\" time=\"{time:.3}\">\n  <testsuite name=\"dgkf batch\" tests=\"{n}\" failures=\"{failures}\" errors=\"{errors}\" time=\"{time:.3}\">\n",
        n = logs.len(),
    );
    for l in logs {
        x += &format!(
            "    <testcase classname=\"dgkf\" name=\"{}\" time=\"{:.3}\"",
            xml(&l.name),
            l.wall_time_s
        );
        let (tag, message) = match l.status {
            Status::GateFailed => ("failure", l.gates_failed.join("; ")),
            Status::Error => ("error", l.error.clone().unwrap_or_default()),
            Status::Ok => {
                x += "/>\n";
                continue;
            }
        };
        let kind = if tag == "failure" { "gate" } else { "error" };
        x += &format!(
            ">\n      <{tag} message=\"{m}\" type=\"{kind}\">{m}</{tag}>\n    </testcase>\n",
            m = xml(&message)
        );
    }
    x + "  </testsuite>\n</testsuites>\n"
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::summary::tests::result;

    #[test]
    fn junit_escapes_and_counts() {
        let mut b = result("b<&>", Status::Error);
        b.error = Some("bad \"magic\"".into());
        let mut c = result("c", Status::GateFailed);
        c.gates_failed = vec!["g1".into(), "g2".into()];
        let x = junit(&[result("a", Status::Ok), b, c]);
        assert!(x.contains("tests=\"3\" failures=\"1\" errors=\"1\""), "{x}");
        assert!(x.contains("time=\"0.750\""), "{x}");
        assert!(x.contains("name=\"b&lt;&amp;&gt;\""), "{x}");
        assert!(x.contains("message=\"bad &quot;magic&quot;\""), "{x}");
        assert!(
            x.contains("<failure message=\"g1; g2\" type=\"gate\">"),
            "{x}"
        );
        assert!(x.contains("name=\"a\" time=\"0.250\"/>"), "{x}");
        assert_eq!(xml("a\nb\u{1}\u{FFFF}"), "a&#10;b \u{FFFD}");
    }
}
