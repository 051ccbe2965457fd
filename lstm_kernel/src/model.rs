//! The model file: a versioned JSON document holding an LSTM autoencoder forecaster.
//!
//! The layout follows PyTorch so that weights trained there load as they are:
//! `nn.LSTM` tensors `weight_ih_l0` (4H x F), `weight_hh_l0` (4H x H), `bias_ih_l0` and
//! `bias_hh_l0` (4H), gates stacked in the order i, f, g, o; the dense layer is an
//! `nn.Linear(H, F)` (weight F x H, bias F). Matrices are lists of rows (`tensor.tolist()`).
//!
//! ```json
//! {
//!   "format": "tipguard-lstm-autoencoder",
//!   "version": 1,
//!   "architecture": {"features": 6, "hidden": 19, "input_len": 25, "output_len": 5},
//!   "normalisation": {"mean": [..6], "std": [..6]},
//!   "encoder": {"weight_ih": [[..6] x 76], "weight_hh": [[..19] x 76], "bias_ih": [..76], "bias_hh": [..76]},
//!   "decoder": {"weight_ih": [[..19] x 76], "weight_hh": [[..19] x 76], "bias_ih": [..76], "bias_hh": [..76]},
//!   "dense": {"weight": [[..19] x 6], "bias": [..6]},
//!   "thresholds": {"mse": [..6], "mae": [..6]}
//! }
//! ```
//! `thresholds` is optional (a freshly trained model carries them; see the training crate).
//! Unknown keys are rejected, so a misspelt key is an error rather than a silently ignored
//! field. Every number must be finite and inside the range [`ranges`] gives for its key: the
//! kernel runs in f32, where a std of 1e300 makes `1 / std` zero (a blind detector) and one of
//! 1e-300 makes every normalised sample infinite (an alarm from the first tick).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;
use tipguard_fileio::{MIB, ReadFileError};

/// The value of the `format` key of every tipguard model file.
pub const MODEL_FORMAT: &str = "tipguard-lstm-autoencoder";
/// The model file version this build reads and writes.
pub const MODEL_VERSION: u32 = 1;

/// The largest model file [`ModelFile::load`] reads: 64 MiB. The largest architecture within
/// [`limits`] (32 features, 256 hidden units) is about 600,000 numbers, some 15 MB of pretty
/// JSON; a bigger file is not a model.
pub const MODEL_MAX_BYTES: u64 = 64 * MIB;

/// Number of gates of an LSTM cell (i, f, g, o), the factor in `4H`.
pub const GATES: usize = 4;

/// Sizes the loader accepts. They cover the paper's hyperparameter search space (4 to 64
/// units, input 25 to 100 samples, output 5 to 25) with room on both sides; beyond them a
/// 100 Hz supervisor could not keep its tick budget, so a larger file is refused as likely
/// corrupt rather than run slowly.
pub mod limits {
    /// Features (IMU axes) per sample.
    pub const FEATURES: (usize, usize) = (1, 32);
    /// LSTM hidden units.
    pub const HIDDEN: (usize, usize) = (1, 256);
    /// Input window length, samples.
    pub const INPUT_LEN: (usize, usize) = (1, 1000);
    /// Forecast horizon, samples.
    pub const OUTPUT_LEN: (usize, usize) = (1, 100);
}

/// The range every number of a model file must lie in, by key. Each keeps the f32 forward
/// pass meaningful with a wide margin: a real trained model sits orders of magnitude inside.
///
/// | key | allowed | why |
/// |-----|---------|-----|
/// | `encoder.*`, `decoder.*`, `dense.*` (weights and biases) | `abs(x) <= 1e4` | a gate saturates at a pre-activation of about 20 (tanh(20) is 1 in f32), so a larger weight carries no information and marks a corrupt file; sums of 256 such products stay far inside f32 |
/// | `normalisation.mean` | `abs(x) <= 1e6` | raw units (m/s^2, rad/s); the policy's sensor ranges stop at 1e5 |
/// | `normalisation.std` | `1e-6 <= x <= 1e6` | `1 / std` and `(x - mean) / std` stay normal, finite f32 for any in-range sample |
/// | `thresholds.mse`, `thresholds.mae` | `1e-6 <= x <= 1e6` | normalised units; the residual ratio `error / threshold` stays finite and non-zero |
/// | `imu_rate_hz` | `0.1 <= x <= 1e6` | the supervisor's `--imu-rate-hz` range |
///
/// A weight or bias that is zero or subnormal is accepted: it becomes 0 or a tiny f32 and
/// contributes nothing, and a trained weight may legitimately decay towards zero.
pub mod ranges {
    /// Largest magnitude of a weight or bias.
    pub const WEIGHT_MAX_ABS: f64 = 1.0e4;
    /// Largest magnitude of a normalisation mean (raw units).
    pub const MEAN_MAX_ABS: f64 = 1.0e6;
    /// Smallest and largest normalisation std (raw units).
    pub const STD: (f64, f64) = (1.0e-6, 1.0e6);
    /// Smallest and largest MSE or MAE threshold (normalised units).
    pub const THRESHOLD: (f64, f64) = (1.0e-6, 1.0e6);
    /// Slowest and fastest IMU rate a model may say it was trained at (Hz).
    pub const IMU_RATE_HZ: (f64, f64) = (0.1, 1.0e6);
}

/// How [`ModelFile::validate`] judges the values of one key.
#[derive(Clone, Copy)]
enum Allowed {
    /// `abs(x) <= max`.
    Abs(f64, &'static str),
    /// `lo <= x <= hi`.
    Closed((f64, f64), &'static str),
}

const WEIGHT: Allowed = Allowed::Abs(ranges::WEIGHT_MAX_ABS, "abs(x) <= 1e4");
const MEAN: Allowed = Allowed::Abs(ranges::MEAN_MAX_ABS, "abs(x) <= 1e6");
const STD: Allowed = Allowed::Closed(ranges::STD, "1e-6 <= x <= 1e6");
const THRESHOLD: Allowed = Allowed::Closed(ranges::THRESHOLD, "1e-6 <= x <= 1e6");
const IMU_RATE: Allowed = Allowed::Closed(ranges::IMU_RATE_HZ, "0.1 <= x <= 1e6");

impl Allowed {
    fn admits(self, x: f64) -> bool {
        match self {
            Allowed::Abs(max, _) => x.abs() <= max,
            Allowed::Closed((lo, hi), _) => lo <= x && x <= hi,
        }
    }

    fn text(self) -> &'static str {
        match self {
            Allowed::Abs(_, text) | Allowed::Closed(_, text) => text,
        }
    }
}

/// A whole model file, as stored. Build a [`crate::Forecaster`] or call
/// [`crate::reference::forecast`] on it after [`ModelFile::validate`] (the loaders validate).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelFile {
    /// Always [`MODEL_FORMAT`].
    pub format: String,
    /// Always [`MODEL_VERSION`] for this build.
    pub version: u32,
    /// Sizes of the network.
    pub architecture: Architecture,
    /// Per-axis normalisation fitted on the training split.
    pub normalisation: Normalisation,
    /// The encoder LSTM (input F, hidden H).
    pub encoder: LstmWeights,
    /// The decoder LSTM (input H: the encoder's last hidden state repeated; hidden H).
    pub decoder: LstmWeights,
    /// The dense layer applied to every decoder step (H -> F).
    pub dense: DenseWeights,
    /// Per-axis detection thresholds in normalised units, when calibrated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thresholds: Option<Thresholds>,
    /// The IMU rate of the training data (Hz): a window of `input_len` samples means this
    /// much time, so the supervisor refuses to run the model at another rate. Absent in files
    /// written before it existed (the supervisor then says it cannot check); `null` is
    /// refused, so a file cannot switch the check off by a value.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "present_number"
    )]
    pub imu_rate_hz: Option<f64>,
    /// The file's seal: SHA-256 of everything else in it ([`ModelFile::content_sha256`]), 64
    /// lowercase hex digits, written by [`ModelFile::to_json_string`]. A changed weight,
    /// threshold, size or rate no longer matches it ([`ModelFile::check_seal`]); the supervisor
    /// refuses an unsealed or broken seal, and can be told which seal it must run.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "present_string"
    )]
    pub content_sha256: Option<String>,
}

/// An optional key that, when present, must be a string (not `null`: a seal cannot be
/// switched off by a value).
fn present_string<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<String>, D::Error> {
    String::deserialize(d).map(Some)
}

/// An optional key that, when present, must be a number (not `null`).
fn present_number<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    f64::deserialize(d).map(Some)
}

/// Sizes of the autoencoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Architecture {
    /// Features per sample, F (6 for an IMU: accel x, y, z, gyro x, y, z).
    pub features: usize,
    /// Hidden units of each LSTM, H (the paper's best: 19).
    pub hidden: usize,
    /// Input window, samples (the paper's best: 25, that is 250 ms at 100 Hz).
    pub input_len: usize,
    /// Forecast horizon, samples (the paper's best: 5, that is 50 ms at 100 Hz).
    pub output_len: usize,
}

/// Per-axis normalisation: `x_norm = (x_raw - mean) / std`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalisation {
    /// Mean per axis, in the raw unit of the axis (m/s^2 or rad/s).
    pub mean: Vec<f64>,
    /// Standard deviation per axis, raw units, positive.
    pub std: Vec<f64>,
}

/// One single-layer `nn.LSTM`, PyTorch layout and gate order (i, f, g, o).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LstmWeights {
    /// Input weights, 4H rows of `input` columns.
    pub weight_ih: Vec<Vec<f64>>,
    /// Recurrent weights, 4H rows of H columns.
    pub weight_hh: Vec<Vec<f64>>,
    /// Input bias, 4H.
    pub bias_ih: Vec<f64>,
    /// Recurrent bias, 4H.
    pub bias_hh: Vec<f64>,
}

/// An `nn.Linear(H, F)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DenseWeights {
    /// F rows of H columns.
    pub weight: Vec<Vec<f64>>,
    /// F.
    pub bias: Vec<f64>,
}

/// Per-axis thresholds on the forecast error of one forecast, normalised units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Thresholds {
    /// Mean squared error over the horizon, per axis (paper: 0.04 0.04 0.04 0.02 0.05 0.04).
    pub mse: Vec<f64>,
    /// Mean absolute error over the horizon, per axis (paper: 0.25 on every axis).
    pub mae: Vec<f64>,
}

/// What is wrong with a model document.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    /// The text is not JSON of the expected shape (a missing or unknown key, a wrong type).
    #[error("not a valid model document at line {line}, column {column}: {message}")]
    Json {
        /// 1-based line of the problem.
        line: usize,
        /// 1-based column of the problem.
        column: usize,
        /// serde_json's description, naming the key.
        message: String,
    },
    /// The `format` key names another kind of file.
    #[error("`format` is {found:?}, expected {MODEL_FORMAT:?}")]
    Format {
        /// The value found.
        found: String,
    },
    /// The file was written by a newer or older tipguard.
    #[error("`version` is {found}, this build reads version {supported}")]
    UnsupportedVersion {
        /// The version found.
        found: u32,
        /// The version this build reads.
        supported: u32,
    },
    /// An architecture size is outside what the loader accepts.
    #[error("`architecture.{field}` is {value}, allowed {min} to {max}")]
    Architecture {
        /// The key.
        field: &'static str,
        /// The value found.
        value: usize,
        /// Smallest allowed.
        min: usize,
        /// Largest allowed.
        max: usize,
    },
    /// A vector or matrix has the wrong size for the architecture.
    #[error("`{field}` has shape {found}, the architecture needs {expected}")]
    Shape {
        /// Dotted key, with a row index where one row is wrong (`encoder.weight_hh[3]`).
        field: String,
        /// What the architecture needs, e.g. `76 x 19`.
        expected: String,
        /// What the file holds.
        found: String,
    },
    /// A number is NaN or infinite (only reachable for models built in code: JSON has no
    /// NaN, and overflowing literals are rejected by the parser).
    #[error("`{field}[{index}]` is {value}, every weight must be finite")]
    NonFinite {
        /// Dotted key (with row for matrices).
        field: String,
        /// Index in the row.
        index: usize,
        /// The value found.
        value: f64,
    },
    /// `content_sha256` is not 64 lowercase hex digits.
    #[error("`content_sha256` is {found:?}, a seal is 64 lowercase hex digits")]
    SealFormat {
        /// The value found.
        found: String,
    },
    /// A number is finite but outside the range that keeps the f32 kernel meaningful
    /// (see [`ranges`]).
    #[error("`{field}[{index}]` is {value:e}, allowed {allowed}")]
    OutOfRange {
        /// Dotted key (with row for matrices), e.g. `normalisation.std` or `encoder.weight_ih[3]`.
        field: String,
        /// Index in the row.
        index: usize,
        /// The value found.
        value: f64,
        /// The allowed range, e.g. `1e-6 <= x <= 1e6`.
        allowed: &'static str,
    },
}

/// A model file's seal does not hold.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum SealError {
    /// No `content_sha256`: the file cannot show it is the one that was written.
    #[error(
        "it has no `content_sha256` seal (written by hand or by an old tipguard): check it, then \
         seal it with `tipguard model-hash --seal FILE`"
    )]
    Unsealed,
    /// The content is not the sealed one: changed after it was written.
    #[error(
        "its content does not match its seal: `content_sha256` says {sealed}, the content hashes \
         to {content} (a weight, threshold, size or rate changed after the file was written)"
    )]
    Broken {
        /// The file's `content_sha256`.
        sealed: String,
        /// What the content hashes to.
        content: String,
    },
}

/// Loading a model file from disk failed.
#[derive(Debug, Error)]
pub enum LoadModelError {
    /// The file could not be read: missing, not a regular file (a FIFO, a device), or larger
    /// than [`MODEL_MAX_BYTES`].
    #[error("cannot read model file: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why (the message names the path).
        source: ReadFileError,
    },
    /// The file was read but is not a usable model.
    #[error("model file {path}: {source}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        source: ModelError,
    },
}

/// Just the keys that decide how to read the rest, so that a file of another version is
/// reported as such instead of as a list of unknown keys.
#[derive(Deserialize)]
struct Header {
    format: Option<String>,
    version: Option<u32>,
}

impl ModelFile {
    /// Reads and validates a model file: a regular file (after symlinks; a FIFO or a device is
    /// refused without blocking) of at most [`MODEL_MAX_BYTES`].
    pub fn load(path: impl AsRef<Path>) -> Result<ModelFile, LoadModelError> {
        let path = path.as_ref();
        let text = tipguard_fileio::read_to_string(path, MODEL_MAX_BYTES).map_err(|source| {
            LoadModelError::Read {
                path: path.to_owned(),
                source,
            }
        })?;
        ModelFile::from_json_str(&text).map_err(|source| LoadModelError::Invalid {
            path: path.to_owned(),
            source,
        })
    }

    /// Parses and validates a model document.
    pub fn from_json_str(text: &str) -> Result<ModelFile, ModelError> {
        let header: Header = serde_json::from_str(text).map_err(json_error)?;
        match header.format {
            Some(format) if format == MODEL_FORMAT => {}
            Some(found) => return Err(ModelError::Format { found }),
            None => {} // the full parse below names the missing key
        }
        if let Some(found) = header.version
            && found != MODEL_VERSION
        {
            return Err(ModelError::UnsupportedVersion {
                found,
                supported: MODEL_VERSION,
            });
        }
        let model: ModelFile = serde_json::from_str(text).map_err(json_error)?;
        model.validate()?;
        Ok(model)
    }

    /// The model as pretty JSON, the form [`ModelFile::from_json_str`] reads, sealed: its
    /// `content_sha256` is the content's ([`ModelFile::content_sha256`]).
    pub fn to_json_string(&self) -> String {
        let sealed = ModelFile {
            content_sha256: Some(self.content_sha256()),
            ..self.clone()
        };
        // Serialising plain structs of numbers and strings cannot fail.
        serde_json::to_string_pretty(&sealed).unwrap_or_default()
    }

    /// SHA-256 of the model's content, as 64 lowercase hex digits: every key but the seal
    /// (format, version, architecture, normalisation, weights, thresholds, IMU rate), in the
    /// canonical compact JSON this build writes (fixed key order; every float in its shortest
    /// round-trip form), so the same model has the same hash whoever wrote the file.
    pub fn content_sha256(&self) -> String {
        use sha2::{Digest, Sha256};
        let content = ModelFile {
            content_sha256: None,
            ..self.clone()
        };
        // Serialising plain structs of numbers and strings cannot fail.
        let bytes = serde_json::to_vec(&content).unwrap_or_default();
        Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// Whether the file is the one that was written: its seal equals its content's hash.
    ///
    /// # Errors
    /// [`SealError::Unsealed`] without a seal, [`SealError::Broken`] when it differs.
    pub fn check_seal(&self) -> Result<(), SealError> {
        let Some(sealed) = &self.content_sha256 else {
            return Err(SealError::Unsealed);
        };
        let content = self.content_sha256();
        if *sealed != content {
            return Err(SealError::Broken {
                sealed: sealed.clone(),
                content,
            });
        }
        Ok(())
    }

    /// Checks every invariant the forward passes rely on: format, version, sizes within
    /// [`limits`], every shape against the architecture, every number finite, `std` and
    /// inside its [`ranges`].
    pub fn validate(&self) -> Result<(), ModelError> {
        if let Some(seal) = &self.content_sha256
            && !(seal.len() == 64 && seal.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f')))
        {
            return Err(ModelError::SealFormat {
                found: seal.clone(),
            });
        }
        if self.format != MODEL_FORMAT {
            return Err(ModelError::Format {
                found: self.format.clone(),
            });
        }
        if self.version != MODEL_VERSION {
            return Err(ModelError::UnsupportedVersion {
                found: self.version,
                supported: MODEL_VERSION,
            });
        }
        let a = &self.architecture;
        check_size("features", a.features, limits::FEATURES)?;
        check_size("hidden", a.hidden, limits::HIDDEN)?;
        check_size("input_len", a.input_len, limits::INPUT_LEN)?;
        check_size("output_len", a.output_len, limits::OUTPUT_LEN)?;
        let (f, h) = (a.features, a.hidden);

        check_vector("normalisation.mean", &self.normalisation.mean, f, MEAN)?;
        check_vector("normalisation.std", &self.normalisation.std, f, STD)?;

        check_lstm("encoder", &self.encoder, f, h)?;
        check_lstm("decoder", &self.decoder, h, h)?;
        check_matrix("dense.weight", &self.dense.weight, f, h)?;
        check_vector("dense.bias", &self.dense.bias, f, WEIGHT)?;

        if let Some(t) = &self.thresholds {
            check_vector("thresholds.mse", &t.mse, f, THRESHOLD)?;
            check_vector("thresholds.mae", &t.mae, f, THRESHOLD)?;
        }
        if let Some(rate) = self.imu_rate_hz {
            check_vector("imu_rate_hz", &[rate], 1, IMU_RATE)?;
        }
        Ok(())
    }
}

fn json_error(e: serde_json::Error) -> ModelError {
    ModelError::Json {
        line: e.line(),
        column: e.column(),
        message: e.to_string(),
    }
}

fn check_size(
    field: &'static str,
    value: usize,
    (min, max): (usize, usize),
) -> Result<(), ModelError> {
    if (min..=max).contains(&value) {
        Ok(())
    } else {
        Err(ModelError::Architecture {
            field,
            value,
            min,
            max,
        })
    }
}

fn check_lstm(name: &str, w: &LstmWeights, input: usize, hidden: usize) -> Result<(), ModelError> {
    let rows = GATES * hidden;
    check_matrix(&format!("{name}.weight_ih"), &w.weight_ih, rows, input)?;
    check_matrix(&format!("{name}.weight_hh"), &w.weight_hh, rows, hidden)?;
    check_vector(&format!("{name}.bias_ih"), &w.bias_ih, rows, WEIGHT)?;
    check_vector(&format!("{name}.bias_hh"), &w.bias_hh, rows, WEIGHT)
}

fn check_matrix(field: &str, m: &[Vec<f64>], rows: usize, cols: usize) -> Result<(), ModelError> {
    if m.len() != rows {
        let found_cols = m.first().map_or(0, Vec::len);
        return Err(ModelError::Shape {
            field: field.to_owned(),
            expected: format!("{rows} x {cols}"),
            found: format!("{} x {found_cols}", m.len()),
        });
    }
    for (r, row) in m.iter().enumerate() {
        check_vector(&format!("{field}[{r}]"), row, cols, WEIGHT)?;
    }
    Ok(())
}

fn check_vector(field: &str, v: &[f64], len: usize, allowed: Allowed) -> Result<(), ModelError> {
    if v.len() != len {
        return Err(ModelError::Shape {
            field: field.to_owned(),
            expected: len.to_string(),
            found: v.len().to_string(),
        });
    }
    if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(ModelError::NonFinite {
            field: field.to_owned(),
            index,
            value,
        });
    }
    if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !allowed.admits(**x)) {
        return Err(ModelError::OutOfRange {
            field: field.to_owned(),
            index,
            value,
            allowed: allowed.text(),
        });
    }
    Ok(())
}
