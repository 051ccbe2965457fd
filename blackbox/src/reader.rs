//! The reader: every message of a black-box file that can be trusted, and what it could not.

use std::collections::BTreeMap;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use mcap::sans_io::{LinearReadEvent, LinearReaderOptions};

use crate::TOPICS;
use crate::recorder::{Record, RecordError};

/// The longest record the reader accepts (bytes): a chunk is 1 MiB plus one message; this is
/// far past it and far below a length that could exhaust memory.
const RECORD_LENGTH_LIMIT: usize = 64 << 20;

/// What [`recover`] read from one file.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Recovered {
    /// The file.
    pub path: PathBuf,
    /// Messages read, per topic.
    pub messages: BTreeMap<String, u64>,
    /// The messages' payloads per topic, in file order (JSON text).
    pub payloads: BTreeMap<String, Vec<String>>,
    /// The largest log time read (ns), 0 for none.
    pub last_log_time: u64,
    /// The smallest log time read (ns), 0 for none.
    pub first_log_time: u64,
    /// Whether the file ended as a finished MCAP does (footer and closing magic). `false`
    /// after a crash: the last chunk (at most one sync interval) is lost.
    pub complete: bool,
    /// Why reading stopped early, if it did: the first record that could not be read (a
    /// truncated or corrupt chunk). Everything before it is in `messages`.
    pub stopped: Option<String>,
}

impl Recovered {
    /// When the file was recorded, for a person: its first and last log times as UTC dates,
    /// and what the clock anchors say of the wall clock. `None` without an anchor (a file of
    /// an older tipguard, whose log times were monotonic).
    pub fn when(&self) -> Option<String> {
        let anchors: Vec<crate::ClockAnchor> = self
            .payloads
            .get(crate::TOPICS[5])?
            .iter()
            .filter_map(|p| serde_json::from_str(p).ok())
            .collect();
        if anchors.is_empty() {
            return None;
        }
        let unsynced = anchors.iter().filter(|a| !a.synchronised).count();
        let clock = if unsynced == 0 {
            "the wall clock synchronised at every anchor".to_owned()
        } else {
            format!(
                "the wall clock NOT synchronised at {unsynced} of {} anchors: the dates may be \
                 wrong (the payloads' monotonic stamps are not)",
                anchors.len()
            )
        };
        Some(format!(
            "recorded {} to {} UTC; {clock}",
            utc(self.first_log_time),
            utc(self.last_log_time)
        ))
    }

    /// Messages read on all topics.
    pub fn total(&self) -> u64 {
        self.messages.values().sum()
    }

    /// One line for a person: what was recovered, and whether anything was lost.
    pub fn describe(&self) -> String {
        let counts: Vec<String> = self
            .messages
            .iter()
            .map(|(topic, n)| format!("{topic} {n}"))
            .collect();
        let end = match (&self.stopped, self.complete) {
            (None, true) => "complete".to_owned(),
            (None, false) => "no footer (the recorder did not finish)".to_owned(),
            (Some(why), _) => {
                format!("stopped at an unreadable record ({why}); what follows it is lost")
            }
        };
        format!(
            "{}: {} messages ({}); {end}",
            self.path.display(),
            self.total(),
            if counts.is_empty() {
                "none".to_owned()
            } else {
                counts.join(", ")
            }
        )
    }
}

/// One message as read from a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawMessage {
    /// Its topic.
    pub topic: String,
    /// Its channel's schema name (`sensor_msgs/msg/Imu`, `tipguard.ImuSample`, ...).
    pub schema: String,
    /// Its channel's message encoding (`json` for tipguard's own, `cdr` for ROS 2's).
    pub encoding: String,
    /// Its log time (ns since the Unix epoch in a tipguard black box; a ROS 2 bag's receipt).
    pub log_time: u64,
    /// Its payload (JSON, or CDR).
    pub data: Vec<u8>,
}

impl RawMessage {
    /// The typed record, `Ok(None)` for the recorder's own topic or one this build does not
    /// know.
    ///
    /// # Errors
    /// The payload does not have its topic's shape; the message names the topic.
    pub fn record(&self) -> Result<Option<Record>, String> {
        let Some(index) = TOPICS.iter().position(|t| *t == self.topic) else {
            return Ok(None);
        };
        Record::from_json(index, &self.data).map_err(|e| {
            format!(
                "a {} message at log time {} ns: {e}",
                self.topic, self.log_time
            )
        })
    }

    /// On the recorder's own topic, the count of records dropped before they reached it.
    pub fn records_dropped(&self) -> Option<u64> {
        (self.topic == TOPICS[4])
            .then(|| serde_json::from_slice::<serde_json::Value>(&self.data).ok())
            .flatten()
            .and_then(|v| v["records_dropped"].as_u64())
    }
}

/// The messages of one file in file order, each chunk's only once its CRC checked out, up to
/// the first record that cannot be read (what a crash or damage leaves): then iteration ends
/// and [`Messages::stopped`] says why. Memory is bounded by one chunk, not the file.
pub struct Messages {
    inner: mcap::io::MessageReader<BufReader<std::fs::File>>,
    stopped: Option<String>,
}

impl Messages {
    /// Opens `path`.
    ///
    /// # Errors
    /// [`RecordError::Io`] when the file cannot be opened.
    pub fn open(path: &Path) -> Result<Messages, RecordError> {
        let file = std::fs::File::open(path).map_err(|source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Messages {
            inner: mcap::io::MessageReader::new_with_options(BufReader::new(file), options()),
            stopped: None,
        })
    }

    /// Why reading stopped before the end, once iteration has ended early.
    pub fn stopped(&self) -> Option<&str> {
        self.stopped.as_deref()
    }
}

impl Iterator for Messages {
    type Item = RawMessage;

    fn next(&mut self) -> Option<RawMessage> {
        match self.inner.next()? {
            Ok(message) => Some(RawMessage {
                topic: message.channel.topic.clone(),
                schema: message
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                encoding: message.channel.message_encoding.clone(),
                log_time: message.log_time,
                data: message.data.into_owned(),
            }),
            Err(error) => {
                self.stopped = Some(error.to_string());
                None
            }
        }
    }
}

/// The reader's options: a chunk's messages only once its CRC checked out (prevalidate), no
/// closing magic required (a crash leaves none), and a bound on any one record's length, so a
/// corrupt length field is an error, not a huge allocation.
fn options() -> LinearReaderOptions {
    let mut options = LinearReaderOptions::default()
        .with_skip_end_magic(true)
        .with_prevalidate_chunk_crcs(true);
    options.record_length_limit = Some(RECORD_LENGTH_LIMIT);
    options
}

/// The file's `tipguard` metadata record (model, policy, run id, file index, ...), which the
/// recorder writes at the start of every file; `None` if the file has none readable.
///
/// # Errors
/// [`RecordError::Io`] when the file cannot be opened or read.
pub fn metadata(path: &Path) -> Result<Option<BTreeMap<String, String>>, RecordError> {
    use std::io::Read;
    let io = |source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut file = BufReader::new(std::fs::File::open(path).map_err(io)?);
    let mut reader = mcap::sans_io::LinearReader::new_with_options(options());
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let read = file.read(reader.insert(need)).map_err(io)?;
                reader.notify_read(read);
            }
            Ok(LinearReadEvent::Record { data, opcode }) => {
                if let Ok(mcap::records::Record::Metadata(m)) = mcap::parse_record(opcode, data)
                    && m.name == "tipguard"
                {
                    return Ok(Some(m.metadata));
                }
            }
            Err(_) => return Ok(None),
        }
    }
    Ok(None)
}

/// Reads every message of `path` up to the first record that cannot be read, checking each
/// chunk's CRC, without requiring the footer a crash leaves out. Never panics on a damaged
/// file: the damage is in [`Recovered::stopped`].
///
/// # Errors
/// [`RecordError::Io`] when the file cannot be opened.
pub fn recover(path: &Path) -> Result<Recovered, RecordError> {
    let mut out = Recovered {
        path: path.to_path_buf(),
        ..Recovered::default()
    };
    let mut messages = Messages::open(path)?;
    for message in messages.by_ref() {
        *out.messages.entry(message.topic.clone()).or_insert(0) += 1;
        out.last_log_time = out.last_log_time.max(message.log_time);
        out.first_log_time = if out.first_log_time == 0 {
            message.log_time
        } else {
            out.first_log_time.min(message.log_time)
        };
        out.payloads
            .entry(message.topic)
            .or_default()
            .push(String::from_utf8_lossy(&message.data).into_owned());
    }
    out.stopped = messages.stopped().map(str::to_owned);
    if out.stopped.is_none() {
        out.complete = ends_like_a_finished_file(path);
    }
    Ok(out)
}

/// `ns` since the Unix epoch as `YYYY-MM-DD hh:mm:ss.mmm` (UTC; the proleptic Gregorian
/// calendar, days from civil by H. Hinnant's algorithm).
fn utc(ns: u64) -> String {
    let secs = ns / 1_000_000_000;
    let ms = (ns / 1_000_000) % 1000;
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02}.{ms:03}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// The closing magic of a finished MCAP file is its last 8 bytes.
fn ends_like_a_finished_file(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut file) = std::fs::File::open(path) else {
        return false;
    };
    let mut tail = [0u8; 8];
    file.seek(SeekFrom::End(-8)).is_ok()
        && file.read_exact(&mut tail).is_ok()
        && tail[..] == *mcap::MAGIC
}

#[cfg(test)]
mod tests {
    use super::utc;

    #[test]
    fn utc_dates_are_the_calendars() {
        assert_eq!(utc(0), "1970-01-01 00:00:00.000");
        assert_eq!(utc(1_798_070_400_000_000_000), "2026-12-24 00:00:00.000");
        assert_eq!(utc(951_782_400_123_000_000), "2000-02-29 00:00:00.123");
        assert_eq!(utc(4_107_542_399_999_000_000), "2100-02-28 23:59:59.999");
    }
}
