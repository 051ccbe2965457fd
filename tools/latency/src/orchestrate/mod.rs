//! Runs one benchmark configuration ([`Case`]) with real processes, pinned: the controller and
//! the publisher (and, in the loaded runs, the hog) on the "other" CPU, the supervisor's tick
//! thread alone on its own CPU; collects the supervisor's statuses on a thread of this process;
//! joins the publisher's stamps and the controller's receipts ([`Latencies`]).
//!
//! Start order: status monitor, controller, then (iceoryx2) publisher before supervisor, so
//! the supervisor's connections are set up at its init as far as iceoryx2 allows, or (UDP)
//! supervisor before publisher (the publisher needs its port). The publisher starts sending
//! only when every process is up (a `go` line on its stdin).
//!
//! By concern: `process` (a child's lifecycle: start, its lines, stop, reap), `status`
//! (the supervisor's statuses taken on a thread of this process), `case` (one configuration
//! run end to end), `view` (the live view and its viewers beside a run). This file holds what they share: the configuration, the setup, the results
//! and the errors.

mod case;
mod process;
mod status;
mod view;

use std::collections::BTreeMap;
use std::io;
use std::path::{Path, PathBuf};
use std::time::Duration;

use thiserror::Error;
use tipguard_policies::ConfigError;
use tipguard_supervisor::runner::{self, InitError};

use crate::stages::StageStats;
use crate::stats::Latencies;
use crate::{Transport, Wake};

pub use case::run_case;
pub use view::VIEWERS;

/// The benchmark policy's stale deadline (ms). The shipped 50 ms (5 periods at 100 Hz) is a
/// rover's setting; this VM stalls for 10 to 120 ms, and a stall of the publisher would trip the
/// deadline (a latched EmergencyStop, `Deadline` commands) in a latency run. 400 ms rides out
/// those stalls, and its IMU queue at 10 kHz (4001 samples, one deadline) fits the service's
/// 4096.
pub const BENCH_STALE_AFTER_MS: f64 = 400.0;
/// The benchmark policy's largest sample interval (ms). The shipped 25 ms (2.5 periods at
/// 100 Hz) makes a publisher stall a sequence gap, and a gap resets the forecaster's window:
/// the next 25 ticks skip the forecast and are cheaper than steady state. At 1 and 10 kHz the
/// shipped value is no problem (25 and 250 periods). It is the stale deadline itself: the
/// most the supervisor accepts (a longer gap is stale input anyway).
pub const BENCH_MAX_INTERVAL_MS: f64 = BENCH_STALE_AFTER_MS;

/// One configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Case {
    /// The transport.
    pub transport: Transport,
    /// How the supervisor and the controller wait.
    pub wake: Wake,
    /// Samples per second.
    pub rate_hz: u32,
    /// A CPU hog on the other CPU (with the publisher and the controller).
    pub hog: bool,
    /// The supervisor records its black box (`--record`; iceoryx2 only: the UDP baseline has
    /// no recorder).
    pub record: bool,
    /// The live view runs beside the supervisor (`tipguard monitor --imu` with [`VIEWERS`]
    /// viewers; iceoryx2 only).
    pub view: bool,
    /// The black channel (issue 34): the supervisor signs with `--keys` and the probe
    /// verifies every command before it stamps its receipt (iceoryx2 only).
    pub keys: bool,
    /// Length of the run (s).
    pub seconds: f64,
}

impl Case {
    /// Samples published: rate times length.
    pub fn samples(&self) -> usize {
        (f64::from(self.rate_hz) * self.seconds).round() as usize
    }

    /// The sample period (ns).
    pub fn period_ns(&self) -> u64 {
        1_000_000_000 / u64::from(self.rate_hz.max(1))
    }

    /// A short name for files and logs: `iceoryx2-busy-poll-10000hz-hog-10s`, with `-record`
    /// when the black box records, `-view` when the live view runs and `-keys` when the
    /// messages are signed.
    pub fn label(&self) -> String {
        format!(
            "{}-{}-{}hz-{}-{}s{}{}{}",
            self.transport.name(),
            self.wake.name(),
            self.rate_hz,
            if self.hog { "hog" } else { "idle" },
            self.seconds,
            if self.record { "-record" } else { "" },
            if self.view { "-view" } else { "" },
            if self.keys { "-keys" } else { "" }
        )
    }
}

/// Where things are and how processes are placed; the same for every case.
#[derive(Debug, Clone)]
pub struct Setup {
    /// Directory of the binaries (`tipguard-supervisor` and this package's).
    pub bin_dir: PathBuf,
    /// The model file.
    pub model: PathBuf,
    /// The benchmark policy file ([`write_bench_policy`]).
    pub policy: PathBuf,
    /// Directory for raw results and logs.
    pub out: PathBuf,
    /// CPU of the supervisor's tick thread.
    pub supervisor_cpu: usize,
    /// CPU of the publisher, the controller, the hog and this process.
    pub other_cpu: usize,
    /// SCHED_FIFO priority for the processes that sleep between messages (the publisher; the
    /// supervisor and the controller in event mode), `None` for SCHED_OTHER throughout. Never
    /// for a busy-polling process: RT throttling (95 % of each second) would stall it.
    pub fifo: Option<i32>,
    /// Wait after the last sample before stopping the processes.
    pub drain: Duration,
}

/// A benchmark run failed; the message names the process and where its log is.
#[derive(Debug, Error)]
pub enum RunError {
    /// A binary could not be started.
    #[error("cannot start {what} ({}): {source}", path.display())]
    Spawn {
        /// Which process.
        what: String,
        /// The binary.
        path: PathBuf,
        /// The OS error.
        source: io::Error,
    },
    /// A process did not report ready, or did not exit, in time.
    #[error("{what} did not {doing} within {waited:?} (log: {})", log.display())]
    Timeout {
        /// Which process.
        what: String,
        /// What it should have done.
        doing: &'static str,
        /// How long was waited.
        waited: Duration,
        /// Its stderr.
        log: PathBuf,
    },
    /// A process exited when it should not have, or failed.
    #[error("{what} exited ({status}); its log {}:\n{tail}", log.display())]
    Exited {
        /// Which process.
        what: String,
        /// Its exit status.
        status: String,
        /// Its stderr.
        log: PathBuf,
        /// The end of its stderr.
        tail: String,
    },
    /// A process's summary line is missing or malformed.
    #[error("{what} printed no usable summary ({detail})")]
    Summary {
        /// Which process.
        what: String,
        /// What is wrong.
        detail: String,
    },
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: io::Error,
    },
    /// The status monitor could not attach (iceoryx2 or UDP).
    #[error("status monitor: {0}")]
    Status(String),
    /// The live view or a viewer failed.
    #[error("live view: {0}")]
    LiveView(String),
    /// A recording case's black box could not be read back.
    #[error("black box: {0}")]
    Recording(String),
    /// The policy file could not be read.
    #[error(transparent)]
    Policy(#[from] InitError),
    /// The benchmark's policy overrides are invalid.
    #[error("benchmark policy: {0}")]
    BenchPolicy(#[from] ConfigError),
}

/// Writes the benchmark's policy to `dest`: `source` (the shipped policy) with the sample
/// guard's stale deadline and largest interval set to [`BENCH_STALE_AFTER_MS`] and
/// [`BENCH_MAX_INTERVAL_MS`], everything else unchanged.
///
/// # Errors
/// [`RunError::Policy`] for an unreadable or invalid `source`, [`RunError::File`].
pub fn write_bench_policy(source: &Path, dest: &Path) -> Result<(), RunError> {
    let mut config = runner::load_policy(Some(source))?;
    config.sample_guard.stale_after_ms = BENCH_STALE_AFTER_MS;
    config.sample_guard.max_interval_ms = BENCH_MAX_INTERVAL_MS;
    config.validate()?;
    let text = format!(
        "# The latency benchmark's policy, written by tipguard-latency: {} with\n\
         # sample_guard.stale_after_ms = {BENCH_STALE_AFTER_MS} and max_interval_ms = \
         {BENCH_MAX_INTERVAL_MS}\n# (this VM stalls for up to 120 ms; see tools/latency/README.md).\n{}",
        source.display(),
        config.to_toml_string()
    );
    std::fs::write(dest, text).map_err(|source| RunError::File {
        path: dest.to_owned(),
        source,
    })
}

/// Everything one case measured.
#[derive(Debug, Clone)]
pub struct CaseResult {
    /// The configuration.
    pub case: Case,
    /// End-to-end latencies and losses.
    pub latencies: Latencies,
    /// The supervisor's statuses: stage times and counters.
    pub stages: StageStats,
    /// The publisher's summary (`published`, `skipped_slots`, `max_late_ns`, `errors`, `seconds`).
    pub publisher: BTreeMap<String, String>,
    /// The controller's summary (`commands`, `samples`, `command_gaps`, ...).
    pub controller: BTreeMap<String, String>,
    /// The supervisor's last line (its summary).
    pub supervisor: String,
    /// `/proc/loadavg` before the run.
    pub load_before: String,
    /// What the black box holds, for a recording case.
    pub recorded: Option<Recorded>,
    /// What the live view served, for a live-view case.
    pub viewed: Option<Viewed>,
}

/// What a live-view case's monitor forwarded and its viewers received.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Viewed {
    /// Viewers that stayed subscribed to the end.
    pub viewers: usize,
    /// Messages received by the viewer that received the fewest.
    pub least_received: u64,
    /// Statuses the monitor forwarded.
    pub statuses: u64,
    /// Commands the monitor forwarded.
    pub commands: u64,
    /// IMU samples the monitor forwarded.
    pub imu: u64,
}

/// What a recording case's black box holds, read back after the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Recorded {
    /// Files written.
    pub files: usize,
    /// Bytes on disk.
    pub bytes: u64,
    /// Messages read back (IMU, commands, statuses).
    pub messages: u64,
    /// Records the recorder dropped because its queue was full (its own count).
    pub dropped: u64,
    /// Files whose reading stopped early (none after a clean stop).
    pub damaged: usize,
}

impl CaseResult {
    /// A number from the publisher's summary.
    pub fn publisher_u64(&self, key: &str) -> Option<u64> {
        self.publisher.get(key)?.parse().ok()
    }

    /// A number from the controller's summary.
    pub fn controller_u64(&self, key: &str) -> Option<u64> {
        self.controller.get(key)?.parse().ok()
    }
}

/// `key=value` pairs of a summary line.
pub fn key_values(line: &str) -> BTreeMap<String, String> {
    line.split_whitespace()
        .filter_map(|w| w.split_once('='))
        .map(|(k, v)| (k.to_owned(), v.to_owned()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summaries_read_as_key_values() {
        let kv = key_values("publisher: published=1000 skipped_slots=2 seconds=10.0");
        assert_eq!(kv["published"], "1000");
        assert_eq!(kv["skipped_slots"], "2");
        assert_eq!(kv.len(), 3);
    }

    #[test]
    fn a_case_counts_its_samples_and_period() {
        let case = Case {
            transport: Transport::Udp,
            wake: Wake::Event,
            rate_hz: 10_000,
            hog: true,
            seconds: 2.5,
            record: false,
            view: false,
            keys: false,
        };
        assert_eq!(case.samples(), 25_000);
        assert_eq!(case.period_ns(), 100_000);
        assert_eq!(case.label(), "udp-event-10000hz-hog-2.5s");
    }

    #[test]
    fn the_bench_policy_is_the_shipped_one_with_the_vm_deadlines() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let dest =
            std::env::temp_dir().join(format!("tipguard-bench-policy-{}.toml", std::process::id()));
        write_bench_policy(&root.join("models/policy_sim.toml"), &dest).unwrap();
        let bench = runner::load_policy(Some(&dest)).unwrap();
        let shipped = runner::load_policy(Some(&root.join("models/policy_sim.toml"))).unwrap();
        assert_eq!(bench.sample_guard.stale_after_ms, BENCH_STALE_AFTER_MS);
        assert_eq!(bench.sample_guard.max_interval_ms, BENCH_MAX_INTERVAL_MS);
        assert_eq!(bench.detector, shipped.detector);
        assert_eq!(bench.tilt, shipped.tilt);
        let _ = std::fs::remove_file(&dest);
        assert!(matches!(
            write_bench_policy(Path::new("/nonexistent.toml"), &dest),
            Err(RunError::Policy(_))
        ));
    }
}
