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

use tipguard_lstm_kernel::ModelFile;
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
const RUN_MAGIC: &[u8; 8] = b"tgrun002";

/// A [`LastRun`] as stored, with what it was a run of: the configuration's [`run_key`] and
/// the objective's patience and seed.
#[derive(Serialize, Deserialize)]
struct StoredRun {
    key: String,
    patience: usize,
    seed: u64,
    end: StoredEnd,
}

/// Where the run ended: the checkpoint as [`Checkpoint::to_bytes`] writes it, or the
/// early-stopped outcome with its model file as JSON (sealed).
#[derive(Serialize, Deserialize)]
enum StoredEnd {
    Stopped {
        val_loss: f64,
        val_r2: f64,
        epochs_run: usize,
        best_epoch: usize,
        model: String,
    },
    Ran(Vec<u8>),
}

impl Objective {
    /// `last`, a run of the configuration keyed `key`, as bytes to store
    /// (`crate::stored`).
    fn run_bytes(&self, key: &str, last: &LastRun) -> Vec<u8> {
        let end = match last {
            LastRun::Stopped(o) => StoredEnd::Stopped {
                val_loss: o.val_loss,
                val_r2: o.val_r2,
                epochs_run: o.epochs_run,
                best_epoch: o.best_epoch,
                model: o.model.to_json_string(),
            },
            LastRun::Ran(cp) => StoredEnd::Ran(cp.to_bytes()),
        };
        let stored = StoredRun {
            key: key.to_owned(),
            patience: self.patience,
            seed: self.seed,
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
        let last = self.runs.lock().expect("no trial panicked").remove(&key);
        let mut from = match last {
            // Early stopping ended it after `epochs_run`: any budget from there stops alike.
            Some(LastRun::Stopped(outcome)) if outcome.epochs_run <= epochs => {
                let outcome = Outcome {
                    train_seconds: 0.0,
                    ..*outcome
                };
                let last = LastRun::Stopped(Box::new(outcome.clone()));
                if let Some(saving) = saving {
                    (saving.save)(outcome.epochs_run, self.run_bytes(&key, &last));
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
                (saving.save)(
                    cp.epochs(),
                    self.run_bytes(&key, &LastRun::Ran(Box::new(cp.clone()))),
                );
                saved = Instant::now();
            }
            from = t.checkpoint;
        };
        let outcome = Outcome {
            train_seconds: t0.elapsed().as_secs_f64(),
            ..self.outcome(&trained)
        };
        let last = match trained.checkpoint {
            Some(checkpoint) => LastRun::Ran(Box::new(checkpoint)),
            None => LastRun::Stopped(Box::new(outcome.clone())),
        };
        if let Some(saving) = saving {
            (saving.save)(outcome.epochs_run, self.run_bytes(&key, &last));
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
    /// a run of another configuration or objective (patience, seed, windows) or of more
    /// epochs than `budget`; nothing is put back then, so the trial trains from the start,
    /// to the same bits.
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
        let (train_set, _) = self.sets(config)?;
        let arch = tipguard_lstm_kernel::Architecture {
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
            StoredEnd::Stopped {
                val_loss,
                val_r2,
                epochs_run,
                best_epoch,
                model,
            } => {
                let model = ModelFile::from_json_str(&model)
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
                // Early stopping ends a run `patience` epochs after its best.
                if best_epoch == 0 || epochs_run != best_epoch + self.patience {
                    return Err(bad(format!(
                        "the saved run stopped after {epochs_run} epochs, its best at {best_epoch}: \
                         not patience {} after it",
                        self.patience
                    )));
                }
                if !val_loss.is_finite() || !val_r2.is_finite() {
                    return Err(bad(format!(
                        "the saved run's loss {val_loss} or R^2 {val_r2} is not finite"
                    )));
                }
                if epochs_run > budget {
                    return Err(other(
                        format!("a run stopped early after {epochs_run} epochs"),
                        format!("{key} for {budget} epochs"),
                    ));
                }
                let outcome = Outcome {
                    val_loss,
                    val_r2,
                    epochs_run,
                    best_epoch,
                    train_seconds: 0.0,
                    model,
                };
                (LastRun::Stopped(Box::new(outcome)), epochs_run)
            }
        };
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
