//! What can go wrong while preparing data and training, each variant naming what failed.

use std::path::PathBuf;

use tipguard_blackbox::RecordingError;

/// Why the training data could not be prepared.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A `--data` path does not exist or cannot be listed.
    #[error("cannot read data folder {}: {source}", path.display())]
    ReadDir {
        /// The folder.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// The given folders hold no trial file.
    #[error("no trial files (CSV, or MCAP: a black box or a ROS 2 bag) found under {dirs:?}")]
    NoTrials {
        /// The folders searched.
        dirs: Vec<PathBuf>,
    },
    /// A trial file could not be loaded (the error names the file, and the line and column of
    /// a CSV).
    #[error(transparent)]
    Load(#[from] RecordingError),
    /// A training trial's IMU rate differs from the others'.
    #[error(
        "{}: sampled at {rate_hz:.3} Hz, the other training trials at {others_hz:.3} Hz; a model \
         learns one time scale: resample, or train on one rate",
        path.display()
    )]
    MixedRates {
        /// The trial file.
        path: PathBuf,
        /// Its rate (one over its median sample interval), Hz.
        rate_hz: f64,
        /// The training trials' rate, Hz.
        others_hz: f64,
    },
    /// A trial is shorter than one window (input plus output).
    #[error(
        "{}: {samples} samples, fewer than one window of input_len + output_len = {needed}",
        path.display()
    )]
    TooShort {
        /// The trial file.
        path: PathBuf,
        /// Its samples.
        samples: usize,
        /// Samples one window spans.
        needed: usize,
    },
    /// Too few trials to give every split (train, validation, test) one trial.
    #[error(
        "{found} trial file(s) cannot be split by trial into train, validation and test: need {needed}"
    )]
    TooFewTrials {
        /// Trials found.
        found: usize,
        /// Trials needed.
        needed: usize,
    },
    /// A split has no sample labelled normal (every window touches slip or tip-over).
    #[error("the {split} split has no window of normal driving; its files: {files:?}")]
    NoNormalWindows {
        /// `train`, `validation` or `test`.
        split: &'static str,
        /// The split's trial files.
        files: Vec<PathBuf>,
    },
    /// An IMU axis is constant over the normal training samples, so it cannot be
    /// normalised (its standard deviation is below the model file's smallest, 1e-6).
    #[error(
        "axis {axis} is constant ({value}) over the normal training samples; cannot normalise it"
    )]
    ZeroSpread {
        /// Axis name (`ax` .. `gz`).
        axis: &'static str,
        /// Its constant value, raw units.
        value: f64,
    },
}

/// Why a training run could not start or finish.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrainError {
    /// A configuration value is outside its range.
    #[error("training config: {field} = {value}, allowed {allowed}")]
    Config {
        /// The field.
        field: &'static str,
        /// The value given, as text.
        value: String,
        /// What is allowed.
        allowed: &'static str,
    },
    /// The windows do not fit the architecture being trained.
    #[error("windows are {found} but the model needs {expected}")]
    WindowShape {
        /// What the model needs (`input_len x output_len x features`).
        expected: String,
        /// What the window set holds.
        found: String,
    },
    /// A set of windows that must not be empty is.
    #[error("the {split} window set is empty")]
    NoWindows {
        /// `train` or `validation`.
        split: &'static str,
    },
    /// The loss became NaN or infinite (learning rate too high for the data?).
    #[error("training diverged at epoch {epoch}: loss {loss}")]
    Diverged {
        /// 1-based epoch.
        epoch: usize,
        /// The loss.
        loss: f64,
    },
    /// A run cannot go on from this checkpoint: another configuration, or fewer epochs than
    /// it already ran.
    #[error("cannot go on from the checkpoint ({checkpoint}) with {asked}")]
    Checkpoint {
        /// The checkpoint's configuration and epochs.
        checkpoint: String,
        /// What was asked.
        asked: String,
    },
    /// Stored bytes (a checkpoint, or a tuning trial's saved run) that are not what this
    /// trainer wrote, or whose parts do not fit together.
    #[error("{what}")]
    CheckpointBytes {
        /// What does not fit.
        what: String,
    },
}
