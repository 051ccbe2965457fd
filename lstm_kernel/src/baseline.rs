//! The naive f32 forward pass: the benchmarks' baseline.
//!
//! What a straightforward port looks like: row-major weights, one dot product per gate row,
//! libm `exp` and `tanh`, and the whole window projected again for every forecast. It is
//! correct (tested against the golden fixtures like every other path) and allocation-free
//! after construction, so a benchmark against it measures the kernel's design, not its
//! allocator.

use crate::model::{LstmWeights, ModelFile};
use crate::reference::WindowLengthError;

/// One LSTM in f32, row-major, biases summed.
struct Lstm {
    w_ih: Vec<f32>,
    w_hh: Vec<f32>,
    bias: Vec<f32>,
    input: usize,
}

impl Lstm {
    fn new(w: &LstmWeights) -> Lstm {
        Lstm {
            w_ih: w.weight_ih.iter().flatten().map(|&v| v as f32).collect(),
            w_hh: w.weight_hh.iter().flatten().map(|&v| v as f32).collect(),
            bias: w
                .bias_ih
                .iter()
                .zip(&w.bias_hh)
                .map(|(a, b)| (a + b) as f32)
                .collect(),
            input: w.weight_ih.first().map_or(0, Vec::len),
        }
    }

    fn step(&self, x: &[f32], h: &mut [f32], c: &mut [f32], gates: &mut [f32]) {
        let hidden = h.len();
        for (r, g) in gates.iter_mut().enumerate() {
            let wi = &self.w_ih[r * self.input..(r + 1) * self.input];
            let wh = &self.w_hh[r * hidden..(r + 1) * hidden];
            *g = self.bias[r] + dot(wi, x) + dot(wh, h);
        }
        for u in 0..hidden {
            let i = sigmoid(gates[u]);
            let f = sigmoid(gates[hidden + u]);
            let g = gates[2 * hidden + u].tanh();
            let o = sigmoid(gates[3 * hidden + u]);
            c[u] = f * c[u] + i * g;
            h[u] = o * c[u].tanh();
        }
    }
}

/// The naive forecaster; see the module docs.
pub struct NaiveForecaster {
    enc: Lstm,
    dec: Lstm,
    dense: Vec<f32>,
    dense_bias: Vec<f32>,
    mean: Vec<f32>,
    std: Vec<f32>,
    features: usize,
    input_len: usize,
    h: Vec<f32>,
    c: Vec<f32>,
    h_enc: Vec<f32>,
    x: Vec<f32>,
    gates: Vec<f32>,
    out: Vec<f32>,
}

impl NaiveForecaster {
    /// Builds it from a valid model ([`ModelFile::validate`]).
    pub fn new(model: &ModelFile) -> NaiveForecaster {
        let a = model.architecture;
        NaiveForecaster {
            enc: Lstm::new(&model.encoder),
            dec: Lstm::new(&model.decoder),
            dense: model
                .dense
                .weight
                .iter()
                .flatten()
                .map(|&v| v as f32)
                .collect(),
            dense_bias: model.dense.bias.iter().map(|&v| v as f32).collect(),
            mean: model.normalisation.mean.iter().map(|&v| v as f32).collect(),
            std: model.normalisation.std.iter().map(|&v| v as f32).collect(),
            features: a.features,
            input_len: a.input_len,
            h: vec![0.0; a.hidden],
            c: vec![0.0; a.hidden],
            h_enc: vec![0.0; a.hidden],
            x: vec![0.0; a.features],
            gates: vec![0.0; 4 * a.hidden],
            out: vec![0.0; a.output_len * a.features],
        }
    }

    /// Forecasts from a raw window (row-major `input_len x features`); the result is
    /// row-major `output_len x features`, normalised.
    pub fn forecast_window(&mut self, window: &[f32]) -> Result<&[f32], WindowLengthError> {
        let expected = self.input_len * self.features;
        if window.len() != expected {
            return Err(WindowLengthError {
                expected,
                found: window.len(),
            });
        }
        self.h.fill(0.0);
        self.c.fill(0.0);
        for raw in window.chunks_exact(self.features) {
            for (k, x) in self.x.iter_mut().enumerate() {
                *x = (raw[k] - self.mean[k]) / self.std[k];
            }
            self.enc
                .step(&self.x, &mut self.h, &mut self.c, &mut self.gates);
        }
        self.h_enc.copy_from_slice(&self.h);
        self.h.fill(0.0);
        self.c.fill(0.0);
        let hidden = self.h.len();
        for sample in self.out.chunks_exact_mut(self.features) {
            self.dec
                .step(&self.h_enc, &mut self.h, &mut self.c, &mut self.gates);
            for (r, y) in sample.iter_mut().enumerate() {
                *y = self.dense_bias[r] + dot(&self.dense[r * hidden..(r + 1) * hidden], &self.h);
            }
        }
        Ok(&self.out)
    }
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}
