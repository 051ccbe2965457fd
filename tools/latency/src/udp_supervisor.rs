//! The UDP baseline's supervisor: the very `tipguard_core::Tick` that `tipguard-supervisor`
//! runs, loaded by the same `runner::load_tick`, stepped by the runner's own [`Engine`] (the same stage
//! clock, a command and a status every tick, heartbeats, the stale deadline, the budget, the
//! counted allocations) with an [`Outbox`] of UDP sockets where the runner has iceoryx2
//! publishers. Only the transport (the wait, the receive and the outbox) differs.
//!
//! Waiting: [`Wake::Event`] sleeps in `ppoll` on the socket (the runner's WaitSet sleeps in
//! epoll on the event's socket) and then drains it; [`Wake::BusyPoll`] spins on a non-blocking
//! `recv` (the runner spins on the shared-memory queue).

use std::io;
use std::net::UdpSocket;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use thiserror::Error;
use tipguard_core::{Engine, LogEvent, Outbox, ResetGate, Summary};
use tipguard_supervisor::log::{LogQueue, Logger, SupervisorEvent};
use tipguard_supervisor::rt;
use tipguard_supervisor::runner::{self, InitError, ProcessHost};
use tipguard_wire::{ImuSample, SafetyCommand, SupervisorStatus};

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

/// The UDP baseline's outbox: a datagram per command and per status, non-blocking; a failed
/// send (the peer's port closed, a full buffer) is counted.
struct Sockets<'a> {
    commands: &'a UdpSocket,
    statuses: &'a UdpSocket,
    send_errors: u64,
    log: LogQueue,
}

impl Outbox for Sockets<'_> {
    /// # Real-time
    /// Does not allocate, lock or block (a non-blocking send).
    fn send_command(&mut self, command: &SafetyCommand) {
        if udp::send(self.commands, command).is_err() {
            self.send_errors += 1;
        }
    }

    /// # Real-time
    /// Does not allocate, lock or block (a non-blocking send).
    fn send_status(&mut self, status: &SupervisorStatus) {
        if udp::send(self.statuses, status).is_err() {
            self.send_errors += 1;
        }
    }

    /// # Real-time
    /// Does not allocate, lock or block.
    fn log(&mut self, event: LogEvent) {
        self.log.try_send(event);
    }

    fn log_dropped(&self) -> u64 {
        self.log.dropped()
    }

    /// No durable latch store: a transport baseline for the latency benchmark, never a rover's
    /// supervisor (it says so at start).
    fn persist_latch(&mut self, _latch: &tipguard_core::LatchRecord) -> bool {
        true
    }

    fn latch_store_failed(&self) -> bool {
        false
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
    /// The busy poll's own `recv` took a sample; the time (ns, CLOCK_MONOTONIC) was read just
    /// before that call.
    Sample(u64, ImuSample),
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
                log.try_send(SupervisorEvent::InputFailed);
                Woken::Readable
            }
        },
        Wake::BusyPoll => {
            let spin_start = rt::monotonic_ns();
            let timeout_ns = u64::try_from(timeout.as_nanos()).unwrap_or(u64::MAX);
            loop {
                let start = rt::monotonic_ns();
                match udp::try_recv::<ImuSample>(socket, buffer) {
                    Ok(Recv::Message(sample)) => return Woken::Sample(start, sample),
                    Ok(Recv::Malformed { .. }) => *malformed += 1,
                    Ok(Recv::Empty) => {}
                    Err(_) => log.try_send(SupervisorEvent::InputFailed),
                }
                if start.saturating_sub(spin_start) >= timeout_ns {
                    return Woken::TimedOut;
                }
                core::hint::spin_loop();
            }
        }
    }
}

/// Runs the UDP supervisor on the calling thread until `shutdown` is set; `ready` is called
/// with the bound IMU port once everything is set up, before the loop. Publishes a final
/// EmergencyStop with [`CommandKind::Shutdown`](tipguard_wire::CommandKind::Shutdown), as the runner does.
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
    runner::check_heartbeat(options.heartbeat_ns, tick.stale_after_ns())?;

    let socket_err = |what| move |source| UdpInitError::Socket { what, source };
    let imu = udp::bind_loopback(options.listen_port).map_err(socket_err("imu"))?;
    let imu_port = udp::port_of(&imu).map_err(socket_err("imu"))?;
    let commands = udp::connect_loopback(options.command_port).map_err(socket_err("command"))?;
    let statuses = udp::connect_loopback(options.status_port).map_err(socket_err("status"))?;

    let (logger, log) = Logger::spawn();
    rt::apply_thread_options(options.cpu, options.fifo_priority, options.lock_memory);

    tick.warm_up().map_err(|source| InitError::WarmUp {
        path: options.model.clone(),
        source,
    })?;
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
        policy_hash: tick.policy_hash(),
        model_hash: tick.model_hash(),
        // The status's wake-mode codes are the runner's: 0 WaitSet (event), 2 busy poll.
        wake_mode: match options.wake {
            Wake::Event => 0,
            Wake::BusyPoll => 2,
        },
        ..SupervisorStatus::default()
    };
    let outbox = Sockets {
        commands: &commands,
        statuses: &statuses,
        send_errors: 0,
        log,
    };
    // No reset service over UDP: the gate is never asked.
    let gate = ResetGate::new(1, 0);
    let mut state = Engine::new(tick, outbox, ProcessHost, gate, options.budget_ns, status);
    let heartbeat_ns = options.heartbeat_ns;
    let mut buffer = [0u8; RECV_BUFFER_BYTES];
    let mut malformed = 0u64;
    ready(imu_port);

    tipguard_supervisor::alloc::track_this_thread();
    state.start_counting();
    let mut last_publish_ns = rt::monotonic_ns();
    while !shutdown.load(Ordering::Relaxed) {
        let elapsed_ns = rt::monotonic_ns().saturating_sub(last_publish_ns);
        let timeout = Duration::from_nanos(heartbeat_ns.saturating_sub(elapsed_ns));
        let woken = wait(
            options.wake,
            &imu,
            &mut buffer,
            timeout,
            &mut malformed,
            &mut state.outbox().log,
        );
        let mut ticked = false;
        let mut start_ns = rt::monotonic_ns();
        let timed_out = matches!(woken, Woken::TimedOut);
        if let Woken::Sample(polled_at_ns, sample) = woken {
            ticked |= state.on_sample(&sample, polled_at_ns, start_ns);
            start_ns = rt::monotonic_ns();
        }
        loop {
            match udp::try_recv::<ImuSample>(&imu, &mut buffer) {
                Ok(Recv::Message(sample)) => {
                    let received_ns = rt::monotonic_ns();
                    ticked |= state.on_sample(&sample, start_ns, received_ns);
                    start_ns = rt::monotonic_ns();
                }
                Ok(Recv::Malformed { .. }) => malformed += 1,
                Ok(Recv::Empty) => break,
                Err(_) => {
                    state.outbox().log.try_send(SupervisorEvent::InputFailed);
                    break;
                }
            }
        }
        let now_ns = rt::monotonic_ns();
        if ticked {
            last_publish_ns = now_ns;
        } else if timed_out || now_ns.saturating_sub(last_publish_ns) >= heartbeat_ns {
            state.on_silence(now_ns);
            last_publish_ns = now_ns;
        }
    }
    let (summary, outbox) = state.finish();
    tipguard_supervisor::alloc::untrack_this_thread();
    let send_errors = outbox.send_errors;
    logger.stop();
    Ok(UdpSummary {
        summary,
        send_errors,
        malformed,
    })
}
