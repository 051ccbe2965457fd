//! Windowing for sequence-to-sequence forecasting, and per-axis statistics for
//! normalisation.

use crate::label::Label;
use crate::trial::{IMU_AXES, ImuVector, Trial};

/// How a trial is cut into (input, output) windows: `input_len` samples in, the next
/// `output_len` samples to forecast, a new window every `step` samples. The paper's best
/// model: input 25, output 5, step 10; "no step" is step 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct WindowSpec {
    /// Input samples per window (25 = 250 ms at 100 Hz).
    pub input_len: usize,
    /// Forecast samples per window (5 = 50 ms at 100 Hz).
    pub output_len: usize,
    /// Samples between window starts (1 or more).
    pub step: usize,
}

impl WindowSpec {
    /// Samples one window spans, input and output.
    pub fn span(&self) -> usize {
        self.input_len + self.output_len
    }

    /// Start indices of every whole window in a trial of `n` samples: 0, step, 2 step, ...
    /// A step of 0 is taken as 1.
    pub fn starts(&self, n: usize) -> impl Iterator<Item = usize> + use<> {
        let last = n.checked_sub(self.span());
        let step = self.step.max(1);
        (0..last.map_or(0, |l| l + 1)).step_by(step)
    }

    /// Number of whole windows in a trial of `n` samples.
    pub fn count(&self, n: usize) -> usize {
        match n.checked_sub(self.span()) {
            Some(l) => l / self.step.max(1) + 1,
            None => 0,
        }
    }
}

/// One window of a trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window<'a> {
    /// Index of the first input sample in the trial.
    pub start: usize,
    /// The input samples.
    pub input: &'a [ImuVector],
    /// The samples to forecast.
    pub output: &'a [ImuVector],
    /// Labels of input and output samples, if the trial is labelled.
    pub labels: Option<&'a [Label]>,
}

impl Window<'_> {
    /// True if the trial has no labels or every sample of the window is `normal`: the
    /// windows an autoencoder trained on normal driving may see.
    pub fn is_normal(&self) -> bool {
        self.labels
            .is_none_or(|l| l.iter().all(|&x| x == Label::Normal))
    }
}

impl Trial {
    /// Every whole window of the trial, in order (see [`WindowSpec::starts`]).
    pub fn windows(&self, spec: WindowSpec) -> impl Iterator<Item = Window<'_>> {
        spec.starts(self.len()).map(move |start| {
            let mid = start + spec.input_len;
            let end = mid + spec.output_len;
            Window {
                start,
                input: &self.samples[start..mid],
                output: &self.samples[mid..end],
                labels: self.labels.as_deref().map(|l| &l[start..end]),
            }
        })
    }
}

/// Mean and standard deviation of each axis over a set of samples, for normalising model
/// inputs (the model file carries them; thresholds are in normalised units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisStats {
    /// Per-axis mean, in the axis's unit (m/s^2 or rad/s).
    pub mean: [f64; IMU_AXES],
    /// Per-axis population standard deviation, in the axis's unit.
    pub std: [f64; IMU_AXES],
    /// Number of samples the statistics are over.
    pub count: usize,
}

impl AxisStats {
    /// Statistics over every sample for which `keep(trial, index)` is true, of every trial
    /// (Welford's algorithm in f64). `None` if no sample is kept.
    pub fn of<'a>(
        trials: impl IntoIterator<Item = &'a Trial>,
        mut keep: impl FnMut(&Trial, usize) -> bool,
    ) -> Option<AxisStats> {
        let mut count = 0usize;
        let mut mean = [0.0f64; IMU_AXES];
        let mut m2 = [0.0f64; IMU_AXES];
        for t in trials {
            for (i, s) in t.samples().iter().enumerate() {
                if !keep(t, i) {
                    continue;
                }
                count += 1;
                for k in 0..IMU_AXES {
                    let x = f64::from(s[k]);
                    let d = x - mean[k];
                    mean[k] += d / count as f64;
                    m2[k] += d * (x - mean[k]);
                }
            }
        }
        (count > 0).then(|| AxisStats {
            mean,
            std: m2.map(|v| (v / count as f64).sqrt()),
            count,
        })
    }

    /// Statistics over the samples labelled `normal` (all samples of unlabelled trials).
    pub fn of_normal<'a>(trials: impl IntoIterator<Item = &'a Trial>) -> Option<AxisStats> {
        AxisStats::of(trials, |t, i| {
            t.labels().is_none_or(|l| l[i] == Label::Normal)
        })
    }

    /// `(s - mean) / std` per axis; an axis with zero spread maps to 0.
    pub fn normalise(&self, s: &ImuVector) -> ImuVector {
        std::array::from_fn(|k| {
            if self.std[k] > 0.0 {
                ((f64::from(s[k]) - self.mean[k]) / self.std[k]) as f32
            } else {
                0.0
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::meta::TrialMeta;

    fn trial(n: usize, labels: Option<Vec<Label>>) -> Trial {
        let samples = (0..n).map(|i| [i as f32; 6]).collect();
        let stamps = (0..n as u64).map(|i| i * 10_000_000).collect();
        Trial::new(TrialMeta::named("w"), stamps, samples, labels, None).unwrap()
    }

    #[test]
    fn the_papers_window_layout() {
        let spec = WindowSpec {
            input_len: 25,
            output_len: 5,
            step: 10,
        };
        let starts: Vec<usize> = spec.starts(60).collect();
        assert_eq!(starts, vec![0, 10, 20, 30]);
        assert_eq!(spec.count(60), 4);
        assert_eq!(spec.count(29), 0);
        assert_eq!(spec.starts(29).count(), 0);
        let t = trial(60, None);
        let w: Vec<Window> = t.windows(spec).collect();
        assert_eq!(w.len(), 4);
        assert_eq!(w[1].input[0], [10.0; 6]);
        assert_eq!(w[1].output.len(), 5);
        assert_eq!(w[1].output[0], [35.0; 6]);
        assert_eq!(w[3].output[4], [59.0; 6]);
    }

    #[test]
    fn step_zero_means_every_sample_and_count_matches_starts() {
        let spec = WindowSpec {
            input_len: 3,
            output_len: 2,
            step: 0,
        };
        for n in 0..20 {
            assert_eq!(spec.count(n), spec.starts(n).count(), "n = {n}");
        }
        assert_eq!(spec.count(5), 1);
    }

    #[test]
    fn windows_touching_a_non_normal_label_are_not_normal() {
        let mut labels = vec![Label::Normal; 10];
        labels[6] = Label::Slip;
        let t = trial(10, Some(labels));
        let spec = WindowSpec {
            input_len: 2,
            output_len: 1,
            step: 1,
        };
        let normal: Vec<usize> = t
            .windows(spec)
            .filter(|w| w.is_normal())
            .map(|w| w.start)
            .collect();
        assert_eq!(normal, vec![0, 1, 2, 3, 7]);
    }

    #[test]
    fn axis_stats_match_the_closed_form_and_normalise() {
        let t = trial(5, None); // values 0..4 on every axis
        let s = AxisStats::of_normal([&t]).unwrap();
        assert_eq!(s.count, 5);
        assert!((s.mean[0] - 2.0).abs() < 1e-12);
        assert!((s.std[3] - 2f64.sqrt()).abs() < 1e-12);
        let z = s.normalise(&[4.0; 6]);
        assert!((z[0] - 2f32.sqrt()).abs() < 1e-6);
        let none = AxisStats::of([&t], |_, _| false);
        assert!(none.is_none());
    }
}
