//! Bounded reads of regular files, for every loader of tipguard (model, policy, trial CSV and
//! sidecar, BorealTC).
//!
//! A path given to a loader may name anything: a FIFO (reading blocks for ever), a device
//! (`/dev/zero` never ends, so a reader grows until the process runs out of memory), a
//! directory. [`open_regular`] opens the path (following symlinks) without blocking, checks
//! on the open handle that it is a regular file (no race between a check and the open), and
//! refuses a file larger than the caller's cap; the returned [`CappedFile`] also fails a read
//! past the cap, should the file grow while it is read. [`read_to_string`] reads a whole file
//! through it. Each crate keeps its own cap beside its loader (a model 64 MiB, a policy 1 MiB,
//! a trial CSV 1 GiB) and its own error enum, holding a [`ReadFileError`].

#![forbid(unsafe_code)]
use std::fs::File;
use std::io::{self, Read};
use std::path::{Path, PathBuf};

/// One mebibyte, the unit the loaders' caps are written in.
pub const MIB: u64 = 1 << 20;

/// Reading a file failed, or the path is not a file to read.
#[derive(Debug, thiserror::Error)]
pub enum ReadFileError {
    /// The path could not be opened (missing, no permission).
    #[error("cannot open {}: {source}", path.display())]
    Open {
        /// The path.
        path: PathBuf,
        /// The operating system's reason.
        source: io::Error,
    },
    /// The path (after following symlinks) is not a regular file.
    #[error("{} is {kind}, not a regular file", path.display())]
    NotRegular {
        /// The path.
        path: PathBuf,
        /// What it is: "a FIFO", "a character device", "a directory", ...
        kind: &'static str,
    },
    /// The file is larger than the loader's cap.
    #[error("{} is larger than the {cap_bytes}-byte cap for this kind of file", path.display())]
    TooLarge {
        /// The path.
        path: PathBuf,
        /// The cap, in bytes.
        cap_bytes: u64,
    },
    /// Reading failed part way (I/O error), or the text is not UTF-8.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The path.
        path: PathBuf,
        /// The reason.
        source: io::Error,
    },
}

/// The error a [`CappedFile`] returns once more than its cap has been read; find it with
/// [`is_cap_exceeded`] inside an error a parser wrapped.
#[derive(Debug, thiserror::Error)]
#[error("more than {cap_bytes} bytes: over the cap for this kind of file")]
pub struct CapExceeded {
    /// The cap, in bytes.
    pub cap_bytes: u64,
}

/// Whether `error` is (or wraps) a [`CapExceeded`], and its cap.
pub fn is_cap_exceeded(error: &io::Error) -> Option<u64> {
    error
        .get_ref()
        .and_then(|inner| inner.downcast_ref::<CapExceeded>())
        .map(|e| e.cap_bytes)
}

/// A regular file opened by [`open_regular`], read through `Read::take(cap + 1)`: reading
/// byte `cap + 1` fails with [`CapExceeded`].
#[derive(Debug)]
pub struct CappedFile {
    inner: io::Take<File>,
    cap_bytes: u64,
}

impl Read for CappedFile {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        if self.inner.limit() == 0 {
            // The (cap + 1)-th byte arrived: the file is over the cap.
            return Err(io::Error::other(CapExceeded {
                cap_bytes: self.cap_bytes,
            }));
        }
        Ok(n)
    }
}

/// Opens `path` for reading if it is a regular file (after following symlinks) of at most
/// `cap_bytes` bytes. Never blocks: a FIFO is opened non-blocking and refused.
///
/// # Errors
/// [`ReadFileError::Open`], [`ReadFileError::NotRegular`], [`ReadFileError::TooLarge`].
pub fn open_regular(path: &Path, cap_bytes: u64) -> Result<CappedFile, ReadFileError> {
    let file = open_nonblocking(path).map_err(|source| ReadFileError::Open {
        path: path.to_owned(),
        source,
    })?;
    // fstat on the handle just opened: what is read is what was checked.
    let metadata = file.metadata().map_err(|source| ReadFileError::Open {
        path: path.to_owned(),
        source,
    })?;
    let file_type = metadata.file_type();
    if !file_type.is_file() {
        return Err(ReadFileError::NotRegular {
            path: path.to_owned(),
            kind: kind_of(&file_type),
        });
    }
    if metadata.len() > cap_bytes {
        return Err(ReadFileError::TooLarge {
            path: path.to_owned(),
            cap_bytes,
        });
    }
    Ok(CappedFile {
        inner: file.take(cap_bytes.saturating_add(1)),
        cap_bytes,
    })
}

/// Reads a whole regular file of at most `cap_bytes` bytes as UTF-8 text.
///
/// # Errors
/// As [`open_regular`], and [`ReadFileError::Read`] (I/O error, not UTF-8);
/// [`ReadFileError::TooLarge`] also when the file grew past the cap while read.
pub fn read_to_string(path: &Path, cap_bytes: u64) -> Result<String, ReadFileError> {
    let mut file = open_regular(path, cap_bytes)?;
    let mut text = String::new();
    match file.read_to_string(&mut text) {
        Ok(_) => Ok(text),
        Err(e) if is_cap_exceeded(&e).is_some() => Err(ReadFileError::TooLarge {
            path: path.to_owned(),
            cap_bytes,
        }),
        Err(source) => Err(ReadFileError::Read {
            path: path.to_owned(),
            source,
        }),
    }
}

#[cfg(unix)]
fn open_nonblocking(path: &Path) -> io::Result<File> {
    use std::os::unix::fs::OpenOptionsExt;
    // O_NONBLOCK: opening a FIFO for reading would otherwise wait for a writer for ever. It
    // does not change how a regular file reads.
    std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
}

#[cfg(not(unix))]
fn open_nonblocking(path: &Path) -> io::Result<File> {
    File::open(path)
}

#[cfg(unix)]
fn kind_of(file_type: &std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if file_type.is_dir() {
        "a directory"
    } else if file_type.is_fifo() {
        "a FIFO"
    } else if file_type.is_char_device() {
        "a character device"
    } else if file_type.is_block_device() {
        "a block device"
    } else if file_type.is_socket() {
        "a socket"
    } else {
        "not a file"
    }
}

#[cfg(not(unix))]
fn kind_of(file_type: &std::fs::FileType) -> &'static str {
    if file_type.is_dir() {
        "a directory"
    } else {
        "not a file"
    }
}

/// Helpers for the loaders' tests (feature `testing`): a scratch folder, a FIFO to refuse and
/// a time box for a load that must not hang.
#[cfg(any(test, feature = "testing"))]
pub mod testing {
    use std::path::{Path, PathBuf};

    /// A fresh folder for one test's files (`tipguard-WHAT-PID` in the temp folder), removed
    /// with everything in it when dropped.
    #[derive(Debug)]
    pub struct TempDir(pub PathBuf);

    impl TempDir {
        /// Creates it.
        ///
        /// # Panics
        /// If it cannot (a test's set-up failed).
        pub fn new(what: &str) -> TempDir {
            let dir = std::env::temp_dir().join(format!("tipguard-{what}-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
            TempDir(dir)
        }

        /// The folder.
        pub fn path(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// Makes a FIFO at `path` (`mkfifo`, which every test machine has).
    ///
    /// # Panics
    /// If it cannot (a test's set-up failed).
    pub fn mkfifo(path: &Path) {
        let status = std::process::Command::new("mkfifo")
            .arg(path)
            .status()
            .expect("run mkfifo");
        assert!(status.success(), "mkfifo {}", path.display());
    }

    /// Runs `f` on a thread and waits at most 20 s: a load that blocks (a FIFO opened for
    /// reading waits for a writer for ever) fails the test instead of hanging it.
    ///
    /// # Panics
    /// If `f` did not return within 20 s ("`what`: the load hung").
    pub fn within_20_s<T: Send + 'static>(what: &str, f: impl FnOnce() -> T + Send + 'static) -> T {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let _ = tx.send(f());
        });
        rx.recv_timeout(std::time::Duration::from_secs(20))
            .unwrap_or_else(|_| panic!("{what}: the load hung"))
    }
}

#[cfg(test)]
mod tests {
    use super::testing::{TempDir, mkfifo};
    use super::*;

    #[test]
    fn a_regular_file_within_the_cap_is_read() {
        let dir = TempDir::new("fileio-regular");
        let path = dir.0.join("a.txt");
        std::fs::write(&path, "12345").unwrap();
        assert_eq!(read_to_string(&path, 5).unwrap(), "12345");
        // Through a symlink too.
        let link = dir.0.join("link");
        std::os::unix::fs::symlink(&path, &link).unwrap();
        assert_eq!(read_to_string(&link, 100).unwrap(), "12345");
    }

    #[test]
    fn a_file_over_the_cap_is_refused() {
        let dir = TempDir::new("fileio-cap");
        let path = dir.0.join("a.txt");
        std::fs::write(&path, "123456").unwrap();
        let error = read_to_string(&path, 5).unwrap_err();
        assert!(
            matches!(error, ReadFileError::TooLarge { cap_bytes: 5, .. }),
            "{error}"
        );
    }

    #[test]
    fn a_capped_reader_fails_past_the_cap_even_if_the_size_grew() {
        let dir = TempDir::new("fileio-grow");
        let path = dir.0.join("a.txt");
        std::fs::write(&path, "12345").unwrap();
        let mut file = open_regular(&path, 5).unwrap();
        std::fs::write(&path, "1234567890").unwrap();
        let mut text = String::new();
        let error = file.read_to_string(&mut text).unwrap_err();
        assert_eq!(is_cap_exceeded(&error), Some(5));
    }

    #[test]
    fn a_fifo_is_refused_without_blocking() {
        let dir = TempDir::new("fileio-fifo");
        let fifo = dir.0.join("fifo");
        mkfifo(&fifo);
        let link = dir.0.join("link");
        std::os::unix::fs::symlink(&fifo, &link).unwrap();
        for path in [&fifo, &link] {
            let error = read_to_string(path, 1 << 20).unwrap_err();
            assert_eq!(
                error.to_string(),
                format!("{} is a FIFO, not a regular file", path.display())
            );
        }
    }

    #[test]
    fn devices_and_directories_are_refused() {
        for (path, kind) in [
            ("/dev/zero", "a character device"),
            ("/dev/null", "a character device"),
            ("/", "a directory"),
        ] {
            match read_to_string(Path::new(path), 1 << 20) {
                Err(ReadFileError::NotRegular { kind: found, .. }) => assert_eq!(found, kind),
                other => panic!("{path}: expected NotRegular, got {other:?}"),
            }
        }
    }

    #[test]
    fn a_missing_file_names_the_path() {
        let error = read_to_string(Path::new("/nonexistent/x.toml"), 10).unwrap_err();
        assert!(matches!(error, ReadFileError::Open { .. }));
        assert!(
            error
                .to_string()
                .starts_with("cannot open /nonexistent/x.toml: ")
        );
    }
}
