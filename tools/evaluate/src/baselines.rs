//! The baseline detectors the shipped supervisor is compared with, on the same trials and the
//! same inputs: the tilt guard's roll and pitch and the forecaster's residuals, as one
//! supervisor tick produces them (so every detector sees the same attitude estimate and the
//! same forecasts).
//!
//! - [`TiltLimit`] with a hold time: PX4's failure detector style (roll or pitch beyond an
//!   angle for 0.3 s, `FD_FAIL_R`/`FD_FAIL_P` with `FD_FAIL_R_TTRI`); with no hold, ArduRover's
//!   `CRASH_ANGLE` style. Both latch, as the autopilots do (termination, disarm).
//! - [`FixedThresholds`]: the paper's fixed per-axis MSE or MAE table; a stop while any axis is
//!   over (the paper flags samples; it has no policy).
//! - [`Telemanom`]: Hundman et al.'s nonparametric dynamic threshold on exponentially
//!   smoothed errors, per axis.

use std::collections::VecDeque;

use tipguard_policies::{Residual, TiltReading};
use tipguard_wire::{AXES, Level};

/// What a detector sees of one tick.
#[derive(Debug, Clone, Copy)]
pub struct DetectorInput<'a> {
    /// The sample's stamp, ns.
    pub stamp_ns: u64,
    /// The residual completed on this tick, if any.
    pub residual: Option<&'a Residual<AXES>>,
    /// The tilt guard's reading, if the sample was accepted.
    pub tilt: Option<&'a TiltReading>,
}

/// A detector run sample by sample over a trial.
pub trait Detector {
    /// Name in reports.
    fn name(&self) -> String;
    /// The level after this tick.
    fn step(&mut self, input: &DetectorInput) -> Level;
}

/// Roll or pitch beyond `angle_rad` for `hold_ns` latches an EmergencyStop.
#[derive(Debug, Clone)]
pub struct TiltLimit {
    name: String,
    angle_rad: f32,
    hold_ns: u64,
    over_since_ns: Option<u64>,
    latched: bool,
}

impl TiltLimit {
    /// PX4 style: beyond `angle_rad` for 0.3 s.
    pub fn px4(angle_rad: f32) -> TiltLimit {
        TiltLimit::new(
            format!("px4_tilt_{:.0}deg_0.3s", angle_rad.to_degrees()),
            angle_rad,
            300_000_000,
        )
    }

    /// ArduRover style: beyond `angle_rad`, immediately.
    pub fn ardurover(angle_rad: f32) -> TiltLimit {
        TiltLimit::new(
            format!("ardurover_crash_angle_{:.0}deg", angle_rad.to_degrees()),
            angle_rad,
            0,
        )
    }

    /// Beyond `angle_rad` for `hold_ns`.
    pub fn new(name: String, angle_rad: f32, hold_ns: u64) -> TiltLimit {
        TiltLimit {
            name,
            angle_rad,
            hold_ns,
            over_since_ns: None,
            latched: false,
        }
    }
}

impl Detector for TiltLimit {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn step(&mut self, input: &DetectorInput) -> Level {
        if let Some(t) = input.tilt {
            if t.roll_rad.abs() > self.angle_rad || t.pitch_rad.abs() > self.angle_rad {
                let since = *self.over_since_ns.get_or_insert(input.stamp_ns);
                if input.stamp_ns - since >= self.hold_ns {
                    self.latched = true;
                }
            } else {
                self.over_since_ns = None;
            }
        }
        if self.latched {
            Level::EmergencyStop
        } else {
            Level::Nominal
        }
    }
}

/// Which error of a forecast a threshold applies to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// Mean squared error over the horizon.
    Mse,
    /// Mean absolute error over the horizon.
    Mae,
}

impl ErrorKind {
    fn of(self, r: &Residual<AXES>) -> [f32; AXES] {
        match self {
            ErrorKind::Mse => r.mse,
            ErrorKind::Mae => r.mae,
        }
    }

    fn name(self) -> &'static str {
        match self {
            ErrorKind::Mse => "mse",
            ErrorKind::Mae => "mae",
        }
    }
}

/// A stop while any axis's error is over its fixed threshold (the flag holds until the next
/// completed forecast).
#[derive(Debug, Clone)]
pub struct FixedThresholds {
    kind: ErrorKind,
    thresholds: [f32; AXES],
    flagged: bool,
}

impl FixedThresholds {
    /// The paper's table for `kind`: MSE 0.04 0.04 0.04 0.02 0.05 0.04, MAE 0.25 on every axis.
    pub fn paper(kind: ErrorKind) -> FixedThresholds {
        let thresholds = match kind {
            ErrorKind::Mse => tipguard_policies::PAPER_MSE_THRESHOLD,
            ErrorKind::Mae => tipguard_policies::PAPER_MAE_THRESHOLD,
        }
        .map(|t| t as f32);
        FixedThresholds {
            kind,
            thresholds,
            flagged: false,
        }
    }
}

impl Detector for FixedThresholds {
    fn name(&self) -> String {
        format!("paper_fixed_{}", self.kind.name())
    }

    fn step(&mut self, input: &DetectorInput) -> Level {
        if let Some(r) = input.residual {
            let errors = self.kind.of(r);
            // A NaN error (a diverged forecast) is over any threshold.
            self.flagged = errors
                .iter()
                .zip(&self.thresholds)
                .any(|(e, t)| e.is_nan() || e > t);
        }
        if self.flagged {
            Level::EmergencyStop
        } else {
            Level::Nominal
        }
    }
}

/// Telemanom's dynamic threshold (Hundman et al., KDD 2018), per axis, on the MAE of each
/// completed forecast:
///
/// - errors are smoothed with an exponentially weighted moving average (`alpha`);
/// - every `refit_every` forecasts, over the last `window` smoothed errors of an axis, the
///   threshold is `mean + z std` with `z` in `z_candidates` chosen to maximise
///   `(d_mean / mean + d_std / std) / (n_above + n_sequences^2)`, where `d_mean` and `d_std`
///   are the drops of mean and standard deviation when the errors above the threshold are
///   removed, `n_above` their count and `n_sequences` the number of runs they form;
/// - a stop while any axis's smoothed error is above its threshold.
///
/// Left out from the original: the anomaly-pruning step (`p = 0.13`) and the labelled
/// minimum-score filter, which need a whole test set in hand rather than a stream.
#[derive(Debug, Clone)]
pub struct Telemanom {
    alpha: f32,
    window: usize,
    refit_every: usize,
    smoothed: [f32; AXES],
    history: VecDeque<[f32; AXES]>,
    /// One axis's errors for a refit, kept between refits.
    errors: Vec<f32>,
    thresholds: [f32; AXES],
    since_refit: usize,
    flagged: bool,
}

impl Telemanom {
    /// The candidate `z` values: 2.5 to 10 in steps of 0.5, as the original's search.
    pub const Z_CANDIDATES: [f32; 16] = [
        2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0, 6.5, 7.0, 7.5, 8.0, 8.5, 9.0, 9.5, 10.0,
    ];

    /// `alpha` 0.1, a window of 2,000 forecasts (20 s at 100 Hz), refit every 100 (1 s).
    pub fn new() -> Telemanom {
        Telemanom::with(0.1, 2_000, 100)
    }

    /// A Telemanom detector with explicit settings.
    pub fn with(alpha: f32, window: usize, refit_every: usize) -> Telemanom {
        Telemanom {
            alpha,
            window,
            refit_every: refit_every.max(1),
            smoothed: [0.0; AXES],
            history: VecDeque::with_capacity(window),
            errors: Vec::with_capacity(window),
            thresholds: [f32::INFINITY; AXES],
            since_refit: 0,
            flagged: false,
        }
    }

    fn refit(&mut self) {
        for axis in 0..AXES {
            self.errors.clear();
            self.errors.extend(self.history.iter().map(|e| e[axis]));
            self.thresholds[axis] = dynamic_threshold(&self.errors);
        }
    }
}

impl Default for Telemanom {
    fn default() -> Self {
        Telemanom::new()
    }
}

/// Telemanom's threshold over one axis's smoothed errors (infinite while fewer than 10).
///
/// One pass: each error falls in the bucket of how many candidate thresholds it reaches, and
/// the counts, sums and run starts per bucket give every candidate's score (the direct form,
/// one pass per candidate, is the test oracle).
pub fn dynamic_threshold(errors: &[f32]) -> f32 {
    const Z: usize = Telemanom::Z_CANDIDATES.len();
    if errors.len() < 10 {
        return f32::INFINITY;
    }
    let (mean, std) = mean_std(errors.iter().copied());
    if std.is_nan() || std <= 0.0 {
        return f32::INFINITY;
    }
    let epsilon: [f64; Z] = Telemanom::Z_CANDIDATES.map(|z| mean + z as f64 * std);
    // Bucket b: the error reaches epsilon[j] (e >= epsilon[j]) exactly for j < b.
    let (mut count, mut sum, mut sum2) = ([0usize; Z + 1], [0f64; Z + 1], [0f64; Z + 1]);
    // starts[j]: runs of errors at or above epsilon[j].
    let mut starts = [0usize; Z];
    let mut previous = 0;
    // Bucket 0 (below every candidate) holds nearly every error: its sums stay in registers,
    // in the same order, so the result is the same to the bit; the others go through memory.
    // (A NaN error would fall in bucket 0 too, as `partition_point` puts it, though its NaN
    // standard deviation returns above.)
    let (mut count0, mut sum0, mut sum20) = (0usize, 0f64, 0f64);
    for &e in errors {
        let e = e as f64;
        if e.is_nan() || e < epsilon[0] {
            count0 += 1;
            sum0 += e;
            sum20 += e * e;
            previous = 0;
            continue;
        }
        let b = epsilon.partition_point(|&t| t <= e);
        count[b] += 1;
        sum[b] += e;
        sum2[b] += e * e;
        for s in &mut starts[previous.min(b)..b] {
            *s += 1;
        }
        previous = b;
    }
    (count[0], sum[0], sum2[0]) = (count0, sum0, sum20);
    let mut best = (f64::NEG_INFINITY, epsilon[0]);
    let (mut n_below, mut sum_below, mut sum2_below) = (0usize, 0f64, 0f64);
    for j in 0..Z {
        n_below += count[j];
        sum_below += sum[j];
        sum2_below += sum2[j];
        let above = errors.len() - n_below;
        if above == 0 {
            continue;
        }
        let (mean_below, std_below) = if n_below == 0 {
            (0.0, 0.0)
        } else {
            let m = sum_below / n_below as f64;
            (m, (sum2_below / n_below as f64 - m * m).max(0.0).sqrt())
        };
        let score = ((mean - mean_below) / mean + (std - std_below) / std)
            / (above + starts[j] * starts[j]) as f64;
        if score > best.0 {
            best = (score, epsilon[j]);
        }
    }
    best.1 as f32
}

fn mean_std(values: impl Iterator<Item = f32>) -> (f64, f64) {
    let (mut n, mut sum, mut sum2) = (0usize, 0.0f64, 0.0f64);
    for v in values {
        n += 1;
        sum += v as f64;
        sum2 += v as f64 * v as f64;
    }
    if n == 0 {
        return (0.0, 0.0);
    }
    let mean = sum / n as f64;
    (mean, (sum2 / n as f64 - mean * mean).max(0.0).sqrt())
}

impl Detector for Telemanom {
    fn name(&self) -> String {
        "telemanom_dynamic".into()
    }

    fn step(&mut self, input: &DetectorInput) -> Level {
        if let Some(r) = input.residual {
            for (s, &e) in self.smoothed.iter_mut().zip(&r.mae) {
                // A NaN error keeps NaN, which is over any threshold below.
                *s = if self.history.is_empty() {
                    e
                } else {
                    self.alpha * e + (1.0 - self.alpha) * *s
                };
            }
            if self.history.len() == self.window {
                self.history.pop_front();
            }
            self.history.push_back(self.smoothed);
            self.since_refit += 1;
            if self.since_refit >= self.refit_every {
                self.since_refit = 0;
                self.refit();
            }
            self.flagged = self
                .smoothed
                .iter()
                .zip(&self.thresholds)
                .any(|(s, t)| s.is_nan() || s >= t);
        }
        if self.flagged {
            Level::EmergencyStop
        } else {
            Level::Nominal
        }
    }
}
