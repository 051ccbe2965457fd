//! tipguard's wire contract: the messages that cross process boundaries, at the bottom of the
//! crate graph.
//!
//! Controllers in C, C++ and Python build against these layouts, so this crate depends on no
//! tipguard crate and not on iceoryx2's runtime: the algorithm maps onto the wire, never the
//! other way. The iceoryx2 wiring (services, publishers, wake-ups) is `tipguard-ipc`, an
//! adapter above it.
//!
//! - [`ImuSample`], [`SafetyCommand`], [`SupervisorStatus`] and [`ResetRequest`] are
//!   `#[repr(C)]` zero-copy messages with a documented byte layout (each type's docs, the C
//!   header `include/tipguard.h` and the Python mirror `python/tipguard.py`, both checked
//!   against the Rust types by `tests/layout.rs`).
//! - [`Level`] (the severity ladder) and [`Cause`] (the stable bit table of why) are stored
//!   on the wire as a `u8` and a `u32`; every crate imports them from here.
//! - [`tipguard_gate::Gate`] (the `no_std` crate `tipguard-gate`, imported from there) is the
//!   controller's half of the contract: it follows one supervisor (run id, publisher origin,
//!   rising sequence), refuses, latched, anything else, and grants motion only under an
//!   unexpired drive permit;
//!   [`SafetyCommand::speed_limit`] caps a command's speed by its level.
//! - [`AXES`] and [`AXIS_NAMES`]: the project-wide order of the six IMU axes.

#![forbid(unsafe_code)]

pub mod auth;
mod cause;
mod level;
mod messages;

/// Axes per IMU sample: accel x, y, z, gyro x, y, z, in that order everywhere.
pub const AXES: usize = 6;

/// The axis names in sample order, as used in logs and error messages.
pub const AXIS_NAMES: [&str; AXES] = [
    "accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z",
];

pub use cause::{Cause, ReservedCauseBits};
pub use level::{InvalidLevel, Level};
pub use messages::{
    CommandKind, ImuSample, Interlock, LatchStoreState, MAC_LEN, NO_RESIDUAL, ResetKind,
    ResetRequest, ResetResult, SLOW_DOWN_CEILING, STAGE_NAMES, STAGE_ORDER, STAGES, SafetyCommand,
    StopProfile, SupervisorStatus, WIRE_VERSION,
};
