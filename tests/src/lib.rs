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
//! This library is empty on purpose: the package exists for its tests.

#![forbid(unsafe_code)]
