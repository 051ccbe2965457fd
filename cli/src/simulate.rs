//! `tipguard simulate`: one scenario of the catalogue or a scenario file of your own
//! (`--scenario-file`) to a trial (CSV, JSON sidecar, PNG), or
//! a whole dataset (`default`: train and held-out trials; `normal`: held-out normal driving;
//! `dynamic`: the dynamic tip-over families;
//! with `manifest.json`) with a progress bar.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use tipguard_evaluate::{ClosedLoopTrace, SHIPPED, closed_loop_outcome, run_closed_loop_traced};
use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::PolicyConfig;
use tipguard_profile::RoverProfile;
use tipguard_rover_sim::{
    ClosedLoopRun, DATASETS, DatasetEntry, DatasetError, SCENARIOS, Scenario, SimulateError, Split,
    TrialFilesError, dataset, scenario, simulate, simulate_closed_loop, write_dataset,
    write_trial_files,
};

use crate::hil::{HilError, HilRover};

/// Arguments of `tipguard simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A scenario of the catalogue (`--list` prints them; each is `scenarios/<name>.toml`).
    #[arg(
        long,
        conflicts_with_all = ["dataset", "scenario_file", "tilt_test"],
        required_unless_present_any = ["dataset", "list", "scenario_file", "tilt_test"]
    )]
    scenario: Option<String>,
    /// Tilt-table tests instead of a drive: the profile's rover, braked on a table that tilts
    /// slowly until it tips, once toward each side (left, right, forward, backward), its IMU
    /// recording: `tilt_left.csv` and the others in `--out`, what `tipguard geometry` reads
    /// (deploy/GEOMETRY.md). Each file's notes give the physics' own tip angle.
    #[arg(long, conflicts_with_all = ["dataset", "scenario_file", "closed_loop"])]
    tilt_test: bool,
    /// A scenario file of your own (TOML: terrain, start, drive, duration, hazard and the
    /// rover profile; the format is the catalogue's, `scenarios/*.toml`). Its rover is the
    /// file's, so `--profile` does not go with it.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["dataset", "profile"])]
    scenario_file: Option<PathBuf>,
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
    /// Drive the scenario in closed loop with tipguard (`--model`, `--policy`) in the loop and
    /// the profile's controller obeying it; prints and writes (`closed_loop.json`) the outcome.
    #[arg(long, conflicts_with = "dataset")]
    closed_loop: bool,
    /// With --closed-loop: hardware in the loop on this host. The rover is this process; the
    /// supervisor (`tipguard supervise --prefix PREFIX`) and the controller (`tipguard
    /// controller --prefix PREFIX --motor-bus PORT`) are real processes. The outcome is then
    /// checked against the in-process closed loop at the supervisor's receive times.
    #[arg(long, value_name = "PREFIX", requires = "closed_loop")]
    hil: Option<String>,
    /// With --hil: the loopback UDP port the controller drives the simulated motors on.
    #[arg(long, value_name = "PORT", default_value_t = 47_700, requires = "hil")]
    motor_bus: u16,
    /// With --closed-loop: the model in the loop (also what --hil checks against; the
    /// supervisor's own).
    #[arg(long, default_value = "models/paper_sim.json")]
    model: PathBuf,
    /// With --closed-loop: the policy in the loop (the supervisor's own under --hil).
    #[arg(long, default_value = "models/policy_sim.toml")]
    policy: PathBuf,
    /// The rover profile (TOML): the simulator builds its rover and IMU rate from it, and with
    /// --closed-loop the controller obeys its stopping model and the policy must agree with
    /// its geometry; the shipped AsguardIV-like one (`profiles/asguard.toml`) without it.
    #[arg(long)]
    profile: Option<PathBuf>,
    /// With --closed-loop: end the scenario after this many seconds (a hardware-in-the-loop
    /// run takes the scenario's duration in real time).
    #[arg(long, value_parser = crate::flags::seconds)]
    max_seconds: Option<f64>,
}

/// Why `tipguard simulate` failed.
#[derive(Debug, thiserror::Error)]
pub enum SimulateCommandError {
    /// The scenario file cannot be used.
    #[error(transparent)]
    ScenarioFile(#[from] tipguard_rover_sim::ScenarioFileError),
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
    /// The model file cannot be used.
    #[error(transparent)]
    Model(#[from] tipguard_lstm_kernel::LoadModelError),
    /// The policy file cannot be used.
    #[error(transparent)]
    Policy(#[from] tipguard_supervisor::runner::InitError),
    /// The profile cannot be used.
    #[error(transparent)]
    Profile(#[from] tipguard_profile::ProfileError),
    /// The closed loop failed.
    #[error(transparent)]
    ClosedLoop(#[from] tipguard_evaluate::ClosedLoopError),
    /// The hardware-in-the-loop harness could not start.
    #[error(transparent)]
    Hil(#[from] HilError),
    /// The hardware-in-the-loop run is not what the same tick decides in process.
    #[error("hardware in the loop differs from the in-process closed loop: {0}")]
    HilDiffers(String),
    /// Writing the outcome failed.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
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
    let out = args.out.clone().unwrap_or_default();
    let (profile, profile_path) = RoverProfile::load_or_shipped(args.profile.as_deref())?;
    if args.tilt_test {
        return tilt_tests(&profile, args.seed, &out);
    }
    if let Some(name) = &args.dataset {
        let Some(mut entries) = dataset(name) else {
            return Err(SimulateCommandError::UnknownDataset { name: name.clone() });
        };
        for entry in &mut entries {
            entry.scenario = entry.scenario.clone().with_rover(&profile);
        }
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
    let (s, profile, profile_path) = match &args.scenario_file {
        Some(file) => {
            let f = Scenario::load_with_rover(file)?;
            (f.scenario, f.profile, f.profile_path)
        }
        None => {
            let name = args.scenario.clone().unwrap_or_default();
            let s = scenario(&name)
                .ok_or_else(|| SimulateCommandError::UnknownScenario { name: name.clone() })?
                .with_rover(&profile);
            (s, profile, profile_path)
        }
    };
    if args.closed_loop {
        return closed_loop(&args, s, (&profile, &profile_path), &out);
    }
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

/// `--tilt-test`: one simulated tilt-table test toward each side, as `tilt_<side>.csv`.
fn tilt_tests(profile: &RoverProfile, seed: u64, out: &Path) -> Result<(), SimulateCommandError> {
    let imu = tipguard_rover_sim::ImuConfig {
        rate_hz: profile.imu_rate_hz,
        ..Default::default()
    };
    std::fs::create_dir_all(out).map_err(|source| SimulateCommandError::Write {
        path: out.to_owned(),
        source,
    })?;
    for side in tipguard_profile::TipDirection::ALL {
        let start = Instant::now();
        let test = tipguard_rover_sim::tilt_test(&profile.rover, &imu, side, seed)?;
        let csv = out.join(format!("tilt_{side}.csv"));
        test.trial.write(&csv).map_err(TrialFilesError::from)?;
        println!(
            "wrote {} ({} samples; tips {side} at {:.2} deg in the physics) in {:.1} s",
            csv.display(),
            test.trial.len(),
            test.true_tip_rad.to_degrees(),
            start.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// `--closed-loop`: the scenario with tipguard in the loop, in process or (`--hil`) with the
/// real supervisor and controller.
fn closed_loop(
    args: &Args,
    mut s: Scenario,
    (profile, profile_path): (&RoverProfile, &Path),
    out: &Path,
) -> Result<(), SimulateCommandError> {
    if let Some(cut) = args.max_seconds {
        s.duration_s = s.duration_s.min(cut as f32);
    }
    let model = ModelFile::load(&args.model)?;
    let config = tipguard_supervisor::runner::load_policy_with(
        Some(&args.policy),
        Some((profile, profile_path)),
    )?;
    let entry = DatasetEntry {
        scenario: s,
        seed: args.seed,
        split: Split::Test,
    };
    let start = Instant::now();
    let (trace, hil) = match &args.hil {
        None => {
            let trace =
                run_closed_loop_traced(&model, &config, &entry, SHIPPED, &profile.stopping, None)?;
            (trace, None)
        }
        Some(prefix) => {
            let mut rover = HilRover::connect(prefix, args.motor_bus)?;
            println!(
                "hardware in the loop: {} seed {} to the supervisor on {prefix:?}, the motors on \
                 127.0.0.1:{} (real time, {:.0} s)",
                entry.scenario.name, entry.seed, args.motor_bus, entry.scenario.duration_s
            );
            let run =
                simulate_closed_loop(&entry.scenario, entry.seed, &mut rover, &profile.stopping)
                    .map_err(|source| tipguard_evaluate::ClosedLoopError::Simulate {
                        scenario: entry.scenario.name.clone(),
                        seed: entry.seed,
                        source,
                    })?;
            // The motor bus carries levels, not causes: the run cannot say whether a stop was
            // shown ineffective (`stop_ineffective_s` stays unknown, None).
            let outcome =
                closed_loop_outcome(&entry, SHIPPED, &profile.stopping, &run, &rover.levels, &[]);
            let check = check_against_in_process(&model, &config, &entry, profile, &rover, &run)?;
            (
                ClosedLoopTrace {
                    run,
                    levels: std::mem::take(&mut rover.levels),
                    causes: Vec::new(),
                    outcome,
                },
                Some(check),
            )
        }
    };
    let csv = write_trial_files(&trace.run.trial, out, !args.no_picture)?;
    let o = &trace.outcome;
    // Whether this run tips without a supervisor and is stoppable, judged as the evaluation
    // judges every run (the frozen stop window, on this profile's stopping model).
    let window = tipguard_evaluate::stop_window(&entry, &profile.stopping).map_err(|source| {
        tipguard_evaluate::ClosedLoopError::Simulate {
            scenario: entry.scenario.name.clone(),
            seed: entry.seed,
            source,
        }
    })?;
    let json = serde_json::json!({
        "hardware_in_the_loop": args.hil.is_some(),
        "profile": profile.name,
        "outcome": o,
        "tips_without_supervisor": window.tips_unsupervised,
        "stoppable": window.stoppable,
        "stop_window": window,
        "in_process_check": hil,
    });
    let path = out.join("closed_loop.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&json).unwrap_or_default(),
    )
    .map_err(|source| SimulateCommandError::Write {
        path: path.clone(),
        source,
    })?;
    println!(
        "{} seed {} in closed loop with tipguard ({} profile): {}, closest stability margin \
         {:.1} deg, {} stops, first at {}, {:.1} s of {:.1} s lost to slowing and stopping",
        o.scenario,
        o.seed,
        profile.name,
        if o.tipped { "TIPPED" } else { "stayed upright" },
        o.min_margin_rad.to_degrees(),
        o.stops,
        o.first_stop_s
            .map_or("none".to_owned(), |t| format!("{t:.2} s")),
        o.lost_time_s,
        o.duration_s
    );
    println!(
        "without a supervisor it {}; {}",
        if window.tips_unsupervised {
            "tips over"
        } else {
            "stays upright"
        },
        match (window.tips_unsupervised, window.stoppable) {
            (false, _) => "nothing to keep upright".to_owned(),
            (true, true) => format!(
                "stoppable: latched stops from {:.2} s keep it upright ({} tried)",
                window.opens_at_s.unwrap_or(f32::NAN),
                window.grid_stops
            ),
            (true, false) => format!(
                "not stoppable: no latched stop after the window opens ({}) keeps it upright \
                 ({} tried)",
                window
                    .opens_at_s
                    .map_or("never".to_owned(), |t| format!("{t:.2} s")),
                window.grid_stops
            ),
        }
    );
    if let Some(check) = &hil {
        println!("{check}");
    }
    println!(
        "wrote {} and {} in {:.1} s",
        csv.display(),
        path.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The hardware-in-the-loop run against the same scenario and seed in process, the same
/// tick fed the supervisor's receive times: the same level at every sample, the same speed
/// applied (bit for bit), the same outcome. A sample the motors did not answer, or one
/// without a receive time, makes the check impossible: an error that says so.
fn check_against_in_process(
    model: &ModelFile,
    config: &PolicyConfig,
    entry: &DatasetEntry,
    profile: &RoverProfile,
    rover: &HilRover,
    run: &ClosedLoopRun,
) -> Result<String, SimulateCommandError> {
    let differs = |what: String| Err(SimulateCommandError::HilDiffers(what));
    // The supervisor must have run the very policy (with the profile's geometry) the check
    // replays: equal levels on a harmless stretch would not show that.
    let expected = tipguard_core::Tick::new(model, config)
        .map_err(|e| SimulateCommandError::HilDiffers(format!("the check's tick: {e}")))?
        .policy_hash();
    if rover.policy_hashes != [expected] {
        return differs(format!(
            "the supervisor's statuses give policy hash(es) {:x?}, the in-process check's is \
             {expected:#x}: start the supervisor with the same --model, --policy and --profile",
            rover.policy_hashes
        ));
    }
    if let Some(k) = rover.unanswered.first() {
        return differs(format!(
            "{} samples had no answer from the motors within 2 s (first: sample {k}); the rover \
             stopped for them",
            rover.unanswered.len()
        ));
    }
    if let Some(k) = rover.stale_stop_after {
        return differs(format!(
            "the supervisor stopped on stale input after sample {k} (no sample within its stale \
             deadline by its clock: this host stalled); the in-process loop has no stalls. A \
             policy with a longer `sample_guard.stale_after_ms` keeps a loaded host's stalls \
             out of the check"
        ));
    }
    if rover.publish_errors > 0 {
        return differs(format!(
            "{} samples could not be published",
            rover.publish_errors
        ));
    }
    if let Some(k) = rover.received_ns.iter().position(|&t| t == 0) {
        return differs(format!(
            "sample {k} has no receive time in the supervisor's commands"
        ));
    }
    let local = run_closed_loop_traced(
        model,
        config,
        entry,
        SHIPPED,
        &profile.stopping,
        Some(&rover.received_ns),
    )?;
    if let Some(k) = (0..run.applied.len()).find(|&k| {
        local.levels.get(k) != rover.levels.get(k)
            || local.run.applied[k].to_bits() != run.applied[k].to_bits()
    }) {
        return differs(format!(
            "sample {k}: in process {:?} at scale {}, in the loop {:?} at scale {}",
            local.levels.get(k),
            local.run.applied[k],
            rover.levels.get(k),
            run.applied[k]
        ));
    }
    Ok(format!(
        "in-process closed loop at the supervisor's receive times: identical ({} samples, the \
         same level and applied speed at each)",
        run.applied.len()
    ))
}
