//! Files written under a temporary name and renamed into place on success.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::{Result, WriteError};

/// A file being written. Until [`AtomicFile::commit`] it lives under a temporary name in the
/// destination's folder; dropping it uncommitted deletes it, so a failed run never leaves a
/// partial file under the final name.
pub struct AtomicFile {
    path: PathBuf,
    temp: tempfile::NamedTempFile,
    buf: Option<BufWriter<File>>,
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
        let temp = builder.tempfile_in(&dir).map_err(io)?;
        let file = temp.reopen().map_err(io)?;
        Ok(AtomicFile {
            path,
            temp,
            buf: Some(BufWriter::with_capacity(1 << 16, file)),
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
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
        self.temp.persist(&self.path).map_err(|e| WriteError::Io {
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
