//! Threshold calibration: the distributions of per-axis forecast MSE and MAE over the
//! training windows, and thresholds read off their tails (or the paper's table).
//!
//! The forecasts are the supervisor's own: the f32 [`Forecaster`] on raw windows, scored
//! by the policies crate's [`ResidualScorer`], so a threshold calibrated here means the same
//! number the running supervisor compares against it.

use tipguard_lstm_kernel::{Forecaster, ModelFile, Thresholds};
use tipguard_policies::ResidualScorer;
use tipguard_trials::{IMU_AXES, Window, WindowSpec};
use tipguard_wire::AXES;

use crate::data::TrialFile;

/// The paper's per-axis MSE thresholds (normalised units squared), axes ax ay az gx gy gz.
pub const PAPER_MSE: [f64; IMU_AXES] = [0.04, 0.04, 0.04, 0.02, 0.05, 0.04];
/// The paper's MAE threshold on every axis (normalised units).
pub const PAPER_MAE: [f64; IMU_AXES] = [0.25; IMU_AXES];

/// Per-axis error of every forecast scored: `mse[axis][window]`, `mae[axis][window]`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ErrorDistributions {
    /// MSE over the horizon, per axis, one value per forecast.
    pub mse: Vec<Vec<f32>>,
    /// MAE over the horizon, per axis, one value per forecast.
    pub mae: Vec<Vec<f32>>,
}

impl ErrorDistributions {
    /// Number of forecasts scored.
    pub fn len(&self) -> usize {
        self.mse.first().map_or(0, Vec::len)
    }

    /// True when nothing was scored.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// How thresholds are chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ThresholdRule {
    /// The given quantile (in (0, 1], e.g. 0.99) of each axis's training distribution.
    Quantile(f64),
    /// The paper's fixed table ([`PAPER_MSE`], [`PAPER_MAE`]).
    Paper,
}

/// Why calibration failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrateError {
    /// The model is not a 6-axis IMU model or is invalid.
    #[error("calibration: {0}")]
    Model(String),
    /// No window to score.
    #[error("calibration: no normal window in the calibration trials")]
    NoWindows,
    /// The quantile is outside (0, 1].
    #[error("calibration: quantile {0} outside (0, 1]")]
    Quantile(f64),
}

/// Scores the model's forecast of every window (`step` apart; 1 scores a forecast per
/// sample, as the supervisor issues them) of the trials, keeping windows of normal driving
/// only when `normal_only`.
pub fn error_distributions(
    model: &ModelFile,
    trials: &[TrialFile],
    step: usize,
    normal_only: bool,
) -> Result<ErrorDistributions, CalibrateError> {
    error_distributions_where(model, trials, step, |w| !normal_only || w.is_normal())
}

/// [`error_distributions`] of the windows `keep` accepts (the tuner scores the windows
/// that touch a tip-over risk apart from normal driving).
pub fn error_distributions_where(
    model: &ModelFile,
    trials: &[TrialFile],
    step: usize,
    keep: impl Fn(&Window<'_>) -> bool,
) -> Result<ErrorDistributions, CalibrateError> {
    let a = model.architecture;
    if a.features != AXES {
        return Err(CalibrateError::Model(format!(
            "the model has {} features, the residual scorer {AXES}",
            a.features
        )));
    }
    let mut fc = Forecaster::new(model).map_err(|e| CalibrateError::Model(e.to_string()))?;
    // Thresholds of 1 make the scorer's ratios equal to its errors; only the errors are used.
    let mut scorer = ResidualScorer::<AXES>::new(a.output_len, [1.0; AXES], [1.0; AXES])
        .map_err(|e| CalibrateError::Model(e.to_string()))?;
    let spec = WindowSpec {
        input_len: a.input_len,
        output_len: a.output_len,
        step,
    };
    let mut out = ErrorDistributions {
        mse: vec![Vec::new(); AXES],
        mae: vec![Vec::new(); AXES],
    };
    let mut raw = Vec::with_capacity(a.input_len * AXES);
    let mut forecast = vec![0.0f32; a.output_len * AXES];
    let mut norm = [0.0f32; AXES];
    for f in trials {
        for w in f.trial.windows(spec) {
            if !keep(&w) {
                continue;
            }
            raw.clear();
            w.input.iter().for_each(|s| raw.extend_from_slice(s));
            match fc.forecast_window(&raw) {
                Ok(y) => forecast.copy_from_slice(y),
                Err(_) => continue, // the trial loader rejects non-finite samples
            }
            scorer.reset();
            let last = w.input[a.input_len - 1];
            fc.normalise(&last, &mut norm).expect("six axes");
            let mut residual = None;
            let issued = scorer
                .push(0, &norm, Some(&forecast))
                .expect("forecast of output_len x 6");
            debug_assert!(issued.is_none());
            for (j, s) in w.output.iter().enumerate() {
                fc.normalise(s, &mut norm).expect("six axes");
                residual = scorer.push(j as u64 + 1, &norm, None).expect("no forecast");
            }
            let r = residual.expect("the horizon's last sample completes the forecast");
            for k in 0..AXES {
                out.mse[k].push(r.mse[k]);
                out.mae[k].push(r.mae[k]);
            }
        }
    }
    if out.is_empty() {
        return Err(CalibrateError::NoWindows);
    }
    Ok(out)
}

/// The `q` quantile of `xs` with linear interpolation between order statistics (NumPy's
/// default, `np.quantile(xs, q)`); NaN for an empty slice.
pub fn quantile(xs: &[f32], q: f64) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    let mut v: Vec<f64> = xs.iter().map(|&x| f64::from(x)).collect();
    v.sort_by(f64::total_cmp);
    let pos = q.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
}

/// Smallest threshold written: a model file needs positive thresholds, and an axis whose
/// training errors are all zero (a constant axis predicted exactly) still needs one.
pub const MIN_THRESHOLD: f64 = 1e-9;

/// Thresholds from distributions by a rule.
pub fn thresholds(
    d: &ErrorDistributions,
    rule: ThresholdRule,
) -> Result<Thresholds, CalibrateError> {
    match rule {
        ThresholdRule::Paper => Ok(Thresholds {
            mse: PAPER_MSE.to_vec(),
            mae: PAPER_MAE.to_vec(),
        }),
        ThresholdRule::Quantile(q) => {
            if !(q > 0.0 && q <= 1.0) {
                return Err(CalibrateError::Quantile(q));
            }
            if d.is_empty() {
                return Err(CalibrateError::NoWindows);
            }
            let pick = |xs: &Vec<Vec<f32>>| -> Vec<f64> {
                xs.iter()
                    .map(|x| quantile(x, q).max(MIN_THRESHOLD))
                    .collect()
            };
            Ok(Thresholds {
                mse: pick(&d.mse),
                mae: pick(&d.mae),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantile_interpolates_like_numpy() {
        // np.quantile([1, 2, 3, 4], [0, 0.5, 0.9, 1]) = [1, 2.5, 3.7, 4]
        let xs = [4.0, 1.0, 3.0, 2.0];
        assert_eq!(quantile(&xs, 0.0), 1.0);
        assert_eq!(quantile(&xs, 0.5), 2.5);
        assert!((quantile(&xs, 0.9) - 3.7).abs() < 1e-12);
        assert_eq!(quantile(&xs, 1.0), 4.0);
    }

    #[test]
    fn quantile_thresholds_are_per_axis_and_positive() {
        let d = ErrorDistributions {
            mse: (0..6)
                .map(|k| (0..101).map(|i| (i * k) as f32).collect())
                .collect(),
            mae: (0..6).map(|_| vec![0.0; 101]).collect(),
        };
        let t = thresholds(&d, ThresholdRule::Quantile(0.99)).unwrap();
        assert_eq!(t.mse[1], 99.0);
        assert_eq!(t.mse[2], 198.0);
        assert_eq!(t.mse[0], MIN_THRESHOLD);
        assert!(t.mae.iter().all(|&x| x == MIN_THRESHOLD));
        assert!(thresholds(&d, ThresholdRule::Quantile(0.0)).is_err());
        assert_eq!(
            thresholds(&d, ThresholdRule::Paper).unwrap().mse,
            PAPER_MSE.to_vec()
        );
    }
}
