//! Trials between the project's CSV format and MCAP: a trial as an MCAP file Foxglove opens
//! (the IMU on `/tipguard/imu`, labels and ground truth on `/tipguard/truth`, the sidecar in
//! the metadata), and a black-box recording or such a file back as a trial.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::WriteOptions;
use mcap::records::MessageHeader;
use serde::{Deserialize, Serialize};
use thiserror::Error;
use tipguard_trials::{GroundTruth, ImuVector, Label, LoadError, Trial, TrialError, TrialMeta};
use tipguard_wire::ImuSample;

use crate::TOPICS;
use crate::reader::{Messages, metadata};
use crate::recorder::{Record, RecordError, add_json_channel};

/// The topic of a converted trial's labels and ground truth (one message per sample, at its
/// stamp); a supervisor's recording has none.
pub const TRUTH_TOPIC: &str = "/tipguard/truth";

/// The metadata key holding a converted trial's sidecar (JSON).
const TRIAL_META_KEY: &str = "trial_meta";

/// Why a conversion failed; each names the file.
#[derive(Debug, Error)]
pub enum ConvertError {
    /// Reading or writing the file failed.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// A message did not parse.
    #[error("{}: {problem}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// What was read does not make a trial.
    #[error("{}: {source}", path.display())]
    Trial {
        /// The file.
        path: PathBuf,
        /// Why.
        source: TrialError,
    },
}

/// Why a recording could not be read as a trial.
#[derive(Debug, Error)]
pub enum RecordingError {
    /// A CSV trial (the project's or BorealTC's) could not be loaded.
    #[error(transparent)]
    Csv(#[from] LoadError),
    /// An MCAP file could not be read.
    #[error(transparent)]
    Mcap(#[from] ConvertError),
}

/// Whether `path` names an MCAP file (by its extension).
pub fn is_mcap(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// Any recording as a trial, told by its extension: an MCAP file (a black box, a converted
/// trial, a ROS 2 bag's one `sensor_msgs/msg/Imu` topic) through [`read_trial`], with what
/// was left out counted; anything else a CSV trial, the project's or BorealTC's
/// (`Trial::load_any`), with nothing left out. What training, evaluation and the geometry
/// measurement read.
///
/// # Errors
/// [`RecordingError`] naming the file.
pub fn read_recording(path: &Path) -> Result<ReadTrial, RecordingError> {
    if is_mcap(path) {
        return Ok(read_trial(path)?);
    }
    Ok(ReadTrial {
        trial: Trial::load_any(path)?,
        foreign: 0,
        non_finite: 0,
        out_of_order: 0,
        no_truth: 0,
        stopped: None,
    })
}

/// One sample's labels and ground truth on [`TRUTH_TOPIC`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct TruthJson {
    stamp_ns: u64,
    label: Option<Label>,
    roll_rad: Option<f32>,
    pitch_rad: Option<f32>,
    stability_margin_rad: Option<f32>,
    slip_ratio: Option<f32>,
}

/// What [`read_trial`] read, and what it left out to make a trial (whose samples are finite,
/// with increasing stamps, and the IMU driver's).
#[derive(Debug, Clone, PartialEq)]
pub struct ReadTrial {
    /// The trial.
    pub trial: Trial,
    /// Samples from another publisher than the pinned driver, left out.
    pub foreign: u64,
    /// Samples with a non-finite value, left out.
    pub non_finite: u64,
    /// Samples not after the previous one's stamp (duplicated or reordered), left out.
    pub out_of_order: u64,
    /// In a file with labels and ground truth, samples without theirs (the last one before a
    /// crash's cut), left out.
    pub no_truth: u64,
    /// Why reading stopped before the file's end (a crash's cut), if it did.
    pub stopped: Option<String>,
}

impl ReadTrial {
    /// Whether every sample of the file is in the trial and the file was read to its end.
    pub fn is_whole(&self) -> bool {
        self.foreign + self.non_finite + self.out_of_order + self.no_truth == 0
            && self.stopped.is_none()
    }

    /// One line for a person: what was kept and what was left out.
    pub fn describe(&self) -> String {
        let mut text = format!("{} samples", self.trial.len());
        let left_out = [
            (self.foreign, "from another publisher"),
            (self.non_finite, "non-finite"),
            (self.out_of_order, "not after the previous stamp"),
            (self.no_truth, "without their ground truth"),
        ];
        for (n, why) in left_out {
            if n > 0 {
                text.push_str(&format!(", {n} left out ({why})"));
            }
        }
        if let Some(why) = &self.stopped {
            text.push_str(&format!("; reading stopped early: {why}"));
        }
        text
    }
}

/// The IMU samples of an MCAP file, a supervisor's black box or a converted trial, as the
/// driver sent them (in the order taken, non-finite values as NaN) with their stamps; samples
/// from another publisher are left out and counted. For `tipguard replay`, which re-sends what
/// the rover's driver sent.
///
/// # Errors
/// [`ConvertError`] naming the file.
pub fn read_imu(path: &Path) -> Result<(Vec<ImuSample>, u64), ConvertError> {
    let scanned = scan(path)?;
    Ok((scanned.imu, scanned.foreign))
}

/// What [`scan`] read from a file's IMU and truth topics.
struct Scanned {
    /// The driver's samples, in the order taken.
    imu: Vec<ImuSample>,
    /// Samples from another publisher, left out.
    foreign: u64,
    /// Labels and ground truth by stamp.
    truth: BTreeMap<u64, TruthJson>,
    /// Why reading stopped before the file's end, if it did.
    stopped: Option<String>,
}

/// The IMU and truth messages of `path` (the other topics are not parsed).
fn scan(path: &Path) -> Result<Scanned, ConvertError> {
    let parse = |problem: String| ConvertError::Parse {
        path: path.to_path_buf(),
        problem,
    };
    let mut out = Scanned {
        imu: Vec::new(),
        foreign: 0,
        truth: BTreeMap::new(),
        stopped: None,
    };
    // A ROS 2 bag's `sensor_msgs/msg/Imu` (one topic), read when the file has no tipguard IMU.
    let mut ros: Vec<ImuSample> = Vec::new();
    let mut ros_topic: Option<String> = None;
    let mut messages = Messages::open(path)?;
    for message in messages.by_ref() {
        if message.encoding == "cdr" && message.schema == crate::ros2::IMU_SCHEMA_NAME {
            match &ros_topic {
                Some(topic) if *topic != message.topic => {
                    return Err(parse(format!(
                        "two sensor_msgs/msg/Imu topics ({topic} and {}): give a file with one",
                        message.topic
                    )));
                }
                Some(_) => {}
                None => ros_topic = Some(message.topic.clone()),
            }
            let (stamp_ns, values) = crate::ros2::imu_from_cdr(&message.data).map_err(|e| {
                parse(format!(
                    "{} message {} (sensor_msgs/msg/Imu): {e}",
                    message.topic,
                    ros.len()
                ))
            })?;
            ros.push(ImuSample {
                seq: ros.len() as u64,
                stamp_ns,
                values,
            });
        } else if message.topic == TRUTH_TOPIC {
            let t: TruthJson = serde_json::from_slice(&message.data)
                .map_err(|e| parse(format!("a {TRUTH_TOPIC} message: {e}")))?;
            out.truth.insert(t.stamp_ns, t);
        } else if message.topic == TOPICS[0] {
            match message.record().map_err(parse)? {
                Some(Record::Imu { foreign: true, .. }) => out.foreign += 1,
                Some(Record::Imu { sample, .. }) => out.imu.push(sample),
                _ => {}
            }
        }
    }
    out.stopped = messages.stopped().map(str::to_owned);
    if out.imu.is_empty() && out.foreign == 0 {
        out.imu = ros;
    }
    Ok(out)
}

/// An MCAP file as a trial: the driver's samples, their labels and ground truth where the file
/// has them ([`TRUTH_TOPIC`]), the sidecar from its metadata (or one named after the file).
/// Samples a trial cannot hold are left out and counted in [`ReadTrial`], never silently.
///
/// # Errors
/// [`ConvertError`] naming the file.
pub fn read_trial(path: &Path) -> Result<ReadTrial, ConvertError> {
    let parse = |problem: String| ConvertError::Parse {
        path: path.to_path_buf(),
        problem,
    };
    let Scanned {
        imu,
        foreign,
        truth,
        stopped,
    } = scan(path)?;
    let (mut non_finite, mut out_of_order, mut no_truth) = (0, 0, 0);
    let mut stamps = Vec::with_capacity(imu.len());
    let mut values: Vec<ImuVector> = Vec::with_capacity(imu.len());
    for s in &imu {
        if s.values.iter().any(|v| !v.is_finite()) {
            non_finite += 1;
        } else if stamps.last().is_some_and(|&last| s.stamp_ns <= last) {
            out_of_order += 1;
        } else if !truth.is_empty() && !truth.contains_key(&s.stamp_ns) {
            no_truth += 1;
        } else {
            stamps.push(s.stamp_ns);
            values.push(s.values);
        }
    }
    let kept: Vec<Option<&TruthJson>> = stamps.iter().map(|t| truth.get(t)).collect();
    let labels = (!truth.is_empty())
        .then(|| {
            kept.iter()
                .map(|t| t.and_then(|t| t.label))
                .collect::<Option<Vec<Label>>>()
        })
        .flatten();
    let ground = (!truth.is_empty())
        .then(|| {
            kept.iter()
                .map(|t| {
                    let t = (*t)?;
                    Some(GroundTruth {
                        roll_rad: t.roll_rad?,
                        pitch_rad: t.pitch_rad?,
                        stability_margin_rad: t.stability_margin_rad?,
                        slip_ratio: t.slip_ratio?,
                    })
                })
                .collect::<Option<Vec<GroundTruth>>>()
        })
        .flatten();
    let meta = match metadata(path)?.and_then(|m| m.get(TRIAL_META_KEY).cloned()) {
        Some(json) => serde_json::from_str(&json)
            .map_err(|e| parse(format!("the metadata's {TRIAL_META_KEY}: {e}")))?,
        None => {
            let name = path.file_stem().map_or_else(
                || "recording".to_owned(),
                |s| s.to_string_lossy().into_owned(),
            );
            let mut meta = TrialMeta::named(name);
            meta.notes = Some(format!(
                "the IMU samples of {}, as the supervisor received them",
                path.display()
            ));
            meta
        }
    };
    let trial =
        Trial::new(meta, stamps, values, labels, ground).map_err(|source| ConvertError::Trial {
            path: path.to_path_buf(),
            source,
        })?;
    Ok(ReadTrial {
        trial,
        foreign,
        non_finite,
        out_of_order,
        no_truth,
        stopped,
    })
}

/// Writes `trial` as an MCAP file at `path` (which must not exist): each sample on
/// `/tipguard/imu` at its stamp (as received at it, sequence numbers from 0), its labels and
/// ground truth on [`TRUTH_TOPIC`] when the trial has either, and the sidecar in the `tipguard`
/// metadata record.
///
/// # Errors
/// [`ConvertError`] naming the file.
pub fn write_trial(trial: &Trial, path: &Path) -> Result<(), ConvertError> {
    let io = |source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mcap = |source| RecordError::Mcap {
        path: path.to_path_buf(),
        source,
    };
    let encode = |source| RecordError::Encode {
        path: path.to_path_buf(),
        source,
    };
    let file = File::create_new(path).map_err(io)?;
    let mut writer = WriteOptions::new()
        .compression(None)
        .profile("tipguard")
        .calculate_chunk_crcs(true)
        .create(BufWriter::new(file))
        .map_err(mcap)?;
    let example = |r: Record| {
        r.to_json()
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or(serde_json::Value::Null)
    };
    let imu_example = example(Record::Imu {
        sample: ImuSample::new(0, 0, [0.0; 3], [0.0; 3]),
        received_ns: 0,
        foreign: false,
    });
    let imu = add_json_channel(
        &mut writer,
        TOPICS[0],
        "tipguard.ImuSample",
        &imu_example,
        path,
    )?;
    let has_truth = trial.labels().is_some() || trial.truth().is_some();
    let truth_example = serde_json::to_value(TruthJson {
        stamp_ns: 0,
        label: Some(Label::Normal),
        roll_rad: Some(0.0),
        pitch_rad: Some(0.0),
        stability_margin_rad: Some(0.0),
        slip_ratio: Some(0.0),
    })
    .map_err(encode)?;
    let truth_channel = has_truth
        .then(|| {
            add_json_channel(
                &mut writer,
                TRUTH_TOPIC,
                "tipguard.Truth",
                &truth_example,
                path,
            )
        })
        .transpose()?;
    let mut meta = BTreeMap::new();
    meta.insert(
        TRIAL_META_KEY.to_owned(),
        serde_json::to_string(trial.meta()).map_err(encode)?,
    );
    meta.insert("source".to_owned(), "tipguard convert".to_owned());
    writer
        .write_metadata(&mcap::records::Metadata {
            name: "tipguard".to_owned(),
            metadata: meta,
        })
        .map_err(mcap)?;
    let mut sequence = 0u32;
    for (i, (&stamp_ns, values)) in trial.stamps_ns().iter().zip(trial.samples()).enumerate() {
        let sample = ImuSample {
            seq: i as u64,
            stamp_ns,
            values: *values,
        };
        let data = Record::Imu {
            sample,
            received_ns: stamp_ns,
            foreign: false,
        }
        .to_json()
        .map_err(encode)?;
        sequence = sequence.wrapping_add(1);
        writer
            .write_to_known_channel(&header(imu, sequence, stamp_ns), &data)
            .map_err(mcap)?;
        if let Some(channel_id) = truth_channel {
            let truth = trial.truth().map(|t| t[i]);
            let data = serde_json::to_vec(&TruthJson {
                stamp_ns,
                label: trial.labels().map(|l| l[i]),
                roll_rad: truth.map(|t| t.roll_rad),
                pitch_rad: truth.map(|t| t.pitch_rad),
                stability_margin_rad: truth.map(|t| t.stability_margin_rad),
                slip_ratio: truth.map(|t| t.slip_ratio),
            })
            .map_err(encode)?;
            sequence = sequence.wrapping_add(1);
            writer
                .write_to_known_channel(&header(channel_id, sequence, stamp_ns), &data)
                .map_err(mcap)?;
        }
    }
    writer.finish().map_err(mcap)?;
    Ok(())
}

/// A message's header on `channel_id`, logged and published at the sample's stamp.
fn header(channel_id: u16, sequence: u32, stamp_ns: u64) -> MessageHeader {
    MessageHeader {
        channel_id,
        sequence,
        log_time: stamp_ns,
        publish_time: stamp_ns,
    }
}
