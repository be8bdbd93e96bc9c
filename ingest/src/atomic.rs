//! Outputs written whole or not at all ([`AtomicFile`]): to a temporary file
//! beside the destination, renamed over it once complete, removed when not.
//! A failed run never destroys an earlier result, and a reader never sees
//! half a file.
//!
//! It lives here, in the crate that owns files, so that every writer of an
//! output uses the same one: the CLI's reports, tables and calibrations,
//! viz's `.rrd` files and plots, and whatever binding is built over these
//! crates.

use std::path::{Path, PathBuf};

/// Why an output could not be put in place.
#[derive(Debug, thiserror::Error)]
pub enum AtomicWriteError {
    /// The temporary file could not be written.
    #[error("writing {}", path.display())]
    Write {
        /// The temporary file.
        path: PathBuf,
        /// What the file system said.
        #[source]
        source: std::io::Error,
    },
    /// The finished temporary file could not be read back for its size.
    #[error("reading {}", path.display())]
    Read {
        /// The temporary file.
        path: PathBuf,
        /// What the file system said.
        #[source]
        source: std::io::Error,
    },
    /// The temporary file could not be renamed over the destination.
    #[error("renaming {} to {}", from.display(), to.display())]
    Rename {
        /// The temporary file.
        from: PathBuf,
        /// The destination.
        to: PathBuf,
        /// What the file system said.
        #[source]
        source: std::io::Error,
    },
}

/// One output on its way to `destination`: write [`AtomicFile::path`] by any
/// means (bytes, a file sink, an encoder), then [`AtomicFile::commit`].
/// Dropped uncommitted, the temporary file is removed.
///
/// ```no_run
/// use meshwatch_ingest::AtomicFile;
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let out = AtomicFile::new("report.json");
/// std::fs::write(out.path(), b"{}")?;
/// let bytes = out.commit()?;
/// # Ok(()) }
/// ```
#[derive(Debug)]
pub struct AtomicFile {
    tmp: PathBuf,
    destination: PathBuf,
    /// Renamed into place: there is nothing left to remove.
    placed: bool,
}

impl AtomicFile {
    /// The temporary file sits in the destination's directory, so that the
    /// rename stays on one file system, and keeps its extension (an encoder
    /// may choose its format by it): `dir/.name.PID.tmp.ext`.
    pub fn new(destination: impl Into<PathBuf>) -> Self {
        let destination = destination.into();
        let stem = destination
            .file_stem()
            .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
        let extension = destination
            .extension()
            .map_or_else(String::new, |e| format!(".{}", e.to_string_lossy()));
        let name = format!(".{stem}.{}.tmp{extension}", std::process::id());
        let tmp = match destination.parent() {
            Some(dir) if !dir.as_os_str().is_empty() => dir.join(name),
            _ => PathBuf::from(name),
        };
        AtomicFile {
            tmp,
            destination,
            placed: false,
        }
    }

    /// Where to write: the temporary file.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Where the file goes once complete.
    pub fn destination(&self) -> &Path {
        &self.destination
    }

    /// Moves the finished temporary file over the destination; returns its
    /// size in bytes.
    pub fn commit(mut self) -> Result<u64, AtomicWriteError> {
        let size = std::fs::metadata(&self.tmp)
            .map_err(|source| AtomicWriteError::Read {
                path: self.tmp.clone(),
                source,
            })?
            .len();
        std::fs::rename(&self.tmp, &self.destination).map_err(|source| {
            AtomicWriteError::Rename {
                from: self.tmp.clone(),
                to: self.destination.clone(),
                source,
            }
        })?;
        self.placed = true;
        Ok(size)
    }

    /// Writes `bytes` and commits them.
    pub fn write(self, bytes: &[u8]) -> Result<u64, AtomicWriteError> {
        std::fs::write(&self.tmp, bytes).map_err(|source| AtomicWriteError::Write {
            path: self.tmp.clone(),
            source,
        })?;
        self.commit()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.placed {
            // Nothing may be there yet (the writer failed before it created
            // the file), so an error here says nothing.
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `bytes` to `destination` through an [`AtomicFile`]; returns the
/// size.
pub fn write_atomically(
    destination: impl Into<PathBuf>,
    bytes: &[u8],
) -> Result<u64, AtomicWriteError> {
    AtomicFile::new(destination).write(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("meshwatch-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("the temporary directory is writable");
        dir.join(name)
    }

    #[test]
    fn the_temporary_file_sits_beside_the_destination_and_keeps_its_extension() {
        let t = AtomicFile::new("/x/tradeoff.png");
        let name = t.path().file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(t.path().parent(), Some(Path::new("/x")));
        assert!(
            name.starts_with(".tradeoff.") && name.ends_with(".tmp.png"),
            "{name}"
        );
        let bare = AtomicFile::new("report");
        assert_eq!(bare.path().parent(), Some(Path::new("")));
        assert!(bare.path().to_string_lossy().ends_with(".tmp"));
    }

    #[test]
    fn a_committed_file_replaces_the_destination_and_leaves_no_temporary() {
        let dest = scratch("committed.json");
        std::fs::write(&dest, b"earlier").unwrap();
        let out = AtomicFile::new(&dest);
        let tmp = out.path().to_path_buf();
        assert_eq!(out.write(b"later").unwrap(), 5);
        assert_eq!(std::fs::read(&dest).unwrap(), b"later");
        assert!(!tmp.exists());
    }

    #[test]
    fn an_uncommitted_file_is_removed_and_the_destination_kept() {
        let dest = scratch("dropped.json");
        std::fs::write(&dest, b"earlier").unwrap();
        let out = AtomicFile::new(&dest);
        std::fs::write(out.path(), b"half").unwrap();
        let tmp = out.path().to_path_buf();
        drop(out);
        assert!(!tmp.exists());
        assert_eq!(std::fs::read(&dest).unwrap(), b"earlier");
    }

    #[test]
    fn a_failed_write_names_the_temporary_file_and_leaves_nothing() {
        let dest = scratch("no/such/dir/out.json");
        let err = write_atomically(&dest, b"x").unwrap_err();
        assert!(
            matches!(&err, AtomicWriteError::Write { path, .. } if path.parent() == dest.parent()),
            "{err}"
        );
    }
}
