//! The reference forward pass: f64, written to be read, not to be fast.
//!
//! It follows PyTorch's `nn.LSTM` equations literally, one gate at a time:
//!
//! ```text
//! i = sigmoid(W_ii x + b_ii + W_hi h + b_hi)
//! f = sigmoid(W_if x + b_if + W_hf h + b_hf)
//! g =    tanh(W_ig x + b_ig + W_hg h + b_hg)
//! o = sigmoid(W_io x + b_io + W_ho h + b_ho)
//! c' = f * c + i * g
//! h' = o * tanh(c')
//! ```
//!
//! Every other forward pass in the project is tested against this one, and this one against
//! PyTorch (the golden fixtures in `tests/fixtures`, made by `scripts/make_golden.py`).

use thiserror::Error;

use crate::model::{LstmWeights, ModelFile};

/// A window handed to a forward pass has the wrong number of values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error("window holds {found} values, the model needs input_len x features = {expected}")]
pub struct WindowLengthError {
    /// `input_len * features`.
    pub expected: usize,
    /// What was given.
    pub found: usize,
}

/// Forecasts `output_len` samples from one raw window.
///
/// `window` is `input_len` samples of `features` raw values each (row-major, oldest first,
/// in the sensor's units); the result is `output_len` samples of `features` values,
/// row-major, in normalised units. The model must be valid ([`ModelFile::validate`]).
pub fn forecast(model: &ModelFile, window: &[f64]) -> Result<Vec<f64>, WindowLengthError> {
    let arch = model.architecture;
    let expected = arch.input_len * arch.features;
    if window.len() != expected {
        return Err(WindowLengthError {
            expected,
            found: window.len(),
        });
    }

    let mut h = vec![0.0; arch.hidden];
    let mut c = vec![0.0; arch.hidden];
    for raw in window.chunks_exact(arch.features) {
        let x = normalise(model, raw);
        (h, c) = lstm_step(&model.encoder, &x, &h, &c);
    }

    let repeated = h;
    let mut h = vec![0.0; arch.hidden];
    let mut c = vec![0.0; arch.hidden];
    let mut out = Vec::with_capacity(arch.output_len * arch.features);
    for _ in 0..arch.output_len {
        (h, c) = lstm_step(&model.decoder, &repeated, &h, &c);
        for (row, bias) in model.dense.weight.iter().zip(&model.dense.bias) {
            out.push(bias + dot(row, &h));
        }
    }
    Ok(out)
}

/// One raw sample in normalised units.
pub fn normalise(model: &ModelFile, raw: &[f64]) -> Vec<f64> {
    let n = &model.normalisation;
    raw.iter()
        .zip(n.mean.iter().zip(&n.std))
        .map(|(x, (mean, std))| (x - mean) / std)
        .collect()
}

/// One LSTM time step; returns the new hidden and cell state.
fn lstm_step(w: &LstmWeights, x: &[f64], h: &[f64], c: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let hidden = h.len();
    let pre = |gate: usize, unit: usize| {
        let r = gate * hidden + unit;
        dot(&w.weight_ih[r], x) + w.bias_ih[r] + dot(&w.weight_hh[r], h) + w.bias_hh[r]
    };
    let mut h_next = vec![0.0; hidden];
    let mut c_next = vec![0.0; hidden];
    for u in 0..hidden {
        let i = sigmoid(pre(0, u));
        let f = sigmoid(pre(1, u));
        let g = pre(2, u).tanh();
        let o = sigmoid(pre(3, u));
        c_next[u] = f * c[u] + i * g;
        h_next[u] = o * c_next[u].tanh();
    }
    (h_next, c_next)
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}
