//! The durable latch store: an EmergencyStop latch, and the stop number, that outlive the
//! supervisor's process (issue 30 item 1).
//!
//! One small text file per rover (`--latch-store PATH`, owned by the supervisor's user, mode
//! 0600; not keyed by `--prefix`, so a new prefix cannot bypass it). The loop hands every
//! change of the stop number or the latch to [`LatchWriter`] after the command that made it
//! is published; the writer thread writes it atomically (a temporary file, fsync, rename,
//! fsync of the directory), so a kill or a power cut at any step leaves the old record or the
//! new one. At start [`LatchFile::load`] reads it; the polarity is fail safe: a store that is
//! missing, unreadable, corrupt, or open to other users is an error, and the supervisor then
//! starts latched with `LATCH_STORE` (recovery is the operator's reset of that stop, which
//! rewrites the store; deleting the file recovers nothing). A write that fails sets
//! [`LatchSender::failed`]: the rover stops with `LATCH_STORE` until a later write succeeds
//! and the operator resets the stop.
//!
//! The file (every line required, in this order; the checksum is FNV-1a 64 of every byte
//! before its line):
//!
//! ```text
//! tipguard latch store 2
//! stop_id 3
//! latched 1
//! cause 0x00010000
//! run_id 0x5d1c0ffee0000001
//! boot_id 1b8e0a5e-....
//! stamp_ns 123456789
//! ended 0
//! checksum 0x0123456789abcdef
//! ```
//!
//! `boot_id` (the kernel's, `/proc/sys/kernel/random/boot_id`) and `stamp_ns` (the host's
//! monotonic clock) say when it was written on a rover without a real-time clock. `ended` is
//! 1 only after the run that wrote it shut down cleanly: a running supervisor's store says 0,
//! so a kill, crash, watchdog or power cut leaves 0 behind and the next start holds the
//! restart interlock (`RESTART`) until the operator's start. Format 1 (without `ended`) is
//! refused like any other unknown format: the rover starts stopped with `LATCH_STORE`.

use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender, TryRecvError, TrySendError};
use tipguard_core::LatchRecord;
use tipguard_wire::Cause;

/// The first line of a store of this format.
const HEADER: &str = "tipguard latch store 2";
/// Records queued for the writer: latch changes are rare (a stop, a reset), so a queue this
/// long never fills unless the disk hangs; a full queue is offered again with the next
/// command.
const QUEUE: usize = 16;
/// A store is a few hundred bytes; anything much larger is not one.
const MAX_BYTES: u64 = 4096;

/// The latch as stored, with where and when it was written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoredLatch {
    /// The loop's record.
    pub record: LatchRecord,
    /// The kernel's boot id when it was written.
    pub boot_id: String,
    /// Whether the run that wrote it ended cleanly: its last command, the Shutdown stop, was
    /// sent and its last latch change stored. A running supervisor's store says `false`, so
    /// a kill, crash, watchdog or power cut leaves `false` behind, and the next start holds
    /// the restart interlock.
    pub ended: bool,
}

/// Why the store cannot be trusted. Each names the file.
#[derive(Debug, thiserror::Error)]
pub enum LatchError {
    /// No store at the path.
    #[error(
        "no latch store at {path} (a new rover has none yet: the operator's reset of the stop \
         this starts with writes it)"
    )]
    Missing {
        /// The store.
        path: PathBuf,
    },
    /// It could not be read (or is not a regular file, or is too large).
    #[error("cannot read the latch store {path}: {reason}")]
    Unreadable {
        /// The store.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// Another user could read or write it, or it is not the supervisor's own.
    #[error(
        "the latch store {path} has mode {mode:o} and owner {owner}; it must be mode 600 and \
         owned by this supervisor's user ({euid})"
    )]
    Permissions {
        /// The store.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
        /// Its owner's uid.
        owner: u32,
        /// This process's effective uid.
        euid: u32,
    },
    /// It is not a complete store of this format.
    #[error("the latch store {path} is corrupt at line {line}: {what}")]
    Corrupt {
        /// The store.
        path: PathBuf,
        /// The first line that is wrong (1-based).
        line: usize,
        /// What is wrong with it.
        what: String,
    },
    /// A write failed.
    #[error("cannot write the latch store {path} ({step:?}): {source}")]
    Write {
        /// The store.
        path: PathBuf,
        /// The step that failed.
        step: WriteStep,
        /// The OS error.
        source: io::Error,
    },
    /// [`LatchFile::create_fresh`] on a path that holds a store already.
    #[error("{path} exists: a store is never made over another (its latch would be lost)")]
    Exists {
        /// The store.
        path: PathBuf,
    },
}

/// The steps of a write, in order; a kill after any of them leaves the old record or the new.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriteStep {
    /// The temporary file is created (empty).
    Created,
    /// The record is written to it.
    Written,
    /// It is fsynced.
    Synced,
    /// It is renamed over the store.
    Renamed,
    /// The directory is fsynced (the rename is durable).
    DirSynced,
}

impl WriteStep {
    /// Every step, in order.
    pub const ALL: [WriteStep; 5] = [
        WriteStep::Created,
        WriteStep::Written,
        WriteStep::Synced,
        WriteStep::Renamed,
        WriteStep::DirSynced,
    ];
}

/// The store at one path.
#[derive(Debug, Clone)]
pub struct LatchFile {
    path: PathBuf,
}

impl LatchFile {
    /// The store at `path` (nothing is read yet).
    pub fn new(path: impl Into<PathBuf>) -> LatchFile {
        LatchFile { path: path.into() }
    }

    /// Its path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn temporary(&self) -> PathBuf {
        let mut name = self.path.as_os_str().to_owned();
        name.push(".tmp");
        PathBuf::from(name)
    }

    /// Reads the store.
    ///
    /// # Errors
    /// [`LatchError`] when it is missing, unreadable, open to other users or corrupt: the
    /// caller starts stopped.
    pub fn load(&self) -> Result<StoredLatch, LatchError> {
        let path = &self.path;
        let meta = match fs::symlink_metadata(path) {
            Ok(meta) => meta,
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                return Err(LatchError::Missing { path: path.clone() });
            }
            Err(e) => return Err(unreadable(path, e.to_string())),
        };
        if !meta.file_type().is_file() {
            return Err(unreadable(path, "not a regular file".to_owned()));
        }
        if meta.len() > MAX_BYTES {
            return Err(unreadable(
                path,
                format!("{} bytes, a store has at most {MAX_BYTES}", meta.len()),
            ));
        }
        let euid = effective_uid();
        if meta.mode() & 0o077 != 0 || meta.uid() != euid {
            return Err(LatchError::Permissions {
                path: path.clone(),
                mode: meta.mode() & 0o7777,
                owner: meta.uid(),
                euid,
            });
        }
        let bytes = fs::read(path).map_err(|e| unreadable(path, e.to_string()))?;
        let text = String::from_utf8(bytes).map_err(|_| LatchError::Corrupt {
            path: path.clone(),
            line: 1,
            what: "not UTF-8 text".to_owned(),
        })?;
        parse(&text).map_err(|(line, what)| LatchError::Corrupt {
            path: path.clone(),
            line,
            what,
        })
    }

    /// Writes `latch` atomically: see [`LatchFile::write_with`].
    ///
    /// # Errors
    /// [`LatchError::Write`] naming the step that failed.
    pub fn write(&self, latch: &StoredLatch) -> Result<(), LatchError> {
        self.write_with(latch, |_| {})
    }

    /// Writes `latch` atomically, calling `after(step)` after each [`WriteStep`] (a test
    /// kills the process there): a temporary file beside the store (mode 0600), written,
    /// fsynced, renamed over the store, and the directory fsynced.
    ///
    /// # Errors
    /// [`LatchError::Write`] naming the step that failed.
    pub fn write_with(
        &self,
        latch: &StoredLatch,
        mut after: impl FnMut(WriteStep),
    ) -> Result<(), LatchError> {
        let failed = |step| {
            let path = self.path.clone();
            move |source| LatchError::Write { path, step, source }
        };
        let temporary = self.temporary();
        let mut file = OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .mode(0o600)
            // A symlink planted at the temporary name is not followed.
            .custom_flags(libc::O_NOFOLLOW)
            .open(&temporary)
            .map_err(failed(WriteStep::Created))?;
        after(WriteStep::Created);
        file.write_all(format(latch).as_bytes())
            .map_err(failed(WriteStep::Written))?;
        after(WriteStep::Written);
        file.sync_all().map_err(failed(WriteStep::Synced))?;
        after(WriteStep::Synced);
        fs::rename(&temporary, &self.path).map_err(failed(WriteStep::Renamed))?;
        after(WriteStep::Renamed);
        let dir = match self.path.parent() {
            Some(dir) if !dir.as_os_str().is_empty() => dir,
            _ => Path::new("."),
        };
        File::open(dir)
            .and_then(|d| d.sync_all())
            .map_err(failed(WriteStep::DirSynced))?;
        after(WriteStep::DirSynced);
        Ok(())
    }

    /// Makes the store of a new rover: stop 0, not latched. For tools that set a rover up
    /// (the demo, tests); an operator's first reset does the same on a real one.
    ///
    /// # Errors
    /// [`LatchError::Exists`] when a store is there already; [`LatchError::Write`].
    pub fn create_fresh(&self) -> Result<(), LatchError> {
        if fs::symlink_metadata(&self.path).is_ok() {
            return Err(LatchError::Exists {
                path: self.path.clone(),
            });
        }
        self.write(&StoredLatch {
            record: LatchRecord {
                stop_id: 0,
                latched: false,
                cause: Cause::NONE,
                run_id: 0,
                stamp_ns: 0,
            },
            boot_id: boot_id(),
            // No run has used it: nothing ended uncleanly.
            ended: true,
        })
    }
}

fn unreadable(path: &Path, reason: String) -> LatchError {
    LatchError::Unreadable {
        path: path.to_path_buf(),
        reason,
    }
}

#[allow(unsafe_code)]
fn effective_uid() -> u32 {
    // SAFETY: geteuid(2) takes nothing and cannot fail.
    unsafe { libc::geteuid() }
}

/// The kernel's boot id, or "unknown" where the kernel does not say.
pub fn boot_id() -> String {
    tipguard_wire::auth::this_boot_id()
        .ok()
        .filter(|s| s.chars().all(|c| c.is_ascii_hexdigit() || c == '-'))
        .unwrap_or_else(|| "unknown".to_owned())
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

impl StoredLatch {
    /// The store's text, exactly as [`LatchFile::write`] writes it (with its checksum).
    pub fn to_text(&self) -> String {
        format(self)
    }

    /// A store's text read back, as [`LatchFile::load`] reads it; the error is (line, what).
    ///
    /// # Errors
    /// The first line that is not what the format says, and why.
    pub fn from_text(text: &str) -> Result<StoredLatch, (usize, String)> {
        parse(text)
    }

    /// Whether the next start holds the restart interlock: the run that wrote it did not end
    /// cleanly ([`StoredLatch::ended`]).
    pub fn restarts_interlocked(&self) -> bool {
        !self.ended
    }
}

/// What a run's last write says as it ends: `ended` only when it shut down cleanly and no
/// restart interlock still holds (an interlock the operator never lifted outlives a clean
/// shutdown).
pub fn ends_cleanly(clean_shutdown: bool, interlocked: bool) -> bool {
    clean_shutdown && !interlocked
}

fn format(latch: &StoredLatch) -> String {
    let r = &latch.record;
    let body = format!(
        "{HEADER}\nstop_id {}\nlatched {}\ncause {:#010x}\nrun_id {:#018x}\nboot_id {}\nstamp_ns {}\nended {}\n",
        r.stop_id,
        u8::from(r.latched),
        r.cause.bits(),
        r.run_id,
        latch.boot_id,
        r.stamp_ns,
        u8::from(latch.ended)
    );
    let checksum = fnv1a(body.as_bytes());
    format!("{body}checksum {checksum:#018x}\n")
}

/// Parses a whole store; the error is (line, what).
fn parse(text: &str) -> Result<StoredLatch, (usize, String)> {
    let Some(body_end) = text.rfind("checksum ") else {
        return Err((text.lines().count().max(1), "no checksum line".to_owned()));
    };
    let (body, tail) = text.split_at(body_end);
    let lines: Vec<&str> = body.lines().collect();
    let keys = [
        "stop_id", "latched", "cause", "run_id", "boot_id", "stamp_ns", "ended",
    ];
    if lines.first() != Some(&HEADER) {
        return Err((1, format!("expected {HEADER:?}")));
    }
    if lines.len() != keys.len() + 1 || !body.ends_with('\n') {
        return Err((
            lines.len().max(1),
            format!("expected {} lines before the checksum", keys.len() + 1),
        ));
    }
    let checksum_line = keys.len() + 2;
    let checksum = tail
        .strip_prefix("checksum ")
        .and_then(|t| t.strip_suffix('\n'))
        .and_then(|t| t.strip_prefix("0x"))
        .and_then(|t| u64::from_str_radix(t, 16).ok())
        .ok_or((
            checksum_line,
            "the checksum is not 0x and 16 hex digits".to_owned(),
        ))?;
    if checksum != fnv1a(body.as_bytes()) {
        return Err((checksum_line, "the checksum does not match".to_owned()));
    }
    let mut values = [""; 7];
    for (i, (line, key)) in lines[1..].iter().zip(keys).enumerate() {
        values[i] = line
            .strip_prefix(key)
            .and_then(|v| v.strip_prefix(' '))
            .ok_or((i + 2, format!("expected `{key} VALUE`")))?;
    }
    let number = |i: usize, hex: bool| -> Result<u64, (usize, String)> {
        let v = values[i];
        let parsed = if hex {
            v.strip_prefix("0x")
                .and_then(|t| u64::from_str_radix(t, 16).ok())
        } else {
            v.parse().ok()
        };
        parsed.ok_or((i + 2, format!("{}: {v:?} is not a number", keys[i])))
    };
    let latched = match values[1] {
        "0" => false,
        "1" => true,
        other => return Err((3, format!("latched: {other:?} is not 0 or 1"))),
    };
    let ended = match values[6] {
        "0" => false,
        "1" => true,
        other => return Err((8, format!("ended: {other:?} is not 0 or 1"))),
    };
    let cause_bits =
        u32::try_from(number(2, true)?).map_err(|_| (4, "cause: more than 32 bits".to_owned()))?;
    let cause =
        Cause::from_bits(cause_bits).ok_or((4, format!("cause {cause_bits:#x}: reserved bits")))?;
    Ok(StoredLatch {
        record: LatchRecord {
            stop_id: number(0, false)?,
            latched,
            cause,
            run_id: number(3, true)?,
            stamp_ns: number(5, false)?,
        },
        boot_id: values[4].to_owned(),
        ended,
    })
}

/// The loop's handle on the writer: queue a record, see whether a write failed.
#[derive(Debug, Clone)]
pub struct LatchSender {
    tx: Sender<LatchRecord>,
    failed: Arc<AtomicBool>,
}

impl LatchSender {
    /// Queues `record` for the writer; false when the queue is full (offer it again).
    ///
    /// # Real-time
    /// Does not allocate, lock or block: a bounded queue's try_send, and the writer polls, so
    /// there is no sleeping receiver to wake.
    pub fn try_send(&self, record: &LatchRecord) -> bool {
        match self.tx.try_send(*record) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => false,
            // The writer is gone: nothing will be written, which is a failed store.
            Err(TrySendError::Disconnected(_)) => {
                self.failed.store(true, Ordering::Relaxed);
                false
            }
        }
    }

    /// Whether the last write failed (cleared by a write that succeeds).
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn failed(&self) -> bool {
        self.failed.load(Ordering::Relaxed)
    }
}

/// How often the writer polls the queue: polling (as the logger does) leaves a send no
/// sleeping receiver to wake, so `try_send` takes no lock and makes no system call.
const POLL: Duration = Duration::from_millis(5);
/// How soon a failed write is tried again.
const RETRY: Duration = Duration::from_millis(100);
/// At shutdown, how long a record that cannot be written is still tried.
const SHUTDOWN_RETRIES: Duration = Duration::from_secs(1);

/// The writer thread: takes records from the loop and writes the newest, off the tick thread;
/// a write that fails is tried again (every `RETRY`) until it succeeds or a newer record
/// replaces it, and [`LatchSender::failed`] holds meanwhile.
#[derive(Debug)]
pub struct LatchWriter {
    sender: Option<LatchSender>,
    /// The writer thread; it returns the last record it stored (`None`: not known).
    handle: Option<JoinHandle<Option<LatchRecord>>>,
    /// The store and boot id, for the clean end's mark ([`LatchWriter::stop`]).
    file: LatchFile,
    boot_id: String,
}

impl LatchWriter {
    /// Starts the writer for `file`, off `avoid_cpu` (the tick's CPU, so the writer never
    /// preempts the tick); every record is stored with `boot_id` and `ended` false (the run
    /// is running). `current` is the record the store holds now (the run's start), `None`
    /// when the start could not write it.
    ///
    /// # Errors
    /// The OS error when the thread cannot be started.
    pub fn spawn(
        file: LatchFile,
        boot_id: String,
        avoid_cpu: Option<usize>,
        current: Option<LatchRecord>,
    ) -> io::Result<LatchWriter> {
        let (tx, rx) = crossbeam_channel::bounded(QUEUE);
        let failed = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&failed);
        let (thread_file, thread_boot_id) = (file.clone(), boot_id.clone());
        let handle = std::thread::Builder::new()
            .name("tipguard-latch".to_owned())
            .spawn(move || {
                if let Some(cpu) = avoid_cpu
                    && let Err(error) = crate::rt::avoid_cpu(cpu)
                {
                    tracing::warn!(cpu, %error, "the latch writer could not leave the tick's CPU");
                }
                write_all(&thread_file, &thread_boot_id, &rx, &flag, current)
            })?;
        Ok(LatchWriter {
            sender: Some(LatchSender { tx, failed }),
            handle: Some(handle),
            file,
            boot_id,
        })
    }

    /// The loop's handle.
    pub fn sender(&self) -> LatchSender {
        self.sender.clone().expect("the writer runs until stopped")
    }

    /// Writes what is queued and stops (the loop has ended and dropped its senders); a record
    /// that still cannot be written is given up after `SHUTDOWN_RETRIES`, and said so.
    /// With `clean` (the run ended with its Shutdown command) the last record is written once
    /// more saying `ended`, so the next start is no restart after a fault; without it, or
    /// when that write fails, the store keeps saying the run did not end cleanly and the next
    /// start holds the restart interlock (fail safe).
    pub fn stop(mut self, clean: bool) {
        self.sender = None;
        // A writer that panicked leaves the store's content unknown: nothing to mark.
        let last = self.handle.take().and_then(|h| h.join().ok().flatten());
        if clean {
            mark_ended(&self.file, &self.boot_id, last);
        }
    }
}

/// Stores the newest queued record until the loop has gone and nothing is pending; returns
/// the last record stored (`current` when none was), `None` when the store's content is not
/// known (the last change could not be stored).
fn write_all(
    file: &LatchFile,
    boot_id: &str,
    rx: &Receiver<LatchRecord>,
    failed: &AtomicBool,
    current: Option<LatchRecord>,
) -> Option<LatchRecord> {
    let mut last = current;
    let mut pending: Option<LatchRecord> = None;
    let mut due = Instant::now();
    let mut gone_at: Option<Instant> = None;
    loop {
        // Only the newest record matters.
        loop {
            match rx.try_recv() {
                Ok(record) => {
                    pending = Some(record);
                    due = Instant::now();
                }
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    gone_at.get_or_insert_with(Instant::now);
                    break;
                }
            }
        }
        if let Some(record) = pending
            && Instant::now() >= due
        {
            let latch = StoredLatch {
                record,
                boot_id: boot_id.to_owned(),
                ended: false,
            };
            match file.write(&latch) {
                Ok(()) => {
                    pending = None;
                    last = Some(record);
                    if failed.swap(false, Ordering::Relaxed) {
                        tracing::warn!(store = %file.path().display(), "latch store written again");
                    }
                    tracing::info!(
                        store = %file.path().display(),
                        stop_id = record.stop_id,
                        latched = record.latched,
                        cause = %record.cause,
                        "latch stored"
                    );
                }
                Err(error) => {
                    if !failed.swap(true, Ordering::Relaxed) {
                        tracing::error!(
                            "{error}: the rover stops (LATCH_STORE); trying again every {} ms",
                            RETRY.as_millis()
                        );
                    }
                    due = Instant::now() + RETRY;
                }
            }
        }
        if let Some(gone) = gone_at {
            if pending.is_none() {
                return last;
            }
            if gone.elapsed() > SHUTDOWN_RETRIES {
                tracing::error!(
                    store = %file.path().display(),
                    "the last latch change could not be stored before exit: the next start \
                     reads the record before it, and holds the restart interlock"
                );
                return None;
            }
        }
        std::thread::sleep(POLL);
    }
}

/// The clean end: `last` stored once more saying `ended`. Nothing to mark when the store's
/// content is not known; a failed write leaves `ended` false (the next start is interlocked).
fn mark_ended(file: &LatchFile, boot_id: &str, last: Option<LatchRecord>) {
    let Some(record) = last else {
        return;
    };
    let latch = StoredLatch {
        record,
        boot_id: boot_id.to_owned(),
        ended: true,
    };
    match file.write(&latch) {
        Ok(()) => {
            tracing::info!(store = %file.path().display(), "latch store: the run ended cleanly")
        }
        Err(error) => tracing::error!(
            "{error}: the store could not record the clean end, so the next start holds the \
             restart interlock"
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir() -> PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "tipguard-latch-{}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn latch(stop_id: u64, latched: bool, cause: Cause) -> StoredLatch {
        StoredLatch {
            record: LatchRecord {
                stop_id,
                latched,
                cause,
                run_id: 0x5d1c_0ffe_e000_0001,
                stamp_ns: 123_456_789,
            },
            boot_id: "1b8e0a5e-0000-4000-8000-000000000001".to_owned(),
            ended: false,
        }
    }

    #[test]
    fn a_record_reads_back_as_written_and_a_fresh_store_is_stop_0_unlatched() {
        let dir = dir();
        let file = LatchFile::new(dir.join("latch"));
        assert!(matches!(file.load(), Err(LatchError::Missing { .. })));
        file.create_fresh().unwrap();
        let fresh = file.load().unwrap();
        assert_eq!((fresh.record.stop_id, fresh.record.latched), (0, false));
        assert!(matches!(
            file.create_fresh(),
            Err(LatchError::Exists { .. })
        ));
        let stored = latch(7, true, Cause::NON_FINITE | Cause::STALE_INPUT);
        file.write(&stored).unwrap();
        assert_eq!(file.load().unwrap(), stored);
        let mode = fs::metadata(file.path()).unwrap().mode() & 0o777;
        assert_eq!(mode, 0o600);
    }

    #[test]
    fn a_store_that_cannot_be_trusted_is_refused_naming_the_file_and_what() {
        let dir = dir();
        let file = LatchFile::new(dir.join("latch"));
        file.write(&latch(3, true, Cause::TILT)).unwrap();
        let good = fs::read_to_string(file.path()).unwrap();
        let path = file.path().to_owned();
        let corrupt = |text: &str| {
            fs::write(&path, text).unwrap();
            let e = file.load().unwrap_err();
            assert!(matches!(e, LatchError::Corrupt { .. }), "{e}");
            assert!(e.to_string().contains(path.to_str().unwrap()), "{e}");
            e.to_string()
        };
        // One flipped digit: the checksum.
        let flipped = good.replacen("stop_id 3", "stop_id 2", 1);
        assert!(corrupt(&flipped).contains("checksum"));
        // Cut anywhere: never read as a store.
        for cut in 0..good.len() {
            if cut > 0 {
                corrupt(&good[..cut]);
            }
        }
        corrupt("");
        corrupt("tipguard latch store 2\n");
        corrupt(&good.replacen("latched 1", "latched 2", 1));
        corrupt(&good.replacen("ended 0", "ended 7", 1));
        // Open to others, or another owner's: refused before it is read.
        fs::write(&path, &good).unwrap();
        fs::set_permissions(&path, std::os::unix::fs::PermissionsExt::from_mode(0o644)).unwrap();
        let e = file.load().unwrap_err();
        assert!(
            matches!(e, LatchError::Permissions { mode: 0o644, .. }),
            "{e}"
        );
        fs::remove_file(&path).unwrap();
        fs::create_dir(&path).unwrap();
        assert!(matches!(file.load(), Err(LatchError::Unreadable { .. })));
    }

    /// Set in the child process of the kill test: `STEP_INDEX:PATH`.
    const KILL_CHILD: &str = "TIPGUARD_LATCH_KILL_AT";

    /// A kill -9 (or a power cut) at each step of a write: this test re-runs itself as a
    /// child process (the test binary, `--exact` this test, with `KILL_CHILD` set) that starts
    /// writing a new record over an old one and SIGKILLs itself right after one step (no
    /// destructor or flush runs); the store then reads back as the old record or the new one,
    /// never torn, and a later write succeeds over whatever temporary file was left.
    #[test]
    #[allow(unsafe_code)]
    fn a_kill_at_each_step_of_a_write_leaves_the_old_record_or_the_new() {
        let old = latch(4, false, Cause::NONE);
        let new = latch(5, true, Cause::STALE_INPUT);
        if let Ok(spec) = std::env::var(KILL_CHILD) {
            let (index, path) = spec.split_once(':').expect("STEP_INDEX:PATH");
            let step = WriteStep::ALL[index.parse::<usize>().expect("a step index")];
            let _ = LatchFile::new(path).write_with(&new, |at| {
                if at == step {
                    // SAFETY: kill(2) of this (child) process with SIGKILL.
                    unsafe { libc::kill(libc::getpid(), libc::SIGKILL) };
                }
            });
            panic!("the child was not killed after {step:?}");
        }
        let dir = dir();
        let file = LatchFile::new(dir.join("latch"));
        for (i, step) in WriteStep::ALL.into_iter().enumerate() {
            file.write(&old).unwrap();
            let status = std::process::Command::new(std::env::current_exe().unwrap())
                .args([
                    "--exact",
                    "latch::tests::a_kill_at_each_step_of_a_write_leaves_the_old_record_or_the_new",
                    "--test-threads=1",
                ])
                .env(KILL_CHILD, format!("{i}:{}", file.path().display()))
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .status()
                .unwrap();
            use std::os::unix::process::ExitStatusExt;
            assert_eq!(
                status.signal(),
                Some(libc::SIGKILL),
                "step {step:?}: the child was not killed ({status})"
            );
            let read = file.load().unwrap();
            // Up to the rename the old record stands; from it, the new one.
            let expected = if i >= 3 { &new } else { &old };
            assert_eq!(&read, expected, "killed after {step:?}");
            file.write(&latch(9, false, Cause::NONE)).unwrap();
            assert_eq!(file.load().unwrap().record.stop_id, 9);
        }
    }

    #[test]
    fn the_writer_stores_the_newest_record_and_reports_a_failed_write() {
        let dir = dir();
        let file = LatchFile::new(dir.join("latch"));
        let writer = LatchWriter::spawn(file.clone(), "b".to_owned(), None, None).unwrap();
        let sender = writer.sender();
        for stop_id in 1..=3 {
            assert!(sender.try_send(&latch(stop_id, true, Cause::TILT).record));
        }
        drop(sender);
        writer.stop(false);
        assert_eq!(file.load().unwrap().record.stop_id, 3);
        assert!(
            !file.load().unwrap().ended,
            "a run that did not end cleanly"
        );
        assert!(!fs::exists(format!("{}.tmp", file.path().display())).unwrap());
        // A store in a directory that is gone: the write fails, and the loop is told.
        let gone = LatchFile::new(dir.join("missing-dir").join("latch"));
        let writer = LatchWriter::spawn(gone.clone(), "b".to_owned(), None, None).unwrap();
        let sender = writer.sender();
        assert!(sender.try_send(&latch(1, true, Cause::TILT).record));
        let start = std::time::Instant::now();
        while !sender.failed() && start.elapsed() < std::time::Duration::from_secs(10) {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert!(sender.failed(), "a failed write is reported");
        // And tried again until it succeeds: the directory comes back.
        fs::create_dir(dir.join("missing-dir")).unwrap();
        let start = std::time::Instant::now();
        while sender.failed() && start.elapsed() < std::time::Duration::from_secs(10) {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert!(!sender.failed(), "the retry succeeded");
        assert_eq!(gone.load().unwrap().record.stop_id, 1);
        assert!(gone.load().unwrap().record.latched);
        drop(sender);
        writer.stop(false);
    }

    /// Issue 30 item 1, the restart interlock: only a clean stop of the writer leaves
    /// `ended` behind, with the last record; a writer stopped otherwise (and a store the
    /// writer never wrote, its content unknown) keeps `ended` false.
    #[test]
    fn only_a_clean_end_is_stored_as_ended() {
        let dir = dir();
        let file = LatchFile::new(dir.join("latch"));
        let start = latch(4, false, Cause::NONE);
        file.write(&start).unwrap();
        let writer =
            LatchWriter::spawn(file.clone(), "b".to_owned(), None, Some(start.record)).unwrap();
        writer.stop(true);
        let stored = file.load().unwrap();
        assert!(stored.ended);
        assert_eq!(stored.record, start.record, "the last record, marked");

        let writer =
            LatchWriter::spawn(file.clone(), "b".to_owned(), None, Some(start.record)).unwrap();
        let sender = writer.sender();
        assert!(sender.try_send(&latch(5, true, Cause::TILT).record));
        drop(sender);
        writer.stop(true);
        let stored = file.load().unwrap();
        assert!(stored.ended);
        assert_eq!((stored.record.stop_id, stored.record.latched), (5, true));

        file.write(&start).unwrap();
        let writer = LatchWriter::spawn(file.clone(), "b".to_owned(), None, None).unwrap();
        writer.stop(true);
        assert!(!file.load().unwrap().ended, "content unknown: not marked");
    }

    #[test]
    fn a_store_of_the_first_format_is_refused_naming_its_header() {
        let dir = dir();
        let file = LatchFile::new(dir.join("latch"));
        file.write(&latch(4, false, Cause::NONE)).unwrap();
        let text = fs::read_to_string(file.path()).unwrap();
        fs::write(file.path(), text.replace("store 2", "store 1")).unwrap();
        let error = file.load().unwrap_err().to_string();
        assert!(error.contains("tipguard latch store 2"), "{error}");
    }
}
