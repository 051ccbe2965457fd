//! The tipguard forecaster: an LSTM autoencoder that forecasts the next IMU samples.
//!
//! An encoder LSTM runs over a window of `input_len` normalised samples; its last hidden
//! state, repeated `output_len` times, drives a decoder LSTM; a dense layer maps each decoder
//! step to one forecast sample (the paper's best: 6 features, 19 units, 25 in, 5 out).
//!
//! - [`ModelFile`]: the versioned JSON model file in PyTorch's layout, validated on load
//!   with errors that name the key ([`ModelError`]).
//! - [`reference::forecast`]: the f64 forward pass written for obvious correctness; it
//!   matches PyTorch to 1e-9 (the golden tests).
//! - [`Forecaster`]: the f32 kernel for the supervisor's tick. Built once, it owns every
//!   buffer; [`Forecaster::push`] caches the new sample's input projection and
//!   [`Forecaster::forecast`] runs the recurrences. Neither allocates, locks or blocks. It
//!   picks AVX-512, AVX2+FMA or scalar code once ([`KernelPath`]); its activations
//!   are within [`TANH_MAX_ABS_ERROR`] of exact.
//! - [`tanh_portable`]: the same fast tanh with the scalar path's arithmetic, which has the
//!   same bits on every CPU: training's activations, so trained weights do not depend on the
//!   CPU.
//! - [`baseline`]: a naive f32 loop with libm activations, the benchmarks' baseline.

mod forecaster;
mod model;
mod simd;

pub mod baseline;
pub mod reference;

pub use forecaster::{
    BuildForecasterError, FixedForecaster, ForecastError, Forecaster, SampleLengthError,
};
pub use model::{
    Architecture, DenseWeights, GATES, LoadModelError, LstmWeights, MODEL_FORMAT, MODEL_MAX_BYTES,
    MODEL_VERSION, ModelError, ModelFile, Normalisation, SealError, Thresholds, limits, ranges,
};
pub use simd::{
    KernelPath, MAX_LANES, TANH_MAX_ABS_ERROR, sigmoid_in_place, tanh_in_place, tanh_portable,
};
pub use tipguard_fileio::ReadFileError;

/// The golden test model for tests across the workspace (feature `testing`): one loader
/// instead of a copy in each crate's tests.
#[cfg(any(test, feature = "testing"))]
pub mod testing {
    use crate::ModelFile;

    /// The golden fixture's model as JSON text: the paper's shape (19 units, 25 in, 5 out)
    /// with random weights, untrained, unsealed.
    pub fn golden_model_json() -> String {
        let text = include_str!("../tests/fixtures/golden_paper.json");
        let doc: serde_json::Value =
            serde_json::from_str(text).expect("the golden fixture is JSON");
        doc["model"].to_string()
    }

    /// The golden fixture's model.
    pub fn golden_model() -> ModelFile {
        ModelFile::from_json_str(&golden_model_json()).expect("the golden fixture's model is valid")
    }
}
