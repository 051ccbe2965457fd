//! tipguard's cross-crate system tests, in `tests/`: each test file reads as a list of the
//! system's behaviours, each test's doc comment the contract it checks.
//!
//! - `tests/fuzz.rs`: a bounded-time fuzzing harness on stable Rust. It replays the committed
//!   corpus (`fuzz_corpus/`, the inputs that found issue 12's cases) with their expected
//!   outcomes, then mutates the real files (model JSON, policy TOML, trial CSV and sidecar)
//!   and every IPC message into the tick (`ImuSample`, `SafetyCommand`, `ResetRequest`):
//!   nothing may panic, hang, or be accepted where the contract says it must be refused.
//!   `TIPGUARD_FUZZ_SECS` sets the total time box (default 20 s), `TIPGUARD_FUZZ_SEED` the
//!   seed.
//!
//! - The system's behaviour as real processes over real shared memory (`tipguard supervise`,
//!   `tipguard-supervisor`, `tipguard controller`, `tipguard replay`, `tipguard reset`,
//!   `tipguard monitor`, with the test as the other peers): `tests/live.rs` (the shipped model
//!   and policy on simulated near tip-overs, fault injection, kill and restart, the black box
//!   after a kill, the live view), `tests/supervisor_process.rs` (the lean binary: live ==
//!   offline, no heap allocation in the loop, a killed or replaced IMU driver, a stall, the
//!   black box), `tests/controller_replay.rs` (the controller and the replay against the test
//!   as their peer) and `tests/reset.rs` (an operator reset end to end).
//!
//! # The library: what every test of the workspace shares
//! [`process`] is the one child-process helper of every process test (`bin` finds a workspace
//! binary, `Proc` runs it); [`commands`] the test's command subscriber and the bits a command
//! carries of a decision; [`fixtures`] the temporary directories, models, policies, IMU
//! streams and trials. The cli's and the supervisor's own tests use it too.
//!
//! The binaries these tests start are other packages': `cargo test --workspace` builds them
//! all before any test runs (README's test command); a run of this package alone needs
//! `cargo build --workspace --bins` first, and a missing binary fails the test saying so.

#![deny(unsafe_code)] // one exception: Proc::signal's kill(2)

pub mod commands;
pub mod fixtures;
pub mod process;

pub use commands::{CommandBits, Commands, offline_bits};
pub use fixtures::{TempDir, prefix, root};
pub use process::{Proc, bin, supervise, supervise_model, tipguard};
