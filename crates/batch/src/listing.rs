//! Listing and naming a batch's inputs: the logs among the paths given (folders listed, earlier
//! outputs left out, each file once), and each log's name (its path below the inputs' common
//! folder), which names its outputs and decides its shard.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Component, Path, PathBuf};

use crate::error::BatchError;

/// One log of the batch.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Log {
    /// The input as listed.
    pub input: PathBuf,
    /// Its path relative to the inputs' common folder, without `.mcap`.
    pub name: String,
    /// Why it cannot be read, found while listing (not opened).
    pub problem: Option<String>,
}

impl Log {
    /// Its output MCAP in `out_dir`.
    pub fn output(&self, out_dir: &Path) -> PathBuf {
        out_dir.join(format!("{}.corrected.mcap", self.name))
    }

    /// Its report in `out_dir`.
    pub fn report(&self, out_dir: &Path) -> PathBuf {
        out_dir.join(format!("{}.report.json", self.name))
    }

    /// Its HTML report in `out_dir` (`--html`), relative to the folder.
    pub fn html(&self) -> String {
        format!("{}.html", self.name)
    }
}

/// The `.mcap` files of the inputs, and the paths that cannot be logs with why.
pub(crate) type Listing = (Vec<PathBuf>, Vec<(PathBuf, String)>);

/// The `.mcap` files of `inputs` (folders listed, sorted, earlier outputs under `out_dir` left
/// out), each once, and the paths that cannot be logs (an unreadable folder, a FIFO or
/// device named `*.mcap`) with why. Links to files are followed, links to folders are not
/// (a link loop would never end); a missing input is an error.
pub(crate) fn list(
    inputs: &[PathBuf],
    recursive: bool,
    out_dir: &Path,
) -> Result<Listing, BatchError> {
    fn walk(dir: &Path, recursive: bool, skip: &Path, found: &mut Listing) {
        let entries = match std::fs::read_dir(dir) {
            Ok(e) => e,
            Err(e) => {
                found.1.push((
                    dir.to_path_buf(),
                    format!("cannot list the folder {}: {e}", dir.display()),
                ));
                return;
            }
        };
        for entry in entries {
            let Ok(entry) = entry else { continue };
            let path = entry.path();
            let Ok(kind) = entry.file_type() else {
                continue;
            };
            // An earlier batch's outputs are not inputs.
            let output = path.to_string_lossy().ends_with(".corrected.mcap")
                && path.canonicalize().is_ok_and(|p| p.starts_with(skip));
            let mcap = path.extension().is_some_and(|e| e == "mcap");
            if output {
                continue;
            }
            if kind.is_dir() {
                if recursive {
                    walk(&path, recursive, skip, found);
                }
            } else if mcap {
                let regular = std::fs::metadata(&path).map(|m| m.file_type());
                match regular {
                    Ok(t) if t.is_file() => found.0.push(path),
                    // A link to a folder is not followed.
                    Ok(t) if t.is_dir() => {}
                    _ => found.1.push((path.clone(), not_regular(&path))),
                }
            }
        }
    }
    let skip = out_dir
        .canonicalize()
        .unwrap_or_else(|_| out_dir.to_path_buf());
    let mut found: Listing = (Vec::new(), Vec::new());
    for input in inputs {
        match std::fs::metadata(input) {
            Ok(m) if m.is_dir() => walk(input, recursive, &skip, &mut found),
            Ok(m) if m.is_file() => found.0.push(input.clone()),
            Ok(_) => found.1.push((input.clone(), not_regular(input))),
            Err(_) => {
                return Err(BatchError::MissingInput {
                    path: input.clone(),
                })
            }
        }
    }
    // The same file twice (a link, another spelling): once, under its first path in order.
    found.0.sort();
    let mut seen = BTreeSet::new();
    found
        .0
        .retain(|p| seen.insert(p.canonicalize().unwrap_or_else(|_| p.clone())));
    Ok(found)
}

/// Why `path` is not read: it is no regular file (opening a FIFO would wait forever).
fn not_regular(path: &Path) -> String {
    format!(
        "{}: not a regular file (a FIFO, device, socket or broken link)",
        path.display()
    )
}

/// `path` made absolute as given (links not resolved, `.` and `..` taken out by name).
pub(crate) fn absolute(path: &Path) -> PathBuf {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    out
}

/// Names from the paths as given, relative to their common folder, without a `.mcap`
/// extension; an error names two logs that would share a name.
pub(crate) fn name(logs: Vec<PathBuf>) -> Result<Vec<Log>, BatchError> {
    let absolute: Vec<PathBuf> = logs.iter().map(|p| absolute(p)).collect();
    let mut common: Option<PathBuf> = absolute
        .first()
        .and_then(|p| p.parent().map(Path::to_path_buf));
    for p in &absolute {
        while let Some(c) = &common {
            if p.starts_with(c) {
                break;
            }
            common = c.parent().map(Path::to_path_buf);
        }
    }
    let mut names: BTreeMap<String, PathBuf> = BTreeMap::new();
    let mut out = Vec::new();
    for (input, abs) in logs.into_iter().zip(absolute) {
        let mut rel = common
            .as_ref()
            .and_then(|c| abs.strip_prefix(c).ok())
            .unwrap_or(&abs)
            .to_path_buf();
        if rel.extension().is_some_and(|e| e == "mcap") {
            rel.set_extension("");
        }
        let parts: Vec<String> = rel
            .components()
            .filter_map(|c| match c {
                Component::Normal(s) => Some(s.to_string_lossy().into_owned()),
                _ => None,
            })
            .collect();
        let name = parts.join("/");
        if let Some(other) = names.insert(name.clone(), input.clone()) {
            return Err(BatchError::NameClash {
                first: other,
                second: input,
                name,
            });
        }
        out.push(Log {
            input,
            name,
            problem: None,
        });
    }
    Ok(out)
}

/// The logs of `inputs`, named and sorted by name; a path that cannot be a log is one, with
/// its problem, so that the summary records it.
pub fn logs(inputs: &[PathBuf], recursive: bool, out_dir: &Path) -> Result<Vec<Log>, BatchError> {
    let (found, problems) = list(inputs, recursive, out_dir)?;
    if found.is_empty() && problems.is_empty() {
        return Err(BatchError::NoLogs);
    }
    let problem_paths: Vec<PathBuf> = problems.iter().map(|p| p.0.clone()).collect();
    let mut logs = name(found.into_iter().chain(problem_paths).collect())?;
    for log in &mut logs {
        log.problem = problems
            .iter()
            .find(|p| p.0 == log.input)
            .map(|p| p.1.clone());
    }
    logs.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(logs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_paths_below_the_common_folder() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        for p in [
            "a/x.mcap",
            "b/x.mcap",
            "b/c/y.mcap",
            "b/notes.txt",
            "b/x.MCAP",
        ] {
            std::fs::create_dir_all(d.join(p).parent().unwrap()).unwrap();
            std::fs::write(d.join(p), b"").unwrap();
        }
        let out = d.join("out");
        std::fs::create_dir_all(out.join("z")).unwrap();
        std::fs::write(out.join("z/old.corrected.mcap"), b"").unwrap();
        std::fs::write(out.join("z/log.mcap"), b"").unwrap();
        // A link loop is not followed; a link to a log is.
        std::os::unix::fs::symlink(d, d.join("b/c/up")).unwrap();
        std::os::unix::fs::symlink(d.join("b/notes.txt"), d.join("b/c/link.mcap")).unwrap();
        std::os::unix::fs::symlink(d.join("a/x.mcap"), d.join("b/c/same.mcap")).unwrap();
        let (found, problems) = list(&[d.to_path_buf()], true, &out).unwrap();
        assert!(problems.is_empty(), "{problems:?}");
        let names: Vec<String> = name(found).unwrap().into_iter().map(|l| l.name).collect();
        assert_eq!(names, ["a/x", "b/c/link", "b/c/y", "b/x", "out/z/log"]);
        // Not recursive: only the folder's own files; a file given twice counts once; the
        // name of a file given as it is keeps any extension but `.mcap`.
        let given = [d.join("b"), d.join("b/x.mcap"), d.join("b/../b/x.MCAP")];
        let (found, _) = list(&given, false, &out).unwrap();
        let mut names: Vec<String> = name(found).unwrap().into_iter().map(|l| l.name).collect();
        names.sort();
        assert_eq!(names, ["x", "x.MCAP"]);
        assert!(matches!(
            list(&[d.join("missing")], false, &out),
            Err(BatchError::MissingInput { .. })
        ));
        // Two logs one name: refused, both named.
        std::fs::write(d.join("b/c/x.mcap"), b"").unwrap();
        let e = name(vec![d.join("a/x.mcap"), d.join("b/c/../x.mcap")]);
        assert!(e.is_ok());
        let e = name(vec![d.join("x.mcap"), d.join("./x.mcap").join("../x.mcap")]).unwrap_err();
        assert!(
            e.to_string().contains("would both be written as `x`"),
            "{e}"
        );
    }

    #[test]
    fn a_path_that_cannot_be_a_log_is_listed_with_its_problem() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::write(d.join("b.mcap"), b"").unwrap();
        // A broken link named like a log: recorded, not opened.
        std::os::unix::fs::symlink(d.join("gone"), d.join("a.mcap")).unwrap();
        let logs = logs(&[d.to_path_buf()], false, &d.join("out")).unwrap();
        let names: Vec<&str> = logs.iter().map(|l| l.name.as_str()).collect();
        assert_eq!(names, ["a", "b"]);
        assert!(logs[0]
            .problem
            .as_deref()
            .is_some_and(|p| p.contains("not a regular file")));
        assert_eq!(logs[1].problem, None);
        let empty = tempfile::tempdir().unwrap();
        assert!(matches!(
            super::logs(&[empty.path().to_path_buf()], false, d),
            Err(BatchError::NoLogs)
        ));
    }
}
