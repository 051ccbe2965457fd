//! The writer: one MCAP segment at a time, rotated by size and age, synced on a cadence.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use mcap::records::MessageHeader;
use mcap::{WriteOptions, Writer};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use thiserror::Error;
use tipguard_wire::{ImuSample, ResetRequest, SafetyCommand, SupervisorStatus};

use crate::{FILE_PREFIX, TOPICS, schema_of};

/// How often the file is `fdatasync`ed ([`Recorder::sync_if_due`]): with the logger's 20 ms
/// drain before it, at most 100 ms of recorded data is at risk in a power cut.
///
/// A kill -9 loses less: the logger closes and writes the open chunk at every drain
/// ([`Recorder::flush`]), so what a killed process takes with it is one drain of the log queue
/// and one of the open chunk (about 40 ms, plus any stall of the logger thread).
pub const SYNC_INTERVAL: Duration = Duration::from_millis(80);

/// One thing to record, as the tick thread hands it over (`Copy`, no allocation).
// A status is 312 bytes, a sample 48: boxing the large variant would allocate on the tick
// thread, and the queue's slots are preallocated at the largest size anyway.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Record {
    /// An IMU sample taken from the queue, at `received_ns` (host CLOCK_MONOTONIC).
    Imu {
        /// The sample as received.
        sample: ImuSample,
        /// When the supervisor took it.
        received_ns: u64,
        /// It came from another publisher than the IMU driver pinned at the first sample
        /// (rejected, the rover stops): the replay needs to know.
        foreign: bool,
    },
    /// A command published.
    Command(SafetyCommand),
    /// A status published.
    Status(SupervisorStatus),
    /// An operator reset request taken, at `received_ns`.
    Reset {
        /// The request as received.
        request: ResetRequest,
        /// When the supervisor took it.
        received_ns: u64,
        /// Its black channel failed (issue 34: refused `unauthenticated`, nothing judged); the
        /// replay has no keys and needs to know.
        forged: bool,
    },
}

impl Record {
    /// The index of its topic in [`TOPICS`].
    pub fn topic_index(&self) -> usize {
        match self {
            Record::Imu { .. } => 0,
            Record::Command(_) => 1,
            Record::Status(_) => 2,
            Record::Reset { .. } => 3,
        }
    }

    /// Its MCAP log time: the receive time of what came in, the stamp of what went out.
    pub fn log_time(&self) -> u64 {
        match self {
            Record::Imu { received_ns, .. } | Record::Reset { received_ns, .. } => *received_ns,
            Record::Command(c) => c.stamp_ns,
            Record::Status(s) => s.stamp_ns,
        }
    }

    /// Its JSON form: the wire struct's fields, plus `received_ns` (and `foreign` for a
    /// sample) for what came in. JSON has no NaN or infinity: a non-finite float is written
    /// as `null` ([`Record::from_json`] reads it back as NaN in a sample, as infinity in a
    /// command or status).
    pub fn to_json(self) -> serde_json::Result<Vec<u8>> {
        match self {
            Record::Imu {
                sample,
                received_ns,
                foreign,
            } => serde_json::to_vec(&ImuJson {
                sample: sample.into(),
                received_ns,
                foreign,
            }),
            Record::Command(c) => serde_json::to_vec(&c),
            Record::Status(s) => serde_json::to_vec(&s),
            Record::Reset {
                request,
                received_ns,
                forged,
            } => serde_json::to_vec(&ResetJson {
                request,
                received_ns,
                forged,
            }),
        }
    }

    /// The record of topic `topic_index` ([`crate::TOPICS`]) whose JSON form is `data`, as
    /// [`Record::to_json`] wrote it; `None` for the recorder's own topic, which is no
    /// [`Record`]. A `null` IMU value (non-finite when recorded) reads back as NaN: the sample
    /// guard rejects every non-finite value alike, so the tick decides the same.
    ///
    /// # Errors
    /// The JSON does not have the topic's shape.
    pub fn from_json(topic_index: usize, data: &[u8]) -> serde_json::Result<Option<Record>> {
        Ok(Some(match topic_index {
            0 => {
                let imu: ImuJson = serde_json::from_slice(data)?;
                Record::Imu {
                    sample: imu.sample.into(),
                    received_ns: imu.received_ns,
                    foreign: imu.foreign,
                }
            }
            1 => Record::Command(serde_json::from_slice(&nulls_to_infinity(data)?)?),
            2 => Record::Status(serde_json::from_slice(&nulls_to_infinity(data)?)?),
            3 => {
                let reset: ResetJson = serde_json::from_slice(data)?;
                Record::Reset {
                    request: reset.request,
                    received_ns: reset.received_ns,
                    forged: reset.forged,
                }
            }
            _ => return Ok(None),
        }))
    }
}

/// A sample's JSON form: the wire fields with `null` for a non-finite value.
#[derive(Serialize, Deserialize)]
struct SampleJson {
    seq: u64,
    stamp_ns: u64,
    values: [Option<f32>; tipguard_wire::AXES],
}

impl From<ImuSample> for SampleJson {
    fn from(s: ImuSample) -> SampleJson {
        SampleJson {
            seq: s.seq,
            stamp_ns: s.stamp_ns,
            values: s.values.map(|v| v.is_finite().then_some(v)),
        }
    }
}

impl From<SampleJson> for ImuSample {
    fn from(s: SampleJson) -> ImuSample {
        ImuSample {
            seq: s.seq,
            stamp_ns: s.stamp_ns,
            values: s.values.map(|v| v.unwrap_or(f32::NAN)),
        }
    }
}

#[derive(Serialize, Deserialize)]
struct ImuJson {
    #[serde(flatten)]
    sample: SampleJson,
    received_ns: u64,
    // Files from before the flag have none: every sample then was the driver's or unknown.
    #[serde(default)]
    foreign: bool,
}

#[derive(Serialize, Deserialize)]
struct ResetJson {
    #[serde(flatten)]
    request: ResetRequest,
    received_ns: u64,
    /// Absent in recordings made before the black channel: none was forged then.
    #[serde(default)]
    forged: bool,
}

/// A command's or status's JSON with every `null` (a float non-finite when written, an
/// overflowed MSE) as a number past `f32`'s range, which reads back as infinity: non-finite as
/// it was (JSON kept neither its sign nor whether it was NaN). Their floats are plain `f32`s,
/// which serde cannot read from `null`.
fn nulls_to_infinity(data: &[u8]) -> serde_json::Result<Vec<u8>> {
    fn walk(v: &mut Value) {
        match v {
            Value::Null => *v = Value::from(1.0e39_f64),
            Value::Array(items) => items.iter_mut().for_each(walk),
            Value::Object(fields) => fields.values_mut().for_each(walk),
            _ => {}
        }
    }
    let mut value: Value = serde_json::from_slice(data)?;
    walk(&mut value);
    serde_json::to_vec(&value)
}

/// One reading of the host's clocks, taken back to back: what turns the monotonic times the
/// supervisor works in into wall-clock times a person (and Foxglove, and ROS 2 tools) reads.
/// Written on `/tipguard/clock` at each file's start, when the wall clock moved against the
/// monotonic one (an NTP or GPS step, more than `ANCHOR_STEP_NS`), and every
/// `ANCHOR_INTERVAL`; a file stays readable across a step and on a board that booted in 1970.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClockAnchor {
    /// CLOCK_MONOTONIC, ns (the clock of every stamp in the payloads).
    pub monotonic_ns: u64,
    /// CLOCK_REALTIME, ns since the Unix epoch (the clock of `log_time` and `publish_time`).
    pub realtime_ns: u64,
    /// Whether the kernel says the wall clock is synchronised (adjtimex: not `STA_UNSYNC`);
    /// `false` also when it cannot say.
    pub synchronised: bool,
    /// The kernel's maximum error of the wall clock (adjtimex `maxerror`), us; -1 unknown.
    pub max_error_us: i64,
}

impl ClockAnchor {
    /// `monotonic_ns` in wall-clock time by this anchor (ns since the Unix epoch; 0 before it).
    pub fn wall_ns(&self, monotonic_ns: u64) -> u64 {
        let wall =
            i128::from(monotonic_ns) + i128::from(self.realtime_ns) - i128::from(self.monotonic_ns);
        u64::try_from(wall.max(0)).unwrap_or(u64::MAX)
    }

    /// How far the wall clock moved against the monotonic one from `other` to `self` (ns).
    fn step_ns(&self, other: &ClockAnchor) -> u64 {
        let offset = |a: &ClockAnchor| i128::from(a.realtime_ns) - i128::from(a.monotonic_ns);
        u64::try_from((offset(self) - offset(other)).unsigned_abs()).unwrap_or(u64::MAX)
    }
}

/// Reads the host's clocks now (the supervisor's `rt::clock_anchor`; a test's own).
pub type ClockSource = fn() -> ClockAnchor;

/// A wall-clock move against the monotonic clock beyond which a new anchor is written: 1 ms.
pub const ANCHOR_STEP_NS: u64 = 1_000_000;
/// An anchor at least this often, stepped or not.
pub const ANCHOR_INTERVAL: Duration = Duration::from_secs(10);

/// The recorder's own message on `/tipguard/blackbox`.
#[derive(Debug, Clone, Copy, Serialize)]
struct RecorderNote {
    /// Records dropped since start because the queue to the recorder was full.
    records_dropped: u64,
}

/// Where and how much to record.
#[derive(Debug, Clone, PartialEq)]
pub struct RecorderConfig {
    /// The directory (created if missing).
    pub dir: PathBuf,
    /// A file is closed and the next begun past this size (bytes).
    pub max_file_bytes: u64,
    /// ... or past this age.
    pub max_file_age: Duration,
    /// The newest this many `tipguard-*.mcap` files in `dir` are kept; older ones are deleted
    /// at each rotation (at least 1).
    pub keep_files: usize,
}

impl RecorderConfig {
    /// 256 MiB or 10 minutes a file, 20 files kept.
    pub fn new(dir: PathBuf) -> RecorderConfig {
        RecorderConfig {
            dir,
            max_file_bytes: 256 << 20,
            max_file_age: Duration::from_secs(600),
            keep_files: 20,
        }
    }
}

/// Recording failed; the message names the file.
#[derive(Debug, Error)]
pub enum RecordError {
    /// A file or the directory could not be created, written or synced.
    #[error("black box {}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The MCAP writer refused.
    #[error("black box {}: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// Why.
        source: mcap::McapError,
    },
    /// A message could not be encoded (not expected for the wire's plain structs).
    #[error("black box {}: cannot encode a message: {source}", path.display())]
    Encode {
        /// The file.
        path: PathBuf,
        /// Why.
        source: serde_json::Error,
    },
}

/// One open file.
struct Segment {
    writer: Writer<BufWriter<File>>,
    /// The same file, for `sync_data` (the writer owns the buffered handle).
    file: File,
    path: PathBuf,
    opened: Instant,
    channels: [u16; TOPICS.len()],
    /// The ROS 2 IMU channel ([`crate::ros2::ROS_IMU_TOPIC`]).
    ros_imu: u16,
    sequence: u32,
}

/// The black-box writer. Runs on the supervisor's logger thread, never on the tick thread.
pub struct Recorder {
    config: RecorderConfig,
    run_id: u64,
    metadata: BTreeMap<String, String>,
    segment: Option<Segment>,
    index: u32,
    last_sync: Instant,
    clock: ClockSource,
    /// The anchor the log times are converted with, and when it was last written.
    anchor: ClockAnchor,
    anchor_written: Instant,
    dropped_written: u64,
    written: u64,
    /// `written` at the last flush or sync.
    flushed: u64,
    files: Vec<PathBuf>,
}

impl Recorder {
    /// Creates `config.dir` if needed and opens the first file; `metadata` (model, policy
    /// hash, ...) goes into every file's `tipguard` metadata record.
    ///
    /// # Errors
    /// [`RecordError`] naming the directory or file.
    pub fn create(
        config: RecorderConfig,
        run_id: u64,
        metadata: BTreeMap<String, String>,
        clock: ClockSource,
    ) -> Result<Recorder, RecordError> {
        std::fs::create_dir_all(&config.dir).map_err(|source| RecordError::Io {
            path: config.dir.clone(),
            source,
        })?;
        let mut recorder = Recorder {
            config,
            run_id,
            metadata,
            segment: None,
            index: 0,
            last_sync: Instant::now(),
            clock,
            anchor: clock(),
            anchor_written: Instant::now(),
            dropped_written: 0,
            written: 0,
            flushed: 0,
            files: Vec::new(),
        };
        recorder.open_segment()?;
        Ok(recorder)
    }

    /// The files written so far, oldest first (deleted ones included).
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// Messages written so far.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// Writes one record.
    ///
    /// # Errors
    /// [`RecordError`] naming the file.
    pub fn write(&mut self, record: &Record) -> Result<(), RecordError> {
        let data = record.to_json().map_err(|source| RecordError::Encode {
            path: self.path(),
            source,
        })?;
        self.write_raw(record.topic_index(), record.log_time(), &data)?;
        if let Record::Imu {
            sample,
            received_ns,
            ..
        } = record
        {
            // The same sample for ROS 2 tools, stamped with its sensor time on the wall clock.
            let cdr = crate::ros2::imu_cdr(sample, self.anchor.wall_ns(sample.stamp_ns));
            let channel = self.segment.as_ref().map_or(0, |s| s.ros_imu);
            self.write_on(channel, *received_ns, &cdr)?;
        }
        Ok(())
    }

    /// Records the count of records dropped before they reached the recorder, when it grew.
    ///
    /// # Errors
    /// [`RecordError`] naming the file.
    pub fn note_dropped(&mut self, total: u64, at_ns: u64) -> Result<(), RecordError> {
        if total == self.dropped_written {
            return Ok(());
        }
        self.dropped_written = total;
        let data = serde_json::to_vec(&RecorderNote {
            records_dropped: total,
        })
        .map_err(|source| RecordError::Encode {
            path: self.path(),
            source,
        })?;
        self.write_raw(4, at_ns, &data)
    }

    /// Closes the open chunk and writes it to the kernel, whatever was written.
    fn flush_open_chunk(&mut self) -> Result<(), RecordError> {
        let Some(segment) = self.segment.as_mut() else {
            return Ok(());
        };
        segment.writer.flush().map_err(|source| RecordError::Mcap {
            path: segment.path.clone(),
            source,
        })
    }

    /// Closes the open chunk and writes it to the kernel, when anything was written since the
    /// last flush: from here on a kill -9 of the process cannot lose it (a power cut still can,
    /// until [`Recorder::sync_if_due`]).
    ///
    /// # Errors
    /// [`RecordError`] naming the file.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        if self.written == self.flushed {
            return Ok(());
        }
        self.flushed = self.written;
        self.flush_open_chunk()
    }

    /// Every [`SYNC_INTERVAL`]: closes the open chunk, writes it and `fdatasync`s the file;
    /// then rotates when the file is past its size or age.
    ///
    /// # Errors
    /// [`RecordError`] naming the file.
    pub fn sync_if_due(&mut self) -> Result<(), RecordError> {
        if self.last_sync.elapsed() < SYNC_INTERVAL {
            return Ok(());
        }
        self.sync()
    }

    /// [`Recorder::sync_if_due`], now.
    ///
    /// # Errors
    /// [`RecordError`] naming the file.
    pub fn sync(&mut self) -> Result<(), RecordError> {
        self.last_sync = Instant::now();
        let now = (self.clock)();
        if now.step_ns(&self.anchor) > ANCHOR_STEP_NS
            || self.anchor_written.elapsed() >= ANCHOR_INTERVAL
        {
            self.anchor = now;
            self.write_anchor()?;
        }
        self.flushed = self.written;
        let Some(segment) = self.segment.as_mut() else {
            return Ok(());
        };
        let path = segment.path.clone();
        segment.writer.flush().map_err(|source| RecordError::Mcap {
            path: path.clone(),
            source,
        })?;
        segment.file.sync_data().map_err(|source| RecordError::Io {
            path: path.clone(),
            source,
        })?;
        let len = segment
            .file
            .metadata()
            .map_err(|source| RecordError::Io {
                path: path.clone(),
                source,
            })?
            .len();
        if len >= self.config.max_file_bytes || segment.opened.elapsed() >= self.config.max_file_age
        {
            self.close_segment()?;
            self.open_segment()?;
        }
        Ok(())
    }

    /// Finishes the open file (its summary and footer, synced) and returns every file written.
    ///
    /// # Errors
    /// [`RecordError`] naming the file.
    pub fn finish(mut self) -> Result<Vec<PathBuf>, RecordError> {
        self.close_segment()?;
        Ok(std::mem::take(&mut self.files))
    }

    fn path(&self) -> PathBuf {
        self.segment
            .as_ref()
            .map_or_else(|| self.config.dir.clone(), |s| s.path.clone())
    }

    /// Writes the current anchor on `/tipguard/clock`.
    fn write_anchor(&mut self) -> Result<(), RecordError> {
        self.anchor_written = Instant::now();
        let data = serde_json::to_vec(&self.anchor).map_err(|source| RecordError::Encode {
            path: self.path(),
            source,
        })?;
        self.write_raw(5, self.anchor.monotonic_ns, &data)
    }

    /// Writes one message; `monotonic_ns` is the record's time on the host's monotonic clock,
    /// written as wall-clock time by the current anchor.
    fn write_raw(
        &mut self,
        topic: usize,
        monotonic_ns: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let channel = self.segment.as_ref().map_or(0, |s| s.channels[topic]);
        self.write_on(channel, monotonic_ns, data)
    }

    /// Writes one message on `channel_id`, at `monotonic_ns` as wall-clock time.
    fn write_on(
        &mut self,
        channel_id: u16,
        monotonic_ns: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let log_time = self.anchor.wall_ns(monotonic_ns);
        let Some(segment) = self.segment.as_mut() else {
            return Ok(());
        };
        segment.sequence = segment.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id,
            sequence: segment.sequence,
            log_time,
            publish_time: log_time,
        };
        segment
            .writer
            .write_to_known_channel(&header, data)
            .map_err(|source| RecordError::Mcap {
                path: segment.path.clone(),
                source,
            })?;
        self.written += 1;
        Ok(())
    }

    fn open_segment(&mut self) -> Result<(), RecordError> {
        let unix_s = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let name = format!(
            "{FILE_PREFIX}{unix_s:012}-{:016x}-{:05}.mcap",
            self.run_id, self.index
        );
        self.index += 1;
        let path = self.config.dir.join(name);
        let io = |source| RecordError::Io {
            path: path.clone(),
            source,
        };
        let file = File::create_new(&path).map_err(io)?;
        let sync_handle = file.try_clone().map_err(io)?;
        let mcap = |source| RecordError::Mcap {
            path: path.clone(),
            source,
        };
        let options = WriteOptions::new()
            .compression(None)
            .profile("tipguard")
            .chunk_size(Some(1 << 20))
            .calculate_chunk_crcs(true);
        let mut writer = options.create(BufWriter::new(file)).map_err(mcap)?;
        let mut channels = [0u16; TOPICS.len()];
        for ((channel, topic), (title, example)) in channels.iter_mut().zip(TOPICS).zip(examples())
        {
            *channel = add_json_channel(&mut writer, topic, title, &example, &path)?;
        }
        let ros_schema = writer
            .add_schema(
                crate::ros2::IMU_SCHEMA_NAME,
                "ros2msg",
                crate::ros2::IMU_MSG_DEFINITION.as_bytes(),
            )
            .map_err(mcap)?;
        let ros_imu = writer
            .add_channel(
                ros_schema,
                crate::ros2::ROS_IMU_TOPIC,
                "cdr",
                &BTreeMap::new(),
            )
            .map_err(mcap)?;
        let mut metadata = self.metadata.clone();
        metadata.insert("run_id".to_owned(), format!("{:016x}", self.run_id));
        metadata.insert("file_index".to_owned(), (self.index - 1).to_string());
        metadata.insert("file_opened_unix_s".to_owned(), unix_s.to_string());
        metadata.insert(
            "time_base".to_owned(),
            "log_time and publish_time: wall-clock time (CLOCK_REALTIME, ns since the Unix \
             epoch), the record's monotonic time converted by the latest /tipguard/clock anchor; \
             every stamp in a payload: the supervisor host's CLOCK_MONOTONIC, ns"
                .to_owned(),
        );
        writer
            .write_metadata(&mcap::records::Metadata {
                name: "tipguard".to_owned(),
                metadata,
            })
            .map_err(mcap)?;
        self.segment = Some(Segment {
            writer,
            file: sync_handle,
            path: path.clone(),
            opened: Instant::now(),
            channels,
            ros_imu,
            sequence: 0,
        });
        self.files.push(path);
        // Each file's first message is its clock anchor: the file is read on its own. The
        // schemas, channels and anchor open the first chunk: it is written out now, so that a
        // crash before the first sync still leaves a file whose later chunks can be read.
        self.anchor = (self.clock)();
        self.write_anchor()?;
        self.flushed = self.written;
        self.flush_open_chunk()?;
        self.prune()
    }

    fn close_segment(&mut self) -> Result<(), RecordError> {
        let Some(mut segment) = self.segment.take() else {
            return Ok(());
        };
        let path = segment.path.clone();
        segment
            .writer
            .finish()
            .map_err(|source| RecordError::Mcap {
                path: path.clone(),
                source,
            })?;
        // finish() flushed through the buffer; make it durable.
        drop(segment.writer);
        segment
            .file
            .sync_data()
            .map_err(|source| RecordError::Io { path, source })
    }

    /// Deletes the oldest `tipguard-*.mcap` files in the directory beyond `keep_files`.
    fn prune(&mut self) -> Result<(), RecordError> {
        let dir = &self.config.dir;
        let entries = std::fs::read_dir(dir).map_err(|source| RecordError::Io {
            path: dir.clone(),
            source,
        })?;
        let mut ours: Vec<PathBuf> = entries
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| is_recording(p))
            .collect();
        // The names begin with fixed-width wall-clock seconds: name order is age order.
        ours.sort();
        let keep = self.config.keep_files.max(1);
        let excess = ours.len().saturating_sub(keep);
        for old in &ours[..excess] {
            std::fs::remove_file(old).map_err(|source| RecordError::Io {
                path: old.clone(),
                source,
            })?;
        }
        Ok(())
    }
}

/// Adds a JSON channel on `topic` whose JSON Schema, titled `title`, is that of `example`'s
/// shape, to the file at `path` being written; returns the channel's id.
pub(crate) fn add_json_channel<W: std::io::Write + std::io::Seek>(
    writer: &mut Writer<W>,
    topic: &str,
    title: &str,
    example: &Value,
    path: &Path,
) -> Result<u16, RecordError> {
    let mcap = |source| RecordError::Mcap {
        path: path.to_path_buf(),
        source,
    };
    let schema =
        serde_json::to_vec(&schema_of(title, example)).map_err(|source| RecordError::Encode {
            path: path.to_path_buf(),
            source,
        })?;
    let schema_id = writer
        .add_schema(title, "jsonschema", &schema)
        .map_err(mcap)?;
    writer
        .add_channel(schema_id, topic, "json", &BTreeMap::new())
        .map_err(mcap)
}

/// A file this crate writes.
fn is_recording(path: &Path) -> bool {
    path.file_name()
        .and_then(|n| n.to_str())
        .is_some_and(|n| n.starts_with(FILE_PREFIX) && n.ends_with(".mcap"))
}

/// Each topic of [`TOPICS`] with its schema's title and JSON Schema: what a recording's channels
/// declare, and what a live view ([`Record::to_json`] on the same messages) declares too, so one
/// Foxglove layout serves both.
pub fn topic_schemas() -> [(&'static str, &'static str, Value); TOPICS.len()] {
    let mut i = 0;
    examples().map(|(title, example)| {
        let topic = TOPICS[i];
        i += 1;
        (topic, title, schema_of(title, &example))
    })
}

/// An example value of each topic's message (their schema's shape), in [`TOPICS`] order.
fn examples() -> [(&'static str, Value); TOPICS.len()] {
    let imu = Record::Imu {
        sample: ImuSample::new(0, 0, [0.0; 3], [0.0; 3]),
        received_ns: 0,
        foreign: false,
    };
    let reset = Record::Reset {
        request: ResetRequest::new(1, 1, 1, 0),
        received_ns: 0,
        forged: false,
    };
    let command = Record::Command(SafetyCommand::stop(
        0,
        0,
        0,
        tipguard_wire::CommandKind::Sample,
        tipguard_wire::Cause::NONE,
    ));
    let status = Record::Status(SupervisorStatus::default());
    let json = |r: Record| {
        r.to_json()
            .ok()
            .and_then(|bytes| serde_json::from_slice(&bytes).ok())
            .unwrap_or(Value::Null)
    };
    [
        ("tipguard.ImuSample", json(imu)),
        ("tipguard.SafetyCommand", json(command)),
        ("tipguard.SupervisorStatus", json(status)),
        ("tipguard.ResetRequest", json(reset)),
        (
            "tipguard.BlackBox",
            serde_json::to_value(RecorderNote { records_dropped: 0 }).unwrap_or(Value::Null),
        ),
        (
            "tipguard.ClockAnchor",
            serde_json::to_value(ClockAnchor {
                monotonic_ns: 0,
                realtime_ns: 0,
                synchronised: false,
                max_error_us: 0,
            })
            .unwrap_or(Value::Null),
        ),
    ]
}
