//! `tipguard blackbox FILE...`: what each black-box file (`tipguard-supervisor --record`)
//! holds, and what a crash cost it: messages per topic, whether the file was finished, and
//! where reading stopped if it did.
//!
//! `tipguard blackbox --check FILE...`: the offline check. The files of one run (its rotated
//! segments, the first among them) are replayed through the supervisor's own loop with the
//! run's model and policy, fed the recorded receive times, silences, resets and tick times;
//! every command and status must come out as recorded, bit for bit
//! ([`tipguard_blackbox::reproduce`]), so a stop in the field can be reproduced on a desk.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use tipguard_blackbox::{Messages, RawMessage, RecordError, ReproduceError};
use tipguard_supervisor::runner::{InitError, load_tick_from};

/// Arguments of `tipguard blackbox`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP files.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Reproduce the run's decisions offline, bit for bit, instead of describing the files
    /// (the files of one run; their order is the recorder's).
    #[arg(long)]
    check: bool,
    /// With --check: the model file (default: the one the run names in its metadata).
    #[arg(long, requires = "check")]
    model: Option<PathBuf>,
    /// With --check: the policy file (default: the one the run names, or the defaults if it
    /// ran on them).
    #[arg(long, requires = "check")]
    policy: Option<PathBuf>,
}

/// Why `tipguard blackbox` failed.
#[derive(Debug, thiserror::Error)]
pub enum BlackboxError {
    /// A file could not be opened or read.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// A file has no `tipguard` metadata: not a supervisor's recording.
    #[error("{}: no tipguard metadata record: not a tipguard-supervisor --record file", .0.display())]
    NoMetadata(PathBuf),
    /// The metadata lacks a key the check needs.
    #[error("{}: the metadata has no valid {key:?} (a recording from an older build?)", path.display())]
    MissingKey {
        /// The file.
        path: PathBuf,
        /// The key.
        key: &'static str,
    },
    /// Files of two runs were given.
    #[error(
        "{} is from run {other}, {} from run {first}: give the files of one run",
        other_path.display(),
        first_path.display()
    )]
    MixedRuns {
        /// The first file's run.
        first: String,
        /// The first file.
        first_path: PathBuf,
        /// The other run.
        other: String,
        /// Its file.
        other_path: PathBuf,
    },
    /// A segment of the run is not among the files (pruned, or not given).
    #[error(
        "run {run}: its file {index} is not among those given (the run's first file holds \
         the loop's state at start; every segment up to the last is needed)"
    )]
    MissingSegment {
        /// The run.
        run: String,
        /// The missing file's index.
        index: u64,
    },
    /// A segment before the last is damaged: what follows it cannot be checked.
    #[error("{}: stopped at an unreadable record ({why}) before the run's last file", path.display())]
    Damaged {
        /// The file.
        path: PathBuf,
        /// Why.
        why: String,
    },
    /// The run's model or policy could not be loaded.
    #[error(transparent)]
    Init(#[from] InitError),
    /// The replay did not reproduce the run.
    #[error("{0}")]
    Reproduce(#[from] ReproduceError),
}

/// Prints one line per file, or with `--check` the reproduction. A damaged file is reported,
/// not an error: what it recovered is the answer. A file that cannot be opened is.
///
/// # Errors
/// [`BlackboxError`] naming the file, or the first difference of the check.
pub fn run(args: Args) -> Result<(), BlackboxError> {
    if args.check {
        let done = check(&args.files, args.model.as_deref(), args.policy.as_deref())?;
        println!("{done}");
        return Ok(());
    }
    for path in &args.files {
        let recovered = tipguard_blackbox::recover(path)?;
        println!("{}", recovered.describe());
        if let Some(when) = recovered.when() {
            println!("  {when}");
        }
    }
    Ok(())
}

/// The segments of one run in order, checked whole, and its first file's metadata.
fn run_segments(
    files: &[PathBuf],
) -> Result<(Vec<PathBuf>, BTreeMap<String, String>), BlackboxError> {
    let mut segments: Vec<(u64, PathBuf, BTreeMap<String, String>)> = Vec::new();
    for path in files {
        let meta = tipguard_blackbox::metadata(path)?
            .ok_or_else(|| BlackboxError::NoMetadata(path.clone()))?;
        let index = meta
            .get("file_index")
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| BlackboxError::MissingKey {
                path: path.clone(),
                key: "file_index",
            })?;
        segments.push((index, path.clone(), meta));
    }
    segments.sort_by_key(|s| s.0);
    let run_of = |m: &BTreeMap<String, String>| m.get("run_id").cloned().unwrap_or_default();
    let first = &segments[0];
    for (i, (index, path, meta)) in segments.iter().enumerate() {
        if run_of(meta) != run_of(&first.2) {
            return Err(BlackboxError::MixedRuns {
                first: run_of(&first.2),
                first_path: first.1.clone(),
                other: run_of(meta),
                other_path: path.clone(),
            });
        }
        if *index != i as u64 {
            return Err(BlackboxError::MissingSegment {
                run: run_of(meta),
                index: i as u64,
            });
        }
    }
    let paths: Vec<PathBuf> = segments.iter().map(|s| s.1.clone()).collect();
    let meta = segments.swap_remove(0).2;
    Ok((paths, meta))
}

/// The messages of the run's segments in order, streamed (memory bounded by a chunk, not the
/// run). A segment before the last must read to its end: checked first, in a pass of its own.
fn run_messages(paths: &[PathBuf]) -> Result<impl Iterator<Item = RawMessage>, BlackboxError> {
    for path in &paths[..paths.len() - 1] {
        let mut messages = Messages::open(path)?;
        messages.by_ref().for_each(drop);
        if let Some(why) = messages.stopped() {
            return Err(BlackboxError::Damaged {
                path: path.clone(),
                why: why.to_owned(),
            });
        }
    }
    let opened = paths
        .iter()
        .map(|p| Messages::open(p))
        .collect::<Result<Vec<Messages>, RecordError>>()?;
    Ok(opened.into_iter().flatten())
}

/// The offline check of `files` (one run), with the run's model and policy unless given.
///
/// # Errors
/// [`BlackboxError`].
pub fn check(
    files: &[PathBuf],
    model: Option<&Path>,
    policy: Option<&Path>,
) -> Result<tipguard_blackbox::Reproduction, BlackboxError> {
    let (paths, meta) = run_segments(files)?;
    let first = &paths[0];
    let key = |key: &'static str| {
        meta.get(key)
            .cloned()
            .ok_or_else(|| BlackboxError::MissingKey {
                path: first.clone(),
                key,
            })
    };
    let model = match model {
        Some(m) => m.to_path_buf(),
        None => PathBuf::from(key("model")?),
    };
    let policy = match policy {
        Some(p) => Some(p.to_path_buf()),
        None => Some(key("policy")?)
            .filter(|p| p != "defaults")
            .map(PathBuf::from),
    };
    // A recording made before the key existed ran without a profile.
    let profile = key("profile")
        .ok()
        .filter(|p| p != "none")
        .map(PathBuf::from);
    let reset_max_age_ns =
        key("reset_max_age_ns")?
            .parse()
            .map_err(|_| BlackboxError::MissingKey {
                path: first.clone(),
                key: "reset_max_age_ns",
            })?;
    let mut tick = load_tick_from(&model, policy.as_deref(), profile.as_deref())?;
    // The model's seal, as the live run recorded it in every status.
    tick.set_model_sha256(
        tipguard_lstm_kernel::ModelFile::load(&model)
            .map_err(InitError::Model)?
            .content_sha256(),
    );
    // The IMU rate the run checked against, and the latch it started from (a recording from
    // before these keys: none, and stop 0).
    if let Some(rate) = key("imu_rate_hz").ok().and_then(|r| r.parse::<f64>().ok()) {
        tick.expect_imu_rate_hz(rate)
            .map_err(|source| InitError::Tick {
                path: model.clone(),
                source,
            })?;
    }
    let latch_stop_id = key("latch_stop_id").ok().and_then(|v| v.parse().ok());
    let latch_latched = key("latch_latched").ok().and_then(|v| v.parse().ok());
    let latch_cause = key("latch_cause")
        .ok()
        .and_then(|v| u32::from_str_radix(v.trim_start_matches("0x"), 16).ok())
        .and_then(tipguard_wire::Cause::from_bits);
    // A recording from before the restart interlock has no such key: it had none. A value
    // that is not true or false is no recording of this tipguard.
    let latch_interlock = match key("latch_interlock") {
        Err(_) => false,
        Ok(v) => v.parse().map_err(|_| BlackboxError::MissingKey {
            path: first.clone(),
            key: "latch_interlock",
        })?,
    };
    if let (Some(stop_id), Some(latched), Some(cause)) = (latch_stop_id, latch_latched, latch_cause)
    {
        let from = tipguard_core::LatchRecord {
            stop_id,
            latched,
            cause,
            run_id: 0,
            stamp_ns: 0,
        };
        tipguard_supervisor::runner::restore_start(&mut tick, &from, latch_interlock);
    }
    let messages = run_messages(&paths)?;
    Ok(tipguard_blackbox::reproduce(
        messages,
        tick,
        reset_max_age_ns,
    )?)
}
