//! The whole job behind `tipguard train`: load, split, normalise, window, train, test,
//! calibrate, and a model file that carries its thresholds.

use std::path::PathBuf;

use tipguard_lstm_kernel::{Forecaster, ModelFile};
use tipguard_trials::{IMU_AXES, Trial, WindowSpec};

use crate::calibrate::{
    CalibrateError, ErrorDistributions, ThresholdRule, error_distributions, thresholds,
};
use crate::data::{Normaliser, Role, SplitConfig, Splits, WindowSet, imu_rate_hz, load, split};
use crate::error::{DataError, TrainError};
use crate::metrics::{AxisErrors, R2, axis_errors, r2_score, r2_score_wide};
use crate::train::{Progress, TrainConfig, Trained, predict, train};

/// Everything a training run is told.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// Trial files or folders (see [`crate::data::discover`]).
    pub data: Vec<PathBuf>,
    /// Input length, output length, step of the training windows (paper: 25, 5, 10).
    pub window: WindowSpec,
    /// Hyperparameters.
    pub train: TrainConfig,
    /// Assignment of trials to splits.
    pub split: SplitConfig,
    /// How thresholds are chosen.
    pub thresholds: ThresholdRule,
    /// Step between the forecasts scored for calibration (1: every sample, as online).
    pub calibration_step: usize,
}

/// Why a job failed.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// The data could not be prepared.
    #[error(transparent)]
    Data(#[from] DataError),
    /// Training failed.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// Calibration failed.
    #[error(transparent)]
    Calibrate(#[from] CalibrateError),
}

/// Forecast quality on a window set.
#[derive(Debug, Clone, PartialEq)]
pub struct Quality {
    /// Windows scored.
    pub windows: usize,
    /// R^2, each forecast step one row ([`r2_score`]).
    pub r2: R2,
    /// R^2, each forecast one row of `output_len x F` ([`r2_score_wide`]).
    pub r2_wide: f64,
    /// MSE and MAE per axis, normalised units.
    pub errors: AxisErrors,
}

impl Quality {
    /// Scores predictions against a set's targets.
    pub fn of(set: &WindowSet, pred: &[f32]) -> Quality {
        Quality {
            windows: set.len(),
            r2: r2_score(&set.targets, pred, set.features),
            r2_wide: r2_score_wide(&set.targets, pred, set.spec.output_len, set.features),
            errors: axis_errors(&set.targets, pred, set.features),
        }
    }
}

/// What a job produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The model file, thresholds included.
    pub model: ModelFile,
    /// The run: best parameters, per-epoch history.
    pub trained: Trained<f32>,
    /// The trials of each split.
    pub splits: Splits,
    /// Training, validation and test windows (normal driving only).
    pub windows: [WindowSet; 3],
    /// Quality on the test split's normal windows, f32 kernel forecasts.
    pub test: Quality,
    /// Quality on every test window, risk and slip included (the supervisor sees those).
    pub test_all: Quality,
    /// The training error distributions the thresholds came from.
    pub calibration: ErrorDistributions,
    /// Seconds spent loading and windowing, training, and calibrating.
    pub seconds: [f64; 3],
}

/// Forecasts of every window of a set by the deployed f32 kernel.
pub fn kernel_predict(model: &ModelFile, set: &WindowSet) -> Vec<f32> {
    let mut fc = Forecaster::new(model).expect("a trained model is valid");
    let norm = &model.normalisation;
    // The window set is normalised; the kernel wants raw samples: undo the normalisation in
    // f64 (the kernel re-applies it in f32, within an ulp of the training input).
    let mut raw = vec![0.0f32; set.input_size()];
    let mut out = Vec::with_capacity(set.len() * set.target_size());
    for i in 0..set.len() {
        for (k, (r, x)) in raw.iter_mut().zip(set.input(i)).enumerate() {
            let a = k % set.features;
            *r = (f64::from(*x) * norm.std[a] + norm.mean[a]) as f32;
        }
        out.extend_from_slice(fc.forecast_window(&raw).expect("finite window"));
    }
    out
}

/// Runs a job; `progress` sees every batch and epoch.
pub fn run(job: &Job, progress: impl FnMut(Progress<'_>)) -> Result<Outcome, JobError> {
    let t0 = std::time::Instant::now();
    let files = load(&job.data)?;
    let splits = split(files, &job.split)?;
    let norm = Normaliser::fit(&splits.train)?;
    let build = |role: Role, step: usize, normal_only: bool| -> Result<WindowSet, DataError> {
        let spec = WindowSpec { step, ..job.window };
        let set = WindowSet::build(splits.get(role), spec, &norm, normal_only)?;
        if set.is_empty() {
            return Err(DataError::NoNormalWindows {
                split: role.as_str(),
                files: splits.get(role).iter().map(|f| f.path.clone()).collect(),
            });
        }
        Ok(set)
    };
    let train_set = build(Role::Train, job.window.step, true)?;
    let val_set = build(Role::Validation, job.window.step, true)?;
    let test_set = build(Role::Test, job.window.step, true)?;
    let test_all_set = build(Role::Test, job.window.step, false)?;
    let t_data = t0.elapsed().as_secs_f64();

    let trained = train::<f32>(&job.train, &train_set, &val_set, None, progress)?;
    let t_train = t0.elapsed().as_secs_f64() - t_data;

    let mut model = trained.params.to_model(norm.normalisation.clone());
    model.imu_rate_hz = Some(imu_rate_hz(&splits.train)?);
    let calibration =
        error_distributions(&model, &splits.train, job.calibration_step.max(1), true)?;
    model.thresholds = Some(thresholds(&calibration, job.thresholds)?);
    let test = Quality::of(&test_set, &kernel_predict(&model, &test_set));
    let test_all = Quality::of(&test_all_set, &kernel_predict(&model, &test_all_set));
    let t_cal = t0.elapsed().as_secs_f64() - t_data - t_train;
    Ok(Outcome {
        model,
        trained,
        splits,
        windows: [train_set, val_set, test_set],
        test,
        test_all,
        calibration,
        seconds: [t_data, t_train, t_cal],
    })
}

/// Normalised actual samples of a trial and the kernel's forecast of each, `ahead` samples
/// ahead (1 to `output_len`): `forecast[t]` predicts `actual[t]` from the window ending at
/// `t - ahead`, `None` until the window is full. For the forecast-against-actual figure.
pub fn forecast_trace(
    model: &ModelFile,
    trial: &Trial,
    ahead: usize,
) -> (Vec<[f32; IMU_AXES]>, Vec<Option<[f32; IMU_AXES]>>) {
    let mut fc = Forecaster::new(model).expect("a trained model is valid");
    let f = IMU_AXES;
    let ahead = ahead.clamp(1, fc.output_len());
    let n = trial.len();
    let mut actual = Vec::with_capacity(n);
    let mut predicted = vec![None; n];
    let mut norm = [0.0f32; IMU_AXES];
    for (t, s) in trial.samples().iter().enumerate() {
        fc.normalise(s, &mut norm).expect("six axes");
        actual.push(norm);
        fc.push(s).expect("six axes");
        if let Ok(y) = fc.forecast()
            && t + ahead < n
        {
            let row = &y[(ahead - 1) * f..ahead * f];
            predicted[t + ahead] = Some(std::array::from_fn(|k| row[k]));
        }
    }
    (actual, predicted)
}

/// The splits' windows, a convenience for benchmarks: same data preparation as [`run`].
pub fn prepare(job: &Job) -> Result<(Splits, Normaliser, [WindowSet; 3]), JobError> {
    let files = load(&job.data)?;
    let splits = split(files, &job.split)?;
    let norm = Normaliser::fit(&splits.train)?;
    let mut sets = Vec::new();
    for role in [Role::Train, Role::Validation, Role::Test] {
        let set = WindowSet::build(splits.get(role), job.window, &norm, true)?;
        if set.is_empty() {
            return Err(DataError::NoNormalWindows {
                split: role.as_str(),
                files: splits.get(role).iter().map(|f| f.path.clone()).collect(),
            }
            .into());
        }
        sets.push(set);
    }
    let [a, b, c]: [WindowSet; 3] = sets.try_into().expect("three splits");
    Ok((splits, norm, [a, b, c]))
}

/// Predictions of the training forward pass (f32), for comparisons with the kernel.
pub fn train_predict(trained: &Trained<f32>, set: &WindowSet) -> Vec<f32> {
    predict(&trained.params, set, 2)
}
