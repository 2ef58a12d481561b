//! The plan of a batch: what the caller asks ([`BatchOptions`]) turned into the logs to process
//! and where everything goes, checked before any log is opened: no output on an input, side
//! files writable, the shard's share taken.

use std::path::PathBuf;

use crate::error::BatchError;
use crate::files::{check_side_file, resolved};
use crate::gates::Gates;
use crate::listing::{logs, Log};
use crate::shard::Shard;

/// What a batch is asked to do (the flags of `dgkf batch`).
#[derive(Clone, Debug, Default)]
pub struct BatchOptions {
    /// Input logs, or folders of them (`*.mcap`).
    pub inputs: Vec<PathBuf>,
    /// Also look for logs in the folders' subfolders.
    pub recursive: bool,
    /// Folder for the outputs: `NAME.corrected.mcap` and `NAME.report.json` per log.
    pub out_dir: PathBuf,
    /// Logs processed at once (none: the number of cores).
    pub jobs: Option<usize>,
    /// Also run the RTS smoother over each log.
    pub smooth: bool,
    /// The summary JSON (none: OUT_DIR/summary.json, or the shard's own name).
    pub summary: Option<PathBuf>,
    /// JUnit XML (none: not written).
    pub junit: Option<PathBuf>,
    /// Process every log again, also those whose output is up to date.
    pub force: bool,
    /// Also write each log's HTML QC report and an index page linking them.
    pub html: bool,
    /// Process only this share of the logs.
    pub shard: Option<Shard>,
    /// Pass/fail thresholds on each log's report.
    pub gates: Gates,
    /// The command that asked for the batch, recorded in each output's provenance.
    pub command_line: Option<String>,
}

/// A checked batch: the logs of its share, sorted by name, and where everything goes.
#[derive(Clone, Debug)]
pub struct Plan {
    /// What was asked.
    pub options: BatchOptions,
    /// The logs to process (the shard's share of them), sorted by name.
    pub logs: Vec<Log>,
    /// Where the summary goes.
    pub summary: PathBuf,
    /// Where the index page goes (`html`).
    pub index: Option<PathBuf>,
    /// Logs processed at once: 1 to the number of logs.
    pub jobs: usize,
}

impl Plan {
    /// The plan of `options`: gates checked, logs listed and named, every output checked
    /// against the inputs and the side files, the output folder made, the shard taken.
    pub fn new(options: BatchOptions) -> Result<Plan, BatchError> {
        options.gates.check().map_err(BatchError::Gate)?;
        if let Some(sh) = options.shard.filter(|sh| !sh.is_valid()) {
            return Err(BatchError::Shards(format!(
                "shard {}/{}: I/N needs N ≥ 1 and 0 ≤ I < N",
                sh.index, sh.count
            )));
        }
        let out_dir = &options.out_dir;
        let mut logs = logs(&options.inputs, options.recursive, out_dir)?;
        // No output may land on an input, nor a side file on either.
        let inputs: Vec<PathBuf> = logs.iter().map(|l| resolved(&l.input)).collect();
        let mut taken = inputs.clone();
        for log in &logs {
            let page = options.html.then(|| out_dir.join(log.html()));
            for file in [log.output(out_dir), log.report(out_dir)]
                .into_iter()
                .chain(page)
            {
                let at = resolved(&file);
                if let Some(i) = inputs.iter().position(|p| *p == at) {
                    return Err(BatchError::OverwritesInput {
                        output: file,
                        log: log.input.clone(),
                        input: logs[i].input.clone(),
                    });
                }
                taken.push(at);
            }
        }
        // Shards sharing an out-dir each get their own default summary.
        let summary = options
            .summary
            .clone()
            .unwrap_or_else(|| match options.shard {
                Some(sh) => out_dir.join(sh.file_name("summary", "json")),
                None => out_dir.join("summary.json"),
            });
        check_side_file("--summary", &summary, &taken)?;
        taken.push(resolved(&summary));
        if let Some(j) = &options.junit {
            check_side_file("--junit", j, &taken)?;
            taken.push(resolved(j));
        }
        let index = options.html.then(|| match options.shard {
            Some(sh) => out_dir.join(sh.file_name("index", "html")),
            None => out_dir.join("index.html"),
        });
        if let Some(p) = &index {
            check_side_file("the index page", p, &taken)?;
        }
        std::fs::create_dir_all(out_dir).map_err(|source| BatchError::OutDir {
            path: out_dir.clone(),
            source,
        })?;
        if let Some(shard) = options.shard {
            logs.retain(|l| shard.takes(&l.name));
        }
        let jobs = options
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        let jobs = jobs.clamp(1, logs.len().max(1));
        Ok(Plan {
            options,
            logs,
            summary,
            index,
            jobs,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options(dir: &std::path::Path) -> BatchOptions {
        BatchOptions {
            inputs: vec![dir.join("in")],
            out_dir: dir.join("out"),
            ..BatchOptions::default()
        }
    }

    #[test]
    fn a_plan_takes_its_shard_and_names_its_side_files() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::create_dir(d.join("in")).unwrap();
        for n in ["sample", "sim-paper-basic", "sim-multirotor"] {
            std::fs::write(d.join("in").join(format!("{n}.mcap")), b"").unwrap();
        }
        let plan = Plan::new(BatchOptions {
            jobs: Some(64),
            html: true,
            ..options(d)
        })
        .unwrap();
        assert_eq!(plan.logs.len(), 3);
        assert_eq!(plan.jobs, 3, "at most one worker per log");
        assert_eq!(plan.summary, d.join("out/summary.json"));
        assert_eq!(plan.index, Some(d.join("out/index.html")));
        let shard = Plan::new(BatchOptions {
            shard: Some(Shard { index: 0, count: 2 }),
            html: true,
            ..options(d)
        })
        .unwrap();
        let names: Vec<&str> = shard.logs.iter().map(|l| l.name.as_str()).collect();
        assert_eq!(names, ["sim-multirotor", "sim-paper-basic"]);
        assert_eq!(shard.summary, d.join("out/summary.shard-0-of-2.json"));
        assert_eq!(shard.index, Some(d.join("out/index.shard-0-of-2.html")));
    }

    #[test]
    fn a_plan_refuses_outputs_on_inputs_and_bad_gates() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::create_dir(d.join("in")).unwrap();
        std::fs::write(d.join("in/a.mcap"), b"").unwrap();
        // The out-dir is the input folder, and an input is named like a's report.
        std::fs::write(d.join("in/a.report.json"), b"").unwrap();
        let e = Plan::new(BatchOptions {
            inputs: vec![d.join("in/a.mcap"), d.join("in/a.report.json")],
            out_dir: d.join("in"),
            ..BatchOptions::default()
        })
        .unwrap_err();
        assert!(matches!(e, BatchError::OverwritesInput { .. }), "{e}");
        assert!(e.to_string().contains("would overwrite the input"), "{e}");
        let e = Plan::new(BatchOptions {
            summary: Some(d.join("in/a.mcap")),
            ..options(d)
        })
        .unwrap_err();
        assert!(e.to_string().contains("--summary"), "{e}");
        let e = Plan::new(BatchOptions {
            gates: Gates {
                min_measured_fraction: Some(2.0),
                ..Gates::default()
            },
            ..options(d)
        })
        .unwrap_err();
        assert!(e.to_string().contains("--min-measured-fraction"), "{e}");
        for (index, count) in [(0, 0), (3, 3)] {
            let e = Plan::new(BatchOptions {
                shard: Some(Shard { index, count }),
                ..options(d)
            })
            .unwrap_err();
            assert!(e.to_string().contains("I/N needs"), "{e}");
        }
        // Nothing was made for a refused plan.
        assert!(!d.join("out").exists());
    }
}
