//! The supervisor process's loop: init allocates, the loop receives, ticks and publishes.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use thiserror::Error;
use tipguard_ipc::{
    CommandKind, Endpoint, ImuSample, NodeError, PublishError, Publisher, PublisherError,
    ResetRequest, ResetResult, STAGES, SafetyCommand, ServiceNames, Subscriber, SubscriberError,
    SupervisorStatus, Waiter, WaiterError, Wake, WakeMode, new_waitset,
};
use tipguard_lstm_kernel::{LoadModelError, ModelFile};
use tipguard_policies::{Cause, ConfigError, Decision, Level, PolicyConfig};

use crate::alloc;
use crate::log::{LogEvent, LogQueue, Logger};
use crate::reset::{DEFAULT_RESET_MAX_AGE_NS, ResetGate, new_run_id};
use crate::rt;
use crate::tick::{Silence, Stage, StageClock, Tick, TickBuildError};

/// Default per-tick compute budget (ns): 1 ms, a tenth of the 100 Hz period.
pub const DEFAULT_BUDGET_NS: u64 = 1_000_000;
/// Default heartbeat interval (ns): without samples a command still goes out this often.
pub const DEFAULT_HEARTBEAT_NS: u64 = 10_000_000;
/// Reset requests handled per wake-up at most: the work between two ticks stays bounded
/// however many requests are queued (the rest wait for the next wake-up).
pub const RESETS_PER_WAKE: usize = 4;

/// Everything the process is started with.
#[derive(Debug, Clone)]
pub struct Options {
    /// The model file (JSON, `tipguard-lstm-autoencoder`).
    pub model: PathBuf,
    /// The policy file (TOML); `None` runs the documented defaults.
    pub policy: Option<PathBuf>,
    /// Service names.
    pub services: ServiceNames,
    /// Per-tick compute budget (ns), receive to publish.
    pub budget_ns: u64,
    /// Heartbeat interval without samples (ns).
    pub heartbeat_ns: u64,
    /// How the loop sleeps.
    pub wake: WakeMode,
    /// Pin the tick thread to this CPU.
    pub cpu: Option<usize>,
    /// Run the tick thread under SCHED_FIFO at this priority.
    pub fifo_priority: Option<i32>,
    /// mlockall the process.
    pub lock_memory: bool,
    /// Stop after this many sample ticks (tests, benchmarks).
    pub max_ticks: Option<u64>,
    /// Oldest reset request admitted (ns, by the host's monotonic clock).
    pub reset_max_age_ns: u64,
}

impl Options {
    /// The defaults for a model file.
    pub fn new(model: PathBuf) -> Options {
        Options {
            model,
            policy: None,
            services: ServiceNames::default(),
            budget_ns: DEFAULT_BUDGET_NS,
            heartbeat_ns: DEFAULT_HEARTBEAT_NS,
            wake: WakeMode::default(),
            cpu: None,
            fifo_priority: None,
            lock_memory: false,
            max_ticks: None,
            reset_max_age_ns: DEFAULT_RESET_MAX_AGE_NS,
        }
    }
}

/// The supervisor refused to start: it never runs half-configured.
#[derive(Debug, Error)]
pub enum InitError {
    /// The model file is missing or corrupt.
    #[error(transparent)]
    Model(#[from] LoadModelError),
    /// The policy file could not be read.
    #[error("cannot read policy file {path}: {source}")]
    PolicyRead {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// The policy file is not a valid policy.
    #[error("policy file {path}: {source}")]
    Policy {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        source: ConfigError,
    },
    /// Model and policy do not make a tick (mismatched model).
    #[error("model {path}: {source}")]
    Tick {
        /// The model file.
        path: PathBuf,
        /// What is wrong.
        source: TickBuildError,
    },
    /// The budget does not fit the status's 32-bit nanosecond fields, or is zero.
    #[error("budget {budget_ns} ns out of range (1 ns to 4.29 s)")]
    Budget {
        /// The budget asked for.
        budget_ns: u64,
    },
    /// The iceoryx2 node could not be created.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// A publisher could not be created; `AlreadyPublished` on the command service means
    /// another supervisor runs.
    #[error(transparent)]
    Publisher(#[from] PublisherError),
    /// The IMU or the reset subscriber could not be created.
    #[error(transparent)]
    Subscriber(#[from] SubscriberError),
    /// The wake-up could not be set up.
    #[error(transparent)]
    Waiter(#[from] WaiterError),
}

/// Reads and validates a policy file; `None` gives the documented defaults. Every command that
/// takes `--policy` loads it here, so they report a bad file alike.
///
/// # Errors
/// [`InitError::PolicyRead`] or [`InitError::Policy`], naming the file.
pub fn load_policy(path: Option<&std::path::Path>) -> Result<PolicyConfig, InitError> {
    let Some(path) = path else {
        return Ok(PolicyConfig::default());
    };
    let text = std::fs::read_to_string(path).map_err(|source| InitError::PolicyRead {
        path: path.to_owned(),
        source,
    })?;
    PolicyConfig::from_toml_str(&text).map_err(|source| InitError::Policy {
        path: path.to_owned(),
        source,
    })
}

/// Loads and checks the model and the policy and builds the tick.
///
/// # Errors
/// [`InitError`] naming the file and what is wrong with it.
pub fn load_tick(options: &Options) -> Result<Tick, InitError> {
    let model = ModelFile::load(&options.model)?;
    let config = load_policy(options.policy.as_deref())?;
    if model.thresholds.is_some() {
        tracing::info!("using the model file's calibrated thresholds (they replace the policy's)");
    }
    Tick::new(&model, &config).map_err(|source| InitError::Tick {
        path: options.model.clone(),
        source,
    })
}

/// What a run did, printed when it ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Summary {
    /// Sample ticks.
    pub ticks: u64,
    /// Commands published.
    pub commands: u64,
    /// Heap allocations on the tick thread during the loop.
    pub heap_allocs: u64,
    /// Tick-thread allocations served by the fixed pool during the loop.
    pub pool_allocs: u64,
    /// Ticks over budget.
    pub overruns: u64,
    /// Largest tick compute time (ns).
    pub tick_max_ns: u64,
    /// Log events dropped (queue full).
    pub log_dropped: u64,
    /// The level of the last command before the shutdown command.
    pub last_level: Level,
}

/// Stage laps read from the monotonic clock.
struct Laps {
    last: Instant,
    ns: [u32; STAGES],
}

impl Laps {
    fn start(now: Instant) -> Laps {
        Laps {
            last: now,
            ns: [0; STAGES],
        }
    }
}

impl StageClock for Laps {
    /// # Real-time
    /// Does not allocate, lock or block (a vDSO clock read).
    #[inline]
    fn mark(&mut self, stage: Stage) {
        let now = Instant::now();
        self.ns[stage as usize] = saturate_ns(now - self.last);
        self.last = now;
    }
}

fn saturate_ns(d: Duration) -> u32 {
    u32::try_from(d.as_nanos()).unwrap_or(u32::MAX)
}

/// Everything the loop owns besides the ports.
struct Loop<'a> {
    tick: Tick,
    commands: &'a Publisher<SafetyCommand>,
    statuses: &'a Publisher<SupervisorStatus>,
    log: LogQueue,
    gate: ResetGate,
    epoch: Instant,
    budget_ns: u64,
    status: SupervisorStatus,
    command_seq: u64,
    last_level: Option<Level>,
    last_sample_seq: u64,
    last_sample_at: Option<Instant>,
    consecutive_overruns: u32,
    stale_logged: bool,
    heap_base: u64,
    pool_base: u64,
}

impl Loop<'_> {
    fn clock_ns(&self, at: Instant) -> u64 {
        u64::try_from((at - self.epoch).as_nanos()).unwrap_or(u64::MAX)
    }

    /// One sample: tick, publish command and status, account the budget.
    ///
    /// # Real-time
    /// Does not allocate (counted), lock or block; publishes two samples.
    fn on_sample(&mut self, sample: &ImuSample, start: Instant, received: Instant) {
        let mut laps = Laps::start(start);
        laps.ns[Stage::Receive as usize] = saturate_ns(received - start);
        laps.last = received;
        if self.last_sample_at.is_none() {
            self.log.try_send(LogEvent::FirstSample { seq: sample.seq });
        }
        let out = self
            .tick
            .on_sample(&sample.reading(), self.consecutive_overruns, &mut laps);
        self.last_sample_seq = sample.seq;
        self.last_sample_at = Some(received);
        self.stale_logged = false;
        self.publish_decision(CommandKind::Sample, &out.decision);
        laps.mark(Stage::Publish);

        let tick_ns = (laps.last - start).as_nanos() as u64;
        if tick_ns > self.budget_ns {
            self.consecutive_overruns = self.consecutive_overruns.saturating_add(1);
            self.status.overruns_total += 1;
            self.log.try_send(LogEvent::Overrun {
                sample_seq: sample.seq,
                tick_ns,
                consecutive: self.consecutive_overruns,
            });
        } else {
            self.consecutive_overruns = 0;
        }

        let s = &mut self.status;
        s.ticks += 1;
        if !out.verdict.accepted {
            s.samples_rejected += 1;
        }
        if let Some(r) = &out.residual {
            s.residual_seq = r.completed_seq;
            s.mse = r.mse;
            s.mae = r.mae;
        }
        if let Some(t) = &out.tilt {
            s.roll_rad = t.roll_rad;
            s.pitch_rad = t.pitch_rad;
            s.tilt_margin_rad = t.margin_rad;
        }
        s.tick_ns = u32::try_from(tick_ns).unwrap_or(u32::MAX);
        s.tick_max_ns = s.tick_max_ns.max(s.tick_ns);
        s.stage_ns = laps.ns;
        for (max, ns) in s.stage_max_ns.iter_mut().zip(laps.ns) {
            *max = (*max).max(ns);
        }
        s.faults = out.verdict.faults.bits();
        s.samples_until_judged = out.decision.samples_until_judged;
        self.publish_status(&out.decision, received);
    }

    /// No sample on this wake-up: heartbeat, stale check or awaiting input.
    ///
    /// # Real-time
    /// Does not allocate (counted), lock or block.
    fn on_silence(&mut self, now: Instant) {
        let since_ns = self.since_last_sample_ns(now);
        match self.tick.on_silence(since_ns) {
            Silence::AwaitingInput => {
                let command = SafetyCommand::stop(
                    self.command_seq,
                    self.clock_ns(Instant::now()),
                    0,
                    CommandKind::AwaitingInput,
                    Cause::STALE_INPUT,
                );
                self.publish_command(&command);
                self.status.level = Level::EmergencyStop.as_u8();
                self.status.active = Cause::STALE_INPUT.bits();
                self.publish_status_raw(now);
            }
            Silence::Repeat(decision) => {
                self.publish_decision(CommandKind::Heartbeat, &decision);
                self.publish_status(&decision, now);
            }
            Silence::Deadline(decision) => {
                if !self.stale_logged {
                    self.stale_logged = true;
                    self.log.try_send(LogEvent::Stale { since_ns });
                }
                self.publish_decision(CommandKind::Deadline, &decision);
                self.publish_status(&decision, now);
            }
        }
    }

    /// Since the last sample was received, by the monotonic clock (0 before the first).
    fn since_last_sample_ns(&self, now: Instant) -> u64 {
        self.last_sample_at.map_or(0, |at| {
            u64::try_from(now.saturating_duration_since(at).as_nanos()).unwrap_or(u64::MAX)
        })
    }

    /// One operator reset request: the gate's checks, then the tick's reset of the stop it
    /// names. Accepted: the release is commanded at once ([`CommandKind::Reset`]). Either way
    /// a status with the answer goes out at once, and a log event.
    ///
    /// # Real-time
    /// Does not allocate (beyond iceoryx2's per-loan box, pool-served), lock or block.
    fn on_reset(&mut self, request: &ResetRequest, now: Instant) {
        let since_ns = self.since_last_sample_ns(now);
        let outcome = self
            .gate
            .admit(request, rt::monotonic_ns())
            .and_then(|()| self.tick.reset(request.stop_id, since_ns));
        self.log.try_send(LogEvent::Reset {
            request_id: request.request_id,
            stop_id: request.stop_id,
            outcome: outcome.map(|d| d.level),
        });
        self.status.reset_request_id = request.request_id;
        match outcome {
            Ok(decision) => {
                self.status.reset_result = ResetResult::Accepted as u8;
                self.status.reset_cause = 0;
                self.status.resets_accepted = self.status.resets_accepted.saturating_add(1);
                self.publish_decision(CommandKind::Reset, &decision);
                self.publish_status(&decision, now);
            }
            Err(refusal) => {
                self.status.reset_result = refusal.result() as u8;
                self.status.reset_cause = refusal.cause().bits();
                match self.tick.last_decision() {
                    Some(decision) => self.publish_status(&decision, now),
                    None => self.publish_status_raw(now),
                }
            }
        }
    }

    /// # Real-time
    /// Does not allocate (beyond iceoryx2's per-loan box, pool-served), lock or block.
    fn publish_decision(&mut self, kind: CommandKind, decision: &Decision) {
        if self.last_level != Some(decision.level) {
            self.log.try_send(LogEvent::Level {
                sample_seq: self.last_sample_seq,
                from: self.last_level.unwrap_or(Level::EmergencyStop),
                to: decision.level,
                cause: decision.cause,
            });
            self.last_level = Some(decision.level);
        }
        let command = SafetyCommand::from_decision(
            self.command_seq,
            self.clock_ns(Instant::now()),
            self.last_sample_seq,
            kind,
            decision,
        );
        self.publish_command(&command);
    }

    /// # Real-time
    /// Does not allocate (beyond iceoryx2's per-loan box, pool-served), lock or block.
    fn publish_command(&mut self, command: &SafetyCommand) {
        if let Err(error) = self.commands.publish(command) {
            self.log.try_send(LogEvent::PublishFailed {
                what: "command",
                error,
            });
        }
        self.command_seq += 1;
    }

    /// # Real-time
    /// Does not allocate (beyond iceoryx2's per-loan box, pool-served), lock or block.
    fn publish_status(&mut self, decision: &Decision, now: Instant) {
        self.status.level = decision.level.as_u8();
        self.status.active = decision.active.bits();
        self.publish_status_raw(now);
    }

    /// # Real-time
    /// Does not allocate (beyond iceoryx2's per-loan box, pool-served), lock or block.
    fn publish_status_raw(&mut self, now: Instant) {
        self.status.stamp_ns = self.clock_ns(now);
        self.status.sample_seq = self.last_sample_seq;
        self.status.stop_id = self.tick.stop_id();
        self.status.consecutive_overruns = self.consecutive_overruns;
        self.status.heap_allocs = alloc::heap_allocations() - self.heap_base;
        self.status.pool_allocs = alloc::pool_allocations() - self.pool_base;
        if let Err(error) = self.statuses.publish(&self.status) {
            self.log.try_send(LogEvent::PublishFailed {
                what: "status",
                error,
            });
        }
        self.status.seq += 1;
    }
}

/// Runs the supervisor on the calling thread until `shutdown` is set (by a signal handler) or
/// `max_ticks` sample ticks have run; publishes a final EmergencyStop command with
/// [`CommandKind::Shutdown`].
///
/// # Errors
/// [`InitError`] when it cannot start; after start it does not fail (a failed publish or
/// receive is logged and the loop goes on: silence makes the controllers stop).
pub fn run(options: &Options, shutdown: &AtomicBool) -> Result<Summary, InitError> {
    if options.budget_ns == 0 || options.budget_ns > u64::from(u32::MAX) {
        return Err(InitError::Budget {
            budget_ns: options.budget_ns,
        });
    }
    let mut tick = load_tick(options)?;

    let cleaned = tipguard_ipc::cleanup_dead_nodes();
    if cleaned > 0 {
        tracing::info!(cleaned, "removed the resources of dead iceoryx2 nodes");
    }
    let endpoint = Endpoint::new("tipguard-supervisor", options.services.clone())?;
    let commands = endpoint.publisher::<SafetyCommand>()?;
    let statuses = endpoint.publisher::<SupervisorStatus>()?;
    let imu = endpoint.subscriber::<ImuSample>()?;
    let resets = endpoint.subscriber::<ResetRequest>()?;
    let waitset = new_waitset()?;
    let waiter = Waiter::new(options.wake, &imu, &waitset)?;

    // Before the RT options: the logger thread must not inherit the tick thread's CPU and
    // SCHED_FIFO (threads inherit both from their creator).
    let (logger, log) = Logger::spawn();
    if let Some(cpu) = options.cpu {
        match rt::pin_to_cpu(cpu) {
            Ok(()) => tracing::info!(cpu, "tick thread pinned"),
            Err(e) => {
                tracing::warn!(cpu, error = %e, hint = rt::hint(&e), "cannot pin; running unpinned")
            }
        }
    }
    if let Some(priority) = options.fifo_priority {
        match rt::set_fifo(priority) {
            Ok(()) => tracing::info!(priority, "tick thread under SCHED_FIFO"),
            Err(e) => {
                tracing::warn!(priority, error = %e, hint = rt::hint(&e), "cannot use SCHED_FIFO; running SCHED_OTHER")
            }
        }
    }
    if options.lock_memory {
        match rt::lock_memory() {
            Ok(()) => tracing::info!("memory locked (mlockall)"),
            Err(e) => {
                tracing::warn!(error = %e, hint = rt::hint(&e), "cannot mlockall; pages may fault")
            }
        }
    }

    tick.warm_up();
    let (mse_threshold, mae_threshold) = tick.thresholds();
    tracing::info!(
        model = %options.model.display(),
        kernel = tick.kernel_path(),
        input_len = tick.shape().input_len,
        output_len = tick.shape().output_len,
        stale_after_ms = tick.stale_after_ns() / 1_000_000,
        budget_us = options.budget_ns / 1000,
        wake = options.wake.name(),
        imu = %options.services.imu,
        command = %options.services.command,
        status = %options.services.status,
        reset = %options.services.reset,
        reset_max_age_ms = options.reset_max_age_ns / 1_000_000,
        "supervisor running"
    );
    let gate = ResetGate::new(new_run_id(), options.reset_max_age_ns);

    let status = SupervisorStatus {
        mse_threshold,
        mae_threshold,
        budget_ns: options.budget_ns as u32,
        wake_mode: options.wake as u8,
        run_id: gate.run_id(),
        ..SupervisorStatus::default()
    };
    let mut state = Loop {
        tick,
        commands: &commands,
        statuses: &statuses,
        log,
        gate,
        epoch: Instant::now(),
        budget_ns: options.budget_ns,
        status,
        command_seq: 0,
        last_level: None,
        last_sample_seq: 0,
        last_sample_at: None,
        consecutive_overruns: 0,
        stale_logged: false,
        heap_base: 0,
        pool_base: 0,
    };
    let heartbeat = Duration::from_nanos(options.heartbeat_ns);
    let max_ticks = options.max_ticks.unwrap_or(u64::MAX);

    // From here on the tick thread does not touch the heap.
    alloc::track_this_thread();
    state.heap_base = alloc::heap_allocations();
    state.pool_base = alloc::pool_allocations();
    let mut last_publish = Instant::now();
    while !shutdown.load(Ordering::Relaxed) && state.status.ticks < max_ticks {
        let timeout = heartbeat.saturating_sub(last_publish.elapsed());
        let wake = waiter.wait(timeout);
        let mut start = Instant::now();
        let mut ticked = false;
        if wake.is_err() {
            state.log.try_send(LogEvent::InputFailed);
        }
        while state.status.ticks < max_ticks {
            match imu.receive() {
                Ok(Some(sample)) => {
                    let received = Instant::now();
                    let value = *sample;
                    drop(sample);
                    state.on_sample(&value, start, received);
                    ticked = true;
                    start = Instant::now();
                }
                Ok(None) => break,
                Err(_) => {
                    state.log.try_send(LogEvent::InputFailed);
                    break;
                }
            }
        }
        let now = Instant::now();
        if ticked {
            last_publish = now;
        } else if matches!(wake, Ok(Wake::TimedOut)) || now - last_publish >= heartbeat {
            state.on_silence(now);
            last_publish = now;
        }
        poll_resets(&mut state, &resets);
    }
    alloc::untrack_this_thread();
    let summary = Summary {
        ticks: state.status.ticks,
        commands: state.command_seq,
        heap_allocs: alloc::heap_allocations() - state.heap_base,
        pool_allocs: alloc::pool_allocations() - state.pool_base,
        overruns: state.status.overruns_total,
        tick_max_ns: u64::from(state.status.tick_max_ns),
        log_dropped: state.log.dropped(),
        last_level: state.last_level.unwrap_or(Level::EmergencyStop),
    };

    // Silence would stop the controllers within their deadline; say it at once instead.
    let stop = SafetyCommand::stop(
        state.command_seq,
        state.clock_ns(Instant::now()),
        state.last_sample_seq,
        CommandKind::Shutdown,
        Cause::NONE,
    );
    if let Err(error) = commands.publish(&stop) {
        report_publish_error(error);
    }
    drop(state);
    logger.stop();
    Ok(summary)
}

/// Handles up to [`RESETS_PER_WAKE`] queued reset requests; never waits for one (the reset
/// service has no wake-up of its own: a request is seen on the next tick or heartbeat, within
/// the heartbeat interval).
///
/// # Real-time
/// Does not allocate (counted; beyond iceoryx2's per-loan box, pool-served), lock or block.
fn poll_resets(state: &mut Loop<'_>, resets: &Subscriber<ResetRequest>) {
    for _ in 0..RESETS_PER_WAKE {
        match resets.receive() {
            Ok(Some(sample)) => {
                let request = *sample;
                drop(sample);
                state.on_reset(&request, Instant::now());
            }
            Ok(None) => break,
            Err(_) => {
                state.log.try_send(LogEvent::ResetInputFailed);
                break;
            }
        }
    }
}

fn report_publish_error(error: PublishError) {
    tracing::error!(%error, "cannot publish the shutdown command");
}
