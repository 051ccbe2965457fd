//! The tipguard supervisor: the pure tick and the real-time process around it.
//!
//! - [`Tick`] is the whole per-sample pipeline: the policies' [`SampleGuard`] ->
//!   the LSTM [`Forecaster`] (push, forecast, reset on a window reset) -> [`ResidualScorer`]
//!   -> [`TiltGuard`] -> [`Policy`], returning the [`Decision`] and the figures for the
//!   status. No IPC, clock or file inside; time is passed in; allocation-free after
//!   [`Tick::new`]. Offline evaluation and replay run the very same code ([`run_offline`]).
//! - [`runner::run`] is the process: load and check model and policy ([`runner::InitError`]:
//!   it refuses to start half-configured), allocate everything, then per IMU sample received
//!   zero-copy: tick, publish a `SafetyCommand` (every tick: also the heartbeat) and a
//!   `SupervisorStatus`, account the compute budget (consecutive overruns go to the policy).
//!   Without samples it publishes heartbeats, and past the policy's stale deadline the
//!   policy's EmergencyStop.
//! - [`alloc::TickAllocator`] counts the tick thread's heap allocations (and serves
//!   iceoryx2's per-loan boxes from a fixed pool); [`log`] keeps formatting off the tick
//!   thread; [`rt`] pins, raises to SCHED_FIFO and locks memory.
//! - [`reset`] checks an operator's `ResetRequest` ([`reset::ResetGate`]: this run, fresh, not
//!   a duplicate); [`Tick::reset`] then releases the latched stop it names, if the policy
//!   agrees. The process polls the reset service on every wake-up and answers in its status.
//! - [`faults`] is the pure, seeded fault plan of `tipguard replay` (drops, NaN, stuck axis,
//!   spikes, delay, jitter, duplicates, reordering, stop, death) with the reaction each fault
//!   gets (checked through the tick in `tests/faults.rs`).
//!
//! [`SampleGuard`]: tipguard_policies::SampleGuard
//! [`ResidualScorer`]: tipguard_policies::ResidualScorer
//! [`TiltGuard`]: tipguard_policies::TiltGuard
//! [`Policy`]: tipguard_policies::Policy
//! [`Decision`]: tipguard_policies::Decision
//! [`Forecaster`]: tipguard_lstm_kernel::Forecaster
//!
//! # Time
//! The tick time of a sample is its stamp (kept from going back). Between samples the process
//! extends that clock by its own monotonic time since the last sample, and only steps the
//! policy there once the stale deadline has passed; so a live run without overruns or stale
//! input commands exactly what an offline run of the same samples decides, bit for bit.
//! Before the first sample the process commands a non-latched EmergencyStop
//! (`CommandKind::AwaitingInput`): starting the supervisor before the IMU is not a fault.

pub mod alloc;
pub mod faults;
pub mod log;
pub mod rt;
pub mod runner;

/// The decision core the process adapts (`tipguard-core`), re-exported for its users.
pub use tipguard_core::{
    Engine, Host, LogEvent, NoClock, OfflineReset, OfflineRun, Outbox, ResetGate, ResetRefusal,
    Silence, Stage, StageClock, Summary, Tick, TickBuildError, TickOutput, policy_for_model,
    run_offline, run_offline_with_resets, run_recorded,
};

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
