//! `tipguard train --data DIR... --out model.json`: fits the forecaster, calibrates its
//! thresholds, writes the model file and a report (PNG figures and `summary.json`).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use tipguard_training::calibrate::ThresholdRule;
use tipguard_training::data::SplitConfig;
use tipguard_training::pipeline::{Job, JobError, Outcome, prepare, run as run_job};
use tipguard_training::{Params, Pass, Progress, TrainConfig};
use tipguard_trials::WindowSpec;

pub(crate) mod report;

/// Arguments of `tipguard train`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Trial files or folders: CSV trials (the project's, BorealTC's) and MCAP recordings (a
    /// supervisor's black box, a converted trial, a ROS 2 bag with one `sensor_msgs/msg/Imu`
    /// topic). A folder with `train/` and `test/` sub-folders (the simulator's dataset layout)
    /// keeps that split; other folders are searched for both and split by trial with the seed.
    #[arg(long, required = true, num_args = 1..)]
    data: Vec<PathBuf>,
    /// The model file to write (JSON, thresholds included).
    #[arg(long)]
    out: PathBuf,
    /// Folder for the report (figures, summary.json); default `<out without .json>_report`.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Do not write the report.
    #[arg(long)]
    no_report: bool,
    /// Input window, samples (paper: 25).
    #[arg(long, default_value_t = 25, value_parser = crate::flags::input_len)]
    input_len: usize,
    /// Forecast horizon, samples (paper: 5).
    #[arg(long, default_value_t = 5, value_parser = crate::flags::output_len)]
    output_len: usize,
    /// Samples between training windows (paper: 10; 1 = every sample).
    #[arg(long, default_value_t = 10, value_parser = crate::flags::count)]
    step: usize,
    /// LSTM hidden units (paper: 19).
    #[arg(long, default_value_t = 19, value_parser = crate::flags::hidden)]
    hidden: usize,
    /// Most epochs (early stopping usually ends sooner).
    #[arg(long, default_value_t = 100, value_parser = crate::flags::count)]
    epochs: usize,
    /// Windows per mini-batch (paper: 16).
    #[arg(long, default_value_t = 16, value_parser = crate::flags::count)]
    batch_size: usize,
    /// Adam's learning rate.
    #[arg(long, default_value_t = 1e-3, value_parser = crate::flags::learning_rate)]
    lr: f64,
    /// Dropout probability on the repeated vector and decoder outputs (paper tried 0.2).
    #[arg(long, default_value_t = 0.0, value_parser = crate::flags::probability)]
    dropout: f64,
    /// Epochs without a better validation loss before stopping.
    #[arg(long, default_value_t = 5, value_parser = crate::flags::patience)]
    patience: usize,
    /// Seed of weights, shuffles, dropout and the trial split.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Threads, 1 or 2 (the model does not depend on it).
    #[arg(long, default_value_t = 2, value_parser = crate::flags::threads)]
    threads: usize,
    /// How windows go through the network: `batched` (8 at a time) or `window` (one at a
    /// time, the reference). The model is the same bit for bit; for timing the two.
    #[arg(long, value_enum, default_value_t = PassArg::Batched)]
    pass: PassArg,
    /// Share of training trials held out for early stopping.
    #[arg(long, default_value_t = 0.15, value_parser = crate::flags::probability)]
    validation_fraction: f64,
    /// Share of trials held out for testing when no `test/` folder is given.
    #[arg(long, default_value_t = 0.15, value_parser = crate::flags::probability)]
    test_fraction: f64,
    /// Threshold quantile of the training error distributions, per axis.
    #[arg(long, default_value_t = 0.99, value_parser = crate::flags::probability)]
    quantile: f64,
    /// Use the paper's fixed thresholds instead of quantiles.
    #[arg(long)]
    paper_thresholds: bool,
    /// Samples between the forecasts scored for calibration (1 = every sample, as online).
    #[arg(long, default_value_t = 1, value_parser = crate::flags::count)]
    calibration_step: usize,
    /// Test trial for the forecast-against-actual figure (substring of its file name;
    /// default the first test trial).
    #[arg(long)]
    plot_trial: Option<String>,
    /// Only write the train/validation/test windows (and the initial weights beside them,
    /// `<FILE>.init.json`) for benches/peers/train_peer.py, and exit.
    #[arg(long, value_name = "FILE")]
    export_windows: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// `--pass`: the training passes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PassArg {
    /// Up to 8 windows at a time, matrix-matrix products.
    Batched,
    /// One window at a time, the reference.
    Window,
}

/// Why `tipguard train` failed.
#[derive(Debug, thiserror::Error)]
pub enum TrainCommandError {
    /// Preparing data, training or calibrating failed.
    #[error(transparent)]
    Job(#[from] JobError),
    /// A file could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// A figure could not be drawn.
    #[error(transparent)]
    Report(#[from] tipguard_plot::PlotError),
}

fn write(path: &Path, text: &str) -> Result<(), TrainCommandError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| TrainCommandError::Write {
            path: dir.to_owned(),
            source,
        })?;
    }
    std::fs::write(path, text).map_err(|source| TrainCommandError::Write {
        path: path.to_owned(),
        source,
    })
}

fn job(a: &Args) -> Job {
    Job {
        data: a.data.clone(),
        window: WindowSpec {
            input_len: a.input_len,
            output_len: a.output_len,
            step: a.step,
        },
        train: TrainConfig {
            hidden: a.hidden,
            max_epochs: a.epochs,
            batch_size: a.batch_size,
            learning_rate: a.lr,
            dropout: a.dropout,
            patience: a.patience,
            seed: a.seed,
            threads: a.threads,
            pass: match a.pass {
                PassArg::Batched => Pass::Batched,
                PassArg::Window => Pass::WindowAtATime,
            },
            ..TrainConfig::default()
        },
        split: SplitConfig {
            validation_fraction: a.validation_fraction,
            test_fraction: a.test_fraction,
            seed: a.seed,
        },
        thresholds: if a.paper_thresholds {
            ThresholdRule::Paper
        } else {
            ThresholdRule::Quantile(a.quantile)
        },
        calibration_step: a.calibration_step,
    }
}

/// Runs `tipguard train`.
pub fn run(args: Args) -> Result<(), TrainCommandError> {
    let job = job(&args);
    if let Some(path) = &args.export_windows {
        return export(&job, path);
    }
    let bar = ProgressBar::with_draw_target(
        None,
        if args.quiet || !std::io::stderr().is_terminal() {
            ProgressDrawTarget::hidden()
        } else {
            ProgressDrawTarget::stderr()
        },
    );
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {msg}")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar.set_message("loading trials");
    let max_epochs = job.train.max_epochs;
    let verbose = !args.quiet;
    let mut last = String::new();
    let outcome = run_job(&job, |p| match p {
        Progress::Batch {
            epoch,
            done,
            total,
            loss,
        } => {
            if bar.length().is_none() {
                bar.set_length((max_epochs * total) as u64);
            }
            bar.set_position(((epoch - 1) * total + done) as u64);
            if done % 64 == 0 || done == total {
                bar.set_message(format!("epoch {epoch}/{max_epochs} loss {loss:.4}{last}"));
            }
        }
        Progress::Epoch(s) => {
            last = format!("  | val loss {:.4} R^2 {:.4}", s.val_loss, s.val_r2);
            let line = format!(
                "epoch {:3}  train loss {:.5}  val loss {:.5}  val R^2 {:.4}  {:.2} s{}",
                s.epoch,
                s.train_loss,
                s.val_loss,
                s.val_r2,
                s.seconds,
                if s.best { "  *" } else { "" }
            );
            if verbose {
                if bar.is_hidden() {
                    // Not a terminal (a log, a pipe): indicatif drops println on a hidden
                    // bar, so the epoch lines go to stderr directly.
                    eprintln!("{line}");
                } else {
                    bar.println(line);
                }
            }
        }
    })?;
    bar.finish_and_clear();
    write(&args.out, &(outcome.model.to_json_string() + "\n"))?;
    print_summary(&args, &outcome);
    if !args.no_report {
        let dir = args.report.clone().unwrap_or_else(|| {
            let stem = args.out.with_extension("");
            PathBuf::from(format!("{}_report", stem.display()))
        });
        std::fs::create_dir_all(&dir).map_err(|source| TrainCommandError::Write {
            path: dir.clone(),
            source,
        })?;
        write(
            &dir.join("summary.json"),
            &report::summary_json(&args_line(), &outcome),
        )?;
        report::draw(&dir, &outcome, args.plot_trial.as_deref())?;
        println!("report: {}", dir.display());
    }
    Ok(())
}

fn args_line() -> String {
    std::env::args().collect::<Vec<_>>().join(" ")
}

fn print_summary(args: &Args, o: &Outcome) {
    let t = &o.trained;
    let [ws, wv, wt] = &o.windows;
    println!(
        "trials: {} train, {} validation, {} test; normal windows: {} / {} / {}",
        o.splits.train.len(),
        o.splits.validation.len(),
        o.splits.test.len(),
        ws.len(),
        wv.len(),
        wt.len()
    );
    let files = o.splits.train.iter().chain(&o.splits.validation);
    for f in files.chain(&o.splits.test) {
        if let Some(note) = &f.left_out {
            println!("note: {}: {note}", f.path.display());
        }
    }
    let per_epoch: f64 =
        t.history.iter().map(|e| e.train_seconds).sum::<f64>() / t.history.len() as f64;
    println!(
        "trained {} epochs (best {}{}) in {:.1} s, {:.3} s per epoch (training pass)",
        t.history.len(),
        t.best_epoch,
        if t.stopped_early {
            ", stopped early"
        } else {
            ""
        },
        t.seconds,
        per_epoch
    );
    let axes = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.4}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    println!(
        "test R^2 {:.4} (per axis {}; wide {:.4}) on {} normal windows; all windows {:.4}",
        o.test.r2.overall,
        axes(&o.test.r2.per_axis),
        o.test.r2_wide,
        o.test.windows,
        o.test_all.r2.overall
    );
    if let Some(th) = &o.model.thresholds {
        println!("thresholds mse {}  mae {}", axes(&th.mse), axes(&th.mae));
    }
    println!("wrote {}", args.out.display());
}

fn export(job: &Job, path: &Path) -> Result<(), TrainCommandError> {
    let (_, norm, [train, val, test]) = prepare(job)?;
    let err = |source| TrainCommandError::Write {
        path: path.to_owned(),
        source,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(err)?;
    }
    tipguard_training::export::write_windows(path, &train, &val, &test).map_err(err)?;
    let arch = tipguard_lstm_kernel::Architecture {
        features: train.features,
        hidden: job.train.hidden,
        input_len: job.window.input_len,
        output_len: job.window.output_len,
    };
    let init = Params::<f32>::init(arch, job.train.seed).to_model(norm.normalisation);
    let init_path = PathBuf::from(format!("{}.init.json", path.display()));
    write(&init_path, &(init.to_json_string() + "\n"))?;
    println!(
        "wrote {} ({} / {} / {} windows) and {}",
        path.display(),
        train.len(),
        val.len(),
        test.len(),
        init_path.display()
    );
    Ok(())
}
