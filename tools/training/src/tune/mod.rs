//! `tipguard tune`: BOHB (Falkner et al. 2018) over the paper's search space, as the paper
//! chose its model, with plain Hyperband and random search on the same budget beside it.
//!
//! # How a study runs
//! - [`space`]: the search space and budget, a TOML file ([`space::Space`]).
//! - [`hyperband`]: the brackets of successive halving, epochs as the budget.
//! - [`kde`]: BOHB's model, proposing configurations once a budget has enough results.
//! - [`objective`]: one trial: train a configuration for a budget, best validation loss.
//! - [`db`]: the study in SQLite (WAL): a finished trial is a committed row.
//! - [`run`]: the schedule. Each stage of a bracket is proposed (or promoted) whole from the
//!   results committed before it, then its trials run in parallel, and the next stage
//!   waits for all of them. That barrier makes the study a function of its seed: proposals
//!   depend on results, never on which trial finished first, so a killed study resumed
//!   with `--resume` replays the committed trials from the store, runs the rest, and ends
//!   where an uninterrupted one ends.
//! - [`select`]: the model shipped is chosen among the best few full-budget runs by
//!   detection on the validation split (a forecaster that generalises further may also
//!   forecast the anomaly), with thresholds calibrated on the training split as
//!   `tipguard train` does.

pub mod db;
pub mod hyperband;
pub mod kde;
pub mod objective;
pub mod space;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Instant;

use tipguard_lstm_kernel::ModelFile;
use tipguard_trials::{Label, SplitMix64};

use crate::calibrate::{
    CalibrateError, ThresholdRule, error_distributions, error_distributions_where, thresholds,
};
use crate::data::{SplitConfig, TrialFile, imu_rate_hz};
use crate::error::DataError;
use db::{Db, DbError, Origin, Slot, Status, TrialRow};
use hyperband::Stage;
use kde::{Model, Settings};
use objective::Objective;
use space::{Config, Space, SpaceError};

/// How configurations are proposed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Hyperband's brackets, BOHB's density model proposing.
    Bohb,
    /// Hyperband's brackets, uniform proposals.
    Hyperband,
    /// Uniform proposals at the full budget, as many as Hyperband's epochs buy.
    Random,
}

impl Method {
    /// `bohb`, `hyperband`, `random`.
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Bohb => "bohb",
            Method::Hyperband => "hyperband",
            Method::Random => "random",
        }
    }

    /// The bracket of iteration `i`.
    pub fn bracket(self, space: &Space, i: usize) -> Vec<Stage> {
        match self {
            Method::Random => hyperband::random_bracket(&space.budget, i),
            _ => hyperband::bracket(&space.budget, i),
        }
    }
}

/// What a study is: everything that decides its trials. A resumed study must be asked the
/// same (only `iterations` may grow).
#[derive(Debug, Clone, PartialEq)]
pub struct Study {
    /// Trial files or folders.
    pub data: Vec<PathBuf>,
    /// The search space, as TOML text (stored with the study).
    pub space_toml: String,
    /// How configurations are proposed.
    pub method: Method,
    /// Seed of every training run (initial weights, shuffles, dropout).
    pub seed: u64,
    /// Seed of the proposals (uniform draws and the model's candidates): repetitions of a
    /// search on the same data and training differ only in it.
    pub search_seed: u64,
    /// Hyperband iterations (brackets) to run.
    pub iterations: usize,
    /// Early-stopping patience of every run, epochs.
    pub patience: usize,
    /// Assignment of trials to splits.
    pub split: SplitConfig,
    /// BOHB's settings.
    pub settings: Settings,
}

/// Why a study failed.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    /// The search space file.
    #[error(transparent)]
    Space(#[from] SpaceError),
    /// The data.
    #[error(transparent)]
    Data(#[from] DataError),
    /// The store.
    #[error(transparent)]
    Db(#[from] DbError),
    /// Calibrating the chosen model.
    #[error(transparent)]
    Calibrate(#[from] CalibrateError),
    /// The folder holds a study and `--resume` was not given.
    #[error(
        "{} already holds a study of {trials} trials: pass --resume to go on with it, or another --out",
        path.display()
    )]
    Exists {
        /// The database.
        path: PathBuf,
        /// Trials stored.
        trials: usize,
    },
    /// `--resume` with settings other than the stored study's.
    #[error(
        "cannot resume {}: its {key} is {stored}, this run asks {asked}",
        path.display()
    )]
    Mismatch {
        /// The database.
        path: PathBuf,
        /// The setting.
        key: &'static str,
        /// What the study stored.
        stored: String,
        /// What this run asked.
        asked: String,
    },
    /// A stored trial is not the one the schedule makes at its slot.
    #[error(
        "study {}: the stored trial at iteration {}, stage {}, configuration {} is {stored}, \
         the schedule makes {scheduled} (was the study made by another version of tipguard?)",
        path.display(), slot.iteration, slot.stage, slot.config_id
    )]
    Replay {
        /// The database.
        path: PathBuf,
        /// The slot.
        slot: Slot,
        /// The stored configuration and budget.
        stored: String,
        /// What the schedule asks there.
        scheduled: String,
    },
    /// A trial's model file does not read back.
    #[error("study {}: the model of configuration {config_id}: {what}", path.display())]
    Model {
        /// The database.
        path: PathBuf,
        /// The configuration.
        config_id: usize,
        /// What is wrong.
        what: String,
    },
    /// No full-budget run finished, so there is nothing to ship.
    #[error("no configuration finished its full budget of {epochs} epochs")]
    NoWinner {
        /// The full budget.
        epochs: usize,
    },
}

/// What [`run`] reports as it goes.
#[derive(Debug)]
pub enum Event<'a> {
    /// The schedule: trials and distinct configurations in all.
    Planned {
        /// Training runs.
        trials: usize,
        /// Configurations sampled.
        configs: usize,
        /// Trials already in the store (a resumed study).
        stored: usize,
    },
    /// A trial started.
    Started(&'a TrialRow),
    /// A trial finished (or was found finished in the store, `replayed`).
    Finished {
        /// The trial.
        row: &'a TrialRow,
        /// True when read from the store instead of run.
        replayed: bool,
    },
    /// A resumed trial found its configuration's saved run in the store: it goes on from
    /// the epochs given, or, when the saved run is refused (the reason given), trains from
    /// the start, to the same bits.
    Restored {
        /// The trial about to run.
        slot: Slot,
        /// Epochs the saved run had trained, or why it was refused.
        from: Result<usize, String>,
    },
}

/// Least time between two saves of a running trial's checkpoint in the store (a save comes
/// at the end of an epoch): a kill loses at most this much of each running trial, and the
/// epoch it was in (a save of a 460 KB run took 4 ms median: tools/training/BENCHMARKS.md).
pub const SAVE_EVERY: std::time::Duration = std::time::Duration::from_secs(30);

/// The store's format; a study of another format is not resumed. 2: HpBandSter's bracket
/// sizes and integers of equal width (a study of format 1 would not replay). 3: the trainer's
/// activations no longer follow the CPU's kernel path
/// (`tipguard_lstm_kernel::tanh_portable`); a study of format 2 was trained with that path,
/// so its runs are not the ones this trainer would run.
pub const FORMAT: &str = "tipguard-tune 3";

const META_KEYS: [&str; 8] = [
    "format",
    "method",
    "seed",
    "search_seed",
    "patience",
    "space",
    "split",
    "trials",
];

fn meta_values(study: &Study, objective: &Objective) -> [String; 8] {
    [
        FORMAT.to_string(),
        study.method.as_str().to_string(),
        study.seed.to_string(),
        study.search_seed.to_string(),
        study.patience.to_string(),
        study.space_toml.clone(),
        format!(
            "validation {} test {} seed {}",
            study.split.validation_fraction, study.split.test_fraction, study.split.seed
        ),
        fingerprint(objective),
    ]
}

/// What the search trains and validates on: per split, each trial's file name, sample count
/// and an FNV-1a hash of its samples' bits and labels. A resumed study must see the same
/// trials in the same splits, wherever the folder was given from.
fn fingerprint(o: &Objective) -> String {
    let mut out = String::new();
    for (role, files) in [
        ("train", &o.splits.train),
        ("validation", &o.splits.validation),
        ("test", &o.splits.test),
    ] {
        out.push_str(role);
        out.push(':');
        for f in files {
            let mut h: u64 = 0xcbf2_9ce4_8422_2325;
            let mut eat = |x: u32| {
                for b in x.to_le_bytes() {
                    h = (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
                }
            };
            for s in f.trial.samples() {
                s.iter().for_each(|v| eat(v.to_bits()));
            }
            for l in f.trial.labels().unwrap_or_default() {
                eat(*l as u32);
            }
            let name = f.path.file_name().unwrap_or_default().to_string_lossy();
            out.push_str(&format!(" {name}/{}/{h:016x}", f.trial.len()));
        }
        out.push('\n');
    }
    out
}

/// Trials and configurations of a schedule.
pub fn plan(study: &Study, space: &Space) -> (usize, usize) {
    (0..study.iterations)
        .map(|i| {
            let b = study.method.bracket(space, i);
            (b.iter().map(|s| s.configs).sum::<usize>(), b[0].configs)
        })
        .fold((0, 0), |(t, c), (a, b)| (t + a, c + b))
}

/// Opens the store for a study: a new one must be empty, a resumed one must have been
/// asked the same.
fn open_store(
    study: &Study,
    objective: &Objective,
    path: &Path,
    resume: bool,
) -> Result<Db, TuneError> {
    let mut db = Db::open(path)?;
    let stored = db.trials()?.len();
    let values = meta_values(study, objective);
    if db.meta("method")?.is_none() {
        if stored > 0 {
            return Err(TuneError::Exists {
                path: path.to_owned(),
                trials: stored,
            });
        }
        let pairs: Vec<(&str, String)> = META_KEYS.iter().copied().zip(values).collect();
        db.set_meta_all(&pairs)?;
    } else if !resume {
        return Err(TuneError::Exists {
            path: path.to_owned(),
            trials: stored,
        });
    } else {
        for (k, v) in META_KEYS.iter().zip(&values) {
            // A study from before the search seed was its own setting drew with its seed.
            let s = match db.meta(k)? {
                None if *k == "search_seed" => db.meta("seed")?.unwrap_or_default(),
                s => s.unwrap_or_default(),
            };
            if &s != v {
                return Err(TuneError::Mismatch {
                    path: path.to_owned(),
                    key: k,
                    stored: s,
                    asked: v.clone(),
                });
            }
        }
    }
    db.set_meta("iterations", &study.iterations.to_string())?;
    Ok(db)
}

/// The model BOHB proposes from: fitted on the largest budget with enough results.
fn fit_model(results: &[TrialRow], space: &Space, s: &Settings) -> Option<Model> {
    let kinds = space.kinds();
    let mut by_budget: HashMap<usize, Vec<(Vec<f64>, f64)>> = HashMap::new();
    for r in results {
        by_budget
            .entry(r.epochs)
            .or_default()
            .push((r.vector.clone(), r.loss()));
    }
    let mut budgets: Vec<usize> = by_budget.keys().copied().collect();
    budgets.sort_unstable_by(|a, b| b.cmp(a));
    budgets
        .into_iter()
        .find_map(|e| Model::fit(&by_budget[&e], e, &kinds, s))
}

/// Runs (or resumes) a study with `jobs` trials at a time; returns every trial.
pub fn run(
    study: &Study,
    db_path: &Path,
    resume: bool,
    jobs: usize,
    mut on: impl FnMut(Event<'_>),
) -> Result<Vec<TrialRow>, TuneError> {
    let space = Space::from_toml(&study.space_toml)?;
    let objective = Objective::load(&study.data, &study.split, study.patience, study.seed)?;
    let db = open_store(study, &objective, db_path, resume)?;
    let stored: HashMap<Slot, TrialRow> = db
        .trials()?
        .into_iter()
        .filter(|r| r.status != Status::Running)
        .map(|r| (r.slot, r))
        .collect();
    let (trials, configs) = plan(study, &space);
    on(Event::Planned {
        trials,
        configs,
        stored: stored.len(),
    });
    // Study time goes on from the last session's.
    let offset = stored
        .values()
        .filter_map(|r| r.finished)
        .fold(0.0, f64::max);
    let t0 = Instant::now();
    let clock = move || offset + t0.elapsed().as_secs_f64();
    let kinds = space.kinds();
    let full = space.budget.full_epochs();
    let mut results: Vec<TrialRow> = Vec::new();
    let mut next_config = 0;
    for it in 0..study.iterations {
        objective.forget_runs();
        db.forget_runs_before(it)?;
        let stages = study.method.bracket(&space, it);
        let mut rng = SplitMix64::stream(study.search_seed, it as u64, 0x7475_6e65);
        let model = match study.method {
            Method::Bohb => fit_model(&results, &space, &study.settings),
            _ => None,
        };
        let mut current: Vec<(usize, Vec<f64>, Origin)> = (0..stages[0].configs)
            .map(|_| {
                let id = next_config;
                next_config += 1;
                let coin = rng.next_f64();
                match &model {
                    Some(m) if coin >= study.settings.random_fraction => {
                        (id, m.propose(&study.settings, &mut rng), Origin::Model)
                    }
                    _ => (id, kde::uniform(&kinds, &mut rng), Origin::Random),
                }
            })
            .collect();
        for (k, stage) in stages.iter().enumerate() {
            if k > 0 {
                let prev: Vec<&TrialRow> = results
                    .iter()
                    .filter(|r| r.slot.iteration == it && r.slot.stage == k - 1)
                    .collect();
                let mut ranked: Vec<&&TrialRow> = prev.iter().collect();
                ranked.sort_by(|a, b| {
                    a.loss()
                        .total_cmp(&b.loss())
                        .then(a.slot.config_id.cmp(&b.slot.config_id))
                });
                current = ranked
                    .iter()
                    .take(stage.configs)
                    .map(|r| (r.slot.config_id, r.vector.clone(), Origin::Promoted))
                    .collect();
                current.sort_by_key(|c| c.0);
            }
            let pending: Vec<Pending> = current
                .iter()
                .map(|(id, x, origin)| Pending {
                    slot: Slot {
                        iteration: it,
                        stage: k,
                        config_id: *id,
                    },
                    config: space.decode(x),
                    vector: x.clone(),
                    origin: *origin,
                    epochs: stage.epochs,
                })
                .collect();
            let rows = run_stage(
                &db, db_path, &objective, &stored, pending, jobs, full, &clock, &mut on,
            )?;
            results.extend(rows);
        }
    }
    // Every iteration ran: no stage goes on from a saved run any more.
    db.forget_runs_before(study.iterations)?;
    // A study resumed with fewer iterations is the shorter study: its trials only.
    Ok(db
        .trials()?
        .into_iter()
        .filter(|r| r.slot.iteration < study.iterations)
        .collect())
}

struct Pending {
    slot: Slot,
    config: Config,
    vector: Vec<f64>,
    origin: Origin,
    epochs: usize,
}

enum Msg {
    Started(usize, f64),
    /// Boxed: a trained model is far larger than a start.
    Done(
        usize,
        Box<Result<objective::Outcome, objective::TrialError>>,
        f64,
    ),
    /// Where a running or finished trial is: epochs trained, bytes to store.
    Saved(usize, usize, Vec<u8>),
}

/// Runs one stage's trials, reusing those the store holds, `jobs` at a time.
#[allow(clippy::too_many_arguments)]
fn run_stage(
    db: &Db,
    db_path: &Path,
    objective: &Objective,
    stored: &HashMap<Slot, TrialRow>,
    pending: Vec<Pending>,
    jobs: usize,
    full: usize,
    clock: &(dyn Fn() -> f64 + Sync),
    on: &mut impl FnMut(Event<'_>),
) -> Result<Vec<TrialRow>, TuneError> {
    let mut rows: Vec<Option<TrialRow>> = vec![None; pending.len()];
    let mut todo = Vec::new();
    for (i, p) in pending.iter().enumerate() {
        match stored.get(&p.slot) {
            Some(r) => {
                let same_point = r.vector.len() == p.vector.len()
                    && r.vector
                        .iter()
                        .zip(&p.vector)
                        .all(|(a, b)| a.to_bits() == b.to_bits());
                if r.config != p.config
                    || r.epochs != p.epochs
                    || !same_point
                    || r.origin != p.origin
                {
                    let trial = |c: &Config, epochs: usize, origin: Origin, x: &[f64]| {
                        let (c, o) = (c.describe(), origin.as_str());
                        format!("{c} for {epochs} epochs ({o}, point {x:?})")
                    };
                    return Err(TuneError::Replay {
                        path: db_path.to_owned(),
                        slot: p.slot,
                        stored: trial(&r.config, r.epochs, r.origin, &r.vector),
                        scheduled: trial(&p.config, p.epochs, p.origin, &p.vector),
                    });
                }
                on(Event::Finished {
                    row: r,
                    replayed: true,
                });
                rows[i] = Some(r.clone());
            }
            None => todo.push(i),
        }
    }
    // A trial a killed session left, or the next stage of one, goes on from its saved run.
    for &i in &todo {
        let p = &pending[i];
        if objective.holds(&p.config) {
            continue;
        }
        if let Some(bytes) = db.saved_run(p.slot.iteration, p.slot.config_id)? {
            let from = objective
                .restore(&p.config, p.epochs, &bytes)
                .map_err(|e| e.to_string());
            on(Event::Restored { slot: p.slot, from });
        }
    }
    let workers = jobs.clamp(1, todo.len().max(1));
    // A trial alone on two cores trains on both (the result does not depend on it); it
    // asks before every epoch, so the last trial of a stage takes the core the others freed.
    let idle = AtomicUsize::new(0);
    let threads = || {
        if jobs >= crate::PARTS && idle.load(Ordering::SeqCst) + 1 >= workers {
            crate::PARTS
        } else {
            1
        }
    };
    let next = AtomicUsize::new(0);
    let abort = AtomicBool::new(false);
    let (tx, rx) = mpsc::channel::<Msg>();
    let mut failure: Option<TuneError> = None;
    std::thread::scope(|scope| {
        for _ in 0..workers {
            let tx = tx.clone();
            let (next, abort, todo, pending) = (&next, &abort, &todo, &pending);
            let (idle, threads) = (&idle, &threads);
            scope.spawn(move || {
                loop {
                    let n = next.fetch_add(1, Ordering::SeqCst);
                    if n >= todo.len() || abort.load(Ordering::SeqCst) {
                        idle.fetch_add(1, Ordering::SeqCst);
                        return;
                    }
                    let p = &pending[todo[n]];
                    let _ = tx.send(Msg::Started(todo[n], clock()));
                    let save = |epochs, bytes| {
                        let _ = tx.send(Msg::Saved(todo[n], epochs, bytes));
                    };
                    let saving = objective::Saving {
                        every: SAVE_EVERY,
                        save: &save,
                    };
                    let r = objective.run_with(&p.config, p.epochs, threads, Some(&saving));
                    let _ = tx.send(Msg::Done(todo[n], Box::new(r), clock()));
                }
            });
        }
        drop(tx);
        for msg in rx {
            // After a failure no new trial starts, but those running still finish and are
            // recorded (if the store lets them): their work is kept for a resume.
            let step = match msg {
                Msg::Started(i, at) => {
                    let p = &pending[i];
                    db.start(p.slot, p.epochs, &p.config, &p.vector, p.origin, at)
                        .map(|()| {
                            let row = TrialRow {
                                id: 0,
                                slot: p.slot,
                                epochs: p.epochs,
                                config: p.config,
                                vector: p.vector.clone(),
                                origin: p.origin,
                                status: Status::Running,
                                val_loss: None,
                                val_r2: None,
                                epochs_run: None,
                                best_epoch: None,
                                train_seconds: None,
                                started: at,
                                finished: None,
                                error: None,
                            };
                            on(Event::Started(&row));
                        })
                }
                Msg::Saved(i, epochs, bytes) => {
                    let slot = pending[i].slot;
                    db.save_run(slot.iteration, slot.config_id, epochs, &bytes)
                }
                Msg::Done(i, r, at) => {
                    let p = &pending[i];
                    let result = match &*r {
                        Ok(o) => {
                            let model = (p.epochs >= full).then(|| o.model.to_json_string());
                            db.finish(
                                p.slot,
                                Status::Done,
                                Some(o.val_loss),
                                Some(o.val_r2),
                                o.epochs_run,
                                o.best_epoch,
                                o.train_seconds,
                                at,
                                None,
                                model.as_deref(),
                            )
                        }
                        Err(e) => db.finish(
                            p.slot,
                            Status::Failed,
                            None,
                            None,
                            0,
                            0,
                            0.0,
                            at,
                            Some(&e.to_string()),
                            None,
                        ),
                    };
                    result.and_then(|()| {
                        let row = db
                            .trials()?
                            .into_iter()
                            .find(|x| x.slot == p.slot)
                            .ok_or_else(|| DbError::Corrupt {
                                path: db_path.to_owned(),
                                id: -1,
                                what: format!(
                                    "the trial just finished at {:?} is not stored",
                                    p.slot
                                ),
                            })?;
                        on(Event::Finished {
                            row: &row,
                            replayed: false,
                        });
                        rows[i] = Some(row);
                        Ok(())
                    })
                }
            };
            if let Err(e) = step {
                abort.store(true, Ordering::SeqCst);
                failure.get_or_insert(e.into());
            }
        }
    });
    if let Some(e) = failure {
        return Err(e);
    }
    Ok(rows
        .into_iter()
        .map(|r| r.expect("every trial ran"))
        .collect())
}

/// How well a model's residuals separate tip-over risk from normal driving, at its
/// calibrated thresholds: the forecasts touching a tip-over risk in the searched trials
/// (training and validation splits; training fits normal windows only, so their risk
/// windows are unseen), against the validation split's normal forecasts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Share of forecasts touching a tip-over risk with at least
    /// [`DETECTION_AXES`] axes over their MSE threshold.
    pub risk_flagged: f64,
    /// Share of normal validation forecasts flagged so.
    pub normal_flagged: f64,
    /// Forecasts scored touching a risk.
    pub risk_windows: usize,
}

impl Detection {
    /// Youden's J: `risk_flagged - normal_flagged`.
    pub fn score(&self) -> f64 {
        self.risk_flagged - self.normal_flagged
    }
}

/// Axes over threshold at once that flag a forecast (the policy's SlowDown vote).
pub const DETECTION_AXES: usize = 2;

/// A finalist of the search: a full-budget run, its calibrated model and its detection.
#[derive(Debug, Clone)]
pub struct Finalist {
    /// The trial.
    pub row: TrialRow,
    /// Its model, thresholds calibrated on the training split.
    pub model: ModelFile,
    /// Detection (`None` when the searched trials hold no risk window).
    pub detection: Option<Detection>,
}

fn flagged_share(d: &crate::calibrate::ErrorDistributions, th: &[f64]) -> f64 {
    let n = d.len();
    if n == 0 {
        return 0.0;
    }
    let hits = (0..n)
        .filter(|&w| {
            (0..d.mse.len())
                .filter(|&k| f64::from(d.mse[k][w]) > th[k])
                .count()
                >= DETECTION_AXES
        })
        .count();
    hits as f64 / n as f64
}

/// The `top` best full-budget runs by validation loss, calibrated (`rule` on the training
/// split, a forecast at every `calibration_step` samples) and scored for [`Detection`];
/// sorted best first: by detection score when every finalist has one,
/// else by validation loss.
pub fn select(
    study: &Study,
    db_path: &Path,
    top: usize,
    rule: ThresholdRule,
    calibration_step: usize,
) -> Result<Vec<Finalist>, TuneError> {
    let space = Space::from_toml(&study.space_toml)?;
    let full = space.budget.full_epochs();
    let db = Db::open_existing(db_path)?;
    let objective = Objective::load(&study.data, &study.split, study.patience, study.seed)?;
    let mut rows: Vec<TrialRow> = db
        .trials()?
        .into_iter()
        .filter(|r| {
            r.status == Status::Done && r.epochs >= full && r.slot.iteration < study.iterations
        })
        .collect();
    // Ties by slot, never by row id (the order racing workers started in).
    rows.sort_by(|a, b| a.loss().total_cmp(&b.loss()).then(a.slot.cmp(&b.slot)));
    rows.truncate(top.max(1));
    if rows.is_empty() {
        return Err(TuneError::NoWinner { epochs: full });
    }
    let touches_risk = |w: &tipguard_trials::Window<'_>| {
        w.labels.is_some_and(|l| {
            l.iter()
                .any(|&x| x == Label::TipOverRisk || x == Label::TippedOver)
        })
    };
    let mut finalists = Vec::new();
    for row in rows {
        let bad = |what: String| TuneError::Model {
            path: db_path.to_owned(),
            config_id: row.slot.config_id,
            what,
        };
        let text = db
            .model(row.slot)?
            .ok_or_else(|| bad("not stored".into()))?;
        let mut model = ModelFile::from_json_str(&text).map_err(|e| bad(e.to_string()))?;
        let step = calibration_step.max(1);
        let cal = error_distributions(&model, &objective.splits.train, step, true)?;
        let th = thresholds(&cal, rule)?;
        let normal = error_distributions(&model, &objective.splits.validation, step, true);
        // Training saw only the normal windows of its trials, so their risk windows are as
        // unseen as the validation split's: both are scored (the test split never is).
        let searched: Vec<TrialFile> = objective
            .splits
            .train
            .iter()
            .chain(&objective.splits.validation)
            .cloned()
            .collect();
        let risk = error_distributions_where(&model, &searched, step, touches_risk);
        let detection = match (normal, risk) {
            (Ok(n), Ok(r)) => Some(Detection {
                risk_flagged: flagged_share(&r, &th.mse),
                normal_flagged: flagged_share(&n, &th.mse),
                risk_windows: r.len(),
            }),
            (_, Err(CalibrateError::NoWindows)) | (Err(CalibrateError::NoWindows), _) => None,
            (Err(e), _) | (_, Err(e)) => return Err(e.into()),
        };
        model.thresholds = Some(th);
        model.imu_rate_hz = Some(imu_rate_hz(&objective.splits.train)?);
        finalists.push(Finalist {
            row,
            model,
            detection,
        });
    }
    if finalists.iter().all(|f| f.detection.is_some()) {
        finalists.sort_by(|a, b| {
            let (sa, sb) = (a.detection.unwrap().score(), b.detection.unwrap().score());
            sb.total_cmp(&sa)
                .then(a.row.loss().total_cmp(&b.row.loss()))
        });
    }
    Ok(finalists)
}
