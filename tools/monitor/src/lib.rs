//! The live view: `tipguard monitor` subscribes to the supervisor's status and commands (and,
//! if asked, the IMU) over iceoryx2 and serves them to Foxglove over its WebSocket protocol,
//! so a ground-station laptop sees the level, causes, margins and residuals as they happen.
//!
//! # Channels
//! The black box's topics, JSON with the same JSON Schemas ([`tipguard_blackbox::topic_schemas`]),
//! so one Foxglove layout (`tools/monitor/foxglove_layout.json`) serves the live view and a recording:
//! `/tipguard/status`, `/tipguard/command` and, with `imu`, `/tipguard/imu` (the sample with
//! the monitor's receive time, `foreign` when another publisher than the first one sent it).
//! Log times are the host's wall clock (Foxglove's time axis), from the stamps on the wire
//! (CLOCK_MONOTONIC) plus the offset between the two clocks measured at start.
//!
//! # What a viewer can reach, and what enforces it
//! - **Not the command path.** The monitor creates subscribers only, on the status, command
//!   and IMU services; it holds no publisher on the command or reset services (both allow
//!   one publisher, the supervisor's and the operator tool's: a test takes those slots while a
//!   monitor runs). That is this crate's code, not the OS: iceoryx2 0.10 has no read-only
//!   subscriber (every subscriber has read-write access to a service's dynamic config) and no
//!   group permissions, so a second Unix user cannot be given read access alone. Run the
//!   monitor as the supervisor's user; a hostile local process of that user is outside what
//!   iceoryx2 can stop.
//! - **Not the supervisor's timing.** The monitor is another process; the supervisor's
//!   publishers use safe overflow (a subscriber that lags loses its oldest samples, the
//!   publisher never waits), so a slow or stopped monitor cannot delay a tick.
//! - **Not the monitor's own loop.** Viewers are served by the SDK's server threads; each has
//!   a bounded backlog that drops its oldest messages when the viewer is slow. The server
//!   advertises no capability: viewers cannot publish, call services or set parameters; their
//!   only messages are subscribe and unsubscribe.

#![forbid(unsafe_code)]

pub mod viewer;

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use thiserror::Error;
use tipguard_blackbox::{Record, topic_schemas};
use tipguard_ipc::{Endpoint, NodeError, ReceiveError, ServiceNames, Subscriber, SubscriberError};
use tipguard_wire::auth::{MacKey, STATUS_KEY_FILE, source, verify};
use tipguard_wire::{ImuSample, SafetyCommand, SupervisorStatus};

/// Where to serve and what.
#[derive(Debug, Clone, PartialEq)]
pub struct MonitorOptions {
    /// The supervisor's services.
    pub services: ServiceNames,
    /// The address to listen on (`127.0.0.1` for this machine only, `0.0.0.0` for a ground
    /// station on the network).
    pub host: String,
    /// The port (0: any free one; Foxglove's default is 8765).
    pub port: u16,
    /// Also serve every IMU sample (at the IMU rate; status and commands only otherwise).
    pub imu: bool,
    /// Messages queued per viewer before the oldest are dropped.
    pub backlog: usize,
    /// The key directory (issue 34): statuses are verified under its status key, and one
    /// whose MAC fails is not served but counted. `None`: statuses served unverified.
    pub keys: Option<std::path::PathBuf>,
}

impl MonitorOptions {
    /// Status and commands of the default services on `127.0.0.1:8765`.
    pub fn new(services: ServiceNames) -> MonitorOptions {
        MonitorOptions {
            services,
            host: "127.0.0.1".to_owned(),
            port: 8765,
            imu: false,
            backlog: 1024,
            keys: None,
        }
    }
}

/// Why the monitor could not start or stopped.
#[derive(Debug, Error)]
pub enum MonitorError {
    /// The iceoryx2 node could not be created.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// A subscriber could not be created.
    #[error(transparent)]
    Subscriber(#[from] SubscriberError),
    /// Receiving failed.
    #[error(transparent)]
    Receive(#[from] ReceiveError),
    /// `--keys`: the status key is missing, open to every user or not a key.
    #[error("--keys: {0}")]
    Key(#[from] tipguard_wire::auth::KeyError),
    /// The WebSocket server could not start (the port taken, the address invalid).
    #[error("the Foxglove WebSocket server on {host}:{port}: {message}")]
    Server {
        /// The address.
        host: String,
        /// The port.
        port: u16,
        /// Why.
        message: String,
    },
}

/// What the monitor forwarded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Forwarded {
    /// Statuses.
    pub statuses: u64,
    /// Commands.
    pub commands: u64,
    /// IMU samples.
    pub imu: u64,
    /// Statuses not served: their MAC failed under the status key (issue 34).
    pub unauthenticated: u64,
}

/// One served topic.
struct Served {
    channel: Arc<RawChannel>,
}

impl Served {
    fn log(&self, record: Record, log_time: u64) {
        // The wire's structs always encode; a failure would be a bug, not input.
        if let Ok(data) = record.to_json() {
            self.channel
                .log_with_meta(&data, PartialMetadata::with_log_time(log_time));
        }
    }
}

/// Runs the monitor until `shutdown` is set: serves the channels, calls `ready` with the port
/// it listens on, then forwards every status and command (and IMU sample) as it arrives.
///
/// # Errors
/// [`MonitorError`]: the server or a subscriber could not start, or receiving failed.
pub fn run(
    options: &MonitorOptions,
    shutdown: &AtomicBool,
    ready: impl FnOnce(u16),
) -> Result<Forwarded, MonitorError> {
    let server_error = |message: String| MonitorError::Server {
        host: options.host.clone(),
        port: options.port,
        message,
    };
    // A context of its own: the channels reach this server only.
    let context = Context::new();
    let schemas: BTreeMap<&str, (&str, serde_json::Value)> = topic_schemas()
        .into_iter()
        .map(|(topic, title, schema)| (topic, (title, schema)))
        .collect();
    let serve = |topic: &str| -> Result<Served, MonitorError> {
        let (title, schema) = &schemas[topic];
        let channel = ChannelBuilder::new(topic)
            .context(&context)
            .message_encoding("json")
            .schema(Schema::new(
                *title,
                "jsonschema",
                serde_json::to_vec(schema).unwrap_or_default(),
            ))
            .build_raw()
            .map_err(|e| server_error(e.to_string()))?;
        Ok(Served { channel })
    };
    let status_channel = serve("/tipguard/status")?;
    let command_channel = serve("/tipguard/command")?;
    let imu_channel = options.imu.then(|| serve("/tipguard/imu")).transpose()?;

    let status_key = options
        .keys
        .as_ref()
        .map(|dir| MacKey::load(&dir.join(STATUS_KEY_FILE)))
        .transpose()?;
    let endpoint = Endpoint::new("tipguard-monitor", options.services.clone())?;
    let statuses = endpoint.subscriber::<SupervisorStatus>()?;
    let commands = endpoint.subscriber::<SafetyCommand>()?;
    let imu = options
        .imu
        .then(|| endpoint.subscriber::<ImuSample>())
        .transpose()?;

    let server = WebSocketServer::new()
        .name("tipguard-monitor")
        .bind(options.host.clone(), options.port)
        .context(&context)
        .message_backlog_size(options.backlog)
        .start_blocking()
        .map_err(|e| server_error(e.to_string()))?;
    tracing::info!(
        port = server.port(),
        host = %options.host,
        status = %options.services.status,
        command = %options.services.command,
        imu = options.imu,
        "serving the Foxglove WebSocket protocol (foxglove.sdk.v1)"
    );
    ready(server.port());

    let offset = WallClock::measure();
    let mut forwarded = Forwarded::default();
    let mut driver: Option<u128> = None;
    while !shutdown.load(Ordering::Relaxed) {
        let mut any = false;
        any |= drain(&statuses, |s: &SupervisorStatus| {
            // A status a viewer trusts is the supervisor's: one whose MAC fails is not served.
            if let Some(key) = &status_key
                && verify(s, key, source::SUPERVISOR).is_err()
            {
                forwarded.unauthenticated += 1;
                return;
            }
            forwarded.statuses += 1;
            status_channel.log(Record::Status(*s), offset.wall(s.stamp_ns));
        })?;
        any |= drain(&commands, |c: &SafetyCommand| {
            forwarded.commands += 1;
            command_channel.log(Record::Command(*c), offset.wall(c.stamp_ns));
        })?;
        if let (Some(imu), Some(channel)) = (&imu, &imu_channel) {
            while let Some(sample) = imu.receive()? {
                let origin = sample.origin().value();
                let value = *sample;
                drop(sample);
                let received_ns = tipguard_ipc::monotonic_ns();
                forwarded.imu += 1;
                any = true;
                let record = Record::Imu {
                    sample: value,
                    received_ns,
                    foreign: *driver.get_or_insert(origin) != origin,
                };
                channel.log(record, offset.wall(received_ns));
            }
        }
        if !any {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    server.stop().wait_blocking();
    Ok(forwarded)
}

/// Takes every queued message of `subscriber` to `each`; whether there was one.
fn drain<T: tipguard_ipc::Topic + Copy>(
    subscriber: &Subscriber<T>,
    mut each: impl FnMut(&T),
) -> Result<bool, ReceiveError> {
    let mut any = false;
    while let Some(sample) = subscriber.receive()? {
        let value: T = *sample;
        drop(sample);
        each(&value);
        any = true;
    }
    Ok(any)
}

/// The wall clock's lead over CLOCK_MONOTONIC, measured once.
struct WallClock {
    offset_ns: i128,
}

impl WallClock {
    fn measure() -> WallClock {
        let mono = tipguard_ipc::monotonic_ns();
        let wall = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as i128);
        WallClock {
            offset_ns: wall - i128::from(mono),
        }
    }

    /// The wall-clock time (ns since the Unix epoch) of a CLOCK_MONOTONIC stamp.
    fn wall(&self, monotonic_ns: u64) -> u64 {
        u64::try_from(i128::from(monotonic_ns) + self.offset_ns).unwrap_or(0)
    }
}
