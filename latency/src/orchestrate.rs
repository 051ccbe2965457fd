//! Runs one benchmark configuration ([`Case`]) with real processes, pinned: the controller and
//! the publisher (and, in the loaded runs, the hog) on the "other" CPU, the supervisor's tick
//! thread alone on its own CPU; collects the supervisor's statuses on a thread of this process;
//! joins the publisher's stamps and the controller's receipts ([`Latencies`]).
//!
//! Start order: status monitor, controller, then (iceoryx2) publisher before supervisor, so
//! the supervisor's connections are set up at its init as far as iceoryx2 allows, or (UDP)
//! supervisor before publisher (the publisher needs its port). The publisher starts sending
//! only when every process is up (a `go` line on its stdin).

use std::collections::BTreeMap;
use std::io::{self, BufRead, BufReader, Write};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use thiserror::Error;
use tipguard_ipc::{Endpoint, ServiceNames, SupervisorStatus};
use tipguard_policies::ConfigError;
use tipguard_supervisor::runner::{self, InitError};

use crate::stages::StageStats;
use crate::stats::Latencies;
use crate::udp::{self, RECV_BUFFER_BYTES, Recv};
use crate::{Transport, Wake, files};

/// The benchmark policy's stale deadline (ms). The shipped 50 ms (5 periods at 100 Hz) is a
/// rover's setting; this VM stalls for 10 to 120 ms, and a stall of the publisher would trip the
/// deadline (a latched EmergencyStop, `Deadline` commands) in a latency run. 400 ms rides out
/// those stalls, and its IMU queue at 10 kHz (4001 samples, one deadline) fits the service's
/// 4096.
pub const BENCH_STALE_AFTER_MS: f64 = 400.0;
/// The benchmark policy's largest sample interval (ms). The shipped 25 ms (2.5 periods at
/// 100 Hz) makes a publisher stall a sequence gap, and a gap resets the forecaster's window:
/// the next 25 ticks skip the forecast and are cheaper than steady state. At 1 and 10 kHz the
/// shipped value is no problem (25 and 250 periods); the guard has no lower bound on intervals.
pub const BENCH_MAX_INTERVAL_MS: f64 = 1000.0;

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
    /// when the black box records.
    pub fn label(&self) -> String {
        format!(
            "{}-{}-{}hz-{}-{}s{}",
            self.transport.name(),
            self.wake.name(),
            self.rate_hz,
            if self.hog { "hog" } else { "idle" },
            self.seconds,
            if self.record { "-record" } else { "" }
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
    Monitor(String),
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
         {BENCH_MAX_INTERVAL_MS}\n# (this VM stalls for up to 120 ms; see latency/README.md).\n{}",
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

/// Reads back every black-box file in `dir`, streaming (a 10-minute run is millions of
/// messages).
fn read_recording(dir: &Path) -> Result<Recorded, RunError> {
    let io = |source| RunError::File {
        path: dir.to_owned(),
        source,
    };
    let mut out = Recorded::default();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        out.files += 1;
        out.bytes += std::fs::metadata(&path).map_err(io)?.len();
        let mut messages = tipguard_blackbox::Messages::open(&path)
            .map_err(|e| RunError::Monitor(e.to_string()))?;
        for message in messages.by_ref() {
            out.messages += 1;
            if let Some(n) = message.records_dropped() {
                out.dropped = out.dropped.max(n);
            }
        }
        out.damaged += usize::from(messages.stopped().is_some());
    }
    Ok(out)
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

/// A child process; killed and reaped on drop, whatever happened.
struct Proc {
    what: String,
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<String>,
    log: PathBuf,
}

impl Proc {
    fn spawn(what: &str, program: &Path, args: &[String], log: PathBuf) -> Result<Proc, RunError> {
        let stderr = std::fs::File::create(&log).map_err(|source| RunError::File {
            path: log.clone(),
            source,
        })?;
        let mut child = Command::new(program)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(stderr)
            .spawn()
            .map_err(|source| RunError::Spawn {
                what: what.to_owned(),
                path: program.to_owned(),
                source,
            })?;
        let stdin = child.stdin.take();
        let (tx, lines) = mpsc::channel();
        if let Some(stdout) = child.stdout.take() {
            std::thread::spawn(move || {
                for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                    if tx.send(line).is_err() {
                        return;
                    }
                }
            });
        }
        Ok(Proc {
            what: what.to_owned(),
            child,
            stdin,
            lines,
            log,
        })
    }

    fn tail(&self) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(12)..].join("\n")
    }

    fn exited(&mut self) -> RunError {
        let status = match self.child.try_wait() {
            Ok(Some(s)) => s.to_string(),
            _ => "stdout closed".to_owned(),
        };
        RunError::Exited {
            what: self.what.clone(),
            status,
            log: self.log.clone(),
            tail: self.tail(),
        }
    }

    /// The first stdout line starting with `prefix`.
    fn expect_line(&mut self, prefix: &str, within: Duration) -> Result<String, RunError> {
        let deadline = Instant::now() + within;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) if line.starts_with(prefix) => return Ok(line),
                Ok(_) => {}
                Err(RecvTimeoutError::Timeout) => {
                    return Err(RunError::Timeout {
                        what: self.what.clone(),
                        doing: "report ready",
                        waited: within,
                        log: self.log.clone(),
                    });
                }
                Err(RecvTimeoutError::Disconnected) => {
                    std::thread::sleep(Duration::from_millis(50));
                    return Err(self.exited());
                }
            }
        }
    }

    fn send_line(&mut self, line: &str) -> Result<(), RunError> {
        let sent = self
            .stdin
            .as_mut()
            .map(|stdin| writeln!(stdin, "{line}").and_then(|()| stdin.flush()));
        match sent {
            Some(Ok(())) => Ok(()),
            _ => Err(self.exited()),
        }
    }

    fn running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    fn wait_exit(&mut self, within: Duration) -> Result<ExitStatus, RunError> {
        let deadline = Instant::now() + within;
        loop {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Ok(status);
            }
            if Instant::now() >= deadline {
                return Err(RunError::Timeout {
                    what: self.what.clone(),
                    doing: "exit",
                    waited: within,
                    log: self.log.clone(),
                });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// SIGTERM, then the exit within `within` (SIGKILL after it).
    fn terminate(&mut self, within: Duration) -> Result<ExitStatus, RunError> {
        if self.running() {
            // SAFETY: kill with the pid of our own child, not yet reaped, and a valid signal.
            unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM) };
        }
        self.wait_exit(within)
    }

    /// Waits for an exit that must succeed.
    fn succeed(&mut self, status: ExitStatus) -> Result<(), RunError> {
        if status.success() {
            Ok(())
        } else {
            Err(self.exited())
        }
    }

    /// After the exit: the stdout lines not read yet.
    fn remaining_lines(&mut self) -> Vec<String> {
        let mut out = Vec::new();
        loop {
            match self.lines.recv_timeout(Duration::from_secs(2)) {
                Ok(line) => out.push(line),
                Err(_) => return out,
            }
        }
    }

    fn summary(&mut self, prefix: &str) -> Result<String, RunError> {
        self.remaining_lines()
            .into_iter()
            .rev()
            .find(|l| l.starts_with(prefix))
            .ok_or_else(|| RunError::Summary {
                what: self.what.clone(),
                detail: format!("no line starting with {prefix:?}"),
            })
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if self.running() {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

/// The status monitor: a thread of this process taking the supervisor's statuses. Dropped
/// without [`Monitor::finish`] (a run that failed), it tells its thread to stop.
struct Monitor {
    stop: Arc<AtomicBool>,
    seen: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<StageStats, String>>>,
}

impl Drop for Monitor {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
    }
}

/// How often the monitor drains the status queue: iceoryx2 keeps 64 statuses (6.4 ms at
/// 10 kHz). A stall of this process loses some (safe overflow), so the stage figures are a
/// sample of the ticks ([`StageStats::ticks_seen`]); waking more often would take more of the
/// CPU the controller shares.
const STATUS_POLL: Duration = Duration::from_millis(5);

impl Monitor {
    fn iceoryx2(prefix: &str) -> Result<Monitor, RunError> {
        let (stop, seen) = (
            Arc::new(AtomicBool::new(false)),
            Arc::new(AtomicBool::new(false)),
        );
        let (ready_tx, ready_rx) = mpsc::channel();
        let names = ServiceNames::with_prefix(prefix);
        let (t_stop, t_seen) = (Arc::clone(&stop), Arc::clone(&seen));
        // iceoryx2's ports are not Send: the subscriber lives on the monitor's thread.
        let thread = std::thread::spawn(move || {
            let attach = || -> Result<_, String> {
                let endpoint =
                    Endpoint::new("latency-monitor", names).map_err(|e| e.to_string())?;
                let statuses = endpoint
                    .subscriber::<SupervisorStatus>()
                    .map_err(|e| e.to_string())?;
                Ok((endpoint, statuses))
            };
            let (_endpoint, statuses) = match attach() {
                Ok(ports) => {
                    let _ = ready_tx.send(Ok(()));
                    ports
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e.clone()));
                    return Err(e);
                }
            };
            let mut stats = StageStats::default();
            loop {
                let stopping = t_stop.load(Ordering::Acquire);
                while let Some(status) = statuses.receive().map_err(|e| e.to_string())? {
                    stats.push(&status);
                    t_seen.store(true, Ordering::Release);
                }
                if stopping {
                    return Ok(stats);
                }
                std::thread::sleep(STATUS_POLL);
            }
        });
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Monitor {
                stop,
                seen,
                thread: Some(thread),
            }),
            Ok(Err(e)) => Err(RunError::Monitor(e)),
            Err(_) => Err(RunError::Monitor("the monitor thread died".to_owned())),
        }
    }

    fn udp(socket: UdpSocket) -> Monitor {
        let (stop, seen) = (
            Arc::new(AtomicBool::new(false)),
            Arc::new(AtomicBool::new(false)),
        );
        let (t_stop, t_seen) = (Arc::clone(&stop), Arc::clone(&seen));
        let thread = std::thread::spawn(move || {
            let mut stats = StageStats::default();
            let mut buffer = [0u8; RECV_BUFFER_BYTES];
            loop {
                let stopping = t_stop.load(Ordering::Acquire);
                loop {
                    match udp::try_recv::<SupervisorStatus>(&socket, &mut buffer) {
                        Ok(Recv::Message(status)) => {
                            stats.push(&status);
                            t_seen.store(true, Ordering::Release);
                        }
                        Ok(Recv::Malformed { len }) => {
                            return Err(format!("a status datagram of {len} bytes"));
                        }
                        Ok(Recv::Empty) => break,
                        Err(e) => return Err(e.to_string()),
                    }
                }
                if stopping {
                    return Ok(stats);
                }
                std::thread::sleep(STATUS_POLL);
            }
        });
        Monitor {
            stop,
            seen,
            thread: Some(thread),
        }
    }

    /// Waits for the first status; fails early if `supervisor` exits.
    fn wait_seen(&self, supervisor: &mut Proc, within: Duration) -> Result<(), RunError> {
        let deadline = Instant::now() + within;
        while !self.seen.load(Ordering::Acquire) {
            if !supervisor.running() {
                return Err(supervisor.exited());
            }
            if Instant::now() >= deadline {
                return Err(RunError::Timeout {
                    what: supervisor.what.clone(),
                    doing: "publish a status",
                    waited: within,
                    log: supervisor.log.clone(),
                });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(())
    }

    fn finish(mut self) -> Result<StageStats, RunError> {
        self.stop.store(true, Ordering::Release);
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(result)) => result.map_err(RunError::Monitor),
            _ => Err(RunError::Monitor("the monitor thread panicked".to_owned())),
        }
    }
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".to_owned())
}

/// How long a process may take to start (load a model, create its ports) on a loaded machine.
const START_TIMEOUT: Duration = Duration::from_secs(30);
/// How long a process may take to stop.
const STOP_TIMEOUT: Duration = Duration::from_secs(15);

/// Runs `case` (the `index`-th of the benchmark: names its services and files).
///
/// # Errors
/// [`RunError`] naming the process that failed and its log.
pub fn run_case(setup: &Setup, case: &Case, index: usize) -> Result<CaseResult, RunError> {
    let dir = setup.out.join(format!("{index:02}-{}", case.label()));
    std::fs::create_dir_all(&dir).map_err(|source| RunError::File {
        path: dir.clone(),
        source,
    })?;
    let bin = |name: &str| setup.bin_dir.join(name);
    let stamps = dir.join("stamps.u64");
    let receipts = dir.join("receipts.u64");
    let samples = case.samples();
    let other = setup.other_cpu.to_string();
    let event_fifo = setup.fifo.filter(|_| case.wake == Wake::Event);
    let fifo_args = |fifo: Option<i32>| -> Vec<String> {
        fifo.map(|p| vec!["--fifo".to_owned(), p.to_string()])
            .unwrap_or_default()
    };
    let prefix = format!("tipguard-latency-{}-{index}", std::process::id());

    let mut controller_args = vec![
        "--transport".to_owned(),
        case.transport.name().to_owned(),
        "--wake".to_owned(),
        case.wake.name().to_owned(),
        "--samples".to_owned(),
        samples.to_string(),
        "--receipts".to_owned(),
        receipts.display().to_string(),
        "--cpu".to_owned(),
        other.clone(),
    ];
    controller_args.extend(fifo_args(event_fifo));
    let mut publisher_args = vec![
        "--transport".to_owned(),
        case.transport.name().to_owned(),
        "--rate".to_owned(),
        case.rate_hz.to_string(),
        "--samples".to_owned(),
        samples.to_string(),
        "--stamps".to_owned(),
        stamps.display().to_string(),
        "--cpu".to_owned(),
        other.clone(),
    ];
    publisher_args.extend(fifo_args(setup.fifo));
    let mut supervisor_args = vec![
        "--model".to_owned(),
        setup.model.display().to_string(),
        "--policy".to_owned(),
        setup.policy.display().to_string(),
        "--cpu".to_owned(),
        setup.supervisor_cpu.to_string(),
        "--mlockall".to_owned(),
    ];
    supervisor_args.extend(fifo_args(event_fifo));

    let (monitor, mut controller, mut supervisor, mut publisher, supervisor_what) =
        match case.transport {
            Transport::Iceoryx2 => {
                let monitor = Monitor::iceoryx2(&prefix)?;
                controller_args.extend(["--prefix".to_owned(), prefix.clone()]);
                let mut controller = Proc::spawn(
                    "latency-controller",
                    &bin("latency-controller"),
                    &controller_args,
                    dir.join("controller.err"),
                )?;
                controller.expect_line("ready", START_TIMEOUT)?;
                publisher_args.extend(["--prefix".to_owned(), prefix.clone()]);
                let mut publisher = Proc::spawn(
                    "latency-publisher",
                    &bin("latency-publisher"),
                    &publisher_args,
                    dir.join("publisher.err"),
                )?;
                publisher.expect_line("ready", START_TIMEOUT)?;
                supervisor_args.extend([
                    "--prefix".to_owned(),
                    prefix.clone(),
                    "--imu-rate-hz".to_owned(),
                    case.rate_hz.to_string(),
                    "--wake".to_owned(),
                    match case.wake {
                        Wake::Event => "waitset",
                        Wake::BusyPoll => "busy-poll",
                    }
                    .to_owned(),
                ]);
                if case.record {
                    supervisor_args.extend([
                        "--record".to_owned(),
                        dir.join("blackbox").display().to_string(),
                    ]);
                }
                let supervisor = Proc::spawn(
                    "tipguard-supervisor",
                    &bin("tipguard-supervisor"),
                    &supervisor_args,
                    dir.join("supervisor.err"),
                )?;
                (
                    monitor,
                    controller,
                    supervisor,
                    publisher,
                    "tipguard-supervisor:",
                )
            }
            Transport::Udp => {
                let socket = udp::bind_loopback(0)
                    .map_err(|e| RunError::Monitor(format!("UDP bind: {e}")))?;
                let status_port =
                    udp::port_of(&socket).map_err(|e| RunError::Monitor(e.to_string()))?;
                let monitor = Monitor::udp(socket);
                let mut controller = Proc::spawn(
                    "latency-controller",
                    &bin("latency-controller"),
                    &controller_args,
                    dir.join("controller.err"),
                )?;
                let line = controller.expect_line("ready port=", START_TIMEOUT)?;
                let command_port = line.trim_start_matches("ready port=").to_owned();
                supervisor_args.extend([
                    "--command-port".to_owned(),
                    command_port,
                    "--status-port".to_owned(),
                    status_port.to_string(),
                    "--wake".to_owned(),
                    case.wake.name().to_owned(),
                ]);
                let mut supervisor = Proc::spawn(
                    "latency-udp-supervisor",
                    &bin("latency-udp-supervisor"),
                    &supervisor_args,
                    dir.join("supervisor.err"),
                )?;
                let line = supervisor.expect_line("ready port=", START_TIMEOUT)?;
                publisher_args.extend([
                    "--port".to_owned(),
                    line.trim_start_matches("ready port=").to_owned(),
                ]);
                let mut publisher = Proc::spawn(
                    "latency-publisher",
                    &bin("latency-publisher"),
                    &publisher_args,
                    dir.join("publisher.err"),
                )?;
                publisher.expect_line("ready", START_TIMEOUT)?;
                (
                    monitor,
                    controller,
                    supervisor,
                    publisher,
                    "latency-udp-supervisor:",
                )
            }
        };
    monitor.wait_seen(&mut supervisor, START_TIMEOUT)?;

    let mut hog = if case.hog {
        let seconds = case.seconds + 30.0;
        let hog = Proc::spawn(
            "latency-hog",
            &bin("latency-hog"),
            &[
                "--seconds".to_owned(),
                format!("{seconds}"),
                "--cpu".to_owned(),
                other.clone(),
            ],
            dir.join("hog.err"),
        )?;
        // Let it take its share of the CPU before the first sample.
        std::thread::sleep(Duration::from_millis(200));
        Some(hog)
    } else {
        None
    };

    let load_before = load_average();
    publisher.send_line("go")?;
    let run_timeout = Duration::from_secs_f64(case.seconds * 2.0 + 30.0);
    let status = publisher.wait_exit(run_timeout)?;
    publisher.succeed(status)?;
    let publisher_line = publisher.summary("publisher:")?;
    std::thread::sleep(setup.drain);

    let status = supervisor.terminate(STOP_TIMEOUT)?;
    supervisor.succeed(status)?;
    let supervisor_line = supervisor.summary(supervisor_what)?;
    let stages = monitor.finish()?;
    let status = controller.terminate(STOP_TIMEOUT)?;
    controller.succeed(status)?;
    let controller_line = controller.summary("controller:")?;
    if let Some(hog) = hog.as_mut() {
        let _ = hog.terminate(STOP_TIMEOUT);
    }
    if case.transport == Transport::Iceoryx2 {
        tipguard_ipc::cleanup_dead_nodes();
    }

    let read = |path: &Path| {
        files::read_u64s(path).map_err(|source| RunError::File {
            path: path.to_owned(),
            source,
        })
    };
    let latencies = Latencies::from_stamps(&read(&stamps)?, &read(&receipts)?, case.period_ns());
    let recorded = case
        .record
        .then(|| read_recording(&dir.join("blackbox")))
        .transpose()?;
    Ok(CaseResult {
        case: *case,
        latencies,
        stages,
        publisher: key_values(&publisher_line),
        controller: key_values(&controller_line),
        supervisor: supervisor_line,
        load_before,
        recorded,
    })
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
        };
        assert_eq!(case.samples(), 25_000);
        assert_eq!(case.period_ns(), 100_000);
        assert_eq!(case.label(), "udp-event-10000hz-hog-2.5s");
    }

    #[test]
    fn the_bench_policy_is_the_shipped_one_with_the_vm_deadlines() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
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
