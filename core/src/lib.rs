//! tipguard's tick: everything the supervisor decides, the policies' rules run in their order,
//! with time, clock and transport injected.
//!
//! - [`Tick`] is the whole per-sample pipeline, decide first and forecast after: the policies'
//!   `SampleGuard` -> `ResidualScorer` (the residual of the forecast made earlier) ->
//!   `TiltGuard`, and the `StabilityGuard` and the stop check's `MotionGuard` when enabled ->
//!   `Policy`, returning the `Decision` and the figures for the status; once the command is
//!   out, [`Tick::forecast_ahead`] pushes the sample into the LSTM `Forecaster` and forecasts
//!   the next horizon. Every call takes the host's monotonic time (a sample's
//!   receive time, a silent wake-up's time); a sample's stamp is data the guard checks, never
//!   the clock. Offline evaluation, replay and the closed loop run the very same code
//!   ([`run_offline`], [`run_recorded`]).
//! - [`Engine`] is the supervisor loop's per-wake-up steps: a sample's tick, its command and
//!   status with the budget and stage accounting, heartbeats, stale input, operator resets;
//!   it reads its [`Host`] (the monotonic clock, allocation counters) and sends through an
//!   [`Outbox`] (iceoryx2 in the supervisor, UDP in the latency baseline, a recorder in tests).
//! - [`ResetGate`] checks an operator's `ResetRequest` (wire version, this run, fresh, not a
//!   duplicate); [`Tick::reset`] then releases the latched stop it names, if the policy
//!   agrees.
//!
//! What this crate may touch is in its Cargo.toml: the wire contract, the kernel and the
//! policies. No IPC, no clock reads (clippy's `disallowed-methods` in `clippy.toml` refuses
//! `Instant::now` and `SystemTime::now` here), no files, no threads, no unsafe.

#![forbid(unsafe_code)]

pub mod engine;
pub mod reset;
mod tick;

pub use engine::{Engine, Host, LatchRecord, LogEvent, Outbox, Summary, command_for};
pub use reset::{DEFAULT_RESET_MAX_AGE_NS, ResetGate, ResetRefusal, admit_kind};
pub use tick::{
    NoClock, OfflineReset, OfflineRun, Silence, Stage, StageClock, Tick, TickBuildError,
    TickOutput, policy_for_model, run_offline, run_offline_with_resets, run_recorded,
};
