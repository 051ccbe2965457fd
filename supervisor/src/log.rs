//! Logging off the hot path: the tick thread puts small `Copy` events into a bounded,
//! preallocated crossbeam queue; a logger thread formats them with `tracing`.
//!
//! The logger polls the queue (every [`DRAIN_INTERVAL`]) instead of blocking on it, so a send
//! never has a sleeping receiver to wake: `try_send` stays a few atomic operations, without a
//! lock or a system call. When the queue is full the event is dropped and counted.
//!
//! The black box rides the same queue: with `--record DIR` the tick thread also queues every
//! IMU sample, command, status and reset request ([`Record`], `Copy`), and the logger thread
//! writes them to MCAP ([`tipguard_blackbox::Recorder`]), writes the open chunk out at every
//! drain (what a kill -9 can lose) and `fdatasync`s the file every 80 ms (a power cut). A
//! record that finds the queue full is dropped and counted, never waited for, and the count
//! goes into the recording.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_channel::{Receiver, Sender, TrySendError, bounded};
use tipguard_blackbox::{Record, Recorder};
use tipguard_core::LogEvent;
use tipguard_ipc::PublishError;

/// Events queued by [`LogQueue::try_send`].
pub const QUEUE_CAPACITY: usize = 1024;
/// Log events (tipguard's and iceoryx2's, through `tracing`) up to `level` go to stderr, with
/// colour on a terminal: the one set-up of every tipguard process (`tipguard-supervisor`,
/// `tipguard`, the latency benchmark's UDP supervisor). The first call of a process wins.
pub fn to_stderr(level: tracing_subscriber::filter::LevelFilter) {
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_max_level(level)
        .try_init();
}

/// How often the logger thread drains the queue.
pub const DRAIN_INTERVAL: Duration = Duration::from_millis(20);

/// One thing worth a log line, from the tick thread: the loop's own events and the
/// adapter's (publishing and receiving over iceoryx2).
// Records (a status is 312 bytes) are the large variant: boxing would allocate on the tick
// thread; the queue's slots are preallocated at the largest size.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SupervisorEvent {
    /// An event of the loop ([`tipguard_core::Engine`]).
    Loop(LogEvent),
    /// Publishing failed.
    PublishFailed {
        /// `command` or `status`.
        what: &'static str,
        /// Why.
        error: PublishError,
    },
    /// Receiving or waiting failed.
    InputFailed,
    /// Receiving reset requests failed.
    ResetInputFailed,
    /// Something for the black box.
    Record(Record),
}

impl From<LogEvent> for SupervisorEvent {
    fn from(event: LogEvent) -> SupervisorEvent {
        SupervisorEvent::Loop(event)
    }
}

/// The tick thread's end of the log queue.
#[derive(Debug)]
pub struct LogQueue {
    tx: Sender<SupervisorEvent>,
    dropped: u64,
    /// Whether a recorder reads the records (without one they are not queued at all).
    recording: bool,
    /// Records dropped because the queue was full, read by the logger thread.
    records_dropped: Arc<AtomicU64>,
}

impl LogQueue {
    /// Queues `event`, or counts it as dropped when the queue is full.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn try_send(&mut self, event: impl Into<SupervisorEvent>) {
        if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) =
            self.tx.try_send(event.into())
        {
            self.dropped += 1;
        }
    }

    /// Events dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Queues `record` for the black box (nothing without one), or counts it as dropped when
    /// the queue is full.
    ///
    /// # Real-time
    /// Does not allocate, lock or block (a copy into the preallocated queue, or one relaxed
    /// atomic add).
    #[inline]
    pub fn try_record(&mut self, record: Record) {
        if self.recording && self.tx.try_send(SupervisorEvent::Record(record)).is_err() {
            self.records_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Records dropped because the queue was full.
    pub fn records_dropped(&self) -> u64 {
        self.records_dropped.load(Ordering::Relaxed)
    }
}

/// The logger thread.
#[derive(Debug)]
pub struct Logger {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Logger {
    /// Starts the logger thread and returns it with the queue's sending end: a queue of
    /// [`QUEUE_CAPACITY`] events.
    ///
    /// # Panics
    /// If the thread cannot be spawned (at init).
    pub fn spawn() -> (Logger, LogQueue) {
        Logger::spawn_recording(QUEUE_CAPACITY, None, None)
    }

    /// [`Logger::spawn`] with a queue of `capacity` events and, with `recorder`, the black
    /// box written from the queue's records; with `avoid_cpu` (the tick thread's CPU) the
    /// logger thread runs on any other CPU ([`crate::rt::avoid_cpu`]).
    ///
    /// # Panics
    /// If the thread cannot be spawned (at init).
    pub fn spawn_recording(
        capacity: usize,
        recorder: Option<Recorder>,
        avoid_cpu: Option<usize>,
    ) -> (Logger, LogQueue) {
        let (tx, rx) = bounded(capacity.max(1));
        let stop = Arc::new(AtomicBool::new(false));
        let records_dropped = Arc::new(AtomicU64::new(0));
        let thread_stop = Arc::clone(&stop);
        let thread_dropped = Arc::clone(&records_dropped);
        let recording = recorder.is_some();
        let thread = std::thread::Builder::new()
            .name("tipguard-log".to_owned())
            .spawn(move || {
                if let Some(cpu) = avoid_cpu
                    && let Err(error) = crate::rt::avoid_cpu(cpu)
                {
                    tracing::warn!(cpu, %error, "the logger thread could not leave the tick's CPU");
                }
                drain(&rx, &thread_stop, recorder, &thread_dropped)
            })
            .expect("spawn the logger thread");
        (
            Logger {
                stop,
                thread: Some(thread),
            },
            LogQueue {
                tx,
                dropped: 0,
                recording,
                records_dropped,
            },
        )
    }

    /// Drains what is left and joins the thread.
    pub fn stop(mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// The black box on the logger thread: the recorder, until it fails (then the failure is
/// logged once and recording stops; the supervisor goes on: a lost black box does not make
/// driving unsafe, and the log says so loudly).
struct BlackBox {
    recorder: Option<Recorder>,
    last_log_time: u64,
}

impl BlackBox {
    fn record(&mut self, record: &Record) {
        self.last_log_time = self.last_log_time.max(record.log_time());
        let result = match self.recorder.as_mut() {
            Some(recorder) => recorder.write(record),
            None => return,
        };
        self.check(result);
    }

    fn sync(&mut self, dropped: u64) {
        let at = self.last_log_time;
        let result = match self.recorder.as_mut() {
            Some(recorder) => recorder
                .note_dropped(dropped, at)
                .and_then(|()| recorder.flush())
                .and_then(|()| recorder.sync_if_due()),
            None => return,
        };
        self.check(result);
    }

    fn check(&mut self, result: Result<(), tipguard_blackbox::RecordError>) {
        if let Err(error) = result {
            tracing::error!(%error, "the black box failed: recording stops (the supervisor goes on)");
            self.recorder = None;
        }
    }

    fn finish(&mut self, dropped: u64) {
        self.sync(dropped);
        if let Some(recorder) = self.recorder.take() {
            let written = recorder.written();
            match recorder.finish() {
                Ok(files) => tracing::info!(
                    messages = written,
                    records_dropped = dropped,
                    files = files.len(),
                    last = %files.last().map(|p| p.display().to_string()).unwrap_or_default(),
                    "black box closed"
                ),
                Err(error) => tracing::error!(%error, "the black box could not be closed"),
            }
        }
    }
}

fn drain(
    rx: &Receiver<SupervisorEvent>,
    stop: &AtomicBool,
    recorder: Option<Recorder>,
    records_dropped: &AtomicU64,
) {
    let mut black_box = BlackBox {
        recorder,
        last_log_time: 0,
    };
    loop {
        let stopping = stop.load(Ordering::Acquire);
        while let Ok(event) = rx.try_recv() {
            match &event {
                SupervisorEvent::Record(record) => black_box.record(record),
                other => write(other),
            }
        }
        if stopping {
            black_box.finish(records_dropped.load(Ordering::Relaxed));
            return;
        }
        black_box.sync(records_dropped.load(Ordering::Relaxed));
        std::thread::sleep(DRAIN_INTERVAL);
    }
}

fn write(event: &SupervisorEvent) {
    let event = match *event {
        SupervisorEvent::Record(_) => return,
        SupervisorEvent::Loop(event) => event,
        SupervisorEvent::PublishFailed { what, error } => {
            tracing::error!(what, %error, "publish failed");
            return;
        }
        SupervisorEvent::InputFailed => {
            tracing::error!("receiving IMU samples failed");
            return;
        }
        SupervisorEvent::ResetInputFailed => {
            tracing::error!("receiving reset requests failed");
            return;
        }
    };
    match event {
        LogEvent::FirstSample { seq } => tracing::info!(seq, "first IMU sample"),
        LogEvent::Level {
            sample_seq,
            from,
            to,
            cause,
        } => {
            if to > from {
                tracing::warn!(sample_seq, from = from.name(), to = to.name(), %cause, "level up");
            } else {
                tracing::info!(sample_seq, from = from.name(), to = to.name(), %cause, "level down");
            }
        }
        LogEvent::StopIneffective { sample_seq, cause } => tracing::error!(
            sample_seq,
            %cause,
            "stop ineffective: the IMU still shows the rover moving after its stopping time; \
             the stop holds (latched) until the operator's reset, refused while it moves"
        ),
        LogEvent::Overrun {
            sample_seq,
            tick_ns,
            consecutive,
        } => tracing::warn!(
            sample_seq,
            tick_us = tick_ns / 1000,
            consecutive,
            "tick over budget"
        ),
        LogEvent::Stale { since_ns, level } => {
            // The level is the one commanded: the line and the command cannot disagree.
            tracing::error!(
                since_ms = since_ns / 1_000_000,
                commanded = level.name(),
                "IMU input stale: {} commanded",
                level.name()
            )
        }
        LogEvent::StaleSamples { first_seq, total } => tracing::warn!(
            first_seq,
            total,
            "IMU samples older than the stale deadline taken from the queue (the supervisor \
             stalled): dropped unjudged until a fresh one; the next judged sample is a gap"
        ),
        LogEvent::ForeignSample { seq } => tracing::error!(
            seq,
            "an IMU sample from another publisher than the driver this supervisor started with: \
             rejected, EmergencyStop; restart the supervisor to accept a new driver"
        ),
        LogEvent::Reset {
            request_id,
            stop_id,
            outcome,
        } => match outcome {
            Ok(level) => tracing::warn!(
                request_id,
                stop_id,
                level = level.name(),
                "operator reset accepted: emergency stop released"
            ),
            Err(refusal) => tracing::warn!(
                request_id,
                stop_id,
                result = refusal.result().name(),
                %refusal,
                "operator reset refused"
            ),
        },
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use tipguard_blackbox::{RecorderConfig, recover};
    use tipguard_wire::ImuSample;

    use super::*;

    fn sample_record(i: u64) -> Record {
        Record::Imu {
            sample: ImuSample::new(i, i * 10_000_000, [0.0, 0.0, 9.81], [0.0; 3]),
            received_ns: i * 10_000_000 + 1,
            foreign: false,
        }
    }

    #[test]
    fn without_a_recorder_records_are_not_queued_at_all() {
        let (logger, mut queue) = Logger::spawn_recording(1, None, None);
        for i in 0..10 {
            queue.try_record(sample_record(i));
        }
        assert_eq!(queue.records_dropped(), 0);
        logger.stop();
    }

    /// A recorder that falls behind never blocks the tick: what finds the queue full is
    /// dropped, counted, and the count is in the recording.
    #[test]
    fn records_that_find_the_queue_full_are_dropped_counted_and_the_count_recorded() {
        let dir = std::env::temp_dir().join(format!("tipguard-log-drop-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let recorder = Recorder::create(
            RecorderConfig::new(dir.clone()),
            1,
            BTreeMap::new(),
            crate::rt::clock_anchor,
        )
        .unwrap();
        let (logger, mut queue) = Logger::spawn_recording(4, Some(recorder), None);
        // Faster than any drain: 1000 records into a queue of 4.
        for i in 0..1000 {
            queue.try_record(sample_record(i));
        }
        let dropped = queue.records_dropped();
        assert!(dropped > 0, "a queue of 4 took 1000 records");
        logger.stop();
        let file = std::fs::read_dir(&dir)
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
            .path();
        let got = recover(&file).unwrap();
        assert!(got.complete, "{}", got.describe());
        assert_eq!(got.messages["/tipguard/imu"] + dropped, 1000);
        let note: serde_json::Value =
            serde_json::from_str(got.payloads["/tipguard/blackbox"].last().unwrap()).unwrap();
        assert_eq!(note["records_dropped"], dropped);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
