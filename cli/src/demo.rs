//! `tipguard demo`: the whole system on the shipped model and a shipped near-tip-over trial.
//!
//! Three processes over iceoryx2 shared memory, each this binary: the supervisor
//! (`tipguard supervise`), a motion controller (`tipguard controller`) and the IMU
//! (`tipguard replay`, the trial at `--speed` times real time). This process subscribes to the
//! commands too, then prints the timeline (sample time, level, cause) beside the trial's
//! ground-truth events, the measured lead time, whether the live run equals an offline run of
//! the same tick code, the controller's transitions, and writes a PNG of the run.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use tipguard_evaluate::{
    ALARM_LEVELS, ReferenceKind, ScoringConfig, Timeline, run_trial, score_trial,
};
use tipguard_ipc::{Endpoint, NodeError, ServiceNames, SubscriberError};
use tipguard_lstm_kernel::{LoadModelError, ModelFile};
use tipguard_policies::PolicyConfig;
use tipguard_supervisor::runner::InitError;
use tipguard_trials::{Events, LoadError, Trial};
use tipguard_wire::{Cause, Level};
use tipguard_wire::{CommandKind, SafetyCommand};

use crate::evaluate::figures;

/// Arguments of `tipguard demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The model file (shipped: trained on the default simulated dataset).
    #[arg(long, default_value = "models/paper_sim.json")]
    model: PathBuf,
    /// The policy file (shipped: the defaults with the simulated rover's geometry).
    #[arg(long, default_value = "models/policy_sim.toml")]
    policy: PathBuf,
    /// The rover profile (shipped: the AsguardIV-like rover the trial was driven by): the
    /// supervisor's guards take its geometry, and refuse a policy that contradicts it.
    #[arg(long, default_value = "profiles/asguard.toml")]
    profile: PathBuf,
    /// The trial to replay (shipped: a held-out near tip-over, the paper's trial 1).
    #[arg(long, default_value = "models/demo/near_tip_over_descent_s1001.csv")]
    trial: PathBuf,
    /// Replay speed, times real time.
    #[arg(long, default_value_t = 2.0, value_parser = crate::flags::speed_factor)]
    speed: f64,
    /// Folder for the PNG and the logs.
    #[arg(long, default_value = "demo_out")]
    out: PathBuf,
}

/// Why `tipguard demo` failed.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The model file.
    #[error(transparent)]
    Model(#[from] LoadModelError),
    /// The policy file.
    #[error(transparent)]
    Policy(#[from] InitError),
    /// The trial.
    #[error(transparent)]
    Trial(#[from] LoadError),
    /// A process could not be started.
    #[error("cannot start `tipguard {what}`: {source}")]
    Spawn {
        /// Which subcommand.
        what: &'static str,
        /// Why.
        source: std::io::Error,
    },
    /// The command subscriber.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// The command subscriber.
    #[error(transparent)]
    Subscriber(#[from] SubscriberError),
    /// The offline run.
    #[error(transparent)]
    Run(#[from] tipguard_evaluate::RunError),
    /// The PNG.
    #[error(transparent)]
    Plot(#[from] tipguard_plot::PlotError),
    /// The demo rover's latch store.
    #[error(transparent)]
    Latch(#[from] tipguard_supervisor::latch::LatchError),
    /// The output folder.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The folder.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The supervisor sent no command for the trial's samples.
    #[error("the supervisor commanded none of the trial's samples (see {0})")]
    NoCommands(PathBuf),
}

/// The stale-input deadline of the demo's supervisor (ms); see `load_policy`.
const DEMO_STALE_AFTER_MS: f64 = 1000.0;

/// A started subcommand with its output going to a log file.
struct Process {
    child: Child,
    log: PathBuf,
}

impl Process {
    fn start(name: &'static str, args: &[&str], out: &Path) -> Result<Process, DemoError> {
        let exe =
            std::env::current_exe().map_err(|source| DemoError::Spawn { what: name, source })?;
        let log = out.join(format!("{name}.log"));
        let file = std::fs::File::create(&log).map_err(|source| DemoError::Write {
            path: log.clone(),
            source,
        })?;
        let err = file.try_clone().map_err(|source| DemoError::Write {
            path: log.clone(),
            source,
        })?;
        let child = Command::new(exe)
            .arg(name)
            .args(args)
            .stdin(Stdio::null())
            .stdout(file)
            .stderr(err)
            .spawn()
            .map_err(|source| DemoError::Spawn { what: name, source })?;
        Ok(Process { child, log })
    }

    /// SIGTERM (a clean shutdown: the supervisor publishes a final stop), then waits.
    fn stop(mut self) -> String {
        // SAFETY: kill(2) on our own child's pid; no memory is touched.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM);
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        if !matches!(self.child.try_wait(), Ok(Some(_))) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        self.output()
    }

    fn output(&self) -> String {
        let mut text = String::new();
        if let Ok(mut f) = std::fs::File::open(&self.log) {
            let _ = f.read_to_string(&mut text);
        }
        text
    }
}

fn load_policy(path: &Path, profile: &Path, model: &ModelFile) -> Result<PolicyConfig, DemoError> {
    let (mut config, _) = tipguard_supervisor::runner::load_policy_for(Some(path), Some(profile))?;
    // A rover's stale deadline (50 ms) is shorter than this virtual machine's stalls (10 to
    // 120 ms): the demo's supervisor gets 1 s, written to the policy file it is given.
    config.sample_guard.stale_after_ms = DEMO_STALE_AFTER_MS;
    Ok(tipguard_core::policy_for_model(&config, model))
}

/// Runs the demo.
pub fn run(args: Args) -> Result<(), DemoError> {
    let model = ModelFile::load(&args.model)?;
    let config = load_policy(&args.policy, &args.profile, &model)?;
    let trial = Trial::load_any(&args.trial)?;
    std::fs::create_dir_all(&args.out).map_err(|source| DemoError::Write {
        path: args.out.clone(),
        source,
    })?;
    let demo_policy = args.out.join("policy.toml");
    std::fs::write(&demo_policy, config.to_toml_string()).map_err(|source| DemoError::Write {
        path: demo_policy.clone(),
        source,
    })?;
    let prefix = format!("tipguard-demo-{}", std::process::id());
    let (model_s, policy_s, profile_s, trial_s) = (
        args.model.to_string_lossy().into_owned(),
        demo_policy.to_string_lossy().into_owned(),
        args.profile.to_string_lossy().into_owned(),
        args.trial.to_string_lossy().into_owned(),
    );
    let speed = format!("{}", args.speed);
    println!(
        "tipguard demo: {} ({} samples, {:.1} s) at {}x real time, model {}, policy {} (as {})",
        trial.meta().name,
        trial.len(),
        trial.duration_ns() as f64 / 1e9,
        args.speed,
        model_s,
        args.policy.display(),
        policy_s
    );

    // The recorder subscribes before anything publishes.
    let endpoint = Endpoint::new(
        &format!("{prefix}-recorder"),
        ServiceNames::with_prefix(&prefix),
    )?;
    let commands = endpoint.subscriber::<SafetyCommand>()?;
    // A budget of 250 ms (a rover's is 1 ms): this virtual machine stalls for up to 120 ms,
    // and an overrun changes a decision (OVERRUN), so the live run could no longer be
    // compared with the offline one.
    // Each demo drives a new simulated rover: a fresh latch store of its own (a real rover
    // keeps one store for good, and a latched stop in it holds across restarts).
    let store = std::env::temp_dir().join(format!("{prefix}.latch"));
    let _ = std::fs::remove_file(&store);
    tipguard_supervisor::latch::LatchFile::new(&store).create_fresh()?;
    let store_s = store.display().to_string();
    let supervisor = Process::start(
        "supervise",
        &[
            "--model",
            &model_s,
            "--policy",
            &policy_s,
            "--profile",
            &profile_s,
            "--prefix",
            &prefix,
            "--budget-us",
            "250000",
            "--latch-store",
            &store_s,
        ],
        &args.out,
    )?;
    let controller = Process::start(
        "controller",
        &["--prefix", &prefix, "--deadline-ms", "1000"],
        &args.out,
    )?;
    let mut replay = Process::start(
        "replay",
        &[
            "--prefix",
            &prefix,
            "--speed",
            &speed,
            "--linger-s",
            "0.5",
            &trial_s,
        ],
        &args.out,
    )?;

    let mut received: Vec<SafetyCommand> = Vec::new();
    let mut replay_done: Option<Instant> = None;
    let started = Instant::now();
    let limit =
        Duration::from_secs_f64(trial.duration_ns() as f64 / 1e9 / args.speed.max(0.01) + 60.0);
    loop {
        while let Ok(Some(c)) = commands.receive() {
            received.push(*c);
        }
        if replay_done.is_none() && matches!(replay.child.try_wait(), Ok(Some(_))) {
            replay_done = Some(Instant::now());
        }
        if replay_done.is_some_and(|t| t.elapsed() > Duration::from_millis(500))
            || started.elapsed() > limit
        {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let replay_log = replay.output();
    let _ = replay.child.kill();
    let controller_log = controller.stop();
    let supervisor_log = supervisor.stop();

    // The live timeline: the level commanded for each sample of the trial.
    let n = trial.len();
    let mut live: Vec<Option<Level>> = vec![None; n];
    for c in received
        .iter()
        .filter(|c| c.kind() == Some(CommandKind::Sample))
    {
        if let Some(slot) = live.get_mut(c.sample_seq as usize) {
            *slot = Some(c.level());
        }
    }
    let commanded = live.iter().filter(|l| l.is_some()).count();
    if commanded == 0 {
        return Err(DemoError::NoCommands(args.out.join("supervise.log")));
    }
    let mut last = Level::EmergencyStop;
    let levels: Vec<Level> = live
        .iter()
        .map(|l| {
            last = l.unwrap_or(last);
            last
        })
        .collect();

    // The residuals and tilts for the figure: the tick over the trial at its own stamps.
    let (_, trace) = run_trial(&model, &config, &trial)?;
    // The same samples through the same tick code, offline, with the receive times the live
    // supervisor recorded in its commands (the tick's time input: at 10x real time its holds
    // span other samples than at the stamps' pace). A sample never commanded has no receive
    // time and cannot be compared.
    let mut received_ns: Vec<Option<u64>> = vec![None; n];
    for c in received
        .iter()
        .filter(|c| c.kind() == Some(CommandKind::Sample))
    {
        if let Some(slot) = received_ns.get_mut(c.sample_seq as usize) {
            *slot = Some(c.received_ns);
        }
    }
    let offline: Vec<Option<Level>> =
        match received_ns.iter().copied().collect::<Option<Vec<u64>>>() {
            Some(received_ns) => {
                let mut tick = tipguard_core::Tick::new(&model, &config).map_err(|source| {
                    tipguard_evaluate::RunError::Tick {
                        variant: tipguard_evaluate::SHIPPED,
                        source,
                    }
                })?;
                let samples = tipguard_evaluate::imu_readings(&trial);
                tipguard_core::run_recorded(&mut tick, &samples, &received_ns)
                    .iter()
                    .map(|d| Some(d.level))
                    .collect()
            }
            None => vec![None; n],
        };
    let equal = live
        .iter()
        .zip(&offline)
        .filter(|(l, o)| l.is_some() && *l == *o)
        .count();

    // The timeline: every change of the commanded level.
    let t0 = trial.stamps_ns()[0];
    let secs = |i: usize| (trial.stamps_ns()[i] - t0) as f64 / 1e9;
    println!("\n  time s  level            cause (live commands)");
    let mut previous: Option<(Level, u32)> = None;
    for c in received
        .iter()
        .filter(|c| c.kind() == Some(CommandKind::Sample))
    {
        let i = c.sample_seq as usize;
        if i >= n || previous == Some((c.level(), c.cause)) {
            continue;
        }
        previous = Some((c.level(), c.cause));
        let cause = Cause::from_bits_truncate(c.cause);
        println!("  {:>6.2}  {:<16} {}", secs(i), c.level().name(), cause);
    }
    let events = Events::from_trial(&trial);
    println!("\nground truth:");
    match &events {
        Some(e) => {
            for onset in &e.risk_onsets {
                println!("  {:>6.2}  tip-over risk onset", secs(onset.index));
            }
            if let Some(p) = e.point_of_no_return {
                println!("  {:>6.2}  point of no return", secs(p.index));
            }
            if let Some(t) = e.tipped {
                println!("  {:>6.2}  tipped", secs(t.index));
            }
        }
        None => println!("  (the trial has no labels)"),
    }
    let timeline = Timeline {
        stamps_ns: trial.stamps_ns().to_vec(),
        levels: levels.clone(),
    };
    let score = score_trial(
        &timeline,
        events.as_ref(),
        trial.labels(),
        trial.truth(),
        &ScoringConfig::default(),
    )
    .map_err(|e| DemoError::Write {
        path: args.out.clone(),
        source: std::io::Error::other(e.to_string()),
    })?;
    println!();
    for r in &score.risks {
        let reference = match r.reference.kind {
            ReferenceKind::PointOfNoReturn => "the point of no return",
            ReferenceKind::ClosestApproach => "the closest approach (smallest stability margin)",
            ReferenceKind::EpisodeEnd => "the end of the risk episode",
        };
        println!(
            "risk episode from {:.2} s; lead times before {reference} at {:.2} s:",
            secs(r.onset_index),
            secs(r.reference.index)
        );
        for (k, level) in ALARM_LEVELS.iter().enumerate() {
            match r.lead_s[k] {
                Some(lead) => println!("  {:<15} {:+.2} s", level.name(), lead),
                None => println!("  {:<15} not reached in time", level.name()),
            }
        }
    }
    println!(
        "\nlive commands for {commanded} of {n} samples; {equal} equal the offline run of the same tick code{}",
        if equal == commanded { " (all)" } else { "" }
    );
    println!("\ncontroller:\n{}", indent(&controller_log));
    println!("replay:\n{}", indent(&replay_log));
    println!("supervisor:\n{}", indent(&supervisor_log));

    let png = args.out.join("demo.png");
    let mse = config.detector.mse_threshold.map(|x| x as f32);
    figures::exceedances(&trial, &trace, &levels, &mse, figures::ErrorKind::Mse, &png)?;
    println!(
        "wrote {} (the IMU, red where the forecast MSE exceeds its threshold, the live level beneath)",
        png.display()
    );
    Ok(())
}

/// The log's lines, indented.
fn indent(text: &str) -> String {
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| format!("  {l}\n"))
        .collect()
}
