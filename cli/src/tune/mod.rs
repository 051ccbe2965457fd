//! `tipguard tune --data DIR... --out DIR`: BOHB (or plain Hyperband, or random search)
//! over a search space, the study in `DIR/study.sqlite`, the chosen model in
//! `DIR/model.json` (thresholds calibrated) and the report in `DIR/report/`.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Duration;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use tipguard_training::calibrate::ThresholdRule;
use tipguard_training::data::SplitConfig;
use tipguard_training::tune::db::{Status, TrialRow};
use tipguard_training::tune::kde::Settings;
use tipguard_training::tune::{Event, Method, Study, TuneError, plan, run as run_study, select};

mod report;

/// The search space shipped with the project (`models/tune_space.toml`): the paper's Table 1
/// as far as the single-layer kernel runs it.
pub const SHIPPED_SPACE: &str = include_str!("../../../models/tune_space.toml");

/// How configurations are proposed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum MethodArg {
    /// Hyperband's brackets with BOHB's density model.
    Bohb,
    /// Hyperband's brackets with uniform proposals.
    Hyperband,
    /// Uniform proposals at the full budget, on Hyperband's budget.
    Random,
}

/// Arguments of `tipguard tune`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Trial CSV files or folders, as `tipguard train` takes them. The search sees the
    /// training and validation splits only.
    #[arg(long, required = true, num_args = 1..)]
    data: Vec<PathBuf>,
    /// Folder of the study: `study.sqlite`, `model.json` and `report/`.
    #[arg(long)]
    out: PathBuf,
    /// The search space (TOML); default the shipped `models/tune_space.toml`.
    #[arg(long)]
    space: Option<PathBuf>,
    /// How configurations are proposed.
    #[arg(long, value_enum, default_value_t = MethodArg::Bohb)]
    method: MethodArg,
    /// Hyperband iterations (brackets). With the shipped space, 3 iterations are 10
    /// configurations; 65 are 217, about the paper's 216.
    #[arg(long, default_value_t = 3, value_parser = crate::flags::count)]
    iterations: usize,
    /// Seed of every training run and of the trial split.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Seed of the proposals (default: `--seed`); repetitions of a search on the same data
    /// and training differ only in it.
    #[arg(long)]
    search_seed: Option<u64>,
    /// Trials trained at once (each on one core; a trial alone uses two).
    #[arg(long, default_value_t = 2, value_parser = crate::flags::threads)]
    jobs: usize,
    /// Epochs without a better validation loss before a run stops.
    #[arg(long, default_value_t = 10, value_parser = crate::flags::patience)]
    patience: usize,
    /// Full-budget runs compared by validation detection to choose the model.
    #[arg(long, default_value_t = 3, value_parser = crate::flags::count)]
    top: usize,
    /// Go on with the study in `--out` (asked the same; more iterations may be given).
    #[arg(long)]
    resume: bool,
    /// Other studies' folders, drawn beside this one in the best-so-far figure.
    #[arg(long, num_args = 1..)]
    compare: Vec<PathBuf>,
    /// Threshold quantile of the training error distributions, per axis.
    #[arg(long, default_value_t = 0.99, value_parser = crate::flags::probability)]
    quantile: f64,
    /// Samples between the forecasts scored for calibration and detection.
    #[arg(long, default_value_t = 1, value_parser = crate::flags::count)]
    calibration_step: usize,
    /// Share of training trials held out for validation (the search's objective).
    #[arg(long, default_value_t = 0.15, value_parser = crate::flags::probability)]
    validation_fraction: f64,
    /// Share of trials held out for testing when no `test/` folder is given.
    #[arg(long, default_value_t = 0.15, value_parser = crate::flags::probability)]
    test_fraction: f64,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// Why `tipguard tune` failed.
#[derive(Debug, thiserror::Error)]
pub enum TuneCommandError {
    /// The search, its store or the selection.
    #[error(transparent)]
    Tune(#[from] TuneError),
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// A figure could not be drawn.
    #[error(transparent)]
    Report(#[from] tipguard_plot::PlotError),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> TuneCommandError + '_ {
    move |source| TuneCommandError::Io {
        path: path.to_owned(),
        source,
    }
}

fn study(a: &Args) -> Result<Study, TuneCommandError> {
    let space_toml = match &a.space {
        Some(p) => std::fs::read_to_string(p).map_err(io(p))?,
        None => SHIPPED_SPACE.to_string(),
    };
    Ok(Study {
        data: a.data.clone(),
        space_toml,
        method: match a.method {
            MethodArg::Bohb => Method::Bohb,
            MethodArg::Hyperband => Method::Hyperband,
            MethodArg::Random => Method::Random,
        },
        seed: a.seed,
        search_seed: a.search_seed.unwrap_or(a.seed),
        iterations: a.iterations,
        patience: a.patience,
        split: SplitConfig {
            validation_fraction: a.validation_fraction,
            test_fraction: a.test_fraction,
            seed: a.seed,
        },
        settings: Settings::default(),
    })
}

/// The study's database in its folder.
pub fn db_path(dir: &Path) -> PathBuf {
    dir.join("study.sqlite")
}

/// Runs `tipguard tune`.
pub fn run(args: Args) -> Result<(), TuneCommandError> {
    let study = study(&args)?;
    let space = tipguard_training::tune::space::Space::from_toml(&study.space_toml)
        .map_err(TuneError::from)?;
    std::fs::create_dir_all(&args.out).map_err(io(&args.out))?;
    let db = db_path(&args.out);
    let (trials, configs) = plan(&study, &space);
    let bar = ProgressBar::with_draw_target(
        Some(trials as u64),
        if args.quiet || !std::io::stderr().is_terminal() {
            ProgressDrawTarget::hidden()
        } else {
            ProgressDrawTarget::stderr()
        },
    );
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} trials  {msg}")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar.enable_steady_tick(Duration::from_millis(500));
    let full = space.budget.full_epochs();
    let mut best: Option<(f64, String)> = None;
    let verbose = !args.quiet;
    let say = |bar: &ProgressBar, line: String| {
        if !verbose {
        } else if bar.is_hidden() {
            eprintln!("{line}");
        } else {
            bar.println(line);
        }
    };
    println!(
        "{} study: {} iterations, {configs} configurations, {trials} training runs, {} at a time; {}",
        study.method.as_str(),
        study.iterations,
        args.jobs,
        db.display()
    );
    let rows = run_study(&study, &db, args.resume, args.jobs, |e| match e {
        Event::Planned { stored, .. } => {
            if stored > 0 {
                say(
                    &bar,
                    format!("resuming: {stored} finished trials in the store"),
                );
            }
        }
        Event::Started(_) => {}
        Event::Restored { slot, from } => say(
            &bar,
            match from {
                Ok(epochs) => format!(
                    "iteration {} stage {} config {:3}  goes on from its saved run after {epochs} epochs",
                    slot.iteration, slot.stage, slot.config_id
                ),
                Err(why) => format!(
                    "iteration {} stage {} config {:3}  trains from the start: {why}",
                    slot.iteration, slot.stage, slot.config_id
                ),
            },
        ),
        Event::Finished { row, replayed } => {
            bar.inc(1);
            if row.status == Status::Done && row.epochs >= full {
                let l = row.loss();
                if best.as_ref().is_none_or(|(b, _)| l < *b) {
                    best = Some((l, row.config.describe()));
                }
            }
            if let Some((l, c)) = &best {
                bar.set_message(format!("best val loss {l:.5} ({c})"));
            }
            say(&bar, trial_line(row, replayed));
        }
    })?;
    bar.finish_and_clear();
    let rule = ThresholdRule::Quantile(args.quantile);
    let finalists = select(&study, &db, args.top, rule, args.calibration_step)?;
    let winner = &finalists[0];
    let model_path = args.out.join("model.json");
    std::fs::write(&model_path, winner.model.to_json_string() + "\n").map_err(io(&model_path))?;
    let dir = args.out.join("report");
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let mut others = Vec::new();
    for other in &args.compare {
        let path = db_path(other);
        if !path.is_file() {
            return Err(TuneCommandError::Io {
                path,
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no study here"),
            });
        }
        let db = tipguard_training::tune::db::Db::open_existing(&path).map_err(TuneError::from)?;
        let method = db
            .meta("method")
            .map_err(TuneError::from)?
            .unwrap_or_default();
        others.push((
            format!("{method} ({})", other.display()),
            db.trials().map_err(TuneError::from)?,
        ));
    }
    let text = report::markdown(&study, &space, &rows, &finalists, args.quantile);
    let md = dir.join("report.md");
    std::fs::write(&md, &text).map_err(io(&md))?;
    let csv = dir.join("trials.csv");
    std::fs::write(&csv, report::csv(&rows)).map_err(io(&csv))?;
    report::draw(&dir, &study, &space, &rows, &others)?;
    println!(
        "chosen: {} (val loss {:.5}, val R^2 {:.4}{})",
        winner.row.config.describe(),
        winner.row.loss(),
        winner.row.val_r2.unwrap_or(f64::NAN),
        match winner.detection {
            Some(d) => format!(
                ", detection: {:.3} of risk forecasts flagged, {:.3} of validation normal ones",
                d.risk_flagged, d.normal_flagged
            ),
            None => ", no risk window in the searched trials: chosen by loss".into(),
        }
    );
    println!("wrote {} and {}", model_path.display(), dir.display());
    Ok(())
}

fn trial_line(r: &TrialRow, replayed: bool) -> String {
    let result = match r.status {
        Status::Done => format!(
            "val loss {:.5} R^2 {:.4} ({} epochs, best {}, {:.1} s)",
            r.loss(),
            r.val_r2.unwrap_or(f64::NAN),
            r.epochs_run.unwrap_or(0),
            r.best_epoch.unwrap_or(0),
            r.train_seconds.unwrap_or(0.0)
        ),
        _ => format!("failed: {}", r.error.as_deref().unwrap_or("?")),
    };
    format!(
        "{}iteration {} stage {} config {:3} {:3} epochs  {}  {}",
        if replayed { "(stored) " } else { "" },
        r.slot.iteration,
        r.slot.stage,
        r.slot.config_id,
        r.epochs,
        r.config.describe(),
        result
    )
}
