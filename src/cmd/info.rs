//! `dgkf info`.

use std::fmt::Write;
use std::path::PathBuf;

use dgkf_core::units::ns_to_s;
use dgkf_reader::Role;

use crate::{input_err, settings, write_stdout, Failure};

/// The flags of `dgkf info`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Input MCAP.
    pub input: PathBuf,
    /// TOML configuration (for [topics] overrides).
    #[arg(long)]
    pub config: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<(), Failure> {
    let Args { input, config } = args;
    let settings = settings(config.as_deref())?;
    let channels =
        dgkf_reader::info::summarize(&input, &settings.topics).map_err(|e| input_err(e.into()))?;
    // The listing is made first and written in one go, so a failed write is one error.
    let mut out = String::new();
    let (first, last) = channels.iter().fold((u64::MAX, 0), |(a, b), c| {
        (a.min(c.first_ns), b.max(c.last_ns))
    });
    let _ = writeln!(out, "{}", input.display());
    if channels.is_empty() {
        let _ = writeln!(out, "no messages");
        return write_stdout(&out);
    }
    let _ = writeln!(
        out,
        "time span: {:.3} s ({:.3} .. {:.3} s log time)",
        ns_to_s((last - first) as i64),
        ns_to_s(first as i64),
        ns_to_s(last as i64)
    );
    let _ = writeln!(
        out,
        "{:<28} {:<46} {:>9} {:>9} {:>8}  role",
        "topic", "schema (encoding)", "messages", "rate Hz", "span s"
    );
    for c in &channels {
        let _ = writeln!(
            out,
            "{:<28} {:<46} {:>9} {:>9.2} {:>8.1}  {}",
            c.topic,
            format!("{} ({})", c.schema, c.encoding),
            c.messages,
            c.rate_hz(),
            ns_to_s((c.last_ns - c.first_ns) as i64),
            c.role.map(|r| r.name()).unwrap_or("-")
        );
    }
    let has = |role| channels.iter().any(|c| c.role == Some(role));
    if let (false, Some(fix)) = (
        has(Role::Gnss),
        channels.iter().find(|c| c.role == Some(Role::GnssFix)),
    ) {
        let _ = writeln!(
            out,
            "no GNSS velocity channel: process derives the velocity from the positions of {}",
            fix.topic
        );
    }
    let (metadata, attachments) = dgkf_reader::info::metadata_and_attachments(&input);
    for m in &metadata {
        let _ = writeln!(out, "metadata {}:", printable(&m.name));
        for (key, value) in &m.entries {
            // A multi-line value (the configuration's TOML) is counted, not printed.
            let lines = value.lines().count();
            if lines > 1 {
                let _ = writeln!(out, "  {:<14} ({lines} lines)", printable(key));
            } else {
                let _ = writeln!(out, "  {:<14} {}", printable(key), printable(value));
            }
        }
    }
    for a in &attachments {
        let _ = writeln!(
            out,
            "attachment {:<16} {:<18} {:>9} bytes",
            printable(&a.name),
            printable(&a.media_type),
            a.bytes
        );
    }
    write_stdout(&out)
}

/// Text from the file as it may be printed on a terminal: control characters (a crafted file's
/// escape sequences) escaped.
fn printable(s: &str) -> String {
    s.chars()
        .flat_map(|c| {
            if c.is_control() {
                c.escape_default().collect::<Vec<_>>()
            } else {
                vec![c]
            }
        })
        .collect()
}
