//! The trainable parameters as one flat vector, laid out for the training loops.
//!
//! The model file stores PyTorch's layout (`weight_ih` is 4H rows of F). Training keeps
//! every weight matrix transposed instead, one row of `4H` per input: the forward pass
//! adds `x[k] * row_k` to the gate vector and the backward pass reads `dot(row_k, dz)`,
//! both over `4H` contiguous values that vectorise. Both biases of each LSTM are kept,
//! as PyTorch has them, so Adam moves them as PyTorch would.

use std::ops::Range;

use tipguard_lstm_kernel::{
    Architecture, DenseWeights, GATES, LstmWeights, MODEL_FORMAT, MODEL_VERSION, ModelFile,
    Normalisation,
};

use crate::real::Real;
use tipguard_trials::SplitMix64;

/// Where each tensor lives in the flat parameter vector.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    /// The sizes.
    pub arch: Architecture,
    /// Encoder weights, `F + H` rows of `4H`: row `k < F` is column `k` of `weight_ih`,
    /// row `F + j` is column `j` of `weight_hh`.
    pub enc_w: Range<usize>,
    /// Encoder `bias_ih`, `4H`.
    pub enc_bi: Range<usize>,
    /// Encoder `bias_hh`, `4H`.
    pub enc_bh: Range<usize>,
    /// Decoder weights, `H + H` rows of `4H` (input rows, then recurrent rows).
    pub dec_w: Range<usize>,
    /// Decoder `bias_ih`, `4H`.
    pub dec_bi: Range<usize>,
    /// Decoder `bias_hh`, `4H`.
    pub dec_bh: Range<usize>,
    /// Dense weights, `H` rows of `F`: row `j` is column `j` of PyTorch's `weight`.
    pub dense_w: Range<usize>,
    /// Dense bias, `F`.
    pub dense_b: Range<usize>,
    /// Total number of parameters.
    pub len: usize,
}

impl Layout {
    /// The layout for an architecture.
    pub fn new(arch: Architecture) -> Layout {
        let (f, h) = (arch.features, arch.hidden);
        let g = GATES * h;
        let mut at = 0;
        let mut take = |n: usize| {
            let r = at..at + n;
            at += n;
            r
        };
        let enc_w = take((f + h) * g);
        let enc_bi = take(g);
        let enc_bh = take(g);
        let dec_w = take(2 * h * g);
        let dec_bi = take(g);
        let dec_bh = take(g);
        let dense_w = take(h * f);
        let dense_b = take(f);
        Layout {
            arch,
            enc_w,
            enc_bi,
            enc_bh,
            dec_w,
            dec_bi,
            dec_bh,
            dense_w,
            dense_b,
            len: at,
        }
    }

    /// Names of the tensors and their ranges, in layout order (for reports and tests).
    pub fn tensors(&self) -> [(&'static str, Range<usize>); 8] {
        [
            ("encoder.weights", self.enc_w.clone()),
            ("encoder.bias_ih", self.enc_bi.clone()),
            ("encoder.bias_hh", self.enc_bh.clone()),
            ("decoder.weights", self.dec_w.clone()),
            ("decoder.bias_ih", self.dec_bi.clone()),
            ("decoder.bias_hh", self.dec_bh.clone()),
            ("dense.weight", self.dense_w.clone()),
            ("dense.bias", self.dense_b.clone()),
        ]
    }
}

/// A model's parameters in the training layout.
#[derive(Debug, Clone, PartialEq)]
pub struct Params<T> {
    /// Where each tensor is.
    pub layout: Layout,
    /// The values, `layout.len` of them.
    pub values: Vec<T>,
}

impl<T: Real> Params<T> {
    /// PyTorch's default initialisation: every LSTM weight and bias, and the dense layer's,
    /// uniform in `(-1/sqrt(H), 1/sqrt(H))` (for `nn.Linear(H, F)` that is its kaiming
    /// bound too), drawn from `seed`.
    pub fn init(arch: Architecture, seed: u64) -> Params<T> {
        let layout = Layout::new(arch);
        let bound = 1.0 / (arch.hidden as f64).sqrt();
        let mut rng = SplitMix64::new(seed);
        let values = (0..layout.len)
            .map(|_| T::from_f64(rng.uniform(-bound, bound)))
            .collect();
        Params { layout, values }
    }

    /// The parameters of a model file (its weights, rounded to `T`).
    pub fn from_model(model: &ModelFile) -> Params<T> {
        let layout = Layout::new(model.architecture);
        let mut values = vec![T::ZERO; layout.len];
        let (f, h) = (model.architecture.features, model.architecture.hidden);
        let g = GATES * h;
        let put_lstm = |values: &mut [T],
                        w: &LstmWeights,
                        inputs: usize,
                        wr: &Range<usize>,
                        bi: &Range<usize>,
                        bh: &Range<usize>| {
            let rows = &mut values[wr.clone()];
            for r in 0..g {
                for k in 0..inputs {
                    rows[k * g + r] = T::from_f64(w.weight_ih[r][k]);
                }
                for j in 0..h {
                    rows[(inputs + j) * g + r] = T::from_f64(w.weight_hh[r][j]);
                }
            }
            for (d, s) in values[bi.clone()].iter_mut().zip(&w.bias_ih) {
                *d = T::from_f64(*s);
            }
            for (d, s) in values[bh.clone()].iter_mut().zip(&w.bias_hh) {
                *d = T::from_f64(*s);
            }
        };
        put_lstm(
            &mut values,
            &model.encoder,
            f,
            &layout.enc_w,
            &layout.enc_bi,
            &layout.enc_bh,
        );
        put_lstm(
            &mut values,
            &model.decoder,
            h,
            &layout.dec_w,
            &layout.dec_bi,
            &layout.dec_bh,
        );
        let dw = &mut values[layout.dense_w.clone()];
        for (o, row) in model.dense.weight.iter().enumerate() {
            for (j, w) in row.iter().enumerate() {
                dw[j * f + o] = T::from_f64(*w);
            }
        }
        for (d, s) in values[layout.dense_b.clone()]
            .iter_mut()
            .zip(&model.dense.bias)
        {
            *d = T::from_f64(*s);
        }
        Params { layout, values }
    }

    /// A model file holding these parameters (widened to f64, exactly) and `normalisation`,
    /// without thresholds (see [`crate::calibrate`]).
    pub fn to_model(&self, normalisation: Normalisation) -> ModelFile {
        let arch = self.layout.arch;
        let (f, h) = (arch.features, arch.hidden);
        let g = GATES * h;
        let v = &self.values;
        let l = &self.layout;
        let lstm = |wr: &Range<usize>, bi: &Range<usize>, bh: &Range<usize>, inputs: usize| {
            let rows = &v[wr.clone()];
            LstmWeights {
                weight_ih: (0..g)
                    .map(|r| (0..inputs).map(|k| rows[k * g + r].to_f64()).collect())
                    .collect(),
                weight_hh: (0..g)
                    .map(|r| {
                        (0..h)
                            .map(|j| rows[(inputs + j) * g + r].to_f64())
                            .collect()
                    })
                    .collect(),
                bias_ih: v[bi.clone()].iter().map(|x| x.to_f64()).collect(),
                bias_hh: v[bh.clone()].iter().map(|x| x.to_f64()).collect(),
            }
        };
        let dw = &v[l.dense_w.clone()];
        ModelFile {
            format: MODEL_FORMAT.to_owned(),
            version: MODEL_VERSION,
            architecture: arch,
            normalisation,
            encoder: lstm(&l.enc_w, &l.enc_bi, &l.enc_bh, f),
            decoder: lstm(&l.dec_w, &l.dec_bi, &l.dec_bh, h),
            dense: DenseWeights {
                weight: (0..f)
                    .map(|o| (0..h).map(|j| dw[j * f + o].to_f64()).collect())
                    .collect(),
                bias: v[l.dense_b.clone()].iter().map(|x| x.to_f64()).collect(),
            },
            thresholds: None,
            imu_rate_hz: None,
            content_sha256: None,
        }
    }

    /// The same parameters in another precision.
    pub fn cast<U: Real>(&self) -> Params<U> {
        Params {
            layout: self.layout.clone(),
            values: self
                .values
                .iter()
                .map(|x| U::from_f64(x.to_f64()))
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arch() -> Architecture {
        Architecture {
            features: 3,
            hidden: 4,
            input_len: 5,
            output_len: 2,
        }
    }

    #[test]
    fn the_layout_tiles_the_vector_and_counts_like_pytorch() {
        let l = Layout::new(arch());
        let mut at = 0;
        for (_, r) in l.tensors() {
            assert_eq!(r.start, at);
            at = r.end;
        }
        assert_eq!(at, l.len);
        // PyTorch: enc 16*3 + 16*4 + 16 + 16, dec 16*4 * 2 + 32, dense 3*4 + 3.
        assert_eq!(l.len, 48 + 64 + 32 + 128 + 32 + 15);
    }

    #[test]
    fn model_round_trip_is_exact() {
        let p = Params::<f64>::init(arch(), 5);
        let norm = Normalisation {
            mean: vec![0.0; 3],
            std: vec![1.0; 3],
        };
        let m = p.to_model(norm);
        m.validate().unwrap();
        assert_eq!(Params::<f64>::from_model(&m), p);
        let bound = 0.5;
        assert!(p.values.iter().all(|x| x.abs() <= bound));
    }
}
