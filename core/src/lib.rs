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
//! # One tick
//!
//! ```
//! use tipguard_core::{NoClock, Silence, Tick};
//! use tipguard_policies::PolicyConfig;
//! use tipguard_wire::{ImuSample, Level};
//!
//! // The golden test model has the paper's shape but never learned this motion: here its
//! // detector may only warn, and the guards and the stale deadline decide the stops.
//! let model = tipguard_lstm_kernel::testing::golden_model();
//! let mut config = PolicyConfig::default();
//! config.detector.slow_down.enabled = false;
//! config.detector.emergency_stop.enabled = false;
//! let mut tick = Tick::new(&model, &config).unwrap();
//! tick.warm_up().unwrap(); // on the thread that will tick
//! let mut last = None;
//! for seq in 0..300u64 {
//!     let received_ns = 1_000_000_000 + seq * 10_000_000; // the host's monotonic clock
//!     let wobble = (seq % 5) as f32 * 1e-3;
//!     let accel = [wobble, -wobble, 9.81 + wobble];
//!     let sample = ImuSample::new(seq, received_ns, accel, [0.5 * wobble, wobble, -wobble]);
//!     // Decide: the guards and the residual of the forecast made 5 samples ago.
//!     let out = tick.on_sample(&sample, received_ns, 0, &mut NoClock);
//!     // ... publish `out.decision` as the command; then forecast the next horizon.
//!     tick.forecast_ahead(&mut NoClock);
//!     last = Some(out);
//! }
//! let out = last.unwrap();
//! assert!(out.residual.is_some());
//! assert!(out.decision.level < Level::SlowDown);
//! // No sample for longer than the stale deadline (50 ms) is a stop.
//! let Silence::Deadline(stop) = tick.on_silence(out.now_ns + 60_000_000) else {
//!     panic!("past the deadline")
//! };
//! assert_eq!(stop.level, Level::EmergencyStop);
//! ```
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
