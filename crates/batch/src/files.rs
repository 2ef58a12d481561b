//! The batch's own files: where a path resolves to, whether a side file (summary, JUnit, index
//! page) may be written at a path, and writing one atomically.

use std::path::{Path, PathBuf};

use crate::error::BatchError;
use crate::listing::absolute;

/// Where `path` resolves to, whether or not it exists yet (its folder's links resolved).
pub fn resolved(path: &Path) -> PathBuf {
    if let Ok(p) = path.canonicalize() {
        return p;
    }
    let abs = absolute(path);
    match (
        abs.parent().and_then(|d| d.canonicalize().ok()),
        abs.file_name(),
    ) {
        (Some(dir), Some(name)) => dir.join(name),
        _ => abs,
    }
}

/// A side file (`--summary`, `--junit`) may be written at `path`: not a link, a folder or a
/// special file, not one of `taken` (the inputs, the outputs, the other side file), its
/// folder writable. Checked before any log is processed.
pub fn check_side_file(flag: &str, path: &Path, taken: &[PathBuf]) -> Result<(), BatchError> {
    let refuse = |why: String| Err(BatchError::SideFile(why));
    if let Ok(m) = std::fs::symlink_metadata(path) {
        if !m.file_type().is_file() {
            return refuse(format!(
                "{flag} {}: not a regular file (a link, folder or device is not overwritten)",
                path.display()
            ));
        }
    }
    let at = resolved(path);
    if taken.contains(&at) {
        return refuse(format!(
            "{flag} {} is an input or an output of the batch",
            path.display()
        ));
    }
    let dir = at.parent().unwrap_or(Path::new("."));
    if let Err(e) = std::fs::create_dir_all(dir) {
        return refuse(format!("{flag} {}: {e}", path.display()));
    }
    let probe = dir.join(format!(".dgkf-probe-{}", std::process::id()));
    if let Err(e) = std::fs::write(&probe, b"") {
        return refuse(format!(
            "{flag} {}: cannot write in {}: {e}",
            path.display(),
            dir.display()
        ));
    }
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Writes `text` to `path` through a temporary name in the same folder.
pub fn write_atomically(path: &Path, text: &str) -> Result<(), BatchError> {
    let fail = |source: std::io::Error| BatchError::Write {
        path: path.to_path_buf(),
        source,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(fail)?;
    }
    let tmp = path.with_file_name(format!(
        ".{}.tmp{}",
        path.file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
        std::process::id()
    ));
    std::fs::write(&tmp, text).map_err(fail)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        fail(e)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_side_file_is_refused_on_an_input_a_folder_or_a_link() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::write(d.join("in.mcap"), b"x").unwrap();
        let taken = [resolved(&d.join("in.mcap"))];
        // Another spelling of a taken path is the same file.
        let e = check_side_file("--junit", &d.join("sub/../in.mcap"), &taken);
        assert!(
            matches!(&e, Err(BatchError::SideFile(m)) if m.contains("an input or an output")),
            "{e:?}"
        );
        std::fs::create_dir(d.join("folder")).unwrap();
        let e = check_side_file("--summary", &d.join("folder"), &taken).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        std::os::unix::fs::symlink(d.join("in.mcap"), d.join("link.json")).unwrap();
        assert!(check_side_file("--summary", &d.join("link.json"), &taken).is_err());
        // A new file in a new folder is fine, and leaves no probe behind.
        check_side_file("--summary", &d.join("new/s.json"), &taken).unwrap();
        assert_eq!(std::fs::read_dir(d.join("new")).unwrap().count(), 0);
    }

    #[test]
    fn an_atomic_write_leaves_only_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a/b.json");
        write_atomically(&path, "one").unwrap();
        write_atomically(&path, "two").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "two");
        assert_eq!(std::fs::read_dir(dir.path().join("a")).unwrap().count(), 1);
        // A folder in the way: an error naming the file, no temporary left.
        let blocked = dir.path().join("a/b.json/c.json");
        let e = write_atomically(&blocked, "x").unwrap_err();
        assert!(e.to_string().contains("c.json"), "{e}");
        assert_eq!(std::fs::read_dir(dir.path().join("a")).unwrap().count(), 1);
    }
}
