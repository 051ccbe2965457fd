//! The tipguard supervisor process: the thin iceoryx2 and libc adapter around the tick
//! (`tipguard_core`: its `Tick`, `Engine` and `ResetGate`, imported from there).
//!
//! - [`runner::run`] is the process: load and check model and policy ([`runner::InitError`]:
//!   it refuses to start half-configured), allocate everything, then per IMU sample received
//!   zero-copy: read CLOCK_MONOTONIC as the sample's receive time, hand both to the
//!   core's `Engine` ([`runner::ProcessHost`] is its clock and allocation counters, the iceoryx2
//!   publishers and the log queue its outbox). Without samples it calls the engine's silence
//!   step (heartbeats, the stale deadline); it polls the reset service on every wake-up.
//! - [`alloc::TickAllocator`] counts the tick thread's heap allocations (and serves
//!   iceoryx2's per-loan boxes from a fixed pool); [`log`] keeps formatting off the tick
//!   thread; [`rt`] pins, raises to SCHED_FIFO, locks memory and reads CLOCK_MONOTONIC.
//! - [`latch`] is the durable latch store: a latched EmergencyStop and the stop number
//!   survive a crash, a restart and a power cut (`--latch-store`), written off the tick
//!   thread; a store that cannot be trusted starts the supervisor stopped.
//! - [`faults`] is the pure, seeded fault plan of `tipguard replay` (drops, NaN, stuck axis,
//!   spikes, delay, jitter, duplicates, reordering, stop, death) with the reaction each fault
//!   gets (checked through the tick in `tests/faults.rs`).
//!
//! # Time
//! The tick runs on CLOCK_MONOTONIC: each sample's receive time is an input of the tick, and
//! every command carries it (`SafetyCommand::received_ns`), so [`run_recorded`](tipguard_core::run_recorded) replays a
//! live run bit for bit. Before the first sample the process commands a non-latched
//! EmergencyStop (`CommandKind::AwaitingInput`): starting the supervisor before the IMU is
//! not a fault.

pub mod alloc;
pub mod args;
pub mod faults;
pub mod latch;
pub mod log;
pub mod notify;
pub mod rt;
pub mod runner;

/// A nonzero id for a supervisor run from the wall clock and the process id: different at
/// every start (two runs would need the same pid within the same nanosecond). Call it at
/// init (it reads the clock once).
pub fn new_run_id() -> u64 {
    let wall_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let id = wall_ns ^ (u64::from(std::process::id()) << 40).rotate_left(7);
    // SplitMix64's finaliser: neighbouring inputs give unrelated ids.
    let mut z = id.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    z.max(1)
}
