//! `tipguard simulate`: one scenario of the catalogue to a trial (CSV, JSON sidecar, PNG), or
//! a whole dataset (`default`: train and held-out trials; `normal`: held-out normal driving;
//! `dynamic`: the dynamic tip-over families;
//! with `manifest.json`) with a progress bar.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use tipguard_rover_sim::{
    DATASETS, DatasetError, SCENARIOS, SimulateError, TrialFilesError, dataset, scenario, simulate,
    write_dataset, write_trial_files,
};

/// Arguments of `tipguard simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A scenario of the catalogue (`--list` prints them).
    #[arg(long, conflicts_with = "dataset", required_unless_present_any = ["dataset", "list"])]
    scenario: Option<String>,
    /// The scenario's seed (the same seed gives the same bytes).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A whole dataset instead of one scenario: `default` is the paper-like one (about 45
    /// trials, 270,000 samples, training and held-out splits); `normal` is an hour of held-out
    /// normal driving (55 trials on seeds and terrain apart from `default`'s), for false-alarm
    /// rates; `dynamic` is the dynamic tip-over families (each family's twin, near miss and
    /// tip-over; 75 trials, training and held-out splits).
    #[arg(long)]
    dataset: Option<String>,
    /// Output folder (created if missing).
    #[arg(long, required_unless_present = "list")]
    out: Option<PathBuf>,
    /// Worker threads for a dataset.
    #[arg(long, default_value_t = 2, value_parser = crate::flags::threads)]
    threads: usize,
    /// Do not draw the PNG of a single trial.
    #[arg(long)]
    no_picture: bool,
    /// Print the scenario catalogue and exit.
    #[arg(long)]
    list: bool,
}

/// Why `tipguard simulate` failed.
#[derive(Debug, thiserror::Error)]
pub enum SimulateCommandError {
    /// The scenario is not in the catalogue.
    #[error("unknown scenario {name:?}; the catalogue has: {}", SCENARIOS.join(", "))]
    UnknownScenario {
        /// What was asked for.
        name: String,
    },
    /// No dataset of that name.
    #[error("unknown dataset {name:?}; the datasets are {}", DATASETS.join(", "))]
    UnknownDataset {
        /// What was asked for.
        name: String,
    },
    /// The simulation failed.
    #[error(transparent)]
    Simulate(#[from] SimulateError),
    /// Writing the trial failed.
    #[error(transparent)]
    Files(#[from] TrialFilesError),
    /// Writing the dataset failed.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
}

/// Runs `tipguard simulate`.
pub fn run(args: Args) -> Result<(), SimulateCommandError> {
    if args.list {
        for name in SCENARIOS {
            println!("{name}");
        }
        return Ok(());
    }
    // clap makes `out` required unless `--list`.
    let out = args.out.unwrap_or_default();
    if let Some(name) = args.dataset {
        let Some(entries) = dataset(&name) else {
            return Err(SimulateCommandError::UnknownDataset { name });
        };
        let bar = ProgressBar::new(entries.len() as u64);
        if !std::io::stderr().is_terminal() {
            bar.set_draw_target(ProgressDrawTarget::hidden());
        }
        bar.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} trials {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        let start = Instant::now();
        let manifest = write_dataset(&entries, &out, args.threads, |p| {
            bar.set_position(p.done as u64);
            bar.set_message(format!("{} samples, {}", p.samples, p.last));
        })?;
        bar.finish_and_clear();
        let samples: usize = manifest.iter().map(|m| m.samples).sum();
        println!(
            "wrote {} trials, {samples} samples, to {} in {:.1} s ({} threads)",
            manifest.len(),
            out.display(),
            start.elapsed().as_secs_f64(),
            args.threads
        );
        return Ok(());
    }
    let name = args.scenario.unwrap_or_default();
    let s = scenario(&name)
        .ok_or_else(|| SimulateCommandError::UnknownScenario { name: name.clone() })?;
    let start = Instant::now();
    let trial = simulate(&s, args.seed)?;
    let csv = write_trial_files(&trial, &out, !args.no_picture)?;
    println!(
        "wrote {} ({} samples, {:.1} s of driving) in {:.1} s",
        csv.display(),
        trial.len(),
        trial.duration_ns() as f64 / 1e9,
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
