//! The black box: what a supervisor run saw and said, as MCAP files a robotics team opens in
//! Foxglove (or any MCAP reader), and the reader that recovers what a crash left.
//!
//! # What is recorded
//! One channel per wire message, JSON-encoded with a JSON Schema (`jsonschema`, which
//! Foxglove renders and plots), the field names the wire's (`include/tipguard.h`):
//!
//! | topic | message | log time |
//! |---|---|---|
//! | `/tipguard/imu` | every IMU sample taken, with the host's receive time (`received_ns`) | receive time |
//! | `/tipguard/command` | every `SafetyCommand` published (level, cause, speed scale, ...) | its stamp |
//! | `/tipguard/status` | every `SupervisorStatus` (residuals, thresholds, tilt, margins, stage times, reset answers) | its stamp |
//! | `/tipguard/reset` | every operator `ResetRequest` taken, with its receive time | receive time |
//! | `/tipguard/blackbox` | the recorder's own: records dropped because the queue was full | when seen |
//! | `/tipguard/imu/data` | every IMU sample taken again, as ROS 2's `sensor_msgs/msg/Imu` (CDR, `ros2msg` schema; [`ros2`]) | receive time |
//! | `/tipguard/clock` | a [`ClockAnchor`]: CLOCK_MONOTONIC and CLOCK_REALTIME read together, and whether the wall clock is synchronised; first in every file, again when the wall clock steps and every 10 s | its wall-clock time |
//!
//! Log and publish times are wall-clock time (ns since the Unix epoch, issue 35): the record's
//! monotonic time converted by the latest anchor, so Foxglove and any MCAP tool show the real
//! date, and a file stays readable across an NTP or GPS step (a new anchor) and on a board
//! that booted in 1970 (its anchors say `synchronised: false`). Every stamp inside a payload
//! stays the supervisor host's CLOCK_MONOTONIC, the clock of every stamp on the wire: the
//! replay and the bit-exact check use those, never the log times.
//!
//! # Crash safety
//! Chunks are uncompressed and CRC'd (MCAP's chunk CRC32). Every [`SYNC_INTERVAL`] the
//! recorder closes the open chunk, writes it and `fdatasync`s the file, so a power cut loses at
//! most that much data (plus the log queue's drain interval), and a kill -9 loses at most the
//! open chunk: everything before it reads back ([`recover`]). Files rotate by size and age and
//! the oldest beyond a retention count are deleted.

#![forbid(unsafe_code)]

mod convert;
mod reader;
mod recorder;
mod reproduce;
pub mod ros2;
mod schema;

pub use convert::{
    ConvertError, ReadTrial, RecordingError, TRUTH_TOPIC, is_mcap, read_imu, read_recording,
    read_trial, write_trial,
};
pub use reader::{Messages, RawMessage, Recovered, metadata, recover};
pub use recorder::{
    ClockAnchor, ClockSource, Record, RecordError, Recorder, RecorderConfig, SYNC_INTERVAL,
    topic_schemas,
};
pub use reproduce::{ReproduceError, Reproduction, reproduce};
pub use schema::schema_of;

/// The topics, in the order of [`Record::topic_index`].
pub const TOPICS: [&str; 6] = [
    "/tipguard/imu",
    "/tipguard/command",
    "/tipguard/status",
    "/tipguard/reset",
    "/tipguard/blackbox",
    "/tipguard/clock",
];

/// The file names this crate writes: `tipguard-<unix seconds>-<run id>-<index>.mcap`.
pub const FILE_PREFIX: &str = "tipguard-";
