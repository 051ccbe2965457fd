//! tipguard's shared-memory messages, service names and iceoryx2 wiring.
//!
//! - [`ImuSample`](tipguard_wire::ImuSample), [`SafetyCommand`](tipguard_wire::SafetyCommand), [`SupervisorStatus`](tipguard_wire::SupervisorStatus) and [`ResetRequest`](tipguard_wire::ResetRequest) are
//!   `#[repr(C)]` [`ZeroCopySend`](iceoryx2::prelude::ZeroCopySend) messages with a documented
//!   byte layout (each type's docs, and the C header `include/tipguard.h`, checked by
//!   `tests/layout.rs`), so C, C++ and Python peers can join through iceoryx2's bindings. Their
//!   iceoryx2 type names are `TipguardImuSample`, `TipguardSafetyCommand`,
//!   `TipguardSupervisorStatus` and `TipguardResetRequest`.
//! - [`ServiceNames`] holds the four service names (defaults `tipguard/imu`,
//!   `tipguard/command`, `tipguard/status`, `tipguard/reset`); [`Topic::SETTINGS`] the
//!   resources every process opens them with. The command service allows exactly one
//!   publisher: a second [`Endpoint::publisher`] of [`SafetyCommand`](tipguard_wire::SafetyCommand) fails with
//!   [`PublisherError::AlreadyPublished`].
//! - An operator releases a latched EmergencyStop with a [`ResetRequest`](tipguard_wire::ResetRequest) naming the
//!   supervisor run and the stop it acknowledges; the answer ([`ResetResult`](tipguard_wire::ResetResult)) comes back in
//!   the [`SupervisorStatus`](tipguard_wire::SupervisorStatus).
//! - [`Endpoint`] is a process's node; it makes [`Publisher`]s (which notify the service's
//!   event after each send) and [`Subscriber`]s (which receive zero-copy).
//! - [`Waiter`] sleeps until a sample arrives: an iceoryx2 WaitSet on the event by default,
//!   the bare listener, or an opt-in busy poll ([`WakeMode`]).
//!
//! ```no_run
//! use std::time::Duration;
//! use tipguard_ipc::*;
//! use tipguard_wire::ImuSample;
//!
//! let endpoint = Endpoint::new("example", ServiceNames::default())?;
//! let imu = endpoint.subscriber::<ImuSample>()?;
//! let waitset = new_waitset()?;
//! let waiter = Waiter::new(WakeMode::WaitSet, &imu, &waitset)?;
//! if waiter.wait(Duration::from_millis(50))? == Wake::Notified {
//!     while let Some(sample) = imu.receive()? {
//!         println!("{} at {} ns: {:?}", sample.seq, sample.stamp_ns, sample.values);
//!     }
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod clock;
mod config;
mod error;
mod ports;
mod services;

pub use clock::monotonic_ns;
pub use config::{ICEORYX2_TOML, iceoryx2_config};
pub use error::{
    NodeError, OpenServiceError, PublishError, PublisherError, ReceiveError, SubscriberError,
    WaitError, WaiterError,
};
pub use ports::{
    Endpoint, IpcWaitSet, Publisher, Received, Subscriber, Topic, Waiter, Wake, WakeMode,
    cleanup_dead_nodes, new_waitset,
};
pub use services::{
    COMMAND_SETTINGS, DEFAULT_COMMAND_SERVICE, DEFAULT_IMU_SERVICE, DEFAULT_RESET_SERVICE,
    DEFAULT_STATUS_SERVICE, IMU_SETTINGS, RESET_SETTINGS, STATUS_SETTINGS, ServiceNames,
    ServiceSettings,
};
