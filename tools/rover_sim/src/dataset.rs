//! The default dataset: a paper-like set of trials, mostly normal driving with slip and
//! risk trials, split into training and held-out trials by construction.

use std::path::{Path, PathBuf};
use std::sync::mpsc;

use serde::Serialize;
use tipguard_trials::{Events, Label, WriteError};

use crate::catalogue::{NORMAL_DRIVING, scenario};
use crate::scenario::Scenario;
use crate::sim::{SimulateError, simulate};

/// Which part of a dataset a trial belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// For training and threshold calibration.
    Train,
    /// Held out: other seeds (>= [`HELD_OUT_SEED_BASE`]) and other terrains than training.
    Test,
}

impl Split {
    /// `train` or `test`, also the sub-folder name.
    pub const fn as_str(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Test => "test",
        }
    }
}

/// Held-out trials use seeds from here on; training seeds stay below it.
pub const HELD_OUT_SEED_BASE: u64 = 1000;

/// One trial of a dataset: the scenario (possibly a held-out terrain variant), its seed and
/// its split.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetEntry {
    /// The scenario to simulate.
    pub scenario: Scenario,
    /// The seed.
    pub seed: u64,
    /// Train or test.
    pub split: Split,
}

impl DatasetEntry {
    /// File stem of the trial: `<scenario>_s<seed>`.
    pub fn file_stem(&self) -> String {
        format!("{}_s{}", self.scenario.name, self.seed)
    }

    /// Path of the trial's CSV under a dataset folder: `<dir>/<split>/<stem>.csv`.
    pub fn csv_path(&self, dir: &Path) -> PathBuf {
        dir.join(self.split.as_str())
            .join(format!("{}.csv", self.file_stem()))
    }
}

/// A held-out terrain: the same scenario on other ground, bumps 25 % higher and rocks 50 %
/// denser than in training, so no test trial shares its terrain with a training trial even
/// where the seeds' random fields happened to agree.
fn held_out(mut s: Scenario) -> Scenario {
    s.terrain.bumps.1 *= 1.25;
    s.terrain.random_rocks.0 *= 1.5;
    s
}

/// The default dataset: 60 trials, 301,533 samples at 100 Hz (about 50 minutes), mostly
/// normal driving (flat at 0.1 to 0.5 m/s, slopes of 15 and 25 degrees up, down and across,
/// turns, boulders, crater rims, autonomous waypoint runs), with slip, near tip-over and
/// tip-over trials; 38 for training, 22 held out: the paper's three test trials (near tip-over
/// descent, slip, near tip-over on a rock), normal driving, a 35 degree ascent that nearly
/// tips, two tip-overs, and the first held-out seed of each of the 15 scenarios of the dynamic
/// families ([`dynamic_dataset`]). Labels over the whole set: 91.1 % normal, 2.1 % slip,
/// 5.6 % tip-over risk, 1.2 % tipped over. Seeds of the chaotic quasi-static trials were
/// chosen so that each trial shows the outcome its scenario names; `tests/dataset.rs` pins
/// the held-out ones (the dynamic families' held-out outcomes are not chosen).
pub fn default_dataset() -> Vec<DatasetEntry> {
    let train: &[(&str, &[u64])] = &[
        ("flat", &[1, 2, 3, 4, 5, 6]),
        ("flat_speed_sweep", &[1, 2]),
        ("ascent_15", &[1, 2]),
        ("ascent_25", &[1, 2]),
        ("descent_15", &[1, 2]),
        ("descent_25", &[1, 2]),
        ("cross_slope_25", &[1, 2]),
        ("turn_on_slope_20", &[1, 2]),
        ("boulder_climb", &[1, 2]),
        ("crater_rim", &[1, 2, 3]),
        ("waypoints_rough", &[1, 2, 3, 4, 5, 6]),
        ("slip_loose_slope", &[1]),
        ("ascent_35", &[1]),
        ("descent_35", &[1]),
        ("near_tip_over_descent", &[1]),
        ("near_tip_over_rock_descent", &[1]),
        ("tip_over_cross_slope", &[1]),
        ("tip_over_rock_descent", &[1]),
    ];
    let test: &[(&str, u64)] = &[
        ("waypoints_rough", 1001),
        ("near_tip_over_descent", 1001),
        ("slip_loose_slope", 1001),
        ("near_tip_over_rock_descent", 1001),
        ("ascent_35", 1001),
        ("tip_over_cross_slope", 1001),
        ("tip_over_rock_descent", 1001),
    ];
    let get = |name: &str| scenario(name).expect("dataset names are in the catalogue");
    let mut out = Vec::new();
    for (name, seeds) in train {
        for &seed in *seeds {
            out.push(DatasetEntry {
                scenario: get(name),
                seed,
                split: Split::Train,
            });
        }
    }
    for &(name, seed) in test {
        out.push(DatasetEntry {
            scenario: held_out(get(name)),
            seed,
            split: Split::Test,
        });
    }
    out.extend(
        dynamic_dataset()
            .into_iter()
            .filter(|e| e.split == Split::Test && e.seed == HELD_OUT_SEED_BASE + 1),
    );
    out
}

/// Training seeds of the dynamic families: the seeds their severities were fixed on, on
/// which each variant shows its outcome (`tests/dataset.rs` checks it). Most scenarios use
/// 1, 3 and 5; two tip-overs whose outcome is chaotic at their severity (a slide or a
/// tip-over) use the seeds on which they tip, as the default dataset chose its own.
pub fn dynamic_train_seeds(name: &str) -> [u64; 3] {
    match name {
        "tip_over_ridge_crest" | "tip_over_slip_cross_slope" => [1, 2, 3],
        _ => [1, 3, 5],
    }
}

/// The dynamic dataset: every scenario of the dynamic families (each family's twin, near miss
/// and tip-over) with the seeds of [`dynamic_train_seeds`] for training, and on the held-out
/// terrain with seeds [`HELD_OUT_SEED_BASE`] + 1 and + 2 held out; 75 trials, about 35
/// minutes. The held-out outcomes are not chosen: a held-out near miss may tip, as a real
/// one may. The default dataset holds out each scenario's first held-out seed.
pub fn dynamic_dataset() -> Vec<DatasetEntry> {
    let names = crate::dynamic::dynamic_scenario_names();
    let get = |name: &str| scenario(name).expect("dynamic names are in the catalogue");
    let mut out = Vec::new();
    for name in &names {
        for seed in dynamic_train_seeds(name) {
            out.push(DatasetEntry {
                scenario: get(name),
                seed,
                split: Split::Train,
            });
        }
    }
    for name in &names {
        for k in 1..=2 {
            out.push(DatasetEntry {
                scenario: held_out(get(name)),
                seed: HELD_OUT_SEED_BASE + k,
                split: Split::Test,
            });
        }
    }
    out
}

/// Seeds of the held-out normal-driving dataset start here: apart from the default
/// dataset's training (< 1000) and held-out (1001) seeds.
pub const NORMAL_SEED_BASE: u64 = 2000;

/// The held-out normal-driving dataset: every normal-driving scenario of the catalogue
/// (`flat_speed_sweep` too) on the held-out terrain variant, with `seeds` seeds each from
/// [`NORMAL_SEED_BASE`] + 1, all in the test split. With 5 seeds, 55 trials and about an hour
/// of driving: the default dataset holds out only 4 minutes of normal driving, too little to
/// measure a false-alarm rate of one per hour.
pub fn normal_dataset(seeds: u64) -> Vec<DatasetEntry> {
    let get = |name: &str| scenario(name).expect("dataset names are in the catalogue");
    NORMAL_DRIVING
        .iter()
        .chain(&["flat_speed_sweep"])
        .flat_map(|name| {
            (1..=seeds).map(move |k| DatasetEntry {
                scenario: held_out(get(name)),
                seed: NORMAL_SEED_BASE + k,
                split: Split::Test,
            })
        })
        .collect()
}

/// The risk scenarios of the closed-loop evaluation: every near tip-over and tip-over of the
/// catalogue and the steep slopes that come close (slip is not a tip-over risk).
pub const RISK_SCENARIOS: &[&str] = &[
    "near_tip_over_descent",
    "near_tip_over_rock_descent",
    "tip_over_cross_slope",
    "tip_over_rock_descent",
    "ascent_35",
    "descent_35",
];

/// The closed-loop dataset: each of [`RISK_SCENARIOS`] and each dynamic family's near miss
/// and tip-over on held-out terrain with `seeds` held-out seeds ([`HELD_OUT_SEED_BASE`] + 1
/// on), then [`normal_dataset`] with `seeds` (its own seeds) and the dynamic families' twins
/// on the same held-out seeds, all in the test split. Nothing here is tuned on: the policy
/// and model come from the training split of the default dataset.
pub fn closed_loop_dataset(seeds: u64) -> Vec<DatasetEntry> {
    use crate::dynamic::{DYNAMIC_FAMILIES, Variant};
    let get = |name: &str| scenario(name).expect("dataset names are in the catalogue");
    let held = |names: Vec<String>| -> Vec<DatasetEntry> {
        names
            .iter()
            .flat_map(|name| {
                (1..=seeds).map(move |k| DatasetEntry {
                    scenario: held_out(get(name)),
                    seed: HELD_OUT_SEED_BASE + k,
                    split: Split::Test,
                })
            })
            .collect()
    };
    let families = |variants: &[Variant]| -> Vec<String> {
        DYNAMIC_FAMILIES
            .iter()
            .flat_map(|f| variants.iter().map(|v| v.scenario_name(f)))
            .collect()
    };
    let mut risk: Vec<String> = RISK_SCENARIOS.iter().map(|s| s.to_string()).collect();
    risk.extend(families(&[Variant::NearMiss, Variant::TipOver]));
    let mut out = held(risk);
    out.extend(normal_dataset(seeds));
    out.extend(held(families(&[Variant::Twin])));
    out
}

/// The closed-loop dataset's training twin, for choosing a policy by outcome without looking
/// at [`closed_loop_dataset`]: the training trials of [`default_dataset`] and
/// [`dynamic_dataset`] (their terrain and seeds) that are risk runs (a scenario of
/// [`RISK_SCENARIOS`], a dynamic near miss or tip-over) or normal driving, all in the train
/// split. Slip trials are left out, as in the held-out set.
pub fn closed_loop_train_dataset() -> Vec<DatasetEntry> {
    let risk = |name: &str| {
        RISK_SCENARIOS.contains(&name)
            || (crate::dynamic::dynamic_scenario_names()
                .iter()
                .any(|n| n == name)
                && !crate::dynamic::is_dynamic_twin(name))
    };
    default_dataset()
        .into_iter()
        .chain(dynamic_dataset())
        .filter(|e| e.split == Split::Train)
        .filter(|e| risk(&e.scenario.name) || e.scenario.is_normal_driving())
        .collect()
}

/// The datasets by name: `default` ([`default_dataset`]), `normal` ([`normal_dataset`]
/// with 5 seeds) and `dynamic` ([`dynamic_dataset`]).
pub fn dataset(name: &str) -> Option<Vec<DatasetEntry>> {
    match name {
        "default" => Some(default_dataset()),
        "normal" => Some(normal_dataset(5)),
        "dynamic" => Some(dynamic_dataset()),
        _ => None,
    }
}

/// The names [`dataset`] knows.
pub const DATASETS: &[&str] = &["default", "normal", "dynamic"];

/// Why writing a dataset failed.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// A folder could not be created.
    #[error("cannot create folder {}: {source}", path.display())]
    CreateDir {
        /// The folder.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// A trial could not be simulated.
    #[error("simulating {stem}: {source}")]
    Simulate {
        /// The trial's file stem.
        stem: String,
        /// Why.
        source: SimulateError,
    },
    /// A trial could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The manifest could not be written.
    #[error("cannot write manifest {}: {source}", path.display())]
    Manifest {
        /// The manifest file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
}

/// One line of the dataset manifest (`manifest.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ManifestEntry {
    /// CSV path relative to the dataset folder (`train/flat_s1.csv`).
    pub file: String,
    /// Train or test.
    pub split: Split,
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Number of samples.
    pub samples: usize,
    /// Samples per label, in [`Label::ALL`] order.
    pub label_counts: [usize; 4],
    /// Risk onsets, in s from the trial start.
    pub risk_onsets_s: Vec<f64>,
    /// Point of no return, in s, if any.
    pub point_of_no_return_s: Option<f64>,
    /// Tipped, in s, if any.
    pub tipped_s: Option<f64>,
    /// Slip intervals, (start, last) in s.
    pub slip_intervals_s: Vec<(f64, f64)>,
}

/// Progress of [`write_dataset`], reported after each trial.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    /// Trials done so far.
    pub done: usize,
    /// Trials in total.
    pub total: usize,
    /// Samples written so far.
    pub samples: usize,
    /// The trial just finished (its file stem).
    pub last: String,
}

/// Simulates every entry and writes `<dir>/<split>/<stem>.csv` (+ `.json` sidecar) and
/// `<dir>/manifest.json`, on `threads` worker threads (at least 1), calling `progress` on
/// the calling thread after each trial. The files do not depend on `threads`: each trial
/// is a pure function of its entry.
pub fn write_dataset(
    entries: &[DatasetEntry],
    dir: &Path,
    threads: usize,
    mut progress: impl FnMut(&Progress),
) -> Result<Vec<ManifestEntry>, DatasetError> {
    for split in [Split::Train, Split::Test] {
        let path = dir.join(split.as_str());
        std::fs::create_dir_all(&path)
            .map_err(|source| DatasetError::CreateDir { path, source })?;
    }
    let threads = threads.max(1);
    let (tx, rx) = mpsc::channel::<(usize, Result<ManifestEntry, DatasetError>)>();
    let mut manifest: Vec<Option<ManifestEntry>> = vec![None; entries.len()];
    std::thread::scope(|scope| -> Result<(), DatasetError> {
        for worker in 0..threads {
            let tx = tx.clone();
            scope.spawn(move || {
                for (i, e) in entries.iter().enumerate().skip(worker).step_by(threads) {
                    let result = run_entry(e, dir);
                    let failed = result.is_err();
                    if tx.send((i, result)).is_err() || failed {
                        return;
                    }
                }
            });
        }
        drop(tx);
        let mut state = Progress {
            done: 0,
            total: entries.len(),
            samples: 0,
            last: String::new(),
        };
        for (i, result) in rx {
            let m = result?;
            state.done += 1;
            state.samples += m.samples;
            state.last = entries[i].file_stem();
            manifest[i] = Some(m);
            progress(&state);
        }
        Ok(())
    })?;
    let manifest: Vec<ManifestEntry> = manifest.into_iter().flatten().collect();
    let path = dir.join("manifest.json");
    let json = serde_json::to_string_pretty(&manifest).expect("manifest serialises");
    std::fs::write(&path, json + "\n").map_err(|source| DatasetError::Manifest { path, source })?;
    Ok(manifest)
}

fn run_entry(e: &DatasetEntry, dir: &Path) -> Result<ManifestEntry, DatasetError> {
    let trial = simulate(&e.scenario, e.seed).map_err(|source| DatasetError::Simulate {
        stem: e.file_stem(),
        source,
    })?;
    trial.write(e.csv_path(dir))?;
    let events = Events::from_trial(&trial).expect("simulated trials are labelled");
    let labels = trial.labels().expect("simulated trials are labelled");
    let mut label_counts = [0; 4];
    for l in labels {
        label_counts[Label::ALL.iter().position(|a| a == l).expect("known label")] += 1;
    }
    let s = |ns: u64| ns as f64 * 1e-9;
    Ok(ManifestEntry {
        file: format!("{}/{}.csv", e.split.as_str(), e.file_stem()),
        split: e.split,
        scenario: e.scenario.name.clone(),
        seed: e.seed,
        samples: trial.len(),
        label_counts,
        risk_onsets_s: events.risk_onsets.iter().map(|o| s(o.stamp_ns)).collect(),
        point_of_no_return_s: events.point_of_no_return.map(|o| s(o.stamp_ns)),
        tipped_s: events.tipped.map(|o| s(o.stamp_ns)),
        slip_intervals_s: events
            .slip_intervals
            .iter()
            .map(|i| (s(i.start_ns), s(i.last_ns)))
            .collect(),
    })
}

/// Why [`write_trial_files`] failed.
#[derive(Debug, thiserror::Error)]
pub enum TrialFilesError {
    /// The folder could not be created.
    #[error("cannot create folder {}: {source}", path.display())]
    CreateDir {
        /// The folder.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// The CSV or its sidecar could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The picture could not be drawn.
    #[error(transparent)]
    Plot(#[from] tipguard_plot::PlotError),
}

/// Writes a trial as `<dir>/<name>.csv`, `<dir>/<name>.json` and, if `picture`,
/// `<dir>/<name>.png` (1600 x 1500), creating `dir`; returns the CSV path. What
/// `tipguard simulate --scenario NAME --seed N --out DIR` does after [`simulate`].
pub fn write_trial_files(
    trial: &tipguard_trials::Trial,
    dir: &Path,
    picture: bool,
) -> Result<PathBuf, TrialFilesError> {
    std::fs::create_dir_all(dir).map_err(|source| TrialFilesError::CreateDir {
        path: dir.to_owned(),
        source,
    })?;
    let csv = dir.join(format!("{}.csv", trial.meta().name));
    trial.write(&csv)?;
    if picture {
        crate::plot::plot_trial(trial, csv.with_extension("png"), 1600, 1500)?;
    }
    Ok(csv)
}
