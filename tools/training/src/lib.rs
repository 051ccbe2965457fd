//! Training for tipguard: fits the LSTM autoencoder forecaster to normal driving and
//! calibrates its detection thresholds, producing a model file the supervisor loads as is.
//!
//! # Overview
//! - [`data`]: trial discovery ([`data::discover`]: a `train/` + `test/` dataset folder
//!   keeps its split, other folders are searched for CSVs), splits by whole trial
//!   ([`data::split`]), per-axis normalisation fitted on the training split's normal samples
//!   ([`data::Normaliser`], computed exactly as the kernel does), and normalised windows of
//!   normal driving ([`data::WindowSet`]: input length, output length, step).
//! - [`bptt`]: forward pass with stored activations and backpropagation through time
//!   through encoder, repeat, decoder and dense layer, for one window, with optional
//!   dropout masks: the reference.
//! - [`batched`]: the same passes over up to [`batched::LANES`] windows at once, as
//!   matrix-matrix products, with the reference's bits; what training and validation run.
//! - [`train()`]: Adam, mini-batches of 16, MSE loss, validation every epoch, early
//!   stopping with the best epoch restored; each batch split into [`PARTS`] fixed parts on
//!   up to two threads and the gradients added in part order, so the result is the same
//!   bit for bit for a seed however many threads ran.
//! - [`metrics`]: R^2 as scikit-learn computes it (see [`metrics::r2_score`] for the
//!   flattening), MSE and MAE per axis.
//! - [`calibrate`]: per-axis MSE and MAE of the kernel's forecasts over the training
//!   windows, scored by the supervisor's `ResidualScorer`; quantile thresholds or the
//!   paper's table.
//! - [`pipeline`]: the whole `tipguard train` job ([`pipeline::run`]).
//! - [`export`]: windows to a file for the PyTorch peer benchmark.
//! - [`tune`]: `tipguard tune`, BOHB, Hyperband and random search over a search space, the
//!   study in SQLite.
//!
//! Training is generic over [`Real`]: `f32` trains (with the kernel's fast activations),
//! `f64` runs the gradient checks (finite differences, and PyTorch autograd through the
//! fixture made by `scripts/make_golden.py`).

pub mod adam;
pub mod batched;
pub mod bptt;
pub mod calibrate;
pub mod data;
mod error;
pub mod export;
pub mod metrics;
pub mod params;
pub mod pipeline;
mod real;
mod stored;
pub mod train;
pub mod tune;

pub use error::{DataError, TrainError};
pub use params::{Layout, Params};
pub use real::Real;
pub use train::{
    Checkpoint, EpochStats, PARTS, Pass, Progress, TrainConfig, Trained, train, train_on,
};
