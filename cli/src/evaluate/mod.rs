//! `tipguard evaluate --model M --data DIR... --out DIR`: every detector over every trial,
//! through the supervisor's own tick; a table on stdout, `summary.json` and `report.html` in
//! the output folder (`--json` prints the summary to stdout instead of the table);
//! `--stop-curve` adds the tilt-based rules swept over their stop margin (`stop_curve.json`,
//! `stop_curve.png`, a table).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use tipguard_evaluate::{
    ALARM_LEVELS, CurveError, CurvePoint, Evaluation, EvaluationError, RunError, ScoringConfig,
    evaluate, run_trial, stop_curve,
};
use tipguard_lstm_kernel::{LoadModelError, ModelFile};
use tipguard_plot::PlotError;
use tipguard_policies::PolicyConfig;
use tipguard_supervisor::runner::{InitError, load_policy, load_policy_for};
use tipguard_trials::{Events, Label, Trial, borealtc_files, csv_files};
use tipguard_wire::AXES;

pub mod closed_loop;
pub mod figures;

/// Trials drawn per report (those with risk or slip first): each is two 1400 px PNGs.
const MAX_TRIAL_FIGURES: usize = 12;

/// The stop margins (deg short of the smallest static tip angle) `--stop-curve` sweeps.
const CURVE_MARGINS_DEG: [f64; 9] = [4.0, 6.0, 8.0, 9.0, 10.0, 11.0, 12.0, 14.0, 16.0];

/// Arguments of `tipguard evaluate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The model file.
    #[arg(long)]
    model: PathBuf,
    /// The policy (TOML); the defaults without it. The model's calibrated thresholds, when it
    /// carries them, replace the policy's.
    #[arg(long)]
    policy: Option<PathBuf>,
    /// Trial files or folders: CSV trials and MCAP recordings (black boxes, ROS 2 bags with one
    /// `sensor_msgs/msg/Imu` topic), a folder of them (a dataset split such as
    /// `dataset/test`, a black-box folder), or a BorealTC root (terrain sub-folders of IMU
    /// files).
    #[arg(long, required_unless_present = "closed_loop", num_args = 1..)]
    data: Vec<PathBuf>,
    /// Output folder for `summary.json` and `report.html`.
    #[arg(long)]
    out: PathBuf,
    /// Print the summary as JSON on stdout (for scripts) instead of the table.
    #[arg(long)]
    json: bool,
    /// Skip the PNG figures (the table, summary.json and report.html are still written).
    #[arg(long)]
    no_figures: bool,
    /// Worker threads (trials in parallel).
    #[arg(long, default_value_t = 2, value_parser = crate::flags::threads)]
    threads: usize,
    /// Seconds before a risk onset an alarm still counts as detecting it.
    #[arg(long, default_value_t = ScoringConfig::default().pre_onset_s, value_parser = crate::flags::seconds)]
    pre_onset_s: f64,
    /// Seconds after a risk or slip episode its alarms still belong to it.
    #[arg(long, default_value_t = ScoringConfig::default().post_episode_s, value_parser = crate::flags::seconds)]
    post_episode_s: f64,
    /// Seconds at the start of a trial (the first window filling) that count neither as
    /// normal time nor for false alarms.
    #[arg(long, default_value_t = ScoringConfig::default().settle_s, value_parser = crate::flags::seconds)]
    settle_s: f64,
    /// Also sweep the stop margin of the tilt-based rules (tipguard, its tilt guard alone,
    /// the PX4- and ArduRover-style limits) over 4 to 16 deg and compare their lead times at
    /// equal false-stop rates: a table, `stop_curve.json` and `stop_curve.png`.
    #[arg(long)]
    stop_curve: bool,
    /// Closed loop instead of recorded trials: simulate the closed-loop dataset (every risk
    /// scenario on held-out terrain and seeds, and held-out normal driving) with each
    /// detector in the loop and the profile's stopping model, and report the outcomes (tipped,
    /// prevented, false stops, lost driving time): a table, or JSON with `--json`, and
    /// `closed_loop.json` in the output folder.
    #[arg(long, conflicts_with_all = ["data", "stop_curve"])]
    closed_loop: bool,
    /// With --closed-loop: run the training split's terrain and seeds instead of the held-out
    /// set (`closed_loop_train_dataset`: the default and dynamic datasets' training risk and
    /// normal-driving trials), to choose a policy by outcome without seeing the held-out runs.
    #[arg(long, requires = "closed_loop")]
    train_split: bool,
    /// With --closed-loop: run only these detectors (comma-separated names of the report's
    /// rows, `tipguard` for the policy given), besides `no_supervisor` and `oracle`, which
    /// every report needs (they define the danger and what is preventable): a policy
    /// candidate's run then takes a fraction of the whole table's time.
    #[arg(long, requires = "closed_loop", value_delimiter = ',')]
    detectors: Vec<String>,
    /// Seeds per scenario of the closed-loop dataset.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..=50))]
    seeds: u64,
    /// The rover profile (TOML): the policy's geometry must agree with it (keys the policy
    /// leaves out take its values); with --closed-loop the simulated rover is built from it
    /// and obeys its stopping model, the shipped AsguardIV-like one (`profiles/asguard.toml`)
    /// without it.
    #[arg(long)]
    profile: Option<PathBuf>,
}

/// Why `tipguard evaluate` failed.
#[derive(Debug, thiserror::Error)]
pub enum EvaluateCommandError {
    /// The model file.
    #[error(transparent)]
    Model(#[from] LoadModelError),
    /// The policy file.
    #[error(transparent)]
    Policy(#[from] InitError),
    /// `--detectors` names a detector the closed loop does not have.
    #[error("--detectors: no closed-loop detector {name:?} (known: {known})")]
    UnknownDetector {
        /// The name given.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
    /// A data folder could not be listed.
    #[error("cannot list {path}: {source}")]
    List {
        /// The folder.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A trial could not be loaded.
    #[error(transparent)]
    Trial(#[from] tipguard_blackbox::RecordingError),
    /// No trial was found.
    #[error("no trial file (CSV, or MCAP) found in {0:?}")]
    NoTrials(Vec<PathBuf>),
    /// The evaluation failed.
    #[error(transparent)]
    Evaluate(#[from] EvaluationError),
    /// Re-running a trial for its figures failed.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The stop curve failed.
    #[error(transparent)]
    Curve(#[from] CurveError),
    /// Drawing a figure failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// The rover profile.
    #[error(transparent)]
    Profile(#[from] tipguard_profile::ProfileError),
    /// The closed-loop evaluation failed.
    #[error(transparent)]
    ClosedLoop(#[from] tipguard_evaluate::ClosedLoopError),
    /// Writing the output failed.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// Runs `tipguard evaluate`.
pub fn run(args: Args) -> Result<(), EvaluateCommandError> {
    let model = ModelFile::load(&args.model)?;
    if args.closed_loop {
        return closed_loop::run(&args, &model);
    }
    let mut config = match &args.profile {
        Some(profile) => load_policy_for(args.policy.as_deref(), Some(profile))?.0,
        None => load_policy(args.policy.as_deref())?,
    };
    // The tick applies the model's thresholds itself; the figures need them too.
    config = tipguard_core::policy_for_model(&config, &model);
    let trials = load_trials(&args.data)?;
    let scoring = ScoringConfig {
        pre_onset_s: args.pre_onset_s,
        post_episode_s: args.post_episode_s,
        settle_s: args.settle_s,
    };
    let start = Instant::now();
    let evaluation = evaluate(&model, &config, &trials, &scoring, args.threads)?;
    let seconds = start.elapsed().as_secs_f64();
    let samples: usize = trials.iter().map(Trial::len).sum();

    std::fs::create_dir_all(&args.out).map_err(|source| EvaluateCommandError::Write {
        path: args.out.clone(),
        source,
    })?;
    let json = serde_json::to_string_pretty(&evaluation).unwrap_or_default();
    write(&args.out.join("summary.json"), &json)?;
    let mut table = table(&evaluation);
    let mut images = if args.no_figures {
        Vec::new()
    } else {
        draw_figures(&model, &config, &trials, &args.out)?
    };
    if args.stop_curve {
        let points = stop_curve(&model, &config, &trials, &CURVE_MARGINS_DEG, &scoring)?;
        let json = serde_json::to_string_pretty(&points).unwrap_or_default();
        write(&args.out.join("stop_curve.json"), &json)?;
        table.push_str(&curve_table(&points));
        if !args.no_figures {
            figures::stop_curve(&points, &args.out.join("stop_curve.png"))?;
            images.insert(0, "stop_curve.png".to_owned());
        }
    }
    write(
        &args.out.join("report.html"),
        &html(&evaluation, &table, &args.model, samples, &images),
    )?;
    if args.json {
        println!("{json}");
    } else {
        println!(
            "{} trials, {samples} samples, evaluated in {seconds:.2} s on {} threads",
            trials.len(),
            args.threads
        );
        print!("{table}");
        println!(
            "wrote {} and {}",
            args.out.join("summary.json").display(),
            args.out.join("report.html").display()
        );
    }
    Ok(())
}

/// Draws the figures into `out`; returns their file names, in report order.
fn draw_figures(
    model: &ModelFile,
    config: &PolicyConfig,
    trials: &[Trial],
    out: &Path,
) -> Result<Vec<String>, EvaluateCommandError> {
    let thresholds = (
        config.detector.mse_threshold.map(|x| x as f32),
        config.detector.mae_threshold.map(|x| x as f32),
    );
    let eventful = |t: &Trial| {
        Events::from_trial(t)
            .is_some_and(|e| !e.risk_onsets.is_empty() || !e.slip_intervals.is_empty())
    };
    let mut order: Vec<usize> = (0..trials.len())
        .filter(|&i| eventful(&trials[i]))
        .collect();
    order.extend((0..trials.len()).filter(|&i| !eventful(&trials[i])).take(1));
    order.truncate(MAX_TRIAL_FIGURES);

    let (mut mse, mut mae) = (Vec::<[f32; AXES]>::new(), Vec::<[f32; AXES]>::new());
    let mut images = vec!["errors_mse.png".to_owned(), "errors_mae.png".to_owned()];
    for (i, trial) in trials.iter().enumerate() {
        let (timelines, trace) = run_trial(model, config, trial)?;
        for (k, r) in trace.residuals.iter().enumerate() {
            let normal = trial.labels().is_none_or(|l| l[k] == Label::Normal);
            if let (Some(r), true) = (r, normal) {
                mse.push(r.mse);
                mae.push(r.mae);
            }
        }
        if order.contains(&i) {
            let stem: String = trial
                .meta()
                .name
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
            let name = format!("{i:03}_{stem}_forecast.png");
            figures::forecast_vs_actual(trial, model, 1, &out.join(&name))?;
            images.push(name);
            for (kind, thr, tag) in [
                (figures::ErrorKind::Mse, &thresholds.0, "mse"),
                (figures::ErrorKind::Mae, &thresholds.1, "mae"),
            ] {
                let name = format!("{i:03}_{stem}_{tag}.png");
                figures::exceedances(
                    trial,
                    &trace,
                    &timelines[0].timeline.levels,
                    thr,
                    kind,
                    &out.join(&name),
                )?;
                images.push(name);
            }
        }
    }
    figures::distributions(
        &mse,
        &thresholds.0,
        figures::ErrorKind::Mse,
        &out.join("errors_mse.png"),
    )?;
    figures::distributions(
        &mae,
        &thresholds.1,
        figures::ErrorKind::Mae,
        &out.join("errors_mae.png"),
    )?;
    Ok(images)
}

pub(crate) fn write(path: &Path, text: &str) -> Result<(), EvaluateCommandError> {
    std::fs::write(path, text).map_err(|source| EvaluateCommandError::Write {
        path: path.to_owned(),
        source,
    })
}

/// Trials from files and folders: CSV trials and MCAP recordings (black boxes, ROS 2 bags);
/// a folder whose sub-folders hold the CSVs is read as a BorealTC root.
fn load_trials(paths: &[PathBuf]) -> Result<Vec<Trial>, EvaluateCommandError> {
    let mut files = Vec::new();
    for path in paths {
        if path.is_dir() {
            let list = |r: std::io::Result<Vec<PathBuf>>| {
                r.map_err(|source| EvaluateCommandError::List {
                    path: path.clone(),
                    source,
                })
            };
            let mut direct = list(csv_files(path))?;
            direct.extend(list(mcap_files(path))?);
            files.extend(if direct.is_empty() {
                list(borealtc_files(path))?
            } else {
                direct
            });
        } else {
            files.push(path.clone());
        }
    }
    if files.is_empty() {
        return Err(EvaluateCommandError::NoTrials(paths.to_vec()));
    }
    let mut trials = Vec::with_capacity(files.len());
    for path in &files {
        let read = tipguard_blackbox::read_recording(path)?;
        if !read.is_whole() {
            println!("note: {}: {}", path.display(), read.describe());
        }
        trials.push(read.trial);
    }
    Ok(trials)
}

/// The MCAP files directly in `dir`, sorted.
fn mcap_files(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.is_file() && tipguard_blackbox::is_mcap(&path) {
            out.push(path);
        }
    }
    out.sort();
    Ok(out)
}

fn fmt_s(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |s| format!("{s:.2}"))
}

/// One row per detector: detections and lead times of EmergencyStop and Warning, false
/// alarms per hour per level, the highest level in slip.
fn table(e: &Evaluation) -> String {
    let mut out = String::new();
    let risks = e.detectors.first().map_or(0, |d| d.summary.risk_episodes);
    let hours = e.detectors.first().map_or(0.0, |d| d.summary.normal_hours);
    let _ = writeln!(out, "{risks} risk episodes, {hours:.3} h of normal driving");
    if let Some(r2) = &e.forecast_r2 {
        let axes: Vec<String> = r2.per_axis.iter().map(|r| format!("{r:.3}")).collect();
        let _ = writeln!(
            out,
            "forecast R^2 {:.4} over {} forecast steps (ax ay az gx gy gz: {})",
            r2.overall,
            r2.rows,
            axes.join(" ")
        );
    }
    let _ = writeln!(
        out,
        "{:<34} {:>9} {:>10} {:>9} {:>9} {:>10} {:>8} {:>8} {:>8} {:>10}",
        "detector",
        "stops",
        "median s",
        "min s",
        "warnings",
        "median s",
        "FA/h W",
        "FA/h SD",
        "FA/h ES",
        "slip max"
    );
    for d in &e.detectors {
        let [w, _, stop] = &d.summary.levels;
        let fa: Vec<String> = d
            .summary
            .levels
            .iter()
            .map(|l| format!("{:.2}", l.false_alarms_per_hour))
            .collect();
        let _ = writeln!(
            out,
            "{:<34} {:>9} {:>10} {:>9} {:>9} {:>10} {:>8} {:>8} {:>8} {:>10}",
            d.detector,
            format!("{}/{}", stop.detected, d.summary.risk_episodes),
            fmt_s(stop.median_lead_s),
            fmt_s(stop.min_lead_s),
            format!("{}/{}", w.detected, d.summary.risk_episodes),
            fmt_s(w.median_lead_s),
            fa[0],
            fa[1],
            fa[2],
            d.summary.max_level_in_slip.map_or("-", |l| l.name()),
        );
    }
    out
}

/// The stop curve as a table: one row per margin, per detector its stops, median lead and
/// false stops per hour.
fn curve_table(points: &[CurvePoint]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "\nstop curve: EmergencyStop per stop margin (tilt limits at the smallest tip angle less the margin)"
    );
    let _ = write!(out, "{:>8} {:>7}", "margin", "angle");
    for d in tipguard_evaluate::CURVE_DETECTORS {
        let _ = write!(out, " | {d:^24}");
    }
    let _ = writeln!(out);
    let _ = write!(out, "{:>8} {:>7}", "deg", "deg");
    for _ in tipguard_evaluate::CURVE_DETECTORS {
        let _ = write!(out, " | {:>6} {:>8} {:>8}", "stops", "median s", "FA/h");
    }
    let _ = writeln!(out);
    for row in points.chunks(tipguard_evaluate::CURVE_DETECTORS.len()) {
        let _ = write!(out, "{:>8.1} {:>7.1}", row[0].margin_deg, row[0].angle_deg);
        for p in row {
            let _ = write!(
                out,
                " | {:>6} {:>8} {:>8.2}",
                format!("{}/{}", p.detected, p.episodes),
                fmt_s(p.median_lead_s),
                p.false_stops_per_hour
            );
        }
        let _ = writeln!(out);
    }
    out
}

/// The report page. Every value from a file or the command line (trial names, detector
/// names, the model path, figure names, the summary table) goes through maud, which escapes
/// it: a trial named `<img src=x onerror=...>` is text, not markup.
fn html(e: &Evaluation, table: &str, model: &Path, samples: usize, images: &[String]) -> String {
    const STYLE: &str = "body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}\
        td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}\
        td:first-child,td:nth-child(2){text-align:left}";
    let levels: Vec<&str> = ALARM_LEVELS.iter().map(|l| l.name()).collect();
    let levels = levels.join(" / ");
    let page = maud::html! {
        (maud::DOCTYPE)
        html {
            head {
                meta charset="utf-8";
                title { "tipguard evaluation" }
                // A constant of this file, not data: the one unescaped text.
                style { (maud::PreEscaped(STYLE)) }
            }
            body {
                h1 { "tipguard evaluation" }
                p {
                    "Model " code { (model.display()) } ", " (e.trials.len()) " trials, "
                    (samples) " samples. An alarm counts for a risk episode from "
                    (e.scoring.pre_onset_s) " s before its onset to its point of no return \
                    (or closest approach); alarms from " (e.scoring.post_episode_s)
                    " s after an episode on, outside slip, are false alarms."
                }
                h2 { "Summary" }
                pre { (table) }
                h2 { "Per trial" }
                table {
                    tr {
                        th { "trial" } th { "detector" } th { "lead s (" (levels) ")" }
                        th { "normal s" } th { "false alarms (" (levels) ")" } th { "slip max" }
                    }
                    @for t in &e.trials {
                        @for d in &t.detectors {
                            tr {
                                td { (t.trial) }
                                td { (d.detector) }
                                td { (lead_times(&d.score.risks)) }
                                td { (format!("{:.1}", d.score.normal_s)) }
                                td {
                                    (d.score.false_alarms.map(|n| n.to_string()).join(" / "))
                                }
                                td { (d.score.max_level_in_slip.map_or("-", |l| l.name())) }
                            }
                        }
                    }
                }
                h2 { "Figures" }
                @for image in images {
                    p { img src=(image) style="max-width:100%"; }
                }
            }
        }
    };
    page.into_string() + "\n"
}

/// The lead times of each risk episode per alarm level, `a / b / c; ...`, or `-`.
fn lead_times(risks: &[tipguard_evaluate::RiskScore]) -> String {
    if risks.is_empty() {
        return "-".to_owned();
    }
    let leads: Vec<String> = risks
        .iter()
        .map(|r| {
            let l: Vec<String> = r.lead_s.iter().map(|&x| fmt_s(x)).collect();
            l.join(" / ")
        })
        .collect();
    leads.join("; ")
}
