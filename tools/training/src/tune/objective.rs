//! What one trial of the search computes: a configuration trained for a budget of epochs on
//! the training split, scored by its best validation loss (normal windows, normalised MSE,
//! the paper's objective). The test split is loaded with the rest (the split is by trial)
//! but never windowed here: the search cannot see it.
//!
//! Validation windows are cut every [`VALIDATION_STEP`] samples whatever step the
//! configuration trains with, so configurations that differ in step are judged on the same
//! windows.
//!
//! A configuration hyperband promotes to a larger budget goes on from where its smaller
//! budget stopped ([`crate::train_on`]), or, if early stopping ended that run, keeps its
//! result (a larger budget stops at the same epoch): the same bits as training it again from
//! the start (`going_on_from_a_checkpoint_gives_the_bits_of_the_longer_run`), for the added
//! epochs only. A trial trains one epoch at a time the same way, asking before each how
//! many threads it may use ([`Objective::run_with`]): the last trial of a stage takes the
//! core the others freed.
//!
//! A trial can also store where it is ([`Saving`]): its checkpoint every so often and its end
//! (a checkpoint, or the early-stopped outcome). [`Objective::restore`] puts such bytes back,
//! so a search killed in the middle of a trial, or between two stages, goes on from there
//! after a resume: the same bits again, since going on from a checkpoint gives them.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use tipguard_lstm_kernel::{Architecture, ModelFile};
use tipguard_trials::WindowSpec;

use crate::data::{Normaliser, Role, SplitConfig, Splits, WindowSet, load, split};
use crate::error::{DataError, TrainError};
use crate::stored;
use crate::train::{Checkpoint, TrainConfig, Trained, train, train_on};

use super::space::Config;

/// Samples between validation windows (the paper's step).
pub const VALIDATION_STEP: usize = 10;

/// The data every trial shares: splits, normalisation, and window sets cut on demand.
pub struct Objective {
    /// The trials by split.
    pub splits: Splits,
    /// Normalisation fitted on the training split's normal samples.
    pub norm: Normaliser,
    /// Epochs without a better validation loss before a run stops (then the best is kept).
    pub patience: usize,
    /// Seed of every run's initial weights, shuffles and dropout masks.
    pub seed: u64,
    cache: Mutex<HashMap<(Role, WindowSpec), Arc<WindowSet>>>,
    /// Each configuration's latest run, by [`run_key`], to go on from.
    runs: Mutex<HashMap<String, LastRun>>,
    /// The seconds a trial put back by [`Objective::restore`] had trained before its kill,
    /// by [`run_key`]: its next run of the same budget counts them.
    trained_before: Mutex<HashMap<String, (usize, f64)>>,
}

/// Where a configuration's latest run ended.
enum LastRun {
    /// Early stopping ended it: a larger budget gives this outcome.
    Stopped(Box<Outcome>),
    /// It ran its whole budget: a larger one goes on from here.
    Ran(Box<Checkpoint<f32>>),
}

/// A configuration's key among the runs kept (every field, floats to the bit).
fn run_key(config: &Config) -> String {
    format!("{config:?}")
}

/// How a trial stores where it is ([`Objective::run_with`]), for [`Objective::restore`].
pub struct Saving<'a> {
    /// Least time between two saves of a running trial's checkpoint; where the trial ends is
    /// always saved.
    pub every: Duration,
    /// Takes the epochs the run has trained and the bytes to store (the latest replaces
    /// the configuration's earlier ones).
    pub save: &'a dyn Fn(usize, Vec<u8>),
}

/// The first bytes of a stored run: the format's name and version.
const RUN_MAGIC: &[u8; 8] = b"tgrun003";

/// A [`LastRun`] as stored, with what it was a run of: the configuration's [`run_key`], the
/// objective's patience and seed, and the windows it trained and was validated on; and the
/// trial it was saved by: its budget and the seconds it had trained, so a trial resumed
/// after a kill reports all of its training time.
#[derive(Serialize, Deserialize)]
struct StoredRun {
    key: String,
    patience: usize,
    seed: u64,
    train_windows: usize,
    val_windows: usize,
    budget: usize,
    seconds: f64,
    end: StoredEnd,
}

/// Where the run ended: the checkpoint as [`Checkpoint::to_bytes`] writes it, or the
/// early-stopped outcome.
#[derive(Serialize, Deserialize)]
enum StoredEnd {
    Stopped(StoredStop),
    Ran(Vec<u8>),
}

/// An early-stopped outcome as stored, its model file as JSON (sealed).
#[derive(Serialize, Deserialize)]
struct StoredStop {
    val_loss: f64,
    val_r2: f64,
    epochs_run: usize,
    best_epoch: usize,
    model: String,
}

impl StoredStop {
    /// The outcome this holds, for a run of `key` on `arch` with `patience`, for a trial of
    /// `budget` epochs; or why it is not one (the numbers are checked before the model is
    /// read).
    fn outcome(
        self,
        key: &str,
        arch: Architecture,
        patience: usize,
        budget: usize,
    ) -> Result<Outcome, TrialError> {
        let bad = |what: String| TrialError::Train(TrainError::CheckpointBytes { what });
        // Early stopping ends a run `patience` epochs after its best.
        if self.best_epoch == 0 || self.best_epoch.checked_add(patience) != Some(self.epochs_run) {
            return Err(bad(format!(
                "the saved run stopped after {} epochs, its best at {}: not patience {patience} \
                 after it",
                self.epochs_run, self.best_epoch
            )));
        }
        if !self.val_loss.is_finite() || !self.val_r2.is_finite() {
            return Err(bad(format!(
                "the saved run's loss {} or R^2 {} is not finite",
                self.val_loss, self.val_r2
            )));
        }
        let other = |checkpoint: String, asked: String| {
            TrialError::Train(TrainError::Checkpoint { checkpoint, asked })
        };
        if self.epochs_run > budget {
            return Err(other(
                format!("a run stopped early after {} epochs", self.epochs_run),
                format!("{key} for {budget} epochs"),
            ));
        }
        let model = ModelFile::from_json_str(&self.model)
            .map_err(|e| bad(format!("the saved run's model does not read: {e}")))?;
        model
            .check_seal()
            .map_err(|e| bad(format!("the saved run's model: {e}")))?;
        if model.architecture != arch {
            return Err(other(
                format!("a run stopped early on {:?}", model.architecture),
                format!("{key} on {arch:?}"),
            ));
        }
        Ok(Outcome {
            val_loss: self.val_loss,
            val_r2: self.val_r2,
            epochs_run: self.epochs_run,
            best_epoch: self.best_epoch,
            train_seconds: 0.0,
            model,
        })
    }
}

impl Objective {
    /// `last`, a run of the configuration keyed `key` on `sets` (training, validation), as
    /// bytes to store (`crate::stored`), saved by a trial of `budget` epochs after `seconds`
    /// of training.
    fn run_bytes(
        &self,
        key: &str,
        sets: (&WindowSet, &WindowSet),
        (budget, seconds): (usize, f64),
        last: &LastRun,
    ) -> Vec<u8> {
        let end = match last {
            LastRun::Stopped(o) => StoredEnd::Stopped(StoredStop {
                val_loss: o.val_loss,
                val_r2: o.val_r2,
                epochs_run: o.epochs_run,
                best_epoch: o.best_epoch,
                model: o.model.to_json_string(),
            }),
            LastRun::Ran(cp) => StoredEnd::Ran(cp.to_bytes()),
        };
        let stored = StoredRun {
            key: key.to_owned(),
            patience: self.patience,
            seed: self.seed,
            train_windows: sets.0.len(),
            val_windows: sets.1.len(),
            budget,
            seconds,
            end,
        };
        stored::seal(RUN_MAGIC, &stored)
    }
}

/// What one trial gave.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Best validation loss (normalised MSE).
    pub val_loss: f64,
    /// Validation R^2 at that epoch.
    pub val_r2: f64,
    /// Epochs run.
    pub epochs_run: usize,
    /// Epoch kept.
    pub best_epoch: usize,
    /// Seconds of training.
    pub train_seconds: f64,
    /// The trained model (normalisation included, no thresholds yet).
    pub model: ModelFile,
}

impl Objective {
    /// Loads and splits the data (as `tipguard train` does) and fits the normalisation.
    pub fn load(
        data: &[PathBuf],
        split_cfg: &SplitConfig,
        patience: usize,
        seed: u64,
    ) -> Result<Objective, DataError> {
        let files = load(data)?;
        let splits = split(files, split_cfg)?;
        let norm = Normaliser::fit(&splits.train)?;
        Ok(Objective {
            splits,
            norm,
            patience,
            seed,
            cache: Mutex::new(HashMap::new()),
            runs: Mutex::new(HashMap::new()),
            trained_before: Mutex::new(HashMap::new()),
        })
    }

    /// Normal windows of a split (train or validation) for a spec, cut once and shared.
    pub fn windows(&self, role: Role, spec: WindowSpec) -> Result<Arc<WindowSet>, DataError> {
        assert!(role != Role::Test, "the search never sees the test split");
        let mut cache = self.cache.lock().expect("no trial panicked");
        if let Some(set) = cache.get(&(role, spec)) {
            return Ok(set.clone());
        }
        let set = WindowSet::build(self.splits.get(role), spec, &self.norm, true)?;
        if set.is_empty() {
            return Err(DataError::NoNormalWindows {
                split: role.as_str(),
                files: self
                    .splits
                    .get(role)
                    .iter()
                    .map(|f| f.path.clone())
                    .collect(),
            });
        }
        let set = Arc::new(set);
        cache.insert((role, spec), set.clone());
        Ok(set)
    }

    /// Forgets the runs kept to go on from: a new hyperband iteration promotes only its own
    /// configurations, so the kept runs would only hold memory.
    pub fn forget_runs(&self) {
        self.runs.lock().expect("no trial panicked").clear();
        self.trained_before
            .lock()
            .expect("no trial panicked")
            .clear();
    }

    /// Trains `config` for `epochs` on `threads` threads (1 or 2; the result does not
    /// depend on it). A configuration whose last run ran fewer epochs goes on from there,
    /// or keeps that run's result when early stopping ended it (see the module docs); its
    /// `train_seconds` are then the added epochs' only, while `epochs_run` counts them all.
    pub fn run(
        &self,
        config: &Config,
        epochs: usize,
        threads: usize,
    ) -> Result<Outcome, TrialError> {
        self.run_with(config, epochs, &|| threads, None)
    }

    /// [`Objective::run`], asking `threads` before every epoch how many threads to train
    /// on (1 or 2), so a trial left alone in its stage takes the core the others freed. The
    /// answers do not change the result: the run goes on from its checkpoint after every
    /// epoch, and a run gives the same bits on one thread or two (both tested). With
    /// `saving`, the trial also hands out where it is, for [`Objective::restore`].
    pub fn run_with(
        &self,
        config: &Config,
        epochs: usize,
        threads: &dyn Fn() -> usize,
        saving: Option<&Saving<'_>>,
    ) -> Result<Outcome, TrialError> {
        let (train_set, val_set) = self.sets(config)?;
        let cfg = self.train_config(config, epochs);
        let key = run_key(config);
        let sets = (&*train_set, &*val_set);
        let last = self.runs.lock().expect("no trial panicked").remove(&key);
        // This trial's own training before a kill, when it was put back from its saved run.
        let before = match self
            .trained_before
            .lock()
            .expect("no trial panicked")
            .remove(&key)
        {
            Some((budget, seconds)) if budget == epochs => seconds,
            _ => 0.0,
        };
        let mut from = match last {
            // Early stopping ended it after `epochs_run`: any budget from there stops alike.
            Some(LastRun::Stopped(outcome)) if outcome.epochs_run <= epochs => {
                let outcome = Outcome {
                    train_seconds: before,
                    ..*outcome
                };
                let last = LastRun::Stopped(Box::new(outcome.clone()));
                if let Some(saving) = saving {
                    let bytes = self.run_bytes(&key, sets, (epochs, before), &last);
                    (saving.save)(outcome.epochs_run, bytes);
                }
                self.keep(key, last);
                return Ok(outcome);
            }
            Some(LastRun::Ran(from)) if from.epochs() <= epochs => Some(*from),
            _ => None,
        };
        // One epoch at a time, each on the threads it may have then.
        let t0 = Instant::now();
        let mut saved = Instant::now();
        let trained = loop {
            let done = from.as_ref().map_or(0, Checkpoint::epochs);
            let step = TrainConfig {
                max_epochs: (done + 1).min(epochs),
                threads: threads(),
                ..cfg.clone()
            };
            let t = match from.take() {
                Some(from) => train_on::<f32>(&step, &train_set, &val_set, from, |_| {})?,
                None => train::<f32>(&step, &train_set, &val_set, None, |_| {})?,
            };
            if step.max_epochs == epochs || t.checkpoint.is_none() {
                break t;
            }
            if let (Some(saving), Some(cp)) = (saving, &t.checkpoint)
                && saved.elapsed() >= saving.every
            {
                // A copy of the checkpoint's fields, once a save is due; the next epoch
                // takes the checkpoint itself.
                let seconds = before + t0.elapsed().as_secs_f64();
                let last = LastRun::Ran(Box::new(cp.clone()));
                (saving.save)(
                    cp.epochs(),
                    self.run_bytes(&key, sets, (epochs, seconds), &last),
                );
                saved = Instant::now();
            }
            from = t.checkpoint;
        };
        let outcome = Outcome {
            train_seconds: before + t0.elapsed().as_secs_f64(),
            ..self.outcome(&trained)
        };
        let last = match trained.checkpoint {
            Some(checkpoint) => LastRun::Ran(Box::new(checkpoint)),
            None => LastRun::Stopped(Box::new(outcome.clone())),
        };
        if let Some(saving) = saving {
            let bytes = self.run_bytes(&key, sets, (epochs, outcome.train_seconds), &last);
            (saving.save)(outcome.epochs_run, bytes);
        }
        self.keep(key, last);
        Ok(outcome)
    }

    /// Whether a run of `config` is kept to go on from.
    pub fn holds(&self, config: &Config) -> bool {
        self.runs
            .lock()
            .expect("no trial panicked")
            .contains_key(&run_key(config))
    }

    /// Puts back where a trial of `config` was, from bytes a [`Saving`] handed out, for a
    /// trial of `budget` epochs: the next [`Objective::run_with`] of `config` goes on from
    /// there. Returns the epochs that run had trained.
    ///
    /// # Errors
    /// [`TrainError::CheckpointBytes`] for bytes that
    /// are not a stored run (another format, a hash that does not match, shapes or values
    /// that do not fit), and [`TrainError::Checkpoint`] for
    /// a run of another configuration or objective (patience, seed, training or validation
    /// windows) or of more epochs than `budget`; nothing is put back then, so the trial
    /// trains from the start, to the same bits. Bytes this trial saved itself (of the same
    /// `budget`) also give back the seconds it had trained: its outcome counts them.
    pub fn restore(
        &self,
        config: &Config,
        budget: usize,
        bytes: &[u8],
    ) -> Result<usize, TrialError> {
        let bad = |what: String| TrialError::Train(TrainError::CheckpointBytes { what });
        let stored: StoredRun =
            stored::unseal(RUN_MAGIC, bytes).map_err(|e| bad(format!("the saved run {e}")))?;
        let key = run_key(config);
        let other = |checkpoint: String, asked: String| {
            TrialError::Train(TrainError::Checkpoint { checkpoint, asked })
        };
        if stored.key != key || stored.patience != self.patience || stored.seed != self.seed {
            return Err(other(
                format!(
                    "a run of {} (patience {}, seed {})",
                    stored.key, stored.patience, stored.seed
                ),
                format!("{key} (patience {}, seed {})", self.patience, self.seed),
            ));
        }
        let (train_set, val_set) = self.sets(config)?;
        if (stored.train_windows, stored.val_windows) != (train_set.len(), val_set.len()) {
            return Err(other(
                format!(
                    "a run on {} training and {} validation windows",
                    stored.train_windows, stored.val_windows
                ),
                format!(
                    "{key} on {} and {} (other data)",
                    train_set.len(),
                    val_set.len()
                ),
            ));
        }
        if !(stored.seconds.is_finite() && stored.seconds >= 0.0) {
            return Err(bad(format!(
                "the saved run's {} seconds of training are not a time",
                stored.seconds
            )));
        }
        let arch = Architecture {
            features: train_set.features,
            hidden: config.hidden,
            input_len: config.input_len,
            output_len: config.output_len,
        };
        let (last, epochs) = match stored.end {
            StoredEnd::Ran(cp) => {
                let cp = Checkpoint::from_bytes(&cp)?;
                let epochs = cp.epochs();
                cp.check_goes_on(&self.train_config(config, budget), arch, train_set.len())?;
                (LastRun::Ran(Box::new(cp)), epochs)
            }
            StoredEnd::Stopped(stop) => {
                let outcome = stop.outcome(&key, arch, self.patience, budget)?;
                let epochs = outcome.epochs_run;
                (LastRun::Stopped(Box::new(outcome)), epochs)
            }
        };
        // Saved by this trial itself (not by the smaller budget it was promoted from): its
        // next run counts the seconds it had trained.
        if stored.budget == budget {
            self.trained_before
                .lock()
                .expect("no trial panicked")
                .insert(key.clone(), (budget, stored.seconds));
        }
        self.keep(key, last);
        Ok(epochs)
    }

    /// The training and validation windows of `config`.
    fn sets(&self, config: &Config) -> Result<(Arc<WindowSet>, Arc<WindowSet>), DataError> {
        let spec = WindowSpec {
            input_len: config.input_len,
            output_len: config.output_len,
            step: config.step,
        };
        let train_set = self.windows(Role::Train, spec)?;
        let val_set = self.windows(
            Role::Validation,
            WindowSpec {
                step: VALIDATION_STEP,
                ..spec
            },
        )?;
        Ok((train_set, val_set))
    }

    /// The training configuration of a trial of `config` for `epochs`.
    fn train_config(&self, config: &Config, epochs: usize) -> TrainConfig {
        TrainConfig {
            hidden: config.hidden,
            max_epochs: epochs,
            learning_rate: config.learning_rate,
            dropout: config.dropout,
            patience: self.patience,
            seed: self.seed,
            threads: 1,
            ..TrainConfig::default()
        }
    }

    fn keep(&self, key: String, last: LastRun) {
        self.runs
            .lock()
            .expect("no trial panicked")
            .insert(key, last);
    }

    fn outcome(&self, trained: &Trained<f32>) -> Outcome {
        let best = &trained.history[trained.best_epoch - 1];
        Outcome {
            val_loss: best.val_loss,
            val_r2: best.val_r2,
            epochs_run: trained.history.len(),
            best_epoch: trained.best_epoch,
            train_seconds: trained.seconds,
            model: trained.params.to_model(self.norm.normalisation.clone()),
        }
    }
}

/// Why a trial failed.
#[derive(Debug, thiserror::Error)]
pub enum TrialError {
    /// The data cannot be cut into this configuration's windows (a trial too short).
    #[error(transparent)]
    Data(#[from] DataError),
    /// Training failed (diverged, or a hyperparameter training refuses).
    #[error(transparent)]
    Train(#[from] TrainError),
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stop(epochs_run: usize, best_epoch: usize) -> StoredStop {
        StoredStop {
            val_loss: 0.5,
            val_r2: 0.5,
            epochs_run,
            best_epoch,
            model: String::new(),
        }
    }

    const ARCH: Architecture = Architecture {
        features: 6,
        hidden: 4,
        input_len: 10,
        output_len: 2,
    };

    /// A stored early stop's epoch counts are checked without overflow: a best epoch near
    /// the largest count (bytes whose hash was made to match; FNV-1a finds damage, it does
    /// not authenticate) is refused with the reason, never a panic nor a sum that wraps
    /// around to a count that fits.
    #[test]
    fn a_stored_stop_with_epoch_counts_near_the_largest_is_refused_without_overflow() {
        for (run, best) in [
            (4, usize::MAX),
            (usize::MAX, usize::MAX),
            (0, usize::MAX - 1),
        ] {
            let e = stop(run, best)
                .outcome("k", ARCH, 2, 10)
                .unwrap_err()
                .to_string();
            assert!(e.contains("not patience 2 after it"), "{run}, {best}: {e}");
        }
        // Counts that fit pass on to the model, which is checked last (empty here).
        let e = stop(7, 5)
            .outcome("k", ARCH, 2, 10)
            .unwrap_err()
            .to_string();
        assert!(e.contains("model does not read"), "{e}");
    }
}
