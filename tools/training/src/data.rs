//! From folders of trial files to normalised (input, output) windows: discovery, splits by
//! trial, normalisation fitted on the training split, windowing on normal driving.

use std::path::{Path, PathBuf};

use tipguard_lstm_kernel::Normalisation;
use tipguard_trials::{AxisStats, IMU_AXES, IMU_AXIS_NAMES, Label, Trial, WindowSpec};

use crate::error::DataError;
use tipguard_trials::SplitMix64;

/// The part of the data a trial serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// Fitting the weights, the normalisation and the thresholds.
    Train,
    /// Early stopping.
    Validation,
    /// The figures reported, never seen while training.
    Test,
}

impl Role {
    /// `train`, `validation`, `test`.
    pub const fn as_str(self) -> &'static str {
        match self {
            Role::Train => "train",
            Role::Validation => "validation",
            Role::Test => "test",
        }
    }
}

/// A loaded trial and where it came from.
#[derive(Debug, Clone)]
pub struct TrialFile {
    /// The file: a CSV trial, or an MCAP recording (a black box, a ROS 2 bag).
    pub path: PathBuf,
    /// Its contents.
    pub trial: Trial,
    /// The split its folder asked for: files under a `train/` or `test/` folder of a
    /// dataset (the simulator's layout) keep that split.
    pub hint: Option<Role>,
    /// What reading an MCAP recording left out of the trial (samples of another publisher,
    /// non-finite or out of order; a crash's cut), for a person; `None` when nothing was.
    pub left_out: Option<String>,
}

/// Every trial file under the given paths, with the split its folder names.
///
/// A path may be a file (a CSV trial, or an MCAP recording: a black box, a converted trial, a
/// ROS 2 bag), or a folder: a folder with `train/` or `test/` sub-folders is a dataset whose
/// files keep those splits; any other folder is searched recursively for `*.csv` and
/// `*.mcap`. Sorted by path, so the order does not depend on the file system.
pub fn discover(paths: &[PathBuf]) -> Result<Vec<(PathBuf, Option<Role>)>, DataError> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_file() {
            out.push((p.clone(), None));
            continue;
        }
        let train = p.join("train");
        let test = p.join("test");
        if train.is_dir() || test.is_dir() {
            for (dir, role) in [(train, Role::Train), (test, Role::Test)] {
                if dir.is_dir() {
                    for f in csv_files(&dir)? {
                        out.push((f, Some(role)));
                    }
                }
            }
        } else {
            for f in csv_files(p)? {
                out.push((f, None));
            }
        }
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out.dedup_by(|a, b| a.0 == b.0);
    if out.is_empty() {
        return Err(DataError::NoTrials {
            dirs: paths.to_vec(),
        });
    }
    Ok(out)
}

fn csv_files(dir: &Path) -> Result<Vec<PathBuf>, DataError> {
    let read = |d: &Path| {
        std::fs::read_dir(d).map_err(|source| DataError::ReadDir {
            path: d.to_owned(),
            source,
        })
    };
    let mut out = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for e in read(&d)? {
            let e = e.map_err(|source| DataError::ReadDir {
                path: d.clone(),
                source,
            })?;
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "csv") || tipguard_blackbox::is_mcap(&p) {
                out.push(p);
            }
        }
    }
    Ok(out)
}

/// Loads every discovered file: a CSV trial (project format or BorealTC layout, told by the
/// header) or an MCAP recording ([`tipguard_blackbox::read_recording`]).
pub fn load(paths: &[PathBuf]) -> Result<Vec<TrialFile>, DataError> {
    discover(paths)?
        .into_iter()
        .map(|(path, hint)| {
            let read = tipguard_blackbox::read_recording(&path)?;
            let left_out = (!read.is_whole()).then(|| read.describe());
            Ok(TrialFile {
                path,
                trial: read.trial,
                hint,
                left_out,
            })
        })
        .collect()
}

/// How trials are assigned to splits when their folders do not say.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplitConfig {
    /// Share of the training trials held out for early stopping (default 0.15).
    pub validation_fraction: f64,
    /// Share of the trials held out for testing when no `test/` folder is given (0.15).
    pub test_fraction: f64,
    /// Seed of the assignment.
    pub seed: u64,
}

impl Default for SplitConfig {
    fn default() -> Self {
        SplitConfig {
            validation_fraction: 0.15,
            test_fraction: 0.15,
            seed: 1,
        }
    }
}

/// Trials split into train, validation and test: whole trials, never windows, so no sample
/// is in two splits.
#[derive(Debug, Clone)]
pub struct Splits {
    /// Training trials, sorted by path.
    pub train: Vec<TrialFile>,
    /// Validation trials, sorted by path.
    pub validation: Vec<TrialFile>,
    /// Test trials, sorted by path.
    pub test: Vec<TrialFile>,
}

impl Splits {
    /// The trials of one role.
    pub fn get(&self, role: Role) -> &[TrialFile] {
        match role {
            Role::Train => &self.train,
            Role::Validation => &self.validation,
            Role::Test => &self.test,
        }
    }
}

/// The IMU rate of `files` (Hz), the model's `imu_rate_hz`: one over the median interval
/// between samples over every trial. Trials whose own median interval is more than 1 % away
/// from it are refused: windows of mixed rates would teach the model no one time scale.
///
/// # Errors
/// [`DataError::MixedRates`] naming the first such trial; [`DataError::NoTrials`] for no
/// intervals at all (impossible for loaded trials, which have at least two samples).
pub fn imu_rate_hz(files: &[TrialFile]) -> Result<f64, DataError> {
    let median = |mut d: Vec<u64>| -> Option<f64> {
        if d.is_empty() {
            return None;
        }
        let mid = d.len() / 2;
        let (_, m, _) = d.select_nth_unstable(mid);
        Some(*m as f64)
    };
    let intervals = |t: &Trial| -> Vec<u64> {
        t.stamps_ns()
            .windows(2)
            .map(|w| w[1].saturating_sub(w[0]))
            .collect()
    };
    let all: Vec<u64> = files.iter().flat_map(|f| intervals(&f.trial)).collect();
    let Some(dt_ns) = median(all).filter(|&d| d > 0.0) else {
        return Err(DataError::NoTrials { dirs: Vec::new() });
    };
    for f in files {
        if let Some(own) = median(intervals(&f.trial))
            && ((own - dt_ns) / dt_ns).abs() > 0.01
        {
            return Err(DataError::MixedRates {
                path: f.path.clone(),
                rate_hz: 1e9 / own,
                others_hz: 1e9 / dt_ns,
            });
        }
    }
    Ok(1e9 / dt_ns)
}

/// Splits trials by trial. Files under `test/` go to test and files under `train/` to train
/// or validation. Unassigned files are shuffled with the seed; when no file was under
/// `test/`, `test_fraction` of them (at least one) become the test split. Then
/// `validation_fraction` of the training trials (at least one) become validation.
pub fn split(files: Vec<TrialFile>, cfg: &SplitConfig) -> Result<Splits, DataError> {
    let found = files.len();
    let mut rng = SplitMix64::new(cfg.seed);
    let mut test = Vec::new();
    let mut train_pool = Vec::new();
    let mut free = Vec::new();
    for f in files {
        match f.hint {
            Some(Role::Test) => test.push(f),
            Some(_) => train_pool.push(f),
            None => free.push(f),
        }
    }
    rng.shuffle(&mut free);
    if test.is_empty() {
        let n = share(free.len(), cfg.test_fraction);
        test.extend(free.drain(..n.min(free.len())));
    }
    train_pool.extend(free);
    train_pool.sort_by(|a, b| a.path.cmp(&b.path));
    rng.shuffle(&mut train_pool);
    let n_val = share(train_pool.len(), cfg.validation_fraction);
    let mut validation: Vec<TrialFile> = train_pool.drain(..n_val.min(train_pool.len())).collect();
    let mut train = train_pool;
    if train.is_empty() || validation.is_empty() || test.is_empty() {
        return Err(DataError::TooFewTrials { found, needed: 3 });
    }
    for s in [&mut train, &mut validation, &mut test] {
        s.sort_by(|a, b| a.path.cmp(&b.path));
    }
    Ok(Splits {
        train,
        validation,
        test,
    })
}

/// `round(fraction * n)`, at least 1 when `n >= 2` and fraction > 0.
fn share(n: usize, fraction: f64) -> usize {
    if fraction <= 0.0 || n == 0 {
        return 0;
    }
    let k = (fraction * n as f64).round() as usize;
    k.clamp(usize::from(n >= 2), n.saturating_sub(1).max(1))
}

/// Per-axis normalisation, computed as the supervisor's kernel computes it: `(x - mean) *
/// inv_std` in f32, with `mean` and `inv_std = 1 / std` rounded to f32.
#[derive(Debug, Clone, PartialEq)]
pub struct Normaliser {
    /// Mean and standard deviation per axis, raw units, as the model file stores them.
    pub normalisation: Normalisation,
    mean: [f32; IMU_AXES],
    inv_std: [f32; IMU_AXES],
}

impl Normaliser {
    /// Fits mean and population standard deviation on the samples labelled normal (every
    /// sample of an unlabelled trial) of the given trials: the training split only.
    pub fn fit(train: &[TrialFile]) -> Result<Normaliser, DataError> {
        let stats = AxisStats::of_normal(train.iter().map(|f| &f.trial)).ok_or_else(|| {
            DataError::NoNormalWindows {
                split: "train",
                files: train.iter().map(|f| f.path.clone()).collect(),
            }
        })?;
        for (k, &sd) in stats.std.iter().enumerate() {
            // NaN spread (impossible for finite samples) is refused like zero spread, and so is
            // a spread below the smallest std a model file may hold (the axis is constant to
            // within 1e-6 raw units: normalising it would only amplify quantisation).
            if sd.is_nan() || sd < tipguard_lstm_kernel::ranges::STD.0 {
                return Err(DataError::ZeroSpread {
                    axis: IMU_AXIS_NAMES[k],
                    value: stats.mean[k],
                });
            }
        }
        Ok(Normaliser::new(Normalisation {
            mean: stats.mean.to_vec(),
            std: stats.std.to_vec(),
        }))
    }

    /// A normaliser for given statistics (positive `std`, six axes).
    pub fn new(normalisation: Normalisation) -> Normaliser {
        let mean = std::array::from_fn(|k| normalisation.mean[k] as f32);
        let inv_std = std::array::from_fn(|k| (1.0 / normalisation.std[k]) as f32);
        Normaliser {
            normalisation,
            mean,
            inv_std,
        }
    }

    /// One raw sample in normalised units.
    pub fn apply(&self, raw: &[f32; IMU_AXES]) -> [f32; IMU_AXES] {
        std::array::from_fn(|k| (raw[k] - self.mean[k]) * self.inv_std[k])
    }
}

/// Where a window came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Origin {
    /// Index of the trial in [`WindowSet::trials`].
    pub trial: usize,
    /// Index of the window's first input sample in the trial.
    pub start: usize,
}

/// Normalised windows, stored contiguously: window `i` is `inputs[i * input_len * F ..]`
/// and `targets[i * output_len * F ..]`, row-major, oldest sample first.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowSet {
    /// Input length, output length and step.
    pub spec: WindowSpec,
    /// Features per sample (6).
    pub features: usize,
    /// Inputs, normalised.
    pub inputs: Vec<f32>,
    /// Targets (the samples after each input), normalised.
    pub targets: Vec<f32>,
    /// Where each window came from.
    pub origins: Vec<Origin>,
    /// The trial files the windows were cut from.
    pub trials: Vec<PathBuf>,
}

impl WindowSet {
    /// Cuts the trials into windows (every `spec.step` samples), keeping only windows whose
    /// every sample is labelled normal when `normal_only` (unlabelled trials count as
    /// normal), normalised with `norm`.
    ///
    /// # Errors
    /// [`DataError::TooShort`] naming a trial shorter than one window.
    pub fn build(
        trials: &[TrialFile],
        spec: WindowSpec,
        norm: &Normaliser,
        normal_only: bool,
    ) -> Result<WindowSet, DataError> {
        let mut set = WindowSet {
            spec,
            features: IMU_AXES,
            inputs: Vec::new(),
            targets: Vec::new(),
            origins: Vec::new(),
            trials: trials.iter().map(|f| f.path.clone()).collect(),
        };
        for (ti, f) in trials.iter().enumerate() {
            let t = &f.trial;
            if t.len() < spec.span() {
                return Err(DataError::TooShort {
                    path: f.path.clone(),
                    samples: t.len(),
                    needed: spec.span(),
                });
            }
            for w in t.windows(spec) {
                if normal_only && !w.is_normal() {
                    continue;
                }
                for s in w.input {
                    set.inputs.extend_from_slice(&norm.apply(s));
                }
                for s in w.output {
                    set.targets.extend_from_slice(&norm.apply(s));
                }
                set.origins.push(Origin {
                    trial: ti,
                    start: w.start,
                });
            }
        }
        Ok(set)
    }

    /// Number of windows.
    pub fn len(&self) -> usize {
        self.origins.len()
    }

    /// True when there is no window.
    pub fn is_empty(&self) -> bool {
        self.origins.is_empty()
    }

    /// Values per input window, `input_len * F`.
    pub fn input_size(&self) -> usize {
        self.spec.input_len * self.features
    }

    /// Values per target, `output_len * F`.
    pub fn target_size(&self) -> usize {
        self.spec.output_len * self.features
    }

    /// The input of window `i`.
    pub fn input(&self, i: usize) -> &[f32] {
        let n = self.input_size();
        &self.inputs[i * n..(i + 1) * n]
    }

    /// The target of window `i`.
    pub fn target(&self, i: usize) -> &[f32] {
        let n = self.target_size();
        &self.targets[i * n..(i + 1) * n]
    }
}

/// Share of a trial's samples labelled normal (1 for unlabelled trials).
pub fn normal_share(t: &Trial) -> f64 {
    t.labels().map_or(1.0, |l| {
        l.iter().filter(|&&x| x == Label::Normal).count() as f64 / l.len() as f64
    })
}
