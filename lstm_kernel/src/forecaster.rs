//! The fast forward pass: an f32 LSTM autoencoder that owns every buffer it needs.
//!
//! # How it is fast
//! - **Cached input projections.** At 100 Hz the window slides by one sample a tick, so
//!   [`Forecaster::push`] projects only the new sample (`W_ih x + b_ih + b_hh`, 4H x F) into
//!   a ring of `input_len` projections; a forecast then runs only the recurrent half of each
//!   encoder step. For the paper's model that removes 25 x 76 x 6 multiply-adds a tick.
//! - **Decoder input projected once.** The decoder's input is the encoder's last hidden state
//!   at every step, so `W_ih h + b` is computed once per forecast (faer), not per step.
//! - **Fused gates.** The four gate rows stay in PyTorch order in one padded vector; the
//!   recurrent product for all four is one column-accumulated matrix-vector product
//!   (`W_hh` stored column-major, two independent accumulator chains per vector so the FMA
//!   latency is hidden), and one pass applies `a * tanh(z) + b` to all rows, where the
//!   sigmoid rows had `x / 2` folded into their weights at construction.
//! - **faer for the real matrix products**: the batched projection of a whole window
//!   ([`Forecaster::forecast_window`]), the decoder input projection, and the dense layer
//!   over all decoder steps at once.
//! - **SIMD chosen once.** AVX-512, AVX2+FMA or scalar, picked at construction
//!   ([`Forecaster::path`] says which); the same tests run every path.
//! - **Every window in flight, for large models** ([`EncoderSchedule::InFlight`]). At 100 Hz
//!   each forecast's window starts one sample after the last one's, so the encoder can keep
//!   `input_len` windows in flight and advance every one of them by one step at each
//!   [`Forecaster::push`]: the same multiply-adds a tick as running the window's steps in
//!   [`Forecaster::forecast`], as one product of `W_hh` with the `H x input_len` hidden
//!   states, so the recurrent weights are read once a tick instead of once a step. From 56
//!   units (49 KiB of recurrent weights, more than a core's L1 here) a tick costs 0.32 to
//!   0.61 of the steps at the forecast; at 19 to 48 units, where the weights stay in L1, the
//!   two are within the VM's spread (`benches/runs/2026-12-25-amd-epyc-zen5-schedules.md`).
//!   The two sum the recurrent products in different orders, so their forecasts differ in
//!   the low bits (within 2e-6, tested); the schedule is chosen by the model's size, never by
//!   timing.
//!
//! # Errors are results, not NaNs
//! A forecast is refused (never computed from a half-filled window) until `input_len`
//! samples were pushed, and while a non-finite sample is inside the window.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use thiserror::Error;

use crate::model::{GATES, LstmWeights, ModelError, ModelFile};
use crate::simd::{AlignedBuf, Backend, Kernel, KernelPath, MAX_LANES, Simd, round_up, tanh};

/// Building a [`Forecaster`] failed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum BuildForecasterError {
    /// The model is not valid.
    #[error("invalid model: {0}")]
    Model(#[from] ModelError),
    /// The requested kernel path needs instructions this CPU does not have.
    #[error("kernel path {0} is not supported by this CPU")]
    PathUnsupported(KernelPath),
    /// The warm-up forecast at construction failed (not expected for a valid model).
    #[error("the warm-up forecast failed")]
    WarmUp,
}

/// A sample handed to [`Forecaster::push`] has the wrong number of values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error("sample holds {found} values, the model has {expected} features")]
pub struct SampleLengthError {
    /// The model's feature count.
    pub expected: usize,
    /// What was given.
    pub found: usize,
}

/// Why [`Forecaster::forecast`] produced no forecast.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum ForecastError {
    /// Fewer than `input_len` samples were pushed since construction or the last reset.
    #[error("window holds {have} of {need} samples")]
    WindowFilling {
        /// Samples in the window.
        have: usize,
        /// `input_len`.
        need: usize,
    },
    /// A non-finite sample is inside the window; it leaves after `clean_in` more pushes.
    #[error("window holds a non-finite sample for {clean_in} more pushes")]
    NonFiniteInWindow {
        /// Pushes until the window is clean.
        clean_in: usize,
    },
    /// The window given to [`Forecaster::forecast_window`] has the wrong length.
    #[error("window holds {found} values, the model needs {expected}")]
    WindowLength {
        /// `input_len * features`.
        expected: usize,
        /// What was given.
        found: usize,
    },
}

/// When the encoder's recurrence runs (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncoderSchedule {
    /// [`Forecaster::forecast`] runs its window's `input_len` steps, reading the recurrent
    /// weights once a step; [`Forecaster::push`] only projects the new sample.
    AtForecast,
    /// [`Forecaster::push`] advances every window in flight by one step, in one product;
    /// [`Forecaster::forecast`] runs only the decoder. A push then costs the whole encoder
    /// even when not every push is forecast (`detector.forecast_every` above 1).
    InFlight,
}

impl EncoderSchedule {
    /// Units from which [`EncoderSchedule::InFlight`] is chosen: measured faster at 56, 61,
    /// 64, 96 and 128 units in every round, within the spread at 19 to 48; 49 to 55 not
    /// measured. Below it the steps stay at the forecast, as before the schedule existed.
    pub const IN_FLIGHT_FROM_HIDDEN: usize = 56;

    /// The faster schedule for a model of `hidden` units, forecast at every push.
    pub fn for_hidden(hidden: usize) -> EncoderSchedule {
        if hidden >= EncoderSchedule::IN_FLIGHT_FROM_HIDDEN {
            EncoderSchedule::InFlight
        } else {
            EncoderSchedule::AtForecast
        }
    }
}

/// The model's weights, rearranged for the kernel (f32, padded, gate-scaled).
#[derive(Clone)]
struct Weights {
    features: usize,
    hidden: usize,
    input_len: usize,
    output_len: usize,
    /// `4H` rounded up to [`MAX_LANES`].
    rows: usize,
    mean: Vec<f32>,
    inv_std: Vec<f32>,
    /// Encoder `W_ih`, column-major `rows x F`.
    enc_ih: AlignedBuf,
    /// Encoder `b_ih + b_hh`, `rows`.
    enc_bias: AlignedBuf,
    /// Encoder `W_hh`, column-major `rows x H`.
    enc_hh: AlignedBuf,
    dec_ih: AlignedBuf,
    dec_bias: AlignedBuf,
    dec_hh: AlignedBuf,
    /// Per-row activation `a * tanh(z) + b`: `a`.
    act_scale: AlignedBuf,
    /// Per-row activation: `b`.
    act_shift: AlignedBuf,
    /// Dense weight, column-major `F x H`.
    dense: Vec<f32>,
    dense_bias: Vec<f32>,
}

/// Everything that changes from tick to tick; sized once.
#[derive(Clone)]
struct State {
    /// `input_len` cached projections of `rows` each; slot `(head + k) % input_len` holds the
    /// k-th oldest sample.
    ring: AlignedBuf,
    head: usize,
    filled: usize,
    /// Pushes until the last non-finite sample has left the window (0: clean).
    dirty: usize,
    /// The newest sample, normalised (F).
    x: Vec<f32>,
    /// Gate pre-activations, then activations; long enough for the unaligned gate loads.
    gates: AlignedBuf,
    /// Hidden and cell state, padded to whole vectors.
    h: AlignedBuf,
    c: AlignedBuf,
    /// The encoder's last hidden state, the decoder's input (H).
    h_enc: AlignedBuf,
    /// Decoder input projection (rows).
    dec_proj: AlignedBuf,
    /// Decoder hidden states, column-major `H x output_len`.
    dec_h: Vec<f32>,
    /// The forecast, row-major `output_len x F` (= column-major `F x output_len`).
    out: Vec<f32>,
    /// A window handed to `forecast_window`, normalised, column-major `F x input_len`.
    window_norm: Vec<f32>,
    /// [`EncoderSchedule::InFlight`] only (empty otherwise): every window's gates, a column
    /// of `flight_stride` each, and its hidden and cell state, a column of
    /// `round_up(H, MAX_LANES)` each; `input_len` columns.
    flight_gates: AlignedBuf,
    flight_h: AlignedBuf,
    flight_c: AlignedBuf,
    flight_stride: usize,
    /// The column of the window the next push starts.
    flight_next: usize,
    /// Pushes since the windows in flight were last emptied (reset, `forecast_window`),
    /// up to `input_len`: at `input_len` the window that just took its last sample is the
    /// current window, and its last hidden state is in `h_enc`.
    flight_pushes: usize,
}

/// The allocation-free f32 forecaster. Build it once from a model; then per tick
/// [`push`](Forecaster::push) the new raw sample and call [`forecast`](Forecaster::forecast).
#[derive(Clone)]
pub struct Forecaster {
    w: Weights,
    s: State,
    backend: Backend,
    schedule: EncoderSchedule,
}

impl std::fmt::Debug for Forecaster {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Forecaster")
            .field("path", &self.backend.path())
            .field("schedule", &self.schedule)
            .field("features", &self.w.features)
            .field("hidden", &self.w.hidden)
            .field("input_len", &self.w.input_len)
            .field("output_len", &self.w.output_len)
            .field("filled", &self.s.filled)
            .finish_non_exhaustive()
    }
}

impl Forecaster {
    /// Validates the model and builds a forecaster on the widest path this CPU runs.
    pub fn new(model: &ModelFile) -> Result<Forecaster, BuildForecasterError> {
        Forecaster::with_path(model, KernelPath::detect())
    }

    /// Builds a forecaster on a given path (tests and benchmarks compare paths), with the
    /// encoder schedule of the model's size ([`EncoderSchedule::for_hidden`]).
    pub fn with_path(
        model: &ModelFile,
        path: KernelPath,
    ) -> Result<Forecaster, BuildForecasterError> {
        let schedule = EncoderSchedule::for_hidden(model.architecture.hidden);
        Forecaster::with_schedule(model, path, schedule)
    }

    /// Builds a forecaster on a given path and encoder schedule.
    pub fn with_schedule(
        model: &ModelFile,
        path: KernelPath,
        schedule: EncoderSchedule,
    ) -> Result<Forecaster, BuildForecasterError> {
        model.validate()?;
        let backend = Backend::new(path).ok_or(BuildForecasterError::PathUnsupported(path))?;
        let w = Weights::new(model);
        let s = State::new(&w, schedule);
        let mut f = Forecaster {
            w,
            s,
            backend,
            schedule,
        };
        f.warm_up().map_err(|_| BuildForecasterError::WarmUp)?;
        Ok(f)
    }

    /// Runs one forecast on a window at the normalisation mean and empties the window.
    /// Construction does this on the constructing thread. Call it once more, at init, when
    /// the ticks run on another thread: faer's matrix-product kernel (private-gemm-x86)
    /// allocates a 4 MiB thread-local scratch buffer on its first use on each thread, and
    /// that must not happen on the first tick. Allocates only that once per thread (and a
    /// small temporary window).
    pub fn warm_up(&mut self) -> Result<(), ForecastError> {
        let mean: Vec<f32> = self
            .w
            .mean
            .iter()
            .copied()
            .cycle()
            .take(self.w.input_len * self.w.features)
            .collect();
        self.forecast_window(&mean)?;
        if self.schedule == EncoderSchedule::InFlight {
            // The windows in flight run their own product: warm it too.
            self.reset();
            for sample in mean.chunks_exact(self.w.features) {
                self.push_checked(sample);
            }
            self.forecast()?;
        }
        self.reset();
        Ok(())
    }

    /// The kernel path chosen at construction.
    pub fn path(&self) -> KernelPath {
        self.backend.path()
    }

    /// The encoder schedule chosen at construction.
    pub fn schedule(&self) -> EncoderSchedule {
        self.schedule
    }

    /// Features per sample.
    pub fn features(&self) -> usize {
        self.w.features
    }

    /// Samples per input window.
    pub fn input_len(&self) -> usize {
        self.w.input_len
    }

    /// Samples per forecast.
    pub fn output_len(&self) -> usize {
        self.w.output_len
    }

    /// Samples currently in the window (at most `input_len`).
    pub fn filled(&self) -> usize {
        self.s.filled
    }

    /// Empties the window (after a gap in the input, say); the next `input_len` pushes
    /// refill it.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn reset(&mut self) {
        self.s.head = 0;
        self.s.filled = 0;
        self.s.dirty = 0;
        self.s.flight_pushes = 0;
    }

    /// Writes `raw` (sensor units) in the model's normalised units into `out`.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn normalise(&self, raw: &[f32], out: &mut [f32]) -> Result<(), SampleLengthError> {
        self.check_sample(raw)?;
        self.check_sample(out)?;
        normalise_into(&self.w, raw, out);
        Ok(())
    }

    /// Adds one raw sample (sensor units, `features` values) to the window, dropping the
    /// oldest once it is full, and caches its input projection.
    ///
    /// A sample with a NaN or infinite value is taken (so the window stays aligned with
    /// the sample stream) but marks the window unusable until it has slid out.
    ///
    /// # Real-time
    /// Does not allocate, lock or block: one `4H x F` matrix-vector product; with
    /// [`EncoderSchedule::InFlight`] also one step of every window in flight (one `4H x H`
    /// by `H x input_len` product and `input_len` cell updates).
    pub fn push(&mut self, raw: &[f32]) -> Result<(), SampleLengthError> {
        self.check_sample(raw)?;
        self.push_checked(raw);
        Ok(())
    }

    /// [`Forecaster::push`] of a sample known to hold `features` values.
    ///
    /// # Real-time
    /// Does not allocate, lock or block: as [`Forecaster::push`].
    fn push_checked(&mut self, raw: &[f32]) {
        let (w, s) = (&self.w, &mut self.s);
        let slot = if s.filled < w.input_len {
            s.filled += 1;
            (s.head + s.filled - 1) % w.input_len
        } else {
            let oldest = s.head;
            s.head = (s.head + 1) % w.input_len;
            oldest
        };
        s.dirty = s.dirty.saturating_sub(1);
        if raw.iter().any(|v| !v.is_finite()) {
            s.dirty = w.input_len;
            s.x.fill(0.0);
        } else {
            normalise_into(w, raw, &mut s.x);
        }
        let dst = &mut s.ring[slot * w.rows..(slot + 1) * w.rows];
        self.backend.run(ProjectSample {
            dst,
            bias: &w.enc_bias,
            cols: &w.enc_ih,
            x: &s.x,
        });
        if self.schedule == EncoderSchedule::InFlight {
            self.advance_in_flight(slot);
        }
    }

    /// Every window in flight takes the sample whose projection is in ring slot `slot`: the
    /// window it starts from a zero state, the others one step on; then the window that took
    /// its `input_len`-th sample leaves its last hidden state in `h_enc`.
    ///
    /// # Real-time
    /// Does not allocate, lock or block (faer's scratch is warmed up at construction).
    fn advance_in_flight(&mut self, slot: usize) {
        let (w, s) = (&self.w, &mut self.s);
        let (rows, hidden, windows) = (w.rows, w.hidden, w.input_len);
        let (stride, state) = (s.flight_stride, round_up(hidden, MAX_LANES));
        let start = s.flight_next;
        s.flight_h[start * state..(start + 1) * state].fill(0.0);
        s.flight_c[start * state..(start + 1) * state].fill(0.0);
        let proj = &s.ring[slot * rows..(slot + 1) * rows];
        for column in s.flight_gates.chunks_exact_mut(stride) {
            column[..rows].copy_from_slice(proj);
        }
        matmul(
            MatMut::from_column_major_slice_with_stride_mut(
                &mut s.flight_gates,
                rows,
                windows,
                stride,
            ),
            Accum::Add,
            MatRef::from_column_major_slice(&w.enc_hh, rows, hidden),
            MatRef::from_column_major_slice_with_stride(&s.flight_h, hidden, windows, state),
            1.0f32,
            Par::Seq,
        );
        self.backend.run(CellsInFlight { w, s: &mut *s });
        s.flight_next = if start + 1 == windows { 0 } else { start + 1 };
        s.flight_pushes = (s.flight_pushes + 1).min(windows);
        if s.flight_pushes == windows {
            // The window started `input_len - 1` pushes ago, in the column after `start`.
            let done = s.flight_next * state;
            s.h_enc.copy_from_slice(&s.flight_h[done..done + hidden]);
        }
    }

    /// Forecasts `output_len` samples from the current window; the result is row-major
    /// `output_len x features`, in normalised units, valid until the next call.
    ///
    /// # Real-time
    /// Does not allocate, lock or block. About `4H (H (input_len + output_len) + H) +
    /// F H output_len` multiply-adds (45 k for the paper's model); with
    /// [`EncoderSchedule::InFlight`] the encoder's `4H H input_len` of them ran at the pushes
    /// (but after a `forecast_window`, until `input_len` pushes have refilled the flight).
    pub fn forecast(&mut self) -> Result<&[f32], ForecastError> {
        if self.s.filled < self.w.input_len {
            return Err(ForecastError::WindowFilling {
                have: self.s.filled,
                need: self.w.input_len,
            });
        }
        if self.s.dirty > 0 {
            return Err(ForecastError::NonFiniteInWindow {
                clean_in: self.s.dirty,
            });
        }
        let (w, s) = (&self.w, &mut self.s);
        // In flight, the current window's encoder ran at the pushes; after a
        // `forecast_window` (or before `input_len` pushes) its steps run here.
        if self.schedule == EncoderSchedule::AtForecast || s.flight_pushes < w.input_len {
            self.backend.run(Encode { w, s: &mut *s });
        }
        // The decoder's input is the same vector at every step: project it once.
        affine(&mut s.dec_proj, &w.dec_bias, &w.dec_ih, &s.h_enc, 1);
        self.backend.run(DecodeSteps { w, s: &mut *s });
        // The dense layer for all decoder steps in one product.
        affine(&mut s.out, &w.dense_bias, &w.dense, &s.dec_h, w.output_len);
        Ok(&self.s.out)
    }

    /// Replaces the window with `window` (raw, row-major `input_len x features`, oldest
    /// first), projecting all samples in one faer product, and forecasts. For offline use:
    /// evaluation, training checks, the golden tests. The window is judged as if its samples
    /// had been pushed: one with a non-finite value refuses the forecast.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn forecast_window(&mut self, window: &[f32]) -> Result<&[f32], ForecastError> {
        let (w, s) = (&self.w, &mut self.s);
        let expected = w.input_len * w.features;
        if window.len() != expected {
            return Err(ForecastError::WindowLength {
                expected,
                found: window.len(),
            });
        }
        s.head = 0;
        s.filled = w.input_len;
        // The windows in flight are not this window's: its steps run in `forecast`, and the
        // next `input_len` pushes fill the flight again.
        s.flight_pushes = 0;
        // Pushed samples: the k-th oldest leaves the window after k + 1 more pushes.
        s.dirty = window
            .chunks_exact(w.features)
            .rposition(|raw| raw.iter().any(|v| !v.is_finite()))
            .map_or(0, |k| k + 1);
        for (raw, norm) in window
            .chunks_exact(w.features)
            .zip(s.window_norm.chunks_exact_mut(w.features))
        {
            normalise_into(w, raw, norm);
        }
        affine(
            &mut s.ring,
            &w.enc_bias,
            &w.enc_ih,
            &s.window_norm,
            w.input_len,
        );
        self.forecast()
    }

    fn check_sample(&self, v: &[f32]) -> Result<(), SampleLengthError> {
        if v.len() == self.w.features {
            Ok(())
        } else {
            Err(SampleLengthError {
                expected: self.w.features,
                found: v.len(),
            })
        }
    }
}

/// A [`Forecaster`] whose model is proved, once at construction, to take exactly `F` values
/// per sample: [`FixedForecaster::push`] and [`FixedForecaster::normalise`] take `&[f32; F]`
/// and have nothing left to refuse, so a caller on the tick has no error to drop.
#[derive(Debug, Clone)]
pub struct FixedForecaster<const F: usize> {
    inner: Forecaster,
}

impl<const F: usize> FixedForecaster<F> {
    /// Takes `forecaster` when its model has `F` features per sample.
    ///
    /// # Errors
    /// [`SampleLengthError`] (the model's features expected, `F` found) otherwise.
    pub fn new(forecaster: Forecaster) -> Result<FixedForecaster<F>, SampleLengthError> {
        forecaster.check_sample(&[0.0; F])?;
        Ok(FixedForecaster { inner: forecaster })
    }

    /// The forecaster inside, to read its shape and path.
    pub fn forecaster(&self) -> &Forecaster {
        &self.inner
    }

    /// As [`Forecaster::warm_up`].
    ///
    /// # Errors
    /// As [`Forecaster::warm_up`]: never for a model that built.
    pub fn warm_up(&mut self) -> Result<(), ForecastError> {
        self.inner.warm_up()
    }

    /// As [`Forecaster::reset`].
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn reset(&mut self) {
        self.inner.reset();
    }

    /// As [`Forecaster::normalise`], for a sample of `F` values.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn normalise(&self, raw: &[f32; F], out: &mut [f32; F]) {
        normalise_into(&self.inner.w, raw, out);
    }

    /// As [`Forecaster::push`], for a sample of `F` values.
    ///
    /// # Real-time
    /// Does not allocate, lock or block: as [`Forecaster::push`] (with
    /// [`EncoderSchedule::InFlight`], the whole encoder's multiply-adds).
    pub fn push(&mut self, raw: &[f32; F]) {
        self.inner.push_checked(raw);
    }

    /// As [`Forecaster::forecast`].
    ///
    /// # Errors
    /// As [`Forecaster::forecast`]: while the window fills or holds a non-finite sample.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn forecast(&mut self) -> Result<&[f32], ForecastError> {
        self.inner.forecast()
    }
}

/// The sigmoid gates' activation `0.5 * tanh(z) + 0.5` with `z = x / 2` folded into the
/// weights, and the cell gate's plain `tanh`: (pre-scale of the weights, a, b) per gate.
fn gate_activation(gate: usize) -> (f64, f32, f32) {
    const CELL_GATE: usize = 2; // i, f, g, o
    if gate == CELL_GATE {
        (1.0, 1.0, 0.0)
    } else {
        (0.5, 0.5, 0.5)
    }
}

impl Weights {
    fn new(model: &ModelFile) -> Weights {
        let a = model.architecture;
        let (features, hidden) = (a.features, a.hidden);
        let rows = round_up(GATES * hidden, MAX_LANES);
        let mut act_scale = AlignedBuf::zeroed(rows);
        let mut act_shift = AlignedBuf::zeroed(rows);
        for r in 0..GATES * hidden {
            let (_, scale, shift) = gate_activation(r / hidden);
            act_scale[r] = scale;
            act_shift[r] = shift;
        }
        let (enc_ih, enc_hh, enc_bias) = lstm_columns(&model.encoder, rows, features, hidden);
        let (dec_ih, dec_hh, dec_bias) = lstm_columns(&model.decoder, rows, hidden, hidden);
        let mut dense = vec![0.0; features * hidden];
        for (r, row) in model.dense.weight.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                dense[j * features + r] = v as f32;
            }
        }
        let n = &model.normalisation;
        Weights {
            features,
            hidden,
            input_len: a.input_len,
            output_len: a.output_len,
            rows,
            mean: n.mean.iter().map(|&m| m as f32).collect(),
            inv_std: n.std.iter().map(|&s| (1.0 / s) as f32).collect(),
            enc_ih,
            enc_bias,
            enc_hh,
            dec_ih,
            dec_bias,
            dec_hh,
            act_scale,
            act_shift,
            dense,
            dense_bias: model.dense.bias.iter().map(|&b| b as f32).collect(),
        }
    }
}

/// An LSTM's `W_ih` and `W_hh` as padded column-major matrices and its summed bias, each
/// row pre-scaled for its gate's activation.
fn lstm_columns(
    w: &LstmWeights,
    rows: usize,
    input: usize,
    hidden: usize,
) -> (AlignedBuf, AlignedBuf, AlignedBuf) {
    let columns = |m: &[Vec<f64>], cols: usize| {
        let mut out = AlignedBuf::zeroed(rows * cols);
        for (r, row) in m.iter().enumerate() {
            let (pre, _, _) = gate_activation(r / hidden);
            for (j, &v) in row.iter().enumerate() {
                out[j * rows + r] = (v * pre) as f32;
            }
        }
        out
    };
    let mut bias = AlignedBuf::zeroed(rows);
    for (r, (bi, bh)) in w.bias_ih.iter().zip(&w.bias_hh).enumerate() {
        let (pre, _, _) = gate_activation(r / hidden);
        bias[r] = ((bi + bh) * pre) as f32;
    }
    (
        columns(&w.weight_ih, input),
        columns(&w.weight_hh, hidden),
        bias,
    )
}

impl State {
    fn new(w: &Weights, schedule: EncoderSchedule) -> State {
        let padded_hidden = round_up(w.hidden, MAX_LANES);
        // A gate column as `gates` below is one, rounded to whole vectors.
        let stride = round_up(w.rows.max(3 * w.hidden + padded_hidden), MAX_LANES);
        let columns = match schedule {
            EncoderSchedule::InFlight => w.input_len,
            EncoderSchedule::AtForecast => 0,
        };
        State {
            ring: AlignedBuf::zeroed(w.rows * w.input_len),
            head: 0,
            filled: 0,
            dirty: 0,
            x: vec![0.0; w.features],
            // The cell update loads each gate's units at offsets H, 2H, 3H, a whole vector
            // at a time: the tail past `rows` stays zero and is never written.
            gates: AlignedBuf::zeroed(w.rows.max(3 * w.hidden + padded_hidden)),
            h: AlignedBuf::zeroed(padded_hidden),
            c: AlignedBuf::zeroed(padded_hidden),
            h_enc: AlignedBuf::zeroed(w.hidden),
            dec_proj: AlignedBuf::zeroed(w.rows),
            dec_h: vec![0.0; w.hidden * w.output_len],
            out: vec![0.0; w.features * w.output_len],
            window_norm: vec![0.0; w.features * w.input_len],
            flight_gates: AlignedBuf::zeroed(stride * columns),
            flight_h: AlignedBuf::zeroed(padded_hidden * columns),
            flight_c: AlignedBuf::zeroed(padded_hidden * columns),
            flight_stride: stride,
            flight_next: 0,
            flight_pushes: 0,
        }
    }
}

/// `dst = bias + A X` for each of `n` columns, with faer: `A` column-major with
/// `bias.len()` rows, `X` column-major with `A`'s column count as rows and `n` columns,
/// `dst` column-major `bias.len() x n`. Allocation-free (faer's per-thread scratch aside,
/// see [`Forecaster::warm_up`]).
fn affine(dst: &mut [f32], bias: &[f32], a: &[f32], x: &[f32], n: usize) {
    let rows = bias.len();
    let k = x.len() / n;
    for column in dst.chunks_exact_mut(rows) {
        column.copy_from_slice(bias);
    }
    matmul(
        MatMut::from_column_major_slice_mut(dst, rows, n),
        Accum::Add,
        MatRef::from_column_major_slice(a, rows, k),
        MatRef::from_column_major_slice(x, k, n),
        1.0f32,
        Par::Seq,
    );
}

fn normalise_into(w: &Weights, raw: &[f32], out: &mut [f32]) {
    for (((o, &x), &m), &k) in out.iter_mut().zip(raw).zip(&w.mean).zip(&w.inv_std) {
        *o = (x - m) * k;
    }
}

/// `dst = bias + W_ih x`: one new sample's input projection.
struct ProjectSample<'a> {
    dst: &'a mut [f32],
    bias: &'a [f32],
    cols: &'a [f32],
    x: &'a [f32],
}

impl Kernel for ProjectSample<'_> {
    #[inline(always)]
    fn run<S: Simd>(self, s: S) {
        matvec(s, self.dst, self.bias, self.cols, self.x);
    }
}

/// The encoder's recurrence over the cached projections, oldest first, from a zero state;
/// leaves the last hidden state in `h_enc`.
struct Encode<'a> {
    w: &'a Weights,
    s: &'a mut State,
}

impl Kernel for Encode<'_> {
    #[inline(always)]
    fn run<S: Simd>(self, simd: S) {
        let (w, s) = (self.w, self.s);
        let rows = w.rows;
        s.c.fill(0.0);
        let mut slot = s.head;
        for k in 0..w.input_len {
            let proj = &s.ring[slot * rows..(slot + 1) * rows];
            slot = if slot + 1 == w.input_len { 0 } else { slot + 1 };
            if k == 0 {
                // h = 0: the recurrent product vanishes.
                s.gates[..rows].copy_from_slice(proj);
            } else {
                matvec(
                    simd,
                    &mut s.gates[..rows],
                    proj,
                    &w.enc_hh,
                    &s.h[..w.hidden],
                );
            }
            lstm_cell(simd, w, &mut s.gates, &mut s.c, &mut s.h);
        }
        s.h_enc.copy_from_slice(&s.h[..w.hidden]);
    }
}

/// The cell update of every window in flight, on its column of gates (already the
/// projection plus the recurrent product) and of state.
struct CellsInFlight<'a> {
    w: &'a Weights,
    s: &'a mut State,
}

impl Kernel for CellsInFlight<'_> {
    #[inline(always)]
    fn run<S: Simd>(self, simd: S) {
        let (w, s) = (self.w, self.s);
        let state = round_up(w.hidden, MAX_LANES);
        for ((gates, c), h) in s
            .flight_gates
            .chunks_exact_mut(s.flight_stride)
            .zip(s.flight_c.chunks_exact_mut(state))
            .zip(s.flight_h.chunks_exact_mut(state))
        {
            lstm_cell(simd, w, gates, c, h);
        }
    }
}

/// The decoder's recurrence on its projected input, from a zero state; stores every
/// step's hidden state as a column of `dec_h`.
struct DecodeSteps<'a> {
    w: &'a Weights,
    s: &'a mut State,
}

impl Kernel for DecodeSteps<'_> {
    #[inline(always)]
    fn run<S: Simd>(self, simd: S) {
        let (w, s) = (self.w, self.s);
        let (rows, hidden) = (w.rows, w.hidden);
        s.c.fill(0.0);
        for k in 0..w.output_len {
            if k == 0 {
                s.gates[..rows].copy_from_slice(&s.dec_proj);
            } else {
                matvec(
                    simd,
                    &mut s.gates[..rows],
                    &s.dec_proj,
                    &w.dec_hh,
                    &s.h[..hidden],
                );
            }
            lstm_cell(simd, w, &mut s.gates, &mut s.c, &mut s.h);
            s.dec_h[k * hidden..(k + 1) * hidden].copy_from_slice(&s.h[..hidden]);
        }
    }
}

/// Most vectors accumulated at once by [`matvec`]: 5 vectors x 2 chains = 10 independent FMA
/// chains (enough to cover the FMA latency on two ports) and 12 of 16 (AVX2) or 32 (AVX-512)
/// registers with the two broadcast inputs.
const MAX_BLOCK: usize = 5;

/// `y_out = y_in + A x` with `A` column-major, `y_out.len()` rows (a multiple of the
/// vector width) by `x.len()` columns.
///
/// The row vectors are split into passes as even as [`MAX_BLOCK`] allows (10 AVX2 vectors of
/// the paper model's 80 rows: 5 + 5, where blocks of 4 left 4 + 4 + 1 + 1; 5 AVX-512 vectors:
/// one pass, where they left 4 + 1). A pass of one vector has two chains, which wait on the
/// FMA latency: it cost about as much as a pass of four. A row's sum does not depend on the
/// pass it is in, so the result is the same to the bit.
#[inline(always)]
fn matvec<S: Simd>(s: S, y_out: &mut [f32], y_in: &[f32], a: &[f32], x: &[f32]) {
    let vectors = y_out.len() / S::LANES;
    let passes = vectors.div_ceil(MAX_BLOCK);
    let mut off = 0;
    for p in 0..passes {
        // Pass p takes its share of what is left: sizes differ by at most one.
        let size = (vectors - off / S::LANES).div_ceil(passes - p);
        match size {
            5 => matvec_block::<S, 5>(s, y_out, y_in, a, x, off),
            4 => matvec_block::<S, 4>(s, y_out, y_in, a, x, off),
            3 => matvec_block::<S, 3>(s, y_out, y_in, a, x, off),
            2 => matvec_block::<S, 2>(s, y_out, y_in, a, x, off),
            _ => matvec_block::<S, 1>(s, y_out, y_in, a, x, off),
        }
        off += size * S::LANES;
    }
}

/// Rows `off .. off + B * LANES` of [`matvec`], accumulating even and odd columns in
/// separate registers.
#[inline(always)]
fn matvec_block<S: Simd, const B: usize>(
    s: S,
    y_out: &mut [f32],
    y_in: &[f32],
    a: &[f32],
    x: &[f32],
    off: usize,
) {
    let rows = y_out.len();
    let l = S::LANES;
    let mut even = [s.splat(0.0); B];
    let mut odd = [s.splat(0.0); B];
    for (v, acc) in even.iter_mut().enumerate() {
        *acc = s.load(&y_in[off + v * l..]);
    }
    let mut pairs = x.chunks_exact(2);
    let mut col = off;
    for p in &mut pairs {
        let (x0, x1) = (s.splat(p[0]), s.splat(p[1]));
        // Each column's block sliced to its exact length once: the loads below then need no
        // bounds check of their own (v * l + l <= B * l is known at compile time).
        let (c0, c1) = (&a[col..col + B * l], &a[col + rows..col + rows + B * l]);
        for v in 0..B {
            even[v] = s.mul_add(s.load(&c0[v * l..]), x0, even[v]);
            odd[v] = s.mul_add(s.load(&c1[v * l..]), x1, odd[v]);
        }
        col += 2 * rows;
    }
    if let [last] = pairs.remainder() {
        let x0 = s.splat(*last);
        let c0 = &a[col..col + B * l];
        for (v, acc) in even.iter_mut().enumerate() {
            *acc = s.mul_add(s.load(&c0[v * l..]), x0, *acc);
        }
    }
    for v in 0..B {
        s.store(&mut y_out[off + v * l..], s.add(even[v], odd[v]));
    }
}

/// Gate activations for all rows, then `c = f c + i g`, `h = o tanh(c)` for every unit.
#[inline(always)]
fn lstm_cell<S: Simd>(s: S, w: &Weights, gates: &mut [f32], c: &mut [f32], h: &mut [f32]) {
    let l = S::LANES;
    // Exact-length chunks: the loads and stores need no bounds check of their own.
    let rows = w.rows;
    for ((z, scale), shift) in gates[..rows]
        .chunks_exact_mut(l)
        .zip(w.act_scale[..rows].chunks_exact(l))
        .zip(w.act_shift[..rows].chunks_exact(l))
    {
        let act = s.mul_add(s.load(scale), tanh(s, s.load(z)), s.load(shift));
        s.store(z, act);
    }
    // Lanes past `hidden` compute on neighbouring gates' values: finite, and never read
    // back as state (every consumer reads `h[..hidden]`).
    let hid = w.hidden;
    for u in (0..round_up(hid, l)).step_by(l) {
        let i = s.load(&gates[u..u + l]);
        let f = s.load(&gates[hid + u..hid + u + l]);
        let g = s.load(&gates[2 * hid + u..2 * hid + u + l]);
        let o = s.load(&gates[3 * hid + u..3 * hid + u + l]);
        let (c, h) = (&mut c[u..u + l], &mut h[u..u + l]);
        let c_new = s.mul_add(f, s.load(c), s.mul(i, g));
        s.store(c, c_new);
        s.store(h, s.mul(o, tanh(s, c_new)));
    }
}
