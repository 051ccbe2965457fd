//! Evaluating a model and a policy over many trials: every detector, every trial, in
//! parallel, into per-trial scores and per-detector summaries.

use serde::Serialize;
use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::PolicyConfig;
use tipguard_trials::{Events, Trial};

use crate::metrics::{EvaluateError, ScoringConfig, Summary, TrialScore, score_trial};
use crate::r2::{R2Score, R2Stats};
use crate::run::{RunError, run_trial};

/// One detector on one trial.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DetectorScore {
    /// The detector.
    pub detector: String,
    /// Its score.
    pub score: TrialScore,
}

/// Every detector on one trial.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialResult {
    /// The trial's name (its sidecar's).
    pub trial: String,
    /// Samples in the trial.
    pub samples: usize,
    /// Whether the trial is labelled (an unlabelled one is all normal driving).
    pub labelled: bool,
    /// One score per detector, the shipped one first.
    pub detectors: Vec<DetectorScore>,
    /// R^2 statistics of the forecasts the supervisor made on this trial.
    pub forecast: R2Stats,
    /// That trial's forecast R^2 (`None` with no completed forecast).
    pub forecast_r2: Option<R2Score>,
}

/// One detector over all trials.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DetectorSummary {
    /// The detector.
    pub detector: String,
    /// Its trials added up.
    pub summary: Summary,
}

/// A whole evaluation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evaluation {
    /// How alarms were attributed.
    pub scoring: ScoringConfig,
    /// Per trial, in the order given.
    pub trials: Vec<TrialResult>,
    /// Per detector, the shipped one first.
    pub detectors: Vec<DetectorSummary>,
    /// Forecast R^2 pooled over every trial (the paper's metric).
    pub forecast_r2: Option<R2Score>,
}

/// An evaluation failed.
#[derive(Debug, thiserror::Error)]
pub enum EvaluationError {
    /// A detector could not run on a trial.
    #[error("trial {trial}: {source}")]
    Run {
        /// The trial's name.
        trial: String,
        /// Why.
        source: RunError,
    },
    /// A timeline did not fit its trial (a bug, reported rather than hidden).
    #[error("trial {trial}: {source}")]
    Score {
        /// The trial's name.
        trial: String,
        /// Why.
        source: EvaluateError,
    },
}

/// Runs every detector over every trial on `threads` worker threads (trials are dealt out
/// round-robin, results kept in the given order, so the result does not depend on timing).
pub fn evaluate(
    model: &ModelFile,
    config: &PolicyConfig,
    trials: &[Trial],
    scoring: &ScoringConfig,
    threads: usize,
) -> Result<Evaluation, EvaluationError> {
    let threads = threads.clamp(1, trials.len().max(1));
    let mut slots: Vec<Option<Result<TrialResult, EvaluationError>>> =
        (0..trials.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|w| {
                scope.spawn(move || {
                    (w..trials.len())
                        .step_by(threads)
                        .map(|i| (i, evaluate_trial(model, config, &trials[i], scoring)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for worker in workers {
            // A worker only panics on a bug in the tick code; pass it on.
            for (i, result) in worker
                .join()
                .unwrap_or_else(|p| std::panic::resume_unwind(p))
            {
                slots[i] = Some(result);
            }
        }
    });
    let trials: Vec<TrialResult> = slots
        .into_iter()
        .map(|slot| slot.expect("every trial is dealt to a worker"))
        .collect::<Result<_, _>>()?;

    let names: Vec<String> = trials
        .first()
        .map(|t| t.detectors.iter().map(|d| d.detector.clone()).collect())
        .unwrap_or_default();
    let detectors = names
        .iter()
        .enumerate()
        .map(|(k, name)| DetectorSummary {
            detector: name.clone(),
            summary: Summary::new(trials.iter().map(|t| &t.detectors[k].score)),
        })
        .collect();
    let forecast_r2 = trials
        .iter()
        .fold(R2Stats::default(), |acc, t| acc.merge(&t.forecast))
        .score();
    Ok(Evaluation {
        scoring: *scoring,
        trials,
        detectors,
        forecast_r2,
    })
}

fn evaluate_trial(
    model: &ModelFile,
    config: &PolicyConfig,
    trial: &Trial,
    scoring: &ScoringConfig,
) -> Result<TrialResult, EvaluationError> {
    let name = trial.meta().name.clone();
    let (timelines, trace) =
        run_trial(model, config, trial).map_err(|source| EvaluationError::Run {
            trial: name.clone(),
            source,
        })?;
    let events = Events::from_trial(trial);
    let detectors = timelines
        .into_iter()
        .map(|t| {
            score_trial(
                &t.timeline,
                events.as_ref(),
                trial.labels(),
                trial.truth(),
                scoring,
            )
            .map(|score| DetectorScore {
                detector: t.detector,
                score,
            })
            .map_err(|source| EvaluationError::Score {
                trial: name.clone(),
                source,
            })
        })
        .collect::<Result<_, _>>()?;
    let forecast = R2Stats::of_trial(&trace, trial, model);
    Ok(TrialResult {
        trial: name,
        samples: trial.len(),
        labelled: trial.labels().is_some(),
        detectors,
        forecast,
        forecast_r2: forecast.score(),
    })
}
