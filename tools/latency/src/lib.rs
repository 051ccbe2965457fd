//! The end-to-end latency benchmark of tipguard: an IMU sample published -> the supervisor's
//! tick -> the `SafetyCommand` it caused, received by a controller process; over iceoryx2
//! shared memory (the real `tipguard-supervisor` binary) and, as the baseline, over UDP
//! loopback sockets (the same `tipguard_core::Tick` behind a UDP loop, [`udp_supervisor`]).
//!
//! Processes (binaries of this package, driven by `tipguard-latency`, the orchestrator):
//!
//! - `latency-publisher`: the IMU at a fixed rate ([`pacer::Pacer`]), each sample stamped with
//!   CLOCK_MONOTONIC ([`clock::monotonic_ns`]) just before it is published; writes the stamps.
//! - `tipguard-supervisor` (package `tipguard-supervisor`) or `latency-udp-supervisor`.
//! - `latency-controller`: receives the commands and notes, per sample sequence number, when the
//!   command of that sample arrived ([`probe::Probe`]); writes the receipts.
//! - `latency-hog`: spins on one CPU for a bounded time (the loaded runs).
//! - `tipguard-latency`: runs every configuration ([`orchestrate`]), collects the supervisor's
//!   status (per-stage tick times, allocation counts, [`stages::StageStats`]), joins stamps and
//!   receipts into HdrHistograms ([`stats::Latencies`]), prints the tables ([`report`]) and
//!   draws the distributions ([`plot`]).
//!
//! Latency is measured across processes on one clock: receipt (controller) minus stamp
//! (publisher), both CLOCK_MONOTONIC of the host. Nothing is timed inside a test.

pub mod clock;
pub mod files;
pub mod orchestrate;
pub mod pacer;
pub mod plot;
pub mod probe;
pub mod report;
pub mod stages;
pub mod stats;
pub mod udp;
pub mod udp_supervisor;
pub mod wire;

pub mod args;

/// How the processes under test wait for their input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Wake {
    /// Sleep until the transport wakes the process: an iceoryx2 WaitSet on the service's event
    /// (supervisor `--wake waitset`), or `ppoll` on the UDP socket.
    Event,
    /// Spin on the input queue (supervisor `--wake busy-poll`, or a non-blocking UDP `recv`).
    BusyPoll,
}

impl Wake {
    /// The names accepted by [`Wake::parse`].
    pub const NAMES: [&'static str; 2] = ["event", "busy-poll"];

    /// `event` or `busy-poll`.
    pub fn parse(name: &str) -> Option<Wake> {
        match name {
            "event" => Some(Wake::Event),
            "busy-poll" => Some(Wake::BusyPoll),
            _ => None,
        }
    }

    /// The name of the mode.
    pub fn name(self) -> &'static str {
        match self {
            Wake::Event => "event",
            Wake::BusyPoll => "busy-poll",
        }
    }
}

/// The transport between the three processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Transport {
    /// iceoryx2 0.10 shared memory, through `tipguard-ipc`.
    Iceoryx2,
    /// UDP datagrams over the loopback interface, the messages' `#[repr(C)]` bytes ([`wire`]).
    Udp,
}

impl Transport {
    /// The names accepted by [`Transport::parse`].
    pub const NAMES: [&'static str; 2] = ["iceoryx2", "udp"];

    /// `iceoryx2` or `udp`.
    pub fn parse(name: &str) -> Option<Transport> {
        match name {
            "iceoryx2" => Some(Transport::Iceoryx2),
            "udp" => Some(Transport::Udp),
            _ => None,
        }
    }

    /// The name of the transport.
    pub fn name(self) -> &'static str {
        match self {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::Udp => "udp",
        }
    }
}

/// A benchmark process's real-time set-up, in the order the supervisor uses: pin to `cpu`,
/// mlockall (a refusal is printed as a warning under `name`: the run measures without it),
/// then SCHED_FIFO at `fifo`. A pin or a priority that cannot be had is an error that says
/// what to change.
pub fn enter_realtime(name: &str, cpu: Option<usize>, fifo: Option<i32>) -> Result<(), String> {
    use tipguard_supervisor::rt;
    if let Some(cpu) = cpu {
        rt::pin_to_cpu(cpu)
            .map_err(|e| format!("cannot pin to CPU {cpu}: {e} ({})", rt::hint(&e)))?;
    }
    if let Err(e) = rt::lock_memory() {
        eprintln!("{name}: cannot mlockall: {e} ({})", rt::hint(&e));
    }
    if let Some(priority) = fifo {
        rt::set_fifo(priority)
            .map_err(|e| format!("cannot use SCHED_FIFO {priority}: {e} ({})", rt::hint(&e)))?;
    }
    Ok(())
}
