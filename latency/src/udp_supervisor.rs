//! The UDP baseline's supervisor: the very `supervisor::Tick` of `tipguard-supervisor`, loaded
//! by the same `runner::load_tick`, in a loop that mirrors `supervisor/src/runner.rs` line for
//! line (receive, tick with the same stage clock, a command every tick, a status every tick,
//! heartbeats, the stale deadline, the budget, the counted allocations) with UDP datagrams
//! where the runner has iceoryx2 ports. Only the transport differs.
//!
//! Waiting: [`Wake::Event`] sleeps in `ppoll` on the socket (the runner's WaitSet sleeps in
//! epoll on the event's socket) and then drains it; [`Wake::BusyPoll`] spins on a non-blocking
//! `recv` (the runner spins on the shared-memory queue).

use std::io;
use std::net::UdpSocket;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use thiserror::Error;
use tipguard_ipc::{CommandKind, ImuSample, STAGES, SafetyCommand, SupervisorStatus};
use tipguard_policies::{Cause, Decision, Level};
use tipguard_supervisor::log::{LogEvent, LogQueue, Logger};
use tipguard_supervisor::runner::{self, InitError, Summary};
use tipguard_supervisor::{Silence, Stage, StageClock, Tick, alloc, rt};

use crate::Wake;
use crate::udp::{self, RECV_BUFFER_BYTES, Recv};

/// Everything the UDP supervisor is started with.
#[derive(Debug, Clone)]
pub struct UdpOptions {
    /// The model file (JSON).
    pub model: PathBuf,
    /// The policy file (TOML); `None` runs the documented defaults.
    pub policy: Option<PathBuf>,
    /// Loopback port to receive IMU samples on (0: any; the bound port is passed to `ready`).
    pub listen_port: u16,
    /// Loopback port of the controller (commands go there).
    pub command_port: u16,
    /// Loopback port of the monitor (statuses go there).
    pub status_port: u16,
    /// Per-tick compute budget (ns), receive to command sent.
    pub budget_ns: u64,
    /// Heartbeat interval without samples (ns).
    pub heartbeat_ns: u64,
    /// How the loop waits for samples.
    pub wake: Wake,
    /// Pin the loop's thread to this CPU.
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority of the loop's thread.
    pub fifo_priority: Option<i32>,
    /// mlockall the process.
    pub lock_memory: bool,
}

/// The UDP supervisor refused to start.
#[derive(Debug, Error)]
pub enum UdpInitError {
    /// Model, policy or budget refused, as `tipguard-supervisor` refuses them.
    #[error(transparent)]
    Init(#[from] InitError),
    /// A socket could not be set up.
    #[error("cannot set up the UDP socket {what}: {source}")]
    Socket {
        /// Which socket.
        what: &'static str,
        /// The OS error.
        source: io::Error,
    },
}

/// Stage laps on the monotonic clock (as the runner's).
struct Laps {
    last: Instant,
    ns: [u32; STAGES],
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

/// The loop's state besides the sockets (the runner's `Loop`).
struct Loop<'a> {
    tick: Tick,
    commands: &'a UdpSocket,
    statuses: &'a UdpSocket,
    log: LogQueue,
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
    send_errors: u64,
}

impl Loop<'_> {
    fn clock_ns(&self, at: Instant) -> u64 {
        u64::try_from((at - self.epoch).as_nanos()).unwrap_or(u64::MAX)
    }

    /// One sample: tick, send command and status, account the budget.
    ///
    /// # Real-time
    /// Does not allocate (counted), lock or block; two datagrams sent.
    fn on_sample(&mut self, sample: &ImuSample, start: Instant, received: Instant) {
        let mut laps = Laps {
            last: received,
            ns: [0; STAGES],
        };
        laps.ns[Stage::Receive as usize] = saturate_ns(received - start);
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
        let since_ns = self.last_sample_at.map_or(0, |at| {
            u64::try_from((now - at).as_nanos()).unwrap_or(u64::MAX)
        });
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

    /// # Real-time
    /// Does not allocate, lock or block.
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
    /// Does not allocate, lock or block (a non-blocking send).
    fn publish_command(&mut self, command: &SafetyCommand) {
        if udp::send(self.commands, command).is_err() {
            self.send_errors += 1;
        }
        self.command_seq += 1;
    }

    /// # Real-time
    /// Does not allocate, lock or block.
    fn publish_status(&mut self, decision: &Decision, now: Instant) {
        self.status.level = decision.level.as_u8();
        self.status.active = decision.active.bits();
        self.publish_status_raw(now);
    }

    /// # Real-time
    /// Does not allocate, lock or block (a non-blocking send).
    fn publish_status_raw(&mut self, now: Instant) {
        self.status.stamp_ns = self.clock_ns(now);
        self.status.sample_seq = self.last_sample_seq;
        self.status.consecutive_overruns = self.consecutive_overruns;
        self.status.heap_allocs = alloc::heap_allocations() - self.heap_base;
        self.status.pool_allocs = alloc::pool_allocations() - self.pool_base;
        if udp::send(self.statuses, &self.status).is_err() {
            self.send_errors += 1;
        }
        self.status.seq += 1;
    }
}

/// What the UDP loop did, beyond the runner's [`Summary`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UdpSummary {
    /// The runner's figures, counted the same way.
    pub summary: Summary,
    /// Datagrams that could not be sent (the peer's port closed, a full buffer).
    pub send_errors: u64,
    /// Datagrams received that were not one `ImuSample` long (dropped).
    pub malformed: u64,
}

/// Why [`wait`] returned.
enum Woken {
    /// The busy poll's own `recv` took a sample; `start` was read just before that call.
    Sample(Instant, ImuSample),
    /// A datagram may be queued: drain the socket.
    Readable,
    /// The timeout passed.
    TimedOut,
}

/// Waits for the first sample of a wake-up, as the runner's `Waiter::wait`.
///
/// # Real-time
/// Blocks or spins up to `timeout`; does not allocate or lock.
fn wait(
    wake: Wake,
    socket: &UdpSocket,
    buffer: &mut [u8; RECV_BUFFER_BYTES],
    timeout: Duration,
    malformed: &mut u64,
    log: &mut LogQueue,
) -> Woken {
    match wake {
        Wake::Event => match udp::wait_readable(socket, timeout) {
            Ok(true) => Woken::Readable,
            Ok(false) => Woken::TimedOut,
            Err(_) => {
                log.try_send(LogEvent::InputFailed);
                Woken::Readable
            }
        },
        Wake::BusyPoll => {
            let spin_start = Instant::now();
            loop {
                let start = Instant::now();
                match udp::try_recv::<ImuSample>(socket, buffer) {
                    Ok(Recv::Message(sample)) => return Woken::Sample(start, sample),
                    Ok(Recv::Malformed { .. }) => *malformed += 1,
                    Ok(Recv::Empty) => {}
                    Err(_) => log.try_send(LogEvent::InputFailed),
                }
                if start - spin_start >= timeout {
                    return Woken::TimedOut;
                }
                core::hint::spin_loop();
            }
        }
    }
}

/// Runs the UDP supervisor on the calling thread until `shutdown` is set; `ready` is called
/// with the bound IMU port once everything is set up, before the loop. Publishes a final
/// EmergencyStop with [`CommandKind::Shutdown`], as the runner does.
///
/// # Errors
/// [`UdpInitError`] when it cannot start; after start it does not fail.
pub fn run(
    options: &UdpOptions,
    shutdown: &AtomicBool,
    ready: impl FnOnce(u16),
) -> Result<UdpSummary, UdpInitError> {
    if options.budget_ns == 0 || options.budget_ns > u64::from(u32::MAX) {
        return Err(InitError::Budget {
            budget_ns: options.budget_ns,
        }
        .into());
    }
    let mut runner_options = runner::Options::new(options.model.clone());
    runner_options.policy = options.policy.clone();
    let mut tick = runner::load_tick(&runner_options)?;

    let socket_err = |what| move |source| UdpInitError::Socket { what, source };
    let imu = udp::bind_loopback(options.listen_port).map_err(socket_err("imu"))?;
    let imu_port = udp::port_of(&imu).map_err(socket_err("imu"))?;
    let commands = udp::connect_loopback(options.command_port).map_err(socket_err("command"))?;
    let statuses = udp::connect_loopback(options.status_port).map_err(socket_err("status"))?;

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
        stale_after_ms = tick.stale_after_ns() / 1_000_000,
        budget_us = options.budget_ns / 1000,
        wake = options.wake.name(),
        imu_port,
        command_port = options.command_port,
        status_port = options.status_port,
        "UDP supervisor running"
    );
    let status = SupervisorStatus {
        mse_threshold,
        mae_threshold,
        budget_ns: options.budget_ns as u32,
        // The status's wake-mode codes are the runner's: 0 WaitSet (event), 2 busy poll.
        wake_mode: match options.wake {
            Wake::Event => 0,
            Wake::BusyPoll => 2,
        },
        ..SupervisorStatus::default()
    };
    let mut state = Loop {
        tick,
        commands: &commands,
        statuses: &statuses,
        log,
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
        send_errors: 0,
    };
    let heartbeat = Duration::from_nanos(options.heartbeat_ns);
    let mut buffer = [0u8; RECV_BUFFER_BYTES];
    let mut malformed = 0u64;
    ready(imu_port);

    alloc::track_this_thread();
    state.heap_base = alloc::heap_allocations();
    state.pool_base = alloc::pool_allocations();
    let mut last_publish = Instant::now();
    while !shutdown.load(Ordering::Relaxed) {
        let timeout = heartbeat.saturating_sub(last_publish.elapsed());
        let woken = wait(
            options.wake,
            &imu,
            &mut buffer,
            timeout,
            &mut malformed,
            &mut state.log,
        );
        let mut ticked = false;
        let mut start = Instant::now();
        let timed_out = matches!(woken, Woken::TimedOut);
        if let Woken::Sample(polled_at, sample) = woken {
            state.on_sample(&sample, polled_at, start);
            ticked = true;
            start = Instant::now();
        }
        loop {
            match udp::try_recv::<ImuSample>(&imu, &mut buffer) {
                Ok(Recv::Message(sample)) => {
                    let received = Instant::now();
                    state.on_sample(&sample, start, received);
                    ticked = true;
                    start = Instant::now();
                }
                Ok(Recv::Malformed { .. }) => malformed += 1,
                Ok(Recv::Empty) => break,
                Err(_) => {
                    state.log.try_send(LogEvent::InputFailed);
                    break;
                }
            }
        }
        let now = Instant::now();
        if ticked {
            last_publish = now;
        } else if timed_out || now - last_publish >= heartbeat {
            state.on_silence(now);
            last_publish = now;
        }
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
    let stop = SafetyCommand::stop(
        state.command_seq,
        state.clock_ns(Instant::now()),
        state.last_sample_seq,
        CommandKind::Shutdown,
        Cause::NONE,
    );
    if let Err(error) = udp::send(&commands, &stop) {
        tracing::error!(%error, "cannot send the shutdown command");
    }
    let send_errors = state.send_errors;
    drop(state);
    logger.stop();
    Ok(UdpSummary {
        summary,
        send_errors,
        malformed,
    })
}
