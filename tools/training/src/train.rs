//! The training loop: shuffled mini-batches, BPTT on a fixed split of each batch across
//! threads, Adam, validation after every epoch, early stopping.
//!
//! # Determinism
//! Every batch is cut into [`PARTS`] fixed parts (the first `ceil(B / PARTS)` windows, then
//! the rest). Each part's gradient is summed over its windows in order, then the parts are
//! added in part order, whatever thread computed them. Shuffles and dropout masks come from
//! streams of the seed keyed by epoch and window position. So a seed gives the same model
//! bit for bit with one thread or two.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Mutex, RwLock};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use tipguard_lstm_kernel::Architecture;

use crate::adam::Adam;
use crate::batched::{self, BatchWorkspace, LANES};
use crate::bptt::{Masks, Transposed, Workspace, backward, forward, sum_squared_error};
use crate::data::WindowSet;
use crate::error::TrainError;
use crate::metrics::{R2, r2_score};
use crate::params::{Layout, Params};
use crate::real::Real;
use crate::stored;
use tipguard_trials::SplitMix64;

/// Parts each batch is split into; the reduction order of the gradient. Two, for the two
/// cores this project runs on; the result does not depend on how many threads share them.
pub const PARTS: usize = 2;

/// Hyperparameters of one training run (the paper's are the defaults where it gives them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// LSTM hidden units, H (paper's best: 19).
    pub hidden: usize,
    /// Most epochs to run (the paper: 20 to 100).
    pub max_epochs: usize,
    /// Windows per mini-batch (paper: 16).
    pub batch_size: usize,
    /// Adam's learning rate (1e-3, Keras's and PyTorch's default).
    pub learning_rate: f64,
    /// Dropout probability on the repeated vector and on the decoder outputs (0 = off;
    /// the paper tried 0.2).
    pub dropout: f64,
    /// Stop after this many epochs without a better validation loss (then restore the best).
    pub patience: usize,
    /// An improvement smaller than this (relative to the best loss) does not count.
    pub min_rel_improvement: f64,
    /// Seed of the initial weights, the shuffles and the dropout masks.
    pub seed: u64,
    /// Worker threads, 1 to [`PARTS`] (the result does not depend on it).
    pub threads: usize,
    /// How each part's windows go through the network (the result does not depend on it).
    pub pass: Pass,
}

/// How a part's windows go through forward and backward passes. Both give the same bits
/// ([`crate::batched`]'s contract, tested); the window-at-a-time pass stays as the
/// reference the batched one is checked and timed against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Pass {
    /// Up to [`LANES`] windows a pass, matrix-matrix products ([`crate::batched`]).
    #[default]
    Batched,
    /// One window at a time, matrix-vector products ([`crate::bptt`]).
    WindowAtATime,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            hidden: 19,
            max_epochs: 100,
            batch_size: 16,
            learning_rate: 1e-3,
            dropout: 0.0,
            patience: 5,
            min_rel_improvement: 1e-3,
            seed: 1,
            threads: PARTS,
            pass: Pass::Batched,
        }
    }
}

impl TrainConfig {
    fn check(&self) -> Result<(), TrainError> {
        let bad = |field, value: String, allowed| {
            Err(TrainError::Config {
                field,
                value,
                allowed,
            })
        };
        if !(1..=256).contains(&self.hidden) {
            return bad("hidden", self.hidden.to_string(), "1 to 256");
        }
        if self.max_epochs == 0 {
            return bad("max_epochs", "0".into(), "1 or more");
        }
        if self.batch_size == 0 {
            return bad("batch_size", "0".into(), "1 or more");
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return bad(
                "learning_rate",
                self.learning_rate.to_string(),
                "finite > 0",
            );
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad("dropout", self.dropout.to_string(), "0 <= p < 1");
        }
        if !(1..=PARTS).contains(&self.threads) {
            return bad("threads", self.threads.to_string(), "1 to 2");
        }
        Ok(())
    }
}

/// What one epoch gave.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochStats {
    /// 1-based.
    pub epoch: usize,
    /// Mean training loss (MSE, normalised units, dropout on) over the epoch's batches.
    pub train_loss: f64,
    /// Validation MSE after the epoch (no dropout).
    pub val_loss: f64,
    /// Validation R^2 after the epoch ([`r2_score`]).
    pub val_r2: f64,
    /// Wall time of the epoch's training pass (without validation), s.
    pub train_seconds: f64,
    /// Wall time including validation, s.
    pub seconds: f64,
    /// The validation loss is the best so far.
    pub best: bool,
}

/// Progress of [`train`], for a progress bar.
#[derive(Debug, Clone, PartialEq)]
pub enum Progress<'a> {
    /// A batch is done.
    Batch {
        /// 1-based epoch.
        epoch: usize,
        /// Batches done in this epoch.
        done: usize,
        /// Batches per epoch.
        total: usize,
        /// Mean training loss of the epoch so far.
        loss: f64,
    },
    /// An epoch is done.
    Epoch(&'a EpochStats),
}

/// The result of [`train`].
#[derive(Debug, Clone)]
pub struct Trained<T> {
    /// The parameters of the best epoch by validation loss.
    pub params: Params<T>,
    /// One entry per epoch run.
    pub history: Vec<EpochStats>,
    /// 1-based epoch whose parameters were kept.
    pub best_epoch: usize,
    /// True if early stopping ended the run before `max_epochs`.
    pub stopped_early: bool,
    /// Wall time of the whole run, s.
    pub seconds: f64,
    /// Where the run stopped, to go on from with a larger `max_epochs` ([`train_on`]); `None`
    /// when early stopping ended it (a larger budget stops at the same epoch).
    pub checkpoint: Option<Checkpoint<T>>,
}

/// The whole state of a training run after its last epoch: the parameters, Adam's moments
/// and step count, the best epoch so far, the history (the epochs since the best follow). The epoch's
/// shuffle and dropout masks come from streams keyed by the epoch, so nothing else carries
/// over: going on from here to `max_epochs` gives the bits a run of `max_epochs` from the
/// start gives (tested).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint<T> {
    /// The configuration it was trained with (`max_epochs` and `threads` may differ when it
    /// goes on; nothing else may).
    cfg: TrainConfig,
    /// The windows' and the network's shape.
    arch: Architecture,
    values: Vec<T>,
    adam: Adam<T>,
    best: (f64, usize, Vec<T>),
    history: Vec<EpochStats>,
}

impl<T: Real> Checkpoint<T> {
    /// Epochs run so far.
    pub fn epochs(&self) -> usize {
        self.history.len()
    }

    /// Whether a run of `cfg` on `windows` training windows of `arch` may go on from here:
    /// the same configuration but for `max_epochs` and `threads`, the same windows' and
    /// network's shape, no fewer epochs than already run, and Adam's step count that of
    /// the epochs run over that many windows.
    ///
    /// # Errors
    /// [`TrainError::Checkpoint`], naming both.
    pub fn check_goes_on(
        &self,
        cfg: &TrainConfig,
        arch: Architecture,
        windows: usize,
    ) -> Result<(), TrainError> {
        let same = TrainConfig {
            max_epochs: cfg.max_epochs,
            threads: cfg.threads,
            ..self.cfg.clone()
        };
        let steps =
            (self.epochs() as u64).checked_mul(windows.div_ceil(cfg.batch_size.max(1)) as u64);
        if same != *cfg
            || cfg.max_epochs < self.epochs()
            || self.arch != arch
            || steps != Some(u64::from(self.adam.steps()))
        {
            return Err(TrainError::Checkpoint {
                checkpoint: format!(
                    "{:?} on {:?} after {} epochs, {} Adam steps",
                    self.cfg,
                    self.arch,
                    self.epochs(),
                    self.adam.steps()
                ),
                asked: format!("{cfg:?} on {arch:?}, {windows} training windows"),
            });
        }
        Ok(())
    }
}

/// The first bytes of a stored checkpoint: the format's name and version. Another version is
/// refused, never read as this one.
const CHECKPOINT_MAGIC: &[u8; 8] = b"tgckpt02";

/// The largest size of any dimension a stored checkpoint may give its network: with every
/// size at most this, the layout's products and sums cannot overflow.
const MAX_STORED_SIZE: usize = 1 << 16;

impl Checkpoint<f32> {
    /// The checkpoint as bytes to store, every float to the bit (`crate::stored`: a format
    /// tag, a hash, postcard). [`Checkpoint::from_bytes`] gives it back, and a run going on
    /// from either gives the same bits.
    pub fn to_bytes(&self) -> Vec<u8> {
        stored::seal(CHECKPOINT_MAGIC, self)
    }

    /// A checkpoint from [`Checkpoint::to_bytes`]'s bytes, checked so that a run going on
    /// from it cannot index out of bounds, overflow, or start from values no run of its
    /// configuration holds: the tag and hash; the configuration; the network's sizes; the
    /// parameters, Adam's moments and the best parameters against the network, all finite;
    /// Adam's settings those its configuration gives; the history's epochs, finite; and the
    /// best epoch within them, with its loss. [`Checkpoint::check_goes_on`] then compares
    /// it with the run asked for.
    ///
    /// # Errors
    /// [`TrainError::CheckpointBytes`], saying what does not fit.
    pub fn from_bytes(bytes: &[u8]) -> Result<Checkpoint<f32>, TrainError> {
        let bad = |what: String| TrainError::CheckpointBytes { what };
        let cp: Checkpoint<f32> = stored::unseal(CHECKPOINT_MAGIC, bytes)
            .map_err(|e| bad(format!("the stored checkpoint {e}")))?;
        cp.check_consistent()
            .map_err(|e| bad(format!("the stored checkpoint is refused: {e}")))?;
        Ok(cp)
    }

    /// [`Checkpoint::from_bytes`]'s checks of a decoded checkpoint.
    fn check_consistent(&self) -> Result<(), String> {
        self.cfg
            .check()
            .map_err(|e| format!("its configuration is refused: {e}"))?;
        let a = self.arch;
        let sizes = [a.features, a.hidden, a.input_len, a.output_len];
        if sizes.iter().any(|&s| s == 0 || s > MAX_STORED_SIZE) {
            return Err(format!("its network's sizes {a:?} are out of range"));
        }
        if self.cfg.hidden != a.hidden {
            return Err(format!(
                "its configuration has {} hidden units, its network {}",
                self.cfg.hidden, a.hidden
            ));
        }
        let n = Layout::new(a).len;
        let vectors = [
            ("parameters", self.values.as_slice()),
            ("Adam's first moments", self.adam.m.as_slice()),
            ("Adam's second moments", self.adam.v.as_slice()),
            ("best parameters", self.best.2.as_slice()),
        ];
        for (what, values) in vectors {
            if values.len() != n {
                return Err(format!(
                    "its {what} number {}, where its network has {n} parameters",
                    values.len()
                ));
            }
            if let Some(i) = values.iter().position(|x| !x.is_finite()) {
                return Err(format!("its {what} hold {} at {i}", values[i]));
            }
        }
        let expected = Adam::<f32>::new(0, self.cfg.learning_rate);
        let settings = |a: &Adam<f32>| [a.lr, a.beta1, a.beta2, a.eps].map(f64::to_bits);
        if settings(&self.adam) != settings(&expected) {
            return Err(format!(
                "its Adam settings (lr {}, betas {} and {}, eps {}) are not its configuration's",
                self.adam.lr, self.adam.beta1, self.adam.beta2, self.adam.eps
            ));
        }
        for (i, e) in self.history.iter().enumerate() {
            if e.epoch != i + 1 {
                return Err(format!("history entry {} is epoch {}", i + 1, e.epoch));
            }
            let numbers = [
                e.train_loss,
                e.val_loss,
                e.val_r2,
                e.train_seconds,
                e.seconds,
            ];
            if numbers.iter().any(|x| !x.is_finite()) {
                return Err(format!("epoch {} of its history is not finite", e.epoch));
            }
        }
        let (best_loss, best_epoch) = (self.best.0, self.best.1);
        let kept = best_epoch
            .checked_sub(1)
            .and_then(|i| self.history.get(i))
            .ok_or_else(|| format!("best epoch {best_epoch} of {} epochs run", self.epochs()))?;
        if kept.val_loss.to_bits() != best_loss.to_bits() {
            return Err(format!(
                "its best loss {best_loss} is not epoch {best_epoch}'s {}",
                kept.val_loss
            ));
        }
        Ok(())
    }
}

struct Part<T> {
    ws: BatchWorkspace<T>,
    /// The window-at-a-time pass's buffers ([`Pass::WindowAtATime`]).
    ref_ws: Workspace<T>,
    grad: Vec<T>,
    /// One set of dropout masks per window of a batched pass.
    masks: Vec<Masks<T>>,
    sse: f64,
}

/// One batch as the parts see it.
#[derive(Debug, Clone, Copy, Default)]
struct BatchSpec {
    epoch: usize,
    /// Index of the batch's first window in the epoch's order.
    start: usize,
    len: usize,
}

/// What the main thread and the worker share during a run. The worker is told of a new
/// batch by `job` and answers through `done`; between the two the main thread touches
/// neither the parameters nor the worker's parts, so the locks are never contended (they
/// are there so the sharing needs no `unsafe`).
struct Shared<T> {
    params: RwLock<(Vec<T>, Transposed<T>)>,
    order: RwLock<Vec<usize>>,
    spec: Mutex<BatchSpec>,
    parts: Vec<Mutex<Part<T>>>,
    job: AtomicUsize,
    done: AtomicUsize,
    stop: AtomicBool,
}

/// Waits until `cond` holds: spins briefly (a batch takes about 0.1 ms), then yields the
/// core, which matters on a 2-core machine shared with other work.
fn wait_until(cond: impl Fn() -> bool) {
    let mut spins = 0u32;
    while !cond() {
        if spins < 2000 {
            std::hint::spin_loop();
            spins += 1;
        } else {
            std::thread::yield_now();
        }
    }
}

/// Computes part `p` of a batch: the gradient of its windows, summed in order.
fn compute_part<T: Real>(
    cfg: &TrainConfig,
    layout: &Layout,
    train: &WindowSet,
    shared: &Shared<T>,
    p: usize,
) {
    let spec = *shared.spec.lock().expect("no thread panicked");
    let guard = shared.params.read().expect("no thread panicked");
    let (params, wt) = (&guard.0, &guard.1);
    let order = shared.order.read().expect("no thread panicked");
    let mut part = shared.parts[p].lock().expect("no thread panicked");
    let part = &mut *part;
    let batch = &order[spec.start..spec.start + spec.len];
    let per_part = batch.len().div_ceil(PARTS);
    let scale = T::from_f64(1.0 / (batch.len() * train.target_size()) as f64);
    part.grad.fill(T::ZERO);
    part.sse = 0.0;
    let lo = (p * per_part).min(batch.len());
    let hi = ((p + 1) * per_part).min(batch.len());
    // Windows in order, up to `LANES` a pass (one for the reference): the same bits either
    // way (`batched`'s contract). Each window's dropout masks come from its position.
    let per_pass = match cfg.pass {
        Pass::Batched => LANES,
        Pass::WindowAtATime => 1,
    };
    for (ci, chunk) in batch[lo..hi].chunks(per_pass).enumerate() {
        let n = chunk.len();
        let masks = if cfg.dropout > 0.0 {
            for (k, m) in part.masks[..n].iter_mut().enumerate() {
                let pos = (spec.start + lo + ci * per_pass + k) as u64;
                let mut r = SplitMix64::stream(cfg.seed, spec.epoch as u64, pos);
                m.redraw(cfg.dropout, &mut r);
            }
            Some(&part.masks[..n])
        } else {
            None
        };
        if cfg.pass == Pass::WindowAtATime {
            let w = chunk[0];
            let m = masks.map(|m| &m[0]);
            forward(layout, params, train.input(w), m, &mut part.ref_ws);
            part.sse += backward(
                layout,
                params,
                train.target(w),
                scale,
                m,
                wt,
                &mut part.ref_ws,
                &mut part.grad,
            );
            continue;
        }
        let (mut inputs, mut targets): ([&[f32]; LANES], [&[f32]; LANES]) =
            ([&[]; LANES], [&[]; LANES]);
        for (k, &w) in chunk.iter().enumerate() {
            (inputs[k], targets[k]) = (train.input(w), train.target(w));
        }
        batched::forward(layout, params, &inputs[..n], masks, &mut part.ws);
        batched::backward(
            layout,
            params,
            &targets[..n],
            scale,
            masks,
            wt,
            &mut part.ws,
            &mut part.grad,
            &mut part.sse,
        );
    }
}

fn check_windows(
    arch: Architecture,
    set: &WindowSet,
    split: &'static str,
) -> Result<(), TrainError> {
    if set.spec.input_len != arch.input_len
        || set.spec.output_len != arch.output_len
        || set.features != arch.features
    {
        return Err(TrainError::WindowShape {
            expected: format!(
                "{} x {} x {}",
                arch.input_len, arch.output_len, arch.features
            ),
            found: format!(
                "{} x {} x {}",
                set.spec.input_len, set.spec.output_len, set.features
            ),
        });
    }
    if set.is_empty() {
        return Err(TrainError::NoWindows { split });
    }
    Ok(())
}

/// Trains a forecaster on `train`, early-stopping on `validation`. Starts from `init` when
/// given (its architecture must match the windows and `cfg.hidden`), else from
/// [`Params::init`] with `cfg.seed`.
pub fn train<T: Real>(
    cfg: &TrainConfig,
    train: &WindowSet,
    validation: &WindowSet,
    init: Option<Params<T>>,
    progress: impl FnMut(Progress<'_>),
) -> Result<Trained<T>, TrainError> {
    run(cfg, train, validation, init, None, progress)
}

/// Goes on with a run from `from` (a [`Trained::checkpoint`]) up to `cfg.max_epochs`, on the
/// same windows: the same bits as [`train`] for `cfg.max_epochs` from the start (parameters,
/// history, best epoch, whether it stopped early), at the cost of the added epochs only: a
/// budget hyperband promotes a configuration to costs those, not the whole run again.
/// `progress` hears the added epochs, and [`Trained::seconds`] counts them alone.
///
/// # Errors
/// As [`train`], and [`TrainError::Checkpoint`] when `cfg` differs from the checkpoint's but
/// for `max_epochs` and `threads`, or `max_epochs` is below the epochs already run.
pub fn train_on<T: Real>(
    cfg: &TrainConfig,
    train: &WindowSet,
    validation: &WindowSet,
    from: Checkpoint<T>,
    progress: impl FnMut(Progress<'_>),
) -> Result<Trained<T>, TrainError> {
    run(cfg, train, validation, None, Some(from), progress)
}

fn run<T: Real>(
    cfg: &TrainConfig,
    train: &WindowSet,
    validation: &WindowSet,
    init: Option<Params<T>>,
    from: Option<Checkpoint<T>>,
    mut progress: impl FnMut(Progress<'_>),
) -> Result<Trained<T>, TrainError> {
    cfg.check()?;
    let arch = Architecture {
        features: train.features,
        hidden: cfg.hidden,
        input_len: train.spec.input_len,
        output_len: train.spec.output_len,
    };
    check_windows(arch, train, "train")?;
    check_windows(arch, validation, "validation")?;
    let t0 = Instant::now();
    let mut params = match init {
        Some(p) if p.layout.arch == arch => p,
        Some(p) => {
            return Err(TrainError::WindowShape {
                expected: format!("{arch:?}"),
                found: format!("initial parameters for {:?}", p.layout.arch),
            });
        }
        None => Params::init(arch, cfg.seed),
    };
    if let Some(from) = &from {
        // The windows' shape too: the parameter count does not depend on the window lengths.
        from.check_goes_on(cfg, arch, train.len())?;
        params.values.copy_from_slice(&from.values);
    }
    let layout = params.layout.clone();
    let n_params = layout.len;
    let mut adam = Adam::<T>::new(n_params, cfg.learning_rate);
    let shared = Shared {
        params: RwLock::new((
            params.values.clone(),
            Transposed::new(&layout, &params.values),
        )),
        order: RwLock::new((0..train.len()).collect()),
        spec: Mutex::new(BatchSpec::default()),
        parts: (0..PARTS)
            .map(|_| {
                Mutex::new(Part {
                    ws: BatchWorkspace::new(&layout),
                    ref_ws: Workspace::new(&layout),
                    grad: vec![T::ZERO; n_params],
                    masks: vec![Masks::new(&layout); LANES],
                    sse: 0.0,
                })
            })
            .collect(),
        job: AtomicUsize::new(0),
        done: AtomicUsize::new(0),
        stop: AtomicBool::new(false),
    };
    let mut grad = vec![T::ZERO; n_params];
    let n = train.len();
    let batches = n.div_ceil(cfg.batch_size);
    let values_per_target = train.target_size();
    let mut history = Vec::new();
    let mut best: Option<(f64, usize, Vec<T>)> = None;
    let mut since_best = 0;
    let mut stopped_early = false;
    let mut diverged = None;
    if let Some(from) = from {
        adam = from.adam;
        // The best epoch is the last that improved: every epoch since counted against it.
        since_best = from.history.len() - from.best.1;
        best = Some(from.best);
        history = from.history;
        // A run of the larger budget would have stopped after the checkpoint's last epoch.
        stopped_early = since_best >= cfg.patience && history.len() < cfg.max_epochs;
    }
    let first_epoch = history.len() + 1;

    std::thread::scope(|scope| {
        // The worker (thread 1) computes the parts p with p % threads == 1, the caller's
        // thread the others; one worker for the whole run, since spawning a thread per
        // batch costs more than a batch on this machine.
        let layout = &layout;
        let shared = &shared;
        if cfg.threads > 1 {
            scope.spawn(move || {
                let mut seen = 0;
                loop {
                    wait_until(|| {
                        shared.job.load(Ordering::Acquire) != seen
                            || shared.stop.load(Ordering::Acquire)
                    });
                    if shared.stop.load(Ordering::Acquire) {
                        return;
                    }
                    seen = shared.job.load(Ordering::Acquire);
                    for p in (1..PARTS).step_by(cfg.threads) {
                        compute_part(cfg, layout, train, shared, p);
                    }
                    shared.done.store(seen, Ordering::Release);
                }
            });
        }
        let mut job = 0;
        let last_epoch = if stopped_early { 0 } else { cfg.max_epochs };
        'epochs: for epoch in first_epoch..=last_epoch {
            let te = Instant::now();
            {
                // Stream (epoch, MAX) shuffles; (epoch, position) draws one window's masks.
                let mut rng = SplitMix64::stream(cfg.seed, epoch as u64, u64::MAX);
                let mut order = shared.order.write().expect("no thread panicked");
                order.sort_unstable();
                rng.shuffle(&mut order);
            }
            let mut epoch_sse = 0.0;
            for b in 0..batches {
                let start = b * cfg.batch_size;
                *shared.spec.lock().expect("no thread panicked") = BatchSpec {
                    epoch,
                    start,
                    len: cfg.batch_size.min(n - start),
                };
                job += 1;
                shared.job.store(job, Ordering::Release);
                for p in (0..PARTS).filter(|p| cfg.threads == 1 || p % cfg.threads == 0) {
                    compute_part(cfg, layout, train, shared, p);
                }
                if cfg.threads > 1 {
                    wait_until(|| shared.done.load(Ordering::Acquire) == job);
                }
                // The reduction: part 0, then part 1, whichever thread computed them.
                for (p, part) in shared.parts.iter().enumerate() {
                    let part = part.lock().expect("no thread panicked");
                    if p == 0 {
                        grad.copy_from_slice(&part.grad);
                    } else {
                        for (g, x) in grad.iter_mut().zip(&part.grad) {
                            *g += *x;
                        }
                    }
                    epoch_sse += part.sse;
                }
                {
                    let mut guard = shared.params.write().expect("no thread panicked");
                    let (values, wt) = &mut *guard;
                    adam.step(values, &grad);
                    wt.update(layout, values);
                }
                let done = (start + cfg.batch_size).min(n);
                progress(Progress::Batch {
                    epoch,
                    done: b + 1,
                    total: batches,
                    loss: epoch_sse / (done * values_per_target) as f64,
                });
            }
            params
                .values
                .copy_from_slice(&shared.params.read().expect("no thread panicked").0);
            let train_loss = epoch_sse / (n * values_per_target) as f64;
            let train_seconds = te.elapsed().as_secs_f64();
            if !train_loss.is_finite() {
                diverged = Some(TrainError::Diverged {
                    epoch,
                    loss: train_loss,
                });
                break 'epochs;
            }
            let pred = predict_with(&params, validation, cfg.threads, cfg.pass);
            let val_loss = mse(&validation.targets, &pred);
            let val_r2 = r2_score(&validation.targets, &pred, validation.features).overall;
            let improved = best
                .as_ref()
                .is_none_or(|(b, _, _)| val_loss < b * (1.0 - cfg.min_rel_improvement));
            if improved {
                best = Some((val_loss, epoch, params.values.clone()));
                since_best = 0;
            } else {
                since_best += 1;
            }
            let stats = EpochStats {
                epoch,
                train_loss,
                val_loss,
                val_r2,
                train_seconds,
                seconds: te.elapsed().as_secs_f64(),
                best: improved,
            };
            progress(Progress::Epoch(&stats));
            history.push(stats);
            if since_best >= cfg.patience && epoch < cfg.max_epochs {
                stopped_early = true;
                break;
            }
        }
        shared.stop.store(true, Ordering::Release);
    });
    if let Some(e) = diverged {
        return Err(e);
    }
    let (best_loss, best_epoch, best_values) = best.expect("at least one epoch ran");
    let checkpoint = (!stopped_early).then(|| Checkpoint {
        cfg: cfg.clone(),
        arch,
        values: params.values.clone(),
        adam,
        best: (best_loss, best_epoch, best_values.clone()),
        history: history.clone(),
    });
    params.values = best_values;
    Ok(Trained {
        params,
        history,
        best_epoch,
        stopped_early,
        seconds: t0.elapsed().as_secs_f64(),
        checkpoint,
    })
}

/// Mean squared error over all values.
pub fn mse(y_true: &[f32], y_pred: &[f32]) -> f64 {
    let s: f64 = y_true
        .iter()
        .zip(y_pred)
        .map(|(a, b)| {
            let e = f64::from(*a) - f64::from(*b);
            e * e
        })
        .sum();
    s / y_true.len().max(1) as f64
}

/// Forecasts of every window of `set` with the training forward pass (no dropout),
/// `len x output_len x F` row-major, normalised units; `threads` (1 or 2) share the work.
pub fn predict<T: Real>(params: &Params<T>, set: &WindowSet, threads: usize) -> Vec<f32> {
    predict_with(params, set, threads, Pass::Batched)
}

/// [`predict`] with the given pass (the same bits either way).
fn predict_with<T: Real>(
    params: &Params<T>,
    set: &WindowSet,
    threads: usize,
    pass: Pass,
) -> Vec<f32> {
    let layout = &params.layout;
    let size = set.target_size();
    let mut out = vec![0.0f32; set.len() * size];
    let per = set.len().div_ceil(PARTS).max(1);
    let mut chunks: Vec<(usize, &mut [f32])> = out.chunks_mut(per * size).enumerate().collect();
    let job = |(c, chunk): &mut (usize, &mut [f32])| {
        let first = *c * per;
        if pass == Pass::WindowAtATime {
            let mut ws = Workspace::<T>::new(layout);
            for (k, y) in chunk.chunks_exact_mut(size).enumerate() {
                forward(layout, &params.values, set.input(first + k), None, &mut ws);
                for (d, s) in y.iter_mut().zip(ws.output()) {
                    *d = s.to_f64() as f32;
                }
            }
            return;
        }
        let mut ws = BatchWorkspace::<T>::new(layout);
        let mut y = vec![T::ZERO; size];
        for (k0, dst) in chunk.chunks_mut(LANES * size).enumerate() {
            let n = dst.len() / size;
            let mut inputs: [&[f32]; LANES] = [&[]; LANES];
            for (k, input) in inputs[..n].iter_mut().enumerate() {
                *input = set.input(first + k0 * LANES + k);
            }
            batched::forward(layout, &params.values, &inputs[..n], None, &mut ws);
            for (k, out) in dst.chunks_exact_mut(size).enumerate() {
                ws.output_into(k, &mut y);
                for (d, s) in out.iter_mut().zip(&y) {
                    *d = s.to_f64() as f32;
                }
            }
        }
    };
    if threads <= 1 {
        chunks.iter_mut().for_each(job);
    } else {
        std::thread::scope(|scope| {
            let mut it = chunks.iter_mut();
            let first = it.next();
            for c in it {
                scope.spawn(move || job(c));
            }
            if let Some(c) = first {
                job(c);
            }
        });
    }
    out
}

/// Loss and gradient of the mean squared error over the given windows (no dropout), the
/// quantity one training step descends: for the gradient checks.
pub fn loss_and_gradient<T: Real>(
    params: &Params<T>,
    set: &WindowSet,
    windows: &[usize],
) -> (f64, Vec<T>) {
    let layout = &params.layout;
    let mut ws = Workspace::<T>::new(layout);
    let wt = Transposed::new(layout, &params.values);
    let mut grad = vec![T::ZERO; layout.len];
    let denom = (windows.len() * set.target_size()) as f64;
    let scale = T::from_f64(1.0 / denom);
    let mut sse = 0.0;
    for &w in windows {
        forward(layout, &params.values, set.input(w), None, &mut ws);
        sse += backward(
            layout,
            &params.values,
            set.target(w),
            scale,
            None,
            &wt,
            &mut ws,
            &mut grad,
        );
    }
    (sse / denom, grad)
}

/// The mean squared error over the given windows (no dropout).
pub fn loss<T: Real>(params: &Params<T>, set: &WindowSet, windows: &[usize]) -> f64 {
    let layout = &params.layout;
    let mut ws = Workspace::<T>::new(layout);
    let mut sse = 0.0;
    for &w in windows {
        forward(layout, &params.values, set.input(w), None, &mut ws);
        sse += sum_squared_error(&ws, set.target(w));
    }
    sse / (windows.len() * set.target_size()) as f64
}

/// R^2 of a model on a window set, with the training forward pass.
pub fn evaluate_r2<T: Real>(params: &Params<T>, set: &WindowSet, threads: usize) -> R2 {
    r2_score(&set.targets, &predict(params, set, threads), set.features)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A checkpoint of one epoch whose parts fit together (no training needed to build it).
    fn sound() -> Checkpoint<f32> {
        let arch = Architecture {
            features: 6,
            hidden: 2,
            input_len: 3,
            output_len: 1,
        };
        let cfg = TrainConfig {
            hidden: 2,
            ..TrainConfig::default()
        };
        let n = Layout::new(arch).len;
        let values = vec![0.25f32; n];
        let epoch = EpochStats {
            epoch: 1,
            train_loss: 0.5,
            val_loss: 0.4,
            val_r2: 0.6,
            train_seconds: 0.1,
            seconds: 0.2,
            best: true,
        };
        Checkpoint {
            adam: Adam::new(n, cfg.learning_rate),
            cfg,
            arch,
            best: (0.4, 1, values.clone()),
            values,
            history: vec![epoch],
        }
    }

    /// Every check of `from_bytes` refuses the part it checks, with its reason, re-encoded
    /// with a valid hash (so the hash alone would not catch it); the sound one reads back.
    #[test]
    fn a_stored_checkpoint_whose_parts_do_not_fit_is_refused_naming_the_part() {
        let back = Checkpoint::from_bytes(&sound().to_bytes()).unwrap();
        assert_eq!(back.to_bytes(), sound().to_bytes());
        type Break = fn(&mut Checkpoint<f32>);
        let cases: [(&str, Break, &str); 13] = [
            (
                "no epochs",
                |c| c.cfg.max_epochs = 0,
                "configuration is refused",
            ),
            (
                "huge features",
                |c| c.arch.features = usize::MAX,
                "out of range",
            ),
            ("other hidden", |c| c.arch.hidden = 3, "hidden units"),
            (
                "short values",
                |c| {
                    c.values.pop();
                },
                "parameters number",
            ),
            ("long moments", |c| c.adam.m.push(0.0), "first moments"),
            (
                "NaN moment",
                |c| c.adam.v[3] = f32::NAN,
                "second moments hold NaN",
            ),
            (
                "infinite best",
                |c| c.best.2[0] = f32::INFINITY,
                "best parameters hold inf",
            ),
            ("other Adam", |c| c.adam.beta1 = 0.8, "Adam settings"),
            (
                "renumbered",
                |c| c.history[0].epoch = 2,
                "history entry 1 is epoch 2",
            ),
            (
                "NaN history",
                |c| c.history[0].val_r2 = f64::NAN,
                "not finite",
            ),
            ("best epoch 0", |c| c.best.1 = 0, "best epoch 0 of 1"),
            ("best epoch 2", |c| c.best.1 = 2, "best epoch 2 of 1"),
            ("other best loss", |c| c.best.0 = 0.3, "best loss 0.3"),
        ];
        for (what, break_it, says) in cases {
            let mut c = sound();
            break_it(&mut c);
            let e = Checkpoint::from_bytes(&c.to_bytes())
                .unwrap_err()
                .to_string();
            assert!(e.contains(says), "{what}: {e}");
        }
        // A byte changed after encoding: the hash.
        let mut bytes = sound().to_bytes();
        let last = bytes.len() - 1;
        bytes[last] ^= 4;
        let e = Checkpoint::from_bytes(&bytes).unwrap_err().to_string();
        assert!(e.contains("does not match its hash"), "{e}");
    }
}
