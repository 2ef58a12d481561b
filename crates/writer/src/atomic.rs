//! Files written under a temporary name and renamed into place on success.

use std::collections::BTreeSet;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::{Result, WriteError};

/// The temporary files of this process's outputs not yet committed, so that a signal handler
/// can remove them ([`remove_uncommitted`]) before the process exits.
static UNCOMMITTED: Mutex<BTreeSet<PathBuf>> = Mutex::new(BTreeSet::new());

fn registry() -> std::sync::MutexGuard<'static, BTreeSet<PathBuf>> {
    UNCOMMITTED.lock().unwrap_or_else(|e| e.into_inner())
}

/// Removes the temporary file of every output not yet committed (for a signal handler that
/// is about to end the process: no partial file is left behind). Returns how many it removed.
pub fn remove_uncommitted() -> usize {
    let mut pending = registry();
    let removed = pending
        .iter()
        .filter(|p| std::fs::remove_file(p).is_ok())
        .count();
    pending.clear();
    removed
}

/// Refuses an output path that is not a new or ordinary file, or that is one of `inputs`
/// (by file identity: another spelling, a hard link or a symlink of an input is the input).
/// A symlink or a special file (`/dev/null`, a FIFO, a directory) as an output is refused:
/// the temporary file would be renamed over the link, or could not be renamed over the file.
pub fn check_output(path: &Path, inputs: &[&Path]) -> Result<()> {
    let refuse = |reason: String| WriteError::Refused {
        path: path.to_path_buf(),
        reason,
    };
    if let Ok(meta) = std::fs::symlink_metadata(path) {
        if meta.file_type().is_symlink() {
            return Err(refuse(
                "is a symbolic link; name the file it points to".into(),
            ));
        }
        if !meta.file_type().is_file() {
            return Err(refuse("is not a regular file".into()));
        }
    }
    for input in inputs {
        if same_file(path, input) {
            return Err(refuse(format!("is the input {}", input.display())));
        }
    }
    Ok(())
}

/// Do `a` and `b` name the same file? By device and inode when both exist, else by their
/// absolute paths with the folders resolved.
pub fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(x), Ok(y)) = (std::fs::metadata(a), std::fs::metadata(b)) {
            return (x.dev(), x.ino()) == (y.dev(), y.ino());
        }
    }
    let resolved = |p: &Path| -> Option<PathBuf> {
        if let Ok(c) = p.canonicalize() {
            return Some(c);
        }
        let dir = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.canonicalize().ok()?,
            _ => std::env::current_dir().ok()?,
        };
        Some(dir.join(p.file_name()?))
    };
    match (resolved(a), resolved(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

/// A file being written. Until [`AtomicFile::commit`] it lives under a temporary name in the
/// destination's folder; dropping it uncommitted deletes it, so a failed run never leaves a
/// partial file under the final name.
pub struct AtomicFile {
    path: PathBuf,
    temp: Option<tempfile::NamedTempFile>,
    buf: Option<BufWriter<File>>,
}

impl Drop for AtomicFile {
    /// An uncommitted file is deleted (by `NamedTempFile`) and leaves the registry.
    fn drop(&mut self) {
        if let Some(t) = &self.temp {
            registry().remove(t.path());
        }
    }
}

impl AtomicFile {
    /// Prepares to write `path`.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let io = |source| WriteError::Io {
            path: path.clone(),
            source,
        };
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let prefix = format!(".{name}.");
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix).suffix(".tmp");
        // An ordinary output file (rw-r--r-- before the umask), not tempfile's private 0600.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            builder.permissions(std::fs::Permissions::from_mode(0o644));
        }
        // tempfile names its random temporary path in the error; the user named `path`.
        let temp = builder.tempfile_in(&dir).map_err(|e| {
            let text = e.to_string();
            let cause = text.split(" at path ").next().unwrap_or(&text).to_string();
            io(std::io::Error::new(e.kind(), cause))
        })?;
        registry().insert(temp.path().to_path_buf());
        let file = temp.reopen().map_err(io)?;
        Ok(AtomicFile {
            path,
            temp: Some(temp),
            buf: Some(BufWriter::with_capacity(1 << 16, file)),
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes out what is buffered (the file stays under its temporary name), so that a later
    /// [`AtomicFile::commit`] only renames.
    pub fn flush_all(&mut self) -> Result<()> {
        let path = self.path.clone();
        self.buf()
            .and_then(|b| b.flush())
            .map_err(|source| WriteError::Io { path, source })
    }

    /// Flushes and renames the file into place. (No fsync: the rename is atomic against a
    /// failing or killed process, which is the promise; durability across power loss is the
    /// file system's, and an fsync per output cost more than the whole filter in benches.)
    pub fn commit(mut self) -> Result<()> {
        let io = |source| WriteError::Io {
            path: self.path.clone(),
            source,
        };
        if let Some(buf) = self.buf.take() {
            buf.into_inner().map_err(|e| io(e.into_error()))?;
        }
        let temp = self
            .temp
            .take()
            .ok_or_else(|| io(std::io::Error::other("file already committed")))?;
        let temp_path = temp.path().to_path_buf();
        let persisted = temp.persist(&self.path);
        registry().remove(&temp_path);
        persisted.map_err(|e| WriteError::Io {
            path: self.path.clone(),
            source: e.error,
        })?;
        Ok(())
    }

    fn buf(&mut self) -> std::io::Result<&mut BufWriter<File>> {
        self.buf
            .as_mut()
            .ok_or_else(|| std::io::Error::other("file already committed"))
    }
}

impl Write for AtomicFile {
    fn write(&mut self, data: &[u8]) -> std::io::Result<usize> {
        self.buf()?.write(data)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.buf()?.flush()
    }
}

impl Seek for AtomicFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.buf()?.seek(pos)
    }
}

/// Writes `bytes` to `path` atomically.
pub fn write_all(path: impl AsRef<Path>, bytes: &[u8]) -> Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes).map_err(|source| WriteError::Io {
        path: f.path().to_path_buf(),
        source,
    })?;
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_under_final_name_until_commit() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.mcap");
        let mut f = AtomicFile::create(&p).unwrap();
        f.write_all(b"abc").unwrap();
        assert!(!p.exists());
        drop(f);
        assert!(!p.exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        let mut f = AtomicFile::create(&p).unwrap();
        f.write_all(b"abc").unwrap();
        f.commit().unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"abc");
    }
}
